#!/usr/bin/env python3
"""Tests of `setik run`, `setik loopback` and the project's own rclpy scripts against a real ROS 2
client: rclpy Jazzy on rmw_fastrtps_cpp (Fast DDS, the default RMW), from the ROS 2 pip wheels.
What a user does with the `ros2` CLI is done here with rclpy's own graph, parameter-client and
subscription APIs (the wheels have no ros2cli).

Run with the venv's python inside ../shared/netns-run (tests/run.sh does both). Exit status 0
when every test passes; the last line is "N passed, M failed".
"""

import copy
import importlib.util
import os
import re
import signal
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from harness import BIN, HOME, JOINTS, ROOT, Domains, Setik, rotate, run_tests  # noqa: E402

sys.path.insert(0, os.path.join(ROOT, "launch_scripts"))
import setik_rclpy  # noqa: E402

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from control_msgs.msg import JointJog  # noqa: E402 - built by tests/interfaces/build.sh
from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402
from rcl_interfaces.msg import Log, ParameterEvent, ParameterType  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402 - built by tests/interfaces/build.sh
from geometry_msgs.msg import TransformStamped  # noqa: E402

PYTHON = sys.executable
SCRIPTS = os.path.join(ROOT, "launch_scripts")
DOMAINS = Domains(70)
# /rosout as rcl publishes it: reliable, transient-local, keep-last 1000.
ROSOUT = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def setik(domain, *args, env=None):
    return Setik(domain, *args, env=env, tag="rclpy")


class Client:
    """One rclpy context and node on `domain`, spun on its own thread (a peer that plays a robot
    must not depend on a busy executor's timers)."""

    def __init__(self, domain, name="setik_rclpy_peer"):
        self.context = rclpy.Context()
        # Signal handlers are the scripts' business (tested there), not the peer's.
        rclpy.init(context=self.context, domain_id=domain,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # noqa: BLE001 - the context was shut down under the executor
            pass

    def collect(self, msg_type, topic, qos=10):
        """A list that fills with every message received on `topic`."""
        got = []
        self.node.create_subscription(msg_type, topic, got.append, qos)
        return got

    def close(self):
        self.context.try_shutdown()
        self.thread.join(timeout=5)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def wait(pred, timeout, what):
    end = time.time() + timeout
    while time.time() < end:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def future_result(future, timeout, what):
    wait(future.done, timeout, what)
    return future.result()


class Robot:
    """Plays a joint_states publisher (as a driver does) at 100 Hz from its own thread."""

    def __init__(self, client, q=HOME):
        self.pub = client.node.create_publisher(JointState, "/joint_states", qos_profile_sensor_data)
        self.q = list(q)
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while self.running:
            m = JointState()
            m.name = JOINTS
            m.position = self.q
            m.velocity = [0.0] * len(JOINTS)
            try:
                self.pub.publish(m)
            except Exception:  # noqa: BLE001 - the context went away: stop
                return
            time.sleep(0.01)

    def stop(self):
        self.running = False
        self.thread.join(timeout=2)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


# --- the graph: what `ros2 node list`, `ros2 topic list -t`, `ros2 service list -t` show -------

def test_node_topics_and_services_in_the_rclpy_graph():
    d = DOMAINS.next()
    node = setik(d, "run")
    try:
        with Client(d) as c:
            wait(lambda: ("ik_controller", "/") in c.node.get_node_names_and_namespaces(), 20,
                 "ik_controller in get_node_names_and_namespaces")
            want_topics = {
                "/joint_states": "sensor_msgs/msg/JointState",
                "/ik_controller/waypoint": "geometry_msgs/msg/PoseStamped",
                "/ik_controller/path": "geometry_msgs/msg/PoseArray",
                "/ik_controller/delta_twist_cmds": "geometry_msgs/msg/TwistStamped",
                "/ik_controller/delta_joint_cmds": "control_msgs/msg/JointJog",
                "/ik_controller/pose_target_cmds": "geometry_msgs/msg/PoseStamped",
                "/ik_controller/ee_pose": "geometry_msgs/msg/PoseStamped",
                "/ik_controller/events": "std_msgs/msg/String",
                "/forward_velocity_controller/commands": "std_msgs/msg/Float64MultiArray",
                "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
                "/rosout": "rcl_interfaces/msg/Log",
                "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
            }

            def topics_seen():
                have = dict(c.node.get_topic_names_and_types())
                return all(t in have and ty in have[t] for t, ty in want_topics.items()) and have

            have = wait(topics_seen, 20, f"topics {sorted(want_topics)}")
            want_services = {f"/ik_controller/{s}": f"rcl_interfaces/srv/{t}" for s, t in (
                ("get_parameters", "GetParameters"), ("set_parameters", "SetParameters"),
                ("set_parameters_atomically", "SetParametersAtomically"),
                ("list_parameters", "ListParameters"), ("describe_parameters", "DescribeParameters"),
                ("get_parameter_types", "GetParameterTypes"))}
            want_services.update({f"/ik_controller/{s}": "std_srvs/srv/Trigger" for s in ("pause", "resume", "cancel")})

            def services_seen():
                have = dict(c.node.get_service_names_and_types())
                return all(s in have and ty in have[s] for s, ty in want_services.items()) and have

            wait(services_seen, 20, f"services {sorted(want_services)}")
            # Per node, as `ros2 node info` reads them (from ros_discovery_info).
            pubs = dict(c.node.get_publisher_names_and_types_by_node("ik_controller", "/"))
            subs = dict(c.node.get_subscriber_names_and_types_by_node("ik_controller", "/"))
            assert "/forward_velocity_controller/commands" in pubs and "/ik_controller/ee_pose" in pubs, pubs
            assert "/joint_states" in subs and "/ik_controller/path" in subs, subs
            assert "/ik_controller/delta_twist_cmds" in subs and "/ik_controller/delta_joint_cmds" in subs, subs
            print(f"    graph: {len(have)} topics, ik_controller publishes {len(pubs)} and subscribes {len(subs)}")
    finally:
        assert node.stop() == 0


# --- a driver in rclpy: states in, commands out -------------------------------------------------

def test_rclpy_driver_receives_commands_and_diagnostics():
    d = DOMAINS.next()
    node = setik(d, "run")
    try:
        with Client(d) as c:
            cmds = c.collect(Float64MultiArray, "/forward_velocity_controller/commands")
            diag = c.collect(DiagnosticArray, "/diagnostics")
            ee = c.collect(PoseStamped, "/ik_controller/ee_pose")
            with Robot(c) as robot:
                wait(lambda: any(s.status and s.status[0].message == "running" for s in diag), 20,
                     "/diagnostics status running")
                wait(lambda: len(cmds) > 20, 10, "commands")
                assert all(len(m.data) == 7 for m in cmds[-20:]), [len(m.data) for m in cmds[-20:]]
                # The arm is held at HOME here with no goal: idle, so the twins rest
                # (idle_null_space: hold) and the commands are finite, within the Jaco²'s limits
                # (36°/s and 48°/s), and zero: an idle arm holds still.
                limits = [0.628] * 4 + [0.838] * 3
                assert all(abs(v) <= lim + 1e-9 for m in cmds[-20:] for v, lim in zip(m.data, limits)), cmds[-1].data
                assert all(abs(v) < 1e-9 for m in cmds[-20:] for v in m.data), ("idle at HOME: still", cmds[-1].data)
                wait(lambda: ee, 5, "ee_pose")
                assert ee[-1].header.frame_id == "j2s7s300_link_base", ee[-1].header.frame_id
                # The watchdog: states stop, the node says so and commands zero.
                robot.stop()
                wait(lambda: any(s.status and s.status[0].message.startswith("joint states stale") for s in diag[-5:]), 5,
                     "/diagnostics stale after the states stop")
                n = len(cmds)
                wait(lambda: len(cmds) > n + 5, 5, "commands after the states stopped")
                assert all(v == 0.0 for m in cmds[-5:] for v in m.data), cmds[-1].data
    finally:
        assert node.stop() == 0


# --- parameters: what `ros2 param list/get/set/describe` do ------------------------------------

def test_parameters_through_async_parameter_client():
    d = DOMAINS.next()
    default = os.path.join(ROOT, "config", "jaco2_default.yaml")
    # Another hierarchy for the same arm: the joint optimization twin pulls harder.
    text = open(default).read().replace("../urdf/", os.path.join(ROOT, "urdf") + "/")
    assert "twin_gain: 0.5" in text
    other = os.path.join("/tmp", f"setik_rclpy_other_{d}.yaml")
    with open(other, "w") as f:
        f.write(text.replace("twin_gain: 0.5", "twin_gain: 1.0"))
    # A run-time switch reads only beside the start configuration (or in its
    # node.hierarchy_dirs): start from a copy of the default in the same directory.
    default = os.path.join("/tmp", f"setik_rclpy_start_{d}.yaml")
    with open(default, "w") as f:
        f.write(text)
    node = setik(d, "run", default, "--ros-args", "--log-level", "info")
    try:
        with Client(d) as c:
            rosout = c.collect(Log, "/rosout", ROSOUT)
            events = c.collect(String, "/ik_controller/events")
            with Robot(c):
                p = AsyncParameterClient(c.node, "ik_controller")
                assert p.wait_for_services(timeout_sec=20), "the parameter services are not there"
                names = future_result(p.list_parameters(), 10, "list_parameters").result.names
                for n in ("rate_hz", "damping", "hierarchy", "tasks.ee_pose.gain", "velocity_limits.j2s7s300_joint_1"):
                    assert n in names, (n, names)
                pre = future_result(p.list_parameters(prefixes=["tasks.ee_pose"], depth=0), 10, "list prefix").result
                assert pre.names and all(n.startswith("tasks.ee_pose.") for n in pre.names), pre.names

                rate, gain = future_result(p.get_parameters(["rate_hz", "tasks.ee_pose.gain"]), 10, "get").values
                assert rate.type == ParameterType.PARAMETER_DOUBLE and rate.double_value == 100.0, rate
                assert list(gain.double_array_value) == [2.0, 2.0, 2.0, 1.5, 1.5, 1.5], gain
                (desc,) = future_result(p.describe_parameters(["rate_hz"]), 10, "describe").descriptors
                assert desc.description and not desc.read_only, desc
                assert [(r.from_value, r.to_value) for r in desc.floating_point_range] == [(1.0, 10000.0)], desc
                (sim,) = future_result(p.describe_parameters(["use_sim_time"]), 10, "describe").descriptors
                assert sim.read_only, sim

                # Set and read back; integers are accepted for doubles, as `ros2 param set` sends 200.
                (r,) = future_result(p.set_parameters([Parameter("damping", value=0.03)]), 10, "set").results
                assert r.successful, r.reason
                (r,) = future_result(p.set_parameters([Parameter("rate_hz", value=200)]), 10, "set int").results
                assert r.successful, r.reason
                got = future_result(p.get_parameters(["damping", "rate_hz"]), 10, "get").values
                assert [v.double_value for v in got] == [0.03, 200.0], got
                # Refusals name the parameter, its value and what is allowed; nothing changes.
                (r,) = future_result(p.set_parameters([Parameter("rate_hz", value="fast")]), 10, "refuse").results
                assert not r.successful and "rate_hz" in r.reason and "double" in r.reason, r.reason
                (r,) = future_result(p.set_parameters([Parameter("damping", value=-1.0)]), 10, "refuse").results
                assert not r.successful and "damping" in r.reason and "-1" in r.reason, r.reason
                (r,) = future_result(p.set_parameters([Parameter("use_sim_time", value=True)]), 10, "ro").results
                assert not r.successful and "read-only" in r.reason, r.reason
                assert future_result(p.get_parameters(["damping"]), 10, "get").values[0].double_value == 0.03
                # Atomically: the gain alone is refused at 100 Hz (gain × period ≥ 1), with the rate it is not.
                (r,) = future_result(p.set_parameters([Parameter("rate_hz", value=100.0)]), 10, "set").results
                assert r.successful, r.reason
                (r,) = future_result(p.set_parameters([Parameter("tasks.ee_pose.gain", value=300.0)]), 10, "gain").results
                assert not r.successful and "rate_hz = 100" in r.reason, r.reason
                r = future_result(p.set_parameters_atomically(
                    [Parameter("rate_hz", value=400.0), Parameter("tasks.ee_pose.gain", value=300.0)]), 10, "atomic").result
                assert r.successful, r.reason
                r = future_result(p.set_parameters_atomically(
                    [Parameter("rate_hz", value=100.0),
                     Parameter("tasks.ee_pose.gain", value=[2.0, 2.0, 2.0, 1.5, 1.5, 1.5])]), 10, "atomic").result
                assert r.successful, r.reason
                # A hierarchy switch to another file of the same chain.
                (r,) = future_result(p.set_parameters([Parameter("hierarchy", value=other)]), 20, "switch").results
                assert r.successful, r.reason
                wait(lambda: any(e.data == "hierarchy_switched" for e in events), 10, "hierarchy_switched on ~/events")
                got = future_result(p.get_parameters(["hierarchy", "tasks.joint_limits.twin_gain"]), 10, "get").values
                assert got[0].string_value == other and got[1].double_value == 1.0, got
                # No file-read oracle: a file outside the allowed directories is refused before
                # it is opened, and nothing of it is in the answer.
                for secret in ("/etc/passwd", "/proc/self/environ", os.path.join(os.path.dirname(other), "..", "etc", "passwd")):
                    (r,) = future_result(p.set_parameters([Parameter("hierarchy", value=secret)]), 10, "oracle").results
                    assert not r.successful and "outside the directories" in r.reason, r.reason
                    assert "root:x" not in r.reason and "PATH=" not in r.reason, r.reason
                # /rosout: the accepted and the refused changes, from the node.
                wait(lambda: any(m.level == Log.INFO and "parameters set: damping" in m.msg for m in rosout), 5,
                     "the info record of the damping change on /rosout")
                warns = [m for m in rosout if m.level == Log.WARN and "refused" in m.msg and "rate_hz" in m.msg]
                assert warns and all(m.name == "ik_controller" for m in warns), [(m.level, m.msg) for m in rosout]
    finally:
        assert node.stop() == 0


def test_a_read_only_node_refuses_sets_from_rclpy():
    """node.parameters: read_only with node.writable_parameters: [max_linear_speed]: from
    rclpy's AsyncParameterClient every other parameter describes as read-only and its set is
    refused with the standard reason, hierarchy switches included; the listed one is set."""
    d = DOMAINS.next()
    text = open(os.path.join(ROOT, "config", "jaco2_default.yaml")).read().replace(
        "../urdf/", os.path.join(ROOT, "urdf") + "/")
    assert "\nnode:\n" in text
    text = text.replace("\nnode:\n", "\nnode:\n  parameters: read_only\n  writable_parameters: [max_linear_speed]\n", 1)
    locked = os.path.join("/tmp", f"setik_rclpy_locked_{d}.yaml")
    with open(locked, "w") as f:
        f.write(text)
    node = setik(d, "run", locked)
    try:
        with Client(d) as c:
            p = AsyncParameterClient(c.node, "ik_controller")
            assert p.wait_for_services(timeout_sec=20), "the parameter services are not there"
            descs = future_result(p.describe_parameters(["damping", "hierarchy", "max_linear_speed"]), 10,
                                  "describe").descriptors
            assert [x.read_only for x in descs] == [True, True, False], [(x.name, x.read_only) for x in descs]
            refused = []
            for name, value in (("damping", 0.03), ("hierarchy", locked), ("tasks.ee_pose.gain", 2.0)):
                (r,) = future_result(p.set_parameters([Parameter(name, value=value)]), 10, f"set {name}").results
                assert not r.successful and "cannot be set because it is read-only" in r.reason, (name, r.reason)
                refused.append(name)
            (r,) = future_result(p.set_parameters([Parameter("max_linear_speed", value=0.03)]), 10, "set").results
            assert r.successful, r.reason
            (v,) = future_result(p.get_parameters(["max_linear_speed"]), 10, "get").values
            assert v.double_value == 0.03, v
            print(f"    read_only: {', '.join(refused)} refused ('{r.reason or 'ok'}' for the writable one); "
                  f"max_linear_speed set to {v.double_value}")
    finally:
        assert node.stop() == 0


def rss_kb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def test_a_path_past_max_path_poses_is_refused_with_its_size_and_the_memory_is_bounded():
    """A ~/path of 10^6 poses (a 56 MB message) from rclpy: refused while it is decoded, on
    ~/events with the field, its size and the limit (node.max_path_poses = 10 000); the queue
    is unchanged (a waypoint then is reached). SETIK_MEMORY_PROBE=1 (70 s more) also measures
    the memory: RustDDS assembles the whole sample before setik sees it and keeps the last 64
    samples of a topic in its topic cache, taken or not, so the node's RSS 35 s later (after a
    trim) holds the sample and must be within two message sizes of the level before; then 70
    small paths push it out of the cache, and after the next trim the RSS must be within 2 MB of
    its level before (docs/ros-interface.md, "Bounded inputs")."""
    from geometry_msgs.msg import PoseArray
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run")
    try:
        with Client(d) as c:
            events = c.collect(String, "/ik_controller/events")
            ee = c.collect(PoseStamped, "/ik_controller/ee_pose")
            wait(lambda: ee, 30, "ee_pose")
            path = c.node.create_publisher(PoseArray, "/ik_controller/path", 10)
            wait_matched(path, "the node's ~/path subscription")
            time.sleep(2.0)
            before = rss_kb(node.proc.pid)
            m = PoseArray()
            m.header.frame_id = BASE
            m.poses = [copy.deepcopy(ee[-1].pose)] * 1_000_000
            size_mb = 56.0
            t0 = time.time()
            path.publish(m)
            del m
            peak = before
            refusal = None
            while time.time() < t0 + 30 and refusal is None:
                peak = max(peak, rss_kb(node.proc.pid))
                refusal = next((e.data for e in events if "poses has" in e.data), None)
                time.sleep(0.02)
            assert refusal, [e.data for e in events]
            assert "poses has 1000000 entries; at most 10000 (node.max_path_poses)" in refusal, refusal
            # The queue is unchanged: a waypoint still goes.
            wp = c.node.create_publisher(PoseStamped, "/ik_controller/waypoint", 10)
            wait_matched(wp, "the node's ~/waypoint subscription")
            goal = PoseStamped()
            goal.header.frame_id = BASE
            goal.pose = copy.deepcopy(ee[-1].pose)
            goal.pose.position.y += 0.01
            wp.publish(goal)
            wait(lambda: any(e.data.startswith("path_done") for e in events), 20, "path_done after the refusal")
            line = (f"    10^6-pose path refused in {refusal.split('reason=')[-1].split(';')[0][-70:]!r}; RSS "
                    f"{before / 1024:.1f} MB before, peak {peak / 1024:.1f} MB")
            held = before
            if os.environ.get("SETIK_MEMORY_PROBE"):
                while time.time() < t0 + 35:
                    peak = max(peak, rss_kb(node.proc.pid))
                    time.sleep(0.5)
                held = rss_kb(node.proc.pid)
                line += f" (peak {peak / 1024:.1f} MB), {held / 1024:.1f} MB 35 s later"
                small = PoseArray()
                small.header.frame_id = BASE
                small.poses = [copy.deepcopy(ee[-1].pose)]
                for _ in range(70):
                    path.publish(small)
                    time.sleep(0.05)
                time.sleep(32)
                after = rss_kb(node.proc.pid)
                line += f", {after / 1024:.1f} MB after 70 small paths and a trim"
                # Out of the topic cache and trimmed, the sample leaves nothing behind.
                assert after < before + 2048, line
            print(line)
            assert held < before + 2 * size_mb * 1024 + 4096, line
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_an_aborted_switch_rolls_the_parameters_back():
    """SETIK_INJECT_FAULT=abort_switch (test-only) aborts every hierarchy switch at its first
    cycle, as when the incoming hierarchy fails to step: the accepted change must not stay in
    the parameters, nor its rate in the loop."""
    d = DOMAINS.next()
    node = setik(d, "run", env={"SETIK_INJECT_FAULT": "abort_switch:0"})
    try:
        with Client(d) as c:
            rosout = c.collect(Log, "/rosout", ROSOUT)
            events = c.collect(String, "/ik_controller/events")
            param_events = c.collect(ParameterEvent, "/parameter_events")
            cmds = c.collect(Float64MultiArray, "/forward_velocity_controller/commands")
            with Robot(c):
                p = AsyncParameterClient(c.node, "ik_controller")
                assert p.wait_for_services(timeout_sec=20), "the parameter services are not there"
                wait(lambda: len(cmds) > 50, 20, "commands")
                r = future_result(p.set_parameters_atomically(
                    [Parameter("rate_hz", value=50.0), Parameter("damping", value=0.02)]), 10, "atomic").result
                assert r.successful, r.reason  # accepted: the abort comes at run time
                wait(lambda: any(e.data.startswith("hierarchy_switch_aborted") for e in events), 10,
                     "hierarchy_switch_aborted on ~/events")
                back = wait(lambda: [e.data for e in events if e.data.startswith("parameters_rolled_back")], 10,
                            "parameters_rolled_back on ~/events")
                assert "rate_hz=100" in back[0] and "damping=0.05" in back[0], back
                got = future_result(p.get_parameters(["rate_hz", "damping"]), 10, "get").values
                assert [v.double_value for v in got] == [100.0, 0.05], got
                # /parameter_events: the change, then its rollback.
                mine = lambda: [e for e in param_events if e.node == "/ik_controller"]  # noqa: E731
                wait(lambda: len(mine()) >= 2, 10, "two parameter events")
                last = {q.name: q.value.double_value for q in mine()[-1].changed_parameters}
                # Per-task damping follows the solver's where a task sets none: it went back too.
                assert last["rate_hz"] == 100.0 and last["damping"] == 0.05, last
                now = future_result(p.get_parameters(list(last)), 10, "get").values
                assert [v.double_value for v in now] == list(last.values()), (last, now)
                wait(lambda: any(m.level == Log.ERROR and "rolled back" in m.msg for m in rosout), 5,
                     "the rollback on /rosout")
                # The loop runs at the running hierarchy's rate again.
                n0 = len(cmds)
                time.sleep(1.0)
                rate = len(cmds) - n0
                assert 80 <= rate <= 120, f"{rate} commands in 1 s after the rollback"
    finally:
        assert node.stop() == 0


# --- the project's own scripts, run as a user runs them -----------------------------------------

def script(name, *args, domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    return subprocess.Popen([PYTHON, os.path.join(SCRIPTS, name), *args], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


class Lines:
    """The lines a process prints, read on a thread so that a test can wait for one."""

    def __init__(self, stream):
        self.lines = []
        self.thread = threading.Thread(target=lambda: [self.lines.append(x.rstrip("\n")) for x in stream], daemon=True)
        self.thread.start()


def test_publish_waypoints_and_print_events_as_a_user():
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run")
    printer = script("print_events.py", domain=d)
    out = Lines(printer.stdout)
    try:
        wait(lambda: out.lines, 20, "print_events.py to start")
        # Idle at Home the twins rest (idle_null_space: hold), so the path goes out at once, as a
        # user sends it; the joint twin's pull starts with it.
        t0 = time.time()
        sender = script("publish_waypoints.py", "config/case1_square.yaml", domain=d)
        so, se = sender.communicate(timeout=60)
        assert sender.returncode == 0, (sender.returncode, so, se)
        assert "sent 4 waypoints from config/case1_square.yaml" in so, so
        done = wait(lambda: [x for x in out.lines if x.startswith("path_done")], 60, "path_done printed")
        reached = [x for x in out.lines if x.startswith("waypoint_reached")]
        assert len(reached) >= 3, out.lines  # the last waypoint is path_done
        rms = float(re.search(r"rms_error_m=([0-9.e-]+)", done[0]).group(1))
        # 0.08–0.44 mm in quiet runs; 1.07 mm once on a busy VM. Over DDS the tip lags by the
        # speed times the joint-state latency (5 cm/s × 20 ms = 1 mm); a lost or late waypoint
        # would be centimetres.
        assert rms < 2e-3, done
        print(f"    case-1 square through publish_waypoints.py: path_done after {time.time() - t0:.1f} s, "
              f"RMS {rms * 1e3:.2f} mm")
        # The same file, one ~/waypoint each.
        n = len(out.lines)
        sender = script("publish_waypoints.py", "config/case1_square.yaml", "--waypoint", domain=d)
        so, se = sender.communicate(timeout=60)
        assert sender.returncode == 0, (sender.returncode, so, se)
        wait(lambda: [x for x in out.lines[n:] if x.startswith("path_done")], 60, "path_done of the --waypoint run")
        # Ctrl-C: exit 0 and no traceback.
        printer.send_signal(signal.SIGINT)
        err = printer.stderr.read()
        assert printer.wait(timeout=10) == 0, (printer.returncode, err)
        assert "Traceback" not in err and "RCLError" not in err, err
    finally:
        if printer.poll() is None:
            printer.kill()
        assert node.stop() == 0
        assert loop.stop() == 0


def readme_python_blocks():
    """The README's ```python blocks, in order: the path with its outcome, the twist and the
    obstacle ("in the same script, before rclpy.spin"), the Cartesian trajectory action."""
    text = open(os.path.join(ROOT, "README.md")).read()
    return re.findall(r"```python\n(.*?)```", text, re.S)


def run_readme_script(source, domain, until, timeout=60):
    """Run `source` as a user would (python3 my_script.py from the repository's root) until a
    line matching each of `until` has been printed; then stop it. Returns the lines."""
    path = os.path.join(ROOT, "target", f"readme_example_{domain}.py")
    with open(path, "w") as f:
        f.write(source)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    p = subprocess.Popen([PYTHON, path], env=env, cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    out, err = Lines(p.stdout), Lines(p.stderr)
    try:
        for pattern in until:
            try:
                wait(lambda: p.poll() is not None or any(re.search(pattern, x) for x in out.lines),
                     timeout, f"{pattern!r} printed by the README's example")
            except AssertionError as e:
                raise AssertionError(f"{e}: printed {out.lines[-20:]}, stderr {err.lines[-20:]}") from None
            assert any(re.search(pattern, x) for x in out.lines), (p.returncode, out.lines, err.lines)
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        os.remove(path)
    return out.lines


def test_the_readme_rclpy_examples_run_as_written():
    """The README's three rclpy examples, pasted as a reader would, against `setik run` and the
    loopback: the path prints its outcome (two waypoints, path_done); the twist and the obstacle,
    inserted before rclpy.spin, drop the path and add the ball; the action, in the same script
    with the target its comment assumes (here's pose 10 cm along y), gets feedback."""
    path, twist_ball, action = readme_python_blocks()
    assert "rclpy.spin(node)" in path.splitlines()[-1], path
    head = "\n".join(path.splitlines()[:-1]) + "\n"
    spin = path.splitlines()[-1] + "\n"
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run")
    try:
        lines = run_readme_script(path, d, [r"^waypoint_reached index=0", r"^path_done rms_error_m="])
        done = [x for x in lines if x.startswith("path_done")][0]
        assert float(re.search(r"rms_error_m=([0-9.e-]+)", done).group(1)) < 2e-3, done
        lines = run_readme_script(head + twist_ball + spin, d, [r"^obstacles_updated count=1"])
        assert any(x.startswith("path_dropped") or x.startswith("servo") for x in lines), lines
        target = "target_pose = copy.deepcopy(here.pose); target_pose.position.y += 0.1\n"
        lines = run_readme_script(head + target + action + spin, d, [r"FollowCartesianTrajectory_FeedbackMessage"])
        print(f"    the README's rclpy examples: {done}; the ball added; action feedback received")
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_publish_waypoints_without_a_node_fails_clearly():
    d = DOMAINS.next()
    sender = script("publish_waypoints.py", "config/case1_square.yaml", "--timeout", "2", domain=d)
    so, se = sender.communicate(timeout=30)
    assert sender.returncode == 1, (sender.returncode, so, se)
    assert "/ik_controller/ee_pose" in se and "Traceback" not in se, se
    bad = script("publish_waypoints.py", "config/no_such_file.yaml", domain=d)
    so, se = bad.communicate(timeout=30)
    assert bad.returncode == 1 and "no_such_file.yaml" in se and "Traceback" not in se, se


def test_every_launch_script_imports_and_runs_on_real_rclpy():
    for f in sorted(os.listdir(SCRIPTS)):
        if not f.endswith(".py"):
            continue
        path = os.path.join(SCRIPTS, f)
        if f.endswith(".launch.py"):
            # ros2 launch files need the `launch` package, which has no pip wheel: they are
            # checked where ROS 2 is installed (docs/ros2-package.md).
            if importlib.util.find_spec("launch") is None:
                print(f"    {f}: no `launch` package here, not run")
                continue
            code = f"import runpy; runpy.run_path({path!r})['generate_launch_description']()"
            r = subprocess.run([PYTHON, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=30)
        elif f.startswith("setik_"):  # modules
            r = subprocess.run([PYTHON, "-c", f"import {f[:-3]}"], cwd=SCRIPTS, capture_output=True, text=True)
        else:
            r = subprocess.run([PYTHON, path, "--help"], cwd=ROOT, capture_output=True, text=True, timeout=30)
        assert r.returncode == 0 and "Traceback" not in r.stderr, (f, r.returncode, r.stderr)


# --- the README's main command ------------------------------------------------------------------

def test_readme_main_command_demo_tracks_the_square():
    t0 = time.time()
    r = subprocess.run([BIN, "demo"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    m = re.search(r"tracking over the square: RMS ([0-9.]+) mm, max ([0-9.]+) mm", r.stdout)
    assert m, r.stdout
    rms, mx = float(m.group(1)), float(m.group(2))
    assert rms < 0.5 and mx < 2.0, m.group(0)
    print(f"    setik demo: exit 0 in {time.time() - t0:.1f} s, {m.group(0)}")


def test_goal_in_the_wrong_frame_is_rejected_over_rclpy():
    d = DOMAINS.next()
    node = setik(d, "run")
    try:
        with Client(d) as c:
            events = c.collect(String, "/ik_controller/events")
            ee = c.collect(PoseStamped, "/ik_controller/ee_pose")
            with Robot(c):
                wait(lambda: ee, 20, "ee_pose")
                pub = c.node.create_publisher(PoseStamped, "/ik_controller/waypoint", 10)
                wait_matched(pub, "the node's ~/waypoint subscription")
                goal = copy.deepcopy(ee[-1])
                goal.header.frame_id = "world"
                pub.publish(goal)
                rej = wait(lambda: [e.data for e in events if e.data.startswith("goal_rejected")], 10, "goal_rejected")
                assert "world" in rej[0] and "j2s7s300_link_base" in rej[0], rej
    finally:
        assert node.stop() == 0


# --- servoing and goal outcomes, as an rclpy teleop script and a user's `ros2 service call` ----

BASE = "j2s7s300_link_base"


def stream(c, pub, m, seconds, period):
    """Publish `m` (stamped now each time) every `period` for `seconds`, to absolute deadlines."""
    t0 = time.time()
    k = 0
    while time.time() < t0 + seconds:
        m.header.stamp = c.node.get_clock().now().to_msg()
        pub.publish(m)
        k += 1
        time.sleep(max(0.0, t0 + k * period - time.time()))


def wait_matched(pub, what):
    """Wait for `pub` to match the node's subscription, then let the node discover `pub` too, as
    the project's scripts do (setik_rclpy.wait_for_subscribers): a sample sent before that is
    dropped by the node and repeated only at Fast DDS's next heartbeat, 3 s later."""
    wait(lambda: pub.get_subscription_count() > 0, 10, what)
    time.sleep(setik_rclpy.DISCOVERY_SETTLE_S)


def position(m):
    p = m.pose.position
    return (p.x, p.y, p.z)


def distance(a, b):
    return sum((x - y) ** 2 for x, y in zip(a, b)) ** 0.5


def call(c, client, timeout=10):
    wait(lambda: client.wait_for_service(timeout_sec=0.1), timeout, f"service {client.srv_name}")
    return future_result(client.call_async(Trigger.Request()), timeout, f"{client.srv_name} reply")


def test_twist_pause_resume_cancel_over_rclpy():
    """A 5 cm/s twist along +y for 2 s from rclpy at 100 Hz moves the tip 10 cm +- 1 cm with
    < 1 cm of drift, and it is at rest 0.6 s after the last twist; then ~/pause, ~/resume and
    ~/cancel through rclpy's service client on a running path."""
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run")
    try:
        with Client(d) as c:
            events = c.collect(String, "/ik_controller/events")
            ee = c.collect(PoseStamped, "/ik_controller/ee_pose")
            diag = c.collect(DiagnosticArray, "/diagnostics")
            wait(lambda: ee, 30, "ee_pose")
            twist = c.node.create_publisher(TwistStamped, "/ik_controller/delta_twist_cmds", 10)
            wait_matched(twist, "the node's ~/delta_twist_cmds subscription")
            for frame in (BASE, "j2s7s300_end_effector"):
                time.sleep(0.5)
                p0 = position(ee[-1])
                o = ee[-1].pose.orientation
                axis = rotate((o.x, o.y, o.z, o.w), (0.0, 1.0, 0.0)) if frame != BASE else (0.0, 1.0, 0.0)
                m = TwistStamped()
                m.header.frame_id = frame
                m.twist.linear.y = 0.05
                stream(c, twist, m, 2.0, 0.01)
                time.sleep(0.6 + 0.15)
                a = position(ee[-1])
                time.sleep(0.5)
                b = position(ee[-1])
                move = [y - x for x, y in zip(p0, b)]
                along = sum(u * v for u, v in zip(move, axis))
                across = max(0.0, sum(u * u for u in move) - along * along) ** 0.5
                print(f"    twist over rclpy in {frame}: moved {along * 100:.2f} cm along its y, {across * 1000:.1f} mm "
                      f"across; {distance(a, b) * 1000:.3f} mm in 0.5 s once stopped")
                assert abs(along - 0.10) < 0.01 and across < 0.01, (frame, move)
                assert distance(a, b) < 0.5e-3, (frame, distance(a, b))
            assert any(e.data.startswith("servo_started mode=twist") for e in events), [e.data for e in events]
            assert any(e.data.startswith("servo_stopped") for e in events), [e.data for e in events]

            wp = c.node.create_publisher(PoseStamped, "/ik_controller/waypoint", 10)
            wait_matched(wp, "the node's ~/waypoint subscription")
            goal = copy.deepcopy(ee[-1])
            goal.pose.position.y -= 0.10
            wp.publish(goal)
            here = position(ee[-1])
            wait(lambda: distance(position(ee[-1]), here) > 0.01, 5, "the path to start")
            pause = c.node.create_client(Trigger, "/ik_controller/pause")
            resume = c.node.create_client(Trigger, "/ik_controller/resume")
            cancel = c.node.create_client(Trigger, "/ik_controller/cancel")
            r = call(c, pause)
            assert r.success and r.message.startswith("pausing"), (r.success, r.message)
            r = call(c, pause)
            assert r.success and r.message == "already paused", r.message
            time.sleep(1.0)
            a = position(ee[-1])
            time.sleep(1.0)
            b = position(ee[-1])
            assert distance(a, b) < 1e-3, distance(a, b)
            hold = [v.value for s in diag[-3:] for st in s.status if st.name.endswith(": controller")
                    for v in st.values if v.key == "hold"]
            assert hold and hold[-1] == "paused", hold
            r = call(c, resume)
            assert r.success and r.message == "resumed", r.message
            wait(lambda: any(e.data.startswith("path_done") for e in events), 10, "path_done after ~/resume")
            goal.pose.position.y += 0.10
            n = len(events)
            wp.publish(goal)
            here = position(ee[-1])
            wait(lambda: distance(position(ee[-1]), here) > 0.01, 5, "the second path to start")
            r = call(c, cancel)
            assert r.success and r.message.startswith("cancelled"), r.message
            wait(lambda: any(e.data == "cancelled dropped=1" for e in events[n:]), 5, "cancelled dropped=1")
            time.sleep(2.0)
            assert not any(e.data.startswith("path_done") for e in events[n:]), [e.data for e in events[n:]]
            print(f"    pause/resume/cancel over rclpy: {[e.data.split(' ')[0] for e in events[n - 4:]]}")
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_goal_blocked_names_the_elbow_task_over_rclpy():
    """A waypoint 25 cm below Home, beyond the elbow's safety threshold: no waypoint_reached, and
    goal_blocked names joint_limits/j2s7s300_joint_4 once the tip has stopped approaching for
    goal_stall_s: within 1.8 s (tests/goal_outcomes.rs) + goal_stall_s of the reference's arrival
    (5.5 s after it starts), + 1 s for the wire."""
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run")
    try:
        with Client(d) as c:
            events = c.collect(String, "/ik_controller/events")
            ee = c.collect(PoseStamped, "/ik_controller/ee_pose")
            wait(lambda: ee, 30, "ee_pose")
            wp = c.node.create_publisher(PoseStamped, "/ik_controller/waypoint", 10)
            wait_matched(wp, "the node's ~/waypoint subscription")
            goal = copy.deepcopy(ee[-1])
            goal.pose.position.z -= 0.25
            t0 = time.time()
            wp.publish(goal)
            blocked = wait(lambda: [e.data for e in events if e.data.startswith("goal_blocked")], 12, "goal_blocked")
            after = time.time() - t0
            print(f"    {blocked[0]} after {after:.1f} s")
            assert "task=joint_limits/j2s7s300_joint_4" in blocked[0], blocked
            assert after <= 5.5 + 1.8 + 1.0 + 1.0, after
            assert not any(e.data.startswith("waypoint_reached") for e in events), [e.data for e in events]
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_joint_jog_from_rclpy_holds_joint_4_at_its_threshold():
    """control_msgs/JointJog from rclpy (the package built from its definition, as a user's
    workspace builds it): joint 1 at 0.2 rad/s and joint 4 at -0.3 rad/s for 3 s at 100 Hz.
    Joint 1 moves 0.6 rad less its ramps; joint 4 brakes to its safety threshold (lower limit
    30 deg + 0.05 rad) within the acceleration limit and stays there; the others are held."""
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run")
    try:
        with Client(d) as c:
            events = c.collect(String, "/ik_controller/events")
            states = c.collect(JointState, "/joint_states", qos_profile_sensor_data)
            wait(lambda: len(states) > 10, 30, "/joint_states from the loopback")
            jog = c.node.create_publisher(JointJog, "/ik_controller/delta_joint_cmds", 10)
            wait_matched(jog, "the node's ~/delta_joint_cmds subscription")
            q0 = list(states[-1].position[:7])
            m = JointJog()
            m.joint_names = [JOINTS[0], JOINTS[3]]
            m.velocities = [0.2, -0.3]
            t0 = time.time()
            k = 0
            n = len(states)
            while time.time() < t0 + 3.0:
                m.header.stamp = c.node.get_clock().now().to_msg()
                jog.publish(m)
                k += 1
                time.sleep(max(0.0, t0 + k * 0.01 - time.time()))
            time.sleep(1.0)
            lowest = min(s.position[3] for s in states[n:])
            q = states[-1].position[:7]
            safety = 0.5236 + 0.05
            print(f"    JointJog over rclpy: q1 moved {q[0] - q0[0]:.3f} rad; q4 {q[3]:.4f} "
                  f"(safety threshold {safety:.4f}, lowest {lowest:.4f})")
            assert 0.5 < q[0] - q0[0] < 0.65, q[0] - q0[0]
            assert abs(q[3] - safety) < 5e-3 and lowest > safety - 0.01, (q[3], lowest)
            assert all(abs(q[i] - q0[i]) < 0.02 for i in (1, 2, 4, 5, 6)), [q[i] - q0[i] for i in range(7)]
            seen = [e.data for e in events]
            assert any(e.startswith("servo_started mode=joint_jog") for e in seen), seen
            assert any(e.startswith("servo_stopped") for e in seen), seen
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_pose_targets_streamed_at_100_hz_are_followed():
    """~/pose_target_cmds from rclpy at 100 Hz (a teleoperation device): targets moving 8 cm
    along y at 4 cm/s. The tip follows within v^2/2a (8 mm at the default 0.1 m/s^2) + 8 mm
    (0.2 s at 4 cm/s: the wire both ways, the status rate of ~/ee_pose, the loop's tracking)
    of the latest target sent, comes to rest on the last one
    (< 2 mm) and holds; servo_started mode=pose_target and servo_stopped are said."""
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run")
    try:
        with Client(d) as c:
            events = c.collect(String, "/ik_controller/events")
            ee = c.collect(PoseStamped, "/ik_controller/ee_pose")
            wait(lambda: ee, 30, "ee_pose")
            pub = c.node.create_publisher(PoseStamped, "/ik_controller/pose_target_cmds", qos_profile_sensor_data)
            wait_matched(pub, "the node's ~/pose_target_cmds subscription")
            start = copy.deepcopy(ee[-1])
            m = copy.deepcopy(start)
            sent = []
            lags = []
            t0 = time.time()
            k = 0
            while time.time() < t0 + 2.0:
                k += 1
                m.pose.position.y = start.pose.position.y + 0.04 * min(k * 0.01, 2.0)
                m.header.stamp = c.node.get_clock().now().to_msg()
                pub.publish(m)
                sent.append(position(m))
                if time.time() > t0 + 1.0:
                    lags.append(distance(position(ee[-1]), sent[-1]))
                time.sleep(max(0.0, t0 + k * 0.01 - time.time()))
            time.sleep(2.0)
            rest = distance(position(ee[-1]), sent[-1])
            a = position(ee[-1])
            time.sleep(0.5)
            held = distance(position(ee[-1]), a)
            worst = max(lags)
            print(f"    pose targets at 100 Hz over rclpy: {len(sent)} sent; worst lag {worst * 1000:.1f} mm once moving, "
                  f"median {sorted(lags)[len(lags) // 2] * 1000:.1f} mm; at rest {rest * 1000:.2f} mm from the last; "
                  f"moved {held * 1000:.3f} mm in 0.5 s after")
            assert worst < 0.008 + 0.008, worst
            assert rest < 0.002 and held < 0.5e-3, (rest, held)
            seen = [e.data for e in events]
            assert any(e.startswith("servo_started mode=pose_target") for e in seen), seen
            assert any(e.startswith("servo_stopped") for e in seen), seen
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_setik_takes_its_urdf_from_robot_description():
    """robot.urdf_topic: /robot_description, published from rclpy as robot_state_publisher does
    (std_msgs/String, reliable, transient local). A URDF that does not parse is refused on
    /rosout and the node waits; a good one starts it (ee_pose flows); a republished URDF is
    reported and ignored, saying whether it is the same chain."""
    import tempfile
    d = DOMAINS.next()
    tmp = tempfile.mkdtemp(prefix="setik-robot-description-")
    cfg = os.path.join(tmp, "from_topic.yaml")
    with open(os.path.join(ROOT, "config", "jaco2_default.yaml")) as f:
        yaml = f.read().replace("  urdf: ../urdf/j2s7s300.urdf", "  urdf_topic: /robot_description #", 1)
    with open(cfg, "w") as f:
        f.write(yaml)
    with open(os.path.join(ROOT, "urdf", "j2s7s300.urdf")) as f:
        urdf = f.read()
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with Client(d) as c:
        rosout = c.collect(Log, "/rosout", ROSOUT)
        ee = c.collect(PoseStamped, "/ik_controller/ee_pose")
        pub = c.node.create_publisher(String, "/robot_description", latched)
        pub.publish(String(data="<robot name="))
        loop = setik(d, "loopback")
        node = setik(d, "run", cfg)
        try:
            def said(text):
                return [m.msg for m in rosout if m.name == "ik_controller" and text in m.msg]
            refused = wait(lambda: said("refused"), 30, "the bad URDF refused on /rosout")
            print(f"    /rosout: {refused[0][:110]}...")
            assert "/robot_description" in refused[0] and "waiting for another" in refused[0], refused
            time.sleep(1.0)
            assert not ee, "the node published ee_pose before it had a URDF"
            t0 = time.time()
            pub.publish(String(data=urdf))
            wait(lambda: ee, 30, "ee_pose once the URDF came")
            print(f"    started {time.time() - t0:.2f} s after the URDF was published")
            assert said("chain j2s7s300_link_base -> j2s7s300_end_effector, 7 joints"), [m.msg for m in rosout]
            pub.publish(String(data=urdf + "<!-- republished -->\n"))
            same = wait(lambda: said("republished"), 10, "the republished URDF reported")
            assert "the same chain" in same[-1], same
            faster = urdf.replace('velocity="0.6283185307179586"', 'velocity="1.0"', 1)
            assert faster != urdf
            n = len(said("republished"))
            pub.publish(String(data=faster))
            other = wait(lambda: said("republished")[n:], 10, "the changed URDF reported")
            print(f"    /rosout: {other[0]}")
            assert "a different chain: ignored; restart setik" in other[0], other
            time.sleep(0.5)
            assert ee and time.time() - t0 > 0, "ee_pose stopped"
        finally:
            assert node.stop() == 0
            assert loop.stop() == 0


def test_a_waypoint_in_a_frame_from_tf_static_is_reached_where_tf_puts_it():
    """A camera frame on /tf_static (transient local, as tf2's static broadcaster; tf2_ros has
    no wheel, so a TFMessage publisher plays it): 0.3 m out, 0.6 m up, turned 90 deg about z. A
    waypoint given in the camera frame is reached where TF places it in the base frame (within
    the 2 mm arrival tolerance); an unknown frame is refused naming the frames known, and a
    stamp later than every transform is refused after the wait, as tf2 will not extrapolate.
    An obstacle marker in the camera frame is drawn where TF puts it, and a twist along the
    camera's x moves the tip along the base's y."""
    import math
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run")
    try:
        with Client(d) as c:
            events = c.collect(String, "/ik_controller/events")
            ee = c.collect(PoseStamped, "/ik_controller/ee_pose")
            wait(lambda: ee, 30, "ee_pose")
            latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            tf_static = c.node.create_publisher(TFMessage, "/tf_static", latched)
            t = TransformStamped()
            t.header.frame_id = BASE
            t.child_frame_id = "camera"
            t.transform.translation.x, t.transform.translation.z = 0.3, 0.6
            t.transform.rotation.z, t.transform.rotation.w = math.sin(math.pi / 4), math.cos(math.pi / 4)
            # Sent once the node knows this writer: a sample it gets before that is dropped and
            # repeated only at Fast DDS's next heartbeat, 3 s later (a tf2 static broadcaster
            # started with the goal's sender has the same delay; transient local brings it).
            wait_matched(tf_static, "the node's /tf_static subscription")
            tf_static.publish(TFMessage(transforms=[t]))
            wp = c.node.create_publisher(PoseStamped, "/ik_controller/waypoint", 10)
            wait_matched(wp, "the node's ~/waypoint subscription")
            here = position(ee[-1])
            want = (here[0], here[1] + 0.03, here[2] - 0.02)
            # The same point in the camera frame: p_cam = R_z(-90 deg) (p_base - (0.3, 0, 0.6)).
            dx, dy, dz = want[0] - 0.3, want[1], want[2] - 0.6
            goal = copy.deepcopy(ee[-1])
            goal.header.frame_id = "camera"
            goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = dy, -dx, dz
            # The orientation too: the tip's, in the camera frame (R_z(-90) q).
            o = goal.pose.orientation
            qz, qw = -math.sin(math.pi / 4), math.cos(math.pi / 4)
            o.x, o.y, o.z, o.w = (qw * o.x - qz * o.y, qw * o.y + qz * o.x, qw * o.z + qz * o.w, qw * o.w - qz * o.z)
            n = len(events)
            wp.publish(goal)
            got = wait(lambda: [e.data for e in events[n:] if e.data.startswith(("waypoint_reached", "goal_"))],
                       20, "the camera-frame waypoint's outcome")
            assert got[0].startswith("waypoint_reached"), got
            time.sleep(0.5)
            off = distance(position(ee[-1]), want)
            print(f"    waypoint in the camera frame: reached, the tip {off * 1000:.2f} mm from where TF puts it")
            assert off < 0.002, off
            unknown = copy.deepcopy(goal)
            unknown.header.frame_id = "nowhere"
            n = len(events)
            wp.publish(unknown)
            rej = wait(lambda: [e.data for e in events[n:] if e.data.startswith("goal_rejected")], 5, "goal_rejected")
            assert '"nowhere" is not known' in rej[0] and "camera" in rej[0], rej
            late = copy.deepcopy(goal)
            # /tf_static holds at every time; a frame on /tf does not: a stamp past its newest.
            tf = c.node.create_publisher(TFMessage, "/tf", 100)
            moving = copy.deepcopy(t)
            moving.child_frame_id = "moving_camera"
            moving.header.stamp.sec = 1000
            wait(lambda: tf.get_subscription_count() > 0, 10, "the node's /tf subscription")
            time.sleep(setik_rclpy.DISCOVERY_SETTLE_S)
            tf.publish(TFMessage(transforms=[moving]))
            time.sleep(0.3)
            late.header.frame_id = "moving_camera"
            late.header.stamp.sec = 2000
            n = len(events)
            wp.publish(late)
            rej = wait(lambda: [e.data for e in events[n:] if e.data.startswith("goal_rejected")], 5, "goal_rejected")
            print(f"    {rej[0][:160]}")
            assert "does not extrapolate" in rej[0], rej

            # An obstacle in the camera frame: drawn on ~/markers where TF puts it.
            drawn = c.collect(MarkerArray, "/ik_controller/markers")
            obstacles = c.node.create_publisher(MarkerArray, "/ik_controller/obstacles", 10)
            wait_matched(obstacles, "the node's ~/obstacles subscription")
            ball = Marker()
            ball.header.frame_id = "camera"
            ball.ns, ball.id, ball.type, ball.action = "seen", 1, Marker.SPHERE, Marker.ADD
            ball.pose.position.x, ball.pose.position.y, ball.pose.position.z = 0.4, -0.1, 0.2
            ball.pose.orientation.w = 1.0
            ball.scale.x = ball.scale.y = ball.scale.z = 0.1
            n = len(events)
            obstacles.publish(MarkerArray(markers=[ball]))
            got = wait(lambda: [e.data for e in events[n:] if e.data.startswith("obstacles_")], 5, "obstacles_updated")
            assert got[0] == "obstacles_updated count=1", got
            # camera (x, y, z) is base (0.3 - y, x, 0.6 + z).
            want_ball = (0.3 + 0.1, 0.4, 0.8)

            def ball_drawn():
                return [m for a in drawn[-3:] for m in a.markers if m.ns == "setik/live_obstacles"]
            shown = wait(ball_drawn, 5, "the live obstacle on ~/markers")
            off = distance(position(shown[-1]), want_ball)
            print(f"    obstacle in the camera frame drawn {off * 1000:.3f} mm from where TF puts it")
            assert off < 1e-6, (position(shown[-1]), want_ball)

            # A twist in the camera frame: its x is the base's y.
            twist = c.node.create_publisher(TwistStamped, "/ik_controller/delta_twist_cmds", 10)
            wait_matched(twist, "the node's ~/delta_twist_cmds subscription")
            p0 = position(ee[-1])
            m = TwistStamped()
            m.header.frame_id = "camera"
            m.twist.linear.x = 0.04
            t0 = time.time()
            k = 0
            while time.time() < t0 + 1.0:
                twist.publish(m)
                k += 1
                time.sleep(max(0.0, t0 + k * 0.01 - time.time()))
            time.sleep(1.0)
            p1 = position(ee[-1])
            moved = [b - a for a, b in zip(p0, p1)]
            print(f"    twist along the camera's x: the tip moved {[round(v * 1000, 1) for v in moved]} mm in the base")
            assert moved[1] > 0.02 and abs(moved[0]) < 0.005 and abs(moved[2]) < 0.005, moved
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


if __name__ == "__main__":
    from rclpy_action import *  # noqa: F401,F403 - the action server's tests (tests/peer/rclpy_action.py)
    print(f"rclpy on {rclpy.utilities.get_rmw_implementation_identifier()}", flush=True)
    sys.exit(run_tests(globals()))
