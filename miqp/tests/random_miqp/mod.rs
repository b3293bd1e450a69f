//! Random MIQPs for the brute-force comparison (`tests/bnb_vs_bruteforce.rs`) and the node-cost
//! measurement (`benches/node_cost.rs`), and the brute force itself: every binary assignment,
//! the remaining continuous QP solved by a *fresh* clarabel problem built here from dense data
//! (an independent code path: no `miqp` code is used for it).

// Each target that includes this module uses part of it.
#![allow(dead_code)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};
use miqp::{Problem, SparseMatrix};
use rand::rngs::SmallRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

/// Shorthand for an infinite bound.
pub const INF: f64 = f64::INFINITY;

/// A random MIQP kept in dense form for the brute force, plus the sparse [`Problem`].
pub struct Case {
    pub n: usize,
    pub p: Vec<Vec<f64>>,
    pub q: Vec<f64>,
    pub r: f64,
    pub a: Vec<Vec<f64>>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub var_lower: Vec<f64>,
    pub var_upper: Vec<f64>,
    pub binary: Vec<usize>,
}

impl Case {
    /// The sparse problem the solver is given.
    pub fn problem(&self) -> Problem {
        let n = self.n;
        let (mut pr, mut pc, mut pv) = (vec![], vec![], vec![]);
        for i in 0..n {
            for j in i..n {
                if self.p[i][j] != 0.0 {
                    pr.push(i);
                    pc.push(j);
                    pv.push(self.p[i][j]);
                }
            }
        }
        let (mut ar, mut ac, mut av) = (vec![], vec![], vec![]);
        for (i, row) in self.a.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                if v != 0.0 {
                    ar.push(i);
                    ac.push(j);
                    av.push(v);
                }
            }
        }
        Problem {
            n,
            p: SparseMatrix::upper_triangular_from_triplets(n, &pr, &pc, &pv).unwrap(),
            q: self.q.clone(),
            r: self.r,
            a: SparseMatrix::from_triplets(self.a.len(), n, &ar, &ac, &av).unwrap(),
            lower: self.lower.clone(),
            upper: self.upper.clone(),
            var_lower: self.var_lower.clone(),
            var_upper: self.var_upper.clone(),
            binary: self.binary.clone(),
        }
    }
}

/// A random small MIQP: 1–12 binaries, 1–4 continuous variables, 1–10 rows of several kinds,
/// planted to be feasible often (but not always).
pub fn random_case(seed: u64) -> Case {
    let mut rng = SmallRng::seed_from_u64(seed);
    let nb = rng.gen_range(1..=12usize);
    let nc = rng.gen_range(1..=4usize);
    let n = nb + nc;
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rng);
    let mut binary: Vec<usize> = order[..nb].to_vec();
    let cont: Vec<usize> = order[nb..].to_vec();
    binary.shuffle(&mut rng); // the solver must not rely on the order given
    let (p, q, r) = random_cost(&mut rng, n);
    let (var_lower, var_upper) = random_var_bounds(&mut rng, n, &cont, &binary);
    let xref = planted_point(&mut rng, n, &cont, &binary, &var_lower, &var_upper);
    let vars = Vars {
        n,
        order: &order,
        binary: &binary,
        cont: &cont,
        xref: &xref,
    };
    let (a, lower, upper) = random_rows(&mut rng, &vars);
    Case {
        n,
        p,
        q,
        r,
        a,
        lower,
        upper,
        var_lower,
        var_upper,
        binary,
    }
}

/// `P = L Lᵀ + εI` with `L` of random rank, `q` and `r`.
fn random_cost(rng: &mut SmallRng, n: usize) -> (Vec<Vec<f64>>, Vec<f64>, f64) {
    let k = rng.gen_range(1..=n);
    let l: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..k).map(|_| rng.gen_range(-1.0..1.0)).collect())
        .collect();
    let mut p = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..n {
            p[i][j] = (0..k).map(|t| l[i][t] * l[j][t]).sum::<f64>();
        }
        p[i][i] += 1e-2;
    }
    let q: Vec<f64> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
    let r = rng.gen_range(-1.0..1.0);
    (p, q, r)
}

/// Variable bounds: continuous ones boxed, half-bounded or free; binaries mostly `[0, 1]`,
/// sometimes unbounded (the solver rounds them into `[0, 1]`) or fixed.
fn random_var_bounds(
    rng: &mut SmallRng,
    n: usize,
    cont: &[usize],
    binary: &[usize],
) -> (Vec<f64>, Vec<f64>) {
    let mut var_lower = vec![-INF; n];
    let mut var_upper = vec![INF; n];
    for &j in cont {
        let u: f64 = rng.gen();
        if u < 0.5 {
            var_lower[j] = rng.gen_range(-3.0..-0.5);
            var_upper[j] = rng.gen_range(0.5..3.0);
        } else if u < 0.7 {
            var_lower[j] = rng.gen_range(-1.0..0.0);
        } else if u < 0.8 {
            var_upper[j] = rng.gen_range(0.0..1.0);
        }
    }
    for &j in binary {
        let u: f64 = rng.gen();
        let (lo, hi) = if u < 0.8 {
            (0.0, 1.0)
        } else if u < 0.9 {
            (-INF, INF)
        } else if u < 0.95 {
            (1.0, 1.0)
        } else {
            (0.0, 0.0)
        };
        var_lower[j] = lo;
        var_upper[j] = hi;
    }
    (var_lower, var_upper)
}

/// A reference point within the variable bounds that satisfies the "planted" rows.
fn planted_point(
    rng: &mut SmallRng,
    n: usize,
    cont: &[usize],
    binary: &[usize],
    var_lower: &[f64],
    var_upper: &[f64],
) -> Vec<f64> {
    let mut xref = vec![0.0; n];
    for &j in binary {
        xref[j] = f64::from(u8::from(rng.gen_bool(0.5)));
        if var_lower[j] == 1.0 {
            xref[j] = 1.0;
        }
        if var_upper[j] == 0.0 {
            xref[j] = 0.0;
        }
    }
    for &j in cont {
        xref[j] = rng
            .gen_range(-1.0..1.0f64)
            .clamp(var_lower[j].max(-1.0), var_upper[j].min(1.0));
    }
    xref
}

/// The variables of a case, for the row generators.
struct Vars<'a> {
    n: usize,
    order: &'a [usize],
    binary: &'a [usize],
    cont: &'a [usize],
    xref: &'a [f64],
}

/// One row being generated: its coefficients and bounds.
struct Row<'a> {
    a: &'a mut [f64],
    lower: &'a mut f64,
    upper: &'a mut f64,
}

/// `count` distinct entries of `from`, in random order.
fn pick(rng: &mut SmallRng, from: &[usize], count: usize) -> Vec<usize> {
    let mut v = from.to_vec();
    v.shuffle(rng);
    v.truncate(count.min(from.len()));
    v
}

/// The rows: mixed inequalities, equalities coupling a continuous variable with binaries,
/// cardinalities, pairs of binaries and big-M rows; 70 % hold at the planted point.
#[allow(clippy::type_complexity)]
fn random_rows(rng: &mut SmallRng, v: &Vars<'_>) -> (Vec<Vec<f64>>, Vec<f64>, Vec<f64>) {
    let (n, nb) = (v.n, v.binary.len());
    let m = rng.gen_range(1..=10usize);
    let mut a = vec![vec![0.0; n]; m];
    let mut lower = vec![-INF; m];
    let mut upper = vec![INF; m];
    // Continuous variables not yet used as the pivot of an equality row: equality rows use
    // distinct ones, so the equalities always have full row rank (clarabel reports
    // InsufficientProgress, not infeasibility, for inconsistent rank-deficient equalities).
    let mut pivots = v.cont.to_vec();
    for i in 0..m {
        let planted = rng.gen_bool(0.7);
        let mut kind = rng.gen_range(0..6);
        if kind == 2 && pivots.is_empty() {
            kind = 0;
        }
        let row = Row {
            a: &mut a[i],
            lower: &mut lower[i],
            upper: &mut upper[i],
        };
        match kind {
            0 | 1 => mixed_row(rng, v, row, planted),
            2 => {
                let c = pivots.swap_remove(rng.gen_range(0..pivots.len()));
                equality_row(rng, v, row, planted, c);
            }
            3 => cardinality_row(rng, v, row, planted),
            4 if nb >= 2 => pair_row(rng, v, row, planted),
            _ => big_m_row(rng, v, row, planted),
        }
    }
    (a, lower, upper)
}

/// A mixed inequality over a random subset, one or two sided.
fn mixed_row(rng: &mut SmallRng, v: &Vars<'_>, row: Row<'_>, planted: bool) {
    let n = v.n;
    let cnt = rng.gen_range(2..=n.max(2));
    for j in pick(rng, v.order, cnt) {
        row.a[j] = rng.gen_range(-2.0..2.0);
    }
    let act: f64 = (0..n).map(|j| row.a[j] * v.xref[j]).sum();
    let slack = if planted {
        rng.gen_range(0.0..1.0)
    } else {
        rng.gen_range(-1.5..0.5)
    };
    *row.upper = act + slack;
    if rng.gen_bool(0.3) {
        *row.lower = act.min(*row.upper) - rng.gen_range(0.0..1.0);
    }
    if rng.gen_bool(0.1) {
        // Sometimes only a lower bound, sometimes a free row.
        *row.upper = INF;
        if rng.gen_bool(0.5) {
            *row.lower = -INF;
        }
    }
}

/// An equality coupling the continuous variable `c` with some binaries.
fn equality_row(rng: &mut SmallRng, v: &Vars<'_>, row: Row<'_>, planted: bool, c: usize) {
    row.a[c] = 1.0;
    let cnt = rng.gen_range(1..=v.binary.len());
    for j in pick(rng, v.binary, cnt) {
        row.a[j] = rng.gen_range(-1.5..1.5);
    }
    let act: f64 = (0..v.n).map(|j| row.a[j] * v.xref[j]).sum();
    let value = if planted {
        act
    } else {
        act + rng.gen_range(-3.0..3.0)
    };
    *row.lower = value;
    *row.upper = value;
}

/// A cardinality row `Σ x_S ≤ k` or `≥ k`.
fn cardinality_row(rng: &mut SmallRng, v: &Vars<'_>, row: Row<'_>, planted: bool) {
    let cnt = rng.gen_range(1..=v.binary.len());
    let s = pick(rng, v.binary, cnt);
    for &j in &s {
        row.a[j] = 1.0;
    }
    let act: f64 = s.iter().map(|&j| v.xref[j]).sum();
    let k = if planted {
        act
    } else {
        f64::from(rng.gen_range(0..=cnt as u32))
    };
    if rng.gen_bool(0.5) {
        *row.upper = k;
    } else {
        *row.lower = k;
    }
}

/// A pair of binaries: `x_i + x_j = 1`, `x_i ≤ x_j` or `x_i + x_j ≤ 1`.
fn pair_row(rng: &mut SmallRng, v: &Vars<'_>, row: Row<'_>, planted: bool) {
    let s = pick(rng, v.binary, 2);
    let (u, w) = (s[0], s[1]);
    match rng.gen_range(0..3) {
        0 => {
            row.a[u] = 1.0;
            row.a[w] = 1.0;
            *row.lower = 1.0;
            *row.upper = 1.0;
        }
        1 => {
            row.a[u] = 1.0;
            row.a[w] = -1.0;
            *row.upper = 0.0;
        }
        _ => {
            row.a[u] = 1.0;
            row.a[w] = 1.0;
            *row.upper = 1.0;
        }
    }
    if planted {
        let act = row.a[u] * v.xref[u] + row.a[w] * v.xref[w];
        if act > *row.upper || act < *row.lower {
            // Keep the row's shape, move its bounds to the planted point.
            if *row.lower == *row.upper {
                *row.lower = act;
                *row.upper = act;
            } else {
                *row.upper = act;
            }
        }
    }
}

/// A big-M row `c ≤ M x_b` (the continuous variable may only be positive if the binary is 1).
fn big_m_row(rng: &mut SmallRng, v: &Vars<'_>, row: Row<'_>, planted: bool) {
    let c = *v.cont.choose(rng).unwrap();
    let b = *v.binary.choose(rng).unwrap();
    row.a[c] = 1.0;
    row.a[b] = -rng.gen_range(1.0..5.0);
    let act = row.a[c] * v.xref[c] + row.a[b] * v.xref[b];
    *row.upper = if planted { act.max(0.0) } else { 0.0 };
}

/// Best objective over all binary assignments (None = infeasible), solving each continuous QP
/// with its own fresh clarabel solver.
pub fn brute_force(c: &Case) -> Option<f64> {
    let nb = c.binary.len();
    let mut best: Option<f64> = None;
    let mut xb = vec![0.0; c.n];
    for mask in 0u32..(1 << nb) {
        for (k, &j) in c.binary.iter().enumerate() {
            xb[j] = f64::from((mask >> k) & 1);
        }
        match solve_fixed(c, &xb) {
            Ok(Some((v, _))) => {
                if best.is_none_or(|bv| v < bv) {
                    best = Some(v);
                }
            }
            Ok(None) => {}
            Err(msg) => panic!("brute force, assignment {mask:b}: {msg}"),
        }
    }
    best
}

/// Solves the continuous QP left when the binaries take the values in `xb` (other entries are
/// ignored) with a fresh clarabel problem built from the dense data. `Ok(None)` = infeasible,
/// `Ok(Some((objective, iterations)))`, `Err` = clarabel failed.
pub fn solve_fixed(c: &Case, xb: &[f64]) -> Result<Option<(f64, u32)>, String> {
    let n = c.n;
    let mut is_bin = vec![false; n];
    for &j in &c.binary {
        is_bin[j] = true;
        if xb[j] < c.var_lower[j] - 1e-12 || xb[j] > c.var_upper[j] + 1e-12 {
            return Ok(None);
        }
    }
    let cont: Vec<usize> = (0..n).filter(|&j| !is_bin[j]).collect();
    let nc = cont.len();
    let (constant, qc, pm) = substituted_cost(c, xb, &cont);
    let Some((eq, ineq)) = substituted_rows(c, xb, &cont) else {
        return Ok(None);
    };
    let (mut ai, mut aj, mut av, mut b) = (vec![], vec![], vec![], vec![]);
    for (row, (coef, rhs)) in eq.iter().chain(ineq.iter()).enumerate() {
        for (j, &v) in coef.iter().enumerate() {
            if v != 0.0 {
                ai.push(row);
                aj.push(j);
                av.push(v);
            }
        }
        b.push(*rhs);
    }
    let mut cones: Vec<SupportedConeT<f64>> = vec![];
    if !eq.is_empty() {
        cones.push(ZeroConeT(eq.len()));
    }
    if !ineq.is_empty() {
        cones.push(NonnegativeConeT(ineq.len()));
    }
    let am = CscMatrix::new_from_triplets(b.len(), nc, ai, aj, av);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&pm, &qc, &am, &b, &cones, settings).unwrap();
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(Some((
            solver.solution.obj_val + constant,
            solver.solution.iterations,
        ))),
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Ok(None),
        s => Err(format!(
            "clarabel returned {s:?}: P {pm:?} q {qc:?} A {am:?} b {b:?} cones {cones:?}"
        )),
    }
}

/// The cost after substituting the binaries: its constant, the linear term and `P` (upper
/// triangle) on the continuous variables `cont`.
fn substituted_cost(c: &Case, xb: &[f64], cont: &[usize]) -> (f64, Vec<f64>, CscMatrix<f64>) {
    let mut constant = c.r;
    for &i in &c.binary {
        constant += c.q[i] * xb[i];
        for &j in &c.binary {
            constant += 0.5 * c.p[i][j] * xb[i] * xb[j];
        }
    }
    let qc: Vec<f64> = cont
        .iter()
        .map(|&i| c.q[i] + c.binary.iter().map(|&j| c.p[i][j] * xb[j]).sum::<f64>())
        .collect();
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    for (a, &i) in cont.iter().enumerate() {
        for (b, &j) in cont.iter().enumerate().skip(a) {
            if c.p[i][j] != 0.0 {
                pi.push(a);
                pj.push(b);
                pv.push(c.p[i][j]);
            }
        }
    }
    let nc = cont.len();
    (
        constant,
        qc,
        CscMatrix::new_from_triplets(nc, nc, pi, pj, pv),
    )
}

/// A row of the substituted QP: coefficients on the continuous variables, right-hand side.
type DenseRow = (Vec<f64>, f64);

/// The rows after substituting the binaries: equalities `a x = b` and inequalities `a x ≤ b`
/// (the rows, then the variable bounds); `None` when a row without continuous entries is
/// violated.
fn substituted_rows(
    c: &Case,
    xb: &[f64],
    cont: &[usize],
) -> Option<(Vec<DenseRow>, Vec<DenseRow>)> {
    let nc = cont.len();
    let mut eq: Vec<DenseRow> = vec![];
    let mut ineq: Vec<DenseRow> = vec![];
    for (i, row) in c.a.iter().enumerate() {
        let act_b: f64 = c.binary.iter().map(|&j| row[j] * xb[j]).sum();
        let coef: Vec<f64> = cont.iter().map(|&j| row[j]).collect();
        let (l, u) = (c.lower[i], c.upper[i]);
        if coef.iter().all(|&v| v == 0.0) {
            if act_b < l - 1e-9 * (1.0 + l.abs()) || act_b > u + 1e-9 * (1.0 + u.abs()) {
                return None;
            }
            continue;
        }
        if l == u {
            eq.push((coef, l - act_b));
            continue;
        }
        if u.is_finite() {
            ineq.push((coef.clone(), u - act_b));
        }
        if l.is_finite() {
            ineq.push((coef.iter().map(|v| -v).collect(), act_b - l));
        }
    }
    for (a, &j) in cont.iter().enumerate() {
        let mut e = vec![0.0; nc];
        if c.var_upper[j].is_finite() {
            e[a] = 1.0;
            ineq.push((e.clone(), c.var_upper[j]));
        }
        if c.var_lower[j].is_finite() {
            e[a] = -1.0;
            ineq.push((e, -c.var_lower[j]));
        }
    }
    Some((eq, ineq))
}

/// A sparse random MIQP of walking size (`nb` binaries, `nc` continuous, `m` rows), feasible by
/// construction (every row holds at a planted point), with the planted point.
pub fn sparse_case(seed: u64, nb: usize, nc: usize, m: usize) -> (Case, Vec<f64>) {
    let mut rng = SmallRng::seed_from_u64(seed);
    let n = nb + nc;
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rng);
    let mut binary: Vec<usize> = order[..nb].to_vec();
    binary.sort_unstable();
    let cont: Vec<usize> = order[nb..].to_vec();
    let mut p = vec![vec![0.0; n]; n];
    for (i, row) in p.iter_mut().enumerate() {
        row[i] = 1e-2;
    }
    for _ in 0..2 * n {
        let s: Vec<usize> = (0..3).map(|_| rng.gen_range(0..n)).collect();
        let v: Vec<f64> = (0..3).map(|_| rng.gen_range(-1.0..1.0)).collect();
        for a in 0..3 {
            for b in 0..3 {
                p[s[a]][s[b]] += v[a] * v[b];
            }
        }
    }
    let q: Vec<f64> = (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect();
    let mut var_lower = vec![0.0; n];
    let mut var_upper = vec![1.0; n];
    let mut xref = vec![0.0; n];
    for &j in &cont {
        var_lower[j] = -2.0;
        var_upper[j] = 2.0;
        xref[j] = rng.gen_range(-1.0..1.0);
    }
    for &j in &binary {
        xref[j] = f64::from(u8::from(rng.gen_bool(0.5)));
    }
    let mut a = vec![vec![0.0; n]; m];
    let mut lower = vec![-INF; m];
    let mut upper = vec![INF; m];
    let mut pivots = cont.clone();
    for i in 0..m {
        match rng.gen_range(0..5) {
            0 if pivots.len() > nc / 2 => {
                let c = pivots.swap_remove(rng.gen_range(0..pivots.len()));
                a[i][c] = 1.0;
                for _ in 0..2 {
                    a[i][*cont.choose(&mut rng).unwrap()] += rng.gen_range(-1.0..1.0);
                }
                a[i][*binary.choose(&mut rng).unwrap()] += rng.gen_range(-0.5..0.5);
                let act: f64 = (0..n).map(|j| a[i][j] * xref[j]).sum();
                lower[i] = act;
                upper[i] = act;
            }
            1 => {
                let s = {
                    let mut v = binary.clone();
                    v.shuffle(&mut rng);
                    v.truncate(rng.gen_range(2..=5));
                    v
                };
                let act: f64 = s.iter().map(|&j| xref[j]).sum();
                for &j in &s {
                    a[i][j] = 1.0;
                }
                if rng.gen_bool(0.5) {
                    upper[i] = act.max(1.0);
                } else {
                    lower[i] = act.min(1.0);
                }
            }
            2 => {
                let c = *cont.choose(&mut rng).unwrap();
                let b = *binary.choose(&mut rng).unwrap();
                a[i][c] = 1.0;
                a[i][b] = -3.0;
                upper[i] = (xref[c] - 3.0 * xref[b]).max(0.0);
            }
            _ => {
                for _ in 0..rng.gen_range(3..=5) {
                    a[i][order[rng.gen_range(0..n)]] += rng.gen_range(-1.0..1.0);
                }
                let act: f64 = (0..n).map(|j| a[i][j] * xref[j]).sum();
                upper[i] = act + rng.gen_range(0.0..0.5);
                if rng.gen_bool(0.5) {
                    lower[i] = act - rng.gen_range(0.0..0.5);
                }
            }
        }
    }
    let case = Case {
        n,
        p,
        q,
        r: 0.0,
        a,
        lower,
        upper,
        var_lower,
        var_upper,
        binary,
    };
    (case, xref)
}
