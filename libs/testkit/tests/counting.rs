//! The counter sees this thread's allocations (and reallocations), not other threads'.

use handarm_testkit::{CountingAlloc, allocations_during};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

#[test]
fn counts_this_threads_allocations_only() {
    let (v, n) = allocations_during(|| {
        let mut v: Vec<u64> = Vec::with_capacity(1);
        v.extend([1, 2, 3, 4, 5]); // grows: a realloc
        v
    });
    assert_eq!(v.len(), 5);
    assert_eq!(n, 2, "one alloc and one realloc");
    let ((), none) = allocations_during(|| {
        std::hint::black_box([0u8; 64]);
    });
    assert_eq!(none, 0);
    // 1000 boxes on another thread: spawning costs this thread a few, not a thousand
    let ((), spawn) = allocations_during(|| {
        std::thread::scope(|s| {
            s.spawn(|| {
                for i in 0..1000u64 {
                    drop(std::hint::black_box(Box::new(i)));
                }
            });
        })
    });
    assert!(spawn < 100, "{spawn} allocations counted on this thread");
}
