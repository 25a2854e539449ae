//! The state estimate and its watchdog: the last measurement, the prediction across missing
//! ones, and whether the tick may run on it.

use super::prepared::Prepared;
use super::Status;
use crate::model::Model;
use crate::solver::StepError;

/// The estimated configuration and how fresh it is.
#[derive(Debug)]
pub(super) struct Watchdog {
    /// Estimated configuration (measurement or prediction).
    q: Vec<f64>,
    /// Time of the last valid measurement [s].
    last_measurement: Option<f64>,
    /// A measurement arrived since the last tick.
    fresh: bool,
    bad_state: Option<StepError>,
}

impl Watchdog {
    pub(super) fn new(n: usize) -> Self {
        Self {
            q: vec![0.0; n],
            last_measurement: None,
            fresh: false,
            bad_state: None,
        }
    }

    /// The estimate.
    pub(super) fn q(&self) -> &[f64] {
        &self.q
    }

    /// A measurement at `t`: it replaces the estimate, or is refused (the next tick stops).
    pub(super) fn measure(&mut self, model: &Model, q: &[f64], t: f64) -> Result<(), StepError> {
        if let Err(e) = model.check_q(q) {
            self.bad_state = Some(e);
            return Err(e);
        }
        self.bad_state = None;
        self.q.copy_from_slice(q);
        self.last_measurement = Some(t);
        self.fresh = true;
        Ok(())
    }

    /// The tick at `t`, `dt` after the last: without a fresh measurement and with prediction
    /// on, the estimate moves by what was commanded, q̂ ← q̂ + q̇_cmd·dt within the position
    /// limits (only while running: a stopped arm is not predicted to move). Then whether the
    /// tick may run: a bad state, none yet, or one older than the timeout stops it.
    pub(super) fn tick(
        &mut self,
        t: f64,
        dt: f64,
        running: bool,
        last_cmd: &[f64],
        p: &Prepared,
    ) -> Status {
        if !self.fresh && p.options.predict && running {
            for (i, q) in self.q.iter_mut().enumerate() {
                *q = (*q + last_cmd[i] * dt).clamp(p.lower[i], p.upper[i]);
            }
        }
        self.fresh = false;
        match (self.bad_state, self.last_measurement) {
            (Some(e), _) => Status::BadState(e),
            (None, None) => Status::WaitingForState,
            (None, Some(tm)) if t - tm > p.options.state_timeout_s => {
                Status::StaleState { age_s: t - tm }
            }
            _ => Status::Running,
        }
    }
}
