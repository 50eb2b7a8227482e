//! Standalone benchmark: single-pose IK round trips of a well-behaved client in three kinds of
//! phase on one server: quiet; next to a CPU burner (`tlpm-rogue --burn`, a busy loop that
//! never touches iceoryx2: the control for CPU contention); and while `tlpm-rogue` storms the
//! server with raw-iceoryx2 connects, disconnects, garbage and unread requests. The kinds take
//! turns, 3 phases of 3 s each (the 1.0 quantile is kept but not printed); prints the median p50/p99/p99.9 per kind, the ratios to quiet
//! and storm ÷ burner (what the storm costs beyond taking a core), and the rogue's counts.
//!
//! A fourth kind, `benches/shm-churn.py` (map and unmap /dev/shm files, no iceoryx2), is the
//! control that shows what shared-memory churn alone does on this VM.
//!
//! `cargo bench --bench storm [-- --rate N]` (`--rate`: rogue rounds per second, 0 = flat out).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tlpm::child::ChildServer;
use tlpm_client::Transport;
use tlpm_wire::Op;

fn percentiles(mut t: Vec<u64>) -> [u64; 4] {
    let p = tlpm::stats::Percentiles::of(&mut t);
    [p.p50, p.p99, p.p999, p.max]
}

fn median(mut v: Vec<u64>) -> u64 {
    v.sort_unstable();
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rate = args.iter().position(|a| a == "--rate").and_then(|i| args.get(i + 1)).cloned().unwrap_or("0".into());
    let exe = std::path::Path::new(env!("CARGO_BIN_EXE_tlpm-server"));
    let server = ChildServer::spawn(exe, &[], &format!("storm-{}", std::process::id())).expect("start tlpm-server");
    let service = server.service.clone();
    let mut client = tlpm_client::Client::connect(&service).expect("connect");
    let g = tlpm_core::Geometry::default();
    let mut phase = |secs: f64| {
        let mut times = Vec::new();
        let end = Instant::now() + Duration::from_secs_f64(secs);
        let mut i = 0usize;
        while Instant::now() < end {
            let pose = [(i % 100) as f64, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0];
            let t0 = Instant::now();
            let out = client.call(Op::Ik, 1, &pose).expect("served");
            times.push(t0.elapsed().as_nanos() as u64);
            assert_eq!(&out[..6], &g.ik_array(&pose).inputs.to_array(), "wrong answer");
            i += 1;
        }
        (percentiles(times), i)
    };
    phase(0.5); // warm-up
    let mut results: [Vec<[u64; 4]>; 4] = Default::default();
    let mut calls = [0usize; 4];
    let mut rogue_lines = vec![];
    for _ in 0..3 {
        for kind in 0..4 {
            let helper = match kind {
                0 => None,
                3 => {
                    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/shm-churn.py");
                    let child = Command::new("python3")
                        .args([script, "3.2"])
                        .stdin(Stdio::piped())
                        .stdout(Stdio::piped())
                        .spawn()
                        .expect("python3 for the shm-churn control");
                    std::thread::sleep(Duration::from_millis(200));
                    Some(child)
                }
                k => {
                    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tlpm-rogue"));
                    cmd.args(["--service", &service, "--seconds", "600", "--rate", &rate, "--until-eof"]);
                    if k == 1 {
                        cmd.arg("--burn");
                    }
                    let child = cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).spawn().expect("start tlpm-rogue");
                    std::thread::sleep(Duration::from_millis(200));
                    Some(child)
                }
            };
            let (p, n) = phase(3.0);
            results[kind].push(p);
            calls[kind] += n;
            if let Some(mut child) = helper {
                drop(child.stdin.take());
                let o = child.wait_with_output().unwrap();
                if kind == 2 {
                    rogue_lines.push(String::from_utf8_lossy(&o.stdout).trim().to_string());
                }
            }
        }
    }
    drop(client);
    drop(server); // SIGTERM, then wait
    let med = |k: usize, q: usize| median(results[k].iter().map(|p| p[q]).collect()) as f64;
    println!("single-pose IK round trips, 3 phases × 3 s per kind, rogue rate {rate}/s (0 = flat out)");
    println!("| phase | calls | p50 | p99 | p99.9 |");
    println!("|---|---:|---:|---:|---:|");
    for (k, name) in
        ["quiet", "CPU burner (control)", "rogue storm", "shm churn, no iceoryx2 (control)"].iter().enumerate()
    {
        println!(
            "| {name} | {} | {:.2} µs | {:.2} µs | {:.2} µs |",
            calls[k],
            med(k, 0) / 1e3,
            med(k, 1) / 1e3,
            med(k, 2) / 1e3
        );
    }
    let ratio = |a: usize, b: usize| [0, 1, 2].map(|q| med(a, q) / med(b, q));
    let (sq, bq, sb) = (ratio(2, 0), ratio(1, 0), ratio(2, 1));
    println!("storm / quiet:  p50 {:.2}×, p99 {:.2}×, p99.9 {:.2}×", sq[0], sq[1], sq[2]);
    println!("burner / quiet: p50 {:.2}×, p99 {:.2}×, p99.9 {:.2}×", bq[0], bq[1], bq[2]);
    println!("storm / burner: p50 {:.2}×, p99 {:.2}×, p99.9 {:.2}×", sb[0], sb[1], sb[2]);
    let cq = ratio(3, 0);
    println!("shm churn / quiet: p50 {:.2}×, p99 {:.2}×, p99.9 {:.2}×", cq[0], cq[1], cq[2]);
    for l in rogue_lines {
        println!("{l}");
    }
}
