//! `setik run`: the `ik_controller` node.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::StreamExt;
use nalgebra::{Isometry3, Quaternion as NQuaternion, Translation3, UnitQuaternion};
use ros2_client::{Context, MessageTypeName, QosProfile, Subscription};

use super::control::{ControlLoop, Wiring};
use super::fault::{self, maybe_panic, Fault};
use super::inputs::{self, Input, InputError};
use super::markers::MarkerArray;
use super::msg::*;
use super::param_state::ParamState;
use super::params as srv;
use super::protocol::{level_lists, Command, Latest, LiveObstacles, Out, Params, INPUT_QUEUE};
use super::publishers::{CommandPublisher, Publishers};
use super::stats;
use super::{create, topic_name, Logger, RosError};
use crate::collision::{ObstacleSet, ObstacleTable};
use crate::config::params::{Phase, Value};
use crate::config::Config;
use crate::controller::record::Recording;
use crate::controller::{Controller, Prepared};

pub use super::protocol::{MAX_JOINTS, MAX_LEVELS};

/// The node's name.
pub const NODE_NAME: &str = "ik_controller";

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

    /// The input for the control thread (none when there is nothing to do) and the answer,
    /// given and updating whether the node is `paused`.
    fn answer(self, paused: &AtomicBool) -> (Option<Input>, &'static str) {
        match self {
            Trigger::Pause if paused.swap(true, Ordering::SeqCst) => (None, "already paused"),
            Trigger::Pause => (
                Some(Input::Pause),
                "pausing: the reference decelerates to rest and holds; the queue is kept",
            ),
            Trigger::Resume if !paused.swap(false, Ordering::SeqCst) => (None, "not paused"),
            Trigger::Resume => (Some(Input::Resume), "resumed"),
            Trigger::Cancel if paused.load(Ordering::SeqCst) => (
                Some(Input::Cancel),
                "cancelled: the queue and the servo command are dropped; still paused (call ~/resume)",
            ),
            Trigger::Cancel => (
                Some(Input::Cancel),
                "cancelled: the queue and the servo command are dropped; holding",
            ),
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
        .ok_or(RosError::NoRecording)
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
    check_fits(&cfg)?;
    // What the node reads is bounded by this configuration's limits while it is decoded.
    super::bounded::set(&cfg.node.wire);
    // Pinned first, so that the threads created from here on inherit it.
    super::realtime::pin_process(&cfg.node.cpu_affinity)?;
    let mut node = super::spawn_node(&context, &cfg.node.namespace, &cfg.node.name, true)?;
    let subscriptions = Subscriptions::new(&mut node, &cfg)?;
    let log = Logger::new(&node, &cfg.node.log_level);
    super::robot_description::watch(&mut node, &cfg, log.clone())?;
    if cfg.node.lock_memory {
        if let Err(e) = super::realtime::lock_memory() {
            log.warn(&e.to_string());
        }
    }
    let events_topic = context.get_parameter_events_topic();
    let param_events = create(
        node.create_publisher(&events_topic, None),
        "/parameter_events",
    )?;
    super::acknowledge_own(&mut node, &events_topic, &context.get_rosout_topic())?;

    // Bounded: the slots are allocated here, so the control thread never frees a block of an
    // unbounded channel as it receives.
    let (input_tx, input_rx) = mpsc::sync_channel::<Input>(INPUT_QUEUE);
    let (out_tx, out_rx) = mpsc::sync_channel::<Out>(64);
    let (obstacles_tx, obstacles_rx) = mpsc::channel::<Box<ObstacleSet>>();
    let (switch_tx, switch_rx) = mpsc::channel::<(u64, Box<Prepared>)>();
    let params = Arc::new(Params {
        state: Mutex::new(ParamState::new(cfg.clone())),
        events: param_events,
        node_fqn: node.fully_qualified_name(),
    });
    let mut publishers = Publishers::new(&mut node, &cfg, log.clone())?;
    publishers.params = Some(params.clone());
    let live = publishers.live.clone();
    if stop_on_panic {
        // A writer of its own for the zero command, so that it does not depend on the
        // publisher thread being alive.
        let stop = CommandPublisher::new(&mut node, &cfg)?;
        super::panic_stop::install(move || stop.publish_stop(), log.clone())?;
    }

    spawn_parameter_services(
        &mut node,
        params.clone(),
        out_tx.clone(),
        switch_tx,
        log.clone(),
    )?;
    let latest = Arc::new(Mutex::new(Latest::none()));
    let index = joint_index(&cfg);
    spawn_joint_states(
        subscriptions.joint_states,
        latest.clone(),
        index.clone(),
        out_tx.clone(),
    );
    let frames = super::tf::Resolver::new(&cfg.model.base)
        .with_limits(cfg.node.wire.tf_frames, cfg.node.wire.tf_stamps)
        .with_arm(&cfg.model, latest.clone());
    super::tf::spawn_listener(&mut node, &frames, log.clone())?;
    let sim_clock = subscriptions.clock.map(spawn_sim_clock);
    // The action hears the controller's events on the publisher thread: made before it.
    let sink = super::action::GoalSink {
        frames: frames.clone(),
        joints: index.clone(),
        params,
        inputs: input_tx.clone(),
        sim_clock: sim_clock.clone(),
        max_points: cfg.node.wire.path_poses,
    };
    publishers.action = Some(super::action::ActionServer::spawn(
        &mut node,
        &context.domain_participant(),
        &cfg,
        sink,
        log.clone(),
    )?);
    let publisher = publishers.spawn(out_rx)?;
    spawn_input_readers(
        subscriptions.inputs,
        &cfg,
        &frames,
        (&index, &input_tx, &out_tx),
    );
    spawn_trigger_services(&mut node, &input_tx)?;
    spawn_live_obstacles(
        subscriptions.obstacles,
        &cfg,
        &frames,
        live,
        (obstacles_tx, out_tx.clone()),
    );

    let controller = match record {
        None => Controller::new(&cfg),
        Some(ticks) => Controller::recorded(&cfg, ticks),
    }?;
    log.info(&format!(
        "{} joints, {} levels, {} Hz; commands on {} ({})",
        cfg.model.dof(),
        cfg.hierarchy.levels.len(),
        cfg.timing.rate_hz,
        cfg.node.topic(&cfg.node.command_topic),
        cfg.node.output.name()
    ));
    let stop = Arc::new(AtomicBool::new(false));
    let wiring = Wiring {
        latest,
        inputs: input_rx,
        obstacles: obstacles_rx,
        switches: switch_rx,
        out: out_tx,
        stop: stop.clone(),
        sim_clock,
    };
    let control = ControlLoop::new(controller, wiring, cfg.node.status_rate_hz);
    let control = spawn_control(control, cfg.node.thread_priority, log.clone())?;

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

/// What the node's fixed-size reports can carry.
fn check_fits(cfg: &Config) -> Result<(), RosError> {
    let joints = cfg.model.dof();
    let entries = cfg.node.command_joints.len() + cfg.node.extra_zero_entries;
    if joints > MAX_JOINTS || entries > MAX_JOINTS {
        return Err(RosError::invalid(
            format!("{joints} joints, {entries} command entries"),
            format!("at most {MAX_JOINTS} joints per command"),
        ));
    }
    // The controller appends its joint-velocity level for jogging.
    if cfg.hierarchy.levels.len() + 1 > MAX_LEVELS {
        return Err(RosError::invalid(
            format!("{} levels", cfg.hierarchy.levels.len()),
            format!(
                "the node reports at most {} (and adds one for jogging)",
                MAX_LEVELS - 1
            ),
        ));
    }
    Ok(())
}

/// The node's subscriptions, made in one place: each topic beside its type and QoS.
struct Subscriptions {
    joint_states: Subscription<JointState>,
    inputs: InputSubscriptions,
    obstacles: Subscription<MarkerArray>,
    /// With `use_sim_time` only.
    clock: Option<Subscription<Clock>>,
}

/// What becomes the control thread's [`Input`]s.
struct InputSubscriptions {
    waypoint: Subscription<PoseStamped>,
    path: Subscription<PoseArray>,
    twist: Subscription<TwistStamped>,
    jog: Subscription<JointJog>,
    pose_target: Subscription<PoseStamped>,
}

impl Subscriptions {
    fn new(node: &mut ros2_client::Node, cfg: &Config) -> Result<Self, RosError> {
        let reliable = QosProfile::publisher_default();
        // Best effort, keep last 1: matches reliable and best-effort publishers both, where
        // only the latest value matters (joint states, /clock) or where the publishers are
        // either (MoveIt Servo's commands, joysticks).
        let sensor = QosProfile::subscription_default();
        let n = &cfg.node;
        Ok(Self {
            joint_states: subscribe(
                node,
                cfg,
                &n.joint_states_topic,
                ("sensor_msgs", "JointState"),
                &sensor,
            )?,
            inputs: InputSubscriptions {
                waypoint: subscribe(
                    node,
                    cfg,
                    "~/waypoint",
                    ("geometry_msgs", "PoseStamped"),
                    &reliable,
                )?,
                path: subscribe(
                    node,
                    cfg,
                    "~/path",
                    ("geometry_msgs", "PoseArray"),
                    &reliable,
                )?,
                twist: subscribe(
                    node,
                    cfg,
                    "~/delta_twist_cmds",
                    ("geometry_msgs", "TwistStamped"),
                    &sensor,
                )?,
                jog: subscribe(
                    node,
                    cfg,
                    "~/delta_joint_cmds",
                    ("control_msgs", "JointJog"),
                    &sensor,
                )?,
                pose_target: subscribe(
                    node,
                    cfg,
                    "~/pose_target_cmds",
                    ("geometry_msgs", "PoseStamped"),
                    &sensor,
                )?,
            },
            obstacles: subscribe(
                node,
                cfg,
                "~/obstacles",
                ("visualization_msgs", "MarkerArray"),
                &reliable,
            )?,
            clock: if n.use_sim_time {
                let clock = ("rosgraph_msgs", "Clock");
                Some(subscribe(node, cfg, "/clock", clock, &sensor)?)
            } else {
                None
            },
        })
    }
}

/// A subscription to `name` (resolved in the node's namespace), of type `pkg/msg/ty`.
fn subscribe<T: 'static>(
    node: &mut ros2_client::Node,
    cfg: &Config,
    name: &str,
    (pkg, ty): (&str, &str),
    qos: &QosProfile,
) -> Result<Subscription<T>, RosError> {
    let full = cfg.node.topic(name);
    let topic = create(
        node.create_topic(&topic_name(&full)?, MessageTypeName::new(pkg, ty), qos),
        &full,
    )?;
    create(
        node.create_subscription::<T>(&topic, Some(qos.clone())),
        &format!("{full} subscription"),
    )
}

/// Parameter services: answered on tokio from the configuration they own; an accepted change
/// is validated and its solver built here, and only swapped in by the control thread.
fn spawn_parameter_services(
    node: &mut ros2_client::Node,
    params: Arc<Params>,
    out_tx: SyncSender<Out>,
    switch_tx: mpsc::Sender<(u64, Box<Prepared>)>,
    log: Logger,
) -> Result<(), RosError> {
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
                let (next, results, changed) = set_parameters(state.view(), changes, atomically);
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
    srv::spawn_servers(node, handler)
}

/// The chain's joints by name: model order.
fn joint_index(cfg: &Config) -> HashMap<String, usize> {
    cfg.model
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.clone(), i))
        .collect()
}

/// Joint states → the latest-value slot, matched by name (extra names such as fingers
/// ignored).
fn spawn_joint_states(
    sub: Subscription<JointState>,
    latest: Arc<Mutex<Latest>>,
    index: HashMap<String, usize>,
    out_tx: SyncSender<Out>,
) {
    let injected = fault::injected();
    let started = Instant::now();
    tokio::spawn(async move {
        let mut stream = std::pin::pin!(sub.async_stream());
        let mut said = None::<Instant>;
        while let Some(r) = stream.next().await {
            let m = match r {
                Ok((m, _)) => m,
                Err(e) => {
                    // Dropped: the watchdog stops the arm if no good state follows. Said at most
                    // once a second (a driver sends 100 a second).
                    if said.is_none_or(|at| at.elapsed() >= Duration::from_secs(1)) {
                        said = Some(Instant::now());
                        let _ = out_tx.try_send(Out::Text(format!(
                            "joint_state_refused reason={}",
                            super::bounded::undecodable(&e)
                        )));
                    }
                    continue;
                }
            };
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

/// Goals and servo commands → validated inputs; refusals reported on `~/events`, the queue
/// unchanged.
fn spawn_input_readers(
    subs: InputSubscriptions,
    cfg: &Config,
    frames: &super::tf::Resolver,
    (index, input_tx, out_tx): (
        &HashMap<String, usize>,
        &SyncSender<Input>,
        &SyncSender<Out>,
    ),
) {
    // A refusal's text goes to `~/events` through the publisher thread, never waiting.
    let refuse = || {
        let out_tx = out_tx.clone();
        move |text: String| {
            let _ = out_tx.try_send(Out::Text(text));
        }
    };
    {
        let frames = frames.clone();
        inputs::spawn_reader(
            subs.waypoint,
            "~/waypoint",
            "goal_rejected",
            input_tx.clone(),
            refuse(),
            move |m: &PoseStamped| {
                let h = &m.header;
                Ok(Input::Goal {
                    waypoints: vec![inputs::goal_pose_in(
                        &frames,
                        &h.frame_id,
                        &h.stamp,
                        &m.pose,
                    )?],
                    replace: false,
                })
            },
        );
    }
    {
        let frames = frames.clone();
        inputs::spawn_reader(
            subs.path,
            "~/path",
            "goal_rejected",
            input_tx.clone(),
            refuse(),
            move |m: &PoseArray| {
                let waypoints = m
                    .poses
                    .iter()
                    .enumerate()
                    .map(|(index, p)| {
                        let h = &m.header;
                        inputs::goal_pose_in(&frames, &h.frame_id, &h.stamp, p).map_err(|e| {
                            InputError::PathPose {
                                index,
                                error: Box::new(e),
                            }
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(Input::Goal {
                    waypoints,
                    replace: true,
                })
            },
        );
    }
    {
        let frames = frames.clone();
        inputs::spawn_reader(
            subs.pose_target,
            "~/pose_target_cmds",
            "servo_rejected",
            input_tx.clone(),
            refuse(),
            move |m: &PoseStamped| {
                let h = &m.header;
                inputs::pose_target_command(&frames, &h.frame_id, &h.stamp, &m.pose)
            },
        );
    }
    let tip = cfg.model.tip.clone();
    let base = cfg.model.base.clone();
    let held = inputs::HeldTwist::default();
    inputs::spawn_reframer(
        held.clone(),
        frames.clone(),
        input_tx.clone(),
        std::time::Duration::from_secs_f64(1.0 / cfg.node.status_rate_hz),
        std::time::Duration::from_secs_f64(cfg.node.incoming_command_timeout_s),
    );
    let frames = frames.clone();
    inputs::spawn_reader(
        subs.twist,
        "~/delta_twist_cmds",
        "servo_rejected",
        input_tx.clone(),
        refuse(),
        move |m: &TwistStamped| {
            let input = inputs::twist_command(m, &frames, &tip)?;
            held.note(m, &base, &tip);
            Ok(input)
        },
    );
    let index = index.clone();
    inputs::spawn_reader(
        subs.jog,
        "~/delta_joint_cmds",
        "servo_rejected",
        input_tx.clone(),
        refuse(),
        move |m: &JointJog| inputs::jog_command(m, &index),
    );
}

/// `~/pause`, `~/resume`, `~/cancel` (std_srvs/Trigger), answered here; the control thread
/// acts. Only these services pause and resume, so the answer to a pause while paused is known
/// here (success, "already paused"), without waiting on the control thread.
fn spawn_trigger_services(
    node: &mut ros2_client::Node,
    input_tx: &SyncSender<Input>,
) -> Result<(), RosError> {
    let paused = Arc::new(AtomicBool::new(false));
    for service in [Trigger::Pause, Trigger::Resume, Trigger::Cancel] {
        let (input_tx, paused) = (input_tx.clone(), paused.clone());
        let handler: srv::RawHandler = Arc::new(move |payload: &[u8]| {
            let (format, _) = srv::decode::<TriggerRequest>(payload).ok()?;
            let (input, message) = service.answer(&paused);
            let refused = input.and_then(|i| match input_tx.try_send(i) {
                Ok(()) => None,
                Err(mpsc::TrySendError::Full(_)) => {
                    Some("the control thread's input queue is full: call again")
                }
                Err(mpsc::TrySendError::Disconnected(_)) => Some("the control thread has stopped"),
            });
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
        srv::spawn_raw_server(node, service.name(), ("std_srvs", "Trigger"), handler)?;
    }
    Ok(())
}

/// Live obstacles: parsed and applied here, all or nothing; the control thread only swaps the
/// prepared set in. A refused message leaves the previous set, and says why.
fn spawn_live_obstacles(
    sub: Subscription<MarkerArray>,
    cfg: &Config,
    frames: &super::tf::Resolver,
    live: LiveObstacles,
    (obstacles_tx, out_tx): (mpsc::Sender<Box<ObstacleSet>>, SyncSender<Out>),
) {
    let frames = frames.clone();
    let max = cfg.collision.max_obstacles;
    let uses_live = cfg.hierarchy.takes_live_obstacles();
    tokio::spawn(async move {
        let mut table = ObstacleTable::new(max);
        let mut stream = std::pin::pin!(sub.async_stream());
        while let Some(r) = stream.next().await {
            let refuse = |reason: String| {
                let _ = out_tx.try_send(Out::Text(format!(
                    "obstacles_refused topic=~/obstacles reason={reason}; the previous obstacle set is kept"
                )));
            };
            let m = match r {
                Ok((m, _)) => m,
                Err(e) => {
                    refuse(super::bounded::undecodable(&e));
                    continue;
                }
            };
            if !uses_live {
                refuse("no obstacle_distance task with live obstacles in the hierarchy".into());
                continue;
            }
            for marker in &m.markers {
                frames
                    .settle(&marker.header.frame_id, &marker.header.stamp)
                    .await;
            }
            let place = |h: &super::msg::Header| {
                frames
                    .base_from(&h.frame_id, &h.stamp)
                    .map_err(|e| e.to_string())
            };
            let applied = super::markers::obstacle_updates(&m, place)
                .map_err(|e| e.to_string())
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

/// Sim time: /clock (rosgraph_msgs/Clock) → an atomic f64 of seconds; NaN until the first.
/// ros2-client's own use_sim_time subscribes builtin_interfaces/Time, which no simulator or
/// `ros2 bag play --clock` publishes, so it never matches: this is the working one.
fn spawn_sim_clock(sub: Subscription<Clock>) -> Arc<AtomicU64> {
    let clock = Arc::new(AtomicU64::new(f64::NAN.to_bits()));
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
    clock
}

/// The control thread, at `priority` (SCHED_FIFO; 0: normal scheduling).
fn spawn_control(
    control: ControlLoop,
    priority: u8,
    log: Logger,
) -> Result<std::thread::JoinHandle<Option<Box<Recording>>>, RosError> {
    std::thread::Builder::new()
        .name("setik-control".into())
        .spawn(move || {
            // At setup, before the loop: the warning allocates.
            if let Err(e) = super::realtime::set_fifo(priority) {
                log.warn(&e.to_string());
            }
            control.run()
        })
        .map_err(|e| RosError::create("control thread", e.to_string()))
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
            log.warn(&e.to_string());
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
        .map_err(|e| RosError::create("publish floor loop", e.to_string()))?;
    let measured = tokio::task::spawn_blocking(move || control.join())
        .await
        .map_err(|e| RosError::create("publish floor loop", e.to_string()))?
        .map_err(|_| RosError::create("publish floor loop", "ended abnormally"))??;
    drop(node);
    Ok(measured)
}

type SetResult = ros2_client::parameters::raw::SetParametersResult;

/// Apply a set request to `cfg`: the new configuration with its controller hierarchy built (if
/// anything was accepted), one result per parameter (one in all for an atomic set), and the
/// accepted changes.
#[allow(clippy::type_complexity)]
fn set_parameters(
    cfg: &Config,
    changes: Vec<(String, Result<Value, super::params::UnsupportedValue>)>,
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
