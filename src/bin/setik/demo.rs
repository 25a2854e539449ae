//! `setik demo`: the controller and the kinematic loopback talking over DDS, localhost only, on a
//! domain of their own (so it never reaches a real arm), driven through the case-study-1 square.

use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _, Result};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, QosProfile};
use setik::config::Config;
use setik::ros::loopback::{Hold, LoopbackOptions};
use setik::ros::msg::{Header, Pose, PoseArray, PoseStamped, StringMsg, Time};
use setik::ros::node::pose_from_msg;
use setik::ros::Network;

pub(crate) fn loopback_options(
    cfg: &Config,
    rate_hz: Option<f64>,
    latency_ms: f64,
    drop: f64,
    point_per_message: bool,
    initial_q: Option<Vec<f64>>,
) -> Result<LoopbackOptions> {
    let n = cfg.model.dof();
    let initial_q = match initial_q {
        Some(q) if q.len() == n => q,
        Some(q) => bail!(
            "--initial-q has {} values; the chain has {n} joints: {}",
            q.len(),
            cfg.model.joint_names().join(", ")
        ),
        None => cfg.home.clone(),
    };
    Ok(LoopbackOptions {
        initial_q,
        rate_hz: rate_hz.unwrap_or(cfg.node.loopback_rate_hz),
        latency_ms,
        drop_fraction: drop,
        hold: if point_per_message {
            Hold::PointPerMessage
        } else {
            Hold::LastCommand
        },
        topic: cfg.node.joint_states_topic.clone(),
        reliable_commands: false,
        sample_on_command: false,
    })
}

/// The square's corners from where the tip starts [m, base frame]: the case-1 square's
/// (config/case1_square.yaml: 15 cm along the base's y, up 15 cm, back, down), which from the
/// Jaco²'s Home is exactly that square, and for any other arm the same square in front of its
/// `robot.home`.
const SQUARE: [[f64; 3]; 4] = [
    [0.0, 0.15, 0.0],
    [0.0, 0.15, 0.15],
    [0.0, 0.0, 0.15],
    [0.0, 0.0, 0.0],
];

pub(crate) async fn run(config: Option<&std::path::Path>, timeout_s: f64) -> Result<()> {
    let cfg = match config {
        Some(p) => setik::config::load_path(p)?,
        None => setik::config::load_default()?,
    };
    // A domain of its own: derived from the process id, away from the default 0.
    let network = Network::localhost(100 + (std::process::id() % 100) as u16);
    say!(
        "setik demo: ik_controller + loopback on DDS domain {} (localhost only)",
        network.domain_id
    );
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let stopped = |mut rx: tokio::sync::watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|v| *v).await;
    };

    let lb_opts = loopback_options(&cfg, None, 0.0, 0.0, false, None)?;
    let lb_ctx = setik::ros::context(network)?;
    let loopback = tokio::spawn(setik::ros::loopback::run(
        cfg.clone(),
        lb_opts,
        lb_ctx,
        stopped(stop_rx.clone()),
    ));
    let node_ctx = setik::ros::context(network)?;
    let controller = tokio::spawn(setik::ros::node::run(
        cfg.clone(),
        node_ctx,
        stopped(stop_rx.clone()),
    ));

    let result = drive(network, &cfg, timeout_s).await;
    let _ = stop_tx.send(true);
    let _ = controller.await;
    let _ = loopback.await;
    result
}

async fn drive(network: Network, cfg: &Config, timeout_s: f64) -> Result<()> {
    let context = setik::ros::context(network)?;
    let mut node = context
        .new_node(
            NodeName::new("/", "setik_demo").map_err(|e| anyhow!("{e:?}"))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(|e| anyhow!("demo node: {e:?}"))?;
    let spinner = node.spinner().map_err(|e| anyhow!("{e:?}"))?;
    tokio::spawn(async move {
        let _ = spinner.spin().await;
    });
    let qos = QosProfile::publisher_default();
    let name = |s: &str| Name::parse(s).map_err(|e| anyhow!("{s}: {e:?}"));
    let ee_t = node
        .create_topic(
            &name("/ik_controller/ee_pose")?,
            MessageTypeName::new("geometry_msgs", "PoseStamped"),
            &qos,
        )
        .map_err(|e| anyhow!("{e:?}"))?;
    let ee = node
        .create_subscription::<PoseStamped>(&ee_t, Some(qos.clone()))
        .map_err(|e| anyhow!("{e:?}"))?;
    let ev_t = node
        .create_topic(
            &name("/ik_controller/events")?,
            MessageTypeName::new("std_msgs", "String"),
            &qos,
        )
        .map_err(|e| anyhow!("{e:?}"))?;
    let ev = node
        .create_subscription::<StringMsg>(&ev_t, Some(qos.clone()))
        .map_err(|e| anyhow!("{e:?}"))?;
    let path_t = node
        .create_topic(
            &name("/ik_controller/path")?,
            MessageTypeName::new("geometry_msgs", "PoseArray"),
            &qos,
        )
        .map_err(|e| anyhow!("{e:?}"))?;
    let path_pub = node
        .create_publisher::<PoseArray>(&path_t, Some(qos.clone()))
        .map_err(|e| anyhow!("{e:?}"))?;

    let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
    let mut ee_stream = std::pin::pin!(ee.async_stream());
    let mut ev_stream = std::pin::pin!(ev.async_stream());
    // 1. The controller is up and holding the current pose.
    let start = setik::ros::next_message(&mut ee_stream, Duration::from_secs(30))
        .await
        .context("no ~/ee_pose from ik_controller within 30 s")?;
    let start_pose = pose_from_msg(&start.pose);
    let p = start_pose.translation.vector;
    say!(
        "controller up; end-effector at ({:.4}, {:.4}, {:.4}) in {}",
        p.x,
        p.y,
        p.z,
        cfg.model.base
    );

    // 2. The case-study-1 square from where the tip is, with its orientation.
    let o = start.pose.orientation;
    let poses: Vec<Pose> = SQUARE
        .iter()
        .map(|d| Pose {
            position: setik::ros::msg::Point {
                x: p.x + d[0],
                y: p.y + d[1],
                z: p.z + d[2],
            },
            orientation: o,
        })
        .collect();
    let path = PoseArray {
        header: Header {
            stamp: Time::now(),
            frame_id: cfg.model.base.clone(),
        },
        poses,
    };
    // Reliable, but the first sample can precede discovery: send until the path is acknowledged
    // by motion or an event.
    let mut sent = 0;
    let mut reached = 0;
    let mut moving = false;
    let started = Instant::now();
    loop {
        if sent == 0
            || (!moving && started.elapsed() > Duration::from_secs(sent as u64 * 2) && sent < 5)
        {
            let _ = path_pub.publish(path.clone());
            sent += 1;
            say!(
                "sent the case-1 square (15 cm, {} waypoints, from the tip) to /ik_controller/path",
                path.poses.len()
            );
        }
        if Instant::now() > deadline {
            bail!("the path did not finish within {timeout_s} s");
        }
        tokio::select! {
            r = ev_stream.next() => {
                let Some(Ok((m, _))) = r else { continue };
                let text = m.data;
                if text.starts_with("waypoint_reached") {
                    reached += 1;
                    say!("  [{:5.1} s] waypoint {reached} reached", started.elapsed().as_secs_f64());
                } else if let Some(rest) = text.strip_prefix("path_done ") {
                    say!("  [{:5.1} s] path done: {rest}", started.elapsed().as_secs_f64());
                    let field = |k: &str| rest.split_whitespace().find_map(|kv| kv.strip_prefix(k)).and_then(|v| v.parse::<f64>().ok());
                    let (rms, max) = (field("rms_error_m=").unwrap_or(f64::NAN), field("max_error_m=").unwrap_or(f64::NAN));
                    say!("tracking over the square: RMS {:.2} mm, max {:.2} mm", rms * 1e3, max * 1e3);
                    return Ok(());
                } else {
                    say!("  event: {text}");
                }
            }
            r = ee_stream.next() => {
                if let Some(Ok((m, _))) = r {
                    moving |= (pose_from_msg(&m.pose).translation.vector - p).norm() > 1e-3;
                }
            }
            _ = tokio::time::sleep(Duration::from_millis(200)) => {}
        }
    }
}
