//! The cases' runs, in the order they can run: the bounds first (the searches start from
//! them), then the pushes from standstill, the walking cases and the reference walk, then the
//! pushes while walking (timed from the reference walk).

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use super::capture::{CaptureModel, StepModel, SwingTiming, DEFAULT_GRID, PUSH_DURATION_S};
use super::cases::{self, GaitPhase, PushDirection, RunSpec, WalkCase};
use super::meta::Meta;
use super::metrics::{
    self, GaitPhases, Tracking, DRIFT_TOLERANCE_MPS, RECOVERY_TOLERANCE_MPS, SEPARATION_SLACK_M,
    VELOCITY_TOLERANCE,
};
use super::report::{
    BoundReport, DirectionBound, PushCase, ReferenceWalk, SweepMeta, SweepReport, SweepSettings,
    Targets, WalkCaseReport, WalkPass, WalkResult, FORMAT,
};
use super::search::{self, Outcome, SearchSettings};
use super::{pool, Context, SweepOptions};
use crate::report::Summary;
use crate::runner::RunLog;
use crate::simulator::DT_S;

/// The search starts from this multiple of the bound along the push (∞ steps, no double
/// support).
pub const UPPER_FACTOR: f64 = 1.5;

/// The force search of the full sweep and of `--quick`.
pub fn search_settings(quick: bool) -> SearchSettings {
    if quick {
        SearchSettings {
            resolution_n: 10.0,
            max_bisections: Some(3),
            max_doublings: 3,
            monotonicity: false,
        }
    } else {
        SearchSettings {
            resolution_n: 2.0,
            max_bisections: None,
            max_doublings: 3,
            monotonicity: true,
        }
    }
}

/// One line on stderr per finished case, above a progress line of the cases done on a terminal.
struct Progress {
    on: bool,
    done: AtomicUsize,
    bar: controller::progress::Progress,
    start: Instant,
}

impl Progress {
    fn new(on: bool, total: usize) -> Progress {
        let total = total as u64;
        Progress {
            on,
            done: AtomicUsize::new(0),
            bar: if on {
                controller::progress::Progress::new(total, "sweep: cases")
            } else {
                controller::progress::Progress::hidden(total)
            },
            start: Instant::now(),
        }
    }

    fn case(&self, name: &str, what: &str) {
        if self.on {
            let k = self.done.fetch_add(1, Ordering::Relaxed) + 1;
            self.bar.inc(1);
            self.bar.note(&format!(
                "sweep: [{k}/{}] {name}: {what} ({:.0} s)",
                self.total(),
                self.start.elapsed().as_secs_f64()
            ));
            self.bar.set_message(format!("last: {name}"));
        }
    }

    fn total(&self) -> u64 {
        self.bar.line().length()
    }

    fn push(&self, c: &PushCase) {
        let what = match (&c.search, &c.error) {
            (Some(s), _) => format!(
                "recovered up to {:.1} N in {} runs{}",
                s.max_recovered_n,
                s.probes.len(),
                if s.non_monotone { ", non-monotone" } else { "" }
            ),
            (None, e) => format!("error: {}", e.as_deref().unwrap_or("?")),
        };
        self.case(&c.name, &what);
    }
}

/// The bound along `angle_deg`, both variants (and the step-length convention forward).
fn direction_bound(m: &CaptureModel, angle_deg: f64, t_grid: f64) -> DirectionBound {
    let u = cases::unit(angle_deg);
    let step = |t_ds, timing| StepModel {
        t_ds,
        timing,
        grid: DEFAULT_GRID,
    };
    let unlimited = m.bound(u, step(0.0, SwingTiming::Travel));
    let grid = m.bound(u, step(t_grid, SwingTiming::Travel));
    let convention = (angle_deg == 0.0)
        .then(|| [0.0, t_grid].map(|t| m.bound(u, step(t, SwingTiming::StepLength)).infinite()));
    DirectionBound {
        angle_deg,
        zero_step_n: unlimited.zero_step(),
        unlimited: BoundReport::new(&unlimited, 0.0),
        grid: BoundReport::new(&grid, t_grid),
        step_length_timing_n: convention,
    }
}

/// What a pushed run gave: recovered when it did not fall and its mean velocity over the
/// recovery window is back to `command`.
fn push_outcome(log: &RunLog, push_end: f64, command: [f64; 2]) -> Outcome {
    let fell = log.fall_time_s.is_some();
    let from = push_end + cases::RECOVERY_SETTLE_S;
    let window = metrics::window_mean(log, from, from + cases::WINDOW_S, push_end);
    let after = metrics::window_mean(log, push_end, push_end + cases::WINDOW_S, push_end);
    Outcome {
        fell,
        fall_time_s: log.fall_time_s,
        velocity: window.map(|w| w.velocity),
        velocity_after_push: after.map(|w| w.velocity),
        recovered: !fell && window.is_some_and(|w| Tracking::new(w.velocity, command).recovered()),
    }
}

/// Which feet are in contact at `t` in `log`.
fn support_at(log: &RunLog, t: f64) -> String {
    let row = log.rows.iter().find(|r| r.t >= t - DT_S / 2.0);
    match row.map(|r| r.contact) {
        Some([true, true]) => "double",
        Some([true, false]) => "left",
        Some([false, true]) => "right",
        _ => "none",
    }
    .to_string()
}

/// What a push case is, besides its runs.
struct PushSetup<'a> {
    name: String,
    angle_deg: f64,
    phase: Option<GaitPhase>,
    push_start_s: f64,
    support: String,
    command: [f64; 2],
    bound: &'a DirectionBound,
    standstill: bool,
}

/// Runs the search of one push case; `spec(force)` is its run at a force.
fn push_case(
    ctx: &Context,
    setup: &PushSetup<'_>,
    settings: &SearchSettings,
    spec: impl Fn(f64) -> RunSpec,
) -> PushCase {
    let bound_n = [
        setup.bound.unlimited.infinite_n,
        setup.bound.grid.infinite_n,
    ];
    let upper = UPPER_FACTOR * bound_n[0];
    let result = search::search(upper, settings, |f| {
        let s = spec(f);
        let (log, _) = ctx.run(&setup.name, &s)?;
        let end = s.push_end_s().expect("a pushed run");
        Ok(push_outcome(&log, end, setup.command))
    });
    let (search, error) = match result {
        Ok(r) => (Some(r), None),
        Err(e) => (None, Some(e)),
    };
    let ratio = match (&search, setup.standstill) {
        (Some(s), true) => Some(bound_n.map(|b| s.max_recovered_n / b)),
        _ => None,
    };
    PushCase {
        name: setup.name.clone(),
        angle_deg: setup.angle_deg,
        phase: setup.phase.map(GaitPhase::name),
        push_start_s: setup.push_start_s,
        support: setup.support.clone(),
        command_mps: setup.command,
        upper_start_n: upper,
        bound_n,
        ratio,
        search,
        error,
    }
}

/// The targets of the walking cases for this robot.
fn targets(ctx: &Context) -> Targets {
    Targets {
        velocity_pct: 100.0 * VELOCITY_TOLERANCE,
        drift_mps: DRIFT_TOLERANCE_MPS,
        min_separation_m: ctx.robot.limits.min_lateral_separation_m - SEPARATION_SLACK_M,
    }
}

/// What a walking run did, against the targets; its last command starts at `since`.
fn walk_result(
    log: &RunLog,
    s: &Summary,
    (command, since): ([f64; 2], f64),
    t: &Targets,
) -> WalkResult {
    let end = log.rows.len() as f64 * DT_S;
    let window = metrics::window_mean(log, end - cases::WINDOW_S, end, since);
    let tracking = window.map(|w| Tracking::new(w.velocity, command));
    let pass = WalkPass {
        no_fall: !s.fell,
        velocity: tracking.is_some_and(|t| t.velocity_ok()),
        drift: tracking.is_some_and(|t| t.drift_ok()),
        no_crossing: !s.feet_crossed,
        separation: s
            .min_lateral_separation_m
            .is_some_and(|d| d >= t.min_separation_m),
    };
    WalkResult {
        fell: s.fell,
        fall_time_s: s.fall_time_s,
        window,
        tracking,
        min_lateral_separation_m: s.min_lateral_separation_m,
        feet_crossed: s.feet_crossed,
        steps: s.steps,
        fallbacks: s.fallbacks,
        optimal_ticks: s.optimal_ticks,
        ticks: s.ticks,
        pass,
    }
}

fn walk_case(ctx: &Context, c: &WalkCase, t: &Targets) -> WalkCaseReport {
    let ran = ctx.run(&c.name, &c.spec);
    let (result, error) = match ran {
        Ok((log, s)) => (Some(walk_result(&log, &s, c.spec.final_command(), t)), None),
        Err(e) => (None, Some(e)),
    };
    WalkCaseReport {
        name: c.name.clone(),
        description: c.description.clone(),
        duration_s: c.spec.duration_s,
        velocity: c.spec.velocity.clone(),
        result,
        error,
    }
}

/// The reference walk: its report, and its log for the push timing.
fn reference_walk(ctx: &Context) -> (ReferenceWalk, Option<RunLog>) {
    match ctx.run("reference_walk", &RunSpec::reference_walk()) {
        Ok((log, s)) => (
            ReferenceWalk {
                phases: GaitPhases::find(&log, cases::PHASES_AFTER_S),
                steps: s.steps,
                fell: s.fell,
                error: None,
            },
            Some(log),
        ),
        Err(e) => (
            ReferenceWalk {
                phases: None,
                steps: 0,
                fell: false,
                error: Some(e),
            },
            None,
        ),
    }
}

/// A task of the middle phase.
enum Task<'a> {
    Reference,
    Standstill(f64),
    Walk(&'a WalkCase),
}

/// What a task of the middle phase gave.
enum Done {
    Reference(ReferenceWalk, Option<Box<RunLog>>),
    Push(PushCase),
    Walk(WalkCaseReport),
}

fn bound_along(bounds: &[DirectionBound], angle_deg: f64) -> &DirectionBound {
    bounds
        .iter()
        .find(|b| (b.angle_deg - angle_deg).abs() < 1e-9)
        .expect("the bounds cover every push direction")
}

/// The walking pushes: every direction × phase, timed from the reference walk `log`.
fn walking_push_setups<'a>(
    log: &RunLog,
    phases: &GaitPhases,
    bounds: &'a [DirectionBound],
) -> Vec<PushSetup<'a>> {
    let mut setups = Vec::new();
    for dir in PushDirection::ALL {
        for phase in GaitPhase::ALL {
            let start = match phase {
                GaitPhase::DoubleSupport => phases.double_support_push(PUSH_DURATION_S),
                GaitPhase::EarlySingleSupport => phases.early_single_support_push(),
                GaitPhase::LateSingleSupport => phases.late_single_support_push(),
            };
            // On the 1 ms grid of the simulation.
            let start = (start / DT_S).round() * DT_S;
            setups.push(PushSetup {
                name: format!("walking_{}_{}", dir.name(), phase.name()),
                angle_deg: dir.angle_deg(),
                phase: Some(phase),
                push_start_s: start,
                support: support_at(log, start),
                command: [cases::WALKING_PUSH_SPEED_MPS, 0.0],
                bound: bound_along(bounds, dir.angle_deg()),
                standstill: false,
            });
        }
    }
    setups
}

/// `p` relative to the working directory when inside it, else its file name.
fn shown(p: &Path) -> String {
    let abs = std::fs::canonicalize(p);
    let cwd = std::env::current_dir().and_then(std::fs::canonicalize);
    match (abs, cwd) {
        (Ok(a), Ok(c)) => match a.strip_prefix(&c) {
            Ok(rel) => rel.display().to_string(),
            Err(_) => a.file_name().map_or(a.display().to_string(), |f| {
                f.to_string_lossy().into_owned()
            }),
        },
        _ => p.display().to_string(),
    }
}

fn settings_report(ctx: &Context, opts: &SweepOptions, t_grid: f64) -> SweepSettings {
    let after = cases::RECOVERY_SETTLE_S;
    SweepSettings {
        quick: opts.quick,
        push_duration_s: PUSH_DURATION_S,
        standstill_push_start_s: cases::STANDSTILL_PUSH_S,
        after_push_s: cases::AFTER_PUSH_S,
        recovery_window_s: [after, after + cases::WINDOW_S],
        recovery_tolerance_mps: RECOVERY_TOLERANCE_MPS,
        upper_factor: UPPER_FACTOR,
        search: search_settings(opts.quick),
        bound_grid: DEFAULT_GRID,
        grid_double_support_s: t_grid,
        walking_push_speed_mps: cases::WALKING_PUSH_SPEED_MPS,
        phases_after_s: cases::PHASES_AFTER_S,
        walk_window_s: cases::WINDOW_S,
        targets: targets(ctx),
    }
}

/// Runs every case of the sweep (`runs`, `run_errors` and `elapsed_s` are left for the caller).
pub(super) fn run_all(ctx: &Context, opts: &SweepOptions) -> SweepReport {
    // When the sweep starts, on what code.
    let machine = Meta::collect(1);
    let quick = opts.quick;
    let settings = search_settings(quick);
    let t_grid = ctx
        .robot
        .limits
        .min_double_support_s
        .max(ctx.controller.horizon.binary_period_s);
    let model = CaptureModel::new(&ctx.robot);
    let every = if quick { 45 } else { 15 };
    let angles: Vec<f64> = (0..360 / every).map(|k| f64::from(k * every)).collect();
    let bounds = pool(opts.jobs, &angles, |&a| direction_bound(&model, a, t_grid));

    let walks = cases::walk_cases(ctx.robot.limits.max_velocity()[0], quick);
    let mut tasks: Vec<Task<'_>> = Vec::new();
    if !quick {
        tasks.push(Task::Reference);
    }
    tasks.extend(
        cases::standstill_angles(quick)
            .into_iter()
            .map(Task::Standstill),
    );
    tasks.extend(walks.iter().map(Task::Walk));
    let walking_pushes = if quick { 0 } else { 12 };
    let progress = Progress::new(opts.progress, tasks.len() + walking_pushes);
    let t = targets(ctx);
    let done = pool(opts.jobs, &tasks, |task| match *task {
        Task::Reference => {
            let (r, log) = reference_walk(ctx);
            progress.case(
                "reference_walk",
                &format!("{} steps, fell: {}", r.steps, r.fell),
            );
            Done::Reference(r, log.map(Box::new))
        }
        Task::Standstill(angle) => {
            let setup = PushSetup {
                name: format!("standstill_{angle:03.0}deg"),
                angle_deg: angle,
                phase: None,
                push_start_s: cases::STANDSTILL_PUSH_S,
                support: "double".into(),
                command: [0.0, 0.0],
                bound: bound_along(&bounds, angle),
                standstill: true,
            };
            let c = push_case(ctx, &setup, &settings, |f| {
                RunSpec::standstill_push(angle, f)
            });
            progress.push(&c);
            Done::Push(c)
        }
        Task::Walk(w) => {
            let c = walk_case(ctx, w, &t);
            let what = match (&c.result, &c.error) {
                (Some(r), _) if r.pass.all() => "every target met".to_string(),
                (Some(_), _) => "a target missed".to_string(),
                (None, e) => format!("error: {}", e.as_deref().unwrap_or("?")),
            };
            progress.case(&c.name, &what);
            Done::Walk(c)
        }
    });
    let (mut standstill, mut walking, mut reference) = (Vec::new(), Vec::new(), None);
    for d in done {
        match d {
            Done::Reference(r, log) => reference = Some((r, log)),
            Done::Push(c) => standstill.push(c),
            Done::Walk(c) => walking.push(c),
        }
    }

    let mut pushes = Vec::new();
    if let Some((r, Some(log))) = &reference {
        if let Some(phases) = &r.phases {
            let setups = walking_push_setups(log, phases, &bounds);
            pushes = pool(opts.jobs, &setups, |s| {
                let c = push_case(ctx, s, &settings, |f| {
                    RunSpec::walking_push(s.angle_deg, s.push_start_s, f)
                });
                progress.push(&c);
                c
            });
        }
    }
    let mut report = SweepReport {
        format: FORMAT,
        meta: SweepMeta {
            machine,
            jobs: opts.jobs,
            robot: shown(&opts.robot),
            controller: shown(&opts.controller),
        },
        settings: settings_report(ctx, opts, t_grid),
        bounds,
        standstill,
        reference_walk: reference.map(|(r, _)| r),
        walking_pushes: pushes,
        walking,
        runs: 0,
        run_errors: 0,
        elapsed_s: 0.0,
    };
    report.run_errors = report.count_errors();
    report
}
