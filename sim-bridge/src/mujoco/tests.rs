//! Tests of the MuJoCo backend. They need the `mujoco` feature and the setup
//! (`sim-bridge/mujoco/setup-mujoco.sh`, then `source .mujoco/env.sh`): without
//! `$SIM_BRIDGE_MUJOCO_MODEL` they fail, naming the setup, rather than pass without running.

use std::path::{Path, PathBuf};

use controller::config::RobotConfig;

use super::measure::measure;
use super::model_path;
use crate::in_process::InProcess;
use crate::runner::run_lockstep;
use crate::scenario::{Backend, Scenario};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

fn scenario(name: &str, overrides: &[&str]) -> Scenario {
    let path = repo(&format!("config/scenarios/{name}.toml"));
    let ov: Vec<_> = overrides.iter().map(|o| o.parse().unwrap()).collect();
    Scenario::load_with(&path, &ov).unwrap()
}

fn run(sc: &Scenario) -> crate::runner::RunLog {
    let mut source = InProcess::new(&sc.robot, &sc.controller, None).unwrap();
    run_lockstep(sc, &mut source).unwrap()
}

#[test]
fn the_robot_file_is_what_the_model_measures() {
    let m = measure(&model_path().unwrap()).unwrap();
    let robot = RobotConfig::load(&repo("config/robots/booster_t1.toml")).unwrap();
    assert!((robot.mass_kg - m.mass_kg).abs() < 0.01, "{m:?}");
    assert!((robot.foot.length_m - m.sole_m[0]).abs() < 1e-3, "{m:?}");
    assert!((robot.foot.width_m - m.sole_m[1]).abs() < 1e-3, "{m:?}");
    assert!(
        (robot.nominal_foot_width_m - m.foot_width_m).abs() < 1e-3,
        "{m:?}"
    );
    // The walking CoM height is below the keyframe's, which stands on nearly straight legs.
    assert!(robot.com_height_m < m.com_height_m, "{m:?}");
    assert!(m.stance_leg_m < m.leg_length_m, "{m:?}");
}

/// The CI smoke test: 3 s standing on the multibody robot, the MPC in process.
#[test]
fn standing_three_seconds_keeps_the_robot_up() {
    let sc = scenario("mujoco_stand", &[]);
    assert_eq!(sc.simulator, Backend::Mujoco);
    let log = run(&sc);
    assert_eq!(log.fall_time_s, None);
    assert_eq!(log.rows.len(), 3000);
    let last = log.rows.last().unwrap();
    // Standing still over the support (the CoM estimated from the body, not the plan's).
    let mid = [
        (last.feet[0][0] + last.feet[1][0]) / 2.0,
        (last.feet[0][1] + last.feet[1][1]) / 2.0,
    ];
    assert!((last.com_pos[0] - mid[0]).abs() < 0.03, "{last:?}");
    assert!((last.com_pos[1] - mid[1]).abs() < 0.03, "{last:?}");
    assert!(
        last.com_vel[0].abs() < 0.05 && last.com_vel[1].abs() < 0.05,
        "{last:?}"
    );
    // Both feet measured in contact, and the measured CoP under the feet.
    assert_eq!(last.contact, [true, true]);
    assert!(last.cop[0].abs() < 0.12, "{last:?}");
}

/// The backend can fail: a push far beyond what the feet can take topples the robot.
#[test]
fn a_push_far_beyond_the_feet_topples_the_robot() {
    let sc = scenario(
        "mujoco_push_recovery",
        &[
            "scenario.push=[{start_s=1.0,duration_s=0.1,force_n=[300.0,0.0]}]",
            "scenario.duration_s=3",
        ],
    );
    let log = run(&sc);
    let t = log.fall_time_s.expect("a 300 N push must topple the robot");
    assert!(t > 1.0 && t < 3.0, "{t}");
}
