//! `robot.urdf_topic`: the URDF from a topic, as a ROS system publishes it once for every node
//! (robot_state_publisher's `/robot_description`: std_msgs/String, reliable, transient local).
//!
//! At start the node waits for it, builds the configuration from it and starts; a URDF that does
//! not make a configuration is refused as a file would be (on `/rosout` and stderr), and the
//! node keeps waiting for a better one. While it runs, a republished URDF is reported and
//! ignored until a restart, unless it describes the same chain.

use futures::StreamExt;
use ros2_client::{MessageTypeName, Node, QosProfile};

use super::msg::StringMsg;
use super::{topic_name, Logger, RosError};
use crate::config::Config;
use crate::model::Model;

/// `/robot_description`'s QoS: what robot_state_publisher offers, so that a late subscriber
/// gets the one message published at its start.
fn qos() -> QosProfile {
    QosProfile::publisher_default()
        .durability(ros2_client::qos::Durability::TransientLocal)
        .history(ros2_client::qos::History::KeepLast { depth: 1 })
}

fn subscription(
    node: &mut Node,
    topic: &str,
) -> Result<ros2_client::Subscription<StringMsg>, RosError> {
    let t = node
        .create_topic(
            &topic_name(topic)?,
            MessageTypeName::new("std_msgs", "String"),
            &qos(),
        )
        .map_err(|e| RosError::create(format!("topic {topic}"), format!("{e:?}")))?;
    node.create_subscription::<StringMsg>(&t, Some(qos()))
        .map_err(|e| RosError::create(format!("{topic} subscription"), format!("{e:?}")))
}

/// Wait on `node` for the URDF on `topic` and make the configuration from it with `load`.
/// Each URDF `load` refuses is said on `/rosout` and stderr, and the wait goes on. `None` if
/// `shutdown` comes first.
///
/// # Errors
/// [`RosError::Create`] if the subscription cannot be made.
pub async fn wait_for_config(
    node: &mut Node,
    topic: &str,
    load: impl Fn(&str) -> Result<Config, crate::Error>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<Option<Config>, RosError> {
    let log = Logger::new(node, "info");
    let sub = subscription(node, topic)?;
    log.info(&format!(
        "waiting for the URDF on {topic} (std_msgs/String, transient local)"
    ));
    let mut stream = std::pin::pin!(sub.async_stream());
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let message = tokio::select! {
            m = stream.next() => m,
            () = &mut shutdown => return Ok(None),
        };
        let m = match message {
            Some(Ok((m, _))) => m,
            Some(Err(e)) => {
                log.warn(&format!(
                    "URDF on {topic}: {}",
                    super::bounded::undecodable(&e)
                ));
                continue;
            }
            None => continue,
        };
        match load(&m.data) {
            Ok(cfg) => {
                log.info(&format!(
                    "URDF from {topic} ({} bytes): chain {} -> {}, {} joints",
                    m.data.len(),
                    cfg.model.base,
                    cfg.model.tip,
                    cfg.model.dof()
                ));
                return Ok(Some(cfg));
            }
            Err(e) => log.warn(&format!(
                "URDF from {topic} refused ({} bytes): {e}; waiting for another",
                m.data.len()
            )),
        }
    }
}

/// While the node runs: a URDF republished on the configuration's `robot.urdf_topic` is
/// reported on `/rosout` and ignored (the chain is the controller's, fixed at start), saying
/// whether it is the same chain. The same text (a re-delivery) is passed over in silence.
///
/// # Errors
/// [`RosError::Create`] if the subscription cannot be made.
pub fn watch(node: &mut Node, cfg: &Config, log: Logger) -> Result<(), RosError> {
    let (Some(topic), Some(running)) = (
        cfg.origin.raw.robot.urdf_topic.clone(),
        cfg.origin.urdf_text.clone(),
    ) else {
        return Ok(());
    };
    let topic = cfg.node.topic(&topic);
    let sub = subscription(node, &topic)?;
    let chain = cfg.origin.urdf_model.clone();
    // A transient-local reader that joins late is given the writers' history, which may hold
    // texts published before the one the node started from (a URDF the wait refused): those
    // are not republications. History ends with the running text; a sample stamped after the
    // watch began is new whatever came before it.
    let began = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
    tokio::spawn(async move {
        let mut stream = std::pin::pin!(sub.async_stream());
        let mut in_history = true;
        while let Some(r) = stream.next().await {
            let (m, info) = match r {
                Ok(r) => r,
                Err(e) => {
                    log.warn(&format!(
                        "URDF republished on {topic}: {}",
                        super::bounded::undecodable(&e)
                    ));
                    continue;
                }
            };
            if *m.data == *running {
                in_history = false;
                continue;
            }
            let stamped_before = info.source_timestamp().is_none_or(|t| t.to_nanos() < began);
            if in_history && stamped_before {
                continue;
            }
            let verdict = match same_chain(&m.data, &topic, &chain) {
                Ok(true) => "the same chain: nothing to do".to_string(),
                Ok(false) => {
                    "a different chain: ignored; restart setik to use it (the controller's chain is fixed at start)".to_string()
                }
                Err(e) => format!("it does not make the chain: {e}; ignored"),
            };
            log.warn(&format!(
                "URDF republished on {topic} ({} bytes): {verdict}",
                m.data.len()
            ));
        }
    });
    Ok(())
}

/// Whether `urdf` makes the chain `running` (the same joints, axes, placements and limits).
fn same_chain(urdf: &str, topic: &str, running: &Model) -> Result<bool, crate::ModelError> {
    let tip = running.tool.as_ref().map_or(&running.tip, |t| &t.link);
    let next = Model::from_urdf_str(urdf, topic, &running.base, tip)?;
    Ok(next.joints == running.joints && next.last_from_tip == without_tool(running))
}

/// The running chain's last placement without its tool.
fn without_tool(m: &Model) -> nalgebra::Isometry3<f64> {
    match &m.tool {
        Some(t) => m.last_from_tip * t.link_from_tool.inverse(),
        None => m.last_from_tip,
    }
}
