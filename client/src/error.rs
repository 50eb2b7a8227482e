//! The errors of connecting and calling through shared memory. Each error's `Display` says
//! what failed at its own level only; the cause is its [`source`](std::error::Error::source),
//! so that a report of the whole chain ([`report`]) prints every cause once.
//!
//! The remote transport's own failures (the network, the gateway) are in `tlpm-remote`, which
//! wraps these.

use tlpm_wire::{ErrorCode, IpcError, MAX_BATCH, NameError};

/// Why [`Client::connect`](crate::Client::connect) failed.
#[derive(Clone, Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConnectError {
    /// The service name is not valid.
    #[error("invalid service name")]
    BadName(#[source] NameError),
    /// No server serves this service (none was started, or it is gone).
    #[error("no tlpm-server answers on service `{service}`")]
    NoServer {
        /// The service name.
        service: String,
    },
    /// The service exists but this process may not open it: iceoryx2 keeps a service's files
    /// in `/tmp/iceoryx2` and `/dev/shm` owner-only, so a service of another user cannot be
    /// reached.
    #[error(
        "permission denied on service `{service}` (iceoryx2's files are owner-only: a service of another user \
         cannot be reached)"
    )]
    PermissionDenied {
        /// The service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: IpcError,
    },
    /// The service was made by another iceoryx2 version or with other payload or header
    /// types (another build of the protocol).
    #[error("service `{service}` was created by an incompatible iceoryx2 version or protocol build")]
    Incompatible {
        /// The service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: IpcError,
    },
    /// The server speaks another [`PROTOCOL_VERSION`](tlpm_wire::PROTOCOL_VERSION): it refused
    /// this client's INFO request.
    #[error("service `{service}` speaks another tlpm protocol version than this client's ({ours})")]
    ProtocolVersion {
        /// The service name.
        service: String,
        /// This client's version.
        ours: u32,
    },
    /// The service's shared-memory resources are missing, half-made or damaged (a process
    /// died while creating them, say).
    #[error("service `{service}` is in a corrupted state")]
    Corrupted {
        /// The service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: IpcError,
    },
    /// The server answered its INFO request with something else than a geometry.
    #[error("service `{service}`: the INFO answer of {values} values is not a geometry")]
    BadInfo {
        /// The service name.
        service: String,
        /// Values received.
        values: usize,
    },
    /// The INFO call failed otherwise.
    #[error("the server's INFO answer failed")]
    Info(#[source] CallError),
    /// iceoryx2 could not create this process's node (its files in `/tmp/iceoryx2` and
    /// `/dev/shm` are owner-only, so a process of another user fails here).
    #[error(
        "cannot create an iceoryx2 node (iceoryx2 keeps its files in /tmp/iceoryx2 and /dev/shm, owner-only: a \
         service of another user cannot be reached)"
    )]
    Node(#[source] IpcError),
    /// iceoryx2 failed otherwise.
    #[error("cannot open the service's ports")]
    Ipc(#[source] IpcError),
}

/// A response that does not match its request.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ProtocolError {
    /// The response carries another sequence id (or another magic).
    #[error("response for sequence {got} to request {sent}")]
    Sequence {
        /// The response's sequence id.
        got: u64,
        /// The request's.
        sent: u64,
    },
    /// The response has another number of values than the op's output.
    #[error("{got} values, expected {expected}")]
    Length {
        /// Values received.
        got: usize,
        /// Values expected.
        expected: usize,
    },
    /// Bytes from the network that are not a response.
    #[error("a reply of {bytes} bytes is not a response")]
    NotAResponse {
        /// Its length.
        bytes: usize,
    },
}

/// Why a call failed.
#[derive(Clone, Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CallError {
    /// The server disappeared before answering.
    #[error("the tlpm-server went away before answering")]
    ServerGone,
    /// No answer within the client's timeout.
    #[error("the tlpm-server did not answer in time")]
    Timeout,
    /// More than [`MAX_BATCH`] rows in one request.
    #[error("batch of {0} rows is larger than the limit of {MAX_BATCH}")]
    TooLarge(usize),
    /// The input (or output) length is not `count × cols`.
    #[error("bad input: {len} values for {count} rows of {cols} columns")]
    BadInput {
        /// Values given.
        len: usize,
        /// Rows asked for.
        count: usize,
        /// Values per row of the op.
        cols: usize,
    },
    /// The call's options are not the op's (checked before anything is sent).
    #[error("bad options")]
    BadOptions(#[source] tlpm_core::ops::OptionsError),
    /// The server refused the request.
    #[error("the server refused the request: {0}")]
    Refused(ErrorCode),
    /// The response does not match the request.
    #[error("protocol error")]
    Protocol(#[source] ProtocolError),
    /// iceoryx2 failed.
    #[error("shared-memory transport failed")]
    Ipc(#[source] IpcError),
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

impl From<ProtocolError> for CallError {
    fn from(e: ProtocolError) -> Self {
        CallError::Protocol(e)
    }
}

/// `e` and each of its causes, joined by `: `, each printed once (`no tlpm-server …`, `cannot
/// create an iceoryx2 node: iceoryx2: create node: NodeCreationFailure::…`).
pub fn report(e: &(dyn std::error::Error + 'static)) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chain prints each cause once: a wrapper's own message, then the cause's.
    #[test]
    fn a_report_names_each_cause_once() {
        #[derive(Debug, thiserror::Error)]
        #[error("the root cause")]
        struct Root;
        let e = ConnectError::Node(IpcError::new("create node", Root));
        let r = report(&e);
        assert!(r.starts_with("cannot create an iceoryx2 node ("), "{r}");
        assert!(r.ends_with("cannot be reached): iceoryx2: create node: the root cause"), "{r}");
        assert_eq!(r.matches("the root cause").count(), 1);
        let e = ConnectError::Info(CallError::Protocol(ProtocolError::Length { got: 3, expected: 7 }));
        assert_eq!(report(&e), "the server's INFO answer failed: protocol error: 3 values, expected 7");
    }
}
