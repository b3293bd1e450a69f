//! `controller bench DIR...` on dump directories made here: three ticks of our walking MIQP
//! dumped by the MPC (with their warm starts) and a hand-written toy instance; and its errors on
//! bad input.

use std::path::Path;
use std::process::Command;

use controller::mpc::Mpc;
use miqp::instance;
use shared_types::{Plan, PlanStatus, RobotState};
use test_support::{configs, feet_side_by_side, output, repo_root, scratch};

/// `controller bench ARGS` from the repository root (where the default `--config` is).
fn bench(args: &[&Path]) -> (i32, String, String) {
    let (code, stdout, stderr) = output(
        Command::new(env!("CARGO_BIN_EXE_controller"))
            .current_dir(repo_root())
            .arg("bench")
            .args(args),
    );
    (code.unwrap_or(-1), stdout, stderr)
}

/// Pick one level of three (see `miqp/tests/instance_files.rs`): optimum b1 = 1, y = 2, objective 0.26;
/// the warm start offers the worst level first, then the best.
const TOY: &str = r#"{
  "format": "miqp-instance/1", "name": "pick-a-level", "n": 4, "m": 3,
  "P": {"rows": [3], "cols": [3], "vals": [2.0]},
  "q": [0.0, 0.1, 0.0, -4.8], "r": 5.76,
  "A": {"rows": [0, 0, 0, 1, 1, 1, 1, 2, 2], "cols": [0, 1, 2, 3, 0, 1, 2, 0, 3],
        "vals": [1, 1, 1, 1, -1, -2, -3, 1, 1]},
  "lower": [1, 0, null], "upper": [1, 0, 10],
  "var_lower": [0, 0, 0, null], "var_upper": [1, 1, 1, null],
  "binary": [0, 1, 2],
  "warm_start": [[1, 0, 0, 1], [0, 1, 0, 2]]
}"#;

/// Three ticks of a slow forward drift, each dumped with the candidates its solve was given.
fn dump_walk(dir: &Path) {
    let (robot, cfg) = configs();
    let mut mpc = Mpc::new(&robot, &cfg).unwrap();
    mpc.set_dump_dir(Some(dir)).unwrap();
    for k in 0..3 {
        let t = 0.1 * f64::from(k);
        let state = RobotState {
            seq: u64::from(k as u32),
            t,
            com_height: robot.com_height_m,
            com_pos: [0.03 * t, 0.0],
            com_vel: [0.03, 0.0],
            feet: feet_side_by_side(),
            ..RobotState::default()
        };
        let mut plan = Plan::default();
        mpc.tick(&state, &mut plan).unwrap();
        assert_eq!(plan.status, PlanStatus::Optimal, "tick {k}");
    }
    let n = mpc.model().layout().n;
    // Tick 0 has only "stay"; then the last solution shifted comes first.
    for (k, expected) in [(0, 1), (1, 2), (2, 2)] {
        let inst = instance::read(dir.join(format!("tick_{k:05}.json"))).unwrap();
        assert_eq!(inst.warm_start.len(), expected, "tick {k}");
        assert!(inst.warm_start.iter().all(|x| x.len() == n));
    }
}

/// Every string in `v` (keys included) that starts with `/`.
fn absolute_strings(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) if s.starts_with('/') => out.push(s.clone()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| absolute_strings(x, out)),
        serde_json::Value::Object(o) => {
            for (k, x) in o {
                if k.starts_with('/') {
                    out.push(k.clone());
                }
                absolute_strings(x, out);
            }
        }
        _ => {}
    }
}

#[test]
fn bench_prints_a_row_per_scenario_and_writes_json() {
    let root = scratch("ok");
    let walk = root.join("walk");
    let toy = root.join("toy");
    std::fs::create_dir_all(&walk).unwrap();
    std::fs::create_dir_all(&toy).unwrap();
    dump_walk(&walk);
    std::fs::write(toy.join("tick_00000.json"), TOY).unwrap();
    std::fs::write(toy.join("tick_00001.json"), TOY).unwrap();
    std::fs::write(toy.join("notes.txt"), "not an instance").unwrap();
    let json = root.join("bench.json");

    let (code, stdout, stderr) = bench(&[
        &walk,
        &toy,
        Path::new("--json"),
        &json,
        Path::new("--threads"),
        Path::new("1"),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains(", 1 thread, no deadline"), "{stdout}");
    // A piped stderr gets no progress line: only a line per scenario started and done.
    assert!(
        !stderr.contains('\r') && !stderr.contains('\x1b'),
        "{stderr:?}"
    );
    assert_eq!(stderr.lines().count(), 4, "{stderr}");
    assert!(stderr.lines().all(|l| l.starts_with("bench: ")), "{stderr}");
    let row = |scenario: &str, mode: &str| {
        stdout.lines().any(|l| {
            let mut w = l.split_whitespace();
            w.next() == Some(scenario) && w.next() == Some(mode)
        })
    };
    for scenario in ["walk", "toy", "(all)"] {
        for mode in ["cold", "warm"] {
            assert!(row(scenario, mode), "no row {scenario} {mode}:\n{stdout}");
        }
    }
    assert!(stdout.contains("disagreements: 0 of 5"), "{stdout}");
    assert!(
        stdout.contains("mean warm nodes / mean cold nodes"),
        "{stdout}"
    );

    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["format"], "miqp-bench/2");
    let meta = &v["meta"];
    for key in ["commit", "date", "cpu_model"] {
        assert!(
            meta[key].as_str().is_some_and(|s| !s.is_empty()),
            "meta.{key}: {meta}"
        );
    }
    assert!(meta["dirty"].is_boolean(), "{meta}");
    assert!(meta["cpus"].as_u64().is_some_and(|n| n >= 1), "{meta}");
    assert_eq!(meta["threads"], 1);
    assert_eq!(v["config"], "config/controller.toml");
    // The dumps were given as absolute paths: none of them (nor any other machine path) is in
    // the file.
    let mut absolute = Vec::new();
    absolute_strings(&v, &mut absolute);
    assert!(
        absolute.is_empty(),
        "machine paths in bench.json: {absolute:?}"
    );
    assert_eq!(v["instances"], 5);
    assert_eq!(v["disagreements"], 0);
    let scenarios = v["scenarios"].as_array().unwrap();
    assert_eq!(scenarios.len(), 2);
    assert_eq!(scenarios[0]["name"], "walk");
    assert_eq!(scenarios[0]["ticks"].as_array().unwrap().len(), 3);
    assert_eq!(scenarios[1]["ticks"].as_array().unwrap().len(), 2);
    let toy0 = &scenarios[1]["ticks"][0];
    assert_eq!(toy0["candidates"], 2);
    for mode in ["cold", "warm"] {
        assert_eq!(toy0[mode]["status"], "optimal");
        assert!((toy0[mode]["objective"].as_f64().unwrap() - 0.26).abs() < 1e-6);
    }
    assert_eq!(toy0["warm"]["candidates_accepted"], 2);
    let summary = v["summary"].as_array().unwrap();
    assert_eq!(summary.len(), 6);
    assert_eq!(summary[4]["scenario"], "(all)");
    assert_eq!(summary[4]["ticks"], 5);
    assert_eq!(summary[0]["optimal"], 3);
    assert!(summary[0]["time_ms"]["p50"].as_f64().unwrap() > 0.0);
    assert_eq!(v["warm_cold_node_ratio"].as_array().unwrap().len(), 3);

    // Against itself as the baseline: on one thread the node counts are deterministic (one
    // thread asked for by --set this time).
    let (code, stdout, stderr) = bench(&[
        &walk,
        &toy,
        Path::new("--baseline"),
        &json,
        Path::new("--set"),
        Path::new("controller.solver.threads=1"),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains(", 1 thread, no deadline"), "{stdout}");
    assert!(stdout.contains("vs baseline"), "{stdout}");
    let compared = stdout.lines().filter(|l| l.ends_with(", 1.00x")).count();
    assert_eq!(compared, 6, "{stdout}");
    let _ = std::fs::remove_dir_all(root);
}

#[test]
fn bad_inputs_are_reported_with_the_file() {
    let root = scratch("bad");
    let missing = root.join("no_such_dump");
    let (code, _out, err) = bench(&[&missing]);
    assert_eq!(code, 1);
    assert!(
        err.contains("no_such_dump") && err.contains("no such directory"),
        "{err}"
    );

    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let (code, _out, err) = bench(&[&empty]);
    assert_eq!(code, 1);
    assert!(
        err.contains("empty") && err.contains("no tick_*.json"),
        "{err}"
    );

    let broken = root.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("tick_00000.json"), TOY).unwrap();
    std::fs::write(
        broken.join("tick_00001.json"),
        TOY.replace("[0, 1, 0, 2]", "[0, 1, 0]"),
    )
    .unwrap();
    let (code, _out, err) = bench(&[&broken]);
    assert_eq!(code, 1);
    assert!(
        err.contains("tick_00001.json") && err.contains("`warm_start[1]` has 3 entries"),
        "{err}"
    );

    let good = root.join("good");
    std::fs::create_dir_all(&good).unwrap();
    std::fs::write(good.join("tick_00000.json"), TOY).unwrap();
    let baseline = root.join("baseline.json");
    std::fs::write(&baseline, "{\"format\": \"miqp-bench/1\"}").unwrap();
    let (code, out, err) = bench(&[&good, Path::new("--baseline"), &baseline]);
    assert_eq!(code, 1);
    assert!(
        out.is_empty(),
        "nothing is solved with a bad baseline: {out}"
    );
    assert!(
        err.contains("baseline.json") && err.contains("summary"),
        "{err}"
    );
    let (code, _out, err) = bench(&[&good, Path::new("--config"), Path::new("nowhere.toml")]);
    assert_eq!(code, 1);
    assert!(err.contains("nowhere.toml"), "{err}");
    let (code, _out, err) = bench(&[Path::new("--json")]);
    assert_eq!(code, 2);
    assert!(err.contains("--json <OUT>"), "{err}");
    let (code, _out, err) = bench(&[
        &good,
        Path::new("--set"),
        Path::new("controller.solver.gap=1"),
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("controller.toml") && err.contains("solver.gap") && err.contains("--set"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(root);
}
