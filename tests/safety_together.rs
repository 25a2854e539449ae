//! Safety tasks that hold together (issue 12): when several set-based tasks are active at once,
//! a higher-priority one is never passed by more than one step's motion, and a lower-priority
//! one passes its threshold only where the tasks above force it (reported as a
//! [`setik::solver::ForcedPass`]), never by what a task below it adds.
//!
//! Both tests use `tests/fixtures/jaco2_default_2026-12.yaml`, the default hierarchy as it was
//! when the case was found: 3 joint-limit levels, manipulability, the pose, 2 twins.
//!
//! `SETIK_ROLLOUTS=10000 cargo test --release --test safety_together -- --nocapture` is the
//! long run docs/reliability.md quotes; CI runs 1000.

mod common;

use nalgebra::Isometry3;
use setik::config::SplitMix64;
use setik::model::forward_kinematics;
use setik::simulation::{simulate, SimOptions};
use setik::{Role, Target, Task};

fn joint_of(task: &Task) -> Option<usize> {
    match task {
        Task::JointPosition(t) => Some(t.joint()),
        _ => None,
    }
}

fn fixture() -> setik::config::Config {
    setik::config::load_path(&common::repo().join("tests/fixtures/jaco2_default_2026-12.yaml"))
        .expect("fixture configuration")
}

/// The case from the issue: the elbow's upper joint-limit task and the manipulability task
/// active together (mode 3). NSB's own velocity of the manipulability level did not compensate
/// the joint-limit task driving q₄ to its safety threshold, and w fell to 0.00480 against
/// σ_s = 0.005 for 1 s (65 samples past the threshold).
#[test]
fn manipulability_holds_below_an_active_joint_limit() {
    let cfg = fixture();
    let wp = setik::config::waypoints::WaypointFile::load(
        &common::repo().join("tests/fixtures/combined_activation_waypoints.yaml"),
    )
    .unwrap();
    // The path as a whole, whatever a waypoint meets (the case was found on a path sampled in
    // time, before the reference waited at each waypoint for the tip).
    let options = SimOptions {
        on_goal_failure: Some(setik::trajectory::OnGoalFailure::Skip),
        ..SimOptions::default()
    };
    let rec = simulate(&cfg, &wp, options, |_| {}).unwrap();
    let s = &rec.summary;
    let jl4 = rec.column("active.joint_limits/j2s7s300_joint_4").unwrap();
    let w_active = rec.column("active.manipulability").unwrap();
    let w = rec.column("sigma.manipulability").unwrap();
    let together: Vec<usize> = (0..jl4.len())
        .filter(|&i| jl4[i] == 1.0 && w_active[i] == 1.0)
        .collect();
    assert!(
        together.len() > 50,
        "the replay must reach the combined activation: {} samples",
        together.len()
    );
    let sigma_s = s.manipulability_safety_threshold.unwrap();
    // One step's change of w: the discretization, all a held task may lose in one step.
    let step = w
        .windows(2)
        .map(|p| (p[1] - p[0]).abs())
        .fold(0.0, f64::max);
    let w_min_together = together.iter().map(|&i| w[i]).fold(f64::INFINITY, f64::min);
    assert!(
        w_min_together >= sigma_s - step,
        "w = {w_min_together} while both are active, below σ_s = {sigma_s} by more than one step ({step})"
    );
    assert_eq!(s.safety_violations, 0, "{s:?}");
    assert_eq!(
        s.forced_passes, 0,
        "well conditioned here: nothing is forced: {s:?}"
    );
    assert!(
        s.min_margin_to_safety_threshold_rad.unwrap() > -1e-6,
        "{s:?}"
    );
}

/// What one rollout saw.
#[derive(Debug, Default)]
struct Seen {
    /// Steps with two or more set-based levels active at once.
    together: usize,
    /// Largest excursion past a physical joint limit [rad] (≤ 0: none).
    physical: f64,
    /// Largest joint-limit pass past its safety threshold, in steps of its motion (q̇_max·dt).
    joint_pass_steps: f64,
    /// Longest run of consecutive steps in which the active manipulability task was past σ_s
    /// and still falling, not reported as forced. Held, it falls past σ_s at most for the step
    /// in which it activates; the compensating composition then turns it back at once.
    w_falling_past: usize,
    /// Largest manipulability pass reported as forced [w units].
    w_forced: f64,
    /// Steps with a forced pass.
    forced: usize,
}

/// Start inside the safety thresholds at a random configuration, then visit three random
/// reachable poses (the tip poses of random configurations: far targets) for 2 s each.
fn rollout(cfg: &setik::config::Config, rng: &mut SplitMix64) -> Seen {
    let mut s = cfg.solver().unwrap();
    let levels: Vec<_> = s.hierarchy().levels.clone();
    let pose = levels.iter().position(|l| l.name() == "ee_pose").unwrap();
    let model = &cfg.model;
    let dt = 1.0 / cfg.timing.rate_hz;
    let vmax = cfg
        .params
        .velocity_limits
        .iter()
        .cloned()
        .fold(0.0, f64::max);
    let random_q = |rng: &mut SplitMix64| -> Vec<f64> {
        let mut q = common::random_q(model, rng);
        // Inside every joint-limit level's safety thresholds.
        for l in &levels {
            if let (Role::SetBased(t), Some(j)) = (l.role(), joint_of(l.task())) {
                let (lo, hi) = (t.lower().unwrap().safety, t.upper().unwrap().safety);
                q[j] = lo + 0.05 + (hi - lo - 0.1) * rng.next_f64();
            }
        }
        q
    };
    let mut data = model.data();
    let mut out = s.output();
    // A start with every safety task free (out of its band): what is past later, the run did.
    let mut q = loop {
        let q = random_q(rng);
        s.step(&q, &mut out).unwrap();
        if !out.in_band.iter().any(|b| *b) {
            break q;
        }
    };
    let mut seen = Seen {
        physical: f64::NEG_INFINITY,
        ..Seen::default()
    };
    let mut w_last: Option<f64> = None;
    let mut falling = 0usize;
    for _ in 0..3 {
        forward_kinematics(model, &mut data, &random_q(rng));
        let target: Isometry3<f64> = data.tip;
        s.set_target(pose, Target::Pose(target), &[0.0; 6]).unwrap();
        for _ in 0..(2.0 / dt) as usize {
            s.step(&q, &mut out).unwrap();
            let active = levels
                .iter()
                .enumerate()
                .filter(|(k, l)| out.active[*k] && matches!(l.role(), Role::SetBased(_)))
                .count();
            if active >= 2 {
                seen.together += 1;
            }
            if out.forced.is_some() {
                seen.forced += 1;
            }
            for (k, l) in levels.iter().enumerate() {
                let Role::SetBased(t) = l.role() else {
                    continue;
                };
                let past = -t.margin_to_safety(out.value[k]);
                if let Some(j) = joint_of(l.task()) {
                    seen.physical = seen.physical.max(-t.margin_to_physical(q[j]));
                    seen.joint_pass_steps = seen.joint_pass_steps.max(past / (vmax * dt));
                } else {
                    let w = out.value[k];
                    let forced = out.forced.is_some_and(|f| f.level == k);
                    if forced {
                        seen.w_forced = seen.w_forced.max(past);
                    }
                    let falls = w_last.is_some_and(|p| w < p);
                    falling = if past > 0.0 && falls && out.active[k] && !forced {
                        falling + 1
                    } else {
                        0
                    };
                    seen.w_falling_past = seen.w_falling_past.max(falling);
                    w_last = Some(w);
                }
            }
            for (v, qd) in q.iter_mut().zip(&out.qdot) {
                *v += qd * dt;
            }
        }
    }
    seen
}

#[test]
fn random_rollouts_with_combined_activations_hold_every_safety_task() {
    let n: usize = std::env::var("SETIK_ROLLOUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let cfg = fixture();
    let mut rng = SplitMix64(0x5afe_706e);
    let (mut runs_together, mut steps_together, mut forced_runs, mut forced_steps) = (0, 0, 0, 0);
    let (mut physical, mut joint_steps, mut w_falling, mut w_forced) =
        (f64::NEG_INFINITY, 0.0f64, 0usize, 0.0f64);
    for _ in 0..n {
        let s = rollout(&cfg, &mut rng);
        runs_together += usize::from(s.together > 0);
        steps_together += s.together;
        forced_runs += usize::from(s.forced > 0);
        forced_steps += s.forced;
        physical = physical.max(s.physical);
        joint_steps = joint_steps.max(s.joint_pass_steps);
        w_falling = w_falling.max(s.w_falling_past);
        w_forced = w_forced.max(s.w_forced);
    }
    println!(
        "rollouts: {n} runs of 600 steps; {runs_together} with two or more safety tasks active at once \
         ({steps_together} steps); physical limit passed by at most {physical:.2e} rad; \
         joint-limit pass at most {joint_steps:.3} steps of motion; active manipulability past σ_s \
         and falling, not forced, for at most {w_falling} consecutive steps; forced passes in {forced_runs} runs ({forced_steps} \
         steps), at most {w_forced:.2e}"
    );
    assert!(
        runs_together > n / 20,
        "too few combined activations to test: {runs_together} of {n}"
    );
    assert!(
        physical <= 0.0,
        "a physical joint limit was passed by {physical} rad"
    );
    assert!(
        joint_steps <= 1.0,
        "a joint-limit task was passed by {joint_steps} steps of motion"
    );
    assert!(
        w_falling <= 1,
        "the active manipulability task kept falling past σ_s, unforced, for {w_falling} steps"
    );
}
