#!/usr/bin/env bash
# The test command: builds the release binaries the end-to-end tests start, then runs every
# test of the workspace (unit, property and multi-process end-to-end tests).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace --bins
cargo test --release --workspace "$@"
