//! The closed loops: robot state out, plan in, plan executed at 1 kHz.
//!
//! This module owns the two clock modes (DESIGN.md §2) and what they record. Both share the
//! simulator, the executor and the logging of one 1 ms step ([`LogRow`]: the state at the start of
//! the step and the inputs applied over it).
//!
//! **Lockstep** ([`run_lockstep`]). Every control period (`controller.horizon.period_s`, a
//! multiple of the 1 ms simulation step):
//! 1. the state is sampled ([`RobotState`]: seq, t, CoM, measured CoP, feet, the scenario's velocity
//!    reference at t, CoM height);
//! 2. the [`PlanSource`] answers with a [`Plan`], which is checked;
//! 3. the plan is executed for one period at 1 kHz ([`crate::executor`]); the contact event of a
//!    sample instant is applied right after the step that reaches it, so sample 1's contacts take
//!    effect at `t + period`, before the next state is sampled.
//!
//! Simulated time advances only when the plan has arrived, so the run is deterministic.
//!
//! **Realtime** ([`run_realtime`]). Simulated time follows the wall clock: step `i` starts at the
//! absolute deadline `start + i ms` (the loop sleeps until then, waking early only to take plans
//! as they arrive, and records how late each step started; a late step is not skipped, the next
//! ones run back to back until the loop has caught up). Every control period the state is
//! published through a [`RealtimeLink`]; the loop never waits for a plan: every step it takes the
//! newest plan received and executes it time-indexed from its `t_start`. With no new plan it
//! keeps executing the last one, and past its end the executor holds a safe stand (CoP at the
//! support centre, no contact changes); before the first plan arrives the robot stands the same
//! way.
//!
//! A run stops at the end of the scenario, at the step where the robot falls, or when the stop
//! flag is raised (SIGINT/SIGTERM in the binary): an interrupted run returns what it simulated,
//! flagged [`RunLog::interrupted`].

use std::fmt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use controller::config::ConfigError;
use shared_types::{Foot, Plan, PlanStatus, RobotState, Telemetry, MAX_FOOTSTEPS, MAX_PREVIEW};

use crate::executor::Executor;
use crate::scenario::{Backend, Clock, Scenario};
use crate::simulator::{Simulator, Touchdown, DT_S, STEPS_PER_SECOND};

/// Where plans come from in lockstep: the in-process controller and the iceoryx2 co-process
/// client both implement it, and so do the hand-made sources of the tests.
pub trait PlanSource {
    /// Fills `plan` with the answer to `state`. `plan` holds the previous answer on entry (it is
    /// the same buffer every tick), so a source can reuse it.
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError>;

    /// Wall-clock time from sending the last state to receiving its plan, for sources that talk
    /// to another process (`None`: not measured).
    fn round_trip(&self) -> Option<Duration> {
        None
    }

    /// Called once at the end of a run (also an interrupted one) to add what the source knows
    /// (the controller's telemetry) to the log.
    fn finish(&mut self, _log: &mut RunLog) {}
}

/// The robot's side of a realtime link to a controller: publish states, take plans, never wait
/// for them. The iceoryx2 co-process client implements it.
pub trait RealtimeLink {
    /// Publishes `state` and wakes the controller. Must not block.
    fn send_state(&mut self, state: &RobotState) -> Result<(), PlanSourceError>;

    /// Moves the oldest plan received and not yet taken into `plan`; `false` when there is none.
    /// Must not block.
    fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError>;

    /// Sleeps for at most `timeout`, returning early when a plan may have arrived.
    fn wait(&mut self, timeout: Duration) -> Result<(), PlanSourceError>;

    /// Called once at the end of a run (also an interrupted one) to add what the link knows (the
    /// controller's telemetry) to the log.
    fn finish(&mut self, _log: &mut RunLog) {}
}

/// Why a [`PlanSource`] gave no plan.
#[derive(Clone, Debug, PartialEq)]
pub enum PlanSourceError {
    /// The controller produced no plan at all for this state, not even a fallback.
    NoPlan(String),
    /// The link to the controller (co-process) is broken.
    Disconnected(String),
    /// No answer within the time allowed (ms).
    Timeout {
        /// How long the bridge waited (ms).
        waited_ms: f64,
    },
    /// The run was asked to stop (SIGINT/SIGTERM) while waiting: not a failure.
    Interrupted,
}

impl fmt::Display for PlanSourceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlanSourceError::NoPlan(m) => write!(f, "the controller gave no plan: {m}"),
            PlanSourceError::Disconnected(m) => write!(f, "the controller is disconnected: {m}"),
            PlanSourceError::Timeout { waited_ms } => {
                write!(
                    f,
                    "no plan after waiting {waited_ms} ms (--plan-timeout-ms)"
                )
            }
            PlanSourceError::Interrupted => write!(f, "interrupted"),
        }
    }
}

impl std::error::Error for PlanSourceError {}

/// Why a scenario run failed.
#[derive(Debug)]
pub enum RunError {
    /// A configuration value cannot be used.
    Config(ConfigError),
    /// The scenario asks for something this build cannot do.
    Unsupported(String),
    /// The plan source failed at a tick.
    Source {
        /// Tick (= state sequence number).
        tick: u64,
        /// Simulated time (s).
        t: f64,
        /// What went wrong.
        error: PlanSourceError,
    },
    /// The plan received at a tick is malformed.
    InvalidPlan {
        /// Tick (= state sequence number).
        tick: u64,
        /// Simulated time (s).
        t: f64,
        /// What is wrong with it.
        reason: String,
    },
    /// Writing an output file failed.
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The error.
        error: std::io::Error,
    },
    /// Drawing a plot failed.
    Plot {
        /// The image file.
        path: PathBuf,
        /// The error.
        message: String,
    },
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::Config(e) => write!(f, "{e}"),
            RunError::Unsupported(m) => write!(f, "{m}"),
            RunError::Source { tick, t, error } => write!(f, "tick {tick} (t = {t:.3} s): {error}"),
            RunError::InvalidPlan { tick, t, reason } => {
                write!(f, "tick {tick} (t = {t:.3} s): invalid plan: {reason}")
            }
            RunError::Io { path, error } => write!(f, "{}: {error}", path.display()),
            RunError::Plot { path, message } => {
                write!(f, "{}: cannot draw the plot: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for RunError {}

impl From<ConfigError> for RunError {
    fn from(e: ConfigError) -> Self {
        RunError::Config(e)
    }
}

/// One simulation step: the state at time `t` and the inputs applied over `[t, t + 1 ms)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogRow {
    /// Time (s).
    pub t: f64,
    /// CoM position (m).
    pub com_pos: [f64; 2],
    /// CoM velocity (m/s).
    pub com_vel: [f64; 2],
    /// Applied CoP (the command projected onto the support) (m).
    pub cop: [f64; 2],
    /// Commanded CoP (m).
    pub cop_cmd: [f64; 2],
    /// Sole centres, indexed by [`Foot`] (m).
    pub feet: [[f64; 2]; 2],
    /// Contact flags, indexed by [`Foot`].
    pub contact: [bool; 2],
    /// External force on the CoM (N).
    pub force: [f64; 2],
    /// CoM velocity reference (m/s).
    pub vel_ref: [f64; 2],
    /// Sequence number of the plan being executed.
    pub plan_seq: u64,
    /// Status of the plan being executed.
    pub plan_status: PlanStatus,
}

/// One plan received, and what it reported about its solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickRecord {
    /// Time of the state sample the plan answers (s).
    pub t: f64,
    /// Sequence number of that state sample.
    pub state_seq: u64,
    /// Plan sequence number.
    pub plan_seq: u64,
    /// How the plan was obtained.
    pub status: PlanStatus,
    /// Solver time (µs).
    pub solve_time_us: u64,
    /// Branch-and-bound nodes.
    pub nodes: u32,
    /// QP relaxations solved.
    pub qp_solves: u32,
    /// Certified relative gap.
    pub gap: f64,
    /// Simulated time at which the plan was received (s) (= `t` in lockstep).
    pub received_t: f64,
    /// Wall-clock time from publishing the state to receiving the plan (µs), when measured
    /// (co-process modes).
    pub round_trip_us: Option<f64>,
}

/// What the controller reported about itself over its telemetry (co-process modes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerReport {
    /// The last telemetry sample received.
    pub last: Telemetry,
    /// Telemetry samples received.
    pub samples: u64,
    /// Heap allocations per steady-state tick (largest, mean), from the telemetry; `None` when no
    /// steady-state tick was reported.
    pub allocations: Option<(u64, f64)>,
}

/// What only a realtime run records.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct RealtimeLog {
    /// How late each 1 ms step started after its deadline (µs), one entry per step.
    pub step_late_us: Vec<f64>,
    /// States published.
    pub states_published: u64,
}

/// Everything recorded during a run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunLog {
    /// One row per 1 ms step.
    pub rows: Vec<LogRow>,
    /// One record per plan received (in lockstep, one per control tick).
    pub ticks: Vec<TickRecord>,
    /// Every touchdown, in order.
    pub touchdowns: Vec<Touchdown>,
    /// Sole centres at the start, indexed by [`Foot`] (m).
    pub initial_feet: [[f64; 2]; 2],
    /// Half-size of the sole along x and y (m).
    pub foot_half: [f64; 2],
    /// Time of the fall, if the robot fell (s).
    pub fall_time_s: Option<f64>,
    /// Lift-offs refused by the simulator (the other foot was not in contact).
    pub refused_liftoffs: u32,
    /// Control period (s).
    pub control_period_s: f64,
    /// Solve budget a tick is measured against: `solver.deadline_ms` if set, else the period (s).
    pub deadline_s: f64,
    /// How simulated time advanced.
    pub clock: Clock,
    /// The run was stopped by the stop flag (SIGINT/SIGTERM) before the end of the scenario.
    pub interrupted: bool,
    /// Steps executed with no planned state (before the first plan, or past the end of the plan
    /// being executed): the executor held a safe stand.
    pub stand_steps: u64,
    /// The controller's telemetry (co-process modes).
    pub controller: Option<ControllerReport>,
    /// Realtime timing (realtime clock only).
    pub realtime: Option<RealtimeLog>,
}

/// A stop flag that is never raised.
static NEVER: AtomicBool = AtomicBool::new(false);

/// Runs `scenario` in lockstep against `source` and returns the recording.
pub fn run_lockstep(scenario: &Scenario, source: &mut dyn PlanSource) -> Result<RunLog, RunError> {
    run_lockstep_until(scenario, source, &NEVER)
}

/// The simulator, executor and log shared by both loops, and the one 1 ms step.
struct Closed<'a> {
    scenario: &'a Scenario,
    sim: Simulator,
    exec: Executor,
    log: RunLog,
    steps_per_tick: u64,
    total_steps: u64,
}

impl<'a> Closed<'a> {
    fn new(scenario: &'a Scenario, clock: Clock) -> Result<Self, RunError> {
        if scenario.simulator != Backend::Reduced {
            return Err(RunError::Unsupported(format!(
                "simulator \"{}\" is not built in; use simulator = \"reduced\"",
                scenario.simulator.name()
            )));
        }
        let period = scenario.controller.horizon.period_s;
        let steps_f = period * STEPS_PER_SECOND as f64;
        if (steps_f - steps_f.round()).abs() > 1e-6 || steps_f.round() < 1.0 {
            return Err(RunError::Config(ConfigError {
                file: scenario.controller_path.clone(),
                field: "horizon.period_s".into(),
                message: format!(
                    "the control period must be a multiple of the 1 ms simulation step, got {period}"
                ),
            }));
        }
        let steps_per_tick = steps_f.round() as u64;
        let total_steps = (scenario.duration_s * STEPS_PER_SECOND as f64).round() as u64;
        let robot = &scenario.robot;
        let deadline_ms = scenario.controller.solver.deadline_ms;
        let deadline_s = if deadline_ms > 0.0 {
            deadline_ms / 1000.0
        } else {
            period
        };
        let sim = Simulator::new(robot, &scenario.initial, scenario.fall_distance_m);
        let log = RunLog {
            rows: Vec::with_capacity(total_steps as usize),
            ticks: Vec::with_capacity((total_steps / steps_per_tick + 1) as usize),
            touchdowns: Vec::new(),
            initial_feet: scenario.initial.feet,
            foot_half: robot.foot_half(),
            fall_time_s: sim.fall_time(),
            refused_liftoffs: 0,
            control_period_s: period,
            deadline_s,
            clock,
            interrupted: false,
            stand_steps: 0,
            controller: None,
            realtime: None,
        };
        Ok(Closed {
            scenario,
            sim,
            exec: Executor::new(robot, scenario.dcm_gain),
            log,
            steps_per_tick,
            total_steps,
        })
    }

    fn running(&self) -> bool {
        self.sim.step_count() < self.total_steps && self.sim.fall_time().is_none()
    }

    fn record(&mut self, plan: &Plan, state_t: f64, round_trip: Option<Duration>) {
        self.log.ticks.push(TickRecord {
            t: state_t,
            state_seq: plan.state_seq,
            plan_seq: plan.seq,
            status: plan.status,
            solve_time_us: plan.solve_time_us,
            nodes: plan.nodes,
            qp_solves: plan.qp_solves,
            gap: plan.gap,
            received_t: self.sim.t(),
            round_trip_us: round_trip.map(|d| d.as_secs_f64() * 1e6),
        });
    }

    fn adopt(&mut self, plan: &Plan) {
        for foot in [Foot::Left, Foot::Right] {
            self.sim
                .set_swing_target(foot, Executor::swing_target(plan, foot));
        }
    }

    /// One 1 ms step executing `plan`, logged; applies the plan's contact event at the instant
    /// the step reaches.
    fn step(&mut self, plan: &Plan, vel_ref: [f64; 2]) {
        let sim = &mut self.sim;
        let t = sim.t();
        let (com_pos, com_vel) = (sim.com_pos(), sim.com_vel());
        if Executor::interval(plan, t).is_none() {
            self.log.stand_steps += 1;
        }
        let cop_cmd = self
            .exec
            .command(plan, t, com_pos, com_vel, sim.support_centre());
        let force = self.scenario.force_at(t);
        let (lf, rf) = (sim.foot(Foot::Left), sim.foot(Foot::Right));
        let cop = sim.step(cop_cmd, force);
        self.log.rows.push(LogRow {
            t,
            com_pos,
            com_vel,
            cop,
            cop_cmd,
            feet: [lf.pos, rf.pos],
            contact: [lf.in_contact != 0, rf.in_contact != 0],
            force,
            vel_ref,
            plan_seq: plan.seq,
            plan_status: plan.status,
        });
        if let Some(contacts) = Executor::contact_event(plan, sim.t()) {
            sim.set_contacts(contacts);
        }
    }

    fn into_log(mut self) -> RunLog {
        self.log.fall_time_s = self.sim.fall_time();
        self.log.touchdowns = self.sim.touchdowns().to_vec();
        self.log.refused_liftoffs = self.sim.refused_liftoffs();
        self.log
    }
}

/// Runs `scenario` in lockstep against `source` until its end, a fall, or `stop` is raised
/// (checked before every tick; a source waiting for a plan should watch it too and return
/// [`PlanSourceError::Interrupted`]).
pub fn run_lockstep_until(
    scenario: &Scenario,
    source: &mut dyn PlanSource,
    stop: &AtomicBool,
) -> Result<RunLog, RunError> {
    if scenario.clock == Clock::Realtime {
        return Err(RunError::Unsupported(format!(
            "{}: clock = \"realtime\" needs the co-process mode (the realtime loop); \
             the lockstep loop cannot run it",
            scenario.path.display()
        )));
    }
    let mut cl = Closed::new(scenario, Clock::Lockstep)?;
    let mut plan = Plan::default();
    let mut seq = 0u64;
    while cl.running() {
        if stop.load(Ordering::Relaxed) {
            cl.log.interrupted = true;
            break;
        }
        let t = cl.sim.t();
        let state = cl.sim.robot_state(seq, scenario.vel_ref_at(t));
        match source.plan(&state, &mut plan) {
            Ok(()) => {}
            Err(PlanSourceError::Interrupted) => {
                cl.log.interrupted = true;
                break;
            }
            Err(error) => {
                return Err(RunError::Source {
                    tick: seq,
                    t,
                    error,
                })
            }
        }
        check_plan(&plan, &state).map_err(|reason| RunError::InvalidPlan {
            tick: seq,
            t,
            reason,
        })?;
        cl.record(&plan, t, source.round_trip());
        cl.adopt(&plan);
        for _ in 0..cl.steps_per_tick {
            if cl.sim.step_count() >= cl.total_steps {
                break;
            }
            cl.step(&plan, state.vel_ref);
            if cl.sim.fall_time().is_some() {
                break;
            }
        }
        seq += 1;
    }
    source.finish(&mut cl.log);
    Ok(cl.into_log())
}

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
    };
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
                cl.record(&incoming, state.t, Some(received - *published));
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

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Structural checks on a received plan (it must be executable from `state` on).
fn check_plan(plan: &Plan, state: &RobotState) -> Result<(), String> {
    let len = plan.len as usize;
    // A single sample is the controller's "no valid plan yet" answer: the executor stands.
    if !(1..=MAX_PREVIEW + 1).contains(&len) {
        return Err(format!(
            "len = {len}, must be between 1 and {}",
            MAX_PREVIEW + 1
        ));
    }
    if plan.footstep_count as usize > MAX_FOOTSTEPS {
        return Err(format!(
            "footstep_count = {}, at most {MAX_FOOTSTEPS}",
            plan.footstep_count
        ));
    }
    if !(plan.period.is_finite() && plan.period >= DT_S) {
        return Err(format!("period = {}, must be at least 1 ms", plan.period));
    }
    if !plan.t_start.is_finite() || plan.t_start > state.t + 1e-9 {
        return Err(format!(
            "t_start = {} lies after the state it answers (t = {})",
            plan.t_start, state.t
        ));
    }
    if (plan.com_height - state.com_height).abs() > 1e-6 {
        return Err(format!(
            "com_height = {}, the robot's is {}",
            plan.com_height, state.com_height
        ));
    }
    for (j, s) in plan.samples().iter().enumerate() {
        let ok = finite(&s.com_pos)
            && finite(&s.com_vel)
            && finite(&s.com_acc)
            && finite(&s.jerk)
            && finite(&s.feet[0].pos)
            && finite(&s.feet[1].pos);
        if !ok {
            return Err(format!("sample {j} holds a non-finite value"));
        }
    }
    if let Some(i) = plan.footsteps().iter().position(|f| !finite(&f.pos)) {
        return Err(format!("footstep {i} has a non-finite position"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{scenario, StandSource};

    /// Stands, but lifts the left foot at the first tick's sample 1; records the states it gets.
    struct LiftLeft {
        inner: StandSource,
        states: Vec<RobotState>,
    }

    impl PlanSource for LiftLeft {
        fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
            self.states.push(*state);
            self.inner.plan(state, plan)?;
            if state.seq == 0 {
                plan.samples[1].feet[0].in_contact = 0;
            }
            Ok(())
        }
    }

    #[test]
    fn contact_event_applies_at_end_of_period_before_next_state() {
        let mut sc = scenario(0.3);
        sc.pushes.clear();
        let mut src = LiftLeft {
            inner: StandSource::new(0.1),
            states: Vec::new(),
        };
        let log = run_lockstep(&sc, &mut src).unwrap();
        assert_eq!(log.rows.len(), 300);
        assert!(log.rows[99].contact[0], "lifted before t = 0.1");
        assert!(!log.rows[100].contact[0], "not lifted at t = 0.1");
        assert!((log.rows[100].t - 0.1).abs() < 1e-12);
        assert_eq!(src.states.len(), 3);
        assert_eq!(src.states[1].seq, 1);
        assert!((src.states[1].t - 0.1).abs() < 1e-12);
        assert_eq!(src.states[1].feet[0].in_contact, 0);
        // The next plan (a stand copying the state) puts the foot down at its sample 1.
        assert!(!log.rows[199].contact[0]);
        assert!(log.rows[200].contact[0]);
        assert_eq!(log.touchdowns.len(), 1);
        assert!((log.touchdowns[0].t - 0.2).abs() < 1e-12);
        assert_eq!(log.ticks.len(), 3);
    }

    #[test]
    fn period_must_be_a_multiple_of_the_step() {
        let mut sc = scenario(0.3);
        sc.controller.horizon.period_s = 0.0995;
        match run_lockstep(&sc, &mut StandSource::new(0.0995)) {
            Err(RunError::Config(e)) => assert_eq!(e.field, "horizon.period_s"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn unsupported_modes_are_rejected() {
        let mut sc = scenario(0.3);
        sc.clock = Clock::Realtime;
        let e = run_lockstep(&sc, &mut StandSource::new(0.1)).unwrap_err();
        assert!(e.to_string().contains("co-process"), "{e}");
        let mut sc = scenario(0.3);
        sc.simulator = Backend::Mujoco;
        let e = run_lockstep(&sc, &mut StandSource::new(0.1)).unwrap_err();
        assert!(e.to_string().contains("not built in"), "{e}");
    }

    #[test]
    fn malformed_plans_and_source_errors_stop_the_run() {
        struct Bad(u32);
        impl PlanSource for Bad {
            fn plan(&mut self, s: &RobotState, p: &mut Plan) -> Result<(), PlanSourceError> {
                StandSource::new(0.1).plan(s, p)?;
                match self.0 {
                    0 => p.len = 0,
                    1 => p.t_start = s.t + 0.1,
                    2 => p.samples[3].jerk[1] = f64::NAN,
                    _ => return Err(PlanSourceError::NoPlan("solver crashed".into())),
                }
                Ok(())
            }
        }
        let sc = scenario(0.3);
        for (k, needle) in [(0, "len"), (1, "t_start"), (2, "sample 3"), (3, "crashed")] {
            let e = run_lockstep(&sc, &mut Bad(k)).unwrap_err();
            assert!(e.to_string().contains(needle), "{e}");
        }
    }

    #[test]
    fn a_single_sample_plan_means_stand() {
        // The controller's answer when it has no valid plan yet: one sample, the current state.
        struct Hold;
        impl PlanSource for Hold {
            fn plan(&mut self, s: &RobotState, p: &mut Plan) -> Result<(), PlanSourceError> {
                StandSource::new(0.1).plan(s, p)?;
                p.len = 1;
                Ok(())
            }
        }
        let mut sc = scenario(1.0);
        sc.pushes.clear();
        let log = run_lockstep(&sc, &mut Hold).unwrap();
        assert_eq!(log.fall_time_s, None);
        assert_eq!(log.ticks.len(), 10);
    }

    #[test]
    fn standing_run_stays_still_and_logs_every_step() {
        let mut sc = scenario(2.0);
        sc.pushes.clear();
        let log = run_lockstep(&sc, &mut StandSource::new(0.1)).unwrap();
        assert_eq!(log.rows.len(), 2000);
        assert_eq!(log.ticks.len(), 20);
        assert_eq!(log.fall_time_s, None);
        for (k, r) in log.rows.iter().enumerate() {
            assert_eq!(r.t, k as f64 / 1000.0);
            assert!(r.com_pos[0].abs() < 1e-12 && r.com_pos[1].abs() < 1e-12);
        }
    }

    /// A link answering every state with a stand plan `delay` after it was sent, except the
    /// states in `drop`; counts its calls.
    struct DelayedLink {
        stand: StandSource,
        delay: Duration,
        drop: Vec<u64>,
        pending: std::collections::VecDeque<(Instant, Plan)>,
        sent: u64,
        finished: bool,
    }

    impl DelayedLink {
        fn new(delay_ms: u64) -> Self {
            DelayedLink {
                stand: StandSource::new(0.1),
                delay: Duration::from_millis(delay_ms),
                drop: Vec::new(),
                pending: Default::default(),
                sent: 0,
                finished: false,
            }
        }
    }

    impl RealtimeLink for DelayedLink {
        fn send_state(&mut self, state: &RobotState) -> Result<(), PlanSourceError> {
            self.sent += 1;
            let mut p = Plan::default();
            self.stand.plan(state, &mut p)?;
            p.solve_time_us = 1000;
            if !self.drop.contains(&state.seq) {
                self.pending.push_back((Instant::now() + self.delay, p));
            }
            Ok(())
        }

        fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError> {
            match self.pending.front() {
                Some((at, _)) if *at <= Instant::now() => {
                    *plan = self.pending.pop_front().unwrap().1;
                    Ok(true)
                }
                _ => Ok(false),
            }
        }

        fn wait(&mut self, timeout: Duration) -> Result<(), PlanSourceError> {
            let until = Instant::now() + timeout;
            let until = match self.pending.front() {
                Some((at, _)) => until.min(*at),
                None => until,
            };
            std::thread::sleep(until.saturating_duration_since(Instant::now()));
            Ok(())
        }

        fn finish(&mut self, _log: &mut RunLog) {
            self.finished = true;
        }
    }

    #[test]
    fn realtime_follows_the_wall_clock_and_takes_plans_as_they_come() {
        let mut sc = scenario(0.5);
        sc.pushes.clear();
        let mut link = DelayedLink::new(5);
        link.drop = vec![2];
        let start = Instant::now();
        let log = run_realtime(&sc, &mut link, &AtomicBool::new(false)).unwrap();
        let wall = start.elapsed().as_secs_f64();
        assert!((0.49..0.8).contains(&wall), "0.5 s simulated in {wall} s");
        assert!(link.finished);
        assert_eq!(log.rows.len(), 500);
        assert_eq!(log.clock, Clock::Realtime);
        let rt = log.realtime.as_ref().unwrap();
        assert_eq!(rt.states_published, 5);
        assert_eq!(rt.step_late_us.len(), 500);
        // State 2 was never answered: 4 plans, each received about 5 ms after its state.
        let seqs: Vec<u64> = log.ticks.iter().map(|t| t.state_seq).collect();
        assert_eq!(seqs, [0, 1, 3, 4]);
        for t in &log.ticks {
            let rtt = t.round_trip_us.unwrap();
            assert!((5000.0..50000.0).contains(&rtt), "round trip {rtt} us");
            assert!(t.received_t > t.t && t.received_t < t.t + 0.1, "{t:?}");
        }
        // Before the first plan the robot stands (no planned state), then plans are executed;
        // the plan of state 1 runs on while state 2 gets no answer.
        assert!(
            log.stand_steps >= 5 && log.stand_steps < 60,
            "{}",
            log.stand_steps
        );
        assert_eq!(log.rows[0].plan_status, PlanStatus::Fallback);
        assert_eq!(log.rows[250].plan_seq, 1);
        assert_eq!(log.fall_time_s, None);
        assert!(!log.interrupted);
    }

    #[test]
    fn realtime_stops_on_the_flag_and_keeps_what_was_simulated() {
        let mut sc = scenario(5.0);
        sc.pushes.clear();
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let s2 = stop.clone();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300));
            s2.store(true, Ordering::Relaxed);
        });
        let mut link = DelayedLink::new(1);
        let log = run_realtime(&sc, &mut link, &stop).unwrap();
        t.join().unwrap();
        assert!(log.interrupted);
        assert!(
            (250..450).contains(&log.rows.len()),
            "{} steps simulated in 0.3 s",
            log.rows.len()
        );
        assert!(link.finished);
        // The lockstep loop stops on the same flag before its first tick.
        let log = run_lockstep_until(&sc, &mut StandSource::new(0.1), &stop).unwrap();
        assert!(log.interrupted && log.rows.is_empty());
    }

    #[test]
    fn realtime_rejects_plans_for_states_never_sent() {
        struct Liar;
        impl RealtimeLink for Liar {
            fn send_state(&mut self, _: &RobotState) -> Result<(), PlanSourceError> {
                Ok(())
            }
            fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError> {
                let s = RobotState {
                    seq: 7,
                    ..RobotState::default()
                };
                StandSource::new(0.1).plan(&s, plan)?;
                Ok(true)
            }
            fn wait(&mut self, _: Duration) -> Result<(), PlanSourceError> {
                Ok(())
            }
        }
        let e = run_realtime(&scenario(0.3), &mut Liar, &AtomicBool::new(false)).unwrap_err();
        assert!(e.to_string().contains("never sent"), "{e}");
    }
}
