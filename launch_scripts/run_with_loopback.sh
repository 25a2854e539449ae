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
cargo build --release --quiet
./target/release/setik loopback ${1:+"$1"} &
loop=$!
trap 'kill -INT $loop 2>/dev/null; wait $loop 2>/dev/null' EXIT
./target/release/setik run ${1:+"$1"}
