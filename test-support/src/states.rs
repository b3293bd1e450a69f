//! Robot states the tests start from.

use shared_types::{FootState, RobotState};

/// Both feet planted side by side, 16 cm apart, at x = 0.
pub fn feet_side_by_side() -> [FootState; 2] {
    [
        FootState::planted([0.0, 0.08]),
        FootState::planted([0.0, -0.08]),
    ]
}

/// State number `seq` of a robot standing still on [`feet_side_by_side`] (t = 0.1 s × `seq`),
/// its CoM at 0.53 m and a small forward velocity that changes from state to state.
pub fn standing(seq: u64) -> RobotState {
    RobotState {
        seq,
        t: seq as f64 * 0.1,
        com_pos: [0.0, 0.0],
        com_vel: [0.01 * (seq as f64).sin(), 0.0],
        com_height: 0.53,
        feet: feet_side_by_side(),
        ..RobotState::default()
    }
}

/// Just after a forward push, on [`feet_side_by_side`], the CoM at `com_height`: the optimum
/// takes a step.
pub fn pushed(com_height: f64) -> RobotState {
    RobotState {
        com_height,
        com_vel: [0.25, -0.08],
        feet: feet_side_by_side(),
        ..RobotState::default()
    }
}
