"""What both interoperability peers share (tests/peer/interop.py on Cyclone DDS, and
tests/peer/rclpy_peer.py on a real rclpy): the setik processes under test, one DDS domain per
test, and a runner whose last line is "N passed, M failed". No DDS import here, so each peer
brings its own stack.
"""

import os
import signal
import subprocess
import sys
import time
import traceback

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
BIN = os.environ.get("SETIK_BIN", os.path.join(ROOT, "target", "release", "setik"))
HOME = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88]
JOINTS = [f"j2s7s300_joint_{i}" for i in range(1, 8)]
FINGERS = [f"j2s7s300_joint_finger_{i}" for i in range(1, 4)] + [
    f"j2s7s300_joint_finger_tip_{i}" for i in range(1, 4)
]


class Domains:
    """A fresh DDS domain per test, so that no test sees another's leftovers. `base` keeps the
    two peers apart when they run at once."""

    def __init__(self, base):
        self.last = base + os.getpid() % 20

    def next(self):
        self.last += 1
        return self.last


class Setik:
    """A setik process on `domain`, its output in a log file, stopped with SIGINT."""

    def __init__(self, domain, *args, env=None, tag="interop"):
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_LOCALHOST_ONLY="1", **(env or {}))
        self.log = open(os.path.join("/tmp", f"setik_{tag}_{domain}_{args[0]}.log"), "w")
        self.proc = subprocess.Popen([BIN, *args], env=env, stdout=self.log, stderr=subprocess.STDOUT, cwd=ROOT)

    def output(self):
        self.log.flush()
        with open(self.log.name) as f:
            return f.read()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                return self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                return self.proc.wait()
        return self.proc.returncode


def rotate(q, v):
    """v rotated by the unit quaternion q = (x, y, z, w): v + w t + q_v × t, t = 2 q_v × v."""
    x, y, z, w = q
    t = (2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0]))
    return (v[0] + w * t[0] + y * t[2] - z * t[1],
            v[1] + w * t[1] + z * t[0] - x * t[2],
            v[2] + w * t[2] + x * t[1] - y * t[0])


def run_tests(namespace):
    """Run every test_* function of `namespace` (a module's globals()), report each, and return
    the exit status: 0 when all pass."""
    if not os.path.exists(BIN):
        print(f"setik binary not found at {BIN}: build with cargo build --release", file=sys.stderr)
        return 2
    only = os.environ.get("PEER_TESTS", "")
    tests = [(n, f) for n, f in sorted(namespace.items()) if n.startswith("test_") and callable(f)]
    if only:
        tests = [(n, f) for n, f in tests if any(o in n for o in only.split(","))]
    passed = failed = 0
    for name, f in tests:
        t0 = time.time()
        try:
            f()
            passed += 1
            print(f"test {name} ... ok ({time.time() - t0:.1f} s)", flush=True)
        except Exception:  # noqa: BLE001 - report every failure and continue
            failed += 1
            print(f"test {name} ... FAILED", flush=True)
            traceback.print_exc()
    print(f"{passed} passed, {failed} failed")
    return 0 if failed == 0 else 1
