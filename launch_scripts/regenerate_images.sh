#!/usr/bin/env bash
# Regenerate the pictures docs/ shows, and the data beside each (CSV at fixed precision), from
# `setik reproduce`. tests/images.rs checks the committed data against what reproduce gives now
# (the PNG bytes depend on the platform's maths library, so they are not compared).
set -euo pipefail
cd "$(dirname "$0")/.."
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
cargo run --release --quiet -- reproduce --out "$out" > /dev/null
# docs/<name>.png and .csv  <-  reproduce's picture and the data it draws (the list is
# tests/images.rs's too)
while read -r name png csv; do
  cp "$out/$png" "docs/$name.png"
  cp "$out/$csv" "docs/$name.csv"
done <<'LIST'
joint4_braking braking/joint4.png braking/joint4.csv
case1_joints case1_joint_limits/joints.png case1_joint_limits/plot_data.csv
obstacle_sweep_scene obstacle_sweep/scene.png obstacle_sweep/scene.csv
obstacle_sweep_distances obstacle_sweep/distances.png obstacle_sweep/plot_data.csv
LIST
echo "docs/: joint4_braking, case1_joints, obstacle_sweep_scene, obstacle_sweep_distances (.png, .csv)"
