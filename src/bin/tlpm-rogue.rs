//! `tlpm-rogue`: a hostile same-user client for reliability tests and benchmarks. It uses raw
//! iceoryx2 ports, not the client library: every round it creates a node, opens the service,
//! creates a client port, sends garbage (bad magic, unknown ops, oversized counts, lengths that
//! do not match, NaN payloads), fills its in-flight quota with valid requests whose responses
//! it never reads, and disconnects by dropping everything.
//!
//! `tlpm-rogue --service NAME [--seconds 5] [--rounds N] [--rate 0] [--until-eof] [--burn]`
//! (`--rounds`: also stop after N rounds; `--rate`:
//! rounds per second, 0: as fast as it can; `--until-eof`: also stop when standard input
//! closes; `--burn`: no iceoryx2 at all, only a busy loop: the control that tells CPU
//! contention from what the storm costs the server; `--nodes-only`: create and drop nodes
//! without ever opening the service; `--hold N`: create N nodes, the first 4 with a client port
//! on the service holding unread requests, and one request-response service of their own,
//! `<service>-own-<pid>`; print `holding N nodes, own service NAME` and wait to be killed: the state a SIGKILLed crowd leaves).
//! Prints `rogue: R rounds (connects), G garbage requests, H unread requests,
//! E errors` at the end; exit 0 unless the service could not be opened at all.

use iceoryx2::prelude::*;
use std::time::{Duration, Instant};
use tlpm_core::sample::SplitMix;
use tlpm_wire::names::service_name;
use tlpm_wire::{MAGIC, MAX_BATCH, Op, PROTOCOL_VERSION, RequestHeader, ResponseHeader};

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1).cloned())
}

#[derive(Default)]
struct Counts {
    rounds: u64,
    garbage: u64,
    unread: u64,
    errors: u64,
}

/// `--nodes-only`: create and drop iceoryx2 nodes, never opening the service (a control).
fn nodes_only() -> bool {
    std::env::args().any(|a| a == "--nodes-only")
}

fn round(service: &str, rng: &mut SplitMix, c: &mut Counts) -> Result<(), String> {
    let node = NodeBuilder::new().create::<ipc::Service>().map_err(|e| format!("node: {e:?}"))?;
    if nodes_only() {
        c.rounds += 1;
        return Ok(());
    }
    let name = service_name(service);
    let svc = node
        .service_builder(&name.as_str().try_into().map_err(|e| format!("{e:?}"))?)
        .request_response::<[f64], [f64]>()
        .request_user_header::<RequestHeader>()
        .response_user_header::<ResponseHeader>()
        .open()
        .map_err(|e| format!("open: {e:?}"))?;
    let port = svc.client_builder().initial_max_slice_len(7 * 64).create().map_err(|e| format!("port: {e:?}"))?;
    let mut held = Vec::new();
    for k in 0..8 {
        let valid = RequestHeader {
            magic: MAGIC,
            version: PROTOCOL_VERSION,
            op: Op::Ik as u32,
            count: 64,
            sequence: rng.next_u64(),
            ..Default::default()
        };
        // Two valid requests first (held unread), then six kinds of garbage.
        let unread = k < 2;
        let (h, len) = match k {
            0 | 1 => (valid, 7 * 64),
            2 => (RequestHeader { magic: rng.next_u64() as u32, ..valid }, 7 * 64),
            3 => (RequestHeader { op: 1000 + (rng.next_u64() % 1000) as u32, ..valid }, 7 * 64),
            4 => (RequestHeader { count: u32::MAX, ..valid }, 7),
            5 => (RequestHeader { count: (MAX_BATCH + 1) as u32, ..valid }, 0),
            6 => (RequestHeader { count: 65, ..valid }, 7 * 64),
            _ => (RequestHeader { op: Op::FkTrack as u32, count: 3, fingerprint: rng.next_u64() | 1, ..valid }, 39),
        };
        let bits = rng.next_u64();
        let req = match port.loan_slice_uninit(len) {
            Ok(r) => r,
            Err(_) => {
                c.errors += 1;
                continue;
            }
        };
        let mut req = req.write_from_fn(|i| {
            if unread { if i / 64 == 3 { 1.0 } else { 0.0 } } else { f64::from_bits(bits ^ i as u64) }
        });
        *req.user_header_mut() = h;
        match req.send() {
            Ok(pending) => {
                if unread {
                    // Never read: dropped with the port.
                    c.unread += 1;
                    held.push(pending);
                } else {
                    // Abandoned at once (frees the in-flight slot; the answer is never read).
                    c.garbage += 1;
                    drop(pending);
                }
            }
            Err(_) => c.errors += 1,
        }
    }
    c.rounds += 1;
    drop(held);
    drop(port);
    drop(svc);
    drop(node);
    Ok(())
}

/// `--hold N`: builds the leftovers of a crowd of processes, then waits to be killed.
fn hold(service: &str, n: usize) -> Result<(), String> {
    let mut nodes = Vec::new();
    let mut ports = Vec::new();
    // Without iceoryx2's scan of every node at each node creation and service open (on by
    // default), which would make each node of the crowd cost more than the one before.
    let mut config = Config::global_config().clone();
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    for k in 0..n {
        let node =
            NodeBuilder::new().config(&config).create::<ipc::Service>().map_err(|e| format!("node {k}: {e:?}"))?;
        if k < 4 {
            let svc = node
                .service_builder(&service_name(service).as_str().try_into().map_err(|e| format!("{e:?}"))?)
                .request_response::<[f64], [f64]>()
                .request_user_header::<RequestHeader>()
                .response_user_header::<ResponseHeader>()
                .open()
                .map_err(|e| format!("open: {e:?}"))?;
            let port = svc.client_builder().initial_max_slice_len(7).create().map_err(|e| format!("port: {e:?}"))?;
            let req = port.loan_slice_uninit(7).map_err(|e| format!("loan: {e:?}"))?;
            let mut req = req.write_from_fn(|i| if i == 3 { 1.0 } else { 0.0 });
            *req.user_header_mut() = RequestHeader {
                magic: MAGIC,
                version: PROTOCOL_VERSION,
                op: Op::Ik as u32,
                count: 1,
                ..Default::default()
            };
            let pending = req.send().map_err(|e| format!("send: {e:?}"))?;
            ports.push((svc, port, pending));
        }
        if k == 4 {
            let own = service_name(&format!("{service}-own-{}", std::process::id()));
            let svc = node
                .service_builder(&own.as_str().try_into().map_err(|e| format!("{e:?}"))?)
                .request_response::<[f64], [f64]>()
                .open_or_create()
                .map_err(|e| format!("own service: {e:?}"))?;
            let server = svc.server_builder().create().map_err(|e| format!("own server: {e:?}"))?;
            std::mem::forget((svc, server));
        }
        nodes.push(node);
    }
    println!("holding {} nodes, own service {service}-own-{}", nodes.len(), std::process::id());
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}

/// `--help`: what this binary is and its flags.
const HELP: &str =
    "tlpm-rogue: a hostile same-user iceoryx2 client of a tlpm-server, for reliability tests and benchmarks
(garbage requests, unread responses, abrupt disconnects; raw ports, not the client library).

Usage: tlpm-rogue --service NAME [--seconds 5] [--rounds N] [--rate 0] [--until-eof] [--burn]
                  [--nodes-only] [--hold N]
";

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--help" || a == "-h") {
        print!("{HELP}");
        return;
    }
    let Some(service) = arg(&args, "--service") else {
        eprintln!("usage: tlpm-rogue --service NAME [--seconds 5] [--rate 0]");
        std::process::exit(1);
    };
    let seconds: f64 = arg(&args, "--seconds").and_then(|s| s.parse().ok()).unwrap_or(5.0);
    let max_rounds: u64 = arg(&args, "--rounds").and_then(|s| s.parse().ok()).unwrap_or(u64::MAX);
    let rate: f64 = arg(&args, "--rate").and_then(|s| s.parse().ok()).unwrap_or(0.0);
    if std::env::var_os("IOX2_LOG_LEVEL").is_none() {
        iceoryx2::prelude::set_log_level(LogLevel::Fatal);
    }
    if let Some(n) = arg(&args, "--hold").and_then(|s| s.parse().ok())
        && let Err(e) = hold(&service, n)
    {
        eprintln!("tlpm-rogue: {e}");
        std::process::exit(2);
    }
    let mut rng = SplitMix(std::process::id() as u64);
    let mut c = Counts::default();
    let t0 = Instant::now();
    let deadline = t0 + Duration::from_secs_f64(seconds);
    let mut first_error = None;
    let eof = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    if args.iter().any(|a| a == "--until-eof") {
        let eof = eof.clone();
        std::thread::spawn(move || {
            let _ = std::io::copy(&mut std::io::stdin(), &mut std::io::sink());
            eof.store(true, std::sync::atomic::Ordering::Relaxed);
        });
    }
    if args.iter().any(|a| a == "--burn") {
        let mut x = 0u64;
        while Instant::now() < deadline && !eof.load(std::sync::atomic::Ordering::Relaxed) {
            for _ in 0..10_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
        }
        println!("burn: {:.2} s", t0.elapsed().as_secs_f64());
        return;
    }
    while Instant::now() < deadline && !eof.load(std::sync::atomic::Ordering::Relaxed) && c.rounds < max_rounds {
        if let Err(e) = round(&service, &mut rng, &mut c) {
            c.errors += 1;
            first_error.get_or_insert(e);
        }
        if rate > 0.0 {
            let next = t0 + Duration::from_secs_f64((c.rounds + c.errors) as f64 / rate);
            if let Some(wait) = next.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
    }
    println!(
        "rogue: {} rounds (connects), {} garbage requests, {} unread requests, {} errors in {:.2} s",
        c.rounds,
        c.garbage,
        c.unread,
        c.errors,
        t0.elapsed().as_secs_f64()
    );
    if c.rounds == 0 {
        eprintln!("tlpm-rogue: never connected: {}", first_error.unwrap_or_default());
        std::process::exit(2);
    }
}
