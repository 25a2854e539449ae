//! Live driving on the embedded Jaco² default, through the pure controller at 100 Hz on a
//! kinematic arm: twists in the base and the tip frame, a joint jog into a joint limit, the
//! command timeout and deceleration, pause/resume/cancel, the rules between paths and servoing,
//! and the acceleration limit (on servo start/stop, a path replace and a joint-limit
//! activation), with the braking envelope.

mod common;

use nalgebra::{Isometry3, Vector3};
use setik::config::params::{Phase, Value};
use setik::config::Config;
use setik::controller::{Drive, Event, Hold, ServoError};
use setik::servo::TwistFrame;
use setik::trajectory::Waypoint;

use common::{Arm, DT};

/// What the servo tests add to the common arm.
impl Arm {
    /// Send `twist` every tick for `seconds`.
    fn twist_for(&mut self, twist: [f64; 6], frame: TwistFrame, seconds: f64) {
        for _ in 0..(seconds / DT).round() as usize {
            if let Some(e) = self.c.twist(twist, frame, self.t).unwrap() {
                self.events.push((self.t, e));
            }
            self.tick();
        }
    }

    /// Tip speed over the next tick [m/s, rad/s].
    fn tip_speed(&mut self) -> (f64, f64) {
        let a = self.tip();
        self.tick();
        let b = self.tip();
        (
            (b.translation.vector - a.translation.vector).norm() / DT,
            a.rotation.angle_to(&b.rotation) / DT,
        )
    }

    /// Queue a waypoint at the tip + `offset`; returns where the tip is.
    fn go(&mut self, offset: [f64; 3]) -> Vector3<f64> {
        let p = self.tip().translation.vector;
        self.c
            .goal(&[waypoint(p + Vector3::from(offset))], false)
            .unwrap();
        p
    }
}

/// Twist 5 cm/s along `axis` of `frame` for 2 s; the tip's displacement, measured once it is at
/// rest, and the time the tip took to come to rest after the last twist.
fn twist_run(frame: TwistFrame) -> (Arm, Vector3<f64>, Isometry3<f64>, f64) {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    arm.run(0.5);
    let start = arm.tip();
    arm.twist_for([0.0, 0.05, 0.0, 0.0, 0.0, 0.0], frame, 2.0);
    let stopped = arm.t;
    let mut rest_at = f64::NAN;
    for _ in 0..300 {
        let (v, w) = arm.tip_speed();
        if v < 1e-3 && w < 0.01 {
            rest_at = arm.t - stopped;
            break;
        }
    }
    arm.run(0.5);
    let d = arm.tip().translation.vector - start.translation.vector;
    eprintln!(
        "{frame:?} twist: moved {d:?}, at rest {rest_at:.2} s after the last twist, worst command step {:.2} of a·dt",
        arm.worst_step_ratio
    );
    (arm, d, start, rest_at)
}

#[test]
fn a_base_frame_twist_moves_the_tip_10_cm_along_y_and_stops_within_timeout_and_deceleration() {
    let (arm, d, _, rest_after) = twist_run(TwistFrame::Base);
    assert!((d.y - 0.10).abs() < 0.01, "moved {d}");
    assert!(d.x.abs() < 0.01 && d.z.abs() < 0.01, "drift {d}");
    // Timeout 0.1 s, then 0.05 m/s at the default 0.1 m/s² (twice max_linear_speed): 0.5 s.
    assert!(
        rest_after <= 0.1 + 0.5 + 1e-9,
        "at rest {rest_after} s after the last twist"
    );
    assert!(
        arm.worst_step_ratio <= 1.0 + 1e-9,
        "{}",
        arm.worst_step_ratio
    );
    assert!(arm.has(|e| matches!(
        e,
        Event::ServoStarted {
            drive: Drive::Twist
        }
    )));
    assert!(arm.has(|e| matches!(e, Event::ServoStopped { .. })));
    assert_eq!(arm.c.hold(), Hold::CommandTimeout);
    assert_eq!(arm.c.drive(), Drive::Twist);
}

#[test]
fn a_tip_frame_twist_moves_the_tip_along_its_own_y() {
    let (_, d, start, rest_after) = twist_run(TwistFrame::Tip);
    let y = start.rotation * Vector3::y();
    let along = d.dot(&y);
    let across = (d - y * along).norm();
    assert!(
        (along - 0.10).abs() < 0.01,
        "moved {along} along the tip's y"
    );
    assert!(across < 0.01, "drift {across}");
    assert!(
        rest_after <= 0.6 + 1e-9,
        "at rest {rest_after} s after the last twist"
    );
}

#[test]
fn a_jog_of_joint_4_into_its_lower_limit_stops_at_the_safety_threshold_and_joint_1_goes_on() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    let lower = cfg.model.joints[3].lower;
    let safety = lower + 0.05;
    let q1 = arm.q()[0];
    let mut jog = vec![0.0; 7];
    jog[0] = 0.2;
    jog[3] = -0.3;
    for _ in 0..300 {
        let t = arm.t;
        if let Some(e) = arm.c.jog(&jog, t).unwrap() {
            arm.events.push((t, e));
        }
        arm.tick();
        // Never more than one step's motion past the safety threshold.
        assert!(
            arm.q()[3] >= safety - 0.3 * DT - 1e-6,
            "q4 {} at {}",
            arm.q()[3],
            arm.t
        );
    }
    eprintln!(
        "jog: q4 {:.4} (safety threshold {safety:.4}), q1 moved {:.4}",
        arm.q()[3],
        arm.q()[0] - q1
    );
    assert!((arm.q()[3] - safety).abs() < 5e-3, "q4 = {}", arm.q()[3]);
    // Joint 1 went on: 3 s at 0.2 rad/s, less a 0.05 s ramp.
    assert!(
        (arm.q()[0] - q1 - 0.6).abs() < 0.02,
        "q1 moved {}",
        arm.q()[0] - q1
    );
    assert!(arm.has(|e| matches!(e, Event::ServoStarted { drive: Drive::Jog })));
    assert_eq!(arm.c.drive(), Drive::Jog);
    assert!(arm.worst_step_ratio <= 1.0 + 1e-9);
    // After the timeout the jog decelerates and the joints hold.
    arm.run(1.0);
    let held = arm.q().to_vec();
    arm.run(1.0);
    let moved = arm
        .q()
        .iter()
        .zip(&held)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(moved < 1e-3, "moved {moved} rad while holding");
}

fn waypoint(p: Vector3<f64>) -> Waypoint {
    Waypoint {
        position: p,
        orientation: None,
        hold_s: 0.0,
    }
}

#[test]
fn a_twist_takes_over_from_a_path_and_a_goal_from_a_twist() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    arm.go([0.0, 0.1, 0.0]);
    arm.run(0.5);
    arm.twist_for([0.0, 0.0, 0.03, 0.0, 0.0, 0.0], TwistFrame::Base, 0.5);
    assert!(arm.has(|e| matches!(e, Event::PathDropped { index: 0, .. })));
    assert!(!arm.c.has_path());
    // A goal takes over from servoing, from where the reference is.
    let here = arm.tip().translation.vector;
    arm.c
        .goal(&[waypoint(here + Vector3::new(0.0, 0.0, -0.03))], false)
        .unwrap();
    assert_eq!(arm.c.drive(), Drive::Path);
    arm.run(3.0);
    assert!(arm.has(|e| matches!(e, Event::PathDone { .. })));
    assert!(arm.worst_step_ratio <= 1.0 + 1e-9);
}

#[test]
fn pause_holds_the_path_and_keeps_it_resume_finishes_it_cancel_drops_it() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    let p = arm.go([0.0, 0.1, 0.0]);
    arm.run(1.0);
    assert!(arm.c.pause());
    assert!(!arm.c.pause(), "a second pause is answered, not taken");
    // The path's clock stops within its own deceleration (v/a = 0.5 s), then the tip rests.
    arm.run(1.0);
    let (v, _) = arm.tip_speed();
    assert!(v < 1e-3, "tip at {v} m/s while paused");
    assert_eq!(arm.c.hold(), Hold::Paused);
    assert!(arm.c.has_path());
    assert_eq!(
        arm.c.twist([0.0; 6], TwistFrame::Base, arm.t),
        Err(ServoError::Paused)
    );
    arm.run(2.0);
    assert!(!arm.has(|e| matches!(e, Event::PathDone { .. })));
    assert!(arm.c.resume());
    arm.run(4.0);
    assert!(arm.has(|e| matches!(e, Event::Paused)));
    assert!(arm.has(|e| matches!(e, Event::Resumed)));
    assert!(arm.has(|e| matches!(e, Event::PathDone { .. })));
    assert!((arm.tip().translation.vector - p - Vector3::new(0.0, 0.1, 0.0)).norm() < 0.002);

    // Cancel mid-path: no path_done, the tip comes to rest short of the waypoint.
    let p = arm.go([0.0, -0.1, 0.0]);
    arm.run(1.0);
    arm.events.clear();
    assert_eq!(arm.c.cancel(), 1);
    arm.run(2.0);
    let (v, _) = arm.tip_speed();
    assert!(v < 1e-3, "tip at {v} m/s after cancel");
    assert!(arm.has(|e| matches!(e, Event::Cancelled { dropped: 1 })));
    assert!(!arm.has(|e| matches!(e, Event::PathDone { .. })));
    assert!(!arm.c.has_path());
    let short = (arm.tip().translation.vector - p).norm();
    assert!(short > 0.02 && short < 0.09, "stopped {short} m along");
    assert!(arm.worst_step_ratio <= 1.0 + 1e-9);
}

#[test]
fn bad_servo_commands_are_refused_and_change_nothing() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    arm.go([0.0, 0.05, 0.0]);
    arm.run(0.2);
    let mut twist = [0.0; 6];
    twist[4] = f64::NAN;
    let e = arm.c.twist(twist, TwistFrame::Base, arm.t).unwrap_err();
    assert!(matches!(e, ServoError::NonFinite { index: 4, .. }), "{e}");
    assert!(e.to_string().contains("entry 4 is NaN"), "{e}");
    assert!(matches!(
        arm.c.jog(&[0.0; 6], arm.t),
        Err(ServoError::Length {
            given: 6,
            joints: 7
        })
    ));
    // The path went on.
    assert_eq!(arm.c.drive(), Drive::Path);
    arm.run(3.0);
    assert!(arm.has(|e| matches!(e, Event::PathDone { .. })));
}

#[test]
fn the_acceleration_limit_holds_on_a_path_replace_and_a_joint_limit_activation() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    let p = arm.go([0.0, 0.15, 0.0]);
    arm.run(1.5);
    // Replace it with the opposite direction while moving.
    arm.c
        .goal(&[waypoint(p + Vector3::new(0.0, -0.05, 0.0))], true)
        .unwrap();
    arm.run(4.0);
    assert!(
        arm.worst_step_ratio <= 1.0 + 1e-9,
        "{}",
        arm.worst_step_ratio
    );

    // A jog at the velocity limit into joint 4's lower limit: the limit holds, and the joint
    // stays inside its physical limit (the braking envelope).
    let lower = cfg.model.joints[3].lower;
    let min_q4 = jog_joint_4_down(&mut arm, &cfg, 300);
    assert!(
        min_q4 > lower,
        "q4 reached {min_q4}, physical limit {lower}"
    );
}

/// Jog joint 4 down at its velocity limit for `ticks`, asserting the acceleration limit on every
/// tick; returns the lowest q4 reached.
fn jog_joint_4_down(arm: &mut Arm, cfg: &Config, ticks: usize) -> f64 {
    let mut jog = vec![0.0; 7];
    jog[3] = -cfg.model.joints[3].velocity_limit;
    let mut min_q4 = f64::INFINITY;
    for _ in 0..ticks {
        let t = arm.t;
        arm.c.jog(&jog, t).unwrap();
        arm.tick();
        min_q4 = min_q4.min(arm.q()[3]);
    }
    assert!(
        arm.worst_step_ratio <= 1.0 + 1e-9,
        "{}",
        arm.worst_step_ratio
    );
    min_q4
}

/// An acceleration limit whose braking distance at the velocity limit (0.2 rad at 1 rad/s²)
/// is far longer than joint 4's 0.03 rad band is accepted: the braking envelope starts braking
/// before the band (`src/controller/limits.rs`), and a jog at the velocity limit into the
/// joint's lower limit stops at its safety threshold, within a·dt on every tick. (Before the
/// envelope the configuration refused it.)
#[test]
fn a_low_acceleration_limit_is_accepted_and_still_stops_joint_4_at_its_safety_threshold() {
    let cfg = setik::config::load_default().unwrap();
    let slow = cfg
        .with_parameters(
            &[(
                "max_joint_acceleration".to_string(),
                Value::DoubleArray(vec![1.0]),
            )],
            Phase::Running,
        )
        .expect("accepted: the envelope brakes in time whatever the band");
    let k = slow
        .hierarchy
        .index_of("joint_limits/j2s7s300_joint_4")
        .unwrap();
    let safety = slow.hierarchy.levels[k]
        .thresholds()
        .and_then(|t| t.lower())
        .unwrap()
        .safety;
    let mut arm = Arm::new(&slow);
    let min_q4 = jog_joint_4_down(&mut arm, &slow, 400);
    assert!(
        min_q4 >= safety - 1e-5,
        "q4 reached {min_q4}, safety threshold {safety}"
    );
    assert!(
        arm.q()[3] - safety < 0.005,
        "the jog goes on to the threshold: q4 = {}",
        arm.q()[3]
    );
    let e = cfg
        .with_parameters(
            &[(
                "max_joint_acceleration".to_string(),
                Value::DoubleArray(vec![4.0, 4.0]),
            )],
            Phase::Running,
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("2 values for 7 joints"), "{e}");
    // Off: no limit, and the command may step.
    let free = common::changed(&cfg, "max_joint_acceleration", Value::DoubleArray(vec![]));
    assert!(free.node.max_joint_acceleration.is_none());
}

/// What a twist out towards the edge of the workspace did: the smallest w, the seconds the
/// manipulability task was active, the tip's largest speed while the twist ran, and how far the
/// tip went in the 3 s after the last twist, and in the last second of those.
struct AtTheBoundary {
    min_w: f64,
    active_s: f64,
    max_speed: f64,
    after_stop: f64,
    last_second: f64,
}

/// The twist's speed [m/s].
const OUTWARD: f64 = 0.06;

/// Drive a twist out towards the edge of the workspace for `seconds`, then stop sending it.
fn twist_out_to_the_boundary(cfg: &Config, seconds: f64) -> AtTheBoundary {
    let mut arm = Arm::new(cfg);
    let k = cfg
        .hierarchy
        .levels
        .iter()
        .position(|l| l.name() == "manipulability")
        .unwrap();
    let p = arm.tip().translation.vector;
    let out = Vector3::new(p.x, p.y, 0.0).normalize() * OUTWARD;
    let (mut min_w, mut active, mut max_speed) = (f64::INFINITY, 0, 0.0_f64);
    let mut tips = vec![p];
    let push_ticks = (seconds / DT).round() as usize;
    for i in 0..((seconds + 3.0) / DT).round() as usize {
        let t = arm.t;
        let pushing = i < push_ticks;
        if pushing {
            arm.c
                .twist([out.x, out.y, 0.0, 0.0, 0.0, 0.0], TwistFrame::Base, t)
                .unwrap();
        }
        arm.tick();
        min_w = min_w.min(arm.c.output().value[k]);
        active += usize::from(arm.c.output().active[k]);
        let tip = arm.tip().translation.vector;
        if pushing {
            max_speed = max_speed.max((tip - tips[tips.len() - 1]).norm() / DT);
        }
        tips.push(tip);
    }
    let n = tips.len() - 1;
    let stop = n - (3.0 / DT).round() as usize;
    AtTheBoundary {
        min_w,
        active_s: active as f64 * DT,
        max_speed,
        after_stop: (tips[n] - tips[stop]).norm(),
        last_second: (tips[n] - tips[n - (1.0 / DT).round() as usize]).norm(),
    }
}

/// A twist out towards the edge of the workspace: the manipulability task activates and holds
/// w at its safety threshold (no pass, no global halt of the command).
#[test]
fn a_twist_into_a_singularity_is_held_by_the_manipulability_task() {
    let cfg = setik::config::load_default().unwrap();
    let b = twist_out_to_the_boundary(&cfg, 14.0);
    eprintln!(
        "singularity: w min {:.5} (safety 0.005), manipulability active {:.2} s",
        b.min_w, b.active_s
    );
    assert!(
        b.active_s > 1.0,
        "the twist should reach the manipulability task"
    );
    assert!(b.min_w > 0.005 - 2e-4, "w fell to {}", b.min_w);
}

/// Held at the boundary by the manipulability task, the tip goes no faster than the twist asks
/// (it slides along the boundary by the twist's part tangential to it) and stops when the twist
/// stops. With the paper's eq. (8) for the pose task it does not stop: the pose task's own
/// velocity, damped at the singularity, is large along the direction that changes w; the
/// manipulability task's projector takes that direction out only approximately (its gradient is
/// not the pose Jacobian's singular vector), and what passes moves the tip on after the twist
/// stops (2.7 cm in 3 s; 4.2 cm, and 9.2 cm/s under the 6 cm/s twist, when the damping was one
/// λ² on every direction). Compensated (`compensate_under_safety`, the Jaco² default), the pose
/// task solves for what it can still do past the manipulability task.
#[test]
fn held_at_the_workspace_boundary_the_tip_follows_the_twist_and_stops_with_it() {
    let cfg = setik::config::load_default().unwrap();
    assert!(cfg.params.compensate_under_safety);
    let paper = common::changed(&cfg, "compensate_under_safety", Value::Bool(false));
    assert!(!paper.params.compensate_under_safety);
    let held = twist_out_to_the_boundary(&cfg, 14.0);
    let nsb = twist_out_to_the_boundary(&paper, 14.0);
    eprintln!(
        "at the boundary, {OUTWARD} m/s twist: compensated max {:.4} m/s, {:.4} m in the 3 s after, {:.4} m in the last 1 s; \
         eq. (8) max {:.4} m/s, {:.4} m after",
        held.max_speed, held.after_stop, held.last_second, nsb.max_speed, nsb.after_stop
    );
    assert!(held.active_s > 1.0 && nsb.active_s > 1.0);
    assert!(held.max_speed <= OUTWARD, "{} m/s", held.max_speed);
    assert!(
        held.after_stop < 0.01,
        "{} m after the stop",
        held.after_stop
    );
    assert!(held.last_second < 0.001, "{} m", held.last_second);
    assert!(held.min_w > 0.005 - 2e-4, "w fell to {}", held.min_w);
    // The mechanism, with the paper's composition: the tip goes on, five times as far.
    assert!(nsb.after_stop > 0.02, "{} m", nsb.after_stop);
    assert!(
        nsb.after_stop > 4.0 * held.after_stop,
        "{} m",
        nsb.after_stop
    );
}

/// A goal ends the servo command: no `servo_stopped` for it later, and the next twist starts
/// anew (`servo_started`). Inputs between two ticks all get their event (pause and cancel).
#[test]
fn a_goal_ends_the_servo_command_and_every_input_between_two_ticks_has_its_event() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    let t = arm.t;
    assert_eq!(
        arm.c
            .twist([0.0, 0.02, 0.0, 0.0, 0.0, 0.0], TwistFrame::Base, t),
        Ok(Some(Event::ServoStarted {
            drive: Drive::Twist
        }))
    );
    arm.tick();
    arm.go([0.0, 0.0, 0.02]);
    arm.run(1.0);
    assert!(
        !arm.has(|e| matches!(e, Event::ServoStopped { .. })),
        "{:?}",
        arm.events
    );
    let t = arm.t;
    let started = arm
        .c
        .twist([0.0, 0.02, 0.0, 0.0, 0.0, 0.0], TwistFrame::Base, t)
        .unwrap();
    assert!(
        matches!(
            started,
            Some(Event::PathDropped { .. }) | Some(Event::ServoStarted { .. })
        ),
        "{started:?}"
    );
    arm.events.clear();
    arm.c.pause();
    arm.c.cancel();
    arm.run(0.1);
    assert!(arm.has(|e| matches!(e, Event::Paused)), "{:?}", arm.events);
    assert!(
        arm.has(|e| matches!(e, Event::Cancelled { .. })),
        "{:?}",
        arm.events
    );
}

/// A twist right after the last waypoint was reached finds the path done, not dropped.
#[test]
fn a_twist_just_after_the_last_waypoint_finds_the_path_done() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    arm.go([0.0, 0.03, 0.0]);
    while !arm.has(|e| matches!(e, Event::WaypointReached { .. })) {
        arm.tick();
        assert!(arm.t < 10.0, "the waypoint was not reached");
    }
    let t = arm.t;
    let e = arm
        .c
        .twist([0.0, 0.0, 0.01, 0.0, 0.0, 0.0], TwistFrame::Base, t)
        .unwrap();
    assert!(matches!(e, Some(Event::PathDone { .. })), "{e:?}");
    arm.run(0.1);
    assert!(!arm.has(|e| matches!(e, Event::PathDropped { .. })));
    assert!(arm.has(|e| matches!(
        e,
        Event::ServoStarted {
            drive: Drive::Twist
        }
    )));
}

/// A pose-target stream as a teleoperation device sends one (`~/pose_target_cmds`): the tip's
/// targets move 8 cm along y at 4 cm/s while turning 0.3 rad about z, one every 10 ms. The tip
/// follows as far behind as a reference that may stop on every target within the acceleration
/// limit must be (v²/2a: 8 mm at 4 cm/s and the default 0.1 m/s², plus the tracking error), the
/// command never steps past a·dt, and after
/// the last target it comes to rest on it (< 1 mm) and holds, `servo_stopped` said.
#[test]
fn a_streamed_pose_target_is_followed_within_the_limits_and_held_when_it_stops() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    arm.run(0.5);
    let start = arm.tip();
    let (speed, turn_rate, seconds) = (0.04, 0.15, 2.0);
    let mut worst_lag: f64 = 0.0;
    let mut target = start;
    let steps = (seconds / DT).round() as usize;
    for k in 1..=steps {
        let s = k as f64 * DT;
        target = Isometry3::from_parts(
            (start.translation.vector + Vector3::new(0.0, speed * s, 0.0)).into(),
            nalgebra::UnitQuaternion::from_scaled_axis(Vector3::z() * turn_rate * s)
                * start.rotation,
        );
        if let Some(e) = arm.c.pose_target(target, arm.t).unwrap() {
            arm.events.push((arm.t, e));
        }
        arm.tick();
        if s > 1.0 {
            worst_lag = worst_lag.max((target.translation.vector - arm.position()).norm());
        }
    }
    arm.run(1.5);
    let rest = (target.translation.vector - arm.position()).norm();
    let turn = target.rotation.angle_to(&arm.tip().rotation);
    let (v, w) = arm.tip_speed();
    eprintln!(
        "pose target stream: worst lag {:.2} mm once moving, {:.3} mm and {:.4} rad from the last target at rest, worst command step {:.3} of a·dt",
        worst_lag * 1e3,
        rest * 1e3,
        turn,
        arm.worst_step_ratio
    );
    let a = cfg.node.limits.linear_acceleration;
    assert!(
        worst_lag < speed * speed / (2.0 * a) + 0.004,
        "lag {worst_lag} m"
    );
    assert!(
        rest < 1e-3 && turn < 5e-3,
        "{rest} m, {turn} rad from the last target"
    );
    assert!(v < 1e-4 && w < 1e-3, "still moving: {v} m/s, {w} rad/s");
    assert!(
        arm.worst_step_ratio <= 1.0 + 1e-9,
        "{}",
        arm.worst_step_ratio
    );
    assert!(arm.has(|e| matches!(
        e,
        Event::ServoStarted {
            drive: Drive::PoseTarget
        }
    )));
    assert!(arm.has(|e| matches!(e, Event::ServoStopped { .. })));
    assert_eq!(arm.c.hold(), Hold::CommandTimeout);
    assert_eq!(arm.c.drive(), Drive::PoseTarget);
}

/// A pose target takes over from a running path (dropped, with its event) and a twist from a
/// pose target, each from where the reference is: no step in the command. Bad targets are
/// refused with nothing changed.
#[test]
fn a_pose_target_takes_over_from_a_path_and_a_twist_from_it() {
    let cfg = setik::config::load_default().unwrap();
    let mut arm = Arm::new(&cfg);
    arm.go([0.0, 0.10, 0.0]);
    arm.run(1.0);
    let here = arm.tip();
    let target = Isometry3::from_parts(
        (here.translation.vector + Vector3::new(0.0, 0.0, 0.03)).into(),
        here.rotation,
    );
    let e = arm.c.pose_target(target, arm.t).unwrap();
    assert!(matches!(e, Some(Event::PathDropped { .. })), "{e:?}");
    arm.tick();
    assert!(arm.has(|e| matches!(
        e,
        Event::ServoStarted {
            drive: Drive::PoseTarget
        }
    )));
    for _ in 0..150 {
        arm.c.pose_target(target, arm.t).unwrap();
        arm.tick();
    }
    let off = (target.translation.vector - arm.position()).norm();
    assert!(off < 1e-3, "{off} m from the target after 1.5 s");
    let t = arm.t;
    arm.c
        .twist([0.0, 0.0, -0.02, 0.0, 0.0, 0.0], TwistFrame::Base, t)
        .unwrap();
    assert_eq!(arm.c.drive(), Drive::Twist);
    arm.twist_for([0.0, 0.0, -0.02, 0.0, 0.0, 0.0], TwistFrame::Base, 0.5);
    assert!(
        arm.worst_step_ratio <= 1.0 + 1e-9,
        "{}",
        arm.worst_step_ratio
    );
    let mut bad = target;
    bad.translation.vector.x = f64::NAN;
    let t = arm.t;
    assert!(matches!(
        arm.c.pose_target(bad, t),
        Err(ServoError::NonFinite { index: 0, .. })
    ));
    assert_eq!(arm.c.drive(), Drive::Twist);
}

/// A twist in a moving frame, re-resolved while held (the node's re-resolution at the status
/// rate): the held command takes the new direction, and the timeout still counts from the last
/// command, not from the re-resolution; with no twist driving, a re-resolution does nothing.
#[test]
fn a_reframed_twist_turns_the_held_command_without_extending_it() {
    // A twist held for 2 s, as from a slow publisher.
    let cfg = common::changed(
        &setik::config::load_default().unwrap(),
        "incoming_command_timeout",
        Value::Double(2.0),
    );
    let timeout = cfg.node.incoming_command_timeout_s;
    let mut arm = Arm::new(&cfg);
    // Nothing drives: nothing happens.
    arm.c.reframe_twist([0.02, 0.0, 0.0, 0.0, 0.0, 0.0]);
    arm.run(0.5);
    assert!(arm.fastest_joint() < 1e-9);
    let t0 = arm.t;
    arm.c
        .twist([0.0, 0.02, 0.0, 0.0, 0.0, 0.0], TwistFrame::Base, t0)
        .unwrap();
    let a = arm.position();
    arm.run(timeout * 0.5);
    let along_y = arm.position() - a;
    assert!(
        along_y.y > 0.005 && along_y.x.abs() < 0.2 * along_y.y,
        "{along_y}"
    );
    // The frame turned 90° about z: the same twist is now along the base's −x.
    arm.c.reframe_twist([-0.02, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let b = arm.position();
    let mut stopped_at = None;
    for _ in 0..((timeout * 2.0 / DT) as usize) {
        if let Some(Event::ServoStopped { .. }) = arm.tick() {
            stopped_at.get_or_insert(arm.t);
        }
    }
    let turned = arm.position() - b;
    // It decelerates along y while it accelerates along −x: more along −x than along y.
    assert!(
        turned.x < -0.01 && -turned.x > 2.0 * turned.y.abs(),
        "{turned}"
    );
    let stopped_at = stopped_at.expect("servo_stopped");
    assert!(
        (stopped_at - (t0 + timeout)).abs() < 2.0 * DT,
        "stopped {stopped_at} s, the command was at {t0} s with a {timeout} s timeout"
    );
}
