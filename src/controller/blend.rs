//! The switch blend: a [`Prepared`] hierarchy taken at a tick boundary is solved beside the
//! running one for its `switch_blend_s`, and the command moves from the old one's to the new
//! one's along q̇ = (1 − α)·q̇_old + α·q̇_new, α = t/T rising from 0 to 1, so it has no jump.

use super::prepared::{Prepared, Reference};
use super::Event;

/// A hierarchy being blended in, and one no longer used.
#[derive(Debug, Default)]
pub(super) struct Switch {
    /// A hierarchy being blended in, and how long it has been [s].
    pub(super) incoming: Option<(Box<Prepared>, f64)>,
    /// A hierarchy no longer used, for the caller to drop off the control thread.
    pub(super) retired: Option<Box<Prepared>>,
}

impl Switch {
    /// Solve the incoming hierarchy for `reference` at `q` and blend its command into `cmd`
    /// (the running one's), `dt` after the last tick. [`Event::SwitchDone`] once α reaches 1
    /// (the caller promotes it after the tick's limits); [`Event::SwitchAborted`] if it cannot
    /// be solved, and it is retired.
    pub(super) fn blend(
        &mut self,
        reference: &Reference<'_>,
        q: &[f64],
        cmd: &mut [f64],
        dt: f64,
    ) -> Option<Event> {
        let (next, elapsed) = self.incoming.as_mut()?;
        match next.follow(reference, q) {
            Ok(()) => {
                *elapsed += dt;
                let alpha = if next.blend_s > 0.0 {
                    (*elapsed / next.blend_s).min(1.0)
                } else {
                    1.0
                };
                for (c, v) in cmd.iter_mut().zip(&next.out.qdot) {
                    *c = (1.0 - alpha) * *c + alpha * v;
                }
                (alpha >= 1.0).then_some(Event::SwitchDone)
            }
            Err(e) => {
                self.retired = self.incoming.take().map(|(p, _)| p);
                Some(Event::SwitchAborted(e))
            }
        }
    }

    /// The incoming hierarchy becomes the running one (`active`); the old one is retired.
    pub(super) fn promote(&mut self, active: &mut Box<Prepared>) {
        if let Some((next, _)) = self.incoming.take() {
            self.retired = Some(std::mem::replace(active, next));
        }
    }
}
