//! The counting global allocator and the real-time pool behind it.
//!
//! This module owns every heap request of a process that installs [`CountingAllocator`] as its
//! `#[global_allocator]` (the `controller` binary does, always): it counts them, process-wide and
//! per thread, and in the steady state serves them from a pool reserved at start-up instead of
//! the system allocator. It must not allocate, lock anything but its own spinlocks, or call into
//! anything that could (no logging, no formatting): it runs inside `malloc`.
//!
//! # Why a pool
//!
//! Our own code allocates nothing after start-up, but two dependencies do on every control tick
//! (measured, see the allocation test): clarabel's `solve()` builds a `HashMap` for its timers
//! (one allocation per QP solve) and iceoryx2's `loan_uninit()` builds one `Rc` per sample (one
//! per published plan and one per telemetry sample). Neither can be turned off. Reaching glibc's
//! `malloc` from a real-time thread is what must not happen (its slow paths take locks, `brk` or
//! `mmap` and page faults), so in the steady state these few blocks come from a pool instead:
//!
//! - [`reserve_pool`] (start-up) takes one arena from the system, aligned to
//!   [`MAX_BLOCK`], touches every page (so `mlockall` can lock it and no page fault happens
//!   later) and splits it into one equal region per size class;
//! - size classes are the powers of two from [`MIN_BLOCK`] (16 B) to [`MAX_BLOCK`] (64 KiB), a
//!   request goes to the smallest class that holds both its size and its alignment; each class
//!   has an intrusive free list and a bump pointer into its region, guarded by a spinlock that is
//!   held for a handful of instructions: allocation and free are O(1);
//! - which class a block belongs to follows from its address (region index), so `dealloc` needs
//!   no header; a block of the pool always goes back to its free list, a block of the system
//!   always back to the system;
//! - [`enter_steady_state`] switches routing on; before it (start-up) and after
//!   [`leave_steady_state`] every request goes to the system allocator;
//! - in the steady state a request that the pool cannot serve (a class exhausted, more than
//!   64 KiB, alignment above 64 KiB) still succeeds from the system allocator and is counted in
//!   [`Counts::steady_system_allocations`]: the test asserts it stays zero.
//!
//! Allocations per control tick, as the tests assert them (`controller/tests/allocations.rs` in
//! process, `controller/tests/run_ipc.rs` from `controller run`'s telemetry over iceoryx2):
//!
//! | per tick                        | ours | clarabel        | iceoryx2 | system allocator |
//! |---------------------------------|------|-----------------|----------|------------------|
//! | in process, without the pool    | 0    | 1 per QP solve  | –        | all              |
//! | in process, pool (steady state) | 0    | 1 per QP solve  | –        | 0                |
//! | `controller run`, steady state  | 0    | 1 per QP solve  | 2        | 0                |
//!
//! (the number of QP solves varies from tick to tick; iceoryx2's two are the `Rc`s of the plan
//! and telemetry loans). The first solve of a clarabel solver allocates once more (its timer map grows once),
//! which is why the first tick is not counted as steady state.
//!
//! A thread that is not real-time and allocates freely (the MCAP writer of `--mcap`) calls
//! [`use_system_allocator`] first: its requests bypass the pool in the steady state too, so it
//! can neither drain the pool nor show up in the steady-state counters.
//!
//! Counters use relaxed atomics (process-wide) and const-initialised thread-locals without
//! destructors (per thread), neither of which allocates.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

/// Smallest pool block (bytes); also the smallest alignment the pool hands out.
pub const MIN_BLOCK: usize = 16;
/// Largest pool block (bytes); larger requests go to the system allocator.
pub const MAX_BLOCK: usize = 64 * 1024;
const MIN_SHIFT: u32 = MIN_BLOCK.trailing_zeros();
const MAX_SHIFT: u32 = MAX_BLOCK.trailing_zeros();
/// Number of size classes (16 B, 32 B, …, 64 KiB).
pub const CLASSES: usize = (MAX_SHIFT - MIN_SHIFT + 1) as usize;
/// Smallest arena [`reserve_pool`] accepts: one [`MAX_BLOCK`] per class.
pub const MIN_POOL_BYTES: usize = CLASSES * MAX_BLOCK;

/// The global allocator: counts every request and, in the steady state, serves it from the pool.
///
/// Install it with `#[global_allocator] static A: CountingAllocator = CountingAllocator;`.
pub struct CountingAllocator;

/// Process-wide allocation counters (a snapshot, see [`counts`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Allocation requests (`alloc`, `alloc_zeroed`, `realloc`) since the process started.
    pub allocations: u64,
    /// Requests served by the pool.
    pub pool_allocations: u64,
    /// Requests served by the system allocator (start-up and steady-state fallbacks).
    pub system_allocations: u64,
    /// Requests that reached the system allocator while in the steady state (pool exhausted,
    /// block too large or too aligned).
    pub steady_system_allocations: u64,
    /// Frees (`dealloc`, and the old block of a moving `realloc`).
    pub frees: u64,
    /// Frees of system blocks while in the steady state (blocks allocated during start-up).
    pub steady_system_frees: u64,
    /// Pool blocks currently handed out.
    pub pool_blocks_in_use: u64,
}

/// The calling thread's allocation counters (a snapshot, see [`thread_counts`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ThreadCounts {
    /// Allocation requests made by this thread.
    pub allocations: u64,
    /// Of those, requests served by the system allocator.
    pub system_allocations: u64,
    /// Of those, requests that reached the system allocator while in the steady state.
    pub steady_system_allocations: u64,
}

/// Where the pool lives and how it is split (see [`pool_info`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PoolInfo {
    /// Arena size (bytes).
    pub bytes: usize,
    /// Bytes of each class region.
    pub region_bytes: usize,
    /// Blocks each class can hand out, smallest class first.
    pub blocks_per_class: [usize; CLASSES],
}

/// Why [`reserve_pool`] failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoolError {
    /// A pool was already reserved (there is one per process).
    AlreadyReserved,
    /// The size is below [`MIN_POOL_BYTES`].
    TooSmall {
        /// The size asked for.
        bytes: usize,
    },
    /// The system allocator could not provide the arena.
    OutOfMemory {
        /// The size asked for.
        bytes: usize,
    },
}

impl std::fmt::Display for PoolError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PoolError::AlreadyReserved => write!(f, "the allocation pool is already reserved"),
            PoolError::TooSmall { bytes } => write!(
                f,
                "an allocation pool of {bytes} bytes is too small (at least {MIN_POOL_BYTES})"
            ),
            PoolError::OutOfMemory { bytes } => {
                write!(f, "cannot reserve an allocation pool of {bytes} bytes")
            }
        }
    }
}

impl std::error::Error for PoolError {}

/// One size class: a try-lock, the head of the free list, the bump pointer of its region and a
/// lock-free list of blocks freed while the lock was held.
///
/// `free` and `bump` are only touched with `lock` held. The allocation and free paths never wait
/// for the lock: two real-time threads (control and watchdog, SCHED_FIFO, possibly pinned to one
/// CPU) would otherwise spin forever on a lock held by a preempted thread. An allocation that
/// finds the lock taken goes to the system allocator (and is counted as such); a free that finds
/// it taken pushes the block on `deferred` (push-only Treiber stack: ABA-free, since the only
/// consumer takes the whole list at once with a swap, under the lock).
struct Class {
    lock: AtomicBool,
    free: AtomicUsize,
    deferred: AtomicUsize,
    bump: AtomicUsize,
    end: AtomicUsize,
}

impl Class {
    const fn new() -> Self {
        Class {
            lock: AtomicBool::new(false),
            free: AtomicUsize::new(0),
            deferred: AtomicUsize::new(0),
            bump: AtomicUsize::new(0),
            end: AtomicUsize::new(0),
        }
    }

    #[inline]
    fn lock(&self) {
        while self
            .lock
            .compare_exchange_weak(false, true, Ordering::Acquire, Ordering::Relaxed)
            .is_err()
        {
            while self.lock.load(Ordering::Relaxed) {
                std::hint::spin_loop();
            }
        }
    }

    /// Takes the lock if it is free, without waiting.
    #[inline]
    fn try_lock(&self) -> bool {
        self.lock
            .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
            .is_ok()
    }

    #[inline]
    fn unlock(&self) {
        self.lock.store(false, Ordering::Release);
    }

    /// Pops a block of `size` bytes, or 0 when the class is exhausted or its lock is taken.
    #[inline]
    fn take(&self, size: usize) -> usize {
        if !self.try_lock() {
            return 0;
        }
        let mut head = self.free.load(Ordering::Relaxed);
        if head == 0 {
            // Blocks freed while the lock was held: the whole list at once.
            head = self.deferred.swap(0, Ordering::Acquire);
        }
        let block = if head != 0 {
            // SAFETY: a free block's first word holds the next free block (written by `give`).
            let next = unsafe { *(head as *const usize) };
            self.free.store(next, Ordering::Relaxed);
            head
        } else {
            let bump = self.bump.load(Ordering::Relaxed);
            if bump != 0 && bump + size <= self.end.load(Ordering::Relaxed) {
                self.bump.store(bump + size, Ordering::Relaxed);
                bump
            } else {
                0
            }
        };
        self.unlock();
        block
    }

    /// Pushes a block back on the free list.
    #[inline]
    fn give(&self, block: usize) {
        if self.try_lock() {
            // SAFETY: the block belongs to this class (≥ 16 bytes, aligned) and is no longer used.
            unsafe { *(block as *mut usize) = self.free.load(Ordering::Relaxed) };
            self.free.store(block, Ordering::Relaxed);
            self.unlock();
            return;
        }
        let mut head = self.deferred.load(Ordering::Relaxed);
        loop {
            // SAFETY: as above; the block is ours until the exchange publishes it.
            unsafe { *(block as *mut usize) = head };
            match self.deferred.compare_exchange_weak(
                head,
                block,
                Ordering::Release,
                Ordering::Relaxed,
            ) {
                Ok(_) => return,
                Err(h) => head = h,
            }
        }
    }
}

/// The pool: the arena bounds and the classes. `base == 0` until [`reserve_pool`].
struct Pool {
    base: AtomicUsize,
    end: AtomicUsize,
    region: AtomicUsize,
    classes: [Class; CLASSES],
}

static POOL: Pool = Pool {
    base: AtomicUsize::new(0),
    end: AtomicUsize::new(0),
    region: AtomicUsize::new(0),
    classes: [const { Class::new() }; CLASSES],
};

static STEADY: AtomicBool = AtomicBool::new(false);
static RESERVING: AtomicBool = AtomicBool::new(false);

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static POOL_ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static SYSTEM_ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static STEADY_SYSTEM_ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static FREES: AtomicU64 = AtomicU64::new(0);
static STEADY_SYSTEM_FREES: AtomicU64 = AtomicU64::new(0);
static POOL_IN_USE: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static THREAD_ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static THREAD_SYSTEM: Cell<u64> = const { Cell::new(0) };
    static THREAD_STEADY_SYSTEM: Cell<u64> = const { Cell::new(0) };
    /// The thread called [`use_system_allocator`]: its requests bypass the pool.
    static THREAD_SYSTEM_ONLY: Cell<bool> = const { Cell::new(false) };
}

/// True when the calling thread opted out of the pool.
#[inline]
fn system_only() -> bool {
    THREAD_SYSTEM_ONLY.try_with(Cell::get).unwrap_or(false)
}

#[inline]
fn bump_thread(cell: &'static std::thread::LocalKey<Cell<u64>>) {
    let _ = cell.try_with(|c| c.set(c.get() + 1));
}

/// The class index for a layout, or `None` when the pool cannot serve it.
#[inline]
fn class_of(layout: Layout) -> Option<usize> {
    let need = layout.size().max(layout.align()).max(MIN_BLOCK);
    if need > MAX_BLOCK {
        return None;
    }
    let shift = usize::BITS - (need - 1).leading_zeros();
    Some((shift - MIN_SHIFT) as usize)
}

/// The class of a pool block, or `None` for a block of the system.
#[inline]
fn class_of_block(ptr: *mut u8) -> Option<usize> {
    let p = ptr as usize;
    let base = POOL.base.load(Ordering::Acquire);
    if base == 0 || p < base || p >= POOL.end.load(Ordering::Relaxed) {
        return None;
    }
    Some((p - base) / POOL.region.load(Ordering::Relaxed))
}

#[inline]
fn block_size(class: usize) -> usize {
    MIN_BLOCK << class
}

impl CountingAllocator {
    /// Serves one request (already counted) from the pool or the system.
    #[inline]
    unsafe fn route(&self, layout: Layout, zeroed: bool) -> *mut u8 {
        if STEADY.load(Ordering::Relaxed) && !system_only() {
            if let Some(c) = class_of(layout) {
                let block = POOL.classes[c].take(block_size(c));
                if block != 0 {
                    POOL_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
                    POOL_IN_USE.fetch_add(1, Ordering::Relaxed);
                    let p = block as *mut u8;
                    if zeroed {
                        // SAFETY: the block holds at least `layout.size()` bytes.
                        unsafe { p.write_bytes(0, layout.size()) };
                    }
                    return p;
                }
            }
            STEADY_SYSTEM_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
            bump_thread(&THREAD_STEADY_SYSTEM);
        }
        SYSTEM_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        bump_thread(&THREAD_SYSTEM);
        // SAFETY: forwarded with the caller's (valid, non-zero-size) layout.
        unsafe {
            if zeroed {
                System.alloc_zeroed(layout)
            } else {
                System.alloc(layout)
            }
        }
    }

    /// Frees one block (already counted) to where it came from.
    #[inline]
    unsafe fn release(&self, ptr: *mut u8, layout: Layout) {
        match class_of_block(ptr) {
            Some(c) => {
                POOL_IN_USE.fetch_sub(1, Ordering::Relaxed);
                POOL.classes[c].give(ptr as usize);
            }
            None => {
                if STEADY.load(Ordering::Relaxed) && !system_only() {
                    STEADY_SYSTEM_FREES.fetch_add(1, Ordering::Relaxed);
                }
                // SAFETY: the block came from `System` with this layout.
                unsafe { System.dealloc(ptr, layout) }
            }
        }
    }

    #[inline]
    fn count_allocation() {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        bump_thread(&THREAD_ALLOCATIONS);
    }
}

// SAFETY: every block handed out is either a fresh system block for the same layout or a pool
// block of at least `layout.size()` bytes aligned to its own size (≥ `layout.align()`), owned by
// exactly one caller until it is freed.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        Self::count_allocation();
        // SAFETY: the caller's layout is valid.
        unsafe { self.route(layout, false) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        Self::count_allocation();
        // SAFETY: the caller's layout is valid.
        unsafe { self.route(layout, true) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        FREES.fetch_add(1, Ordering::Relaxed);
        // SAFETY: `ptr` was handed out by this allocator with `layout`.
        unsafe { self.release(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        Self::count_allocation();
        // SAFETY: `new_size` is non-zero and does not overflow when rounded to the alignment
        // (the caller's contract).
        let new_layout = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
        let steady = STEADY.load(Ordering::Relaxed) && !system_only();
        match class_of_block(ptr) {
            Some(c) => {
                if class_of(new_layout).is_some_and(|n| n <= c) {
                    // The block is big enough already.
                    return ptr;
                }
            }
            None => {
                if !steady {
                    SYSTEM_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
                    bump_thread(&THREAD_SYSTEM);
                    // SAFETY: a system block with its layout, forwarded unchanged.
                    return unsafe { System.realloc(ptr, layout, new_size) };
                }
            }
        }
        // Move: a new block from the pool (steady) or the system, copy, free the old one.
        // SAFETY: `new_layout` is valid (see above).
        let new = unsafe { self.route(new_layout, false) };
        if !new.is_null() {
            // SAFETY: both blocks hold at least the copied length and do not overlap.
            unsafe {
                std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
            }
            FREES.fetch_add(1, Ordering::Relaxed);
            // SAFETY: the old block is no longer used.
            unsafe { self.release(ptr, layout) };
        }
        new
    }
}

/// Reserves the pool: one arena of `bytes` (rounded down to whole [`MAX_BLOCK`]s per class) from
/// the system allocator, every page touched. Call once, at start-up, before
/// [`enter_steady_state`]. The arena is never returned.
pub fn reserve_pool(bytes: usize) -> Result<PoolInfo, PoolError> {
    if bytes < MIN_POOL_BYTES {
        return Err(PoolError::TooSmall { bytes });
    }
    if RESERVING.swap(true, Ordering::AcqRel) {
        return Err(PoolError::AlreadyReserved);
    }
    let region = bytes / CLASSES / MAX_BLOCK * MAX_BLOCK;
    let total = region * CLASSES;
    let Ok(layout) = Layout::from_size_align(total, MAX_BLOCK) else {
        RESERVING.store(false, Ordering::Release);
        return Err(PoolError::OutOfMemory { bytes });
    };
    // SAFETY: a valid, non-zero layout.
    let base = unsafe { System.alloc_zeroed(layout) };
    if base.is_null() {
        RESERVING.store(false, Ordering::Release);
        return Err(PoolError::OutOfMemory { bytes });
    }
    // Touch every page so that it is resident (and lockable) before the steady state.
    let page = 4096;
    let mut off = 0;
    while off < total {
        // SAFETY: inside the arena just allocated.
        unsafe { base.add(off).write_volatile(0) };
        off += page;
    }
    let base = base as usize;
    let mut blocks = [0usize; CLASSES];
    for (c, class) in POOL.classes.iter().enumerate() {
        let start = base + c * region;
        class.lock();
        class.free.store(0, Ordering::Relaxed);
        class.deferred.store(0, Ordering::Relaxed);
        class.bump.store(start, Ordering::Relaxed);
        class.end.store(start + region, Ordering::Relaxed);
        class.unlock();
        blocks[c] = region / block_size(c);
    }
    POOL.region.store(region, Ordering::Relaxed);
    POOL.end.store(base + total, Ordering::Relaxed);
    POOL.base.store(base, Ordering::Release);
    Ok(PoolInfo {
        bytes: total,
        region_bytes: region,
        blocks_per_class: blocks,
    })
}

/// The pool's layout, once reserved.
pub fn pool_info() -> Option<PoolInfo> {
    let base = POOL.base.load(Ordering::Acquire);
    if base == 0 {
        return None;
    }
    let region = POOL.region.load(Ordering::Relaxed);
    let mut blocks = [0usize; CLASSES];
    for (c, b) in blocks.iter_mut().enumerate() {
        *b = region / block_size(c);
    }
    Some(PoolInfo {
        bytes: POOL.end.load(Ordering::Relaxed) - base,
        region_bytes: region,
        blocks_per_class: blocks,
    })
}

/// Routes every later request to the pool (the end of start-up). Without a reserved pool (or a
/// process whose global allocator is not [`CountingAllocator`]) requests keep going to the
/// system and are counted in [`Counts::steady_system_allocations`].
pub fn enter_steady_state() {
    STEADY.store(true, Ordering::Release);
}

/// Routes requests to the system allocator again (shutdown, tests). Pool blocks still in use are
/// freed to the pool as usual.
pub fn leave_steady_state() {
    STEADY.store(false, Ordering::Release);
}

/// True between [`enter_steady_state`] and [`leave_steady_state`].
pub fn in_steady_state() -> bool {
    STEADY.load(Ordering::Relaxed)
}

/// Makes every later request of the calling thread go to the system allocator, in the steady
/// state too, without counting it in [`Counts::steady_system_allocations`] (nor its frees in
/// [`Counts::steady_system_frees`]): for threads that are not real-time and allocate freely
/// (the MCAP writer, [`crate::mcap_log`]), so that they neither drain the pool the real-time
/// threads need nor show up in the counters the allocation tests check. Their requests still
/// count in [`Counts::allocations`], [`Counts::system_allocations`] and their own
/// [`thread_counts`]. There is no way back: call it first thing in the thread.
pub fn use_system_allocator() {
    let _ = THREAD_SYSTEM_ONLY.try_with(|c| c.set(true));
}

/// Snapshot of the process-wide counters (all zero when [`CountingAllocator`] is not the global
/// allocator).
pub fn counts() -> Counts {
    Counts {
        allocations: ALLOCATIONS.load(Ordering::Relaxed),
        pool_allocations: POOL_ALLOCATIONS.load(Ordering::Relaxed),
        system_allocations: SYSTEM_ALLOCATIONS.load(Ordering::Relaxed),
        steady_system_allocations: STEADY_SYSTEM_ALLOCATIONS.load(Ordering::Relaxed),
        frees: FREES.load(Ordering::Relaxed),
        steady_system_frees: STEADY_SYSTEM_FREES.load(Ordering::Relaxed),
        pool_blocks_in_use: POOL_IN_USE.load(Ordering::Relaxed),
    }
}

/// Snapshot of the calling thread's counters.
pub fn thread_counts() -> ThreadCounts {
    ThreadCounts {
        allocations: THREAD_ALLOCATIONS.try_with(Cell::get).unwrap_or(0),
        system_allocations: THREAD_SYSTEM.try_with(Cell::get).unwrap_or(0),
        steady_system_allocations: THREAD_STEADY_SYSTEM.try_with(Cell::get).unwrap_or(0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_cover_size_and_alignment() {
        let l = |s, a| Layout::from_size_align(s, a).unwrap();
        assert_eq!(class_of(l(1, 1)), Some(0));
        assert_eq!(class_of(l(16, 8)), Some(0));
        assert_eq!(class_of(l(17, 8)), Some(1));
        assert_eq!(class_of(l(8, 64)), Some(2));
        assert_eq!(class_of(l(MAX_BLOCK, 8)), Some(CLASSES - 1));
        assert_eq!(class_of(l(MAX_BLOCK + 1, 8)), None);
        for c in 0..CLASSES {
            assert_eq!(class_of(l(block_size(c), 1)), Some(c));
        }
    }
}
