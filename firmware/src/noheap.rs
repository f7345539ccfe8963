//! A global allocator that refuses every request.
//!
//! Nothing in the firmware may allocate. Should anything ever try, it gets a null pointer (and
//! `alloc`'s error handler panics with a report) instead of a heap nobody sized. The size
//! test (`tests/firmware_apollo3.rs`) checks that no code path calls it at all: with LTO, the
//! allocator's symbol survives in the ELF only if something references it.

use core::alloc::{GlobalAlloc, Layout};

/// Refuses every allocation.
pub struct NoHeap;

// SAFETY: returning null is always a valid refusal; `dealloc` can never be handed a pointer
// this allocator produced, because it never produced one.
unsafe impl GlobalAlloc for NoHeap {
    #[inline(never)]
    unsafe fn alloc(&self, _layout: Layout) -> *mut u8 {
        core::ptr::null_mut()
    }

    unsafe fn dealloc(&self, _ptr: *mut u8, _layout: Layout) {}
}

#[global_allocator]
static ALLOCATOR: NoHeap = NoHeap;
