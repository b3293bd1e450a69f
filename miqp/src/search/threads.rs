//! The helper threads of a parallel branch-and-bound search ([`crate::Settings::threads`]).
//!
//! Each [`Helper`] is one long-lived thread, started at set-up and joined on drop. A solve lends
//! it a job, a closure that borrows the solve's state ([`Helper::lend`]), and starts that job
//! whenever there is work to share ([`Lease::start`]); the job returns when it finds none, and
//! the helper sleeps until the next start. Dropping the lease waits until the helper is done
//! with the job. So a solve starts no thread and allocates nothing (a start is one mutex and
//! one condition variable, futex-based in `std` on Linux), and a solve that never shares work
//! (a tree of one node) never wakes the helper. A panic inside a job is caught on the helper
//! thread and raised again when the lease is dropped.

use std::marker::PhantomData;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

/// Stack of a helper thread. A node evaluation needs a few kB (no recursion; clarabel's solve
/// included); with `mlockall` every page of a stack is resident, and the default 2 MiB would
/// be most of a helper's memory.
const HELPER_STACK: usize = 256 * 1024;

/// A job lent to a helper: a closure owned by the lender, its lifetime erased.
#[derive(Clone, Copy)]
struct Job(*mut (dyn FnMut() + Send + 'static));

// SAFETY: the closure behind the pointer is `Send`, and the lease keeps it alive (and does not
// touch it) until the helper has reported that it is done with it.
unsafe impl Send for Job {}

#[derive(Default)]
struct Slot {
    /// The job lent now (None between leases).
    lent: Option<Job>,
    /// A start is pending (the helper has not picked it up yet).
    start: bool,
    /// The helper is running the job.
    running: bool,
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

/// A job lent to a [`Helper`]: [`Self::start`] runs it (again) there; dropping the lease waits
/// until the helper is done with it.
pub(crate) struct Lease<'a> {
    shared: &'a Shared,
    _job: PhantomData<&'a mut ()>,
}

impl Helper {
    /// Starts the thread (named `name`); `setup` runs on it first (scheduling priority, CPU
    /// affinity).
    pub(crate) fn spawn(
        name: &str,
        setup: Option<Arc<dyn Fn() + Send + Sync>>,
    ) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot::default()),
            cv: Condvar::new(),
        });
        let inner = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name(name.to_owned())
            .stack_size(HELPER_STACK)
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

    /// Lends `job` to the helper until the returned lease is dropped (one lease at a time).
    ///
    /// # Safety
    ///
    /// The lease must be dropped, not leaked (`mem::forget`): its drop is what keeps the helper
    /// from running `job` after `job`'s borrows have ended.
    pub(crate) unsafe fn lend<'a>(&'a self, job: &'a mut (dyn FnMut() + Send)) -> Lease<'a> {
        let ptr: *mut (dyn FnMut() + Send + 'a) = job;
        // SAFETY: only the lifetime is erased; the lease (not leaked, by the caller's promise)
        // waits in its drop until the helper no longer uses the closure.
        let ptr: *mut (dyn FnMut() + Send + 'static) = unsafe { std::mem::transmute(ptr) };
        let mut slot = self.shared.lock();
        debug_assert!(slot.lent.is_none() && !slot.running && !slot.start);
        slot.lent = Some(Job(ptr));
        slot.panicked = false;
        Lease {
            shared: &self.shared,
            _job: PhantomData,
        }
    }
}

impl Lease<'_> {
    /// Runs the job on the helper, unless a run is pending; a start while the job runs makes
    /// the helper run it once more when it returns.
    pub(crate) fn start(&self) {
        let mut slot = self.shared.lock();
        if !slot.start {
            slot.start = true;
            drop(slot);
            self.shared.cv.notify_all();
        }
    }
}

impl Drop for Lease<'_> {
    fn drop(&mut self) {
        let mut slot = self.shared.lock();
        // A start not picked up yet is cancelled; a running job is waited for.
        slot.start = false;
        while slot.running {
            slot = self
                .shared
                .cv
                .wait(slot)
                .unwrap_or_else(PoisonError::into_inner);
        }
        slot.lent = None;
        let panicked = std::mem::take(&mut slot.panicked);
        drop(slot);
        if panicked && !std::thread::panicking() {
            panic!("a branch-and-bound helper thread panicked");
        }
    }
}

/// The helper thread's loop: waits for a start, runs the job, until told to quit.
fn serve(shared: &Shared) {
    loop {
        let job = {
            let mut slot = shared.lock();
            loop {
                if slot.quit {
                    return;
                }
                if slot.start {
                    if let Some(job) = slot.lent {
                        slot.start = false;
                        slot.running = true;
                        break job;
                    }
                }
                slot = shared.cv.wait(slot).unwrap_or_else(PoisonError::into_inner);
            }
        };
        // SAFETY: the lease keeps the closure alive while `running` is set (its drop waits).
        let result = catch_unwind(AssertUnwindSafe(|| unsafe { (*job.0)() }));
        let mut slot = shared.lock();
        slot.running = false;
        slot.panicked |= result.is_err();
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
    fn started_jobs_run_on_the_helper_and_the_lease_waits_for_them() {
        let helper = Helper::spawn("test-helper", None).unwrap();
        let caller = std::thread::current().id();
        for _ in 0..20 {
            let (began, done) = (AtomicUsize::new(0), AtomicUsize::new(0));
            let mut on = None;
            let mut job = || {
                began.fetch_add(1, Ordering::SeqCst);
                std::thread::sleep(std::time::Duration::from_millis(2));
                on = Some(std::thread::current().id());
                done.fetch_add(1, Ordering::SeqCst);
            };
            {
                // SAFETY: dropped at the end of this block.
                let lease = unsafe { helper.lend(&mut job) };
                lease.start();
                while began.load(Ordering::SeqCst) == 0 {
                    std::thread::yield_now();
                }
            }
            // The drop waited for the run to finish.
            assert_eq!(done.load(Ordering::SeqCst), began.load(Ordering::SeqCst));
            assert!(on.is_some_and(|id| id != caller));
        }
        // A lease never started runs nothing.
        let mut ran = false;
        let mut job = || ran = true;
        // SAFETY: dropped at once.
        drop(unsafe { helper.lend(&mut job) });
        assert!(!ran);
    }

    #[test]
    fn a_start_while_the_job_runs_runs_it_again() {
        let helper = Helper::spawn("test-helper", None).unwrap();
        let count = AtomicUsize::new(0);
        let started = AtomicUsize::new(0);
        let mut job = || {
            started.fetch_add(1, Ordering::SeqCst);
            std::thread::sleep(std::time::Duration::from_millis(20));
            count.fetch_add(1, Ordering::SeqCst);
        };
        // SAFETY: dropped below.
        let lease = unsafe { helper.lend(&mut job) };
        lease.start();
        while started.load(Ordering::SeqCst) == 0 {
            std::thread::yield_now();
        }
        lease.start();
        // Wait for the second run to begin: a start pending at the drop is cancelled.
        while started.load(Ordering::SeqCst) < 2 {
            std::thread::yield_now();
        }
        drop(lease);
        assert_eq!(count.load(Ordering::SeqCst), 2);
    }

    #[test]
    fn a_panicking_job_is_raised_at_the_drop_and_the_helper_serves_on() {
        let helper = Helper::spawn("test-helper", None).unwrap();
        let began = AtomicUsize::new(0);
        let mut bad = || {
            began.store(1, Ordering::SeqCst);
            panic!("job panic (expected in this test)")
        };
        let r = catch_unwind(AssertUnwindSafe(|| {
            // SAFETY: dropped inside this closure.
            let lease = unsafe { helper.lend(&mut bad) };
            lease.start();
            while began.load(Ordering::SeqCst) == 0 {
                std::thread::yield_now();
            }
        }));
        assert!(r.is_err());
        let mut ran = false;
        let mut good = || ran = true;
        {
            // SAFETY: dropped at the end of this block.
            let lease = unsafe { helper.lend(&mut good) };
            lease.start();
            // The drop may cancel a start not yet picked up: wait until it is.
            while !helper.shared.lock().running && helper.shared.lock().start {
                std::thread::yield_now();
            }
        }
        assert!(ran);
    }
}
