//! The record ring between the control thread and the MCAP writer: a fixed number of
//! fixed-size slots, one producer, one consumer, no lock and no allocation after
//! [`channel`].
//!
//! The producer reserves the slot after the last committed one ([`Producer::slot`]), fills it in
//! place and commits it ([`Producer::commit`]); when every slot is taken it gets none and the
//! caller counts a drop ([`Producer::drop_record`]): the producer never waits. The consumer
//! copies the oldest committed slot out ([`Consumer::pop`]). `head` (slots committed) is written
//! by the producer only, `tail` (slots consumed) by the consumer only; a slot between them
//! belongs to the consumer, every other slot to the producer.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

struct Ring<T> {
    slots: Box<[UnsafeCell<T>]>,
    head: AtomicU64,
    tail: AtomicU64,
    dropped: AtomicU64,
    closed: AtomicBool,
}

// SAFETY: a slot is accessed by one side at a time (see the module docs): the producer writes
// slots outside [tail, head) and publishes them with a release store of `head`; the consumer
// reads slots inside it after an acquire load of `head` and hands them back with a release store
// of `tail`, which the producer loads with acquire before reusing a slot.
unsafe impl<T: Send> Sync for Ring<T> {}

/// The control thread's end of the ring.
pub struct Producer<T> {
    ring: Arc<Ring<T>>,
    /// `head` as last stored (only this side writes it).
    head: u64,
}

/// The writer thread's end of the ring.
pub struct Consumer<T> {
    ring: Arc<Ring<T>>,
    tail: u64,
}

/// A ring of `capacity` (≥ 1) slots, each initialised with `init`. Allocates the slots; nothing
/// later does.
pub fn channel<T: Copy + Send>(capacity: usize, init: T) -> (Producer<T>, Consumer<T>) {
    let capacity = capacity.max(1);
    let ring = Arc::new(Ring {
        slots: (0..capacity).map(|_| UnsafeCell::new(init)).collect(),
        head: AtomicU64::new(0),
        tail: AtomicU64::new(0),
        dropped: AtomicU64::new(0),
        closed: AtomicBool::new(false),
    });
    (
        Producer {
            ring: Arc::clone(&ring),
            head: 0,
        },
        Consumer { ring, tail: 0 },
    )
}

impl<T: Copy> Producer<T> {
    /// The slot the next commit publishes, or `None` while the ring is full. It keeps whatever
    /// it held (an old record): fill every field.
    pub fn slot(&mut self) -> Option<&mut T> {
        let tail = self.ring.tail.load(Ordering::Acquire);
        if self.head - tail >= self.ring.slots.len() as u64 {
            return None;
        }
        let i = (self.head % self.ring.slots.len() as u64) as usize;
        // SAFETY: slot `head` lies outside [tail, head): the consumer does not touch it until
        // `head` moves past it (module docs), and `&mut self` makes this the only reference.
        Some(unsafe { &mut *self.ring.slots[i].get() })
    }

    /// Publishes the slot last returned by [`Producer::slot`]. Call it only after `slot` gave
    /// `Some`.
    pub fn commit(&mut self) {
        self.head += 1;
        self.ring.head.store(self.head, Ordering::Release);
    }

    /// Counts a record that did not fit.
    pub fn drop_record(&self) {
        self.ring.dropped.fetch_add(1, Ordering::Relaxed);
    }

    /// Records committed so far.
    pub fn committed(&self) -> u64 {
        self.head
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.ring.dropped.load(Ordering::Relaxed)
    }

    /// Tells the consumer that nothing more comes (also done on drop).
    pub fn close(&self) {
        self.ring.closed.store(true, Ordering::Release);
    }
}

impl<T> Drop for Producer<T> {
    fn drop(&mut self) {
        self.ring.closed.store(true, Ordering::Release);
    }
}

impl<T: Copy> Consumer<T> {
    /// Copies the oldest committed record into `out`; `false` when there is none.
    pub fn pop(&mut self, out: &mut T) -> bool {
        let head = self.ring.head.load(Ordering::Acquire);
        if self.tail == head {
            return false;
        }
        let i = (self.tail % self.ring.slots.len() as u64) as usize;
        // SAFETY: slot `tail` lies inside [tail, head): the producer does not write it until
        // `tail` moves past it (module docs).
        *out = unsafe { *self.ring.slots[i].get() };
        self.tail += 1;
        self.ring.tail.store(self.tail, Ordering::Release);
        true
    }

    /// The producer closed the ring (or is gone); records committed before may still be
    /// waiting.
    pub fn closed(&self) -> bool {
        self.ring.closed.load(Ordering::Acquire)
    }

    /// Records the producer dropped so far.
    pub fn dropped(&self) -> u64 {
        self.ring.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_ring_gives_no_slot_and_records_come_out_in_order() {
        let (mut p, mut c) = channel(3, 0u64);
        for v in 1..=3 {
            *p.slot().unwrap() = v;
            p.commit();
        }
        assert!(p.slot().is_none(), "three slots, three records");
        p.drop_record();
        let mut out = 0;
        assert!(c.pop(&mut out) && out == 1);
        *p.slot().unwrap() = 4;
        p.commit();
        let mut seen = vec![];
        while c.pop(&mut out) {
            seen.push(out);
        }
        assert_eq!(seen, [2, 3, 4]);
        assert_eq!((p.committed(), c.dropped()), (4, 1));
        assert!(!c.closed());
        drop(p);
        assert!(c.closed());
    }

    #[test]
    fn records_cross_threads_intact() {
        let (mut p, mut c) = channel(8, [0u64; 4]);
        let n = 20_000u64;
        let consumer = std::thread::spawn(move || {
            let mut out = [0u64; 4];
            let mut next = 0u64;
            loop {
                // Closed before the pop that finds nothing: nothing more comes.
                let closed = c.closed();
                if c.pop(&mut out) {
                    assert_eq!(out, [next, next * 2, next * 3, next * 4]);
                    next += 1;
                } else if closed {
                    break;
                } else {
                    std::thread::yield_now();
                }
            }
            next
        });
        let mut v = 0u64;
        while v < n {
            if let Some(s) = p.slot() {
                *s = [v, v * 2, v * 3, v * 4];
                p.commit();
                v += 1;
            } else {
                std::thread::yield_now();
            }
        }
        drop(p);
        assert_eq!(consumer.join().unwrap(), n);
    }
}
