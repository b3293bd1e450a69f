//! Paths the tests need: the repository root, the shipped config files, and the workspace's
//! executables as the build put them next to the running test.

use std::path::{Path, PathBuf};

/// The repository root (the workspace directory), as this crate was built from it.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shipped `config/` directory.
pub fn config_dir() -> PathBuf {
    repo_root().join("config")
}

/// The shipped robot file, `config/robots/icub.toml`.
pub fn robot_file() -> PathBuf {
    config_dir().join("robots/icub.toml")
}

/// The shipped controller file, `config/controller.toml`.
pub fn controller_file() -> PathBuf {
    config_dir().join("controller.toml")
}

/// A shipped scenario file, `config/scenarios/<name>`.
pub fn scenario_file(name: &str) -> PathBuf {
    config_dir().join("scenarios").join(name)
}

/// The workspace executable `name` (`controller`, `sim-bridge`) of the build that made the
/// running test: `target/<profile>/deps/<test>` → `target/<profile>/<name>`. Panics, saying how
/// to build it, when it is not there. (A test of the package that owns the binary should use
/// `env!("CARGO_BIN_EXE_<name>")` instead: cargo builds it for that test.)
pub fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps/<test>");
    let path = profile_dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: build it first (`cargo build --release -p controller -p sim-bridge`; \
         `cargo nextest run --workspace --release` builds both)",
        path.display()
    );
    path
}
