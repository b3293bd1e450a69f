//! `sim-bridge soak`: a long lockstep co-process run with seeded random pushes and velocity
//! commands, watching the controller's resident memory and the counters that must not grow
//! (docs/stress.md).
//!
//! The schedule ([`schedule`]) is drawn from the seed by a SplitMix64 generator (`rng.rs`) and
//! written as a scenario (`scenario.toml` in the output directory, so a run can be repeated with
//! `sim-bridge --scenario`):
//! - velocity commands: 2 s standing, then segments of 2–6 s, each a stop (one in four) or a
//!   command uniform in the box of `velocity_fraction` times the robot's
//!   `limits.max_velocity_mps`;
//! - pushes of 0.1 s, the first at 3 s, then 3–6 s apart, in a uniform direction, of
//!   `U(0.3, 1) × push_fraction` times the force the committed sweep (`bench/sweep.json`)
//!   recovered in the nearest directions: the smallest of its pushes from standstill and while
//!   walking within 45° of it.
//!
//! While it runs, every 1/60 of the run (a minute of the hour) the bridge reads the controller's
//! `VmRSS` (`/proc/<pid>/status`) and its last telemetry, and once more after the last tick. The
//! first sample, after the first interval, is the start the growth is measured from (the first
//! ticks connect the peers and fill the allocation pool). The controller's final log line gives its IPC error
//! count.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use controller::config::{Override, RobotConfig, Role};
use serde::Serialize;
use shared_types::{Plan, RobotState, Telemetry};

/// The iceoryx2 loans of a tick (its plan and its telemetry), each one allocation.
pub const LOANS_PER_TICK: u64 = 2;

use super::proc::{logged_ipc_errors, logged_system_allocations, vm_rss_kib};
use super::report::shown;
use super::rng::Rng;
use super::session::Session;
use super::StressError;
use crate::coprocess::Coprocess;
use crate::progress::RunWatch;
use crate::report as run_report;
use crate::runner::{self, PlanSource, PlanSourceError, RunLog};
use crate::scenario::{Push, Scenario, VelocityStep};
use crate::sweep::meta::Meta;

/// The `format` of `soak.json`.
pub const FORMAT: &str = "miqp-soak/1";

/// Duration of every push (s), as in the sweep.
const PUSH_S: f64 = 0.1;

/// What to soak, and how.
#[derive(Clone, Debug, PartialEq)]
pub struct SoakOptions {
    /// The robot file.
    pub robot: PathBuf,
    /// The controller file.
    pub controller: PathBuf,
    /// The sweep whose recovered pushes bound the soak's.
    pub sweep: PathBuf,
    /// Where the outputs go.
    pub out: PathBuf,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// The seed of the schedule.
    pub seed: u64,
    /// Pushes are at most this fraction of the recovered force.
    pub push_fraction: f64,
    /// Velocity commands are within this fraction of the robot's largest velocity.
    pub velocity_fraction: f64,
    /// Largest allowed growth of the controller's resident memory from the first sample to the
    /// last (KiB).
    pub rss_tolerance_kib: u64,
    /// The `controller` executable.
    pub controller_bin: PathBuf,
    /// `--set controller.…` and `robot.…` overrides.
    pub overrides: Vec<Override>,
}

/// The recovered push forces of a sweep, by direction.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Recovered {
    /// `(direction in degrees, largest recovered force in N)` of every push case of the sweep.
    pub cases: Vec<(f64, f64)>,
}

impl Recovered {
    /// Reads the push cases of `sweep.json` (format `miqp-sweep/1`).
    pub fn load(path: &Path) -> Result<Recovered, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if v["format"] != "miqp-sweep/1" {
            return Err(format!(
                "{}: format {} is not a sweep (miqp-sweep/1)",
                path.display(),
                v["format"]
            ));
        }
        let mut cases = Vec::new();
        for group in ["standstill", "walking_pushes"] {
            for c in v[group].as_array().into_iter().flatten() {
                let angle = c["angle_deg"].as_f64();
                let force = c["search"]["max_recovered_n"].as_f64();
                if let (Some(a), Some(f)) = (angle, force) {
                    cases.push((a, f));
                }
            }
        }
        Ok(Recovered { cases })
    }

    /// The smallest recovered force within 45° of `angle_deg`.
    pub fn near(&self, angle_deg: f64) -> Option<f64> {
        self.cases
            .iter()
            .filter(|(a, _)| {
                let d = (a - angle_deg).rem_euclid(360.0);
                d.min(360.0 - d) <= 45.0 + 1e-9
            })
            .map(|(_, f)| *f)
            .reduce(f64::min)
    }
}

/// The seeded schedule: velocity commands and pushes.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    /// Velocity commands, sorted.
    pub velocity: Vec<VelocityStep>,
    /// Pushes, sorted.
    pub pushes: Vec<Push>,
}

/// Draws the schedule of `duration_s` from `seed` (see the module documentation).
pub fn schedule(
    seed: u64,
    duration_s: f64,
    max_velocity: [f64; 2],
    recovered: &Recovered,
    push_fraction: f64,
) -> Result<Schedule, String> {
    let mut rng = Rng::new(seed);
    let mut velocity = vec![VelocityStep {
        start_s: 0.0,
        vel_mps: [0.0, 0.0],
    }];
    let mut t = 2.0;
    while t < duration_s {
        let vel_mps = if rng.unit() < 0.25 {
            [0.0, 0.0]
        } else {
            [
                rng.range(-max_velocity[0], max_velocity[0]),
                rng.range(-max_velocity[1], max_velocity[1]),
            ]
        };
        velocity.push(VelocityStep {
            start_s: t,
            vel_mps,
        });
        t += rng.range(2.0, 6.0);
    }
    let mut pushes = Vec::new();
    let mut t = 3.0;
    while push_fraction > 0.0 && t + PUSH_S < duration_s {
        let angle = rng.range(0.0, 360.0);
        let limit = recovered.near(angle).ok_or_else(|| {
            format!(
                "the sweep has no recovered push within 45° of {angle:.0}°: give a full sweep \
                 (not --quick)"
            )
        })?;
        let f = rng.range(0.3, 1.0) * push_fraction * limit;
        let (s, c) = angle.to_radians().sin_cos();
        pushes.push(Push {
            start_s: t,
            duration_s: PUSH_S,
            force_n: [f * c, f * s],
        });
        t += rng.range(3.0, 6.0);
    }
    Ok(Schedule { velocity, pushes })
}

/// The scenario text of `sched`.
pub fn scenario_toml(
    opts: &SoakOptions,
    robot: &Path,
    controller: &Path,
    sched: &Schedule,
) -> String {
    let mut s = format!(
        "# sim-bridge soak --seed {} --duration-s {}: generated, do not edit.\n\
         name = \"soak_seed{}\"\nduration_s = {:?}\nclock = \"lockstep\"\nrobot = {:?}\n\
         controller = {:?}\n\n[simulator]\nbackend = \"reduced\"\ndcm_gain = 0.0\n",
        opts.seed,
        opts.duration_s,
        opts.seed,
        opts.duration_s,
        robot.display().to_string(),
        controller.display().to_string()
    );
    for v in &sched.velocity {
        let _ = write!(
            s,
            "\n[[velocity]]\nstart_s = {:?}\nvel_mps = [{:?}, {:?}]\n",
            v.start_s, v.vel_mps[0], v.vel_mps[1]
        );
    }
    for p in &sched.pushes {
        let _ = write!(
            s,
            "\n[[push]]\nstart_s = {:?}\nduration_s = {:?}\nforce_n = [{:?}, {:?}]\n",
            p.start_s, p.duration_s, p.force_n[0], p.force_n[1]
        );
    }
    s
}

/// What the bridge read at one instant of the run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Sample {
    /// Simulated time of the state just answered (s).
    pub t_s: f64,
    /// The controller's resident memory (KiB).
    pub rss_kib: Option<u64>,
    /// Its last telemetry.
    pub telemetry: Telemetry,
}

/// The lockstep plan source: the co-process, sampled every `every` ticks.
struct Sampled<'a> {
    cp: &'a mut Coprocess,
    pid: u32,
    every: u64,
    ticks: u64,
    last_t: f64,
    samples: Vec<Sample>,
    /// The most QPs clarabel solved for one plan.
    max_clarabel_solves: u32,
}

impl Sampled<'_> {
    fn sample(&mut self) {
        self.samples.push(Sample {
            t_s: self.last_t,
            rss_kib: vm_rss_kib(self.pid),
            telemetry: self.cp.telemetry().last.unwrap_or_default(),
        });
    }
}

impl PlanSource for Sampled<'_> {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        self.cp.plan(state, plan)?;
        self.max_clarabel_solves = self.max_clarabel_solves.max(plan.clarabel_solves);
        self.ticks += 1;
        self.last_t = state.t;
        if self.ticks.is_multiple_of(self.every) {
            self.sample();
        }
        Ok(())
    }

    fn round_trip(&self) -> Option<std::time::Duration> {
        PlanSource::round_trip(&*self.cp)
    }

    fn finish(&mut self, log: &mut RunLog) {
        PlanSource::finish(self.cp, log);
        self.sample();
    }
}

/// A counter at the first and the last sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Growth {
    /// At the first sample.
    pub start: u64,
    /// At the last.
    pub end: u64,
}

impl Growth {
    fn of(samples: &[Sample], f: impl Fn(&Telemetry) -> u64) -> Growth {
        Growth {
            start: samples.first().map_or(0, |s| f(&s.telemetry)),
            end: samples.last().map_or(0, |s| f(&s.telemetry)),
        }
    }

    /// It grew.
    pub fn grew(&self) -> bool {
        self.end > self.start
    }
}

/// The counters that must not grow.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Counters {
    /// Largest heap allocations of one steady-state tick (it grows when a tick needs more
    /// clarabel solves than any before: not a failure below `allocation_bound`).
    pub allocations_max_tick: Growth,
    /// What a tick's dependencies allocate at most: [`LOANS_PER_TICK`] plus one per QP clarabel
    /// solves, for the plan with the most (docs/realtime.md, section "Allocation-free steady state").
    pub allocation_bound: u64,
    /// States rejected by the controller's validation.
    pub states_rejected: Growth,
    /// Fallback plans.
    pub fallbacks: Growth,
    /// Deadline misses.
    pub deadline_misses: Growth,
    /// IPC errors of the controller (its final log line; `null` when it has none).
    pub ipc_errors: Option<u64>,
    /// Allocations of the steady state the system allocator served, not the real-time pool (the
    /// final log line): must be 0.
    pub system_allocations: Option<u64>,
}

/// Everything the soak measured (`soak.json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SoakReport {
    /// [`FORMAT`].
    pub format: &'static str,
    /// Where, when, on what.
    pub meta: Meta,
    /// The robot file.
    pub robot: String,
    /// The controller file.
    pub controller: String,
    /// The sweep the pushes are bounded by.
    pub sweep: String,
    /// Simulated duration asked (s).
    pub duration_s: f64,
    /// The seed.
    pub seed: u64,
    /// Pushes are at most this fraction of the recovered force.
    pub push_fraction: f64,
    /// Velocity commands within this fraction of the robot's largest velocity.
    pub velocity_fraction: f64,
    /// The largest velocity command per axis (m/s).
    pub velocity_max_mps: [f64; 2],
    /// RSS growth allowed (KiB).
    pub rss_tolerance_kib: u64,
    /// Pushes in the schedule.
    pub pushes: usize,
    /// Largest push (N).
    pub push_max_n: f64,
    /// Velocity commands in the schedule (stops included).
    pub velocity_commands: usize,
    /// Stops among them.
    pub stops: usize,
    /// The robot fell.
    pub fell: bool,
    /// When (s).
    pub fall_time_s: Option<f64>,
    /// Simulated time run (s).
    pub simulated_s: f64,
    /// Control ticks.
    pub ticks: usize,
    /// Touchdowns.
    pub steps: usize,
    /// Ticks certified optimal.
    pub optimal_ticks: usize,
    /// Solve time p50, p99, max (µs).
    pub solve_us: [u64; 3],
    /// The controller's resident memory at the first sample, the middle one and the last (KiB).
    pub rss_kib: [Option<u64>; 3],
    /// The counters that must not grow.
    pub counters: Counters,
    /// Every sample.
    pub samples: Vec<Sample>,
    /// Why the soak failed (empty: it passed).
    pub failures: Vec<String>,
    /// Wall time (s).
    pub elapsed_s: f64,
}

fn load_inputs(opts: &SoakOptions) -> Result<(RobotConfig, Recovered), StressError> {
    if let Some(o) = opts.overrides.iter().find(|o| o.role == Role::Scenario) {
        return Err(StressError::Usage(format!(
            "--set {}: the soak generates its scenario; only controller.… and robot.… can be set",
            o.given
        )));
    }
    if !(opts.duration_s.is_finite() && opts.duration_s >= 5.0) {
        return Err(StressError::Usage(format!(
            "--duration-s must be at least 5, got {}",
            opts.duration_s
        )));
    }
    if !(opts.velocity_fraction >= 0.0 && opts.velocity_fraction <= 1.0) {
        return Err(StressError::Usage(format!(
            "--velocity-fraction must be in [0, 1], got {}",
            opts.velocity_fraction
        )));
    }
    if !(opts.push_fraction >= 0.0 && opts.push_fraction <= 1.0) {
        return Err(StressError::Usage(format!(
            "--push-fraction must be in [0, 1] (0: no pushes), got {}",
            opts.push_fraction
        )));
    }
    let robot = RobotConfig::load_with(&opts.robot, &opts.overrides)?;
    let recovered = Recovered::load(&opts.sweep).map_err(StressError::Usage)?;
    Ok((robot, recovered))
}

/// Runs the soak of `opts` and writes `soak.json`, `soak.txt`, `scenario.toml`, `summary.json`,
/// `plans.csv` and `controller.log` into its `out`.
pub fn soak(opts: &SoakOptions, stop: &Arc<AtomicBool>) -> Result<SoakReport, StressError> {
    let start = Instant::now();
    let (robot, recovered) = load_inputs(opts)?;
    let max = robot.limits.max_velocity();
    let vmax = [
        max[0] * opts.velocity_fraction,
        max[1] * opts.velocity_fraction,
    ];
    let sched = schedule(
        opts.seed,
        opts.duration_s,
        vmax,
        &recovered,
        opts.push_fraction,
    )
    .map_err(StressError::Usage)?;
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let text = scenario_toml(opts, &abs(&opts.robot), &abs(&opts.controller), &sched);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |error| StressError::Io { path, error }
    };
    std::fs::create_dir_all(&opts.out).map_err(io(&opts.out))?;
    let path = opts.out.join("scenario.toml");
    std::fs::write(&path, &text).map_err(io(&path))?;
    let scenario = Scenario::parse_with(&path, &text, &opts.overrides)?;
    let sets: Vec<String> = opts.overrides.iter().map(|o| o.given.clone()).collect();
    let log_path = opts.out.join("controller.log");
    let mut session = Session::start(&opts.controller_bin, &scenario, &sets, &log_path, stop)
        .map_err(StressError::Usage)?;
    let pid = session.pid().expect("the controller runs");
    let ticks = (opts.duration_s / scenario.controller.horizon.period_s).round() as u64;
    let mut source = Sampled {
        cp: &mut session.cp,
        pid,
        every: (ticks / 60).max(1),
        ticks: 0,
        last_t: 0.0,
        samples: Vec::with_capacity(64),
        max_clarabel_solves: 0,
    };
    let session_stop = session.stop.clone();
    let (bar, watch) = RunWatch::for_scenario(&scenario);
    let ran = runner::run_lockstep_until(&scenario, &mut watch.watch(&mut source), &session_stop);
    drop((watch, bar));
    let samples = std::mem::take(&mut source.samples);
    let source_max_clarabel = source.max_clarabel_solves;
    let ended = session.controller_ended();
    let (exit, _) = session.close();
    let mut failures = Vec::new();
    if ended {
        failures.push(format!(
            "the controller exited during the run ({})",
            super::session::describe(exit)
        ));
    }
    let log = ran.map_err(|e| StressError::Usage(e.to_string()))?;
    if log.interrupted && !ended {
        failures.push("interrupted (SIGINT/SIGTERM)".into());
    }
    let mut summary = run_report::summarize(&scenario.name, &log);
    summary.mode = "coprocess".into();
    summary.controller_exit = exit;
    let run_io = |e: runner::RunError| StressError::Usage(e.to_string());
    run_report::write_summary(&opts.out.join("summary.json"), &summary).map_err(run_io)?;
    run_report::write_plans_csv(&opts.out.join("plans.csv"), &log).map_err(run_io)?;
    let ctl_log = std::fs::read_to_string(&log_path).unwrap_or_default();
    let ipc = (
        logged_ipc_errors(&ctl_log),
        logged_system_allocations(&ctl_log),
    );
    let threads = scenario.controller.solver.threads;
    let report = build_report(
        opts,
        (threads, vmax, source_max_clarabel),
        &sched,
        &summary,
        samples,
        ipc,
        failures,
        start,
    );
    write(&opts.out, &report)?;
    Ok(report)
}

#[allow(clippy::too_many_arguments)]
fn build_report(
    opts: &SoakOptions,
    (threads, velocity_max_mps, max_clarabel): (usize, [f64; 2], u32),
    sched: &Schedule,
    s: &run_report::Summary,
    samples: Vec<Sample>,
    (ipc_errors, system_allocations): (Option<u64>, Option<u64>),
    mut failures: Vec<String>,
    start: Instant,
) -> SoakReport {
    let rss = |i: Option<usize>| i.and_then(|i| samples.get(i)).and_then(|s| s.rss_kib);
    let n = samples.len();
    let rss_kib = [rss(Some(0)), rss(Some(n / 2)), rss(n.checked_sub(1))];
    let counters = Counters {
        allocations_max_tick: Growth::of(&samples, |t| t.allocations_max_tick),
        allocation_bound: LOANS_PER_TICK + u64::from(max_clarabel),
        states_rejected: Growth::of(&samples, |t| t.states_rejected),
        fallbacks: Growth::of(&samples, |t| t.fallbacks),
        deadline_misses: Growth::of(&samples, |t| t.deadline_misses),
        ipc_errors,
        system_allocations,
    };
    if let Some(t) = s.fall_time_s {
        failures.push(format!("the robot fell at t = {t:.3} s"));
    }
    match (rss_kib[0], rss_kib[2]) {
        (Some(a), Some(b)) if b > a + opts.rss_tolerance_kib => failures.push(format!(
            "the controller's resident memory grew by {} KiB (from {a} to {b} KiB), more than \
             the {} KiB allowed",
            b - a,
            opts.rss_tolerance_kib
        )),
        (Some(_), Some(_)) => {}
        _ => failures.push("the controller's resident memory could not be read".into()),
    }
    let allocs = counters.allocations_max_tick.end;
    if allocs > counters.allocation_bound {
        failures.push(format!(
            "a steady tick made {allocs} heap allocations, more than the {} the tick's \
             dependencies make (the {LOANS_PER_TICK} loans and one per clarabel solve, at most \
             {max_clarabel} for one plan)",
            counters.allocation_bound
        ));
    }
    for (name, g) in [
        ("rejected states", counters.states_rejected),
        ("fallbacks", counters.fallbacks),
    ] {
        if g.grew() {
            failures.push(format!("{name} grew from {} to {}", g.start, g.end));
        }
    }
    match ipc_errors {
        Some(0) => {}
        Some(k) => failures.push(format!("{k} IPC error(s) in the controller's log")),
        None => failures.push("the controller's log has no final counters line".into()),
    }
    if let Some(k) = system_allocations.filter(|&k| k > 0) {
        failures.push(format!(
            "{k} steady-state allocation(s) reached the system allocator"
        ));
    }
    SoakReport {
        format: FORMAT,
        meta: Meta::collect(threads),
        robot: shown(&opts.robot),
        controller: shown(&opts.controller),
        sweep: shown(&opts.sweep),
        duration_s: opts.duration_s,
        seed: opts.seed,
        push_fraction: opts.push_fraction,
        velocity_fraction: opts.velocity_fraction,
        velocity_max_mps,
        rss_tolerance_kib: opts.rss_tolerance_kib,
        pushes: sched.pushes.len(),
        push_max_n: sched
            .pushes
            .iter()
            .map(|p| p.force_n[0].hypot(p.force_n[1]))
            .fold(0.0, f64::max),
        velocity_commands: sched.velocity.len(),
        stops: sched
            .velocity
            .iter()
            .filter(|v| v.vel_mps == [0.0, 0.0])
            .count(),
        fell: s.fell,
        fall_time_s: s.fall_time_s,
        simulated_s: s.simulated_s,
        ticks: s.ticks,
        steps: s.steps,
        optimal_ticks: s.optimal_ticks,
        solve_us: [s.solve_us.p50, s.solve_us.p99, s.solve_us.max],
        rss_kib,
        counters,
        samples,
        failures,
        elapsed_s: start.elapsed().as_secs_f64(),
    }
}

/// Writes `soak.json` and `soak.txt` into `dir`.
fn write(dir: &Path, r: &SoakReport) -> Result<(), StressError> {
    let json = dir.join("soak.json");
    let text = serde_json::to_string_pretty(r).expect("the report serialises");
    std::fs::write(&json, text + "\n").map_err(|error| StressError::Io {
        path: json.clone(),
        error,
    })?;
    let txt = dir.join("soak.txt");
    std::fs::write(&txt, text_of(r)).map_err(|error| StressError::Io { path: txt, error })
}

/// The soak's result in words (printed, and written to `soak.txt`).
pub fn text_of(r: &SoakReport) -> String {
    let kib = |v: Option<u64>| v.map_or("?".into(), |v| v.to_string());
    let g = |g: Growth| format!("{} -> {}", g.start, g.end);
    let c = &r.counters;
    let mut out = format!(
        "soak seed {}: {:.0} s simulated in lockstep ({} ticks, {} steps), {} pushes up to {:.1} N \
         ({} × the recovered force at most), {} velocity commands within [{}, {}] m/s ({} \
         stops)\n",
        r.seed,
        r.simulated_s,
        r.ticks,
        r.steps,
        r.pushes,
        r.push_max_n,
        r.push_fraction,
        r.velocity_commands,
        r.velocity_max_mps[0],
        r.velocity_max_mps[1],
        r.stops
    );
    let _ = writeln!(
        out,
        "  fell: {}; optimal ticks {}/{}; solve p50 {} us, p99 {} us, max {} us",
        r.fall_time_s
            .map_or("no".into(), |t| format!("at {t:.3} s")),
        r.optimal_ticks,
        r.ticks,
        r.solve_us[0],
        r.solve_us[1],
        r.solve_us[2]
    );
    let _ = writeln!(
        out,
        "  controller VmRSS: start {} KiB, middle {} KiB, end {} KiB (tolerance {} KiB)",
        kib(r.rss_kib[0]),
        kib(r.rss_kib[1]),
        kib(r.rss_kib[2]),
        r.rss_tolerance_kib
    );
    let _ = writeln!(
        out,
        "  counters (first -> last sample): allocations per steady tick max {} (bound {}), \
         rejected states {}, fallbacks {}, deadline misses {}; IPC errors {}, steady-state \
         system allocations {}",
        g(c.allocations_max_tick),
        c.allocation_bound,
        g(c.states_rejected),
        g(c.fallbacks),
        g(c.deadline_misses),
        c.ipc_errors.map_or("?".into(), |v| v.to_string()),
        c.system_allocations.map_or("?".into(), |v| v.to_string())
    );
    if r.failures.is_empty() {
        out.push_str("  PASS\n");
    } else {
        for f in &r.failures {
            let _ = writeln!(out, "  FAIL: {f}");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recovered() -> Recovered {
        Recovered {
            cases: vec![
                (0.0, 100.0),
                (90.0, 120.0),
                (180.0, 110.0),
                (270.0, 130.0),
                (45.0, 80.0),
            ],
        }
    }

    #[test]
    fn the_nearest_recovered_force() {
        let r = recovered();
        assert_eq!(r.near(0.0), Some(80.0), "45° is within 45° of 0°");
        assert_eq!(r.near(200.0), Some(110.0));
        assert_eq!(r.near(350.0), Some(100.0));
        assert_eq!(
            Recovered {
                cases: vec![(0.0, 1.0)]
            }
            .near(180.0),
            None
        );
    }

    #[test]
    fn the_schedule_is_seeded_and_within_its_bounds() {
        let r = recovered();
        let a = schedule(3, 600.0, [0.3, 0.15], &r, 0.6).unwrap();
        assert_eq!(a, schedule(3, 600.0, [0.3, 0.15], &r, 0.6).unwrap());
        assert_ne!(a, schedule(4, 600.0, [0.3, 0.15], &r, 0.6).unwrap());
        assert!(
            a.pushes.len() > 90 && a.pushes.len() < 200,
            "{}",
            a.pushes.len()
        );
        for w in a.pushes.windows(2) {
            assert!(w[1].start_s - w[0].start_s >= 3.0);
        }
        for p in &a.pushes {
            let f = p.force_n[0].hypot(p.force_n[1]);
            let angle = p.force_n[1].atan2(p.force_n[0]).to_degrees();
            assert!(f <= 0.6 * r.near(angle).unwrap() + 1e-9, "{p:?}");
            assert!(p.start_s + p.duration_s < 600.0);
        }
        assert!(a
            .velocity
            .iter()
            .any(|v| v.start_s > 2.0 && v.vel_mps == [0.0, 0.0]));
        for v in &a.velocity {
            assert!(v.vel_mps[0].abs() <= 0.3 && v.vel_mps[1].abs() <= 0.15);
        }
        for w in a.velocity.windows(2) {
            assert!(w[1].start_s > w[0].start_s);
        }
        assert!(schedule(3, 60.0, [0.3, 0.15], &Recovered { cases: vec![] }, 0.6).is_err());
    }
}
