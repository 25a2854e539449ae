//! What the node reads besides joint states: goals (`~/waypoint`, `~/path`), servo commands
//! (`~/delta_twist_cmds`, `~/delta_joint_cmds`, `~/pose_target_cmds`) and the
//! pause/resume/cancel services. Each is
//! parsed and validated on tokio, into an [`Input`] for the control thread; a refusal goes to
//! `~/events` with the reason, and nothing queued changes.

use std::collections::HashMap;
use std::sync::mpsc::{SyncSender, TrySendError};

use futures::StreamExt;
use nalgebra::{Quaternion as NQuaternion, UnitQuaternion};

use super::msg::{JointJog, Pose, TwistStamped};
use super::protocol::MAX_JOINTS;
use crate::servo::TwistFrame;
use crate::trajectory::Waypoint;

/// A goal or command for the control thread. The jog is held inline on purpose: a box would
/// allocate for every command at the command rate.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Input {
    /// Waypoints to append (`~/waypoint`) or to replace the queue with (`~/path`).
    Goal {
        /// Validated waypoints.
        waypoints: Vec<Waypoint>,
        /// `~/path`: replace the queue.
        replace: bool,
    },
    /// A timed trajectory (the action's goal `id`): replaces the path.
    Trajectory {
        /// The action's id for it.
        id: u64,
        /// Checked points, base frame.
        points: Vec<crate::trajectory::TimedPoint>,
        /// From now to its start [s].
        delay_s: f64,
        /// Its tolerances.
        options: crate::trajectory::TimedOptions,
    },
    /// A twist `[v; ω]` in its frame.
    Twist {
        /// `[v; ω]` [m/s, rad/s].
        twist: [f64; 6],
        /// Its frame.
        frame: TwistFrame,
    },
    /// The held twist's axes turned into the base's again (a twist in a moving frame).
    ReframeTwist {
        /// `[v; ω]` in the base frame.
        twist: [f64; 6],
    },
    /// A pose target in the base frame (`~/pose_target_cmds`): the latest wins.
    PoseTarget {
        /// The target.
        target: nalgebra::Isometry3<f64>,
    },
    /// A jog: one velocity per model joint (0 for those not named).
    Jog {
        /// Model order [rad/s or m/s].
        velocities: [f64; MAX_JOINTS],
    },
    /// `~/pause`.
    Pause,
    /// `~/resume`.
    Resume,
    /// `~/cancel`.
    Cancel,
}

/// Why an input message is refused, naming the field and its value (the text after `reason=`
/// on `~/events`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InputError {
    /// A frame the input cannot be in.
    #[error("frame_id {frame_id:?} is {allowed}")]
    Frame {
        /// The header's frame_id.
        frame_id: String,
        /// The frames it may be in, as a sentence's end.
        allowed: String,
    },
    /// A frame TF cannot place in the base (boxed: the rest of the enum is small).
    #[error(transparent)]
    Transform(Box<super::tf::TransformError>),
    /// A position that is not three finite numbers.
    #[error("position {0}")]
    Position(#[from] crate::config::waypoints::VectorError),
    /// A quaternion with a NaN or infinite entry.
    #[error("orientation {xyzw:?} has the non-finite entry {entry}")]
    NonFiniteOrientation {
        /// [x, y, z, w].
        xyzw: [f64; 4],
        /// The first bad entry.
        entry: f64,
    },
    /// The zero quaternion, which is no rotation.
    #[error("orientation {0:?} is the zero quaternion")]
    ZeroQuaternion([f64; 4]),
    /// A twist entry that is NaN or infinite.
    #[error("twist.{field} is {value}: every entry must be finite")]
    NonFiniteTwist {
        /// `linear.x` … `angular.z`.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// As many names as velocities, or none.
    #[error("{names} joint_names and {velocities} velocities: give one velocity per name")]
    Lengths {
        /// Names given.
        names: usize,
        /// Velocities given.
        velocities: usize,
    },
    /// A jog that names no joint.
    #[error("no joint_names: name the joints to jog")]
    NoJoints,
    /// A name that is not a joint of the chain.
    #[error("unknown joint {name:?}; the chain's joints are {known}")]
    UnknownJoint {
        /// The name given.
        name: String,
        /// The chain's joints, in order.
        known: String,
    },
    /// A joint named twice.
    #[error("joint {0:?} is named twice")]
    Twice(String),
    /// A jog velocity that is NaN or infinite.
    #[error("velocity of {name:?} is {value}: must be finite")]
    NonFiniteVelocity {
        /// The joint.
        name: String,
        /// Its velocity.
        value: f64,
    },
    /// A pose of a path, by index.
    #[error("poses[{index}]: {error}")]
    PathPose {
        /// Its index in `poses`.
        index: usize,
        /// What is wrong with it.
        error: Box<InputError>,
    },
}

/// Validate a goal pose: frame, finite numbers, a non-zero quaternion (normalised).
///
/// # Errors
/// [`InputError`] naming the field and the value.
pub fn goal_pose(frame_id: &str, pose: &Pose, base: &str) -> Result<Waypoint, InputError> {
    let frame = frame_id.trim_start_matches('/');
    if !(frame.is_empty() || frame == base) {
        return Err(InputError::Frame {
            frame_id: frame_id.to_string(),
            allowed: format!("not the chain's base link {base:?} (or empty)"),
        });
    }
    let p = pose.position;
    let o = pose.orientation;
    let position =
        crate::config::waypoints::position(&[p.x, p.y, p.z]).map_err(InputError::Position)?;
    let xyzw = [o.x, o.y, o.z, o.w];
    if let Some(&entry) = xyzw.iter().find(|v| !v.is_finite()) {
        return Err(InputError::NonFiniteOrientation { xyzw, entry });
    }
    let quat = NQuaternion::new(o.w, o.x, o.y, o.z);
    if quat.norm() < 1e-6 {
        return Err(InputError::ZeroQuaternion(xyzw));
    }
    Ok(Waypoint {
        position,
        orientation: Some(UnitQuaternion::from_quaternion(quat)),
        hold_s: 0.0,
    })
}

impl From<super::tf::TransformError> for InputError {
    fn from(e: super::tf::TransformError) -> Self {
        InputError::Transform(Box::new(e))
    }
}

impl InputError {
    /// A transform later than the newest TF has: it may yet come ([`super::tf`]).
    pub fn may_come(&self) -> bool {
        match self {
            InputError::Transform(e) => e.may_come(),
            InputError::PathPose { error, .. } => error.may_come(),
            _ => false,
        }
    }
}

/// Validate a goal pose in any frame TF connects to the base ([`goal_pose`]'s checks, then the
/// transform at `stamp`: zero the latest).
///
/// # Errors
/// [`InputError`] naming the field and the value, or the frame and what TF has.
pub fn goal_pose_in(
    frames: &super::tf::Resolver,
    frame_id: &str,
    stamp: &super::msg::Time,
    pose: &Pose,
) -> Result<Waypoint, InputError> {
    let w = goal_pose("", pose, frames.base())?;
    Ok(match frames.base_from(frame_id, stamp)? {
        None => w,
        Some(base_from_frame) => Waypoint {
            position: base_from_frame.transform_point(&w.position.into()).coords,
            orientation: w.orientation.map(|q| base_from_frame.rotation * q),
            hold_s: w.hold_s,
        },
    })
}

/// Validate a pose target as a goal pose ([`goal_pose`]: frame, finite, a non-zero
/// quaternion).
///
/// # Errors
/// [`InputError`] naming the field and the value.
pub fn pose_target_command(
    frames: &super::tf::Resolver,
    frame_id: &str,
    stamp: &super::msg::Time,
    pose: &Pose,
) -> Result<Input, InputError> {
    let w = goal_pose_in(frames, frame_id, stamp, pose)?;
    let rotation = w.orientation.unwrap_or_else(UnitQuaternion::identity);
    Ok(Input::PoseTarget {
        target: nalgebra::Isometry3::from_parts(w.position.into(), rotation),
    })
}

/// A twist's fields, in `[v; ω]` order, as errors name them.
pub(super) const TWIST_FIELDS: [&str; 6] = [
    "linear.x",
    "linear.y",
    "linear.z",
    "angular.x",
    "angular.y",
    "angular.z",
];

/// Validate a twist: its frame (the base link, the tip or tool frame, or empty for the base) and finite
/// entries.
///
/// # Errors
/// [`InputError`] naming the field and the value.
pub fn twist_command(
    m: &TwistStamped,
    frames: &super::tf::Resolver,
    tip: &str,
) -> Result<Input, InputError> {
    let (l, a) = (m.twist.linear, m.twist.angular);
    let mut twist = [l.x, l.y, l.z, a.x, a.y, a.z];
    if let Some((field, &value)) = TWIST_FIELDS
        .iter()
        .zip(&twist)
        .find(|(_, v)| !v.is_finite())
    {
        return Err(InputError::NonFiniteTwist { field, value });
    }
    let frame_id = m.header.frame_id.as_str();
    if frame_id.trim_start_matches('/') == tip {
        return Ok(Input::Twist {
            twist,
            frame: TwistFrame::Tip,
        });
    }
    // Any other frame through TF, at the latest transform (as MoveIt Servo): its axes turned
    // into the base's. The base and an empty frame need none.
    if let Some(t) = frames.base_from(frame_id, &super::msg::Time::default())? {
        twist = turned(&t.rotation, &twist);
    }
    Ok(Input::Twist {
        twist,
        frame: TwistFrame::Base,
    })
}

/// `[v; ω]` with its axes turned by `r`.
pub(super) fn turned(r: &UnitQuaternion<f64>, t: &[f64; 6]) -> [f64; 6] {
    let v = r * nalgebra::Vector3::new(t[0], t[1], t[2]);
    let w = r * nalgebra::Vector3::new(t[3], t[4], t[5]);
    [v.x, v.y, v.z, w.x, w.y, w.z]
}

/// A twist as given, in its frame, and when it came.
type Given = (String, [f64; 6], std::time::Instant);

/// The last twist given in a frame other than the base and the tip, as given, while it may be
/// held: re-resolved at the status rate ([`spawn_reframer`]).
#[derive(Debug, Clone, Default)]
pub struct HeldTwist(std::sync::Arc<std::sync::Mutex<Option<Given>>>);

impl HeldTwist {
    /// Remember `m`'s twist if its frame may move against the base (neither the base, nor
    /// empty, nor the tip); forget the last one otherwise.
    pub fn note(&self, m: &TwistStamped, base: &str, tip: &str) {
        let f = m.header.frame_id.trim_start_matches('/');
        let (l, a) = (m.twist.linear, m.twist.angular);
        let held = (!(f.is_empty() || f == base || f == tip)).then(|| {
            (
                f.to_string(),
                [l.x, l.y, l.z, a.x, a.y, a.z],
                std::time::Instant::now(),
            )
        });
        if let Ok(mut h) = self.0.lock() {
            *h = held;
        }
    }
}

/// While the last twist was given in a moving frame and is still held (younger than
/// `timeout`), turn its axes into the base's again every `period` at the latest transform and
/// send the result to the control thread ([`Input::ReframeTwist`]), so that a twist along a
/// camera's axis follows the camera as it turns (MoveIt Servo resolves the command frame every
/// cycle; here the transform is looked up off the control thread).
pub(crate) fn spawn_reframer(
    held: HeldTwist,
    frames: super::tf::Resolver,
    inputs: SyncSender<Input>,
    period: std::time::Duration,
    timeout: std::time::Duration,
) {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(period);
        loop {
            tick.tick().await;
            let Some((frame, twist, _)) = held
                .0
                .lock()
                .ok()
                .and_then(|h| h.clone())
                .filter(|(_, _, at)| at.elapsed() < timeout)
            else {
                continue;
            };
            if let Ok(Some(t)) = frames.base_from(&frame, &super::msg::Time::default()) {
                let _ = inputs.try_send(Input::ReframeTwist {
                    twist: turned(&t.rotation, &twist),
                });
            }
        }
    });
}

/// The chain's joints in model order, for an error that names a joint not among them.
pub(super) fn joint_list(index: &HashMap<String, usize>) -> String {
    let mut known: Vec<(&String, &usize)> = index.iter().collect();
    known.sort_by_key(|(_, i)| **i);
    let known: Vec<&str> = known.iter().map(|(n, _)| n.as_str()).collect();
    known.join(", ")
}

/// Validate a joint jog against the model's joints (`index`: name → model index): known,
/// distinct names, one finite velocity per name.
///
/// # Errors
/// [`InputError`] naming the joint or the lengths.
pub fn jog_command(m: &JointJog, index: &HashMap<String, usize>) -> Result<Input, InputError> {
    if m.joint_names.len() != m.velocities.len() {
        return Err(InputError::Lengths {
            names: m.joint_names.len(),
            velocities: m.velocities.len(),
        });
    }
    if m.joint_names.is_empty() {
        return Err(InputError::NoJoints);
    }
    let mut velocities = [0.0; MAX_JOINTS];
    let mut seen = [false; MAX_JOINTS];
    for (name, v) in m.joint_names.iter().zip(&m.velocities) {
        let Some(&i) = index.get(name) else {
            return Err(InputError::UnknownJoint {
                name: name.clone(),
                known: joint_list(index),
            });
        };
        if seen[i] {
            return Err(InputError::Twice(name.clone()));
        }
        if !v.is_finite() {
            return Err(InputError::NonFiniteVelocity {
                name: name.clone(),
                value: *v,
            });
        }
        seen[i] = true;
        velocities[i] = *v;
    }
    Ok(Input::Jog { velocities })
}

/// Read `sub` on tokio: each message parsed by `parse` into an [`Input`] for the control
/// thread (a bounded queue: its slots are allocated once), or refused through `refuse` (to `~/events`) as `<refusal> topic=<topic>
/// reason=<why>`. One reader for every input topic.
pub(crate) fn spawn_reader<M>(
    sub: ros2_client::Subscription<M>,
    topic: &'static str,
    refusal: &'static str,
    inputs: SyncSender<Input>,
    refuse: impl Fn(String) + Send + 'static,
    parse: impl Fn(&M) -> Result<Input, InputError> + Send + 'static,
) where
    M: ros2_client::Message + serde::de::DeserializeOwned + Send + Sync + 'static,
{
    tokio::spawn(async move {
        let mut stream = std::pin::pin!(sub.async_stream());
        while let Some(r) = stream.next().await {
            let m = match r {
                Ok((m, _)) => m,
                Err(e) => {
                    refuse(format!(
                        "{refusal} topic={topic} reason={}",
                        super::bounded::undecodable(&e)
                    ));
                    continue;
                }
            };
            let mut parsed = parse(&m);
            // A frame stamped after the newest transform: wait a little for it, as a tf2
            // MessageFilter would (the inputs behind it wait too: they keep their order).
            let waited = std::time::Instant::now();
            while parsed.as_ref().is_err_and(InputError::may_come)
                && waited.elapsed() < super::tf::WAIT_FOR_TRANSFORM
            {
                tokio::time::sleep(std::time::Duration::from_millis(5)).await;
                parsed = parse(&m);
            }
            match parsed {
                Ok(input) => {
                    // Bounded, so that the control thread never frees a channel block: a
                    // reader that outruns it loses messages, and says so.
                    if let Err(TrySendError::Full(_)) = inputs.try_send(input) {
                        refuse(format!(
                            "{refusal} topic={topic} reason=the control thread's input queue is full; this message is dropped"
                        ));
                    }
                }
                Err(reason) => refuse(format!("{refusal} topic={topic} reason={reason}")),
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::super::msg::{Header, Twist, Vector3Msg};
    use super::*;

    fn twist(frame: &str, x: f64) -> TwistStamped {
        TwistStamped {
            header: Header {
                frame_id: frame.into(),
                ..Default::default()
            },
            twist: Twist {
                linear: Vector3Msg { x, y: 0.0, z: 0.0 },
                angular: Vector3Msg::default(),
            },
        }
    }

    #[test]
    fn twists_are_refused_with_the_field_or_the_frame() {
        let frames = super::super::tf::Resolver::new("base");
        let ok = twist_command(&twist("tip", 0.1), &frames, "tip").unwrap();
        assert!(matches!(
            ok,
            Input::Twist {
                frame: TwistFrame::Tip,
                ..
            }
        ));
        assert!(matches!(
            twist_command(&twist("", 0.1), &frames, "tip").unwrap(),
            Input::Twist {
                frame: TwistFrame::Base,
                ..
            }
        ));
        let e = twist_command(&twist("base", f64::NAN), &frames, "tip").unwrap_err();
        assert!(matches!(
            e,
            InputError::NonFiniteTwist {
                field: "linear.x",
                ..
            }
        ));
        let e = e.to_string();
        assert!(e.contains("twist.linear.x is NaN"), "{e}");
        let e = twist_command(&twist("world", 0.1), &frames, "tip")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("\"world\" is not known") && e.contains("\"base\""),
            "{e}"
        );
        // A frame TF knows: the twist's axes turned into the base's (a camera turned 90° about
        // z: its x is the base's y).
        frames
            .buffer()
            .lock()
            .unwrap()
            .set(
                "base",
                "camera",
                nalgebra::Isometry3::rotation(nalgebra::Vector3::z() * std::f64::consts::FRAC_PI_2),
                None,
            )
            .unwrap();
        let Input::Twist { twist: t, frame } =
            twist_command(&twist("camera", 0.1), &frames, "tip").unwrap()
        else {
            panic!()
        };
        assert_eq!(frame, TwistFrame::Base);
        assert!(t[0].abs() < 1e-12 && (t[1] - 0.1).abs() < 1e-12, "{t:?}");
    }

    #[test]
    fn jogs_are_refused_with_the_joint_or_the_lengths() {
        let index: HashMap<String, usize> = [("j1".to_string(), 0), ("j2".to_string(), 1)].into();
        let jog = |names: &[&str], v: &[f64]| JointJog {
            joint_names: names.iter().map(|s| s.to_string()).collect(),
            velocities: v.to_vec(),
            ..Default::default()
        };
        let Input::Jog { velocities } = jog_command(&jog(&["j2"], &[0.3]), &index).unwrap() else {
            panic!("not a jog");
        };
        assert_eq!(&velocities[..2], &[0.0, 0.3]);
        let e = jog_command(&jog(&["j3"], &[0.3]), &index).unwrap_err();
        assert!(matches!(&e, InputError::UnknownJoint { name, .. } if name == "j3"));
        let e = e.to_string();
        assert!(e.contains("\"j3\"") && e.contains("j1, j2"), "{e}");
        let e = jog_command(&jog(&["j1", "j2"], &[0.3]), &index)
            .unwrap_err()
            .to_string();
        assert!(e.contains("2 joint_names and 1 velocities"), "{e}");
        let e = jog_command(&jog(&["j1", "j1"], &[0.3, 0.1]), &index)
            .unwrap_err()
            .to_string();
        assert!(e.contains("named twice"), "{e}");
        let e = jog_command(&jog(&["j1"], &[f64::INFINITY]), &index)
            .unwrap_err()
            .to_string();
        assert!(e.contains("inf"), "{e}");
    }
}
