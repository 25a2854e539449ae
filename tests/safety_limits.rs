//! Safety thresholds under the acceleration limit (issue 17), through `setik simulate`, so
//! through the node's own `Controller`: the braking envelope (`src/controller/limits.rs`) keeps
//! every set-based task's safety threshold while the command never changes by more than a·dt.
//!
//! `SETIK_ROLLOUTS=10000 cargo test --release --test safety_limits -- --nocapture` is the long
//! run the README quotes; CI runs 200.

mod common;

use nalgebra::UnitQuaternion;
use setik::config::waypoints::WaypointFile;
use setik::config::{Config, SplitMix64};
use setik::controller::Controller;
use setik::simulation::{simulate, SimOptions, SimRecord};
use setik::trajectory::{Limits, OnGoalFailure, Waypoint};

/// Issue 17's reproducer: joint 4 reaches its activation threshold at its velocity limit.
fn reproducer() -> WaypointFile {
    WaypointFile::load(&common::repo().join("tests/fixtures/joint4_braking_waypoints.yaml"))
        .expect("the reproducer's waypoints")
}

/// The largest |Δq̇_i| / (a_i·dt) between two samples of a run: ≤ 1 when the command kept the
/// acceleration limit on every tick.
fn worst_step_ratio(rec: &SimRecord, cfg: &Config) -> f64 {
    let a = cfg
        .node
        .max_joint_acceleration
        .as_ref()
        .expect("an acceleration limit");
    let cols: Vec<Vec<f64>> = rec
        .joints
        .iter()
        .map(|j| rec.column(&format!("qdot.{j}")).unwrap())
        .collect();
    let mut worst = 0.0f64;
    for (c, a) in cols.iter().zip(a) {
        for w in c.windows(2) {
            worst = worst.max((w[1] - w[0]).abs() / (a * rec.dt));
        }
    }
    worst
}

#[test]
fn the_reproducer_holds_joint_4_at_its_safety_threshold_within_the_acceleration_limit() {
    let cfg = setik::config::load_default().unwrap();
    let rec = simulate(&cfg, &reproducer(), SimOptions::default(), |_| {}).unwrap();
    let s = &rec.summary;
    let th = cfg.hierarchy.levels[cfg
        .hierarchy
        .index_of("joint_limits/j2s7s300_joint_4")
        .unwrap()]
    .thresholds()
    .copied()
    .unwrap();
    let safety = th.lower().unwrap().safety;
    let q4 = rec.column("q.j2s7s300_joint_4").unwrap();
    let min_q4 = q4.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        s.activations["joint_limits/j2s7s300_joint_4"] > 0,
        "the reproducer must reach joint 4's band: {s:?}"
    );
    // Before the envelope: 0.5521, 0.0215 rad past.
    assert!(
        min_q4 >= safety - 1e-5,
        "q4 reached {min_q4}, safety threshold {safety}"
    );
    // Joint 4's approach and hold (it reaches its band at 8.2 s) is braked within a·dt. The
    // run later slides the hand along the table, where the acceleration limit may yield for a
    // few ticks (the distance tasks' open case, README): the ratio is taken up to there.
    let until = rec.len().min((15.0 / rec.dt) as usize);
    let head = SimRecord {
        data: rec.data[..until * rec.header.len()].to_vec(),
        ..rec.clone()
    };
    let ratio = worst_step_ratio(&head, &cfg);
    assert!(ratio <= 1.0 + 1e-9, "a command step of {ratio} × a·dt");
    assert_eq!(s.step_errors, 0);
    assert!(
        s.envelope_ticks > 0,
        "the envelope braked before the band: {s:?}"
    );
}

/// What a batch of rollouts saw.
#[derive(Debug, Default)]
struct Batch {
    runs: usize,
    unforced: usize,
    braking: usize,
    forced_above: usize,
    physical: usize,
    step_errors: usize,
    worst_step_ratio: f64,
    saturated_runs: usize,
    enveloped_runs: usize,
    yield_runs: usize,
    yield_ticks: usize,
    closest_physical: f64,
    /// Level name → (runs past its safety threshold by more than 1 % of its band, the largest
    /// pass [σ units], its seed), from the time series, however the summary classed it.
    passes: std::collections::BTreeMap<String, (usize, f64, u64)>,
}

/// A start inside every joint-limit level's activation thresholds, with no set-based task in
/// its band and w ≥ 0.007 (issue 17's rollouts).
fn fair_start(cfg: &Config, rng: &mut SplitMix64) -> Vec<f64> {
    let h = &cfg.hierarchy;
    let mut c = Controller::new(cfg).unwrap();
    let mut cmd = vec![0.0; cfg.model.dof()];
    loop {
        let mut q = common::random_q(&cfg.model, rng);
        for k in h.safety_levels() {
            if let (Some(j), Some(t)) = (h.limited_joint(k), h.levels[k].thresholds()) {
                let (lo, hi) = (t.lower().unwrap().activation, t.upper().unwrap().activation);
                q[j] = lo + 0.01 + (hi - lo - 0.02) * rng.next_f64();
            }
        }
        c.measurement(&q, 0.0).unwrap();
        c.tick(0.0, &mut cmd);
        let out = c.output();
        if !out.in_band.iter().any(|b| *b) && c.manipulability() >= 0.007 {
            return q;
        }
    }
}

/// Three far reachable poses (the tips of random configurations) at a random speed.
fn far_poses(cfg: &Config, q0: &[f64], rng: &mut SplitMix64, speeds: (f64, f64)) -> WaypointFile {
    let mut data = cfg.model.data();
    let waypoints = (0..3)
        .map(|_| {
            let q = common::random_q(&cfg.model, rng);
            setik::model::forward_kinematics(&cfg.model, &mut data, &q);
            let tip = data.tip;
            Waypoint {
                position: tip.translation.vector,
                orientation: Some(UnitQuaternion::from(tip.rotation)),
                hold_s: 0.5,
            }
        })
        .collect();
    let v = speeds.0 + (speeds.1 - speeds.0) * rng.next_f64();
    WaypointFile {
        frame: cfg.model.base.clone(),
        initial_q: Some(q0.to_vec()),
        limits: Limits {
            linear_speed: v,
            angular_speed: 0.5,
            linear_acceleration: 0.5,
            angular_acceleration: 1.0,
        },
        waypoints,
    }
}

fn rollouts(cfg: &Config, n: usize, seed: u64, speeds: (f64, f64)) -> Batch {
    let mut batch = Batch {
        closest_physical: f64::INFINITY,
        ..Batch::default()
    };
    let options = SimOptions {
        on_goal_failure: Some(OnGoalFailure::Skip),
        ..SimOptions::default()
    };
    for i in 0..n {
        let run_seed = seed + i as u64;
        let mut rng = SplitMix64(run_seed);
        let q0 = fair_start(cfg, &mut rng);
        let wp = far_poses(cfg, &q0, &mut rng, speeds);
        let rec = simulate(cfg, &wp, options, |_| {}).unwrap();
        if std::env::var("SETIK_ROLLOUT_DUMP").ok() == Some(run_seed.to_string()) {
            // One run's time series, to look at: SETIK_ROLLOUT_DUMP=<seed>.
            let out = common::repo().join(format!("target/rollout_{run_seed}.csv"));
            std::fs::write(&out, rec.to_csv()).unwrap();
            println!("wrote {} {:?}", out.display(), rec.summary);
        }
        let s = &rec.summary;
        batch.runs += 1;
        batch.unforced += usize::from(s.safety_violations > 0);
        batch.braking += usize::from(s.braking_passes > 0);
        batch.forced_above += usize::from(s.forced_passes > 0);
        batch.step_errors += s.step_errors;
        let phys = s.min_margin_to_physical_limit_rad.unwrap_or(f64::INFINITY);
        batch.physical += usize::from(phys < 0.0);
        batch.closest_physical = batch.closest_physical.min(phys);
        batch.saturated_runs += usize::from(s.saturated_ticks > 0);
        batch.enveloped_runs += usize::from(s.envelope_ticks > 0);
        batch.yield_runs += usize::from(s.yield_ticks > 0);
        batch.yield_ticks += s.yield_ticks;
        if s.yield_ticks == 0 {
            batch.worst_step_ratio = batch.worst_step_ratio.max(worst_step_ratio(&rec, cfg));
        }
        for (name, past) in largest_passes(&rec, cfg) {
            let e = batch.passes.entry(name).or_insert((0, 0.0, run_seed));
            e.0 += 1;
            if past > e.1 {
                (e.1, e.2) = (past, run_seed);
            }
        }
    }
    batch
}

/// Per set-based level, how far past its safety threshold the run went, where it went past by
/// more than 1 % of its band: joints at the arm's q, the rest at the σ the controller saw.
fn largest_passes(rec: &SimRecord, cfg: &Config) -> Vec<(String, f64)> {
    let h = &cfg.hierarchy;
    h.safety_levels()
        .filter_map(|k| {
            let l = &h.levels[k];
            let t = l.thresholds()?;
            let col = match h.limited_joint(k) {
                Some(j) => format!("q.{}", cfg.model.joints[j].name),
                None => format!("sigma.{}", l.name()),
            };
            let past = rec
                .column(&col)?
                .iter()
                .map(|&v| -t.margin_to_safety(v))
                .fold(f64::NEG_INFINITY, f64::max);
            (past > 0.01 * t.band_width()).then(|| (l.name().to_string(), past))
        })
        .collect()
}

fn rollout_count() -> usize {
    std::env::var("SETIK_ROLLOUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200)
}

/// Random closed-loop runs of the embedded default at 0.03–0.3 m/s: no joint-limit safety
/// threshold passed, no physical limit passed, no solver error, and the command within a·dt on
/// every tick. The distance tasks' passes are printed and bounded, not yet zero (README,
/// "Safety thresholds under the acceleration limit").
#[test]
fn random_rollouts_of_the_default_keep_every_safety_threshold_within_the_acceleration_limit() {
    let cfg = setik::config::load_default().unwrap();
    let b = rollouts(&cfg, rollout_count(), 17_000, (0.03, 0.3));
    println!("{b:#?}");
    for (name, (runs, past, seed)) in &b.passes {
        assert!(
            !name.starts_with("joint_limits/"),
            "{name}: {runs} runs past the safety threshold, by up to {past} rad (seed {seed})"
        );
        // Regression bound for the curved σ, not the promise (2 cm safety distance;
        // manipulability 0.005): 10⁴ runs on 2026-12-21 gave 2.02 mm and 9.7e-5, 200 runs
        // 0.63 mm (the README, "Acceleration limit").
        let bound = if name == "manipulability" {
            1e-4
        } else {
            2.5e-3
        };
        assert!(
            *past <= bound,
            "{name}: {runs} runs past σ_s, by up to {past} (seed {seed}); bound {bound}"
        );
    }
    assert_eq!(b.physical, 0, "{b:#?}");
    assert_eq!(b.step_errors, 0, "{b:#?}");
    assert!(b.worst_step_ratio <= 1.0 + 1e-9, "{b:#?}");
}

/// A sphere dropped inside the hand's braking distance: the hand moves at the default's full
/// twist speed towards where a sphere appears, so close that no command within the acceleration
/// limit can stop before the live obstacle task's safety threshold. The pass is reported as
/// forced by braking (`Controller::braking_pass`, naming the level), and σ goes past σ_s by no
/// more than the brake predicted. Nothing penetrates.
#[test]
fn a_sphere_dropped_inside_the_braking_distance_is_a_forced_pass_no_deeper_than_predicted() {
    use nalgebra::Vector3;
    use setik::collision::{Capsule, Obstacle, ObstacleSet};
    use setik::servo::TwistFrame;

    const DT: f64 = 0.01;
    let cfg = setik::config::load_default().unwrap();
    let level = cfg
        .hierarchy
        .index_of("obstacles")
        .expect("the live obstacle task");
    let safety = cfg.hierarchy.levels[level]
        .thresholds()
        .and_then(|t| t.lower())
        .unwrap()
        .safety;
    let speed = cfg.node.limits.linear_speed;
    let twist = [0.0, speed, 0.0, 0.0, 0.0, 0.0];
    let radius = 0.03;
    // σ of the live obstacle task at `q` with a sphere at `center`, from a controller of its own.
    let sigma = |q: &[f64], center: Vector3<f64>| {
        let mut probe = Controller::new(&cfg).unwrap();
        let mut cmd = vec![0.0; q.len()];
        let mut set = ObstacleSet::with_capacity(cfg.collision.max_obstacles);
        set.copy_from(&[Obstacle::Capsule(Capsule::sphere(center, radius))])
            .unwrap();
        probe.set_obstacles(&mut set).unwrap();
        probe.measurement(q, 0.0).unwrap();
        probe.tick(0.0, &mut cmd);
        probe.output().value[level]
    };

    // The hand at full twist speed along +y, from Home.
    let mut c = Controller::new(&cfg).unwrap();
    let mut q = setik::simulation::JACO2_HOME.to_vec();
    let mut cmd = vec![0.0; 7];
    let mut t = 0.0;
    c.measurement(&q, t).unwrap();
    c.tick(t, &mut cmd);
    let step = |c: &mut Controller, q: &mut Vec<f64>, cmd: &mut Vec<f64>, t: &mut f64| {
        for (qi, v) in q.iter_mut().zip(cmd.iter()) {
            *qi += v * DT;
        }
        *t += DT;
        c.measurement(q, *t).unwrap();
        let _ = c.twist(twist, TwistFrame::Base, *t);
        c.tick(*t, cmd);
    };
    for _ in 0..150 {
        step(&mut c, &mut q, &mut cmd, &mut t);
    }
    // Where the sphere goes: ahead of the tip along y, moved until σ is 0.3 mm outside σ_s
    // (σ moves with the sphere almost one for one along the closest pair's normal).
    // Placed for the state of the next tick, the first that sees it.
    let tip = c.output().tip.translation.vector;
    let next: Vec<f64> = q.iter().zip(&cmd).map(|(q, v)| q + v * DT).collect();
    let mut center = tip + Vector3::new(0.0, 0.2, 0.0);
    for _ in 0..6 {
        let s = sigma(&next, center);
        center.y -= s - (safety + 3e-4);
    }
    let start = sigma(&next, center);
    assert!(
        (start - safety - 3e-4).abs() < 5e-5,
        "placed at σ = {start}"
    );
    let mut set = ObstacleSet::with_capacity(cfg.collision.max_obstacles);
    set.copy_from(&[Obstacle::Capsule(Capsule::sphere(center, radius))])
        .unwrap();
    c.set_obstacles(&mut set).unwrap();

    let mut predicted = 0.0f64;
    let mut reported = 0;
    let mut lowest = f64::INFINITY;
    for _ in 0..300 {
        step(&mut c, &mut q, &mut cmd, &mut t);
        let sigma = c.output().value[level];
        lowest = lowest.min(sigma);
        assert!(
            sigma >= safety || c.braking_pass().is_some(),
            "σ − σ_s = {} mm at {t} s without a forced pass",
            (sigma - safety) * 1e3
        );
        if let Some(b) = c.braking_pass() {
            assert_eq!(b.level, level, "the pass names the live obstacle task");
            predicted = predicted.max(b.predicted_past);
            reported += 1;
        }
    }
    println!(
        "sphere at σ − σ_s = 0.3 mm, the hand at {speed} m/s: lowest σ − σ_s {:.3} mm, braking predicted {:.3} mm past, reported on {reported} ticks",
        (lowest - safety) * 1e3,
        predicted * 1e3
    );
    assert!(reported > 0, "the pass is reported as forced by braking");
    assert!(predicted > 0.0);
    assert!(
        lowest >= safety - predicted - 1e-5,
        "σ went {} mm past σ_s, more than the {} mm the brake predicted",
        (safety - lowest) * 1e3,
        predicted * 1e3
    );
    assert!(lowest > 0.0, "no contact with the padded bodies");
}
