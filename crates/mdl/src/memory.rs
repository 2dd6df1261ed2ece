//! Memory for the large arrays a rank rebuilds every step (the tree's
//! cells and sources): allocated with the kernel asked to back them with
//! huge pages where it can, and kept for the next step when given back.
//!
//! A fresh allocation of hundreds of megabytes is faulted in 4 KiB page by
//! page on first touch and unmapped page by page when freed; at 10^6
//! particles that was a fifth of the tree build's time. With 2 MiB pages
//! there are 512 times fewer faults (docs/gravity.md, "Copies, page faults
//! and serial tails"). The advice changes no value in memory, only how the kernel
//! backs it, so results are the same bits with or without it.
//!
//! Even on huge pages the kernel zeroes every fresh page before the first
//! touch: 12 percent of a 10^6-particle force calculation on one thread.
//! Arrays given back with [`recycle`] (the tree does so when dropped) are
//! kept, a few per type, and the next request of their type and size
//! takes one, already mapped; [`release_spare`] frees them
//! (docs/gravity.md, "Arrays kept between calculations"). Every function
//! here returns the same values whether its array is fresh or kept.

use std::any::Any;
use std::sync::{Mutex, MutexGuard};

/// Arrays given back by [`recycle`], the oldest first. Each is a
/// `Vec<T>` of some `T: Copy`, boxed; its elements (the values of its last
/// use) are kept, so [`large_vec_for_overwrite`] can hand them out without
/// writing them.
static SPARE: Mutex<Vec<Box<dyn Any + Send>>> = Mutex::new(Vec::new());

/// At most this many arrays are kept (the oldest is freed first): a tree
/// gives back three, a force calculation three more, and thread-ranks in
/// one process each their own.
const SPARE_MAX: usize = 32;

/// Arrays smaller than this are left to the allocator: its own free lists
/// serve them without new pages.
const MIN_RECYCLED: usize = 4 << 20;

/// The kept arrays (a panic while the lock was held leaves only whole
/// boxes behind, so the list is still valid).
fn spare() -> MutexGuard<'static, Vec<Box<dyn Any + Send>>> {
    SPARE.lock().unwrap_or_else(|e| e.into_inner())
}

/// A kept `Vec<T>` with room for `n` elements and not much more (at most
/// `n / 16` spare, so a kept array does not hold far more memory than its
/// use needs), the best fit; `None` if there is none, or `n` is small.
fn take<T: Copy + Send + 'static>(n: usize) -> Option<Vec<T>> {
    if n.saturating_mul(std::mem::size_of::<T>()) < MIN_RECYCLED {
        return None;
    }
    let mut s = spare();
    let (i, _) = s
        .iter()
        .enumerate()
        .filter_map(|(i, b)| b.downcast_ref::<Vec<T>>().map(|v| (i, v.capacity())))
        .filter(|&(_, cap)| cap >= n && cap - n <= n / 16)
        .min_by_key(|&(_, cap)| cap)?;
    s.remove(i).downcast::<Vec<T>>().ok().map(|b| *b)
}

/// Give a large array back for the next request of its type and size
/// ([`large_vec`], [`large_zeroed_vec`], [`large_vec_for_overwrite`]);
/// a small one is simply freed. The values stay in memory until the array
/// is handed out again or freed (by [`release_spare`], or when more than
/// a few dozen arrays are kept).
pub fn recycle<T: Copy + Send + 'static>(v: Vec<T>) {
    if v.capacity().saturating_mul(std::mem::size_of::<T>()) < MIN_RECYCLED {
        return;
    }
    let mut s = spare();
    s.push(Box::new(v));
    if s.len() > SPARE_MAX {
        s.remove(0);
    }
}

/// Free every array kept by [`recycle`] (for a caller that is done with
/// force calculations and wants the memory back).
pub fn release_spare() {
    let freed = std::mem::take(&mut *spare());
    drop(freed);
}

/// How many arrays [`recycle`] keeps now.
pub fn spare_arrays() -> usize {
    spare().len()
}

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
/// A kept array ([`recycle`]) of the type and size is taken first,
/// emptied.
pub fn large_vec<T: Copy + Send + 'static>(n: usize) -> Vec<T> {
    if let Some(mut v) = take(n) {
        v.clear();
        return v;
    }
    let mut v = Vec::with_capacity(n);
    advise_huge_pages(&mut v);
    v
}

/// `n` zeroed elements, on huge pages as for [`large_vec`]. The zeros
/// come from the allocator's zeroed allocation (for a large `n`, fresh
/// pages the kernel zeroes anyway), so an array that is overwritten
/// whole is not written twice, as a `vec![T::default(); n]` would be.
/// A kept array ([`recycle`]) is zeroed here instead.
pub fn large_zeroed_vec<T: bytemuck::Zeroable + Copy + Send + 'static>(n: usize) -> Vec<T> {
    if let Some(mut v) = take(n) {
        v.clear();
        v.resize(n, T::zeroed());
        return v;
    }
    let mut v = bytemuck::allocation::zeroed_vec(n);
    advise_huge_pages(&mut v);
    v
}

/// `n` elements for an array that its user writes whole before reading
/// any: a kept array's own values from its last use where it has them
/// (not written again here), zeros elsewhere, so with no array kept this
/// is [`large_zeroed_vec`]. The values are valid `T`s either way; which
/// ones they are must not matter to the caller.
pub fn large_vec_for_overwrite<T: bytemuck::Zeroable + Copy + Send + 'static>(n: usize) -> Vec<T> {
    match take(n) {
        Some(mut v) => {
            if v.len() >= n {
                v.truncate(n);
            } else {
                v.resize(n, T::zeroed());
            }
            v
        }
        None => large_zeroed_vec(n),
    }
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

/// Ask the CPU to bring the first `lines` 64-byte cache lines of `x` (at
/// most as many as it spans) toward L1 ahead of a read, so that a load the
/// caller will make soon finds them there. A hint: it changes no value,
/// and does nothing off x86-64.
#[inline(always)]
pub fn prefetch<T>(x: &T, lines: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = (x as *const T).cast::<i8>();
        let n = std::mem::size_of::<T>().div_ceil(64).min(lines);
        for k in 0..n {
            // SAFETY: `p.add(64 * k)` stays inside `x` (k < its size / 64
            // rounded up, so 64 k < its size), and a prefetch never faults
            // nor reads into anything: it is only a hint to the cache.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(64 * k)) }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (x, lines);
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

    /// All of the pool's checks in one test: the pool is one per process,
    /// and no other test of this crate uses it (the tree's tests do, in
    /// their own process). Element type `[u16; 7]` is this test's alone.
    #[test]
    fn recycled_arrays_serve_the_next_request_of_their_type_and_size() {
        type E = [u16; 7];
        let n = 1 << 20; // 14 MiB, above MIN_RECYCLED
        release_spare();
        assert_eq!(spare_arrays(), 0);
        let mut v: Vec<E> = large_vec(n);
        v.extend((0..n).map(|i| [i as u16; 7]));
        let p = v.as_ptr();
        recycle(v);
        assert_eq!(spare_arrays(), 1);
        // Another type, or a size the kept array fits badly, is not served
        // by it.
        let other: Vec<[u16; 6]> = large_vec(n);
        assert!(other.is_empty() && other.capacity() >= n);
        let smaller: Vec<E> = large_vec(n / 2);
        assert!(smaller.capacity() >= n / 2);
        let larger: Vec<E> = large_vec(n + 1);
        assert!(larger.capacity() > n);
        assert_eq!(spare_arrays(), 1);
        drop((other, smaller, larger));
        // The same size: the kept array itself, with its last values for an
        // array to be overwritten, emptied or zeroed otherwise.
        let w: Vec<E> = large_vec_for_overwrite(n - n / 32);
        assert_eq!(w.as_ptr(), p);
        assert_eq!(w.len(), n - n / 32);
        assert!(w.iter().enumerate().all(|(i, x)| *x == [i as u16; 7]));
        assert_eq!(spare_arrays(), 0);
        recycle(w);
        let z: Vec<E> = large_zeroed_vec(n);
        assert_eq!(z.as_ptr(), p);
        assert_eq!(z.len(), n);
        assert!(z.iter().all(|x| *x == [0; 7]));
        recycle(z);
        let e: Vec<E> = large_vec(n);
        assert_eq!(e.as_ptr(), p);
        assert!(e.is_empty() && e.capacity() >= n);
        // A kept array shorter than the request is completed with zeros.
        let mut short = e;
        short.extend((0..10).map(|_| [9; 7]));
        recycle(short);
        let o: Vec<E> = large_vec_for_overwrite(n);
        assert_eq!(o.len(), n);
        assert!(o[..10].iter().all(|x| *x == [9; 7]) && o[10..].iter().all(|x| *x == [0; 7]));
        // Small arrays go back to the allocator; at most SPARE_MAX are kept.
        recycle(vec![[1u16; 7]; 100]);
        assert_eq!(spare_arrays(), 0);
        recycle(o);
        let many: Vec<Vec<E>> = (0..SPARE_MAX + 3).map(|_| large_vec(n / 2)).collect();
        many.into_iter().for_each(recycle);
        assert_eq!(spare_arrays(), SPARE_MAX);
        release_spare();
        assert_eq!(spare_arrays(), 0);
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
