//! `setik loopback`: a kinematic stand-in for the arm. It subscribes to the configured output
//! adapter's command topic (converting units), integrates with the URDF's velocity and position
//! limits ([`crate::sim::Integrator`]) and publishes `joint_states` at a fixed rate.
//!
//! Command semantics, as the real drivers: ros2_control's JointGroupVelocityController holds
//! the last command ([`Hold::LastCommand`]); the kinova driver consumes one 10 ms point per
//! message and stops when they run out ([`Hold::PointPerMessage`]).
//!
//! **Sampled on command** ([`LoopbackOptions::sample_on_command`]): instead of at its own rate,
//! the arm publishes its state the moment each command arrives, having held the previous one
//! for the wall time since. The node's next tick then reads the state of one period before,
//! exactly one step of delay as `setik simulate --feedback-delay 1` has it, whatever the phase
//! between the two clocks: a free-running arm left some states two cycles late on a loaded
//! 2-core machine, and the square's RMS moved by a third. (Taking one period per command, as
//! a lockstep simulator does, is not the same: a late tick of the node's wall-clock loop then
//! left the arm a period behind its reference, 1 mm RMS.)

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::StreamExt;
use ros2_client::{Context, MessageTypeName, QosProfile};

use super::msg::*;
use super::stats::Histogram;
use super::{create, topic_name, RosError};
use crate::config::{Config, OutputAdapter};
use crate::numeric::SplitMix64;
use crate::sim::{Integrator, IntegratorOptions};

/// How a received command is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// Until the next command (ros2_control).
    LastCommand,
    /// For 10 ms each, queued (the kinova driver).
    PointPerMessage,
}

/// Loopback options.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopbackOptions {
    /// Start configuration.
    pub initial_q: Vec<f64>,
    /// Joint-state publishing (and integration) rate [Hz].
    pub rate_hz: f64,
    /// Extra delay of each published joint state [ms].
    pub latency_ms: f64,
    /// Fraction of joint states not published (seeded), 0..1.
    pub drop_fraction: f64,
    /// Command semantics.
    pub hold: Hold,
    /// Subscribe to commands reliably even when holding the last one, as ros2_control's
    /// controllers do (their default QoS): the node's writer then gets an ACKNACK for every
    /// command, which costs CPU on both sides (docs/performance.md, "The node"). Taking one point per
    /// message always subscribes reliably: it needs every command.
    pub reliable_commands: bool,
    /// Joint-state topic.
    pub topic: String,
    /// Publish the state when each command arrives (module docs); the clock then publishes only
    /// before the first command and once none has come for 5 periods. Holding the last command
    /// only.
    pub sample_on_command: bool,
}

impl LoopbackOptions {
    /// Refused: a rate that is not positive, a drop fraction outside [0, 1] or a negative
    /// latency, and sampling on command where commands are not held until the next.
    fn check(&self, cfg: &Config) -> Result<(), RosError> {
        if !(self.rate_hz > 0.0 && self.rate_hz.is_finite()) {
            return Err(RosError::invalid(
                format!("loopback rate {} Hz", self.rate_hz),
                "must be > 0",
            ));
        }
        if !(0.0..=1.0).contains(&self.drop_fraction)
            || self.latency_ms.is_nan()
            || self.latency_ms < 0.0
        {
            return Err(RosError::invalid(
                format!(
                    "drop fraction {} and latency {} ms",
                    self.drop_fraction, self.latency_ms
                ),
                "the fraction must be in [0, 1] and the latency ≥ 0 ms",
            ));
        }
        if self.sample_on_command
            && (self.hold != Hold::LastCommand || cfg.node.output == OutputAdapter::JointTrajectory)
        {
            return Err(RosError::invalid(
                format!(
                    "--sample-on-command with {:?} and output {:?}",
                    self.hold, cfg.node.output
                ),
                "sample on command holds each velocity command until the next: hold the last command, on a velocity output",
            ));
        }
        Ok(())
    }
}

/// What the command subscription hands the arm: velocity commands (rad/s, model order) and a
/// wake-up for an arm sampled on command, or the latest trajectory; and the gaps between
/// arrivals.
#[derive(Clone)]
struct Inbox {
    commands: Arc<Mutex<VecDeque<Vec<f64>>>>,
    arrived: Arc<tokio::sync::Notify>,
    /// joint_trajectory_controller's way: each message replaces the trajectory, started when it
    /// arrives; the arm follows its points' velocities and is at rest after the last point.
    trajectory: Arc<Mutex<Option<Received>>>,
    /// The arm's view of the node's timing.
    gaps: Arc<Mutex<Gaps>>,
}

impl Inbox {
    fn new(rate_hz: f64) -> Self {
        Self {
            commands: Arc::new(Mutex::new(VecDeque::new())),
            arrived: Arc::new(tokio::sync::Notify::new()),
            trajectory: Arc::new(Mutex::new(None)),
            gaps: Arc::new(Mutex::new(Gaps::new(rate_hz))),
        }
    }

    /// The newest velocity command, if any came since the last call (the older ones dropped).
    fn latest(&self) -> Option<Vec<f64>> {
        self.commands.lock().ok()?.drain(..).next_back()
    }
}

/// Run the loopback until `shutdown` resolves.
///
/// # Errors
/// [`RosError`] for bad options or entities that cannot be created.
pub async fn run(
    cfg: Config,
    options: LoopbackOptions,
    context: Context,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), RosError> {
    options.check(&cfg)?;
    let model = cfg.model.clone();
    let arm = Integrator::new(
        &model,
        &cfg.params.velocity_limits,
        &options.initial_q,
        IntegratorOptions::default(),
    )
    .map_err(|m| RosError::invalid("initial q", m.to_string()))?;
    let mut node = super::spawn_node(&context, &cfg.node.namespace, "setik_loopback", false)?;
    let reliable = QosProfile::publisher_default();
    let js_full = cfg.node.topic_for(&options.topic, "setik_loopback");
    let js_topic = create(
        node.create_topic(
            &topic_name(&js_full)?,
            MessageTypeName::new("sensor_msgs", "JointState"),
            &reliable,
        ),
        &js_full,
    )?;
    let publisher = create(
        node.create_publisher::<JointState>(&js_topic, Some(reliable.clone())),
        &js_full,
    )?;
    let inbox = Inbox::new(cfg.timing.rate_hz);
    subscribe_commands(&mut node, &cfg, &options, &inbox)?;
    let mut arm = Arm {
        names: model.joint_names(),
        current: vec![0.0; model.dof()],
        arm,
        inbox: inbox.clone(),
        publisher,
        period: Duration::from_secs_f64(1.0 / options.rate_hz),
        rng: SplitMix64(0x100b_bac0),
        delayed: VecDeque::new(),
        integrated: Instant::now(),
        sent: None,
        output: cfg.node.output,
        options,
    };
    arm.run(shutdown).await;
    drop(node);
    if let Ok(g) = inbox.gaps.lock() {
        g.report();
    }
    Ok(())
}

/// Subscribe the command topic as the configured output adapter's type: each message's
/// arrival is recorded in the inbox's gaps, then it is converted to rad/s in model order and
/// queued (or, for a trajectory, replaces the last).
fn subscribe_commands(
    node: &mut ros2_client::Node,
    cfg: &Config,
    options: &LoopbackOptions,
    inbox: &Inbox,
) -> Result<(), RosError> {
    let n = cfg.model.dof();
    let reliable = QosProfile::publisher_default();
    let cmd_full = cfg
        .node
        .topic_for(&cfg.node.command_topic, "setik_loopback");
    let joints = cfg.node.command_joints.clone();
    // Holding the last command (ros2_control's way) needs only the latest sample: best effort,
    // as sensor data. One point per message (the kinova driver's way) needs every one: reliable.
    let cmd_qos = match options.hold {
        Hold::LastCommand if !options.reliable_commands => QosProfile::subscription_default(),
        _ => reliable.clone(),
    };
    // Subscribe the command topic as `$ty` with `$qos`: each message's arrival is recorded in
    // `gaps`, then `$on(&message, arrival)` takes it.
    macro_rules! subscribe {
        ($ty:ty, $pkg:expr, $name:expr, $qos:expr, $on:expr) => {{
            let topic = create(
                node.create_topic(
                    &topic_name(&cmd_full)?,
                    MessageTypeName::new($pkg, $name),
                    &reliable,
                ),
                &cmd_full,
            )?;
            let sub = create(
                node.create_subscription::<$ty>(&topic, Some($qos)),
                &cmd_full,
            )?;
            let gaps = inbox.gaps.clone();
            let on = $on;
            tokio::spawn(async move {
                let mut stream = std::pin::pin!(sub.async_stream());
                while let Some(Ok((m, _))) = stream.next().await {
                    let now = Instant::now();
                    if let Ok(mut g) = gaps.lock() {
                        g.arrived(now);
                    }
                    on(&m, now);
                }
            });
        }};
    }
    let names: HashMap<String, usize> = cfg
        .model
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.clone(), i))
        .collect();
    let (commands, arrived) = (&inbox.commands, &inbox.arrived);
    match cfg.node.output {
        OutputAdapter::JointTrajectory => {
            let (slot, names) = (inbox.trajectory.clone(), names.clone());
            subscribe!(
                JointTrajectory,
                "trajectory_msgs",
                "JointTrajectory",
                reliable.clone(),
                move |m: &JointTrajectory, now: Instant| {
                    let points = m
                        .points
                        .iter()
                        .map(|p| {
                            let mut v = vec![0.0; n];
                            for (name, vel) in m.joint_names.iter().zip(&p.velocities) {
                                if let Some(&i) = names.get(name) {
                                    v[i] = *vel;
                                }
                            }
                            (p.time_from_start.as_secs_f64(), v)
                        })
                        .collect();
                    if let Ok(mut t) = slot.lock() {
                        *t = Some((now, points));
                    }
                }
            )
        }
        OutputAdapter::Float64MultiArray => subscribe!(
            Float64MultiArray,
            "std_msgs",
            "Float64MultiArray",
            cmd_qos.clone(),
            queued(
                commands,
                arrived,
                &joints,
                move |m: &Float64MultiArray, joints| {
                    (m.data.len() >= joints.len()).then(|| {
                        let mut v = vec![0.0; n];
                        for (k, &j) in joints.iter().enumerate() {
                            v[j] = m.data[k];
                        }
                        v
                    })
                }
            )
        ),
        OutputAdapter::KinovaJointVelocity => subscribe!(
            KinovaJointVelocity,
            "kinova_msgs",
            "JointVelocity",
            cmd_qos.clone(),
            queued(
                commands,
                arrived,
                &joints,
                move |m: &KinovaJointVelocity, joints| {
                    let d = [
                        m.joint1, m.joint2, m.joint3, m.joint4, m.joint5, m.joint6, m.joint7,
                    ];
                    let mut v = vec![0.0; n];
                    for (k, &j) in joints.iter().enumerate() {
                        v[j] = (d[k] as f64).to_radians();
                    }
                    Some(v)
                }
            )
        ),
        OutputAdapter::JointState => subscribe!(
            JointState,
            "sensor_msgs",
            "JointState",
            cmd_qos.clone(),
            queued(
                commands,
                arrived,
                &joints,
                move |m: &JointState, _joints| {
                    let mut v = vec![0.0; n];
                    for (name, vel) in m.name.iter().zip(&m.velocity) {
                        if let Some(&i) = names.get(name) {
                            v[i] = *vel;
                        }
                    }
                    Some(v)
                }
            )
        ),
    }
    Ok(())
}

/// The kinematic arm and what it publishes.
struct Arm {
    arm: Integrator,
    names: Vec<String>,
    /// The velocity command held [rad/s, model order].
    current: Vec<f64>,
    inbox: Inbox,
    publisher: ros2_client::Publisher<JointState>,
    period: Duration,
    /// Seeded: which states are dropped.
    rng: SplitMix64,
    /// States waiting out their latency.
    delayed: VecDeque<(Instant, JointState)>,
    /// Sampled on command: when the arm was last integrated, and when a state last went out.
    integrated: Instant,
    sent: Option<Instant>,
    output: OutputAdapter,
    options: LoopbackOptions,
}

impl Arm {
    /// On its clock, or on each command, until `shutdown`.
    async fn run(&mut self, shutdown: impl std::future::Future<Output = ()>) {
        let mut ticker = tokio::time::interval(self.period);
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let arrived = self.inbox.arrived.clone();
        tokio::pin!(shutdown);
        loop {
            let command = tokio::select! {
                _ = &mut shutdown => break,
                _ = ticker.tick() => false,
                _ = arrived.notified(), if self.options.sample_on_command => true,
            };
            if self.options.sample_on_command {
                self.sample(command);
            } else {
                self.clocked();
            }
        }
    }

    /// Sampled on command: the held command integrated over the wall time since, the state
    /// out, and the newest command taken. Before the first command and once none has come for
    /// 5 periods (the node stopped), the clock publishes; between commands it must not: a state
    /// sampled off the command's phase is what made the delay vary.
    fn sample(&mut self, command: bool) {
        let quiet = self.sent.is_none_or(|at| at.elapsed() >= 5 * self.period);
        if !command && !quiet {
            return;
        }
        let now = Instant::now();
        let held = now.saturating_duration_since(self.integrated).as_secs_f64();
        self.arm.step(&self.current, held);
        self.integrated = now;
        let _ = self.publisher.publish(state(&self.names, &self.arm));
        self.sent = Some(now);
        if let Some(last) = self.inbox.latest() {
            self.current = last;
        }
    }

    /// On the arm's clock: one period of the commands as the driver applies them, then the
    /// state, dropped or delayed as asked.
    fn clocked(&mut self) {
        let dt = self.period.as_secs_f64();
        for (cmd, h) in self.commands(dt) {
            self.arm.step(&cmd, h);
        }
        let msg = state(&self.names, &self.arm);
        let o = &self.options;
        if o.drop_fraction > 0.0 && self.rng.next_f64() < o.drop_fraction {
            return;
        }
        let due = Instant::now() + Duration::from_secs_f64(o.latency_ms / 1000.0);
        self.delayed.push_back((due, msg));
        while self
            .delayed
            .front()
            .is_some_and(|(due, _)| *due <= Instant::now())
        {
            if let Some((_, m)) = self.delayed.pop_front() {
                let _ = self.publisher.publish(m);
            }
        }
    }

    /// The velocities over the next `dt`, as (q̇, duration) pieces: the trajectory's, the
    /// newest command held (ros2_control), or one 10 ms point per message (the kinova driver;
    /// out of points, the arm stops).
    fn commands(&mut self, dt: f64) -> Vec<(Vec<f64>, f64)> {
        let n = self.current.len();
        if self.output == OutputAdapter::JointTrajectory {
            let v = self
                .inbox
                .trajectory
                .lock()
                .ok()
                .and_then(|t| {
                    t.as_ref()
                        .map(|(at, points)| velocity_at(points, at.elapsed().as_secs_f64(), n))
                })
                .unwrap_or_else(|| vec![0.0; n]);
            return vec![(v, dt)];
        }
        match self.options.hold {
            Hold::LastCommand => {
                if let Some(last) = self.inbox.latest() {
                    self.current = last;
                }
                vec![(self.current.clone(), dt)]
            }
            Hold::PointPerMessage => {
                let points = (dt / 0.01).round().max(1.0) as usize;
                let mut v = Vec::with_capacity(points);
                if let Ok(mut q) = self.inbox.commands.lock() {
                    for _ in 0..points {
                        v.push((q.pop_front().unwrap_or_else(|| vec![0.0; n]), 0.01));
                    }
                }
                v
            }
        }
    }
}

/// The arm's joint state now.
fn state(names: &[String], arm: &Integrator) -> JointState {
    JointState {
        header: Header {
            stamp: Time::now(),
            frame_id: String::new(),
        },
        name: names.to_vec(),
        position: arm.q().to_vec(),
        velocity: arm.qdot().to_vec(),
        effort: Vec::new(),
    }
}

/// A message handler that converts a velocity command to rad/s in model order and queues it
/// for the arm.
fn queued<M>(
    commands: &Arc<Mutex<VecDeque<Vec<f64>>>>,
    arrived: &Arc<tokio::sync::Notify>,
    joints: &[usize],
    convert: impl Fn(&M, &[usize]) -> Option<Vec<f64>>,
) -> impl Fn(&M, Instant) {
    let (commands, arrived, joints) = (commands.clone(), arrived.clone(), joints.to_vec());
    move |m, _| {
        if let Some(v) = convert(m, &joints) {
            if let Ok(mut q) = commands.lock() {
                q.push_back(v);
                // A real buffer has bounds too (the kinova arm's: 2000 points).
                while q.len() > 2000 {
                    q.pop_front();
                }
            }
            arrived.notify_one();
        }
    }
}

/// A trajectory as received: when, and its points as (time from start [s], velocities in model
/// order [rad/s]).
type Received = (Instant, Vec<(f64, Vec<f64>)>);

/// The velocity of a received trajectory `t` seconds after it arrived: the first point's until
/// its time, linear between points, and the last point's after it (at rest, as the node sends).
fn velocity_at(points: &[(f64, Vec<f64>)], t: f64, n: usize) -> Vec<f64> {
    let Some(k) = points.iter().position(|(at, _)| *at >= t) else {
        return points
            .last()
            .map_or_else(|| vec![0.0; n], |(_, v)| v.clone());
    };
    if k == 0 {
        return points[0].1.clone();
    }
    let ((t0, v0), (t1, v1)) = (&points[k - 1], &points[k]);
    let a = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
    v0.iter().zip(v1).map(|(x, y)| x + a * (y - x)).collect()
}

/// Gaps between arriving commands, from the first one on: what a driver sees of the node's
/// timing (a soak asserts none is longer than 3 periods of the configured rate).
struct Gaps {
    last: Option<Instant>,
    gaps_us: Histogram,
    limit_us: f64,
    over_limit: u64,
}

impl Gaps {
    fn new(rate_hz: f64) -> Self {
        Self {
            last: None,
            gaps_us: Histogram::new(),
            limit_us: 3e6 / rate_hz,
            over_limit: 0,
        }
    }

    fn arrived(&mut self, now: Instant) {
        if let Some(last) = self.last.replace(now) {
            let gap = now.saturating_duration_since(last).as_secs_f64() * 1e6;
            self.gaps_us.record(gap);
            if gap > self.limit_us {
                self.over_limit += 1;
            }
        }
    }

    /// A line on stderr, and `$SETIK_LOOPBACK_STATS_JSON` if set.
    fn report(&self) {
        let h = &self.gaps_us;
        eprintln!(
            "setik loopback: {} commands; gaps p50 {:.0} µs p99.9 {:.0} µs max {:.0} µs; {} over {:.0} µs (3 periods)",
            h.count() + u64::from(self.last.is_some()),
            h.percentile(0.5),
            h.percentile(0.999),
            h.percentile(1.0),
            self.over_limit,
            self.limit_us
        );
        if let Ok(path) = std::env::var("SETIK_LOOPBACK_STATS_JSON") {
            let json = format!(
                "{{\"command_gaps\":{},\"gap_limit_us\":{:.1},\"gaps_over_limit\":{}}}\n",
                h.json(),
                self.limit_us,
                self.over_limit
            );
            let _ = std::fs::write(path, json);
        }
    }
}
