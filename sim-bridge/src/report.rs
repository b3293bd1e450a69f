//! Run outputs: the summary (numbers a script or a test reads), `log.csv`, `plans.csv`,
//! `summary.json` and the two plots `top_view.png` and `timeseries.png`.
//!
//! This module owns every statistic of a run and the output formats (described in
//! `docs/outputs.md`). Percentiles are nearest-rank: the smallest sample with at least p % of the samples at or below it.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use shared_types::{Foot, PlanStatus, Telemetry};

use std::collections::BTreeSet;

use crate::runner::{LogRow, RealtimeLog, RunError, RunLog, TickRecord};
use crate::simulator::DT_S;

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

/// The outcome of a run (`summary.json`, described in `docs/outputs.md`).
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

/// Nearest-rank percentile `p` (0 < p ≤ 100) of sorted data; `None` when empty.
pub fn percentile<T: Copy>(sorted: &[T], p: f64) -> Option<T> {
    if sorted.is_empty() {
        return None;
    }
    let n = sorted.len();
    let rank = ((p * n as f64 / 100.0) - 1e-9).ceil().clamp(1.0, n as f64) as usize;
    Some(sorted[rank - 1])
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        0.0
    } else {
        s / n as f64
    }
}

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
        footsteps: log
            .touchdowns
            .iter()
            .map(|td| FootstepRecord {
                t: td.t,
                foot: td.foot.name().to_string(),
                x: td.pos[0],
                y: td.pos[1],
            })
            .collect(),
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
        stand_steps: log.stand_steps,
        controller: log.controller.map(|c| ControllerCounters {
            telemetry_samples: c.samples,
            last: c.last,
        }),
        realtime: log.realtime.as_ref().map(|rt| realtime_summary(log, rt)),
        controller_exit: None,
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
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |error| RunError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// Writes `log.csv` (one row per 1 ms step).
pub fn write_csv(path: &Path, log: &RunLog) -> Result<(), RunError> {
    let mut w = BufWriter::new(File::create(path).map_err(io_err(path))?);
    let mut write = || -> std::io::Result<()> {
        writeln!(
            w,
            "t,com_x,com_y,com_vx,com_vy,cop_x,cop_y,cop_cmd_x,cop_cmd_y,left_x,left_y,\
             left_contact,right_x,right_y,right_contact,force_x,force_y,vel_ref_x,vel_ref_y,\
             plan_seq,plan_status"
        )?;
        for r in &log.rows {
            writeln!(
                w,
                "{:.3},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{},{:.7},{:.7},\
                 {},{:.4},{:.4},{:.4},{:.4},{},{}",
                r.t,
                r.com_pos[0],
                r.com_pos[1],
                r.com_vel[0],
                r.com_vel[1],
                r.cop[0],
                r.cop[1],
                r.cop_cmd[0],
                r.cop_cmd[1],
                r.feet[0][0],
                r.feet[0][1],
                r.contact[0] as u8,
                r.feet[1][0],
                r.feet[1][1],
                r.contact[1] as u8,
                r.force[0],
                r.force[1],
                r.vel_ref[0],
                r.vel_ref[1],
                r.plan_seq,
                r.plan_status.name()
            )?;
        }
        w.flush()
    };
    write().map_err(io_err(path))
}

/// Writes `plans.csv` (one row per plan received).
pub fn write_plans_csv(path: &Path, log: &RunLog) -> Result<(), RunError> {
    let mut w = BufWriter::new(File::create(path).map_err(io_err(path))?);
    let mut write = || -> std::io::Result<()> {
        writeln!(
            w,
            "state_seq,t_state,plan_seq,status,solve_us,nodes,qp_solves,gap,received_t,\
             round_trip_us,ipc_us"
        )?;
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.1}"));
        for t in &log.ticks {
            writeln!(
                w,
                "{},{:.3},{},{},{},{},{},{:e},{:.3},{},{}",
                t.state_seq,
                t.t,
                t.plan_seq,
                t.status.name(),
                t.solve_time_us,
                t.nodes,
                t.qp_solves,
                t.gap,
                t.received_t,
                opt(t.round_trip_us),
                opt(ipc_us(t))
            )?;
        }
        w.flush()
    };
    write().map_err(io_err(path))
}

/// Writes `summary.json`.
pub fn write_summary(path: &Path, summary: &Summary) -> Result<(), RunError> {
    let text = serde_json::to_string_pretty(summary).expect("a summary always serialises");
    std::fs::write(path, text + "\n").map_err(io_err(path))
}

/// Writes all outputs of a run into `dir` (created if needed).
pub fn write_all(dir: &Path, log: &RunLog, summary: &Summary) -> Result<(), RunError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    write_csv(&dir.join("log.csv"), log)?;
    write_plans_csv(&dir.join("plans.csv"), log)?;
    write_summary(&dir.join("summary.json"), summary)?;
    let title = format!(
        "{}: {}, {} step{}",
        summary.scenario,
        match summary.fall_time_s {
            Some(t) => format!("fell at {t:.3} s"),
            None => "no fall".to_string(),
        },
        summary.steps,
        if summary.steps == 1 { "" } else { "s" }
    );
    let top = dir.join("top_view.png");
    plot_top_view(&top, log, &title).map_err(|e| RunError::Plot {
        path: top.clone(),
        message: e.to_string(),
    })?;
    let ts = dir.join("timeseries.png");
    plot_timeseries(&ts, log, &title).map_err(|e| RunError::Plot {
        path: ts.clone(),
        message: e.to_string(),
    })
}

type PlotResult = Result<(), Box<dyn std::error::Error>>;

const LEFT_COLOUR: RGBColor = RGBColor(31, 119, 180);
const RIGHT_COLOUR: RGBColor = RGBColor(214, 39, 40);
const COM_COLOUR: RGBColor = RGBColor(20, 20, 20);
const COP_COLOUR: RGBColor = RGBColor(255, 127, 14);
const CMD_COLOUR: RGBColor = RGBColor(148, 103, 189);
const REF_COLOUR: RGBColor = RGBColor(44, 160, 44);
const REF_Y_COLOUR: RGBColor = RGBColor(150, 215, 150);
const SUPPORT_COLOUR: RGBColor = RGBColor(150, 150, 150);

fn foot_colour(foot: Foot) -> RGBColor {
    match foot {
        Foot::Left => LEFT_COLOUR,
        Foot::Right => RIGHT_COLOUR,
    }
}

/// Smallest and largest of some values, padded.
#[derive(Clone, Copy)]
struct Span {
    lo: f64,
    hi: f64,
}

impl Span {
    fn of(values: impl Iterator<Item = f64>) -> Span {
        let mut s = Span {
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        };
        for v in values.filter(|v| v.is_finite()) {
            s.lo = s.lo.min(v);
            s.hi = s.hi.max(v);
        }
        if s.lo > s.hi {
            s = Span { lo: -1.0, hi: 1.0 };
        }
        s
    }

    /// Padded by `frac` of the width, and at least `min_width` wide.
    fn padded(self, frac: f64, min_width: f64) -> Span {
        let c = (self.lo + self.hi) / 2.0;
        let half = ((self.hi - self.lo) * (0.5 + frac)).max(min_width / 2.0);
        Span {
            lo: c - half,
            hi: c + half,
        }
    }

    fn widened_to(self, width: f64) -> Span {
        let c = (self.lo + self.hi) / 2.0;
        Span {
            lo: c - width / 2.0,
            hi: c + width / 2.0,
        }
    }

    fn width(self) -> f64 {
        self.hi - self.lo
    }
}

fn sole(centre: [f64; 2], half: [f64; 2]) -> [(f64, f64); 2] {
    [
        (centre[0] - half[0], centre[1] - half[1]),
        (centre[0] + half[0], centre[1] + half[1]),
    ]
}

/// `top_view.png`: the x–y plane at equal scale, CoM and CoP paths, every footprint.
pub fn plot_top_view(path: &Path, log: &RunLog, title: &str) -> PlotResult {
    let root = BitMapBackend::new(path, (1400, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let area = root.titled(title, ("sans-serif", 28))?;
    let half = log.foot_half;
    let mut feet: Vec<(Foot, [f64; 2])> = log.touchdowns.iter().map(|t| (t.foot, t.pos)).collect();
    feet.push((Foot::Left, log.initial_feet[0]));
    feet.push((Foot::Right, log.initial_feet[1]));
    let xs = log
        .rows
        .iter()
        .flat_map(|r| [r.com_pos[0], r.cop[0]])
        .chain(
            feet.iter()
                .flat_map(|(_, p)| [p[0] - half[0], p[0] + half[0]]),
        );
    let ys = log
        .rows
        .iter()
        .flat_map(|r| [r.com_pos[1], r.cop[1]])
        .chain(
            feet.iter()
                .flat_map(|(_, p)| [p[1] - half[1], p[1] + half[1]]),
        );
    let mut sx = Span::of(xs).padded(0.08, 0.3);
    let mut sy = Span::of(ys).padded(0.08, 0.3);

    let build = |sx: Span, sy: Span| {
        ChartBuilder::on(&area)
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(80)
            .build_cartesian_2d(sx.lo..sx.hi, sy.lo..sy.hi)
    };
    // Equal scaling: widen the range that has fewer metres per pixel.
    let (w, h) = build(sx, sy)?.plotting_area().dim_in_pixel();
    let m_per_px = (sx.width() / w as f64).max(sy.width() / h as f64);
    sx = sx.widened_to(m_per_px * w as f64);
    sy = sy.widened_to(m_per_px * h as f64);
    let mut chart = build(sx, sy)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 22))
        .x_label_formatter(&|v| tick_label(*v, 2))
        .y_label_formatter(&|v| tick_label(*v, 2))
        .draw()?;

    // Footprints at touchdown, numbered in order, then the initial feet as outlines.
    for (k, td) in log.touchdowns.iter().enumerate() {
        let c = foot_colour(td.foot);
        chart.draw_series([
            Rectangle::new(sole(td.pos, half), c.mix(0.18).filled()),
            Rectangle::new(sole(td.pos, half), c.stroke_width(2)),
        ])?;
        chart.draw_series(std::iter::once(Text::new(
            format!("{}", k + 1),
            (td.pos[0], td.pos[1]),
            ("sans-serif", 22)
                .into_font()
                .style(FontStyle::Bold)
                .color(&c)
                .pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                )),
        )))?;
    }
    for foot in [Foot::Left, Foot::Right] {
        let c = foot_colour(foot);
        let r = sole(log.initial_feet[foot as usize], half);
        chart
            .draw_series(std::iter::once(Rectangle::new(r, c.stroke_width(4))))?
            .label(format!(
                "{} foot (touchdowns numbered in order)",
                foot.name()
            ))
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + Rectangle::new([(0, -7), (20, 7)], c.mix(0.25).filled())
                    + Rectangle::new([(0, -7), (20, 7)], c.stroke_width(2))
            });
    }
    chart
        .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())?
        .label("initial feet: thick outline")
        .legend(|(x, y)| Rectangle::new([(x, y - 7), (x + 20, y + 7)], BLACK.stroke_width(3)));
    // Pushes: an arrow from the CoM at the start of each push, the largest 8 % of the plot wide.
    let pushes = runs(&log.rows, |r| r.force != [0.0, 0.0]);
    let starts: Vec<&LogRow> = pushes
        .iter()
        .filter_map(|&(t0, _)| log.rows.iter().find(|r| r.t >= t0))
        .collect();
    let fmax = starts
        .iter()
        .map(|r| r.force[0].hypot(r.force[1]))
        .fold(0.0, f64::max);
    for (k, r) in starts.iter().enumerate() {
        let scale = 0.08 * sx.width() / fmax;
        let from = (r.com_pos[0], r.com_pos[1]);
        let tip = (from.0 + r.force[0] * scale, from.1 + r.force[1] * scale);
        let s = chart.draw_series([PathElement::new(
            [from, tip],
            MAGENTA.mix(0.45).stroke_width(2),
        )])?;
        if k == 0 {
            s.label(format!(
                "push [{:.0}, {:.0}] N at {:.2} s (arrow from the CoM)",
                r.force[0], r.force[1], r.t
            ))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], MAGENTA.stroke_width(3)));
        }
        chart.draw_series([Circle::new(tip, 4, MAGENTA.mix(0.6).filled())])?;
    }
    chart
        .draw_series(LineSeries::new(
            thin_out(&log.rows).map(|r| (r.cop[0], r.cop[1])),
            COP_COLOUR.stroke_width(2),
        ))?
        .label("CoP (applied)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], COP_COLOUR.stroke_width(3)));
    chart
        .draw_series(LineSeries::new(
            thin_out(&log.rows).map(|r| (r.com_pos[0], r.com_pos[1])),
            COM_COLOUR.stroke_width(2),
        ))?
        .label("CoM")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], COM_COLOUR.stroke_width(3)));
    if let (Some(t), Some(last)) = (log.fall_time_s, log.rows.last()) {
        chart
            .draw_series([Cross::new(
                (last.com_pos[0], last.com_pos[1]),
                10,
                RED.stroke_width(3),
            )])?
            .label(format!("fall at {t:.3} s"))
            .legend(|(x, y)| Cross::new((x + 10, y), 6, RED.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 18))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// Extent of the soles in contact along one axis, `None` when no foot is in contact.
fn support_bounds(r: &LogRow, half: [f64; 2], axis: usize) -> Option<(f64, f64)> {
    let mut b: Option<(f64, f64)> = None;
    for i in 0..2 {
        if r.contact[i] {
            let (lo, hi) = (r.feet[i][axis] - half[axis], r.feet[i][axis] + half[axis]);
            b = Some(b.map_or((lo, hi), |(a, c)| (a.min(lo), c.max(hi))));
        }
    }
    b
}

type Panel<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Chart<'a, 'b> =
    ChartContext<'b, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Width of the legend column on the right of the time panels [px].
const LEGEND_WIDTH: i32 = 250;

/// A time panel on `area` (left of its legend column).
fn panel<'a, 'b>(
    area: &'b Panel<'a>,
    t_end: f64,
    span: Span,
    y_desc: &str,
    x_desc: &str,
) -> Result<Chart<'a, 'b>, Box<dyn std::error::Error>> {
    let decimals = match span.width() {
        w if w >= 20.0 => 0,
        w if w >= 2.0 => 1,
        _ => 2,
    };
    let mut chart = ChartBuilder::on(area)
        .margin_left(10)
        .margin_right(15)
        .margin_top(8)
        .margin_bottom(4)
        .x_label_area_size(if x_desc.is_empty() { 26 } else { 50 })
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..t_end, span.lo..span.hi)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 19))
        .x_labels(16)
        .y_labels(6)
        .y_label_formatter(&|v| tick_label(*v, decimals))
        .draw()?;
    Ok(chart)
}

/// A tick label with `decimals` decimals, without a "-0.00".
fn tick_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Every 5th row and the last one (1 ms rows drawn as one thick line show artefacts).
fn thin_out(rows: &[LogRow]) -> impl Iterator<Item = &LogRow> {
    let last = rows.len().saturating_sub(1);
    rows.iter()
        .enumerate()
        .filter(move |(k, _)| k % 5 == 0 || *k == last)
        .map(|(_, r)| r)
}

/// Maximal runs of rows where `pred` holds, as `(t_first, t_after_last)`.
fn runs(rows: &[LogRow], pred: impl Fn(&LogRow) -> bool) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start: Option<f64> = None;
    for r in rows {
        match (pred(r), start) {
            (true, None) => start = Some(r.t),
            (false, Some(t0)) => {
                out.push((t0, r.t));
                start = None;
            }
            _ => {}
        }
    }
    if let (Some(t0), Some(last)) = (start, rows.last()) {
        out.push((t0, last.t + DT_S));
    }
    out
}

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
enum Key {
    Line(RGBColor),
    Dashed(RGBColor),
    Band(RGBAColor),
}

/// Draws legend entries top-down in a legend column.
fn side_legend(area: &Panel<'_>, entries: &[(String, Key)]) -> PlotResult {
    let font = ("sans-serif", 16).into_font();
    for (k, (label, key)) in entries.iter().enumerate() {
        let y = 20 + 22 * k as i32;
        match *key {
            Key::Line(c) => area.draw(&PathElement::new([(6, y), (36, y)], c.stroke_width(3)))?,
            Key::Dashed(c) => {
                for x in [6, 19, 32] {
                    area.draw(&PathElement::new([(x, y), (x + 7, y)], c.stroke_width(3)))?;
                }
            }
            Key::Band(c) => area.draw(&Rectangle::new([(6, y - 7), (36, y + 7)], c.filled()))?,
        }
        area.draw(&Text::new(label.clone(), (44, y - 9), font.clone()))?;
    }
    Ok(())
}

/// Background of a time panel: push intervals shaded, the fall as a red vertical line; returns
/// their legend entries.
fn mark_events<'a: 'b, 'b>(
    chart: &mut Chart<'a, 'b>,
    log: &RunLog,
    span: Span,
) -> Result<Vec<(String, Key)>, Box<dyn std::error::Error>> {
    let mut keys = Vec::new();
    let pushes = runs(&log.rows, |r| r.force != [0.0, 0.0]);
    let band = MAGENTA.mix(0.12);
    chart.draw_series(
        pushes
            .iter()
            .map(|&(a, b)| Rectangle::new([(a, span.lo), (b, span.hi)], band.filled())),
    )?;
    if !pushes.is_empty() {
        keys.push(("push".to_string(), Key::Band(MAGENTA.mix(0.25))));
    }
    if let Some(t) = log.fall_time_s {
        chart.draw_series(LineSeries::new(
            [(t, span.lo), (t, span.hi)],
            RED.stroke_width(2),
        ))?;
        keys.push((format!("fall at {t:.3} s"), Key::Line(RED)));
    }
    Ok(keys)
}

/// `timeseries.png`: stacked panels against time, legends in a column on the right.
pub fn plot_timeseries(path: &Path, log: &RunLog, title: &str) -> PlotResult {
    let root = BitMapBackend::new(path, (1400, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let area = root.titled(title, ("sans-serif", 24))?;
    let (w, _) = area.dim_in_pixel();
    let cells = area.split_by_breakpoints([w as i32 - LEGEND_WIDTH], [215, 430, 630, 715]);
    // Row-major: (plot, legend) per panel.
    let plot = |k: usize| &cells[2 * k];
    let legend_area = |k: usize| &cells[2 * k + 1];
    let rows = &log.rows;
    let t_end = rows.last().map_or(1.0, |r| r.t + DT_S);
    let half = log.foot_half;

    for (axis, name) in [(0usize, "x"), (1, "y")] {
        let values = rows.iter().flat_map(|r| {
            let b = support_bounds(r, half, axis).unwrap_or((r.com_pos[axis], r.com_pos[axis]));
            [r.com_pos[axis], r.cop[axis], b.0, b.1]
        });
        let base = Span::of(values).padded(0.1, 0.05);
        // The command may leave the support far behind: show a little of it, clip the rest.
        let w = base.width();
        let span = Span::of(
            rows.iter()
                .map(|r| r.cop_cmd[axis].clamp(base.lo - 0.3 * w, base.hi + 0.3 * w))
                .chain([base.lo, base.hi]),
        );
        let mut chart = panel(plot(axis), t_end, span, &format!("{name} [m]"), "")?;
        let mut keys = mark_events(&mut chart, log, span)?;
        for sel in [0, 1] {
            chart.draw_series(LineSeries::new(
                rows.iter().filter_map(|r| {
                    support_bounds(r, half, axis).map(|b| (r.t, if sel == 0 { b.0 } else { b.1 }))
                }),
                SUPPORT_COLOUR.stroke_width(2),
            ))?;
        }
        let inside = |r: &LogRow| (span.lo..=span.hi).contains(&r.cop_cmd[axis]);
        for (a, b) in runs(rows, inside) {
            chart.draw_series(LineSeries::new(
                rows.iter()
                    .filter(|r| r.t >= a && r.t < b)
                    .map(|r| (r.t, r.cop_cmd[axis])),
                CMD_COLOUR.stroke_width(1),
            ))?;
        }
        chart.draw_series(LineSeries::new(
            rows.iter().map(|r| (r.t, r.cop[axis])),
            COP_COLOUR.stroke_width(2),
        ))?;
        chart.draw_series(LineSeries::new(
            rows.iter().map(|r| (r.t, r.com_pos[axis])),
            COM_COLOUR.stroke_width(2),
        ))?;
        keys.extend([
            (format!("CoM {name}"), Key::Line(COM_COLOUR)),
            (format!("CoP {name} applied"), Key::Line(COP_COLOUR)),
            (format!("CoP {name} commanded"), Key::Line(CMD_COLOUR)),
            (
                "support: soles in contact".to_string(),
                Key::Line(SUPPORT_COLOUR),
            ),
        ]);
        side_legend(legend_area(axis), &keys)?;
    }

    {
        let values = rows
            .iter()
            .flat_map(|r| [r.com_vel[0], r.com_vel[1], r.vel_ref[0], r.vel_ref[1]]);
        let span = Span::of(values).padded(0.1, 0.1);
        let mut chart = panel(plot(2), t_end, span, "velocity [m/s]", "")?;
        let mut keys = mark_events(&mut chart, log, span)?;
        for (axis, c, rc, name) in [
            (0usize, COM_COLOUR, REF_COLOUR, "x"),
            (1, LEFT_COLOUR, REF_Y_COLOUR, "y"),
        ] {
            chart.draw_series(LineSeries::new(
                rows.iter().map(|r| (r.t, r.com_vel[axis])),
                c.stroke_width(2),
            ))?;
            chart.draw_series(DashedLineSeries::new(
                rows.iter().map(|r| (r.t, r.vel_ref[axis])),
                8,
                5,
                rc.stroke_width(2),
            ))?;
            keys.push((format!("CoM v{name}"), Key::Line(c)));
            keys.push((format!("reference v{name}"), Key::Dashed(rc)));
        }
        side_legend(legend_area(2), &keys)?;
    }

    {
        let mut chart = ChartBuilder::on(plot(3))
            .margin_left(10)
            .margin_right(15)
            .margin_top(4)
            .margin_bottom(4)
            .x_label_area_size(26)
            .y_label_area_size(90)
            .build_cartesian_2d(0.0..t_end, 0.0..2.0)?;
        chart
            .configure_mesh()
            .y_desc("contact")
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 19))
            .x_labels(16)
            .y_labels(5)
            .disable_y_mesh()
            .y_label_formatter(&|v: &f64| {
                if (v - 0.5).abs() < 1e-6 {
                    "right".into()
                } else if (v - 1.5).abs() < 1e-6 {
                    "left".into()
                } else {
                    String::new()
                }
            })
            .draw()?;
        mark_events(&mut chart, log, Span { lo: 0.0, hi: 2.0 })?;
        for foot in [Foot::Left, Foot::Right] {
            let i = foot as usize;
            let base = if foot == Foot::Left { 1.0 } else { 0.0 };
            let c = foot_colour(foot);
            chart.draw_series(
                runs(rows, |r| r.contact[i])
                    .into_iter()
                    .map(|(a, b)| Rectangle::new([(a, base + 0.15), (b, base + 0.85)], c.filled())),
            )?;
        }
        side_legend(
            legend_area(3),
            &[(
                "bars: foot in contact".to_string(),
                Key::Band(SUPPORT_COLOUR.mix(1.0)),
            )],
        )?;
    }

    {
        let values = rows.iter().flat_map(|r| [r.force[0], r.force[1]]);
        let span = Span::of(values.chain([0.0])).padded(0.15, 10.0);
        let mut chart = panel(plot(4), t_end, span, "push [N]", "t [s]")?;
        mark_events(&mut chart, log, span)?;
        chart.draw_series(LineSeries::new(
            rows.iter().map(|r| (r.t, r.force[0])),
            COM_COLOUR.stroke_width(2),
        ))?;
        chart.draw_series(LineSeries::new(
            rows.iter().map(|r| (r.t, r.force[1])),
            LEFT_COLOUR.stroke_width(2),
        ))?;
        side_legend(
            legend_area(4),
            &[
                ("force x".to_string(), Key::Line(COM_COLOUR)),
                ("force y".to_string(), Key::Line(LEFT_COLOUR)),
            ],
        )?;
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::{ControllerReport, TickRecord};
    use crate::simulator::Touchdown;
    use shared_types::Telemetry;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<u64> = (1..=10).collect();
        assert_eq!(percentile(&v, 50.0), Some(5));
        assert_eq!(percentile(&v, 90.0), Some(9));
        assert_eq!(percentile(&v, 99.0), Some(10));
        assert_eq!(percentile(&v, 100.0), Some(10));
        assert_eq!(percentile(&v, 1.0), Some(1));
        let w = [15, 20, 35, 40, 50];
        assert_eq!(percentile(&w, 30.0), Some(20));
        assert_eq!(percentile(&w, 40.0), Some(20));
        assert_eq!(percentile(&w, 50.0), Some(35));
        assert_eq!(percentile(&w, 100.0), Some(50));
        assert_eq!(percentile::<u64>(&[], 50.0), None);
        let h: Vec<u64> = (1..=100).collect();
        assert_eq!(percentile(&h, 99.0), Some(99));
        assert_eq!(percentile(&h, 90.0), Some(90));
    }

    fn row(t: f64, vx: f64, feet: [[f64; 2]; 2], contact: [bool; 2]) -> LogRow {
        LogRow {
            t,
            com_pos: [0.0; 2],
            com_vel: [vx, 0.0],
            cop: [0.0; 2],
            cop_cmd: [0.0; 2],
            feet,
            contact,
            force: [0.0; 2],
            vel_ref: [0.2, 0.0],
            plan_seq: 0,
            plan_status: PlanStatus::Optimal,
        }
    }

    #[test]
    fn summary_of_a_synthetic_run() {
        // 3 s: 1 s at vx = 0, then 2 s at vx = 0.3; the left foot lifts at 1.5 s, lands crossed.
        let mut rows = Vec::new();
        for k in 0..3000 {
            let t = k as f64 * DT_S;
            let vx = if k < 1000 { 0.0 } else { 0.3 };
            let (feet, contact) = if k < 1500 {
                ([[0.0, 0.08], [0.0, -0.08]], [true, true])
            } else if k < 2000 {
                ([[0.1, 0.08], [0.0, -0.08]], [false, true])
            } else if k < 2500 {
                ([[0.2, 0.05], [0.0, -0.08]], [true, true])
            } else {
                ([[0.2, -0.1], [0.0, -0.08]], [true, true])
            };
            rows.push(row(t, vx, feet, contact));
        }
        let ticks = (0..30)
            .map(|k| TickRecord {
                t: k as f64 * 0.1,
                state_seq: k,
                plan_seq: k,
                status: match k % 10 {
                    0 => PlanStatus::Fallback,
                    1 | 2 => PlanStatus::Feasible,
                    _ => PlanStatus::Optimal,
                },
                solve_time_us: 1000 * (k + 1),
                nodes: k as u32,
                qp_solves: 2 * k as u32,
                gap: 0.0,
                // Plan 7 arrives with the next state, the others halfway through their tick.
                received_t: k as f64 * 0.1 + if k == 7 { 0.1 } else { 0.05 },
                // 100 µs of IPC per unit of k on top of the solve.
                round_trip_us: Some((1000 * (k + 1) + 100 * (k + 1)) as f64),
            })
            .collect();
        let mut step_late_us = vec![10.0; 3000];
        step_late_us[5] = 1500.0;
        step_late_us[6] = 500.0;
        let log = RunLog {
            rows,
            ticks,
            touchdowns: vec![Touchdown {
                t: 2.0,
                foot: Foot::Left,
                pos: [0.2, 0.05],
            }],
            initial_feet: [[0.0, 0.08], [0.0, -0.08]],
            foot_half: [0.06, 0.03],
            fall_time_s: None,
            refused_liftoffs: 2,
            control_period_s: 0.1,
            deadline_s: 0.01,
            clock: crate::scenario::Clock::Realtime,
            interrupted: true,
            stand_steps: 4,
            controller: Some(ControllerReport {
                last: Telemetry {
                    ticks: 31,
                    // The controller's count is the one reported in co-process mode.
                    deadline_misses: 20,
                    fallbacks: 3,
                    allocations_max_tick: 3,
                    ..Telemetry::default()
                },
                samples: 32,
                allocations: Some((3, 1.5)),
            }),
            realtime: Some(RealtimeLog {
                step_late_us,
                states_published: 31,
            }),
        };
        let s = summarize("synthetic", &log);
        assert_eq!(s.scenario, "synthetic");
        assert!(!s.fell && s.fall_time_s.is_none());
        assert!((s.simulated_s - 3.0).abs() < 1e-9);
        assert_eq!(s.steps, 1);
        assert_eq!(
            s.footsteps,
            vec![FootstepRecord {
                t: 2.0,
                foot: "left".into(),
                x: 0.2,
                y: 0.05
            }]
        );
        // The last 2 s are exactly the vx = 0.3 part.
        assert!(
            (s.com_velocity_mean[0] - 0.3).abs() < 1e-12,
            "{:?}",
            s.com_velocity_mean
        );
        assert_eq!(s.com_velocity_mean[1], 0.0);
        // Error 0.2 for 1 s and 0.1 for 2 s: sqrt((0.04 + 2·0.01)/3).
        assert!((s.velocity_rms_error - (0.06f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.ticks, 30);
        assert_eq!(
            s.solve_us,
            SolveStats {
                p50: 15000,
                p90: 27000,
                p99: 30000,
                max: 30000
            }
        );
        assert_eq!((s.nodes.p50, s.nodes.max), (14, 29));
        assert!((s.nodes.mean - 14.5).abs() < 1e-12);
        assert_eq!(
            s.qp_solves,
            MeanMax {
                mean: 29.0,
                max: 58
            }
        );
        assert_eq!(s.deadline_misses, 20);
        assert_eq!((s.fallbacks, s.feasible_ticks, s.optimal_ticks), (3, 6, 21));
        assert_eq!(
            s.allocations_per_tick,
            Some(AllocStats { max: 3, mean: 1.5 })
        );
        assert_eq!(s.clock, "realtime");
        assert!(s.interrupted);
        assert_eq!(s.stand_steps, 4);
        assert_eq!(
            s.ipc_us,
            Some(LatencyStats {
                p50: 1600.0,
                p99: 3000.0,
                max: 3000.0
            })
        );
        assert_eq!(s.round_trip_us.unwrap().max, 33000.0);
        let c = s.controller.unwrap();
        assert_eq!(
            (c.last.ticks, c.last.fallbacks, c.telemetry_samples),
            (31, 3, 32)
        );
        let rt = s.realtime.unwrap();
        assert_eq!((rt.steps, rt.late_steps), (3000, 1));
        assert_eq!(rt.step_late_us.max, 1500.0);
        assert_eq!(rt.step_late_us.p50, 10.0);
        assert_eq!((rt.states_published, rt.states_unanswered), (31, 1));
        assert_eq!(rt.plans_after_next_state, 1);
        assert!((s.min_lateral_separation_m.unwrap() - 0.02).abs() < 1e-12);
        assert!(s.feet_crossed);
        assert_eq!(s.refused_liftoffs, 2);

        // The written files.
        let dir = std::env::temp_dir().join(format!("sim-bridge-report-{}", std::process::id()));
        write_all(&dir, &log, &s).unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        for key in [
            "scenario",
            "fell",
            "fall_time_s",
            "steps",
            "footsteps",
            "com_velocity_mean",
            "velocity_rms_error",
            "ticks",
            "solve_us",
            "nodes",
            "qp_solves",
            "deadline_misses",
            "fallbacks",
            "optimal_ticks",
            "allocations_per_tick",
            "min_lateral_separation_m",
            "feet_crossed",
            "clock",
            "mode",
            "interrupted",
            "ipc_us",
            "round_trip_us",
            "stand_steps",
            "controller",
            "realtime",
            "controller_exit",
        ] {
            assert!(json.get(key).is_some(), "summary.json lacks {key}");
        }
        assert!(json["fall_time_s"].is_null());
        assert_eq!(json["allocations_per_tick"]["max"], 3);
        assert_eq!(json["ipc_us"]["p50"], 1600.0);
        assert_eq!(json["solve_us"]["p99"], 30000);
        let back: Summary = serde_json::from_value(json).unwrap();
        assert_eq!(back, s);
        let csv = std::fs::read_to_string(dir.join("log.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 3001);
        assert_eq!(lines[0].split(',').count(), 21);
        assert_eq!(lines[1600].split(',').nth(11), Some("0"));
        assert!(lines[1600].ends_with(",0,optimal"));
        let plans = std::fs::read_to_string(dir.join("plans.csv")).unwrap();
        let lines: Vec<&str> = plans.lines().collect();
        assert_eq!(lines.len(), 31);
        assert_eq!(lines[0].split(',').count(), 11);
        assert!(
            lines[1].starts_with("0,0.000,0,fallback,1000,"),
            "{}",
            lines[1]
        );
        assert!(lines[1].ends_with(",1100.0,100.0"), "{}", lines[1]);
        for png in ["top_view.png", "timeseries.png"] {
            assert!(std::fs::metadata(dir.join(png)).unwrap().len() > 10_000);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
