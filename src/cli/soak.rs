//! `tlpm soak`: a load run that checks every response.
//!
//! Each client thread sends mixed requests (IK, Jacobian, check, tracking FK, all-solution
//! FK) of random batch sizes, checks the sequence id, op, count and length of every response
//! (inside the client's call) and compares every `sample`-th response (default: every one) with
//! the in-process core bit for bit. A request that errors is *lost*; a response that differs
//! is *mismatched*.

use crate::error::CliError;
use crate::stats::Percentiles;
use std::time::{Duration, Instant};
use tlpm_client::{Client, Connection, Op, Transport, report};
use tlpm_core::ops::Scratch;
use tlpm_core::sample::{SplitMix, pose_columns, sample_poses};
use tlpm_remote::RemoteClient;

/// What one soak run saw.
#[derive(Clone, Debug, Default)]
pub struct SoakReport {
    /// Requests sent.
    pub requests: u64,
    /// Requests without a valid response.
    pub lost: u64,
    /// Responses that differ from the in-process core.
    pub mismatched: u64,
    /// Responses compared with the in-process core.
    pub checked: u64,
    /// Round-trip times in ns.
    pub times_ns: Vec<u64>,
    /// The errors of the lost requests, each with how often it came (a reason for every loss
    /// in the summary).
    pub errors: Vec<(String, u64)>,
}

impl SoakReport {
    /// Counts one lost request with its error.
    fn lose(&mut self, e: &dyn std::fmt::Display) {
        self.lost += 1;
        self.count_error(e.to_string(), 1);
    }

    /// Adds `n` occurrences of the error `text` to [`SoakReport::errors`].
    fn count_error(&mut self, text: String, n: u64) {
        match self.errors.iter_mut().find(|(t, _)| *t == text) {
            Some((_, m)) => *m += n,
            None => self.errors.push((text, n)),
        }
    }
}

/// Where a soak's clients connect.
#[derive(Clone, Debug)]
pub struct Target {
    /// The service name.
    pub service: String,
    /// The gateway's endpoint, for remote clients.
    pub remote: Option<String>,
}

/// Runs one client of `target`: `requests` requests (or until `deadline`).
pub fn soak_client(
    target: &Target,
    requests: u64,
    deadline: Option<Instant>,
    seed: u64,
    sample: u64,
) -> Result<SoakReport, CliError> {
    let timeout = Duration::from_secs(5);
    match &target.remote {
        None => {
            let mut c = Client::connect(&target.service)?;
            c.timeout = timeout;
            Ok(soak_with(&mut c, requests, deadline, seed, sample))
        }
        Some(endpoint) => {
            let mut c = RemoteClient::connect(endpoint, &target.service)?;
            c.timeout = timeout;
            Ok(soak_with(&mut c, requests, deadline, seed, sample))
        }
    }
}

/// The requests of [`soak_client`] through any connection.
fn soak_with<C>(c: &mut C, requests: u64, deadline: Option<Instant>, seed: u64, sample: u64) -> SoakReport
where
    C: Transport + Connection,
    <C as Transport>::Error: std::error::Error + 'static,
{
    let g = c.geometry().clone();
    let mut rng = SplitMix(seed);
    let mut scratch = Scratch::default();
    let mut rep = SoakReport::default();
    // Every op with a kernel, IK three times as often as the others.
    let ops: Vec<Op> =
        [Op::Ik, Op::Ik].into_iter().chain(Op::ALL.into_iter().filter(|op| op.kernel().is_some())).collect();
    while rep.requests < requests && deadline.is_none_or(|d| Instant::now() < d) {
        let op = ops[(rng.next_u64() % ops.len() as u64) as usize];
        let n = if op == Op::FkAll { 1 + (rng.next_u64() % 3) as usize } else { 1 + (rng.next_u64() % 64) as usize };
        let poses = sample_poses(n, rng.next_u64(), 150.0, 0.5);
        let input = match op {
            Op::FkAll | Op::FkTrack => {
                let mut v = vec![0.0; 6 * n];
                for (r, p) in poses.iter().enumerate() {
                    for (k, x) in g.ik(p).inputs.to_array().into_iter().enumerate() {
                        v[k * n + r] = x;
                    }
                }
                if op == Op::FkTrack {
                    v.extend(pose_columns(&poses));
                }
                v
            }
            _ => pose_columns(&poses),
        };
        let check = rep.requests % sample.max(1) == 0;
        rep.requests += 1;
        let t0 = Instant::now();
        match c.call(op, n, &input) {
            Ok(got) => {
                rep.times_ns.push(t0.elapsed().as_nanos() as u64);
                let mut same = got.len() == op.output_len(n);
                if check {
                    let mut want = vec![0.0; op.output_len(n)];
                    op.kernel().expect("a kernel op").run_split(
                        &g,
                        &tlpm_core::ops::Options::NONE,
                        n,
                        &input,
                        &mut want,
                        &mut scratch,
                    );
                    same &=
                        got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()));
                    rep.checked += 1;
                }
                rep.mismatched += !same as u64;
            }
            Err(e) => rep.lose(&report(&e)),
        }
    }
    rep
}

/// Runs `clients` threads and prints the summary; fails when anything was lost or mismatched.
#[allow(clippy::too_many_arguments)]
pub fn run(
    target: &Target,
    clients: usize,
    requests: u64,
    seconds: Option<f64>,
    seed: u64,
    sample: u64,
    json: bool,
) -> Result<(), CliError> {
    let deadline = seconds.map(|s| Instant::now() + Duration::from_secs_f64(s));
    let requests = if seconds.is_some() { u64::MAX } else { requests };
    let t0 = Instant::now();
    let handles: Vec<_> = (0..clients)
        .map(|k| {
            let target = target.clone();
            std::thread::spawn(move || {
                soak_client(&target, requests, deadline, seed.wrapping_add(k as u64 * 7919), sample)
            })
        })
        .collect();
    let mut total = SoakReport::default();
    for h in handles {
        let r = h.join().map_err(|_| CliError::Service("a soak client panicked".into()))??;
        total.requests += r.requests;
        total.lost += r.lost;
        total.mismatched += r.mismatched;
        total.checked += r.checked;
        total.times_ns.extend(r.times_ns);
        for (text, n) in r.errors {
            total.count_error(text, n);
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    let p = Percentiles::of(&mut total.times_ns);
    if json {
        println!(
            "{{\"clients\":{clients},\"seconds\":{secs:.3},\"requests\":{},\"lost\":{},\"mismatched\":{},\"checked\":{},\"requests_per_s\":{:.1},\"p50_ns\":{},\"p99_ns\":{},\"p999_ns\":{},\"max_ns\":{}}}",
            total.requests,
            total.lost,
            total.mismatched,
            total.checked,
            total.requests as f64 / secs,
            p.p50,
            p.p99,
            p.p999,
            p.max
        );
    } else {
        println!(
            "soak: {} clients, {} requests in {:.2} s ({:.0}/s), lost {}, mismatched {}, checked against the core {}, round trip p50 {} ns, p99 {} ns, p99.9 {} ns, max {} ns",
            clients,
            total.requests,
            secs,
            total.requests as f64 / secs,
            total.lost,
            total.mismatched,
            total.checked,
            p.p50,
            p.p99,
            p.p999,
            p.max
        );
    }
    if total.lost > 0 || total.mismatched > 0 {
        let why: Vec<String> = total.errors.iter().map(|(t, n)| format!("{n}× {t}")).collect();
        let why = if why.is_empty() { String::new() } else { format!(" (lost: {})", why.join("; ")) };
        return Err(CliError::Service(format!("{} lost, {} mismatched{why}", total.lost, total.mismatched)));
    }
    Ok(())
}
