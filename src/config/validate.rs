//! Raw YAML structs + the model → a validated hierarchy and solver parameters.
//!
//! Every error carries the YAML path (`hierarchy[2].joints.j2s7s300_joint_9`), the line and
//! column of the entry, the offending value and what is allowed.

use std::collections::{BTreeMap, HashSet};

use super::schema::{RawConfig, RawGain, RawJointLimit, RawLevel, RawSolver};
use crate::hierarchy::{Hierarchy, Level, LevelError, Role, MAX_ROWS};
use crate::model::{forward_kinematics, JointKind, Model};
use crate::set_based::{Side, Thresholds};
use crate::solver::{modes::MAX_IN_BAND_LIMIT, Composition, Damping, SolverParams};
use crate::task::{manipulability, Gradient, ManipulabilityRows, Target, Task};
use crate::ConfigError;

/// Validated node-level settings that the solver itself does not use.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Joint-state watchdog [ms].
    pub state_timeout_ms: f64,
}

pub(crate) type R<T> = Result<T, ConfigError>;

pub(crate) fn err(path: impl Into<String>, msg: impl Into<String>) -> ConfigError {
    ConfigError::at(path, msg)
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
        goal: {
            let d = crate::trajectory::GoalOptions::default();
            crate::trajectory::GoalOptions {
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
            }
        },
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
    })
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

/// The YAML hierarchy → levels, with joint limits expanded and twins appended.
pub(crate) fn hierarchy(
    raw: &RawConfig,
    model: &Model,
    collision: &super::collision::Collision,
    rate_hz: f64,
) -> R<Hierarchy> {
    let mut levels: Vec<Level> = Vec::new();
    let mut twins: Vec<Twin> = Vec::new();
    let mut names = HashSet::new();
    if raw.hierarchy.is_empty() {
        return Err(err("hierarchy", "is empty: at least one level is required"));
    }
    for (i, spanned) in raw.hierarchy.iter().enumerate() {
        let path = format!("hierarchy[{i}]");
        let (line, column) = (spanned.referenced.line(), spanned.referenced.column());
        let l = &spanned.value;
        if !names.insert(l.name.clone()) {
            return Err(err(
                format!("{path}.name"),
                format!("{:?} is used twice: level names must be unique", l.name),
            )
            .at_line(line, column));
        }
        let before = levels.len();
        level(l, &path, model, collision, rate_hz, &mut levels, &mut twins)
            .map_err(|e| e.at_line(line, column))?;
        debug_assert!(levels.len() > before);
        if let Some(d) = level_damping(l, &path, raw).map_err(|e| e.at_line(line, column))? {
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

/// A level the checks above let through; should `Level::new` still refuse it, its reason, at
/// the entry.
pub(crate) fn built(level: Result<Level, LevelError>, path: &str) -> R<Level> {
    level.map_err(|e| err(path, e.to_string()))
}

/// An entry's own damping: `damping` (λ_max) and/or `singular_value_threshold` (ε), the other
/// taken from `solver`.
fn level_damping(l: &RawLevel, path: &str, raw: &RawConfig) -> R<Option<Damping>> {
    if l.damping.is_none() && l.singular_value_threshold.is_none() {
        return Ok(None);
    }
    let max = nonneg(l.damping, raw.solver.damping, &format!("{path}.damping"))?;
    let threshold = nonneg(
        l.singular_value_threshold,
        raw.solver.singular_value_threshold,
        &format!("{path}.singular_value_threshold"),
    )?;
    Ok(Some(Damping { max, threshold }))
}

/// An optimization twin, appended after every YAML level.
pub(crate) struct Twin {
    /// The YAML entry it comes from.
    pub(crate) path: String,
    pub(crate) name: String,
    pub(crate) task: Task,
    pub(crate) desired: Target,
    pub(crate) gain: f64,
    /// The (first) set-based level it serves.
    pub(crate) twin_of: usize,
}

pub(crate) fn gains(
    g: &Option<RawGain>,
    m: usize,
    default: f64,
    path: &str,
    rate_hz: f64,
) -> R<[f64; MAX_ROWS]> {
    let mut out = [default; MAX_ROWS];
    match g {
        None => {}
        Some(RawGain::Uniform(v)) => out = [*v; MAX_ROWS],
        Some(RawGain::Rows(v)) => {
            if v.len() != m {
                return Err(err(
                    format!("{path}.gain"),
                    format!(
                        "has {} entries; this task has {m} rows (give {m} numbers or one)",
                        v.len()
                    ),
                ));
            }
            out[..m].copy_from_slice(v);
        }
    }
    for v in &out[..m] {
        check_gain(*v, &format!("{path}.gain"), rate_hz)?;
    }
    Ok(out)
}

fn check_gain(v: f64, path: &str, rate_hz: f64) -> R<()> {
    // The discrete CLIK σ̃_{k+1} = (1 − K·dt) σ̃_k overshoots for K·dt > 1.
    if !(v.is_finite() && v >= 0.0 && v <= rate_hz) {
        return Err(err(
            path,
            format!(
                "gain {v}: must be in [0, rate_hz = {rate_hz}] 1/s (K·dt > 1 makes the discrete loop overshoot)"
            ),
        ));
    }
    Ok(())
}

/// Refuse keys that do not apply to this task/role.
pub(crate) fn forbid(path: &str, what: &str, keys: &[(&str, bool)]) -> R<()> {
    for (k, present) in keys {
        if *present {
            return Err(err(
                format!("{path}.{k}"),
                format!("does not apply to {what}"),
            ));
        }
    }
    Ok(())
}

fn set_based_keys(l: &RawLevel) -> [(&'static str, bool); 6] {
    [
        ("physical_min", l.physical_min.is_some()),
        ("physical_max", l.physical_max.is_some()),
        ("safety_min", l.safety_min.is_some()),
        ("safety_max", l.safety_max.is_some()),
        ("activation_min", l.activation_min.is_some()),
        ("activation_max", l.activation_max.is_some()),
    ]
}

fn twin_keys(l: &RawLevel) -> [(&'static str, bool); 3] {
    [
        ("twin", l.twin),
        ("twin_gain", l.twin_gain.is_some()),
        ("twin_desired", l.twin_desired.is_some()),
    ]
}

fn level(
    l: &RawLevel,
    path: &str,
    model: &Model,
    collision: &super::collision::Collision,
    rate_hz: f64,
    levels: &mut Vec<Level>,
    twins: &mut Vec<Twin>,
) -> R<()> {
    const TASKS: &str = "position, orientation, pose, joint_position, joint_limits, manipulability, plane, obstacle_distance, self_collision";
    if matches!(
        l.task.as_str(),
        "plane" | "obstacle_distance" | "self_collision"
    ) {
        return super::collision::level(l, path, model, collision, rate_hz, levels, twins);
    }
    forbid(
        path,
        &format!("a {} task", l.task),
        &super::collision::distance_keys(l),
    )?;
    let role = l.role.as_str();
    if !matches!(role, "equality" | "set_based" | "optimization") {
        return Err(err(
            format!("{path}.role"),
            format!("{role:?}: allowed roles are equality, set_based, optimization"),
        ));
    }
    let jl_keys = [
        ("joints", l.joints.is_some()),
        ("safety_margin_rad", l.safety_margin_rad.is_some()),
    ];
    let manip_keys = [
        ("jacobian", l.jacobian.is_some()),
        ("gradient", l.gradient.is_some()),
        ("finite_difference_step", l.finite_difference_step.is_some()),
    ];
    let what = format!("a {} task", l.task);
    match l.task.as_str() {
        "position" | "orientation" | "pose" => {
            let task = match l.task.as_str() {
                "position" => Task::position(),
                "orientation" => Task::orientation(),
                _ => Task::pose(),
            };
            if role != "equality" {
                return Err(err(
                    format!("{path}.role"),
                    format!(
                        "{role:?}: a {} task ({} rows) can only be an equality task; set-based and \
                         optimization roles need a 1-row task (joint_position, joint_limits, manipulability)",
                        l.task,
                        task.dim()
                    ),
                ));
            }
            forbid(path, &what, &jl_keys)?;
            forbid(path, &what, &manip_keys)?;
            forbid(path, &what, &set_based_keys(l))?;
            forbid(path, &what, &twin_keys(l))?;
            forbid(
                path,
                &what,
                &[
                    ("release_rate", l.release_rate.is_some()),
                    ("joint", l.joint.is_some()),
                    ("desired", l.desired.is_some()),
                    ("activation_margin_rad", l.activation_margin_rad.is_some()),
                ],
            )?;
            let k = gains(&l.gain, task.dim(), 1.0, path, rate_hz)?;
            let dim = task.dim();
            let level = Level::new(&l.name, task, Role::Equality, 1.0)
                .and_then(|level| level.with_gains(&k[..dim]));
            levels.push(built(level, path)?);
        }
        "joint_limits" => {
            if role != "set_based" {
                return Err(err(
                    format!("{path}.role"),
                    format!("{role:?}: joint_limits is always set_based (use joint_position for an equality or optimization task on a joint)"),
                ));
            }
            forbid(path, &what, &manip_keys)?;
            forbid(path, &what, &set_based_keys(l))?;
            forbid(
                path,
                &what,
                &[
                    ("joint", l.joint.is_some()),
                    ("desired", l.desired.is_some()),
                    ("twin_desired", l.twin_desired.is_some()),
                ],
            )?;
            let gain = gains(&l.gain, 1, 1.0, path, rate_hz)?[0];
            let safety_margin = nonneg(
                l.safety_margin_rad,
                0.05,
                &format!("{path}.safety_margin_rad"),
            )?;
            let eps = positive(
                l.activation_margin_rad,
                0.1,
                &format!("{path}.activation_margin_rad"),
            )?;
            let twin_gain = twin_gain(l, path, rate_hz)?;
            // Which joints: the listed ones, else every joint with finite limits; chain order.
            let mut chosen: Vec<(usize, RawJointLimit)> = Vec::new();
            match &l.joints {
                Some(map) => {
                    if map.is_empty() {
                        return Err(err(
                            format!("{path}.joints"),
                            "is empty: list at least one joint",
                        ));
                    }
                    for (name, spec) in map {
                        let j = model
                            .joint_index(name)
                            .map_err(|m| err(format!("{path}.joints.{name}"), m))?;
                        chosen.push((j, spec.clone()));
                    }
                    chosen.sort_by_key(|(j, _)| *j);
                }
                None => {
                    for (j, joint) in model.joints.iter().enumerate() {
                        if joint.lower.is_finite() && joint.upper.is_finite() {
                            chosen.push((j, RawJointLimit::default()));
                        }
                    }
                    if chosen.is_empty() {
                        return Err(err(
                            format!("{path}.joints"),
                            "no joint of the chain has finite position limits: list joints with explicit `safety: [lower, upper]`",
                        ));
                    }
                }
            }
            // The twin of a joint_limits entry is one level, the paper's "joint optimization"
            // (§IV-A: hierarchy item 3): one row per joint, each driven to the mid-point of its
            // safety thresholds, sharing the null space in the least-squares sense instead of
            // ranking the joints against each other. More than MAX_ROWS joints: several levels.
            let mut group: Vec<(usize, f64, usize)> = Vec::new();
            for (j, spec) in chosen {
                let joint = &model.joints[j];
                let jpath = format!("{path}.joints.{}", joint.name);
                let (plo, phi) = (joint.lower, joint.upper);
                let (slo, shi) = match spec.safety {
                    Some([a, b]) => (a, b),
                    None => {
                        if !(plo.is_finite() && phi.is_finite()) {
                            return Err(err(
                                format!("{jpath}.safety"),
                                format!(
                                    "joint {} is {} (no position limits): give its safety thresholds explicitly, `safety: [lower, upper]` [rad]",
                                    joint.name,
                                    if joint.kind == JointKind::Continuous { "continuous" } else { "unlimited" }
                                ),
                            ));
                        }
                        (plo + safety_margin, phi - safety_margin)
                    }
                };
                let e = positive(
                    spec.activation_margin_rad.or(Some(eps)),
                    eps,
                    &format!("{jpath}.activation_margin_rad"),
                )?;
                let t = Thresholds::new(
                    plo,
                    phi,
                    Some(Side {
                        safety: slo,
                        activation: slo + e,
                    }),
                    Some(Side {
                        safety: shi,
                        activation: shi - e,
                    }),
                )
                .and_then(|t| t.with_release_rate(l.release_rate.unwrap_or(0.0)))
                .map_err(|m| err(&jpath, format!("joint {} [rad]: {m}", joint.name)))?;
                let k = levels.len();
                levels.push(built(
                    Level::new(
                        format!("{}/{}", l.name, joint.name),
                        Task::joint_position(j),
                        Role::SetBased(t),
                        gain,
                    ),
                    &jpath,
                )?);
                group.push((j, t.twin_desired(plo, phi), k));
            }
            if l.twin {
                let chunks: Vec<&[(usize, f64, usize)]> = group.chunks(MAX_ROWS).collect();
                for (c, chunk) in chunks.iter().enumerate() {
                    let mut desired = [0.0; MAX_ROWS];
                    for (d, (_, v, _)) in desired.iter_mut().zip(chunk.iter()) {
                        *d = *v;
                    }
                    twins.push(Twin {
                        path: path.to_string(),
                        name: if chunks.len() == 1 {
                            format!("{}/twin", l.name)
                        } else {
                            format!("{}/twin{}", l.name, c + 1)
                        },
                        task: Task::joint_positions(chunk.iter().map(|(j, _, _)| *j).collect()),
                        desired: Target::Joints(desired),
                        gain: twin_gain,
                        twin_of: chunk[0].2,
                    });
                }
            }
        }
        "joint_position" | "manipulability" => {
            let task = if l.task == "joint_position" {
                forbid(path, &what, &manip_keys)?;
                let Some(name) = &l.joint else {
                    return Err(err(
                        format!("{path}.joint"),
                        "is required: the joint's name",
                    ));
                };
                let j = model
                    .joint_index(name)
                    .map_err(|m| err(format!("{path}.joint"), m))?;
                Task::joint_position(j)
            } else {
                forbid(path, &what, &[("joint", l.joint.is_some())])?;
                let rows = match l.jacobian.as_deref().unwrap_or("pose") {
                    "pose" => ManipulabilityRows::Pose,
                    "position" => ManipulabilityRows::Position,
                    other => {
                        return Err(err(
                            format!("{path}.jacobian"),
                            format!(
                            "{other:?}: allowed values are \"pose\" (6×n) and \"position\" (3×n)"
                        ),
                        ))
                    }
                };
                let gradient = match l.gradient.as_deref().unwrap_or("analytic") {
                    "analytic" => {
                        forbid(path, "an analytic gradient", &[("finite_difference_step", l.finite_difference_step.is_some())])?;
                        Gradient::Analytic
                    }
                    "finite_difference" => Gradient::FiniteDifference {
                        step: positive(l.finite_difference_step, 1e-6, &format!("{path}.finite_difference_step"))?,
                    },
                    other => {
                        return Err(err(
                            format!("{path}.gradient"),
                            format!("{other:?}: allowed values are \"analytic\" and \"finite_difference\" (the paper's Algorithm 1)"),
                        ))
                    }
                };
                Task::manipulability(rows, gradient)
            };
            forbid(path, &what, &jl_keys)?;
            let gain = gains(&l.gain, 1, 1.0, path, rate_hz)?[0];
            let (tmin, tmax) = task_range(&task, model);
            match role {
                "set_based" => {
                    forbid(
                        path,
                        "a set-based task (its desired value is its safety threshold, eq. 10)",
                        &[("desired", l.desired.is_some())],
                    )?;
                    let (pmin_default, pmax_default) = match &task {
                        Task::JointPosition(t) => {
                            (model.joints[t.joint()].lower, model.joints[t.joint()].upper)
                        }
                        _ => (0.0, f64::INFINITY),
                    };
                    let pmin = l.physical_min.unwrap_or(pmin_default);
                    let pmax = l.physical_max.unwrap_or(pmax_default);
                    let eps = l.activation_margin_rad;
                    let side = |s: Option<f64>,
                                a: Option<f64>,
                                sign: f64,
                                key: &str|
                     -> R<Option<Side>> {
                        match (s, a) {
                            (None, None) => Ok(None),
                            (Some(s), Some(a)) => Ok(Some(Side { safety: s, activation: a })),
                            (Some(s), None) => match eps {
                                Some(e) => Ok(Some(Side { safety: s, activation: s + sign * e })),
                                None => Err(err(format!("{path}.activation_{key}"), format!("is required with safety_{key} (or give activation_margin_rad)"))),
                            },
                            (None, Some(_)) => Err(err(format!("{path}.safety_{key}"), format!("is required with activation_{key}"))),
                        }
                    };
                    let lower = side(l.safety_min, l.activation_min, 1.0, "min")?;
                    let upper = side(l.safety_max, l.activation_max, -1.0, "max")?;
                    let t = Thresholds::new(pmin, pmax, lower, upper)
                        .and_then(|t| t.with_release_rate(l.release_rate.unwrap_or(0.0)))
                        .map_err(|m| err(path, m))?;
                    let k = levels.len();
                    levels.push(built(
                        Level::new(&l.name, task, Role::SetBased(t), gain),
                        path,
                    )?);
                    if l.twin {
                        let desired = match l.twin_desired {
                            Some(d) => finite(d, &format!("{path}.twin_desired"))?,
                            None => t.twin_desired(tmin, tmax),
                        };
                        twins.push(Twin {
                            path: path.to_string(),
                            name: format!("{}/twin", l.name),
                            task: levels[k].task().clone(),
                            desired: Target::Scalar(desired),
                            gain: twin_gain(l, path, rate_hz)?,
                            twin_of: k,
                        });
                    } else {
                        forbid(path, "an entry without `twin: true`", &twin_keys(l))?;
                    }
                }
                _ => {
                    forbid(path, &format!("an {role} task"), &set_based_keys(l))?;
                    forbid(path, &format!("an {role} task"), &twin_keys(l))?;
                    forbid(
                        path,
                        &format!("an {role} task"),
                        &[("release_rate", l.release_rate.is_some())],
                    )?;
                    forbid(
                        path,
                        &format!("an {role} task"),
                        &[("activation_margin_rad", l.activation_margin_rad.is_some())],
                    )?;
                    let desired = match l.desired {
                        Some(d) => Some(Target::Scalar(finite(d, &format!("{path}.desired"))?)),
                        None if role == "optimization"
                            && matches!(task, Task::Manipulability(_)) =>
                        {
                            // "Greater than the maximum value the arm can exhibit" (§III).
                            Some(Target::Scalar(tmax))
                        }
                        // Hold the value of the first step.
                        None => None,
                    };
                    let r = if role == "equality" {
                        Role::Equality
                    } else {
                        Role::Optimization { twin_of: None }
                    };
                    let level =
                        Level::new(&l.name, task, r, gain).and_then(|level| match desired {
                            Some(d) => level.with_target(d),
                            None => Ok(level),
                        });
                    levels.push(built(level, path)?);
                }
            }
        }
        other => {
            return Err(err(
                format!("{path}.task"),
                format!("{other:?}: allowed tasks are {TASKS}"),
            ))
        }
    }
    Ok(())
}

pub(crate) fn twin_gain(l: &RawLevel, path: &str, rate_hz: f64) -> R<f64> {
    let g = l.twin_gain.unwrap_or(1.0);
    check_gain(g, &format!("{path}.twin_gain"), rate_hz)?;
    Ok(g)
}

fn finite(v: f64, path: &str) -> R<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(err(path, format!("{v}: must be a finite number")))
    }
}

fn positive(v: Option<f64>, default: f64, path: &str) -> R<f64> {
    let v = v.unwrap_or(default);
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(err(path, format!("{v}: must be a finite number > 0")))
    }
}

pub(crate) fn nonneg(v: Option<f64>, default: f64, path: &str) -> R<f64> {
    let v = v.unwrap_or(default);
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(err(path, format!("{v}: must be a finite number ≥ 0")))
    }
}

/// The smallest and largest value a scalar task can take, for the twins' one-sided desired values
/// (§III: "greater than the maximum task value"). Joints: their physical limits (π beyond the
/// safety side for continuous joints is not needed: a continuous joint's limits are explicit and
/// two-sided). Manipulability: 0 and 1.5 × the largest value over 4096 seeded configurations
/// within the limits, i.e. beyond anything the arm reaches (the paper picks 1.2 for its Jaco²).
fn task_range(task: &Task, model: &Model) -> (f64, f64) {
    match task {
        Task::JointPosition(t) => {
            let j = &model.joints[t.joint()];
            (j.lower, j.upper)
        }
        Task::Manipulability(t) => (0.0, 1.5 * sampled_max_manipulability(model, t.rows())),
        _ => (f64::NEG_INFINITY, f64::INFINITY),
    }
}

/// Largest manipulability over a fixed pseudo-random sample of configurations (setup-time only).
pub fn sampled_max_manipulability(model: &Model, rows: ManipulabilityRows) -> f64 {
    let mut data = model.data();
    let mut q = vec![0.0; model.dof()];
    let mut rng = SplitMix64(0x5e71_c0de);
    let mut best: f64 = 0.0;
    for _ in 0..4096 {
        for (qi, j) in q.iter_mut().zip(&model.joints) {
            let (lo, hi) = if j.lower.is_finite() && j.upper.is_finite() {
                (j.lower, j.upper)
            } else {
                (-std::f64::consts::PI, std::f64::consts::PI)
            };
            *qi = lo + (hi - lo) * rng.next_f64();
        }
        forward_kinematics(model, &mut data, &q);
        best = best.max(manipulability::value(&data, rows));
    }
    best
}

/// SplitMix64: a tiny deterministic generator for setup-time sampling and benchmarks.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}
