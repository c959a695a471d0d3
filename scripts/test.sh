#!/usr/bin/env bash
# The test command: builds the release binaries the end-to-end tests start, then runs every
# test of the workspace (unit, property and multi-process end-to-end tests) and closes with
# one line counting them all.
set -euo pipefail
cd "$(dirname "$0")/.."
rm -rf target/e2e  # run directories of the previous end-to-end tests
# The bins and the tests in one build: with the tests in it, cargo resolves the dependencies'
# features once, dev-dependencies included, so `cargo test` below reuses every artifact
# (built alone, the bins got other features and the tests rebuilt zenoh, iceoryx2 and ~70
# other crates a second time).
cargo build --release --workspace --bins --tests
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
cargo test --release --workspace "$@" 2>&1 | tee "$log" || status=$?
awk '/^test result:/ { p += $4; f += $6 } END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
