//! iceoryx2 for tests: a prefix per test so that concurrent tests never share a resource, checks
//! that a prefix left nothing behind, and [`RobotPeer`], the robot side of the co-process
//! contract (`shared_types::protocol`) played by a test.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use shared_types::protocol::RobotPorts;
use shared_types::protocol::{self, create_node, remove_domain_if_empty, Endpoint, Ipc};
use shared_types::{Plan, RobotState, Telemetry};

/// How long [`RobotPeer`] waits for a plan or a telemetry sample.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(30);

/// An iceoryx2 `global.prefix` for the test `tag` alone (letters, digits and `_`):
/// `t<pid>_<tag>_<clock bits>_`. The process id keeps concurrent test processes apart, the clock
/// bits two runs of one test in one process; none is a substring of another's.
pub fn unique_prefix(tag: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    format!("t{}_{tag}_{:x}_", std::process::id(), nanos & 0xffff_ffff)
}

/// What the prefix `prefix` left under `/dev/shm` and `/tmp/iceoryx2` (iceoryx2's default
/// locations).
pub fn leftovers(prefix: &str) -> Vec<PathBuf> {
    ["/dev/shm", "/tmp/iceoryx2"]
        .iter()
        .flat_map(|dir| protocol::leftovers(Path::new(dir), prefix))
        .collect()
}

/// Panics when the prefix `prefix` left anything under `/dev/shm` or `/tmp/iceoryx2`.
pub fn assert_no_leftovers(prefix: &str) {
    let left = leftovers(prefix);
    assert!(
        left.is_empty(),
        "iceoryx2 resources of prefix {prefix} left behind: {left:?}"
    );
}

/// After a process under `prefix` was killed: removes the resources of its dead nodes (a new
/// node does that) and then the domain segment if no node is left. Errors are ignored: this is
/// the clean-up of a test that has already failed.
pub fn clean_after_kill(prefix: &str) {
    let endpoint = Endpoint::with_prefix(prefix);
    if let Ok((node, _)) = create_node(&endpoint, "test_cleanup") {
        drop(node);
        let _ = remove_domain_if_empty(&endpoint);
    }
}

/// The robot side of the co-process contract, played by a test: the protocol's [`RobotPorts`]
/// on a node of its own under one prefix and the default service root.
pub struct RobotPeer {
    // Ports before the node: fields drop in order.
    ports: RobotPorts,
    _node: Node<Ipc>,
    endpoint: Endpoint,
    session: u64,
}

impl RobotPeer {
    /// Opens the robot side's ports under `prefix` (creating the services if the controller has
    /// not yet), with a fresh session number.
    pub fn open(prefix: &str) -> RobotPeer {
        Self::try_open(prefix).unwrap()
    }

    /// [`RobotPeer::open`], returning the protocol's error (e.g. a third robot side).
    pub fn try_open(prefix: &str) -> Result<RobotPeer, protocol::ProtocolError> {
        let endpoint = Endpoint::with_prefix(prefix);
        let (node, _) = create_node(&endpoint, "test_robot")?;
        let ports = RobotPorts::open(&node, &endpoint)?;
        Ok(RobotPeer {
            ports,
            _node: node,
            endpoint,
            session: protocol::new_session_id(),
        })
    }

    /// The session number [`RobotPeer::send`] writes into states.
    pub fn session(&self) -> u64 {
        self.session
    }

    /// Publishes `state` with this peer's session and notifies the controller.
    pub fn send(&self, state: &RobotState) {
        self.send_raw(&RobotState {
            session: self.session,
            ..*state
        });
    }

    /// Publishes `state` as it is (its own session field) and notifies the controller.
    pub fn send_raw(&self, state: &RobotState) {
        self.ports.state_publisher.send_copy(*state).unwrap();
        self.ports.state_notifier.notify().unwrap();
    }

    /// Every plan that arrives within `timeout`, until `done` says stop.
    pub fn plans_until(&self, timeout: Duration, mut done: impl FnMut(&Plan) -> bool) -> Vec<Plan> {
        let end = Instant::now() + timeout;
        let mut got = Vec::new();
        while Instant::now() < end {
            while let Some(p) = self.ports.plan_subscriber.receive().unwrap() {
                got.push(*p);
                if done(&p) {
                    return got;
                }
            }
            let _ = self
                .ports
                .plan_listener
                .timed_wait(|_| {}, Duration::from_millis(10));
        }
        got
    }

    /// The first plan answering the state `seq` (older ones are skipped); panics after 30 s.
    pub fn plan_for(&self, seq: u64) -> Plan {
        let got = self.plans_until(ANSWER_TIMEOUT, |p| p.state_seq == seq);
        *got.last()
            .filter(|p| p.state_seq == seq)
            .unwrap_or_else(|| panic!("no plan for state {seq}; got {:?}", plan_seqs(&got)))
    }

    /// The first telemetry sample for which `ok` holds; panics after 30 s.
    pub fn telemetry_until(&self, ok: impl Fn(&Telemetry) -> bool) -> Telemetry {
        let end = Instant::now() + ANSWER_TIMEOUT;
        while Instant::now() < end {
            while let Some(t) = self.ports.telemetry_subscriber.receive().unwrap() {
                if ok(&t) {
                    return *t;
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        panic!("no matching telemetry within {ANSWER_TIMEOUT:?}");
    }

    /// Drops the ports and the node and removes the domain segment, as a bridge does at exit
    /// (panics if that fails).
    pub fn close(self) {
        let endpoint = self.endpoint.clone();
        drop(self);
        remove_domain_if_empty(&endpoint).unwrap();
    }
}

/// The state each plan answers and its status, for messages.
pub fn plan_seqs(plans: &[Plan]) -> Vec<(u64, &'static str)> {
    plans
        .iter()
        .map(|p| (p.state_seq, p.status.name()))
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn prefixes_are_valid_and_distinct() {
        let a = super::unique_prefix("x");
        std::thread::sleep(std::time::Duration::from_micros(10));
        let b = super::unique_prefix("x");
        assert_ne!(a, b);
        assert!(
            a.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
            "{a}"
        );
        assert!(shared_types::protocol::Endpoint::with_prefix(a)
            .config()
            .is_ok());
    }
}
