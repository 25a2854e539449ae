//! The node's pure per-tick logic: a live hierarchy switch is blended in without a jump in the
//! command, keeps the goal queue, and happens at once when nothing moves.

mod common;

use common::{changed, prepared, Arm, DT};
use setik::config::params::{Phase, Value};
use setik::config::Config;
use setik::controller::{Controller, Event};

/// One tick of `arm`: the largest change of a joint's command since the last one, and the
/// event.
fn step(arm: &mut Arm) -> (f64, Option<Event>) {
    let e = arm.tick();
    (arm.c.command_change(), e)
}

/// 1 s along the started controller's path.
fn moving(cfg: &Config) -> Arm {
    let mut r = Arm::started(cfg);
    r.run(1.0);
    r
}

/// The largest per-tick command change before the switch, in the first 0.1 s after switching
/// to `next`, and the events of the second after it.
fn switch_and_watch(cfg: &Config, next: &Config) -> (f64, f64, Vec<Event>) {
    let mut r = moving(cfg);
    let calm = (0..20).map(|_| step(&mut r).0).fold(0.0, f64::max);
    assert!(r.c.switch(prepared(next)).unwrap().is_none());
    assert!(r.c.switching());
    let mut worst = 0.0f64;
    let mut events = Vec::new();
    // The switch's own effect shows in the first ticks (later, set-based activations make
    // their own, expected discontinuities, the same with or without a switch).
    for k in 0..100 {
        let (j, e) = step(&mut r);
        if k < 10 {
            worst = worst.max(j);
        }
        events.extend(e);
    }
    (calm, worst, events)
}

#[test]
fn a_switch_under_motion_is_blended_without_a_jump() {
    // The blend itself, without the acceleration limit that would also smooth the jump
    // (tests/servo.rs tests that one).
    let cfg = common::changed(
        &setik::config::load_default().unwrap(),
        "max_joint_acceleration",
        Value::DoubleArray(vec![]),
    );
    // A different optimization level: the joint optimization twin pulls ten times harder, and
    // the operational gain changes. Its command differs from the running one at once.
    let changes = [
        (
            "tasks.joint_limits.twin_gain".to_string(),
            Value::Double(5.0),
        ),
        ("tasks.ee_pose.gain".to_string(), Value::Double(6.0)),
        ("switch_blend_s".to_string(), Value::Double(0.0)),
    ];
    let instant = cfg.with_parameters(&changes, Phase::Running).unwrap();
    let mut blended = changes.clone();
    blended[2].1 = Value::Double(0.5);
    let blended = cfg.with_parameters(&blended, Phase::Running).unwrap();

    let (calm, worst_instant, _) = switch_and_watch(&cfg, &instant);
    let (_, worst_blended, events) = switch_and_watch(&cfg, &blended);
    eprintln!("per-tick command change: calm {calm:.2e}, instant switch {worst_instant:.2e}, blended {worst_blended:.2e} rad/s");
    // Without the blend the command jumps …
    assert!(
        worst_instant > 5.0 * calm.max(1e-4),
        "the test's switch should make a jump: {worst_instant} vs calm {calm}"
    );
    // … with it, each tick moves it by about 1/50 of that jump (0.5 s at 100 Hz).
    assert!(
        worst_blended < 0.05 * worst_instant,
        "blended {worst_blended} vs instant {worst_instant}"
    );
    assert_eq!(
        events.iter().filter(|e| **e == Event::SwitchDone).count(),
        1,
        "{events:?}"
    );
}

#[test]
fn the_switched_hierarchy_runs_and_the_goal_queue_carries_over() {
    let cfg = setik::config::load_default().unwrap();
    let next = changed(&cfg, "tasks.ee_pose.gain", Value::Double(4.0));
    let mut r = moving(&cfg);
    r.c.switch(prepared(&next)).unwrap();
    let mut done = None;
    for _ in 0..1000 {
        if let (_, Some(Event::PathDone { final_error_m, .. })) = step(&mut r) {
            done = Some(final_error_m);
            break;
        }
    }
    let final_error = done.expect("the path queued before the switch finishes after it");
    assert!(final_error < 5e-3, "{final_error}");
    let pose =
        r.c.solver()
            .hierarchy()
            .levels
            .iter()
            .find(|l| l.name() == "ee_pose")
            .unwrap();
    assert_eq!(pose.gain()[0], 4.0, "the new hierarchy is the running one");
    assert!(r.c.take_retired().is_some() || !r.c.switching());
}

#[test]
fn a_switch_while_nothing_moves_is_immediate() {
    let cfg = setik::config::load_default().unwrap();
    let next = changed(&cfg, "damping", Value::Double(0.02));
    let mut c = Controller::new(&cfg).unwrap();
    let mut cmd = vec![0.0; 7];
    c.switch(prepared(&next)).unwrap();
    // No joint state yet: the command is zero anyway.
    assert_eq!(c.tick(0.0, &mut cmd), Some(Event::SwitchDone));
    assert_eq!(c.solver().params().damping.max, 0.02);
    assert!(
        c.take_retired().is_some(),
        "the old hierarchy is handed back for dropping"
    );
}

/// Record and replay without DDS: every kind of input (states with a late one and a bad one,
/// goals, a twist, a jog, pause, resume, cancel, an obstacle set, a live switch) into a
/// recording controller; the replay gives its commands bit for bit. On another configuration
/// the same inputs part at a tick the replay names, so the check is not vacuous.
#[test]
fn every_input_replays_bit_for_bit_and_another_configuration_parts() {
    use nalgebra::Vector3;
    use setik::collision::{Capsule, Obstacle, ObstacleSet};
    use setik::controller::record::{Input, Mismatch};
    use setik::servo::TwistFrame;
    use setik::trajectory::Waypoint;

    let cfg = setik::config::load_path(&common::repo().join("config/jaco2_table_obstacles.yaml"))
        .unwrap();
    let mut c = Controller::recorded(&cfg, 2000).unwrap();
    let mut q = setik::simulation::JACO2_HOME.to_vec();
    let mut cmd = vec![0.0; q.len()];
    let mut t = 0.0;
    let mut tick = |c: &mut Controller, q: &mut Vec<f64>, cmd: &mut Vec<f64>, k: usize| {
        for (q, v) in q.iter_mut().zip(cmd.iter()) {
            *q += v * DT;
        }
        t += DT;
        // Every third state is missing (the prediction runs); one is a bad one.
        if k % 3 != 0 {
            let _ = c.measurement(q, t);
        }
        if k == 50 {
            let _ = c.measurement(&[f64::NAN; 7], t);
        }
        c.tick(t, cmd);
        t
    };
    c.measurement(&q, 0.0).unwrap();
    c.tick(0.0, &mut cmd);
    let tip = c.output().tip.translation.vector;
    let wp = |d: Vector3<f64>| Waypoint {
        position: tip + d,
        orientation: None,
        hold_s: 0.2,
    };
    c.goal(
        &[
            wp(Vector3::new(0.0, 0.05, 0.0)),
            wp(Vector3::new(0.0, 0.05, -0.03)),
        ],
        false,
    )
    .unwrap();
    let mut set = ObstacleSet::with_capacity(cfg.collision.max_obstacles);
    set.copy_from(&[Obstacle::Capsule(Capsule::sphere(
        tip + Vector3::new(0.0, 0.2, 0.1),
        0.03,
    ))])
    .unwrap();
    for k in 0..600 {
        let now = tick(&mut c, &mut q, &mut cmd, k);
        match k {
            40 => c.set_obstacles(&mut set).unwrap(),
            120 => {
                c.pause();
            }
            160 => {
                c.resume();
            }
            220 => {
                let next = changed(&cfg, "tasks.joint_limits.twin_gain", Value::Double(0.3));
                let _ = c.switch(prepared(&next));
            }
            300..=340 => {
                let _ = c.twist([0.0, 0.0, 0.02, 0.0, 0.0, 0.0], TwistFrame::Base, now);
            }
            380..=420 => {
                let _ = c.jog(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2], now);
            }
            450 => {
                c.goal(&[wp(Vector3::zeros())], true).unwrap();
            }
            500 => {
                c.cancel();
            }
            _ => {}
        }
    }
    let recording = c.take_recording().expect("recording");
    assert!(!recording.full());
    let kinds = |f: fn(&Input) -> bool| recording.inputs().iter().any(f);
    assert!(kinds(|i| matches!(i, Input::Obstacles { .. })));
    assert!(kinds(|i| matches!(i, Input::Switch(_))));
    assert!(kinds(|i| matches!(i, Input::Jog { .. })));
    assert!(kinds(|i| matches!(i, Input::Cancel)));
    let replayed = recording
        .replay()
        .unwrap()
        .unwrap_or_else(|m| panic!("{m}"));
    assert_eq!(replayed.ticks, 601);

    // The same inputs on a slower operational gain part once the path starts.
    let other = changed(&cfg, "tasks.ee_pose.gain", Value::Double(1.0));
    match recording.replay_on(&other).unwrap() {
        Err(Mismatch::Command { tick, .. }) => assert!(tick < 50, "parted at tick {tick}"),
        r => panic!("another gain should part: {r:?}"),
    }
}

/// A run-time parameter change that puts a safety threshold inside the braking distance is
/// counted as forced by braking, not refused and not an unforced pass (docs/how-it-works.md,
/// "The acceleration limit and the braking envelope"): joint 4 jogged down at its velocity limit, and
/// `tasks.joint_limits.safety_margin_rad` raised so that its new safety threshold is 2 cm of
/// rad ahead, within the 0.056 rad the 4 rad/s² brake needs. From the switch on, every sample
/// past the new threshold is reported as a pass forced by braking, it goes no further past than
/// the braking predicted, and it ends: the joint comes back to σ_s.
#[test]
fn a_threshold_moved_inside_the_braking_distance_at_run_time_is_a_pass_forced_by_braking() {
    let cfg = setik::config::load_default().unwrap();
    let n = cfg.model.dof();
    let mut q = setik::simulation::JACO2_HOME.to_vec();
    q[3] = 1.3;
    let mut c = Controller::new(&cfg).unwrap();
    let mut cmd = vec![0.0; n];
    let mut jog = vec![0.0; n];
    jog[3] = -cfg.params.velocity_limits[3];
    let mut t = 0.0;
    let tick = |c: &mut Controller, q: &mut Vec<f64>, cmd: &mut Vec<f64>, t: &mut f64| {
        for (q, v) in q.iter_mut().zip(cmd.iter()) {
            *q += v * DT;
        }
        *t += DT;
        c.measurement(q, *t).unwrap();
        c.jog(&jog, *t).unwrap();
        c.tick(*t, cmd)
    };
    c.measurement(&q, 0.0).unwrap();
    c.tick(0.0, &mut cmd);
    // 0.4 s: at full speed from 0.16 s on.
    for _ in 0..40 {
        tick(&mut c, &mut q, &mut cmd, &mut t);
    }
    assert!(
        (cmd[3] + cfg.params.velocity_limits[3]).abs() < 1e-6,
        "joint 4 at its velocity limit before the change: {}",
        cmd[3]
    );
    let lower = cfg.model.joints[3].lower;
    let safety = q[3] - 0.02;
    let next = cfg
        .with_parameters(
            &[
                (
                    "tasks.joint_limits.safety_margin_rad".into(),
                    Value::Double(safety - lower),
                ),
                ("switch_blend_s".into(), Value::Double(0.0)),
            ],
            Phase::Running,
        )
        .unwrap_or_else(|e| panic!("the change is accepted, not refused: {e}"));
    c.switch(prepared(&next)).unwrap();
    let level = c
        .solver()
        .hierarchy()
        .levels
        .iter()
        .position(|l| l.name() == "joint_limits/j2s7s300_joint_4")
        .unwrap();
    let (mut forced, mut unforced, mut deepest, mut predicted) = (0, 0, 0.0f64, 0.0f64);
    let mut switched = false;
    for _ in 0..300 {
        let e = tick(&mut c, &mut q, &mut cmd, &mut t);
        switched |= e == Some(Event::SwitchDone);
        if !switched {
            continue;
        }
        let past = safety - q[3];
        deepest = deepest.max(past);
        if let Some(b) = c.braking_pass().filter(|b| b.level == level) {
            predicted = predicted.max(b.predicted_past);
        }
        // The summary's tolerance: 1 % of the 0.03 rad band.
        if past > 0.01 * 0.03 {
            if c.braking_pass().is_some_and(|b| b.level == level) {
                forced += 1;
            } else {
                unforced += 1;
            }
        }
    }
    println!(
        "safety threshold moved 0.02 rad ahead of joint 4 at 0.63 rad/s: {forced} samples \
         past it forced by braking, {unforced} unforced; {deepest:.4} rad past at most, \
         {predicted:.4} predicted; {:.4} rad past at the end",
        safety - q[3]
    );
    assert!(switched, "the switch was promoted");
    assert!(forced > 0, "the pass is reported as forced by braking");
    assert_eq!(unforced, 0, "no sample past it is an unforced pass");
    assert!(
        deepest <= predicted * 1.05 + 1e-4,
        "no further past than the braking predicts: {deepest} against {predicted}"
    );
    assert!(
        safety - q[3] <= 0.01 * 0.03,
        "back at the safety threshold after 3 s: {} past",
        safety - q[3]
    );
}
