#!/usr/bin/env bash
# Benchmark of the multi-process lockstep: wall time and ticks/s of a mission (default
# fire6-nofault, 100,000 ticks), REPEAT runs per process placement, printed as a table.
# Usage: scripts/bench_ticks.sh [SCENARIO] [REPEAT]
set -euo pipefail
cd "$(dirname "$0")/.."
scenario=${1:-scenarios/fire6-nofault.toml}
repeat=${2:-3}
cargo build --release --workspace --bins --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
printf '%-28s %6s %10s %12s %9s\n' placement run wall_s ticks_per_s misses
for placement in unpinned one-core; do
  for r in $(seq 1 "$repeat"); do
    dir="$out/$placement-$r"
    case $placement in
      unpinned) ./target/release/orchestrator run "$scenario" --out "$dir" > /dev/null ;;
      one-core) taskset -c 0 ./target/release/orchestrator run "$scenario" --out "$dir" > /dev/null ;;
    esac
    python3 - "$dir/plant.jsonl" "$placement" "$r" <<'PY'
import json, sys
fin = [json.loads(l) for l in open(sys.argv[1]) if '"finished"' in l][-1]
print(f"{sys.argv[2]:<28} {sys.argv[3]:>6} {fin['wall_s']:>10.2f} {fin['ticks_per_s']:>12.0f} {fin['deadline_misses']:>9}")
PY
  done
done
echo "in-process reference (same brains and world, no IPC):"
/usr/bin/time -f "  simulate wall %e s" ./target/release/orchestrator simulate "$scenario" --out "$out/sim" > /dev/null
