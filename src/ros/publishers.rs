//! The node's publisher thread: everything the control thread hands over on its queue
//! ([`Out`]) is published, logged or dropped here, so that serialization, DDS's locks and every
//! allocation stay off the control thread. Also the command adapters ([`CommandPublisher`]),
//! the diagnostics and the exit figures.

use std::sync::mpsc::Receiver;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::markers::MarkerArray;
use super::msg::*;
use ros2_client::{MessageTypeName, QosProfile};

use super::fault::{self, maybe_panic, Fault};
use super::protocol::{
    level_lists, Command, LevelInfo, LiveObstacles, LoopStats, Out, Params, StatusReport,
    MAX_JOINTS,
};
use super::stats::{self, Histogram};
use super::{create, topic_name, LogLevel, Logger, RosError};
use crate::collision::Obstacle;
use crate::config::{Config, OutputAdapter};
use crate::controller::{Event, Hold, Status};

/// What the publisher thread publishes on.
pub(super) struct Publishers {
    pub(super) cmd: CommandPublisher,
    pub(super) ee_pose: ros2_client::Publisher<PoseStamped>,
    pub(super) diagnostics: ros2_client::Publisher<DiagnosticArray>,
    pub(super) events: ros2_client::Publisher<StringMsg>,
    pub(super) log: Logger,
    pub(super) base_frame: String,
    pub(super) node_name: String,
    /// The level names, thresholds and distance scene the diagnostics and markers show.
    pub(super) levels: LevelInfo,
    pub(super) markers: ros2_client::Publisher<MarkerArray>,
    /// The live obstacles as last accepted (for the markers and the diagnostics' names).
    pub(super) live: LiveObstacles,
    /// SCHED_FIFO priority of the thread (0: normal scheduling).
    pub(super) thread_priority: u8,
    /// The parameter services' state, to roll back after an aborted switch (none in the floor).
    pub(super) params: Option<Arc<Params>>,
    /// The FollowCartesianTrajectory action, told the events and the status (none in the
    /// floor).
    pub(super) action: Option<Arc<super::action::ActionServer>>,
}

impl Publishers {
    /// The node's publishers: the command adapter's, `~/ee_pose`, `/diagnostics`, `~/events`.
    pub(super) fn new(
        node: &mut ros2_client::Node,
        cfg: &Config,
        log: Logger,
    ) -> Result<Self, RosError> {
        // (The live obstacles are set by `run_with` once the subscription exists.)
        let reliable = QosProfile::publisher_default();
        let topic = |node: &mut ros2_client::Node, name: &str, pkg: &str, ty: &str| {
            let full = cfg.node.topic(name);
            let topic = create(
                node.create_topic(
                    &topic_name(&full)?,
                    MessageTypeName::new(pkg, ty),
                    &reliable,
                ),
                &full,
            )?;
            Ok::<_, RosError>((topic, full))
        };
        let (ee, ee_name) = topic(node, "~/ee_pose", "geometry_msgs", "PoseStamped")?;
        let (diag, diag_name) = topic(node, "/diagnostics", "diagnostic_msgs", "DiagnosticArray")?;
        let (ev, ev_name) = topic(node, "~/events", "std_msgs", "String")?;
        let (mk, mk_name) = topic(node, "~/markers", "visualization_msgs", "MarkerArray")?;
        let qos = Some(reliable.clone());
        Ok(Self {
            markers: create(node.create_publisher(&mk, qos.clone()), &mk_name)?,
            live: LiveObstacles::default(),
            ee_pose: create(node.create_publisher(&ee, qos.clone()), &ee_name)?,
            diagnostics: create(node.create_publisher(&diag, qos.clone()), &diag_name)?,
            events: create(node.create_publisher(&ev, qos), &ev_name)?,
            cmd: CommandPublisher::new(node, cfg)?,
            log,
            base_frame: cfg.model.base.clone(),
            node_name: cfg.node.name.clone(),
            levels: level_lists(cfg),
            thread_priority: cfg.node.thread_priority,
            params: None,
            action: None,
        })
    }

    /// The switch to generation `g` was aborted: the parameter services show the running
    /// configuration again, and the rollback is published on `/parameter_events`, `~/events`
    /// and `/rosout`.
    pub(super) fn roll_back(&self, g: u64) {
        let Some(p) = &self.params else { return };
        let Some(rollback) = p.state.lock().ok().and_then(|mut st| st.aborted(g)) else {
            return;
        };
        p.publish_changed(&rollback.changed);
        let list: Vec<String> = rollback
            .changed
            .iter()
            .map(|(n, v)| format!("{n}={v}"))
            .collect();
        let text = format!("parameters_rolled_back {}", list.join(" "));
        self.log.log(
            LogLevel::Error,
            &format!(
                "hierarchy switch aborted: parameters rolled back to the running ones: {}",
                list.join(", ")
            ),
        );
        let _ = self.events.publish(StringMsg { data: text });
    }

    /// The publisher thread: everything that allocates or may wait on DDS, off the control
    /// thread. It runs until [`Out::Shutdown`] or until every sender is gone.
    pub(super) fn spawn(
        mut self,
        queue: Receiver<Out>,
    ) -> Result<std::thread::JoinHandle<()>, RosError> {
        std::thread::Builder::new()
            .name("setik-publish".into())
            .spawn(move || {
                // The same priority as the control thread, whose commands it publishes: the
                // control thread reports a refusal (it would be the same one).
                let _ = super::realtime::set_fifo(self.thread_priority);
                let mut to_publish = Histogram::new();
                let mut state_to_command = Histogram::new();
                let mut pending_levels = None;
                let injected = fault::injected();
                let started = Instant::now();
                let mut trimmed = Instant::now();
                while let Ok(out) = queue.recv() {
                    if trimmed.elapsed() >= super::realtime::RELEASE_FREE_MEMORY_EVERY {
                        trimmed = Instant::now();
                        super::realtime::release_free_memory();
                    }
                    match out {
                        Out::Command(v, computed, state_at) => {
                            maybe_panic(injected, Fault::PanicPublisher, started.elapsed());
                            // After a panic elsewhere only the panic stop's zero may follow.
                            if super::panic_stop::halted() {
                                continue;
                            }
                            self.cmd.publish(&v);
                            let done = Instant::now();
                            to_publish.record(
                                done.saturating_duration_since(computed).as_secs_f64() * 1e6,
                            );
                            if let Some(at) = state_at {
                                state_to_command
                                    .record(done.saturating_duration_since(at).as_secs_f64() * 1e6);
                            }
                        }
                        Out::Final(l) => report_stats(&l, &to_publish, &state_to_command),
                        Out::Status(s) => {
                            if let Some(a) = &self.action {
                                a.status(&s);
                            }
                            self.status(&s);
                        }
                        Out::Event(e) => {
                            if let Some(a) = &self.action {
                                a.event(&e, &self.levels.names);
                            }
                            let text = e.text(&self.levels.names);
                            match e {
                                Event::SwitchDone => {
                                    if let Some(levels) = pending_levels.take() {
                                        self.levels = levels;
                                    }
                                    self.log.info(&text);
                                }
                                Event::SwitchAborted(_) => {
                                    pending_levels = None;
                                    self.log.log(LogLevel::Error, &text);
                                }
                                _ => self.log.info(&text),
                            }
                            let _ = self.events.publish(StringMsg { data: text });
                        }
                        Out::Text(t) => {
                            self.log.warn(&t);
                            let _ = self.events.publish(StringMsg { data: t });
                        }
                        Out::ServoRefused(e) => {
                            let t = format!("servo_rejected reason={e}");
                            self.log.warn(&t);
                            let _ = self.events.publish(StringMsg { data: t });
                        }
                        Out::Levels(l) => pending_levels = Some(*l),
                        Out::Switched(g) => {
                            if let Some(p) = &self.params {
                                if let Ok(mut st) = p.state.lock() {
                                    st.switched(g);
                                }
                            }
                        }
                        Out::Aborted(g) => self.roll_back(g),
                        Out::Retired(_) | Out::RetiredObstacles(_) | Out::RetiredPoints(_) => {}
                        Out::ObstaclesRefused { given, slots } => {
                            let t = format!("obstacles_refused reason={given} obstacles, the running hierarchy has {slots} slots (collision.max_obstacles); the previous obstacle set is kept");
                            self.log.warn(&t);
                            let _ = self.events.publish(StringMsg { data: t });
                        }
                        Out::StatusChanged(st) => {
                            let (severity, text) = status_text(&st);
                            let level = match (st, severity) {
                                (Status::SolverError(_), _) => LogLevel::Error,
                                (_, 2) => LogLevel::Warn,
                                _ => LogLevel::Info,
                            };
                            self.log.log(level, &format!("controller: {text}"));
                        }
                        Out::Shutdown => {
                            // The zero command went before; give DDS a moment to send it
                            // reliably.
                            std::thread::sleep(Duration::from_millis(100));
                            break;
                        }
                    }
                }
            })
            .map_err(|e| RosError::create("publisher thread", e.to_string()))
    }

    /// `~/ee_pose` (once the pose is known) and `/diagnostics`.
    fn status(&mut self, s: &StatusReport) {
        let stamp = Time::now();
        if s.started {
            let _ = self.ee_pose.publish(PoseStamped {
                header: Header {
                    stamp,
                    frame_id: self.base_frame.clone(),
                },
                pose: Pose::from_isometry(&s.tip),
            });
        }
        let live = self.live.lock().map(|l| l.clone()).unwrap_or_default();
        let info = &mut self.levels;
        let _ = self
            .diagnostics
            .publish(diagnostics(&self.node_name, s, info, &live, stamp));
        if !info.scene.is_empty() {
            let header = Header {
                stamp,
                frame_id: self.base_frame.clone(),
            };
            let n = info.dof;
            let m =
                info.scene
                    .markers(&s.q[..n], &s.active, &s.in_band, &s.closest, &live, &header);
            let _ = self.markers.publish(m);
        }
    }
}

/// Print the timing at exit (stderr) and write it to `$SETIK_STATS_JSON` if set.
fn report_stats(l: &LoopStats, to_publish: &Histogram, state_to_command: &Histogram) {
    let cpu = l.cpu_percent;
    let (rss, peak) = stats::rss_mb();
    eprintln!(
        "setik: {:.0} Hz for {:.1} s: loop lateness p50 {:.0} µs p99 {:.0} µs p99.9 {:.0} µs ({} overruns); step p50 {:.1} µs p99 {:.1} µs; \
         compute→publish p50 {:.0} µs p99 {:.0} µs; state→command p50 {:.0} µs p99 {:.0} µs; CPU {:.1} % of a core; RSS {:.1} MB (peak {:.1} MB)",
        l.rate_hz,
        l.wall_s,
        l.lateness.percentile(0.5),
        l.lateness.percentile(0.99),
        l.lateness.percentile(0.999),
        l.overruns,
        l.step.percentile(0.5),
        l.step.percentile(0.99),
        to_publish.percentile(0.5),
        to_publish.percentile(0.99),
        state_to_command.percentile(0.5),
        state_to_command.percentile(0.99),
        cpu,
        rss,
        peak
    );
    if let Ok(path) = std::env::var("SETIK_STATS_JSON") {
        let json = format!(
            "{{\"rate_hz\":{},\"wall_s\":{:.3},\"overruns\":{},\"loop_lateness\":{},\"step\":{},\"compute_to_publish\":{},\"state_to_command\":{},\"cpu_percent\":{:.2},\"rss_mb\":{:.2},\"rss_peak_mb\":{:.2}}}\n",
            l.rate_hz,
            l.wall_s,
            l.overruns,
            l.lateness.json(),
            l.step.json(),
            to_publish.json(),
            state_to_command.json(),
            cpu,
            rss,
            peak
        );
        let _ = std::fs::write(path, json);
    }
}

/// What a status means: its diagnostic level (0 OK, 1 WARN, 2 ERROR) and a sentence, for
/// `/diagnostics` and for the log line when it changes.
fn status_text(status: &Status) -> (u8, String) {
    match status {
        Status::Running => (0, "running".to_string()),
        Status::WaitingForState => (1, "waiting for joint states: zero command".to_string()),
        Status::StaleState { age_s } => (
            2,
            format!(
                "joint states stale ({:.0} ms old): zero command",
                age_s * 1e3
            ),
        ),
        Status::BadState(e) => (2, format!("joint state refused ({e}): zero command")),
        Status::SolverError(e) => (2, format!("solver error ({e}): zero command")),
    }
}

fn diagnostics(
    node: &str,
    s: &StatusReport,
    info: &LevelInfo,
    live: &[(String, i32, Obstacle)],
    stamp: Time,
) -> DiagnosticArray {
    let names = &info.names;
    // Bodies already inside something (a start in collision, or a live obstacle dropped onto
    // the arm): reported, while the distance task pushes them out along the normal.
    let inside: Vec<String> = (0..s.levels)
        .filter_map(|k| {
            let c = s.closest[k].filter(|c| c.distance < 0.0)?;
            let (body, other) = info.scene.witness(k, &c, live)?;
            Some(format!(
                "{}: {body} inside {other} by {:.4} m",
                names.get(k).map_or("?", String::as_str),
                -c.distance
            ))
        })
        .collect();
    let (level, mut message) = status_text(&s.status);
    let level = if inside.is_empty() {
        level
    } else {
        message = format!("{message}; in collision: {}", inside.join("; "));
        level.max(1)
    };
    let p = s.tip.translation.vector;
    let d = s.desired.translation.vector;
    let mut status = vec![DiagnosticStatus {
        level,
        name: format!("{node}: controller"),
        message,
        hardware_id: String::new(),
        values: vec![
            kv(
                "watchdog",
                if s.status.is_safe_stop() {
                    "tripped".into()
                } else {
                    "ok".into()
                },
            ),
            kv("drive", s.drive.name().to_string()),
            kv("hold", hold_text(&s.hold, names)),
            kv("idle", s.idle.to_string()),
            kv("idle_null_space", idle_text(s.idle_null_space)),
            kv("mode", format!("{:#b}", s.mode)),
            kv("modes_tried", s.modes_tried.to_string()),
            kv("in_band", s.in_band_count.to_string()),
            kv(
                "operational_sigma_min",
                format!("{:.6}", s.operational_sigma_min),
            ),
            kv(
                "command_change_max_rad_s",
                format!("{:.6}", s.command_change_max),
            ),
            kv("manipulability", format!("{:.6}", s.manipulability)),
            kv("velocity_scale", format!("{:.4}", s.scale)),
            kv("tracking_error_m", format!("{:.6}", (d - p).norm())),
            kv("step_us", format!("{:.1}", s.step_us)),
            kv("loop_lateness_max_us", format!("{:.1}", s.lateness_us_max)),
            kv("overruns", s.overruns.to_string()),
            kv(
                "penetration",
                if inside.is_empty() {
                    "none".to_string()
                } else {
                    inside.join("; ")
                },
            ),
            kv("braking_envelope_ticks", s.envelope_ticks.to_string()),
            kv(
                "braking_pass",
                s.braking.map_or_else(
                    || "none".to_string(),
                    |b| {
                        format!(
                            "{} inside its braking distance: up to {:.3e} past its safety threshold",
                            names.get(b.level).map_or("?", String::as_str),
                            b.predicted_past
                        )
                    },
                ),
            ),
            kv(
                "forced_pass",
                s.forced.map_or_else(
                    || "none".to_string(),
                    |f| {
                        let name = |k: usize| names.get(k).map_or("?", String::as_str);
                        format!(
                            "{} past its safety threshold by {:.3e}, forced by {}",
                            name(f.level),
                            f.past,
                            name(f.by)
                        )
                    },
                ),
            ),
        ],
    }];
    for (k, name) in names.iter().enumerate().take(s.levels) {
        status.push(task_status(node, k, name, s, info, live));
    }
    DiagnosticArray {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        status,
    }
}

/// One key and value of a diagnostic status.
fn kv(key: &str, value: String) -> KeyValue {
    KeyValue {
        key: key.to_string(),
        value,
    }
}

/// Level `k`'s status: active or not, its value, error, band and thresholds, and for a
/// distance level its closest pair.
fn task_status(
    node: &str,
    k: usize,
    name: &str,
    s: &StatusReport,
    info: &LevelInfo,
    live: &[(String, i32, Obstacle)],
) -> DiagnosticStatus {
    let mut values = vec![
        kv(
            "value",
            format!("{:.6}", s.value.get(k).copied().unwrap_or(f64::NAN)),
        ),
        kv(
            "error",
            format!("{:.6}", s.error.get(k).copied().unwrap_or(f64::NAN)),
        ),
        kv(
            "in_band",
            s.in_band.get(k).copied().unwrap_or(false).to_string(),
        ),
        kv(
            "thresholds",
            info.thresholds.get(k).cloned().unwrap_or_default(),
        ),
    ];
    match s.closest.get(k).copied().flatten() {
        Some(c) => {
            if let Some((body, other)) = info.scene.witness(k, &c, live) {
                values.push(kv("distance_m", format!("{:.6}", c.distance)));
                values.push(kv("witness_link", body));
                values.push(kv("closest_to", other));
            }
        }
        // No pair this cycle: no obstacle, or every one beyond the broad phase's reach
        // (src/task/distance.rs), said as such rather than a distance from an earlier cycle.
        None if info.scene.is_distance(k) => {
            values.push(kv("distance_m", "none".to_string()));
            values.push(kv("closest_to", "nothing within reach".to_string()));
        }
        None => {}
    }
    DiagnosticStatus {
        level: 0,
        name: format!("{node}: task {name}"),
        message: if s.active.get(k).copied().unwrap_or(false) {
            "active".into()
        } else {
            "inactive".into()
        },
        hardware_id: String::new(),
        values,
    }
}

/// What the twins do while nothing drives, as `/diagnostics` says it.
fn idle_text(idle: crate::config::IdleNullSpace) -> String {
    match idle {
        crate::config::IdleNullSpace::Hold => "hold: at rest the twins stop".into(),
        crate::config::IdleNullSpace::Optimize { speed } => {
            format!("optimize: at rest the twins move the arm at up to {speed} rad/s")
        }
    }
}

/// Why the arm is held, for `/diagnostics`: none, paused, blocked by <task>, command timeout,
/// or the zero command's reason (stale state, …).
fn hold_text(h: &Hold, names: &[String]) -> String {
    match h {
        Hold::None => "none".into(),
        Hold::Paused => "paused".into(),
        Hold::Blocked { level } => format!(
            "blocked by {}",
            names.get(*level).map_or("?", String::as_str)
        ),
        Hold::CommandTimeout => "command timeout".into(),
        Hold::Status(st) => status_text(st).1,
    }
}

/// The trajectory output of one command, for joint_trajectory_controller: the next point, one
/// period T ahead at the commanded velocity, and a last point at rest 3T ahead, reached by a
/// linear deceleration (so at q + 2q̇T). Jazzy's controller refuses a trajectory that ends
/// moving, and with this one it stops the arm 3T after the last message when messages stop.
/// The header stamp is zero: each message starts when received. Before the first state (no
/// positions known) it is a single point at rest, which the controller reaches from where it is.
fn trajectory_command(c: &Command, joints: &[usize], joint_names: Vec<String>) -> JointTrajectory {
    let t = c.period_s;
    let known = joints.iter().all(|&j| c.q[j].is_finite());
    let point = |positions: Vec<f64>, velocities: Vec<f64>, at: f64| JointTrajectoryPoint {
        positions,
        velocities,
        accelerations: Vec::new(),
        effort: Vec::new(),
        time_from_start: RosDuration::from_secs_f64(at),
    };
    let at_rest = vec![0.0; joints.len()];
    let points = if known {
        vec![
            point(
                joints.iter().map(|&j| c.q[j] + c.qdot[j] * t).collect(),
                joints.iter().map(|&j| c.qdot[j]).collect(),
                t,
            ),
            point(
                joints
                    .iter()
                    .map(|&j| c.q[j] + 2.0 * c.qdot[j] * t)
                    .collect(),
                at_rest,
                3.0 * t,
            ),
        ]
    } else {
        Vec::new()
    };
    JointTrajectory {
        header: Header::default(),
        joint_names,
        points,
    }
}

/// The output adapter's publisher.
pub(super) enum CommandPublisher {
    Multi(ros2_client::Publisher<Float64MultiArray>, Vec<usize>, usize),
    Kinova(ros2_client::Publisher<KinovaJointVelocity>, Vec<usize>),
    Joint(ros2_client::Publisher<JointState>, Vec<usize>, Vec<String>),
    Trajectory(
        ros2_client::Publisher<JointTrajectory>,
        Vec<usize>,
        Vec<String>,
    ),
}

impl CommandPublisher {
    pub(super) fn new(node: &mut ros2_client::Node, cfg: &Config) -> Result<Self, RosError> {
        let qos = QosProfile::publisher_default();
        let full = cfg.node.topic(&cfg.node.command_topic);
        let joints = cfg.node.command_joints.clone();
        let names: Vec<String> = joints
            .iter()
            .map(|&j| cfg.model.joints[j].name.clone())
            .collect();
        let t = |node: &mut ros2_client::Node, pkg: &str, ty: &str| {
            create(
                node.create_topic(&topic_name(&full)?, MessageTypeName::new(pkg, ty), &qos),
                &full,
            )
        };
        Ok(match cfg.node.output {
            OutputAdapter::Float64MultiArray => {
                let topic = t(node, "std_msgs", "Float64MultiArray")?;
                Self::Multi(
                    create(node.create_publisher(&topic, Some(qos.clone())), &full)?,
                    joints,
                    cfg.node.extra_zero_entries,
                )
            }
            OutputAdapter::KinovaJointVelocity => {
                let topic = t(node, "kinova_msgs", "JointVelocity")?;
                Self::Kinova(
                    create(node.create_publisher(&topic, Some(qos.clone())), &full)?,
                    joints,
                )
            }
            OutputAdapter::JointState => {
                let topic = t(node, "sensor_msgs", "JointState")?;
                Self::Joint(
                    create(node.create_publisher(&topic, Some(qos.clone())), &full)?,
                    joints,
                    names,
                )
            }
            OutputAdapter::JointTrajectory => {
                let topic = t(node, "trajectory_msgs", "JointTrajectory")?;
                Self::Trajectory(
                    create(node.create_publisher(&topic, Some(qos.clone())), &full)?,
                    joints,
                    names,
                )
            }
        })
    }

    /// What stops the arm now, without knowing where it is (the panic stop): a zero velocity,
    /// or for the trajectory output an empty trajectory, on which joint_trajectory_controller
    /// stops and holds its position.
    pub(super) fn publish_stop(&self) {
        match self {
            Self::Trajectory(p, _, names) => {
                let _ = p.publish(JointTrajectory {
                    header: Header::default(),
                    joint_names: names.clone(),
                    points: Vec::new(),
                });
            }
            _ => self.publish(&Command::zero([f64::NAN; MAX_JOINTS], 0.0)),
        }
    }

    pub(super) fn publish(&self, c: &Command) {
        let qdot = &c.qdot;
        match self {
            Self::Multi(p, joints, extra) => {
                let mut data: Vec<f64> = joints.iter().map(|&j| qdot[j]).collect();
                data.extend(std::iter::repeat_n(0.0, *extra));
                let _ = p.publish(Float64MultiArray {
                    layout: MultiArrayLayout::default(),
                    data,
                });
            }
            Self::Kinova(p, j) => {
                // The kinova driver takes deg/s.
                let d = |i: usize| qdot[j[i]].to_degrees() as f32;
                let _ = p.publish(KinovaJointVelocity {
                    joint1: d(0),
                    joint2: d(1),
                    joint3: d(2),
                    joint4: d(3),
                    joint5: d(4),
                    joint6: d(5),
                    joint7: d(6),
                });
            }
            Self::Joint(p, joints, names) => {
                let _ = p.publish(JointState {
                    header: Header {
                        stamp: Time::now(),
                        frame_id: String::new(),
                    },
                    name: names.clone(),
                    position: Vec::new(),
                    velocity: joints.iter().map(|&j| qdot[j]).collect(),
                    effort: Vec::new(),
                });
            }
            Self::Trajectory(p, joints, names) => {
                let _ = p.publish(trajectory_command(c, joints, names.clone()));
            }
        }
    }
}
