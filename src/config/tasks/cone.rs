//! `orientation_cone`: the angle θ [rad] between a tool axis (in the tip frame) and a direction
//! (in the base frame), a one-row task in any role ([`crate::task::OrientationCone`]).
//! Set-based with `safety_max` it keeps the axis within that angle of the direction; its twin
//! (and an optimization entry without `desired`) drives θ to 0, the axis onto the direction.

use nalgebra::{Unit, Vector3};

use super::scalar::{raw_scalar_entry, scalar_entry_common, scalar_of, Span};
use super::{Build, Entry};
use crate::config::fields::{err, R};
use crate::task::{OrientationCone, Task};

raw_scalar_entry! {
    /// An `orientation_cone` entry's keys.
    RawOrientationCone {
        /// The tool axis, in the tip frame (normalized).
        pub(crate) axis: Option<[f64; 3]>,
        /// The cone's direction, in the base frame (normalized).
        pub(crate) direction: Option<[f64; 3]>,
    }
}

impl Entry for RawOrientationCone {
    scalar_entry_common!();

    fn build(&self, b: &mut Build<'_>) -> R<()> {
        let axis = unit(self.axis, b.path, "axis", "the tool axis, in the tip frame")?;
        let direction = unit(
            self.direction,
            b.path,
            "direction",
            "the cone's direction, in the base frame",
        )?;
        let span = Span {
            physical: (0.0, std::f64::consts::PI),
            range: (0.0, std::f64::consts::PI),
            desired: Some(0.0),
        };
        let task = Task::OrientationCone(OrientationCone::new(axis, direction));
        scalar_of!(self).build(task, span, b)
    }
}

/// `key` of the entry at `path`, required: three finite numbers, not all 0, normalized.
fn unit(v: Option<[f64; 3]>, path: &str, key: &str, what: &str) -> R<Unit<Vector3<f64>>> {
    let Some(v) = v else {
        return Err(err(format!("{path}.{key}"), format!("is required: {what}")));
    };
    let n = Vector3::from(v);
    match Unit::try_new(n, 1e-9) {
        Some(u) if n.iter().all(|x| x.is_finite()) => Ok(u),
        _ => Err(err(
            format!("{path}.{key}"),
            format!(
                "{v:?}: must be three finite numbers, not all 0 (a direction; it is normalized)"
            ),
        )),
    }
}
