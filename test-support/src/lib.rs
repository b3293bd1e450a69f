//! Helpers shared by the workspace's tests, written once instead of copied into every test file.
//!
//! - [`paths`]: the repository root, the shipped config files, the workspace's built binaries.
//! - [`config`]: the shipped robot and controller configurations, loaded.
//! - [`scratch`](mod@scratch): a fresh directory per test under the temp dir.
//! - [`ipc`]: iceoryx2 prefixes unique per test, checks that a prefix left nothing behind, and
//!   [`RobotPeer`], the robot side of the co-process contract played by a test.
//! - [`process`]: [`Proc`], a child process that is terminated and reaped when dropped, and
//!   [`output`], a command's exit code and output as text.
//! - [`coprocess`]: `controller run` and `sim-bridge --attach` as the realtime co-process tests
//!   start them, and a run's `summary.json`.
//! - [`states`]: robot states the tests start from.
//! - [`csv`]: the CSV outputs of a run, read by column name.
//! - [`mutate`]: mutated TOML text for the property tests of the file loaders.
//!
//! The crate depends on `controller` and `shared-types`: integration tests (`tests/*.rs`) of any
//! crate may use it, and so may unit tests of crates that `test-support` does not depend on
//! (`sim-bridge`). Unit tests inside `controller` or `shared-types` must not: their types would
//! be another copy of the crate's own.

pub mod config;
pub mod coprocess;
pub mod csv;
pub mod ipc;
pub mod mutate;
pub mod paths;
pub mod process;
pub mod scratch;
pub mod states;

pub use config::{configs, controller, robot};
pub use csv::Csv;
pub use ipc::{assert_no_leftovers, leftovers, unique_prefix, RobotPeer};
pub use paths::{config_dir, controller_file, repo_root, robot_file, scenario_file, workspace_bin};
pub use process::{output, Proc};
pub use scratch::scratch;
pub use states::{feet_side_by_side, pushed, standing};
