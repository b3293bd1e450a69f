//! Unit tests of the search (toy problems, tree reuse, threads, updates).

use std::time::Duration;

use super::nodes::{Node, NO_SEED};
use super::take::Take;
use super::*;
use crate::{ProblemError, Status, UpdateError, NODE_STACK_CAPACITY};

const INF: f64 = f64::INFINITY;

/// min Σ (x_i − t_i)² over binaries x_0..x_{nb−1} plus one continuous y with (y − 1)²,
/// s.t. Σ x ≤ k and x_0 + y ≤ 1.5 (row 1) and the equality x_1 − x_2 = 0 (row 2, if nb ≥ 3).
fn toy(targets: &[f64], k: f64) -> Problem {
    let nb = targets.len();
    let n = nb + 1;
    let y = nb;
    let diag: Vec<usize> = (0..n).collect();
    let p = SparseMatrix::upper_triangular_from_triplets(n, &diag, &diag, &vec![2.0; n]).unwrap();
    let mut q: Vec<f64> = targets.iter().map(|t| -2.0 * t).collect();
    q.push(-2.0);
    let r = targets.iter().map(|t| t * t).sum::<f64>() + 1.0;
    let (mut ri, mut ci, mut vi) = (vec![], vec![], vec![]);
    for j in 0..nb {
        ri.push(0);
        ci.push(j);
        vi.push(1.0);
    }
    ri.extend([1, 1]);
    ci.extend([0, y]);
    vi.extend([1.0, 1.0]);
    let mut lower = vec![-INF, -INF];
    let mut upper = vec![k, 1.5];
    if nb >= 3 {
        ri.extend([2, 2]);
        ci.extend([1, 2]);
        vi.extend([1.0, -1.0]);
        lower.push(0.0);
        upper.push(0.0);
    }
    let m = lower.len();
    let mut var_lower = vec![0.0; n];
    let mut var_upper = vec![1.0; n];
    var_lower[y] = -10.0;
    var_upper[y] = 10.0;
    Problem {
        n,
        p,
        q,
        r,
        a: SparseMatrix::from_triplets(m, n, &ri, &ci, &vi).unwrap(),
        lower,
        upper,
        var_lower,
        var_upper,
        binary: (0..nb).collect(),
    }
}

/// Shift of the 5-binary toy: binary 0 leaves, binaries 1.. move down, `y` stays.
fn toy_shift(p: &Problem) -> Shift {
    let nb = p.binary.len();
    let mut var: Vec<usize> = (0..p.n).map(|j| j.wrapping_sub(1)).collect();
    var[0] = Shift::NONE;
    var[nb] = nb;
    // Row 0 (the sum of the binaries) stays; rows 1 and 2 involve the leaving binary.
    let mut row = vec![Shift::NONE; p.m()];
    row[0] = 0;
    Shift {
        var,
        row,
        dropped: 1,
    }
}

#[test]
fn shifts_are_checked() {
    let p = toy(&[0.9, 0.2, 0.7, 0.4, 0.6], 3.0);
    let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
    // Nothing solved yet: no tree to carry.
    assert!(!bnb.shift_tree());
    let good = toy_shift(&p);
    // Each broken map, with the length field it is refused for (None: `Shift`).
    type Breaking = fn(&mut Shift);
    let broken: [(Breaking, Option<&str>); 8] = [
        (
            |t| {
                t.var.pop();
            },
            Some("shift.var"),
        ),
        (|t| t.row.push(0), Some("shift.row")),
        (|t| t.row[1] = 0, None),
        (|t| t.row[1] = 7, None),
        (|t| t.var[0] = 0, None),
        (|t| t.var.swap(4, 5), None),
        (|t| t.dropped = 2, None),
        (|t| t.var[1] = 99, None),
    ];
    for (k, (breaking, length_field)) in broken.into_iter().enumerate() {
        let mut bad = good.clone();
        breaking(&mut bad);
        let refused = bnb.set_shift(bad);
        let ok = match (length_field, &refused) {
            (Some(f), Err(UpdateError::LengthMismatch { field, .. })) => f == *field,
            (None, Err(UpdateError::Shift(_))) => true,
            _ => false,
        };
        assert!(ok, "case {k}: {refused:?}");
    }
    bnb.set_shift(good).unwrap();
    // A solve that found nothing (infeasible) leaves no tree either.
    let mut infeasible = toy(&[0.9, 0.2, 0.7, 0.4, 0.6], 3.0);
    infeasible.lower[0] = 6.0;
    infeasible.upper[0] = 6.0;
    let mut b = BranchAndBound::new(&infeasible, Settings::default()).unwrap();
    b.set_shift(toy_shift(&infeasible)).unwrap();
    assert_eq!(b.solve(&[], None).status, Status::Infeasible);
    assert!(!b.shift_tree());
}

/// Every assignment of the `nb` binaries lies in exactly one region of `r`.
fn assert_partition(r: &Regions, nb: usize, what: &str) {
    for point in 0..1u32 << nb {
        let inside = (0..r.len())
            .filter(|&i| {
                let g = r.get(i);
                (0..nb).all(|k| !g.branched.get(k) || g.value.get(k) == (point >> k & 1 == 1))
            })
            .count();
        assert_eq!(inside, 1, "{what}: point {point:b} in {inside} regions");
    }
}

/// Starting from the carried regions solves the *new* data exactly, whatever it is: the
/// regions partition the binaries (here the costs, a row bound and a binary's bounds change
/// between the problems), also when the search that recorded them stopped early (a node limit,
/// a time limit during the candidates).
#[test]
fn a_carried_tree_solves_the_next_problem_exactly() {
    // A preview sliding along a sequence of targets, as the controller's does.
    let targets = [0.9, 0.2, 0.7, 0.4, 0.6, 0.3, 0.8, 0.45, 0.55, 0.1];
    let problems: Vec<&[f64]> = (0..5).map(|t| &targets[t..t + 5]).collect();
    let (mut reused, mut prunes) = (0, 0);
    for k in [1.5, 2.5, 3.0] {
        for (node_solver, threads) in [
            (NodeSolver::DualActiveSet, 1),
            (NodeSolver::Clarabel, 1),
            (NodeSolver::DualActiveSet, 2),
        ] {
            // How the first solve ends: node limits (open nodes are regions too), a time limit
            // that expires before the first candidate, or a full search.
            for first in [Some(1), Some(3), None, Some(100)] {
                let settings = Settings::default()
                    .node_solver(node_solver)
                    .threads(threads);
                let p0 = toy(problems[0], k);
                let first_settings = match first {
                    Some(limit) => settings.max_nodes(limit),
                    None => settings.time_limit(Some(Duration::ZERO)),
                };
                let mut bnb = BranchAndBound::new(&p0, first_settings).unwrap();
                bnb.set_shift(toy_shift(&p0)).unwrap();
                let zeros = vec![0.0; p0.n];
                let r0 = bnb.solve(&[&zeros], None);
                assert_partition(&bnb.tree().regions, 5, "first problem");
                bnb.set_settings(settings).unwrap();
                if !r0.status.has_solution() {
                    // Nothing to carry over without an incumbent.
                    assert!(!bnb.shift_tree());
                    continue;
                }
                for (step, t) in problems[1..].iter().enumerate() {
                    let mut p = toy(t, k);
                    // The row bound moves; on one problem binary 3 is fixed to 1 by its
                    // bounds (which some carried regions contradict).
                    p.upper[0] = k + 0.5 * (step % 2) as f64;
                    if step == 2 {
                        p.var_lower[3] = 1.0;
                    }
                    bnb.update_q(&p.q).unwrap();
                    bnb.update_r(p.r).unwrap();
                    bnb.update_row_bounds(&p.lower, &p.upper).unwrap();
                    bnb.update_var_bounds(&p.var_lower, &p.var_upper).unwrap();
                    assert!(bnb.shift_tree());
                    assert_partition(&bnb.core.prev_regions, 5, "shifted");
                    let r = bnb.solve(&[], None);
                    assert_partition(&bnb.tree().regions, 5, "reused problem");
                    reused += r.reused_leaves;
                    prunes += r.reuse_prunes;
                    let fresh = BranchAndBound::new(&p, settings).unwrap().solve(&[], None);
                    assert_eq!(r.status, Status::Optimal, "{node_solver:?} {threads} {r:?}");
                    assert!(
                        (r.objective - fresh.objective).abs() < 1e-6,
                        "{node_solver:?} {threads} k {k}: {} vs {}",
                        r.objective,
                        fresh.objective
                    );
                    assert!(r.bound <= fresh.objective + 1e-6);
                }
            }
        }
    }
    // (The toy's cost is curved in the binaries, which the Lagrangian bound's box step
    // ignores: its carried bounds close nothing here. `tests/tests/node_solvers.rs` checks
    // that they do on the walking MIQP, whose binaries are linear.)
    assert!(reused > 0, "{reused} regions reused, {prunes} closed");
}

/// Which open node `Core::take` hands a worker: its own dive's (the children of the node it
/// solved last, wherever they are in the stack), else the lowest bound while another dive
/// fits, else the top; the node's copy goes with it and the others keep their order.
#[test]
fn a_worker_takes_its_own_child_else_the_lowest_open_node_with_its_copy() {
    let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
    let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
    let n = bnb.n();
    let nb = bnb.core.binaries.len();
    let BranchAndBound {
        core,
        workers,
        shared,
        ..
    } = &mut bnb;
    let t = shared.tree.get_mut().unwrap();
    let w = &mut workers[0];
    let fill = |t: &mut Tree, bounds: &[f64]| {
        t.stack.clear();
        t.search = Search::new(false);
        t.search.incumbent = 100.0;
        // Not the first node (the root).
        t.search.report.nodes = 1;
        for (i, &b) in bounds.iter().enumerate() {
            let node = Node {
                fixed: Bits::ZERO,
                value: Bits::ZERO,
                branched: Bits::ZERO,
                bound: b,
                parent: 100 + i as u32,
                region: NO_REGION,
                seed: NO_SEED,
            };
            assert!(t.push(node));
            t.x_pool[i * n..(i + 1) * n].fill(i as f64);
            t.ws_pool[i * n] = i;
            t.side_pool[i * n] = i as i8;
            t.mu_pool[i * n] = -(i as f64);
            t.ws_len[i] = i % n + 1;
        }
    };
    let parents = |t: &Tree| t.stack.iter().map(|nd| nd.parent).collect::<Vec<_>>();
    let taken = |t: &mut Tree, w: &mut Worker| match core.take(t, w, None) {
        Take::Task(task) => task.node.parent,
        Take::Wait => 0,
        Take::Done => 1,
    };
    // A dive has ended (no open node is a child of the worker's last solve): the lowest
    // bound (the later of the two 1.0) is taken with its copy; the others keep their order.
    fill(t, &[2.0, 1.0, 3.0, 1.0, 5.0, 4.0]);
    w.seq = 7;
    assert_eq!(taken(t, w), 103);
    assert_eq!(parents(t), [100, 101, 102, 104, 105]);
    assert!(w.x.iter().all(|&v| v == 3.0));
    assert_eq!((w.ws_len, w.ws[0], w.side[0], w.mu[0]), (4, 3, 3, -3.0));
    for (pos, from) in [(3, 4), (4, 5)] {
        assert!(t.x_pool[pos * n..(pos + 1) * n]
            .iter()
            .all(|&v| v == from as f64));
        assert_eq!(t.ws_pool[pos * n], from);
        assert_eq!(t.side_pool[pos * n], from as i8);
        assert_eq!(t.mu_pool[pos * n], -(from as f64));
        assert_eq!(t.ws_len[pos], from % n + 1);
    }
    // Diving: the top is a child of the node solved last.
    fill(t, &[2.0, 1.0, 3.0]);
    w.seq = 102;
    assert_eq!(taken(t, w), 102);
    // Its own child below another worker's: still its own.
    fill(t, &[2.0, 1.0, 3.0]);
    w.seq = 100;
    assert_eq!(taken(t, w), 100);
    assert_eq!(parents(t), [101, 102]);
    // Without an incumbent: the top.
    fill(t, &[2.0, 1.0, 3.0]);
    t.search.incumbent = f64::INFINITY;
    w.seq = 7;
    assert_eq!(taken(t, w), 102);
    // No room for another dive: depth-first; with another worker busy, wait.
    let full: Vec<f64> = (0..NODE_STACK_CAPACITY - nb - 1)
        .map(|i| 10.0 - i as f64 * 1e-3)
        .collect();
    fill(t, &full);
    t.stack[0].bound = 0.0;
    assert_eq!(taken(t, w), 100 + full.len() as u32 - 1);
    assert_eq!(t.stack[0].bound, 0.0);
    fill(t, &full);
    t.search.busy = 1;
    assert_eq!(taken(t, w), 0, "waits");
    fill(t, &full[1..]);
    t.stack[0].bound = 0.0;
    assert_eq!(taken(t, w), 100);
    // One more dive fits, but not one per worker: wait for the busy one.
    fill(t, &full[1..]);
    t.search.busy = 1;
    assert_eq!(taken(t, w), 0, "waits");
    // A bound at the incumbent is closed, not handed out; an empty stack with nobody busy
    // ends the search.
    fill(t, &[100.0]);
    assert_eq!(taken(t, w), 1);
    assert_eq!(t.regions.len(), 1);
}

#[test]
fn toy_problem_is_solved_to_optimality() {
    // Targets favour x = (1, 1, 1, 0) but Σ x ≤ 2 and x1 = x2: best is x0 = 0, x1 = x2 = 1
    // (cost 0.81 + 0.04 + 0.01 + 0.01 = 0.87, y = 1) vs x0 = 1, x1 = x2 = 0 (0.01 + 0.64 + 0.81
    // + 0.01 + 0.25 for y = 0.5).
    let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
    for propagation in [true, false] {
        let mut bnb =
            BranchAndBound::new(&p, Settings::default().propagation(propagation)).unwrap();
        let rep = bnb.solve(&[], None);
        assert_eq!(rep.status, Status::Optimal);
        assert_eq!(&bnb.solution()[..4], &[0.0, 1.0, 1.0, 0.0]);
        assert!((rep.objective - 0.87).abs() < 1e-6, "{rep:?}");
        assert!(rep.gap <= 1e-4 && rep.bound <= rep.objective);
        assert!(p.max_violation(bnb.solution()) < 1e-6);
    }
}

/// `min (x − 0.7)² + 0.1 g` s.t. `x ≤ g`, `d + g ≤ 1.5`: the optimum is g = 1, x = 0.7
/// (0.1). Where g = 0 the binary d, which costs nothing, may take either value, and is fixed
/// there; not once `q` gives it a cost (`update_q`). The optimum is the same either way and
/// without propagation.
#[test]
fn binaries_without_cost_are_fixed_where_either_value_does() {
    let a = SparseMatrix::from_triplets(2, 3, &[0, 0, 1, 1], &[0, 1, 2, 1], &[1.0, -1.0, 1.0, 1.0])
        .unwrap();
    let p = Problem {
        n: 3,
        p: SparseMatrix::upper_triangular_from_triplets(3, &[0], &[0], &[2.0]).unwrap(),
        q: vec![-1.4, 0.1, 0.0],
        r: 0.49,
        a,
        lower: vec![-INF, -INF],
        upper: vec![0.0, 1.5],
        var_lower: vec![-INF, 0.0, 0.0],
        var_upper: vec![INF, 1.0, 1.0],
        binary: vec![1, 2],
    };
    for propagation in [true, false] {
        let mut bnb =
            BranchAndBound::new(&p, Settings::default().propagation(propagation)).unwrap();
        let rep = bnb.solve(&[], None);
        assert_eq!(rep.status, Status::Optimal, "{rep:?}");
        assert!((rep.objective - 0.1).abs() < 1e-6, "{rep:?}");
        assert_eq!(&bnb.solution()[1..], &[1.0, 0.0]);
        assert_eq!(rep.indifferent_fixings > 0, propagation, "{rep:?}");
        bnb.update_q(&[-1.4, 0.1, 0.05]).unwrap();
        let rep = bnb.solve(&[], None);
        assert!((rep.objective - 0.1).abs() < 1e-6, "{rep:?}");
        assert_eq!(rep.indifferent_fixings, 0, "{rep:?}");
    }
}

/// Random small MIQPs in which cost-free binaries `d` appear only in random logic rows with
/// the costed binaries `g` (which also switch continuous bounds): the optimum is the same
/// with and without propagation (which the indifferent fixing is part of), and the fixing
/// does happen on some of them.
#[test]
fn indifferent_fixing_keeps_the_optimum_of_random_problems() {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (nc, ng, nd) = (3, 3, 4);
    let n = nc + ng + nd;
    let mut fixings = 0;
    for _ in 0..60 {
        let (mut ri, mut ci, mut vi, mut lower, mut upper) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut row = |entries: &[(usize, f64)], lo: f64, hi: f64| {
            let i = lower.len();
            for &(j, v) in entries {
                ri.push(i);
                ci.push(j);
                vi.push(v);
            }
            lower.push(lo);
            upper.push(hi);
        };
        // x_i ≤ 1 + 2 g_k: a costed binary opens a continuous bound.
        for i in 0..nc {
            let k = nc + (next() * ng as f64) as usize;
            row(&[(i, 1.0), (k, -2.0)], -INF, 1.0);
        }
        // Logic rows over two or three binaries with ±1 coefficients.
        for _ in 0..6 {
            let mut entries: Vec<(usize, f64)> = Vec::new();
            for _ in 0..2 + (next() * 2.0) as usize {
                let j = nc + (next() * (ng + nd) as f64) as usize;
                if entries.iter().all(|e| e.0 != j) {
                    entries.push((j, if next() < 0.5 { 1.0 } else { -1.0 }));
                }
            }
            let neg = entries.iter().filter(|e| e.1 < 0.0).count() as f64;
            row(&entries, -INF, 1.0 - neg + (next() * 2.0).floor());
        }
        let mut q = vec![0.0; n];
        for (i, qi) in q.iter_mut().enumerate().take(nc) {
            *qi = -2.0 * (1.0 + 2.0 * next()) * if i % 2 == 0 { 1.0 } else { -1.0 };
        }
        for qg in &mut q[nc..nc + ng] {
            *qg = 0.2 + 0.6 * next();
        }
        let mut var_lower = vec![-INF; n];
        let mut var_upper = vec![INF; n];
        for j in nc..n {
            (var_lower[j], var_upper[j]) = (0.0, 1.0);
        }
        let p = Problem {
            n,
            p: SparseMatrix::upper_triangular_from_triplets(n, &[0, 1, 2], &[0, 1, 2], &[2.0; 3])
                .unwrap(),
            q,
            r: 0.0,
            a: SparseMatrix::from_triplets(lower.len(), n, &ri, &ci, &vi).unwrap(),
            lower,
            upper,
            var_lower,
            var_upper,
            binary: (nc..n).collect(),
        };
        let solve = |propagation: bool| {
            let mut bnb =
                BranchAndBound::new(&p, Settings::default().propagation(propagation)).unwrap();
            let rep = bnb.solve(&[], None);
            (rep, bnb.solution().to_vec())
        };
        let (with, x) = solve(true);
        let (without, _) = solve(false);
        assert_eq!(with.status, without.status, "{with:?} {without:?}");
        if with.status == Status::Optimal {
            let tol = 1e-6 + 1e-4 * without.objective.abs();
            assert!(
                (with.objective - without.objective).abs() <= 2.0 * tol,
                "{with:?} {without:?}"
            );
            assert!(p.max_violation(&x) < 1e-6);
        }
        fixings += with.indifferent_fixings;
    }
    assert!(fixings > 0, "no instance fixed an indifferent binary");
}

/// Binaries named by `set_branch_last` are branched on only once the others are integral:
/// the binaries fixed in every closed region (the root's branching binary among them)
/// include `x_0` by default and not once it is named; the optimum does not change. A variable that is not a binary is refused.
#[test]
fn branch_last_binaries_are_branched_on_after_the_others() {
    let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
    let root_branches = |last: &[usize]| {
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        bnb.set_branch_last(last).unwrap();
        let rep = bnb.solve(&[], None);
        assert_eq!(rep.status, Status::Optimal);
        assert!((rep.objective - 0.87).abs() < 1e-6, "{rep:?}");
        let regions = &bnb.tree().regions;
        assert!(regions.len() > 1, "the root is branched on");
        (0..4)
            .filter(|&k| (0..regions.len()).all(|i| regions.get(i).branched.get(k)))
            .collect::<Vec<_>>()
    };
    assert!(root_branches(&[]).contains(&0));
    let later = root_branches(&[0]);
    assert!(!later.is_empty() && !later.contains(&0), "{later:?}");
    let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
    assert_eq!(
        bnb.set_branch_last(&[4]),
        Err(UpdateError::BranchLastNotBinary(4))
    );
}

/// `min (y − 2.5)² + 0.3 Σ x_j` s.t. `y ≤ Σ x_j`, 8 binaries: two steps (0.85) beat three
/// (0.9). The cost is a square free of binaries plus a linear binary cost, so `c₀ = 0`.
fn steps_problem() -> Problem {
    let nb = 8;
    let n = nb + 1;
    let (mut ri, mut ci, mut vi) = (vec![0], vec![nb], vec![1.0]);
    for j in 0..nb {
        ri.push(0);
        ci.push(j);
        vi.push(-1.0);
    }
    let mut q = vec![0.3; n];
    q[nb] = -5.0;
    let mut var_lower = vec![0.0; n];
    let mut var_upper = vec![1.0; n];
    var_lower[nb] = -10.0;
    var_upper[nb] = 10.0;
    Problem {
        n,
        p: SparseMatrix::upper_triangular_from_triplets(n, &[nb], &[nb], &[2.0]).unwrap(),
        q,
        r: 6.25,
        a: SparseMatrix::from_triplets(1, n, &ri, &ci, &vi).unwrap(),
        lower: vec![-INF],
        upper: vec![0.0],
        var_lower,
        var_upper,
        binary: (0..nb).collect(),
    }
}

#[test]
fn objective_floor_prunes_without_changing_the_optimum() {
    let p = steps_problem();
    let mut plain = BranchAndBound::new(&p, Settings::default()).unwrap();
    let without = plain.solve(&[], None);
    let mut floored = BranchAndBound::new(&p, Settings::default()).unwrap();
    floored.update_objective_floor(0.0).unwrap();
    let with = floored.solve(&[], None);
    for rep in [&without, &with] {
        assert_eq!(rep.status, Status::Optimal, "{rep:?}");
        assert!((rep.objective - 0.85).abs() < 1e-6, "{rep:?}");
        assert!(rep.bound <= rep.objective);
    }
    assert_eq!(without.floor_prunes, 0);
    assert!(with.floor_prunes > 0, "{with:?}");
    assert!(
        with.qp_solves < without.qp_solves,
        "{with:?} vs {without:?}"
    );
    assert_eq!(floored.solution().iter().take(8).sum::<f64>(), 2.0);
    // Switched off again: no node is pruned by it.
    floored.update_objective_floor(f64::NEG_INFINITY).unwrap();
    assert_eq!(floored.solve(&[], None).floor_prunes, 0);
}

#[test]
fn objective_floor_needs_binaries_without_curvature() {
    let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
    let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
    assert_eq!(
        bnb.update_objective_floor(0.0),
        Err(UpdateError::FloorWithCurvedBinaries)
    );
    assert!(bnb.update_objective_floor(f64::NAN).is_err());
    assert!(bnb.update_objective_floor(f64::NEG_INFINITY).is_ok());
}

#[test]
fn candidates_give_an_incumbent_before_the_first_node() {
    let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
    let mut bnb = BranchAndBound::new(&p, Settings::default().max_nodes(0)).unwrap();
    let cand = [1.0, 0.0, 0.0, 0.0, 0.3];
    let rep = bnb.solve(&[&cand], None);
    assert_eq!(rep.status, Status::Feasible);
    assert_eq!(
        (rep.nodes, rep.qp_solves, rep.candidates_accepted),
        (0, 1, 1)
    );
    assert!((rep.objective - 1.72).abs() < 1e-6, "{rep:?}");
    assert_eq!(&bnb.solution()[..4], &[1.0, 0.0, 0.0, 0.0]);
    // A candidate that breaks a pure-binary row is rejected by propagation without a QP;
    // a candidate of the wrong length and a duplicate are ignored.
    let bad = [1.0, 1.0, 1.0, 0.0, 0.0];
    let rep = bnb.solve(&[&bad, &cand[..3], &cand, &cand], None);
    assert_eq!((rep.qp_solves, rep.candidates_accepted), (1, 1));
    let rep = bnb.solve(&[&bad], None);
    assert_eq!((rep.status, rep.qp_solves), (Status::NodeLimit, 0));
    assert!(bnb.solution().iter().all(|v| v.is_nan()));
    // With the optimum as candidate the search still certifies it; every node is counted.
    bnb.set_settings(Settings::default()).unwrap();
    let best = [0.0, 1.0, 1.0, 0.0, 1.0];
    let rep = bnb.solve(&[&best], None);
    assert_eq!(rep.status, Status::Optimal);
    assert_eq!(rep.candidates_accepted, 1);
    assert_eq!(rep.qp_solves, rep.nodes - rep.propagated_prunes + 1);
    let cold = bnb.solve(&[], None);
    assert!(rep.nodes <= cold.nodes, "warm {rep:?} cold {cold:?}");
}

#[test]
fn node_limit_without_incumbent() {
    let p = toy(&[0.5, 0.5, 0.5, 0.5], 2.0);
    let mut bnb = BranchAndBound::new(&p, Settings::default().max_nodes(1)).unwrap();
    let rep = bnb.solve(&[], None);
    assert_eq!((rep.status, rep.nodes), (Status::NodeLimit, 1));
    assert!(rep.bound.is_finite() && rep.objective == INF && rep.gap == INF);
}

#[test]
fn infeasible_is_proven_by_propagation_or_qp() {
    // Σ x ≤ −1 with binaries: propagation proves it at the root.
    let p = toy(&[0.5, 0.5, 0.5], -1.0);
    let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
    let rep = bnb.solve(&[], None);
    assert_eq!(
        (rep.status, rep.qp_solves, rep.propagated_prunes),
        (Status::Infeasible, 0, 1)
    );
    assert_eq!(rep.bound, INF);
    // Without propagation a QP proves it: clarabel's; the dense solver's report is not
    // taken as a proof, so clarabel confirms it.
    let clarabel = Settings::default()
        .propagation(false)
        .node_solver(NodeSolver::Clarabel);
    let mut bnb = BranchAndBound::new(&p, clarabel).unwrap();
    let rep = bnb.solve(&[], None);
    assert_eq!((rep.status, rep.qp_solves), (Status::Infeasible, 1));
    let mut bnb = BranchAndBound::new(&p, Settings::default().propagation(false)).unwrap();
    let rep = bnb.solve(&[], None);
    assert_eq!(
        (
            rep.status,
            rep.qp_solves,
            rep.clarabel_solves,
            rep.dual_infeasible
        ),
        (Status::Infeasible, 2, 1, 1)
    );
    // A binary whose bounds leave no value (0.3 ≤ x ≤ 0.7).
    let mut p = toy(&[0.5, 0.5, 0.5], 2.0);
    p.var_lower[0] = 0.3;
    p.var_upper[0] = 0.7;
    let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
    assert_eq!(bnb.solve(&[], None).status, Status::Infeasible);
}

/// 40 binaries with cost Σ (x_i − ½)²: every assignment ties, the relaxation bound grows by ¼
/// per level, so the tree cannot be pruned before its 2⁴⁰ leaves.
fn endless() -> Problem {
    endless_n(40)
}

/// min Σ (x_j − ½)² over `n` binaries: every relaxation is fractional, the tree is complete.
pub(super) fn endless_n(n: usize) -> Problem {
    let diag: Vec<usize> = (0..n).collect();
    Problem {
        n,
        p: SparseMatrix::upper_triangular_from_triplets(n, &diag, &diag, &vec![2.0; n]).unwrap(),
        q: vec![-1.0; n],
        r: 0.25 * n as f64,
        a: SparseMatrix::zeros(0, n),
        lower: vec![],
        upper: vec![],
        var_lower: vec![0.0; n],
        var_upper: vec![1.0; n],
        binary: (0..n).collect(),
    }
}

#[test]
fn deadline_returns_feasible_or_time_limit() {
    let p = endless();
    for threads in [1, 2] {
        let settings = Settings::default().threads(threads);
        let mut bnb = BranchAndBound::new(&p, settings).unwrap();
        // Already expired: nothing is solved.
        let rep = bnb.solve(&[], Some(Instant::now()));
        assert_eq!(
            (rep.status, rep.nodes, rep.qp_solves),
            (Status::TimeLimit, 0, 0)
        );
        // Expiring during the search with a candidate incumbent.
        let cand = vec![1.0; 40];
        let budget = Duration::from_millis(30);
        let rep = bnb.solve(&[&cand], Some(Instant::now() + budget));
        assert_eq!(rep.status, Status::Feasible, "{threads}: {rep:?}");
        assert!((rep.objective - 10.0).abs() < 1e-6);
        assert!(rep.gap > 0.0 && rep.bound < rep.objective);
        assert!(
            rep.solve_time < budget + Duration::from_millis(50),
            "{rep:?}"
        );
        // (A helper may get no node here: the 40-binary dives soon fill the stack beyond
        // room for a second one, and then the calling thread searches alone.)
        assert!(rep.helper_nodes < rep.nodes && (threads > 1 || rep.helper_nodes == 0));
        // The same through Settings::time_limit, without a candidate: the first dive finds
        // one.
        bnb.set_settings(settings.time_limit(Some(budget))).unwrap();
        let rep = bnb.solve(&[], None);
        assert_eq!(rep.status, Status::Feasible, "{threads}: {rep:?}");
        assert!(rep.nodes > 1 && rep.solve_time < budget + Duration::from_millis(50));
    }
}

/// A cancel token stops a solve without a deadline from another thread, on every thread of the
/// search and in either node solver; once cancelled, every later solve stops at once.
#[test]
fn a_cancelled_token_stops_every_solve() {
    let p = endless();
    for node_solver in [NodeSolver::DualActiveSet, NodeSolver::Clarabel] {
        for threads in [1, 2] {
            let settings = Settings::default()
                .threads(threads)
                .node_solver(node_solver);
            let mut bnb = BranchAndBound::new(&p, settings).unwrap();
            let token = CancelToken::new();
            bnb.set_cancel_token(token.clone());
            assert!(!bnb.cancel_token().is_cancelled());
            let canceller = std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(30));
                token.cancel();
            });
            let rep = bnb.solve(&[], None);
            canceller.join().unwrap();
            let ctx = format!("{node_solver:?}, {threads} threads: {rep:?}");
            assert!(bnb.cancel_token().is_cancelled(), "{ctx}");
            assert!(
                matches!(rep.status, Status::Feasible | Status::TimeLimit),
                "{ctx}"
            );
            assert!(rep.solve_time < Duration::from_secs(5), "{ctx}");
            let rep = bnb.solve(&[], None);
            assert_eq!(
                (rep.status, rep.nodes, rep.qp_solves),
                (Status::TimeLimit, 0, 0),
                "{ctx}"
            );
        }
    }
}

/// A panic while a helper evaluates a node ends the search and reaches the caller (it used
/// to leave the calling thread waiting for the helper forever).
#[test]
fn a_panic_on_a_helper_reaches_the_caller() {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        // 20 binaries: the stack keeps room for a second dive, so the helper gets nodes
        // (with 40 it may not, see the deadline test); a solve whose nodes all went to the
        // calling thread is tried again.
        let mut bnb = BranchAndBound::new(&endless_n(20), Settings::default().threads(2)).unwrap();
        bnb.core.panic_in_helper.store(true, Ordering::Relaxed);
        for _ in 0..20 {
            let deadline = Instant::now() + Duration::from_millis(200);
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                bnb.solve(&[], Some(deadline))
            }));
            let armed = bnb.core.panic_in_helper.load(Ordering::Relaxed);
            if !armed {
                let _ = tx.send((r.is_err(), armed));
                return;
            }
        }
        let _ = tx.send((false, true));
    });
    let (panicked, still_armed) = rx
        .recv_timeout(Duration::from_secs(20))
        .expect("the solve hung after a helper panicked");
    assert!(!still_armed, "no helper evaluated a node");
    assert!(panicked, "the helper's panic was not raised");
}

#[test]
fn pure_qp_and_problem_without_rows() {
    // min (x − 1)² + (y + 2)², no rows, no bounds, no binaries: one QP at the root.
    let diag = [0, 1];
    let p = Problem {
        n: 2,
        p: SparseMatrix::upper_triangular_from_triplets(2, &diag, &diag, &[2.0, 2.0]).unwrap(),
        q: vec![-2.0, 4.0],
        r: 5.0,
        a: SparseMatrix::zeros(0, 2),
        lower: vec![],
        upper: vec![],
        var_lower: vec![-INF; 2],
        var_upper: vec![INF; 2],
        binary: vec![],
    };
    let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
    assert_eq!(bnb.clarabel_rows(), 0);
    let rep = bnb.solve(&[], None);
    assert_eq!(
        (rep.status, rep.nodes, rep.qp_solves),
        (Status::Optimal, 1, 1)
    );
    assert!(rep.objective.abs() < 1e-7, "{rep:?}");
    // What the solve certifies is the objective (here the squared distance to the minimiser
    // (1, −2)), not the point: the dense solver stops its proximal iterations once the bound
    // is within its slack, 1.1e-5 from the minimiser after one proximal step with the
    // jerk-sized weight 1e-5 on these free variables (`relax/dual`, `EPS_FREE`: the step stops
    // `ε/(2 + ε)` of the way short).
    let x = bnb.solution();
    let dist2 = (x[0] - 1.0).powi(2) + (x[1] + 2.0).powi(2);
    assert!((dist2 - rep.objective).abs() < 1e-12, "{x:?} {rep:?}");
    assert!(dist2.sqrt() < 2e-5, "{x:?}");
    assert!(rep.bound <= rep.objective, "{rep:?}");
    // Too many binaries is a set-up error.
    let n = MAX_BINARIES + 1;
    let big = Problem {
        n,
        p: SparseMatrix::zeros(n, n),
        q: vec![0.0; n],
        r: 0.0,
        a: SparseMatrix::zeros(0, n),
        lower: vec![],
        upper: vec![],
        var_lower: vec![0.0; n],
        var_upper: vec![1.0; n],
        binary: (0..n).collect(),
    };
    assert!(matches!(
        BranchAndBound::new(&big, Settings::default()),
        Err(SetupError::TooManyBinaries { .. })
    ));
    assert!(matches!(
        BranchAndBound::new(&p, Settings::default().rel_gap(-1.0)),
        Err(SetupError::InvalidSettings(_))
    ));
}

#[test]
fn failed_root_relaxation_is_an_error() {
    // min −y with y free: the relaxation is unbounded (clarabel: dual infeasible), which is
    // neither solved nor infeasible, so nothing can be proven.
    let p = Problem {
        n: 2,
        p: SparseMatrix::upper_triangular_from_triplets(2, &[0], &[0], &[1.0]).unwrap(),
        q: vec![0.0, -1.0],
        r: 0.0,
        a: SparseMatrix::from_triplets(1, 2, &[0, 0], &[0, 1], &[1.0, 0.0]).unwrap(),
        lower: vec![-INF],
        upper: vec![1.0],
        var_lower: vec![0.0, -INF],
        var_upper: vec![1.0, INF],
        binary: vec![0],
    };
    for ns in [NodeSolver::Clarabel, NodeSolver::DualActiveSet] {
        let mut bnb = BranchAndBound::new(&p, Settings::default().node_solver(ns)).unwrap();
        let cand = [1.0, 0.0];
        let rep = bnb.solve(&[&cand], None);
        assert_eq!(rep.status, Status::Error, "{rep:?}");
        // The dense solver gives up on both QPs (unbounded) and clarabel fails on them.
        assert_eq!(
            (rep.nodes, rep.clarabel_solves, rep.qp_failures),
            (1, 2, 2),
            "{ns:?}"
        );
        assert_eq!(rep.bound, f64::NEG_INFINITY);
        assert!(!rep.status.has_solution());
    }
}

#[test]
fn refused_updates_leave_the_solver_unchanged() {
    let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
    let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
    let (m, n) = (p.m(), p.n);
    assert!(matches!(
        bnb.update_q(&[0.0; 3]),
        Err(UpdateError::LengthMismatch {
            field: "q",
            expected: 5,
            found: 3
        })
    ));
    let mut q = p.q.clone();
    q[1] = f64::NAN;
    assert!(matches!(
        bnb.update_q(&q),
        Err(UpdateError::Invalid(ProblemError::NotFinite {
            field: "q",
            index: 1,
            ..
        }))
    ));
    assert!(bnb.update_r(INF).is_err());
    // Row 0 had an infinite lower bound; row 2 is an equality.
    let mut lo = p.lower.clone();
    let mut up = p.upper.clone();
    lo[0] = 0.0;
    assert_eq!(
        bnb.update_row_bounds(&lo, &up),
        Err(UpdateError::FinitenessChanged {
            field: "lower",
            index: 0,
            was_finite: false
        })
    );
    lo[0] = -INF;
    up[1] = INF;
    assert_eq!(
        bnb.update_row_bounds(&lo, &up),
        Err(UpdateError::FinitenessChanged {
            field: "upper",
            index: 1,
            was_finite: true
        })
    );
    up[1] = 1.5;
    up[2] = 1.0;
    assert!(matches!(
        bnb.update_row_bounds(&lo, &up),
        Err(UpdateError::EqualityBroken { row: 2, .. })
    ));
    up[2] = 0.0;
    up[0] = f64::NAN;
    assert!(matches!(
        bnb.update_row_bounds(&lo, &up),
        Err(UpdateError::Invalid(ProblemError::InvalidBound {
            field: "upper",
            index: 0,
            ..
        }))
    ));
    up[0] = 2.0;
    lo[1] = 1.0;
    assert!(matches!(
        bnb.update_row_bounds(&lo, &up),
        Err(UpdateError::FinitenessChanged {
            field: "lower",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        bnb.update_row_bounds(&lo[..m - 1], &up),
        Err(UpdateError::LengthMismatch { field: "lower", .. })
    ));
    let vl = p.var_lower.clone();
    let mut vu = p.var_upper.clone();
    vu[4] = INF;
    assert_eq!(
        bnb.update_var_bounds(&vl, &vu),
        Err(UpdateError::FinitenessChanged {
            field: "var_upper",
            index: 4,
            was_finite: true
        })
    );
    vu[4] = 10.0;
    vu[0] = 2.0;
    assert!(matches!(
        bnb.update_var_bounds(&vl, &vu),
        Err(UpdateError::Invalid(ProblemError::BinaryBounds {
            variable: 0,
            ..
        }))
    ));
    assert!(bnb.update_var_bounds(&vl[..n - 1], &vu).is_err());
    // A refused update leaves the solver as it was.
    let rep = bnb.solve(&[], None);
    assert_eq!(rep.status, Status::Optimal);
    assert!((rep.objective - 0.87).abs() < 1e-6);
}

/// Updates reach either node solver (clarabel's data is sent when it next solves).
#[test]
fn valid_updates_change_the_optimum() {
    for node_solver in [NodeSolver::DualActiveSet, NodeSolver::Clarabel] {
        valid_updates_change_the_optimum_with(Settings::default().node_solver(node_solver));
    }
}

fn valid_updates_change_the_optimum_with(settings: Settings) {
    let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
    let mut bnb = BranchAndBound::new(&p, settings).unwrap();
    let mut vl = p.var_lower.clone();
    let mut vu = p.var_upper.clone();
    vu[4] = 10.0;
    // Fix x0 = 1 through its bounds → x = (1, 0, 0, 0), y = 0.5, cost 1.72.
    vu[0] = 1.0;
    vl[0] = 1.0;
    bnb.update_var_bounds(&vl, &vu).unwrap();
    let rep = bnb.solve(&[], None);
    assert!((rep.objective - 1.72).abs() < 1e-6, "{rep:?}");
    vl[0] = 0.0;
    bnb.update_var_bounds(&vl, &vu).unwrap();
    // Σ x ≤ 3 and equality x1 − x2 = 0 kept: x = (1, 1, 1, 0), y = 0.5: 0.01+0.04+0.01+0.01+0.25.
    let lo = p.lower.clone();
    let mut up = p.upper.clone();
    up[0] = 3.0;
    bnb.update_row_bounds(&lo, &up).unwrap();
    let rep = bnb.solve(&[], None);
    assert!((rep.objective - 0.32).abs() < 1e-6, "{rep:?}");
    // New targets through q and r: all zeros preferred.
    let targets = [0.1, 0.2, 0.1, 0.1];
    let mut q: Vec<f64> = targets.iter().map(|t| -2.0 * t).collect();
    q.push(-2.0);
    bnb.update_q(&q).unwrap();
    bnb.update_r(targets.iter().map(|t| t * t).sum::<f64>() + 1.0)
        .unwrap();
    let rep = bnb.solve(&[], None);
    assert_eq!(&bnb.solution()[..4], &[0.0; 4]);
    assert!((rep.objective - 0.07).abs() < 1e-6, "{rep:?}");
}
