//! TF: `/tf` and `/tf_static` (tf2_msgs/TFMessage) into a [`crate::frames::Buffer`], and the
//! frames of goals resolved through it as they arrive, on tokio. The control thread never
//! waits on TF: what it receives is already in the base frame.
//!
//! A goal's stamp picks the transform: zero the latest, any other that time. A stamp newer than
//! the newest transform is waited for up to [`WAIT_FOR_TRANSFORM`] (a camera's pose usually
//! arrives just after the detection it placed), then refused, as tf2 refuses to extrapolate.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures::StreamExt;
use nalgebra::{Isometry3, Quaternion as NQuaternion, Translation3, UnitQuaternion};
use ros2_client::{MessageTypeName, Node, QosProfile};

use super::msg::{TfMessage, Time};
use super::{topic_name, Logger, RosError};
use crate::frames::{Buffer, FrameError};

/// How long a goal stamped after the newest transform waits for it before it is refused.
pub const WAIT_FOR_TRANSFORM: Duration = Duration::from_millis(100);

/// Resolves a frame to the chain's base frame through the TF buffer.
#[derive(Debug, Clone)]
pub struct Resolver {
    base: String,
    tf: Arc<Mutex<Buffer>>,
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
    /// A stamp after the newest transform: it may yet come.
    pub fn may_come(&self) -> bool {
        matches!(*self.error, FrameError::Extrapolation { future: true, .. })
    }
}

impl Resolver {
    /// A resolver to `base` with an empty buffer (nothing but the base and empty frames
    /// resolve until transforms arrive).
    pub fn new(base: &str) -> Self {
        Self {
            base: base.to_string(),
            tf: Arc::new(Mutex::new(Buffer::default())),
        }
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
        tf.lookup(&self.base, frame, t).map(Some).map_err(error)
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
                let Ok((m, _)) = r else { continue };
                let refused = insert(&tf, &m, stamped);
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
