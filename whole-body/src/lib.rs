//! Whole-body control for a position-controlled biped, on the robot's side of the protocol.
//!
//! The MPC (the `controller` process) plans the CoM and the footsteps of a cart-table model; this
//! crate turns that plan into joint position targets for a multibody robot, at the simulation (or
//! robot) rate. It knows nothing of the simulator: a bridge gives it the robot's kinematics
//! through [`KinematicModel`] and its measured state, so a bridge for a real robot can reuse it.
//!
//! Layers, outermost first:
//! - [`ComTracker`]: the stabiliser between the plan and the kinematic CoM task, a DCM feedback
//!   on the measured state: the commanded CoM is the planned one shifted against the error of
//!   the measured divergent component of motion.
//! - [`SwingTrajectory`]: where a swinging foot is at each instant: lift, travel, touch down.
//! - [`Ik`]: differential inverse kinematics by damped least squares over all the degrees of
//!   freedom (floating base included): CoM task, foot pose tasks (stance feet fixed and flat,
//!   the swing foot on its trajectory), torso upright, posture regularisation. It integrates its
//!   own configuration; its joint angles are the servos' targets.

/// The linear algebra crate of the [`KinematicModel`] Jacobians.
pub use nalgebra;

mod ik;
mod swing;
mod tracking;

pub use ik::{Frame, Ik, IkTargets, IkWeights, KinematicModel, Pose};
pub use swing::SwingTrajectory;
pub use tracking::ComTracker;
