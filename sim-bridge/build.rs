//! Build script: the git commit for `--version` (the same script as the controller's).

include!("../controller/build_git.rs");
