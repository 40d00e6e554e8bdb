//! Large arrays backed by transparent huge pages where the OS offers them, and the
//! prefetch hint the engine gives for lines it will read soon.
//!
//! The engine's per-disk and per-cell arrays are read at random, one cache line per
//! access. With 4 KiB pages every such access beyond a few megabytes also misses the
//! TLB (N = 3·10⁶ disks is some 300 MB); with 2 MiB pages the translations fit. On Linux
//! the arrays are allocated first and marked `MADV_HUGEPAGE` before they are written, so
//! that the kernel backs them with huge pages when it can (it works with
//! `transparent_hugepage` set to `madvise` or `always`). Elsewhere, or when the kernel
//! declines, they are ordinary vectors: only speed depends on it, never a result.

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
    if bytes < HUGE_PAGE {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        // The whole 2 MiB pages inside the allocation.
        let start = v.as_ptr() as usize;
        let first = start.next_multiple_of(HUGE_PAGE);
        let end = (start + bytes) / HUGE_PAGE * HUGE_PAGE;
        if end > first {
            // SAFETY: the range lies inside an allocation this vector owns; MADV_HUGEPAGE
            // only changes how the kernel backs it, never its contents or validity.
            // Failure (an old kernel, THP disabled) leaves ordinary pages: ignored.
            unsafe {
                libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
            }
        }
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
}
