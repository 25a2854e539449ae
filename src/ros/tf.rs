//! TF: `/tf` and `/tf_static` (tf2_msgs/TFMessage) into a [`crate::frames::Buffer`], and the
//! frames of goals resolved through it as they arrive, on tokio. The control thread never
//! waits on TF: what it receives is already in the base frame.
//!
//! A goal's stamp picks the transform: zero the latest, any other that time. A stamp newer than
//! the newest transform, or a frame not known yet, is waited for up to [`WAIT_FOR_TRANSFORM`]
//! (a camera's pose usually arrives just after the detection it placed), then refused, as tf2
//! refuses to extrapolate.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures::StreamExt;
use nalgebra::{Isometry3, Quaternion as NQuaternion, Translation3, UnitQuaternion};
use ros2_client::{MessageTypeName, Node, QosProfile};

use super::msg::{TfMessage, Time};
use super::protocol::{Latest, MAX_JOINTS};
use super::{topic_name, Logger, RosError};
use crate::frames::{Buffer, FrameError};
use crate::model::Model;

/// How long a goal stamped after the newest transform, or in a frame not known yet, waits for
/// it before it is refused.
pub const WAIT_FOR_TRANSFORM: Duration = Duration::from_millis(100);

/// Resolves a frame to the chain's base frame: the arm's own links (and tool) from its
/// kinematics at the latest joint state, everything else through the TF buffer, and a frame
/// TF hangs from one of the arm's links (a wrist camera) through both.
#[derive(Debug, Clone)]
pub struct Resolver {
    base: String,
    tf: Arc<Mutex<Buffer>>,
    arm: Option<Arc<Arm>>,
}

/// The arm whose links the resolver places itself.
#[derive(Debug)]
struct Arm {
    model: Model,
    latest: Arc<Mutex<Latest>>,
}

/// A frame that cannot be resolved to the base (the text after `reason=`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("frame_id {frame_id:?} cannot be placed in the base link {base:?}: {error}")]
pub struct TransformError {
    /// The frame given.
    pub frame_id: String,
    /// The chain's base link.
    pub base: String,
    /// What the buffer says.
    pub error: Box<FrameError>,
}

impl TransformError {
    /// A stamp after the newest transform, or a frame no transform has named yet: it may yet
    /// come. A tf2 MessageFilter holds a message until its frame can be transformed, and a
    /// static broadcaster started with the sender of the goal is often a few milliseconds
    /// behind it.
    pub fn may_come(&self) -> bool {
        matches!(
            *self.error,
            FrameError::Extrapolation { future: true, .. } | FrameError::Unknown { .. }
        )
    }
}

impl Resolver {
    /// A resolver to `base` with an empty buffer (nothing but the base and empty frames
    /// resolve until transforms arrive).
    pub fn new(base: &str) -> Self {
        Self {
            base: base.to_string(),
            tf: Arc::new(Mutex::new(Buffer::default())),
            arm: None,
        }
    }

    /// At most `frames` frames and `stamps` stamps a frame in its buffer (the configuration's
    /// `node.max_tf_frames` and `node.max_tf_stamps`).
    pub fn with_limits(mut self, frames: usize, stamps: usize) -> Self {
        self.tf = Arc::new(Mutex::new(Buffer::bounded(
            crate::frames::DEFAULT_CACHE_S,
            frames,
            stamps,
        )));
        self
    }

    /// Place the links of `model`'s chain (and its tool) from its kinematics at the joint
    /// state in `latest`, not from `/tf`: robot_state_publisher's transforms of them come
    /// later, and from a state setik may not have used.
    pub(super) fn with_arm(mut self, model: &Model, latest: Arc<Mutex<Latest>>) -> Self {
        self.arm = Some(Arc::new(Arm {
            model: model.clone(),
            latest,
        }));
        self
    }

    /// The base link.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// The buffer (for the listener and the tests).
    pub fn buffer(&self) -> &Arc<Mutex<Buffer>> {
        &self.tf
    }

    /// The placement of `frame_id` in the base at `stamp`; `None` for the base itself or an
    /// empty frame (no transform needed).
    ///
    /// # Errors
    /// [`TransformError`] naming the frame, the base and what the buffer has.
    pub fn base_from(
        &self,
        frame_id: &str,
        stamp: &Time,
    ) -> Result<Option<Isometry3<f64>>, TransformError> {
        let frame = frame_id.trim_start_matches('/');
        if frame.is_empty() || frame == self.base {
            return Ok(None);
        }
        let t = f64::from(stamp.sec) + f64::from(stamp.nanosec) * 1e-9;
        let error = |error| TransformError {
            frame_id: frame_id.to_string(),
            base: self.base.clone(),
            error: Box::new(error),
        };
        let tf = self.tf.lock().map_err(|_| {
            error(FrameError::Unknown {
                frame: frame.to_string(),
                known: Vec::new(),
            })
        })?;
        let Some(arm) = &self.arm else {
            return tf.lookup(&self.base, frame, t).map(Some).map_err(error);
        };
        // The frame itself or its nearest TF ancestor on the arm.
        let on_arm = std::iter::once(frame)
            .chain(tf.ancestors(frame))
            .find(|f| arm.model.chain_link(f).is_ok());
        let Some(link) = on_arm else {
            return tf.lookup(&self.base, frame, t).map(Some).map_err(error);
        };
        let link_from_frame = if link == frame {
            Isometry3::identity()
        } else {
            tf.lookup(link, frame, t).map_err(error)?
        };
        let base_from_link = arm.place(link).map_err(error)?;
        Ok(Some(base_from_link * link_from_frame))
    }
}

impl Arm {
    /// The chain link `link` in the base at the latest joint state.
    fn place(&self, link: &str) -> Result<Isometry3<f64>, FrameError> {
        let n = self.model.dof();
        let q = self
            .latest
            .lock()
            .map(|l| l.q)
            .unwrap_or([f64::NAN; MAX_JOINTS]);
        if q[..n].iter().any(|v| !v.is_finite()) {
            return Err(FrameError::Refused {
                child: link.to_string(),
                parent: self.model.base.clone(),
                reason: "no joint state received yet: the arm's links are placed from it".into(),
            });
        }
        let l = self
            .model
            .chain_link(link)
            .map_err(|e| FrameError::Refused {
                child: link.to_string(),
                parent: self.model.base.clone(),
                reason: e.to_string(),
            })?;
        let mut data = self.model.data();
        crate::model::forward_kinematics(&self.model, &mut data, &q[..n]);
        Ok(data.frames[l.frame] * l.frame_from_link)
    }
}

impl Resolver {
    /// Wait up to [`WAIT_FOR_TRANSFORM`] while `frame_id` at `stamp` is later than the newest
    /// transform (for readers that resolve inside a synchronous step afterwards).
    pub async fn settle(&self, frame_id: &str, stamp: &Time) {
        let waited = std::time::Instant::now();
        while self.base_from(frame_id, stamp).is_err_and(|e| e.may_come())
            && waited.elapsed() < WAIT_FOR_TRANSFORM
        {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
}

/// Subscribe `/tf` and `/tf_static` (tf2's QoS: reliable; `/tf_static` transient local, so
/// that a late node gets every static transform) and keep `resolver`'s buffer up to date on
/// tokio. A transform the buffer refuses is logged, once a second at most.
///
/// # Errors
/// [`RosError::Create`] if a subscription cannot be made.
pub fn spawn_listener(node: &mut Node, resolver: &Resolver, log: Logger) -> Result<(), RosError> {
    let dynamic =
        QosProfile::publisher_default().history(ros2_client::qos::History::KeepLast { depth: 100 });
    let fixed = QosProfile::publisher_default()
        .durability(ros2_client::qos::Durability::TransientLocal)
        .history(ros2_client::qos::History::KeepLast { depth: 100 });
    for (name, qos, stamped) in [("/tf", dynamic, true), ("/tf_static", fixed, false)] {
        let topic = node
            .create_topic(
                &topic_name(name)?,
                MessageTypeName::new("tf2_msgs", "TFMessage"),
                &qos,
            )
            .map_err(|e| RosError::create(format!("topic {name}"), format!("{e:?}")))?;
        let sub = node
            .create_subscription::<TfMessage>(&topic, Some(qos))
            .map_err(|e| RosError::create(format!("{name} subscription"), format!("{e:?}")))?;
        let tf = resolver.tf.clone();
        let log = log.clone();
        tokio::spawn(async move {
            let mut stream = std::pin::pin!(sub.async_stream());
            let mut said = None::<std::time::Instant>;
            while let Some(r) = stream.next().await {
                let refused = match &r {
                    Ok((m, _)) => insert(&tf, m, stamped).map(|e| e.to_string()),
                    Err(e) => Some(super::bounded::undecodable(e)),
                };
                if let Some(e) = refused {
                    if said.is_none_or(|at| at.elapsed() >= Duration::from_secs(1)) {
                        said = Some(std::time::Instant::now());
                        log.warn(&format!("{name}: {e}"));
                    }
                }
            }
        });
    }
    Ok(())
}

/// Put every transform of `m` into the buffer (stamped from `/tf`, static from `/tf_static`);
/// the first refusal, if any.
fn insert(tf: &Mutex<Buffer>, m: &TfMessage, stamped: bool) -> Option<FrameError> {
    let mut buffer = tf.lock().ok()?;
    let mut first = None;
    for t in &m.transforms {
        let (p, r) = (t.transform.translation, t.transform.rotation);
        let q = NQuaternion::new(r.w, r.x, r.y, r.z);
        let n = q.norm();
        if n.is_nan() || n <= 1e-6 {
            first.get_or_insert(FrameError::Refused {
                child: t.child_frame_id.clone(),
                parent: t.header.frame_id.clone(),
                reason: format!(
                    "its rotation {:?} is not a rotation (zero or NaN)",
                    [r.x, r.y, r.z, r.w]
                ),
            });
            continue;
        }
        let placed = Isometry3::from_parts(
            Translation3::new(p.x, p.y, p.z),
            UnitQuaternion::from_quaternion(q),
        );
        let stamp = stamped
            .then(|| f64::from(t.header.stamp.sec) + f64::from(t.header.stamp.nanosec) * 1e-9);
        if let Err(e) = buffer.set(&t.header.frame_id, &t.child_frame_id, placed, stamp) {
            first.get_or_insert(e);
        }
    }
    first
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOME: [f64; 7] = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88];

    fn arm(q: Option<&[f64]>) -> (Resolver, Model) {
        let cfg = crate::config::load_default().unwrap();
        let mut latest = Latest::none();
        if let Some(q) = q {
            latest.q[..q.len()].copy_from_slice(q);
        }
        let r = Resolver::new(&cfg.model.base).with_arm(&cfg.model, Arc::new(Mutex::new(latest)));
        (r, cfg.model)
    }

    fn close(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
        (a.to_homogeneous() - b.to_homogeneous()).amax() < 1e-12
    }

    /// The arm's links come from its kinematics at the latest state (not from /tf), and a
    /// frame TF hangs from one of them (a wrist camera) through both.
    #[test]
    fn arm_links_and_frames_on_them_are_placed_from_the_kinematics() {
        let (r, model) = arm(Some(&HOME));
        let mut data = model.data();
        crate::model::forward_kinematics(&model, &mut data, &HOME);
        let link7 = model.chain_link("j2s7s300_link_7").unwrap();
        let base_from_link7 = data.frames[link7.frame] * link7.frame_from_link;
        let zero = Time::default();
        let got = r.base_from("j2s7s300_link_7", &zero).unwrap().unwrap();
        assert!(close(&got, &base_from_link7), "{got}");
        // The tip (end effector) too.
        let tip = r
            .base_from("j2s7s300_end_effector", &zero)
            .unwrap()
            .unwrap();
        assert!(close(&tip, &data.tip));
        // A stale /tf of link 7 (robot_state_publisher at another state) does not win.
        let cam = Isometry3::translation(0.0, 0.05, -0.1);
        {
            let mut b = r.buffer().lock().unwrap();
            b.set(
                "j2s7s300_link_base",
                "j2s7s300_link_7",
                Isometry3::identity(),
                None,
            )
            .unwrap();
            b.set("j2s7s300_link_7", "wrist_camera", cam, None).unwrap();
        }
        let got = r.base_from("j2s7s300_link_7", &zero).unwrap().unwrap();
        assert!(close(&got, &base_from_link7));
        let got = r.base_from("wrist_camera", &zero).unwrap().unwrap();
        assert!(close(&got, &(base_from_link7 * cam)), "{got}");
    }

    #[test]
    fn arm_links_wait_for_a_joint_state() {
        let (r, _) = arm(None);
        let e = r
            .base_from("j2s7s300_link_4", &Time::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("j2s7s300_link_4") && e.contains("no joint state received yet"),
            "{e}"
        );
    }
}
