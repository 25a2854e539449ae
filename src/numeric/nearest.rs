//! The nearest point of a polytope: x* = argmin ½‖x − c‖² subject to gₖ·x ≤ hₖ (general rows)
//! and lo ≤ x ≤ hi (a box), exactly, by the dual active-set method of Goldfarb and Idnani
//! (1983, "A numerically stable dual method for solving strictly convex quadratic programs")
//! with the identity as Hessian.
//!
//! # Why not alternating projections
//! The braking envelope's steering (`controller/steer.rs`) first used Dykstra's alternating
//! projections, which converge to this point but only linearly, at a rate set by the angle
//! between the sets. Two safety tasks on opposite sides of a link (a wrist wedged between the
//! table and an obstacle: rows at cos = −0.96) left it 2 % short of the intersection after 60
//! sweeps, so a command that existed was reported as none, and the fallback let both tasks sink
//! 0.3 µm a tick for seconds (issue 17, seed 79451 of the 10⁴ obstacle rollouts). The dual
//! method ends in finitely many steps with the exact point or a proof that the set is empty.
//!
//! # The method
//! Start at the unconstrained minimum x = c with no active constraint. While some constraint p
//! is violated (the most violated first), move x along z, the part of g_p orthogonal to the
//! active normals N, which keeps every active constraint where it is and reduces p's violation;
//! the multipliers follow, λ_p rising and the active ones changing by −t·r with
//! r = (NᵀN)⁻¹Nᵀg_p. The step t is the smaller of the full step, which makes p active, and the
//! one that brings an active multiplier to zero, which drops that constraint. If g_p lies in the
//! span of N (z = 0) and no multiplier can be dropped, no point satisfies p with the active
//! set: the polytope is empty. Every x on the way is the nearest point of c under the active
//! constraints, and x = c − Σ λₖ gₖ with λ ≥ 0 holds throughout (the dual is feasible, hence
//! the name).
//!
//! At most n constraints are active (their normals stay independent), so NᵀN is at most n×n
//! and is factorised afresh at each step: for the 7 joints of a Jaco² that costs less than
//! keeping factors up to date would save.
//!
//! Allocation-free after [`Nearest::new`].

/// Why no point was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoPoint {
    /// The constraints have no common point (to rounding).
    Empty,
    /// The iteration bound was reached (degenerate rounding; not met in the tests).
    Stalled,
}

/// A violation below this, relative to 1 + |h|, counts as satisfied (rounding).
const FEASIBLE: f64 = 1e-12;

/// g_p counts as in the span of the active normals when the part of it orthogonal to them has
/// less than this share of its squared length (an angle of 10⁻⁵ rad). Smaller, nearly dependent
/// normals enter the active set, NᵀN loses its rank to rounding and the step is NaN: a
/// half-space row 10⁻⁸ off a box axis did that in one of 10⁴ rollouts.
const DEPENDENT: f64 = 1e-10;

/// Scratch for problems in n variables.
#[derive(Debug, Clone)]
pub struct Nearest {
    n: usize,
    /// Active constraints: index (rows first, then the box's 2n: upper bound of x_i at
    /// rows + 2i, lower at rows + 2i + 1) and multiplier.
    active: Vec<(usize, f64)>,
    /// NᵀN, then its Cholesky factor (row-major, n×n).
    gram: Vec<f64>,
    /// Nᵀg_p, then r.
    r: Vec<f64>,
    z: Vec<f64>,
}

/// The constraints of one problem.
#[derive(Debug, Clone, Copy)]
pub struct Polytope<'a> {
    /// The general rows gₖ, row-major (rows × n).
    pub rows: &'a [f64],
    /// hₖ, one per row.
    pub offsets: &'a [f64],
    /// The box.
    pub lo: &'a [f64],
    /// The box.
    pub hi: &'a [f64],
}

/// One constraint's normal: a general row, or ±1 on one axis (the box).
#[derive(Debug, Clone, Copy)]
enum Normal<'a> {
    Row(&'a [f64]),
    Axis(usize, f64),
}

impl Normal<'_> {
    fn dot(self, v: &[f64]) -> f64 {
        match self {
            Normal::Row(g) => dot(g, v),
            Normal::Axis(i, s) => s * v[i],
        }
    }

    fn dot_normal(self, other: Normal<'_>) -> f64 {
        match (self, other) {
            (Normal::Row(g), o) => o.dot(g),
            (Normal::Axis(i, s), Normal::Row(g)) => s * g[i],
            (Normal::Axis(i, s), Normal::Axis(j, t)) => {
                if i == j {
                    s * t
                } else {
                    0.0
                }
            }
        }
    }

    /// v += s·g.
    fn add_to(self, s: f64, v: &mut [f64]) {
        match self {
            Normal::Row(g) => {
                for (v, g) in v.iter_mut().zip(g) {
                    *v += s * g;
                }
            }
            Normal::Axis(i, t) => v[i] += s * t,
        }
    }

    fn norm2(self) -> f64 {
        self.dot_normal(self)
    }
}

impl Polytope<'_> {
    /// Constraints in all: the rows, then the box's 2n (upper bound of x_i at rows + 2i,
    /// lower at rows + 2i + 1).
    fn count(&self, n: usize) -> usize {
        self.offsets.len() + 2 * n
    }

    /// Constraint k: its normal g and offset h (g·x ≤ h).
    fn constraint(&self, k: usize, n: usize) -> (Normal<'_>, f64) {
        let rows = self.offsets.len();
        if k < rows {
            (Normal::Row(&self.rows[k * n..(k + 1) * n]), self.offsets[k])
        } else {
            let i = (k - rows) / 2;
            if (k - rows) % 2 == 0 {
                (Normal::Axis(i, 1.0), self.hi[i])
            } else {
                (Normal::Axis(i, -1.0), -self.lo[i])
            }
        }
    }

    /// g·x − h for constraint k.
    fn violation(&self, k: usize, n: usize, x: &[f64]) -> f64 {
        let (g, h) = self.constraint(k, n);
        g.dot(x) - h
    }

    /// Whether constraint k's violation at `x` is rounding only.
    fn satisfied(&self, k: usize, n: usize, x: &[f64]) -> bool {
        let (g, h) = self.constraint(k, n);
        g.dot(x) - h <= FEASIBLE * (1.0 + h.abs())
    }
}

impl Nearest {
    /// Scratch for n variables.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            active: Vec::with_capacity(n),
            gram: vec![0.0; n * n],
            r: vec![0.0; n],
            z: vec![0.0; n],
        }
    }

    /// Move `x` (c on entry) to the nearest point of `poly`. On error `x` is the last point
    /// reached, which satisfies the constraints active then but not every constraint, or is
    /// not finite ([`NoPoint::Stalled`]).
    ///
    /// # Errors
    /// [`NoPoint::Empty`] when no point satisfies every constraint; [`NoPoint::Stalled`] when
    /// rounding stopped the method (a step that is not finite, or the iteration bound).
    pub fn solve(&mut self, x: &mut [f64], poly: &Polytope<'_>) -> Result<(), NoPoint> {
        let n = self.n;
        debug_assert_eq!(x.len(), n);
        debug_assert_eq!(poly.rows.len(), poly.offsets.len() * n);
        self.active.clear();
        let total = poly.count(n);
        // Each step adds a constraint or drops one; a bound well above what finite
        // termination needs guards against rounding cycles.
        let mut budget = 8 * (total + n) + 16;
        loop {
            // The most violated constraint, as a distance (violation over the normal's length).
            let mut p = None;
            let mut worst = 0.0;
            for k in 0..total {
                if self.active.iter().any(|&(a, _)| a == k) || poly.satisfied(k, n, x) {
                    continue;
                }
                let (g, h) = poly.constraint(k, n);
                let v = (g.dot(x) - h) / g.norm2().sqrt().max(f64::MIN_POSITIVE);
                if v > worst {
                    worst = v;
                    p = Some(k);
                }
            }
            let Some(p) = p else {
                return match x.iter().all(|v| v.is_finite()) {
                    true => Ok(()),
                    false => Err(NoPoint::Stalled),
                };
            };
            let (g, _) = poly.constraint(p, n);
            let gg = g.norm2();
            let mut lambda_p = 0.0;
            loop {
                budget = budget.checked_sub(1).ok_or(NoPoint::Stalled)?;
                self.directions(poly, g);
                let zz = dot(&self.z, &self.z);
                // The dual step: the first active multiplier to reach zero.
                let mut drop: Option<(usize, f64)> = None;
                for (j, &(_, l)) in self.active.iter().enumerate() {
                    let r = self.r[j];
                    if r > 0.0 && drop.is_none_or(|(_, best)| l / r < best) {
                        drop = Some((j, l / r));
                    }
                }
                // The primal step, unless g_p is in the span of the active normals (n of them
                // span everything).
                if !zz.is_finite() {
                    return Err(NoPoint::Stalled);
                }
                let dependent = zz <= DEPENDENT * gg || self.active.len() == n;
                let full = (!dependent).then(|| poly.violation(p, n, x) / zz);
                let (t, add) = match (full, drop) {
                    (None, None) => return Err(NoPoint::Empty),
                    (Some(f), Some((_, d))) => (f.min(d), f <= d),
                    (Some(f), None) => (f, true),
                    (None, Some((_, d))) => (d, false),
                };
                if !t.is_finite() {
                    return Err(NoPoint::Stalled);
                }
                if !dependent {
                    for (x, z) in x.iter_mut().zip(&self.z) {
                        *x -= t * z;
                    }
                }
                for (j, (_, l)) in self.active.iter_mut().enumerate() {
                    *l = (*l - t * self.r[j]).max(0.0);
                }
                lambda_p += t;
                if add {
                    self.active.push((p, lambda_p));
                    break;
                }
                if let Some((j, _)) = drop {
                    self.active.remove(j);
                }
            }
        }
    }

    /// r = (NᵀN)⁻¹Nᵀg and z = g − N r for the active normals N: the multipliers' rates and
    /// the part of g orthogonal to N.
    fn directions(&mut self, poly: &Polytope<'_>, g: Normal<'_>) {
        let n = self.n;
        let k = self.active.len();
        for a in 0..k {
            let (ga, _) = poly.constraint(self.active[a].0, n);
            self.r[a] = ga.dot_normal(g);
            for b in 0..=a {
                let (gb, _) = poly.constraint(self.active[b].0, n);
                let v = ga.dot_normal(gb);
                self.gram[a * n + b] = v;
                self.gram[b * n + a] = v;
            }
        }
        cholesky_solve(&mut self.gram, n, k, &mut self.r[..k]);
        self.z.fill(0.0);
        g.add_to(1.0, &mut self.z);
        for a in 0..k {
            let (ga, _) = poly.constraint(self.active[a].0, n);
            ga.add_to(-self.r[a], &mut self.z);
        }
    }
}

/// Solve A y = b in place for the k×k leading block of the row-major n-wide `a` (symmetric
/// positive definite: the active normals are independent), overwriting `a` with its factor.
fn cholesky_solve(a: &mut [f64], n: usize, k: usize, b: &mut [f64]) {
    for i in 0..k {
        for j in 0..=i {
            let mut s = a[i * n + j];
            for p in 0..j {
                s -= a[i * n + p] * a[j * n + p];
            }
            a[i * n + j] = if i == j {
                s.max(f64::MIN_POSITIVE).sqrt()
            } else {
                s / a[j * n + j]
            };
        }
    }
    for i in 0..k {
        let mut s = b[i];
        for p in 0..i {
            s -= a[i * n + p] * b[p];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..k).rev() {
        let mut s = b[i];
        for p in i + 1..k {
            s -= a[p * n + i] * b[p];
        }
        b[i] = s / a[i * n + i];
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// xorshift64*, uniform in [−1, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let u = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11;
            u as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    /// The optimality conditions of x for c: feasible, and c − x a non-negative combination of
    /// the normals of constraints tight at x (the solver's active set and multipliers).
    fn check_kkt(s: &Nearest, c: &[f64], x: &[f64], poly: &Polytope<'_>) {
        let n = c.len();
        for k in 0..poly.count(n) {
            assert!(
                poly.violation(k, n, x) < 1e-9,
                "constraint {k} violated by {}",
                poly.violation(k, n, x)
            );
        }
        // x = c − Σ λ g with λ ≥ 0 over the active set, each active constraint tight.
        let mut back = x.to_vec();
        for &(a, l) in &s.active {
            assert!(l >= 0.0);
            assert!(poly.violation(a, n, x).abs() < 1e-9, "active {a} not tight");
            poly.constraint(a, n).0.add_to(l, &mut back);
        }
        for (b, c) in back.iter().zip(c) {
            assert!((b - c).abs() < 1e-9, "stationarity: {b} against {c}");
        }
    }

    #[test]
    fn random_polytopes_give_the_point_the_optimality_conditions_name() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let n = 7;
        let mut solver = Nearest::new(n);
        let (mut solved, mut empty) = (0, 0);
        for _ in 0..2000 {
            let m = 1 + (rng.next().abs() * 10.0) as usize;
            let rows: Vec<f64> = (0..m * n).map(|_| rng.next()).collect();
            let offsets: Vec<f64> = (0..m).map(|_| 0.3 * rng.next()).collect();
            let lo: Vec<f64> = (0..n).map(|_| -0.5 + 0.2 * rng.next()).collect();
            let hi: Vec<f64> = lo.iter().map(|l| l + 0.1 + rng.next().abs()).collect();
            let c: Vec<f64> = (0..n).map(|_| 2.0 * rng.next()).collect();
            let poly = Polytope {
                rows: &rows,
                offsets: &offsets,
                lo: &lo,
                hi: &hi,
            };
            let mut x = c.clone();
            match solver.solve(&mut x, &poly) {
                Ok(()) => {
                    check_kkt(&solver, &c, &x, &poly);
                    solved += 1;
                }
                Err(NoPoint::Empty) => {
                    // No random point of the box satisfies every row.
                    for _ in 0..200 {
                        let y: Vec<f64> = lo
                            .iter()
                            .zip(&hi)
                            .map(|(l, h)| l + (h - l) * 0.5 * (1.0 + rng.next()))
                            .collect();
                        let ok = (0..m)
                            .all(|k| dot(&rows[k * n..(k + 1) * n], &y) <= offsets[k] + 1e-12);
                        assert!(!ok, "called empty, but {y:?} is inside");
                    }
                    empty += 1;
                }
                Err(NoPoint::Stalled) => panic!("stalled"),
            }
        }
        assert!(solved > 500 && empty > 50, "{solved} solved, {empty} empty");
    }

    /// Two half-spaces at cos = −0.96, both asking more than the command has (the wedge of
    /// seed 79451), with a box around it: exact where 60 Dykstra sweeps stopped 2 % short.
    #[test]
    fn nearly_opposed_half_spaces_meet_exactly() {
        let n = 2;
        let angle = (-0.96f64).acos();
        let rows = [1.0, 0.0, angle.cos(), angle.sin()];
        let offsets = [-1e-3, -1e-3];
        let (lo, hi) = ([-0.05, -0.05], [0.05, 0.05]);
        let poly = Polytope {
            rows: &rows,
            offsets: &offsets,
            lo: &lo,
            hi: &hi,
        };
        let mut solver = Nearest::new(n);
        let c = [0.0, 0.0];
        let mut x = c;
        solver.solve(&mut x, &poly).unwrap();
        check_kkt(&solver, &c, &x, &poly);
        assert_eq!(solver.active.len(), 2, "both half-spaces tight");
        // Exactly opposed and asking too much: no point.
        let rows = [1.0, 0.0, -1.0, 0.0];
        let poly = Polytope {
            rows: &rows,
            ..poly
        };
        let mut x = c;
        assert_eq!(solver.solve(&mut x, &poly), Err(NoPoint::Empty));
    }

    /// Rows a hair off each other and off the box's axes, as a distance row along one joint
    /// is beside that joint's box side: a finite point that meets the optimality conditions,
    /// never NaN (10⁻¹⁴ as the dependence tolerance let such a pair into the active set).
    #[test]
    fn nearly_dependent_normals_give_a_finite_point() {
        let mut rng = Rng(0x1234_5678_9abc_def1);
        let n = 7;
        let mut solver = Nearest::new(n);
        let (mut solved, mut empty, mut stalled) = (0, 0, 0);
        for k in 0..3000 {
            let tiny = [1e-6, 1e-8, 1e-10, 1e-12][k % 4];
            let m = 4;
            let mut rows = vec![0.0; m * n];
            // Row 0 a box axis tilted by `tiny`, row 1 row 0 tilted again, rows 2–3 random.
            rows[k % n] = 1.0;
            for v in rows[..n].iter_mut() {
                *v += tiny * rng.next();
            }
            for i in 0..n {
                rows[n + i] = rows[i] + tiny * rng.next();
            }
            for v in rows[2 * n..].iter_mut() {
                *v = rng.next();
            }
            let offsets: Vec<f64> = (0..m).map(|_| 0.05 * rng.next()).collect();
            let c: Vec<f64> = (0..n).map(|_| 0.5 * rng.next()).collect();
            let lo: Vec<f64> = c.iter().map(|c| c - 0.04).collect();
            let hi: Vec<f64> = c.iter().map(|c| c + 0.04).collect();
            let poly = Polytope {
                rows: &rows,
                offsets: &offsets,
                lo: &lo,
                hi: &hi,
            };
            let mut x = c.clone();
            match solver.solve(&mut x, &poly) {
                Ok(()) => {
                    assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
                    for j in 0..poly.count(n) {
                        assert!(poly.violation(j, n, &x) < 1e-9, "constraint {j}");
                    }
                    solved += 1;
                }
                Err(NoPoint::Empty) => empty += 1,
                Err(NoPoint::Stalled) => stalled += 1,
            }
        }
        assert_eq!(stalled, 0, "{solved} solved, {empty} empty");
        assert!(solved > 500, "{solved} solved, {empty} empty");
    }

    /// The projection of seed 77688 of the 10⁴ obstacle rollouts (t = 15.2 s): the joint-limit
    /// rows are unit rows, the obstacle row is 0.158·e₂ plus 10⁻⁵, and joint 5 sits on its
    /// velocity limit. With 10⁻¹⁴ as the dependence tolerance its step was NaN, the solver
    /// said the NaN point was the answer, and the node would have sent NaN.
    #[test]
    fn the_projection_that_went_nan_in_a_rollout_is_found_empty() {
        let n = 7;
        let rows = [
            -0.0,
            -1.0,
            -0.0,
            -0.0,
            -0.0,
            -0.0,
            -0.0, //
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0, //
            -0.0,
            -0.0,
            -0.0,
            -1.0,
            -0.0,
            -0.0,
            -0.0, //
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0, //
            -0.0,
            -0.0,
            -0.0,
            -0.0,
            -0.0,
            -1.0,
            -0.0, //
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0, //
            2.234216908935908e-18,
            0.15810183996260488,
            1.1590350214347943e-5,
            4.3433312748763e-5,
            -2.0447184983151527e-5,
            -1.189208490574526e-5,
            -2.8479433017751285e-6, //
            1.2840948231188233e-17,
            1.4724021203198815e-10,
            5.132504494039113e-10,
            0.16786087847482575,
            -0.15129295398160902,
            -0.21154117207859588,
            -0.002987942062670022, //
            0.08943529914184264,
            -0.24939311690029212,
            -0.22497699840883262,
            0.10358728620338899,
            -0.0010423315779693285,
            0.0007375989007381688,
            1.0507390594991754e-9, //
            -4.499229327572075e-18,
            -0.03241811940565051,
            -0.0010175495476370609,
            0.03668619430588813,
            -0.0005225645786280822,
            -0.017033264280996288,
            -0.0,
        ];
        let offsets = [
            38.880329912881066,
            17.14906554363851,
            54.007437387798035,
            9.341266311766054,
            1.5324895868710664,
            46.74705008289548,
            3.9575094306072414,
            0.2803948190525809,
            3.2849869682299735,
            0.6045834316726825,
        ];
        let c = [
            0.33305284581082484,
            0.5139643082274651,
            -0.5219048326097486,
            0.3462298797416426,
            -0.8377580409572781,
            -0.5814018326394453,
            0.00247172627059316,
        ];
        let lo = [
            0.29464160641253745,
            0.4758455367484222,
            -0.5685989396519545,
            0.3122893967890104,
            -0.8377580409572781,
            -0.6458991367539338,
            -0.05921713906778239,
        ];
        let hi = [
            0.37464160641254995,
            0.5558455367484347,
            -0.488598939651942,
            0.3922893967890229,
            -0.7777580409572687,
            -0.5258991367539151,
            0.060782860932236366,
        ];
        let poly = Polytope {
            rows: &rows,
            offsets: &offsets,
            lo: &lo,
            hi: &hi,
        };
        // Row 7 cannot be met within the box: its least value there is 0.281158 against
        // 0.280395. The answer is that no command exists, not a NaN one.
        let least: f64 = (0..n)
            .map(|i| {
                let g = rows[7 * n + i];
                g * if g > 0.0 { lo[i] } else { hi[i] }
            })
            .sum();
        assert!(least > offsets[7]);
        let mut solver = Nearest::new(n);
        let mut x = c;
        assert_eq!(solver.solve(&mut x, &poly), Err(NoPoint::Empty));
    }

    #[test]
    fn a_point_inside_stays_where_it_is() {
        let rows = [1.0, 1.0];
        let poly = Polytope {
            rows: &rows,
            offsets: &[1.0],
            lo: &[-1.0, -1.0],
            hi: &[1.0, 1.0],
        };
        let mut x = [0.2, -0.3];
        Nearest::new(2).solve(&mut x, &poly).unwrap();
        assert_eq!(x, [0.2, -0.3]);
    }
}
