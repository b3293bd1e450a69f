//! [`ProtocolError`]: why the co-process link could not be set up or cleaned up.

use std::fmt;

use iceoryx2::node::{NodeCreationFailure, NodeListFailure};
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::update_connections::ConnectionFailure;
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::service_name::ServiceNameError;

/// Why a service could not be opened or created.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpenError {
    /// A publish–subscribe service (e.g. its settings differ from the peer's).
    PubSub(PublishSubscribeOpenOrCreateError),
    /// An event service.
    Event(EventOpenOrCreateError),
}

impl fmt::Display for OpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OpenError::PubSub(e) => write!(f, "{e}"),
            OpenError::Event(e) => write!(f, "{e}"),
        }
    }
}

/// Why a port could not be created.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PortError {
    /// A publisher.
    Publisher(PublisherCreateError),
    /// A subscriber.
    Subscriber(SubscriberCreateError),
    /// A notifier.
    Notifier(NotifierCreateError),
    /// A listener.
    Listener(ListenerCreateError),
}

impl fmt::Display for PortError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PortError::Publisher(e) => write!(f, "{e}"),
            PortError::Subscriber(e) => write!(f, "{e}"),
            PortError::Notifier(e) => write!(f, "{e}"),
            PortError::Listener(e) => write!(f, "{e}"),
        }
    }
}

/// A failure of the co-process set-up or clean-up. Set-up only: the ports' per-tick operations
/// have their own small error types in iceoryx2.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ProtocolError {
    /// The iceoryx2 prefix is not a valid file name.
    InvalidPrefix {
        /// The prefix given.
        prefix: String,
        /// Why iceoryx2 refused it.
        cause: SemanticStringError,
    },
    /// A node name iceoryx2 refuses.
    InvalidNodeName {
        /// The name given.
        name: String,
        /// Why iceoryx2 refused it.
        cause: SemanticStringError,
    },
    /// A service name (`root/name`) iceoryx2 refuses.
    InvalidServiceName {
        /// The full name.
        name: String,
        /// Why iceoryx2 refused it.
        cause: ServiceNameError,
    },
    /// The node could not be created.
    CreateNode(NodeCreationFailure),
    /// A service could not be opened or created.
    OpenService {
        /// The full service name.
        service: String,
        /// Why.
        cause: OpenError,
    },
    /// A port could not be created.
    CreatePort {
        /// Which port (e.g. "plan publisher").
        port: &'static str,
        /// Why.
        cause: PortError,
    },
    /// A port could not connect to its peers.
    Connect {
        /// Which port.
        port: &'static str,
        /// Why.
        cause: ConnectionFailure,
    },
    /// A service exists with another protocol version or message layout: the peer was built
    /// from another version of the project.
    VersionMismatch {
        /// The full service name.
        service: String,
        /// This build's [`super::protocol_id`].
        ours: String,
    },
    /// Two robot sides already publish states (the one being served and one being refused).
    StateTaken {
        /// The full service name.
        service: String,
    },
    /// A clean-up needs an explicit prefix: iceoryx2's default domain is shared with other
    /// applications.
    NoPrefix,
    /// The nodes of the prefix could not be listed.
    ListNodes(NodeListFailure),
    /// The prefix's management segment could not be removed (iceoryx2's error, as text: its
    /// type is not exported by the `iceoryx2` crate).
    RemoveDomain(String),
}

impl fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProtocolError::InvalidPrefix { prefix, cause } => {
                write!(
                    f,
                    "iceoryx2 prefix `{prefix}` is not a valid file name: {cause:?}"
                )
            }
            ProtocolError::InvalidNodeName { name, cause } => {
                write!(f, "invalid iceoryx2 node name `{name}`: {cause:?}")
            }
            ProtocolError::InvalidServiceName { name, cause } => {
                write!(f, "invalid service name `{name}`: {cause:?}")
            }
            ProtocolError::CreateNode(e) => write!(f, "cannot create the iceoryx2 node: {e}"),
            ProtocolError::OpenService { service, cause } => {
                write!(f, "cannot open or create service `{service}`: {cause}")
            }
            ProtocolError::CreatePort { port, cause } => {
                write!(f, "cannot create the {port}: {cause}")
            }
            ProtocolError::Connect { port, cause } => {
                write!(f, "{port}: update_connections: {cause}")
            }
            ProtocolError::VersionMismatch { service, ours } => write!(
                f,
                "service `{service}` was created by a peer built from another version of the \
                 protocol (messages or their layout differ; this build is {ours}): build the \
                 controller and the robot side from the same version"
            ),
            ProtocolError::StateTaken { service } => write!(
                f,
                "service `{service}` already has two robot sides publishing states: another \
                 bridge is connected to this controller"
            ),
            ProtocolError::NoPrefix => f.write_str(
                "an explicit iceoryx2 prefix is needed (--ipc-prefix): the default domain is \
                 shared with other applications",
            ),
            ProtocolError::ListNodes(e) => write!(f, "cannot list the iceoryx2 nodes: {e}"),
            ProtocolError::RemoveDomain(e) => {
                write!(f, "cannot remove the iceoryx2 management segment: {e}")
            }
        }
    }
}

impl std::error::Error for ProtocolError {}
