//! The serving thread's helpers for large batches: the serving thread computes one half of a
//! batch while a helper computes the other, so that one call at a time gets both cores.
//!
//! Each helper has one slot that the serving thread posts a half to. A helper stays warm for a
//! while after each half (it polls its slot with `yield_now`), so that the next batch is taken
//! within a microsecond or two instead of a wake-up of tens of µs, and then parks. It is kept
//! off the serving thread's CPU, so that it runs on the other core, where a waiting client
//! yields its core to it (`tlpm_client` polls with `yield_now` while a large batch is computed).
//!
//! The serving thread never waits for a helper that has not started: when it has finished its
//! own half and the posted half is still untaken (a parked helper whose core slept, or a
//! client that spins without yielding on it), it takes the half back and computes it itself.
//! So a split never costs more than the posting (and, for a parked helper, one `unpark`).
//!
//! Measured on the 2-core VM (`README.md`, "Through the server"): one 4096-pose IK call in
//! place went from 81–111 µs p50 to 53–61 µs (the kernel alone takes 63 µs on one core).

use std::cell::UnsafeCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU32, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tlpm_core::ops::{Join, Kernel};

/// Kernel work (ns) that each half of a split must have at least: below it the hand-over (a
/// few hundred ns on each side, plus the helper's cache misses on its rows) is not worth it.
pub const MIN_HALF_NS: u64 = 12_000;

/// Rows below which a batch of `k` is not halved (a multiple of 8 rows, the widest lanes).
pub fn min_half_rows(k: Kernel) -> usize {
    let rows = MIN_HALF_NS.div_ceil(k.ns_per_row().max(1)) as usize;
    rows.max(8).next_multiple_of(8)
}

/// The slot is free.
const IDLE: u32 = 0;
/// The serving thread owns the slot and writes the job.
const POSTING: u32 = 1;
/// A job waits for the helper.
const POSTED: u32 = 2;
/// The helper runs the job.
const CLAIMED: u32 = 3;
/// The helper has finished the job.
const DONE: u32 = 4;

/// A posted half: a closure of the serving thread's stack frame, its lifetime erased (see
/// [`Helpers::join`] for why it stays valid while the helper can reach it).
struct Job(*mut (dyn FnMut() + Send + 'static));

/// One helper's mailbox.
struct Slot {
    state: AtomicU32,
    /// Written only in `POSTING` (by the serving thread), read only after the helper claimed
    /// `POSTED`: the state hands it over.
    job: UnsafeCell<Option<Job>>,
    panicked: AtomicBool,
    parked: AtomicBool,
    stop: AtomicBool,
    /// The helper's thread id (0 until it has started).
    tid: AtomicI32,
    /// The CPU the helper is kept off (the serving thread's when it was pinned), or -1.
    avoided: AtomicI32,
}

// SAFETY: `job` is accessed by one thread at a time, as the state machine above hands it over
// (the poster in `POSTING`, the helper between claiming `POSTED` and storing `DONE`), with
// release/acquire on `state` ordering the accesses; `Job` itself is only a pointer to a closure
// that is `Send`.
#[allow(unsafe_code)]
unsafe impl Sync for Slot {}
#[allow(unsafe_code)]
unsafe impl Send for Job {}

/// The helper threads of one server (one fewer than its kernel threads).
pub struct Helpers {
    slots: Vec<(Arc<Slot>, std::thread::Thread)>,
    handles: Vec<JoinHandle<()>>,
    /// The CPUs the server may run on (the helpers are pinned within them).
    base: Option<nix::sched::CpuSet>,
    /// Halves posted to a helper, and of those the ones a helper ran (the rest were taken back),
    /// since the last [`Helpers::take_counts`].
    posted: AtomicU64,
    taken: AtomicU64,
}

impl Helpers {
    /// Starts `n` helpers that stay warm for `warm` after each half they compute.
    ///
    /// # Errors
    /// When a thread cannot be spawned.
    pub fn start(n: usize, warm: Duration) -> std::io::Result<Helpers> {
        let base = nix::sched::sched_getaffinity(nix::unistd::Pid::from_raw(0)).ok();
        let mut slots = Vec::new();
        let mut handles = Vec::new();
        for i in 0..n {
            let slot = Arc::new(Slot {
                state: AtomicU32::new(IDLE),
                job: UnsafeCell::new(None),
                panicked: AtomicBool::new(false),
                parked: AtomicBool::new(false),
                stop: AtomicBool::new(false),
                tid: AtomicI32::new(0),
                avoided: AtomicI32::new(-1),
            });
            let s = Arc::clone(&slot);
            let h =
                std::thread::Builder::new().name(format!("tlpm-kernel-{}", i + 1)).spawn(move || helper(&s, warm))?;
            slots.push((slot, h.thread().clone()));
            handles.push(h);
        }
        Ok(Helpers { slots, handles, base, posted: AtomicU64::new(0), taken: AtomicU64::new(0) })
    }

    /// `(posted, run by a helper)`: the halves posted to the helpers since the last call, and
    /// how many of them a helper ran (the serving thread took the others back); resets both.
    pub fn take_counts(&self) -> (u64, u64) {
        (self.posted.swap(0, Ordering::Relaxed), self.taken.swap(0, Ordering::Relaxed))
    }

    /// Whether no helper runs (every batch stays on the serving thread).
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Keeps helper `slot` off the CPU this (the serving) thread runs on: a system call only
    /// when that CPU changed since the last time.
    fn keep_off_my_cpu(&self, slot: &Slot) {
        let (Some(base), Ok(cpu)) = (self.base, nix::sched::sched_getcpu()) else { return };
        let tid = slot.tid.load(Ordering::Acquire);
        let Ok(c) = i32::try_from(cpu) else { return };
        if tid == 0 || slot.avoided.load(Ordering::Relaxed) == c {
            return;
        }
        slot.avoided.store(c, Ordering::Relaxed);
        if let Some(set) = all_but(&base, cpu) {
            let _ = nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(tid), &set);
        }
    }
}

/// The CPUs of `base` except `cpu`, or `None` when that leaves none.
pub(crate) fn all_but(base: &nix::sched::CpuSet, cpu: usize) -> Option<nix::sched::CpuSet> {
    let mut set = *base;
    let _ = set.unset(cpu);
    (0..nix::sched::CpuSet::count()).any(|k| set.is_set(k).unwrap_or(false)).then_some(set)
}

impl Drop for Helpers {
    fn drop(&mut self) {
        for (slot, thread) in &self.slots {
            slot.stop.store(true, Ordering::SeqCst);
            thread.unpark();
        }
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

impl Join for Helpers {
    /// Posts `b` to a free helper and runs `a` here; then takes `b` back if the helper has not
    /// started it, else waits for it. Without a free helper both run here.
    #[allow(unsafe_code)]
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        let free = self
            .slots
            .iter()
            .find(|(s, _)| s.state.compare_exchange(IDLE, POSTING, Ordering::Acquire, Ordering::Relaxed).is_ok());
        let Some((slot, thread)) = free else {
            a();
            b();
            return;
        };
        self.keep_off_my_cpu(slot);
        // SAFETY: the lifetime of `b` is erased to hand it to the helper. The helper calls it
        // only after claiming the slot in `POSTED`, and this function neither returns nor
        // unwinds before the post is taken back (then the helper can no longer claim it) or
        // the helper has stored `DONE` after its last use (`Pending::settle`, also run on
        // unwinding by its `Drop`). So `b` outlives every use.
        let job: *mut (dyn FnMut() + Send + '_) = b;
        let job: *mut (dyn FnMut() + Send + 'static) = unsafe { std::mem::transmute(job) };
        // SAFETY: the slot is in `POSTING`, which only this thread can be in.
        unsafe { *slot.job.get() = Some(Job(job)) };
        slot.state.store(POSTED, Ordering::SeqCst);
        if slot.parked.load(Ordering::SeqCst) {
            thread.unpark();
        }
        let mut pending = Pending { slot, settled: false };
        a();
        self.posted.fetch_add(1, Ordering::Relaxed);
        if pending.settle() {
            b();
        } else {
            self.taken.fetch_add(1, Ordering::Relaxed);
            if slot.panicked.swap(false, Ordering::AcqRel) {
                panic!("a kernel helper thread panicked");
            }
        }
    }
}

/// A post that must be settled before the serving thread leaves [`Helpers::join`].
struct Pending<'a> {
    slot: &'a Slot,
    settled: bool,
}

impl Pending<'_> {
    /// Takes the posted half back if the helper has not claimed it (`true`: run it here), else
    /// waits until the helper is done with it (`false`). The slot is free again either way.
    fn settle(&mut self) -> bool {
        self.settled = true;
        let slot = self.slot;
        if slot.state.compare_exchange(POSTED, POSTING, Ordering::Acquire, Ordering::Relaxed).is_ok() {
            #[allow(unsafe_code)]
            // SAFETY: back in `POSTING`, the slot is this thread's alone.
            unsafe {
                *slot.job.get() = None;
            }
            slot.state.store(IDLE, Ordering::Release);
            return true;
        }
        // Claimed: the helper is on it. Spin a little, then poll with `yield_now` (should it
        // share this core, it runs).
        let mut spins = 0u32;
        while slot.state.load(Ordering::Acquire) != DONE {
            spins += 1;
            if spins < 256 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        slot.state.store(IDLE, Ordering::Release);
        false
    }
}

impl Drop for Pending<'_> {
    fn drop(&mut self) {
        // Unwinding out of the serving thread's half: the helper must be done with the other
        // half (or never start it) before that half's borrows end.
        if !self.settled {
            let _ = self.settle();
        }
    }
}

/// A helper's loop: runs posted halves, polls its slot for `warm` after each (and after each
/// wake-up), then parks until the next post.
#[allow(unsafe_code)]
fn helper(slot: &Slot, warm: Duration) {
    slot.tid.store(nix::unistd::gettid().as_raw(), Ordering::Release);
    let mut warm_until = Instant::now();
    loop {
        if slot.stop.load(Ordering::Acquire) {
            return;
        }
        if slot.state.load(Ordering::Acquire) == POSTED
            && slot.state.compare_exchange(POSTED, CLAIMED, Ordering::Acquire, Ordering::Relaxed).is_ok()
        {
            // SAFETY: claimed in `POSTED`: the job is this thread's until it stores `DONE`,
            // and the poster keeps the closure alive until then (`Helpers::join`).
            let job = unsafe { (*slot.job.get()).take() };
            if let Some(Job(f)) = job {
                // SAFETY: see above: the closure is alive and no other thread uses it.
                let f = unsafe { &mut *f };
                let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
                if ran.is_err() {
                    slot.panicked.store(true, Ordering::Release);
                }
            }
            slot.state.store(DONE, Ordering::Release);
            warm_until = Instant::now() + warm;
            continue;
        }
        if Instant::now() < warm_until {
            std::thread::yield_now();
            continue;
        }
        slot.parked.store(true, Ordering::SeqCst);
        if slot.state.load(Ordering::SeqCst) != POSTED && !slot.stop.load(Ordering::SeqCst) {
            std::thread::park();
        }
        slot.parked.store(false, Ordering::SeqCst);
        warm_until = Instant::now() + warm;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    /// Every half runs exactly once, wherever it runs, and `join` returns only after both:
    /// posted halves taken by a warm helper, by a parked one, and taken back.
    #[test]
    fn every_half_runs_once_before_join_returns() {
        let helpers = Helpers::start(1, Duration::from_micros(200)).unwrap();
        for round in 0..2000u64 {
            let (x, y) = (AtomicUsize::new(0), AtomicUsize::new(0));
            let mut a = || {
                x.fetch_add(1, Ordering::Relaxed);
                if round % 3 == 0 {
                    std::thread::sleep(Duration::from_micros(50));
                }
            };
            let mut b = || {
                std::thread::sleep(Duration::from_micros(round % 5 * 10));
                y.fetch_add(1, Ordering::Relaxed);
            };
            helpers.join(&mut a, &mut b);
            assert_eq!((x.load(Ordering::Relaxed), y.load(Ordering::Relaxed)), (1, 1), "round {round}");
            if round % 500 == 0 {
                // Let the helper park.
                std::thread::sleep(Duration::from_millis(2));
            }
        }
    }

    /// Nested joins (a split half that splits again) complete, with every quarter run once.
    #[test]
    fn nested_joins_complete() {
        let helpers = Helpers::start(1, Duration::from_micros(100)).unwrap();
        let n = AtomicUsize::new(0);
        for _ in 0..500 {
            let mut outer_a = || {
                helpers
                    .join(&mut || _ = n.fetch_add(1, Ordering::Relaxed), &mut || _ = n.fetch_add(1, Ordering::Relaxed))
            };
            let mut outer_b = || {
                helpers
                    .join(&mut || _ = n.fetch_add(1, Ordering::Relaxed), &mut || _ = n.fetch_add(1, Ordering::Relaxed))
            };
            helpers.join(&mut outer_a, &mut outer_b);
        }
        assert_eq!(n.load(Ordering::Relaxed), 2000);
    }

    /// A panic in the serving thread's half waits for the helper's half before unwinding, and
    /// the helpers still serve afterwards.
    #[test]
    fn a_panicking_half_waits_for_the_other() {
        let helpers = Helpers::start(1, Duration::from_micros(200)).unwrap();
        let done = AtomicUsize::new(0);
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            helpers.join(&mut || panic!("serving half"), &mut || {
                std::thread::sleep(Duration::from_millis(5));
                done.fetch_add(1, Ordering::Relaxed);
            });
        }));
        assert!(r.is_err());
        // The other half either ran to the end on the helper or was taken back unrun.
        let after_panic = done.load(Ordering::Relaxed);
        assert!(after_panic <= 1);
        let mut b = || _ = done.fetch_add(1, Ordering::Relaxed);
        helpers.join(&mut || {}, &mut b);
        assert_eq!(done.load(Ordering::Relaxed), after_panic + 1);
    }

    /// The split threshold keeps halves of at least `MIN_HALF_NS` of work and whole registers.
    #[test]
    fn halves_are_large_enough() {
        for k in Kernel::ALL {
            let rows = min_half_rows(k);
            assert_eq!(rows % 8, 0);
            assert!(rows as u64 * k.ns_per_row() >= MIN_HALF_NS, "{k:?}");
        }
    }
}
