#!/usr/bin/env python3
"""Publish a setik waypoint file (config/README.md) to the controller with rclpy.

    python3 launch_scripts/publish_waypoints.py config/case1_square.yaml            # ~/path
    python3 launch_scripts/publish_waypoints.py config/case1_square.yaml --waypoint # ~/waypoint each

Waypoints without an orientation keep the orientation of the path at that point: the script
reads /ik_controller/ee_pose first. The file's speeds and holds are the node's business (its
node: section); this sends the poses. Logic shared with the test peer: setik_common.py.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import setik_common  # noqa: E402

import rclpy  # noqa: E402
from geometry_msgs.msg import Pose, PoseArray, PoseStamped  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--waypoint", action="store_true", help="append each as ~/waypoint instead of one ~/path")
    ap.add_argument("--node", default="/ik_controller")
    args = ap.parse_args()
    frame, waypoints = setik_common.load_waypoints(args.file)

    rclpy.init()
    node = rclpy.create_node("setik_publish_waypoints")
    current = {}
    node.create_subscription(PoseStamped, f"{args.node}/ee_pose", lambda m: current.setdefault("pose", m), 10)
    while "pose" not in current and rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.1)
    o = current["pose"].pose.orientation
    waypoints = setik_common.fill_orientation(waypoints, [o.x, o.y, o.z, o.w])

    def pose(p, q):
        m = Pose()
        m.position.x, m.position.y, m.position.z = p
        m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = q
        return m

    if args.waypoint:
        pub = node.create_publisher(PoseStamped, f"{args.node}/waypoint", 10)
        for p, q, _ in waypoints:
            msg = PoseStamped()
            msg.header.frame_id = frame
            msg.pose = pose(p, q)
            pub.publish(msg)
    else:
        pub = node.create_publisher(PoseArray, f"{args.node}/path", 10)
        msg = PoseArray()
        msg.header.frame_id = frame
        msg.poses = [pose(p, q) for p, q, _ in waypoints]
        pub.publish(msg)
    # Let the reliable writer deliver before exiting.
    for _ in range(10):
        rclpy.spin_once(node, timeout_sec=0.1)
    print(f"sent {len(waypoints)} waypoints from {args.file}")
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
