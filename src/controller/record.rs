//! Record a controller's inputs, tick by tick, and replay them into a fresh [`Controller`].
//!
//! The controller is a pure function of its inputs: the time of each tick, each measurement and
//! its time, goals, servo commands, pause/resume/cancel, obstacle sets, hierarchy switches and
//! aborts. A [`Recording`] keeps them in the order the controller took them, with every tick's
//! command and event; [`Recording::replay`] feeds them into a controller built from the same
//! configuration and checks each command bit for bit. So a run of the node over DDS can be
//! debugged offline, and a test shows that the node's loop adds nothing to the controller.
//!
//! Real time: the storage is allocated when recording starts ([`Controller::recorded`]); a
//! measurement, a servo command and a tick write into it without allocating. A goal, an
//! obstacle set and a switch are copied (the goal and the set allocate, as their messages did
//! on arrival; a switch shares its configuration). When the storage is full, recording stops
//! there and [`Recording::full`] says so: what was recorded still replays.

use std::sync::Arc;

use super::{Controller, Event, Prepared};
use crate::collision::{Obstacle, ObstacleSet};
use crate::config::Config;
use crate::servo::TwistFrame;
use crate::solver::StepError;
use crate::trajectory::Waypoint;
use crate::Error;

/// One input, in the order the controller took it. Joint values live in [`Recording`]'s
/// value store, at `at..at + len`.
#[derive(Debug, Clone)]
pub enum Input {
    /// [`Controller::measurement`].
    Measurement {
        /// Its time [s].
        t: f64,
        /// Where its joints are in the value store.
        at: usize,
        /// How many (a wrong length is recorded as it came).
        len: usize,
    },
    /// [`Controller::goal`].
    Goal {
        /// The waypoints.
        waypoints: Vec<Waypoint>,
        /// Replace the queue.
        replace: bool,
    },
    /// [`Controller::trajectory`].
    Trajectory {
        /// Its id.
        id: u64,
        /// Its points.
        points: Vec<crate::trajectory::TimedPoint>,
        /// Its start's delay [s].
        delay_s: f64,
        /// Its tolerances.
        options: crate::trajectory::TimedOptions,
    },
    /// [`Controller::twist`].
    Twist {
        /// [v; ω].
        twist: [f64; 6],
        /// Its frame.
        frame: TwistFrame,
        /// Its time [s].
        t: f64,
    },
    /// [`Controller::reframe_twist`].
    ReframeTwist {
        /// [v; ω] in the base frame.
        twist: [f64; 6],
    },
    /// [`Controller::pose_target`].
    PoseTarget {
        /// The target, in the base frame.
        target: nalgebra::Isometry3<f64>,
        /// Its time [s].
        t: f64,
    },
    /// [`Controller::jog`]: velocities at `at..at + len` of the value store.
    Jog {
        /// Its time [s].
        t: f64,
        /// Where its velocities are.
        at: usize,
        /// How many.
        len: usize,
    },
    /// [`Controller::pause`].
    Pause,
    /// [`Controller::resume`].
    Resume,
    /// [`Controller::cancel`].
    Cancel,
    /// [`Controller::set_obstacles`]: the set's obstacles and its capacity (the running
    /// hierarchy's slots after the swap).
    Obstacles {
        /// The obstacles.
        shapes: Vec<Obstacle>,
        /// The set's capacity.
        capacity: usize,
    },
    /// [`Controller::switch`]: the configuration the hierarchy was prepared from.
    Switch(Arc<Config>),
    /// [`Controller::abort_switch`].
    AbortSwitch(StepError),
    /// [`Controller::tick`]: its time, its command at `at..at + n` and its event.
    Tick {
        /// Its time [s].
        t: f64,
        /// Where the command is.
        at: usize,
        /// The event it returned.
        event: Option<Event>,
    },
}

/// A controller's inputs and its commands ([`Controller::recorded`]).
#[derive(Debug, Clone)]
pub struct Recording {
    start: Arc<Config>,
    inputs: Vec<Input>,
    values: Vec<f64>,
    full: bool,
}

/// Where a replay parted from the recording.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Mismatch {
    /// A tick's command differs.
    #[error("tick {tick} (t = {t} s): joint {joint} was {recorded:e}, replayed {replayed:e}")]
    Command {
        /// Tick number (from 0).
        tick: usize,
        /// Its time [s].
        t: f64,
        /// The joint.
        joint: usize,
        /// Recorded.
        recorded: f64,
        /// Replayed.
        replayed: f64,
    },
    /// A tick's event differs.
    #[error("tick {tick} (t = {t} s): the event was {recorded:?}, replayed {replayed:?}")]
    Event {
        /// Tick number (from 0).
        tick: usize,
        /// Its time [s].
        t: f64,
        /// Recorded.
        recorded: Option<Event>,
        /// Replayed.
        replayed: Option<Event>,
    },
}

/// What a replay did.
#[derive(Debug, Clone, PartialEq)]
pub struct Replayed {
    /// Ticks replayed, each with the recorded command bit for bit and the recorded event.
    pub ticks: usize,
    /// Inputs replayed, ticks included.
    pub inputs: usize,
}

impl Recording {
    /// Room for `ticks` control cycles of an `n`-joint chain: each a measurement and a tick,
    /// and a servo command (a few inputs more for goals and the like).
    pub(super) fn new(start: Arc<Config>, n: usize, ticks: usize) -> Self {
        Self {
            start,
            inputs: Vec::with_capacity(3 * ticks + 64),
            values: Vec::with_capacity(3 * ticks * n),
            full: false,
        }
    }

    /// True if the storage filled and recording stopped there.
    pub fn full(&self) -> bool {
        self.full
    }

    /// The inputs, in order.
    pub fn inputs(&self) -> &[Input] {
        &self.inputs
    }

    /// The joint values of an input (its `at..at + len`).
    pub fn values(&self, at: usize, len: usize) -> &[f64] {
        &self.values[at..at + len]
    }

    /// The configuration the controller started from.
    pub fn start(&self) -> &Config {
        &self.start
    }

    /// Append `input` and its joint values, if they fit without allocating.
    pub(super) fn push(&mut self, input: Input, values: &[f64]) {
        if self.full
            || self.inputs.len() == self.inputs.capacity()
            || self.values.len() + values.len() > self.values.capacity()
        {
            self.full = true;
            return;
        }
        self.values.extend_from_slice(values);
        self.inputs.push(input);
    }

    /// The next free place in the value store.
    pub(super) fn next_at(&self) -> usize {
        self.values.len()
    }

    /// Feed every recorded input into a fresh controller built from the start configuration,
    /// and check that each tick gives the recorded command, bit for bit, and the recorded
    /// event.
    ///
    /// # Errors
    /// [`Error`] if a controller or a switched-in hierarchy cannot be built from its
    /// configuration; [`Mismatch`] (as [`Error::Invalid`]'s text is not enough to debug, it
    /// comes as the inner result) where the replay parted.
    pub fn replay(&self) -> Result<Result<Replayed, Mismatch>, Error> {
        self.replay_on(&self.start)
    }

    /// [`Recording::replay`] on another configuration (same chain): what-if debugging, the
    /// first tick where the run would have gone otherwise. Switches still take the recorded
    /// configurations.
    ///
    /// # Errors
    /// As [`Recording::replay`], and [`Error::RecordingChain`] for a chain of another number of joints.
    pub fn replay_on(&self, cfg: &Config) -> Result<Result<Replayed, Mismatch>, Error> {
        let n = cfg.model.dof();
        if n != self.start.model.dof() {
            return Err(Error::RecordingChain {
                recorded: self.start.model.dof(),
                config: cfg.source.clone(),
                joints: n,
            });
        }
        let mut c = Controller::new(cfg)?;
        let mut cmd = vec![0.0; n];
        let mut ticks = 0;
        for input in &self.inputs {
            match input {
                Input::Measurement { t, at, len } => {
                    let _ = c.measurement(self.values(*at, *len), *t);
                }
                Input::Goal { waypoints, replace } => {
                    let _ = c.goal(waypoints, *replace);
                }
                Input::Trajectory {
                    id,
                    points,
                    delay_s,
                    options,
                } => {
                    let _ = c.trajectory(*id, points, *delay_s, *options);
                }
                Input::Twist { twist, frame, t } => {
                    let _ = c.twist(*twist, *frame, *t);
                }
                Input::PoseTarget { target, t } => {
                    let _ = c.pose_target(*target, *t);
                }
                Input::ReframeTwist { twist } => c.reframe_twist(*twist),
                Input::Jog { t, at, len } => {
                    let _ = c.jog(self.values(*at, *len), *t);
                }
                Input::Pause => {
                    c.pause();
                }
                Input::Resume => {
                    c.resume();
                }
                Input::Cancel => {
                    c.cancel();
                }
                Input::Obstacles { shapes, capacity } => {
                    let mut set = ObstacleSet::with_capacity(*capacity);
                    // Within its own capacity: the recorded set held them.
                    let _ = set.copy_from(shapes);
                    let _ = c.set_obstacles(&mut set);
                }
                Input::Switch(cfg) => {
                    let _ = c.switch(Box::new(Prepared::new(cfg)?));
                }
                Input::AbortSwitch(why) => {
                    let _ = c.abort_switch(*why);
                }
                Input::Tick { t, at, event } => {
                    let replayed = c.tick(*t, &mut cmd);
                    let recorded = self.values(*at, n);
                    if let Some(joint) = (0..n).find(|&j| recorded[j].to_bits() != cmd[j].to_bits())
                    {
                        return Ok(Err(Mismatch::Command {
                            tick: ticks,
                            t: *t,
                            joint,
                            recorded: recorded[joint],
                            replayed: cmd[joint],
                        }));
                    }
                    if replayed != *event {
                        return Ok(Err(Mismatch::Event {
                            tick: ticks,
                            t: *t,
                            recorded: event.clone(),
                            replayed,
                        }));
                    }
                    ticks += 1;
                }
            }
        }
        Ok(Ok(Replayed {
            ticks,
            inputs: self.inputs.len(),
        }))
    }
}
