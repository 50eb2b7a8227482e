//! Standalone round-trip benchmark of the whole system: starts the release `tlpm-server`, then
//! measures IK round trips for batch sizes 1, 64, 4096, 65536 (warm-up, then p50/p99/p99.9/max)
//! next to a raw iceoryx2 echo, a Unix-socket echo of the same bytes and the in-process kernel,
//! then periodic callers (1 ms, 2 ms, 10 ms) and 8 and 16 concurrent callers: the plan of
//! `tlpm bench` without flags.
//!
//! `cargo bench --bench roundtrip` (add `-- --json` for JSON).

use tlpm::child::ChildServer;

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    let exe = std::path::Path::new(env!("CARGO_BIN_EXE_tlpm-server"));
    let server = ChildServer::spawn(exe, &[], &format!("bench-{}", std::process::id())).expect("start tlpm-server");
    let mut client = tlpm_client::Client::connect(&server.service).expect("connect");
    let cases = tlpm::cli::bench::run(&mut client, &tlpm::cli::bench::BenchPlan::default()).expect("bench");
    drop(client);
    drop(server); // SIGTERM, then wait
    tlpm::cli::bench::print(&cases, json);
}
