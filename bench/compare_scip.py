#!/usr/bin/env python3
"""Solve miqp-instance/1 files (DESIGN.md §5) with SCIP and with `controller solve`, and compare.

SCIP runs single-threaded with a relative gap of 1e-6 (tighter than ours), so its answer is the
reference. The objective ½xᵀPx + qᵀx + r goes in as an epigraph: minimise t + qᵀx + r subject to
the convex quadratic constraint ½xᵀPx ≤ t. The objective reported for either solver is recomputed
exactly from its x, so SCIP's feasibility tolerance on that constraint cannot shift it.

Agreement: both infeasible, or both optimal with
    |ours − scip| ≤ max(1e-4·|scip|, 1e-6) + |SCIP primal − SCIP dual bound|
and our x satisfying bounds, rows and integrality to --feas-tol. If SCIP hits its time limit the
instance counts as unverified, unless our objective lies outside SCIP's proven bounds.

    python3 bench/compare_scip.py /tmp/meas/push_recovery_dump [--limit N] [--time-limit S] [--json OUT]
"""
import argparse
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

from pyscipopt import Model, quicksum

REPO = Path(__file__).resolve().parent.parent
SCIP_OPTIMAL = {"optimal", "gaplimit"}


def fin(v):
    """JSON null (or ±inf) → None, else float."""
    return None if v is None or math.isinf(v) else float(v)


def objective(inst, x):
    """½xᵀPx + qᵀx + r, with P given as its upper triangle."""
    P = inst["P"]
    quad = sum(v * x[i] * x[j] * (0.5 if i == j else 1.0) for i, j, v in zip(P["rows"], P["cols"], P["vals"]))
    return quad + sum(qi * xi for qi, xi in zip(inst["q"], x)) + inst["r"]


def violation(inst, x):
    """Largest violation of variable bounds, rows and integrality by x."""
    ax = [0.0] * inst["m"]
    for i, j, v in zip(inst["A"]["rows"], inst["A"]["cols"], inst["A"]["vals"]):
        ax[i] += v * x[j]
    worst = 0.0
    for vals, lo, hi in ((x, inst["var_lower"], inst["var_upper"]), (ax, inst["lower"], inst["upper"])):
        for v, l, u in zip(vals, lo, hi):
            if fin(l) is not None:
                worst = max(worst, l - v)
            if fin(u) is not None:
                worst = max(worst, v - u)
    for b in inst["binary"]:
        worst = max(worst, abs(x[b] - round(x[b])))
    return worst


def build_scip(inst):
    """The instance as a SCIP model; returns (model, x)."""
    m = Model()
    binary = set(inst["binary"])
    x = []
    for j in range(inst["n"]):
        lb, ub = fin(inst["var_lower"][j]), fin(inst["var_upper"][j])
        if j in binary:
            lb, ub = (0.0 if lb is None else max(lb, 0.0)), (1.0 if ub is None else min(ub, 1.0))
        x.append(m.addVar(f"x{j}", vtype="B" if j in binary else "C", lb=lb, ub=ub))
    rows = [[] for _ in range(inst["m"])]
    for i, j, v in zip(inst["A"]["rows"], inst["A"]["cols"], inst["A"]["vals"]):
        rows[i].append(v * x[j])
    for i, terms in enumerate(rows):
        lo, hi = fin(inst["lower"][i]), fin(inst["upper"][i])
        if lo is None and hi is None:
            continue
        if not terms:  # an empty row is the constant 0: stand it in by a variable fixed at 0
            terms = [m.addVar(f"zero{i}", lb=0.0, ub=0.0)]
        expr = quicksum(terms)
        if lo is not None and hi is not None and lo == hi:
            m.addCons(expr == lo, f"r{i}")
        else:
            if lo is not None:
                m.addCons(expr >= lo, f"r{i}_lo")
            if hi is not None:
                m.addCons(expr <= hi, f"r{i}_hi")
    P = inst["P"]
    t = m.addVar("t", lb=None)
    quad = quicksum(v * (0.5 if i == j else 1.0) * x[i] * x[j] for i, j, v in zip(P["rows"], P["cols"], P["vals"]))
    m.addCons(quad <= t, "epigraph")
    m.setObjective(t + quicksum(qj * xj for qj, xj in zip(inst["q"], x)) + inst["r"], "minimize")
    return m, x


def solve_scip(inst, time_limit):
    m, x = build_scip(inst)
    m.hideOutput()
    m.setParam("parallel/maxnthreads", 1)
    m.setParam("limits/gap", 1e-6)
    m.setParam("limits/time", time_limit)
    m.optimize()
    res = {"status": m.getStatus(), "time_s": m.getSolvingTime(), "nodes": m.getNNodes(),
           "objective": None, "primal": None, "dual": fin(m.getDualbound())}
    if m.getNSols() > 0:
        sol = m.getBestSol()
        xs = [sol[v] for v in x]
        res["primal"] = m.getPrimalbound()
        res["objective"] = objective(inst, xs)
    return res


def solve_ours(controller, path, time_limit):
    cmd = [str(controller), "solve", str(path), "--time-limit-ms", str(time_limit * 1e3)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=time_limit + 30)
    if out.returncode != 0:
        return {"status": "error", "error": out.stderr.strip()[-500:]}
    r = json.loads(out.stdout)
    return {"status": r["status"], "reported": r.get("objective"), "time_s": r["solve_time_us"] * 1e-6,
            "nodes": r.get("nodes"), "gap": r.get("gap"), "x": r.get("x")}


def compare(name, inst, scip, ours, feas_tol):
    row = {"name": name, "scip_status": scip["status"], "our_status": ours["status"],
           "scip_obj": scip["objective"], "scip_dual": scip["dual"], "scip_time_s": scip["time_s"],
           "scip_nodes": scip["nodes"], "our_time_s": ours.get("time_s"), "our_nodes": ours.get("nodes"),
           "our_gap": ours.get("gap"), "our_obj": None, "rel_diff": None, "margin": None, "our_viol": None}
    x = ours.pop("x", None)
    if x is not None and ours["status"] in ("optimal", "feasible"):
        row["our_obj"], row["our_viol"] = objective(inst, x), violation(inst, x)
        row["our_reported_obj"] = ours["reported"]
    s_opt, o_opt = scip["status"] in SCIP_OPTIMAL, ours["status"] == "optimal"
    if scip["status"] == "infeasible" and ours["status"] == "infeasible":
        return row | {"verdict": "agree", "why": "both infeasible"}
    if ours["status"] == "error":
        return row | {"verdict": "disagree", "why": "ours: " + ours["error"]}
    if o_opt and row["our_viol"] > feas_tol:
        return row | {"verdict": "disagree", "why": f"our x violates constraints by {row['our_viol']:.2e}"}
    if s_opt and o_opt:
        s, o = scip["objective"], row["our_obj"]
        slack = abs(scip["primal"] - scip["dual"]) if scip["dual"] is not None else math.inf
        row["margin"] = max(1e-4 * abs(s), 1e-6) + slack
        row["rel_diff"] = (o - s) / max(abs(s), 1e-12)
        ok = abs(o - s) <= row["margin"]
        return row | {"verdict": "agree" if ok else "disagree",
                      "why": f"|ours-scip| = {abs(o - s):.3e} vs margin {row['margin']:.3e}"}
    if scip["status"] == "timelimit" and ours["status"] in ("optimal", "infeasible"):
        o = row["our_obj"]
        if o is not None and scip["dual"] is not None and o < scip["dual"] - max(1e-4 * abs(scip["dual"]), 1e-6):
            return row | {"verdict": "disagree", "why": "ours below SCIP's proven lower bound"}
        if ours["status"] == "infeasible" and scip["objective"] is not None:
            return row | {"verdict": "disagree", "why": "ours infeasible, SCIP found a solution"}
        if o is not None and scip["objective"] is not None and scip["objective"] < o - max(1e-4 * abs(o), 1e-6):
            return row | {"verdict": "disagree", "why": "SCIP found a better solution than our optimum"}
        return row | {"verdict": "unverified", "why": "SCIP hit its time limit"}
    return row | {"verdict": "disagree", "why": f"status scip={scip['status']} ours={ours['status']}"}


def instances(paths, limit):
    for p in map(Path, paths):
        files = sorted(p.glob("*.json")) if p.is_dir() else [p]
        yield from files[:limit] if limit else files


def pct(v, p):
    v = sorted(v)
    return v[min(len(v) - 1, max(0, math.ceil(p / 100 * len(v)) - 1))] if v else math.nan


def fmt(v, spec):
    return "-" if v is None else format(v, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="+", help="directories of miqp-instance/1 JSON files, or files")
    ap.add_argument("--controller", default=REPO / "target/release/controller", type=Path)
    ap.add_argument("--limit", type=int, default=0, help="first N instances per directory")
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds per instance, each solver")
    ap.add_argument("--feas-tol", type=float, default=1e-5, help="allowed violation by our x")
    ap.add_argument("--json", type=Path, help="write all rows to this file")
    a = ap.parse_args()

    rows = []
    hdr = f"{'instance':<36} {'scip':>9} {'ours':>9} {'scip obj':>14} {'our obj':>14} {'rel diff':>9} " \
          f"{'scip ms':>9} {'our ms':>9} {'nodes':>6}  verdict"
    print(hdr)
    print("-" * len(hdr))
    for path in instances(a.paths, a.limit):
        inst = json.loads(path.read_text())
        assert inst.get("format") == "miqp-instance/1", f"{path}: not miqp-instance/1"
        name = f"{path.parent.name}/{path.stem}"
        row = compare(name, inst, solve_scip(inst, a.time_limit), solve_ours(a.controller, path, a.time_limit),
                      a.feas_tol)
        rows.append(row)
        ms = lambda s: None if s is None else s * 1e3
        print(f"{name:<36} {row['scip_status']:>9} {row['our_status']:>9} {fmt(row['scip_obj'], '14.7g')} "
              f"{fmt(row['our_obj'], '14.7g')} {fmt(row['rel_diff'], '9.1e')} {fmt(ms(row['scip_time_s']), '9.1f')} "
              f"{fmt(ms(row['our_time_s']), '9.1f')} {fmt(row['our_nodes'], '6d')}  {row['verdict']}"
              + ("" if row["verdict"] == "agree" else f" ({row['why']})"), flush=True)

    agree = [r for r in rows if r["verdict"] == "agree"]
    disagree = [r for r in rows if r["verdict"] == "disagree"]
    unfinished = [r for r in rows if r["scip_status"] not in SCIP_OPTIMAL | {"infeasible"}]
    margins = [r["margin"] for r in rows if r["margin"] is not None]
    print(f"\ninstances: {len(rows)}   agree: {len(agree)}   disagree: {len(disagree)}   "
          f"unverified: {len(rows) - len(agree) - len(disagree)}")
    if margins:
        print(f"margin used: max(1e-4*|scip|, 1e-6) + SCIP's |primal-dual|; "
              f"median {statistics.median(margins):.2e}, max {max(margins):.2e}")
    for r in disagree:
        print(f"  DISAGREE {r['name']}: {r['why']}")
    times = {}
    for key, label in (("scip_time_s", "SCIP"), ("our_time_s", "ours")):
        t = [r[key] for r in rows if r[key] is not None]
        times[label] = statistics.median(t) if t else math.nan
        print(f"{label:>5}: median {times[label] * 1e3:9.2f} ms   p90 {pct(t, 90) * 1e3:9.2f} ms   "
              f"max {max(t, default=math.nan) * 1e3:9.2f} ms")
    print(f"ratio of medians (SCIP / ours): {times['SCIP'] / times['ours']:.1f}")
    print(f"SCIP did not finish: {len(unfinished)}" +
          "".join(f"\n  {r['name']} ({r['scip_status']})" for r in unfinished))
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    return 1 if disagree else 0


if __name__ == "__main__":
    sys.exit(main())
