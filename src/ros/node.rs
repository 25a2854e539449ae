//! `setik run`: the `ik_controller` node.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::StreamExt;
use nalgebra::{Isometry3, Quaternion as NQuaternion, Translation3, UnitQuaternion};

use super::inputs::{self, Input};
use ros2_client::{Context, MessageTypeName, QosProfile};

use super::fault::{self, maybe_panic, Fault};
use super::markers::{MarkerArray, Scene};
use super::msg::*;
use super::pacer::Pacer;
use super::param_state::ParamState;
use super::params as srv;
use super::publishers::{CommandPublisher, Publishers};
use super::stats::{self, Histogram};
use super::Logger;
use super::{topic_name, RosError};
use crate::collision::{Obstacle, ObstacleSet, ObstacleTable};
use crate::config::params::{Phase, Value};
use crate::config::Config;
use crate::controller::record::Recording;
use crate::controller::{Controller, Drive, Event, Hold, Prepared, Status};
use crate::task::distance::Closest;
use crate::StepError;

/// Most joints a command carries (a 7-DOF arm plus fingers fits easily).
pub const MAX_JOINTS: usize = 32;

/// Most levels the diagnostics report (fixed-size arrays: the status report is copied out of the
/// control thread without allocating).
pub const MAX_LEVELS: usize = 32;

/// Slots of the control thread's input queue (goals, servo commands, pause/resume/cancel):
/// more than a second of servo commands at 100 Hz.
pub const INPUT_QUEUE: usize = 256;

/// The node's name.
pub const NODE_NAME: &str = "ik_controller";

/// The latest joint state, in model order, written by the subscription and read by the loop.
#[derive(Debug, Clone, Copy)]
struct Latest {
    q: [f64; MAX_JOINTS],
    /// Incremented by every message.
    seq: u64,
    /// When it arrived.
    at: Option<Instant>,
}

/// From the control thread to the publisher thread: fixed-size values only (the command is
/// held inline on purpose: boxing it would allocate every cycle).
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub(super) enum Out {
    /// The command, when it was computed, and when the state it was computed from arrived.
    Command(Command, Instant, Option<Instant>),
    /// At shutdown: the control thread's timing (boxed: sent once).
    Final(Box<LoopStats>),
    Status(StatusReport),
    Event(Event),
    /// A text event from a subscription (goal rejected); allocated off the control thread.
    Text(String),
    /// A servo command the controller refused.
    ServoRefused(crate::controller::ServoError),
    /// The level names and thresholds of a hierarchy being switched in (for the diagnostics,
    /// once it has taken over).
    Levels(Box<LevelInfo>),
    /// The running hierarchy has fewer live obstacle slots than the set given (after a switch).
    ObstaclesRefused {
        given: usize,
        slots: usize,
    },
    /// A live obstacle set the controller no longer uses: dropped here.
    RetiredObstacles(#[allow(dead_code)] Box<ObstacleSet>),
    /// A hierarchy the controller no longer uses: dropped here, not on the control thread.
    Retired(#[allow(dead_code)] Box<Prepared>),
    /// The command became zero, or stopped being zero (logged on the publisher thread).
    StatusChanged(Status),
    /// The accepted configuration of this generation is now the running one.
    Switched(u64),
    /// The switch to this generation was aborted: the parameters go back to the running one.
    Aborted(u64),
    Shutdown,
}

/// The parameter services' configurations and `/parameter_events`: shared by the services (on
/// tokio) and the publisher thread, which hears from the control thread how each switch ended.
pub(super) struct Params {
    pub(super) state: Mutex<ParamState>,
    pub(super) events: ros2_client::Publisher<ros2_client::parameters::raw::ParameterEvent>,
    pub(super) node_fqn: String,
}

impl Params {
    /// Publish changed values on `/parameter_events`, as rclcpp does for every change.
    pub(super) fn publish_changed(&self, changed: &[(String, Value)]) {
        let _ = self
            .events
            .publish(ros2_client::parameters::raw::ParameterEvent {
                stamp: ros2_client::builtin_interfaces::Time::now(),
                node: self.node_fqn.clone(),
                new_parameters: vec![],
                changed_parameters: changed
                    .iter()
                    .map(|(n, v)| ros2_client::parameters::raw::Parameter {
                        name: n.clone(),
                        value: srv::to_raw(v),
                    })
                    .collect(),
                deleted_parameters: vec![],
            });
    }
}

/// One command: q̇ [rad/s], and for the trajectory output the joint positions it starts from
/// and the period it covers (model order; the first `dof` entries).
#[derive(Debug, Clone, Copy)]
pub(super) struct Command {
    pub(super) qdot: [f64; MAX_JOINTS],
    pub(super) q: [f64; MAX_JOINTS],
    pub(super) period_s: f64,
}

impl Command {
    /// Zero velocity at `q` (NaN: unknown, as before the first state).
    pub(super) fn zero(q: [f64; MAX_JOINTS], period_s: f64) -> Self {
        Self {
            qdot: [0.0; MAX_JOINTS],
            q,
            period_s,
        }
    }
}

/// What the diagnostics and `~/ee_pose` report, copied out of the controller.
#[derive(Debug, Clone, Copy)]
pub(super) struct StatusReport {
    pub(super) status: Status,
    /// The tip pose is known (a valid state has been seen).
    pub(super) started: bool,
    pub(super) tip: Isometry3<f64>,
    pub(super) desired: Isometry3<f64>,
    pub(super) levels: usize,
    pub(super) active: [bool; MAX_LEVELS],
    pub(super) in_band: [bool; MAX_LEVELS],
    pub(super) value: [f64; MAX_LEVELS],
    pub(super) error: [f64; MAX_LEVELS],
    pub(super) manipulability: f64,
    pub(super) scale: f64,
    pub(super) step_us: f64,
    pub(super) lateness_us_max: f64,
    pub(super) overruns: u64,
    /// A safety task past its threshold, forced by an active one above it, while the pass lasts
    /// ([`Controller::forced_pass`]).
    pub(super) forced: Option<crate::solver::ForcedPass>,
    /// The configuration estimate (for `~/markers`).
    pub(super) q: [f64; MAX_JOINTS],
    /// Each distance level's closest pair.
    pub(super) closest: [Option<Closest>; MAX_LEVELS],
    pub(super) drive: Drive,
    pub(super) hold: Hold,
    /// Nothing drives the arm, and what its optimization levels then do.
    pub(super) idle: bool,
    pub(super) idle_null_space: crate::config::IdleNullSpace,
    /// The accepted mode, the modes composed, and the set-based levels in band.
    pub(super) mode: u16,
    pub(super) modes_tried: usize,
    pub(super) in_band_count: usize,
    /// σ_min of the operational level's Jacobian as inverted (NaN while it is off: jogging).
    pub(super) operational_sigma_min: f64,
    /// The largest change of a joint's command in one cycle since the last report [rad/s].
    pub(super) command_change_max: f64,
    /// Cycles since the last report where the braking envelope changed the command
    /// ([`Controller::envelope`] below 1).
    pub(super) envelope_ticks: u64,
    /// A pass forced by braking, while it lasts ([`Controller::braking_pass`]).
    pub(super) braking: Option<crate::controller::BrakingPass>,
}

/// The control thread's timing, handed over at shutdown.
#[derive(Debug, Clone)]
pub(super) struct LoopStats {
    pub(super) lateness: Histogram,
    pub(super) step: Histogram,
    pub(super) overruns: u64,
    pub(super) rate_hz: f64,
    pub(super) wall_s: f64,
    /// The process's CPU [% of a core] over the same `wall_s`.
    pub(super) cpu_percent: f64,
}

pub use super::inputs::goal_pose;

/// The node's std_srvs/Trigger services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Trigger {
    Pause,
    Resume,
    Cancel,
}

impl Trigger {
    fn name(self) -> &'static str {
        match self {
            Trigger::Pause => "pause",
            Trigger::Resume => "resume",
            Trigger::Cancel => "cancel",
        }
    }
}

/// The pose of a message as an isometry (for clients such as the demo).
pub fn pose_from_msg(p: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.position.x, p.position.y, p.position.z),
        UnitQuaternion::from_quaternion(NQuaternion::new(
            p.orientation.w,
            p.orientation.x,
            p.orientation.y,
            p.orientation.z,
        )),
    )
}

pub(super) fn create<T>(r: Result<T, impl std::fmt::Debug>, what: &str) -> Result<T, RosError> {
    r.map_err(|e| RosError::Create(format!("{what}: {e:?}")))
}

/// The event as text for `~/events` (std_msgs/String): `kind key=value ...`
/// ([`Event::text`]).
pub fn event_text(e: &Event, level_names: &[String]) -> String {
    e.text(level_names)
}

/// Run the controller node until `shutdown` resolves; then one zero command is published.
///
/// # Errors
/// [`RosError`] if an entity cannot be created.
pub async fn run(
    cfg: Config,
    context: Context,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), RosError> {
    run_with(cfg, context, shutdown, false, None)
        .await
        .map(|_| ())
}

/// [`run`], recording the controller's inputs and commands for up to `ticks` control cycles
/// (allocated at start): a run over DDS that [`Recording::replay`] reproduces offline, bit for
/// bit.
///
/// # Errors
/// As [`run`].
pub async fn run_recorded(
    cfg: Config,
    context: Context,
    shutdown: impl std::future::Future<Output = ()>,
    ticks: usize,
) -> Result<Box<Recording>, RosError> {
    run_with(cfg, context, shutdown, false, Some(ticks))
        .await?
        .ok_or_else(|| RosError::Invalid("the control thread ended without its recording".into()))
}

/// [`run`] as the `setik run` process: a panic in any thread of the process also stops the arm
/// (one zero command) and exits with status 101 ([`super::panic_stop`]). A library host keeps
/// its own panic handling, so only the binary takes over the process's panic hook.
///
/// # Errors
/// As [`run`].
pub async fn run_process(
    cfg: Config,
    context: Context,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), RosError> {
    run_with(cfg, context, shutdown, true, None)
        .await
        .map(|_| ())
}

async fn run_with(
    cfg: Config,
    context: Context,
    shutdown: impl std::future::Future<Output = ()>,
    stop_on_panic: bool,
    record: Option<usize>,
) -> Result<Option<Box<Recording>>, RosError> {
    let n = cfg.model.dof();
    if n > MAX_JOINTS || cfg.node.command_joints.len() + cfg.node.extra_zero_entries > MAX_JOINTS {
        return Err(RosError::Invalid(format!(
            "at most {MAX_JOINTS} joints per command"
        )));
    }
    // The controller appends its joint-velocity level for jogging.
    if cfg.hierarchy.levels.len() + 1 > MAX_LEVELS {
        return Err(RosError::Invalid(format!(
            "{} levels: the node reports at most {} (and adds one for jogging)",
            cfg.hierarchy.levels.len(),
            MAX_LEVELS - 1
        )));
    }
    // Pinned first, so that the threads created from here on inherit it.
    super::realtime::pin_process(&cfg.node.cpu_affinity)?;
    let node_name = cfg.node.name.clone();
    let mut node = super::spawn_node(&context, &cfg.node.namespace, &node_name, true)?;

    let reliable = QosProfile::publisher_default();
    // Joint states: best effort, keep last 1 — matches both reliable and best-effort drivers,
    // and only the latest value matters.
    let sensor = QosProfile::subscription_default();
    let topic =
        |node: &mut ros2_client::Node, name: &str, pkg: &str, ty: &str, qos: &QosProfile| {
            let full = cfg.node.topic(name);
            create(
                node.create_topic(&topic_name(&full)?, MessageTypeName::new(pkg, ty), qos),
                &full,
            )
        };

    let js_topic = topic(
        &mut node,
        &cfg.node.joint_states_topic,
        "sensor_msgs",
        "JointState",
        &sensor,
    )?;
    let js_sub = create(
        node.create_subscription::<JointState>(&js_topic, Some(sensor.clone())),
        "joint_states subscription",
    )?;
    let wp_topic = topic(
        &mut node,
        "~/waypoint",
        "geometry_msgs",
        "PoseStamped",
        &reliable,
    )?;
    let wp_sub = create(
        node.create_subscription::<PoseStamped>(&wp_topic, Some(reliable.clone())),
        "waypoint subscription",
    )?;
    let obstacles_topic = topic(
        &mut node,
        "~/obstacles",
        "visualization_msgs",
        "MarkerArray",
        &reliable,
    )?;
    let obstacles_sub = create(
        node.create_subscription::<MarkerArray>(&obstacles_topic, Some(reliable.clone())),
        "obstacles subscription",
    )?;
    let path_topic = topic(&mut node, "~/path", "geometry_msgs", "PoseArray", &reliable)?;
    let path_sub = create(
        node.create_subscription::<PoseArray>(&path_topic, Some(reliable.clone())),
        "path subscription",
    )?;
    // Servo commands: MoveIt Servo's topics, under the node. Its publishers (and joysticks) are
    // reliable or best effort; a best-effort subscription matches both.
    let twist_topic = topic(
        &mut node,
        "~/delta_twist_cmds",
        "geometry_msgs",
        "TwistStamped",
        &sensor,
    )?;
    let twist_sub = create(
        node.create_subscription::<TwistStamped>(&twist_topic, Some(sensor.clone())),
        "delta_twist_cmds subscription",
    )?;
    let jog_topic = topic(
        &mut node,
        "~/delta_joint_cmds",
        "control_msgs",
        "JointJog",
        &sensor,
    )?;
    let jog_sub = create(
        node.create_subscription::<JointJog>(&jog_topic, Some(sensor.clone())),
        "delta_joint_cmds subscription",
    )?;

    let log = Logger::new(&node, &cfg.node.log_level);
    if cfg.node.lock_memory {
        if let Err(e) = super::realtime::lock_memory() {
            log.warn(&e);
        }
    }
    let param_events = create(
        node.create_publisher::<ros2_client::parameters::raw::ParameterEvent>(
            &context.get_parameter_events_topic(),
            None,
        ),
        "/parameter_events",
    )?;
    super::acknowledge_own(
        &mut node,
        &context.get_parameter_events_topic(),
        &context.get_rosout_topic(),
    )?;

    // Shared state.
    let latest = Arc::new(Mutex::new(Latest {
        q: [f64::NAN; MAX_JOINTS],
        seq: 0,
        at: None,
    }));
    let stop = Arc::new(AtomicBool::new(false));
    // Bounded: the slots are allocated here, so the control thread never frees a block of an
    // unbounded channel as it receives.
    let (goal_tx, goal_rx) = mpsc::sync_channel::<Input>(INPUT_QUEUE);
    let (out_tx, out_rx) = mpsc::sync_channel::<Out>(64);
    let params = Arc::new(Params {
        state: Mutex::new(ParamState::new(cfg.clone())),
        events: param_events,
        node_fqn: node.fully_qualified_name(),
    });
    let mut publishers = Publishers::new(&mut node, &cfg, log.clone())?;
    publishers.params = Some(params.clone());
    let live: LiveObstacles = publishers.live.clone();
    let (obstacles_tx, obstacles_rx) = mpsc::channel::<Box<ObstacleSet>>();
    let publisher = publishers.spawn(out_rx)?;
    if stop_on_panic {
        // A writer of its own for the zero command, so that it does not depend on the
        // publisher thread being alive.
        let stop = CommandPublisher::new(&mut node, &cfg)?;
        super::panic_stop::install(move || stop.publish_stop(), log.clone())?;
    }
    let injected = fault::injected();
    let (switch_tx, switch_rx) = mpsc::channel::<(u64, Box<Prepared>)>();

    // Parameter services: answered on tokio from the configuration they own; an accepted
    // change is validated and its solver built here, and only swapped in by the control thread.
    {
        let (out_tx, log, params) = (out_tx.clone(), log.clone(), params.clone());
        let handler: srv::Handler = Arc::new(move |service, payload| {
            let mut state = params.state.lock().ok()?;
            match srv::handle(service, payload, || state.view().parameters()) {
                Err(e) => {
                    log.warn(&format!("{}: request not understood: {e}", service.name()));
                    None
                }
                Ok(srv::Handled::Reply(reply)) => Some(reply),
                Ok(srv::Handled::Set {
                    format,
                    changes,
                    atomically,
                }) => {
                    let (next, results, changed) =
                        set_parameters(state.view(), changes, atomically);
                    if let Some((next, prepared)) = next {
                        let _ = out_tx.send(Out::Levels(Box::new(level_lists(&next))));
                        let generation = state.accept(next);
                        let _ = switch_tx.send((generation, prepared));
                        let list: Vec<String> =
                            changed.iter().map(|(n, v)| format!("{n} = {v}")).collect();
                        log.info(&format!("parameters set: {}", list.join(", ")));
                        params.publish_changed(&changed);
                    }
                    for r in results.iter().filter(|r| !r.successful) {
                        log.warn(&format!("{}: refused: {}", service.name(), r.reason));
                    }
                    Some(srv::encode_set(format, atomically, results))
                }
            }
        });
        srv::spawn_servers(&mut node, handler)?;
    }

    // Joint states → latest slot, matched by name (extra names such as fingers ignored).
    let index: HashMap<String, usize> = cfg
        .model
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.clone(), i))
        .collect();
    {
        let (latest, index) = (latest.clone(), index.clone());
        let started = Instant::now();
        tokio::spawn(async move {
            let mut stream = std::pin::pin!(js_sub.async_stream());
            while let Some(r) = stream.next().await {
                let Ok((m, _)) = r else { continue };
                maybe_panic(injected, Fault::PanicTokio, started.elapsed());
                let mut q = [f64::NAN; MAX_JOINTS];
                for (name, pos) in m.name.iter().zip(&m.position) {
                    if let Some(&i) = index.get(name) {
                        q[i] = *pos;
                    }
                }
                // A joint missing from the message (or a position list shorter than the names)
                // stays NaN: the controller refuses the state and commands zero.
                if let Ok(mut l) = latest.lock() {
                    l.q = q;
                    l.seq += 1;
                    l.at = Some(Instant::now());
                }
            }
        });
    }
    // Goals and servo commands → validated inputs; refusals reported on ~/events, the queue
    // unchanged.
    let base = cfg.model.base.clone();
    let refuse = |out_tx: &SyncSender<Out>| {
        let out_tx = out_tx.clone();
        move |text: String| {
            let _ = out_tx.try_send(Out::Text(text));
        }
    };
    {
        let base = base.clone();
        inputs::spawn_reader(
            wp_sub,
            "~/waypoint",
            "goal_rejected",
            goal_tx.clone(),
            refuse(&out_tx),
            move |m: &PoseStamped| {
                Ok(Input::Goal {
                    waypoints: vec![goal_pose(&m.header.frame_id, &m.pose, &base)?],
                    replace: false,
                })
            },
        );
    }
    {
        let base = base.clone();
        inputs::spawn_reader(
            path_sub,
            "~/path",
            "goal_rejected",
            goal_tx.clone(),
            refuse(&out_tx),
            move |m: &PoseArray| {
                let waypoints = m
                    .poses
                    .iter()
                    .enumerate()
                    .map(|(i, p)| {
                        goal_pose(&m.header.frame_id, p, &base)
                            .map_err(|e| format!("poses[{i}]: {e}"))
                    })
                    .collect::<Result<Vec<_>, String>>()?;
                Ok(Input::Goal {
                    waypoints,
                    replace: true,
                })
            },
        );
    }
    {
        let (base, tip) = (base.clone(), cfg.model.tip.clone());
        inputs::spawn_reader(
            twist_sub,
            "~/delta_twist_cmds",
            "servo_rejected",
            goal_tx.clone(),
            refuse(&out_tx),
            move |m: &TwistStamped| inputs::twist_command(m, &base, &tip),
        );
    }
    {
        let index = index.clone();
        inputs::spawn_reader(
            jog_sub,
            "~/delta_joint_cmds",
            "servo_rejected",
            goal_tx.clone(),
            refuse(&out_tx),
            move |m: &JointJog| inputs::jog_command(m, &index),
        );
    }
    // ~/pause, ~/resume, ~/cancel (std_srvs/Trigger), answered here; the control thread acts.
    // Only these services pause and resume, so the answer to a pause while paused is known
    // here (success, "already paused"), without waiting on the control thread.
    {
        let paused = Arc::new(AtomicBool::new(false));
        for service in [Trigger::Pause, Trigger::Resume, Trigger::Cancel] {
            let (goal_tx, paused) = (goal_tx.clone(), paused.clone());
            let handler: srv::RawHandler = Arc::new(move |payload: &[u8]| {
                let (format, _) = srv::decode::<TriggerRequest>(payload).ok()?;
                let (input, message) = match service {
                    Trigger::Pause if paused.swap(true, Ordering::SeqCst) => {
                        (None, "already paused")
                    }
                    Trigger::Pause => (
                        Some(Input::Pause),
                        "pausing: the reference decelerates to rest and holds; the queue is kept",
                    ),
                    Trigger::Resume if !paused.swap(false, Ordering::SeqCst) => {
                        (None, "not paused")
                    }
                    Trigger::Resume => (Some(Input::Resume), "resumed"),
                    Trigger::Cancel if paused.load(Ordering::SeqCst) => (
                        Some(Input::Cancel),
                        "cancelled: the queue and the servo command are dropped; still paused (call ~/resume)",
                    ),
                    Trigger::Cancel => (
                        Some(Input::Cancel),
                        "cancelled: the queue and the servo command are dropped; holding",
                    ),
                };
                let refused = match input {
                    None => None,
                    Some(i) => match goal_tx.try_send(i) {
                        Ok(()) => None,
                        Err(mpsc::TrySendError::Full(_)) => {
                            Some("the control thread's input queue is full: call again")
                        }
                        Err(mpsc::TrySendError::Disconnected(_)) => {
                            Some("the control thread has stopped")
                        }
                    },
                };
                if refused.is_some() {
                    // Not taken: the state the answer to the next call depends on stays.
                    match service {
                        Trigger::Pause => paused.store(false, Ordering::SeqCst),
                        Trigger::Resume => paused.store(true, Ordering::SeqCst),
                        Trigger::Cancel => {}
                    }
                }
                Some(srv::encode(
                    format,
                    &TriggerResponse {
                        success: refused.is_none(),
                        message: refused.unwrap_or(message).to_string(),
                    },
                ))
            });
            srv::spawn_raw_server(&mut node, service.name(), ("std_srvs", "Trigger"), handler)?;
        }
    }
    // Live obstacles: parsed and applied here, all or nothing; the control thread only swaps
    // the prepared set in. A refused message leaves the previous set, and says why.
    {
        let out_tx = out_tx.clone();
        let base = base.clone();
        let max = cfg.collision.max_obstacles;
        let uses_live = cfg.hierarchy.takes_live_obstacles();
        tokio::spawn(async move {
            let mut table = ObstacleTable::new(max);
            let mut stream = std::pin::pin!(obstacles_sub.async_stream());
            while let Some(r) = stream.next().await {
                let Ok((m, _)) = r else { continue };
                let refuse = |reason: String| {
                    let _ = out_tx.try_send(Out::Text(format!(
                        "obstacles_refused topic=~/obstacles reason={reason}; the previous obstacle set is kept"
                    )));
                };
                if !uses_live {
                    refuse("no obstacle_distance task with live obstacles in the hierarchy".into());
                    continue;
                }
                let applied = super::markers::obstacle_updates(&m, &base)
                    .and_then(|u| table.apply(u).map_err(|e| e.to_string()));
                match applied {
                    Err(reason) => refuse(reason),
                    Ok(()) => {
                        if let Ok(mut l) = live.lock() {
                            l.clear();
                            l.extend_from_slice(table.entries());
                        }
                        let _ = obstacles_tx.send(Box::new(table.set()));
                        let _ = out_tx.try_send(Out::Text(format!(
                            "obstacles_updated count={}",
                            table.len()
                        )));
                    }
                }
            }
        });
    }
    // Sim time: /clock (rosgraph_msgs/Clock) → an atomic f64 of seconds; NaN until the first.
    // ros2-client's own use_sim_time subscribes builtin_interfaces/Time, which no simulator
    // or `ros2 bag play --clock` publishes, so it never matches: this is the working one.
    let sim_clock = if cfg.node.use_sim_time {
        let clock = Arc::new(AtomicU64::new(f64::NAN.to_bits()));
        let t = topic(&mut node, "/clock", "rosgraph_msgs", "Clock", &sensor)?;
        let sub = create(
            node.create_subscription::<Clock>(&t, Some(sensor.clone())),
            "/clock subscription",
        )?;
        let c = clock.clone();
        tokio::spawn(async move {
            let mut stream = std::pin::pin!(sub.async_stream());
            while let Some(r) = stream.next().await {
                if let Ok((m, _)) = r {
                    let s = m.clock.sec as f64 + m.clock.nanosec as f64 * 1e-9;
                    c.store(s.to_bits(), Ordering::Relaxed);
                }
            }
        });
        Some(clock)
    } else {
        None
    };

    // The control thread.
    let controller = match record {
        None => Controller::new(&cfg),
        Some(ticks) => Controller::recorded(&cfg, ticks),
    }
    .map_err(|e| RosError::Invalid(e.to_string()))?;
    let rate = cfg.timing.rate_hz;
    let status_rate = cfg.node.status_rate_hz;
    log.info(&format!(
        "{} joints, {} levels, {rate} Hz; commands on {} ({})",
        cfg.model.dof(),
        cfg.hierarchy.levels.len(),
        cfg.node.topic(&cfg.node.command_topic),
        cfg.node.output.name()
    ));
    let control = {
        let (latest, stop, out_tx) = (latest.clone(), stop.clone(), out_tx.clone());
        let (priority, log) = (cfg.node.thread_priority, log.clone());
        std::thread::Builder::new()
            .name("setik-control".into())
            .spawn(move || {
                // At setup, before the loop: the warning allocates.
                if let Err(e) = super::realtime::set_fifo(priority) {
                    log.warn(&e);
                }
                control_loop(
                    controller,
                    rate,
                    status_rate,
                    latest,
                    goal_rx,
                    obstacles_rx,
                    switch_rx,
                    out_tx,
                    stop,
                    sim_clock,
                )
            })
            .map_err(|e| RosError::Create(format!("control thread: {e}")))?
    };

    shutdown.await;
    log.info("shutting down: zero command");
    stop.store(true, Ordering::SeqCst);
    let recording = tokio::task::spawn_blocking(move || {
        let recording = control.join().ok().flatten();
        let _ = publisher.join();
        recording
    })
    .await
    .ok()
    .flatten();
    drop(node);
    Ok(recording)
}

/// The floor of the node's CPU at `rate_hz`: the control thread's deadline loop and its command
/// hand-off to the publisher thread, which publishes through `cfg`'s command adapter, as
/// [`run`] does, with nothing solved and nothing subscribed. What it costs is what DDS and the
/// hand-off cost; the node's figure above it is the controller's (launch_scripts/bench_node.sh
/// prints both). Runs for `seconds` after 2 s of discovery, as node `setik_publish_floor`.
///
/// It runs with the node's `thread_priority` and `cpu_affinity` (not `lock_memory`).
///
/// With `from_loop` the loop publishes itself, without the hand-off: what the node would cost
/// if its control thread allocated (serialization, the DDS history) and took RustDDS's
/// send-buffer lock every cycle, which it must not.
///
/// Returns the loop's lateness and the process's CPU [% of a core] over the run.
///
/// # Errors
/// [`RosError`] if a publisher or a thread cannot be created.
pub async fn publish_floor(
    cfg: &Config,
    context: &Context,
    rate_hz: f64,
    seconds: f64,
    from_loop: bool,
) -> Result<(stats::Paced, f64), RosError> {
    super::realtime::pin_process(&cfg.node.cpu_affinity)?;
    let mut cfg = cfg.clone();
    cfg.node.name = "setik_publish_floor".into();
    let mut node = super::spawn_node(context, &cfg.node.namespace, &cfg.node.name, false)?;
    let log = Logger::new(&node, &cfg.node.log_level);
    let publishers = Publishers::new(&mut node, &cfg, log.clone())?;
    tokio::time::sleep(Duration::from_secs(2)).await;
    // Zero velocity; the trajectory output then has no positions to hold: it stops.
    let zero = Command::zero([f64::NAN; MAX_JOINTS], 1.0 / rate_hz);
    let priority = cfg.node.thread_priority;
    // A thread of its own, named as the node's, not one of tokio's blocking pool: its
    // priority must not outlive the run.
    let loop_ = move || -> Result<_, RosError> {
        if let Err(e) = super::realtime::set_fifo(priority) {
            log.warn(&e);
        }
        let cpu = stats::CpuMeter::start();
        if from_loop {
            let lateness = stats::deadline_loop(rate_hz, seconds, || publishers.cmd.publish(&zero));
            return Ok((lateness, cpu.percent()));
        }
        let (out, queue) = mpsc::sync_channel::<Out>(64);
        let publisher = publishers.spawn(queue)?;
        let lateness = stats::deadline_loop(rate_hz, seconds, || {
            let _ = out.try_send(Out::Command(zero, Instant::now(), None));
        });
        let cpu = cpu.percent();
        let _ = out.send(Out::Shutdown);
        let _ = publisher.join();
        Ok((lateness, cpu))
    };
    let control = std::thread::Builder::new()
        .name("setik-control".into())
        .spawn(loop_)
        .map_err(|e| RosError::Create(format!("publish floor loop: {e}")))?;
    let measured = tokio::task::spawn_blocking(move || control.join())
        .await
        .map_err(|e| RosError::Create(format!("publish floor loop: {e}")))?
        .map_err(|_| RosError::Create("publish floor loop ended abnormally".into()))??;
    drop(node);
    Ok(measured)
}

/// Why a goal is refused in sim time before the first clock message.
const NO_CLOCK_YET: &str = "no /clock received yet: with use_sim_time the controller's time \
starts at the first rosgraph_msgs/Clock on /clock";

#[allow(clippy::too_many_arguments)]
fn control_loop(
    mut controller: Controller,
    mut rate_hz: f64,
    status_rate_hz: f64,
    latest: Arc<Mutex<Latest>>,
    goals: Receiver<Input>,
    obstacles: Receiver<Box<ObstacleSet>>,
    switches: Receiver<(u64, Box<Prepared>)>,
    out: SyncSender<Out>,
    stop: Arc<AtomicBool>,
    sim_clock: Option<Arc<AtomicU64>>,
) -> Option<Box<Recording>> {
    let n = controller.solver().model().dof();
    let mut status_every = status_decimation(rate_hz, status_rate_hz);
    let start = Instant::now();
    // The CPU over the loop's own window, the one `wall_s` measures (setup excluded).
    let cpu = stats::CpuMeter::start();
    // Deadlines are t0 + k·period; a rate change starts a new series at the next deadline.
    let mut pacer = Pacer::new(start, rate_hz);
    let mut last_status = Status::WaitingForState;
    let mut last_seq = 0u64;
    let mut q = [0.0f64; MAX_JOINTS];
    let mut command = Command::zero([f64::NAN; MAX_JOINTS], 1.0 / rate_hz);
    let mut lateness_max = 0.0f64;
    // Allocated here, before the loop.
    let mut lateness_hist = Histogram::new();
    let mut step_hist = Histogram::new();
    let injected = fault::injected();
    let abort_switches = fault::due(injected, Fault::AbortSwitch, Duration::ZERO);
    // The generation of the configuration being switched in, and how its switch ended.
    let mut incoming: Option<u64> = None;
    let mut outcome: Option<Out> = None;
    let mut state_at: Option<Instant> = None;
    // Wall-clock arrival of the last state: in sim time the watchdog must still trip when the
    // states stop, even if /clock stops with them (a paused or finished bag).
    let mut last_state_wall: Option<Instant> = None;
    let mut refused: Option<(crate::controller::ServoError, Instant)> = None;
    let mut command_change_max = 0.0f64;
    let mut envelope_ticks = 0u64;
    loop {
        let wall_timeout = Duration::from_secs_f64(controller.options().state_timeout_s);
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let (deadline, woke) = pacer.wait();
        maybe_panic(
            injected,
            Fault::PanicControl,
            woke.saturating_duration_since(start),
        );
        let lateness = woke.saturating_duration_since(deadline).as_secs_f64() * 1e6;
        lateness_max = lateness_max.max(lateness);
        if pacer.tick() > 0 {
            lateness_hist.record(lateness);
        }
        // A changed configuration, validated and built off this thread: swapped in here, at a
        // cycle boundary (the controller blends it in).
        if let Ok((generation, next)) = switches.try_recv() {
            let next_rate = next.rate_hz();
            // A hierarchy still being blended in is replaced and will never run: settled now, or
            // changes faster than the blend would pile up in the parameter state.
            if let Some(replaced) = incoming.replace(generation) {
                flush_outcome(&out, &mut outcome);
                outcome = Some(Out::Aborted(replaced));
            }
            match controller.switch(next) {
                Ok(Some(replaced)) => {
                    let _ = out.try_send(Out::Retired(replaced));
                }
                Err(refused) => {
                    let _ = out.try_send(Out::Retired(refused));
                    outcome = incoming.take().map(Out::Aborted);
                }
                Ok(None) => {}
            }
            // The rate comes with the hierarchy: its gains were validated at it.
            if controller.switching() && next_rate != rate_hz {
                rate_hz = next_rate;
                status_every = retime(&mut pacer, rate_hz, status_rate_hz);
            }
        }
        // The controller's time: wall time since start, or the latest /clock (None until one).
        let t = match &sim_clock {
            None => Some(woke.duration_since(start).as_secs_f64()),
            Some(c) => Some(f64::from_bits(c.load(Ordering::Relaxed))).filter(|v| v.is_finite()),
        };
        // Latest value, never waiting: if the subscriber holds the lock, use what we have.
        if let Ok(l) = latest.try_lock() {
            if l.seq != last_seq {
                last_seq = l.seq;
                q[..n].copy_from_slice(&l.q[..n]);
                let at = match (&sim_clock, t) {
                    // In sim time a state is stamped with the clock when it is read.
                    (Some(_), t) => t.unwrap_or(0.0),
                    (None, t) => l.at.map_or(t.unwrap_or(0.0), |a| {
                        a.saturating_duration_since(start).as_secs_f64()
                    }),
                };
                state_at = l.at;
                last_state_wall = l.at;
                drop(l);
                let _ = controller.measurement(&q[..n], at);
            }
        }
        // A new live obstacle set: swapped in, the old one handed back to be dropped elsewhere.
        if let Ok(mut set) = obstacles.try_recv() {
            match controller.set_obstacles(&mut set) {
                Ok(()) => {
                    let _ = out.try_send(Out::RetiredObstacles(set));
                }
                Err((given, slots)) => {
                    let _ = out.try_send(Out::RetiredObstacles(set));
                    let _ = out.try_send(Out::ObstaclesRefused { given, slots });
                }
            }
        }
        while let Ok(input) = goals.try_recv() {
            // In sim time the controller's clock is /clock: without one, say that, not that
            // states are missing (they may well be arriving).
            let Some(now) = t else {
                if matches!(input, Input::Goal { .. }) {
                    let _ = out.try_send(Out::Text(format!("goal_rejected reason={NO_CLOCK_YET}")));
                }
                continue;
            };
            let servo = match input {
                Input::Goal { waypoints, replace } => {
                    if let Err(reason) = controller.goal(&waypoints, replace) {
                        let _ = out.try_send(Out::Text(format!("goal_rejected reason={reason}")));
                    }
                    continue;
                }
                Input::Twist { twist, frame } => controller.twist(twist, frame, now),
                Input::Jog { velocities } => controller.jog(&velocities[..n], now),
                // Their events come from the next tick (a second pause has none: the service
                // answered it).
                Input::Pause => {
                    controller.pause();
                    Ok(None)
                }
                Input::Resume => {
                    controller.resume();
                    Ok(None)
                }
                Input::Cancel => {
                    controller.cancel();
                    Ok(None)
                }
            };
            match servo {
                Ok(Some(e)) => {
                    let _ = out.try_send(Out::Event(e));
                }
                Ok(None) => {}
                // Refused servo commands come at the command rate: said once per reason and
                // second (a Copy value: the text is made on the publisher thread).
                Err(e) => {
                    let repeat = refused.is_some_and(
                        |(last, at): (crate::controller::ServoError, Instant)| {
                            last == e && woke.saturating_duration_since(at) < Duration::from_secs(1)
                        },
                    );
                    if !repeat {
                        refused = Some((e, woke));
                        let _ = out.try_send(Out::ServoRefused(e));
                    }
                }
            }
        }
        let wall_fresh =
            last_state_wall.is_some_and(|a| woke.saturating_duration_since(a) <= wall_timeout);
        let event = match t {
            Some(_) if sim_clock.is_some() && !wall_fresh => {
                command.qdot.fill(0.0);
                None
            }
            Some(t) => controller.tick(t, &mut command.qdot[..n]),
            None => {
                // No /clock yet: hold still.
                command.qdot.fill(0.0);
                None
            }
        };
        // A test's forced abort (SETIK_INJECT_FAULT=abort_switch), as when the incoming
        // hierarchy fails to step.
        let forced = if abort_switches && controller.switching() {
            controller.abort_switch(StepError::NonFiniteOutput)
        } else {
            None
        };
        command_change_max = command_change_max.max(controller.command_change());
        envelope_ticks += u64::from(controller.envelope() < 1.0);
        let step_done = Instant::now();
        step_hist.record(step_done.duration_since(woke).as_secs_f64() * 1e6);
        command.q[..n].copy_from_slice(controller.q_estimate());
        command.period_s = pacer.period().as_secs_f64();
        let _ = out.try_send(Out::Command(command, step_done, state_at.take()));
        for e in [event, forced].into_iter().flatten() {
            match e {
                Event::SwitchDone => outcome = incoming.take().map(Out::Switched),
                Event::SwitchAborted(_) => {
                    outcome = incoming.take().map(Out::Aborted);
                    // The running hierarchy keeps its own rate.
                    let running = controller.running_rate_hz();
                    if running != rate_hz {
                        rate_hz = running;
                        status_every = retime(&mut pacer, rate_hz, status_rate_hz);
                    }
                }
                _ => {}
            }
            let _ = out.try_send(Out::Event(e));
        }
        flush_outcome(&out, &mut outcome);
        if let Some(r) = controller.take_retired() {
            let _ = out.try_send(Out::Retired(r));
        }
        let status = controller.status();
        if std::mem::discriminant(&status) != std::mem::discriminant(&last_status) {
            last_status = status;
            let _ = out.try_send(Out::StatusChanged(status));
        }
        if pacer.tick() % status_every == 0 {
            let desired = controller.desired_pose();
            let o = controller.output();
            let levels = o.value.len().min(MAX_LEVELS);
            let mut report = StatusReport {
                status: controller.status(),
                started: controller.started(),
                tip: o.tip,
                desired,
                levels,
                active: [false; MAX_LEVELS],
                in_band: [false; MAX_LEVELS],
                value: [f64::NAN; MAX_LEVELS],
                error: [f64::NAN; MAX_LEVELS],
                manipulability: controller.manipulability(),
                scale: o.scale,
                step_us: step_done.duration_since(woke).as_secs_f64() * 1e6,
                lateness_us_max: lateness_max,
                overruns: pacer.overruns(),
                forced: controller.forced_pass(),
                q: [f64::NAN; MAX_JOINTS],
                closest: [None; MAX_LEVELS],
                drive: controller.drive(),
                idle: controller.idle(),
                idle_null_space: controller.options().idle,
                hold: controller.hold(),
                mode: o.mode,
                modes_tried: o.modes_tried,
                in_band_count: o.in_band_count,
                operational_sigma_min: o
                    .level_min_singular_value
                    .get(controller.operational_level())
                    .copied()
                    .unwrap_or(f64::NAN),
                command_change_max,
                envelope_ticks,
                braking: controller.braking_pass(),
            };
            command_change_max = 0.0;
            envelope_ticks = 0;
            report.q[..n].copy_from_slice(controller.q_estimate());
            for (c, l) in report
                .closest
                .iter_mut()
                .zip(&controller.solver().hierarchy().levels)
            {
                if let Some(d) = l.task().as_distance() {
                    *c = d.closest();
                }
            }
            report.active[..levels].copy_from_slice(&o.active[..levels]);
            report.in_band[..levels].copy_from_slice(&o.in_band[..levels]);
            report.value[..levels].copy_from_slice(&o.value[..levels]);
            report.error[..levels].copy_from_slice(&o.error[..levels]);
            let _ = out.try_send(Out::Status(report));
            lateness_max = 0.0;
        }
        // An overrun skips the deadlines already missed instead of bursting to catch up.
        pacer.advance(Instant::now());
    }
    // Shutdown: one zero command, the timing, then let the publisher finish.
    let _ = out.send(Out::Command(
        Command::zero(command.q, command.period_s),
        Instant::now(),
        None,
    ));
    let _ = out.send(Out::Final(Box::new(LoopStats {
        lateness: lateness_hist,
        step: step_hist,
        overruns: pacer.overruns(),
        rate_hz,
        wall_s: start.elapsed().as_secs_f64(),
        cpu_percent: cpu.percent(),
    })));
    let _ = out.send(Out::Shutdown);
    controller.take_recording()
}

/// Every how many cycles the status is reported, for `status_rate_hz` at `rate_hz`.
fn status_decimation(rate_hz: f64, status_rate_hz: f64) -> u64 {
    (rate_hz / status_rate_hz).round().max(1.0) as u64
}

/// A new control rate from the current deadline on: a new series of deadlines, and the status
/// decimation that goes with it.
fn retime(pacer: &mut Pacer, rate_hz: f64, status_rate_hz: f64) -> u64 {
    pacer.set_rate(rate_hz);
    status_decimation(rate_hz, status_rate_hz)
}

/// How a switch ended must reach the parameter services: what the queue cannot take now waits in
/// `slot` for the next cycle. Never blocks the control thread.
fn flush_outcome(out: &SyncSender<Out>, slot: &mut Option<Out>) {
    if let Some(o) = slot.take() {
        if let Err(mpsc::TrySendError::Full(o)) = out.try_send(o) {
            *slot = Some(o);
        }
    }
}

/// The level names and their thresholds as text, for the diagnostics.
/// What the publisher thread shows of a hierarchy: built with it, off the control thread.
#[derive(Debug, Clone)]
pub(super) struct LevelInfo {
    pub(super) names: Vec<String>,
    pub(super) thresholds: Vec<String>,
    /// The distance levels, the bodies and the obstacles.
    pub(super) scene: Scene,
    pub(super) dof: usize,
}

/// The live obstacles as the `~/obstacles` subscription last accepted them, keyed.
pub(super) type LiveObstacles = Arc<Mutex<Vec<(String, i32, Obstacle)>>>;

pub(super) fn level_lists(cfg: &Config) -> LevelInfo {
    let levels = &cfg.hierarchy.levels;
    // The controller's joint-velocity level for jogging comes last.
    let jog = (cfg.model.dof() <= crate::task::MAX_ROWS).then_some(crate::controller::JOG_LEVEL);
    LevelInfo {
        names: levels
            .iter()
            .map(|l| l.name())
            .chain(jog)
            .map(str::to_string)
            .collect(),
        thresholds: levels
            .iter()
            .map(|l| l.thresholds().map(|t| t.to_string()).unwrap_or_default())
            .chain(jog.map(|_| String::new()))
            .collect(),
        scene: Scene::new(cfg),
        dof: cfg.model.dof(),
    }
}

type SetResult = ros2_client::parameters::raw::SetParametersResult;

/// Apply a set request to `cfg`: the new configuration with its controller hierarchy built (if
/// anything was accepted), one result per parameter (one in all for an atomic set), and the
/// accepted changes.
#[allow(clippy::type_complexity)]
fn set_parameters(
    cfg: &Config,
    changes: Vec<(String, Result<Value, String>)>,
    atomically: bool,
) -> (
    Option<(Config, Box<Prepared>)>,
    Vec<SetResult>,
    Vec<(String, Value)>,
) {
    let ok = || SetResult {
        successful: true,
        reason: String::new(),
    };
    let fail = |reason: String| SetResult {
        successful: false,
        reason,
    };
    let mut next = cfg.clone();
    let mut results = Vec::new();
    let mut changed = Vec::new();
    if atomically {
        let mut all = Vec::new();
        for (name, v) in changes {
            match v {
                Ok(v) => all.push((name, v)),
                Err(m) => return (None, vec![fail(format!("parameter {name}: {m}"))], vec![]),
            }
        }
        match next.with_parameters(&all, Phase::Running) {
            Ok(c) => {
                next = c;
                changed = all;
                results.push(ok());
            }
            Err(e) => return (None, vec![fail(e.to_string())], vec![]),
        }
    } else {
        for (name, v) in changes {
            let applied = v
                .map_err(|m| format!("parameter {name}: {m}"))
                .and_then(|v| {
                    next.with_parameters(&[(name.clone(), v.clone())], Phase::Running)
                        .map(|c| (c, v))
                        .map_err(|e| e.to_string())
                });
            match applied {
                Ok((c, v)) => {
                    next = c;
                    changed.push((name, v));
                    results.push(ok());
                }
                Err(m) => results.push(fail(m)),
            }
        }
    }
    if changed.is_empty() {
        return (None, results, changed);
    }
    let built = if next.hierarchy.levels.len() > MAX_LEVELS {
        Err(format!(
            "{} levels: the node reports at most {MAX_LEVELS}",
            next.hierarchy.levels.len()
        ))
    } else {
        Prepared::new(&next).map_err(|e| e.to_string())
    };
    match built {
        Ok(p) => (Some((next, Box::new(p))), results, changed),
        Err(m) => {
            let m = format!("the changed configuration cannot run: {m}");
            let results = results
                .into_iter()
                .map(|r| if r.successful { fail(m.clone()) } else { r })
                .collect();
            (None, results, vec![])
        }
    }
}
