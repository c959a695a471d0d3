#!/usr/bin/env bash
# Flies a mission with every UAV agent on its own network "host": one network namespace per
# UAV and one for the plant and the orchestrator, joined by veth links to a bridge in the
# plant's namespace. The agents talk over Zenoh (the plant is the run's router at
# tls/10.77.0.1:7447; TLS with the run's own CA and a certificate per process, and the router's
# access control per key; `--zenoh-insecure` among the run options flies over plain TCP), never
# over shared memory. Link cuts are real: `--cut K@S` takes UAV K's
# veth down once the mission's clock (trajectory.csv) has passed S seconds; a paced run
# (`--speed 1`) makes that a wall-clock time too.
# Everything it creates (namespaces, veths, processes) is removed at the end, also on Ctrl-C.
#
# Usage (as root):
#   scripts/netns-run.sh SCENARIO --out DIR [--cut K@S ...] [--restore K@S ...] [RUN OPTIONS ...]
# --restore K@S brings UAV K's veth up again at mission time S (a host that comes back).
# With `--vehicles mavlink` among the run options each UAV also gets its own vehicle link: a
# second veth between its namespace (10.78.K.2) and the plant's (10.78.K.1), as a companion
# computer's cable to its autopilot is not its radio; `--cut-vehicle K@S` takes that one down
# (its vehicle's offboard-loss failsafe holds and lands it, its agent finds it silent and
# leaves, the others re-form).
# e.g. scripts/netns-run.sh scenarios/fire6.toml --out runs/hosts
#      scripts/netns-run.sh scenarios/fire6-nofault.toml --out runs/cut --speed 1 --cut 6@50
set -euo pipefail
cd "$(dirname "$0")/.."

die() { echo "error: $*" >&2; exit 2; }
[[ $# -ge 1 ]] || die "usage: scripts/netns-run.sh SCENARIO --out DIR [--cut K@S ...] [run options]"
[[ $EUID -eq 0 ]] || die "network namespaces need root"
command -v ip >/dev/null || die "the ip command (iproute2) is missing"
scenario=$1
shift
out=""
cuts=()
extra=()
while [[ $# -gt 0 ]]; do
    case $1 in
        --out) out=${2:?--out needs a directory}; shift 2 ;;
        --cut) [[ ${2:-} =~ ^[0-9]+@[0-9.]+$ ]] || die "--cut takes UAV@SECONDS, got '${2:-}'"; cuts+=("down:$2"); shift 2 ;;
        --restore) [[ ${2:-} =~ ^[0-9]+@[0-9.]+$ ]] || die "--restore takes UAV@SECONDS, got '${2:-}'"; cuts+=("up:$2"); shift 2 ;;
        --cut-vehicle) [[ ${2:-} =~ ^[0-9]+@[0-9.]+$ ]] || die "--cut-vehicle takes UAV@SECONDS, got '${2:-}'"; cuts+=("vdown:$2"); shift 2 ;;
        *) extra+=("$1"); shift ;;
    esac
done
[[ -n $out ]] || die "--out DIR is required"

bin=./target/release
[[ -x $bin/orchestrator && -x $bin/agent && -x $bin/plant ]] || cargo build --release --workspace --bins
n=$($bin/orchestrator validate "$scenario" | sed -n 's/^[^:]*: \([0-9]*\) UAVs.*/\1/p')
[[ -n $n ]] || die "cannot read the number of UAVs of $scenario"
(( n <= 250 )) || die "$n UAVs: this script addresses at most 250"

tag="n$$"            # short: interface names have at most 15 characters
plant_ns="${tag}p"
orch=""

cleanup() {
    trap - EXIT INT TERM
    if [[ -n $orch ]] && kill -0 "$orch" 2>/dev/null; then
        kill -TERM "$orch" 2>/dev/null || true
        for _ in $(seq 50); do kill -0 "$orch" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$orch" 2>/dev/null || true
    fi
    jobs -p | xargs -r kill 2>/dev/null || true
    for ns in $(ip netns list | awk '{print $1}' | grep -E "^${tag}(p|a[0-9]+)$" || true); do
        ip netns pids "$ns" 2>/dev/null | xargs -r kill -KILL 2>/dev/null || true
        ip netns del "$ns" 2>/dev/null || true
    done
}
trap cleanup EXIT
trap 'exit 130' INT TERM

ip netns add "$plant_ns"
ip -n "$plant_ns" link set lo up
ip -n "$plant_ns" link add br0 type bridge
ip -n "$plant_ns" addr add 10.77.0.1/16 dev br0
ip -n "$plant_ns" link set br0 up
for k in $(seq 1 "$n"); do
    ns="${tag}a$k"
    ip netns add "$ns"
    ip -n "$ns" link set lo up
    ip link add "v$k$tag" type veth peer name "p$k$tag"
    ip link set "v$k$tag" netns "$ns"
    ip link set "p$k$tag" netns "$plant_ns"
    ip -n "$ns" addr add "10.77.1.$k/16" dev "v$k$tag"
    ip -n "$ns" link set "v$k$tag" up
    ip -n "$plant_ns" link set "p$k$tag" master br0 up
done
echo "netns-run: $n UAV namespaces ${tag}a1..${tag}a$n, plant and orchestrator in $plant_ns"
mavlink=0
for a in "${extra[@]}"; do [[ $a == mavlink ]] && mavlink=1; done
if (( mavlink )); then
    for k in $(seq 1 "$n"); do
        ns="${tag}a$k"
        ip link add "w$k$tag" type veth peer name "q$k$tag"
        ip link set "w$k$tag" netns "$ns"
        ip link set "q$k$tag" netns "$plant_ns"
        ip -n "$ns" addr add "10.78.$k.2/24" dev "w$k$tag"
        ip -n "$ns" link set "w$k$tag" up
        ip -n "$plant_ns" addr add "10.78.$k.1/24" dev "q$k$tag"
        ip -n "$plant_ns" link set "q$k$tag" up
        extra+=(--vehicle-peer "$k=10.78.$k.2:$((14540 + k - 1))")
    done
    extra+=(--vehicle-listen 0.0.0.0 --mavlink-port 14540)
    echo "netns-run: a vehicle link per UAV, 10.78.K.1 (plant) - 10.78.K.2 (UAV K)"
fi

mkdir -p "$(dirname "$out")"
scheme=tls
for a in "${extra[@]}"; do [[ $a == --zenoh-insecure ]] && scheme=tcp; done
ip netns exec "$plant_ns" $bin/orchestrator run "$scenario" --out "$out" --transport zenoh \
    --zenoh-endpoint $scheme/10.77.0.1:7447 --agent-netns "${tag}a{id}" "${extra[@]}" &
orch=$!

mission_time() { tail -n 1 "$out/trajectory.csv" 2>/dev/null | cut -d, -f1 || true; }
for c in "${cuts[@]}"; do
    dir=${c%%:*}
    c=${c#*:}
    dev=p
    if [[ $dir == vdown ]]; then
        (( mavlink )) || die "--cut-vehicle needs --vehicles mavlink"
        dir=down
        dev=q
    fi
    k=${c%@*}
    s=${c#*@}
    (( k >= 1 && k <= n )) || die "--cut/--restore $c: the mission has UAVs 1..$n"
    (
        # The plant writes trajectory.csv in whole sample times at least every 100 ms.
        while kill -0 "$orch" 2>/dev/null; do
            t=$(mission_time || true)
            if [[ $t =~ ^[0-9.]+$ ]] && awk -v t="$t" -v s="$s" 'BEGIN { exit !(t >= s) }'; then
                ip -n "$plant_ns" link set "$dev$k$tag" "$dir"
                echo "netns-run: UAV $k's $([[ $dev == q ]] && echo vehicle link || echo link) $dir at mission time $t s"
                break
            fi
            sleep 0.02
        done
    ) &
done

set +e
wait "$orch"
status=$?
orch=""
set -e
exit "$status"
