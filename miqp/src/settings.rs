//! The solver's [`Settings`] and the choice of node solver ([`NodeSolver`]).

use std::time::Duration;

use crate::{SetupError, MAX_THREADS};

/// Solver settings (builder style: `Settings::default().rel_gap(1e-6).max_nodes(500)`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Relative optimality gap: a node is pruned when its bound ≥ incumbent −
    /// max(`abs_gap`, `rel_gap` · |incumbent|). Default 1e-4.
    pub rel_gap: f64,
    /// Absolute optimality gap (see `rel_gap`). Default 1e-6.
    pub abs_gap: f64,
    /// A relaxed binary within `int_tol` of 0 or 1 counts as integral. Default 1e-6.
    pub int_tol: f64,
    /// Largest number of branch-and-bound nodes per solve (candidates do not count). Default
    /// 100 000.
    pub max_nodes: u32,
    /// Time limit per solve, measured from the start of [`BranchAndBound::solve`](crate::BranchAndBound::solve); combined with
    /// the `deadline` argument (the earlier wins). Default none.
    pub time_limit: Option<Duration>,
    /// Run bound propagation before each node's QP. Default on.
    pub propagation: bool,
    /// Largest number of passes over the rows per propagation. Default 20.
    pub propagation_passes: u32,
    /// Which solver answers the node QPs. Default [`NodeSolver::DualActiveSet`].
    pub node_solver: NodeSolver,
    /// Threads searching the tree together, 1 to [`MAX_THREADS`]: the calling thread and
    /// `threads − 1` helper threads started at set-up, each with its own node solvers (see
    /// `search/mod.rs`). Fixed at set-up. With one thread the search is deterministic; with more, the
    /// optimum is the same (within the gap) but which nodes are explored depends on timing.
    /// Default 1.
    pub threads: usize,
}

/// The solver of the QP relaxations (deserialises from `"clarabel"` or `"dual_active_set"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeSolver {
    /// clarabel's interior-point method for every node (exact, and much slower per node than
    /// the warm-started dense solver).
    Clarabel,
    /// The dense dual active-set solver, warm-started from the parent node's working set, with
    /// clarabel as the fallback of any node it cannot solve (iteration limit, numerical trouble,
    /// an infeasibility claim) and for problems whose `P` is not positive semidefinite.
    #[default]
    DualActiveSet,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            rel_gap: 1e-4,
            abs_gap: 1e-6,
            int_tol: 1e-6,
            max_nodes: 100_000,
            time_limit: None,
            propagation: true,
            propagation_passes: 20,
            node_solver: NodeSolver::DualActiveSet,
            threads: 1,
        }
    }
}

impl Settings {
    /// Sets [`Settings::rel_gap`].
    pub fn rel_gap(mut self, v: f64) -> Self {
        self.rel_gap = v;
        self
    }
    /// Sets [`Settings::abs_gap`].
    pub fn abs_gap(mut self, v: f64) -> Self {
        self.abs_gap = v;
        self
    }
    /// Sets [`Settings::int_tol`].
    pub fn int_tol(mut self, v: f64) -> Self {
        self.int_tol = v;
        self
    }
    /// Sets [`Settings::max_nodes`].
    pub fn max_nodes(mut self, v: u32) -> Self {
        self.max_nodes = v;
        self
    }
    /// Sets [`Settings::time_limit`].
    pub fn time_limit(mut self, v: Option<Duration>) -> Self {
        self.time_limit = v;
        self
    }
    /// Sets [`Settings::propagation`].
    pub fn propagation(mut self, on: bool) -> Self {
        self.propagation = on;
        self
    }
    /// Sets [`Settings::node_solver`].
    pub fn node_solver(mut self, v: NodeSolver) -> Self {
        self.node_solver = v;
        self
    }
    /// Sets [`Settings::threads`].
    pub fn threads(mut self, v: usize) -> Self {
        self.threads = v;
        self
    }
    /// Sets [`Settings::propagation_passes`].
    pub fn propagation_passes(mut self, v: u32) -> Self {
        self.propagation_passes = v;
        self
    }

    pub(crate) fn validate(&self) -> Result<(), SetupError> {
        let bad = SetupError::InvalidSettings;
        if !(self.rel_gap >= 0.0 && self.rel_gap.is_finite()) {
            return Err(bad("rel_gap must be finite and ≥ 0"));
        }
        if !(self.abs_gap >= 0.0 && self.abs_gap.is_finite()) {
            return Err(bad("abs_gap must be finite and ≥ 0"));
        }
        if !(self.int_tol >= 0.0 && self.int_tol < 0.5) {
            return Err(bad("int_tol must be in [0, 0.5)"));
        }
        if !(1..=MAX_THREADS).contains(&self.threads) {
            return Err(bad("threads must be in 1..=8"));
        }
        Ok(())
    }
}
