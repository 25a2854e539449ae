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
from harness import FINGERS, HOME, JOINTS, ROOT, Domains, Setik, run_tests  # noqa: E402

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
    """A parameter client of one RMW's request format: `cyclone=False` sends the bare request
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

    def call(self, service, timeout=15, **fields):
        Req, w, r = self._endpoints(service)
        r.take(N=100)  # nothing stale
        end = time.time() + timeout
        while time.time() < end:
            self.seq += 1
            head = dict(client_guid=self.guid, sequence_number=self.seq) if self.cyclone else {}
            w.write(Req(**head, **fields))
            resend = time.time() + 2.0
            while time.time() < min(end, resend):
                for reply in r.take(N=10):
                    if self.cyclone:
                        assert reply.client_guid == self.guid and reply.sequence_number <= self.seq, \
                            f"reply header {reply.client_guid:x}/{reply.sequence_number} does not echo a request's"
                        if reply.sequence_number != self.seq:
                            continue
                    return reply
                time.sleep(0.01)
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
        assert wall < 2.0, f"3 s of sim time at 4x should take < 2 s of wall time, took {wall:.2f} s"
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
        node = Setik(d, "run", env={"SETIK_INJECT_FAULT": f"panic_{where}:2.5"})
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
            # Held at HOME, the twins move the arm: commands were non-zero before the panic.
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
    node = Setik(d, "run", "--ros-args", "-p", "output:=joint_trajectory")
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
        f.write(text + "\nnode:\n  output: joint_trajectory\n")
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
        f.write(text.replace("twin_gain: 0.5", "twin_gain: 4.0") + "\nnode:\n  switch_blend_s: 0.0\n")
    broken = os.path.join("/tmp", f"setik_broken_{d}.yaml")
    with open(broken, "w") as f:
        f.write(text.replace("role: equality", "role: mandatory"))
    loop = Setik(d, "loopback")
    node = Setik(d, "run", default)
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


if __name__ == "__main__":
    sys.exit(run_tests(globals()))
