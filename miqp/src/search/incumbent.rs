//! The incumbent, the pruning threshold and gap, and the report of a finished solve.

use std::sync::atomic::Ordering;
use std::time::Instant;

use super::{Core, Stop, Tree, Worker};
use crate::{Report, Status};

/// Guard in the relative gap's denominator.
pub(super) const GAP_EPS: f64 = 1e-10;

impl Core {
    pub(super) fn objective(&self, x: &[f64]) -> f64 {
        let mut v = self.r;
        for j in 0..self.n {
            for k in self.p.colptr[j]..self.p.colptr[j + 1] {
                let i = self.p.rowval[k];
                let p = self.p.nzval[k];
                v += if i == j {
                    0.5 * p * x[i] * x[i]
                } else {
                    p * x[i] * x[j]
                };
            }
            v += self.q[j] * x[j];
        }
        v
    }

    /// Copies the worker's QP solution with rounded binaries into its `work_x`; returns its
    /// objective.
    pub(super) fn round_into_work(&self, w: &mut Worker) -> f64 {
        let x = match &w.dual {
            Some(d) if w.x_from_dual => d.x(),
            _ => w.qp.x(),
        };
        w.work_x.copy_from_slice(x);
        for &j in &self.binaries {
            w.work_x[j] = if w.work_x[j] >= 0.5 { 1.0 } else { 0.0 };
        }
        self.objective(&w.work_x)
    }

    /// Offers the worker's `work_x` (objective `obj`) as incumbent; true if accepted.
    pub(super) fn offer_incumbent(&self, t: &mut Tree, w: &Worker, obj: f64) -> bool {
        if obj < t.search.incumbent {
            t.search.incumbent = obj;
            self.live_incumbent.store(obj.to_bits(), Ordering::Relaxed);
            self.live
                .store((self.threshold(obj) - self.r).to_bits(), Ordering::Relaxed);
            t.best_x.copy_from_slice(&w.work_x);
            true
        } else {
            false
        }
    }

    /// The gap allowed at objective value `v`: max(abs_gap, rel_gap · |v|).
    pub(super) fn gap_tolerance(&self, v: f64) -> f64 {
        self.settings.abs_gap.max(self.settings.rel_gap * v.abs())
    }

    /// The pruning threshold of the better of `incumbent` (a worker's snapshot) and the current
    /// one, which another worker may have improved since.
    pub(super) fn live_threshold(&self, incumbent: f64) -> f64 {
        let live = f64::from_bits(self.live_incumbent.load(Ordering::Relaxed));
        self.threshold(incumbent.min(live))
    }

    pub(super) fn threshold(&self, incumbent: f64) -> f64 {
        if incumbent.is_finite() {
            incumbent
                - self
                    .settings
                    .abs_gap
                    .max(self.settings.rel_gap * incumbent.abs())
        } else {
            f64::INFINITY
        }
    }

    pub(super) fn finish(&self, t: &mut Tree, stop: Stop, start: Instant) -> Report {
        let s = &mut t.search;
        let mut open = t
            .stack
            .iter()
            .fold(f64::INFINITY, |acc, node| acc.min(node.bound));
        if s.region_handed_back || s.regions_left(self.prev_regions.len()) {
            // Regions of the previous search not looked at: nothing is known about them.
            open = f64::NEG_INFINITY;
        }
        t.stack.clear();
        let has_inc = s.incumbent.is_finite();
        let bound = s.incumbent.min(s.closed_bound).min(open);
        let tol = self
            .settings
            .abs_gap
            .max(self.settings.rel_gap * s.incumbent.abs());
        let certified = has_inc && !s.uncertain && s.incumbent - bound <= tol;
        let status = match stop {
            Stop::None => match (has_inc, s.uncertain) {
                (true, false) if certified => Status::Optimal,
                (true, false) => Status::Feasible,
                (true, true) => Status::Feasible,
                (false, false) => Status::Infeasible,
                (false, true) => Status::Error,
            },
            Stop::Time | Stop::Nodes if certified => Status::Optimal,
            _ if has_inc => Status::Feasible,
            Stop::Time => Status::TimeLimit,
            Stop::Nodes => Status::NodeLimit,
            Stop::RootFailure | Stop::Failed => Status::Error,
        };
        let r = &mut s.report;
        r.status = status;
        r.objective = s.incumbent;
        r.bound = if status == Status::Optimal {
            bound.min(s.incumbent)
        } else {
            bound
        };
        r.gap = if has_inc {
            ((s.incumbent - r.bound) / s.incumbent.abs().max(GAP_EPS)).max(0.0)
        } else {
            f64::INFINITY
        };
        r.solve_time = start.elapsed();
        *r
    }
}
