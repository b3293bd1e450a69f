#!/usr/bin/env python3
"""The round trip outside the solve, with the spin-waits off and on (bench/round_trip.sh).

Runs `sim-bridge` on a lockstep scenario in co-process mode with both processes under
SCHED_FIFO (the bridge at --rt-priority, the controller at runtime.sched_fifo_priority), RUNS
times per mode, the modes interleaved (off, on, off, on, ...) so that both see the same load:

- off: the controller blocks on the state event at once (runtime.spin_wait_us = 0) and the
  bridge blocks on the plan event;
- on: the controller polls for the next state for runtime.spin_wait_us after each tick and the
  bridge polls for the plan (--spin-wait-us) at SCHED_FIFO priority 1.

From every run's plans.csv it takes the four legs of each plan from a solve (to_controller,
before_solve, after_solve, to_bridge), their sum (the round trip outside the solve) and the
solve time, and writes p50/p99/max (nearest rank) per run and pooled per mode, over all ticks
and over the steady ticks (every run's first tick left out: the first state of a session finds
the controller idle and its caches cold, as the allocation counters leave it out too). The JSON
(format miqp-round-trip/1) records the commit, date, CPU model, CPU count, solver threads and
the load average before every run. A measurement, not a test: it asserts nothing about time.
"""
import argparse
import csv
import datetime
import json
import math
import os
import subprocess
import sys
import tempfile

from progress import Progress
from provenance import cpu_model, git

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LEGS = ["to_controller", "before_solve", "after_solve", "to_bridge"]


def pct(xs, p):
    xs = sorted(xs)
    return xs[max(0, math.ceil(p / 100 * len(xs)) - 1)]


def stats(xs):
    return {"p50": pct(xs, 50), "p99": pct(xs, 99), "max": max(xs), "n": len(xs)}


def load_average():
    with open("/proc/loadavg", encoding="utf-8") as f:
        return [float(v) for v in f.read().split()[:3]]


def samples(plans_csv):
    """Per plan from a solve: (state_seq, {leg: µs}, total µs, solve µs)."""
    out = []
    with open(plans_csv, encoding="utf-8") as f:
        for r in csv.DictReader(f):
            if not r["to_controller_us"]:
                continue  # a fallback plan: no solve, no legs
            legs = {k: float(r[f"{k}_us"]) for k in LEGS}
            out.append((int(r["state_seq"]), legs, sum(legs.values()), float(r["solve_us"])))
    return out


def summarise(rows):
    s = {k: stats([r[1][k] for r in rows]) for k in LEGS}
    s["total"] = stats([r[2] for r in rows])
    s["solve"] = stats([r[3] for r in rows])
    return s


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=10, help="runs per mode (default 10)")
    p.add_argument("--scenario", default="config/scenarios/push_recovery.toml")
    p.add_argument("--out", default="out/round_trip.json", help="the JSON (default %(default)s)")
    p.add_argument("--bridge-priority", type=int, default=60)
    p.add_argument("--controller-priority", type=int, default=50)
    p.add_argument("--controller-spin-us", type=float, default=250.0,
                   help="runtime.spin_wait_us when on (default %(default)s)")
    p.add_argument("--bridge-spin-us", type=int, default=100000,
                   help="--spin-wait-us of the bridge when on (default %(default)s)")
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "sim-bridge"))
    a = p.parse_args(argv)
    if a.runs < 1:
        p.error(f"--runs: must be at least 1, got {a.runs}")
    common = ["--scenario", os.path.join(ROOT, a.scenario) if not os.path.isabs(a.scenario)
              else a.scenario, "--rt-priority", str(a.bridge_priority), "--set",
              f"controller.runtime.sched_fifo_priority={a.controller_priority}"]
    modes = {
        "off": ["--set", "controller.runtime.spin_wait_us=0"],
        "on": ["--set", f"controller.runtime.spin_wait_us={a.controller_spin_us:g}",
               "--spin-wait-us", str(a.bridge_spin_us)],
    }
    runs = {m: [] for m in modes}
    with tempfile.TemporaryDirectory() as tmp, \
            Progress("round_trip: runs", a.runs * len(modes)) as progress:
        for i in range(a.runs):
            for m, extra in modes.items():
                out = os.path.join(tmp, f"{m}_{i}")
                progress.update(done=sum(map(len, runs.values())), what=f"spin {m}, run {i}")
                la = load_average()
                r = subprocess.run([a.bin, *common, "--out", out, *extra], capture_output=True,
                                   text=True)
                if r.returncode != 0:
                    print(f"round_trip: run {m} {i} failed (exit {r.returncode}):\n{r.stderr}",
                          file=sys.stderr)
                    return 1
                rows = samples(os.path.join(out, "plans.csv"))
                if not rows:
                    print(f"round_trip: run {m} {i}: no plan from a solve", file=sys.stderr)
                    return 1
                runs[m].append({"load_average": la, "rows": rows})
                s = summarise(rows)
                progress.say(f"{m:3s} run {i}: load {la[0]:4.1f}  " + "  ".join(
                    f"{k} {s[k]['p50']:.1f}/{s[k]['p99']:.1f}" for k in LEGS + ["total"])
                    + f"  solve p50 {s['solve']['p50']:.0f}")
    threads = None
    try:
        import tomllib
        with open(os.path.join(ROOT, "config", "controller.toml"), "rb") as f:
            threads = tomllib.load(f).get("solver", {}).get("threads")
    except (ImportError, OSError):
        pass
    report = {
        "format": "miqp-round-trip/1",
        "meta": {
            "commit": git("rev-parse", "--short", "HEAD") or "unknown",
            "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "cpu_model": cpu_model(),
            "cpus": os.cpu_count(),
            "threads": threads,
        },
        "scenario": a.scenario,
        "runs_per_mode": a.runs,
        "settings": {
            "bridge_priority": a.bridge_priority,
            "controller_priority": a.controller_priority,
            "controller_spin_us": a.controller_spin_us,
            "bridge_spin_us": a.bridge_spin_us,
        },
        "modes": {},
    }
    for m, rs in runs.items():
        every = [row for r in rs for row in r["rows"]]
        steady = [row for r in rs for row in r["rows"][1:]]
        report["modes"][m] = {
            "args": modes[m],
            "load_average": [r["load_average"][0] for r in rs],
            "all": summarise(every),
            "steady": summarise(steady) if steady else None,
            "runs": [summarise(r["rows"]) for r in rs],
        }
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1)
        f.write("\n")
    for m in modes:
        s = report["modes"][m]["steady"] or report["modes"][m]["all"]
        print(f"{m}: steady ticks, p50/p99/max (µs): " + "  ".join(
            f"{k} {s[k]['p50']:.1f}/{s[k]['p99']:.1f}/{s[k]['max']:.1f}"
            for k in LEGS + ["total"]))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
