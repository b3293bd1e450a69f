//! `controller bench`: times the branch-and-bound on the MIQPs of whole runs, cold and warm.
//!
//! ```text
//! controller bench DIR [DIR...] [--config FILE] [--json OUT] [--baseline FILE] [--threads N]
//! ```
//!
//! Each `DIR` is one scenario's `--dump-miqp` directory: its `tick_*.json` files
//! (`miqp-instance/1`, sorted by name) are the ticks, its file name is the scenario's name. The
//! solver settings are the `[solver]` section of `--config` (default `config/controller.toml`,
//! found relative to the working directory, else to the repository root): `rel_gap`, `abs_gap`,
//! `max_nodes`, `node_solver`, and no deadline.
//!
//! Every instance is solved twice (set-up not timed; the time of a solve is
//! [`Report::solve_time`]): *cold*, by a fresh [`BranchAndBound`] without candidate incumbents,
//! and *warm*, as the controller does it: one solver for the whole directory, given each tick's
//! data through its `update_*` methods (so it keeps what it learnt on the previous tick, such as
//! the dense node solver's root working set) and the file's `warm_start` candidates in their
//! order. The node solver is the config's `node_solver`.
//!
//! The table has one row per scenario and mode, then the rows over all scenarios (scenario
//! `(all)`): ticks, optimal ticks, solve time p50/p90/p99/max (ms), branch-and-bound nodes
//! p50/p90/max/mean, QP solves mean/max and the largest gap ([`certified_gap`]: at most
//! `rel_gap` on every certified solve). Percentiles are nearest-rank ([`percentile`]). Below it: mean warm nodes / mean cold nodes per scenario, and
//! the number of instances on which cold and warm disagree: a solution in one mode and not in the
//! other, or objectives further apart than `2 · max(abs_gap, rel_gap · |objective|)`.
//!
//! `--json OUT` writes a [`BenchReport`] (format [`FORMAT`]): every solve of every tick and the
//! summary rows. `--baseline FILE` reads such a file and prints, next to each summary row, the
//! ratio (this run / baseline) of the p50, p99 and max time and of the mean nodes.
//!
//! Inputs are all read and checked before the first solve, so a bad file fails at once; every
//! error names the file. This is analysis code: it allocates freely.

use std::fmt::{self, Write as _};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use shared_types::stats::percentile;

use crate::config::{ConfigError, ControllerConfig};
use crate::miqp::instance::{self, Instance, InstanceError};
use crate::miqp::{BranchAndBound, NodeSolver, Report, SetupError, Status, UpdateError};

/// The `format` string of the `--json` output.
pub const FORMAT: &str = "miqp-bench/1";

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
    /// Where to write the [`BenchReport`] (`--json`).
    pub json: Option<PathBuf>,
    /// A previous [`BenchReport`] to compare with (`--baseline`).
    pub baseline: Option<PathBuf>,
    /// Threads per solve instead of the config's `[solver] threads` (`--threads`, 1 to
    /// [`crate::miqp::MAX_THREADS`]; 1 gives deterministic node counts).
    pub threads: Option<usize>,
}

impl BenchOptions {
    /// Parses the arguments after `bench`.
    pub fn parse(args: &[String]) -> Result<Self, String> {
        let mut opts = BenchOptions {
            dirs: Vec::new(),
            config: PathBuf::from(DEFAULT_CONFIG),
            json: None,
            baseline: None,
            threads: None,
        };
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut value = || {
                it.next()
                    .map(PathBuf::from)
                    .ok_or_else(|| format!("{a} needs a value"))
            };
            match a.as_str() {
                "--config" => opts.config = value()?,
                "--json" => opts.json = Some(value()?),
                "--baseline" => opts.baseline = Some(value()?),
                "--threads" => {
                    let v = value()?;
                    let v = v.to_string_lossy();
                    let max = crate::miqp::MAX_THREADS;
                    match v.parse::<usize>() {
                        Ok(t) if (1..=max).contains(&t) => opts.threads = Some(t),
                        _ => return Err(format!("--threads must be 1 to {max}, got `{v}`")),
                    }
                }
                s if s.starts_with('-') => return Err(format!("unknown option `{s}`")),
                s => opts.dirs.push(PathBuf::from(s)),
            }
        }
        if opts.dirs.is_empty() {
            return Err("give at least one dump directory".to_string());
        }
        Ok(opts)
    }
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
    /// `--config` was not found.
    ConfigNotFound {
        /// The path as given.
        given: PathBuf,
        /// Where it was also looked for.
        from_root: PathBuf,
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
            BenchError::ConfigNotFound { given, from_root } => write!(
                f,
                "--config: no file {} (looked relative to the current directory and at {})",
                given.display(),
                from_root.display()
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

/// Finds a file given on the command line: as given if absolute or present relative to the
/// working directory, else relative to the repository root (the workspace this binary was built
/// from); `None` with the path looked at in the root.
pub fn resolve(path: &Path) -> Result<PathBuf, PathBuf> {
    if path.is_absolute() || path.exists() {
        return Ok(path.to_path_buf());
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap_or(Path::new(""));
    let from_root = root.join(path);
    if from_root.exists() {
        Ok(from_root)
    } else {
        Err(from_root)
    }
}

/// Solve mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// No candidate incumbents.
    Cold,
    /// The instance's `warm_start` candidates.
    Warm,
}

impl Mode {
    /// `cold` or `warm`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Cold => "cold",
            Mode::Warm => "warm",
        }
    }
}

/// The solver settings used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverSettings {
    /// Relative gap.
    pub rel_gap: f64,
    /// Absolute gap.
    pub abs_gap: f64,
    /// Node limit per solve.
    pub max_nodes: u32,
    /// The node QP solver (`dual_active_set` or `clarabel`; empty in files from before it was
    /// recorded, which all used clarabel).
    #[serde(default)]
    pub node_solver: String,
    /// Threads per solve ([`crate::miqp::Settings::threads`]; 1 in files from before it was
    /// recorded).
    #[serde(default = "one")]
    pub threads: usize,
}

fn one() -> usize {
    1
}

/// One solve of one instance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveRecord {
    /// `optimal`, `feasible`, `infeasible`, `time_limit`, `node_limit` or `error`.
    pub status: String,
    /// Objective of the incumbent, `null` without one.
    pub objective: Option<f64>,
    /// Best proven lower bound, `null` when not finite.
    pub bound: Option<f64>,
    /// Relative gap as the solver reports it ([`Report::gap`]), `null` without an incumbent.
    pub gap: Option<f64>,
    /// Branch-and-bound nodes.
    pub nodes: u32,
    /// QP relaxations solved (candidates included).
    pub qp_solves: u32,
    /// Of those, solved by clarabel (the dense node solver's fallbacks, or all with
    /// `node_solver = "clarabel"`; absent in files from before it was recorded).
    #[serde(default)]
    pub clarabel_solves: u32,
    /// Nodes closed by the objective floor without a QP (absent in older files).
    #[serde(default)]
    pub floor_prunes: u32,
    /// Regions of the previous tick's tree the search started from (absent in older files).
    #[serde(default)]
    pub reused_leaves: u32,
    /// Of those, closed by their carried Lagrangian bound without a QP (absent in older files).
    #[serde(default)]
    pub reuse_prunes: u32,
    /// Dense node solves that gave up, so that clarabel answered the node (absent in older
    /// files).
    #[serde(default)]
    pub dual_failures: u32,
    /// Dense node solves repeated from an empty working set after the warm-started one gave up
    /// or reported infeasibility (absent in older files).
    #[serde(default)]
    pub dual_retries: u32,
    /// Nodes the dense solver reported infeasible, re-solved by clarabel (absent in older
    /// files).
    #[serde(default)]
    pub dual_infeasible: u32,
    /// Dense node solves cut short once their bound proved the node pruned (absent in older
    /// files).
    #[serde(default)]
    pub dual_cuts: u32,
    /// Binaries fixed at nodes because neither value matters (absent in older files).
    #[serde(default)]
    pub indifferent_fixings: u32,
    /// Integral nodes clarabel solved again because the dense solve stopped short of the
    /// optimum (absent in older files).
    #[serde(default)]
    pub inexact_leaves: u32,
    /// Proximal iterations of the dense node solver (absent in older files).
    #[serde(default)]
    pub prox_iterations: u32,
    /// Iterations of the node QPs: the dense solver's active-set iterations plus clarabel's
    /// interior-point ones (nearly all are the former; absent in older files).
    #[serde(default)]
    pub qp_iterations: u32,
    /// Candidates that became an incumbent.
    pub candidates_accepted: u32,
    /// Nodes the helper threads explored (absent in older files).
    #[serde(default)]
    pub helper_nodes: u32,
    /// Solve time (ms).
    pub time_ms: f64,
}

fn status_name(s: Status) -> &'static str {
    match s {
        Status::Optimal => "optimal",
        Status::Feasible => "feasible",
        Status::Infeasible => "infeasible",
        Status::TimeLimit => "time_limit",
        Status::NodeLimit => "node_limit",
        Status::Error => "error",
    }
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl SolveRecord {
    fn new(r: &Report) -> Self {
        let has = r.status.has_solution();
        SolveRecord {
            status: status_name(r.status).to_string(),
            objective: if has { finite(r.objective) } else { None },
            bound: finite(r.bound),
            gap: if has { finite(r.gap) } else { None },
            nodes: r.nodes,
            qp_solves: r.qp_solves,
            clarabel_solves: r.clarabel_solves,
            floor_prunes: r.floor_prunes,
            reused_leaves: r.reused_leaves,
            reuse_prunes: r.reuse_prunes,
            dual_failures: r.dual_failures,
            dual_retries: r.dual_retries,
            dual_infeasible: r.dual_infeasible,
            dual_cuts: r.dual_cuts,
            indifferent_fixings: r.indifferent_fixings,
            inexact_leaves: r.inexact_leaves,
            prox_iterations: r.prox_iterations,
            qp_iterations: r.qp_iterations,
            candidates_accepted: r.candidates_accepted,
            helper_nodes: r.helper_nodes,
            time_ms: r.solve_time.as_secs_f64() * 1e3,
        }
    }

    fn optimal(&self) -> bool {
        self.status == "optimal"
    }
}

/// Both solves of one tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TickRecord {
    /// The instance file's name.
    pub file: String,
    /// Candidates in the file's `warm_start`.
    pub candidates: usize,
    /// The cold solve.
    pub cold: SolveRecord,
    /// The warm solve.
    pub warm: SolveRecord,
    /// Cold and warm agree (see the [module docs](self)).
    pub agree: bool,
}

impl TickRecord {
    fn solve(&self, mode: Mode) -> &SolveRecord {
        match mode {
            Mode::Cold => &self.cold,
            Mode::Warm => &self.warm,
        }
    }
}

/// The ticks of one scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioRecord {
    /// The scenario (the directory's file name).
    pub name: String,
    /// The dump directory, as given.
    pub dir: String,
    /// Every tick, in file-name order.
    pub ticks: Vec<TickRecord>,
}

/// Solve times of a summary row (ms).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimeStats {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

/// Node counts of a summary row.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeStats {
    /// Median.
    pub p50: u32,
    /// 90th percentile.
    pub p90: u32,
    /// Largest.
    pub max: u32,
    /// Mean.
    pub mean: f64,
}

/// QP solve counts of a summary row.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct QpStats {
    /// Mean.
    pub mean: f64,
    /// Largest.
    pub max: u32,
    /// [`SolveRecord::qp_iterations`] per QP solve, over all solves of the row (absent in older
    /// files).
    #[serde(default)]
    pub iterations_per_qp: f64,
}

/// One row of the table: a scenario (or [`ALL`]) in one mode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SummaryRow {
    /// The scenario, or [`ALL`].
    pub scenario: String,
    /// The mode.
    pub mode: Mode,
    /// Instances solved.
    pub ticks: usize,
    /// Solves certified optimal.
    pub optimal: usize,
    /// Solve time (ms).
    pub time_ms: TimeStats,
    /// Branch-and-bound nodes.
    pub nodes: NodeStats,
    /// QP relaxations.
    pub qp_solves: QpStats,
    /// Largest [`certified_gap`], `null` when some solve has no incumbent or no finite bound.
    pub max_gap: Option<f64>,
}

/// Mean warm nodes / mean cold nodes of one scenario (or [`ALL`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeRatio {
    /// The scenario, or [`ALL`].
    pub scenario: String,
    /// The ratio, `null` when the cold solves took no node.
    pub ratio: Option<f64>,
}

/// Everything one `controller bench` measured (the `--json` output).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// [`FORMAT`].
    pub format: String,
    /// The controller file used, as resolved.
    pub config: String,
    /// The solver settings from it.
    pub settings: SolverSettings,
    /// Every scenario with every tick.
    pub scenarios: Vec<ScenarioRecord>,
    /// The table: per scenario cold then warm, then [`ALL`] cold and warm.
    pub summary: Vec<SummaryRow>,
    /// Mean warm nodes / mean cold nodes, per scenario, then [`ALL`].
    pub warm_cold_node_ratio: Vec<NodeRatio>,
    /// Instances solved (each cold and warm).
    pub instances: usize,
    /// Instances on which cold and warm disagree.
    pub disagreements: usize,
}

/// The part of a [`BenchReport`] a baseline needs.
#[derive(Deserialize)]
struct BaselineFile {
    format: String,
    summary: Vec<SummaryRow>,
}

/// Reads a `--json` file as a baseline: its summary rows.
pub fn read_baseline(path: &Path) -> Result<Vec<SummaryRow>, BenchError> {
    let err = |message: String| BenchError::Baseline {
        file: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let b: BaselineFile =
        serde_json::from_str(&text).map_err(|e| err(format!("invalid bench JSON: {e}")))?;
    if b.format != FORMAT {
        return Err(err(format!(
            "field `format` is {:?}, expected {FORMAT:?}",
            b.format
        )));
    }
    Ok(b.summary)
}

/// One scenario's instances, read and checked.
struct Loaded {
    name: String,
    dir: PathBuf,
    files: Vec<(PathBuf, Instance)>,
}

/// The `tick_*.json` files of a dump directory, sorted by name.
pub fn tick_files(dir: &Path) -> Result<Vec<PathBuf>, BenchError> {
    let dir_err = |message: String| BenchError::Dir {
        dir: dir.to_path_buf(),
        message,
    };
    if !dir.is_dir() {
        return Err(dir_err(if dir.exists() {
            "not a directory".to_string()
        } else {
            "no such directory".to_string()
        }));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| dir_err(format!("cannot list: {e}")))?;
    let mut files = Vec::new();
    for e in entries {
        let e = e.map_err(|e| dir_err(format!("cannot list: {e}")))?;
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if name.starts_with("tick_") && name.ends_with(".json") {
            files.push(e.path());
        }
    }
    if files.is_empty() {
        return Err(BenchError::Empty(dir.to_path_buf()));
    }
    files.sort();
    Ok(files)
}

fn scenario_name(dir: &Path) -> String {
    let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    name(dir)
        .or_else(|| std::fs::canonicalize(dir).ok().and_then(|d| name(&d)))
        .unwrap_or_else(|| dir.display().to_string())
}

fn load_all(dirs: &[PathBuf]) -> Result<Vec<Loaded>, BenchError> {
    let mut out: Vec<Loaded> = Vec::new();
    for dir in dirs {
        let name = scenario_name(dir);
        if let Some(prev) = out.iter().find(|l| l.name == name) {
            return Err(BenchError::DuplicateScenario {
                name,
                first: prev.dir.clone(),
                second: dir.clone(),
            });
        }
        let mut files = Vec::new();
        for f in tick_files(dir)? {
            let inst = instance::read(&f).map_err(BenchError::Instance)?;
            files.push((f, inst));
        }
        out.push(Loaded {
            name,
            dir: dir.clone(),
            files,
        });
    }
    Ok(out)
}

/// Whether the cold and the warm solve of one instance agree: both without a solution and with
/// the same status, or both with objectives within `2 · max(abs_gap, rel_gap · |objective|)`.
pub fn agree(cold: &SolveRecord, warm: &SolveRecord, s: &SolverSettings) -> bool {
    match (cold.objective, warm.objective) {
        (Some(c), Some(w)) => {
            let tol = 2.0 * s.abs_gap.max(s.rel_gap * c.abs().max(w.abs()));
            (c - w).abs() <= tol
        }
        (None, None) => cold.status == warm.status,
        _ => false,
    }
}

/// Gives `bnb` the tick data of `p` (same matrices, other `q`, `r` and bounds). An error means the
/// instance does not fit the solver (other matrices or finiteness); the caller sets up anew.
fn update(bnb: &mut BranchAndBound, inst: &Instance) -> Result<(), UpdateError> {
    let p = &inst.problem;
    if bnb.n() != p.n || bnb.m() != p.m() || !bnb.same_matrices(p) {
        return Err(UpdateError::LengthMismatch {
            field: "A",
            expected: bnb.m(),
            found: p.m(),
        });
    }
    bnb.update_q(&p.q)?;
    bnb.update_r(p.r)?;
    bnb.update_objective_floor(inst.objective_floor.unwrap_or(f64::NEG_INFINITY))?;
    bnb.update_row_bounds(&p.lower, &p.upper)?;
    bnb.update_var_bounds(&p.var_lower, &p.var_upper)
}

/// Reads the config and every instance, then solves each instance cold and warm. Progress goes
/// to stderr (one line per scenario).
pub fn run(opts: &BenchOptions) -> Result<BenchReport, BenchError> {
    let config = resolve(&opts.config).map_err(|from_root| BenchError::ConfigNotFound {
        given: opts.config.clone(),
        from_root,
    })?;
    let mut cfg = ControllerConfig::load(&config).map_err(BenchError::Config)?;
    if let Some(t) = opts.threads {
        cfg.solver.threads = t;
    }
    let settings = SolverSettings {
        rel_gap: cfg.solver.rel_gap,
        abs_gap: cfg.solver.abs_gap,
        max_nodes: cfg.solver.max_nodes,
        node_solver: match cfg.solver.node_solver {
            NodeSolver::Clarabel => "clarabel",
            NodeSolver::DualActiveSet => "dual_active_set",
        }
        .to_string(),
        threads: cfg.solver.threads,
    };
    let solver_settings = cfg.solver.settings();
    let loaded = load_all(&opts.dirs)?;
    let mut scenarios = Vec::with_capacity(loaded.len());
    for sc in loaded {
        eprintln!(
            "bench: {} ({} instances, {})",
            sc.name,
            sc.files.len(),
            sc.dir.display()
        );
        let started = std::time::Instant::now();
        let mut ticks = Vec::with_capacity(sc.files.len());
        // Warm: one solver for the whole run, as in the controller (it keeps what it learnt
        // on the previous tick, e.g. the dense node solver's root working set), updated with
        // each tick's data and given the tick's candidates.
        let mut warm_bnb: Option<BranchAndBound> = None;
        for (file, inst) in &sc.files {
            // A solver for the instance, with its floor, difference boxes and `branch_last` (as
            // the controller's).
            let setup = || {
                let setup_error = |error| BenchError::Setup {
                    file: file.clone(),
                    error,
                };
                let mut bnb =
                    BranchAndBound::new(&inst.problem, solver_settings).map_err(setup_error)?;
                inst.apply_hints(&mut bnb)
                    .map_err(|error| BenchError::Hints {
                        file: file.clone(),
                        error,
                    })?;
                Ok::<_, BenchError>(bnb)
            };
            // Cold: a fresh solver, no candidates.
            let cold = SolveRecord::new(&setup()?.solve(&[], None));
            let reused = match warm_bnb.as_mut() {
                Some(b) => update(b, inst).is_ok(),
                None => false,
            };
            if !reused {
                warm_bnb = Some(setup()?);
            }
            let bnb = warm_bnb.as_mut().expect("set up above");
            // The controller started this tick from its previous tree: so does the replay
            // (from the previous file's solve, which is the previous tick's).
            if let Some(shift) = &inst.tick_shift {
                if reused {
                    bnb.set_tick_shift(shift.clone())
                        .map_err(|error| BenchError::Hints {
                            file: file.clone(),
                            error,
                        })?;
                    bnb.shift_tree();
                }
            }
            let candidates: Vec<&[f64]> = inst.warm_start.iter().map(Vec::as_slice).collect();
            let warm = SolveRecord::new(&bnb.solve(&candidates, None));
            ticks.push(TickRecord {
                file: file
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                candidates: candidates.len(),
                agree: agree(&cold, &warm, &settings),
                cold,
                warm,
            });
        }
        eprintln!(
            "bench: {} done in {:.1} s",
            sc.name,
            started.elapsed().as_secs_f64()
        );
        scenarios.push(ScenarioRecord {
            name: sc.name,
            dir: sc.dir.display().to_string(),
            ticks,
        });
    }
    Ok(report(config.display().to_string(), settings, scenarios))
}

/// The gap of a solve on the scale of its certificate: `(objective − bound) / max(|objective|,
/// abs_gap / rel_gap)`, which is at most `rel_gap` exactly when the solve met
/// `objective − bound ≤ max(abs_gap, rel_gap · |objective|)`. Unlike [`Report::gap`] it stays
/// small on a tick whose optimum is 0 (standing still), certified by `abs_gap` alone. With
/// `rel_gap = 0` it is [`Report::gap`]. `None` without an incumbent or a finite bound.
pub fn certified_gap(s: &SolveRecord, settings: &SolverSettings) -> Option<f64> {
    let (objective, bound) = (s.objective?, s.bound?);
    let floor = if settings.rel_gap > 0.0 {
        settings.abs_gap / settings.rel_gap
    } else {
        1e-10
    };
    Some(((objective - bound) / objective.abs().max(floor)).max(0.0))
}

fn summarize(
    scenario: &str,
    mode: Mode,
    solves: &[&SolveRecord],
    settings: &SolverSettings,
) -> SummaryRow {
    let mut times: Vec<f64> = solves.iter().map(|s| s.time_ms).collect();
    times.sort_by(f64::total_cmp);
    let mut nodes: Vec<u32> = solves.iter().map(|s| s.nodes).collect();
    nodes.sort_unstable();
    let n = solves.len().max(1) as f64;
    let pt = |p| percentile(&times, p).unwrap_or(0.0);
    let pn = |p| percentile(&nodes, p).unwrap_or(0);
    let max_gap = solves
        .iter()
        .try_fold(0.0f64, |m, s| certified_gap(s, settings).map(|g| m.max(g)));
    SummaryRow {
        scenario: scenario.to_string(),
        mode,
        ticks: solves.len(),
        optimal: solves.iter().filter(|s| s.optimal()).count(),
        time_ms: TimeStats {
            p50: pt(50.0),
            p90: pt(90.0),
            p99: pt(99.0),
            max: pt(100.0),
        },
        nodes: NodeStats {
            p50: pn(50.0),
            p90: pn(90.0),
            max: pn(100.0),
            mean: solves.iter().map(|s| f64::from(s.nodes)).sum::<f64>() / n,
        },
        qp_solves: QpStats {
            mean: solves.iter().map(|s| f64::from(s.qp_solves)).sum::<f64>() / n,
            max: solves.iter().map(|s| s.qp_solves).max().unwrap_or(0),
            iterations_per_qp: {
                let qps: f64 = solves.iter().map(|s| f64::from(s.qp_solves)).sum();
                let its: f64 = solves.iter().map(|s| f64::from(s.qp_iterations)).sum();
                if qps > 0.0 {
                    its / qps
                } else {
                    0.0
                }
            },
        },
        max_gap,
    }
}

fn node_ratio(scenario: &str, ticks: &[&TickRecord]) -> NodeRatio {
    let sum = |m: Mode| {
        ticks
            .iter()
            .map(|t| f64::from(t.solve(m).nodes))
            .sum::<f64>()
    };
    let (cold, warm) = (sum(Mode::Cold), sum(Mode::Warm));
    NodeRatio {
        scenario: scenario.to_string(),
        // Same tick count in both modes: the ratio of the sums is the ratio of the means.
        ratio: (cold > 0.0).then(|| warm / cold),
    }
}

/// The summary of measured scenarios.
pub fn report(
    config: String,
    settings: SolverSettings,
    scenarios: Vec<ScenarioRecord>,
) -> BenchReport {
    let mut summary = Vec::new();
    let mut ratios = Vec::new();
    let all: Vec<&TickRecord> = scenarios.iter().flat_map(|s| &s.ticks).collect();
    let groups = scenarios
        .iter()
        .map(|s| (s.name.as_str(), s.ticks.iter().collect::<Vec<_>>()))
        .chain(std::iter::once((ALL, all.clone())));
    for (name, ticks) in groups {
        for mode in [Mode::Cold, Mode::Warm] {
            let solves: Vec<&SolveRecord> = ticks.iter().map(|t| t.solve(mode)).collect();
            summary.push(summarize(name, mode, &solves, &settings));
        }
        ratios.push(node_ratio(name, &ticks));
    }
    BenchReport {
        format: FORMAT.to_string(),
        config,
        settings,
        instances: all.len(),
        disagreements: all.iter().filter(|t| !t.agree).count(),
        scenarios,
        summary,
        warm_cold_node_ratio: ratios,
    }
}

fn ratio(new: f64, base: f64) -> String {
    if base > 0.0 && new.is_finite() {
        format!("{:.2}x", new / base)
    } else if new == base {
        "1.00x".to_string()
    } else {
        "n/a".to_string()
    }
}

fn gap_text(g: Option<f64>) -> String {
    match g {
        Some(g) => format!("{g:.1e}"),
        None => "inf".to_string(),
    }
}

/// The printed table (see the [module docs](self)); with `baseline`, each row also shows the
/// ratios of p50, p99 and max time and of mean nodes against the baseline row of the same
/// scenario and mode.
pub fn table(r: &BenchReport, baseline: Option<&[SummaryRow]>) -> String {
    let mut out = String::new();
    let w = r
        .summary
        .iter()
        .map(|s| s.scenario.len())
        .max()
        .unwrap_or(0)
        .max("scenario".len());
    let _ = writeln!(
        out,
        "solver: rel_gap {:e}, abs_gap {:e}, max_nodes {}, node_solver {}, {} thread{}, no \
         deadline ({})",
        r.settings.rel_gap,
        r.settings.abs_gap,
        r.settings.max_nodes,
        if r.settings.node_solver.is_empty() {
            "clarabel"
        } else {
            &r.settings.node_solver
        },
        r.settings.threads,
        if r.settings.threads == 1 { "" } else { "s" },
        r.config
    );
    // Column groups: 4 times of 8 characters, nodes 3 × 6 + 8, QP solves 7 + 6 + 7.
    let _ = writeln!(
        out,
        "{:w$}  {:4}  {:>5}  {:>7}  {:^38}  {:^32}  {:^24}",
        "", "", "", "", "solve time (ms)", "branch-and-bound nodes", "QP solves"
    );
    let _ = write!(
        out,
        "{:w$}  {:4}  {:>5}  {:>7}  {:>8}  {:>8}  {:>8}  {:>8}  {:>6}  {:>6}  {:>6}  {:>8}  \
         {:>7}  {:>6}  {:>7}  {:>7}",
        "scenario",
        "mode",
        "ticks",
        "optimal",
        "p50",
        "p90",
        "p99",
        "max",
        "p50",
        "p90",
        "max",
        "mean",
        "mean",
        "max",
        "it/QP",
        "max gap",
    );
    if baseline.is_some() {
        let _ = write!(out, "  vs baseline: time p50 / p99 / max, mean nodes");
    }
    out.push('\n');
    for (i, s) in r.summary.iter().enumerate() {
        if s.scenario == ALL && i > 0 && r.summary[i - 1].scenario != ALL {
            out.push('\n');
        }
        let _ = write!(
            out,
            "{:w$}  {:4}  {:>5}  {:>7}  {:>8.2}  {:>8.2}  {:>8.2}  {:>8.2}  {:>6}  {:>6}  {:>6}  \
             {:>8.1}  {:>7.1}  {:>6}  {:>7.1}  {:>7}",
            s.scenario,
            s.mode.name(),
            s.ticks,
            s.optimal,
            s.time_ms.p50,
            s.time_ms.p90,
            s.time_ms.p99,
            s.time_ms.max,
            s.nodes.p50,
            s.nodes.p90,
            s.nodes.max,
            s.nodes.mean,
            s.qp_solves.mean,
            s.qp_solves.max,
            s.qp_solves.iterations_per_qp,
            gap_text(s.max_gap),
        );
        if let Some(base) = baseline {
            match base
                .iter()
                .find(|b| b.scenario == s.scenario && b.mode == s.mode)
            {
                Some(b) => {
                    let _ = write!(
                        out,
                        "  {} / {} / {}, {}",
                        ratio(s.time_ms.p50, b.time_ms.p50),
                        ratio(s.time_ms.p99, b.time_ms.p99),
                        ratio(s.time_ms.max, b.time_ms.max),
                        ratio(s.nodes.mean, b.nodes.mean),
                    );
                }
                None => out.push_str("  (not in the baseline)"),
            }
        }
        out.push('\n');
    }
    if let Some(base) = baseline {
        let names = |rows: &[SummaryRow]| {
            let mut v: Vec<String> = rows
                .iter()
                .filter(|s| s.scenario != ALL)
                .map(|s| s.scenario.clone())
                .collect();
            v.sort();
            v.dedup();
            v
        };
        let (ours, theirs) = (names(&r.summary), names(base));
        if ours != theirs {
            let _ = writeln!(
                out,
                "note: the baseline has the scenarios [{}], this run [{}]: the {ALL} rows \
                 compare different sets",
                theirs.join(", "),
                ours.join(", ")
            );
        }
    }
    out.push_str("\nmean warm nodes / mean cold nodes:\n");
    for nr in &r.warm_cold_node_ratio {
        let v = nr.ratio.map_or("n/a".to_string(), |v| format!("{v:.3}"));
        let _ = writeln!(out, "  {:w$}  {v}", nr.scenario);
    }
    let without: usize = r
        .scenarios
        .iter()
        .flat_map(|s| &s.ticks)
        .filter(|t| t.candidates == 0)
        .count();
    if without > 0 {
        let _ = writeln!(
            out,
            "\n{without} instance(s) carry no warm_start: their warm solve is a cold one"
        );
    }
    let _ = writeln!(
        out,
        "\ncold/warm disagreements: {} of {} instances (objectives more than \
         2·max(abs_gap, rel_gap·|objective|) apart, or a solution in one mode only)",
        r.disagreements, r.instances
    );
    for sc in &r.scenarios {
        for t in sc.ticks.iter().filter(|t| !t.agree) {
            let obj = |s: &SolveRecord| s.objective.map_or("-".to_string(), |o| format!("{o:.9e}"));
            let _ = writeln!(
                out,
                "  {}/{}: cold {} {}, warm {} {}",
                sc.name,
                t.file,
                t.cold.status,
                obj(&t.cold),
                t.warm.status,
                obj(&t.warm)
            );
        }
    }
    out
}

/// Writes the report as pretty JSON.
pub fn write_json(path: &Path, r: &BenchReport) -> Result<(), BenchError> {
    let mut text = serde_json::to_string_pretty(r).map_err(|e| BenchError::Write {
        file: path.to_path_buf(),
        message: e.to_string(),
    })?;
    text.push('\n');
    std::fs::write(path, text).map_err(|e| BenchError::Write {
        file: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// `controller bench`: checks the baseline and the output directory, runs, prints the table to
/// stdout and writes `--json`. Returns the number of disagreements.
pub fn main(opts: &BenchOptions) -> Result<usize, BenchError> {
    let baseline = opts.baseline.as_deref().map(read_baseline).transpose()?;
    if let Some(out) = &opts.json {
        let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
        if parent.is_some_and(|p| !p.is_dir()) {
            return Err(BenchError::Write {
                file: out.clone(),
                message: "its directory does not exist".to_string(),
            });
        }
    }
    let r = run(opts)?;
    print!("{}", table(&r, baseline.as_deref()));
    if let Some(out) = &opts.json {
        write_json(out, &r)?;
        println!("wrote {}", out.display());
    }
    Ok(r.disagreements)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<u32> = (1..=10).collect();
        assert_eq!(percentile(&v, 50.0), Some(5));
        assert_eq!(percentile(&v, 90.0), Some(9));
        assert_eq!(percentile(&v, 91.0), Some(10));
        assert_eq!(percentile(&v, 99.0), Some(10));
        assert_eq!(percentile(&v, 100.0), Some(10));
        assert_eq!(percentile(&v, 1.0), Some(1));
        assert_eq!(percentile(&[7.5], 50.0), Some(7.5));
        assert_eq!(percentile(&[1, 2, 3], 50.0), Some(2));
        assert_eq!(percentile(&[1, 2, 3, 4], 50.0), Some(2));
        assert_eq!(percentile::<u32>(&[], 50.0), None);
    }

    fn solve(status: &str, objective: Option<f64>, nodes: u32, time_ms: f64) -> SolveRecord {
        SolveRecord {
            status: status.into(),
            objective,
            bound: objective,
            gap: objective.map(|_| 0.0),
            nodes,
            qp_solves: nodes + 1,
            clarabel_solves: 0,
            floor_prunes: 0,
            reused_leaves: 0,
            reuse_prunes: 0,
            dual_failures: 0,
            dual_retries: 0,
            dual_infeasible: 0,
            dual_cuts: 0,
            indifferent_fixings: 0,
            inexact_leaves: 0,
            prox_iterations: 0,
            qp_iterations: 0,
            candidates_accepted: 0,
            helper_nodes: 0,
            time_ms,
        }
    }

    const SETTINGS: SolverSettings = SolverSettings {
        rel_gap: 1e-4,
        abs_gap: 1e-6,
        max_nodes: 100,
        node_solver: String::new(),
        threads: 1,
    };

    #[test]
    fn agreement_within_twice_the_gap() {
        let c = solve("optimal", Some(100.0), 3, 1.0);
        assert!(agree(
            &c,
            &solve("optimal", Some(100.019), 1, 1.0),
            &SETTINGS
        ));
        assert!(!agree(
            &c,
            &solve("optimal", Some(100.03), 1, 1.0),
            &SETTINGS
        ));
        // Near zero the absolute gap counts.
        let z = solve("optimal", Some(0.0), 3, 1.0);
        assert!(agree(
            &z,
            &solve("optimal", Some(1.5e-6), 1, 1.0),
            &SETTINGS
        ));
        assert!(!agree(&z, &solve("optimal", Some(3e-6), 1, 1.0), &SETTINGS));
        let inf = solve("infeasible", None, 1, 1.0);
        assert!(agree(&inf, &inf.clone(), &SETTINGS));
        assert!(!agree(&inf, &c, &SETTINGS));
        assert!(!agree(
            &inf,
            &solve("node_limit", None, 100, 1.0),
            &SETTINGS
        ));
    }

    #[test]
    fn certified_gap_is_on_the_certificate_scale() {
        let mut s = solve("optimal", Some(1e-17), 1, 1.0);
        s.bound = Some(-1.5e-9); // certified by abs_gap = 1e-6
        let g = certified_gap(&s, &SETTINGS).unwrap();
        assert!((g - 1.5e-7).abs() < 1e-12, "{g}");
        s.objective = Some(100.0);
        s.bound = Some(99.995); // certified by rel_gap = 1e-4
        let g = certified_gap(&s, &SETTINGS).unwrap();
        assert!((g - 5e-5).abs() < 1e-9 && g <= SETTINGS.rel_gap, "{g}");
        s.bound = None;
        assert_eq!(certified_gap(&s, &SETTINGS), None);
    }

    #[test]
    fn summary_rows_and_ratios() {
        let ticks = |n: u32| -> Vec<TickRecord> {
            (0..n)
                .map(|i| TickRecord {
                    file: format!("tick_{i:05}.json"),
                    candidates: 1,
                    cold: solve("optimal", Some(1.0), 2 * (i + 1), f64::from(i + 1)),
                    warm: solve("optimal", Some(1.0), i + 1, 0.5),
                    agree: true,
                })
                .collect()
        };
        let sc = |name: &str, n| ScenarioRecord {
            name: name.into(),
            dir: name.into(),
            ticks: ticks(n),
        };
        let r = report("c.toml".into(), SETTINGS, vec![sc("a", 10), sc("b", 4)]);
        assert_eq!(r.instances, 14);
        assert_eq!(r.disagreements, 0);
        let names: Vec<(&str, Mode)> = r
            .summary
            .iter()
            .map(|s| (s.scenario.as_str(), s.mode))
            .collect();
        assert_eq!(
            names,
            [
                ("a", Mode::Cold),
                ("a", Mode::Warm),
                ("b", Mode::Cold),
                ("b", Mode::Warm),
                (ALL, Mode::Cold),
                (ALL, Mode::Warm)
            ]
        );
        let a = &r.summary[0];
        assert_eq!((a.ticks, a.optimal), (10, 10));
        assert_eq!(
            a.time_ms,
            TimeStats {
                p50: 5.0,
                p90: 9.0,
                p99: 10.0,
                max: 10.0
            }
        );
        assert_eq!((a.nodes.p50, a.nodes.p90, a.nodes.max), (10, 18, 20));
        assert_eq!(a.nodes.mean, 11.0);
        assert_eq!((a.qp_solves.mean, a.qp_solves.max), (12.0, 21));
        assert_eq!(a.max_gap, Some(0.0));
        assert_eq!(r.warm_cold_node_ratio[0].ratio, Some(0.5));
        assert_eq!(r.warm_cold_node_ratio[2].scenario, ALL);
        let text = table(&r, Some(&r.summary));
        assert!(text.contains("1.00x / 1.00x / 1.00x, 1.00x"), "{text}");
        assert!(text.contains("disagreements: 0 of 14"), "{text}");
        // The JSON reads back as a baseline.
        let path = std::env::temp_dir().join(format!("bench-unit-{}.json", std::process::id()));
        write_json(&path, &r).unwrap();
        assert_eq!(read_baseline(&path).unwrap(), r.summary);
        std::fs::write(&path, "{\"format\": \"other\", \"summary\": []}").unwrap();
        let e = read_baseline(&path).unwrap_err().to_string();
        assert!(
            e.contains(&path.display().to_string()) && e.contains("format"),
            "{e}"
        );
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn options() {
        let args = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let o =
            BenchOptions::parse(&args(&["a", "b", "--json", "o.json", "--config", "c"])).unwrap();
        assert_eq!(o.dirs, [PathBuf::from("a"), PathBuf::from("b")]);
        assert_eq!(o.config, PathBuf::from("c"));
        assert_eq!(o.json, Some(PathBuf::from("o.json")));
        assert_eq!(o.baseline, None);
        assert!(BenchOptions::parse(&args(&[])).is_err());
        assert!(BenchOptions::parse(&args(&["a", "--json"]))
            .unwrap_err()
            .contains("--json"));
        assert!(BenchOptions::parse(&args(&["a", "--fast"]))
            .unwrap_err()
            .contains("--fast"));
        assert_eq!(
            BenchOptions::parse(&args(&["a", "--threads", "2"]))
                .unwrap()
                .threads,
            Some(2)
        );
        for bad in ["0", "9", "two"] {
            let e = BenchOptions::parse(&args(&["a", "--threads", bad])).unwrap_err();
            assert!(e.contains("--threads") && e.contains(bad), "{e}");
        }
        let d = BenchOptions::parse(&args(&["a"])).unwrap();
        assert_eq!(d.config, PathBuf::from(DEFAULT_CONFIG));
        assert!(resolve(&d.config).is_ok());
    }
}
