//! `sim-bridge stress --quick` and a CI-sized `sim-bridge soak` end to end (docs/stress.md): the
//! real executables, each row a realtime co-process run under one fault, the soak a lockstep
//! co-process run of seeded pushes and commands. Everything is asserted in ticks and counts
//! (never wall-clock time): every state that reached the controller was answered (by a plan or a
//! counted fallback) or superseded, the rows that must not fall did not, the stress-ng row did
//! not fall (its misses are reported), and nothing of the bridge's iceoryx2 prefixes
//! (`mw<pid>_…`, one per run of the bridge's process) is left in `/dev/shm` or `/tmp/iceoryx2`.
//!
//! The stress test runs in realtime: it is in the nextest test group `realtime`
//! (`.config/nextest.toml`, its name starts with `realtime_`).

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use serde_json::Value;
use test_support::{leftovers, output, repo_root, scenario_file, scratch, workspace_bin, Proc};

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn u(v: &Value, key: &str) -> u64 {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("{key} is not a count: {v}"))
}

/// Runs the bridge with `args` to its end; returns its exit code and its pid's prefix.
fn run(args: &[&str], limit: Duration) -> (Option<i32>, String) {
    let mut p = Proc::spawn(
        "sim-bridge",
        Command::new(workspace_bin("sim-bridge"))
            .current_dir(repo_root())
            .args(args),
    );
    let prefix = format!("mw{}_", p.pid());
    let status = p.finish(limit);
    (status.code(), prefix)
}

fn stress_ng_installed() -> bool {
    Command::new("stress-ng").arg("--version").output().is_ok()
}

/// A row of the quick matrix: ran, every delivered state answered or superseded, no fall.
fn check_row(r: &Value) -> &str {
    let name = r["name"].as_str().unwrap();
    assert!(r["error"].is_null(), "{name}: {}", r["error"]);
    assert_eq!(r["may_fall"], false, "{name}: the quick rows must not fall");
    assert_eq!(r["fell"], false, "{name} fell at {}", r["fall_time_s"]);
    let delivered = u(r, "states_delivered");
    assert!(delivered >= 40, "{name}: {delivered} states delivered");
    assert_eq!(
        u(r, "states_answered") + u(r, "states_unanswered"),
        delivered,
        "{name}"
    );
    assert!(
        u(r, "states_unanswered") <= u(r, "states_superseded"),
        "{name}: a state was neither answered nor superseded: {r}"
    );
    assert_eq!(r["pass"], true, "{name}: {r}");
    assert!(
        u(r, "ticks") >= delivered - u(r, "states_superseded"),
        "{name}"
    );
    name
}

#[test]
fn realtime_stress_quick_answers_every_miss_and_nothing_falls() {
    let dir = scratch("stress-quick");
    let out = dir.join("out");
    let controller = workspace_bin("controller");
    let scenario = scenario_file("push_recovery_realtime.toml");
    let (code, prefix) = run(
        &[
            "stress",
            "--quick",
            "--scenario",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--controller-bin",
            controller.to_str().unwrap(),
            "--rt-priority",
            "20",
            // Contact binaries every 0.2 s (the shipped 0.1 s): every tick of the push is then
            // certified well within the 60 ms budget even on a loaded machine, so that a miss is
            // a fault's and the test checks how faults are answered, not the machine's speed.
            "--set",
            "controller.horizon.binary_period_s=0.2",
        ],
        Duration::from_secs(600),
    );
    let v = read_json(&out.join("stress.json"));
    eprintln!(
        "{}",
        std::fs::read_to_string(out.join("stress.txt")).unwrap()
    );
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(v["format"], "miqp-stress/1");
    assert_eq!(v["quick"], true);
    let s = &v["settings"];
    let (every_burst, every_stall) = (u(s, "burst_every"), u(s, "stall_every"));
    let rows = v["rows"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "miss_1_in_5",
            "burst_3",
            "stall",
            "stress_ng",
            "dropped_states"
        ]
    );
    for r in rows {
        if r["name"] == "stress_ng" && !stress_ng_installed() {
            assert_eq!(r["skipped"], "skipped: stress-ng not installed");
            assert_eq!(r["pass"], false, "a skipped row is not a pass");
            continue;
        }
        let name = check_row(r);
        let ticks = u(r, "ticks");
        match name {
            // The controller delays its ticks 5, 10, …: each one is a miss and a fallback.
            "miss_1_in_5" => {
                assert!(u(r, "deadline_misses") >= ticks / 5, "{r}");
                assert!(u(r, "fallbacks_deadline") >= ticks / 5, "{r}");
                assert!(u(r, "longest_fallback_run") >= 1, "{r}");
            }
            // Ticks N, N+1, N+2, 2N, … (from 1): runs of 3 fallbacks.
            "burst_3" => {
                let delayed = (1..=ticks)
                    .filter(|k| *k >= every_burst && k % every_burst < 3)
                    .count() as u64;
                assert!(u(r, "fallbacks_deadline") >= delayed, "{delayed}: {r}");
                assert!(u(r, "longest_fallback_run") >= 3, "{r}");
            }
            // The stalled ticks are answered by the watchdog, not by the control thread.
            "stall" => {
                assert!(u(r, "fallbacks_watchdog") >= ticks / every_stall, "{r}");
            }
            "stress_ng" => {
                assert!(r["deadline_misses"].is_u64(), "misses reported: {r}");
                // Still running at the end of the run, then ended by the bridge (a time from its
                // SIGTERM to its exit).
                assert!(
                    r["stress_ng_exit"]["exit_ms"].is_f64(),
                    "stress-ng ran through the run and was ended after it: {r}"
                );
            }
            "dropped_states" => {
                let states = u(r, "states");
                assert_eq!(u(r, "states_dropped"), states / 5, "{r}");
                assert_eq!(u(r, "states_delivered"), states - states / 5, "{r}");
            }
            other => panic!("unexpected row {other}"),
        }
        for f in ["summary.json", "plans.csv", "controller.log"] {
            assert!(out.join(name).join(f).is_file(), "{name}/{f}");
        }
    }
    assert_eq!(v["failed_rows"], 0);
    assert!(leftovers(&prefix).is_empty(), "{:?}", leftovers(&prefix));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_soak_of_a_simulated_minute_keeps_memory_and_counters_flat() {
    let dir = scratch("soak-minute");
    let out = dir.join("out");
    let controller = workspace_bin("controller");
    let (code, prefix) = run(
        &[
            "soak",
            "--duration-s",
            "60",
            "--seed",
            "7",
            // Commands within half the limits: at the limits, and after some minutes even within
            // half of them, the robot falls (docs/stress.md, "The soak"); this minute checks the
            // soak's measurements, and that this schedule is survived.
            "--velocity-fraction",
            "0.5",
            "--out",
            out.to_str().unwrap(),
            "--controller-bin",
            controller.to_str().unwrap(),
        ],
        Duration::from_secs(900),
    );
    let v = read_json(&out.join("soak.json"));
    eprintln!("{}", std::fs::read_to_string(out.join("soak.txt")).unwrap());
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(v["format"], "miqp-soak/1");
    assert_eq!(v["fell"], false);
    assert_eq!(u(&v, "ticks"), 600, "60 s of 0.1 s ticks");
    assert!(
        u(&v, "pushes") >= 9,
        "a push every 3 to 6 s: {}",
        v["pushes"]
    );
    assert!(u(&v, "stops") >= 1, "{v}");
    let rss = v["rss_kib"].as_array().unwrap();
    assert!(rss.iter().all(Value::is_u64), "{rss:?}");
    assert!(rss[2].as_u64() <= Some(rss[0].as_u64().unwrap() + u(&v, "rss_tolerance_kib")));
    for c in ["states_rejected", "fallbacks"] {
        let g = &v["counters"][c];
        assert_eq!(g["start"], g["end"], "{c} grew: {g}");
    }
    // The loans and clarabel's solves, nothing more.
    let allocs = &v["counters"]["allocations_max_tick"];
    let bound = v["counters"]["allocation_bound"].as_u64().unwrap();
    assert!(bound >= 2, "{v}");
    assert!(
        allocs["end"].as_u64().unwrap() <= bound,
        "{allocs} above {bound}"
    );
    assert_eq!(v["counters"]["ipc_errors"], 0);
    assert!(v["failures"].as_array().unwrap().is_empty(), "{v}");
    assert!(
        v["samples"].as_array().unwrap().len() >= 60,
        "a sample every 10 ticks"
    );
    // The schedule is a scenario the bridge runs as it is.
    let sc = std::fs::read_to_string(out.join("scenario.toml")).unwrap();
    assert!(sc.contains("[[push]]") && sc.contains("clock = \"lockstep\""));
    assert!(leftovers(&prefix).is_empty(), "{:?}", leftovers(&prefix));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn stress_and_soak_usage_errors_are_clear() {
    let dir = scratch("stress-usage");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let bin = workspace_bin("sim-bridge");
    let lockstep = scenario_file("push_recovery.toml");
    let cases: [(&[&str], i32, &str); 7] = [
        (&["stress", "--out", o, "--only", "nope"], 2, "no such row"),
        (
            &[
                "stress",
                "--out",
                o,
                "--scenario",
                lockstep.to_str().unwrap(),
            ],
            2,
            "solve deadline",
        ),
        (
            &[
                "stress",
                "--out",
                o,
                "--set",
                "controller.runtime.debug_delay_burst=0",
            ],
            1,
            "runtime.debug_delay_burst",
        ),
        (&["stress"], 2, "--out"),
        (
            &["soak", "--out", o, "--duration-s", "1"],
            2,
            "--duration-s",
        ),
        (
            &["soak", "--out", o, "--set", "scenario.duration_s=3"],
            2,
            "only controller",
        ),
        (
            &["soak", "--out", o, "--sweep", "none.json"],
            2,
            "none.json",
        ),
    ];
    for (args, want, needle) in cases {
        let (code, _, stderr) = output(Command::new(&bin).current_dir(repo_root()).args(args));
        assert_eq!(code, Some(want), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    let _ = std::fs::remove_dir_all(dir);
}
