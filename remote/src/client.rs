//! [`RemoteClient`]: a connection to a tlpm service through a `tlpm-gateway`, with the calls
//! and errors of the local [`Client`](tlpm_client::Client).

use crate::config::{Role, call_key, session_config, unix_socket_path, zenoh_message};
use crate::error::{NetError, RemoteCallError, RemoteConnectError};
use std::time::{Duration, Instant};
use tlpm_client::transport::{Transport, input_of, run_pipelined};
use tlpm_client::{CallError, ConnectError, ProtocolError};
use tlpm_core::Geometry;
use tlpm_core::conn::Connection;
use tlpm_core::ops::{Kernel, Options};
use tlpm_wire::bytes::{encode_request, f64_at, f64s};
use tlpm_wire::names::check_service_name;
use tlpm_wire::{ErrorCode, MAGIC, MAX_BATCH, Op, RESPONSE_HEADER_BYTES, RequestHeader, ResponseHeader};
use zenoh::Wait;

/// A connection to one tlpm service through the `tlpm-gateway` at an endpoint.
pub struct RemoteClient {
    session: zenoh::Session,
    key: zenoh::key_expr::KeyExpr<'static>,
    endpoint: String,
    name: String,
    geometry: Geometry,
    fingerprint: u64,
    sequence: u64,
    /// Reused buffer of the next request's values.
    chunk: Vec<f64>,
    /// Reused buffer of the last response's values.
    values: Vec<f64>,
    /// Longest wait for an answer (on top of the expected service time of the request).
    pub timeout: Duration,
    /// How long a call polls for its answer before it blocks (a blocked thread wakes tens of
    /// µs later on a loaded machine).
    pub spin: Duration,
}

impl std::fmt::Debug for RemoteClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RemoteClient")
            .field("endpoint", &self.endpoint)
            .field("service", &self.name)
            .field("fingerprint", &self.fingerprint)
            .finish()
    }
}

impl RemoteClient {
    /// Connects to the gateway at `endpoint` (`tcp/HOST:PORT`, or `unixsock-stream/PATH` on this
    /// host) that serves `service`, and asks the server behind it for its geometry.
    pub fn connect(endpoint: &str, service: &str) -> Result<RemoteClient, RemoteConnectError> {
        RemoteClient::connect_with(endpoint, service, None)
    }

    /// [`RemoteClient::connect`] with a Zenoh configuration file (credentials, TLS); its
    /// endpoints are replaced by `endpoint` and scouting is off.
    pub fn connect_with(
        endpoint: &str,
        service: &str,
        config: Option<&std::path::Path>,
    ) -> Result<RemoteClient, RemoteConnectError> {
        let mut c = RemoteClient::open(endpoint, service, config)?;
        let no_gateway = |detail: String| no_gateway(endpoint, service, detail);
        // Right after the session opens, the gateway's queryable may not be known yet: a
        // query without an answer is tried again for a moment.
        let start = Instant::now();
        let info = loop {
            match c.call(Op::Info, 0, &[]) {
                Err(RemoteCallError::GatewayGone { .. }) if start.elapsed() < Duration::from_millis(500) => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                other => break other,
            }
        };
        let info = info.map_err(|e| match e {
            RemoteCallError::GatewayGone { .. } => {
                no_gateway("the endpoint answers, but no gateway there serves this service".into())
            }
            RemoteCallError::Call(CallError::ServerGone) => {
                ConnectError::NoServer { service: service.to_string() }.into()
            }
            RemoteCallError::Call(other) => ConnectError::Info(other).into(),
            RemoteCallError::Net(e) => RemoteConnectError::Net(e),
            RemoteCallError::GatewayError(m) => no_gateway(format!("the gateway replied with an error: {m}")),
        })?;
        let (g, fp) = tlpm_wire::geometry_from_info(&info)
            .ok_or_else(|| ConnectError::BadInfo { service: service.to_string(), values: info.len() })?;
        c.geometry = g;
        c.fingerprint = fp;
        Ok(c)
    }

    /// A session to `endpoint` for `service`'s key, without asking for the geometry (for
    /// [`RemoteClient::call_bytes`] against any queryable, such as the benchmark's echo).
    pub fn open(
        endpoint: &str,
        service: &str,
        config: Option<&std::path::Path>,
    ) -> Result<RemoteClient, RemoteConnectError> {
        check_service_name(service).map_err(ConnectError::BadName)?;
        let no_gateway = |detail: String| no_gateway(endpoint, service, detail);
        let cfg = session_config(Role::Caller, &[], &[endpoint.to_string()], config)
            .map_err(|e| RemoteConnectError::Net(NetError::new("configure", e)))?;
        let session = zenoh::open(cfg).wait().map_err(|e| match unix_socket_path(endpoint) {
            Some(path) => unix_socket_refusal(endpoint, service, path),
            None => no_gateway(format!("cannot connect ({})", zenoh_message(&*e))),
        })?;
        let key = zenoh::key_expr::KeyExpr::new(call_key(service))
            .map_err(|e| RemoteConnectError::Net(NetError::new("key expression", e)))?;
        Ok(RemoteClient {
            session,
            key,
            endpoint: endpoint.to_string(),
            name: service.to_string(),
            geometry: Geometry::default(),
            fingerprint: 0,
            sequence: 0,
            chunk: Vec::new(),
            values: Vec::new(),
            timeout: Duration::from_secs(10),
            spin: Duration::from_micros(300),
        })
    }

    /// The gateway's endpoint.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// The service name behind the gateway.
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

    /// Sends a request with any header and payload (for tests of the gateway's and the
    /// server's checks) and returns the response header and payload as they came.
    pub fn call_raw(
        &mut self,
        header: RequestHeader,
        input: &[f64],
    ) -> Result<(ResponseHeader, Vec<f64>), RemoteCallError> {
        self.exchange(&header, input, |h, p| (*h, f64s(p).unwrap_or_default()))
    }

    /// Sends any bytes as a query (malformed ones included) and returns the reply's bytes.
    pub fn call_bytes(&mut self, bytes: Vec<u8>, budget: Duration) -> Result<Vec<u8>, RemoteCallError> {
        Ok(self.query(bytes, budget)?.to_bytes().into_owned())
    }

    /// Sends `bytes` as a query and waits for the reply's payload (see [`RemoteClient::reply`]).
    fn query(&mut self, bytes: Vec<u8>, budget: Duration) -> Result<zenoh::bytes::ZBytes, RemoteCallError> {
        let replies = self.ask(bytes, budget)?;
        self.reply(&replies, budget)
    }

    /// Sends `bytes` as a query; its replies come on the returned channel.
    fn ask(&mut self, bytes: Vec<u8>, budget: Duration) -> Result<Replies, RemoteCallError> {
        self.session
            .get(&self.key)
            .payload(bytes)
            .timeout(self.timeout + budget)
            .wait()
            .map_err(|e| RemoteCallError::Net(NetError::new("send query", e)))
    }

    /// Waits for the reply's payload on `replies`: polls for `spin` plus `budget` (the expected
    /// service time, at most 5 ms; spinning for the first 20 µs, then yielding the core to the
    /// gateway and the server when they run on this machine), then blocks until
    /// [`RemoteClient::timeout`] more has passed.
    fn reply(&self, replies: &Replies, budget: Duration) -> Result<zenoh::bytes::ZBytes, RemoteCallError> {
        let start = Instant::now();
        let gone = || RemoteCallError::GatewayGone { endpoint: self.endpoint.clone() };
        let reply = loop {
            match replies.try_recv() {
                Ok(Some(r)) => break r,
                Ok(None) if start.elapsed() < budget.min(Duration::from_millis(5)) + self.spin => {
                    if start.elapsed() < Duration::from_micros(20) {
                        std::hint::spin_loop();
                    } else {
                        std::thread::yield_now();
                    }
                }
                Ok(None) => match replies.recv_timeout(self.timeout + budget) {
                    Ok(Some(r)) => break r,
                    Ok(None) => return Err(CallError::Timeout.into()),
                    Err(_) if start.elapsed() >= self.timeout + budget => return Err(CallError::Timeout.into()),
                    Err(_) => return Err(gone()),
                },
                // The query ended without a reply: the gateway closed, or none serves the key.
                Err(_) => return Err(gone()),
            }
        };
        match reply.into_result() {
            Ok(sample) => Ok(sample.payload().clone()),
            Err(e) => Err(RemoteCallError::GatewayError(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned())),
        }
    }

    /// One request out; its response's header and payload bytes (a whole number of `f64`s)
    /// handed to `read`, in place when Zenoh received the reply in one piece.
    fn exchange<R>(
        &mut self,
        header: &RequestHeader,
        input: &[f64],
        read: impl FnOnce(&ResponseHeader, &[u8]) -> R,
    ) -> Result<R, RemoteCallError> {
        let budget = Op::from_u32(header.op).map_or(Duration::ZERO, |op| op.service_time(header.count as usize));
        let payload = self.query(encode_request(header, input), budget)?;
        Ok(decode(&payload, read)?)
    }
}

/// The replies of one query.
type Replies = zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>;

/// A reply's response header and payload bytes (a whole number of `f64`s) handed to `read`,
/// in place when Zenoh received the reply in one piece.
fn decode<R>(payload: &zenoh::bytes::ZBytes, read: impl FnOnce(&ResponseHeader, &[u8]) -> R) -> Result<R, CallError> {
    let bytes = payload.to_bytes();
    let not_a_response = || CallError::Protocol(ProtocolError::NotAResponse { bytes: bytes.len() });
    let h = ResponseHeader::from_le_bytes(&bytes).ok_or_else(not_a_response)?;
    let values = &bytes[RESPONSE_HEADER_BYTES..];
    if !values.len().is_multiple_of(8) {
        return Err(not_a_response());
    }
    Ok(read(&h, values))
}

/// A request sent by [`RemoteClient`]'s [`Transport::submit`] whose reply is still to be
/// received.
pub struct Sent {
    replies: Replies,
    header: RequestHeader,
    op: Op,
    budget: Duration,
}

impl std::fmt::Debug for Sent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sent").field("op", &self.op).field("sequence", &self.header.sequence).finish()
    }
}

impl Transport for RemoteClient {
    type Ticket = Sent;
    type Error = RemoteCallError;

    /// Fills the request into a reused buffer, encodes it and sends it as a query.
    fn submit(
        &mut self,
        op: Op,
        opts: &Options,
        count: usize,
        fill: impl FnOnce(&mut [f64]),
    ) -> Result<Sent, RemoteCallError> {
        if count > MAX_BATCH {
            return Err(CallError::TooLarge(count).into());
        }
        let mut chunk = std::mem::take(&mut self.chunk);
        chunk.resize(op.input_len(count), 0.0);
        fill(&mut chunk);
        let sent = self.send(op, opts, count, &chunk);
        self.chunk = chunk;
        sent
    }

    /// One request encoded straight from `input` (not through `submit`'s buffer: a single
    /// call copies its input once, into the query's bytes).
    fn call_copy<R>(
        &mut self,
        op: Op,
        count: usize,
        input: &[f64],
        read: impl FnOnce(&[f64]) -> R,
    ) -> Result<R, RemoteCallError> {
        let sent = self.send(op, &Options::NONE, count, input)?;
        self.collect(sent, read)
    }

    /// Waits for the reply to `sent`, checks it and hands its values to `read`.
    fn collect<R>(&mut self, sent: Sent, read: impl FnOnce(&[f64]) -> R) -> Result<R, RemoteCallError> {
        let Sent { replies, header, op, budget } = sent;
        let count = header.count as usize;
        let payload = self.reply(&replies, budget)?;
        let mut values = std::mem::take(&mut self.values);
        let result = decode(&payload, |h, p| {
            values.clear();
            values.extend((0..p.len() / 8).map(|i| f64_at(p, i)));
            *h
        })
        .and_then(|h| {
            if h.magic != MAGIC || h.sequence != header.sequence {
                return Err(ProtocolError::Sequence { got: h.sequence, sent: header.sequence }.into());
            }
            match ErrorCode::from_u32(h.error) {
                ErrorCode::Ok => {}
                ErrorCode::NoServer => return Err(CallError::ServerGone),
                e => return Err(CallError::Refused(e)),
            }
            if values.len() != op.output_len(count) {
                return Err(ProtocolError::Length { got: values.len(), expected: op.output_len(count) }.into());
            }
            Ok(read(&values))
        });
        self.values = values;
        Ok(result?)
    }
}

impl RemoteClient {
    /// Encodes `count` rows of `op` from `input` and sends them as a query.
    fn send(&mut self, op: Op, opts: &Options, count: usize, input: &[f64]) -> Result<Sent, RemoteCallError> {
        let input = input_of(op, count, input)?;
        self.sequence += 1;
        let header = RequestHeader {
            sequence: self.sequence,
            fingerprint: self.fingerprint,
            ..RequestHeader::with_options(op, count as u32, opts)
        };
        let budget = op.service_time(count);
        let replies = self.ask(encode_request(&header, input), budget)?;
        Ok(Sent { replies, header, op, budget })
    }
}

/// The operations through the gateway: any number of rows, in chunks of at most
/// [`MAX_BATCH`], two in flight ([`run_pipelined`]).
impl Connection for RemoteClient {
    type Error = RemoteCallError;

    fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    fn describe(&self) -> String {
        format!("through service `{}` at {}", self.name, self.endpoint)
    }

    fn run_with(
        &mut self,
        kernel: Kernel,
        opts: &Options,
        n: usize,
        input: &[f64],
        out: &mut [f64],
    ) -> Result<(), RemoteCallError> {
        run_pipelined(self, kernel, opts, n, input, out)
    }
}

/// Why a session to the Unix socket `path` could not open, as the socket itself tells (Zenoh
/// only logs it): permission denied, no socket file, or a file nobody listens on.
fn unix_socket_refusal(endpoint: &str, service: &str, path: &str) -> RemoteConnectError {
    use std::io::ErrorKind;
    let detail = match std::os::unix::net::UnixStream::connect(path) {
        Err(e) if e.kind() == ErrorKind::PermissionDenied => {
            return RemoteConnectError::PermissionDenied { path: path.to_string(), source: std::sync::Arc::new(e) };
        }
        Err(e) => match e.kind() {
            ErrorKind::NotFound => format!("no socket file {path}"),
            ErrorKind::ConnectionRefused => format!("nothing listens on {path} (a socket file left behind)"),
            _ => format!("cannot connect to {path} ({e})"),
        },
        Ok(_) => format!("{path} accepts connections but the Zenoh session did not open"),
    };
    no_gateway(endpoint, service, detail)
}

/// [`RemoteConnectError::NoGateway`] for `service` at `endpoint`.
fn no_gateway(endpoint: &str, service: &str, detail: String) -> RemoteConnectError {
    RemoteConnectError::NoGateway { endpoint: endpoint.to_string(), service: service.to_string(), detail }
}
