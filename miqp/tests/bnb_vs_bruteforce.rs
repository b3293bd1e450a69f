//! Branch-and-bound against brute force on random small MIQPs.
//!
//! The brute force enumerates every binary assignment and solves the remaining continuous QP with
//! a *fresh* clarabel problem built here from dense data with the binaries substituted out (an
//! independent code path: no `miqp` code is used for it). Both statuses (infeasible vs optimal)
//! and optima must agree, with propagation on and off.

use std::time::{Duration, Instant};

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};
use miqp::{BranchAndBound, Problem, Settings, SparseMatrix, Status};
use rand::rngs::SmallRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

const INF: f64 = f64::INFINITY;
const CASES: u64 = 500;

/// A random MIQP kept in dense form for the brute force, plus the sparse [`Problem`].
struct Case {
    n: usize,
    p: Vec<Vec<f64>>,
    q: Vec<f64>,
    r: f64,
    a: Vec<Vec<f64>>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    var_lower: Vec<f64>,
    var_upper: Vec<f64>,
    binary: Vec<usize>,
}

impl Case {
    fn problem(&self) -> Problem {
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

fn random_case(seed: u64) -> Case {
    let mut rng = SmallRng::seed_from_u64(seed);
    let nb = rng.gen_range(1..=12usize);
    let nc = rng.gen_range(1..=4usize);
    let n = nb + nc;
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rng);
    let mut binary: Vec<usize> = order[..nb].to_vec();
    let cont: Vec<usize> = order[nb..].to_vec();
    binary.shuffle(&mut rng); // the solver must not rely on the order given

    // P = L Lᵀ + εI with L of random rank.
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

    let mut var_lower = vec![-INF; n];
    let mut var_upper = vec![INF; n];
    for &j in &cont {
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
    for &j in &binary {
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

    // A reference point that satisfies the "planted" rows.
    let mut xref = vec![0.0; n];
    for &j in &binary {
        xref[j] = f64::from(u8::from(rng.gen_bool(0.5)));
        if var_lower[j] == 1.0 {
            xref[j] = 1.0;
        }
        if var_upper[j] == 0.0 {
            xref[j] = 0.0;
        }
    }
    for &j in &cont {
        xref[j] = rng
            .gen_range(-1.0..1.0f64)
            .clamp(var_lower[j].max(-1.0), var_upper[j].min(1.0));
    }

    let m = rng.gen_range(1..=10usize);
    let mut a = vec![vec![0.0; n]; m];
    let mut lower = vec![-INF; m];
    let mut upper = vec![INF; m];
    let pick = |rng: &mut SmallRng, from: &[usize], count: usize| -> Vec<usize> {
        let mut v = from.to_vec();
        v.shuffle(rng);
        v.truncate(count.min(from.len()));
        v
    };
    // Continuous variables not yet used as the pivot of an equality row: equality rows use
    // distinct ones, so the equalities always have full row rank (clarabel reports
    // InsufficientProgress, not infeasibility, for inconsistent rank-deficient equalities).
    let mut pivots = cont.clone();
    for i in 0..m {
        let planted = rng.gen_bool(0.7);
        let mut kind = rng.gen_range(0..6);
        if kind == 2 && pivots.is_empty() {
            kind = 0;
        }
        match kind {
            // Mixed inequality over a random subset, one or two sided.
            0 | 1 => {
                let cnt = rng.gen_range(2..=n.max(2));
                for j in pick(&mut rng, &order, cnt) {
                    a[i][j] = rng.gen_range(-2.0..2.0);
                }
                let act: f64 = (0..n).map(|j| a[i][j] * xref[j]).sum();
                let slack = if planted {
                    rng.gen_range(0.0..1.0)
                } else {
                    rng.gen_range(-1.5..0.5)
                };
                upper[i] = act + slack;
                if rng.gen_bool(0.3) {
                    lower[i] = act.min(upper[i]) - rng.gen_range(0.0..1.0);
                }
                if rng.gen_bool(0.1) {
                    // Sometimes only a lower bound, sometimes a free row.
                    upper[i] = INF;
                    if rng.gen_bool(0.5) {
                        lower[i] = -INF;
                    }
                }
            }
            // Equality coupling one continuous variable with some binaries.
            2 => {
                let c = pivots.swap_remove(rng.gen_range(0..pivots.len()));
                a[i][c] = 1.0;
                let cnt = rng.gen_range(1..=nb);
                for j in pick(&mut rng, &binary, cnt) {
                    a[i][j] = rng.gen_range(-1.5..1.5);
                }
                let act: f64 = (0..n).map(|j| a[i][j] * xref[j]).sum();
                let v = if planted {
                    act
                } else {
                    act + rng.gen_range(-3.0..3.0)
                };
                lower[i] = v;
                upper[i] = v;
            }
            // Cardinality Σ x_S ≤ k or ≥ k.
            3 => {
                let cnt = rng.gen_range(1..=nb);
                let s = pick(&mut rng, &binary, cnt);
                for &j in &s {
                    a[i][j] = 1.0;
                }
                let act: f64 = s.iter().map(|&j| xref[j]).sum();
                let k = if planted {
                    act
                } else {
                    f64::from(rng.gen_range(0..=cnt as u32))
                };
                if rng.gen_bool(0.5) {
                    upper[i] = k;
                } else {
                    lower[i] = k;
                }
            }
            // Pairs: x_i + x_j = 1, x_i ≤ x_j, x_i + x_j ≤ 1.
            4 if nb >= 2 => {
                let s = pick(&mut rng, &binary, 2);
                let (u, v) = (s[0], s[1]);
                match rng.gen_range(0..3) {
                    0 => {
                        a[i][u] = 1.0;
                        a[i][v] = 1.0;
                        lower[i] = 1.0;
                        upper[i] = 1.0;
                    }
                    1 => {
                        a[i][u] = 1.0;
                        a[i][v] = -1.0;
                        upper[i] = 0.0;
                    }
                    _ => {
                        a[i][u] = 1.0;
                        a[i][v] = 1.0;
                        upper[i] = 1.0;
                    }
                }
                if planted {
                    let act = a[i][u] * xref[u] + a[i][v] * xref[v];
                    if act > upper[i] || act < lower[i] {
                        // Keep the row's shape, move its bounds to the planted point.
                        if lower[i] == upper[i] {
                            lower[i] = act;
                            upper[i] = act;
                        } else {
                            upper[i] = act;
                        }
                    }
                }
            }
            // Big-M: c ≤ M x_b (the continuous variable may only be positive if the binary is 1).
            _ => {
                let c = *cont.choose(&mut rng).unwrap();
                let b = *binary.choose(&mut rng).unwrap();
                a[i][c] = 1.0;
                a[i][b] = -rng.gen_range(1.0..5.0);
                let act = a[i][c] * xref[c] + a[i][b] * xref[b];
                upper[i] = if planted { act.max(0.0) } else { 0.0 };
            }
        }
    }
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

/// Best objective over all binary assignments (None = infeasible), solving each continuous QP
/// with its own fresh clarabel solver.
fn brute_force(c: &Case) -> Option<f64> {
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
fn solve_fixed(c: &Case, xb: &[f64]) -> Result<Option<(f64, u32)>, String> {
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
    // Constant and linear terms after substituting the binaries.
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
    // Rows: equalities first, then inequalities, then bounds.
    let mut eq: Vec<(Vec<f64>, f64)> = vec![];
    let mut ineq: Vec<(Vec<f64>, f64)> = vec![];
    for (i, row) in c.a.iter().enumerate() {
        let act_b: f64 = c.binary.iter().map(|&j| row[j] * xb[j]).sum();
        let coef: Vec<f64> = cont.iter().map(|&j| row[j]).collect();
        let (l, u) = (c.lower[i], c.upper[i]);
        if coef.iter().all(|&v| v == 0.0) {
            if act_b < l - 1e-9 * (1.0 + l.abs()) || act_b > u + 1e-9 * (1.0 + u.abs()) {
                return Ok(None);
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
    let pm = CscMatrix::new_from_triplets(nc, nc, pi, pj, pv);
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

#[derive(Default)]
struct Totals {
    nodes: u64,
    qp_solves: u64,
    qp_iterations: u64,
    propagated_prunes: u64,
    time: Duration,
}

#[test]
fn bnb_matches_brute_force_on_random_miqps() {
    let started = Instant::now();
    let settings = Settings::default().rel_gap(1e-9).abs_gap(1e-9);
    let (mut feasible, mut infeasible) = (0, 0);
    let mut with_prop = Totals::default();
    let mut without_prop = Totals::default();
    let mut parallel = Totals::default();
    let mut helper_nodes = 0;
    let mut bf_time = Duration::ZERO;
    for seed in 0..CASES {
        let case = random_case(seed);
        let problem = case.problem();
        let t = Instant::now();
        let expected = brute_force(&case);
        bf_time += t.elapsed();
        match expected {
            Some(_) => feasible += 1,
            None => infeasible += 1,
        }
        // Serial with and without propagation, and the parallel search on 2 and 3 threads.
        for (propagation, threads) in [(true, 1), (false, 1), (true, 2), (true, 3)] {
            let mut bnb =
                BranchAndBound::new(&problem, settings.propagation(propagation).threads(threads))
                    .unwrap();
            let rep = bnb.solve(&[], None);
            let ctx = format!(
                "seed {seed}, propagation {propagation}, threads {threads}: {rep:?}, \
                 expected {expected:?}"
            );
            helper_nodes += rep.helper_nodes;
            let tot = match (propagation, threads) {
                (true, 1) => &mut with_prop,
                (false, _) => &mut without_prop,
                _ => &mut parallel,
            };
            tot.nodes += u64::from(rep.nodes);
            tot.qp_solves += u64::from(rep.qp_solves);
            tot.qp_iterations += u64::from(rep.qp_iterations);
            tot.propagated_prunes += u64::from(rep.propagated_prunes);
            tot.time += rep.solve_time;
            assert_eq!(rep.qp_failures, 0, "{ctx}");
            match expected {
                None => assert_eq!(rep.status, Status::Infeasible, "{ctx}"),
                Some(opt) => {
                    assert_eq!(rep.status, Status::Optimal, "{ctx}");
                    assert!(
                        (rep.objective - opt).abs() <= 1e-6 * opt.abs().max(1.0),
                        "{ctx}: objective differs by {}",
                        rep.objective - opt
                    );
                    let x = bnb.solution();
                    for &j in &problem.binary {
                        assert!(x[j] == 0.0 || x[j] == 1.0, "{ctx}: x[{j}] = {}", x[j]);
                    }
                    assert!(problem.max_violation(x) < 1e-6, "{ctx}: violation");
                    assert!(
                        (problem.objective(x) - rep.objective).abs() < 1e-9 * opt.abs().max(1.0)
                    );
                    assert!(
                        rep.bound <= rep.objective + 1e-9 && rep.gap <= 1e-6,
                        "{ctx}"
                    );
                }
            }
        }
    }
    let per_qp = |t: &Totals| t.time.as_secs_f64() * 1e6 / t.qp_solves.max(1) as f64;
    eprintln!(
        "{CASES} cases: {feasible} feasible, {infeasible} infeasible; brute force {:.2} s",
        bf_time.as_secs_f64()
    );
    for (name, t) in [
        ("propagation on", &with_prop),
        ("propagation off", &without_prop),
        ("2 and 3 threads, propagation on", &parallel),
    ] {
        eprintln!(
            "{name}: nodes {}, qp_solves {}, propagated prunes {}, {:.1} iterations/QP, \
             B&B time {:.3} s, {:.1} µs per QP",
            t.nodes,
            t.qp_solves,
            t.propagated_prunes,
            t.qp_iterations as f64 / t.qp_solves.max(1) as f64,
            t.time.as_secs_f64(),
            per_qp(t)
        );
    }
    eprintln!("total {:.2} s", started.elapsed().as_secs_f64());
    // Both kinds must occur in decent numbers, and propagation must matter.
    assert!(
        feasible >= CASES / 3 && infeasible >= CASES / 6,
        "{feasible} / {infeasible}"
    );
    assert!(with_prop.propagated_prunes > 0);
    assert!(helper_nodes > 0, "the helper threads explored no node");
    assert!(with_prop.qp_solves < without_prop.qp_solves);
}

/// A sparse random MIQP of walking size (`nb` binaries, `nc` continuous, `m` rows), feasible by
/// construction (every row holds at a planted point), with the planted point.
fn sparse_case(seed: u64, nb: usize, nc: usize, m: usize) -> (Case, Vec<f64>) {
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

/// Measurement, not a check: clarabel's cost per node on walking-sized random MIQPs, and how
/// binaries fixed by two inequality rows compare with substituting them out.
/// `cargo test --release -p controller --test bnb_vs_bruteforce -- --ignored --nocapture`
#[test]
#[ignore]
fn measure_node_cost() {
    const REPS: u32 = 20;
    for &(nb, nc, m) in &[(60usize, 80usize, 580usize), (100, 90, 740)] {
        let (case, xref) = sparse_case(7, nb, nc, m);
        let problem = case.problem();
        let t = Instant::now();
        let mut bnb =
            BranchAndBound::new(&problem, Settings::default().propagation(false)).unwrap();
        let setup = t.elapsed();
        let rows = bnb.clarabel_rows();
        let mean = |f: &mut dyn FnMut() -> (Duration, u32)| {
            let (mut t, mut it) = (Duration::ZERO, 0);
            for _ in 0..REPS {
                let (d, i) = f();
                t += d;
                it += i;
            }
            (
                t.as_secs_f64() * 1e3 / f64::from(REPS),
                f64::from(it) / f64::from(REPS),
            )
        };
        // Root relaxation: one node, no candidate.
        bnb.set_settings(Settings::default().propagation(false).max_nodes(1))
            .unwrap();
        let root = mean(&mut || {
            let r = bnb.solve(&[], None);
            assert_eq!(r.qp_solves, 1);
            (r.solve_time, r.qp_iterations)
        });
        // All binaries fixed (two inequality rows each): the planted point as a candidate.
        bnb.set_settings(Settings::default().propagation(false).max_nodes(0))
            .unwrap();
        let fixed = mean(&mut || {
            let r = bnb.solve(&[&xref], None);
            assert_eq!((r.qp_solves, r.candidates_accepted), (1, 1));
            (r.solve_time, r.qp_iterations)
        });
        // Half the binaries fixed through their bounds, root relaxation of the rest.
        let (mut vl, mut vu) = (problem.var_lower.clone(), problem.var_upper.clone());
        for &j in &problem.binary[..nb / 2] {
            vl[j] = xref[j];
            vu[j] = xref[j];
        }
        bnb.update_var_bounds(&vl, &vu).unwrap();
        bnb.set_settings(Settings::default().propagation(false).max_nodes(1))
            .unwrap();
        let half = mean(&mut || {
            let r = bnb.solve(&[], None);
            (r.solve_time, r.qp_iterations)
        });
        bnb.update_var_bounds(&problem.var_lower, &problem.var_upper)
            .unwrap();
        // The same all-fixed QP with the binaries substituted out, fresh clarabel set-up included.
        let subst = mean(&mut || {
            let t = Instant::now();
            let (_, it) = solve_fixed(&case, &xref).unwrap().unwrap();
            (t.elapsed(), it)
        });
        eprintln!(
            "{} vars / {nb} binaries / {m} rows ({rows} clarabel rows), set-up {:.2} ms:\n  \
             root relaxation {:.2} ms ({:.1} it), half fixed {:.2} ms ({:.1} it), all fixed as \
             two rows {:.2} ms ({:.1} it), all fixed substituted out (fresh set-up) {:.2} ms \
             ({:.1} it)",
            nb + nc,
            setup.as_secs_f64() * 1e3,
            root.0,
            root.1,
            half.0,
            half.1,
            fixed.0,
            fixed.1,
            subst.0,
            subst.1
        );
        for propagation in [false, true] {
            bnb.set_settings(
                Settings::default()
                    .propagation(propagation)
                    .time_limit(Some(Duration::from_secs(2))),
            )
            .unwrap();
            let r = bnb.solve(&[], None);
            eprintln!(
                "  B&B (propagation {propagation}, 2 s): {:?}, gap {:.2e}, {} nodes, {} QPs, {} \
                 propagated prunes, {:.2} ms per QP, {:.1} it per QP",
                r.status,
                r.gap,
                r.nodes,
                r.qp_solves,
                r.propagated_prunes,
                r.solve_time.as_secs_f64() * 1e3 / f64::from(r.qp_solves.max(1)),
                f64::from(r.qp_iterations) / f64::from(r.qp_solves.max(1))
            );
        }
    }
}
