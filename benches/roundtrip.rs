//! Standalone round-trip benchmark of the whole system: starts the release `tlpm-server`, then
//! measures IK round trips for batch sizes 1, 64, 4096, 65536 (warm-up, then p50/p99/p99.9/max)
//! next to a raw iceoryx2 echo, a Unix-socket echo of the same bytes and the in-process kernel.
//!
//! `cargo bench --bench roundtrip` (add `-- --json` for JSON).

use std::io::BufRead;
use std::process::{Command, Stdio};

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    let service = format!("bench-{}", std::process::id());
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
    let cases = tlpm_client::bench::run_cases(&mut client, &[1, 64, 4096, 65536], 1.0).expect("bench");
    drop(client);
    let _ = Command::new("kill").args(["-TERM", &server.id().to_string()]).status();
    let _ = server.wait();
    tlpm_client::bench::print(&cases, json);
}
