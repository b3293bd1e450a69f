//! The realtime loop: simulated time follows the wall clock, plans are taken as they arrive; and
//! the thread settings it runs with (timer slack, `SCHED_FIFO`).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use shared_types::{Plan, RobotState};

use super::{check_plan, Closed, PlanSourceError, RealtimeLink, RealtimeLog, RunError, RunLog};
use crate::scenario::{Clock, Scenario};
use crate::simulator::DT_S;

/// Timer slack of the realtime loop's thread (ns): wake-ups land within a few µs of the step
/// deadline (a normal thread's default slack is 50 µs).
const TIMER_SLACK_NS: u64 = 1_000;

/// Sets the calling thread's timer slack, restoring the previous one when dropped.
struct TimerSlack(Option<libc::c_ulong>);

impl TimerSlack {
    fn set(ns: u64) -> TimerSlack {
        // SAFETY: PR_GET/SET_TIMERSLACK only read or change this thread's timer slack.
        unsafe {
            let old = libc::prctl(libc::PR_GET_TIMERSLACK);
            if old < 0 || libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong) != 0 {
                return TimerSlack(None);
            }
            TimerSlack(Some(old as libc::c_ulong))
        }
    }
}

impl Drop for TimerSlack {
    fn drop(&mut self) {
        if let Some(old) = self.0 {
            // SAFETY: as above.
            unsafe {
                libc::prctl(libc::PR_SET_TIMERSLACK, old);
            }
        }
    }
}

/// Puts the calling thread under `SCHED_FIFO` at `priority` (1–99), for the realtime loop (call
/// it after starting the controller child, which would inherit it). Returns why not, when the
/// system does not permit it (needs root or `CAP_SYS_NICE`, or an `RLIMIT_RTPRIO`).
pub fn set_fifo_priority(priority: i32) -> Result<(), String> {
    if !(1..=99).contains(&priority) {
        return Err(format!("priority {priority} is not in 1..=99"));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: a valid sched_param for the calling thread's own handle.
    let r = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if r == 0 {
        Ok(())
    } else {
        Err(format!(
            "SCHED_FIFO priority {priority} not applied: {} (needs root, CAP_SYS_NICE or an \
             RLIMIT_RTPRIO of at least {priority})",
            std::io::Error::from_raw_os_error(r)
        ))
    }
}

/// Watches for silences of the controller (see [`RealtimeLog::plan_gaps_s`]).
#[derive(Default)]
struct PlanGap {
    last_plan: Option<Instant>,
    silent: bool,
}

impl PlanGap {
    /// Called every step: says once when the controller fell silent.
    fn check(&mut self, now: Instant, start: Instant, silence: Duration) {
        let since = self.last_plan.unwrap_or(start);
        // Before the first plan the controller is starting: not a silence.
        if self.silent || self.last_plan.is_none() || now - since <= silence {
            return;
        }
        self.silent = true;
        tracing::warn!(
            "no plan for {:.0} ms (two control periods): the controller is silent; the robot \
             executes its last plan, then stands",
            (now - since).as_secs_f64() * 1e3
        );
    }

    /// A plan arrived at `at`: ends a silence, recording its length.
    fn plan_received(&mut self, at: Instant, gaps: &mut Vec<f64>) {
        if let (true, Some(last)) = (self.silent, self.last_plan) {
            let s = (at - last).as_secs_f64();
            gaps.push(s);
            tracing::info!("plans again after {:.0} ms of silence", s * 1e3);
        }
        self.silent = false;
        self.last_plan = Some(at);
    }

    /// The run ended: a silence still going on is recorded up to `at`.
    fn finish(&mut self, at: Instant, gaps: &mut Vec<f64>) {
        if let (true, Some(last)) = (self.silent, self.last_plan) {
            gaps.push((at - last).as_secs_f64());
        }
    }
}

/// Runs `scenario` in realtime (see the module documentation) against `link` until its end, a
/// fall, or `stop` is raised (checked every step).
pub fn run_realtime(
    scenario: &Scenario,
    link: &mut dyn RealtimeLink,
    stop: &AtomicBool,
) -> Result<RunLog, RunError> {
    let mut cl = Closed::new(scenario, Clock::Realtime)?;
    let ticks = (cl.total_steps / cl.steps_per_tick + 1) as usize;
    let mut rt = RealtimeLog {
        step_late_us: Vec::with_capacity(cl.total_steps as usize),
        states_published: 0,
        plan_gaps_s: Vec::new(),
    };
    // The controller is silent when no plan came for two control periods (a crash, a stall):
    // the robot goes on with the plan it has, then stands, until plans come again.
    let silence = Duration::from_secs_f64(2.0 * cl.steps_per_tick as f64 * DT_S);
    let mut gap = PlanGap::default();
    // The states sent, with the instant each was published (indexed by seq).
    let mut sent: Vec<(RobotState, Instant)> = Vec::with_capacity(ticks);
    let mut plan = Plan::default(); // len 0: a safe stand until the first plan arrives
    let mut have_plan = false;
    let mut incoming = Plan::default();
    let mut vel_ref = [0.0; 2];
    let step_dt = Duration::from_secs_f64(DT_S);
    let _slack = TimerSlack::set(TIMER_SLACK_NS);
    let start = Instant::now();
    let mut result = Ok(());
    'run: while cl.running() {
        if stop.load(Ordering::Relaxed) {
            cl.log.interrupted = true;
            break;
        }
        let k = cl.sim.step_count();
        let deadline = start + step_dt * k as u32;
        // Take plans as they arrive until this step's deadline.
        let now = loop {
            loop {
                match link.try_receive(&mut incoming) {
                    Ok(false) => break,
                    Ok(true) => {}
                    Err(e) => {
                        result = Err((e, cl.sim.t()));
                        break 'run;
                    }
                }
                let received = Instant::now();
                let received_ns = shared_types::monotonic_ns();
                let Some((state, published)) = sent.get(incoming.state_seq as usize) else {
                    return Err(RunError::InvalidPlan {
                        tick: incoming.state_seq,
                        t: cl.sim.t(),
                        reason: format!(
                            "it answers state {}, which was never sent",
                            incoming.state_seq
                        ),
                    });
                };
                check_plan(&incoming, state).map_err(|reason| RunError::InvalidPlan {
                    tick: incoming.state_seq,
                    t: state.t,
                    reason,
                })?;
                cl.record(
                    &incoming,
                    state.t,
                    Some(received - *published),
                    Some(received_ns),
                );
                gap.plan_received(received, &mut rt.plan_gaps_s);
                if !have_plan || incoming.state_seq > plan.state_seq {
                    plan = incoming;
                    have_plan = true;
                    cl.adopt(&plan);
                }
            }
            let now = Instant::now();
            if now >= deadline {
                break now;
            }
            if let Err(e) = link.wait(deadline - now) {
                result = Err((e, cl.sim.t()));
                break 'run;
            }
        };
        rt.step_late_us.push((now - deadline).as_secs_f64() * 1e6);
        gap.check(now, start, silence);
        if k % cl.steps_per_tick == 0 {
            let seq = sent.len() as u64;
            let t = cl.sim.t();
            vel_ref = scenario.vel_ref_at(t);
            let state = cl.sim.robot_state(seq, vel_ref);
            let published = Instant::now();
            if let Err(e) = link.send_state(&state) {
                result = Err((e, t));
                break;
            }
            sent.push((state, published));
            rt.states_published += 1;
        }
        cl.step(&plan, vel_ref);
    }
    gap.finish(Instant::now(), &mut rt.plan_gaps_s);
    cl.log.realtime = Some(rt);
    link.finish(&mut cl.log);
    match result {
        Ok(()) => Ok(cl.into_log()),
        Err((PlanSourceError::Interrupted, _)) => {
            cl.log.interrupted = true;
            Ok(cl.into_log())
        }
        Err((error, t)) => Err(RunError::Source {
            tick: sent.len().saturating_sub(1) as u64,
            t,
            error,
        }),
    }
}
