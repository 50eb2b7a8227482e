//! The periodic stats line: requests/s, poses/s and service-time percentiles.

use std::time::{Duration, Instant};

/// Requests/s, poses/s and service-time percentiles since the last report.
pub(crate) struct Stats {
    pub(crate) since: Instant,
    requests: u64,
    poses: u64,
    times_ns: Vec<u64>,
}

impl Stats {
    pub(crate) fn new() -> Stats {
        Stats { since: Instant::now(), requests: 0, poses: 0, times_ns: Vec::with_capacity(1 << 16) }
    }

    pub(crate) fn record(&mut self, poses: usize, t: Duration) {
        self.requests += 1;
        self.poses += poses as u64;
        if self.times_ns.len() < (1 << 20) {
            self.times_ns.push(t.as_nanos() as u64);
        }
    }

    pub(crate) fn report(&mut self, periodic_clients: usize) {
        let secs = self.since.elapsed().as_secs_f64();
        self.times_ns.sort_unstable();
        let pct =
            |p: f64| self.times_ns.get(((self.times_ns.len() as f64 * p) as usize).min(self.times_ns.len().max(1) - 1));
        tracing::info!(
            "stats: {:.0} requests/s, {:.0} poses/s, service time p50 {} ns, p99 {} ns, {periodic_clients} periodic clients",
            self.requests as f64 / secs,
            self.poses as f64 / secs,
            pct(0.5).copied().unwrap_or(0),
            pct(0.99).copied().unwrap_or(0)
        );
        *self = Stats::new();
    }
}
