#!/usr/bin/env bash
# The sweep on a real Slurm: stands up a single-node cluster from Debian's packages (munge,
# slurmctld, slurmd, each in the foreground as root, on private paths and ports), flies a
# fire6 sweep of 126 points (every UAV killed at every second from 40 to 60 s) once on this
# machine and once as a job array of 4 shards through scripts/slurm-sweep.sh, kills one shard
# mid-way with SIGKILL and submits it again, and checks the merged sweep.csv equals the
# one-machine one row for row (the wall-time column aside). At the end the daemons are stopped
# and the packages it installed are purged (those that were there before stay).
#
#   sudo scripts/test-slurm.sh        (root; Debian or Ubuntu; 4.5 to 5.5 min on two shared cores, warm build)
#
# SLURM_TEST_PORT picks the first of the two ports (default 6917).
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
[ "$(id -u)" = 0 ] || { echo "test-slurm.sh: run it as root (it installs and starts Slurm)" >&2; exit 2; }
command -v apt-get > /dev/null || { echo "test-slurm.sh: needs apt-get (Debian or Ubuntu)" >&2; exit 2; }
start=$(date +%s)
step() { echo "== $(($(date +%s) - start)) s: $*"; }

tmp="$(mktemp -d /tmp/uav-slurm-test.XXXXXX)"
installed=()
pids=()
cleanup() {
  set +e
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null; done
  for p in "${pids[@]}"; do wait "$p" 2> /dev/null; done
  if [ "${#installed[@]}" -gt 0 ]; then
    echo "== purging what this test installed: ${installed[*]}"
    DEBIAN_FRONTEND=noninteractive apt-get purge -y -q "${installed[@]}" > "$tmp/purge.log" 2>&1 \
      || { echo "apt-get purge failed:"; tail -5 "$tmp/purge.log"; }
  fi
  rm -rf "$tmp"
}
trap cleanup EXIT

step "packages"
wanted=(munge slurmctld slurmd slurm-client)
have="$(dpkg-query -W -f '${Status}\n' "${wanted[@]}" 2> /dev/null | grep -c "install ok installed" || true)"
if [ "$have" = "${#wanted[@]}" ]; then
  echo "already installed: ${wanted[*]}"
else
  dpkg-query -W -f '${Package}\n' | sort > "$tmp/before"
  apt-get update -q > "$tmp/apt.log" 2>&1
  # The daemons are started below by this script, not by the packages' service units.
  policy=0
  if [ ! -e /usr/sbin/policy-rc.d ]; then
    printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d
    chmod +x /usr/sbin/policy-rc.d
    policy=1
  fi
  set +e
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${wanted[@]}" >> "$tmp/apt.log" 2>&1
  status=$?
  set -e
  [ "$policy" = 0 ] || rm -f /usr/sbin/policy-rc.d
  dpkg-query -W -f '${Package}\n' | sort > "$tmp/after"
  mapfile -t installed < <(comm -13 "$tmp/before" "$tmp/after")
  [ "$status" = 0 ] || { tail -20 "$tmp/apt.log"; exit 1; }
  echo "installed: ${installed[*]}"
fi

step "build"
cargo build --release --workspace --bins --tests --quiet
orch="$root/target/release/orchestrator"

step "a single-node Slurm in $tmp"
port="${SLURM_TEST_PORT:-6917}"
host="$(hostname -s)"
mkdir -p "$tmp/state" "$tmp/spool" "$tmp/munge"
chmod 700 "$tmp/munge"
dd if=/dev/urandom of="$tmp/munge/key" bs=1024 count=1 status=none
chmod 600 "$tmp/munge/key"
cat > "$tmp/slurm.conf" << CONF
ClusterName=uavtest
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$tmp/munge/socket
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmctldLogFile=$tmp/slurmctld.log
SlurmdLogFile=$tmp/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$tmp/slurm.conf"
munged -F --force --socket="$tmp/munge/socket" --key-file="$tmp/munge/key" --pid-file="$tmp/munge/pid" \
  --log-file="$tmp/munge/log" --seed-file="$tmp/munge/seed" > "$tmp/munged.out" 2>&1 &
pids+=($!)
for _ in $(seq 100); do [ -S "$tmp/munge/socket" ] && break; sleep 0.1; done
slurmctld -D -f "$SLURM_CONF" > "$tmp/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" > "$tmp/slurmd.out" 2>&1 &
pids+=($!)
up=0
for _ in $(seq 60); do
  if sinfo -h -o %t 2> /dev/null | grep -q idle; then up=1; break; fi
  sleep 1
done
[ "$up" = 1 ] || { echo "Slurm did not come up:"; tail -20 "$tmp"/*.out "$tmp"/*.log; exit 1; }
sinfo

sweep=(scenarios/fire6.toml --set 'faults[0].uav=1:6:1' --set 'faults[0].at=40:60:1' --keep none)

step "the sweep on this machine"
"$orch" sweep "${sweep[@]}" --out "$tmp/one"

step "the sweep as a job array of 4 shards, shard 1 killed mid-way"
ORCHESTRATOR="$orch" scripts/slurm-sweep.sh --shards 4 -- "${sweep[@]}" --out "$tmp/array" > "$tmp/first.out" 2>&1 &
submit=$!
rows() { [ -f "$1" ] && echo $(($(wc -l < "$1") - 1)) || echo 0; }
for _ in $(seq 600); do [ "$(rows "$tmp/array/shard-1-of-4.csv")" -ge 3 ] && break; sleep 0.2; done
job="$(squeue -h -n uav-sweep -o %F | head -1)"
[ -n "$job" ] || { echo "no job array in the queue"; cat "$tmp/first.out"; exit 1; }
scancel --batch --signal=KILL "${job}_1"
set +e
wait "$submit"
first=$?
set -e
cat "$tmp/first.out"
killed_at="$(rows "$tmp/array/shard-1-of-4.csv")"
[ "$first" != 0 ] || { echo "FAIL: the array with a killed shard merged"; exit 1; }
grep -q "runs are missing" "$tmp/first.out" || { echo "FAIL: the merge did not name the missing runs"; exit 1; }
[ "$killed_at" -lt 32 ] || { echo "FAIL: shard 1 had finished ($killed_at rows) before it was killed"; exit 1; }
echo "shard 1 killed with $killed_at of its 32 rows written"

step "shard 1 submitted again"
ORCHESTRATOR="$orch" scripts/slurm-sweep.sh --shards 4 --only 1 -- "${sweep[@]}" --out "$tmp/array"
grep -h "shard 1/4" "$tmp/array.slurm/"*.out
grep -q "($killed_at found written)" "$tmp/array.slurm/"*.out \
  || { echo "FAIL: the resubmitted shard did not resume from its $killed_at rows"; exit 1; }

step "compare"
strip() { awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "wall_s") w = i }
  { line = ""; for (i = 1; i <= NF; i++) if (i != w) line = line (line == "" ? "" : ",") $i; print line }' "$1"; }
strip "$tmp/one/sweep.csv" > "$tmp/one.csv"
strip "$tmp/array/sweep.csv" > "$tmp/array.csv"
n="$(($(wc -l < "$tmp/one.csv") - 1))"
[ "$n" = 126 ] || { echo "FAIL: the one-machine sweep has $n rows"; exit 1; }
if ! diff -q "$tmp/one.csv" "$tmp/array.csv" > /dev/null; then
  echo "FAIL: the job array's sweep.csv differs from the one-machine sweep:"
  diff "$tmp/one.csv" "$tmp/array.csv" | head -20
  exit 1
fi
ls "$tmp/array" | grep -c '^sweep-.*\.png$' | xargs echo "figures drawn:"
step "PASS: the job array's 126 rows equal the one-machine sweep's, row for row"
