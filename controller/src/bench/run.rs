//! Running the bench: finding the config, reading every dump directory, and solving each
//! instance cold and warm ([`run`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use controller::config::ControllerConfig;
use controller::progress::Progress;
use miqp::instance::{self, Instance};
use miqp::{BranchAndBound, NodeSolver, Settings, UpdateError};

use super::json::{BenchReport, ScenarioRecord, SolveRecord, SolverSettings, TickRecord};
use super::meta::Meta;
use super::stats::{agree, report};
use super::{BenchError, BenchOptions};

/// How the report names the config: the path as given when relative (it says where in the
/// repository it is), else its file name only (an absolute path is a machine's, not the run's).
pub fn config_label(given: &Path) -> String {
    if given.is_absolute() {
        given
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    } else {
        given.display().to_string()
    }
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

/// A solver for the instance, with its floor, difference boxes and `branch_last` (as the
/// controller's).
fn setup(file: &Path, inst: &Instance, settings: Settings) -> Result<BranchAndBound, BenchError> {
    let mut bnb =
        BranchAndBound::new(&inst.problem, settings).map_err(|error| BenchError::Setup {
            file: file.to_path_buf(),
            error,
        })?;
    inst.apply_hints(&mut bnb)
        .map_err(|error| BenchError::Hints {
            file: file.to_path_buf(),
            error,
        })?;
    Ok(bnb)
}

/// The warm solve of one tick by the scenario's solver `warm` (set up on the first tick, and
/// anew when an instance does not fit it), as the controller solves it.
fn solve_warm(
    warm: &mut Option<BranchAndBound>,
    file: &Path,
    inst: &Instance,
    settings: Settings,
) -> Result<SolveRecord, BenchError> {
    let reused = match warm.as_mut() {
        Some(b) => update(b, inst).is_ok(),
        None => false,
    };
    if !reused {
        *warm = Some(setup(file, inst, settings)?);
    }
    let bnb = warm.as_mut().expect("set up above");
    // The controller started this tick from its previous tree: so does the replay (from the
    // previous file's solve, which is the previous tick's).
    if let Some(shift) = &inst.shift {
        if reused {
            bnb.set_shift(shift.clone())
                .map_err(|error| BenchError::Hints {
                    file: file.to_path_buf(),
                    error,
                })?;
            bnb.shift_tree();
        }
    }
    let candidates: Vec<&[f64]> = inst.warm_start.iter().map(Vec::as_slice).collect();
    Ok(SolveRecord::new(&bnb.solve(&candidates, None)))
}

/// Solves every tick of one scenario cold and warm.
fn solve_scenario(
    sc: Loaded,
    solver: Settings,
    settings: &SolverSettings,
    progress: &Progress,
) -> Result<ScenarioRecord, BenchError> {
    progress.note(&format!(
        "bench: {} ({} instances, {})",
        sc.name,
        sc.files.len(),
        sc.dir.display()
    ));
    progress.set_message(sc.name.clone());
    let started = Instant::now();
    let mut ticks = Vec::with_capacity(sc.files.len());
    // Warm: one solver for the whole run, as in the controller (it keeps what it learnt on the
    // previous tick, e.g. the dense node solver's root working set), updated with each tick's
    // data and given the tick's candidates.
    let mut warm_bnb: Option<BranchAndBound> = None;
    for (file, inst) in &sc.files {
        // Cold: a fresh solver, no candidates.
        let cold = SolveRecord::new(&setup(file, inst, solver)?.solve(&[], None));
        let warm = solve_warm(&mut warm_bnb, file, inst, solver)?;
        ticks.push(TickRecord {
            file: file
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            candidates: inst.warm_start.len(),
            agree: agree(&cold, &warm, settings),
            cold,
            warm,
        });
        progress.inc(1);
    }
    progress.note(&format!(
        "bench: {} done in {:.1} s",
        sc.name,
        started.elapsed().as_secs_f64()
    ));
    Ok(ScenarioRecord {
        name: sc.name,
        ticks,
    })
}

/// Reads the config and every instance, then solves each instance cold and warm. Progress goes
/// to stderr: a line per scenario started and done, and on a terminal a progress line of the
/// instances solved.
pub fn run(opts: &BenchOptions) -> Result<BenchReport, BenchError> {
    let config = &opts.config;
    let mut cfg =
        ControllerConfig::load_with(config, &opts.overrides).map_err(BenchError::Config)?;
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
    let solver = cfg.solver.settings();
    let loaded = load_all(&opts.dirs)?;
    let meta = Meta::collect(settings.threads);
    let total = loaded.iter().map(|l| l.files.len() as u64).sum();
    let progress = Progress::new(total, "bench: ticks solved");
    let scenarios = loaded
        .into_iter()
        .map(|sc| solve_scenario(sc, solver, &settings, &progress))
        .collect::<Result<Vec<_>, _>>()?;
    drop(progress);
    Ok(report(
        meta,
        config_label(&opts.config),
        settings,
        scenarios,
    ))
}
