#!/usr/bin/env python3
"""Interoperability tests of `setik run` and `setik loopback` against an independent DDS peer:
Eclipse Cyclone DDS (the DDS under rmw_cyclonedds_cpp) through its Python binding, with ROS 2
type names and QoS. The peer does what a driver or an rclpy script would do: it publishes
joint states and goals, and reads the commands of each adapter with their type names, layout
and units.

Run inside ../shared/netns-run (tests/run.sh does): every participant here and the setik
processes it starts share that network namespace. Exit status 0 when every test passes; the
last line is "N passed, M failed".
"""

import copy
import math
import os
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(ROOT, "launch_scripts"))

import ros2_types as M  # noqa: E402
import setik_common  # noqa: E402
from harness import FINGERS, HOME, JOINTS, ROOT, Domains, Setik, rotate, run_tests  # noqa: E402

# ROS 2 defaults: reliable, volatile, keep-last 10; XCDR1 as the ROS 2 RMWs use.
RELIABLE = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.History.KeepLast(10),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)
SENSOR = Qos(
    Policy.Reliability.BestEffort,
    Policy.History.KeepLast(5),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)

# /rosout: reliable, transient-local, keep-last 1000.
ROSOUT = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1000),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)

DOMAINS = Domains(40)


class Peer:
    def __init__(self, domain):
        self.dp = DomainParticipant(domain)

    def writer(self, name, ty, qos=RELIABLE):
        return DataWriter(self.dp, Topic(self.dp, "rt" + name, ty), qos=qos)

    def reader(self, name, ty, qos=RELIABLE):
        return DataReader(self.dp, Topic(self.dp, "rt" + name, ty), qos=qos)


def take_until(reader, pred, timeout, every=None):
    """Take samples until pred(sample) holds; call every() meanwhile (e.g. to publish states)."""
    end = time.time() + timeout
    while time.time() < end:
        if every:
            every()
        for s in reader.take(N=100):
            if pred(s):
                return s
        time.sleep(0.01)
    return None


def write_until(writer, msg, reader, pred, timeout, tries=3):
    """Write `msg` until `reader` takes a sample for which pred holds (a writer just created
    may not be matched yet: volatile durability loses what it wrote before)."""
    for _ in range(tries):
        writer.write(msg)
        got = take_until(reader, pred, timeout)
        if got is not None:
            return got
    return None


def drain(reader, seconds, every=None):
    """Every sample received during `seconds`."""
    out = []
    end = time.time() + seconds
    while time.time() < end:
        if every:
            every()
        out.extend(reader.take(N=100))
        time.sleep(0.01)
    return out


def joint_state(q, names=JOINTS, extra=()):
    return M.JointState(
        header=M.Header(frame_id=""),
        name=list(names) + list(extra),
        position=list(q) + [0.0] * len(extra),
        velocity=[0.0] * (len(q) + len(extra)),
        effort=[],
    )


def next_domain():
    return DOMAINS.next()


class ParamClient:
    """A client of the node's services (parameters, triggers, the action's three) in one RMW's
    request format: `cyclone=False` sends the bare request
    (as rmw_fastrtps does; its id travels in the sample identity), `cyclone=True` puts
    rmw_cyclonedds' 16-byte header first and checks that the reply echoes it."""

    def __init__(self, domain, cyclone, node="/ik_controller"):
        # One participant per format: the two forms are different types under one DDS name.
        self.dp = DomainParticipant(domain)
        self.cyclone = cyclone
        self.node = node
        self.guid = 0x5E71_C0DE_0000_0000 + os.getpid()
        self.seq = 0
        self.endpoints = {}

    def _endpoints(self, service):
        if service not in self.endpoints:
            Req, Resp = M.service_types(service, self.cyclone)
            w = DataWriter(self.dp, Topic(self.dp, f"rq{self.node}/{service}Request", Req), qos=RELIABLE)
            r = DataReader(self.dp, Topic(self.dp, f"rr{self.node}/{service}Reply", Resp), qos=RELIABLE)
            self.endpoints[service] = (Req, w, r)
            end = time.time() + 15
            # Wait for the service (as rclpy's wait_for_service): both directions matched, and
            # a moment for the server to discover this reader too (a reply written before that
            # is lost: the classic first-call race of ROS 2 services).
            while time.time() < end and not (w.get_matched_subscriptions() and r.get_matched_publications()):
                time.sleep(0.05)
            assert w.get_matched_subscriptions(), f"{self.node}/{service}: no server"
            time.sleep(0.3)
        return self.endpoints[service]

    def connect(self, *services):
        """Wait for these services now (the first call of each waits otherwise)."""
        for service in services:
            self._endpoints(service)

    def send(self, service, **fields):
        """Write one request; its sequence number (in the Cyclone header if `cyclone`)."""
        Req, w, r = self._endpoints(service)
        self.seq += 1
        head = dict(client_guid=self.guid, sequence_number=self.seq) if self.cyclone else {}
        w.write(Req(**head, **fields))
        return self.seq

    def poll(self, service, seq):
        """The reply to request `seq` if it has come (Cyclone: the one whose header echoes it;
        other replies taken meanwhile are dropped), else None."""
        Req, w, r = self._endpoints(service)
        for reply in r.take(N=10):
            if self.cyclone:
                assert reply.client_guid == self.guid and reply.sequence_number <= self.seq, \
                    f"reply header {reply.client_guid:x}/{reply.sequence_number} does not echo a request's"
                if reply.sequence_number != seq:
                    continue
            return reply
        return None

    def wait_reply(self, service, seq, timeout):
        """The reply to request `seq` within `timeout` [s], else None."""
        end = time.time() + timeout
        while True:
            reply = self.poll(service, seq)
            if reply is not None or time.time() >= end:
                return reply
            time.sleep(0.01)

    def call(self, service, timeout=15, resend=2.0, **fields):
        """Request and wait for the reply; sent again every `resend` s without one (None: sent
        once, for a request that must not be repeated, such as a goal)."""
        Req, w, r = self._endpoints(service)
        r.take(N=100)  # nothing stale
        end = time.time() + timeout
        while time.time() < end:
            seq = self.send(service, **fields)
            wait = end - time.time() if resend is None else min(end - time.time(), resend)
            reply = self.wait_reply(service, seq, wait)
            if reply is not None:
                return reply
        raise AssertionError(f"{self.node}/{service}: no reply in {timeout} s")

    def get(self, *names):
        return self.call("get_parameters", names=list(names)).values

    def set(self, name, value, atomically=False):
        params = [M.Parameter(name=name, value=value)]
        if atomically:
            return [self.call("set_parameters_atomically", parameters=params).result]
        return self.call("set_parameters", parameters=params).results

    def set_all(self, pairs):
        params = [M.Parameter(name=n, value=v) for n, v in pairs]
        return self.call("set_parameters_atomically", parameters=params).result


def pdouble(x):
    return M.ParameterValue(type=3, double_value=float(x))


def pstring(x):
    return M.ParameterValue(type=4, string_value=x)


def command_steps(samples):
    """Largest change of any joint between consecutive commands."""
    d = [s.data for s in samples]
    return max((max(abs(a - b) for a, b in zip(u, v)) for u, v in zip(d, d[1:])), default=0.0)


# --- tests -------------------------------------------------------------------------------


def test_float64_multi_array_commands_from_joint_states():
    d = next_domain()
    node = Setik(d, "run")
    try:
        peer = Peer(d)
        js = peer.writer("/joint_states", M.JointState, SENSOR)
        cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
        diag = peer.reader("/diagnostics", M.DiagnosticArray)
        # Extra names (fingers) are ignored, as the kinova driver's 13 names.
        pub = lambda: js.write(joint_state(HOME, extra=FINGERS))  # noqa: E731
        c = take_until(cmds, lambda s: True, 20, pub)
        assert c is not None, "no command on /forward_velocity_controller/commands"
        assert len(c.data) == 7, f"one entry per joint, got {len(c.data)}"
        assert all(math.isfinite(v) for v in c.data)
        # Limits: the Jaco²'s 0.628 / 0.838 rad/s.
        assert all(abs(v) <= 0.8378 + 1e-9 for v in c.data), c.data
        s = take_until(diag, lambda s: s.status and s.status[0].message == "running", 10, pub)
        assert s is not None, "diagnostics never said running"
        names = [st.name for st in s.status]
        assert any("task ee_pose" in n for n in names), names
    finally:
        assert node.stop() == 0


def test_waypoint_reached_with_loopback():
    d = next_domain()
    loop = Setik(d, "loopback")
    node = Setik(d, "run")
    try:
        peer = Peer(d)
        ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
        events = peer.reader("/ik_controller/events", M.String)
        states = peer.reader("/joint_states", M.JointState)
        wp = peer.writer("/ik_controller/waypoint", M.PoseStamped)
        start = take_until(ee, lambda s: True, 30)
        assert start is not None, "no ~/ee_pose"
        p = start.pose.position
        assert abs(p.x - 0.2659) < 2e-3 and abs(p.y + 0.2121) < 2e-3 and abs(p.z - 0.5031) < 2e-3, p
        goal = M.PoseStamped(header=M.Header(frame_id="j2s7s300_link_base"), pose=copy.deepcopy(start.pose))
        goal.pose.position.x -= 0.04
        done = None
        for _ in range(5):
            wp.write(goal)
            done = take_until(events, lambda s: s.data.startswith("path_done"), 8)
            if done:
                break
        assert done is not None, "no path_done event"
        kind, f = setik_common.parse_event(done.data)
        assert kind == "path_done" and float(f["final_error_m"]) < 1e-3, done.data
        end = drain(ee, 0.5)[-1]
        assert abs(end.pose.position.x - (p.x - 0.04)) < 2e-3, end.pose.position
        js = drain(states, 0.3)
        assert js and js[-1].name[:7] == JOINTS, "loopback joint_states"
        assert any(abs(a - b) > 1e-3 for a, b in zip(js[-1].position, HOME)), "the arm moved"
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_waypoint_file_sent_as_path_like_publish_waypoints_py():
    """What launch_scripts/publish_waypoints.py does, with the same shared code, over Cyclone."""
    d = next_domain()
    loop = Setik(d, "loopback")
    node = Setik(d, "run")
    try:
        peer = Peer(d)
        ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
        events = peer.reader("/ik_controller/events", M.String)
        path = peer.writer("/ik_controller/path", M.PoseArray)
        frame, waypoints = setik_common.load_waypoints(os.path.join(ROOT, "config", "case1_square.yaml"))
        start = take_until(ee, lambda s: True, 30)
        assert start is not None
        o = start.pose.orientation
        waypoints = setik_common.fill_orientation(waypoints, [o.x, o.y, o.z, o.w])
        msg = M.PoseArray(
            header=M.Header(frame_id=frame),
            poses=[M.Pose(position=M.Point(*p), orientation=M.Quaternion(*q)) for p, q, _ in waypoints],
        )
        reached = []
        done = None
        for _ in range(3):
            path.write(msg)
            end = time.time() + 25
            while time.time() < end and done is None:
                for e in events.take(N=20):
                    kind, f = setik_common.parse_event(e.data)
                    if kind == "waypoint_reached":
                        reached.append(int(f["index"]))
                    elif kind == "path_done":
                        done = f
                time.sleep(0.02)
            if done is not None:
                break
        assert done is not None, "the square never finished"
        assert len(reached) >= 3, f"waypoints reached: {reached}"
        assert float(done["rms_error_m"]) < 1e-3 and float(done["final_error_m"]) < 1e-3, done
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_ros_args_remaps_node_name_and_params_file():
    d = next_domain()
    params = os.path.join("/tmp", f"setik_params_{d}.yaml")
    with open(params, "w") as f:
        f.write("ik2:\n  ros__parameters:\n    state_timeout_ms: 150\n    tasks:\n      ee_pose:\n        gain: 3.0\n")
    node = Setik(d, "run", "--ros-args", "-r", "joint_states:=/arm/joint_states", "-r", "__node:=ik2",
                 "--params-file", params, "-p", "rate_hz:=50")
    try:
        peer = Peer(d)
        js = peer.writer("/arm/joint_states", M.JointState, SENSOR)
        ee = peer.reader("/ik2/ee_pose", M.PoseStamped)
        diag = peer.reader("/diagnostics", M.DiagnosticArray)
        pub = lambda: js.write(joint_state(HOME))  # noqa: E731
        assert take_until(ee, lambda s: True, 20, pub) is not None, "no /ik2/ee_pose from the remapped node"
        s = take_until(diag, lambda s: s.status[0].message == "running", 10, pub)
        assert s is not None and s.status[0].name.startswith("ik2:"), s and s.status[0].name
        # 50 Hz: about 50 commands a second.
        cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
        got = drain(cmds, 1.0, pub)
        assert 35 <= len(got) <= 65, f"rate_hz:=50 gave {len(got)} commands in 1 s"
    finally:
        assert node.stop() == 0
    bad = Setik(d, "run", "--ros-args", "-p", "rate_hz:=fast")
    assert bad.proc.wait(timeout=20) != 0, "a bad parameter must be refused"
    bad.log.flush()
    log = open(bad.log.name).read()
    assert "rate_hz" in log and "must be of type double" in log, log


def test_node_is_listed_in_ros_discovery_info():
    """What `ros2 node list` reads: rmw_dds_common ParticipantEntitiesInfo on ros_discovery_info."""
    d = next_domain()
    node = Setik(d, "run")
    try:
        peer = Peer(d)
        qos = Qos(
            Policy.Reliability.Reliable(duration(seconds=1)),
            Policy.Durability.TransientLocal,
            Policy.History.KeepLast(1),
            Policy.DataRepresentation(use_cdrv0_representation=True),
        )
        reader = DataReader(peer.dp, Topic(peer.dp, "ros_discovery_info", M.ParticipantEntitiesInfo), qos=qos)
        found = take_until(
            reader,
            lambda s: any(n.node_name == "ik_controller" and n.node_namespace == "/" for n in s.node_entities_info_seq),
            20,
        )
        assert found is not None, "ik_controller not announced on ros_discovery_info"
        info = next(n for n in found.node_entities_info_seq if n.node_name == "ik_controller")
        assert info.writer_gid_seq and info.reader_gid_seq, "the node's publishers and subscriptions are listed"
    finally:
        assert node.stop() == 0


def test_use_sim_time_follows_clock():
    """use_sim_time: the controller's time is /clock (rosgraph_msgs/Clock), as from a simulator
    or `ros2 bag play --clock`; here it runs at 4x wall speed, so the path finishes ~4x sooner."""
    d = next_domain()
    loop = Setik(d, "loopback")
    node = Setik(d, "run", "--ros-args", "-p", "use_sim_time:=true")
    try:
        peer = Peer(d)
        clock = peer.writer("/clock", M.Clock, SENSOR)
        ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
        events = peer.reader("/ik_controller/events", M.String)
        cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
        wp = peer.writer("/ik_controller/waypoint", M.PoseStamped)
        # No clock yet: the node holds still (zero commands), and a goal is refused with the
        # reason (the clock, not the states, which the loopback is sending).
        tail = drain(cmds, 1.0)
        assert tail and all(v == 0.0 for c in tail for v in c.data), "zero commands before /clock"
        early = M.PoseStamped(header=M.Header(frame_id=""), pose=M.Pose(
            position=M.Point(0.2, -0.3, 0.5), orientation=M.Quaternion(0.0, 0.0, 0.0, 1.0)))
        rej = write_until(wp, early, events, lambda s: s.data.startswith("goal_rejected"), 3)
        assert rej is not None and "no /clock received yet" in rej.data, rej and rej.data
        sim = [100.0]
        last = [time.time()]

        def tick():
            now = time.time()
            sim[0] += 4.0 * (now - last[0])
            last[0] = now
            s = int(sim[0])
            clock.write(M.Clock(clock=M.Time(sec=s, nanosec=int((sim[0] - s) * 1e9))))

        start = take_until(ee, lambda s: True, 20, tick)
        assert start is not None
        goal = M.PoseStamped(header=M.Header(frame_id=""), pose=copy.deepcopy(start.pose))
        goal.pose.position.z += 0.1  # 0.1 m at 0.05 m/s with acceleration: 3 s of sim time
        done = None
        t0 = time.time()
        for _ in range(3):
            wp.write(goal)
            done = take_until(events, lambda s: s.data.startswith("path_done"), 6, tick)
            if done:
                break
        assert done is not None, "no path_done in sim time"
        wall = time.time() - t0
        # path_done comes once the tip is within 2 mm, about 0.5 s of sim time after the
        # reference: real time would need 3.5 s.
        assert wall < 2.5, f"3.5 s of sim time at 4x should take < 2.5 s of wall time, took {wall:.2f} s"
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_nan_state_and_watchdog_give_zero_commands():
    d = next_domain()
    node = Setik(d, "run")
    try:
        peer = Peer(d)
        js = peer.writer("/joint_states", M.JointState, SENSOR)
        cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
        diag = peer.reader("/diagnostics", M.DiagnosticArray)
        good = lambda: js.write(joint_state(HOME))  # noqa: E731
        assert take_until(diag, lambda s: s.status[0].message == "running", 20, good), "not running"
        q = list(HOME)
        q[3] = float("nan")
        bad = lambda: js.write(joint_state(q))  # noqa: E731
        s = take_until(diag, lambda s: "refused" in s.status[0].message, 10, bad)
        assert s is not None and s.status[0].level == 2, "NaN state not refused"
        tail = drain(cmds, 0.3, bad)
        assert tail and all(v == 0.0 for c in tail[-5:] for v in c.data), [c.data for c in tail[-3:]]
        # Fresh states, then silence: the watchdog trips; zero commands keep coming.
        drain(cmds, 0.3, good)
        s = take_until(diag, lambda s: "stale" in s.status[0].message, 10)
        assert s is not None, "watchdog did not trip"
        drain(cmds, 0.2)
        tail = drain(cmds, 0.5)
        assert len(tail) >= 20, f"commands keep being published at 100 Hz, got {len(tail)} in 0.5 s"
        assert all(v == 0.0 for c in tail for v in c.data)
        # The node is alive and resumes on fresh states.
        assert take_until(diag, lambda s: s.status[0].message == "running", 10, good), "did not resume"
    finally:
        assert node.stop() == 0


def test_bad_goals_rejected_with_reason():
    d = next_domain()
    node = Setik(d, "run")
    try:
        peer = Peer(d)
        js = peer.writer("/joint_states", M.JointState, SENSOR)
        events = peer.reader("/ik_controller/events", M.String)
        path = peer.writer("/ik_controller/path", M.PoseArray)
        good = lambda: js.write(joint_state(HOME))  # noqa: E731
        drain(events, 1.0, good)
        bad = M.PoseArray(header=M.Header(frame_id="world"), poses=[M.Pose()])
        got = None
        for _ in range(5):
            path.write(bad)
            got = take_until(events, lambda s: s.data.startswith("goal_rejected"), 2, good)
            if got:
                break
        assert got is not None, "no goal_rejected"
        kind, f = setik_common.parse_event(got.data)
        assert '"world"' in f["reason"] and "j2s7s300_link_base" in f["reason"], got.data
        zero = M.PoseArray(header=M.Header(frame_id=""), poses=[M.Pose(orientation=M.Quaternion(0, 0, 0, 0))])
        path.write(zero)
        got = take_until(events, lambda s: s.data.startswith("goal_rejected"), 5, good)
        assert got is not None and "zero quaternion" in got.data, got
    finally:
        assert node.stop() == 0


def test_sigint_publishes_zero_and_exits_0():
    d = next_domain()
    node = Setik(d, "run")
    peer = Peer(d)
    js = peer.writer("/joint_states", M.JointState, SENSOR)
    cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
    wp = peer.writer("/ik_controller/waypoint", M.PoseStamped)
    ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
    pub = lambda: js.write(joint_state(HOME))  # noqa: E731
    start = take_until(ee, lambda s: True, 20, pub)
    assert start is not None
    # Moving: a far waypoint gives non-zero commands (the arm "is" at HOME: never converges).
    goal = M.PoseStamped(header=M.Header(frame_id=""), pose=copy.deepcopy(start.pose))
    goal.pose.position.z += 0.1
    moving = None
    for _ in range(5):
        wp.write(goal)
        moving = take_until(cmds, lambda s: max(abs(v) for v in s.data) > 1e-3, 2, pub)
        if moving:
            break
    assert moving is not None, "commands never non-zero"
    code = node.stop()
    tail = drain(cmds, 1.0)
    assert code == 0, f"exit status {code}"
    assert tail, "no command after SIGINT"
    assert all(v == 0.0 for v in tail[-1].data), tail[-1].data


def test_a_panic_in_any_thread_sends_a_zero_command_and_exits_non_zero():
    """Panic safety: SETIK_INJECT_FAULT (a test-only switch) panics one thread of a moving node;
    the last command a driver receives is zero, the panic is logged, and the exit status is 101."""
    for where in ("control", "publisher", "tokio"):
        d = next_domain()
        # idle_null_space:=optimize: held at HOME with no goal, the twins move the arm (with the
        # default, hold, an idle arm's command is zero and a zero after the panic proves nothing).
        node = Setik(d, "run", "--ros-args", "-p", "idle_null_space:=optimize",
                     env={"SETIK_INJECT_FAULT": f"panic_{where}:2.5"})
        try:
            peer = Peer(d)
            js = peer.writer("/joint_states", M.JointState, SENSOR)
            cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
            rosout = peer.reader("/rosout", M.Log, ROSOUT)
            got = []
            end = time.time() + 20
            while node.proc.poll() is None and time.time() < end:
                js.write(joint_state(HOME))
                got.extend(cmds.take(N=100))
                time.sleep(0.01)
            code = node.proc.wait(timeout=10)
            got.extend(drain(cmds, 0.5))
            assert code == 101, f"{where}: exit status {code}"
            # Held at HOME, the twins move the arm (optimize): commands were non-zero before the panic.
            assert any(max(abs(v) for v in c.data) > 1e-3 for c in got), f"{where}: never moving"
            assert got and all(v == 0.0 for v in got[-1].data), f"{where}: last command {got[-1].data if got else None}"
            log = node.output()
            assert "panicked" in log and "injected fault" in log and "zero command sent" in log, log[-2000:]
            fatal = [m for m in drain(rosout, 0.3) if m.level == 50]
            assert fatal and "panic in thread" in fatal[0].msg, [(m.level, m.msg) for m in fatal]
        finally:
            if node.proc.poll() is None:
                node.proc.kill()


def test_joint_trajectory_output_ends_at_rest_and_stops_after_sigkill():
    """output:=joint_trajectory: a peer playing joint_trajectory_controller gets the next point
    at the commanded velocity and a last point at rest within 5 periods; after a SIGKILL the
    last trajectory it got ends that soon; the loopback playing the controller then stops."""
    d = next_domain()
    # idle_null_space:=optimize: held at HOME, the twins move the arm, so the points move.
    node = Setik(d, "run", "--ros-args", "-p", "output:=joint_trajectory", "-p", "idle_null_space:=optimize")
    try:
        peer = Peer(d)
        js = peer.writer("/joint_states", M.JointState, SENSOR)
        traj = peer.reader("/joint_trajectory_controller/joint_trajectory", M.JointTrajectory)
        got = drain(traj, 2.0, lambda: js.write(joint_state(HOME)))
        moving = [m for m in got if len(m.points) == 2 and max(abs(v) for v in m.points[0].velocities) > 1e-3]
        assert moving, f"{len(got)} trajectories, none moving (held at HOME, the twins move the arm)"
        period = 0.01
        for m in moving:
            assert list(m.joint_names) == JOINTS, m.joint_names
            assert (m.header.stamp.sec, m.header.stamp.nanosec) == (0, 0), m.header.stamp
            first, last = m.points
            t0 = first.time_from_start.sec + first.time_from_start.nanosec * 1e-9
            t1 = last.time_from_start.sec + last.time_from_start.nanosec * 1e-9
            assert abs(t0 - period) < 1e-6 and t1 <= 5 * period + 1e-9, (t0, t1)
            assert all(v == 0.0 for v in last.velocities), last.velocities
            # From where the arm is (the node's estimate: the last state, plus its own commands
            # since): the next point one period of the commanded velocity on, the last two.
            for q, p, r, v in zip(HOME, first.positions, last.positions, first.velocities):
                assert abs(r - p - v * period) < 1e-9, (p, r, v)
                assert abs(p - v * period - q) <= 3 * abs(v) * period + 1e-9, (q, p, v)
    finally:
        node.proc.kill()
        node.proc.wait()
    # With the loopback playing the controller: the loop closes, and a SIGKILL stops the arm.
    cfg = os.path.join("/tmp", f"setik_jt_{d}.yaml")
    text = open(os.path.join(ROOT, "config", "jaco2_default.yaml")).read().replace("../urdf/", os.path.join(ROOT, "urdf") + "/")
    with open(cfg, "w") as f:
        f.write(setik_common.with_node_keys(text, "  output: joint_trajectory\n"))
    d = next_domain()
    loop = Setik(d, "loopback", cfg)
    node = Setik(d, "run", cfg)
    try:
        peer = Peer(d)
        ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
        events = peer.reader("/ik_controller/events", M.String)
        wp = peer.writer("/ik_controller/waypoint", M.PoseStamped)
        states = peer.reader("/joint_states", M.JointState, SENSOR)
        start = take_until(ee, lambda s: True, 30)
        assert start is not None, "no ee_pose through the trajectory loop"
        goal = M.PoseStamped(header=M.Header(frame_id=""), pose=copy.deepcopy(start.pose))
        goal.pose.position.z += 0.03
        done = write_until(wp, goal, events, lambda s: s.data.startswith("path_done"), 8)
        assert done is not None and float(setik_common.parse_event(done.data)[1]["final_error_m"]) < 1e-3, done
        # Moving again, then killed: the arm is at rest within the last trajectory's end.
        goal.pose.position.z -= 0.06
        wp.write(goal)
        time.sleep(0.5)
        assert any(max(abs(v) for v in s.velocity) > 1e-3 for s in drain(states, 0.2)), "not moving"
        node.proc.kill()
        node.proc.wait()
        time.sleep(0.1)
        after = drain(states, 0.3)
        assert after and all(max(abs(v) for v in s.velocity) == 0.0 for s in after), \
            [max(abs(v) for v in s.velocity) for s in after[:5]]
    finally:
        if node.proc.poll() is None:
            node.proc.kill()
        assert loop.stop() == 0


def test_kinova_adapter_deg_per_s_with_13_name_states():
    d = next_domain()
    node = Setik(d, "run", "config/jaco2_kinova_driver.yaml")
    try:
        peer = Peer(d)
        js = peer.writer("/j2s7s300_driver/out/joint_state", M.JointState, SENSOR)
        cmds = peer.reader("/j2s7s300_driver/in/joint_velocity", M.KinovaJointVelocity)
        ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
        wp = peer.writer("/ik_controller/waypoint", M.PoseStamped)
        # The driver's state: 13 names, 10 Hz; this peer integrates the commands it receives.
        q = list(HOME)
        last = [time.time()]
        cmd = [0.0] * 7

        def driver():
            now = time.time()
            if now - last[0] >= 0.1:
                for i in range(7):
                    q[i] += math.radians(cmd[i]) * (now - last[0])
                last[0] = now
                js.write(joint_state(q, extra=FINGERS))

        start = take_until(ee, lambda s: True, 20, driver)
        assert start is not None
        goal = M.PoseStamped(header=M.Header(frame_id="j2s7s300_link_base"), pose=copy.deepcopy(start.pose))
        goal.pose.position.y += 0.03
        wp.write(goal)
        biggest = 0.0
        end = time.time() + 15
        while time.time() < end:
            driver()
            for c in cmds.take(N=100):
                v = [c.joint1, c.joint2, c.joint3, c.joint4, c.joint5, c.joint6, c.joint7]
                cmd[:] = v
                biggest = max(biggest, max(abs(x) for x in v))
            time.sleep(0.005)
        assert 1.0 < biggest <= 48.01, f"kinova commands are deg/s within the Jaco² limits, max {biggest}"
        p = drain(ee, 0.5)[-1].pose.position
        assert abs(p.y - (start.pose.position.y + 0.03)) < 3e-3, p
    finally:
        assert node.stop() == 0


def test_parameters_in_both_request_formats():
    d = next_domain()
    node = Setik(d, "run", "--ros-args", "--log-level", "info")
    try:
        peer = Peer(d)
        rosout = peer.reader("/rosout", M.Log, ROSOUT)
        for cyclone in (False, True):
            c = ParamClient(d, cyclone)
            form = "cyclone header" if cyclone else "sample identity"
            names = c.call("list_parameters", prefixes=[], depth=0).result.names
            for n in ("rate_hz", "damping", "hierarchy", "tasks.ee_pose.gain", "velocity_limits.j2s7s300_joint_1"):
                assert n in names, (form, n, names)
            only_tasks = c.call("list_parameters", prefixes=["tasks.ee_pose"], depth=0).result
            assert only_tasks.names and all(n.startswith("tasks.ee_pose.") for n in only_tasks.names), only_tasks
            rate, gain = c.get("rate_hz", "tasks.ee_pose.gain")
            assert (rate.type, rate.double_value) == (3, 100.0), (form, rate)
            assert gain.type == 8 and list(gain.double_array_value) == [2.0, 2.0, 2.0, 1.5, 1.5, 1.5], gain
            assert c.get("no_such")[0].type == 0, "an unknown name is NOT_SET"
            types = c.call("get_parameter_types", names=["max_in_band", "use_sim_time"]).types
            assert list(types) == [2, 1], types
            rd, sim = c.call("describe_parameters", names=["rate_hz", "use_sim_time"]).descriptors
            assert rd.description and not rd.read_only, rd
            assert [(r.from_value, r.to_value) for r in rd.floating_point_range] == [(1.0, 10000.0)], rd
            assert sim.read_only, sim
            # Accepted, then read back.
            value = 0.02 if cyclone else 0.03
            (r,) = c.set("damping", pdouble(value))
            assert r.successful, (form, r.reason)
            assert c.get("damping")[0].double_value == value, form
            # Refused with the reason; the value is unchanged.
            (r,) = c.set("rate_hz", pstring("fast"))
            assert not r.successful and "rate_hz" in r.reason and "double" in r.reason, r
            (r,) = c.set("tasks.ee_pose.gain", pdouble(500.0))
            assert not r.successful and "rate_hz = 100" in r.reason, r
            (r,) = c.set("use_sim_time", M.ParameterValue(type=1, bool_value=True))
            assert not r.successful and "read-only" in r.reason, r
            assert c.get("rate_hz")[0].double_value == 100.0
            # Atomically: each alone is refused (gain > rate), together they are consistent.
            r = c.set_all([("rate_hz", pdouble(400)), ("tasks.ee_pose.gain", pdouble(300))])
            assert r.successful, r.reason
            r = c.set_all([("rate_hz", pdouble(100)), ("tasks.ee_pose.gain", M.ParameterValue(
                type=8, double_array_value=[2.0, 2.0, 2.0, 1.5, 1.5, 1.5]))])
            assert r.successful, r.reason
        logs = drain(rosout, 1.0)
        infos = [m for m in logs if m.level == 20 and "parameters set: damping" in m.msg]
        warns = [m for m in logs if m.level == 30 and "refused" in m.msg and "rate_hz" in m.msg]
        assert infos and warns, [(m.level, m.msg) for m in logs]
        assert all(m.name == "ik_controller" for m in infos + warns), infos[0].name
    finally:
        assert node.stop() == 0


def test_log_level_filters_stderr_and_rosout():
    d = next_domain()
    node = Setik(d, "run", "--ros-args", "--log-level", "warn")
    try:
        peer = Peer(d)
        rosout = peer.reader("/rosout", M.Log, ROSOUT)
        c = ParamClient(d, cyclone=True)
        assert c.set("damping", pdouble(0.02))[0].successful
        assert not c.set("damping", pdouble(-1.0))[0].successful
        logs = drain(rosout, 1.0)
        assert any(m.level == 30 and "damping" in m.msg for m in logs), [(m.level, m.msg) for m in logs]
        assert not any(m.level < 30 for m in logs), [(m.level, m.msg) for m in logs if m.level < 30]
    finally:
        assert node.stop() == 0
    text = open(node.log.name).read()
    assert "[WARN]" in text and "[INFO]" not in text, text


def test_hierarchy_switch_under_motion_without_a_jump():
    d = next_domain()
    default = os.path.join(ROOT, "config", "jaco2_default.yaml")
    # Another hierarchy for the same arm: the joint optimization twin pulls eight times harder;
    # this one switches in at once (switch_blend_s: 0), to show the jump the blend avoids.
    text = open(default).read().replace("../urdf/", os.path.join(ROOT, "urdf") + "/")
    assert "twin_gain: 0.5" in text
    instant = os.path.join("/tmp", f"setik_instant_{d}.yaml")
    with open(instant, "w") as f:
        # Without the acceleration limit too, which would also smooth the jump.
        accel = "  max_joint_acceleration: [4.0, 4.0, 4.0, 4.0, 6.0, 6.0, 6.0]"
        assert accel in text
        f.write(setik_common.with_node_keys(
            text.replace("twin_gain: 0.5", "twin_gain: 4.0").replace(accel, "  max_joint_acceleration: []"),
            "  switch_blend_s: 0.0\n"))
    broken = os.path.join("/tmp", f"setik_broken_{d}.yaml")
    with open(broken, "w") as f:
        f.write(text.replace("role: equality", "role: mandatory"))
    # A run-time switch reads only inside the start configuration's directory and its
    # node.hierarchy_dirs: start from a copy of the default beside the files above, listing the
    # checkout's config/ to switch back to.
    start = os.path.join("/tmp", f"setik_start_{d}.yaml")
    with open(start, "w") as f:
        f.write(setik_common.with_node_keys(text, f"  hierarchy_dirs: [{os.path.join(ROOT, 'config')}]\n"))
    loop = Setik(d, "loopback")
    node = Setik(d, "run", start)
    try:
        peer = Peer(d)
        ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
        cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
        events = peer.reader("/ik_controller/events", M.String)
        path = peer.writer("/ik_controller/path", M.PoseArray)
        c = ParamClient(d, cyclone=False)
        start = take_until(ee, lambda s: True, 30)
        assert start is not None, "no ~/ee_pose"
        # A long path back and forth: the arm is moving through every switch below.
        poses = []
        for k in range(6):
            p = copy.deepcopy(start.pose)
            p.position.y += 0.04 if k % 2 == 0 else -0.02
            poses.append(p)
        path.write(M.PoseArray(header=M.Header(frame_id=""), poses=poses))
        time.sleep(1.5)
        calm = command_steps(drain(cmds, 1.0))

        def switch(to):
            before = drain(cmds, 0.3)
            (r,) = c.set("hierarchy", pstring(to))
            after = drain(cmds, 1.0)
            return r, command_steps(before[-3:] + after)

        r, jump = switch(instant)
        assert r.successful, r.reason
        assert take_until(events, lambda s: s.data == "hierarchy_switched", 5), "no hierarchy_switched"
        r, blended = switch(default)
        assert r.successful, r.reason
        print(f"    command step per 10 ms: moving {calm:.4f}, instant switch {jump:.4f}, blended {blended:.4f} rad/s")
        assert jump > 4 * calm, f"the instant switch should jump: {jump} vs {calm} while moving"
        assert blended < 0.35 * jump, f"blended switch {blended} vs instant {jump}"
        # A broken file: refused with the file's error; the running hierarchy stays and moves on.
        r, after_broken = switch(broken)
        assert not r.successful and "mandatory" in r.reason and broken in r.reason, r.reason
        assert c.get("hierarchy")[0].string_value == default, c.get("hierarchy")[0]
        moving = drain(cmds, 0.5)
        assert moving and max(max(abs(v) for v in s.data) for s in moving) > 1e-3, "the node stopped moving"
        assert after_broken < 0.35 * jump, after_broken
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_rate_hz_set_live_changes_the_command_rate():
    d = next_domain()
    node = Setik(d, "run")
    try:
        peer = Peer(d)
        cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
        c = ParamClient(d, cyclone=True)
        assert take_until(cmds, lambda s: True, 20) is not None, "no commands"
        before = len(drain(cmds, 1.0))
        (r,) = c.set("rate_hz", pdouble(50))
        assert r.successful, r.reason
        time.sleep(0.3)
        after = len(drain(cmds, 1.0))
        assert 80 <= before <= 120 and 35 <= after <= 65, f"commands per second: {before} at 100 Hz, {after} at 50 Hz"
    finally:
        assert node.stop() == 0


def test_discovery_range_off_and_subnet():
    # OFF: the node announces itself to no one (not even this host); SUBNET: every interface
    # (here, inside netns-run, only loopback exists).
    for rng, visible in (("OFF", False), ("SUBNET", True)):
        d = next_domain()
        node = Setik(d, "run", env={"ROS_AUTOMATIC_DISCOVERY_RANGE": rng})
        try:
            peer = Peer(d)
            js = peer.writer("/joint_states", M.JointState, SENSOR)
            ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
            got = take_until(ee, lambda s: True, 6 if not visible else 20, lambda: js.write(joint_state(HOME)))
            assert (got is not None) == visible, f"ROS_AUTOMATIC_DISCOVERY_RANGE={rng}: ee_pose seen: {got is not None}"
        finally:
            assert node.stop() == 0
    bad = Setik(next_domain(), "run", env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "MOON"})
    assert bad.proc.wait(timeout=20) != 0
    log = open(bad.log.name).read()
    assert "MOON" in log and "LOCALHOST" in log, log


# --- collision: live obstacles on ~/obstacles, distances in /diagnostics, ~/markers --------

BASE = "j2s7s300_link_base"
INACTIVE_RGBA = (0.2, 0.7, 0.3, 0.4)  # src/ros/markers.rs Shade::Inactive


def live_only_config(d):
    """config/jaco2_table_obstacles.yaml without its three fixed balls: the obstacles task sees
    only the live set (~/obstacles)."""
    import re

    text = open(os.path.join(ROOT, "config", "jaco2_table_obstacles.yaml")).read()
    text = text.replace("../urdf/", os.path.join(ROOT, "urdf") + "/")
    stripped = re.sub(r"\nobstacles:\n(  - .*\n)+", "\n", text)
    assert stripped != text and "front_ball" not in stripped, "the fixed obstacles were not removed"
    path = os.path.join("/tmp", f"setik_live_only_{d}.yaml")
    with open(path, "w") as f:
        f.write(stripped)
    return path


def kvs(status):
    return {k.key: k.value for k in status.values}


def task_status(diag, name):
    """The DiagnosticStatus of task `name` in one /diagnostics message, or None."""
    return next((s for s in diag.status if s.name.endswith(f": task {name}")), None)


def sphere_marker(center, radius, ns="test", id=1, frame=BASE, action=0):
    return M.Marker(header=M.Header(frame_id=frame), ns=ns, id=id, type=2, action=action,
                    pose=M.Pose(position=M.Point(*center), orientation=M.Quaternion(0.0, 0.0, 0.0, 1.0)),
                    scale=M.Vector3(2 * radius, 2 * radius, 2 * radius),
                    color=M.ColorRGBA(0.5, 0.5, 0.5, 1.0))


def put_sphere(obstacles, events, centre, radius, ns, id):
    """Publish one live sphere on ~/obstacles until ~/events answers; it must be accepted."""
    got = write_until(obstacles, M.MarkerArray(markers=[sphere_marker(centre, radius, ns, id)]), events,
                      lambda e: e.data.startswith("obstacles_"), 3)
    assert got is not None, "no obstacles_updated / obstacles_refused on ~/events"
    assert got.data == "obstacles_updated count=1", got.data


def rgba(c):
    return (round(c.r, 3), round(c.g, 3), round(c.b, 3), round(c.a, 3))


def dist(a, b):
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def xyz(p):
    return (p.x, p.y, p.z)


def distance_to_segment(p, a, b):
    ab = [y - x for x, y in zip(a, b)]
    t = sum((pi - ai) * d for pi, ai, d in zip(p, a, ab)) / max(sum(d * d for d in ab), 1e-18)
    t = min(1.0, max(0.0, t))
    return dist(p, [ai + t * d for ai, d in zip(a, ab)])


class Watch:
    """What a moving test watches at once: one distance task's diagnostics (distance_m, active,
    in_band, witness), the controller's penetration key, ~/events, ~/ee_pose and the command
    count; `poll()` takes everything received so far."""

    def __init__(self, peer, task):
        self.task = task
        self.diag = peer.reader("/diagnostics", M.DiagnosticArray)
        self.events_r = peer.reader("/ik_controller/events", M.String)
        self.ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
        self.cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
        self.reset()

    def reset(self):
        self.distances = []  # (time, distance_m, witness_link, closest_to)
        self.active = False
        self.in_band = False
        self.penetrations = []
        self.events = []
        self.tips = []  # (time, (x, y, z))
        self.commands = []  # times
        self.diagnostics = 0

    def poll(self):
        now = time.time()
        for g in self.diag.take(N=100):
            st = task_status(g, self.task)
            if st is None:
                continue
            self.diagnostics += 1
            k = kvs(st)
            if "distance_m" in k and k["distance_m"] != "none":
                self.distances.append((now, float(k["distance_m"]), k["witness_link"], k["closest_to"]))
            self.active |= st.message == "active"
            self.in_band |= k.get("in_band") == "true"
            ctl = next((s for s in g.status if s.name.endswith(": controller")), None)
            if ctl is not None and kvs(ctl).get("penetration", "none") != "none":
                self.penetrations.append(kvs(ctl)["penetration"])
        for e in self.events_r.take(N=100):
            self.events.append(e.data)
        for p in self.ee.take(N=100):
            self.tips.append((now, xyz(p.pose.position)))
        self.commands.extend(now for _ in self.cmds.take(N=200))

    def run(self, seconds, until=None):
        end = time.time() + seconds
        while time.time() < end:
            self.poll()
            if until is not None and until(self):
                return True
            time.sleep(0.01)
        return until is None

    def event(self, kind):
        return next((e for e in self.events if e.startswith(kind + " ") or e == kind), None)

    def min_distance(self, since=0.0):
        return min((d for t, d, _, _ in self.distances if t >= since), default=math.inf)

    def tip(self):
        return self.tips[-1][1] if self.tips else None


def obstacle_run(d, offset):
    """The live-only Jaco² config with the loopback from Home; a sphere between the tip and a
    waypoint straight above it, `offset` [m] off the line (towards +x: in front of the hand,
    whose axis at Home points along +x). Returns (watch, start, goal, centre, radius, cmd reader).

    Geometry: the hand's padded bodies are capsules of radius 7.5 cm (0.065 + 0.01 padding) on
    link 7 (the palm, ending at the tip, and the finger bases across it); the task holds them
    2 cm clear (safety_min). A waypoint 20 cm away cannot have a sphere between with the
    straight line inside it while both ends are clear (each end needs >= r + 0.075 + 0.02 from
    the centre: 2 x 0.125 > 0.20), so the waypoint is 34 cm above the tip and the sphere
    (r = 4 cm) halfway: 17 cm from each end, the hand ~5 cm clear there (at the activation
    threshold), and the straight line passes `offset` < r from its centre: the padded hand
    (7.5 cm around the tip) would go deep into it."""
    cfg = live_only_config(d)
    loop = Setik(d, "loopback", cfg)
    node = Setik(d, "run", cfg)
    try:
        return _obstacle_run(d, offset, loop, node)
    except BaseException:
        node.stop()
        loop.stop()
        raise


def _obstacle_run(d, offset, loop, node):
    peer = Peer(d)
    w = Watch(peer, "obstacles")
    obstacles = peer.writer("/ik_controller/obstacles", M.MarkerArray)
    wp = peer.writer("/ik_controller/waypoint", M.PoseStamped)
    start_msg = take_until(w.ee, lambda s: True, 30)
    assert start_msg is not None, "no ~/ee_pose"
    start = xyz(start_msg.pose.position)
    assert dist(start, (0.2659, -0.2121, 0.5031)) < 3e-3, f"not at Home: tip {start}"
    rise, radius = 0.34, 0.04
    goal = (start[0], start[1], start[2] + rise)
    centre = (start[0] + offset, start[1], start[2] + rise / 2)
    assert distance_to_segment(centre, start, goal) < radius, "the straight line must pass inside the sphere"
    put_sphere(obstacles, w.events_r, centre, radius, "test", 7)
    w.reset()
    target = M.PoseStamped(header=M.Header(frame_id=BASE), pose=copy.deepcopy(start_msg.pose))
    target.pose.position = M.Point(*goal)
    wp.write(target)
    return w, (loop, node), start, goal, centre, radius


def stop_all(procs):
    loop, node = procs
    assert node.stop() == 0
    assert loop.stop() == 0


def assert_no_penetration(w, what):
    assert w.distances, f"{what}: no distance_m of the obstacles task in /diagnostics"
    worst = min(w.distances, key=lambda x: x[1])
    assert worst[1] >= -0.001, \
        f"{what}: PENETRATION: obstacles distance_m {worst[1]:.4f} m ({worst[2]} to {worst[3]}); " \
        f"penetration reports: {w.penetrations[:3]}"
    assert not w.penetrations, f"{what}: /diagnostics reported penetration: {w.penetrations[:3]}"
    return worst


def test_obstacle_avoided():
    d = next_domain()
    w, procs, start, goal, centre, radius = obstacle_run(d, 0.03)
    try:
        t0 = time.time()
        w.run(20, lambda w: w.event("path_done") is not None)
        done = w.event("path_done")
        assert done is not None, f"no path_done in 20 s; events {w.events}"
        # After the trajectory's end the pose task still converges onto the waypoint.
        arrived = w.run(8, lambda w: w.tip() is not None and dist(w.tip(), goal) < 0.01)
        tip = w.tip()
        assert arrived, f"the tip did not arrive within 1 cm of {goal}: at {tip}, {dist(tip, goal):.4f} m off; " \
                        f"events {w.events}"
        # Where it went: around the sphere, not through it.
        swerve = max(distance_to_segment(p, start, goal) for _, p in w.tips)
        inside = min(dist(p, centre) for _, p in w.tips)
        worst = assert_no_penetration(w, "obstacle_avoided")
        assert w.active, f"the obstacles task never activated (min distance_m {worst[1]:.4f})"
        assert worst[1] < 0.05, f"the obstacles task never reached its band: min distance_m {worst[1]:.4f}"
        assert all(c == "marker test/7" for _, _, _, c in w.distances), {c for _, _, _, c in w.distances}
        assert swerve > 0.03, f"the tip stayed within {swerve:.3f} m of the straight line: no detour"
        # Held there (informative: how still the arm holds next to the obstacle).
        w.tips.clear()
        w.run(5)
        wander = max(dist(p, goal) for _, p in w.tips)
        assert dist(w.tip(), goal) < 0.01, f"the tip left the waypoint: {dist(w.tip(), goal):.4f} m"
        print(f"    obstacle_avoided: min distance_m {worst[1]:.4f} ({worst[2]}), detour {swerve:.3f} m off the line, "
              f"tip >= {inside:.3f} m from the centre, {done}; arrived in {time.time() - t0 - 5:.1f} s; "
              f"then at rest: max {wander * 1000:.1f} mm off the waypoint over 5 s")
    finally:
        stop_all(procs)


def test_sphere_on_line():
    d = next_domain()
    w, procs, start, goal, centre, radius = obstacle_run(d, 0.0)
    try:
        ended = w.run(25, lambda w: w.event("path_done") is not None or w.event("goal_blocked") is not None)
        assert ended, f"neither path_done nor goal_blocked in 25 s; events {w.events}"
        worst = assert_no_penetration(w, "sphere_on_line")
        assert w.active, f"the obstacles task never activated (min distance_m {worst[1]:.4f})"
        # Either outcome is honest: the hand slid round the sphere and the tip reached the
        # waypoint (path_done only comes once it is within goal_position_tolerance), or it
        # stalled against it and goal_blocked names the obstacle task.
        blocked = w.event("goal_blocked")
        if blocked is not None:
            kind, f = setik_common.parse_event(blocked)
            assert f["task"] == "obstacles", f"blocked by {f['task']}, not the obstacle task: {blocked}"
            print(f"    sphere_on_line: ended with {blocked!r}")
        else:
            done = w.event("path_done")
            kind, f = setik_common.parse_event(done)
            error = float(f["final_error_m"])
            assert error <= 0.0025, f"path_done with the tip {error:.4f} m from the waypoint: {done}"
            print(f"    sphere_on_line: went round the sphere, path_done final_error_m {error:.4f}")
        # The node keeps commanding (the loop runs on; no safe stop), and still no penetration.
        n0 = len(w.commands)
        w.run(3)
        rate = (len(w.commands) - n0) / 3
        assert rate > 80, f"commands after the stop: {rate:.0f}/s"
        assert_no_penetration(w, "sphere_on_line (after the stop)")
        print(f"    sphere_on_line: min distance_m {worst[1]:.4f}; 3 s later the tip is "
              f"{dist(w.tip(), goal):.4f} m from the waypoint; events {w.events}")
    finally:
        stop_all(procs)


def test_below_table():
    d = next_domain()
    loop = Setik(d, "loopback")
    node = Setik(d, "run")
    try:
        peer = Peer(d)
        w = Watch(peer, "table")
        wp = peer.writer("/ik_controller/waypoint", M.PoseStamped)
        start_msg = take_until(w.ee, lambda s: True, 30)
        assert start_msg is not None, "no ~/ee_pose"
        start = xyz(start_msg.pose.position)
        below = M.PoseStamped(header=M.Header(frame_id=BASE), pose=copy.deepcopy(start_msg.pose))
        below.pose.position.z = -0.10
        w.reset()
        wp.write(below)
        # Down at 5 cm/s: the hand meets the table's band after ~8 s; the reference arrives at
        # ~12.6 s and waits there; goal_stall_s (1 s) later the node says what holds the arm.
        assert w.run(20, lambda w: w.event("goal_blocked") is not None), f"no goal_blocked; events {w.events}"
        done = w.event("goal_blocked")
        blocked_error = float(setik_common.parse_event(done)[1]["error_m"])
        assert w.event("path_done") is None, f"path_done for an unreachable goal: {w.events}"
        assert w.distances, "no distance_m of the table task"
        banded = [t for t, dd, _, _ in w.distances if dd < 0.05]
        assert banded, f"the table task never reached its band: min {w.min_distance():.4f}"
        settled = banded[0] + 1.0
        lowest = min(p[2] for _, p in w.tips)
        # Holding below the goal a little longer, then a reachable waypoint: back to the start.
        n0 = len(w.commands)
        w.run(1.5)
        rate = (len(w.commands) - n0) / 1.5
        worst = min(w.distances, key=lambda x: x[1])
        worst_settled = w.min_distance(since=settled)
        lowest = min(lowest, min(p[2] for _, p in w.tips))
        print(f"    below_table: table distance_m min {worst[1]:.4f} ({worst[2]}), {worst_settled:.4f} once settled; "
              f"tip z >= {lowest:.4f}; {done}; {rate:.0f} commands/s")
        assert worst[1] >= 0.0, f"the table was penetrated: distance_m {worst[1]:.4f} ({worst[2]})"
        assert worst_settled >= 0.02 - 0.005, f"table distance_m {worst_settled:.4f} < 0.015 after settling"
        assert lowest > 0.05, f"the hand went down to z = {lowest:.4f}"
        assert blocked_error > 0.1, f"goal_blocked error_m {blocked_error}: the goal is 10 cm below the table"
        assert not w.penetrations, w.penetrations[:3]
        assert rate > 80 and node.proc.poll() is None, f"the node stopped commanding: {rate:.0f}/s"
        w.events.clear()
        # on_goal_failure is `hold`: the blocked waypoint stays queued, so a new goal replaces
        # the queue (~/path) rather than queueing behind it (~/waypoint).
        path = peer.writer("/ik_controller/path", M.PoseArray)
        time.sleep(0.5)
        path.write(M.PoseArray(header=M.Header(frame_id=BASE), poses=[copy.deepcopy(start_msg.pose)]))
        assert w.run(20, lambda w: w.event("path_done") is not None), f"no path_done back up; events {w.events}"
        w.run(8, lambda w: dist(w.tip(), start) < 0.002)
        f = setik_common.parse_event(w.event("path_done"))[1]
        assert dist(w.tip(), start) < 0.01, \
            f"the reachable waypoint (the start) was not reached: tip {w.tip()}, {dist(w.tip(), start):.4f} m off; " \
            f"{w.event('path_done')}"
        print(f"    below_table: back at the start, {dist(w.tip(), start) * 1000:.1f} mm off "
              f"(path_done final_error_m {f['final_error_m']})")
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_bad_marker():
    d = next_domain()
    node = Setik(d, "run", live_only_config(d))
    try:
        peer = Peer(d)
        js = peer.writer("/joint_states", M.JointState, SENSOR)
        events = peer.reader("/ik_controller/events", M.String)
        obstacles = peer.writer("/ik_controller/obstacles", M.MarkerArray)
        markers = peer.reader("/ik_controller/markers", M.MarkerArray)
        diag = peer.reader("/diagnostics", M.DiagnosticArray)
        hold = lambda: js.write(joint_state(HOME))  # noqa: E731
        assert take_until(diag, lambda s: s.status[0].message == "running", 20, hold), "not running"
        # In front of the hand at Home (the tip at (0.266, -0.212, 0.503), the hand along +x).
        first = (0.45, -0.21, 0.50)
        put_sphere(obstacles, events, first, 0.03, "good", 1)

        def bad(i, **change):
            m = sphere_marker((0.3, 0.3, 0.3), 0.05, "bad", i)
            for k, v in change.items():
                setattr(m, k, v)
            return m

        identity = M.Quaternion(0.0, 0.0, 0.0, 1.0)
        nan = float("nan")
        cases = [
            (bad(1, pose=M.Pose(position=M.Point(0.3, nan, 0.3), orientation=identity)), ["pose position", "NaN", "not finite"]),
            (bad(2, scale=M.Vector3(0.0, 0.0, 0.0)), ["scale [0, 0, 0]", "> 0"]),
            (bad(3, scale=M.Vector3(-0.1, -0.1, -0.1)), ["scale [-0.1, -0.1, -0.1]"]),
            (bad(4, scale=M.Vector3(0.1, 0.2, 0.1)), ["SPHERE", "non-uniform scale [0.1, 0.2, 0.1]"]),
            (bad(5, type=0), ["type 0", "CUBE (1), SPHERE (2), CYLINDER (3)"]),
            (bad(6, header=M.Header(frame_id="world")), ['frame_id "world"', BASE]),
        ]
        for m, words in cases:
            # A good marker first: the message is refused as a whole, the good one too.
            msg = M.MarkerArray(markers=[sphere_marker((0.3, -0.5, 0.3), 0.05, "good", 2), m])
            key = f"marker bad/{m.id}"
            got = write_until(obstacles, msg, events, lambda e: e.data.startswith("obstacles_"), 3, tries=2)
            assert got is not None, f"{key}: no event"
            assert got.data.startswith("obstacles_refused"), f"{key}: accepted: {got.data}"
            missing = [x for x in [key] + words if x not in got.data]
            assert not missing, f"{key}: the reason lacks {missing}: {got.data}"
            assert "previous obstacle set is kept" in got.data, got.data
        # The first set is still the one in force: drawn on ~/markers, named in /diagnostics.
        take_until(markers, lambda s: False, 0.3, hold)  # drop what was published before
        m = take_until(markers, lambda s: True, 5, hold)
        assert m is not None, "no ~/markers"
        live = [x for x in m.markers if x.ns == "setik/live_obstacles"]
        assert len(live) == 1 and live[0].type == 2, [(x.type, xyz(x.pose.position)) for x in live]
        assert dist(xyz(live[0].pose.position), first) < 1e-9 and abs(live[0].scale.x - 0.06) < 1e-9, live[0]
        s = take_until(diag, lambda s: task_status(s, "obstacles") is not None, 5, hold)
        k = kvs(task_status(s, "obstacles"))
        assert k.get("closest_to") == "marker good/1", k
        print(f"    bad_marker: 6 refusals; in force: 1 SPHERE at {first}, closest_to {k['closest_to']!r} "
              f"at distance_m {k['distance_m']} ({k['witness_link']})")
    finally:
        assert node.stop() == 0


def test_start_inside_an_obstacle_is_reported_and_pushed_out():
    """A live sphere dropped onto the hand (the joint states pinned at Home, no loopback):
    /diagnostics says so, with a warning, naming the task, the link and the marker, while the
    node keeps commanding finite velocities that push the hand out."""
    d = next_domain()
    node = Setik(d, "run", live_only_config(d))
    try:
        peer = Peer(d)
        js = peer.writer("/joint_states", M.JointState, SENSOR)
        events = peer.reader("/ik_controller/events", M.String)
        obstacles = peer.writer("/ik_controller/obstacles", M.MarkerArray)
        diag = peer.reader("/diagnostics", M.DiagnosticArray)
        cmds = peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray)
        hold = lambda: js.write(joint_state(HOME))  # noqa: E731
        assert take_until(diag, lambda s: s.status[0].message == "running", 20, hold), "not running"
        # 8 cm in front of the tip along the hand's axis (+x at Home): inside the padded hand.
        inside = (0.266 + 0.08, -0.212, 0.503)
        put_sphere(obstacles, events, inside, 0.04, "drop", 9)
        s = take_until(diag, lambda s: kvs(s.status[0]).get("penetration", "none") != "none", 5, hold)
        assert s is not None, "no penetration reported in /diagnostics"
        c = s.status[0]
        pen = kvs(c)["penetration"]
        assert c.level == 1 and "in collision" in c.message, (c.level, c.message)
        assert "obstacles" in pen and "j2s7s300_link_7" in pen and "marker drop/9" in pen, pen
        k = kvs(task_status(s, "obstacles"))
        assert float(k["distance_m"]) < 0.0, k
        tail = drain(cmds, 1.0, hold)
        assert tail and all(math.isfinite(v) for c in tail for v in c.data), "non-finite commands"
        assert any(abs(v) > 1e-4 for v in tail[-1].data), "no push out: zero command"
        assert max(abs(v) for c in tail for v in c.data) <= 0.8378 + 1e-9, "over the velocity limits"
        print(f"    start_inside: {pen}; commanding {tail[-1].data[:7]}")
    finally:
        assert node.stop() == 0


def test_markers():
    d = next_domain()
    cfg = os.path.join("/tmp", f"setik_markers_{d}.yaml")
    with open(cfg, "w") as f:
        f.write(open(os.path.join(ROOT, "config", "jaco2_table_obstacles.yaml")).read()
                .replace("../urdf/", os.path.join(ROOT, "urdf") + "/"))
    node = Setik(d, "run", cfg)
    try:
        peer = Peer(d)
        js = peer.writer("/joint_states", M.JointState, SENSOR)
        markers = peer.reader("/ik_controller/markers", M.MarkerArray)
        events = peer.reader("/ik_controller/events", M.String)
        obstacles = peer.writer("/ik_controller/obstacles", M.MarkerArray)
        diag = peer.reader("/diagnostics", M.DiagnosticArray)
        ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
        hold = lambda: js.write(joint_state(HOME))  # noqa: E731
        tip = take_until(ee, lambda s: True, 20, hold)
        assert tip is not None, "no ~/ee_pose"
        tip = xyz(tip.pose.position)
        assert take_until(markers, lambda s: True, 10, hold) is not None, "no ~/markers"
        got = drain(markers, 2.0, hold)
        assert 14 <= len(got) <= 26, f"~/markers at about 10 Hz: {len(got)} in 2 s"
        m = got[-1].markers
        assert m[0].action == 3, f"the first marker is a DELETEALL, got action {m[0].action}"
        assert all(x.action == 0 for x in m[1:]), {x.action for x in m[1:]}
        assert all(x.header.frame_id == BASE for x in m), {x.header.frame_id for x in m}
        bodies = [x for x in m if x.ns == "setik/bodies"]
        assert len(bodies) == 27, f"9 bodies as 2 SPHERE + 1 CYLINDER each: {len(bodies)} markers"
        assert sorted(x.id for x in bodies) == list(range(27)), [x.id for x in bodies]
        diameters = []
        for k in range(9):
            a, b, c = sorted(bodies, key=lambda x: x.id)[3 * k:3 * k + 3]
            assert (a.type, b.type, c.type) == (2, 2, 3), (k, a.type, b.type, c.type)
            dia = a.scale.x
            assert all(abs(s - dia) < 1e-9 for s in (a.scale.y, a.scale.z, b.scale.x, b.scale.y, b.scale.z,
                                                       c.scale.x, c.scale.y)), (k, a.scale, b.scale, c.scale)
            pa, pb, pc = xyz(a.pose.position), xyz(b.pose.position), xyz(c.pose.position)
            assert abs(c.scale.z - dist(pa, pb)) < 1e-6, (k, c.scale.z, dist(pa, pb))
            assert dist(pc, [(u + v) / 2 for u, v in zip(pa, pb)]) < 1e-6, (k, pc, pa, pb)
            diameters.append(round(dia, 6))
        # Padded radii: 0.055 + 0.01 on links base..6, 0.065 + 0.01 for the hand's two.
        assert sorted(diameters) == [0.13] * 7 + [0.15] * 2, diameters
        hand_ends = [xyz(x.pose.position) for x in bodies if x.type == 2 and abs(x.scale.x - 0.15) < 1e-6]
        assert min(dist(p, tip) for p in hand_ends) < 1e-4, "the palm capsule ends at the tip (end effector)"
        planes = [x for x in m if x.ns == "setik/planes"]
        assert len(planes) == 1 and planes[0].type == 1, [(x.type, x.scale) for x in planes]
        assert abs(planes[0].pose.position.z + 0.001) < 1e-9 and abs(planes[0].scale.z - 0.002) < 1e-9, planes[0]
        # The YAML's three balls of 4 cm radius (unpadded: obstacles are drawn as given).
        fixed = [x for x in m if x.ns == "setik/obstacles"]
        yaml_balls = [(0.486, -0.137, 0.578), (0.266, 0.158, 0.578), (0.266, -0.137, 0.873)]
        assert len(fixed) == 3 and all(min(dist(xyz(x.pose.position), c) for c in yaml_balls) < 1e-9 for x in fixed) \
            and all(min(dist(xyz(x.pose.position), c) for x in fixed) < 1e-9 for c in yaml_balls), \
            [xyz(x.pose.position) for x in fixed]
        assert all(x.type == 2 and abs(x.scale.x - 0.08) < 1e-9 for x in fixed), [(x.type, x.scale) for x in fixed]
        assert not [x for x in m if x.ns == "setik/live_obstacles"], "no live obstacle yet"
        assert all(rgba(x.color) == INACTIVE_RGBA for x in m[1:]), \
            {(x.ns, rgba(x.color)) for x in m[1:] if rgba(x.color) != INACTIVE_RGBA}
        # A live sphere 2.5 cm (padded) in front of the hand: the obstacles task (activation
        # threshold 3 cm) is in its band.
        centre = (tip[0] + 0.13, tip[1], tip[2])
        put_sphere(obstacles, events, centre, 0.03, "near", 3)
        s = take_until(diag, lambda s: task_status(s, "obstacles") is not None
                       and kvs(task_status(s, "obstacles")).get("closest_to") == "marker near/3", 5, hold)
        assert s is not None, "the obstacles task does not see the live sphere"
        st = task_status(s, "obstacles")
        k = kvs(st)
        assert float(k["distance_m"]) < 0.03 and (k["in_band"] == "true" or st.message == "active"), (st.message, k)
        drain(markers, 0.3, hold)
        m = take_until(markers, lambda s: True, 5, hold).markers
        live = [x for x in m if x.ns == "setik/live_obstacles"]
        assert len(live) == 1 and live[0].type == 2 and dist(xyz(live[0].pose.position), centre) < 1e-9, live
        assert abs(live[0].scale.x - 0.06) < 1e-9, live[0].scale
        assert rgba(live[0].color) != INACTIVE_RGBA, f"the live sphere in band is drawn inactive {rgba(live[0].color)}"
        bodies = sorted((x for x in m if x.ns == "setik/bodies"), key=lambda x: x.id)
        shaded = {k // 3 for k, x in enumerate(bodies) if rgba(x.color) != INACTIVE_RGBA}
        hand = {k // 3 for k, x in enumerate(bodies) if abs(x.scale.x - 0.15) < 1e-6}
        assert shaded and shaded <= hand, \
            f"bodies shaded (capsule indices) {sorted(shaded)}, the hand's {sorted(hand)}: the witness " \
            f"{k['witness_link']} should be, and only the hand"
        fixed = [x for x in m if x.ns == "setik/obstacles"]
        assert all(rgba(x.color) == INACTIVE_RGBA for x in fixed), [rgba(x.color) for x in fixed]
        print(f"    markers: {len(m)} markers; obstacles task {st.message}, in_band {k['in_band']}, "
              f"distance_m {k['distance_m']} ({k['witness_link']}); live sphere {rgba(live[0].color)}, "
              f"hand capsules {sorted(shaded)} shaded")
    finally:
        assert node.stop() == 0


# --- servoing ---------------------------------------------------------------------------


class NodeAndLoopback:
    """`setik loopback` and `setik run` (the default) on a fresh domain, with a peer and the
    readers every servo test uses; on exit both are stopped, and must exit 0 (unless the test
    already failed: its own error is the one to see)."""

    def __enter__(self):
        self.d = next_domain()
        self.loop = Setik(self.d, "loopback")
        self.node = Setik(self.d, "run")
        self.peer = Peer(self.d)
        self.ee = self.peer.reader("/ik_controller/ee_pose", M.PoseStamped)
        self.events = self.peer.reader("/ik_controller/events", M.String)
        self.diag = self.peer.reader("/diagnostics", M.DiagnosticArray)
        return self

    def start(self):
        """The first ~/ee_pose (the node is up and has states)."""
        s = take_until(self.ee, lambda s: True, 30)
        assert s is not None, "no ~/ee_pose"
        return s

    def goal_from(self, start, dx=0.0, dy=0.0, dz=0.0):
        """A ~/waypoint at `start` moved by (dx, dy, dz), sent until the tip starts moving."""
        wp = self.peer.writer("/ik_controller/waypoint", M.PoseStamped)
        goal = M.PoseStamped(header=M.Header(frame_id=BASE), pose=copy.deepcopy(start.pose))
        goal.pose.position.x += dx
        goal.pose.position.y += dy
        goal.pose.position.z += dz
        p0 = xyz(start.pose.position)
        moving = write_until(wp, goal, self.ee, lambda s: dist(xyz(s.pose.position), p0) > 0.002, 3)
        assert moving is not None, "the path did not start"
        return goal

    def __exit__(self, exc_type, *exc):
        codes = (self.node.stop(), self.loop.stop())
        if exc_type is None:
            assert codes == (0, 0), f"exit codes node, loopback: {codes}"


TIP = "j2s7s300_end_effector"
# The default's max_joint_acceleration [rad/s²] and rate: the most a command entry may change
# from one 10 ms command to the next.
MAX_STEP = [4.0 * 0.01] * 4 + [6.0 * 0.01] * 3


def twist_msg(v, w=(0.0, 0.0, 0.0), frame=BASE):
    return M.TwistStamped(header=M.Header(frame_id=frame),
                          twist=M.Twist(linear=M.Vector3(*v), angular=M.Vector3(*w)))


def pose_of(sample):
    p, o = sample.pose.position, sample.pose.orientation
    return (p.x, p.y, p.z), (o.x, o.y, o.z, o.w)


def controller_kvs(diag):
    """The controller entry of the newest /diagnostics (the reader's history holds older ones)."""
    s = drain(diag, 0.3)[-1]
    return kvs(next(x for x in s.status if x.name.endswith(": controller")))


def trigger(client, service):
    """Call a std_srvs/Trigger service of the node."""
    return client.call(service, structure_needs_at_least_one_member=0)


def servo_steps(cmds, limits=MAX_STEP):
    """The largest step of a command entry between consecutive commands, as a fraction of what
    the acceleration limit allows."""
    d = [c.data for c in cmds]
    return max((max(abs(a - b) / m for a, b, m in zip(u, v, limits)) for u, v in zip(d, d[1:])), default=0.0)


def test_twist_in_base_and_tip_frames_moves_the_tip_10_cm_and_stops_without_a_jump():
    """5 cm/s along +y for 2 s, at 100 Hz: 10 cm +- 1 cm, < 1 cm drift in x and z; the tip at
    rest (< 1 mm/s, < 0.01 rad/s) within timeout + deceleration (0.1 + 0.5 s) after the last
    twist, and no command step beyond the acceleration limit. Then the same in the tip frame."""
    with NodeAndLoopback() as r:
        cmds = r.peer.reader("/forward_velocity_controller/commands", M.Float64MultiArray, qos=SENSOR)
        twist = r.peer.writer("/ik_controller/delta_twist_cmds", M.TwistStamped)
        r.start()
        end = time.time() + 10
        while time.time() < end and not twist.get_matched_subscriptions():
            time.sleep(0.05)
        for frame in (BASE, TIP):
            drain(r.ee, 0.5)
            (p0, q0) = pose_of(drain(r.ee, 0.3)[-1])
            cmds.take(N=1000)
            t0 = time.time()
            k = 0
            while time.time() < t0 + 2.0:
                twist.write(twist_msg((0.0, 0.05, 0.0), frame=frame))
                k += 1
                time.sleep(max(0.0, t0 + k * 0.01 - time.time()))
            last = time.time()
            # At rest: two ee_pose samples 0.1 s apart (10 Hz) within 0.1 mm and 1 mrad.
            rest_at = None
            prev = None
            while time.time() < last + 3.0:
                for s in r.ee.take(N=100):
                    if prev is not None:
                        (a, qa), (b, qb) = pose_of(prev), pose_of(s)
                        angle = 2 * math.acos(min(1.0, abs(sum(x * y for x, y in zip(qa, qb)))))
                        if dist(a, b) / 0.1 < 1e-3 and angle / 0.1 < 0.01 and rest_at is None:
                            rest_at = time.time() - last
                    prev = s
                time.sleep(0.01)
            (p1, _) = pose_of(drain(r.ee, 0.3)[-1])
            move = [b - a for a, b in zip(p0, p1)]
            axis = (0.0, 1.0, 0.0) if frame == BASE else rotate(q0, (0.0, 1.0, 0.0))
            along = sum(m * a for m, a in zip(move, axis))
            across = math.sqrt(max(0.0, sum(m * m for m in move) - along * along))
            steps = servo_steps(cmds.take(N=1000))
            print(f"    twist in {frame}: moved {along * 100:.2f} cm along y, {across * 1000:.1f} mm across; "
                  f"at rest {rest_at:.2f} s after the last twist; largest command step {steps:.2f} of a*dt")
            assert abs(along - 0.10) < 0.01, (frame, move)
            assert across < 0.01, (frame, move)
            # ~/ee_pose comes at 10 Hz: allow one sample period and a little on top of 0.6 s.
            assert rest_at is not None and rest_at <= 0.6 + 0.15, (frame, rest_at)
            assert steps <= 1.0 + 1e-6, (frame, steps)
        got = [e.data for e in drain(r.events, 0.3)]
        assert sum(e.startswith("servo_started mode=twist") for e in got) == 2, got
        assert sum(e.startswith("servo_stopped") for e in got) == 2, got


def test_bad_servo_commands_are_refused_with_the_reason_and_the_path_goes_on():
    with NodeAndLoopback() as r:
        twist = r.peer.writer("/ik_controller/delta_twist_cmds", M.TwistStamped)
        jog = r.peer.writer("/ik_controller/delta_joint_cmds", M.JointJog)
        r.goal_from(r.start(), dy=0.05)
        bad = [
            (twist, twist_msg((float("nan"), 0.0, 0.0)), "twist.linear.x is NaN"),
            (twist, twist_msg((0.0, 0.0, float("inf"))), "twist.linear.z is inf"),
            (twist, twist_msg((0.01, 0.0, 0.0), frame="world"), 'frame_id "world" cannot be placed in the base link'),
            (jog, M.JointJog(joint_names=["j2s7s300_joint_9"], velocities=[0.1]), 'unknown joint "j2s7s300_joint_9"'),
            (jog, M.JointJog(joint_names=JOINTS[:2], velocities=[0.1]), "2 joint_names and 1 velocities"),
        ]
        for writer, msg, reason in bad:
            got = write_until(writer, msg, r.events, lambda s: s.data.startswith("servo_rejected"), 3)
            assert got is not None, f"no servo_rejected for {reason}"
            assert reason in got.data, (reason, got.data)
            print(f"    {got.data}")
        # Nothing queued was lost: the path finishes.
        assert take_until(r.events, lambda s: s.data.startswith("path_done"), 10) is not None, "the path was lost"


def test_joint_jog_of_joint_4_stops_at_its_safety_threshold_and_joint_1_goes_on():
    with NodeAndLoopback() as r:
        states = r.peer.reader("/joint_states", M.JointState, qos=SENSOR)
        jog = r.peer.writer("/ik_controller/delta_joint_cmds", M.JointJog)
        first = take_until(states, lambda s: True, 30)
        assert first is not None, "no /joint_states"
        q0 = list(first.position[:7])
        msg = M.JointJog(joint_names=[JOINTS[0], JOINTS[3]], velocities=[0.2, -0.3])
        # The events reader matched too: servo_started is published once, on the first jog, and
        # an events reader still unmatched then never sees it.
        end = time.time() + 10
        while time.time() < end and not (jog.get_matched_subscriptions() and r.events.get_matched_publications()):
            time.sleep(0.05)
        t0 = time.time()
        min_q4 = 10.0
        k = 0
        seen = []
        while time.time() < t0 + 3.0:
            jog.write(msg)
            for s in states.take(N=100):
                min_q4 = min(min_q4, s.position[3])
            seen.extend(e.data for e in r.events.take(N=100))
            k += 1
            time.sleep(max(0.0, t0 + k * 0.01 - time.time()))
        ctrl = controller_kvs(r.diag)
        q = drain(states, 0.5)[-1].position[:7]
        safety = 0.5236 + 0.05
        print(f"    jog: q4 {q[3]:.4f} (safety threshold {safety:.4f}, lowest {min_q4:.4f}); "
              f"q1 moved {q[0] - q0[0]:.3f} rad; drive {ctrl['drive']}")
        assert abs(q[3] - safety) < 5e-3, q[3]
        assert min_q4 > safety - 0.01, min_q4
        assert 0.5 < q[0] - q0[0] < 0.65, q[0] - q0[0]
        assert ctrl["drive"] == "joint_jog", ctrl
        # Joint 4 braked to its threshold within the acceleration limit: no pass.
        assert ctrl["braking_pass"] == "none", ctrl
        assert ctrl["braking_envelope_ticks"].isdigit(), ctrl
        assert ctrl["idle_null_space"].startswith("hold"), ctrl
        assert any(e.startswith("servo_started mode=joint_jog") for e in seen), seen
        # The other joints were held.
        assert all(abs(q[i] - q0[i]) < 0.02 for i in (1, 2, 4, 5, 6)), [q[i] - q0[i] for i in range(7)]
        assert take_until(r.events, lambda s: s.data.startswith("servo_stopped"), 3) is not None, \
            "no servo_stopped after the last jog"


def test_pause_resume_cancel_over_both_request_formats():
    with NodeAndLoopback() as r:
        cyclone, fast = ParamClient(r.d, cyclone=True), ParamClient(r.d, cyclone=False)
        start = r.start()
        p0 = xyz(start.pose.position)
        goal = r.goal_from(start, dy=0.10)
        reply = trigger(cyclone, "pause")
        assert reply.success and "pausing" in reply.message, (reply.success, reply.message)
        reply = trigger(fast, "pause")
        assert reply.success and reply.message == "already paused", (reply.success, reply.message)
        time.sleep(1.0)
        a = xyz(drain(r.ee, 0.3)[-1].pose.position)
        time.sleep(1.0)
        b = xyz(drain(r.ee, 0.3)[-1].pose.position)
        hold = controller_kvs(r.diag)["hold"]
        print(f"    paused at {dist(a, p0) * 100:.1f} cm; moved {dist(a, b) * 1000:.2f} mm in 1 s; hold: {hold}")
        assert dist(a, b) < 1e-3, dist(a, b)
        assert hold == "paused", hold
        assert dist(a, p0) < 0.09, "paused before the waypoint"
        reply = trigger(fast, "resume")
        assert reply.success and reply.message == "resumed", reply.message
        assert take_until(r.events, lambda s: s.data.startswith("path_done"), 10) is not None, "no path_done after resume"
        reply = trigger(cyclone, "resume")
        assert reply.success and reply.message == "not paused", reply.message
        # Cancel mid-path: dropped, held, no path_done.
        here = drain(r.ee, 0.3)[-1]
        r.goal_from(here, dy=-0.10)
        reply = trigger(cyclone, "cancel")
        assert reply.success and "cancelled" in reply.message, reply.message
        got = take_until(r.events, lambda s: s.data.startswith("cancelled"), 3)
        assert got is not None and got.data == "cancelled dropped=1", got and got.data
        time.sleep(1.0)
        late = [e.data for e in drain(r.events, 1.0)]
        assert not any(e.startswith("path_done") for e in late), late
        a = xyz(drain(r.ee, 0.3)[-1].pose.position)
        time.sleep(0.5)
        b = xyz(drain(r.ee, 0.3)[-1].pose.position)
        assert dist(a, b) < 1e-3, dist(a, b)
        assert goal is not None


def test_a_waypoint_beyond_the_elbow_limit_is_blocked_by_the_elbow_task():
    """25 cm straight down from Home the elbow meets its safety threshold: no waypoint_reached,
    and goal_blocked names joint_limits/j2s7s300_joint_4 once the tip has stopped approaching for
    goal_stall_s: within 1.8 s (tests/goal_outcomes.rs) + goal_stall_s of the reference's arrival
    (0.25/0.05 + 0.5 s), + 1 s for the wire; /diagnostics says what holds the arm."""
    with NodeAndLoopback() as r:
        r.goal_from(r.start(), dz=-0.25)
        t0 = time.time()
        got = []
        blocked = None
        while time.time() < t0 + 12 and blocked is None:
            for e in r.events.take(N=100):
                got.append(e.data)
                if e.data.startswith("goal_blocked"):
                    blocked = (time.time() - t0, e.data)
            time.sleep(0.02)
        assert blocked is not None, got
        _, f = setik_common.parse_event(blocked[1])
        print(f"    {blocked[1]} after {blocked[0]:.1f} s")
        assert f["task"] == "joint_limits/j2s7s300_joint_4", blocked
        assert blocked[0] <= 5.5 + 1.8 + 1.0 + 1.0, blocked
        assert not any(e.startswith("waypoint_reached") for e in got), got
        hold = controller_kvs(r.diag)["hold"]
        assert hold == "blocked by joint_limits/j2s7s300_joint_4", hold


# --- the action ~/follow_cartesian_trajectory, in rmw_cyclonedds' request format ------------

SEND_GOAL, GET_RESULT, CANCEL_GOAL = M.ACTION_SERVICES
# The node's defaults: status (and feedback) rate, goal_position_tolerance.
STATUS_RATE_HZ = 10.0
GOAL_POSITION_TOLERANCE = 0.002
# rcl_action's status topic: reliable, transient local (the writer keeps the last 1); this
# reader keeps more, so that no state between two takes is lost.
STATUS_QOS = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(100),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)


def ros_duration(t):
    sec = int(math.floor(t))
    return M.Duration(sec=sec, nanosec=int(round((t - sec) * 1e9)))


def cartesian_goal(points, frame_id=BASE):
    """A FollowCartesianTrajectory goal through `points`, (time_from_start [s], Pose) each; the
    tolerances zero (the node's defaults), starting now."""
    return M.FollowCartesianTrajectoryGoal(trajectory=M.CartesianTrajectory(
        header=M.Header(frame_id=frame_id),
        points=[M.CartesianTrajectoryPoint(time_from_start=ros_duration(t), pose=copy.deepcopy(p)) for t, p in points]))


def new_goal_id():
    return M.UUID(uuid=list(os.urandom(16)))


def uuid_bytes(u):
    return bytes(u.uuid)


class ActionPeer:
    """The action from this peer: its services in the Cyclone format (a ParamClient: each reply
    must echo the request's 16-byte header), and readers of its feedback and status topics,
    with ~/ee_pose, collected as (receipt time, sample) by `poll()`."""

    def __init__(self, r):
        self.c = ParamClient(r.d, cyclone=True)
        self.c.connect(SEND_GOAL, GET_RESULT, CANCEL_GOAL)
        prefix = f"/ik_controller/{M.ACTION}/_action/"
        self.feedback_r = r.peer.reader(prefix + "feedback", M.FollowCartesianTrajectoryFeedbackMessage)
        self.status_r = r.peer.reader(prefix + "status", M.GoalStatusArray, STATUS_QOS)
        self.ee = r.ee
        end = time.time() + 15
        while time.time() < end and not (self.feedback_r.get_matched_publications()
                                         and self.status_r.get_matched_publications()):
            time.sleep(0.05)
        assert self.feedback_r.get_matched_publications(), f"no writer on rt{prefix}feedback"
        assert self.status_r.get_matched_publications(), f"no writer on rt{prefix}status"
        time.sleep(0.3)
        self.feedback, self.status, self.tips = [], [], []
        self.poll()

    def poll(self):
        now = time.time()
        self.feedback.extend((now, m) for m in self.feedback_r.take(N=100))
        self.status.extend((now, m) for m in self.status_r.take(N=100))
        self.tips.extend((now, xyz(m.pose.position)) for m in self.ee.take(N=100))

    def send_goal(self, goal_id, goal):
        """Send a goal once (a repeated goal id is refused); the reply, which must echo the
        header. (time sent, time answered, reply)."""
        t0 = time.time()
        seq = self.c.send(SEND_GOAL, goal_id=goal_id, goal=goal)
        reply = self.c.wait_reply(SEND_GOAL, seq, 15)
        assert reply is not None, "no send_goal reply in 15 s"
        assert (reply.client_guid, reply.sequence_number) == (self.c.guid, seq), \
            f"send_goal reply header {reply.client_guid:x}/{reply.sequence_number}, sent {self.c.guid:x}/{seq}"
        return t0, time.time(), reply

    def result_request(self, goal_id):
        return self.c.send(GET_RESULT, goal_id=goal_id)

    def result(self, seq, timeout):
        """Poll the topics until get_result request `seq` is answered: (time, reply)."""
        end = time.time() + timeout
        while time.time() < end:
            self.poll()
            reply = self.c.poll(GET_RESULT, seq)
            if reply is not None:
                assert (reply.client_guid, reply.sequence_number) == (self.c.guid, seq), reply
                return time.time(), reply
            time.sleep(0.01)
        raise AssertionError(f"get_result {seq}: no reply in {timeout} s")

    def feedback_of(self, goal_id):
        return [(t, m.feedback) for t, m in self.feedback if bytes(m.goal_id.uuid) == uuid_bytes(goal_id)]

    def states_of(self, goal_id):
        """The goal's states as the status topic showed them, repeats collapsed."""
        out = []
        for _, a in self.status:
            for st in a.status_list:
                if uuid_bytes(st.goal_info.goal_id) == uuid_bytes(goal_id) and (not out or out[-1] != st.status):
                    out.append(st.status)
        return out


def test_action_in_the_cyclone_request_format():
    """~/follow_cartesian_trajectory from an rmw_cyclonedds client (the 16-byte header before
    every request, echoed before every reply). A goal 2 cm along y over 2 s (one cubic: at most
    1.5 cm/s and 3 cm/s², within the node's 5 cm/s and 0.1 m/s²) is accepted; a get_result sent at
    once is answered when it has succeeded (after the last point's time, the tip within the goal
    tolerance), status SUCCEEDED, code 0; feedback for its id came at the status rate, desired and
    actual poses from the start to the point; the status topic showed it EXECUTING then
    SUCCEEDED. A goal with a zero quaternion at points[0] is accepted and aborted at once: its
    result ABORTED, INVALID_GOAL, naming the point and the field."""
    with NodeAndLoopback() as r:
        start = r.start()
        a = ActionPeer(r)
        p0 = xyz(start.pose.position)
        target = copy.deepcopy(start.pose)
        target.position.y += 0.02
        gid = new_goal_id()
        sent, accepted, reply = a.send_goal(gid, cartesian_goal([(2.0, target)]))
        assert reply.accepted is True, reply
        assert reply.stamp.sec > 0, f"the acceptance stamp {reply.stamp}"
        rseq = a.result_request(gid)
        t_result, res = a.result(rseq, 20)
        took = t_result - accepted
        fb = a.feedback_of(gid)
        states = a.states_of(gid)
        assert (res.status, res.result.error_code) == (M.STATUS_SUCCEEDED, 0), \
            (res.status, res.result.error_code, res.result.error_string)
        # Answered when the goal ended, not before: after the last point's time, the tip there.
        # (Both times are receipts here: allow the wire's jitter between the two replies.)
        assert took > 2.0 - 0.05, f"get_result answered {took:.3f} s after acceptance, before the point's 2 s"
        goal = xyz(target.position)
        before = [p for t, p in a.tips if t <= t_result]
        assert before, "no ~/ee_pose during the goal"
        tip_at_result = dist(before[-1], goal)
        assert tip_at_result < GOAL_POSITION_TOLERANCE + 0.001, \
            f"the result came with the tip {tip_at_result * 1000:.2f} mm from the point"
        # (1.2 s into the cubic the reference is 7 mm short of the point.)
        early = [dist(p, goal) for t, p in a.tips if accepted + 0.5 <= t <= accepted + 1.2]
        assert early and min(early) > 0.004, "the tip was at the point a second into a 2 s goal"
        # Feedback at the status rate, for this goal, desired and actual from start to point.
        assert fb, f"no feedback for the goal ({len(a.feedback)} feedback messages in all)"
        want = max(5, int(0.5 * STATUS_RATE_HZ * took))
        assert len(fb) >= want, f"{len(fb)} feedbacks in {took:.2f} s (want >= {want}: half the status rate)"
        first, last = fb[0][1], fb[-1][1]
        assert first.header.frame_id == BASE and first.controlled_frame == TIP, \
            (first.header.frame_id, first.controlled_frame)
        assert dist(xyz(first.desired.pose.position), p0) < 0.005, ("first desired", xyz(first.desired.pose.position))
        assert dist(xyz(first.actual.pose.position), p0) < 0.005, ("first actual", xyz(first.actual.pose.position))
        assert dist(xyz(last.desired.pose.position), goal) < 0.001, ("last desired", xyz(last.desired.pose.position))
        assert dist(xyz(last.actual.pose.position), goal) < 0.005, ("last actual", xyz(last.actual.pose.position))
        q = last.actual.pose.orientation
        assert abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0) < 1e-6, q
        e = last.error.pose.position
        want_e = [u - v for u, v in zip(xyz(last.desired.pose.position), xyz(last.actual.pose.position))]
        assert dist(xyz(e), want_e) < 1e-9, ("error = desired - actual", xyz(e))
        rtt = (fb[0][0] - accepted) * 1000.0
        # The status topic: EXECUTING, then SUCCEEDED (ACCEPTED may come first, for a moment).
        assert states and states[-1] == M.STATUS_SUCCEEDED and M.STATUS_EXECUTING in states, states
        assert [s for s in states if s != M.STATUS_ACCEPTED] == [M.STATUS_EXECUTING, M.STATUS_SUCCEEDED], states
        # A refused goal: accepted, then aborted at once, the reason in its result.
        bad_pose = copy.deepcopy(target)
        bad_pose.orientation = M.Quaternion(0.0, 0.0, 0.0, 0.0)
        bad = new_goal_id()
        _, bad_accepted, reply = a.send_goal(bad, cartesian_goal([(2.0, bad_pose)]))
        assert reply.accepted is True, "a refused goal is accepted, then aborted with its result"
        t_bad, bad_res = a.result(a.result_request(bad), 10)
        assert (bad_res.status, bad_res.result.error_code) == (M.STATUS_ABORTED, -1), \
            (bad_res.status, bad_res.result.error_code, bad_res.result.error_string)
        why = bad_res.result.error_string
        assert "points[0]" in why and "zero quaternion" in why, why
        deadline = time.time() + 3
        while time.time() < deadline and a.states_of(bad)[-1:] != [M.STATUS_ABORTED]:
            a.poll()
            time.sleep(0.01)
        assert a.states_of(bad)[-1:] == [M.STATUS_ABORTED], a.states_of(bad)
        # The first goal's result is kept: asked again, the same.
        _, again = a.result(a.result_request(gid), 10)
        assert (again.status, again.result.error_code) == (M.STATUS_SUCCEEDED, 0), again
        print(f"    action (cyclone header): send_goal answered in {(accepted - sent) * 1000:.0f} ms, headers echoed; "
              f"{len(fb)} feedbacks (first {rtt:.0f} ms after acceptance); states {states}; get_result answered "
              f"{took:.3f} s after acceptance, the tip {tip_at_result * 1000:.2f} mm from the point; refused goal: "
              f"status {bad_res.status} code {bad_res.result.error_code} in {(t_bad - bad_accepted) * 1000:.0f} ms: "
              f"{why!r}")


def test_action_cancel_in_the_cyclone_request_format():
    """A goal 4 cm along y over 8 s, canceled 1.5 s in with cancel_goal in the Cyclone format
    (its goal id, a zero stamp): the reply echoes the header, return_code 0 (ERROR_NONE), the
    goal in goals_canceling; its result CANCELED; the status topic showed EXECUTING, CANCELING,
    CANCELED; the tip stops short of the point."""
    with NodeAndLoopback() as r:
        start = r.start()
        a = ActionPeer(r)
        p0 = xyz(start.pose.position)
        target = copy.deepcopy(start.pose)
        target.position.y += 0.04
        gid = new_goal_id()
        _, accepted, reply = a.send_goal(gid, cartesian_goal([(8.0, target)]))
        assert reply.accepted is True, reply
        rseq = a.result_request(gid)
        end = time.time() + 1.5
        while time.time() < end:
            a.poll()
            assert a.c.poll(GET_RESULT, rseq) is None, "a result before the cancel"
            time.sleep(0.01)
        assert M.STATUS_EXECUTING in a.states_of(gid), a.states_of(gid)
        t_cancel = time.time()
        seq = a.c.send(CANCEL_GOAL, goal_info=M.GoalInfo(goal_id=gid, stamp=M.Time()))
        cr = a.c.wait_reply(CANCEL_GOAL, seq, 10)
        assert cr is not None, "no cancel_goal reply in 10 s"
        t_reply = time.time()
        assert (cr.client_guid, cr.sequence_number) == (a.c.guid, seq), \
            f"cancel_goal reply header {cr.client_guid:x}/{cr.sequence_number}, sent {a.c.guid:x}/{seq}"
        ids = [uuid_bytes(g.goal_id) for g in cr.goals_canceling]
        assert cr.return_code == 0 and ids == [uuid_bytes(gid)], (cr.return_code, [i.hex() for i in ids])
        assert cr.goals_canceling[0].stamp.sec > 0, cr.goals_canceling[0].stamp
        # The get_result sent at the start is answered now, and one sent after is the same.
        t_result, res = a.result(rseq, 10)
        assert (res.status, res.result.error_code) == (M.STATUS_CANCELED, 0), \
            (res.status, res.result.error_code, res.result.error_string)
        _, again = a.result(a.result_request(gid), 10)
        assert again.status == M.STATUS_CANCELED, again
        deadline = time.time() + 3
        while time.time() < deadline and a.states_of(gid)[-1:] != [M.STATUS_CANCELED]:
            a.poll()
            time.sleep(0.01)
        states = a.states_of(gid)
        assert [s for s in states if s != M.STATUS_ACCEPTED] in (
            [M.STATUS_EXECUTING, M.STATUS_CANCELING, M.STATUS_CANCELED],
            [M.STATUS_EXECUTING, M.STATUS_CANCELED]), states
        time.sleep(1.5)
        a.poll()
        tip = a.tips[-1][1]
        # 1.5 s into 8 s the cubic has gone ~4 % of the way; it decelerates within the limits.
        assert dist(tip, p0) < 0.02 and dist(tip, xyz(target.position)) > 0.02, \
            f"the tip went on: {dist(tip, p0) * 1000:.1f} mm from the start"
        print(f"    action cancel (cyclone header): cancel_goal answered in {(t_reply - t_cancel) * 1000:.0f} ms, "
              f"return_code {cr.return_code}, {len(ids)} canceling; get_result CANCELED "
              f"{(t_result - t_cancel) * 1000:.0f} ms after the cancel; states {states}; tip stopped "
              f"{dist(tip, p0) * 1000:.1f} mm from the start")


if __name__ == "__main__":
    sys.exit(run_tests(globals()))
