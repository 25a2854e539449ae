//! Offline closed-loop simulation: a hierarchy, a waypoint path and the kinematic [`Integrator`]
//! at the configuration's rate; every sample recorded, and the summary figures of the paper's
//! case studies (activations, joints reaching limits, tracking errors, manipulability).
//!
//! Pure: no files, no clock. `setik simulate` writes the CSV, JSON and plots.

use std::collections::BTreeMap;

use nalgebra::Isometry3;

use crate::config::waypoints::WaypointFile;
use crate::config::Config;
use crate::controller::{Controller, Event, GoalError, Status};
use crate::hierarchy::Role;
use crate::sim::{Integrator, IntegratorError, IntegratorOptions};
use crate::solver::StepError;
use crate::task::Target;
use crate::trajectory::{OnGoalFailure, Trajectory};
use crate::{Error, Solver};

/// The Jaco² "Home" configuration (JACO2.md), the default `robot.home` of a j2s7s300 chain.
pub use crate::config::JACO2_HOME;

/// Options of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Simulated time [s]; default: the trajectory's end plus `settle_s`.
    pub duration_s: Option<f64>,
    /// Extra time after the last waypoint's hold when `duration_s` is not given [s].
    pub settle_s: f64,
    /// Actuator lag and feedback delay.
    pub integrator: IntegratorOptions,
    /// What the controller does when a waypoint is blocked or times out, in place of the
    /// configuration's `on_goal_failure` (`skip`: follow the whole path whatever it meets).
    pub on_goal_failure: Option<OnGoalFailure>,
    /// False: the acceleration limit without the braking envelope, a plain rate limit, as the
    /// controller was before it (issue 17). Only for the comparison `setik reproduce` plots:
    /// it passes safety thresholds. The node always brakes.
    pub braking_envelope: bool,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            duration_s: None,
            settle_s: 1.0,
            integrator: IntegratorOptions::default(),
            on_goal_failure: None,
            braking_envelope: true,
        }
    }
}

/// Every sample of a run, as flat rows (see [`SimRecord::header`]).
#[derive(Debug, Clone)]
pub struct SimRecord {
    /// Column names.
    pub header: Vec<String>,
    /// Row-major samples, `header.len()` per row.
    pub data: Vec<f64>,
    /// Joint names.
    pub joints: Vec<String>,
    /// Level names.
    pub levels: Vec<String>,
    /// Set-based level name → its thresholds (for plots).
    pub thresholds: BTreeMap<String, LevelThresholds>,
    /// Summary of the run.
    pub summary: Summary,
    /// The controller's events, with their time [s].
    pub events: Vec<(f64, Event)>,
    /// Control period [s].
    pub dt: f64,
}

/// The thresholds of one set-based level, for plotting.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelThresholds {
    /// The task's YAML name (`joint_position`, `manipulability`, `plane`, ...).
    pub task: String,
    /// The joint, for a joint-limit level.
    pub joint: Option<String>,
    /// Safety thresholds present (lower, upper).
    pub safety: Vec<f64>,
    /// Activation thresholds present.
    pub activation: Vec<f64>,
}

/// How deep a body may be inside an obstacle before a sample counts as a penetration [m].
pub const PENETRATION_TOLERANCE_M: f64 = 0.001;

/// The figures of one run (`summary.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// RMS of |p_d(t) − p(t)| over the run [m].
    pub rms_tracking_error_m: f64,
    /// Max of |p_d(t) − p(t)| [m].
    pub max_tracking_error_m: f64,
    /// RMS of the orientation error angle [rad].
    pub rms_orientation_error_rad: f64,
    /// Distance from the tip to the last waypoint at the end [m].
    pub final_position_error_m: f64,
    /// Set-based level name → number of inactive → active transitions.
    pub activations: BTreeMap<String, usize>,
    /// Set-based level name → time spent active [s].
    pub active_time_s: BTreeMap<String, f64>,
    /// Joints whose limit task ever activated.
    pub joints_reaching_limits: Vec<String>,
    /// Smallest distance of a limited joint to its physical limit [rad] (None if no joint has
    /// finite physical limits in a joint-limit task).
    pub min_margin_to_physical_limit_rad: Option<f64>,
    /// Smallest distance of a limited joint to its safety threshold [rad] (negative = past it).
    pub min_margin_to_safety_threshold_rad: Option<f64>,
    /// Smallest manipulability seen (None without a manipulability level).
    pub min_manipulability: Option<f64>,
    /// The manipulability set-based task's safety threshold, if any.
    pub manipulability_safety_threshold: Option<f64>,
    /// Samples at which a set-based task was past its safety threshold by more than
    /// [`SAFETY_TOLERANCE_OF_BAND`] of its band, unforced.
    pub safety_violations: usize,
    /// Set-based level name → its largest unforced pass of its safety threshold [σ units], for
    /// the levels that had one.
    pub safety_passes: BTreeMap<String, f64>,
    /// The largest tolerance used ([`SAFETY_TOLERANCE_OF_BAND`] of a level's band).
    pub safety_tolerance: f64,
    /// Samples at which a safety task was past its safety threshold forced by an active one
    /// above it (the solver's [`crate::solver::ForcedPass`]), and those after, until it is back
    /// at σ_s, at which it is no deeper than it was forced to (its way back).
    pub forced_passes: usize,
    /// Samples at which a safety task was past its safety threshold because braking could not
    /// keep it ([`crate::controller::BrakingPass`]).
    pub braking_passes: usize,
    /// "<task> by <task above>" or "<task> by braking" → samples, for the forced passes.
    pub forced_pass_tasks: BTreeMap<String, usize>,
    /// Distance level name → the smallest true (not soft) distance of its pairs over the run
    /// [m], on the padded bodies.
    pub min_distance_m: BTreeMap<String, f64>,
    /// Samples at which a body of a distance level was inside an obstacle, across a plane or
    /// inside another body by more than 1 mm (padded bodies).
    pub penetrations: usize,
    /// The largest change of a joint's command in one step [rad/s], after the acceleration
    /// limit (`node.max_joint_acceleration`) where the configuration has one.
    pub max_command_change_rad_s: f64,
    /// Ticks at which the braking envelope changed the acceleration-limited command (steered
    /// or slowed it).
    pub envelope_ticks: usize,
    /// Ticks at which the solver's velocity saturation scaled q̇ down.
    pub saturated_ticks: usize,
    /// Ticks where the solver refused the state (should be 0).
    pub step_errors: usize,
    /// Any NaN in q or q̇ (should be false).
    pub non_finite: bool,
    /// The controller's events, `"<t> <event>"` as on `~/events`.
    pub events: Vec<String>,
    /// Simulated time [s].
    pub duration_s: f64,
    /// Control steps.
    pub steps: usize,
}

/// Why a simulation cannot run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimulationError {
    /// The configuration does not make a controller.
    #[error(transparent)]
    Setup(#[from] Error),
    /// The waypoints are not in the chain's base frame.
    #[error("waypoint frame {frame:?} is not the chain's base link {base:?}: positions must be given in the base frame")]
    Frame {
        /// The waypoint file's frame.
        frame: String,
        /// The chain's base link.
        base: String,
    },
    /// `initial_q` is not one value per joint.
    #[error("initial_q has {given} entries; the chain has {} joints: {}", .joints.len(), .joints.join(", "))]
    InitialQ {
        /// Entries given.
        given: usize,
        /// The chain's joints.
        joints: Vec<String>,
    },
    /// The arm cannot start at `initial_q`.
    #[error("initial_q: {0}")]
    Start(#[from] IntegratorError),
    /// The controller refused the simulated arm's state.
    #[error("the simulated state at t = {t} s: {source}")]
    State {
        /// The time [s].
        t: f64,
        /// Why.
        source: StepError,
    },
    /// The controller refused the waypoints.
    #[error("the path: {0}")]
    Path(#[from] GoalError),
    /// `duration_s` not > 0.
    #[error("duration {0} s: must be > 0")]
    Duration(f64),
}

/// The start configuration: the file's `initial_q`, else the configuration's home
/// ([`Config::home`]: `robot.home`, the Jaco² Home for a j2s7s300 chain, else the middle of
/// each joint's limits).
pub fn initial_q(cfg: &Config, wp: &WaypointFile) -> Result<Vec<f64>, SimulationError> {
    let n = cfg.model.dof();
    if let Some(q) = &wp.initial_q {
        if q.len() != n {
            return Err(SimulationError::InitialQ {
                given: q.len(),
                joints: cfg
                    .model
                    .joint_names()
                    .iter()
                    .map(|j| j.to_string())
                    .collect(),
            });
        }
        return Ok(q.clone());
    }
    Ok(cfg.home.clone())
}

/// Run a closed-loop simulation: the node's own [`Controller`] (the reference waiting at each
/// waypoint for the tip, the goal outcomes, the command's acceleration limit and braking
/// envelope) on the kinematic [`Integrator`], at the configuration's rate. The waypoints are
/// sent as one `~/path` after the first tick; the run ends `settle_s` after the path does
/// (done, or held after a failure), unless `duration_s` is given. `progress` is called with the
/// fraction done (for a terminal bar).
///
/// # Errors
/// [`SimulationError`] if the waypoint frame is not the chain's base, `initial_q` does not fit,
/// the hierarchy has no frame task to follow the path, or the options are invalid.
pub fn simulate(
    cfg: &Config,
    wp: &WaypointFile,
    options: SimOptions,
    mut progress: impl FnMut(f64),
) -> Result<SimRecord, SimulationError> {
    if wp.frame != cfg.model.base {
        return Err(SimulationError::Frame {
            frame: wp.frame.clone(),
            base: cfg.model.base.clone(),
        });
    }
    // The waypoint file's trajectory bounds are the path's, as a node's would be its own.
    let mut cfg = cfg.clone();
    cfg.node.limits = wp.limits;
    if let Some(f) = options.on_goal_failure {
        cfg.node.goal.on_failure = f;
    }
    let cfg = &cfg;
    let mut controller = Controller::new(cfg)?;
    if !options.braking_envelope {
        controller.plain_rate_limit();
    }
    let dt = 1.0 / cfg.timing.rate_hz;
    let q0 = initial_q(cfg, wp)?;
    let mut arm = Integrator::new(
        &cfg.model,
        &cfg.params.velocity_limits,
        &q0,
        options.integrator,
    )?;
    let horizon = Horizon::new(cfg, wp, &q0, options)?;
    let mut rec = Recorder::new(cfg, controller.solver(), horizon.max_steps);
    let mut cmd = vec![0.0; cfg.model.dof()];
    let mut last_report = 0.0;
    let mut step = 0usize;
    loop {
        let t = step as f64 * dt;
        controller
            .measurement(arm.measured(), t)
            .map_err(|source| SimulationError::State { t, source })?;
        let event = controller.tick(t, &mut cmd);
        if step == 0 {
            // After the first tick the controller knows the start pose, as a node does.
            controller.goal(&wp.waypoints, true)?;
        }
        rec.sample(t, &mut controller, &arm, &cmd, event);
        if horizon.over(step, t, rec.path_ended_at) {
            break;
        }
        arm.step(&cmd, dt);
        step += 1;
        let frac = horizon.fraction(step, rec.path_ended_at);
        if frac - last_report >= 0.01 {
            progress(frac);
            last_report = frac;
        }
    }
    progress(1.0);
    let last = wp.waypoints.last().map(|w| w.position);
    Ok(rec.finish(cfg, controller.solver(), &arm, last))
}

/// When a run ends.
struct Horizon {
    /// A fixed number of steps (`duration_s`), if given.
    fixed: Option<usize>,
    /// Time after the path's end [s].
    settle_s: f64,
    /// The most steps a run may take: the path's nominal duration, every waypoint's
    /// `goal_time_tolerance`, and the settling.
    max_steps: usize,
    dt: f64,
}

impl Horizon {
    fn new(
        cfg: &Config,
        wp: &WaypointFile,
        q0: &[f64],
        options: SimOptions,
    ) -> Result<Self, SimulationError> {
        let dt = 1.0 / cfg.timing.rate_hz;
        let settle_s = options.settle_s.max(0.0);
        let fixed = match options.duration_s {
            Some(d) if d.is_finite() && d > 0.0 => Some((d / dt).ceil() as usize),
            Some(d) => return Err(SimulationError::Duration(d)),
            None => None,
        };
        let mut data = cfg.model.data();
        crate::model::forward_kinematics(&cfg.model, &mut data, q0);
        let nominal = Trajectory::through(data.tip, wp.limits, &wp.waypoints).end_time();
        let waits =
            wp.waypoints.len() as f64 * (cfg.node.goal.time_tolerance + cfg.node.goal.stall_s);
        let max_steps = fixed.unwrap_or(((nominal + waits + settle_s + 1.0) / dt).ceil() as usize);
        Ok(Self {
            fixed,
            settle_s,
            max_steps,
            dt,
        })
    }

    /// True once the run is over at `step` (time `t`), the path having ended at `ended`.
    fn over(&self, step: usize, t: f64, ended: Option<f64>) -> bool {
        match (self.fixed, ended) {
            (Some(n), _) => step >= n,
            (None, Some(e)) => t >= e + self.settle_s - 0.5 * self.dt || step >= self.max_steps,
            (None, None) => step >= self.max_steps,
        }
    }

    fn fraction(&self, step: usize, ended: Option<f64>) -> f64 {
        let total = match (self.fixed, ended) {
            (None, Some(e)) => ((e + self.settle_s) / self.dt).min(self.max_steps as f64),
            _ => self.max_steps as f64,
        };
        (step as f64 / total.max(1.0)).min(1.0)
    }
}

/// Columns after the per-joint, per-level and distance ones.
const TAIL_COLUMNS: [&str; 21] = [
    "mode",
    "in_band",
    "modes_tried",
    "scale",
    "manipulability",
    "tracking_error_m",
    "orientation_error_rad",
    "desired.x",
    "desired.y",
    "desired.z",
    "desired.qx",
    "desired.qy",
    "desired.qz",
    "desired.qw",
    "actual.x",
    "actual.y",
    "actual.z",
    "actual.qx",
    "actual.qy",
    "actual.qz",
    "actual.qw",
];

/// The fraction of a set-based level's band by which σ may be past its safety threshold before
/// a sample counts as a pass ([`Summary::safety_violations`]): the controller's, which follows
/// forced passes with it.
pub use crate::controller::forced::SAFETY_TOLERANCE_OF_BAND;

/// What a run keeps: the samples and the running figures of the summary.
struct Recorder {
    header: Vec<String>,
    rows: Vec<f64>,
    level_names: Vec<String>,
    /// The set-based levels, their joint (for a joint-limit level), and their tolerance.
    set_based: Vec<(usize, Option<usize>, f64)>,
    /// Distance levels, probed at the actual q.
    probes: Vec<(usize, crate::task::Distance)>,
    min_distance: Vec<f64>,
    manip_level: Option<usize>,
    data: crate::model::Data,
    activations: Vec<usize>,
    active_time: Vec<f64>,
    was_active: Vec<bool>,
    sum_sq: f64,
    max_err: f64,
    sum_sq_rot: f64,
    samples: usize,
    min_phys: Option<f64>,
    min_safety: Option<f64>,
    min_manip: Option<f64>,
    violations: usize,
    passes: BTreeMap<String, f64>,
    forced_passes: usize,
    forced_pass_tasks: BTreeMap<String, usize>,
    braking_passes: usize,
    penetrations: usize,
    max_change: f64,
    envelope_ticks: usize,
    saturated_ticks: usize,
    step_errors: usize,
    non_finite: bool,
    events: Vec<(f64, Event)>,
    /// When the path ended: done, or held after a blocked or timed-out waypoint.
    path_ended_at: Option<f64>,
    dt: f64,
}

impl Recorder {
    fn new(cfg: &Config, solver: &Solver, max_steps: usize) -> Self {
        let h = solver.hierarchy();
        let levels = &h.levels;
        let level_names: Vec<String> = levels.iter().map(|l| l.name().to_string()).collect();
        let mut header = vec!["t".to_string()];
        let joint_names = cfg.model.joint_names();
        header.extend(joint_names.iter().map(|j| format!("q.{j}")));
        header.extend(joint_names.iter().map(|j| format!("qdot.{j}")));
        for name in &level_names {
            header.push(format!("sigma.{name}"));
            header.push(format!("sigma_d.{name}"));
            header.push(format!("active.{name}"));
        }
        let set_based: Vec<(usize, Option<usize>, f64)> = h
            .safety_levels()
            .map(|k| {
                let band = levels[k].thresholds().map_or(0.0, |t| t.band_width());
                (k, h.limited_joint(k), SAFETY_TOLERANCE_OF_BAND * band)
            })
            .collect();
        // Distance levels (set-based ones: a twin measures the same), probed at the actual q.
        let probes: Vec<(usize, crate::task::Distance)> =
            h.distance_levels().map(|(k, d)| (k, d.clone())).collect();
        for (k, _) in &probes {
            header.push(format!("distance.{}", level_names[*k]));
        }
        header.extend(TAIL_COLUMNS.iter().map(|h| h.to_string()));
        let nl = levels.len();
        Self {
            rows: Vec::with_capacity(header.len() * (max_steps + 1)),
            header,
            min_distance: vec![f64::INFINITY; probes.len()],
            probes,
            // The first manipulability level, set-based or not (a passive one measures too).
            manip_level: h.manipulability_level(),
            set_based,
            level_names,
            data: cfg.model.data(),
            activations: vec![0; nl],
            active_time: vec![0.0; nl],
            was_active: vec![false; nl],
            sum_sq: 0.0,
            max_err: 0.0,
            sum_sq_rot: 0.0,
            samples: 0,
            min_phys: None,
            min_safety: None,
            min_manip: None,
            violations: 0,
            passes: BTreeMap::new(),
            forced_passes: 0,
            forced_pass_tasks: BTreeMap::new(),
            braking_passes: 0,
            penetrations: 0,
            max_change: 0.0,
            envelope_ticks: 0,
            saturated_ticks: 0,
            step_errors: 0,
            non_finite: false,
            events: Vec::new(),
            path_ended_at: None,
            dt: 1.0 / cfg.timing.rate_hz,
        }
    }

    /// One tick's sample: the state the command was computed for, the command, the event.
    fn sample(
        &mut self,
        t: f64,
        c: &mut Controller,
        arm: &Integrator,
        cmd: &[f64],
        event: Option<Event>,
    ) {
        if let Some(e) = event {
            let ended = match &e {
                Event::PathDone { .. } => true,
                Event::GoalBlocked { .. } | Event::GoalTimeout { .. } => {
                    c.options().goal.on_failure != OnGoalFailure::Skip || !c.has_path()
                }
                _ => false,
            };
            if ended && self.path_ended_at.is_none() {
                self.path_ended_at = Some(t);
            }
            self.events.push((t, e));
        }
        if matches!(c.status(), Status::SolverError(_)) {
            self.step_errors += 1;
        }
        self.max_change = self.max_change.max(c.command_change());
        self.envelope_ticks += usize::from(c.envelope() < 1.0);
        let desired = c.desired_pose();
        let q_act = arm.q();
        crate::model::forward_kinematics(c.solver().model(), &mut self.data, q_act);
        let tip: Isometry3<f64> = self.data.tip;
        let err = (desired.translation.vector - tip.translation.vector).norm();
        let rot_err = desired.rotation.angle_to(&tip.rotation);
        self.sum_sq += err * err;
        self.sum_sq_rot += rot_err * rot_err;
        self.max_err = self.max_err.max(err);
        self.samples += 1;
        self.rows.push(t);
        self.rows.extend_from_slice(q_act);
        self.rows.extend_from_slice(arm.qdot());
        self.levels(c, q_act);
        self.distances();
        let out = c.output();
        self.saturated_ticks += usize::from(out.scale < 1.0);
        let manip = self.manip_level.map_or(f64::NAN, |k| out.value[k]);
        if manip.is_finite() {
            self.min_manip = Some(self.min_manip.map_or(manip, |m| m.min(manip)));
        }
        self.rows.extend_from_slice(&[
            out.mode as f64,
            out.in_band_count as f64,
            out.modes_tried as f64,
            out.scale,
            manip,
            err,
            rot_err,
        ]);
        for pose in [&desired, &tip] {
            let p = pose.translation.vector;
            let r = pose.rotation;
            self.rows
                .extend_from_slice(&[p.x, p.y, p.z, r.i, r.j, r.k, r.w]);
        }
        if !cmd.iter().all(|v| v.is_finite()) || !q_act.iter().all(|v| v.is_finite()) {
            self.non_finite = true;
        }
    }

    /// Per level σ, σ_d and active; the set-based levels' activations and passes.
    fn levels(&mut self, c: &Controller, q_act: &[f64]) {
        let out = c.output();
        let levels = &c.solver().hierarchy().levels;
        for (k, l) in levels.iter().enumerate() {
            let sigma = out.value[k];
            let sigma_d = match (&l.role(), l.target()) {
                (Role::SetBased(th), _) if out.active[k] => {
                    th.desired(th.band(sigma)).unwrap_or(f64::NAN)
                }
                (Role::SetBased(_), _) => f64::NAN,
                (_, Some(Target::Scalar(v))) => v,
                _ => 0.0,
            };
            self.rows
                .extend_from_slice(&[sigma, sigma_d, if out.active[k] { 1.0 } else { 0.0 }]);
        }
        for &(k, joint, tolerance) in &self.set_based {
            let Some(th) = levels[k].thresholds() else {
                continue;
            };
            if out.active[k] && !self.was_active[k] {
                self.activations[k] += 1;
            }
            if out.active[k] {
                self.active_time[k] += self.dt;
            }
            self.was_active[k] = out.active[k];
            // A joint's σ at the arm's actual q; any other at the state the controller saw.
            let sigma = joint.map_or(out.value[k], |j| q_act[j]);
            let margin = th.margin_to_safety(sigma);
            if joint.is_some() {
                let phys = th.margin_to_physical(sigma);
                if phys.is_finite() {
                    self.min_phys = Some(self.min_phys.map_or(phys, |m| m.min(phys)));
                }
                self.min_safety = Some(self.min_safety.map_or(margin, |m| m.min(margin)));
            }
            if margin >= -tolerance {
                continue;
            }
            // A pass the tasks above forced lasts until the level is back at σ_s, as the
            // controller follows it (`controller/forced.rs`), so that the summary and the
            // node's /diagnostics count the same passes.
            if let Some(by) = c.forced_by(k) {
                self.forced_passes += 1;
                *self
                    .forced_pass_tasks
                    .entry(format!(
                        "{} by {}",
                        self.level_names[k], self.level_names[by]
                    ))
                    .or_default() += 1;
            } else if c.braking_pass().is_some_and(|b| b.level == k) {
                self.braking_passes += 1;
                *self
                    .forced_pass_tasks
                    .entry(format!("{} by braking", self.level_names[k]))
                    .or_default() += 1;
            } else {
                self.violations += 1;
                let worst = self.passes.entry(self.level_names[k].clone()).or_default();
                *worst = worst.max(-margin);
            }
        }
    }

    /// The true distances of the distance levels at the actual q (the kinematics in `data`).
    fn distances(&mut self) {
        let mut penetrating = false;
        for ((_, probe), min) in self.probes.iter_mut().zip(&mut self.min_distance) {
            let d = probe
                .exact_min(&self.data, &crate::collision::ObstacleSet::default())
                .map_or(f64::INFINITY, |c| c.distance);
            *min = min.min(d);
            penetrating |= d < -PENETRATION_TOLERANCE_M;
            self.rows.push(d);
        }
        self.penetrations += usize::from(penetrating);
    }

    fn finish(
        mut self,
        cfg: &Config,
        solver: &Solver,
        arm: &Integrator,
        last_waypoint: Option<nalgebra::Vector3<f64>>,
    ) -> SimRecord {
        let dt = self.dt;
        let h = solver.hierarchy();
        let levels = &h.levels;
        let joint_names = cfg.model.joint_names();
        let samples = self.samples.max(1) as f64;
        crate::model::forward_kinematics(&cfg.model, &mut self.data, arm.q());
        let final_tip = self.data.tip.translation.vector;
        let last_waypoint = last_waypoint.unwrap_or(final_tip);
        let summary = Summary {
            rms_tracking_error_m: (self.sum_sq / samples).sqrt(),
            max_tracking_error_m: self.max_err,
            rms_orientation_error_rad: (self.sum_sq_rot / samples).sqrt(),
            final_position_error_m: (last_waypoint - final_tip).norm(),
            activations: self
                .set_based
                .iter()
                .map(|&(k, _, _)| (self.level_names[k].clone(), self.activations[k]))
                .collect(),
            active_time_s: self
                .set_based
                .iter()
                .map(|&(k, _, _)| (self.level_names[k].clone(), self.active_time[k]))
                .collect(),
            joints_reaching_limits: self
                .set_based
                .iter()
                .filter(|&&(k, _, _)| self.activations[k] > 0)
                .filter_map(|&(_, j, _)| j.map(|j| joint_names[j].clone()))
                .collect(),
            min_margin_to_physical_limit_rad: self.min_phys,
            min_margin_to_safety_threshold_rad: self.min_safety,
            min_manipulability: self.min_manip,
            manipulability_safety_threshold: self.manip_level.and_then(|k| {
                levels[k]
                    .thresholds()
                    .and_then(|t| t.lower())
                    .map(|s| s.safety)
            }),
            safety_violations: self.violations,
            safety_passes: self.passes,
            safety_tolerance: self
                .set_based
                .iter()
                .map(|&(_, _, tol)| tol)
                .fold(0.0, f64::max),
            forced_passes: self.forced_passes,
            braking_passes: self.braking_passes,
            forced_pass_tasks: self.forced_pass_tasks,
            min_distance_m: self
                .probes
                .iter()
                .zip(&self.min_distance)
                .map(|((k, _), d)| (self.level_names[*k].clone(), *d))
                .collect(),
            penetrations: self.penetrations,
            max_command_change_rad_s: self.max_change,
            envelope_ticks: self.envelope_ticks,
            saturated_ticks: self.saturated_ticks,
            step_errors: self.step_errors,
            non_finite: self.non_finite,
            events: self
                .events
                .iter()
                .map(|(t, e)| format!("{t:.3} {}", e.text(&self.level_names)))
                .collect(),
            duration_s: (self.samples.max(1) - 1) as f64 * dt,
            steps: self.samples,
        };
        let thresholds = self
            .set_based
            .iter()
            .filter_map(|&(k, joint, _)| {
                let th = levels[k].thresholds()?;
                let sides = [th.lower(), th.upper()];
                Some((
                    self.level_names[k].clone(),
                    LevelThresholds {
                        task: levels[k].task().type_name().to_string(),
                        joint: joint.map(|j| joint_names[j].clone()),
                        safety: sides.iter().flatten().map(|s| s.safety).collect(),
                        activation: sides.iter().flatten().map(|s| s.activation).collect(),
                    },
                ))
            })
            .collect();
        SimRecord {
            thresholds,
            header: self.header,
            data: self.rows,
            joints: joint_names,
            levels: self.level_names,
            events: self.events,
            summary,
            dt,
        }
    }
}

impl SimRecord {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.data.len() / self.header.len().max(1)
    }

    /// True if there is no sample.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Column `name` as a vector.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let c = self.header.iter().position(|h| h == name)?;
        Some(
            self.data
                .chunks_exact(self.header.len())
                .map(|r| r[c])
                .collect(),
        )
    }

    /// The samples as CSV text (NaN written as an empty field).
    pub fn to_csv(&self) -> String {
        use std::fmt::Write;
        let mut s = self.header.join(",");
        s.push('\n');
        for row in self.data.chunks_exact(self.header.len()) {
            for (i, v) in row.iter().enumerate() {
                if i > 0 {
                    s.push(',');
                }
                if v.is_finite() {
                    let _ = write!(s, "{v}");
                }
            }
            s.push('\n');
        }
        s
    }
}
