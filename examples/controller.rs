//! A fixed-rate control loop that uses a `tlpm-server`, the way a controller would: every
//! cycle it computes the IK of its setpoint (a slow circle) and the tracking FK of the joint
//! values it "measures" (here: the IK answer, with the previous pose as the hint), then sleeps
//! until the next absolute deadline. At the end it prints the latency of both calls per cycle
//! (percentiles), how late the loop woke, and how many deadlines it missed.
//!
//! ```sh
//! target/release/tlpm-server --service robot1 &
//! cargo run --release --example controller -- --service robot1 --rate-hz 1000 --seconds 5
//! ```

use std::time::{Duration, Instant};
use tlpm::stats::Percentiles;
use tlpm_client::{Client, Op, Transport};
use tlpm_core::ops::view::{FkTrackOut, IkOut};

fn arg<T: std::str::FromStr>(name: &str, default: T) -> T {
    let args: Vec<String> = std::env::args().collect();
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn main() {
    let service: String = arg("--service", "tlpm".to_string());
    let rate_hz: f64 = arg("--rate-hz", 1000.0);
    let seconds: f64 = arg("--seconds", 5.0);
    let mut client = match Client::connect(&service) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("controller: {e} (start one: tlpm-server --service {service})");
            std::process::exit(2);
        }
    };
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let cycles = (seconds * rate_hz) as usize;
    let (mut latency, mut lateness) = (Vec::with_capacity(cycles), Vec::with_capacity(cycles));
    let (mut missed, mut flagged) = (0usize, 0usize);
    let mut hint = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let start = Instant::now();
    for k in 0..cycles {
        // Absolute deadlines: the rhythm does not drift with the work or the wake-ups.
        let due = start + period * k as u32;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let woke = Instant::now();
        lateness.push(woke.saturating_duration_since(due).as_nanos() as u64);
        // The setpoint: a 40 mm circle at 0.5 Hz, with a small tilt.
        let t = k as f64 * period.as_secs_f64();
        let (s, c) = (std::f64::consts::PI * t).sin_cos();
        let (hs, hc) = (0.05 * s).sin_cos();
        let pose = [40.0 * c, 40.0 * s, 20.0, hc, hs, 0.0, 0.0];
        // IK of the setpoint, in place (no copy of the payloads).
        let inputs =
            client.call_in_place(Op::Ik, 1, |req| req.copy_from_slice(&pose), |out| IkOut::new(out, 1).inputs(0));
        // Tracking FK of the "measured" joints from the previous pose.
        let tracked = inputs.and_then(|x| {
            let mut req = [0.0; 13];
            req[..6].copy_from_slice(&x);
            req[6..].copy_from_slice(&hint);
            client.call(Op::FkTrack, 1, &req)
        });
        match tracked {
            Ok(out) => {
                let tracked = FkTrackOut::new(&out, 1);
                if !tracked.status(0).is_ok() {
                    flagged += 1;
                }
                hint = tracked.pose.row(0);
            }
            Err(e) => {
                eprintln!("controller: cycle {k}: {e}");
                std::process::exit(2);
            }
        }
        let done = Instant::now();
        latency.push(done.duration_since(woke).as_nanos() as u64);
        if done > due + period {
            missed += 1;
        }
    }
    let l = Percentiles::of(&mut latency);
    let w = Percentiles::of(&mut lateness);
    println!(
        "{cycles} cycles at {rate_hz} Hz: IK + tracking FK per cycle p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
        l.p50 as f64 / 1e3,
        l.p99 as f64 / 1e3,
        l.p999 as f64 / 1e3,
        l.max as f64 / 1e3
    );
    println!(
        "wake-up lateness p50 {:.1} µs, p99 {:.1} µs; deadlines missed: {missed}; rows flagged: {flagged}",
        w.p50 as f64 / 1e3,
        w.p99 as f64 / 1e3
    );
}
