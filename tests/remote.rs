//! Remote callers through a real `tlpm-gateway` and a real Zenoh session, loopback only
//! (127.0.0.1; scouting is off in every configuration): the vectors and the CLI through
//! `--remote` equal to `--local`, errors when the gateway or the server is missing or killed
//! mid-call, malformed and oversized queries, a full queue, a refused public listener, a
//! clean stop, and four remote soak clients.

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tlpm_client::{CallError, Connection, Transport};
use tlpm_remote::{RemoteCallError, RemoteClient};
use tlpm_wire::bytes::{decode_response, encode_request, max_request_bytes};
use tlpm_wire::{ErrorCode, MAGIC, Op, PROTOCOL_VERSION, RequestHeader};

mod common;
use common::*;

const POSES: &str =
    "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n100,100,100,1,0,0,0\nnan,0,0,1,0,0,0\n10,-20,30,0.99,0.1,0.0995,0.0\n";

#[test]
fn vectors_and_every_command_through_a_gateway_equal_the_local_core() {
    let _shared = shared();
    let dir = tempdir("remote-vectors");
    for set in ["default", "alt", "perlimb"] {
        let service = unique(&format!("rv-{set}"));
        let geom = vector_geometry(set, &dir);
        let _server = Server::start(&service, Some(&geom));
        let gw = Gateway::start(&service, &[]);
        verify_vectors(set, &["--service", &service, "--remote", &gw.endpoint]);
    }
    let service = unique("rsame");
    let _server = Server::start(&service, None);
    let gw = Gateway::start(&service, &[]);
    let remote = ["--service", service.as_str(), "--remote", gw.endpoint.as_str()];
    commands_through_equal_local(&remote);
    // The library: typed calls equal the core's per-pose results; chunked calls of any size.
    library_calls_equal_the_core(&gw.endpoint, &service);
}

/// `ik`, `jacobian`, `check`, `fk` and `info` with `remote` (`--service S --remote E`) print
/// byte for byte what `--local` prints; another geometry than the server's is a mismatch.
fn commands_through_equal_local(remote: &[&str]) {
    let dir = tempdir("remote-commands");
    for cmd in ["ik", "jacobian", "check"] {
        let l = tlpm(&[cmd, "--local"], POSES);
        let r = tlpm(&[&[cmd][..], remote].concat(), POSES);
        assert_eq!((l.0, r.0), (Some(0), Some(0)), "{cmd}: {}{}", l.2, r.2);
        assert_eq!(l.1, r.1, "{cmd}: output differs byte for byte");
    }
    let fk_in = "l1,l2,l3,phi1,phi2,phi3\n0,0,0,0,0,0\n10,20,-5,0.1,-0.2,0.05\n-500,0,0,0,0,0\n";
    let (l, r) = (tlpm(&["fk", "--local"], fk_in), tlpm(&[&["fk"][..], remote].concat(), fk_in));
    assert_eq!(l.1, r.1);
    assert!(l.1.lines().count() > 10);
    let (li, ri) = (tlpm(&["info", "--local"], ""), tlpm(&[&["info"][..], remote].concat(), ""));
    assert_eq!(li.1, ri.1);
    // A geometry other than the server's is a mismatch, as locally (exit 2).
    let other = dir.join("other.toml");
    std::fs::write(&other, "L = 301\n").unwrap();
    let (code, _, err) = tlpm(&[&["ik"][..], remote, &["--geometry", other.to_str().unwrap()]].concat(), POSES);
    assert_eq!(code, Some(2));
    assert!(err.contains("serves geometry"), "{err}");
}

/// [`RemoteClient`] at `endpoint`: a typed call equals the core's per-pose result, and a
/// chunked call of more than a batch equals the core's batch bit for bit.
fn library_calls_equal_the_core(endpoint: &str, service: &str) {
    let mut c = RemoteClient::connect(endpoint, service).unwrap();
    let pose = [5.0, -3.0, 20.0, 1.0, 0.0, 0.0, 0.0];
    let out = c.call(Op::Ik, 1, &pose).unwrap();
    let one = tlpm_core::Geometry::default().ik_array(&pose);
    assert_eq!(&out[..6], &one.inputs.to_array());
    let n = tlpm_wire::MAX_BATCH + 3;
    let poses = tlpm_core::sample::pose_columns(&tlpm_core::sample::sample_poses(n, 5, 100.0, 0.3));
    let mut got = vec![0.0; tlpm_core::ops::Kernel::Ik.output_len(n)];
    c.run(tlpm_core::ops::Kernel::Ik, n, &poses, &mut got).unwrap();
    let mut want = vec![0.0; got.len()];
    tlpm_core::ops::Kernel::Ik.run_split(
        &tlpm_core::Geometry::default(),
        &tlpm_core::ops::Options::NONE,
        n,
        &poses,
        &mut want,
        &mut Default::default(),
    );
    assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "chunked remote IK differs");
}

#[test]
fn no_gateway_and_no_server_are_named_errors() {
    let _shared = shared();
    // Nothing listens on the port: exit 2 at once, with a message that names the gateway.
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let t0 = Instant::now();
    let (code, _, err) = tlpm(&["info", "--remote", &endpoint], "");
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no tlpm-gateway") && err.contains(&endpoint), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(5));
    // A gateway without a server: it answers, and the client says there is no server.
    let service = unique("rnoserver");
    let gw = Gateway::start(&service, &[]);
    let (code, _, err) = tlpm(&["ik", "--service", &service, "--remote", &gw.endpoint], POSES);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no tlpm-server"), "{err}");
    // A gateway for another service at that endpoint.
    let (code, _, err) = tlpm(&["info", "--service", "another", "--remote", &gw.endpoint], "");
    assert_eq!(code, Some(2));
    assert!(err.contains("no gateway there serves"), "{err}");
    // The server comes up: the same gateway now relays.
    let _server = Server::start(&service, None);
    let (code, out, err) = tlpm(&["ik", "--service", &service, "--remote", &gw.endpoint], POSES);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out, tlpm(&["ik", "--local"], POSES).1);
}

/// Calls IK through `c` until `stop`; returns when the first call failed, with its error.
fn call_until_error(c: &mut RemoteClient, stop: &AtomicBool) -> Option<(Instant, RemoteCallError)> {
    let pose = [1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0];
    while !stop.load(Ordering::Relaxed) {
        if let Err(e) = c.call(Op::Ik, 1, &pose) {
            return Some((Instant::now(), e));
        }
    }
    None
}

#[test]
fn killed_gateway_or_server_mid_call_is_an_error_within_a_second_and_a_restart_serves_again() {
    let _exclusive = exclusive();
    let service = unique("rkill");
    let mut server = Server::start(&service, None);
    let mut gw = Gateway::start(&service, &[]);
    let endpoint = gw.endpoint.clone();
    let stop = Arc::new(AtomicBool::new(false));
    // 1. kill -9 of the gateway while two remote clients call back to back.
    let callers: Vec<_> = (0..2)
        .map(|_| {
            let (endpoint, service, stop) = (endpoint.clone(), service.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut c = RemoteClient::connect(&endpoint, &service).unwrap();
                call_until_error(&mut c, &stop)
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(500));
    let killed = Instant::now();
    gw.process.kill9();
    for h in callers {
        let (at, e) = h.join().unwrap().expect("a call failed after the kill");
        let after = at.saturating_duration_since(killed);
        assert!(after < Duration::from_secs(1), "error {after:?} after the kill: {e}");
        assert!(matches!(e, RemoteCallError::GatewayGone { .. } | RemoteCallError::Call(CallError::Timeout)), "{e}");
    }
    // A new gateway on the same endpoint: new connections are served.
    let _gw2 = Gateway::start_on(&service, &endpoint, &[]);
    let mut c = RemoteClient::connect(&endpoint, &service).unwrap();
    c.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    // 2. kill -9 of the server while a remote client calls through the gateway.
    let caller = {
        let (endpoint, service, stop) = (endpoint.clone(), service.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut c = RemoteClient::connect(&endpoint, &service).unwrap();
            let r = call_until_error(&mut c, &stop);
            (c, r)
        })
    };
    std::thread::sleep(Duration::from_millis(500));
    let killed = Instant::now();
    server.kill9();
    let (mut c2, r) = caller.join().unwrap();
    let (at, e) = r.expect("a call failed after the server's kill");
    let after = at.saturating_duration_since(killed);
    assert!(after < Duration::from_secs(1), "error {after:?} after the server's kill: {e}");
    assert!(matches!(e, RemoteCallError::Call(CallError::ServerGone)), "{e}");
    // The server restarts: the same remote client, through the same gateway, is served again.
    let _server2 = Server::start(&service, None);
    let t0 = Instant::now();
    loop {
        match c2.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]) {
            Ok(_) => break,
            Err(e) => assert!(t0.elapsed() < Duration::from_secs(5), "not served after the restart: {e}"),
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    stop.store(true, Ordering::Relaxed);
}

/// A gateway on a Unix socket (`--listen unixsock-stream/PATH`) serves as over TCP: every
/// command equal to `--local`, the library's chunked calls bit for bit, named errors for a
/// missing socket and a killed gateway (within a second), a restart on the socket file it left
/// behind. The socket is owner-only whatever the umask: another user (uid 65534 via `setpriv`)
/// is refused with "permission denied" unless `--socket-mode 666`; SIGTERM removes the file.
#[test]
fn a_unix_socket_gateway_serves_like_tcp_owner_only_and_restarts() {
    use std::os::unix::fs::PermissionsExt;
    let _exclusive = exclusive();
    let dir = tempdir("unixsock");
    let sock = dir.join("gw.sock");
    let endpoint = format!("unixsock-stream/{}", sock.display());
    // No socket yet: a named error, at once.
    let (code, _, err) = tlpm(&["info", "--remote", &endpoint], "");
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no tlpm-gateway") && err.contains("no socket file"), "{err}");
    let service = unique("runix");
    let _server = Server::start(&service, None);
    let mut gw = Gateway::start_on(&service, &endpoint, &[]);
    let mode = std::fs::metadata(&sock).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "socket mode {mode:o}");
    commands_through_equal_local(&["--service", &service, "--remote", &endpoint]);
    library_calls_equal_the_core(&endpoint, &service);
    // Another user: refused by the socket's mode, then let in by --socket-mode 666.
    if let Some(other) = OtherUser::new("to run a remote caller as another user") {
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
        let as_other = |endpoint: &str| other.tlpm(&["info", "--service", &service, "--remote", endpoint]);
        let o = as_other(&endpoint);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("permission denied") && err.contains(&*sock.to_string_lossy()), "{err}");
        let open_sock = dir.join("open.sock");
        let open = format!("unixsock-stream/{}", open_sock.display());
        let _open_gw = Gateway::start_on(&service, &open, &["--socket-mode", "666"]);
        assert_eq!(std::fs::metadata(&open_sock).unwrap().permissions().mode() & 0o777, 0o666);
        let o = as_other(&open);
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // kill -9 of the gateway mid-call: an error within a second; the socket file stays behind.
    let stop = AtomicBool::new(false);
    let mut c = RemoteClient::connect(&endpoint, &service).unwrap();
    let caller = std::thread::scope(|s| {
        let h = s.spawn(|| call_until_error(&mut c, &stop));
        std::thread::sleep(Duration::from_millis(300));
        let killed = Instant::now();
        gw.process.kill9();
        (killed, h.join().unwrap())
    });
    let (killed, r) = caller;
    let (at, e) = r.expect("a call failed after the kill");
    assert!(at.saturating_duration_since(killed) < Duration::from_secs(1), "{e}");
    assert!(matches!(e, RemoteCallError::GatewayGone { .. } | RemoteCallError::Call(CallError::Timeout)), "{e}");
    assert!(sock.exists());
    let (code, _, err) = tlpm(&["info", "--service", &service, "--remote", &endpoint], "");
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("nothing listens"), "{err}");
    // A new gateway on the same path serves; SIGTERM stops it and removes the socket file.
    let mut gw2 = Gateway::start_on(&service, &endpoint, &[]);
    let mut c = RemoteClient::connect(&endpoint, &service).unwrap();
    c.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    drop(c);
    assert_eq!(gw2.process.terminate(), Some(0));
    assert!(!sock.exists() && !dir.join("gw.sock.lock").exists());
    // A mode that is not octal is a usage error.
    let mut bad = Command::new(env!("CARGO_BIN_EXE_tlpm-gateway"));
    bad.args(["--socket-mode", "999"]);
    let o = run(bad, "");
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn malformed_and_oversized_queries_get_error_replies_and_the_gateway_keeps_serving() {
    let _shared = shared();
    let service = unique("rbad");
    let _server = Server::start(&service, None);
    let gw = Gateway::start(&service, &[]);
    let mut c = RemoteClient::connect(&gw.endpoint, &service).unwrap();
    let code = |bytes: &[u8]| decode_response(bytes).map(|(h, p)| (ErrorCode::from_u32(h.error), h.sequence, p.len()));
    let mut ask = |bytes: Vec<u8>| code(&c.call_bytes(bytes, Duration::ZERO).unwrap());
    let good = RequestHeader { sequence: 77, ..RequestHeader::new(Op::Ik, 1) };
    let pose = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    // Short of a header, and a payload that is not whole f64s.
    assert_eq!(ask(vec![1, 2, 3]), Some((ErrorCode::BadLength, 0, 0)));
    let mut ragged = encode_request(&good, &pose);
    ragged.push(0);
    assert_eq!(ask(ragged), Some((ErrorCode::BadLength, 77, 0)));
    // Wrong magic, wrong version, unknown op: the server's own refusals, relayed.
    let wrong = |h: RequestHeader| encode_request(&h, &pose);
    assert_eq!(ask(wrong(RequestHeader { magic: 0xdead, ..good })).map(|r| r.0), Some(ErrorCode::BadMagic));
    assert_eq!(ask(wrong(RequestHeader { version: 99, ..good })).map(|r| r.0), Some(ErrorCode::BadVersion));
    assert_eq!(ask(wrong(RequestHeader { op: 42, ..good })).map(|r| r.0), Some(ErrorCode::UnknownOp));
    // A huge count with a small payload, and a payload that disagrees with the count.
    assert_eq!(ask(wrong(RequestHeader { count: u32::MAX, ..good })).map(|r| r.0), Some(ErrorCode::TooLarge));
    assert_eq!(ask(wrong(RequestHeader { count: 3, ..good })).map(|r| r.0), Some(ErrorCode::BadLength));
    // More bytes than any request can have: refused by the gateway before it queues them.
    let mut huge = good.to_le_bytes().to_vec();
    huge.resize(max_request_bytes() + 8, 0);
    assert_eq!(ask(huge).map(|r| r.0), Some(ErrorCode::TooLarge));
    // A well-formed one is still answered, with its sequence id.
    let (h, p) = c.call_raw(RequestHeader { magic: MAGIC, version: PROTOCOL_VERSION, ..good }, &pose).unwrap();
    assert_eq!((ErrorCode::from_u32(h.error), h.sequence, p.len()), (ErrorCode::Ok, 77, 7));
}

#[test]
fn a_full_queue_answers_busy_and_every_query_gets_an_answer() {
    let _shared = shared();
    let service = unique("rbusy");
    let _server = Server::start(&service, None);
    // One worker, two queued queries at most: 8 callers of 512-row all-solution FK batches (about 2 ms each)
    // overrun it.
    let gw = Gateway::start(&service, &["--workers", "1", "--queue", "2"]);
    let n = 512;
    let inputs: Vec<f64> = (0..6 * n).map(|k| if k < 3 * n { (k % 7) as f64 } else { 0.01 }).collect();
    // Connected first: a connection's INFO query can be answered busy too.
    let clients: Vec<_> = (0..8).map(|_| RemoteClient::connect(&gw.endpoint, &service).unwrap()).collect();
    let handles: Vec<_> = clients
        .into_iter()
        .map(|mut c| {
            let inputs = inputs.clone();
            std::thread::spawn(move || {
                let (mut ok, mut busy) = (0, 0);
                for _ in 0..6 {
                    match c.call(Op::FkAll, n, &inputs) {
                        Ok(out) => {
                            assert_eq!(out.len(), Op::FkAll.output_len(n));
                            ok += 1;
                        }
                        Err(RemoteCallError::Call(CallError::Refused(ErrorCode::Busy))) => busy += 1,
                        Err(e) => panic!("neither an answer nor busy: {e}"),
                    }
                }
                (ok, busy)
            })
        })
        .collect();
    let (mut ok, mut busy) = (0, 0);
    for h in handles {
        let (o, b) = h.join().unwrap();
        ok += o;
        busy += b;
    }
    assert_eq!(ok + busy, 48);
    assert!(ok > 0 && busy > 0, "ok {ok}, busy {busy}: the bound was never reached");
}

#[test]
fn a_public_listener_without_authentication_is_refused_and_sigterm_stops_cleanly() {
    let _shared = shared();
    // The exposure check runs before any socket is opened: nothing binds 0.0.0.0.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_tlpm-gateway"))
        .args(["--service", "x", "--listen", "tcp/0.0.0.0:7447"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("refusing to listen on tcp/0.0.0.0:7447") && err.contains("--insecure"), "{err}");
    let service = unique("rterm");
    let mut gw = Gateway::start(&service, &[]);
    assert_eq!(gw.process.terminate(), Some(0));
}

#[test]
fn four_remote_soak_clients_lose_and_mismatch_nothing() {
    let _exclusive = exclusive();
    let service = unique("rsoak");
    let _server = Server::start(&service, None);
    let gw = Gateway::start(&service, &[]);
    let (code, out, err) = tlpm(
        &["soak", "--service", &service, "--remote", &gw.endpoint, "--clients", "4", "--requests", "10000", "--json"],
        "",
    );
    assert_eq!(code, Some(0), "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["requests"], 40_000);
    assert_eq!((v["lost"].as_u64(), v["mismatched"].as_u64()), (Some(0), Some(0)), "{out}");
    assert_eq!(v["checked"], 40_000);
}

#[test]
fn a_gateway_with_user_password_authentication_serves_only_callers_with_the_password() {
    let _shared = shared();
    let dir = tempdir("remote-auth");
    let dict = dir.join("callers.txt");
    std::fs::write(&dict, "cell:s3cret\n").unwrap();
    let gw_cfg = dir.join("gateway.json5");
    std::fs::write(
        &gw_cfg,
        format!(
            r#"{{ transport: {{ auth: {{ usrpwd: {{ user: "gw", password: "gw", dictionary_file: "{}" }} }} }} }}"#,
            dict.display()
        ),
    )
    .unwrap();
    let caller = |password: &str| {
        let p = dir.join(format!("caller-{password}.json5"));
        std::fs::write(
            &p,
            format!(r#"{{ transport: {{ auth: {{ usrpwd: {{ user: "cell", password: "{password}" }} }} }} }}"#),
        )
        .unwrap();
        p
    };
    let service = unique("rauth");
    let _server = Server::start(&service, None);
    let gw = Gateway::start(&service, &["--config", gw_cfg.to_str().unwrap()]);
    let base = ["info", "--service", service.as_str(), "--remote", gw.endpoint.as_str()];
    let good = caller("s3cret");
    let (code, out, err) = tlpm(&[&base[..], &["--remote-config", good.to_str().unwrap()]].concat(), "");
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("fingerprint"));
    let bad = caller("wrong");
    let (code, _, err) = tlpm(&[&base[..], &["--remote-config", bad.to_str().unwrap()]].concat(), "");
    assert_eq!(code, Some(2), "a wrong password was let in: {err}");
    let (code, _, _) = tlpm(&base, "");
    assert_eq!(code, Some(2), "a caller without credentials was let in");
}

#[test]
fn bench_remote_reports_the_gateway_next_to_its_baselines() {
    let _exclusive = exclusive();
    let service = unique("rbench");
    let _server = Server::start(&service, None);
    let gw = Gateway::start(&service, &[]);
    let (code, out, err) = tlpm(
        &[
            "bench",
            "--remote",
            &gw.endpoint,
            "--service",
            &service,
            "--sizes",
            "1,64",
            "--scale",
            "0.02",
            "--calls",
            "200",
            "--json",
        ],
        "",
    );
    assert_eq!(code, Some(0), "{err}");
    let cases: Vec<serde_json::Value> = serde_json::from_str(&out).unwrap();
    for name in ["remote-ik", "tcp-echo", "zenoh-echo", "server-ik"] {
        for batch in [1, 64] {
            let c = cases.iter().find(|c| c["name"] == name && c["batch"] == batch);
            let c = c.unwrap_or_else(|| panic!("no {name} case at batch {batch}: {out}"));
            assert!(c["p50_ns"].as_u64().unwrap() > 0 && c["poses_per_s"].as_f64().unwrap() > 0.0, "{c}");
        }
    }
    // The 100 Hz remote caller: `--calls / 10` calls, one pose every 10 ms.
    let p =
        cases.iter().find(|c| c["name"] == "remote-ik-periodic").unwrap_or_else(|| panic!("no periodic case: {out}"));
    assert_eq!(p["period_us"], 10_000, "{p}");
    assert!(p["p50_ns"].as_u64().unwrap() > 0 && p["p99_ns"].as_u64().unwrap() >= p["p50_ns"].as_u64().unwrap(), "{p}");
}

/// World and tool frames go everywhere the geometry goes: a server serving a geometry file
/// with a `[frame]` table hands it to the local and the remote client (fingerprint included),
/// and every command through the server and through the gateway gives the bytes of the local
/// core with that file; the typed calls equal the in-process kernels bit for bit, and their
/// world-frame IK is the base-frame IK of `B⁻¹ · T_world · T⁻¹`.
#[test]
fn frames_reach_the_server_the_gateway_and_every_client() {
    use tlpm_core::ops::Kernel;
    let _shared = shared();
    let dir = tempdir("remote-frames");
    let g = tlpm_core::Geometry::new(tlpm_core::GeometryParams {
        frames: tlpm_core::sample::sample_frames(11),
        ..Default::default()
    })
    .unwrap();
    let file = dir.join("framed.toml");
    std::fs::write(&file, g.to_toml()).unwrap();
    let service = unique("rframes");
    let _server = Server::start(&service, Some(&file));
    let gw = Gateway::start(&service, &[]);
    // World TCP poses of platform poses near home, as CSV.
    let platform = tlpm_core::sample::sample_poses(6, 3, 100.0, 0.2);
    let world: Vec<[f64; 7]> = platform.iter().map(|p| g.frames().world_from_platform(&p.to_array())).collect();
    let mut csv = String::from("x,y,z,qw,qx,qy,qz\n");
    for w in &world {
        csv.push_str(&w.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(","));
        csv.push('\n');
    }
    let file_arg = file.to_str().unwrap();
    let local = ["--local", "--geometry", file_arg];
    let served = ["--service", service.as_str()];
    let remote = ["--service", service.as_str(), "--remote", gw.endpoint.as_str()];
    for cmd in ["ik", "jacobian", "check", "info"] {
        let input = if cmd == "info" { "" } else { csv.as_str() };
        let l = tlpm(&[&[cmd][..], &local[..]].concat(), input);
        assert_eq!(l.0, Some(0), "{cmd}: {}", l.2);
        for mode in [&served[..], &remote[..]] {
            let r = tlpm(&[&[cmd][..], mode].concat(), input);
            assert_eq!(r.0, Some(0), "{cmd} {mode:?}: {}", r.2);
            assert_eq!(l.1, r.1, "{cmd} {mode:?}: output differs from the local core's");
        }
        if cmd == "info" {
            assert!(l.1.contains("[frame]") && l.1.contains("base_in_world = {"), "{}", l.1);
        }
    }
    // Working modes go on the same road (issue 41): the geometry's own modes give plain IK's
    // bytes in the world frame, in every spelling of the flag, and other modes are answered
    // alike in process, through the server and through the gateway.
    let plain_ik = tlpm(&[&["ik"][..], &local[..]].concat(), &csv);
    assert!(plain_ik.1.lines().skip(1).any(|l| l.ends_with(",ok")), "{}", plain_ik.1);
    for spelling in [&["--modes", "1", "1", "1"][..], &["--modes=1,1,1"][..], &["--modes", "1,1,1"][..]] {
        let m = tlpm(&[&["ik"][..], &local[..], spelling].concat(), &csv);
        assert_eq!((m.0, &m.1), (Some(0), &plain_ik.1), "{spelling:?}: {}", m.2);
    }
    let other = tlpm(&[&["ik", "--modes=1,-1,1"][..], &local[..]].concat(), &csv);
    assert_eq!(other.0, Some(0), "{}", other.2);
    assert_ne!(other.1, plain_ik.1, "other modes, other inputs");
    for mode in [&served[..], &remote[..]] {
        let r = tlpm(&[&["ik", "--modes", "1,-1,1"][..], mode].concat(), &csv);
        assert_eq!((r.0, &r.1), (Some(0), &other.1), "--modes {mode:?}: {}", r.2);
    }
    let bad = tlpm(&[&["ik", "--modes=1,2,1"][..], &local[..]].concat(), &csv);
    assert!(bad.0 == Some(1) && bad.2.contains("1 or -1"), "{bad:?}");
    // Both clients hold the served frames; typed calls equal the in-process kernels.
    let mut c = tlpm_client::Client::connect(&service).unwrap();
    let mut rc = RemoteClient::connect(&gw.endpoint, &service).unwrap();
    assert_eq!(c.geometry(), &g);
    assert_eq!(rc.geometry(), &g);
    assert_eq!(c.fingerprint(), g.fingerprint());
    let n = world.len();
    let cols: Vec<f64> = (0..7).flat_map(|k| world.iter().map(move |w| w[k])).collect();
    let mut want = vec![0.0; Kernel::Ik.output_len(n)];
    Kernel::Ik.run(&g, n, &cols, &mut want, &mut Default::default());
    for out in [c.call(Op::Ik, n, &cols).unwrap(), rc.call(Op::Ik, n, &cols).unwrap()] {
        assert!(out.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "IK through a client differs");
    }
    let plain = tlpm_core::Geometry::default();
    for (r, p) in platform.iter().enumerate() {
        let base = plain.ik(p);
        if base.status.is_ok() {
            for k in 0..6 {
                let got = want[k * n + r];
                assert!((got - base.inputs.to_array()[k]).abs() < 1e-9, "row {r} input {k}: {got}");
            }
        }
    }
}
