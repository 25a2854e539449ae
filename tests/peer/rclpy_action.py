#!/usr/bin/env python3
"""The node's action server, ~/follow_cartesian_trajectory
(cartesian_control_msgs/action/FollowCartesianTrajectory), from a real client: rclpy's
ActionClient on Fast DDS, as a user's script or `ros2 action send_goal` drives it. Also a twist
in a configured tool frame (robot.tool).

What is checked: a goal is followed through its points (an intermediate point passed, not
stopped at) and succeeds with feedback at the status rate; a goal the elbow's safety threshold
keeps out of reach is aborted naming the task; a goal is canceled and the arm comes to rest; a
new goal takes over a running one; every refusal comes as an accepted goal aborted at once with
its error code and a message naming the point and the field.

The helpers are tests/peer/rclpy_peer.py's. Run alone (inside ../shared/netns-run, with the
rclpy venv's python) or from rclpy_peer.py, which imports these tests (`__all__` below: the
test functions only). PEER_TESTS filters as there.
"""

import contextlib
import copy
import math
import os
import re
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)
from harness import ROOT, Domains, rotate, run_tests  # noqa: E402
from rclpy_peer import (  # noqa: E402
    BASE, Client, distance, future_result, position, setik, setik_rclpy, stream, wait, wait_matched)

import rclpy  # noqa: E402
from action_msgs.msg import GoalStatus  # noqa: E402
from builtin_interfaces.msg import Duration  # noqa: E402
from cartesian_control_msgs.action import FollowCartesianTrajectory  # noqa: E402 - tests/interfaces/build.sh
from cartesian_control_msgs.msg import CartesianTrajectoryPoint  # noqa: E402
from geometry_msgs.msg import PoseStamped, TransformStamped, TwistStamped  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402 - tests/interfaces/build.sh
from rclpy.action import ActionClient  # noqa: E402
from rclpy.duration import Duration as RosDuration  # noqa: E402
from std_msgs.msg import String  # noqa: E402

# Apart from rclpy_peer.py's domains (70 + pid % 20 + one per test) when both run in one
# process: its DOMAINS counter is another module's copy there.
DOMAINS = Domains(110)
ACTION = "/ik_controller/follow_cartesian_trajectory"
EE_POSE = "/ik_controller/ee_pose"
TIP = "j2s7s300_end_effector"
Result = FollowCartesianTrajectory.Result
STATUS = {GoalStatus.STATUS_SUCCEEDED: "SUCCEEDED", GoalStatus.STATUS_CANCELED: "CANCELED",
          GoalStatus.STATUS_ABORTED: "ABORTED", GoalStatus.STATUS_EXECUTING: "EXECUTING",
          GoalStatus.STATUS_ACCEPTED: "ACCEPTED", GoalStatus.STATUS_UNKNOWN: "UNKNOWN"}
# The node's defaults (src/config/validate.rs; config/jaco2_default.yaml sets none of them).
STATUS_RATE_HZ = 10.0
GOAL_TIME_TOLERANCE_S = 5.0


# --- helpers -----------------------------------------------------------------------------------

def stamped(c, msg_type, topic, qos=10):
    """A list that fills with (receipt time, message) for every message on `topic`."""
    got = []
    c.node.create_subscription(msg_type, topic, lambda m: got.append((time.time(), m)), qos)
    return got


def at(samples, t):
    """The position of the last sample received at or before `t` (the first one if none)."""
    best = samples[0]
    for s in samples:
        if s[0] > t:
            break
        best = s
    return position(best[1])


def pos(pose):
    return (pose.position.x, pose.position.y, pose.position.z)


def shifted(pose, dx=0.0, dy=0.0, dz=0.0):
    p = copy.deepcopy(pose)
    p.position.x += dx
    p.position.y += dy
    p.position.z += dz
    return p


def duration(t):
    sec = int(math.floor(t))
    return Duration(sec=sec, nanosec=int(round((t - sec) * 1e9)))


def goal_of(points, frame_id="", controlled_frame="", stamp=None):
    """A goal through `points`, (time_from_start [s], Pose) each; the tolerances and the goal
    time tolerance left zero (the node's defaults), as a client that sets only poses sends."""
    g = FollowCartesianTrajectory.Goal()
    g.trajectory.header.frame_id = frame_id
    if stamp is not None:
        g.trajectory.header.stamp = stamp
    g.trajectory.controlled_frame = controlled_frame
    for t, pose in points:
        p = CartesianTrajectoryPoint()
        p.time_from_start = duration(t)
        p.pose = copy.deepcopy(pose)
        g.trajectory.points.append(p)
    return g


def with_posture(goal, names, values):
    """`goal` with a posture on its last point."""
    goal.trajectory.points[-1].posture.posture_joint_names = list(names)
    goal.trajectory.points[-1].posture.posture_joint_values = [float(v) for v in values]
    return goal


def quat_angle(a, b):
    """The angle between two orientations [rad]."""
    dot = abs(a.x * b.x + a.y * b.y + a.z * b.z + a.w * b.w)
    return 2.0 * math.acos(min(1.0, dot))


class Sent:
    """One goal sent: its handle, when it was sent, accepted and ended, and its feedback as
    (receipt time, Feedback)."""

    def __init__(self):
        self.feedback = []
        self.sent_at = self.accepted_at = self.ended_at = None
        self.handle = self.result_future = None


class Action:
    """An rclpy ActionClient of the node's ~/follow_cartesian_trajectory."""

    def __init__(self, c, name=ACTION):
        self.client = ActionClient(c.node, FollowCartesianTrajectory, name)
        assert self.client.wait_for_server(timeout_sec=30), f"no action server {name}"
        # As for a topic (rclpy_peer.wait_matched): let the node discover the client's readers
        # too, or the first reply may go out before it knows where to.
        time.sleep(setik_rclpy.DISCOVERY_SETTLE_S)

    def send(self, goal, timeout=10):
        """Send `goal`, wait for the goal response and ask for the result at once."""
        s = Sent()
        s.sent_at = time.time()
        fut = self.client.send_goal_async(goal, feedback_callback=lambda m: s.feedback.append((time.time(), m.feedback)))
        # Polled at 1 ms rather than from a done callback: rclpy runs those as executor tasks,
        # after any feedback taken with the response, which would shorten the round trip.
        end = s.sent_at + timeout
        while not fut.done():
            assert time.time() < end, f"timed out after {timeout} s waiting for the goal response"
            time.sleep(0.001)
        s.accepted_at = time.time()
        s.handle = fut.result()
        assert s.handle.accepted, "the goal was rejected (refusals are to come as an accepted goal, aborted)"
        s.result_future = s.handle.get_result_async()
        s.result_future.add_done_callback(lambda f: setattr(s, "ended_at", time.time()))
        return s

    @staticmethod
    def result(s, timeout):
        """(status, Result) of the goal `s`."""
        r = future_result(s.result_future, timeout, "the goal's result")
        wait(lambda: s.ended_at, 2, "the result's callback")
        return r.status, r.result


def outcome(status, result):
    return f"{STATUS.get(status, status)} error_code={result.error_code} error_string={result.error_string!r}"


# --- the action --------------------------------------------------------------------------------

@contextlib.contextmanager
def action_node():
    """setik run with its loopback on a fresh domain, a client with ~/ee_pose collected and the
    action's client: (client, ee_pose samples, action, the start pose). Both processes must exit
    cleanly."""
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run")
    try:
        with Client(d) as c:
            ee = stamped(c, PoseStamped, EE_POSE)
            wait(lambda: ee, 30, "ee_pose")
            yield c, ee, Action(c), copy.deepcopy(ee[-1][1].pose)
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


def test_action_goal_succeeds_with_feedback():
    """Three points from Home: +2 cm y at 1.5 s, +4 cm y at 3 s, then +2 cm z at 4.5 s (1.3 cm/s,
    well within 5 cm/s and 0.1 m/s²), the orientation kept. SUCCEEDED with code 0, not before
    the last point's time; feedback at the status rate from the start, its desired pose the
    reference (at the start when the goal starts), its actual pose approaching the last point;
    the tip ends within 3 mm of it; and it passes point 1 at speed: along the straight
    0 → 2 → 4 cm in y a stop at point 1 would take the speed there to zero."""
    with action_node() as (c, ee, act, start):
        p0 = pos(start)
        points = [(1.5, shifted(start, dy=0.02)), (3.0, shifted(start, dy=0.04)),
                  (4.5, shifted(start, dy=0.04, dz=0.02))]
        last = pos(points[-1][1])
        s = act.send(goal_of(points, frame_id=BASE))
        status, res = act.result(s, 25)
        took = s.ended_at - s.accepted_at
        fb = s.feedback
        assert status == GoalStatus.STATUS_SUCCEEDED and res.error_code == Result.SUCCESSFUL, outcome(status, res)
        assert took > 4.0, f"succeeded {took:.2f} s after acceptance, before the last point's 4.5 s"

        # The round trip docs/ros-interface.md quotes, and feedback at the status rate.
        assert fb, "no feedback"
        rtt = (fb[0][0] - s.accepted_at) * 1000.0
        print(f"    action: goal response {(s.accepted_at - s.sent_at) * 1000:.1f} ms after sending; "
              f"{len(fb)} feedbacks in {took:.2f} s; result {took:.2f} s after acceptance")
        print(f"    action round trip: goal accepted → first feedback {rtt:.0f} ms")
        assert rtt < 1000.0, f"the first feedback came {rtt:.0f} ms after the goal was accepted"
        want = max(5, int(0.5 * STATUS_RATE_HZ * took))
        assert len(fb) >= want, f"{len(fb)} feedbacks in {took:.2f} s (want >= {want}: half the status rate)"

        # desired: the reference (at the start first, at the last point at the end); actual:
        # the tip, approaching the last point (never more than 2 mm back from its closest).
        first, final = fb[0][1], fb[-1][1]
        assert distance(pos(first.desired.pose), p0) < 0.01, ("first desired not near the start", pos(first.desired.pose), p0)
        assert distance(pos(final.desired.pose), last) < 0.003, ("last desired", pos(final.desired.pose), last)
        gaps = [distance(pos(f.actual.pose), last) for _, f in fb]
        assert gaps[0] > 0.035, \
            f"the first feedback's actual pose is {gaps[0] * 1000:.1f} mm from the last point, not at the start"
        closest = gaps[0]
        for i, g in enumerate(gaps):
            assert g <= closest + 0.002, \
                f"feedback {i}: actual {g * 1000:.1f} mm from the last point, back from {closest * 1000:.1f}"
            closest = min(closest, g)
        assert gaps[-1] < 0.005, f"the last feedback's actual pose is {gaps[-1] * 1000:.1f} mm from the last point"
        time.sleep(0.5)
        end = position(ee[-1][1])
        off = distance(end, last)
        print(f"    action: the tip ends {off * 1000:.2f} mm from the last point; the last feedback's "
              f"actual {gaps[-1] * 1000:.2f} mm, desired {distance(pos(final.desired.pose), last) * 1000:.2f} mm from it")
        assert off < 0.003, f"the tip is {off * 1000:.2f} mm from the last point"
        assert distance(pos(final.actual.pose), end) < 0.005, ("feedback actual is not the tip", pos(final.actual.pose), end)

        # Point 1 passed at speed: the tip's speed between consecutive ee_pose samples within
        # 0.3 s of where it crosses y0 + 2 cm.
        run = [(t, m) for t, m in ee if t >= s.accepted_at]
        k = next((i for i, (_, m) in enumerate(run) if m.pose.position.y - p0[1] >= 0.02), None)
        assert k is not None and 0 < k < len(run) - 1, "the tip never crossed point 1's y"
        tk = run[k][0]
        speeds = []
        for (ta, a), (tb, b) in zip(run, run[1:]):
            if tk - 0.3 <= ta and tb <= tk + 0.3:
                sa, sb = a.header.stamp, b.header.stamp
                dt = (sb.sec - sa.sec) + (sb.nanosec - sa.nanosec) * 1e-9
                if sa.sec == 0 or dt <= 0.0:
                    dt = tb - ta
                if dt > 0.02:
                    speeds.append(distance(position(a), position(b)) / dt)
        mean = 0.02 / 1.5
        assert speeds, "no ee_pose samples around point 1"
        print(f"    action: at point 1 the tip moves at {min(speeds) * 100:.2f}..{max(speeds) * 100:.2f} cm/s "
              f"(the segments' mean {mean * 100:.2f} cm/s)")
        assert min(speeds) > 0.5 * mean, f"the tip slowed to {min(speeds) * 100:.2f} cm/s at point 1: stopped there?"


def test_action_goal_blocked_by_the_elbow():
    """rclpy_peer's goal_blocked case as a goal: one point 25 cm below Home at 9 s, beyond the
    elbow's safety threshold (one segment from rest to rest: a cubic peaks at 1.5 × 25 cm / 9 s
    = 4.2 cm/s, within the node's 5 cm/s; at 7 s it would ask 5.4 and be refused). ABORTED with GOAL_TOLERANCE_VIOLATED, the
    message naming joint_limits/j2s7s300_joint_4 and how far short the tip is (as far as it is),
    once the tip has stalled after the reference's arrival: within 1.8 s (tests/goal_outcomes.rs)
    + goal_stall_s + 1.5 s for the wire of it, before the goal time tolerance runs out."""
    with action_node() as (c, ee, act, start):
        target = shifted(start, dz=-0.25)
        s = act.send(goal_of([(9.0, target)]))
        status, res = act.result(s, 30)
        took = s.ended_at - s.accepted_at
        print(f"    action blocked: {outcome(status, res)} after {took:.1f} s")
        assert status == GoalStatus.STATUS_ABORTED and res.error_code == Result.GOAL_TOLERANCE_VIOLATED, outcome(status, res)
        assert "joint_limits/j2s7s300_joint_4" in res.error_string and "short" in res.error_string, res.error_string
        assert "timed out" not in res.error_string, res.error_string
        assert took <= 9.0 + 1.8 + 1.0 + 1.5, f"blocked only {took:.1f} s after acceptance"
        m = re.search(r"([0-9]+(?:\.[0-9]+)?) mm short", res.error_string)
        assert m, res.error_string
        short = float(m.group(1)) * 1e-3
        gap = distance(position(ee[-1][1]), pos(target))
        assert 0.002 < short < 0.25, res.error_string
        assert abs(short - gap) < max(0.005, 0.2 * gap), \
            f"{res.error_string!r}, but the tip is {gap * 1000:.1f} mm from the point"


def test_action_goal_canceled():
    """4 cm along y over 8 s, canceled 2 s in with the action's cancel: the cancel response
    lists the goal, the result is CANCELED, the tip comes to rest (< 1 mm in 1 s) within 3 s of
    the cancel, and it does not go on towards the point."""
    with action_node() as (c, ee, act, start):
        p0 = pos(start)
        s = act.send(goal_of([(8.0, shifted(start, dy=0.04))]))
        time.sleep(2.0)
        assert not s.result_future.done(), outcome(*act.result(s, 1))
        moved = distance(position(ee[-1][1]), p0)
        assert moved > 0.001, f"the tip moved {moved * 1000:.2f} mm in the goal's first 2 s"
        t_cancel = time.time()
        r = future_result(s.handle.cancel_goal_async(), 10, "the cancel response")
        ids = [bytes(g.goal_id.uuid) for g in r.goals_canceling]
        assert r.return_code == 0 and bytes(s.handle.goal_id.uuid) in ids, (r.return_code, ids)
        status, res = act.result(s, 10)
        assert status == GoalStatus.STATUS_CANCELED, outcome(status, res)

        def rested():
            t_last = ee[-1][0]
            return t_last >= t_cancel + 1.0 and distance(at(ee, t_last), at(ee, t_last - 1.0)) < 0.001 and t_last
        t_rest = wait(rested, 4.0, "the tip at rest after the cancel")
        a = position(ee[-1][1])
        time.sleep(1.0)
        b = position(ee[-1][1])
        print(f"    action canceled: result {(s.ended_at - t_cancel) * 1000:.0f} ms after the cancel; at rest "
              f"{t_rest - t_cancel:.1f} s after it, {distance(b, p0) * 1000:.1f} mm from the start "
              f"({moved * 1000:.1f} mm at the cancel)")
        assert t_rest - t_cancel <= 3.0 + 0.2, f"at rest only {t_rest - t_cancel:.1f} s after the cancel"
        assert distance(a, b) < 0.001, distance(a, b)
        assert distance(b, p0) < 0.02, f"the tip went on to {distance(b, p0) * 1000:.1f} mm from the start"


def test_action_goal_aborted_by_a_new_goal():
    """Goal A (4 cm along y over 8 s) runs 1 s; goal B (2 cm up from the start in 2.5 s, the tip
    link named as controlled_frame) takes over: A is ABORTED with INVALID_GOAL and "a new goal
    took over" (as ros2_controllers) as B starts, B SUCCEEDED and the tip ends at B's point."""
    with action_node() as (c, ee, act, start):
        a = act.send(goal_of([(8.0, shifted(start, dy=0.04))]))
        time.sleep(1.0)
        assert not a.result_future.done(), outcome(*act.result(a, 1))
        b_point = shifted(start, dz=0.02)
        b = act.send(goal_of([(2.5, b_point)], frame_id=BASE, controlled_frame=TIP))
        status, res = act.result(a, 10)
        print(f"    goal A: {outcome(status, res)}, {(a.ended_at - b.accepted_at) * 1000:.0f} ms after B was accepted")
        assert status == GoalStatus.STATUS_ABORTED and res.error_code == Result.INVALID_GOAL, outcome(status, res)
        assert "a new goal took over" in res.error_string, res.error_string
        assert a.ended_at - b.accepted_at < 3.0, "A ended long after B started"
        status, res = act.result(b, 20)
        assert status == GoalStatus.STATUS_SUCCEEDED and res.error_code == Result.SUCCESSFUL, outcome(status, res)
        assert a.ended_at <= b.ended_at
        time.sleep(0.5)
        off = distance(position(ee[-1][1]), pos(b_point))
        print(f"    goal B: SUCCEEDED after {b.ended_at - b.accepted_at:.1f} s, the tip {off * 1000:.2f} mm from its point")
        assert off < 0.003, f"the tip is {off * 1000:.2f} mm from B's point"


def test_action_refusals_name_the_point_and_field():
    """Against one node, each refusal an accepted goal aborted at once (< 2 s) with its code:
    a zero quaternion at points[1], a header 10 s old, no points, an unknown controlled_frame,
    a segment ten times too fast, a posture naming a joint the chain does not have. The arm does
    not move; a good goal then still succeeds (with a posture for joint 3)."""
    with action_node() as (c, ee, act, start):
        p0 = pos(start)
        zero_q = shifted(start, dy=0.02)
        zero_q.orientation.x = zero_q.orientation.y = zero_q.orientation.z = zero_q.orientation.w = 0.0
        old = (c.node.get_clock().now() - RosDuration(seconds=10)).to_msg()
        one = [(2.0, shifted(start, dy=0.01))]
        cases = [
            ("zero quaternion at points[1]", goal_of([(1.5, shifted(start, dy=0.01)), (3.0, zero_q)]),
             Result.INVALID_GOAL, ["points[1]", "zero quaternion"]),
            ("header.stamp 10 s old", goal_of(one, stamp=old), Result.OLD_HEADER_TIMESTAMP, []),
            ("no points", goal_of([]), Result.INVALID_GOAL, ["empty"]),
            ("controlled_frame camera_link", goal_of(one, controlled_frame="camera_link"),
             Result.INVALID_GOAL, ["camera_link"]),
            ("10 cm in 0.2 s", goal_of([(0.2, shifted(start, dy=0.10))]), Result.INVALID_GOAL, ["segment"]),
            ("posture of an unknown joint", with_posture(goal_of(one), ["elbow_joint"], [1.0]),
             Result.INVALID_POSTURE, ["points[0].posture", "elbow_joint", "j2s7s300_joint_1"]),
        ]
        for what, goal, code, words in cases:
            s = act.send(goal)
            status, res = act.result(s, 10)
            print(f"    {what}: {outcome(status, res)}")
            assert status == GoalStatus.STATUS_ABORTED and res.error_code == code, (what, outcome(status, res))
            assert res.error_string, (what, "no error_string")
            assert all(w in res.error_string for w in words), (what, words, res.error_string)
            assert s.ended_at - s.accepted_at < 2.0, (what, f"aborted {s.ended_at - s.accepted_at:.1f} s after acceptance")
        time.sleep(0.5)
        still = distance(position(ee[-1][1]), p0)
        assert still < 0.001, f"the refused goals moved the tip {still * 1000:.2f} mm"
        s = act.send(with_posture(goal_of([(1.5, shifted(start, dy=0.01))]), ["j2s7s300_joint_3"], [0.1]))
        status, res = act.result(s, 15)
        assert status == GoalStatus.STATUS_SUCCEEDED and res.error_code == Result.SUCCESSFUL, \
            ("a good goal after the refusals", outcome(status, res))


# --- a twist in the tool frame -----------------------------------------------------------------

def test_twist_in_the_tool_frame_from_rclpy():
    """robot.tool: {name: tool_tcp, xyz: [0, 0, 0.10]}: ~/ee_pose is the tool's pose (10 cm out
    along the end effector's z from where the default configuration's ~/ee_pose has it, at the
    same Home, same orientation); a twist in tool_tcp (2 cm/s along its x for 2 s at 50 Hz)
    moves it 4 cm +- 1 cm along the tool's own x, < 5 mm across, the orientation held, and it
    is at rest once the twists stop."""
    d = DOMAINS.next()
    tmp = tempfile.mkdtemp(prefix="setik-tool-")
    with open(os.path.join(ROOT, "config", "jaco2_default.yaml")) as f:
        text = f.read()
    text = text.replace("../urdf/", os.path.join(ROOT, "urdf") + "/")
    tip_line = "  tip: j2s7s300_end_effector\n"
    assert tip_line in text and "  tool:" not in text
    text = text.replace(tip_line, tip_line + "  tool: {name: tool_tcp, xyz: [0, 0, 0.10], rpy: [0, 0, 0]}\n", 1)
    cfg = os.path.join(tmp, "with_tool.yaml")
    with open(cfg, "w") as f:
        f.write(text)
    loop = setik(d, "loopback")
    node = None
    try:
        with Client(d) as c:
            ee = stamped(c, PoseStamped, EE_POSE)
            events = c.collect(String, "/ik_controller/events")
            # The end effector at Home, from the default configuration (idle: the arm holds).
            node = setik(d, "run")
            wait(lambda: ee, 30, "ee_pose of the default configuration")
            time.sleep(0.3)
            flange = copy.deepcopy(ee[-1][1].pose)
            assert node.stop() == 0
            time.sleep(0.5)
            n = len(ee)
            node = setik(d, "run", cfg)
            wait(lambda: len(ee) > n, 30, "ee_pose with the tool")
            time.sleep(0.5)
            tool = copy.deepcopy(ee[-1][1].pose)
            o = flange.orientation
            out = rotate((o.x, o.y, o.z, o.w), (0.0, 0.0, 0.10))
            want = tuple(p + v for p, v in zip(pos(flange), out))
            print(f"    tool_tcp on ~/ee_pose: {distance(pos(tool), want) * 1000:.3f} mm from 10 cm along the end effector's z")
            assert distance(pos(tool), want) < 0.001, (pos(tool), want)
            assert quat_angle(tool.orientation, flange.orientation) < 1e-3, (tool.orientation, flange.orientation)

            twist = c.node.create_publisher(TwistStamped, "/ik_controller/delta_twist_cmds", 10)
            wait_matched(twist, "the node's ~/delta_twist_cmds subscription")
            start = copy.deepcopy(ee[-1][1].pose)
            q = start.orientation
            axis = rotate((q.x, q.y, q.z, q.w), (1.0, 0.0, 0.0))
            m = TwistStamped()
            m.header.frame_id = "tool_tcp"
            m.twist.linear.x = 0.02
            stream(c, twist, m, 2.0, 0.02)
            time.sleep(0.6 + 0.15)
            a = position(ee[-1][1])
            time.sleep(0.5)
            b = ee[-1][1]
            move = [y - x for x, y in zip(pos(start), position(b))]
            along = sum(u * v for u, v in zip(move, axis))
            across = max(0.0, sum(u * u for u in move) - along * along) ** 0.5
            turned = quat_angle(b.pose.orientation, start.orientation)
            print(f"    twist in tool_tcp over rclpy: {along * 100:.2f} cm along the tool's x, {across * 1000:.1f} mm across, "
                  f"turned {math.degrees(turned):.2f} deg; {distance(a, position(b)) * 1000:.3f} mm in 0.5 s once stopped")
            assert 0.03 < along < 0.05 and across < 0.005, (move, axis)
            assert turned < 0.03, f"the tool turned {turned:.3f} rad under a twist with no angular part"
            assert distance(a, position(b)) < 0.5e-3, distance(a, position(b))
            assert any(e.data.startswith("servo_started mode=twist") for e in events), [e.data for e in events]
    finally:
        if node is not None:
            assert node.stop() == 0
        assert loop.stop() == 0


def test_action_goal_held_by_pause_until_resume():
    """A goal 3 cm along y over 4 s, ~/pause 1.5 s in: the goal stays EXECUTING (no result),
    feedback goes on while paused, and the tip comes to rest; after ~/resume it goes on and
    succeeds, later than its 4 s by about the pause."""
    from std_srvs.srv import Trigger
    from rclpy_peer import call
    with action_node() as (c, ee, act, start):
        pause = c.node.create_client(Trigger, "/ik_controller/pause")
        resume = c.node.create_client(Trigger, "/ik_controller/resume")
        s = act.send(goal_of([(4.0, shifted(start, dy=0.03))]))
        time.sleep(1.5)
        assert call(c, pause).success
        time.sleep(1.5)
        n = len(s.feedback)
        a = position(ee[-1][1])
        time.sleep(1.0)
        b = position(ee[-1][1])
        held = distance(a, b)
        fed = len(s.feedback) - n
        assert not s.result_future.done(), outcome(*act.result(s, 1))
        assert fed >= 5, f"{fed} feedbacks in 1 s while paused"
        assert held < 0.5e-3, f"the tip moved {held * 1000:.2f} mm in 1 s while paused"
        assert call(c, resume).success
        status, res = act.result(s, 15)
        took = s.ended_at - s.accepted_at
        print(f"    paused goal: {fed} feedbacks in 1 s while paused, the tip {held * 1000:.3f} mm from rest; "
              f"{outcome(status, res)} {took:.1f} s after acceptance")
        assert status == GoalStatus.STATUS_SUCCEEDED and res.error_code == Result.SUCCESSFUL, outcome(status, res)
        assert took > 4.0 + 2.0, f"succeeded {took:.1f} s after acceptance: the pause did not hold it"


def test_a_held_twist_in_a_turning_frame_follows_the_frame():
    """A frame `rotor` on /tf (dynamic, 50 Hz) turning about the base's z at 90 deg/s, and ONE
    twist along rotor's x (2 cm/s), held for incoming_command_timeout = 3 s: the node turns the
    held command with the frame at its status rate (the twist was resolved at arrival only, it
    would go on along the base's x). Over the last second (the frame then at 180-270 deg) the
    tip moves towards the base's -x/-y quadrant, not along +x."""
    d = DOMAINS.next()
    loop = setik(d, "loopback")
    node = setik(d, "run", "--ros-args", "-p", "incoming_command_timeout:=3.0")
    try:
        with Client(d) as c:
            ee = stamped(c, PoseStamped, EE_POSE)
            wait(lambda: ee, 30, "ee_pose")
            tf = c.node.create_publisher(TFMessage, "/tf", 100)
            twist = c.node.create_publisher(TwistStamped, "/ik_controller/delta_twist_cmds", 10)
            wait_matched(twist, "the node's ~/delta_twist_cmds subscription")
            rate = math.radians(90.0)

            def rotor(angle):
                t = TransformStamped()
                t.header.stamp = c.node.get_clock().now().to_msg()
                t.header.frame_id = BASE
                t.child_frame_id = "rotor"
                t.transform.rotation.z, t.transform.rotation.w = math.sin(angle / 2), math.cos(angle / 2)
                return TFMessage(transforms=[t])

            for _ in range(25):
                tf.publish(rotor(0.0))
                time.sleep(0.02)
            m = TwistStamped()
            m.header.frame_id = "rotor"
            m.twist.linear.x = 0.02
            t0 = time.time()
            twist.publish(m)
            samples = []
            while time.time() < t0 + 3.0:
                tf.publish(rotor(rate * (time.time() - t0)))
                samples.append((time.time() - t0, position(ee[-1][1])))
                time.sleep(0.02)
            first = [p for t, p in samples if 0.3 < t < 0.8]
            last = [p for t, p in samples if 2.1 < t < 2.9]
            early = [b - a for a, b in zip(first[0], first[-1])]
            late = [b - a for a, b in zip(last[0], last[-1])]
            print(f"    held twist in a turning frame: 0.3-0.8 s moved ({early[0] * 1000:+.1f}, {early[1] * 1000:+.1f}) mm, "
                  f"2.1-2.9 s ({late[0] * 1000:+.1f}, {late[1] * 1000:+.1f}) mm in base x, y")
            # Early the frame is near 0-70 deg: mostly +x, some +y. Late it is past 180 deg: -x.
            assert early[0] > 0.002, early
            assert late[0] < -0.002 and abs(late[0]) > 0.5 * abs(late[1]), late
    finally:
        assert node.stop() == 0
        assert loop.stop() == 0


__all__ = [n for n in list(globals()) if n.startswith("test_")]

if __name__ == "__main__":
    print(f"rclpy on {rclpy.utilities.get_rmw_implementation_identifier()}", flush=True)
    sys.exit(run_tests({n: globals()[n] for n in __all__}))
