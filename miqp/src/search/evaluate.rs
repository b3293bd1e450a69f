//! Node evaluation, without the lock: propagation, the objective floor, the carried region's
//! Lagrangian bound, the node QP, and what the tree should do with the node.

use super::node_qp::NodeQp;
use super::nodes::{HintFrom, Node, NO_SEED};
use super::take::Task;
use super::{Core, Worker};
use crate::propagate::Propagation;
use crate::{Bits, NodeSolver};

/// Where a node's QP starts from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Warm {
    /// The working set copied into the worker without sides and multipliers: the last root's
    /// (the root and the candidates). A candidate is centred at itself (copied to the worker's
    /// `x`): it is near the node's minimiser (the shifted previous solution), where the last
    /// root's minimiser is not (with `controller bench`, far fewer active-set iterations per QP
    /// and shorter warm solves than centring it at the root's minimiser).
    Root,
    /// The parent's working set and multipliers taken with the node (or the parent itself,
    /// when the worker's dense solver still holds it).
    Taken,
    /// The hint of this region of the previous search.
    Region(usize),
}

/// What `Core::evaluate` decided for a node.
pub(super) enum Outcome {
    /// Closed with this bound (None: infeasible, or pruned by propagation), recorded as a region
    /// (the taken node when `as_taken`) with the hint from `from`.
    Close {
        bound: Option<f64>,
        from: HintFrom,
        as_taken: bool,
        uncertain: bool,
    },
    /// Branch on binary `k`, the child `= 1` first when `one_first`.
    Branch {
        k: usize,
        one_first: bool,
        bound: f64,
    },
    /// An integral relaxation: the worker's `work_x` (objective `objective`) is offered as
    /// incumbent and the node closed with `bound`.
    Leaf {
        bound: f64,
        objective: f64,
        from: HintFrom,
        uncertain: bool,
    },
    /// The deadline interrupted the node's QP: the node goes back unexplored.
    Interrupted,
    /// The root's QP failed: the search ends.
    RootFailure,
}

impl Core {
    /// Propagation, objective floor, the carried region's bound and the node QP (without the
    /// lock; `task.incumbent` is the incumbent when the node was taken).
    pub(super) fn evaluate(&self, w: &mut Worker, task: &mut Task) -> Outcome {
        #[cfg(test)]
        if w.helper
            && self
                .panic_in_helper
                .swap(false, std::sync::atomic::Ordering::Relaxed)
        {
            panic!("injected helper panic (expected in this test)");
        }
        let warm = match self.before_qp(w, task) {
            Ok(warm) => warm,
            Err(outcome) => return outcome,
        };
        let node = task.node;
        let qp = self.solve_node(w, &node, warm, task.incumbent, task.seq);
        task.save_root =
            task.is_root && w.x_from_dual && matches!(qp, NodeQp::Solved(_)) && w.dual.is_some();
        // Another worker may have found a better incumbent during the QP (the dense solver's
        // stops used it already).
        let threshold = self.live_threshold(task.incumbent);
        match qp {
            NodeQp::Infeasible => close(None, HintFrom::Nothing, false),
            // The working set and multipliers that gave the bound are the hint (measured:
            // the region's carried hint instead gives more QPs on the next solves).
            NodeQp::Cut(qp_bound) => close(
                Some(node.bound.max(qp_bound + self.r)),
                HintFrom::Solved,
                false,
            ),
            NodeQp::Interrupted => Outcome::Interrupted,
            NodeQp::Solved(qp_bound) => self.after_solved_qp(w, &node, qp_bound, threshold),
            NodeQp::Failed => self.after_failed_qp(w, &node, task.is_root),
        }
    }

    /// What closes a node without its QP: propagation, the objective floor, the Lagrangian
    /// bound of a carried region's multipliers (`Err` with the outcome). Otherwise applies the
    /// node to the worker's solvers and says where its QP starts from.
    fn before_qp(&self, w: &mut Worker, task: &mut Task) -> Result<Warm, Outcome> {
        let inherited = task.inherited;
        let threshold = self.threshold(task.incumbent);
        let node = &mut task.node;
        if self.settings.propagation
            && match node.seed {
                NO_SEED => w.prop.run(&mut node.fixed, &mut node.value),
                k => w
                    .prop
                    .run_after(usize::from(k), &mut node.fixed, &mut node.value),
            } == Propagation::Infeasible
        {
            w.counts.propagated_prunes += 1;
            return Err(close(None, inherited, false));
        }
        if self.settings.propagation {
            w.counts.indifferent_fixings +=
                w.prop
                    .fix_indifferent(&self.indifferent, &mut node.fixed, &mut node.value);
        }
        let floor = self.node_floor(&node.fixed, &node.value);
        if floor >= threshold {
            w.counts.floor_prunes += 1;
            return Err(close(Some(floor), inherited, false));
        }
        self.apply_node(w, &node.fixed, &node.value);
        // A region of the previous search: the Lagrangian bound of its carried multipliers on
        // this solve's data first (no QP).
        let mut warm = match inherited {
            _ if task.is_root => Warm::Root,
            HintFrom::Region(i) => {
                // Without a hint: from the solver's state, or an empty working set.
                w.hint_rows.clear();
                w.hint_mus.clear();
                Warm::Region(i)
            }
            HintFrom::Taken => Warm::Taken,
            _ => Warm::Root,
        };
        if let (HintFrom::Region(i), Some(d), NodeSolver::DualActiveSet) =
            (inherited, &mut w.dual, self.settings.node_solver)
        {
            if let Some(h) = self.prev_regions.hint(i) {
                w.hint_rows.clear();
                w.hint_rows.extend(h.rows.iter().map(|&r| r as usize));
                w.hint_mus.clear();
                w.hint_mus.extend(h.mus.iter().map(|&m| f64::from(m)));
                let lb = d.lagrangian_bound(&self.zero_x, &w.hint_rows, &w.hint_mus) + self.r;
                if lb >= threshold {
                    w.counts.reuse_prunes += 1;
                    return Err(close(Some(lb), inherited, true));
                }
                node.bound = node.bound.max(lb);
                if !task.is_root {
                    warm = Warm::Region(i);
                }
            }
        }
        Ok(warm)
    }

    /// A node whose QP was solved (bound `qp_bound` without `r`): closed by its bound, branched
    /// on, or an integral leaf.
    fn after_solved_qp(
        &self,
        w: &mut Worker,
        node: &Node,
        qp_bound: f64,
        threshold: f64,
    ) -> Outcome {
        let bound = node.bound.max(qp_bound + self.r);
        if bound >= threshold {
            return close(Some(bound), HintFrom::Solved, false);
        }
        if let Some((k, one_first)) = self.fractional(w, &node.fixed) {
            return Outcome::Branch {
                k,
                one_first,
                bound,
            };
        }
        // Integral relaxation: the rounded minimiser solves this subtree — if the node
        // QP was solved exactly. The dense solver's proximal iterations may stop short
        // of the optimum; then clarabel solves the node again, exactly.
        let objective = self.round_into_work(w);
        if !(w.x_from_dual && objective - bound > self.gap_tolerance(objective)) {
            return Outcome::Leaf {
                bound,
                objective,
                from: HintFrom::Solved,
                uncertain: false,
            };
        }
        w.counts.inexact_leaves += 1;
        match self.clarabel_node(w) {
            NodeQp::Solved(qp_bound) => {
                let exact = bound.max(qp_bound + self.r);
                if exact >= threshold {
                    return close(Some(exact), HintFrom::Nothing, false);
                }
                match self.fractional(w, &node.fixed) {
                    Some((k, one_first)) => Outcome::Branch {
                        k,
                        one_first,
                        bound: exact,
                    },
                    None => Outcome::Leaf {
                        bound: exact,
                        objective: self.round_into_work(w),
                        from: HintFrom::Nothing,
                        uncertain: false,
                    },
                }
            }
            NodeQp::Interrupted => Outcome::Interrupted,
            // The dense solver found a feasible point, so this is numerical trouble:
            // keep the valid bound and the dense point (in `work_x`), lose the proof
            // (clarabel never cuts a solve short).
            NodeQp::Infeasible | NodeQp::Failed | NodeQp::Cut(_) => {
                w.counts.qp_failures += 1;
                Outcome::Leaf {
                    bound,
                    objective,
                    from: HintFrom::Nothing,
                    uncertain: true,
                }
            }
        }
    }

    /// A node whose QP failed numerically: the search ends at the root; elsewhere the node is
    /// branched on its first free binary (no proof for it), or closed without one.
    fn after_failed_qp(&self, w: &mut Worker, node: &Node, is_root: bool) -> Outcome {
        w.counts.qp_failures += 1;
        if is_root {
            return Outcome::RootFailure;
        }
        // The first free binary, those of `branch_last` after all others.
        let first_free = (0..self.binaries.len())
            .find(|&k| !node.fixed.get(k) && !self.branch_last.get(k))
            .or_else(|| (0..self.binaries.len()).find(|&k| !node.fixed.get(k)));
        match first_free {
            Some(k) => {
                let x = w.node_x()[self.binaries[k]];
                Outcome::Branch {
                    k,
                    one_first: x.is_finite() && x >= 0.5,
                    bound: node.bound,
                }
            }
            None => Outcome::Close {
                bound: Some(node.bound),
                from: HintFrom::Nothing,
                as_taken: false,
                uncertain: true,
            },
        }
    }

    /// The objective floor of a node (see [`BranchAndBound::update_objective_floor`]).
    pub(super) fn node_floor(&self, fixed: &Bits, value: &Bits) -> f64 {
        if self.floor == f64::NEG_INFINITY {
            return f64::NEG_INFINITY;
        }
        let mut lb = self.floor;
        for (k, &j) in self.binaries.iter().enumerate() {
            let c = self.q[j];
            if fixed.get(k) {
                if value.get(k) {
                    lb += c;
                }
            } else {
                lb += c.min(0.0);
            }
        }
        lb
    }
}

/// A closed node's outcome: its bound (None: infeasible, or pruned by propagation), its hint,
/// and whether it is recorded as taken.
fn close(bound: Option<f64>, from: HintFrom, as_taken: bool) -> Outcome {
    Outcome::Close {
        bound,
        from,
        as_taken,
        uncertain: false,
    }
}
