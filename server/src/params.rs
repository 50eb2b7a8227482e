//! What the server is told ([`ServerParams`]) and why it can fail ([`ServerError`]).

use std::time::Duration;
use tlpm_wire::{IpcError, NameError};

/// Service limits and behaviour.
#[derive(Clone, Debug)]
pub struct ServerParams {
    /// Service name (`tlpm/<name>` on iceoryx2).
    pub service: String,
    /// Most clients at once.
    pub max_clients: usize,
    /// Requests a client may have in flight.
    pub max_in_flight: usize,
    /// How long to keep polling after a request before blocking on the WaitSet.
    pub spin: Duration,
    /// Longest block on the WaitSet: also the longest an idle server takes to notice a request
    /// from a client that does not notify `tlpm/<name>/requests` (the tlpm clients do).
    pub max_block: Duration,
    /// Period of the stats line (0: none).
    pub stats_every: Duration,
    /// Kernel threads, the serving thread included: a large batch is split over them.
    pub threads: usize,
    /// The least time before a periodic client's next request is due that the server wakes and
    /// polls for it ([`crate::schedule`]; the server raises it to its measured wake-up
    /// lateness); zero turns periodic scheduling off.
    pub lead: Duration,
    /// The most the server raises the lead to, from its measured wake-up lateness (at most
    /// [`ServerParams::lead`], the default: a fixed lead; adapting did not lower the 1 kHz
    /// p99 and cost CPU, `docs/realtime.md`).
    pub max_lead: Duration,
    /// The nice value the serving thread asks for (0: leave it). Below zero needs
    /// `CAP_SYS_NICE` (root); without it the server warns and serves at normal priority.
    pub nice: i32,
    /// How often the cleanup thread removes the resources of dead nodes (killed clients'
    /// ports, whose slots it frees); zero: only at start.
    pub cleanup_every: Duration,
}

impl Default for ServerParams {
    fn default() -> Self {
        ServerParams {
            service: "tlpm".into(),
            max_clients: 32,
            max_in_flight: 4,
            spin: Duration::from_micros(200),
            max_block: Duration::from_millis(50),
            stats_every: Duration::from_secs(10),
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            lead: Duration::from_micros(150),
            max_lead: Duration::from_micros(150),
            nice: -10,
            cleanup_every: Duration::from_secs(1),
        }
    }
}

/// Why the server could not start or stopped with an error.
#[derive(Clone, Debug)]
pub enum ServerError {
    /// The service name is not valid.
    BadName(NameError),
    /// Another server already serves this service.
    AlreadyServed {
        /// The service name.
        service: String,
    },
    /// The kernel helper threads could not be started (the operating system's refusal).
    Threads(std::sync::Arc<std::io::Error>),
    /// iceoryx2 failed.
    Ipc(IpcError),
}

impl std::fmt::Display for ServerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ServerError::BadName(e) => write!(f, "invalid service name: {e}"),
            ServerError::AlreadyServed { service } => {
                write!(f, "service `{service}` already has a live server; refusing to start a second one")
            }
            ServerError::Threads(e) => write!(f, "kernel helper threads: {e}"),
            ServerError::Ipc(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for ServerError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ServerError::BadName(e) => Some(e),
            ServerError::Ipc(e) => Some(e),
            ServerError::Threads(e) => Some(&**e),
            ServerError::AlreadyServed { .. } => None,
        }
    }
}

impl From<IpcError> for ServerError {
    fn from(e: IpcError) -> Self {
        ServerError::Ipc(e)
    }
}

pub(crate) fn ipc<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl FnOnce(E) -> ServerError {
    move |e| ServerError::Ipc(IpcError::new(what, e))
}
