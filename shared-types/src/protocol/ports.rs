//! The ports of each side: [`RobotPorts`] for the robot (or the simulator bridge standing in for
//! it) and [`controller_side`] for the controller's threads. Every port keeps iceoryx2's default
//! port settings; the service settings come from the service functions of the parent module.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use super::{
    plan_event, plan_service, state_event, state_service, telemetry_service,
    velocity_command_service, Endpoint, EventService, Ipc, PortError, ProtocolError, PubSubService,
};
use crate::{Plan, RobotState, Telemetry, VelocityCommand};

fn port_err<E>(port: &'static str, wrap: fn(E) -> PortError) -> impl FnOnce(E) -> ProtocolError {
    move |e| ProtocolError::CreatePort {
        port,
        cause: wrap(e),
    }
}

fn connect<P: UpdateConnections>(port: &P, name: &'static str) -> Result<(), ProtocolError> {
    port.update_connections()
        .map_err(|cause| ProtocolError::Connect { port: name, cause })
}

/// The robot side's ports (and the services they belong to): it publishes states and notifies
/// `STATE_EVENT`, takes plans after `PLAN_EVENT`, and reads the controller's telemetry.
pub struct RobotPorts {
    // Ports first: fields drop in order, and a port's service handle must outlive it.
    /// Publishes [`RobotState`] samples on `STATE`.
    pub state_publisher: Publisher<Ipc, RobotState, ()>,
    /// Notifies `STATE_EVENT` after each state.
    pub state_notifier: Notifier<Ipc>,
    /// Receives [`Plan`] samples from `PLAN`.
    pub plan_subscriber: Subscriber<Ipc, Plan, ()>,
    /// Woken by `PLAN_EVENT` after each plan.
    pub plan_listener: Listener<Ipc>,
    /// Receives [`Telemetry`] samples from `TELEMETRY`.
    pub telemetry_subscriber: Subscriber<Ipc, Telemetry, ()>,
    state: PubSubService<RobotState>,
    plan: PubSubService<Plan>,
    telemetry: PubSubService<Telemetry>,
    state_event: EventService,
    _plan_event: EventService,
}

impl RobotPorts {
    /// Opens (or creates) the five services on `node` and creates the robot side's ports, then
    /// connects them to the peers present now.
    pub fn open(node: &Node<Ipc>, endpoint: &Endpoint) -> Result<RobotPorts, ProtocolError> {
        let state = state_service(node, endpoint)?;
        let plan = plan_service(node, endpoint)?;
        let telemetry = telemetry_service(node, endpoint)?;
        let state_event = state_event(node, endpoint)?;
        let plan_event = plan_event(node, endpoint)?;
        let ports = RobotPorts {
            state_publisher: state.publisher_builder().create().map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => ProtocolError::StateTaken {
                    service: state.name().to_string(),
                },
                e => ProtocolError::CreatePort {
                    port: "state publisher",
                    cause: PortError::Publisher(e),
                },
            })?,
            state_notifier: state_event
                .notifier_builder()
                .create()
                .map_err(port_err("state notifier", PortError::Notifier))?,
            plan_subscriber: plan
                .subscriber_builder()
                .create()
                .map_err(port_err("plan subscriber", PortError::Subscriber))?,
            plan_listener: plan_event
                .listener_builder()
                .create()
                .map_err(port_err("plan listener", PortError::Listener))?,
            telemetry_subscriber: telemetry
                .subscriber_builder()
                .create()
                .map_err(port_err("telemetry subscriber", PortError::Subscriber))?,
            state,
            plan,
            telemetry,
            state_event,
            _plan_event: plan_event,
        };
        ports.update_connections()?;
        Ok(ports)
    }

    /// Connects every port to the peers present now (iceoryx2 also does it on send/receive;
    /// a new connection maps the peer's memory, so do it outside the tick when possible).
    pub fn update_connections(&self) -> Result<(), ProtocolError> {
        connect(&self.state_publisher, "state publisher")?;
        connect(&self.state_notifier, "state notifier")?;
        connect(&self.plan_subscriber, "plan subscriber")?;
        connect(&self.telemetry_subscriber, "telemetry subscriber")
    }

    /// Robot sides publishing states now (this one included; dead ones until cleaned up).
    pub fn state_publishers(&self) -> usize {
        self.state.dynamic_config().number_of_publishers()
    }

    /// Whether the controller's ports are there: a state subscriber and listener, a plan
    /// publisher and a telemetry publisher.
    pub fn controller_present(&self) -> bool {
        self.state.dynamic_config().number_of_subscribers() >= 1
            && self.state_event.dynamic_config().number_of_listeners() >= 1
            && self.plan.dynamic_config().number_of_publishers() >= 1
            && self.telemetry.dynamic_config().number_of_publishers() >= 1
    }
}

/// The controller side's ports, one function each: every function opens (or creates) its
/// service with the contract's settings, creates the port and drops the service handle (the
/// port keeps the service alive).
pub mod controller_side {
    use super::*;

    /// The `STATE` subscriber (control thread).
    pub fn state_subscriber(
        node: &Node<Ipc>,
        endpoint: &Endpoint,
    ) -> Result<Subscriber<Ipc, RobotState, ()>, ProtocolError> {
        state_service(node, endpoint)?
            .subscriber_builder()
            .create()
            .map_err(port_err("state subscriber", PortError::Subscriber))
    }

    /// The `VELOCITY_COMMAND` subscriber (control thread).
    pub fn command_subscriber(
        node: &Node<Ipc>,
        endpoint: &Endpoint,
    ) -> Result<Subscriber<Ipc, VelocityCommand, ()>, ProtocolError> {
        velocity_command_service(node, endpoint)?
            .subscriber_builder()
            .create()
            .map_err(port_err(
                "velocity command subscriber",
                PortError::Subscriber,
            ))
    }

    /// The `STATE_EVENT` listener (control thread).
    pub fn state_listener(
        node: &Node<Ipc>,
        endpoint: &Endpoint,
    ) -> Result<Listener<Ipc>, ProtocolError> {
        state_event(node, endpoint)?
            .listener_builder()
            .create()
            .map_err(port_err("state listener", PortError::Listener))
    }

    /// A `PLAN` publisher (control thread and watchdog thread: one each).
    pub fn plan_publisher(
        node: &Node<Ipc>,
        endpoint: &Endpoint,
    ) -> Result<Publisher<Ipc, Plan, ()>, ProtocolError> {
        plan_service(node, endpoint)?
            .publisher_builder()
            .create()
            .map_err(port_err("plan publisher", PortError::Publisher))
    }

    /// A `PLAN_EVENT` notifier (with each plan publisher).
    pub fn plan_notifier(
        node: &Node<Ipc>,
        endpoint: &Endpoint,
    ) -> Result<Notifier<Ipc>, ProtocolError> {
        plan_event(node, endpoint)?
            .notifier_builder()
            .create()
            .map_err(port_err("plan notifier", PortError::Notifier))
    }

    /// The `TELEMETRY` publisher (control thread).
    pub fn telemetry_publisher(
        node: &Node<Ipc>,
        endpoint: &Endpoint,
    ) -> Result<Publisher<Ipc, Telemetry, ()>, ProtocolError> {
        telemetry_service(node, endpoint)?
            .publisher_builder()
            .create()
            .map_err(port_err("telemetry publisher", PortError::Publisher))
    }

    /// Connects `port` to the peers present now; `name` says which port in the error.
    pub fn update_connections<P: UpdateConnections>(
        port: &P,
        name: &'static str,
    ) -> Result<(), ProtocolError> {
        connect(port, name)
    }
}
