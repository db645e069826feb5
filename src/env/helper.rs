//! Helper threads that share one loop with the caller, for [`VecEnv::step`](super::VecEnv::step).
//!
//! A vectorized step lasts a few hundred microseconds and comes again a few microseconds
//! later. Rayon's workers go to sleep after ~33 idle rounds, and waking one on this kind of
//! (virtual) machine took 19–30 µs of every ~230 µs step. These helpers instead spin for
//! [`SPIN`] after each round before they park (`ADR_HELPER_SPIN_US` changes it), so
//! back-to-back steps start on all cores at once; a helper that did park is woken as usual.
//!
//! [`run`] is the only entry: it runs `task` on the calling thread and on every helper, and
//! returns when all have finished. The process has one set of helpers (as many as rayon's
//! thread count at first use, less the caller); a call that finds them busy (another thread
//! stepping its own vectorized env, or a nested call) runs `task` on the caller alone, which
//! gives the same results because the task divides its work dynamically.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// How long an idle helper spins before it parks, unless the environment variable
/// `ADR_HELPER_SPIN_US` (read once, microseconds) says otherwise; 0 parks at once.
pub(crate) const SPIN: Duration = Duration::from_micros(200);

fn spin_time() -> Duration {
    std::env::var("ADR_HELPER_SPIN_US")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .map_or(SPIN, Duration::from_micros)
}

/// The task of one round, its lifetime erased. It is only dereferenced between the round's
/// start and the moment its helper decrements `remaining`, and [`run`] does not return (nor
/// unwind) before `remaining` is zero, so the borrow outlives every use.
#[derive(Clone, Copy)]
struct TaskPtr(*const (dyn Fn(bool) + Sync));

// SAFETY: the pointee is `Sync` and outlives its use (see `TaskPtr`).
unsafe impl Send for TaskPtr {}

struct Pool {
    /// Taken by the caller of a round.
    busy: AtomicBool,
    /// Rounds started.
    epoch: AtomicU64,
    task: Mutex<Option<TaskPtr>>,
    /// Helpers that have not finished the current round.
    remaining: AtomicUsize,
    /// A helper's task panicked this round.
    panicked: AtomicBool,
    /// Per helper: parked, so the next round must unpark it.
    sleeping: Vec<AtomicBool>,
    /// The helper threads, helper i at index i (set once they are spawned).
    threads: OnceLock<Vec<Thread>>,
}

fn pool() -> &'static Pool {
    static POOL: OnceLock<&'static Pool> = OnceLock::new();
    POOL.get_or_init(|| {
        let n = rayon::current_num_threads().saturating_sub(1);
        let pool: &'static Pool = Box::leak(Box::new(Pool {
            busy: AtomicBool::new(false),
            epoch: AtomicU64::new(0),
            task: Mutex::new(None),
            remaining: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
            sleeping: (0..n).map(|_| AtomicBool::new(false)).collect(),
            threads: OnceLock::new(),
        }));
        // a helper that cannot be spawned ends the list, so indices stay those of `sleeping`
        let threads = (0..n)
            .map_while(|i| {
                std::thread::Builder::new()
                    .name(format!("adr-vec-env-{i}"))
                    .spawn(move || helper_loop(pool, i))
                    .ok()
                    .map(|h| h.thread().clone())
            })
            .collect();
        let _ = pool.threads.set(threads);
        pool
    })
}

fn helper_loop(pool: &'static Pool, i: usize) {
    let sleeping = &pool.sleeping[i];
    let spin = spin_time();
    // helpers are created before the first round, whenever this thread gets to run
    let mut seen = 0;
    loop {
        // spin, then park, until a new round starts
        let idle = Instant::now();
        let mut spins = 0u32;
        while pool.epoch.load(Ordering::Acquire) == seen {
            std::hint::spin_loop();
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(64) && idle.elapsed() >= spin {
                sleeping.store(true, Ordering::SeqCst);
                while pool.epoch.load(Ordering::SeqCst) == seen {
                    std::thread::park();
                }
                sleeping.store(false, Ordering::SeqCst);
            }
        }
        seen = pool.epoch.load(Ordering::Acquire);
        let task = pool.task.lock().map(|t| *t).unwrap_or(None);
        if let Some(TaskPtr(f)) = task {
            // SAFETY: see `TaskPtr`: the caller waits for `remaining` to reach zero.
            let f = unsafe { &*f };
            if catch_unwind(AssertUnwindSafe(|| f(false))).is_err() {
                pool.panicked.store(true, Ordering::Release);
            }
        }
        pool.remaining.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Ends a round: waits (even while unwinding) until every helper has finished it, then
/// frees the helpers.
struct RoundGuard(&'static Pool);

impl RoundGuard {
    /// Spin until every helper has finished the round. After [`RESCUE`] of waiting, unpark
    /// every helper again (a spurious wake-up is harmless) and yield between checks: a
    /// resumed training was once seen waiting forever here on a helper parked with the round
    /// unstarted, a lost wake-up whose cause was not found; this makes such a wake-up late
    /// instead of lost.
    fn wait(&self) {
        let start = Instant::now();
        let mut spins = 0u32;
        while self.0.remaining.load(Ordering::Acquire) != 0 {
            std::hint::spin_loop();
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1024) && start.elapsed() >= RESCUE {
                for t in self.0.threads.get().map_or(&[][..], Vec::as_slice) {
                    t.unpark();
                }
                std::thread::yield_now();
            }
        }
    }
}

/// How long a round waits for its helpers before it wakes them again (a round lasts a few
/// hundred microseconds).
const RESCUE: Duration = Duration::from_millis(2);

impl Drop for RoundGuard {
    fn drop(&mut self) {
        self.wait();
        *self.0.task.lock().unwrap_or_else(|e| e.into_inner()) = None;
        self.0.busy.store(false, Ordering::Release);
    }
}

/// Run `task(true)` on the calling thread and `task(false)` on every idle helper, and return
/// when all calls have returned. With no helpers, or when they are busy, only `task(true)`
/// runs, so `task` must be able to do all the work alone (take work items until none are
/// left).
///
/// # Panics
/// If a helper's call panicked (after every call has returned).
pub(crate) fn run(task: &(dyn Fn(bool) + Sync)) {
    let pool = pool();
    let threads = pool.threads.get().map_or(&[][..], Vec::as_slice);
    if threads.is_empty()
        || pool
            .busy
            .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
            .is_err()
    {
        task(true);
        return;
    }
    // SAFETY (lifetime erasure): `RoundGuard` waits for every helper before this returns.
    let ptr: *const (dyn Fn(bool) + Sync) = task;
    let ptr: *const (dyn Fn(bool) + Sync + 'static) = unsafe { std::mem::transmute(ptr) };
    *pool.task.lock().unwrap_or_else(|e| e.into_inner()) = Some(TaskPtr(ptr));
    pool.panicked.store(false, Ordering::Relaxed);
    pool.remaining.store(threads.len(), Ordering::Release);
    let guard = RoundGuard(pool);
    pool.epoch.fetch_add(1, Ordering::SeqCst);
    for (sleeping, t) in pool.sleeping.iter().zip(threads) {
        if sleeping.swap(false, Ordering::SeqCst) {
            t.unpark();
        }
    }
    task(true);
    guard.wait();
    let panicked = pool.panicked.load(Ordering::Acquire);
    drop(guard);
    assert!(!panicked, "a vec env helper thread panicked");
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Every item is taken exactly once, whoever takes it, round after round (also after
    /// the helpers have parked).
    #[test]
    fn every_item_once_per_round() {
        for round in 0..200 {
            let next = AtomicUsize::new(0);
            let hits: Vec<AtomicUsize> = (0..64).map(|_| AtomicUsize::new(0)).collect();
            super::run(&|_| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= hits.len() {
                        break;
                    }
                    hits[i].fetch_add(1, Ordering::Relaxed);
                }
            });
            assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 1));
            if round % 50 == 49 {
                std::thread::sleep(2 * super::SPIN);
            }
        }
    }

    /// Concurrent callers fall back to running alone, and still do all the work.
    #[test]
    fn concurrent_callers() {
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| {
                    for _ in 0..100 {
                        let n = AtomicUsize::new(0);
                        let next = AtomicUsize::new(0);
                        super::run(&|_| {
                            while next.fetch_add(1, Ordering::Relaxed) < 32 {
                                n.fetch_add(1, Ordering::Relaxed);
                            }
                        });
                        assert_eq!(n.load(Ordering::Relaxed), 32);
                    }
                });
            }
        });
    }
}
