//! The MuJoCo model of the robot: loading, the names the bridge relies on, and the kinematics
//! the whole-body controller works on ([`whole_body::KinematicModel`]).

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mujoco_rs::prelude::*;
use whole_body::nalgebra::DMatrix;
use whole_body::{Frame, KinematicModel, Pose};

use crate::simulator::DT_S;

/// The environment variable naming the MJCF scene (written by `setup-mujoco.sh` into its
/// `env.sh`).
pub const MODEL_ENV: &str = "SIM_BRIDGE_MUJOCO_MODEL";

/// The names the bridge looks up in the model (Booster T1's).
pub const TORSO_BODY: &str = "Trunk";
/// Foot bodies, left then right; each has one box geom, its sole.
pub const FOOT_BODIES: [&str; 2] = ["left_foot_link", "right_foot_link"];
/// The ground plane.
pub const FLOOR_GEOM: &str = "floor";
/// The standing keyframe.
pub const HOME_KEY: usize = 0;

/// Why the MuJoCo model cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelError(pub String);

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::error::Error for ModelError {}

/// Where the scene file is: `$SIM_BRIDGE_MUJOCO_MODEL`.
pub fn model_path() -> Result<PathBuf, ModelError> {
    std::env::var_os(MODEL_ENV)
        .map(PathBuf::from)
        .ok_or_else(|| {
            ModelError(format!(
                "{MODEL_ENV} is not set: run sim-bridge/mujoco/setup-mujoco.sh and source the \
             env.sh it writes (docs/mujoco.md)"
            ))
        })
}

/// Ids of what the bridge uses in the model.
#[derive(Clone, Debug)]
pub struct Ids {
    /// The floating base body (its subtree is the whole robot).
    pub torso: usize,
    /// Foot bodies, left then right.
    pub foot_body: [usize; 2],
    /// Sole geoms (boxes), left then right.
    pub sole: [usize; 2],
    /// Half sizes of the soles' boxes (x, y, z) (m).
    pub sole_half: [f64; 3],
    /// The floor geom.
    pub floor: usize,
    /// For each actuator, the qpos address of its joint.
    pub actuator_qpos: Vec<usize>,
    /// For each actuator, the leg it moves (0 left, 1 right: its joint is an ancestor of that
    /// foot), if any.
    pub actuator_leg: Vec<Option<usize>>,
    /// Hinge joints with limits: (qpos address, lower, upper).
    pub limits: Vec<(usize, f64, f64)>,
    /// Total mass (kg).
    pub mass: f64,
    /// The qpos address of the first waist or leg joint (the waist joint and every joint after it).
    pub leg_qpos_start: usize,
}

/// The first joint of the lower body: it and every joint after it are the waist and the legs.
pub const WAIST_JOINT: &str = "Waist";

/// Loads the scene at `path` with the bridge's 1 ms time step.
pub fn load(path: &Path) -> Result<(Arc<MjModel>, Ids), ModelError> {
    let mut model = MjModel::from_xml(path).map_err(|e| {
        ModelError(format!(
            "{}: cannot load the MuJoCo model: {e}",
            path.display()
        ))
    })?;
    model.opt_mut().timestep = DT_S;
    let ids = ids(&model).map_err(|m| ModelError(format!("{}: {m}", path.display())))?;
    stiffen_servos(&mut model, &ids);
    Ok((Arc::new(model), ids))
}

/// Position-servo stiffness of the leg and waist joints (N m/rad) and damping (N m s/rad).
///
/// The model's 75 N m/rad lets the legs sag under the torso's weight until the torso tilts past
/// the fall criterion within a second of standing; the whole-body controller here feeds the
/// servos joint positions only (no torque feedforward), so it needs stiffer ones. The torque
/// limits of the model (`actuatorfrcrange`) still hold.
pub const LEG_KP: f64 = 300.0;
/// See [`LEG_KP`].
pub const LEG_KV: f64 = 10.0;

/// Sets [`LEG_KP`] and [`LEG_KV`] on the servos of every joint below the torso except the arms
/// and head (the joints of the subtree of the waist).
fn stiffen_servos(model: &mut MjModel, ids: &Ids) {
    let first_leg_qpos = ids.leg_qpos_start;
    let targets: Vec<usize> = (0..ids.actuator_qpos.len())
        .filter(|&a| ids.actuator_qpos[a] >= first_leg_qpos)
        .collect();
    for &a in &targets {
        // SAFETY: the gain parameters are plain numbers read by the actuation stage; no size,
        // address or pointer of the model depends on them.
        unsafe { model.actuator_gainprm_mut()[a][0] = LEG_KP };
        let bias = &mut model.actuator_biasprm_mut()[a];
        bias[1] = -LEG_KP;
        bias[2] = -LEG_KV;
    }
}

/// For each actuator of `model`, its servo's `kv / kp` (s): the set-point lead that cancels the
/// servo's damping when the joint moves at a known velocity.
pub fn servo_lead(model: &MjModel) -> Vec<f64> {
    let (gain, bias) = (model.actuator_gainprm(), model.actuator_biasprm());
    (0..gain.len())
        .map(|a| {
            if gain[a][0] > 0.0 {
                -bias[a][2] / gain[a][0]
            } else {
                0.0
            }
        })
        .collect()
}

fn ids(model: &MjModel) -> Result<Ids, String> {
    let body = |name: &str| {
        model
            .name_to_id(MjtObjBase::mjOBJ_BODY, name)
            .ok_or_else(|| format!("no body named \"{name}\""))
    };
    let torso = body(TORSO_BODY)?;
    let foot_body = [body(FOOT_BODIES[0])?, body(FOOT_BODIES[1])?];
    let sole_of = |b: usize| {
        (0..model.ffi().ngeom as usize)
            .find(|&g| {
                model.geom_bodyid()[g] as usize == b
                    && model.geom_type()[g] == MjtGeomBase::mjGEOM_BOX
            })
            .ok_or_else(|| format!("body {b} has no box geom (its sole)"))
    };
    let sole = [sole_of(foot_body[0])?, sole_of(foot_body[1])?];
    let floor = model
        .name_to_id(MjtObjBase::mjOBJ_GEOM, FLOOR_GEOM)
        .ok_or_else(|| format!("no geom named \"{FLOOR_GEOM}\""))?;
    let jqpos = model.jnt_qposadr();
    let actuator_qpos = model
        .actuator_trnid()
        .iter()
        .map(|t| jqpos[t[0] as usize] as usize)
        .collect();
    let parent = model.body_parentid();
    let leg_of = |joint: usize| {
        let body = model.jnt_bodyid()[joint] as usize;
        (0..2).find(|&i| {
            let mut b = foot_body[i];
            while b != 0 && b != body {
                b = parent[b] as usize;
            }
            b == body
        })
    };
    let actuator_leg = model
        .actuator_trnid()
        .iter()
        .map(|t| leg_of(t[0] as usize))
        .collect();
    let limits = (0..model.ffi().njnt as usize)
        .filter(|&j| model.jnt_type()[j] == MjtJoint::mjJNT_HINGE)
        .map(|j| {
            (
                jqpos[j] as usize,
                model.jnt_range()[j][0],
                model.jnt_range()[j][1],
            )
        })
        .filter(|&(_, lo, hi)| hi > lo)
        .collect();
    if model.ffi().nkey as usize <= HOME_KEY {
        return Err("no keyframe (the standing posture)".into());
    }
    let waist = model
        .name_to_id(MjtObjBase::mjOBJ_JOINT, WAIST_JOINT)
        .ok_or_else(|| format!("no joint named \"{WAIST_JOINT}\""))?;
    Ok(Ids {
        leg_qpos_start: jqpos[waist] as usize,
        torso,
        foot_body,
        sole,
        sole_half: model.geom_size()[sole[0]],
        floor,
        actuator_qpos,
        actuator_leg,
        limits,
        mass: model.body_subtreemass()[torso],
    })
}

/// The sole's centre on its bottom face and the geom's rotation, from a geom position and
/// row-major rotation.
pub fn sole_pose(xpos: [f64; 3], xmat: [f64; 9], half_z: f64) -> Pose {
    let z = [xmat[2], xmat[5], xmat[8]];
    Pose {
        pos: [
            xpos[0] - half_z * z[0],
            xpos[1] - half_z * z[1],
            xpos[2] - half_z * z[2],
        ],
        rot: [
            [xmat[0], xmat[1], xmat[2]],
            [xmat[3], xmat[4], xmat[5]],
            [xmat[6], xmat[7], xmat[8]],
        ],
    }
}

/// The kinematics of a configuration, on a data set of its own (not the simulated body's).
pub struct MjKinematics {
    data: MjData<Arc<MjModel>>,
    ids: Ids,
    buf: Vec<f64>,
}

impl MjKinematics {
    /// Kinematics of `model`.
    pub fn new(model: Arc<MjModel>, ids: Ids) -> Self {
        let nv = model.ffi().nv as usize;
        MjKinematics {
            data: MjData::new(model),
            ids,
            buf: vec![0.0; 3 * nv],
        }
    }

    fn frame_point(&self, frame: Frame) -> ([f64; 3], usize) {
        match frame {
            Frame::Torso => (self.data.xpos()[self.ids.torso], self.ids.torso),
            Frame::LeftFoot | Frame::RightFoot => {
                let i = (frame == Frame::RightFoot) as usize;
                (self.pose(frame).pos, self.ids.foot_body[i])
            }
        }
    }
}

fn copy_rows(dst: &mut DMatrix<f64>, row0: usize, src: &[f64], nv: usize) {
    for r in 0..3 {
        for c in 0..nv {
            dst[(row0 + r, c)] = src[r * nv + c];
        }
    }
}

impl KinematicModel for MjKinematics {
    fn nq(&self) -> usize {
        self.data.model().ffi().nq as usize
    }
    fn nv(&self) -> usize {
        self.data.model().ffi().nv as usize
    }
    fn update(&mut self, q: &[f64]) {
        self.data.qpos_mut().copy_from_slice(q);
        self.data.kinematics();
        self.data.com_pos();
    }
    fn com(&self) -> [f64; 3] {
        self.data.subtree_com()[self.ids.torso]
    }
    fn com_jacobian(&mut self, jac: &mut DMatrix<f64>) {
        let nv = self.nv();
        self.data
            .jac_subtree_com_into(self.ids.torso, &mut self.buf);
        copy_rows(jac, 0, &self.buf, nv);
    }
    fn pose(&self, frame: Frame) -> Pose {
        match frame {
            Frame::Torso => {
                let m = self.data.xmat()[self.ids.torso];
                sole_pose(self.data.xpos()[self.ids.torso], m, 0.0)
            }
            Frame::LeftFoot | Frame::RightFoot => {
                let g = self.ids.sole[(frame == Frame::RightFoot) as usize];
                sole_pose(
                    self.data.geom_xpos()[g],
                    self.data.geom_xmat()[g],
                    self.ids.sole_half[2],
                )
            }
        }
    }
    fn frame_jacobian(&mut self, frame: Frame, jac: &mut DMatrix<f64>) {
        let nv = self.nv();
        let (point, body) = self.frame_point(frame);
        let (jp, jr) = self.data.jac(true, true, &point, body);
        copy_rows(jac, 0, &jp, nv);
        copy_rows(jac, 3, &jr, nv);
    }
    fn integrate(&self, q: &mut [f64], dq: &[f64]) {
        self.data.model().integrate_pos(q, dq, 1.0);
        for &(a, lo, hi) in &self.ids.limits {
            q[a] = q[a].clamp(lo, hi);
        }
    }
    fn difference(&self, from: &[f64], to: &[f64], out: &mut [f64]) {
        self.data.model().differentiate_pos_into(1.0, from, to, out);
    }
    fn first_joint_dof(&self) -> usize {
        6
    }
}
