//! The cases of the sweep and the scenario of each run, written as scenario TOML text
//! (`crate::scenario` parses it as it parses a file).

use std::path::Path;

use toml::{Table, Value};

use crate::scenario::{Push, VelocityStep};

use super::capture::PUSH_DURATION_S;

/// When the push from standstill starts (s).
pub const STANDSTILL_PUSH_S: f64 = 1.0;

/// A pushed run lasts this long after the end of the push (s).
pub const AFTER_PUSH_S: f64 = 3.0;

/// The recovery window of a pushed run starts this long after the end of the push (s).
pub const RECOVERY_SETTLE_S: f64 = 1.0;

/// Length of the recovery window and of the window of a walking run (s).
pub const WINDOW_S: f64 = 2.0;

/// Speed of the walk the walking pushes hit (m/s, forward).
pub const WALKING_PUSH_SPEED_MPS: f64 = 0.2;

/// The walking pushes hit the first gait phase of their kind from this time on (s).
pub const PHASES_AFTER_S: f64 = 2.0;

/// Speed of the walking cases in the 8 directions (m/s).
pub const WALK_SPEED_MPS: f64 = 0.1;

/// Duration of a walking case and of the reference walk (s).
pub const WALK_DURATION_S: f64 = 8.0;

/// One run: what the generated scenario holds.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    /// Name of the run (the scenario's name; unique within its case).
    pub name: String,
    /// Simulated time (s).
    pub duration_s: f64,
    /// The velocity reference.
    pub velocity: Vec<VelocityStep>,
    /// The push, if any.
    pub push: Option<Push>,
}

fn vel(start_s: f64, vel_mps: [f64; 2]) -> VelocityStep {
    VelocityStep { start_s, vel_mps }
}

/// `[cos, sin]` of an angle in degrees from +x towards +y (left).
pub fn unit(angle_deg: f64) -> [f64; 2] {
    let a = angle_deg.to_radians();
    let (s, c) = a.sin_cos();
    // Exact zeros for the axes, so that "forward" has no lateral component at all.
    let clean = |v: f64| if v.abs() < 1e-12 { 0.0 } else { v };
    [clean(c), clean(s)]
}

impl RunSpec {
    /// A push of `force_n` along `angle_deg` at [`STANDSTILL_PUSH_S`] on the robot standing.
    pub fn standstill_push(angle_deg: f64, force_n: f64) -> RunSpec {
        let u = unit(angle_deg);
        RunSpec {
            name: format!("push_{angle_deg:03.0}deg_{force_n:.1}N"),
            duration_s: STANDSTILL_PUSH_S + PUSH_DURATION_S + AFTER_PUSH_S,
            velocity: vec![vel(0.0, [0.0, 0.0])],
            push: Some(Push {
                start_s: STANDSTILL_PUSH_S,
                duration_s: PUSH_DURATION_S,
                force_n: [force_n * u[0], force_n * u[1]],
            }),
        }
    }

    /// The reference walk: [`WALKING_PUSH_SPEED_MPS`] forward, no push.
    pub fn reference_walk() -> RunSpec {
        RunSpec {
            name: "reference_walk".into(),
            duration_s: WALK_DURATION_S,
            velocity: vec![vel(0.0, [WALKING_PUSH_SPEED_MPS, 0.0])],
            push: None,
        }
    }

    /// A push of `force_n` along `angle_deg` at `start_s` on the reference walk.
    pub fn walking_push(angle_deg: f64, start_s: f64, force_n: f64) -> RunSpec {
        let u = unit(angle_deg);
        RunSpec {
            name: format!("walk_push_{angle_deg:03.0}deg_{start_s:.3}s_{force_n:.1}N"),
            duration_s: start_s + PUSH_DURATION_S + AFTER_PUSH_S,
            velocity: vec![vel(0.0, [WALKING_PUSH_SPEED_MPS, 0.0])],
            push: Some(Push {
                start_s,
                duration_s: PUSH_DURATION_S,
                force_n: [force_n * u[0], force_n * u[1]],
            }),
        }
    }

    /// End of the push (s), if any.
    pub fn push_end_s(&self) -> Option<f64> {
        self.push.map(|p| p.start_s + p.duration_s)
    }

    /// The command at the end of the run (m/s) and when it started (s).
    pub fn final_command(&self) -> ([f64; 2], f64) {
        self.velocity
            .last()
            .map_or(([0.0, 0.0], 0.0), |v| (v.vel_mps, v.start_s))
    }

    /// The scenario text: lockstep, the reduced simulator without DCM feedback (the MPC alone),
    /// `robot` and `controller` as given (absolute paths, so the text means the same wherever it
    /// is parsed).
    pub fn toml(&self, robot: &Path, controller: &Path) -> String {
        let mut t = Table::new();
        let s = |v: &str| Value::String(v.to_string());
        let pair = |v: [f64; 2]| Value::Array(vec![Value::Float(v[0]), Value::Float(v[1])]);
        t.insert("name".into(), s(&self.name));
        t.insert("duration_s".into(), Value::Float(self.duration_s));
        t.insert("clock".into(), s("lockstep"));
        t.insert("robot".into(), s(&robot.display().to_string()));
        t.insert("controller".into(), s(&controller.display().to_string()));
        let mut sim = Table::new();
        sim.insert("backend".into(), s("reduced"));
        sim.insert("dcm_gain".into(), Value::Float(0.0));
        t.insert("simulator".into(), Value::Table(sim));
        let velocity = self.velocity.iter().map(|v| {
            let mut e = Table::new();
            e.insert("start_s".into(), Value::Float(v.start_s));
            e.insert("vel_mps".into(), pair(v.vel_mps));
            Value::Table(e)
        });
        t.insert("velocity".into(), Value::Array(velocity.collect()));
        if let Some(p) = self.push {
            let mut e = Table::new();
            e.insert("start_s".into(), Value::Float(p.start_s));
            e.insert("duration_s".into(), Value::Float(p.duration_s));
            e.insert("force_n".into(), pair(p.force_n));
            t.insert("push".into(), Value::Array(vec![Value::Table(e)]));
        }
        toml::to_string(&t).expect("a table of strings, numbers and arrays serialises")
    }
}

/// A push direction while walking, relative to the walk (forward = +x).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PushDirection {
    /// Along the walk.
    Forward,
    /// Against it.
    Backward,
    /// To its left.
    Left,
    /// To its right.
    Right,
}

impl PushDirection {
    /// All four, in the order reported.
    pub const ALL: [PushDirection; 4] = [
        PushDirection::Forward,
        PushDirection::Backward,
        PushDirection::Left,
        PushDirection::Right,
    ];

    /// The angle from +x towards +y (degrees).
    pub fn angle_deg(self) -> f64 {
        match self {
            PushDirection::Forward => 0.0,
            PushDirection::Left => 90.0,
            PushDirection::Backward => 180.0,
            PushDirection::Right => 270.0,
        }
    }

    /// Name as reported.
    pub fn name(self) -> &'static str {
        match self {
            PushDirection::Forward => "forward",
            PushDirection::Backward => "backward",
            PushDirection::Left => "left",
            PushDirection::Right => "right",
        }
    }
}

/// The gait phase a walking push starts in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GaitPhase {
    /// Centred on a double support.
    DoubleSupport,
    /// 0.05 s after a lift-off.
    EarlySingleSupport,
    /// 0.05 s before a touchdown.
    LateSingleSupport,
}

impl GaitPhase {
    /// All three, in the order reported.
    pub const ALL: [GaitPhase; 3] = [
        GaitPhase::DoubleSupport,
        GaitPhase::EarlySingleSupport,
        GaitPhase::LateSingleSupport,
    ];

    /// Name as reported.
    pub fn name(self) -> &'static str {
        match self {
            GaitPhase::DoubleSupport => "double_support",
            GaitPhase::EarlySingleSupport => "early_single_support",
            GaitPhase::LateSingleSupport => "late_single_support",
        }
    }
}

/// A walking case: a velocity profile, judged on its last [`WINDOW_S`].
#[derive(Clone, Debug, PartialEq)]
pub struct WalkCase {
    /// Name (unique).
    pub name: String,
    /// What it is.
    pub description: String,
    /// The run.
    pub spec: RunSpec,
}

fn walk(name: &str, description: String, velocity: Vec<VelocityStep>) -> WalkCase {
    WalkCase {
        name: name.to_string(),
        description,
        spec: RunSpec {
            name: name.to_string(),
            duration_s: WALK_DURATION_S,
            velocity,
            push: None,
        },
    }
}

/// The walking cases; `max_forward_mps` is the robot's `limits.max_velocity()[0]`. `quick`: the
/// sideways walk to the left only.
pub fn walk_cases(max_forward_mps: f64, quick: bool) -> Vec<WalkCase> {
    let dir = |deg: f64| {
        let u = unit(deg);
        walk(
            &format!("walk_{deg:03.0}deg"),
            format!("{WALK_SPEED_MPS} m/s at {deg}° from t = 0"),
            vec![vel(0.0, [WALK_SPEED_MPS * u[0], WALK_SPEED_MPS * u[1]])],
        )
    };
    if quick {
        return vec![dir(90.0)];
    }
    let mut cases: Vec<WalkCase> = (0..8).map(|k| dir(45.0 * k as f64)).collect();
    let v = WALK_SPEED_MPS;
    let diag = unit(45.0);
    cases.extend([
        walk(
            "forward_max",
            format!("{max_forward_mps:.3} m/s forward (limits.max_velocity) from t = 0"),
            vec![vel(0.0, [max_forward_mps, 0.0])],
        ),
        walk(
            "forward_0.2",
            "0.2 m/s forward from t = 0".into(),
            vec![vel(0.0, [0.2, 0.0])],
        ),
        walk(
            "start_stop",
            "0, 0.2 m/s forward at 0.5 s, 0 at 5 s".into(),
            vec![
                vel(0.0, [0.0, 0.0]),
                vel(0.5, [0.2, 0.0]),
                vel(5.0, [0.0, 0.0]),
            ],
        ),
        walk(
            "reverse",
            format!("{v} m/s forward, {v} m/s backward at 4 s"),
            vec![vel(0.0, [v, 0.0]), vel(4.0, [-v, 0.0])],
        ),
        walk(
            "turn",
            format!("{v} m/s forward, {v} m/s to the left at 4 s"),
            vec![vel(0.0, [v, 0.0]), vel(4.0, [0.0, v])],
        ),
        walk(
            "diagonal",
            format!("{v} m/s forward, {v} m/s at 45° (forward left) at 4 s"),
            vec![vel(0.0, [v, 0.0]), vel(4.0, [v * diag[0], v * diag[1]])],
        ),
    ]);
    cases
}

/// The directions of the pushes from standstill (degrees): 8, or forward and left (`quick`).
pub fn standstill_angles(quick: bool) -> Vec<f64> {
    if quick {
        vec![0.0, 90.0]
    } else {
        (0..8).map(|k| 45.0 * k as f64).collect()
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::scenario::{Backend, Clock, Scenario};

    fn shipped(file: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config")
            .join(file)
    }

    #[test]
    fn generated_scenarios_parse_as_written() {
        let (robot, controller) = (shipped("robots/icub.toml"), shipped("controller.toml"));
        let spec = RunSpec::standstill_push(45.0, 100.0);
        let text = spec.toml(&robot, &controller);
        let sc = Scenario::parse(Path::new("/nowhere/scenario.toml"), &text).unwrap();
        assert_eq!(sc.name, spec.name);
        assert_eq!(
            (sc.clock, sc.simulator),
            (Clock::Lockstep, Backend::Reduced)
        );
        assert_eq!(sc.dcm_gain, 0.0);
        assert!((sc.duration_s - 4.1).abs() < 1e-12);
        let f = sc.force_at(1.05);
        assert!((f[0] - 70.710678).abs() < 1e-5 && (f[1] - 70.710678).abs() < 1e-5);
        assert_eq!(sc.force_at(1.1), [0.0, 0.0]);
        assert_eq!(sc.robot_path, robot);
        let w = &walk_cases(0.34, false)[10];
        assert_eq!(w.name, "start_stop");
        let sc = Scenario::parse(Path::new("/x.toml"), &w.spec.toml(&robot, &controller)).unwrap();
        assert_eq!(sc.vel_ref_at(1.0), [0.2, 0.0]);
        assert_eq!(sc.vel_ref_at(6.0), [0.0, 0.0]);
        assert!(sc.pushes.is_empty());
        assert_eq!(w.spec.final_command(), ([0.0, 0.0], 5.0));
    }

    #[test]
    fn the_cases() {
        assert_eq!(standstill_angles(false).len(), 8);
        assert_eq!(standstill_angles(true), [0.0, 90.0]);
        let all = walk_cases(0.34, false);
        assert_eq!(all.len(), 14);
        let mut names: Vec<&str> = all.iter().map(|c| c.name.as_str()).collect();
        names.dedup();
        assert_eq!(names.len(), 14, "unique names");
        assert_eq!(all[2].spec.final_command(), ([0.0, WALK_SPEED_MPS], 0.0));
        assert_eq!(all[6].spec.final_command(), ([0.0, -WALK_SPEED_MPS], 0.0));
        let quick = walk_cases(0.34, true);
        assert_eq!(quick[0].name, "walk_090deg");
        let p = RunSpec::walking_push(270.0, 2.35, 40.0);
        assert_eq!(p.push.unwrap().force_n, [0.0, -40.0]);
        assert!((p.push_end_s().unwrap() - 2.45).abs() < 1e-12);
        assert!((p.duration_s - 5.45).abs() < 1e-12);
    }
}
