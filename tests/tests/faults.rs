//! Peer crashes and restarts, across real processes: `controller run` and `sim-bridge --attach`
//! in realtime, one of them ended with SIGKILL mid-walk and started again. Every test gives its
//! processes their own `--ipc-prefix`, reaps them (a guard ends them on panic) and checks that
//! nothing of the prefix is left under `/dev/shm` or `/tmp/iceoryx2`.
//!
//! Assertions are in counts and outcomes (fell or not, sessions, silences noticed, exit codes),
//! never in wall-clock time; the durations measured are printed. The tests run in realtime and
//! are in the nextest test group `realtime` (`.config/nextest.toml`).

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use test_support::coprocess::{attached_bridge, realtime_controller, summary};
use test_support::ipc::clean_after_kill;
use test_support::{
    assert_no_leftovers, leftovers, output, scenario_file, scratch, unique_prefix, workspace_bin,
    Proc,
};

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// Ends a process the test killed, and removes the resources its node left.
fn kill(p: &mut Proc) {
    p.signal(libc::SIGKILL);
    p.finish(Duration::from_secs(10));
}

/// kill -9 of the controller while the robot walks, a new controller 0.3 s later: the bridge
/// notices the silence, the robot goes on with the last plan and then stands, the new
/// controller cleans the dead one's resources at start-up (iceoryx2's dead-node clean-up) and
/// takes over, and the robot walks on to the end of the run without falling.
#[test]
fn realtime_controller_killed_mid_walk_is_replaced_and_the_robot_walks_on() {
    let test = "ctlkill";
    let dir = scratch(test);
    let pre = unique_prefix(test);
    let (c1_log, c2_log, b_log) = (dir.join("c1.log"), dir.join("c2.log"), dir.join("b.log"));
    let mut c1 = realtime_controller(&pre, &[], &c1_log);
    std::thread::sleep(Duration::from_millis(500));
    let out = dir.join("out");
    let mut bridge = attached_bridge(&pre, &scenario_file("walk_forward.toml"), 6.0, &out, &b_log);
    std::thread::sleep(Duration::from_millis(2500));
    assert!(
        bridge.wait_for(Duration::ZERO).is_none(),
        "{}",
        read(&b_log)
    );
    kill(&mut c1);
    assert!(!leftovers(&pre).is_empty(), "the killed controller's files");
    std::thread::sleep(Duration::from_millis(300));
    let mut c2 = realtime_controller(&pre, &[], &c2_log);
    let status = bridge.finish(Duration::from_secs(60));
    let blog = read(&b_log);
    assert!(status.success(), "bridge: {status}\n{blog}");
    let s = summary(&out);
    let rt = &s["realtime"];
    eprintln!(
        "{test}: fell {}, {} silence(s), longest {} s, {} states unanswered, {} stand steps",
        s["fell"],
        rt["controller_silences"],
        rt["longest_silence_s"],
        rt["states_unanswered"],
        s["stand_steps"]
    );
    assert_eq!(s["fell"], false, "{blog}");
    assert!(rt["controller_silences"].as_u64().unwrap() >= 1, "{rt}");
    assert!(rt["states_unanswered"].as_u64().unwrap() >= 1, "{rt}");
    assert!(blog.contains("the controller is silent"), "{blog}");
    assert!(blog.contains("plans again after"), "{blog}");
    let (st, _) = c2.terminate(Duration::from_secs(5));
    let log2 = read(&c2_log);
    assert_eq!(st.and_then(|s| s.code()), Some(0), "{log2}");
    assert!(log2.contains("started"), "the bridge's session: {log2}");
    // The new controller's start removed what the killed one left; its exit and the bridge's
    // removed the rest.
    assert_no_leftovers(&pre);
    let _ = std::fs::remove_dir_all(dir);
}

/// kill -9 of the bridge mid-walk, a new bridge at once: the controller ends the dead bridge's
/// session (its dead-node check finds the publisher gone) and serves the new one from its first
/// state; a second bridge while one is live is refused with a clear error on both sides; after
/// the last exit nothing of the prefix is left.
#[test]
fn realtime_bridge_killed_mid_walk_is_replaced_and_a_second_one_is_refused() {
    let test = "brkill";
    let dir = scratch(test);
    let pre = unique_prefix(test);
    let c_log = dir.join("c.log");
    let mut ctl = realtime_controller(&pre, &[], &c_log);
    std::thread::sleep(Duration::from_millis(500));
    let (out1, log1) = (dir.join("out1"), dir.join("b1.log"));
    let mut b1 = attached_bridge(
        &pre,
        &scenario_file("walk_forward.toml"),
        20.0,
        &out1,
        &log1,
    );
    std::thread::sleep(Duration::from_millis(2000));
    assert!(b1.wait_for(Duration::ZERO).is_none(), "{}", read(&log1));

    // A second bridge while the first walks: refused, and says why.
    let (out2, log2) = (dir.join("out2"), dir.join("b2.log"));
    let mut b2 = attached_bridge(&pre, &scenario_file("walk_forward.toml"), 3.0, &out2, &log2);
    let st2 = b2.finish(Duration::from_secs(30));
    let text2 = read(&log2);
    assert!(!st2.success(), "a second bridge was served:\n{text2}");
    assert!(
        text2.contains("refused: the controller serves another robot side"),
        "{text2}"
    );

    kill(&mut b1);
    let (out3, log3) = (dir.join("out3"), dir.join("b3.log"));
    let mut b3 = attached_bridge(&pre, &scenario_file("walk_forward.toml"), 3.0, &out3, &log3);
    let st3 = b3.finish(Duration::from_secs(60));
    let text3 = read(&log3);
    assert!(st3.success(), "the new bridge: {st3}\n{text3}");
    let s = summary(&out3);
    assert_eq!(s["fell"], false, "{text3}");
    let c = &s["controller"];
    eprintln!(
        "{test}: the new bridge: {} ticks, {} fallbacks; controller sessions started {}, \
         ended {}, refused {}",
        s["ticks"],
        s["fallbacks"],
        c["sessions_started"],
        c["sessions_ended"],
        c["sessions_refused"]
    );
    assert_eq!(c["sessions_started"], 2, "{c}");
    assert!(c["sessions_ended"].as_u64().unwrap() >= 1, "{c}");
    assert!(c["sessions_refused"].as_u64().unwrap() >= 1, "{c}");

    let (st, _) = ctl.terminate(Duration::from_secs(5));
    let clog = read(&c_log);
    assert_eq!(st.and_then(|s| s.code()), Some(0), "{clog}");
    assert!(clog.contains("refused the states of session"), "{clog}");
    assert!(clog.contains("ended: its robot side is gone"), "{clog}");
    assert_no_leftovers(&pre);
    let _ = std::fs::remove_dir_all(dir);
}

/// A controller killed with SIGKILL leaves its iceoryx2 files; `controller cleanup` refuses while
/// a process of the prefix runs, and removes every file of the prefix once none does.
#[test]
fn cleanup_removes_what_a_killed_controller_left() {
    let test = "cleanup";
    let dir = scratch(test);
    let pre = unique_prefix(test);
    let log = dir.join("c.log");
    let mut c = realtime_controller(&pre, &[], &log);
    let cleanup = || {
        output(Command::new(workspace_bin("controller")).args(["cleanup", "--ipc-prefix", &pre]))
    };
    // Wait for its services to exist.
    for _ in 0..500 {
        if !leftovers(&pre).is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(300));
    let (code, _, err) = cleanup();
    assert_eq!(code, Some(1), "refused while running: {err}");
    assert!(err.contains("is still running under this prefix"), "{err}");
    kill(&mut c);
    let left = leftovers(&pre);
    assert!(!left.is_empty(), "a killed controller leaves files");
    let (code, out, err) = cleanup();
    assert_eq!(code, Some(0), "{out}{err}");
    assert!(out.contains("dead node(s) cleaned up"), "{out}");
    eprintln!(
        "{test}: {} file(s) left by the kill; cleanup: {out}",
        left.len()
    );
    assert_no_leftovers(&pre);
    // The default domain is never swept; a missing prefix is a usage error.
    let (code, _, err) = output(Command::new(workspace_bin("controller")).arg("cleanup"));
    assert_eq!(code, Some(2), "{err}");
    if !leftovers(&pre).is_empty() {
        clean_after_kill(&pre);
    }
    let _ = std::fs::remove_dir_all(dir);
}
