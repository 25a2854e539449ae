//! Collision geometry (`setik::collision`) and the distance tasks (`setik::task::distance`)
//! against computations that share no formula with them:
//!
//! 1. signed distances and witness points: closed forms (spheres, sphere–capsule by projection,
//!    planes), nested coarse-to-fine sampling (capsule–capsule, capsule–box with the box's
//!    signed distance written here), and degenerate inputs;
//! 2. the 1×7 rows of `plane`, `obstacle_distance` and `self_collision` tasks on the Jaco²
//!    against central differences of their own value σ, plain and soft minimum;
//! 3. the soft minimum's bounds min − s·ln N ≤ σ ≤ min and its log-sum-exp value;
//! 4. the one-sided twin; 5. the live obstacle table and set (all-or-nothing updates).

mod common;
use common::{fk, jaco2};

use nalgebra::{DMatrix, Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use setik::collision::geometry::{
    capsule_capsule, capsule_cuboid, capsule_end_half_space, capsule_half_space,
};
use setik::collision::{
    Body, Capsule, Contact, Cuboid, HalfSpace, Obstacle, ObstacleSet, ObstacleTable, TableError,
    Update,
};
use setik::task::distance::{Against, Closest, Distance};
use setik::task::{Context, Rows, Shared};
use setik::{Data, Model, Task};

type V = Vector3<f64>;

// --- Test-local helpers (nothing of the crate's geometry) ------------------------------------

/// SplitMix64, written here so that the inputs depend on nothing of the crate.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn vec(&mut self, s: f64) -> V {
        V::new(self.range(-s, s), self.range(-s, s), self.range(-s, s))
    }
    fn unit(&mut self) -> V {
        self.vec(1.0).normalize()
    }
    /// A capsule centred within `spread` of the origin; one in ten is a sphere.
    fn capsule(&mut self, spread: f64) -> Capsule {
        let c = self.vec(spread);
        let half = if self.next() < 0.1 { 0.0 } else { 0.4 } * self.next();
        let d = self.unit() * half;
        seg(c - d, c + d, 0.15 * self.next())
    }
}

fn seg(a: V, b: V, radius: f64) -> Capsule {
    Capsule { a, b, radius }
}

fn cap(a: [f64; 3], b: [f64; 3], radius: f64) -> Capsule {
    seg(a.into(), b.into(), radius)
}

fn ball(c: [f64; 3], r: f64) -> Capsule {
    Capsule::sphere(c.into(), r)
}

fn cuboid(c: [f64; 3], rpy: [f64; 3], half: [f64; 3]) -> Cuboid {
    let rot = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    let pose = Isometry3::from_parts(Translation3::from(V::from(c)), rot);
    let half = half.into();
    Cuboid { pose, half }
}

fn plane(n: [f64; 3], offset: f64) -> HalfSpace {
    let normal = Unit::new_normalize(n.into());
    HalfSpace { normal, offset }
}

/// One case's checks, its description in every message.
struct Case(String);

impl Case {
    fn near(&self, tag: &str, got: f64, want: f64, tol: f64) {
        let (diff, what) = (got - want, &self.0);
        let why = format!("{what}: {tag}: got {got}, want {want}");
        assert!(diff.abs() <= tol, "{why} ({diff:e})");
    }

    /// What every contact must satisfy: finite, unit normal, on_body − on_other = distance · n̂,
    /// and each witness on its surface (`off_body`, `off_other` their distances from it).
    fn contact(&self, k: &Contact, off_body: f64, off_other: f64) {
        let vs = [k.normal, k.on_body, k.on_other];
        let finite = vs.iter().flatten().all(|x| x.is_finite());
        let what = &self.0;
        assert!(finite && k.distance.is_finite(), "{what}: {k:?}");
        self.near("|n̂|", k.normal.norm(), 1.0, 1e-12);
        let gap = k.on_body - k.on_other - k.normal * k.distance;
        self.near("on_body − on_other − d n̂", gap.norm(), 0.0, 1e-9);
        self.near("on_body off the body", off_body, 0.0, 1e-9);
        self.near("on_other off the obstacle", off_other, 0.0, 1e-9);
    }
}

/// Distance from `p` to the axis of `c` (by projection) minus its radius: 0 on its surface.
fn off(p: &V, c: &Capsule) -> f64 {
    let d = c.b - c.a;
    let t = ((p - c.a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
    let t = if t.is_finite() { t } else { 0.0 };
    (p - (c.a + d * t)).norm() - c.radius
}

/// The minimum of a convex function on [0, 1]: 33 samples, then the two cells around the best,
/// ten times (the bracket shrinks 16-fold each time). For a convex function the minimiser is
/// always within one cell of the best sample, so nothing is missed.
fn min_1d(f: impl Fn(f64) -> f64) -> f64 {
    const N: usize = 32;
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    let (mut best, mut arg) = (f64::INFINITY, 0.0);
    for _ in 0..10 {
        let step = (hi - lo) / N as f64;
        for i in 0..=N {
            let x = (lo + step * i as f64).min(1.0);
            let v = f(x);
            if v < best {
                (best, arg) = (v, x);
            }
        }
        (lo, hi) = ((arg - step).max(0.0), (arg + step).min(1.0));
    }
    best
}

fn along(c: &Capsule, t: f64) -> V {
    c.a + (c.b - c.a) * t
}

/// Capsule–capsule by sampling both axes: min over s of min over t of |p(s) − q(t)| (both
/// convex), minus the radii.
fn sampled_capsules(x: &Capsule, y: &Capsule) -> f64 {
    let axes = min_1d(|s| min_1d(|t| (along(x, s) - along(y, t)).norm()));
    axes - x.radius - y.radius
}

/// The box's signed distance, in box coordinates: |max(q, 0)| + min(max_i q_i, 0) with
/// q = |x| − h (exact inside and out, and convex).
fn box_sdf(p: &V, b: &Cuboid) -> f64 {
    let local = b.pose.rotation.inverse() * (p - b.pose.translation.vector);
    let q = local.abs() - b.half;
    q.sup(&V::zeros()).norm() + q.max().min(0.0)
}

/// Capsule–box by sampling the axis: min over t of the box's signed distance, minus the radius.
fn sampled_box(c: &Capsule, b: &Cuboid) -> f64 {
    min_1d(|t| box_sdf(&along(c, t), b)) - c.radius
}

/// The slope of `reference` when the body moves along n̂. The distance is 1-Lipschitz in a
/// translation of the body, so a slope of 1 means n̂ is its gradient (and points from the
/// obstacle to the body); it exists wherever the axes are apart.
fn slope_along_normal(k: &Contact, body: &Capsule, reference: impl Fn(&Capsule) -> f64) -> f64 {
    const EPS: f64 = 1e-5;
    let moved = |e: f64| seg(body.a + k.normal * e, body.b + k.normal * e, body.radius);
    (reference(&moved(EPS)) - reference(&moved(-EPS))) / (2.0 * EPS)
}

// --- 1. Distances and witness points ---------------------------------------------------------

/// Closed forms, 1e-9, 200 random cases each: sphere–sphere, sphere–capsule both ways (the
/// centre projected on the axis), capsule ends against planes. Overlaps (about half the
/// spheres) give minus the penetration depth.
#[test]
fn spheres_capsules_and_planes_match_closed_forms() {
    let mut rng = Rng(1);
    let mut overlaps = 0;
    for i in 0..200 {
        let s1 = Capsule::sphere(rng.vec(0.4), rng.range(0.0, 0.3));
        let s2 = Capsule::sphere(rng.vec(0.4), rng.range(0.0, 0.3));
        let k = capsule_capsule(&s1, &s2);
        let c = Case(format!("{i}: {s1:?} {s2:?}"));
        let gap = s1.a - s2.a;
        let want = gap.norm() - s1.radius - s2.radius;
        c.near("distance", k.distance, want, 1e-9);
        c.near("n̂", (k.normal - gap.normalize()).norm(), 0.0, 1e-9);
        c.contact(&k, off(&k.on_body, &s1), off(&k.on_other, &s2));
        overlaps += usize::from(k.distance < 0.0);

        let cap = rng.capsule(0.3);
        let s = Capsule::sphere(rng.vec(0.4), 0.3 * rng.next());
        let d = cap.b - cap.a;
        let t = ((s.a - cap.a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
        let foot = cap.a + d * if t.is_finite() { t } else { 0.0 };
        let want = (s.a - foot).norm() - s.radius - cap.radius;
        for (body, other, sign) in [(&s, &cap, 1.0), (&cap, &s, -1.0)] {
            let k = capsule_capsule(body, other);
            let c = Case(format!("{i}: sphere–capsule {body:?} {other:?}"));
            c.near("distance", k.distance, want, 1e-9);
            let n = (s.a - foot).normalize() * sign;
            c.near("n̂", (k.normal - n).norm(), 0.0, 1e-9);
            c.contact(&k, off(&k.on_body, body), off(&k.on_other, other));
        }

        // Planes: each end's height minus the radius; the capsule's is the lower end's.
        let h = plane(rng.unit().into(), rng.range(-0.3, 0.3));
        let body = rng.capsule(0.4);
        let height = |p: V| h.normal.dot(&p) - h.offset - body.radius;
        for t in [0.0, 0.37, 1.0] {
            let (p, k) = (along(&body, t), capsule_end_half_space(&body, t, &h));
            let c = Case(format!("{i}: {h:?}, end t = {t} of {body:?}"));
            c.near("distance", k.distance, height(p), 1e-9);
            c.near("n̂", (k.normal - *h.normal).norm(), 0.0, 1e-12);
            let off_plane = h.normal.dot(&k.on_other) - h.offset;
            c.contact(&k, (k.on_body - p).norm() - body.radius, off_plane);
        }
        let lowest = height(body.a).min(height(body.b));
        let k = capsule_half_space(&body, &h);
        Case(format!("{i}: {h:?}")).near("distance", k.distance, lowest, 1e-9);
    }
    assert!((20..=180).contains(&overlaps), "{overlaps}/200 overlapping");
}

/// Capsule–capsule against sampling of both axes, 1e-4, over 200 random pairs (overlapping
/// and apart, some spheres) and parallel/collinear ones; witnesses on both surfaces, and n̂ the
/// gradient of the sampled distance.
#[test]
fn capsule_capsule_matches_dense_sampling() {
    let mut rng = Rng(2);
    let x = cap([0.0; 3], [1.0, 0.0, 0.0], 0.1);
    let mut cases = vec![
        (x, cap([0.2, 0.3, 0.0], [0.7, 0.3, 0.0], 0.05)),
        (x, cap([1.5, 0.1, 0.0], [0.8, 0.1, 0.0], 0.05)),
        (x, cap([1.2, 0.0, 0.0], [2.0, 0.0, 0.0], 0.05)),
    ];
    for _ in 0..200 {
        cases.push((rng.capsule(0.3), rng.capsule(0.3)));
    }
    let mut overlaps = 0;
    for (i, (x, y)) in cases.iter().enumerate() {
        let k = capsule_capsule(x, y);
        let c = Case(format!("{i}: {x:?} vs {y:?}"));
        c.near("distance", k.distance, sampled_capsules(x, y), 1e-4);
        c.contact(&k, off(&k.on_body, x), off(&k.on_other, y));
        if k.distance + x.radius + y.radius > 0.02 {
            let slope = slope_along_normal(&k, x, |b| sampled_capsules(b, y));
            c.near("slope along n̂", slope, 1.0, 1e-4);
        }
        overlaps += usize::from(k.distance < 0.0);
    }
    assert!((20..=180).contains(&overlaps), "{overlaps}/203 overlapping");
}

/// Capsule–box against sampling of the axis with the box's own signed distance, 1e-4: 200
/// random rotated boxes (crossing and apart), then closed forms for a capsule parallel to a
/// face and one along the box's long axis through its centre.
#[test]
fn capsule_box_matches_dense_sampling() {
    let mut rng = Rng(3);
    let mut overlaps = 0;
    for i in 0..200 {
        let centre = rng.vec(0.3).into();
        let half = rng.vec(0.125).add_scalar(0.175).into();
        let b = cuboid(centre, rng.vec(3.1).into(), half);
        let body = rng.capsule(0.4);
        let k = capsule_cuboid(&body, &b);
        let c = Case(format!("{i}: {body:?} vs {b:?}"));
        c.near("distance", k.distance, sampled_box(&body, &b), 1e-4);
        // With the axis inside, the deepest point's face normal need not be normal to the
        // axis: on_body is then only within the body.
        let axis_gap = k.distance + body.radius;
        let within = if axis_gap > 0.0 { -1.0 } else { 0.0 };
        c.contact(
            &k,
            off(&k.on_body, &body).max(within),
            box_sdf(&k.on_other, &b),
        );
        if axis_gap > 0.02 {
            let slope = slope_along_normal(&k, &body, |s| sampled_box(s, &b));
            c.near("slope along n̂", slope, 1.0, 1e-4);
        }
        overlaps += usize::from(k.distance < 0.0);
    }
    assert!((20..=180).contains(&overlaps), "{overlaps}/200 overlapping");

    let b = cuboid([0.1, 0.2, 0.3], [0.4, -0.3, 1.1], [0.3, 0.2, 0.1]);
    let at = |x, y, z| b.pose.transform_point(&Point3::new(x, y, z)).coords;
    // Parallel to the top face, 0.2 above it, within its span.
    let body = seg(at(-0.2, 0.05, 0.3), at(0.25, -0.1, 0.3), 0.05);
    let (k, c) = (capsule_cuboid(&body, &b), Case("parallel".into()));
    c.near("distance", k.distance, 0.15, 1e-9);
    c.near("n̂", (k.normal - b.pose.rotation * V::z()).norm(), 0.0, 1e-9);
    c.contact(&k, off(&k.on_body, &body), box_sdf(&k.on_other, &b));
    // Along the box's x axis through its centre, beyond both faces: the deepest point is
    // 0.1 (the smallest half-extent) inside.
    let body = seg(at(-0.6, 0.0, 0.0), at(0.6, 0.0, 0.0), 0.05);
    let (k, c) = (capsule_cuboid(&body, &b), Case("centre".into()));
    c.near("distance", k.distance, -0.15, 1e-9);
}

/// Degenerate inputs give finite, consistent contacts with the exact distance: axes that
/// intersect, a sphere centred on the other's axis, collinear axes both ways, concentric
/// spheres, zero-length and zero-radius capsules, points at a box's centre and on its face.
#[test]
#[rustfmt::skip]
fn degenerate_inputs_give_finite_contacts() {
    let x = cap([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.1);
    let pairs = [
        ("crossing axes", x, cap([0.0, -1.0, 0.0], [0.0, 1.0, 0.0], 0.2), -0.3),
        ("sphere on the axis", ball([0.3, 0.0, 0.0], 0.1), x, -0.2),
        ("axis through a sphere", x, ball([0.3, 0.0, 0.0], 0.05), -0.15),
        ("collinear", x, cap([0.5, 0.0, 0.0], [2.0, 0.0, 0.0], 0.1), -0.2),
        ("collinear, opposed", x, cap([2.0, 0.0, 0.0], [-0.5, 0.0, 0.0], 0.1), -0.2),
        ("concentric spheres", ball([0.0; 3], 0.1), ball([0.0; 3], 0.2), -0.3),
        ("points", ball([0.0; 3], 0.0), ball([0.0, 0.3, 0.4], 0.0), 0.5),
        ("point on an axis", ball([0.2, 0.0, 0.0], 0.0), x, -0.1),
    ];
    for (what, a, b, want) in pairs {
        let (k, c) = (capsule_capsule(&a, &b), Case(what.into()));
        c.contact(&k, off(&k.on_body, &a), off(&k.on_other, &b));
        c.near("distance", k.distance, want, 1e-12);
    }
    // Box centred at (0.1, −0.2, 0.3), half-extents (0.3, 0.2, 0.1); plane z = 0.3.
    let (b, h) = (cuboid([0.1, -0.2, 0.3], [0.0; 3], [0.3, 0.2, 0.1]), plane([0.0, 0.0, 1.0], 0.3));
    let shapes = [
        ("point at the centre", ball([0.1, -0.2, 0.3], 0.0), -0.1),
        ("sphere at the centre", ball([0.1, -0.2, 0.3], 0.05), -0.15),
        ("sphere on a face", ball([0.4, -0.2, 0.3], 0.05), -0.05),
        ("zero-length outside", ball([0.1, -0.2, 0.8], 0.05), 0.35),
        ("axis through the centre", cap([0.1, -0.2, -0.7], [0.1, -0.2, 1.3], 0.05), -0.15),
    ];
    for (what, s, want) in shapes {
        let (k, c) = (capsule_cuboid(&s, &b), Case(what.into()));
        c.contact(&k, off(&k.on_body, &s).max(0.0), box_sdf(&k.on_other, &b));
        c.near("box distance", k.distance, want, 1e-12);
        let k = capsule_half_space(&s, &h);
        c.contact(&k, off(&k.on_body, &s), k.on_other.z - 0.3);
        c.near("plane distance", k.distance, s.a.z.min(s.b.z) - 0.3 - s.radius, 1e-12);
    }
}

// --- 2. Distance tasks on the Jaco² against finite differences --------------------------------

/// Uniform within the joint limits, in [−π, π] for the continuous joints.
fn random_q(model: &Model, rng: &mut Rng) -> Vec<f64> {
    let pi = std::f64::consts::PI;
    let mut q = Vec::new();
    for j in &model.joints {
        let limited = j.lower.is_finite();
        let (lo, hi) = if limited {
            (j.lower, j.upper)
        } else {
            (-pi, pi)
        };
        q.push(rng.range(lo, hi));
    }
    q
}

/// One capsule per link from its origin to the next joint's (the URDF's joint origins), and a
/// sphere at the hand; padding 0.01.
#[rustfmt::skip]
fn arm_bodies(model: &Model) -> Vec<Body> {
    [
        ("j2s7s300_link_2", [0.0, -0.205, 0.0], 0.045),
        ("j2s7s300_link_3", [0.0, 0.0, -0.205], 0.04),
        ("j2s7s300_link_4", [0.0, 0.2073, -0.0114], 0.035),
        ("j2s7s300_link_5", [0.0, 0.0, -0.10375], 0.035),
        ("j2s7s300_link_6", [0.0, 0.10375, 0.0], 0.035),
        ("j2s7s300_link_7", [0.0, 0.0, -0.16], 0.04),
        ("j2s7s300_end_effector", [0.0, 0.0, 0.0], 0.05),
    ]
    .iter()
    .map(|&(link, to, r)| Body::on_link(model, link, cap([0.0; 3], to, r), 0.01).unwrap())
    .collect()
}

/// Fixed: a sphere, a rotated box, a capsule and a wall (x ≥ 0.6); live: a sphere and a box.
#[rustfmt::skip]
fn obstacles() -> (Vec<Obstacle>, Vec<Obstacle>) {
    let fixed = vec![
        Obstacle::Capsule(ball([0.35, 0.25, 0.55], 0.1)),
        Obstacle::Cuboid(cuboid([0.0, -0.5, 0.35], [0.3, 0.2, 0.5], [0.1, 0.15, 0.2])),
        Obstacle::Capsule(cap([-0.45, 0.3, 0.2], [-0.3, 0.45, 0.8], 0.05)),
        Obstacle::HalfSpace(plane([-1.0, 0.0, 0.0], -0.6)),
    ];
    let live = vec![
        Obstacle::Capsule(ball([-0.2, -0.3, 0.9], 0.08)),
        Obstacle::Cuboid(cuboid([0.4, 0.4, 0.15], [0.0; 3], [0.1, 0.1, 0.1])),
    ];
    (fixed, live)
}

/// `fixed`, and the live set (4 slots) if `live`.
fn against(fixed: Vec<Obstacle>, live: bool) -> Against {
    let max_live = if live { 4 } else { 0 };
    Against::Obstacles {
        fixed,
        live,
        max_live,
    }
}

/// The tasks under test, smoothing `s`: a tilted table 5 cm below the base; the obstacles
/// (fixed and live); upper arm and forearm against the wrist and hand (non-adjacent links).
fn task(model: &Model, kind: &str, s: f64) -> Task {
    let against = match kind {
        "plane" => Against::Plane(plane([0.2, -0.1, 1.0], -0.05)),
        "obstacles" => against(obstacles().0, true),
        _ => Against::Pairs(vec![(0, 4), (0, 5), (0, 6), (1, 5), (1, 6), (2, 6)]),
    };
    Task::Distance(Distance::new(arm_bodies(model), against, s, 0))
}

fn inner(task: &Task) -> &Distance {
    match task {
        Task::Distance(d) => d,
        _ => unreachable!("a distance task"),
    }
}

/// The scratch of `tasks`, with the live obstacles in it if they have room.
fn shared_for(model: &Model, tasks: &[&Task]) -> Shared {
    let mut shared = Shared::for_tasks(model, tasks.iter().copied());
    if shared.obstacles.capacity() > 0 {
        shared.obstacles.copy_from(&obstacles().1).unwrap();
    }
    shared
}

/// What one evaluation wrote: value, error, feed-forward, row, closest pair.
struct Eval(f64, f64, f64, Vec<f64>, Option<Closest>);

/// Kinematics at `q` and `task.evaluate` in the current step of `shared` (no `begin_step`).
fn eval_in_step(task: &mut Task, model: &Model, q: &[f64], shared: &mut Shared) -> Eval {
    let (mut value, mut error, mut rate) = (f64::NAN, [f64::NAN], [f64::NAN]);
    let jacobian = &mut DMatrix::from_element(1, model.dof(), f64::NAN);
    let data = &fk(model, q);
    let (value, error, rate) = (&mut value, &mut error[..], &mut rate[..]);
    let mut rows = Rows {
        value,
        error,
        rate,
        jacobian,
    };
    let mut ctx = Context {
        model,
        data,
        q,
        shared,
    };
    task.evaluate(&mut ctx, &mut rows);
    let row = rows.jacobian.as_slice().to_vec();
    let closest = inner(task).closest();
    Eval(*rows.value, rows.error[0], rows.rate[0], row, closest)
}

/// A new step, one evaluation.
fn eval(task: &mut Task, model: &Model, q: &[f64], shared: &mut Shared) -> Eval {
    shared.begin_step();
    eval_in_step(task, model, q, shared)
}

fn same_pair(a: &Option<Closest>, b: &Option<Closest>) -> bool {
    let (Some(a), Some(b)) = (a, b) else {
        return false;
    };
    let same = a.body == b.body && a.other == b.other;
    same && (a.point - b.point).norm() < 1e-5
}

/// Whether the axis of some body is inside a box: there σ is flat or kinked and the row is not
/// its derivative (see `box_crossing_rows_are_the_derivative`).
fn axis_in_box(task: &Task, data: &Data) -> bool {
    let (fixed, live) = obstacles();
    let bodies = inner(task).bodies();
    let world: Vec<Capsule> = bodies.iter().map(|b| b.world(data)).collect();
    let inside = |w: &Capsule, o: &Obstacle| o.contact(w).distance + w.radius <= 0.0;
    let boxes: Vec<Obstacle> = fixed.into_iter().chain(live).collect();
    let boxes = boxes.iter().filter(|o| matches!(o, Obstacle::Cuboid(_)));
    let uses_boxes = matches!(inner(task).against(), Against::Obstacles { .. });
    uses_boxes
        && boxes
            .into_iter()
            .any(|o| world.iter().any(|w| inside(w, o)))
}

/// The row against central differences of the task's own σ (step 1e-7, tolerance 1e-6) at 200
/// seeded configurations within the limits. Samples whose closest pair or witness changes
/// within ±h, or with an axis inside a box, are skipped; at least 80% must be compared, and a
/// third of the rows must be nonzero (so that the check is not vacuous).
fn rows_match_differences(label: &str, mut task: Task, model: &Model, seed: u64) {
    const H: f64 = 1e-7;
    let mut shared = shared_for(model, &[&task]);
    let mut rng = Rng(seed);
    let (mut compared, mut nonzero, mut in_box, mut worst) = (0, 0, 0, 0.0_f64);
    'samples: for _ in 0..200 {
        let q = random_q(model, &mut rng);
        if axis_in_box(&task, &fk(model, &q)) {
            in_box += 1;
            continue;
        }
        let Eval(sigma, _, _, row, closest) = eval(&mut task, model, &q, &mut shared);
        assert!(sigma.is_finite() && row.iter().all(|v| v.is_finite()));
        let (mut fd, mut qp) = (vec![0.0; q.len()], q.clone());
        for i in 0..q.len() {
            qp[i] = q[i] + H;
            let plus = eval(&mut task, model, &qp, &mut shared);
            qp[i] = q[i] - H;
            let minus = eval(&mut task, model, &qp, &mut shared);
            qp[i] = q[i];
            if !same_pair(&plus.4, &closest) || !same_pair(&minus.4, &closest) {
                continue 'samples;
            }
            fd[i] = (plus.0 - minus.0) / (2.0 * H);
        }
        let err = (0..q.len())
            .map(|i| (row[i] - fd[i]).abs())
            .fold(0.0, f64::max);
        let why = format!("|J − FD| = {err:e}\n J = {row:?}\nFD = {fd:?}");
        let at = format!("{label} at q = {q:?}, σ = {sigma}, {closest:?}");
        assert!(err <= 1e-6, "{at}: {why}");
        (worst, compared) = (worst.max(err), compared + 1);
        nonzero += usize::from(row.iter().any(|v| v.abs() > 1e-3));
    }
    eprintln!("{label}: {compared}/200 compared ({in_box} in a box), worst {worst:.1e}");
    assert!(compared >= 160, "{label}: only {compared}/200 compared");
    assert!(nonzero * 3 >= compared, "{label}: {nonzero} nonzero rows");
}

#[test]
fn distance_rows_match_finite_differences() {
    let model = jaco2();
    for (i, kind) in ["plane", "obstacles", "self"].into_iter().enumerate() {
        for s in [0.0, 0.005] {
            let label = format!("{kind}, s = {s}");
            rows_match_differences(&label, task(&model, kind, s), &model, 10 + i as u64);
        }
    }
}

/// A capsule whose axis crosses a box (found by `distance_rows_match_finite_differences`, which
/// skips such samples). The depth along the axis is then flat: an axis through a slab is as deep
/// wherever it crosses the mid-plane, so no normal is the gradient there (the distance's
/// derivative along the slab's normal is 0). What the task needs is a push-out direction that
/// does not flip: `capsule_cuboid` takes the middle of the deepest stretch of the axis, which
/// moves continuously with the capsule, so the normal keeps its sign as the capsule moves 1 mm
/// at a time. (It used to take wherever the search stopped: n̂_z went −1, 1, 1, −1, ...)
#[test]
fn box_crossing_normal_does_not_flip() {
    let b = cuboid([0.0; 3], [0.0; 3], [0.3, 0.3, 0.05]);
    let shifted = |dz: f64| cap([0.02, 0.01, dz - 0.2], [-0.01, 0.03, dz + 0.25], 0.02);
    let normals: Vec<f64> = (0..8)
        .map(|i| capsule_cuboid(&shifted(1e-3 * i as f64), &b).normal.z)
        .collect();
    let c = Case(format!("slab, n̂_z {normals:?}"));
    let k = capsule_cuboid(&shifted(0.0), &b);
    c.near("distance", k.distance, -0.07, 1e-9);
    assert!(
        normals.iter().all(|z| *z == normals[0] && z.abs() == 1.0),
        "{}: n̂ flips or is not the slab's normal",
        c.0
    );
    // The axis mostly above the mid-plane: pushed out through the top face.
    let up = capsule_cuboid(&cap([0.0, 0.0, -0.06], [0.0, 0.0, 0.3], 0.02), &b);
    assert_eq!(
        up.normal.z, 1.0,
        "an axis mostly above the mid-plane: {up:?}"
    );
}

// --- 3. The soft minimum ---------------------------------------------------------------------

/// Every pair distance of the task as it counts them (a half-space once per capsule end, by
/// this file's formula), and the exact minimum via `Obstacle::contact` at `Body::world`.
fn pairs_of(task: &Task, data: &Data) -> (Vec<f64>, f64) {
    let bodies = inner(task).bodies();
    let world: Vec<Capsule> = bodies.iter().map(|b| b.world(data)).collect();
    let (mut all, mut exact) = (Vec::new(), f64::INFINITY);
    let (fixed, live) = obstacles();
    if let Against::Pairs(pairs) = inner(task).against() {
        for &(i, j) in pairs {
            all.push(sampled_capsules(&world[i], &world[j]));
            let k = Obstacle::Capsule(world[j]).contact(&world[i]);
            exact = exact.min(k.distance);
        }
        return (all, exact);
    }
    for o in fixed.iter().chain(&live) {
        for w in &world {
            let d = o.contact(w).distance;
            exact = exact.min(d);
            match o {
                Obstacle::HalfSpace(h) => {
                    let height = |p: V| h.normal.dot(&p) - h.offset - w.radius;
                    all.extend([height(w.a), height(w.b)]);
                }
                _ => all.push(d),
            }
        }
    }
    (all, exact)
}

/// With s > 0: σ ≤ the exact minimum, σ ≥ min − s·ln N (N the task's pairs), and σ is the
/// log-sum-exp of the pair distances; with s = 0, σ is the minimum (1e-12). Over random
/// configurations, and k equidistant spheres, where σ = d − s·ln k attains the bound.
#[test]
fn soft_minimum_is_a_tight_lower_bound() {
    let model = jaco2();
    let mut rng = Rng(40);
    let mut lowered = 0;
    for sample in 0..100 {
        let q = random_q(&model, &mut rng);
        for (kind, s) in [0.0, 0.005, 0.05]
            .map(|s| [("obstacles", s), ("self", s)])
            .concat()
        {
            let mut task = task(&model, kind, s);
            let mut shared = shared_for(&model, &[&task]);
            let sigma = eval(&mut task, &model, &q, &mut shared).0;
            let (all, min) = pairs_of(&task, &fk(&model, &q));
            let what = format!("{sample}, {kind}, s = {s}: σ = {sigma}, min = {min}");
            let c = Case(what.clone());
            if s == 0.0 {
                c.near("σ", sigma, min, 1e-12);
                continue;
            }
            let bound = min - s * (all.len() as f64).ln();
            assert!(sigma <= min + 1e-12, "{what}: above the minimum");
            assert!(
                sigma >= bound - 1e-12,
                "{what}: below min − s ln N = {bound}"
            );
            let sum: f64 = all.iter().map(|d| (-(d - min) / s).exp()).sum();
            c.near("log-sum-exp", sigma, min - s * sum.ln(), 1e-9);
            lowered += usize::from(min - sigma > 1e-4);
        }
    }
    assert!(lowered >= 20, "smoothing lowered σ in {lowered} cases only");

    // k spheres at distance 0.1 from the hand sphere, around it.
    let q = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88];
    let hand = arm_bodies(&model).pop().unwrap();
    let w = hand.world(&fk(&model, &q));
    for k in [1, 3, 7] {
        let around = |i: usize| {
            let (p, y) = (0.3 * i as f64, 0.9 * i as f64);
            let dir = UnitQuaternion::from_euler_angles(0.0, p, y) * V::x();
            let centre = w.a + dir * (w.radius + 0.12);
            Obstacle::Capsule(Capsule::sphere(centre, 0.02))
        };
        let against = against((0..k).map(around).collect(), false);
        let hand = vec![hand.clone()];
        let mut task = Task::Distance(Distance::new(hand, against, 0.01, 0));
        let mut shared = shared_for(&model, &[&task]);
        let sigma = eval(&mut task, &model, &q, &mut shared).0;
        let want = 0.1 - 0.01 * (k as f64).ln();
        Case(format!("{k} equidistant spheres")).near("σ", sigma, want, 1e-12);
    }
}

// --- 4. The one-sided twin -------------------------------------------------------------------

/// Below the clearance the twin's error is clearance − σ and its row is the set-based task's,
/// weighted by min(1, (clearance − σ)/ramp) so that it fades in; at or above it, error and row
/// are zero; its feed-forward is 0 and its value σ. In both
/// orders within a step (the twin copying, or computing, the shared σ and J), and alone.
#[test]
fn twin_acts_only_below_its_clearance() {
    const CLEARANCE: f64 = 0.1;
    const RAMP: f64 = 0.03;
    let model = jaco2();
    let mut base = task(&model, "obstacles", 0.005);
    let mut twin = Task::Distance(inner(&base).twin(CLEARANCE, RAMP).unwrap());
    let mut rng = Rng(50);
    let mut active = 0;
    for sample in 0..200 {
        let q = random_q(&model, &mut rng);
        let mut shared = shared_for(&model, &[&base, &twin]);
        let set_first = eval(&mut base, &model, &q, &mut shared);
        let twin_second = eval_in_step(&mut twin, &model, &q, &mut shared);
        let twin_first = eval(&mut twin, &model, &q, &mut shared);
        let set_second = eval_in_step(&mut base, &model, &q, &mut shared);
        let mut alone = shared_for(&model, &[&twin]);
        let twin_alone = eval(&mut twin, &model, &q, &mut alone);
        let Eval(sigma, _, _, row, _) = set_first;
        assert!(set_second.0 == sigma && set_second.3 == row, "{sample}");
        let evals = [twin_second, twin_first, twin_alone];
        for (e, how) in evals.into_iter().zip(["copying", "computing", "alone"]) {
            let c = Case(format!("{sample}, twin {how}: σ = {sigma}"));
            let Eval(value, error, rate, twin_row, _) = e;
            assert!(value == sigma && rate == 0.0, "{}", c.0);
            if sigma < CLEARANCE {
                c.near("error", error, CLEARANCE - sigma, 1e-15);
                let w = ((CLEARANCE - sigma) / RAMP).min(1.0);
                for (t, r) in twin_row.iter().zip(&row) {
                    c.near("row", *t, w * r, 1e-15);
                }
            } else {
                let zero = twin_row.iter().all(|v| *v == 0.0);
                assert!(error == 0.0 && zero, "{}: {error}, {twin_row:?}", c.0);
            }
        }
        active += usize::from(sigma < CLEARANCE);
    }
    assert!((20..=180).contains(&active), "{active}/200 active");
}

// --- 5. The live obstacle table and set ------------------------------------------------------

fn sphere_at(x: f64) -> Obstacle {
    Obstacle::Capsule(ball([x, 0.0, 0.0], 0.1))
}

fn put(ns: &str, id: i32, x: f64) -> Update {
    let (ns, obstacle) = (ns.into(), sphere_at(x));
    Update::Put { ns, id, obstacle }
}

fn delete(ns: &str, id: i32) -> Update {
    let ns = ns.into();
    Update::Delete { ns, id }
}

/// Put adds (in order) or replaces in place by (ns, id), Delete removes one (absent is fine),
/// DeleteAll empties; a batch whose result exceeds max is refused with Full and changes
/// nothing, even after valid updates in it; one over max only midway is accepted.
#[test]
fn obstacle_table_applies_marker_updates_all_or_nothing() {
    let k = |ns: &str, id, x| (ns.to_string(), id, sphere_at(x));
    let mut t = ObstacleTable::new(3);
    let batch = vec![put("a", 1, 1.0), put("a", 2, 2.0), put("b", 1, 3.0)];
    t.apply(batch).unwrap();
    assert_eq!(
        t.entries(),
        [k("a", 1, 1.0), k("a", 2, 2.0), k("b", 1, 3.0)]
    );
    t.apply(vec![put("b", 1, 4.0), put("a", 1, 5.0)]).unwrap();
    assert_eq!(
        t.entries(),
        [k("a", 1, 5.0), k("a", 2, 2.0), k("b", 1, 4.0)]
    );
    t.apply(vec![delete("a", 2), delete("c", 9)]).unwrap();
    assert_eq!(t.entries(), [k("a", 1, 5.0), k("b", 1, 4.0)]);

    let before = t.clone();
    let mut batch = vec![delete("a", 1)];
    batch.extend((1..=3).map(|i| put("c", i, 5.0 + f64::from(i))));
    let full = TableError::Full { wanted: 4, max: 3 };
    assert_eq!(t.apply(batch), Err(full));
    assert_eq!(t, before, "a refused batch leaves the table unchanged");
    let batch = vec![put("c", 1, 6.0), put("c", 2, 7.0), delete("b", 1)];
    t.apply(batch).unwrap();
    assert_eq!(
        t.entries(),
        [k("a", 1, 5.0), k("c", 1, 6.0), k("c", 2, 7.0)]
    );
    let (set, entries) = (t.set(), t.entries());
    let shapes: Vec<Obstacle> = entries.iter().map(|e| e.2).collect();
    assert!(set.capacity() >= 3 && set.shapes() == shapes);

    t.apply(vec![Update::DeleteAll, put("d", 0, 9.0)]).unwrap();
    assert_eq!(t.entries(), [k("d", 0, 9.0)]);
    t.apply(vec![Update::DeleteAll]).unwrap();
    assert!(t.is_empty() && t.set().is_empty());
}

/// `copy_from` refuses more shapes than the capacity, leaving the set and its capacity
/// unchanged; `swap` exchanges the contents.
#[test]
fn obstacle_set_copy_respects_capacity() {
    let mut s = ObstacleSet::with_capacity(2);
    let cap = s.capacity();
    let sphere = |x: usize, r| Obstacle::Capsule(ball([x as f64, 0.0, 0.0], r));
    let first: Vec<Obstacle> = (0..cap).map(|i| sphere(i, 0.1)).collect();
    s.copy_from(&first).unwrap();
    let too_many: Vec<Obstacle> = (0..=cap).map(|i| sphere(i, 0.2)).collect();
    assert_eq!(s.copy_from(&too_many), Err((cap + 1, cap)));
    assert!(s.shapes() == first && s.capacity() == cap);
    let mut other = ObstacleSet::with_capacity(cap);
    other.copy_from(&too_many[..1]).unwrap();
    s.swap(&mut other);
    assert!(s.shapes() == &too_many[..1] && other.shapes() == first);
}
