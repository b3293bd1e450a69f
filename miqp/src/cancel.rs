//! The cancel token: how another thread (a signal handler, a supervisor) stops a solve.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A flag shared by a [`BranchAndBound`](crate::BranchAndBound) and whoever may want to stop it.
///
/// Cheap to clone (one `Arc`); every clone sees the same flag. Once [`CancelToken::cancel`] has
/// been called, every solve of the solvers holding the token stops at its next check (a node, an
/// interior-point iteration of clarabel, every 32 active-set changes of the dense solver) as if
/// its deadline had passed, now and in every later solve: there is no way back. Safe to call
/// from any thread, including a signal-handler thread; checking it allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct CancelToken(Arc<AtomicBool>);

impl CancelToken {
    /// A token not cancelled yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stops the solves of every solver holding this token (or a clone of it).
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether [`CancelToken::cancel`] was called on this token or a clone.
    #[inline]
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
