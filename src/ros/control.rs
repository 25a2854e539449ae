//! The node's control thread: one [`ControlLoop::cycle`] per deadline, each a chain of short
//! steps around [`Controller::tick`]: wait for the deadline, swap in a prepared hierarchy, read
//! the latest joint state, swap in a live obstacle set, take the queued inputs, tick, hand the
//! command to the publisher thread, settle a switch's outcome, and every few cycles a status
//! report.
//!
//! Real-time rules, kept by every step: nothing allocates (the channels are bounded and their
//! values fixed-size, [`super::protocol`]), nothing waits on a lock (the joint-state slot is
//! only `try_lock`ed, the channels only `try_send`/`try_recv`), and what must be dropped
//! (a retired hierarchy, an old obstacle set) is handed to the publisher thread to drop.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::fault::{self, maybe_panic, Fault};
use super::inputs::Input;
use super::pacer::Pacer;
use super::protocol::{Command, Latest, LoopStats, Out, StatusReport, MAX_JOINTS, MAX_LEVELS};
use super::stats::{self, Histogram};
use crate::collision::ObstacleSet;
use crate::controller::record::Recording;
use crate::controller::{Controller, Event, Prepared, ServoError, Status};
use crate::solver::StepError;

/// Why a goal is refused in sim time before the first clock message.
const NO_CLOCK_YET: &str = "no /clock received yet: with use_sim_time the controller's time \
starts at the first rosgraph_msgs/Clock on /clock";

/// Where the control thread's inputs come from and its outputs go.
pub(super) struct Wiring {
    /// The joint-state slot the subscription writes.
    pub(super) latest: Arc<Mutex<Latest>>,
    /// Goals, servo commands, pause/resume/cancel.
    pub(super) inputs: Receiver<Input>,
    /// Live obstacle sets, parsed and prepared off this thread.
    pub(super) obstacles: Receiver<Box<ObstacleSet>>,
    /// Hierarchies accepted by the parameter services, with their generation.
    pub(super) switches: Receiver<(u64, Box<Prepared>)>,
    /// To the publisher thread.
    pub(super) out: SyncSender<Out>,
    /// Set at shutdown.
    pub(super) stop: Arc<AtomicBool>,
    /// With `use_sim_time`: the latest /clock [s] as f64 bits, NaN until the first.
    pub(super) sim_clock: Option<Arc<AtomicU64>>,
}

/// The control thread's state: the controller, its pacing, and what it reports.
pub(super) struct ControlLoop {
    controller: Controller,
    wiring: Wiring,
    n: usize,
    rate_hz: f64,
    status_rate_hz: f64,
    /// Every how many cycles the status is reported.
    status_every: u64,
    start: Instant,
    /// The CPU over the loop's own window, the one `wall_s` measures (setup excluded).
    cpu: stats::CpuMeter,
    /// Deadlines are t0 + k·period; a rate change starts a new series at the next deadline.
    pacer: Pacer,
    last_status: Status,
    /// The sequence number of the last joint state read.
    last_seq: u64,
    q: [f64; MAX_JOINTS],
    command: Command,
    lateness_max: f64,
    lateness_hist: Histogram,
    step_hist: Histogram,
    injected: Option<(Fault, Duration)>,
    abort_switches: bool,
    /// The generation of the configuration being switched in.
    incoming: Option<u64>,
    /// How its switch ended, if the queue could not take it yet.
    outcome: Option<Out>,
    /// When the state of the next command arrived.
    state_at: Option<Instant>,
    /// Wall-clock arrival of the last state: in sim time the watchdog must still trip when the
    /// states stop, even if /clock stops with them (a paused or finished bag).
    last_state_wall: Option<Instant>,
    /// The last servo refusal said, and when.
    refused: Option<(ServoError, Instant)>,
    command_change_max: f64,
    envelope_ticks: u64,
}

/// One cycle's clock: when it woke, and the controller's time (None in sim time before the
/// first /clock).
#[derive(Debug, Clone, Copy)]
struct Now {
    woke: Instant,
    t: Option<f64>,
}

impl ControlLoop {
    /// Everything allocated here, before the first cycle.
    pub(super) fn new(controller: Controller, wiring: Wiring, status_rate_hz: f64) -> Self {
        let n = controller.solver().model().dof();
        let rate_hz = controller.running_rate_hz();
        let start = Instant::now();
        let injected = fault::injected();
        Self {
            n,
            rate_hz,
            status_rate_hz,
            status_every: status_decimation(rate_hz, status_rate_hz),
            start,
            cpu: stats::CpuMeter::start(),
            pacer: Pacer::new(start, rate_hz),
            last_status: Status::WaitingForState,
            last_seq: 0,
            q: [0.0; MAX_JOINTS],
            command: Command::zero([f64::NAN; MAX_JOINTS], 1.0 / rate_hz),
            lateness_max: 0.0,
            lateness_hist: Histogram::new(),
            step_hist: Histogram::new(),
            injected,
            abort_switches: fault::due(injected, Fault::AbortSwitch, Duration::ZERO),
            incoming: None,
            outcome: None,
            state_at: None,
            last_state_wall: None,
            refused: None,
            command_change_max: 0.0,
            envelope_ticks: 0,
            controller,
            wiring,
        }
    }

    /// Cycle until stopped; then one zero command, the loop's timing, and the recording if
    /// one was asked for.
    pub(super) fn run(mut self) -> Option<Box<Recording>> {
        while !self.wiring.stop.load(Ordering::SeqCst) {
            self.cycle();
        }
        self.shutdown()
    }

    /// One control cycle.
    fn cycle(&mut self) {
        let now = self.wait();
        self.take_switch();
        self.read_state(now);
        self.take_obstacles();
        self.take_inputs(now);
        let events = self.tick(now);
        let step_done = Instant::now();
        self.step_hist
            .record(step_done.duration_since(now.woke).as_secs_f64() * 1e6);
        self.publish(step_done);
        self.settle(events);
        if self.pacer.tick() % self.status_every == 0 {
            self.report(now.woke, step_done);
        }
        // An overrun skips the deadlines already missed instead of bursting to catch up.
        self.pacer.advance(Instant::now());
    }

    /// Sleep to the next deadline; the lateness is recorded.
    fn wait(&mut self) -> Now {
        let (deadline, woke) = self.pacer.wait();
        maybe_panic(
            self.injected,
            Fault::PanicControl,
            woke.saturating_duration_since(self.start),
        );
        let lateness = woke.saturating_duration_since(deadline).as_secs_f64() * 1e6;
        self.lateness_max = self.lateness_max.max(lateness);
        if self.pacer.tick() > 0 {
            self.lateness_hist.record(lateness);
        }
        // The controller's time: wall time since start, or the latest /clock.
        let t = match &self.wiring.sim_clock {
            None => Some(woke.duration_since(self.start).as_secs_f64()),
            Some(c) => Some(f64::from_bits(c.load(Ordering::Relaxed))).filter(|v| v.is_finite()),
        };
        Now { woke, t }
    }

    /// A changed configuration, validated and built off this thread: swapped in here, at a
    /// cycle boundary (the controller blends it in).
    fn take_switch(&mut self) {
        let Ok((generation, next)) = self.wiring.switches.try_recv() else {
            return;
        };
        let next_rate = next.rate_hz();
        // A hierarchy still being blended in is replaced and will never run: settled now, or
        // changes faster than the blend would pile up in the parameter state.
        if let Some(replaced) = self.incoming.replace(generation) {
            flush_outcome(&self.wiring.out, &mut self.outcome);
            self.outcome = Some(Out::Aborted(replaced));
        }
        match self.controller.switch(next) {
            Ok(Some(replaced)) => self.send(Out::Retired(replaced)),
            Err(refused) => {
                self.send(Out::Retired(refused));
                self.outcome = self.incoming.take().map(Out::Aborted);
            }
            Ok(None) => {}
        }
        // The rate comes with the hierarchy: its gains were validated at it.
        if self.controller.switching() && next_rate != self.rate_hz {
            self.retime(next_rate);
        }
    }

    /// The latest joint state, never waiting: if the subscription holds the slot, the last
    /// one read stands.
    fn read_state(&mut self, now: Now) {
        let Ok(l) = self.wiring.latest.try_lock() else {
            return;
        };
        if l.seq == self.last_seq {
            return;
        }
        self.last_seq = l.seq;
        let n = self.n;
        self.q[..n].copy_from_slice(&l.q[..n]);
        let at = match (&self.wiring.sim_clock, now.t) {
            // In sim time a state is stamped with the clock when it is read.
            (Some(_), t) => t.unwrap_or(0.0),
            (None, t) => l.at.map_or(t.unwrap_or(0.0), |a| {
                a.saturating_duration_since(self.start).as_secs_f64()
            }),
        };
        self.state_at = l.at;
        self.last_state_wall = l.at;
        drop(l);
        // A refused state (NaN, wrong length) is the watchdog's: it commands zero.
        let _ = self.controller.measurement(&self.q[..n], at);
    }

    /// A new live obstacle set: swapped in, the old one handed back to be dropped elsewhere.
    fn take_obstacles(&mut self) {
        let Ok(mut set) = self.wiring.obstacles.try_recv() else {
            return;
        };
        let refused = self.controller.set_obstacles(&mut set).err();
        self.send(Out::RetiredObstacles(set));
        if let Some((given, slots)) = refused {
            self.send(Out::ObstaclesRefused { given, slots });
        }
    }

    /// Every queued input, in order.
    fn take_inputs(&mut self, now: Now) {
        while let Ok(input) = self.wiring.inputs.try_recv() {
            // In sim time the controller's clock is /clock: without one, say that, not that
            // states are missing (they may well be arriving).
            let Some(t) = now.t else {
                if matches!(input, Input::Goal { .. }) {
                    self.send(Out::Text(format!("goal_rejected reason={NO_CLOCK_YET}")));
                }
                continue;
            };
            self.input(input, t, now.woke);
        }
    }

    /// One input at controller time `t`.
    fn input(&mut self, input: Input, t: f64, woke: Instant) {
        let c = &mut self.controller;
        let servo = match input {
            Input::Goal { waypoints, replace } => {
                if let Err(reason) = c.goal(&waypoints, replace) {
                    self.send(Out::Text(format!("goal_rejected reason={reason}")));
                }
                return;
            }
            Input::Trajectory {
                id,
                points,
                delay_s,
                options,
            } => {
                if let Err(error) = c.trajectory(id, &points, delay_s, options) {
                    self.send(Out::Event(crate::controller::Event::TrajectoryRefused {
                        id,
                        error,
                    }));
                }
                // Freed on the publisher thread, not here.
                self.send(Out::RetiredPoints(points));
                return;
            }
            Input::Twist { twist, frame } => c.twist(twist, frame, t),
            Input::ReframeTwist { twist } => {
                c.reframe_twist(twist);
                return;
            }
            Input::PoseTarget { target } => c.pose_target(target, t),
            Input::Jog { velocities } => c.jog(&velocities[..self.n], t),
            // Their events come from the next tick (a second pause has none: the service
            // answered it).
            Input::Pause => {
                c.pause();
                Ok(None)
            }
            Input::Resume => {
                c.resume();
                Ok(None)
            }
            Input::Cancel => {
                c.cancel();
                Ok(None)
            }
        };
        match servo {
            Ok(Some(e)) => self.send(Out::Event(e)),
            Ok(None) => {}
            // Refused servo commands come at the command rate: said once per reason and
            // second (a Copy value: the text is made on the publisher thread).
            Err(e) => {
                let repeat = self.refused.is_some_and(|(last, at)| {
                    last == e && woke.saturating_duration_since(at) < Duration::from_secs(1)
                });
                if !repeat {
                    self.refused = Some((e, woke));
                    self.send(Out::ServoRefused(e));
                }
            }
        }
    }

    /// The controller's tick into the command, or zero while sim time has no clock or no
    /// fresh state on the wall clock; the tick's event and a test's forced abort.
    fn tick(&mut self, now: Now) -> [Option<Event>; 2] {
        let wall_timeout = Duration::from_secs_f64(self.controller.options().state_timeout_s);
        let wall_fresh = self
            .last_state_wall
            .is_some_and(|a| now.woke.saturating_duration_since(a) <= wall_timeout);
        let qdot = &mut self.command.qdot;
        let event = match now.t {
            Some(_) if self.wiring.sim_clock.is_some() && !wall_fresh => {
                qdot.fill(0.0);
                None
            }
            Some(t) => self.controller.tick(t, &mut qdot[..self.n]),
            // No /clock yet: hold still.
            None => {
                qdot.fill(0.0);
                None
            }
        };
        // A test's forced abort (SETIK_INJECT_FAULT=abort_switch), as when the incoming
        // hierarchy fails to step.
        let forced = if self.abort_switches && self.controller.switching() {
            self.controller.abort_switch(StepError::NonFiniteOutput)
        } else {
            None
        };
        self.command_change_max = self
            .command_change_max
            .max(self.controller.command_change());
        self.envelope_ticks += u64::from(self.controller.envelope() < 1.0);
        [event, forced]
    }

    /// The command, to the publisher thread.
    fn publish(&mut self, step_done: Instant) {
        let n = self.n;
        self.command.q[..n].copy_from_slice(self.controller.q_estimate());
        self.command.period_s = self.pacer.period().as_secs_f64();
        let out = Out::Command(self.command, step_done, self.state_at.take());
        self.send(out);
    }

    /// The tick's events out, a switch's outcome settled, a retired hierarchy handed over,
    /// and a change of status said.
    fn settle(&mut self, events: [Option<Event>; 2]) {
        for e in events.into_iter().flatten() {
            match e {
                Event::SwitchDone => self.outcome = self.incoming.take().map(Out::Switched),
                Event::SwitchAborted(_) => {
                    self.outcome = self.incoming.take().map(Out::Aborted);
                    // The running hierarchy keeps its own rate.
                    let running = self.controller.running_rate_hz();
                    if running != self.rate_hz {
                        self.retime(running);
                    }
                }
                _ => {}
            }
            self.send(Out::Event(e));
        }
        flush_outcome(&self.wiring.out, &mut self.outcome);
        if let Some(r) = self.controller.take_retired() {
            self.send(Out::Retired(r));
        }
        let status = self.controller.status();
        if std::mem::discriminant(&status) != std::mem::discriminant(&self.last_status) {
            self.last_status = status;
            self.send(Out::StatusChanged(status));
        }
    }

    /// The status report, copied out of the controller (fixed-size: no allocation).
    fn report(&mut self, woke: Instant, step_done: Instant) {
        let c = &mut self.controller;
        let desired = c.desired_pose();
        let o = c.output();
        let levels = o.value.len().min(MAX_LEVELS);
        let mut report = StatusReport {
            status: c.status(),
            started: c.started(),
            tip: o.tip,
            desired,
            levels,
            active: [false; MAX_LEVELS],
            in_band: [false; MAX_LEVELS],
            value: [f64::NAN; MAX_LEVELS],
            error: [f64::NAN; MAX_LEVELS],
            manipulability: c.manipulability(),
            scale: o.scale,
            step_us: step_done.duration_since(woke).as_secs_f64() * 1e6,
            lateness_us_max: self.lateness_max,
            overruns: self.pacer.overruns(),
            forced: c.forced_pass(),
            q: [f64::NAN; MAX_JOINTS],
            closest: [None; MAX_LEVELS],
            drive: c.drive(),
            idle: c.idle(),
            idle_null_space: c.options().idle,
            hold: c.hold(),
            mode: o.mode,
            modes_tried: o.modes_tried,
            in_band_count: o.in_band_count,
            operational_sigma_min: o
                .level_min_singular_value
                .get(c.operational_level())
                .copied()
                .unwrap_or(f64::NAN),
            command_change_max: self.command_change_max,
            envelope_ticks: self.envelope_ticks,
            braking: c.braking_pass(),
        };
        report.q[..self.n].copy_from_slice(c.q_estimate());
        for (closest, l) in report
            .closest
            .iter_mut()
            .zip(&c.solver().hierarchy().levels)
        {
            if let Some(d) = l.task().as_distance() {
                *closest = d.closest();
            }
        }
        report.active[..levels].copy_from_slice(&o.active[..levels]);
        report.in_band[..levels].copy_from_slice(&o.in_band[..levels]);
        report.value[..levels].copy_from_slice(&o.value[..levels]);
        report.error[..levels].copy_from_slice(&o.error[..levels]);
        self.command_change_max = 0.0;
        self.envelope_ticks = 0;
        self.lateness_max = 0.0;
        self.send(Out::Status(report));
    }

    /// Shutdown: one zero command, the timing, then let the publisher finish.
    fn shutdown(mut self) -> Option<Box<Recording>> {
        let out = &self.wiring.out;
        let c = &self.command;
        let _ = out.send(Out::Command(
            Command::zero(c.q, c.period_s),
            Instant::now(),
            None,
        ));
        let _ = out.send(Out::Final(Box::new(LoopStats {
            lateness: self.lateness_hist,
            step: self.step_hist,
            overruns: self.pacer.overruns(),
            rate_hz: self.rate_hz,
            wall_s: self.start.elapsed().as_secs_f64(),
            cpu_percent: self.cpu.percent(),
        })));
        let _ = out.send(Out::Shutdown);
        self.controller.take_recording()
    }

    /// A new control rate from the current deadline on: a new series of deadlines, and the
    /// status decimation that goes with it.
    fn retime(&mut self, rate_hz: f64) {
        self.rate_hz = rate_hz;
        self.pacer.set_rate(rate_hz);
        self.status_every = status_decimation(rate_hz, self.status_rate_hz);
    }

    /// To the publisher thread, never waiting: a full queue drops the value (the next cycle
    /// sends a newer one).
    fn send(&self, out: Out) {
        let _ = self.wiring.out.try_send(out);
    }
}

/// Every how many cycles the status is reported, for `status_rate_hz` at `rate_hz`.
fn status_decimation(rate_hz: f64, status_rate_hz: f64) -> u64 {
    (rate_hz / status_rate_hz).round().max(1.0) as u64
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
