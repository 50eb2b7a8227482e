//! The serving loop allocates nothing of its own in steady state: after a warm-up, thousands
//! of turns that answer every op at several sizes (split batches among them), a periodic
//! client that is learned and scheduled, idle blocks and stats lines reach no allocation on the
//! serving thread but the two that iceoryx2 makes per request.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};
use tlpm_client::{Client, Transport};
use tlpm_core::Geometry;
use tlpm_server::params::ServerParams;
use tlpm_wire::Op;

/// One round of traffic: every op at 1, 7 and 64 rows, IK at 4096 and 20 000 rows (split
/// over the helper), 30 calls at a 1 ms rhythm, and a pause long enough for
/// the server to block on its WaitSet.
fn traffic(c: &mut Client, g: &Geometry) -> u64 {
    let mut requests = 0;
    let pose_cols = |n: usize| -> Vec<f64> {
        let mut v = vec![0.0; 7 * n];
        for r in 0..n {
            v[r] = (r % 40) as f64 - 20.0;
            v[n + r] = 10.0;
            v[2 * n + r] = -5.0;
            v[3 * n + r] = 1.0;
        }
        v
    };
    for n in [1usize, 7, 64, 4096, 20_000] {
        let poses = pose_cols(n);
        let ik = c.call(Op::Ik, n, &poses).unwrap();
        requests += 1;
        assert_eq!(ik.len(), Op::Ik.output_len(n));
        if n > 64 {
            continue;
        }
        // The IK answers (l, phi) are the FK inputs; tracking FK takes the poses as hints.
        let joints = &ik[..6 * n];
        let fk = c.call(Op::FkAll, n, joints).unwrap();
        assert_eq!(fk.len(), Op::FkAll.output_len(n));
        let track: Vec<f64> = joints.iter().chain(&poses).copied().collect();
        assert_eq!(c.call(Op::FkTrack, n, &track).unwrap().len(), Op::FkTrack.output_len(n));
        assert_eq!(c.call(Op::Jacobian, n, &poses).unwrap().len(), Op::Jacobian.output_len(n));
        assert_eq!(c.call(Op::Check, n, &poses).unwrap().len(), Op::Check.output_len(n));
        requests += 4;
    }
    let start = Instant::now();
    for k in 0..30u32 {
        if let Some(w) = (start + Duration::from_millis(k as u64)).checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
        let pose = [1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0];
        let out = c.call(Op::Ik, 1, &pose).unwrap();
        assert_eq!(&out[..6], &g.ik_array(&pose).inputs.to_array());
        requests += 1;
    }
    std::thread::sleep(Duration::from_millis(80));
    requests
}

/// The turns after the warm-up, until `done`.
#[inline(never)]
fn steady(turn: &mut dyn FnMut() -> bool, done: &AtomicBool, turns: &mut u64) {
    while !done.load(Ordering::Acquire) {
        turn();
        *turns += 1;
    }
}

#[test]
fn the_serving_loop_allocates_nothing_in_steady_state() {
    let service = format!("steady-{}", std::process::id());
    let params = ServerParams {
        service: service.clone(),
        threads: 2,
        stats_every: Duration::from_millis(50),
        nice: 0,
        ..ServerParams::default()
    };
    let (warm, done) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
    let (ready_tx, ready_rx) = mpsc::channel();
    let (count_tx, count_rx) = mpsc::channel();
    let (w, d) = (warm.clone(), done.clone());
    let serving = std::thread::Builder::new()
        .name("serving".into())
        .spawn(move || {
            let g = Geometry::default();
            tlpm_server::serve::serve_turns(
                &g,
                &params,
                || ready_tx.send(()).unwrap(),
                |turn| {
                    let mut turns = 0u64;
                    while !w.load(Ordering::Acquire) {
                        turn();
                    }
                    let info = allocation_counter::measure(|| steady(turn, &d, &mut turns));
                    count_tx.send((info, turns)).unwrap();
                },
            )
            .unwrap();
        })
        .unwrap();
    ready_rx.recv_timeout(Duration::from_secs(20)).expect("the server did not start");
    let g = Geometry::default();
    let mut c = Client::connect(&service).unwrap();
    // Warm-up: two rounds (every buffer and table reaches its size).
    traffic(&mut c, &g);
    traffic(&mut c, &g);
    warm.store(true, Ordering::Release);
    let requests: u64 = (0..3).map(|_| traffic(&mut c, &g)).sum();
    done.store(true, Ordering::Release);
    let (info, turns) = count_rx.recv_timeout(Duration::from_secs(20)).expect("the loop did not report");
    drop(c);
    serving.join().unwrap();
    assert!(turns > 1000, "{turns} turns");
    // iceoryx2 0.10 allocates two small blocks per request of its own: an `Arc` of the
    // received `ActiveRequest` (`create_active_request`) and one of the loaned response
    // (`ChunkMutInnerSharedState`), both freed when the request is answered (docs/realtime.md).
    // Anything more is tlpm's, and fails this test.
    assert_eq!(info.count_total, 2 * requests, "{turns} turns, {requests} requests: {info:?}");
    assert!(info.bytes_max <= 2 * 72, "{info:?}");
}
