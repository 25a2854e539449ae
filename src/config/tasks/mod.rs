//! The entries of `hierarchy:`, one task kind per file: its raw struct with only its keys, how it
//! builds its levels and twins, and how a parameter writes into it. Adding a kind is its file
//! here, its task in `src/task/`, and one variant in [`Kind`] and [`RawLevel`].
//!
//! # Two-step parse
//! serde's internally tagged enums (`#[serde(tag = "task")]`) buffer an entry before choosing
//! its variant, which loses serde-saphyr's per-key locations and its acceptance of integers for
//! doubles. So a configuration is read twice ([`parse`]): first each entry's `name`, `task` and
//! `role` ([`RawHeader`]), checked here with their messages; then the whole document with every
//! entry read, with full locations, as its kind's struct, which refuses any key not its own
//! (`deny_unknown_fields`). serde has no way to hand a derived field's deserializer a context,
//! so the kinds found in the first step reach [`RawLevel`]'s `Deserialize` through a queue local
//! to the thread and to the parse ([`KindQueue`]).

mod cone;
pub(crate) mod distance;
mod frame;
mod joint_limits;
mod scalar;

use std::cell::RefCell;
use std::collections::VecDeque;

use serde::Deserialize;
use serde_saphyr::Spanned;

use super::collision::Collision;
use super::fields::{err, RawGain, R};
use crate::config::ConfigError;
use crate::hierarchy::Level;
use crate::model::Model;
use crate::task::{Target, Task};

pub(crate) use cone::RawOrientationCone;
pub(crate) use distance::{RawObstacleDistance, RawPlane, RawSelfCollision};
pub(crate) use frame::RawFrame;
pub(crate) use joint_limits::RawJointLimits;
pub use scalar::sampled_max_manipulability;
pub(crate) use scalar::{RawJointPosition, RawManipulability};

/// `role:` of an entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawRole {
    Equality,
    SetBased,
    Optimization,
}

impl RawRole {
    const NAMES: [(&'static str, RawRole); 3] = [
        ("equality", RawRole::Equality),
        ("set_based", RawRole::SetBased),
        ("optimization", RawRole::Optimization),
    ];

    /// As the YAML spells it.
    pub(crate) fn name(self) -> &'static str {
        Self::NAMES
            .iter()
            .find(|(_, r)| *r == self)
            .map_or("?", |(n, _)| n)
    }
}

/// A task kind, as `task:` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Position,
    Orientation,
    Pose,
    JointPosition,
    JointLimits,
    Manipulability,
    Plane,
    ObstacleDistance,
    SelfCollision,
    OrientationCone,
}

impl Kind {
    /// Every kind, in the order the errors list them.
    const ALL: [(&'static str, Kind); 10] = [
        ("position", Kind::Position),
        ("orientation", Kind::Orientation),
        ("pose", Kind::Pose),
        ("joint_position", Kind::JointPosition),
        ("joint_limits", Kind::JointLimits),
        ("manipulability", Kind::Manipulability),
        ("plane", Kind::Plane),
        ("obstacle_distance", Kind::ObstacleDistance),
        ("self_collision", Kind::SelfCollision),
        ("orientation_cone", Kind::OrientationCone),
    ];

    fn from_name(s: &str) -> Option<Kind> {
        Self::ALL.iter().find(|(n, _)| *n == s).map(|(_, k)| *k)
    }
}

/// What the first step reads of an entry (its other keys are read in the second).
#[derive(Debug, Deserialize)]
pub(crate) struct RawHeader {
    name: String,
    task: String,
    role: String,
}

/// The first step's view of a configuration: the entries' headers only.
#[derive(Debug, Deserialize)]
pub(crate) struct RawHeaders {
    hierarchy: Vec<Spanned<RawHeader>>,
}

impl RawHeaders {
    /// Each entry's kind, checking its `task:` and `role:`, and that its `name:` is its own.
    fn kinds(&self) -> R<Vec<Kind>> {
        let mut names = std::collections::HashSet::new();
        self.hierarchy
            .iter()
            .enumerate()
            .map(|(i, h)| {
                let path = format!("hierarchy[{i}]");
                let at = |e: ConfigError| e.at_line(h.referenced.line(), h.referenced.column());
                if !names.insert(h.value.name.as_str()) {
                    return Err(at(err(
                        format!("{path}.name"),
                        format!(
                            "{:?} is used twice: level names must be unique",
                            h.value.name
                        ),
                    )));
                }
                let Some(kind) = Kind::from_name(&h.value.task) else {
                    let names: Vec<&str> = Kind::ALL.iter().map(|(n, _)| *n).collect();
                    return Err(at(err(
                        format!("{path}.task"),
                        format!("{:?}: allowed tasks are {}", h.value.task, names.join(", ")),
                    )));
                };
                if !RawRole::NAMES.iter().any(|(n, _)| *n == h.value.role) {
                    return Err(at(err(
                        format!("{path}.role"),
                        format!(
                            "{:?}: allowed roles are equality, set_based, optimization",
                            h.value.role
                        ),
                    )));
                }
                Ok(kind)
            })
            .collect()
    }

    /// The entry (index, kind) the location `line`:`column` is in: the last that starts at or
    /// before it.
    fn entry_at(&self, kinds: &[Kind], line: u64, column: u64) -> Option<(usize, Kind)> {
        let at = |h: &Spanned<RawHeader>| (h.referenced.line(), h.referenced.column());
        let i = self
            .hierarchy
            .iter()
            .rposition(|h| at(h) <= (line, column))?;
        Some((i, *kinds.get(i)?))
    }
}

thread_local! {
    /// The kinds of the entries still to be read by the parse running on this thread.
    static KINDS: RefCell<VecDeque<Kind>> = const { RefCell::new(VecDeque::new()) };
}

/// The kinds handed to [`RawLevel`]'s `Deserialize` for one parse; emptied when dropped, so a
/// failed parse leaves nothing for the next.
struct KindQueue;

impl KindQueue {
    fn fill(kinds: &[Kind]) -> Self {
        KINDS.with(|q| {
            let mut q = q.borrow_mut();
            q.clear();
            q.extend(kinds.iter().copied());
        });
        KindQueue
    }
}

impl Drop for KindQueue {
    fn drop(&mut self) {
        KINDS.with(|q| q.borrow_mut().clear());
    }
}

/// Parse a configuration's YAML in two steps (module docs) as `T` (the `RawConfig`).
pub(crate) fn parse<T: for<'de> Deserialize<'de>>(text: &str, source: &str) -> R<T> {
    // The first step skips what it does not read, and a skipped `.nan` (a bad radius, which the
    // second step reports with its path) must not fail it.
    let skip_any = serde_saphyr::options! {
        non_finite_float_policy: serde_saphyr::NonFiniteFloatPolicy::PassThrough,
    };
    let headers: RawHeaders = serde_saphyr::from_str_with_options(text, skip_any)
        .map_err(|e| super::error::yaml_error(&e, source))?;
    let kinds = headers.kinds().map_err(|e| e.in_file(source))?;
    let _queue = KindQueue::fill(&kinds);
    serde_saphyr::from_str(text).map_err(|e| {
        if let serde_saphyr::Error::SerdeUnknownField {
            field,
            expected,
            location,
        } = e.without_snippet()
        {
            // The entry's own keys, not a nested struct's (a joint of `joints:`).
            let entry = headers
                .entry_at(&kinds, location.line(), location.column())
                .filter(|(_, kind)| keys(*kind) == expected.as_slice());
            if let Some((i, kind)) = entry {
                return unknown_key(i, kind, field, expected)
                    .in_file(source)
                    .at_line(location.line(), location.column());
            }
        }
        super::error::yaml_error(&e, source)
    })
}

/// A key that entry `i`, of `kind`, does not have: another kind's key "does not apply", any
/// other is unknown; either way its own keys are listed.
fn unknown_key(i: usize, kind: Kind, field: &str, expected: &[&str]) -> ConfigError {
    let task = Kind::ALL
        .iter()
        .find(|(_, k)| *k == kind)
        .map_or("?", |(n, _)| n);
    let elsewhere = Kind::ALL.iter().any(|(_, k)| keys(*k).contains(&field));
    let why = if elsewhere {
        format!("does not apply to a {task} task")
    } else {
        format!("unknown key for a {task} task")
    };
    err(
        format!("hierarchy[{i}].{field}"),
        format!("{why}; its keys are: {}", expected.join(", ")),
    )
}

/// The keys of `kind`: its struct's fields, as serde declares them.
fn keys(kind: Kind) -> &'static [&'static str] {
    match kind {
        Kind::Position | Kind::Orientation | Kind::Pose => struct_fields::<RawFrame>(),
        Kind::JointPosition => struct_fields::<RawJointPosition>(),
        Kind::JointLimits => struct_fields::<RawJointLimits>(),
        Kind::Manipulability => struct_fields::<RawManipulability>(),
        Kind::Plane => struct_fields::<RawPlane>(),
        Kind::ObstacleDistance => struct_fields::<RawObstacleDistance>(),
        Kind::SelfCollision => struct_fields::<RawSelfCollision>(),
        Kind::OrientationCone => struct_fields::<RawOrientationCone>(),
    }
}

/// The field names a derived `Deserialize` struct asks its deserializer for (the technique of
/// serde-aux's `serde_introspect`): so a kind's keys are written once, in its struct.
fn struct_fields<T: for<'de> Deserialize<'de>>() -> &'static [&'static str] {
    use serde::de::{Error as _, Visitor};
    /// Fails every request, keeping the field names of a struct's.
    struct Probe<'a>(&'a mut &'static [&'static str]);
    impl<'de> serde::Deserializer<'de> for Probe<'_> {
        type Error = serde::de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(Self::Error::custom("field names only"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            *self.0 = fields;
            Err(Self::Error::custom("field names only"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
            byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map
            enum identifier ignored_any
        }
    }
    let mut fields: &'static [&'static str] = &[];
    let _ = T::deserialize(Probe(&mut fields));
    fields
}

/// An entry of `hierarchy:`, as its kind reads it.
#[derive(Debug, Clone)]
pub(crate) enum RawLevel {
    Frame(RawFrame),
    JointPosition(RawJointPosition),
    JointLimits(RawJointLimits),
    Manipulability(RawManipulability),
    Plane(RawPlane),
    ObstacleDistance(RawObstacleDistance),
    SelfCollision(RawSelfCollision),
    OrientationCone(RawOrientationCone),
}

impl<'de> Deserialize<'de> for RawLevel {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let Some(kind) = KINDS.with(|q| q.borrow_mut().pop_front()) else {
            return Err(serde::de::Error::custom(
                "a hierarchy entry read outside config::tasks::parse, which knows its kind",
            ));
        };
        Ok(match kind {
            Kind::Position | Kind::Orientation | Kind::Pose => {
                Self::Frame(RawFrame::deserialize(d)?)
            }
            Kind::JointPosition => Self::JointPosition(RawJointPosition::deserialize(d)?),
            Kind::JointLimits => Self::JointLimits(RawJointLimits::deserialize(d)?),
            Kind::Manipulability => Self::Manipulability(RawManipulability::deserialize(d)?),
            Kind::Plane => Self::Plane(RawPlane::deserialize(d)?),
            Kind::ObstacleDistance => Self::ObstacleDistance(RawObstacleDistance::deserialize(d)?),
            Kind::SelfCollision => Self::SelfCollision(RawSelfCollision::deserialize(d)?),
            Kind::OrientationCone => Self::OrientationCone(RawOrientationCone::deserialize(d)?),
        })
    }
}

/// `$body` with `$l` bound to the entry's struct, whatever its kind.
macro_rules! each_kind {
    ($level:expr, $l:ident => $body:expr) => {
        match $level {
            RawLevel::Frame($l) => $body,
            RawLevel::JointPosition($l) => $body,
            RawLevel::JointLimits($l) => $body,
            RawLevel::Manipulability($l) => $body,
            RawLevel::Plane($l) => $body,
            RawLevel::ObstacleDistance($l) => $body,
            RawLevel::SelfCollision($l) => $body,
            RawLevel::OrientationCone($l) => $body,
        }
    };
}

/// What every kind has: `name`, `task`, `role`, `gain`, and its own λ_max and ε.
pub(crate) trait Entry {
    fn name(&self) -> &str;
    /// `task:`, the kind's name.
    fn task(&self) -> &str;
    /// This entry's own λ_max and ε, the solver's where not given.
    fn damping(&self) -> (Option<f64>, Option<f64>);
    /// The slot of a number the parameters may set (`tasks.<entry>.<field>`), if this kind
    /// has that field.
    fn number(&mut self, field: &str) -> Option<&mut Option<f64>>;
    fn gain_mut(&mut self) -> &mut Option<RawGain>;
    /// Build the entry's levels and twins.
    fn build(&self, b: &mut Build<'_>) -> R<()>;
}

/// A kind's raw struct: the keys every kind has (`name`, `task`, `role`, `gain`, and the
/// entry's own λ_max `damping` and ε `singular_value_threshold`), then its own. One macro
/// rather than a `#[serde(flatten)]` common struct, which would buffer the entry (module docs).
macro_rules! raw_entry {
    ($(#[$meta:meta])* $name:ident { $($own:tt)* }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        pub(crate) struct $name {
            pub(crate) name: String,
            pub(crate) task: String,
            pub(crate) role: crate::config::tasks::RawRole,
            pub(crate) gain: Option<crate::config::fields::RawGain>,
            pub(crate) damping: Option<f64>,
            pub(crate) singular_value_threshold: Option<f64>,
            $($own)*
        }
    };
}
pub(crate) use raw_entry;

/// The fields every kind's struct declares first (`name`, `task`, `role`, `gain`, `damping`,
/// `singular_value_threshold`): [`Entry`]'s common part, and the number slots for
/// `$field`s.
macro_rules! entry_common {
    ($($field:ident),* $(,)?) => {
        fn name(&self) -> &str {
            &self.name
        }
        fn task(&self) -> &str {
            &self.task
        }
        fn damping(&self) -> (Option<f64>, Option<f64>) {
            (self.damping, self.singular_value_threshold)
        }
        fn gain_mut(&mut self) -> &mut Option<crate::config::fields::RawGain> {
            &mut self.gain
        }
        fn number(&mut self, field: &str) -> Option<&mut Option<f64>> {
            match field {
                "damping" => return Some(&mut self.damping),
                "singular_value_threshold" => return Some(&mut self.singular_value_threshold),
                _ => {}
            }
            $(if field == stringify!($field) {
                return Some(&mut self.$field);
            })*
            None
        }
    };
}
pub(crate) use entry_common;

impl RawLevel {
    /// The entry as its kind.
    pub(crate) fn entry(&self) -> &dyn Entry {
        each_kind!(self, l => l)
    }

    /// The entry as its kind, to set a field.
    pub(crate) fn entry_mut(&mut self) -> &mut dyn Entry {
        each_kind!(self, l => l)
    }

    /// `name:`.
    pub(crate) fn name(&self) -> &str {
        self.entry().name()
    }

    /// The safety and activation margins of a `joint_limits` entry, which its parameters
    /// show instead of per-joint thresholds.
    pub(crate) fn joint_margins(&self) -> Option<(f64, f64)> {
        match self {
            RawLevel::JointLimits(l) => Some(l.margins()),
            _ => None,
        }
    }
}

/// An optimization twin, appended after every YAML level.
pub(crate) struct Twin {
    /// The YAML entry it comes from.
    pub(crate) path: String,
    pub(crate) name: String,
    pub(crate) task: Task,
    pub(crate) desired: Target,
    pub(crate) gain: f64,
    /// The (first) set-based level it serves.
    pub(crate) twin_of: usize,
}

/// What an entry builds with, and where its levels and twins go.
pub(crate) struct Build<'a> {
    /// The entry's YAML path (`hierarchy[2]`).
    pub(crate) path: &'a str,
    pub(crate) model: &'a Model,
    pub(crate) collision: &'a Collision,
    pub(crate) rate_hz: f64,
    pub(crate) levels: &'a mut Vec<Level>,
    pub(crate) twins: &'a mut Vec<Twin>,
}

impl Build<'_> {
    /// "a <task> task", as the errors name the entry.
    pub(crate) fn what(&self, task: &str) -> String {
        format!("a {task} task")
    }
}
