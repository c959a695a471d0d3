#!/usr/bin/env bash
# Transport bench: the same missions in lockstep over iceoryx2 (shared memory), over Zenoh on
# loopback, and (as root) over Zenoh across network namespaces, Zenoh each time over plain TCP
# and over TLS (the default: a certificate per process and the router's access control), TCP and
# TLS one after the other so a row pair shares the machine's state; prints one Markdown table
# of wall time, ticks/s and the mean time per tick, read from each run's plant.jsonl.
# Usage: scripts/bench_transport.sh [MISSION ...]   (default: fire6-nofault ring16)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace --bins >/dev/null
missions=("$@")
[[ ${#missions[@]} -gt 0 ]] || missions=(fire6-nofault ring16)
out=$(mktemp -d /tmp/bench-transport.XXXXXX)
row() {
    python3 - "$1" "$2" "$3" <<'EOF'
import json, sys
mission, transport, run = sys.argv[1:4]
for line in open(f"{run}/plant.jsonl"):
    d = json.loads(line)
    if d.get("event") == "finished":
        ticks, wall = d["ticks"], d["wall_s"]
        print(f"| {mission} | {transport} | {ticks} | {wall:.1f} | {ticks / wall:,.0f} | {1e6 * wall / ticks:.0f} | {d['deadline_misses']} |")
EOF
}
echo "| mission | transport | ticks | wall (s) | ticks/s | us per tick | deadline misses |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
for m in "${missions[@]}"; do
    sc=scenarios/$m.toml
    ./target/release/orchestrator run "$sc" --out "$out/$m-iox" --no-plot >/dev/null
    row "$m" "iceoryx2" "$out/$m-iox"
    ./target/release/orchestrator run "$sc" --out "$out/$m-zenoh-tcp" --no-plot --transport zenoh \
        --zenoh-insecure >/dev/null 2>&1
    row "$m" "Zenoh TCP, loopback" "$out/$m-zenoh-tcp"
    ./target/release/orchestrator run "$sc" --out "$out/$m-zenoh-tls" --no-plot --transport zenoh >/dev/null
    row "$m" "Zenoh TLS, loopback" "$out/$m-zenoh-tls"
    if [[ $EUID -eq 0 ]]; then
        scripts/netns-run.sh "$sc" --out "$out/$m-netns-tcp" --no-plot --zenoh-insecure >/dev/null 2>&1
        row "$m" "Zenoh TCP, one namespace per UAV" "$out/$m-netns-tcp"
        scripts/netns-run.sh "$sc" --out "$out/$m-netns-tls" --no-plot >/dev/null
        row "$m" "Zenoh TLS, one namespace per UAV" "$out/$m-netns-tls"
    fi
done
echo "run directories in $out" >&2
