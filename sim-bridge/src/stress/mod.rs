//! `sim-bridge stress`: realtime co-process runs of a scenario under a matrix of faults
//! (docs/stress.md), and `sim-bridge soak` ([`soak`]): an hour of seeded random pushes and
//! velocity commands in lockstep.
//!
//! Every row of the matrix ([`matrix`]) is one realtime run of the scenario (default
//! `config/scenarios/push_recovery_realtime.toml`, its clock forced to realtime) against a fresh
//! `controller run` child ([`session`]), with:
//! - forced deadline misses: the controller's `[runtime] debug_delay_every`, `debug_delay_ms`
//!   and `debug_delay_burst`, passed as `--set controller.runtime.…` to the child (and applied
//!   to the bridge's copy of the files), with a delay between `solver.deadline_ms` and
//!   `runtime.hard_deadline_ms` (the solve finds its deadline passed: a fallback by the control
//!   thread), or beyond the hard deadline (a stalled control thread: the watchdog answers);
//! - `stress-ng --cpu <cores>` beside the run ([`proc::Background`], killed and reaped after;
//!   the row is skipped, and says so, when `stress-ng` is not installed);
//! - lost or late state samples ([`fault_link::FaultLink`] around the bridge's link).
//!
//! Each row's outputs (`summary.json`, `log.csv`, `plans.csv`, the plots, `controller.log`)
//! go to `<out>/<row>/`; the table is printed and written with `stress.json` ([`report`]).

use std::fmt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use controller::config::{ConfigError, Override, Role};
use controller::progress::Progress;

use crate::progress::RunWatch;
use crate::report as run_report;
use crate::runner;
use crate::scenario::{Clock, Scenario};

pub mod fault_link;
pub mod matrix;
pub mod proc;
pub mod report;
mod rng;
pub mod session;
pub mod soak;

use fault_link::{FaultLink, LinkRecord};
use matrix::RowSpec;
use report::{RowResult, StressReport};
use session::Session;

/// What to run, and how.
#[derive(Clone, Debug, PartialEq)]
pub struct StressOptions {
    /// The scenario file.
    pub scenario: PathBuf,
    /// Where the outputs go (created if needed).
    pub out: PathBuf,
    /// The reduced matrix for CI.
    pub quick: bool,
    /// Only these rows (by name), in matrix order; empty = every row.
    pub only: Vec<String>,
    /// The `controller` executable.
    pub controller_bin: PathBuf,
    /// `--set` overrides of every row (scenario, controller, robot).
    pub overrides: Vec<Override>,
    /// Run the bridge's loop under `SCHED_FIFO` at this priority.
    pub rt_priority: Option<i32>,
    /// Print a line per finished row on stderr.
    pub progress: bool,
}

/// Why the stress command could not run or write its outputs (a row that failed is recorded in
/// the report, not returned).
#[derive(Debug)]
pub enum StressError {
    /// A file cannot be used.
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
}

impl fmt::Display for StressError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StressError::Config(e) => write!(f, "{e}"),
            StressError::Usage(m) => write!(f, "{m}"),
            StressError::Io { path, error } => write!(f, "{}: {error}", path.display()),
        }
    }
}

impl std::error::Error for StressError {}

impl From<ConfigError> for StressError {
    fn from(e: ConfigError) -> Self {
        StressError::Config(e)
    }
}

/// The scenario of `path` with `sets` applied, on the realtime clock; checks that its controller
/// has the solve deadline and the watchdog the matrix needs.
pub fn load_realtime(path: &std::path::Path, sets: &[Override]) -> Result<Scenario, StressError> {
    let mut sc = Scenario::load_with(path, sets)?;
    sc.clock = Clock::Realtime;
    let c = &sc.controller;
    if c.solver.deadline_ms <= 0.0 || c.runtime.hard_deadline_ms <= 0.0 {
        return Err(StressError::Usage(format!(
            "{}: its controller file {} has no solve deadline (solver.deadline_ms = {}) or no \
             watchdog (runtime.hard_deadline_ms = {}); the stress matrix needs both, e.g. \
             config/controller_realtime.toml (--set scenario.controller=FILE)",
            path.display(),
            sc.controller_path.display(),
            c.solver.deadline_ms,
            c.runtime.hard_deadline_ms
        )));
    }
    Ok(sc)
}

/// Runs the matrix of `opts` and writes `stress.json` and `stress.txt` into its `out`. `stop`
/// (SIGINT/SIGTERM) ends the row running and skips the others.
pub fn stress(opts: &StressOptions, stop: &Arc<AtomicBool>) -> Result<StressReport, StressError> {
    let start = Instant::now();
    let load = report::load_average();
    let base = load_realtime(&opts.scenario, &opts.overrides)?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let settings = matrix::Settings::of(&base, cores);
    let mut rows = matrix::rows(&settings, opts.quick);
    if !opts.only.is_empty() {
        if let Some(bad) = opts
            .only
            .iter()
            .find(|n| !rows.iter().any(|r| &r.name == *n))
        {
            return Err(StressError::Usage(format!(
                "--only {bad}: no such row (rows: {})",
                rows.iter()
                    .map(|r| r.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        rows.retain(|r| opts.only.contains(&r.name));
    }
    std::fs::create_dir_all(&opts.out).map_err(|error| StressError::Io {
        path: opts.out.clone(),
        error,
    })?;
    let mut results = Vec::with_capacity(rows.len());
    let bar = if opts.progress {
        Progress::new(rows.len() as u64, "stress: rows")
    } else {
        Progress::hidden(rows.len() as u64)
    };
    for spec in &rows {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let r = run_row(opts, spec, &settings, stop, &bar);
        if opts.progress {
            bar.note(&report::progress_line(&r));
        }
        bar.inc(1);
        results.push(r);
    }
    drop(bar);
    let report = StressReport::new(opts, &base, settings, results, start.elapsed(), load);
    report::write(&opts.out, &report)?;
    Ok(report)
}

/// The `--set` arguments the controller child gets: the controller and robot overrides given,
/// then the row's own.
fn child_sets(opts: &StressOptions, spec: &RowSpec) -> Vec<String> {
    opts.overrides
        .iter()
        .filter(|o| matches!(o.role, Role::Controller | Role::Robot))
        .map(|o| o.given.clone())
        .chain(spec.sets.iter().cloned())
        .collect()
}

/// Runs one row, its progress the message of `bar`; every failure is recorded in its result.
fn run_row(
    opts: &StressOptions,
    spec: &RowSpec,
    settings: &matrix::Settings,
    stop: &Arc<AtomicBool>,
    bar: &Progress,
) -> RowResult {
    let mut result = RowResult::new(spec);
    if spec.stress_ng && !proc::on_path("stress-ng") {
        result.skipped = Some("skipped: stress-ng not installed".into());
        return result;
    }
    match run_row_inner(opts, spec, settings, stop, &mut result, bar) {
        Ok(()) => {}
        Err(e) => result.error = Some(e),
    }
    result.judge();
    result
}

fn run_row_inner(
    opts: &StressOptions,
    spec: &RowSpec,
    settings: &matrix::Settings,
    stop: &Arc<AtomicBool>,
    result: &mut RowResult,
    bar: &Progress,
) -> Result<(), String> {
    let mut sets = opts.overrides.clone();
    for s in &spec.sets {
        sets.push(
            s.parse()
                .map_err(|e: controller::config::OverrideError| e.message)?,
        );
    }
    let scenario = load_realtime(&opts.scenario, &sets).map_err(|e| e.to_string())?;
    let dir = opts.out.join(&spec.name);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut background = if spec.stress_ng {
        let timeout = format!("{}s", scenario.duration_s.ceil() as u64 + 60);
        let cpus = settings.cores.to_string();
        let mut cmd = std::process::Command::new("stress-ng");
        cmd.args(["--cpu", &cpus, "--timeout", &timeout, "--quiet"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        Some(proc::Background::spawn(
            "stress-ng",
            &mut cmd,
            libc::SIGKILL,
        )?)
    } else {
        None
    };
    let session = Session::start(
        &opts.controller_bin,
        &scenario,
        &child_sets(opts, spec),
        &dir.join("controller.log"),
        stop,
    )?;
    let watch = RunWatch::new(
        bar.line(),
        bar.is_shown(),
        scenario.duration_s,
        scenario.controller.solver.deadline_ms / 1000.0,
        Some(&spec.name),
    );
    let (ran, record, session) = run_realtime_row(opts, spec, &scenario, session, &watch);
    drop(watch);
    let ended = session.controller_ended();
    let interrupted = stop.load(Ordering::Relaxed);
    let (exit, _) = session.close();
    if let Some(bg) = background.as_mut() {
        result.stress_ng_exit = bg.terminate();
    }
    let log = ran.map_err(|e| e.to_string())?;
    let mut summary = run_report::summarize(&scenario.name, &log);
    summary.mode = "coprocess".into();
    summary.controller_exit = exit;
    run_report::write_all(&dir, &log, &summary).map_err(|e| e.to_string())?;
    result.fill(&summary, &record);
    if ended {
        return Err(format!(
            "the controller exited during the run ({}); see {}",
            session::describe(exit),
            dir.join("controller.log").display()
        ));
    }
    if interrupted {
        return Err("interrupted (SIGINT/SIGTERM)".into());
    }
    Ok(())
}

/// The realtime run of a row through its fault link, with the bridge's loop at the asked
/// priority (and back to normal after, before the next row's children start).
fn run_realtime_row(
    opts: &StressOptions,
    spec: &RowSpec,
    scenario: &Scenario,
    mut session: Session,
    watch: &RunWatch,
) -> (
    Result<runner::RunLog, runner::RunError>,
    LinkRecord,
    Session,
) {
    let fifo = opts
        .rt_priority
        .map(|p| runner::set_fifo_priority(p).map_err(|e| eprintln!("sim-bridge stress: {e}")));
    let stop = session.stop.clone();
    let mut link = FaultLink::new(&mut session.cp, spec.state_fault);
    let ran = runner::run_realtime(scenario, &mut watch.watch(&mut link), &stop);
    let record = link.record.clone();
    drop(link);
    if matches!(fifo, Some(Ok(()))) {
        reset_scheduler();
    }
    (ran, record, session)
}

/// Puts the calling thread back under the normal scheduler (`SCHED_OTHER`).
fn reset_scheduler() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: a valid sched_param for the calling thread's own handle.
    let r = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param) };
    if r != 0 {
        tracing::warn!("cannot leave SCHED_FIFO: error {r}");
    }
}
