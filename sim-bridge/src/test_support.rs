//! Test helpers of this crate's unit tests: a scenario built in code and a hand-made plan source
//! that stands still. The shipped files and configurations come from the `test-support` crate
//! (which does not depend on this one, so its types are the ones these tests use).

pub use ::test_support::robot;
use ::test_support::{controller, controller_file, robot_file, scenario_file};
use shared_types::{FootState, Plan, PlanSample, PlanStatus, RobotState};

use crate::runner::{PlanSource, PlanSourceError};
use crate::scenario::{Backend, Clock, Push, Scenario, VelocityStep, DEFAULT_DCM_GAIN};
use crate::simulator::{InitialState, DEFAULT_FALL_DISTANCE_M};

/// A standing scenario of `duration_s` with one push of [60, −20] N at 1 s for 0.1 s.
pub fn scenario(duration_s: f64) -> Scenario {
    let robot = robot();
    Scenario {
        path: scenario_file("test.toml"),
        name: "test".into(),
        duration_s,
        clock: Clock::Lockstep,
        robot_path: robot_file(),
        controller_path: controller_file(),
        initial: InitialState::standing(&robot),
        robot,
        controller: controller(),
        simulator: Backend::Reduced,
        velocity: vec![VelocityStep {
            start_s: 0.0,
            vel_mps: [0.0, 0.0],
        }],
        pushes: vec![Push {
            start_s: 1.0,
            duration_s: 0.1,
            force_n: [60.0, -20.0],
        }],
        dcm_gain: DEFAULT_DCM_GAIN,
        fall_distance_m: DEFAULT_FALL_DISTANCE_M,
    }
}

/// Plans to stand with both feet down where they are and the CoM at rest above their midpoint,
/// so the planned CoP is held at the support centre. Sample 0 copies the state.
pub struct StandSource {
    period: f64,
    seq: u64,
    /// Solve time reported by tick k: `solve_us[k % len]` (0 when empty).
    pub solve_us: Vec<u64>,
    /// Status reported by tick k: `status[k % len]` (optimal when empty).
    pub status: Vec<PlanStatus>,
}

impl StandSource {
    /// A stand source with plans of period `period`.
    pub fn new(period: f64) -> Self {
        StandSource {
            period,
            seq: 0,
            solve_us: Vec::new(),
            status: Vec::new(),
        }
    }
}

impl PlanSource for StandSource {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        let [l, r] = [state.feet[0].pos, state.feet[1].pos];
        let c = [(l[0] + r[0]) / 2.0, (l[1] + r[1]) / 2.0];
        let k = self.seq as usize;
        *plan = Plan {
            seq: self.seq,
            state_seq: state.seq,
            t_start: state.t,
            period: self.period,
            com_height: state.com_height,
            len: 11,
            status: if self.status.is_empty() {
                PlanStatus::Optimal
            } else {
                self.status[k % self.status.len()]
            },
            solve_time_us: if self.solve_us.is_empty() {
                0
            } else {
                self.solve_us[k % self.solve_us.len()]
            },
            gap: 0.0,
            objective: 0.0,
            nodes: 1 + self.seq as u32,
            qp_solves: 2,
            ..Plan::default()
        };
        let down = |p: [f64; 2]| FootState {
            pos: p,
            in_contact: 1,
        };
        for (j, s) in plan.samples[..11].iter_mut().enumerate() {
            *s = PlanSample {
                com_pos: c,
                cop: c,
                upper: [l[0].max(r[0]), l[1].max(r[1])],
                lower: [l[0].min(r[0]), l[1].min(r[1])],
                double_support: 1,
                feet: if j == 0 {
                    state.feet
                } else {
                    [down(l), down(r)]
                },
                ..PlanSample::default()
            };
        }
        self.seq += 1;
        Ok(())
    }
}
