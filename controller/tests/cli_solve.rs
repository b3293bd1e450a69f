//! `controller solve FILE.json` on a tick of our own walking MIQP (as `--dump-miqp` writes it),
//! and its errors on bad input.

use std::path::Path;
use std::process::Command;

use controller::mpc::Mpc;
use shared_types::{Plan, PlanStatus};
use test_support::{configs, output, pushed, scratch};

fn solve_cli(file: &Path) -> (i32, String, String) {
    let (code, stdout, stderr) = output(
        Command::new(env!("CARGO_BIN_EXE_controller"))
            .arg("solve")
            .arg(file),
    );
    (code.unwrap_or(-1), stdout, stderr)
}

#[test]
fn a_dumped_tick_solves_to_the_same_optimum() {
    let (robot, cfg) = configs();
    let mut mpc = Mpc::new(&robot, &cfg).unwrap();
    let dir = scratch("dump");
    mpc.set_dump_dir(Some(&dir)).unwrap();
    // Just after a forward push: the optimum takes a step.
    let state = pushed(robot.com_height_m);
    let mut plan = Plan::default();
    mpc.tick(&state, &mut plan).unwrap();
    assert_eq!(plan.status, PlanStatus::Optimal);
    assert!(plan.footstep_count >= 1, "a step was expected");
    let file = dir.join("tick_00000.json");
    let (code, stdout, stderr) = solve_cli(&file);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["status"], "optimal", "{stdout}");
    let obj = v["objective"].as_f64().unwrap();
    // Both are certified to the default 1e-4 relative gap.
    let tol = 2e-4 * obj.abs().max(plan.objective.abs()) + 1e-6;
    assert!(
        (obj - plan.objective).abs() <= tol,
        "cli {obj} vs in-process {}",
        plan.objective
    );
    assert!(v["nodes"].as_u64().is_some() && v["solve_time_us"].as_u64().is_some());
    assert_eq!(v["x"].as_array().unwrap().len(), mpc.model().layout().n);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_instance_files_are_reported_with_the_field() {
    let dir = scratch("bad");
    let file = dir.join("broken.json");
    std::fs::write(
        &file,
        r#"{"format": "miqp-instance/1", "name": "x", "n": 2, "m": 1,
            "P": {"rows": [0], "cols": [0], "vals": [1.0]}, "q": [0.0, 0.0], "r": 0.0,
            "A": {"rows": [3], "cols": [0], "vals": [1.0]},
            "lower": [0.0], "upper": [1.0], "var_lower": [null, 0], "var_upper": [null, 1],
            "binary": [1]}"#,
    )
    .unwrap();
    let (code, _out, err) = solve_cli(&file);
    assert_eq!(code, 1);
    assert!(
        err.contains("broken.json") && err.contains("A.rows"),
        "{err}"
    );
    let (code, _out, err) = solve_cli(&dir.join("missing.json"));
    assert_eq!(code, 1);
    assert!(err.contains("missing.json"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_controller"))
        .args(["solve", "--time-limit-ms", "soon"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--time-limit-ms"));
    let _ = std::fs::remove_dir_all(dir);
}

fn controller(args: &[&str]) -> (Option<i32>, String, String) {
    output(Command::new(env!("CARGO_BIN_EXE_controller")).args(args))
}

#[test]
fn version_help_and_suggestions() {
    let (code, out, _) = controller(&["--version"]);
    assert_eq!(code, Some(0));
    assert!(
        out.starts_with("controller ") && out.contains("(commit "),
        "{out}"
    );
    let (code, out, _) = controller(&["solve", "--help"]);
    assert_eq!(code, Some(0));
    for flag in ["--time-limit-ms", "--rel-gap", "--abs-gap", "--max-nodes"] {
        assert!(
            out.contains(flag),
            "solve --help does not mention {flag}:\n{out}"
        );
    }
    let (code, out, _) = controller(&["run", "--help"]);
    assert_eq!(code, Some(0));
    assert!(
        out.contains("--set") && out.contains("working directory"),
        "{out}"
    );
    let (code, _, err) = controller(&["solve", "x.json", "--rel-gpa", "1e-3"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("'--rel-gap'"), "no suggestion: {err}");
    let (code, _, err) = controller(&["bnch"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("'bench'"), "no suggestion: {err}");
    let (code, _, err) = controller(&["run", "--set", "scenario.duration_s=3"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("no scenario file"), "{err}");
}
