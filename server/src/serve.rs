//! The service loop: one geometry on `tlpm/<name>`, spin then block, dead-node cleanup,
//! refusal of a second server, SIGINT/SIGTERM.

use crate::events::{Events, Wake};
use crate::helpers::Helpers;
use crate::params::{ServerError, ServerParams, ipc};
use crate::request::{plan, respond, respond_in_ranges};
use crate::schedule::{Heard, Plan, Schedule};
use crate::stats::Stats;
use iceoryx2::prelude::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tlpm_core::Geometry;
use tlpm_core::ops::Scratch;
use tlpm_wire::names::{check_service_name, server_node_name, service_name};
use tlpm_wire::nodes::{cleanup_dead_nodes, quiet_ipc_log};
use tlpm_wire::{Op, RequestHeader, ResponseHeader};

/// How long the server polls after a burst of periodic clients only (their next request is a
/// period away; this covers the rest of a burst, such as an IK followed by a tracking FK).
pub const BURST_SPIN: Duration = Duration::from_micros(50);

/// Requests of at most this many rows are answered between the ranges of another client's
/// large batch ([`crate::request::respond_in_ranges`]).
pub const SMALL_ROWS: usize = 64;

/// Requests whose expected kernel time is at most this count towards their client's rhythm
/// ([`crate::schedule`]); larger ones (a bulk caller's) do not.
pub const SCHEDULED_WORK: Duration = Duration::from_micros(100);

/// Precise wake-ups per adaptation of the lead (with `--max-lead-us` above `--lead-us`).
pub const LEAD_WINDOW: u64 = 200;
/// Added to the wake-ups' 99th percentile lateness to make the lead.
pub const LEAD_MARGIN: Duration = Duration::from_micros(20);
/// Below this, a wait for a periodic window is a precise sleep (the WaitSet counts whole
/// milliseconds); above it, the server blocks on the WaitSet until this much is left.
pub const PRECISE_SLEEP: Duration = Duration::from_micros(1500);

/// Asks for the nice value `nice` for the serving (calling) thread, through `renice` on its
/// thread id. Callers that spin while they wait compete with the server for the cores, and
/// the scheduler's fairness then gives the server one share among many: measured on the
/// 2-core VM, eight back-to-back single-pose callers got 92 k answers/s at normal priority and
/// 270–284 k/s with the server at nice -10 (one caller: 430 k/s).
fn raise_priority(nice: i32) {
    let tid = std::fs::read_link("/proc/thread-self")
        .ok()
        .and_then(|p| p.file_name().and_then(|n| n.to_str()).and_then(|n| n.parse::<u32>().ok()))
        .unwrap_or_else(std::process::id);
    let done = std::process::Command::new("renice")
        .args(["-n", &nice.to_string(), "-p", &tid.to_string()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if done {
        tracing::info!(nice, "serving thread reniced");
    } else {
        tracing::warn!(
            nice,
            "could not renice the serving thread (needs CAP_SYS_NICE for a negative value): many callers at once \
             will share the cores with it at normal priority"
        );
    }
}

/// The serving thread's CPU affinity: the CPUs it may run on at start, and the one it keeps off
/// while it polls for a periodic client (that client's CPU), if any.
struct Affinity {
    base: Option<nix::sched::CpuSet>,
    avoided: Option<usize>,
}

impl Affinity {
    fn new() -> Affinity {
        let base = nix::sched::sched_getaffinity(nix::unistd::Pid::from_raw(0)).ok();
        Affinity { base, avoided: None }
    }

    /// Runs the serving thread anywhere it could at start except on `cpu` (`None`: anywhere;
    /// anywhere too when `cpu` is the only CPU allowed). A system call only when the choice
    /// changes.
    fn avoid(&mut self, cpu: Option<usize>) {
        let Some(base) = self.base else { return };
        if cpu == self.avoided {
            return;
        }
        self.avoided = cpu;
        let set = cpu.and_then(|c| crate::helpers::all_but(&base, c)).unwrap_or(base);
        let _ = nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set);
    }
}

/// Whether a request of `count` rows with this verdict is split over the helpers.
fn splits(verdict: Result<tlpm_wire::Op, tlpm_wire::ErrorCode>, count: usize) -> bool {
    verdict.ok().and_then(|op| op.kernel()).is_some_and(|k| count >= 2 * crate::helpers::min_half_rows(k))
}

/// An iceoryx2 request of the tlpm service.
type Request = iceoryx2::active_request::ActiveRequest<ipc::Service, [f64], RequestHeader, [f64], ResponseHeader>;

/// A response payload of `len` values loaned without clearing it first. Clearing (what
/// `loan_slice` does) writes every value once more before the kernel writes it: for a
/// 4096-pose IK answer that was 229 KB of extra stores. The in-place round trip fell from
/// 89–125 µs to 85–89 µs without it, and to 81–83 µs with the client's request loaned the
/// same way (`docs/performance.md`, "Through the server").
///
/// The payload then holds what an earlier response left in that shared memory, so whoever
/// sends it must write every value first: [`respond`] does (each kernel writes its whole
/// output, `tlpm_core::ops`'s test `kernels_write_every_output_value`; INFO copies its
/// payload; a refused request gets an empty payload; a length it cannot serve gets NaNs).
#[allow(unsafe_code)]
fn loan_uncleared(req: &Request, len: usize) -> Result<ResponseMut, iceoryx2::port::LoanError> {
    let response = req.loan_slice_uninit(len)?;
    // SAFETY: the payload lies in the server's shared-memory data segment, whose bytes are
    // initialised: the OS hands the mapping out zeroed, and afterwards only whole `f64`s of
    // earlier responses are written there (no padding, and every bit pattern is a valid `f64`).
    // The loan gives this thread the only access until it is sent.
    Ok(unsafe { response.assume_init() })
}

/// A loaned response: header and `f64` payload.
type ResponseMut = iceoryx2::response_mut::ResponseMut<ipc::Service, [f64], ResponseHeader>;

/// Requests taken from the port, each with its client's turn: a client's `k`-th pending
/// request has turn `k` (clients told apart by wake id). Answering in turn order gives each
/// client one answer per round and keeps its own requests in order; within a round, requests
/// of at most [`SMALL_ROWS`] rows go before larger ones.
#[derive(Default)]
struct Pending {
    /// (turn, arrival, request).
    requests: Vec<(usize, usize, Request)>,
    turns: Vec<(u64, usize)>,
    left: Vec<(u64, usize)>,
}

impl Pending {
    /// Room for `n` pending requests and as many clients, so that the loop never grows it.
    fn with_capacity(n: usize) -> Pending {
        Pending { requests: Vec::with_capacity(n), turns: Vec::with_capacity(n), left: Vec::with_capacity(n) }
    }

    fn push(&mut self, r: Request) {
        let id = r.user_header().wake_id;
        let turn = match self.turns.iter_mut().find(|(w, _)| *w == id) {
            Some((_, n)) => {
                *n += 1;
                *n - 1
            }
            None => {
                self.turns.push((id, 1));
                0
            }
        };
        let arrival = self.requests.len();
        self.requests.push((turn, arrival, r));
    }

    /// Removes and returns a request of at most `rows` rows from a client other than
    /// `not_of`, if one is in hand.
    fn take_small(&mut self, rows: usize, not_of: u64) -> Option<Request> {
        let at = self.requests.iter().position(|(_, _, r)| {
            let h = r.user_header();
            h.wake_id != not_of && (h.count as usize) <= rows
        })?;
        let (_, _, r) = self.requests.remove(at);
        let id = r.user_header().wake_id;
        if let Some((_, n)) = self.turns.iter_mut().find(|(w, _)| *w == id) {
            *n -= 1;
        }
        Some(r)
    }

    /// Whether every request in hand is one client's.
    fn one_client(&self) -> bool {
        let mut ids = self.requests.iter().map(|(_, _, r)| r.user_header().wake_id);
        let first = ids.next();
        ids.all(|id| Some(id) == first)
    }

    /// The requests in turn order, each with the number of other clients' requests behind it;
    /// empties the set.
    fn drain_in_turns(&mut self) -> impl Iterator<Item = (Request, usize)> + '_ {
        // Turn, then small before large, then arrival (unstable: a stable sort allocates).
        // Small first: a small request taken in the same turn as another client's large batch
        // would otherwise wait for the whole batch, out of reach of the between-range answers
        // (`Serving::serve_small` sees only what arrives later). Two clients calling back to
        // back fell into that step together: 4 small calls answered in a second, 0 between
        // ranges.
        self.requests
            .sort_unstable_by_key(|(turn, arrival, r)| (*turn, r.user_header().count as usize > SMALL_ROWS, *arrival));
        let mut behind = self.requests.len();
        // The counts per client move to `left` (counted down as its requests are answered);
        // `turns` starts empty for the next set.
        self.left.clear();
        self.left.append(&mut self.turns);
        let turns = &mut self.left;
        self.requests.drain(..).map(move |(_, _, r)| {
            behind -= 1;
            let others = others_behind(turns, behind, r.user_header().wake_id);
            (r, others)
        })
    }
}

/// Of the `behind` requests still to be answered after one of client `id`, how many are other
/// clients': `left` holds each client's count of requests not yet answered (this one
/// included), and this one is counted off.
fn others_behind(left: &mut [(u64, usize)], behind: usize, id: u64) -> usize {
    let own = left.iter_mut().find(|(w, _)| *w == id).map_or(0, |(_, n)| {
        *n -= 1;
        *n
    });
    behind - own
}

/// The dead-node cleanup, every `every` on its own thread (not at all for zero) until the
/// returned sender is dropped. (On a thread of its own: with a few hundred nodes on the machine
/// one pass takes milliseconds, which the serving thread must not spend inside a periodic
/// client's window.) The counter counts the passes that removed something (the serving thread then
/// forgets its cached wake-up keys: a removed client's key may be handed out again).
/// Logs the removal of segments that killed processes left half-created.
fn log_unfinished(n: usize) {
    if n > 0 {
        tracing::warn!(removed = n, "removed empty shared-memory segments left half-created by killed processes");
    }
}

fn spawn_cleanup(every: Duration) -> (mpsc::Sender<()>, Arc<AtomicU64>) {
    let (tx, rx) = mpsc::channel::<()>();
    let removals = Arc::new(AtomicU64::new(0));
    let counter = removals.clone();
    if every.is_zero() {
        return (tx, removals);
    }
    let spawned = std::thread::Builder::new().name("tlpm-cleanup".into()).spawn(move || {
        while let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(every) {
            let cleaned = cleanup_dead_nodes();
            log_unfinished(cleaned.segments);
            if cleaned.nodes > 0 {
                counter.fetch_add(1, Ordering::Release);
                tracing::info!(removed = cleaned.nodes, "removed resources of dead nodes");
            }
        }
    });
    if let Err(e) = spawned {
        tracing::warn!("cannot start the cleanup thread ({e}): slots of killed clients stay taken");
    }
    (tx, removals)
}

/// The server's port on the tlpm service.
type Port = iceoryx2::port::server::Server<ipc::Service, [f64], RequestHeader, [f64], ResponseHeader>;
/// The tlpm service.
type Service = tlpm_wire::ServiceFactory;

/// Serves `g` until SIGINT/SIGTERM. Calls `on_ready` once the service is up.
///
/// The calling thread serves; [`ServerParams::threads`] less one [`Helpers`] take halves of
/// large batches (`helpers`), small requests never leave the serving thread.
pub fn run(g: &Geometry, params: &ServerParams, on_ready: impl FnOnce()) -> Result<(), ServerError> {
    serve_turns(g, params, on_ready, |turn| while turn() {})
}

/// [`run`] with the loop in the caller's hands: sets the service up, calls `on_ready`, then
/// calls `turns` with a function that serves one turn of the loop (answers what is pending, or
/// polls, sleeps or blocks once) and returns `false` once a termination request has come and
/// the queue is served. A test drives the loop this way to count what one turn allocates.
#[doc(hidden)]
pub fn serve_turns(
    g: &Geometry,
    params: &ServerParams,
    on_ready: impl FnOnce(),
    turns: impl FnOnce(&mut dyn FnMut() -> bool),
) -> Result<(), ServerError> {
    quiet_ipc_log(LogLevel::Error);
    let cleaned = cleanup_dead_nodes();
    log_unfinished(cleaned.segments);
    if cleaned.nodes > 0 {
        tracing::info!(cleaned = cleaned.nodes, "removed stale resources of dead nodes");
    }
    check_service_name(&params.service).map_err(ServerError::BadName)?;
    let node_name = NodeName::new(&server_node_name(&params.service)).map_err(ipc("node name"))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(ipc("create node"))?;
    let (service, port) = open_service(&node, params)?;
    let events = Events::open(&node, params)?;
    // iceoryx2 installs its SIGINT/SIGTERM handler lazily, on the first termination check:
    // make that check now, so that a signal right after the ready line is handled, not fatal.
    if node.wait(Duration::ZERO).is_err() {
        return Ok(());
    }
    // Periodic windows need a precise timer: the default timer slack (50 µs) would add to
    // every late wake-up. Only this (serving) thread's slack changes.
    if !params.lead.is_zero() && nix::sys::prctl::set_timerslack(1).is_err() {
        tracing::warn!("cannot set the timer slack: periodic wake-ups will be late by up to 50 µs more");
    }
    // Before the renice: a thread inherits its creator's nice value, and the cleanup runs at
    // normal priority.
    let (_cleanup, removals) = spawn_cleanup(params.cleanup_every);
    // Before the renice too: a helper polls on a caller's core while it is warm, and at nice
    // -10 it would take that core from the caller (the caller's own copy-in slowed so).
    // They stay warm as long as the serving thread polls after traffic.
    let helpers = Helpers::start(params.threads.saturating_sub(1), params.spin)
        .map_err(|e| ServerError::Threads(std::sync::Arc::new(e)))?;
    if params.nice != 0 {
        raise_priority(params.nice);
    }
    on_ready();
    let ports = Ports { node: &node, service: &service, port: &port, events: &events };
    let mut serving = Serving::new(g, params, ports, &helpers, &removals);
    turns(&mut || serving.turn());
    tracing::info!("termination requested: stopping");
    Ok(())
}

/// Opens (or creates) the request-response service and its server port; refuses a service
/// that already has a live server.
fn open_service(node: &Node<ipc::Service>, params: &ServerParams) -> Result<(Service, Port), ServerError> {
    let sname = ServiceName::new(&service_name(&params.service)).map_err(ipc("service name"))?;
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
        return Err(ServerError::AlreadyServed { service: params.service.clone() });
    }
    // A response that cannot be delivered (a client that never reads) is dropped instead of
    // stalling the server; each request has its own one-response buffer, so a client that does
    // read never loses one.
    let port = service
        .server_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .initial_max_slice_len(4096 * 42)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(ipc("create server port"))?;
    Ok((service, port))
}

/// The iceoryx2 objects one serving loop uses.
struct Ports<'a> {
    node: &'a Node<ipc::Service>,
    service: &'a Service,
    port: &'a Port,
    events: &'a Events,
}

/// The serving loop's state: what it serves with, and what it has learned.
struct Serving<'a> {
    g: &'a Geometry,
    fp: u64,
    params: &'a ServerParams,
    ports: Ports<'a>,
    helpers: &'a Helpers,
    /// Passes of the cleanup thread that removed something.
    removals: &'a AtomicU64,
    removals_seen: u64,
    wake: Wake,
    scratch: Scratch,
    stats: Stats,
    schedule: Schedule,
    pending: Pending,
    /// How late the latest precise sleeps woke ([`Serving::adapt_lead`]).
    recent_late: crate::stats::Histogram,
    /// Takes the requests that arrive while `pending`'s are answered.
    spare: Pending,
    /// The scratch of the small requests answered between the ranges of a large one.
    small_scratch: Scratch,
    /// Most requests that can be pending at once.
    most: usize,
    last_busy: Instant,
    /// How long to poll after the latest request.
    spin: Duration,
    affinity: Affinity,
    /// The CPU the latest request was sent from, if known.
    last_cpu: Option<usize>,
    spins: u32,
    /// Set on SIGINT/SIGTERM: the loop serves what is queued once more, then ends.
    stop: bool,
}

impl<'a> Serving<'a> {
    fn new(
        g: &'a Geometry,
        params: &'a ServerParams,
        ports: Ports<'a>,
        helpers: &'a Helpers,
        removals: &'a AtomicU64,
    ) -> Serving<'a> {
        let most = params.max_clients * params.max_in_flight;
        Serving {
            g,
            fp: g.fingerprint(),
            params,
            ports,
            helpers,
            removals,
            removals_seen: 0,
            wake: Wake::default(),
            scratch: Scratch::default(),
            stats: Stats::new(),
            schedule: Schedule::new(params.lead),
            pending: Pending::with_capacity(most),
            spare: Pending::with_capacity(most),
            recent_late: crate::stats::Histogram::default(),
            small_scratch: Scratch::default(),
            most,
            last_busy: Instant::now(),
            spin: params.spin,
            affinity: Affinity::new(),
            last_cpu: None,
            spins: 0,
            stop: false,
        }
    }

    /// One turn: answers every pending request, or (with none) polls, sleeps or blocks once.
    /// Returns `false` once a termination request has come and nothing is pending.
    fn turn(&mut self) -> bool {
        self.receive();
        if !self.pending.requests.is_empty() {
            self.answer();
            return true;
        }
        if self.stop {
            return false;
        }
        self.housekeeping();
        self.idle();
        true
    }

    /// Takes every pending request first, to answer them one client after another (round
    /// robin, each client's own requests in order): iceoryx2 hands out requests connection by
    /// connection, which would let one client's queue go ahead of the others'.
    fn receive(&mut self) {
        loop {
            match self.ports.port.receive() {
                Ok(Some(r)) => self.pending.push(r),
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("receive failed: {e:?}");
                    break;
                }
            }
            // One client alone needs no round robin: answer at once (a further `receive`
            // costs ≈ 150 ns of a 2.2 µs round trip).
            if self.pending.requests.len() >= self.most || self.ports.service.dynamic_config().number_of_clients() <= 1
            {
                break;
            }
        }
    }

    /// Answers the pending requests in turn order.
    fn answer(&mut self) {
        let now = Instant::now();
        let mut all_on_time = true;
        let one_client = self.pending.one_client();
        // The requests in hand are answered from `pending`; `self.pending` (the spare, empty)
        // takes what arrives meanwhile (between the ranges of a large batch).
        let spare = std::mem::take(&mut self.spare);
        let mut pending = std::mem::replace(&mut self.pending, spare);
        for (req, others_behind) in pending.drain_in_turns() {
            all_on_time &= self.answer_one(req, others_behind, now, one_client);
        }
        // What arrived meanwhile goes first next turn; `pending`, empty, is the spare again.
        let mut arrived = std::mem::replace(&mut self.pending, pending);
        for (_, _, r) in arrived.requests.drain(..) {
            self.pending.push(r);
        }
        arrived.turns.clear();
        self.spare = arrived;
        self.last_busy = Instant::now();
        // A periodic client's next request is a period away: after its burst, spin only long
        // enough for the rest of the burst (unless it came early: catching up, its next
        // requests come back to back).
        self.spin = if all_on_time { self.params.spin.min(BURST_SPIN) } else { self.params.spin };
    }

    /// Answers one request received at `now` (with `others_behind` requests of other clients
    /// still to answer after it); returns whether it came on time from a periodic client.
    fn answer_one(&mut self, req: Request, others_behind: usize, now: Instant, one_client: bool) -> bool {
        let h = *req.user_header();
        self.last_cpu = (h.cpu > 0).then(|| h.cpu as usize - 1);
        // Only calls that take a short while have a rhythm worth a window: a bulk caller's
        // batches recur too (every 7 ms for 65 536 IK rows back to back), and scheduled windows
        // for it would keep the serving thread off its CPU and polling for nothing.
        let heard = match Op::from_u32(h.op) {
            Some(op) if op.service_time(h.count as usize) <= SCHEDULED_WORK => {
                self.schedule.request(h.wake_id, now, h.cpu)
            }
            _ => Heard { on_time: false, learned: None },
        };
        if let Some(period) = heard.learned {
            tracing::info!(
                "periodic client learned: period {} µs, calls from CPU {}, {} periodic clients",
                period.as_micros(),
                h.cpu as i64 - 1,
                self.schedule.periodic_clients()
            );
        }
        let t0 = Instant::now();
        let payload: &[f64] = req.payload();
        let (verdict, out_len) = plan(&h, payload.len(), self.fp);
        // A batch that will be split, from the only client with requests in hand: off that
        // client's CPU, so that the helper (kept off this thread's CPU) runs there, on the core
        // the client yields while it waits.
        if one_client && h.cpu > 0 && !self.helpers.is_empty() && splits(verdict, h.count as usize) {
            self.affinity.avoid(Some(h.cpu as usize - 1));
        }
        let count = if verdict.is_ok() { h.count as usize } else { 0 };
        let response = match loan_uncleared(&req, out_len) {
            Ok(r) => Some(r),
            Err(e) => {
                tracing::warn!("cannot loan a response of {out_len} values: {e:?}");
                req.loan_slice(0).ok()
            }
        };
        let Some(mut response) = response else { return heard.on_time };
        // A large batch is answered a range at a time, and between the ranges other clients'
        // small requests are answered at once (a controller's call waits for one range, not
        // for the whole batch). A small request answered there uses the other scratch.
        let (g, fp, helpers) = (self.g, self.fp, self.helpers);
        let mut header = if h.count as usize <= SMALL_ROWS {
            respond(g, fp, &h, verdict, payload, response.payload_mut(), &mut self.small_scratch, helpers)
        } else {
            // (Taken out for the call: `between` borrows the rest of `self`.)
            let mut scratch = std::mem::take(&mut self.scratch);
            let between = &mut || self.serve_small(h.wake_id);
            let header =
                respond_in_ranges(g, fp, &h, verdict, payload, response.payload_mut(), &mut scratch, helpers, between);
            self.scratch = scratch;
            header
        };
        // Other clients' requests still waiting behind this one: a hint for the client's next
        // wait (its own, streamed with two in flight, are not counted: it will collect them
        // next and should not block for them).
        header.queued = others_behind as u32;
        *response.user_header_mut() = header;
        match response.send() {
            Ok(_) => {
                if h.wake_id != 0 {
                    self.wake.notify(&self.ports.events.notifier, h.wake_id);
                }
            }
            Err(e) => tracing::warn!("send failed: {e:?}"),
        }
        self.stats.record(count, t0.elapsed());
        heard.on_time
    }

    /// Adapts how early the server wakes before a periodic window to how late its precise
    /// sleeps wake: every [`LEAD_WINDOW`] wake-ups, the lead becomes their 99th percentile plus
    /// [`LEAD_MARGIN`], never below [`ServerParams::lead`] and never above
    /// [`ServerParams::max_lead`] (equal: a fixed lead). (A fixed lead
    /// either wastes CPU polling early, or, on a VM whose wake-ups are late by hundreds of µs
    /// now and then, opens the window after the request came.)
    fn adapt_lead(&mut self, late: Duration) {
        self.recent_late.record(late.as_nanos() as u64);
        if self.recent_late.count() < LEAD_WINDOW {
            return;
        }
        let p99 = Duration::from_nanos(self.recent_late.quantile(0.99));
        self.recent_late.clear();
        let lead = (p99 + LEAD_MARGIN).clamp(self.params.lead, self.params.max_lead.max(self.params.lead));
        if lead != self.schedule.lead {
            tracing::debug!(lead_us = lead.as_micros() as u64, "periodic lead adapted");
            self.schedule.lead = lead;
        }
    }

    /// Between the ranges of a large batch of client `big`: takes what has arrived and answers
    /// at once every request of at most [`SMALL_ROWS`] rows from the other clients (the rest
    /// waits for the next turn).
    fn serve_small(&mut self, big: u64) {
        self.receive();
        while let Some(r) = self.pending.take_small(SMALL_ROWS, big) {
            self.answer_one(r, 0, Instant::now(), false);
            self.stats.answered_between();
        }
    }

    /// The stats line when it is due; forgets cached wake-up keys after the cleanup thread
    /// removed dead clients' ports (a removed client's key may be handed out again).
    fn housekeeping(&mut self) {
        if self.params.stats_every > Duration::ZERO && self.stats.since.elapsed() >= self.params.stats_every {
            self.stats.report(self.schedule.periodic_clients(), self.helpers.take_counts());
        }
        let seen = self.removals.load(Ordering::Acquire);
        if seen != self.removals_seen || self.wake.len() > 4 * self.params.max_clients {
            self.removals_seen = seen;
            self.wake.forget_all();
        }
    }

    /// With nothing pending: polls, sleeps until a periodic window, or blocks once.
    fn idle(&mut self) {
        let now = Instant::now();
        let quiet = now - self.last_busy;
        let plan = if quiet < self.spin { Plan::Spin } else { self.schedule.plan(now) };
        if self.schedule.take_forgotten() > 0 {
            tracing::info!("periodic client forgotten: {} periodic clients", self.schedule.periodic_clients());
        }
        let node = self.ports.node;
        match plan {
            Plan::Spin => {
                // Right after traffic: keep polling (a blocked wake-up costs 100 µs and more on
                // a VM). Clients' notifications pile up unread meanwhile, which keeps their
                // `notify` cheap. After the first 20 µs, poll with `yield_now`: when the
                // scheduler has put a client on this core, the client runs at once instead of
                // waiting for the end of the spin.
                if quiet < Duration::from_micros(20) {
                    std::hint::spin_loop();
                } else {
                    std::thread::yield_now();
                }
                self.spins = self.spins.wrapping_add(1);
                // `Node::wait` is a syscall: look for a termination request only now and then.
                self.stop = self.spins.is_multiple_of(1024) && node.wait(Duration::ZERO).is_err();
            }
            Plan::PollUntil(_) => {
                // In a periodic client's window: spin without yielding. (Measured on the 2-core
                // VM at 1 kHz: polling with `yield_now` here kept the median round trip at
                // 85 µs, as if the server slept; pure spinning brought it to 6–10 µs.)
                self.affinity.avoid(self.schedule.avoid_cpu());
                std::hint::spin_loop();
                self.spins = self.spins.wrapping_add(1);
                self.stop = self.spins.is_multiple_of(4096) && node.wait(Duration::ZERO).is_err();
            }
            Plan::SleepUntil(t) if t.saturating_duration_since(now) < PRECISE_SLEEP => {
                // A periodic client's window opens soon: sleep on the precise timer. (The
                // WaitSet's timeout counts whole milliseconds.) A request that comes meanwhile
                // waits at most this long. Off the CPU of the client of that window: woken there
                // it would wait behind the polling server.
                self.affinity.avoid(self.schedule.avoid_cpu());
                std::thread::sleep(t.saturating_duration_since(now));
                let late = Instant::now().saturating_duration_since(t);
                self.stats.woke_late(late);
                self.adapt_lead(late);
                self.stop = node.wait(Duration::ZERO).is_err();
            }
            Plan::SleepUntil(_) | Plan::Block => {
                if plan == Plan::Block {
                    // Blocked off the CPU of the client served last: woken by its next call on
                    // that client's CPU, the serving thread would wait behind the client (on the
                    // 2-core VM a call after 1.5–7.5 ms of quiet took 276–340 µs so, 112–149 µs
                    // with server and client on CPUs of their own).
                    self.affinity.avoid(self.last_cpu);
                }
                self.block(plan, now);
            }
        }
    }

    /// Idle: consumes the notifications, looks once more (a request sent before its
    /// notification was consumed), then blocks until a client notifies, a periodic window
    /// (less the precise sleep), or `max_block`.
    fn block(&mut self, plan: Plan, now: Instant) {
        let _ = self.ports.events.listener.try_wait(|_| {});
        if self.ports.port.has_requests().unwrap_or(true) {
            return;
        }
        let mut timeout = self.params.max_block;
        if let Plan::SleepUntil(t) = plan {
            timeout = timeout.min(t.saturating_duration_since(now).saturating_sub(PRECISE_SLEEP));
            // Whole milliseconds, rounded down (the WaitSet rounds up).
            timeout = Duration::from_millis(timeout.as_millis() as u64);
        }
        let timeout = timeout.max(Duration::from_micros(100));
        // On the request listener itself, not a WaitSet: a WaitSet's wait allocates two
        // vectors each time (iceoryx2 0.10), which the serving loop must not.
        if let Err(e) = self.ports.events.listener.timed_wait(|_| {}, timeout) {
            // (A signal interrupts the wait; the termination check below sees it.)
            tracing::debug!("request listener: {e:?}");
        }
        self.stop = self.ports.node.wait(Duration::ZERO).is_err();
    }
}

#[cfg(test)]
mod tests {
    use super::others_behind;

    /// The queued hint counts only other clients' requests: a client streaming its own
    /// requests is not told to block for them.
    #[test]
    fn the_queued_hint_counts_only_other_clients_requests() {
        // Answered in turn order: client 7's two requests, client 9's one, then 7's third.
        let order = [7u64, 9, 7, 7];
        let mut left = vec![(7u64, 3usize), (9, 1)];
        let hints: Vec<usize> =
            order.iter().enumerate().map(|(k, &id)| others_behind(&mut left, order.len() - k - 1, id)).collect();
        assert_eq!(hints, [1, 2, 0, 0]);
        assert!(left.iter().all(|&(_, n)| n == 0), "{left:?}");
        // One client alone never hears of queued requests.
        let mut left = vec![(3u64, 4usize)];
        let hints: Vec<usize> = (0..4).map(|k| others_behind(&mut left, 3 - k, 3)).collect();
        assert_eq!(hints, [0, 0, 0, 0]);
    }
}
