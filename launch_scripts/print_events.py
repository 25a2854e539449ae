#!/usr/bin/env python3
"""Print the controller's goal events (/ik_controller/events) as they come, with rclpy.

    python3 launch_scripts/print_events.py [--node /ik_controller]

Ctrl-C ends it with exit status 0.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import setik_common  # noqa: E402
import setik_rclpy  # noqa: E402

import rclpy  # noqa: E402
from std_msgs.msg import String  # noqa: E402


def listen(args):
    node = rclpy.create_node("setik_print_events")

    def show(msg):
        kind, fields = setik_common.parse_event(msg.data)
        print(kind, " ".join(f"{k}={v}" for k, v in fields.items()), flush=True)

    node.create_subscription(String, f"{args.node}/events", show, 10)
    print(f"listening on {args.node}/events", flush=True)
    rclpy.spin(node)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--node", default="/ik_controller")
    args = ap.parse_args()
    setik_rclpy.main(lambda: listen(args))


if __name__ == "__main__":
    main()
