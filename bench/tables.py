#!/usr/bin/env python3
"""bench/tables.py: the documentation's performance and robustness tables, rendered from the
committed numbers.

The measured numbers have one source: bench/baseline.json (`controller bench --json`, format
miqp-bench/2, or /1 without metadata), bench/scaling.json (bench/scaling.sh), bench/sweep.json
(`sim-bridge sweep`, format miqp-sweep/1), bench/stress.json (`sim-bridge stress`, format
miqp-stress/1) and bench/soak.json (`sim-bridge soak`, format miqp-soak/1). This script
rewrites the generated blocks of Markdown files from them; nothing in those blocks is typed by
hand. A block is

    <!-- BEGIN GENERATED: <table-name> (bench/tables.py) -->
    ... replaced on every run ...
    <!-- END GENERATED: <table-name> -->

Tables:
  perf-summary    warm and cold over all scenarios (ticks certified, solve p50/p99/max, mean
                  nodes and QP solves) and the line saying where it was measured
  perf-scenarios  every scenario in both modes, with the columns `controller bench` prints
  perf-scaling    bench/scaling.json: one row per horizon, binary grid and scenario (a line
                  saying it is missing when there is no such file)
  sweep-forward-bound  bench/sweep.json: the capturability bound of a forward push, both
                  double-support variants, and the step-length timing convention beside it
  sweep-standstill     the largest recovered push from standstill per direction, its bounds
  sweep-walking-pushes the largest recovered push while walking per direction and gait phase
  sweep-walking        the walking cases against their targets
  (the sweep tables say so when bench/sweep.json is missing)
  stress-matrix   bench/stress.json: every row of the fault matrix (ticks, misses, fallbacks by
                  the solve deadline and by the watchdog, longest run of fallbacks, solve p99 and
                  max, round trip p99, states answered, fell, verdict)
  soak-summary    bench/soak.json: the soak's fall, resident memory and counters
  cross-aarch64   bench/aarch64.json (bench/aarch64.py): binary sizes, `controller solve` and
                  the lockstep run under qemu against x86-64, the qemu/native solve-time ratio,
                  the CI step's durations
  soak-walking    bench/soak_walking.json (bench/soak_walking.py): walking soaks of the shipped
                  model and of the paper's support box, seed by seed
  (each says so when its file is missing)

Times are in ms with 2 significant digits (values of 10 ms and more rounded to the ms), counts
are integers and means have one decimal: the figures are as precise as a timing on a shared
machine is, and a re-run does not rewrite every digit.

    bench/tables.py [--check] [--baseline FILE] [--scaling FILE] [--sweep FILE]
                    [--stress FILE] [--soak FILE] [FILE.md ...]

  FILE.md          the files to rewrite (default: README.md, docs/performance.md,
                   docs/robustness.md, docs/stress.md and docs/cross-build.md)
  --check          rewrite nothing; exit 1 with a diff when a block differs from what the
                   committed JSON renders (CI runs this)
  --baseline FILE  default bench/baseline.json
  --scaling FILE   default bench/scaling.json
  --sweep FILE     default bench/sweep.json
  --stress FILE    default bench/stress.json
  --soak FILE      default bench/soak.json

Default paths are taken from the repository root, paths given from the working directory. A
marker without its pair, a malformed marker or an unknown table name is an error naming the file
and line (exit code 2).
"""

import argparse
import difflib
import json
import math
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_FILES = ["README.md", os.path.join("docs", "performance.md"),
                 os.path.join("docs", "robustness.md"), os.path.join("docs", "stress.md"),
                 os.path.join("docs", "cross-build.md")]
DEFAULT_BASELINE = os.path.join("bench", "baseline.json")
DEFAULT_SCALING = os.path.join("bench", "scaling.json")
DEFAULT_SWEEP = os.path.join("bench", "sweep.json")
DEFAULT_STRESS = os.path.join("bench", "stress.json")
DEFAULT_SOAK = os.path.join("bench", "soak.json")
DEFAULT_GAP = os.path.join("bench", "controller_gap.json")
DEFAULT_AARCH64 = os.path.join("bench", "aarch64.json")
DEFAULT_SOAK_WALKING = os.path.join("bench", "soak_walking.json")
DEFAULT_ROUND_TRIP = os.path.join("bench", "round_trip.json")

BEGIN = re.compile(r"^<!-- BEGIN GENERATED: ([A-Za-z0-9_-]+) \(bench/tables\.py\) -->$")
END = re.compile(r"^<!-- END GENERATED: ([A-Za-z0-9_-]+) -->$")
ALL = "(all)"


class MarkerError(Exception):
    """A malformed or unpaired marker, or an unknown table name, at FILE:LINE."""


class Sources:
    """The JSON files, read on first use (a file with no generated block needs none)."""

    def __init__(self, baseline, scaling, sweep=None, stress=None, soak=None, round_trip=None):
        self.baseline_path, self.scaling_path = baseline, scaling
        self.sweep_path = sweep or os.path.join(ROOT, DEFAULT_SWEEP)
        self.stress_path = stress or os.path.join(ROOT, DEFAULT_STRESS)
        self.soak_path = soak or os.path.join(ROOT, DEFAULT_SOAK)
        self.aarch64_path = os.path.join(ROOT, DEFAULT_AARCH64)
        self.round_trip_path = round_trip or os.path.join(ROOT, DEFAULT_ROUND_TRIP)
        self._baseline = None

    @staticmethod
    def label(path):
        """How a table names its source: relative to the repository, else the file name."""
        rel = os.path.relpath(os.path.abspath(path), ROOT)
        return os.path.basename(path) if rel.startswith("..") else rel

    def baseline(self):
        if self._baseline is None:
            with open(self.baseline_path, encoding="utf-8") as f:
                self._baseline = json.load(f)
            fmt = self._baseline.get("format")
            if fmt not in ("miqp-bench/1", "miqp-bench/2"):
                raise ValueError(f"{self.baseline_path}: format {fmt!r} is not a bench report")
        return self._baseline

    def scaling(self):
        """The scaling JSON, or None when the file does not exist."""
        if not os.path.exists(self.scaling_path):
            return None
        with open(self.scaling_path, encoding="utf-8") as f:
            return json.load(f)

    def sweep(self):
        """The sweep JSON, or None when the file does not exist."""
        if not os.path.exists(self.sweep_path):
            return None
        with open(self.sweep_path, encoding="utf-8") as f:
            sw = json.load(f)
        if sw.get("format") != "miqp-sweep/1":
            raise ValueError(f"{self.sweep_path}: format {sw.get('format')!r} is not a sweep")
        return sw

    @staticmethod
    def optional(path, fmt, what):
        """The JSON at `path` (format `fmt`), or None when the file does not exist."""
        if not os.path.exists(path):
            return None
        with open(path, encoding="utf-8") as f:
            v = json.load(f)
        if v.get("format") != fmt:
            raise ValueError(f"{path}: format {v.get('format')!r} is not {what} ({fmt})")
        return v

    def stress(self):
        return self.optional(self.stress_path, "miqp-stress/1", "a stress report")

    def soak(self):
        return self.optional(self.soak_path, "miqp-soak/1", "a soak report")

    def soak_walking(self):
        return self.optional(os.path.join(ROOT, DEFAULT_SOAK_WALKING), "miqp-soak-walking/1",
                             "a walking-soak report")

    def gap(self):
        return self.optional(os.path.join(ROOT, DEFAULT_GAP), "miqp-controller-gap/1",
                             "a controller-gap report")

    def aarch64(self):
        return self.optional(self.aarch64_path, "miqp-aarch64/1", "an aarch64 report")


    def round_trip(self):
        return self.optional(self.round_trip_path, "miqp-round-trip/1", "a round-trip report")


# ---- number formatting ---------------------------------------------------------------------


def ms(v):
    """A time in ms with 2 significant digits; 10 ms and more as whole ms."""
    if v is None:
        return "—"
    if v == 0:
        return "0"
    x = float(f"{v:.2g}")  # rounds to 2 significant digits (9.96 -> 10)
    if abs(x) >= 10:
        return f"{round(x):d}"
    decimals = max(0, 1 - math.floor(math.log10(abs(x)) + 1e-12))
    return f"{x:.{decimals}f}"


def mean(v):
    """A mean count, one decimal."""
    return f"{v:.1f}"


def gap(v):
    """A certified gap like `controller bench` prints it."""
    return "inf" if v is None else f"{v:.1e}"


def cell(text):
    """A table cell: pipes escaped."""
    return str(text).replace("|", "\\|")


def table(head, rows):
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def measured_on(meta, what):
    """The line saying where and on what the numbers of `what` were measured."""
    if not meta:
        return f"{what}: no metadata recorded (format miqp-bench/1)."
    commit = meta.get("commit", "unknown") + (" with uncommitted changes" if meta.get("dirty") else "")
    return (
        f"{what}: measured on {meta.get('cpu_model', 'unknown')}, {meta.get('cpus', '?')} CPUs, "
        f"{meta.get('threads', '?')} threads, commit {commit}, {meta.get('date', 'unknown')}."
    )


# ---- the tables ----------------------------------------------------------------------------


def rows_of(report, scenario):
    """The summary rows of `scenario`, warm first."""
    rows = [r for r in report["summary"] if r["scenario"] == scenario]
    return sorted(rows, key=lambda r: r["mode"] != "warm")


def perf_summary(src):
    b = src.baseline()
    rows = [
        [
            r["mode"],
            f"{r['optimal']}/{r['ticks']}",
            ms(r["time_ms"]["p50"]),
            ms(r["time_ms"]["p99"]),
            ms(r["time_ms"]["max"]),
            mean(r["nodes"]["mean"]),
            mean(r["qp_solves"]["mean"]),
        ]
        for r in rows_of(b, ALL)
    ]
    head = ["mode", "ticks certified", "solve p50 (ms)", "p99 (ms)", "max (ms)", "nodes mean",
            "QP solves mean"]
    n = len(b["scenarios"])
    what = f"All {n} scenario{'s' if n != 1 else ''} of `{src.label(src.baseline_path)}`, every tick solved warm and cold"
    return table(head, rows) + "\n\n" + measured_on(b.get("meta"), what)


def perf_scenarios(src):
    b = src.baseline()
    names = [s["name"] for s in b["scenarios"]] + [ALL]
    rows = []
    for name in names:
        for r in rows_of(b, name):
            t, n, q = r["time_ms"], r["nodes"], r["qp_solves"]
            rows.append([
                name, r["mode"], r["ticks"], r["optimal"],
                ms(t["p50"]), ms(t["p90"]), ms(t["p99"]), ms(t["max"]),
                n["p50"], n["p90"], n["max"], mean(n["mean"]),
                mean(q["mean"]), q["max"], mean(q.get("iterations_per_qp", 0.0)),
                gap(r["max_gap"]),
            ])
    head = ["scenario", "mode", "ticks", "optimal", "p50 (ms)", "p90 (ms)", "p99 (ms)",
            "max (ms)", "nodes p50", "p90", "max", "mean", "QP solves mean", "max", "it/QP",
            "max gap"]
    s = b["settings"]
    what = (
        f"`{src.label(src.baseline_path)}` (rel_gap {s['rel_gap']:g}, abs_gap {s['abs_gap']:g}, "
        f"node solver {s.get('node_solver') or 'clarabel'}, no deadline)"
    )
    return table(head, rows) + "\n\n" + measured_on(b.get("meta"), what)


def perf_scaling(src):
    sc = src.scaling()
    if sc is None:
        return ("No scaling measurement is committed (`bench/scaling.json` is missing): run "
                "`bench/scaling.sh`, copy its `scaling.json` to `bench/scaling.json` and run "
                "`bench/tables.py`.")
    rows = []
    for r in sc["records"]:
        lead = [f"{r['horizon_s']:.1f} s", f"{r['binary_period_s']:g} s", r["scenario"]]
        if r["status"] != "ok":
            rows.append(lead + [r.get("message", r["status"])] + ["—"] * 8)
            continue
        t, n, robot = r["solve_ms"], r["nodes"], r["robot"]
        v = [0.0 if abs(x) < 5e-4 else x for x in robot["com_velocity_mean"]]  # no "-0.000"
        steps = robot["steps"]
        motion = ("fell" if robot["fell"] else "ok") + \
            f", {steps} step{'' if steps == 1 else 's'}, v [{v[0]:.3f}, {v[1]:.3f}] m/s"
        rows.append(lead + [
            f"{r['optimal_ticks']}/{r['ticks']}", ms(t["p50"]), ms(t["p90"]), ms(t["p99"]),
            ms(t["max"]), n["p50"], n["max"], mean(n["mean"]), motion,
        ])
    head = ["horizon", "binaries every", "scenario", "certified", "solve p50 (ms)", "p90 (ms)",
            "p99 (ms)", "max (ms)", "nodes p50", "max", "mean", "robot"]
    what = (f"`{src.label(src.scaling_path)}` (warm, in-process, each run given "
            f"{sc.get('timeout_s', 0):g} s)")
    return table(head, rows) + "\n\n" + measured_on(sc.get("meta"), what)


# ---- the sweep (sim-bridge sweep, docs/robustness.md) -----------------------------------------


def force(v):
    """A force in N, one decimal."""
    return "—" if v is None else f"{v:.1f}"


def vel(v):
    """A velocity in m/s, 3 decimals, without a "-0.000"."""
    return "—" if v is None else f"{0.0 if abs(v) < 5e-4 else v:.3f}"


def direction(angle):
    names = {0: " forward", 90: " left", 180: " backward", 270: " right"}
    return f"{angle:.0f}°{names.get(round(angle), '')}"


def swept_on(src, sw):
    """The line saying where, on what and how long the committed sweep ran."""
    m = sw["meta"]
    commit = m.get("commit", "unknown") + (" with uncommitted changes" if m.get("dirty") else "")
    quick = ", `--quick`" if sw["settings"].get("quick") else ""
    return (f"`{src.label(src.sweep_path)}`: robot `{m.get('robot')}`, controller "
            f"`{m.get('controller')}`{quick}; swept on {m.get('cpu_model', 'unknown')}, "
            f"{m.get('cpus', '?')} CPUs, {m.get('jobs', '?')} jobs, commit {commit}, "
            f"{m.get('date', 'unknown')}: {sw['runs']} runs in {sw['elapsed_s']:.0f} s.")


def without_sweep(src):
    return (f"No sweep is committed (`{src.label(src.sweep_path)}` is missing): run `sim-bridge "
            "sweep` (docs/robustness.md), copy its `sweep.json` there and run `bench/tables.py`.")


def sweep_forward_bound(src):
    sw = src.sweep()
    if sw is None:
        return without_sweep(src)
    b = next(d for d in sw["bounds"] if d["angle_deg"] == 0)
    conv = b.get("step_length_timing_n") or [None, None]
    u, g = b["unlimited"], b["grid"]
    rows = [
        ["0 steps (stand)", force(b["zero_step_n"]), force(b["zero_step_n"])],
        ["1 step", force(u["one_step_n"]), force(g["one_step_n"])],
        ["any number of steps, timed by the swing foot's travel (the sweep's bound)",
         force(u["infinite_n"]), force(g["infinite_n"])],
        ["any number of steps, a step timed by its length", force(conv[0]), force(conv[1])],
    ]
    t = sw["settings"]["grid_double_support_s"]
    head = ["forward push from standstill, 0.1 s: bound (N)", "no double support",
            f"{t:g} s double support before each lift-off"]
    return table(head, rows) + "\n\n" + swept_on(src, sw)


def search_cells(c):
    s = c.get("search")
    if s is None:
        return ["error", "—", "—"], f"error: {c.get('error')}"
    flags = "non-monotone" if s["non_monotone"] else ""
    return [force(s["max_recovered_n"]), force(s["first_failure_n"]), len(s["probes"])], flags


def sweep_standstill(src):
    sw = src.sweep()
    if sw is None:
        return without_sweep(src)
    bounds = {b["angle_deg"]: b for b in sw["bounds"]}
    rows = []
    for c in sw["standstill"]:
        b = bounds[c["angle_deg"]]
        cells, flags = search_cells(c)
        ratio = c.get("ratio") or [None, None]
        rows.append([direction(c["angle_deg"])] + cells + [
            force(b["zero_step_n"]),
            f"{force(b['unlimited']['one_step_n'])} / {force(b['grid']['one_step_n'])}",
            f"{force(c['bound_n'][0])} / {force(c['bound_n'][1])}",
            "—" if ratio[0] is None else f"{ratio[0]:.2f} / {ratio[1]:.2f}",
            flags,
        ])
    t = sw["settings"]["grid_double_support_s"]
    head = ["push", "recovered (N)", "fell or not recovered at (N)", "runs", "bound: 0 steps",
            f"1 step (no DS / {t:g} s DS)", "any number of steps", "recovered / bound", "flags"]
    return table(head, rows) + "\n\n" + swept_on(src, sw)


def sweep_walking_pushes(src):
    sw = src.sweep()
    if sw is None:
        return without_sweep(src)
    rows = []
    for c in sw["walking_pushes"]:
        cells, flags = search_cells(c)
        rows.append([direction(c["angle_deg"]), c["phase"].replace("_", " "),
                     f"{c['push_start_s']:.3f}", c["support"]] + cells + [flags])
    if not rows:
        return "The committed sweep has no walking pushes (`--quick`, or the reference walk " \
            "did not walk).\n\n" + swept_on(src, sw)
    head = ["push", "gait phase", "at (s)", "feet in contact", "recovered (N)",
            "fell or not recovered at (N)", "runs", "flags"]
    return table(head, rows) + "\n\n" + swept_on(src, sw)


def sweep_walking(src):
    sw = src.sweep()
    if sw is None:
        return without_sweep(src)
    names = {"no_fall": "fell", "velocity": "velocity", "drift": "drift",
             "no_crossing": "crossing", "separation": "separation"}
    rows = []
    for c in sw["walking"]:
        w = c.get("result")
        if w is None:
            rows.append([c["name"], c["description"], f"error: {c.get('error')}"] + ["—"] * 6)
            continue
        t = w.get("tracking") or {}
        missed = [n for k, n in names.items() if not w["pass"][k]]
        v, cmd = t.get("velocity") or [None, None], t.get("command") or [None, None]
        pct = t.get("along_error_pct")
        rows.append([
            c["name"], c["description"],
            "no" if not w["fell"] else f"at {w['fall_time_s']:.2f} s",
            f"[{vel(v[0])}, {vel(v[1])}]",
            "—" if pct is None else f"{pct:+.1f} %",
            vel(t.get("drift_mps")),
            "—" if w["min_lateral_separation_m"] is None else f"{w['min_lateral_separation_m']:.3f}",
            w["steps"],
            ", ".join(missed) if missed else "all met",
        ])
    head = ["case", "command", "fell", "mean velocity (m/s)", "along the command", "drift (m/s)",
            "min separation (m)", "steps", "targets missed"]
    return table(head, rows) + "\n\n" + swept_on(src, sw)


# ---- the stress matrix and the soak (sim-bridge stress / soak, docs/stress.md) ------------------


def missing(src, path, command):
    return (f"Nothing is committed (`{src.label(path)}` is missing): run `sim-bridge {command}` "
            "(docs/stress.md), copy its JSON there and run `bench/tables.py`.")


def run_on(m, what):
    commit = m.get("commit", "unknown") + (" with uncommitted changes" if m.get("dirty") else "")
    return (f"{what} on {m.get('cpu_model', 'unknown')}, {m.get('cpus', '?')} CPUs, commit "
            f"{commit}, {m.get('date', 'unknown')}")


def stress_verdict(r):
    if r.get("skipped"):
        return r["skipped"]
    if r.get("error"):
        return f"error: {r['error']}"
    if r["pass"]:
        return "pass (may fall)" if r["fell"] else "pass"
    return "FAIL: fell" if r["fell"] else "FAIL: unanswered states"


def stress_matrix(src):
    st = src.stress()
    if st is None:
        return missing(src, src.stress_path, "stress")
    rows = []
    for r in st["rows"]:
        if r.get("skipped"):
            rows.append([f"`{r['name']}`", r["description"]] + ["—"] * 8 + [r["skipped"]])
            continue
        lost = f" ({r['states_dropped']} lost)" if r["states_dropped"] else ""
        rt = r.get("round_trip_p99_us")
        rows.append([
            f"`{r['name']}`", r["description"], r["ticks"], r["deadline_misses"],
            f"{r['fallbacks_deadline']} / {r['fallbacks_watchdog']}", r["longest_fallback_run"],
            f"{ms(r['solve_us'][0] / 1e3)} / {ms(r['solve_us'][1] / 1e3)}",
            "—" if rt is None else ms(rt / 1e3),
            f"{r['states_answered']}/{r['states_delivered']}{lost}",
            "no" if not r["fell"] else f"at {r['fall_time_s']:.2f} s",
            stress_verdict(r),
        ])
    head = ["row", "fault", "ticks", "misses", "fallbacks (deadline / watchdog)",
            "longest fallback run", "solve p99 / max (ms)", "round trip p99 (ms)",
            "states answered", "fell", "verdict"]
    m, s = st["meta"], st["settings"]
    quick = ", `--quick`" if st.get("quick") else ""
    rt = f", bridge loop at SCHED_FIFO {m['rt_priority']}" if m.get("rt_priority") else ""
    if m.get("load_average"):
        rt += f", load average {m['load_average'][0]:.1f} at the start"
    line = (f"`{src.label(src.stress_path)}`: `{m.get('scenario')}` with `{m.get('controller')}` "
            f"(period {s['period_ms']:g} ms, solve deadline {s['deadline_ms']:g} ms, watchdog "
            f"{s['hard_deadline_ms']:g} ms){quick}{rt}; "
            f"{run_on(m, 'run')}: {st['failed_rows']} row(s) failed, {st['skipped_rows']} "
            f"skipped, {st['elapsed_s']:.0f} s.")
    return table(head, rows) + "\n\n" + line


def soak_summary(src):
    sk = src.soak()
    if sk is None:
        return missing(src, src.soak_path, "soak")
    c = sk["counters"]

    def grow(g):
        return f"{g['start']} → {g['end']}"

    def kib(v):
        return "—" if v is None else str(v)

    rss = sk["rss_kib"]
    rows = [
        ["simulated", f"{sk['simulated_s']:.0f} s in lockstep, {sk['ticks']} ticks, "
                      f"{sk['steps']} steps"],
        ["schedule", f"seed {sk['seed']}: {sk['pushes']} pushes up to {sk['push_max_n']:.1f} N "
                     f"(at most {sk['push_fraction']:g} × the force the sweep recovered nearby), "
                     f"{sk['velocity_commands']} velocity commands within "
                     f"[{sk['velocity_max_mps'][0]:g}, {sk['velocity_max_mps'][1]:g}] m/s "
                     f"(`--velocity-fraction {sk['velocity_fraction']:g}`; {sk['stops']} stops)"],
        ["fell", "no" if not sk["fell"] else f"at {sk['fall_time_s']:.3f} s"],
        ["controller VmRSS start / middle / end (KiB)",
         f"{kib(rss[0])} / {kib(rss[1])} / {kib(rss[2])} (tolerance "
         f"{sk['rss_tolerance_kib']} KiB)"],
        ["allocations per steady tick, max", grow(c["allocations_max_tick"])],
        ["rejected states", grow(c["states_rejected"])],
        ["fallbacks", grow(c["fallbacks"])],
        ["deadline misses", grow(c["deadline_misses"])],
        ["IPC errors (controller log)", "—" if c["ipc_errors"] is None else c["ipc_errors"]],
        ["steady-state allocations from the system allocator (controller log)",
         "—" if c.get("system_allocations") is None else c["system_allocations"]],
        ["optimal ticks", f"{sk['optimal_ticks']}/{sk['ticks']}"],
        ["solve p50 / p99 / max (ms)", " / ".join(ms(v / 1e3) for v in sk["solve_us"])],
        ["verdict", "pass" if not sk["failures"] else "FAIL: " + "; ".join(sk["failures"])],
    ]
    line = (f"`{src.label(src.soak_path)}`: robot `{sk['robot']}`, controller "
            f"`{sk['controller']}`, pushes bounded by `{sk['sweep']}`; "
            f"{run_on(sk['meta'], 'run')}, in {sk['elapsed_s']:.0f} s.")
    return table(["soak", "measured"], rows) + "\n\n" + line


def controller_gap(src):
    g = src.gap()
    path = os.path.join(ROOT, DEFAULT_GAP)
    if g is None:
        return (f"Nothing is committed (`{src.label(path)}` is missing): run "
                "`bench/controller_gap.sh --out bench/controller_gap.json` and `bench/tables.py`.")
    groups = {}
    for r in g["runs"]:
        groups.setdefault((r["mode"], r["gap_s"]), []).append(r)
    rows = []
    for (mode, gap_s), runs in sorted(groups.items()):
        silences = [r["longest_silence_s"] for r in runs if r["longest_silence_s"] is not None]
        fell = sum(1 for r in runs if r["fell"])
        rows.append([mode, f"{gap_s:g}",
                     f"{min(silences):.2f} – {max(silences):.2f}" if silences else "—",
                     f"{fell} of {len(runs)}"])
    m = g["machine"]
    line = (f"`{src.label(path)}`: commit {g.get('commit')}, {g.get('date')}, "
            f"{m.get('cpu')}, {m.get('cores')} CPUs.")
    return table(["robot", "restart after (s)", "silence seen by the bridge (s)", "fell"],
                 rows) + "\n\n" + line


def mib(n):
    return f"{n / 2**20:.1f} MiB"


def cross_aarch64(src):
    """bench/aarch64.json: the aarch64 build under qemu against x86-64."""
    path = src.aarch64_path
    a = src.aarch64()
    if a is None:
        return (f"Nothing is committed (`{src.label(path)}` is missing): run `bench/aarch64.py`, "
                "copy its aarch64.json there and run `bench/tables.py`.")
    sv, ls, d = a["solves"], a["lockstep"], a["durations_s"]
    n = len(sv["instances"])
    agree = sum(1 for r in sv["instances"] if r["rel_diff"] <= sv["obj_rtol"])
    rows = [[f"`{b['name']}` binary", f"{mib(b['bytes'])} as built (with debug information), "
             f"{mib(b['stripped_bytes'])} stripped"] for b in a["binaries"]]
    rows += [
        ["`controller solve`", f"{n} MIQPs of {', '.join(sv['scenarios'])} (one tick "
         f"in {sv['stride']}): {agree} with the x86-64 optimum to {sv['obj_rtol']:g} "
         f"relative, {sv['bitwise_equal']} bitwise equal (objective and solution); largest "
         f"relative difference {sv['max_rel_diff']:.1g}"],
        ["solve time qemu / native", f"{sv['time_ratio']['sum']:.0f}× over all instances, "
         f"{sv['time_ratio']['median']:.0f}× per instance (median): an emulator's figure"],
        [f"lockstep co-process `{ls['scenario']}`, {ls['duration_s']:g} s, threads = "
         f"{ls['threads']}", f"{ls['footsteps']} footsteps, largest difference "
         f"{ls['max_footstep_diff_m']:.1g} m; contact sequence equal over {ls['log_rows']} "
         f"steps, {ls['plans']} plan statuses equal; log.csv "
         f"{'byte-identical' if ls['log_csv_identical'] else 'not byte-identical'}; "
         f"wall {ls['wall_s']['x86_64']:.0f} s native, {ls['wall_s']['aarch64']:.0f} s qemu"],
        ["CI step (s)", f"build {d['build']:.0f}, solver tests {d['unit_tests']:.0f}, solves "
         f"{d['solves']:.0f}, lockstep run {d['lockstep']:.0f}, total {d['total']:.0f}"],
        ["verdict", "pass" if not a["problems"] else "FAIL: " + "; ".join(a["problems"])],
    ]
    m = a["meta"]
    line = (f"`{src.label(path)}`: {m.get('qemu')}, {m.get('rustc')}; "
            f"{run_on(m, 'run')}.")
    return table(["aarch64 under qemu against x86-64", "measured"], rows) + "\n\n" + line


def soak_walking(src):
    w = src.soak_walking()
    path = os.path.join(ROOT, DEFAULT_SOAK_WALKING)
    if w is None:
        return (f"Nothing is committed (`{src.label(path)}` is missing): run "
                "`bench/soak_walking.py --out bench/soak_walking.json` and `bench/tables.py`.")
    rows = []
    variants = []
    for r in w["runs"]:
        if r["variant"] not in variants:
            variants.append(r["variant"])
    for v in variants:
        runs = [r for r in w["runs"] if r["variant"] == v]
        ends = ", ".join(f"{r['fall_time_s']:.0f}" if r["fell"] else "—" for r in runs)
        p99 = sorted(r["solve_us"][1] for r in runs)[len(runs) // 2]
        rows.append([v, " ".join(str(r["seed"]) for r in runs),
                     f"{sum(1 for r in runs if r['fell'])} of {len(runs)}", ends,
                     f"{sum(r['simulated_s'] for r in runs):.0f}", ms(p99 / 1e3)])
    m = w["machine"]
    line = (f"`{src.label(path)}`: {w['duration_s']:g} s per run at `--velocity-fraction "
            f"{w['velocity_fraction']:g} --push-fraction {w['push_fraction']:g}`; commit "
            f"{w.get('commit')}, {w.get('date')}, {m.get('cpu')}, {m.get('cores')} CPUs.")
    return table(["model", "seeds", "fell", "fall times, per seed (s)",
                  "simulated in all (s)", "solve p99, median run (ms)"], rows) + "\n\n" + line


def us(v):
    """A time in µs, one decimal."""
    return f"{v:.1f}"


def round_trip(src):
    rt = src.round_trip()
    path = src.round_trip_path
    if rt is None:
        return (f"Nothing is committed (`{src.label(path)}` is missing): run "
                "`bench/round_trip.sh --out bench/round_trip.json` and `bench/tables.py`.")
    modes = rt["modes"]
    names = ["off", "on"]
    legs = [("to_controller", "bridge publishes the state → controller takes it"),
            ("before_solve", "→ solve starts (state check, session, model and solver update)"),
            ("after_solve", "solve ends → plan about to be sent"),
            ("to_bridge", "→ bridge has the plan"),
            ("total", "**outside the solve**")]
    rows = []
    for key, what in legs:
        row = [f"`{key}`" if key != "total" else "total", what]
        for m in names:
            st = modes[m]["steady"][key]
            row += [us(st["p50"]), us(st["p99"]), us(st["max"])]
        rows.append(row)
    row = ["total, all ticks", "with each run's first tick"]
    for m in names:
        st = modes[m]["all"]["total"]
        row += [us(st["p50"]), us(st["p99"]), us(st["max"])]
    rows.append(row)
    row = ["solve", "the solve itself (ms)"]
    for m in names:
        st = modes[m]["steady"]["solve"]
        row += [ms(st["p50"] / 1e3), ms(st["p99"] / 1e3), ms(st["max"] / 1e3)]
    rows.append(row)
    head = ["leg", "from → to"] + [f"{m} {q}" for m in names for q in ("p50", "p99", "max")]
    s = rt["settings"]
    loads = [v for m in names for v in modes[m]["load_average"]]
    n = modes["on"]["steady"]["total"]["n"]
    line = (f"`{src.label(path)}`: `{rt['scenario']}`, lockstep co-process, "
            f"{rt['runs_per_mode']} runs per mode interleaved ({n} steady plans from a solve per "
            f"mode), bridge at SCHED_FIFO {s['bridge_priority']}, controller at "
            f"{s['controller_priority']}; off: `runtime.spin_wait_us = 0`, no `--spin-wait-us`; "
            f"on: `runtime.spin_wait_us = {s['controller_spin_us']:g}`, `--spin-wait-us "
            f"{s['bridge_spin_us']}`; load average {min(loads):.1f}–{max(loads):.1f} at the "
            f"runs' starts; {run_on(rt['meta'], 'run')}.")
    return table(head, rows) + "\n\n" + line


TABLES = {
    "controller-gap": controller_gap,
    "cross-aarch64": cross_aarch64,
    "round-trip": round_trip,
    "perf-summary": perf_summary,
    "perf-scenarios": perf_scenarios,
    "perf-scaling": perf_scaling,
    "sweep-forward-bound": sweep_forward_bound,
    "sweep-standstill": sweep_standstill,
    "sweep-walking-pushes": sweep_walking_pushes,
    "sweep-walking": sweep_walking,
    "stress-matrix": stress_matrix,
    "soak-summary": soak_summary,
    "soak-walking": soak_walking,
}


# ---- the blocks ----------------------------------------------------------------------------


def render(text, name, src):
    """`text` (a Markdown file named `name`) with every generated block rendered anew."""
    out, open_at, fence, lines = [], None, False, text.split("\n")
    for i, line in enumerate(lines, 1):
        stripped = line.strip()
        if open_at is None and stripped.startswith("```"):
            fence = not fence  # a marker shown in a code block is not one
        marker = not fence and re.match(r"<!--\s*(BEGIN|END) GENERATED", stripped)
        begin = marker and BEGIN.match(stripped)
        end = marker and END.match(stripped)
        if marker and not (begin or end):
            raise MarkerError(f"{name}:{i}: malformed marker (expected "
                              "`<!-- BEGIN GENERATED: NAME (bench/tables.py) -->` or "
                              "`<!-- END GENERATED: NAME -->`)")
        if begin:
            if open_at is not None:
                raise MarkerError(f"{name}:{i}: BEGIN of `{begin.group(1)}` inside the block "
                                  f"`{open_at[1]}` opened at line {open_at[0]} (no END)")
            if begin.group(1) not in TABLES:
                raise MarkerError(f"{name}:{i}: unknown table `{begin.group(1)}` (known: "
                                  f"{', '.join(TABLES)})")
            open_at = (i, begin.group(1))
            out.append(line)
        elif end:
            if open_at is None:
                raise MarkerError(f"{name}:{i}: END of `{end.group(1)}` without its BEGIN")
            if end.group(1) != open_at[1]:
                raise MarkerError(f"{name}:{i}: END of `{end.group(1)}` closes the block "
                                  f"`{open_at[1]}` opened at line {open_at[0]}")
            out += ["", TABLES[open_at[1]](src), "", line]
            open_at = None
        elif open_at is None:
            out.append(line)
    if open_at is not None:
        raise MarkerError(f"{name}:{open_at[0]}: block `{open_at[1]}` has no END")
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(
        description="Render the performance and robustness tables of Markdown files from "
        "bench/*.json.")
    p.add_argument("files", nargs="*", help="Markdown files (default: README.md, "
                   "docs/performance.md, docs/robustness.md, docs/stress.md, "
                   "docs/cross-build.md)")
    p.add_argument("--check", action="store_true",
                   help="exit 1 with a diff when a block is not what the JSON renders")
    p.add_argument("--baseline", default=os.path.join(ROOT, DEFAULT_BASELINE))
    p.add_argument("--scaling", default=os.path.join(ROOT, DEFAULT_SCALING))
    p.add_argument("--sweep", default=os.path.join(ROOT, DEFAULT_SWEEP))
    p.add_argument("--stress", default=os.path.join(ROOT, DEFAULT_STRESS))
    p.add_argument("--soak", default=os.path.join(ROOT, DEFAULT_SOAK))
    p.add_argument("--round-trip", default=os.path.join(ROOT, DEFAULT_ROUND_TRIP))
    a = p.parse_args(argv)
    files = a.files or [os.path.join(ROOT, f) for f in DEFAULT_FILES]
    src = Sources(a.baseline, a.scaling, a.sweep, a.stress, a.soak, a.round_trip)
    stale = 0
    for path in files:
        name = os.path.relpath(path)
        try:
            with open(path, encoding="utf-8") as f:
                text = f.read()
            new = render(text, name, src)
        except (OSError, ValueError, KeyError, MarkerError) as e:
            print(f"tables.py: {e}" if not isinstance(e, KeyError)
                  else f"tables.py: {name}: the JSON lacks the field {e}", file=sys.stderr)
            return 2
        if new == text:
            continue
        stale += 1
        if a.check:
            sys.stdout.writelines(difflib.unified_diff(
                text.splitlines(keepends=True), new.splitlines(keepends=True),
                f"{name} (committed)", f"{name} (rendered from the JSON)"))
        else:
            with open(path, "w", encoding="utf-8") as f:
                f.write(new)
            print(f"updated {name}")
    if a.check and stale:
        print(f"tables.py --check: {stale} file(s) differ from what the JSON renders; run "
              "bench/tables.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
