"""rclpy helpers shared by the scripts in launch_scripts/: what every script that talks to the
setik node has to get right on a real ROS 2 client (rclpy Jazzy, rmw_fastrtps_cpp by default).

- Ctrl-C: Jazzy's rclpy installs its own SIGINT handler, which shuts the context down. `spin()`
  then raises KeyboardInterrupt or ExternalShutdownException, and a later `rclpy.shutdown()`
  raises RCLError ("rcl_shutdown already called"). `main()` below catches both, and shuts down
  with `try_shutdown()`, so Ctrl-C exits 0 with no traceback.
- Discovery: a publisher used right after it is created loses what it sends until the node's
  subscription has matched it (durability is volatile). `wait_for_subscribers()` waits for the
  match, with a timeout and an error that says what to check.
- Discovery is not symmetric: this side counts the node's subscription as matched as soon as it
  has the node's announcement, while the node may not yet have this new publisher's. A sample
  sent in that gap is dropped by the node's reader (a writer it does not know), and the reliable
  writer repeats it only at its next heartbeat: 3 s later with Fast DDS's default. Measured over
  rclpy → setik: a path sent right at the match reached the node 3 s late in 3 of 4 runs, and on
  time in 5 of 5 with the settle. `wait_for_subscribers()` settles DISCOVERY_SETTLE_S
  after the match.
"""

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException


class SetikScriptError(RuntimeError):
    """A script could not do its job; the message says what was missing and what to check."""


# Time for the node to discover a publisher that has already matched its subscription [s] (see
# the module docs).
DISCOVERY_SETTLE_S = 0.5


def _spin_until(node, ready, timeout_s, missing, what, settle=True):
    """Spin `node` until `ready()`, then (`settle`) DISCOVERY_SETTLE_S more, so that the peer
    has matched us too; else raise SetikScriptError saying what is `missing`."""
    end = time.monotonic() + timeout_s
    while not ready():
        if time.monotonic() > end or not rclpy.ok():
            raise SetikScriptError(
                f"{missing} after {timeout_s:g} s: is {what} running, "
                "on the same ROS_DOMAIN_ID and discovery range?"
            )
        rclpy.spin_once(node, timeout_sec=0.05)
    settled = time.monotonic() + (DISCOVERY_SETTLE_S if settle else 0.0)
    while time.monotonic() < settled and rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.05)


def wait_for_subscribers(node, publisher, timeout_s, what):
    """Spin `node` until `publisher` has a matched subscription, then DISCOVERY_SETTLE_S more,
    else raise SetikScriptError."""
    _spin_until(
        node,
        lambda: publisher.get_subscription_count() > 0,
        timeout_s,
        f"no subscriber on {publisher.topic_name}",
        what,
    )


def wait_for_action_server(node, client, timeout_s, what):
    """Spin `node` until the action `client` sees its server, then DISCOVERY_SETTLE_S more (so
    that the server knows where to send the goal's response and feedback), else raise
    SetikScriptError. A goal sent before that is lost."""
    _spin_until(
        node,
        client.server_is_ready,
        timeout_s,
        f"no action server {client._action_name}",
        what,
    )


def wait_for_message(node, msg_type, topic, timeout_s, what, qos=10):
    """The first message on `topic` (spinning `node`), else raise SetikScriptError."""
    got = []
    sub = node.create_subscription(msg_type, topic, got.append, qos)
    try:
        _spin_until(node, lambda: bool(got), timeout_s, f"nothing on {topic}", what, settle=False)
        return got[0]
    finally:
        node.destroy_subscription(sub)


def spin_until_shutdown(node):
    """rclpy.spin(node) on a thread of its own, until the context is shut down; join that thread
    after try_shutdown() so that the process does not exit under it."""
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def wait_future(future, timeout_s):
    """The result of an rclpy future being completed by another thread's spin, or None after
    `timeout_s`."""
    end = time.monotonic() + timeout_s
    while not future.done() and time.monotonic() < end:
        time.sleep(0.005)
    return future.result() if future.done() else None


def rss_mb(pid):
    """Resident memory of process `pid` [MB], from /proc (Linux)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main(body):
    """Run body() inside rclpy.init()/try_shutdown(); exit 0 on Ctrl-C, 1 with the message on a
    SetikScriptError (no traceback: the message is the whole story)."""
    rclpy.init()
    status = 0
    try:
        body()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SetikScriptError as e:
        print(f"error: {e}", file=sys.stderr)
        status = 1
    finally:
        rclpy.try_shutdown()
    sys.exit(status)
