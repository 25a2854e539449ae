//! The configuration's sections → a validated model, solver parameters, node settings and
//! hierarchy. Each hierarchy entry is built by its kind (`tasks/`); this module runs them in
//! order, gives them their damping and appends the twins.
//!
//! Every error carries the YAML path (`hierarchy[2].joints.j2s7s300_joint_9`), the line and
//! column of the entry, the offending value and what is allowed.

use std::collections::BTreeMap;

use super::fields::{built, err, nonneg, positive, R};
use super::schema::{RawConfig, RawSolver};
use super::tasks::{Build, Twin};
use crate::hierarchy::{Hierarchy, Level, Role};
use crate::model::Model;
use crate::solver::{modes::MAX_IN_BAND_LIMIT, Composition, Damping, SolverParams};

/// Validated node-level settings that the solver itself does not use.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Joint-state watchdog [ms].
    pub state_timeout_ms: f64,
}

/// Apply robot overrides (velocity and position limits) to the model.
pub(crate) fn apply_robot_overrides(
    model: &mut Model,
    velocity_limits: &BTreeMap<String, f64>,
    position_limits: &BTreeMap<String, [f64; 2]>,
) -> R<()> {
    for (name, v) in velocity_limits {
        let path = format!("robot.velocity_limits.{name}");
        let j = model.joint_index(name).map_err(|m| err(&path, m))?;
        if !(v.is_finite() && *v > 0.0) {
            return Err(err(
                &path,
                format!("velocity limit {v}: must be a finite number > 0 [rad/s or m/s]"),
            ));
        }
        model.joints[j].velocity_limit = *v;
    }
    for (name, [lo, hi]) in position_limits {
        let path = format!("robot.position_limits.{name}");
        let j = model.joint_index(name).map_err(|m| err(&path, m))?;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(err(
                &path,
                format!("[{lo}, {hi}]: need two finite numbers, lower < upper"),
            ));
        }
        model.joints[j].lower = *lo;
        model.joints[j].upper = *hi;
    }
    Ok(())
}

/// The Jaco² "Home" configuration (JACO2.md): the default `robot.home` of a j2s7s300 chain.
pub const JACO2_HOME: [f64; 7] = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88];

/// The home of a chain whose configuration names none: the Jaco² Home for a j2s7s300 chain
/// (which the embedded default also states as `robot.home`), else the middle of each joint's
/// limits (0 for a continuous joint). `setik init` writes a home of the arm's own.
fn default_home(model: &Model) -> Vec<f64> {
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

/// `robot.home`: one finite value per joint, within the joint's (physical) limits; without the
/// key, [`default_home`].
pub(crate) fn home(model: &Model, home: Option<&[f64]>) -> R<Vec<f64>> {
    let Some(q) = home else {
        return Ok(default_home(model));
    };
    if q.len() != model.dof() {
        return Err(err(
            "robot.home",
            format!(
                "{} values; the chain has {} joints, one value each in chain order: {}",
                q.len(),
                model.dof(),
                model.joint_names().join(", ")
            ),
        ));
    }
    for (j, (v, joint)) in q.iter().zip(&model.joints).enumerate() {
        if !(v.is_finite() && (joint.lower..=joint.upper).contains(v)) {
            return Err(err(
                format!("robot.home[{j}]"),
                format!(
                    "{v} for joint {}: must be a finite number within its limits [{}, {}]",
                    joint.name, joint.lower, joint.upper
                ),
            ));
        }
    }
    Ok(q.to_vec())
}

pub(crate) fn solver_params(model: &Model, s: &RawSolver) -> R<(SolverParams, Timing)> {
    if !(s.rate_hz.is_finite() && s.rate_hz > 0.0 && s.rate_hz <= 10_000.0) {
        return Err(err(
            "solver.rate_hz",
            format!("{}: must be in (0, 10000] Hz", s.rate_hz),
        ));
    }
    let composition = match s.composition.as_str() {
        "nsb" => Composition::Nsb,
        "recursive" => Composition::Recursive,
        other => {
            return Err(err(
                "solver.composition",
                format!(
                    "{other:?}: allowed values are \"nsb\" (the paper's eq. 8) and \"recursive\""
                ),
            ))
        }
    };
    for (key, v) in [
        ("solver.damping", s.damping),
        (
            "solver.singular_value_threshold",
            s.singular_value_threshold,
        ),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(err(key, format!("{v}: must be a finite number ≥ 0")));
        }
    }
    if s.max_in_band > MAX_IN_BAND_LIMIT {
        return Err(err(
            "solver.max_in_band",
            format!(
                "{}: must be 0..={MAX_IN_BAND_LIMIT} (the search tries up to 2^max_in_band modes per step)",
                s.max_in_band
            ),
        ));
    }
    if !(s.state_timeout_ms.is_finite() && s.state_timeout_ms > 0.0) {
        return Err(err(
            "solver.state_timeout_ms",
            format!("{}: must be a finite number > 0 [ms]", s.state_timeout_ms),
        ));
    }
    Ok((
        SolverParams {
            composition,
            compensate_under_safety: s.compensate_under_safety,
            damping: Damping {
                max: s.damping,
                threshold: s.singular_value_threshold,
            },
            max_in_band: s.max_in_band,
            velocity_limits: model.joints.iter().map(|j| j.velocity_limit).collect(),
        },
        Timing {
            rate_hz: s.rate_hz,
            state_timeout_ms: s.state_timeout_ms,
        },
    ))
}

/// The `node:` section.
pub(crate) fn node(n: &super::schema::RawNode, model: &Model) -> R<super::NodeConfig> {
    use super::OutputAdapter as O;
    let output =
        super::OutputAdapter::from_name(n.output.as_deref().unwrap_or("float64_multi_array"))
            .map_err(|m| err("node.output", m))?;
    let command_joints = match &n.command_joints {
        None => (0..model.dof()).collect(),
        Some(names) => {
            let mut v = Vec::new();
            for (i, name) in names.iter().enumerate() {
                v.push(
                    model
                        .joint_index(name)
                        .map_err(|m| err(format!("node.command_joints[{i}]"), m))?,
                );
            }
            v
        }
    };
    if output == O::KinovaJointVelocity && command_joints.len() != 7 {
        return Err(err(
            "node.command_joints",
            format!(
                "kinova_joint_velocity carries exactly 7 joints; {} given",
                command_joints.len()
            ),
        ));
    }
    let pos = |v: Option<f64>, d: f64, k: &str| positive(v, d, &format!("node.{k}"));
    let linear_speed = pos(n.max_linear_speed, 0.05, "max_linear_speed")?;
    let angular_speed = pos(n.max_angular_speed, 0.3, "max_angular_speed")?;
    let topic = |t: &Option<String>, d: &str, k: &str| -> R<String> {
        let t = t.clone().unwrap_or_else(|| d.to_string());
        if t.is_empty()
            || t.contains("//")
            || t.ends_with('/')
            || t.chars()
                .any(|c| !(c.is_ascii_alphanumeric() || "_/~".contains(c)))
        {
            return Err(err(
                format!("node.{k}"),
                format!("{t:?} is not a valid ROS topic name"),
            ));
        }
        Ok(t)
    };
    let thread_priority = match n.thread_priority.unwrap_or(0) {
        p @ 0..=99 => p as u8,
        p => {
            return Err(err(
                "node.thread_priority",
                format!("{p}: must be 0 (normal scheduling) or a SCHED_FIFO priority 1–99"),
            ))
        }
    };
    let mut cpu_affinity: Vec<usize> = Vec::new();
    for &c in n.cpu_affinity.iter().flatten() {
        match usize::try_from(c) {
            Ok(c) if !cpu_affinity.contains(&c) => cpu_affinity.push(c),
            Ok(_) => return Err(err("node.cpu_affinity", format!("CPU {c} is listed twice"))),
            Err(_) => {
                return Err(err(
                    "node.cpu_affinity",
                    format!("{c}: a CPU number is ≥ 0"),
                ))
            }
        }
    }
    Ok(super::NodeConfig {
        name: "ik_controller".to_string(),
        namespace: String::new(),
        remaps: Default::default(),
        joint_states_topic: topic(&n.joint_states_topic, "joint_states", "joint_states_topic")?,
        output,
        command_topic: topic(&n.command_topic, output.default_topic(), "command_topic")?,
        command_joints,
        extra_zero_entries: n.extra_zero_entries.unwrap_or(0),
        predict_state: n.predict_state.unwrap_or(true),
        use_sim_time: n.use_sim_time.unwrap_or(false),
        limits: crate::trajectory::Limits {
            linear_speed,
            angular_speed,
            linear_acceleration: pos(
                n.max_linear_acceleration,
                2.0 * linear_speed,
                "max_linear_acceleration",
            )?,
            angular_acceleration: pos(
                n.max_angular_acceleration,
                2.0 * angular_speed,
                "max_angular_acceleration",
            )?,
        },
        goal: goal_options(n)?,
        status_rate_hz: pos(n.status_rate_hz, 10.0, "status_rate_hz")?,
        loopback_rate_hz: pos(n.loopback_rate_hz, 100.0, "loopback_rate_hz")?,
        switch_blend_s: nonneg(n.switch_blend_s, 0.5, "node.switch_blend_s")?,
        incoming_command_timeout_s: pos(
            n.incoming_command_timeout,
            0.1,
            "incoming_command_timeout",
        )?,
        idle_null_space: super::IdleNullSpace::from_name(
            n.idle_null_space.as_deref().unwrap_or("hold"),
            pos(
                n.idle_null_space_speed,
                super::IdleNullSpace::DEFAULT_SPEED,
                "idle_null_space_speed",
            )?,
        )
        .map_err(|m| err("node.idle_null_space", m))?,
        // `[]`: none, as the parameter takes it.
        max_joint_acceleration: match &n.max_joint_acceleration {
            None => None,
            Some(a) if a.is_empty() => None,
            Some(a) => Some(joint_accelerations(a, model)?),
        },
        log_level: "info".to_string(),
        thread_priority,
        cpu_affinity,
        lock_memory: n.lock_memory.unwrap_or(false),
        hierarchy_dirs: listed_dirs(n),
        parameter_lock: parameter_lock(n)?,
        wire: wire_limits(n)?,
    })
}

/// `node.max_*`: each a count ≥ 1 within a ceiling that keeps what it sizes sane.
fn wire_limits(n: &super::schema::RawNode) -> R<super::WireLimits> {
    let d = super::WireLimits::default();
    let count = |v: Option<i64>, default: usize, key: &str, most: usize| -> R<usize> {
        match v {
            None => Ok(default),
            Some(v) if v >= 1 && (v as u64) <= most as u64 => Ok(v as usize),
            Some(v) => Err(err(
                format!("node.{key}"),
                format!("{v}: must be an integer in [1, {most}]"),
            )),
        }
    };
    Ok(super::WireLimits {
        // The controller's queue is allocated at start at this size (≈ 0.3 KB a pose).
        path_poses: count(n.max_path_poses, d.path_poses, "max_path_poses", 1_000_000)?,
        joint_names: count(n.max_joint_names, d.joint_names, "max_joint_names", 4096)?,
        markers: count(n.max_markers, d.markers, "max_markers", 1_000_000)?,
        marker_points: count(
            n.max_marker_points,
            d.marker_points,
            "max_marker_points",
            1 << 24,
        )?,
        tf_transforms: count(
            n.max_tf_transforms,
            d.tf_transforms,
            "max_tf_transforms",
            1_000_000,
        )?,
        string_bytes: count(
            n.max_string_bytes,
            d.string_bytes,
            "max_string_bytes",
            1 << 20,
        )?,
        urdf_bytes: count(n.max_urdf_bytes, d.urdf_bytes, "max_urdf_bytes", 1 << 30)?,
        tf_frames: count(n.max_tf_frames, d.tf_frames, "max_tf_frames", 1_000_000)?,
        tf_stamps: count(n.max_tf_stamps, d.tf_stamps, "max_tf_stamps", 1_000_000)?,
    })
}

/// The arrival rule's options (`node.goal_*`, `node.on_goal_failure`).
fn goal_options(n: &super::schema::RawNode) -> R<crate::trajectory::GoalOptions> {
    let pos = |v: Option<f64>, d: f64, k: &str| positive(v, d, &format!("node.{k}"));
    let d = crate::trajectory::GoalOptions::default();
    Ok(crate::trajectory::GoalOptions {
        position_tolerance: pos(
            n.goal_position_tolerance,
            d.position_tolerance,
            "goal_position_tolerance",
        )?,
        orientation_tolerance: pos(
            n.goal_orientation_tolerance,
            d.orientation_tolerance,
            "goal_orientation_tolerance",
        )?,
        stall_s: pos(n.goal_stall_s, d.stall_s, "goal_stall_s")?,
        time_tolerance: nonneg(
            n.goal_time_tolerance,
            d.time_tolerance,
            "node.goal_time_tolerance",
        )?,
        on_failure: match &n.on_goal_failure {
            None => d.on_failure,
            Some(s) => crate::trajectory::OnGoalFailure::from_name(s)
                .map_err(|m| err("node.on_goal_failure", m))?,
        },
    })
}

/// `node.parameters` and `node.writable_parameters`.
fn parameter_lock(n: &super::schema::RawNode) -> R<super::ParameterLock> {
    let read_only = match n.parameters.as_deref() {
        None | Some("read_write") => false,
        Some("read_only") => true,
        Some(other) => {
            return Err(err(
                "node.parameters",
                format!("is {other:?}; allowed: read_write, read_only"),
            ))
        }
    };
    let writable = n.writable_parameters.clone().unwrap_or_default();
    if !read_only && !writable.is_empty() {
        return Err(err(
            "node.writable_parameters",
            "lists exceptions to node.parameters: read_only, which is not set",
        ));
    }
    Ok(super::ParameterLock {
        read_only,
        writable,
    })
}

/// `node.hierarchy_dirs` as written; the loader, which knows where the file is, makes them
/// absolute and puts the configuration's own directories first ([`super::allowed`]).
fn listed_dirs(n: &super::schema::RawNode) -> Vec<std::path::PathBuf> {
    let dirs = n.hierarchy_dirs.iter().flatten();
    dirs.map(std::path::PathBuf::from).collect()
}

/// `node.max_joint_acceleration`: one finite value > 0 per joint of the chain, or one for all.
pub(crate) fn joint_accelerations(a: &[f64], model: &Model) -> R<Vec<f64>> {
    let path = "node.max_joint_acceleration";
    let a = if a.len() == 1 {
        vec![a[0]; model.dof()]
    } else {
        a.to_vec()
    };
    if a.len() != model.dof() {
        return Err(err(
            path,
            format!(
                "{} values for {} joints ({}): give one per joint, in chain order",
                a.len(),
                model.dof(),
                model.joint_names().join(", ")
            ),
        ));
    }
    for (v, j) in a.iter().zip(&model.joints) {
        if !(v.is_finite() && *v > 0.0) {
            return Err(err(
                path,
                format!("{}: {v}; must be a finite number > 0", j.name),
            ));
        }
    }
    Ok(a)
}

/// The YAML hierarchy → levels, each entry built by its kind (joint limits expanded), and the
/// twins appended.
pub(crate) fn hierarchy(
    raw: &RawConfig,
    model: &Model,
    collision: &super::collision::Collision,
    rate_hz: f64,
) -> R<Hierarchy> {
    let mut levels: Vec<Level> = Vec::new();
    let mut twins: Vec<Twin> = Vec::new();
    if raw.hierarchy.is_empty() {
        return Err(err("hierarchy", "is empty: at least one level is required"));
    }
    let solver_damping = Damping {
        max: raw.solver.damping,
        threshold: raw.solver.singular_value_threshold,
    };
    for (i, spanned) in raw.hierarchy.iter().enumerate() {
        let path = format!("hierarchy[{i}]");
        let (line, column) = (spanned.referenced.line(), spanned.referenced.column());
        let entry = spanned.value.entry();
        let before = levels.len();
        entry
            .build(&mut Build {
                path: &path,
                model,
                collision,
                rate_hz,
                levels: &mut levels,
                twins: &mut twins,
            })
            .map_err(|e| e.at_line(line, column))?;
        debug_assert!(
            levels.len() > before,
            "a {} entry built no level",
            entry.task()
        );
        if let Some(d) = level_damping(entry.damping(), &path, solver_damping)
            .map_err(|e| e.at_line(line, column))?
        {
            let own: Vec<Level> = levels.drain(before..).collect();
            for lv in own {
                levels.push(built(lv.with_damping(d), &path).map_err(|e| e.at_line(line, column))?);
            }
        }
    }
    // §III / Fig. 2: the twins go to the low-priority end, in the order of their safety tasks.
    for t in twins {
        let twin = Level::new(
            t.name,
            t.task,
            Role::Optimization {
                twin_of: Some(t.twin_of),
            },
            t.gain,
        )
        .and_then(|l| l.with_target(t.desired));
        levels.push(built(twin, &t.path)?);
    }
    Ok(Hierarchy { levels })
}

/// An entry's own damping: `damping` (λ_max) and/or `singular_value_threshold` (ε), the other
/// taken from `solver`.
fn level_damping(
    (max, threshold): (Option<f64>, Option<f64>),
    path: &str,
    solver: Damping,
) -> R<Option<Damping>> {
    if max.is_none() && threshold.is_none() {
        return Ok(None);
    }
    let max = nonneg(max, solver.max, &format!("{path}.damping"))?;
    let threshold = nonneg(
        threshold,
        solver.threshold,
        &format!("{path}.singular_value_threshold"),
    )?;
    Ok(Some(Damping { max, threshold }))
}
