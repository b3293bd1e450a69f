//! `sim-bridge --scenario FILE.toml --out DIR [options]`
//!
//! Runs a scenario and writes its outputs (docs/outputs.md). By default the controller runs as a
//! second process over iceoryx2: the bridge starts `controller run` as a child (the `controller`
//! file next to this executable unless `--controller-bin`), with the scenario's robot and
//! controller files and a fresh `--ipc-prefix`, and ends it at the end of the run. `--attach`
//! talks to a controller started separately with the same `--ipc-prefix`/`--service-root`;
//! `--in-process` runs the controller in this process (lockstep only, deterministic).
//!
//! SIGINT/SIGTERM stop the run: the outputs of what was simulated are written (flagged
//! `interrupted` in the summary), the child is ended with SIGTERM and reaped, and the exit code is
//! 0. Exit codes: 0 success (a fall is a result, reported in the summary), 1 the scenario or the
//! run failed or the controller child did not exit cleanly, 2 usage errors.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use sim_bridge::coprocess::{
    default_controller_bin, unique_prefix, ControllerCommand, Coprocess, CoprocessOptions, IpcNames,
};
use sim_bridge::report::{self, Summary};
use sim_bridge::runner::{self, RunLog};
use sim_bridge::scenario::{Backend, Clock, Scenario};

const USAGE: &str = "usage: sim-bridge --scenario FILE.toml --out DIR
    [--in-process | --attach] [--clock lockstep|realtime]
    [--controller-bin PATH] [--ipc-prefix P] [--service-root R]
    [--plan-timeout-ms MS] [--ready-timeout-ms MS] [--rt-priority N]
    [--dump-miqp DIR] [--simulator reduced|mujoco]

  (default)          start `controller run` as a child process over iceoryx2
  --in-process       run the controller in this process (lockstep only)
  --attach           connect to a `controller run` started with the same prefix and root
  --clock            override the scenario's clock
  --controller-bin   the controller executable (default: `controller` next to sim-bridge)
  --ipc-prefix       iceoryx2 file prefix (default: a fresh unique one)
  --service-root     root of the service names (default: miqp_walk)
  --plan-timeout-ms  lockstep: longest wait for one plan (default 30000)
  --ready-timeout-ms longest wait for the controller to be ready (default 30000)
  --rt-priority      realtime: run the bridge's loop under SCHED_FIFO at N (1-99; default off)
  --dump-miqp        the controller writes every tick's MIQP there";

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

#[derive(Debug, Default)]
struct Args {
    scenario: Option<PathBuf>,
    out: Option<PathBuf>,
    mode: Mode,
    clock: Option<Clock>,
    controller_bin: Option<PathBuf>,
    ipc_prefix: Option<String>,
    service_root: Option<String>,
    plan_timeout_ms: Option<u64>,
    ready_timeout_ms: Option<u64>,
    rt_priority: Option<i32>,
    dump_miqp: Option<PathBuf>,
    simulator: Option<Backend>,
    help: bool,
}

fn parse_ms(name: &str, v: &str) -> Result<u64, String> {
    match v.parse::<u64>() {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(format!(
            "{name} must be a positive whole number of ms, got \"{v}\""
        )),
    }
}

fn parse_args(mut it: impl Iterator<Item = String>) -> Result<Args, String> {
    let mut args = Args::default();
    let mut modes = Vec::new();
    while let Some(arg) = it.next() {
        let (flag, inline) = match arg.split_once('=') {
            Some((f, v)) if f.starts_with("--") => (f.to_string(), Some(v.to_string())),
            _ => (arg.clone(), None),
        };
        let mut value = |name: &str| -> Result<String, String> {
            // A following flag is not a value (`--out --in-process`); `--out=--x` is.
            let v = inline.clone().or_else(|| it.next()).unwrap_or_default();
            let is_flag = inline.is_none() && v.starts_with("--");
            if v.is_empty() || is_flag {
                Err(format!("{name} needs a value"))
            } else {
                Ok(v)
            }
        };
        match flag.as_str() {
            "--scenario" => args.scenario = Some(value("--scenario")?.into()),
            "--out" => args.out = Some(value("--out")?.into()),
            "--dump-miqp" => args.dump_miqp = Some(value("--dump-miqp")?.into()),
            "--controller-bin" => args.controller_bin = Some(value("--controller-bin")?.into()),
            "--ipc-prefix" => args.ipc_prefix = Some(value("--ipc-prefix")?),
            "--service-root" => args.service_root = Some(value("--service-root")?),
            "--plan-timeout-ms" => {
                let v = value("--plan-timeout-ms")?;
                args.plan_timeout_ms = Some(parse_ms("--plan-timeout-ms", &v)?);
            }
            "--ready-timeout-ms" => {
                let v = value("--ready-timeout-ms")?;
                args.ready_timeout_ms = Some(parse_ms("--ready-timeout-ms", &v)?);
            }
            "--rt-priority" => {
                let v = value("--rt-priority")?;
                args.rt_priority = Some(match v.parse::<i32>() {
                    Ok(n) if (1..=99).contains(&n) => n,
                    _ => return Err(format!("--rt-priority must be 1..=99, got \"{v}\"")),
                });
            }
            "--clock" => {
                let v = value("--clock")?;
                args.clock = Some(match v.as_str() {
                    "lockstep" => Clock::Lockstep,
                    "realtime" => Clock::Realtime,
                    _ => {
                        return Err(format!(
                            "--clock must be \"lockstep\" or \"realtime\", got \"{v}\""
                        ))
                    }
                });
            }
            "--simulator" => {
                let v = value("--simulator")?;
                args.simulator = Some(Backend::from_name(&v).ok_or_else(|| {
                    format!("--simulator must be \"reduced\" or \"mujoco\", got \"{v}\"")
                })?);
            }
            "--in-process" if inline.is_none() => modes.push(Mode::InProcess),
            "--attach" if inline.is_none() => modes.push(Mode::Attach),
            "--help" | "-h" if inline.is_none() => args.help = true,
            _ => return Err(format!("unknown argument \"{arg}\"")),
        }
    }
    if args.help {
        return Ok(args);
    }
    if args.scenario.is_none() {
        return Err("missing --scenario FILE.toml".into());
    }
    if args.out.is_none() {
        return Err("missing --out DIR".into());
    }
    match modes.as_slice() {
        [] => {}
        [m] => args.mode = *m,
        _ => return Err("--in-process and --attach exclude each other".into()),
    }
    if args.mode == Mode::InProcess {
        for (set, flag) in [
            (args.controller_bin.is_some(), "--controller-bin"),
            (args.ipc_prefix.is_some(), "--ipc-prefix"),
            (args.service_root.is_some(), "--service-root"),
            (args.plan_timeout_ms.is_some(), "--plan-timeout-ms"),
            (args.ready_timeout_ms.is_some(), "--ready-timeout-ms"),
            (args.rt_priority.is_some(), "--rt-priority"),
        ] {
            if set {
                return Err(format!(
                    "{flag} needs the co-process mode (not --in-process)"
                ));
            }
        }
    }
    if args.mode == Mode::Attach {
        if args.controller_bin.is_some() {
            return Err("--controller-bin starts a child: not with --attach".into());
        }
        if args.dump_miqp.is_some() {
            return Err(
                "--dump-miqp is passed to a child: with --attach give it to `controller run`"
                    .into(),
            );
        }
    }
    Ok(args)
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .init();

    let args = match parse_args(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("sim-bridge: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    if args.help {
        println!("{USAGE}");
        return ExitCode::SUCCESS;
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
    let Some(scenario_path) = args.scenario.clone() else {
        unreachable!("checked by parse_args");
    };
    let mut scenario = match Scenario::load(&scenario_path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("sim-bridge: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(b) = args.simulator {
        scenario.simulator = b;
    }
    if let Some(c) = args.clock {
        scenario.clock = c;
    }
    if args.mode == Mode::InProcess && scenario.clock == Clock::Realtime {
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
    let out = args.out.clone().expect("checked by parse_args");
    let (log, exit) = match args.mode {
        Mode::InProcess => {
            let mut source = match sim_bridge::in_process::InProcess::new(
                &scenario.robot,
                &scenario.controller,
                args.dump_miqp.as_deref(),
            ) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("sim-bridge: {e}");
                    return ExitCode::from(1);
                }
            };
            source.set_cancel_token(cancel.clone());
            (
                runner::run_lockstep_until(scenario, &mut source, stop),
                None,
            )
        }
        Mode::Child | Mode::Attach => {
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
            let started = if args.mode == Mode::Attach {
                Coprocess::attach(&opts, stop.clone())
            } else {
                let program = match args.controller_bin.clone() {
                    Some(p) => Ok(p),
                    None => default_controller_bin(),
                };
                program.and_then(|program| {
                    let abs = |p: &std::path::Path| std::fs::canonicalize(p).unwrap_or(p.into());
                    let cmd = ControllerCommand {
                        program,
                        config: abs(&scenario.controller_path),
                        robot: abs(&scenario.robot_path),
                        names,
                        dump_miqp: args.dump_miqp.clone(),
                    };
                    Coprocess::start(&cmd, &opts, stop.clone())
                })
            };
            let mut cp = match started {
                Ok(cp) => cp,
                Err(e) if stop.load(Ordering::Relaxed) => {
                    eprintln!("sim-bridge: {e}; nothing was run");
                    return ExitCode::SUCCESS;
                }
                Err(e) => {
                    eprintln!("sim-bridge: {e}");
                    return ExitCode::from(1);
                }
            };
            let log = match scenario.clock {
                Clock::Lockstep => runner::run_lockstep_until(scenario, &mut cp, stop),
                Clock::Realtime => {
                    // After the child started: it must not inherit the priority.
                    if let Some(p) = args.rt_priority {
                        match runner::set_fifo_priority(p) {
                            Ok(()) => tracing::info!(priority = p, "bridge loop under SCHED_FIFO"),
                            Err(e) => eprintln!("sim-bridge: warning: {e}"),
                        }
                    }
                    runner::run_realtime(scenario, &mut cp, stop)
                }
            };
            // End the child before writing (the outputs record how it ended).
            let exit = cp.shutdown();
            drop(cp);
            (log, exit)
        }
    };
    let log: RunLog = match log {
        Ok(l) => l,
        Err(e) => {
            eprintln!("sim-bridge: {e}");
            return ExitCode::from(1);
        }
    };
    let mut s = report::summarize(&scenario.name, &log);
    s.mode = args.mode.name().to_string();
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

fn print_summary(s: &Summary, out: &std::path::Path) {
    let how = format!("{}, {}", s.mode, s.clock);
    match s.fall_time_s {
        Some(t) => println!("{}: FELL at t = {t:.3} s ({how})", s.scenario),
        None if s.interrupted => println!(
            "{}: interrupted after {:.3} s, no fall ({how})",
            s.scenario, s.simulated_s
        ),
        None => println!(
            "{}: did not fall ({:.1} s, {how})",
            s.scenario, s.simulated_s
        ),
    }
    println!(
        "  steps: {}, mean CoM velocity over the last 2 s: [{:.3}, {:.3}] m/s, \
         velocity RMS error {:.3} m/s",
        s.steps, s.com_velocity_mean[0], s.com_velocity_mean[1], s.velocity_rms_error
    );
    println!(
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
    if let Some(ipc) = s.ipc_us {
        println!(
            "  state->plan round trip excluding the solve: p50 {:.0} us, p99 {:.0} us, max {:.0} us",
            ipc.p50, ipc.p99, ipc.max
        );
    }
    if let Some(a) = s.allocations_per_tick {
        println!(
            "  controller allocations per steady-state tick: max {}, mean {:.2}",
            a.max, a.mean
        );
    }
    if let Some(rt) = s.realtime {
        println!(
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
    println!(
        "  outputs in {}: summary.json, log.csv, plans.csv, top_view.png, timeseries.png",
        out.display()
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Args, String> {
        parse_args(args.iter().map(|s| s.to_string()))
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
        ])
        .unwrap();
        assert_eq!(a.scenario, Some("s.toml".into()));
        assert_eq!(a.out, Some("o".into()));
        assert_eq!(a.mode, Mode::InProcess);
        assert_eq!(a.simulator, Some(Backend::Reduced));
        assert!(parse(&["--scenario", "s.toml"])
            .unwrap_err()
            .contains("--out"));
        assert!(parse(&["--out", "o"]).unwrap_err().contains("--scenario"));
        assert!(parse(&["--scenario", "s", "--out", "o", "--fast"])
            .unwrap_err()
            .contains("--fast"));
        assert!(parse(&["--scenario", "--out", "o"])
            .unwrap_err()
            .contains("needs a value"));
        assert!(parse(&["--scenario", "s", "--out"])
            .unwrap_err()
            .contains("needs a value"));
        assert!(
            parse(&["--scenario", "s", "--out", "o", "--simulator", "gazebo"])
                .unwrap_err()
                .contains("gazebo")
        );
        assert!(parse(&["--help"]).unwrap().help);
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
        ])
        .unwrap();
        assert_eq!(a.mode, Mode::Child);
        assert_eq!(a.clock, Some(Clock::Realtime));
        assert_eq!(a.controller_bin, Some("/bin/c".into()));
        assert_eq!(a.ipc_prefix.as_deref(), Some("p_"));
        assert_eq!(a.service_root.as_deref(), Some("r"));
        assert_eq!(
            (a.plan_timeout_ms, a.ready_timeout_ms),
            (Some(500), Some(700))
        );
        let base = ["--scenario", "s", "--out", "o"];
        let with = |extra: &[&str]| {
            let mut v = base.to_vec();
            v.extend_from_slice(extra);
            parse(&v)
        };
        assert_eq!(with(&["--attach"]).unwrap().mode, Mode::Attach);
        assert!(with(&["--attach", "--in-process"])
            .unwrap_err()
            .contains("exclude"));
        assert!(with(&["--in-process", "--ipc-prefix", "p"])
            .unwrap_err()
            .contains("--ipc-prefix"));
        assert!(with(&["--attach", "--dump-miqp", "d"])
            .unwrap_err()
            .contains("--dump-miqp"));
        assert!(with(&["--plan-timeout-ms", "0"])
            .unwrap_err()
            .contains("positive"));
        assert!(with(&["--clock", "fast"]).unwrap_err().contains("fast"));
        assert!(with(&["--rt-priority", "0"])
            .unwrap_err()
            .contains("1..=99"));
    }
}
