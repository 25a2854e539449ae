//! Distance tasks: σ = the clearance between bodies of the arm and what they must not touch,
//! 1 row, for the set-based role with a lower threshold (a collision is σ < 0).
//!
//! | YAML task | against | pairs |
//! |---|---|---|
//! | `plane` | one half-space (a table, a wall) | each chosen body × the plane (both capsule ends) |
//! | `obstacle_distance` | the YAML obstacles and the live ones (`~/obstacles`) | each chosen body × each obstacle |
//! | `self_collision` | other bodies of the arm | the chosen pairs of bodies |
//!
//! # One row for many pairs, without jumps
//! A task covers several pairs (bodies × obstacles), and the closest pair changes as the arm
//! moves. Taking σ = the minimum of the pair distances d_i would make J jump at every switch of
//! the closest pair (or of the witness end of a capsule lying parallel to a table), and an
//! active task would chatter between two obstacles. σ is instead their **soft minimum**
//!
//!   σ = −s · ln Σ_i exp(−d_i / s),   J = Σ_i w_i J_i,   w_i = exp(−d_i/s) / Σ_j exp(−d_j/s),
//!
//! with s the `smoothing` length [m]. It is smooth (J never jumps: the weights move
//! continuously from one pair to the next), and it is a **lower bound** of the true minimum:
//! min_i d_i − s · ln N ≤ σ ≤ min_i d_i, where N counts the pairs within a few s of the minimum.
//! Holding σ ≥ σ_s (eq. 10) therefore holds every pair ≥ σ_s: the smoothing can only add
//! clearance, never remove it. Pairs farther than 20 s beyond the closest weigh less than e⁻²⁰
//! and are left out ([`CUTOFF`]). With s = 0 the task is the plain minimum.
//!
//! Each pair's row is n̂ᵀ J_p(p) at the body's witness point p (for a pair of bodies,
//! n̂ᵀ(J_p(p_a) − J_p(p_b))), n̂ the unit normal from the obstacle to the body
//! ([`crate::collision::geometry`]). The weighted sum of those rows is formed as Jᵀ of unit
//! forces along the normals at the witness points, summed per moving frame and swept once down
//! the chain ([`Data::add_wrench_rates`]): a pair costs a cross product, not a row. A twin of a distance task (the optimization role) is
//! **one-sided**: it acts only while σ is below its desired clearance and writes a zero row
//! beyond it, which the solver leaves out; it never pulls a body towards an obstacle farther
//! away.
//!
//! A set-based distance task and its twin compute the same σ and J: the first to run in a step
//! keeps them in [`super::Shared`] and the other copies them.

use nalgebra::Vector3;

use super::{scalar_target_methods, Context, Kind, Rows, ScalarTarget, Shared, Target, TaskError};
use crate::collision::{geometry, Body, Capsule, Contact, HalfSpace, Obstacle, ObstacleSet};
use crate::model::{Data, Model, Wrench};

/// Pairs beyond the closest by more than this many smoothing lengths are left out of σ and J.
///
/// Each such pair would weigh less than e⁻²⁰ = 2.1·10⁻⁹ of the closest. Leaving k of them out
/// raises σ by at most s·k·e⁻²⁰ (0.5 nm for the default's 24 pairs at s = 1 cm) and moves J,
/// a weighted mean of unit-scale rows, by at most k·e⁻²⁰ of its size; a pair crossing the edge
/// changes J by e⁻²⁰ of it, below float32's resolution (6·10⁻⁸), in which the Jaco² driver's
/// `kinova_msgs/JointVelocity` carries the command. σ ≤ min d holds regardless: the closest
/// pair is always kept. The cut is what makes far pairs free: with s = 1 cm, a pair 20 cm
/// beyond the closest gets neither an exponential nor a wrench, and the broad phase
/// ([`Distance::with_broad_phase`]) leaves out whatever is beyond 20 s plus the thresholds.
const CUTOFF: f64 = 20.0;

/// What the bodies of a distance task keep away from.
#[derive(Debug, Clone, PartialEq)]
pub enum Against {
    /// A half-space: the `plane` task.
    Plane(HalfSpace),
    /// Fixed obstacles (the YAML ones) and, if `live`, the live set in [`Shared`]: the
    /// `obstacle_distance` task. `max_live` slots are reserved for the live set.
    Obstacles {
        /// The configuration's obstacles.
        fixed: Vec<Obstacle>,
        /// Whether the live set (`~/obstacles`) counts.
        live: bool,
        /// Slots reserved for the live set.
        max_live: usize,
    },
    /// Pairs of the task's own bodies (indices into its body list): `self_collision`.
    Pairs(Vec<(usize, usize)>),
}

/// What the closest pair of the last evaluation was, for diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// Its signed distance [m] (the true minimum; σ is its soft lower bound).
    pub distance: f64,
    /// Index of the body in [`Distance::bodies`].
    pub body: usize,
    /// What it is closest to.
    pub other: Other,
    /// The body's witness point [m, base frame].
    pub point: Vector3<f64>,
}

/// The other side of the closest pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Other {
    /// The task's plane.
    Plane,
    /// Fixed obstacle i (the YAML order).
    Fixed(usize),
    /// Live obstacle i (the order of the live set).
    Live(usize),
    /// Body i of the task.
    Body(usize),
}

/// A distance task.
#[derive(Debug, Clone, PartialEq)]
pub struct Distance {
    bodies: Vec<Body>,
    against: Against,
    smoothing: f64,
    /// A twin: acts only below its target (the clearance), its row weighted from 0 at the
    /// clearance to 1 this far below it [m] (see [`Distance::twin`]).
    one_sided: Option<f64>,
    /// Shared by a set-based task and its twin (same id), to compute σ and J once per step.
    cache_id: usize,
    target: ScalarTarget,
    /// The bodies in the base frame this step (allocated at construction).
    world: Vec<Capsule>,
    closest: Option<Closest>,
    /// The broad phase's reach [m]: an obstacle pair whose bounding spheres are farther apart
    /// is not computed ([`Distance::with_broad_phase`]); infinite: every pair is.
    cull: f64,
    /// Each body's bounding sphere this step (centre, radius), allocated at construction.
    bounds: Vec<(Vector3<f64>, f64)>,
    /// The sphere holding all of them this step.
    all: (Vector3<f64>, f64),
    /// [`Obstacle::bounding_sphere`] of each fixed obstacle (they never change).
    fixed_bounds: Vec<Option<(Vector3<f64>, f64)>>,
    /// The weighted pair normals as wrenches on each moving frame, for the row
    /// ([`Data::add_wrench_rates`]); one per frame up to the last body's, allocated here.
    wrenches: Vec<Wrench>,
    /// [`SoftMin`]'s batch ([`BATCH`] slots), allocated here (a `Vec` of that length, not of that
    /// capacity, so that a clone of the task has them too).
    batch: Vec<Pending>,
}

impl Distance {
    /// A distance task of `bodies` against `against`, soft minimum over its pairs with length
    /// `smoothing` [m] (0: the plain minimum). `cache_id` is shared with its twin only.
    pub fn new(bodies: Vec<Body>, against: Against, smoothing: f64, cache_id: usize) -> Self {
        let world: Vec<Capsule> = bodies.iter().map(|b| b.local).collect();
        let frames = bodies.iter().map(|b| b.frame + 1).max().unwrap_or(0);
        let fixed_bounds = match &against {
            Against::Obstacles { fixed, .. } => {
                fixed.iter().map(Obstacle::bounding_sphere).collect()
            }
            Against::Plane(_) | Against::Pairs(_) => Vec::new(),
        };
        Self {
            wrenches: vec![(Vector3::zeros(), Vector3::zeros()); frames],
            batch: vec![Pending::default(); BATCH],
            fixed_bounds,
            bodies,
            against,
            smoothing,
            one_sided: None,
            cache_id,
            target: ScalarTarget::default(),
            bounds: world.iter().map(crate::collision::capsule_bound).collect(),
            world,
            closest: None,
            cull: f64::INFINITY,
            all: (Vector3::zeros(), f64::INFINITY),
        }
    }

    /// Skip the obstacle pairs that cannot matter: those whose bounding spheres are farther
    /// apart than `farthest` (the farthest threshold that acts on the task: its twin's clearance
    /// beyond the activation threshold) plus s·(CUTOFF + ln N), N the most pairs the task can
    /// have. Then every pair left out is farther than the closest by CUTOFF·s + s·ln N or the
    /// task is out of reach of every threshold: their weights in the soft minimum add up to
    /// at most N·e^−(CUTOFF + ln N) = e^−20 of the closest's, which changes neither σ (beyond
    /// s·e^−20) nor J, as CUTOFF already leaves such pairs out. The spheres are taken from
    /// the bodies where they are this step (as every evaluation, the braking envelope's
    /// look-ahead included, places them afresh), so no margin for motion between steps is
    /// needed. With every pair out of reach the task has no pair, as with no obstacle: σ is
    /// infinite and no closest pair is reported.
    ///
    /// The same holds for the pairs of a self-collision task (N: its pairs). A plane task has
    /// none: its pair is a dot product, cheaper than the test.
    pub fn with_broad_phase(mut self, farthest: f64) -> Self {
        let most = match &self.against {
            Against::Obstacles {
                fixed,
                max_live,
                live,
            } => self.bodies.len() * (fixed.len() + if *live { *max_live } else { 0 }),
            Against::Pairs(pairs) => pairs.len(),
            Against::Plane(_) => return self,
        };
        self.cull = farthest + self.smoothing * (CUTOFF + (most.max(1) as f64).ln());
        self
    }

    /// This task with every pair computed, whatever its distance: the reference the broad
    /// phase is checked and measured against (`tests/broad_phase.rs`).
    pub fn without_broad_phase(mut self) -> Self {
        self.cull = f64::INFINITY;
        self
    }

    /// Whether two bounding spheres (centre, radius) are farther apart than the broad phase's
    /// reach (squared distances: no root per pair). Never with the broad phase off.
    #[inline]
    fn beyond(&self, (m, r): (Vector3<f64>, f64), (c, rc): (Vector3<f64>, f64)) -> bool {
        let reach = self.cull + r + rc;
        reach.is_finite() && (m - c).norm_squared() > reach * reach
    }

    /// The broad phase's reach [m] (infinite: none).
    pub fn broad_phase_reach(&self) -> f64 {
        self.cull
    }

    /// The twin of this task: the same σ and J, acting only below `clearance` [m], its row
    /// weighted by w = min(1, (clearance − σ) / `ramp`). The weight makes the twin fade in: a
    /// twin whose row appeared at full strength as σ crossed the clearance would switch its
    /// projector on at once and turn the motion of every level below it from one step to the
    /// next (with a damped inverse, P = I − w²JᵀJ / (w²|J|² + λ²) tends to I as w → 0). `ramp`
    /// 0: a step.
    pub fn twin(&self, clearance: f64, ramp: f64) -> Result<Self, TaskError> {
        let mut t = self.clone();
        t.one_sided = Some(ramp.max(0.0));
        t.target
            .set(t.type_name(), Target::Scalar(clearance), &[0.0])?;
        Ok(t)
    }

    /// The bodies.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// What they keep away from.
    pub fn against(&self) -> &Against {
        &self.against
    }

    /// Whether this is a one-sided twin.
    pub fn is_one_sided(&self) -> bool {
        self.one_sided.is_some()
    }

    /// The closest pair at the last evaluation (`None` before the first, or with no pair).
    pub fn closest(&self) -> Option<Closest> {
        self.closest
    }

    /// Call `f` with every pair's contact, the body's index, the other side, and the moving
    /// frames of the body and (for a pair of bodies) of the other body. The bodies are taken
    /// at `self.world`; `live` is the live obstacle set.
    fn each_pair(
        &self,
        live: &ObstacleSet,
        mut f: impl FnMut(&Contact, usize, Other, usize, Option<usize>),
    ) {
        let (world, bodies) = (&self.world, &self.bodies);
        match &self.against {
            Against::Plane(h) => {
                for (i, (c, b)) in world.iter().zip(bodies).enumerate() {
                    let ends: &[f64] = if c.a == c.b { &[0.0] } else { &[0.0, 1.0] };
                    for &t in ends {
                        let k = geometry::capsule_end_half_space(c, t, h);
                        f(&k, i, Other::Plane, b.frame, None);
                    }
                }
            }
            Against::Obstacles {
                fixed, live: uses, ..
            } => {
                let (live, live_bounds) = if *uses {
                    (live.shapes(), live.bounds())
                } else {
                    (&[][..], &[][..])
                };
                let all = (fixed.iter().zip(&self.fixed_bounds).enumerate())
                    .map(|(j, (o, b))| (o, *b, Other::Fixed(j)))
                    .chain(
                        (live.iter().zip(live_bounds).enumerate())
                            .map(|(j, (o, b))| (o, *b, Other::Live(j))),
                    );
                for (o, bound, other) in all {
                    let bound = bound.filter(|_| self.cull.is_finite());
                    // The broad phase, against all the bodies at once, then each.
                    if bound.is_some_and(|b| self.beyond(self.all, b)) {
                        continue;
                    }
                    for (i, (c, b)) in world.iter().zip(bodies).enumerate() {
                        if bound.is_some_and(|o| self.beyond(self.bounds[i], o)) {
                            continue;
                        }
                        if let Obstacle::HalfSpace(h) = o {
                            // Both ends, as the plane task.
                            for t in [0.0, 1.0] {
                                f(
                                    &geometry::capsule_end_half_space(c, t, h),
                                    i,
                                    other,
                                    b.frame,
                                    None,
                                );
                            }
                        } else {
                            f(&o.contact(c), i, other, b.frame, None);
                        }
                    }
                }
            }
            Against::Pairs(pairs) => {
                for &(a, b) in pairs {
                    let (Some(ca), Some(cb)) = (world.get(a), world.get(b)) else {
                        continue;
                    };
                    if self.beyond(self.bounds[a], self.bounds[b]) {
                        continue;
                    }
                    let k = geometry::capsule_capsule(ca, cb);
                    f(
                        &k,
                        a,
                        Other::Body(b),
                        bodies[a].frame,
                        Some(bodies[b].frame),
                    );
                }
            }
        }
    }

    /// Whether there is nothing to keep away from: an obstacle task with no fixed obstacle and
    /// an empty (or unused) live set.
    fn is_empty(&self, live: &ObstacleSet) -> bool {
        match &self.against {
            Against::Obstacles {
                fixed, live: uses, ..
            } => fixed.is_empty() && (!uses || live.is_empty()),
            Against::Plane(_) | Against::Pairs(_) => false,
        }
    }

    /// Place the bodies for the kinematics in `data`, with their bounding spheres where the
    /// broad phase is on.
    fn place(&mut self, data: &Data) {
        for (w, b) in self.world.iter_mut().zip(&self.bodies) {
            *w = b.world(data);
        }
        if !self.cull.is_finite() || self.world.is_empty() {
            return;
        }
        // A bounding sphere's radius does not change as the body moves (taken at
        // construction); its centre is the axis's middle.
        for (bound, w) in self.bounds.iter_mut().zip(&self.world) {
            bound.0 = (w.a + w.b) * 0.5;
        }
        // The sphere around all bodies is only tested against obstacles.
        if let Against::Obstacles { .. } = self.against {
            let mut centre = Vector3::zeros();
            for bound in &self.bounds {
                centre += bound.0;
            }
            centre /= self.world.len() as f64;
            let radius = self
                .bounds
                .iter()
                .map(|(m, r)| (m - centre).norm() + r)
                .fold(0.0, f64::max);
            self.all = (centre, radius);
        }
    }

    /// σ, J and the closest pair for `ctx`, into `row` (n entries).
    fn compute(&mut self, ctx: &Context<'_>, row: &mut [f64]) -> f64 {
        self.soft_min(ctx.model, ctx.data, &ctx.shared.obstacles, row)
    }

    /// σ (the soft minimum over the pairs) and its row J (n entries) for the kinematics in
    /// `data`, with `live` the live obstacles: what the task evaluates, without a solver.
    /// Allocation-free.
    pub fn soft_min(
        &mut self,
        model: &Model,
        data: &Data,
        live: &ObstacleSet,
        row: &mut [f64],
    ) -> f64 {
        if self.is_empty(live) {
            // No obstacle at all (the default's live task until one is published): no body
            // needs placing, and σ is that of no pair.
            row.fill(0.0);
            self.closest = None;
            return f64::INFINITY;
        }
        self.place(data);
        // Out of `self` while `each_pair` borrows it (a move, not an allocation).
        let (mut wrenches, mut batch) = (
            std::mem::take(&mut self.wrenches),
            std::mem::take(&mut self.batch),
        );
        let mut acc = SoftMin::new(self.smoothing, &mut wrenches, &mut batch);
        self.each_pair(live, |k, body, other, fa, fb| {
            acc.add(k, body, other, fa, fb)
        });
        let (sigma, closest) = acc.finish(model, data, row);
        (self.wrenches, self.batch) = (wrenches, batch);
        self.closest = closest;
        sigma
    }

    /// An upper bound on how fast any of the task's pairs can close under joint rates `u`
    /// [m/s], with the bodies where the last evaluation placed them: a body's points move at
    /// most Σ_{j before its frame} |u_j|·ℓ_j, ℓ_j the farthest its capsule reaches from joint
    /// j's origin (its radius included; 1 for a prismatic joint), and a pair of bodies closes at
    /// most at the sum of its two speeds. For the braking envelope's look-ahead trigger: σ's row
    /// is the soft minimum's weighted mean, in which a pair a few s beyond the closest one
    /// hardly shows however fast it approaches. Allocation-free.
    pub fn closing_speed_bound(&self, model: &Model, data: &Data, u: &[f64]) -> f64 {
        let speed = |i: usize| -> f64 {
            let (c, frame) = (&self.world[i], self.bodies[i].frame);
            // The capsule's farthest point from o is within its bounding sphere: one root per
            // joint rather than two.
            let (centre, reach) = ((c.a + c.b) * 0.5, 0.5 * (c.b - c.a).norm() + c.radius);
            let joints = frame.min(u.len()).min(data.joint_origin.len());
            (0..joints)
                .map(|j| {
                    let lever = if model.joints[j].kind.is_rotational() {
                        (centre - data.joint_origin[j]).norm() + reach
                    } else {
                        1.0
                    };
                    u[j].abs() * lever
                })
                .sum()
        };
        const KEPT: usize = 32;
        let mut speeds = [0.0; KEPT];
        let mut fastest: f64 = 0.0;
        for (i, v) in (0..self.world.len()).map(|i| (i, speed(i))) {
            if let Some(slot) = speeds.get_mut(i) {
                *slot = v;
            }
            fastest = fastest.max(v);
        }
        match &self.against {
            // Each pair's two speeds, from the table (past its size: twice the fastest body).
            Against::Pairs(pairs) => pairs
                .iter()
                .map(|&(a, b)| match (speeds.get(a), speeds.get(b)) {
                    (Some(x), Some(y)) if a.max(b) < self.world.len() => x + y,
                    _ => 2.0 * fastest,
                })
                .fold(0.0, f64::max),
            Against::Plane(_) | Against::Obstacles { .. } => fastest,
        }
    }

    /// The true minimum over the pairs (not the soft one) for the kinematics in `data`, with
    /// `live` the live obstacles: for reports (`setik simulate`'s penetrations). Allocation-free.
    pub fn exact_min(&mut self, data: &Data, live: &ObstacleSet) -> Option<Closest> {
        self.place(data);
        let mut best: Option<Closest> = None;
        self.each_pair(live, |k, body, other, _, _| {
            if best.is_none_or(|b| k.distance < b.distance) {
                best = Some(Closest {
                    distance: k.distance,
                    body,
                    other,
                    point: k.on_body,
                });
            }
        });
        best
    }
}

/// Pairs the soft minimum holds back before weighting them ([`SoftMin`]).
const BATCH: usize = 32;

/// A pair waiting in [`SoftMin`]'s batch.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    k: Contact,
    body: usize,
    other: Other,
    fa: usize,
    fb: Option<usize>,
}

impl Default for Pending {
    fn default() -> Self {
        let zero = Vector3::zeros();
        Self {
            k: Contact {
                distance: f64::INFINITY,
                normal: zero,
                on_body: zero,
                on_other: zero,
            },
            body: 0,
            other: Other::Plane,
            fa: 0,
            fb: None,
        }
    }
}

/// The soft minimum of the pair distances and the weighted sum of their rows (log-sum-exp,
/// relative to the closest pair so nothing overflows). The rows are kept as wrenches on the
/// moving frames and turned into one row at the end.
///
/// Pairs are taken in batches of [`BATCH`]: a batch's closest pair is found first, and then only
/// the pairs within CUTOFF·s of the closest so far get an exponential and a wrench. Taken one
/// by one, every pair met before the closest would get both, and be scaled down to nothing
/// when the closest came. The default's tasks have 12 pairs each: one batch holds them all, so
/// exactly the pairs within CUTOFF·s of the true minimum count, whatever their order, and the
/// broad phase, which only leaves out pairs beyond that, changes nothing.
struct SoftMin<'w> {
    s: f64,
    /// The smallest distance so far.
    min: f64,
    /// Σ exp(−(d_i − min)/s) over the pairs kept.
    sum: f64,
    /// Σ w_i (n̂_i, p_i × n̂_i) on each pair's frame (and the opposite on the other body's).
    wrenches: &'w mut [Wrench],
    closest: Option<Closest>,
    /// The pairs held back: the first `pending` of [`BATCH`] slots, allocated with the task.
    batch: &'w mut [Pending],
    pending: usize,
}

impl<'w> SoftMin<'w> {
    fn new(s: f64, wrenches: &'w mut [Wrench], batch: &'w mut [Pending]) -> Self {
        wrenches.fill((Vector3::zeros(), Vector3::zeros()));
        Self {
            pending: 0,
            s,
            min: f64::INFINITY,
            sum: 0.0,
            wrenches,
            closest: None,
            batch,
        }
    }

    /// Take pair `k` of body `body` (on frame `fa`) against `other` (a body on frame `fb`, or
    /// fixed in the base frame).
    #[inline]
    fn add(&mut self, k: &Contact, body: usize, other: Other, fa: usize, fb: Option<usize>) {
        if !k.distance.is_finite() {
            return;
        }
        // Far beyond the closest so far: it would weigh nothing (nor will it, as the closest
        // only comes closer).
        if self.s > 0.0 && (k.distance - self.min) / self.s > CUTOFF {
            return;
        }
        if self.pending == self.batch.len() {
            self.flush();
        }
        // (Always a slot: the batch has BATCH of them.)
        if let Some(slot) = self.batch.get_mut(self.pending) {
            *slot = Pending {
                k: *k,
                body,
                other,
                fa,
                fb,
            };
            self.pending += 1;
        }
    }

    /// Weigh the batch: first its closest pair, then each pair against the closest so far.
    fn flush(&mut self) {
        let batch = &self.batch[..self.pending];
        let nearest = batch
            .iter()
            .min_by(|a, b| a.k.distance.total_cmp(&b.k.distance))
            .copied();
        if let Some(p) = nearest.filter(|p| p.k.distance < self.min) {
            // A new closest pair: rescale what was kept to its weight.
            let factor = if self.s > 0.0 && self.min.is_finite() {
                ((p.k.distance - self.min) / self.s).exp()
            } else {
                0.0
            };
            self.sum *= factor;
            for (f, tau) in self.wrenches.iter_mut() {
                *f *= factor;
                *tau *= factor;
            }
            self.min = p.k.distance;
            self.closest = Some(Closest {
                distance: p.k.distance,
                body: p.body,
                other: p.other,
                point: p.k.on_body,
            });
        }
        for p in &self.batch[..self.pending] {
            let d = p.k.distance;
            let w = if self.s > 0.0 {
                let x = (d - self.min) / self.s;
                if x > CUTOFF {
                    continue;
                }
                (-x).exp()
            } else if d == self.min && self.sum == 0.0 {
                1.0
            } else {
                continue;
            };
            self.sum += w;
            // d grows as the body's point moves along n̂ (and the other body's against it).
            let n = p.k.normal * w;
            if let Some((f, tau)) = self.wrenches.get_mut(p.fa) {
                *f += n;
                *tau += p.k.on_body.cross(&n);
            }
            if let Some((f, tau)) = p.fb.and_then(|fb| self.wrenches.get_mut(fb)) {
                *f -= n;
                *tau -= p.k.on_other.cross(&n);
            }
        }
        self.pending = 0;
    }

    /// σ and the closest pair; the row (n entries), normalised by the total weight.
    fn finish(mut self, model: &Model, data: &Data, row: &mut [f64]) -> (f64, Option<Closest>) {
        self.flush();
        row.fill(0.0);
        if self.sum <= 0.0 || !self.min.is_finite() {
            // No pair at all (no obstacle yet): nothing to keep away from.
            return (f64::INFINITY, None);
        }
        data.add_wrench_rates(model, self.wrenches, row);
        for r in row.iter_mut() {
            *r /= self.sum;
        }
        let sigma = if self.s > 0.0 {
            self.min - self.s * self.sum.ln()
        } else {
            self.min
        };
        (sigma, self.closest)
    }
}

/// σ and J of one distance task this step, shared by the task and its twin.
#[derive(Debug, Clone)]
pub(crate) struct Slot {
    id: usize,
    fresh: bool,
    sigma: f64,
    row: Vec<f64>,
    closest: Option<Closest>,
}

impl Kind for Distance {
    fn type_name(&self) -> &'static str {
        match self.against {
            Against::Plane(_) => "plane",
            Against::Obstacles { .. } => "obstacle_distance",
            Against::Pairs(_) => "self_collision",
        }
    }

    fn dim(&self) -> usize {
        1
    }

    fn describe(&self, _model: &Model) -> String {
        let mut links: Vec<&str> = self.bodies.iter().map(|b| b.link.as_str()).collect();
        links.dedup();
        let what = match &self.against {
            Against::Plane(h) => format!(
                "plane n = [{:.3}, {:.3}, {:.3}], offset {} m",
                h.normal.x, h.normal.y, h.normal.z, h.offset
            ),
            Against::Obstacles { fixed, live, .. } => format!(
                "{} fixed obstacle(s){}",
                fixed.len(),
                if *live { " + the live set" } else { "" }
            ),
            Against::Pairs(p) => format!("{} pair(s)", p.len()),
        };
        format!(
            "{}({}; {}; smoothing {} m{})",
            self.type_name(),
            links.join(", "),
            what,
            self.smoothing,
            if self.one_sided.is_some() {
                "; one-sided"
            } else {
                ""
            }
        )
    }

    fn check(&self, model: &Model) -> Result<(), TaskError> {
        for b in &self.bodies {
            if b.frame > model.dof() {
                return Err(TaskError::JointOutOfRange {
                    joint: b.frame,
                    dof: model.dof(),
                });
            }
        }
        Ok(())
    }

    fn reserve(&self, model: &Model, shared: &mut Shared) {
        if let Against::Obstacles {
            live: true,
            max_live,
            ..
        } = self.against
        {
            shared.obstacles.reserve(max_live);
        }
        if !shared.distance.iter().any(|s| s.id == self.cache_id) {
            shared.distance.push(Slot {
                id: self.cache_id,
                fresh: false,
                sigma: f64::NAN,
                row: vec![0.0; model.dof()],
                closest: None,
            });
        }
    }

    scalar_target_methods!();

    #[inline]
    fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>) {
        let row = out.jacobian.as_mut_slice();
        let slot = ctx
            .shared
            .distance
            .iter()
            .position(|s| s.id == self.cache_id && s.row.len() == row.len());
        let sigma = match slot {
            Some(i) if ctx.shared.distance[i].fresh => {
                let s = &ctx.shared.distance[i];
                row.copy_from_slice(&s.row);
                self.closest = s.closest;
                s.sigma
            }
            _ => {
                let sigma = self.compute(ctx, row);
                if let Some(i) = slot {
                    let s = &mut ctx.shared.distance[i];
                    s.row.copy_from_slice(row);
                    s.sigma = sigma;
                    s.closest = self.closest;
                    s.fresh = true;
                }
                sigma
            }
        };
        self.target.write(sigma, out);
        if let Some(ramp) = self.one_sided {
            let below = out.error[0];
            // (NaN too: not `> 0`.)
            if below.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                // Beyond the clearance (or no obstacle at all): no push, and no row that would
                // take a direction from the levels below.
                out.error[0] = 0.0;
                out.rate[0] = 0.0;
                out.jacobian.fill(0.0);
            } else if ramp > 0.0 && below < ramp {
                let w = below / ramp;
                for v in out.jacobian.iter_mut() {
                    *v *= w;
                }
            }
        }
    }
}

/// Mark the distance slots stale (a new step).
pub(crate) fn begin_step(slots: &mut [Slot]) {
    for s in slots {
        s.fresh = false;
    }
}
