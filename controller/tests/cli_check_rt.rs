//! `controller check-rt` on this machine: the format of its report and its exit-code contract
//! (not the machine's verdicts, which differ from machine to machine), and the `/dev/shm`
//! estimate against the files the services really create.

use std::process::Command;

use controller::check_rt::shm_estimate;
use controller::ipc::{remove_domain_if_empty, ControllerPorts, Endpoint, WatchdogPorts};
use test_support::process::{assert_no_panic, run_for_errors};
use test_support::{assert_no_leftovers, config_dir, output, robot_file, unique_prefix, RobotPeer};

/// The checks, in the order they are printed.
const NAMES: [&str; 10] = [
    "memory lock",
    "SCHED_FIFO",
    "RT throttling",
    "CPU affinity",
    "CPU isolation",
    "CPU governor",
    "clock source",
    "kernel preemption",
    "/dev/shm",
    "IPC lifetime",
];

fn check_rt(extra: &[&str]) -> (Option<i32>, String, String) {
    let config = config_dir().join("controller_realtime.toml");
    let robot = robot_file();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_controller"));
    cmd.args(["check-rt", "--config", config.to_str().unwrap()])
        .args(["--robot", robot.to_str().unwrap()])
        .args(extra)
        .env("RUST_BACKTRACE", "1");
    output(&mut cmd)
}

/// The verdict of each check in the report `out`, in order; checks the layout on the way.
fn parse_report(out: &str) -> Vec<(String, String)> {
    let mut lines = out.lines();
    let header = lines.next().unwrap_or("");
    assert!(header.starts_with("check-rt: controller file "), "{out}");
    let mut checks: Vec<(String, String)> = Vec::new();
    let mut summary = None;
    for line in lines {
        if let Some(s) = line.strip_prefix("summary: ") {
            summary = Some(s.to_string());
            continue;
        }
        assert!(summary.is_none(), "a line after the summary: {out}");
        if line.trim_start().starts_with("fix: ") {
            let last = checks.last().expect("a fix before any check");
            assert_ne!(last.1, "ok", "a fix under an ok check: {out}");
            checks.push(("fix".into(), String::new()));
            continue;
        }
        let (verdict, rest) = line.split_once(' ').expect("verdict, name, detail");
        assert!(["ok", "warning", "fail"].contains(&verdict), "{line}");
        let name = NAMES
            .iter()
            .find(|n| rest.trim_start().starts_with(*n))
            .unwrap_or_else(|| panic!("unknown check in `{line}`"));
        assert!(
            rest.trim_start().len() > name.len() + 1,
            "no detail: {line}"
        );
        checks.push((name.to_string(), verdict.to_string()));
    }
    // Every check that is not ok has its fix on the next line.
    for w in checks.windows(2) {
        if w[0].0 != "fix" && w[0].1 != "ok" {
            assert_eq!(w[1].0, "fix", "{} has no fix: {out}", w[0].0);
        }
    }
    checks.retain(|c| c.0 != "fix");
    let count = |v: &str| checks.iter().filter(|c| c.1 == v).count();
    let summary = summary.expect("a summary line");
    let expected = format!(
        "{} ok, {} warning, {} fail: ",
        count("ok"),
        count("warning"),
        count("fail")
    );
    assert!(summary.starts_with(&expected), "{summary} vs {expected}");
    checks
}

#[test]
fn check_rt_reports_every_check_and_its_exit_code_follows_the_failures() {
    let (code, out, err) = check_rt(&[
        "--set",
        "controller.runtime.sched_fifo_priority=10",
        "--set",
        "controller.runtime.cpu_affinity=[0]",
    ]);
    assert_no_panic(&err);
    let checks = parse_report(&out);
    let names: Vec<&str> = checks.iter().map(|c| c.0.as_str()).collect();
    assert_eq!(names, NAMES, "{out}");
    let fails = checks.iter().filter(|c| c.1 == "fail").count();
    assert_eq!(code, Some(if fails == 0 { 0 } else { 1 }), "{out}\n{err}");
    assert!(
        out.contains(if fails == 0 {
            "grants what"
        } else {
            "does NOT grant"
        }),
        "{out}"
    );
}

#[test]
fn a_cpu_this_machine_lacks_fails_with_exit_code_1() {
    // CPU 1023 is a valid index (below the kernel's 1024) that no test machine has.
    let (code, out, err) = check_rt(&["--set", "controller.runtime.cpu_affinity=[1023]"]);
    assert_no_panic(&err);
    assert_eq!(code, Some(1), "{out}\n{err}");
    let checks = parse_report(&out);
    assert!(
        checks.contains(&("CPU affinity".into(), "fail".into())),
        "{out}"
    );
    assert!(out.contains("CPU 1023 not online"), "{out}");
}

#[test]
fn check_rt_usage_and_file_errors_exit_2() {
    let dir = test_support::scratch("check-rt");
    let missing = dir.join("missing.toml");
    let (base, robot) = (config_dir().join("controller.toml"), robot_file());
    let cases: &[(&[&str], &str)] = &[
        (&["check-rt", "--frobnicate"], "--frobnicate"),
        (
            &["check-rt", "--set", "scenario.duration_s=1"],
            "no scenario file",
        ),
        (
            &[
                "check-rt",
                "--config",
                missing.to_str().unwrap(),
                "--robot",
                robot.to_str().unwrap(),
            ],
            "missing.toml",
        ),
        (
            &[
                "check-rt",
                "--config",
                base.to_str().unwrap(),
                "--robot",
                robot.to_str().unwrap(),
                "--set",
                "controller.runtime.sched_fifo_priority=120",
            ],
            "runtime.sched_fifo_priority",
        ),
    ];
    for (args, needle) in cases {
        let (code, err) = run_for_errors(env!("CARGO_BIN_EXE_controller"), args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_no_panic(&err);
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// Bytes of the files the prefix has under `/dev/shm`.
fn shm_bytes(prefix: &str) -> u64 {
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .map(|e| e.metadata().map_or(0, |m| m.len()))
        .sum()
}

#[test]
fn the_shm_estimate_covers_the_services_at_their_most_publishers() {
    let prefix = unique_prefix("shm_estimate");
    let endpoint = Endpoint::with_prefix(prefix.clone());
    let used = {
        let controller = ControllerPorts::open(&endpoint).unwrap();
        let watchdog = WatchdogPorts::open(&endpoint).unwrap();
        // The robot side served, and a second one (refused by the controller, but it has its
        // state publisher).
        let robot = RobotPeer::open(&prefix);
        let second = RobotPeer::open(&prefix);
        let used = shm_bytes(&prefix);
        drop((second, robot, watchdog, controller));
        used
    };
    remove_domain_if_empty(&endpoint).unwrap();
    assert_no_leftovers(&prefix);
    let estimate = shm_estimate();
    assert!(used > 0, "no file of {prefix} under /dev/shm");
    assert!(
        estimate >= used,
        "estimate {estimate} below the {used} B used"
    );
    assert!(
        estimate <= 2 * used,
        "estimate {estimate} more than twice the {used} B used"
    );
}
