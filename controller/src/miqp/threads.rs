//! The helper threads of a parallel branch-and-bound search ([`super::Settings::threads`]).
//!
//! Each [`Helper`] is one long-lived thread, started at set-up and joined on drop, that runs
//! one job per solve: the caller lends it a closure that borrows the solve's state
//! ([`Helper::run`] does not return before the helper has finished with it, even when the
//! caller's own part panics), so a solve starts no thread and allocates nothing: the hand-over
//! is one mutex and one condition variable (futex-based in `std` on Linux, no allocation).
//! A panic inside a job is caught on the helper thread and raised again on the caller's.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

/// A job lent to a helper: a closure on the caller's stack, its lifetime erased.
#[derive(Clone, Copy)]
struct Job(*mut (dyn FnMut() + Send + 'static));

// SAFETY: the closure behind the pointer is `Send`, and `Helper::run` keeps it alive and does not
// touch it until the helper has reported that it is done with it.
unsafe impl Send for Job {}

#[derive(Default)]
struct Slot {
    job: Option<Job>,
    /// The last job handed over has returned (or panicked).
    finished: bool,
    panicked: bool,
    quit: bool,
}

struct Shared {
    slot: Mutex<Slot>,
    cv: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Slot> {
        // The slot's fields stay consistent whatever panicked while it was held.
        self.slot.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// One helper thread (see the [module docs](self)).
pub(crate) struct Helper {
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl Helper {
    /// Starts the thread (named `name`); `setup` runs on it first (scheduling priority, CPU
    /// affinity).
    pub(crate) fn spawn(
        name: &str,
        setup: Option<Arc<dyn Fn() + Send + Sync>>,
    ) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot {
                finished: true,
                ..Slot::default()
            }),
            cv: Condvar::new(),
        });
        let inner = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || {
                if let Some(setup) = setup {
                    setup();
                }
                serve(&inner);
            })?;
        Ok(Helper {
            shared,
            handle: Some(handle),
        })
    }

    /// Runs `job` on the helper thread while `own` runs on this one, and returns once both have
    /// returned. Panics (after both have stopped) if either panicked.
    pub(crate) fn run<R>(&self, job: &mut (dyn FnMut() + Send), own: impl FnOnce() -> R) -> R {
        let ptr: *mut (dyn FnMut() + Send + '_) = job;
        // SAFETY: only the lifetime is erased. `Wait` below blocks until the helper has finished
        // the job (it runs on every exit from this function, unwinding included), so the
        // closure outlives every use the helper makes of it.
        let ptr: *mut (dyn FnMut() + Send + 'static) = unsafe { std::mem::transmute(ptr) };
        {
            let mut slot = self.shared.lock();
            debug_assert!(slot.finished && slot.job.is_none());
            slot.job = Some(Job(ptr));
            slot.finished = false;
            slot.panicked = false;
        }
        self.shared.cv.notify_all();
        let wait = Wait(&self.shared);
        let r = own();
        drop(wait);
        if self.shared.lock().panicked {
            panic!("a branch-and-bound helper thread panicked");
        }
        r
    }
}

/// Blocks, when dropped, until the helper has finished its job.
struct Wait<'a>(&'a Shared);

impl Drop for Wait<'_> {
    fn drop(&mut self) {
        let mut slot = self.0.lock();
        while !slot.finished {
            slot = self.0.cv.wait(slot).unwrap_or_else(PoisonError::into_inner);
        }
    }
}

/// The helper thread's loop: waits for a job, runs it, reports, until told to quit.
fn serve(shared: &Shared) {
    loop {
        let job = {
            let mut slot = shared.lock();
            loop {
                if slot.quit {
                    return;
                }
                if let Some(job) = slot.job.take() {
                    break job;
                }
                slot = shared.cv.wait(slot).unwrap_or_else(PoisonError::into_inner);
            }
        };
        // SAFETY: `Helper::run` keeps the closure alive until `finished` is set below.
        let result = catch_unwind(AssertUnwindSafe(|| unsafe { (*job.0)() }));
        let mut slot = shared.lock();
        slot.finished = true;
        slot.panicked = result.is_err();
        drop(slot);
        shared.cv.notify_all();
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        self.shared.lock().quit = true;
        self.shared.cv.notify_all();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn a_job_runs_on_the_helper_beside_the_callers_part() {
        let helper = Helper::spawn("test-helper", None).unwrap();
        let caller = std::thread::current().id();
        for round in 0..50 {
            let count = AtomicUsize::new(0);
            let mut on: Option<std::thread::ThreadId> = None;
            let mut job = || {
                count.fetch_add(1, Ordering::SeqCst);
                on = Some(std::thread::current().id());
            };
            let own = helper.run(&mut job, || {
                count.fetch_add(10, Ordering::SeqCst);
                round
            });
            assert_eq!(own, round);
            assert_eq!(count.load(Ordering::SeqCst), 11);
            assert!(on.is_some_and(|id| id != caller));
        }
    }

    #[test]
    fn a_panicking_job_is_reported_and_the_helper_serves_on() {
        let helper = Helper::spawn("test-helper", None).unwrap();
        let mut bad = || panic!("job panic (expected in this test)");
        let r = catch_unwind(AssertUnwindSafe(|| helper.run(&mut bad, || ())));
        assert!(r.is_err());
        let mut ran = false;
        let mut good = || ran = true;
        helper.run(&mut good, || ());
        assert!(ran);
    }

    #[test]
    fn the_caller_waits_for_the_job_even_when_its_own_part_panics() {
        let helper = Helper::spawn("test-helper", None).unwrap();
        let done = AtomicUsize::new(0);
        let mut slow = || {
            std::thread::sleep(std::time::Duration::from_millis(50));
            done.store(1, Ordering::SeqCst);
        };
        let r = catch_unwind(AssertUnwindSafe(|| {
            helper.run(&mut slow, || panic!("own panic (expected in this test)"))
        }));
        assert!(r.is_err());
        // `run` returned (by unwinding) only after the job had finished with its borrows.
        assert_eq!(done.load(Ordering::SeqCst), 1);
    }
}
