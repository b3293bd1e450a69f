//! [`TelemetryTracker`]: what the bridge learns from the controller's telemetry samples (the
//! controller's counters, and its allocations per steady-state tick).

use shared_types::Telemetry;

use crate::runner::ControllerReport;

/// What the bridge learns from the controller's telemetry.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TelemetryTracker {
    /// The last sample.
    pub last: Option<Telemetry>,
    /// Samples received.
    pub samples: u64,
    /// Steady-state ticks seen (see [`TelemetryTracker::add`]).
    pub steady_ticks: u64,
    /// Allocations of those ticks.
    pub steady_allocations: u64,
    /// Largest allocations of one of those ticks.
    pub steady_max: u64,
}

impl TelemetryTracker {
    /// Takes one sample. A tick counts as a steady-state tick when the controller counted it in
    /// its steady-state total: the sample follows the previous one by exactly one tick and
    /// `allocations_total` grew by exactly `allocations_last_tick` (start-up ticks are not in the
    /// total).
    pub fn add(&mut self, t: Telemetry) {
        if let Some(prev) = self.last {
            let steady = t.ticks == prev.ticks + 1
                && t.allocations_total >= prev.allocations_total
                && t.allocations_total - prev.allocations_total == t.allocations_last_tick
                && t.allocations_max_tick >= t.allocations_last_tick;
            if steady {
                self.steady_ticks += 1;
                self.steady_allocations += t.allocations_last_tick;
                self.steady_max = self.steady_max.max(t.allocations_last_tick);
            }
        }
        self.last = Some(t);
        self.samples += 1;
    }

    /// The report for the run log: the last sample, and allocations per steady-state tick
    /// (largest: the controller's own `allocations_max_tick`, which covers ticks whose sample
    /// the bridge missed; mean over the ticks seen).
    pub fn report(&self) -> Option<ControllerReport> {
        let last = self.last?;
        let allocations = (self.steady_ticks > 0).then(|| {
            (
                last.allocations_max_tick.max(self.steady_max),
                self.steady_allocations as f64 / self.steady_ticks as f64,
            )
        });
        Some(ControllerReport {
            last,
            samples: self.samples,
            allocations,
        })
    }
}
