//! The closed loops: robot state out, plan in, plan executed at 1 kHz.
//!
//! This module owns the two clock modes (docs/design.md) and what they record. Both share the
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
//!
//! Files: the shared types and the one 1 ms step here, the lockstep loop in `lockstep`, the
//! realtime loop (and its thread settings) in `realtime`.

use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

use controller::config::ConfigError;
use shared_types::{
    Foot, Footstep, Plan, PlanStatus, RobotState, Telemetry, MAX_FOOTSTEPS, MAX_PREVIEW,
};

use crate::body::{Body, Command};
use crate::executor::Executor;
use crate::scenario::{Backend, Clock, Scenario};
use crate::simulator::{Simulator, Touchdown, DT_S, STEPS_PER_SECOND};

mod lockstep;
mod realtime;

pub use lockstep::{run_lockstep, run_lockstep_until};
pub use realtime::{run_realtime, set_fifo_priority};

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

    /// When the last plan was received, on `CLOCK_MONOTONIC` (ns), for sources that talk to
    /// another process: with the plan's [`Plan::timing`] it breaks the round trip down.
    fn received_ns(&self) -> Option<u64> {
        None
    }

    /// The controller's last telemetry sample, for sources that receive it (`--mcap`).
    fn telemetry(&self) -> Option<Telemetry> {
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

    /// The controller's last telemetry sample, for links that receive it (`--mcap`).
    fn telemetry(&self) -> Option<Telemetry> {
        None
    }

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
    /// The plan's CoP at `t` (m), before the DCM feedback: `None` when no planned state covers
    /// `t` (before the first plan, past the end of the plan executed).
    pub cop_plan: Option<[f64; 2]>,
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
    /// [`Plan::terminal_slack`]: positive when the plan's capture point ends outside its last
    /// support (a fall unavoidable within the model).
    pub terminal_slack: f64,
    /// Simulated time at which the plan was received (s) (= `t` in lockstep).
    pub received_t: f64,
    /// Wall-clock time from publishing the state to receiving the plan (µs), when measured
    /// (co-process modes).
    pub round_trip_us: Option<f64>,
    /// The round trip outside the solve, leg by leg (co-process modes, plans from a solve).
    pub legs: Option<Legs>,
}

/// Where the state→plan round trip goes outside the solve (µs), from the instants the state and
/// the plan carry ([`shared_types::PlanTiming`]) and the bridge's receipt; all on one
/// `CLOCK_MONOTONIC`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Legs {
    /// The bridge published the state → the controller took it.
    pub to_controller_us: f64,
    /// The controller took it → its solve started (state check, session, model and solver
    /// update).
    pub before_solve_us: f64,
    /// The solve ended → the plan was written and about to be sent (plan extraction, claim).
    pub after_solve_us: f64,
    /// About to be sent → the bridge had it (send, notify, the bridge's wake-up and copy).
    pub to_bridge_us: f64,
}

impl Legs {
    /// The legs of `plan` received at `received_ns`; `None` when an instant is missing or out
    /// of order (fallback plans have no solve; plans of other processes' clocks).
    pub fn of(plan: &Plan, received_ns: u64) -> Option<Legs> {
        let t = &plan.timing;
        let chain = [
            t.state_sent_ns,
            t.received_ns,
            t.solve_start_ns,
            t.solve_end_ns,
            t.published_ns,
            received_ns,
        ];
        if chain[0] == 0 || chain.windows(2).any(|w| w[1] < w[0]) {
            return None;
        }
        let us = |i: usize| (chain[i + 1] - chain[i]) as f64 * 1e-3;
        Some(Legs {
            to_controller_us: us(0),
            before_solve_us: us(1),
            after_solve_us: us(3),
            to_bridge_us: us(4),
        })
    }

    /// Their sum: the round trip minus the solve (µs).
    pub fn total_us(&self) -> f64 {
        self.to_controller_us + self.before_solve_us + self.after_solve_us + self.to_bridge_us
    }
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
    /// Every silence of the controller longer than two control periods: the wall time from the
    /// last plan received to the next (or to the end of the run) (s).
    pub plan_gaps_s: Vec<f64>,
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
    /// The footsteps of the last plan adopted that land after the end of the run (planned, never
    /// executed), in the plan's order.
    pub planned_footsteps: Vec<Footstep>,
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

/// The body, executor and log shared by both loops, and the one 1 ms step.
struct Closed<'a> {
    scenario: &'a Scenario,
    sim: Box<dyn Body>,
    exec: Executor,
    log: RunLog,
    steps_per_tick: u64,
    total_steps: u64,
}

impl<'a> Closed<'a> {
    fn new(scenario: &'a Scenario, clock: Clock) -> Result<Self, RunError> {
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
        let sim = make_body(scenario)?;
        let log = RunLog {
            rows: Vec::with_capacity(total_steps as usize),
            ticks: Vec::with_capacity((total_steps / steps_per_tick + 1) as usize),
            touchdowns: Vec::new(),
            planned_footsteps: Vec::with_capacity(MAX_FOOTSTEPS),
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

    fn record(
        &mut self,
        plan: &Plan,
        state_t: f64,
        round_trip: Option<Duration>,
        received_ns: Option<u64>,
    ) {
        self.log.ticks.push(TickRecord {
            t: state_t,
            state_seq: plan.state_seq,
            plan_seq: plan.seq,
            status: plan.status,
            solve_time_us: plan.solve_time_us,
            nodes: plan.nodes,
            qp_solves: plan.qp_solves,
            gap: plan.gap,
            terminal_slack: plan.terminal_slack,
            received_t: self.sim.t(),
            round_trip_us: round_trip.map(|d| d.as_secs_f64() * 1e6),
            legs: received_ns.and_then(|ns| Legs::of(plan, ns)),
        });
    }

    fn adopt(&mut self, plan: &Plan) {
        // Within the capacity reserved: no allocation in the loop.
        self.log.planned_footsteps.clear();
        self.log
            .planned_footsteps
            .extend_from_slice(plan.footsteps());
        self.sim.adopt(plan);
    }

    /// One 1 ms step executing `plan`, logged; applies the plan's contact event at the instant
    /// the step reaches. The log's velocity reference is the one the plan tracks (a live command
    /// may have overridden the scenario's `vel_ref`); before the first plan, the scenario's.
    fn step(&mut self, plan: &Plan, vel_ref: [f64; 2]) {
        let vel_ref = if plan.len > 0 { plan.vel_ref } else { vel_ref };
        let sim = &mut self.sim;
        let t = sim.t();
        let (com_pos, com_vel) = (sim.com_pos(), sim.com_vel());
        let planned = self.exec.planned_at(plan, t);
        if planned.is_none() {
            self.log.stand_steps += 1;
        }
        let cop_cmd = self
            .exec
            .command_from(planned, com_pos, com_vel, sim.support_centre());
        let force = self.scenario.force_at(t);
        let (lf, rf) = (sim.foot(Foot::Left), sim.foot(Foot::Right));
        let cop = sim.step(&Command {
            cop: cop_cmd,
            planned,
            force,
        });
        self.log.rows.push(LogRow {
            t,
            com_pos,
            com_vel,
            cop,
            cop_cmd,
            cop_plan: planned.map(|p| p.cop),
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
        let end = self.sim.t();
        self.log.planned_footsteps.retain(|f| f.t > end + 1e-9);
        self.log.refused_liftoffs = self.sim.refused_liftoffs();
        self.log
    }
}

/// The body the scenario's backend names.
fn make_body(scenario: &Scenario) -> Result<Box<dyn Body>, RunError> {
    match scenario.simulator {
        Backend::Reduced => Ok(Box::new(Simulator::new(
            &scenario.robot,
            &scenario.initial,
            scenario.fall_distance_m,
        ))),
        #[cfg(feature = "mujoco")]
        Backend::Mujoco => Ok(Box::new(crate::mujoco::MujocoBody::new(scenario)?)),
        #[cfg(not(feature = "mujoco"))]
        Backend::Mujoco => Err(RunError::Unsupported(format!(
            "simulator \"{}\" is not built in (build sim-bridge with --features mujoco, \
             docs/mujoco.md); use simulator = \"reduced\"",
            scenario.simulator.name()
        ))),
    }
}

/// Largest magnitude of a plan value the bridge executes (m, m/s, m/s², m/s³, s): far beyond
/// any robot, and small enough that integrating over a period of at most [`MAX_PLAN_PERIOD_S`]
/// stays finite.
pub const MAX_PLAN_VALUE: f64 = 1e6;

/// Longest plan period the bridge executes (s).
pub const MAX_PLAN_PERIOD_S: f64 = 10.0;

/// Every value is finite and at most [`MAX_PLAN_VALUE`] in magnitude.
fn usable(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() <= MAX_PLAN_VALUE)
}

/// Structural checks on a received plan (it must be executable from `state` on): 1 to
/// `MAX_PREVIEW + 1` samples, at most `MAX_FOOTSTEPS` footsteps, a period of 1 ms to
/// [`MAX_PLAN_PERIOD_S`], a start no later than the state, the robot's CoM height, and every
/// value of the valid samples and footsteps finite and at most [`MAX_PLAN_VALUE`] in magnitude
/// (the CoP and the support bounds included: a CoP plan is executed from its CoP).
pub fn check_plan(plan: &Plan, state: &RobotState) -> Result<(), String> {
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
    if !(DT_S..=MAX_PLAN_PERIOD_S).contains(&plan.period) {
        return Err(format!(
            "period = {}, must be between 1 ms and {MAX_PLAN_PERIOD_S} s",
            controller::config::num(plan.period)
        ));
    }
    if !plan.t_start.is_finite() || plan.t_start > state.t + 1e-9 {
        return Err(format!(
            "t_start = {} lies after the state it answers (t = {})",
            plan.t_start, state.t
        ));
    }
    // NaN fails the comparison: refused too.
    let height_ok = (plan.com_height - state.com_height).abs() <= 1e-6;
    if !height_ok {
        return Err(format!(
            "com_height = {}, the robot's is {}",
            plan.com_height, state.com_height
        ));
    }
    for (j, s) in plan.samples().iter().enumerate() {
        let ok = [
            s.com_pos, s.com_vel, s.com_acc, s.jerk, s.cop, s.upper, s.lower,
        ]
        .iter()
        .chain([&s.feet[0].pos, &s.feet[1].pos])
        .all(|v| usable(v));
        if !ok {
            return Err(format!(
                "sample {j} holds a value that is not finite or exceeds {MAX_PLAN_VALUE:e}"
            ));
        }
    }
    if let Some(i) = plan
        .footsteps()
        .iter()
        .position(|f| !(usable(&f.pos) && usable(&[f.t])))
    {
        return Err(format!(
            "footstep {i} has a time or position that is not finite or exceeds \
             {MAX_PLAN_VALUE:e}"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
