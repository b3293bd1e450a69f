//! One solve's search: the candidates first, then every worker's loop (take a node, evaluate
//! it, settle it) until the tree is explored or the search stops.

use std::sync::PoisonError;
use std::time::Instant;

use super::evaluate::Warm;
use super::node_qp::NodeQp;
use super::nodes::{Node, NO_SEED};
use super::take::Take;
use super::threads::Lease;
use super::{Core, Shared, Stop, Worker, NO_INDEX, NO_REGION};
use crate::propagate::Propagation;
use crate::search::nodes::Busy;
use crate::{Bits, BranchAndBound, MAX_THREADS};

/// Candidates remembered per solve to skip duplicates.
pub(super) const MAX_TRIED_CANDIDATES: usize = 8;

impl BranchAndBound {
    pub(super) fn run(&mut self, candidates: &[&[f64]], deadline: Option<Instant>) -> Stop {
        let core = &self.core;
        let root = core.root();
        let t = self
            .shared
            .tree
            .get_mut()
            .unwrap_or_else(PoisonError::into_inner);
        // The root first: a stop among the candidates leaves it open (and recorded as the one
        // region of this search), not an empty, "complete" tree.
        if !t.search.reusing {
            t.push(root);
        }
        let w = &mut self.workers[0];
        let mut tried: heapless::Vec<Bits, MAX_TRIED_CANDIDATES> = heapless::Vec::new();
        for cand in candidates {
            if core.expired(deadline) {
                return Stop::Time;
            }
            if cand.len() != core.n {
                continue;
            }
            let mut node = root;
            let mut ok = true;
            for (k, &j) in core.binaries.iter().enumerate() {
                let v = cand[j] >= 0.5;
                if !cand[j].is_finite() || (node.fixed.get(k) && node.value.get(k) != v) {
                    ok = false;
                    break;
                }
                node.fixed.set(k, true);
                node.value.set(k, v);
            }
            if !ok || tried.contains(&node.value) {
                continue;
            }
            let _ = tried.push(node.value);
            if core.settings.propagation
                && w.prop.run(&mut node.fixed, &mut node.value) == Propagation::Infeasible
            {
                continue;
            }
            core.apply_node(w, &node.fixed, &node.value);
            w.ws_len = t.root_ws.len();
            w.ws[..w.ws_len].copy_from_slice(&t.root_ws);
            w.x.copy_from_slice(cand);
            t.seq = t.seq.wrapping_add(1);
            let qp = core.solve_node(w, &node, Warm::Root, t.search.incumbent, t.seq);
            w.counts.drain_into(&mut t.search.report);
            match qp {
                NodeQp::Solved(_) => {
                    let obj = core.round_into_work(w);
                    if core.offer_incumbent(t, w, obj) {
                        t.search.report.candidates_accepted += 1;
                    }
                }
                NodeQp::Interrupted => return Stop::Time,
                NodeQp::Failed => t.search.report.qp_failures += 1,
                // It cannot beat the incumbent.
                NodeQp::Infeasible | NodeQp::Cut(_) => {}
            }
        }

        // With helpers, the region holding the last candidate first: the calling thread's dense
        // solver holds that candidate's solution and continues from it, where a helper would
        // start from the region's hint (on the benchmark problems with 2 threads, small trees
        // are solved faster; alone it costs the serial search a few more active-set
        // iterations, so the serial order is kept).
        if !self.helpers.is_empty() && t.search.reusing && w.last_fixed != Bits::ZERO {
            t.search.first_region = (0..core.prev_regions.len())
                .find(|&i| {
                    let r = core.prev_regions.get(i);
                    r.branched.agrees(&r.value, &w.last_fixed, &w.last_value)
                })
                .unwrap_or(NO_INDEX);
        }
        let shared = &self.shared;
        let (own, rest) = self.workers.split_first_mut().expect("one worker at least");
        if self.helpers.is_empty() {
            core.work(shared, own, deadline, Some(&[]));
        } else {
            let mut jobs: heapless::Vec<_, MAX_THREADS> = rest
                .iter_mut()
                .map(|w| {
                    move || {
                        // The problem's new data, taken over on the helper's own thread.
                        core.sync_helper(w);
                        core.work(shared, w, deadline, None)
                    }
                })
                .collect();
            let leases: heapless::Vec<Lease<'_>, MAX_THREADS> = self
                .helpers
                .iter()
                .zip(jobs.iter_mut())
                // SAFETY: `leases` is dropped below (or while unwinding), never leaked.
                .map(|(h, job)| unsafe { h.lend(job) })
                .collect();
            core.work(shared, own, deadline, Some(&leases));
            // Waits until every helper is done with its job.
            drop(leases);
        }
        self.tree().search.stop
    }
}

impl Core {
    pub(super) fn root(&self) -> Node {
        Node {
            fixed: self.root_fixed,
            value: self.root_value,
            branched: Bits::ZERO,
            bound: f64::NEG_INFINITY,
            parent: u32::MAX,
            region: NO_REGION,
            seed: NO_SEED,
        }
    }

    /// Whether the deadline has passed or the search was cancelled.
    pub(super) fn expired(&self, deadline: Option<Instant>) -> bool {
        self.cancel.is_cancelled() || deadline.is_some_and(|d| Instant::now() >= d)
    }

    /// One worker's search loop: take a node, evaluate it without the lock, settle it; until
    /// the tree is explored or the search stops. The calling thread's worker (`leases`: the
    /// helpers' jobs) waits when nothing can be taken while a helper is busy, and starts the
    /// helpers whenever it leaves a node to take; a helper's worker returns instead of waiting
    /// (so that a helper is woken only when there is work to share, and never has to be woken
    /// for the search to end).
    pub(super) fn work(
        &self,
        shared: &Shared,
        w: &mut Worker,
        deadline: Option<Instant>,
        leases: Option<&[Lease<'_>]>,
    ) {
        let main = leases.is_some();
        let mut t = shared.lock();
        loop {
            match self.take(&mut t, w, deadline) {
                Take::Task(mut task) => {
                    t.search.busy += 1;
                    let spare =
                        !t.stack.is_empty() || t.search.regions_left(self.prev_regions.len());
                    if spare && t.search.waiting > 0 {
                        shared.idle.notify_one();
                    }
                    drop(t);
                    // Should `evaluate` panic, the guard ends the search (the other workers
                    // would otherwise wait for this one forever) and the panic goes on.
                    let guard = Busy(shared);
                    if let (true, Some(leases)) = (spare, leases) {
                        for lease in leases {
                            lease.start();
                        }
                    }
                    let outcome = self.evaluate(w, &mut task);
                    std::mem::forget(guard);
                    t = shared.lock();
                    t.search.busy -= 1;
                    self.settle(&mut t, w, &task, outcome);
                    if t.search.waiting > 0 {
                        shared.idle.notify_all();
                    }
                }
                Take::Wait if !main => return,
                Take::Wait => {
                    t.search.waiting += 1;
                    t = shared.idle.wait(t).unwrap_or_else(PoisonError::into_inner);
                    t.search.waiting -= 1;
                }
                Take::Done => {
                    if t.search.waiting > 0 {
                        shared.idle.notify_all();
                    }
                    return;
                }
            }
        }
    }
}
