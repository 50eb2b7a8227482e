//! The errors of a remote connection: the shared-memory client's ([`ConnectError`],
//! [`CallError`]) and the network's own (no gateway, the gateway gone, Zenoh failures).

use std::sync::Arc;
use tlpm_client::{CallError, ConnectError};

/// A failure of Zenoh under a remote connection (Zenoh's error as the
/// [`source`](std::error::Error::source)).
#[derive(Clone, Debug, thiserror::Error)]
#[error("network: {what}")]
pub struct NetError {
    /// The step that failed (`"open session"`, `"send query"`, …).
    pub what: &'static str,
    #[source]
    source: Arc<dyn std::error::Error + Send + Sync>,
}

impl NetError {
    /// Wraps Zenoh's error `e` of step `what`.
    pub fn new(what: &'static str, e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> NetError {
        NetError { what, source: Arc::from(e.into()) }
    }
}

/// Why [`RemoteClient::connect`](crate::RemoteClient::connect) failed.
#[derive(Clone, Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RemoteConnectError {
    /// What a connection through shared memory can fail with (a bad name, no server behind the
    /// gateway, a bad INFO answer …).
    #[error(transparent)]
    Connect(#[from] ConnectError),
    /// No `tlpm-gateway` could be reached at the endpoint, or none there serves this service.
    #[error("no tlpm-gateway for service `{service}` answers at {endpoint}: {detail}")]
    NoGateway {
        /// The endpoint asked for (`tcp/127.0.0.1:7447`).
        endpoint: String,
        /// The service name.
        service: String,
        /// What happened.
        detail: String,
    },
    /// The gateway's Unix socket (`unixsock-stream/PATH`) exists and is listened on, but this
    /// user may not connect to it (its mode is the gateway's `--socket-mode`).
    #[error(
        "permission denied: this user may not connect to the tlpm-gateway socket {path} (tlpm-gateway --socket-mode sets who may)"
    )]
    PermissionDenied {
        /// The socket file.
        path: String,
        /// The operating system's refusal.
        #[source]
        source: Arc<std::io::Error>,
    },
    /// The network layer failed otherwise.
    #[error(transparent)]
    Net(NetError),
}

/// Why a remote call failed.
#[derive(Clone, Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RemoteCallError {
    /// What a call through shared memory can fail with (the server gone, a timeout, a refusal …).
    #[error(transparent)]
    Call(#[from] CallError),
    /// The gateway went away (or stopped serving the service) before answering.
    #[error("the tlpm-gateway at {endpoint} went away before answering")]
    GatewayGone {
        /// The gateway's endpoint.
        endpoint: String,
    },
    /// The gateway answered with an error reply instead of a response.
    #[error("the gateway replied with an error: {0}")]
    GatewayError(String),
    /// The network layer failed otherwise.
    #[error(transparent)]
    Net(NetError),
}
