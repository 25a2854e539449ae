#!/usr/bin/env bash
# The ROS 2 package: `colcon build` (colcon-ros-cargo, cargo ament-build) of this checkout, then
# what `ros2 run setik setik` and `ros2 launch setik setik.launch.py` rely on: the binary in
# lib/setik/, the config, URDF and launch files in share/setik/, and the package in the ament
# index. There are no ros2cli or launch wheels, so the launch file itself is exercised only where
# ROS 2 is installed. Needs target/release built (tests/run.sh does it first); the colcon build
# points cargo at that target folder and, with one feature set for every build (Cargo.toml's
# resolver), finds everything built (under a second).
#   bash tests/colcon_check.sh [PYTHON_WITH_AMENT_INDEX]
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
py_ament="${1:-target/rclpy-venv/bin/python}"
venv=target/colcon-venv
[ -x "$venv/bin/colcon" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check colcon-core colcon-ros colcon-cargo colcon-ros-cargo
# A debug build of the tool: it only copies files, and builds in a third of the time.
command -v cargo-ament-build >/dev/null || cargo install --quiet --locked --debug cargo-ament-build --version 0.1.11

# colcon must not crawl target/ (venvs, build output): COLCON_IGNORE there. The package's build
# folder is a link to target/, so cargo ament-build reuses the dependencies built there.
touch target/COLCON_IGNORE
ws=target/colcon
rm -rf "$ws/install"
mkdir -p "$ws/build"
ln -sfn "$root/target" "$ws/build/setik"
if ! (cd "$ws" && "$root/$venv/bin/colcon" build --base-paths "$root" --build-base build --install-base install \
   --cargo-args --release --locked) > target/colcon.log 2>&1; then
  cat target/colcon.log; exit 1
fi

prefix="$ws/install/setik"
share="$prefix/share/setik"
fail() { echo "colcon: $*" >&2; exit 1; }
[ -x "$prefix/lib/setik/setik" ] || fail "no binary at $prefix/lib/setik/setik"
for f in package.xml config/jaco2_default.yaml config/jaco2_kinova_driver.yaml urdf/j2s7s300.urdf launch_scripts/setik.launch.py; do
  [ -f "$share/$f" ] || fail "not installed: share/setik/$f"
done
"$prefix/lib/setik/setik" check > /dev/null || fail "the installed binary's check failed"
"$prefix/lib/setik/setik" check "$share/config/jaco2_kinova_driver.yaml" > /dev/null \
  || fail "the installed configuration does not find its URDF"
# The ament index, as ros2 run / ros2 launch look the package up, after sourcing the workspace.
# shellcheck disable=SC1091
(set +u; . "$ws/install/setup.sh"; "$py_ament" - "$root/$share" "$root/$prefix" <<'PY'
import os, sys
from ament_index_python.packages import get_package_prefix, get_package_share_directory
share, prefix = (os.path.realpath(p) for p in sys.argv[1:])
assert os.path.realpath(get_package_share_directory("setik")) == share, get_package_share_directory("setik")
assert os.path.realpath(get_package_prefix("setik")) == prefix, get_package_prefix("setik")
print(f"colcon: setik installed at {get_package_prefix('setik')}: lib/setik/setik runs `check`, "
      "share/setik has the config, URDF and launch files, and ament_index finds it")
PY
)
