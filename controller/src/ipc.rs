//! The controller's iceoryx2 ports: the co-process contract as seen from the controller.
//!
//! This module owns the service settings (one function per service, used for every port the
//! controller opens: [`state_service`], [`plan_service`], [`telemetry_service`],
//! [`state_event`], [`plan_event`]), node creation (iceoryx2 signal handling disabled, stale
//! resources of dead nodes cleaned) and the ports of the two threads: [`ControllerPorts`] for the
//! control thread and [`WatchdogPorts`] (its own node, a second `PLAN` publisher) for the
//! watchdog thread.
//!
//! Settings (both sides use `open_or_create` with the same values, because a service opens only
//! with settings it supports): every publish–subscribe service has a subscriber buffer of
//! [`SUBSCRIBER_BUFFER`] samples with safe overflow (the newest samples win) and history 0;
//! `PLAN` allows [`PLAN_PUBLISHERS`] publishers (the control thread and the watchdog), `STATE`
//! and `TELEMETRY` one; the event services keep iceoryx2's defaults.
//!
//! Set-up allocates and reports errors as text ([`SetupError`]); after set-up the port methods
//! allocate nothing of ours (iceoryx2's `loan_uninit` allocates one `Rc`, DESIGN.md §3) and their
//! errors are small `Copy` values ([`IpcError`]). Plans are written in place into the loaned
//! shared-memory sample. This module does not log and knows nothing of the MPC.

use std::fmt;
use std::time::Duration;

use iceoryx2::node::CleanupState;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::{Notifier, NotifierNotifyError};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use shared_types::{services, Plan, RobotState, Telemetry};

use crate::watchdog::PlanSink;

/// The iceoryx2 service flavour: inter-process, single-threaded ports.
pub type Ipc = ipc::Service;

pub use shared_types::services::{PLAN_PUBLISHERS, SUBSCRIBER_BUFFER};

/// Where the controller's services live.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Endpoint {
    /// iceoryx2 `global.prefix` (`--ipc-prefix`); `None` = iceoryx2's default.
    pub prefix: Option<String>,
    /// Root of the service names (`--service-root`).
    pub service_root: String,
}

impl Default for Endpoint {
    fn default() -> Self {
        Endpoint {
            prefix: None,
            service_root: services::DEFAULT_ROOT.to_string(),
        }
    }
}

/// A port or service could not be set up.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SetupError(pub String);

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SetupError {}

fn setup_err<E: fmt::Debug>(what: impl fmt::Display) -> impl FnOnce(E) -> SetupError {
    move |e| SetupError(format!("{what}: {e:?}"))
}

/// A port operation failed after set-up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IpcError {
    /// Receiving a state sample failed.
    Receive(ReceiveError),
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
            IpcError::Loan(e) => write!(f, "loaning a sample: {e}"),
            IpcError::Send(e) => write!(f, "sending a sample: {e}"),
            IpcError::Notify(e) => write!(f, "notifying the plan event: {e}"),
            IpcError::Wait => write!(f, "waiting for the state event failed"),
        }
    }
}

impl std::error::Error for IpcError {}

/// The iceoryx2 configuration for `endpoint`: the default one with `global.prefix` replaced.
pub fn iceoryx_config(endpoint: &Endpoint) -> Result<Config, SetupError> {
    let mut config = Config::default();
    if let Some(p) = &endpoint.prefix {
        config.global.prefix = FileName::new(p.as_bytes()).map_err(setup_err(format!(
            "--ipc-prefix `{p}` is not a valid file name"
        )))?;
    }
    Ok(config)
}

/// Creates a node named `name` (signal handling disabled: ctrlc owns SIGINT/SIGTERM) and
/// removes the stale resources of dead nodes under the same prefix.
pub fn create_node(
    endpoint: &Endpoint,
    name: &str,
) -> Result<(Node<Ipc>, CleanupState), SetupError> {
    let config = iceoryx_config(endpoint)?;
    let node_name = NodeName::new(name).map_err(setup_err(format!("node name `{name}`")))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(setup_err("cannot create the iceoryx2 node"))?;
    let cleaned = node.try_cleanup_dead_nodes();
    Ok((node, cleaned))
}

/// Removes the domain's persistent management segment (`<prefix>…node.<version>.global_mgmt`,
/// a node counter that iceoryx2 creates per prefix and never removes) when no node, alive or
/// dead, is left under the prefix. Only for an explicit `--ipc-prefix`: the default domain is
/// shared with other applications. Call after every node of the process is dropped. Returns
/// whether the segment was removed.
pub fn remove_domain_if_empty(endpoint: &Endpoint) -> Result<bool, SetupError> {
    if endpoint.prefix.is_none() {
        return Ok(false);
    }
    let config = iceoryx_config(endpoint)?;
    let mut nodes = 0usize;
    Node::<Ipc>::list(&config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    })
    .map_err(setup_err("cannot list the iceoryx2 nodes"))?;
    if nodes > 0 {
        return Ok(false);
    }
    // SAFETY: no node uses the domain any more (a peer creating one right now would recreate
    // the segment: the counter only seeds unique node ids together with the process id).
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) }
        .map_err(setup_err("cannot remove the iceoryx2 management segment"))
}

fn service_name(endpoint: &Endpoint, name: &str) -> Result<ServiceName, SetupError> {
    let full = services::full_name(&endpoint.service_root, name);
    ServiceName::new(&full).map_err(setup_err(format!("service name `{full}`")))
}

fn pub_sub<T: fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
    name: &str,
    publishers: usize,
) -> Result<publish_subscribe::PortFactory<Ipc, T, ()>, SetupError> {
    let service = service_name(endpoint, name)?;
    node.service_builder(&service)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .max_publishers(publishers)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(setup_err(format!(
            "cannot open or create service `{service}`"
        )))
}

fn event_service(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
    name: &str,
) -> Result<event::PortFactory<Ipc>, SetupError> {
    let service = service_name(endpoint, name)?;
    node.service_builder(&service)
        .event()
        .open_or_create()
        .map_err(setup_err(format!(
            "cannot open or create event `{service}`"
        )))
}

/// The `STATE` service (robot → controller).
pub fn state_service(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
) -> Result<publish_subscribe::PortFactory<Ipc, RobotState, ()>, SetupError> {
    pub_sub(node, endpoint, services::STATE, 1)
}

/// The `PLAN` service (controller → robot).
pub fn plan_service(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
) -> Result<publish_subscribe::PortFactory<Ipc, Plan, ()>, SetupError> {
    pub_sub(node, endpoint, services::PLAN, PLAN_PUBLISHERS)
}

/// The `TELEMETRY` service (controller → anyone).
pub fn telemetry_service(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
) -> Result<publish_subscribe::PortFactory<Ipc, Telemetry, ()>, SetupError> {
    pub_sub(node, endpoint, services::TELEMETRY, 1)
}

/// The `STATE_EVENT` event (the robot notifies after each state).
pub fn state_event(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
) -> Result<event::PortFactory<Ipc>, SetupError> {
    event_service(node, endpoint, services::STATE_EVENT)
}

/// The `PLAN_EVENT` event (the controller notifies after each plan).
pub fn plan_event(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
) -> Result<event::PortFactory<Ipc>, SetupError> {
    event_service(node, endpoint, services::PLAN_EVENT)
}

/// A `PLAN` publisher with its `PLAN_EVENT` notifier.
pub struct PlanPorts {
    publisher: Publisher<Ipc, Plan, ()>,
    notifier: Notifier<Ipc>,
}

impl PlanPorts {
    /// Opens the plan publisher and notifier on `node`.
    pub fn open(node: &Node<Ipc>, endpoint: &Endpoint) -> Result<Self, SetupError> {
        let publisher = plan_service(node, endpoint)?
            .publisher_builder()
            .create()
            .map_err(setup_err("cannot create the plan publisher"))?;
        let notifier = plan_event(node, endpoint)?
            .notifier_builder()
            .create()
            .map_err(setup_err("cannot create the plan notifier"))?;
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

    /// Connects to peers that appeared since the last call.
    pub fn update_connections(&self) -> Result<(), SetupError> {
        self.publisher
            .update_connections()
            .map_err(setup_err("plan publisher: update_connections"))
    }
}

/// The ports of the control thread.
pub struct ControllerPorts {
    // Ports first: fields drop in order, and the node must outlive its ports.
    states: Subscriber<Ipc, RobotState, ()>,
    state_event: Listener<Ipc>,
    plans: PlanPorts,
    telemetry: Publisher<Ipc, Telemetry, ()>,
    node: Node<Ipc>,
    cleaned: CleanupState,
}

impl ControllerPorts {
    /// Creates the node and every service and port of the control thread, then connects them.
    pub fn open(endpoint: &Endpoint) -> Result<Self, SetupError> {
        let (node, cleaned) = create_node(endpoint, "miqp_controller")?;
        let states = state_service(&node, endpoint)?
            .subscriber_builder()
            .create()
            .map_err(setup_err("cannot create the state subscriber"))?;
        let state_event = state_event(&node, endpoint)?
            .listener_builder()
            .create()
            .map_err(setup_err("cannot create the state listener"))?;
        let plans = PlanPorts::open(&node, endpoint)?;
        let telemetry = telemetry_service(&node, endpoint)?
            .publisher_builder()
            .create()
            .map_err(setup_err("cannot create the telemetry publisher"))?;
        let ports = ControllerPorts {
            states,
            state_event,
            plans,
            telemetry,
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
        self.states
            .update_connections()
            .map_err(setup_err("state subscriber: update_connections"))?;
        self.plans.update_connections()?;
        self.telemetry
            .update_connections()
            .map_err(setup_err("telemetry publisher: update_connections"))
    }

    /// Waits up to `timeout` for a `STATE_EVENT` notification (collecting all pending ones).
    /// Returns whether one arrived. A signal interrupting the wait is an [`IpcError::Wait`].
    pub fn wait_for_state(&self, timeout: Duration) -> Result<bool, IpcError> {
        self.state_event
            .timed_wait(|_| {}, timeout)
            .map(|n| n > 0)
            .map_err(|_| IpcError::Wait)
    }

    /// Drains the state subscriber: the newest sample and how many older ones were skipped.
    pub fn take_newest_state(&self) -> Result<Option<(RobotState, u64)>, IpcError> {
        let mut newest: Option<RobotState> = None;
        let mut skipped = 0u64;
        while let Some(sample) = self.states.receive().map_err(IpcError::Receive)? {
            if newest.replace(*sample).is_some() {
                skipped += 1;
            }
        }
        Ok(newest.map(|s| (s, skipped)))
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
