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

/// The iceoryx2 segments in /dev/shm.
fn shm_segments() -> std::collections::HashSet<std::path::PathBuf> {
    std::fs::read_dir("/dev/shm").unwrap().flatten().map(|e| e.path()).collect()
}

/// What a SIGKILLed crowd left beside a live service: dead nodes, and a service of their own
/// whose dynamic storage is empty.
struct Leftovers {
    /// The crowd's own service.
    own: String,
    /// Its dynamic storage.
    empty: std::path::PathBuf,
}

impl Leftovers {
    /// Empties the storage again (or makes it again, once removed), two seconds old: as a
    /// process killed between `shm_open` and `ftruncate` leaves it.
    fn plant(&self) {
        let f = std::fs::OpenOptions::new().write(true).create(true).truncate(true).open(&self.empty).unwrap();
        f.set_modified(std::time::SystemTime::now() - Duration::from_secs(2)).unwrap();
    }
}

/// Dead nodes in a crowd: hundreds (the state that once hung a client's drop for 15 minutes
/// had 225). (Each node the crowd makes costs more than the one before: 300 took 9 s.)
const CROWD: &str = "200";

/// Builds the state a SIGKILLed crowd leaves beside the live service `service`: [`CROWD`]
/// dead nodes (4 of them with client ports and unanswered requests on `service`) and a service
/// of their own whose dynamic storage is empty ([`Leftovers::plant`]).
fn crowd_leftovers(service: &str) -> Leftovers {
    let before = shm_segments();
    let mut rogue = Command::new(env!("CARGO_BIN_EXE_tlpm-rogue"))
        .args(["--service", service, "--hold", CROWD])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = rogue.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let line = rx.recv_timeout(Duration::from_secs(60));
    let _ = rogue.kill();
    let o = rogue.wait_with_output().unwrap();
    let line =
        line.unwrap_or_else(|_| panic!("tlpm-rogue --hold did not hold: {}", String::from_utf8_lossy(&o.stderr)));
    let own = line.rsplit(' ').next().unwrap().to_string();
    let mut emptied: Vec<_> =
        shm_segments().difference(&before).filter(|p| p.extension().is_some_and(|x| x == "dynamic")).cloned().collect();
    assert_eq!(emptied.len(), 1, "the own service's dynamic storage: {emptied:?}");
    let left = Leftovers { own, empty: emptied.remove(0) };
    left.plant();
    left
}

/// Runs `f` on a thread of its own; fails unless it returns within `limit`.
fn within<T: Send + 'static>(limit: Duration, what: &str, f: impl FnOnce() -> T + Send + 'static) -> (T, Duration) {
    let (tx, rx) = std::sync::mpsc::channel();
    let t0 = Instant::now();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    let v = rx.recv_timeout(limit).unwrap_or_else(|_| panic!("{what} did not finish within {limit:?}"));
    (v, t0.elapsed())
}

/// With hundreds of dead nodes on the machine and a storage that a killed process left empty
/// (iceoryx2 0.10 waits forever on one: docs/realtime.md), a connect, a call, a drop, the
/// dead-node cleanup, a server's start and a running server's cleanup thread each finish within
/// a second, and the running server serves on.
#[test]
fn leftovers_of_killed_processes_never_make_connect_drop_start_or_cleanup_wait() {
    let _exclusive = exclusive();
    let service = unique("leftovers");
    // No cleanup thread: each step below meets the leftovers itself.
    let mut server = Server::start_with(&service, None, &["--cleanup-ms", "0"]);
    let limit = Duration::from_secs(1);
    let mut report = Vec::new();
    // The dead-node cleanup itself.
    crowd_leftovers(&service);
    let (cleaned, t) = within(limit, "cleanup_dead_nodes", tlpm_wire::nodes::cleanup_dead_nodes);
    assert!(cleaned.nodes >= 200 && cleaned.segments >= 1, "{cleaned:?}");
    report.push(("cleanup of the dead nodes", t));
    // A connect to the service whose storage is empty: an error, at once. (iceoryx2 scans for
    // dead nodes at every node creation, service open and node drop too: the crowd first.)
    let left = crowd_leftovers(&service);
    let own = left.own.clone();
    let (r, t) = within(limit, "a connect to the emptied service", move || Client::connect(&own).map(|_| ()));
    assert!(r.is_err());
    report.push(("connect to the emptied service", t));
    // A connect and a call to the live service, then the client's drop, on a thread of their
    // own (a client stays on its thread).
    let left = crowd_leftovers(&service);
    let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
    let (done_tx, done_rx) = std::sync::mpsc::channel::<&'static str>();
    let s = service.clone();
    std::thread::spawn(move || {
        let mut c = Client::connect(&s).unwrap();
        c.call(Op::Ik, 1, &HOME).unwrap();
        let _ = done_tx.send("connect and call");
        let _ = go_rx.recv();
        drop(c);
        let _ = done_tx.send("drop");
    });
    for step in ["connect and call", "drop"] {
        if step == "drop" {
            left.plant();
            go_tx.send(()).unwrap();
        }
        let t0 = Instant::now();
        let done = done_rx.recv_timeout(limit).unwrap_or_else(|_| panic!("{step} did not finish within {limit:?}"));
        assert_eq!(done, step);
        report.push((step, t0.elapsed()));
    }
    // A server's start (its own cleanup first).
    crowd_leftovers(&service);
    let other = unique("leftovers-start");
    let t0 = Instant::now();
    let mut second = Server::start(&other, None);
    let t = t0.elapsed();
    assert!(t < limit, "tlpm-server took {t:?} to be ready");
    report.push(("server start to ready", t));
    second.terminate();
    assert_eq!(server.terminate(), Some(0));
    // A running server's cleanup thread: its next pass removes them within a second, and the
    // server answers meanwhile.
    let third = unique("leftovers-cleanup");
    let (mut server, log) = Server::start_logged(&third, &["--cleanup-ms", "1000"]);
    // (Connected first: iceoryx2 removes dead nodes itself whenever a node is created, so a
    // connect after the crowd would leave the server's pass nothing to do.)
    let mut c = Client::connect(&third).unwrap();
    crowd_leftovers(&third);
    let t0 = Instant::now();
    c.call(Op::Ik, 1, &HOME).unwrap();
    let bound = Duration::from_secs(1) + limit;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(log.iter().find(|l| l.contains("removed resources of dead nodes")));
    });
    let line = rx.recv_timeout(bound).unwrap_or_else(|_| panic!("no cleanup pass within {bound:?}"));
    assert!(line.is_some_and(|l| l.contains("removed")));
    report.push(("running server's cleanup pass (period 1 s)", t0.elapsed()));
    c.call(Op::Ik, 1, &HOME).unwrap();
    assert_eq!(server.terminate(), Some(0));
    eprintln!("{report:?}");
}
