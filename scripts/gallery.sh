#!/usr/bin/env bash
# Flies fire6 in one process, draws its figures and copies the PNGs into docs/gallery/
# (the pictures of the README). Also draws the adaptive-vs-static comparison of
# fire6-nofault and fire6-static, and ring64-realistic's trajectories (64 UAVs from the start
# line with the barrier avoidance). Usage: scripts/gallery.sh [RUNS_DIR] (default: a fresh temp dir).
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-$(mktemp -d)}
bin=target/release/orchestrator
cargo build --release -p uav-orchestrator --bin orchestrator
mkdir -p docs/gallery "$runs"
for s in fire6 fire6-nofault fire6-static ring64-realistic; do
  "$bin" simulate "scenarios/$s.toml" --out "$runs/$s" > "$runs/$s.txt"
done
"$bin" plot "$runs/fire6" > /dev/null
"$bin" plot "$runs/fire6-nofault" "$runs/fire6-static" --out "$runs/compare" > /dev/null
for f in trajectories errors gains assignment radio; do
  cp "$runs/fire6/$f.png" "docs/gallery/fire6-$f.png"
done
cp "$runs/compare/compare-max-error.png" docs/gallery/fire6-adaptive-vs-static.png
cp "$runs/ring64-realistic/trajectories.png" docs/gallery/ring64-realistic-trajectories.png
ls -l docs/gallery/
