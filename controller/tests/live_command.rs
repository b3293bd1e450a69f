//! Live velocity commands and the controlled stop, across real processes: `controller run`, the
//! test playing the robot side over iceoryx2 ([`RobotPeer`]), and `controller cmd` as the
//! joystick. The rules themselves are unit-tested in `controller::command`; here the controller
//! applies them to what it plans, publishes them in its telemetry, and exits as they say.
//!
//! Every test starts its own controller with its own `--ipc-prefix` and reaps it. Assertions are
//! on plans, telemetry, logs and exit codes. The one wait on the wall clock (the command
//! time-out) sleeps well past the configured time-out, and the live command is checked well
//! within it (`command_timeout_ms` is raised for that).

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use shared_types::{RobotState, Telemetry, VelocitySource};
use test_support::{
    controller_file, leftovers, output, robot, robot_file, standing, unique_prefix, Proc, RobotPeer,
};

/// `controller run` with its log in a file.
struct Controller {
    proc: Proc,
    log: PathBuf,
}

impl Controller {
    fn start(prefix: &str, runtime: &[&str]) -> Controller {
        let log = std::env::temp_dir().join(format!("{prefix}controller.log"));
        let mut sets = vec!["controller.runtime.mlockall=false".to_string()];
        sets.extend(runtime.iter().map(|kv| format!("controller.runtime.{kv}")));
        let proc = Proc::spawn(
            "controller",
            Command::new(env!("CARGO_BIN_EXE_controller"))
                .arg("run")
                .arg("--config")
                .arg(controller_file())
                .arg("--robot")
                .arg(robot_file())
                .args(sets.iter().flat_map(|s| ["--set", s.as_str()]))
                .args(["--ipc-prefix", prefix])
                .env("RUST_LOG", "info")
                .stdout(Stdio::null())
                .stderr(std::fs::File::create(&log).unwrap()),
        );
        Controller { proc, log }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits for the exit (at most `limit`) and checks the exit code is 0; returns the log.
    fn exits_cleanly(&mut self, limit: Duration) -> String {
        let status = self.proc.wait_for(limit);
        let log = self.log();
        let status = status.unwrap_or_else(|| panic!("still running after {limit:?}:\n{log}"));
        assert_eq!(status.code(), Some(0), "{log}");
        log
    }
}

/// `controller cmd ARGS --ipc-prefix PREFIX`: exit code and stdout (stderr appended).
fn cmd(prefix: &str, args: &[&str]) -> (Option<i32>, String) {
    let (code, out, err) = output(
        Command::new(env!("CARGO_BIN_EXE_controller"))
            .arg("cmd")
            .args(args)
            .args(["--ipc-prefix", prefix]),
    );
    (code, format!("{out}{err}"))
}

/// State `seq` of a robot standing still, its robot side asking for `vel_ref`.
fn state(seq: u64, vel_ref: [f64; 2]) -> RobotState {
    RobotState {
        vel_ref,
        ..standing(seq)
    }
}

/// State `seq` of a robot moving forward at 0.2 m/s on both feet: never at rest.
fn moving(seq: u64) -> RobotState {
    RobotState {
        com_vel: [0.2, 0.0],
        vel_ref: [0.2, 0.0],
        ..standing(seq)
    }
}

const SCENARIO: [f64; 2] = [0.1, 0.0];

/// Sends state `seq` asking for `vel_ref`; returns its plan's velocity reference and the
/// telemetry of its tick.
fn answer(peer: &RobotPeer, seq: u64, vel_ref: [f64; 2]) -> ([f64; 2], Telemetry) {
    peer.send(&state(seq, vel_ref));
    let plan = peer.plan_for(seq);
    let t = peer.telemetry_until(|t| t.plan_seq >= plan.seq);
    eprintln!(
        "state {seq}: plan vel_ref {:?}, {:?}, {} allocations",
        plan.vel_ref, t.vel_source, t.allocations_last_tick
    );
    if seq > 1 {
        // The commands drained with the tick (a new publisher connected before it) allocate
        // nothing: clarabel's one per QP it solves, one `Rc` per loaned sample (see run_ipc.rs).
        assert_eq!(
            t.allocations_last_tick,
            plan.clarabel_solves as u64 + 2,
            "state {seq}"
        );
    }
    (plan.vel_ref, t)
}

#[test]
fn live_commands_override_are_clamped_time_out_and_are_released() {
    let prefix = unique_prefix("livecmd");
    let mut ctl = Controller::start(&prefix, &["command_timeout_ms=1500.0"]);
    let peer = RobotPeer::open(&prefix);
    peer.telemetry_until(|_| true);
    let max = robot().limits.max_velocity();
    let mut seq = 0;
    let mut tick = |peer: &RobotPeer, vel_ref: [f64; 2]| {
        seq += 1;
        answer(peer, seq, vel_ref)
    };

    // No command: the robot side's reference.
    let (v, t) = tick(&peer, SCENARIO);
    assert_eq!((v, t.vel_source), (SCENARIO, VelocitySource::RobotSide));
    assert_eq!(t.vel_ref, SCENARIO);

    // A command above the limit: applied clamped, said so by the CLI and the log.
    let (code, out) = cmd(&prefix, &["--vel", "0.5", "-0.02", "--once"]);
    assert_eq!(code, Some(0), "{out}");
    assert!(
        out.contains("clamped to the robot's limits.max_velocity"),
        "{out}"
    );
    let (v, t) = tick(&peer, SCENARIO);
    assert_eq!(v, [max[0], -0.02]);
    assert_eq!(t.vel_source, VelocitySource::Command);
    assert_eq!((t.commands_received, t.commands_clamped), (1, 1));
    // Silent for longer than the time-out: zero, and zero it stays.
    std::thread::sleep(Duration::from_millis(1800));
    let (v, t) = tick(&peer, SCENARIO);
    assert_eq!((v, t.vel_source), ([0.0; 2], VelocitySource::TimedOut));
    assert_eq!(t.command_timeouts, 1);
    let (v, _) = tick(&peer, SCENARIO);
    assert_eq!(v, [0.0; 2]);
    // Released: the robot side's reference again.
    let (code, out) = cmd(&prefix, &["--release"]);
    assert_eq!(code, Some(0), "{out}");
    let (v, t) = tick(&peer, SCENARIO);
    assert_eq!((v, t.vel_source), (SCENARIO, VelocitySource::RobotSide));
    // Within the limits: applied as commanded.
    let (code, out) = cmd(&prefix, &["--vel", "0.05", "0", "--once"]);
    assert_eq!(code, Some(0), "{out}");
    assert!(!out.contains("clamped"), "{out}");
    let (v, t) = tick(&peer, SCENARIO);
    assert_eq!((v, t.vel_source), ([0.05, 0.0], VelocitySource::Command));
    assert_eq!(t.commands_clamped, 1);

    // A new robot side starts with no live command.
    peer.close();
    let peer = RobotPeer::open(&prefix);
    let mut seq = 0;
    let mut tick = |peer: &RobotPeer, vel_ref: [f64; 2]| {
        seq += 1;
        answer(peer, seq, vel_ref)
    };
    let (v, t) = tick(&peer, SCENARIO);
    assert_eq!((v, t.vel_source), (SCENARIO, VelocitySource::RobotSide));

    // Standing still with a zero reference: at rest, so a stop exits at once.
    for _ in 0..3 {
        tick(&peer, [0.0; 2]);
    }
    let (code, out) = cmd(&prefix, &["--stop"]);
    assert_eq!(code, Some(0), "{out}");
    assert!(out.contains("the controller exited"), "{out}");
    let log = ctl.exits_cleanly(Duration::from_secs(5));
    for line in [
        "velocity command live",
        "clamped to [0.300, -0.020] m/s",
        "velocity command timed out",
        "velocity command released",
        "at rest in double support",
    ] {
        assert!(log.contains(line), "`{line}` not in the log:\n{log}");
    }
    peer.close();
    assert_eq!(leftovers(&prefix), Vec::<PathBuf>::new(), "{log}");
}

/// Sends moving states and checks each is answered with a zero reference (the stop's), while
/// the controller keeps running.
fn serves_with_zero_reference(peer: &RobotPeer, ctl: &mut Controller, seqs: std::ops::Range<u64>) {
    for seq in seqs {
        peer.send(&moving(seq));
        let plan = peer.plan_for(seq);
        assert_eq!(plan.vel_ref, [0.0; 2], "state {seq}");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(ctl.proc.wait_for(Duration::ZERO).is_none(), "{}", ctl.log());
}

/// Sends moving states (from number 2 on) until one is answered with the stop's zero reference
/// (the stop is seen by the loop between two states); returns its number.
fn until_stopping(peer: &RobotPeer) -> u64 {
    for seq in 2..100 {
        peer.send(&moving(seq));
        if peer.plan_for(seq).vel_ref == [0.0; 2] {
            return seq;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("no stop seen after 100 states");
}

/// A session outlives a stall of the test on a loaded machine: only the stop ends it here.
const LONG_SESSION: &str = "session_timeout_ms=2000.0";

#[test]
fn a_stop_waits_for_rest_and_a_second_signal_or_stop_now_exits_at_once() {
    // SIGTERM while the robot moves: the controller serves on with a zero reference; the
    // second SIGTERM ends it.
    let prefix = unique_prefix("stopsig");
    let mut ctl = Controller::start(&prefix, &[LONG_SESSION]);
    let peer = RobotPeer::open(&prefix);
    peer.telemetry_until(|_| true);
    peer.send(&moving(1));
    assert_eq!(peer.plan_for(1).vel_ref, [0.2, 0.0]);
    ctl.proc.signal(libc::SIGTERM);
    let seq = until_stopping(&peer);
    serves_with_zero_reference(&peer, &mut ctl, seq + 1..seq + 6);
    let t = peer.telemetry_until(|t| t.ticks >= seq + 5);
    assert_eq!(t.vel_source, VelocitySource::Stopping);
    ctl.proc.signal(libc::SIGTERM);
    let log = ctl.exits_cleanly(Duration::from_secs(5));
    assert!(log.contains("a second signal: exiting at once"), "{log}");
    peer.close();
    assert_eq!(leftovers(&prefix), Vec::<PathBuf>::new(), "{log}");

    // `cmd --stop` while the robot moves (it waits for the exit in the background), then
    // `cmd --stop --now`: both return once the controller is gone.
    let prefix = unique_prefix("stopcmd");
    let mut ctl = Controller::start(&prefix, &[LONG_SESSION]);
    let peer = RobotPeer::open(&prefix);
    peer.telemetry_until(|_| true);
    peer.send(&moving(1));
    peer.plan_for(1);
    let stop_out = std::env::temp_dir().join(format!("{prefix}stop.out"));
    let mut stop = Proc::spawn(
        "controller cmd --stop",
        Command::new(env!("CARGO_BIN_EXE_controller"))
            .args(["cmd", "--stop", "--ipc-prefix", &prefix])
            .stdout(std::fs::File::create(&stop_out).unwrap()),
    );
    let seq = until_stopping(&peer);
    serves_with_zero_reference(&peer, &mut ctl, seq + 1..seq + 6);
    let (code, out) = cmd(&prefix, &["--stop", "--now"]);
    assert_eq!(code, Some(0), "{out}");
    let log = ctl.exits_cleanly(Duration::from_secs(5));
    assert!(log.contains("`stop now` command: exiting at once"), "{log}");
    let status = stop.finish(Duration::from_secs(5));
    let stop_text = std::fs::read_to_string(&stop_out).unwrap_or_default();
    assert!(status.success(), "{stop_text}");
    assert!(stop_text.contains("the controller exited"), "{stop_text}");
    peer.close();
    assert_eq!(leftovers(&prefix), Vec::<PathBuf>::new(), "{log}");

    // A robot that does not come to rest: the stop ends at runtime.stop_timeout_s.
    let prefix = unique_prefix("stoptmo");
    let mut ctl = Controller::start(&prefix, &["stop_timeout_s=0.5", LONG_SESSION]);
    let peer = RobotPeer::open(&prefix);
    peer.telemetry_until(|_| true);
    peer.send(&moving(1));
    peer.plan_for(1);
    ctl.proc.signal(libc::SIGTERM);
    let mut seq = 1;
    let status = loop {
        if let Some(s) = ctl.proc.wait_for(Duration::ZERO) {
            break s;
        }
        assert!(
            seq < 1000,
            "still running after {seq} states:\n{}",
            ctl.log()
        );
        seq += 1;
        peer.send(&moving(seq));
        let _ = peer.plans_until(Duration::from_millis(50), |p| p.state_seq == seq);
    };
    let log = ctl.log();
    assert_eq!(status.code(), Some(0), "{log}");
    assert!(
        log.contains("not at rest after runtime.stop_timeout_s"),
        "{log}"
    );
    peer.close();
    assert_eq!(leftovers(&prefix), Vec::<PathBuf>::new(), "{log}");
}

#[test]
fn with_no_session_a_stop_exits_at_once_and_cmd_needs_a_controller() {
    let prefix = unique_prefix("stopnone");
    let (code, out) = cmd(&prefix, &["--vel", "0.1", "0", "--once"]);
    assert_eq!(code, Some(1), "{out}");
    assert!(out.contains("no controller is running under"), "{out}");
    assert!(out.contains(&prefix), "{out}");
    let mut ctl = Controller::start(&prefix, &[]);
    // Ready once its telemetry is there; a robot side's ports without states are no session.
    let peer = RobotPeer::open(&prefix);
    peer.telemetry_until(|_| true);
    let (code, out) = cmd(&prefix, &["--stop"]);
    assert_eq!(code, Some(0), "{out}");
    let log = ctl.exits_cleanly(Duration::from_secs(5));
    assert!(log.contains("no live session: exiting"), "{log}");
    peer.close();
    assert_eq!(leftovers(&prefix), Vec::<PathBuf>::new(), "{log}");
    for bad in [
        &["--vel", "0.1"][..],
        &["--vel", "x", "0"],
        &["--vel", "0.1", "0", "--release"],
        &["--now"],
        &["--release", "--once"],
        &["--stop", "--once"],
        &["--vel", "0.1", "0", "--rate", "0"],
    ] {
        let (code, out) = cmd(&prefix, bad);
        assert_eq!(code, Some(2), "{bad:?}: {out}");
    }
}
