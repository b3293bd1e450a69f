//! The MuJoCo backend (`mujoco` feature, docs/mujoco.md): a multibody robot (Booster T1) in a
//! rigid-body simulator, driven by the [`whole_body`] controller, behind the [`Body`] seam.
//!
//! Every 1 ms step:
//! 1. the [`ComTracker`] commands the planned CoM shifted against the error of the measured DCM
//!    (the executor's CoP command and its `[simulator] dcm_gain` are for the reduced model: this
//!    body realises the plan through its CoM, not a CoP it could apply);
//! 2. the differential IK ([`Ik`]) moves its own configuration towards the CoM command at the
//!    robot's CoM height, the stance feet fixed and flat where they landed, the swing foot on its
//!    [`SwingTrajectory`], the torso upright; its joint angles, plus an integral action on each
//!    joint's error on the loaded legs and a lead that cancels the servos' damping at the IK's
//!    joint velocity, are the position servos' set-points;
//! 3. MuJoCo steps (a push is a force on the torso); the state the controller receives is then
//!    estimated from the simulated body: CoM and its velocity (the robot's subtree), the sole
//!    centres and the measured CoP (the contact forces' centre of pressure, low-pass filtered).
//!
//! The plan's contact events set the phases (a foot lifts off and lands at the plan's sample
//! instants) and the state reports those phases: the measured contact (a foot's normal contact
//! force above [`CONTACT_FORCE_N`], [`MujocoBody::measured_contact`]) lags a lift-off by tens of
//! milliseconds, and a controller told that the lifting foot is still loaded plans a double
//! support again. A foot lands where its swing took it, and the IK then holds it there (a stance
//! foot's target follows the sole). The robot has fallen when its CoM
//! has dropped below [`FALL_HEIGHT_RATIO`] of the CoM height, when the torso tilts beyond
//! [`FALL_TILT_RAD`], or when the CoM is farther than the fall distance from the support.

mod model;
#[cfg(test)]
mod tests;

pub mod measure;

pub use model::{load, model_path, Ids, MjKinematics, ModelError, MODEL_ENV};

use std::sync::Arc;

use controller::config::RobotConfig;
use mujoco_rs::prelude::*;
use shared_types::{Foot, FootState, Plan, RobotState};
use whole_body::{ComTracker, Ik, IkTargets, IkWeights, KinematicModel, Pose, SwingTrajectory};

use crate::body::{Body, Command};
use crate::executor::Executor;
use crate::runner::RunError;
use crate::scenario::Scenario;
use crate::simulator::{Polygon, Touchdown, DT_S, STEPS_PER_SECOND};

/// A foot is in contact when its normal contact force exceeds this (N).
pub const CONTACT_FORCE_N: f64 = 10.0;
/// Fallen: CoM below this fraction of the CoM height.
pub const FALL_HEIGHT_RATIO: f64 = 0.7;
/// Fallen: torso tilted beyond this angle from the vertical (rad).
pub const FALL_TILT_RAD: f64 = 0.6;
/// Time constant of the measured CoP's low-pass filter (s).
const COP_FILTER_S: f64 = 0.005;
/// How fast a stance foot's IK target follows the sole (m/s).
const STANCE_FOLLOW_MPS: f64 = 0.3;
/// Swing foot lift (m).
const SWING_HEIGHT_M: f64 = 0.05;
/// Largest difference tolerated between the robot file's sole and the model's (m).
const SOLE_TOLERANCE_M: f64 = 0.005;

/// Task weights of the IK (m and rad errors): the feet are hard constraints in effect, the CoM
/// next, the torso upright and the posture only break ties.
const WEIGHTS: IkWeights = IkWeights {
    com: 100.0,
    foot: 1000.0,
    torso: 10.0,
    posture: 0.01,
    damping: 1e-4,
};

/// Rate of the integral action on each joint's error (1/s): the servo set-point is the IK's
/// angle plus the integrated error, so the joints reach the IK's angles under load (the model's
/// position servos alone sag under the robot's weight, and the sag would feed back through the
/// MPC, which plans from the measured CoM).
const SERVO_INTEGRAL: f64 = 20.0;
/// Largest set-point offset of the integral action (rad).
const SERVO_OFFSET_MAX: f64 = 0.15;

/// The DCM feedback gain of the CoM command (dimensionless, [`ComTracker`]).
const DCM_GAIN: f64 = 1.0;

/// The multibody robot (see the module documentation).
pub struct MujocoBody {
    data: MjData<Arc<MjModel>>,
    kin: MjKinematics,
    ids: Ids,
    ik: Ik,
    tracker: ComTracker,
    com_height: f64,
    fall_distance: f64,
    foot_half: [f64; 2],
    step: u64,
    com: [f64; 3],
    com_vel: [f64; 3],
    cop: [f64; 2],
    feet: [[f64; 3]; 2],
    contact: [bool; 2],
    planned_contact: [bool; 2],
    stance: [Pose; 2],
    swing: [Option<SwingTrajectory>; 2],
    plan: Plan,
    fall_time: Option<f64>,
    refused_liftoffs: u32,
    touchdowns: Vec<Touchdown>,
    servo_offset: Vec<f64>,
    servo_lead: Vec<f64>,
    q_prev: Vec<f64>,
}

fn config_error(scenario: &Scenario, message: String) -> RunError {
    RunError::Unsupported(format!(
        "{}: simulator \"mujoco\": {message}",
        scenario.path.display()
    ))
}

impl MujocoBody {
    /// The robot of `$SIM_BRIDGE_MUJOCO_MODEL` standing in its keyframe posture, moved so that
    /// its feet's midpoint is the scenario's (the scenario's initial CoM state is not used: the
    /// robot starts at rest).
    pub fn new(scenario: &Scenario) -> Result<MujocoBody, RunError> {
        let path = model_path().map_err(|e| config_error(scenario, e.0))?;
        let (model, ids) = load(&path).map_err(|e| config_error(scenario, e.0))?;
        check_robot(&scenario.robot, &ids).map_err(|m| config_error(scenario, m))?;
        let mid = |i: usize| (scenario.initial.feet[0][i] + scenario.initial.feet[1][i]) / 2.0;
        let data = measure::standing_data(model.clone(), &ids, [mid(0), mid(1)])
            .map_err(|e| config_error(scenario, e.0))?;
        let lead = model::servo_lead(&model);
        let mut kin = MjKinematics::new(model, ids.clone());
        let mut data = data;
        let q0 = crouch(&mut kin, data.qpos(), scenario.robot.com_height_m);
        data.qpos_mut().copy_from_slice(&q0);
        for (a, &adr) in ids.actuator_qpos.iter().enumerate() {
            data.ctrl_mut()[a] = q0[adr];
        }
        let ik = Ik::new(&kin, &q0, &q0, WEIGHTS);
        let mut body = MujocoBody {
            data,
            kin,
            ik,
            tracker: ComTracker::new(DCM_GAIN, scenario.robot.omega()),
            com_height: scenario.robot.com_height_m,
            fall_distance: scenario.fall_distance_m,
            foot_half: scenario.robot.foot_half(),
            step: 0,
            com: [0.0; 3],
            com_vel: [0.0; 3],
            cop: [0.0; 2],
            feet: [[0.0; 3]; 2],
            contact: [true; 2],
            planned_contact: [true; 2],
            stance: [Pose::flat([0.0; 3]); 2],
            swing: [None; 2],
            plan: Plan::default(),
            fall_time: None,
            refused_liftoffs: 0,
            touchdowns: Vec::new(),
            servo_offset: vec![0.0; ids.actuator_qpos.len()],
            servo_lead: lead,
            q_prev: q0.clone(),
            ids,
        };
        body.data.step1();
        body.estimate();
        body.cop = [body.com[0], body.com[1]];
        for i in 0..2 {
            body.stance[i] = Pose::flat([body.feet[i][0], body.feet[i][1], 0.0]);
        }
        Ok(body)
    }

    /// The simulation data (for measurements and tests).
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    /// CoM height (m), as estimated.
    pub fn com_z(&self) -> f64 {
        self.com[2]
    }

    /// Whether each foot's normal contact force exceeds [`CONTACT_FORCE_N`] (left, right).
    pub fn measured_contact(&self) -> [bool; 2] {
        self.contact
    }

    /// The joint torques of the last step, one per actuator (N m).
    pub fn actuator_forces(&self) -> &[f64] {
        self.data.actuator_force()
    }

    /// State estimation from the body after `step1` (see the module documentation).
    fn estimate(&mut self) {
        self.data.subtree_vel();
        self.com = self.data.subtree_com()[self.ids.torso];
        self.com_vel = self.data.subtree_linvel()[self.ids.torso];
        for i in 0..2 {
            let g = self.ids.sole[i];
            let p = model::sole_pose(
                self.data.geom_xpos()[g],
                self.data.geom_xmat()[g],
                self.ids.sole_half[2],
            );
            self.feet[i] = p.pos;
        }
    }

    /// Contact forces of the step just taken: per-foot normal force and the CoP.
    fn measure_contacts(&mut self) -> ([f64; 2], Option<[f64; 2]>) {
        let mut fz = [0.0; 2];
        let mut moment = [0.0; 2];
        let mut total = 0.0;
        let ncon = self.data.ffi().ncon as usize;
        for c in 0..ncon {
            let con = &self.data.contact()[c];
            let (g1, g2) = (con.geom[0] as usize, con.geom[1] as usize);
            let other = if g1 == self.ids.floor {
                g2
            } else if g2 == self.ids.floor {
                g1
            } else {
                continue;
            };
            let (frame, pos) = (con.frame, con.pos);
            let f = self.data.contact_force(c);
            // World force = Σ f_k · (row k of the contact frame); its vertical component.
            let z = f[0] * frame[2] + f[1] * frame[5] + f[2] * frame[8];
            if let Some(i) = self.ids.sole.iter().position(|&s| s == other) {
                fz[i] += z;
            }
            total += z;
            moment[0] += z * pos[0];
            moment[1] += z * pos[1];
        }
        let cop = (total > 1e-6).then(|| [moment[0] / total, moment[1] / total]);
        (fz, cop)
    }

    /// The support polygon of the planned stance feet at their measured positions.
    fn support(&self) -> Polygon {
        let mut corners = [[0.0; 2]; 8];
        let mut n = 0;
        let any = self.planned_contact.iter().any(|&c| c);
        for i in (0..2).filter(|&i| self.planned_contact[i] || !any) {
            for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                corners[n] = [
                    self.feet[i][0] + sx * self.foot_half[0],
                    self.feet[i][1] + sy * self.foot_half[1],
                ];
                n += 1;
            }
        }
        Polygon::hull(&corners[..n])
    }

    /// When `foot` lands according to the current plan: its first sample in contact after now
    /// (the plan's end if none).
    fn landing_time(&self, foot: Foot) -> f64 {
        let now = self.t();
        let p = &self.plan;
        let len = p.len as usize;
        (1..len)
            .map(|j| (j, p.t_start + j as f64 * p.period))
            .find(|&(j, t)| {
                t > now + 0.5 * DT_S && p.samples[j].feet[foot as usize].in_contact != 0
            })
            .map(|(_, t)| t)
            .unwrap_or(p.t_start + len.saturating_sub(1) as f64 * p.period)
            .max(now + DT_S)
    }

    fn check_fall(&mut self) {
        if self.fall_time.is_some() {
            return;
        }
        let tilt = self.data.xmat()[self.ids.torso][8].clamp(-1.0, 1.0).acos();
        let low = self.com[2] < FALL_HEIGHT_RATIO * self.com_height;
        let off = self.support().distance([self.com[0], self.com[1]]) > self.fall_distance;
        if low || off || tilt > FALL_TILT_RAD {
            tracing::info!(
                t = self.t(),
                z = self.com[2],
                tilt,
                low,
                off,
                "the MuJoCo robot fell"
            );
            self.fall_time = Some(self.t());
        }
    }

    /// Moves each stance foot's IK target towards where the sole is (at most
    /// [`STANCE_FOLLOW_MPS`]): a foot that landed short of its target, or slid, is held where it
    /// is rather than reached for, which would lift the body off the other foot.
    fn follow_stance_feet(&mut self) {
        let dmax = STANCE_FOLLOW_MPS * DT_S;
        for i in (0..2).filter(|&i| self.planned_contact[i]) {
            for k in 0..2 {
                let d = self.feet[i][k] - self.stance[i].pos[k];
                self.stance[i].pos[k] += d.clamp(-dmax, dmax);
            }
        }
    }

    fn ik_targets(&self, com_cmd: [f64; 2], t_next: f64) -> IkTargets {
        let mut feet = self.stance;
        for (i, sw) in self.swing.iter().enumerate() {
            if let Some(sw) = sw {
                feet[i] = Pose::flat(sw.at(t_next));
            }
        }
        IkTargets {
            com: [com_cmd[0], com_cmd[1], self.com_height],
            feet,
            torso_rot: Pose::flat([0.0; 3]).rot,
        }
    }
}

/// IK iterations that lower the keyframe posture to the CoM height.
const CROUCH_ITERATIONS: usize = 300;

/// The keyframe posture `q` lowered by the IK until the CoM is at `com_height` above its
/// place, the feet flat where they are.
fn crouch(kin: &mut MjKinematics, q: &[f64], com_height: f64) -> Vec<f64> {
    let mut ik = Ik::new(kin, q, q, WEIGHTS);
    kin.update(q);
    let com = kin.com();
    let feet = [
        kin.pose(whole_body::Frame::LeftFoot),
        kin.pose(whole_body::Frame::RightFoot),
    ];
    let flat = |p: Pose| Pose::flat([p.pos[0], p.pos[1], 0.0]);
    let targets = IkTargets {
        com: [com[0], com[1], com_height],
        feet: [flat(feet[0]), flat(feet[1])],
        torso_rot: Pose::flat([0.0; 3]).rot,
    };
    for _ in 0..CROUCH_ITERATIONS {
        ik.step(kin, &targets);
    }
    ik.configuration().to_vec()
}

/// The robot file's sole (where the plan puts the CoP) must fit inside the model's.
fn check_robot(robot: &RobotConfig, ids: &Ids) -> Result<(), String> {
    let (l, w) = (2.0 * ids.sole_half[0], 2.0 * ids.sole_half[1]);
    if robot.foot.length_m > l + SOLE_TOLERANCE_M || robot.foot.width_m > w + SOLE_TOLERANCE_M {
        return Err(format!(
            "the robot file's sole ({} × {} m) is larger than the model's ({l:.3} × {w:.3} m): \
             use a robot file measured on this model (config/robots/booster_t1.toml)",
            robot.foot.length_m, robot.foot.width_m
        ));
    }
    Ok(())
}

impl Body for MujocoBody {
    fn step_count(&self) -> u64 {
        self.step
    }
    fn t(&self) -> f64 {
        self.step as f64 / STEPS_PER_SECOND as f64
    }
    fn com_pos(&self) -> [f64; 2] {
        [self.com[0], self.com[1]]
    }
    fn com_vel(&self) -> [f64; 2] {
        [self.com_vel[0], self.com_vel[1]]
    }
    fn foot(&self, foot: Foot) -> FootState {
        let i = foot as usize;
        FootState {
            pos: [self.feet[i][0], self.feet[i][1]],
            in_contact: self.planned_contact[i] as u8,
        }
    }
    fn support_centre(&self) -> [f64; 2] {
        let stance: Vec<usize> = (0..2).filter(|&i| self.planned_contact[i]).collect();
        if stance.is_empty() {
            return self.com_pos();
        }
        let n = stance.len() as f64;
        let sum = |k: usize| stance.iter().map(|&i| self.feet[i][k]).sum::<f64>() / n;
        [sum(0), sum(1)]
    }
    fn robot_state(&self, seq: u64, vel_ref: [f64; 2]) -> RobotState {
        RobotState {
            session: 0,
            seq,
            sent_ns: 0,
            t: self.t(),
            com_pos: self.com_pos(),
            com_vel: self.com_vel(),
            cop: self.cop,
            com_height: self.com_height,
            feet: [self.foot(Foot::Left), self.foot(Foot::Right)],
            vel_ref,
        }
    }
    fn adopt(&mut self, plan: &Plan) {
        self.plan = *plan;
        for foot in [Foot::Left, Foot::Right] {
            let t_land = self.landing_time(foot);
            if let Some(sw) = &mut self.swing[foot as usize] {
                sw.retarget(Executor::swing_target(plan, foot), t_land);
            }
        }
    }
    fn set_contacts(&mut self, contacts: [bool; 2]) {
        for foot in [Foot::Left, Foot::Right] {
            let i = foot as usize;
            if contacts[i] && !self.planned_contact[i] {
                // Held where the sole landed, not where it was meant to.
                self.stance[i] = Pose::flat([self.feet[i][0], self.feet[i][1], 0.0]);
                self.swing[i] = None;
                self.planned_contact[i] = true;
                self.touchdowns.push(Touchdown {
                    t: self.t(),
                    foot,
                    pos: [self.feet[i][0], self.feet[i][1]],
                });
            }
        }
        for foot in [Foot::Left, Foot::Right] {
            let i = foot as usize;
            if !contacts[i] && self.planned_contact[i] {
                if self.planned_contact[foot.other() as usize] {
                    self.planned_contact[i] = false;
                    let target = Executor::swing_target(&self.plan, foot);
                    self.swing[i] = Some(SwingTrajectory::new(
                        self.stance[i].pos,
                        self.t(),
                        target,
                        self.landing_time(foot),
                        0.0,
                        SWING_HEIGHT_M,
                    ));
                } else {
                    self.refused_liftoffs += 1;
                }
            }
        }
    }
    fn step(&mut self, cmd: &Command) -> [f64; 2] {
        let t = self.t();
        let (plan_pos, plan_vel) = match cmd.planned {
            Some(ps) => (ps.pos, ps.vel),
            None => (self.support_centre(), [0.0; 2]),
        };
        let com_cmd = self
            .tracker
            .command(plan_pos, plan_vel, self.com_pos(), self.com_vel());
        self.follow_stance_feet();
        let targets = self.ik_targets(com_cmd, t + DT_S);
        let q = self.ik.step(&mut self.kin, &targets);
        let ki = SERVO_INTEGRAL * DT_S;
        for (a, &adr) in self.ids.actuator_qpos.iter().enumerate() {
            let offset = &mut self.servo_offset[a];
            let lead = match self.ids.actuator_leg[a] {
                // A swinging leg carries no load: its offset fades instead of winding up, and
                // its set-point leads by the servo's damping at the IK's joint velocity.
                Some(leg) if !self.planned_contact[leg] => {
                    *offset -= ki * *offset;
                    self.servo_lead[a] * (q[adr] - self.q_prev[adr]) / DT_S
                }
                _ => {
                    let err = q[adr] - self.data.qpos()[adr];
                    *offset = (*offset + ki * err).clamp(-SERVO_OFFSET_MAX, SERVO_OFFSET_MAX);
                    0.0
                }
            };
            self.data.ctrl_mut()[a] = q[adr] + *offset + lead;
        }
        self.q_prev.copy_from_slice(q);
        self.data.xfrc_applied_mut()[self.ids.torso] =
            [cmd.force[0], cmd.force[1], 0.0, 0.0, 0.0, 0.0];
        self.data.step2();
        let (fz, cop) = self.measure_contacts();
        let a = DT_S / (COP_FILTER_S + DT_S);
        let raw = cop.unwrap_or(self.com_pos());
        for (k, &r) in raw.iter().enumerate() {
            self.cop[k] += a * (r - self.cop[k]);
        }
        self.contact = [fz[0] > CONTACT_FORCE_N, fz[1] > CONTACT_FORCE_N];
        self.step += 1;
        self.data.step1();
        self.estimate();
        self.check_fall();
        self.cop
    }
    fn fall_time(&self) -> Option<f64> {
        self.fall_time
    }
    fn touchdowns(&self) -> &[Touchdown] {
        &self.touchdowns
    }
    fn refused_liftoffs(&self) -> u32 {
        self.refused_liftoffs
    }
}
