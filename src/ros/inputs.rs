//! What the node reads besides joint states: goals (`~/waypoint`, `~/path`), servo commands
//! (`~/delta_twist_cmds`, `~/delta_joint_cmds`) and the pause/resume/cancel services. Each is
//! parsed and validated on tokio, into an [`Input`] for the control thread; a refusal goes to
//! `~/events` with the reason, and nothing queued changes.

use std::collections::HashMap;
use std::sync::mpsc::{SyncSender, TrySendError};

use futures::StreamExt;
use nalgebra::{Quaternion as NQuaternion, UnitQuaternion};

use super::msg::{JointJog, Pose, TwistStamped};
use super::node::MAX_JOINTS;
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
    /// A twist `[v; ω]` in its frame.
    Twist {
        /// `[v; ω]` [m/s, rad/s].
        twist: [f64; 6],
        /// Its frame.
        frame: TwistFrame,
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

/// Validate a goal pose: frame, finite numbers, a non-zero quaternion (normalised).
///
/// # Errors
/// The reason, naming the field and the value.
pub fn goal_pose(frame_id: &str, pose: &Pose, base: &str) -> Result<Waypoint, String> {
    let frame = frame_id.trim_start_matches('/');
    if !(frame.is_empty() || frame == base) {
        return Err(format!(
            "frame_id {frame_id:?} is not the chain's base link {base:?} (or empty)"
        ));
    }
    let p = pose.position;
    let o = pose.orientation;
    let position = crate::config::waypoints::position(&[p.x, p.y, p.z])
        .map_err(|m| format!("position {m}"))?;
    let q = [o.x, o.y, o.z, o.w];
    if let Some(v) = q.iter().find(|v| !v.is_finite()) {
        return Err(format!("orientation {q:?} has the non-finite entry {v}"));
    }
    let quat = NQuaternion::new(o.w, o.x, o.y, o.z);
    if quat.norm() < 1e-6 {
        return Err(format!("orientation {q:?} is the zero quaternion"));
    }
    Ok(Waypoint {
        position,
        orientation: Some(UnitQuaternion::from_quaternion(quat)),
        hold_s: 0.0,
    })
}

/// Validate a twist: its frame (the base link, the tip link, or empty for the base) and finite
/// entries.
///
/// # Errors
/// The reason, naming the field and the value.
pub fn twist_command(m: &TwistStamped, base: &str, tip: &str) -> Result<Input, String> {
    let frame_id = m.header.frame_id.as_str();
    let frame = match frame_id.trim_start_matches('/') {
        "" => TwistFrame::Base,
        f if f == base => TwistFrame::Base,
        f if f == tip => TwistFrame::Tip,
        _ => {
            return Err(format!(
                "frame_id {frame_id:?} is neither the base link {base:?}, the tip link {tip:?} nor empty"
            ))
        }
    };
    let (l, a) = (m.twist.linear, m.twist.angular);
    let twist = [l.x, l.y, l.z, a.x, a.y, a.z];
    const NAMES: [&str; 6] = [
        "linear.x",
        "linear.y",
        "linear.z",
        "angular.x",
        "angular.y",
        "angular.z",
    ];
    if let Some((name, v)) = NAMES.iter().zip(&twist).find(|(_, v)| !v.is_finite()) {
        return Err(format!("twist.{name} is {v}: every entry must be finite"));
    }
    Ok(Input::Twist { twist, frame })
}

/// Validate a joint jog against the model's joints (`index`: name → model index): known,
/// distinct names, one finite velocity per name.
///
/// # Errors
/// The reason, naming the joint or the lengths.
pub fn jog_command(m: &JointJog, index: &HashMap<String, usize>) -> Result<Input, String> {
    if m.joint_names.len() != m.velocities.len() {
        return Err(format!(
            "{} joint_names and {} velocities: give one velocity per name",
            m.joint_names.len(),
            m.velocities.len()
        ));
    }
    if m.joint_names.is_empty() {
        return Err("no joint_names: name the joints to jog".into());
    }
    let mut velocities = [0.0; MAX_JOINTS];
    let mut seen = [false; MAX_JOINTS];
    for (name, v) in m.joint_names.iter().zip(&m.velocities) {
        let Some(&i) = index.get(name) else {
            let mut known: Vec<(&String, &usize)> = index.iter().collect();
            known.sort_by_key(|(_, i)| **i);
            let known: Vec<&str> = known.iter().map(|(n, _)| n.as_str()).collect();
            return Err(format!(
                "unknown joint {name:?}; the chain's joints are {}",
                known.join(", ")
            ));
        };
        if seen[i] {
            return Err(format!("joint {name:?} is named twice"));
        }
        if !v.is_finite() {
            return Err(format!("velocity of {name:?} is {v}: must be finite"));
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
    parse: impl Fn(&M) -> Result<Input, String> + Send + 'static,
) where
    M: ros2_client::Message + serde::de::DeserializeOwned + Send + Sync + 'static,
{
    tokio::spawn(async move {
        let mut stream = std::pin::pin!(sub.async_stream());
        while let Some(r) = stream.next().await {
            let Ok((m, _)) = r else { continue };
            match parse(&m) {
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
        let ok = twist_command(&twist("tip", 0.1), "base", "tip").unwrap();
        assert!(matches!(
            ok,
            Input::Twist {
                frame: TwistFrame::Tip,
                ..
            }
        ));
        assert!(matches!(
            twist_command(&twist("", 0.1), "base", "tip").unwrap(),
            Input::Twist {
                frame: TwistFrame::Base,
                ..
            }
        ));
        let e = twist_command(&twist("base", f64::NAN), "base", "tip").unwrap_err();
        assert!(e.contains("twist.linear.x is NaN"), "{e}");
        let e = twist_command(&twist("world", 0.1), "base", "tip").unwrap_err();
        assert!(e.contains("\"world\"") && e.contains("\"tip\""), "{e}");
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
        assert!(e.contains("\"j3\"") && e.contains("j1, j2"), "{e}");
        let e = jog_command(&jog(&["j1", "j2"], &[0.3]), &index).unwrap_err();
        assert!(e.contains("2 joint_names and 1 velocities"), "{e}");
        let e = jog_command(&jog(&["j1", "j1"], &[0.3, 0.1]), &index).unwrap_err();
        assert!(e.contains("named twice"), "{e}");
        let e = jog_command(&jog(&["j1"], &[f64::INFINITY]), &index).unwrap_err();
        assert!(e.contains("inf"), "{e}");
    }
}
