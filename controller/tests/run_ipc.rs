//! `controller run` as a real process, driven from the test over iceoryx2 with the co-process
//! contract's settings (the test plays the robot side): one plan per state, rejected states,
//! injected solve delays, the watchdog, SIGTERM and clean-up.
//!
//! Every test starts its own controller with its own `--ipc-prefix` and reaps it. The
//! process's resident memory over many ticks is a measurement: `bench/memory.sh`.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use shared_types::{services, FootState, Plan, PlanStatus, RobotState, Telemetry};

type Ipc = ipc::Service;

fn unique_prefix(tag: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    format!(
        "ctltest_{tag}_{}_{:x}_",
        std::process::id(),
        nanos & 0xffff_ffff
    )
}

fn config_dir() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../config")).to_path_buf()
}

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

/// The robot side: the contract's services and the bridge's ports.
struct Peer {
    states: Publisher<Ipc, RobotState, ()>,
    state_event: Notifier<Ipc>,
    plans: Subscriber<Ipc, Plan, ()>,
    plan_event: Listener<Ipc>,
    telemetry: Subscriber<Ipc, Telemetry, ()>,
    _node: Node<Ipc>,
}

impl Peer {
    fn open(prefix: &str) -> Peer {
        let mut config = Config::default();
        config.global.prefix = FileName::new(prefix.as_bytes()).unwrap();
        let node = NodeBuilder::new()
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .unwrap();
        let name =
            |n: &str| ServiceName::new(&services::full_name(services::DEFAULT_ROOT, n)).unwrap();
        let states = node
            .service_builder(&name(services::STATE))
            .publish_subscribe::<RobotState>()
            .subscriber_max_buffer_size(4)
            .history_size(0)
            .max_publishers(1)
            .open_or_create()
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        let plans = node
            .service_builder(&name(services::PLAN))
            .publish_subscribe::<Plan>()
            .subscriber_max_buffer_size(4)
            .history_size(0)
            .max_publishers(2)
            .open_or_create()
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
        let telemetry = node
            .service_builder(&name(services::TELEMETRY))
            .publish_subscribe::<Telemetry>()
            .subscriber_max_buffer_size(4)
            .history_size(0)
            .max_publishers(1)
            .open_or_create()
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
        let state_event = node
            .service_builder(&name(services::STATE_EVENT))
            .event()
            .open_or_create()
            .unwrap()
            .notifier_builder()
            .create()
            .unwrap();
        let plan_event = node
            .service_builder(&name(services::PLAN_EVENT))
            .event()
            .open_or_create()
            .unwrap()
            .listener_builder()
            .create()
            .unwrap();
        Peer {
            states,
            state_event,
            plans,
            plan_event,
            telemetry,
            _node: node,
        }
    }

    fn send(&self, s: &RobotState) {
        self.states.send_copy(*s).unwrap();
        self.state_event.notify().unwrap();
    }

    /// Every plan that arrives within `timeout`, until `done` says stop.
    fn plans_until(&self, timeout: Duration, mut done: impl FnMut(&Plan) -> bool) -> Vec<Plan> {
        let end = Instant::now() + timeout;
        let mut got = Vec::new();
        while Instant::now() < end {
            while let Some(p) = self.plans.receive().unwrap() {
                got.push(*p);
                if done(&p) {
                    return got;
                }
            }
            let _ = self
                .plan_event
                .timed_wait(|_| {}, Duration::from_millis(10));
        }
        got
    }

    /// The first plan answering `seq` (older ones are skipped).
    fn plan_for(&self, seq: u64) -> Plan {
        let got = self.plans_until(Duration::from_secs(30), |p| p.state_seq == seq);
        *got.last()
            .filter(|p| p.state_seq == seq)
            .unwrap_or_else(|| panic!("no plan for state {seq}; got {:?}", seqs(&got)))
    }

    /// The first telemetry sample with `ticks`-like progress `ok`.
    fn telemetry_until(&self, ok: impl Fn(&Telemetry) -> bool) -> Telemetry {
        let end = Instant::now() + Duration::from_secs(30);
        while Instant::now() < end {
            while let Some(t) = self.telemetry.receive().unwrap() {
                if ok(&t) {
                    return *t;
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        panic!("no matching telemetry within 30 s");
    }
}

fn seqs(plans: &[Plan]) -> Vec<(u64, &'static str)> {
    plans
        .iter()
        .map(|p| (p.state_seq, p.status.name()))
        .collect()
}

fn standing(seq: u64) -> RobotState {
    RobotState {
        seq,
        t: seq as f64 * 0.1,
        com_pos: [0.0, 0.0],
        com_vel: [0.01 * (seq as f64).sin(), 0.0],
        com_height: 0.53,
        feet: [
            FootState::planted([0.0, 0.08]),
            FootState::planted([0.0, -0.08]),
        ],
        ..RobotState::default()
    }
}

struct Controller {
    child: Child,
    log: PathBuf,
    prefix: String,
}

impl Controller {
    /// `controller run` on the shipped files with the `--set` arguments `sets`.
    fn start(prefix: &str, sets: &[String]) -> Controller {
        let log = std::env::temp_dir().join(format!("{prefix}controller.log"));
        let child = Command::new(env!("CARGO_BIN_EXE_controller"))
            .arg("run")
            .arg("--config")
            .arg(config_dir().join("controller.toml"))
            .args(sets.iter().flat_map(|s| ["--set", s.as_str()]))
            .arg("--robot")
            .arg(config_dir().join("robots/icub.toml"))
            .arg("--ipc-prefix")
            .arg(prefix)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        Controller {
            child,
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
        let start = Instant::now();
        assert_eq!(
            // SAFETY: kill(2) takes no pointers; the pid is our own child's.
            unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) },
            0
        );
        while start.elapsed() < limit {
            if let Some(status) = self.child.try_wait().unwrap() {
                return (Some(status), start.elapsed());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        (None, start.elapsed())
    }
}

impl Drop for Controller {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            // A failed test: kill, reap, and clean the killed node's resources (a new node
            // removes dead ones; the peer was dropped before).
            let _ = self.child.kill();
            let _ = self.child.wait();
            let endpoint = controller::ipc::Endpoint {
                prefix: Some(self.prefix.clone()),
                ..controller::ipc::Endpoint::default()
            };
            if let Ok((node, _)) = controller::ipc::create_node(&endpoint, "test_cleanup") {
                drop(node);
                let _ = controller::ipc::remove_domain_if_empty(&endpoint);
            }
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_file(&self.log);
        }
    }
}

fn leftovers(prefix: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().contains(prefix) {
                out.push(p.clone());
            }
            if p.is_dir() {
                walk(&p, prefix, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(Path::new("/dev/shm"), prefix, &mut out);
    walk(Path::new("/tmp/iceoryx2"), prefix, &mut out);
    out
}

/// Drops the peer and removes the domain segment like a bridge does at exit.
fn close(peer: Peer, prefix: &str) {
    drop(peer);
    let endpoint = controller::ipc::Endpoint {
        prefix: Some(prefix.to_string()),
        ..controller::ipc::Endpoint::default()
    };
    controller::ipc::remove_domain_if_empty(&endpoint).unwrap();
}

#[test]
fn run_answers_every_state_and_exits_cleanly_on_sigterm() {
    let prefix = unique_prefix("smoke");
    let mut ctl = Controller::start(&prefix, &controller_sets(0.0, &[]));
    let peer = Peer::open(&prefix);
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
    close(peer, &prefix);
    assert_eq!(leftovers(&prefix), Vec::<PathBuf>::new(), "{log}");
}

#[test]
fn injected_delays_miss_the_deadline_and_fall_back() {
    let prefix = unique_prefix("delay");
    let sets = controller_sets(5.0, &["debug_delay_every=2", "debug_delay_ms=20.0"]);
    let mut ctl = Controller::start(&prefix, &sets);
    let peer = Peer::open(&prefix);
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
    close(peer, &prefix);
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
    let peer = Peer::open(&prefix);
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
        seqs(&after)
    );
    assert_eq!(after.last().unwrap().state_seq, 4);
    let (status, _) = ctl.terminate(Duration::from_secs(5));
    assert_eq!(status.and_then(|s| s.code()), Some(0), "{}", ctl.log());
    close(peer, &prefix);
}
