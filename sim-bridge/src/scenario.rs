//! Scenario files (docs/outputs.md): what to run, on which robot, with which references and
//! pushes.
//!
//! This module owns reading and checking a scenario TOML. Unknown keys are rejected and every value
//! is checked; an error ([`ConfigError`]) names the file and the field. Example:
//!
//! ```toml
//! name = "push_recovery"
//! duration_s = 6.0
//! clock = "lockstep"                  # or "realtime" (parsed; needs the co-process mode)
//! robot = "../robots/icub.toml"      # relative to this file's directory
//! controller = "../controller.toml"
//! simulator = "reduced"               # or "mujoco" (the `mujoco` feature); default "reduced"
//! [[velocity]]                        # piecewise-constant CoM velocity reference from start_s on
//! start_s = 0.0                       # (zero before the first entry; entries sorted by start_s)
//! vel_mps = [0.0, 0.0]
//! [[push]]                            # external force on the CoM over [start_s, start_s + duration_s)
//! start_s = 1.0
//! duration_s = 0.1
//! force_n = [60.0, -20.0]
//! [initial]                           # optional, every key optional
//! com_pos = [0.0, 0.0]                # default: midpoint of the feet
//! com_vel = [0.0, 0.0]                # default: at rest
//! left_foot = [0.0, 0.08]             # default: (0, ±nominal_foot_width_m / 2)
//! right_foot = [0.0, -0.08]
//! ```
//!
//! The simulator settings can be given as a table instead of the backend name (a TOML key cannot
//! be both a string and a table):
//!
//! ```toml
//! [simulator]
//! backend = "reduced"                 # default "reduced"
//! dcm_gain = 0.0                      # low-level DCM feedback gain (1/s), 0 = off (default 0)
//! fall_distance_m = 0.15              # CoM this far outside the support = fallen (default 0.15)
//! ```
//!
//! A scenario may extend another (`extends = "push_recovery.toml"`) and give only what differs,
//! and `--set scenario.key=value` overrides one value (see `controller::config`). The robot and
//! controller paths follow the workspace's path rule (`controller::config`): relative to the
//! directory of the file that names them, or to the working directory when given by `--set`;
//! absolute paths as they are.

use std::fmt;
use std::path::{Path, PathBuf};

use controller::config::{
    Checker, ConfigError, ControllerConfig, Document, Override, RobotConfig, Role,
};
use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Serialize};

use crate::simulator::{clamp_to_reach, InitialState, DEFAULT_FALL_DISTANCE_M};

/// Default gain of the executor's DCM feedback (1/s): off, so the MPC alone keeps the balance
/// (a positive gain stands for a robot's own low-level stabiliser, which can absorb small pushes
/// that the MPC would otherwise answer with a step).
pub const DEFAULT_DCM_GAIN: f64 = 0.0;

/// How simulated time advances.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Clock {
    /// Simulated time advances only once the tick's plan has arrived (deterministic).
    Lockstep,
    /// Wall clock; the bridge never waits (needs the co-process mode).
    Realtime,
}

impl Clock {
    /// Name as written in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Clock::Lockstep => "lockstep",
            Clock::Realtime => "realtime",
        }
    }
}

/// Which simulator runs the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// The cart-table model of [`crate::simulator`].
    Reduced,
    /// The MuJoCo multibody robot (the `mujoco` feature; without it, refused as not built in).
    Mujoco,
}

impl Backend {
    /// Parses a backend name (`"reduced"` or `"mujoco"`).
    pub fn from_name(name: &str) -> Option<Backend> {
        match name {
            "reduced" => Some(Backend::Reduced),
            "mujoco" => Some(Backend::Mujoco),
            _ => None,
        }
    }

    /// Name as written in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Reduced => "reduced",
            Backend::Mujoco => "mujoco",
        }
    }
}

/// The CoM velocity reference from `start_s` on (until the next entry).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityStep {
    /// Start time (s).
    pub start_s: f64,
    /// Reference CoM velocity (m/s).
    pub vel_mps: [f64; 2],
}

/// An external force on the CoM over `[start_s, start_s + duration_s)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// Start time (s).
    pub start_s: f64,
    /// Duration (s).
    pub duration_s: f64,
    /// Horizontal force (N).
    pub force_n: [f64; 2],
}

/// A loaded and checked scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The scenario file.
    pub path: PathBuf,
    /// Name of the scenario (written in the summary).
    pub name: String,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Clock mode.
    pub clock: Clock,
    /// The robot file, as resolved.
    pub robot_path: PathBuf,
    /// The controller file, as resolved.
    pub controller_path: PathBuf,
    /// The robot.
    pub robot: RobotConfig,
    /// The controller settings.
    pub controller: ControllerConfig,
    /// Simulator backend.
    pub simulator: Backend,
    /// CoM velocity reference, sorted by start time (zero before the first entry).
    pub velocity: Vec<VelocityStep>,
    /// External pushes.
    pub pushes: Vec<Push>,
    /// Initial state of the robot.
    pub initial: InitialState,
    /// Gain of the executor's DCM feedback (1/s) (0 = off).
    pub dcm_gain: f64,
    /// Distance of the CoM from the support polygon beyond which the robot has fallen (m).
    pub fall_distance_m: f64,
}

/// Longest scenario, `duration_s` (s): one day (the log holds a row per 1 ms step; a longer
/// run does not fit in memory).
pub const MAX_DURATION_S: f64 = 86_400.0;

/// Tolerance on times (s), well below the 1 ms simulation step.
const T_TOL: f64 = 1e-9;

impl Scenario {
    /// Reads and checks a scenario file, and the robot and controller files it names.
    pub fn load(path: &Path) -> Result<Scenario, ConfigError> {
        Self::load_with(path, &[])
    }

    /// Reads a scenario file, the robot and controller files it names, applies the overrides
    /// of each role to its file, and checks them all.
    pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Scenario, ConfigError> {
        Self::from_document(Document::load(path)?, overrides)
    }

    /// Parses scenario text as if read from `path` (used to name the file in errors and to find
    /// the files it names).
    pub fn parse(path: &Path, text: &str) -> Result<Scenario, ConfigError> {
        Self::from_document(Document::parse(path, text)?, &[])
    }

    /// Parses scenario text as if read from `path`, with the overrides of each role applied to
    /// its file (the text's own values are the scenario role's; the robot and controller files
    /// it names get the `robot.` and `controller.` ones).
    pub fn parse_with(
        path: &Path,
        text: &str,
        overrides: &[Override],
    ) -> Result<Scenario, ConfigError> {
        Self::from_document(Document::parse(path, text)?, overrides)
    }

    fn from_document(mut doc: Document, overrides: &[Override]) -> Result<Scenario, ConfigError> {
        doc.apply(overrides, Role::Scenario)?;
        let file: ScenarioFile = doc.deserialize()?;
        Self::from_file(&doc, file, overrides)
    }

    /// The CoM velocity reference at time `t` (m/s).
    pub fn vel_ref_at(&self, t: f64) -> [f64; 2] {
        self.velocity
            .iter()
            .rev()
            .find(|v| v.start_s <= t + T_TOL)
            .map_or([0.0, 0.0], |v| v.vel_mps)
    }

    /// The total external force at time `t` (N).
    pub fn force_at(&self, t: f64) -> [f64; 2] {
        let mut f = [0.0; 2];
        for p in &self.pushes {
            if t >= p.start_s - T_TOL && t < p.start_s + p.duration_s - T_TOL {
                f[0] += p.force_n[0];
                f[1] += p.force_n[1];
            }
        }
        f
    }

    fn from_file(
        doc: &Document,
        file: ScenarioFile,
        overrides: &[Override],
    ) -> Result<Scenario, ConfigError> {
        let c = doc.checker();
        if file.name.trim().is_empty() {
            return Err(c.err("name", "must not be empty".into()));
        }
        c.positive_at_most("duration_s", file.duration_s, MAX_DURATION_S)?;
        let clock = match file.clock.as_str() {
            "lockstep" => Clock::Lockstep,
            "realtime" => Clock::Realtime,
            other => {
                return Err(c.err(
                    "clock",
                    format!("must be \"lockstep\" or \"realtime\", got \"{other}\""),
                ))
            }
        };
        let sim = file.simulator.unwrap_or_default();
        let simulator = Backend::from_name(&sim.backend).ok_or_else(|| {
            c.err(
                sim.field,
                format!("must be \"reduced\" or \"mujoco\", got \"{}\"", sim.backend),
            )
        })?;
        c.non_negative("simulator.dcm_gain", sim.dcm_gain)?;
        c.positive("simulator.fall_distance_m", sim.fall_distance_m)?;

        for (i, v) in file.velocity.iter().enumerate() {
            let f = |k: &str| format!("velocity[{i}].{k}");
            c.non_negative(&f("start_s"), v.start_s)?;
            c.before_end(&f("start_s"), v.start_s, file.duration_s)?;
            c.finite2(&f("vel_mps"), v.vel_mps)?;
            if i > 0 && v.start_s <= file.velocity[i - 1].start_s {
                return Err(c.err(
                    &f("start_s"),
                    format!(
                        "velocity entries must be sorted by start_s: {} does not come after \
                         velocity[{}].start_s = {}",
                        v.start_s,
                        i - 1,
                        file.velocity[i - 1].start_s
                    ),
                ));
            }
        }
        for (i, p) in file.push.iter().enumerate() {
            let f = |k: &str| format!("push[{i}].{k}");
            c.non_negative(&f("start_s"), p.start_s)?;
            c.before_end(&f("start_s"), p.start_s, file.duration_s)?;
            c.positive(&f("duration_s"), p.duration_s)?;
            c.finite2(&f("force_n"), p.force_n)?;
        }

        let robot_path = resolve(doc, &file.robot, "robot", &c)?;
        let controller_path = resolve(doc, &file.controller, "controller", &c)?;
        let robot = RobotConfig::load_with(&robot_path, overrides)?;
        let controller =
            ControllerConfig::load_for_robot(&controller_path, overrides, &robot, &robot_path)?;

        let mut initial = InitialState::standing(&robot);
        if let Some(ini) = &file.initial {
            if let Some(p) = ini.left_foot {
                c.finite2("initial.left_foot", p)?;
                initial.feet[0] = p;
            }
            if let Some(p) = ini.right_foot {
                c.finite2("initial.right_foot", p)?;
                initial.feet[1] = p;
            }
            let (l, r) = (initial.feet[0], initial.feet[1]);
            let d = [l[0] - r[0], l[1] - r[1]];
            if clamp_to_reach(d, &robot.limits) != d {
                return Err(c.err(
                    "initial",
                    format!(
                        "the feet at {l:?} and {r:?} are out of reach of each other (robot limits)"
                    ),
                ));
            }
            initial.com_pos = [(l[0] + r[0]) / 2.0, (l[1] + r[1]) / 2.0];
            if let Some(p) = ini.com_pos {
                c.finite2("initial.com_pos", p)?;
                initial.com_pos = p;
            }
            if let Some(v) = ini.com_vel {
                c.finite2("initial.com_vel", v)?;
                initial.com_vel = v;
            }
        }

        Ok(Scenario {
            path: doc.path().to_path_buf(),
            name: file.name,
            duration_s: file.duration_s,
            clock,
            robot_path,
            controller_path,
            robot,
            controller,
            simulator,
            velocity: file.velocity,
            pushes: file.push,
            initial,
            dcm_gain: sim.dcm_gain,
            fall_distance_m: sim.fall_distance_m,
        })
    }
}

/// The file a scenario names at `field`, by the path rule (see the module docs).
fn resolve(doc: &Document, p: &Path, field: &str, c: &Checker) -> Result<PathBuf, ConfigError> {
    let path = doc.resolve_path(field, p);
    if path.is_file() {
        return Ok(path);
    }
    Err(c.err(
        field,
        format!(
            "no file {} (paths in a file are relative to its directory, paths given by --set to \
             the working directory)",
            path.display()
        ),
    ))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    duration_s: f64,
    clock: String,
    robot: PathBuf,
    controller: PathBuf,
    #[serde(default)]
    simulator: Option<SimulatorField>,
    #[serde(default)]
    velocity: Vec<VelocityStep>,
    #[serde(default)]
    push: Vec<Push>,
    #[serde(default)]
    initial: Option<InitialFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InitialFile {
    com_pos: Option<[f64; 2]>,
    com_vel: Option<[f64; 2]>,
    left_foot: Option<[f64; 2]>,
    right_foot: Option<[f64; 2]>,
}

/// `simulator = "name"` or a `[simulator]` table.
struct SimulatorField {
    backend: String,
    dcm_gain: f64,
    fall_distance_m: f64,
    /// The key that held the backend name (for errors).
    field: &'static str,
}

impl Default for SimulatorField {
    fn default() -> Self {
        SimulatorField {
            backend: "reduced".into(),
            dcm_gain: DEFAULT_DCM_GAIN,
            fall_distance_m: DEFAULT_FALL_DISTANCE_M,
            field: "simulator",
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SimulatorTable {
    backend: Option<String>,
    dcm_gain: Option<f64>,
    fall_distance_m: Option<f64>,
}

impl<'de> Deserialize<'de> for SimulatorField {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = SimulatorField;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(
                    "a backend name (\"reduced\" or \"mujoco\") or a table with keys backend, \
                     dcm_gain, fall_distance_m",
                )
            }

            fn visit_str<E: de::Error>(self, v: &str) -> Result<SimulatorField, E> {
                Ok(SimulatorField {
                    backend: v.to_string(),
                    ..SimulatorField::default()
                })
            }

            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<SimulatorField, A::Error> {
                let t = SimulatorTable::deserialize(de::value::MapAccessDeserializer::new(map))?;
                let d = SimulatorField::default();
                Ok(SimulatorField {
                    backend: t.backend.unwrap_or(d.backend),
                    dcm_gain: t.dcm_gain.unwrap_or(d.dcm_gain),
                    fall_distance_m: t.fall_distance_m.unwrap_or(d.fall_distance_m),
                    field: "simulator.backend",
                })
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenarios_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios")
    }

    fn text(name: &str) -> String {
        std::fs::read_to_string(scenarios_dir().join(name)).unwrap()
    }

    fn parse(text: &str) -> Result<Scenario, ConfigError> {
        Scenario::parse(&scenarios_dir().join("bad.toml"), text)
    }

    fn assert_err(text: &str, field: &str, needle: &str) {
        let err = parse(text).expect_err("the scenario should be rejected");
        let shown = err.to_string();
        println!("{shown}");
        assert!(shown.contains("bad.toml"), "{shown}");
        assert!(shown.contains(field), "{shown}");
        assert!(shown.contains(needle), "{shown}");
    }

    #[test]
    fn shipped_scenarios_parse() {
        let push = Scenario::load(&scenarios_dir().join("push_recovery.toml")).unwrap();
        assert_eq!(push.name, "push_recovery");
        assert_eq!(push.clock, Clock::Lockstep);
        assert_eq!(push.simulator, Backend::Reduced);
        assert_eq!(push.duration_s, 6.0);
        assert_eq!(push.force_at(1.05), [75.0, -25.0]);
        assert_eq!(push.force_at(1.1), [0.0, 0.0]);
        assert_eq!(push.force_at(0.999), [0.0, 0.0]);
        assert_eq!(push.vel_ref_at(3.0), [0.0, 0.0]);
        assert_eq!(push.robot.mass_kg, 33.0);
        assert_eq!(push.initial.feet, [[0.0, 0.08], [0.0, -0.08]]);
        assert_eq!(push.initial.com_pos, [0.0, 0.0]);
        let walk = Scenario::load(&scenarios_dir().join("walk_forward.toml")).unwrap();
        assert_eq!(walk.duration_s, 8.0);
        assert!(walk.pushes.is_empty());
        assert_eq!(walk.vel_ref_at(4.0), [0.2, 0.0]);
        assert_eq!(walk.dcm_gain, DEFAULT_DCM_GAIN);
        assert_eq!(walk.fall_distance_m, DEFAULT_FALL_DISTANCE_M);
        let start_stop = Scenario::load(&scenarios_dir().join("walk_start_stop.toml")).unwrap();
        assert_eq!(start_stop.name, "walk_start_stop");
        assert_eq!(start_stop.duration_s, 8.0);
        assert!(start_stop.pushes.is_empty());
        assert_eq!(start_stop.vel_ref_at(0.499), [0.0, 0.0]);
        assert_eq!(start_stop.vel_ref_at(0.5), [0.2, 0.0]);
        assert_eq!(start_stop.vel_ref_at(4.999), [0.2, 0.0]);
        assert_eq!(start_stop.vel_ref_at(5.0), [0.0, 0.0]);
        assert_eq!(start_stop.vel_ref_at(8.0), [0.0, 0.0]);
    }

    #[test]
    fn the_realtime_push_extends_the_push() {
        let push = Scenario::load(&scenarios_dir().join("push_recovery.toml")).unwrap();
        let rt = Scenario::load(&scenarios_dir().join("push_recovery_realtime.toml")).unwrap();
        assert_eq!(rt.name, "push_recovery_realtime");
        assert_eq!(rt.clock, Clock::Realtime);
        assert_eq!(
            (rt.pushes.clone(), rt.velocity.clone()),
            (push.pushes, push.velocity)
        );
        assert_eq!(rt.controller.solver.deadline_ms, 60.0);
        assert_eq!(
            rt.controller_path,
            scenarios_dir().join("../controller_realtime.toml")
        );
        assert_eq!(rt.robot, push.robot);
    }

    #[test]
    fn set_overrides_each_role_and_paths_follow_the_rule() {
        let sets: Vec<Override> = [
            "scenario.duration_s=3",
            "scenario.clock=realtime",
            "scenario.initial.com_vel=[0.1, 0.0]",
            "controller.solver.threads=1",
            "robot.limits.max_step_length_m=0.25",
        ]
        .iter()
        .map(|s| s.parse().unwrap())
        .collect();
        let sc = Scenario::load_with(&scenarios_dir().join("push_recovery.toml"), &sets).unwrap();
        assert_eq!((sc.duration_s, sc.clock), (3.0, Clock::Realtime));
        assert_eq!(sc.initial.com_vel, [0.1, 0.0]);
        assert_eq!(sc.controller.solver.threads, 1);
        assert_eq!(sc.robot.limits.max_step_length_m, 0.25);
        // In a file: relative to its directory, whatever the working directory.
        assert_eq!(
            sc.robot_path,
            scenarios_dir().join("../robots/icub.toml"),
            "relative to config/scenarios/"
        );
        // Given by --set: relative to the working directory (the package's, under cargo).
        let here = "scenario.robot=../config/robots/icub.toml".parse().unwrap();
        let sc = Scenario::load_with(&scenarios_dir().join("walk_forward.toml"), &[here]).unwrap();
        assert_eq!(sc.robot_path, Path::new("../config/robots/icub.toml"));
        let bad = "scenario.duration_s=\"long\"".parse().unwrap();
        let err = Scenario::load_with(&scenarios_dir().join("walk_forward.toml"), &[bad])
            .unwrap_err()
            .to_string();
        assert!(err.contains("duration_s") && err.contains("--set"), "{err}");
    }

    #[test]
    fn paths_in_an_overlay_are_relative_to_the_file_that_wrote_them() {
        let dir = std::env::temp_dir().join(format!("sb-scenario-paths-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("robots")).unwrap();
        let icub = scenarios_dir().join("../robots/icub.toml");
        std::fs::write(
            dir.join("robots/light.toml"),
            format!(
                "extends = {:?}\nmass_kg = 20.0\n",
                icub.display().to_string()
            ),
        )
        .unwrap();
        let base = scenarios_dir().join("push_recovery.toml");
        let top = dir.join("light_push.toml");
        std::fs::write(
            &top,
            format!(
                "extends = {:?}\nrobot = \"robots/light.toml\"\n",
                base.display().to_string()
            ),
        )
        .unwrap();
        let sc = Scenario::load(&top).unwrap();
        assert_eq!(sc.robot_path, dir.join("robots/light.toml"));
        assert_eq!(sc.robot.mass_kg, 20.0);
        // The controller path still comes from the base, relative to the base's directory.
        assert_eq!(
            sc.controller_path,
            scenarios_dir().join("../controller.toml")
        );
        std::fs::write(
            &top,
            format!(
                "extends = {:?}\nrobot = \"none.toml\"\n",
                base.display().to_string()
            ),
        )
        .unwrap();
        let err = Scenario::load(&top).unwrap_err();
        assert_eq!(
            (err.file.as_path(), err.field.as_str()),
            (top.as_path(), "robot")
        );
        assert!(
            err.to_string()
                .contains(&dir.join("none.toml").display().to_string()),
            "{err}"
        );
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn simulator_table_and_initial_state() {
        let t = text("push_recovery.toml").replace(
            "simulator = \"reduced\"",
            "[initial]\nleft_foot = [0.05, 0.09]\ncom_vel = [0.1, 0.0]\n\
             [simulator]\nbackend = \"mujoco\"\ndcm_gain = 0.0\nfall_distance_m = 0.2\n",
        );
        let sc = parse(&t).unwrap();
        assert_eq!(sc.simulator, Backend::Mujoco);
        assert_eq!((sc.dcm_gain, sc.fall_distance_m), (0.0, 0.2));
        assert_eq!(sc.initial.feet[0], [0.05, 0.09]);
        let c = sc.initial.com_pos;
        assert!(
            (c[0] - 0.025).abs() < 1e-15 && (c[1] - 0.005).abs() < 1e-15,
            "{c:?}"
        );
        assert_eq!(sc.initial.com_vel, [0.1, 0.0]);
    }

    #[test]
    fn bad_files_name_file_and_field() {
        let good = text("push_recovery.toml");
        parse(&good).unwrap();
        assert_err(
            &good.replace("duration_s = 6.0", "duration_s = 6.0\nspeed = 1.0"),
            "speed",
            "unknown field",
        );
        assert_err(
            &good.replace("duration_s = 6.0", "duration_s = -6.0"),
            "duration_s",
            "at most 86400, got -6",
        );
        // A duration of 1e300 s passed and overflowed the log's capacity when run.
        assert_err(
            &good.replace("duration_s = 6.0", "duration_s = 1e300"),
            "duration_s",
            "at most 86400, got 1e300",
        );
        assert_err(
            &good.replace("clock = \"lockstep\"", "clock = \"wallclock\""),
            "clock",
            "wallclock",
        );
        assert_err(
            &good.replace("simulator = \"reduced\"", "simulator = \"gazebo\""),
            "simulator",
            "gazebo",
        );
        assert_err(
            &good.replace("start_s = 1.0", "start_s = 7.0"),
            "push[0].start_s",
            "end of the run",
        );
        assert_err(
            &good.replace(
                "force_n = [75.0, -25.0]",
                "force_n = [75.0, -25.0]\nmass = 1",
            ),
            "mass",
            "unknown field",
        );
        let unsorted = format!(
            "{good}\n[[velocity]]\nstart_s = 3.0\nvel_mps = [0.1, 0.0]\n\
             [[velocity]]\nstart_s = 2.0\nvel_mps = [0.0, 0.0]\n"
        );
        assert_err(&unsorted, "velocity[2].start_s", "sorted");
        assert_err(
            &good.replace("../robots/icub.toml", "../robots/none.toml"),
            "robot",
            "none.toml",
        );
        assert_err(
            &good.replace("simulator = \"reduced\"", "[simulator]\ndcm_gain = -1.0\n"),
            "simulator.dcm_gain",
            "≥ 0",
        );
        assert_err(
            &good.replace("simulator = \"reduced\"", "[simulator]\ngain = 1.0\n"),
            "gain",
            "unknown field",
        );
    }
}
