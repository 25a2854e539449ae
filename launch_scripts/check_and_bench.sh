#!/usr/bin/env bash
# Validate a hierarchy and time the solver step on it (default: the embedded Jaco² hierarchy).
#   launch_scripts/check_and_bench.sh [CONFIG]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
./target/release/setik check ${1:+"$1"}
./target/release/setik bench ${1:+"$1"}
