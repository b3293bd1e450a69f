#!/usr/bin/env python3
"""bench/soak_walking.py: walking soaks of the shipped model against the paper's support box.

Runs `sim-bridge soak` (lockstep co-process, seeded pushes and velocity commands, docs/stress.md)
for every seed, once with the shipped files and once with the model of the paper's bounding box:
`constraints.support_cuts = false` and the robot file without its optional `max_com_offset_m`
and `max_single_support_s` (written to a scratch file). Each run stops at its fall. Writes one
JSON (format miqp-soak-walking/1: commit, date, CPU model, the runs: variant, seed, simulated
time, fall, steps, pushes, solve p50/p99/max) that bench/tables.py renders as `soak-walking`.

    bench/soak_walking.py [--out FILE] [--seeds "1 2 3"] [--duration-s S]
                          [--velocity-fraction F] [--push-fraction F] [--bin DIR]

Uses the release binaries in target/release (or --bin). Exit code 2 on a usage or set-up error;
a fall is a result, not an error.
"""

import argparse
import datetime
import json
import os
import re
import subprocess
import sys
import tempfile

from progress import Progress
from provenance import cpu_model, git

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ROBOT = os.path.join("config", "robots", "icub.toml")
OPTIONAL_LIMITS = ("max_com_offset_m", "max_single_support_s")


def paper_robot(scratch):
    """The shipped robot file without the optional limits the paper's model lacks."""
    with open(os.path.join(ROOT, ROBOT), encoding="utf-8") as f:
        lines = [l for l in f if not re.match(r"\s*(%s)\s*=" % "|".join(OPTIONAL_LIMITS), l)]
    path = os.path.join(scratch, "robot_paper_box.toml")
    with open(path, "w", encoding="utf-8") as f:
        f.writelines(lines)
    return path


def soak(bridge, out, seed, a, extra):
    cmd = [bridge, "soak", "--duration-s", str(a.duration_s), "--seed", str(seed),
           "--velocity-fraction", str(a.velocity_fraction), "--push-fraction",
           str(a.push_fraction), "--out", out, *extra]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    path = os.path.join(out, "soak.json")
    if not os.path.exists(path):
        sys.exit(f"soak_walking.py: `{' '.join(cmd)}` wrote no soak.json (exit {r.returncode}):"
                 f"\n{r.stderr.strip()}")
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=os.path.join("out", "soak_walking.json"))
    p.add_argument("--seeds", default="1 2 3 4 5 6")
    p.add_argument("--duration-s", type=float, default=300.0)
    p.add_argument("--velocity-fraction", type=float, default=0.5)
    p.add_argument("--push-fraction", type=float, default=0.6)
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release"))
    a = p.parse_args(argv)
    try:
        seeds = [int(s) for s in a.seeds.split()]
    except ValueError:
        p.error(f"--seeds: {a.seeds!r} is not a list of integers")
    if not seeds or a.duration_s <= 0:
        p.error("--seeds must name a seed and --duration-s be positive")
    bridge = os.path.join(a.bin, "sim-bridge")
    if not os.access(bridge, os.X_OK):
        print(f"soak_walking.py: {bridge} is missing: cargo build --release", file=sys.stderr)
        return 2
    started = datetime.datetime.now(datetime.timezone.utc)
    runs = []
    with tempfile.TemporaryDirectory(prefix="soak_walking_") as scratch, \
            Progress("soak_walking: runs", 2 * len(seeds)) as progress:
        variants = {
            "shipped": [],
            "paper box": ["--robot", paper_robot(scratch),
                          "--set", "controller.constraints.support_cuts=false"],
        }
        for seed in seeds:
            for name, extra in variants.items():
                out = os.path.join(scratch, f"{name.replace(' ', '_')}_{seed}")
                progress.update(what=f"seed {seed} {name} ({a.duration_s:g} s simulated)")
                s = soak(bridge, out, seed, a, extra)
                progress.update(done=len(runs) + 1)
                runs.append({"variant": name, "seed": seed, "simulated_s": s["simulated_s"],
                             "fell": s["fell"], "fall_time_s": s["fall_time_s"],
                             "steps": s["steps"], "pushes": s["pushes"],
                             "unavoidable": s.get("unavoidable_fall_ticks"),
                             "solve_us": s["solve_us"]})
                fell = f"fell at {s['fall_time_s']:.1f} s" if s["fell"] else "no fall"
                progress.say(f"seed {seed} {name}: {fell}, {s['steps']} steps, solve p99 "
                             f"{s['solve_us'][1] / 1e3:.0f} ms")
    report = {
        "format": "miqp-soak-walking/1",
        "commit": git("rev-parse", "--short", "HEAD"),
        "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
        "date": started.strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": {"cpu": cpu_model(), "cores": os.cpu_count()},
        "duration_s": a.duration_s, "velocity_fraction": a.velocity_fraction,
        "push_fraction": a.push_fraction, "runs": runs,
    }
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w", encoding="utf-8") as f:
        json.dump(report, f, indent=2)
        f.write("\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
