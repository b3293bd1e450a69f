//! Measurement, not a check: clarabel's cost per node on walking-sized random MIQPs, and how
//! binaries fixed by two inequality rows compare with substituting them out.
//!
//! `cargo bench -p miqp --bench node_cost` (timings: run it on a quiet machine).

#[path = "../tests/random_miqp/mod.rs"]
mod random_miqp;

use std::time::{Duration, Instant};

use miqp::{BranchAndBound, Settings};
use random_miqp::{solve_fixed, sparse_case};

fn main() {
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
