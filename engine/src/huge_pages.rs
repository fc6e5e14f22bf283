//! Large working arrays on transparent huge pages where the system offers
//! them (Linux with THP in `madvise` mode): the first writes of an array
//! then fault once per 2 MiB instead of once per 4 KiB, which was a sixth
//! of an in-memory encode of the MNI template.

use rayon::prelude::*;

/// Arrays smaller than this stay on normal pages.
const LEAST_BYTES: usize = 4 << 20;

/// The items of `iter`, collected in parallel into memory advised for huge
/// pages before it is written.
pub(crate) fn collect<T: Send>(iter: impl IndexedParallelIterator<Item = T>) -> Vec<T> {
    let mut v = Vec::with_capacity(iter.len());
    advise(&mut v);
    // The capacity suffices, so the items are written in place.
    iter.collect_into_vec(&mut v);
    v
}

/// Asks the kernel to back `v`'s allocation with huge pages.
fn advise<T>(v: &mut Vec<T>) {
    let bytes = v.capacity() * std::mem::size_of::<T>();
    if bytes < LEAST_BYTES {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        const PAGE: usize = 4096;
        let start = v.as_mut_ptr() as usize;
        let first = start.div_ceil(PAGE) * PAGE;
        let end = (start + bytes) / PAGE * PAGE;
        if end > first {
            // SAFETY: madvise reads and writes no memory of this process; it
            // only records how the kernel backs the pages of a mapping. The
            // range lies inside `v`'s live allocation (rounded inward to
            // whole pages), and MADV_HUGEPAGE keeps every byte's value, so
            // nothing Rust relies on changes. A failure (THP off, an old
            // kernel) leaves normal pages: the result is ignored.
            unsafe {
                libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collects_every_item_in_order() {
        for n in [0, 1, 1000, 3 << 20] {
            let v = collect((0..n).into_par_iter().map(|i| i as u32 ^ 0x5a5a));
            assert_eq!(v.len(), n);
            assert!(v.iter().enumerate().all(|(i, &x)| x == i as u32 ^ 0x5a5a));
        }
    }
}
