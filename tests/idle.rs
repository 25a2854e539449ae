//! Idle means still (`idle_null_space`). With nothing driving the arm, `hold` (the default)
//! switches the optimization levels off, so the twins' null-space motion comes to rest within
//! the acceleration limits and stays there; `optimize` keeps it, bounded by
//! `idle_null_space_speed`. Driving are a running path (its `hold_s` included) and a servo
//! command within its timeout; idle are no goal, a pause, a path held after a goal failure, and
//! a servo command that timed out.

mod common;

use nalgebra::Vector3;
use setik::config::params::Value;
use setik::config::waypoints::WaypointFile;
use setik::config::{Config, IdleNullSpace};
use setik::controller::Event;
use setik::servo::TwistFrame;
use setik::simulation::{simulate, SimOptions, JACO2_HOME};
use setik::trajectory::Waypoint;

use common::Arm;

fn default_with(name: &str, value: Value) -> Config {
    common::changed(&setik::config::load_default().unwrap(), name, value)
}

fn travel(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The start of the drift: the twins move the arm from Home in the null space. With
/// `hold` nothing moves; with `optimize` the twins move it, within their own speed, and the tip
/// stays put either way.
#[test]
fn an_idle_arm_at_home_holds_still_and_optimize_moves_it_no_faster_than_its_speed() {
    let hold = setik::config::load_default().unwrap();
    assert_eq!(
        hold.node.idle_null_space,
        IdleNullSpace::Hold,
        "the default"
    );
    let mut arm = Arm::at(&hold, &JACO2_HOME);
    let tip0 = arm.position();
    arm.run(5.0);
    assert!(arm.c.idle());
    let moved = travel(arm.q(), &JACO2_HOME);
    assert!(moved < 1e-6, "hold: a joint moved {moved} rad in 5 s");

    let optimize = common::changed(
        &default_with("idle_null_space", Value::String("optimize".into())),
        "idle_null_space_speed",
        Value::Double(0.05),
    );
    assert_eq!(
        optimize.node.idle_null_space,
        IdleNullSpace::Optimize { speed: 0.05 }
    );
    let mut arm = Arm::at(&optimize, &JACO2_HOME);
    let mut fastest = 0.0f64;
    for _ in 0..500 {
        arm.tick();
        fastest = fastest.max(arm.fastest_joint());
    }
    let moved = travel(arm.q(), &JACO2_HOME);
    assert!(
        moved > 0.05,
        "optimize: the twins should move the idle arm; the largest joint travel is {moved} rad"
    );
    // At Home no safety task is active: the whole command is below the safety tasks.
    assert!(
        fastest <= 0.05 + 1e-12,
        "optimize: a joint moved at {fastest} rad/s, over idle_null_space_speed 0.05"
    );
    let drift = (arm.position() - tip0).norm();
    assert!(drift < 1e-4, "optimize: the tip drifted {drift} m");
    assert!(
        arm.worst_step_ratio <= 1.0 + 1e-9,
        "{}",
        arm.worst_step_ratio
    );
}

/// After a path the twins' pull stops within the acceleration limits: no command steps by more
/// than a·dt, and the arm comes to rest.
#[test]
fn after_a_path_the_null_space_motion_comes_to_rest_within_the_acceleration_limit() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::at(&cfg, &JACO2_HOME);
    let goal = Waypoint {
        position: arm.position() + Vector3::new(0.0, 0.05, -0.03),
        orientation: None,
        hold_s: 0.5,
    };
    arm.c.goal(&[goal], false).unwrap();
    arm.tick();
    assert!(!arm.c.idle(), "a path in progress drives");
    let mut done = false;
    for _ in 0..1000 {
        let e = arm.tick();
        if let Some(Event::PathDone { .. }) = e {
            done = true;
            break;
        }
        assert!(
            !arm.c.idle(),
            "driving until the path is done ({} s, {e:?})",
            arm.t
        );
    }
    assert!(done, "the path should be done within 10 s");
    let moving = arm.fastest_joint();
    // The tip's last error closes at the pose task's gain (2/s: 0.7 mm at the path's end, e⁻¹
    // every 0.5 s); what moves after that is that, not the twins.
    arm.run(5.0);
    assert!(arm.c.idle());
    let q_rest = arm.q().to_vec();
    let tip_rest = arm.position();
    arm.run(2.0);
    let moved = travel(arm.q(), &q_rest);
    assert!(
        moved < 1e-5,
        "held: a joint moved {moved} rad over 2 s at rest (its command was {moving} rad/s at the end of the path)"
    );
    assert!(arm.fastest_joint() < 1e-5, "{}", arm.fastest_joint());
    assert!((arm.position() - tip_rest).norm() < 1e-6);
    assert!(
        arm.worst_step_ratio <= 1.0 + 1e-9,
        "a command step of {} a·dt",
        arm.worst_step_ratio
    );
}

/// What drives and what is idle, input by input.
#[test]
fn a_path_with_its_hold_drives_and_a_pause_a_timed_out_servo_and_a_failed_goal_are_idle() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::at(&cfg, &JACO2_HOME);
    assert!(arm.c.idle(), "no goal yet");
    let here = arm.position();
    let goal = |dy: f64, hold_s: f64| Waypoint {
        position: here + Vector3::new(0.0, dy, 0.0),
        orientation: None,
        hold_s,
    };
    // The first waypoint's hold keeps the path running before the second segment starts.
    arm.c
        .goal(&[goal(0.03, 1.0), goal(0.0, 0.0)], false)
        .unwrap();
    let mut reached_at = None;
    while reached_at.is_none() && arm.t < 10.0 {
        if let Some(Event::WaypointReached { .. }) = arm.tick() {
            reached_at = Some(arm.t);
        }
    }
    assert!(reached_at.is_some());
    // Within the waypoint's hold_s the path still drives.
    arm.run(0.5);
    assert!(!arm.c.idle(), "the waypoint's hold_s drives");
    arm.c.pause();
    arm.tick();
    assert!(arm.c.idle(), "paused");
    arm.c.resume();
    arm.tick();
    assert!(!arm.c.idle(), "resumed");
    let events = arm.run(4.0);
    assert!(
        matches!(events.last(), Some(Event::PathDone { .. })),
        "{events:?}"
    );
    assert!(arm.c.idle(), "the path is done");

    // A twist drives while it is renewed, and not after its timeout.
    for _ in 0..20 {
        arm.c
            .twist([0.0, 0.0, 0.01, 0.0, 0.0, 0.0], TwistFrame::Base, arm.t)
            .unwrap();
        arm.tick();
        assert!(!arm.c.idle(), "a servo command within its timeout drives");
    }
    let events = arm.run(0.5);
    assert!(events.contains(&Event::ServoStopped { timeout_s: 0.1 }));
    assert!(arm.c.idle(), "servo_stopped");

    // A waypoint out of reach, held after its failure.
    let far = Waypoint {
        position: Vector3::new(1.5, 1.2, 0.9),
        orientation: None,
        hold_s: 0.0,
    };
    arm.c.goal(&[far], false).unwrap();
    let mut failed = false;
    while !failed && arm.t < 120.0 {
        failed = matches!(
            arm.tick(),
            Some(Event::GoalBlocked { .. } | Event::GoalTimeout { .. })
        );
        if !failed {
            assert!(!arm.c.idle(), "an unfinished goal drives ({} s)", arm.t);
        }
    }
    assert!(failed, "the far waypoint should fail");
    arm.tick();
    assert!(
        arm.c.idle(),
        "held after a goal failure (on_goal_failure: hold)"
    );
    assert!(
        arm.worst_step_ratio <= 1.0 + 1e-9,
        "{}",
        arm.worst_step_ratio
    );
}

/// With `hold` a goal sent to an arm at rest at Home starts the twins' pull at once: the case-1
/// square straight away tracks as it did when the twins ran all the time (0.1–0.4 mm).
#[test]
fn the_case_1_square_from_rest_at_home_tracks_within_today_s_figures() {
    let cfg = setik::config::load_default().unwrap();
    let square = WaypointFile::load(&common::repo().join("config/case1_square.yaml")).unwrap();
    let r = simulate(&cfg, &square, SimOptions::default(), |_| {}).unwrap();
    let s = &r.summary;
    assert!(
        s.rms_tracking_error_m < 0.4e-3,
        "RMS {} m",
        s.rms_tracking_error_m
    );
    assert_eq!(s.safety_violations, 0);
    assert_eq!(s.step_errors, 0);
}

/// A wrong value is refused with the key, the value and what is allowed.
#[test]
fn a_wrong_idle_null_space_names_the_key_the_value_and_the_choices() {
    let text = std::fs::read_to_string(common::repo().join("config/jaco2_default.yaml")).unwrap();
    let bad = text.replacen("node:\n", "node:\n  idle_null_space: wander\n", 1);
    assert_ne!(bad, text, "the substitution must apply");
    let e = setik::config::load_str(&bad, "bad", &common::repo().join("config"))
        .unwrap_err()
        .to_string();
    for part in ["node.idle_null_space", "\"wander\"", "hold, optimize"] {
        assert!(e.contains(part), "{e:?} should contain {part:?}");
    }
    let slow = text.replacen("node:\n", "node:\n  idle_null_space_speed: -1\n", 1);
    let e = setik::config::load_str(&slow, "bad", &common::repo().join("config"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("idle_null_space_speed"), "{e}");
}
