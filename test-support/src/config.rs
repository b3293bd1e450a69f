//! The shipped robot and controller configurations, loaded (a test that needs other values
//! changes the loaded ones, or passes `--set` to a command).

use controller::config::{ControllerConfig, RobotConfig};

use crate::paths::{controller_file, robot_file};

/// The shipped robot, `config/robots/icub.toml`.
pub fn robot() -> RobotConfig {
    RobotConfig::load(&robot_file()).unwrap()
}

/// The shipped controller settings, `config/controller.toml`.
pub fn controller() -> ControllerConfig {
    ControllerConfig::load(&controller_file()).unwrap()
}

/// The shipped robot and controller settings.
pub fn configs() -> (RobotConfig, ControllerConfig) {
    (robot(), controller())
}
