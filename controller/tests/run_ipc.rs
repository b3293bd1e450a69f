//! `controller run` as a real process, driven from the test over iceoryx2 with the co-process
//! contract's settings (the test plays the robot side): one plan per state, rejected states,
//! injected solve delays, the watchdog, SIGTERM and clean-up.
//!
//! Every test starts its own controller with its own `--ipc-prefix` and reaps it. The
//! process's resident memory over many ticks is a measurement: `bench/memory.sh`.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use shared_types::PlanStatus;
use test_support::ipc::{clean_after_kill, plan_seqs};
use test_support::{
    controller_file, leftovers, robot_file, standing, unique_prefix, Proc, RobotPeer,
};

/// `--set` arguments over the shipped controller file: `solver.deadline_ms`, memory not
/// locked, and the given `[runtime]` values (`key=value`).
fn controller_sets(deadline_ms: f64, runtime: &[&str]) -> Vec<String> {
    let mut sets = vec![
        format!("controller.solver.deadline_ms={deadline_ms:?}"),
        "controller.runtime.mlockall=false".to_string(),
    ];
    sets.extend(runtime.iter().map(|kv| format!("controller.runtime.{kv}")));
    sets
}

/// `controller run` with its log in a file; on drop (a failed test) the process is ended and
/// its iceoryx2 resources removed.
struct Controller {
    proc: Proc,
    log: PathBuf,
    prefix: String,
}

impl Controller {
    /// `controller run` on the shipped files with the `--set` arguments `sets`.
    fn start(prefix: &str, sets: &[String]) -> Controller {
        let log = std::env::temp_dir().join(format!("{prefix}controller.log"));
        let proc = Proc::spawn(
            "controller",
            Command::new(env!("CARGO_BIN_EXE_controller"))
                .arg("run")
                .arg("--config")
                .arg(controller_file())
                .args(sets.iter().flat_map(|s| ["--set", s.as_str()]))
                .arg("--robot")
                .arg(robot_file())
                .arg("--ipc-prefix")
                .arg(prefix)
                .env("RUST_LOG", "info")
                .stdout(Stdio::null())
                .stderr(std::fs::File::create(&log).unwrap()),
        );
        Controller {
            proc,
            log,
            prefix: prefix.to_string(),
        }
    }

    fn log(&self) -> String {
        let mut s = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.log) {
            let _ = f.read_to_string(&mut s);
        }
        s
    }

    /// SIGTERM, then wait up to `limit`; returns the status and how long it took.
    fn terminate(&mut self, limit: Duration) -> (Option<ExitStatus>, Duration) {
        self.proc.terminate(limit)
    }
}

impl Drop for Controller {
    fn drop(&mut self) {
        if self.proc.stop() {
            // A failed test: the process was ended; clean its node's resources (the peer was
            // dropped before).
            clean_after_kill(&self.prefix);
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_file(&self.log);
        }
    }
}

#[test]
fn run_answers_every_state_and_exits_cleanly_on_sigterm() {
    let prefix = unique_prefix("smoke");
    let mut ctl = Controller::start(&prefix, &controller_sets(0.0, &[]));
    let peer = RobotPeer::open(&prefix);
    let ready = peer.telemetry_until(|_| true);
    assert_eq!(ready.ticks, 0, "the ready telemetry comes before any tick");

    let mut last_plan_seq = 0;
    for seq in 1..=5 {
        peer.send(&standing(seq));
        let plan = peer.plan_for(seq);
        assert_ne!(plan.status, PlanStatus::Fallback, "state {seq}");
        assert!(plan.len >= 2 && plan.seq > last_plan_seq);
        last_plan_seq = plan.seq;
        let t = peer.telemetry_until(|t| t.ticks >= seq);
        assert_eq!(
            (t.ticks, t.states_received, t.plan_seq),
            (seq, seq, plan.seq)
        );
        println!(
            "tick {seq}: {} allocations, {} QP solves ({} by clarabel)",
            t.allocations_last_tick, plan.qp_solves, plan.clarabel_solves
        );
        if seq > 1 {
            // Steady state over iceoryx2: clarabel's one per QP it solves (the dense node
            // solver allocates nothing), plus one `Rc` per loaned sample (plan and telemetry).
            assert_eq!(
                t.allocations_last_tick,
                plan.clarabel_solves as u64 + 2,
                "tick {seq}: {} clarabel solves",
                plan.clarabel_solves
            );
        }
    }

    // A NaN state is answered with a fallback and counted; the controller keeps running.
    let mut bad = standing(6);
    bad.com_vel[0] = f64::NAN;
    peer.send(&bad);
    let plan = peer.plan_for(6);
    assert_eq!(plan.status, PlanStatus::Fallback);
    assert!(plan.len >= 2, "the last valid plan, re-sampled");
    let t = peer.telemetry_until(|t| t.states_received >= 6);
    assert_eq!((t.states_rejected, t.ticks, t.fallbacks), (1, 5, 1));
    peer.send(&standing(7));
    assert_ne!(peer.plan_for(7).status, PlanStatus::Fallback);
    let t = peer.telemetry_until(|t| t.ticks >= 6);
    assert_eq!(t.deadline_misses, 0);
    assert!(t.allocations_max_tick > 0 && t.allocations_total >= t.allocations_max_tick);

    let (status, took) = ctl.terminate(Duration::from_secs(1));
    let log = ctl.log();
    let status = status.unwrap_or_else(|| panic!("still running after {took:?}:\n{log}"));
    assert_eq!(status.code(), Some(0), "{log}");
    println!("SIGTERM -> exit 0 in {took:?}");
    peer.close();
    assert_eq!(leftovers(&prefix), Vec::<PathBuf>::new(), "{log}");
}

#[test]
fn injected_delays_miss_the_deadline_and_fall_back() {
    let prefix = unique_prefix("delay");
    let sets = controller_sets(5.0, &["debug_delay_every=2", "debug_delay_ms=20.0"]);
    let mut ctl = Controller::start(&prefix, &sets);
    let peer = RobotPeer::open(&prefix);
    peer.telemetry_until(|_| true);
    let mut statuses = Vec::new();
    for seq in 1..=6 {
        peer.send(&standing(seq));
        let plan = peer.plan_for(seq);
        statuses.push(plan.status);
        if seq % 2 == 0 {
            assert_eq!(plan.status, PlanStatus::Fallback, "delayed tick {seq}");
            assert_eq!(plan.state_seq, seq);
        }
    }
    let t = peer.telemetry_until(|t| t.ticks >= 6);
    println!("statuses {statuses:?}, telemetry {t:?}");
    assert!(t.deadline_misses >= 3, "{t:?}");
    assert!(t.fallbacks >= 3, "{t:?}");
    assert_eq!(t.watchdog_fallbacks, 0);
    let (status, _) = ctl.terminate(Duration::from_secs(5));
    assert_eq!(status.and_then(|s| s.code()), Some(0), "{}", ctl.log());
    peer.close();
}

#[test]
fn watchdog_answers_a_stalled_tick_first() {
    let prefix = unique_prefix("watchdog");
    let hard_ms = 100.0;
    let stall_ms = 800.0;
    let sets = controller_sets(
        5.0,
        &[
            &format!("hard_deadline_ms={hard_ms:?}"),
            "debug_delay_every=3",
            &format!("debug_delay_ms={stall_ms:?}"),
        ],
    );
    let mut ctl = Controller::start(&prefix, &sets);
    let peer = RobotPeer::open(&prefix);
    peer.telemetry_until(|_| true);
    for seq in 1..=2 {
        peer.send(&standing(seq));
        peer.plan_for(seq);
        peer.telemetry_until(|t| t.ticks >= seq);
    }
    // Tick 3 stalls for 800 ms before its solve: the watchdog answers after 100 ms.
    let sent = Instant::now();
    peer.send(&standing(3));
    let first = peer.plan_for(3);
    let latency = sent.elapsed();
    assert_eq!(first.status, PlanStatus::Fallback);
    // The control thread is still stalled: its telemetry for tick 3 comes later.
    let t = peer.telemetry_until(|t| t.ticks >= 3);
    // (A loaded machine may have delayed an earlier tick past the hard deadline too.)
    assert!(t.watchdog_fallbacks >= 1, "{t:?}");
    assert!(t.fallbacks >= 1);
    println!(
        "watchdog fallback after {latency:?} (hard deadline {hard_ms} ms, stall {stall_ms} ms), \
         control thread done after {:?}",
        sent.elapsed()
    );
    assert!(
        latency < Duration::from_secs_f64(stall_ms * 1e-3),
        "the fallback came from the stalled thread ({latency:?})"
    );
    // Exactly one plan answers state 3: the late one was not published.
    peer.send(&standing(4));
    let after = peer.plans_until(Duration::from_secs(30), |p| p.state_seq == 4);
    assert!(
        after.iter().all(|p| p.state_seq != 3),
        "a second plan for state 3: {:?}",
        plan_seqs(&after)
    );
    assert_eq!(after.last().unwrap().state_seq, 4);
    let (status, _) = ctl.terminate(Duration::from_secs(5));
    assert_eq!(status.and_then(|s| s.code()), Some(0), "{}", ctl.log());
    peer.close();
}
