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
        if self.settings.node_solver == NodeSolver::DualActiveSet && w.dual.is_some() {
            self.start_dense(w, node, warm, incumbent);
            if let Some(qp) = self.solve_dense(w, node, incumbent, seq) {
                return qp;
            }
        }
        self.clarabel_node(w)
    }

    /// Loads the dense solver's warm start for `node` (see [`Self::solve_node`]) and its
    /// proximal centre into `work_x`.
    fn start_dense(&self, w: &mut Worker, node: &Node, warm: Warm, incumbent: f64) {
        // A bound tighter than a small part of the gap tolerance changes nothing.
        let reference = if incumbent.is_finite() {
            incumbent
        } else {
            0.0
        };
        let slack_tol = SLACK_FRACTION * self.gap_tolerance(reference);
        let Some(d) = &mut w.dual else {
            return;
        };
        // A region of the previous search starts from its own hint, the working set and
        // multipliers it closed with. It continues from the state the solver holds
        // instead (when valid) if it has no hint, or if the node solved last lies in
        // the region (its binaries agree with the region's decisions: typically the
        // candidate, the shifted previous solution, solved just before). On the benchmark
        // ticks (warm), this rule needed fewer active-set iterations than either always
        // continuing from the neighbour or always starting from the hint, with the same trees
        // (docs/solver.md).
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
            // at the origin elsewhere: of the centres tried on the benchmark problems (the
            // origin, the region's whole carried point, the incumbent's values, the last
            // root's minimiser) the fewest iterations without larger trees (iterates
            // centred near the minimiser stop fractional more often).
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
    }

    /// Solves the node with the dense solver from the warm start [`Self::start_dense`] loaded,
    /// once more from an empty working set if a warm one fails. `None` when clarabel must
    /// decide the node.
    fn solve_dense(&self, w: &mut Worker, node: &Node, incumbent: f64, seq: u32) -> Option<NodeQp> {
        // The dense solver's early stop compares bounds without the constant `r`.
        let threshold = self.threshold(incumbent) - self.r;
        let d = w.dual.as_mut()?;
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
                    return Some(NodeQp::Cut(r.bound));
                }
                if !r.cut {
                    return Some(NodeQp::Solved(r.bound));
                }
                w.dual_seq = u32::MAX;
            }
            // Not trusted as a proof: on ill-conditioned working sets the exchange
            // test meets "certificates" that are rounding (measured: all of them on
            // some walking problems). clarabel decides.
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
                return Some(NodeQp::Interrupted);
            }
        }
        None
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
