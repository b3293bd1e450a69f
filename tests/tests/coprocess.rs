//! Cross-process tests: the real `sim-bridge` and `controller` executables talking over iceoryx2
//! (issue 3). Every test gives its runs their own `--ipc-prefix` and an output directory in the
//! temp dir, reaps every process it starts (a guard ends and waits for it, also on panic), and
//! checks that nothing of its prefix is left under `/dev/shm` or `/tmp/iceoryx2`.
//!
//! The executables are taken from the directory of this test's own build
//! (`target/<profile>/deps/coprocess-…` → `target/<profile>/{controller,sim-bridge}`);
//! `cargo nextest run --workspace --release` builds both.
//!
//! The tests that run in realtime are in the nextest test group `realtime` (`.config/nextest.toml`,
//! one at a time), so two realtime runs never compete for the cores (their timing is what they
//! check). Plain `cargo test` does not know the group: give it `--test-threads=1` for this file.

use std::path::Path;
use std::process::{Command, ExitStatus};
use std::time::{Duration, Instant};

use serde_json::Value;
use test_support::{
    assert_no_leftovers, controller_file, robot_file, scenario_file, scratch, unique_prefix,
    workspace_bin, Csv, Proc,
};

/// `["--set", a, "--set", b, …]` for the overrides `sets`.
fn set_args<'a>(sets: &[&'a str]) -> Vec<&'a str> {
    sets.iter().flat_map(|s| ["--set", *s]).collect()
}

fn read_summary(out: &Path) -> Value {
    let p = out.join("summary.json");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap()
}

/// One row of `plans.csv`.
#[derive(Debug)]
struct PlanRow {
    state_seq: u64,
    t_state: f64,
    status: String,
    nodes: u64,
    received_t: f64,
}

fn read_plans(out: &Path) -> Vec<PlanRow> {
    Csv::read(&out.join("plans.csv"))
        .rows()
        .map(|r| PlanRow {
            state_seq: r.get("state_seq"),
            t_state: r.get("t_state"),
            status: r.get("status"),
            nodes: r.get("nodes"),
            received_t: r.get("received_t"),
        })
        .collect()
}

/// Runs the bridge to its end and returns its exit status.
fn run_bridge(args: &[&str], limit: Duration) -> ExitStatus {
    let mut p = Proc::spawn(
        "sim-bridge",
        Command::new(workspace_bin("sim-bridge")).args(args),
    );
    p.finish(limit)
}

/// Runs `scenario` with the overrides `sets` in process and as a co-process (lockstep), and
/// compares what the robot did.
fn lockstep_matches_in_process(
    test: &str,
    scenario: &Path,
    sets: &[&str],
    bridge_args: &[&str],
    limit: Duration,
) {
    let dir = scratch(test);
    let pre = unique_prefix(test);
    let (inp, cop) = (dir.join("in_process"), dir.join("coprocess"));
    let s = scenario.to_str().unwrap();
    let t0 = Instant::now();
    let st = run_bridge(
        &[
            &[
                "--scenario",
                s,
                "--out",
                inp.to_str().unwrap(),
                "--in-process",
            ],
            &set_args(sets)[..],
        ]
        .concat(),
        limit,
    );
    assert!(st.success(), "in-process run: {st}");
    let t1 = Instant::now();
    let controller = workspace_bin("controller");
    let st = run_bridge(
        &[
            &[
                "--scenario",
                s,
                "--out",
                cop.to_str().unwrap(),
                "--controller-bin",
                controller.to_str().unwrap(),
                "--ipc-prefix",
                &pre,
            ],
            &set_args(sets)[..],
            bridge_args,
        ]
        .concat(),
        limit,
    );
    assert!(st.success(), "co-process run: {st}");
    eprintln!(
        "{test}: in-process {:.1} s, co-process {:.1} s",
        (t1 - t0).as_secs_f64(),
        t1.elapsed().as_secs_f64()
    );
    let (a, b) = (read_summary(&inp), read_summary(&cop));
    assert_eq!(a["mode"], "in_process");
    assert_eq!(b["mode"], "coprocess");
    assert_eq!(b["clock"], "lockstep");
    assert_eq!(b["controller_exit"]["code"], 0, "{}", b["controller_exit"]);
    assert_eq!(a["fell"], b["fell"]);
    assert_eq!(a["ticks"], b["ticks"]);
    let (fa, fb) = (
        a["footsteps"].as_array().unwrap(),
        b["footsteps"].as_array().unwrap(),
    );
    assert_eq!(fa.len(), fb.len(), "footsteps {fa:?} vs {fb:?}");
    assert!(!fa.is_empty(), "no footstep to compare");
    for (x, y) in fa.iter().zip(fb) {
        assert_eq!(x["foot"], y["foot"], "{x} vs {y}");
        for k in ["t", "x", "y"] {
            let (u, v) = (x[k].as_f64().unwrap(), y[k].as_f64().unwrap());
            assert!(
                (u - v).abs() <= 1e-9,
                "footstep {k}: {u} vs {v} ({x} vs {y})"
            );
        }
    }
    // The same solves, tick by tick. The two runs' states differ in their last bits (the
    // controller binary and the bridge's in-process library round differently, 1e-16 in the
    // MIQP data): the status must be the same, the node counts nearly so (the dense node
    // solver's branch-and-bound tree changes by a few nodes under rounding-level changes:
    // measured 425 vs 421 on the push tick).
    let (pa, pb) = (read_plans(&inp), read_plans(&cop));
    assert_eq!(pa.len(), pb.len());
    for (x, y) in pa.iter().zip(&pb) {
        assert_eq!(
            (x.state_seq, &x.status),
            (y.state_seq, &y.status),
            "tick {}",
            x.state_seq
        );
        let (nx, ny) = (x.nodes as f64, y.nodes as f64);
        assert!(
            (nx - ny).abs() <= 5.0 + 0.05 * nx.max(ny),
            "tick {}: {} vs {} nodes",
            x.state_seq,
            x.nodes,
            y.nodes
        );
    }
    let ipc = &b["ipc_us"];
    eprintln!(
        "{test}: co-process ipc_us {ipc}, allocations {}",
        b["allocations_per_tick"]
    );
    assert!(ipc["p50"].as_f64().is_some(), "ipc_us measured: {ipc}");
    assert!(a["ipc_us"].is_null());
    assert_no_leftovers(&pre);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn lockstep_push_recovery_coprocess_gives_the_in_process_footsteps() {
    // The shipped scenario searched on one thread: the parallel search is not deterministic
    // (which of two optima within the gap it returns depends on timing), and this test compares
    // the runs to the last bit. The bridge forwards the override to its controller child.
    lockstep_matches_in_process(
        "pushls",
        &scenario_file("push_recovery.toml"),
        &["controller.solver.threads=1"],
        &[],
        Duration::from_secs(300),
    );
}

/// The same with both processes under `SCHED_FIFO` and both spin-waits on (the controller's
/// `runtime.spin_wait_us` is on by default; the bridge polls for the plan at priority 1): the
/// same plans, bit for bit. Where `SCHED_FIFO` is not permitted both processes warn and block
/// instead of polling, and the plans are still the same. In the realtime group: its processes
/// take both cores for the run.
#[test]
fn realtime_priority_lockstep_with_the_spin_waits_gives_the_in_process_footsteps() {
    lockstep_matches_in_process(
        "pushspin",
        &scenario_file("push_recovery.toml"),
        &[
            "controller.solver.threads=1",
            "controller.runtime.sched_fifo_priority=50",
        ],
        &["--rt-priority", "60", "--spin-wait-us", "100000"],
        Duration::from_secs(300),
    );
}

/// The walk on a shortened copy (the first 3 s: start-up and the first three steps, at 0.5, 1.7 and 2.9 s): the whole 8 s
/// walk takes about two minutes per run with today's solver, and the in-process walk test
/// already runs it in full.
#[test]
fn lockstep_walk_coprocess_gives_the_in_process_footsteps() {
    // One search thread, as above.
    lockstep_matches_in_process(
        "walkls",
        &scenario_file("walk_forward.toml"),
        &["controller.solver.threads=1", "scenario.duration_s=3.0"],
        &[],
        Duration::from_secs(600),
    );
}

/// The realtime tests run `config/scenarios/push_recovery_realtime.toml` (the paper's push on
/// the wall clock, the robot's low-level DCM stabiliser off) with the controller settings they
/// rely on written out: a solve budget of 60 ms (the B&B stops there and returns its incumbent,
/// or the last valid plan when it has none), the watchdog at 90 ms, as in
/// `config/controller_realtime.toml`, and the contact binaries every 0.2 s (coarser than that
/// file's 0.1 s: every tick of the push is then certified within the budget even on a loaded
/// machine, so a miss is the injected delay's and nothing else's).
const REALTIME_SCENARIO: &str = "push_recovery_realtime.toml";
const REALTIME_SETS: [&str; 3] = [
    "controller.solver.deadline_ms=60.0",
    "controller.runtime.hard_deadline_ms=90.0",
    "controller.horizon.binary_period_s=0.2",
];

/// Realtime push recovery with every 5th tick delayed by 70 ms before its solve: more than the
/// 60 ms budget, less than the 100 ms period. Each such tick misses its deadline and must be
/// answered with a fallback plan in the same tick; the robot must not fall.
///
/// The robot's low-level DCM stabiliser is off (`dcm_gain = 0`): the MPC alone must recover,
/// through the fallbacks.
#[test]
fn realtime_push_with_injected_delays_answers_every_miss_with_a_fallback_in_its_tick() {
    let test = "rtdelay";
    let dir = scratch(test);
    let pre = unique_prefix(test);
    let sc = scenario_file(REALTIME_SCENARIO);
    let delays = [
        "controller.runtime.debug_delay_every=5",
        "controller.runtime.debug_delay_ms=70.0",
    ];
    let sets = set_args(&[&REALTIME_SETS[..], &delays[..]].concat());
    let out = dir.join("out");
    let t0 = Instant::now();
    let st = run_bridge(
        &[
            &[
                "--scenario",
                sc.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--ipc-prefix",
                &pre,
                // Less jitter on a loaded machine (only a warning where not permitted).
                "--rt-priority",
                "20",
            ],
            &sets[..],
        ]
        .concat(),
        Duration::from_secs(60),
    );
    let wall = t0.elapsed().as_secs_f64();
    assert!(st.success(), "{st}");
    let s = read_summary(&out);
    eprintln!(
        "{test}: {wall:.1} s wall; fell {}, fallbacks {}, controller {}, realtime {}, ipc_us {}, \
         allocations {}",
        s["fell"],
        s["fallbacks"],
        s["controller"],
        s["realtime"],
        s["ipc_us"],
        s["allocations_per_tick"]
    );
    assert_eq!(s["clock"], "realtime");
    assert_eq!(s["fell"], false, "fell at {}", s["fall_time_s"]);
    let c = &s["controller"];
    let ticks = c["ticks"].as_u64().unwrap();
    assert!(ticks >= 50, "the controller ran {ticks} ticks of 60");
    let delayed = ticks / 5;
    assert!(
        c["deadline_misses"].as_u64().unwrap() >= delayed,
        "{delayed} delayed ticks, controller counted {} misses",
        c["deadline_misses"]
    );
    assert!(c["fallbacks"].as_u64().unwrap() >= delayed, "{c}");
    let plans = read_plans(&out);
    let fallbacks: Vec<&PlanRow> = plans.iter().filter(|p| p.status == "fallback").collect();
    assert!(
        fallbacks.len() as u64 >= delayed,
        "{} fallback plans for {delayed} delayed ticks",
        fallbacks.len()
    );
    assert!(s["fallbacks"].as_u64().unwrap() >= delayed);
    let period = 0.1;
    for p in &fallbacks {
        assert!(
            p.received_t < p.t_state + period - 1e-9,
            "the fallback for state {} (t = {}) came at {}, after the next state",
            p.state_seq,
            p.t_state,
            p.received_t
        );
    }
    // The controller delays its ticks 5, 10, 15, …: with no state skipped those answer the
    // states numbered 4, 9, 14, … (from 0), and each of them must be a fallback.
    if c["states_received"] == c["ticks"] {
        for seq in (4..ticks).step_by(5) {
            let answers: Vec<&PlanRow> = plans.iter().filter(|p| p.state_seq == seq).collect();
            assert_eq!(answers.len(), 1, "state {seq} got {} plans", answers.len());
            assert_eq!(answers[0].status, "fallback", "state {seq} was delayed");
        }
    }
    let rt = &s["realtime"];
    assert_eq!(rt["states_published"], 60);
    assert_no_leftovers(&pre);
    let _ = std::fs::remove_dir_all(dir);
}

/// SIGTERM to the bridge a few seconds into a realtime run: both processes exit with code 0
/// within 1 s (asserted with slack for a loaded machine: 2 s; the measured times are printed),
/// the outputs of what was simulated are written, and nothing of the prefix is left.
#[test]
fn sigterm_to_the_bridge_stops_both_processes_cleanly() {
    let test = "sigterm";
    let dir = scratch(test);
    let pre = unique_prefix(test);
    // The realtime push of the test above without the delays (it does not fall, so the run is
    // still going when the signal comes).
    let sc = scenario_file(REALTIME_SCENARIO);
    let out = dir.join("out");
    let mut bridge = Proc::spawn(
        "sim-bridge",
        Command::new(workspace_bin("sim-bridge"))
            .args([
                "--scenario",
                sc.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--ipc-prefix",
                &pre,
            ])
            .args(set_args(&REALTIME_SETS)),
    );
    std::thread::sleep(Duration::from_millis(2500));
    assert!(
        bridge.wait_for(Duration::ZERO).is_none(),
        "the bridge ended before the signal"
    );
    let sent = Instant::now();
    bridge.signal(libc::SIGTERM);
    let status = bridge.finish(Duration::from_secs(10));
    let bridge_s = sent.elapsed().as_secs_f64();
    let s = read_summary(&out);
    let exit = &s["controller_exit"];
    eprintln!(
        "{test}: the bridge exited {bridge_s:.3} s after SIGTERM ({status}); the controller \
         {} ms after the bridge's SIGTERM ({exit}); simulated {} s",
        exit["exit_ms"], s["simulated_s"]
    );
    assert!(status.success(), "bridge: {status}");
    assert_eq!(exit["code"], 0, "controller: {exit}");
    assert_eq!(exit["killed"], false);
    let controller_ms = exit["exit_ms"]
        .as_f64()
        .expect("the controller was running");
    assert!(controller_ms < 2000.0, "controller took {controller_ms} ms");
    assert!(bridge_s < 2.0, "bridge took {bridge_s} s");
    assert_eq!(s["interrupted"], true);
    let simulated = s["simulated_s"].as_f64().unwrap();
    assert!(
        (1.5..4.0).contains(&simulated),
        "simulated {simulated} s in 2.5 s"
    );
    for f in ["log.csv", "plans.csv", "top_view.png", "timeseries.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert_no_leftovers(&pre);
    let _ = std::fs::remove_dir_all(dir);
}

/// A controller started on its own, the bridge attached to it by prefix and root (lockstep, the
/// first 1.05 s of the push scenario: 11 quick ticks, the push just begun); then SIGTERM to the controller: it exits 0 within 1 s (2 s slack) and
/// the prefix is clean.
#[test]
fn attach_to_a_separately_started_controller() {
    let test = "attach";
    let dir = scratch(test);
    let pre = unique_prefix(test);
    let root = "attach_test";
    let sc = scenario_file("push_recovery.toml");
    let mut controller = Proc::spawn(
        "controller",
        Command::new(workspace_bin("controller")).args([
            "run",
            "--config",
            controller_file().to_str().unwrap(),
            "--robot",
            robot_file().to_str().unwrap(),
            "--ipc-prefix",
            &pre,
            "--service-root",
            root,
        ]),
    );
    // Let it publish its "ready" telemetry before the bridge exists (the bridge must still
    // see it as ready).
    std::thread::sleep(Duration::from_millis(500));
    let out = dir.join("out");
    let st = run_bridge(
        &[
            "--scenario",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--attach",
            "--ipc-prefix",
            &pre,
            "--service-root",
            root,
            "--set",
            "scenario.duration_s=1.05",
        ],
        Duration::from_secs(120),
    );
    assert!(st.success(), "bridge: {st}");
    let s = read_summary(&out);
    assert_eq!(s["mode"], "attach");
    assert_eq!(s["ticks"], 11);
    assert!(s["controller_exit"].is_null());
    assert_eq!(s["controller"]["ticks"], 11);
    let sent = Instant::now();
    controller.signal(libc::SIGTERM);
    let status = controller.finish(Duration::from_secs(10));
    let secs = sent.elapsed().as_secs_f64();
    eprintln!("{test}: the controller exited {secs:.3} s after SIGTERM ({status})");
    assert!(status.success(), "controller: {status}");
    assert!(secs < 2.0, "controller took {secs} s");
    assert_no_leftovers(&pre);
    let _ = std::fs::remove_dir_all(dir);
}
