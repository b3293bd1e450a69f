//! Logging for `controller run`: `tracing` with an `RUST_LOG` filter, written by a dedicated
//! thread so that no thread that logs ever waits for the terminal or a pipe.
//!
//! This module owns the subscriber set-up ([`init`]) and the non-blocking writer: a fixed-size
//! byte ring (allocated once) behind a mutex held only for a `memcpy`; a formatted event is
//! copied in whole or, if the ring is full, dropped and counted ([`LogGuard::dropped`]); the
//! writer thread empties the ring to stderr. The formatting itself reuses tracing-subscriber's
//! per-thread buffer. The control tick never logs (it only bumps counters); the loop logs a
//! summary at debug level between ticks.

use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use tracing_subscriber::fmt::MakeWriter;
use tracing_subscriber::EnvFilter;

/// Size of the log ring (bytes).
pub const RING_BYTES: usize = 64 * 1024;

struct Ring {
    buf: Box<[u8]>,
    /// Start of the unread bytes.
    head: usize,
    /// Unread bytes.
    len: usize,
}

impl Ring {
    fn push(&mut self, bytes: &[u8]) -> bool {
        let cap = self.buf.len();
        if bytes.len() > cap - self.len {
            return false;
        }
        let tail = (self.head + self.len) % cap;
        let first = bytes.len().min(cap - tail);
        self.buf[tail..tail + first].copy_from_slice(&bytes[..first]);
        self.buf[..bytes.len() - first].copy_from_slice(&bytes[first..]);
        self.len += bytes.len();
        true
    }

    /// Moves all unread bytes into `out` (cleared first, capacity ≥ the ring's).
    fn drain_into(&mut self, out: &mut Vec<u8>) {
        out.clear();
        let cap = self.buf.len();
        let first = self.len.min(cap - self.head);
        out.extend_from_slice(&self.buf[self.head..self.head + first]);
        out.extend_from_slice(&self.buf[..self.len - first]);
        self.head = (self.head + self.len) % cap;
        self.len = 0;
    }
}

struct Shared {
    ring: Mutex<Ring>,
    wake: Condvar,
    closed: AtomicBool,
    dropped: AtomicU64,
}

/// The `MakeWriter` handed to tracing-subscriber: each event goes into the ring.
#[derive(Clone)]
pub struct RingWriter {
    shared: Arc<Shared>,
}

impl Write for RingWriter {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        let pushed = self
            .shared
            .ring
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(bytes);
        if pushed {
            self.shared.wake.notify_one();
        } else {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl<'a> MakeWriter<'a> for RingWriter {
    type Writer = RingWriter;
    fn make_writer(&'a self) -> RingWriter {
        self.clone()
    }
}

/// Keeps the writer thread alive; dropping it flushes what is left and joins the thread.
pub struct LogGuard {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl LogGuard {
    /// Events dropped because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for LogGuard {
    fn drop(&mut self) {
        self.shared.closed.store(true, Ordering::Release);
        self.shared.wake.notify_one();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn writer_thread(shared: &Shared) {
    let mut out = Vec::with_capacity(RING_BYTES);
    let mut stderr = std::io::stderr();
    loop {
        let closed = {
            let mut ring = shared.ring.lock().unwrap_or_else(PoisonError::into_inner);
            if ring.len == 0 && !shared.closed.load(Ordering::Acquire) {
                ring = shared
                    .wake
                    .wait_timeout(ring, Duration::from_millis(100))
                    .unwrap_or_else(PoisonError::into_inner)
                    .0;
            }
            ring.drain_into(&mut out);
            shared.closed.load(Ordering::Acquire)
        };
        if !out.is_empty() {
            let _ = stderr.write_all(&out);
        }
        if closed {
            // One more pass picks up anything written between the drain and the flag.
            let mut ring = shared.ring.lock().unwrap_or_else(PoisonError::into_inner);
            ring.drain_into(&mut out);
            drop(ring);
            let _ = stderr.write_all(&out);
            return;
        }
    }
}

/// Installs the global subscriber: `RUST_LOG` filter (default `info`), plain text to stderr via
/// the writer thread. Returns `None` if a global subscriber was already set.
pub fn init() -> Option<LogGuard> {
    let shared = Arc::new(Shared {
        ring: Mutex::new(Ring {
            buf: vec![0u8; RING_BYTES].into_boxed_slice(),
            head: 0,
            len: 0,
        }),
        wake: Condvar::new(),
        closed: AtomicBool::new(false),
        dropped: AtomicU64::new(0),
    });
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let writer = RingWriter {
        shared: Arc::clone(&shared),
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer)
        .with_ansi(false)
        .try_init()
        .ok()?;
    let thread_shared = Arc::clone(&shared);
    let thread = std::thread::Builder::new()
        .name("log-writer".to_string())
        // It only copies the ring to stderr; with `mlockall` a default 2 MiB stack would be
        // resident as a whole.
        .stack_size(256 * 1024)
        .spawn(move || writer_thread(&thread_shared))
        .ok()?;
    Some(LogGuard {
        shared,
        thread: Some(thread),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_wraps_and_refuses_overflow() {
        let mut r = Ring {
            buf: vec![0u8; 8].into_boxed_slice(),
            head: 0,
            len: 0,
        };
        let mut out = Vec::new();
        assert!(r.push(b"abcde"));
        r.drain_into(&mut out);
        assert_eq!(out, b"abcde");
        assert!(r.push(b"fghij"));
        assert!(!r.push(b"klmn"));
        r.drain_into(&mut out);
        assert_eq!(out, b"fghij");
        assert_eq!(r.len, 0);
    }
}
