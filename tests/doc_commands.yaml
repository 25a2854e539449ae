# Every command in README.md, config/README.md and docs/, and how it is checked
# (tests/doc_commands.rs: how the commands are found, and what each key means).
# run: run by tests/doc_commands.rs ($SETIK the built binary, $OUT a fresh directory);
# test: FILE: TEXT, run by another test of `bash tests/run.sh`; needs: said beside it.

# --- the README's two commands, and the demo under this project's network namespace
- command: cargo run --release -- demo
  test: "tests/peer/rclpy_peer.py: def test_readme_main_command_demo_tracks_the_square"
- command: ../shared/netns-run ./target/release/setik demo
  test: "tests/peer/rclpy_peer.py: def test_readme_main_command_demo_tracks_the_square"
- command: bash tests/run.sh
  test: ".ci/run: bash tests/run.sh"
- command: cargo run --release -- check
  run: $SETIK check
- command: cargo run --release -- reproduce
  test: "tests/images.rs: .args([\"reproduce\", \"--no-plots\", \"--out\"])"

# --- driving it
- command: launch_scripts/run_with_loopback.sh
  run: set -m; ROS_DOMAIN_ID=93 launch_scripts/run_with_loopback.sh & sleep 8; kill -INT -$!; wait $!
  shortened: stopped after 8 s by a SIGINT to its process group, as Ctrl-C sends it; it must exit 0
- command: python3 launch_scripts/publish_waypoints.py config/case1_square.yaml
  test: "tests/peer/rclpy_peer.py: script(\"publish_waypoints.py\", \"config/case1_square.yaml\", domain=d)"
- command: ros2 topic echo /ik_controller/events
  needs: ROS 2 install
- command: "ros2 topic pub --once /ik_controller/waypoint geometry_msgs/msg/PoseStamped \"{header: {frame_id: j2s7s300_link_base}, pose: {position: {x: 0.2659, y: -0.0621, z: 0.5031}, orientation: {x: 0.6371, y: 0.335, z: 0.5178, w: 0.4623}}}\""
  needs: ROS 2 install
- command: ros2 service call /ik_controller/pause std_srvs/srv/Trigger
  needs: ROS 2 install
- command: ros2 param set /ik_controller tasks.ee_pose.gain 3.0
  needs: ROS 2 install
- command: ros2 param set /ik_controller hierarchy case1_joint_limits_opt.yaml
  needs: ROS 2 install
- command: "ros2 topic pub --once /ik_controller/obstacles visualization_msgs/msg/MarkerArray \"{markers: [{header: {frame_id: j2s7s300_link_base}, ns: scene, id: 1, type: 2, action: 0, pose: {position: {x: 0.45, y: -0.2, z: 0.5}, orientation: {w: 1.0}}, scale: {x: 0.08, y: 0.08, z: 0.08}}]}\""
  needs: ROS 2 install
- command: ros2 node list
  needs: ROS 2 install
- command: ros2 service list
  needs: ROS 2 install
- command: ros2 service list -t
  needs: ROS 2 install
- command: ros2 topic list -t
  needs: ROS 2 install
- command: ros2 node info
  needs: ROS 2 install
- command: ros2 param list/get/set/describe
  needs: ROS 2 install
- command: ros2 param list/get/set/describe/dump
  needs: ROS 2 install
- command: ros2 bag play --clock
  needs: ROS 2 install
- command: ros2 security create_keystore
  needs: ROS 2 install
- command: ros2 launch launch_scripts/setik.launch.py loopback:=true
  needs: ROS 2 install

# --- a real arm
- command: ROS_DOMAIN_ID=<the driver's> launch_scripts/run_kinova.sh
  needs: real Jaco²
- command: cargo run --release -- run
  test: "tests/peer/rclpy_peer.py: node = setik(d, \"run\")"
- command: cargo run --release -- run --ros-args -p output:=joint_trajectory
  test: "tests/peer/interop.py: Setik(d, \"run\", \"--ros-args\", \"-p\", \"output:=joint_trajectory\""

# --- any arm
- command: cargo run --release -- init --urdf panda.urdf --base fer_link0 --tip fer_link8 --package franka_description=/path/to/franka_description --out config/panda.yaml
  run: $SETIK init --urdf tests/fixtures/arms/panda/panda.urdf --base fer_link0 --tip fer_link8 --package franka_description=tests/fixtures/arms/panda/franka_description --out $OUT/panda.yaml && $SETIK check $OUT/panda.yaml
  shortened: the fixture's panda.urdf and franka_description (tests/fixtures/arms), written to a scratch directory
- command: setik init --urdf panda.urdf --base fer_link0 --tip fer_link8 --package franka_description=/path/to/franka_description --out panda.yaml
  run: $SETIK init --urdf tests/fixtures/arms/panda/panda.urdf --base fer_link0 --tip fer_link8 --package franka_description=tests/fixtures/arms/panda/franka_description --out $OUT/panda.yaml
  shortened: the fixture's panda.urdf and franka_description (tests/fixtures/arms), written to a scratch directory
- command: cargo run --release -- demo --config config/panda.yaml
  test: "tests/init.rs: .args([\"demo\", \"--timeout\", \"60\", \"--config\"])"
- command: setik check panda.yaml && setik demo --config panda.yaml
  test: "tests/init.rs: .args([\"demo\", \"--timeout\", \"60\", \"--config\"])"
- command: SETIK_INIT_ROLLOUTS=1000 cargo test --release --test init -- --nocapture
  test: "tests/init.rs: rollout_count(\"SETIK_INIT_ROLLOUTS\", 24)"

# --- the node's interface
- command: setik simulate --feedback-delay 1
  run: $SETIK simulate --waypoints config/case1_square.yaml --feedback-delay 1 --no-plots --out $OUT
  shortened: with the case-1 square as its waypoint file, which the command needs
- command: export ROS_SECURITY_KEYSTORE=~/sros2_keystore ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce
  test: "tests/ros_node.rs: fn a_secured_node_is_driven_by_its_keystores_peers_only"
- command: setik run config/jaco2_default.yaml --ros-args --enclave /setik
  test: "tests/ros_node.rs: .args([\"run\", \"--ros-args\", \"--enclave\", \"/setik\"])"

# --- performance
- command: setik bench --steps 20000 --json
  run: $SETIK bench --steps 300 --json > $OUT/bench.json
  shortened: 300 steps per scenario instead of 20 000
- command: ../shared/netns-run bash launch_scripts/bench_node.sh 20
  run: bash launch_scripts/bench_node.sh 1
  shortened: 1 s per rate instead of 20; inside the test's own network namespace
- command: setik sleep-bench --publish
  test: "tests/ros_node.rs: `setik sleep-bench --publish`, the floor the node's CPU is compared with"
- command: cargo bench --bench simulate
  run: cargo test --release --quiet --bench simulate
  shortened: each benchmark once, as `cargo test` runs a criterion target (and builds it with the tests' profile, not the bench profile, which would rebuild the crate)
- command: cargo bench --bench step
  run: cargo test --release --quiet --bench step
  shortened: each benchmark once, as `cargo test` runs a criterion target (and builds it with the tests' profile, not the bench profile, which would rebuild the crate)
- command: python3 -m venv /tmp/peer-bench-venv
  needs: 300 MB
- command: /tmp/peer-bench-venv/bin/pip install pin-pink mink mujoco "qpsolvers[daqp]" quadprog
  needs: 300 MB
- command: /tmp/peer-bench-venv/bin/python launch_scripts/bench_peers.py --json
  needs: 300 MB

# --- reliability and testing
- command: SETIK_ROLLOUTS=10000 cargo test --release --test safety_limits random_rollouts_of -- --nocapture
  test: "tests/safety_limits.rs: rollout_count(\"SETIK_ROLLOUTS\", 200)"
- command: SETIK_OBSTACLE_ROLLOUTS=10000 cargo test --release --test safety_limits random_rollouts_among -- --nocapture
  test: "tests/safety_limits.rs: rollout_count(\"SETIK_OBSTACLE_ROLLOUTS\", 50)"
- command: SETIK_CONE_ROLLOUTS=10000 cargo test --release --test safety_limits cup_upright -- --nocapture
  test: "tests/safety_limits.rs: rollout_count(\"SETIK_CONE_ROLLOUTS\", 1000)"
- command: SETIK_OBSTACLE_ROLLOUTS=10000 cargo test --release --test distance_tasks -- --nocapture
  test: "tests/distance_tasks.rs: std::env::var(\"SETIK_OBSTACLE_ROLLOUTS\")"
- command: SETIK_ROLLOUTS=10000 cargo test --release --test safety_together -- --nocapture
  test: "tests/safety_together.rs: std::env::var(\"SETIK_ROLLOUTS\")"
- command: SETIK_FUZZ_ITERS=1000000 cargo test --release --test fuzz --
  test: "tests/fuzz.rs: std::env::var(\"SETIK_FUZZ_ITERS\")"
- command: ../shared/netns-run target/rclpy-venv/bin/python launch_scripts/soak.py --seconds 3600
  test: "tests/run.sh: launch_scripts/soak.py --seconds 60 --warmup 15"
- command: ../shared/netns-run target/rclpy-venv/bin/python launch_scripts/rss_per_change.py
  run: target/rclpy-venv/bin/python launch_scripts/rss_per_change.py --seconds 6
  shortened: 6 s instead of the default 600 (the first RSS line); inside the test's own network namespace
- command: ../shared/netns-run target/peer-venv/bin/python tests/peer/interop.py
  test: "tests/run.sh: ${NETNS} \"${PEER_PY}\" tests/peer/interop.py"
- command: ../shared/netns-run target/rclpy-venv/bin/python tests/peer/rclpy_peer.py
  test: "tests/run.sh: ${NETNS} \"${ROS_VENV}/bin/python\" tests/peer/rclpy_peer.py"
- command: cargo test --release
  test: "tests/run.sh: cargo test --release --frozen"
- command: cargo fmt --check
  test: "tests/run.sh: cargo fmt --all -- --check"
- command: cargo clippy --all-targets -- -D warnings
  test: "tests/run.sh: cargo clippy --all-targets --locked -- -D warnings"

# --- the ROS 2 package
- command: cargo install cargo-ament-build
  test: "tests/colcon_check.sh: cargo install --quiet --locked --debug cargo-ament-build"
- command: colcon build --packages-select setik --cargo-args --release
  test: "tests/colcon_check.sh: colcon\" build --base-paths"
- command: source install/setup.bash
  needs: ROS 2 install
- command: ros2 run setik setik run
  needs: ROS 2 install
- command: ros2 launch setik setik.launch.py loopback:=true
  needs: ROS 2 install
