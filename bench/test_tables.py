"""Tests of bench/tables.py: number formatting, the blocks and their errors, --check.

    python3 -m unittest discover -s bench -p 'test_*.py'
"""

import io
import json
import os
import sys
import tempfile
import unittest
from contextlib import redirect_stderr, redirect_stdout

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tables  # noqa: E402


def row(scenario, mode, p50, mean):
    return {
        "scenario": scenario, "mode": mode, "ticks": 10, "optimal": 10,
        "time_ms": {"p50": p50, "p90": 2 * p50, "p99": 3 * p50, "max": 4 * p50},
        "nodes": {"p50": 5, "p90": 9, "max": 12, "mean": mean},
        "qp_solves": {"mean": 6.25, "max": 13, "iterations_per_qp": 20.0},
        "max_gap": 9.9e-5,
    }


REPORT = {
    "format": "miqp-bench/2",
    "meta": {"commit": "abc1234", "dirty": False, "date": "2026-01-31T12:00:00Z",
             "cpu_model": "Test CPU", "cpus": 4, "threads": 2},
    "config": "config/controller.toml",
    "settings": {"rel_gap": 1e-4, "abs_gap": 1e-6, "max_nodes": 100,
                 "node_solver": "dual_active_set", "threads": 2},
    "scenarios": [{"name": "walk", "ticks": []}],
    "summary": [row("walk", "cold", 12.34, 20.0), row("walk", "warm", 1.234, 7.04),
                row("(all)", "cold", 12.34, 20.0), row("(all)", "warm", 1.234, 7.04)],
    "warm_cold_node_ratio": [],
    "instances": 10,
    "disagreements": 0,
}

SCALING = {
    "format": "miqp-scaling/1",
    "meta": REPORT["meta"],
    "timeout_s": 60,
    "records": [
        {"horizon_s": 1.0, "binary_period_s": 0.1, "scenario": "walk_forward", "status": "ok",
         "optimal_ticks": 80, "ticks": 80,
         "solve_ms": {"p50": 4.04, "p90": 6.0, "p99": 9.2, "max": 9.24},
         "nodes": {"p50": 30, "max": 64, "mean": 36.04},
         "robot": {"fell": False, "steps": 7, "com_velocity_mean": [0.1971, 0.0]}},
        {"horizon_s": 2.0, "binary_period_s": 0.1, "scenario": "walk_forward",
         "status": "did_not_finish", "message": "did not finish within 60 s"},
    ],
}

def bound(infinite, t_ds):
    return {"t_ds_s": t_ds, "one_step_n": infinite - 8.0, "infinite_n": infinite,
            "by_steps_n": [68.17, infinite - 8.0, infinite], "one_step_stance": "left",
            "stance": "left", "converged": True}


def search(best, fail, n):
    probe = {"force_n": best, "purpose": "bisection", "fell": False, "fall_time_s": None,
             "velocity": [0.0, 0.0], "velocity_after_push": [0.1, 0.0], "recovered": True}
    return {"max_recovered_n": best, "first_failure_n": fail, "non_monotone": fail is None,
            "probes": [probe] * n}


SWEEP = {
    "format": "miqp-sweep/1",
    "meta": dict(REPORT["meta"], threads=1, jobs=2, robot="config/robots/icub.toml",
                 controller="config/controller.toml"),
    "settings": {"quick": False, "grid_double_support_s": 0.1},
    "bounds": [{"angle_deg": 0.0, "zero_step_n": 68.17, "unlimited": bound(147.96, 0.0),
                "grid": bound(117.88, 0.1), "step_length_timing_n": [167.3, 125.1]},
               {"angle_deg": 90.0, "zero_step_n": 124.98, "unlimited": bound(124.98, 0.0),
                "grid": bound(124.98, 0.1), "step_length_timing_n": None}],
    "standstill": [
        {"name": "standstill_000deg", "angle_deg": 0.0, "bound_n": [147.96, 117.88],
         "ratio": [0.5393, 0.6769], "search": search(79.8, 81.5, 11), "error": None},
        {"name": "standstill_090deg", "angle_deg": 90.0, "bound_n": [124.98, 124.98],
         "ratio": None, "search": None, "error": "boom"}],
    "walking_pushes": [
        {"name": "walking_left_double_support", "angle_deg": 90.0, "phase": "double_support",
         "push_start_s": 3.15, "support": "double", "search": search(35.2, None, 8),
         "error": None}],
    "walking": [
        {"name": "walk_000deg", "description": "0.1 m/s at 0° from t = 0", "result": {
            "fell": True, "fall_time_s": 2.5812,
            "tracking": {"command": [0.1, 0.0], "velocity": [0.0968, -0.0001],
                         "along_error_pct": -3.2, "drift_mps": -0.0001},
            "min_lateral_separation_m": 0.14, "steps": 6,
            "pass": {"no_fall": False, "velocity": False, "drift": True, "no_crossing": True,
                     "separation": True}}, "error": None},
        {"name": "start_stop", "description": "0, 0.2, 0", "result": {
            "fell": False, "fall_time_s": None,
            "tracking": {"command": [0.0, 0.0], "velocity": [0.001, -0.004],
                         "along_error_pct": None, "drift_mps": None},
            "min_lateral_separation_m": 0.14, "steps": 5,
            "pass": {"no_fall": True, "velocity": True, "drift": True, "no_crossing": True,
                     "separation": True}}, "error": None}],
    "runs": 239,
    "elapsed_s": 76.4,
}

def stress_row(name, **kw):
    r = {"name": name, "description": f"{name} fault", "skipped": None, "error": None,
         "ticks": 60, "deadline_misses": 12, "fallbacks_deadline": 12, "fallbacks_watchdog": 0,
         "longest_fallback_run": 1, "solve_us": [38800, 41000], "round_trip_p99_us": 78100.0,
         "states_answered": 60, "states_delivered": 60, "states_dropped": 0, "fell": False,
         "fall_time_s": None, "pass": True}
    r.update(kw)
    return r


STRESS = {
    "format": "miqp-stress/1",
    "meta": dict(REPORT["meta"], scenario="config/scenarios/push_recovery_realtime.toml",
                 controller="config/controller_realtime.toml", rt_priority=20),
    "quick": False,
    "settings": {"period_ms": 100.0, "deadline_ms": 60.0, "hard_deadline_ms": 90.0},
    "rows": [stress_row("miss_1_in_5"),
             stress_row("miss_1_in_2", ticks=17, fell=True, fall_time_s=1.606),
             stress_row("burst_3", fell=True, fall_time_s=1.9, **{"pass": False}),
             stress_row("dropped_states", states_answered=48, states_delivered=48,
                        states_dropped=12, round_trip_p99_us=None),
             stress_row("stress_ng", skipped="skipped: stress-ng not installed",
                        **{"pass": False})],
    "failed_rows": 1,
    "skipped_rows": 1,
    "elapsed_s": 61.7,
}

GROWTH = {"start": 2, "end": 2}
SOAK = {
    "format": "miqp-soak/1",
    "meta": dict(REPORT["meta"], threads=2),
    "robot": "config/robots/icub.toml", "controller": "config/controller.toml",
    "sweep": "bench/sweep.json", "duration_s": 3600.0, "seed": 1, "push_fraction": 0.6,
    "velocity_fraction": 0.5, "velocity_max_mps": [0.15, 0.075],
    "rss_tolerance_kib": 1024, "pushes": 800, "push_max_n": 74.21, "velocity_commands": 900,
    "stops": 220, "fell": False, "fall_time_s": None, "simulated_s": 3600.0, "ticks": 36000,
    "steps": 5000, "optimal_ticks": 36000, "solve_us": [18529, 134076, 223480],
    "rss_kib": [33220, 33220, 33228],
    "counters": {"allocations_max_tick": GROWTH, "states_rejected": {"start": 0, "end": 0},
                 "fallbacks": {"start": 0, "end": 0}, "deadline_misses": {"start": 0, "end": 0},
                 "ipc_errors": 0},
    "samples": [], "failures": [], "elapsed_s": 1500.0,
}

BLOCK = "<!-- BEGIN GENERATED: {0} (bench/tables.py) -->\n{1}\n<!-- END GENERATED: {0} -->\n"



AARCH64 = {
    "format": "miqp-aarch64/1",
    "meta": {"commit": "abc1234", "dirty": False, "date": "2026-01-31T12:00:00Z",
             "cpu_model": "Test CPU", "cpus": 4, "qemu": "qemu-aarch64 version 7.2",
             "rustc": "rustc 1.92"},
    "target": "aarch64-unknown-linux-gnu",
    "binaries": [{"name": "controller", "bytes": 48333664, "stripped_bytes": 5976448}],
    "solves": {
        "scenarios": ["push_recovery", "walk_forward"], "stride": 6, "obj_rtol": 1e-9,
        "max_rel_diff": 2e-6, "bitwise_equal": 1, "time_ratio": {"sum": 21.9, "median": 21.2},
        "instances": [{"rel_diff": 0.0}, {"rel_diff": 2e-6}],
    },
    "lockstep": {"scenario": "walk_forward", "duration_s": 3.0, "threads": 1, "footsteps": 5,
                 "max_footstep_diff_m": 0.0, "log_rows": 3000, "plans": 30,
                 "log_csv_identical": True, "wall_s": {"x86_64": 1.1, "aarch64": 19.6}},
    "durations_s": {"build": 1.0, "unit_tests": 36.9, "solves": 70.5, "lockstep": 20.9,
                    "total": 134.1},
    "problems": ["a: objective differs"],
}


def _rt_mode(scale):
    def st(p50, p99, mx, n=118):
        return {"p50": p50 * scale, "p99": p99 * scale, "max": mx * scale, "n": n}
    legs = {"to_controller": st(20, 40, 45), "before_solve": st(20, 45, 50),
            "after_solve": st(1, 5, 6), "to_bridge": st(25, 50, 60), "total": st(70, 130, 140),
            "solve": st(800, 9000, 9500)}
    return {"args": [], "load_average": [1.5, 2.5], "all": dict(legs, total=st(71, 150, 160)),
            "steady": legs, "runs": []}


ROUND_TRIP = {
    "format": "miqp-round-trip/1",
    "meta": {"commit": "abc1234", "dirty": False, "date": "2026-01-31T12:00:00Z",
             "cpu_model": "Test CPU", "cpus": 4, "threads": 2},
    "scenario": "config/scenarios/push_recovery.toml",
    "runs_per_mode": 2,
    "settings": {"bridge_priority": 60, "controller_priority": 50, "controller_spin_us": 250.0,
                 "bridge_spin_us": 100000},
    "modes": {"off": _rt_mode(1.0), "on": _rt_mode(0.5)},
}


class Formatting(unittest.TestCase):
    def test_times_have_two_significant_digits(self):
        cases = {0: "0", 1.234: "1.2", 0.0996: "0.10", 0.512: "0.51", 9.96: "10", 12.34: "12",
                 101.7: "100", 0.0123: "0.012", 5: "5.0", None: "—"}
        for v, text in cases.items():
            self.assertEqual(tables.ms(v), text, v)

    def test_counts(self):
        self.assertEqual(tables.mean(7.04), "7.0")
        self.assertEqual(tables.gap(9.9e-5), "9.9e-05")
        self.assertEqual(tables.gap(None), "inf")


class Blocks(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.baseline = self.write("baseline.json", json.dumps(REPORT))
        self.scaling = os.path.join(self.dir.name, "scaling.json")
        self.src = tables.Sources(self.baseline, self.scaling)

    def tearDown(self):
        self.dir.cleanup()

    def write(self, name, text):
        path = os.path.join(self.dir.name, name)
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
        return path

    def run_main(self, *args):
        out, err = io.StringIO(), io.StringIO()
        with redirect_stdout(out), redirect_stderr(err):
            code = tables.main(["--baseline", self.baseline, "--scaling", self.scaling, *args])
        return code, out.getvalue(), err.getvalue()

    def test_summary_block(self):
        text = tables.render("a\n" + BLOCK.format("perf-summary", "STALE") + "b\n", "x.md",
                             self.src)
        self.assertNotIn("STALE", text)
        self.assertTrue(text.startswith("a\n<!-- BEGIN GENERATED: perf-summary"))
        self.assertTrue(text.endswith("<!-- END GENERATED: perf-summary -->\nb\n"))
        self.assertIn("| warm | 10/10 | 1.2 | 3.7 | 4.9 | 7.0 | 6.2 |", text)
        self.assertIn("| cold | 10/10 | 12 | 37 | 49 | 20.0 | 6.2 |", text)
        self.assertIn("measured on Test CPU, 4 CPUs, 2 threads, commit abc1234, "
                      "2026-01-31T12:00:00Z", text)

    def test_scenarios_block_has_every_row(self):
        text = tables.render(BLOCK.format("perf-scenarios", ""), "x.md", self.src)
        rows = [line for line in text.splitlines() if line.startswith("| walk") or
                line.startswith("| (all)")]
        self.assertEqual(len(rows), 4, text)
        self.assertIn("| walk | warm | 10 | 10 | 1.2 | 2.5 | 3.7 | 4.9 | 5 | 9 | 12 | 7.0 | 6.2 | "
                      "13 | 20.0 | 9.9e-05 |", text)

    def test_scaling_block_with_and_without_the_file(self):
        block = BLOCK.format("perf-scaling", "")
        self.assertIn("is missing", tables.render(block, "x.md", self.src))
        self.write("scaling.json", json.dumps(SCALING))
        text = tables.render(block, "x.md", self.src)
        self.assertIn("| 1.0 s | 0.1 s | walk_forward | 80/80 | 4.0 | 6.0 | 9.2 | 9.2 | 30 | 64 | "
                      "36.0 | ok, 7 steps, v [0.197, 0.000] m/s |", text)
        self.assertIn("| 2.0 s | 0.1 s | walk_forward | did not finish within 60 s |", text)

    def test_sweep_blocks(self):
        block = "".join(BLOCK.format(t, "") for t in ["sweep-forward-bound", "sweep-standstill",
                                                         "sweep-walking-pushes", "sweep-walking"])
        self.src.sweep_path = os.path.join(self.dir.name, "sweep.json")
        self.assertEqual(tables.render(block, "x.md", self.src).count("No sweep is committed"), 4)
        self.write("sweep.json", json.dumps(SWEEP))
        text = tables.render(block, "x.md", self.src)
        self.assertIn("| 0 steps (stand) | 68.2 | 68.2 |", text)
        self.assertIn("| 1 step | 140.0 | 109.9 |", text)
        self.assertIn("(the sweep's bound) | 148.0 | 117.9 |", text)
        self.assertIn("| any number of steps, a step timed by its length | 167.3 | 125.1 |", text)
        self.assertIn("| 0° forward | 79.8 | 81.5 | 11 | 68.2 | 140.0 / 109.9 | 148.0 / 117.9 | "
                      "0.54 / 0.68 |  |", text)
        self.assertIn("| 90° left | error | — | — | 125.0 |", text)
        self.assertIn("| error: boom |", text)
        self.assertIn("| 90° left | double support | 3.150 | double | 35.2 | — | 8 | "
                      "non-monotone |", text)
        self.assertIn("| walk_000deg | 0.1 m/s at 0° from t = 0 | at 2.58 s | [0.097, 0.000] | "
                      "-3.2 % | 0.000 | 0.140 | 6 | fell, velocity |", text)
        self.assertIn("| start_stop | 0, 0.2, 0 | no | [0.001, -0.004] | — | — | 0.140 | 5 | "
                      "all met |", text)
        self.assertIn("robot `config/robots/icub.toml`, controller `config/controller.toml`; swept "
                      "on Test CPU, 4 CPUs, 2 jobs, commit abc1234, 2026-01-31T12:00:00Z: 239 "
                      "runs in 76 s.", text)
        self.write("sweep.json", json.dumps(dict(SWEEP, format="other")))
        with self.assertRaises(ValueError):
            tables.render(block, "x.md", self.src)

    def test_stress_and_soak_blocks(self):
        block = BLOCK.format("stress-matrix", "") + BLOCK.format("soak-summary", "")
        self.src.stress_path = os.path.join(self.dir.name, "stress.json")
        self.src.soak_path = os.path.join(self.dir.name, "soak.json")
        self.assertEqual(tables.render(block, "x.md", self.src).count("Nothing is committed"), 2)
        self.write("stress.json", json.dumps(STRESS))
        self.write("soak.json", json.dumps(SOAK))
        text = tables.render(block, "x.md", self.src)
        self.assertIn("| `miss_1_in_5` | miss_1_in_5 fault | 60 | 12 | 12 / 0 | 1 | 39 / 41 | 78 | "
                      "60/60 | no | pass |", text)
        self.assertIn("| 60/60 | at 1.61 s | pass (may fall) |", text)
        self.assertIn("| at 1.90 s | FAIL: fell |", text)
        self.assertIn("| — | 48/48 (12 lost) | no | pass |", text)
        self.assertIn("| `stress_ng` | stress_ng fault | — | — | — | — | — | — | — | — | "
                      "skipped: stress-ng not installed |", text)
        self.assertIn("watchdog 90 ms), bridge loop at SCHED_FIFO 20; run on Test CPU, 4 CPUs, "
                      "commit abc1234, 2026-01-31T12:00:00Z: 1 row(s) failed, 1 skipped, 62 s.",
                      text)
        self.assertIn("| controller VmRSS start / middle / end (KiB) | 33220 / 33220 / 33228 "
                      "(tolerance 1024 KiB) |", text)
        self.assertIn("900 velocity commands within [0.15, 0.075] m/s (`--velocity-fraction 0.5`; "
                      "220 stops) |", text)
        self.assertIn("| allocations per steady tick, max | 2 → 2 |", text)
        self.assertIn("| solve p50 / p99 / max (ms) | 19 / 130 / 220 |", text)
        self.assertIn("| verdict | pass |", text)
        self.write("soak.json", json.dumps(dict(SOAK, failures=["the robot fell at t = 430 s"])))
        self.assertIn("| verdict | FAIL: the robot fell at t = 430 s |",
                      tables.render(block, "x.md", self.src))
        self.write("stress.json", json.dumps(dict(STRESS, format="other")))
        with self.assertRaises(ValueError):
            tables.render(block, "x.md", self.src)

    def test_aarch64_block(self):
        block = BLOCK.format("cross-aarch64", "")
        self.src.aarch64_path = os.path.join(self.dir.name, "aarch64.json")
        self.assertIn("Nothing is committed", tables.render(block, "x.md", self.src))
        self.write("aarch64.json", json.dumps(AARCH64))
        text = tables.render(block, "x.md", self.src)
        self.assertIn("| `controller` binary | 46.1 MiB as built (with debug information), "
                      "5.7 MiB stripped |", text)
        self.assertIn("| `controller solve` | 2 MIQPs of push_recovery, walk_forward (one tick in "
                      "6): 1 with the x86-64 optimum to 1e-09 relative, 1 bitwise equal "
                      "(objective and solution); largest relative difference 2e-06 |", text)
        self.assertIn("| solve time qemu / native | 22× over all instances, 21× per instance "
                      "(median): an emulator's figure |", text)
        self.assertIn("| lockstep co-process `walk_forward`, 3 s, threads = 1 | 5 footsteps, "
                      "largest difference 0 m; contact sequence equal over 3000 steps, 30 plan "
                      "statuses equal; log.csv byte-identical; wall 1 s native, 20 s qemu |", text)
        self.assertIn("| CI step (s) | build 1, solver tests 37, solves 70, lockstep run 21, "
                      "total 134 |", text)
        self.assertIn("| verdict | FAIL: a: objective differs |", text)
        self.assertIn("`aarch64.json`: qemu-aarch64 version 7.2, rustc 1.92; run on Test CPU, "
                      "4 CPUs, commit abc1234, 2026-01-31T12:00:00Z.", text)
        self.write("aarch64.json", json.dumps(dict(AARCH64, format="other")))


    def test_round_trip_block(self):
        block = BLOCK.format("round-trip", "")
        self.src.round_trip_path = os.path.join(self.dir.name, "round_trip.json")
        self.assertIn("Nothing is committed", tables.render(block, "x.md", self.src))
        self.write("round_trip.json", json.dumps(ROUND_TRIP))
        text = tables.render(block, "x.md", self.src)
        self.assertIn("| total | **outside the solve** | 70.0 | 130.0 | 140.0 | 35.0 | 65.0 | "
                      "70.0 |", text)
        self.assertIn("| total, all ticks | with each run's first tick | 71.0 | 150.0 | 160.0 |",
                      text)
        self.assertIn("| solve | the solve itself (ms) | 0.80 | 9.0 | 9.5 | 0.40 | 4.5 | 4.8 |",
                      text)
        self.assertIn("2 runs per mode interleaved (118 steady plans from a solve per mode)", text)
        self.assertIn("load average 1.5–2.5 at the runs' starts; run on Test CPU, 4 CPUs, commit "
                      "abc1234, 2026-01-31T12:00:00Z.", text)
        self.write("round_trip.json", json.dumps(dict(ROUND_TRIP, format="other")))
        with self.assertRaises(ValueError):
            tables.render(block, "x.md", self.src)

    def test_marker_errors_name_file_and_line(self):
        bad = {
            "unpaired begin": ("x\n<!-- BEGIN GENERATED: perf-summary (bench/tables.py) -->\n",
                               "x.md:2", "no END"),
            "unpaired end": ("<!-- END GENERATED: perf-summary -->\n", "x.md:1", "without"),
            "unknown": (BLOCK.format("perf-nothing", ""), "x.md:1", "unknown table"),
            "mismatch": ("<!-- BEGIN GENERATED: perf-summary (bench/tables.py) -->\n"
                         "<!-- END GENERATED: perf-scaling -->\n", "x.md:2", "closes"),
            "malformed": ("<!-- BEGIN GENERATED: perf-summary -->\n", "x.md:1", "malformed"),
        }
        for case, (text, where, what) in bad.items():
            with self.assertRaises(tables.MarkerError, msg=case) as e:
                tables.render(text, "x.md", self.src)
            self.assertIn(where, str(e.exception), case)
            self.assertIn(what, str(e.exception), case)

    def test_markers_in_code_are_not_blocks(self):
        text = "`<!-- BEGIN GENERATED: x (bench/tables.py) -->`\n```\n" + \
            BLOCK.format("perf-nothing", "kept") + "```\n"
        self.assertEqual(tables.render(text, "x.md", self.src), text)

    def test_check_then_write_then_check(self):
        md = self.write("doc.md", "# Doc\n" + BLOCK.format("perf-summary", "stale"))
        code, out, err = self.run_main("--check", md)
        self.assertEqual(code, 1, err)
        self.assertIn("-stale", out)
        self.assertIn("differ", err)
        code, out, _ = self.run_main(md)
        self.assertEqual(code, 0)
        self.assertIn("updated", out)
        self.assertEqual(self.run_main("--check", md)[0], 0)

    def test_errors_exit_2(self):
        md = self.write("doc.md", "<!-- END GENERATED: perf-summary -->\n")
        code, _, err = self.run_main("--check", md)
        self.assertEqual(code, 2)
        self.assertIn("doc.md:1", err)
        code, _, err = self.run_main(os.path.join(self.dir.name, "missing.md"))
        self.assertEqual(code, 2)
        self.assertIn("missing.md", err)


if __name__ == "__main__":
    unittest.main()
