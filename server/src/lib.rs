//! # tlpm-server
//!
//! Hosts `tlpm-core` for one robot geometry on an iceoryx2 request-response service and
//! answers batches of poses from many local clients. The kernels read the request's
//! structure-of-arrays columns straight from shared memory and write straight into the loaned
//! response (no intermediate copy).
//!
//! # Layout
//! - [`validate`]: the request checks (header, op, version, length, batch size, geometry).
//! - [`compute`] (from the client crate's protocol): one request through the batch kernels.
//! - [`run`]: the service loop (cleanup of dead nodes, refusal of a second server, spin then
//!   sleep, SIGINT/SIGTERM).

use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
pub mod cli;

use std::collections::HashMap;
use std::time::{Duration, Instant};
use tlpm_client::protocol::{
    ErrorCode, MAGIC, MAX_BATCH, Op, PROTOCOL_VERSION, RequestHeader, ResponseHeader, request_event_name, service_name,
    wake_listener_name, wake_service_name,
};
pub use tlpm_client::protocol::{Scratch, compute};
use tlpm_core::Geometry;

/// Why a request is refused; the error code goes back in the response header.
pub fn validate(h: &RequestHeader, payload_len: usize, fingerprint: u64) -> Result<Op, ErrorCode> {
    if h.magic != MAGIC {
        return Err(ErrorCode::BadMagic);
    }
    if h.version != PROTOCOL_VERSION {
        return Err(ErrorCode::BadVersion);
    }
    let op = Op::from_u32(h.op).ok_or(ErrorCode::UnknownOp)?;
    if h.fingerprint != 0 && h.fingerprint != fingerprint {
        return Err(ErrorCode::GeometryMismatch);
    }
    let count = h.count as usize;
    if count > MAX_BATCH {
        return Err(ErrorCode::TooLarge);
    }
    if op == Op::Info {
        return if payload_len == 0 { Ok(op) } else { Err(ErrorCode::BadLength) };
    }
    if payload_len != count * op.input_cols() {
        return Err(ErrorCode::BadLength);
    }
    Ok(op)
}

/// What the server makes of a request: the verdict of [`validate`] and the length of the
/// response payload to loan (0 for a refused request).
pub fn plan(h: &RequestHeader, payload_len: usize, fingerprint: u64) -> (Result<Op, ErrorCode>, usize) {
    let verdict = validate(h, payload_len, fingerprint);
    let len = verdict.map_or(0, |op| op.output_len(h.count as usize));
    (verdict, len)
}

/// Answers one request whose response payload `out` was loaned after [`plan`]: runs the kernels
/// when the request is valid and `out` has the planned length (else [`ErrorCode::Internal`]),
/// and returns the response header. Total: any header and payload get a header back, and a
/// refused request gets an error code and `count = 0`.
pub fn respond(
    g: &Geometry,
    fingerprint: u64,
    h: &RequestHeader,
    verdict: Result<Op, ErrorCode>,
    payload: &[f64],
    out: &mut [f64],
    scratch: &mut Scratch,
) -> ResponseHeader {
    let err = match verdict {
        Ok(op)
            if out.len() == op.output_len(h.count as usize) && payload.len() >= op.input_cols() * h.count as usize =>
        {
            compute(g, op, h.count as usize, payload, out, scratch);
            ErrorCode::Ok
        }
        Ok(_) => ErrorCode::Internal,
        Err(e) => e,
    };
    ResponseHeader {
        magic: MAGIC,
        version: PROTOCOL_VERSION,
        op: h.op,
        error: err as u32,
        count: if err == ErrorCode::Ok { h.count } else { 0 },
        reserved: 0,
        sequence: h.sequence,
        fingerprint,
    }
}

/// Decodes a request from raw bytes as a fuzzer or a hostile client could lay them out: the
/// first 40 bytes are the [`RequestHeader`] (little-endian fields), the rest `f64`s (a ragged
/// tail is ignored, as iceoryx2 would never deliver one).
pub fn decode_raw(bytes: &[u8]) -> Option<(RequestHeader, Vec<f64>)> {
    if bytes.len() < 40 {
        return None;
    }
    let u32_at = |k: usize| u32::from_le_bytes(bytes[k..k + 4].try_into().expect("4 bytes"));
    let u64_at = |k: usize| u64::from_le_bytes(bytes[k..k + 8].try_into().expect("8 bytes"));
    let h = RequestHeader {
        magic: u32_at(0),
        version: u32_at(4),
        op: u32_at(8),
        count: u32_at(12),
        sequence: u64_at(16),
        fingerprint: u64_at(24),
        wake_id: u64_at(32),
    };
    let payload = bytes[40..].chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect();
    Some((h, payload))
}

/// The whole request path of the server on raw bytes, with the invariants every response must
/// keep (used by the fuzz target and the proptest): `Err` names a broken invariant.
pub fn check_request_bytes(g: &Geometry, bytes: &[u8]) -> Result<(), String> {
    let Some((h, payload)) = decode_raw(bytes) else { return Ok(()) };
    let fp = g.fingerprint();
    let (verdict, len) = plan(&h, payload.len(), fp);
    if len > MAX_BATCH * Op::FkAll.output_len(1) {
        return Err(format!("planned a response of {len} values"));
    }
    let mut out = vec![f64::NAN; len];
    let r = respond(g, fp, &h, verdict, &payload, &mut out, &mut Scratch::default());
    if r.sequence != h.sequence || r.op != h.op || r.fingerprint != fp || r.magic != MAGIC {
        return Err(format!("response header does not echo the request: {r:?}"));
    }
    match verdict {
        Err(code) => {
            if r.error != code as u32 || code == ErrorCode::Ok || r.count != 0 {
                return Err(format!("refused request answered as {r:?}"));
            }
        }
        Ok(op) => {
            if r.error != ErrorCode::Ok as u32 || r.count != h.count {
                return Err(format!("valid request answered as {r:?}"));
            }
            let n = h.count as usize;
            let statuses = match op {
                Op::Info => &out[..0],
                Op::FkAll => &out[7 * 16 * n..],
                _ => &out[out.len() - n..],
            };
            if let Some(bad) = statuses.iter().find(|s| !(s.fract() == 0.0 && **s >= 0.0 && **s < 4096.0)) {
                return Err(format!("{op:?}: status {bad} is not a set of flags"));
            }
        }
    }
    Ok(())
}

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
        }
    }
}

/// Why the server could not start or stopped with an error.
#[derive(Debug)]
pub enum ServerError {
    /// The service name is not valid for iceoryx2.
    BadName(String),
    /// Another server already serves this service.
    AlreadyServed(String),
    /// iceoryx2 failed.
    Ipc(String),
}

impl std::fmt::Display for ServerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ServerError::BadName(m) => write!(f, "invalid service name: {m}"),
            ServerError::AlreadyServed(s) => {
                write!(f, "service `{s}` already has a live server; refusing to start a second one")
            }
            ServerError::Ipc(m) => write!(f, "iceoryx2: {m}"),
        }
    }
}

impl std::error::Error for ServerError {}

fn ipc<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> ServerError + '_ {
    move |e| ServerError::Ipc(format!("{what}: {e:?}"))
}

/// How often the server removes the resources of dead nodes.
pub const CLEANUP_EVERY: Duration = Duration::from_secs(1);

pub use tlpm_client::service::cleanup_dead_nodes;

/// Serves `g` until SIGINT/SIGTERM. Calls `on_ready` once the service is up.
///
/// The calling thread serves, as thread 0 of a rayon pool of [`ServerParams::threads`]: a
/// large batch is split over the pool's threads (see `compute`), small requests never leave
/// the serving thread.
pub fn run(g: &Geometry, params: &ServerParams, on_ready: impl FnOnce() + Send) -> Result<(), ServerError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(params.threads.max(1))
        .use_current_thread()
        .thread_name(|i| format!("tlpm-kernel-{i}"))
        .build()
        .map_err(|e| ServerError::Ipc(format!("kernel thread pool: {e}")))?;
    // The current thread is the pool's thread 0, so `install` runs `serve` right here.
    pool.install(|| serve(g, params, on_ready))
}

fn serve(g: &Geometry, params: &ServerParams, on_ready: impl FnOnce()) -> Result<(), ServerError> {
    if std::env::var_os("IOX2_LOG_LEVEL").is_none() {
        set_log_level(LogLevel::Error);
    }
    let cleaned = cleanup_dead_nodes();
    if cleaned > 0 {
        tracing::info!(cleaned, "removed stale resources of dead nodes");
    }
    tlpm_client::protocol::check_service_name(&params.service).map_err(ServerError::BadName)?;
    let node_name = tlpm_client::protocol::server_node_name(&params.service);
    let node_name: NodeName = node_name.as_str().try_into().map_err(|e| ServerError::BadName(format!("{e:?}")))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(ipc("create node"))?;
    let name = service_name(&params.service);
    let sname: ServiceName = name.as_str().try_into().map_err(|e| ServerError::BadName(format!("{name}: {e:?}")))?;
    let service = node
        .service_builder(&sname)
        .request_response::<[f64], [f64]>()
        .request_user_header::<RequestHeader>()
        .response_user_header::<ResponseHeader>()
        .max_clients(params.max_clients)
        .max_servers(2)
        .max_nodes(params.max_clients + 4)
        .max_active_requests_per_client(params.max_in_flight)
        .max_loaned_requests(params.max_in_flight)
        .enable_safe_overflow_for_requests(false)
        .enable_safe_overflow_for_responses(false)
        .open_or_create()
        .map_err(ipc("open or create service"))?;
    if service.dynamic_config().number_of_servers() > 0 {
        return Err(ServerError::AlreadyServed(params.service.clone()));
    }
    // A response that cannot be delivered (a client that never reads) is dropped instead of
    // stalling the server; each request has its own one-response buffer, so a client that does
    // read never loses one.
    let server = service
        .server_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .initial_max_slice_len(4096 * 42)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(ipc("create server port"))?;
    let events = Events::open(&node, params)?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(ipc("create waitset"))?;
    let _guard = waitset.attach_notification(&events.listener).map_err(ipc("attach listener"))?;
    let mut wake = Wake::default();
    let fp = g.fingerprint();
    // iceoryx2 installs its SIGINT/SIGTERM handler lazily, on the first termination check:
    // make that check now, so that a signal right after the ready line is handled, not fatal.
    if node.wait(Duration::ZERO).is_err() {
        return Ok(());
    }
    on_ready();
    let mut scratch = Scratch::default();
    let mut stats = Stats::new();
    let mut last_busy = Instant::now();
    let mut last_cleanup = Instant::now();
    let mut spins = 0u32;
    // Set on SIGINT/SIGTERM: the loop serves what is queued once more, then ends.
    let mut stop = false;
    loop {
        let mut served = false;
        loop {
            let req = match server.receive() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("receive failed: {e:?}");
                    break;
                }
            };
            served = true;
            let t0 = Instant::now();
            let h = *req.user_header();
            let payload: &[f64] = req.payload();
            let (verdict, out_len) = plan(&h, payload.len(), fp);
            let count = if verdict.is_ok() { h.count as usize } else { 0 };
            let response = match req.loan_slice(out_len) {
                Ok(r) => Some(r),
                Err(e) => {
                    tracing::warn!("cannot loan a response of {out_len} values: {e:?}");
                    req.loan_slice(0).ok()
                }
            };
            let Some(mut response) = response else { continue };
            let header = respond(g, fp, &h, verdict, payload, response.payload_mut(), &mut scratch);
            *response.user_header_mut() = header;
            match response.send() {
                Ok(_) => {
                    if h.wake_id != 0 {
                        wake.notify(&events.notifier, h.wake_id);
                    }
                }
                Err(e) => tracing::warn!("send failed: {e:?}"),
            }
            stats.record(count, t0.elapsed());
        }
        if served {
            last_busy = Instant::now();
        }
        if stop {
            break;
        }
        if params.stats_every > Duration::ZERO && stats.since.elapsed() >= params.stats_every {
            stats.report();
        }
        // Dead clients' ports (a client killed mid-request) are removed periodically, which
        // frees their slots.
        if last_cleanup.elapsed() >= CLEANUP_EVERY {
            last_cleanup = Instant::now();
            wake.forget_all();
            let n = cleanup_dead_nodes();
            if n > 0 {
                tracing::info!(removed = n, "removed resources of dead nodes");
            }
        }
        let quiet = last_busy.elapsed();
        if quiet < params.spin {
            // Right after traffic: keep polling (a blocked wake-up costs tens of µs). Clients'
            // notifications pile up unread meanwhile, which keeps their `notify` cheap. After
            // the first 20 µs, poll with `yield_now`: when the scheduler has put a client on
            // this core (it wakes the server on the client's core), the client runs at once
            // instead of waiting for the end of the spin (measured: a call after 3 ms of quiet
            // took ≈ the whole 1 ms spin with pure spinning).
            if quiet < Duration::from_micros(20) {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
            spins = spins.wrapping_add(1);
            // `Node::wait` is a syscall: look for a termination request only now and then.
            stop = spins.is_multiple_of(1024) && node.wait(Duration::ZERO).is_err();
            continue;
        }
        // Idle: consume the notifications, look once more (a request sent before its
        // notification was consumed), then block until a client notifies, the next periodic
        // duty, or `max_block`.
        let _ = events.listener.try_wait(|_| {});
        if !server.has_requests().unwrap_or(true) {
            let next_duty = CLEANUP_EVERY.saturating_sub(last_cleanup.elapsed());
            let timeout = params.max_block.min(next_duty).max(Duration::from_micros(100));
            match waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout) {
                Ok(WaitSetRunResult::TerminationRequest) => stop = true,
                Ok(WaitSetRunResult::Interrupt) => stop = node.wait(Duration::ZERO).is_err(),
                Ok(_) => {}
                Err(e) => {
                    tracing::warn!("waitset: {e:?}");
                    stop = node.wait(params.max_block).is_err();
                }
            }
        }
    }
    tracing::info!("termination requested: stopping");
    Ok(())
}

/// The server's two event ports: the listener clients notify after sending a request, and the
/// notifier that wakes the client who asked.
struct Events {
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl Events {
    fn open(node: &Node<ipc::Service>, params: &ServerParams) -> Result<Events, ServerError> {
        let service_of = |name: String| -> Result<ServiceName, ServerError> {
            name.as_str().try_into().map_err(|e| ServerError::BadName(format!("{name}: {e:?}")))
        };
        // Room for every client plus transient ones (a client that is reconnecting).
        let ports = params.max_clients + 4;
        let requests = node
            .service_builder(&service_of(request_event_name(&params.service))?)
            .event()
            .max_listeners(2)
            .max_notifiers(ports)
            .max_nodes(ports + 2)
            .open_or_create()
            .map_err(ipc("open or create the request event service"))?;
        let wake = node
            .service_builder(&service_of(wake_service_name(&params.service))?)
            .event()
            .max_listeners(ports)
            .max_notifiers(2)
            .max_nodes(ports + 2)
            .open_or_create()
            .map_err(ipc("open or create the wake-up event service"))?;
        Ok(Events {
            listener: requests.listener_builder().create().map_err(ipc("create request listener"))?,
            notifier: wake.notifier_builder().create().map_err(ipc("create wake-up notifier"))?,
        })
    }
}

/// Wakes exactly the client that asked: `wake_id` → the key of its listener, found once by the
/// listener's port name and cached (the key goes stale when the client goes; then it is looked
/// up again, and the whole cache is dropped with every cleanup).
#[derive(Default)]
struct Wake {
    keys: HashMap<u64, iceoryx2::port::notifier::ListenerKey>,
}

impl Wake {
    fn notify(&mut self, notifier: &iceoryx2::port::notifier::Notifier<ipc::Service>, wake_id: u64) {
        if let Some(key) = self.keys.get(&wake_id) {
            if notifier.notify_single_listener(key).is_ok() {
                return;
            }
            self.keys.remove(&wake_id);
        }
        let Ok(wanted) = PortName::new(&wake_listener_name(wake_id)) else { return };
        let mut found = None;
        notifier.for_each_listener(|monofier, details| {
            if details.listener_name == wanted {
                let _ = monofier.notify();
                found = Some(monofier.listener_key());
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        if let Some(key) = found {
            self.keys.insert(wake_id, key);
        }
    }

    fn forget_all(&mut self) {
        self.keys.clear();
    }
}

/// Requests/s, poses/s and service-time percentiles since the last report.
struct Stats {
    since: Instant,
    requests: u64,
    poses: u64,
    times_ns: Vec<u64>,
}

impl Stats {
    fn new() -> Stats {
        Stats { since: Instant::now(), requests: 0, poses: 0, times_ns: Vec::with_capacity(1 << 16) }
    }

    fn record(&mut self, poses: usize, t: Duration) {
        self.requests += 1;
        self.poses += poses as u64;
        if self.times_ns.len() < (1 << 20) {
            self.times_ns.push(t.as_nanos() as u64);
        }
    }

    fn report(&mut self) {
        let secs = self.since.elapsed().as_secs_f64();
        self.times_ns.sort_unstable();
        let pct =
            |p: f64| self.times_ns.get(((self.times_ns.len() as f64 * p) as usize).min(self.times_ns.len().max(1) - 1));
        tracing::info!(
            "stats: {:.0} requests/s, {:.0} poses/s, service time p50 {} ns, p99 {} ns",
            self.requests as f64 / secs,
            self.poses as f64 / secs,
            pct(0.5).copied().unwrap_or(0),
            pct(0.99).copied().unwrap_or(0)
        );
        *self = Stats::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(op: u32, count: u32) -> RequestHeader {
        RequestHeader { magic: MAGIC, version: PROTOCOL_VERSION, op, count, ..Default::default() }
    }

    #[test]
    fn malformed_requests_get_their_error_code() {
        let fp = 42;
        assert_eq!(validate(&header(1, 2), 14, fp), Ok(Op::Ik));
        assert_eq!(validate(&RequestHeader { magic: 7, ..header(1, 2) }, 14, fp), Err(ErrorCode::BadMagic));
        assert_eq!(validate(&RequestHeader { version: 9, ..header(1, 2) }, 14, fp), Err(ErrorCode::BadVersion));
        assert_eq!(validate(&header(99, 2), 14, fp), Err(ErrorCode::UnknownOp));
        assert_eq!(validate(&header(1, 3), 14, fp), Err(ErrorCode::BadLength));
        assert_eq!(validate(&header(1, 70_000), 7 * 70_000, fp), Err(ErrorCode::TooLarge));
        assert_eq!(
            validate(&RequestHeader { fingerprint: 5, ..header(1, 2) }, 14, fp),
            Err(ErrorCode::GeometryMismatch)
        );
        assert_eq!(validate(&header(6, 0), 0, fp), Ok(Op::Info));
        assert_eq!(validate(&header(6, 0), 3, fp), Err(ErrorCode::BadLength));
    }

    /// Little-endian bytes of a header and payload, as [`decode_raw`] reads them.
    fn encode(h: &RequestHeader, payload: &[f64]) -> Vec<u8> {
        let mut b = Vec::new();
        for v in [h.magic, h.version, h.op, h.count] {
            b.extend(v.to_le_bytes());
        }
        for v in [h.sequence, h.fingerprint, h.wake_id] {
            b.extend(v.to_le_bytes());
        }
        for x in payload {
            b.extend(x.to_le_bytes());
        }
        b
    }

    #[test]
    fn decode_raw_reads_back_what_encode_wrote() {
        let h = RequestHeader { sequence: 77, wake_id: 5, ..header(4, 1) };
        let p = [1.5, -0.0, f64::NAN, 3.0, 0.0, 1.0, 0.0];
        let (back, payload) = decode_raw(&encode(&h, &p)).unwrap();
        assert_eq!(back, h);
        assert!(payload.iter().zip(&p).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(decode_raw(&[0; 39]).is_none());
        check_request_bytes(&Geometry::default(), &encode(&h, &p)).unwrap();
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 2000, ..Default::default() })]

        /// Near-valid requests (arbitrary header fields around the valid ones, payload lengths
        /// around `count × columns`, arbitrary payload bits) through the server's request path:
        /// no panic, every refused request gets its error code and `count = 0`, every accepted
        /// one a status word per row.
        #[test]
        fn no_request_bytes_panic_the_server(
            magic_ok in proptest::bool::weighted(0.9),
            version_ok in proptest::bool::weighted(0.9),
            op in 0u32..9,
            count in proptest::prop_oneof![0u32..70, proptest::prelude::any::<u32>()],
            fingerprint in proptest::prop_oneof![proptest::strategy::Just(0u64), proptest::strategy::Just(1u64), proptest::prelude::any::<u64>()],
            extra in -3i64..4,
            bits in proptest::collection::vec(proptest::prelude::any::<u64>(), 0..64),
        ) {
            let g = Geometry::default();
            let fp = g.fingerprint();
            let h = RequestHeader {
                magic: if magic_ok { MAGIC } else { 0x1234 },
                version: if version_ok { PROTOCOL_VERSION } else { 7 },
                op,
                count,
                fingerprint: match fingerprint { 0 => 0, 1 => fp, other => other },
                ..Default::default()
            };
            let cols = Op::from_u32(op).map_or(7, |o| o.input_cols()) as i64;
            let len = ((count.min(70) as i64) * cols + extra).max(0) as usize;
            let payload: Vec<f64> = (0..len).map(|i| f64::from_bits(bits.get(i % bits.len().max(1)).copied().unwrap_or(0))).collect();
            let verdict = validate(&h, payload.len(), fp);
            if let Err(code) = verdict {
                proptest::prop_assert!(code != ErrorCode::Ok);
            }
            if let Err(broken) = check_request_bytes(&g, &encode(&h, &payload)) {
                proptest::prop_assert!(false, "{}", broken);
            }
        }

        /// Entirely arbitrary bytes (the fuzz target's input space).
        #[test]
        fn arbitrary_bytes_keep_the_response_invariants(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600)) {
            if let Err(broken) = check_request_bytes(&Geometry::default(), &bytes) {
                proptest::prop_assert!(false, "{}", broken);
            }
        }
    }

    #[test]
    fn compute_writes_the_kernels_results_and_statuses() {
        let g = Geometry::default();
        let input = [0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut out = vec![0.0; Op::Ik.output_len(2)];
        compute(&g, Op::Ik, 2, &input, &mut out, &mut Scratch::default());
        assert!(out[0].abs() < 1e-12);
        assert_eq!(out[12], 0.0);
        assert_eq!(out[13], tlpm_core::Status::INVALID_INPUT.0 as f64);
    }
}

#[cfg(test)]
mod wake_tests {
    use super::*;

    /// `Wake::notify` reaches the listener named after the wake id and no other, keeps working
    /// from its cache, and ignores an id nobody listens on.
    #[test]
    fn wake_notifies_exactly_the_addressed_listener() {
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let name = format!("tlpm-test-wake-{}", std::process::id());
        let svc = node.service_builder(&name.as_str().try_into().unwrap()).event().open_or_create().unwrap();
        let listener =
            |id: u64| svc.listener_builder().name(&PortName::new(&wake_listener_name(id)).unwrap()).create().unwrap();
        let (a, b) = (listener(0xa), listener(0xb));
        let notifier = svc.notifier_builder().create().unwrap();
        let count = |l: &iceoryx2::port::listener::Listener<ipc::Service>| {
            let mut n = 0;
            l.try_wait(|_| n += 1).unwrap();
            n
        };
        let mut wake = Wake::default();
        wake.notify(&notifier, 0xa);
        assert_eq!((count(&a), count(&b)), (1, 0));
        wake.notify(&notifier, 0xb);
        wake.notify(&notifier, 0xb);
        assert_eq!((count(&a), count(&b)), (0, 1));
        assert_eq!(wake.keys.len(), 2);
        wake.notify(&notifier, 0xc);
        assert_eq!((count(&a), count(&b)), (0, 0));
        drop(a);
        wake.notify(&notifier, 0xa);
        assert!(!wake.keys.contains_key(&0xa), "a gone listener's key is dropped");
        assert_eq!(count(&b), 0);
    }
}
