//! The periodic stats line: requests/s, poses/s and service-time percentiles.

use std::time::{Duration, Instant};

/// Requests/s, poses/s and service-time percentiles since the last report.
pub(crate) struct Stats {
    pub(crate) since: Instant,
    requests: u64,
    poses: u64,
    times_ns: Vec<u64>,
    /// How late the precise sleeps before periodic windows woke (ns).
    late_ns: Vec<u64>,
}

impl Stats {
    pub(crate) fn new() -> Stats {
        Stats {
            since: Instant::now(),
            requests: 0,
            poses: 0,
            times_ns: Vec::with_capacity(1 << 16),
            late_ns: Vec::new(),
        }
    }

    pub(crate) fn record(&mut self, poses: usize, t: Duration) {
        self.requests += 1;
        self.poses += poses as u64;
        if self.times_ns.len() < (1 << 20) {
            self.times_ns.push(t.as_nanos() as u64);
        }
    }

    /// A precise sleep that woke `late` after its deadline.
    pub(crate) fn woke_late(&mut self, late: Duration) {
        if self.late_ns.len() < (1 << 16) {
            self.late_ns.push(late.as_nanos() as u64);
        }
    }

    /// Logs the line; `halves` is `(posted, run by a helper)` of the split batches' halves.
    pub(crate) fn report(&mut self, periodic_clients: usize, halves: (u64, u64)) {
        let secs = self.since.elapsed().as_secs_f64();
        self.times_ns.sort_unstable();
        self.late_ns.sort_unstable();
        let pct =
            |v: &[u64], p: f64| v.get(((v.len() as f64 * p) as usize).min(v.len().max(1) - 1)).copied().unwrap_or(0);
        tracing::info!(
            "stats: {:.0} requests/s, {:.0} poses/s, service time p50 {} ns, p99 {} ns, {periodic_clients} periodic clients, \
             {} timed wake-ups late by p50 {} µs, p90 {} µs, {} of {} split halves run by helpers",
            self.requests as f64 / secs,
            self.poses as f64 / secs,
            pct(&self.times_ns, 0.5),
            pct(&self.times_ns, 0.99),
            self.late_ns.len(),
            pct(&self.late_ns, 0.5) / 1000,
            pct(&self.late_ns, 0.9) / 1000,
            halves.1,
            halves.0,
        );
        *self = Stats::new();
    }
}
