//! Periodic callers: the server learns each client's request rhythm (per wake id) and plans to
//! be awake, polling, shortly before the next request is due, instead of sleeping until the
//! client's notification wakes it (a blocked wake-up costs 100–400 µs on a VM).
//!
//! A client's requests are grouped into *bursts* (requests that follow the previous one within
//! [`BURST_GAP`], e.g. an IK and a tracking FK of one control cycle). Once
//! [`MIN_BURSTS`] burst starts are known and their gaps are regular (most within
//! [`TOLERANCE`] of their median), the median gap is the client's period. The next burst is
//! expected no earlier than the earliest of the recent starts projected forward by whole
//! periods (a start the server saw late, because it was asleep, never moves the estimate
//! later). The server wakes [`Schedule::lead`] before that, polls until the burst arrives or
//! until [`Schedule::grace`] after it, and a burst that does not come counts as a miss; after
//! [`MAX_MISSES`] misses in a row (a client that stopped, or changed its rhythm) the client
//! is forgotten until it shows a rhythm again.

use std::collections::{HashMap, VecDeque};
use std::time::{Duration, Instant};

/// Requests of one client closer than this to its previous one belong to the same burst.
pub const BURST_GAP: Duration = Duration::from_micros(150);
/// Burst starts needed before a period is trusted.
pub const MIN_BURSTS: usize = 8;
/// Burst starts kept per client: the period is their mean gap, so a late start moves it by
/// its lateness over this many.
const KEEP: usize = 16;
/// Recent starts projected forward to the next burst (fewer: less error from the period).
const PROJECT: usize = 4;
/// A gap is regular when it lies within this fraction of the median gap.
pub const TOLERANCE: f64 = 0.3;
/// Expected bursts that may fail to come in a row before the rhythm is dropped.
pub const MAX_MISSES: u32 = 3;
/// Periods outside this range are not scheduled: shorter ones are served by the spin after
/// each request, longer ones gain little.
pub const PERIODS: (Duration, Duration) = (Duration::from_micros(300), Duration::from_secs(2));
/// Clients whose last burst is older than this are dropped from the table.
const STALE: Duration = Duration::from_secs(5);

#[derive(Debug, Default)]
struct Rhythm {
    /// Recent burst starts, oldest first.
    starts: VecDeque<Instant>,
    /// The latest request of the current burst.
    last: Option<Instant>,
    /// The period, once the gaps are regular.
    period: Option<Duration>,
    /// The burst the server is waiting for: its earliest expected start.
    due: Option<Instant>,
    /// Expected bursts in a row that did not come.
    misses: u32,
}

impl Rhythm {
    fn request(&mut self, t: Instant) {
        let new_burst = self.last.is_none_or(|l| t.saturating_duration_since(l) > BURST_GAP);
        self.last = Some(t);
        if !new_burst {
            return;
        }
        self.misses = 0;
        self.starts.push_back(t);
        if self.starts.len() > KEEP {
            self.starts.pop_front();
        }
        self.period = self.estimate();
        self.due = self.period.map(|p| self.earliest_next(p));
    }

    /// The mean gap of the recent starts, if most gaps are within [`TOLERANCE`] of their
    /// median. (The mean: a client on absolute deadlines keeps its period exactly on average,
    /// while each start is late by its own wake-up.)
    fn estimate(&self) -> Option<Duration> {
        if self.starts.len() < MIN_BURSTS {
            return None;
        }
        let mut gaps: Vec<Duration> =
            self.starts.iter().zip(self.starts.iter().skip(1)).map(|(a, b)| *b - *a).collect();
        gaps.sort_unstable();
        let median = gaps[gaps.len() / 2];
        if median < PERIODS.0 || median > PERIODS.1 {
            return None;
        }
        let tol = median.mul_f64(TOLERANCE);
        let regular = gaps.iter().filter(|g| g.abs_diff(median) <= tol).count();
        let span = *self.starts.back().expect("a start") - *self.starts.front().expect("a start");
        (regular * 4 >= gaps.len() * 3).then_some(span / gaps.len() as u32)
    }

    /// The earliest of the recent starts projected forward to the next burst.
    fn earliest_next(&self, period: Duration) -> Instant {
        let last = *self.starts.back().expect("a start");
        let n = self.starts.len();
        self.starts
            .iter()
            .enumerate()
            .skip(n.saturating_sub(PROJECT))
            .map(|(j, s)| *s + period * (n - j) as u32)
            .min()
            .unwrap_or(last + period)
    }
}

/// What the server should do while it has no request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plan {
    /// No periodic client: block until a notification.
    Block,
    /// A periodic client's burst is due: sleep until this instant, then poll.
    SleepUntil(Instant),
    /// Inside a window: keep polling until this instant.
    PollUntil(Instant),
}

/// The rhythms of all clients.
#[derive(Debug)]
pub struct Schedule {
    clients: HashMap<u64, Rhythm>,
    /// How long before a burst's earliest expected start the server is awake and polling
    /// (covers the server's own late wake-up from its timer).
    pub lead: Duration,
    /// How long after the earliest expected start the server keeps polling for it.
    pub grace: Duration,
}

impl Schedule {
    /// A schedule with the given lead; `lead = 0` turns periodic scheduling off.
    pub fn new(lead: Duration) -> Schedule {
        Schedule { clients: HashMap::new(), lead, grace: Duration::from_micros(300) }
    }

    /// Records a request of the client `wake_id` received at `t`.
    pub fn request(&mut self, wake_id: u64, t: Instant) {
        if self.lead.is_zero() || wake_id == 0 {
            return;
        }
        self.clients.entry(wake_id).or_default().request(t);
    }

    /// Clients whose rhythm is known.
    pub fn periodic_clients(&self) -> usize {
        self.clients.values().filter(|r| r.period.is_some()).count()
    }

    /// The period of one client, if known.
    pub fn period_of(&self, wake_id: u64) -> Option<Duration> {
        self.clients.get(&wake_id).and_then(|r| r.period)
    }

    /// What to do at `now` with no request pending; counts the bursts that did not come.
    pub fn plan(&mut self, now: Instant) -> Plan {
        let (lead, grace) = (self.lead, self.grace);
        let mut next: Option<Instant> = None;
        self.clients.retain(|_, r| r.last.is_some_and(|l| now.saturating_duration_since(l) < STALE));
        for r in self.clients.values_mut() {
            let (Some(period), Some(due)) = (r.period, r.due) else { continue };
            if now > due + grace.max(period / 4) {
                // Missed: expect the following one, or drop the rhythm.
                r.misses += 1;
                if r.misses >= MAX_MISSES {
                    r.period = None;
                    r.due = None;
                    r.starts.clear();
                    continue;
                }
                let mut d = due;
                while now > d + grace {
                    d += period;
                }
                r.due = Some(d);
            }
            let due = r.due.expect("set above");
            let window = (due.checked_sub(lead).unwrap_or(due), due + grace);
            if now >= window.0 && now < window.1 {
                return Plan::PollUntil(window.1);
            }
            if now < window.0 {
                next = Some(next.map_or(window.0, |n| n.min(window.0)));
            }
        }
        next.map_or(Plan::Block, Plan::SleepUntil)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn us(n: u64) -> Duration {
        Duration::from_micros(n)
    }

    /// A 1 kHz client with two requests per cycle and up to 200 µs of lateness is learned,
    /// planned for, and dropped after it stops.
    #[test]
    fn a_periodic_client_is_learned_planned_and_forgotten() {
        let t0 = Instant::now();
        let mut s = Schedule::new(us(100));
        let late = [0, 40, 10, 200, 5, 60, 0, 30, 120, 20];
        for (k, l) in late.iter().enumerate() {
            let t = t0 + us(1000 * k as u64 + l);
            s.request(7, t);
            s.request(7, t + us(3)); // the second request of the cycle
        }
        let period = s.period_of(7).expect("a period");
        assert!(period.abs_diff(us(1000)) <= us(3), "{period:?}");
        // The last starts came 120, 20, 0, 30 µs late: the earliest projection is ≈ 10.000 ms,
        // so the server plans to wake 100 µs before it.
        let Plan::SleepUntil(wake) = s.plan(t0 + us(9100)) else { panic!("no plan") };
        assert!(wake.duration_since(t0).abs_diff(us(9900)) <= us(10), "{:?}", wake.duration_since(t0));
        let Plan::PollUntil(until) = s.plan(wake + us(50)) else { panic!("not polling") };
        assert!(until.duration_since(t0).abs_diff(us(10_300)) <= us(10));
        // It stops calling: three misses, then the server blocks again.
        let mut now = t0 + us(10_450);
        let mut plans = vec![];
        for _ in 0..4 {
            plans.push(s.plan(now));
            now += us(1000);
        }
        assert_eq!(s.plan(now), Plan::Block, "{plans:?}");
        assert_eq!(s.periodic_clients(), 0);
    }

    /// Irregular and back-to-back callers are never scheduled.
    #[test]
    fn aperiodic_and_back_to_back_callers_are_not_scheduled() {
        let t0 = Instant::now();
        let mut s = Schedule::new(us(100));
        let mut t = t0;
        for k in 0..40u64 {
            t += us(500 + (k * 7919) % 5000); // 0.5 – 5.5 ms, irregular
            s.request(1, t);
        }
        for k in 0..1000u64 {
            s.request(2, t0 + us(2 * k)); // every 2 µs: one long burst
        }
        assert_eq!(s.periodic_clients(), 0);
        assert_eq!(s.plan(t), Plan::Block);
    }

    /// A client that changes its rhythm is learned again at the new period.
    #[test]
    fn a_new_rhythm_replaces_the_old() {
        let t0 = Instant::now();
        let mut s = Schedule::new(us(100));
        let mut t = t0;
        for _ in 0..12 {
            t += us(1000);
            s.request(3, t);
        }
        assert_eq!(s.period_of(3), Some(us(1000)));
        for _ in 0..16 {
            t += us(10_000);
            s.plan(t - us(1));
            s.request(3, t);
        }
        assert_eq!(s.period_of(3), Some(us(10_000)));
    }
}
