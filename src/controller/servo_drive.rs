//! The servo drive: the twist and jog references, whether a command is driving them, and its
//! timeout ([`crate::servo`]).

use nalgebra::Isometry3;

use super::Event;
use crate::servo::{JogReference, TwistReference};

/// The servo references and the command that drives them.
#[derive(Debug)]
pub(super) struct ServoDrive {
    pub(super) twist: TwistReference,
    pub(super) jog: JogReference,
    /// The latest pose target ([`super::Drive::PoseTarget`]).
    pub(super) target: Isometry3<f64>,
    /// A servo command drives (it has not timed out, been cancelled or paused).
    pub(super) driving: bool,
    /// Controller time of the last servo command [s].
    at: f64,
    /// The servo command timed out (cleared by the next command).
    pub(super) timed_out: bool,
}

impl ServoDrive {
    pub(super) fn new(n: usize) -> Self {
        Self {
            twist: TwistReference::new(Isometry3::identity(), [0.0; 6]),
            jog: JogReference::new(n),
            target: Isometry3::identity(),
            driving: false,
            at: f64::NEG_INFINITY,
            timed_out: false,
        }
    }

    /// A safety stop: the references stop where they are, so that nothing runs on when the
    /// tick runs again.
    pub(super) fn halt(&mut self) {
        self.driving = false;
        self.twist.twist = [0.0; 6];
        self.twist.feedforward = [0.0; 6];
        self.twist.stop();
        self.jog.qdot.fill(0.0);
        self.jog.stop();
    }

    /// The command is over (a goal took over, or a cancel): no timeout of it later, and the
    /// next one starts anew.
    pub(super) fn release(&mut self) {
        self.driving = false;
        self.timed_out = false;
        self.twist.stop();
        self.jog.stop();
    }

    /// A command not renewed within `timeout_s` of `t` stops driving: [`Event::ServoStopped`].
    pub(super) fn expire(&mut self, t: f64, timeout_s: f64) -> Option<Event> {
        if self.driving && t - self.at > timeout_s {
            self.driving = false;
            self.timed_out = true;
            return Some(Event::ServoStopped { timeout_s });
        }
        None
    }

    /// A command taken at `t`; true if it starts driving (it was not).
    pub(super) fn taken(&mut self, t: f64) -> bool {
        let started = !self.driving;
        self.driving = true;
        self.timed_out = false;
        self.at = t;
        started
    }
}
