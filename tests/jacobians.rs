//! Every analytic derivative of the crate against central finite differences, with one generic
//! checker: the frame-task Jacobians (position, orientation, pose), the joint task, the
//! manipulability gradient (analytic and the paper's Algorithm 1) and the kinematic Hessian, on
//! seeded random configurations of the Jaco², the planar 3R and a mixed revolute/prismatic chain.
//!
//! Frame convention under test: rows `[linear; angular]`, everything in the base frame; the
//! angular rows are ω with Ṙ Rᵀ = [ω]×, so their finite difference is log(R(q+h) R(q−h)ᵀ)/(2h).

mod common;
use common::fk;

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};
use setik::config::SplitMix64;
use setik::model::jacobian_derivative_column;
use setik::task::manipulability::{self, Gradient, ManipulabilityRows};
use setik::task::{Context, Rows, Shared};
use setik::{Data, Model, Task};

/// Step of the central differences of FK quantities [rad or m].
const H: f64 = 1e-6;

/// A spatial 5-DOF chain R-P-R-P-R with tilted joint frames and a fixed tip offset: exercises the
/// prismatic branches of the Jacobian and of the kinematic Hessian.
fn mixed_rprpr() -> Model {
    let urdf = r#"<?xml version="1.0"?>
<robot name="rprpr">
  <link name="l0"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <link name="l5"/><link name="tip"/>
  <joint name="r1" type="revolute"><parent link="l0"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="p2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0.1" rpy="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="0.3" velocity="1" effort="1"/></joint>
  <joint name="r3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.2 0" rpy="0 0.3 0"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="p4" type="prismatic"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.1 0 0" rpy="0 0 0.4"/><axis xyz="0 0.6 0.8"/>
    <limit lower="0" upper="0.5" velocity="1" effort="1"/></joint>
  <joint name="r5" type="continuous"><parent link="l4"/><child link="l5"/>
    <origin xyz="0 0.1 0.15" rpy="-0.5 0 0.1"/><axis xyz="0 1 0"/></joint>
  <joint name="tool" type="fixed"><parent link="l5"/><child link="tip"/>
    <origin xyz="0.05 0.1 0.3" rpy="0.1 0.2 0.3"/></joint>
</robot>"#;
    Model::from_urdf_str(urdf, "<rprpr>", "l0", "tip").expect("mixed chain loads")
}

/// The models the FK derivatives are checked on, with how many random configurations each.
fn models() -> Vec<(&'static str, Model, usize)> {
    vec![
        ("jaco2", common::jaco2(), 200),
        ("planar3r", common::planar3r(), 200),
        ("rprpr", mixed_rprpr(), 200),
    ]
}

// --- The generic checker --------------------------------------------------------------------

/// A value σ(q) in a form whose difference can be taken.
enum Sigma {
    /// In a vector space: the difference is a subtraction.
    Vector(DVector<f64>),
    /// A rotation: the difference of R₊ and R₋ is log(R₊ R₋ᵀ), a rotation vector in the base frame.
    Rotation(UnitQuaternion<f64>),
    /// Position and rotation, differences stacked `[linear; angular]`.
    Pose(Vector3<f64>, UnitQuaternion<f64>),
}

fn log_rel(plus: &UnitQuaternion<f64>, minus: &UnitQuaternion<f64>) -> Vector3<f64> {
    (plus * minus.inverse()).scaled_axis()
}

fn difference(plus: &Sigma, minus: &Sigma) -> DVector<f64> {
    match (plus, minus) {
        (Sigma::Vector(a), Sigma::Vector(b)) => a - b,
        (Sigma::Rotation(a), Sigma::Rotation(b)) => {
            DVector::from_column_slice(log_rel(a, b).as_slice())
        }
        (Sigma::Pose(pa, ra), Sigma::Pose(pb, rb)) => {
            let (dp, dr) = (pa - pb, log_rel(ra, rb));
            DVector::from_iterator(6, dp.iter().chain(dr.iter()).copied())
        }
        _ => unreachable!("mismatched values"),
    }
}

/// Central differences: column i = diff(σ(q + h eᵢ), σ(q − h eᵢ)) / 2h.
fn central_jacobian(q: &[f64], h: f64, eval: &dyn Fn(&[f64]) -> Sigma) -> DMatrix<f64> {
    let mut cols = Vec::with_capacity(q.len());
    let mut qp = q.to_vec();
    for i in 0..q.len() {
        qp[i] = q[i] + h;
        let plus = eval(&qp);
        qp[i] = q[i] - h;
        let minus = eval(&qp);
        qp[i] = q[i];
        cols.push(difference(&plus, &minus) / (2.0 * h));
    }
    DMatrix::from_columns(&cols)
}

/// Check `analytic` (m×n) against central differences of `eval` at `q`:
/// max |analytic − numeric| ≤ abs + rel · max |analytic|. Returns the error.
fn check(
    label: &str,
    analytic: &DMatrix<f64>,
    q: &[f64],
    h: f64,
    eval: &dyn Fn(&[f64]) -> Sigma,
    abs: f64,
    rel: f64,
) -> f64 {
    let numeric = central_jacobian(q, h, eval);
    assert_eq!(analytic.shape(), numeric.shape(), "{label}: shape");
    assert!(
        analytic.iter().all(|v| v.is_finite()),
        "{label}: non-finite {analytic}"
    );
    let err = (analytic - &numeric).amax();
    let bound = abs + rel * analytic.amax();
    assert!(
        err <= bound,
        "{label} at q = {q:?}: error {err:e} > {bound:e}\nanalytic {analytic}numeric {numeric}"
    );
    err
}

// --- Tasks: σ(q) and J(q) -------------------------------------------------------------------

fn task_value(task: &Task, model: &Model, q: &[f64]) -> Sigma {
    let d = fk(model, q);
    let p = d.tip.translation.vector;
    match task {
        Task::Position(_) => Sigma::Vector(DVector::from_column_slice(p.as_slice())),
        Task::Orientation(_) => Sigma::Rotation(d.tip.rotation),
        Task::Pose(_) => Sigma::Pose(p, d.tip.rotation),
        Task::JointPosition(t) => Sigma::Vector(DVector::from_element(1, q[t.joint()])),
        Task::JointPositions(t) => Sigma::Vector(DVector::from_iterator(
            t.joints().len(),
            t.joints().iter().map(|&j| q[j]),
        )),
        Task::Manipulability(t) => Sigma::Vector(DVector::from_element(
            1,
            manipulability::value(&d, t.rows()),
        )),
        Task::OrientationCone(t) => Sigma::Vector(DVector::from_element(
            1,
            cone_angle(&(d.tip.rotation * t.axis().into_inner()), &t.direction()),
        )),
        // Their values need obstacles: checked against finite differences in tests/collision.rs.
        Task::Distance(_) => panic!("distance tasks are checked in tests/collision.rs"),
    }
}

/// The crate's J(q) for `task`, from the task's own evaluation (the one the solver calls); for
/// manipulability also returns w.
fn task_jacobian(task: &Task, model: &Model, q: &[f64]) -> (DMatrix<f64>, f64) {
    let d = fk(model, q);
    let n = model.dof();
    let m = task.dim();
    let mut task = task.clone();
    let mut shared = Shared::for_tasks(model, [&task]);
    shared.begin_step();
    let (mut value, mut error, mut rate) = (f64::NAN, vec![f64::NAN; m], vec![f64::NAN; m]);
    let mut jacobian = DMatrix::from_element(m, n, f64::NAN);
    task.evaluate(
        &mut Context {
            model,
            data: &d,
            q,
            shared: &mut shared,
        },
        &mut Rows {
            value: &mut value,
            error: &mut error,
            rate: &mut rate,
            jacobian: &mut jacobian,
        },
    );
    let w = match task {
        Task::Manipulability(_) => value,
        _ => f64::NAN,
    };
    (jacobian, w)
}

/// Check `task`'s Jacobian on every model at seeded random configurations.
fn check_task_on_all_models(task_for: impl Fn(&Model) -> Vec<Task>, abs: f64) {
    for (name, model, count) in models() {
        let mut rng = SplitMix64(0x5eed ^ count as u64);
        for _ in 0..count {
            let q = common::random_q(&model, &mut rng);
            for task in task_for(&model) {
                let (analytic, _) = task_jacobian(&task, &model, &q);
                let label = format!("{name} {task:?}");
                check(
                    &label,
                    &analytic,
                    &q,
                    H,
                    &|q| task_value(&task, &model, q),
                    abs,
                    0.0,
                );
            }
        }
    }
}

// --- Frame and joint tasks ------------------------------------------------------------------

#[test]
fn position_rows_match_central_differences_of_the_tip_position() {
    check_task_on_all_models(|_| vec![Task::position()], 1e-8);
}

#[test]
fn orientation_rows_match_log_of_relative_rotation() {
    check_task_on_all_models(|_| vec![Task::orientation()], 1e-8);
}

#[test]
fn pose_is_the_full_geometric_jacobian_linear_then_angular() {
    check_task_on_all_models(|_| vec![Task::pose()], 1e-8);
    // And Task::pose() is data.jacobian itself, with the linear rows first.
    let model = common::jaco2();
    let q = [0.3, 2.0, -0.4, 1.5, 0.7, 3.0, -1.0];
    let d = fk(&model, &q);
    let (pose, _) = task_jacobian(&Task::pose(), &model, &q);
    assert_eq!(
        pose,
        DMatrix::from_column_slice(6, 7, d.jacobian.as_slice())
    );
    let (pos, _) = task_jacobian(&Task::position(), &model, &q);
    let (ori, _) = task_jacobian(&Task::orientation(), &model, &q);
    assert_eq!(pos, pose.rows(0, 3));
    assert_eq!(ori, pose.rows(3, 3));
}

#[test]
fn joint_task_is_a_unit_row() {
    check_task_on_all_models(
        |m| {
            let mut tasks: Vec<Task> = (0..m.dof()).map(Task::joint_position).collect();
            // The grouped form: one unit row per joint, in the order given.
            tasks.push(Task::joint_positions(
                (0..m.dof()).rev().step_by(2).collect(),
            ));
            tasks
        },
        1e-9,
    );
    let model = common::jaco2();
    let q = [0.1; 7];
    for joint in 0..7 {
        let (j, _) = task_jacobian(&Task::joint_position(joint), &model, &q);
        let mut e = DMatrix::zeros(1, 7);
        e[(0, joint)] = 1.0;
        assert_eq!(j, e, "joint {joint}");
    }
    let joints = vec![5, 1, 3];
    let (j, _) = task_jacobian(&Task::joint_positions(joints.clone()), &model, &q);
    let mut e = DMatrix::zeros(3, 7);
    for (row, &col) in joints.iter().enumerate() {
        e[(row, col)] = 1.0;
    }
    assert_eq!(j, e);
}

// --- Orientation cone -------------------------------------------------------------------------

/// The angle between unit vectors `a` and `d` by Kahan's formula 2·atan2(|a − d|, |a + d|),
/// written apart from the crate's atan2(|a × d|, a·d) and as exact at every angle.
fn cone_angle(a: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
    2.0 * (a - d).norm().atan2((a + d).norm())
}

#[test]
fn orientation_cone_row_matches_central_differences_of_the_angle() {
    use nalgebra::Unit;
    use setik::task::OrientationCone;
    let mut checked = 0;
    for (name, model, count) in models() {
        let mut rng = SplitMix64(0xc0e ^ count as u64);
        for _ in 0..count {
            let q = common::random_q(&model, &mut rng);
            // A random tool axis and direction each time, and the cup-upright pair.
            let mut random_unit = || {
                let v = Vector3::from_fn(|_, _| 2.0 * rng.next_f64() - 1.0);
                Unit::new_normalize(v + Vector3::new(1e-3, 0.0, 0.0))
            };
            let pairs = [
                (random_unit(), random_unit()),
                (Vector3::z_axis(), Vector3::z_axis()),
            ];
            for (axis, direction) in pairs {
                let task = Task::OrientationCone(OrientationCone::new(axis, direction));
                let d = fk(&model, &q);
                let theta = cone_angle(&(d.tip.rotation * axis.into_inner()), &direction);
                // Away from the apex and its opposite, where θ is not differentiable and its
                // curvature (≈ 1/θ) would dominate the differences.
                if !(0.05..PI - 0.05).contains(&theta) {
                    continue;
                }
                let (analytic, _) = task_jacobian(&task, &model, &q);
                check(
                    &format!("{name} {task:?}"),
                    &analytic,
                    &q,
                    H,
                    &|q| task_value(&task, &model, q),
                    1e-8,
                    0.0,
                );
                checked += 1;
            }
        }
    }
    assert!(
        checked > 800,
        "only {checked} configurations away from the apex"
    );
}

#[test]
fn orientation_cone_is_the_tilt_alone_and_asks_nothing_at_its_apex() {
    use nalgebra::Unit;
    use setik::task::OrientationCone;
    let model = common::jaco2();
    let q = [0.3, 2.0, -0.4, 1.5, 0.7, 3.0, -1.0];
    let d = fk(&model, &q);
    let axis = Vector3::z_axis();
    let a = d.tip.rotation * axis.into_inner();
    // The direction 0.4 rad from the axis: the row is −ûᵀ J_ω, a unit tilt about û = â × d̂.
    let tilt = Unit::new_normalize(a.cross(&Vector3::new(0.3, -0.2, 0.9)));
    let direction = nalgebra::UnitQuaternion::from_axis_angle(&tilt, 0.4) * Unit::new_unchecked(a);
    let cone = Task::OrientationCone(OrientationCone::new(axis, direction));
    let (j, _) = task_jacobian(&cone, &model, &q);
    let u = a.cross(&direction).normalize();
    let j_omega = d.jacobian.fixed_rows::<3>(3);
    let expected = -(u.transpose() * j_omega);
    assert!((&j - DMatrix::from_row_slice(1, 7, expected.as_slice())).amax() < 1e-12);
    // At the apex (the direction is the axis) the row is zero.
    let apex = Task::OrientationCone(OrientationCone::new(axis, Unit::new_normalize(a)));
    let (j, _) = task_jacobian(&apex, &model, &q);
    assert_eq!(j, DMatrix::zeros(1, 7));
}

// --- Manipulability ---------------------------------------------------------------------------

const ALL_ROWS: [ManipulabilityRows; 2] = [ManipulabilityRows::Pose, ManipulabilityRows::Position];

fn row_count(rows: ManipulabilityRows) -> usize {
    match rows {
        ManipulabilityRows::Pose => 6,
        ManipulabilityRows::Position => 3,
    }
}

/// Singular values of the rows of J the measure is taken of.
fn singular_values(d: &Data, rows: ManipulabilityRows) -> DVector<f64> {
    d.jacobian.rows(0, row_count(rows)).singular_values()
}

/// w = sqrt(det(J Jᵀ)) = Π σᵢ, from the SVD: independent of the crate and, unlike the Gram
/// determinant, accurate near singularities.
fn reference_w(d: &Data, rows: ManipulabilityRows) -> f64 {
    singular_values(d, rows).iter().product()
}

/// Condition number κ of the rows of J the measure is taken of.
fn condition(d: &Data, rows: ManipulabilityRows) -> f64 {
    let sv = singular_values(d, rows);
    sv.max() / sv.min()
}

/// Relative accuracy to expect of w computed from A = J Jᵀ (a determinant or a Cholesky factor):
/// forming A squares κ, so rounding perturbs w by up to about ε κ².
fn w_rel_tol(d: &Data, rows: ManipulabilityRows) -> f64 {
    let kappa = condition(d, rows);
    1e-12 + 64.0 * f64::EPSILON * kappa * kappa
}

/// Random configurations are compared against finite differences only where J is well
/// conditioned: near a singularity w has a kink at σ_min = 0 within a few steps, and the Gram
/// determinant loses ε κ², so the *oracle* fails there. Singular and near-singular
/// configurations are tested on purpose below.
const MAX_CONDITION: f64 = 1e3;

/// Models with a non-degenerate manipulability for the given rows.
fn manipulability_models(rows: ManipulabilityRows) -> Vec<(&'static str, Model)> {
    match rows {
        ManipulabilityRows::Pose => vec![("jaco2", common::jaco2())],
        // 5 DOF, spatial: a 3×5 position Jacobian of full rank.
        ManipulabilityRows::Position => {
            vec![("jaco2", common::jaco2()), ("rprpr", mixed_rprpr())]
        }
    }
}

/// Seeded random, well-conditioned configurations of `model` (at least 90% of `count` drawn).
fn well_conditioned_configurations(
    model: &Model,
    rows: ManipulabilityRows,
    seed: u64,
    count: usize,
) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64(seed);
    let qs: Vec<Vec<f64>> = (0..count)
        .map(|_| common::random_q(model, &mut rng))
        .filter(|q| condition(&fk(model, q), rows) <= MAX_CONDITION)
        .collect();
    assert!(
        qs.len() * 10 >= count * 9,
        "only {} of {count} usable",
        qs.len()
    );
    qs
}

#[test]
fn manipulability_analytic_gradient_matches_central_differences() {
    for rows in ALL_ROWS {
        for (name, model) in manipulability_models(rows) {
            let task = Task::manipulability(rows, Gradient::Analytic);
            for q in well_conditioned_configurations(&model, rows, 0xa11a, 200) {
                let (g, w) = task_jacobian(&task, &model, &q);
                let d = fk(&model, &q);
                let tol = w_rel_tol(&d, rows);
                let w_ref = reference_w(&d, rows);
                assert!(w > 0.0, "{name} {rows:?}: w = {w} at {q:?}");
                assert!(
                    (w - w_ref).abs() <= tol * w_ref,
                    "{name} {rows:?}: w {w} vs Π σ {w_ref}"
                );
                let w_value = manipulability::value(&d, rows);
                assert!(
                    (w - w_value).abs() <= tol * w,
                    "{name} {rows:?}: {w} vs {w_value}"
                );
                let label = format!("{name} manipulability {rows:?} analytic");
                check(
                    &label,
                    &g,
                    &q,
                    1e-5,
                    &|q| task_value(&task, &model, q),
                    1e-12,
                    1e-6,
                );
                if name == "jaco2" {
                    // w is invariant to turning the whole arm (q1) and to turning the tool about
                    // its own axis (q7: the end effector lies on that axis).
                    assert!(g[0].abs() <= 1e-10 && g[6].abs() <= 1e-10, "{g}");
                }
            }
        }
    }
}

#[test]
fn manipulability_analytic_gradient_agrees_with_algorithm_1() {
    const STEP: f64 = 1e-7;
    for rows in ALL_ROWS {
        for (name, model) in manipulability_models(rows) {
            for q in well_conditioned_configurations(&model, rows, 0xa161, 200) {
                let analytic = Task::manipulability(rows, Gradient::Analytic);
                let algorithm_1 =
                    Task::manipulability(rows, Gradient::FiniteDifference { step: STEP });
                let (ga, wa) = task_jacobian(&analytic, &model, &q);
                let (gf, wf) = task_jacobian(&algorithm_1, &model, &q);
                let d = fk(&model, &q);
                let tol = w_rel_tol(&d, rows);
                assert!(
                    (wa - wf).abs() <= tol * wa,
                    "{name} {rows:?}: w {wa} vs {wf}"
                );
                let err = (&ga - &gf).amax();
                assert!(
                    err <= 1e-5 * ga.amax(),
                    "{name} {rows:?} at {q:?}: analytic {ga} vs Algorithm 1 {gf} (error {err:e})"
                );
                // Algorithm 1 is exactly the forward difference (w(q + Δ eᵢ) − w(q)) / Δ.
                let w0 = manipulability::value(&d, rows);
                for i in 0..model.dof() {
                    let mut qi = q.clone();
                    qi[i] += STEP;
                    let fwd = (manipulability::value(&fk(&model, &qi), rows) - w0) / STEP;
                    assert!((gf[i] - fwd).abs() <= 1e-9, "{name} {rows:?} joint {i}");
                }
            }
        }
    }
}

#[test]
fn manipulability_of_a_planar_arm_is_identically_zero_with_a_zero_gradient() {
    // The planar 3R has no z velocity and no roll/pitch: J Jᵀ is singular for both row choices,
    // everywhere. The output must still be finite: w = 0 and ∂w/∂q = 0.
    let model = common::planar3r();
    let mut rng = SplitMix64(33);
    for _ in 0..50 {
        let q = common::random_q(&model, &mut rng);
        for rows in ALL_ROWS {
            for gradient in [
                Gradient::Analytic,
                Gradient::FiniteDifference { step: 1e-7 },
            ] {
                let (g, w) = task_jacobian(&Task::manipulability(rows, gradient), &model, &q);
                assert_eq!(w, 0.0, "{rows:?} {gradient:?}");
                assert!(g.iter().all(|v| *v == 0.0), "{rows:?} {gradient:?}: {g}");
            }
        }
    }
}

// --- Singular configurations ------------------------------------------------------------------

/// Candle configurations of the Jaco²: joints 2, 4, 6 at π (arm straight up), turned about the
/// base (q1) and about the tool axis (q7), which keeps it straight; and all π. (Other values of
/// q3, q5 move the lateral offsets out of line and the arm is no longer exactly singular.)
fn candles() -> Vec<[f64; 7]> {
    let mut out = vec![[0.0, PI, 0.0, PI, 0.0, PI, 0.0], [PI; 7]];
    let mut rng = SplitMix64(0xca4d1e);
    for _ in 0..10 {
        let mut r = || (2.0 * rng.next_f64() - 1.0) * PI;
        out.push([r(), PI, 0.0, PI, 0.0, PI, r()]);
    }
    out
}

#[test]
fn manipulability_gradient_is_finite_at_the_candle_singularity() {
    let model = common::jaco2();
    // All zero (folded straight down, outside joint 2's range) is singular as well.
    for q in candles().into_iter().chain([[0.0; 7]]) {
        let d = fk(&model, &q);
        for rows in ALL_ROWS {
            let sv = singular_values(&d, rows);
            assert!(sv.min() < 1e-9, "{rows:?}: not singular at {q:?}: {sv}");
            let w0 = manipulability::value(&d, rows);
            assert!(w0 < 1e-12, "{rows:?}: w = {w0} at the candle {q:?}");
            // A bound on any sensible (sub)gradient: the steepest one-sided slope of w there.
            let mut slope: f64 = 0.0;
            for i in 0..7 {
                for s in [1e-6, -1e-6] {
                    let mut qi = q;
                    qi[i] += s;
                    let wi = manipulability::value(&fk(&model, &qi), rows);
                    slope = slope.max(((wi - w0) / s).abs());
                }
            }
            for gradient in [
                Gradient::Analytic,
                Gradient::FiniteDifference { step: 1e-7 },
            ] {
                let (g, w) = task_jacobian(&Task::manipulability(rows, gradient), &model, &q);
                assert!(w.is_finite() && w < 1e-12, "{rows:?} {gradient:?}: w = {w}");
                assert!(
                    g.iter().all(|v| v.is_finite()),
                    "{rows:?} {gradient:?}: gradient {g} at {q:?}"
                );
                assert!(
                    g.amax() <= 1.5 * slope + 1e-9,
                    "{rows:?} {gradient:?}: gradient {g} steeper than w itself ({slope})"
                );
            }
        }
    }
}

#[test]
fn manipulability_analytic_gradient_stays_accurate_near_the_candle() {
    let model = common::jaco2();
    let mut rng = SplitMix64(0x4ea2);
    for q0 in candles() {
        let mut q = q0;
        for qi in q.iter_mut() {
            *qi += 1e-2 * (2.0 * rng.next_f64() - 1.0);
        }
        for rows in ALL_ROWS {
            let task = Task::manipulability(rows, Gradient::Analytic);
            let (g, w) = task_jacobian(&task, &model, &q);
            assert!(w > 0.0);
            let label = format!("near-candle manipulability {rows:?}");
            check(
                &label,
                &g,
                &q,
                1e-6,
                &|q| task_value(&task, &model, q),
                1e-12,
                1e-5,
            );
        }
    }
}

// --- Kinematic Hessian --------------------------------------------------------------------------

#[test]
fn kinematic_hessian_matches_central_differences_of_jacobian_columns() {
    for (name, model, count) in models() {
        let n = model.dof();
        let mut rng = SplitMix64(0x4e55 ^ n as u64);
        for _ in 0..count / 4 {
            let q = common::random_q(&model, &mut rng);
            let d = fk(&model, &q);
            for j in 0..n {
                // Column i of `analytic` is ∂J_j/∂q_i.
                let cols: Vec<_> = (0..n)
                    .map(|i| {
                        DVector::from_column_slice(
                            jacobian_derivative_column(&model, &d, i, j).as_slice(),
                        )
                    })
                    .collect();
                let analytic = DMatrix::from_columns(&cols);
                let column_j = |q: &[f64]| {
                    Sigma::Vector(DVector::from_column_slice(
                        fk(&model, q).jacobian.column(j).as_slice(),
                    ))
                };
                check(
                    &format!("{name} ∂J_{j}/∂q"),
                    &analytic,
                    &q,
                    H,
                    &column_j,
                    1e-8,
                    0.0,
                );
            }
            // The linear rows are ∂p_e/∂q, so their derivative ∂²p_e/∂qᵢ∂qⱼ is symmetric.
            for i in 0..n {
                for j in 0..n {
                    let hij = jacobian_derivative_column(&model, &d, i, j);
                    let hji = jacobian_derivative_column(&model, &d, j, i);
                    assert!(
                        (hij.fixed_rows::<3>(0) - hji.fixed_rows::<3>(0)).amax() < 1e-12,
                        "{name}: linear Hessian not symmetric at ({i}, {j})"
                    );
                }
            }
        }
    }
}
