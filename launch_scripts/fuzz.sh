#!/usr/bin/env bash
# The long fuzz run (tests/fuzz.rs): ITERS mutated inputs per target (default 10^6), one thread,
# with the figures per target (inputs, panics, accepted, refused with an error). CI runs the
# same harnesses with 2000 inputs each inside `cargo test`.
#   launch_scripts/fuzz.sh [ITERS]
set -euo pipefail
cd "$(dirname "$0")/.."
SETIK_FUZZ_ITERS="${1:-1000000}" cargo test --release --locked --test fuzz -- --nocapture --test-threads 1 \
  | grep -E '^(fuzz |test result)|fuzz [a-z_]+:' | sed -E 's/^test [a-z_]+ \.\.\. //'
