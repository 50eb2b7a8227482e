//! The baselines of `tlpm bench`, measured in the same run as the server's round trips: raw
//! iceoryx2 request-response echoes of the same bytes (back to back, periodic, after idle), a
//! Unix-socket echo, and for `--remote` a loopback TCP echo and a Zenoh echo.

use super::{BenchError, Case, idle_pauses, time_loop};
use iceoryx2::prelude::*;
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// The raw `[u8]` request-response service of the iceoryx2 baselines.
type RawService = iceoryx2::service::port_factory::request_response::PortFactory<ipc::Service, [u8], (), [u8], ()>;

/// A node and the raw service `name` of the iceoryx2 baselines (opened, or created by
/// whichever side comes first).
fn raw_echo_service(name: &str) -> Result<(Node<ipc::Service>, RawService), String> {
    let node = NodeBuilder::new().create::<ipc::Service>().map_err(|e| format!("{e:?}"))?;
    let svc = node
        .service_builder(&name.try_into().map_err(|e| format!("{e:?}"))?)
        .request_response::<[u8], [u8]>()
        .open_or_create()
        .map_err(|e| format!("{e:?}"))?;
    Ok((node, svc))
}

/// The event service `name/suffix` of the after-idle floor, opened or created.
fn raw_event(
    node: &Node<ipc::Service>,
    name: &str,
    suffix: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, String> {
    let n = format!("{name}/{suffix}");
    node.service_builder(&n.as_str().try_into().map_err(|e| format!("{e:?}"))?)
        .event()
        .open_or_create()
        .map_err(|e| format!("{e:?}"))
}

/// A raw iceoryx2 request-response echo: `[u8]` in, the response's byte count out; with a
/// `period`, one call every period to an echo server that spins without pause.
pub(super) fn raw_iceoryx2_case(batch: usize, iters: usize, period: Option<Duration>) -> Result<Case, BenchError> {
    let err = |detail: String| BenchError::Baseline { case: "raw iceoryx2", detail };
    let name = format!("tlpm-bench-raw-{}-{batch}", std::process::id());
    let (in_bytes, out_bytes) = (batch * 7 * 8, batch * 7 * 8);
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop2 = stop.clone();
    let sname = name.clone();
    let server = std::thread::spawn(move || -> Result<(), String> {
        let (_node, svc) = raw_echo_service(&sname)?;
        let server =
            svc.server_builder().initial_max_slice_len(out_bytes.max(1)).create().map_err(|e| format!("{e:?}"))?;
        let _ = ready_tx.send(());
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            while let Some(req) = server.receive().map_err(|e| format!("{e:?}"))? {
                let resp = req.loan_slice_uninit(out_bytes).map_err(|e| format!("{e:?}"))?;
                let resp = resp.write_from_slice(req.payload());
                resp.send().map_err(|e| format!("{e:?}"))?;
            }
            std::hint::spin_loop();
        }
        Ok(())
    });
    ready_rx.recv_timeout(Duration::from_secs(10)).map_err(|_| err("echo server did not start".into()))?;
    let (_node, svc) = raw_echo_service(&name).map_err(err)?;
    let client =
        svc.client_builder().initial_max_slice_len(in_bytes.max(1)).create().map_err(|e| err(format!("{e:?}")))?;
    let payload = vec![7u8; in_bytes];
    let mut failed = None;
    let mut call = || {
        let req = match client.loan_slice_uninit(in_bytes) {
            Ok(r) => r.write_from_slice(&payload),
            Err(e) => {
                failed = Some(format!("{e:?}"));
                return;
            }
        };
        let pending = match req.send() {
            Ok(p) => p,
            Err(e) => {
                failed = Some(format!("{e:?}"));
                return;
            }
        };
        loop {
            if let Ok(Some(r)) = pending.receive() {
                let mut buf = vec![0u8; r.payload().len()];
                buf.copy_from_slice(r.payload());
                std::hint::black_box(buf);
                break;
            }
            std::hint::spin_loop();
        }
    };
    let t = match period {
        None => time_loop(iters, call),
        Some(period) => {
            // The caller sleeps to absolute deadlines, as `periodic_case` does; the echo server
            // never sleeps: the floor of a periodic caller's round trip on this machine.
            let start = Instant::now();
            let mut t = Vec::with_capacity(iters);
            for k in 0..iters {
                if let Some(wait) = (start + period * k as u32).checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
                let t0 = Instant::now();
                call();
                t.push(t0.elapsed().as_nanos() as u64);
            }
            t
        }
    };
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = server.join();
    if let Some(e) = failed {
        return Err(err(e));
    }
    let mut case = Case::from_times(if period.is_some() { "raw-iceoryx2-periodic" } else { "raw-iceoryx2" }, batch, t);
    if let Some(p) = period {
        case.period_us = p.as_micros() as u64;
        case.poses_per_s = 1.0 / p.as_secs_f64();
    }
    Ok(case)
}

/// `raw-iceoryx2-after-idle`: the floor of `server-ik-after-idle`. A raw iceoryx2
/// request-response echo of the same bytes where both sides block on iceoryx2 events between
/// calls, after the same random pauses: the client sends, notifies the echo's listener and
/// blocks on its own; the echo, woken, answers and notifies back.
pub(super) fn raw_iceoryx2_after_idle_case(batch: usize, calls: usize) -> Result<Case, BenchError> {
    let err = |detail: String| BenchError::Baseline { case: "raw iceoryx2 after idle", detail };
    let e = |x: &dyn std::fmt::Debug| format!("{x:?}");
    let name = format!("tlpm-bench-raw-idle-{}-{batch}", std::process::id());
    let bytes = batch * 7 * 8;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (stop2, sname) = (stop.clone(), name.clone());
    let echo = std::thread::spawn({
        move || -> Result<(), String> {
            let (node, svc) = raw_echo_service(&sname)?;
            let server = svc.server_builder().initial_max_slice_len(bytes.max(1)).create().map_err(|x| e(&x))?;
            let listener = raw_event(&node, &sname, "req")?.listener_builder().create().map_err(|x| e(&x))?;
            let notifier = raw_event(&node, &sname, "resp")?.notifier_builder().create().map_err(|x| e(&x))?;
            let _ = ready_tx.send(());
            while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
                let _ = listener.timed_wait(|_| {}, Duration::from_millis(50));
                while let Some(req) = server.receive().map_err(|x| e(&x))? {
                    let resp = req.loan_slice_uninit(bytes).map_err(|x| e(&x))?;
                    resp.write_from_slice(req.payload()).send().map_err(|x| e(&x))?;
                    notifier.notify().map_err(|x| e(&x))?;
                }
            }
            Ok(())
        }
    });
    ready_rx.recv_timeout(Duration::from_secs(10)).map_err(|_| err("echo server did not start".into()))?;
    let run = || -> Result<Vec<u64>, String> {
        let (node, svc) = raw_echo_service(&name)?;
        let client = svc.client_builder().initial_max_slice_len(bytes.max(1)).create().map_err(|x| e(&x))?;
        let notifier = raw_event(&node, &name, "req")?.notifier_builder().create().map_err(|x| e(&x))?;
        let listener = raw_event(&node, &name, "resp")?.listener_builder().create().map_err(|x| e(&x))?;
        let payload = vec![7u8; bytes];
        let mut t = Vec::with_capacity(calls);
        for pause in idle_pauses(calls) {
            std::thread::sleep(pause);
            let t0 = Instant::now();
            let pending = client
                .loan_slice_uninit(bytes)
                .map_err(|x| e(&x))?
                .write_from_slice(&payload)
                .send()
                .map_err(|x| e(&x))?;
            notifier.notify().map_err(|x| e(&x))?;
            loop {
                if let Some(r) = pending.receive().map_err(|x| e(&x))? {
                    std::hint::black_box(r.payload().len());
                    break;
                }
                let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
            }
            t.push(t0.elapsed().as_nanos() as u64);
        }
        Ok(t)
    };
    let t = run();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let echoed = echo.join().map_err(|_| err("echo server panicked".into()))?;
    let t = t.map_err(err)?;
    echoed.map_err(err)?;
    Ok(Case::from_times("raw-iceoryx2-after-idle", batch, t))
}

/// A Unix-socket echo of the same bytes (request bytes in, response bytes back).
pub(super) fn unix_socket_case(batch: usize, iters: usize) -> Result<Case, BenchError> {
    let (mut a, mut b) = std::os::unix::net::UnixStream::pair()
        .map_err(|e| BenchError::Baseline { case: "unix socket", detail: e.to_string() })?;
    let (in_bytes, out_bytes) = (batch * 7 * 8, batch * 7 * 8);
    let echo = std::thread::spawn(move || {
        let mut buf = vec![0u8; in_bytes];
        let out = vec![1u8; out_bytes];
        while b.read_exact(&mut buf).is_ok() {
            if b.write_all(&out).is_err() {
                break;
            }
        }
    });
    let req = vec![7u8; in_bytes];
    let mut resp = vec![0u8; out_bytes];
    let t = time_loop(iters, || {
        a.write_all(&req).expect("unix socket write");
        a.read_exact(&mut resp).expect("unix socket read");
    });
    drop(a);
    let _ = echo.join();
    Ok(Case::from_times("unix-socket", batch, t))
}

/// A TCP echo over loopback of the same bytes as a remote IK call of `batch` poses (request
/// header and payload in, response header and payload back, `TCP_NODELAY` on both ends): the
/// baseline of the remote cases.
pub(super) fn tcp_echo_case(batch: usize, iters: usize) -> Result<Case, BenchError> {
    let fail = |e: std::io::Error| BenchError::Baseline { case: "tcp echo", detail: e.to_string() };
    let listener = std::net::TcpListener::bind("127.0.0.1:0").map_err(fail)?;
    let addr = listener.local_addr().map_err(fail)?;
    let (in_bytes, out_bytes) = (48 + batch * 7 * 8, 40 + batch * 7 * 8);
    let echo = std::thread::spawn(move || {
        let Ok((mut s, _)) = listener.accept() else { return };
        let _ = s.set_nodelay(true);
        let mut buf = vec![0u8; in_bytes];
        let out = vec![1u8; out_bytes];
        while s.read_exact(&mut buf).is_ok() {
            if s.write_all(&out).is_err() {
                break;
            }
        }
    });
    let mut c = std::net::TcpStream::connect(addr).map_err(fail)?;
    c.set_nodelay(true).map_err(fail)?;
    let req = vec![7u8; in_bytes];
    let mut resp = vec![0u8; out_bytes];
    let t = time_loop(iters, || {
        c.write_all(&req).expect("tcp write");
        c.read_exact(&mut resp).expect("tcp read");
    });
    drop(c);
    let _ = echo.join();
    Ok(Case::from_times("tcp-echo", batch, t))
}

/// A Zenoh echo of the same bytes (`zenoh-echo`): a queryable in a session of its own on a
/// loopback port, called as the remote client calls the gateway. The transport's floor.
pub(super) fn zenoh_echo_case(batch: usize, iters: usize) -> Result<Case, BenchError> {
    let fail = |detail: String| BenchError::Baseline { case: "zenoh echo", detail };
    let echo = tlpm_remote::echo::ZenohEcho::start(40 + batch * 7 * 8).map_err(fail)?;
    let mut c = echo.caller().map_err(fail)?;
    let req = vec![7u8; 48 + batch * 7 * 8];
    let mut failed = None;
    let t = time_loop(iters, || {
        if let Err(e) = c.call_bytes(req.clone(), Duration::ZERO) {
            failed = Some(e);
        }
    });
    match failed {
        Some(e) => Err(e.into()),
        None => Ok(Case::from_times("zenoh-echo", batch, t)),
    }
}
