//! Settling an evaluated node under the lock: closing it as a region, or branching on its
//! first fractional binary; and the open nodes recorded as regions when the search stops.

use super::evaluate::Outcome;
use super::nodes::{HintFrom, Node, NO_SEED};
use super::take::Task;
use super::{Core, Stop, Tree, Worker, NO_INDEX, NO_REGION};
use crate::Bits;

impl Core {
    /// Applies an evaluated node's outcome to the tree (under the lock).
    pub(super) fn settle(&self, t: &mut Tree, w: &mut Worker, task: &Task, outcome: Outcome) {
        w.counts.drain_into(&mut t.search.report);
        if task.save_root {
            if let Some(d) = &w.dual {
                t.root_ws.clear();
                t.root_ws.extend_from_slice(d.working_set());
                t.root_x.copy_from_slice(d.x());
            }
        }
        let node = &task.node;
        match outcome {
            Outcome::Close {
                bound,
                from,
                as_taken,
                uncertain,
            } => {
                if let Some(b) = bound {
                    t.search.closed_bound = t.search.closed_bound.min(b);
                }
                t.search.uncertain |= uncertain;
                let closed = if as_taken { &task.region_node } else { node };
                self.close(t, w, closed, from);
            }
            Outcome::Branch {
                k,
                one_first,
                bound,
            } => {
                // Another worker's incumbent may prune it now.
                if t.search.incumbent < task.incumbent
                    && bound >= self.threshold(t.search.incumbent)
                {
                    t.search.closed_bound = t.search.closed_bound.min(bound);
                    self.close(t, w, node, HintFrom::Solved);
                } else {
                    self.branch(t, w, node, k, one_first, bound, task.seq);
                }
            }
            Outcome::Leaf {
                bound,
                objective,
                from,
                uncertain,
            } => {
                t.search.uncertain |= uncertain;
                t.search.closed_bound = t.search.closed_bound.min(bound);
                self.offer_incumbent(t, w, objective);
                self.close(t, w, node, from);
            }
            Outcome::Interrupted => {
                self.hand_back(t, w, task.region_node, task.inherited);
                // (Another worker may have stopped the search first, at the node limit.)
                if t.search.stop == Stop::None {
                    t.search.stop = Stop::Time;
                }
            }
            Outcome::RootFailure => {
                t.search.uncertain = true;
                t.search.closed_bound = t.search.closed_bound.min(node.bound);
                self.close(t, w, node, HintFrom::Nothing);
                t.search.stop = Stop::RootFailure;
            }
        }
    }

    /// Records `node` as a closed (or open, at a stop) region of this search, with its hint and
    /// centre.
    pub(super) fn close(&self, t: &mut Tree, w: &Worker, node: &Node, from: HintFrom) {
        let centre_vars = &self.centre_vars[..];
        match from {
            HintFrom::Region(i) => {
                // Same origin: the region's own branching decisions are unchanged.
                t.regions.push_from(&self.prev_regions, i);
            }
            HintFrom::Taken => t.regions.push(
                node.branched,
                node.value,
                Some((&w.ws[..w.ws_len], &w.mu[..w.ws_len])),
                Some((centre_vars, &w.x)),
            ),
            HintFrom::Solved => match &w.dual {
                Some(d) if w.x_from_dual => {
                    let (_, mus) = d.working_state();
                    t.regions.push(
                        node.branched,
                        node.value,
                        Some((d.working_set(), mus)),
                        Some((centre_vars, d.x())),
                    );
                }
                _ => t.regions.push(node.branched, node.value, None, None),
            },
            HintFrom::Nothing => t.regions.push(node.branched, node.value, None, None),
        }
    }

    /// The first free binary whose relaxed value (the worker's last QP) is farther than
    /// `int_tol` from 0 and 1 (lowest index first: the model orders binaries by time; a
    /// tie-break is not needed because the first one wins), those of `branch_last` after all
    /// others, with whether the child `= 1` is nearer.
    pub(super) fn fractional(&self, w: &Worker, fixed: &Bits) -> Option<(usize, bool)> {
        let x = w.node_x();
        // The binaries of `branch_last` only when every other one is integral.
        for last in [false, true] {
            for (k, &j) in self.binaries.iter().enumerate() {
                if fixed.get(k) || self.branch_last.get(k) != last {
                    continue;
                }
                let v = x[j];
                if !v.is_finite() {
                    return Some((k, false));
                }
                if (v - v.round()).abs() > self.settings.int_tol {
                    return Some((k, v >= 0.5));
                }
            }
        }
        None
    }

    /// Pushes the two children of `node` (solved as number `seq` by `w`) on binary `k`, the
    /// nearer one last (explored first), each with a copy of `w`'s working set and minimiser.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn branch(
        &self,
        t: &mut Tree,
        w: &Worker,
        node: &Node,
        k: usize,
        one_first: bool,
        bound: f64,
        seq: u32,
    ) {
        for v in [!one_first, one_first] {
            let mut child = *node;
            child.fixed.set(k, true);
            child.value.set(k, v);
            child.branched.set(k, true);
            child.bound = bound;
            child.parent = seq;
            child.region = NO_REGION;
            // The node was propagated just before its QP (nothing propagates in between).
            child.seed = if self.settings.propagation && w.prop.complete() && k < NO_SEED as usize {
                k as u16
            } else {
                NO_SEED
            };
            let i = t.stack.len();
            if i < t.cap {
                let n = self.n;
                t.x_pool[i * n..(i + 1) * n].copy_from_slice(w.node_x());
                let len = match &w.dual {
                    Some(d) if w.x_from_dual => {
                        let ws = d.working_set();
                        let (sides, mus) = d.working_state();
                        t.ws_pool[i * n..i * n + ws.len()].copy_from_slice(ws);
                        t.side_pool[i * n..i * n + ws.len()].copy_from_slice(sides);
                        t.mu_pool[i * n..i * n + ws.len()].copy_from_slice(mus);
                        ws.len()
                    }
                    _ => 0,
                };
                t.ws_len[i] = len;
            }
            if !t.push(child) {
                // Cannot happen (see `Tree::cap`: `take` keeps room for one dive per busy
                // worker); stay correct if it does.
                t.search.uncertain = true;
                t.regions.lose();
                t.search.closed_bound = t.search.closed_bound.min(bound);
            }
        }
    }

    /// After a stop: the open nodes and the regions of the previous search not taken yet are
    /// regions of this search too (open ones).
    pub(super) fn close_open(&self, t: &mut Tree) {
        for i in 0..t.stack.len() {
            let node = t.stack[i];
            let len = t.ws_len[i];
            let n = self.n;
            t.regions.push(
                node.branched,
                node.value,
                Some((
                    &t.ws_pool[i * n..i * n + len],
                    &t.mu_pool[i * n..i * n + len],
                )),
                Some((&self.centre_vars, &t.x_pool[i * n..(i + 1) * n])),
            );
        }
        if t.search.reusing {
            let first = t.search.first_region;
            if first != NO_INDEX {
                t.regions.push_from(&self.prev_regions, first);
            }
            for i in t.search.next_region..self.prev_regions.len() {
                if i != t.search.skip_region && i != first {
                    t.regions.push_from(&self.prev_regions, i);
                }
            }
        }
    }
}
