//! Build script: records the git commit the binaries are built from, for `--version`
//! (`build_git.rs`, shared with `sim-bridge/build.rs`).

include!("build_git.rs");
