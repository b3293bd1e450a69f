//! Unit tests of the dense dual active-set solver, against clarabel.

use super::*;
use crate::problem::SparseMatrix;
use crate::relax::clarabel::{QpResult, QpStatus, QpWorkspace};
use crate::{DifferenceBox, Problem};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64) / ((1u64 << 53) as f64)
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

/// A random convex QP with a rank-deficient `P`, redundant and dependent rows, equalities,
/// one-sided rows and variable bounds; feasible around a planted point unless `infeasible`.
/// The entries `(i, j, v)` of `P` (upper triangle) mapped by `f` (`None` drops one).
fn p_entries(
    p: &Problem,
    f: impl Fn(usize, usize, f64) -> Option<f64>,
) -> Vec<(usize, usize, f64)> {
    p.p.triplets()
        .filter_map(|(i, j, v)| f(i, j, v).map(|w| (i, j, w)))
        .collect()
}

/// Replaces `P` by the upper-triangular `entries`.
fn set_p(p: &mut Problem, entries: &[(usize, usize, f64)]) {
    let pi: Vec<usize> = entries.iter().map(|e| e.0).collect();
    let pj: Vec<usize> = entries.iter().map(|e| e.1).collect();
    let pv: Vec<f64> = entries.iter().map(|e| e.2).collect();
    p.p = SparseMatrix::upper_triangular_from_triplets(p.n, &pi, &pj, &pv).unwrap();
}

/// `(x₀ + x₁)²` as upper-triangular entries of `P` (`½zᵀPz = ½(z₀ + z₁)²`).
const SUM_SQUARED_01: [(usize, usize, f64); 3] = [(0, 0, 1.0), (0, 1, 1.0), (1, 1, 1.0)];

fn random_qp(seed: u64, infeasible: bool) -> Problem {
    let mut rng = Rng(seed.wrapping_mul(0x9E3779B97F4A7C15) | 1);
    let n = 4 + (rng.next() * 14.0) as usize;
    let rank = 1 + (rng.next() * n as f64) as usize;
    let mut b = vec![0.0; rank * n];
    for v in b.iter_mut() {
        *v = rng.range(-1.0, 1.0);
    }
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    for i in 0..n {
        for j in i..n {
            let s: f64 = (0..rank).map(|r| b[r * n + i] * b[r * n + j]).sum();
            pi.push(i);
            pj.push(j);
            pv.push(s);
        }
    }
    let x0: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
    let m_base = 2 + (rng.next() * 2.0 * n as f64) as usize;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for _ in 0..m_base {
        let mut r = vec![0.0; n];
        for v in r.iter_mut() {
            if rng.next() < 0.5 {
                *v = rng.range(-2.0, 2.0);
            }
        }
        rows.push(r);
    }
    // Duplicates, negations and sums of rows (dependent rows).
    for _ in 0..m_base / 2 {
        let a = (rng.next() * rows.len() as f64) as usize;
        let c = (rng.next() * rows.len() as f64) as usize;
        let kind = rng.next();
        let r: Vec<f64> = if kind < 0.3 {
            rows[a].clone()
        } else if kind < 0.5 {
            rows[a].iter().map(|v| -v).collect()
        } else {
            rows[a].iter().zip(&rows[c]).map(|(x, y)| x + y).collect()
        };
        rows.push(r);
    }
    let m = rows.len();
    let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
    let mut lower = vec![];
    let mut upper = vec![];
    for (i, r) in rows.iter().enumerate() {
        for (j, &v) in r.iter().enumerate() {
            if v != 0.0 {
                ai.push(i);
                aj.push(j);
                av.push(v);
            }
        }
        let ax: f64 = r.iter().zip(&x0).map(|(a, x)| a * x).sum();
        let kind = if i < m_base {
            rng.next()
        } else {
            rng.range(0.1, 1.0)
        };
        let (l, u) = if kind < 0.1 {
            (ax, ax)
        } else if kind < 0.4 {
            (ax - rng.range(0.0, 0.5), f64::INFINITY)
        } else if kind < 0.7 {
            (f64::NEG_INFINITY, ax + rng.range(0.0, 0.5))
        } else {
            (ax - rng.range(0.0, 0.5), ax + rng.range(0.0, 0.5))
        };
        lower.push(l);
        upper.push(u);
    }
    if infeasible {
        // Two copies of the first row with disjoint ranges.
        let r = rows[0].clone();
        let ax: f64 = r.iter().zip(&x0).map(|(a, x)| a * x).sum();
        for (k, (l, u)) in [(ax + 1.0, f64::INFINITY), (f64::NEG_INFINITY, ax - 1.0)]
            .into_iter()
            .enumerate()
        {
            for (j, &v) in r.iter().enumerate() {
                if v != 0.0 {
                    ai.push(m + k);
                    aj.push(j);
                    av.push(v);
                }
            }
            lower.push(l);
            upper.push(u);
        }
    }
    let mr = lower.len();
    let mut var_lower = vec![f64::NEG_INFINITY; n];
    let mut var_upper = vec![f64::INFINITY; n];
    for j in 0..n {
        // Keep every QP bounded: a box around the planted point.
        var_lower[j] = x0[j] - rng.range(0.0, 2.0);
        var_upper[j] = x0[j] + rng.range(0.0, 2.0);
    }
    Problem {
        n,
        p: SparseMatrix::upper_triangular_from_triplets(n, &pi, &pj, &pv).unwrap(),
        q: (0..n).map(|_| rng.range(-3.0, 3.0)).collect(),
        r: 0.0,
        a: SparseMatrix::from_triplets(mr, n, &ai, &aj, &av).unwrap(),
        lower,
        upper,
        var_lower,
        var_upper,
        binary: vec![],
    }
}

/// Solves `p` with the dense solver from an empty working set and checks it against
/// clarabel's answer `c`: the same status, the same bound and a feasible `x` when solved.
/// Returns whether it was solved. `d` is left holding the solve.
fn assert_agrees_with_clarabel(
    seed: u64,
    p: &Problem,
    c: &QpResult,
    d: &mut DualActiveSet,
) -> bool {
    let r = d.solve(&vec![0.0; p.n], f64::INFINITY, 0.0);
    match c.status {
        QpStatus::Solved => {
            assert_eq!(r.status, DualStatus::Solved, "seed {seed}: {r:?} vs {c:?}");
            let tol = 1e-6 * (1.0 + c.bound.abs());
            assert!(
                (r.bound - c.bound).abs() < tol,
                "seed {seed}: dual {} clarabel {}",
                r.bound,
                c.bound
            );
            assert!(
                p.max_violation(d.x()) < 1e-7,
                "seed {seed}: viol {:e} {r:?}",
                p.max_violation(d.x())
            );
            true
        }
        QpStatus::Infeasible => {
            assert_eq!(r.status, DualStatus::Infeasible, "seed {seed}: {r:?}");
            false
        }
        s => panic!("seed {seed}: clarabel {s:?}"),
    }
}

#[test]
fn agrees_with_clarabel_on_random_degenerate_qps() {
    let mut solved = 0;
    for seed in 0..400u64 {
        let infeasible = seed % 5 == 4;
        let p = random_qp(seed, infeasible);
        let c = QpWorkspace::new(&p, &vec![false; p.n]).unwrap().solve();
        let mut d = DualActiveSet::new(&p).unwrap();
        if assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
            solved += 1;
        }
    }
    assert!(solved > 250, "{solved}");
}

/// A variable with neither a box nor curvature: no certified bound exists, so the solver
/// refuses the problem (the branch-and-bound then uses clarabel).
#[test]
fn refuses_a_free_variable_without_curvature() {
    let mut p = random_qp(3, false);
    p.var_lower[0] = f64::NEG_INFINITY;
    p.var_upper[0] = f64::INFINITY;
    // P with no entry touching variable 0.
    let entries = p_entries(&p, |i, j, v| (i != 0 && j != 0).then_some(v));
    set_p(&mut p, &entries);
    assert!(DualActiveSet::new(&p).is_err());
}

/// The random QP of `seed` with its first half of the variables unboxed and given curvature
/// (next to boxed, possibly flat ones), and clarabel's solution; None if clarabel does not
/// solve it.
fn half_free_qp(seed: u64) -> Option<(Problem, QpResult)> {
    let mut p = random_qp(seed, false);
    let nf = p.n / 2;
    let entries = p_entries(&p, |i, j, v| {
        Some(v + if i == j && i < nf { 0.5 } else { 0.0 })
    });
    set_p(&mut p, &entries);
    for j in 0..nf {
        p.var_lower[j] = f64::NEG_INFINITY;
        p.var_upper[j] = f64::INFINITY;
    }
    let c = QpWorkspace::new(&p, &vec![false; p.n]).unwrap().solve();
    (c.status == QpStatus::Solved).then_some((p, c))
}

/// Variables that `P` does not couple to the others (as the binaries of the walking MIQP)
/// make the `D_i` of their bound rows, and of rows on them only, sparse ([`DRows`]); the
/// solves that add those rows up sparsely agree with clarabel.
#[test]
fn agrees_with_clarabel_with_uncoupled_variables() {
    let mut solved = 0;
    for seed in 0..300u64 {
        let (p, nu) = uncoupled_qp(seed);
        let n = p.n;
        let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
        let mut d = DualActiveSet::new(&p).unwrap();
        // The bound rows of the uncoupled variables, and the two rows on them where two
        // nonzeros are few enough to be kept sparse.
        let extra = if 2 <= n / SPARSE_D_FRACTION { 2 } else { 0 };
        assert!(d.d_rows.sparse_rows() >= nu + extra, "seed {seed}");
        if assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
            solved += 1;
        }
    }
    assert!(solved > 120, "{solved}");
}

#[test]
fn binaries_and_boxed_variables_get_the_boxed_weight() {
    // A binary lies in [0, 1] whatever bounds the problem gives it: boxed, as in the
    // certificate. Only the variables without a box (and not binary) get the small weight.
    let mut p = random_qp(3, false);
    let n = p.n;
    p.var_lower[0] = f64::NEG_INFINITY;
    p.var_upper[0] = f64::INFINITY;
    p.binary = vec![0];
    p.var_lower[1] = f64::NEG_INFINITY;
    p.var_upper[1] = f64::INFINITY;
    p.var_lower[2] = -1.0;
    p.var_upper[2] = 1.0;
    let d = DualActiveSet::new(&p).expect("convex on its free variables");
    assert_eq!(d.eps.len(), n);
    assert_eq!(
        (d.eps[0], d.eps[1], d.eps[2]),
        (EPS_BOXED, EPS_FREE, EPS_BOXED)
    );
}

#[test]
fn eliminated_set_changes_update_the_factor_exactly() {
    // Solve, then fix and free a few uncoupled variables with the working set kept: the
    // factor must stay that of the reduced Gram matrix of the working rows (without
    // `a_ij a_kj/ε_j` of the eliminated variables), with no constant or eliminated row left
    // in it, whether the rank-1 changes or a refactorisation made it; and the next solve must
    // agree with clarabel on the changed bounds.
    let (mut updated, mut solved) = (0, 0);
    for seed in 0..200u64 {
        let (mut p, nu) = uncoupled_qp(seed);
        let (n, m) = (p.n, p.m());
        let mut d = DualActiveSet::new(&p).unwrap();
        let first = d.solve(&vec![0.0; n], f64::INFINITY, 0.0);
        if first.status != DualStatus::Solved {
            continue;
        }
        let (lo0, hi0) = (p.var_lower.clone(), p.var_upper.clone());
        let mut rng = Rng(seed + 101);
        for round in 0..4 {
            // One or two uncoupled variables change: fixed inside their box, or freed.
            for _ in 0..1 + round % 2 {
                let j = n - nu + (rng.range(0.0, nu as f64) as usize).min(nu - 1);
                if p.var_lower[j] == p.var_upper[j] {
                    (p.var_lower[j], p.var_upper[j]) = (lo0[j], hi0[j]);
                } else {
                    let v = rng.range(lo0[j], hi0[j]);
                    (p.var_lower[j], p.var_upper[j]) = (v, v);
                }
                d.set_var_bounds(j, p.var_lower[j], p.var_upper[j]);
            }
            let before = d.factor_updates;
            d.refresh_elimination();
            updated += d.factor_updates - before;
            let nw = d.w.len();
            let total = m + n;
            for a in 0..nw {
                let ra = d.w[a];
                assert!(!d.eliminated(ra), "seed {seed}: eliminated row {ra} in W");
                assert!(d.mnorm2(ra) > 0.0, "seed {seed}: constant row {ra} in W");
                for b in 0..=a {
                    let rb = d.w[b];
                    let mut want = d.gram[ra * total + rb];
                    for j in 0..n {
                        if d.elim[j] {
                            let coef = |r: usize| {
                                if r >= m {
                                    f64::from(u8::from(r - m == j))
                                } else {
                                    (d.row_ptr[r]..d.row_ptr[r + 1])
                                        .find(|&k| d.col[k] == j)
                                        .map_or(0.0, |k| d.val[k])
                                }
                            };
                            want -= coef(ra) * coef(rb) / d.eps[j];
                        }
                    }
                    let got: f64 = (0..=b).map(|c| d.g[a * n + c] * d.g[b * n + c]).sum();
                    let scale = (d.m_norm2[ra] * d.m_norm2[rb]).sqrt();
                    assert!(
                        (got - want).abs() <= 1e-9 * scale,
                        "seed {seed} round {round}: G[{ra}][{rb}] {got} against {want}"
                    );
                }
            }
            let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
            if assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
                solved += 1;
            }
        }
    }
    assert!(updated > 150, "the rank-1 path ran {updated} times");
    assert!(solved > 100, "{solved}");
}

/// A random QP whose last `nu` variables `P` does not couple (returned with `nu`), with
/// two extra rows on two of them around the middle of their boxes.
fn uncoupled_qp(seed: u64) -> (Problem, usize) {
    let mut p = random_qp(seed, seed % 5 == 4);
    let n = p.n;
    let nu = (n / 3).max(2);
    let coupled = n - nu;
    let entries = p_entries(&p, |i, j, v| (i < coupled && j < coupled).then_some(v));
    set_p(&mut p, &entries);
    let mut t: Vec<(usize, usize, f64)> = p.a.triplets().collect();
    let m = p.m();
    for (k, sign) in [(0, 1.0), (1, -1.0)] {
        let mut mid = 0.0;
        for (j, c) in [(coupled, 1.0), (coupled + 1, sign)] {
            t.push((m + k, j, c));
            mid += c * 0.5 * (p.var_lower[j] + p.var_upper[j]);
        }
        p.lower.push(mid - 0.2);
        p.upper.push(mid + 0.2);
    }
    let ai: Vec<usize> = t.iter().map(|e| e.0).collect();
    let aj: Vec<usize> = t.iter().map(|e| e.1).collect();
    let av: Vec<f64> = t.iter().map(|e| e.2).collect();
    p.a = SparseMatrix::from_triplets(m + 2, n, &ai, &aj, &av).unwrap();
    (p, nu)
}

#[test]
fn a_violated_row_on_eliminated_variables_only_is_infeasible() {
    // 1.2·x_a + 0.7·x_b ≤ c on two uncoupled variables, both fixed, violated by 5e-9 (more
    // than the feasibility tolerance): no working set can absorb a constant row, so the node
    // is infeasible; it must not be reported solved with the row in the working set, nor
    // fail on a rounding-level pivot.
    let mut checked = 0;
    for seed in 0..40u64 {
        let (mut p, nu) = uncoupled_qp(seed);
        let n = p.n;
        let (a, b) = (n - nu, n - nu + 1);
        let (va, vb) = (
            0.5 * (p.var_lower[a] + p.var_upper[a]),
            0.5 * (p.var_lower[b] + p.var_upper[b]),
        );
        let mut t: Vec<(usize, usize, f64)> = p.a.triplets().collect();
        let m = p.m();
        t.push((m, a, 1.2));
        t.push((m, b, 0.7));
        p.lower.push(f64::NEG_INFINITY);
        p.upper.push(1.2 * va + 0.7 * vb - 5e-9);
        let ai: Vec<usize> = t.iter().map(|e| e.0).collect();
        let aj: Vec<usize> = t.iter().map(|e| e.1).collect();
        let av: Vec<f64> = t.iter().map(|e| e.2).collect();
        p.a = SparseMatrix::from_triplets(m + 1, n, &ai, &aj, &av).unwrap();
        let mut d = DualActiveSet::new(&p).unwrap();
        // Solved first with the row slack (its bound relaxed), then with both fixed.
        let mut lower = p.lower.clone();
        let mut upper = p.upper.clone();
        upper[m] = f64::INFINITY;
        d.set_row_bounds(&lower, &upper);
        if d.solve(&vec![0.0; n], f64::INFINITY, 0.0).status != DualStatus::Solved {
            continue;
        }
        upper[m] = p.upper[m];
        lower[m] = p.lower[m];
        d.set_row_bounds(&lower, &upper);
        d.set_var_bounds(a, va, va);
        d.set_var_bounds(b, vb, vb);
        let r = d.solve(&vec![0.0; n], f64::INFINITY, 0.0);
        assert_eq!(r.status, DualStatus::Infeasible, "seed {seed}: {r:?}");
        checked += 1;
    }
    assert!(checked > 10, "{checked}");
}

#[test]
fn fixed_uncoupled_variables_are_eliminated_and_agree_with_clarabel() {
    // Fix some uncoupled variables (as branching fixes binaries) after a first solve, so
    // that the working set carried over is factorised again without them, then free them
    // again; every solve is compared with clarabel on the same bounds.
    let (mut solved, mut eliminated) = (0, 0);
    for seed in 0..200u64 {
        let (mut p, nu) = uncoupled_qp(seed);
        let n = p.n;
        let mut d = DualActiveSet::new(&p).unwrap();
        let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
        if !assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
            continue;
        }
        let optimum = d.x().to_vec();
        let original = (p.var_lower.clone(), p.var_upper.clone());
        for round in 0..4u64 {
            for k in 0..nu {
                let j = n - nu + k;
                let (lo, hi) = (original.0[j], original.1[j]);
                // Round 0 fixes two thirds of them at the optimum (the same optimum), round
                // 1 moves them, still fixed, inside their box (the split rows must follow
                // the values), round 2 fixes the other third inside their box (often
                // infeasible), round 3 frees them all.
                let (l, u) = match (round, (k as u64 + seed) % 3) {
                    (0, 0 | 1) => (optimum[j], optimum[j]),
                    (1, 0 | 1) => {
                        let v = lo + 0.6 * (hi - lo);
                        (v, v)
                    }
                    (2, 2) => {
                        let v = lo + 0.3 * (hi - lo);
                        (v, v)
                    }
                    _ => (lo, hi),
                };
                p.var_lower[j] = l;
                p.var_upper[j] = u;
                d.set_var_bounds(j, l, u);
            }
            let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
            eliminated += d.elim_list.len();
            if assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
                solved += 1;
                for &j in &d.elim_list {
                    assert_eq!(d.x()[j], p.var_lower[j], "seed {seed}: x_{j} held");
                }
            }
        }
    }
    assert!(solved > 200 && eliminated > 250, "{solved} {eliminated}");
}

/// The cut inside a proximal iteration: a solve cut short reports a bound that reaches the
/// threshold and is below the optimum (so a threshold above the optimum never cuts), and
/// the dual objective kept up to date by the steps is the proximal objective of the
/// iterate, with some uncoupled variables eliminated (a wrong constant, or a step's
/// increment left out, fails the comparison or leaves the gate shut: no cuts).
#[test]
fn cuts_are_valid_bounds_that_reach_the_threshold() {
    let (mut cuts, mut checked) = (0, 0);
    for seed in 0..200u64 {
        let (mut p, nu) = uncoupled_qp(seed);
        let n = p.n;
        for k in (0..nu).step_by(3) {
            let j = n - nu + k;
            let v = p.var_lower[j] + 0.4 * (p.var_upper[j] - p.var_lower[j]);
            (p.var_lower[j], p.var_upper[j]) = (v, v);
        }
        let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
        if c.status != QpStatus::Solved {
            continue;
        }
        let opt = c.bound;
        let tol = 1e-6 * (1.0 + opt.abs());
        let far: Vec<f64> = (0..n).map(|j| 2.0 * (j as f64 % 3.0 - 1.0)).collect();
        for delta in [-1e-3, 1e-3, 1e-2, 1e-1] {
            let threshold = opt - delta * (1.0 + opt.abs());
            let mut d = DualActiveSet::new(&p).unwrap();
            let r = d.solve(&far, threshold, 0.0);
            assert_eq!(r.status, DualStatus::Solved, "seed {seed} δ {delta}");
            assert!(r.bound <= opt + tol, "seed {seed}: {} > {opt}", r.bound);
            if r.cut {
                assert!(delta > 0.0, "seed {seed}: cut above the optimum");
                assert!(
                    r.bound >= threshold,
                    "seed {seed}: {} < {threshold}",
                    r.bound
                );
                cuts += 1;
            } else {
                let d2: f64 = (0..n)
                    .map(|j| d.eps[j] * (d.x[j] - d.xbar[j]).powi(2))
                    .sum();
                let prox = d.objective() + 0.5 * d2;
                let tracked = d.dual_value + d.prox_offset;
                let scale = 1e-8 * (1.0 + d.dual_value.abs() + d.prox_offset.abs());
                assert!(
                    (prox - tracked).abs() <= scale,
                    "seed {seed}: proximal objective {prox}, tracked {tracked}"
                );
            }
            checked += 1;
        }
    }
    assert!(
        checked > 120 && cuts > 30,
        "{cuts} cuts in {checked} solves"
    );
}

/// With unboxed, strongly convex variables next to boxed flat ones, every early (inexact)
/// proximal bound is below the exact optimum, and the converged one equals it.
#[test]
fn early_bounds_are_below_the_optimum() {
    let mut checked = 0;
    for seed in 0..200u64 {
        let Some((p, c)) = half_free_qp(seed) else {
            continue;
        };
        let mut d = DualActiveSet::new(&p).unwrap();
        let exact = d.solve(&vec![0.0; p.n], f64::INFINITY, 0.0);
        assert_eq!(exact.status, DualStatus::Solved, "seed {seed}");
        let tol = 1e-6 * (1.0 + c.bound.abs());
        assert!((exact.bound - c.bound).abs() < tol, "seed {seed}");
        // One proximal iteration from far away: a threshold below every value stops it
        // at the first iterate (the bound cannot prune, the iterate is not fractional, so
        // force the stop with threshold = -inf: f − slack ≥ −∞).
        let mut d = DualActiveSet::new(&p).unwrap();
        let far: Vec<f64> = (0..p.n).map(|j| 3.0 * (j as f64 % 3.0 - 1.0)).collect();
        let early = d.solve(&far, f64::NEG_INFINITY, 0.0);
        assert_eq!(early.status, DualStatus::Solved, "seed {seed}");
        assert_eq!(early.outer, 1, "seed {seed}");
        assert!(
            early.bound <= c.bound + tol,
            "seed {seed}: {} > {}",
            early.bound,
            c.bound
        );
        checked += 1;
    }
    assert!(checked > 100, "{checked}");
}

/// The Lagrangian bound of arbitrary multipliers and points is below the optimum (weak
/// duality, whatever they are), and with the solver's own multipliers and minimiser it is
/// the optimum: a wrong sign convention or a missing term fails one of the two.
#[test]
fn lagrangian_bounds_are_valid_and_tight_at_the_solution() {
    let mut rng = Rng(7);
    let (mut checked, mut tight) = (0, 0);
    for seed in 0..200u64 {
        let Some((p, c)) = half_free_qp(seed) else {
            continue;
        };
        let tol = 1e-6 * (1.0 + c.bound.abs());
        let mut d = DualActiveSet::new(&p).unwrap();
        let exact = d.solve(&vec![0.0; p.n], f64::INFINITY, 0.0);
        assert_eq!(exact.status, DualStatus::Solved, "seed {seed}");
        let (rows, x) = (d.working_set().to_vec(), d.x().to_vec());
        let mus = d.working_state().1.to_vec();
        let at_solution = d.lagrangian_bound(&x, &rows, &mus);
        assert!(
            at_solution <= c.bound + tol,
            "seed {seed}: {at_solution} > {}",
            c.bound
        );
        if at_solution >= c.bound - 1e-4 * (1.0 + c.bound.abs()) {
            tight += 1;
        }
        // Random rows, multipliers of both signs, a random point: still a lower bound.
        let total = p.m() + p.n;
        for _ in 0..20 {
            let k = 1 + (rng.next() * 6.0) as usize;
            let rows: Vec<usize> = (0..k)
                .map(|_| (rng.next() * total as f64) as usize)
                .collect();
            let mus: Vec<f64> = (0..k).map(|_| rng.range(-5.0, 5.0)).collect();
            let xbar: Vec<f64> = (0..p.n).map(|_| rng.range(-3.0, 3.0)).collect();
            let lb = d.lagrangian_bound(&xbar, &rows, &mus);
            assert!(lb <= c.bound + tol, "seed {seed}: {lb} > {}", c.bound);
        }
        checked += 1;
    }
    assert!(checked > 100, "{checked}");
    assert!(tight * 10 >= checked * 9, "tight on {tight} of {checked}");
}

/// Two free variables with curvature only on their sum and an implied box on their
/// difference (a row): certifiable only in the coordinates (mid, difference), and there
/// every early bound is below the optimum.
#[test]
fn difference_boxes_certify_flat_differences() {
    let mut checked = 0;
    for seed in 0..200u64 {
        let mut p = random_qp(seed, false);
        let mut entries = SUM_SQUARED_01.to_vec();
        entries.extend(p_entries(&p, |i, j, v| (i > 1 && j > 1).then_some(v)));
        set_p(&mut p, &entries);
        // x0 − x1 ∈ [lo, lo + 1] as a row; both variables unboxed.
        let lo = p.var_lower[0] - p.var_upper[1];
        let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
        for (i, j, v) in p.a.triplets() {
            ai.push(i);
            aj.push(j);
            av.push(v);
        }
        let m = p.m();
        ai.extend([m, m]);
        aj.extend([0, 1]);
        av.extend([1.0, -1.0]);
        p.a = SparseMatrix::from_triplets(m + 1, p.n, &ai, &aj, &av).unwrap();
        p.lower.push(lo);
        p.upper.push(lo + 1.0);
        for j in 0..2 {
            p.var_lower[j] = f64::NEG_INFINITY;
            p.var_upper[j] = f64::INFINITY;
        }
        assert!(
            DualActiveSet::new(&p).is_err(),
            "seed {seed}: x0 − x1 is flat and free"
        );
        let mut qp = QpWorkspace::new(&p, &vec![false; p.n]).unwrap();
        let c = qp.solve();
        if c.status != QpStatus::Solved {
            continue;
        }
        let pair = [DifferenceBox {
            i: 0,
            j: 1,
            lower: lo,
            upper: lo + 1.0,
        }];
        // Not through new(): the problem itself has no certificate without the pair.
        let mut q = p.clone();
        q.var_lower[0] = -1e3;
        q.var_upper[0] = 1e3;
        let mut d = DualActiveSet::new(&q).unwrap();
        d.set_var_bounds(0, f64::NEG_INFINITY, f64::INFINITY);
        d.set_difference_boxes(&pair).unwrap();
        let far: Vec<f64> = (0..p.n).map(|j| 3.0 * (j as f64 % 3.0 - 1.0)).collect();
        let early = d.solve(&far, f64::NEG_INFINITY, 0.0);
        let tol = 1e-6 * (1.0 + c.bound.abs());
        assert_eq!(early.status, DualStatus::Solved, "seed {seed}");
        assert!(
            early.bound <= c.bound + tol,
            "seed {seed}: {} > {}",
            early.bound,
            c.bound
        );
        let exact = d.solve(d.x().to_vec().as_slice(), f64::INFINITY, 0.0);
        assert_eq!(exact.status, DualStatus::Solved, "seed {seed}");
        assert!(
            (exact.bound - c.bound).abs() < tol,
            "seed {seed}: {} vs {}",
            exact.bound,
            c.bound
        );
        checked += 1;
    }
    assert!(checked > 100, "{checked}");
}

/// The slack against its definition: `−slack` must be at most the minimum of
/// `½zᵀPz − (Ed)ᵀz` over the shifted boxes (solved by clarabel), and equal to it when `P` has
/// no coupling between the free and the boxed coordinates (the dropped Schur term is then
/// zero on a separable, linear boxed part). Random `x`, `x̄`, with a difference pair.
#[test]
fn slack_matches_its_definition() {
    let mut checked = [0, 0];
    for separable in [false, true] {
        for seed in 0..300u64 {
            let mut p = random_qp(seed, false);
            let nf = p.n / 2;
            // Curvature on x0 + x1 (the pair's centre), the free half 2..nf, and (unless
            // separable) the rest of the random P.
            let mut entries = SUM_SQUARED_01.to_vec();
            entries.extend(p_entries(&p, |i, j, v| {
                let keep = i > 1 && j > 1 && (!separable || (i < nf && j < nf));
                keep.then_some(v + if i == j && i < nf { 0.5 } else { 0.0 })
            }));
            for j in 2..nf.max(2) {
                if !entries.iter().any(|&(a, b, _)| a == j && b == j) {
                    entries.push((j, j, 0.5));
                }
            }
            set_p(&mut p, &entries);
            for j in 2..nf {
                p.var_lower[j] = f64::NEG_INFINITY;
                p.var_upper[j] = f64::INFINITY;
            }
            let (lo, hi) = (-0.3, 0.7);
            let Ok(mut d) = DualActiveSet::new(&p) else {
                continue;
            };
            let pair = [DifferenceBox {
                i: 0,
                j: 1,
                lower: lo,
                upper: hi,
            }];
            if d.set_difference_boxes(&pair).is_err() {
                continue;
            }
            let mut rng = Rng(seed + 17);
            let n = p.n;
            for j in 0..n {
                d.x[j] = rng.range(-1.0, 1.0);
                d.xbar[j] = d.x[j] + rng.range(-30.0, 30.0);
            }
            for j in nf.max(2)..n {
                d.x[j] = rng.range(p.var_lower[j], p.var_upper[j]);
            }
            let w01 = rng.range(lo, hi);
            d.x[0] = d.x[1] + w01;
            let slack = d.bound_slack();
            // min ½zᵀPz − (Ed)ᵀz, z = x' − x over the boxes of x' and lo ≤ x'0 − x'1 ≤ hi.
            let mut zq = p.clone();
            zq.q = (0..n).map(|j| -d.eps[j] * (d.x[j] - d.xbar[j])).collect();
            zq.r = 0.0;
            zq.a = SparseMatrix::from_triplets(1, n, &[0, 0], &[0, 1], &[1.0, -1.0]).unwrap();
            zq.lower = vec![lo - w01];
            zq.upper = vec![hi - w01];
            for j in 0..n {
                // The pair's own boxes are not used by the bound: only its difference box.
                let (l, u) = if j < 2 {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (p.var_lower[j], p.var_upper[j])
                };
                zq.var_lower[j] = l - d.x[j];
                zq.var_upper[j] = u - d.x[j];
            }
            let mut qp = QpWorkspace::new(&zq, &vec![false; n]).unwrap();
            if qp.solve().status != QpStatus::Solved {
                continue;
            }
            let v = zq.objective(qp.x());
            let tol = 1e-7 * (1.0 + slack.abs());
            assert!(
                v >= -slack - tol,
                "seed {seed}: min {v} < −slack {}",
                -slack
            );
            if separable {
                assert!(
                    (v + slack).abs() <= 1e-5 * (1.0 + slack.abs()),
                    "seed {seed}: min {v}, −slack {}",
                    -slack
                );
            }
            checked[usize::from(separable)] += 1;
        }
    }
    assert!(checked[0] > 200 && checked[1] > 200, "{checked:?}");
}
