//! [`FaultLink`]: a [`RealtimeLink`] around another one that loses or delays state samples on
//! their way to the controller (the bridge side of the stress matrix), and records every plan
//! that comes back, so that a stress row can tell which states were answered, and how.
//!
//! - [`StateFault::Drop`]: every N-th state (seq N−1, 2N−1, …) is never published;
//! - [`StateFault::Delay`]: every state is held back for D ms, then published in order (the
//!   realtime loop calls [`RealtimeLink::try_receive`] and [`RealtimeLink::wait`] every 1 ms
//!   step, and the wait ends at the next release, so a state goes out within a step of its
//!   time).
//!
//! The realtime loop does not know: it counts every state as sent at the instant it handed it
//! over, so its round trip includes the hold. At the end of the run ([`RealtimeLink::finish`])
//! the link publishes what it still holds and waits (at most [`DRAIN`]) for the answers to the
//! states it delivered, so that a state answered just after the last step is not counted as
//! unanswered.

use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

use serde::Serialize;
use shared_types::{Plan, PlanStatus, RobotState};

use crate::runner::{PlanSourceError, RealtimeLink, RunLog};

/// Longest wait at the end of a run for the answers still outstanding.
pub const DRAIN: Duration = Duration::from_millis(500);

/// What happens to the state samples on their way to the controller.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum StateFault {
    /// Every state is published at once.
    None,
    /// Every `every`-th state is lost.
    Drop {
        /// 2 or more.
        every: u64,
    },
    /// Every state is published `ms` after the loop handed it over.
    Delay {
        /// Milliseconds, positive.
        ms: f64,
    },
}

/// The states and the answers a [`FaultLink`] saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LinkRecord {
    /// States the loop handed over.
    pub handed: u64,
    /// Seqs of the states that were published to the controller.
    pub delivered: Vec<u64>,
    /// Seqs of the states that were lost.
    pub dropped: Vec<u64>,
    /// The first answer to each state (by seq) and its status.
    pub answers: BTreeMap<u64, PlanStatus>,
}

impl LinkRecord {
    /// Delivered states no plan answered.
    pub fn unanswered(&self) -> Vec<u64> {
        self.delivered
            .iter()
            .copied()
            .filter(|s| !self.answers.contains_key(s))
            .collect()
    }

    /// The longest run of answers that were fallbacks, over the answered states in seq order
    /// (a state without an answer neither extends nor ends a run).
    pub fn longest_fallback_run(&self) -> u64 {
        let (mut best, mut run) = (0, 0);
        for status in self.answers.values() {
            if *status == PlanStatus::Fallback {
                run += 1;
                best = best.max(run);
            } else {
                run = 0;
            }
        }
        best
    }
}

/// A [`RealtimeLink`] that applies a [`StateFault`] to the states and records the answers.
pub struct FaultLink<'a> {
    inner: &'a mut dyn RealtimeLink,
    fault: StateFault,
    held: VecDeque<(Instant, RobotState)>,
    /// What was seen.
    pub record: LinkRecord,
}

impl<'a> FaultLink<'a> {
    /// `inner` with `fault`.
    pub fn new(inner: &'a mut dyn RealtimeLink, fault: StateFault) -> FaultLink<'a> {
        FaultLink {
            inner,
            fault,
            held: VecDeque::with_capacity(64),
            record: LinkRecord::default(),
        }
    }

    fn publish(&mut self, state: &RobotState) -> Result<(), PlanSourceError> {
        self.inner.send_state(state)?;
        self.record.delivered.push(state.seq);
        Ok(())
    }

    /// Publishes the held states whose time has come.
    fn release(&mut self, now: Instant) -> Result<(), PlanSourceError> {
        while let Some((at, _)) = self.held.front() {
            if *at > now {
                break;
            }
            let (_, state) = self.held.pop_front().expect("a front element");
            self.publish(&state)?;
        }
        Ok(())
    }
}

impl RealtimeLink for FaultLink<'_> {
    fn send_state(&mut self, state: &RobotState) -> Result<(), PlanSourceError> {
        self.record.handed += 1;
        match self.fault {
            StateFault::None => self.publish(state),
            StateFault::Drop { every } => {
                if (state.seq + 1).is_multiple_of(every) {
                    self.record.dropped.push(state.seq);
                    Ok(())
                } else {
                    self.publish(state)
                }
            }
            StateFault::Delay { ms } => {
                let at = Instant::now() + Duration::from_secs_f64(ms * 1e-3);
                self.held.push_back((at, *state));
                Ok(())
            }
        }
    }

    fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError> {
        self.release(Instant::now())?;
        let got = self.inner.try_receive(plan)?;
        if got {
            self.record
                .answers
                .entry(plan.state_seq)
                .or_insert(plan.status);
        }
        Ok(got)
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), PlanSourceError> {
        let now = Instant::now();
        self.release(now)?;
        let until_release = self
            .held
            .front()
            .map_or(timeout, |(at, _)| at.saturating_duration_since(now));
        self.inner.wait(timeout.min(until_release))
    }

    fn finish(&mut self, log: &mut RunLog) {
        // What is still held goes out now; then the answers still outstanding are awaited.
        while let Some((_, state)) = self.held.pop_front() {
            if self.publish(&state).is_err() {
                break;
            }
        }
        let end = Instant::now() + DRAIN;
        let mut plan = Plan::default();
        while Instant::now() < end && !self.record.unanswered().is_empty() {
            match self.try_receive(&mut plan) {
                Ok(true) => continue,
                Ok(false) => {}
                Err(_) => break,
            }
            if self.inner.wait(Duration::from_millis(5)).is_err() {
                break;
            }
        }
        self.inner.finish(log);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A link that answers every state at once with the status `status(seq)`.
    struct Echo {
        queue: VecDeque<Plan>,
        status: fn(u64) -> PlanStatus,
        sent: Vec<(u64, Instant)>,
    }

    impl RealtimeLink for Echo {
        fn send_state(&mut self, state: &RobotState) -> Result<(), PlanSourceError> {
            self.sent.push((state.seq, Instant::now()));
            self.queue.push_back(Plan {
                state_seq: state.seq,
                status: (self.status)(state.seq),
                ..Plan::default()
            });
            Ok(())
        }
        fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError> {
            Ok(self.queue.pop_front().map(|p| *plan = p).is_some())
        }
        fn wait(&mut self, timeout: Duration) -> Result<(), PlanSourceError> {
            std::thread::sleep(timeout.min(Duration::from_millis(1)));
            Ok(())
        }
    }

    fn echo(status: fn(u64) -> PlanStatus) -> Echo {
        Echo {
            queue: VecDeque::new(),
            status,
            sent: Vec::new(),
        }
    }

    fn state(seq: u64) -> RobotState {
        RobotState {
            seq,
            ..RobotState::default()
        }
    }

    fn empty_log() -> RunLog {
        RunLog {
            planned_footsteps: Vec::new(),
            rows: Vec::new(),
            ticks: Vec::new(),
            touchdowns: Vec::new(),
            initial_feet: [[0.0; 2]; 2],
            foot_half: [0.1, 0.05],
            fall_time_s: None,
            refused_liftoffs: 0,
            control_period_s: 0.1,
            deadline_s: 0.1,
            clock: crate::scenario::Clock::Realtime,
            interrupted: false,
            stand_steps: 0,
            controller: None,
            realtime: None,
        }
    }

    #[test]
    fn every_nth_state_is_dropped_and_the_others_answered() {
        let mut inner = echo(|_| PlanStatus::Optimal);
        let mut link = FaultLink::new(&mut inner, StateFault::Drop { every: 3 });
        let mut plan = Plan::default();
        for seq in 0..9 {
            link.send_state(&state(seq)).unwrap();
            while link.try_receive(&mut plan).unwrap() {}
        }
        let r = link.record.clone();
        assert_eq!(r.handed, 9);
        assert_eq!(r.dropped, [2, 5, 8]);
        assert_eq!(r.delivered, [0, 1, 3, 4, 6, 7]);
        assert!(r.unanswered().is_empty());
        assert_eq!(inner.sent.len(), 6);
    }

    #[test]
    fn a_delayed_state_goes_out_after_its_hold_and_the_rest_at_the_end() {
        let mut inner = echo(|_| PlanStatus::Optimal);
        let t0 = Instant::now();
        let mut link = FaultLink::new(&mut inner, StateFault::Delay { ms: 20.0 });
        let mut plan = Plan::default();
        link.send_state(&state(0)).unwrap();
        assert!(!link.try_receive(&mut plan).unwrap(), "held back");
        while !link.try_receive(&mut plan).unwrap() {
            link.wait(Duration::from_millis(100)).unwrap();
        }
        assert_eq!(plan.state_seq, 0);
        link.send_state(&state(1)).unwrap();
        let mut log = empty_log();
        link.finish(&mut log);
        assert_eq!(link.record.delivered, [0, 1]);
        assert!(link.record.unanswered().is_empty());
        assert!(inner.sent[0].1 - t0 >= Duration::from_millis(20));
    }

    #[test]
    fn the_longest_run_of_fallbacks() {
        let mut inner = echo(|s| {
            if (3..6).contains(&s) || s == 8 {
                PlanStatus::Fallback
            } else {
                PlanStatus::Feasible
            }
        });
        let mut link = FaultLink::new(&mut inner, StateFault::None);
        let mut plan = Plan::default();
        for seq in 0..10 {
            link.send_state(&state(seq)).unwrap();
            while link.try_receive(&mut plan).unwrap() {}
        }
        assert_eq!(link.record.longest_fallback_run(), 3);
    }
}
