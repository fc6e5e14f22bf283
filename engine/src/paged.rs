//! Per-vertex atomics over the padded grid, allocated in pages on first
//! touch: the adaptive engine's per-vertex state (display levels, shown
//! values) costs memory only where the mesh has been, not the dense
//! `padded_len` entries a store refined from disk could not afford.
//!
//! A page is an `8³` brick of the grid (512 entries): an adaptive mesh's
//! vertices cluster along the surface, and a brick holds a patch of it in
//! every direction, where a run of linear indices would hold a few rows
//! only. Coarse parts of a mesh touch one or two vertices per brick, so
//! smaller bricks waste less: on a 1024³ store at τ = 4, `16³` pages made
//! the first frame take 0.8 s and 905 MB (zeroing pages), `8³` pages
//! 0.42 s and 366 MB. The page table is itself allocated in groups on first
//! touch. An entry never touched reads as `T::default()` (zero).

use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

/// Brick edge, as a shift.
const SHIFT: u32 = 3;
const SIDE: usize = 1 << SHIFT;
const MASK: u32 = SIDE as u32 - 1;
/// Entries per page.
pub const PAGE_ENTRIES: usize = SIDE * SIDE * SIDE;
/// Pages per group of the page table, as a shift.
const GROUP_SHIFT: u32 = 12;
const GROUP_PAGES: usize = 1 << GROUP_SHIFT;

type Page<T> = OnceLock<Box<[T]>>;

/// The page table has two levels: groups of 4096 page slots are allocated
/// on first touch too. A flat table of a 1025³ grid is 2.1 M slots (50 MB,
/// written when the engine opens a store, twice: display levels and shown
/// values); the groups a frame touches are a small part of it.
pub struct PagedAtomics<T> {
    groups: Vec<OnceLock<Box<[Page<T>]>>>,
    /// Pages per axis.
    bricks: [usize; 3],
    /// Pages allocated so far.
    allocated: AtomicUsize,
}

impl<T: Default + Send + Sync> PagedAtomics<T> {
    /// No page allocated for a grid of `padded` points per axis (only the
    /// top of the page table: one slot per 4096 pages).
    pub fn new(padded: [usize; 3]) -> Self {
        let bricks = padded.map(|n| n.div_ceil(SIDE));
        let pages = bricks[0] * bricks[1] * bricks[2];
        PagedAtomics {
            groups: (0..pages.div_ceil(GROUP_PAGES))
                .map(|_| OnceLock::new())
                .collect(),
            bricks,
            allocated: AtomicUsize::new(0),
        }
    }

    #[inline]
    fn locate(&self, p: [u32; 3]) -> (usize, usize) {
        let b = p.map(|c| (c >> SHIFT) as usize);
        let page = b[0] + self.bricks[0] * (b[1] + self.bricks[1] * b[2]);
        let o = p.map(|c| (c & MASK) as usize);
        (page, o[0] | (o[1] << SHIFT) | (o[2] << (2 * SHIFT)))
    }

    /// The slot of page `page`, if its group exists.
    #[inline]
    fn slot(&self, page: usize) -> Option<&Page<T>> {
        self.groups[page >> GROUP_SHIFT]
            .get()
            .map(|g| &g[page & (GROUP_PAGES - 1)])
    }

    /// The page `page`, if allocated.
    #[inline]
    fn page(&self, page: usize) -> Option<&[T]> {
        self.slot(page).and_then(|s| s.get()).map(|pg| &pg[..])
    }

    /// The entry of `p` if its page exists (never-touched entries are zero).
    #[inline]
    pub fn get(&self, p: [u32; 3]) -> Option<&T> {
        let (page, i) = self.locate(p);
        self.page(page).map(|pg| &pg[i])
    }

    /// The entry of `p`, allocating its page (zeroed) on first touch.
    #[inline]
    pub fn entry(&self, p: [u32; 3]) -> &T {
        let (page, i) = self.locate(p);
        let group = self.groups[page >> GROUP_SHIFT]
            .get_or_init(|| (0..GROUP_PAGES).map(|_| OnceLock::new()).collect());
        &group[page & (GROUP_PAGES - 1)].get_or_init(|| {
            self.allocated.fetch_add(1, Ordering::Relaxed);
            (0..PAGE_ENTRIES).map(|_| T::default()).collect()
        })[i]
    }

    /// Pages allocated so far.
    pub fn allocated_pages(&self) -> usize {
        self.allocated.load(Ordering::Relaxed)
    }

    /// Bytes of the allocated pages and the page table.
    pub fn allocated_bytes(&self) -> usize {
        let groups = self.groups.iter().filter(|g| g.get().is_some()).count();
        self.allocated_pages() * PAGE_ENTRIES * std::mem::size_of::<T>()
            + groups * GROUP_PAGES * std::mem::size_of::<Page<T>>()
            + self.groups.len() * std::mem::size_of::<OnceLock<Box<[Page<T>]>>>()
    }

    /// Calls `f` on every existing entry of the closed box `lo ..= hi`
    /// (untouched pages are skipped: their entries are already zero), in
    /// parallel over pages.
    pub fn for_each_in_box(&self, lo: [u32; 3], hi: [u32; 3], f: impl Fn(&T) + Sync) {
        let b0 = lo.map(|c| (c >> SHIFT) as usize);
        let b1 = hi.map(|c| (c >> SHIFT) as usize);
        let pages: Vec<[usize; 3]> = (b0[2]..=b1[2])
            .flat_map(|z| {
                (b0[1]..=b1[1]).flat_map(move |y| (b0[0]..=b1[0]).map(move |x| [x, y, z]))
            })
            .collect();
        pages.par_iter().for_each(|&b| {
            let page = b[0] + self.bricks[0] * (b[1] + self.bricks[1] * b[2]);
            let Some(pg) = self.page(page) else {
                return;
            };
            // The part of the box inside this brick, brick-local.
            let r = [0, 1, 2].map(|i| {
                let base = b[i] * SIDE;
                let l = (lo[i] as usize).max(base) - base;
                let h = (hi[i] as usize).min(base + SIDE - 1) - base;
                (l, h)
            });
            for z in r[2].0..=r[2].1 {
                for y in r[1].0..=r[1].1 {
                    let row = (y << SHIFT) | (z << (2 * SHIFT));
                    for e in &pg[row + r[0].0..=row + r[0].1] {
                        f(e);
                    }
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicU8, Ordering};

    #[test]
    fn entries_are_independent_and_zero_until_written() {
        let padded = [37, 20, 17];
        let a: PagedAtomics<AtomicU8> = PagedAtomics::new(padded);
        assert!(a.get([36, 19, 16]).is_none());
        // Every point gets a distinct entry: write a function of the point.
        let tag = |p: [u32; 3]| ((p[0] * 7 + p[1] * 13 + p[2] * 29) % 251) as u8 + 1;
        for z in 0..17 {
            for y in 0..20 {
                for x in 0..37 {
                    a.entry([x, y, z]).store(tag([x, y, z]), Ordering::Relaxed);
                }
            }
        }
        for z in 0..17 {
            for y in 0..20 {
                for x in 0..37 {
                    let v = a.get([x, y, z]).unwrap().load(Ordering::Relaxed);
                    assert_eq!(v, tag([x, y, z]), "{x} {y} {z}");
                }
            }
        }
        assert_eq!(
            a.allocated_pages(),
            37usize.div_ceil(SIDE) * 20usize.div_ceil(SIDE) * 17usize.div_ceil(SIDE)
        );
        // Zero a box; exactly its points change.
        let (lo, hi) = ([3, 15, 2], [20, 17, 16]);
        a.for_each_in_box(lo, hi, |e| e.store(0, Ordering::Relaxed));
        for z in 0..17u32 {
            for y in 0..20u32 {
                for x in 0..37u32 {
                    let p = [x, y, z];
                    let inside = (0..3).all(|i| lo[i] <= p[i] && p[i] <= hi[i]);
                    let want = if inside { 0 } else { tag(p) };
                    assert_eq!(a.get(p).unwrap().load(Ordering::Relaxed), want);
                }
            }
        }
    }

    #[test]
    fn pages_in_different_groups_are_independent() {
        let a: PagedAtomics<AtomicU8> = PagedAtomics::new([1025, 1025, 1025]);
        let far = [[0, 0, 0], [1024, 1024, 1024], [512, 7, 900], [8, 1000, 3]];
        for (k, &p) in far.iter().enumerate() {
            a.entry(p).store(k as u8 + 1, Ordering::Relaxed);
        }
        for (k, &p) in far.iter().enumerate() {
            assert_eq!(a.get(p).unwrap().load(Ordering::Relaxed), k as u8 + 1);
            // A neighbour in the same page reads zero; the next page is
            // absent.
            let q = [p[0] ^ 1, p[1], p[2]];
            assert_eq!(a.get(q).unwrap().load(Ordering::Relaxed), 0);
        }
        assert!(a.get([16, 0, 0]).is_none());
        assert_eq!(a.allocated_pages(), far.len());
        let pages = 129usize.pow(3);
        assert!(a.groups.iter().filter(|g| g.get().is_some()).count() == far.len());
        assert_eq!(a.groups.len(), pages.div_ceil(GROUP_PAGES));
    }

    #[test]
    fn only_touched_pages_are_allocated() {
        let a: PagedAtomics<AtomicU8> = PagedAtomics::new([1025, 1025, 1025]);
        a.entry([1000, 3, 500]).store(1, Ordering::Relaxed);
        a.entry([1001, 4, 501]).store(2, Ordering::Relaxed);
        assert_eq!(a.allocated_pages(), 1);
        // One page and the page table: far below one byte per point.
        assert!(a.allocated_bytes() * 16 < 1025usize.pow(3));
    }
}
