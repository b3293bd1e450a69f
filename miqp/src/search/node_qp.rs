//! A node's QP relaxation: the dense dual active-set solver warm-started from the parent (or
//! the carried region, or the last root), clarabel when it gives up.

use super::evaluate::Warm;
use super::nodes::Node;
use super::{Core, Worker};
use crate::relax::clarabel::QpStatus;
use crate::relax::dual::DualStatus;
use crate::NodeSolver;

/// How one node's QP relaxation ended, whichever solver answered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum NodeQp {
    /// Solved; the lower bound (without `r`). The minimiser is in `Worker::node_x()`.
    Solved(f64),
    /// The dense solver stopped inside a proximal iteration once a valid bound (without `r`)
    /// reached the pruning threshold: the node is pruned, and there is no minimiser (the
    /// iterate is not feasible).
    Cut(f64),
    Infeasible,
    Interrupted,
    Failed,
}

/// Fraction of the gap tolerance down to which the dense solver tightens a node's bound.
pub(super) const SLACK_FRACTION: f64 = 1e-2;

impl Core {
    /// Solves the relaxation of `node` (its binaries already applied) on worker `w`, as node
    /// solve number `seq`: the dense dual active-set solver first, warm-started as `warm` says
    /// (the parent's working set taken with the node, or the parent itself when the solver
    /// still holds it; the last root's working set for the root and the candidates, these
    /// centred at themselves; a carried region starts from its hint, and continues from the
    /// solver's state instead, when that is valid, without a hint or when the node solved last
    /// lies in the region), clarabel when the dense solver is off or fails, or when a cut bound
    /// falls short of the threshold by rounding.
    pub(super) fn solve_node(
        &self,
        w: &mut Worker,
        node: &Node,
        warm: Warm,
        incumbent: f64,
        seq: u32,
    ) -> NodeQp {
        w.seq = seq;
        // The dense solver's early stop compares bounds without the constant `r`.
        let threshold = self.threshold(incumbent) - self.r;
        // A bound tighter than a small part of the gap tolerance changes nothing.
        let reference = if incumbent.is_finite() {
            incumbent
        } else {
            0.0
        };
        let slack_tol = SLACK_FRACTION * self.gap_tolerance(reference);
        if self.settings.node_solver == NodeSolver::DualActiveSet {
            if let Some(d) = &mut w.dual {
                // A region of the previous tick starts from its own hint, the working set and
                // multipliers it closed with. It continues from the state the solver holds
                // instead (when valid) if it has no hint, or if the node solved last lies in
                // the region (its binaries agree with the region's decisions: typically the
                // candidate, the shifted previous solution, solved just before). Measured on
                // the 460 benchmark ticks, warm, once the solves were cut short at the
                // threshold: continuing from the neighbour whenever possible, 346 k
                // active-set iterations (65 per region QP on walk_forward), 17.6 nodes and 12.5
                // QPs per tick; from the hint, 263 k (44), 17.4 and 12.1 (before that cut the
                // hint gave fewer iterations per region QP but larger trees); continuing also
                // when the last node lies in the region, 250 k (push_forward_020N: 49 → 33 per
                // QP).
                let continues = match warm {
                    Warm::Taken => node.parent == w.dual_seq,
                    Warm::Region(_) => {
                        w.dual_seq != u32::MAX
                            && (w.hint_rows.is_empty()
                                || node
                                    .branched
                                    .agrees(&node.value, &w.last_fixed, &w.last_value))
                    }
                    Warm::Root => false,
                };
                let x0: &[f64] = match warm {
                    _ if continues => &[],
                    Warm::Taken => {
                        let len = w.ws_len;
                        d.load_working_set(&w.ws[..len], &w.side[..len], &w.mu[..len]);
                        &w.x
                    }
                    // `hint_*` hold the region's hint (converted when its bound was taken).
                    // Centred at the region's carried centre on the variables without a box,
                    // at the origin elsewhere. Measured on the 460 benchmark ticks, warm:
                    // 250 k active-set iterations centred at the origin, 240 k at the region's
                    // whole carried point (but 19.4 instead of 16.8 nodes: iterates centred
                    // near the minimiser stop fractional more often), 260 k at the
                    // incumbent's values on the variables without a box, 210 k at the
                    // region's own (and 16.5 nodes). Before the cut, measured on walk_forward:
                    // 48 nodes per tick at the origin, 56 at the last root's minimiser.
                    Warm::Region(i) => {
                        d.load_working_set_by_sign(&w.hint_rows, &w.hint_mus);
                        match self.prev_regions.centre(i) {
                            Some(c) => {
                                w.region_x.fill(0.0);
                                for (&j, &v) in self.centre_vars.iter().zip(c) {
                                    w.region_x[j] = f64::from(v);
                                }
                                &w.region_x
                            }
                            None => &self.zero_x,
                        }
                    }
                    Warm::Root => {
                        d.load_working_set(&w.ws[..w.ws_len], &[], &[]);
                        &w.x
                    }
                };
                // Continuing from the parent: the proximal centre is the parent's minimiser,
                // which the solver holds.
                d.set_slack_tolerance(slack_tol);
                if continues {
                    w.work_x.copy_from_slice(d.x());
                } else {
                    w.work_x.copy_from_slice(x0);
                }
                let warm = !d.working_set().is_empty();
                let mut r = d.solve(&w.work_x, threshold, self.settings.int_tol);
                w.counts.qp_solves += 1;
                w.counts.qp_iterations += r.iterations;
                w.counts.prox_iterations += r.outer;
                // A warm working set can hold rows that are dependent in all but rounding, which
                // makes the solver give up or "prove" infeasibility; from an empty working set
                // it usually solves the node (measured: nearly every such report was false).
                if warm && matches!(r.status, DualStatus::Infeasible | DualStatus::Failed) {
                    d.clear_working_set();
                    r = d.solve(&w.work_x, threshold, self.settings.int_tol);
                    w.counts.qp_solves += 1;
                    w.counts.dual_retries += 1;
                    w.counts.qp_iterations += r.iterations;
                    w.counts.prox_iterations += r.outer;
                }
                w.dual_seq = seq;
                w.last_fixed = node.fixed;
                w.last_value = node.value;
                match r.status {
                    DualStatus::Solved => {
                        w.x_from_dual = true;
                        // The cut compared its bound without `r`: added back, it can fall short of
                        // the threshold by rounding, and then clarabel decides the node.
                        if r.cut && r.bound + self.r >= self.live_threshold(incumbent) {
                            w.counts.dual_cuts += 1;
                            return NodeQp::Cut(r.bound);
                        }
                        if !r.cut {
                            return NodeQp::Solved(r.bound);
                        }
                        w.dual_seq = u32::MAX;
                    }
                    // Not trusted as a proof: on ill-conditioned working sets the exchange
                    // test meets "certificates" that are rounding (measured: all of them on
                    // some walking ticks). clarabel decides.
                    DualStatus::Infeasible => {
                        w.counts.dual_infeasible += 1;
                        w.dual_seq = u32::MAX;
                    }
                    DualStatus::Failed => {
                        w.counts.dual_failures += 1;
                        w.dual_seq = u32::MAX;
                    }
                    DualStatus::Interrupted => {
                        w.dual_seq = u32::MAX;
                        return NodeQp::Interrupted;
                    }
                }
            }
        }
        self.clarabel_node(w)
    }

    /// Solves the worker's current node relaxation (binaries already applied) with clarabel.
    pub(super) fn clarabel_node(&self, w: &mut Worker) -> NodeQp {
        w.x_from_dual = false;
        let r = w.qp.solve();
        w.counts.qp_solves += 1;
        w.counts.clarabel_solves += 1;
        w.counts.qp_iterations += r.iterations;
        match r.status {
            QpStatus::Solved => NodeQp::Solved(r.bound),
            QpStatus::Infeasible => NodeQp::Infeasible,
            QpStatus::Interrupted => NodeQp::Interrupted,
            QpStatus::Failed(_) => NodeQp::Failed,
        }
    }
}
