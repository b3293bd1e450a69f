//! `controller run` as a real process, driven from the test over iceoryx2 with the co-process
//! contract's settings (the test plays the robot side): one plan per state, bad samples of
//! every kind, injected solve delays, the watchdog, sessions (a second robot side refused, a
//! new one served afresh), SIGTERM and clean-up.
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
        Self::start_with(prefix, sets, &[])
    }

    /// [`Controller::start`] with more arguments.
    fn start_with(prefix: &str, sets: &[String], more: &[&str]) -> Controller {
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
                .args(more)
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
    // Recorded (`--mcap`): the per-tick allocation counts below hold with the recorder on.
    let mcap = std::env::temp_dir().join(format!("{prefix}run.mcap"));
    let mut ctl = Controller::start_with(
        &prefix,
        &controller_sets(0.0, &[]),
        &["--mcap", mcap.to_str().unwrap()],
    );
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
    check_recording(&mcap, &log);
    let _ = std::fs::remove_file(&mcap);
}

/// The smoke run's MCAP file: every state with its plan and outcome (the NaN one rejected and
/// read back as NaN), nothing dropped, the metadata.
fn check_recording(path: &std::path::Path, log: &str) {
    use controller::mcap_log::{read, Outcome};
    let rec = read::open(path).unwrap_or_else(|e| panic!("{e}\n{log}"));
    let seqs: Vec<u64> = rec.ticks.iter().map(|t| t.state.seq).collect();
    assert_eq!(seqs, [1, 2, 3, 4, 5, 6, 7]);
    for t in &rec.ticks {
        let want = if t.state.seq == 6 {
            Outcome::Rejected
        } else {
            Outcome::Ticked
        };
        assert_eq!(
            t.outcome,
            Some((want, t.state.seq == 1)),
            "seq {}",
            t.state.seq
        );
        assert!(t.plan.is_some(), "seq {}", t.state.seq);
    }
    assert!(rec.ticks[5].state.com_vel[0].is_nan());
    assert_eq!(
        rec.ticks[5].plan.as_ref().unwrap().status,
        PlanStatus::Fallback
    );
    assert_eq!(rec.meta("recorder", "dropped"), Some("0"));
    assert_eq!(rec.meta("build", "writer"), Some("controller"));
    assert!(rec
        .meta("configs", "controller.toml")
        .is_some_and(|t| t.contains("[solver]")));
    assert!(log.contains("7 records written, 0 dropped"), "{log}");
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

/// Sessions: a second robot side is refused while the first one's session is live (with the live
/// session named on both sides), a third cannot open its state publisher, and once the first
/// robot side is gone the second one's first state starts a new session from scratch (the
/// contact history, warm start, last valid plan and clock check of the first are forgotten)
/// without an allocation beyond a steady tick's.
#[test]
fn a_second_robot_side_is_refused_then_served_afresh_once_the_first_is_gone() {
    let prefix = unique_prefix("sessions");
    let mut ctl = Controller::start(&prefix, &controller_sets(0.0, &[]));
    let a = RobotPeer::open(&prefix);
    a.telemetry_until(|_| true);
    for seq in 1..=4 {
        a.send(&standing(seq));
        let p = a.plan_for(seq);
        assert_eq!((p.session, p.live_session), (a.session(), a.session()));
        assert_ne!(p.status, PlanStatus::Fallback);
    }

    // B while A is live: refused, and A is still served.
    let b = RobotPeer::open(&prefix);
    b.send(&standing(0));
    let got = b.plans_until(Duration::from_secs(30), |p| p.session == b.session());
    let refusal = got.last().unwrap();
    assert_eq!(refusal.session, b.session(), "{:?}", plan_seqs(&got));
    assert_eq!(
        (refusal.status, refusal.live_session, refusal.len),
        (PlanStatus::Refused, a.session(), 0)
    );
    a.send(&standing(5));
    let p = a.plan_for(5);
    assert_eq!(p.session, a.session());
    assert_ne!(p.status, PlanStatus::Fallback);
    let t = a.telemetry_until(|t| t.sessions_refused >= 1);
    assert_eq!((t.session, t.sessions_started), (a.session(), 1));
    // A third robot side cannot even open its state publisher.
    let third = RobotPeer::try_open(&prefix)
        .err()
        .expect("a third robot side");
    assert!(
        third.to_string().contains("another bridge is connected"),
        "{third}"
    );

    // A goes away: its session ends (port closed, states stopped), B's first state starts anew
    // from t = 0.1 s although A's clock had reached 0.5 s.
    let a_session = a.session();
    a.close();
    let t = b.telemetry_until(|t| t.sessions_ended >= 1);
    assert_eq!(t.session, a_session);
    b.send(&standing(1));
    let first = b.plan_for(1);
    assert_eq!(first.session, b.session());
    assert_ne!(first.status, PlanStatus::Fallback, "a fresh solve");
    assert_eq!(first.t_start, standing(1).t);
    let t = b.telemetry_until(|t| t.session == b.session() && t.ticks >= 6);
    assert_eq!((t.sessions_started, t.sessions_ended), (2, 1));
    assert_eq!(
        t.allocations_last_tick,
        first.clarabel_solves as u64 + 2,
        "the new session's first tick allocates what a steady tick does ({} clarabel solves)",
        first.clarabel_solves
    );
    for seq in 2..=3 {
        b.send(&standing(seq));
        let p = b.plan_for(seq);
        assert_ne!(p.status, PlanStatus::Fallback);
    }
    let log = ctl.log();
    assert!(log.contains("refused the states of session"), "{log}");
    assert!(
        log.contains(&format!("session {:#x} started", b.session())),
        "{log}"
    );
    let (status, _) = ctl.terminate(Duration::from_secs(5));
    assert_eq!(status.and_then(|s| s.code()), Some(0), "{}", ctl.log());
    b.close();
    assert_eq!(leftovers(&prefix), Vec::<PathBuf>::new());
}

/// Bad state samples of every kind: each is answered with the last valid plan (or, for a
/// sequence gap and a time jump, accepted and repaired), counted per kind in the telemetry,
/// with nothing allocated beyond the two loaned samples; good states are served in between.
#[test]
fn bad_samples_are_counted_per_kind_and_answered_with_the_last_valid_plan() {
    let prefix = unique_prefix("badsamples");
    // The rejected states leave the last accepted one 1.2 s behind: not a jump at 2 s. Recorded
    // with one solver thread, and replayed at the end.
    let mcap = std::env::temp_dir().join(format!("{prefix}run.mcap"));
    let mut sets = controller_sets(0.0, &["max_time_jump_s=2.0"]);
    sets.push("controller.solver.threads=1".into());
    let mut ctl = Controller::start_with(&prefix, &sets, &["--mcap", mcap.to_str().unwrap()]);
    let peer = RobotPeer::open(&prefix);
    peer.telemetry_until(|_| true);
    for seq in 1..=2 {
        peer.send(&standing(seq));
        peer.plan_for(seq);
    }
    type Spoil = fn(&mut shared_types::RobotState);
    let bad: [(&str, Spoil); 9] = [
        ("non_finite", |s| s.com_vel[0] = f64::NAN),
        ("non_finite", |s| s.cop[1] = f64::INFINITY),
        ("out_of_range", |s| s.com_pos[0] = 1e6),
        ("time_backwards", |s| s.t = 0.05),
        ("seq_not_increasing", |s| s.seq -= 1),
        ("contact_inconsistent", |s| s.feet[0].in_contact = 2),
        ("contact_inconsistent", |s| s.feet[0].pos[1] = -0.3),
        ("no_contact", |s| {
            s.feet[0].in_contact = 0;
            s.feet[1].in_contact = 0
        }),
        ("no_session", |_| {}),
    ];
    let mut seq = 2;
    for (kind, spoil) in bad {
        seq += 1;
        let mut s = standing(seq);
        spoil(&mut s);
        if kind == "no_session" {
            peer.send_raw(&s);
        } else {
            peer.send(&s);
        }
        let got = peer.plans_until(Duration::from_secs(30), |p| {
            p.state_seq == s.seq && p.status == PlanStatus::Fallback
        });
        let p = got.last().unwrap();
        assert_eq!(
            (p.state_seq, p.status),
            (s.seq, PlanStatus::Fallback),
            "{kind}: {:?}",
            plan_seqs(&got)
        );
        assert!(p.len >= 2, "{kind}: the last valid plan, re-sampled");
        let t = peer.telemetry_until(|t| t.plan_seq >= p.seq);
        assert_eq!(t.allocations_last_tick, 2, "{kind}: only the two loans");
        if kind == "seq_not_increasing" {
            seq -= 1;
        }
    }
    // A gap of three sequence numbers of the session (the session-0 state's is not one of
    // them), then a time jump of 5 s: accepted, repaired, counted.
    seq += 3;
    peer.send(&standing(seq));
    assert_ne!(peer.plan_for(seq).status, PlanStatus::Fallback);
    seq += 1;
    let mut jump = standing(seq);
    jump.t += 5.0;
    peer.send(&jump);
    let p = peer.plan_for(seq);
    assert_ne!(p.status, PlanStatus::Fallback);
    assert_eq!(p.t_start, jump.t);
    let t = peer.telemetry_until(|t| t.plan_seq >= p.seq);
    let r = t.rejections;
    assert_eq!(
        [
            r.non_finite,
            r.out_of_range,
            r.time_backwards,
            r.seq_not_increasing,
            r.contact_inconsistent,
            r.no_contact,
            r.no_session,
            r.seq_gaps,
            r.time_jumps
        ],
        [2, 1, 1, 1, 2, 1, 1, 3, 1],
        "{t:?}"
    );
    assert_eq!(t.states_rejected, 9);
    let log = ctl.log();
    assert!(
        log.contains("state samples: "),
        "rejections are logged: {log}"
    );
    let (status, _) = ctl.terminate(Duration::from_secs(5));
    assert_eq!(status.and_then(|s| s.code()), Some(0), "{}", ctl.log());
    peer.close();
    // The replay answers every rejection as the controller did (the MPC's check, or before
    // the MPC for the sequence number and session 0) and repeats the time jump's reset.
    let opts = controller::replay::ReplayOptions {
        file: mcap.clone(),
        ..Default::default()
    };
    let mut out = Vec::new();
    let r = controller::replay::replay(&opts, &mut out);
    let out = String::from_utf8_lossy(&out);
    let r = r.unwrap_or_else(|e| panic!("{e}\n{out}"));
    assert!(r.all_match(), "{out}");
    assert_eq!((r.states, r.compared, r.sessions), (13, 13, 1), "{out}");
    let _ = std::fs::remove_file(&mcap);
}
