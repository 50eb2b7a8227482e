//! The service loop: one geometry on `tlpm/<name>`, spin then block, dead-node cleanup,
//! refusal of a second server, SIGINT/SIGTERM.

use crate::events::{Events, Wake};
use crate::helpers::Helpers;
use crate::params::{ServerError, ServerParams, ipc};
use crate::request::{plan, respond};
use crate::schedule::{Plan, Schedule};
use crate::stats::Stats;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tlpm_core::Geometry;
use tlpm_core::ops::Scratch;
use tlpm_wire::names::{check_service_name, server_node_name, service_name};
use tlpm_wire::nodes::{cleanup_dead_nodes, quiet_ipc_log};
use tlpm_wire::{RequestHeader, ResponseHeader};

/// How often the server removes the resources of dead nodes (on a thread of its own: with a
/// few hundred nodes on the machine one pass takes milliseconds, which the serving thread
/// must not spend inside a periodic client's window).
pub const CLEANUP_EVERY: Duration = Duration::from_secs(1);

/// How long the server polls after a burst of periodic clients only (their next request is a
/// period away; this covers the rest of a burst, such as an IK followed by a tracking FK).
pub const BURST_SPIN: Duration = Duration::from_micros(50);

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
/// request has turn `k` (clients told apart by wake id). Answering in turn order (a stable
/// sort) gives each client one answer per round and keeps its own requests in order.
#[derive(Default)]
struct Pending {
    requests: Vec<(usize, Request)>,
    turns: Vec<(u64, usize)>,
    left: Vec<(u64, usize)>,
}

impl Pending {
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
        self.requests.push((turn, r));
    }

    /// Whether every request in hand is one client's.
    fn one_client(&self) -> bool {
        let mut ids = self.requests.iter().map(|(_, r)| r.user_header().wake_id);
        let first = ids.next();
        ids.all(|id| Some(id) == first)
    }

    /// The requests in turn order, each with the number of other clients' requests behind it;
    /// empties the set.
    fn drain_in_turns(&mut self) -> impl Iterator<Item = (Request, usize)> + '_ {
        self.requests.sort_by_key(|(turn, _)| *turn);
        let mut behind = self.requests.len();
        // The counts per client move to `left` (counted down as its requests are answered);
        // `turns` starts empty for the next set.
        self.left.clear();
        self.left.append(&mut self.turns);
        let turns = &mut self.left;
        self.requests.drain(..).map(move |(_, r)| {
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

/// The dead-node cleanup, every [`CLEANUP_EVERY`] on its own thread until the returned sender
/// is dropped. The counter counts the passes that removed something (the serving thread then
/// forgets its cached wake-up keys: a removed client's key may be handed out again).
fn spawn_cleanup() -> (mpsc::Sender<()>, Arc<AtomicU64>) {
    let (tx, rx) = mpsc::channel::<()>();
    let removals = Arc::new(AtomicU64::new(0));
    let counter = removals.clone();
    let spawned = std::thread::Builder::new().name("tlpm-cleanup".into()).spawn(move || {
        while let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(CLEANUP_EVERY) {
            let n = cleanup_dead_nodes();
            if n > 0 {
                counter.fetch_add(1, Ordering::Release);
                tracing::info!(removed = n, "removed resources of dead nodes");
            }
        }
    });
    if let Err(e) = spawned {
        tracing::warn!("cannot start the cleanup thread ({e}): slots of killed clients stay taken");
    }
    (tx, removals)
}

/// Serves `g` until SIGINT/SIGTERM. Calls `on_ready` once the service is up.
///
/// The calling thread serves; [`ServerParams::threads`] less one [`Helpers`] take halves of
/// large batches (`helpers`), small requests never leave the serving thread.
pub fn run(g: &Geometry, params: &ServerParams, on_ready: impl FnOnce()) -> Result<(), ServerError> {
    quiet_ipc_log(LogLevel::Error);
    let cleaned = cleanup_dead_nodes();
    if cleaned > 0 {
        tracing::info!(cleaned, "removed stale resources of dead nodes");
    }
    check_service_name(&params.service).map_err(ServerError::BadName)?;
    let node_name = NodeName::new(&server_node_name(&params.service)).map_err(ipc("node name"))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(ipc("create node"))?;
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
    // Periodic windows need a precise timer: the default timer slack (50 µs) would add to
    // every late wake-up. Only this (serving) thread's slack changes.
    if !params.lead.is_zero() && nix::sys::prctl::set_timerslack(1).is_err() {
        tracing::warn!("cannot set the timer slack: periodic wake-ups will be late by up to 50 µs more");
    }
    // Before the renice: a thread inherits its creator's nice value, and the cleanup runs at
    // normal priority.
    let (_cleanup, removals) = spawn_cleanup();
    // Before the renice too: a helper polls on a caller's core while it is warm, and at nice
    // -10 it would take that core from the caller (the caller's own copy-in slowed so).
    // They stay warm as long as the serving thread polls after traffic.
    let helpers = Helpers::start(params.threads.saturating_sub(1), params.spin)
        .map_err(|e| ServerError::Threads(e.to_string()))?;
    if params.nice != 0 {
        raise_priority(params.nice);
    }
    on_ready();
    let mut scratch = Scratch::default();
    let mut stats = Stats::new();
    let mut schedule = Schedule::new(params.lead);
    let mut pending = Pending::default();
    let most = params.max_clients * params.max_in_flight;
    let mut last_busy = Instant::now();
    let mut spin = params.spin;
    let mut removals_seen = 0;
    let mut affinity = Affinity::new();
    let mut spins = 0u32;
    // Set on SIGINT/SIGTERM: the loop serves what is queued once more, then ends.
    let mut stop = false;
    loop {
        // Take every pending request first, then answer them one client after another
        // (round robin, each client's own requests in order): iceoryx2 hands out requests
        // connection by connection, which would let one client's queue go ahead of the others'.
        loop {
            match server.receive() {
                Ok(Some(r)) => pending.push(r),
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("receive failed: {e:?}");
                    break;
                }
            }
            // One client alone needs no round robin: answer at once (a further `receive`
            // costs ≈ 150 ns of a 2.2 µs round trip).
            if pending.requests.len() >= most || service.dynamic_config().number_of_clients() <= 1 {
                break;
            }
        }
        if !pending.requests.is_empty() {
            let now = Instant::now();
            let mut all_on_time = true;
            let one_client = pending.one_client();
            for (req, others_behind) in pending.drain_in_turns() {
                let h = *req.user_header();
                let heard = schedule.request(h.wake_id, now, h.cpu);
                all_on_time &= heard.on_time;
                if let Some(period) = heard.learned {
                    tracing::info!(
                        "periodic client learned: period {} µs, calls from CPU {}, {} periodic clients",
                        period.as_micros(),
                        h.cpu as i64 - 1,
                        schedule.periodic_clients()
                    );
                }
                let t0 = Instant::now();
                let payload: &[f64] = req.payload();
                let (verdict, out_len) = plan(&h, payload.len(), fp);
                // A batch that will be split, from the only client with requests in hand: off
                // that client's CPU, so that the helper (kept off this thread's CPU) runs there,
                // on the core the client yields while it waits.
                if one_client && h.cpu > 0 && !helpers.is_empty() && splits(verdict, h.count as usize) {
                    affinity.avoid(Some(h.cpu as usize - 1));
                }
                let count = if verdict.is_ok() { h.count as usize } else { 0 };
                let response = match loan_uncleared(&req, out_len) {
                    Ok(r) => Some(r),
                    Err(e) => {
                        tracing::warn!("cannot loan a response of {out_len} values: {e:?}");
                        req.loan_slice(0).ok()
                    }
                };
                let Some(mut response) = response else { continue };
                let mut header = respond(g, fp, &h, verdict, payload, response.payload_mut(), &mut scratch, &helpers);
                // Other clients' requests still waiting behind this one: a hint for the client's
                // next wait (its own, streamed with two in flight, are not counted: it will
                // collect them next and should not block for them).
                header.queued = others_behind as u32;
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
            last_busy = Instant::now();
            // A periodic client's next request is a period away: after its burst, spin only
            // long enough for the rest of the burst (unless it came early: catching up, its
            // next requests come back to back).
            spin = if all_on_time { params.spin.min(BURST_SPIN) } else { params.spin };
            continue;
        }
        if stop {
            break;
        }
        if params.stats_every > Duration::ZERO && stats.since.elapsed() >= params.stats_every {
            stats.report(schedule.periodic_clients(), helpers.take_counts());
        }
        // Dead clients' ports (a client killed mid-request) are removed by the cleanup thread,
        // which frees their slots; their cached wake-up keys go with them.
        let seen = removals.load(Ordering::Acquire);
        if seen != removals_seen || wake.len() > 4 * params.max_clients {
            removals_seen = seen;
            wake.forget_all();
        }
        let now = Instant::now();
        let quiet = now - last_busy;
        let plan = if quiet < spin { Plan::Spin } else { schedule.plan(now) };
        let forgotten = schedule.take_forgotten();
        if forgotten > 0 {
            tracing::info!("periodic client forgotten: {} periodic clients", schedule.periodic_clients());
        }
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
                spins = spins.wrapping_add(1);
                // `Node::wait` is a syscall: look for a termination request only now and then.
                stop = spins.is_multiple_of(1024) && node.wait(Duration::ZERO).is_err();
            }
            Plan::PollUntil(_) => {
                // In a periodic client's window: spin without yielding. (Measured on the 2-core
                // VM at 1 kHz: polling with `yield_now` here kept the median round trip at
                // 85 µs, as if the server slept; pure spinning brought it to 6–10 µs.)
                affinity.avoid(schedule.avoid_cpu());
                std::hint::spin_loop();
                spins = spins.wrapping_add(1);
                stop = spins.is_multiple_of(4096) && node.wait(Duration::ZERO).is_err();
            }
            Plan::SleepUntil(t) if t.saturating_duration_since(now) < PRECISE_SLEEP => {
                // A periodic client's window opens soon: sleep on the precise timer. (The
                // WaitSet's timeout counts whole milliseconds.) A request that comes meanwhile
                // waits at most this long. Off the CPU of the client of that window: woken there
                // it would wait behind the polling server.
                affinity.avoid(schedule.avoid_cpu());
                std::thread::sleep(t.saturating_duration_since(now));
                stats.woke_late(Instant::now().saturating_duration_since(t));
                stop = node.wait(Duration::ZERO).is_err();
            }
            Plan::SleepUntil(_) | Plan::Block => {
                if plan == Plan::Block {
                    affinity.avoid(None);
                }
                // Idle: consume the notifications, look once more (a request sent before its
                // notification was consumed), then block until a client notifies, a periodic
                // window (less the precise sleep), or `max_block`.
                let _ = events.listener.try_wait(|_| {});
                if !server.has_requests().unwrap_or(true) {
                    let mut timeout = params.max_block;
                    if let Plan::SleepUntil(t) = plan {
                        timeout = timeout.min(t.saturating_duration_since(now).saturating_sub(PRECISE_SLEEP));
                        // Whole milliseconds, rounded down (the WaitSet rounds up).
                        timeout = Duration::from_millis(timeout.as_millis() as u64);
                    }
                    let timeout = timeout.max(Duration::from_micros(100));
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
        }
    }
    tracing::info!("termination requested: stopping");
    Ok(())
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
