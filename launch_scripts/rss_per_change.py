#!/usr/bin/env python3
"""Resident memory of `setik run` against the number of parameter changes: node + loopback at
the default 100 Hz, rclpy setting `damping` back and forth as fast as the node answers (about
18 changes a second here), RSS printed every 20 s. With --idle nothing is set.

    python3 launch_scripts/rss_per_change.py [--seconds 600] [--idle] [--ros-args ...]

(on this project's machines: under ../shared/netns-run with the rclpy venv's python.) docs/reliability.md's
"What grows" figures come from it: RSS grows with each sample the node publishes on a reliable
topic no reader acknowledges, up to RustDDS's 8192-sample backstop per writer, then stays.
"""

import argparse
import os
import signal
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import setik_rclpy  # noqa: E402

import rclpy  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

ROOT = os.path.abspath(os.path.join(HERE, ".."))
BIN = os.environ.get("SETIK_BIN", os.path.join(ROOT, "target", "release", "setik"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--idle", action="store_true", help="set no parameter: the baseline")
    args, ros_args = ap.parse_known_args()
    node = subprocess.Popen([BIN, "run", *ros_args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    loop = subprocess.Popen([BIN, "loopback"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    spin = None
    try:
        client = rclpy.create_node("setik_rss_per_change")
        params = AsyncParameterClient(client, "ik_controller")
        spin = threading.Thread(target=setik_rclpy.spin_until_shutdown, args=(client,))
        spin.start()
        if not params.wait_for_services(timeout_sec=30):
            sys.exit("error: the node's parameter services are not there")
        t0, changes, next_print = time.monotonic(), 0, 0.0
        print("seconds changes rss_mb", flush=True)
        while time.monotonic() - t0 < args.seconds:
            if args.idle:
                time.sleep(0.1)
            else:
                done = params.set_parameters([Parameter("damping", value=0.04 if changes % 2 else 0.05)])
                setik_rclpy.wait_future(done, 10)
                changes += 1
                time.sleep(0.05)
            if time.monotonic() - t0 >= next_print:
                print(f"{time.monotonic() - t0:.0f} {changes} {setik_rclpy.rss_mb(node.pid):.2f}", flush=True)
                next_print += 20.0
    finally:
        for p in (node, loop):
            p.send_signal(signal.SIGINT)
            p.wait(timeout=20)
        rclpy.try_shutdown()
        if spin is not None:
            spin.join(timeout=10)


if __name__ == "__main__":
    main()
