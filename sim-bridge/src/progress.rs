//! The progress line of a run: [`RunWatch`] wraps the run's [`PlanSource`] or [`RealtimeLink`]
//! and counts, from the states and plans that pass through it, the simulated time, the
//! touchdowns, the misses (plans not certified within the solve budget) and the fallbacks; a drawing thread shows them on a
//! [`controller::progress`] bar [`REFRESH_HZ`] times per second.
//!
//! The run's loop only stores counters (a few relaxed atomic stores per control tick, no lock, no
//! system call): the bar's drawing (a terminal write) never happens on the 1 ms loop. With stderr
//! not a terminal the bar is hidden and no thread is started.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use controller::progress::{Progress, ProgressLine, REFRESH_HZ};
use shared_types::{Plan, PlanStatus, RobotState};

use crate::runner::{PlanSource, PlanSourceError, RealtimeLink, RunLog};
use crate::scenario::Scenario;

/// What the loop has seen so far (written by the loop, read by the drawing thread).
#[derive(Debug, Default)]
pub struct Counters {
    /// Simulated time of the newest state (ms).
    t_ms: AtomicU64,
    /// Touchdowns seen in the states (a foot going from swing to contact).
    steps: AtomicU64,
    /// Plans not certified in time: a solve longer than the budget, or stopped uncertified
    /// (`feasible`); fallbacks are counted apart.
    misses: AtomicU64,
    /// Fallback plans.
    fallbacks: AtomicU64,
}

impl Counters {
    /// `(t_ms, steps, misses, fallbacks)` so far.
    pub fn get(&self) -> (u64, u64, u64, u64) {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        (
            l(&self.t_ms),
            l(&self.steps),
            l(&self.misses),
            l(&self.fallbacks),
        )
    }
}

/// The progress line text: simulated time against the duration, and the counts.
pub fn message(c: &Counters, duration_s: f64) -> String {
    let (t_ms, steps, misses, fallbacks) = c.get();
    format!(
        "{:.1}/{:.1} s, {steps} steps, {misses} misses, {fallbacks} fallbacks",
        t_ms as f64 / 1000.0,
        duration_s
    )
}

/// Shows a run's progress on a bar (see the module documentation); stops drawing when dropped.
pub struct RunWatch {
    counters: Arc<Counters>,
    budget_us: f64,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl RunWatch {
    /// Watches a run of `duration_s` whose solves have `budget_s` each, drawn on `line`. Without
    /// `label` the bar counts the run: its position is the simulated time in ms; with one the bar
    /// counts something else (the rows of `sim-bridge stress`) and the watch sets only its message
    /// (`label: ` and the counts). `shown` is [`Progress::is_shown`]: without it no thread is
    /// started.
    pub fn new(
        line: ProgressLine,
        shown: bool,
        duration_s: f64,
        budget_s: f64,
        label: Option<&str>,
    ) -> RunWatch {
        let counters = Arc::new(Counters::default());
        let stop = Arc::new(AtomicBool::new(false));
        let thread = shown.then(|| {
            let (c, s) = (counters.clone(), stop.clone());
            let label = label.map(str::to_string);
            let period = Duration::from_millis(1000 / u64::from(REFRESH_HZ));
            std::thread::Builder::new()
                .name("progress".into())
                .spawn(move || {
                    while !s.load(Ordering::Relaxed) {
                        let text = message(&c, duration_s);
                        match &label {
                            None => {
                                line.set_message(text);
                                line.set_position(c.get().0);
                            }
                            Some(l) => line.set_message(format!("{l}: {text}")),
                        }
                        std::thread::park_timeout(period);
                    }
                })
                .ok()
        });
        RunWatch {
            counters,
            budget_us: budget_s * 1e6,
            stop,
            thread: thread.flatten(),
        }
    }

    /// A bar for a whole run of `duration_s` (its position the simulated ms), named `label`,
    /// and its watch.
    pub fn run_bar(label: &str, duration_s: f64, budget_s: f64) -> (Progress, RunWatch) {
        let bar = Progress::without_count((duration_s * 1000.0).round() as u64, label);
        let watch = RunWatch::new(bar.line(), bar.is_shown(), duration_s, budget_s, None);
        (bar, watch)
    }

    /// The bar and watch of a run of `scenario`, named after it; the budget is the one the
    /// summary counts misses against (`solver.deadline_ms`, else the control period).
    pub fn for_scenario(scenario: &Scenario) -> (Progress, RunWatch) {
        let ms = scenario.controller.solver.deadline_ms;
        let budget_s = if ms > 0.0 {
            ms / 1000.0
        } else {
            scenario.controller.horizon.period_s
        };
        RunWatch::run_bar(&scenario.name, scenario.duration_s, budget_s)
    }

    /// The counters so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// `source` with its states and plans counted.
    pub fn watch<'a, S: ?Sized>(&'a self, source: &'a mut S) -> Watched<'a, S> {
        Watched {
            inner: source,
            watch: self,
            contacts: None,
        }
    }

    fn saw_state(&self, state: &RobotState, contacts: &mut Option<[bool; 2]>) {
        let c = &self.counters;
        c.t_ms.store(
            (state.t * 1000.0).round().max(0.0) as u64,
            Ordering::Relaxed,
        );
        let now = [state.feet[0].in_contact != 0, state.feet[1].in_contact != 0];
        if let Some(before) = *contacts {
            let landed = (0..2).filter(|&i| now[i] && !before[i]).count() as u64;
            if landed > 0 {
                c.steps.fetch_add(landed, Ordering::Relaxed);
            }
        }
        *contacts = Some(now);
    }

    fn saw_plan(&self, plan: &Plan) {
        let c = &self.counters;
        let late =
            plan.status == PlanStatus::Feasible || plan.solve_time_us as f64 > self.budget_us;
        if plan.status == PlanStatus::Fallback {
            c.fallbacks.fetch_add(1, Ordering::Relaxed);
        } else if late {
            c.misses.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl Drop for RunWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// A [`PlanSource`] or [`RealtimeLink`] whose traffic a [`RunWatch`] counts.
pub struct Watched<'a, S: ?Sized> {
    inner: &'a mut S,
    watch: &'a RunWatch,
    /// The contacts of the previous state.
    contacts: Option<[bool; 2]>,
}

impl<S: PlanSource + ?Sized> PlanSource for Watched<'_, S> {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        self.watch.saw_state(state, &mut self.contacts);
        self.inner.plan(state, plan)?;
        self.watch.saw_plan(plan);
        Ok(())
    }

    fn round_trip(&self) -> Option<Duration> {
        self.inner.round_trip()
    }

    fn received_ns(&self) -> Option<u64> {
        self.inner.received_ns()
    }

    fn finish(&mut self, log: &mut RunLog) {
        self.inner.finish(log);
    }
}

impl<S: RealtimeLink + ?Sized> RealtimeLink for Watched<'_, S> {
    fn send_state(&mut self, state: &RobotState) -> Result<(), PlanSourceError> {
        self.watch.saw_state(state, &mut self.contacts);
        self.inner.send_state(state)
    }

    fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError> {
        let got = self.inner.try_receive(plan)?;
        if got {
            self.watch.saw_plan(plan);
        }
        Ok(got)
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), PlanSourceError> {
        self.inner.wait(timeout)
    }

    fn finish(&mut self, log: &mut RunLog) {
        self.inner.finish(log);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::run_lockstep;
    use crate::test_support::{scenario, StandSource};

    /// Stands, lifting the left foot at the first tick (it lands again at the third state).
    struct LiftOnce(StandSource);

    impl PlanSource for LiftOnce {
        fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
            self.0.plan(state, plan)?;
            if state.seq == 0 {
                plan.samples[1].feet[0].in_contact = 0;
            }
            Ok(())
        }
    }

    #[test]
    fn the_watch_counts_what_the_run_saw_and_stays_hidden_without_a_terminal() {
        let mut sc = scenario(0.6);
        sc.pushes.clear();
        let (bar, watch) = RunWatch::run_bar("test", sc.duration_s, 0.1);
        assert!(
            !bar.is_shown(),
            "the test harness's stderr is not a terminal"
        );
        assert!(watch.thread.is_none());
        let mut stand = StandSource::new(0.1);
        stand.solve_us = vec![10, 150_000];
        stand.status = vec![
            PlanStatus::Optimal,
            PlanStatus::Optimal,
            PlanStatus::Fallback,
            PlanStatus::Optimal,
            PlanStatus::Feasible,
            PlanStatus::Fallback,
        ];
        let mut source = LiftOnce(stand);
        let log = run_lockstep(&sc, &mut watch.watch(&mut source)).unwrap();
        let (t_ms, steps, misses, fallbacks) = watch.counters().get();
        let last_state = log.ticks.last().unwrap().t;
        assert_eq!(t_ms, (last_state * 1000.0).round() as u64);
        assert_eq!(steps, log.touchdowns.len() as u64);
        assert_eq!(steps, 1);
        // Ticks 0..6: 150 ms solves at 1, 3, 5, stopped uncertified at 4; fallbacks at 2 and 5
        // (not also misses).
        assert_eq!((misses, fallbacks), (3, 2));
        assert_eq!(
            message(watch.counters(), sc.duration_s),
            "0.5/0.6 s, 1 steps, 3 misses, 2 fallbacks"
        );
    }
}
