#!/usr/bin/env bash
# bench/scaling.sh: solve time and nodes against the horizon and the binary grid.
#
# For every horizon (1.0, 1.5, 2.0 s: `steps` = 10, 15, 20 at period_s = 0.1) and binary grid
# (`binary_period_s` = 0.1, 0.2), a controller file extending config/controller.toml with those
# values runs push_recovery and walk_forward in-process (lockstep, warm-started, no deadline).
# From each run's summary.json and plans.csv: certified ticks, solve time p50/p90/p99/max, nodes
# p50/max/mean, and what the robot did (fall, steps, mean velocity over the last 2 s). One table
# row per configuration and scenario goes to OUT/scaling.txt. For cold solves as well, run
# `bench/run_bench.sh --quick --config OUT/NAME.toml` on a configuration.
#
#   bench/scaling.sh [--out DIR] [--timeout S]
#
#   --out DIR      default out/scaling (configs NAME.toml, runs NAME/SCENARIO/, scaling.txt)
#   --timeout S    give up on one run after S seconds (default 1200); listed as "did not finish"
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=out/scaling
limit=1200
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out=${2:?--out needs a value}; shift 2 ;;
        --timeout) limit=${2:?--timeout needs a value}; shift 2 ;;
        -h|--help) sed -n '2,/^set -euo/{/^set -euo/d;p}' "${BASH_SOURCE[0]}"; exit 0 ;;
        *) echo "scaling.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
case "$out" in /*) ;; *) out="$PWD/$out" ;; esac
cd "$root"
cargo build --release
mkdir -p "$out"
table="$out/scaling.txt"
{
    echo "# $(git rev-parse --short HEAD 2>/dev/null || echo unknown), $(date -u +%Y-%m-%dT%H:%M:%SZ), $(nproc) CPUs"
    printf '%-8s %-5s %-14s %-9s %8s %8s %8s %8s %6s %6s %7s  %s\n' horizon grid scenario optimal \
        p50_ms p90_ms p99_ms max_ms n_p50 n_max n_mean robot
} >"$table"
for steps in 10 15 20; do
    for grid in 0.1 0.2; do
        horizon=$(awk -v s="$steps" 'BEGIN { printf "%.1f", s * 0.1 }')
        name="h${horizon}_g${grid}"
        cfg="$out/$name.toml"
        printf 'extends = "%s"\n[horizon]\nsteps = %s\nbinary_period_s = %s\n' \
            "$root/config/controller.toml" "$steps" "$grid" >"$cfg"
        for sc in push_recovery walk_forward; do
            run="$out/$name/$sc"
            mkdir -p "$out/$name"
            echo "== $name $sc"
            status=0
            timeout "$limit" ./target/release/sim-bridge --scenario "config/scenarios/$sc.toml" \
                --set "scenario.controller=\"$cfg\"" --out "$run" --in-process >"$run.log" 2>&1 \
                || status=$?
            if [ "$status" -eq 0 ]; then
                python3 - "$run" "$horizon" "$grid" "$sc" >>"$table" <<'PY'
import csv, json, sys
run, horizon, grid, sc = sys.argv[1:]
s = json.load(open(f"{run}/summary.json"))
nodes = sorted(int(r["nodes"]) for r in csv.DictReader(open(f"{run}/plans.csv")))
u = s["solve_us"]
robot = "fell" if s["fell"] else "ok"
robot += f", {s['steps']} steps, v [{s['com_velocity_mean'][0]:.3f}, {s['com_velocity_mean'][1]:.3f}]"
print(f"{horizon:<8} {grid:<5} {sc:<14} {s['optimal_ticks']:>3}/{s['ticks']:<5} "
      f"{u['p50']/1e3:8.2f} {u['p90']/1e3:8.2f} {u['p99']/1e3:8.2f} {u['max']/1e3:8.2f} "
      f"{nodes[len(nodes)//2]:6d} {nodes[-1]:6d} {sum(nodes)/len(nodes):7.1f}  {robot}")
PY
            elif [ "$status" -eq 124 ]; then
                printf '%-8s %-5s %-14s did not finish within %s s\n' "$horizon" "$grid" "$sc" "$limit" >>"$table"
            else
                printf '%-8s %-5s %-14s refused: %s\n' "$horizon" "$grid" "$sc" "$(tail -n 1 "$run.log")" >>"$table"
            fi
            tail -n 1 "$table"
        done
    done
done
echo "table: $table"
