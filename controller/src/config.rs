//! Robot and controller configuration, read from TOML files.
//!
//! Parsing rejects unknown keys and checks every value; an error names the file and the field.
//! Nothing here is used on the control tick: configuration is read once at start-up.
//!
//! # Overlays and overrides
//!
//! Every configuration file (robot, controller, scenario) may start with
//! `extends = "other.toml"` and then give only what differs: tables merge key by key, the
//! extending file wins, and any other value (arrays and arrays of tables included) replaces the
//! base's as a whole ([`layers`]). On the command line, `--set role.key=value` (repeatable)
//! replaces one value of the file of that role after the merge: `controller.solver.threads=1`,
//! `robot.limits.max_step_length_m=0.25`, `scenario.duration_s=3` ([`Override`]). An error about
//! a value names the file it came from, or the `--set` argument that gave it.
//!
//! # Paths
//!
//! One rule, the same for every file and command:
//!
//! - a path given on the command line (`--config`, `--robot`, `--scenario`, a `--set` of a path)
//!   is relative to the working directory;
//! - a path written inside a file (`extends`, a scenario's `robot` and `controller`) is relative
//!   to the directory of that file (of the base file when the value comes from a base);
//! - absolute paths are used as they are.
//!
//! No path is ever looked up in the source tree the programs were built from.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

pub mod layers;
mod pair;
mod runtime;

pub use layers::{check_roles, Document, Origin, Override, OverrideError, Role};
pub use pair::history_window;
pub use runtime::{CpuList, RuntimeConfig, CPU_INDEX_LIMIT, MAX_AFFINITY_CPUS};

/// The path rule, as the command lines' `--help` states it (see the module docs).
pub const PATH_RULE_HELP: &str = "Paths given on the command line are relative to the working \
directory; paths written inside a file (extends, a scenario's robot and controller) are relative \
to the directory of that file. A file may start with extends = \"other.toml\" and give only what \
differs from it.";

/// Longest duration a time setting in milliseconds may hold (one hour): `solver.deadline_ms`,
/// `runtime.hard_deadline_ms`, `runtime.debug_delay_ms`, `controller solve --time-limit-ms`.
/// (Longer ones overflowed the conversion to a `Duration` or the deadline's `Instant`.)
pub const MAX_DURATION_MS: f64 = 3_600_000.0;
/// Longest `runtime.command_timeout_ms` (a minute): a robot must not walk on for longer after
/// its joystick went silent.
pub const MAX_COMMAND_TIMEOUT_MS: f64 = 60_000.0;
/// Longest `runtime.stop_timeout_s` (ten minutes; systemd's stop timeout must exceed it).
pub const MAX_STOP_TIMEOUT_S: f64 = 600.0;

/// Longest `runtime.spin_wait_us` (10 ms): a spin is meant to bridge the short gap between a
/// plan and the next state, not to replace the blocking wait.
pub const MAX_SPIN_WAIT_US: f64 = 10_000.0;

/// Longest control period, `horizon.period_s` (s).
pub const MAX_PERIOD_S: f64 = 1.0;

/// Largest cost weight (`[weights]`): heavier ones overflowed the model's Hessian.
pub const MAX_WEIGHT: f64 = 1e9;

/// The ranges of a robot file's values (SI units), far beyond any walking robot; values
/// outside them overflowed the model's numbers (e.g. a tiny CoM height makes the pendulum's
/// `cosh(ωT)` infinite). `(field, smallest, largest)`, the smallest excluded when it is 0.
const ROBOT_RANGES: &[(&str, f64, f64)] = &[
    ("mass_kg", 0.01, 1e5),
    ("com_height_m", 0.01, 10.0),
    ("gravity_mps2", 0.1, 100.0),
    ("nominal_foot_width_m", 1e-3, 10.0),
    ("foot.length_m", 1e-3, 10.0),
    ("foot.width_m", 1e-3, 10.0),
    ("limits.max_step_length_m", 1e-3, 10.0),
    ("limits.max_step_width_m", 1e-3, 10.0),
    ("limits.max_leg_span_m", 1e-3, 20.0),
    ("limits.max_swing_velocity_mps", 1e-3, 100.0),
    ("limits.min_single_support_s", 1e-3, 10.0),
    ("limits.min_double_support_s", 1e-3, 10.0),
];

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

/// A number as an error message shows it: in scientific notation when very large or small
/// (`1e308`, not its 309 digits).
pub fn num(v: f64) -> String {
    let a = v.abs();
    if a.is_finite() && a != 0.0 && !(1e-4..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Checks values after parsing; each check names the field it guards (used by every file this
/// workspace reads: robot, controller, scenario).
pub struct Checker<'a> {
    file: &'a Path,
    /// When the values come from a [`Document`]: it tells which file each field came from.
    doc: Option<&'a Document>,
}

impl<'a> Checker<'a> {
    /// A checker for values read from `file`.
    pub fn new(file: &'a Path) -> Self {
        Checker { file, doc: None }
    }

    /// A checker for the values of `doc`: an error names the file (or `--set` argument) the
    /// field came from.
    pub fn for_document(doc: &'a Document) -> Self {
        Checker {
            file: doc.path(),
            doc: Some(doc),
        }
    }

    /// The error for `field` of this file.
    pub fn err(&self, field: &str, message: String) -> ConfigError {
        match self.doc {
            Some(doc) => doc.error(field, message),
            None => ConfigError {
                file: self.file.to_path_buf(),
                field: field.to_string(),
                message,
            },
        }
    }

    /// `v` is finite and > 0.
    pub fn positive(&self, field: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.err(field, format!("must be a positive number, got {}", num(v))))
        }
    }

    /// `v` is finite and ≥ 0.
    pub fn non_negative(&self, field: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.err(
                field,
                format!("must be a finite number ≥ 0, got {}", num(v)),
            ))
        }
    }

    /// `v` is finite, > 0 and ≤ `max`.
    pub fn positive_at_most(&self, field: &str, v: f64, max: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 && v <= max {
            Ok(())
        } else {
            Err(self.err(
                field,
                format!("must be > 0 and at most {}, got {}", num(max), num(v)),
            ))
        }
    }

    /// `v` is finite, ≥ 0 and ≤ `max`.
    pub fn non_negative_at_most(&self, field: &str, v: f64, max: f64) -> Result<(), ConfigError> {
        if v.is_finite() && (0.0..=max).contains(&v) {
            Ok(())
        } else {
            Err(self.err(
                field,
                format!("must be between 0 and {}, got {}", num(max), num(v)),
            ))
        }
    }

    /// `v` is finite and in `[min, max]`, or in `(0, max]` when `min` is 0.
    pub fn within(&self, field: &str, v: f64, min: f64, max: f64) -> Result<(), ConfigError> {
        if min == 0.0 {
            return self.positive_at_most(field, v, max);
        }
        if v.is_finite() && (min..=max).contains(&v) {
            Ok(())
        } else {
            Err(self.err(
                field,
                format!(
                    "must be between {} and {}, got {}",
                    num(min),
                    num(max),
                    num(v)
                ),
            ))
        }
    }

    /// Both components of `v` are finite.
    pub fn finite2(&self, field: &str, v: [f64; 2]) -> Result<(), ConfigError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.err(field, format!("must hold finite numbers, got {v:?}")))
        }
    }

    /// A start time `t` lies before the end of a run of `duration` seconds.
    pub fn before_end(&self, field: &str, t: f64, duration: f64) -> Result<(), ConfigError> {
        if t < duration {
            Ok(())
        } else {
            Err(self.err(
                field,
                format!("starts at {t} s, not before the end of the run (duration_s = {duration})"),
            ))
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
    /// Largest commanded CoM velocity per axis, `[forward, lateral]` (m/s), the same backwards and
    /// to either side. Optional: by default the fastest steady gait the limits above allow
    /// ([`LimitsConfig::gait_velocity_limit`]); a given value must not exceed it. Velocity
    /// references (scenarios, live commands) are clamped to it.
    #[serde(default)]
    pub max_velocity_mps: Option<[f64; 2]>,
    /// Largest horizontal offset, per axis, of the CoM from its support (the sole in single
    /// support, the box of both soles in double support) that the legs reach (m). Optional: by
    /// default the plan does not bound it (the cart-table model has no legs); with a value, every
    /// CoM of the preview stays within it, softened by the terminal condition's slack
    /// (docs/formulation.md, "CoM reach").
    #[serde(default)]
    pub max_com_offset_m: Option<f64>,
    /// Longest single-support phase (s). Optional: by default a single support may last as long
    /// as the plan likes; with a value, a foot in the air lands within it (docs/formulation.md,
    /// "Longest single support"). Must exceed `min_single_support_s`.
    #[serde(default)]
    pub max_single_support_s: Option<f64>,
}

impl LimitsConfig {
    /// The fastest steady gait the limits allow, per axis (m/s).
    ///
    /// Forward: every step advances the stance by `max_step_length_m`, its swing foot travels
    /// twice that (from behind the stance foot to in front of it) at `max_swing_velocity_mps`,
    /// and a double support of `min_double_support_s` separates the steps. Lateral: the feet
    /// open from `min_lateral_separation_m` to `max_step_width_m` with the leading foot and close
    /// again with the other one, so one cycle of two steps advances `max_step_width_m −
    /// min_lateral_separation_m`.
    pub fn gait_velocity_limit(&self) -> [f64; 2] {
        let step_time = |travel: f64| {
            (travel / self.max_swing_velocity_mps).max(self.min_single_support_s)
                + self.min_double_support_s
        };
        let l = self.max_step_length_m;
        let forward = l / step_time(2.0 * l);
        let open = (self.max_step_width_m - self.min_lateral_separation_m).max(0.0);
        let lateral = open / (2.0 * step_time(open));
        [forward, lateral]
    }

    /// The largest commanded velocity per axis: `max_velocity_mps`, or the gait limit.
    pub fn max_velocity(&self) -> [f64; 2] {
        self.max_velocity_mps
            .unwrap_or_else(|| self.gait_velocity_limit())
    }

    /// `v` clamped to [`LimitsConfig::max_velocity`] per axis (keeping its sign).
    pub fn clamp_velocity(&self, v: [f64; 2]) -> [f64; 2] {
        let m = self.max_velocity();
        [v[0].clamp(-m[0], m[0]), v[1].clamp(-m[1], m[1])]
    }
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
    /// Loads and checks a robot file (and the files it extends).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_with(path, &[])
    }

    /// Loads a robot file, applies the `robot.` overrides (the others are ignored) and checks
    /// the result.
    pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Self, ConfigError> {
        let mut doc = Document::load(path)?;
        doc.apply(overrides, Role::Robot)?;
        let cfg: RobotConfig = doc.deserialize()?;
        cfg.check(&doc.checker())?;
        Ok(cfg)
    }

    /// Checks every value; `path` is only used to name the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        self.check(&Checker::new(path))
    }

    /// Checks every value, naming errors through `c`.
    pub fn check(&self, c: &Checker<'_>) -> Result<(), ConfigError> {
        if self.name.trim().is_empty() {
            return Err(c.err("name", "must not be empty".to_string()));
        }
        let l = &self.limits;
        let values = [
            self.mass_kg,
            self.com_height_m,
            self.gravity_mps2,
            self.nominal_foot_width_m,
            self.foot.length_m,
            self.foot.width_m,
            l.max_step_length_m,
            l.max_step_width_m,
            l.max_leg_span_m,
            l.max_swing_velocity_mps,
            l.min_single_support_s,
            l.min_double_support_s,
        ];
        for (&(field, min, max), v) in ROBOT_RANGES.iter().zip(values) {
            c.within(field, v, min, max)?;
        }
        c.non_negative(
            "limits.min_lateral_separation_m",
            l.min_lateral_separation_m,
        )?;
        if l.min_lateral_separation_m >= l.max_step_width_m {
            return Err(c.err(
                "limits.min_lateral_separation_m",
                format!(
                    "must be below limits.max_step_width_m = {}, got {}",
                    l.max_step_width_m, l.min_lateral_separation_m
                ),
            ));
        }
        if let Some(r) = l.max_com_offset_m {
            c.within("limits.max_com_offset_m", r, 1e-3, 10.0)?;
        }
        if let Some(m) = l.max_single_support_s {
            c.within("limits.max_single_support_s", m, 1e-3, 60.0)?;
            if m <= l.min_single_support_s {
                return Err(c.err(
                    "limits.max_single_support_s",
                    format!(
                        "must exceed limits.min_single_support_s = {}, got {m}",
                        l.min_single_support_s
                    ),
                ));
            }
        }
        if let Some(v) = l.max_velocity_mps {
            let limit = l.gait_velocity_limit();
            for (axis, name) in ["forward", "lateral"].into_iter().enumerate() {
                if !(v[axis].is_finite() && v[axis] >= 0.0) {
                    return Err(c.err(
                        "limits.max_velocity_mps",
                        format!("must hold finite numbers ≥ 0, got {v:?}"),
                    ));
                }
                if v[axis] > limit[axis] + 1e-12 {
                    return Err(c.err(
                        "limits.max_velocity_mps",
                        format!(
                            "the {name} {} m/s exceeds the fastest steady gait the step limits \
                             allow, {:.3} m/s",
                            v[axis], limit[axis]
                        ),
                    ));
                }
            }
        }
        // Standing: the feet side by side at the nominal width must be a stance the limits allow.
        let w = self.nominal_foot_width_m;
        if w > l.max_step_width_m || w > l.max_leg_span_m || w < l.min_lateral_separation_m {
            return Err(c.err(
                "nominal_foot_width_m",
                format!(
                    "must lie between limits.min_lateral_separation_m = {} and the smaller of \
                     limits.max_step_width_m = {} and limits.max_leg_span_m = {}, got {w}",
                    l.min_lateral_separation_m, l.max_step_width_m, l.max_leg_span_m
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
    /// What the preview holds constant over each period: `"jerk"` (the paper: a triple
    /// integrator whose CoP is boxed at the period ends only, so it ramps to a new position
    /// over a whole period) or `"cop"` (the CoP itself, with the exact pendulum dynamics: it is
    /// boxed over the whole period and can move to the toe, or onto a new foot, at once).
    #[serde(default)]
    pub input: PreviewInput,
}

/// What the preview holds constant over each period ([`HorizonConfig::input`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PreviewInput {
    /// The CoM jerk (the paper).
    #[default]
    Jerk,
    /// The CoP.
    Cop,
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
    /// Weight of the mean CoM velocity over the whole preview, per axis (x, y): `w·N·(Δh/(N·T) −
    /// v_ref)²`, `Δh` the CoM displacement over the preview. Unlike `track_velocity` it leaves
    /// the sway of a gait free (a sideways gait must sway against its direction).
    #[serde(default)]
    pub track_mean_velocity: [f64; 2],
    /// How far the CoM position reference of `track_position` may lead (or trail) the CoM, per
    /// axis (m). The reference is the velocity reference integrated over time, so a CoM that
    /// walks slower than commanded falls behind it and `track_position` pulls it on (an integral
    /// action on the mean velocity); the lead bounds that pull after a push. Standing (a zero
    /// velocity reference) the reference is the CoM. 0 (the default): the reference starts at
    /// the CoM every tick (the paper's tracking).
    #[serde(default)]
    pub position_lead_m: [f64; 2],
    /// Regulariser on the squared CoM jerk (with `horizon.input = "jerk"`).
    pub jerk: f64,
    /// Regulariser on the squared change of the CoP from one period to the next, the first
    /// from the measured CoP (with `horizon.input = "cop"`; m⁻²).
    #[serde(default = "default_cop_rate")]
    pub cop_rate: f64,
    /// Linear cost per preview step spent in single support (preference for double support).
    pub single_support: f64,
    /// Linear cost per contact change (lift-off or touchdown): makes millimetre re-placement steps
    /// not worth taking.
    pub step: f64,
    /// Penalty on the terminal DCM condition's slack `σ ≥ 0` per axis (with
    /// `constraints.terminal_dcm`): `w·(σ + σ²)`, σ in metres. The linear part makes it an
    /// exact penalty (the slack stays 0 whenever the condition can hold, for a weight above
    /// its multiplier); the quadratic part gives the slack curvature, which the node solver's
    /// certified bound needs for a variable without an upper bound.
    #[serde(default = "default_slack_weight")]
    pub terminal_dcm_slack: f64,
}

fn default_cop_rate() -> f64 {
    1e-3
}

fn default_slack_weight() -> f64 {
    1e3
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
    /// Stability condition (ours, not in the paper): the capture point (DCM) `ξ = h + ḣ/ω` at
    /// the end of the preview lies inside the last support box, shrunk by
    /// `terminal_dcm_margin_m`, so that no plan leaves the robot uncapturable just past the
    /// horizon. Softened by an exact-penalty slack (`weights.terminal_dcm_slack`): the problem
    /// stays feasible, and a plan that needs the slack reports it (`Plan::terminal_slack`: a
    /// fall is unavoidable within the model). Default on; `false` is the paper's model.
    #[serde(default = "default_true")]
    pub terminal_dcm: bool,
    /// Margin of the terminal DCM condition inside its region (m): the plan's capture point
    /// ends at least this far from the region's edges, so that the robot's deviations from the
    /// plan do not put it past the sole (docs/formulation.md). Must be below half the sole's
    /// width (checked when the controller is built for a robot).
    #[serde(default = "default_terminal_margin")]
    pub terminal_dcm_margin_m: f64,
    /// Where the terminal DCM must lie: `"centre"` (the default: a sole-sized rectangle at the
    /// centre of the last support box, always inside the true support polygon, since the hull
    /// of two soles contains every sole-sized rectangle centred on the segment between them)
    /// or `"box"` (anywhere in the support box, which in double support includes the two
    /// corners of the bounding box where there is no foot).
    #[serde(default)]
    pub terminal_dcm_region: TerminalRegion,
    /// In double support the CoP stays off the two corners of the support box that have no foot
    /// under them, by cuts valid for every stance the limits admit (docs/formulation.md, "Support
    /// cuts"; needs collision avoidance, which bounds the stagger). `false` is the paper's box.
    #[serde(default = "default_true")]
    pub support_cuts: bool,
}

/// Where the terminal DCM condition keeps the capture point ([`ConstraintsConfig::terminal_dcm_region`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminalRegion {
    /// A sole-sized rectangle at the centre of the last support box.
    #[default]
    Centre,
    /// The whole last support box, enlarged by half a sole.
    Box,
}

fn default_terminal_margin() -> f64 {
    0.01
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
    /// Which solver answers the node QPs: `"dual_active_set"` (default: the dense solver
    /// warm-started from the parent node, clarabel as its fallback) or `"clarabel"` (every node
    /// by clarabel, the reference path).
    #[serde(default)]
    pub node_solver: miqp::NodeSolver,
    /// Start each tick's search from the previous tick's tree, shifted by one step, instead of
    /// from the root (needs `warm_start` and binaries on the control grid,
    /// `binary_period_s == period_s`; otherwise ignored). Default on.
    #[serde(default = "default_true")]
    pub reuse_tree: bool,
    /// Threads searching each tick's tree together (1 to 8): the control thread and
    /// `threads − 1` helper threads, started with the controller, which run at the control
    /// thread's real-time priority and on its `runtime.cpu_affinity` CPUs. Default 1.
    #[serde(default = "default_threads")]
    pub threads: usize,
}

fn default_true() -> bool {
    true
}

fn default_threads() -> usize {
    1
}

impl SolverConfig {
    /// The branch-and-bound settings this section asks for (no time limit: the deadline is
    /// passed per solve).
    pub fn settings(&self) -> miqp::Settings {
        miqp::Settings::default()
            .rel_gap(self.rel_gap)
            .abs_gap(self.abs_gap)
            .max_nodes(self.max_nodes)
            .node_solver(self.node_solver)
            .threads(self.threads)
    }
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
    /// The `controller run` process (optional section).
    #[serde(default)]
    pub runtime: RuntimeConfig,
}

impl ControllerConfig {
    /// Loads and checks a controller file (and the files it extends).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_with(path, &[])
    }

    /// Loads a controller file, applies the `controller.` overrides (the others are ignored)
    /// and checks the result.
    pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Self, ConfigError> {
        let mut doc = Document::load(path)?;
        doc.apply(overrides, Role::Controller)?;
        let cfg: ControllerConfig = doc.deserialize()?;
        cfg.check(&doc.checker())?;
        Ok(cfg)
    }

    /// Number of continuous steps per binary period.
    pub fn binary_ratio(&self) -> usize {
        (self.horizon.binary_period_s / self.horizon.period_s).round() as usize
    }

    /// Checks every value; `path` is only used to name the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        self.check(&Checker::new(path))
    }

    /// Checks every value, naming errors through `c`.
    pub fn check(&self, c: &Checker<'_>) -> Result<(), ConfigError> {
        let h = &self.horizon;
        c.positive_at_most("horizon.period_s", h.period_s, MAX_PERIOD_S)?;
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
        let weight = |field: &str, v: f64| c.non_negative_at_most(field, v, MAX_WEIGHT);
        weight("weights.balance", w.balance)?;
        weight("weights.tracking", w.tracking)?;
        for i in 0..2 {
            weight("weights.track_position", w.track_position[i])?;
            weight("weights.track_velocity", w.track_velocity[i])?;
            weight("weights.track_acceleration", w.track_acceleration[i])?;
            weight("weights.track_mean_velocity", w.track_mean_velocity[i])?;
            c.non_negative_at_most("weights.position_lead_m", w.position_lead_m[i], 10.0)?;
        }
        c.positive_at_most("weights.jerk", w.jerk, MAX_WEIGHT)?;
        c.positive_at_most("weights.cop_rate", w.cop_rate, MAX_WEIGHT)?;
        weight("weights.single_support", w.single_support)?;
        weight("weights.step", w.step)?;
        c.positive_at_most(
            "weights.terminal_dcm_slack",
            w.terminal_dcm_slack,
            MAX_WEIGHT,
        )?;
        c.non_negative(
            "constraints.terminal_dcm_margin_m",
            self.constraints.terminal_dcm_margin_m,
        )?;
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
        c.non_negative_at_most("solver.deadline_ms", s.deadline_ms, MAX_DURATION_MS)?;
        if s.max_nodes == 0 {
            return Err(c.err("solver.max_nodes", "must be at least 1".to_string()));
        }
        if !(1..=miqp::MAX_THREADS).contains(&s.threads) {
            return Err(c.err(
                "solver.threads",
                format!("must be 1 to {}, got {}", miqp::MAX_THREADS, s.threads),
            ));
        }
        self.validate_runtime(c)
    }

    fn validate_runtime(&self, c: &Checker<'_>) -> Result<(), ConfigError> {
        let r = &self.runtime;
        if !(0..=98).contains(&r.sched_fifo_priority) {
            return Err(c.err(
                "runtime.sched_fifo_priority",
                format!(
                    "must be 0 (off) or 1 to 98 (the watchdog runs one above), got {}",
                    r.sched_fifo_priority
                ),
            ));
        }
        if r.cpu_affinity.overflow {
            return Err(c.err(
                "runtime.cpu_affinity",
                format!("at most {MAX_AFFINITY_CPUS} CPUs can be given"),
            ));
        }
        if let Some(&bad) = r
            .cpu_affinity
            .as_slice()
            .iter()
            .find(|&&x| !(0..CPU_INDEX_LIMIT).contains(&x))
        {
            return Err(c.err(
                "runtime.cpu_affinity",
                format!(
                    "CPU indices must be between 0 and {}, got {bad}",
                    CPU_INDEX_LIMIT - 1
                ),
            ));
        }
        c.non_negative_at_most(
            "runtime.hard_deadline_ms",
            r.hard_deadline_ms,
            MAX_DURATION_MS,
        )?;
        if r.hard_deadline_ms > 0.0
            && self.solver.deadline_ms > 0.0
            && r.hard_deadline_ms <= self.solver.deadline_ms
        {
            return Err(c.err(
                "runtime.hard_deadline_ms",
                format!(
                    "must exceed solver.deadline_ms = {} (or be 0 = no watchdog), got {}",
                    self.solver.deadline_ms, r.hard_deadline_ms
                ),
            ));
        }
        if r.reset_warm_start_after == 0 {
            return Err(c.err(
                "runtime.reset_warm_start_after",
                "must be at least 1".to_string(),
            ));
        }
        c.positive("runtime.wait_timeout_ms", r.wait_timeout_ms)?;
        if r.wait_timeout_ms > 500.0 {
            return Err(c.err(
                "runtime.wait_timeout_ms",
                format!(
                    "must be at most 500 (shutdown must take under a second), got {}",
                    r.wait_timeout_ms
                ),
            ));
        }
        c.non_negative_at_most("runtime.spin_wait_us", r.spin_wait_us, MAX_SPIN_WAIT_US)?;
        c.positive("runtime.session_timeout_ms", r.session_timeout_ms)?;
        c.positive("runtime.max_time_jump_s", r.max_time_jump_s)?;
        c.positive_at_most(
            "runtime.command_timeout_ms",
            r.command_timeout_ms,
            MAX_COMMAND_TIMEOUT_MS,
        )?;
        c.non_negative_at_most(
            "runtime.stop_timeout_s",
            r.stop_timeout_s,
            MAX_STOP_TIMEOUT_S,
        )?;
        let min_kib = crate::alloc::MIN_POOL_BYTES / 1024;
        if !(min_kib..=4 * 1024 * 1024).contains(&r.alloc_pool_kib) {
            return Err(c.err(
                "runtime.alloc_pool_kib",
                format!(
                    "must be between {min_kib} and {} KiB, got {}",
                    4 * 1024 * 1024,
                    r.alloc_pool_kib
                ),
            ));
        }
        c.non_negative_at_most("runtime.debug_delay_ms", r.debug_delay_ms, MAX_DURATION_MS)?;
        let every_limit = if r.debug_delay_every > 0 {
            r.debug_delay_every
        } else {
            1
        };
        if !(1..=every_limit).contains(&r.debug_delay_burst) {
            return Err(c.err(
                "runtime.debug_delay_burst",
                format!(
                    "must be between 1 and runtime.debug_delay_every = {} (a run of delayed \
                     ticks starts every debug_delay_every ticks; 1 when it is 0), got {}",
                    r.debug_delay_every, r.debug_delay_burst
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
