#!/usr/bin/env bash
# What CI runs: formatting, the architecture's boundary, the docs' links, lints with warnings
# denied, the test command, docs with warnings denied. Run it before pushing. Its arguments go
# to scripts/test.sh: `scripts/check.sh` runs the fast tier of the tests, `scripts/check.sh
# --full` every test (as CI does).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all --check
python3 scripts/gen_scenarios.py --check
python3 scripts/check_links.py
scripts/check_boundary.sh
cargo clippy --release --workspace --all-targets -- -D warnings
scripts/test.sh "$@"
RUSTDOCFLAGS="-D warnings" cargo doc --release --workspace --no-deps --quiet
