#!/usr/bin/env bash
# One benchmark table of the runtime against this machine's floor and its peers.
#
#   scripts/bench.sh           every section, the missions at full length (about 25 min here)
#   scripts/bench.sh --quick   ring64 cut to its first 10 s (no kills), ring128 left out (about 4 min)
#   --profile P                build and time cargo profile P (default `fast`: the release
#                              profile with fat LTO and one codegen unit, Cargo.toml; building
#                              it from scratch takes about 8 min here; `release` is the quick
#                              build the tests and the README use)
#   --bin DIR                  time the binaries in DIR instead (orchestrator, agent, plant,
#                              chain), e.g. the profile-guided build `scripts/pgo.sh` prints;
#                              the solver's example still comes from profile P
#
# 1. Ticks: fire6-nofault, ring16, ring64, ring128 as processes (`orchestrator run`), in one
#    process (`orchestrator simulate`) and as a bare iceoryx2 chain of the same shape (the
#    `chain` bench binary: the same services, no world, no brain, no encoding); wall time,
#    ticks/s, microseconds per tick and the ratios, all measured in this one run.
#    The plant and the chain wait for a hop's answers the default way (`--plant-wait poll`: read
#    the queues, yield the core in between); section 1c times the other way (`block`: sleep
#    until an ack wakes the plant) for the small swarms, in the same run.
#    Then fire6-nofault against its vectorized, centralized numpy peer (`scripts/peer_numpy.py`:
#    the whole swarm as arrays in one Python process, the same equations), with a check that the
#    peer's formation errors equal the in-process run's at every sample.
# 2. The Hungarian solver against scipy.optimize.linear_sum_assignment on the same seeded
#    matrices, n = 10 .. 5000 (scipy comes from PyPI into target/bench-venv), with a check that
#    both optimal costs are equal.
# 3. Fault to agreement: ticks from the fault to the first detection and message rounds to the
#    agreed assignment, against the graph diameter (fire6, ring64, ring128 as processes).
# 4. Start-up: wall time of `orchestrator run` of a one-tick mission of 6, 64 and 128 UAVs
#    (spawn, iceoryx2 services, every agent ready, one tick, analysis), twice in a row, and the
#    bare chain's spawn-to-ready time beside it.
# 5. Heap allocations per tick of the processes of section 1, from tick 1000 on (each process
#    counts with `UAV_ALLOC_REPORT` set, `contract/src/alloc_count.rs`), beside the bare
#    chain's: what is left in the runtime's processes is what iceoryx2 itself allocates.
# Everything is printed; nothing is asserted (the machine is shared: compare ratios of one run).
set -euo pipefail
start=$PWD
cd "$(dirname "$0")/.."
quick=0
profile=fast
bindir=
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1 ;;
    --profile) profile="${2:?--profile needs a cargo profile name}"; shift ;;
    --bin)
      [ $# -ge 2 ] || { echo "bench.sh: --bin needs a directory of binaries" >&2; exit 2; }
      bindir=$(cd "$start" && cd "$2" 2> /dev/null && pwd) || { echo "bench.sh: --bin $2: no such directory" >&2; exit 2; }
      shift ;;
    *) echo "usage: scripts/bench.sh [--quick] [--profile P] [--bin DIR]" >&2; exit 2 ;;
  esac
  shift
done
[ -n "$bindir" ] || cargo build --profile "$profile" --workspace --bins --quiet
cargo build --profile "$profile" -p uav-brain --example assign_bench --quiet
bin=${bindir:-target/$profile}
examples=target/$profile/examples
for b in orchestrator agent plant chain; do
  [ -x "$bin/$b" ] || { echo "bench.sh: no executable $bin/$b" >&2; exit 2; }
done
echo "binaries: $bin"
out=$(mktemp -d /tmp/uav-bench.XXXX)
trap 'rm -rf "$out"' EXIT

# A copy of mission $1 flying only $2 s, without its faults and expectations (they would lie
# outside the shorter mission); missions name no other files, so it can live in $out. Printed.
cut() {
  local dst="$out/$(basename "$1" .toml)-$2.toml"
  python3 scripts/shorten_mission.py "$1" "$2" "$dst"
  echo "$dst"
}

finished() {  # plant.jsonl -> "ticks wall_s"
  python3 -c 'import json,sys
f=[json.loads(l) for l in open(sys.argv[1]) if "\"finished\"" in l][-1]
print(f["ticks"], f["wall_s"])' "$1"
}

echo "== 1. lockstep ticks: runtime (processes) vs in-process vs bare iceoryx2 chain =="
printf '%-16s %5s %8s | %9s %8s %7s | %9s %7s | %9s %7s | %9s %9s\n' \
  mission N ticks run_s "us/tick" ticks/s sim_s "us/tick" chain_s "us/tick" run/chain run/sim
missions="fire6-nofault ring16 ring64 ring128"
[ "$quick" = 1 ] && missions="fire6-nofault ring16 ring64"
for m in $missions; do
  sc=scenarios/$m.toml
  if [ "$quick" = 1 ] && [ "$m" = ring64 ]; then sc=$(cut "$sc" 10.0); fi
  UAV_ALLOC_REPORT=1 "$bin/orchestrator" run "$sc" --out "$out/$m-run" --no-plot > "$out/$m-run.txt" 2>&1 \
    || { echo "run of $m failed:"; tail -5 "$out/$m-run.txt"; exit 1; }
  read -r ticks run_s < <(finished "$out/$m-run/plant.jsonl")
  sim_s=$("$bin/orchestrator" simulate "$sc" --out "$out/$m-sim" --no-plot | sed -n 's/^wall time \([0-9.]*\) s.*/\1/p')
  chain=$(UAV_ALLOC_REPORT=1 "$bin/chain" "$sc" 2> "$out/$m-chain.err") || { echo "chain of $m failed:"; cat "$out/$m-chain.err"; exit 1; }
  python3 - "$m" "$ticks" "$run_s" "$sim_s" "$chain" <<'PY'
import json, sys
m, ticks, run_s, sim_s, chain = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), json.loads(sys.argv[5])
us = lambda s, k: s / k * 1e6
r, s, c = us(run_s, ticks), us(sim_s, ticks), chain["us_per_tick"]
print(f"{m:<16} {chain['n']:>5} {ticks:>8} | {run_s:>9.2f} {r:>8.1f} {ticks / run_s:>7.0f} | {sim_s:>9.2f} {s:>7.1f} "
      f"| {chain['wall_s']:>9.2f} {c:>7.1f} | {r / c:>9.2f} {r / s:>9.2f}")
PY
done

venv=target/bench-venv
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import scipy' 2> /dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet numpy scipy
fi

echo
echo "== 1b. fire6-nofault against a vectorized numpy peer (scripts/peer_numpy.py, one process) =="
peer=$("$venv/bin/python" scripts/peer_numpy.py scenarios/fire6-nofault.toml --errors "$out/peer-errors.csv") \
  || { echo "the numpy peer failed"; exit 1; }
read -r _ run_s < <(finished "$out/fire6-nofault-run/plant.jsonl")
sim_s=$("$bin/orchestrator" simulate scenarios/fire6-nofault.toml --out "$out/fire6-nofault-sim2" --no-plot | sed -n 's/^wall time \([0-9.]*\) s.*/\1/p')
python3 - "$peer" "$run_s" "$sim_s" "$out/peer-errors.csv" "$out/fire6-nofault-sim2/errors.csv" <<'PY'
import csv, json, sys
peer, run_s, sim_s = json.loads(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
a, b = list(csv.DictReader(open(sys.argv[4]))), list(csv.DictReader(open(sys.argv[5])))
diff = max(abs(float(x["pos_err"]) - float(y["pos_err"])) for x, y in zip(a, b)) if len(a) == len(b) else float("nan")
print(f"{'numpy_s':>8} {'run_s':>8} {'sim_s':>8} | {'numpy/run':>9} {'numpy/sim':>9} | {'rows':>6} {'max |err diff| m':>16}")
print(f"{peer['wall_s']:>8.2f} {run_s:>8.2f} {sim_s:>8.2f} | {peer['wall_s'] / run_s:>9.2f} {peer['wall_s'] / sim_s:>9.2f} "
      f"| {len(a):>6} {diff:>16.2g}   (numpy {peer['numpy']}, python {peer['python']})")
if len(a) != len(b):
    print(f"the peer wrote {len(a)} error rows, the simulation {len(b)}: not the same mission")
PY

echo
echo "== 1c. the plant's wait: poll (default) against block, runtime and chain =="
printf '%-16s %5s | %9s %9s %7s | %9s %9s %7s\n' mission N run_poll run_block ratio chain_poll chain_block ratio
for m in fire6-nofault ring16; do
  sc=scenarios/$m.toml
  "$bin/orchestrator" run "$sc" --out "$out/$m-block" --no-plot --plant-wait block > "$out/$m-block.txt" 2>&1 \
    || { echo "run of $m (block) failed:"; tail -5 "$out/$m-block.txt"; exit 1; }
  read -r _ block_s < <(finished "$out/$m-block/plant.jsonl")
  read -r _ poll_s < <(finished "$out/$m-run/plant.jsonl")
  cb=$("$bin/chain" "$sc" --wait block 2> /dev/null)
  cp=$("$bin/chain" "$sc" 2> /dev/null)
  python3 - "$m" "$poll_s" "$block_s" "$cp" "$cb" <<'PY'
import json, sys
m, p, b = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
cp, cb = json.loads(sys.argv[4]), json.loads(sys.argv[5])
print(f"{m:<16} {cp['n']:>5} | {p:>9.2f} {b:>9.2f} {b / p:>7.2f} | {cp['wall_s']:>9.2f} {cb['wall_s']:>9.2f} {cb['wall_s'] / cp['wall_s']:>7.2f}")
PY
done

echo
echo "== 2. Hungarian solver vs scipy.optimize.linear_sum_assignment (same matrices, best of 3) =="
sizes="10 100 500 1000 2000 5000"
"$venv/bin/python" scripts/bench_hungarian.py "$venv/bin/python" "$examples/assign_bench" $sizes

echo
echo "== 3. fault to agreement (as processes): ticks from the fault to detection, rounds against the graph diameter =="
printf '%-10s %-26s %12s %12s %8s %9s %12s\n' mission change fault_s detect_ticks rounds diameter rounds-diam
agree() {  # mission run-directory control-period
  python3 - "$1" "$2/summary.json" "$3" <<'PY'
import json, sys
s, cp = json.load(open(sys.argv[2])), float(sys.argv[3])
for c in s["membership_changes"]:
    if c.get("superseded") or c.get("detected_after_s") is None:
        continue
    d = round(c["detected_after_s"] / cp)
    name = f"{len(c['members'])} UAVs (fault tick {c['fault_tick']})"
    fault = c.get("fault_s")
    fault = f"{fault:.3f}" if fault is not None else "-"
    print(f"{sys.argv[1]:<10} {name:<26} {fault:>12} {d:>12} {c['rounds']:>8} {c['diameter']:>9} {c['rounds'] - c['diameter']:>12}")
PY
}
"$bin/orchestrator" run scenarios/fire6.toml --out "$out/fire6-run" --no-plot > /dev/null 2>&1
agree fire6 "$out/fire6-run" 0.001
for m in ring64 ring128; do
  if [ -d "$out/$m-run" ]; then agree "$m" "$out/$m-run" 0.001; fi
done
[ "$quick" = 1 ] && echo "(--quick: ring64 cut to 10 s, before its kills; ring128 not run)"

echo
echo "== 4. start-up: orchestrator run of a one-tick mission, and the bare chain's spawn-to-ready =="
# Each start is timed twice in a row: the first of a series is often the slow one here (the
# kernel's first shared-memory work in a while), the second shows the steady cost.
printf '%-10s %5s %11s %11s %14s\n' mission N run_first_s run_again_s chain_ready_s
for m in fire6-nofault ring64 ring128; do
  sc=$(cut scenarios/$m.toml 0.001)
  t0=$(date +%s.%N)
  "$bin/orchestrator" run "$sc" --out "$out/$m-start" --no-plot > /dev/null 2>&1
  t1=$(date +%s.%N)
  "$bin/orchestrator" run "$sc" --out "$out/$m-start2" --no-plot > /dev/null 2>&1
  t2=$(date +%s.%N)
  chain=$("$bin/chain" "$sc" 2> /dev/null)
  python3 - "$m" "$t0" "$t1" "$t2" "$chain" <<'PY'
import json, sys
t0, t1, t2 = (float(x) for x in sys.argv[2:5])
c = json.loads(sys.argv[5])
print(f"{sys.argv[1]:<10} {c['n']:>5} {t1 - t0:>11.2f} {t2 - t1:>11.2f} {c['startup_s']:>14.2f}")
PY
done
echo
echo "== 5. heap allocations per tick in the processes, from tick 1000 on (UAV_ALLOC_REPORT) =="
printf '%-16s %5s | %22s %12s | %18s %12s\n' mission N "agents (min-max)" plant "chain agents" "chain plant"
for m in $missions; do
  python3 - "$m" "$out/$m-run" "$out/$m-chain.err" <<'PY'
import glob, json, sys
def reports(lines):
    out = {}
    for l in lines:
        if l.startswith("{") and "alloc_report" in l:
            try:
                d = json.loads(l)
            except ValueError:
                continue
            if d["ticks"] > 0:
                out[d["alloc_report"]] = d["allocations"] / d["ticks"]
    return out
run = reports(l for f in glob.glob(sys.argv[2] + "/*.stderr.log") for l in open(f))
chain = reports(open(sys.argv[3]))
agents = [v for k, v in run.items() if k.startswith("agent")]
cagents = [v for k, v in chain.items() if k.startswith("chain agent")]
span = lambda v: f"{min(v):.3f}-{max(v):.3f}" if v else "-"
print(f"{sys.argv[1]:<16} {len(agents):>5} | {span(agents):>22} {run.get('plant', float('nan')):>12.3f} | "
      f"{span(cagents):>18} {chain.get('chain plant', float('nan')):>12.3f}")
PY
done

echo
built=${bindir:+binaries $bindir (solver: cargo profile $profile)}
echo "machine: $(nproc) cores, $(uname -r); ${built:-cargo profile $profile}, commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown); $(date -u +%Y-%m-%dT%H:%MZ)"
