//! Large arrays backed by transparent huge pages where the OS offers them, and the
//! prefetch hint the engine gives for lines it will read soon.
//!
//! The engine's per-disk and per-cell arrays are read at random, one cache line per
//! access. With 4 KiB pages every such access beyond a few megabytes also misses the
//! TLB (N = 3·10⁶ disks is some 300 MB); with 2 MiB pages the translations fit. On Linux
//! the arrays are allocated first and marked `MADV_HUGEPAGE` before they are written, so
//! that the kernel backs them with huge pages when it can (it works with
//! `transparent_hugepage` set to `madvise` or `always`). Only whole 2 MiB pages inside an
//! allocation can be huge, so the `granlog` binary also installs [`HugePageAlloc`], which
//! starts every large block on a 2 MiB boundary. Elsewhere, or when the kernel declines,
//! they are ordinary vectors: only speed depends on it, never a result.

/// Asks the CPU to bring `x`'s cache line in (a hint; no effect on results).
#[inline(always)]
pub fn prefetch<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is only a hint to the cache; it reads nothing and cannot fault.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>(x as *const T as *const i8);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}

/// Smallest array worth marking (one huge page).
const HUGE_PAGE: usize = 2 << 20;

/// A vector of `n` copies of `value`, asked to be backed by huge pages if it is large.
pub fn filled<T: Clone>(n: usize, value: T) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_huge(&v);
    v.resize(n, value);
    v
}

/// A vector collected from `items` (of known length `n`), asked to be backed by huge
/// pages if it is large.
pub fn collected<T>(n: usize, items: impl IntoIterator<Item = T>) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_huge(&v);
    v.extend(items);
    v
}

/// Marks the allocation behind `v`'s capacity for huge pages (before it is touched).
fn advise_huge<T>(v: &Vec<T>) {
    let bytes = v.capacity() * std::mem::size_of::<T>();
    if bytes >= HUGE_PAGE {
        advise_range(v.as_ptr() as usize, bytes);
    }
}

/// Marks the whole 2 MiB pages inside `bytes` bytes from `start` for huge pages.
fn advise_range(start: usize, bytes: usize) {
    #[cfg(target_os = "linux")]
    {
        let first = start.next_multiple_of(HUGE_PAGE);
        let end = (start + bytes) / HUGE_PAGE * HUGE_PAGE;
        if end > first {
            // SAFETY: the range lies inside an allocation the caller owns; MADV_HUGEPAGE
            // only changes how the kernel backs it, never its contents or validity.
            // Failure (an old kernel, THP disabled) leaves ordinary pages: ignored.
            unsafe {
                libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (start, bytes);
}

/// The global allocator the `granlog` binary uses: the system's, except that blocks of
/// 2 MiB or more start on a 2 MiB boundary and are marked `MADV_HUGEPAGE`
/// (Linux), so that every byte of the engine's big arrays can be backed by huge pages —
/// with the system's own alignment a 6 MB array holds only two whole 2 MiB pages, and
/// its first and last megabytes stay on 4 KiB pages.
pub struct HugePageAlloc;

impl HugePageAlloc {
    /// The layout a request is served with: large ones aligned to a huge page.
    #[inline]
    fn served(layout: std::alloc::Layout) -> std::alloc::Layout {
        if layout.size() >= HUGE_PAGE && layout.align() < HUGE_PAGE {
            // Cannot fail: the size is unchanged and the alignment a power of two.
            std::alloc::Layout::from_size_align(layout.size(), HUGE_PAGE).unwrap_or(layout)
        } else {
            layout
        }
    }

    /// `p`, a block served with `served` (or null), marked for huge pages if it is large.
    #[inline]
    fn marked(p: *mut u8, served: std::alloc::Layout) -> *mut u8 {
        if served.align() == HUGE_PAGE && !p.is_null() {
            advise_range(p as usize, served.size());
        }
        p
    }
}

// SAFETY: every block is served by `System` with `served(layout)`, a function of the
// caller's layout alone, and returned to it with the same; `served` only raises the
// alignment, which `System` honours, so the block fits the caller's layout.
unsafe impl std::alloc::GlobalAlloc for HugePageAlloc {
    #[inline]
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let served = Self::served(layout);
        Self::marked(unsafe { std::alloc::System.alloc(served) }, served)
    }

    #[inline]
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, Self::served(layout)) }
    }

    #[inline]
    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        let served = Self::served(layout);
        Self::marked(unsafe { std::alloc::System.alloc_zeroed(served) }, served)
    }

    #[inline]
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        // SAFETY (all arms): the caller's contract for `realloc`, passed on.
        let new_layout =
            unsafe { std::alloc::Layout::from_size_align_unchecked(new_size, layout.align()) };
        if Self::served(layout) == layout && Self::served(new_layout) == new_layout {
            return unsafe { std::alloc::System.realloc(ptr, layout, new_size) };
        }
        // One side is (or becomes) a huge block: move it.
        let new = unsafe { self.alloc(new_layout) };
        if !new.is_null() {
            unsafe {
                std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                self.dealloc(ptr, layout);
            }
        }
        new
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn contents_are_as_asked() {
        let v = super::filled(3 << 20, 7u8);
        assert_eq!(v.len(), 3 << 20);
        assert!(v.iter().all(|&x| x == 7));
        let w = super::collected(1 << 20, (0..1u32 << 20).map(|i| i * 2));
        assert_eq!(w[12345], 24690);
        assert_eq!(super::filled(0, 1.0f64), Vec::<f64>::new());
    }

    /// Large blocks start on a huge page; small ones are the system's; growing a block
    /// across the threshold and shrinking it back keeps its contents.
    #[test]
    fn the_allocator_aligns_large_blocks_and_keeps_contents_across_reallocation() {
        use super::{HugePageAlloc, HUGE_PAGE};
        use std::alloc::{GlobalAlloc, Layout};
        let a = HugePageAlloc;
        let small = Layout::from_size_align(1000, 8).unwrap();
        // SAFETY: every block is used within its layout and freed with it.
        unsafe {
            let p = a.alloc(small);
            assert!(!p.is_null());
            for k in 0..1000 {
                *p.add(k) = (k % 251) as u8;
            }
            let q = a.realloc(p, small, 3 << 20);
            assert_eq!(q as usize % HUGE_PAGE, 0);
            assert!((0..1000).all(|k| *q.add(k) == (k % 251) as u8));
            *q.add((3 << 20) - 1) = 7;
            let big = Layout::from_size_align(3 << 20, 8).unwrap();
            let r = a.realloc(q, big, 4 << 20);
            assert_eq!(r as usize % HUGE_PAGE, 0);
            assert_eq!(*r.add((3 << 20) - 1), 7);
            let bigger = Layout::from_size_align(4 << 20, 8).unwrap();
            let s = a.realloc(r, bigger, 500);
            assert!((0..500).all(|k| *s.add(k) == (k % 251) as u8));
            a.dealloc(s, Layout::from_size_align(500, 8).unwrap());
            let z = a.alloc_zeroed(big);
            assert_eq!(z as usize % HUGE_PAGE, 0);
            assert!((0..3 << 20).step_by(4099).all(|k| *z.add(k) == 0));
            a.dealloc(z, big);
        }
    }
}
