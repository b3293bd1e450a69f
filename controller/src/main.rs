//! `controller`: the walking controller's command line. `controller --help` and
//! `controller <command> --help` give the usage; this file is where it is written.
//!
//! - `controller run`: the control process, talking to the robot (or `sim-bridge`) over iceoryx2
//!   until SIGINT/SIGTERM (exit code 0), see `controller::runtime`: the first signal brings the
//!   robot to rest first (bounded by `runtime.stop_timeout_s`), a second one exits at once.
//! - `controller solve`: solves one `miqp-instance/1` file (docs/outputs.md) with our
//!   branch-and-bound and prints the result JSON.
//! - `controller bench`: solves every tick of `--dump-miqp` directories cold and warm-started
//!   and prints time and node statistics per scenario, see the binary's `bench` module.
//! - `controller cleanup`: removes what crashed runs of one iceoryx2 prefix left behind.
//! - `controller check-rt`: whether this machine grants what the files' `[runtime]` asks, see
//!   `controller::check_rt`.
//! - `controller cmd`: live velocity commands and the controlled stop for a running controller,
//!   see the binary's `cmd` module.
//! - `controller replay`: re-runs a `--mcap` file's states through the MPC and compares the
//!   plans, see `controller::replay`.
//!
//! Exit codes: 0 success, 1 the command failed (`replay`: a plan did not match), 2 usage errors. `check-rt` reserves 1 for its
//! verdict (the configuration cannot be honoured), so a file it cannot use is a usage error (2).
//!
//! The process's global allocator is [`CountingAllocator`]: it counts every allocation and, once
//! `controller run` is in its steady state, serves them from the real-time pool.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use bench::BenchOptions;
use clap::{Args, Parser, Subcommand};
use controller::alloc::CountingAllocator;
use controller::config::{Override, Role, PATH_RULE_HELP};
use controller::ipc::Endpoint;
use controller::runtime::{self, RunOptions};
use miqp::{BranchAndBound, Settings};

mod bench;
mod cmd;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// SIGINT/SIGTERM received, counted by the handler; the control loop polls it.
static SIGNALS: AtomicU32 = AtomicU32::new(0);

/// `--version`: the crate version and the git commit it was built from.
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("MIQP_GIT_COMMIT"),
    ")"
);

/// The MIQP walking controller.
#[derive(Parser, Debug)]
#[command(name = "controller", version = VERSION, after_help = PATH_RULE_HELP)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the controller over iceoryx2 until SIGINT/SIGTERM.
    ///
    /// The first SIGINT/SIGTERM (or `controller cmd --stop`) brings the robot to rest in double
    /// support, at most runtime.stop_timeout_s, then exits with code 0; a second signal (or
    /// `cmd --stop --now`) exits at once. RUST_LOG sets the log filter (default info).
    #[command(after_help = PATH_RULE_HELP)]
    Run(RunArgs),
    /// Solve a miqp-instance/1 file and print the result as JSON.
    Solve(SolveArgs),
    /// Time the branch-and-bound on the MIQPs of whole runs, cold and warm-started.
    ///
    /// Solves every tick_*.json of each --dump-miqp directory (one scenario each) cold and
    /// warm-started, with the [solver] settings of --config and no deadline, and prints time and
    /// node statistics per scenario. Exit code 1 if cold and warm disagree.
    #[command(after_help = PATH_RULE_HELP)]
    Bench(BenchArgs),
    /// Remove what crashed runs of one iceoryx2 prefix left behind.
    ///
    /// Removes the resources of the prefix's dead nodes (processes ended by kill -9 or a crash);
    /// then, if no process of the prefix is running, every file of the prefix under /dev/shm and
    /// /tmp/iceoryx2. While a controller or bridge of the prefix runs, only dead nodes are
    /// cleaned and the command exits with code 1, naming the running processes. A start with the
    /// same prefix also cleans dead nodes; this is the on-demand version.
    Cleanup(CleanupArgs),
    /// Check whether this machine grants what the controller file's [runtime] asks.
    ///
    /// Loads the files as `controller run` does, then checks locked memory, SCHED_FIFO at the
    /// configured priorities (tried on a throwaway thread), RT throttling, the CPUs of
    /// cpu_affinity (online, pinning, isolation, governor), the clock source, the kernel's
    /// preemption model, room in /dev/shm, and whether logind removes the user's shared memory.
    /// Prints one line per check (ok, warning or fail) with a fix under each that is not ok.
    /// Exit codes: 0 everything the configuration asks is granted (warnings allowed), 1 something
    /// it asks is not, 2 usage errors or a file that cannot be used.
    #[command(name = "check-rt", after_help = PATH_RULE_HELP)]
    CheckRt(FileArgs),
    /// Send live velocity commands (or a stop) to a running controller, like a joystick node.
    ///
    /// --vel VX VY publishes at --rate Hz until Ctrl-C or --for seconds (--once: one command):
    /// the controller tracks it (clamped to the robot's limits.max_velocity) instead of the robot
    /// side's vel_ref, and falls back to zero once commands stop for runtime.command_timeout_ms.
    /// --release hands the reference back to the robot side. --stop brings the robot to rest,
    /// then the controller exits (--now: at once). Prints what the controller did, from its
    /// telemetry. Exit codes: 0 done, 1 no controller answered under the prefix and root (or it
    /// did not exit after --stop), 2 usage errors.
    Cmd(cmd::CmdArgs),
    /// Re-run the states of a `--mcap` file through the controller and compare the plans.
    ///
    /// Builds the MPC from the configs recorded in the file (or --config/--robot) with
    /// solver.threads = 1 and no deadline, feeds it the recorded states in order (session starts
    /// reset it, recorded fallbacks are replayed as fallbacks, not solved, and solves the
    /// deadline stopped uncertified are re-run to their recorded node count) and prints, tick by
    /// tick, whether its plan matches the recorded one (largest difference over CoM, CoP,
    /// supports, feet and footsteps at most 1e-9, same status and contact sequence), then a
    /// summary. Exit codes: 0 every plan matched, 1 a mismatch or an unreadable file, 2 usage
    /// errors.
    Replay(ReplayArgs),
}

/// The options of `controller replay`.
#[derive(Args, Debug)]
struct ReplayArgs {
    /// The MCAP file (`controller run --mcap` or `sim-bridge --mcap`).
    #[arg(value_name = "FILE.mcap")]
    file: PathBuf,
    /// A controller file instead of the one recorded in the file.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// A robot file instead of the one recorded in the file.
    #[arg(long, value_name = "FILE")]
    robot: Option<PathBuf>,
    /// Print only the ticks that do not match, and the summary.
    #[arg(long)]
    mismatches_only: bool,
}

/// The robot and controller files and their overrides, as `controller run` reads them.
#[derive(Args, Debug)]
struct FileArgs {
    /// The controller file.
    #[arg(long, value_name = "FILE", default_value = "config/controller.toml")]
    config: PathBuf,
    /// The robot file.
    #[arg(long, value_name = "FILE", default_value = "config/robots/icub.toml")]
    robot: PathBuf,
    /// Override one value of the controller or robot file (repeatable), e.g.
    /// controller.solver.threads=1 or robot.limits.max_step_length_m=0.25. The value is a TOML
    /// value; a bare word is taken as a string.
    #[arg(long = "set", value_name = "ROLE.KEY=VALUE", value_parser = controller_or_robot)]
    set: Vec<Override>,
}

/// The options of `controller cleanup`.
#[derive(Args, Debug)]
struct CleanupArgs {
    /// The iceoryx2 file prefix (required: iceoryx2's default domain is shared with other
    /// applications and never swept).
    #[arg(long, value_name = "P")]
    ipc_prefix: String,
}

/// The options of `controller run`.
#[derive(Args, Debug)]
struct RunArgs {
    #[command(flatten)]
    files: FileArgs,
    /// iceoryx2 file prefix (default: iceoryx2's own).
    #[arg(long, value_name = "P")]
    ipc_prefix: Option<String>,
    /// Root of the service names.
    #[arg(long, value_name = "R", default_value = shared_types::services::DEFAULT_ROOT)]
    service_root: String,
    /// Write every tick's MIQP there (miqp-instance/1 files; allocates on every tick).
    #[arg(long, value_name = "DIR")]
    dump_miqp: Option<PathBuf>,
    /// Record the run (states, plans, telemetry, solver statistics, velocity references,
    /// configs) into this MCAP file, written by a thread of its own from a preallocated ring
    /// (docs/outputs.md).
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
}

/// The options of `controller solve`.
#[derive(Args, Debug)]
struct SolveArgs {
    /// The miqp-instance/1 file.
    #[arg(value_name = "FILE.json")]
    file: PathBuf,
    /// Time limit of the solve (ms).
    #[arg(long, value_name = "T", value_parser = positive_ms)]
    time_limit_ms: Option<f64>,
    /// Relative optimality gap (≥ 0).
    #[arg(long, value_name = "G", value_parser = non_negative)]
    rel_gap: Option<f64>,
    /// Absolute optimality gap (≥ 0).
    #[arg(long, value_name = "G", value_parser = non_negative)]
    abs_gap: Option<f64>,
    /// Node limit (≥ 1).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    max_nodes: Option<u32>,
}

/// The options of `controller bench` (given to the bench as [`BenchOptions`]).
#[derive(Args, Debug)]
struct BenchArgs {
    /// The dump directories, one per scenario (the directory's name is the scenario's).
    #[arg(value_name = "DIR", required = true)]
    dirs: Vec<PathBuf>,
    /// The controller file whose [solver] section sets the solver.
    #[arg(long, value_name = "FILE", default_value = bench::DEFAULT_CONFIG)]
    config: PathBuf,
    /// Write every number (every solve of every tick, the summary) to this JSON file.
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
    /// Compare with a previous --json file.
    #[arg(long, value_name = "FILE")]
    baseline: Option<PathBuf>,
    /// Threads per solve instead of the config's [solver] threads (1: deterministic node
    /// counts).
    #[arg(long, value_name = "N",
          value_parser = clap::value_parser!(u16).range(1..=miqp::MAX_THREADS as i64))]
    threads: Option<u16>,
    /// Override one value of the controller file (repeatable), e.g.
    /// controller.solver.rel_gap=1e-3. The value is a TOML value.
    #[arg(long = "set", value_name = "ROLE.KEY=VALUE", value_parser = controller_only)]
    set: Vec<Override>,
}

impl BenchArgs {
    fn options(self) -> BenchOptions {
        BenchOptions {
            dirs: self.dirs,
            config: self.config,
            json: self.json,
            baseline: self.baseline,
            threads: self.threads.map(usize::from),
            overrides: self.set,
        }
    }
}

/// Parses a `--set` that addresses one of `roles`.
fn override_for(text: &str, roles: &[Role]) -> Result<Override, String> {
    let o: Override = text
        .parse()
        .map_err(|e: controller::config::OverrideError| e.message)?;
    controller::config::check_roles(std::slice::from_ref(&o), roles).map_err(|e| e.message)?;
    Ok(o)
}

fn controller_or_robot(text: &str) -> Result<Override, String> {
    override_for(text, &[Role::Controller, Role::Robot])
}

fn controller_only(text: &str) -> Result<Override, String> {
    override_for(text, &[Role::Controller])
}

/// A time limit: more than 0 and at most one hour (a larger one overflowed the deadline).
fn positive_ms(text: &str) -> Result<f64, String> {
    let max = controller::config::MAX_DURATION_MS;
    match text.parse::<f64>() {
        Ok(ms) if ms.is_finite() && ms > 0.0 && ms <= max => Ok(ms),
        _ => Err(format!(
            "must be a number of ms above 0 and at most {max}, got `{text}`"
        )),
    }
}

fn non_negative(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(g) if g.is_finite() && g >= 0.0 => Ok(g),
        _ => Err(format!("must be a finite number ≥ 0, got `{text}`")),
    }
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Run(a) => run(&RunOptions {
            controller: a.files.config,
            robot: a.files.robot,
            endpoint: Endpoint {
                prefix: a.ipc_prefix,
                service_root: a.service_root,
            },
            dump_miqp: a.dump_miqp,
            overrides: a.files.set,
            mcap: a.mcap,
        }),
        Command::Replay(a) => replay(a),
        Command::CheckRt(a) => check_rt(&a),
        Command::Cmd(a) => cmd::main(&a),
        Command::Solve(a) => solve(&a),
        Command::Cleanup(a) => cleanup(&a),
        Command::Bench(a) => match bench::main(&a.options()) {
            Ok(0) => ExitCode::SUCCESS,
            Ok(n) => {
                eprintln!("controller bench: cold and warm disagree on {n} instance(s)");
                ExitCode::from(1)
            }
            Err(e) => {
                eprintln!("controller bench: {e}");
                ExitCode::from(1)
            }
        },
    }
}

/// `controller replay`: the comparison on stdout, errors on stderr.
fn replay(a: ReplayArgs) -> ExitCode {
    let opts = controller::replay::ReplayOptions {
        file: a.file,
        controller: a.config,
        robot: a.robot,
        mismatches_only: a.mismatches_only,
    };
    let mut out = std::io::stdout().lock();
    match controller::replay::replay(&opts, &mut out) {
        Ok(s) if s.all_match() => ExitCode::SUCCESS,
        Ok(_) => ExitCode::from(1),
        Err(e) => {
            eprintln!("controller replay: {e}");
            ExitCode::from(1)
        }
    }
}

/// `controller run`: logging, the signal handler, then the control loop.
fn run(opts: &RunOptions) -> ExitCode {
    let log = controller::logging::init();
    let cancel = miqp::CancelToken::new();
    let solver_cancel = cancel.clone();
    // The first signal starts the controlled stop (the solves go on); the second one ends the
    // loop at once and cancels a solve in progress.
    if let Err(e) = ctrlc::set_handler(move || {
        if SIGNALS.fetch_add(1, Ordering::Relaxed) >= 1 {
            cancel.cancel();
        }
    }) {
        eprintln!("controller run: cannot install the SIGINT/SIGTERM handler: {e}");
        return ExitCode::from(1);
    }
    let code = match runtime::run(opts, &SIGNALS, &solver_cancel) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("controller run: {e}");
            ExitCode::from(1)
        }
    };
    drop(log);
    code
}

/// `controller cleanup`: what crashed runs of the prefix left, removed; exit code 1 while a
/// process of the prefix runs or when something could not be removed.
fn cleanup(a: &CleanupArgs) -> ExitCode {
    let endpoint = Endpoint::with_prefix(a.ipc_prefix.clone());
    let report = match shared_types::protocol::cleanup(&endpoint) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("controller cleanup: {e}");
            return ExitCode::from(1);
        }
    };
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "prefix `{}`: {} dead node(s) cleaned up, {} file(s) removed",
        a.ipc_prefix,
        report.dead_nodes_removed,
        report.files_removed.len()
    );
    for p in &report.files_removed {
        let _ = writeln!(out, "  removed {}", p.display());
    }
    let mut failed = false;
    if !report.live_nodes.is_empty() {
        failed = true;
        for n in &report.live_nodes {
            let pid = n.pid.map_or("?".to_string(), |p| p.to_string());
            eprintln!(
                "controller cleanup: `{}` (pid {pid}) is still running under this prefix: \
                 stop it first; only dead nodes were cleaned",
                n.name
            );
        }
    }
    if report.dead_nodes_failed > 0 {
        failed = true;
        eprintln!(
            "controller cleanup: {} dead node(s) could not be cleaned (permissions?)",
            report.dead_nodes_failed
        );
    }
    if !report.left.is_empty() && report.live_nodes.is_empty() {
        failed = true;
        for p in &report.left {
            eprintln!("controller cleanup: could not remove {}", p.display());
        }
    }
    if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// `controller check-rt`: the files loaded as `controller run` loads them, then the report;
/// exit code 1 when the configuration cannot be honoured, 2 when a file cannot be used.
fn check_rt(a: &FileArgs) -> ExitCode {
    use controller::config::{ControllerConfig, RobotConfig};
    let loaded = RobotConfig::load_with(&a.robot, &a.set)
        .and_then(|robot| ControllerConfig::load_for_robot(&a.config, &a.set, &robot, &a.robot));
    let cfg = match loaded {
        Ok(c) => c,
        Err(e) => {
            eprintln!("controller check-rt: {e}");
            return ExitCode::from(2);
        }
    };
    let report = controller::check_rt::Report::of_machine(&cfg);
    let _ = writeln!(
        std::io::stdout().lock(),
        "check-rt: controller file {}, robot file {}\n{report}",
        a.config.display(),
        a.robot.display()
    );
    if report.honoured() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// `controller solve`: solves the file and prints the result; exit code 1 if it cannot.
fn solve(a: &SolveArgs) -> ExitCode {
    let mut settings = Settings::default();
    if let Some(g) = a.rel_gap {
        settings = settings.rel_gap(g);
    }
    if let Some(g) = a.abs_gap {
        settings = settings.abs_gap(g);
    }
    if let Some(n) = a.max_nodes {
        settings = settings.max_nodes(n);
    }
    let fail = |e: &dyn std::fmt::Display| {
        eprintln!("controller solve: {e}");
        ExitCode::from(1)
    };
    let instance = match miqp::instance::read(&a.file) {
        Ok(i) => i,
        Err(e) => return fail(&e),
    };
    let file = a.file.display();
    let mut solver = match BranchAndBound::new(&instance.problem, settings) {
        Ok(s) => s,
        Err(e) => return fail(&format!("{file}: {e}")),
    };
    if let Err(e) = instance.apply_hints(&mut solver) {
        return fail(&format!("{file}: {e}"));
    }
    let deadline = a
        .time_limit_ms
        .map(|ms| Instant::now() + Duration::from_secs_f64(ms * 1e-3));
    let report = solver.solve(&[], deadline);
    // A closed pipe (`controller solve F | head`) is the reader's choice, not an error to panic on.
    let json = miqp::instance::result_json(&report, solver.solution());
    let _ = writeln!(std::io::stdout().lock(), "{json}");
    ExitCode::SUCCESS
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn bench_arguments_become_bench_options() {
        let cli = Cli::try_parse_from([
            "controller",
            "bench",
            "a",
            "b",
            "--json",
            "o.json",
            "--config",
            "c",
            "--threads",
            "2",
            "--set",
            "controller.solver.rel_gap=1e-3",
        ])
        .unwrap();
        let Command::Bench(b) = cli.command else {
            panic!("not bench")
        };
        let o = b.options();
        assert_eq!(o.dirs, [PathBuf::from("a"), PathBuf::from("b")]);
        assert_eq!(o.config, PathBuf::from("c"));
        assert_eq!(o.json, Some(PathBuf::from("o.json")));
        assert_eq!((o.baseline, o.threads), (None, Some(2)));
        assert_eq!(o.overrides[0].key, "solver.rel_gap");
        let parse = |v: &[&str]| Cli::try_parse_from([&["controller", "bench"], v].concat());
        assert_eq!(
            parse(&["a"])
                .map(|c| match c.command {
                    Command::Bench(b) => b.config,
                    _ => PathBuf::new(),
                })
                .unwrap(),
            PathBuf::from(bench::DEFAULT_CONFIG)
        );
        for bad in [
            &["--threads", "1"][..],
            &["a", "--json"],
            &["a", "--threads", "0"],
            &["a", "--threads", "9"],
            &["a", "--threads", "two"],
            &["a", "--set", "robot.mass_kg=1"],
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
    }
}
