#!/usr/bin/env python3
"""bench/aarch64.py: the aarch64 build checked against x86-64 under qemu-user (docs/cross-build.md).

Cross-builds the robot's binaries (deploy/build-aarch64.sh), then, with every aarch64 program run
by `qemu-aarch64 -L /usr/aarch64-linux-gnu`:

1. the solver's unit tests and its instance-file test (`cargo nextest run --target
   aarch64-unknown-linux-gnu -p miqp --profile aarch64`, .config/nextest.toml says what the
   profile leaves out and why);
2. `controller solve` on the MIQPs of the shipped scenarios push_recovery and walk_forward (every
   tick dumped by a native in-process run, every --stride-th one solved) by the native and the
   aarch64 controller: same status, objectives within --obj-rtol of each other;
3. a lockstep co-process run of walk_forward (--lockstep-s seconds, `threads = 1`), natively and
   with both the bridge and the controller aarch64: the same footsteps to --step-tol m, the
   same contact sequence (log.csv's contact columns, row by row) and the same plan statuses.

Writes OUT/aarch64.json (format miqp-aarch64/1: commit, date, machine, qemu version, binary
sizes, every solve, the qemu/native solve-time ratio, the run comparison, each step's duration)
and prints a summary; `bench/tables.py` renders the committed copy, bench/aarch64.json, into
docs/cross-build.md. The solve-time ratio is an emulator's figure, not a robot's.

    bench/aarch64.py [--out DIR] [--stride N] [--lockstep-s S] [--obj-rtol R] [--step-tol M]

Exit code 0 when everything matches, 1 when a check fails (each failure is printed, naming the
instance, footstep or row), 2 when a tool is missing or a command fails to run. CI (.ci/run) runs
it after the x86-64 tests.
"""

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import time

from progress import Progress
from provenance import cpu_model, git

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TARGET_DIR = os.path.abspath(os.environ.get("CARGO_TARGET_DIR") or os.path.join(ROOT, "target"))
TARGET = "aarch64-unknown-linux-gnu"
SYSROOT = "/usr/aarch64-linux-gnu"
QEMU = ["qemu-aarch64", "-L", SYSROOT]
SCENARIOS = ["push_recovery", "walk_forward"]
LOCKSTEP_SCENARIO = "walk_forward"
CONTACT_COLUMNS = ["left_contact", "right_contact"]


class SetupError(Exception):
    """A tool is missing or a command could not run (exit code 2)."""


# ---- the comparisons (tested by bench/test_aarch64.py) --------------------------------------


def rel_diff(a, b):
    """|a − b| relative to the larger magnitude (0 when both are 0, inf when one is missing)."""
    if a is None or b is None:
        return 0.0 if a is b else float("inf")
    scale = max(abs(a), abs(b))
    return 0.0 if scale == 0 else abs(a - b) / scale


def compare_solves(name, native, emulated, rtol):
    """The problems between two `controller solve` results of one instance (empty: they agree)."""
    problems = []
    if native["status"] != emulated["status"]:
        problems.append(f"{name}: status {native['status']} on x86-64, "
                        f"{emulated['status']} on aarch64")
    d = rel_diff(native["objective"], emulated["objective"])
    if d > rtol:
        problems.append(f"{name}: objective {native['objective']!r} on x86-64, "
                        f"{emulated['objective']!r} on aarch64 (relative difference {d:.3g} > "
                        f"{rtol:g})")
    return problems


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def footstep_diffs(a, b, tol):
    """(problems, largest |Δx|, |Δy|) between two `summary.json` footstep lists."""
    problems, worst = [], 0.0
    if len(a) != len(b):
        problems.append(f"{len(a)} footsteps on x86-64, {len(b)} on aarch64")
    for i, (fa, fb) in enumerate(zip(a, b)):
        if fa["foot"] != fb["foot"] or fa["t"] != fb["t"]:
            problems.append(f"footstep {i}: {fa['foot']} at t = {fa['t']} s on x86-64, "
                            f"{fb['foot']} at t = {fb['t']} s on aarch64")
            continue
        d = max(abs(fa["x"] - fb["x"]), abs(fa["y"] - fb["y"]))
        worst = max(worst, d)
        if d > tol:
            problems.append(f"footstep {i} ({fa['foot']}, t = {fa['t']} s): "
                            f"({fa['x']!r}, {fa['y']!r}) on x86-64, ({fb['x']!r}, {fb['y']!r}) "
                            f"on aarch64, {d:.3g} m apart (> {tol:g} m)")
    return problems, worst


def sequence_diff(a, b, columns, what):
    """The first row where the `columns` of two CSV row lists differ, as a problem list."""
    if len(a) != len(b):
        return [f"{what}: {len(a)} rows on x86-64, {len(b)} on aarch64"]
    for i, (ra, rb) in enumerate(zip(a, b)):
        va, vb = [ra[c] for c in columns], [rb[c] for c in columns]
        if va != vb:
            at = f" (t = {ra['t']} s)" if "t" in ra else ""
            return [f"{what}: row {i + 1}{at} has {'/'.join(columns)} = {'/'.join(va)} on "
                    f"x86-64, {'/'.join(vb)} on aarch64"]
    return []


def compare_runs(native_dir, emulated_dir, tol):
    """Compares two run directories: (problems, facts). Footsteps to `tol` m, the contact
    sequence and the plan statuses exactly; `facts` holds what was compared."""
    def load(d):
        with open(os.path.join(d, "summary.json"), encoding="utf-8") as f:
            s = json.load(f)
        return s, read_csv(os.path.join(d, "log.csv")), read_csv(os.path.join(d, "plans.csv"))

    (sa, la, pa), (sb, lb, pb) = load(native_dir), load(emulated_dir)
    problems, worst = footstep_diffs(sa["footsteps"], sb["footsteps"], tol)
    problems += sequence_diff(la, lb, CONTACT_COLUMNS, "contact sequence (log.csv)")
    problems += sequence_diff(pa, pb, ["status"], "plan statuses (plans.csv)")
    for s, where in ((sa, "x86-64"), (sb, "aarch64")):
        if s["fell"]:
            problems.append(f"the robot fell on {where} at t = {s['fall_time_s']} s")
    with open(os.path.join(native_dir, "log.csv"), "rb") as fa, \
            open(os.path.join(emulated_dir, "log.csv"), "rb") as fb:
        identical = fa.read() == fb.read()
    facts = {
        "footsteps": len(sa["footsteps"]),
        "max_footstep_diff_m": worst,
        "log_rows": len(la),
        "plans": len(pa),
        "log_csv_identical": identical,
        "fell": sa["fell"] or sb["fell"],
    }
    return problems, facts


# ---- running things -------------------------------------------------------------------------


def run(cmd, what, capture=True, cwd=ROOT):
    """Runs `cmd`; its stdout if `capture`. A failure to start or a non-zero exit is a
    SetupError naming `what` (with the command's stderr)."""
    try:
        r = subprocess.run(cmd, cwd=cwd, text=True, capture_output=capture)
    except OSError as e:
        raise SetupError(f"{what}: cannot run {cmd[0]}: {e}") from e
    if r.returncode != 0:
        tail = (r.stderr or "").strip().splitlines()[-15:] if capture else []
        raise SetupError(f"{what} failed (exit code {r.returncode}): {' '.join(cmd)}"
                         + "".join(f"\n    {line}" for line in tail))
    return r.stdout


def timed(durations, key, fn, *args):
    start = time.monotonic()
    try:
        return fn(*args)
    finally:
        durations[key] = round(time.monotonic() - start, 1)


def check_tools():
    missing = [t for t in ("qemu-aarch64", "cargo", "cargo-nextest") if shutil.which(t) is None]
    if not os.path.exists(os.path.join(SYSROOT, "lib", "ld-linux-aarch64.so.1")):
        missing.append(f"the aarch64 loader in {SYSROOT} (Debian: libc6-arm64-cross)")
    if missing:
        raise SetupError("missing: " + ", ".join(missing) + " (Debian: qemu-user; cargo install "
                         "cargo-nextest)")


def build(out):
    """Both builds; returns the sizes of the aarch64 binaries, as built and stripped."""
    run(["cargo", "build", "--release", "--bin", "controller", "--bin", "sim-bridge"],
        "the native build", capture=False)
    stripped = os.path.join(out, "bin")
    run([os.path.join(ROOT, "deploy", "build-aarch64.sh"), "--out", stripped],
        "deploy/build-aarch64.sh", capture=False)
    built = os.path.join(TARGET_DIR, TARGET, "release")
    return [{"name": b, "bytes": os.path.getsize(os.path.join(built, b)),
             "stripped_bytes": os.path.getsize(os.path.join(stripped, b))}
            for b in ("controller", "sim-bridge")]


def unit_tests():
    run(["cargo", "nextest", "run", "--release", "--target", TARGET, "-p", "miqp",
         "--profile", "aarch64"], "the solver's tests under qemu-aarch64", capture=False)


def native_bin(name):
    return os.path.join(TARGET_DIR, "release", name)


def aarch64_bin(name):
    return os.path.join(TARGET_DIR, TARGET, "release", name)


def scenario(name):
    return os.path.join(ROOT, "config", "scenarios", name + ".toml")


def dump_instances(out, stride):
    """Dumps every tick of the SCENARIOS natively; returns every `stride`-th file."""
    files = []
    for name in SCENARIOS:
        dump = os.path.join(out, "dumps", name)
        shutil.rmtree(dump, ignore_errors=True)
        run([native_bin("sim-bridge"), "--scenario", scenario(name), "--in-process",
             "--set", "controller.solver.threads=1", "--out", os.path.join(out, "dump_runs", name),
             "--dump-miqp", dump],
            f"dumping the MIQPs of {name}")
        ticks = sorted(f for f in os.listdir(dump) if f.startswith("tick_"))
        if not ticks:
            raise SetupError(f"{dump}: the run dumped no tick")
        files += [os.path.join(dump, f) for f in ticks[::stride]]
    return files


def solve(cmd, path, what):
    return json.loads(run(cmd + ["solve", path], f"{what} on {path}"))


def solves(files, rtol, progress):
    """Solves every file natively and under qemu: (records, problems)."""
    records, problems = [], []
    for k, path in enumerate(files):
        progress.update(what=f"solves under qemu {k}/{len(files)}")
        name = os.path.relpath(path, os.path.dirname(os.path.dirname(path)))
        a = solve([native_bin("controller")], path, "controller solve (x86-64)")
        b = solve(QEMU + [aarch64_bin("controller")], path, "controller solve (aarch64)")
        problems += compare_solves(name, a, b, rtol)
        records.append({
            "instance": name, "status": b["status"],
            "objective_x86_64": a["objective"], "objective_aarch64": b["objective"],
            "rel_diff": rel_diff(a["objective"], b["objective"]),
            "bitwise_equal": a["objective"] == b["objective"] and a["x"] == b["x"],
            "nodes_x86_64": a["nodes"], "nodes_aarch64": b["nodes"],
            "solve_us_x86_64": a["solve_time_us"], "solve_us_aarch64": b["solve_time_us"],
        })
    return records, problems


def lockstep(out, seconds, tol):
    """The co-process run natively and with both aarch64 programs under qemu, compared."""
    wrapper = os.path.join(out, "controller-qemu.sh")
    with open(wrapper, "w", encoding="utf-8") as f:
        # Without binfmt_misc the host cannot exec an aarch64 program: the bridge (itself under
        # qemu) starts the controller through this script.
        f.write("#!/bin/sh\nexec " + " ".join(QEMU) + f" '{aarch64_bin('controller')}' \"$@\"\n")
    os.chmod(wrapper, 0o755)
    common = ["--scenario", scenario(LOCKSTEP_SCENARIO), "--clock", "lockstep",
              "--set", f"scenario.duration_s={seconds}", "--set", "controller.solver.threads=1"]
    dirs, walls = {}, {}
    for arch, cmd in (("x86_64", [native_bin("sim-bridge")]),
                      ("aarch64", QEMU + [aarch64_bin("sim-bridge"), "--controller-bin", wrapper])):
        dirs[arch] = os.path.join(out, "lockstep", arch)
        shutil.rmtree(dirs[arch], ignore_errors=True)
        start = time.monotonic()
        run(cmd + common + ["--out", dirs[arch]], f"the lockstep co-process run ({arch})")
        walls[arch] = round(time.monotonic() - start, 1)
    problems, facts = compare_runs(dirs["x86_64"], dirs["aarch64"], tol)
    solve_p50 = {}
    for arch, d in dirs.items():
        with open(os.path.join(d, "summary.json"), encoding="utf-8") as f:
            solve_p50[arch] = json.load(f)["solve_us"]["p50"]
    facts.update({"scenario": LOCKSTEP_SCENARIO, "duration_s": seconds, "threads": 1,
                  "wall_s": walls, "solve_p50_us": solve_p50})
    return problems, facts


# ---- the report -----------------------------------------------------------------------------


def meta():
    cpu = cpu_model()
    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    qemu = run(["qemu-aarch64", "--version"], "qemu-aarch64 --version").splitlines()[0]
    return {
        "commit": commit,
        "dirty": commit != "unknown" and bool(git("status", "--porcelain")),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "cpu_model": cpu,
        "cpus": len(os.sched_getaffinity(0)),
        "qemu": qemu,
        "rustc": run(["rustc", "--version"], "rustc --version").strip(),
    }


def time_ratio(records):
    """qemu/native solve time: over the sum, and the median of the per-instance ratios."""
    native = sum(r["solve_us_x86_64"] for r in records)
    emulated = sum(r["solve_us_aarch64"] for r in records)
    per = [r["solve_us_aarch64"] / r["solve_us_x86_64"] for r in records if r["solve_us_x86_64"]]
    return {"sum": emulated / native if native else None,
            "median": statistics.median(per) if per else None}


def summary_lines(doc):
    s, ls = doc["solves"], doc["lockstep"]
    lines = [f"  {b['name']}: {b['bytes']} bytes, {b['stripped_bytes']} stripped"
             for b in doc["binaries"]]
    lines.append(f"  controller solve: {len(s['instances'])} instances, "
                 f"{s['bitwise_equal']} bitwise equal, largest relative objective difference "
                 f"{s['max_rel_diff']:.3g}; solve time qemu/native {s['time_ratio']['sum']:.1f} "
                 f"(sum), {s['time_ratio']['median']:.1f} (median)")
    lines.append(f"  lockstep {ls['scenario']} {ls['duration_s']:g} s: {ls['footsteps']} "
                 f"footsteps, largest difference {ls['max_footstep_diff_m']:.3g} m, log.csv "
                 f"{'identical' if ls['log_csv_identical'] else 'differs'}; wall "
                 f"{ls['wall_s']['x86_64']:g} s native, {ls['wall_s']['aarch64']:g} s qemu")
    lines.append("  durations (s): " + ", ".join(f"{k} {v:g}" for k, v in doc["durations_s"].items()))
    return lines


def measure(a, out):
    with Progress("aarch64.py: steps", 5) as progress:
        return measure_steps(a, out, progress)


def measure_steps(a, out, progress):
    durations, problems = {}, []
    progress.update(0, "build")
    with progress.quiet():
        binaries = timed(durations, "build", build, out)
    progress.update(1, "unit tests under qemu")
    with progress.quiet():
        timed(durations, "unit_tests", unit_tests)
    progress.update(2, "dumping the native runs' MIQPs")
    files = dump_instances(out, a.stride)
    progress.update(3, "solves")
    records, p = timed(durations, "solves", solves, files, a.obj_rtol, progress)
    problems += p
    progress.update(4, "the lockstep co-process runs")
    p, facts = timed(durations, "lockstep", lockstep, out, a.lockstep_s, a.step_tol)
    problems += p
    doc = {
        "format": "miqp-aarch64/1",
        "meta": meta(),
        "target": TARGET,
        "binaries": binaries,
        "solves": {
            "scenarios": SCENARIOS, "stride": a.stride, "obj_rtol": a.obj_rtol,
            "max_rel_diff": max(r["rel_diff"] for r in records),
            "bitwise_equal": sum(r["bitwise_equal"] for r in records),
            "time_ratio": time_ratio(records), "instances": records,
        },
        "lockstep": dict(facts, step_tol_m=a.step_tol),
        "durations_s": durations,
        "problems": problems,
    }
    return doc


def main(argv=None):
    p = argparse.ArgumentParser(description="The aarch64 build checked against x86-64 under "
                                "qemu-user (docs/cross-build.md).")
    p.add_argument("--out", default="out/aarch64", help="where everything goes (default "
                   "out/aarch64)")
    p.add_argument("--stride", type=int, default=6, help="solve every N-th dumped tick (6)")
    p.add_argument("--lockstep-s", type=float, default=3.0, help="simulated seconds of the "
                   "co-process run (3)")
    p.add_argument("--obj-rtol", type=float, default=1e-9, help="largest relative difference "
                   "of the objectives (1e-9)")
    p.add_argument("--step-tol", type=float, default=1e-9, help="largest footstep difference "
                   "in m (1e-9)")
    a = p.parse_args(argv)
    if a.stride < 1 or a.lockstep_s <= 0 or a.obj_rtol < 0 or a.step_tol < 0:
        p.error("--stride must be at least 1, --lockstep-s positive, the tolerances ≥ 0")
    out = os.path.abspath(a.out)
    os.makedirs(out, exist_ok=True)
    if os.environ.get("CARGO_TARGET_DIR"):
        os.environ["CARGO_TARGET_DIR"] = TARGET_DIR  # cargo runs from the root: make it absolute
    start = time.monotonic()
    try:
        check_tools()
        doc = measure(a, out)
    except SetupError as e:
        print(f"aarch64.py: {e}", file=sys.stderr)
        return 2
    doc["durations_s"]["total"] = round(time.monotonic() - start, 1)
    path = os.path.join(out, "aarch64.json")
    with open(path, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")
    print("aarch64 under qemu against x86-64:")
    print("\n".join(summary_lines(doc)))
    print(f"  {path} (to update the docs: cp {path} bench/aarch64.json && bench/tables.py)")
    if doc["problems"]:
        print(f"aarch64.py: {len(doc['problems'])} difference(s) between aarch64 and x86-64:",
              file=sys.stderr)
        for problem in doc["problems"]:
            print(f"  {problem}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
