//! The two processes of a realtime co-process test, started as the tests of peer crashes and of
//! live commands start them: `controller run` on the shipped realtime controller file and
//! `sim-bridge --attach` in realtime, each under the test's `--ipc-prefix`, logging at `info` to
//! a file of the test's.

use std::path::Path;
use std::process::{Command, Stdio};

use crate::{config_dir, robot_file, workspace_bin, Proc};

/// `controller run` on `config/controller_realtime.toml` and the shipped robot under `prefix`
/// (memory not locked: tests run unprivileged), with the `--set` overrides `sets`
/// (`controller.…=…`), its stderr in `log`.
pub fn realtime_controller(prefix: &str, sets: &[&str], log: &Path) -> Proc {
    Proc::spawn(
        "controller",
        Command::new(workspace_bin("controller"))
            .arg("run")
            .arg("--config")
            .arg(config_dir().join("controller_realtime.toml"))
            .arg("--robot")
            .arg(robot_file())
            .args(["--ipc-prefix", prefix])
            .args(["--set", "controller.runtime.mlockall=false"])
            .args(sets.iter().flat_map(|s| ["--set", *s]))
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap()),
    )
}

/// `sim-bridge --attach --clock realtime` under `prefix` on `scenario` for `duration_s`, its
/// outputs in `out`, its stderr in `log`.
pub fn attached_bridge(
    prefix: &str,
    scenario: &Path,
    duration_s: f64,
    out: &Path,
    log: &Path,
) -> Proc {
    Proc::spawn(
        "sim-bridge",
        Command::new(workspace_bin("sim-bridge"))
            .arg("--scenario")
            .arg(scenario)
            .arg("--out")
            .arg(out)
            .args(["--attach", "--clock", "realtime", "--ipc-prefix", prefix])
            .args(["--set", &format!("scenario.duration_s={duration_s:?}")])
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap()),
    )
}

/// The `summary.json` of a run written to `out` (panics with the path when it is missing or no
/// JSON: the test's run did not finish).
pub fn summary(out: &Path) -> serde_json::Value {
    let path = out.join("summary.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}
