#!/usr/bin/env bash
# The README's test command: formatting, lints, then every test in release mode.
# Works on a fresh machine with Rust installed; on the project's own machines, where DDS traffic
# must stay on loopback, the tests run inside ../shared/netns-run (a private network namespace).
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy (all targets, -D warnings)"
cargo clippy --all-targets --locked -- -D warnings
echo "== cargo build --release"
cargo build --release --locked --all-targets

NETNS=""
if [ -x ../shared/netns-run ]; then NETNS=../shared/netns-run; fi
echo "== cargo test --release ${NETNS:+(inside $NETNS)}"
${NETNS} cargo test --release --frozen
