//! `tlpm bench`: IK round trips through the server next to three baselines measured in the same
//! run: a raw iceoryx2 request-response echo of the same bytes, a Unix-socket echo of the same
//! bytes, and the in-process batch kernel (the echoes live in `baselines.rs`).

mod baselines;

use crate::stats::Percentiles;
use baselines::{raw_iceoryx2_after_idle_case, raw_iceoryx2_case, tcp_echo_case, unix_socket_case, zenoh_echo_case};
use faer::{MatMut, MatRef};
use std::time::{Duration, Instant};
use tlpm_client::{CallError, Client, ConnectError, Op, Transport};
use tlpm_core::sample::{pose_columns, sample_poses};
use tlpm_remote::RemoteCallError;

/// Why a benchmark run stopped.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A caller could not connect.
    #[error("a caller could not connect")]
    Connect(#[source] ConnectError),
    /// A call to the server failed.
    #[error("a call to the server failed")]
    Call(#[from] CallError),
    /// A call through the gateway failed.
    #[error("a call through the gateway failed")]
    RemoteCall(#[from] RemoteCallError),
    /// A baseline (the raw iceoryx2 or Unix-socket echo) could not run.
    #[error("{case} baseline: {detail}")]
    Baseline {
        /// Which baseline.
        case: &'static str,
        /// What failed.
        detail: String,
    },
}

impl From<BenchError> for crate::error::CliError {
    fn from(e: BenchError) -> Self {
        crate::error::CliError::Service(tlpm_client::report(&e))
    }
}

/// One measured case.
#[derive(Clone, Debug)]
pub struct Case {
    /// `server-ik` (typed call: copies in and out), `server-ik-in-place` (the zero-copy
    /// path), `server-ik-stream` (zero-copy batches with two in flight; its times are the
    /// intervals between answers), `server-ik-after-idle` (single poses after 1.5–7.5 ms of quiet, at random: the server is blocked
    /// on its WaitSet and the client's notification wakes it), `server-ik-periodic` (one call
    /// every `period_us`, as a controller calls), `server-ik-clients` (`clients` callers back
    /// to back at once), `raw-iceoryx2`, `raw-iceoryx2-periodic` (the periodic calls against an
    /// echo server that never sleeps: the machine's floor), `unix-socket`, `in-process-ik`;
    /// with `--remote`: `remote-ik` (through the gateway), `tcp-echo` (the same bytes over
    /// loopback TCP), `zenoh-echo` (the same bytes through a bare Zenoh queryable) and
    /// `remote-ik-periodic` (one pose every 10 ms through the gateway, `calls / 10` times).
    pub name: &'static str,
    /// Poses per request.
    pub batch: usize,
    /// Concurrent callers (1 for one caller).
    pub clients: usize,
    /// The callers' period in µs (0: back to back).
    pub period_us: u64,
    /// Round-trip percentiles in ns (over every call of every caller).
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Slowest.
    pub max_ns: u64,
    /// Aggregate poses per second: `batch / p50` for one back-to-back caller, else the poses
    /// answered over the wall time of the case.
    pub poses_per_s: f64,
    /// The server process's CPU time over the case, in % of one core (from `/proc`; absent
    /// for the baselines and when the server's process is not found).
    pub server_cpu_pct: Option<f64>,
    /// With several callers: the slowest caller's throughput over the fastest's.
    pub slowest_over_fastest: Option<f64>,
}

impl Case {
    fn from_times(name: &'static str, batch: usize, mut t: Vec<u64>) -> Case {
        let p = Percentiles::of(&mut t);
        Case {
            name,
            batch,
            clients: 1,
            period_us: 0,
            p50_ns: p.p50,
            p99_ns: p.p99,
            p999_ns: p.p999,
            max_ns: p.max,
            poses_per_s: batch as f64 / (p.p50.max(1) as f64 * 1e-9),
            server_cpu_pct: None,
            slowest_over_fastest: None,
        }
    }

    fn json(&self) -> String {
        let opt = |v: Option<f64>| v.map_or("null".to_string(), |x| format!("{x:.3}"));
        format!(
            "{{\"name\": \"{}\", \"batch\": {}, \"clients\": {}, \"period_us\": {}, \"p50_ns\": {}, \"p99_ns\": {}, \"p999_ns\": {}, \"max_ns\": {}, \"poses_per_s\": {:.1}, \"server_cpu_pct\": {}, \"slowest_over_fastest\": {}}}",
            self.name,
            self.batch,
            self.clients,
            self.period_us,
            self.p50_ns,
            self.p99_ns,
            self.p999_ns,
            self.max_ns,
            self.poses_per_s,
            opt(self.server_cpu_pct),
            opt(self.slowest_over_fastest)
        )
    }
}

/// CPU time of a process (all its threads) in ns, from `/proc/PID/task/*/schedstat`.
pub fn process_cpu_ns(pid: u32) -> Option<u64> {
    let mut total = 0;
    for task in std::fs::read_dir(format!("/proc/{pid}/task")).ok()? {
        let text = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        total += text.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total)
}

pub use tlpm_wire::nodes::server_pid;

/// Measures the server's CPU share over what `f` does.
struct CpuMeter {
    pid: Option<u32>,
    start: Option<(u64, Instant)>,
}

impl CpuMeter {
    fn start(pid: Option<u32>) -> CpuMeter {
        CpuMeter { pid, start: pid.and_then(process_cpu_ns).map(|ns| (ns, Instant::now())) }
    }

    /// % of one core since [`CpuMeter::start`].
    fn pct(&self) -> Option<f64> {
        let (ns0, t0) = self.start?;
        let ns = process_cpu_ns(self.pid?)?;
        Some((ns.saturating_sub(ns0)) as f64 / t0.elapsed().as_nanos().max(1) as f64 * 100.0)
    }
}

/// Single-pose IK calls every `period` (absolute deadlines, so the rhythm does not drift), as
/// a controller makes them: round trips from send to answer.
pub fn periodic_case(client: &mut Client, period: Duration, calls: usize) -> Result<Case, BenchError> {
    let pose = [10.0, -20.0, 30.0, 1.0, 0.0, 0.0, 0.0];
    let pid = server_pid(client.service_name());
    let mut meter = None;
    let times = periodic_times(
        period,
        50,
        calls,
        || meter = Some(CpuMeter::start(pid)),
        || client.call(Op::Ik, 1, &pose).map(|_| ()).map_err(BenchError::from),
    )?;
    let mut case = Case::from_times("server-ik-periodic", 1, times);
    case.period_us = period.as_micros() as u64;
    case.poses_per_s = 1.0 / period.as_secs_f64();
    case.server_cpu_pct = meter.and_then(|m| m.pct());
    Ok(case)
}

/// The round trips (ns) of `calls` calls made every `period` to absolute deadlines (so the
/// rhythm does not drift), after `warm` calls that let the server learn the rhythm;
/// `at_warm` runs once, just before the first timed call.
fn periodic_times(
    period: Duration,
    warm: usize,
    calls: usize,
    mut at_warm: impl FnMut(),
    mut call: impl FnMut() -> Result<(), BenchError>,
) -> Result<Vec<u64>, BenchError> {
    let mut times = Vec::with_capacity(calls);
    let start = Instant::now();
    for k in 0..warm + calls {
        let due = start + period * k as u32;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        if k == warm {
            at_warm();
        }
        let t0 = Instant::now();
        call()?;
        if k >= warm {
            times.push(t0.elapsed().as_nanos() as u64);
        }
    }
    Ok(times)
}

/// Rows of each bulk request in the loaded cases.
pub const BULK_ROWS: usize = 65_536;

/// IK batches of [`BULK_ROWS`] poses back to back on a connection of its own until `stop`;
/// returns the poses answered and the seconds taken.
fn bulk_caller(service: &str, stop: &std::sync::atomic::AtomicBool) -> Result<(f64, f64), BenchError> {
    let mut c = Client::connect(service).map_err(BenchError::Connect)?;
    let poses = pose_columns(&sample_poses(BULK_ROWS, 29, 120.0, 0.3));
    let t0 = Instant::now();
    let mut n = 0usize;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        c.call_in_place(Op::Ik, BULK_ROWS, |buf| buf.copy_from_slice(&poses), |out| std::hint::black_box(out[0]))?;
        n += BULK_ROWS;
    }
    Ok((n as f64, t0.elapsed().as_secs_f64()))
}

/// `server-ik-periodic-loaded`: the periodic single-pose caller of [`periodic_case`] while
/// another connection sends IK batches of [`BULK_ROWS`] poses back to back; with
/// `server-ik-bulk` (that bulk caller alone, for as long) and `server-ik-bulk-loaded` (its
/// throughput beside the periodic caller) in `poses_per_s`.
pub fn periodic_loaded_cases(client: &mut Client, period: Duration, calls: usize) -> Result<Vec<Case>, BenchError> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let service = client.service_name().to_string();
    let seconds = (period * calls as u32).as_secs_f64().max(0.5);
    let bulk = |stop: std::sync::Arc<AtomicBool>| {
        let service = service.clone();
        std::thread::spawn(move || bulk_caller(&service, &stop))
    };
    let joined = |h: std::thread::JoinHandle<Result<(f64, f64), BenchError>>| {
        h.join().map_err(|_| BenchError::Baseline { case: "bulk caller", detail: "panicked".into() })?
    };
    let rate_case = |name: &'static str, (n, secs): (f64, f64)| Case {
        poses_per_s: n / secs.max(1e-9),
        ..Case::from_times(name, BULK_ROWS, vec![(secs * 1e9) as u64])
    };
    // The bulk caller alone.
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let h = bulk(stop.clone());
    std::thread::sleep(Duration::from_secs_f64(seconds));
    stop.store(true, Ordering::Relaxed);
    let alone = rate_case("server-ik-bulk", joined(h)?);
    // Beside the periodic caller.
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let h = bulk(stop.clone());
    let periodic = periodic_case(client, period, calls);
    stop.store(true, Ordering::Relaxed);
    let loaded = rate_case("server-ik-bulk-loaded", joined(h)?);
    let mut periodic = periodic?;
    periodic.name = "server-ik-periodic-loaded";
    Ok(vec![periodic, alone, loaded])
}

/// `clients` callers back to back at once for `seconds`, each with its own connection.
pub fn concurrent_case(service: &str, clients: usize, batch: usize, seconds: f64) -> Result<Case, BenchError> {
    let pid = server_pid(service);
    let poses = pose_columns(&sample_poses(batch, 23, 120.0, 0.3));
    let barrier = std::sync::Arc::new(std::sync::Barrier::new(clients + 1));
    let handles: Vec<_> = (0..clients)
        .map(|_| {
            let (service, poses, barrier) = (service.to_string(), poses.clone(), barrier.clone());
            std::thread::spawn(move || -> Result<(Vec<u64>, f64), BenchError> {
                let c = Client::connect(&service);
                barrier.wait();
                let mut c = c.map_err(BenchError::Connect)?;
                let end = Instant::now() + Duration::from_secs_f64(seconds);
                let mut times = Vec::new();
                let t0 = Instant::now();
                while Instant::now() < end {
                    let t = Instant::now();
                    c.call(Op::Ik, batch, &poses)?;
                    times.push(t.elapsed().as_nanos() as u64);
                }
                let rate = (times.len() * batch) as f64 / t0.elapsed().as_secs_f64();
                Ok((times, rate))
            })
        })
        .collect();
    barrier.wait();
    let meter = CpuMeter::start(pid);
    let t0 = Instant::now();
    let mut all = Vec::new();
    let mut rates = Vec::new();
    for h in handles {
        let (t, r) = h.join().map_err(|_| BenchError::Baseline { case: "caller", detail: "panicked".into() })??;
        all.extend(t);
        rates.push(r);
    }
    let wall = t0.elapsed().as_secs_f64();
    let poses = (all.len() * batch) as f64;
    let mut case = Case::from_times("server-ik-clients", batch, all);
    case.clients = clients;
    case.poses_per_s = poses / wall;
    case.server_cpu_pct = meter.pct();
    let (lo, hi) = rates.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &r| (lo.min(r), hi.max(r)));
    case.slowest_over_fastest = Some(if hi > 0.0 { lo / hi } else { 0.0 });
    Ok(case)
}

/// Iterations per batch size (after a warm-up of a tenth as many).
fn iterations(batch: usize, scale: f64) -> usize {
    let base = match batch {
        0..=1 => 20_000,
        2..=64 => 10_000,
        65..=4096 => 1_000,
        _ => 100,
    };
    ((base as f64 * scale) as usize).max(10)
}

fn time_loop(n: usize, mut f: impl FnMut()) -> Vec<u64> {
    for _ in 0..n / 10 + 1 {
        f();
    }
    (0..n)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_nanos() as u64
        })
        .collect()
}

/// The pauses before the after-idle calls, the same in `server-ik-after-idle` and its floor:
/// 1.5–7.5 ms, drawn at random (a fixed gap would be learned as a rhythm by the server).
fn idle_pauses(calls: usize) -> impl Iterator<Item = Duration> {
    let mut rng = tlpm_core::sample::SplitMix(41);
    (0..calls).map(move |_| Duration::from_micros(rng.uniform(1500.0, 7500.0) as u64))
}

/// `server-ik-stream`: back-to-back zero-copy batches with two in flight (the next is filled
/// and submitted while the server computes the last). Its times are the intervals between
/// consecutive answers, so `poses/s` is the streaming throughput.
fn stream_case(client: &mut Client, batch: usize, iters: usize, poses: &[f64]) -> Result<Case, BenchError> {
    let submit = |c: &mut Client| c.submit_in_place(Op::Ik, batch, |buf| buf.copy_from_slice(poses));
    let mut sink = 0.0;
    let mut open = submit(client)?;
    let mut times = Vec::with_capacity(iters);
    let mut last = Instant::now();
    for i in 0..iters + iters / 10 + 1 {
        let next = submit(client)?;
        sink += client.collect(open, |out| out[0])?;
        open = next;
        let now = Instant::now();
        // (The first tenth warms up, as in `time_loop`.)
        if i > iters / 10 {
            times.push((now - last).as_nanos() as u64);
        }
        last = now;
    }
    sink += client.collect(open, |out| out[0])?;
    std::hint::black_box(sink);
    Ok(Case::from_times("server-ik-stream", batch, times))
}

/// Runs the benchmark against `client` for the given batch sizes.
pub fn run_cases(client: &mut Client, sizes: &[usize], scale: f64) -> Result<Vec<Case>, BenchError> {
    let mut cases = Vec::new();
    let pid = server_pid(client.service_name());
    let g = client.geometry().clone();
    for &batch in sizes {
        let iters = iterations(batch, scale);
        let poses = pose_columns(&sample_poses(batch, 17, 120.0, 0.3));
        let mut failed = None;
        let meter = CpuMeter::start(pid);
        let t = time_loop(iters, || {
            if let Err(e) = client.call(Op::Ik, batch, &poses) {
                failed = Some(e);
            }
        });
        if let Some(e) = failed {
            return Err(e.into());
        }
        cases.push(Case { server_cpu_pct: meter.pct(), ..Case::from_times("server-ik", batch, t) });
        let mut sink = 0.0;
        let t = time_loop(iters, || {
            match client.call_in_place(Op::Ik, batch, |buf| buf.copy_from_slice(&poses), |out| out[0]) {
                Ok(v) => sink += v,
                Err(e) => failed = Some(e),
            }
        });
        std::hint::black_box(sink);
        if let Some(e) = failed.take() {
            return Err(e.into());
        }
        cases.push(Case::from_times("server-ik-in-place", batch, t));
        if batch > 1 {
            cases.push(stream_case(client, batch, iters, &poses)?);
        }
        if batch == 1 {
            // The blocked path: quiet before each call ([`idle_pauses`]), so the server has
            // stopped polling and blocks on its listener, and the client's notification must
            // wake it.
            let quiet = ((200.0 * scale) as usize).max(10);
            let mut t = Vec::with_capacity(quiet);
            for pause in idle_pauses(quiet) {
                std::thread::sleep(pause);
                let t0 = Instant::now();
                if let Err(e) = client.call(Op::Ik, batch, &poses) {
                    failed = Some(e);
                }
                t.push(t0.elapsed().as_nanos() as u64);
            }
            if let Some(e) = failed.take() {
                return Err(e.into());
            }
            cases.push(Case::from_times("server-ik-after-idle", batch, t));
            cases.push(raw_iceoryx2_after_idle_case(batch, quiet)?);
        }
        cases.push(raw_iceoryx2_case(batch, iters, None)?);
        cases.push(unix_socket_case(batch, iters)?);
        let mut out = vec![0.0; 6 * batch];
        let mut st = vec![0u32; batch];
        let t = time_loop(iters, || {
            tlpm_core::batch::ik(
                &g,
                MatRef::from_column_major_slice(&poses, batch, 7),
                MatMut::from_column_major_slice_mut(&mut out, batch, 6),
                &mut st,
            )
            .expect("shapes");
        });
        cases.push(Case::from_times("in-process-ik", batch, t));
    }
    Ok(cases)
}

/// `tlpm bench --remote`: IK round trips through the gateway (`remote-ik`), next to a TCP echo
/// of the same bytes over loopback (`tcp-echo`), a Zenoh echo of them (`zenoh-echo`) and, when
/// `local` is given, the local iceoryx2
/// path to the same server (`server-ik`), for each batch size, in the same run.
pub fn run_remote(
    remote: &mut tlpm_remote::RemoteClient,
    mut local: Option<&mut Client>,
    sizes: &[usize],
    scale: f64,
    calls: usize,
) -> Result<Vec<Case>, BenchError> {
    let mut cases = Vec::new();
    for &batch in sizes {
        let iters = iterations(batch, scale / 4.0);
        let poses = pose_columns(&sample_poses(batch, 17, 120.0, 0.3));
        let mut failed = None;
        let t = time_loop(iters, || {
            if let Err(e) = remote.call(Op::Ik, batch, &poses) {
                failed = Some(e);
            }
        });
        if let Some(e) = failed.take() {
            return Err(e.into());
        }
        cases.push(Case::from_times("remote-ik", batch, t));
        cases.push(tcp_echo_case(batch, iters)?);
        cases.push(zenoh_echo_case(batch, iters)?);
        if let Some(c) = local.as_deref_mut() {
            let mut failed = None;
            let t = time_loop(iters, || {
                if let Err(e) = c.call(Op::Ik, batch, &poses) {
                    failed = Some(e);
                }
            });
            if let Some(e) = failed {
                return Err(e.into());
            }
            cases.push(Case::from_times("server-ik", batch, t));
        }
    }
    // `remote-ik-periodic`: one pose every 10 ms, as a remote cell controller at 100 Hz calls
    // (sparse traffic is much slower than back to back in Zenoh).
    let period = Duration::from_millis(10);
    let pose = [10.0, -20.0, 30.0, 1.0, 0.0, 0.0, 0.0];
    let t = periodic_times(
        period,
        20,
        (calls / 10).max(20),
        || {},
        || remote.call(Op::Ik, 1, &pose).map(|_| ()).map_err(BenchError::from),
    )?;
    let mut case = Case::from_times("remote-ik-periodic", 1, t);
    case.period_us = period.as_micros() as u64;
    case.poses_per_s = 1.0 / period.as_secs_f64();
    cases.push(case);
    Ok(cases)
}

/// Each in-process kernel on one thread at `n` rows (`tlpm bench --kernels`): `kernel-ik`,
/// `kernel-fk_all`, `kernel-fk_track`, `kernel-jacobian`, `kernel-check`, timed for about
/// `0.5 s × scale` each after a warm-up; `poses_per_s` is rows over the median call.
pub fn kernel_cases(n: usize, scale: f64) -> Vec<Case> {
    use tlpm_core::ops::{Kernel, Scratch};
    let g = tlpm_core::Geometry::default();
    let sampled = sample_poses(n, 17, 120.0, 0.3);
    let poses = pose_columns(&sampled);
    // Tracking hints: the true poses turned by ≈ 0.013 rad, as from the previous control cycle
    // (the criterion benchmark's hints).
    let turn = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.01, -0.007, 0.004));
    let hints: Vec<tlpm_core::Pose> =
        sampled.iter().map(|p| tlpm_core::Pose::new(p.position, turn * p.orientation)).collect();
    let hints = pose_columns(&hints);
    let mut ik = vec![0.0; Kernel::Ik.output_len(n)];
    let mut scratch = Scratch::default();
    Kernel::Ik.run(&g, n, &poses, &mut ik, &mut scratch);
    let inputs = &ik[..6 * n];
    let mut cases = Vec::new();
    for k in Kernel::ALL {
        // `kernel-<name>`: one string per kernel for the run's lifetime (the case names are
        // static; a few bytes per kernel and run).
        let name: &'static str = format!("kernel-{}", k.name()).leak();
        let input: Vec<f64> = match k {
            Kernel::Ik | Kernel::Jacobian | Kernel::Check => poses.clone(),
            Kernel::FkAll => inputs.to_vec(),
            Kernel::FkTrack => inputs.iter().chain(&hints).copied().collect(),
        };
        let mut out = vec![0.0; k.output_len(n)];
        let t0 = Instant::now();
        k.run(&g, n, &input, &mut out, &mut scratch);
        let once = t0.elapsed().max(Duration::from_nanos(1));
        let iters = ((0.5 * scale / once.as_secs_f64()) as usize).clamp(3, 100_000);
        let t = time_loop(iters, || k.run(&g, n, &input, &mut out, &mut scratch));
        std::hint::black_box(&out);
        cases.push(Case::from_times(name, n, t));
    }
    cases
}

/// What a benchmark run measures.
#[derive(Clone, Debug)]
pub struct BenchPlan {
    /// Batch sizes of the back-to-back cases and their baselines.
    pub sizes: Vec<usize>,
    /// Scale of the back-to-back iteration counts.
    pub scale: f64,
    /// Periods of the periodic cases (µs).
    pub period_us: Vec<u64>,
    /// Calls per periodic case.
    pub calls: usize,
    /// Caller counts of the concurrent cases.
    pub clients: Vec<usize>,
    /// Seconds per concurrent case.
    pub seconds: f64,
}

impl Default for BenchPlan {
    /// The plan of `tlpm bench` without flags.
    fn default() -> Self {
        BenchPlan {
            sizes: vec![1, 64, 4096, 65536],
            scale: 1.0,
            period_us: vec![1000, 2000, 10_000],
            calls: 5000,
            clients: vec![8, 16],
            seconds: 3.0,
        }
    }
}

/// Runs every case of `plan` against `client`'s service.
pub fn run(client: &mut Client, plan: &BenchPlan) -> Result<Vec<Case>, BenchError> {
    let mut cases = run_cases(client, &plan.sizes, plan.scale)?;
    for (k, &p) in plan.period_us.iter().filter(|&&p| p > 0).enumerate() {
        cases.push(periodic_case(client, Duration::from_micros(p), plan.calls.max(1))?);
        cases.push(raw_iceoryx2_case(1, plan.calls.max(1), Some(Duration::from_micros(p)))?);
        if k == 0 {
            // Priority: the first period again, beside a bulk caller.
            cases.extend(periodic_loaded_cases(client, Duration::from_micros(p), plan.calls.max(1))?);
        }
    }
    let service = client.service_name().to_string();
    for &n in plan.clients.iter().filter(|&&n| n > 0) {
        for batch in [1, 4096] {
            cases.push(concurrent_case(&service, n, batch, plan.seconds)?);
        }
    }
    Ok(cases)
}

/// Prints the cases as a table, or as a JSON list with `json`.
pub fn print(cases: &[Case], json: bool) {
    if json {
        let items: Vec<String> = cases.iter().map(Case::json).collect();
        println!("[\n  {}\n]", items.join(",\n  "));
        return;
    }
    println!(
        "{:<20} {:>6} {:>7} {:>9} {:>10} {:>10} {:>10} {:>10} {:>14} {:>8} {:>6}",
        "name",
        "batch",
        "clients",
        "period_us",
        "p50_ns",
        "p99_ns",
        "p999_ns",
        "max_ns",
        "poses/s",
        "srv_cpu%",
        "min/max"
    );
    let opt = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |x| format!("{x:.d$}"));
    for c in cases {
        println!(
            "{:<20} {:>6} {:>7} {:>9} {:>10} {:>10} {:>10} {:>10} {:>14.0} {:>8} {:>6}",
            c.name,
            c.batch,
            c.clients,
            c.period_us,
            c.p50_ns,
            c.p99_ns,
            c.p999_ns,
            c.max_ns,
            c.poses_per_s,
            opt(c.server_cpu_pct, 1),
            opt(c.slowest_over_fastest, 2)
        );
    }
}
