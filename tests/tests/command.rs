//! Live velocity commands and the controlled stop, end to end (issue 20, parts 3 and 5):
//! `controller run` and `sim-bridge --attach` in realtime, driven by `controller cmd` as a
//! joystick node would, or stopped by SIGTERM. Every test gives its processes their own
//! `--ipc-prefix`, reaps them (a guard ends them on panic) and checks that nothing of the prefix
//! is left under `/dev/shm` or `/tmp/iceoryx2`.
//!
//! What the robot did is read from the bridge's outputs: `log.csv` logs, per 1 ms step, the
//! velocity reference of the plan being executed (the one the controller applied), so the
//! windows of each command are found in the log itself, whatever the wall-clock timing of the
//! commands was. Assertions are in outcomes and counts, never in wall-clock time. The tests run
//! in realtime and are in the nextest test group `realtime` (`.config/nextest.toml`).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use test_support::coprocess::{attached_bridge, realtime_controller, summary};
use test_support::{
    assert_no_leftovers, config_dir, output, robot_file, scenario_file, scratch, unique_prefix,
    workspace_bin, Csv, Proc,
};

/// `controller cmd ARGS --ipc-prefix PREFIX`: exit code and output.
fn cmd(prefix: &str, args: &[&str]) -> (Option<i32>, String) {
    let (code, out, err) = output(
        Command::new(workspace_bin("controller"))
            .arg("cmd")
            .args(args)
            .args(["--ipc-prefix", prefix]),
    );
    (code, format!("{out}{err}"))
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// A standing scenario: zero velocity throughout, so any motion is the commands'.
fn standing_scenario(dir: &Path) -> PathBuf {
    let p = dir.join("stand_for_commands.toml");
    let text = format!(
        "name = \"stand_for_commands\"\nduration_s = 1.0\nclock = \"realtime\"\n\
         robot = {:?}\ncontroller = {:?}\nsimulator = \"reduced\"\n\n\
         [[velocity]]\nstart_s = 0.0\nvel_mps = [0.0, 0.0]\n",
        robot_file().display().to_string(),
        config_dir()
            .join("controller_realtime.toml")
            .display()
            .to_string(),
    );
    std::fs::write(&p, text).unwrap();
    p
}

/// One 1 ms step of `log.csv`.
#[derive(Clone, Copy, Debug)]
struct Step {
    t: f64,
    com_vel: [f64; 2],
    contact: [bool; 2],
    vel_ref: [f64; 2],
}

fn read_log(out: &Path) -> Vec<Step> {
    Csv::read(&out.join("log.csv"))
        .rows()
        .map(|r| Step {
            t: r.get("t"),
            com_vel: [r.get("com_vx"), r.get("com_vy")],
            contact: [
                r.get::<u8>("left_contact") == 1,
                r.get::<u8>("right_contact") == 1,
            ],
            vel_ref: [r.get("vel_ref_x"), r.get("vel_ref_y")],
        })
        .collect()
}

/// The runs of equal velocity reference in the log, in order: (reference, first step, end).
fn windows(log: &[Step]) -> Vec<([f64; 2], usize, usize)> {
    let mut w: Vec<([f64; 2], usize, usize)> = Vec::new();
    for (i, s) in log.iter().enumerate() {
        match w.last_mut() {
            Some((v, _, end)) if *v == s.vel_ref => *end = i + 1,
            _ => w.push((s.vel_ref, i, i + 1)),
        }
    }
    w
}

/// Mean CoM velocity over `steps`.
fn mean_vel(steps: &[Step]) -> [f64; 2] {
    let n = steps.len().max(1) as f64;
    [0, 1].map(|i| steps.iter().map(|s| s.com_vel[i]).sum::<f64>() / n)
}

/// Steps per second of simulated time (the log's 1 ms steps).
const PER_S: usize = 1000;

/// The robot stands, is driven through `controller cmd` from 0 to 0.2 m/s forward, to 0.1 m/s
/// sideways and back to 0, and follows without falling.
///
/// Tolerance: the CoM velocity oscillates within every step (it swings over the stance foot);
/// over the last 2 s of a window (four steps or more, the transient of the change of reference
/// behind it) its mean is within 0.05 m/s of the reference on the commanded axis and 0.05 m/s of
/// zero on the other: a quarter of the forward command, half of the sideways one, well apart
/// from standing still (0) and from the previous command.
#[test]
fn realtime_the_robot_follows_velocity_commands_from_the_cli() {
    let test = "cmdwalk";
    let dir = scratch(test);
    let pre = unique_prefix(test);
    let (c_log, b_log, out) = (dir.join("c.log"), dir.join("b.log"), dir.join("out"));
    let scenario = standing_scenario(&dir);
    // One `controller cmd` follows the other: the command time-out spans the gap between them
    // (a process start and its first telemetry sample) also on a loaded machine.
    let sets = ["controller.runtime.command_timeout_ms=1000.0"];
    let mut ctl = realtime_controller(&pre, &sets, &c_log);
    let mut bridge = attached_bridge(&pre, &scenario, 16.0, &out, &b_log);
    // The commands need a running controller (cmd says so otherwise) and a standing robot.
    std::thread::sleep(Duration::from_millis(1500));
    let mut said = Vec::new();
    for (vx, vy, secs) in [("0.2", "0", "4"), ("0", "0.1", "4"), ("0", "0", "2")] {
        let (code, text) = cmd(&pre, &["--vel", vx, vy, "--for", secs]);
        assert_eq!(code, Some(0), "{text}\n{}", read(&c_log));
        said.push(text);
    }
    assert!(
        said[0].contains("the controller tracks [0.200, 0.000] m/s"),
        "{}",
        said[0]
    );
    let status = bridge.finish(Duration::from_secs(60));
    let blog = read(&b_log);
    assert!(status.success(), "bridge: {status}\n{blog}");
    let (st, _) = ctl.terminate(Duration::from_secs(5));
    let clog = read(&c_log);
    assert_eq!(st.and_then(|s| s.code()), Some(0), "{clog}");
    assert!(clog.contains("velocity command live"), "{clog}");

    let s = summary(&out);
    assert_eq!(s["fell"], false, "{blog}");
    // The controller's counters, as its last telemetry has them: 20 commands a second for 10 s,
    // none clamped, and the last one timed out before the end of the run (the final zero).
    let c = &s["controller"];
    assert!(c["commands_received"].as_u64().unwrap() >= 150, "{c}");
    assert_eq!(c["commands_clamped"], 0, "{c}");
    assert_eq!(c["command_timeouts"], 1, "{c}");
    assert_eq!(c["vel_source"], "TimedOut", "{c}");
    let log = read_log(&out);
    let w = windows(&log);
    let refs: Vec<[f64; 2]> = w.iter().map(|x| x.0).collect();
    eprintln!(
        "{test}: reference windows {:?}",
        w.iter()
            .map(|(v, a, b)| (v, log[*a].t, log[b - 1].t))
            .collect::<Vec<_>>()
    );
    assert_eq!(
        refs,
        [[0.0, 0.0], [0.2, 0.0], [0.0, 0.1], [0.0, 0.0]],
        "the applied references in order"
    );
    let last_2s = |(_, a, b): ([f64; 2], usize, usize)| {
        assert!(b - a >= 3 * PER_S, "a window of {} steps", b - a);
        mean_vel(&log[b - 2 * PER_S..b])
    };
    let fwd = last_2s(w[1]);
    let side = last_2s(w[2]);
    let (_, a, b) = w[3];
    let rest = mean_vel(&log[a.max(b.saturating_sub(PER_S))..b]);
    eprintln!("{test}: mean CoM velocity forward {fwd:?}, sideways {side:?}, at the end {rest:?}");
    assert!(
        (fwd[0] - 0.2).abs() < 0.05 && fwd[1].abs() < 0.05,
        "{fwd:?}"
    );
    assert!(
        (side[1] - 0.1).abs() < 0.05 && side[0].abs() < 0.05,
        "{side:?}"
    );
    assert!(rest[0].abs() < 0.03 && rest[1].abs() < 0.03, "{rest:?}");
    assert_no_leftovers(&pre);
    let _ = std::fs::remove_dir_all(dir);
}

/// The robot walks (`walk_forward.toml`, 0.2 m/s); `stop` ends the controller (SIGTERM or
/// `controller cmd --stop`). The controller exits with code 0 once the robot is at rest in
/// double support; the bridge (attached) runs on to the end of the scenario and the robot stands
/// without falling.
fn stop_while_walking(test: &str, stop: impl FnOnce(&str, &mut Proc)) {
    let dir = scratch(test);
    let pre = unique_prefix(test);
    let (c_log, b_log, out) = (dir.join("c.log"), dir.join("b.log"), dir.join("out"));
    let mut ctl = realtime_controller(&pre, &[], &c_log);
    let scenario = scenario_file("walk_forward.toml");
    let mut bridge = attached_bridge(&pre, &scenario, 10.0, &out, &b_log);
    std::thread::sleep(Duration::from_millis(3500));
    assert!(
        bridge.wait_for(Duration::ZERO).is_none(),
        "{}",
        read(&b_log)
    );
    stop(&pre, &mut ctl);
    let st = ctl.finish(Duration::from_secs(15));
    let clog = read(&c_log);
    assert_eq!(st.code(), Some(0), "{clog}");
    assert!(clog.contains("at rest in double support"), "{clog}");
    let status = bridge.finish(Duration::from_secs(60));
    let blog = read(&b_log);
    assert!(status.success(), "bridge: {status}\n{blog}");
    let s = summary(&out);
    assert_eq!(s["fell"], false, "{blog}");

    let log = read_log(&out);
    // The scenario asks for 0.2 m/s throughout: the zero reference is the stop's.
    let stop_at = log
        .iter()
        .position(|s| s.t > 0.5 && s.vel_ref == [0.0, 0.0])
        .expect("the stop's zero reference in the log");
    let before = mean_vel(&log[stop_at.saturating_sub(PER_S)..stop_at]);
    assert!(before[0] > 0.1, "walking when stopped: {before:?}");
    // The state the last plan answered: at rest in double support (the controller's
    // criterion), and the robot stands from there to the end.
    let plans = Csv::read(&out.join("plans.csv"));
    let t_last: f64 = plans.rows().last().expect("plans").get("t_state");
    let last = log
        .iter()
        .position(|s| s.t >= t_last - 1e-6)
        .expect("the last plan's state in the log");
    let at = log[last];
    let speed = at.com_vel[0].hypot(at.com_vel[1]);
    eprintln!(
        "{test}: stopped at t = {:.2} s walking at {before:?}; last plan at t = {t_last:.2} s, \
         CoM speed {speed:.4} m/s; end {:?}",
        log[stop_at].t,
        log.last().map(|s| s.com_vel)
    );
    assert!(t_last > log[stop_at].t, "plans after the stop");
    assert!(speed < controller::command::REST_SPEED_MPS, "{at:?}");
    assert!(
        log[last..].iter().all(|s| s.contact == [true, true]),
        "no step after the controller left"
    );
    let end = mean_vel(&log[log.len() - PER_S..]);
    assert!(end[0].abs() < 0.01 && end[1].abs() < 0.01, "{end:?}");
    assert_no_leftovers(&pre);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn realtime_sigterm_while_walking_stops_the_robot_at_rest_first() {
    stop_while_walking("stopterm", |_, ctl| ctl.signal(libc::SIGTERM));
}

#[test]
fn realtime_cmd_stop_while_walking_stops_the_robot_at_rest_first() {
    stop_while_walking("stopcmd", |pre, _| {
        let (code, text) = cmd(pre, &["--stop"]);
        assert_eq!(code, Some(0), "{text}");
        assert!(text.contains("the controller exited"), "{text}");
    });
}
