//! The task interface (issue 10, part 1): a task owns its target, a level is valid by
//! construction, and bad input is refused with a reason, never a panic.

mod common;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use setik::hierarchy::LevelError;
use setik::set_based::{Side, Thresholds};
use setik::task::{Gradient, ManipulabilityRows, TaskError};
use setik::{Hierarchy, Level, Role, Solver, SolverParams, Target, Task};

const HOME: [f64; 7] = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88];

fn limits() -> Thresholds {
    Thresholds::new(
        0.0,
        6.0,
        Some(Side {
            safety: 1.0,
            activation: 1.2,
        }),
        Some(Side {
            safety: 5.0,
            activation: 4.8,
        }),
    )
    .unwrap()
}

fn pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.1, -0.2, 0.5),
        UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
    )
}

#[test]
fn levels_are_refused_with_a_reason() {
    let e = Level::new("p", Task::pose(), Role::SetBased(limits()), 1.0).unwrap_err();
    assert!(matches!(e, LevelError::NotScalar { rows: 6, .. }), "{e}");
    assert!(e.to_string().contains("cannot be set-based"), "{e}");

    let e = Level::new("j", Task::joint_position(0), Role::Equality, f64::NAN).unwrap_err();
    assert!(matches!(e, LevelError::Gain { .. }), "{e}");
    let e = Level::new("j", Task::joint_position(0), Role::Equality, -1.0).unwrap_err();
    assert!(e.to_string().contains("≥ 0"), "{e}");

    let e = Level::new("g", Task::joint_positions(vec![]), Role::Equality, 1.0).unwrap_err();
    assert!(e.to_string().contains("0 rows"), "{e}");
    let e = Level::new(
        "g",
        Task::joint_positions((0..9).collect()),
        Role::Equality,
        1.0,
    )
    .unwrap_err();
    assert!(e.to_string().contains("9 rows"), "{e}");

    let e = Level::new("p", Task::pose(), Role::Equality, 1.0)
        .unwrap()
        .with_gains(&[1.0, 2.0])
        .unwrap_err();
    assert!(e.to_string().contains("2 gains for 6 rows"), "{e}");

    // A set-based level's desired value is its safety threshold (eq. 10).
    let with_target = Task::joint_position(0)
        .with_target(Target::Scalar(1.0))
        .unwrap();
    let e = Level::new("j", with_target, Role::SetBased(limits()), 1.0).unwrap_err();
    assert!(matches!(e, LevelError::SetBasedTarget { .. }), "{e}");
    let e = Level::new("j", Task::joint_position(0), Role::SetBased(limits()), 1.0)
        .unwrap()
        .with_target(Target::Scalar(1.0))
        .unwrap_err();
    assert!(matches!(e, LevelError::SetBasedTarget { .. }), "{e}");
}

#[test]
fn targets_are_checked_by_their_task_and_kept_on_error() {
    let mut t = Task::position();
    let e = t.set_target(Target::Scalar(1.0), &[0.0]).unwrap_err();
    assert!(matches!(e, TaskError::TargetKind { .. }), "{e}");
    let p = Vector3::new(0.1, 0.2, 0.3);
    t.set_target(Target::Position(p), &[0.0; 3]).unwrap();
    let e = t
        .set_target(
            Target::Position(Vector3::new(f64::NAN, 0.0, 0.0)),
            &[0.0; 3],
        )
        .unwrap_err();
    assert!(matches!(e, TaskError::NonFiniteTarget { .. }), "{e}");
    let e = t.set_target(Target::Position(p), &[0.0; 2]).unwrap_err();
    assert!(matches!(e, TaskError::RateLen { got: 2, .. }), "{e}");
    let e = t
        .set_target(Target::Position(p), &[0.0, f64::INFINITY, 0.0])
        .unwrap_err();
    assert!(matches!(e, TaskError::NonFiniteRate { .. }), "{e}");
    assert_eq!(
        t.target(),
        Some(Target::Position(p)),
        "refused targets leave it"
    );

    // A frame task takes its part of a pose, with a 6-entry twist or its own 3 entries.
    t.set_target(Target::Pose(pose()), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
        .unwrap();
    assert_eq!(
        t.target(),
        Some(Target::Position(pose().translation.vector))
    );
    let mut o = Task::orientation();
    o.set_target(Target::Pose(pose()), &[0.0; 3]).unwrap();
    assert_eq!(o.target(), Some(Target::Orientation(pose().rotation)));
    let mut full = Task::pose();
    let e = full.set_target(Target::Position(p), &[0.0; 6]).unwrap_err();
    assert!(matches!(e, TaskError::TargetKind { .. }), "{e}");
    assert_eq!(full.target(), None);

    let mut g = Task::joint_positions(vec![1, 3]);
    let e = g.set_target(Target::Scalar(0.0), &[0.0, 0.0]).unwrap_err();
    assert!(matches!(e, TaskError::TargetKind { .. }), "{e}");
    let mut d = [0.0; 8];
    d[..2].copy_from_slice(&[0.5, 0.7]);
    g.set_target(Target::Joints(d), &[0.0; 2]).unwrap();
    assert_eq!(g.target(), Some(Target::Joints(d)));
    g.hold_current();
    assert_eq!(g.target(), None);
}

#[test]
fn the_solver_refuses_tasks_that_do_not_fit_its_model() {
    let model = common::jaco2();
    let params = SolverParams::defaults_for(&model);
    for task in [
        Task::joint_position(7),
        Task::joint_positions(vec![0, 9]),
        Task::joint_positions(vec![2, 2]),
    ] {
        let levels = vec![Level::new("bad", task.clone(), Role::Equality, 1.0).unwrap()];
        let e =
            Solver::new(model.clone(), Hierarchy { levels }, params.clone()).expect_err("refused");
        assert!(e.to_string().contains("\"bad\""), "{task:?}: {e}");
    }
}

#[test]
fn solver_targets_go_to_the_task() {
    let model = common::jaco2();
    let levels = vec![
        Level::new(
            "limit",
            Task::joint_position(1),
            Role::SetBased(limits()),
            1.0,
        )
        .unwrap(),
        Level::new("pose", Task::pose(), Role::Equality, 2.0).unwrap(),
        Level::new(
            "w/twin",
            Task::manipulability(ManipulabilityRows::Pose, Gradient::Analytic),
            Role::Optimization { twin_of: None },
            0.5,
        )
        .unwrap()
        .with_target(Target::Scalar(1.2))
        .unwrap(),
    ];
    let params = SolverParams::defaults_for(&model);
    let mut s = Solver::new(model, Hierarchy { levels }, params).unwrap();
    let mut out = s.output();

    // Without a target, the pose level holds the pose of its first step: σ̃ = 0.
    s.step(&HOME, &mut out).unwrap();
    assert!(out.error[1] < 1e-12, "{}", out.error[1]);
    assert_eq!(
        s.hierarchy().levels[1].target(),
        Some(Target::Pose(out.tip))
    );

    let e = s.set_target(0, Target::Scalar(2.0), &[0.0]).unwrap_err();
    assert!(matches!(e, LevelError::SetBasedTarget { .. }), "{e}");
    let e = s
        .set_target(9, Target::Pose(pose()), &[0.0; 6])
        .unwrap_err();
    assert!(matches!(e, LevelError::NoLevel { index: 9 }), "{e}");
    let e = s
        .set_target(2, Target::Pose(pose()), &[0.0; 6])
        .unwrap_err();
    assert!(e.to_string().contains("\"w/twin\""), "{e}");

    s.set_target(1, Target::Pose(pose()), &[0.0; 6]).unwrap();
    assert_eq!(s.hierarchy().levels[1].target(), Some(Target::Pose(pose())));
    s.hold_current();
    assert_eq!(s.hierarchy().levels[1].target(), None);
    // The optimization level keeps its target: hold_current is for equality levels.
    assert_eq!(s.hierarchy().levels[2].target(), Some(Target::Scalar(1.2)));
}
