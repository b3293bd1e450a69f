//! How a solve ended: its [`Status`] and [`Report`].

use std::time::Duration;

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The incumbent is optimal within the gap settings: the tree was fully explored (or every
    /// open node's bound was within the gap) and no node failed numerically.
    Optimal,
    /// An incumbent exists but optimality is not certified: the node limit or the deadline
    /// stopped the search, or some node's QP failed numerically, or the root QP failed after a
    /// candidate had given an incumbent.
    Feasible,
    /// Proven infeasible: every node was pruned by propagation or by an infeasible QP.
    Infeasible,
    /// The deadline expired before any incumbent was found.
    TimeLimit,
    /// The node limit was reached before any incumbent was found.
    NodeLimit,
    /// No incumbent and no proof: the root QP failed numerically (or nodes failed so that
    /// infeasibility could not be proven).
    Error,
}

impl Status {
    /// True if [`BranchAndBound::solution`](crate::BranchAndBound::solution) holds a usable point (Optimal or Feasible).
    pub fn has_solution(self) -> bool {
        matches!(self, Status::Optimal | Status::Feasible)
    }
}

/// Summary of one [`BranchAndBound::solve`](crate::BranchAndBound::solve).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report {
    /// How the solve ended.
    pub status: Status,
    /// Objective of the incumbent, including `r` (`INFINITY` without one).
    pub objective: f64,
    /// Best proven lower bound on the optimum, including `r` (`INFINITY` if infeasible,
    /// `-INFINITY` if nothing is known).
    pub bound: f64,
    /// Relative gap `(objective − bound) / max(|objective|, 1e-10)`, ≥ 0 (`INFINITY` without an
    /// incumbent). An Optimal status may also come from the absolute gap.
    pub gap: f64,
    /// Branch-and-bound nodes processed (candidates are not nodes).
    pub nodes: u32,
    /// QP relaxations solved (by either solver), candidates included; a node the dense solver
    /// gives up on and clarabel then solves counts twice.
    pub qp_solves: u32,
    /// Of those, the ones solved by clarabel (each allocates once, see the module docs).
    pub clarabel_solves: u32,
    /// Dense dual active-set solves that gave up (clarabel answered the node instead).
    pub dual_failures: u32,
    /// Dense solves repeated from an empty working set after the warm-started one gave up or
    /// reported infeasibility (each also counts as a QP solve).
    pub dual_retries: u32,
    /// Nodes the dense solver found infeasible; clarabel re-solves them (its answer counts).
    pub dual_infeasible: u32,
    /// Node QPs the dense solver cut short inside a proximal iteration, their bound already
    /// proving that the node is pruned.
    pub dual_cuts: u32,
    /// Binaries fixed at nodes because neither value matters: no cost, and their rows hold
    /// either way.
    pub indifferent_fixings: u32,
    /// Integral nodes whose dense solve stopped short of the optimum by more than the gap, so
    /// that clarabel solved them again.
    pub inexact_leaves: u32,
    /// Total iterations: clarabel's interior-point iterations plus the dense solver's
    /// active-set changes.
    pub qp_iterations: u32,
    /// Proximal-point iterations of the dense solver (each a QP with a new centre).
    pub prox_iterations: u32,
    /// Nodes pruned by propagation alone (no QP solved for them).
    pub propagated_prunes: u32,
    /// Nodes pruned by the objective floor alone (no QP solved for them; see
    /// [`BranchAndBound::update_objective_floor`](crate::BranchAndBound::update_objective_floor)).
    pub floor_prunes: u32,
    /// Regions of the previous search's tree this one started from ([`BranchAndBound::shift_tree`](crate::BranchAndBound::shift_tree);
    /// 0 when it started from the root).
    pub reused_leaves: u32,
    /// Of those, the ones closed by the Lagrangian bound of their carried multipliers, without a
    /// QP.
    pub reuse_prunes: u32,
    /// QP solves that failed numerically (neither solved nor infeasible).
    pub qp_failures: u32,
    /// Candidates that became an incumbent.
    pub candidates_accepted: u32,
    /// Of [`Self::nodes`], those the helper threads explored ([`Settings::threads`](crate::Settings::threads) > 1).
    pub helper_nodes: u32,
    /// Wall time of the solve.
    pub solve_time: Duration,
}

impl Report {
    /// The report of a solve that was not run and found nothing ([`Status::TimeLimit`], no
    /// incumbent, nothing counted): what a replay of a recorded deadline miss stands in for the
    /// solve it does not repeat.
    pub fn not_run() -> Report {
        Report {
            status: Status::TimeLimit,
            objective: f64::INFINITY,
            bound: f64::NEG_INFINITY,
            gap: f64::INFINITY,
            nodes: 0,
            qp_solves: 0,
            clarabel_solves: 0,
            dual_failures: 0,
            dual_retries: 0,
            dual_infeasible: 0,
            dual_cuts: 0,
            indifferent_fixings: 0,
            inexact_leaves: 0,
            qp_iterations: 0,
            prox_iterations: 0,
            propagated_prunes: 0,
            floor_prunes: 0,
            reused_leaves: 0,
            reuse_prunes: 0,
            qp_failures: 0,
            candidates_accepted: 0,
            helper_nodes: 0,
            solve_time: Duration::ZERO,
        }
    }
}
