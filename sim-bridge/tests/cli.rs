//! The `sim-bridge` command line: usage errors, missing controller binary, modes that exclude
//! each other. (Being an integration test of this package, it also makes `cargo test` and
//! `cargo nextest run --workspace` build the `sim-bridge` executable, which the cross-process
//! tests in `tests/tests/coprocess.rs` run.)

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use test_support::{assert_no_leftovers, scenario_file, unique_prefix};

fn bridge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sim-bridge"))
        .args(args)
        .output()
        .expect("sim-bridge runs")
}

fn scenario() -> PathBuf {
    scenario_file("push_recovery.toml")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn help_and_usage_errors() {
    let o = bridge(&["--help"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for flag in [
        "--attach",
        "--in-process",
        "--ipc-prefix",
        "--plan-timeout-ms",
    ] {
        assert!(text.contains(flag), "--help does not mention {flag}");
    }
    let o = bridge(&["--scenario", "x.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--out"), "{}", stderr(&o));
    let s = scenario();
    let s = s.to_str().unwrap();
    let o = bridge(&["--scenario", s, "--out", "o", "--attach", "--in-process"]);
    assert_eq!(o.status.code(), Some(2));
    let o = bridge(&[
        "--scenario",
        s,
        "--out",
        "o",
        "--in-process",
        "--clock",
        "realtime",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("realtime"), "{}", stderr(&o));
}

#[test]
fn version_suggestions_and_bad_sets() {
    let o = bridge(&["--version"]);
    assert!(o.status.success());
    let v = String::from_utf8_lossy(&o.stdout);
    assert!(
        v.starts_with("sim-bridge ") && v.contains("(commit "),
        "{v}"
    );
    let s = scenario();
    let s = s.to_str().unwrap();
    let o = bridge(&["--scenario", s, "--out", "o", "--in-proces"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("'--in-process'"), "{}", stderr(&o));
    let out = std::env::temp_dir().join(format!("sb-cli-set-{}", std::process::id()));
    let out = out.to_str().unwrap();
    for (set, code, needle) in [
        ("duration_s=3", 2, "`duration_s` names no role"),
        ("scenario.duraton_s=3", 1, "unknown field `duraton_s`"),
        ("controller.solver.threads=\"two\"", 1, "solver.threads"),
        ("robot.limits.max_step_length_m=-1.0", 1, "icub.toml"),
    ] {
        let o = bridge(&["--scenario", s, "--out", out, "--in-process", "--set", set]);
        assert_eq!(o.status.code(), Some(code), "{set}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(needle) && e.contains(set), "{set}: {e}");
    }
    assert!(!Path::new(out).exists(), "no outputs without a run");
}

#[test]
fn a_missing_controller_binary_is_named() {
    let out = std::env::temp_dir().join(format!("sb-cli-{}", std::process::id()));
    let child = Command::new(env!("CARGO_BIN_EXE_sim-bridge"))
        .args([
            "--scenario",
            scenario().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--controller-bin",
            "/nonexistent/controller",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sim-bridge runs");
    // The bridge's own fresh prefix starts with `mw<its pid>_`.
    let prefix = format!("mw{}_", child.id());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("/nonexistent/controller") && e.contains("--in-process"),
        "{e}"
    );
    assert!(!out.exists(), "no outputs without a run");
    assert_no_leftovers(&prefix);
}

#[test]
fn attach_without_a_controller_times_out_clearly() {
    let out = std::env::temp_dir().join(format!("sb-cli-attach-{}", std::process::id()));
    let prefix = unique_prefix("sbcli");
    let o = bridge(&[
        "--scenario",
        scenario().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--attach",
        "--ipc-prefix",
        &prefix,
        "--ready-timeout-ms",
        "300",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("not ready after 300 ms") && e.contains(&prefix),
        "{e}"
    );
    assert_no_leftovers(&prefix);
}
