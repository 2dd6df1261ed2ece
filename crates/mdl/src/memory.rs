//! Memory for the large arrays a rank rebuilds every step (the tree's
//! cells and sources): allocated with the kernel asked to back them with
//! huge pages where it can.
//!
//! A fresh allocation of hundreds of megabytes is faulted in 4 KiB page by
//! page on first touch and unmapped page by page when freed; at 10^6
//! particles that was a fifth of the tree build's time. With 2 MiB pages
//! there are 512 times fewer faults (docs/gravity.md, "Copies, page faults
//! and serial tails"). The advice changes no value in memory, only how the kernel
//! backs it, so results are the same bits with or without it.

/// Huge pages on Linux x86-64 and AArch64 (with 4 KiB base pages): 2 MiB.
#[cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]
const HUGE_PAGE: usize = 2 << 20;

/// Allocations smaller than this are left to the allocator as they are: a
/// few huge pages would save little, and the advice costs a system call.
#[cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]
const MIN_ADVISED: usize = 8 * HUGE_PAGE;

#[cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]
unsafe extern "C" {
    // The C library's `madvise(2)`.
    fn madvise(addr: *mut std::ffi::c_void, len: usize, advice: std::ffi::c_int)
    -> std::ffi::c_int;
}

/// `MADV_HUGEPAGE` in Linux's generic (x86-64 and AArch64) numbering.
#[cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]
const MADV_HUGEPAGE: std::ffi::c_int = 14;

/// An empty vector with room for `n` elements, whose memory the kernel
/// has been asked to back with huge pages (Linux's transparent huge pages
/// in `madvise` or `always` mode; elsewhere, or for a small `n`, an
/// ordinary [`Vec::with_capacity`]). Fill it without reallocating (for
/// example with rayon's `collect_into_vec`) before the first touch for the
/// advice to count.
pub fn large_vec<T>(n: usize) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_huge_pages(&mut v);
    v
}

/// `n` zeroed elements, on huge pages as for [`large_vec`]. The zeros
/// come from the allocator's zeroed allocation (for a large `n`, fresh
/// pages the kernel zeroes anyway), so an array that is overwritten
/// whole is not written twice, as a `vec![T::default(); n]` would be.
pub fn large_zeroed_vec<T: bytemuck::Zeroable>(n: usize) -> Vec<T> {
    let mut v = bytemuck::allocation::zeroed_vec(n);
    advise_huge_pages(&mut v);
    v
}

/// Ask for huge pages over the whole 2 MiB pages of `v`'s allocation (a
/// no-op off Linux x86-64 and AArch64, or below [`MIN_ADVISED`] bytes).
#[allow(unused_variables)]
fn advise_huge_pages<T>(v: &mut Vec<T>) {
    #[cfg(all(
        target_os = "linux",
        any(target_arch = "x86_64", target_arch = "aarch64")
    ))]
    {
        let bytes = v.capacity().saturating_mul(std::mem::size_of::<T>());
        let start = v.as_mut_ptr() as usize;
        // The whole huge pages inside the allocation: madvise needs an
        // aligned start, and the ends are left as they are.
        let lo = start.next_multiple_of(HUGE_PAGE);
        let hi = (start + bytes) / HUGE_PAGE * HUGE_PAGE;
        if bytes >= MIN_ADVISED && hi > lo {
            // SAFETY: `lo..hi` lies inside the vector's own allocation of
            // `bytes` bytes, which it owns and nothing else references.
            // MADV_HUGEPAGE only marks the range as eligible for huge pages:
            // it neither frees, moves nor changes the contents of any byte,
            // so the allocation stays valid for the vector, and its values
            // (zeros, or what was written) are kept, whatever the call
            // returns. A failure (for example transparent huge pages
            // disabled) leaves ordinary pages, so the result is ignored.
            let _ = unsafe { madvise(lo as *mut std::ffi::c_void, hi - lo, MADV_HUGEPAGE) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_vec_has_the_capacity_and_holds_what_is_written() {
        for n in [0usize, 1, 1000, 3 << 20] {
            let mut v: Vec<u64> = large_vec(n);
            assert!(v.capacity() >= n);
            assert!(v.is_empty());
            let p = v.as_ptr();
            v.extend((0..n as u64).map(|i| i * 3));
            // Filled without reallocating, and every value kept.
            assert_eq!(v.as_ptr(), p);
            assert!(v.iter().enumerate().all(|(i, &x)| x == 3 * i as u64));
        }
    }

    #[test]
    fn large_zeroed_vec_is_zeros_of_the_length() {
        for n in [0usize, 1, 1000, 3 << 20] {
            let v: Vec<u64> = large_zeroed_vec(n);
            assert_eq!(v.len(), n);
            assert!(v.iter().all(|&x| x == 0));
        }
    }
}
