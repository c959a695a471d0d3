#!/usr/bin/env bash
# Profile-guided builds of the binaries (cargo profile `fast` plus LLVM's profile data), for
# flying and for `scripts/bench.sh --bin DIR`. Prints the directory of the built binaries.
#
#   scripts/pgo.sh            # about 35-40 min on two cores: two whole-program builds (about
#                             # 17 min after a change to two crates' sources, about 5 min when
#                             # the instrumented build in target/pgo-gen is current)
#
# 1. Builds every binary of the workspace instrumented (`-Cprofile-generate`) into
#    target/pgo-gen. The build of the host's triple is named (`--target`), so the flags reach
#    the binaries and not the build scripts or the proc macros.
# 2. Trains them on missions of the repository as processes and in one process: fire6 with its
#    kill (detection, agreement, the Hungarian, the re-formation), the first 10 s of ring16, the
#    first 5 s of ring64, `simulate` of fire6-nofault and of ring64's first 10 s, and the bare
#    chain (`chain`) of fire6-nofault's first 20 s and of ring64's first 5 s. Each binary
#    merges its processes' counts into one raw file.
# 3. Merges them with the toolchain's own `llvm-profdata` (rustup component `llvm-tools`,
#    installed here when it is missing: another LLVM's tool cannot read rustc's raw format).
# 4. Builds everything again with `-Cprofile-use` into target/pgo. The merged data is named by
#    its hash, so new counts change the flags and cargo rebuilds instead of keeping binaries
#    of the last profile.
#
# Optimization from a profile moves code (hot paths together, cold ones out of the way) and
# changes inlining and branch layout; it does not change what the code computes: the run
# directories come out byte-identical to those of `fast` (BENCHMARKS.md has the check).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
host=$(rustc -vV | sed -n 's/^host: //p')
tools="$(rustc --print sysroot)/lib/rustlib/$host/bin"
if [ ! -x "$tools/llvm-profdata" ]; then
  rustup component add llvm-tools >&2
fi
[ -x "$tools/llvm-profdata" ] || { echo "pgo.sh: no llvm-profdata in $tools after installing llvm-tools" >&2; exit 1; }

raw=$root/target/pgo-raw
rm -rf "$raw"
mkdir -p "$raw"
echo "pgo.sh: instrumented build (target/pgo-gen)" >&2
RUSTFLAGS="-Cprofile-generate=$raw" CARGO_TARGET_DIR=$root/target/pgo-gen \
  cargo build --profile fast --workspace --bins --target "$host" --quiet
gen=$root/target/pgo-gen/$host/fast

work=$(mktemp -d /tmp/uav-pgo.XXXX)
trap 'rm -rf "$work"' EXIT
shorten() {  # mission seconds -> a copy flying only that long, without its faults and expectations
  local dst="$work/$(basename "$1" .toml)-$2.toml"
  python3 scripts/shorten_mission.py "$1" "$2" "$dst"
  echo "$dst"
}
train() {  # label command...
  echo "pgo.sh: training: $1" >&2
  shift
  "$@" > "$work/last.log" 2>&1 || { echo "pgo.sh: training run failed: $*" >&2; tail -5 "$work/last.log" >&2; exit 1; }
}
train "fire6 as processes" "$gen/orchestrator" run scenarios/fire6.toml --out "$work/fire6" --no-plot
train "ring16, 10 s" "$gen/orchestrator" run "$(shorten scenarios/ring16.toml 10.0)" --out "$work/ring16" --no-plot
train "ring64, 5 s" "$gen/orchestrator" run "$(shorten scenarios/ring64.toml 5.0)" --out "$work/ring64" --no-plot
train "fire6-nofault in one process" "$gen/orchestrator" simulate scenarios/fire6-nofault.toml --out "$work/sim6" --no-plot
train "ring64, 10 s, in one process" "$gen/orchestrator" simulate "$(shorten scenarios/ring64.toml 10.0)" --out "$work/sim64" --no-plot
train "chain of fire6-nofault, 20 s" "$gen/chain" "$(shorten scenarios/fire6-nofault.toml 20.0)"
train "chain of ring64, 5 s" "$gen/chain" "$(shorten scenarios/ring64.toml 5.0)"

mkdir -p target/pgo-data
"$tools/llvm-profdata" merge -o target/pgo-data/merged.profdata "$raw"/*.profraw
hash=$(sha256sum target/pgo-data/merged.profdata | cut -c1-16)
data=$root/target/pgo-data/$hash.profdata
mv target/pgo-data/merged.profdata "$data"
echo "pgo.sh: optimized build from $data (target/pgo)" >&2
RUSTFLAGS="-Cprofile-use=$data" CARGO_TARGET_DIR=$root/target/pgo \
  cargo build --profile fast --workspace --bins --target "$host" --quiet
echo "$root/target/pgo/$host/fast"
