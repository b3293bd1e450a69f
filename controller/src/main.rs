//! `controller`: the walking controller's command line.
//!
//! - `controller run [--config FILE] [--robot FILE] [--ipc-prefix P] [--service-root R]
//!   [--dump-miqp DIR]`: the control process, talking to the robot (or `sim-bridge`) over
//!   iceoryx2 until SIGINT/SIGTERM (exit code 0), see `controller::runtime`.
//! - `controller solve FILE.json [--time-limit-ms T] [--rel-gap G] [--abs-gap G]`: solves one
//!   `miqp-instance/1` file with our branch-and-bound and prints the result JSON (docs/outputs.md).
//! - `controller bench DIR [DIR...] [--config FILE] [--json OUT] [--baseline FILE] [--threads N]`:
//!   solves every
//!   tick of `--dump-miqp` directories cold and warm-started and prints time and node
//!   statistics per scenario, see the binary's `bench` module.
//!
//! The process's global allocator is [`CountingAllocator`]: it counts every allocation and, once
//! `controller run` is in its steady state, serves them from the real-time pool.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use bench::BenchOptions;

use controller::alloc::CountingAllocator;
use controller::ipc::Endpoint;
use controller::runtime::{self, RunOptions};
use miqp::{BranchAndBound, Settings};

mod bench;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Set by the SIGINT/SIGTERM handler; the control loop polls it.
static STOP: AtomicBool = AtomicBool::new(false);

const USAGE: &str = "usage:
  controller run [--config FILE] [--robot FILE] [--ipc-prefix P] [--service-root R] [--dump-miqp DIR]
      Run the controller over iceoryx2 until SIGINT/SIGTERM. Defaults: --config
      config/controller.toml, --robot config/robots/icub.toml, --service-root miqp_walk,
      iceoryx2's default prefix. RUST_LOG sets the log filter (default info).
  controller solve FILE.json [--time-limit-ms T] [--rel-gap G] [--abs-gap G] [--max-nodes N]
      Solve a miqp-instance/1 file and print the result as JSON.
  controller bench DIR [DIR...] [--config FILE] [--json OUT] [--baseline FILE] [--threads N]
      Solve every tick_*.json of each --dump-miqp directory (one scenario each) cold and
      warm-started, with the [solver] settings of --config (default config/controller.toml)
      and no deadline; print time and node statistics per scenario. --json writes every
      number, --baseline compares with such a file, --threads overrides [solver] threads
      (1: deterministic node counts). Exit code 1 if cold and warm disagree.";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("run") => match run_options(&args[1..]) {
            Ok(opts) => run(&opts),
            Err(msg) => {
                eprintln!("controller run: {msg}\n{USAGE}");
                ExitCode::from(2)
            }
        },
        Some("bench") => match BenchOptions::parse(&args[1..]) {
            Ok(opts) => match bench::main(&opts) {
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
            Err(msg) => {
                eprintln!("controller bench: {msg}\n{USAGE}");
                ExitCode::from(2)
            }
        },
        Some("solve") => match solve(&args[1..]) {
            Ok(code) => code,
            Err(msg) => {
                eprintln!("controller solve: {msg}\n{USAGE}");
                ExitCode::from(2)
            }
        },
        Some("-h") | Some("--help") => {
            println!("{USAGE}");
            ExitCode::SUCCESS
        }
        Some(other) => {
            eprintln!("controller: unknown command `{other}`\n{USAGE}");
            ExitCode::from(2)
        }
        None => {
            eprintln!("controller: missing command\n{USAGE}");
            ExitCode::from(2)
        }
    }
}

fn parse_value<T: std::str::FromStr>(flag: &str, v: Option<&String>) -> Result<T, String> {
    let v = v.ok_or_else(|| format!("{flag} needs a value"))?;
    v.parse()
        .map_err(|_| format!("{flag}: `{v}` is not a valid value"))
}

/// Parses the options of `controller run`.
fn run_options(args: &[String]) -> Result<RunOptions, String> {
    let mut opts = RunOptions {
        controller: PathBuf::from("config/controller.toml"),
        robot: PathBuf::from("config/robots/icub.toml"),
        endpoint: Endpoint::default(),
        dump_miqp: None,
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = || {
            it.next()
                .cloned()
                .ok_or_else(|| format!("{a} needs a value"))
        };
        match a.as_str() {
            "--config" => opts.controller = PathBuf::from(value()?),
            "--robot" => opts.robot = PathBuf::from(value()?),
            "--ipc-prefix" => opts.endpoint.prefix = Some(value()?),
            "--service-root" => opts.endpoint.service_root = value()?,
            "--dump-miqp" => opts.dump_miqp = Some(PathBuf::from(value()?)),
            s => return Err(format!("unknown argument `{s}`")),
        }
    }
    Ok(opts)
}

/// `controller run`: logging, the signal handler, then the control loop.
fn run(opts: &RunOptions) -> ExitCode {
    let log = controller::logging::init();
    let cancel = miqp::CancelToken::new();
    let solver_cancel = cancel.clone();
    if let Err(e) = ctrlc::set_handler(move || {
        STOP.store(true, Ordering::Relaxed);
        cancel.cancel();
    }) {
        eprintln!("controller run: cannot install the SIGINT/SIGTERM handler: {e}");
        return ExitCode::from(1);
    }
    let code = match runtime::run(opts, &STOP, &solver_cancel) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("controller run: {e}");
            ExitCode::from(1)
        }
    };
    drop(log);
    code
}

/// `controller solve`: returns the exit code, or a usage error.
fn solve(args: &[String]) -> Result<ExitCode, String> {
    let mut file: Option<PathBuf> = None;
    let mut settings = Settings::default();
    let mut time_limit: Option<Duration> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--time-limit-ms" => {
                let ms: f64 = parse_value(a, it.next())?;
                if !(ms.is_finite() && ms > 0.0) {
                    return Err(format!("--time-limit-ms must be positive, got {ms}"));
                }
                time_limit = Some(Duration::from_secs_f64(ms * 1e-3));
            }
            "--rel-gap" => settings = settings.rel_gap(parse_value(a, it.next())?),
            "--abs-gap" => settings = settings.abs_gap(parse_value(a, it.next())?),
            "--max-nodes" => settings = settings.max_nodes(parse_value(a, it.next())?),
            s if s.starts_with('-') => return Err(format!("unknown option `{s}`")),
            s => {
                if file.replace(PathBuf::from(s)).is_some() {
                    return Err("give exactly one instance file".to_string());
                }
            }
        }
    }
    let file = file.ok_or("missing instance file")?;
    let instance = match miqp::instance::read(&file) {
        Ok(i) => i,
        Err(e) => {
            eprintln!("controller solve: {e}");
            return Ok(ExitCode::from(1));
        }
    };
    let mut solver = match BranchAndBound::new(&instance.problem, settings) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("controller solve: {}: {e}", file.display());
            return Ok(ExitCode::from(1));
        }
    };
    if let Err(e) = instance.apply_hints(&mut solver) {
        eprintln!("controller solve: {}: {e}", file.display());
        return Ok(ExitCode::from(1));
    }
    let deadline = time_limit.map(|d| Instant::now() + d);
    let report = solver.solve(&[], deadline);
    println!(
        "{}",
        miqp::instance::result_json(&report, solver.solution())
    );
    Ok(ExitCode::SUCCESS)
}
