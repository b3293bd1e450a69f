//! Robot and controller configuration, read from TOML files.
//!
//! Parsing rejects unknown keys and checks every value; an error names the file and the field.
//! Nothing here is used on the control tick: configuration is read once at start-up.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// A configuration file that could not be used.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file concerned.
    pub file: PathBuf,
    /// The field concerned (dotted TOML path), empty when the file as a whole is the problem.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}: {}", self.file.display(), self.message)
        } else {
            write!(
                f,
                "{}: field `{}`: {}",
                self.file.display(),
                self.field,
                self.message
            )
        }
    }
}

impl std::error::Error for ConfigError {}

/// Reads and parses a TOML file into `T`, turning every failure into a [`ConfigError`].
pub fn load_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        file: path.to_path_buf(),
        field: String::new(),
        message: format!("cannot read file: {e}"),
    })?;
    parse_toml(path, &text)
}

/// Parses TOML text (read from `path`) into `T`.
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e: toml::de::Error| {
        let mut message = e.message().to_string();
        if let Some(span) = e.span() {
            let line = text[..span.start.min(text.len())].lines().count().max(1);
            message = format!("{message} (line {line})");
        }
        ConfigError {
            file: path.to_path_buf(),
            field: field_from_message(e.message()),
            message,
        }
    })
}

/// Best effort: toml reports the key of a bad value inside backquotes.
fn field_from_message(msg: &str) -> String {
    let mut parts = msg.split('`');
    parts.next();
    parts.next().map(str::to_string).unwrap_or_default()
}

/// Checks values after parsing; each `check` names the field it guards.
struct Checker<'a> {
    file: &'a Path,
}

impl Checker<'_> {
    fn err(&self, field: &str, message: String) -> ConfigError {
        ConfigError {
            file: self.file.to_path_buf(),
            field: field.to_string(),
            message,
        }
    }

    fn positive(&self, field: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.err(field, format!("must be a positive number, got {v}")))
        }
    }

    fn non_negative(&self, field: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.err(field, format!("must be a finite number ≥ 0, got {v}")))
        }
    }
}

/// Size of the sole (a rectangle aligned with the x axis).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FootConfig {
    /// Sole length along x (m).
    pub length_m: f64,
    /// Sole width along y (m).
    pub width_m: f64,
}

/// Kinematic and timing limits of the legs.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Largest forward distance between the centres of the two feet in double support (m)
    /// (the step length: how far ahead of the stance foot the swing foot may land).
    pub max_step_length_m: f64,
    /// Largest lateral distance between the centres of the two feet in double support (m).
    pub max_step_width_m: f64,
    /// Largest leg span, `|Δx| + |Δy|` between the two feet in double support (m).
    pub max_leg_span_m: f64,
    /// Smallest lateral distance between the centres of the feet in double support when collision
    /// avoidance is on (m).
    pub min_lateral_separation_m: f64,
    /// Largest swing-foot speed along each axis (m/s): a step of size `d` needs a single support of at
    /// least `d / max_swing_velocity`.
    pub max_swing_velocity_mps: f64,
    /// Shortest single-support phase (s).
    pub min_single_support_s: f64,
    /// Shortest double-support phase (s).
    pub min_double_support_s: f64,
}

/// The robot: mass, CoM height, feet and limits (`config/robots/*.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Name of the robot.
    pub name: String,
    /// Total mass (kg).
    pub mass_kg: f64,
    /// Constant height of the CoM (m).
    pub com_height_m: f64,
    /// Gravity (m/s²).
    #[serde(default = "default_gravity")]
    pub gravity_mps2: f64,
    /// Lateral distance between the foot centres when standing (m).
    pub nominal_foot_width_m: f64,
    /// The sole.
    pub foot: FootConfig,
    /// Limits of the legs.
    pub limits: LimitsConfig,
}

fn default_gravity() -> f64 {
    9.81
}

impl RobotConfig {
    /// Loads and checks a robot file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let cfg: RobotConfig = load_toml(path)?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Checks every value; `path` is only used to name the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Checker { file: path };
        c.positive("mass_kg", self.mass_kg)?;
        c.positive("com_height_m", self.com_height_m)?;
        c.positive("gravity_mps2", self.gravity_mps2)?;
        c.positive("nominal_foot_width_m", self.nominal_foot_width_m)?;
        c.positive("foot.length_m", self.foot.length_m)?;
        c.positive("foot.width_m", self.foot.width_m)?;
        let l = &self.limits;
        c.positive("limits.max_step_length_m", l.max_step_length_m)?;
        c.positive("limits.max_step_width_m", l.max_step_width_m)?;
        c.positive("limits.max_leg_span_m", l.max_leg_span_m)?;
        c.non_negative(
            "limits.min_lateral_separation_m",
            l.min_lateral_separation_m,
        )?;
        c.positive("limits.max_swing_velocity_mps", l.max_swing_velocity_mps)?;
        c.positive("limits.min_single_support_s", l.min_single_support_s)?;
        c.positive("limits.min_double_support_s", l.min_double_support_s)?;
        if l.min_lateral_separation_m >= l.max_step_width_m {
            return Err(c.err(
                "limits.min_lateral_separation_m",
                format!(
                    "must be below limits.max_step_width_m = {}, got {}",
                    l.max_step_width_m, l.min_lateral_separation_m
                ),
            ));
        }
        if self.nominal_foot_width_m > l.max_step_width_m {
            return Err(c.err(
                "nominal_foot_width_m",
                format!(
                    "must not exceed limits.max_step_width_m = {}, got {}",
                    l.max_step_width_m, self.nominal_foot_width_m
                ),
            ));
        }
        Ok(())
    }

    /// Natural frequency of the linear inverted pendulum, `sqrt(g / z_c)` (1/s).
    pub fn omega(&self) -> f64 {
        (self.gravity_mps2 / self.com_height_m).sqrt()
    }

    /// Half-size of the sole along x and y (m).
    pub fn foot_half(&self) -> [f64; 2] {
        [self.foot.length_m / 2.0, self.foot.width_m / 2.0]
    }
}

/// Preview horizon.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HorizonConfig {
    /// Period T of the continuous variables, which is also the control period (s).
    pub period_s: f64,
    /// Number of preview steps N (horizon = N·T).
    pub steps: usize,
    /// Period of the binary (contact) variables, an integer multiple of `period_s` that divides the
    /// horizon (s). Events can only happen at the start of a binary period.
    pub binary_period_s: f64,
}

/// Cost weights, eq. (13) of the paper: `ω_b J_b + ω_w J_w + q`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsConfig {
    /// ω_b: tip-over risk J_b, squared distance of the CoP to the centre of the support box.
    pub balance: f64,
    /// ω_w: tracking J_w.
    pub tracking: f64,
    /// Diagonal of S for CoM position tracking (x, y).
    pub track_position: [f64; 2],
    /// Diagonal of S for CoM velocity tracking (x, y).
    pub track_velocity: [f64; 2],
    /// Diagonal of S for CoM acceleration tracking (x, y; reference 0).
    pub track_acceleration: [f64; 2],
    /// Regulariser on the squared CoM jerk.
    pub jerk: f64,
    /// Linear cost per preview step spent in single support (preference for double support).
    pub single_support: f64,
    /// Linear cost per contact change (lift-off or touchdown): makes millimetre re-placement steps
    /// not worth taking.
    pub step: f64,
}

/// Optional constraint families.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintsConfig {
    /// Feet keep `min_lateral_separation_m` in double support and never cross (left stays left).
    /// Off reproduces the paper, whose optimal footsteps are aligned.
    pub collision_avoidance: bool,
    /// The swing foot alternates (left, right, left, …). Requires collision avoidance.
    pub alternate_feet: bool,
}

/// Branch-and-bound settings.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// Relative optimality gap that certifies a solve.
    pub rel_gap: f64,
    /// Absolute optimality gap that certifies a solve.
    pub abs_gap: f64,
    /// Node limit per tick.
    pub max_nodes: u32,
    /// Solve budget per tick (ms); 0 = no deadline (analysis runs).
    pub deadline_ms: f64,
    /// Try the previous tick's solution, shifted by one step, as the first incumbent.
    pub warm_start: bool,
}

/// The controller (`config/controller.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Preview horizon.
    pub horizon: HorizonConfig,
    /// Cost weights.
    pub weights: WeightsConfig,
    /// Optional constraints.
    pub constraints: ConstraintsConfig,
    /// Branch-and-bound.
    pub solver: SolverConfig,
}

impl ControllerConfig {
    /// Loads and checks a controller file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let cfg: ControllerConfig = load_toml(path)?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Number of continuous steps per binary period.
    pub fn binary_ratio(&self) -> usize {
        (self.horizon.binary_period_s / self.horizon.period_s).round() as usize
    }

    /// Checks every value; `path` is only used to name the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Checker { file: path };
        let h = &self.horizon;
        c.positive("horizon.period_s", h.period_s)?;
        c.positive("horizon.binary_period_s", h.binary_period_s)?;
        if h.steps == 0 || h.steps > shared_types::MAX_PREVIEW {
            return Err(c.err(
                "horizon.steps",
                format!(
                    "must be between 1 and {}, got {}",
                    shared_types::MAX_PREVIEW,
                    h.steps
                ),
            ));
        }
        let ratio = h.binary_period_s / h.period_s;
        if (ratio - ratio.round()).abs() > 1e-9 || ratio.round() < 1.0 {
            return Err(c.err(
                "horizon.binary_period_s",
                format!(
                    "must be an integer multiple of horizon.period_s = {}, got {}",
                    h.period_s, h.binary_period_s
                ),
            ));
        }
        if !h.steps.is_multiple_of(ratio.round() as usize) {
            return Err(c.err(
                "horizon.binary_period_s",
                format!(
                    "must divide the horizon ({} steps of {} s), got {}",
                    h.steps, h.period_s, h.binary_period_s
                ),
            ));
        }
        let w = &self.weights;
        c.non_negative("weights.balance", w.balance)?;
        c.non_negative("weights.tracking", w.tracking)?;
        for i in 0..2 {
            c.non_negative("weights.track_position", w.track_position[i])?;
            c.non_negative("weights.track_velocity", w.track_velocity[i])?;
            c.non_negative("weights.track_acceleration", w.track_acceleration[i])?;
        }
        c.positive("weights.jerk", w.jerk)?;
        c.non_negative("weights.single_support", w.single_support)?;
        c.non_negative("weights.step", w.step)?;
        if self.constraints.alternate_feet && !self.constraints.collision_avoidance {
            return Err(c.err(
                "constraints.alternate_feet",
                "needs constraints.collision_avoidance = true (the swing foot is told by its side)"
                    .to_string(),
            ));
        }
        let s = &self.solver;
        c.non_negative("solver.rel_gap", s.rel_gap)?;
        c.non_negative("solver.abs_gap", s.abs_gap)?;
        c.non_negative("solver.deadline_ms", s.deadline_ms)?;
        if s.max_nodes == 0 {
            return Err(c.err("solver.max_nodes", "must be at least 1".to_string()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot_text() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/robots/icub.toml"
        ))
        .unwrap()
    }

    #[test]
    fn shipped_files_parse() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../config"));
        RobotConfig::load(&dir.join("robots/icub.toml")).unwrap();
        ControllerConfig::load(&dir.join("controller.toml")).unwrap();
    }

    #[test]
    fn unknown_key_names_the_key() {
        let text = robot_text().replace("mass_kg", "mass_kgs");
        let err = parse_toml::<RobotConfig>(Path::new("r.toml"), &text).unwrap_err();
        assert!(err.to_string().contains("mass_kgs"), "{err}");
        assert!(err.to_string().contains("r.toml"), "{err}");
    }

    #[test]
    fn bad_value_names_the_field() {
        let text = robot_text().replace("com_height_m = 0.53", "com_height_m = -0.53");
        let cfg: RobotConfig = parse_toml(Path::new("r.toml"), &text).unwrap();
        let err = cfg.validate(Path::new("r.toml")).unwrap_err();
        assert_eq!(err.field, "com_height_m");
        assert!(err.to_string().contains("r.toml"));
    }

    #[test]
    fn wrong_type_is_reported() {
        let text = robot_text().replace("mass_kg = 33.0", "mass_kg = \"heavy\"");
        let err = parse_toml::<RobotConfig>(Path::new("r.toml"), &text).unwrap_err();
        assert!(err.message.contains("line"), "{err}");
    }

    #[test]
    fn binary_period_must_divide_horizon() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../config"));
        let mut cfg = ControllerConfig::load(&dir.join("controller.toml")).unwrap();
        cfg.horizon.binary_period_s = 0.3;
        let err = cfg.validate(Path::new("c.toml")).unwrap_err();
        assert_eq!(err.field, "horizon.binary_period_s");
        cfg.horizon.binary_period_s = 0.15;
        assert!(cfg.validate(Path::new("c.toml")).is_err());
        cfg.horizon.binary_period_s = 0.2;
        cfg.validate(Path::new("c.toml")).unwrap();
    }
}
