#!/usr/bin/env bash
# bench/controller_gap.sh: how long the controller may be gone before the robot falls.
#
# For a standing robot and a robot walking at 0.2 m/s, in realtime with the bridge attached to a
# separately started controller (config/controller_realtime.toml): after 3 s the controller is
# killed with SIGKILL, a new one is started GAP seconds later, and the run goes on to 10 s. While
# the controller is gone the bridge executes the last plan it has and then stands; the row says
# whether the robot fell, when, and the silence the bridge measured (last plan before → first
# plan after). The result (format miqp-controller-gap/1: commit, date, CPU model, the runs) is
# printed and written as JSON.
#
#   bench/controller_gap.sh [--out FILE] [--gaps "0.25 0.5 1 2 4"] [--repeat N]
#                           [--modes "standing walking"]
#
# --repeat N runs each gap N times, the kill 0.13 s later each time (another phase of the gait).
# Builds the release binaries first. Each run takes about 11 s of wall clock. Exit code 2 on a
# usage or set-up error; a fall is a result, not an error.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
out="out/controller_gap.json"
gaps="0.25 0.5 1 2 4"
repeat=1
modes="standing walking"
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out="$2"; shift 2 ;;
        --gaps) gaps="$2"; shift 2 ;;
        --repeat) repeat="$2"; shift 2 ;;
        --modes) modes="$2"; shift 2 ;;
        -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
        *) echo "controller_gap.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done
[[ "$repeat" =~ ^[1-9][0-9]*$ ]] || { echo "controller_gap.sh: --repeat: $repeat is not a positive count" >&2; exit 2; }
for m in $modes; do
    [[ "$m" == standing || "$m" == walking ]] || { echo "controller_gap.sh: --modes: $m is not standing or walking" >&2; exit 2; }
done
for g in $gaps; do
    [[ "$g" =~ ^[0-9]+(\.[0-9]+)?$ ]] || { echo "controller_gap.sh: --gaps: $g is not a number of seconds" >&2; exit 2; }
done

(cd "$root" && cargo build --release -q -p controller -p sim-bridge) || exit 2
tmp="$(mktemp -d)"
# Copies of the binaries: a rebuild during the runs does not change what they run.
bin="$tmp/bin"
mkdir -p "$bin"
cp "$root/target/release/controller" "$root/target/release/sim-bridge" "$bin/"
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
    rm -rf "$tmp"
}
# Interrupted: end what runs and remove the temporary folder (at the end: below).
trap 'cleanup; exit 130' INT TERM

scenario() { # name vx
    cat > "$tmp/$1.toml" <<EOF
name = "$1"
duration_s = 10.0
clock = "realtime"
robot = "$root/config/robots/icub.toml"
controller = "$root/config/controller_realtime.toml"
simulator = "reduced"

[[velocity]]
start_s = 0.0
vel_mps = [$2, 0.0]
EOF
}
scenario standing 0.0
scenario walking 0.2

controller() { # prefix log: starts it in this shell (so that `wait` reaps it); pid in $!
    # The trap reset before the exec: a signal to the child before it execs must not run it.
    (trap - INT TERM; exec "$bin/controller" run --config "$root/config/controller_realtime.toml" \
        --robot "$root/config/robots/icub.toml" --ipc-prefix "$1" \
        --set controller.runtime.mlockall=false 2> "$2" > /dev/null) &
}

rows="$tmp/rows.jsonl"
: > "$rows"
# A run that fails (a process that would not start, a missing summary) is reported and skipped,
# not the end of the measurement.
set +e
for mode in $modes; do
    for gap in $gaps; do
      for k in $(seq 0 $((repeat - 1))); do
        prefix="gap$$_${mode}_${gap//./_}_${k}_"
        run="$tmp/$mode-$gap-$k"
        controller "$prefix" "$tmp/c1.log"; c1=$!; pids+=("$c1")
        sleep 0.5
        (trap - INT TERM; exec "$bin/sim-bridge" --scenario "$tmp/$mode.toml" --attach \
            --ipc-prefix "$prefix" --out "$run" > /dev/null 2> "$tmp/bridge.log") &
        b=$!; pids+=("$b")
        sleep "$(python3 -c "print(3 + 0.13 * $k)")"
        kill -9 "$c1" 2>/dev/null || true; wait "$c1" 2>/dev/null || true
        sleep "$gap"
        controller "$prefix" "$tmp/c2.log"; c2=$!; pids+=("$c2")
        wait "$b" || true
        kill -TERM "$c2" 2>/dev/null || true; wait "$c2" 2>/dev/null || true
        "$bin/controller" cleanup --ipc-prefix "$prefix" > /dev/null || true
        [ -f "$run/summary.json" ] || { echo "run $mode $gap #$k: no summary (bridge log: $(tail -n 2 "$tmp/bridge.log"))" >&2; continue; }
        python3 - "$run/summary.json" "$mode" "$gap" "$k" >> "$rows" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
rt = s.get("realtime") or {}
print(json.dumps({
    "mode": sys.argv[2],
    "gap_s": float(sys.argv[3]),
    "fell": s["fell"],
    "fall_time_s": s.get("fall_time_s"),
    "silences": rt.get("controller_silences"),
    "longest_silence_s": rt.get("longest_silence_s"),
    "stand_steps": s.get("stand_steps"),
    "kill_offset_s": 0.13 * int(sys.argv[4]),
}))
EOF
        tail -n 1 "$rows"
      done
    done
done

set -e
mkdir -p "$(dirname "$out")"
python3 - "$rows" "$out" <<'EOF'
import json, platform, subprocess, sys, datetime
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
def cmd(*a):
    try:
        return subprocess.run(a, capture_output=True, text=True, check=True).stdout.strip()
    except Exception:
        return None
cpu = None
try:
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
except OSError:
    pass
doc = {
    "format": "miqp-controller-gap/1",
    "commit": cmd("git", "rev-parse", "--short", "HEAD"),
    "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    "machine": {"cpu": cpu, "cores": __import__("os").cpu_count(), "kernel": platform.release()},
    "runs": rows,
}
json.dump(doc, open(sys.argv[2], "w"), indent=2)
for mode in ("standing", "walking"):
    ok = [r["gap_s"] for r in rows if r["mode"] == mode and not r["fell"]]
    bad = [r["gap_s"] for r in rows if r["mode"] == mode and r["fell"]]
    print(f"{mode}: survived gaps {ok} s, fell at {bad} s")
print(f"written {sys.argv[2]}")
EOF
cleanup
