//! Bad arguments and bad files on the `controller` command line, every subcommand: usage errors
//! exit with code 2 and say what is wrong; a file that cannot be used exits with code 1 and names
//! the file and the field; never a panic or a backtrace (RUST_BACKTRACE is set to show one if
//! there were).

use test_support::process::{assert_no_panic, run_for_errors};
use test_support::{config_dir, robot_file, scratch};

fn controller(args: &[&str]) -> (Option<i32>, String) {
    run_for_errors(env!("CARGO_BIN_EXE_controller"), args)
}

#[test]
fn usage_errors_exit_2_and_name_the_argument() {
    let cases: &[(&[&str], &str)] = &[
        (&["--frobnicate"], "--frobnicate"),
        (&["run", "--frobnicate"], "--frobnicate"),
        (&["solve", "x.json", "--frobnicate"], "--frobnicate"),
        (&["bench", "d", "--frobnicate"], "--frobnicate"),
        (&["solve"], "FILE.json"),
        (&["bench"], "DIR"),
        (&["solve", "x.json", "--rel-gap=-1"], "--rel-gap"),
        (&["solve", "x.json", "--rel-gap", "nan"], "--rel-gap"),
        (&["solve", "x.json", "--abs-gap", "inf"], "--abs-gap"),
        (&["solve", "x.json", "--max-nodes", "0"], "--max-nodes"),
        (&["solve", "x.json", "--max-nodes=-3"], "--max-nodes"),
        (
            &["solve", "x.json", "--time-limit-ms", "0"],
            "--time-limit-ms",
        ),
        (
            &["solve", "x.json", "--time-limit-ms", "1e300"],
            "at most 3600000",
        ),
        (&["bench", "d", "--threads", "0"], "--threads"),
        (&["bench", "d", "--set", "robot.mass_kg=1"], "no robot file"),
        (
            &["run", "--set", "controller.solver.threads"],
            "role.key=value",
        ),
        (
            &["run", "--set", "scenario.duration_s=1"],
            "no scenario file",
        ),
        (&["run", "--config"], "--config"),
    ];
    for (args, needle) in cases {
        let (code, err) = controller(args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_no_panic(&err);
    }
}

#[test]
fn bad_files_exit_1_and_name_the_file_and_field() {
    let dir = scratch("cli-errors");
    let missing = dir.join("missing.toml");
    let robot = robot_file();
    let (code, err) = controller(&[
        "run",
        "--config",
        missing.to_str().unwrap(),
        "--robot",
        robot.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("missing.toml") && err.contains("cannot read"),
        "{err}"
    );
    assert_no_panic(&err);
    // A value out of range, given by a file that extends the shipped one.
    let bad = dir.join("bad.toml");
    let base = config_dir().join("controller.toml");
    std::fs::write(
        &bad,
        format!(
            "extends = {:?}\n[solver]\ndeadline_ms = 1e300\n",
            base.display().to_string()
        ),
    )
    .unwrap();
    let (code, err) = controller(&[
        "run",
        "--config",
        bad.to_str().unwrap(),
        "--robot",
        robot.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("solver.deadline_ms") && err.contains("3.6e6"),
        "{err}"
    );
    assert_no_panic(&err);
    // A robot the controller file does not fit: both files named.
    let (code, err) = controller(&[
        "run",
        "--robot",
        robot.to_str().unwrap(),
        "--config",
        base.to_str().unwrap(),
        "--set",
        "controller.constraints.terminal_dcm_margin_m=0.2",
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("constraints.terminal_dcm_margin_m") && err.contains("icub.toml"),
        "{err}"
    );
    assert_no_panic(&err);
    let (code, err) = controller(&[
        "bench",
        dir.join("none").to_str().unwrap(),
        "--config",
        base.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("none"), "{err}");
    assert_no_panic(&err);
    let _ = std::fs::remove_dir_all(dir);
}
