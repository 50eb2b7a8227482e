//! [`Client`]: one connection to a tlpm service.

use crate::error::{CallError, ConnectError, ProtocolError};
use crate::transport::{Transport, run_pipelined};
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use std::time::{Duration, Instant};
use tlpm_core::Geometry;
use tlpm_core::conn::Connection;
use tlpm_core::ops::{Kernel, Options};
use tlpm_wire::names::{
    check_service_name, client_node_name, request_event_name, service_name, wake_listener_name, wake_service_name,
};
use tlpm_wire::nodes::{cleanup_dead_nodes, process_alive, quiet_ipc_log, remove_unfinished_segments, server_pid};
use tlpm_wire::{ErrorCode, IpcError, MAGIC, MAX_BATCH, Op, PROTOCOL_VERSION, RequestHeader, ResponseHeader};

/// The tlpm service.
type Service = tlpm_wire::ServiceFactory;
type ClientPort = iceoryx2::port::client::Client<ipc::Service, [f64], RequestHeader, [f64], ResponseHeader>;
type Pending = iceoryx2::pending_response::PendingResponse<ipc::Service, [f64], RequestHeader, [f64], ResponseHeader>;
type Response = iceoryx2::response::Response<ipc::Service, [f64], ResponseHeader>;
type Listener = iceoryx2::port::listener::Listener<ipc::Service>;
type Notifier = iceoryx2::port::notifier::Notifier<ipc::Service>;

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
    /// The server's process, found at connect: while it runs, a waiting call need not scan
    /// every iceoryx2 node to learn whether the server is gone.
    server_pid: Option<u32>,
    /// The requests the server still held when it last answered this client
    /// ([`ResponseHeader::queued`]): while it is busy with others, this client blocks on its
    /// wake-up listener instead of spinning against the server for a core.
    queued_ahead: u32,
    /// Longest wait for an answer.
    pub timeout: Duration,
    /// How long to poll for an answer before blocking on the wake-up listener, on top of the
    /// expected service time of the request (see [`Client::spin_budget`]).
    pub spin: Duration,
}

impl Drop for Client {
    /// Dropping the ports opens the storages of their connections: any that a killed process
    /// left empty go first (see [`remove_unfinished_segments`]).
    fn drop(&mut self) {
        remove_unfinished_segments();
    }
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client").field("service", &self.name).field("fingerprint", &self.fingerprint).finish()
    }
}

impl Client {
    /// Connects to the service `name` and asks the server for its geometry.
    ///
    /// The errors tell apart a bad name, no server, a service this user may not open, one made
    /// by an incompatible iceoryx2 version or protocol build, one in a corrupted state, and a
    /// server of another protocol version.
    pub fn connect(name: &str) -> Result<Client, ConnectError> {
        check_service_name(name).map_err(ConnectError::BadName)?;
        quiet_ipc_log(LogLevel::Error);
        // (Opening a storage that a killed process left empty would wait forever.)
        remove_unfinished_segments();
        let node_name = NodeName::new(&client_node_name(name)).map_err(IpcError::of("node name"))?;
        let node = NodeBuilder::new().name(&node_name).create::<ipc::Service>().map_err(|e| match e {
            NodeCreationFailure::InsufficientPermissions => {
                ConnectError::PermissionDenied { service: name.to_string(), source: IpcError::new("create node", e) }
            }
            e => ConnectError::Node(IpcError::new("create node", e)),
        })?;
        let no_server = || ConnectError::NoServer { service: name.to_string() };
        let sname = ServiceName::new(&service_name(name)).map_err(IpcError::of("service name"))?;
        let service = node
            .service_builder(&sname)
            .request_response::<[f64], [f64]>()
            .request_user_header::<RequestHeader>()
            .response_user_header::<ResponseHeader>()
            .open()
            .map_err(|e| open_error(name, OpenFailure::of_request_response(&e), IpcError::new("open service", e)))?;
        if service.dynamic_config().number_of_servers() == 0 {
            return Err(no_server());
        }
        // A full server queue makes `send` wait for space: a request is never dropped.
        let port = service
            .client_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .initial_max_slice_len(4096 * 13)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| ConnectError::Ipc(IpcError::new("create client port", e)))?;
        let open_event = |service: String| -> Result<_, ConnectError> {
            let sname = ServiceName::new(&service).map_err(IpcError::of("service name"))?;
            node.service_builder(&sname)
                .event()
                .open()
                .map_err(|e| open_error(name, OpenFailure::of_event(&e), IpcError::new("open event service", e)))
        };
        let wake = open_event(wake_service_name(name))?;
        let requests = open_event(request_event_name(name))?;
        let wake_id = fresh_wake_id();
        let port_name = PortName::new(&wake_listener_name(wake_id)).map_err(IpcError::of("listener name"))?;
        let listener =
            wake.listener_builder().name(&port_name).create().map_err(IpcError::of("create wake-up listener"))?;
        let notifier = requests.notifier_builder().create().map_err(IpcError::of("create request notifier"))?;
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
            server_pid: server_pid(name),
            queued_ahead: 0,
            timeout: Duration::from_secs(10),
            spin: Duration::from_micros(50),
        };
        let info = c.call(Op::Info, 0, &[]).map_err(|e| match e {
            CallError::ServerGone | CallError::Timeout => no_server(),
            CallError::Refused(ErrorCode::BadVersion | ErrorCode::BadMagic) => {
                ConnectError::ProtocolVersion { service: name.to_string(), ours: PROTOCOL_VERSION }
            }
            other => ConnectError::Info(other),
        })?;
        let (g, fp) = tlpm_wire::geometry_from_info(&info)
            .ok_or_else(|| ConnectError::BadInfo { service: name.to_string(), values: info.len() })?;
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

    /// The wake id this client puts in its request headers (its listener is named
    /// [`wake_listener_name`]`(wake_id)`).
    pub fn wake_id(&self) -> u64 {
        self.wake_id
    }

    fn header(&mut self, op: Op, opts: &Options, count: usize) -> RequestHeader {
        self.sequence += 1;
        RequestHeader {
            magic: MAGIC,
            version: PROTOCOL_VERSION,
            op: op as u32,
            count: count as u32,
            sequence: self.sequence,
            fingerprint: self.fingerprint,
            wake_id: self.wake_id,
            cpu: current_cpu(),
            options: opts.to_bits(),
        }
    }

    /// The zero-copy path: loans the request in shared memory, lets `fill` write the
    /// `count × op.input_cols()` SoA input in place, sends it, and hands the response payload to
    /// `read` in place (no copy of either payload on the client).
    ///
    /// The slice handed to `fill` is not cleared: it holds what an earlier request of this
    /// client left in that shared memory (zeros the first time), so `fill` must write every
    /// value. (Clearing it cost a second pass over the payload: 229 KB for 4096 poses.)
    pub fn call_in_place<R>(
        &mut self,
        op: Op,
        count: usize,
        fill: impl FnOnce(&mut [f64]),
        read: impl FnOnce(&[f64]) -> R,
    ) -> Result<R, CallError> {
        let ticket = self.submit_in_place(op, count, fill)?;
        self.collect(ticket, read)
    }

    /// The first half of [`Client::call_in_place`]: loans the request, lets `fill` write every
    /// value of its `count × op.input_cols()` SoA input in place (the slice is not cleared),
    /// sends it and returns at once. [`Client::collect`] waits for the answer.
    ///
    /// A caller that streams batches keeps two in flight: it fills and submits the next while
    /// the server computes the last, so that writing the input (for 4096 poses, 12 µs of
    /// copying across the cores) overlaps the kernel instead of adding to it. The server
    /// answers one client's requests in the order they were sent; at most
    /// `tlpm-server --max-in-flight` (4 by default) may be open at once, and a further submit
    /// fails with a loan error.
    pub fn submit_in_place(
        &mut self,
        op: Op,
        count: usize,
        fill: impl FnOnce(&mut [f64]),
    ) -> Result<Ticket, CallError> {
        self.submit_in_place_with(op, &Options::NONE, count, fill)
    }

    /// [`Client::submit_in_place`] with the options `opts` (IK's working modes, say).
    pub fn submit_in_place_with(
        &mut self,
        op: Op,
        opts: &Options,
        count: usize,
        fill: impl FnOnce(&mut [f64]),
    ) -> Result<Ticket, CallError> {
        if count > MAX_BATCH {
            return Err(CallError::TooLarge(count));
        }
        let header = self.header(op, opts, count);
        let mut req = loan_uncleared(&self.port, op.input_len(count))?;
        fill(req.payload_mut());
        *req.user_header_mut() = header;
        let pending = req.send().map_err(IpcError::of("send"))?;
        Ok(Ticket { pending, header, op })
    }

    /// Waits for the answer to `ticket` (see [`Client::submit_in_place`]), checks it and hands
    /// its payload to `read` in place.
    pub fn collect<R>(&mut self, ticket: Ticket, read: impl FnOnce(&[f64]) -> R) -> Result<R, CallError> {
        self.answer(&ticket.pending, ticket.header, ticket.op, read)
    }

    /// Wakes the server, waits for the answer to `header` and checks it.
    fn answer<R>(
        &mut self,
        pending: &Pending,
        header: RequestHeader,
        op: Op,
        read: impl FnOnce(&[f64]) -> R,
    ) -> Result<R, CallError> {
        let count = header.count as usize;
        let budget = if self.queued_ahead > 0 { Duration::ZERO } else { self.spin_budget(op, count) };
        let resp = self.wait(pending, header.sequence, budget, pure_spins(op, count))?;
        self.queued_ahead = resp.user_header().queued;
        let err = ErrorCode::from_u32(resp.user_header().error);
        if err != ErrorCode::Ok {
            return Err(CallError::Refused(err));
        }
        if resp.payload().len() != op.output_len(count) {
            return Err(ProtocolError::Length { got: resp.payload().len(), expected: op.output_len(count) }.into());
        }
        Ok(read(resp.payload()))
    }

    /// Sends a request with any header and payload (for tests of the server's checks) and
    /// returns the response header and payload. Fills in a fresh sequence id.
    pub fn call_raw(&mut self, header: RequestHeader, input: &[f64]) -> Result<(ResponseHeader, Vec<f64>), CallError> {
        self.relay(header, input, |h, p| (*h, p.to_vec()))
    }

    /// Sends a request that another party made (a `tlpm-gateway` forwards its remote callers'
    /// requests so) and hands the response header and payload to `read` in place. The header
    /// goes as it is, checks included, but for this client's sequence id, wake id and CPU;
    /// the response header handed over carries the original sequence id again.
    pub fn relay<R>(
        &mut self,
        header: RequestHeader,
        input: &[f64],
        read: impl FnOnce(&ResponseHeader, &[f64]) -> R,
    ) -> Result<R, CallError> {
        self.relay_with(header, input.len(), |i| input[i], read)
    }

    /// [`Client::relay`] of a payload of `len` values that `value(i)` writes straight into the
    /// loaned shared memory (a gateway decodes them from the query's bytes so, without an
    /// intermediate copy).
    pub fn relay_with<R>(
        &mut self,
        mut header: RequestHeader,
        len: usize,
        value: impl FnMut(usize) -> f64,
        read: impl FnOnce(&ResponseHeader, &[f64]) -> R,
    ) -> Result<R, CallError> {
        let theirs = header.sequence;
        self.sequence += 1;
        header.sequence = self.sequence;
        header.wake_id = self.wake_id;
        header.cpu = current_cpu();
        let req = self.port.loan_slice_uninit(len).map_err(IpcError::of("loan"))?;
        let mut req = req.write_from_fn(value);
        *req.user_header_mut() = header;
        let pending = req.send().map_err(IpcError::of("send"))?;
        let _ = self.notifier.notify();
        let (budget, pure) = match Op::from_u32(header.op) {
            Some(op) => (self.spin_budget(op, header.count as usize), pure_spins(op, header.count as usize)),
            None => (self.spin, PURE_SPINS),
        };
        let resp = self.wait(&pending, header.sequence, budget, pure)?;
        Ok(read(&ResponseHeader { sequence: theirs, ..*resp.user_header() }, resp.payload()))
    }

    /// How long a call polls for its answer before it blocks: [`Client::spin`] plus the
    /// expected service time of `count` rows of `op` (a blocked wake-up costs tens of µs, so
    /// waiting for a batch that is about to be answered is cheaper spinning), at most 5 ms.
    /// When the server's last answer said it had other requests queued, the call blocks after
    /// a few µs instead: the answer will wait behind those, and a spinning client would take a
    /// core from the server (on a 2-core machine eight spinning callers got a third of one
    /// caller's throughput).
    pub fn spin_budget(&self, op: Op, count: usize) -> Duration {
        (self.spin + op.service_time(count)).min(Duration::from_millis(5))
    }

    /// Waits for the response to `pending`: polls for `budget` (spinning for the first `pure`
    /// polls, then yielding the core), then blocks on the wake-up listener, which the server
    /// notifies once it has sent the answer. Checks every 100 ms whether the server is gone;
    /// gives up after [`Client::timeout`].
    ///
    /// The server's request listener is notified only when no answer has come within
    /// [`NOTIFY_AFTER`] (and always before this client blocks): a server that polls, back to
    /// back or in a periodic client's window, has answered by then, and the notification would
    /// only have cost a system call; a server that sleeps needs it, and is woken a few µs later.
    /// A server never blocks with a request in its port (it looks once more after consuming its
    /// notifications), so a request sent without a notification is answered all the same.
    fn wait(&self, pending: &Pending, sequence: u64, budget: Duration, pure: u32) -> Result<Response, CallError> {
        let start = Instant::now();
        let mut last_check = start;
        let mut spins = 0u32;
        let mut notified = false;
        loop {
            match pending.receive() {
                Ok(Some(resp)) => {
                    let h = *resp.user_header();
                    if h.magic != MAGIC || h.sequence != sequence {
                        return Err(ProtocolError::Sequence { got: h.sequence, sent: sequence }.into());
                    }
                    return Ok(resp);
                }
                Ok(None) => {}
                Err(e) => return Err(IpcError::new("receive", e).into()),
            }
            if !notified && (spins >= 1000 || start.elapsed() >= NOTIFY_AFTER) {
                let _ = self.notifier.notify();
                notified = true;
            }
            spins += 1;
            if spins < pure {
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

    /// Whether the service has lost its server. While the server's process runs it has not (a
    /// read of `/proc` instead of a scan of every iceoryx2 node: with 400 stale nodes on the
    /// machine, scanning every 100 ms took 44 % of a core); else dead nodes are cleaned up
    /// first, which removes a killed server's port.
    fn server_dead(&self) -> bool {
        if self.server_pid.is_some_and(process_alive) {
            return false;
        }
        cleanup_dead_nodes();
        self.service.dynamic_config().number_of_servers() == 0
    }
}

/// How long a call waits for its answer before it notifies the server's request listener (see
/// `Client::wait`).
pub const NOTIFY_AFTER: Duration = Duration::from_micros(5);

/// Polls of pure spinning before a call starts to yield its core while it waits (about 15 µs on
/// the 2-core VM): the answer to a small request comes sooner than a `yield_now` would return.
pub const PURE_SPINS: u32 = 1000;

/// Expected service time from which a call yields its core almost at once while it waits: the
/// server splits such a batch with a helper thread, which runs on the other core, this
/// caller's, only when the caller gives it up. (Measured on the 2-core VM: a 4096-pose IK call
/// took 57 µs with the helper waiting out the caller's pure spinning, 38 µs without.)
pub const YIELD_EARLY_FROM: Duration = Duration::from_micros(20);

/// The polls of pure spinning for `count` rows of `op` (see [`PURE_SPINS`], [`YIELD_EARLY_FROM`]).
fn pure_spins(op: Op, count: usize) -> u32 {
    if op.service_time(count) >= YIELD_EARLY_FROM { 64 } else { PURE_SPINS }
}

/// A request sent by [`Client::submit_in_place`] whose answer [`Client::collect`] has not yet
/// taken. Dropping it discards the answer.
#[must_use = "the answer is collected with Client::collect"]
pub struct Ticket {
    pending: Pending,
    header: RequestHeader,
    op: Op,
}

impl Ticket {
    /// The operation asked for.
    pub fn op(&self) -> Op {
        self.op
    }

    /// The rows asked for.
    pub fn count(&self) -> usize {
        self.header.count as usize
    }
}

impl std::fmt::Debug for Ticket {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ticket")
            .field("op", &self.op)
            .field("count", &self.count())
            .field("sequence", &self.header.sequence)
            .finish()
    }
}

/// A loaned request: header and `f64` payload.
type RequestMut = iceoryx2::request_mut::RequestMut<ipc::Service, [f64], RequestHeader, [f64], ResponseHeader>;

/// A request payload of `len` values loaned without clearing it (see
/// [`Client::call_in_place`]: the caller writes every value before it is sent).
#[allow(unsafe_code)]
fn loan_uncleared(port: &ClientPort, len: usize) -> Result<RequestMut, CallError> {
    let request = port.loan_slice_uninit(len).map_err(IpcError::of("loan"))?;
    // SAFETY: the payload lies in this client's shared-memory data segment, whose bytes are
    // initialised: the OS hands the mapping out zeroed, and afterwards only whole `f64`s of
    // this client's earlier requests are written there (every bit pattern is a valid `f64`).
    // The loan gives this thread the only access until it is sent.
    Ok(unsafe { request.assume_init() })
}

/// The CPU this thread runs on, plus one (0 if unknown): `sched_getcpu`, a vDSO call of tens
/// of ns.
fn current_cpu() -> u32 {
    nix::sched::sched_getcpu().ok().and_then(|c| u32::try_from(c + 1).ok()).unwrap_or(0)
}

impl Transport for Client {
    type Ticket = Ticket;
    type Error = CallError;

    fn submit(
        &mut self,
        op: Op,
        opts: &Options,
        count: usize,
        fill: impl FnOnce(&mut [f64]),
    ) -> Result<Ticket, CallError> {
        self.submit_in_place_with(op, opts, count, fill)
    }

    fn collect<R>(&mut self, ticket: Ticket, read: impl FnOnce(&[f64]) -> R) -> Result<R, CallError> {
        self.answer(&ticket.pending, ticket.header, ticket.op, read)
    }
}

/// The operations through the server: any number of rows, in chunks of at most [`MAX_BATCH`],
/// two in flight ([`run_pipelined`]).
impl Connection for Client {
    type Error = CallError;

    fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    fn describe(&self) -> String {
        format!("through service `{}`", self.name)
    }

    fn run_with(
        &mut self,
        kernel: Kernel,
        opts: &Options,
        n: usize,
        input: &[f64],
        out: &mut [f64],
    ) -> Result<(), CallError> {
        run_pipelined(self, kernel, opts, n, input, out)
    }
}

/// Which of the failures that [`Client::connect`] tells apart an iceoryx2 open error is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum OpenFailure {
    /// No such service.
    Missing,
    /// This user may not open it.
    Permission,
    /// Another iceoryx2 version, other types or another pattern.
    Incompatible,
    /// Missing or half-made resources.
    Corrupted,
    /// Anything else.
    Other,
}

impl OpenFailure {
    fn of_request_response(e: &RequestResponseOpenError) -> OpenFailure {
        use RequestResponseOpenError as E;
        match e {
            E::DoesNotExist | E::IsMarkedForDestruction => OpenFailure::Missing,
            E::InsufficientPermissions => OpenFailure::Permission,
            E::VersionMismatch
            | E::IncompatibleRequestOrResponseType
            | E::IncompatibleMessagingPattern
            | E::IncompatibleAttributes
            | E::IncompatibleOverflowBehaviorForRequests
            | E::IncompatibleOverflowBehaviorForResponses
            | E::IncompatibleBehaviorForFireAndForgetRequests => OpenFailure::Incompatible,
            E::ServiceInCorruptedState | E::HangsInCreation => OpenFailure::Corrupted,
            _ => OpenFailure::Other,
        }
    }

    fn of_event(e: &EventOpenError) -> OpenFailure {
        use EventOpenError as E;
        match e {
            E::DoesNotExist | E::IsMarkedForDestruction => OpenFailure::Missing,
            E::InsufficientPermissions => OpenFailure::Permission,
            E::IncompatibleMessagingPattern | E::IncompatibleAttributes => OpenFailure::Incompatible,
            E::ServiceInCorruptedState | E::HangsInCreation => OpenFailure::Corrupted,
            _ => OpenFailure::Other,
        }
    }
}

/// The [`ConnectError`] of service `name` for an open failure of kind `kind`.
fn open_error(name: &str, kind: OpenFailure, source: IpcError) -> ConnectError {
    let service = name.to_string();
    match kind {
        OpenFailure::Missing => ConnectError::NoServer { service },
        OpenFailure::Permission => ConnectError::PermissionDenied { service, source },
        OpenFailure::Incompatible => ConnectError::Incompatible { service, source },
        OpenFailure::Corrupted => ConnectError::Corrupted { service, source },
        OpenFailure::Other => ConnectError::Ipc(source),
    }
}

/// A nonzero wake id that no other live client is likely to hold (64 bits from the process
/// id, the clock and a per-process counter through SplitMix64).
fn fresh_wake_id() -> u64 {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    let seed = nanos
        ^ ((std::process::id() as u64) << 32)
        ^ COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    tlpm_core::sample::SplitMix(seed).next_u64().max(1)
}
