//! Run outputs: the summary (numbers a script or a test reads), `log.csv`, `plans.csv`,
//! `summary.json` and the two plots `top_view.png` and `timeseries.png` (with the `plots`
//! feature, on by default; see [`PLOTS`]).
//!
//! This module owns every statistic of a run and the output formats (docs/outputs.md): the
//! summary and its statistics in `summary`, the CSV logs in `csv`, the plots in `plots`.
//! Percentiles are nearest-rank ([`shared_types::stats::percentile`]): the smallest sample with at
//! least p % of the samples at or below it.

use std::path::Path;

use crate::runner::{RunError, RunLog};

mod csv;
#[cfg(feature = "plots")]
mod plots;
mod summary;

pub use csv::{write_csv, write_plans_csv};
#[cfg(feature = "plots")]
pub use plots::{plot_timeseries, plot_top_view};
pub use summary::{
    ipc_us, summarize, AllocStats, ControllerCounters, ControllerExit, FootstepRecord,
    LatencyStats, MeanMax, NodeStats, RealtimeSummary, SolveStats, Summary, UNAVOIDABLE_SLACK_M,
};

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |error| RunError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// Whether this build draws the PNG plots (the `plots` feature). A bridge built without it (the
/// robot-side build, docs/cross-build.md) writes the JSON and CSV outputs only.
pub const PLOTS: bool = cfg!(feature = "plots");

/// Writes `summary.json`.
pub fn write_summary(path: &Path, summary: &Summary) -> Result<(), RunError> {
    let text = serde_json::to_string_pretty(summary).expect("a summary always serialises");
    std::fs::write(path, text + "\n").map_err(io_err(path))
}

/// Writes all outputs of a run into `dir` (created if needed): the plots only with [`PLOTS`].
pub fn write_all(dir: &Path, log: &RunLog, summary: &Summary) -> Result<(), RunError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    write_csv(&dir.join("log.csv"), log)?;
    write_plans_csv(&dir.join("plans.csv"), log)?;
    write_summary(&dir.join("summary.json"), summary)?;
    #[cfg(feature = "plots")]
    write_plots(dir, log, summary)?;
    Ok(())
}

/// Writes `top_view.png` and `timeseries.png`.
#[cfg(feature = "plots")]
fn write_plots(dir: &Path, log: &RunLog, summary: &Summary) -> Result<(), RunError> {
    let title = format!(
        "{}: {}, {} step{}",
        summary.scenario,
        match summary.fall_time_s {
            Some(t) => format!("fell at {t:.3} s"),
            None => "no fall".to_string(),
        },
        summary.steps,
        if summary.steps == 1 { "" } else { "s" }
    );
    let top = dir.join("top_view.png");
    plot_top_view(&top, log, &title).map_err(|e| RunError::Plot {
        path: top.clone(),
        message: e.to_string(),
    })?;
    let ts = dir.join("timeseries.png");
    plot_timeseries(&ts, log, &title).map_err(|e| RunError::Plot {
        path: ts.clone(),
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests;
