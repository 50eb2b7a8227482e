//! Periodic callers: the server learns each client's request rhythm (per wake id) and plans to
//! be awake, polling, shortly before the next request is due, instead of sleeping until the
//! client's notification wakes it (a blocked wake-up costs 100–400 µs on a VM).
//!
//! A client's requests are grouped into *bursts* (requests that follow the previous one within
//! [`BURST_GAP`], e.g. an IK and a tracking FK of one control cycle). Once
//! [`MIN_BURSTS`] burst starts are known and their gaps are regular (most within
//! [`TOLERANCE`] of their median), the median slope between pairs of starts is the client's
//! period. The next burst is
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
/// Burst starts kept per client.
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
    /// Recent burst starts with their cycle numbers (a skipped cycle skips a number), oldest
    /// first.
    starts: VecDeque<(i64, Instant)>,
    /// The latest request of the current burst.
    last: Option<Instant>,
    /// The period, once the gaps are regular.
    period: Option<Duration>,
    /// The burst the server is waiting for: its earliest expected start.
    due: Option<Instant>,
    /// Expected bursts in a row that did not come.
    misses: u32,
    /// Whether the current burst started when it was expected (not early: a client catching
    /// up after a stall calls back to back).
    on_time: bool,
    /// The CPU the client sent its latest request from, plus one (0: unknown).
    cpu: u32,
}

impl Rhythm {
    /// Records a request at `t`; returns the period when this request made it known.
    fn request(&mut self, t: Instant, lead: Duration) -> Option<Duration> {
        let new_burst = self.last.is_none_or(|l| t.saturating_duration_since(l) > BURST_GAP);
        self.last = Some(t);
        if !new_burst {
            return None;
        }
        let known = self.period.is_some();
        self.on_time = self.due.is_some_and(|d| t + lead + BURST_GAP >= d);
        self.misses = 0;
        // The cycle number: one more than the last start's, or more if whole periods passed.
        let cycle = match (self.starts.back(), self.period) {
            (Some(&(c, prev)), Some(p)) => c + ((t - prev).as_secs_f64() / p.as_secs_f64()).round().max(1.0) as i64,
            (Some(&(c, _)), None) => c + 1,
            (None, _) => 0,
        };
        self.starts.push_back((cycle, t));
        if self.starts.len() > KEEP {
            self.starts.pop_front();
        }
        self.period = self.estimate();
        if self.period.is_none() {
            // Renumber: without a period the numbers are consecutive.
            for (k, s) in self.starts.iter_mut().enumerate() {
                s.0 = k as i64;
            }
        }
        self.due = self.period.map(|p| self.earliest_next(p));
        self.period.filter(|_| !known)
    }

    /// The period: the median of the slopes between every two recent starts (Theil–Sen), in
    /// time per cycle, when most gaps are regular. Each start is late by the client's own
    /// wake-up, and the server sees a start late when it was busy or asleep; the median slope
    /// shrugs off such outliers, where a mean or a first-to-last span would carry them into
    /// every later window.
    fn estimate(&self) -> Option<Duration> {
        if self.starts.len() < MIN_BURSTS {
            return None;
        }
        // Fixed-size arrays on the stack: this runs on the serving thread once per burst, which
        // must not allocate.
        let (mut v, n) = ([(0i64, self.starts[0].1); KEEP], self.starts.len());
        for (slot, s) in v.iter_mut().zip(&self.starts) {
            *slot = *s;
        }
        let v = &v[..n];
        let mut gaps = [0.0f64; KEEP];
        for (g, w) in gaps.iter_mut().zip(v.windows(2)) {
            *g = (w[1].1 - w[0].1).as_secs_f64() / (w[1].0 - w[0].0).max(1) as f64;
        }
        let gaps = &mut gaps[..n - 1];
        gaps.sort_unstable_by(f64::total_cmp);
        let median = gaps[gaps.len() / 2];
        if median < PERIODS.0.as_secs_f64() || median > PERIODS.1.as_secs_f64() {
            return None;
        }
        let regular = gaps.iter().filter(|g| (*g - median).abs() <= TOLERANCE * median).count();
        if regular * 4 < gaps.len() * 3 {
            return None;
        }
        let mut slopes = [0.0f64; KEEP * (KEEP - 1) / 2];
        let mut m = 0;
        for i in 0..n {
            for j in i + 1..n {
                let cycles = v[j].0 - v[i].0;
                if cycles > 0 {
                    slopes[m] = (v[j].1 - v[i].1).as_secs_f64() / cycles as f64;
                    m += 1;
                }
            }
        }
        let slopes = &mut slopes[..m];
        if slopes.is_empty() {
            return None;
        }
        slopes.sort_unstable_by(f64::total_cmp);
        Some(Duration::from_secs_f64(slopes[slopes.len() / 2]))
    }

    /// The earliest of the recent starts projected forward to the next cycle.
    fn earliest_next(&self, period: Duration) -> Instant {
        let &(last_cycle, last) = self.starts.back().expect("a start");
        let n = self.starts.len();
        self.starts
            .iter()
            .skip(n.saturating_sub(PROJECT))
            .map(|&(c, s)| s + period.mul_f64((last_cycle + 1 - c) as f64))
            .min()
            .unwrap_or(last + period)
    }
}

/// What the server should do while it has no request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plan {
    /// Right after a request: poll (the serve loop decides this, not the schedule).
    Spin,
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
    /// How long after the earliest expected start the server keeps polling for it, at least
    /// (half the period, at most 1 ms: a client's own wake-up is late by up to a few hundred
    /// µs on a VM, and a request that comes after the window waits for the next one).
    pub grace: Duration,
    /// The CPU (plus one, 0: none) of the client whose window the latest [`Schedule::plan`]
    /// chose.
    avoid: u32,
    /// Rhythms dropped since the last [`Schedule::take_forgotten`].
    forgotten: u32,
}

/// What the schedule made of one request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Heard {
    /// The client is periodic and its current burst came on time: its next request is a
    /// period away.
    pub on_time: bool,
    /// This request made the client's period known (the server logs it).
    pub learned: Option<Duration>,
}

impl Schedule {
    /// A schedule with the given lead; `lead = 0` turns periodic scheduling off.
    pub fn new(lead: Duration) -> Schedule {
        Schedule {
            clients: HashMap::with_capacity(64),
            lead,
            grace: Duration::from_micros(300),
            avoid: 0,
            forgotten: 0,
        }
    }

    /// Records a request of the client `wake_id` received at `t`, sent from CPU `cpu - 1`
    /// (`cpu` 0: unknown).
    ///
    /// A client seen for the first time takes a table entry (an allocation when the table
    /// grows past its first 64 clients); every later request of it allocates nothing.
    pub fn request(&mut self, wake_id: u64, t: Instant, cpu: u32) -> Heard {
        if self.lead.is_zero() || wake_id == 0 {
            return Heard { on_time: false, learned: None };
        }
        let r = self.clients.entry(wake_id).or_default();
        let known = r.period.is_some();
        let learned = r.request(t, self.lead);
        r.cpu = cpu;
        // A rhythm that turned irregular loses its period here, not by missed bursts: it is
        // forgotten all the same (and said so).
        self.forgotten += u32::from(known && r.period.is_none());
        Heard { on_time: r.period.is_some() && r.on_time, learned }
    }

    /// How many rhythms were dropped (a client that stopped or changed its rhythm, after
    /// [`MAX_MISSES`] missed bursts; or gone quiet for 5 s) since the last call.
    pub fn take_forgotten(&mut self) -> u32 {
        std::mem::take(&mut self.forgotten)
    }

    /// Clients whose rhythm is known.
    pub fn periodic_clients(&self) -> usize {
        self.clients.values().filter(|r| r.period.is_some()).count()
    }

    /// The period of one client, if known.
    pub fn period_of(&self, wake_id: u64) -> Option<Duration> {
        self.clients.get(&wake_id).and_then(|r| r.period)
    }

    /// The CPU that the client of the planned window sends from, if known: the server polls
    /// elsewhere (a caller woken on the CPU where the server polls waits behind it: measured on
    /// the 2-core VM at 1 kHz, every such call took ≈ 100 µs instead of 8 µs).
    pub fn avoid_cpu(&self) -> Option<usize> {
        (self.avoid > 0).then(|| self.avoid as usize - 1)
    }

    /// What to do at `now` with no request pending; counts the bursts that did not come.
    pub fn plan(&mut self, now: Instant) -> Plan {
        let (lead, grace) = (self.lead, self.grace);
        let mut next: Option<(Instant, u32)> = None;
        let forgotten = &mut self.forgotten;
        self.clients.retain(|_, r| {
            let keep = r.last.is_some_and(|l| now.saturating_duration_since(l) < STALE);
            *forgotten += u32::from(!keep && r.period.is_some());
            keep
        });
        let forgotten = &mut self.forgotten;
        for r in self.clients.values_mut() {
            let (Some(period), Some(due)) = (r.period, r.due) else { continue };
            let grace = grace.max(period / 2).min(Duration::from_millis(1));
            if now > due + grace {
                // Missed: expect the following one, or drop the rhythm.
                r.misses += 1;
                if r.misses >= MAX_MISSES {
                    *forgotten += 1;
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
                self.avoid = r.cpu;
                return Plan::PollUntil(window.1);
            }
            if now < window.0 && next.is_none_or(|(t, _)| window.0 < t) {
                next = Some((window.0, r.cpu));
            }
        }
        self.avoid = next.map_or(0, |(_, cpu)| cpu);
        next.map_or(Plan::Block, |(t, _)| Plan::SleepUntil(t))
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
        let mut learned = vec![];
        for (k, l) in late.iter().enumerate() {
            let t = t0 + us(1000 * k as u64 + l);
            learned.extend(s.request(7, t, 2).learned.map(|p| (k, p)));
            // The second request of the cycle: never a new start.
            assert_eq!(s.request(7, t + us(3), 2).learned, None);
        }
        // Learned once, at the eighth burst start.
        assert_eq!(learned.len(), 1, "{learned:?}");
        assert_eq!(learned[0].0, MIN_BURSTS - 1);
        let period = s.period_of(7).expect("a period");
        assert!(period.abs_diff(us(1000)) <= us(3), "{period:?}");
        // The last starts came 120, 20, 0, 30 µs late: the earliest projection is ≈ 10.000 ms,
        // so the server plans to wake 100 µs before it.
        let Plan::SleepUntil(wake) = s.plan(t0 + us(9100)) else { panic!("no plan") };
        // The client sends from CPU 1 (2 on the wire): the window is polled elsewhere.
        assert_eq!(s.avoid_cpu(), Some(1));
        assert!(wake.duration_since(t0).abs_diff(us(9900)) <= us(10), "{:?}", wake.duration_since(t0));
        let Plan::PollUntil(until) = s.plan(wake + us(50)) else { panic!("not polling") };
        assert!(until.duration_since(t0).abs_diff(us(10_500)) <= us(10), "{:?}", until.duration_since(t0));
        // It stops calling: three misses, then the server blocks again.
        let mut now = t0 + us(10_450);
        let mut plans = vec![];
        for _ in 0..4 {
            plans.push(s.plan(now));
            now += us(1000);
        }
        assert_eq!(s.plan(now), Plan::Block, "{plans:?}");
        assert_eq!(s.avoid_cpu(), None);
        assert_eq!(s.periodic_clients(), 0);
        assert_eq!(s.take_forgotten(), 1);
        assert_eq!(s.take_forgotten(), 0);
    }

    /// A learned client whose gaps turn irregular loses its period as it calls, and that
    /// counts as forgotten (the server logs every rhythm it drops); a new regular rhythm is
    /// learned again.
    #[test]
    fn a_rhythm_that_turns_irregular_is_forgotten_and_a_new_one_learned() {
        let t0 = Instant::now();
        let mut s = Schedule::new(us(100));
        let mut t = t0;
        for _ in 0..MIN_BURSTS {
            t += us(5000);
            s.request(3, t, 0);
        }
        assert!(s.period_of(3).is_some());
        let mut lost_at = None;
        for k in 0..KEEP as u64 {
            t += us(700 + (k * 7919) % 3000);
            s.request(3, t, 0);
            if s.period_of(3).is_none() {
                lost_at = Some(k);
                break;
            }
        }
        assert!(lost_at.is_some(), "the period survived irregular gaps");
        assert_eq!(s.periodic_clients(), 0);
        assert_eq!(s.take_forgotten(), 1);
        let mut relearned = None;
        for k in 0..2 * KEEP {
            t += us(1100);
            relearned = relearned.or(s.request(3, t, 0).learned.map(|p| (k, p)));
        }
        let (_, p) = relearned.expect("the new rhythm is learned");
        assert!(p.abs_diff(us(1100)) <= us(5), "{p:?}");
        assert_eq!(s.take_forgotten(), 0);
    }

    /// Irregular and back-to-back callers are never scheduled.
    #[test]
    fn aperiodic_and_back_to_back_callers_are_not_scheduled() {
        let t0 = Instant::now();
        let mut s = Schedule::new(us(100));
        let mut t = t0;
        for k in 0..40u64 {
            t += us(500 + (k * 7919) % 5000); // 0.5 – 5.5 ms, irregular
            s.request(1, t, 0);
        }
        for k in 0..1000u64 {
            s.request(2, t0 + us(2 * k), 0); // every 2 µs: one long burst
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
            s.request(3, t, 0);
        }
        assert_eq!(s.period_of(3), Some(us(1000)));
        for _ in 0..16 {
            // The serve loop plans every time it has nothing to do.
            for k in 1..20 {
                s.plan(t + us(500 * k));
            }
            t += us(10_000);
            s.request(3, t, 0);
        }
        assert_eq!(s.period_of(3), Some(us(10_000)));
    }
}
