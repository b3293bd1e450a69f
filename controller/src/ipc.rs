//! The controller's iceoryx2 ports: the co-process contract as seen from the controller.
//!
//! The contract itself (iceoryx2 configuration, service names and settings, node creation,
//! resource clean-up) is `shared_types::protocol`, shared with the robot side. This module owns
//! the ports of the controller's two threads: [`ControllerPorts`] for the control thread and
//! [`WatchdogPorts`] (its own node, a second `PLAN` publisher) for the watchdog thread, and what
//! they do per tick.
//!
//! Set-up allocates and reports [`SetupError`]s; after set-up the port methods allocate nothing
//! of ours (iceoryx2's `loan_uninit` allocates one `Rc`: see the measured facts about the
//! dependencies in `docs/design.md`) and their errors are small `Copy` values ([`IpcError`]).
//! Plans are written in place into the loaned shared-memory sample. This module does not log and
//! knows nothing of the MPC.

use std::fmt;
use std::time::Duration;

use iceoryx2::node::CleanupState;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::{Notifier, NotifierNotifyError};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::*;
use shared_types::protocol::controller_side::{self as side, update_connections};
use shared_types::protocol::{
    plan_event, plan_service, state_service, telemetry_service, velocity_command_service,
    EventService, PubSubService,
};
use shared_types::{Plan, PlanStatus, RobotState, Telemetry, VelocityCommand};

use crate::command::CommandDrain;

use crate::watchdog::PlanSink;

pub use shared_types::protocol::{
    create_node, remove_domain_if_empty, Endpoint, Ipc, ProtocolError as SetupError,
};
pub use shared_types::services::{PLAN_PUBLISHERS, SUBSCRIBER_BUFFER};

/// A port operation failed after set-up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IpcError {
    /// Receiving a state sample failed.
    Receive(ReceiveError),
    /// Receiving a velocity command failed.
    ReceiveCommand(ReceiveError),
    /// No sample could be loaned for a plan or telemetry.
    Loan(LoanError),
    /// Sending a sample failed.
    Send(SendError),
    /// Notifying the plan event failed.
    Notify(NotifierNotifyError),
    /// Waiting on the state event failed (e.g. interrupted by a signal).
    Wait,
}

impl fmt::Display for IpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IpcError::Receive(e) => write!(f, "receiving a state: {e}"),
            IpcError::ReceiveCommand(e) => write!(f, "receiving a velocity command: {e}"),
            IpcError::Loan(e) => write!(f, "loaning a sample: {e}"),
            IpcError::Send(e) => write!(f, "sending a sample: {e}"),
            IpcError::Notify(e) => write!(f, "notifying the plan event: {e}"),
            IpcError::Wait => write!(f, "waiting for the state event failed"),
        }
    }
}

impl std::error::Error for IpcError {}

/// A `PLAN` publisher with its `PLAN_EVENT` notifier.
pub struct PlanPorts {
    publisher: Publisher<Ipc, Plan, ()>,
    notifier: Notifier<Ipc>,
}

impl PlanPorts {
    /// Opens the plan publisher and notifier on `node`.
    pub fn open(node: &Node<Ipc>, endpoint: &Endpoint) -> Result<Self, SetupError> {
        let publisher = side::plan_publisher(node, endpoint)?;
        let notifier = side::plan_notifier(node, endpoint)?;
        Ok(PlanPorts {
            publisher,
            notifier,
        })
    }

    /// Loans a plan sample, zeroes it (an all-zero `Plan` is valid), lets `fill` write it in
    /// place and, if `fill` returns true, sends it and notifies `PLAN_EVENT`; otherwise the
    /// sample is returned unsent. Returns whether it was sent.
    pub fn publish_with<F: FnOnce(&mut Plan) -> bool>(&self, fill: F) -> Result<bool, IpcError> {
        let mut sample = self.publisher.loan_uninit().map_err(IpcError::Loan)?;
        // SAFETY: the payload is a `Plan`-sized, aligned slot; all-zero bytes are a valid `Plan`
        // (numbers 0, enums at their 0 variant), so it is initialised before `assume_init`.
        let mut sample = unsafe {
            sample.payload_mut().as_mut_ptr().write_bytes(0, 1);
            sample.assume_init()
        };
        if !fill(sample.payload_mut()) {
            return Ok(false);
        }
        sample.send().map_err(IpcError::Send)?;
        self.notifier.notify().map_err(IpcError::Notify)?;
        Ok(true)
    }

    /// Connects to peers that appeared since the last call, and lets go of those that left
    /// (the publisher's subscribers, the notifier's listeners).
    pub fn update_connections(&self) -> Result<(), SetupError> {
        update_connections(&self.publisher, "plan publisher")?;
        update_connections(&self.notifier, "plan notifier")
    }
}

/// The newest state samples of one drain of the subscriber ([`ControllerPorts::take_states`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Drained {
    /// The newest sample of the session being served (or, with none live, of the first
    /// session seen), with the id of the publisher that sent it.
    pub main: Option<(RobotState, u128)>,
    /// The newest sample of any other session (to be refused, or to start a session), with its
    /// publisher's id.
    pub other: Option<(RobotState, u128)>,
    /// Older samples dropped in favour of the newest ones.
    pub skipped: u64,
}

/// The ports of the control thread.
pub struct ControllerPorts {
    // Ports first: fields drop in order, and the node must outlive its ports.
    states: Subscriber<Ipc, RobotState, ()>,
    state_event: Listener<Ipc>,
    plans: PlanPorts,
    telemetry: Publisher<Ipc, Telemetry, ()>,
    commands: Subscriber<Ipc, VelocityCommand, ()>,
    // Service handles, for their peer counts.
    state_service: PubSubService<RobotState>,
    plan_service: PubSubService<Plan>,
    plan_event: EventService,
    telemetry_service: PubSubService<Telemetry>,
    command_service: PubSubService<VelocityCommand>,
    /// The peer counts (`peer_counts`) when the connections were last updated.
    peers: std::cell::Cell<[usize; 5]>,
    node: Node<Ipc>,
    cleaned: CleanupState,
}

impl ControllerPorts {
    /// Creates the node and every service and port of the control thread, then connects them.
    pub fn open(endpoint: &Endpoint) -> Result<Self, SetupError> {
        let (node, cleaned) = create_node(endpoint, "miqp_controller")?;
        let states = side::state_subscriber(&node, endpoint)?;
        let state_event = side::state_listener(&node, endpoint)?;
        let plans = PlanPorts::open(&node, endpoint)?;
        let telemetry = side::telemetry_publisher(&node, endpoint)?;
        let state_service = state_service(&node, endpoint)?;
        let plan_service = plan_service(&node, endpoint)?;
        let plan_event = plan_event(&node, endpoint)?;
        let telemetry_service = telemetry_service(&node, endpoint)?;
        let commands = side::command_subscriber(&node, endpoint)?;
        let command_service = velocity_command_service(&node, endpoint)?;
        let ports = ControllerPorts {
            states,
            state_event,
            plans,
            telemetry,
            commands,
            state_service,
            plan_service,
            plan_event,
            telemetry_service,
            command_service,
            peers: std::cell::Cell::new([0; 5]),
            node,
            cleaned,
        };
        ports.update_connections()?;
        Ok(ports)
    }

    /// What the stale-node clean-up at start-up did.
    pub fn cleanup_state(&self) -> CleanupState {
        self.cleaned
    }

    /// The node (for its name and configuration).
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// Connects every port to peers that appeared since the last call (call outside the tick:
    /// a new connection maps the peer's memory).
    pub fn update_connections(&self) -> Result<(), SetupError> {
        self.peers.set(self.peer_counts());
        update_connections(&self.states, "state subscriber")?;
        self.plans.update_connections()?;
        update_connections(&self.telemetry, "telemetry publisher")?;
        update_connections(&self.commands, "velocity command subscriber")
    }

    /// The peers' ports the controller's ports connect to: state publishers, plan subscribers,
    /// plan-event listeners, telemetry subscribers, velocity command publishers.
    fn peer_counts(&self) -> [usize; 5] {
        [
            self.state_service.dynamic_config().number_of_publishers(),
            self.plan_service.dynamic_config().number_of_subscribers(),
            self.plan_event.dynamic_config().number_of_listeners(),
            self.telemetry_service
                .dynamic_config()
                .number_of_subscribers(),
            self.command_service.dynamic_config().number_of_publishers(),
        ]
    }

    /// Connects to a robot side's ports that appeared (or lets go of those that left) since the
    /// last call, if any did (a changed count of state publishers, plan subscribers, plan-event
    /// listeners, telemetry subscribers or velocity command publishers), so that a tick does not
    /// map a new peer's memory. Returns whether it connected.
    pub fn connect_new_peers(&self) -> Result<bool, SetupError> {
        if self.peer_counts() == self.peers.get() {
            return Ok(false);
        }
        self.update_connections()?;
        Ok(true)
    }

    /// The dead-node check, run while the served session's states are missing or another
    /// session's arrive: removes the resources of dead nodes under the prefix (iceoryx2's
    /// dead-node detection), then says whether the state publisher `publisher` (the served
    /// session's) is gone: closed by its robot side, or removed with its dead node. Allocates
    /// (it lists the nodes): call it outside the tick.
    pub fn publisher_gone(&self, publisher: u128) -> bool {
        self.node.try_cleanup_dead_nodes();
        let _ = self.update_connections();
        let mut found = false;
        self.state_service.dynamic_config().list_publishers(|p| {
            found |= p.publisher_id.value() == publisher;
            if found {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        !found
    }

    /// Waits for a state: polls the subscriber for up to `spin` (no system call, the CPU kept
    /// busy), then waits up to `timeout` for a `STATE_EVENT` notification (collecting all
    /// pending ones). Returns whether a state (or a notification) arrived. A signal interrupting
    /// the wait is an [`IpcError::Wait`].
    pub fn wait_for_state(&self, spin: Duration, timeout: Duration) -> Result<bool, IpcError> {
        if !spin.is_zero() && self.spin_for_state(spin) {
            return Ok(true);
        }
        self.state_event
            .timed_wait(|_| {}, timeout)
            .map(|n| n > 0)
            .map_err(|_| IpcError::Wait)
    }

    /// Polls the subscriber for up to `spin`; true when a sample is there.
    ///
    /// The pending notifications are consumed first: a state found by a poll leaves its
    /// notification behind, which would otherwise end the next blocking wait at once. Taking
    /// them before polling loses nothing, since a publisher sends its sample before it
    /// notifies: the sample of every notification taken here is seen by the poll.
    fn spin_for_state(&self, spin: Duration) -> bool {
        let _ = self.state_event.try_wait(|_| {});
        let start = std::time::Instant::now();
        loop {
            // An error (a publisher not connected yet) is left to the blocking path.
            if self.states.has_samples().unwrap_or(false) {
                return true;
            }
            if start.elapsed() >= spin {
                return false;
            }
            std::hint::spin_loop();
        }
    }

    /// Drains the state subscriber: the newest sample of session `live` (with `None`, of the
    /// first session seen) and the newest of any other session, and how many older ones were
    /// skipped.
    pub fn take_states(&self, live: Option<u64>) -> Result<Drained, IpcError> {
        let mut d = Drained::default();
        let mut key = live;
        while let Some(sample) = self.states.receive().map_err(IpcError::Receive)? {
            let s = (*sample, sample.header().publisher_id().value());
            let k = *key.get_or_insert(s.0.session);
            let slot = if s.0.session == k {
                &mut d.main
            } else {
                &mut d.other
            };
            if slot.replace(s).is_some() {
                d.skipped += 1;
            }
        }
        Ok(d)
    }

    /// Drains the velocity command subscriber (every publisher): the newest velocity or release
    /// command and any stop asked ([`CommandDrain`]).
    pub fn take_commands(&self) -> Result<CommandDrain, IpcError> {
        let mut d = CommandDrain::default();
        while let Some(sample) = self.commands.receive().map_err(IpcError::ReceiveCommand)? {
            d.add(&sample);
        }
        Ok(d)
    }

    /// Answers `state` (of another session than `live`) with a [`PlanStatus::Refused`] plan
    /// numbered `seq`: no samples, its session and state number, and the live session.
    pub fn refuse(&self, state: &RobotState, live: u64, seq: u64) -> Result<(), IpcError> {
        self.plans
            .publish_with(|plan| {
                plan.seq = seq;
                plan.session = state.session;
                plan.state_seq = state.seq;
                plan.live_session = live;
                plan.t_start = state.t;
                plan.status = PlanStatus::Refused;
                plan.gap = f64::INFINITY;
                plan.timing.state_sent_ns = state.sent_ns;
                true
            })
            .map(|_| ())
    }

    /// The control thread's plan ports.
    pub fn plans(&self) -> &PlanPorts {
        &self.plans
    }

    /// Publishes one telemetry sample, produced by `fill` after the sample is loaned (so that
    /// counters read in `fill` include the loan).
    pub fn publish_telemetry_with<F: FnOnce() -> Telemetry>(
        &self,
        fill: F,
    ) -> Result<(), IpcError> {
        let sample = self.telemetry.loan_uninit().map_err(IpcError::Loan)?;
        sample
            .write_payload(fill())
            .send()
            .map(|_| ())
            .map_err(IpcError::Send)
    }
}

/// The watchdog thread's ports: its own node and a second `PLAN` publisher and notifier.
pub struct WatchdogPorts {
    plans: PlanPorts,
    _node: Node<Ipc>,
}

impl WatchdogPorts {
    /// Creates the watchdog's node and plan ports (call on the watchdog thread).
    pub fn open(endpoint: &Endpoint) -> Result<Self, SetupError> {
        let (node, _) = create_node(endpoint, "miqp_controller_watchdog")?;
        let plans = PlanPorts::open(&node, endpoint)?;
        plans.update_connections()?;
        Ok(WatchdogPorts { plans, _node: node })
    }
}

impl PlanSink for WatchdogPorts {
    type Error = IpcError;

    fn publish(&mut self, fill: &mut dyn FnMut(&mut Plan)) -> Result<(), IpcError> {
        self.plans
            .publish_with(|plan| {
                fill(plan);
                true
            })
            .map(|_| ())
    }

    fn idle(&mut self) {
        let _ = self.plans.update_connections();
    }
}
