//! What a robot file says about the body, measured on the MuJoCo model
//! (`sim-bridge mujoco-measure`; config/robots/booster_t1.toml is written from it).

use std::path::Path;
use std::sync::Arc;

use mujoco_rs::prelude::*;

use super::model::{load, sole_pose, Ids, ModelError, HOME_KEY};

/// The hip and ankle pitch joints of the left leg: the leg's length is between their axes.
pub const LEG_JOINTS: [&str; 2] = ["Left_Hip_Pitch", "Left_Ankle_Pitch"];

/// Measurements of the robot standing in its keyframe posture on the floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measured {
    /// Total mass (kg).
    pub mass_kg: f64,
    /// CoM height above the floor (m).
    pub com_height_m: f64,
    /// CoM minus the feet's midpoint, horizontally (m).
    pub com_offset_m: [f64; 2],
    /// Sole length and width (m).
    pub sole_m: [f64; 2],
    /// Lateral distance between the sole centres (m).
    pub foot_width_m: f64,
    /// Hip-pitch to ankle-pitch axis distance with the leg straight (m).
    pub leg_length_m: f64,
    /// The same distance in the standing posture (m).
    pub stance_leg_m: f64,
}

fn sole_centres(data: &MjData<Arc<MjModel>>, ids: &Ids) -> [[f64; 3]; 2] {
    let p = |i: usize| {
        let g = ids.sole[i];
        sole_pose(data.geom_xpos()[g], data.geom_xmat()[g], ids.sole_half[2]).pos
    };
    [p(0), p(1)]
}

/// The model in its keyframe posture, moved so that the soles rest on the floor (z = 0) with
/// their midpoint at `mid`, its kinematics computed.
pub fn standing_data(
    model: Arc<MjModel>,
    ids: &Ids,
    mid: [f64; 2],
) -> Result<MjData<Arc<MjModel>>, ModelError> {
    let mut data = MjData::new(model);
    data.reset_keyframe(HOME_KEY)
        .map_err(|e| ModelError(format!("keyframe {HOME_KEY}: {e}")))?;
    data.forward();
    let s = sole_centres(&data, ids);
    let shift = [
        (s[0][0] + s[1][0]) / 2.0 - mid[0],
        (s[0][1] + s[1][1]) / 2.0 - mid[1],
        s[0][2].min(s[1][2]),
    ];
    for (k, d) in shift.iter().enumerate() {
        data.qpos_mut()[k] -= d;
    }
    data.forward();
    Ok(data)
}

fn joint_distance(data: &MjData<Arc<MjModel>>) -> Result<f64, ModelError> {
    let id = |n: &str| {
        data.model()
            .name_to_id(MjtObjBase::mjOBJ_JOINT, n)
            .ok_or_else(|| ModelError(format!("no joint named \"{n}\"")))
    };
    let (a, b) = (
        data.xanchor()[id(LEG_JOINTS[0])?],
        data.xanchor()[id(LEG_JOINTS[1])?],
    );
    Ok(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt())
}

/// Measures the scene at `path` (see [`Measured`]).
pub fn measure(path: &Path) -> Result<Measured, ModelError> {
    let (model, ids) = load(path)?;
    let mut data = standing_data(model, &ids, [0.0, 0.0])?;
    let s = sole_centres(&data, &ids);
    let com = data.subtree_com()[ids.torso];
    let stance_leg_m = joint_distance(&data)?;
    let free = 7;
    for v in data.qpos_mut()[free..].iter_mut() {
        *v = 0.0;
    }
    data.forward();
    let leg_length_m = joint_distance(&data)?;
    Ok(Measured {
        mass_kg: ids.mass,
        com_height_m: com[2],
        com_offset_m: [com[0], com[1]],
        sole_m: [2.0 * ids.sole_half[0], 2.0 * ids.sole_half[1]],
        foot_width_m: (s[0][1] - s[1][1]).abs(),
        leg_length_m,
        stance_leg_m,
    })
}
