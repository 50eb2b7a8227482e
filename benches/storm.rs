//! Standalone benchmark: single-pose IK round trips of a well-behaved client, quiet and while
//! a `tlpm-rogue` process storms the same server with raw-iceoryx2 connects, disconnects,
//! garbage and unread requests. Alternates quiet and storm phases (3 each, 20 000 calls per
//! phase) and prints the median p50/p99/p99.9 of each kind and the storm/quiet ratios.
//!
//! `cargo bench --bench storm [-- --rate N]` (`--rate`: rogue rounds per second, 0 = flat out).

use std::io::BufRead;
use std::process::{Command, Stdio};
use std::time::Instant;
use tlpm_client::protocol::Op;

fn percentiles(mut t: Vec<u64>) -> [u64; 3] {
    t.sort_unstable();
    [0.5, 0.99, 0.999].map(|q| t[((t.len() as f64 * q) as usize).min(t.len() - 1)])
}

fn median(mut v: Vec<u64>) -> u64 {
    v.sort_unstable();
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rate = args.iter().position(|a| a == "--rate").and_then(|i| args.get(i + 1)).cloned().unwrap_or("0".into());
    let service = format!("storm-{}", std::process::id());
    let mut server = Command::new(env!("CARGO_BIN_EXE_tlpm-server"))
        .args(["--service", &service, "--stats-secs", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start tlpm-server");
    let mut line = String::new();
    std::io::BufReader::new(server.stdout.take().unwrap()).read_line(&mut line).unwrap();
    assert!(line.starts_with("ready"), "tlpm-server: {line}");
    let mut client = tlpm_client::service::Client::connect(&service).expect("connect");
    let g = tlpm_core::Geometry::default();
    let mut phase = |calls: usize| {
        let mut times = Vec::with_capacity(calls);
        for i in 0..calls {
            let pose = [(i % 100) as f64, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0];
            let t0 = Instant::now();
            let out = client.call(Op::Ik, 1, &pose).expect("served");
            times.push(t0.elapsed().as_nanos() as u64);
            assert_eq!(&out[..6], &g.ik_array(&pose).inputs.to_array(), "wrong answer");
        }
        percentiles(times)
    };
    phase(5000); // warm-up
    let (mut quiet, mut storm) = (vec![], vec![]);
    let mut rogue_lines = vec![];
    for _ in 0..3 {
        quiet.push(phase(20_000));
        let mut rogue = Command::new(env!("CARGO_BIN_EXE_tlpm-rogue"))
            .args(["--service", &service, "--seconds", "600", "--rate", &rate, "--until-eof"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("start tlpm-rogue");
        std::thread::sleep(std::time::Duration::from_millis(200));
        storm.push(phase(20_000));
        drop(rogue.stdin.take());
        let o = rogue.wait_with_output().unwrap();
        rogue_lines.push(String::from_utf8_lossy(&o.stdout).trim().to_string());
    }
    drop(client);
    let _ = Command::new("kill").args(["-TERM", &server.id().to_string()]).status();
    let _ = server.wait();
    let med = |v: &[[u64; 3]], k: usize| median(v.iter().map(|p| p[k]).collect());
    println!("single-pose IK round trips, 3 × 20 000 per kind, rogue rate {rate}/s (0 = flat out)");
    println!("| phase | p50 | p99 | p99.9 |");
    println!("|---|---:|---:|---:|");
    for (name, v) in [("quiet", &quiet), ("rogue storm", &storm)] {
        println!(
            "| {name} | {:.2} µs | {:.2} µs | {:.2} µs |",
            med(v, 0) as f64 / 1e3,
            med(v, 1) as f64 / 1e3,
            med(v, 2) as f64 / 1e3
        );
    }
    println!(
        "storm / quiet: p50 {:.2}×, p99 {:.2}×, p99.9 {:.2}×",
        med(&storm, 0) as f64 / med(&quiet, 0) as f64,
        med(&storm, 1) as f64 / med(&quiet, 1) as f64,
        med(&storm, 2) as f64 / med(&quiet, 2) as f64
    );
    for l in rogue_lines {
        println!("{l}");
    }
}
