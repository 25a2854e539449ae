//! Timed trajectories (the FollowCartesianTrajectory action's goals) through the controller the
//! node runs: intermediate points passed through at speed, the last one reached and waited
//! for; the bounds never exceeded, and times that ask more refused naming the segment; the
//! path tolerance, per-axis goal tolerances, the goal time tolerance; what ends a running
//! one (a new goal, a waypoint, a servo command, a cancel); and a recording that replays.

mod common;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use setik::controller::{Controller, Event, Takeover, TrajectoryError};
use setik::trajectory::{Limits, TimedOptions, TimedPoint, Tolerance, Trajectory};

use common::{Arm, DT};

fn cfg() -> setik::config::Config {
    setik::config::load_default().unwrap()
}

/// Points at `offsets` [m] from the tip, at `times` [s], the tip's orientation kept.
fn points(arm: &Arm, offsets: &[[f64; 3]], times: &[f64]) -> Vec<TimedPoint> {
    let tip = arm.tip();
    offsets
        .iter()
        .zip(times)
        .map(|(o, t)| TimedPoint {
            time_s: *t,
            pose: Isometry3::from_parts(
                (tip.translation.vector + Vector3::from(*o)).into(),
                tip.rotation,
            ),
            twist: None,
        })
        .collect()
}

fn options() -> TimedOptions {
    TimedOptions {
        frame: UnitQuaternion::identity(),
        path: None,
        goal: None,
        time_tolerance_s: None,
        posture: None,
    }
}

fn ends(events: &[Event]) -> Option<&Event> {
    events.iter().find(|e| {
        matches!(
            e,
            Event::PathDone { .. }
                | Event::GoalBlocked { .. }
                | Event::GoalTimeout { .. }
                | Event::PathDropped { .. }
                | Event::PathToleranceViolated { .. }
                | Event::Cancelled { .. }
        )
    })
}

/// Three points 2 cm apart at 1.5 s each: the tip passes the first two without stopping (the
/// reference's speed there is the parabola's, well above zero), reaches the last within the
/// tolerance at its time, and the reference keeps the node's speed and acceleration bounds.
#[test]
fn intermediate_points_are_passed_through_and_the_last_is_reached() {
    let cfg = cfg();
    let limits = cfg.node.limits;
    let mut arm = Arm::new(&cfg);
    let pts = points(
        &arm,
        &[[0.0, 0.02, 0.0], [0.0, 0.04, 0.0], [0.0, 0.04, 0.02]],
        &[1.5, 3.0, 4.5],
    );
    // Off the control thread, as the action checks it: within the bounds.
    let planned = Trajectory::timed(arm.tip(), limits, &pts).unwrap();
    assert_eq!(planned.len(), 3);
    arm.c.trajectory(7, &pts, 0.0, options()).unwrap();
    let mut events = Vec::new();
    let mut speed_at_point_1 = 0.0;
    let (mut last, mut last_v) = (arm.c.desired_pose(), Vector3::zeros());
    let mut worst_v: f64 = 0.0;
    let mut worst_a: f64 = 0.0;
    for k in 0..((6.0 / DT) as usize) {
        events.extend(arm.tick());
        let d = arm.c.desired_pose();
        let v = (d.translation.vector - last.translation.vector) / DT;
        worst_v = worst_v.max(v.norm());
        if k > 0 {
            worst_a = worst_a.max((v - last_v).norm() / DT);
        }
        if (arm.t - 1.5).abs() < DT / 2.0 {
            speed_at_point_1 = v.norm();
        }
        (last, last_v) = (d, v);
    }
    assert_eq!(events.first(), Some(&Event::TrajectoryStarted { id: 7 }));
    assert!(
        matches!(ends(&events), Some(Event::PathDone { .. })),
        "{events:?}"
    );
    let mean = 0.02 / 1.5;
    assert!(
        speed_at_point_1 > 0.8 * mean,
        "the reference at points[0] moves at {speed_at_point_1} m/s (the segments' mean {mean})"
    );
    assert!(worst_v <= limits.linear_speed * 1.001, "speed {worst_v}");
    // The clock's 1-tick steps add rounding to the finite difference: 2 % of the bound.
    assert!(
        worst_a <= limits.linear_acceleration * 1.02,
        "acceleration {worst_a}"
    );
    let end = pts[2].pose.translation.vector;
    assert!((arm.position() - end).norm() < cfg.node.goal.position_tolerance);
}

/// Times that ask more than a bound are refused naming the segment and the bound; a
/// trajectory timed right at the bound passes.
#[test]
fn times_beyond_the_bounds_are_refused_naming_the_segment() {
    let start = Isometry3::translation(0.3, 0.0, 0.5);
    let l = Limits {
        linear_speed: 0.05,
        angular_speed: 0.3,
        linear_acceleration: 0.1,
        angular_acceleration: 0.6,
    };
    let at = |x: f64, t: f64| TimedPoint {
        time_s: t,
        pose: Isometry3::translation(0.3 + x, 0.0, 0.5),
        twist: None,
    };
    // The second segment: 5 cm in 1 s from 3 cm/s (the knot's) to rest peaks at 6.9 cm/s;
    // the first, 1 cm from rest to 3 cm/s, stays within.
    let fast = [at(0.01, 1.0), at(0.06, 2.0)];
    let e = Trajectory::timed(start, l, &fast).unwrap_err();
    assert_eq!((e.segment, e.quantity), (1, "linear speed"), "{e}");
    let text = e.to_string();
    assert!(
        text.contains("segment 1 (points[0] → points[1])") && text.contains("max_linear_speed"),
        "{text}"
    );
    let d = 0.05;
    let exact = [at(d, 1.5 * d / l.linear_speed)];
    // 6d/T² at the ends: 0.18 > 0.1 m/s² at T = 1.5 s, so the acceleration binds first.
    let e = Trajectory::timed(start, l, &exact).unwrap_err();
    assert_eq!(e.quantity, "linear acceleration", "{e}");
    let t_acc = (6.0 * d / l.linear_acceleration).sqrt();
    assert!(Trajectory::timed(start, l, &[at(d, t_acc)]).is_ok());
    assert!(Trajectory::timed(start, l, &[at(d, t_acc * 0.99)]).is_err());
    let turn = TimedPoint {
        time_s: 1.0,
        pose: Isometry3::from_parts(
            start.translation,
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
        ),
        twist: None,
    };
    let e = Trajectory::timed(start, l, &[turn]).unwrap_err();
    assert_eq!(e.quantity, "angular speed", "{e}");
}

/// A point the elbow's threshold keeps the tip from: the goal ends in goal_blocked naming the
/// joint-limit level, the path is cleared (the action's goal is over) and the arm holds.
#[test]
fn a_blocked_last_point_ends_the_trajectory_naming_the_task() {
    let cfg = cfg();
    let mut arm = Arm::new(&cfg);
    // The elbow test's point: 25 cm down from Home, through joint 4's threshold.
    let pts = points(&arm, &[[0.0, 0.0, -0.25]], &[9.0]);
    arm.c.trajectory(1, &pts, 0.0, options()).unwrap();
    let events = arm.run(14.0);
    let Some(Event::GoalBlocked { level, .. }) = ends(&events) else {
        panic!("{events:?}")
    };
    let names = &arm.c.solver().hierarchy().levels;
    assert!(
        names[*level].name().starts_with("joint_limits"),
        "{}",
        names[*level].name()
    );
    assert!(!arm.c.has_path());
}

/// The path tolerance: 1 mm on z, with a point the arm cannot follow in time (the elbow): the
/// tracking leaves it, path_tolerance_violated names the axis, and the path is dropped; with
/// no path tolerance the same goal runs on.
#[test]
fn leaving_the_path_tolerance_ends_the_trajectory_on_that_axis() {
    let cfg = cfg();
    let mut arm = Arm::new(&cfg);
    let pts = points(&arm, &[[0.0, 0.0, -0.25]], &[9.0]);
    let mut o = options();
    o.path = Some(Tolerance([0.0, 0.0, 0.001, 0.0, 0.0, 0.0]));
    arm.c.trajectory(1, &pts, 0.0, o).unwrap();
    let events = arm.run(12.0);
    let Some(Event::PathToleranceViolated {
        axis,
        error,
        tolerance,
        ..
    }) = ends(&events)
    else {
        panic!("{events:?}")
    };
    assert_eq!((*axis, *tolerance), (2, 0.001));
    assert!(*error > 0.001);
    assert!(!arm.c.has_path());
    // The reference comes to rest: the arm stops.
    arm.run(3.0);
    assert!(arm.fastest_joint() < 1e-3, "{}", arm.fastest_joint());
}

/// Per-axis tolerances are along the trajectory frame's axes: a tip 2 cm off the point along
/// the base's x is within 3 cm on y of a frame turned 90° about z (its y is the base's −x),
/// and beyond the default 2 mm on the base's own x.
#[test]
fn goal_tolerances_are_per_axis_of_the_trajectory_frame() {
    let frame = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let desired = Isometry3::translation(0.3, 0.0, 0.5);
    let actual = Isometry3::translation(0.28, 0.0, 0.5);
    let defaults = [0.002, 0.002, 0.002, 0.02, 0.02, 0.02];
    // The 2 cm is along the frame's −y: within 3 cm there, everything else at the defaults.
    let t = Tolerance([0.0, 0.03, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(t.worst(&frame, &desired, &actual, &defaults), None);
    // In the base frame the same 2 cm is x, bounded by the default 2 mm.
    let (axis, error, bound) = t
        .worst(&UnitQuaternion::identity(), &desired, &actual, &defaults)
        .unwrap();
    assert_eq!((axis, bound), (0, 0.002));
    assert!((error - 0.02).abs() < 1e-12);
}

/// What ends a running trajectory: a new one (path_dropped by a new goal, then the new one
/// starts), a waypoint, a twist, a cancel; each says what took over.
#[test]
fn a_new_goal_a_waypoint_a_servo_command_or_a_cancel_ends_it() {
    let cfg = cfg();
    let long = |arm: &Arm| points(arm, &[[0.0, 0.04, 0.0]], &[8.0]);
    let mut arm = Arm::new(&cfg);
    arm.c.trajectory(1, &long(&arm), 0.0, options()).unwrap();
    arm.run(1.0);
    arm.c.trajectory(2, &long(&arm), 0.0, options()).unwrap();
    let events = arm.run(0.1);
    assert_eq!(
        &events[..2],
        &[
            Event::PathDropped {
                index: 0,
                by: Takeover::Trajectory
            },
            Event::TrajectoryStarted { id: 2 }
        ]
    );
    let w = setik::trajectory::Waypoint {
        position: arm.position(),
        orientation: None,
        hold_s: 0.0,
    };
    arm.c.goal(std::slice::from_ref(&w), false).unwrap();
    let events = arm.run(0.1);
    assert!(
        matches!(
            events.first(),
            Some(Event::PathDropped {
                by: Takeover::Waypoint,
                ..
            })
        ),
        "{events:?}"
    );
    arm.run(2.0);
    arm.c.trajectory(3, &long(&arm), 0.0, options()).unwrap();
    arm.run(0.5);
    let t = arm.t;
    let e = arm
        .c
        .twist(
            [0.01, 0.0, 0.0, 0.0, 0.0, 0.0],
            setik::servo::TwistFrame::Base,
            t,
        )
        .unwrap();
    assert!(
        matches!(
            e,
            Some(Event::PathDropped {
                by: Takeover::Servo(_),
                ..
            })
        ),
        "{e:?}"
    );
    arm.run(1.0);
    arm.c.trajectory(4, &long(&arm), 0.0, options()).unwrap();
    arm.run(0.5);
    arm.c.cancel();
    let events = arm.run(0.1);
    assert!(
        events.contains(&Event::Cancelled { dropped: 1 }),
        "{events:?}"
    );
    // Before the first state: refused.
    let mut fresh = Controller::new(&cfg).unwrap();
    assert_eq!(
        fresh.trajectory(9, &long(&arm), 0.0, options()),
        Err(TrajectoryError::NotStarted)
    );
}

/// A start in the future: the reference holds until then, then runs on time; a recorded run
/// with a trajectory replays bit for bit.
#[test]
fn a_delayed_start_waits_and_a_recording_replays() {
    let cfg = cfg();
    let q0 = setik::simulation::JACO2_HOME;
    let mut c = Controller::recorded(&cfg, 2000).unwrap();
    let mut sim = setik::sim::Integrator::new(
        &cfg.model,
        &cfg.params.velocity_limits,
        &q0,
        setik::sim::IntegratorOptions::default(),
    )
    .unwrap();
    let mut cmd = vec![0.0; q0.len()];
    c.measurement(&q0, 0.0).unwrap();
    c.tick(0.0, &mut cmd);
    let start = c.output().tip;
    let pts = [TimedPoint {
        time_s: 2.0,
        pose: Isometry3::from_parts(
            (start.translation.vector + Vector3::new(0.0, 0.0, 0.03)).into(),
            start.rotation,
        ),
        twist: None,
    }];
    c.trajectory(5, &pts, 1.0, options()).unwrap();
    let mut t = 0.0;
    let mut done_at = None;
    for _ in 0..600 {
        sim.step(&cmd, DT);
        t += DT;
        c.measurement(sim.q(), t).unwrap();
        if let Some(Event::PathDone { .. }) = c.tick(t, &mut cmd) {
            done_at = Some(t);
        }
        if t < 0.99 {
            let moved = (c.desired_pose().translation.vector - start.translation.vector).norm();
            assert!(
                moved < 1e-12,
                "the reference moved {moved} m before the start"
            );
        }
    }
    let done_at = done_at.expect("path_done");
    assert!((3.0..3.6).contains(&done_at), "done at {done_at} s");
    let rec = c.take_recording().unwrap();
    rec.replay().unwrap().unwrap();
}

/// A posture pulls the joints it names towards its values in the null space of the tasks above
/// while the trajectory runs: joint 3 (continuous) goes most of the way to 0.4 rad from Home
/// with the tip kept on its path; without a posture the same goal leaves it near Home; and the
/// posture ends with the trajectory (the twins are back on).
#[test]
fn a_posture_moves_the_named_joint_in_the_null_space() {
    let cfg = cfg();
    let run = |posture: Option<[f64; 8]>| {
        let mut arm = Arm::new(&cfg);
        let pts = points(&arm, &[[0.0, 0.02, 0.0]], &[8.0]);
        let mut o = options();
        o.posture = posture;
        arm.c.trajectory(1, &pts, 0.0, o).unwrap();
        let mut worst: f64 = 0.0;
        let mut events = Vec::new();
        for _ in 0..((8.0 / DT) as usize) {
            events.extend(arm.tick());
            let d = arm.c.desired_pose().translation.vector;
            worst = worst.max((d - arm.position()).norm());
        }
        (arm, worst, events)
    };
    let q0 = setik::simulation::JACO2_HOME[2];
    let mut posture = [f64::NAN; 8];
    posture[2] = 0.4;
    let (with, worst, _) = run(Some(posture));
    let (without, _, _) = run(None);
    let off = (with.q()[2] - 0.4).abs();
    let off_without = (without.q()[2] - 0.4).abs();
    assert!(
        off < 0.3 * (0.4 - q0).abs(),
        "joint 3 at {} (from {q0} towards 0.4)",
        with.q()[2]
    );
    assert!(
        off_without > 2.0 * off,
        "without a posture joint 3 ends at {} ({off_without} from 0.4), with one {off} from it",
        without.q()[2]
    );
    assert!(worst < 0.002, "the tip left the reference by {worst} m");
    // After it, the levels are switched as if there had been no posture.
    let (mut with, mut without) = (with, without);
    let events = with.run(4.0);
    without.run(4.0);
    assert!(
        with.has(|e| matches!(e, Event::PathDone { .. })),
        "{events:?}"
    );
    let levels = &with.c.solver().hierarchy().levels;
    let posture_level = levels
        .iter()
        .position(|l| l.name() == setik::controller::POSTURE_LEVEL)
        .unwrap();
    assert!(!with.c.solver().enabled(posture_level));
    for (k, level) in levels.iter().enumerate() {
        assert_eq!(
            with.c.solver().enabled(k),
            without.c.solver().enabled(k),
            "{}",
            level.name()
        );
    }
}

/// A chain of nine joints, more than a joint task holds (`MAX_ROWS`): the controller has no
/// jog or posture level for it. Links 0.15 m along x, the axes z, y, x in turn.
fn nine_joint_config() -> setik::config::Config {
    let mut urdf = String::from("<robot name=\"nine\"><link name=\"l0\"/>");
    for k in 1..=9 {
        let axis = ["0 0 1", "0 1 0", "1 0 0"][k % 3];
        urdf.push_str(&format!(
            r#"<link name="l{k}"/><joint name="j{k}" type="revolute"><parent link="l{}"/><child link="l{k}"/><origin xyz="0.15 0 0"/><axis xyz="{axis}"/><limit lower="-2.5" upper="2.5" velocity="1" effort="1"/></joint>"#,
            k - 1
        ));
    }
    urdf.push_str("</robot>");
    let yaml = "robot:\n  urdf: nine.urdf\n  base: l0\n  tip: l9\nsolver:\n  rate_hz: 100\nhierarchy:\n  - name: ee_pose\n    task: pose\n    role: equality\n    gain: 2.0\n";
    setik::config::load_with_urdf_text(yaml, "nine.yaml", &urdf).unwrap()
}

/// A goal with a posture the chain has no level for is refused (`NoPostureLevel`, which the
/// action answers INVALID_POSTURE) before anything changes: the running goal goes on, no
/// `path_dropped` is announced for it, and it ends as it would have.
#[test]
fn a_posture_the_chain_has_no_level_for_is_refused_before_the_running_goal_is_touched() {
    let cfg = nine_joint_config();
    let q0 = [0.3, 0.5, -0.4, 0.6, 0.2, -0.5, 0.4, 0.3, 0.1];
    let mut arm = Arm::at(&cfg, &q0);
    let pts = points(&arm, &[[0.0, 0.02, 0.0]], &[2.0]);
    arm.c.trajectory(1, &pts, 0.0, options()).unwrap();
    arm.run(0.5);
    let mut o = options();
    o.posture = Some([0.1; 8]);
    let refused = arm
        .c
        .trajectory(2, &points(&arm, &[[0.0, 0.0, 0.02]], &[2.0]), 0.0, o);
    assert!(
        matches!(
            refused,
            Err(TrajectoryError::NoPostureLevel { joints: 9, max: 8 })
        ),
        "{refused:?}"
    );
    let events = arm.run(4.0);
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, Event::PathDropped { .. })),
        "the refused goal announced a drop: {events:?}"
    );
    assert!(
        matches!(ends(&events), Some(Event::PathDone { .. })),
        "the running goal did not finish: {events:?}"
    );
    let reached = (arm.position() - pts[0].pose.translation.vector).norm();
    assert!(
        reached < 1e-3,
        "the tip ended {reached} m from the running goal's point"
    );
}

/// The queue is `node.max_path_poses` long, allocated at start: waypoints past it are refused
/// (nothing queued), as is a trajectory longer than it, and the controller never grows it.
#[test]
fn waypoints_and_trajectories_past_the_queue_are_refused() {
    let mut small = cfg();
    small.node.wire.path_poses = 3;
    let mut arm = Arm::new(&small);
    let home = arm.position();
    let w = |dy: f64| setik::trajectory::Waypoint {
        position: home + Vector3::new(0.0, dy, 0.0),
        orientation: None,
        hold_s: 0.0,
    };
    let ws = [w(0.01), w(0.02)];
    arm.c.goal(&ws, false).unwrap();
    let e = arm.c.goal(&ws, false).unwrap_err();
    assert_eq!(
        e,
        setik::controller::GoalError::QueueFull {
            given: 2,
            capacity: 3
        }
    );
    assert!(e.to_string().contains("node.max_path_poses"), "{e}");
    // Replacing fits.
    arm.c.goal(&[w(0.01), w(0.02), w(0.03)], true).unwrap();
    let pts = points(&arm, &[[0.0, 0.01, 0.0]; 4], &[1.0, 2.0, 3.0, 4.0]);
    assert_eq!(
        arm.c.trajectory(1, &pts, 0.0, options()),
        Err(TrajectoryError::TooLong {
            given: 4,
            capacity: 3
        })
    );
}
