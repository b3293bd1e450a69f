//! The two node-QP solvers of the branch-and-bound against each other on real ticks: the MIQPs
//! of a closed-loop walk and of a push recovery (dumped by the controller while it runs them) are
//! solved with every node by clarabel and with the dense dual active-set solver (the default),
//! cold and with the tick's warm-start candidates. Both must certify every tick and agree on the
//! optimum within the gap. The ticks are also replayed in order by one dense solver, as the
//! controller solves them: each tick's search starts from the previous tick's tree (the files'
//! `tick_shift`), and must certify the same optimum; so must a replay by a parallel search on
//! two threads.

use std::path::{Path, PathBuf};

use miqp::instance;
use miqp::{BranchAndBound, NodeSolver, Settings, Status};
use sim_bridge::in_process::InProcess;
use sim_bridge::{run_scenario, Scenario};
use test_support::{scenario_file, scratch};

/// Runs `file` for `duration_s` in process with `--dump-miqp`; returns the dump directory.
fn dump(file: &str, duration_s: f64) -> PathBuf {
    let mut sc = Scenario::load(&scenario_file(file)).unwrap();
    sc.duration_s = duration_s;
    let base = scratch(file.trim_end_matches(".toml"));
    let dumps = base.join("dumps");
    let mut source = InProcess::new(&sc.robot, &sc.controller, Some(&dumps)).unwrap();
    let summary = run_scenario(&sc, &mut source, &base.join("run")).unwrap();
    assert!(!summary.fell, "{file} fell");
    dumps
}

/// Solves the tick in `f` cold and with its warm-start candidates, every node by clarabel and by
/// the dense solver: both must certify it, each one's bound must hold for the other's solution,
/// and the optima must agree within the gap. Returns clarabel's optimum and the node QPs the dense
/// solver answered.
fn cold_and_warm_agree(f: &Path, inst: &instance::Instance) -> (f64, u32) {
    let mut reference = f64::NAN;
    let mut dense_qps = 0;
    let candidates: Vec<&[f64]> = inst.warm_start.iter().map(Vec::as_slice).collect();
    for cands in [&[][..], &candidates[..]] {
        let mut out = Vec::new();
        let mut bounds = Vec::new();
        for ns in [NodeSolver::Clarabel, NodeSolver::DualActiveSet] {
            let settings = Settings::default().node_solver(ns);
            let mut bnb = BranchAndBound::new(&inst.problem, settings).unwrap();
            // The dense path runs as the controller does (objective floor, difference boxes);
            // the clarabel path without them is the independent reference.
            if ns == NodeSolver::DualActiveSet {
                inst.apply_hints(&mut bnb).unwrap();
            }
            let r = bnb.solve(cands, None);
            // The dense path certifies every tick. The clarabel path's node bounds carry
            // clarabel's own tolerances (its reduced ones when a QP ends AlmostSolved): on the
            // CoP-input preview a few ticks end a little above the 1e-4 gap, still far inside
            // 1e-3, which is enough for a reference.
            let certified = r.status == Status::Optimal
                || (ns == NodeSolver::Clarabel && r.status == Status::Feasible && r.gap <= 1e-3);
            assert!(certified, "{}: {ns:?} {r:?}", f.display());
            let viol = inst.problem.max_violation(bnb.solution());
            assert!(viol < 1e-6, "{}: {ns:?} violates by {viol:e}", f.display());
            if ns == NodeSolver::DualActiveSet {
                dense_qps += r.qp_solves - r.clarabel_solves;
            }
            out.push(r.objective);
            bounds.push(r.bound);
        }
        let tol = 2.0 * 1e-6f64.max(1e-4 * out[0].abs());
        // Each solver's proven bound must hold for the other's solution (to a hair: a solution
        // may violate its rows by up to 1e-6, so its objective may sit a little below the true
        // optimum; on the near-zero objectives of a robot standing still that shows as 1e-9).
        for (b, o) in [(bounds[0], out[1]), (bounds[1], out[0])] {
            assert!(
                b <= o + 1e-9 * (1.0 + o.abs()) + 1e-8,
                "{}: bound {b} above the other solver's objective {o}",
                f.display()
            );
        }
        assert!(
            (out[0] - out[1]).abs() <= tol,
            "{}: clarabel {} vs dual active set {}",
            f.display(),
            out[0],
            out[1]
        );
        reference = out[0];
    }
    (reference, dense_qps)
}

fn compare(dir: &Path) {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    assert!(files.len() >= 10, "{} ticks dumped", files.len());
    let mut dense_qps = 0;
    let mut replays: [Option<BranchAndBound>; 2] = [None, None];
    let (mut reused, mut reuse_prunes, mut helper_nodes) = (0, 0, 0);
    for f in &files {
        let inst = instance::read(f).unwrap();
        let (reference, qps) = cold_and_warm_agree(f, &inst);
        dense_qps += qps;
        // The controller's way: one solver across the ticks, the tree carried over; on one
        // thread and on two.
        for (replay, threads) in replays.iter_mut().zip([1, 2]) {
            let bnb = replay.get_or_insert_with(|| {
                let mut b =
                    BranchAndBound::new(&inst.problem, Settings::default().threads(threads))
                        .unwrap();
                inst.apply_hints(&mut b).unwrap();
                b
            });
            let p = &inst.problem;
            bnb.update_q(&p.q).unwrap();
            bnb.update_r(p.r).unwrap();
            bnb.update_objective_floor(inst.objective_floor.unwrap_or(f64::NEG_INFINITY))
                .unwrap();
            bnb.update_row_bounds(&p.lower, &p.upper).unwrap();
            bnb.update_var_bounds(&p.var_lower, &p.var_upper).unwrap();
            if let Some(shift) = &inst.shift {
                bnb.set_shift(shift.clone()).unwrap();
                assert!(bnb.shift_tree(), "{}: no tree to carry over", f.display());
            }
            let candidates: Vec<&[f64]> = inst.warm_start.iter().map(Vec::as_slice).collect();
            let r = bnb.solve(&candidates, None);
            let ctx = format!("{}: replay on {threads} thread(s)", f.display());
            assert_eq!(r.status, Status::Optimal, "{ctx}: {r:?}");
            let viol = p.max_violation(bnb.solution());
            assert!(viol < 1e-6, "{ctx}: violates by {viol:e}");
            let tol = 2.0 * 1e-6f64.max(1e-4 * reference.abs());
            assert!(
                (r.objective - reference).abs() <= tol && r.bound <= reference + tol,
                "{ctx}: {} (bound {}) vs clarabel {reference}",
                r.objective,
                r.bound
            );
            reused += r.reused_leaves;
            reuse_prunes += r.reuse_prunes;
            helper_nodes += r.helper_nodes;
        }
    }
    assert!(reused > 0, "no tick started from the previous tree");
    assert!(reuse_prunes > 0, "no carried bound closed a region");
    assert!(helper_nodes > 0, "the helper thread explored no node");
    assert!(
        dense_qps > files.len() as u32,
        "the dense solver answered nodes"
    );
    let _ = std::fs::remove_dir_all(dir.parent().unwrap());
}

/// Opt-in (`cargo nextest run --release -p system-tests --run-ignored all -E
/// 'test(node_solvers_agree_on_walking_ticks)'`): since the support cuts, a cold walking tick
/// with every node solved by clarabel takes minutes, too long for CI; the push-recovery ticks
/// below keep the comparison in the suite.
#[test]
#[ignore = "long (minutes): clarabel on every node of cold walking ticks"]
fn node_solvers_agree_on_walking_ticks() {
    compare(&dump("walk_forward.toml", 2.0));
}

#[test]
fn node_solvers_agree_on_push_recovery_ticks() {
    // The push starts at 1.0 s; the ticks right after it are the hardest of the scenario.
    compare(&dump("push_recovery.toml", 2.0));
}
