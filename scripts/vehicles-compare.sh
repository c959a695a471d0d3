#!/usr/bin/env bash
# Flies missions twice on the wall clock, over iceoryx2 with the plant's bodies and with
# simulated MAVLink vehicles (`--vehicles mavlink`), and prints each expectation's worst value
# side by side with their ratio (docs/VEHICLES.md, "As measured"). Wall-clock runs
# take the missions' length in real time: about 6 min for the two defaults.
# Usage: scripts/vehicles-compare.sh [--out DIR] [MISSION ...]   (default: fire6-robust-10ms
#        switch3-2hz)
set -euo pipefail
cd "$(dirname "$0")/.."
out=target/vehicles-compare
if [[ ${1:-} == --out ]]; then out=$2; shift 2; fi
missions=("$@")
[[ ${#missions[@]} -gt 0 ]] || missions=(fire6-robust-10ms switch3-2hz)
cargo build --release --workspace --bins --quiet
rm -rf "$out"; mkdir -p "$out"
for m in "${missions[@]}"; do
    f=scenarios/$m.toml
    [[ -f $f ]] || f=$m
    name=$(basename "$f" .toml)
    target/release/orchestrator run "$f" --clock wall --out "$out/$name-iceoryx2" --no-plot > "$out/$name-iceoryx2.txt" 2>&1 || true
    target/release/orchestrator run "$f" --vehicles mavlink --out "$out/$name-mavlink" --no-plot > "$out/$name-mavlink.txt" 2>&1 || true
done
python3 - "$out" "${missions[@]}" <<'PY'
import json, os, sys
out, missions = sys.argv[1], sys.argv[2:]
print(f"{'mission':<20} {'expectation':<58} {'iceoryx2':>9} {'mavlink':>9} {'ratio':>6}  pass")
for m in missions:
    name = os.path.basename(m).removesuffix(".toml")
    runs = {}
    for kind in ("iceoryx2", "mavlink"):
        p = os.path.join(out, f"{name}-{kind}", "summary.json")
        runs[kind] = json.load(open(p)) if os.path.exists(p) else None
    if not all(runs.values()):
        print(f"{name:<20} a run left no summary: see {out}/{name}-*.txt")
        continue
    for a, b in zip(runs["iceoryx2"]["expectations"], runs["mavlink"]["expectations"]):
        wa, wb = a.get("worst"), b.get("worst")
        ratio = f"{wb / wa:6.2f}" if isinstance(wa, (int, float)) and isinstance(wb, (int, float)) and wa > 0 else "     -"
        fmt = lambda w: f"{w:9.3f}" if isinstance(w, (int, float)) else f"{'-':>9}"
        print(f"{name:<20} {a['expectation'][:58]:<58} {fmt(wa)} {fmt(wb)} {ratio}  {a['status']}/{b['status']}")
    print(f"{name:<20} {'result':<58} {runs['iceoryx2']['result']:>9} {runs['mavlink']['result']:>9}")
PY
