#!/usr/bin/env bash
# The process tests that need network namespaces, and so root (CI runs them after the test
# command: .ci/run). Each flies through scripts/netns-run.sh, one namespace per UAV, the agents
# over Zenoh with TLS:
#   1. fire6 (UAV 6 killed at 50 s) in lockstep: its trajectory and errors must be simulate's,
#      byte for byte.
#   2. fire6-robust-10ms cut to 30 s, without its kill, on simulated MAVLink vehicles, each
#      vehicle link its own veth; UAV 6's is taken down at 10 s. Its vehicle must fail safe
#      (offboard loss) and land, its agent must end, and the other five must agree on a
#      formation of five. Wall clock: only these events are asserted, not the errors.
# About 3-6 minutes on two cores. Exit 0 when both hold, 1 naming what did not, 2 when this
# machine cannot run them (not root, no ip command).
#
# Usage (as root): scripts/test-netns.sh
set -euo pipefail
cd "$(dirname "$0")/.."

[[ $EUID -eq 0 ]] || { echo "error: network namespaces need root" >&2; exit 2; }
command -v ip > /dev/null || { echo "error: the ip command (iproute2) is missing" >&2; exit 2; }
bin=./target/release
[[ -x $bin/orchestrator && -x $bin/agent && -x $bin/plant ]] || cargo build --release --workspace --bins
work=$(mktemp -d /tmp/uav-netns-test.XXXXXX)
# Kept when a test fails, to read.
trap 'status=$?; if [[ $status == 0 ]]; then rm -rf "$work"; else echo "runs kept in $work" >&2; fi' EXIT
say() { echo "== ${SECONDS} s: $*"; }
fail() {
    echo "FAIL: $*" >&2
    exit 1
}
# The last lines of a run's log, then fail.
failed_run() {
    tail -n 40 "$1" >&2 || true
    fail "$2"
}

say "1. fire6 across 7 namespaces over Zenoh/TLS, lockstep"
scripts/netns-run.sh scenarios/fire6.toml --out "$work/hosts" --no-plot > "$work/hosts.log" 2>&1 \
    || failed_run "$work/hosts.log" "fire6 across namespaces did not pass (exit $?)"
$bin/orchestrator simulate scenarios/fire6.toml --out "$work/sim" --no-plot > /dev/null
for f in trajectory.csv errors.csv; do
    cmp -s "$work/hosts/$f" "$work/sim/$f" || fail "fire6: $f across namespaces differs from simulate's"
done
grep -q '"result": *"PASS"' "$work/hosts/summary.json" || fail "fire6 across namespaces: the summary is not PASS"
say "PASS: fire6 across namespaces, trajectory.csv and errors.csv equal simulate's"

say "2. fire6-robust-10ms on MAVLink vehicles, UAV 6's vehicle link cut at 10 s"
mission=$work/vehicle-cut.toml
sed -n '/^\[\[faults\]\]/q;p' scenarios/fire6-robust-10ms.toml | sed 's/^duration = .*/duration = 30.0/' > "$mission"
$bin/orchestrator validate "$mission" > /dev/null
set +e
scripts/netns-run.sh "$mission" --out "$work/vehicles" --no-plot --vehicles mavlink --cut-vehicle 6@10 \
    > "$work/vehicles.log" 2>&1
vstatus=$?
set -e
# The mission's own verdict is on its errors at the wall clock; what is tested here is the cut.
[[ $vstatus == 0 || $vstatus == 1 ]] || failed_run "$work/vehicles.log" "the vehicle run ended with exit $vstatus"
grep -q "UAV 6's vehicle link down" "$work/vehicles.log" || failed_run "$work/vehicles.log" "the vehicle link was not cut"
python3 - "$work/vehicles" << 'EOF' || fail "the vehicle cut did not end as it should (above)"
import json, sys
run = sys.argv[1]
def lines(name):
    with open(f"{run}/{name}") as f:
        return [json.loads(l) for l in f]
plant = lines("plant.jsonl")
six = lines("agent-6.jsonl")
bad = []
failsafe = [e for e in plant if e["event"] == "vehicle_failsafe" and e.get("uav") == 6]
if not failsafe:
    bad.append("UAV 6's vehicle logged no failsafe")
landed = [e for e in plant if e["event"] == "vehicle_mode" and e.get("uav") == 6 and e["mode"] == "AUTO_LAND"]
if not landed:
    bad.append("UAV 6's vehicle did not land")
# The vehicle lands 1 s after the cut (COM_OF_LOSS_T, then COM_FAIL_ACT_T = 0): the plant ends
# the landed body's flight before the agent's 3 s heartbeat timeout could find the link silent.
end = [e for e in six if e["t"] > 10.0 and e["event"] in ("stopped", "leaving", "vehicle_fault")]
if not end:
    bad.append("UAV 6's agent flew on after the cut")
for k in range(1, 6):
    assigned = [e for e in lines(f"agent-{k}.jsonl") if e["event"] == "assignment" and e["t"] > 10.0]
    if not assigned or sorted(assigned[-1]["members"]) != [1, 2, 3, 4, 5]:
        bad.append(f"UAV {k} did not agree on the five after the cut: {[a['members'] for a in assigned]}")
for b in bad:
    print("  " + b, file=sys.stderr)
if not bad:
    print(f"UAV 6: vehicle failsafe at {failsafe[0]['t']:.2f} s, landed at {landed[0]['t']:.2f} s, "
          f"agent {end[0]['event']} at {end[0]['t']:.2f} s; UAVs 1-5 agreed on the five")
sys.exit(1 if bad else 0)
EOF
say "PASS: the cut vehicle failed safe and landed, its agent ended and the five others agreed"
