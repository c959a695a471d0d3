#!/usr/bin/env bash
# The test command, in two tiers (tests/src/lib.rs says which test is where):
#
#   scripts/test.sh          the fast tier: every unit and property test of the workspace, the
#                            mission tests flown in one process, and the process tests of what
#                            only processes show (life cycle, transports, the impostor,
#                            allocations, processes against simulate, the soak, bad input of the
#                            binaries); under 10 minutes on two cores from a warm build
#   scripts/test.sh --full   also the full tier: the tests marked #[ignore], every mission of
#                            the outcome tests flown at full length as processes and held to
#                            simulate byte for byte (what CI runs)
#
# Further arguments go to `cargo test` (`scripts/test.sh --full -- fire6` runs the tests whose
# names hold fire6). It closes with one line counting every test run: `tests: N passed, N failed`.
set -euo pipefail
cd "$(dirname "$0")/.."
full=0
if [ "${1:-}" = "--full" ]; then
  full=1
  shift
fi
args=("$@")
if [ "$full" = 1 ]; then
  # #[ignore] marks the full tier and nothing else in this workspace: libtest's
  # --include-ignored runs it beside the rest (after the arguments' own `--`, if any).
  seen=0
  for i in "${!args[@]}"; do
    if [ "${args[$i]}" = "--" ]; then
      args=("${args[@]:0:$((i + 1))}" --include-ignored "${args[@]:$((i + 1))}")
      seen=1
      break
    fi
  done
  [ "$seen" = 1 ] || args+=(-- --include-ignored)
fi
rm -rf target/e2e  # run directories of the previous end-to-end tests
# The bins and the tests in one build: with the tests in it, cargo resolves the dependencies'
# features once, dev-dependencies included, so `cargo test` below reuses every artifact
# (built alone, the bins got other features and the tests rebuilt zenoh, iceoryx2 and ~70
# other crates a second time). Both select the whole workspace: a `-p` or `--exclude` would
# resolve other features again (and overwrite target/release/agent and plant with them).
cargo build --release --workspace --bins --tests
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
cargo test --release --workspace ${args[@]+"${args[@]}"} 2>&1 | tee "$log" || status=$?
if [ "$full" = 1 ]; then
  echo "tier: full"
else
  awk '/^test result:/ { i += $8 } END { printf "tier: fast (%d full-tier tests not run: scripts/test.sh --full)\n", i }' "$log"
fi
awk '/^test result:/ { p += $4; f += $6 } END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
