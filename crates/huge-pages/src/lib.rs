//! The `tps-devs` binary's global allocator: the system allocator, which on Linux also
//! asks for transparent huge pages on every block of [`THRESHOLD`] bytes or more.
//!
//! Why: an event-driven gas touches its particle arrays at random places, one event after
//! another anywhere in the box. At 10^6 particles those arrays span a few hundred MiB, far
//! past what the TLB maps with 4 KiB pages, so nearly every neighbour read walks the page
//! tables as well as missing the caches. With 2 MiB pages the same arrays take a few hundred
//! TLB entries. Machines set to `madvise` (the common default) give huge pages only where a
//! program asks with `madvise(MADV_HUGEPAGE)`; this allocator asks for blocks of 1 MiB and
//! more, on the 2 MiB pages that hold them (the heap's neighbouring small blocks share those
//! pages), so small scenes keep their small resident size.
//!
//! Measured (`bench gas --eta 0.4 --lattice fcc --events 1000000`, two cores, pairs
//! alternated with the plain system allocator): N = 1 000 188 1.01e5 / 1.04e5 → 1.10e5 /
//! 1.11e5 events/s, resident bytes per particle unchanged (243–248); N = 97 556 and 10 976
//! unchanged in speed and within their run-to-run scatter in bytes. Advising only each
//! block's whole 2 MiB pages gained half as much; glibc's `glibc.malloc.hugetlb=1`, which
//! advises the whole heap, gained 10–19% at 10^6 but grew a 10^4-particle scene's resident
//! size from 293 to 410 bytes per particle.
//!
//! The advice is a hint: where the kernel has no huge page to give, or on other systems,
//! the blocks are ordinary memory. This is the one place of the project that lifts
//! `unsafe_code`, as `GlobalAlloc` requires: every call forwards to [`System`] unchanged.

#![deny(unsafe_op_in_unsafe_fn)]

use std::alloc::{GlobalAlloc, Layout, System};

/// Blocks at least this large are advised: the particle arrays of large scenes, not the
/// many small buffers of every scene.
pub const THRESHOLD: usize = 1 << 20;

/// The system allocator with huge pages advised for large blocks.
#[derive(Clone, Copy, Debug, Default)]
pub struct HugePageAlloc;

// SAFETY: every method forwards to `System` with the caller's own arguments, so the
// contract `System` meets is the one this meets; `advise` changes no byte of memory and
// neither frees nor moves it.
unsafe impl GlobalAlloc for HugePageAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded as given (the caller's layout has a non-zero size).
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as in `alloc`.
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, i.e. from `System`, with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as in `dealloc`; the caller's `new_size` meets `realloc`'s contract.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        advise(p, new_size);
        p
    }
}

/// Asks for huge pages on the 2 MiB pages that hold `[p, p + len)`, if it is large.
#[inline]
fn advise(p: *mut u8, len: usize) {
    if len < THRESHOLD || p.is_null() {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let start = (p as usize) / HUGE * HUGE;
        let end = (p as usize + len).div_ceil(HUGE) * HUGE;
        if end > start {
            // SAFETY: MADV_HUGEPAGE only sets a flag on the mappings in the range (the
            // block's, and whatever shares its first and last 2 MiB) and never changes,
            // frees or moves their contents; where part of the range is unmapped or THP is
            // off, the call fails for that part and pages stay ordinary, so its result is
            // ignored. `__errno_location` is the calling thread's errno, always valid.
            // A failed call sets errno after an allocation that succeeded; put it back.
            unsafe {
                let errno = libc::__errno_location();
                let saved = *errno;
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
                *errno = saved;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_blocks_keep_their_contents_through_realloc() {
        let a = HugePageAlloc;
        let layout = Layout::from_size_align(THRESHOLD + 12345, 64).unwrap();
        // SAFETY: a non-zero layout; the block is written within bounds and freed with the
        // layout and size it has at that point.
        unsafe {
            let p = a.alloc_zeroed(layout);
            assert!(!p.is_null());
            let s = std::slice::from_raw_parts_mut(p, layout.size());
            assert!(
                s.iter().all(|&b| b == 0),
                "alloc_zeroed gave non-zero bytes"
            );
            for (i, b) in s.iter_mut().enumerate() {
                *b = (i % 251) as u8;
            }
            let q = a.realloc(p, layout, 2 * THRESHOLD);
            assert!(!q.is_null());
            let s = std::slice::from_raw_parts(q, layout.size());
            assert!(
                s.iter().enumerate().all(|(i, &b)| b == (i % 251) as u8),
                "realloc lost the block's contents"
            );
            a.dealloc(q, Layout::from_size_align(2 * THRESHOLD, 64).unwrap());
        }
    }
}
