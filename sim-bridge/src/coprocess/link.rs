//! [`Link`]: the bridge's iceoryx2 node and ports (the robot side of `shared_types::protocol`),
//! with what the bridge does with them: send a state, take plans and telemetry, wait for
//! `PLAN_EVENT` precisely, and release the prefix's last file when the link goes away.

use std::time::Duration;

use std::cell::Cell;

use iceoryx2::prelude::*;
use shared_types::protocol::{self, Endpoint, Ipc, ProtocolError, RobotPorts};
use shared_types::{monotonic_ns, Plan, PlanStatus, RobotState, Telemetry};

use super::{err, CoprocessError, IpcNames};

/// A protocol failure, with the prefix it happened under.
fn in_prefix(names: &IpcNames) -> impl Fn(ProtocolError) -> CoprocessError + '_ {
    move |e| err(format!("{e} (iceoryx2 prefix \"{}\")", names.prefix))
}

/// The bridge's iceoryx2 node and ports, and its session: every state it sends carries the
/// session number drawn when the link opened, and it takes only the plans of that session.
pub struct Link {
    names: IpcNames,
    session: u64,
    /// Plans of other sessions seen (answers to another robot side), skipped.
    foreign_plans: Cell<u64>,
    /// `None` once the session is ended ([`Link::end_session`]).
    ports: Option<RobotPorts>,
    // Dropped after every port and service.
    node: Node<Ipc>,
    // Declared last: runs once the node is gone.
    _domain: DomainRelease,
}

impl Link {
    /// Creates the node (signal handling disabled, stale nodes cleaned) and opens or creates the
    /// five services and the bridge's ports ([`RobotPorts`]).
    pub fn open(names: &IpcNames) -> Result<Link, CoprocessError> {
        let endpoint = names.endpoint();
        let (node, _) = protocol::create_node(&endpoint, "sim-bridge").map_err(in_prefix(names))?;
        let ports = RobotPorts::open(&node, &endpoint).map_err(in_prefix(names))?;
        Ok(Link {
            names: names.clone(),
            session: protocol::new_session_id(),
            foreign_plans: Cell::new(0),
            ports: Some(ports),
            node,
            _domain: DomainRelease(names.prefix.clone()),
        })
    }

    /// The bridge's iceoryx2 node.
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// The session number of this link's states.
    pub fn session(&self) -> u64 {
        self.session
    }

    /// Plans of other sessions skipped so far.
    pub fn foreign_plans(&self) -> u64 {
        self.foreign_plans.get()
    }

    /// The prefix and root in use.
    pub fn names(&self) -> &IpcNames {
        &self.names
    }

    /// The ports, or the error of a link whose session was ended.
    fn ports(&self) -> Result<&RobotPorts, String> {
        self.ports
            .as_ref()
            .ok_or_else(|| "the bridge ended its session (ports closed)".to_string())
    }

    /// Ends the session: closes the ports (the node stays until the link drops). The controller
    /// then sees this robot side gone (its state publisher closed): a controlled stop it was
    /// asked for ends at once instead of waiting for states that will not come. Every later
    /// send or receive fails with an error that says so.
    pub fn end_session(&mut self) {
        self.ports = None;
    }

    /// Connects every port to the peers present now (done again implicitly on send/receive).
    pub fn update_connections(&self) -> Result<(), CoprocessError> {
        self.ports()
            .map_err(err)?
            .update_connections()
            .map_err(|e| err(e.to_string()))
    }

    /// Whether the controller's ports are there: a state subscriber and listener, a plan
    /// publisher and a telemetry publisher.
    pub fn controller_present(&self) -> bool {
        self.ports.as_ref().is_some_and(|p| p.controller_present())
    }

    /// Publishes `state` with this link's session and the publish instant, and notifies
    /// `STATE_EVENT`.
    pub fn send_state(&self, state: &RobotState) -> Result<(), String> {
        let ports = self.ports()?;
        let sample = ports
            .state_publisher
            .loan_uninit()
            .map_err(|e| format!("cannot loan a state sample: {e}"))?;
        sample
            .write_payload(RobotState {
                session: self.session,
                sent_ns: monotonic_ns(),
                ..*state
            })
            .send()
            .map_err(|e| format!("cannot send the state: {e}"))?;
        ports
            .state_notifier
            .notify()
            .map_err(|e| format!("cannot notify the state event: {e}"))?;
        Ok(())
    }

    /// Copies the oldest plan of this session not yet taken into `out`; `false` when there is
    /// none. Plans of other sessions are skipped; a refusal is an error that says why.
    pub fn receive_plan(&self, out: &mut Plan) -> Result<bool, String> {
        loop {
            match self.ports()?.plan_subscriber.receive() {
                Ok(Some(sample)) if sample.session != self.session => {
                    self.foreign_plans.set(self.foreign_plans.get() + 1);
                }
                Ok(Some(sample)) if sample.status == PlanStatus::Refused => {
                    return Err(refusal(sample.live_session));
                }
                Ok(Some(sample)) => {
                    *out = *sample;
                    return Ok(true);
                }
                Ok(None) => return Ok(false),
                Err(e) => return Err(format!("cannot receive a plan: {e}")),
            }
        }
    }

    /// The oldest telemetry sample not yet taken.
    pub fn receive_telemetry(&self) -> Result<Option<Telemetry>, String> {
        self.ports()?
            .telemetry_subscriber
            .receive()
            .map(|s| s.map(|s| *s))
            .map_err(|e| format!("cannot receive telemetry: {e}"))
    }

    /// Polls the plan subscriber for up to `limit`; true when a sample is there. The pending
    /// `PLAN_EVENT` notifications are consumed first (a publisher sends before it notifies, so
    /// every one taken has its sample seen by the poll), so that a plan found by polling does not
    /// leave a notification that would end the next blocking wait at once.
    pub fn spin_for_plan(&self, limit: Duration) -> bool {
        let Some(ports) = self.ports.as_ref() else {
            return false;
        };
        let _ = ports.plan_listener.try_wait(|_| {});
        let start = std::time::Instant::now();
        loop {
            if ports.plan_subscriber.has_samples().unwrap_or(false) {
                return true;
            }
            if start.elapsed() >= limit {
                return false;
            }
            std::hint::spin_loop();
        }
    }

    /// Waits at most `timeout` for a `PLAN_EVENT` notification (all pending ones are consumed).
    ///
    /// `ppoll` on the listener's file descriptor, not the listener's own timed wait: that one is
    /// a socket receive timeout, rounded up to the kernel's tick, far too coarse to pace 1 ms
    /// steps; `ppoll` sleeps on a high-resolution timer.
    pub fn wait_plan_event(&self, timeout: Duration) -> Result<(), String> {
        let listener = &self.ports()?.plan_listener;
        // SAFETY: the descriptor stays open as long as the listener, which outlives this call.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let n = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                return Ok(());
            }
            return Err(format!("cannot wait for the plan event: {e}"));
        }
        if n > 0 {
            listener
                .try_wait(|_| {})
                .map_err(|e| format!("cannot take the plan event: {e}"))?;
        }
        Ok(())
    }
}

/// Why the controller refused this bridge.
fn refusal(live: u64) -> String {
    format!(
        "refused: the controller serves another robot side (session {live:#x}); it accepts a \
         new one once that session is over (its bridge exits or dies, or its states stop for \
         longer than the controller's runtime.session_timeout_ms)"
    )
}

/// Removes what iceoryx2 keeps of the domain `prefix` after its last node is gone: the
/// node-counter segment (`/dev/shm/<prefix>…global_mgmt`), which it never removes by design
/// ([`protocol::remove_domain_if_empty`]). Does nothing while any node (alive or dead) is
/// registered under `prefix`; returns whether the segment was removed. The prefixes the bridge
/// makes are unique to one run, so no other process uses the domain once its nodes are gone.
pub fn release_domain(prefix: &str) -> bool {
    protocol::remove_domain_if_empty(&Endpoint::with_prefix(prefix)).unwrap_or(false)
}

/// Releases the domain (see [`release_domain`]) when dropped.
struct DomainRelease(String);

impl Drop for DomainRelease {
    fn drop(&mut self) {
        if release_domain(&self.0) {
            tracing::debug!(prefix = self.0, "iceoryx2 domain released");
        }
    }
}
