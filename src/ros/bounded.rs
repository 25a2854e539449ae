//! Bounded decoding of what the node reads: every sequence and string of a message it
//! subscribes to or a request it answers is refused *while it is decoded*, once it passes its
//! limit, so that a 10⁶-pose `~/path` never becomes 10⁶ poses in memory. The refusal names the
//! field, its size and the limit (`poses has 1000000 entries; at most 10000
//! (node.max_path_poses)`); the reader that got it says so on `~/events` and drops the message,
//! and nothing queued changes.
//!
//! The limits are the running configuration's `node.max_*` keys ([`WireLimits`]), set once at
//! start for the process ([`set`]): serde gives a field's decoder no context, and the
//! alternative, a hand-written `DeserializeSeed` per message type, is a second definition of
//! every message. A library host running several nodes in one process gets the last one's
//! limits.
//!
//! What RustDDS does before setik sees a sample is outside this: a fragmented sample is
//! assembled in a buffer of the size its first fragment announces (RustDDS 0.15,
//! `rtps/fragment_assembler.rs`, `AssemblyBuffer::new`: `BytesMut::with_capacity(data_size)`
//! with `data_size` a u32 from the wire), and neither RustDDS nor ros2-client has a setting that
//! bounds it. docs/ros-interface.md says so and what to do about it.

use std::fmt;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::de::{self, Deserialize, Deserializer, SeqAccess, Visitor};

pub use crate::config::WireLimits;

/// Why a message was dropped before setik saw it: it does not decode, and past a field's limit
/// the reason names the field, its size and the limit.
pub(crate) fn undecodable(e: &impl fmt::Display) -> String {
    format!("the message does not decode: {e}; nothing queued changes")
}

/// What every refusal for a field past its limit says before the limit (`…; at most N (key)`):
/// how a request that does not decode is told from one past a limit ([`super::params::over_limit`]).
pub(crate) const PAST_LIMIT: &str = "; at most ";

/// A kind of limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Limit {
    PathPoses,
    JointNames,
    Markers,
    MarkerPoints,
    TfTransforms,
    StringBytes,
    UrdfBytes,
}

impl Limit {
    const ALL: [Limit; 7] = [
        Limit::PathPoses,
        Limit::JointNames,
        Limit::Markers,
        Limit::MarkerPoints,
        Limit::TfTransforms,
        Limit::StringBytes,
        Limit::UrdfBytes,
    ];

    /// Its configuration key.
    pub(crate) fn key(self) -> &'static str {
        match self {
            Limit::PathPoses => "node.max_path_poses",
            Limit::JointNames => "node.max_joint_names",
            Limit::Markers => "node.max_markers",
            Limit::MarkerPoints => "node.max_marker_points",
            Limit::TfTransforms => "node.max_tf_transforms",
            Limit::StringBytes => "node.max_string_bytes",
            Limit::UrdfBytes => "node.max_urdf_bytes",
        }
    }

    fn of(self, l: &WireLimits) -> usize {
        match self {
            Limit::PathPoses => l.path_poses,
            Limit::JointNames => l.joint_names,
            Limit::Markers => l.markers,
            Limit::MarkerPoints => l.marker_points,
            Limit::TfTransforms => l.tf_transforms,
            Limit::StringBytes => l.string_bytes,
            Limit::UrdfBytes => l.urdf_bytes,
        }
    }

    /// The limit in force.
    pub(crate) fn get(self) -> usize {
        LIMITS[self as usize].load(Ordering::Relaxed)
    }
}

/// The limits in force, [`WireLimits::DEFAULT`] until [`set`].
static LIMITS: [AtomicUsize; 7] = {
    let d = WireLimits::DEFAULT;
    [
        AtomicUsize::new(d.path_poses),
        AtomicUsize::new(d.joint_names),
        AtomicUsize::new(d.markers),
        AtomicUsize::new(d.marker_points),
        AtomicUsize::new(d.tf_transforms),
        AtomicUsize::new(d.string_bytes),
        AtomicUsize::new(d.urdf_bytes),
    ]
};

/// Make `l` the limits of this process's decoding.
pub fn set(l: &WireLimits) {
    for k in Limit::ALL {
        LIMITS[k as usize].store(k.of(l), Ordering::Relaxed);
    }
}

/// A sequence field `field` of at most `limit`'s entries. Past it, the rest is read and
/// dropped one by one (to say how many there were) and the message is refused.
pub(crate) fn seq<'de, D, T>(d: D, field: &'static str, limit: Limit) -> Result<Vec<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    struct Bounded<T> {
        field: &'static str,
        limit: Limit,
        max: usize,
        t: PhantomData<T>,
    }
    impl<'de, T: Deserialize<'de>> Visitor<'de> for Bounded<T> {
        type Value = Vec<T>;
        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(f, "at most {} entries of {}", self.max, self.field)
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<T>, A::Error> {
            let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(self.max).min(64));
            while let Some(v) = seq.next_element::<T>()? {
                if out.len() == self.max {
                    // The rest is read one at a time and dropped, to say how many there were
                    // (CDR is not self-describing: it cannot be skipped unread).
                    let mut n = out.len() + 1;
                    while seq.next_element::<T>()?.is_some() {
                        n += 1;
                    }
                    return Err(de::Error::custom(format!(
                        "{} has {n} entries{PAST_LIMIT}{} ({})",
                        self.field,
                        self.max,
                        self.limit.key()
                    )));
                }
                out.push(v);
            }
            Ok(out)
        }
    }
    d.deserialize_seq(Bounded {
        field,
        limit,
        max: limit.get(),
        t: PhantomData,
    })
}

/// A string field `field` of at most `limit`'s bytes, refused before it is copied.
pub(crate) fn string<'de, D>(d: D, field: &'static str, limit: Limit) -> Result<String, D::Error>
where
    D: Deserializer<'de>,
{
    struct Bounded {
        field: &'static str,
        limit: Limit,
        max: usize,
    }
    impl Visitor<'_> for Bounded {
        type Value = String;
        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(
                f,
                "a string of at most {} bytes for {}",
                self.max, self.field
            )
        }
        fn visit_str<E: de::Error>(self, s: &str) -> Result<String, E> {
            if s.len() > self.max {
                return Err(E::custom(format!(
                    "{} is {} bytes{PAST_LIMIT}{} ({})",
                    self.field,
                    s.len(),
                    self.max,
                    self.limit.key()
                )));
            }
            Ok(s.to_string())
        }
    }
    d.deserialize_str(Bounded {
        field,
        limit,
        max: limit.get(),
    })
}

/// Strings of a sequence each bounded, the sequence too.
pub(crate) fn strings<'de, D>(
    d: D,
    field: &'static str,
    limit: Limit,
) -> Result<Vec<String>, D::Error>
where
    D: Deserializer<'de>,
{
    /// One name, bounded by `max_string_bytes`.
    struct Name(String);
    impl<'de> Deserialize<'de> for Name {
        fn deserialize<D2: Deserializer<'de>>(d: D2) -> Result<Self, D2::Error> {
            string(d, "a name", Limit::StringBytes).map(Name)
        }
    }
    Ok(seq::<D, Name>(d, field, limit)?
        .into_iter()
        .map(|n| n.0)
        .collect())
}

/// `deserialize_with` functions, one per field (serde passes no field name).
pub(crate) mod field {
    use super::{seq, string, strings, Limit};
    use serde::{Deserialize, Deserializer};

    macro_rules! seqs {
        ($($fn:ident: $field:literal, $limit:ident;)*) => {$(
            pub(crate) fn $fn<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Vec<T>, D::Error> {
                seq(d, $field, Limit::$limit)
            }
        )*};
    }
    macro_rules! strs {
        ($($fn:ident: $field:literal, $limit:ident;)*) => {$(
            pub(crate) fn $fn<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
                string(d, $field, Limit::$limit)
            }
        )*};
    }
    seqs! {
        poses: "poses", PathPoses;
        points: "trajectory.points", PathPoses;
        positions: "position", JointNames;
        velocities: "velocity", JointNames;
        efforts: "effort", JointNames;
        jog_velocities: "velocities", JointNames;
        displacements: "displacements", JointNames;
        posture_values: "posture_joint_values", JointNames;
        markers: "markers", Markers;
        marker_points: "points", MarkerPoints;
        marker_colors: "colors", MarkerPoints;
        marker_bytes: "a texture's or mesh's bytes", MarkerPoints;
        transforms: "transforms", TfTransforms;
    }
    strs! {
        frame_id: "header.frame_id", StringBytes;
        child_frame_id: "child_frame_id", StringBytes;
        ns: "ns", StringBytes;
        text: "text", StringBytes;
        resource: "a resource", StringBytes;
        controlled_frame: "controlled_frame", StringBytes;
        urdf: "data", UrdfBytes;
    }

    /// Joint names: at most `max_joint_names`, each at most `max_string_bytes`.
    pub(crate) fn names<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
        strings(d, "joint names", Limit::JointNames)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::dds::rustdds::serialization::{
        deserialize_from_cdr_with_rep_id, to_writer_with_rep_id,
    };
    use ros2_client::dds::rustdds::RepresentationIdentifier;

    #[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
    struct Msg {
        #[serde(deserialize_with = "field::frame_id")]
        frame_id: String,
        #[serde(deserialize_with = "field::poses")]
        poses: Vec<f64>,
        #[serde(deserialize_with = "field::names")]
        names: Vec<String>,
    }

    fn round(m: &Msg) -> Result<Msg, String> {
        let mut b = Vec::new();
        to_writer_with_rep_id(&mut b, m, RepresentationIdentifier::CDR_LE).unwrap();
        deserialize_from_cdr_with_rep_id::<Msg>(&b, RepresentationIdentifier::CDR_LE)
            .map(|(m, _)| m)
            .map_err(|e| e.to_string())
    }

    /// Within the limits a message decodes as it was; past one it is refused naming the field,
    /// its size and the key (the defaults: the tests run with them).
    #[test]
    fn fields_past_their_limit_are_refused_with_their_size_and_key() {
        let ok = Msg {
            frame_id: "camera".into(),
            poses: vec![1.0; 10_000],
            names: vec!["j1".into(); 64],
        };
        assert_eq!(round(&ok).unwrap(), ok);
        let e = round(&Msg {
            poses: vec![0.0; 10_001],
            ..ok.clone()
        })
        .unwrap_err();
        assert!(
            e.contains("poses has 10001 entries; at most 10000 (node.max_path_poses)"),
            "{e}"
        );
        let e = round(&Msg {
            frame_id: "x".repeat(300),
            ..ok.clone()
        })
        .unwrap_err();
        assert!(
            e.contains("header.frame_id is 300 bytes; at most 256 (node.max_string_bytes)"),
            "{e}"
        );
        let e = round(&Msg {
            names: vec!["j".repeat(257)],
            ..ok.clone()
        })
        .unwrap_err();
        assert!(e.contains("a name is 257 bytes"), "{e}");
        let e = round(&Msg {
            names: vec!["j".into(); 65],
            ..ok.clone()
        })
        .unwrap_err();
        assert!(e.contains("joint names has 65 entries; at most 64"), "{e}");
    }

    fn refusal<T: serde::Serialize + serde::de::DeserializeOwned>(m: &T) -> String {
        let mut b = Vec::new();
        to_writer_with_rep_id(&mut b, m, RepresentationIdentifier::CDR_LE).unwrap();
        match deserialize_from_cdr_with_rep_id::<T>(&b, RepresentationIdentifier::CDR_LE) {
            Ok(_) => "decoded".into(),
            Err(e) => e.to_string(),
        }
    }

    /// Each limit on the real messages the node reads, one past it (the defaults).
    #[test]
    fn every_message_the_node_reads_is_bounded() {
        use super::super::markers::{Marker, MarkerArray};
        use super::super::msg::*;
        let d = WireLimits::default();
        let cases: Vec<(String, &str)> = vec![
            (
                refusal(&PoseArray {
                    poses: vec![Pose::default(); d.path_poses + 1],
                    ..Default::default()
                }),
                "poses has 10001 entries; at most 10000 (node.max_path_poses)",
            ),
            (
                refusal(&JointState {
                    name: vec!["j".into(); d.joint_names + 1],
                    ..Default::default()
                }),
                "joint names has 65 entries; at most 64 (node.max_joint_names)",
            ),
            (
                refusal(&JointState {
                    position: vec![0.0; d.joint_names + 1],
                    ..Default::default()
                }),
                "position has 65 entries",
            ),
            (
                refusal(&JointJog {
                    velocities: vec![0.0; d.joint_names + 1],
                    ..Default::default()
                }),
                "velocities has 65 entries",
            ),
            (
                refusal(&MarkerArray {
                    markers: vec![Marker::default(); d.markers + 1],
                }),
                "markers has 513 entries; at most 512 (node.max_markers)",
            ),
            (
                refusal(&MarkerArray {
                    markers: vec![Marker {
                        points: vec![Point::default(); d.marker_points + 1],
                        ..Default::default()
                    }],
                }),
                "points has 4097 entries; at most 4096 (node.max_marker_points)",
            ),
            (
                refusal(&TfMessage {
                    transforms: vec![TransformStamped::default(); d.tf_transforms + 1],
                }),
                "transforms has 1001 entries; at most 1000 (node.max_tf_transforms)",
            ),
            (
                refusal(&PoseStamped {
                    header: Header {
                        frame_id: "f".repeat(d.string_bytes + 1),
                        ..Default::default()
                    },
                    ..Default::default()
                }),
                "header.frame_id is 257 bytes; at most 256 (node.max_string_bytes)",
            ),
            (
                refusal(&StringMsg {
                    data: "u".repeat(d.urdf_bytes + 1),
                }),
                "data is 8388609 bytes; at most 8388608 (node.max_urdf_bytes)",
            ),
            (
                refusal(&super::super::cartesian::Goal {
                    trajectory: super::super::cartesian::CartesianTrajectory {
                        points: vec![Default::default(); d.path_poses + 1],
                        ..Default::default()
                    },
                    ..Default::default()
                }),
                "trajectory.points has 10001 entries",
            ),
        ];
        for (got, want) in cases {
            assert!(got.contains(want), "{got:?} does not say {want:?}");
        }
        // At the limits they decode.
        let ok = PoseArray {
            poses: vec![Pose::default(); d.path_poses],
            ..Default::default()
        };
        assert_eq!(refusal(&ok), "decoded");
    }
}

#[cfg(test)]
mod roundtrip {
    use super::super::msg::*;
    use ros2_client::dds::rustdds::serialization::{
        deserialize_from_cdr_with_rep_id, to_writer_with_rep_id,
    };
    use ros2_client::dds::rustdds::RepresentationIdentifier;

    /// Messages within the limits decode as they were sent.
    #[test]
    fn messages_within_the_limits_decode_as_sent() {
        let m = TfMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    frame_id: "j2s7s300_link_base".into(),
                    ..Default::default()
                },
                child_frame_id: "camera".into(),
                ..Default::default()
            }],
        };
        let mut b = Vec::new();
        to_writer_with_rep_id(&mut b, &m, RepresentationIdentifier::CDR_LE).unwrap();
        let (d, _) =
            deserialize_from_cdr_with_rep_id::<TfMessage>(&b, RepresentationIdentifier::CDR_LE)
                .unwrap();
        assert_eq!(d, m);
    }
}
