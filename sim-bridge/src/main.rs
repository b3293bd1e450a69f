//! `sim-bridge`: runs a scenario and writes its outputs (docs/outputs.md). `sim-bridge --help`
//! gives the usage; this file is where it is written.
//!
//! By default the controller runs as a second process over iceoryx2: the bridge starts
//! `controller run` as a child (the `controller` file next to this executable unless
//! `--controller-bin`), with the scenario's robot and controller files, the `--set controller.…`
//! and `robot.…` overrides and a fresh `--ipc-prefix`, and ends it at the end of the run.
//! `--attach` talks to a controller started separately with the same
//! `--ipc-prefix`/`--service-root`; `--in-process` runs the controller in this process (lockstep
//! only, deterministic).
//!
//! SIGINT/SIGTERM stop the run: the outputs of what was simulated are written (flagged
//! `interrupted` in the summary), the child is ended with SIGTERM and reaped, and the exit code is
//! 0. Exit codes: 0 success (a fall is a result, reported in the summary), 1 the scenario or the
//! run failed or the controller child did not exit cleanly, 2 usage errors.
//!
//! `sim-bridge stress` and `sim-bridge soak` are in `stress_cli.rs` (`sim_bridge::stress`).
//!
//! `sim-bridge sweep` runs the robustness sweep instead (`sim_bridge::sweep`, in process): exit
//! code 0 when it ran (falls are results), 1 when a run or an output failed, 2 usage errors. It
//! installs no signal handler: SIGINT ends it at once.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use clap::{CommandFactory, Parser, Subcommand, ValueEnum};
use controller::config::{Override, OverrideError, Role, PATH_RULE_HELP};
use sim_bridge::coprocess::{
    default_controller_bin, unique_prefix, ControllerCommand, Coprocess, CoprocessError,
    CoprocessOptions, IpcNames, SPIN_PRIORITY,
};
use sim_bridge::progress::RunWatch;
use sim_bridge::recording::{BridgeLog, RecordedLink, RecordedSource};
use sim_bridge::report::{self, ControllerExit, Summary};
use sim_bridge::runner::{self, RunError, RunLog};
use sim_bridge::scenario::{Backend, Clock, Scenario};
use sim_bridge::sweep::{SweepError, SweepOptions};

mod stress_cli;

/// `println!` that ignores a closed stdout: `sim-bridge … | head` is the reader's choice, not an
/// error to panic on.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// `--version`: the crate version and the git commit it was built from.
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("MIQP_GIT_COMMIT"),
    ")"
);

/// How the controller runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
enum Mode {
    #[default]
    Child,
    Attach,
    InProcess,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Child => "coprocess",
            Mode::Attach => "attach",
            Mode::InProcess => "in_process",
        }
    }
}

/// `--clock`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ClockArg {
    /// Simulated time waits for every plan (deterministic).
    Lockstep,
    /// The wall clock; the bridge never waits (co-process mode only).
    Realtime,
}

/// `--simulator`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum SimulatorArg {
    /// The cart-table model with real feet.
    Reduced,
    /// The MuJoCo multibody robot (the `mujoco` feature, docs/mujoco.md).
    Mujoco,
}

/// Run a scenario against the walking controller and write its outputs (summary.json, log.csv,
/// plans.csv, plots).
///
/// By default the bridge starts `controller run` as a child process and talks to it over
/// iceoryx2, giving it the scenario's robot and controller files and the --set controller.… and
/// robot.… overrides. Exit codes: 0 success (a fall is a result, reported in the summary), 1 the
/// scenario or the run failed, 2 usage errors. `sim-bridge sweep` runs the robustness sweep
/// instead.
#[derive(Parser, Debug)]
#[command(
    name = "sim-bridge",
    version = VERSION,
    after_help = PATH_RULE_HELP,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
struct Args {
    /// Another command instead of running a scenario.
    #[command(subcommand)]
    command: Option<Command>,
    /// The scenario file.
    #[arg(long, value_name = "FILE.toml", required = true)]
    scenario: Option<PathBuf>,
    /// Where the outputs go.
    #[arg(long, value_name = "DIR", required = true)]
    out: Option<PathBuf>,
    /// Run the controller in this process (lockstep only, deterministic).
    #[arg(long, conflicts_with = "attach")]
    in_process: bool,
    /// Connect to a `controller run` started with the same --ipc-prefix and --service-root.
    #[arg(long)]
    attach: bool,
    /// Override the scenario's clock.
    #[arg(long, value_enum)]
    clock: Option<ClockArg>,
    /// The controller executable [default: `controller` next to sim-bridge].
    #[arg(long, value_name = "PATH")]
    controller_bin: Option<PathBuf>,
    /// iceoryx2 file prefix [default: a fresh unique one].
    #[arg(long, value_name = "P")]
    ipc_prefix: Option<String>,
    /// Root of the service names [default: miqp_walk].
    #[arg(long, value_name = "R")]
    service_root: Option<String>,
    /// Lockstep: longest wait for one plan (ms) [default: 30000].
    #[arg(long, value_name = "MS", value_parser = clap::value_parser!(u64).range(1..))]
    plan_timeout_ms: Option<u64>,
    /// Longest wait for the controller to be ready (ms) [default: 30000].
    #[arg(long, value_name = "MS", value_parser = clap::value_parser!(u64).range(1..))]
    ready_timeout_ms: Option<u64>,
    /// Run the bridge's loop under SCHED_FIFO at this priority (1-99), in either clock (the
    /// controller child does not inherit it) [default: off].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(i32).range(1..=99))]
    rt_priority: Option<i32>,
    /// Lockstep, with --rt-priority: after sending a state, poll for the plan for up to this
    /// long (µs) at SCHED_FIFO priority 1 (below the controller's threads, which must run under
    /// SCHED_FIFO: they preempt the poll) before blocking on the plan event: the plan is seen
    /// within a microsecond instead of after a wake-up [default: 0, block at once].
    #[arg(long, value_name = "US", value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    spin_wait_us: Option<u64>,
    /// The controller writes every tick's MIQP there (miqp-instance/1 files).
    #[arg(long, value_name = "DIR")]
    dump_miqp: Option<PathBuf>,
    /// Record the bridge's view of the run (states sent, plans received, telemetry, configs)
    /// into this MCAP file (docs/outputs.md).
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
    /// The controller child records its own MCAP file there (`controller run --mcap`).
    #[arg(long, value_name = "FILE.mcap")]
    controller_mcap: Option<PathBuf>,
    /// Override the scenario's simulator backend.
    #[arg(long, value_enum)]
    simulator: Option<SimulatorArg>,
    /// Override one value of the scenario, controller or robot file (repeatable), e.g.
    /// scenario.duration_s=3, controller.solver.threads=1, robot.limits.max_step_length_m=0.25.
    /// The value is a TOML value; a bare word is taken as a string.
    #[arg(long = "set", value_name = "ROLE.KEY=VALUE", value_parser = any_role)]
    set: Vec<Override>,
}

/// The commands besides running a scenario.
#[derive(Subcommand, Debug)]
enum Command {
    /// The robustness sweep: pushes from standstill in 8 directions and while walking, each
    /// searched for the largest force the robot recovers from, against the capturability bound;
    /// walking in 8 directions and with changes of direction, against the tracking targets. Every
    /// run in process, lockstep, one solver thread. Writes sweep.json, sweep.txt and polar.png
    /// (docs/robustness.md). Exit codes: 0 the sweep ran (a fall is a result), 1 a run or an
    /// output failed, 2 usage errors.
    Sweep(SweepArgs),
    /// Deadline-miss stress: realtime co-process runs of a scenario under a matrix of faults
    /// (forced misses at 1 in 10, 5 and 2 ticks, bursts of 3 and 5, a stalled control thread,
    /// stress-ng on every core, delayed and dropped states), one run per row. Prints the table,
    /// writes stress.json, stress.txt and each run's outputs under OUT/<row>/ (docs/stress.md).
    /// Exit codes: 0 every row that must not fall did not fall and every state was answered, 1
    /// otherwise or when a row failed to run, 2 usage errors.
    Stress(stress_cli::StressArgs),
    /// Soak: a long lockstep co-process run with seeded random pushes (bounded by a committed
    /// sweep) and velocity commands; reports the controller's resident memory and the counters
    /// that must not grow. Writes soak.json, soak.txt, scenario.toml, summary.json, plans.csv and
    /// controller.log (docs/stress.md). Exit codes: 0 pass, 1 a fall, memory growth beyond the
    /// tolerance, a counter that grew or a failed run, 2 usage errors.
    Soak(stress_cli::SoakArgs),
    /// Measures the MuJoCo robot of $SIM_BRIDGE_MUJOCO_MODEL standing in its keyframe posture
    /// (mass, CoM height, soles, foot width, leg length) and prints them as the robot file's
    /// values (docs/mujoco.md). Needs the `mujoco` feature. Exit codes: 0 measured, 1 the model
    /// cannot be loaded or the feature is not built in.
    MujocoMeasure,
}

/// `sim-bridge sweep`.
#[derive(clap::Args, Debug)]
struct SweepArgs {
    /// The robot file.
    #[arg(long, value_name = "FILE.toml")]
    robot: PathBuf,
    /// The controller file (its solver.threads is set to 1).
    #[arg(long, value_name = "FILE.toml")]
    controller: PathBuf,
    /// Where the outputs go.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The reduced grid for CI: forward and left pushes from standstill, coarse bisection, one
    /// walking case.
    #[arg(long)]
    quick: bool,
    /// Worker threads, each running whole cases.
    #[arg(long, value_name = "N", default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=256))]
    jobs: u16,
    /// Keep every run's scenario.toml and summary.json under DIR/runs/<case>/<run>/.
    #[arg(long)]
    keep_runs: bool,
    /// Override one value of the controller or robot file (repeatable), e.g.
    /// robot.limits.max_step_length_m=0.25.
    #[arg(long = "set", value_name = "ROLE.KEY=VALUE", value_parser = controller_or_robot)]
    set: Vec<Override>,
}

fn any_role(text: &str) -> Result<Override, String> {
    text.parse().map_err(|e: OverrideError| e.message)
}

fn controller_or_robot(text: &str) -> Result<Override, String> {
    let o = any_role(text)?;
    match o.role {
        Role::Controller | Role::Robot => Ok(o),
        Role::Scenario => Err(
            "the sweep generates its scenarios: only controller.… and robot.… can be set".into(),
        ),
    }
}

impl Args {
    /// `--scenario` (required unless a command is given).
    fn scenario(&self) -> &Path {
        self.scenario.as_deref().expect("clap requires --scenario")
    }

    /// `--out` (required unless a command is given).
    fn out(&self) -> &Path {
        self.out.as_deref().expect("clap requires --out")
    }

    fn mode(&self) -> Mode {
        match (self.in_process, self.attach) {
            (true, _) => Mode::InProcess,
            (_, true) => Mode::Attach,
            _ => Mode::Child,
        }
    }

    /// The overrides the controller process needs (its own files).
    fn controller_overrides(&self) -> impl Iterator<Item = &Override> {
        self.set
            .iter()
            .filter(|o| matches!(o.role, Role::Controller | Role::Robot))
    }

    /// The combinations clap's declarations do not express.
    fn check(&self) -> Result<(), String> {
        if self.mode() == Mode::InProcess {
            for (set, flag) in [
                (self.controller_bin.is_some(), "--controller-bin"),
                (self.ipc_prefix.is_some(), "--ipc-prefix"),
                (self.service_root.is_some(), "--service-root"),
                (self.plan_timeout_ms.is_some(), "--plan-timeout-ms"),
                (self.ready_timeout_ms.is_some(), "--ready-timeout-ms"),
                (self.rt_priority.is_some(), "--rt-priority"),
                (self.spin_wait_us.is_some(), "--spin-wait-us"),
                (self.controller_mcap.is_some(), "--controller-mcap"),
            ] {
                if set {
                    return Err(format!(
                        "{flag} needs the co-process mode (not --in-process)"
                    ));
                }
            }
        }
        if self.spin_wait_us.is_some_and(|us| us > 0) && self.rt_priority.is_none() {
            return Err(
                "--spin-wait-us needs --rt-priority: a poll at normal priority would take the \
                 solver's CPU"
                    .into(),
            );
        }
        if self.mode() == Mode::Attach {
            if self.controller_bin.is_some() {
                return Err("--controller-bin starts a child: not with --attach".into());
            }
            if self.dump_miqp.is_some() {
                return Err(
                    "--dump-miqp is passed to a child: with --attach give it to `controller run`"
                        .into(),
                );
            }
            if self.controller_mcap.is_some() {
                return Err(
                    "--controller-mcap is passed to a child: with --attach give \
                            `controller run` --mcap"
                        .into(),
                );
            }
            if let Some(o) = self.controller_overrides().next() {
                return Err(format!(
                    "--set {} is passed to a child: with --attach give it to `controller run`",
                    o.given
                ));
            }
        }
        Ok(())
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(controller::progress::LogWriter)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .init();

    let args = Args::parse();
    match &args.command {
        Some(Command::Sweep(s)) => return sweep(s),
        Some(Command::Stress(s)) => return stress_cli::stress(s),
        Some(Command::Soak(s)) => return stress_cli::soak(s),
        Some(Command::MujocoMeasure) => return mujoco_measure(),
        None => {}
    }
    if let Err(e) = args.check() {
        Args::command()
            .error(clap::error::ErrorKind::ArgumentConflict, e)
            .exit();
    }
    let stop = Arc::new(AtomicBool::new(false));
    let cancel = miqp::CancelToken::new();
    {
        let stop = stop.clone();
        let cancel = cancel.clone();
        // SIGINT, SIGTERM (ctrlc's `termination` feature) and SIGHUP: stop the loop, and stop
        // an in-process solve at its next iteration (a tick of a long horizon can take minutes;
        // without this the signal waited for it). No effect in co-process mode: this process
        // solves nothing.
        if let Err(e) = ctrlc::set_handler(move || {
            stop.store(true, Ordering::Relaxed);
            cancel.cancel();
        }) {
            eprintln!("sim-bridge: cannot install the signal handler: {e}");
            return ExitCode::from(1);
        }
    }
    let mut scenario = match Scenario::load_with(args.scenario(), &args.set) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("sim-bridge: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(b) = args.simulator {
        scenario.simulator = match b {
            SimulatorArg::Reduced => Backend::Reduced,
            SimulatorArg::Mujoco => Backend::Mujoco,
        };
    }
    if let Some(c) = args.clock {
        scenario.clock = match c {
            ClockArg::Lockstep => Clock::Lockstep,
            ClockArg::Realtime => Clock::Realtime,
        };
    }
    if args.mode() == Mode::InProcess && scenario.clock == Clock::Realtime {
        eprintln!(
            "sim-bridge: clock = \"realtime\" needs the controller in another process; drop \
             --in-process (or use --clock lockstep)"
        );
        return ExitCode::from(2);
    }
    run(&args, &scenario, &stop, &cancel)
}

/// Runs the scenario in the chosen mode, writes the outputs and prints the summary.
fn run(
    args: &Args,
    scenario: &Scenario,
    stop: &Arc<AtomicBool>,
    cancel: &miqp::CancelToken,
) -> ExitCode {
    let out = args.out().to_path_buf();
    let mut mcap = match &args.mcap {
        Some(path) => {
            let overrides: Vec<Override> = args.controller_overrides().cloned().collect();
            match BridgeLog::open(
                path,
                args.scenario(),
                scenario,
                &overrides,
                args.mode().name(),
            ) {
                Ok(l) => Some(l),
                Err(e) => {
                    eprintln!("sim-bridge: {e}");
                    return ExitCode::from(1);
                }
            }
        }
        None => None,
    };
    let ran = match args.mode() {
        Mode::InProcess => {
            run_in_process(args, scenario, stop, cancel, mcap.as_mut()).map(|log| (log, None))
        }
        Mode::Child | Mode::Attach => run_coprocess(args, scenario, stop, mcap.as_mut()),
    };
    if let Some(m) = mcap {
        let r = m.finish();
        if let Some(e) = &r.error {
            eprintln!("sim-bridge: --mcap {}: {e}", r.path.display());
            return ExitCode::from(1);
        }
        tracing::info!(
            records = r.records,
            dropped = r.dropped,
            "MCAP file written"
        );
        if r.dropped > 0 {
            eprintln!(
                "sim-bridge: --mcap {}: {} records dropped (the writer fell behind)",
                r.path.display(),
                r.dropped
            );
        }
    }
    let (log, exit) = match ran {
        Ok(ran) => ran,
        Err(code) => return code,
    };
    let log: RunLog = match log {
        Ok(l) => l,
        Err(e) => {
            eprintln!("sim-bridge: {e}");
            return ExitCode::from(1);
        }
    };
    let mut s = report::summarize(&scenario.name, &log);
    s.mode = args.mode().name().to_string();
    s.controller_exit = exit;
    if let Err(e) = report::write_all(&out, &log, &s) {
        eprintln!("sim-bridge: {e}");
        return ExitCode::from(1);
    }
    print_summary(&s, &out);
    match s.controller_exit {
        Some(e) if e.code != Some(0) || e.killed => {
            eprintln!(
                "sim-bridge: the controller did not exit cleanly: code {:?}, signal {:?}{}",
                e.code,
                e.signal,
                if e.killed {
                    ", killed after the grace period"
                } else {
                    ""
                }
            );
            ExitCode::from(1)
        }
        _ => ExitCode::SUCCESS,
    }
}

/// The lockstep run with the controller in this process; `Err` is the exit code when the
/// controller cannot be built.
fn run_in_process(
    args: &Args,
    scenario: &Scenario,
    stop: &AtomicBool,
    cancel: &miqp::CancelToken,
    mcap: Option<&mut BridgeLog>,
) -> Result<Result<RunLog, RunError>, ExitCode> {
    let mut source = match sim_bridge::in_process::InProcess::new(
        &scenario.robot,
        &scenario.controller,
        args.dump_miqp.as_deref(),
    ) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("sim-bridge: {e}");
            return Err(ExitCode::from(1));
        }
    };
    source.set_cancel_token(cancel.clone());
    let (_bar, watch) = RunWatch::for_scenario(scenario);
    Ok(lockstep(
        scenario,
        &mut watch.watch(&mut source),
        mcap,
        stop,
    ))
}

/// The lockstep loop, through the recorder when there is one.
fn lockstep(
    scenario: &Scenario,
    source: &mut dyn runner::PlanSource,
    mcap: Option<&mut BridgeLog>,
    stop: &AtomicBool,
) -> Result<RunLog, RunError> {
    match mcap {
        Some(log) => {
            let mut rec = RecordedSource { inner: source, log };
            runner::run_lockstep_until(scenario, &mut rec, stop)
        }
        None => runner::run_lockstep_until(scenario, source, stop),
    }
}

/// The run with the controller in another process (started as a child, or attached to), then
/// its shutdown; `Err` is the exit code when the link or the child cannot be started (success
/// when a stop request interrupted the start).
fn run_coprocess(
    args: &Args,
    scenario: &Scenario,
    stop: &Arc<AtomicBool>,
    mcap: Option<&mut BridgeLog>,
) -> Result<(Result<RunLog, RunError>, Option<ControllerExit>), ExitCode> {
    if let Err(e) = check_spin(args, scenario) {
        eprintln!("sim-bridge: {e}");
        return Err(ExitCode::from(2));
    }
    let mut cp = match start_coprocess(args, scenario, stop) {
        Ok(cp) => cp,
        Err(e) if stop.load(Ordering::Relaxed) => {
            eprintln!("sim-bridge: {e}; nothing was run");
            return Err(ExitCode::SUCCESS);
        }
        Err(e) => {
            eprintln!("sim-bridge: {e}");
            return Err(ExitCode::from(1));
        }
    };
    // After the child started: it must not inherit the priority.
    if let Some(p) = args.rt_priority {
        match runner::set_fifo_priority(p) {
            Ok(()) => tracing::info!(priority = p, "bridge loop under SCHED_FIFO"),
            Err(e) => eprintln!("sim-bridge: warning: {e}"),
        }
    }
    let (bar, watch) = RunWatch::for_scenario(scenario);
    let mut watched = watch.watch(&mut cp);
    let log = match (scenario.clock, mcap) {
        (Clock::Lockstep, mcap) => lockstep(scenario, &mut watched, mcap, stop),
        (Clock::Realtime, Some(log)) => {
            let mut rec = RecordedLink {
                inner: &mut watched,
                log,
            };
            runner::run_realtime(scenario, &mut rec, stop)
        }
        (Clock::Realtime, None) => runner::run_realtime(scenario, &mut watched, stop),
    };
    drop((watch, bar));
    // End the child before writing (the outputs record how it ended).
    let exit = cp.shutdown();
    drop(cp);
    Ok((log, exit))
}

/// `--spin-wait-us` polls in the lockstep wait only, below the controller's threads: a child
/// controller must run under `SCHED_FIFO` above [`SPIN_PRIORITY`] (an attached one is the
/// user's to start so).
fn check_spin(args: &Args, scenario: &Scenario) -> Result<(), String> {
    if args.spin_wait_us.is_none_or(|us| us == 0) {
        return Ok(());
    }
    if scenario.clock != Clock::Lockstep {
        return Err(
            "--spin-wait-us polls in the lockstep wait for a plan: not with the \
                    realtime clock"
                .into(),
        );
    }
    let prio = scenario.controller.runtime.sched_fifo_priority;
    if args.mode() == Mode::Child && prio <= SPIN_PRIORITY {
        return Err(format!(
            "--spin-wait-us needs the controller under SCHED_FIFO above priority \
             {SPIN_PRIORITY}, so that it preempts the poll (--set \
             controller.runtime.sched_fifo_priority=50), got {prio}"
        ));
    }
    Ok(())
}

/// Opens the link and starts the controller as a child, or attaches to a running one.
fn start_coprocess(
    args: &Args,
    scenario: &Scenario,
    stop: &Arc<AtomicBool>,
) -> Result<Coprocess, CoprocessError> {
    let names = IpcNames {
        prefix: args.ipc_prefix.clone().unwrap_or_else(unique_prefix),
        root: args
            .service_root
            .clone()
            .unwrap_or_else(|| shared_types::services::DEFAULT_ROOT.to_string()),
    };
    let mut opts = CoprocessOptions::new(names.clone());
    if let Some(ms) = args.plan_timeout_ms {
        opts.plan_timeout = Duration::from_millis(ms);
    }
    if let Some(ms) = args.ready_timeout_ms {
        opts.ready_timeout = Duration::from_millis(ms);
    }
    if let Some(us) = args.spin_wait_us {
        opts.spin_wait = Duration::from_micros(us);
    }
    if args.mode() == Mode::Attach {
        return Coprocess::attach(&opts, stop.clone());
    }
    let program = match args.controller_bin.clone() {
        Some(p) => p,
        None => default_controller_bin()?,
    };
    let abs = |p: &std::path::Path| std::fs::canonicalize(p).unwrap_or(p.into());
    let cmd = ControllerCommand {
        program,
        config: abs(&scenario.controller_path),
        robot: abs(&scenario.robot_path),
        names,
        dump_miqp: args.dump_miqp.clone(),
        mcap: args.controller_mcap.clone(),
        overrides: args
            .controller_overrides()
            .map(|o| o.given.clone())
            .collect(),
    };
    Coprocess::start(&cmd, &opts, stop.clone())
}

/// `sim-bridge sweep`: runs the sweep, prints its table.
#[cfg(feature = "mujoco")]
fn mujoco_measure() -> ExitCode {
    let result = sim_bridge::mujoco::model_path()
        .and_then(|p| sim_bridge::mujoco::measure::measure(&p).map(|m| (p, m)));
    match result {
        Ok((path, m)) => {
            println!("# {}", path.display());
            println!("mass_kg = {:.2}", m.mass_kg);
            println!("com_height_m = {:.3}", m.com_height_m);
            println!("nominal_foot_width_m = {:.3}", m.foot_width_m);
            println!("foot.length_m = {:.3}", m.sole_m[0]);
            println!("foot.width_m = {:.3}", m.sole_m[1]);
            println!(
                "# CoM minus the feet's midpoint: [{:.4}, {:.4}] m",
                m.com_offset_m[0], m.com_offset_m[1]
            );
            println!(
                "# leg (hip to ankle pitch axes): straight {:.3} m, standing {:.3} m",
                m.leg_length_m, m.stance_leg_m
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("sim-bridge mujoco-measure: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(not(feature = "mujoco"))]
fn mujoco_measure() -> ExitCode {
    eprintln!(
        "sim-bridge mujoco-measure: the MuJoCo backend is not built in (build with --features \
         sim-bridge/mujoco, docs/mujoco.md)"
    );
    ExitCode::FAILURE
}

fn sweep(a: &SweepArgs) -> ExitCode {
    let opts = SweepOptions {
        robot: a.robot.clone(),
        controller: a.controller.clone(),
        out: a.out.clone(),
        quick: a.quick,
        jobs: usize::from(a.jobs),
        keep_runs: a.keep_runs,
        overrides: a.set.clone(),
        progress: true,
    };
    match sim_bridge::sweep::sweep(&opts) {
        Ok(report) => {
            print!("{}", sim_bridge::sweep::report::table(&report));
            say!(
                "outputs in {}: sweep.json, sweep.txt{}",
                a.out.display(),
                if sim_bridge::report::PLOTS {
                    ", polar.png"
                } else {
                    " (built without plots)"
                }
            );
            if report.run_errors > 0 {
                eprintln!(
                    "sim-bridge sweep: {} case(s) with a failed run (their errors are in \
                     sweep.json)",
                    report.run_errors
                );
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(SweepError::Usage(m)) => {
            eprintln!("sim-bridge sweep: {m}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("sim-bridge sweep: {e}");
            ExitCode::from(1)
        }
    }
}

fn print_summary(s: &Summary, out: &Path) {
    let how = format!("{}, {}", s.mode, s.clock);
    match s.fall_time_s {
        Some(t) => say!("{}: FELL at t = {t:.3} s ({how})", s.scenario),
        None if s.interrupted => say!(
            "{}: interrupted after {:.3} s, no fall ({how})",
            s.scenario,
            s.simulated_s
        ),
        None => say!(
            "{}: did not fall ({:.1} s, {how})",
            s.scenario,
            s.simulated_s
        ),
    }
    say!(
        "  steps: {}, mean CoM velocity over the last 2 s: [{:.3}, {:.3}] m/s, \
         velocity RMS error {:.3} m/s",
        s.steps,
        s.com_velocity_mean[0],
        s.com_velocity_mean[1],
        s.velocity_rms_error
    );
    say!(
        "  solve time p50 {} us, p99 {} us, max {} us; optimal ticks {}/{}, fallbacks {}, \
         deadline misses {}",
        s.solve_us.p50,
        s.solve_us.p99,
        s.solve_us.max,
        s.optimal_ticks,
        s.ticks,
        s.fallbacks,
        s.deadline_misses
    );
    if s.unavoidable_fall_ticks > 0 {
        say!(
            "  a fall was unavoidable within the model at {} ticks (terminal DCM slack up to \
             {:.3} m)",
            s.unavoidable_fall_ticks,
            s.terminal_slack_max_m.unwrap_or(0.0)
        );
    }
    if let Some(ipc) = s.ipc_us {
        say!(
            "  state->plan round trip excluding the solve: p50 {:.0} us, p99 {:.0} us, max {:.0} us",
            ipc.p50, ipc.p99, ipc.max
        );
    }
    if let Some(a) = s.allocations_per_tick {
        say!(
            "  controller allocations per steady-state tick: max {}, mean {:.2}",
            a.max,
            a.mean
        );
    }
    if let Some(rt) = s.realtime {
        say!(
            "  realtime: {} steps, started late p50 {:.0} us, p99 {:.0} us, max {:.0} us \
             ({} more than 1 ms late); {} states, {} unanswered, {} plans after the next state",
            rt.steps,
            rt.step_late_us.p50,
            rt.step_late_us.p99,
            rt.step_late_us.max,
            rt.late_steps,
            rt.states_published,
            rt.states_unanswered,
            rt.plans_after_next_state
        );
    }
    say!(
        "  outputs in {}: summary.json, log.csv, plans.csv{}",
        out.display(),
        if sim_bridge::report::PLOTS {
            ", top_view.png, timeseries.png"
        } else {
            " (built without plots)"
        }
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Args, String> {
        let a = Args::try_parse_from(std::iter::once("sim-bridge").chain(args.iter().copied()))
            .map_err(|e| e.to_string())?;
        a.check()?;
        Ok(a)
    }

    #[test]
    fn the_command_line_is_consistent() {
        Args::command().debug_assert();
    }

    #[test]
    fn arguments() {
        let a = parse(&[
            "--scenario",
            "s.toml",
            "--out=o",
            "--in-process",
            "--simulator",
            "reduced",
            "--set",
            "scenario.duration_s=3",
        ])
        .unwrap();
        assert_eq!(a.scenario(), Path::new("s.toml"));
        assert_eq!(a.out(), Path::new("o"));
        assert_eq!(a.mode(), Mode::InProcess);
        assert_eq!(a.simulator, Some(SimulatorArg::Reduced));
        assert_eq!(a.set[0].role, Role::Scenario);
        assert_eq!(a.controller_overrides().count(), 0);
        assert!(parse(&["--scenario", "s.toml"])
            .unwrap_err()
            .contains("--out"));
        assert!(parse(&["--out", "o"]).unwrap_err().contains("--scenario"));
        assert!(parse(&["--scenario", "s", "--out", "o", "--fast"])
            .unwrap_err()
            .contains("--fast"));
        assert!(parse(&["--scenario", "--out", "o"])
            .unwrap_err()
            .contains("--scenario"));
        assert!(parse(&["--scenario", "s", "--out"])
            .unwrap_err()
            .contains("--out"));
        assert!(
            parse(&["--scenario", "s", "--out", "o", "--simulator", "gazebo"])
                .unwrap_err()
                .contains("gazebo")
        );
        let e = parse(&["--scenario", "s", "--out", "o", "--set", "solver.threads=1"]);
        assert!(e.unwrap_err().contains("unknown role `solver`"));
    }

    #[test]
    fn coprocess_arguments() {
        let a = parse(&[
            "--scenario",
            "s.toml",
            "--out",
            "o",
            "--clock",
            "realtime",
            "--controller-bin",
            "/bin/c",
            "--ipc-prefix=p_",
            "--service-root",
            "r",
            "--plan-timeout-ms",
            "500",
            "--ready-timeout-ms",
            "700",
            "--rt-priority",
            "30",
            "--dump-miqp",
            "d",
            "--set",
            "controller.solver.threads=1",
            "--set",
            "robot.mass_kg=30.0",
        ])
        .unwrap();
        assert_eq!(a.mode(), Mode::Child);
        assert_eq!(a.clock, Some(ClockArg::Realtime));
        assert_eq!(a.controller_bin, Some("/bin/c".into()));
        assert_eq!(a.ipc_prefix.as_deref(), Some("p_"));
        assert_eq!(a.service_root.as_deref(), Some("r"));
        assert_eq!(
            (a.plan_timeout_ms, a.ready_timeout_ms),
            (Some(500), Some(700))
        );
        let forwarded: Vec<&str> = a.controller_overrides().map(|o| o.given.as_str()).collect();
        assert_eq!(
            forwarded,
            ["controller.solver.threads=1", "robot.mass_kg=30.0"]
        );
        let base = ["--scenario", "s", "--out", "o"];
        let with = |extra: &[&str]| {
            let mut v = base.to_vec();
            v.extend_from_slice(extra);
            parse(&v)
        };
        assert_eq!(with(&["--attach"]).unwrap().mode(), Mode::Attach);
        assert!(with(&["--attach", "--in-process"])
            .unwrap_err()
            .contains("cannot be used with"));
        assert!(with(&["--in-process", "--ipc-prefix", "p"])
            .unwrap_err()
            .contains("--ipc-prefix"));
        assert!(with(&["--attach", "--dump-miqp", "d"])
            .unwrap_err()
            .contains("--dump-miqp"));
        assert!(with(&["--attach", "--set", "controller.solver.threads=1"])
            .unwrap_err()
            .contains("controller run"));
        assert!(with(&["--plan-timeout-ms", "0"])
            .unwrap_err()
            .contains("--plan-timeout-ms"));
        assert!(with(&["--clock", "fast"]).unwrap_err().contains("fast"));
        assert!(with(&["--rt-priority", "0"])
            .unwrap_err()
            .contains("1..=99"));
        assert!(with(&["--spin-wait-us", "100"])
            .unwrap_err()
            .contains("needs --rt-priority"));
        assert!(with(&["--in-process", "--spin-wait-us", "100"])
            .unwrap_err()
            .contains("--spin-wait-us needs the co-process mode"));
        let a = with(&["--spin-wait-us", "100", "--rt-priority", "60"]).unwrap();
        assert_eq!(a.spin_wait_us, Some(100));
        // The bridge records in every mode; the child's file only with a child.
        for mode in [&["--in-process"][..], &["--attach"], &[]] {
            let a = with(&[mode, &["--mcap", "b.mcap"][..]].concat()).unwrap();
            assert_eq!(a.mcap, Some("b.mcap".into()));
        }
        let a = with(&["--mcap", "b.mcap", "--controller-mcap", "c.mcap"]).unwrap();
        assert_eq!(a.controller_mcap, Some("c.mcap".into()));
        assert!(with(&["--in-process", "--controller-mcap", "c"])
            .unwrap_err()
            .contains("--controller-mcap needs the co-process mode"));
        assert!(with(&["--attach", "--controller-mcap", "c"])
            .unwrap_err()
            .contains("--controller-mcap is passed to a child"));
    }

    #[test]
    fn the_bridge_spins_only_in_lockstep_below_a_fifo_controller() {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config/scenarios/push_recovery.toml");
        let mut sc = Scenario::load(&file).unwrap();
        let args = |extra: &[&str]| {
            let mut v = vec!["--scenario", "s", "--out", "o", "--rt-priority", "60"];
            v.extend_from_slice(extra);
            Args::try_parse_from(std::iter::once("sim-bridge").chain(v)).unwrap()
        };
        let spin = args(&["--spin-wait-us", "1000"]);
        assert!(check_spin(&args(&[]), &sc).is_ok());
        assert!(check_spin(&args(&["--spin-wait-us", "0"]), &sc).is_ok());
        // The shipped controller file leaves SCHED_FIFO off.
        let e = check_spin(&spin, &sc).unwrap_err();
        assert!(
            e.contains("sched_fifo_priority=50") && e.contains("got 0"),
            "{e}"
        );
        sc.controller.runtime.sched_fifo_priority = 50;
        assert!(check_spin(&spin, &sc).is_ok());
        // An attached controller is the user's to start under SCHED_FIFO.
        sc.controller.runtime.sched_fifo_priority = 0;
        assert!(check_spin(&args(&["--spin-wait-us", "1000", "--attach"]), &sc).is_ok());
        sc.clock = Clock::Realtime;
        let e = check_spin(&spin, &sc).unwrap_err();
        assert!(e.contains("realtime clock"), "{e}");
    }
}
