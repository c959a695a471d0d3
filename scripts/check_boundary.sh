#!/usr/bin/env bash
# The architecture's boundary, checked: the pure crates (the types, the brain, the world) build
# without any transport, command line or async runtime. Lists what crosses it and exits 1 if
# anything does (docs/ARCHITECTURE.md, "Architecture invariant").
set -euo pipefail
cd "$(dirname "$0")/.."
status=0
for crate in uav-contract uav-brain uav-world; do
  deps=$(cargo tree -p "$crate" -e normal --no-default-features --prefix none --offline 2> /dev/null \
    || cargo tree -p "$crate" -e normal --no-default-features --prefix none)
  bad=$(printf '%s\n' "$deps" | awk '{print $1}' | grep -Ex 'iceoryx2.*|zenoh.*|tokio.*|clap.*|async-.*|uav-transport' | sort -u || true)
  n=$(printf '%s\n' "$deps" | awk '{print $1}' | sort -u | wc -l)
  if [ -n "$bad" ]; then
    echo "boundary: $crate depends on $(echo $bad | tr ' ' ',')" >&2
    status=1
  else
    echo "boundary: $crate: $n packages, no transport, command line or async runtime"
  fi
done
exit "$status"
