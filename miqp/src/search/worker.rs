//! A worker: one thread's node solvers (the dense dual active-set solver, clarabel, the
//! propagation) with their state, and the counters it adds up outside the lock.

use std::sync::atomic::AtomicU64;
use std::sync::Arc;

use super::Core;
use crate::propagate::Propagator;
use crate::relax::clarabel::QpWorkspace;
use crate::relax::dual::DualActiveSet;
use crate::{Bits, CancelToken, Problem, Report, Settings, SetupError};

/// One node solver with its state (see the module docs); one per thread.
pub(super) struct Worker {
    pub(super) qp: QpWorkspace,
    pub(super) prop: Propagator,
    /// The dense node solver (None: `P` is not positive semidefinite, clarabel only).
    pub(super) dual: Option<DualActiveSet>,
    /// Whether the last node QP's point is the dense solver's (else clarabel's): its minimiser,
    /// or an infeasible intermediate iterate when that solve was cut short.
    pub(super) x_from_dual: bool,
    /// The binaries fixed at the node the dense solver solved last, and their values.
    pub(super) last_fixed: Bits,
    pub(super) last_value: Bits,
    /// Sequence number of the state the dense solver holds, and of this worker's last node
    /// solve (its dive goes on below that node).
    pub(super) dual_seq: u32,
    pub(super) seq: u32,
    /// Runs on a helper thread (not the calling one).
    pub(super) helper: bool,
    /// A helper's data (bounds, `q`) are older than the problem's: the `update_*` calls apply
    /// them to the calling thread's worker only, and a helper takes them over on its own thread
    /// when it first runs in a solve ([`Core::sync_helper`]), off the path before the solve.
    pub(super) stale: bool,
    pub(super) work_x: Vec<f64>,
    /// A hint converted for the dense solver.
    pub(super) hint_rows: Vec<usize>,
    pub(super) hint_mus: Vec<f64>,
    /// The proximal centre of a region's QP built from its centre.
    pub(super) region_x: Vec<f64>,
    /// The warm start taken with the current node: a working set (`ws_len` entries), its sides
    /// and multipliers, and a point (the parent's minimiser, the last root's, or a candidate).
    pub(super) ws: Vec<usize>,
    pub(super) side: Vec<i8>,
    pub(super) mu: Vec<f64>,
    pub(super) ws_len: usize,
    pub(super) x: Vec<f64>,
    pub(super) counts: Counts,
}

/// The counters a worker adds up while it evaluates a node (outside the lock), added to the
/// report when the node is settled.
#[derive(Clone, Copy, Default)]
pub(super) struct Counts {
    pub(super) qp_solves: u32,
    pub(super) qp_iterations: u32,
    pub(super) prox_iterations: u32,
    pub(super) dual_retries: u32,
    pub(super) dual_cuts: u32,
    pub(super) clarabel_solves: u32,
    pub(super) dual_failures: u32,
    pub(super) dual_infeasible: u32,
    pub(super) propagated_prunes: u32,
    pub(super) floor_prunes: u32,
    pub(super) reuse_prunes: u32,
    pub(super) indifferent_fixings: u32,
    pub(super) inexact_leaves: u32,
    pub(super) qp_failures: u32,
}

impl Counts {
    /// Adds the counts to `r` and resets them.
    pub(super) fn drain_into(&mut self, r: &mut Report) {
        r.qp_solves += self.qp_solves;
        r.qp_iterations += self.qp_iterations;
        r.prox_iterations += self.prox_iterations;
        r.dual_retries += self.dual_retries;
        r.dual_cuts += self.dual_cuts;
        r.clarabel_solves += self.clarabel_solves;
        r.dual_failures += self.dual_failures;
        r.dual_infeasible += self.dual_infeasible;
        r.propagated_prunes += self.propagated_prunes;
        r.floor_prunes += self.floor_prunes;
        r.reuse_prunes += self.reuse_prunes;
        r.indifferent_fixings += self.indifferent_fixings;
        r.inexact_leaves += self.inexact_leaves;
        r.qp_failures += self.qp_failures;
        *self = Counts::default();
    }
}

impl Worker {
    /// The workers of a search on [`Settings::threads`] threads: the first one's dense solver
    /// set up from `problem`, the helpers' cloned from it; all read `live` and `cancel`.
    pub(super) fn all(
        problem: &Problem,
        binaries: &[usize],
        is_binary: &[bool],
        settings: &Settings,
        live: &Arc<AtomicU64>,
        cancel: &CancelToken,
    ) -> Result<Vec<Worker>, SetupError> {
        let mut workers: Vec<Worker> = Vec::with_capacity(settings.threads);
        for i in 0..settings.threads {
            // The helpers' dense solvers are clones of the first: they share its constant
            // matrices (the Gram matrix of all rows, the largest of them).
            let dual = match workers.first() {
                None => DualActiveSet::new(problem).ok(),
                Some(w) => w.dual.clone(),
            };
            let mut w = Worker::new(problem, binaries, is_binary, settings, dual)?;
            w.helper = i > 0;
            if w.helper {
                // clarabel's first solve allocates once more than the later ones (its timer
                // map grows): done here, so that a helper's first clarabel node in the steady
                // state allocates only what every clarabel solve does. The controller's own
                // worker does it on its first solve, which is not steady state.
                let _ = w.qp.solve();
            }
            if let Some(d) = &mut w.dual {
                d.set_live_threshold(Arc::clone(live));
                d.set_cancel(cancel.clone());
            }
            w.qp.set_cancel(cancel);
            workers.push(w);
        }
        Ok(workers)
    }

    pub(super) fn new(
        problem: &Problem,
        binaries: &[usize],
        is_binary: &[bool],
        settings: &Settings,
        dual: Option<DualActiveSet>,
    ) -> Result<Self, SetupError> {
        let n = problem.n;
        Ok(Worker {
            qp: QpWorkspace::new(problem, is_binary)?,
            prop: Propagator::new(
                &problem.a,
                binaries,
                &problem.lower,
                &problem.upper,
                &problem.var_lower,
                &problem.var_upper,
                settings.propagation_passes,
            ),
            dual,
            x_from_dual: false,
            last_fixed: Bits::ZERO,
            last_value: Bits::ZERO,
            dual_seq: u32::MAX,
            seq: u32::MAX,
            helper: false,
            stale: false,
            work_x: vec![0.0; n],
            hint_rows: Vec::with_capacity(n),
            hint_mus: Vec::with_capacity(n),
            region_x: vec![0.0; n],
            ws: vec![0; n],
            side: vec![0; n],
            mu: vec![0.0; n],
            ws_len: 0,
            x: vec![0.0; n],
            counts: Counts::default(),
        })
    }

    /// The minimiser of the last node QP.
    pub(super) fn node_x(&self) -> &[f64] {
        match &self.dual {
            Some(d) if self.x_from_dual => d.x(),
            _ => self.qp.x(),
        }
    }
}

impl Core {
    /// Sends the node's binary bounds to the worker's QP solvers (for clarabel a partial `b`
    /// update of the changed entries).
    pub(super) fn apply_node(&self, w: &mut Worker, fixed: &Bits, value: &Bits) {
        for (k, &j) in self.binaries.iter().enumerate() {
            let (lo, hi) = if fixed.get(k) {
                let v = if value.get(k) { 1.0 } else { 0.0 };
                (v, v)
            } else {
                (0.0, 1.0)
            };
            w.qp.set_var_rows(j, lo, hi);
            if let Some(d) = &mut w.dual {
                d.set_var_bounds(j, lo, hi);
            }
        }
        w.qp.flush();
    }
}
