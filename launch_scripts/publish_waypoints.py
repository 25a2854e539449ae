#!/usr/bin/env python3
"""Publish a setik waypoint file (config/README.md) to the controller with rclpy.

    python3 launch_scripts/publish_waypoints.py config/case1_square.yaml            # ~/path
    python3 launch_scripts/publish_waypoints.py config/case1_square.yaml --waypoint # ~/waypoint each

Waypoints without an orientation keep the orientation of the path at that point: the script
reads /ik_controller/ee_pose first. The file's speeds and holds are the node's business (its
node: section); this sends the poses. It waits until the node's subscription has matched before
it publishes, and until the node has acknowledged the messages before it exits, so nothing is
lost to discovery. Logic shared with the test peer: setik_common.py; with the other rclpy
scripts: setik_rclpy.py.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import setik_common  # noqa: E402
import setik_rclpy  # noqa: E402

import rclpy  # noqa: E402
from geometry_msgs.msg import Pose, PoseArray, PoseStamped  # noqa: E402
from rclpy.duration import Duration  # noqa: E402


def pose(p, q):
    m = Pose()
    m.position.x, m.position.y, m.position.z = p
    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = q
    return m


def send(args):
    try:
        frame, waypoints = setik_common.load_waypoints(args.file)
    except (OSError, setik_common.WaypointError) as e:
        raise setik_rclpy.SetikScriptError(f"{args.file}: {e}") from None
    node = rclpy.create_node("setik_publish_waypoints")
    what = f"the setik node {args.node}"
    current = setik_rclpy.wait_for_message(node, PoseStamped, f"{args.node}/ee_pose", args.timeout, what)
    o = current.pose.orientation
    waypoints = setik_common.fill_orientation(waypoints, [o.x, o.y, o.z, o.w])

    if args.waypoint:
        pub = node.create_publisher(PoseStamped, f"{args.node}/waypoint", 10)
        setik_rclpy.wait_for_subscribers(node, pub, args.timeout, what)
        for p, q, _ in waypoints:
            msg = PoseStamped()
            msg.header.frame_id = frame
            msg.pose = pose(p, q)
            pub.publish(msg)
    else:
        pub = node.create_publisher(PoseArray, f"{args.node}/path", 10)
        setik_rclpy.wait_for_subscribers(node, pub, args.timeout, what)
        msg = PoseArray()
        msg.header.frame_id = frame
        msg.poses = [pose(p, q) for p, q, _ in waypoints]
        pub.publish(msg)
    # Reliable QoS: return only once the node has acknowledged every message.
    if not pub.wait_for_all_acked(Duration(seconds=args.timeout)):
        raise setik_rclpy.SetikScriptError(f"{pub.topic_name}: not acknowledged within {args.timeout:g} s")
    print(f"sent {len(waypoints)} waypoints from {args.file}", flush=True)
    node.destroy_node()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--waypoint", action="store_true", help="append each as ~/waypoint instead of one ~/path")
    ap.add_argument("--node", default="/ik_controller")
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the node (default 10)")
    args = ap.parse_args()
    setik_rclpy.main(lambda: send(args))


if __name__ == "__main__":
    main()
