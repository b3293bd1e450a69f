//! The real-time pool behind the counting allocator: size classes, alignment, reuse, zeroing,
//! exhaustion falling back to the system, and concurrent use.
//!
//! One test function: the steady-state switch and the pool are process-wide.

use std::alloc::{GlobalAlloc, Layout};

use controller::alloc::{self, CountingAllocator, MAX_BLOCK, MIN_POOL_BYTES};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn layout(size: usize, align: usize) -> Layout {
    Layout::from_size_align(size, align).unwrap()
}

#[test]
fn pool_serves_reuses_and_falls_back() {
    assert!(alloc::reserve_pool(MIN_POOL_BYTES - 1).is_err());
    let info = alloc::reserve_pool(MIN_POOL_BYTES).unwrap();
    assert_eq!(info.region_bytes, MAX_BLOCK);
    assert_eq!(*info.blocks_per_class.last().unwrap(), 1);
    assert_eq!(
        alloc::reserve_pool(MIN_POOL_BYTES),
        Err(alloc::PoolError::AlreadyReserved)
    );
    let a = &ALLOCATOR;
    alloc::enter_steady_state();
    let c0 = alloc::counts();
    let t0 = alloc::thread_counts();
    // SAFETY: every layout has a non-zero size; each pointer is written and read only within the
    // size it was allocated with, and freed once, with the layout it was allocated (or resized) with.
    unsafe {
        // A block is reused after it is freed, and zeroed when asked for.
        let p = a.alloc(layout(100, 8));
        p.write_bytes(0xab, 100);
        a.dealloc(p, layout(100, 8));
        let q = a.alloc_zeroed(layout(100, 8));
        assert_eq!(p, q, "the freed block comes back first");
        assert!((0..100).all(|i| *q.add(i) == 0));
        a.dealloc(q, layout(100, 8));

        // Alignment up to the block size is honoured.
        for align in [16, 64, 512, 4096, MAX_BLOCK] {
            let p = a.alloc(layout(8, align));
            assert_eq!(p as usize % align, 0, "align {align}");
            a.dealloc(p, layout(8, align));
        }

        // Growing in place within a class, then moving to a larger one.
        let l = layout(20, 8);
        let p = a.alloc(l);
        for i in 0..20 {
            *p.add(i) = i as u8;
        }
        let p2 = a.realloc(p, l, 30);
        assert_eq!(p, p2, "20 -> 30 bytes stays in the 32-byte class");
        let p3 = a.realloc(p2, layout(30, 8), 3000);
        assert!((0..20).all(|i| *p3.add(i) == i as u8));
        a.dealloc(p3, layout(3000, 8));
    }
    let c1 = alloc::counts();
    assert_eq!(c1.steady_system_allocations, c0.steady_system_allocations);
    assert_eq!(c1.pool_blocks_in_use, c0.pool_blocks_in_use);

    // SAFETY: non-zero layouts; each block is freed once, with the layout it was allocated with,
    // and never accessed.
    unsafe {
        // The 64 KiB class holds one block: the second request falls back to the system.
        let l = layout(40_000, 8);
        let p = a.alloc(l);
        let q = a.alloc(l);
        assert!(!p.is_null() && !q.is_null());
        let c2 = alloc::counts();
        assert_eq!(
            c2.steady_system_allocations,
            c1.steady_system_allocations + 1
        );
        a.dealloc(q, l);
        a.dealloc(p, l);
        // Larger than the largest class: the system.
        let big = layout(MAX_BLOCK + 1, 8);
        let b = a.alloc(big);
        a.dealloc(b, big);
        let c3 = alloc::counts();
        assert_eq!(
            c3.steady_system_allocations,
            c2.steady_system_allocations + 1
        );
        assert_eq!(c3.steady_system_frees, c2.steady_system_frees + 2);
    }
    assert_eq!(
        alloc::thread_counts().steady_system_allocations,
        t0.steady_system_allocations + 2
    );

    // Threads allocating and freeing concurrently keep their data intact.
    let threads: Vec<_> = (0..4u8)
        .map(|t| {
            std::thread::spawn(move || {
                for round in 0..2000usize {
                    let n = 1 + (round * 37 + t as usize * 11) % 700;
                    let v: Vec<u8> = (0..n).map(|i| (i as u8) ^ t).collect();
                    let w = v.clone();
                    assert!(w.iter().enumerate().all(|(i, &b)| b == (i as u8) ^ t));
                }
            })
        })
        .collect();
    for th in threads {
        th.join().unwrap();
    }
    alloc::leave_steady_state();
    let end = alloc::counts();
    assert!(end.pool_allocations > c0.pool_allocations + 8000);
}
