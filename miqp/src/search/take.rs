//! Node selection: which open node (or carried region) a worker takes next, with its warm
//! start, and how a node taken but not explored goes back.

use std::time::Instant;

use super::nodes::{HintFrom, Node, NO_SEED};
use super::{Core, Stop, Tree, Worker, NO_INDEX, NO_REGION};
use crate::Bits;

/// What `Core::take` found for a worker (returned by value once per node, never stored;
/// boxing the task would allocate).
#[allow(clippy::large_enum_variant)]
pub(super) enum Take {
    Task(Task),
    /// Nothing to take now, but another worker is busy (it may branch).
    Wait,
    /// The search is over (explored, or stopped).
    Done,
}

/// A node handed to a worker.
pub(super) struct Task {
    /// The node, propagated by `evaluate`.
    pub(super) node: Node,
    /// The node as taken (its region: what is closed when its carried bound prunes it).
    pub(super) region_node: Node,
    pub(super) inherited: HintFrom,
    pub(super) is_root: bool,
    /// The incumbent when the node was taken.
    pub(super) incumbent: f64,
    /// Sequence number of the node's solve (the `parent` of its children).
    pub(super) seq: u32,
    /// The node's QP was the root's, solved by the dense solver: its working set and minimiser
    /// become the next root's warm start.
    pub(super) save_root: bool,
}

impl Core {
    /// Picks the next node for `w` and copies its warm start into it; closes the nodes that
    /// need no QP on the way (bound, conflicting region).
    ///
    /// Best-bound backtracking: once a dive has ended (no open node is a child of the node `w`
    /// solved last) and an incumbent exists, the next dive starts from the open node with the
    /// lowest bound (the most recent of equal ones) instead of the deepest open sibling.
    /// Depth-first search finds the incumbents from which the proof prunes late when the first
    /// dive ends far from the optimum (the optimum can come from the second child of a node
    /// near the root, after several worse incumbents); on the benchmark problems best-bound
    /// backtracking gives fewer nodes and active-set iterations, cold and warm, and halves the
    /// largest trees.
    pub(super) fn take(&self, t: &mut Tree, w: &mut Worker, deadline: Option<Instant>) -> Take {
        let nb = self.binaries.len();
        loop {
            if t.search.stop != Stop::None {
                return Take::Done;
            }
            let len = t.stack.len();
            let (node, slot) = if len > 0 {
                let Some(i) = self.pick_open(t, w) else {
                    return Take::Wait;
                };
                Self::move_to_top(t, i, self.n);
                let node = t.stack.pop().expect("a node was found");
                (node, len - 1)
            } else if t.search.regions_left(self.prev_regions.len())
                && (t.search.busy == 0 || len + (t.search.busy + 1) * (nb + 2) <= t.cap)
            {
                match self.take_region(t, w) {
                    Some(node) => (node, NO_INDEX),
                    None => continue,
                }
            } else if t.search.busy > 0 {
                return Take::Wait;
            } else {
                return Take::Done;
            };
            // A carried region without decisions is the whole problem: solved as the root (from
            // the last root's working set, which it then replaces).
            let is_root = if t.search.reusing {
                node.branched == Bits::ZERO
            } else {
                t.search.report.nodes == 0
            };
            let inherited = self.inherit(t, w, &node, slot, is_root);
            if node.bound >= self.threshold(t.search.incumbent) {
                t.search.closed_bound = t.search.closed_bound.min(node.bound);
                self.close(t, w, &node, inherited);
                continue;
            }
            if t.search.report.nodes >= self.settings.max_nodes {
                self.hand_back(t, w, node, inherited);
                t.search.stop = Stop::Nodes;
                return Take::Done;
            }
            if self.expired(deadline) {
                self.hand_back(t, w, node, inherited);
                t.search.stop = Stop::Time;
                return Take::Done;
            }
            t.search.report.nodes += 1;
            t.search.report.helper_nodes += u32::from(w.helper);
            if is_root {
                w.ws_len = t.root_ws.len();
                w.ws[..w.ws_len].copy_from_slice(&t.root_ws);
                w.x.copy_from_slice(&t.root_x);
            }
            t.seq = t.seq.wrapping_add(1);
            return Take::Task(Task {
                node,
                region_node: node,
                inherited,
                is_root,
                incumbent: t.search.incumbent,
                seq: t.seq,
                save_root: false,
            });
        }
    }

    /// The stack position of the open node `w` takes (the stack is not empty): a child of the
    /// node it solved last, else the start of a new dive; `None` when it must wait for the busy
    /// workers.
    fn pick_open(&self, t: &Tree, w: &Worker) -> Option<usize> {
        let nb = self.binaries.len();
        let len = t.stack.len();
        // Its own dive first: the children of the node it solved last.
        if let Some(i) = (0..len).rev().find(|&i| t.stack[i].parent == w.seq) {
            return Some(i);
        }
        // A new dive from the open node with the lowest bound (the most recent of equal ones),
        // while one more dive per busy worker fits in the stack (each keeps at most one open
        // node per depth plus the two children just made); else depth-first, or wait for the
        // busy ones.
        let room = len + (t.search.busy + 1) * (nb + 2) <= t.cap;
        if !room && t.search.busy > 0 {
            return None;
        }
        if t.search.incumbent.is_finite() && room {
            let mut best = len - 1;
            for i in (0..len - 1).rev() {
                if t.stack[i].bound < t.stack[best].bound {
                    best = i;
                }
            }
            Some(best)
        } else {
            Some(len - 1)
        }
    }

    /// The next region of the previous search as a node; `None` when it is empty under this
    /// solve's variable bounds (then closed here).
    fn take_region(&self, t: &mut Tree, w: &Worker) -> Option<Node> {
        let nb = self.binaries.len();
        let i = if t.search.first_region != NO_INDEX {
            let i = std::mem::replace(&mut t.search.first_region, NO_INDEX);
            t.search.skip_region = i;
            i
        } else {
            let i = t.search.cursor();
            t.search.next_region = i + 1;
            i
        };
        t.search.report.reused_leaves += 1;
        let r = *self.prev_regions.get(i);
        let mut node = Node {
            branched: r.branched,
            region: i as u32,
            seed: NO_SEED,
            ..self.root()
        };
        let mut conflict = false;
        for k in 0..nb {
            if r.branched.get(k) {
                if node.fixed.get(k) && node.value.get(k) != r.value.get(k) {
                    conflict = true;
                }
                node.fixed.set(k, true);
                node.value.set(k, r.value.get(k));
            }
        }
        if conflict {
            // Empty under this solve's variable bounds.
            t.search.report.propagated_prunes += 1;
            self.close(t, w, &node, HintFrom::Region(i));
            return None;
        }
        Some(node)
    }

    /// What the node taken from stack position `slot` (or a region: [`NO_INDEX`]) can hand on
    /// as a hint without a QP of its own; the warm start kept with a stack node is copied into
    /// `w`.
    fn inherit(
        &self,
        t: &Tree,
        w: &mut Worker,
        node: &Node,
        slot: usize,
        is_root: bool,
    ) -> HintFrom {
        if node.region != NO_REGION {
            HintFrom::Region(node.region as usize)
        } else if slot != NO_INDEX && !is_root {
            let n = self.n;
            let len = t.ws_len[slot];
            w.ws_len = len;
            w.ws[..len].copy_from_slice(&t.ws_pool[slot * n..slot * n + len]);
            w.side[..len].copy_from_slice(&t.side_pool[slot * n..slot * n + len]);
            w.mu[..len].copy_from_slice(&t.mu_pool[slot * n..slot * n + len]);
            w.x.copy_from_slice(&t.x_pool[slot * n..(slot + 1) * n]);
            HintFrom::Taken
        } else {
            HintFrom::Nothing
        }
    }

    /// Moves the node at stack position `i` to the top, with the copy kept at its position; the
    /// others keep their order.
    pub(super) fn move_to_top(t: &mut Tree, i: usize, n: usize) {
        let top = t.stack.len() - 1;
        if i == top {
            return;
        }
        let node = t.stack.remove(i);
        t.stack.push(node);
        let range = i * n..(top + 1) * n;
        t.x_pool[range.clone()].rotate_left(n);
        t.ws_pool[range.clone()].rotate_left(n);
        t.side_pool[range.clone()].rotate_left(n);
        t.mu_pool[range].rotate_left(n);
        t.ws_len[i..=top].rotate_left(1);
    }

    /// Puts a node taken but not explored back when the search stops: a region of the previous
    /// search is recorded as an open region of this search (its bound unknown), any other node
    /// goes back on the stack with the warm start taken with it.
    pub(super) fn hand_back(&self, t: &mut Tree, w: &Worker, node: Node, taken: HintFrom) {
        if node.region != NO_REGION {
            t.search.report.reused_leaves -= 1;
            t.search.region_handed_back = true;
            t.regions
                .push_from(&self.prev_regions, node.region as usize);
            return;
        }
        let i = t.stack.len();
        if i < t.cap {
            let n = self.n;
            let len = if taken == HintFrom::Taken {
                w.ws_len
            } else {
                0
            };
            t.ws_pool[i * n..i * n + len].copy_from_slice(&w.ws[..len]);
            t.side_pool[i * n..i * n + len].copy_from_slice(&w.side[..len]);
            t.mu_pool[i * n..i * n + len].copy_from_slice(&w.mu[..len]);
            t.ws_len[i] = len;
            t.x_pool[i * n..(i + 1) * n].copy_from_slice(&w.x);
        }
        if !t.push(node) {
            t.search.uncertain = true;
            t.regions.lose();
        }
    }
}
