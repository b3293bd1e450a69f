//! The checks of a controller file that depend on the robot it drives: the phase windows of the
//! robot's limits must fit the contact history the controller keeps, and the terminal DCM
//! margin must leave room on the robot's sole. An error names the controller file (or the
//! `--set` argument), the field, and the robot file the other value came from.

use std::path::Path;

use super::{Checker, ConfigError, ControllerConfig, Document, Override, RobotConfig, Role};
use crate::mpc::HISTORY_LEN;

/// The longest window (in control periods of `period` s, with 2 to spare) that the controller
/// looks back through the contact history for `robot`: the shortest single and double support,
/// and a swing across the longest step at the swing speed.
pub fn history_window(robot: &RobotConfig, period: f64) -> usize {
    let l = &robot.limits;
    let span = l.max_step_length_m.max(l.max_step_width_m);
    let periods = [
        l.min_single_support_s / period,
        l.min_double_support_s / period,
        2.0 * span / (l.max_swing_velocity_mps * period),
    ]
    .into_iter()
    .fold(0.0f64, f64::max)
    .ceil();
    // `as` saturates (a period far too short gives usize::MAX, refused below).
    (periods as usize).saturating_add(2)
}

impl ControllerConfig {
    /// Loads a controller file for `robot` (read from `robot_file`): [`ControllerConfig::load_with`],
    /// then [`ControllerConfig::check_for_robot`].
    pub fn load_for_robot(
        path: &Path,
        overrides: &[Override],
        robot: &RobotConfig,
        robot_file: &Path,
    ) -> Result<Self, ConfigError> {
        let mut doc = Document::load(path)?;
        doc.apply(overrides, Role::Controller)?;
        let cfg: ControllerConfig = doc.deserialize()?;
        let c = doc.checker();
        cfg.check(&c)?;
        cfg.check_for_robot(robot, robot_file, &c)?;
        Ok(cfg)
    }

    /// The checks that depend on `robot` (read from `robot_file`, named in the messages).
    pub fn check_for_robot(
        &self,
        robot: &RobotConfig,
        robot_file: &Path,
        c: &Checker<'_>,
    ) -> Result<(), ConfigError> {
        let period = self.horizon.period_s;
        let window = history_window(robot, period);
        if window >= HISTORY_LEN {
            return Err(c.err(
                "horizon.period_s",
                format!(
                    "{period} s is too short for the limits of {}: their longest phase \
                     (limits.min_single_support_s, limits.min_double_support_s, a step at \
                     limits.max_swing_velocity_mps) spans {window} control periods, at most {} \
                     fit the contact history",
                    robot_file.display(),
                    HISTORY_LEN - 1
                ),
            ));
        }
        let half = 0.5 * robot.foot.length_m.min(robot.foot.width_m);
        let margin = self.constraints.terminal_dcm_margin_m;
        if self.constraints.terminal_dcm && margin >= half {
            return Err(c.err(
                "constraints.terminal_dcm_margin_m",
                format!(
                    "must be below half the smaller side of the sole of {} ({half} m), got \
                     {margin}",
                    robot_file.display()
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config")
    }

    fn sets(v: &[&str]) -> Vec<Override> {
        v.iter().map(|s| s.parse().unwrap()).collect()
    }

    #[test]
    fn the_pair_is_checked_with_both_files_named() {
        let robot_file = dir().join("robots/icub.toml");
        let robot = RobotConfig::load(&robot_file).unwrap();
        let path = dir().join("controller.toml");
        let load =
            |s: &[&str]| ControllerConfig::load_for_robot(&path, &sets(s), &robot, &robot_file);
        load(&[]).unwrap();
        let err = load(&["controller.constraints.terminal_dcm_margin_m=0.05"]).unwrap_err();
        let shown = err.to_string();
        assert_eq!(err.field, "constraints.terminal_dcm_margin_m", "{shown}");
        assert!(
            shown.contains("controller.toml")
                && shown.contains("icub.toml")
                && shown.contains("got 0.05"),
            "{shown}"
        );
        // 0.005 s periods: a swing across 0.3 m at 0.8 m/s spans 150 of them.
        let err = load(&[
            "controller.horizon.period_s=0.005",
            "controller.horizon.binary_period_s=0.005",
        ])
        .unwrap_err();
        assert_eq!(err.field, "horizon.period_s", "{err}");
        assert!(err.to_string().contains("icub.toml"), "{err}");
        assert_eq!(history_window(&robot, 1e-300), usize::MAX);
    }
}
