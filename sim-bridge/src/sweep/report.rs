//! The outputs of the sweep: [`SweepReport`] (`sweep.json`, format [`FORMAT`]) and the table
//! printed on the terminal and written to `sweep.txt` (docs/outputs.md).

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::capture::Bound;
use super::meta::Meta;
use super::metrics::{GaitPhases, Tracking, WindowMean};
use super::search::{SearchResult, SearchSettings};
use super::SweepError;
use crate::scenario::VelocityStep;

/// The `format` of `sweep.json`.
pub const FORMAT: &str = "miqp-sweep/1";

/// Where, when and on what the sweep ran.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepMeta {
    /// Commit, date, CPU, CPUs, threads per solve (1), as the benchmark records them.
    #[serde(flatten)]
    pub machine: Meta,
    /// Worker threads.
    pub jobs: usize,
    /// The robot file: relative to the working directory when inside it, else its file name.
    pub robot: String,
    /// The controller file, the same way.
    pub controller: String,
}

/// The targets of the walking cases.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Targets {
    /// Mean velocity along the command within this % of it.
    pub velocity_pct: f64,
    /// Mean velocity across the command at most this (m/s).
    pub drift_mps: f64,
    /// Feet in double support at least this far apart (m): `min_lateral_separation_m − 1 mm`.
    pub min_separation_m: f64,
}

/// The settings of the sweep, so that its numbers can be read without the code.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepSettings {
    /// The reduced grid (`--quick`).
    pub quick: bool,
    /// Duration of every push (s).
    pub push_duration_s: f64,
    /// Start of the push from standstill (s).
    pub standstill_push_start_s: f64,
    /// A pushed run lasts this long after the push (s).
    pub after_push_s: f64,
    /// The recovery window, from the end of the push (s).
    pub recovery_window_s: [f64; 2],
    /// Recovered: the window's mean velocity this close to the command (m/s).
    pub recovery_tolerance_mps: f64,
    /// The search starts from this multiple of the bound (∞ steps, no double support).
    pub upper_factor: f64,
    /// The force search.
    pub search: SearchSettings,
    /// Landing offsets per axis of the bound's grid.
    pub bound_grid: usize,
    /// The double support of the grid variant of the bound (s).
    pub grid_double_support_s: f64,
    /// Speed of the walk of the walking pushes (m/s, forward).
    pub walking_push_speed_mps: f64,
    /// The walking pushes hit the first phase of their kind from this time on (s).
    pub phases_after_s: f64,
    /// The walking cases are judged on their last this many seconds.
    pub walk_window_s: f64,
    /// The targets of the walking cases.
    pub targets: Targets,
}

/// One variant of the bound along a direction.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoundReport {
    /// Double support before every lift-off (s).
    pub t_ds_s: f64,
    /// 1-step bound (N).
    pub one_step_n: f64,
    /// Bound in any number of steps (N).
    pub infinite_n: f64,
    /// N-step bound for N = 0, 1, … (N).
    pub by_steps_n: Vec<f64>,
    /// Stance foot of the first step of the best 1-step capture (`null`: standing is best).
    pub one_step_stance: Option<&'static str>,
    /// Stance foot of the first step of the best capture (`null`: standing is best).
    pub stance: Option<&'static str>,
    /// The dynamic programme converged.
    pub converged: bool,
}

impl BoundReport {
    /// The report of `b`, computed with a double support of `t_ds_s`.
    pub fn new(b: &Bound, t_ds_s: f64) -> BoundReport {
        BoundReport {
            t_ds_s,
            one_step_n: b.one_step(),
            infinite_n: b.infinite(),
            by_steps_n: b.by_steps.clone(),
            one_step_stance: b.one_step_stance.map(|f| f.name()),
            stance: b.stance.map(|f| f.name()),
            converged: b.converged,
        }
    }
}

/// The bound along one direction.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DirectionBound {
    /// From +x towards +y (degrees).
    pub angle_deg: f64,
    /// 0-step bound (N).
    pub zero_step_n: f64,
    /// No double support before a lift-off: what the limits allow.
    pub unlimited: BoundReport,
    /// The grid's double support before every lift-off.
    pub grid: BoundReport,
    /// Forward only: the ∞ bounds (no double support, the grid's) when a step is timed by its
    /// length instead of the swing foot's travel (the more optimistic convention).
    pub step_length_timing_n: Option<[f64; 2]>,
}

/// A push case: the search for the largest recovered force.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PushCase {
    /// Name (unique).
    pub name: String,
    /// Push direction from +x towards +y (degrees).
    pub angle_deg: f64,
    /// Walking pushes: the gait phase.
    pub phase: Option<&'static str>,
    /// Start of the push (s).
    pub push_start_s: f64,
    /// The feet in contact at the push's start: `"double"`, `"left"`, `"right"`.
    pub support: String,
    /// The velocity command (m/s).
    pub command_mps: [f64; 2],
    /// Where the search started (N).
    pub upper_start_n: f64,
    /// Along the push: the ∞ bound without double support and with the grid's (N).
    pub bound_n: [f64; 2],
    /// Standstill only: largest recovered force / the two ∞ bounds.
    pub ratio: Option<[f64; 2]>,
    /// The search, `null` when a run failed.
    pub search: Option<SearchResult>,
    /// What went wrong.
    pub error: Option<String>,
}

/// Pass or fail of a walking case against the [`Targets`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct WalkPass {
    /// No fall.
    pub no_fall: bool,
    /// Mean velocity along the command within the target.
    pub velocity: bool,
    /// Drift across it within the target.
    pub drift: bool,
    /// The feet never crossed.
    pub no_crossing: bool,
    /// The feet kept their separation in double support.
    pub separation: bool,
}

impl WalkPass {
    /// Every target met.
    pub fn all(&self) -> bool {
        self.no_fall && self.velocity && self.drift && self.no_crossing && self.separation
    }
}

/// What a walking run did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WalkResult {
    /// The robot fell.
    pub fell: bool,
    /// When (s).
    pub fall_time_s: Option<f64>,
    /// The averaging window (the last 2 s, step to step).
    pub window: Option<WindowMean>,
    /// The window's mean velocity against the final command.
    pub tracking: Option<Tracking>,
    /// Smallest lateral distance of the feet in double support (m).
    pub min_lateral_separation_m: Option<f64>,
    /// The left foot was ever right of the right one.
    pub feet_crossed: bool,
    /// Touchdowns.
    pub steps: usize,
    /// Ticks executing a fallback plan.
    pub fallbacks: usize,
    /// Ticks certified optimal.
    pub optimal_ticks: usize,
    /// Ticks.
    pub ticks: usize,
    /// Against the targets.
    pub pass: WalkPass,
}

/// A walking case.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WalkCaseReport {
    /// Name (unique).
    pub name: String,
    /// What it is.
    pub description: String,
    /// Duration (s).
    pub duration_s: f64,
    /// The velocity reference.
    pub velocity: Vec<VelocityStep>,
    /// What it did, `null` when the run failed.
    pub result: Option<WalkResult>,
    /// What went wrong.
    pub error: Option<String>,
}

/// The reference walk the walking pushes are timed from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReferenceWalk {
    /// Its gait phases (`null`: it did not walk, or the run failed).
    pub phases: Option<GaitPhases>,
    /// Its touchdowns.
    pub steps: usize,
    /// It fell.
    pub fell: bool,
    /// What went wrong.
    pub error: Option<String>,
}

/// Everything the sweep measured (`sweep.json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepReport {
    /// [`FORMAT`].
    pub format: &'static str,
    /// Where, when, on what.
    pub meta: SweepMeta,
    /// How.
    pub settings: SweepSettings,
    /// The bound per direction (every 15°, every 45° with `--quick`).
    pub bounds: Vec<DirectionBound>,
    /// The pushes from standstill.
    pub standstill: Vec<PushCase>,
    /// The reference walk (`null` with `--quick`).
    pub reference_walk: Option<ReferenceWalk>,
    /// The pushes while walking.
    pub walking_pushes: Vec<PushCase>,
    /// The walking cases.
    pub walking: Vec<WalkCaseReport>,
    /// Runs made.
    pub runs: usize,
    /// Cases (and the reference walk) in which a run failed.
    pub run_errors: usize,
    /// Wall time of the sweep (s).
    pub elapsed_s: f64,
}

impl SweepReport {
    /// The cases in which a run failed, and the reference walk if it failed.
    pub fn count_errors(&self) -> usize {
        self.standstill
            .iter()
            .chain(&self.walking_pushes)
            .filter(|c| c.error.is_some())
            .count()
            + self.walking.iter().filter(|c| c.error.is_some()).count()
            + self
                .reference_walk
                .as_ref()
                .map_or(0, |r| usize::from(r.error.is_some()))
    }
}

/// Writes `sweep.json` and `sweep.txt` into `dir`.
pub fn write(dir: &Path, report: &SweepReport) -> Result<(), SweepError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |error| SweepError::Io { path, error }
    };
    let json = dir.join("sweep.json");
    let text = serde_json::to_string_pretty(report).expect("the report serialises");
    std::fs::write(&json, text + "\n").map_err(io(&json))?;
    let txt = dir.join("sweep.txt");
    std::fs::write(&txt, table(report)).map_err(io(&txt))
}

/// Left-aligned columns, two spaces apart (the sweep's and the stress command's tables).
pub(crate) fn render(out: &mut String, header: &[&str], rows: &[Vec<String>]) {
    let mut width: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |out: &mut String, cells: &mut dyn Iterator<Item = &str>| {
        let mut s = String::new();
        for (c, w) in cells.zip(&width) {
            let _ = write!(s, "{c:<w$}  ");
        }
        out.push_str(s.trim_end());
        out.push('\n');
    };
    line(out, &mut header.iter().copied());
    for r in rows {
        line(out, &mut r.iter().map(String::as_str));
    }
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.decimals$}"))
}

fn pair(v: [f64; 2], decimals: usize) -> String {
    format!("{:.decimals$} / {:.decimals$}", v[0], v[1])
}

fn yes(b: bool) -> String {
    if b { "yes" } else { "no" }.into()
}

fn pass(b: bool) -> String {
    if b { "pass" } else { "FAIL" }.into()
}

/// The search columns of a push case: recovered, fails at, runs, flags.
fn search_cells(c: &PushCase) -> Vec<String> {
    match (&c.search, &c.error) {
        (Some(s), _) => vec![
            format!("{:.1}", s.max_recovered_n),
            opt(s.first_failure_n, 1),
            s.probes.len().to_string(),
            if s.non_monotone { "non_monotone" } else { "" }.into(),
        ],
        (None, e) => vec![
            "-".into(),
            "-".into(),
            "-".into(),
            format!("error: {}", e.as_deref().unwrap_or("?")),
        ],
    }
}

/// The table of the report (printed, and written to `sweep.txt`).
pub fn table(r: &SweepReport) -> String {
    let mut out = String::new();
    let s = &r.settings;
    let _ = writeln!(
        out,
        "Pushes from standstill: {} s at t = {} s; recovered = no fall and the mean velocity \
         (whole gait cycles) over [{}, {}] s after the push within {} m/s of zero.",
        s.push_duration_s,
        s.standstill_push_start_s,
        s.recovery_window_s[0],
        s.recovery_window_s[1],
        s.recovery_tolerance_mps
    );
    let _ = writeln!(
        out,
        "Bounds (N): 0 steps, 1 step and any number of steps, without double support / with \
         {} s before each lift-off.\n",
        s.grid_double_support_s
    );
    let rows: Vec<Vec<String>> = r
        .standstill
        .iter()
        .map(|c| {
            let b = r.bounds.iter().find(|b| b.angle_deg == c.angle_deg);
            let mut row = vec![direction_label(c.angle_deg)];
            row.extend(search_cells(c));
            row.push(opt(b.map(|b| b.zero_step_n), 1));
            row.push(b.map_or("-".into(), |b| {
                pair([b.unlimited.one_step_n, b.grid.one_step_n], 1)
            }));
            row.push(pair(c.bound_n, 1));
            row.push(c.ratio.map_or("-".into(), |q| pair(q, 2)));
            let flags = row.remove(4);
            row.push(flags);
            row
        })
        .collect();
    render(
        &mut out,
        &[
            "direction",
            "recovered",
            "fails at",
            "runs",
            "0 steps",
            "1 step",
            "∞ steps",
            "ratio to ∞",
            "flags",
        ],
        &rows,
    );
    if !r.walking_pushes.is_empty() || r.reference_walk.is_some() {
        walking_push_table(&mut out, r);
    }
    walking_table(&mut out, r);
    let _ = writeln!(
        out,
        "\n{} runs in {:.0} s ({} jobs), {} case(s) with a failed run; commit {}{}, {}.",
        r.runs,
        r.elapsed_s,
        r.meta.jobs,
        r.run_errors,
        r.meta.machine.commit,
        if r.meta.machine.dirty { " (dirty)" } else { "" },
        r.meta.machine.cpu_model
    );
    out
}

/// `0° forward`, `90° left`, …, `45°`.
fn direction_label(angle_deg: f64) -> String {
    let name = match angle_deg.round() as i64 {
        0 => " forward",
        90 => " left",
        180 => " backward",
        270 => " right",
        _ => "",
    };
    format!("{angle_deg:.0}°{name}")
}

fn walking_push_table(out: &mut String, r: &SweepReport) {
    let s = &r.settings;
    let _ = writeln!(
        out,
        "\nPushes while walking at {} m/s forward (the first phase of each kind after {} s of the \
         reference walk); recovered = no fall and the mean velocity (whole gait cycles) over \
         [{}, {}] s after the push within {} m/s of the command.\n",
        s.walking_push_speed_mps,
        s.phases_after_s,
        s.recovery_window_s[0],
        s.recovery_window_s[1],
        s.recovery_tolerance_mps
    );
    match &r.reference_walk {
        Some(ReferenceWalk { error: Some(e), .. }) => {
            let _ = writeln!(out, "reference walk: error: {e}");
        }
        Some(w @ ReferenceWalk { phases: None, .. }) => {
            let _ = writeln!(
                out,
                "reference walk: no gait phase after {} s ({} steps, fell: {}): no walking pushes",
                s.phases_after_s, w.steps, w.fell
            );
        }
        _ => {}
    }
    let rows: Vec<Vec<String>> = r
        .walking_pushes
        .iter()
        .map(|c| {
            let mut row = vec![
                direction_label(c.angle_deg),
                c.phase.unwrap_or("-").to_string(),
                format!("{:.3}", c.push_start_s),
                c.support.clone(),
            ];
            row.extend(search_cells(c));
            row
        })
        .collect();
    render(
        out,
        &[
            "direction",
            "phase",
            "push at (s)",
            "support",
            "recovered",
            "fails at",
            "runs",
            "flags",
        ],
        &rows,
    );
}

fn walking_table(out: &mut String, r: &SweepReport) {
    let t = &r.settings.targets;
    let _ = writeln!(
        out,
        "\nWalking: the mean velocity over whole gait cycles of the last {} s. Targets: no fall, \
         velocity along the command \
         within {} %, drift across it ≤ {} m/s, no crossing, feet ≥ {:.3} m apart in double \
         support.\n",
        r.settings.walk_window_s, t.velocity_pct, t.drift_mps, t.min_separation_m
    );
    let rows: Vec<Vec<String>> = r
        .walking
        .iter()
        .map(|c| {
            let mut row = vec![c.name.clone()];
            match (&c.result, &c.error) {
                (Some(w), _) => {
                    let tr = w.tracking.as_ref();
                    row.extend([
                        tr.map_or("-".into(), |t| pair(t.command, 3)),
                        w.fall_time_s
                            .map_or("no".into(), |t| format!("at {t:.2} s")),
                        tr.map_or("-".into(), |t| pair(t.velocity, 3)),
                        opt(tr.and_then(|t| t.along_error_pct), 1),
                        opt(tr.map(|t| t.error_mps), 3),
                        opt(tr.and_then(|t| t.drift_mps), 4),
                        opt(w.min_lateral_separation_m, 3),
                        yes(w.feet_crossed),
                        w.steps.to_string(),
                        w.fallbacks.to_string(),
                        format!("{}/{}", w.optimal_ticks, w.ticks),
                        pass(w.pass.no_fall),
                        pass(w.pass.velocity),
                        pass(w.pass.drift),
                        pass(w.pass.no_crossing),
                        pass(w.pass.separation),
                    ]);
                }
                (None, e) => row.push(format!("error: {}", e.as_deref().unwrap_or("?"))),
            }
            row
        })
        .collect();
    render(
        out,
        &[
            "case",
            "command",
            "fell",
            "velocity",
            "err %",
            "err",
            "drift",
            "min sep",
            "crossed",
            "steps",
            "fallbacks",
            "optimal",
            "no fall",
            "velocity",
            "drift",
            "no cross",
            "sep",
        ],
        &rows,
    );
}
