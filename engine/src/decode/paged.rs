//! Per-vertex atomics over the padded grid, allocated in pages on first
//! touch: the adaptive engine's per-vertex state (display levels, shown
//! values) costs memory only where the mesh has been, not the dense
//! `padded_len` entries a store refined from disk could not afford.
//!
//! Each point is kept in the grid of its own stride: a point whose
//! coordinates are all multiples of `2^t` (and not all of `2^(t+1)`) lives
//! in the stride-`2^t` grid, at its coordinates divided by `2^t`. An
//! adaptive mesh's vertices of one region share a level, so they are
//! neighbours in their stride's grid, where in the fine grid a coarse
//! region touched one or two entries per page. On a 1024³ store at τ = 1,
//! fine-grid `8³` pages held 104 k pages of shown values (2–3 vertices a
//! page, 430 MB zeroed during the first frame); per-stride pages hold the
//! same vertices in far fewer pages (figures in docs/BENCHMARKS.md).
//!
//! A page is an `8³` brick of its stride's grid (512 entries): a mesh's
//! vertices cluster along the surface, and a brick holds a patch of it in
//! every direction, where a run of linear indices would hold a few rows
//! only. The page table is itself allocated in groups on first touch. An
//! entry never touched reads as `T::default()` (zero).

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

/// The pages of one grid. The page table has two levels: groups of 4096
/// page slots are allocated on first touch too. A flat table of a 1025³
/// grid is 2.1 M slots (50 MB, written when the engine opens a store,
/// twice: display levels and shown values); the groups a frame touches are
/// a small part of it.
struct Pages<T> {
    groups: Vec<OnceLock<Box<[Page<T>]>>>,
    /// Pages per axis.
    bricks: [usize; 3],
}

impl<T: Default + Send + Sync> Pages<T> {
    fn new(points: [usize; 3]) -> Self {
        let bricks = points.map(|n| n.div_ceil(SIDE));
        let pages = bricks[0] * bricks[1] * bricks[2];
        Pages {
            groups: (0..pages.div_ceil(GROUP_PAGES))
                .map(|_| OnceLock::new())
                .collect(),
            bricks,
        }
    }

    #[inline]
    fn locate(&self, p: [u32; 3]) -> (usize, usize) {
        let b = p.map(|c| (c >> SHIFT) as usize);
        let page = b[0] + self.bricks[0] * (b[1] + self.bricks[1] * b[2]);
        let o = p.map(|c| (c & MASK) as usize);
        (page, o[0] | (o[1] << SHIFT) | (o[2] << (2 * SHIFT)))
    }

    /// Entry `i` of page `page` if that page exists.
    #[inline]
    fn get_at(&self, page: usize, i: usize) -> Option<&T> {
        self.groups[page >> GROUP_SHIFT]
            .get()
            .and_then(|g| g[page & (GROUP_PAGES - 1)].get())
            .map(|pg| &pg[i])
    }

    /// Entry `i` of page `page`, allocating the page (zeroed) on first
    /// touch and counting it in `allocated`.
    #[inline]
    fn entry_at(&self, page: usize, i: usize, allocated: &AtomicUsize) -> &T {
        let group = self.groups[page >> GROUP_SHIFT]
            .get_or_init(|| (0..GROUP_PAGES).map(|_| OnceLock::new()).collect());
        &group[page & (GROUP_PAGES - 1)].get_or_init(|| {
            allocated.fetch_add(1, Ordering::Relaxed);
            (0..PAGE_ENTRIES).map(|_| T::default()).collect()
        })[i]
    }

    /// `f(q, entry)` of every entry of the allocated pages, `q` in this
    /// grid's coordinates (pages reaching past the grid's extent hold
    /// entries no point has: never touched, so zero), the pages in parallel.
    fn collect_from_pages<R: Send>(
        &self,
        f: &(impl Fn([u32; 3], &T) -> Option<R> + Sync),
    ) -> Vec<R> {
        let [bx, by, _] = self.bricks;
        // The allocated pages first (a scan of the page table), so that
        // the threads share the pages rather than the groups of 4096.
        let pages: Vec<(usize, &[T])> = (self.groups.iter().enumerate())
            .filter_map(|(g, group)| group.get().map(|pages| (g, pages)))
            .flat_map(|(g, pages)| {
                pages.iter().enumerate().filter_map(move |(j, page)| {
                    page.get()
                        .map(|entries| ((g << GROUP_SHIFT) + j, &entries[..]))
                })
            })
            .collect();
        pages
            .into_par_iter()
            .flat_map_iter(|(page, entries)| {
                let b = [page % bx, page / bx % by, page / (bx * by)].map(|c| (c << SHIFT) as u32);
                entries.iter().enumerate().filter_map(move |(i, e)| {
                    let o = [i & (SIDE - 1), i >> SHIFT & (SIDE - 1), i >> (2 * SHIFT)];
                    f([0, 1, 2].map(|k| b[k] + o[k] as u32), e)
                })
            })
            .collect()
    }

    /// Bytes of the page table (the allocated groups and their top level).
    fn table_bytes(&self) -> usize {
        let groups = self.groups.iter().filter(|g| g.get().is_some()).count();
        groups * GROUP_PAGES * std::mem::size_of::<Page<T>>()
            + self.groups.len() * std::mem::size_of::<OnceLock<Box<[Page<T>]>>>()
    }
}

/// Where a point's entry lives in a [`PagedAtomics`] (its stride's grid,
/// page, offset): the same in every table over the same grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Slot {
    grid: u8,
    offset: u16,
    page: u32,
}

/// Per-point atomics over a grid of `padded` points per axis, each point in
/// the pages of its stride's grid (see the module notes).
pub struct PagedAtomics<T> {
    /// `strides[t]`: the points whose coordinates' common power of two is
    /// `2^t` (the last grid also takes every coarser point).
    strides: Vec<Pages<T>>,
    /// Pages allocated so far, all grids together.
    allocated: AtomicUsize,
}

impl<T: Default + Send + Sync> PagedAtomics<T> {
    /// No page allocated for a grid of `padded` points per axis (only the
    /// top of each page table: one slot per 4096 pages).
    pub fn new(padded: [usize; 3]) -> Self {
        // The coarsest stride dividing every axis' extent: a padded grid
        // has `2^K·n + 1` points per axis.
        let extent = padded.map(|n| n.saturating_sub(1) as u32);
        let common = extent[0] | extent[1] | extent[2];
        let coarsest = if common == 0 {
            0
        } else {
            common.trailing_zeros()
        };
        let strides = (0..=coarsest)
            .map(|t| Pages::new(extent.map(|e| (e >> t) as usize + 1)))
            .collect();
        PagedAtomics {
            strides,
            allocated: AtomicUsize::new(0),
        }
    }

    /// Where `p`'s entry lives: the same place in every `PagedAtomics` over
    /// the same grid, so that per-point tables located once are read
    /// together.
    #[inline(always)]
    pub fn slot(&self, p: [u32; 3]) -> Slot {
        let t = ((p[0] | p[1] | p[2]).trailing_zeros() as usize).min(self.strides.len() - 1);
        let (page, offset) = self.strides[t].locate(p.map(|c| c >> t));
        Slot {
            grid: t as u8,
            offset: offset as u16,
            page: page as u32,
        }
    }

    /// The entry of `p` if its page exists (never-touched entries are zero).
    #[inline]
    pub fn get(&self, p: [u32; 3]) -> Option<&T> {
        self.get_at(self.slot(p))
    }

    /// [`PagedAtomics::get`] at a slot of a table over the same grid.
    #[inline]
    pub fn get_at(&self, s: Slot) -> Option<&T> {
        self.strides[s.grid as usize].get_at(s.page as usize, s.offset as usize)
    }

    /// The entry of `p`, allocating its page (zeroed) on first touch.
    #[inline]
    pub fn entry(&self, p: [u32; 3]) -> &T {
        self.entry_at(self.slot(p))
    }

    /// [`PagedAtomics::entry`] at a slot of a table over the same grid.
    #[inline]
    pub fn entry_at(&self, s: Slot) -> &T {
        self.strides[s.grid as usize].entry_at(s.page as usize, s.offset as usize, &self.allocated)
    }

    /// `f(p, entry)` of every point `p` whose page is allocated (entries
    /// never written read as zero), the pages in parallel: the results
    /// that are `Some`, in no particular order.
    pub fn collect_allocated<R: Send>(
        &self,
        f: impl Fn([u32; 3], &T) -> Option<R> + Sync,
    ) -> Vec<R> {
        let mut out = Vec::new();
        for (t, grid) in self.strides.iter().enumerate() {
            out.extend(grid.collect_from_pages(&|q: [u32; 3], e: &T| f(q.map(|c| c << t), e)));
        }
        out
    }

    /// Pages allocated so far.
    pub fn allocated_pages(&self) -> usize {
        self.allocated.load(Ordering::Relaxed)
    }

    /// Bytes of the allocated pages and the page tables.
    pub fn allocated_bytes(&self) -> usize {
        self.allocated_pages() * PAGE_ENTRIES * std::mem::size_of::<T>()
            + self.strides.iter().map(Pages::table_bytes).sum::<usize>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;
    use std::sync::atomic::{AtomicU8, Ordering};

    /// Every point gets a distinct entry: a function of the point.
    fn tag(p: [u32; 3]) -> u8 {
        ((p[0] * 7 + p[1] * 13 + p[2] * 29) % 251) as u8 + 1
    }

    #[test]
    fn entries_are_independent_and_zero_until_written() {
        let padded = [37, 21, 17];
        let a: PagedAtomics<AtomicU8> = PagedAtomics::new(padded);
        assert!(a.get([36, 20, 16]).is_none());
        let points = || {
            (0..17u32)
                .flat_map(|z| (0..21u32).flat_map(move |y| (0..37u32).map(move |x| [x, y, z])))
        };
        for p in points().filter(|p| (p[0] + p[1] + p[2]) % 3 != 0) {
            a.entry(p).store(tag(p), Ordering::Relaxed);
        }
        for p in points() {
            let want = if (p[0] + p[1] + p[2]) % 3 != 0 {
                tag(p)
            } else {
                0
            };
            let got = a.get(p).map_or(0, |e| e.load(Ordering::Relaxed));
            assert_eq!(got, want, "{p:?}");
        }
        // Pages counted: one per (stride, brick of that stride's grid)
        // holding a written point; the extents 36, 20, 16 share stride 4.
        let pages: HashSet<(u32, [u32; 3])> = points()
            .filter(|p| (p[0] + p[1] + p[2]) % 3 != 0)
            .map(|p| {
                let t = (p[0] | p[1] | p[2]).trailing_zeros().min(2);
                (t, p.map(|c| (c >> t) / 8))
            })
            .collect();
        assert_eq!(a.allocated_pages(), pages.len());
    }

    /// A slot found in one table addresses the same point in another over
    /// the same grid (the engine locates a vertex once for its tables), and
    /// distinct points have distinct slots.
    #[test]
    fn slots_name_the_same_point_in_tables_over_one_grid() {
        let padded = [37, 21, 17];
        let a: PagedAtomics<AtomicU8> = PagedAtomics::new(padded);
        let b: PagedAtomics<std::sync::atomic::AtomicU64> = PagedAtomics::new(padded);
        let points: Vec<[u32; 3]> = (0..17u32)
            .flat_map(|z| (0..21u32).flat_map(move |y| (0..37u32).map(move |x| [x, y, z])))
            .collect();
        let mut seen = HashSet::new();
        for &p in &points {
            let s = a.slot(p);
            assert!(seen.insert(s), "{p:?} shares slot {s:?}");
            b.entry_at(s).store(tag(p) as u64, Ordering::Relaxed);
        }
        for &p in &points {
            assert_eq!(b.get(p).unwrap().load(Ordering::Relaxed), tag(p) as u64);
            assert!(a.get_at(b.slot(p)).is_none(), "nothing written to a");
        }
    }

    #[test]
    fn a_coarse_patch_fills_one_page_of_its_stride() {
        // 64 vertices 16 apart (odd multiples of 8): one page, where pages
        // of the fine grid would need 64.
        let a: PagedAtomics<AtomicU8> = PagedAtomics::new([1025, 1025, 1025]);
        let patch: Vec<[u32; 3]> = (0..4u32)
            .flat_map(|k| {
                (0..4u32)
                    .flat_map(move |j| (0..4u32).map(move |i| [i, j, k].map(|c| 8 * (2 * c + 1))))
            })
            .collect();
        for &p in &patch {
            a.entry(p).store(tag(p), Ordering::Relaxed);
        }
        assert_eq!(a.allocated_pages(), 1);
        for &p in &patch {
            assert_eq!(a.get(p).unwrap().load(Ordering::Relaxed), tag(p));
            // Fine points next to it are in grids never touched.
            assert!(a.get([p[0] + 1, p[1], p[2]]).is_none());
        }
    }

    #[test]
    fn pages_in_different_grids_and_groups_are_independent() {
        let a: PagedAtomics<AtomicU8> = PagedAtomics::new([1025, 1025, 1025]);
        let far = [
            [0, 0, 0],
            [1024, 1024, 1024],
            [512, 7, 900],
            [8, 1000, 3],
            [1024, 0, 512],
        ];
        for (k, &p) in far.iter().enumerate() {
            a.entry(p).store(k as u8 + 1, Ordering::Relaxed);
        }
        for (k, &p) in far.iter().enumerate() {
            assert_eq!(a.get(p).unwrap().load(Ordering::Relaxed), k as u8 + 1);
        }
        // [0,0,0] and [1024,1024,1024] share a page of the stride-1024
        // grid, [1024,0,512] is the stride-512 grid's; the other two are
        // far apart in the fine grid.
        assert_eq!(a.allocated_pages(), 4);
        assert!(a.get([16, 0, 0]).is_none());
    }

    /// The written points of several strides and pages, found by walking
    /// the allocated pages: each exactly once, with its entry.
    #[test]
    fn collecting_the_allocated_pages_finds_every_written_point() {
        let padded = [37, 21, 17];
        let a: PagedAtomics<AtomicU8> = PagedAtomics::new(padded);
        let written: Vec<[u32; 3]> = (0..17u32)
            .flat_map(|z| (0..21u32).flat_map(move |y| (0..37u32).map(move |x| [x, y, z])))
            .filter(|p| (p[0] * 3 + p[1] * 5 + p[2] * 7) % 11 == 0)
            .collect();
        for &p in &written {
            a.entry(p).store(tag(p), Ordering::Relaxed);
        }
        let mut found = a.collect_allocated(|p, e| {
            let v = e.load(Ordering::Relaxed);
            (v != 0).then_some((p, v))
        });
        found.sort_unstable();
        let mut want: Vec<([u32; 3], u8)> = written.iter().map(|&p| (p, tag(p))).collect();
        want.sort_unstable();
        assert_eq!(found, want);
    }

    #[test]
    fn only_touched_pages_are_allocated() {
        let a: PagedAtomics<AtomicU8> = PagedAtomics::new([1025, 1025, 1025]);
        a.entry([1000, 3, 500]).store(1, Ordering::Relaxed);
        a.entry([1001, 4, 501]).store(2, Ordering::Relaxed);
        assert_eq!(a.allocated_pages(), 1);
        // One page and the page tables: far below one byte per point.
        assert!(a.allocated_bytes() * 16 < 1025usize.pow(3));
    }
}
