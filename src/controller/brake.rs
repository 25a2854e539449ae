//! The uniform brake's arithmetic, which the braking envelope (`limits.rs`) and its steering
//! (`steer.rs`) both use: how long the brake takes, and the sides of a set-based level's band
//! with the floor the rule lets a prediction end at. Its own file so that neither of the two
//! imports the other back.

/// The fraction of a side's band |σ_a − σ_s| the envelope's prediction may end past σ_s
/// before a command counts as breaking the rule: numerical slack only (3·10⁻⁶ rad on a Jaco²
/// joint, 1 µm on a 1 cm distance band), so that a task held at its threshold by eq. (10) is
/// not braked for rounding. It is measured from σ_s, never from where σ is ([`Side::floor`]):
/// measured from σ, it let a level past σ_s sink by it again at every tick, 1 µm a tick for
/// 12 s to 0.67 mm past (issue 17, seed 76680 of the 10⁴ obstacle rollouts).
pub const ENVELOPE_SLACK: f64 = 1e-4;

/// What a level already deeper than the slack may still move towards its threshold at one
/// command, as a fraction of its band: the rounding of the steering's projection (10⁻¹¹ m on a
/// 1 cm band), and nothing a run can accumulate.
pub(super) const ROUNDING: f64 = 1e-9;

/// T(u) = max_i |u_i|/a_i: how long the uniform brake takes to bring `u` to rest [s].
pub(super) fn stop_time(u: &[f64], a: &[f64]) -> f64 {
    u.iter()
        .zip(a)
        .map(|(u, a)| u.abs() / a)
        .fold(0.0, f64::max)
}

/// One side of a set-based level's band.
#[derive(Debug, Clone, Copy)]
pub(super) struct Side {
    /// σ − σ_s towards the side (negative: past it).
    pub(super) room: f64,
    /// The direction σ moves in to approach the side: −1 for a lower threshold, +1 for an
    /// upper one.
    pub(super) sign: f64,
    /// σ_s.
    pub(super) safety: f64,
    /// |σ_a − σ_s|.
    pub(super) band: f64,
}

impl Side {
    /// The lowest σ − σ_s the rule lets a command's brake end at: σ_s less
    /// [`ENVELOPE_SLACK`] of the band, or, for a level already deeper (forced there, a start
    /// inside, a threshold moved at run time), where it is now less [`ROUNDING`]: it may stay
    /// or come back, never sink further.
    pub(super) fn floor(&self) -> f64 {
        (-ENVELOPE_SLACK * self.band).min(self.room - ROUNDING * self.band)
    }
}

/// The sides of `row`'s band: a lower threshold, an upper one, or both.
pub(super) fn sides(row: &crate::solver::SafetyRow<'_>) -> impl Iterator<Item = Side> {
    let t = row.thresholds;
    let v = row.value;
    [
        t.lower().map(|s| Side {
            room: v - s.safety,
            sign: -1.0,
            safety: s.safety,
            band: s.activation - s.safety,
        }),
        t.upper().map(|s| Side {
            room: s.safety - v,
            sign: 1.0,
            safety: s.safety,
            band: s.safety - s.activation,
        }),
    ]
    .into_iter()
    .flatten()
}
