//! The field checks every part of the configuration shares: a number's range, a gain, a point,
//! with the error at the YAML path. Below `validate`, `collision` and the task kinds (`tasks/`),
//! which all use them and none of which this module knows.

use nalgebra::Vector3;
use serde::Deserialize;

use super::ConfigError;
use crate::hierarchy::{Level, LevelError, MAX_ROWS};

pub(crate) type R<T> = Result<T, ConfigError>;

/// A validation error at YAML path `path`: `msg` is a message or a core error (a
/// [`crate::set_based::ThresholdError`], a [`crate::ModelError`]), shown as text.
pub(crate) fn err(path: impl Into<String>, msg: impl std::fmt::Display) -> ConfigError {
    ConfigError::at(path, msg.to_string())
}

/// A level the checks above let through; should `Level::new` still refuse it, its reason, at
/// the entry.
pub(crate) fn built(level: Result<Level, LevelError>, path: &str) -> R<Level> {
    level.map_err(|e| err(path, e.to_string()))
}

/// Refuse keys that a kind has but that do not apply to this entry's role or options.
pub(crate) fn forbid(path: &str, what: &str, keys: &[(&str, bool)]) -> R<()> {
    for (k, present) in keys {
        if *present {
            return Err(err(
                format!("{path}.{k}"),
                format!("does not apply to {what}"),
            ));
        }
    }
    Ok(())
}

pub(crate) fn finite(v: f64, path: &str) -> R<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(err(path, format!("{v}: must be a finite number")))
    }
}

pub(crate) fn positive(v: Option<f64>, default: f64, path: &str) -> R<f64> {
    let v = v.unwrap_or(default);
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(err(path, format!("{v}: must be a finite number > 0")))
    }
}

pub(crate) fn nonneg(v: Option<f64>, default: f64, path: &str) -> R<f64> {
    let v = v.unwrap_or(default);
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(err(path, format!("{v}: must be a finite number ≥ 0")))
    }
}

/// `key` of the entry at `path`, required for `what`: three finite numbers [m].
pub(crate) fn finite3(v: Option<[f64; 3]>, path: &str, key: &str, what: &str) -> R<Vector3<f64>> {
    let Some(v) = v else {
        return Err(err(
            format!("{path}.{key}"),
            format!("is required for {what}"),
        ));
    };
    if v.iter().any(|x| !x.is_finite()) {
        return Err(err(
            format!("{path}.{key}"),
            format!("{v:?}: every entry must be a finite number [m]"),
        ));
    }
    Ok(Vector3::from(v))
}

/// Per-row gains: one number for every row, or one per row.
#[derive(Debug, Clone)]
pub(crate) enum RawGain {
    Uniform(f64),
    Rows(Vec<f64>),
}

// Hand-written rather than `#[serde(untagged)]`, whose error ("data did not match any variant")
// names neither the value nor what is allowed.
impl<'de> Deserialize<'de> for RawGain {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = RawGain;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a gain: a number [1/s], or a list of one number per task row")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<RawGain, E> {
                Ok(RawGain::Uniform(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<RawGain, E> {
                Ok(RawGain::Uniform(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<RawGain, E> {
                Ok(RawGain::Uniform(v as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<RawGain, A::Error> {
                let mut rows = Vec::new();
                while let Some(v) = seq.next_element::<f64>()? {
                    rows.push(v);
                }
                Ok(RawGain::Rows(rows))
            }
        }
        d.deserialize_any(V)
    }
}

/// The gains of an `m`-row task: `g` (one number, or one per row), else `default`.
pub(crate) fn gains(
    g: &Option<RawGain>,
    m: usize,
    default: f64,
    path: &str,
    rate_hz: f64,
) -> R<[f64; MAX_ROWS]> {
    let mut out = [default; MAX_ROWS];
    match g {
        None => {}
        Some(RawGain::Uniform(v)) => out = [*v; MAX_ROWS],
        Some(RawGain::Rows(v)) => {
            if v.len() != m {
                return Err(err(
                    format!("{path}.gain"),
                    format!(
                        "has {} entries; this task has {m} rows (give {m} numbers or one)",
                        v.len()
                    ),
                ));
            }
            out[..m].copy_from_slice(v);
        }
    }
    for v in &out[..m] {
        check_gain(*v, &format!("{path}.gain"), rate_hz)?;
    }
    Ok(out)
}

/// A twin's gain: `twin_gain`, 1/s by default.
pub(crate) fn twin_gain(g: Option<f64>, path: &str, rate_hz: f64) -> R<f64> {
    let g = g.unwrap_or(1.0);
    check_gain(g, &format!("{path}.twin_gain"), rate_hz)?;
    Ok(g)
}

fn check_gain(v: f64, path: &str, rate_hz: f64) -> R<()> {
    // The discrete CLIK σ̃_{k+1} = (1 − K·dt) σ̃_k overshoots for K·dt > 1.
    if !(v.is_finite() && v >= 0.0 && v <= rate_hz) {
        return Err(err(
            path,
            format!(
                "gain {v}: must be in [0, rate_hz = {rate_hz}] 1/s (K·dt > 1 makes the discrete loop overshoot)"
            ),
        ));
    }
    Ok(())
}
