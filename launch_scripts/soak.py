#!/usr/bin/env python3
"""Soak: the node and the kinematic loopback for a long run against a real ROS 2 client (rclpy),
with a path every 10 s and a parameter change every 5 s, next to a bare deadline loop
(`setik sleep-bench`) run at the same time as the reference for overruns.

    python3 launch_scripts/soak.py [--seconds 3600] [--rate-hz 1000] [--strict]

(on this project's machines: under ../shared/netns-run, with the rclpy venv's python, as
tests/run.sh runs its 2-minute smoke version.)

It prints, and writes to --out (JSON): the node's resident memory after warm-up and at the end,
the largest gap between commands as the loopback received them, the node's and the bare loop's
overruns, the paths sent and done, the parameter changes accepted. It fails (exit 1) when the node
dies, a path is not done, a parameter change is refused, or the RSS exceeds --max-rss-mb; with
--strict also on the soak's goals: RSS growth after warm-up over 1 MB, a command gap over 3
periods, more overruns than the bare loop.
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, ".."))
sys.path.insert(0, HERE)
import setik_common  # noqa: E402
import setik_rclpy  # noqa: E402

import rclpy  # noqa: E402
from geometry_msgs.msg import Pose, PoseArray, PoseStamped  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from std_msgs.msg import String  # noqa: E402

BIN = os.environ.get("SETIK_BIN", os.path.join(ROOT, "target", "release", "setik"))


def config_at(rate_hz, folder):
    text = open(os.path.join(ROOT, "config", "jaco2_default.yaml")).read()
    text = text.replace("../urdf/", os.path.join(ROOT, "urdf") + "/")
    lines = [f"  rate_hz: {rate_hz:g}" if ln.startswith("  rate_hz:") else ln for ln in text.splitlines()]
    path = os.path.join(folder, f"soak_{rate_hz:g}.yaml")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return path


def soak(args):
    folder = tempfile.mkdtemp(prefix="setik_soak_")
    cfg = config_at(args.rate_hz, folder)
    env = dict(os.environ, SETIK_STATS_JSON=os.path.join(folder, "node.json"),
               SETIK_LOOPBACK_STATS_JSON=os.path.join(folder, "loopback.json"))
    log = lambda name: open(os.path.join(folder, name), "w")  # noqa: E731
    if args.realtime:
        text = open(cfg).read()
        with open(cfg, "w") as f:
            f.write(setik_common.with_node_keys(text, "  thread_priority: 50\n"))
    loop = subprocess.Popen([BIN, "loopback", cfg], env=env, stdout=log("loopback.log"), stderr=subprocess.STDOUT)
    node = subprocess.Popen([BIN, "run", cfg], env=env, stdout=log("node.log"), stderr=subprocess.STDOUT)
    procs = [loop, node]
    bare = spin = None
    try:
        rclpy_node = rclpy.create_node("setik_soak")
        events = []
        rclpy_node.create_subscription(String, "/ik_controller/events", lambda m: events.append(m.data), 100)
        start_pose = setik_rclpy.wait_for_message(rclpy_node, PoseStamped, "/ik_controller/ee_pose", 30, "setik run")
        path_pub = rclpy_node.create_publisher(PoseArray, "/ik_controller/path", 10)
        setik_rclpy.wait_for_subscribers(rclpy_node, path_pub, 30, "setik run")
        params = AsyncParameterClient(rclpy_node, "ik_controller")
        # From here on one thread spins (rclpy's global executor): replies and events arrive
        # while this one paces the run.
        spin = threading.Thread(target=setik_rclpy.spin_until_shutdown, args=(rclpy_node,))
        spin.start()
        if not params.wait_for_services(timeout_sec=30):
            raise setik_rclpy.SetikScriptError("the node's parameter services are not there")
        # The bare loop, for the same time, on the same machine.
        bare = subprocess.Popen([BIN, "sleep-bench", "--config", cfg, "--rate-hz", f"{args.rate_hz:g}", "--seconds", f"{args.seconds:g}",
                                 "--json"], stdout=subprocess.PIPE, text=True)
        procs.append(bare)

        def path_msg(k):
            # There and back, 3 cm along y or z in turn: done well within the 10 s to the next.
            p0 = start_pose.pose
            msg = PoseArray()
            msg.header.frame_id = "j2s7s300_link_base"
            for dy, dz in ((0.03, 0.0), (0.0, 0.0)) if k % 2 == 0 else ((0.0, 0.03), (0.0, 0.0)):
                p = Pose()
                p.position.x, p.position.y, p.position.z = p0.position.x, p0.position.y + dy, p0.position.z + dz
                p.orientation = p0.orientation
                msg.poses.append(p)
            return msg

        t0 = time.monotonic()
        rss = []  # (t, MB)
        sent = sets_ok = sets_failed = 0
        refusals = []
        k = 0
        while True:
            t = time.monotonic() - t0
            if t >= args.seconds:
                break
            if node.poll() is not None or loop.poll() is not None:
                raise setik_rclpy.SetikScriptError(f"a process died: node {node.poll()}, loopback {loop.poll()}")
            if k % 2 == 0:
                # Every 10 s; each must be done before the next replaces it.
                path_pub.publish(path_msg(k // 2))
                sent += 1
            damping = 0.05 if k % 2 == 0 else 0.04
            result = setik_rclpy.wait_future(params.set_parameters([Parameter("damping", value=damping)]), 5)
            if result is not None and result.results[0].successful:
                sets_ok += 1
            else:
                sets_failed += 1
                refusals.append(result.results[0].reason if result else "no reply in 5 s")
            rss.append((t, setik_rclpy.rss_mb(node.pid)))
            k += 1
            while time.monotonic() - t0 < 5.0 * k and time.monotonic() - t0 < args.seconds:
                time.sleep(0.05)
        time.sleep(8.0)  # the last path finishes
        done = sum(1 for e in events if e.startswith("path_done"))
        rss.append((time.monotonic() - t0, setik_rclpy.rss_mb(node.pid)))
    finally:
        rclpy.try_shutdown()
        if spin is not None:
            spin.join(timeout=10)
        for p in (node, loop):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = [p.wait(timeout=20) for p in (node, loop)]
        if bare is not None:
            bare_out = bare.communicate(timeout=args.seconds + 60)[0]
        for p in procs:
            if p.poll() is None:
                p.kill()
    n = json.load(open(os.path.join(folder, "node.json")))
    lb = json.load(open(os.path.join(folder, "loopback.json")))
    b = json.loads(bare_out)
    warm = [m for t, m in rss if t >= args.warmup]
    report = {
        "seconds": args.seconds,
        "rate_hz": args.rate_hz,
        "exit_codes": {"node": codes[0], "loopback": codes[1]},
        "rss_mb": {"first": rss[0][1], "after_warmup": warm[0] if warm else None, "end": rss[-1][1],
                   "max": max(m for _, m in rss), "growth_after_warmup": (warm[-1] - warm[0]) if warm else None,
                   # Every 5 s: whether it levels off.
                   "series": [[round(t, 1), round(m, 3)] for t, m in rss]},
        "paths": {"sent": sent, "done": done},
        "parameter_sets": {"accepted": sets_ok, "refused": sets_failed, "reasons": refusals[:5]},
        "command_gaps_us": lb["command_gaps"], "gap_limit_us": lb["gap_limit_us"],
        "gaps_over_3_periods": lb["gaps_over_limit"],
        "overruns": {"node": n["overruns"], "bare_loop": b["overruns"]},
        "node_lateness_us": n["loop_lateness"], "bare_lateness_us": b["lateness"],
        "node_cpu_percent": n["cpu_percent"],
    }
    print(json.dumps(report, indent=1))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(report, f, indent=1)
    failures = []
    if codes != [0, 0]:
        failures.append(f"exit codes {codes}")
    if done < sent:
        failures.append(f"{sent - done} of {sent} paths not done")
    if sets_failed:
        failures.append(f"{sets_failed} parameter changes refused or unanswered: {refusals[:3]}")
    if report["rss_mb"]["max"] > args.max_rss_mb:
        failures.append(f"RSS {report['rss_mb']['max']:.1f} MB over {args.max_rss_mb} MB")
    if args.strict:
        g = report["rss_mb"]["growth_after_warmup"]
        if g is None or g > 1.0:
            failures.append(f"RSS growth after warm-up {g} MB (goal ≤ 1 MB)")
        if report["gaps_over_3_periods"]:
            failures.append(f"{report['gaps_over_3_periods']} command gaps over 3 periods "
                            f"(max {lb['command_gaps']['max_us']:.0f} µs)")
        if n["overruns"] > b["overruns"]:
            failures.append(f"node overruns {n['overruns']} > bare loop's {b['overruns']}")
    if failures:
        raise setik_rclpy.SetikScriptError("soak failed: " + "; ".join(failures))
    print(f"soak passed: {args.seconds:g} s at {args.rate_hz:g} Hz, {done} paths, {sets_ok} parameter changes")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3600.0)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--warmup", type=float, default=120.0, help="seconds before the RSS baseline (default 120)")
    ap.add_argument("--max-rss-mb", type=float, default=40.0)
    ap.add_argument("--strict", action="store_true", help="also fail on the soak goals (RSS growth, gaps, overruns)")
    ap.add_argument("--out", help="write the report (JSON) here")
    ap.add_argument("--realtime", action="store_true",
                    help="the node's real-time settings (thread_priority: 50) for the node and the bare loop")
    args = ap.parse_args()
    if not os.path.exists(BIN):
        sys.exit(f"error: no setik binary at {BIN}: cargo build --release")
    setik_rclpy.main(lambda: soak(args))


if __name__ == "__main__":
    main()
