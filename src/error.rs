//! [`CliError`]: a failed command and its documented exit code.

use crate::csvio::CsvError;
use tlpm_client::{CallError, ConnectError, report};
use tlpm_remote::{RemoteCallError, RemoteConnectError};

/// A failed command, with its exit code.
#[derive(Debug)]
pub enum CliError {
    /// Exit 1: input, geometry or arguments unreadable.
    Input(String),
    /// Exit 2: no server, server gone, service mismatch.
    Service(String),
    /// A command that printed its own error (`tlpm serve`), with its exit code.
    Exit(i32),
}

impl CliError {
    /// The documented exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Input(_) => 1,
            CliError::Service(_) => 2,
            CliError::Exit(code) => *code,
        }
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CliError::Input(m) | CliError::Service(m) => f.write_str(m),
            CliError::Exit(code) => write!(f, "exit {code}"),
        }
    }
}

impl std::error::Error for CliError {}

impl From<CsvError> for CliError {
    fn from(e: CsvError) -> Self {
        CliError::Input(e.to_string())
    }
}

impl From<std::io::Error> for CliError {
    fn from(e: std::io::Error) -> Self {
        CliError::Input(format!("i/o error: {e}"))
    }
}

impl From<std::convert::Infallible> for CliError {
    fn from(e: std::convert::Infallible) -> Self {
        match e {}
    }
}

impl From<CallError> for CliError {
    fn from(e: CallError) -> Self {
        match e {
            CallError::BadInput { .. } => CliError::Input(report(&e)),
            other => CliError::Service(report(&other)),
        }
    }
}

impl From<RemoteCallError> for CliError {
    fn from(e: RemoteCallError) -> Self {
        match e {
            RemoteCallError::Call(c) => c.into(),
            other => CliError::Service(report(&other)),
        }
    }
}

impl From<ConnectError> for CliError {
    fn from(e: ConnectError) -> Self {
        match &e {
            ConnectError::NoServer { service } => CliError::Service(format!(
                "no tlpm-server answers on service `{service}` (start one with `tlpm-server --service {service}`, or \
                 use --local)"
            )),
            ConnectError::BadName(m) => CliError::Input(format!("--service: {m}")),
            _ => CliError::Service(report(&e)),
        }
    }
}

impl From<RemoteConnectError> for CliError {
    fn from(e: RemoteConnectError) -> Self {
        match e {
            RemoteConnectError::Connect(c) => c.into(),
            RemoteConnectError::NoGateway { .. } => CliError::Service(format!(
                "{e} (start one beside the server with `tlpm-gateway --service NAME --listen ENDPOINT`)"
            )),
            other => CliError::Service(report(&other)),
        }
    }
}

impl From<crate::child::ChildError> for CliError {
    fn from(e: crate::child::ChildError) -> Self {
        CliError::Service(e.to_string())
    }
}
