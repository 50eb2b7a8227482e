//! The client library: connect to a `tlpm-server` and call it.
//!
//! ```no_run
//! use tlpm_client::service::Client;
//! let mut c = Client::connect("tlpm").unwrap();
//! // One pose, SoA: x, y, z, qw, qx, qy, qz.
//! let out = c.call(tlpm_client::protocol::Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
//! assert_eq!(out.len(), 7); // l1..3, phi1..3, status
//! ```

use crate::protocol::{
    ErrorCode, MAGIC, MAX_BATCH, Op, PROTOCOL_VERSION, RequestHeader, ResponseHeader, geometry_from_info,
    request_event_name, service_name, wake_listener_name, wake_service_name,
};
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};
use tlpm_core::Geometry;

type Service = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    [f64],
    RequestHeader,
    [f64],
    ResponseHeader,
>;
type ClientPort = iceoryx2::port::client::Client<ipc::Service, [f64], RequestHeader, [f64], ResponseHeader>;
type Pending = iceoryx2::pending_response::PendingResponse<ipc::Service, [f64], RequestHeader, [f64], ResponseHeader>;
type Response = iceoryx2::response::Response<ipc::Service, [f64], ResponseHeader>;
type Listener = iceoryx2::port::listener::Listener<ipc::Service>;
type Notifier = iceoryx2::port::notifier::Notifier<ipc::Service>;

/// Why a connection failed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ConnectError {
    /// The service name is not valid.
    BadName(String),
    /// No server serves this service.
    NoServer(String),
    /// The server speaks another protocol version or answered garbage.
    Protocol(String),
    /// iceoryx2 failed.
    Ipc(String),
}

/// Why a call failed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CallError {
    /// The server disappeared before answering.
    ServerGone,
    /// No answer within the client's timeout.
    Timeout,
    /// More than [`MAX_BATCH`] rows.
    TooLarge(usize),
    /// The input length is not `count × op.input_cols()`.
    BadInput(String),
    /// The server refused the request.
    Refused(ErrorCode),
    /// The response does not match the request.
    Protocol(String),
    /// iceoryx2 failed.
    Ipc(String),
}

impl std::fmt::Display for ConnectError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ConnectError::BadName(m) => write!(f, "invalid service name: {m}"),
            ConnectError::NoServer(s) => write!(f, "no tlpm-server answers on service `{s}`"),
            ConnectError::Protocol(m) => write!(f, "protocol mismatch: {m}"),
            ConnectError::Ipc(m) => write!(f, "iceoryx2: {m}"),
        }
    }
}

impl std::fmt::Display for CallError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CallError::ServerGone => write!(f, "the tlpm-server went away before answering"),
            CallError::Timeout => write!(f, "the tlpm-server did not answer in time"),
            CallError::TooLarge(n) => write!(f, "batch of {n} rows is larger than the limit of {MAX_BATCH}"),
            CallError::BadInput(m) => write!(f, "bad input: {m}"),
            CallError::Refused(e) => write!(f, "the server refused the request: {e:?}"),
            CallError::Protocol(m) => write!(f, "protocol error: {m}"),
            CallError::Ipc(m) => write!(f, "iceoryx2: {m}"),
        }
    }
}

impl std::error::Error for ConnectError {}
impl std::error::Error for CallError {}

/// A connection to one tlpm service.
pub struct Client {
    service: Service,
    port: ClientPort,
    _node: Node<ipc::Service>,
    name: String,
    geometry: Geometry,
    fingerprint: u64,
    sequence: u64,
    /// This client's listener on `tlpm/<name>/wake`, which the server notifies after answering.
    listener: Listener,
    /// Tells the server's listener on `tlpm/<name>/requests` that a request is waiting.
    notifier: Notifier,
    wake_id: u64,
    /// Longest wait for an answer.
    pub timeout: Duration,
    /// How long to poll for an answer before blocking on the wake-up listener, on top of the
    /// expected service time of the request (see [`Client::spin_budget`]).
    pub spin: Duration,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client").field("service", &self.name).field("fingerprint", &self.fingerprint).finish()
    }
}

/// Quiet iceoryx2's own logging unless the user asked for it.
fn quiet_ipc_log() {
    if std::env::var_os("IOX2_LOG_LEVEL").is_none() {
        iceoryx2::prelude::set_log_level(LogLevel::Error);
    }
}

impl Client {
    /// Connects to the service `name` and asks the server for its geometry.
    pub fn connect(name: &str) -> Result<Client, ConnectError> {
        crate::protocol::check_service_name(name).map_err(ConnectError::BadName)?;
        quiet_ipc_log();
        let node_name = crate::protocol::client_node_name(name);
        let node_name: NodeName =
            node_name.as_str().try_into().map_err(|e| ConnectError::BadName(format!("{name}: {e:?}")))?;
        let node = NodeBuilder::new().name(&node_name).create::<ipc::Service>().map_err(|e| {
            ConnectError::Ipc(format!(
                "cannot create an iceoryx2 node ({e:?}); iceoryx2 keeps its files in /tmp/iceoryx2 and \
                 /dev/shm, owner-only: a service of another user cannot be reached"
            ))
        })?;
        let full = service_name(name);
        let sname: ServiceName =
            full.as_str().try_into().map_err(|e| ConnectError::BadName(format!("{name}: {e:?}")))?;
        let service = node
            .service_builder(&sname)
            .request_response::<[f64], [f64]>()
            .request_user_header::<RequestHeader>()
            .response_user_header::<ResponseHeader>()
            .open()
            .map_err(|_| ConnectError::NoServer(name.to_string()))?;
        if service.dynamic_config().number_of_servers() == 0 {
            return Err(ConnectError::NoServer(name.to_string()));
        }
        // A full server queue makes `send` wait for space: a request is never dropped.
        let port = service
            .client_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .initial_max_slice_len(4096 * 13)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| ConnectError::Ipc(format!("{e:?}")))?;
        let (listener, notifier, wake_id) = open_events(&node, name)?;
        let mut c = Client {
            service,
            port,
            _node: node,
            name: name.to_string(),
            geometry: Geometry::default(),
            fingerprint: 0,
            sequence: 0,
            listener,
            notifier,
            wake_id,
            timeout: Duration::from_secs(10),
            spin: Duration::from_micros(50),
        };
        let info = c.call(Op::Info, 0, &[]).map_err(|e| match e {
            CallError::ServerGone | CallError::Timeout => ConnectError::NoServer(name.to_string()),
            other => ConnectError::Protocol(other.to_string()),
        })?;
        let (g, fp) = geometry_from_info(&info).ok_or_else(|| ConnectError::Protocol("bad INFO payload".into()))?;
        c.geometry = g;
        c.fingerprint = fp;
        Ok(c)
    }

    /// The service name this client is connected to.
    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// The server's geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The server's geometry fingerprint.
    pub fn fingerprint(&self) -> u64 {
        self.fingerprint
    }

    /// Sends one request (`count` rows of `op.input_cols()` SoA columns) and waits for its
    /// response payload (layout: see [`Op`]).
    pub fn call(&mut self, op: Op, count: usize, input: &[f64]) -> Result<Vec<f64>, CallError> {
        let header = RequestHeader {
            magic: MAGIC,
            version: PROTOCOL_VERSION,
            op: op as u32,
            count: count as u32,
            sequence: 0,
            fingerprint: self.fingerprint,
            wake_id: self.wake_id,
        };
        if count > MAX_BATCH {
            return Err(CallError::TooLarge(count));
        }
        if input.len() != count * op.input_cols() {
            return Err(CallError::BadInput(format!(
                "{} values for {count} rows of {} columns",
                input.len(),
                op.input_cols()
            )));
        }
        let (h, payload) = self.call_raw(header, input)?;
        let err = ErrorCode::from_u32(h.error);
        if err != ErrorCode::Ok {
            return Err(CallError::Refused(err));
        }
        if payload.len() != op.output_len(count) {
            return Err(CallError::Protocol(format!("{} values, expected {}", payload.len(), op.output_len(count))));
        }
        Ok(payload)
    }

    /// The zero-copy path: loans the request in shared memory, lets `fill` write the
    /// `count × op.input_cols()` SoA input in place, sends it, and hands the response payload to
    /// `read` in place (no copy of either payload on the client).
    pub fn call_in_place<R>(
        &mut self,
        op: Op,
        count: usize,
        fill: impl FnOnce(&mut [f64]),
        read: impl FnOnce(&[f64]) -> R,
    ) -> Result<R, CallError> {
        if count > MAX_BATCH {
            return Err(CallError::TooLarge(count));
        }
        self.sequence += 1;
        let header = RequestHeader {
            magic: MAGIC,
            version: PROTOCOL_VERSION,
            op: op as u32,
            count: count as u32,
            sequence: self.sequence,
            fingerprint: self.fingerprint,
            wake_id: self.wake_id,
        };
        let mut req =
            self.port.loan_slice(count * op.input_cols()).map_err(|e| CallError::Ipc(format!("loan: {e:?}")))?;
        fill(req.payload_mut());
        *req.user_header_mut() = header;
        let pending = req.send().map_err(|e| CallError::Ipc(format!("send: {e:?}")))?;
        let _ = self.notifier.notify();
        let resp = self.wait(&pending, header.sequence, self.spin_budget(op, count))?;
        let h = *resp.user_header();
        let err = ErrorCode::from_u32(h.error);
        if err != ErrorCode::Ok {
            return Err(CallError::Refused(err));
        }
        if resp.payload().len() != op.output_len(count) {
            return Err(CallError::Protocol(format!(
                "{} values, expected {}",
                resp.payload().len(),
                op.output_len(count)
            )));
        }
        Ok(read(resp.payload()))
    }

    /// Sends a request with any header and payload (for tests of the server's checks) and
    /// returns the response header and payload. Fills in a fresh sequence id.
    pub fn call_raw(
        &mut self,
        mut header: RequestHeader,
        input: &[f64],
    ) -> Result<(ResponseHeader, Vec<f64>), CallError> {
        self.sequence += 1;
        header.sequence = self.sequence;
        let req = self.port.loan_slice_uninit(input.len()).map_err(|e| CallError::Ipc(format!("loan: {e:?}")))?;
        let mut req = req.write_from_slice(input);
        *req.user_header_mut() = header;
        let pending = req.send().map_err(|e| CallError::Ipc(format!("send: {e:?}")))?;
        let _ = self.notifier.notify();
        let budget = match Op::from_u32(header.op) {
            Some(op) => self.spin_budget(op, (header.count as usize).min(MAX_BATCH)),
            None => self.spin,
        };
        let resp = self.wait(&pending, header.sequence, budget)?;
        Ok((*resp.user_header(), resp.payload().to_vec()))
    }

    /// The wake id this client puts in its request headers (its listener is named
    /// [`wake_listener_name`]`(wake_id)`).
    pub fn wake_id(&self) -> u64 {
        self.wake_id
    }

    /// How long a call polls for its answer before it blocks: [`Client::spin`] plus the
    /// expected service time of `count` rows of `op` (a blocked wake-up costs tens of µs, so
    /// waiting for a batch that is about to be answered is cheaper spinning), at most 5 ms.
    pub fn spin_budget(&self, op: Op, count: usize) -> Duration {
        let ns_per_row = match op {
            Op::Ik => 30,
            Op::FkTrack => 100,
            Op::Check => 120,
            Op::Jacobian => 150,
            Op::FkAll => 10_000,
            Op::Info => 0,
        };
        (self.spin + Duration::from_nanos(ns_per_row * count as u64)).min(Duration::from_millis(5))
    }

    /// Waits for the response to `pending`: polls for `budget` (spinning for the first few µs,
    /// then yielding the core), then blocks on the wake-up listener, which the server notifies
    /// once it has sent the answer. Checks every 100 ms whether the server is gone; gives up
    /// after [`Client::timeout`].
    fn wait(&self, pending: &Pending, sequence: u64, budget: Duration) -> Result<Response, CallError> {
        let start = Instant::now();
        let mut last_check = start;
        let mut spins = 0u32;
        loop {
            match pending.receive() {
                Ok(Some(resp)) => {
                    let h = *resp.user_header();
                    if h.magic != MAGIC || h.sequence != sequence {
                        return Err(CallError::Protocol(format!("response for sequence {} to {sequence}", h.sequence)));
                    }
                    return Ok(resp);
                }
                Ok(None) => {}
                Err(e) => return Err(CallError::Ipc(format!("receive: {e:?}"))),
            }
            spins += 1;
            if spins < 1000 {
                std::hint::spin_loop();
                continue;
            }
            let waited = start.elapsed();
            if waited < budget {
                std::thread::yield_now();
            } else {
                // Consume stale notifications, look once more (an answer sent before its
                // notification was consumed), then block until the server's notification.
                let _ = self.listener.try_wait(|_| {});
                if pending.has_response() {
                    continue;
                }
                let left = self.timeout.saturating_sub(waited);
                let until_check = Duration::from_millis(100).saturating_sub(last_check.elapsed());
                let block = left.min(until_check).max(Duration::from_micros(100));
                let _ = self.listener.timed_wait(|_| {}, block);
            }
            if last_check.elapsed() >= Duration::from_millis(100) {
                last_check = Instant::now();
                // Not `pending.is_connected()`: under load a request still queued can read as
                // unconnected; the server's presence in the service is the reliable test.
                if self.server_dead() {
                    return Err(CallError::ServerGone);
                }
            }
            if start.elapsed() > self.timeout {
                return Err(CallError::Timeout);
            }
        }
    }

    /// Whether the service has lost its server (dead nodes are cleaned up first).
    fn server_dead(&self) -> bool {
        cleanup_dead_nodes();
        self.service.dynamic_config().number_of_servers() == 0
    }
}

/// Opens the two event services of `name`: a listener for this client's wake-ups (named after
/// a fresh random wake id) and a notifier to the server's request listener.
fn open_events(node: &Node<ipc::Service>, name: &str) -> Result<(Listener, Notifier, u64), ConnectError> {
    let ipc_err = |what: &'static str| move |e: &dyn std::fmt::Debug| ConnectError::Ipc(format!("{what}: {e:?}"));
    let open = |service: String| {
        let sname: ServiceName =
            service.as_str().try_into().map_err(|e| ConnectError::BadName(format!("{service}: {e:?}")))?;
        node.service_builder(&sname).event().open().map_err(|_| ConnectError::NoServer(name.to_string()))
    };
    let wake = open(wake_service_name(name))?;
    let requests = open(request_event_name(name))?;
    let wake_id = fresh_wake_id();
    let port_name = PortName::new(&wake_listener_name(wake_id)).map_err(|e| ipc_err("listener name")(&e))?;
    let listener = wake.listener_builder().name(&port_name).create().map_err(|e| ipc_err("wake-up listener")(&e))?;
    let notifier = requests.notifier_builder().create().map_err(|e| ipc_err("request notifier")(&e))?;
    Ok((listener, notifier, wake_id))
}

/// A nonzero wake id that no other live client is likely to hold (64 bits from the process
/// id, the clock and a per-process counter through SplitMix64).
fn fresh_wake_id() -> u64 {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    let mut z = nanos
        ^ ((std::process::id() as u64) << 32)
        ^ COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    (z ^ (z >> 31)).max(1)
}

/// Removes the resources of dead iceoryx2 nodes (killed servers and clients); returns how many
/// were removed. The server calls it at start and every second, clients when they wait.
pub fn cleanup_dead_nodes() -> usize {
    let mut removed = 0;
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            removed += 1;
        }
        CallbackProgression::Continue
    });
    removed
}
