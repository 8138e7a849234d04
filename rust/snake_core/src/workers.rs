//! Threads that run their shares of each batch step beside the calling thread, which runs share 0.
//!
//! Between steps a worker waits awake for `STAY_AWAKE` (spinning, and yielding its core to any
//! other runnable thread), then parks. A step's caller does not wait for a worker that has not
//! started its share by the time the caller's own share is done: it cancels that share (in a
//! batch step the caller has then taken its jobs as well). So a step never waits for a worker to
//! wake from parking, and a waiting worker starts within ~1 us.
//!
//! Measured against the rayon pool this replaced (a scope per step, each pool thread queueing its
//! own wait for the next one), 16-env batch steps without switches on 2 threads in Rust, 25
//! rounds of 2,000 steps in 5 pairs of alternated processes (2026-12-18, a noisy spell of the VM):
//! median step 64.4 against 70.4 us; speedup over one thread 1.75x against 1.64x (medians of the
//! rounds; quartiles 1.65-1.82x against 1.56-1.77x).

use std::any::Any;
use std::cell::UnsafeCell;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long a worker waits awake after a step for the next one: a parked thread takes ~100 us
/// to wake on a small VM (a quarter of a 16-env step), and SB3's PPO leaves ~1 ms between steps
/// (inference and bookkeeping).
pub const STAY_AWAKE: Duration = Duration::from_micros(2000);

/// Looks at the step counter, a spin-loop hint after each, before a waiting worker yields its core.
const SPINS: usize = 32;

/// A value on cache lines of its own (128 bytes: a pair, for the adjacent-line prefetcher), so
/// that one thread's updates do not evict another's.
#[repr(align(128))]
pub(crate) struct OwnLine<T>(pub(crate) T);

/// One step's task: called with each thread's index, 0 on the calling thread.
type Task<'a> = &'a (dyn Fn(usize) + Sync);

/// The worker threads of a batch; dropping it stops and joins them.
pub struct Workers {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

struct Shared {
    /// Steps begun.
    step: OwnLine<AtomicU64>,
    /// The task of the step begun last, set before `step` counts it and kept until the caller
    /// has seen every worker's share of it done or cancelled.
    task: UnsafeCell<Option<Task<'static>>>,
    workers: Vec<OwnLine<WorkerState>>,
    quit: AtomicBool,
    /// A panic of a worker's share, for the caller to resume.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
}

// SAFETY: `task` is written only in `Workers::run` (one at a time: it takes `&mut Workers`), while
// no worker may read it; everything else is atomics and a mutex.
unsafe impl Sync for Shared {}

struct WorkerState {
    /// 2 s when the worker took its share of step s, 2 s + 1 when the caller cancelled it.
    claim: AtomicU64,
    /// The last step whose share the worker finished.
    done: AtomicU64,
    parked: AtomicBool,
}

impl WorkerState {
    /// Settle the worker's share of `step`, as taken by the worker or cancelled by the caller,
    /// unless the other side has already: true if this call settled it.
    fn settle(&self, step: u64, cancel: bool) -> bool {
        let claim = self.claim.load(Ordering::Acquire);
        let settled = 2 * step + cancel as u64;
        claim < 2 * step && self.claim.compare_exchange(claim, settled, Ordering::AcqRel, Ordering::Acquire).is_ok()
    }
}

impl Workers {
    /// `count` worker threads (shares 1..=count).
    pub fn new(count: usize) -> std::io::Result<Self> {
        let state =
            || WorkerState { claim: AtomicU64::new(0), done: AtomicU64::new(0), parked: AtomicBool::new(false) };
        let shared = Arc::new(Shared {
            step: OwnLine(AtomicU64::new(0)),
            task: UnsafeCell::new(None),
            workers: (0..count).map(|_| OwnLine(state())).collect(),
            quit: AtomicBool::new(false),
            panic: Mutex::new(None),
        });
        let mut workers = Self { shared, threads: Vec::with_capacity(count) };
        for index in 1..=count {
            let shared = Arc::clone(&workers.shared);
            // On failure, the threads started so far are stopped by `drop(workers)`.
            let thread =
                std::thread::Builder::new().name(format!("snake-batch-{index}")).spawn(move || work(&shared, index))?;
            workers.threads.push(thread);
        }
        Ok(workers)
    }

    /// Threads in all, the caller's included.
    pub fn threads(&self) -> usize {
        self.threads.len() + 1
    }

    /// Run `task(0)` here and `task(i)` on worker i, unless worker i has not claimed its share
    /// by the time the caller checks, after `task(0)`: `task` must then do without it. Returns
    /// once every claimed share has ended; a panic of any share is resumed here (the caller's
    /// own first).
    pub fn run(&mut self, task: Task<'_>) {
        let shared = &*self.shared;
        // SAFETY: workers read `task` only in a step whose share they claimed, and this call (the
        // only one: it borrows `self` mutably) returns or unwinds only once every share of its
        // step is done or cancelled, so the reference never outlives `task`. No worker reads it
        // now: the last step's shares are all settled.
        unsafe { *shared.task.get() = Some(std::mem::transmute::<Task<'_>, Task<'static>>(task)) };
        let step = shared.step.0.fetch_add(1, Ordering::SeqCst) + 1;
        for (state, thread) in shared.workers.iter().zip(&self.threads) {
            if state.0.parked.load(Ordering::SeqCst) {
                thread.thread().unpark();
            }
        }
        let mine = catch_unwind(AssertUnwindSafe(|| task(0)));
        for state in &shared.workers {
            let state = &state.0;
            if state.settle(step, true) {
                continue;
            }
            while state.done.load(Ordering::Acquire) != step {
                std::hint::spin_loop();
                std::thread::yield_now();
            }
        }
        // SAFETY: as above: every share of this step is settled.
        unsafe { *shared.task.get() = None };
        let theirs = shared.panic.lock().unwrap_or_else(PoisonError::into_inner).take();
        if let Some(panic) = mine.err().or(theirs) {
            resume_unwind(panic);
        }
    }
}

impl Drop for Workers {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        for thread in self.threads.drain(..) {
            thread.thread().unpark();
            // A worker that died (see `work`) has nothing to report.
            let _ = thread.join();
        }
    }
}

/// Worker `index`'s loop: wait for a step, take its share unless cancelled, repeat until told
/// to quit.
fn work(shared: &Shared, index: usize) {
    let state = &shared.workers[index - 1].0;
    let mut seen = 0;
    loop {
        let idle_since = Instant::now();
        let step = loop {
            let step = shared.step.0.load(Ordering::Acquire);
            if step != seen {
                break step;
            }
            if shared.quit.load(Ordering::Acquire) {
                return;
            }
            if idle_since.elapsed() < STAY_AWAKE {
                for _ in 0..SPINS {
                    if shared.step.0.load(Ordering::Relaxed) != seen {
                        break;
                    }
                    std::hint::spin_loop();
                }
                std::thread::yield_now();
            } else {
                // Told to park, the caller unparks it after counting the step (both sides
                // sequentially consistent, so one of them sees the other's store).
                state.parked.store(true, Ordering::SeqCst);
                if shared.step.0.load(Ordering::SeqCst) == seen && !shared.quit.load(Ordering::SeqCst) {
                    std::thread::park();
                }
                state.parked.store(false, Ordering::SeqCst);
            }
        };
        seen = step;
        if state.settle(step, false) {
            // The share is done when this ends, however it ends: the caller waits for it.
            let _done = Done(&state.done, step);
            // SAFETY: set before the step was counted, kept until this share is done.
            let task = unsafe { *shared.task.get() }.expect("a step's task is set before the step begins");
            if let Err(panic) = catch_unwind(AssertUnwindSafe(|| task(index))) {
                // The first panic of the step is the one resumed.
                shared.panic.lock().unwrap_or_else(PoisonError::into_inner).get_or_insert(panic);
            }
        }
    }
}

/// Stores the step in `done` when dropped.
struct Done<'a>(&'a AtomicU64, u64);

impl Drop for Done<'_> {
    fn drop(&mut self) {
        self.0.store(self.1, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    /// Wait (at most 10 s, for a loaded machine) until `count` reaches `n`.
    fn wait_for(count: &AtomicUsize, n: usize) {
        let start = Instant::now();
        while count.load(Ordering::SeqCst) < n && start.elapsed() < Duration::from_secs(10) {
            std::thread::yield_now();
        }
    }

    /// Every share runs once a step when the caller's share waits for the others; right after a
    /// pause longer than STAY_AWAKE (the workers parked) a caller that does not wait cancels the
    /// shares not started rather than waiting for them; no share ever runs twice.
    #[test]
    fn each_share_runs_once_and_late_ones_are_cancelled() {
        let mut workers = Workers::new(3).unwrap();
        assert_eq!(workers.threads(), 4);
        let runs: Vec<AtomicUsize> = (0..4).map(|_| AtomicUsize::new(0)).collect();
        let mut cancelled = 0;
        for step in 0..300 {
            let after_pause = step % 50 == 0;
            let started = AtomicUsize::new(0);
            let before: Vec<usize> = runs.iter().map(|r| r.load(Ordering::SeqCst)).collect();
            workers.run(&|i| {
                runs[i].fetch_add(1, Ordering::SeqCst);
                if i > 0 {
                    started.fetch_add(1, Ordering::SeqCst);
                } else if !after_pause {
                    wait_for(&started, 3);
                }
            });
            let ran: Vec<usize> = runs.iter().zip(&before).map(|(r, b)| r.load(Ordering::SeqCst) - b).collect();
            assert_eq!(ran[0], 1, "step {step}: the caller's share");
            for (i, &n) in ran.iter().enumerate().skip(1) {
                assert!(if after_pause { n <= 1 } else { n == 1 }, "step {step}: share {i} ran {n} times");
                cancelled += 1 - n;
            }
            if step % 50 == 49 {
                std::thread::sleep(STAY_AWAKE * 3);
            }
        }
        assert!(cancelled > 0, "no share was cancelled after a pause");
    }

    /// A panic in a worker's share reaches the caller, and the workers go on with later steps.
    #[test]
    fn a_workers_panic_reaches_the_caller_and_later_steps_run() {
        let mut workers = Workers::new(1).unwrap();
        for _ in 0..20 {
            let started = AtomicUsize::new(0);
            let result = catch_unwind(AssertUnwindSafe(|| {
                workers.run(&|i| {
                    if i == 1 {
                        started.fetch_add(1, Ordering::SeqCst);
                        panic!("share 1");
                    }
                    wait_for(&started, 1);
                })
            }));
            assert!(result.is_err(), "the worker's panic must reach the caller");
        }
        let ran = AtomicUsize::new(0);
        workers.run(&|i| {
            ran.fetch_add(1, Ordering::SeqCst);
            if i == 0 {
                wait_for(&ran, 2);
            }
        });
        assert_eq!(ran.load(Ordering::SeqCst), 2);
    }

    /// A panic in the caller's own share comes out of `run` only after the worker's share, which
    /// still uses the task, has ended.
    #[test]
    fn the_callers_panic_waits_for_the_workers_share() {
        let mut workers = Workers::new(1).unwrap();
        for _ in 0..20 {
            let (started, finished) = (AtomicUsize::new(0), AtomicUsize::new(0));
            let result = catch_unwind(AssertUnwindSafe(|| {
                workers.run(&|i| {
                    if i == 1 {
                        started.fetch_add(1, Ordering::SeqCst);
                        std::thread::sleep(Duration::from_millis(2));
                        finished.fetch_add(1, Ordering::SeqCst);
                    } else {
                        wait_for(&started, 1);
                        panic!("share 0");
                    }
                })
            }));
            assert!(result.is_err());
            assert_eq!(finished.load(Ordering::SeqCst), 1, "run returned while the worker's share ran");
        }
    }
}
