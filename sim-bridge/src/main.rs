//! `sim-bridge --scenario FILE.toml --out DIR [--in-process] [--dump-miqp DIR] [--simulator NAME]`
//!
//! Runs a scenario and writes its outputs (DESIGN.md §5). Exit codes: 0 success (a fall is a
//! result, reported in the summary), 1 the scenario or the run failed, 2 usage errors (including
//! modes not built yet).

use std::path::PathBuf;
use std::process::ExitCode;

use sim_bridge::scenario::{Backend, Scenario};

const USAGE: &str = "usage: sim-bridge --scenario FILE.toml --out DIR [--in-process] \
                     [--dump-miqp DIR] [--simulator reduced|mujoco]";

#[derive(Debug, Default)]
struct Args {
    scenario: Option<PathBuf>,
    out: Option<PathBuf>,
    in_process: bool,
    dump_miqp: Option<PathBuf>,
    simulator: Option<Backend>,
    help: bool,
}

fn parse_args(mut it: impl Iterator<Item = String>) -> Result<Args, String> {
    let mut args = Args::default();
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
            "--simulator" => {
                let v = value("--simulator")?;
                args.simulator = Some(Backend::from_name(&v).ok_or_else(|| {
                    format!("--simulator must be \"reduced\" or \"mujoco\", got \"{v}\"")
                })?);
            }
            "--in-process" if inline.is_none() => args.in_process = true,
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
    let (Some(scenario_path), Some(out)) = (args.scenario, args.out) else {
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
    if !args.in_process {
        eprintln!("sim-bridge: co-process mode is not built yet; run with --in-process");
        return ExitCode::from(2);
    }
    let mut source = match sim_bridge::in_process::controller_source(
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
    let s = match sim_bridge::run_scenario(&scenario, source.as_mut(), &out) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("sim-bridge: {e}");
            return ExitCode::from(1);
        }
    };
    match s.fall_time_s {
        Some(t) => println!("{}: FELL at t = {t:.3} s", s.scenario),
        None => println!("{}: did not fall ({:.1} s)", s.scenario, s.simulated_s),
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
    println!(
        "  outputs in {}: summary.json, log.csv, top_view.png, timeseries.png",
        out.display()
    );
    ExitCode::SUCCESS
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
        assert!(a.in_process);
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
}
