//! `sim-bridge sweep --quick` end to end: the real executable runs the reduced sweep into a
//! scratch directory, and its outputs are checked (docs/robustness.md, docs/outputs.md).
//!
//! The executable is taken from the directory of this test's own build
//! (`target/<profile>/deps/sweep-…` → `target/<profile>/sim-bridge`); `cargo nextest run
//! --workspace --release` builds it.

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use test_support::{controller_file, output, robot_file, scratch, workspace_bin};

fn run_sweep(out: &Path, extra: &[&str]) -> (Option<i32>, String, String) {
    let (robot, controller) = (robot_file(), controller_file());
    // From the scratch directory: the files lie outside it, so the metadata names them by file
    // name.
    output(
        Command::new(workspace_bin("sim-bridge"))
            .current_dir(out.parent().unwrap())
            .arg("sweep")
            .args(["--robot", robot.to_str().unwrap()])
            .args(["--controller", controller.to_str().unwrap()])
            .args(["--out", out.to_str().unwrap()])
            .args(extra),
    )
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"))
}

/// A push case of the quick sweep: its bounds, its search and every probe.
fn check_push_case(c: &Value, angle: f64) {
    let name = c["name"].as_str().unwrap();
    assert_eq!(num(&c["angle_deg"], "angle_deg"), angle, "{name}");
    assert!(c["error"].is_null(), "{name}: {}", c["error"]);
    let bound = c["bound_n"].as_array().unwrap();
    let (unlimited, grid) = (num(&bound[0], "bound"), num(&bound[1], "bound"));
    assert!(unlimited >= grid && grid > 0.0, "{name}: bounds {bound:?}");
    let s = &c["search"];
    let best = num(&s["max_recovered_n"], "max_recovered_n");
    let probes = s["probes"].as_array().unwrap();
    assert!(
        (2..=4).contains(&probes.len()),
        "{name}: the quick search runs the bracket and at most 3 bisections: {probes:?}"
    );
    for p in probes {
        let f = num(&p["force_n"], "force_n");
        assert!(
            f > 0.0 && f <= 1.5 * unlimited + 1e-9,
            "{name}: probe at {f} N"
        );
        let (fell, recovered) = (
            p["fell"].as_bool().unwrap(),
            p["recovered"].as_bool().unwrap(),
        );
        assert!(!(fell && recovered), "{name}: {p}");
        assert_eq!(fell, !p["fall_time_s"].is_null(), "{name}: {p}");
        if recovered {
            assert!(
                f <= best,
                "{name}: {f} N recovered above the result {best} N"
            );
        }
    }
    if let Some(fail) = s["first_failure_n"].as_f64() {
        assert!(fail > best, "{name}: fails at {fail} N, below {best} N");
    }
    let ratio = num(&c["ratio"][0], "ratio");
    assert!(
        (ratio - best / unlimited).abs() < 1e-9,
        "{name}: ratio {ratio}"
    );
}

#[test]
fn the_quick_sweep_writes_its_outputs() {
    let dir = scratch("quick-sweep");
    let out = dir.join("out");
    let (code, stdout, stderr) = run_sweep(&out, &["--quick"]);
    assert_eq!(code, Some(0), "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(stdout.contains("Pushes from standstill"), "{stdout}");
    let text = std::fs::read_to_string(out.join("sweep.json")).expect("sweep.json");
    let v: Value = serde_json::from_str(&text).expect("sweep.json parses");
    assert_eq!(v["format"], "miqp-sweep/1");
    assert_eq!(v["settings"]["quick"], true);
    assert_eq!(v["run_errors"], 0);
    let meta = &v["meta"];
    assert!(!meta["commit"].as_str().unwrap().is_empty());
    assert!(meta["cpus"].as_u64().unwrap() >= 1 && meta["threads"] == 1);
    assert_eq!(
        meta["robot"], "icub.toml",
        "outside the working directory: the file name"
    );

    let standstill = v["standstill"].as_array().unwrap();
    assert_eq!(standstill.len(), 2, "forward and left");
    check_push_case(&standstill[0], 0.0);
    check_push_case(&standstill[1], 90.0);
    // The bound forward: the hand-computed values of the iCub-like robot.
    let fwd = v["bounds"]
        .as_array()
        .unwrap()
        .iter()
        .find(|b| b["angle_deg"] == 0.0)
        .expect("a bound forward");
    for (got, want) in [
        (&fwd["zero_step_n"], 68.2),
        (&fwd["unlimited"]["one_step_n"], 140.1),
        (&fwd["grid"]["one_step_n"], 114.9),
        (&fwd["unlimited"]["infinite_n"], 148.0),
        (&fwd["grid"]["infinite_n"], 117.9),
    ] {
        assert!(
            (num(got, "bound") - want).abs() <= 0.5,
            "{got} N, not {want} N"
        );
    }
    assert!(v["walking_pushes"].as_array().unwrap().is_empty());
    let walking = v["walking"].as_array().unwrap();
    assert_eq!(walking.len(), 1);
    assert_eq!(walking[0]["name"], "walk_090deg");
    assert!(walking[0]["result"]["ticks"].as_u64().unwrap() > 0);

    let txt = std::fs::read_to_string(out.join("sweep.txt")).unwrap();
    assert!(stdout.contains(&txt), "sweep.txt is the printed table");
    let png = std::fs::read(out.join("polar.png")).expect("polar.png");
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "{} bytes",
        png.len()
    );
    assert!(
        !out.join("runs").exists(),
        "runs are kept only with --keep-runs"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn sweep_usage_errors_and_a_bad_robot() {
    let dir = scratch("sweep-usage");
    let out = dir.join("out");
    let out_s = out.to_str().unwrap();
    for extra in [
        &["--jobs", "0"][..],
        &["--set", "scenario.duration_s=3"],
        &["--scenario", "x.toml"],
    ] {
        let (code, _, stderr) = run_sweep(&out, extra);
        assert_eq!(code, Some(2), "{extra:?}: {stderr}");
    }
    let bin = workspace_bin("sim-bridge");
    let (code, _, stderr) = output(Command::new(&bin).args(["sweep", "--out", out_s]));
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("--robot"), "{stderr}");
    let (code, _, stderr) =
        output(Command::new(&bin).args(["--scenario", "s.toml", "--out", out_s, "sweep"]));
    assert_eq!(
        code,
        Some(2),
        "a scenario run and a sweep at once: {stderr}"
    );
    let (code, _, stderr) = run_sweep(&out, &["--set", "robot.mass_kg=-1.0"]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("mass_kg"), "{stderr}");
    assert!(!out.join("sweep.json").exists());
    let _ = std::fs::remove_dir_all(dir);
}
