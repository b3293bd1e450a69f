//! MCAP logs and `controller replay` (issue 20 part 4), with the real executables: a short
//! lockstep co-process run with one solver thread, recorded by both processes (`sim-bridge
//! --mcap` and the child's `controller run --mcap`), with injected delays past the solve
//! deadline so that some ticks are fallbacks; then `controller replay` on both files must match
//! every tick, and the files must read back with the `mcap` crate's reader with the expected
//! channels, schemas and metadata.
//!
//! The delays sleep for the whole deadline before the solve (`runtime.debug_delay_ms` =
//! `solver.deadline_ms` = 1 s), so those ticks miss it whatever the machine's load; the other
//! solves take well under a second.

use std::process::Command;
use std::time::Duration;

use controller::mcap_log::read;
use shared_types::PlanStatus;
use test_support::{
    assert_no_leftovers, output, scenario_file, scratch, unique_prefix, workspace_bin, Proc,
};

const CHANNELS: [&str; 6] = [
    "/plan",
    "/solver",
    "/state",
    "/telemetry",
    "/velocity_command",
    "/velocity_reference",
];

/// Runs `controller replay FILE`; returns its exit code and stdout.
fn replay(file: &std::path::Path) -> (Option<i32>, String) {
    let (code, out, err) = output(
        Command::new(workspace_bin("controller"))
            .args(["replay", "--mismatches-only"])
            .arg(file),
    );
    (code, format!("{out}{err}"))
}

fn check_file(path: &std::path::Path, writer: &str) -> read::Recording {
    let rec = read::open(path).unwrap_or_else(|e| panic!("{e}"));
    let topics: Vec<&str> = rec.channels.keys().map(String::as_str).collect();
    assert_eq!(topics, CHANNELS, "{}", path.display());
    for c in rec.channels.values() {
        assert_eq!(c.message_encoding, "json", "{}", c.topic);
        let (name, encoding) = c.schema.clone().expect("a schema");
        assert_eq!(encoding, "jsonschema", "{}", c.topic);
        assert!(name.starts_with("miqp_walk."), "{name}");
    }
    assert_eq!(rec.meta("build", "writer"), Some(writer));
    assert!(rec
        .meta("build", "git_commit")
        .is_some_and(|c| !c.is_empty()));
    let ctl = rec.meta("configs", "controller.toml").unwrap();
    assert!(ctl.contains("threads = 1"), "{ctl}");
    assert!(rec.meta("configs", "robot.toml").is_some());
    assert!(rec
        .meta("run", "command_line")
        .is_some_and(|c| c.contains("--mcap")));
    assert!(rec
        .meta("run", "date_utc")
        .is_some_and(|d| d.ends_with('Z')));
    assert_eq!(rec.meta("recorder", "dropped"), Some("0"));
    // 2 s at 0.1 s per tick.
    assert_eq!(rec.ticks.len(), 20, "{}", path.display());
    assert_eq!(rec.channels["/state"].messages, 20);
    assert_eq!(rec.channels["/plan"].messages, 20);
    assert_eq!(rec.channels["/velocity_command"].messages, 0);
    rec
}

#[test]
fn recorded_runs_replay_tick_for_tick() {
    let test = "mcap_replay";
    let dir = scratch(test);
    let pre = unique_prefix(test);
    let (bridge_file, ctl_file) = (dir.join("bridge.mcap"), dir.join("controller.mcap"));
    let controller = workspace_bin("controller");
    let sc = scenario_file("walk_forward.toml");
    let mut p = Proc::spawn(
        "sim-bridge",
        Command::new(workspace_bin("sim-bridge")).args([
            "--scenario",
            sc.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
            "--controller-bin",
            controller.to_str().unwrap(),
            "--ipc-prefix",
            &pre,
            "--mcap",
            bridge_file.to_str().unwrap(),
            "--controller-mcap",
            ctl_file.to_str().unwrap(),
            "--set",
            "scenario.duration_s=2",
            "--set",
            "controller.solver.threads=1",
            "--set",
            "controller.solver.deadline_ms=1000.0",
            "--set",
            "controller.runtime.debug_delay_every=8",
            "--set",
            "controller.runtime.debug_delay_ms=1000.0",
        ]),
    );
    let st = p.finish(Duration::from_secs(300));
    assert!(st.success(), "bridge: {st}");
    assert_no_leftovers(&pre);

    let ctl = check_file(&ctl_file, "controller");
    let fallbacks = ctl
        .ticks
        .iter()
        .filter(|t| t.plan.as_ref().unwrap().status == PlanStatus::Fallback)
        .count();
    assert_eq!(fallbacks, 2, "the delayed ticks 8 and 16");
    assert!(ctl.ticks.iter().all(|t| t.outcome.is_some()));
    let bridge = check_file(&bridge_file, "sim-bridge");
    for (a, b) in ctl.ticks.iter().zip(&bridge.ticks) {
        assert_eq!(a.state.seq, b.state.seq);
        assert_eq!(a.state.t.to_bits(), b.state.t.to_bits());
        assert_eq!(a.state.com_pos, b.state.com_pos);
    }

    for file in [&ctl_file, &bridge_file] {
        let (code, out) = replay(file);
        eprintln!("{}: {out}", file.display());
        assert_eq!(code, Some(0), "{out}");
        assert!(
            out.contains("20 plans compared, 20 match") && out.contains("2 fallbacks replayed"),
            "{out}"
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn replay_names_what_is_wrong_with_its_file() {
    let dir = scratch("mcap_bad");
    let not_mcap = dir.join("not.mcap");
    std::fs::write(&not_mcap, b"not an mcap file").unwrap();
    let (code, out) = replay(&not_mcap);
    assert_eq!(code, Some(1), "{out}");
    assert!(out.contains("not.mcap") && out.contains("MCAP"), "{out}");
    let (code, out) = replay(&dir.join("missing.mcap"));
    assert_eq!(code, Some(1), "{out}");
    assert!(out.contains("missing.mcap"), "{out}");
    let _ = std::fs::remove_dir_all(dir);
}
