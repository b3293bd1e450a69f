//! The summary of a run (`summary.json`): what happened to the robot, the solver's statistics,
//! the controller's counters and the timing of a realtime run.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};
use shared_types::stats::percentile;
use shared_types::{PlanStatus, Telemetry};

use crate::runner::{ControllerReport, LogRow, RealtimeLog, RunLog, TickRecord};
use crate::simulator::{Touchdown, DT_S};

/// One touchdown, as written in the summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FootstepRecord {
    /// Time of the touchdown (s).
    pub t: f64,
    /// `"left"` or `"right"`.
    pub foot: String,
    /// Landing position x (m).
    pub x: f64,
    /// Landing position y (m).
    pub y: f64,
}

/// Nearest-rank percentiles of the solve time (µs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
}

/// Nearest-rank percentiles and mean of the branch-and-bound nodes per tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeStats {
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
    /// Mean.
    pub mean: f64,
}

/// Mean and largest value per tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanMax {
    /// Mean.
    pub mean: f64,
    /// Largest.
    pub max: u64,
}

/// Heap allocations per steady-state tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AllocStats {
    /// Largest.
    pub max: u64,
    /// Mean.
    pub mean: f64,
}

/// Nearest-rank percentiles of a latency (µs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatencyStats {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl LatencyStats {
    /// The statistics of `values` (µs); `None` when empty.
    pub fn of(values: impl Iterator<Item = f64>) -> Option<LatencyStats> {
        let mut v: Vec<f64> = values.collect();
        v.sort_by(f64::total_cmp);
        Some(LatencyStats {
            p50: percentile(&v, 50.0)?,
            p99: percentile(&v, 99.0)?,
            max: *v.last()?,
        })
    }
}

/// The controller's own counters, from its last telemetry sample (co-process modes): every
/// [`Telemetry`] field (flattened into this object in `summary.json`) and how many samples the
/// bridge received.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerCounters {
    /// Telemetry samples the bridge received.
    pub telemetry_samples: u64,
    /// The controller's last telemetry sample.
    #[serde(flatten)]
    pub last: Telemetry,
}

/// Where the round trip outside the solve goes (µs), per leg ([`crate::runner::Legs`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LegsSummary {
    /// The bridge published the state → the controller took it.
    pub to_controller: LatencyStats,
    /// The controller took it → its solve started.
    pub before_solve: LatencyStats,
    /// The solve ended → the plan was about to be sent.
    pub after_solve: LatencyStats,
    /// About to be sent → the bridge had it.
    pub to_bridge: LatencyStats,
    /// The four together (the round trip minus the solve, from the controller's own instants).
    pub total: LatencyStats,
}

impl LegsSummary {
    fn of(ticks: &[TickRecord]) -> Option<LegsSummary> {
        let legs: Vec<_> = ticks.iter().filter_map(|t| t.legs).collect();
        let stat = |f: fn(&crate::runner::Legs) -> f64| LatencyStats::of(legs.iter().map(f));
        Some(LegsSummary {
            to_controller: stat(|l| l.to_controller_us)?,
            before_solve: stat(|l| l.before_solve_us)?,
            after_solve: stat(|l| l.after_solve_us)?,
            to_bridge: stat(|l| l.to_bridge_us)?,
            total: stat(|l| l.total_us())?,
        })
    }
}

/// Timing of a realtime run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RealtimeSummary {
    /// 1 ms steps run.
    pub steps: usize,
    /// How late the steps started after their deadlines (µs).
    pub step_late_us: LatencyStats,
    /// Steps that started more than one step (1 ms) late.
    pub late_steps: usize,
    /// States published.
    pub states_published: u64,
    /// States no plan answered.
    pub states_unanswered: u64,
    /// Plans received after the next state had been published (answered outside their tick).
    pub plans_after_next_state: usize,
    /// Silences of the controller longer than two control periods (no plan received).
    pub controller_silences: usize,
    /// The longest of them, from the last plan before to the first after (s); 0 without one.
    pub longest_silence_s: f64,
}

/// How the controller child process ended (co-process mode with a child).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerExit {
    /// Exit code (`null` if it was ended by a signal).
    pub code: Option<i32>,
    /// The signal that ended it, if any.
    pub signal: Option<i32>,
    /// Time from the bridge's SIGTERM to its exit (ms) (`null` if it had exited already).
    pub exit_ms: Option<f64>,
    /// Whether it had to be killed (SIGKILL) after the grace period.
    pub killed: bool,
}

/// The outcome of a run (`summary.json`, docs/outputs.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Whether the robot fell.
    pub fell: bool,
    /// Time of the fall (s), `null` if none.
    pub fall_time_s: Option<f64>,
    /// Simulated time (s) (up to the fall if any).
    pub simulated_s: f64,
    /// Number of touchdowns.
    pub steps: usize,
    /// Every touchdown, in order.
    pub footsteps: Vec<FootstepRecord>,
    /// Mean CoM velocity over the last 2 s of the run (the whole run if shorter) (m/s).
    pub com_velocity_mean: [f64; 2],
    /// RMS over all 1 ms steps of the norm of CoM velocity minus reference (m/s).
    pub velocity_rms_error: f64,
    /// Control ticks (plans received).
    pub ticks: usize,
    /// Solver time per tick (µs).
    pub solve_us: SolveStats,
    /// Branch-and-bound nodes per tick.
    pub nodes: NodeStats,
    /// QP relaxations per tick.
    pub qp_solves: MeanMax,
    /// Ticks that missed the solve budget: with a co-process controller its own count (solves
    /// stopped uncertified by `solver.deadline_ms`, delayed ticks included); in process, ticks
    /// whose solve time exceeded the budget (the control period when there is none).
    pub deadline_misses: usize,
    /// Ticks executing a fallback plan.
    pub fallbacks: usize,
    /// Ticks whose plan was certified optimal.
    pub optimal_ticks: usize,
    /// Ticks whose plan was feasible but not certified.
    pub feasible_ticks: usize,
    /// Ticks whose plan needed the terminal DCM condition's slack (more than
    /// [`UNAVOIDABLE_SLACK_M`]): no plan of the model captured the robot within the preview, a
    /// fall was unavoidable within the model at that tick.
    pub unavoidable_fall_ticks: usize,
    /// The largest terminal DCM slack of the run (m), `null` without the condition.
    pub terminal_slack_max_m: Option<f64>,
    /// Allocations per steady-state tick, `null` until counted.
    pub allocations_per_tick: Option<AllocStats>,
    /// Smallest `|y_left − y_right|` over the 1 ms steps in double support (m) (`null` if never).
    pub min_lateral_separation_m: Option<f64>,
    /// Whether the left foot was ever at a lower y than the right one.
    pub feet_crossed: bool,
    /// Lift-offs the simulator refused (the other foot was not in contact).
    pub refused_liftoffs: u32,
    /// `"lockstep"` or `"realtime"`.
    pub clock: String,
    /// Where the controller ran: `"in_process"`, `"coprocess"` (a child of the bridge) or
    /// `"attach"` (started separately). Set by the caller; `"in_process"` by default.
    pub mode: String,
    /// The run was stopped by SIGINT/SIGTERM before the end of the scenario.
    pub interrupted: bool,
    /// State→plan round trip excluding the solve, per plan received from a solve (optimal or
    /// feasible): (receive instant − publish instant of the state it answers) − `solve_time_us`
    /// (µs); `null` when not measured (in-process). Fallback plans are left out: their
    /// `solve_time_us` does not cover the time before the answer (an injected delay, the
    /// watchdog's wait); `plans.csv` lists the value of every plan.
    pub ipc_us: Option<LatencyStats>,
    /// State→plan round trip including the solve (µs); `null` when not measured.
    pub round_trip_us: Option<LatencyStats>,
    /// The round trip outside the solve leg by leg, over the plans from a solve; `null` when not
    /// measured (in-process).
    pub ipc_legs_us: Option<LegsSummary>,
    /// 1 ms steps executed with no planned state: a safe stand before the first plan or past
    /// the end of the plan being executed.
    pub stand_steps: u64,
    /// The controller's own counters (co-process modes), `null` in-process.
    pub controller: Option<ControllerCounters>,
    /// Timing of a realtime run, `null` in lockstep.
    pub realtime: Option<RealtimeSummary>,
    /// How the controller child process ended, `null` when there was none.
    pub controller_exit: Option<ControllerExit>,
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        0.0
    } else {
        s / n as f64
    }
}

/// A terminal DCM slack above this (m) counts as a fall unavoidable within the model (below it,
/// the solver's tolerance).
pub const UNAVOIDABLE_SLACK_M: f64 = 1e-4;

/// Computes the summary of a run.
pub fn summarize(scenario: &str, log: &RunLog) -> Summary {
    let rows = &log.rows;
    let end = rows.len() as f64 * DT_S;
    let window: Vec<&LogRow> = rows.iter().filter(|r| r.t >= end - 2.0 - 1e-9).collect();
    let com_velocity_mean = [
        mean(window.iter().map(|r| r.com_vel[0])),
        mean(window.iter().map(|r| r.com_vel[1])),
    ];
    let velocity_rms_error =
        mean(rows.iter().map(|r| {
            (r.com_vel[0] - r.vel_ref[0]).powi(2) + (r.com_vel[1] - r.vel_ref[1]).powi(2)
        }))
        .sqrt();

    let mut solve: Vec<u64> = log.ticks.iter().map(|t| t.solve_time_us).collect();
    solve.sort_unstable();
    let mut nodes: Vec<u64> = log.ticks.iter().map(|t| t.nodes as u64).collect();
    nodes.sort_unstable();
    let p = |v: &[u64], q: f64| percentile(v, q).unwrap_or(0);
    let deadline_us = log.deadline_s * 1e6;
    let count = |s: PlanStatus| log.ticks.iter().filter(|t| t.status == s).count();

    let min_lateral_separation_m = rows
        .iter()
        .filter(|r| r.contact[0] && r.contact[1])
        .map(|r| (r.feet[0][1] - r.feet[1][1]).abs())
        .reduce(f64::min);

    Summary {
        scenario: scenario.to_string(),
        fell: log.fall_time_s.is_some(),
        fall_time_s: log.fall_time_s,
        simulated_s: end,
        steps: log.touchdowns.len(),
        footsteps: log.touchdowns.iter().map(footstep_record).collect(),
        com_velocity_mean,
        velocity_rms_error,
        ticks: log.ticks.len(),
        solve_us: SolveStats {
            p50: p(&solve, 50.0),
            p90: p(&solve, 90.0),
            p99: p(&solve, 99.0),
            max: solve.last().copied().unwrap_or(0),
        },
        nodes: NodeStats {
            p50: p(&nodes, 50.0),
            p90: p(&nodes, 90.0),
            p99: p(&nodes, 99.0),
            max: nodes.last().copied().unwrap_or(0),
            mean: mean(nodes.iter().map(|&n| n as f64)),
        },
        qp_solves: MeanMax {
            mean: mean(log.ticks.iter().map(|t| t.qp_solves as f64)),
            max: log
                .ticks
                .iter()
                .map(|t| t.qp_solves as u64)
                .max()
                .unwrap_or(0),
        },
        deadline_misses: log
            .controller
            .map(|c| c.last.deadline_misses as usize)
            .unwrap_or_else(|| {
                log.ticks
                    .iter()
                    .filter(|t| t.solve_time_us as f64 > deadline_us)
                    .count()
            }),
        fallbacks: count(PlanStatus::Fallback),
        optimal_ticks: count(PlanStatus::Optimal),
        feasible_ticks: count(PlanStatus::Feasible),
        unavoidable_fall_ticks: log
            .ticks
            .iter()
            .filter(|t| t.terminal_slack > UNAVOIDABLE_SLACK_M)
            .count(),
        terminal_slack_max_m: log
            .ticks
            .iter()
            .map(|t| t.terminal_slack)
            .filter(|s| s.is_finite())
            .reduce(f64::max),
        allocations_per_tick: log
            .controller
            .and_then(|c| c.allocations)
            .map(|(max, mean)| AllocStats { max, mean }),
        min_lateral_separation_m,
        feet_crossed: rows.iter().any(|r| r.feet[0][1] < r.feet[1][1]),
        refused_liftoffs: log.refused_liftoffs,
        clock: log.clock.name().to_string(),
        mode: "in_process".to_string(),
        interrupted: log.interrupted,
        ipc_us: LatencyStats::of(
            log.ticks
                .iter()
                .filter(|t| t.status != PlanStatus::Fallback)
                .filter_map(ipc_us),
        ),
        round_trip_us: LatencyStats::of(log.ticks.iter().filter_map(|t| t.round_trip_us)),
        ipc_legs_us: LegsSummary::of(&log.ticks),
        stand_steps: log.stand_steps,
        controller: log.controller.as_ref().map(controller_counters),
        realtime: log.realtime.as_ref().map(|rt| realtime_summary(log, rt)),
        controller_exit: None,
    }
}

/// A touchdown as the summary lists it.
fn footstep_record(td: &Touchdown) -> FootstepRecord {
    FootstepRecord {
        t: td.t,
        foot: td.foot.name().to_string(),
        x: td.pos[0],
        y: td.pos[1],
    }
}

/// The controller's counters from its last telemetry sample.
fn controller_counters(c: &ControllerReport) -> ControllerCounters {
    ControllerCounters {
        telemetry_samples: c.samples,
        last: c.last,
    }
}

/// The round trip of one plan excluding its solve (µs), when the round trip was measured.
pub fn ipc_us(tick: &TickRecord) -> Option<f64> {
    tick.round_trip_us.map(|rt| rt - tick.solve_time_us as f64)
}

fn realtime_summary(log: &RunLog, rt: &RealtimeLog) -> RealtimeSummary {
    let answered: BTreeSet<u64> = log.ticks.iter().map(|t| t.state_seq).collect();
    let period = log.control_period_s;
    RealtimeSummary {
        steps: rt.step_late_us.len(),
        step_late_us: LatencyStats::of(rt.step_late_us.iter().copied()).unwrap_or(LatencyStats {
            p50: 0.0,
            p99: 0.0,
            max: 0.0,
        }),
        late_steps: rt.step_late_us.iter().filter(|&&l| l > DT_S * 1e6).count(),
        states_published: rt.states_published,
        states_unanswered: rt.states_published.saturating_sub(answered.len() as u64),
        // The next state goes out at t + period; a plan taken at that step came after it.
        plans_after_next_state: log
            .ticks
            .iter()
            .filter(|t| t.received_t >= t.t + period - DT_S / 2.0)
            .count(),
        controller_silences: rt.plan_gaps_s.len(),
        longest_silence_s: rt.plan_gaps_s.iter().copied().fold(0.0, f64::max),
    }
}
