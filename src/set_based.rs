//! Set-based tasks: the thresholds of Di Lillo et al. 2019, §II, and the activation logic of its
//! eqs. (10)–(12).
//!
//! A scalar task σ(q) has
//! - physical thresholds σ_m < σ_M (what the hardware allows; may be infinite),
//! - safety thresholds σ_s,l > σ_m and σ_s,u < σ_M (what the controller must respect),
//! - activation thresholds σ_a,l = σ_s,l + ε and σ_a,u = σ_s,u − ε.
//!
//! Either side may be absent (manipulability has only a lower side). The task is **in its
//! activation band** when σ ≤ σ_a,l or σ ≥ σ_a,u. Only then may it enter the hierarchy, as an
//! equality task with σ_d the safety threshold of that side (eq. 10). It leaves when the solution
//! of the hierarchy without it moves σ back towards the valid set (eqs. 11–12). Which of several
//! in-band tasks to insert is decided in [`crate::solver`] by the mode search.

use std::fmt;

/// One side of a set-based task: its safety threshold and activation threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Side {
    /// Safety threshold σ_s (the desired value while active, eq. 10).
    pub safety: f64,
    /// Activation threshold σ_a (= σ_s ± ε, inside the valid set).
    pub activation: f64,
}

/// The validated thresholds of a scalar set-based task.
///
/// Invariant (checked by [`Thresholds::new`]): σ_m < σ_s,l < σ_a,l < σ_a,u < σ_s,u < σ_M for the
/// sides present, all finite except σ_m, σ_M which may be infinite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    physical_min: f64,
    physical_max: f64,
    lower: Option<Side>,
    upper: Option<Side>,
    /// δ ≥ 0: an active task leaves the hierarchy only when the rest moves σ inward faster than
    /// this [σ units/s]. 0 is the paper's eqs. (11)–(12) literally.
    release_rate: f64,
}

/// The fraction of a side's band |σ_a − σ_s| by which a task in band must pass its activation
/// threshold to leave the band ([`Thresholds::band_after`]).
pub const BAND_HYSTERESIS: f64 = 0.25;

/// Where a set-based task value lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Band {
    /// Strictly between the activation thresholds: the task stays out of the hierarchy.
    Free,
    /// σ ≤ σ_a,l.
    Lower,
    /// σ ≥ σ_a,u.
    Upper,
}

impl fmt::Display for Thresholds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // As a person writes them: σ_s = limit ∓ margin is 0.870305, not 0.870304748437335.
        use crate::numeric::Human as H;
        write!(
            f,
            "physical [{}, {}]",
            H(self.physical_min),
            H(self.physical_max)
        )?;
        if let Some(l) = self.lower {
            write!(
                f,
                ", lower safety {} activation {}",
                H(l.safety),
                H(l.activation)
            )?;
        }
        if let Some(u) = self.upper {
            write!(
                f,
                ", upper activation {} safety {}",
                H(u.activation),
                H(u.safety)
            )?;
        }
        if self.release_rate > 0.0 {
            write!(f, ", release rate {}", H(self.release_rate))?;
        }
        Ok(())
    }
}

/// Thresholds that cannot be built, with the values and the order required.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ThresholdError {
    /// σ_m ≥ σ_M (or one is NaN).
    #[error("physical thresholds [{min}, {max}]: the minimum must be below the maximum")]
    Physical {
        /// σ_m.
        min: f64,
        /// σ_M.
        max: f64,
    },
    /// Neither side given.
    #[error("a set-based task needs a lower side, an upper side, or both")]
    NoSide,
    /// A safety or activation threshold is NaN or infinite.
    #[error("{name} is {value}; it must be a finite number")]
    NotFinite {
        /// Which threshold.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// Two thresholds out of order.
    #[error("{below} = {below_value} must be below {above} = {above_value} (required: σ_m < σ_s,l < σ_a,l < σ_a,u < σ_s,u < σ_M)")]
    Order {
        /// The threshold that must be the lower.
        below: &'static str,
        /// Its value.
        below_value: f64,
        /// The threshold that must be the higher.
        above: &'static str,
        /// Its value.
        above_value: f64,
    },
    /// δ of [`Thresholds::with_release_rate`] negative or not finite.
    #[error("release rate {0}: must be a finite number ≥ 0")]
    ReleaseRate(f64),
}

impl Thresholds {
    /// Validate and build thresholds. `lower`/`upper` are (safety, activation) pairs.
    ///
    /// # Errors
    /// [`ThresholdError`], naming the offending values and the required order
    /// σ_m < σ_s,l < σ_a,l < σ_a,u < σ_s,u < σ_M.
    pub fn new(
        physical_min: f64,
        physical_max: f64,
        lower: Option<Side>,
        upper: Option<Side>,
    ) -> Result<Self, ThresholdError> {
        if physical_min.is_nan() || physical_max.is_nan() || physical_min >= physical_max {
            return Err(ThresholdError::Physical {
                min: physical_min,
                max: physical_max,
            });
        }
        if lower.is_none() && upper.is_none() {
            return Err(ThresholdError::NoSide);
        }
        // The chain of values that must be strictly increasing, with their names.
        let mut chain: Vec<(&'static str, f64)> = vec![("physical minimum σ_m", physical_min)];
        if let Some(l) = lower {
            chain.push(("lower safety threshold σ_s,l", l.safety));
            chain.push(("lower activation threshold σ_a,l", l.activation));
        }
        if let Some(u) = upper {
            chain.push(("upper activation threshold σ_a,u", u.activation));
            chain.push(("upper safety threshold σ_s,u", u.safety));
        }
        chain.push(("physical maximum σ_M", physical_max));
        for &(name, value) in &chain[1..chain.len() - 1] {
            if !value.is_finite() {
                return Err(ThresholdError::NotFinite { name, value });
            }
        }
        for w in chain.windows(2) {
            if w[0].1 >= w[1].1 {
                return Err(ThresholdError::Order {
                    below: w[0].0,
                    below_value: w[0].1,
                    above: w[1].0,
                    above_value: w[1].1,
                });
            }
        }
        Ok(Self {
            physical_min,
            physical_max,
            lower,
            upper,
            release_rate: 0.0,
        })
    }

    /// Hysteresis on deactivation: with δ > 0 an active task is released only when the rest of
    /// the hierarchy moves σ inward faster than δ (σ̇ < −δ in the upper band, σ̇ > δ in the lower),
    /// instead of at any inward rate. Why: when the rest of the hierarchy barely moves σ (σ̇ ≈ 0
    /// in the band, e.g. an optimization twin balancing the operational task), eqs. (11)–(12)
    /// release the task, the rest nudges σ outward, it re-activates and is driven to σ_s, and so
    /// on every other step: a chattering command. Holding the task until the release is clear
    /// is always safe (it only keeps σ at its safety threshold). δ = 0 is the paper's rule.
    ///
    /// # Errors
    /// [`ThresholdError::ReleaseRate`] if δ is negative or not finite.
    pub fn with_release_rate(mut self, delta: f64) -> Result<Self, ThresholdError> {
        if !(delta.is_finite() && delta >= 0.0) {
            return Err(ThresholdError::ReleaseRate(delta));
        }
        self.release_rate = delta;
        Ok(self)
    }

    /// δ of [`Thresholds::with_release_rate`].
    pub fn release_rate(&self) -> f64 {
        self.release_rate
    }

    /// σ_m.
    pub fn physical_min(&self) -> f64 {
        self.physical_min
    }
    /// σ_M.
    pub fn physical_max(&self) -> f64 {
        self.physical_max
    }
    /// The lower side, if any.
    pub fn lower(&self) -> Option<Side> {
        self.lower
    }
    /// The upper side, if any.
    pub fn upper(&self) -> Option<Side> {
        self.upper
    }

    /// Which band σ is in (the activation test of §II).
    #[inline]
    pub fn band(&self, sigma: f64) -> Band {
        if let Some(l) = self.lower {
            if sigma <= l.activation {
                return Band::Lower;
            }
        }
        if let Some(u) = self.upper {
            if sigma >= u.activation {
                return Band::Upper;
            }
        }
        Band::Free
    }

    /// [`Thresholds::band`] with hysteresis on leaving: a task that was in `previous` band stays
    /// in it until σ is beyond that side's activation threshold by [`BAND_HYSTERESIS`] of the
    /// side's band |σ_a − σ_s|. Being in band only makes the task take part in the mode search
    /// (it is inserted only if leaving it out would push it outward), so the hysteresis is
    /// always safe. Without it, a task hovering at its activation threshold (moved inward by
    /// one mode, outward by the next) flickers in and out of the search, and the accepted mode,
    /// and with it the command, flips every step.
    #[inline]
    pub fn band_after(&self, sigma: f64, previous: Band) -> Band {
        let now = self.band(sigma);
        if now != Band::Free {
            return now;
        }
        let within = |s: Option<Side>, beyond: f64| {
            s.is_some_and(|s| beyond <= BAND_HYSTERESIS * (s.activation - s.safety).abs())
        };
        match previous {
            Band::Lower if within(self.lower, sigma - self.lower.map_or(0.0, |l| l.activation)) => {
                Band::Lower
            }
            Band::Upper if within(self.upper, self.upper.map_or(0.0, |u| u.activation) - sigma) => {
                Band::Upper
            }
            _ => Band::Free,
        }
    }

    /// Eq. (10): the desired value of the task while it is active in `band`
    /// (σ_s,l for the lower band, σ_s,u for the upper). `None` in the free band.
    #[inline]
    pub fn desired(&self, band: Band) -> Option<f64> {
        match band {
            Band::Lower => self.lower.map(|s| s.safety),
            Band::Upper => self.upper.map(|s| s.safety),
            Band::Free => None,
        }
    }

    /// Does the task rate σ̇ = J q̇ push σ out of the valid set from `band`?
    /// (The negation of the deactivation conditions (11) and (12), up to the strictness below.)
    ///
    /// - `was_active = true`: the paper's eqs. (11)/(12): the task may leave the hierarchy only if
    ///   σ̇ points strictly inward (σ̇ < 0 in the upper band, σ̇ > 0 in the lower), by more than
    ///   the release rate δ when one is set ([`Thresholds::with_release_rate`]).
    /// - `was_active = false`: a task that has just reached its band stays out if σ̇ does not point
    ///   outward (σ̇ ≤ 0 upper, σ̇ ≥ 0 lower); a tangent motion does not "reach" the threshold.
    #[inline]
    pub fn pushes_outward(&self, band: Band, sigma_dot: f64, was_active: bool) -> bool {
        match (band, was_active) {
            (Band::Upper, true) => sigma_dot >= -self.release_rate,
            (Band::Upper, false) => sigma_dot > 0.0,
            (Band::Lower, true) => sigma_dot <= self.release_rate,
            (Band::Lower, false) => sigma_dot < 0.0,
            (Band::Free, _) => false,
        }
    }

    /// The paper's desired value for the optimization twin (§III): beyond the maximum for a
    /// lower side only, below the minimum for an upper side only, the mid-point of the safety
    /// thresholds for both. `task_max`/`task_min` are the largest/smallest values the task can
    /// take, used for the one-sided cases.
    pub fn twin_desired(&self, task_min: f64, task_max: f64) -> f64 {
        match (self.lower, self.upper) {
            (Some(l), Some(u)) => 0.5 * (l.safety + u.safety),
            (Some(_), None) => task_max,
            (None, Some(_)) => task_min,
            (None, None) => 0.5 * (task_min + task_max),
        }
    }

    /// How far σ is inside the physical limits (negative when outside).
    pub fn margin_to_physical(&self, sigma: f64) -> f64 {
        (sigma - self.physical_min).min(self.physical_max - sigma)
    }

    /// The narrower side's band |σ_a − σ_s| (ε of the paper): the unit in which the command's
    /// limits and the reports measure small passes.
    pub fn band_width(&self) -> f64 {
        [self.lower, self.upper]
            .into_iter()
            .flatten()
            .map(|s| (s.activation - s.safety).abs())
            .fold(f64::INFINITY, f64::min)
    }

    /// How far σ is inside the safety thresholds (negative when past one).
    pub fn margin_to_safety(&self, sigma: f64) -> f64 {
        let lo = self.lower.map_or(f64::INFINITY, |l| sigma - l.safety);
        let hi = self.upper.map_or(f64::INFINITY, |u| u.safety - sigma);
        lo.min(hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn both() -> Thresholds {
        Thresholds::new(
            -2.0,
            2.0,
            Some(Side {
                safety: -1.5,
                activation: -1.4,
            }),
            Some(Side {
                safety: 1.5,
                activation: 1.4,
            }),
        )
        .unwrap()
    }

    #[test]
    fn bands_at_activation_thresholds() {
        let t = both();
        assert_eq!(t.band(0.0), Band::Free);
        assert_eq!(t.band(1.4), Band::Upper);
        assert_eq!(t.band(1.3999), Band::Free);
        assert_eq!(t.band(-1.4), Band::Lower);
        assert_eq!(t.desired(Band::Upper), Some(1.5));
        assert_eq!(t.desired(Band::Lower), Some(-1.5));
        assert_eq!(t.desired(Band::Free), None);
    }

    #[test]
    fn deactivation_conditions_eq_11_12() {
        let t = both();
        // eq. (11): upper band, deactivate only if J q̇ < 0.
        assert!(!t.pushes_outward(Band::Upper, -1e-9, true));
        assert!(t.pushes_outward(Band::Upper, 0.0, true));
        // eq. (12): lower band, deactivate only if J q̇ > 0.
        assert!(!t.pushes_outward(Band::Lower, 1e-9, true));
        assert!(t.pushes_outward(Band::Lower, 0.0, true));
        // Not yet active: tangent motion does not activate.
        assert!(!t.pushes_outward(Band::Upper, 0.0, false));
        assert!(t.pushes_outward(Band::Upper, 1e-9, false));
    }

    #[test]
    fn release_rate_holds_marginal_releases() {
        let t = both().with_release_rate(0.01).unwrap();
        // Active in the upper band: a slow inward rate does not release it, a clear one does.
        assert!(t.pushes_outward(Band::Upper, -0.005, true));
        assert!(!t.pushes_outward(Band::Upper, -0.02, true));
        assert!(t.pushes_outward(Band::Lower, 0.005, true));
        assert!(!t.pushes_outward(Band::Lower, 0.02, true));
        // Activation itself is unchanged.
        assert!(!t.pushes_outward(Band::Upper, 0.0, false));
        assert!(both().with_release_rate(-1.0).is_err());
    }

    #[test]
    fn rejects_misordered_thresholds() {
        let e = Thresholds::new(
            -2.0,
            2.0,
            Some(Side {
                safety: -1.5,
                activation: -1.6,
            }),
            None,
        )
        .unwrap_err();
        assert!(
            matches!(e, ThresholdError::Order { below_value, above_value, .. }
                if below_value == -1.5 && above_value == -1.6),
            "{e:?}"
        );
        assert!(
            e.to_string()
                .contains("σ_s,l = -1.5 must be below lower activation threshold σ_a,l = -1.6"),
            "{e}"
        );
        let e = Thresholds::new(
            -2.0,
            2.0,
            None,
            Some(Side {
                safety: 2.5,
                activation: 1.0,
            }),
        )
        .unwrap_err();
        assert!(e.to_string().contains("σ_M"), "{e}");
        assert!(Thresholds::new(0.0, 1.0, None, None).is_err());
    }

    #[test]
    fn twin_desired_values_follow_section_iii() {
        assert_eq!(both().twin_desired(-2.0, 2.0), 0.0);
        let lower_only = Thresholds::new(
            0.0,
            f64::INFINITY,
            Some(Side {
                safety: 0.01,
                activation: 0.02,
            }),
            None,
        )
        .unwrap();
        assert_eq!(lower_only.twin_desired(0.0, 0.3), 0.3);
    }
}
