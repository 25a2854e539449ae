//! `~/follow_cartesian_trajectory`: a ROS 2 action server of
//! `cartesian_control_msgs/action/FollowCartesianTrajectory` ([`super::cartesian`]), whose three
//! services answer both RMW request formats, as the parameter services do ([`super::params`]).
//!
//! Built on RustDDS directly. ros2-client has an action server, but its services decode one
//! request format only (one `ServiceMapping`), and its `ServiceTypeName` always puts `srv` in
//! the DDS type name where an action's services have `action`
//! (`cartesian_control_msgs::action::dds_::FollowCartesianTrajectory_SendGoal_Request_`); the
//! constructor that takes another prefix is private to the crate. So each service here is a
//! reader of raw payloads, registered on the node (so the graph shows it), on a topic made with
//! the right type name, and a RustDDS writer whose replies carry the request's sample identity
//! (what Fast DDS clients match) and, for a Cyclone DDS client, its 16-byte header in the
//! payload. The feedback and status topics are ordinary publishers on such topics.
//!
//! What the goals do:
//! - **Accepted, then checked.** Every goal is accepted; one that fails its checks is aborted
//!   at once with its result code and an `error_string` naming the point and field, because a
//!   rejected goal in ROS 2 has no result to carry them. A good one goes to the control thread
//!   as a timed trajectory ([`crate::controller::Controller::trajectory`]).
//! - **Executing** from the controller's `trajectory_started`; **feedback** at the status rate,
//!   also while paused.
//! - **Outcome** from the controller's events: `path_done` succeeds; `goal_blocked` and
//!   `goal_timeout` are `GOAL_TOLERANCE_VIOLATED` naming the task that holds the arm;
//!   `path_tolerance_violated` is `PATH_TOLERANCE_VIOLATED` (it wins a tick with both);
//!   `path_dropped` (a new goal, a `~/path`, a `~/waypoint`, a servo command or a pose target
//!   took over) aborts it with `INVALID_GOAL` and says which, as ros2_controllers' trajectory
//!   controller does; `cancelled` (the action's cancel or `~/cancel`) cancels it: the reference
//!   decelerates within the limits.
//! - **Results** are kept for the last [`KEPT_GOALS`] goals; a result request for a goal still
//!   running is answered when it ends.

use std::collections::{HashMap, VecDeque};
use std::sync::mpsc::SyncSender;
use std::sync::{Arc, Mutex};

use futures::StreamExt;
use ros2_client::dds::rustdds;
use ros2_client::{MessageInfo, QosProfile, RmwRequestId};
use serde::{Deserialize, Serialize};

use super::cartesian::{self, code, Feedback, Goal, GoalContext, GoalResult};
use super::inputs::Input;
use super::msg::{Header, Time};
use super::params::{self as srv, Format, RawPayload};
use super::protocol::StatusReport;
use super::{Logger, RosError};
use crate::controller::{Event, Takeover, TrajectoryError};

/// The action's name under the node.
pub const ACTION_NAME: &str = "follow_cartesian_trajectory";

/// Goals whose status and result are kept.
pub const KEPT_GOALS: usize = 64;

/// A goal's id (unique_identifier_msgs/UUID).
pub type GoalId = [u8; 16];

/// action_msgs/GoalStatus values.
pub mod status {
    /// Accepted, not started.
    pub const ACCEPTED: i8 = 1;
    /// Running.
    pub const EXECUTING: i8 = 2;
    /// A cancel was accepted.
    pub const CANCELING: i8 = 3;
    /// Reached.
    pub const SUCCEEDED: i8 = 4;
    /// Canceled.
    pub const CANCELED: i8 = 5;
    /// Ended otherwise.
    pub const ABORTED: i8 = 6;
}

/// action_msgs/GoalInfo.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalInfo {
    /// Its id.
    pub goal_id: GoalId,
    /// When it was accepted.
    pub stamp: Time,
}

/// action_msgs/GoalStatus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalStatus {
    /// Which.
    pub goal_info: GoalInfo,
    /// [`status`].
    pub status: i8,
}

/// action_msgs/GoalStatusArray.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalStatusArray {
    /// Every goal kept.
    pub status_list: Vec<GoalStatus>,
}
impl ros2_client::Message for GoalStatusArray {}

/// action_msgs/srv/CancelGoal request.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CancelRequest {
    /// A goal id (zero: all), and a stamp (non-zero: all accepted at or before it).
    pub goal_info: GoalInfo,
}

/// action_msgs/srv/CancelGoal response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CancelResponse {
    /// 0 none, 1 rejected, 2 unknown goal id, 3 goal terminated.
    pub return_code: i8,
    /// The goals now canceling.
    pub goals_canceling: Vec<GoalInfo>,
}

/// `<Action>_SendGoal_Request`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SendGoalRequest {
    /// The client's id for it.
    pub goal_id: GoalId,
    /// The goal.
    pub goal: Goal,
}

/// `<Action>_SendGoal_Response`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SendGoalResponse {
    /// Accepted.
    pub accepted: bool,
    /// When.
    pub stamp: Time,
}

/// `<Action>_GetResult_Request`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GetResultRequest {
    /// Which goal.
    pub goal_id: GoalId,
}

/// `<Action>_GetResult_Response`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GetResultResponse {
    /// [`status`] (0: unknown goal).
    pub status: i8,
    /// The result.
    pub result: GoalResult,
}

/// `<Action>_FeedbackMessage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FeedbackMessage {
    /// Which goal.
    pub goal_id: GoalId,
    /// Its feedback.
    pub feedback: Feedback,
}
impl ros2_client::Message for FeedbackMessage {}

/// One goal's record.
#[derive(Debug, Clone)]
struct Record {
    info: GoalInfo,
    /// The controller's id for it.
    seq: u64,
    status: i8,
    result: Option<GoalResult>,
    /// Result requests waiting for it to end.
    waiting: Vec<(RmwRequestId, Format)>,
}

/// The goals, shared by the services (tokio) and the publisher thread (events, feedback).
#[derive(Debug, Default)]
struct Table {
    goals: VecDeque<Record>,
    /// The goal the controller runs (its seq).
    running: Option<u64>,
    next_seq: u64,
    /// Where the reference is, from the last status report (the start of a goal's check).
    reference: Option<nalgebra::Isometry3<f64>>,
}

impl Table {
    fn by_id(&mut self, id: &GoalId) -> Option<&mut Record> {
        self.goals.iter_mut().find(|g| &g.info.goal_id == id)
    }

    fn by_seq(&mut self, seq: u64) -> Option<&mut Record> {
        self.goals.iter_mut().find(|g| g.seq == seq)
    }

    /// A new record; the oldest finished one goes when the table is full.
    fn push(&mut self, info: GoalInfo, status: i8) -> u64 {
        if self.goals.len() >= KEPT_GOALS {
            if let Some(i) = self.goals.iter().position(|g| g.result.is_some()) {
                self.goals.remove(i);
            }
        }
        self.next_seq += 1;
        self.goals.push_back(Record {
            info,
            seq: self.next_seq,
            status,
            result: None,
            waiting: Vec::new(),
        });
        self.next_seq
    }

    fn status_array(&self) -> GoalStatusArray {
        GoalStatusArray {
            status_list: self
                .goals
                .iter()
                .map(|g| GoalStatus {
                    goal_info: g.info,
                    status: g.status,
                })
                .collect(),
        }
    }
}

/// A service's reply writer.
type ReplyWriter =
    rustdds::no_key::DataWriter<RawPayload, rustdds::CDRSerializerAdapter<RawPayload>>;

/// The action server: its goal table, reply writers and publishers.
pub struct ActionServer {
    table: Mutex<Table>,
    goal_reply: ReplyWriter,
    cancel_reply: ReplyWriter,
    result_reply: ReplyWriter,
    feedback: ros2_client::Publisher<FeedbackMessage>,
    status: ros2_client::Publisher<GoalStatusArray>,
    /// The operational frame (feedback's `controlled_frame`).
    controlled: String,
    base: String,
    log: Logger,
    /// The control thread's input queue (for cancels).
    inputs: SyncSender<Input>,
}

/// What the goal service checks goals with and sends them to.
pub(super) struct GoalSink {
    /// The checks' context, but for the start pose and the clock (filled per goal).
    pub(super) frames: super::tf::Resolver,
    /// The chain's joints by name.
    pub(super) joints: HashMap<String, usize>,
    /// The running configuration (its limits).
    pub(super) params: Arc<super::protocol::Params>,
    /// The control thread's input queue.
    pub(super) inputs: SyncSender<Input>,
    /// The node's clock: sim time [s] while `/clock` is used, else the wall clock.
    pub(super) sim_clock: Option<Arc<std::sync::atomic::AtomicU64>>,
    /// Most points a goal may have: the controller's queue (`node.max_path_poses`).
    pub(super) max_points: usize,
}

impl std::fmt::Debug for GoalSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GoalSink")
            .field("joints", &self.joints)
            .finish_non_exhaustive()
    }
}

impl std::fmt::Debug for ActionServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ActionServer")
            .field("table", &self.table)
            .field("controlled", &self.controlled)
            .finish_non_exhaustive()
    }
}

impl GoalSink {
    fn now_s(&self) -> f64 {
        match &self.sim_clock {
            Some(c) => f64::from_bits(c.load(std::sync::atomic::Ordering::Relaxed)),
            None => {
                let t = Time::now();
                f64::from(t.sec) + f64::from(t.nanosec) * 1e-9
            }
        }
    }
}

/// rmw's request id of a request read as a plain sample (ServiceMapping::Enhanced's rule:
/// the related sample identity, else the sample's own; Fast DDS may leave its sequence number
/// unknown).
fn request_id(info: &MessageInfo) -> RmwRequestId {
    let own = RmwRequestId {
        writer_gid: info.publisher_gid(),
        sequence_number: info.sequence_number(),
    };
    let mut id = info.related_request_id().unwrap_or(own);
    if id.sequence_number == i64::from(rustdds::SequenceNumber::UNKNOWN) {
        id.sequence_number = info.sequence_number();
    }
    id
}

fn reply(writer: &ReplyWriter, id: RmwRequestId, bytes: Vec<u8>) {
    let options = rustdds::WriteOptionsBuilder::new()
        .source_timestamp(rustdds::Timestamp::now())
        .related_sample_identity(rustdds::SampleIdentity::from(id))
        .build();
    let _ = writer.write_with_options(RawPayload(bytes), options);
}

/// The DDS names and types of one of the action's entities.
struct Names {
    /// `<node fqn>/follow_cartesian_trajectory/_action/`.
    prefix: String,
}

impl Names {
    fn service(&self, name: &str) -> (String, String) {
        (
            format!("rq{}{name}Request", self.prefix),
            format!("rr{}{name}Reply", self.prefix),
        )
    }
}

fn dds_type(package: &str, kind: &str, name: &str) -> String {
    format!("{package}::{kind}::dds_::{name}_")
}

/// A reader of raw requests on `rq_topic` (registered on the node) and a writer of replies.
fn raw_service(
    node: &mut ros2_client::Node,
    participant: &rustdds::DomainParticipant,
    (rq, rr): (String, String),
    (rq_type, rr_type): (String, String),
) -> Result<(ros2_client::Subscription<RawPayload>, ReplyWriter), RosError> {
    // rmw's services default: reliable, volatile, keep last 10.
    let qos =
        QosProfile::publisher_default().history(ros2_client::qos::History::KeepLast { depth: 10 });
    let dds_qos: rustdds::QosPolicies = (&qos).into();
    let err =
        |what: &str, e: &dyn std::fmt::Debug| RosError::create(what.to_string(), format!("{e:?}"));
    let rq_topic = participant
        .create_topic(rq.clone(), rq_type, &dds_qos, rustdds::TopicKind::NoKey)
        .map_err(|e| err(&rq, &e))?;
    let rr_topic = participant
        .create_topic(rr.clone(), rr_type, &dds_qos, rustdds::TopicKind::NoKey)
        .map_err(|e| err(&rr, &e))?;
    let reader = node
        .create_subscription::<RawPayload>(&rq_topic, Some(qos))
        .map_err(|e| err(&rq, &e))?;
    let writer = participant
        .create_publisher(&dds_qos)
        .and_then(|p| {
            p.create_datawriter_no_key::<RawPayload, rustdds::CDRSerializerAdapter<RawPayload>>(
                &rr_topic,
                Some(dds_qos.clone()),
            )
        })
        .map_err(|e| err(&rr, &e))?;
    Ok((reader, writer))
}

/// Read `reader`'s requests on tokio, each answered by `handle`.
fn serve(
    reader: ros2_client::Subscription<RawPayload>,
    handle: impl Fn(&[u8], RmwRequestId) + Send + 'static,
) {
    tokio::spawn(async move {
        let mut stream = std::pin::pin!(reader.async_stream());
        while let Some(r) = stream.next().await {
            if let Ok((payload, info)) = r {
                handle(&payload.0, request_id(&info));
            }
        }
    });
}

impl ActionServer {
    /// Create the action on `node` and serve it on tokio; goals are checked against `sink`'s
    /// context and sent to its control thread.
    ///
    /// # Errors
    /// [`RosError::Create`] if an entity cannot be created.
    pub(super) fn spawn(
        node: &mut ros2_client::Node,
        participant: &rustdds::DomainParticipant,
        cfg: &crate::config::Config,
        sink: GoalSink,
        log: Logger,
    ) -> Result<Arc<Self>, RosError> {
        let names = Names {
            prefix: format!("{}/{ACTION_NAME}/_action/", node.fully_qualified_name()),
        };
        let (pkg, ty) = cartesian::ACTION_TYPE;
        let pair = |name: &str| {
            (
                dds_type(pkg, "action", &format!("{ty}_{name}_Request")),
                dds_type(pkg, "action", &format!("{ty}_{name}_Response")),
            )
        };
        let (goal_rq, goal_reply) = raw_service(
            node,
            participant,
            names.service("send_goal"),
            pair("SendGoal"),
        )?;
        let (result_rq, result_reply) = raw_service(
            node,
            participant,
            names.service("get_result"),
            pair("GetResult"),
        )?;
        let (cancel_rq, cancel_reply) = raw_service(
            node,
            participant,
            names.service("cancel_goal"),
            (
                dds_type("action_msgs", "srv", "CancelGoal_Request"),
                dds_type("action_msgs", "srv", "CancelGoal_Response"),
            ),
        )?;
        let err = |what: String, e: &dyn std::fmt::Debug| RosError::create(what, format!("{e:?}"));
        let topic = |name: &str, ty: String, qos: &QosProfile| {
            let full = format!("rt{}{name}", names.prefix);
            participant
                .create_topic(full.clone(), ty, &qos.into(), rustdds::TopicKind::NoKey)
                .map_err(|e| err(full, &e))
        };
        let reliable = QosProfile::publisher_default();
        // rcl_action's status QoS: reliable, transient local, keep last 1, so that a client
        // that joins late hears the goals' states.
        let latched = QosProfile::publisher_default()
            .durability(ros2_client::qos::Durability::TransientLocal)
            .history(ros2_client::qos::History::KeepLast { depth: 1 });
        let fb_topic = topic(
            "feedback",
            dds_type(pkg, "action", &format!("{ty}_FeedbackMessage")),
            &reliable,
        )?;
        let st_topic = topic(
            "status",
            dds_type("action_msgs", "msg", "GoalStatusArray"),
            &latched,
        )?;
        let server = Arc::new(Self {
            table: Mutex::new(Table::default()),
            goal_reply,
            cancel_reply,
            result_reply,
            feedback: node
                .create_publisher(&fb_topic, Some(reliable))
                .map_err(|e| err("feedback".into(), &e))?,
            status: node
                .create_publisher(&st_topic, Some(latched))
                .map_err(|e| err("status".into(), &e))?,
            controlled: cfg.model.tip.clone(),
            base: cfg.model.base.clone(),
            log,
            inputs: sink.inputs.clone(),
        });
        let s = server.clone();
        serve(goal_rq, move |payload, id| s.send_goal(payload, id, &sink));
        let s = server.clone();
        serve(result_rq, move |payload, id| s.get_result(payload, id));
        let s = server.clone();
        serve(cancel_rq, move |payload, id| s.cancel_goal(payload, id));
        server.publish_status(&server.lock());
        Ok(server)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Table> {
        // A panic while holding it stopped the process (panic_stop); the data stays usable.
        self.table
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn publish_status(&self, table: &Table) {
        let _ = self.status.publish(table.status_array());
    }

    /// End goal `seq` with `status` and `result`; waiting result requests are answered.
    fn finish(&self, table: &mut Table, seq: u64, status: i8, result: GoalResult) {
        if table.running == Some(seq) {
            table.running = None;
        }
        let Some(g) = table.by_seq(seq) else { return };
        if g.result.is_some() {
            return;
        }
        g.status = status;
        for (id, format) in std::mem::take(&mut g.waiting) {
            let bytes = srv::encode(
                format,
                &GetResultResponse {
                    status,
                    result: result.clone(),
                },
            );
            reply(&self.result_reply, id, bytes);
        }
        let text = format!(
            "action_goal_{} id={} error_code={} error_string={:?}",
            match status {
                status::SUCCEEDED => "succeeded",
                status::CANCELED => "canceled",
                _ => "aborted",
            },
            seq,
            result.error_code,
            result.error_string
        );
        g.result = Some(result);
        self.log.info(&text);
        self.publish_status(table);
    }
}

impl ActionServer {
    /// `send_goal`: accept, check, and send a good goal to the control thread; abort a bad one
    /// at once with its code.
    fn send_goal(&self, payload: &[u8], id: RmwRequestId, sink: &GoalSink) {
        let (format, request) = match srv::decode::<SendGoalRequest>(payload) {
            Ok(decoded) => decoded,
            Err(_) => {
                self.over_limit(payload, id);
                return;
            }
        };
        let mut table = self.lock();
        let Some(seq) = self.accept(&mut table, request.goal_id, id, format) else {
            return;
        };
        let limits = sink
            .params
            .state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .view()
            .node
            .limits;
        let ctx = GoalContext {
            frames: &sink.frames,
            controlled: &self.controlled,
            joints: &sink.joints,
            limits,
            start: table.reference,
            now_s: sink.now_s(),
            max_points: sink.max_points,
        };
        let checked = cartesian::check(&request.goal, &ctx);
        let refused = match checked {
            Err(r) => Some(r),
            Ok(c) => {
                let input = Input::Trajectory {
                    id: seq,
                    points: c.points,
                    delay_s: c.delay_s,
                    options: c.options,
                };
                sink.inputs
                    .try_send(input)
                    .err()
                    .map(|_| cartesian::Refusal {
                        code: code::INVALID_GOAL,
                        why: "the control thread's input queue is full: send it again".into(),
                    })
            }
        };
        if let Some(r) = refused {
            self.publish_status(&table);
            let result = GoalResult {
                error_code: r.code,
                error_string: r.why,
            };
            self.finish(&mut table, seq, status::ABORTED, result);
        } else {
            self.publish_status(&table);
        }
    }

    /// Answer `send_goal` request `id`: accepted, and recorded, unless the client used
    /// `goal_id` before (rcl_action refuses that: the client made a mistake). The goal's seq.
    fn accept(
        &self,
        table: &mut Table,
        goal_id: GoalId,
        id: RmwRequestId,
        format: Format,
    ) -> Option<u64> {
        let stamp = Time::now();
        let accepted = table.by_id(&goal_id).is_none();
        let r = SendGoalResponse { accepted, stamp };
        reply(&self.goal_reply, id, srv::encode(format, &r));
        accepted.then(|| table.push(GoalInfo { goal_id, stamp }, status::ACCEPTED))
    }

    /// A goal that does not decode: past a field's limit it is accepted and aborted at once
    /// with the field, its size and the limit, as any refusal; otherwise (no goal id to answer
    /// to) it is logged.
    fn over_limit(&self, payload: &[u8], id: RmwRequestId) {
        let Some((format, body, why)) = srv::over_limit::<SendGoalRequest>(payload) else {
            self.log.warn(&format!(
                "{ACTION_NAME}: an undecodable send_goal request ({} bytes)",
                payload.len()
            ));
            return;
        };
        let mut goal_id = [0u8; 16];
        goal_id.copy_from_slice(body.get(..16).unwrap_or(&[0; 16]));
        let mut table = self.lock();
        let Some(seq) = self.accept(&mut table, goal_id, id, format) else {
            return;
        };
        let result = GoalResult {
            error_code: code::INVALID_GOAL,
            error_string: why,
        };
        self.finish(&mut table, seq, status::ABORTED, result);
    }

    /// `get_result`: the result now if the goal has ended, else when it does.
    fn get_result(&self, payload: &[u8], id: RmwRequestId) {
        let Ok((format, request)) = srv::decode::<GetResultRequest>(payload) else {
            return;
        };
        let mut table = self.lock();
        let answer = match table.by_id(&request.goal_id) {
            None => Some(GetResultResponse::default()),
            Some(g) => match &g.result {
                Some(r) => Some(GetResultResponse {
                    status: g.status,
                    result: r.clone(),
                }),
                None => {
                    g.waiting.push((id, format));
                    None
                }
            },
        };
        if let Some(a) = answer {
            reply(&self.result_reply, id, srv::encode(format, &a));
        }
    }

    /// `cancel_goal`: the goals it names (action_msgs/CancelGoal's rules) that have not ended
    /// are canceling; the controller cancels the running path, and each ends as canceled.
    fn cancel_goal(&self, payload: &[u8], id: RmwRequestId) {
        let Ok((format, request)) = srv::decode::<CancelRequest>(payload) else {
            return;
        };
        let info = request.goal_info;
        let all = info.goal_id == [0; 16];
        let before = (info.stamp != Time::default()).then_some(info.stamp);
        let mut table = self.lock();
        let matches = |g: &Record| {
            (all && before.is_none())
                || g.info.goal_id == info.goal_id
                || before
                    .is_some_and(|b| (g.info.stamp.sec, g.info.stamp.nanosec) <= (b.sec, b.nanosec))
        };
        let named = table.goals.iter().filter(|g| matches(g)).count();
        let mut canceling = Vec::new();
        let mut before_cancel = Vec::new();
        for g in table
            .goals
            .iter_mut()
            .filter(|g| matches(g) && g.result.is_none())
        {
            before_cancel.push((g.seq, g.status));
            g.status = status::CANCELING;
            canceling.push(g.info);
        }
        let mut return_code = match (canceling.is_empty(), named) {
            (false, _) => 0,
            (true, 0) if !all => 2,
            (true, 0) => 0,
            (true, _) => 3,
        };
        if !canceling.is_empty() && self.inputs.try_send(Input::Cancel).is_err() {
            // The control thread did not take it: nothing is canceling after all.
            for (seq, was) in before_cancel {
                if let Some(g) = table.by_seq(seq) {
                    g.status = was;
                }
            }
            canceling.clear();
            return_code = 1;
        } else {
            self.publish_status(&table);
        }
        let r = CancelResponse {
            return_code,
            goals_canceling: canceling,
        };
        reply(&self.cancel_reply, id, srv::encode(format, &r));
    }

    /// A controller event (on the publisher thread): a goal starts, or the running one ends.
    /// `level_names` name the task that blocks it.
    pub fn event(&self, e: &Event, level_names: &[String]) {
        let mut table = self.lock();
        if let Event::TrajectoryStarted { id } = e {
            if let Some(g) = table.by_seq(*id) {
                if g.result.is_none() && g.status == status::ACCEPTED {
                    g.status = status::EXECUTING;
                }
            }
            table.running = Some(*id);
            self.publish_status(&table);
            return;
        }
        if let Event::TrajectoryRefused { id, error } = e {
            let r = GoalResult {
                error_code: refusal_code(error),
                error_string: error.to_string(),
            };
            self.finish(&mut table, *id, status::ABORTED, r);
            return;
        }
        let Some(seq) = table.running else { return };
        let Some((status, error_code, error_string)) = outcome(e, level_names) else {
            return;
        };
        self.finish(
            &mut table,
            seq,
            status,
            GoalResult {
                error_code,
                error_string,
            },
        );
    }

    /// A status report (on the publisher thread): the running goal's feedback, and the
    /// reference's pose for the next goal's checks.
    pub(super) fn status(&self, s: &StatusReport) {
        let mut table = self.lock();
        table.reference = s.started.then_some(s.desired);
        let Some(seq) = table.running else { return };
        let Some(goal_id) = table.by_seq(seq).map(|g| g.info.goal_id) else {
            return;
        };
        drop(table);
        let header = Header {
            stamp: Time::now(),
            frame_id: self.base.clone(),
        };
        let _ = self.feedback.publish(FeedbackMessage {
            goal_id,
            feedback: cartesian::feedback(header, &self.controlled, &s.desired, &s.tip),
        });
    }
}

/// How a controller event ends the running goal: (status, code, error_string).
fn outcome(e: &Event, level_names: &[String]) -> Option<(i8, i32, String)> {
    let mm = |m: f64| m * 1e3;
    Some(match e {
        Event::PathDone { .. } => (status::SUCCEEDED, code::SUCCESSFUL, String::new()),
        Event::GoalBlocked { level, error_m, .. } => (
            status::ABORTED,
            code::GOAL_TOLERANCE_VIOLATED,
            format!(
                "blocked by {}, {:.0} mm short",
                level_names.get(*level).map_or("?", String::as_str),
                mm(*error_m)
            ),
        ),
        Event::GoalTimeout { error_m, .. } => (
            status::ABORTED,
            code::GOAL_TOLERANCE_VIOLATED,
            format!(
                "timed out: the tip is {:.1} mm short of the last point after the goal time tolerance",
                mm(*error_m)
            ),
        ),
        Event::PathToleranceViolated { axis, error, tolerance, .. } => (
            status::ABORTED,
            code::PATH_TOLERANCE_VIOLATED,
            format!(
                "left the path tolerance: {} error {error:.4} > {tolerance}",
                crate::trajectory::Tolerance::AXES[*axis % 6]
            ),
        ),
        Event::PathDropped { by, .. } => (
            status::ABORTED,
            code::INVALID_GOAL,
            match by {
                Takeover::Servo(d) => format!("aborted: a servo command ({}) took over", d.name()),
                other => format!("aborted: {} took over", other.text()),
            },
        ),
        Event::Cancelled { .. } => (status::CANCELED, code::SUCCESSFUL, "canceled".to_string()),
        _ => return None,
    })
}

/// The result code of a goal the control thread refused: a posture the chain has no level for
/// is INVALID_POSTURE, anything else INVALID_GOAL.
fn refusal_code(error: &TrajectoryError) -> i32 {
    match error {
        TrajectoryError::NoPostureLevel { .. } => code::INVALID_POSTURE,
        _ => code::INVALID_GOAL,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_posture_without_a_level_is_invalid_posture_and_other_refusals_invalid_goal() {
        let none = TrajectoryError::NoPostureLevel { joints: 9, max: 8 };
        assert_eq!(refusal_code(&none), code::INVALID_POSTURE);
        assert_eq!(
            refusal_code(&TrajectoryError::NotStarted),
            code::INVALID_GOAL
        );
    }
}
