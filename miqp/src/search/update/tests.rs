//! The deferred updates of the helpers' workers.

use super::super::tests::endless_n;
use crate::{BranchAndBound, Settings, Status};

/// The `update_*` calls apply to the calling thread's worker and leave the helpers' stale; a
/// helper takes the new data over on its own thread when it runs (whether it runs in a solve
/// depends on timing), and every solve is a fresh solver's.
#[test]
fn helpers_take_the_updates_over_when_they_run() {
    let p = endless_n(10);
    let settings = Settings::default().threads(2);
    let mut bnb = BranchAndBound::new(&p, settings).unwrap();
    bnb.solve(&[], None);
    for step in 0..6 {
        let mut next = p.clone();
        for (j, q) in next.q.iter_mut().enumerate() {
            *q = -1.0 + 0.01 * ((j + step) % 10) as f64;
        }
        next.var_lower[step % 10] = 1.0;
        if step % 2 == 0 {
            bnb.update_q(&next.q).unwrap();
        } else {
            bnb.update_var_bounds(&next.var_lower, &next.var_upper)
                .unwrap();
            bnb.update_q(&next.q).unwrap();
        }
        assert!(bnb.workers[1].stale && !bnb.workers[0].stale);
        if step % 2 == 0 {
            // q first, the bounds after: the order of the updates does not matter.
            bnb.update_var_bounds(&next.var_lower, &next.var_upper)
                .unwrap();
        }
        let r = bnb.solve(&[], None);
        let fresh = BranchAndBound::new(&next, settings)
            .unwrap()
            .solve(&[], None);
        assert_eq!((r.status, fresh.status), (Status::Optimal, Status::Optimal));
        assert!(
            (r.objective - fresh.objective).abs() < 1e-9,
            "{step}: {r:?} {fresh:?}"
        );
        assert_eq!(bnb.solution()[step % 10], 1.0);
    }
}
