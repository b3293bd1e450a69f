//! The tree and its open nodes: a [`Node`], the state of one search ([`Search`]), the stack of
//! open nodes with their warm-start copies ([`Tree`]) and the lock the workers share it by.

use std::sync::{Condvar, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use super::{Regions, MAX_HINT_ENTRIES, MAX_REGIONS, NO_INDEX};
use crate::{Bits, Report, Status, NODE_STACK_CAPACITY};

/// One open node: which binaries are fixed, to what, and the bound inherited from its parent.
#[derive(Clone, Copy, Debug)]
pub(super) struct Node {
    pub(super) fixed: Bits,
    pub(super) value: Bits,
    /// The binaries fixed by branching (a subset of `fixed`: the region of the node, `regions.rs`).
    pub(super) branched: Bits,
    pub(super) bound: f64,
    /// Sequence number of the node solve that created this node (its parent).
    pub(super) parent: u32,
    /// Index of the previous search's region this node is, or [`NO_REGION`].
    pub(super) region: u32,
    /// The binary branched on to make this node, when its parent's propagation was complete
    /// (`propagate.rs`: the node is then propagated from that binary only), else [`NO_SEED`].
    pub(super) seed: u16,
}

/// `Node::seed` of a node that needs a full propagation.
pub(super) const NO_SEED: u16 = u16::MAX;

/// What a closed region keeps as its hint for the next solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum HintFrom {
    Nothing,
    /// The copy the worker took with the node (the parent's working set and multipliers).
    Taken,
    /// The hint of this region of the previous search, carried on.
    Region(usize),
    /// The node QP the worker just solved (if its dense solver solved it).
    Solved,
}

/// Why the search stopped early.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Stop {
    None,
    Time,
    Nodes,
    RootFailure,
    /// A worker panicked while evaluating a node (the panic is raised again by the solve).
    Failed,
}

/// Mutable state of one solve (in the [`Tree`]).
pub(super) struct Search {
    pub(super) incumbent: f64,
    /// Smallest bound of every subtree closed without an incumbent improvement (pruned by bound,
    /// integral relaxation, failed leaf).
    pub(super) closed_bound: f64,
    /// Some leaf failed numerically (or a node could not be stored).
    pub(super) uncertain: bool,
    /// The search started from the previous search's regions; the next one not yet taken.
    pub(super) reusing: bool,
    pub(super) next_region: usize,
    /// The region taken before the others (the one holding the last candidate, which the
    /// calling thread's dense solver can continue from), until taken; and, once taken, the
    /// index `next_region` skips.
    pub(super) first_region: usize,
    pub(super) skip_region: usize,
    /// A region of the previous search was taken and handed back unexplored at a stop (recorded
    /// as an open region of this search; its bound is unknown).
    pub(super) region_handed_back: bool,
    pub(super) stop: Stop,
    /// Workers evaluating a node now, and workers waiting for one of them.
    pub(super) busy: usize,
    pub(super) waiting: usize,
    pub(super) report: Report,
}

impl Search {
    /// Whether some region of the previous search (of `count`) has not been taken yet.
    pub(super) fn regions_left(&self, count: usize) -> bool {
        self.reusing && (self.first_region != NO_INDEX || self.cursor() < count)
    }

    /// The next region in order, past the one taken first.
    pub(super) fn cursor(&self) -> usize {
        if self.next_region == self.skip_region {
            self.next_region + 1
        } else {
            self.next_region
        }
    }

    pub(super) fn new(reusing: bool) -> Self {
        Search {
            incumbent: f64::INFINITY,
            closed_bound: f64::INFINITY,
            uncertain: false,
            reusing,
            next_region: 0,
            first_region: NO_INDEX,
            skip_region: NO_INDEX,
            region_handed_back: false,
            stop: Stop::None,
            busy: 0,
            waiting: 0,
            report: Report {
                status: Status::Error,
                objective: f64::INFINITY,
                bound: f64::NEG_INFINITY,
                gap: f64::INFINITY,
                nodes: 0,
                qp_solves: 0,
                qp_iterations: 0,
                propagated_prunes: 0,
                floor_prunes: 0,
                reused_leaves: 0,
                reuse_prunes: 0,
                prox_iterations: 0,
                dual_retries: 0,
                dual_cuts: 0,
                indifferent_fixings: 0,
                qp_failures: 0,
                clarabel_solves: 0,
                dual_failures: 0,
                dual_infeasible: 0,
                inexact_leaves: 0,
                candidates_accepted: 0,
                helper_nodes: 0,
                solve_time: Duration::ZERO,
            },
        }
    }
}

/// The search state the workers share (see the module docs).
pub(super) struct Tree {
    /// The open nodes, at most `cap` (reserved at set-up: [`NODE_STACK_CAPACITY`] on one
    /// thread, and room for one dive per thread plus one on more, `(threads + 1)·(nb + 2)`,
    /// when that is larger; pushing past it is refused, never a reallocation).
    pub(super) stack: Vec<Node>,
    pub(super) cap: usize,
    /// Per stack position: the working set and minimiser of the parent of the node stored there.
    pub(super) ws_pool: Vec<usize>,
    pub(super) side_pool: Vec<i8>,
    pub(super) mu_pool: Vec<f64>,
    pub(super) ws_len: Vec<usize>,
    pub(super) x_pool: Vec<f64>,
    /// The regions this search closes (the next solve's `Core::prev_regions`).
    pub(super) regions: Regions,
    pub(super) best_x: Vec<f64>,
    /// The root's working set and minimiser of the last solve (warm start of the next one).
    pub(super) root_ws: Vec<usize>,
    pub(super) root_x: Vec<f64>,
    /// Sequence number of the last node solve handed out.
    pub(super) seq: u32,
    pub(super) search: Search,
}

impl Tree {
    /// An empty tree for a search on `threads` threads over `nb` binaries and `n` variables,
    /// its carried regions keeping `nc` centre values: the stack's capacity is reserved here
    /// ([`NODE_STACK_CAPACITY`] on one thread, room for one dive per thread plus one on more).
    pub(super) fn new(threads: usize, nb: usize, n: usize, nc: usize) -> Self {
        let cap = if threads == 1 {
            NODE_STACK_CAPACITY
        } else {
            NODE_STACK_CAPACITY.max((threads + 1) * (nb + 2))
        };
        Tree {
            stack: Vec::with_capacity(cap),
            cap,
            ws_pool: vec![0; cap * n],
            side_pool: vec![0; cap * n],
            mu_pool: vec![0.0; cap * n],
            ws_len: vec![0; cap],
            x_pool: vec![0.0; cap * n],
            regions: Regions::new(MAX_REGIONS, MAX_HINT_ENTRIES, nc),
            best_x: vec![f64::NAN; n],
            root_ws: Vec::with_capacity(n),
            root_x: vec![0.0; n],
            seq: 0,
            search: Search::new(false),
        }
    }

    /// Pushes an open node unless the stack is full (false).
    pub(super) fn push(&mut self, node: Node) -> bool {
        if self.stack.len() < self.cap {
            self.stack.push(node);
            true
        } else {
            false
        }
    }
}

/// The tree and the condition variable idle workers wait on.
pub(super) struct Shared {
    pub(super) tree: Mutex<Tree>,
    pub(super) idle: Condvar,
}

impl Shared {
    pub(super) fn lock(&self) -> MutexGuard<'_, Tree> {
        // A panic while the lock is held fails the solve (the lease's drop raises a helper's
        // again); the next solve resets every field it reads.
        self.tree.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Armed while a worker evaluates a node without the lock; dropped only by a panic inside the
/// evaluation (`Core::work` forgets it otherwise): the node is lost, so the search stops, with
/// an incomplete tree and no proof, and the waiting workers are woken.
pub(super) struct Busy<'a>(pub(super) &'a Shared);

impl Drop for Busy<'_> {
    fn drop(&mut self) {
        let mut t = self.0.lock();
        t.search.busy -= 1;
        t.search.uncertain = true;
        t.search.stop = Stop::Failed;
        t.regions.lose();
        drop(t);
        self.0.idle.notify_all();
    }
}
