//! A team of threads that spin, rather than sleep, between the short steps of a parallel loop.
//!
//! A logdet GA generation on the sample unit's full table takes 1-2 ms, in two parallel steps
//! (scoring the children; filling the pose cache beside drawing the next children). Rayon puts a
//! worker that finds no work to sleep within microseconds and wakes it through the kernel, and
//! a thread outside its pool that hands it work sleeps until the work is done: some ten
//! context switches a generation, each a wake-up that costs tens of microseconds on a virtual
//! machine. A team's helpers instead spin on an atomic step counter between steps, and the
//! caller (thread 0) works beside them, so a generation makes no system call.
//!
//! The protocol: thread 0 publishes a step's data (behind locks that it then only reads), then
//! [`Signals::start`]s the step; each helper sees the step change ([`Signals::next_step`]),
//! claims jobs from the back ([`Signals::claim_back`]) while thread 0 claims from the front
//! ([`Signals::claim_front`]), so that each works through neighbouring jobs, and reports with
//! [`Signals::finish`]; thread 0 waits for all of them ([`Signals::wait_helpers`]) before it
//! writes again. A helper that panics poisons the team, so that thread 0 panics instead of
//! waiting for it; when thread 0 returns or panics, the helpers stop.
//!
//! Spinning costs a core while thread 0 works alone between steps (about a tenth of a
//! generation), so a team is for a loop that owns the machine's threads: the GA uses one only
//! when it is called from outside rayon's pool (see `ga::run_tuned`).

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

/// Spins a waiting thread makes before it also yields to the kernel's scheduler on each round
/// (a wait that long means that the machine is oversubscribed).
const SPINS_BEFORE_YIELD: u32 = 1 << 16;

/// The atomics a team shares.
#[derive(Debug)]
pub struct Signals {
    /// Incremented by thread 0 to start a step.
    step: AtomicUsize,
    /// Helpers that finished the current step.
    done: AtomicUsize,
    /// Unclaimed jobs of the current step: `front << 32 | back`, the range `front .. back`.
    claims: AtomicU64,
    stop: AtomicBool,
    poisoned: AtomicBool,
    helpers: usize,
}

impl Signals {
    fn new(helpers: usize) -> Signals {
        Signals {
            step: AtomicUsize::new(0),
            done: AtomicUsize::new(0),
            claims: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            poisoned: AtomicBool::new(false),
            helpers,
        }
    }

    /// Helper threads (thread 0 not counted).
    pub fn helpers(&self) -> usize {
        self.helpers
    }

    /// Thread 0: starts a step of `jobs` jobs (0: a step without jobs to claim). Everything
    /// thread 0 wrote before is visible to the helpers once they see the step.
    pub fn start(&self, jobs: usize) {
        let jobs = u32::try_from(jobs).expect("fewer than 2^32 jobs a step");
        self.claims.store(jobs as u64, Ordering::Relaxed);
        self.done.store(0, Ordering::Relaxed);
        self.step.fetch_add(1, Ordering::Release);
    }

    /// Helper: waits for the step after `seen` (0 before the first) and returns its number, or
    /// `None` when the team stops.
    pub fn next_step(&self, seen: usize) -> Option<usize> {
        self.spin_until(|| self.step.load(Ordering::Acquire) != seen);
        (!self.stop.load(Ordering::Acquire)).then(|| self.step.load(Ordering::Acquire))
    }

    /// Thread 0: the first unclaimed job, if any.
    pub fn claim_front(&self) -> Option<usize> {
        self.claim(|front, back| (front, (front + 1) << 32 | back))
    }

    /// Helper: the last unclaimed job, if any.
    pub fn claim_back(&self) -> Option<usize> {
        self.claim(|front, back| (back - 1, front << 32 | (back - 1)))
    }

    fn claim(&self, take: impl Fn(u64, u64) -> (u64, u64)) -> Option<usize> {
        let mut current = self.claims.load(Ordering::Relaxed);
        loop {
            let (front, back) = (current >> 32, current & 0xFFFF_FFFF);
            if front >= back {
                return None;
            }
            let (job, next) = take(front, back);
            match self.claims.compare_exchange_weak(
                current,
                next,
                Ordering::Relaxed,
                Ordering::Relaxed,
            ) {
                Ok(_) => return Some(job as usize),
                Err(seen) => current = seen,
            }
        }
    }

    /// Helper: reports the current step done. Everything it wrote before is visible to thread
    /// 0 once [`Signals::wait_helpers`] returns.
    pub fn finish(&self) {
        self.done.fetch_add(1, Ordering::Release);
    }

    /// Thread 0: waits until every helper finished the current step.
    ///
    /// # Panics
    /// If a helper panicked.
    pub fn wait_helpers(&self) {
        self.spin_until(|| self.done.load(Ordering::Acquire) == self.helpers);
    }

    fn spin_until(&self, ready: impl Fn() -> bool) {
        let mut spins = 0u32;
        while !ready() {
            if self.poisoned.load(Ordering::Relaxed) {
                panic!("a helper thread of the team panicked");
            }
            if self.stop.load(Ordering::Relaxed) {
                return;
            }
            if spins < SPINS_BEFORE_YIELD {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }
}

/// Stops the helpers when thread 0 leaves [`run`], returning or panicking.
struct StopOnDrop<'s>(&'s Signals);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        self.0.stop.store(true, Ordering::Release);
        self.0.step.fetch_add(1, Ordering::Release);
    }
}

/// Poisons the team if a helper panics.
struct PoisonOnPanic<'s>(&'s Signals);

impl Drop for PoisonOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.poisoned.store(true, Ordering::Release);
        }
    }
}

/// Runs `main` on this thread (thread 0) and `helper(signals, h)` for `h` in `0 .. helpers`
/// on scoped threads, until `main` returns; returns what it returns. A helper should loop on
/// [`Signals::next_step`] until it returns `None`.
pub fn run<R>(
    helpers: usize,
    main: impl FnOnce(&Signals) -> R,
    helper: impl Fn(&Signals, usize) + Sync,
) -> R {
    let signals = Signals::new(helpers);
    std::thread::scope(|scope| {
        for h in 0..helpers {
            let (signals, helper) = (&signals, &helper);
            scope.spawn(move || {
                let _poison = PoisonOnPanic(signals);
                helper(signals, h)
            });
        }
        let _stop = StopOnDrop(&signals);
        main(&signals)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn every_job_of_every_step_is_done_once() {
        // Three helpers and thread 0 share 200 steps of up to 50 jobs; each job adds its number
        // to the step's total, which must come out as the sum of 0 .. jobs.
        let totals = Mutex::new(Vec::new());
        let sums: Vec<AtomicUsize> = (0..200).map(|_| AtomicUsize::new(0)).collect();
        let jobs_of = |step: usize| (step * 7) % 51;
        run(
            3,
            |signals| {
                for step in 1..=200 {
                    signals.start(jobs_of(step));
                    while let Some(j) = signals.claim_front() {
                        sums[step - 1].fetch_add(j + 1, Ordering::Relaxed);
                    }
                    signals.wait_helpers();
                    totals
                        .lock()
                        .unwrap()
                        .push(sums[step - 1].load(Ordering::Relaxed));
                }
            },
            |signals, _| {
                let mut seen = 0;
                while let Some(step) = signals.next_step(seen) {
                    seen = step;
                    while let Some(j) = signals.claim_back() {
                        sums[step - 1].fetch_add(j + 1, Ordering::Relaxed);
                    }
                    signals.finish();
                }
            },
        );
        let totals = totals.into_inner().unwrap();
        let expected: Vec<usize> = (1..=200)
            .map(|s| jobs_of(s) * (jobs_of(s) + 1) / 2)
            .collect();
        assert_eq!(totals, expected);
    }

    #[test]
    fn a_helper_that_panics_makes_thread_0_panic_instead_of_waiting() {
        let result = std::panic::catch_unwind(|| {
            run(
                1,
                |signals| {
                    signals.start(1);
                    signals.wait_helpers();
                },
                |signals, _| {
                    if signals.next_step(0).is_some() {
                        panic!("a helper fails");
                    }
                },
            )
        });
        assert!(result.is_err());
    }
}
