//! Faults and hostile load against a real `tlpm-server`: a raw-iceoryx2 rogue storm next to
//! well-behaved clients, and a SIGKILL campaign (100 client kills mid-request, 10 server kills
//! under load) that must leak no slot and end, after a clean stop, with nothing of the service
//! left in iceoryx2.

mod common;
use common::*;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tlpm_client::{Client, Transport};
use tlpm_wire::Op;
use tlpm_wire::names::{client_node_name, server_node_name, service_name};

const HOME: [f64; 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];

fn spawn_soak(service: &str, seconds: &str, clients: &str, seed: u64) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_tlpm"))
        .args(["soak", "--service", service, "--seconds", seconds, "--clients", clients, "--seed", &seed.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits for a child at most `limit`, then kills it and fails with what it printed: a hung
/// client must fail the test with a reason, not stall the suite.
fn output_within(mut child: std::process::Child, limit: Duration, what: &str) -> std::process::Output {
    let deadline = Instant::now() + limit;
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "{what} still running after {limit:?}, killed: {} {}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn a_rogue_storm_leaves_well_behaved_clients_correct() {
    let _exclusive = exclusive();
    let service = unique("storm");
    // The storm is a number of rounds, not a time: on a loaded 2-core machine its pace varies
    // 2x from run to run (38-100 rounds in 4 s), so a timed storm was sometimes too mild to
    // mean anything. Waves of soak clients call for as long as the rogue runs.
    let _server = Server::start_with(&service, None, &["--nice", "0"]);
    let mut rogue = Command::new(env!("CARGO_BIN_EXE_tlpm-rogue"))
        .args(["--service", &service, "--rounds", "60", "--seconds", "120"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut waves = 0;
    loop {
        let soaks: Vec<_> = (0..2).map(|k| spawn_soak(&service, "1", "2", waves * 2 + k)).collect();
        for s in soaks {
            // A 1-second soak; 60 s allows for a loaded machine, not for a hang.
            let o = output_within(s, Duration::from_secs(60), "a 1 s soak client");
            let out = String::from_utf8_lossy(&o.stdout);
            assert!(o.status.success(), "soak failed: {out} {}", String::from_utf8_lossy(&o.stderr));
            assert!(out.contains("lost 0, mismatched 0"), "{out}");
        }
        waves += 1;
        if rogue.try_wait().unwrap().is_some() {
            break;
        }
    }
    let o = output_within(rogue, Duration::from_secs(150), "the rogue (120 s deadline of its own)");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out} {}", String::from_utf8_lossy(&o.stderr));
    let rounds: u64 = out.split_whitespace().nth(1).unwrap().parse().unwrap();
    let garbage: u64 = out.split_whitespace().nth(4).unwrap().parse().unwrap();
    assert!(rounds >= 60 && garbage >= 300, "the storm ended early (120 s deadline): {out}");
    eprintln!("{out} beside {waves} waves of soak clients");
    // The server serves on, with every slot back.
    let mut c = Client::connect(&service).unwrap();
    assert_eq!(c.call(Op::Ik, 1, &HOME).unwrap()[6], 0.0);
}

/// Whether any iceoryx2 node of this service (server or client, alive or dead) is left.
fn nodes_left(service: &str) -> Vec<String> {
    let names = [server_node_name(service), client_node_name(service)];
    let mut left = vec![];
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        let (kind, details) = match &state {
            NodeState::Alive(v) => ("alive", v.details().clone()),
            NodeState::Dead(v) => ("dead", v.details().clone()),
            _ => return CallbackProgression::Continue,
        };
        if let Some(d) = details
            && names.iter().any(|n| d.name().as_str() == n)
        {
            left.push(format!("{kind} {}", d.name()));
        }
        CallbackProgression::Continue
    });
    left
}

fn service_exists(service: &str) -> bool {
    let name: ServiceName = service_name(service).as_str().try_into().unwrap();
    ipc::Service::does_exist(&name, Config::global_config(), MessagingPattern::RequestResponse).unwrap()
}

#[test]
fn a_sigkill_campaign_leaks_no_slot_and_a_clean_stop_leaves_nothing() {
    let _exclusive = exclusive();
    let service = unique("sigkill");
    let slots = 8;
    let extra = ["--max-clients", "8"];
    let mut server = Server::start_with(&service, None, &extra);
    // 100 clients killed mid-request, five at a time, each after 100–250 ms of load.
    let mut rng = tlpm_core::sample::SplitMix(3);
    for wave in 0..20 {
        let mut kids: Vec<_> = (0..5).map(|k| spawn_soak(&service, "30", "1", wave * 5 + k)).collect();
        std::thread::sleep(Duration::from_millis(100 + rng.next_u64() % 150));
        for k in kids.iter_mut() {
            k.kill().unwrap();
        }
        for mut k in kids {
            k.wait().unwrap();
        }
    }
    // Their slots come back with the server's next cleanup (every second): all 8 connect and
    // are served, a 9th is refused.
    std::thread::sleep(Duration::from_millis(1500));
    let mut clients: Vec<Client> =
        (0..slots).map(|i| Client::connect(&service).unwrap_or_else(|e| panic!("slot {i} leaked: {e}"))).collect();
    for c in clients.iter_mut() {
        assert_eq!(c.call(Op::Ik, 1, &HOME).unwrap()[6], 0.0);
    }
    assert!(Client::connect(&service).is_err(), "a 9th client got a slot on an 8-slot server");
    drop(clients);

    // 10 server kills under load: two client threads call without pause; each must see its
    // error within 1 s of the kill, then reconnect to the restarted server and be served.
    let stop = Arc::new(AtomicBool::new(false));
    let served = Arc::new([AtomicU64::new(0), AtomicU64::new(0)]);
    let errors: Arc<Mutex<Vec<(usize, Instant)>>> = Arc::default();
    let threads: Vec<_> = (0..2)
        .map(|t| {
            let (service, stop, served, errors) = (service.clone(), stop.clone(), served.clone(), errors.clone());
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let Ok(mut c) = Client::connect(&service) else {
                        std::thread::sleep(Duration::from_millis(5));
                        continue;
                    };
                    loop {
                        match c.call(Op::Ik, 1, &HOME) {
                            Ok(out) => {
                                assert_eq!(out[6], 0.0);
                                served[t].fetch_add(1, Ordering::Relaxed);
                            }
                            Err(_) => {
                                errors.lock().unwrap().push((t, Instant::now()));
                                break;
                            }
                        }
                        if stop.load(Ordering::Relaxed) {
                            return;
                        }
                    }
                }
            })
        })
        .collect();
    for round in 0..10 {
        // Both threads served by this server instance before it dies.
        let base = [0, 1].map(|t| served[t].load(Ordering::Relaxed));
        let t0 = Instant::now();
        while (0..2).any(|t| served[t].load(Ordering::Relaxed) < base[t] + 20) {
            assert!(t0.elapsed() < Duration::from_secs(20), "round {round}: clients did not reconnect");
            std::thread::sleep(Duration::from_millis(2));
        }
        let seen = errors.lock().unwrap().len();
        server.kill9();
        let killed = Instant::now();
        while errors.lock().unwrap().len() < seen + 2 {
            assert!(killed.elapsed() < Duration::from_secs(5), "round {round}: a client never noticed");
            std::thread::sleep(Duration::from_millis(1));
        }
        for &(t, at) in &errors.lock().unwrap()[seen..] {
            let late = at.duration_since(killed);
            assert!(late < Duration::from_secs(1), "round {round}: client {t} noticed after {late:?}");
        }
        server = Server::start_with(&service, None, &extra);
    }
    // Served again after the last restart, then everyone leaves.
    let base = [0, 1].map(|t| served[t].load(Ordering::Relaxed));
    let t0 = Instant::now();
    while (0..2).any(|t| served[t].load(Ordering::Relaxed) < base[t] + 20) {
        assert!(t0.elapsed() < Duration::from_secs(20), "clients did not reconnect after the last restart");
        std::thread::sleep(Duration::from_millis(2));
    }
    stop.store(true, Ordering::Relaxed);
    for t in threads {
        t.join().unwrap();
    }
    // A clean stop (SIGTERM) leaves no node and no service of this name in iceoryx2.
    assert_eq!(server.terminate(), Some(0));
    assert!(!service_exists(&service), "the service outlived a clean stop");
    let left = nodes_left(&service);
    assert!(left.is_empty(), "iceoryx2 nodes left after a clean stop: {left:?}");
}
