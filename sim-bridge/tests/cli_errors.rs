//! Bad arguments and bad files on the `sim-bridge` command line, the scenario run and `sweep`:
//! usage errors exit with code 2 and say what is wrong; a file that cannot be used exits with
//! code 1 and names the file and the field; never a panic or a backtrace (RUST_BACKTRACE is set
//! to show one if there were). (Nothing here starts a controller.)

use test_support::process::{assert_no_panic, run_for_errors};
use test_support::{config_dir, robot_file, scenario_file, scratch};

fn bridge(args: &[&str]) -> (Option<i32>, String) {
    run_for_errors(env!("CARGO_BIN_EXE_sim-bridge"), args)
}

#[test]
fn usage_errors_exit_2_and_name_the_argument() {
    let s = scenario_file("push_recovery.toml");
    let s = s.to_str().unwrap();
    let r = robot_file();
    let r = r.to_str().unwrap();
    let c = config_dir().join("controller.toml");
    let c = c.to_str().unwrap();
    let run = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["--scenario", s, "--out", "/nonexistent/o"]
            .iter()
            .map(|x| x.to_string())
            .collect();
        v.extend(extra.iter().map(|x| x.to_string()));
        v
    };
    let sweep = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = [
            "sweep",
            "--robot",
            r,
            "--controller",
            c,
            "--out",
            "/nonexistent/o",
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        v.extend(extra.iter().map(|x| x.to_string()));
        v
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (run(&["--frobnicate"]), "--frobnicate"),
        (run(&["--clock", "sometimes"]), "sometimes"),
        (run(&["--simulator", "gazebo"]), "gazebo"),
        (run(&["--plan-timeout-ms=-1"]), "--plan-timeout-ms"),
        (run(&["--ready-timeout-ms", "soon"]), "--ready-timeout-ms"),
        (run(&["--rt-priority", "100"]), "--rt-priority"),
        (run(&["--set", "=1"]), "--set"),
        (
            run(&["--in-process", "--rt-priority", "10"]),
            "--rt-priority",
        ),
        (sweep(&["--frobnicate"]), "--frobnicate"),
        (sweep(&["--jobs", "0"]), "--jobs"),
        (sweep(&["--jobs", "many"]), "--jobs"),
        (
            sweep(&["--set", "scenario.duration_s=1"]),
            "only controller.… and robot.… can be set",
        ),
        (
            vec!["sweep".into(), "--robot".into(), r.into()],
            "--controller",
        ),
    ];
    for (args, needle) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, err) = bridge(&args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_no_panic(&err);
    }
}

#[test]
fn bad_files_exit_1_and_name_the_file_and_field() {
    let dir = scratch("sb-cli-errors");
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    let missing = dir.join("missing.toml");
    let (code, err) = bridge(&[
        "--scenario",
        missing.to_str().unwrap(),
        "--out",
        out,
        "--in-process",
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("missing.toml") && err.contains("cannot read"),
        "{err}"
    );
    assert_no_panic(&err);
    let push = scenario_file("push_recovery.toml");
    for (line, field, range) in [
        ("duration_s = 1e300", "duration_s", "at most 86400"),
        (
            "[simulator]\nfall_distance_m = nan",
            "simulator.fall_distance_m",
            "positive",
        ),
        (
            "[initial]\ncom_vel = [inf, 0.0]",
            "initial.com_vel",
            "finite",
        ),
    ] {
        let bad = dir.join("bad.toml");
        std::fs::write(
            &bad,
            format!("extends = {:?}\n{line}\n", push.display().to_string()),
        )
        .unwrap();
        let (code, err) = bridge(&[
            "--scenario",
            bad.to_str().unwrap(),
            "--out",
            out,
            "--in-process",
        ]);
        assert_eq!(code, Some(1), "{line}: {err}");
        assert!(
            err.contains("bad.toml")
                && err.contains(&format!("field `{field}`"))
                && err.contains(range),
            "{line}: {err}"
        );
        assert_no_panic(&err);
    }
    let (code, err) = bridge(&[
        "sweep",
        "--robot",
        missing.to_str().unwrap(),
        "--controller",
        config_dir().join("controller.toml").to_str().unwrap(),
        "--out",
        out,
    ]);
    assert!(matches!(code, Some(1) | Some(2)), "{err}");
    assert!(err.contains("missing.toml"), "{err}");
    assert_no_panic(&err);
    assert!(
        !std::path::Path::new(out).exists(),
        "no outputs without a run"
    );
    let _ = std::fs::remove_dir_all(dir);
}
