#!/usr/bin/env bash
# bench/scaling.sh: solve time and nodes against the horizon and the binary grid.
#
# For every horizon (1.0, 1.5, 2.0 s: `steps` = 10, 15, 20 at period_s = 0.1) and binary grid
# (`binary_period_s` = 0.1, 0.2), a copy of config/controller.toml with those values is run
# through `bench/run_bench.sh --quick` (push_recovery and walk_forward, in-process, every tick
# dumped and solved cold and warm by `controller bench`). The `(all)` rows of each run are
# collected into OUT/scaling.txt.
#
#   bench/scaling.sh [--out DIR] [--timeout S]
#
#   --out DIR      default out/scaling; one run_bench.sh output directory per configuration
#                  (h1.0_g0.1, ...), plus the configs and scaling.txt
#   --timeout S    give up on a configuration after S seconds (default 1800); it is then listed
#                  as "did not finish" with how far it got
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=out/scaling
limit=1800
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out=${2:?--out needs a value}; shift 2 ;;
        --timeout) limit=${2:?--timeout needs a value}; shift 2 ;;
        -h|--help) sed -n '2,16p' "${BASH_SOURCE[0]}"; exit 0 ;;
        *) echo "scaling.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
case "$out" in /*) ;; *) out="$PWD/$out" ;; esac
mkdir -p "$out"
table="$out/scaling.txt"
: >"$table"
for steps in 10 15 20; do
    for grid in 0.1 0.2; do
        horizon=$(awk -v s="$steps" 'BEGIN { printf "%.1f", s * 0.1 }')
        name="h${horizon}_g${grid}"
        cfg="$out/$name.toml"
        sed -e "s/^steps = .*/steps = $steps/" -e "s/^binary_period_s = .*/binary_period_s = $grid/" \
            "$root/config/controller.toml" >"$cfg"
        echo "== $name (horizon $horizon s, binaries every $grid s)"
        status=0
        timeout "$limit" "$root/bench/run_bench.sh" --quick --config "$cfg" --out "$out/$name" \
            >"$out/$name.log" 2>&1 || status=$?
        {
            echo "## horizon $horizon s, binary grid $grid s"
            if [ "$status" -eq 0 ]; then
                grep -E '^(scenario|push_recovery|walk_forward|\(all\)) ' "$out/$name/bench.txt"
            else
                echo "did not finish (exit $status after at most $limit s); last lines:"
                tail -n 3 "$out/$name.log"
            fi
            echo
        } | tee -a "$table"
    done
done
echo "table: $table"
