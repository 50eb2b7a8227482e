//! Standalone benchmark: what it costs on this machine to wake a thread that blocked, the
//! price of every hand-off that is not a spin (a server thread splitting a batch with a sleeping
//! helper, a client blocking on its listener, a Unix socket's reader).
//!
//! A helper thread parks (`std::thread::park`, a futex wait); the main thread spins for a gap of
//! 5 µs to 1 ms, unparks it and spins until the helper has stamped the time it ran. The wake-up
//! latency is that stamp minus the unpark, p50 and p90 of 300 wakes per gap. On a virtual
//! machine an idle vCPU halts, and waking it goes through the host: the Linux guest's
//! `cpuidle-haltpoll` driver polls for `guest_halt_poll_ns` before halting, and that setting
//! (printed when present) decides most of the figure.
//!
//! `cargo bench --bench wake`

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Wake-up latencies (ns) of `wakes` unparks after spinning `gap` each.
fn wakes(gap: Duration, wakes: usize) -> Vec<u64> {
    const QUIT: u64 = u64::MAX;
    let t0 = Instant::now();
    // `go`: 1 when a wake is due, QUIT to end; `stamp`: when the helper ran (ns since t0, 0: not yet).
    let (go, stamp) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let helper = {
        let (go, stamp) = (go.clone(), stamp.clone());
        std::thread::spawn(move || {
            loop {
                std::thread::park();
                match go.swap(0, Ordering::AcqRel) {
                    QUIT => break,
                    1 => stamp.store(t0.elapsed().as_nanos() as u64, Ordering::Release),
                    _ => {} // a spurious wake-up
                }
            }
        })
    };
    let mut lat = Vec::with_capacity(wakes);
    for _ in 0..wakes {
        let start = Instant::now();
        while start.elapsed() < gap {
            std::hint::spin_loop();
        }
        stamp.store(0, Ordering::Release);
        let sent = t0.elapsed().as_nanos() as u64;
        go.store(1, Ordering::Release);
        helper.thread().unpark();
        let ran = loop {
            let s = stamp.load(Ordering::Acquire);
            if s != 0 {
                break s;
            }
            std::hint::spin_loop();
        };
        lat.push(ran.saturating_sub(sent));
    }
    go.store(QUIT, Ordering::Release);
    helper.thread().unpark();
    helper.join().expect("helper thread");
    lat.sort_unstable();
    lat
}

fn main() {
    let poll = std::fs::read_to_string("/sys/module/haltpoll/parameters/guest_halt_poll_ns")
        .map(|s| format!("guest_halt_poll_ns = {}", s.trim()))
        .unwrap_or_else(|_| "no cpuidle-haltpoll driver".into());
    println!("thread wake-up after a gap ({poll})");
    println!("{:>8} {:>10} {:>10}", "gap_us", "p50_ns", "p90_ns");
    for gap_us in [5u64, 20, 50, 100, 300, 1000] {
        let lat = wakes(Duration::from_micros(gap_us), 300);
        println!("{gap_us:>8} {:>10} {:>10}", lat[lat.len() / 2], lat[lat.len() * 9 / 10]);
    }
}
