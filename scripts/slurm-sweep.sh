#!/usr/bin/env bash
# A sharded sweep as a Slurm job array: submits one array task per shard, waits for the array,
# merges the shards into OUT/sweep.csv and draws its figures (docs/SWEEPS.md).
#
#   scripts/slurm-sweep.sh [--shards N] [--cpus C] [--only I,J] [--sbatch "ARGS"] -- SWEEP-ARGS
#
# SWEEP-ARGS are `orchestrator sweep`'s own (the base mission, the --set axes, --seeds, --keep,
# --out OUT); OUT must be on a file system every node sees. Each task runs
# `orchestrator sweep SWEEP-ARGS --shard auto --jobs C` with C CPUs (--cpus, default 1); Slurm's
# SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT pick its shard. A task that died (a node lost,
# a time limit, scancel) is flown again with `--only I` (or `--only 2,5`): submitted with the
# same SWEEP-ARGS, it skips the rows its shard file already holds and flies the rest. The tasks'
# logs go to OUT.slurm/ (beside OUT: the sweep directory holds the sweep only).
#
# ORCHESTRATOR names the binary (default: target/release/orchestrator of this checkout);
# --sbatch passes further sbatch options (a partition, a time limit: "--partition=long -t 2:00:00").
# Exit status: the merge's (0 when every row is there), or sbatch's when the array failed.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
orch="${ORCHESTRATOR:-$root/target/release/orchestrator}"
shards=4
cpus=1
only=""
extra=""
while [ $# -gt 0 ]; do
  case "$1" in
    --shards) shards="$2"; shift 2 ;;
    --cpus) cpus="$2"; shift 2 ;;
    --only) only="$2"; shift 2 ;;
    --sbatch) extra="$2"; shift 2 ;;
    --) shift; break ;;
    *) echo "slurm-sweep.sh: unknown option $1 (the sweep's own arguments come after --)" >&2; exit 2 ;;
  esac
done
[ $# -gt 0 ] || { echo "slurm-sweep.sh: no sweep arguments (after --)" >&2; exit 2; }
[[ "$shards" =~ ^[1-9][0-9]*$ ]] || { echo "slurm-sweep.sh: --shards $shards is not a count" >&2; exit 2; }
[[ "$cpus" =~ ^[1-9][0-9]*$ ]] || { echo "slurm-sweep.sh: --cpus $cpus is not a count" >&2; exit 2; }
[ -x "$orch" ] || { echo "slurm-sweep.sh: $orch is not built (cargo build --release --workspace --bins --tests)" >&2; exit 2; }
command -v sbatch > /dev/null || { echo "slurm-sweep.sh: sbatch not found (is this a Slurm login node?)" >&2; exit 2; }
out=""
args=("$@")
for i in "${!args[@]}"; do
  case "${args[$i]}" in
    --out) out="${args[$((i + 1))]:-}" ;;
    --out=*) out="${args[$i]#--out=}" ;;
    --shard|--shard=*|--jobs|--jobs=*) echo "slurm-sweep.sh: ${args[$i]} is this script's to set" >&2; exit 2 ;;
  esac
done
[ -n "$out" ] || { echo "slurm-sweep.sh: the sweep arguments need --out DIR" >&2; exit 2; }
out="$(realpath -m "$out")"
logs="$out.slurm"
mkdir -p "$logs"
if [ -n "$only" ]; then
  # Only some tasks: Slurm's array count is theirs, so each names its shard of N itself.
  [[ "$only" =~ ^[0-9]+(,[0-9]+)*$ ]] || { echo "slurm-sweep.sh: --only $only: shard numbers, comma-separated" >&2; exit 2; }
  array="$only"
  shard='"$SLURM_ARRAY_TASK_ID/'"$shards"'"'
else
  array="0-$((shards - 1))"
  shard="auto"
fi
job="$logs/job.sh"
{
  echo "#!/usr/bin/env bash"
  echo "set -euo pipefail"
  printf 'exec %q sweep' "$orch"
  printf ' %q' "${args[@]}"
  echo " --shard $shard --jobs $cpus"
} > "$job"
chmod +x "$job"
echo "submitting $array of $shards shards of: orchestrator sweep ${args[*]}"
set +e
# shellcheck disable=SC2086 # $extra is sbatch options, split on purpose
sbatch --wait --array="$array" --cpus-per-task="$cpus" --job-name=uav-sweep \
  --output="$logs/%A_%a.out" --chdir="$PWD" $extra "$job"
status=$?
set -e
if [ "$status" != 0 ]; then
  echo "slurm-sweep.sh: the job array failed (sbatch exit $status); logs in $logs" >&2
fi
"$orch" sweep merge "$out" || exit $?
exit "$status"
