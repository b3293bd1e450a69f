//! The model's tick on the ticks of the shipped scenarios. Both tests are ignored (run them with
//! `--run-ignored only`):
//!
//! - `record_tick_params` runs every lockstep scenario in process and writes each tick's model
//!   parameters to `controller/src/model/tests/data/ticks.txt`, which the model's bit-identity
//!   test replays (`controller::model::tests::tick_path`);
//! - `model_update_timing` is the model-update benchmark (`bench/model_update.sh`): it times
//!   `WalkingModel::update` on those ticks and the in-process part of a tick before the solve
//!   (state check, model and solver updates, warm-start candidates) in a closed-loop run, and
//!   prints p50/p99/max. A measurement, not a test: it asserts nothing about time.

use std::path::PathBuf;
use std::time::Instant;

use controller::model::{TickParams, WalkingModel};
use controller::mpc::{Mpc, MpcError};
use shared_types::{monotonic_ns, Plan, RobotState};
use sim_bridge::runner::run_lockstep;
use sim_bridge::{PlanSource, PlanSourceError, Scenario};
use test_support::scenario_file;

/// The lockstep scenarios whose ticks are recorded.
const SCENARIOS: [&str; 7] = [
    "push_recovery",
    "push_two_steps",
    "walk_diagonal",
    "walk_forward",
    "walk_reverse",
    "walk_sideways",
    "walk_start_stop",
];

fn ticks_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../controller/src/model/tests/data/ticks.txt")
}

/// The in-process controller, keeping each tick's model parameters and the time from the call
/// to the start of the solve.
struct Recorder {
    mpc: Mpc,
    params: Vec<TickParams>,
    before_solve_ns: Vec<u64>,
}

impl PlanSource for Recorder {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        let start = monotonic_ns();
        match self.mpc.tick(state, plan) {
            Ok(_) => {
                self.before_solve_ns
                    .push(plan.timing.solve_start_ns.saturating_sub(start));
                self.params.extend(self.mpc.last_tick_params().copied());
                Ok(())
            }
            Err(MpcError::BadState(_)) => {
                self.mpc.fallback(state, plan);
                Ok(())
            }
            Err(e) => Err(PlanSourceError::NoPlan(e.to_string())),
        }
    }
}

fn run(name: &str) -> Recorder {
    let sc = Scenario::load(&scenario_file(&format!("{name}.toml"))).unwrap();
    let mut rec = Recorder {
        mpc: Mpc::new(&sc.robot, &sc.controller).unwrap(),
        params: Vec::new(),
        before_solve_ns: Vec::new(),
    };
    run_lockstep(&sc, &mut rec).unwrap();
    rec
}

#[test]
#[ignore = "writes controller/src/model/tests/data/ticks.txt"]
fn record_tick_params() {
    let mut out = String::new();
    for name in SCENARIOS {
        for p in run(name).params {
            out += &format!("{name} {}\n", p.to_record());
        }
    }
    std::fs::write(ticks_file(), out).unwrap();
}

/// `p50 / p99 / max` of `v` (µs).
fn stats(v: &mut [f64]) -> String {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    format!(
        "p50 {:7.2} µs  p99 {:7.2} µs  max {:7.2} µs  ({} samples)",
        at(0.5),
        at(0.99),
        v[v.len() - 1],
        v.len()
    )
}

#[test]
#[ignore = "a benchmark: bench/model_update.sh"]
fn model_update_timing() {
    let text = std::fs::read_to_string(ticks_file()).unwrap();
    let ticks: Vec<TickParams> = text
        .lines()
        .map(|l| TickParams::from_record(l.split_once(' ').unwrap().1).unwrap())
        .collect();
    let sc = Scenario::load(&scenario_file("push_recovery.toml")).unwrap();
    let mut model = WalkingModel::new(&sc.robot, &sc.controller);
    let passes = std::env::var("MODEL_UPDATE_PASSES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let mut us = Vec::with_capacity(passes * ticks.len());
    for pass in 0..=passes {
        for p in &ticks {
            let start = Instant::now();
            model.update(std::hint::black_box(p));
            let t = start.elapsed().as_secs_f64() * 1e6;
            // The first pass warms the caches up.
            if pass > 0 {
                us.push(t);
            }
        }
    }
    println!(
        "WalkingModel::update, {} recorded ticks × {passes}: {}",
        ticks.len(),
        stats(&mut us)
    );
    let rec = run("push_recovery");
    let mut before: Vec<f64> = rec
        .before_solve_ns
        .iter()
        .map(|&n| n as f64 * 1e-3)
        .collect();
    println!(
        "push_recovery in process, tick call → solve start: {}",
        stats(&mut before)
    );
}
