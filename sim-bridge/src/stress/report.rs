//! The outputs of `sim-bridge stress`: [`StressReport`] (`stress.json`, format [`FORMAT`]) and
//! the table printed and written to `stress.txt` (docs/stress.md says how to read them).

use std::fmt::Write as _;
use std::path::Path;
use std::time::Duration;

use serde::Serialize;
use shared_types::Telemetry;

use super::fault_link::{LinkRecord, StateFault};
use super::matrix::{RowSpec, Settings};
use super::{StressError, StressOptions};
use crate::report::{ControllerExit, Summary};
use crate::scenario::Scenario;
use crate::sweep::meta::Meta;
use crate::sweep::report::render;

/// The `format` of `stress.json`.
pub const FORMAT: &str = "miqp-stress/1";

/// One row: what it injected and what happened.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RowResult {
    /// Name.
    pub name: String,
    /// What it injects.
    pub description: String,
    /// The controller overrides it added.
    pub sets: Vec<String>,
    /// What happened to the states on their way.
    pub state_fault: StateFault,
    /// `stress-ng` ran beside it.
    pub stress_ng: bool,
    /// The robot may fall in this row.
    pub may_fall: bool,
    /// Why the row did not run (`"skipped: stress-ng not installed"`).
    pub skipped: Option<String>,
    /// What went wrong (the run failed, the controller exited, interrupted).
    pub error: Option<String>,
    /// Control ticks the controller ran (its telemetry).
    pub ticks: u64,
    /// States the bridge's loop published.
    pub states: u64,
    /// States lost on the way (dropped-states row).
    pub states_dropped: u64,
    /// States that reached the controller.
    pub states_delivered: u64,
    /// Delivered states answered by a plan.
    pub states_answered: u64,
    /// Delivered states no plan answered.
    pub states_unanswered: u64,
    /// States the controller skipped for a newer one (it takes the newest after a stall).
    pub states_superseded: u64,
    /// Ticks whose solve stopped at the deadline, forced delays included (the controller's).
    pub deadline_misses: u64,
    /// Fallbacks published by the control thread (its solve missed the deadline or failed).
    pub fallbacks_deadline: u64,
    /// Fallbacks published by the watchdog (the control thread stalled).
    pub fallbacks_watchdog: u64,
    /// The longest run of consecutive states answered by a fallback (from the plans received).
    pub longest_fallback_run: u64,
    /// Solve time p99 and max over the plans received (µs).
    pub solve_us: [u64; 2],
    /// State→plan round trip p99 (µs), including the solve (and a hold of the state).
    pub round_trip_p99_us: Option<f64>,
    /// The robot fell.
    pub fell: bool,
    /// When (s).
    pub fall_time_s: Option<f64>,
    /// Touchdowns.
    pub steps: usize,
    /// Largest heap allocations of one steady-state tick of the controller.
    pub allocations_max: Option<u64>,
    /// How the controller child ended.
    pub controller_exit: Option<ControllerExit>,
    /// How `stress-ng` ended (killed after the run).
    pub stress_ng_exit: Option<ControllerExit>,
    /// The row ran, every delivered state was answered or superseded, and the robot did not
    /// fall unless it may.
    pub pass: bool,
}

impl RowResult {
    /// A row not run yet.
    pub fn new(spec: &RowSpec) -> RowResult {
        RowResult {
            name: spec.name.clone(),
            description: spec.description.clone(),
            sets: spec.sets.clone(),
            state_fault: spec.state_fault,
            stress_ng: spec.stress_ng,
            may_fall: spec.may_fall,
            skipped: None,
            error: None,
            ticks: 0,
            states: 0,
            states_dropped: 0,
            states_delivered: 0,
            states_answered: 0,
            states_unanswered: 0,
            states_superseded: 0,
            deadline_misses: 0,
            fallbacks_deadline: 0,
            fallbacks_watchdog: 0,
            longest_fallback_run: 0,
            solve_us: [0, 0],
            round_trip_p99_us: None,
            fell: false,
            fall_time_s: None,
            steps: 0,
            allocations_max: None,
            controller_exit: None,
            stress_ng_exit: None,
            pass: false,
        }
    }

    /// Takes what the run's summary and the fault link recorded.
    pub fn fill(&mut self, s: &Summary, rec: &LinkRecord) {
        let t: Telemetry = s.controller.map(|c| c.last).unwrap_or_default();
        self.ticks = t.ticks;
        self.states = rec.handed;
        self.states_dropped = rec.dropped.len() as u64;
        self.states_delivered = rec.delivered.len() as u64;
        let unanswered = rec.unanswered().len() as u64;
        self.states_unanswered = unanswered;
        self.states_answered = self.states_delivered - unanswered;
        self.states_superseded = t
            .states_received
            .saturating_sub(t.ticks + t.states_rejected);
        self.deadline_misses = t.deadline_misses;
        self.fallbacks_watchdog = t.watchdog_fallbacks;
        self.fallbacks_deadline = t.fallbacks.saturating_sub(t.watchdog_fallbacks);
        self.longest_fallback_run = rec.longest_fallback_run();
        self.solve_us = [s.solve_us.p99, s.solve_us.max];
        self.round_trip_p99_us = s.round_trip_us.map(|r| r.p99);
        self.fell = s.fell;
        self.fall_time_s = s.fall_time_s;
        self.steps = s.steps;
        self.allocations_max = s.allocations_per_tick.map(|a| a.max);
        self.controller_exit = s.controller_exit;
    }

    /// Sets [`RowResult::pass`].
    pub fn judge(&mut self) {
        self.pass = self.skipped.is_none()
            && self.error.is_none()
            && self.states_delivered > 0
            && self.states_unanswered <= self.states_superseded
            && (self.may_fall || !self.fell);
    }

    /// A row that must not fall and fell, or that failed to run.
    pub fn failed(&self) -> bool {
        self.skipped.is_none() && !self.pass
    }
}

/// Where, when, on what, and from which files.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StressMeta {
    /// Commit, date, CPU, CPUs, threads per solve.
    #[serde(flatten)]
    pub machine: Meta,
    /// The scenario file, relative to the working directory when inside it.
    pub scenario: String,
    /// Its controller file, the same way.
    pub controller: String,
    /// The bridge's loop ran under SCHED_FIFO at this priority.
    pub rt_priority: Option<i32>,
    /// The machine's load averages over 1, 5 and 15 minutes when the matrix started
    /// (`/proc/loadavg`; `null` where there is none): other work competing for the CPUs.
    pub load_average: Option<[f64; 3]>,
}

/// The load averages of `/proc/loadavg`.
pub fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = text.split_whitespace().map(|v| v.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

/// Everything `sim-bridge stress` measured (`stress.json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StressReport {
    /// [`FORMAT`].
    pub format: &'static str,
    /// Where, when, on what.
    pub meta: StressMeta,
    /// The reduced matrix (`--quick`).
    pub quick: bool,
    /// The numbers the rows are built from.
    pub settings: Settings,
    /// The rows, in order.
    pub rows: Vec<RowResult>,
    /// Rows that failed (a fall where none is allowed, an unanswered state, an error).
    pub failed_rows: usize,
    /// Rows skipped (stress-ng missing).
    pub skipped_rows: usize,
    /// Wall time (s).
    pub elapsed_s: f64,
}

/// `path` relative to the working directory when inside it, else its file name.
pub fn shown(path: &Path) -> String {
    let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let cwd = std::env::current_dir()
        .ok()
        .and_then(|d| std::fs::canonicalize(d).ok());
    match cwd.and_then(|d| abs.strip_prefix(d).ok().map(Path::to_path_buf)) {
        Some(rel) => rel.display().to_string(),
        None => abs
            .file_name()
            .map_or_else(|| abs.display().to_string(), |n| n.to_string_lossy().into()),
    }
}

impl StressReport {
    /// The report of `rows`, run with `opts` on `scenario`.
    pub fn new(
        opts: &StressOptions,
        scenario: &Scenario,
        settings: Settings,
        rows: Vec<RowResult>,
        elapsed: Duration,
        load_average: Option<[f64; 3]>,
    ) -> StressReport {
        StressReport {
            format: FORMAT,
            meta: StressMeta {
                machine: Meta::collect(scenario.controller.solver.threads),
                scenario: shown(&opts.scenario),
                controller: shown(&scenario.controller_path),
                rt_priority: opts.rt_priority,
                load_average,
            },
            quick: opts.quick,
            settings,
            failed_rows: rows.iter().filter(|r| r.failed()).count(),
            skipped_rows: rows.iter().filter(|r| r.skipped.is_some()).count(),
            rows,
            elapsed_s: elapsed.as_secs_f64(),
        }
    }
}

/// Writes `stress.json` and `stress.txt` into `dir`.
pub fn write(dir: &Path, report: &StressReport) -> Result<(), StressError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |error| StressError::Io { path, error }
    };
    let json = dir.join("stress.json");
    let text = serde_json::to_string_pretty(report).expect("the report serialises");
    std::fs::write(&json, text + "\n").map_err(io(&json))?;
    let txt = dir.join("stress.txt");
    std::fs::write(&txt, table(report)).map_err(io(&txt))
}

fn ms(us: f64) -> String {
    format!("{:.1}", us / 1e3)
}

/// The cells of a row, after its name.
fn cells(r: &RowResult) -> Vec<String> {
    if let Some(s) = &r.skipped {
        return vec![s.clone()];
    }
    let verdict = match (&r.error, r.pass) {
        (Some(e), _) => format!("ERROR: {e}"),
        (None, true) if r.fell => "pass (may fall)".into(),
        (None, true) => "pass".into(),
        (None, false) if r.fell => "FAIL: fell".into(),
        (None, false) => "FAIL: unanswered states".into(),
    };
    vec![
        r.ticks.to_string(),
        r.deadline_misses.to_string(),
        format!("{} / {}", r.fallbacks_deadline, r.fallbacks_watchdog),
        r.longest_fallback_run.to_string(),
        format!(
            "{} / {}",
            ms(r.solve_us[0] as f64),
            ms(r.solve_us[1] as f64)
        ),
        r.round_trip_p99_us.map_or("-".into(), ms),
        format!(
            "{}/{}{}",
            r.states_answered,
            r.states_delivered,
            if r.states_dropped > 0 {
                format!(" ({} lost)", r.states_dropped)
            } else {
                String::new()
            }
        ),
        if r.fell { "yes" } else { "no" }.into(),
        r.fall_time_s.map_or("-".into(), |t| format!("{t:.2}")),
        verdict,
    ]
}

/// The header of the table.
pub const HEADER: [&str; 12] = [
    "row",
    "ticks",
    "misses",
    "fallbacks (deadline / watchdog)",
    "longest fallback run",
    "solve p99 / max (ms)",
    "round trip p99 (ms)",
    "answered",
    "fell",
    "at (s)",
    "verdict",
    "",
];

/// The table (printed, and written to `stress.txt`).
pub fn table(r: &StressReport) -> String {
    let mut out = String::new();
    let s = &r.settings;
    let _ = writeln!(
        out,
        "{}: realtime co-process runs, period {} ms, solve deadline {} ms, watchdog {} ms; a \
         forced miss sleeps {} ms, a stall {} ms.\n",
        r.meta.scenario,
        s.period_ms,
        s.deadline_ms,
        s.hard_deadline_ms,
        s.miss_delay_ms,
        s.stall_delay_ms
    );
    let rows: Vec<Vec<String>> = r
        .rows
        .iter()
        .map(|row| {
            let mut v = vec![row.name.clone()];
            v.extend(cells(row));
            v
        })
        .collect();
    render(&mut out, &HEADER[..11], &rows);
    let _ = writeln!(out);
    for row in &r.rows {
        let _ = writeln!(out, "  {}: {}", row.name, row.description);
    }
    let _ = writeln!(
        out,
        "\n{} row(s) failed, {} skipped, in {:.0} s; commit {}{}, {}, {} CPUs, load average {} \
         at the start.",
        r.failed_rows,
        r.skipped_rows,
        r.elapsed_s,
        r.meta.machine.commit,
        if r.meta.machine.dirty { " (dirty)" } else { "" },
        r.meta.machine.cpu_model,
        r.meta.machine.cpus,
        r.meta
            .load_average
            .map_or("unknown".into(), |l| format!("{:.1}", l[0]))
    );
    out
}

/// One line per finished row, for the progress on stderr.
pub fn progress_line(r: &RowResult) -> String {
    let c = cells(r);
    if c.len() == 1 {
        return format!("stress: {}: {}", r.name, c[0]);
    }
    format!(
        "stress: {}: {} ticks, {} misses, fallbacks {}, fell {}: {}",
        r.name, c[0], c[1], c[2], c[7], c[9]
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(may_fall: bool) -> RowSpec {
        RowSpec {
            name: "r".into(),
            description: "d".into(),
            sets: Vec::new(),
            state_fault: StateFault::None,
            stress_ng: false,
            may_fall,
        }
    }

    #[test]
    fn verdicts() {
        let mut r = RowResult::new(&spec(false));
        r.states_delivered = 10;
        r.states_answered = 10;
        r.judge();
        assert!(r.pass && !r.failed());
        r.fell = true;
        r.judge();
        assert!(!r.pass && r.failed());
        assert_eq!(cells(&r)[9], "FAIL: fell");
        let mut m = RowResult::new(&spec(true));
        m.states_delivered = 10;
        m.fell = true;
        m.judge();
        assert!(m.pass);
        assert_eq!(cells(&m)[9], "pass (may fall)");
        m.states_unanswered = 2;
        m.states_superseded = 1;
        m.judge();
        assert!(!m.pass);
        let mut s = RowResult::new(&spec(false));
        s.skipped = Some("skipped: stress-ng not installed".into());
        s.judge();
        assert!(!s.pass && !s.failed());
        assert_eq!(
            progress_line(&s),
            "stress: r: skipped: stress-ng not installed"
        );
        assert!(load_average().is_some_and(|l| l.iter().all(|v| *v >= 0.0)));
    }
}
