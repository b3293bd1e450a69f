//! `controller bench`: times the branch-and-bound on the MIQPs of whole runs, cold and warm.
//!
//! This is the `controller` binary's own analysis code, not part of the control library: it
//! uses the library (config, solver, instance files) like any other client and allocates freely.
//!
//! The options are those of `controller bench --help`.
//!
//! Each `DIR` is one scenario's `--dump-miqp` directory: its `tick_*.json` files
//! (`miqp-instance/1`, sorted by name) are the ticks, its file name is the scenario's name. The
//! solver settings are the `[solver]` section of `--config` (default `config/controller.toml`,
//! relative to the working directory) with the `--set controller.…` overrides: `rel_gap`,
//! `abs_gap`, `max_nodes`, `node_solver`, `threads`, and no deadline.
//!
//! Every instance is solved twice (set-up not timed; the time of a solve is
//! [`Report::solve_time`](miqp::Report::solve_time)): *cold*, by a fresh
//! [`BranchAndBound`](miqp::BranchAndBound) without candidate incumbents, and *warm*,
//! as the controller does it: one solver for the whole directory, given each tick's data through
//! its `update_*` methods (so it keeps what it learnt on the previous tick, such as the dense node
//! solver's root working set) and the file's `warm_start` candidates in their order. The node
//! solver is the config's `node_solver`.
//!
//! The table has one row per scenario and mode, then the rows over all scenarios (scenario
//! `(all)`): ticks, optimal ticks, solve time p50/p90/p99/max (ms), branch-and-bound nodes
//! p50/p90/max/mean, QP solves mean/max and the largest gap ([`stats::certified_gap`]: at most
//! `rel_gap` on every certified solve). Percentiles are nearest-rank
//! (`shared_types::stats::percentile`). Below it: mean warm nodes / mean cold nodes per scenario,
//! and the number of instances on which cold and warm disagree: a solution in one mode and not in
//! the other, or objectives further apart than `2 · max(abs_gap, rel_gap · |objective|)`.
//!
//! `--json OUT` writes a [`json::BenchReport`] (format [`FORMAT`]): the [`meta::Meta`] of the run
//! (commit, date, CPU, threads; no machine paths: the config is recorded as given when relative,
//! else by its file name, and scenarios by name), every solve of every tick and the summary rows.
//! `--baseline FILE` reads such a file (format [`FORMAT`] or [`FORMAT_V1`]) and prints, next to
//! each summary row, the ratio (this run / baseline) of the p50, p99 and max time and of the mean
//! nodes. `bench/tables.py` renders the documentation's performance tables from such a file.
//!
//! Inputs are all read and checked before the first solve, so a bad file fails at once; every
//! error names the file.
//!
//! Modules: [`run`] (reading the dumps and solving them), [`stats`] (summary rows, agreement,
//! percentiles), [`json`] (the records and the `--json` file), [`meta`] (the run's metadata),
//! [`compare`] (the baseline), [`table`] (the printed table).

pub mod compare;
pub mod json;
pub mod meta;
pub mod run;
pub mod stats;
pub mod table;

#[cfg(test)]
mod tests;

use std::fmt;
use std::path::{Path, PathBuf};

use controller::config::ConfigError;
use miqp::instance::InstanceError;
use miqp::{SetupError, UpdateError};

/// The `format` string of the `--json` output.
pub const FORMAT: &str = "miqp-bench/2";

/// The previous format (no `meta`, machine paths in `config` and the scenarios' `dir`), still
/// accepted by `--baseline`: its summary rows are the same.
pub const FORMAT_V1: &str = "miqp-bench/1";

/// The scenario name of the summary rows over all scenarios.
pub const ALL: &str = "(all)";

/// The default `--config`.
pub const DEFAULT_CONFIG: &str = "config/controller.toml";

/// What `controller bench` was asked to do.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchOptions {
    /// The dump directories, one per scenario, in the order given.
    pub dirs: Vec<PathBuf>,
    /// The controller file whose `[solver]` section sets the solver (`--config`), as given.
    pub config: PathBuf,
    /// Where to write the [`json::BenchReport`] (`--json`).
    pub json: Option<PathBuf>,
    /// A previous [`json::BenchReport`] to compare with (`--baseline`).
    pub baseline: Option<PathBuf>,
    /// Threads per solve instead of the config's `[solver] threads` (`--threads`, 1 to
    /// [`miqp::MAX_THREADS`]; 1 gives deterministic node counts).
    pub threads: Option<usize>,
    /// `--set controller.…` overrides of the `--config` file.
    pub overrides: Vec<controller::config::Override>,
}

/// Why `controller bench` could not run; every variant names the file or directory.
#[derive(Debug)]
pub enum BenchError {
    /// A dump directory is missing or cannot be listed.
    Dir {
        /// The directory.
        dir: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A dump directory holds no `tick_*.json` file.
    Empty(PathBuf),
    /// Two directories have the same file name (scenario names must be unique).
    DuplicateScenario {
        /// The name.
        name: String,
        /// The first directory.
        first: PathBuf,
        /// The second directory.
        second: PathBuf,
    },
    /// `--config` is not a valid controller file.
    Config(ConfigError),
    /// An instance file is unreadable or invalid.
    Instance(InstanceError),
    /// The solver refused an instance.
    Setup {
        /// The instance file.
        file: PathBuf,
        /// Why.
        error: SetupError,
    },
    /// The instance's objective floor, difference boxes, `branch_last` or tick shift do not fit
    /// its problem.
    Hints {
        /// The instance file.
        file: PathBuf,
        /// Why.
        error: UpdateError,
    },
    /// The `--baseline` file is unreadable or not a bench report.
    Baseline {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Writing the `--json` output failed.
    Write {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl fmt::Display for BenchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BenchError::Dir { dir, message } => write!(f, "{}: {message}", dir.display()),
            BenchError::Empty(dir) => write!(f, "{}: no tick_*.json files", dir.display()),
            BenchError::DuplicateScenario {
                name,
                first,
                second,
            } => write!(
                f,
                "{} and {} are both scenario `{name}` (directory names must differ)",
                first.display(),
                second.display()
            ),
            BenchError::Config(e) => write!(f, "{e}"),
            BenchError::Instance(e) => write!(f, "{e}"),
            BenchError::Setup { file, error } => write!(f, "{}: {error}", file.display()),
            BenchError::Hints { file, error } => {
                write!(f, "{}: {error}", file.display())
            }
            BenchError::Baseline { file, message } => {
                write!(f, "{}: not a usable baseline: {message}", file.display())
            }
            BenchError::Write { file, message } => write!(f, "{}: {message}", file.display()),
        }
    }
}

impl std::error::Error for BenchError {}

/// Fails early when `--json`'s directory does not exist (before hours of solving).
fn check_output(out: &Path) -> Result<(), BenchError> {
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
    if parent.is_some_and(|p| !p.is_dir()) {
        return Err(BenchError::Write {
            file: out.to_path_buf(),
            message: "its directory does not exist".to_string(),
        });
    }
    Ok(())
}

/// `controller bench`: checks the baseline and the output directory, runs, prints the table to
/// stdout and writes `--json`. Returns the number of disagreements.
pub fn main(opts: &BenchOptions) -> Result<usize, BenchError> {
    let baseline = opts
        .baseline
        .as_deref()
        .map(compare::read_baseline)
        .transpose()?;
    if let Some(out) = &opts.json {
        check_output(out)?;
    }
    let r = run::run(opts)?;
    print!("{}", table::table(&r, baseline.as_deref()));
    if let Some(out) = &opts.json {
        json::write_json(out, &r)?;
        println!("wrote {}", out.display());
    }
    Ok(r.disagreements)
}
