//! The periodic stats line: requests/s, poses/s, service-time and wake-up lateness
//! percentiles, from fixed-size histograms: recording is O(1) and allocates nothing, and a
//! report reads the buckets without sorting (a sorted vector of 2²⁰ service times took
//! 16–18 ms on the serving thread).

use std::time::{Duration, Instant};

/// Sub-buckets per power of two: values are kept to 1/32 (≈ 3 %) of their size.
const SUB_BITS: u32 = 5;
const SUB: usize = 1 << SUB_BITS;
/// Buckets: values below [`SUB`] exactly, then [`SUB`] per power of two up to 2⁶⁴.
const BUCKETS: usize = SUB + (64 - SUB_BITS as usize) * SUB;

/// A log-linear histogram of `u64` values (an HDR histogram with 5 significant bits): every
/// value lands in a bucket no wider than 1/32 of its lower bound.
#[derive(Clone)]
pub struct Histogram {
    counts: Box<[u64; BUCKETS]>,
    total: u64,
    max: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram { counts: Box::new([0; BUCKETS]), total: 0, max: 0 }
    }
}

impl Histogram {
    fn bucket(v: u64) -> usize {
        if v < SUB as u64 {
            return v as usize;
        }
        let e = 63 - v.leading_zeros(); // ≥ SUB_BITS
        let sub = (v >> (e - SUB_BITS)) as usize & (SUB - 1);
        SUB + (e - SUB_BITS) as usize * SUB + sub
    }

    /// The smallest value of bucket `b`.
    fn lower(b: usize) -> u64 {
        if b < SUB {
            return b as u64;
        }
        let (e, sub) = ((b - SUB) / SUB + SUB_BITS as usize, (b - SUB) % SUB);
        ((SUB + sub) as u64) << (e - SUB_BITS as usize)
    }

    /// Counts one value: O(1), no allocation.
    pub fn record(&mut self, v: u64) {
        self.counts[Self::bucket(v)] += 1;
        self.total += 1;
        self.max = self.max.max(v);
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// The value at quantile `q` (0 ≤ q ≤ 1): the middle of the bucket that holds it, at most
    /// the largest value recorded; 0 when empty.
    pub fn quantile(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        // The rank of the value asked for, 1-based.
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, &n) in self.counts.iter().enumerate() {
            seen += n;
            if seen >= rank {
                let (lo, hi) = (Self::lower(b), Self::lower(b + 1).saturating_sub(1).max(Self::lower(b)));
                return (lo + (hi - lo) / 2).min(self.max);
            }
        }
        self.max
    }

    /// Empties it (no allocation).
    pub fn clear(&mut self) {
        self.counts.fill(0);
        self.total = 0;
        self.max = 0;
    }
}

/// Requests/s, poses/s and service-time percentiles since the last report.
pub(crate) struct Stats {
    pub(crate) since: Instant,
    requests: u64,
    poses: u64,
    times_ns: Histogram,
    /// How late the precise sleeps before periodic windows woke (ns).
    late_ns: Histogram,
    /// Small requests answered between the ranges of a large one.
    between: u64,
}

impl Stats {
    pub(crate) fn new() -> Stats {
        Stats {
            since: Instant::now(),
            requests: 0,
            poses: 0,
            times_ns: Histogram::default(),
            late_ns: Histogram::default(),
            between: 0,
        }
    }

    /// A small request answered between the ranges of a large one.
    pub(crate) fn answered_between(&mut self) {
        self.between += 1;
    }

    pub(crate) fn record(&mut self, poses: usize, t: Duration) {
        self.requests += 1;
        self.poses += poses as u64;
        self.times_ns.record(t.as_nanos() as u64);
    }

    /// A precise sleep that woke `late` after its deadline.
    pub(crate) fn woke_late(&mut self, late: Duration) {
        self.late_ns.record(late.as_nanos() as u64);
    }

    /// Logs the line and starts counting again; `halves` is `(posted, run by a helper)` of the
    /// split batches' halves. Allocates nothing itself (the log subscriber formats the line).
    pub(crate) fn report(&mut self, periodic_clients: usize, halves: (u64, u64)) {
        let secs = self.since.elapsed().as_secs_f64();
        tracing::info!(
            "stats: {:.0} requests/s, {:.0} poses/s, service time p50 {} ns, p99 {} ns, {periodic_clients} periodic clients, \
             {} timed wake-ups late by p50 {} µs, p90 {} µs, {} of {} split halves run by helpers, \
             {} small requests answered between the ranges of large ones",
            self.requests as f64 / secs,
            self.poses as f64 / secs,
            self.times_ns.quantile(0.5),
            self.times_ns.quantile(0.99),
            self.late_ns.count(),
            self.late_ns.quantile(0.5) / 1000,
            self.late_ns.quantile(0.9) / 1000,
            halves.1,
            halves.0,
            self.between,
        );
        self.since = Instant::now();
        self.requests = 0;
        self.poses = 0;
        self.between = 0;
        self.times_ns.clear();
        self.late_ns.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::Histogram;

    /// Every value lands in a bucket that holds it and is at most 1/32 of its size wide;
    /// quantiles agree with a sorted vector's to that precision.
    #[test]
    fn buckets_hold_their_values_and_quantiles_match_a_sort() {
        for v in (0..5000u64).chain([u64::MAX, u64::MAX / 3, 1 << 40, (1 << 40) - 1, 123_456_789]) {
            let b = Histogram::bucket(v);
            let (lo, next) = (Histogram::lower(b), Histogram::lower(b + 1));
            assert!(lo <= v && (b + 1 == super::BUCKETS || v < next), "{v}: bucket {b} [{lo}, {next})");
            assert!(b + 1 == super::BUCKETS || (next - lo) * 32 <= lo.max(32), "{v}: width {}", next - lo);
        }
        let mut h = Histogram::default();
        let mut rng = tlpm_core::sample::SplitMix(5);
        let mut all: Vec<u64> = (0..100_000).map(|_| rng.uniform(0.0, 18.0).exp2() as u64 + 500).collect();
        for &v in &all {
            h.record(v);
        }
        all.sort_unstable();
        for q in [0.0, 0.5, 0.9, 0.99, 0.999, 1.0] {
            let want = all[((q * all.len() as f64).ceil() as usize).clamp(1, all.len()) - 1] as f64;
            let got = h.quantile(q) as f64;
            assert!((got - want).abs() <= want / 32.0, "q {q}: {got} vs {want}");
        }
        assert_eq!(h.quantile(1.0), *all.last().unwrap());
        h.clear();
        assert_eq!(h.count(), 0);
        assert_eq!(h.quantile(0.5), 0);
    }
}
