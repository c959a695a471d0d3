#!/usr/bin/env bash
# The seeded fault soak: 20 real runs of fire6-safe (fire6 with collision avoidance shielded by safety
# barriers, bounded motors, the robust protocol; 50 s, fault in [10, 15) s; startkill: a kill in the first 100 ms) per fault kind,
# each checked by its invariants; prints one table (kind, runs, passed, worst re-convergence,
# worst separation, failed seeds). Any failure prints its seed; replay one run exactly with
#   ./target/release/orchestrator soak --kinds KIND --exact-seed SEED --out DIR
# Usage: scripts/soak.sh [RUNS_PER_KIND] [SEED]   (about 11 min at 20 runs per kind on the 2-core VM)
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-20}"
seed="${2:-1}"
cargo build --release --workspace --bins
out="runs/soak-$(date +%s)"
./target/release/orchestrator soak --runs "$runs" --seed "$seed" --out "$out"
echo "run directories and soak.json in $out"
