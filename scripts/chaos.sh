#!/usr/bin/env bash
# Kill -9 a randomly chosen agent at a random moment of a paced mission, RUNS times, and check
# every time that the survivors agreed on one optimal assignment and re-converged.
# Usage: scripts/chaos.sh [RUNS] [SCENARIO] [SPEED]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-5}
scenario=${2:-scenarios/fire6-nofault.toml}
speed=${3:-4}
cargo build --release --workspace --bins --quiet
out=$(mktemp -d)
duration=$(grep '^duration' "$scenario" | head -1 | sed 's/.*= *//')
n=$(grep -c '^\[\[uav\]\]' "$scenario")
fail=0
for r in $(seq 1 "$runs"); do
  victim=$(( RANDOM % n + 1 ))
  # A moment in the second fifth to the middle of the mission (simulated seconds).
  at=$(python3 -c "import random; print(round(random.uniform(0.2, 0.5) * $duration, 2))")
  dir="$out/run-$r"
  ./target/release/orchestrator run "$scenario" --out "$dir" --speed "$speed" > "$out/run-$r.txt" 2>&1 &
  orch=$!
  until [ -f "$dir/plant.jsonl" ] && grep -q agent_ready "$dir/plant.jsonl"; do sleep 0.05; done
  sleep "$(python3 -c "print($at / $speed)")"
  ./target/release/orchestrator kill --run "$dir" --uav "$victim" > /dev/null
  wait "$orch"
  python3 - "$dir/summary.json" "$victim" "$at" "$r" <<'PY' || fail=1
import json, sys
s = json.load(open(sys.argv[1]))
victim, at, r = int(sys.argv[2]), sys.argv[3], sys.argv[4]
changes = [c for c in s["membership_changes"] if not c["superseded"]]
ok_agree = bool(changes) and all(c["agreed"] and c["optimal"] for c in changes)
surv = [u for u in s["uavs"] if u["survived"]]
worst = max(u["max_error_last_5s"] for u in surv)
ok = ok_agree and worst < 0.5 and all(u["uav"] != victim for u in surv)
rounds = [(c["rounds"], c["diameter"]) for c in changes]
print(f"run {r}: killed UAV {victim} at ~{at} s: agreed={ok_agree} rounds/diameter={rounds} "
      f"max error of survivors over the last 5 s = {worst:.3f} m -> {'OK' if ok else 'FAIL'}")
sys.exit(0 if ok else 1)
PY
done
rm -rf "$out"
exit $fail
