//! The paper's scenarios end to end: the real controller (in-process, lockstep) against the
//! simulator, judged on what the robot did (summary.json and log.csv of each run).

use std::path::{Path, PathBuf};

use sim_bridge::in_process::InProcess;
use sim_bridge::{run_scenario, Scenario, Summary};
use test_support::{robot_file, scenario_file, scratch, Csv};

fn run(scenario: &Scenario, name: &str) -> (Summary, Vec<LogRow>, PathBuf) {
    let mut source = InProcess::new(&scenario.robot, &scenario.controller, None).unwrap();
    let dir = scratch(name);
    let summary = run_scenario(scenario, &mut source, &dir).unwrap();
    let log = read_log(&dir.join("log.csv"));
    (summary, log, dir)
}

fn load(file: &str) -> Scenario {
    Scenario::load(&scenario_file(file)).unwrap()
}

/// The columns of log.csv the tests look at.
struct LogRow {
    t: f64,
    com_v: [f64; 2],
}

fn read_log(path: &Path) -> Vec<LogRow> {
    Csv::read(path)
        .rows()
        .map(|r| LogRow {
            t: r.get("t"),
            com_v: [r.get("com_vx"), r.get("com_vy")],
        })
        .collect()
}

#[test]
fn push_recovery_steps_then_stands_still() {
    let sc = load("push_recovery.toml");
    let (s, log, dir) = run(&sc, "push");
    assert!(!s.fell, "fell at {:?}", s.fall_time_s);
    assert!(
        s.steps >= 1,
        "the push must trigger a step: {:?}",
        s.footsteps
    );
    let end = sc.duration_s;
    for f in &s.footsteps {
        assert!(
            f.t <= end - 2.0 + 1e-9,
            "a step at t = {} is inside the last 2 s",
            f.t
        );
    }
    for r in log.iter().filter(|r| r.t >= end - 1.0) {
        let speed = (r.com_v[0].powi(2) + r.com_v[1].powi(2)).sqrt();
        assert!(speed < 0.05, "CoM speed {speed} at t = {}", r.t);
    }
    assert_eq!(s.optimal_ticks, s.ticks, "every tick certified optimal");
    for f in ["summary.json", "log.csv", "top_view.png", "timeseries.png"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn walking_tracks_the_reference_with_alternating_steps() {
    let sc = load("walk_forward.toml");
    let sep = sc.robot.limits.min_lateral_separation_m;
    let (s, _log, dir) = run(&sc, "walk");
    assert!(!s.fell, "fell at {:?}", s.fall_time_s);
    let [vx, vy] = s.com_velocity_mean;
    assert!((vx - 0.20).abs() <= 0.02, "mean forward velocity {vx}");
    assert!(vy.abs() < 0.02, "mean lateral velocity {vy}");
    assert!(s.steps >= 4, "too few steps: {}", s.steps);
    for w in s.footsteps.windows(2) {
        assert_ne!(w[0].foot, w[1].foot, "same foot twice: {:?}", s.footsteps);
    }
    let closest = s
        .min_lateral_separation_m
        .expect("double support was observed");
    assert!(
        closest >= sep - 1e-6,
        "feet {closest} apart, less than {sep}"
    );
    assert!(!s.feet_crossed);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_push_far_beyond_recovery_makes_the_robot_fall() {
    let mut sc = load("push_recovery.toml");
    sc.duration_s = 3.0;
    sc.pushes[0].force_n = [600.0, 0.0];
    let (s, _log, dir) = run(&sc, "far-push");
    assert!(s.fell, "a 60 N·s push must not be recoverable");
    let t = s.fall_time_s.expect("fall time");
    assert!(t > 1.0 && t < 3.0, "fell at {t}");
    let _ = std::fs::remove_dir_all(dir);
}

/// Bad values in files that extend the shipped ones are reported with the file that holds
/// them and the field.
#[test]
fn bad_scenario_files_name_the_file_and_field() {
    let dir = scratch("bad-files");
    let extends = |path: &Path| format!("extends = {:?}\n", path.display().to_string());
    let push = scenario_file("push_recovery.toml");
    let cases = [
        ("duration_s = -1.0", "duration_s"),
        ("nmae = \"x\"", "nmae"),
        ("clock = \"sometimes\"", "clock"),
    ];
    for (line, field) in cases {
        let path = dir.join(format!("{field}.toml"));
        std::fs::write(&path, format!("{}{line}\n", extends(&push))).unwrap();
        let err = Scenario::load(&path).expect_err(field).to_string();
        assert!(err.contains(&path.display().to_string()), "{err}");
        assert!(err.contains(field), "{err}");
    }
    // A bad robot file is reported with the robot file's name and field; the scenario names it
    // relative to its own directory.
    let robot = robot_file();
    std::fs::write(
        dir.join("robot.toml"),
        format!("{}mass_kg = -33.0\n", extends(&robot)),
    )
    .unwrap();
    let path = dir.join("scenario.toml");
    std::fs::write(&path, format!("{}robot = \"robot.toml\"\n", extends(&push))).unwrap();
    let err = Scenario::load(&path).expect_err("bad robot").to_string();
    assert!(
        err.contains(&dir.join("robot.toml").display().to_string()) && err.contains("mass_kg"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}
