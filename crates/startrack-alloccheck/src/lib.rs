//! # startrack-alloccheck
//!
//! Test-only crate (`publish = false`): turns the design claim "the per-frame hot paths do not allocate" into a
//! measured fact. It provides a counting global allocator, [`CountingAlloc`], and [`allocations_during`], which
//! runs a closure and returns how many heap allocations it made. The tests in `tests/per_frame.rs` install the
//! allocator (`#[global_allocator]`) and assert the counts of full-frame detection, windowed centroiding and a
//! tracking step after warm-up.
//!
//! Algorithm: every `alloc`, `alloc_zeroed` and `realloc` is delegated unchanged to [`std::alloc::System`] and
//! increments a per-thread counter (a `thread_local!` [`Cell<u64>`] with a `const` initializer, so touching it
//! never allocates and needs no lazy initialisation or destructor). `dealloc` is not counted (freeing is not the
//! cost being measured, and every free pairs with a counted allocation). [`allocations_during`] reads the counter
//! before and after the closure.
//!
//! Why `unsafe` here: the workspace forbids `unsafe_code`; a [`GlobalAlloc`] implementation cannot be written
//! without it. This crate sets `unsafe_code = "deny"` and allows it on the one `impl` below, whose methods only
//! forward their arguments to `System`. Nothing in the shipped crates depends on this one.
//!
//! Caveats / limits:
//! - Per thread: only allocations made on the calling thread are counted. Work handed to other threads (rayon,
//!   `std::thread::spawn`) is invisible, so measured code must run on the test's own thread. Conversely, other
//!   tests running in parallel on other threads do not disturb the count.
//! - It counts calls, not bytes; a `realloc` that grows in place still counts as one.
//! - A count is a property of the given inputs: a frame with more stars than ever seen before may grow a buffer
//!   once (the "warm-up" is per buffer high-water mark), which is by design.
//! - Only effective in a binary that installs it with `#[global_allocator]` (one per binary: each integration
//!   test file is its own binary).
//!
//! ```
//! use startrack_alloccheck::allocations_during;
//! // Without `#[global_allocator] static A: CountingAlloc = CountingAlloc;` in this binary nothing is counted.
//! let (v, _n) = allocations_during(|| vec![1u8; 16]);
//! assert_eq!(v.len(), 16);
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    /// Allocation calls made on this thread since it started (wrapping).
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

#[inline]
fn count_one() {
    // `try_with`: during thread teardown the slot may be gone; those allocations are not counted.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get().wrapping_add(1)));
}

/// The number of allocation calls (`alloc`, `alloc_zeroed`, `realloc`) made on the current thread so far, when
/// [`CountingAlloc`] is the global allocator (always 0 otherwise).
pub fn allocations_on_this_thread() -> u64 {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// A global allocator that forwards to [`System`] and counts allocation calls per thread.
///
/// Install it in a test binary with `#[global_allocator] static A: CountingAlloc = CountingAlloc;`.
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAlloc;

// The workspace forbids `unsafe_code`; implementing `GlobalAlloc` requires it (the trait is `unsafe` and its
// methods are `unsafe fn`). Every method forwards its arguments unchanged to `System`, which upholds the
// contract; the only extra work is incrementing a const-initialised thread-local `Cell`, which never allocates.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract (non-zero size layout); forwarded as is.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was returned by this allocator, i.e. by `System`, with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: `ptr` was returned by `System` with `layout`; the caller upholds the `new_size` contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` on the current thread and returns its result with the number of allocation calls it made on this
/// thread (0 unless [`CountingAlloc`] is the global allocator of the binary).
///
/// The result is moved out after the count is taken, so returning a value does not add to it unless `f` itself
/// allocated it.
pub fn allocations_during<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = allocations_on_this_thread();
    let r = f();
    let after = allocations_on_this_thread();
    (r, after.wrapping_sub(before))
}
