#!/usr/bin/env bash
# bench/scaling.sh: solve time and nodes against the horizon and the binary grid.
#
# For every horizon (1.0, 1.5, 2.0 s: `steps` = 10, 15, 20 at period_s = 0.1) and binary grid
# (`binary_period_s` = 0.1, 0.2), a controller file extending config/controller.toml with those values
# runs push_recovery and walk_forward in-process (lockstep, warm-started as in the controller, no
# deadline). From each run's summary.json and plans.csv: certified ticks, solve time
# p50/p90/p99/max, nodes p50/max/mean, and what the robot did (fall, steps, mean velocity over
# the last 2 s). One table row per configuration and scenario goes to OUT/scaling.txt, and the
# same as one JSON record to OUT/scaling.json (format miqp-scaling/1, with the run's `meta`:
# commit, dirty, date, CPU model, CPUs, solver threads; no machine paths). To update the
# documentation: `cp OUT/scaling.json bench/scaling.json && bench/tables.py`. For cold solves as
# well, run `bench/run_bench.sh --quick --config OUT/NAME.toml` on a configuration.
#
#   bench/scaling.sh [--out DIR] [--timeout S]
#
#   --out DIR      default out/scaling (configs NAME.toml, runs NAME/SCENARIO/, scaling.txt,
#                  scaling.json)
#   --timeout S    give up on one run after S seconds (default 1200); listed as "did not finish"
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=out/scaling
limit=1200
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out=${2:?--out needs a value}; shift 2 ;;
        --timeout) limit=${2:?--timeout needs a value}; shift 2 ;;
        -h|--help) sed -n '2,/^set -euo/p' "${BASH_SOURCE[0]}" | sed -e '$d' -e 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "scaling.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
case "$out" in /*) ;; *) out="$PWD/$out" ;; esac
cd "$root"
cargo build --release
mkdir -p "$out"
table="$out/scaling.txt"
records="$out/scaling.records.jsonl" # one JSON record per run, assembled at the end
: >"$records"
started=$(date -u +%Y-%m-%dT%H:%M:%SZ)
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
            # The table row and the JSON record of this run.
            python3 - "$run" "$horizon" "$grid" "$sc" "$status" "$limit" "$records" "$out" "$root" \
                >>"$table" <<'PY'
import csv, json, sys
run, horizon, grid, sc, status, limit, records, out, root = sys.argv[1:]
rec = {"horizon_s": float(horizon), "binary_period_s": float(grid), "scenario": sc}
lead = f"{horizon:<8} {grid:<5} {sc:<14}"
if status == "0":
    s = json.load(open(f"{run}/summary.json"))
    nodes = sorted(int(r["nodes"]) for r in csv.DictReader(open(f"{run}/plans.csv")))
    u = s["solve_us"]
    v = s["com_velocity_mean"]
    robot = "fell" if s["fell"] else "ok"
    robot += f", {s['steps']} steps, v [{v[0]:.3f}, {v[1]:.3f}]"
    rec.update(status="ok", optimal_ticks=s["optimal_ticks"], ticks=s["ticks"],
               solve_ms={k: u[k] / 1e3 for k in ("p50", "p90", "p99", "max")},
               nodes={"p50": nodes[(len(nodes) + 1) // 2 - 1], "max": nodes[-1],
                      "mean": sum(nodes) / len(nodes)},
               robot={"fell": s["fell"], "steps": s["steps"], "com_velocity_mean": v})
    print(f"{lead} {s['optimal_ticks']:>3}/{s['ticks']:<5} "
          f"{u['p50']/1e3:8.2f} {u['p90']/1e3:8.2f} {u['p99']/1e3:8.2f} {u['max']/1e3:8.2f} "
          f"{rec['nodes']['p50']:6d} {rec['nodes']['max']:6d} {rec['nodes']['mean']:7.1f}  {robot}")
else:
    if status == "124":
        rec.update(status="did_not_finish", message=f"did not finish within {limit} s")
    else:
        lines = open(f"{run}.log", errors="replace").read().splitlines()
        why = lines[-1] if lines else f"exit {status}"
        # The record names files as the table's reader knows them, not by this machine's paths.
        why = why.replace(out + "/", "").replace(root + "/", "")
        rec.update(status="refused", message="refused: " + why)
    print(f"{lead} {rec['message']}")
with open(records, "a") as f:
    f.write(json.dumps(rec) + "\n")
PY
            tail -n 1 "$table"
        done
    done
done

# OUT/scaling.json: the records with the run's metadata (what bench/tables.py renders).
python3 - "$records" "$out/scaling.json" "$started" "$limit" <<'PY'
import json, os, re, subprocess, sys
records, path, started, limit = sys.argv[1:]
def git(*args):
    try:
        r = subprocess.run(["git", *args], capture_output=True, text=True)
        return r.stdout if r.returncode == 0 else None
    except OSError:
        return None
def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return "unknown"
def threads():
    # [solver] threads of config/controller.toml, the base of every configuration here.
    try:
        import tomllib
        with open("config/controller.toml", "rb") as f:
            return tomllib.load(f)["solver"]["threads"]
    except (ImportError, OSError, KeyError, ValueError):
        m = re.search(r"^threads\s*=\s*(\d+)", open("config/controller.toml").read(), re.M)
        return int(m.group(1)) if m else None
commit = (git("rev-parse", "--short", "HEAD") or "").strip() or "unknown"
meta = {
    "commit": commit,
    "dirty": commit != "unknown" and bool((git("status", "--porcelain") or "").strip()),
    "date": started,
    "cpu_model": cpu_model(),
    "cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
    "threads": threads(),
}
doc = {
    "format": "miqp-scaling/1",
    "meta": meta,
    "config": "config/controller.toml",
    "timeout_s": float(limit),
    "records": [json.loads(line) for line in open(records) if line.strip()],
}
with open(path, "w") as f:
    json.dump(doc, f, indent=2)
    f.write("\n")
PY
rm -f "$records"
echo "table: $table"
echo "json: $out/scaling.json (to update the docs: cp $out/scaling.json bench/scaling.json && bench/tables.py)"
