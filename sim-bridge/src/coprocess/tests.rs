use std::path::Path;

use shared_types::protocol::{self, controller_side};
use shared_types::{Plan, RobotState, Telemetry};

use super::*;

#[test]
fn prefixes_are_unique_and_valid() {
    let a = unique_prefix();
    let b = unique_prefix();
    assert_ne!(a, b);
    assert!(a.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
    IpcNames {
        prefix: a,
        root: services::DEFAULT_ROOT.into(),
    }
    .endpoint()
    .config()
    .unwrap();
}

#[test]
fn child_arguments() {
    let cmd = ControllerCommand {
        program: "/x/controller".into(),
        config: "c.toml".into(),
        robot: "r.toml".into(),
        names: IpcNames {
            prefix: "p_".into(),
            root: "root".into(),
        },
        dump_miqp: Some("d".into()),
        mcap: Some("c.mcap".into()),
        overrides: vec!["controller.solver.threads=1".into()],
    };
    assert_eq!(
        cmd.args().join(" "),
        "run --config c.toml --robot r.toml --ipc-prefix p_ --service-root root \
         --dump-miqp d --mcap c.mcap --set controller.solver.threads=1"
    );
}

#[test]
fn missing_controller_binary_is_a_clear_error() {
    let cmd = ControllerCommand {
        program: "/nonexistent/controller".into(),
        config: "c.toml".into(),
        robot: "r.toml".into(),
        names: IpcNames::fresh(),
        dump_miqp: None,
        mcap: None,
        overrides: Vec::new(),
    };
    let e = ControllerProcess::spawn(&cmd, DEFAULT_GRACE)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("/nonexistent/controller") && e.contains("--controller-bin"),
        "{e}"
    );
}

#[test]
fn steady_state_allocations_from_telemetry() {
    let mut tr = TelemetryTracker::default();
    let tel = |ticks: u64, last: u64, total: u64, max: u64| Telemetry {
        ticks,
        allocations_last_tick: last,
        allocations_total: total,
        allocations_max_tick: max,
        ..Telemetry::default()
    };
    tr.add(tel(0, 0, 0, 0)); // ready
    tr.add(tel(1, 40, 0, 0)); // start-up tick: not in the total
    tr.add(tel(2, 3, 3, 3));
    tr.add(tel(3, 1, 4, 3));
    tr.add(tel(5, 2, 8, 3)); // tick 4 was missed: only its maximum is known
    tr.add(tel(6, 2, 10, 3));
    let r = tr.report().unwrap();
    assert_eq!(r.samples, 6);
    assert_eq!(r.allocations, Some((3, 2.0)));
    assert_eq!(r.last.ticks, 6);
}

/// A real child that ignores SIGTERM is killed after the grace period and reaped.
#[test]
fn stubborn_child_is_killed_after_the_grace_period() {
    let dir = std::env::temp_dir().join(format!("sb-stubborn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("controller");
    std::fs::write(
        &script,
        "#!/bin/sh\ntrap '' TERM\nwhile :; do sleep 0.05; done\n",
    )
    .unwrap();
    std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let cmd = ControllerCommand {
        program: script,
        config: "c".into(),
        robot: "r".into(),
        names: IpcNames::fresh(),
        dump_miqp: None,
        mcap: None,
        overrides: Vec::new(),
    };
    let mut p = ControllerProcess::spawn(&cmd, Duration::from_millis(200)).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    assert!(p.exited().is_none());
    let e = p.terminate().unwrap();
    assert!(e.killed, "{e:?}");
    assert_eq!(e.signal, Some(libc::SIGKILL));
    assert!(e.exit_ms.unwrap() >= 200.0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A child that exits on SIGTERM is reaped with its status.
#[test]
fn child_ended_by_sigterm() {
    let cmd = ControllerCommand {
        program: "/bin/sleep".into(),
        config: "c".into(),
        robot: "r".into(),
        names: IpcNames::fresh(),
        dump_miqp: None,
        mcap: None,
        overrides: Vec::new(),
    };
    // `sleep run --config ...` fails at once: its exit is reported, not waited for.
    let mut p = ControllerProcess::spawn(&cmd, DEFAULT_GRACE).unwrap();
    let t = Instant::now();
    while p.exited().is_none() && t.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let e = p.exited().expect("sleep with bad arguments exits");
    assert_ne!(e.code, Some(0));
    assert!(!e.killed);
}

/// A stand-in controller on its own thread and node: answers the newest state with a stand
/// plan (over the real services and settings), then publishes telemetry.
fn fake_controller(names: IpcNames, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let endpoint = names.endpoint();
        let (node, _) = protocol::create_node(&endpoint, "fake_controller").unwrap();
        let state_sub = controller_side::state_subscriber(&node, &endpoint).unwrap();
        let listener = controller_side::state_listener(&node, &endpoint).unwrap();
        let plan_pub = controller_side::plan_publisher(&node, &endpoint).unwrap();
        let notifier = controller_side::plan_notifier(&node, &endpoint).unwrap();
        let tele_pub = controller_side::telemetry_publisher(&node, &endpoint).unwrap();
        let mut t = Telemetry::default();
        tele_pub.send_copy(t).unwrap();
        let mut stand = crate::test_support::StandSource::new(0.1);
        let mut plan = Plan::default();
        while !stop.load(Ordering::Relaxed) {
            listener
                .timed_wait(|_| {}, Duration::from_millis(10))
                .unwrap();
            let mut newest = None;
            while let Some(s) = state_sub.receive().unwrap() {
                newest = Some(*s);
            }
            let Some(state) = newest else { continue };
            stand.plan(&state, &mut plan).unwrap();
            plan.session = state.session;
            plan.solve_time_us = 100;
            plan_pub.send_copy(plan).unwrap();
            notifier.notify().unwrap();
            t.ticks += 1;
            t.states_received = state.seq + 1;
            t.plan_seq = plan.seq;
            tele_pub.send_copy(t).unwrap();
        }
        t.ticks
    })
}

fn no_leftovers(prefix: &str) {
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        let left = leftovers(Path::new(dir), prefix);
        assert!(left.is_empty(), "left behind: {left:?}");
    }
}

#[test]
fn lockstep_and_realtime_over_iceoryx2_against_a_stand_in_controller() {
    let mut sc = crate::test_support::scenario(1.0);
    sc.pushes.clear();
    for clock in [
        crate::scenario::Clock::Lockstep,
        crate::scenario::Clock::Realtime,
    ] {
        let names = IpcNames::fresh();
        let stop = Arc::new(AtomicBool::new(false));
        let peer = fake_controller(names.clone(), stop.clone());
        let bridge_stop = Arc::new(AtomicBool::new(false));
        let mut cp =
            Coprocess::attach(&CoprocessOptions::new(names.clone()), bridge_stop.clone()).unwrap();
        let log = match clock {
            crate::scenario::Clock::Lockstep => {
                crate::runner::run_lockstep_until(&sc, &mut cp, &bridge_stop).unwrap()
            }
            crate::scenario::Clock::Realtime => {
                crate::runner::run_realtime(&sc, &mut cp, &bridge_stop).unwrap()
            }
        };
        assert!(cp.shutdown().is_none(), "no child to end");
        drop(cp);
        stop.store(true, Ordering::Relaxed);
        let ticks = peer.join().unwrap();
        assert!(release_domain(&names.prefix));
        assert_eq!(ticks, 10, "{clock:?}");
        assert_eq!(log.ticks.len(), 10, "{clock:?}");
        assert!(log
            .ticks
            .iter()
            .all(|t| t.status == shared_types::PlanStatus::Optimal));
        let s = crate::report::summarize("fake", &log);
        let ipc = s.ipc_us.expect("measured");
        assert!(ipc.max < 30_000.0, "{clock:?}: {ipc:?}");
        let c = s.controller.expect("telemetry");
        assert_eq!(c.last.ticks, 10, "{clock:?}");
        assert!(!s.fell);
        no_leftovers(&names.prefix);
    }
}

#[test]
fn lockstep_wait_ends_with_a_timeout_naming_the_flag() {
    let names = IpcNames::fresh();
    let mut opts = CoprocessOptions::new(names.clone());
    opts.ready_timeout = Duration::from_millis(100);
    // Nobody there: the ready wait times out with a clear message.
    let e = Coprocess::attach(&opts, Arc::new(AtomicBool::new(false)))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("not ready after 100 ms") && e.contains(&names.prefix),
        "{e}"
    );
    // A link with no controller behind it: the plan wait times out.
    let link = Link::open(&names).unwrap();
    opts.plan_timeout = Duration::from_millis(80);
    let mut cp = Coprocess::new(link, None, &opts, Arc::new(AtomicBool::new(false)));
    let t = Instant::now();
    let e = cp
        .plan(&RobotState::default(), &mut Plan::default())
        .unwrap_err();
    assert!(matches!(e, PlanSourceError::Timeout { .. }), "{e:?}");
    assert!(e.to_string().contains("--plan-timeout-ms"));
    assert!(t.elapsed() >= Duration::from_millis(80));
    // The stop flag ends the wait early.
    cp.stop.store(true, Ordering::Relaxed);
    cp.plan_timeout = Duration::from_secs(10);
    let t = Instant::now();
    let e = cp
        .plan(&RobotState::default(), &mut Plan::default())
        .unwrap_err();
    assert_eq!(e, PlanSourceError::Interrupted);
    assert!(t.elapsed() < Duration::from_millis(500));
    drop(cp);
    no_leftovers(&names.prefix);
}
