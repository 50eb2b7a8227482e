//! The gateway: a Zenoh queryable on `tlpm/<name>/call` in front of the local service
//! `<name>`. Each query carries one request's bytes (`tlpm_wire::bytes`); the gateway's
//! workers, each an ordinary [`Client`] of the local server, relay it and reply with the
//! response's bytes. The server is not touched and does not know.
//!
//! Flow and bounds: Zenoh's receiving thread takes a query, refuses it at once if it is larger
//! than any well-formed request ([`ErrorCode::TooLarge`]), answers it itself if nothing is
//! queued and its expected service time is at most [`INLINE_BUDGET`], refuses it if the queue
//! is full — in count or in bytes — ([`ErrorCode::Busy`]), and queues it otherwise. `workers` threads take
//! queries from the queue, so that several are in flight. A worker without a server replies
//! [`ErrorCode::NoServer`] and tries to connect again on its next query.

use crate::config::{
    ConfigError, Role, call_key, check_exposure, listen_endpoints, session_config, unix_socket_path, zenoh_message,
};
use iceoryx2::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};
use tlpm_client::{CallError, Client, ConnectError};
use tlpm_wire::bytes::{encode_response, f64_at, max_request_bytes, refusal, split_request};
use tlpm_wire::names::check_service_name;
use tlpm_wire::{ErrorCode, RequestHeader};
use zenoh::Wait;
use zenoh::query::Query;

/// What a gateway serves, and how.
#[derive(Clone, Debug)]
pub struct GatewayParams {
    /// The local service (and the key `tlpm/<service>/call`).
    pub service: String,
    /// Zenoh endpoints to listen on (empty: the configuration file's, else
    /// [`DEFAULT_ENDPOINT`](crate::config::DEFAULT_ENDPOINT)).
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (a router, say).
    pub connect: Vec<String>,
    /// A Zenoh configuration file (JSON5): authentication, TLS, transport settings.
    pub config: Option<PathBuf>,
    /// Listen beyond the loopback interface without authentication.
    pub insecure: bool,
    /// Threads that relay queries (each holds one client slot of the server).
    pub workers: usize,
    /// Most queries waiting for a worker; more are answered [`ErrorCode::Busy`].
    pub queue: usize,
    /// Most bytes of queries waiting for a worker; more are answered [`ErrorCode::Busy`].
    pub queue_bytes: usize,
    /// The permission bits of each `unixsock-stream/PATH` socket file it listens on (the
    /// socket is created owner-only, then set to these): `0o600` lets only the gateway's user
    /// connect, `0o660` its group too (callers in other containers sharing the group).
    pub socket_mode: u32,
}

impl Default for GatewayParams {
    fn default() -> Self {
        GatewayParams {
            service: "tlpm".into(),
            listen: Vec::new(),
            connect: Vec::new(),
            config: None,
            insecure: false,
            workers: 2,
            queue: 64,
            queue_bytes: 128 << 20,
            socket_mode: 0o600,
        }
    }
}

/// Why a gateway could not serve.
#[derive(Debug)]
pub enum GatewayError {
    /// The service name is not valid.
    BadName(tlpm_wire::NameError),
    /// A bad endpoint or configuration, or an exposure refused ([`check_exposure`]).
    Config(ConfigError),
    /// Zenoh could not open the session (an endpoint in use, say) or declare the queryable.
    Zenoh {
        /// What the gateway was doing (`open session`, `declare queryable KEY`).
        what: String,
        /// Zenoh's error.
        source: zenoh::Error,
    },
    /// A worker thread could not be started (the operating system's refusal).
    Spawn(std::io::Error),
    /// The permissions of a Unix socket it listens on could not be set.
    Socket {
        /// The socket file.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
    },
    /// iceoryx2 failed (the node that receives SIGINT/SIGTERM).
    Ipc(tlpm_wire::IpcError),
}

impl std::fmt::Display for GatewayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GatewayError::BadName(e) => write!(f, "invalid service name: {e}"),
            GatewayError::Config(e) => e.fmt(f),
            GatewayError::Zenoh { what, source } => write!(f, "zenoh: {what}: {}", zenoh_message(&**source)),
            GatewayError::Spawn(e) => write!(f, "cannot start a gateway worker: {e}"),
            GatewayError::Ipc(e) => e.fmt(f),
            GatewayError::Socket { path, .. } => write!(f, "cannot set the permissions of {}", path.display()),
        }
    }
}

impl std::error::Error for GatewayError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            GatewayError::BadName(e) => Some(e),
            GatewayError::Config(e) => Some(e),
            GatewayError::Ipc(e) => Some(e),
            GatewayError::Socket { source, .. } => Some(source),
            GatewayError::Zenoh { source, .. } => Some(&**source),
            GatewayError::Spawn(e) => Some(e),
        }
    }
}

/// What a running gateway reports once it serves.
#[derive(Clone, Debug)]
pub struct Ready {
    /// The key expression of its queryable.
    pub key: String,
    /// The endpoints it listens on.
    pub listening: Vec<String>,
}

/// Counters of a gateway's work.
#[derive(Debug, Default)]
struct Counters {
    relayed: AtomicU64,
    busy: AtomicU64,
    malformed: AtomicU64,
    no_server: AtomicU64,
}

/// What Zenoh's receiving thread and the workers share: the bytes queued and the counters.
struct Shared {
    bytes: AtomicUsize,
    max_bytes: usize,
    counters: Counters,
    /// Set once termination is requested: workers stop when the queue is empty.
    stop: AtomicBool,
}

/// Serves `params.service` through Zenoh until SIGINT/SIGTERM. Calls `on_ready` once the
/// queryable is declared (whether or not a server is up yet).
pub fn run(params: &GatewayParams, on_ready: impl FnOnce(&Ready)) -> Result<(), GatewayError> {
    check_service_name(&params.service).map_err(GatewayError::BadName)?;
    let cfg = session_config(Role::Gateway, &params.listen, &params.connect, params.config.as_deref())
        .map_err(GatewayError::Config)?;
    check_exposure(&cfg, params.insecure).map_err(GatewayError::Config)?;
    if params.insecure {
        for e in listen_endpoints(&cfg).iter().filter(|e| !crate::config::is_loopback(e)) {
            tracing::warn!(endpoint = %e, "--insecure: listening beyond loopback without authentication");
        }
    }
    // The node only receives SIGINT/SIGTERM (iceoryx2 installs the handler on the first check).
    tlpm_wire::nodes::quiet_ipc_log(LogLevel::Error);
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| GatewayError::Ipc(tlpm_wire::IpcError::new("create node", e)))?;
    if node.wait(Duration::ZERO).is_err() {
        return Ok(());
    }
    let listening = listen_endpoints(&cfg);
    let sockets: Vec<PathBuf> = listening.iter().filter_map(|e| unix_socket_path(e)).map(PathBuf::from).collect();
    // A Unix socket takes the process umask when Zenoh binds it: owner-only from the start,
    // then the mode asked for.
    let umask = (!sockets.is_empty()).then(|| nix::sys::stat::umask(nix::sys::stat::Mode::from_bits_truncate(0o077)));
    let session = zenoh::open(cfg).wait();
    if let Some(m) = umask {
        nix::sys::stat::umask(m);
    }
    let session = session.map_err(|source| GatewayError::Zenoh { what: "open session".into(), source })?;
    for path in &sockets {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(params.socket_mode & 0o777))
            .map_err(|source| GatewayError::Socket { path: path.clone(), source })?;
    }
    let key = call_key(&params.service);
    let (tx, rx) = sync_channel::<Query>(params.queue.max(1));
    let shared = Arc::new(Shared {
        bytes: AtomicUsize::new(0),
        max_bytes: params.queue_bytes,
        counters: Counters::default(),
        stop: AtomicBool::new(false),
    });
    let rx = Arc::new(std::sync::Mutex::new(rx));
    let workers: Vec<_> = (0..params.workers.max(1))
        .map(|k| {
            let (rx, shared, service) = (rx.clone(), shared.clone(), params.service.clone());
            std::thread::Builder::new().name(format!("tlpm-gw-{k}")).spawn(move || work(&service, &rx, &shared))
        })
        .collect::<Result<_, _>>()
        .map_err(GatewayError::Spawn)?;
    let (sh, svc) = (shared.clone(), params.service.clone());
    let queryable = session
        .declare_queryable(&key)
        .callback(move |query| admit(query, &tx, &sh, &svc))
        .wait()
        .map_err(|source| GatewayError::Zenoh { what: format!("declare queryable {key}"), source })?;
    on_ready(&Ready { key: key.clone(), listening });
    let mut last = Instant::now();
    while node.wait(Duration::from_millis(100)).is_ok() {
        if last.elapsed() >= Duration::from_secs(10) {
            last = Instant::now();
            let c = &shared.counters;
            tracing::info!(
                relayed = c.relayed.load(Ordering::Relaxed),
                busy = c.busy.load(Ordering::Relaxed),
                malformed = c.malformed.load(Ordering::Relaxed),
                no_server = c.no_server.load(Ordering::Relaxed),
                "stats"
            );
        }
    }
    tracing::info!("termination requested: stopping");
    // No new queries; the workers answer what is queued, then stop.
    drop(queryable);
    shared.stop.store(true, Ordering::Relaxed);
    for w in workers {
        let _ = w.join();
    }
    let _ = session.close().wait();
    // Zenoh leaves the socket files and their locks behind; nobody listens on them now.
    for path in &sockets {
        let _ = std::fs::remove_file(path);
        let _ = std::fs::remove_file(format!("{}.lock", path.display()));
    }
    Ok(())
}

/// Requests whose expected service time is at most this are answered on Zenoh's receiving
/// thread itself when nothing is queued: a hand-over to a worker costs a thread wake-up (tens
/// of µs on a loaded machine), more than such a request takes.
pub const INLINE_BUDGET: Duration = Duration::from_micros(100);

/// How long an inline call waits for the server before it gives up (short: Zenoh's receiving
/// thread serves the link meanwhile).
const INLINE_TIMEOUT: Duration = Duration::from_secs(1);

thread_local! {
    /// The client of the local service that a Zenoh receiving thread answers inline with.
    static INLINE: std::cell::RefCell<Option<Client>> = const { std::cell::RefCell::new(None) };
}

/// Whether `bytes` is a request small enough to answer inline ([`INLINE_BUDGET`]).
fn small(bytes: &[u8]) -> bool {
    let Some(h) = RequestHeader::from_le_bytes(bytes) else { return true };
    tlpm_wire::Op::from_u32(h.op).is_none_or(|op| op.service_time(h.count as usize) <= INLINE_BUDGET)
}

/// Zenoh's receiving thread: refuses what is too large or finds the queue full, answers small
/// requests itself while nothing is queued, queues the rest.
fn admit(query: Query, tx: &SyncSender<Query>, shared: &Shared, service: &str) {
    let len = query.payload().map_or(0, |p| p.len());
    let counters = &shared.counters;
    if len > max_request_bytes() {
        counters.malformed.fetch_add(1, Ordering::Relaxed);
        return refuse(query, ErrorCode::TooLarge);
    }
    if shared.bytes.load(Ordering::Relaxed) == 0 {
        let bytes = query.payload().map(|p| p.to_bytes()).unwrap_or_default();
        if small(&bytes) {
            let answer = INLINE.with(|c| relay(service, &mut c.borrow_mut(), &bytes, counters, INLINE_TIMEOUT));
            drop(bytes);
            return reply(&query, answer);
        }
    }
    if shared.bytes.load(Ordering::Relaxed) + len > shared.max_bytes {
        counters.busy.fetch_add(1, Ordering::Relaxed);
        return refuse(query, ErrorCode::Busy);
    }
    shared.bytes.fetch_add(len, Ordering::Relaxed);
    match tx.try_send(query) {
        Ok(()) => {}
        Err(TrySendError::Full(query) | TrySendError::Disconnected(query)) => {
            shared.bytes.fetch_sub(len, Ordering::Relaxed);
            counters.busy.fetch_add(1, Ordering::Relaxed);
            refuse(query, ErrorCode::Busy);
        }
    }
}

/// Replies to `query` with a refusal (its header echoed as far as it can be read).
fn refuse(query: Query, code: ErrorCode) {
    let header = query.payload().and_then(|p| RequestHeader::from_le_bytes(&p.to_bytes()));
    reply(&query, encode_response(&refusal(header.as_ref(), code), &[]));
}

fn reply(query: &Query, bytes: Vec<u8>) {
    if let Err(e) = query.reply(query.key_expr().clone(), bytes).wait() {
        tracing::debug!(error = %e, "reply not sent (the caller is gone?)");
    }
}

/// How long a worker's call waits for the server (a batch of 65 536 all-solution FK rows
/// takes about 0.3 s on two cores).
const WORKER_TIMEOUT: Duration = Duration::from_secs(10);

/// A worker: relays queued queries through its own client of the local service.
fn work(service: &str, rx: &std::sync::Mutex<Receiver<Query>>, shared: &Shared) {
    let mut client: Option<Client> = None;
    loop {
        let next = match rx.lock() {
            Ok(r) => r.recv_timeout(Duration::from_millis(100)),
            Err(_) => return,
        };
        let query = match next {
            Ok(q) => q,
            Err(RecvTimeoutError::Timeout) if !shared.stop.load(Ordering::Relaxed) => continue,
            Err(_) => return,
        };
        // Borrowed from the query when Zenoh received it in one piece (no copy).
        let bytes = query.payload().map(|p| p.to_bytes()).unwrap_or_default();
        shared.bytes.fetch_sub(bytes.len(), Ordering::Relaxed);
        let answer = relay(service, &mut client, &bytes, &shared.counters, WORKER_TIMEOUT);
        drop(bytes);
        reply(&query, answer);
    }
}

/// The response bytes to one query's `bytes`.
fn relay(service: &str, client: &mut Option<Client>, bytes: &[u8], counters: &Counters, timeout: Duration) -> Vec<u8> {
    let (header, payload) = match split_request(bytes) {
        Ok(r) => r,
        Err(code) => {
            counters.malformed.fetch_add(1, Ordering::Relaxed);
            return encode_response(&refusal(RequestHeader::from_le_bytes(bytes).as_ref(), code), &[]);
        }
    };
    if client.is_none() {
        match Client::connect(service) {
            Ok(mut c) => {
                tracing::info!(service, fingerprint = format!("{:016x}", c.fingerprint()), "connected to the server");
                c.timeout = timeout;
                *client = Some(c);
            }
            Err(ConnectError::NoServer { .. }) => {}
            Err(e) => tracing::warn!(error = tlpm_client::report(&e), "cannot connect to the server"),
        }
    }
    let Some(c) = client.as_mut() else {
        counters.no_server.fetch_add(1, Ordering::Relaxed);
        return encode_response(&refusal(Some(&header), ErrorCode::NoServer), &[]);
    };
    match c.relay_with(header, payload.len() / 8, |i| f64_at(payload, i), encode_response) {
        Ok(b) => {
            counters.relayed.fetch_add(1, Ordering::Relaxed);
            b
        }
        Err(e) => {
            tracing::warn!(
                error = tlpm_client::report(&e),
                "the server did not answer: reconnecting on the next query"
            );
            *client = None;
            counters.no_server.fetch_add(1, Ordering::Relaxed);
            let code = if matches!(e, CallError::Protocol(_)) { ErrorCode::Internal } else { ErrorCode::NoServer };
            encode_response(&refusal(Some(&header), code), &[])
        }
    }
}
