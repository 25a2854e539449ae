//! Offline closed-loop simulation: a hierarchy, a waypoint path and the kinematic [`Integrator`]
//! at the configuration's rate; every sample recorded, and the summary figures of the paper's
//! case studies (activations, joints reaching limits, tracking errors, manipulability).
//!
//! Pure: no files, no clock. `setik simulate` writes the CSV, JSON and plots.

use std::collections::BTreeMap;

use nalgebra::Isometry3;

use crate::config::waypoints::WaypointFile;
use crate::config::Config;
use crate::hierarchy::Role;
use crate::sim::{Integrator, IntegratorOptions};
use crate::task::{Target, Task};
use crate::trajectory::Trajectory;
use crate::{Error, Solver};

/// The Jaco² "Home" configuration (JACO2.md), the default start when a waypoint file for the
/// j2s7s300 gives no `initial_q`.
pub const JACO2_HOME: [f64; 7] = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88];

/// Options of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Simulated time [s]; default: the trajectory's end plus `settle_s`.
    pub duration_s: Option<f64>,
    /// Extra time after the last waypoint's hold when `duration_s` is not given [s].
    pub settle_s: f64,
    /// Actuator lag and feedback delay.
    pub integrator: IntegratorOptions,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            duration_s: None,
            settle_s: 1.0,
            integrator: IntegratorOptions::default(),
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
    /// `safety_tolerance`.
    pub safety_violations: usize,
    /// The tolerance used: the discretisation bound max_i(q̇_max,i)·dt for joints, and the
    /// same bound times the largest manipulability gradient seen for manipulability.
    pub safety_tolerance: f64,
    /// Samples at which an active safety task was past its safety threshold forced by an active
    /// one above it (the solver's [`crate::solver::ForcedPass`]).
    pub forced_passes: usize,
    /// "<task> by <task above>" → samples, for the forced passes.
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
    /// Samples where the solver refused the state (should be 0).
    pub step_errors: usize,
    /// Any NaN in q or q̇ (should be false).
    pub non_finite: bool,
    /// Simulated time [s].
    pub duration_s: f64,
    /// Control steps.
    pub steps: usize,
}

/// Which level the trajectory drives: the first equality level with a frame task.
fn operational_level(solver: &Solver) -> Option<usize> {
    solver
        .hierarchy()
        .levels
        .iter()
        .position(|l| matches!(l.role(), Role::Equality) && !l.task().is_scalar())
}

/// The start configuration: the file's `initial_q`, the Jaco² Home for a j2s7s300 chain, else
/// the mid-point of each joint's limits (0 for continuous joints).
pub fn initial_q(cfg: &Config, wp: &WaypointFile) -> Result<Vec<f64>, Error> {
    let n = cfg.model.dof();
    if let Some(q) = &wp.initial_q {
        if q.len() != n {
            return Err(Error::Invalid(format!(
                "initial_q has {} entries; the chain has {n} joints: {}",
                q.len(),
                cfg.model.joint_names().join(", ")
            )));
        }
        return Ok(q.clone());
    }
    Ok(default_configuration(&cfg.model))
}

/// The Jaco² Home for a j2s7s300 chain, else the mid-point of each joint's limits (0 for
/// continuous joints): where the simulation and the loopback start when told nothing.
pub fn default_configuration(model: &crate::Model) -> Vec<f64> {
    if model.dof() == 7
        && model
            .joints
            .iter()
            .all(|j| j.name.starts_with("j2s7s300_joint_"))
    {
        return JACO2_HOME.to_vec();
    }
    model
        .joints
        .iter()
        .map(|j| {
            if j.lower.is_finite() && j.upper.is_finite() {
                0.5 * (j.lower + j.upper)
            } else {
                0.0
            }
        })
        .collect()
}

/// Run a closed-loop simulation. `progress` is called with the fraction done (for a terminal bar).
///
/// # Errors
/// [`Error::Invalid`] if the waypoint frame is not the chain's base, `initial_q` does not fit,
/// the hierarchy has no frame task to follow the path, or the options are invalid.
pub fn simulate(
    cfg: &Config,
    wp: &WaypointFile,
    options: SimOptions,
    mut progress: impl FnMut(f64),
) -> Result<SimRecord, Error> {
    if wp.frame != cfg.model.base {
        return Err(Error::Invalid(format!(
            "waypoint frame {:?} is not the chain's base link {:?}: positions must be given in the base frame",
            wp.frame, cfg.model.base
        )));
    }
    let mut solver = cfg.solver()?;
    let Some(op) = operational_level(&solver) else {
        return Err(Error::Invalid(
            "the hierarchy has no equality position/orientation/pose level to follow the waypoints"
                .into(),
        ));
    };
    let dt = 1.0 / cfg.timing.rate_hz;
    let q0 = initial_q(cfg, wp)?;
    let mut arm = Integrator::new(
        &cfg.model,
        &cfg.params.velocity_limits,
        &q0,
        options.integrator,
    )
    .map_err(|m| Error::Invalid(format!("initial_q: {m}")))?;

    // Start the path at the initial tip pose (no jump).
    let mut data = cfg.model.data();
    crate::model::forward_kinematics(&cfg.model, &mut data, &q0);
    let mut traj = Trajectory::through(data.tip, wp.limits, &wp.waypoints);
    let duration = match options.duration_s {
        Some(d) if d.is_finite() && d > 0.0 => d,
        Some(d) => return Err(Error::Invalid(format!("duration {d} s: must be > 0"))),
        None => traj.end_time() + options.settle_s.max(0.0),
    };
    let steps = (duration / dt).ceil() as usize;

    let levels = &solver.hierarchy().levels;
    let nl = levels.len();
    let level_names: Vec<String> = levels.iter().map(|l| l.name().to_string()).collect();
    let joint_names = cfg.model.joint_names();
    let mut header = vec!["t".to_string()];
    header.extend(joint_names.iter().map(|j| format!("q.{j}")));
    header.extend(joint_names.iter().map(|j| format!("qdot.{j}")));
    for name in &level_names {
        header.push(format!("sigma.{name}"));
        header.push(format!("sigma_d.{name}"));
        header.push(format!("active.{name}"));
    }
    // Distance levels (set-based ones: a twin measures the same), probed at the actual q.
    let mut probes: Vec<(usize, crate::task::Distance)> = (0..nl)
        .filter(|&k| matches!(levels[k].role(), Role::SetBased(_)))
        .filter_map(|k| match levels[k].task() {
            Task::Distance(d) => Some((k, d.clone())),
            _ => None,
        })
        .collect();
    for (k, _) in &probes {
        header.push(format!("distance.{}", level_names[*k]));
    }
    let mut min_distance = vec![f64::INFINITY; probes.len()];
    let mut penetrations = 0usize;
    for h in [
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
    ] {
        header.push(h.to_string());
    }
    let stride = header.len();
    let mut rows = Vec::with_capacity(stride * (steps + 1));

    let set_based: Vec<usize> = (0..nl)
        .filter(|&k| matches!(levels[k].role(), Role::SetBased(_)))
        .collect();
    let mut activations = vec![0usize; nl];
    let mut active_time = vec![0.0f64; nl];
    let mut was_active = vec![false; nl];
    let (mut sum_sq, mut max_err, mut sum_sq_rot) = (0.0f64, 0.0f64, 0.0f64);
    let mut min_phys: Option<f64> = None;
    let mut min_safety: Option<f64> = None;
    let mut min_manip: Option<f64> = None;
    let mut violations = 0usize;
    let mut forced_passes = 0usize;
    let mut forced_pass_tasks: BTreeMap<String, usize> = BTreeMap::new();
    let mut step_errors = 0usize;
    let mut non_finite = false;
    let vmax = cfg
        .params
        .velocity_limits
        .iter()
        .cloned()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let joint_tolerance = vmax * dt + 1e-9;
    let manip_levels: Vec<usize> = (0..nl)
        .filter(|&k| matches!(levels[k].task(), Task::Manipulability(_)))
        .collect();
    let manip_threshold = set_based
        .iter()
        .find(|&&k| matches!(levels[k].task(), Task::Manipulability(_)))
        .and_then(|&k| {
            levels[k]
                .thresholds()
                .and_then(|t| t.lower())
                .map(|s| s.safety)
        });
    let mut max_manip_rate = 0.0f64;
    let mut prev_manip = f64::NAN;

    let mut out = solver.output();
    let mut last_report = 0.0;
    let yields: Vec<bool> = levels
        .iter()
        .map(|l| {
            matches!(l.role(), Role::SetBased(_)) && !matches!(l.task(), Task::JointPosition(_))
        })
        .collect();
    // The joint of each joint-limit level: while active it brakes on its own.
    let limit_joint: Vec<Option<usize>> = levels
        .iter()
        .map(|l| match (l.role(), l.task()) {
            (Role::SetBased(_), Task::JointPosition(t)) if t.joint() < 64 => Some(t.joint()),
            _ => None,
        })
        .collect();
    let mut prev_cmd = vec![0.0; cfg.model.dof()];
    let mut max_change = 0.0f64;
    for step in 0..=steps {
        let t = step as f64 * dt;
        let s = traj.sample(t);
        // A frame task takes its part of the pose and of the twist.
        solver.set_target(op, Target::Pose(s.pose), &s.twist)?;
        let q_meas = arm.measured().to_vec();
        let ok = solver.step(&q_meas, &mut out).is_ok();
        if !ok {
            step_errors += 1;
            out.qdot.fill(0.0);
        }
        // The node's acceleration limit, and where it yields (as `Controller::tick`).
        let safety_acts = (0..nl).any(|k| out.active[k] && yields[k]);
        max_change = max_change.max(match (&cfg.node.max_joint_acceleration, safety_acts) {
            (Some(a), false) if ok => {
                let braking = (0..nl)
                    .filter(|&k| out.active[k])
                    .filter_map(|k| limit_joint[k])
                    .fold(0u64, |m, j| m | 1 << j);
                crate::servo::limit_acceleration(&mut out.qdot, &prev_cmd, a, dt, braking)
            }
            _ => crate::servo::largest_change(&out.qdot, &prev_cmd),
        });
        prev_cmd.copy_from_slice(&out.qdot);
        if let Some(f) = out.forced {
            forced_passes += 1;
            let names = &solver.hierarchy().levels;
            *forced_pass_tasks
                .entry(format!(
                    "{} by {}",
                    names[f.level].name(),
                    names[f.by].name()
                ))
                .or_default() += 1;
        }
        // Record the state the command was computed for, then move the arm.
        let q_act = arm.q();
        crate::model::forward_kinematics(&cfg.model, &mut data, q_act);
        let tip: Isometry3<f64> = data.tip;
        let err = (s.pose.translation.vector - tip.translation.vector).norm();
        let rot_err = s.pose.rotation.angle_to(&tip.rotation);
        sum_sq += err * err;
        sum_sq_rot += rot_err * rot_err;
        max_err = max_err.max(err);

        rows.push(t);
        rows.extend_from_slice(q_act);
        rows.extend_from_slice(arm.qdot());
        let levels = &solver.hierarchy().levels;
        for k in 0..nl {
            let l = &levels[k];
            let sigma = out.value[k];
            let sigma_d = match (&l.role(), l.target()) {
                (Role::SetBased(th), _) => {
                    if out.active[k] {
                        th.desired(th.band(sigma)).unwrap_or(f64::NAN)
                    } else {
                        f64::NAN
                    }
                }
                (_, Some(Target::Scalar(v))) => v,
                _ => 0.0,
            };
            rows.push(sigma);
            rows.push(sigma_d);
            rows.push(if out.active[k] { 1.0 } else { 0.0 });
            if let Role::SetBased(th) = &l.role() {
                if out.active[k] && !was_active[k] {
                    activations[k] += 1;
                }
                if out.active[k] {
                    active_time[k] += dt;
                }
                was_active[k] = out.active[k];
                let actual_sigma = match l.task() {
                    Task::JointPosition(t) => q_act[t.joint()],
                    _ => sigma,
                };
                if let Task::JointPosition(_) = l.task() {
                    let phys = th.margin_to_physical(actual_sigma);
                    if phys.is_finite() {
                        min_phys = Some(min_phys.map_or(phys, |m| m.min(phys)));
                    }
                    let safe = th.margin_to_safety(actual_sigma);
                    min_safety = Some(min_safety.map_or(safe, |m| m.min(safe)));
                    if safe < -joint_tolerance {
                        violations += 1;
                    }
                }
            }
        }
        let mut penetrating = false;
        for ((_, probe), min) in probes.iter_mut().zip(&mut min_distance) {
            let d = probe
                .exact_min(&data, &[])
                .map_or(f64::INFINITY, |c| c.distance);
            *min = min.min(d);
            penetrating |= d < -PENETRATION_TOLERANCE_M;
            rows.push(d);
        }
        penetrations += usize::from(penetrating);
        let manip = manip_levels.first().map_or(f64::NAN, |&k| out.value[k]);
        if manip.is_finite() {
            min_manip = Some(min_manip.map_or(manip, |m| m.min(manip)));
            if prev_manip.is_finite() {
                max_manip_rate = max_manip_rate.max((manip - prev_manip).abs());
            }
            prev_manip = manip;
        }
        rows.push(out.mode as f64);
        rows.push(out.in_band_count as f64);
        rows.push(out.modes_tried as f64);
        rows.push(out.scale);
        rows.push(manip);
        rows.push(err);
        rows.push(rot_err);
        for pose in [&s.pose, &tip] {
            let p = pose.translation.vector;
            let r = pose.rotation;
            rows.extend_from_slice(&[p.x, p.y, p.z, r.i, r.j, r.k, r.w]);
        }
        if !out.qdot.iter().all(|v| v.is_finite()) || !q_act.iter().all(|v| v.is_finite()) {
            non_finite = true;
        }
        arm.step(&out.qdot, dt);
        let frac = step as f64 / steps.max(1) as f64;
        if frac - last_report >= 0.01 {
            progress(frac);
            last_report = frac;
        }
    }
    progress(1.0);

    // Manipulability: the per-step change bounds how far one step can overshoot.
    let manip_tolerance = max_manip_rate + 1e-9;
    if let (Some(th), Some(k)) = (manip_threshold, manip_levels.first()) {
        let col = header
            .iter()
            .position(|h| *h == format!("sigma.{}", level_names[*k]))
            .unwrap_or(0);
        violations += rows
            .chunks_exact(stride)
            .filter(|r| r[col] < th - manip_tolerance)
            .count();
    }

    let samples = (steps + 1) as f64;
    let final_tip = {
        crate::model::forward_kinematics(&cfg.model, &mut data, arm.q());
        data.tip.translation.vector
    };
    let levels = &solver.hierarchy().levels;
    let summary = Summary {
        rms_tracking_error_m: (sum_sq / samples).sqrt(),
        max_tracking_error_m: max_err,
        rms_orientation_error_rad: (sum_sq_rot / samples).sqrt(),
        final_position_error_m: (traj.final_pose().translation.vector - final_tip).norm(),
        activations: set_based
            .iter()
            .map(|&k| (level_names[k].clone(), activations[k]))
            .collect(),
        active_time_s: set_based
            .iter()
            .map(|&k| (level_names[k].clone(), active_time[k]))
            .collect(),
        joints_reaching_limits: set_based
            .iter()
            .filter(|&&k| activations[k] > 0)
            .filter_map(|&k| match levels[k].task() {
                Task::JointPosition(t) => Some(joint_names[t.joint()].clone()),
                _ => None,
            })
            .collect(),
        min_margin_to_physical_limit_rad: min_phys,
        min_margin_to_safety_threshold_rad: min_safety,
        min_manipulability: min_manip,
        manipulability_safety_threshold: manip_threshold,
        safety_violations: violations,
        safety_tolerance: joint_tolerance,
        forced_passes,
        forced_pass_tasks,
        min_distance_m: probes
            .iter()
            .zip(&min_distance)
            .map(|((k, _), d)| (level_names[*k].clone(), *d))
            .collect(),
        penetrations,
        max_command_change_rad_s: max_change,
        step_errors,
        non_finite,
        duration_s: steps as f64 * dt,
        steps: steps + 1,
    };
    let thresholds = set_based
        .iter()
        .filter_map(|&k| {
            let th = levels[k].thresholds()?;
            let sides = [th.lower(), th.upper()];
            Some((
                level_names[k].clone(),
                LevelThresholds {
                    task: levels[k].task().type_name().to_string(),
                    joint: match levels[k].task() {
                        Task::JointPosition(t) => Some(joint_names[t.joint()].clone()),
                        _ => None,
                    },
                    safety: sides.iter().flatten().map(|s| s.safety).collect(),
                    activation: sides.iter().flatten().map(|s| s.activation).collect(),
                },
            ))
        })
        .collect();
    Ok(SimRecord {
        thresholds,
        header,
        data: rows,
        joints: joint_names,
        levels: level_names,
        summary,
        dt,
    })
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
