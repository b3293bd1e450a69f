//! `sim-bridge sweep`: the robustness sweep (docs/robustness.md). Pushes from standstill in 8
//! directions and while walking, each searched for the largest force the robot recovers from,
//! against the capturability bound of [`capture`]; walking in 8 directions and with changes of
//! direction, against the tracking targets.
//!
//! Every run is in-process lockstep (deterministic): its scenario is generated as TOML text
//! ([`cases`]) with the robot and controller files as absolute paths and `[simulator] backend =
//! "reduced", dcm_gain = 0.0` (the MPC alone), parsed by [`Scenario::parse_with`] with the
//! `--set` overrides, and run by [`runner::run_lockstep`] against an [`InProcess`] controller
//! whose `solver.threads` is forced to 1. `jobs` worker threads each run whole cases (a case's
//! runs are sequential: its search depends on them), so the results do not depend on `jobs`.
//!
//! Files: the orchestration here, the bound in [`capture`], the cases and their scenarios in
//! [`cases`], the measurements in [`metrics`], the force search in [`search`], the cases' runs
//! in `run`, the outputs in [`report`] (`sweep.json`, the table) and `plot` (`polar.png`, with
//! the `plots` feature).

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use controller::config::{ConfigError, ControllerConfig, Override, RobotConfig, Role};

use crate::in_process::InProcess;
use crate::report::{self as run_report, Summary};
use crate::runner::{self, RunLog};
use crate::scenario::Scenario;

pub mod capture;
pub mod cases;
pub mod metrics;
#[cfg(feature = "plots")]
pub mod plot;
pub mod report;
mod run;
pub mod search;

#[path = "../../../controller/src/bench/meta.rs"]
pub mod meta;

pub use report::SweepReport;

/// What to sweep, and how.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepOptions {
    /// The robot file.
    pub robot: PathBuf,
    /// The controller file.
    pub controller: PathBuf,
    /// Where the outputs go (created if needed).
    pub out: PathBuf,
    /// The reduced grid for CI.
    pub quick: bool,
    /// Worker threads.
    pub jobs: usize,
    /// Keep every run's scenario and `summary.json` under `out/runs/<case>/<run>/`.
    pub keep_runs: bool,
    /// `--set controller.…` and `robot.…` overrides.
    pub overrides: Vec<Override>,
    /// Print a line per finished case on stderr.
    pub progress: bool,
}

/// Why the sweep could not run or write its outputs (a failed run is not one: it is recorded
/// in its case and counted in [`SweepReport::run_errors`]).
#[derive(Debug)]
pub enum SweepError {
    /// The robot or controller file cannot be used.
    Config(ConfigError),
    /// An option cannot be used.
    Usage(String),
    /// Writing an output failed.
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The error.
        error: std::io::Error,
    },
    /// Drawing the plot failed.
    Plot {
        /// The image file.
        path: PathBuf,
        /// The error.
        message: String,
    },
}

impl fmt::Display for SweepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SweepError::Config(e) => write!(f, "{e}"),
            SweepError::Usage(m) => write!(f, "{m}"),
            SweepError::Io { path, error } => write!(f, "{}: {error}", path.display()),
            SweepError::Plot { path, message } => {
                write!(f, "{}: cannot draw the plot: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for SweepError {}

impl From<ConfigError> for SweepError {
    fn from(e: ConfigError) -> Self {
        SweepError::Config(e)
    }
}

/// What every run of the sweep shares: the files, the overrides, the loaded configurations.
pub struct Context {
    robot_path: PathBuf,
    controller_path: PathBuf,
    overrides: Vec<Override>,
    /// The robot, with the overrides.
    pub robot: RobotConfig,
    /// The controller, with the overrides.
    pub controller: ControllerConfig,
    /// `out/runs` with `--keep-runs`.
    runs_dir: Option<PathBuf>,
    /// Where generated scenarios say they come from (error messages).
    out: PathBuf,
    runs: AtomicUsize,
}

impl Context {
    /// Loads the files of `opts` with its overrides.
    pub fn new(opts: &SweepOptions) -> Result<Context, SweepError> {
        if let Some(o) = opts.overrides.iter().find(|o| o.role == Role::Scenario) {
            return Err(SweepError::Usage(format!(
                "--set {}: the sweep generates its scenarios; only controller.… and robot.… can \
                 be set",
                o.given
            )));
        }
        let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        let robot_path = abs(&opts.robot);
        let controller_path = abs(&opts.controller);
        let robot = RobotConfig::load_with(&robot_path, &opts.overrides)?;
        let controller = ControllerConfig::load_for_robot(
            &controller_path,
            &opts.overrides,
            &robot,
            &robot_path,
        )?;
        Ok(Context {
            robot_path,
            controller_path,
            overrides: opts.overrides.clone(),
            robot,
            controller,
            runs_dir: opts.keep_runs.then(|| opts.out.join("runs")),
            out: opts.out.clone(),
            runs: AtomicUsize::new(0),
        })
    }

    /// Runs `spec` (a run of the case `case`): the log and its summary, or what went wrong.
    pub fn run(&self, case: &str, spec: &cases::RunSpec) -> Result<(RunLog, Summary), String> {
        self.runs.fetch_add(1, Ordering::Relaxed);
        let text = spec.toml(&self.robot_path, &self.controller_path);
        let dir = self.out.join("runs").join(case).join(&spec.name);
        let path = dir.join("scenario.toml");
        let mut scenario =
            Scenario::parse_with(&path, &text, &self.overrides).map_err(|e| e.to_string())?;
        scenario.controller.solver.threads = 1;
        let mut source = InProcess::new(&scenario.robot, &scenario.controller, None)?;
        let log = runner::run_lockstep(&scenario, &mut source)
            .map_err(|e| format!("{}: {e}", spec.name))?;
        let summary = run_report::summarize(&scenario.name, &log);
        if let Some(runs) = &self.runs_dir {
            let dir = runs.join(case).join(&spec.name);
            let io = |e: std::io::Error| format!("{}: {e}", dir.display());
            std::fs::create_dir_all(&dir).map_err(io)?;
            std::fs::write(dir.join("scenario.toml"), &text).map_err(io)?;
            run_report::write_summary(&dir.join("summary.json"), &summary)
                .map_err(|e| e.to_string())?;
        }
        Ok((log, summary))
    }

    /// Runs made so far.
    pub fn runs(&self) -> usize {
        self.runs.load(Ordering::Relaxed)
    }
}

/// Runs `f` on every task with `jobs` threads (each takes the next task when done with one) and
/// returns the results in the order of the tasks.
pub fn pool<T: Sync, R: Send>(jobs: usize, tasks: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new((0..tasks.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, tasks.len().max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(task) = tasks.get(i) else { break };
                let r = f(task);
                results.lock().expect("a worker panicked")[i] = Some(r);
            });
        }
    });
    results
        .into_inner()
        .expect("a worker panicked")
        .into_iter()
        .map(|r| r.expect("every task ran"))
        .collect()
}

/// Runs the sweep of `opts` and writes `sweep.json`, `sweep.txt` and (with the `plots` feature)
/// `polar.png` into its `out`.
/// A fall is a result; a run that failed is recorded in its case (see
/// [`SweepReport::run_errors`]).
pub fn sweep(opts: &SweepOptions) -> Result<SweepReport, SweepError> {
    if opts.jobs == 0 {
        return Err(SweepError::Usage("--jobs must be at least 1".into()));
    }
    let start = Instant::now();
    let ctx = Context::new(opts)?;
    std::fs::create_dir_all(&opts.out).map_err(|error| SweepError::Io {
        path: opts.out.clone(),
        error,
    })?;
    let mut report = run::run_all(&ctx, opts);
    report.runs = ctx.runs();
    report.elapsed_s = start.elapsed().as_secs_f64();
    report::write(&opts.out, &report)?;
    #[cfg(feature = "plots")]
    {
        let png = opts.out.join("polar.png");
        plot::polar(&png, &report).map_err(|e| SweepError::Plot {
            path: png.clone(),
            message: e.to_string(),
        })?;
    }
    Ok(report)
}
