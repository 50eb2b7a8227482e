//! Multi-process tests of `tlpm-server` with the `tlpm` CLI and the client library: the
//! reference vectors through the service, malformed requests, a second server, a killed
//! server, stale shared memory, and a clean stop.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tlpm_client::{CallError, Client, Connection, Transport};
use tlpm_wire::{ErrorCode, MAGIC, Op, PROTOCOL_VERSION, RequestHeader};

mod common;
use common::*;

#[test]
fn check_vectors_pass_through_the_service_on_both_geometries() {
    let _shared = shared();
    let dir = tempdir("vectors");
    for set in ["default", "alt", "perlimb"] {
        let service = unique(&format!("cv-{set}"));
        let geom = vector_geometry(set, &dir);
        let _server = Server::start(&service, Some(&geom));
        verify_vectors(set, &["--service", &service]);
    }
}

#[test]
fn the_service_answers_exactly_as_the_local_core() {
    let _shared = shared();
    let service = unique("same");
    let _server = Server::start(&service, None);
    let input =
        "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n100,100,100,1,0,0,0\nnan,0,0,1,0,0,0\n10,-20,30,0.99,0.1,0.0995,0.0\n";
    for cmd in ["ik", "jacobian", "check"] {
        let local = tlpm(&[cmd, "--local"], input);
        let remote = tlpm(&[cmd, "--service", &service], input);
        assert_eq!(local.0, Some(0), "{}", local.2);
        assert_eq!(remote.0, Some(0), "{}", remote.2);
        assert_eq!(local.1, remote.1, "{cmd}");
    }
    let fk_in = "l1,l2,l3,phi1,phi2,phi3\n0,0,0,0,0,0\n10,20,-5,0.1,-0.2,0.05\n-500,0,0,0,0,0\n";
    let (l, r) = (tlpm(&["fk", "--local"], fk_in), tlpm(&["fk", "--service", &service], fk_in));
    assert_eq!(l.1, r.1);
    assert!(l.1.lines().count() > 10);
    // The client library directly: one pose's IK equals the core's per-pose IK.
    let mut c = Client::connect(&service).unwrap();
    let out = c.call(Op::Ik, 1, &[5.0, -3.0, 20.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    let one = tlpm_core::Geometry::default().ik_array(&[5.0, -3.0, 20.0, 1.0, 0.0, 0.0, 0.0]);
    assert_eq!(&out[..6], &one.inputs.to_array());
    assert_eq!(out[6], one.status.0 as f64);
    // The zero-copy path gives the same response.
    let pose = [5.0, -3.0, 20.0, 1.0, 0.0, 0.0, 0.0];
    let same = c.call_in_place(Op::Ik, 1, |buf| buf.copy_from_slice(&pose), |resp| resp.to_vec()).unwrap();
    assert_eq!(same, out);
    // A geometry other than the server's is a service mismatch (exit 2).
    let dir = tempdir("mismatch");
    let other = dir.join("other.toml");
    std::fs::write(&other, "L = 301\n").unwrap();
    let (code, _, err) = tlpm(&["ik", "--service", &service, "--geometry", other.to_str().unwrap()], input);
    assert_eq!(code, Some(2));
    assert!(err.contains("serves geometry"), "{err}");
}

/// Requests submitted ahead (`submit_in_place`, several in flight) are each answered with
/// their own rows, whichever order they are collected in, equal to the in-process kernels; a
/// ticket dropped unanswered loses nothing for the next; more open requests than the server
/// allows get an error, not a hang.
#[test]
fn requests_in_flight_together_are_answered_each_with_its_own_rows() {
    let _shared = shared();
    use tlpm_core::ops::{Kernel, Scratch};
    let service = unique("flight");
    let _server = Server::start(&service, None);
    let mut c = Client::connect(&service).unwrap();
    let g = tlpm_core::Geometry::default();
    let local = |k: Kernel, n: usize, input: &[f64]| {
        let mut out = vec![0.0; k.output_len(n)];
        k.run(&g, n, input, &mut out, &mut Scratch::default());
        out
    };
    let cases: Vec<(Kernel, usize, Vec<f64>)> = [(Kernel::Ik, 64, 3), (Kernel::Jacobian, 5, 4), (Kernel::Ik, 1, 5)]
        .into_iter()
        .map(|(k, n, seed)| {
            (k, n, tlpm_core::sample::pose_columns(&tlpm_core::sample::sample_poses(n, seed, 120.0, 0.3)))
        })
        .collect();
    for order in [[0, 1, 2], [1, 0, 2], [2, 1, 0]] {
        let mut tickets: Vec<_> = cases
            .iter()
            .map(|(k, n, input)| Some(c.submit_in_place(Op::of(*k), *n, |buf| buf.copy_from_slice(input)).unwrap()))
            .collect();
        for i in order {
            let t = tickets[i].take().unwrap();
            let (k, n, input) = &cases[i];
            assert_eq!((t.op(), t.count()), (Op::of(*k), *n));
            let got = c.collect(t, <[f64]>::to_vec).unwrap();
            assert_eq!(got, local(*k, *n, input), "case {i} collected in order {order:?}");
        }
    }
    // `Client::run` keeps two chunks in flight: three chunks (two full, one of 5 rows) and a
    // two-block output (tracking FK: poses and statuses) land in their own rows.
    let n = 2 * tlpm_wire::MAX_BATCH + 5;
    let poses = tlpm_core::sample::pose_columns(&tlpm_core::sample::sample_poses(n, 9, 120.0, 0.3));
    let mut got = vec![f64::NAN; Kernel::Ik.output_len(n)];
    c.run(Kernel::Ik, n, &poses, &mut got).unwrap();
    let want = local(Kernel::Ik, n, &poses);
    assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "chunked IK differs");
    let track: Vec<f64> = want[..6 * n].iter().chain(&poses).copied().collect();
    let mut got = vec![f64::NAN; Kernel::FkTrack.output_len(n)];
    c.run(Kernel::FkTrack, n, &track, &mut got).unwrap();
    let want = local(Kernel::FkTrack, n, &track);
    assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "chunked tracking FK differs");
    // A ticket dropped before its answer came: the next call is answered as ever.
    let (k, n, input) = &cases[0];
    drop(c.submit_in_place(Op::of(*k), *n, |buf| buf.copy_from_slice(input)).unwrap());
    assert_eq!(c.call(Op::Ik, *n, input).unwrap(), local(*k, *n, input));
    // The server allows 4 in flight per client (`--max-in-flight`): a fifth is refused at once.
    let open: Vec<_> =
        (0..4).map(|_| c.submit_in_place(Op::Ik, 1, |buf| buf.copy_from_slice(&cases[2].2)).unwrap()).collect();
    let t0 = Instant::now();
    let fifth = c.submit_in_place(Op::Ik, 1, |buf| buf.copy_from_slice(&cases[2].2));
    assert!(fifth.is_err(), "a fifth request in flight was accepted");
    assert!(t0.elapsed() < Duration::from_secs(1));
    for t in open {
        assert_eq!(c.collect(t, <[f64]>::to_vec).unwrap(), local(Kernel::Ik, 1, &cases[2].2));
    }
}

#[test]
fn malformed_requests_get_error_responses_and_the_server_serves_on() {
    let _shared = shared();
    let service = unique("bad");
    let _server = Server::start(&service, None);
    let mut c = Client::connect(&service).unwrap();
    let good =
        RequestHeader { magic: MAGIC, version: PROTOCOL_VERSION, op: Op::Ik as u32, count: 1, ..Default::default() };
    let pose = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let cases = [
        (RequestHeader { magic: 1, ..good }, &pose[..], ErrorCode::BadMagic),
        (RequestHeader { version: 99, ..good }, &pose[..], ErrorCode::BadVersion),
        (RequestHeader { op: 77, ..good }, &pose[..], ErrorCode::UnknownOp),
        (RequestHeader { count: 5, ..good }, &pose[..], ErrorCode::BadLength),
        (RequestHeader { count: 1_000_000, ..good }, &pose[..], ErrorCode::TooLarge),
        (RequestHeader { fingerprint: 12345, ..good }, &pose[..], ErrorCode::GeometryMismatch),
        (good, &pose[..3], ErrorCode::BadLength),
    ];
    for (h, payload, want) in cases {
        let (resp, body) = c.call_raw(h, payload).unwrap();
        assert_eq!(ErrorCode::from_u32(resp.error), want, "{h:?}");
        assert!(body.is_empty());
    }
    // NaN rows are flagged, not refused; the server is alive and answers correctly.
    let out = c.call(Op::Ik, 2, &[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(out[12], 0.0);
    assert_eq!(out[13], tlpm_core::Status::INVALID_INPUT.0 as f64);
    assert!(matches!(c.call(Op::Ik, 70_000, &[]), Err(CallError::TooLarge(70_000))));
}

#[test]
fn a_second_server_on_a_live_service_is_refused() {
    let _shared = shared();
    let service = unique("second");
    let _first = Server::start(&service, None);
    let o = Command::new(env!("CARGO_BIN_EXE_tlpm-server"))
        .args(["--service", &service, "--stats-secs", "0"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("already has a live server"));
}

#[test]
fn a_killed_server_is_reported_within_a_second_and_a_restart_serves_again() {
    let _exclusive = exclusive();
    let service = unique("kill");
    let mut server = Server::start(&service, None);
    let mut c = Client::connect(&service).unwrap();
    assert!(c.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).is_ok());
    server.kill9();
    let t0 = Instant::now();
    let r = c.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    assert!(matches!(r, Err(CallError::ServerGone)), "{r:?}");
    assert!(t0.elapsed() < Duration::from_secs(1), "took {:?}", t0.elapsed());
    let (code, _, err) = tlpm(&["ik", "--service", &service], "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n");
    assert_eq!(code, Some(2), "{err}");
    // A new server starts over the dead one's shared memory and serves.
    let _again = Server::start(&service, None);
    let (code, out, err) = tlpm(&["ik", "--service", &service], "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n");
    assert_eq!(code, Some(0), "{err}");
    assert!(out.lines().nth(1).unwrap().ends_with(",ok"));
}

#[test]
fn sigterm_stops_the_server_cleanly_with_exit_0() {
    let _shared = shared();
    let service = unique("term");
    let mut server = Server::start(&service, None);
    assert_eq!(server.terminate(), Some(0));
}

#[test]
fn eight_client_processes_lose_and_mismatch_nothing() {
    let _exclusive = exclusive();
    let service = unique("soak");
    let _server = Server::start(&service, None);
    let children: Vec<_> = (0..8)
        .map(|k| {
            Command::new(env!("CARGO_BIN_EXE_tlpm"))
                .args(["soak", "--service", &service, "--requests", "10000", "--seed", &k.to_string()])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let t0 = Instant::now();
    for mut child in children {
        while child.try_wait().unwrap().is_none() {
            if t0.elapsed() > Duration::from_secs(300) {
                let _ = child.kill();
                panic!("soak client hung");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let o = child.wait_with_output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
        assert!(text.contains("10000 requests") && text.contains("lost 0, mismatched 0"), "{text}");
    }
}

#[test]
fn tlpm_bench_json_lists_the_server_and_its_baselines() {
    let _exclusive = exclusive();
    let args = ["bench", "--json", "--sizes", "1,64", "--scale", "0.02", "--period-us", "1000", "--calls", "300"];
    let (code, out, err) = tlpm(&[&args[..], &["--clients", "2", "--seconds", "0.3"]].concat(), "");
    assert_eq!(code, Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let items = v.as_array().unwrap();
    assert_eq!(items.len(), 20);
    let stream = items.iter().find(|c| c["name"] == "server-ik-stream").expect("server-ik-stream");
    assert_eq!(stream["batch"], 64, "streamed only where a batch has more than one pose");
    for c in items {
        for key in ["name", "batch", "clients", "period_us", "p50_ns", "p99_ns", "p999_ns", "max_ns", "poses_per_s"] {
            assert!(!c[key].is_null(), "{key} missing in {c}");
        }
    }
    let periodic = items.iter().find(|c| c["name"] == "server-ik-periodic").expect("server-ik-periodic");
    assert_eq!((periodic["period_us"].as_u64(), periodic["clients"].as_u64()), (Some(1000), Some(1)));
    let floor = items.iter().find(|c| c["name"] == "raw-iceoryx2-periodic").expect("raw-iceoryx2-periodic");
    assert_eq!((floor["period_us"].as_u64(), floor["batch"].as_u64()), (Some(1000), Some(1)));
    let cpu = periodic["server_cpu_pct"].as_f64().expect("the server's CPU share");
    assert!((0.0..=200.0).contains(&cpu), "{periodic}");
    for batch in [1, 4096] {
        let c = items.iter().find(|c| c["name"] == "server-ik-clients" && c["batch"] == batch).expect("clients case");
        assert_eq!(c["clients"], 2);
        let ratio = c["slowest_over_fastest"].as_f64().unwrap();
        assert!(ratio > 0.0 && ratio <= 1.0, "{c}");
        assert!(c["server_cpu_pct"].as_f64().is_some(), "{c}");
    }
    for name in ["server-ik-after-idle", "raw-iceoryx2-after-idle"] {
        let idle = items.iter().find(|c| c["name"] == name).expect(name);
        assert_eq!(idle["batch"], 1);
        assert!(idle["p50_ns"].as_u64().unwrap() > 0, "{idle}");
    }
    // Priority: the periodic caller beside a bulk caller, and the bulk caller alone and beside.
    let loaded = items.iter().find(|c| c["name"] == "server-ik-periodic-loaded").expect("server-ik-periodic-loaded");
    assert_eq!((loaded["period_us"].as_u64(), loaded["batch"].as_u64()), (Some(1000), Some(1)));
    for name in ["server-ik-bulk", "server-ik-bulk-loaded"] {
        let c = items.iter().find(|c| c["name"] == name).expect(name);
        assert_eq!(c["batch"], 65_536);
        assert!(c["poses_per_s"].as_f64().unwrap() > 0.0, "{c}");
    }
    for name in ["server-ik", "server-ik-in-place", "raw-iceoryx2", "unix-socket", "in-process-ik"] {
        for batch in [1, 64] {
            let c = items
                .iter()
                .find(|c| c["name"] == name && c["batch"] == batch)
                .unwrap_or_else(|| panic!("{name} {batch}"));
            let (p50, p99, max) =
                (c["p50_ns"].as_u64().unwrap(), c["p99_ns"].as_u64().unwrap(), c["max_ns"].as_u64().unwrap());
            assert!(p50 > 0 && p50 <= p99 && p99 <= max, "{c}");
            assert!(c["poses_per_s"].as_f64().unwrap() > 0.0);
        }
    }
}

#[test]
fn demo_starts_its_own_server_and_stops_it() {
    let _shared = shared();
    let (code, out, err) = tlpm(&["demo"], "");
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("through tlpm-server"));
    assert!(out.contains("-1280.000") && out.contains("<- the IK pose"), "{out}");
    assert!(out.contains("single-pose IK round trips"));
}

#[test]
fn clients_killed_mid_request_free_their_slots_and_the_server_serves_on() {
    let _exclusive = exclusive();
    let service = unique("clientkill");
    // A server with 4 client slots, so that leaked slots would show.
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tlpm-server"));
    cmd.args(["--service", &service, "--stats-secs", "0", "--max-clients", "4"]);
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    assert!(line.starts_with("ready"), "{line}");
    let _guard = Server { child };
    for round in 0..6 {
        let mut soak = Command::new(env!("CARGO_BIN_EXE_tlpm"))
            .args(["soak", "--service", &service, "--seconds", "30", "--seed", &round.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(300));
        soak.kill().unwrap(); // SIGKILL, almost surely mid-request
        soak.wait().unwrap();
    }
    // Six dead clients on a 4-slot service: their slots must have been freed.
    let mut clients: Vec<Client> = (0..4).map(|_| Client::connect(&service).expect("a slot")).collect();
    for c in clients.iter_mut() {
        let out = c.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(out[6], 0.0);
    }
    // A fifth is refused with an error, not a hang.
    assert!(Client::connect(&service).is_err());
    drop(clients);
    assert!(Client::connect(&service).is_ok());
}

#[test]
fn sixteen_clients_are_served_at_once() {
    let _exclusive = exclusive();
    let service = unique("sixteen");
    let _server = Server::start(&service, None);
    let handles: Vec<_> = (0..16)
        .map(|k| {
            let service = service.clone();
            std::thread::spawn(move || {
                let mut c = Client::connect(&service).unwrap();
                let g = tlpm_core::Geometry::default();
                for i in 0..200 {
                    let pose = [k as f64, i as f64 * 0.1, 10.0, 1.0, 0.0, 0.0, 0.0];
                    let out = c.call(Op::Ik, 1, &pose).unwrap();
                    assert_eq!(&out[..6], &g.ik_array(&pose).inputs.to_array());
                }
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap();
    }
}

#[test]
fn a_client_that_never_reads_its_responses_does_not_stall_the_server() {
    let _shared = shared();
    use iceoryx2::prelude::*;
    use tlpm_wire::ResponseHeader;
    let service = unique("rogue");
    let _server = Server::start(&service, None);
    // A rogue client on raw iceoryx2 ports: fills its in-flight quota and never reads.
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let name = tlpm_wire::names::service_name(&service);
    let svc = node
        .service_builder(&name.as_str().try_into().unwrap())
        .request_response::<[f64], [f64]>()
        .request_user_header::<RequestHeader>()
        .response_user_header::<ResponseHeader>()
        .open()
        .unwrap();
    let rogue = svc.client_builder().initial_max_slice_len(7 * 64).create().unwrap();
    let mut held = Vec::new();
    for _ in 0..4 {
        let req = rogue.loan_slice_uninit(7 * 64).unwrap();
        let mut req = req.write_from_fn(|i| if i / 64 == 3 { 1.0 } else { 0.0 });
        *req.user_header_mut() = RequestHeader {
            magic: MAGIC,
            version: PROTOCOL_VERSION,
            op: Op::Ik as u32,
            count: 64,
            ..Default::default()
        };
        held.push(req.send().unwrap());
    }
    // Meanwhile a well-behaved client is served correctly.
    let mut c = Client::connect(&service).unwrap();
    let g = tlpm_core::Geometry::default();
    for i in 0..200 {
        let pose = [i as f64, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0];
        let out = c.call(Op::Ik, 1, &pose).unwrap();
        assert_eq!(&out[..6], &g.ik_array(&pose).inputs.to_array());
    }
    drop(held);
}

/// CPU time (user + system, in clock ticks of 10 ms) of the calling thread.
fn thread_cpu_ticks() -> u64 {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap()
}

/// The server blocks on its WaitSet when idle, and a client's notification wakes it: with the
/// server's own periodic wake-up stretched to 30 s, ten calls, each after 300 ms of idleness,
/// all come back within 200 ms. (Without the notification each would wait for the server's
/// once-a-second cleanup, uniformly 0–1 s later: all ten under 200 ms would have odds 1e-7.)
#[test]
fn an_idle_blocked_server_is_woken_by_the_clients_notification() {
    let _exclusive = exclusive();
    let service = unique("wake-server");
    let _server = Server::start_with(&service, None, &["--max-block-ms", "30000", "--spin-us", "0"]);
    let mut c = Client::connect(&service).unwrap();
    let pose = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let mut slowest = Duration::ZERO;
    for _ in 0..10 {
        std::thread::sleep(Duration::from_millis(300));
        let t0 = Instant::now();
        let out = c.call(Op::Ik, 1, &pose).unwrap();
        slowest = slowest.max(t0.elapsed());
        assert_eq!(out[6], 0.0, "home pose is valid");
    }
    assert!(slowest < Duration::from_millis(200), "slowest call to an idle server took {slowest:?}");
}

/// A large batch is split: the serving thread computes one half and a helper thread the other
/// (the stats line counts the halves that helpers ran), and every answer equals the local
/// kernel's bit for bit, whichever thread computed which rows. (How many of the halves a helper
/// gets depends on the other tests running beside this one: with eight soak processes on the
/// two cores it got 15 of 305 in one CI run, 4647 of 4656 alone. So the test calls until
/// helpers have run 100 halves, for at most 30 s.)
#[test]
fn large_batches_are_split_with_a_helper_thread() {
    let _exclusive = exclusive();
    use tlpm_core::ops::{Kernel, Scratch};
    let service = unique("split");
    let (_server, log) = Server::start_logged(&service, &["--threads", "2", "--stats-secs", "1"]);
    let mut c = Client::connect(&service).unwrap();
    let g = tlpm_core::Geometry::default();
    let n = 4096;
    let poses = tlpm_core::sample::pose_columns(&tlpm_core::sample::sample_poses(n, 21, 120.0, 0.3));
    let mut want = vec![0.0; Kernel::Ik.output_len(n)];
    Kernel::Ik.run(&g, n, &poses, &mut want, &mut Scratch::default());
    let (mut posted, mut ran) = (0u64, 0u64);
    let t0 = Instant::now();
    while ran < 100 && t0.elapsed() < Duration::from_secs(30) {
        for _ in 0..50 {
            let got = c.call_in_place(Op::Ik, n, |buf| buf.copy_from_slice(&poses), <[f64]>::to_vec).unwrap();
            assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "a split batch differs");
        }
        // "…, R of P split halves run by helpers, …"
        while let Ok(line) = log.try_recv() {
            if let Some((head, _)) = line.split_once(" split halves run by helpers") {
                let nums: Vec<u64> =
                    head.rsplit(", ").next().unwrap().split(" of ").map(|x| x.parse().unwrap()).collect();
                ran += nums[0];
                posted += nums[1];
            }
        }
    }
    eprintln!("helpers ran {ran} of {posted} posted halves");
    assert!(ran >= 100, "helpers ran {ran} of {posted} posted halves in 30 s");
}

/// A client waiting for a long request blocks on its wake-up listener instead of spinning: a
/// 65 536-row FK-all request (about half a second of server work) costs the waiting thread
/// under a third of the wall time in CPU, and the answer still arrives (the server's
/// notification ends the block).
#[test]
fn a_client_waiting_for_a_long_request_does_not_burn_its_core() {
    let _exclusive = exclusive();
    let service = unique("wake-client");
    let _server = Server::start(&service, None);
    let mut c = Client::connect(&service).unwrap();
    // The debug build's kernel beside the other tests of this binary can take several
    // seconds for this batch: only a lost answer should fail it.
    c.timeout = Duration::from_secs(60);
    let n = 65_536;
    let mut input = Vec::with_capacity(6 * n);
    for (j, v) in [500.0, 500.0, 500.0, 0.0, 0.0, 0.0].iter().enumerate() {
        input.extend((0..n).map(|i| v + if j < 3 { (i % 97) as f64 * 0.5 } else { 0.0 }));
    }
    let ticks0 = thread_cpu_ticks();
    let t0 = Instant::now();
    let out = c.call(Op::FkAll, n, &input).unwrap();
    let wall = t0.elapsed();
    let cpu = Duration::from_millis(10 * (thread_cpu_ticks() - ticks0));
    assert_eq!(out.len(), Op::FkAll.output_len(n));
    assert!(wall > Duration::from_millis(100), "the request took only {wall:?}: too short to tell");
    assert!(cpu * 3 < wall, "the waiting client used {cpu:?} of CPU in {wall:?}");
}

/// Every shared-memory segment and socket a tlpm service creates is owner-only (no group or
/// other permission bits). iceoryx2's own 16-byte `*.global_mgmt` file (created once per
/// machine, holding no service data) is the one exception, and is named so.
#[test]
fn the_services_shared_memory_and_sockets_are_owner_only() {
    let _shared = shared();
    let service = unique("perms");
    let before = std::time::SystemTime::now() - Duration::from_secs(1);
    let _server = Server::start(&service, None);
    let mut c = Client::connect(&service).unwrap();
    c.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let mut checked = 0;
    let mut walk = vec![std::path::PathBuf::from("/dev/shm"), std::path::PathBuf::from("/tmp/iceoryx2")];
    while let Some(dir) = walk.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries.flatten() {
            let Ok(meta) = std::fs::symlink_metadata(e.path()) else { continue };
            let name = e.file_name().to_string_lossy().to_string();
            if meta.is_dir() {
                walk.push(e.path());
                continue;
            }
            if !name.starts_with("iox2_") || name.ends_with("global_mgmt") || meta.modified().unwrap() < before {
                continue;
            }
            let mode = meta.permissions().mode() & 0o777;
            assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", e.path().display());
            assert_eq!(meta.uid(), current_uid(), "{} is not ours", e.path().display());
            checked += 1;
        }
    }
    assert!(checked >= 5, "found only {checked} iceoryx2 files of this service");
}

/// A client running as another user (uid 65534 via `setpriv`) cannot reach the service: exit 2
/// with a message that says why. Needs root and `setpriv` to switch users: without them it
/// fails, unless `TLPM_ALLOW_SKIP=1` lets it skip (loudly).
#[test]
fn a_client_of_another_user_cannot_connect() {
    let _shared = shared();
    let Some(other) = OtherUser::new("to run a client as another user") else { return };
    let service = unique("other-user");
    let _server = Server::start(&service, None);
    // The same user connects (the service is up) ...
    assert_eq!(tlpm(&["info", "--service", &service], "").0, Some(0));
    // ... another one does not.
    let o = other.tlpm(&["info", "--service", &service]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("another user") || err.contains("no tlpm-server"), "{err}");
}

/// The CPUs the thread `tid` of process `pid` may run on (`Cpus_allowed_list`).
fn cpus_allowed(pid: u32, tid: u32) -> String {
    let status = std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/status")).unwrap();
    status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:")).unwrap().trim().to_string()
}

/// The period in µs of a "periodic client learned" log line of the server.
fn learned_period_us(line: &str) -> Option<u64> {
    let rest = line.split("periodic client learned: period ").nth(1)?;
    rest.split(' ').next()?.parse().ok()
}

/// A periodic caller is learned by the server (it logs the period), every answer stays right
/// while the schedule adapts, a caller that changes its rhythm is learned again at the new
/// period, and one that calls back to back and then stops is forgotten. While the caller is
/// periodic (and pinned to CPU 0) the serving thread keeps off CPU 0; idle, it blocks off the
/// CPU of the client it served last.
///
/// Each step waits for the server's own event (a log line, the thread's affinity) with a
/// deadline of seconds, instead of asserting the state at a fixed instant: a rhythm is learned
/// from 8 regular bursts, and on a loaded VM the first regular run of 8 may come late (this
/// test failed 1 run in 3 when it looked at a fixed 2.5 s).
#[test]
fn a_periodic_client_is_learned_and_served_through_rhythm_changes() {
    let _exclusive = exclusive();
    let service = unique("periodic");
    let (server, log) = Server::start_logged(&service, &["--stats-secs", "1", "--lead-us", "150"]);
    let pid = server.child.id();
    let everywhere = cpus_allowed(pid, pid);
    let two_cpus = nix::sched::sched_getaffinity(nix::unistd::Pid::from_raw(0))
        .is_ok_and(|s| s.is_set(0).unwrap_or(false) && (1..64).any(|k| s.is_set(k).unwrap_or(false)));
    if two_cpus {
        let mut only0 = nix::sched::CpuSet::new();
        only0.set(0).unwrap();
        nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &only0).unwrap();
    } else {
        eprintln!("a_periodic_client_is_learned…: one CPU only: the affinity checks are skipped");
    }
    let g = tlpm_core::Geometry::default();
    let mut c = Client::connect(&service).unwrap();
    let mut calls = 0usize;
    let mut seen: Vec<String> = Vec::new();
    // Calls every `period_ms` (absolute deadlines) until `done` holds for a server log line
    // (or, with `affinity`, for the serving thread's CPU list), at most `secs`; every answer
    // is checked against the local core.
    let mut periodic = |c: &mut Client, period_ms: u64, secs: u64, done: &dyn Fn(&str) -> bool, affinity: bool| {
        let start = Instant::now();
        let period = Duration::from_millis(period_ms);
        for k in 0.. {
            let due = start + period * k as u32;
            if let Some(w) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(w);
            }
            let pose = [(k % 50) as f64, -10.0, 20.0, 1.0, 0.0, 0.0, 0.0];
            let out = c.call(Op::Ik, 1, &pose).unwrap();
            let want = g.ik_array(&pose);
            assert_eq!(&out[..6], &want.inputs.to_array(), "call {k}");
            assert_eq!(out[6], want.status.0 as f64);
            calls += 1;
            let fresh: Vec<String> = log.try_iter().collect();
            seen.extend(fresh.iter().cloned());
            let hit = if affinity { done(&cpus_allowed(pid, pid)) } else { fresh.iter().any(|l| done(l)) };
            if hit {
                return;
            }
            assert!(start.elapsed() < Duration::from_secs(secs), "not within {secs} s at {period_ms} ms: {seen:#?}");
        }
    };
    // 2 ms: learned.
    let near = |want: u64| move |l: &str| learned_period_us(l).is_some_and(|p| p.abs_diff(want) * 10 <= want);
    periodic(&mut c, 2, 10, &near(2000), false);
    if two_cpus {
        // While it keeps its rhythm, the serving thread leaves its CPU.
        periodic(&mut c, 2, 5, &|cpus| !cpus.split(',').any(|r| r.starts_with('0')), true);
    }
    // Another rhythm (5 ms): learned again at its period.
    periodic(&mut c, 5, 10, &near(5000), false);
    // Back to back, then silence: forgotten, and the serving thread may run anywhere again.
    for k in 0..500 {
        let pose = [(k % 50) as f64, -10.0, 20.0, 1.0, 0.0, 0.0, 0.0];
        assert_eq!(c.call(Op::Ik, 1, &pose).unwrap()[..6], g.ik_array(&pose).inputs.to_array());
    }
    // (The back-to-back calls may be learned as a rhythm of their own and forgotten in the
    // silence after them: wait until the last event is a forgetting that leaves none, and
    // stays the last for 300 ms.)
    let last_leaves_none = |seen: &[String]| {
        seen.iter()
            .rev()
            .find(|l| l.contains("periodic client learned") || l.contains("periodic client forgotten"))
            .is_some_and(|l| l.contains("periodic client forgotten: 0 periodic clients"))
    };
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut since: Option<Instant> = None;
    loop {
        seen.extend(log.try_iter());
        since = if last_leaves_none(&seen) { since.or(Some(Instant::now())) } else { None };
        if since.is_some_and(|t| t.elapsed() > Duration::from_millis(300)) {
            break;
        }
        assert!(Instant::now() < deadline, "not forgotten within 5 s: {seen:#?}");
        std::thread::sleep(Duration::from_millis(20));
    }
    if two_cpus {
        // Idle, the serving thread blocks off the CPU of the client it served last (CPU 0);
        // once a client calls from CPU 1, it blocks off CPU 1 instead.
        let off = |cpu: char, cpus: &str| !cpus.split(',').any(|r| r.starts_with(cpu));
        let wait_for = |what: &str, done: &dyn Fn(&str) -> bool| {
            let deadline = Instant::now() + Duration::from_secs(5);
            while !done(&cpus_allowed(pid, pid)) {
                assert!(Instant::now() < deadline, "{what}: {} (at start: {everywhere})", cpus_allowed(pid, pid));
                std::thread::sleep(Duration::from_millis(20));
            }
        };
        wait_for("idle, off CPU 0", &|c| off('0', c));
        let s = service.clone();
        std::thread::spawn(move || {
            let mut only1 = nix::sched::CpuSet::new();
            only1.set(1).unwrap();
            nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &only1).unwrap();
            let mut c = Client::connect(&s).unwrap();
            c.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
        })
        .join()
        .unwrap();
        wait_for("idle after a call from CPU 1, off CPU 1", &|c| {
            c.split(',').all(|r| r.starts_with('0')) && c != everywhere
        });
    }
    // A stats line counts no periodic client (within a few stats periods).
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut stats = Vec::new();
    while !stats.last().is_some_and(|l: &String| l.contains(" 0 periodic clients")) {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(!left.is_zero(), "no stats line with 0 periodic clients within 5 s: {stats:#?}");
        if let Ok(l) = log.recv_timeout(left)
            && l.contains("stats:")
        {
            stats.push(l);
        }
    }
    // Two rhythms learned from at least 8 bursts each.
    assert!(calls >= 16, "{calls} calls");
    eprintln!("{calls} periodic calls; the server's log: {seen:#?}");
}

/// `Client::connect` tells its failures apart, each with its own variant (and the iceoryx2
/// cause as the source where there is one): a bad name, no server, a service of the same name
/// made with other types (another protocol build or iceoryx2 version), a service whose
/// resources are damaged, and a server that refuses this client's protocol version.
#[test]
fn connect_errors_tell_apart_why_a_service_cannot_be_used() {
    let _shared = shared();
    use iceoryx2::prelude::*;
    use std::error::Error;
    use tlpm_client::{ConnectError, report};
    use tlpm_wire::names::{request_event_name, service_name, wake_service_name};
    // A bad name and a missing server.
    assert!(matches!(Client::connect("no/slashes"), Err(ConnectError::BadName(_))));
    let missing = unique("connect-missing");
    match Client::connect(&missing) {
        Err(ConnectError::NoServer { service }) => assert_eq!(service, missing),
        other => panic!("expected NoServer, got {other:?}"),
    }
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    // The same service name, other payload types.
    let other_types = unique("connect-types");
    let sname = ServiceName::new(&service_name(&other_types)).unwrap();
    let _svc = node.service_builder(&sname).request_response::<[u8], [u8]>().create().unwrap();
    match Client::connect(&other_types) {
        Err(e @ ConnectError::Incompatible { .. }) => {
            assert!(e.source().is_some(), "the iceoryx2 cause is kept");
            assert!(report(&e).contains("incompatible"), "{}", report(&e));
        }
        other => panic!("expected Incompatible, got {other:?}"),
    }
    // A server that answers every request with a protocol-version refusal.
    let old = unique("connect-version");
    let sname = ServiceName::new(&service_name(&old)).unwrap();
    let svc = node
        .service_builder(&sname)
        .request_response::<[f64], [f64]>()
        .request_user_header::<RequestHeader>()
        .response_user_header::<tlpm_wire::ResponseHeader>()
        .create()
        .unwrap();
    let server = svc.server_builder().create().unwrap();
    let events: Vec<_> = [wake_service_name(&old), request_event_name(&old)]
        .iter()
        .map(|n| node.service_builder(&ServiceName::new(n).unwrap()).event().create().unwrap())
        .collect();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let connecting = {
        let (old, stop) = (old.clone(), stop.clone());
        std::thread::spawn(move || {
            // (A client stays on the thread that connected it: only the error comes back.)
            let r = Client::connect(&old).map(|_| ());
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            r
        })
    };
    let t0 = Instant::now();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) && t0.elapsed() < Duration::from_secs(20) {
        if let Ok(Some(req)) = server.receive() {
            let h = *req.user_header();
            let resp = req.loan_slice_uninit(0).unwrap();
            let mut resp = resp.write_from_fn(|_| 0.0);
            *resp.user_header_mut() = tlpm_wire::ResponseHeader {
                magic: MAGIC,
                version: PROTOCOL_VERSION + 1,
                op: h.op,
                error: ErrorCode::BadVersion as u32,
                count: 0,
                queued: 0,
                sequence: h.sequence,
                fingerprint: 0,
            };
            resp.send().unwrap();
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    match connecting.join().unwrap() {
        Err(ConnectError::ProtocolVersion { service, ours }) => {
            assert_eq!((service, ours), (old.clone(), PROTOCOL_VERSION));
        }
        other => panic!("expected ProtocolVersion, got {other:?}"),
    }
    drop(events);
    // A service whose description (its static config file) is garbled: corrupted.
    let broken = unique("connect-corrupt");
    let sname = ServiceName::new(&service_name(&broken)).unwrap();
    let svc = node.service_builder(&sname).request_response::<[f64], [f64]>().create().unwrap();
    let file = format!("/tmp/iceoryx2/services/iox2_{}.service", svc.service_hash().as_str());
    assert!(std::path::Path::new(&file).is_file(), "{file}: no static config");
    std::fs::write(&file, b"not a service description").unwrap();
    match Client::connect(&broken) {
        Err(e @ ConnectError::Corrupted { .. }) => assert!(e.source().is_some()),
        other => panic!("expected Corrupted, got {other:?}"),
    }
}

/// A large batch is answered a range at a time, and another client's small calls are answered
/// between the ranges: many of them within one large call, every answer (large, ranged, and
/// small) equal to the in-process kernels bit for bit.
#[test]
fn small_calls_are_answered_between_the_ranges_of_a_large_batch() {
    let _exclusive = exclusive();
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use tlpm_core::ops::{Kernel, Scratch};
    let service = unique("ranges");
    let (_server, log) = Server::start_logged(&service, &["--threads", "2", "--stats-secs", "1"]);
    let g = tlpm_core::Geometry::default();
    // 3000 FK-all rows: about 12 ms of kernel work in 80 ranges.
    let n = 3000;
    let poses = tlpm_core::sample::pose_columns(&tlpm_core::sample::sample_poses(n, 31, 120.0, 0.3));
    let mut ik = vec![0.0; Kernel::Ik.output_len(n)];
    Kernel::Ik.run(&g, n, &poses, &mut ik, &mut Scratch::default());
    let joints = ik[..6 * n].to_vec();
    let mut want = vec![0.0; Kernel::FkAll.output_len(n)];
    Kernel::FkAll.run(&g, n, &joints, &mut want, &mut Scratch::default());
    let (small_done, in_big) = (std::sync::Arc::new(AtomicUsize::new(0)), std::sync::Arc::new(AtomicBool::new(false)));
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let (s, done, big, halt) = (service.clone(), small_done.clone(), in_big.clone(), stop.clone());
    let small = std::thread::spawn(move || {
        let mut c = Client::connect(&s).unwrap();
        let g = tlpm_core::Geometry::default();
        let (mut during, mut k) = (0usize, 0usize);
        while !halt.load(Ordering::Acquire) {
            let pose = [(k % 60) as f64 - 30.0, 5.0, -10.0, 1.0, 0.0, 0.0, 0.0];
            let started_in_big = big.load(Ordering::Acquire);
            let out = c.call(Op::Ik, 1, &pose).unwrap();
            assert_eq!(&out[..6], &g.ik_array(&pose).inputs.to_array(), "small call {k}");
            if started_in_big && big.load(Ordering::Acquire) {
                during += 1;
            }
            done.fetch_add(1, Ordering::Release);
            k += 1;
        }
        during
    });
    let mut c = Client::connect(&service).unwrap();
    while small_done.load(Ordering::Acquire) < 10 {
        std::thread::sleep(Duration::from_millis(1));
    }
    for _ in 0..5 {
        in_big.store(true, Ordering::Release);
        let out = c.call(Op::FkAll, n, &joints).unwrap();
        in_big.store(false, Ordering::Release);
        assert!(out.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "a ranged FK-all answer differs");
        // And a large IK batch (3000 rows: below two ranges of 5000, answered whole).
        let out = c.call(Op::Ik, n, &poses).unwrap();
        assert!(out.iter().zip(&ik).all(|(a, b)| a.to_bits() == b.to_bits()), "a ranged IK answer differs");
    }
    stop.store(true, Ordering::Release);
    let during = small.join().unwrap();
    // The server counts what it answered between ranges (in its stats line, once a second):
    // at least one per large FK-all call. (Counted on the client side, 37–260 small calls fell
    // inside the five large calls, and 13 with the ranges turned off: a count too close to
    // assert on a loaded machine.)
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut between = 0;
    let mut seen = Vec::new();
    while between < 5 {
        let line = log.recv_timeout(deadline.saturating_duration_since(Instant::now()));
        let line = line.unwrap_or_else(|_| {
            panic!("{between} small requests answered between ranges ({during} on the client side): {seen:#?}")
        });
        seen.push(line.clone());
        if let Some(n) = line.split(" small requests answered between").next().and_then(|l| l.rsplit(' ').next()) {
            between += n.parse::<u64>().unwrap_or(0);
        }
    }
}
