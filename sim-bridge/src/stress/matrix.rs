//! The rows of the stress matrix: what each one injects, and whether the robot may fall in it.
//!
//! The delays follow the scenario's controller file: a forced miss sleeps
//! `(solver.deadline_ms + runtime.hard_deadline_ms) / 2` inside the tick, before the solve
//! (past the solve deadline, before the watchdog: the control thread answers with the last valid
//! plan), a stall `runtime.hard_deadline_ms + period / 2` (the watchdog answers first, and the
//! next state waits for the control thread). `debug_delay_every = N` delays the controller's
//! ticks N, 2N, … (its ticks count from 1, so the states numbered N−1, 2N−1, … from 0); with
//! `debug_delay_burst = B` the ticks N … N+B−1, 2N … 2N+B−1, ….
//!
//! The bursts start every [`BURST_EVERY`] ticks (2 s at 0.1 s: during the recovery from
//! `push_recovery`'s push, while standing after it, at the end), away from the push's onset;
//! `burst_3_at_push` puts a burst of 3 over the scenario's first push (the states one period
//! before it, at it and one after): the worst alignment, a row that may fall (docs/stress.md
//! says why it does).

use serde::Serialize;

use super::fault_link::StateFault;
use crate::scenario::Scenario;

/// The numbers the rows are built from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Settings {
    /// Control period (ms).
    pub period_ms: f64,
    /// The solve deadline of the scenario's controller (ms).
    pub deadline_ms: f64,
    /// Its watchdog's hard deadline (ms).
    pub hard_deadline_ms: f64,
    /// The delay of a forced miss (ms).
    pub miss_delay_ms: f64,
    /// The delay of a stall (ms).
    pub stall_delay_ms: f64,
    /// Bursts start every this many ticks.
    pub burst_every: u64,
    /// The burst over the first push starts every this many ticks (`null`: the scenario has no
    /// push).
    pub push_burst_every: Option<u64>,
    /// A stall every this many ticks.
    pub stall_every: u64,
    /// `stress-ng --cpu` workers: the CPUs available.
    pub cores: usize,
    /// How long every state is held back in the delayed-states row (ms).
    pub state_delay_ms: f64,
    /// Every this many-th state is lost in the dropped-states row.
    pub drop_every: u64,
}

impl Settings {
    /// The settings for `scenario` (its controller's deadlines) on a machine of `cores` CPUs.
    pub fn of(scenario: &Scenario, cores: usize) -> Settings {
        let c = &scenario.controller;
        let period_ms = c.horizon.period_s * 1e3;
        let (deadline_ms, hard_deadline_ms) = (c.solver.deadline_ms, c.runtime.hard_deadline_ms);
        Settings {
            period_ms,
            deadline_ms,
            hard_deadline_ms,
            miss_delay_ms: (0.5 * (deadline_ms + hard_deadline_ms)).round(),
            stall_delay_ms: (hard_deadline_ms + 0.5 * period_ms).round(),
            burst_every: BURST_EVERY,
            push_burst_every: scenario
                .pushes
                .iter()
                .map(|p| p.start_s)
                .reduce(f64::min)
                .map(|t| (t / c.horizon.period_s).round() as u64)
                .filter(|&k| k >= 3),
            stall_every: 10,
            cores,
            state_delay_ms: (0.3 * period_ms).round(),
            drop_every: 5,
        }
    }
}

/// Bursts of misses start every this many ticks.
pub const BURST_EVERY: u64 = 20;

/// One row of the matrix.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RowSpec {
    /// Name (unique; the row's output directory).
    pub name: String,
    /// What it injects, in words.
    pub description: String,
    /// The `--set` overrides it adds (controller role).
    pub sets: Vec<String>,
    /// What happens to the states on their way.
    pub state_fault: StateFault,
    /// `stress-ng --cpu <cores>` runs beside it.
    pub stress_ng: bool,
    /// The robot may fall in this row (a fall is reported, not a failure).
    pub may_fall: bool,
}

fn delays(every: u64, ms: f64, burst: u64) -> Vec<String> {
    let mut v = vec![
        format!("controller.runtime.debug_delay_every={every}"),
        format!("controller.runtime.debug_delay_ms={ms:?}"),
    ];
    if burst > 1 {
        v.push(format!("controller.runtime.debug_delay_burst={burst}"));
    }
    v
}

fn row(name: &str, description: String, sets: Vec<String>, may_fall: bool) -> RowSpec {
    RowSpec {
        name: name.into(),
        description,
        sets,
        state_fault: StateFault::None,
        stress_ng: false,
        may_fall,
    }
}

/// The rows: every one (the reduced set with `quick`), mildest first within each kind.
pub fn rows(s: &Settings, quick: bool) -> Vec<RowSpec> {
    let miss = |every: u64| {
        row(
            &format!("miss_1_in_{every}"),
            format!(
                "1 tick in {every} sleeps {} ms before its solve (deadline {} ms)",
                s.miss_delay_ms, s.deadline_ms
            ),
            delays(every, s.miss_delay_ms, 1),
            every < 5,
        )
    };
    let burst = |n: u64| {
        row(
            &format!("burst_{n}"),
            format!(
                "every {} ticks, {n} consecutive ticks sleep {} ms",
                s.burst_every, s.miss_delay_ms
            ),
            delays(s.burst_every, s.miss_delay_ms, n),
            n > 3,
        )
    };
    let mut all = vec![
        row("baseline", "no fault".into(), Vec::new(), false),
        miss(10),
        miss(5),
        miss(2),
        burst(3),
        burst(5),
    ];
    if let Some(every) = s.push_burst_every {
        all.push(row(
            "burst_3_at_push",
            format!(
                "3 consecutive ticks sleep {} ms from the state before the first push on, every \
                 {every} ticks",
                s.miss_delay_ms
            ),
            delays(every, s.miss_delay_ms, 3),
            true,
        ));
    }
    all.extend([
        row(
            "stall",
            format!(
                "1 tick in {} the control thread stalls {} ms (watchdog at {} ms)",
                s.stall_every, s.stall_delay_ms, s.hard_deadline_ms
            ),
            delays(s.stall_every, s.stall_delay_ms, 1),
            false,
        ),
        RowSpec {
            stress_ng: true,
            ..row(
                "stress_ng",
                format!("stress-ng --cpu {} beside the run", s.cores),
                Vec::new(),
                false,
            )
        },
        RowSpec {
            state_fault: StateFault::Delay {
                ms: s.state_delay_ms,
            },
            ..row(
                "delayed_states",
                format!("every state held back {} ms", s.state_delay_ms),
                Vec::new(),
                false,
            )
        },
        RowSpec {
            state_fault: StateFault::Drop {
                every: s.drop_every,
            },
            ..row(
                "dropped_states",
                format!("1 state in {} lost", s.drop_every),
                Vec::new(),
                false,
            )
        },
    ]);
    if quick {
        let keep = [
            "miss_1_in_5",
            "burst_3",
            "stall",
            "stress_ng",
            "dropped_states",
        ];
        all.retain(|r| keep.contains(&r.name.as_str()));
    }
    all
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> Settings {
        Settings {
            period_ms: 100.0,
            deadline_ms: 60.0,
            hard_deadline_ms: 90.0,
            miss_delay_ms: 75.0,
            stall_delay_ms: 140.0,
            burst_every: 20,
            push_burst_every: Some(10),
            stall_every: 10,
            cores: 2,
            state_delay_ms: 30.0,
            drop_every: 5,
        }
    }

    #[test]
    fn the_rows_and_which_may_fall() {
        let all = rows(&settings(), false);
        let names: Vec<&str> = all.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "baseline",
                "miss_1_in_10",
                "miss_1_in_5",
                "miss_1_in_2",
                "burst_3",
                "burst_5",
                "burst_3_at_push",
                "stall",
                "stress_ng",
                "delayed_states",
                "dropped_states"
            ]
        );
        let may: Vec<&str> = all
            .iter()
            .filter(|r| r.may_fall)
            .map(|r| r.name.as_str())
            .collect();
        assert_eq!(may, ["miss_1_in_2", "burst_5", "burst_3_at_push"]);
        let b3 = &all[4];
        assert_eq!(
            b3.sets,
            [
                "controller.runtime.debug_delay_every=20",
                "controller.runtime.debug_delay_ms=75.0",
                "controller.runtime.debug_delay_burst=3"
            ]
        );
        assert_eq!(all[6].sets[0], "controller.runtime.debug_delay_every=10");
        assert_eq!(all[7].sets[1], "controller.runtime.debug_delay_ms=140.0");
        let no_push = Settings {
            push_burst_every: None,
            ..settings()
        };
        assert_eq!(rows(&no_push, false).len(), 10);
        let quick = rows(&settings(), true);
        assert_eq!(quick.len(), 5);
        assert!(quick.iter().all(|r| !r.may_fall));
        for r in &all {
            for s in &r.sets {
                s.parse::<controller::config::Override>().unwrap();
            }
        }
    }
}
