//! The errors of connecting and calling.

use std::sync::Arc;
use tlpm_wire::{ErrorCode, IpcError, MAX_BATCH, NameError};

/// A failure of the network layer under a remote connection (Zenoh's error as the
/// [`source`](std::error::Error::source)). The local [`Client`](crate::Client) never returns
/// it; `tlpm_remote::RemoteClient` does.
#[derive(Clone, Debug)]
pub struct NetError {
    /// The step that failed (`"open session"`, `"send query"`, …).
    pub what: &'static str,
    source: Arc<dyn std::error::Error + Send + Sync>,
}

impl NetError {
    /// Wraps the network layer's error `e` of step `what`.
    pub fn new(what: &'static str, e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> NetError {
        NetError { what, source: Arc::from(e.into()) }
    }
}

impl std::fmt::Display for NetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "network: {}: {}", self.what, self.source)
    }
}

impl std::error::Error for NetError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&*self.source)
    }
}

/// Why [`Client::connect`](crate::Client::connect) failed.
#[derive(Clone, Debug)]
pub enum ConnectError {
    /// The service name is not valid.
    BadName(NameError),
    /// No server serves this service.
    NoServer {
        /// The service name.
        service: String,
    },
    /// The server answered its INFO request with something else than a geometry.
    Protocol {
        /// The service name.
        service: String,
        /// What was wrong.
        detail: String,
    },
    /// The INFO call failed otherwise.
    Info(Box<CallError>),
    /// iceoryx2 could not create this process's node (its files in `/tmp/iceoryx2` and
    /// `/dev/shm` are owner-only: another user's service cannot be reached).
    Node(IpcError),
    /// iceoryx2 failed.
    Ipc(IpcError),
    /// A remote connection: no `tlpm-gateway` could be reached at the endpoint, or none there
    /// serves this service.
    NoGateway {
        /// The endpoint asked for (`tcp/127.0.0.1:7447`).
        endpoint: String,
        /// The service name.
        service: String,
        /// What happened.
        detail: String,
    },
    /// A remote connection: the network layer failed otherwise.
    Net(NetError),
}

/// Why a call failed.
#[derive(Clone, Debug)]
pub enum CallError {
    /// The server disappeared before answering.
    ServerGone,
    /// No answer within the client's timeout.
    Timeout,
    /// More than [`MAX_BATCH`] rows in one request.
    TooLarge(usize),
    /// The input length is not `count × op.input_cols()`.
    BadInput {
        /// Values given.
        len: usize,
        /// Rows asked for.
        count: usize,
        /// Values per row of the op.
        cols: usize,
    },
    /// The server refused the request.
    Refused(ErrorCode),
    /// The response does not match the request.
    Protocol(String),
    /// iceoryx2 failed.
    Ipc(IpcError),
    /// A remote connection: the gateway went away (or stopped serving the service) before
    /// answering.
    GatewayGone {
        /// The gateway's endpoint.
        endpoint: String,
    },
    /// A remote connection: the network layer failed otherwise.
    Net(NetError),
}

impl std::fmt::Display for ConnectError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ConnectError::BadName(e) => write!(f, "invalid service name: {e}"),
            ConnectError::NoServer { service } => write!(f, "no tlpm-server answers on service `{service}`"),
            ConnectError::Protocol { service, detail } => write!(f, "service `{service}`: protocol mismatch: {detail}"),
            ConnectError::Info(e) => write!(f, "the server's INFO answer failed: {e}"),
            ConnectError::Node(e) => write!(
                f,
                "cannot create an iceoryx2 node ({e}); iceoryx2 keeps its files in /tmp/iceoryx2 and /dev/shm, \
                 owner-only: a service of another user cannot be reached"
            ),
            ConnectError::Ipc(e) => e.fmt(f),
            ConnectError::NoGateway { endpoint, service, detail } => {
                write!(f, "no tlpm-gateway for service `{service}` answers at {endpoint}: {detail}")
            }
            ConnectError::Net(e) => e.fmt(f),
        }
    }
}

impl std::fmt::Display for CallError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CallError::ServerGone => write!(f, "the tlpm-server went away before answering"),
            CallError::Timeout => write!(f, "the tlpm-server did not answer in time"),
            CallError::TooLarge(n) => write!(f, "batch of {n} rows is larger than the limit of {MAX_BATCH}"),
            CallError::BadInput { len, count, cols } => {
                write!(f, "bad input: {len} values for {count} rows of {cols} columns")
            }
            CallError::Refused(e) => write!(f, "the server refused the request: {e}"),
            CallError::Protocol(m) => write!(f, "protocol error: {m}"),
            CallError::Ipc(e) => e.fmt(f),
            CallError::GatewayGone { endpoint } => {
                write!(f, "the tlpm-gateway at {endpoint} went away before answering")
            }
            CallError::Net(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for ConnectError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ConnectError::BadName(e) => Some(e),
            ConnectError::Info(e) => Some(&**e),
            ConnectError::Node(e) | ConnectError::Ipc(e) => Some(e),
            ConnectError::Net(e) => Some(e),
            _ => None,
        }
    }
}

impl std::error::Error for CallError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            CallError::Ipc(e) => Some(e),
            CallError::Net(e) => Some(e),
            _ => None,
        }
    }
}

impl From<IpcError> for CallError {
    fn from(e: IpcError) -> Self {
        CallError::Ipc(e)
    }
}

impl From<IpcError> for ConnectError {
    fn from(e: IpcError) -> Self {
        ConnectError::Ipc(e)
    }
}
