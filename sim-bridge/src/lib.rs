//! The robot side of the walking controller: a simulator standing in for the robot, the plan
//! executor, scenarios, and the outputs of a run (docs/design.md for the processes,
//! docs/simulator.md for the robot model, docs/outputs.md for the output files).
//!
//! - [`body`]: the backend seam the loops drive (the reduced model, or MuJoCo).
//! - [`simulator`]: cart-table robot at 1 kHz with real feet, contacts, pushes and falls.
//! - [`executor`]: plan → CoP command (with the low-level DCM feedback), contact events, swing targets.
//! - [`scenario`]: the scenario TOML files.
//! - [`runner`]: the lockstep and realtime loops, the [`PlanSource`] trait (lockstep) and the
//!   [`RealtimeLink`] trait (realtime) the controller plugs into.
//! - [`report`]: `summary.json`, `log.csv`, `plans.csv` and the plots.
//! - [`in_process`]: the controller running in this process (lockstep only, deterministic).
//! - [`progress`]: the progress line of a run on a terminal.
//! - [`coprocess`]: the controller as another process over iceoryx2 (the default), started as a
//!   child or attached to.
//! - [`sweep`]: `sim-bridge sweep`, the robustness sweep (pushes and walks, in process) and the
//!   capturability bound it is measured against.
//! - [`stress`]: `sim-bridge stress`, realtime co-process runs under a matrix of faults, and
//!   `sim-bridge soak`, a long lockstep run of seeded random pushes and commands.
//!
//! [`run_scenario`] ties them together for a lockstep source.

use std::path::Path;

pub mod body;
pub mod coprocess;
pub mod executor;
pub mod in_process;
#[cfg(feature = "mujoco")]
pub mod mujoco;
pub mod progress;
pub mod recording;
pub mod report;
pub mod runner;
pub mod scenario;
pub mod simulator;
pub mod stress;
pub mod sweep;

#[cfg(test)]
mod test_support;

pub use report::Summary;
pub use runner::{PlanSource, PlanSourceError, RealtimeLink, RunError};
pub use scenario::Scenario;

/// Runs `scenario` in lockstep against `source` and writes `summary.json`, `log.csv`,
/// `plans.csv`, `top_view.png` and `timeseries.png` (the plots with the `plots` feature) into
/// `out_dir` (created if needed). A fall is a result, not an error.
pub fn run_scenario(
    scenario: &Scenario,
    source: &mut dyn PlanSource,
    out_dir: &Path,
) -> Result<Summary, RunError> {
    let log = runner::run_lockstep(scenario, source)?;
    let summary = report::summarize(&scenario.name, &log);
    report::write_all(out_dir, &log, &summary)?;
    Ok(summary)
}
