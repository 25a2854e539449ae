//! The task hierarchy: null-space projectors (eq. 9), the NSB and recursive compositions (eq. 8),
//! robustness at singular and at-limit configurations, velocity saturation, convergence of CLIK
//! (eq. 4), and a property test of the default Jaco² hierarchy under random waypoints.
//!
//! The solver does not expose its projector P, so its properties are tested through behaviour:
//! the solver's q̇ is compared with a reference built here from nalgebra's SVD pseudo-inverse
//! (N_k^A = I − (J_k^A)† J_k^A of the augmented Jacobian), and a lower level must never change the
//! rate J_1 q̇ of a higher one.

mod common;
use common::jaco2;

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector, Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use setik::config::SplitMix64;
use setik::set_based::{Side, Thresholds};
use setik::solver::Damping;
use setik::task::{Gradient, ManipulabilityRows};
use setik::{Composition, Hierarchy, Level, Model, Role, Solver, SolverParams, Target, Task};

/// The Jaco² "candle" (straight up): a singular configuration.
const CANDLE: [f64; 7] = [0.0, PI, 0.0, PI, 0.0, PI, 0.0];
/// Kinova's "Home" configuration (shared/reference/JACO2.md).
const HOME: [f64; 7] = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88];

/// Uniform in each joint's limits shrunk by `margin` ([-π, π] for continuous joints).
fn random_q(model: &Model, rng: &mut SplitMix64, margin: f64) -> Vec<f64> {
    model
        .joints
        .iter()
        .map(|j| {
            let (lo, hi) = if j.lower.is_finite() && j.upper.is_finite() {
                (j.lower + margin, j.upper - margin)
            } else {
                (-PI, PI)
            };
            lo + (hi - lo) * rng.next_f64()
        })
        .collect()
}

fn uniform(rng: &mut SplitMix64, a: f64) -> f64 {
    a * (2.0 * rng.next_f64() - 1.0)
}

fn random_vec3(rng: &mut SplitMix64, a: f64) -> Vector3<f64> {
    Vector3::new(uniform(rng, a), uniform(rng, a), uniform(rng, a))
}

/// `pose` moved by up to `dp` [m] and turned by up to `dr` [rad] per axis.
fn perturbed(pose: &Isometry3<f64>, rng: &mut SplitMix64, dp: f64, dr: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + random_vec3(rng, dp)),
        UnitQuaternion::from_scaled_axis(random_vec3(rng, dr)) * pose.rotation,
    )
}

fn tip_of(model: &Model, q: &[f64]) -> Isometry3<f64> {
    let mut data = model.data();
    setik::model::forward_kinematics(model, &mut data, q);
    data.tip
}

fn params(model: &Model, composition: Composition, damping_max: f64) -> SolverParams {
    SolverParams {
        composition,
        compensate_under_safety: false,
        damping: Damping {
            max: damping_max,
            threshold: 0.05,
        },
        max_in_band: 3,
        velocity_limits: vec![f64::INFINITY; model.dof()],
    }
}

fn solver(model: &Model, levels: Vec<Level>, params: SolverParams) -> Solver {
    Solver::new(model.clone(), Hierarchy { levels }, params).expect("valid solver")
}

/// One step from a fresh copy of `levels`; returns q̇ and the solver (for its data).
fn qdot_of(
    model: &Model,
    levels: &[Level],
    params: &SolverParams,
    q: &[f64],
) -> (Vec<f64>, Solver) {
    let mut s = solver(model, levels.to_vec(), params.clone());
    let mut out = s.output();
    s.step(q, &mut out).expect("step succeeds");
    (out.qdot, s)
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn diff(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x - y).collect()
}

// ---------------------------------------------------------------------------------------------
// An independent reference: J_k, σ̃_k from the geometric Jacobian and the definitions of §II,
// pseudo-inverses from nalgebra's SVD.

/// J_k (m×n) of a frame or joint task from the geometric Jacobian.
fn task_jacobian(task: &Task, jac: &nalgebra::Matrix6xX<f64>) -> DMatrix<f64> {
    let n = jac.ncols();
    match task {
        Task::Position(_) => DMatrix::from_fn(3, n, |r, c| jac[(r, c)]),
        Task::Orientation(_) => DMatrix::from_fn(3, n, |r, c| jac[(r + 3, c)]),
        Task::Pose(_) => DMatrix::from_fn(6, n, |r, c| jac[(r, c)]),
        Task::JointPosition(t) => {
            DMatrix::from_fn(1, n, |_, c| if c == t.joint() { 1.0 } else { 0.0 })
        }
        other => panic!("no reference Jacobian for {other:?}"),
    }
}

/// σ̃ = σ_d − σ: position p_d − p, orientation log(R_d Rᵀ) (angle < π here), joint s − q_j.
fn task_error(task: &Task, desired: &Target, tip: &Isometry3<f64>, q: &[f64]) -> DVector<f64> {
    let pos = |d: &Isometry3<f64>| d.translation.vector - tip.translation.vector;
    let rot = |d: &Isometry3<f64>| {
        let r: Rotation3<f64> = (d.rotation * tip.rotation.inverse()).to_rotation_matrix();
        r.scaled_axis()
    };
    // A position or orientation task keeps its part of a pose target.
    let part = |p: Option<&Vector3<f64>>, r: Option<&UnitQuaternion<f64>>| {
        Isometry3::from_parts(
            Translation3::from(p.copied().unwrap_or(tip.translation.vector)),
            r.copied().unwrap_or(tip.rotation),
        )
    };
    match (task, desired) {
        (Task::Position(_), Target::Pose(d)) => DVector::from_column_slice(pos(d).as_slice()),
        (Task::Position(_), Target::Position(p)) => {
            DVector::from_column_slice(pos(&part(Some(p), None)).as_slice())
        }
        (Task::Orientation(_), Target::Pose(d)) => DVector::from_column_slice(rot(d).as_slice()),
        (Task::Orientation(_), Target::Orientation(r)) => {
            DVector::from_column_slice(rot(&part(None, Some(r))).as_slice())
        }
        (Task::Pose(_), Target::Pose(d)) => {
            let (p, r) = (pos(d), rot(d));
            DVector::from_vec(vec![p.x, p.y, p.z, r.x, r.y, r.z])
        }
        (Task::JointPosition(t), Target::Scalar(s)) => DVector::from_element(1, s - q[t.joint()]),
        _ => panic!("no reference error for {task:?} with {desired:?}"),
    }
}

/// (J_k, ẋ_k = K σ̃_k) for every level (no feed-forward in these tests). Manipulability:
/// ∂w/∂q by central differences of w = sqrt(det(J Jᵀ)).
fn reference_levels(
    levels: &[Level],
    model: &Model,
    q: &[f64],
) -> Vec<(DMatrix<f64>, DVector<f64>)> {
    let mut data = model.data();
    setik::model::forward_kinematics(model, &mut data, q);
    levels
        .iter()
        .map(|l| {
            if let (Task::Manipulability(m), Some(Target::Scalar(d))) = (l.task(), l.target()) {
                let w = |q: &[f64]| {
                    let mut dd = model.data();
                    setik::model::forward_kinematics(model, &mut dd, q);
                    setik::task::manipulability::value(&dd, m.rows())
                };
                let h = 1e-6;
                let g = DMatrix::from_fn(1, q.len(), |_, i| {
                    let (mut a, mut b) = (q.to_vec(), q.to_vec());
                    a[i] += h;
                    b[i] -= h;
                    (w(&a) - w(&b)) / (2.0 * h)
                });
                return (g, DVector::from_element(1, l.gain()[0] * (d - w(q))));
            }
            let j = task_jacobian(l.task(), &data.jacobian);
            let desired = l.target().expect("reference levels have a target");
            let e = task_error(l.task(), &desired, &data.tip, q);
            let xd = DVector::from_fn(e.len(), |i, _| l.gain()[i] * e[i]);
            (j, xd)
        })
        .collect()
}

fn pinv(a: &DMatrix<f64>) -> DMatrix<f64> {
    a.clone().pseudo_inverse(1e-9).expect("SVD converges")
}

fn stack(blocks: &[&DMatrix<f64>]) -> DMatrix<f64> {
    let rows = blocks.iter().map(|b| b.nrows()).sum();
    let n = blocks[0].ncols();
    let mut out = DMatrix::zeros(rows, n);
    let mut r0 = 0;
    for b in blocks {
        out.rows_mut(r0, b.nrows()).copy_from(b);
        r0 += b.nrows();
    }
    out
}

/// N_k^A = I − (J_k^A)† J_k^A of the augmented Jacobian of `js` (eq. 9).
fn null_projector(js: &[&DMatrix<f64>], n: usize) -> DMatrix<f64> {
    if js.is_empty() {
        return DMatrix::identity(n, n);
    }
    let ja = stack(js);
    DMatrix::identity(n, n) - pinv(&ja) * ja
}

/// Eq. (8): q̇ = Σ_k N_{k−1}^A J_k† ẋ_k.
fn reference_nsb(lv: &[(DMatrix<f64>, DVector<f64>)], n: usize) -> DVector<f64> {
    let mut qd = DVector::zeros(n);
    for k in 0..lv.len() {
        let above: Vec<&DMatrix<f64>> = lv[..k].iter().map(|(j, _)| j).collect();
        qd += null_projector(&above, n) * (pinv(&lv[k].0) * &lv[k].1);
    }
    qd
}

/// Siciliano–Slotine: q̇ += (J_k N_{k−1}^A)† (ẋ_k − J_k q̇).
fn reference_recursive(lv: &[(DMatrix<f64>, DVector<f64>)], n: usize) -> DVector<f64> {
    let mut qd = DVector::zeros(n);
    for k in 0..lv.len() {
        let above: Vec<&DMatrix<f64>> = lv[..k].iter().map(|(j, _)| j).collect();
        let jt = &lv[k].0 * null_projector(&above, n);
        qd += pinv(&jt) * (&lv[k].1 - &lv[k].0 * &qd);
    }
    qd
}

/// Smallest singular value of each projected block J_k N_{k−1}^A.
fn projected_singular_values(lv: &[(DMatrix<f64>, DVector<f64>)], n: usize) -> Vec<f64> {
    (0..lv.len())
        .map(|k| {
            let above: Vec<&DMatrix<f64>> = lv[..k].iter().map(|(j, _)| j).collect();
            (&lv[k].0 * null_projector(&above, n))
                .singular_values()
                .min()
        })
        .collect()
}

fn min_projected_singular_value(lv: &[(DMatrix<f64>, DVector<f64>)], n: usize) -> f64 {
    projected_singular_values(lv, n)
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

/// A random equality level below the top one (frame or joint task, random target).
fn random_lower_level(k: usize, tip: &Isometry3<f64>, q: &[f64], rng: &mut SplitMix64) -> Level {
    let target = perturbed(tip, rng, 0.2, 0.5);
    let gain = 0.5 + 3.0 * rng.next_f64();
    match rng.next_u64() % 4 {
        0 => Level::new(format!("pos{k}"), Task::position(), Role::Equality, gain)
            .unwrap()
            .with_target(Target::Pose(target))
            .unwrap(),
        1 => Level::new(format!("rot{k}"), Task::orientation(), Role::Equality, gain)
            .unwrap()
            .with_target(Target::Pose(target))
            .unwrap(),
        _ => {
            let joint = (rng.next_u64() % q.len() as u64) as usize;
            Level::new(
                format!("joint{k}"),
                Task::joint_position(joint),
                Role::Equality,
                gain,
            )
            .unwrap()
            .with_target(Target::Scalar(q[joint] + uniform(rng, 0.5)))
            .unwrap()
        }
    }
}

fn random_top_level(tip: &Isometry3<f64>, rng: &mut SplitMix64) -> Level {
    let target = perturbed(tip, rng, 0.2, 0.5);
    let task = match rng.next_u64() % 3 {
        0 => Task::pose(),
        1 => Task::position(),
        _ => Task::orientation(),
    };
    Level::new("top", task, Role::Equality, 0.5 + 3.0 * rng.next_f64())
        .unwrap()
        .with_target(Target::Pose(target))
        .unwrap()
}

// ---------------------------------------------------------------------------------------------
// Projectors and compositions on the exact path (damping.max = 0).

/// With damping.max = 0 both compositions equal the textbook formulas built from exact
/// pseudo-inverses and the augmented-Jacobian projector of eq. (9). This pins P down as the
/// orthogonal (idempotent, symmetric) projector onto the null space of every level above.
#[test]
fn exact_path_matches_reference_compositions() {
    let model = jaco2();
    let n = model.dof();
    let mut rng = SplitMix64(11);
    let mut checked = [0usize; 2];
    for trial in 0..400 {
        let q = random_q(&model, &mut rng, 0.2);
        let tip = tip_of(&model, &q);
        let mut levels = vec![random_top_level(&tip, &mut rng)];
        let extra = 1 + (rng.next_u64() % 3) as usize;
        for k in 0..extra {
            levels.push(random_lower_level(k, &tip, &q, &mut rng));
        }
        let lv = reference_levels(&levels, &model, &q);
        // Only well-conditioned hierarchies: the exact path still has λ² = 1e-12 (LAMBDA2_FLOOR),
        // whose relative effect is λ²/σ².
        if min_projected_singular_value(&lv, n) < 0.05 {
            continue;
        }
        for (c, composition) in [Composition::Nsb, Composition::Recursive]
            .into_iter()
            .enumerate()
        {
            let reference = match composition {
                Composition::Nsb => reference_nsb(&lv, n),
                Composition::Recursive => reference_recursive(&lv, n),
            };
            let (qd, _) = qdot_of(&model, &levels, &params(&model, composition, 0.0), &q);
            let err = norm(&diff(&qd, reference.as_slice()));
            assert!(
                err <= 1e-8 * (1.0 + reference.norm()),
                "trial {trial}, {composition:?}, levels {:?}: |q̇ − q̇_ref| = {err:e}\n q̇ = {qd:?}\n ref = {:?}",
                levels.iter().map(|l| l.name()).collect::<Vec<_>>(),
                reference.as_slice()
            );
            checked[c] += 1;
        }
    }
    assert!(
        checked[0] >= 100 && checked[1] >= 100,
        "too few checked: {checked:?}"
    );
}

/// J_1 q̇ over the rows of `task` from the solver's own Jacobian of this step.
fn task_rate(task: &Task, s: &Solver, qd: &[f64]) -> DVector<f64> {
    let j = task_jacobian(task, &s.data().jacobian);
    j * DVector::from_column_slice(qd)
}

/// (a) Adding lower-priority levels never changes the top level's rate J_1 q̇ (exact path),
/// for both compositions, including lower levels that conflict with it and a manipulability
/// optimization level.
#[test]
fn lower_levels_never_change_top_rate_exact() {
    let model = jaco2();
    let mut rng = SplitMix64(21);
    let mut worst: f64 = 0.0;
    let mut checked = [0usize; 2];
    for trial in 0..400 {
        let q = random_q(&model, &mut rng, 0.2);
        let tip = tip_of(&model, &q);
        let top = random_top_level(&tip, &mut rng);
        let mut levels = vec![top.clone()];
        for k in 0..1 + (rng.next_u64() % 3) as usize {
            levels.push(random_lower_level(k, &tip, &q, &mut rng));
        }
        if rng.next_u64() % 2 == 0 {
            levels.push(
                Level::new(
                    "manip",
                    Task::manipulability(ManipulabilityRows::Pose, Gradient::Analytic),
                    Role::Optimization { twin_of: None },
                    1.0,
                )
                .unwrap()
                .with_target(Target::Scalar(1.2))
                .unwrap(),
            );
        }
        let j1 = task_jacobian(top.task(), &model_jacobian(&model, &q));
        if j1.singular_values().min() < 0.05 {
            continue;
        }
        let well_conditioned = well_conditioned(&levels, &model, &q);
        // Every block but the last well conditioned (dependent levels followed by more levels:
        // `nsb_exact_path_levels_after_rank_is_exhausted`).
        let svs = block_singular_values(&levels, &model, &q);
        let clean = svs[..svs.len() - 1].iter().all(|s| *s >= 0.05);
        for (c, composition) in [Composition::Nsb, Composition::Recursive]
            .into_iter()
            .enumerate()
        {
            if !clean || (!well_conditioned && composition == Composition::Recursive) {
                // Recursive with a dependent level: `dependent_level_recursive_exact_path`.
                continue;
            }
            checked[c] += 1;
            let p = params(&model, composition, 0.0);
            let (alone, s_alone) = qdot_of(&model, &levels[..1], &p, &q);
            let (with, s_with) = qdot_of(&model, &levels, &p, &q);
            let r_alone = task_rate(top.task(), &s_alone, &alone);
            let r_with = task_rate(top.task(), &s_with, &with);
            // Relative to what could leak: the top rate itself and |J_1|·|q̇|.
            let scale = r_alone.norm().max(j1.norm() * norm(&with));
            let rel = (&r_with - &r_alone).norm() / scale;
            worst = worst.max(rel);
            assert!(
                rel <= 1e-9,
                "trial {trial}, {composition:?}: top rate changed by {rel:e} (relative), levels {:?}\n alone {r_alone}\n with {r_with}", levels.iter().map(|l| (l.name(), l.task())).collect::<Vec<_>>()
            );
        }
    }
    assert!(
        checked[0] >= 150 && checked[1] >= 40,
        "too few checked: {checked:?}"
    );
    eprintln!("worst relative change of J_1 q̇: {worst:e}, checked {checked:?}");
}

/// (a) with damping on: the leak of a lower level into the top rate is bounded by the damping.
/// For a damped projector P_1 = I − J_1ᵀ(J_1J_1ᵀ + λ²I)⁻¹J_1, ‖J_1 P_1‖ = max_s sλ²/(s² + λ²) = λ/2,
/// so with NSB and one lower joint-position level (own velocity q̇_2 = Kσ̃ e_j/(1 + λ_floor²)),
/// ‖J_1 (q̇ − q̇_1)‖ ≤ λ_max/2 · |Kσ̃|. Near-singular configurations (around the candle, where
/// the damping is really on) are included.
#[test]
fn lower_level_leak_is_damping_sized_nsb() {
    let model = jaco2();
    let mut rng = SplitMix64(22);
    let lambda_max = 0.05;
    let mut damped_cases = 0;
    for trial in 0..300 {
        let q: Vec<f64> = if trial % 2 == 0 {
            CANDLE.iter().map(|c| c + uniform(&mut rng, 0.05)).collect()
        } else {
            random_q(&model, &mut rng, 0.2)
        };
        let tip = tip_of(&model, &q);
        let top = random_top_level(&tip, &mut rng);
        let joint = (rng.next_u64() % 7) as usize;
        let gain = 2.0;
        let sd = q[joint] + uniform(&mut rng, 0.5);
        let lower = Level::new("joint", Task::joint_position(joint), Role::Equality, gain)
            .unwrap()
            .with_target(Target::Scalar(sd))
            .unwrap();
        let levels = vec![top.clone(), lower];
        let p = params(&model, Composition::Nsb, lambda_max);
        let (alone, s_alone) = qdot_of(&model, &levels[..1], &p, &q);
        let (with, s_with) = qdot_of(&model, &levels, &p, &q);
        let leak = (task_rate(top.task(), &s_with, &with)
            - task_rate(top.task(), &s_alone, &alone))
        .norm();
        let bound = lambda_max / 2.0 * (gain * (sd - q[joint])).abs() + 1e-12;
        assert!(
            leak <= bound,
            "trial {trial}: leak {leak:e} > λ_max/2·|Kσ̃| = {bound:e}"
        );
        let mut out = s_with.output();
        let mut s = s_with;
        s.step(&q, &mut out).unwrap();
        if out.min_singular_value < 0.05 {
            damped_cases += 1;
        }
    }
    assert!(damped_cases > 50, "too few damped cases: {damped_cases}");
}

/// (b) With two levels and J_1 of full row rank, the top level gets exactly its CLIK rate:
/// J_1 q̇ = ẋ_1 = K σ̃_1 (eq. 4), σ̃ computed here from the definitions.
#[test]
fn top_level_gets_its_clik_rate() {
    let model = jaco2();
    let mut rng = SplitMix64(31);
    let mut checked = 0;
    for trial in 0..200 {
        let q = random_q(&model, &mut rng, 0.2);
        let tip = tip_of(&model, &q);
        let top = random_top_level(&tip, &mut rng);
        let m = top.task().dim();
        let top = top
            .with_gains(&[1.0, 2.0, 3.0, 0.5, 1.5, 2.5][..m])
            .unwrap();
        let levels = vec![top.clone(), random_lower_level(0, &tip, &q, &mut rng)];
        let lv = reference_levels(&levels, &model, &q);
        if lv[0].0.singular_values().min() < 0.05 {
            continue;
        }
        let well_conditioned = well_conditioned(&levels, &model, &q);
        for composition in [Composition::Nsb, Composition::Recursive] {
            if !well_conditioned && composition == Composition::Recursive {
                // A known failure, shown by `dependent_level_recursive_exact_path`.
                continue;
            }
            let (qd, s) = qdot_of(&model, &levels, &params(&model, composition, 0.0), &q);
            let rate = task_rate(top.task(), &s, &qd);
            let want = &lv[0].1;
            let err = (&rate - want).norm();
            assert!(
                err <= 1e-9 * (1.0 + want.norm()),
                "trial {trial} {composition:?}: {:?} J_1 q̇ = {rate} but K σ̃ = {want}",
                levels
                    .iter()
                    .map(|l| (l.name(), l.task()))
                    .collect::<Vec<_>>()
            );
        }
        checked += 1;
    }
    assert!(checked > 100);
}

/// The cases of (c): (top, lower) pairs whose lower rows lie in the span of the top rows.
fn dependent_pairs(q: &[f64], tip: &Isometry3<f64>, rng: &mut SplitMix64) -> Vec<(Level, Level)> {
    let t1 = perturbed(tip, rng, 0.2, 0.5);
    let t2 = perturbed(tip, rng, 0.2, 0.5);
    let joint = (rng.next_u64() % 7) as usize;
    let pose = Level::new("pose", Task::pose(), Role::Equality, 2.0)
        .unwrap()
        .with_target(Target::Pose(t1))
        .unwrap();
    vec![
        (
            pose.clone(),
            Level::new("pos", Task::position(), Role::Equality, 2.0)
                .unwrap()
                .with_target(Target::Pose(t2))
                .unwrap(),
        ),
        (
            pose.clone(),
            Level::new("rot", Task::orientation(), Role::Equality, 2.0)
                .unwrap()
                .with_target(Target::Pose(t2))
                .unwrap(),
        ),
        (
            pose,
            Level::new("pose2", Task::pose(), Role::Equality, 2.0)
                .unwrap()
                .with_target(Target::Pose(t2))
                .unwrap(),
        ),
        (
            Level::new("j", Task::joint_position(joint), Role::Equality, 2.0)
                .unwrap()
                .with_target(Target::Scalar(q[joint] + 0.3))
                .unwrap(),
            Level::new("j2", Task::joint_position(joint), Role::Equality, 2.0)
                .unwrap()
                .with_target(Target::Scalar(q[joint] - 0.3))
                .unwrap(),
        ),
    ]
}

/// Relative changes (of J_1 q̇, of q̇) when `lower` is added under `top`.
fn dependent_disturbance(
    model: &Model,
    top: &Level,
    lower: &Level,
    p: &SolverParams,
    q: &[f64],
) -> (f64, f64) {
    let levels = vec![top.clone(), lower.clone()];
    let (alone, s_alone) = qdot_of(model, &levels[..1], p, q);
    let (with, s_with) = qdot_of(model, &levels, p, q);
    let r_alone = task_rate(top.task(), &s_alone, &alone);
    let r_with = task_rate(top.task(), &s_with, &with);
    let rel = (&r_with - &r_alone).norm() / r_alone.norm().max(1e-12);
    let dq = norm(&diff(&with, &alone)) / norm(&alone).max(1e-12);
    (rel, dq)
}

/// (a)/(b) with a set-based top level: a joint-limit level in its upper band, pushed outward by
/// a joint task below, is active and gets exactly its eq. (10) rate σ̇ = K(σ_s − σ), whatever
/// the lower levels (pose and others) ask, both compositions, damping on and off.
#[test]
fn active_set_based_top_level_gets_its_rate() {
    let model = jaco2();
    let mut rng = SplitMix64(33);
    for trial in 0..100 {
        let q = random_q(&model, &mut rng, 0.3);
        let tip = tip_of(&model, &q);
        let joint = (rng.next_u64() % 7) as usize;
        let safety = q[joint] + 0.05 * rng.next_f64();
        let t = Thresholds::new(
            q[joint] - 3.0,
            q[joint] + 1.0,
            Some(Side {
                safety: q[joint] - 2.0,
                activation: q[joint] - 1.9,
            }),
            Some(Side {
                safety,
                activation: safety - 0.1,
            }),
        )
        .unwrap();
        let k_set = 1.0 + rng.next_f64();
        let mut levels = vec![
            Level::new(
                "limit",
                Task::joint_position(joint),
                Role::SetBased(t),
                k_set,
            )
            .unwrap(),
            Level::new("push", Task::joint_position(joint), Role::Equality, 1.0)
                .unwrap()
                .with_target(Target::Scalar(q[joint] + 0.5))
                .unwrap(),
            random_top_level(&tip, &mut rng),
        ];
        levels.push(random_lower_level(3, &tip, &q, &mut rng));
        for composition in [Composition::Nsb, Composition::Recursive] {
            for damping in [0.0, 0.05] {
                if composition == Composition::Recursive && damping == 0.0 {
                    // "push" is dependent on "limit": `dependent_level_recursive_exact_path`.
                    continue;
                }
                let mut s = solver(&model, levels.clone(), params(&model, composition, damping));
                let mut out = s.output();
                s.step(&q, &mut out).unwrap();
                let ctx = format!("trial {trial} {composition:?} λ_max = {damping}");
                assert!(out.in_band[0] && out.active[0], "{ctx}: {:?}", out.active);
                assert_eq!((out.mode, out.modes_tried), (1, 2), "{ctx}");
                let want = k_set * (safety - q[joint]);
                // Damped: the recursive form scales the projector's λ_floor² residual by 1/λ_max²
                // (see `dependent_level_does_not_disturb_higher`).
                let tol = if damping == 0.0 { 1e-9 } else { 1e-6 };
                assert!(
                    (out.qdot[joint] - want).abs() <= tol * (1.0 + want.abs()),
                    "{ctx}: σ̇ = {} but K(σ_s − σ) = {want}",
                    out.qdot[joint]
                );
            }
        }
    }
}

/// (c) A level fully dependent on a higher one (its rows are in the span of the higher rows)
/// has J̃ = J P = 0 and contributes nothing that disturbs the higher one: J_1 q̇ (and q̇) are
/// unchanged. Position, Orientation and Pose under Pose, and a duplicated joint task. NSB on both
/// paths; the recursive form with damping on (exact path: see the next test). The bound is 1e-9
/// relative on the exact path, 1e-6 with damping on (the damped projector leaves λ_floor²/s² of
/// the upper rows, which the damped inverse of the lower level scales by 1/λ_max²).
#[test]
fn dependent_level_does_not_disturb_higher() {
    let model = jaco2();
    let mut rng = SplitMix64(41);
    let mut failures = Vec::new();
    for trial in 0..60 {
        let q = random_q(&model, &mut rng, 0.2);
        let tip = tip_of(&model, &q);
        for (top, lower) in dependent_pairs(&q, &tip, &mut rng) {
            let j1 = task_jacobian(top.task(), &model_jacobian(&model, &q));
            if j1.singular_values().min() < 0.05 {
                continue;
            }
            for (composition, damping, tol) in [
                (Composition::Nsb, 0.0, 1e-9),
                (Composition::Nsb, 0.05, 1e-6),
                (Composition::Recursive, 0.05, 1e-6),
            ] {
                let (rel, dq) = dependent_disturbance(
                    &model,
                    &top,
                    &lower,
                    &params(&model, composition, damping),
                    &q,
                );
                if rel > tol || dq > tol {
                    failures.push(format!(
                        "trial {trial} {} under {} {composition:?} λ_max={damping}: |ΔJ_1q̇|/|J_1q̇| = {rel:e}, |Δq̇|/|q̇| = {dq:e}",
                        lower.name(), top.name()
                    ));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures, e.g.:\n{}",
        failures.len(),
        failures
            .iter()
            .take(12)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// (c) on the exact path with the recursive composition. This failed before the fix (see the
/// report): J̃ = J P of a dependent level is not 0 but λ_floor²/s² · J (the floored projector's
/// residual), and its floored inverse J̃ᵀ(J̃J̃ᵀ + λ_floor² I)⁻¹ scales that back by 1/λ_floor², so
/// the lower level's correction J̃#(ẋ − J q̇) is O(1) and overrides the higher level (a duplicated
/// joint task moves J_1 q̇ to the lower level's value). The practical case: an active joint limit
/// with a joint task (e.g. its optimization twin) on the same joint below it is overridden.
#[test]
fn dependent_level_recursive_exact_path() {
    let model = jaco2();
    let mut rng = SplitMix64(42);
    let mut failures = Vec::new();
    for trial in 0..20 {
        let q = random_q(&model, &mut rng, 0.2);
        let tip = tip_of(&model, &q);
        for (top, lower) in dependent_pairs(&q, &tip, &mut rng) {
            let j1 = task_jacobian(top.task(), &model_jacobian(&model, &q));
            if j1.singular_values().min() < 0.05 {
                continue;
            }
            let p = params(&model, Composition::Recursive, 0.0);
            let (rel, dq) = dependent_disturbance(&model, &top, &lower, &p, &q);
            if rel > 1e-9 || dq > 1e-9 {
                failures.push(format!(
                    "trial {trial} {} under {}: |ΔJ_1q̇|/|J_1q̇| = {rel:e}, |Δq̇|/|q̇| = {dq:e}",
                    lower.name(),
                    top.name()
                ));
            }
        }
        // The practical case: an active joint limit over a joint task on the same joint (its
        // own optimization twin, or a joint target beyond the limit). Eq. (10) asks
        // σ̇ = K(σ_s − σ); the dependent joint task below must not change that.
        let joint = (rng.next_u64() % 7) as usize;
        let safety = q[joint] + 0.05;
        let t = Thresholds::new(
            q[joint] - 3.0,
            q[joint] + 1.0,
            Some(Side {
                safety: q[joint] - 2.0,
                activation: q[joint] - 1.9,
            }),
            Some(Side {
                safety,
                activation: safety - 0.1,
            }),
        )
        .unwrap();
        let levels = vec![
            Level::new("limit", Task::joint_position(joint), Role::SetBased(t), 2.0).unwrap(),
            Level::new("twin", Task::joint_position(joint), Role::Equality, 1.0)
                .unwrap()
                .with_target(Target::Scalar(q[joint] + 0.5))
                .unwrap(),
        ];
        let (qd, _) = qdot_of(
            &model,
            &levels,
            &params(&model, Composition::Recursive, 0.0),
            &q,
        );
        let want = 2.0 * (safety - q[joint]);
        if (qd[joint] - want).abs() > 1e-9 {
            failures.push(format!(
                "trial {trial}: active joint limit on joint {joint}: σ̇ = {} but eq. (10) asks {want}",
                qd[joint]
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "recursive, damping.max = 0: {} dependent levels disturb the level above, e.g.:\n{}",
        failures.len(),
        failures
            .iter()
            .filter(|f| !f.contains("active joint limit"))
            .take(6)
            .chain(
                failures
                    .iter()
                    .filter(|f| f.contains("active joint limit"))
                    .take(3)
            )
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// σ_min of each level's projected block J_k N_{k−1}^A.
fn block_singular_values(levels: &[Level], model: &Model, q: &[f64]) -> Vec<f64> {
    projected_singular_values(&reference_levels(levels, model, q), model.dof())
}

/// Every level's projected block has σ_min ≥ 0.05.
fn well_conditioned(levels: &[Level], model: &Model, q: &[f64]) -> bool {
    block_singular_values(levels, model, q)
        .iter()
        .all(|s| *s >= 0.05)
}

fn model_jacobian(model: &Model, q: &[f64]) -> nalgebra::Matrix6xX<f64> {
    let mut d = model.data();
    setik::model::forward_kinematics(model, &mut d, q);
    d.jacobian
}

/// The exact path with NSB: once the levels above use up the 7 DOF (Pose + one joint task), every
/// further level is dependent, P = 0 in exact arithmetic, and those levels add nothing. This
/// failed before the fix (see the report): the floored projector keeps λ_floor²/σ² (≈ 1e-10) of the
/// upper rows, each dependent block J̃ = J P is that residual, and the update
/// P −= J̃ᵀ(J̃J̃ᵀ + λ_floor² I)⁻¹J̃ divides by λ_floor² = 1e-12, so every dependent level amplifies
/// the residual and P stops annihilating J_1: J_1 q̇ drifts by 1e-9 … 1e-2 (relative) after
/// 3–4 dependent levels.
#[test]
fn nsb_exact_path_levels_after_rank_is_exhausted() {
    let model = jaco2();
    let mut rng = SplitMix64(23);
    let mut failures = Vec::new();
    let mut checked = 0;
    for trial in 0..40 {
        let q = random_q(&model, &mut rng, 0.2);
        let tip = tip_of(&model, &q);
        let top = Level::new("top", Task::pose(), Role::Equality, 2.0)
            .unwrap()
            .with_target(Target::Pose(perturbed(&tip, &mut rng, 0.2, 0.5)))
            .unwrap();
        let joint = (rng.next_u64() % 7) as usize;
        let mut levels = vec![
            top.clone(),
            Level::new("joint", Task::joint_position(joint), Role::Equality, 2.0)
                .unwrap()
                .with_target(Target::Scalar(q[joint] + 0.3))
                .unwrap(),
        ];
        if block_singular_values(&levels, &model, &q)
            .iter()
            .any(|s| *s < 0.05)
        {
            continue;
        }
        checked += 1;
        for k in 0..4 {
            levels.push(random_lower_level(k, &tip, &q, &mut rng));
        }
        for cut in 4..=levels.len() {
            let p = params(&model, Composition::Nsb, 0.0);
            let (alone, s_alone) = qdot_of(&model, &levels[..1], &p, &q);
            let (with, s_with) = qdot_of(&model, &levels[..cut], &p, &q);
            let r_alone = task_rate(top.task(), &s_alone, &alone);
            let r_with = task_rate(top.task(), &s_with, &with);
            let rel = (&r_with - &r_alone).norm() / r_alone.norm();
            if rel > 1e-9 {
                failures.push(format!(
                    "trial {trial}, {} dependent levels ({:?}): J_1 q̇ changed by {rel:.1e} (relative)",
                    cut - 2,
                    levels[2..cut].iter().map(|l| l.name()).collect::<Vec<_>>()
                ));
            }
        }
    }
    assert!(checked >= 20);
    assert!(
        failures.is_empty(),
        "{} cases: levels below a full-rank hierarchy change the top rate:\n{}",
        failures.len(),
        failures
            .iter()
            .take(10)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// Robustness: singular and at-limit configurations.

/// Configurations where things break if they can: the candle (a singularity), joints exactly at
/// and beyond their physical limits, continuous joints far from 0.
fn hard_configurations(model: &Model) -> Vec<(String, Vec<f64>)> {
    let mut out = vec![("candle".to_string(), CANDLE.to_vec())];
    let lower: Vec<f64> = model
        .joints
        .iter()
        .zip(CANDLE)
        .map(|(j, c)| if j.lower.is_finite() { j.lower } else { c })
        .collect();
    let upper: Vec<f64> = model
        .joints
        .iter()
        .zip(CANDLE)
        .map(|(j, c)| if j.upper.is_finite() { j.upper } else { c })
        .collect();
    out.push(("all at lower limits".into(), lower.clone()));
    out.push(("all at upper limits".into(), upper.clone()));
    for beyond in [0.01, 0.3, 2.0] {
        let below: Vec<f64> = lower
            .iter()
            .zip(&model.joints)
            .map(|(v, j)| if j.lower.is_finite() { v - beyond } else { *v })
            .collect();
        let above: Vec<f64> = upper
            .iter()
            .zip(&model.joints)
            .map(|(v, j)| if j.upper.is_finite() { v + beyond } else { *v })
            .collect();
        out.push((format!("{beyond} rad below the lower limits"), below));
        out.push((format!("{beyond} rad above the upper limits"), above));
    }
    let mut home_at_limit = HOME.to_vec();
    home_at_limit[3] = model.joints[3].lower;
    out.push(("home, joint 4 at its lower limit".into(), home_at_limit));
    let mut far_continuous = HOME.to_vec();
    far_continuous[0] = 1000.0;
    far_continuous[6] = -1000.0;
    out.push(("continuous joints at ±1000 rad".into(), far_continuous));
    out
}

/// q̇ is finite (and saturated) at singular and at-limit configurations, with damping on and off,
/// both compositions, the default hierarchy and a single pose task, for near and far targets.
#[test]
fn finite_at_singular_and_at_limit_configurations() {
    let base = setik::config::load_default().expect("default config");
    let model = base.model.clone();
    let single = vec![Level::new("pose", Task::pose(), Role::Equality, 2.0).unwrap()];
    let mut rng = SplitMix64(51);
    for (name, q) in hard_configurations(&model) {
        for composition in [Composition::Nsb, Composition::Recursive] {
            for damping_max in [0.05, 0.0] {
                for (hname, levels) in [
                    ("default", base.hierarchy.levels.clone()),
                    ("pose", single.clone()),
                ] {
                    let mut p = base.params.clone();
                    p.composition = composition;
                    p.damping.max = damping_max;
                    let mut s = solver(&model, levels, p.clone());
                    let pose_level = s
                        .level_index(if hname == "default" {
                            "ee_pose"
                        } else {
                            "pose"
                        })
                        .unwrap();
                    let mut out = s.output();
                    let tip = tip_of(&model, &q);
                    for target in [
                        tip,
                        perturbed(&tip, &mut rng, 0.1, 0.3),
                        perturbed(&tip, &mut rng, 3.0, 3.0),
                    ] {
                        s.set_target(pose_level, Target::Pose(target), &[0.0; 6])
                            .unwrap();
                        let mut qq = q.clone();
                        for step in 0..5 {
                            let r = s.step(&qq, &mut out);
                            let ctx = format!("{name}, {hname}, {composition:?}, λ_max = {damping_max}, step {step}");
                            assert!(r.is_ok(), "{ctx}: {r:?}");
                            for (i, v) in out.qdot.iter().enumerate() {
                                assert!(v.is_finite(), "{ctx}: q̇ = {:?}", out.qdot);
                                assert!(
                                    v.abs() <= p.velocity_limits[i] * (1.0 + 1e-12),
                                    "{ctx}: q̇ = {:?}",
                                    out.qdot
                                );
                            }
                            assert!(
                                out.scale > 0.0 && out.scale <= 1.0,
                                "{ctx}: scale {}",
                                out.scale
                            );
                            for (v, qd) in qq.iter_mut().zip(&out.qdot) {
                                *v += qd * 0.01;
                            }
                        }
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Velocity saturation.

/// With a far target every |q̇_i| ≤ its limit, and the direction is that of the unsaturated
/// solution: q̇_sat = s·q̇ with one s ∈ (0, 1] (= `out.scale`), some joint exactly at its limit.
#[test]
fn saturation_scales_uniformly() {
    let model = jaco2();
    let limits: Vec<f64> = model.joints.iter().map(|j| j.velocity_limit).collect();
    let mut rng = SplitMix64(61);
    let mut saturated = 0;
    for trial in 0..100 {
        let q = random_q(&model, &mut rng, 0.2);
        let tip = tip_of(&model, &q);
        let far = trial % 4 != 0;
        let target = if far {
            perturbed(&tip, &mut rng, 1.0, 2.0)
        } else {
            perturbed(&tip, &mut rng, 0.002, 0.005)
        };
        let composition = if trial % 2 == 0 {
            Composition::Nsb
        } else {
            Composition::Recursive
        };
        let joint = (rng.next_u64() % 7) as usize;
        let levels = vec![
            Level::new("pose", Task::pose(), Role::Equality, 2.0)
                .unwrap()
                .with_target(Target::Pose(target))
                .unwrap(),
            Level::new("joint", Task::joint_position(joint), Role::Equality, 1.0)
                .unwrap()
                .with_target(Target::Scalar(q[joint] + uniform(&mut rng, 1.0)))
                .unwrap(),
        ];
        let free = params(&model, composition, 0.05);
        let mut limited = free.clone();
        limited.velocity_limits = limits.clone();
        let mut s_free = solver(&model, levels.clone(), free);
        let mut s_lim = solver(&model, levels, limited);
        let (mut o_free, mut o_lim) = (s_free.output(), s_lim.output());
        s_free.step(&q, &mut o_free).unwrap();
        s_lim.step(&q, &mut o_lim).unwrap();
        assert_eq!(o_free.scale, 1.0);
        let s_expected = o_free
            .qdot
            .iter()
            .zip(&limits)
            .map(|(v, l)| (l / v.abs()).min(1.0))
            .fold(1.0, f64::min);
        assert!(o_lim.scale > 0.0 && o_lim.scale <= 1.0);
        assert!(
            (o_lim.scale - s_expected).abs() <= 1e-12,
            "trial {trial}: scale {} ≠ {s_expected}",
            o_lim.scale
        );
        let mut at_limit = false;
        for (i, &limit) in limits.iter().enumerate() {
            assert!(
                o_lim.qdot[i].abs() <= limit * (1.0 + 1e-12),
                "trial {trial}: q̇ = {:?}",
                o_lim.qdot
            );
            let want = s_expected * o_free.qdot[i];
            assert!(
                (o_lim.qdot[i] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                "trial {trial}: joint {i}: {} ≠ s·{}",
                o_lim.qdot[i],
                o_free.qdot[i]
            );
            at_limit |= (o_lim.qdot[i].abs() - limit).abs() <= 1e-12;
        }
        if s_expected < 1.0 {
            saturated += 1;
            assert!(
                at_limit,
                "trial {trial}: saturated but no joint at its limit: {:?}",
                o_lim.qdot
            );
        } else {
            assert_eq!(
                o_lim.qdot, o_free.qdot,
                "trial {trial}: no saturation needed"
            );
        }
        assert_eq!(o_lim.mode, o_free.mode);
    }
    assert!(saturated >= 50, "only {saturated} saturated cases");
}

// ---------------------------------------------------------------------------------------------
// Convergence (eq. 4, integrated at 100 Hz).

fn pose_errors(tip: &Isometry3<f64>, target: &Isometry3<f64>) -> (f64, f64) {
    let dp = (target.translation.vector - tip.translation.vector).norm();
    let dr = (target.rotation * tip.rotation.inverse()).angle();
    (dp, dr)
}

/// A single pose task converges to a reachable target (FK of a nearby configuration) to
/// < 1e-4 m and 1e-3 rad, with the URDF velocity limits and the default damping, both
/// compositions. Start and goal are away from singularities (σ_min(J) ≥ ε, so that the damping
/// is off there: near a singularity the damped CLIK converges at the rate K s²/(s² + λ²) only).
#[test]
fn pose_task_converges_to_reachable_target() {
    let model = jaco2();
    let dt = 0.01;
    let mut rng = SplitMix64(71);
    let mut trial = 0;
    while trial < 12 {
        let q0 = random_q(&model, &mut rng, 0.5);
        let q_goal: Vec<f64> = q0.iter().map(|v| v + uniform(&mut rng, 0.3)).collect();
        let s_min = |q: &[f64]| model_jacobian(&model, q).singular_values().min();
        if s_min(&q0) < 0.05 || s_min(&q_goal) < 0.05 {
            continue;
        }
        trial += 1;
        let target = tip_of(&model, &q_goal);
        let composition = if trial % 2 == 0 {
            Composition::Nsb
        } else {
            Composition::Recursive
        };
        let mut p = SolverParams::defaults_for(&model);
        p.composition = composition;
        let levels = vec![Level::new("pose", Task::pose(), Role::Equality, 2.0)
            .unwrap()
            .with_target(Target::Pose(target))
            .unwrap()];
        let mut s = solver(&model, levels, p);
        let mut out = s.output();
        let mut q = q0.clone();
        let (e0, _) = pose_errors(&tip_of(&model, &q), &target);
        let mut converged_at = None;
        for k in 0..2000 {
            s.step(&q, &mut out).unwrap();
            let (dp, dr) = pose_errors(&out.tip, &target);
            if dp < 1e-4 && dr < 1e-3 {
                converged_at = Some(k);
                break;
            }
            for (v, qd) in q.iter_mut().zip(&out.qdot) {
                *v += qd * dt;
            }
        }
        let (dp, dr) = pose_errors(&tip_of(&model, &q), &target);
        assert!(
            converged_at.is_some(),
            "trial {trial} {composition:?}: from {e0:.3} m, still {dp:.2e} m, {dr:.2e} rad after 20 s"
        );
    }
}

/// A target 2 m away (out of reach) stays bounded and finite: q̇ within its limits, the error
/// never grows beyond its start, the arm stretches towards the target and then stops.
#[test]
fn unreachable_target_stays_bounded() {
    let model = jaco2();
    let limits: Vec<f64> = model.joints.iter().map(|j| j.velocity_limit).collect();
    let dt = 0.01;
    for composition in [Composition::Nsb, Composition::Recursive] {
        let tip = tip_of(&model, &HOME);
        let dir = tip.translation.vector.normalize();
        let target = Isometry3::from_parts(
            Translation3::from(tip.translation.vector + 2.0 * dir),
            tip.rotation,
        );
        let mut p = SolverParams::defaults_for(&model);
        p.composition = composition;
        let levels = vec![Level::new("pose", Task::pose(), Role::Equality, 2.0)
            .unwrap()
            .with_target(Target::Pose(target))
            .unwrap()];
        let mut s = solver(&model, levels, p);
        let mut out = s.output();
        let mut q = HOME.to_vec();
        let (e0, _) = pose_errors(&tip, &target);
        let mut last_qdot = f64::INFINITY;
        let mut e_min = f64::INFINITY;
        for k in 0..3000 {
            s.step(&q, &mut out).unwrap();
            let (dp, _) = pose_errors(&out.tip, &target);
            assert!(
                dp.is_finite() && dp <= e0 + 1e-9,
                "{composition:?} step {k}: error {dp} > {e0}"
            );
            e_min = e_min.min(dp);
            for (i, v) in out.qdot.iter().enumerate() {
                assert!(v.is_finite() && v.abs() <= limits[i] * (1.0 + 1e-12));
            }
            last_qdot = norm(&out.qdot);
            for (v, qd) in q.iter_mut().zip(&out.qdot) {
                *v += qd * dt;
            }
        }
        let (dp, _) = pose_errors(&tip_of(&model, &q), &target);
        eprintln!(
            "{composition:?}: error {e0:.3} -> {dp:.3} (min {e_min:.3}), final |q̇| {last_qdot:.2e}"
        );
        assert!(
            dp < e0 - 0.3,
            "{composition:?}: the arm did not stretch towards the target: {e0} -> {dp}"
        );
        assert!(
            dp > 1.0,
            "{composition:?}: an unreachable target was reached? {dp}"
        );
        assert!(
            last_qdot < 0.05,
            "{composition:?}: still moving at |q̇| = {last_qdot}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Property: the default Jaco² hierarchy under random waypoints.

/// Outcome of one rollout: the worst excursions seen.
#[derive(Debug, Default, Clone)]
struct Excursions {
    /// Largest distance beyond a physical joint limit [rad] (≤ 0 = never left).
    physical: f64,
    /// Largest distance beyond a joint safety threshold [rad].
    safety: f64,
    /// Smallest manipulability seen.
    w_min: f64,
    /// The manipulability level's safety threshold σ_s.
    w_safety: f64,
    /// Largest one-step change |w_{k+1} − w_k|.
    w_step: f64,
}

impl Excursions {
    /// How far w may fall below σ_s: one step's change (the discretization), plus 10 % of σ_s
    /// for what the joint-limit levels above it may do to it (NSB does not compensate upper
    /// levels along lower ones) and the curvature of w.
    fn w_bound(&self) -> f64 {
        self.w_step + 0.1 * self.w_safety
    }
}

/// Start at Home, visit `waypoints` (offsets from the start tip [m], rotations [rad]) for
/// `seconds` each at the configured rate, integrating q += q̇ dt.
fn rollout(
    cfg: &setik::config::Config,
    waypoints: &[([f64; 3], [f64; 3])],
    seconds: f64,
) -> Excursions {
    let mut s = cfg.solver().expect("default solver");
    let pose = s.level_index("ee_pose").expect("ee_pose level");
    let (w_rows, w_safety) = cfg
        .hierarchy
        .levels
        .iter()
        .find_map(|l| match (l.task(), l.role()) {
            (Task::Manipulability(m), Role::SetBased(t)) => {
                Some((m.rows(), t.lower().expect("a lower side").safety))
            }
            _ => None,
        })
        .expect("a set-based manipulability level");
    let dt = 1.0 / cfg.timing.rate_hz;
    let mut out = s.output();
    let mut q = HOME.to_vec();
    let start = tip_of(&cfg.model, &q);
    let mut ex = Excursions {
        physical: f64::NEG_INFINITY,
        safety: f64::NEG_INFINITY,
        w_min: f64::INFINITY,
        w_safety,
        w_step: 0.0,
    };
    let mut d = cfg.model.data();
    let mut w_last: Option<f64> = None;
    for (dp, dr) in waypoints {
        let target = Isometry3::from_parts(
            Translation3::from(start.translation.vector + Vector3::from(*dp)),
            UnitQuaternion::from_scaled_axis(Vector3::from(*dr)) * start.rotation,
        );
        s.set_target(pose, Target::Pose(target), &[0.0; 6]).unwrap();
        for _ in 0..(seconds / dt) as usize {
            s.step(&q, &mut out).expect("step");
            for (v, qd) in q.iter_mut().zip(&out.qdot) {
                *v += qd * dt;
            }
            for (j, joint) in cfg.model.joints.iter().enumerate() {
                ex.physical = ex.physical.max(joint.lower - q[j]).max(q[j] - joint.upper);
            }
            for l in &s.hierarchy().levels {
                if let (Role::SetBased(t), Task::JointPosition(jp)) = (l.role(), l.task()) {
                    ex.safety = ex.safety.max(-t.margin_to_safety(q[jp.joint()]));
                }
            }
            // w at the new q (out.value of the manipulability level is that of the q the step was computed at).
            setik::model::forward_kinematics(&cfg.model, &mut d, &q);
            let w = setik::task::manipulability::value(&d, w_rows);
            ex.w_min = ex.w_min.min(w);
            if let Some(wl) = w_last {
                ex.w_step = ex.w_step.max((w - wl).abs());
            }
            w_last = Some(w);
        }
    }
    ex
}

fn waypoint() -> impl Strategy<Value = ([f64; 3], [f64; 3])> {
    let r = 0.3 / 3f64.sqrt();
    (
        [-r..r, -r..r, -r..r],
        [-0.5f64..0.5, -0.5f64..0.5, -0.5f64..0.5],
    )
}

proptest! {
    #![proptest_config(ProptestConfig {
        // 64 cases in release (`cargo test --release --test hierarchy`); a debug step of the
        // default hierarchy costs ~1 ms, so plain `cargo test` runs 12 to stay fast.
        cases: if cfg!(debug_assertions) { 12 } else { 64 },
        rng_seed: RngSeed::Fixed(0x005e_714b),
        failure_persistence: None,
        max_shrink_iters: if cfg!(debug_assertions) { 8 } else { 64 },
        ..ProptestConfig::default()
    })]

    /// Random waypoint sequences (targets within 0.3 m of the start tip, up to 0.5 rad per axis),
    /// 1.5 s each at the control rate: the joints never leave their physical limits, never pass a
    /// safety threshold by more than the discretization bound, and the manipulability never falls
    /// far below its safety threshold.
    ///
    /// Discretization bound: the solver acts on the sampled state, so within one step of dt a joint
    /// can travel at most max_i(q̇_max,i)·dt (saturation guarantees |q̇_i| ≤ q̇_max,i) past the
    /// threshold it was heading to; with the Jaco² limits (0.838 rad/s) at 100 Hz that is
    /// 8.4 mrad, less than the 0.05 rad safety margin of the default, so the physical limits are
    /// never reached. Manipulability: w ≥ σ_s − (its largest one-step change + 10 % of σ_s), see
    /// `Excursions::w_bound`. 64 cases pass in release with the current src; the manipulability
    /// part fails on other sequences (`manipulability_safety_threshold_holds_when_active`).
    #[test]
    fn default_hierarchy_respects_limits(waypoints in proptest::collection::vec(waypoint(), 2..4)) {
        let cfg = setik::config::load_default().unwrap();
        let bound = cfg.params.velocity_limits.iter().cloned().fold(0.0, f64::max) / cfg.timing.rate_hz;
        let ex = rollout(&cfg, &waypoints, 1.5);
        prop_assert!(ex.physical <= 0.0, "left a physical limit by {} rad: {ex:?}", ex.physical);
        prop_assert!(ex.safety <= bound, "passed a safety threshold by {} > {bound} rad: {ex:?}", ex.safety);
        prop_assert!(
            ex.w_min >= ex.w_safety - ex.w_bound(),
            "manipulability {} below σ_s − bound = {} − {}: {ex:?}",
            ex.w_min,
            ex.w_safety,
            ex.w_bound()
        );
    }
}

/// A set-based manipulability level must keep w ≥ σ_s (up to the bound of
/// `Excursions::w_bound`) when the pose target pulls the arm towards a singularity. The default
/// hierarchy (σ_s = 0.005, σ_a = 0.006, ε = 0.05), on three waypoint sequences of the kind
/// `default_hierarchy_respects_limits` draws (found by a seeded search over 400 of them). It
/// failed before the fix (see the report): near σ_s, ‖∂w/∂q‖ ≈ 0.035 is below the damping
/// threshold ε = 0.05, so the manipulability level's inverse and projector are damped
/// (λ² = (1 − (0.035/0.05)²)·λ_max² ≈ 0.5 λ_max²) although the 1-row task is nowhere near
/// singular. With no joint limit active, the manipulability level is the top inserted one, yet
/// J_w q̇ ≈ −0.03…−0.06 where eq. (10) asks K(σ_s − w) > 0: about half of the pose task's push
/// on w leaks through the damped projector, and w falls to 0.0007–0.0035. The control run with
/// ε = 0.005 (below ‖∂w/∂q‖) holds the threshold on the same sequences.
#[test]
fn manipulability_safety_threshold_holds_when_active() {
    type Waypoints = [([f64; 3], [f64; 3])];
    let cases: [&Waypoints; 3] = [
        &[
            (
                [
                    0.07632430102689304,
                    0.14595443566358335,
                    -0.008787736018903283,
                ],
                [
                    0.2990772776279279,
                    -0.3154306001331373,
                    -0.35799598212755923,
                ],
            ),
            (
                [
                    0.10739596954349208,
                    -0.13078681188494218,
                    0.14956373490544478,
                ],
                [
                    -0.10773168445106396,
                    0.22757658056868124,
                    -0.4976725152707979,
                ],
            ),
        ],
        &[
            (
                [
                    0.15361197710676525,
                    0.1162946855265304,
                    0.020679352692713388,
                ],
                [
                    -0.44901377006884835,
                    -0.0308670969980418,
                    -0.286848375599136,
                ],
            ),
            (
                [0.026036453482675342, 0.095659820666018, 0.00332221659358144],
                [
                    0.12066419668739226,
                    0.46949851797380004,
                    -0.03551859647553879,
                ],
            ),
            (
                [
                    0.13722701517064445,
                    0.14955219120687333,
                    0.04931879097245313,
                ],
                [-0.3837366133690848, 0.27666417013240285, 0.3748347859921849],
            ),
        ],
        &[
            (
                [
                    0.16020041598965512,
                    -0.14511287024158243,
                    -0.08349800354249792,
                ],
                [
                    0.3455258724893435,
                    0.23299371958433313,
                    -0.42059583292588276,
                ],
            ),
            (
                [
                    0.021852376238872092,
                    0.11321612605847914,
                    0.026882858507352884,
                ],
                [
                    0.18603963472202678,
                    0.4529969174156955,
                    -0.14146272232886692,
                ],
            ),
            (
                [
                    0.015184835449334293,
                    0.043789528435351784,
                    0.13391812837554384,
                ],
                [0.2627444926892002, -0.3469484594812061, -0.4570574434370893],
            ),
        ],
    ];
    let cfg = setik::config::load_default().unwrap();
    let mut small_eps = cfg.clone();
    small_eps.params.damping.threshold = 0.005;
    let mut failures = Vec::new();
    for (i, waypoints) in cases.iter().enumerate() {
        let ex = rollout(&cfg, waypoints, 1.5);
        assert!(ex.physical <= 0.0, "{ex:?}");
        if ex.w_min < ex.w_safety - ex.w_bound() {
            let control = rollout(&small_eps, waypoints, 1.5);
            failures.push(format!(
                "case {i}: w fell to {:.4} < σ_s − bound = {} − {:.4} (with ε = 0.005: {:.4})",
                ex.w_min,
                ex.w_safety,
                ex.w_bound(),
                control.w_min
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "the manipulability safety threshold is not held:\n{}",
        failures.join("\n")
    );
}
