//! Random closed-loop rollouts through `setik simulate` (so through the node's own
//! `Controller`): fair starts, far reachable poses, and what a batch of runs saw. Shared by
//! the safety tests of the default (`tests/safety_limits.rs`) and of the configurations
//! `setik init` writes (`tests/init.rs`).
#![allow(dead_code)]

use nalgebra::UnitQuaternion;
use setik::config::waypoints::WaypointFile;
use setik::config::{Config, SplitMix64};
use setik::controller::Controller;
use setik::simulation::{simulate, SimOptions, SimRecord};
use setik::trajectory::{Limits, OnGoalFailure, Waypoint};

/// A scene for one run: the configuration with obstacles placed for it, and how many.
pub type Scene = fn(&Config, &[f64], &WaypointFile, &mut SplitMix64) -> (Config, usize);

/// How the runs of a batch are made.
#[derive(Clone, Copy)]
pub struct Plan {
    /// The waypoints' linear speed is drawn from this range [m/s].
    pub speeds: (f64, f64),
    /// Obstacles placed for each run, if any.
    pub scene: Option<Scene>,
    /// Where each run starts.
    pub start: Start,
}

/// The median of `v` (NaN for none).
pub fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Where a run starts.
#[derive(Clone, Copy, Debug)]
pub enum Start {
    /// A random [`fair_start`] with at least this w (beyond the manipulability task's band).
    Fair {
        /// The least w.
        min_w: f64,
    },
    /// The configuration's home, as `setik simulate` starts without `initial_q`.
    Home,
    /// This configuration.
    At(&'static [f64]),
}

/// The largest |Δq̇_i| / (a_i·dt) between two samples of a run: ≤ 1 when the command kept the
/// acceleration limit on every tick.
pub fn worst_step_ratio(rec: &SimRecord, cfg: &Config) -> f64 {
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

/// What a batch of rollouts saw.
#[derive(Debug, Default)]
pub struct Batch {
    pub runs: usize,
    pub unforced: usize,
    pub braking: usize,
    pub forced_above: usize,
    pub physical: usize,
    pub step_errors: usize,
    pub worst_step_ratio: f64,
    pub saturated_runs: usize,
    pub enveloped_runs: usize,
    pub closest_physical: f64,
    /// Runs with a body inside an obstacle, the table or the arm.
    pub penetrations: usize,
    /// Obstacles placed, over all runs.
    pub obstacles: usize,
    /// Level name → runs in which it activated.
    pub activated: std::collections::BTreeMap<String, usize>,
    /// Level name → the closest it came to its safety threshold over all runs [σ units]
    /// (negative: past it).
    pub closest_safety: std::collections::BTreeMap<String, f64>,
    /// The smallest true distance of the obstacle task's bodies to an obstacle [m].
    pub closest_obstacle: f64,
    /// Seeds of the first runs with an unforced pass, a pass forced by braking or a penetration, to look at
    /// with SETIK_ROLLOUT_DUMP.
    pub seeds_to_look_at: Vec<u64>,
    /// Level name → (runs past its safety threshold by more than 1 % of its band, the largest
    /// pass [σ units], its seed), from the time series, however the summary classed it.
    pub passes: std::collections::BTreeMap<String, (usize, f64, u64)>,
    /// Each run's RMS position tracking error [m], in run order.
    pub rms_tracking: PerRun,
}

/// One figure per run; shown as its count and median.
#[derive(Default)]
pub struct PerRun(pub Vec<f64>);

impl std::fmt::Debug for PerRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} runs, median {:.4}", self.0.len(), median(&self.0))
    }
}

impl Batch {
    /// Both batches' runs as one.
    fn merge(mut self, o: Batch) -> Batch {
        self.runs += o.runs;
        self.unforced += o.unforced;
        self.braking += o.braking;
        self.forced_above += o.forced_above;
        self.physical += o.physical;
        self.step_errors += o.step_errors;
        self.worst_step_ratio = self.worst_step_ratio.max(o.worst_step_ratio);
        self.saturated_runs += o.saturated_runs;
        self.enveloped_runs += o.enveloped_runs;
        self.closest_physical = self.closest_physical.min(o.closest_physical);
        self.penetrations += o.penetrations;
        self.obstacles += o.obstacles;
        for (name, runs) in o.activated {
            *self.activated.entry(name).or_insert(0) += runs;
        }
        for (name, m) in o.closest_safety {
            let e = self.closest_safety.entry(name).or_insert(f64::INFINITY);
            *e = e.min(m);
        }
        self.closest_obstacle = self.closest_obstacle.min(o.closest_obstacle);
        self.seeds_to_look_at.extend(o.seeds_to_look_at);
        self.rms_tracking.0.extend(o.rms_tracking.0);
        for (name, (runs, past, seed)) in o.passes {
            let e = self.passes.entry(name).or_insert((0, 0.0, seed));
            e.0 += runs;
            if past > e.1 {
                (e.1, e.2) = (past, seed);
            }
        }
        self
    }
}

/// A start inside every joint-limit level's activation thresholds, with no set-based task in
/// its band and w ≥ `min_w` (0.007 in issue 17's rollouts).
pub fn fair_start(cfg: &Config, rng: &mut SplitMix64, min_w: f64) -> Vec<f64> {
    let h = &cfg.hierarchy;
    let mut c = Controller::new(cfg).unwrap();
    let mut cmd = vec![0.0; cfg.model.dof()];
    loop {
        let mut q = super::random_q(&cfg.model, rng);
        for k in h.safety_levels() {
            if let (Some(j), Some(t)) = (h.limited_joint(k), h.levels[k].thresholds()) {
                let (lo, hi) = (t.lower().unwrap().activation, t.upper().unwrap().activation);
                q[j] = lo + 0.01 + (hi - lo - 0.02) * rng.next_f64();
            }
        }
        let (in_band, w) = at_start(&mut c, &mut cmd, &q);
        if !in_band && w >= min_w {
            return q;
        }
    }
}

/// Whether any set-based task of `c` is in its band at `q`, and w there.
pub fn at_start(c: &mut Controller, cmd: &mut [f64], q: &[f64]) -> (bool, f64) {
    c.measurement(q, 0.0).unwrap();
    c.tick(0.0, cmd);
    (c.output().in_band.iter().any(|b| *b), c.manipulability())
}

/// Three far reachable poses (the tips of random configurations) at a random speed.
pub fn far_poses(
    cfg: &Config,
    q0: &[f64],
    rng: &mut SplitMix64,
    speeds: (f64, f64),
) -> WaypointFile {
    let mut data = cfg.model.data();
    let waypoints = (0..3)
        .map(|_| {
            let q = super::random_q(&cfg.model, rng);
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

/// `n` rollouts of `cfg` from `seed` on, over two threads; with a scene, each run among the
/// obstacles it places. The runs are the same whatever the split: each one's scene comes from
/// its own seed.
pub fn rollouts(cfg: &Config, n: usize, seed: u64, plan: Plan) -> Batch {
    let half = n / 2;
    let (a, b) = std::thread::scope(|scope| {
        let first = scope.spawn(|| rollouts_from(cfg, 0..half, seed, plan));
        let second = rollouts_from(cfg, half..n, seed, plan);
        (first.join().unwrap(), second)
    });
    a.merge(b)
}

/// The rollouts `range` of [`rollouts`].
pub fn rollouts_from(cfg: &Config, range: std::ops::Range<usize>, seed: u64, plan: Plan) -> Batch {
    let mut batch = Batch {
        closest_physical: f64::INFINITY,
        closest_obstacle: f64::INFINITY,
        ..Batch::default()
    };
    let options = SimOptions {
        on_goal_failure: Some(OnGoalFailure::Skip),
        ..SimOptions::default()
    };
    for i in range {
        let run_seed = seed + i as u64;
        let mut rng = SplitMix64(run_seed);
        // SETIK_ROLLOUT_ONLY=<seed>: that run alone (with SETIK_ROLLOUT_DUMP, to look at it).
        if std::env::var("SETIK_ROLLOUT_ONLY").is_ok_and(|s| s != run_seed.to_string()) {
            continue;
        }
        let q0 = match plan.start {
            Start::Fair { min_w } => fair_start(cfg, &mut rng, min_w),
            Start::Home => cfg.home.clone(),
            Start::At(q) => q.to_vec(),
        };
        let wp = far_poses(cfg, &q0, &mut rng, plan.speeds);
        let scene;
        let cfg = match plan.scene {
            Some(place) => {
                let (with, count) = place(cfg, &q0, &wp, &mut rng);
                batch.obstacles += count;
                scene = with;
                &scene
            }
            None => cfg,
        };
        let rec = simulate(cfg, &wp, options, |_| {}).unwrap();
        let dump = std::env::var("SETIK_ROLLOUT_DUMP").unwrap_or_default();
        if dump.split(',').any(|s| s == run_seed.to_string()) {
            // Runs' time series, to look at: SETIK_ROLLOUT_DUMP=<seed>[,<seed>…].
            let out = super::repo().join(format!("target/rollout_{run_seed}.csv"));
            std::fs::write(&out, rec.to_csv()).unwrap();
            println!("wrote {} {:?}", out.display(), rec.summary);
        }
        let s = &rec.summary;
        batch.runs += 1;
        batch.rms_tracking.0.push(s.rms_tracking_error_m);
        batch.unforced += usize::from(s.safety_violations > 0);
        batch.braking += usize::from(s.braking_passes > 0);
        batch.penetrations += usize::from(s.penetrations > 0);
        let step_ratio = worst_step_ratio(&rec, cfg);
        if (s.safety_violations > 0
            || s.braking_passes > 0
            || s.penetrations > 0
            || step_ratio > 1.0 + 1e-9)
            && batch.seeds_to_look_at.len() < 10
        {
            batch.seeds_to_look_at.push(run_seed);
        }
        for (name, count) in &s.activations {
            *batch.activated.entry(name.clone()).or_insert(0) += usize::from(*count > 0);
        }
        if plan.scene.is_some() {
            batch.closest_obstacle = batch.closest_obstacle.min(s.min_distance_m["obstacles"]);
        }
        batch.forced_above += usize::from(s.forced_passes > 0);
        batch.step_errors += s.step_errors;
        let phys = s.min_margin_to_physical_limit_rad.unwrap_or(f64::INFINITY);
        batch.physical += usize::from(phys < 0.0);
        batch.closest_physical = batch.closest_physical.min(phys);
        batch.saturated_runs += usize::from(s.saturated_ticks > 0);
        batch.enveloped_runs += usize::from(s.envelope_ticks > 0);
        batch.worst_step_ratio = batch.worst_step_ratio.max(step_ratio);
        for (name, margin, band) in closest_margins(&rec, cfg) {
            let closest = batch
                .closest_safety
                .entry(name.clone())
                .or_insert(f64::INFINITY);
            *closest = closest.min(margin);
            let past = -margin;
            if past > 0.01 * band {
                let e = batch.passes.entry(name).or_insert((0, 0.0, run_seed));
                e.0 += 1;
                if past > e.1 {
                    (e.1, e.2) = (past, run_seed);
                }
            }
        }
    }
    batch
}

/// Per set-based level, the closest the run came to its safety threshold (negative: how far
/// past it went) and its band: joints at the arm's q, the rest at the σ the controller saw.
pub fn closest_margins(rec: &SimRecord, cfg: &Config) -> Vec<(String, f64, f64)> {
    let h = &cfg.hierarchy;
    h.safety_levels()
        .filter_map(|k| {
            let l = &h.levels[k];
            let t = l.thresholds()?;
            let col = match h.limited_joint(k) {
                Some(j) => format!("q.{}", cfg.model.joints[j].name),
                None => format!("sigma.{}", l.name()),
            };
            let margin = rec
                .column(&col)?
                .iter()
                .map(|&v| t.margin_to_safety(v))
                .fold(f64::INFINITY, f64::min);
            Some((l.name().to_string(), margin, t.band_width()))
        })
        .collect()
}

/// The count in the environment variable `var`, else `default`.
pub fn rollout_count(var: &str, default: usize) -> usize {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// What every batch without obstacles must show: no unforced pass, none forced by braking (none
/// can be, from fair starts), any sample past σ_s by more than 1 % of its band forced by the
/// tasks above, no physical limit passed, no solver error, the command within a·dt.
pub fn held(b: &Batch) {
    println!("{b:#?}");
    assert_eq!(b.unforced, 0, "runs with an unforced pass: {b:#?}");
    assert_eq!(b.braking, 0, "runs with a pass forced by braking: {b:#?}");
    assert!(b.passes.is_empty() || b.forced_above > 0, "{b:#?}");
    assert_eq!(b.physical, 0, "{b:#?}");
    assert_eq!(b.step_errors, 0, "{b:#?}");
    assert!(b.worst_step_ratio <= 1.0 + 1e-9, "{b:#?}");
}
