//! Goal outcomes: a waypoint is reached when the tip is there, not when the reference passes it;
//! a waypoint the tip cannot reach ends in `goal_blocked` naming the task that holds the arm, or
//! in `goal_timeout`; and `on_goal_failure` decides what follows.

mod common;

use nalgebra::Vector3;
use setik::config::params::{Phase, Value};
use setik::config::Config;
use setik::controller::Event;
use setik::trajectory::{GoalOptions, Waypoint};

use common::{Arm, DT};

/// The common arm with the tip traced at every tick.
struct Traced {
    arm: Arm,
    /// The tip at every tick (time, position).
    trace: Vec<(f64, Vector3<f64>)>,
}

impl Traced {
    /// At Home on `cfg`.
    fn new(cfg: &Config) -> Self {
        Self {
            arm: Arm::new(cfg),
            trace: vec![],
        }
    }

    /// Queue waypoints at `offsets` from the current tip.
    fn go(&mut self, offsets: &[[f64; 3]]) -> Vec<Vector3<f64>> {
        let at: Vec<Vector3<f64>> = offsets
            .iter()
            .map(|o| self.arm.position() + Vector3::from(*o))
            .collect();
        let w: Vec<Waypoint> = at
            .iter()
            .map(|p| Waypoint {
                position: *p,
                orientation: None,
                hold_s: 0.0,
            })
            .collect();
        self.arm.c.goal(&w, false).unwrap();
        at
    }

    /// Run for `seconds`; every event with its time and where the tip was then.
    fn run(&mut self, seconds: f64) -> Vec<(f64, Event, Vector3<f64>)> {
        let mut events = Vec::new();
        for _ in 0..(seconds / DT).round() as usize {
            let event = self.arm.tick();
            let (t, tip) = (self.arm.t, self.arm.position());
            if let Some(e) = event {
                events.push((t, e, tip));
            }
            self.trace.push((t, tip));
        }
        events
    }
}

fn default_with(changes: &[(&str, Value)]) -> Config {
    let cfg = setik::config::load_default().unwrap();
    let changes: Vec<(String, Value)> = changes
        .iter()
        .map(|(n, v)| (n.to_string(), v.clone()))
        .collect();
    cfg.with_parameters(&changes, Phase::Running)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// A reachable path: each waypoint_reached comes with the tip within the tolerance of that
/// waypoint, in order, and path_done after the last.
#[test]
fn waypoints_are_reached_by_the_tip_within_the_tolerance() {
    let cfg = default_with(&[]);
    let tol = cfg.node.goal.position_tolerance;
    let mut arm = Traced::new(&cfg);
    let targets = arm.go(&[[0.0, 0.05, -0.03], [0.0, 0.05, 0.05], [0.0, 0.0, 0.0]]);
    let events = arm.run(12.0);
    let reached: Vec<(usize, f64)> = events
        .iter()
        .filter_map(|(_, e, tip)| match e {
            Event::WaypointReached { index } => Some((*index, (tip - targets[*index]).norm())),
            _ => None,
        })
        .collect();
    assert_eq!(
        reached.iter().map(|r| r.0).collect::<Vec<_>>(),
        [0, 1, 2],
        "{events:?}"
    );
    for (i, d) in &reached {
        assert!(
            *d <= tol,
            "waypoint {i} reached {d} m away (tolerance {tol})"
        );
    }
    let done = events
        .iter()
        .position(|(_, e, _)| matches!(e, Event::PathDone { .. }))
        .expect("path_done");
    assert!(done > 2, "path_done after the last waypoint: {events:?}");
}

/// Straight down from Home the elbow meets its safety threshold: the tip cannot get there. No
/// waypoint_reached while it is farther than the tolerance; goal_blocked names the elbow's
/// joint-limit task once the tip has stopped approaching for goal_stall_s; with `hold` the
/// controller keeps the pose and sends it once.
#[test]
fn a_waypoint_beyond_the_elbow_limit_is_blocked_by_the_elbow_task() {
    let cfg = default_with(&[]);
    let mut arm = Traced::new(&cfg);
    let target = arm.go(&[[0.0, 0.0, -0.25]])[0];
    // The reference arrives after the trapezoid: 0.25 m at 0.05 m/s and 0.1 m/s².
    let arrival = 0.25 / 0.05 + 0.05 / 0.1;
    let events = arm.run(arrival + cfg.node.goal.stall_s + 6.0);
    let names: Vec<&str> = cfg.hierarchy.levels.iter().map(|l| l.name()).collect();
    assert!(
        !events
            .iter()
            .any(|(_, e, _)| matches!(e, Event::WaypointReached { .. })),
        "{events:?}"
    );
    let blocked: Vec<_> = events
        .iter()
        .filter_map(|(t, e, tip)| match e {
            Event::GoalBlocked {
                index,
                level,
                error_m,
            } => Some((*t, *index, names[*level], *error_m, (tip - target).norm())),
            _ => None,
        })
        .collect();
    assert_eq!(blocked.len(), 1, "once: {events:?}");
    let (t, index, task, error_m, distance) = blocked[0];
    assert_eq!(index, 0);
    assert_eq!(task, "joint_limits/j2s7s300_joint_4", "{blocked:?}");
    // Stalled: over the stall_s before the event the tip came no more than 0.5 mm closer.
    let err_at = |at: f64| {
        let (_, p) = arm.trace.iter().find(|(tt, _)| *tt >= at - 1e-9).unwrap();
        (p - target).norm()
    };
    let stall = cfg.node.goal.stall_s;
    let window = arm
        .trace
        .iter()
        .filter(|(tt, _)| *tt >= t - stall && *tt <= t);
    let closest = window
        .map(|(_, p)| (p - target).norm())
        .fold(f64::INFINITY, f64::min);
    assert!(
        err_at(t - stall) - closest < GoalOptions::STALL_PROGRESS_M,
        "blocked at {t} s while still approaching: {} m then {closest} m",
        err_at(t - stall)
    );
    // Promptly: after the arrival the reachable part e of the error decays as e^(−Kt) (eq. 4),
    // so its progress K·e per second falls below STALL_PROGRESS_M per stall_s once
    // e < STALL_PROGRESS_M/(K·stall_s): from 1 cm, within ln(1 cm / that)/K (1.8 s for K = 2);
    // the event follows stall_s later.
    let pose = cfg
        .hierarchy
        .levels
        .iter()
        .find(|l| l.name() == "ee_pose")
        .unwrap();
    let k = pose.gain()[0];
    let settle = (0.01 / (GoalOptions::STALL_PROGRESS_M / (k * stall))).ln() / k;
    assert!(
        t <= arrival + settle + stall,
        "blocked at {t} s; the reference arrived at {arrival} s"
    );
    assert!(error_m > 0.01 && (error_m - distance).abs() < 1e-9);
    // No timeout after a goal_blocked, and no path_done: the goal was not reached.
    assert!(!events
        .iter()
        .any(|(_, e, _)| matches!(e, Event::GoalTimeout { .. } | Event::PathDone { .. })));
}

/// `skip` goes on to the next waypoint, which is reached; `clear` drops the queue, so a second
/// waypoint queued behind the blocked one is never approached.
#[test]
fn on_goal_failure_skip_goes_on_and_clear_drops_the_queue() {
    for (policy, expect_next) in [("skip", true), ("clear", false)] {
        let cfg = default_with(&[("on_goal_failure", Value::String(policy.into()))]);
        let mut arm = Traced::new(&cfg);
        let targets = arm.go(&[[0.0, 0.0, -0.25], [0.0, 0.04, 0.0]]);
        let events = arm.run(25.0);
        let reached_next = events.iter().any(|(_, e, tip)| {
            matches!(e, Event::WaypointReached { index: 1 })
                && (tip - targets[1]).norm() <= cfg.node.goal.position_tolerance
        });
        assert!(
            events
                .iter()
                .any(|(_, e, _)| matches!(e, Event::GoalBlocked { index: 0, .. })),
            "{policy}: {events:?}"
        );
        assert_eq!(reached_next, expect_next, "{policy}: {events:?}");
        if !expect_next {
            // Cleared: the arm holds where it was when blocked.
            let before = arm.arm.position();
            arm.run(2.0);
            assert!(
                (arm.arm.position() - before).norm() < 0.005,
                "{policy}: the arm moved"
            );
        }
    }
}

/// Without a set-based task holding the arm, an unreachable tolerance times out instead:
/// goal_timeout goal_time_tolerance after the reference arrived.
#[test]
fn an_unmet_tolerance_times_out() {
    let cfg = default_with(&[
        ("goal_position_tolerance", Value::Double(1e-9)),
        ("goal_time_tolerance", Value::Double(2.0)),
    ]);
    let mut arm = Traced::new(&cfg);
    arm.go(&[[0.0, 0.03, 0.0]]);
    let arrival = 0.03 / 0.05 + 0.05 / 0.1;
    let events = arm.run(arrival + 4.0);
    let timeout: Vec<f64> = events
        .iter()
        .filter_map(|(t, e, _)| matches!(e, Event::GoalTimeout { index: 0, .. }).then_some(*t))
        .collect();
    assert_eq!(timeout.len(), 1, "{events:?}");
    assert!(
        (timeout[0] - (arrival + 2.0)).abs() < 0.5,
        "timed out at {} s, expected {} s",
        timeout[0],
        arrival + 2.0
    );
}
