//! Branch-and-bound against brute force on random small MIQPs (`random_miqp`): both statuses
//! (infeasible vs optimal) and optima must agree, with propagation on and off and on several
//! threads.

mod random_miqp;

use std::time::{Duration, Instant};

use miqp::{BranchAndBound, Settings, Status};
use random_miqp::{brute_force, random_case};

const CASES: u64 = 500;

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
