//! Waypoint files: an end-effector path for `setik simulate` and for the ROS 2 node's scripts.
//! The file format lives with the other YAML formats; what it produces ([`Waypoint`],
//! [`Limits`]) belongs to [`crate::trajectory`], which so does not depend on the configuration.
//!
//! ```yaml
//! frame: j2s7s300_link_base        # the chain's base link
//! initial_q: [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88]   # optional, rad
//! max_linear_speed: 0.05           # m/s
//! max_angular_speed: 0.3           # rad/s
//! max_linear_acceleration: 0.1     # m/s², optional
//! max_angular_acceleration: 0.6    # rad/s², optional
//! waypoints:
//!   - position: [0.30, -0.20, 0.50]
//!     orientation_xyzw: [0, 0, 0, 1]   # optional: keep the current orientation
//!     hold_s: 0.5                       # optional
//! ```

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::Deserialize;

use super::ConfigError;
use crate::trajectory::{Limits, Waypoint};

/// A validated waypoint file.
#[derive(Debug, Clone, PartialEq)]
pub struct WaypointFile {
    /// Frame the positions are in (must be the chain's base link).
    pub frame: String,
    /// Starting configuration for offline simulation [rad].
    pub initial_q: Option<Vec<f64>>,
    /// Trajectory bounds.
    pub limits: Limits,
    /// The path.
    pub waypoints: Vec<Waypoint>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    frame: String,
    initial_q: Option<Vec<f64>>,
    max_linear_speed: f64,
    max_angular_speed: f64,
    max_linear_acceleration: Option<f64>,
    max_angular_acceleration: Option<f64>,
    waypoints: Vec<RawWaypoint>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWaypoint {
    position: Vec<f64>,
    orientation_xyzw: Option<Vec<f64>>,
    hold_s: Option<f64>,
}

/// A position or a quaternion that is not one: the values given and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum VectorError {
    /// The wrong number of entries.
    #[error("has {got} entries; {what}")]
    Len {
        /// Entries given.
        got: usize,
        /// What the value is.
        what: &'static str,
    },
    /// A NaN or infinite entry.
    #[error("{values:?} has the non-finite entry {entry}")]
    NonFinite {
        /// The values given.
        values: Vec<f64>,
        /// The first non-finite one.
        entry: f64,
    },
    /// A quaternion of norm 0.
    #[error("{values:?} is the zero quaternion; a rotation needs norm 1")]
    ZeroQuaternion {
        /// The values given.
        values: Vec<f64>,
    },
    /// A quaternion whose norm is not 1.
    #[error("{values:?} has norm {norm:.6}; a rotation quaternion must have norm 1 (±1e-3)")]
    Norm {
        /// The values given.
        values: Vec<f64>,
        /// Their norm.
        norm: f64,
    },
}

/// `v` has `len` entries, all finite.
fn finite_entries(v: &[f64], len: usize, what: &'static str) -> Result<(), VectorError> {
    if v.len() != len {
        return Err(VectorError::Len { got: v.len(), what });
    }
    match v.iter().find(|x| !x.is_finite()) {
        Some(&entry) => Err(VectorError::NonFinite {
            values: v.to_vec(),
            entry,
        }),
        None => Ok(()),
    }
}

/// Check a quaternion given as `[x, y, z, w]`: four finite numbers of unit norm (±1e-3).
///
/// # Errors
/// [`VectorError`], naming the values and what is allowed.
pub fn unit_quaternion_xyzw(v: &[f64]) -> Result<UnitQuaternion<f64>, VectorError> {
    finite_entries(v, 4, "a quaternion is [x, y, z, w]")?;
    let q = Quaternion::new(v[3], v[0], v[1], v[2]);
    let n = q.norm();
    if n < 1e-9 {
        return Err(VectorError::ZeroQuaternion { values: v.to_vec() });
    }
    if (n - 1.0).abs() > 1e-3 {
        return Err(VectorError::Norm {
            values: v.to_vec(),
            norm: n,
        });
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

/// Check a position `[x, y, z]` of finite numbers.
///
/// # Errors
/// [`VectorError`], naming the values.
pub fn position(v: &[f64]) -> Result<Vector3<f64>, VectorError> {
    finite_entries(v, 3, "a position is [x, y, z] in metres")?;
    Ok(Vector3::new(v[0], v[1], v[2]))
}

fn positive(v: f64, key: &str) -> Result<f64, ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ConfigError::at(
            key,
            format!("{v}: must be a finite number > 0"),
        ))
    }
}

impl WaypointFile {
    /// Parse and validate waypoint YAML. `source` names the text in errors.
    ///
    /// # Errors
    /// [`ConfigError`] naming the waypoint and field: NaN, a zero or unnormalised quaternion,
    /// wrong lengths, a negative hold, non-positive speeds, unknown keys.
    pub fn from_str(text: &str, source: &str) -> Result<Self, ConfigError> {
        let raw: RawFile = crate::config::parse_yaml(text, source)?;
        let wrap = |e: ConfigError| e.in_file(source);
        let linear_speed = positive(raw.max_linear_speed, "max_linear_speed").map_err(wrap)?;
        let angular_speed = positive(raw.max_angular_speed, "max_angular_speed").map_err(wrap)?;
        let linear_acceleration = positive(
            raw.max_linear_acceleration.unwrap_or(2.0 * linear_speed),
            "max_linear_acceleration",
        )
        .map_err(wrap)?;
        let angular_acceleration = positive(
            raw.max_angular_acceleration.unwrap_or(2.0 * angular_speed),
            "max_angular_acceleration",
        )
        .map_err(wrap)?;
        if let Some(q) = &raw.initial_q {
            if let Some((i, x)) = q.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(wrap(ConfigError::at(
                    format!("initial_q[{i}]"),
                    format!("{x}: joint positions must be finite"),
                )));
            }
        }
        if raw.waypoints.is_empty() {
            return Err(wrap(ConfigError::at(
                "waypoints",
                "is empty: give at least one waypoint",
            )));
        }
        let mut waypoints = Vec::with_capacity(raw.waypoints.len());
        for (i, w) in raw.waypoints.iter().enumerate() {
            let at = |field: &str, m: String| {
                wrap(ConfigError::at(format!("waypoints[{i}].{field}"), m))
            };
            let p = position(&w.position).map_err(|m| at("position", m.to_string()))?;
            let o = match &w.orientation_xyzw {
                Some(v) => Some(
                    unit_quaternion_xyzw(v).map_err(|m| at("orientation_xyzw", m.to_string()))?,
                ),
                None => None,
            };
            let hold_s = w.hold_s.unwrap_or(0.0);
            if !(hold_s.is_finite() && hold_s >= 0.0) {
                return Err(at(
                    "hold_s",
                    format!("{hold_s}: must be a finite number ≥ 0 [s]"),
                ));
            }
            waypoints.push(Waypoint {
                position: p,
                orientation: o,
                hold_s,
            });
        }
        Ok(Self {
            frame: raw.frame,
            initial_q: raw.initial_q,
            limits: Limits {
                linear_speed,
                angular_speed,
                linear_acceleration,
                angular_acceleration,
            },
            waypoints,
        })
    }

    /// Read and validate a waypoint file.
    ///
    /// # Errors
    /// As [`WaypointFile::from_str`], plus an unreadable file.
    pub fn load(path: &std::path::Path) -> Result<Self, crate::Error> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::Error::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Ok(Self::from_str(&text, &path.display().to_string())?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = "frame: b\nmax_linear_speed: 0.05\nmax_angular_speed: 0.3\nwaypoints:\n  - position: [0.3, -0.2, 0.5]\n    orientation_xyzw: [0, 0, 0, 1]\n    hold_s: 0.5\n  - position: [0.3, 0.2, 0.5]\n";

    #[test]
    fn parses_a_valid_file() {
        let f = WaypointFile::from_str(OK, "t").unwrap();
        assert_eq!(f.waypoints.len(), 2);
        assert_eq!(f.waypoints[0].hold_s, 0.5);
        assert!(f.waypoints[1].orientation.is_none());
        assert_eq!(f.limits.linear_acceleration, 0.1);
    }

    fn error_of(text: &str) -> String {
        WaypointFile::from_str(text, "t").unwrap_err().to_string()
    }

    #[test]
    fn errors_name_the_waypoint_and_field() {
        let e = error_of(&OK.replace("[0.3, 0.2, 0.5]", "[0.3, .nan, 0.5]"));
        assert!(
            e.contains("waypoints[1].position") && e.contains("NaN"),
            "{e}"
        );
        let e = error_of(&OK.replace("[0, 0, 0, 1]", "[0, 0, 0, 0]"));
        assert!(
            e.contains("waypoints[0].orientation_xyzw") && e.contains("zero quaternion"),
            "{e}"
        );
        let e = error_of(&OK.replace("[0, 0, 0, 1]", "[0, 0, 0, 2]"));
        assert!(e.contains("norm 2.0"), "{e}");
        let e = error_of(&OK.replace("[0.3, 0.2, 0.5]", "[0.3, 0.2]"));
        assert!(
            e.contains("waypoints[1].position") && e.contains("2 entries"),
            "{e}"
        );
        let e = error_of(&OK.replace("hold_s: 0.5", "hold_s: -1"));
        assert!(e.contains("waypoints[0].hold_s"), "{e}");
        let e = error_of(&OK.replace("max_linear_speed: 0.05", "max_linear_speed: 0"));
        assert!(e.contains("max_linear_speed"), "{e}");
    }
}
