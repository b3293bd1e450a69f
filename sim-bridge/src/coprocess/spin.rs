//! The lockstep spin: while the bridge waits for a plan it may poll for it instead of sleeping
//! on `PLAN_EVENT` (`--spin-wait-us`), so that the plan is seen within a microsecond of its
//! publication rather than after a scheduler wake-up (tens of microseconds on a virtual
//! machine, where an idle CPU halts). The wait spans the whole solve, so the poll runs at the
//! lowest `SCHED_FIFO` priority ([`SPIN_PRIORITY`]): the controller's control and solver threads
//! (`SCHED_FIFO` above it) preempt the bridge whenever they want its CPU, and the bridge takes
//! back its own priority once the plan is there.

/// The `SCHED_FIFO` priority the bridge polls at: the lowest, below any controller thread under
/// `SCHED_FIFO` (the controller's `runtime.sched_fifo_priority` must exceed it), above every
/// `SCHED_OTHER` task.
pub const SPIN_PRIORITY: i32 = 1;

/// The calling thread lowered to [`SPIN_PRIORITY`] while it polls; its `SCHED_FIFO` priority
/// is restored on drop.
pub struct LoweredPriority {
    previous: Option<i32>,
}

impl LoweredPriority {
    /// Lowers the calling thread to [`SPIN_PRIORITY`] if it runs under `SCHED_FIFO` above it;
    /// otherwise changes nothing and [`LoweredPriority::lowered`] is false (the caller must not
    /// spin: under `SCHED_OTHER` a poll would compete with the solver for the CPU).
    pub fn new() -> LoweredPriority {
        let mut policy = 0;
        let mut param = libc::sched_param { sched_priority: 0 };
        // SAFETY: valid out-pointers for the calling thread's own handle.
        let r =
            unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
        if r != 0 || policy != libc::SCHED_FIFO || param.sched_priority <= SPIN_PRIORITY {
            return LoweredPriority { previous: None };
        }
        let previous = param.sched_priority;
        if set_fifo(SPIN_PRIORITY) {
            LoweredPriority {
                previous: Some(previous),
            }
        } else {
            LoweredPriority { previous: None }
        }
    }

    /// Whether the thread was lowered (and may spin).
    pub fn lowered(&self) -> bool {
        self.previous.is_some()
    }
}

impl Drop for LoweredPriority {
    fn drop(&mut self) {
        if let Some(p) = self.previous {
            set_fifo(p);
        }
    }
}

fn set_fifo(priority: i32) -> bool {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: a valid sched_param for the calling thread's own handle.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn current() -> (i32, i32) {
        let mut policy = 0;
        let mut param = libc::sched_param { sched_priority: 0 };
        // SAFETY: valid out-pointers.
        unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
        (policy, param.sched_priority)
    }

    #[test]
    fn a_normal_thread_is_not_lowered() {
        std::thread::spawn(|| {
            let before = current();
            let g = LoweredPriority::new();
            if before.0 != libc::SCHED_FIFO {
                assert!(!g.lowered());
            }
            drop(g);
            assert_eq!(current(), before);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_fifo_thread_is_lowered_then_restored() {
        std::thread::spawn(|| {
            if !set_fifo(20) {
                // Not permitted here (no CAP_SYS_NICE): nothing to check.
                return;
            }
            let g = LoweredPriority::new();
            assert!(g.lowered());
            assert_eq!(current(), (libc::SCHED_FIFO, SPIN_PRIORITY));
            drop(g);
            assert_eq!(current(), (libc::SCHED_FIFO, 20));
        })
        .join()
        .unwrap();
    }
}
