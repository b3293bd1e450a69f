//! The co-process contract between the controller and the robot side, written once.
//!
//! This module owns everything both processes must agree on to talk over iceoryx2 (the
//! processes and the data flow per tick are described in `docs/design.md`):
//!
//! - where the services live: an [`Endpoint`] (the iceoryx2 `global.prefix` that isolates the
//!   files of one deployment, and the root of the service names) and its iceoryx2 [`Config`];
//! - the six service names ([`services`]) and their settings: one function per service
//!   ([`state_service`], [`plan_service`], [`telemetry_service`],
//!   [`velocity_command_service`], [`state_event`], [`plan_event`]), which both sides call;
//! - node creation ([`create_node`]: iceoryx2's signal handling disabled, because the
//!   applications handle SIGINT/SIGTERM themselves; stale resources of dead nodes cleaned);
//! - the ports of each side: [`RobotPorts`] (what a robot or the simulator bridge opens) and
//!   [`controller_side`] (what the controller's control and watchdog threads open);
//! - resource clean-up: [`remove_domain_if_empty`] removes the one file iceoryx2 keeps per
//!   prefix once no node is left, [`leftovers`] lists what a prefix left behind.
//!
//! Settings: both sides `open_or_create` every service with the same values, because iceoryx2
//! opens a service only with settings it supports, and with the attribute
//! [`ATTRIBUTE_KEY`] = [`protocol_id`] (the protocol version and a hash of the message layouts):
//! a peer built from another version is refused ([`ProtocolError::VersionMismatch`]). Every publish–subscribe service has a
//! subscriber buffer of [`services::SUBSCRIBER_BUFFER`] samples with safe overflow (the newest
//! samples win) and history 0; `PLAN` allows [`services::PLAN_PUBLISHERS`] publishers (the
//! controller's control thread and its watchdog thread), `VELOCITY_COMMAND`
//! [`services::COMMAND_PUBLISHERS`], `STATE` two and `TELEMETRY` one. The event
//! services and every port keep iceoryx2's defaults.
//!
//! Everything here runs at set-up and allocates; the ports it returns are used on the tick path
//! directly (their `receive`, `notify` and `try_wait` allocate nothing, `loan_uninit` one `Rc`:
//! see the measured facts about the dependencies in `docs/design.md`).

mod cleanup;
mod error;
mod ports;
mod version;

use std::path::{Path, PathBuf};

use iceoryx2::node::CleanupState;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::{Plan, RobotState, Telemetry, VelocityCommand};

pub use cleanup::{cleanup, cleanup_in, CleanupReport, LiveNode, IPC_DIRS};
pub use error::{OpenError, PortError, ProtocolError};
pub use ports::{controller_side, RobotPorts};
pub use version::{protocol_id, ATTRIBUTE_KEY, LAYOUT_HASH, PROTOCOL_VERSION};

/// The iceoryx2 service flavour both sides use: inter-process, single-threaded ports.
pub type Ipc = ipc::Service;

/// A publish–subscribe service of payload `T`, as opened by [`state_service`] and the others.
pub type PubSubService<T> = publish_subscribe::PortFactory<Ipc, T, ()>;
/// An event service, as opened by [`state_event`] and [`plan_event`].
pub type EventService = event::PortFactory<Ipc>;

/// Names of the iceoryx2 services both sides use (prefixed by the deployment's service root),
/// and the numbers their settings are made of.
pub mod services {
    /// Default root of the service names.
    pub const DEFAULT_ROOT: &str = "miqp_walk";
    /// Robot → controller: [`crate::RobotState`] samples (publish–subscribe).
    pub const STATE: &str = "robot_state";
    /// Robot → controller: "a new state sample is there" (event).
    pub const STATE_EVENT: &str = "robot_state_event";
    /// Controller → robot: [`crate::Plan`] (publish–subscribe).
    pub const PLAN: &str = "plan";
    /// Controller → robot: "a new plan is there" (event).
    pub const PLAN_EVENT: &str = "plan_event";
    /// Controller → anyone: [`crate::Telemetry`] (publish–subscribe).
    pub const TELEMETRY: &str = "telemetry";

    /// Anyone → controller: [`crate::VelocityCommand`] (publish–subscribe, up to
    /// [`COMMAND_PUBLISHERS`] publishers: joystick nodes, `controller cmd`).
    pub const VELOCITY_COMMAND: &str = "velocity_command";

    /// Subscriber buffer of every publish–subscribe service (samples; safe overflow, history 0).
    /// Both sides open the services with the same settings, or iceoryx2 refuses the second one.
    pub const SUBSCRIBER_BUFFER: usize = 4;
    /// Publishers of [`PLAN`]: the controller's control thread and its watchdog thread.
    pub const PLAN_PUBLISHERS: usize = 2;
    /// Publishers of [`STATE`]: the robot side being served, and one more, whose states the
    /// controller refuses with a clear answer while the first one's session is live (a third
    /// robot side cannot open its publisher: [`crate::protocol::ProtocolError::StateTaken`]).
    pub const STATE_PUBLISHERS: usize = 2;
    /// Publishers of [`VELOCITY_COMMAND`] at once.
    pub const COMMAND_PUBLISHERS: usize = 8;

    /// `root/name`, the full service name.
    pub fn full_name(root: &str, name: &str) -> String {
        format!("{root}/{name}")
    }
}

/// Where the services of one deployment live.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Endpoint {
    /// iceoryx2 `global.prefix`: every file the services create starts with it; `None` =
    /// iceoryx2's default (a domain shared with other applications).
    pub prefix: Option<String>,
    /// Root of the service names ([`services::full_name`]).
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

impl Endpoint {
    /// The default service root under the iceoryx2 prefix `prefix`.
    pub fn with_prefix(prefix: impl Into<String>) -> Self {
        Endpoint {
            prefix: Some(prefix.into()),
            ..Endpoint::default()
        }
    }

    /// The iceoryx2 configuration: the default one with `global.prefix` replaced.
    pub fn config(&self) -> Result<Config, ProtocolError> {
        let mut config = Config::default();
        if let Some(p) = &self.prefix {
            config.global.prefix =
                FileName::new(p.as_bytes()).map_err(|cause| ProtocolError::InvalidPrefix {
                    prefix: p.clone(),
                    cause,
                })?;
        }
        Ok(config)
    }

    /// The full name of service `name` (one of [`services`]).
    pub fn service_name(&self, name: &str) -> Result<ServiceName, ProtocolError> {
        let full = services::full_name(&self.service_root, name);
        ServiceName::new(&full)
            .map_err(|cause| ProtocolError::InvalidServiceName { name: full, cause })
    }
}

/// A fresh session number for a robot side ([`crate::RobotState::session`]): non-zero, and
/// different for every call in any process (the process id, the wall clock in nanoseconds and a
/// per-process counter, mixed).
pub fn new_session_id() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mut x = nanos
        ^ (u64::from(std::process::id()) << 40)
        ^ COUNTER
            .fetch_add(1, Ordering::Relaxed)
            .wrapping_mul(0x9e37_79b9_7f4a_7c15);
    // splitmix64's finaliser: nearby inputs give unrelated numbers.
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^= x >> 31;
    x.max(1)
}

/// Creates a node named `name` under `endpoint`'s prefix, with iceoryx2's signal handling
/// disabled (the application owns SIGINT/SIGTERM), and removes the stale resources of dead
/// nodes under the same prefix. Returns the node and what the clean-up did.
pub fn create_node(
    endpoint: &Endpoint,
    name: &str,
) -> Result<(Node<Ipc>, CleanupState), ProtocolError> {
    let config = endpoint.config()?;
    let node_name = NodeName::new(name).map_err(|cause| ProtocolError::InvalidNodeName {
        name: name.to_string(),
        cause,
    })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ProtocolError::CreateNode)?;
    let cleaned = node.try_cleanup_dead_nodes();
    Ok((node, cleaned))
}

/// Requires (or, creating the service, defines) [`ATTRIBUTE_KEY`] = [`protocol_id`].
fn protocol_verifier() -> AttributeVerifier {
    let key = AttributeKey::new(ATTRIBUTE_KEY.as_bytes()).expect("a valid attribute key");
    let value = AttributeValue::new(protocol_id().as_bytes()).expect("a valid attribute value");
    AttributeVerifier::new()
        .require(&key, &value)
        .expect("one attribute is within iceoryx2's limit")
}

fn version_mismatch(service: &ServiceName) -> ProtocolError {
    ProtocolError::VersionMismatch {
        service: service.to_string(),
        ours: protocol_id(),
    }
}

fn pub_sub<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
    name: &str,
    publishers: usize,
) -> Result<PubSubService<T>, ProtocolError> {
    let service = endpoint.service_name(name)?;
    node.service_builder(&service)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(services::SUBSCRIBER_BUFFER)
        .history_size(0)
        .max_publishers(publishers)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&protocol_verifier())
        .map_err(|e| match e {
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleAttributes
                | PublishSubscribeOpenError::IncompatibleTypes,
            ) => version_mismatch(&service),
            e => ProtocolError::OpenService {
                service: service.to_string(),
                cause: OpenError::PubSub(e),
            },
        })
}

fn event_service(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
    name: &str,
) -> Result<EventService, ProtocolError> {
    let service = endpoint.service_name(name)?;
    node.service_builder(&service)
        .event()
        .open_or_create_with_attributes(&protocol_verifier())
        .map_err(|e| match e {
            EventOpenOrCreateError::EventOpenError(EventOpenError::IncompatibleAttributes) => {
                version_mismatch(&service)
            }
            e => ProtocolError::OpenService {
                service: service.to_string(),
                cause: OpenError::Event(e),
            },
        })
}

/// The `STATE` service (robot → controller; [`services::STATE_PUBLISHERS`] publishers).
pub fn state_service(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
) -> Result<PubSubService<RobotState>, ProtocolError> {
    pub_sub(node, endpoint, services::STATE, services::STATE_PUBLISHERS)
}

/// The `PLAN` service (controller → robot; [`services::PLAN_PUBLISHERS`] publishers).
pub fn plan_service(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
) -> Result<PubSubService<Plan>, ProtocolError> {
    pub_sub(node, endpoint, services::PLAN, services::PLAN_PUBLISHERS)
}

/// The `TELEMETRY` service (controller → anyone; one publisher).
pub fn telemetry_service(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
) -> Result<PubSubService<Telemetry>, ProtocolError> {
    pub_sub(node, endpoint, services::TELEMETRY, 1)
}

/// The `VELOCITY_COMMAND` service (anyone → controller; [`services::COMMAND_PUBLISHERS`]
/// publishers).
pub fn velocity_command_service(
    node: &Node<Ipc>,
    endpoint: &Endpoint,
) -> Result<PubSubService<VelocityCommand>, ProtocolError> {
    pub_sub(
        node,
        endpoint,
        services::VELOCITY_COMMAND,
        services::COMMAND_PUBLISHERS,
    )
}

/// The `STATE_EVENT` event (the robot notifies after each state).
pub fn state_event(node: &Node<Ipc>, endpoint: &Endpoint) -> Result<EventService, ProtocolError> {
    event_service(node, endpoint, services::STATE_EVENT)
}

/// The `PLAN_EVENT` event (the controller notifies after each plan).
pub fn plan_event(node: &Node<Ipc>, endpoint: &Endpoint) -> Result<EventService, ProtocolError> {
    event_service(node, endpoint, services::PLAN_EVENT)
}

/// Removes the domain's persistent management segment (`<prefix>…node.<version>.global_mgmt`,
/// a node counter that iceoryx2 creates per prefix and never removes) when no node, alive or
/// dead, is left under the prefix. Only for an explicit prefix: the default domain is shared
/// with other applications. Call after every node of the process is dropped. Returns whether
/// the segment was removed.
pub fn remove_domain_if_empty(endpoint: &Endpoint) -> Result<bool, ProtocolError> {
    if endpoint.prefix.is_none() {
        return Ok(false);
    }
    let config = endpoint.config()?;
    let mut nodes = 0usize;
    Node::<Ipc>::list(&config, |_| {
        nodes += 1;
        CallbackProgression::Stop
    })
    .map_err(ProtocolError::ListNodes)?;
    if nodes > 0 {
        return Ok(false);
    }
    // SAFETY: no node uses the domain any more (a peer creating one right now would recreate
    // the segment: the counter only seeds unique node ids together with the process id).
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) }
        .map_err(|e| ProtocolError::RemoveDomain(format!("{e:?}")))
}

/// Every file or directory below `dir` (at any depth) whose name contains `needle`: what a
/// prefix left behind under `/dev/shm` or `/tmp/iceoryx2` (iceoryx2's default locations). A
/// missing directory holds nothing.
pub fn leftovers(dir: &Path, needle: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return found;
    };
    for e in entries.flatten() {
        let p = e.path();
        if e.file_name().to_string_lossy().contains(needle) {
            found.push(p.clone());
        }
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            found.extend(leftovers(&p, needle));
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_and_names() {
        let e = Endpoint::with_prefix("st_test_");
        assert_eq!(e.config().unwrap().global.prefix.as_bytes(), b"st_test_");
        assert!(matches!(
            Endpoint::with_prefix("a/b").config(),
            Err(ProtocolError::InvalidPrefix { .. })
        ));
        assert_eq!(
            e.service_name(services::PLAN).unwrap().as_str(),
            "miqp_walk/plan"
        );
        let d = Endpoint::default();
        assert_eq!(
            d.config().unwrap().global.prefix,
            Config::default().global.prefix
        );
        // The default domain is never removed.
        assert_eq!(remove_domain_if_empty(&d), Ok(false));
        let (a, b) = (new_session_id(), new_session_id());
        assert!(a != 0 && b != 0 && a != b);
    }

    /// A peer built from another version created the state service: ours is refused with an
    /// error that says so, never connected.
    #[test]
    fn a_peer_of_another_protocol_version_is_refused() {
        use iceoryx2::service::attribute::AttributeSpecifier;
        let e = Endpoint::with_prefix(format!("st_ver{}_", std::process::id()));
        let (node, _) = create_node(&e, "old_build").unwrap();
        let key = AttributeKey::new(ATTRIBUTE_KEY.as_bytes()).unwrap();
        let old = AttributeValue::new(b"v1-0123456789abcdef").unwrap();
        let spec = AttributeSpecifier::new().define(&key, &old).unwrap();
        let service = node
            .service_builder(&e.service_name(services::STATE).unwrap())
            .publish_subscribe::<RobotState>()
            .subscriber_max_buffer_size(services::SUBSCRIBER_BUFFER)
            .history_size(0)
            .max_publishers(services::STATE_PUBLISHERS)
            .enable_safe_overflow(true)
            .create_with_attributes(&spec)
            .unwrap();
        let err = RobotPorts::open(&node, &e).err().expect("refused");
        assert!(
            matches!(&err, ProtocolError::VersionMismatch { service, ours }
                if service == "miqp_walk/robot_state" && *ours == protocol_id()),
            "{err:?}"
        );
        assert!(err.to_string().contains("another version"), "{err}");
        drop(service);
        drop(node);
        remove_domain_if_empty(&e).unwrap();
        assert!(
            cleanup(&Endpoint::default()).is_err(),
            "never the default domain"
        );
        let report = cleanup(&e).unwrap();
        assert!(
            report.live_nodes.is_empty() && report.left.is_empty(),
            "{report:?}"
        );
    }
}
