#!/usr/bin/env bash
# What CI runs: formatting, lints with warnings denied, the test command, docs with warnings
# denied. Run it before pushing.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all --check
python3 scripts/gen_scenarios.py --check
cargo clippy --release --workspace --all-targets -- -D warnings
scripts/test.sh
RUSTDOCFLAGS="-D warnings" cargo doc --release --workspace --no-deps --quiet
