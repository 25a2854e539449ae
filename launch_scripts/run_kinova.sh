#!/usr/bin/env bash
# The controller node against a real Jaco² through the kinova driver (j2s7s300_driver):
# state from /j2s7s300_driver/out/joint_state, commands to /j2s7s300_driver/in/joint_velocity
# (kinova_msgs/JointVelocity, deg/s, 100 Hz). Start the driver first, and its in/start service
# (commands are ignored while the arm is stopped). Ctrl-C publishes a zero command and exits.
#   ROS_DOMAIN_ID=<the driver's> launch_scripts/run_kinova.sh [CONFIG]
set -euo pipefail
cd "$(dirname "$0")/.."
: "${ROS_DOMAIN_ID:?set ROS_DOMAIN_ID to the domain of the kinova driver}"
cargo build --release --quiet
exec ./target/release/setik run "${1:-config/jaco2_kinova_driver.yaml}"
