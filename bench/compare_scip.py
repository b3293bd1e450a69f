#!/usr/bin/env python3
"""Solve miqp-instance/1 files (docs/outputs.md) with SCIP and with `controller solve`, and compare.

SCIP runs single-threaded with a relative gap of 1e-6 and an absolute gap of 1e-9 (tighter than
ours), so its answer is the reference; see SCIP_PARAMS. ½xᵀPx goes in as a sum of epigraphs of
squares (see quadratic_part()); either solver's objective is recomputed exactly from its x.

Agreement: both infeasible, or both optimal with
    |ours − scip| ≤ max(1e-4·|scip|, 1e-6) + (scip − SCIP's dual bound)
and our x satisfying bounds, rows and integrality to --feas-tol. If SCIP hits its time limit the
instance counts as unverified, unless our answer contradicts SCIP's bound or solution. Times are
each solver's own solve time (SCIP's getSolvingTime, our solve_time_us), not process or model set-up.

    python3 bench/compare_scip.py /tmp/meas/push_recovery_dump [--limit N] [--time-limit S] [--json OUT]
"""
import argparse
import json
import math
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np
from pyscipopt import Model, quicksum

REPO = Path(__file__).resolve().parent.parent
SCIP_OPTIMAL = {"optimal", "gaplimit"}
SCIP_FINISHED = SCIP_OPTIMAL | {"infeasible", "unbounded", "inforunbd"}
DROP = 1e-9    # factor entries below DROP·(largest in their row) are roundoff and dropped (they stalled LPs)
SIGMA = 10.0   # scale of the squared terms, see quadratic_part(); 100 made the LPs stall
SCIP_PARAMS = {
    "parallel/maxnthreads": 1,
    "limits/gap": 1e-6,            # relative; ours is 1e-4
    "limits/absgap": 1e-9,         # needed where the optimum is 0; ours is 1e-6
    "numerics/feastol": 1e-7,      # 1e-6 (default) moves optima of ~1e-4 visibly; 1e-9 made presolve
                                   # declare a feasible tick infeasible
    "heuristics/mpec/freq": -1,    # took ~70% of the time on our ticks and never found a solution
}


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


def quadratic_part(m, inst, x):
    """A linear expression in new variables whose minimum over them is ½xᵀPx, in a form SCIP can
    see is convex.

    SCIP's presolve makes its numerical convexity test fail on our dense, rank-deficient P (it then
    branches spatially and never closes the gap), so P = Σ λ_k v_k v_kᵀ is split into eigenvectors:
    ½xᵀPx = min ½ Σ_k w_k/σ² over w_k ≥ u_k², u_k = σ √λ_k v_kᵀx. Each square is a separate
    one-dimensional convex constraint, and σ scales its feasibility tolerance down by σ².
    Eigenvalues below 1e-12·λ_max are dropped. A P that is not PSD goes in as it is, via t ≥ ½xᵀPx.
    """
    n, P = inst["n"], inst["P"]
    dense = np.zeros((n, n))
    for i, j, v in zip(P["rows"], P["cols"], P["vals"]):
        dense[i, j] += v
        if i != j:
            dense[j, i] += v
    lam, vec = np.linalg.eigh(dense)
    top = max(lam.max(initial=0.0), 1e-300)
    if lam.min(initial=0.0) < -1e-9 * top:
        t = m.addVar("t", lb=None)
        m.addCons(quicksum(0.5 * dense[i, j] * x[i] * x[j]
                           for i in range(n) for j in range(n) if dense[i, j]) <= t)
        return t
    w = []
    for k in np.nonzero(lam > 1e-12 * top)[0]:
        coef = SIGMA * math.sqrt(lam[k]) * vec[:, k]
        u = m.addVar(f"u{k}", lb=None)
        w.append(m.addVar(f"w{k}", lb=0.0))
        big = DROP * abs(coef).max()
        m.addCons(quicksum(float(c) * x[j] for j, c in enumerate(coef) if abs(c) > big) == u, f"u{k}")
        m.addCons(u * u <= w[-1], f"sq{k}")
    return quicksum(w) * (0.5 / SIGMA**2)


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
    linear = quicksum(qj * xj for qj, xj in zip(inst["q"], x))
    m.setObjective(quadratic_part(m, inst, x) + linear + inst["r"], "minimize")
    return m, x


def solve_scip(inst, time_limit):
    m, x = build_scip(inst)
    m.hideOutput()
    for key, value in SCIP_PARAMS.items():
        m.setParam(key, value)
    m.setParam("limits/time", time_limit)
    m.optimize()
    res = {"status": m.getStatus(), "time_s": m.getSolvingTime(), "nodes": m.getNNodes(),
           "objective": None, "primal": None, "dual": fin(m.getDualbound()), "viol": None}
    if m.getNSols() > 0:
        sol = m.getBestSol()
        xs = [sol[v] for v in x]
        res["primal"] = m.getPrimalbound()
        res["objective"], res["viol"] = objective(inst, xs), violation(inst, xs)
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
           "scip_nodes": scip["nodes"], "scip_viol": scip["viol"], "our_time_s": ours.get("time_s"),
           "our_nodes": ours.get("nodes"), "our_gap": ours.get("gap"), "our_obj": None, "our_viol": None,
           "abs_diff": None, "rel_diff": None, "margin": None}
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
        slack = max(0.0, s - scip["dual"]) if scip["dual"] is not None else math.inf
        row["margin"] = max(1e-4 * abs(s), 1e-6) + slack
        row["abs_diff"] = o - s
        row["rel_diff"] = (o - s) / abs(s) if abs(s) >= 1e-6 else None  # meaningless near 0
        ok = abs(o - s) <= row["margin"]
        return row | {"verdict": "agree" if ok else "disagree",
                      "why": f"|ours-scip| = {abs(o - s):.3e} vs margin {row['margin']:.3e}"}
    if scip["status"] not in SCIP_FINISHED:
        o = row["our_obj"]
        if o is not None and scip["dual"] is not None and o < scip["dual"] - max(1e-4 * abs(scip["dual"]), 1e-6):
            return row | {"verdict": "disagree", "why": "ours below SCIP's proven lower bound"}
        if ours["status"] == "infeasible" and scip["objective"] is not None:
            return row | {"verdict": "disagree", "why": "ours infeasible, SCIP found a solution"}
        if o is not None and scip["objective"] is not None and scip["objective"] < o - max(1e-4 * abs(o), 1e-6):
            return row | {"verdict": "disagree", "why": "SCIP found a better solution than our optimum"}
        return row | {"verdict": "unverified", "why": f"SCIP did not finish ({scip['status']})"}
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
    unfinished = [r for r in rows if r["scip_status"] not in SCIP_FINISHED]
    margins = [r["margin"] for r in rows if r["margin"] is not None]
    print(f"\ninstances: {len(rows)}   agree: {len(agree)}   disagree: {len(disagree)}   "
          f"unverified: {len(rows) - len(agree) - len(disagree)}")
    if margins:
        print(f"margin used: max(1e-4*|scip|, 1e-6) + (scip - SCIP dual bound); "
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
