//! The lockstep loop: robot state out, plan in, plan executed for one control period at 1 kHz.
//!
//! This module owns the closed loop and what it records. Every control period
//! (`controller.horizon.period_s`, a multiple of the 1 ms simulation step):
//! 1. the state is sampled ([`RobotState`]: seq, t, CoM, measured CoP, feet, the scenario's velocity
//!    reference at t, CoM height);
//! 2. the [`PlanSource`] answers with a [`Plan`], which is checked;
//! 3. the plan is executed for one period at 1 kHz ([`crate::executor`]); the contact event of a
//!    sample instant is applied right after the step that reaches it, so sample 1's contacts take
//!    effect at `t + period`, before the next state is sampled;
//! 4. every 1 ms step is logged ([`LogRow`]: the state at the start of the step and the inputs
//!    applied over it).
//!
//! The run stops at the end of the scenario or at the step where the robot falls. Simulated time
//! advances only when the plan has arrived, so the run is deterministic.

use std::fmt;
use std::path::PathBuf;

use controller::config::ConfigError;
use shared_types::{Foot, Plan, PlanStatus, RobotState, MAX_FOOTSTEPS, MAX_PREVIEW};

use crate::executor::Executor;
use crate::scenario::{Backend, Clock, Scenario};
use crate::simulator::{Simulator, Touchdown, DT_S, STEPS_PER_SECOND};

/// Where plans come from: the in-process controller and the iceoryx2 co-process client both
/// implement it, and so do the hand-made sources of the tests.
pub trait PlanSource {
    /// Fills `plan` with the answer to `state`. `plan` holds the previous answer on entry (it is
    /// the same buffer every tick), so a source can reuse it.
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError>;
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
}

impl fmt::Display for PlanSourceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlanSourceError::NoPlan(m) => write!(f, "the controller gave no plan: {m}"),
            PlanSourceError::Disconnected(m) => write!(f, "the controller is disconnected: {m}"),
            PlanSourceError::Timeout { waited_ms } => {
                write!(f, "no plan after waiting {waited_ms} ms")
            }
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

/// What one tick's plan reported about its solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickRecord {
    /// Time of the state sample (s).
    pub t: f64,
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
}

/// Everything recorded during a run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunLog {
    /// One row per 1 ms step.
    pub rows: Vec<LogRow>,
    /// One record per control tick.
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
}

/// Runs `scenario` in lockstep against `source` and returns the recording.
pub fn run_lockstep(scenario: &Scenario, source: &mut dyn PlanSource) -> Result<RunLog, RunError> {
    if scenario.clock == Clock::Realtime {
        return Err(RunError::Unsupported(format!(
            "{}: clock = \"realtime\" needs the co-process mode, which is not built yet; \
             use clock = \"lockstep\"",
            scenario.path.display()
        )));
    }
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

    let mut sim = Simulator::new(robot, &scenario.initial, scenario.fall_distance_m);
    let exec = Executor::new(robot, scenario.dcm_gain);
    let mut log = RunLog {
        rows: Vec::with_capacity(total_steps as usize),
        ticks: Vec::with_capacity((total_steps / steps_per_tick + 1) as usize),
        touchdowns: Vec::new(),
        initial_feet: scenario.initial.feet,
        foot_half: robot.foot_half(),
        fall_time_s: sim.fall_time(),
        refused_liftoffs: 0,
        control_period_s: period,
        deadline_s,
    };
    let mut plan = Plan::default();
    let mut seq = 0u64;
    while sim.step_count() < total_steps && sim.fall_time().is_none() {
        let t = sim.t();
        let state = sim.robot_state(seq, scenario.vel_ref_at(t));
        source
            .plan(&state, &mut plan)
            .map_err(|error| RunError::Source {
                tick: seq,
                t,
                error,
            })?;
        check_plan(&plan, &state).map_err(|reason| RunError::InvalidPlan {
            tick: seq,
            t,
            reason,
        })?;
        log.ticks.push(TickRecord {
            t,
            plan_seq: plan.seq,
            status: plan.status,
            solve_time_us: plan.solve_time_us,
            nodes: plan.nodes,
            qp_solves: plan.qp_solves,
            gap: plan.gap,
        });
        for foot in [Foot::Left, Foot::Right] {
            sim.set_swing_target(foot, Executor::swing_target(&plan, foot));
        }
        for _ in 0..steps_per_tick {
            if sim.step_count() >= total_steps {
                break;
            }
            let t = sim.t();
            let (com_pos, com_vel) = (sim.com_pos(), sim.com_vel());
            let cop_cmd = exec.command(&plan, t, com_pos, com_vel, sim.support_centre());
            let force = scenario.force_at(t);
            let (lf, rf) = (sim.foot(Foot::Left), sim.foot(Foot::Right));
            let cop = sim.step(cop_cmd, force);
            log.rows.push(LogRow {
                t,
                com_pos,
                com_vel,
                cop,
                cop_cmd,
                feet: [lf.pos, rf.pos],
                contact: [lf.in_contact != 0, rf.in_contact != 0],
                force,
                vel_ref: state.vel_ref,
                plan_seq: plan.seq,
                plan_status: plan.status,
            });
            if let Some(contacts) = Executor::contact_event(&plan, sim.t()) {
                sim.set_contacts(contacts);
            }
            if sim.fall_time().is_some() {
                break;
            }
        }
        seq += 1;
    }
    log.fall_time_s = sim.fall_time();
    log.touchdowns = sim.touchdowns().to_vec();
    log.refused_liftoffs = sim.refused_liftoffs();
    Ok(log)
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Structural checks on a received plan (it must be executable from `state` on).
fn check_plan(plan: &Plan, state: &RobotState) -> Result<(), String> {
    let len = plan.len as usize;
    if !(2..=MAX_PREVIEW + 1).contains(&len) {
        return Err(format!(
            "len = {len}, must be between 2 and {}",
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
                    0 => p.len = 1,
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
}
