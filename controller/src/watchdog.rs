//! The last valid plan and the deadline watchdog: what keeps the robot supplied with a plan when a
//! tick fails or the control thread stalls.
//!
//! This module owns
//! - [`LastValidPlan`]: the shared buffer holding the last plan a solve produced, and the one
//!   fallback rule both threads use ([`LastValidPlan::fallback_into`]: that plan re-sampled from
//!   the current time, flagged [`PlanStatus::Fallback`]);
//! - [`AnswerSlot`]: the small shared record of the state the control thread is answering (the
//!   sample, when it was received, whether it was answered), and the claim that makes sure each
//!   state gets exactly one plan, from whichever thread claims it first;
//! - [`Watchdog`]: a thread that publishes the fallback through its own [`PlanSink`] when no plan
//!   answered the current state within the hard deadline.
//!
//! Nothing here allocates after construction (`Mutex`/`Condvar` are futex-based, the buffers are
//! fixed-size), formats, or logs on the hot path; the watchdog thread only publishes plans and
//! bumps counters. It knows nothing of iceoryx2: the sink is built inside the thread by a closure
//! the caller provides (iceoryx2 ports cannot move between threads).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use shared_types::{Plan, PlanSample, PlanStatus, RobotState};

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panicking holder leaves plain data behind: keep using it.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

struct LastValid {
    plan: Plan,
    valid: bool,
}

/// The last plan a solve produced (optimal or feasible), shared between the control thread
/// (which stores it) and the watchdog (which may read it at any time).
pub struct LastValidPlan {
    slot: Mutex<LastValid>,
    period: f64,
    com_height: f64,
}

impl LastValidPlan {
    /// An empty buffer; `period` and `com_height` head the plans made before any valid one.
    pub fn new(period: f64, com_height: f64) -> Self {
        LastValidPlan {
            slot: Mutex::new(LastValid {
                plan: Plan::default(),
                valid: false,
            }),
            period,
            com_height,
        }
    }

    /// Replaces the stored plan (a copy; no allocation).
    pub fn store(&self, plan: &Plan) {
        let mut s = lock(&self.slot);
        s.plan = *plan;
        s.valid = true;
    }

    /// Forgets the stored plan.
    pub fn clear(&self) {
        lock(&self.slot).valid = false;
    }

    /// True once a plan was stored.
    pub fn is_valid(&self) -> bool {
        lock(&self.slot).valid
    }

    /// Fills `out` with the fallback answer to `state`, numbered `seq`, status
    /// [`PlanStatus::Fallback`] (solver figures zero, gap infinite):
    /// - with a stored plan: that plan re-sampled from the last period boundary at or before
    ///   `state.t` (to 1e-9 of a period: never after it, which the robot side would refuse)
    ///   (sample `j` is the stored sample `j + shift`, the last one repeating, held with zero
    ///   jerk or, in a CoP plan, with the CoP under the CoM), keeping only the footsteps still
    ///   ahead; a non-finite `state.t` keeps the stored start;
    /// - without one: a one-sample plan holding the state's CoM, CoP and feet, or an empty plan
    ///   (`len = 0`) if the state itself is not finite.
    pub fn fallback_into(&self, state: &RobotState, seq: u64, out: &mut Plan) {
        {
            let s = lock(&self.slot);
            if s.valid {
                resample(&s.plan, state.t, out);
            } else {
                hold(state, self.period, self.com_height, out);
            }
        }
        out.seq = seq;
        out.session = state.session;
        out.state_seq = state.seq;
        out.live_session = state.session;
        out.timing = shared_types::PlanTiming {
            state_sent_ns: state.sent_ns,
            ..Default::default()
        };
        out.status = PlanStatus::Fallback;
        out.solve_time_us = 0;
        out.gap = f64::INFINITY;
        out.objective = f64::NAN;
        out.nodes = 0;
        out.qp_solves = 0;
        out.clarabel_solves = 0;
        out.terminal_slack = f64::NAN;
    }
}

fn resample(last: &Plan, t: f64, out: &mut Plan) {
    let len = last.len as usize;
    let shift = if t.is_finite() && last.period > 0.0 {
        // Floor, not round: a start after the state would not answer it.
        ((t - last.t_start) / last.period + 1e-9).floor().max(0.0) as usize
    } else {
        0
    };
    *out = *last;
    out.t_start = last.t_start + shift as f64 * last.period;
    for j in 0..len {
        out.samples[j] = last.samples[(j + shift).min(len - 1)];
        if j + shift >= len {
            // Held: no jerk (a jerk plan), or the CoP under the CoM (a CoP plan: no acceleration).
            out.samples[j].jerk = [0.0; 2];
            if out.input == shared_types::PlanInput::Cop {
                out.samples[j].cop = out.samples[j].com_pos;
            }
        }
    }
    let mut k = 0;
    for f in last.footsteps() {
        if f.t > out.t_start {
            out.footsteps[k] = *f;
            k += 1;
        }
    }
    out.footstep_count = k as u32;
}

fn hold(state: &RobotState, period: f64, com_height: f64, out: &mut Plan) {
    out.t_start = if state.t.is_finite() { state.t } else { 0.0 };
    out.period = period;
    out.com_height = com_height;
    out.footstep_count = 0;
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let ok = finite(&state.com_pos)
        && finite(&state.com_vel)
        && finite(&state.cop)
        && finite(&state.feet[0].pos)
        && finite(&state.feet[1].pos);
    if ok {
        out.len = 1;
        out.samples[0] = PlanSample {
            com_pos: state.com_pos,
            com_vel: state.com_vel,
            cop: state.cop,
            feet: state.feet,
            ..PlanSample::default()
        };
    } else {
        out.len = 0;
    }
}

struct Pending {
    state: RobotState,
    received: Instant,
    /// A state was taken and nobody answered it yet.
    open: bool,
    /// Bumped for every state taken: a claim names the one it answers.
    generation: u64,
    stop: bool,
}

/// Which state the control thread is answering, shared with the watchdog; claims decide which
/// thread publishes the one plan for it.
pub struct AnswerSlot {
    pending: Mutex<Pending>,
    wake: Condvar,
    plan_seq: AtomicU64,
}

/// A state taken by the control thread ([`AnswerSlot::open`]), to claim later.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ticket(u64);

impl Default for AnswerSlot {
    fn default() -> Self {
        Self::new()
    }
}

impl AnswerSlot {
    /// No state pending, plan numbers start at 1.
    pub fn new() -> Self {
        AnswerSlot {
            pending: Mutex::new(Pending {
                state: RobotState::default(),
                received: Instant::now(),
                open: false,
                generation: 0,
                stop: false,
            }),
            wake: Condvar::new(),
            plan_seq: AtomicU64::new(0),
        }
    }

    /// The control thread took `state` at `received`: the watchdog starts guarding it. A state
    /// still open (never claimed) is superseded.
    pub fn open(&self, state: &RobotState, received: Instant) -> Ticket {
        let mut p = lock(&self.pending);
        p.state = *state;
        p.received = received;
        p.open = true;
        p.generation += 1;
        let t = Ticket(p.generation);
        drop(p);
        self.wake.notify_all();
        t
    }

    /// Claims the right to answer the state of `ticket`: true exactly once per state, for the
    /// first thread that asks (false if the watchdog answered it already).
    pub fn claim(&self, ticket: Ticket) -> bool {
        let mut p = lock(&self.pending);
        if p.open && p.generation == ticket.0 {
            p.open = false;
            true
        } else {
            false
        }
    }

    /// The number for the next plan published (1, 2, …), shared by both publishers.
    pub fn next_plan_seq(&self) -> u64 {
        self.plan_seq.fetch_add(1, Ordering::Relaxed) + 1
    }

    /// The number of the last plan published (0 before the first).
    pub fn last_plan_seq(&self) -> u64 {
        self.plan_seq.load(Ordering::Relaxed)
    }

    /// Tells the watchdog to end.
    pub fn stop(&self) {
        lock(&self.pending).stop = true;
        self.wake.notify_all();
    }
}

/// Where the watchdog publishes its fallback plans.
pub trait PlanSink {
    /// Why publishing failed.
    type Error;
    /// Publishes one plan, written in place by `fill`, and notifies the peer.
    fn publish(&mut self, fill: &mut dyn FnMut(&mut Plan)) -> Result<(), Self::Error>;
    /// Called when the watchdog wakes up with nothing to guard (e.g. to connect new peers).
    fn idle(&mut self) {}
}

/// Counters of the watchdog thread (read by the control thread for telemetry).
#[derive(Default)]
pub struct WatchdogCounters {
    /// Fallback plans the watchdog published.
    pub fallbacks: AtomicU64,
    /// Fallbacks it claimed but could not publish (sink errors).
    pub publish_errors: AtomicU64,
    /// Set when the thread has finished.
    pub finished: AtomicBool,
}

/// Real-time settings the watchdog thread applies to itself once its sink is built.
pub type ThreadSetup = Box<dyn FnOnce() + Send>;

/// The deadline watchdog thread.
pub struct Watchdog {
    slot: Arc<AnswerSlot>,
    counters: Arc<WatchdogCounters>,
    handle: Option<JoinHandle<()>>,
}

/// Longest sleep of an idle watchdog between checks for `stop`.
const IDLE_WAIT: Duration = Duration::from_millis(200);

impl Watchdog {
    /// Starts the thread. `make_sink` runs on the new thread (so the sink may hold thread-bound
    /// resources); its error is returned here. Then `setup` runs (e.g. priority, affinity) and the
    /// thread guards `slot`: a state open for longer than `hard_deadline` is claimed and answered
    /// with `last_valid`'s fallback.
    pub fn spawn<S, E, F>(
        slot: Arc<AnswerSlot>,
        last_valid: Arc<LastValidPlan>,
        hard_deadline: Duration,
        make_sink: F,
        setup: ThreadSetup,
    ) -> Result<Watchdog, E>
    where
        S: PlanSink,
        E: Send + 'static,
        F: FnOnce() -> Result<S, E> + Send + 'static,
    {
        let counters = Arc::new(WatchdogCounters::default());
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel::<Result<(), E>>(1);
        let thread_slot = Arc::clone(&slot);
        let thread_counters = Arc::clone(&counters);
        let handle = std::thread::Builder::new()
            .name("watchdog".to_string())
            .spawn(move || {
                let mut sink = match make_sink() {
                    Ok(s) => {
                        let _ = ready_tx.send(Ok(()));
                        s
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                setup();
                guard(
                    &thread_slot,
                    &last_valid,
                    hard_deadline,
                    &mut sink,
                    &thread_counters,
                );
                thread_counters.finished.store(true, Ordering::Release);
            })
            .expect("cannot spawn the watchdog thread");
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Watchdog {
                slot,
                counters,
                handle: Some(handle),
            }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => {
                // The thread panicked while building its sink.
                let _ = handle.join();
                panic!("the watchdog thread died during start-up");
            }
        }
    }

    /// The counters the watchdog thread updates (fallback plans published, publish errors, whether it
    /// has finished), shared with the control loop.
    pub fn counters(&self) -> &Arc<WatchdogCounters> {
        &self.counters
    }

    /// Stops the thread and waits for it (its sink is dropped on the thread).
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.slot.stop();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn guard<S: PlanSink>(
    slot: &AnswerSlot,
    last_valid: &LastValidPlan,
    hard_deadline: Duration,
    sink: &mut S,
    counters: &WatchdogCounters,
) {
    let mut p = lock(&slot.pending);
    loop {
        if p.stop {
            return;
        }
        if !p.open {
            let (g, timeout) = slot
                .wake
                .wait_timeout(p, IDLE_WAIT)
                .unwrap_or_else(PoisonError::into_inner);
            p = g;
            if timeout.timed_out() && !p.open && !p.stop {
                drop(p);
                sink.idle();
                p = lock(&slot.pending);
            }
            continue;
        }
        let due = p.received + hard_deadline;
        let now = Instant::now();
        if now < due {
            p = slot
                .wake
                .wait_timeout(p, due - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
            continue;
        }
        // Overdue: claim it and answer with the fallback.
        p.open = false;
        let state = p.state;
        // Numbered before the slot is released, so a newer state's plan gets a higher number.
        let seq = slot.next_plan_seq();
        drop(p);
        let r = sink.publish(&mut |plan: &mut Plan| last_valid.fallback_into(&state, seq, plan));
        match r {
            Ok(()) => counters.fallbacks.fetch_add(1, Ordering::Relaxed),
            Err(_) => counters.publish_errors.fetch_add(1, Ordering::Relaxed),
        };
        p = lock(&slot.pending);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::{FootState, Footstep};
    use std::sync::mpsc;

    fn state(seq: u64, t: f64) -> RobotState {
        RobotState {
            seq,
            t,
            com_pos: [0.01, 0.0],
            feet: [
                FootState::planted([0.0, 0.08]),
                FootState::planted([0.0, -0.08]),
            ],
            ..RobotState::default()
        }
    }

    fn stored_plan() -> Plan {
        let mut p = Plan {
            t_start: 1.0,
            period: 0.1,
            len: 4,
            status: PlanStatus::Optimal,
            footstep_count: 2,
            ..Plan::default()
        };
        for j in 0..4 {
            p.samples[j].com_pos = [j as f64, 0.0];
            p.samples[j].jerk = [1.0, 1.0];
        }
        p.footsteps[0] = Footstep {
            t: 1.1,
            ..Footstep::default()
        };
        p.footsteps[1] = Footstep {
            t: 1.3,
            ..Footstep::default()
        };
        p
    }

    #[test]
    fn fallback_resamples_the_last_valid_plan() {
        let lv = LastValidPlan::new(0.1, 0.53);
        lv.store(&stored_plan());
        let mut out = Plan::default();
        lv.fallback_into(&state(7, 1.21), 3, &mut out);
        assert_eq!(out.status, PlanStatus::Fallback);
        assert_eq!((out.seq, out.state_seq), (3, 7));
        assert!((out.t_start - 1.2).abs() < 1e-12);
        let xs: Vec<f64> = out.samples().iter().map(|s| s.com_pos[0]).collect();
        assert_eq!(xs, [2.0, 3.0, 3.0, 3.0]);
        assert_eq!(out.samples[1].jerk, [1.0, 1.0]);
        assert_eq!(out.samples[2].jerk, [0.0, 0.0]);
        assert_eq!(out.footsteps().len(), 1);
        assert_eq!(out.footsteps()[0].t, 1.3);
        // Found by tests/fuzz_state.rs: a time past the middle of a period was rounded up to
        // the next boundary, a plan starting after the state it answers.
        lv.fallback_into(&state(9, 1.27), 5, &mut out);
        assert!((out.t_start - 1.2).abs() < 1e-12, "{}", out.t_start);
        lv.fallback_into(&state(9, 1.3 - 1e-12), 5, &mut out);
        assert!((out.t_start - 1.3).abs() < 1e-9, "{}", out.t_start);
        // A NaN time keeps the stored start.
        let mut s = state(8, f64::NAN);
        s.com_pos[0] = f64::NAN;
        lv.fallback_into(&s, 4, &mut out);
        assert_eq!(out.t_start, 1.0);
        assert_eq!(out.len, 4);
    }

    #[test]
    fn fallback_without_a_plan_holds_the_state() {
        let lv = LastValidPlan::new(0.1, 0.53);
        let mut out = Plan::default();
        lv.fallback_into(&state(1, 0.5), 1, &mut out);
        assert_eq!((out.len, out.t_start, out.period), (1, 0.5, 0.1));
        assert_eq!(out.samples[0].com_pos, [0.01, 0.0]);
        let mut s = state(2, 0.6);
        s.cop[1] = f64::NAN;
        lv.fallback_into(&s, 2, &mut out);
        assert_eq!(out.len, 0);
    }

    #[test]
    fn each_state_is_claimed_once() {
        let slot = AnswerSlot::new();
        let a = slot.open(&state(1, 0.0), Instant::now());
        assert!(slot.claim(a));
        assert!(!slot.claim(a));
        let b = slot.open(&state(2, 0.1), Instant::now());
        let c = slot.open(&state(3, 0.2), Instant::now());
        assert!(!slot.claim(b), "superseded");
        assert!(slot.claim(c));
        assert_eq!((slot.next_plan_seq(), slot.next_plan_seq()), (1, 2));
        assert_eq!(slot.last_plan_seq(), 2);
    }

    struct ChannelSink(mpsc::Sender<Plan>);

    impl PlanSink for ChannelSink {
        type Error = ();
        fn publish(&mut self, fill: &mut dyn FnMut(&mut Plan)) -> Result<(), ()> {
            let mut p = Plan::default();
            fill(&mut p);
            self.0.send(p).map_err(|_| ())
        }
    }

    #[test]
    fn watchdog_answers_a_stalled_state_once() {
        let slot = Arc::new(AnswerSlot::new());
        let lv = Arc::new(LastValidPlan::new(0.1, 0.53));
        lv.store(&stored_plan());
        let (tx, rx) = mpsc::channel();
        let wd = Watchdog::spawn(
            Arc::clone(&slot),
            Arc::clone(&lv),
            Duration::from_millis(300),
            move || Ok::<_, ()>(ChannelSink(tx)),
            Box::new(|| {}),
        )
        .unwrap();
        // Answered in time: the watchdog stays silent.
        let t = slot.open(&state(1, 1.0), Instant::now());
        assert!(slot.claim(t));
        assert!(rx.recv_timeout(Duration::from_millis(80)).is_err());
        // Stalled: one fallback, and the late claim fails.
        let t = slot.open(&state(2, 1.1), Instant::now());
        let p = rx.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!((p.state_seq, p.status), (2, PlanStatus::Fallback));
        assert!(!slot.claim(t));
        assert!(rx.recv_timeout(Duration::from_millis(80)).is_err());
        assert_eq!(wd.counters().fallbacks.load(Ordering::Relaxed), 1);
        let counters = Arc::clone(wd.counters());
        wd.stop();
        assert!(counters.finished.load(Ordering::Acquire));
    }
}
