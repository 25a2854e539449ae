#!/usr/bin/env bash
# Performance of the node (issue 4): loop lateness next to a bare absolute-deadline sleep loop
# run at the same time, compute-to-publish and state-to-command latency, CPU and resident memory,
# at 100 Hz and 1 kHz, with the kinematic loopback closing the loop and the case-1 square sent.
# Then, with the node stopped, the floor of its CPU: the same loop, hand-off and command
# publisher with nothing solved (`setik sleep-bench --publish`), to the same loopback; and the
# same publishing straight from the loop (`--from-loop`, which the node must not do).
#   launch_scripts/bench_node.sh [SECONDS]        (on this project's machines: under ../shared/netns-run)
#   LOOPBACK_ARGS=--reliable-commands launch_scripts/bench_node.sh
#     the loopback subscribes to the commands reliably, as ros2_control's controllers do
#   NODE_YAML='  thread_priority: 50\n  cpu_affinity: [1]' launch_scripts/bench_node.sh
#     lines of the node: section (real-time settings); the bare loop and the floor use them too
#   PEER_PY=PYTHON launch_scripts/bench_node.sh
#     the Python with cyclonedds that sends the square (default: target/peer-venv, which
#     `bash tests/run.sh` creates)
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-20}"
peer_py="${PEER_PY:-target/peer-venv/bin/python}"
if ! "$peer_py" -c 'import cyclonedds' 2>/dev/null; then
  echo "bench_node.sh: $peer_py cannot import cyclonedds, which sends the square: run \`bash tests/run.sh\` once (it creates target/peer-venv), or set PEER_PY to a Python that has it" >&2
  exit 2
fi
# SETIK_BIN: a binary already built (the tests' own); else this checkout's, built now.
bin="${SETIK_BIN:-}"
if [ -z "$bin" ]; then cargo build --release --quiet; bin=./target/release/setik; fi
out=$(mktemp -d)
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-77}" ROS_LOCALHOST_ONLY=1
for rate in 100 1000; do
  cfg="$out/node_${rate}.yaml"
  sed -e "s#urdf: ../urdf/j2s7s300.urdf#urdf: $PWD/urdf/j2s7s300.urdf#" \
      -e "s#rate_hz: 100 .*#rate_hz: $rate#" config/jaco2_default.yaml > "$cfg"
  if [ -n "${NODE_YAML:-}" ]; then
    # Into the default's node: section (a YAML mapping may not repeat the key).
    python3 -c 'import sys; sys.path.insert(0, "launch_scripts"); import setik_common as c
p = sys.argv[1]; t = open(p).read(); open(p, "w").write(c.with_node_keys(t, sys.argv[2]))' "$cfg" "$(printf '%b' "$NODE_YAML")"
  fi
  $bin loopback "$cfg" ${LOOPBACK_ARGS:-} > "$out/loop_$rate.log" 2>&1 &
  lb=$!
  # A failing run (set -e) must not leave the loopback or the node behind.
  trap 'kill $lb ${node:-} 2>/dev/null || true' EXIT
  SETIK_STATS_JSON="$out/node_$rate.json" $bin run "$cfg" > "$out/node_$rate.log" 2>&1 &
  node=$!
  sleep 2
  "$peer_py" - "$secs" <<'PY' &
import sys, time, os
sys.path.insert(0, "tests/peer")
from interop import Peer, M, take_until, RELIABLE
d = int(os.environ["ROS_DOMAIN_ID"])
peer = Peer(d)
ee = peer.reader("/ik_controller/ee_pose", M.PoseStamped)
path = peer.writer("/ik_controller/path", M.PoseArray)
start = take_until(ee, lambda s: True, 10)
if start is None:
    sys.exit("bench_node.sh: no ~/ee_pose from the node in 10 s")
else:
    p = start.pose.position
    poses = []
    for dy, dz in [(0.15, 0), (0.15, 0.15), (0, 0.15), (0, 0)]:
        q = M.Pose(position=M.Point(p.x, p.y + dy, p.z + dz), orientation=start.pose.orientation)
        poses.append(q)
    for _ in range(3):
        path.write(M.PoseArray(header=M.Header(frame_id="j2s7s300_link_base"), poses=poses))
        time.sleep(0.5)
time.sleep(float(sys.argv[1]))
PY
  peer=$!
  $bin sleep-bench --config "$cfg" --rate-hz "$rate" --seconds "$secs" --json > "$out/bare_$rate.json"
  # The square must have gone out, or the figures are an idle node's.
  wait $peer
  kill -INT $node; wait $node || true
  $bin sleep-bench --publish --config "$cfg" --rate-hz "$rate" --seconds "$secs" --json > "$out/floor_$rate.json"
  $bin sleep-bench --publish --from-loop --config "$cfg" --rate-hz "$rate" --seconds "$secs" --json > "$out/direct_$rate.json"
  kill -INT $lb; wait $lb || true
done
python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
print(f"{'rate':>6} | {'loop lateness p50/p99/p99.9 [µs]':>34} | {'bare loop p50/p99/p99.9 [µs]':>30} | {'compute→publish p50/p99 [µs]':>28} | {'state→command p50/p99 [µs]':>27} | {'CPU %':>6} | {'floor CPU % (from loop)':>23} | {'RSS MB':>6}")
for rate in (100, 1000):
    n = json.load(open(f"{out}/node_{rate}.json"))
    b = json.load(open(f"{out}/bare_{rate}.json"))["lateness"]
    floor = json.load(open(f"{out}/floor_{rate}.json"))["cpu_percent"]
    direct = json.load(open(f"{out}/direct_{rate}.json"))["cpu_percent"]
    l, c, s = n["loop_lateness"], n["compute_to_publish"], n["state_to_command"]
    print(f"{rate:>6} | {l['p50_us']:>10.0f} {l['p99_us']:>10.0f} {l['p999_us']:>10.0f}   | {b['p50_us']:>8.0f} {b['p99_us']:>9.0f} {b['p999_us']:>9.0f}   | {c['p50_us']:>12.0f} {c['p99_us']:>12.0f}   | {s['p50_us']:>11.0f} {s['p99_us']:>11.0f}   | {n['cpu_percent']:>6.1f} | {floor:>11.1f} ({direct:>4.1f})       | {n['rss_peak_mb']:>6.1f}")
PY
