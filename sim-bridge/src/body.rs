//! The backend seam: what the closed loops ([`crate::runner`]) need from the simulated robot.
//!
//! Two bodies implement [`Body`]: the reduced cart-table [`Simulator`] (the default, whose
//! behaviour this trait leaves bit-identical: every method forwards to it) and, with the
//! `mujoco` feature, the multibody robot of the `mujoco` module driven by a whole-body controller.
//! The loops give a body the plan being executed and, every 1 ms step, the executor's command
//! ([`Command`]); the body reports its state as the controller sees it.

use shared_types::{Foot, FootState, Plan, RobotState};

use crate::executor::{Executor, PlannedState};
use crate::simulator::{Simulator, Touchdown};

/// What the executor asks of the robot over one 1 ms step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// The CoP to apply (the plan's, with the executor's DCM feedback) (m). The reduced model
    /// applies it; the MuJoCo body follows the planned CoM instead.
    pub cop: [f64; 2],
    /// The planned CoM state at the start of the step (`None` past the plan's end: stand).
    pub planned: Option<PlannedState>,
    /// External force on the robot (N).
    pub force: [f64; 2],
}

/// A simulated robot the loops can drive (see the module documentation).
pub trait Body {
    /// Steps simulated so far.
    fn step_count(&self) -> u64;
    /// Current time (s).
    fn t(&self) -> f64;
    /// Horizontal CoM position (m), as estimated.
    fn com_pos(&self) -> [f64; 2];
    /// Horizontal CoM velocity (m/s), as estimated.
    fn com_vel(&self) -> [f64; 2];
    /// Position and contact flag of one foot.
    fn foot(&self, foot: Foot) -> FootState;
    /// Mean of the centres of the feet in contact (m).
    fn support_centre(&self) -> [f64; 2];
    /// The state sample sent to the controller.
    fn robot_state(&self, seq: u64, vel_ref: [f64; 2]) -> RobotState;
    /// Takes a newly received plan (swing targets and timing).
    fn adopt(&mut self, plan: &Plan);
    /// Applies the contact flags the plan wants from now on.
    fn set_contacts(&mut self, contacts: [bool; 2]);
    /// Advances one 1 ms step; returns the CoP measured over it (m).
    fn step(&mut self, cmd: &Command) -> [f64; 2];
    /// Time of the fall, if the robot has fallen (s).
    fn fall_time(&self) -> Option<f64>;
    /// Every touchdown so far, in order.
    fn touchdowns(&self) -> &[Touchdown];
    /// Lift-offs refused because the other foot was not in contact.
    fn refused_liftoffs(&self) -> u32;
}

impl Body for Simulator {
    fn step_count(&self) -> u64 {
        Simulator::step_count(self)
    }
    fn t(&self) -> f64 {
        Simulator::t(self)
    }
    fn com_pos(&self) -> [f64; 2] {
        Simulator::com_pos(self)
    }
    fn com_vel(&self) -> [f64; 2] {
        Simulator::com_vel(self)
    }
    fn foot(&self, foot: Foot) -> FootState {
        Simulator::foot(self, foot)
    }
    fn support_centre(&self) -> [f64; 2] {
        Simulator::support_centre(self)
    }
    fn robot_state(&self, seq: u64, vel_ref: [f64; 2]) -> RobotState {
        Simulator::robot_state(self, seq, vel_ref)
    }
    fn adopt(&mut self, plan: &Plan) {
        for foot in [Foot::Left, Foot::Right] {
            self.set_swing_target(foot, Executor::swing_target(plan, foot));
        }
    }
    fn set_contacts(&mut self, contacts: [bool; 2]) {
        Simulator::set_contacts(self, contacts)
    }
    fn step(&mut self, cmd: &Command) -> [f64; 2] {
        Simulator::step(self, cmd.cop, cmd.force)
    }
    fn fall_time(&self) -> Option<f64> {
        Simulator::fall_time(self)
    }
    fn touchdowns(&self) -> &[Touchdown] {
        Simulator::touchdowns(self)
    }
    fn refused_liftoffs(&self) -> u32 {
        Simulator::refused_liftoffs(self)
    }
}
