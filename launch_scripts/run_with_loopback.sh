#!/usr/bin/env bash
# The controller node and the kinematic loopback (no robot), on one machine.
#   launch_scripts/run_with_loopback.sh [CONFIG]
# ROS_DOMAIN_ID is set explicitly (default 42) so that this never talks to an arm on domain 0;
# ROS_LOCALHOST_ONLY=1 keeps the traffic on this machine. Ctrl-C stops both (zero command first).
# Then, from another terminal with the same ROS_DOMAIN_ID:
#   python3 launch_scripts/publish_waypoints.py config/case1_square.yaml
#   python3 launch_scripts/print_events.py
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}" ROS_LOCALHOST_ONLY="${ROS_LOCALHOST_ONLY:-1}"
# SETIK_BIN: a binary already built (the tests' own); else this checkout's, built now.
bin="${SETIK_BIN:-}"
if [ -z "$bin" ]; then cargo build --release --quiet; bin=./target/release/setik; fi
"$bin" loopback ${1:+"$1"} &
loop=$!
# (Ctrl-C reaches the loopback too; then there is nothing left to stop, which is no error.)
trap 'kill -INT $loop 2>/dev/null || true; wait $loop 2>/dev/null || true' EXIT
status=0
"$bin" run ${1:+"$1"} || status=$?
exit $status
