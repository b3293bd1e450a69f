//! The `sim-bridge stress` and `sim-bridge soak` commands of the binary (`main.rs`): their
//! arguments and how their results become the exit code. The work is `sim_bridge::stress`.
//!
//! Both install a SIGINT/SIGTERM handler: the run in progress ends, its children are ended and
//! reaped, the outputs of what ran are written, and the exit code says it failed (1).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use controller::config::{Override, OverrideError, Role};
use sim_bridge::coprocess::default_controller_bin;
use sim_bridge::stress::soak::{self, SoakOptions};
use sim_bridge::stress::{self, report, StressError, StressOptions};

/// `println!` that ignores a closed stdout.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($arg)*);
    }};
}

/// `sim-bridge stress`.
#[derive(clap::Args, Debug)]
pub struct StressArgs {
    /// The scenario file (its clock is set to realtime; its controller file needs
    /// solver.deadline_ms and runtime.hard_deadline_ms).
    #[arg(
        long,
        value_name = "FILE.toml",
        default_value = "config/scenarios/push_recovery_realtime.toml"
    )]
    scenario: PathBuf,
    /// Where the outputs go: stress.json, stress.txt and a folder per row.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The reduced matrix for CI: 1 in 5 misses, bursts of 3, the stall, stress-ng and dropped
    /// states.
    #[arg(long)]
    quick: bool,
    /// Run only this row (repeatable), e.g. --only burst_5.
    #[arg(long, value_name = "ROW")]
    only: Vec<String>,
    /// The controller executable [default: `controller` next to sim-bridge].
    #[arg(long, value_name = "PATH")]
    controller_bin: Option<PathBuf>,
    /// Run the bridge's loop under SCHED_FIFO at this priority (1-99) [default: off].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(i32).range(1..=99))]
    rt_priority: Option<i32>,
    /// Override one value of the scenario, controller or robot file of every row (repeatable).
    #[arg(long = "set", value_name = "ROLE.KEY=VALUE", value_parser = any_role)]
    set: Vec<Override>,
}

/// `sim-bridge soak`.
#[derive(clap::Args, Debug)]
pub struct SoakArgs {
    /// Simulated duration (s); the documented long run is 3600.
    #[arg(long, value_name = "S", default_value_t = 3600.0)]
    duration_s: f64,
    /// The seed of the random schedule.
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
    /// Where the outputs go.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The robot file.
    #[arg(
        long,
        value_name = "FILE.toml",
        default_value = "config/robots/icub.toml"
    )]
    robot: PathBuf,
    /// The controller file.
    #[arg(
        long,
        value_name = "FILE.toml",
        default_value = "config/controller.toml"
    )]
    controller: PathBuf,
    /// The sweep (sweep.json) whose recovered pushes bound the soak's.
    #[arg(long, value_name = "FILE.json", default_value = "bench/sweep.json")]
    sweep: PathBuf,
    /// Pushes are at most this fraction of the force the sweep recovered nearby (0: no pushes).
    #[arg(long, value_name = "F", default_value_t = 0.6)]
    push_fraction: f64,
    /// Velocity commands are uniform in the box of this fraction of the robot's
    /// limits.max_velocity_mps (1 = the limits).
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    velocity_fraction: f64,
    /// Largest allowed growth of the controller's resident memory, first to last sample (KiB).
    #[arg(long, value_name = "KIB", default_value_t = 1024)]
    rss_tolerance_kib: u64,
    /// The controller executable [default: `controller` next to sim-bridge].
    #[arg(long, value_name = "PATH")]
    controller_bin: Option<PathBuf>,
    /// Override one value of the controller or robot file (repeatable).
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
        Role::Scenario => {
            Err("the soak generates its scenario: only controller.… and robot.… can be set".into())
        }
    }
}

/// The stop flag, raised by SIGINT, SIGTERM and SIGHUP.
fn stop_flag(command: &str) -> Result<Arc<AtomicBool>, ExitCode> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    if let Err(e) = ctrlc::set_handler(move || s.store(true, Ordering::Relaxed)) {
        eprintln!("sim-bridge {command}: cannot install the signal handler: {e}");
        return Err(ExitCode::from(1));
    }
    Ok(stop)
}

fn controller_bin(given: &Option<PathBuf>) -> Result<PathBuf, String> {
    match given {
        Some(p) => Ok(p.clone()),
        None => default_controller_bin().map_err(|e| e.0),
    }
}

fn failure(command: &str, e: StressError) -> ExitCode {
    eprintln!("sim-bridge {command}: {e}");
    match e {
        StressError::Usage(_) => ExitCode::from(2),
        _ => ExitCode::from(1),
    }
}

/// `sim-bridge stress`: runs the matrix, prints its table.
pub fn stress(a: &StressArgs) -> ExitCode {
    let stop = match stop_flag("stress") {
        Ok(s) => s,
        Err(code) => return code,
    };
    let bin = match controller_bin(&a.controller_bin) {
        Ok(b) => b,
        Err(e) => return failure("stress", StressError::Usage(e)),
    };
    let opts = StressOptions {
        scenario: a.scenario.clone(),
        out: a.out.clone(),
        quick: a.quick,
        only: a.only.clone(),
        controller_bin: bin,
        overrides: a.set.clone(),
        rt_priority: a.rt_priority,
        progress: true,
    };
    match stress::stress(&opts, &stop) {
        Ok(r) => {
            say!("{}", report::table(&r));
            say!(
                "outputs in {}: stress.json, stress.txt, a folder per row\n",
                a.out.display()
            );
            if r.skipped_rows > 0 {
                eprintln!(
                    "sim-bridge stress: {} row(s) skipped (see the table): not a pass",
                    r.skipped_rows
                );
            }
            if r.failed_rows > 0 || stop.load(Ordering::Relaxed) {
                eprintln!("sim-bridge stress: {} row(s) failed", r.failed_rows);
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => failure("stress", e),
    }
}

/// `sim-bridge soak`: runs the soak, prints its result.
pub fn soak(a: &SoakArgs) -> ExitCode {
    let stop = match stop_flag("soak") {
        Ok(s) => s,
        Err(code) => return code,
    };
    let bin = match controller_bin(&a.controller_bin) {
        Ok(b) => b,
        Err(e) => return failure("soak", StressError::Usage(e)),
    };
    let opts = SoakOptions {
        robot: a.robot.clone(),
        controller: a.controller.clone(),
        sweep: a.sweep.clone(),
        out: a.out.clone(),
        duration_s: a.duration_s,
        seed: a.seed,
        push_fraction: a.push_fraction,
        velocity_fraction: a.velocity_fraction,
        rss_tolerance_kib: a.rss_tolerance_kib,
        controller_bin: bin,
        overrides: a.set.clone(),
    };
    match soak::soak(&opts, &stop) {
        Ok(r) => {
            say!("{}", soak::text_of(&r));
            say!(
                "outputs in {}: soak.json, soak.txt, scenario.toml, summary.json, plans.csv, \
                 controller.log\n",
                a.out.display()
            );
            if r.failures.is_empty() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => failure("soak", e),
    }
}
