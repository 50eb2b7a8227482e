//! Latency percentiles, shared by `tlpm bench`, `tlpm soak` and the benchmarks.

/// The `q` quantile of sorted values (0 when there are none): the value at index
/// `⌊len · q⌋`, clamped to the last.
pub fn quantile(sorted: &[u64], q: f64) -> u64 {
    match sorted.len() {
        0 => 0,
        n => sorted[((n as f64 * q) as usize).min(n - 1)],
    }
}

/// p50, p99, p99.9 and the maximum of a set of times.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Percentiles {
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest.
    pub max: u64,
}

impl Percentiles {
    /// Of `times` (sorted in place).
    pub fn of(times: &mut [u64]) -> Percentiles {
        times.sort_unstable();
        Percentiles {
            p50: quantile(times, 0.5),
            p99: quantile(times, 0.99),
            p999: quantile(times, 0.999),
            max: quantile(times, 1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_one_to_a_thousand() {
        let mut t: Vec<u64> = (1..=1000).rev().collect();
        assert_eq!(Percentiles::of(&mut t), Percentiles { p50: 501, p99: 991, p999: 1000, max: 1000 });
        assert_eq!(Percentiles::of(&mut []), Percentiles::default());
    }
}
