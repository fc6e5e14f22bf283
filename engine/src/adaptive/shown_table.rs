//! The values and gradients the engine's vertices last showed, one record
//! a vertex: the value with its level and the gradient with its level.
//!
//! A record is found through an index over the padded grid whose pages are
//! allocated on first touch ([`crate::decode::paged`], the same slots as
//! the display levels'); the records are dense, in buckets of fixed size,
//! in order of creation. A mesh's vertices are sparse in the grid (an index
//! page of 512 entries holds a few tens of them), so 4-byte ids in the
//! pages and dense 24-byte records touch about a third of the bytes that
//! pages of values and gradients did.
//!
//! Records are created concurrently: a point's index entry is claimed (a
//! sentinel) by the one thread that creates its record, and each worker
//! thread takes ids from its own run reserved from a shared counter, so
//! that the workers do not contend for one cache line per new vertex.
//!
//! Ids are never more than the buckets hold: runs are reserved only while
//! the counter is below the grid's point count, and past it every id is
//! handed out alone, to a record (a point has at most one). A run lost to
//! a thread of another pool sharing a worker's cursor wastes its ids, but
//! only below that count; the buckets hold twice the points, plus one run
//! for each thread that may reserve past the count at once.

use crate::decode::paged::{PagedAtomics, Slot};
use crate::surface::gradient::CachedGradient;
use std::sync::atomic::{AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::sync::OnceLock;

/// Records per bucket, as a shift.
const BUCKET_SHIFT: u32 = 14;
const BUCKET: usize = 1 << BUCKET_SHIFT;
/// Ids a worker reserves at once.
const RESERVE: usize = 64;
/// Threads that may reserve a run at the same moment, at most (the bound
/// of the buckets' spare ids; threads of every pool sharing the table).
const RESERVING_THREADS: usize = 1 << 12;
/// The index entry of a point whose record is being created (entries hold
/// `id + 1`, 0 for no record).
const CLAIMED: u32 = u32::MAX;

/// One vertex's value and gradient. Both read as "none" until written.
#[derive(Default)]
pub(super) struct ShownRecord {
    /// `(level + 1) << 32 | value bits` of the value last shown (0: none).
    shown: AtomicU64,
    gradient: CachedGradient,
}

impl ShownRecord {
    /// The value at `level`, if it is the one kept.
    #[inline(always)]
    pub(super) fn value(&self, level: u32) -> Option<f32> {
        let word = self.shown.load(Ordering::Relaxed);
        (word >> 32 == level as u64 + 1).then_some(f32::from_bits(word as u32))
    }

    /// Keeps `value` as the value at `level` (two blocks decoding a shared
    /// vertex at once store the same word).
    #[inline(always)]
    pub(super) fn keep_value(&self, level: u32, value: f32) {
        let word = (level as u64 + 1) << 32 | value.to_bits() as u64;
        self.shown.store(word, Ordering::Relaxed);
    }

    /// The gradient at `level`, if it is the one kept.
    #[inline(always)]
    pub(super) fn gradient(&self, level: u32) -> Option<[f32; 3]> {
        self.gradient.get(level)
    }

    /// Keeps `g` as the gradient at `level`.
    #[inline]
    pub(super) fn keep_gradient(&self, level: u32, g: [f32; 3]) {
        self.gradient.set(level, g);
    }
}

/// A worker's run of reserved ids: `next << 32 | end`.
#[repr(align(64))]
#[derive(Default)]
struct Cursor(AtomicU64);

/// The shown values and gradients of a padded grid's vertices (see the
/// module doc).
pub(super) struct ShownTable {
    /// `id + 1` of each point's record (0: none; [`CLAIMED`] while made).
    index: PagedAtomics<AtomicU32>,
    buckets: Vec<OnceLock<Box<[ShownRecord]>>>,
    /// Ids handed out so far (to records or to workers' runs).
    next: AtomicUsize,
    /// Runs are reserved while `next` is below this (the grid's points).
    runs_below: usize,
    /// Buckets allocated.
    allocated: AtomicUsize,
    /// One run per worker thread of the global pool.
    cursors: Box<[Cursor]>,
}

impl ShownTable {
    /// No record, over a grid of `padded` points per axis.
    pub(super) fn new(padded: [usize; 3]) -> Self {
        let workers = rayon::current_num_threads().max(1);
        let points = padded.iter().product::<usize>();
        // Below `points`, records' ids and runs (some lost); above it, the
        // runs reserved before their threads saw the count passed, then
        // one id per record (see the module doc). Ids fit the index's `u32`
        // entries below the sentinel.
        let ids = (2 * points + RESERVE * RESERVING_THREADS).min(CLAIMED as usize - 1);
        ShownTable {
            index: PagedAtomics::new(padded),
            buckets: (0..ids.div_ceil(BUCKET)).map(|_| OnceLock::new()).collect(),
            next: AtomicUsize::new(0),
            runs_below: points,
            allocated: AtomicUsize::new(0),
            cursors: (0..workers).map(|_| Cursor::default()).collect(),
        }
    }

    /// Where `p`'s index entry lives (the slot of every per-point table
    /// over the grid).
    #[inline(always)]
    pub(super) fn slot(&self, p: [u32; 3]) -> Slot {
        self.index.slot(p)
    }

    /// The record at `slot`, if it has one.
    #[inline(always)]
    pub(super) fn get_at(&self, slot: Slot) -> Option<&ShownRecord> {
        match self.index.get_at(slot)?.load(Ordering::Acquire) {
            0 | CLAIMED => None,
            id => Some(self.record(id - 1)),
        }
    }

    /// The record at `slot`, made (value and gradient "none") if it had none.
    #[inline]
    pub(super) fn entry_at(&self, slot: Slot) -> &ShownRecord {
        let e = self.index.entry_at(slot);
        loop {
            match e.load(Ordering::Acquire) {
                0 => {
                    if e.compare_exchange(0, CLAIMED, Ordering::Acquire, Ordering::Relaxed)
                        .is_ok()
                    {
                        let id = self.new_id();
                        let record = self.record_made(id);
                        e.store(id as u32 + 1, Ordering::Release);
                        return record;
                    }
                }
                // Another thread is making it: a few hundred cycles.
                CLAIMED => std::hint::spin_loop(),
                id => return self.record(id - 1),
            }
        }
    }

    /// The record of id `id`, whose bucket exists.
    #[inline(always)]
    fn record(&self, id: u32) -> &ShownRecord {
        let id = id as usize;
        let bucket = self.buckets[id >> BUCKET_SHIFT]
            .get()
            .expect("a record's bucket exists");
        &bucket[id & (BUCKET - 1)]
    }

    /// The record of id `id`, its bucket allocated if need be.
    fn record_made(&self, id: usize) -> &ShownRecord {
        let bucket = self
            .buckets
            .get(id >> BUCKET_SHIFT)
            .expect("ids stay within the buckets (module doc)")
            .get_or_init(|| {
                self.allocated.fetch_add(1, Ordering::Relaxed);
                (0..BUCKET).map(|_| ShownRecord::default()).collect()
            });
        &bucket[id & (BUCKET - 1)]
    }

    /// A new record id: from the calling worker's run (a new run when it is
    /// used up, while runs are reserved), or from the shared counter alone.
    fn new_id(&self) -> usize {
        let alone = || self.next.fetch_add(1, Ordering::Relaxed);
        let Some(cursor) = rayon::current_thread_index().and_then(|i| self.cursors.get(i)) else {
            return alone();
        };
        loop {
            let run = cursor.0.load(Ordering::Relaxed);
            let (next, end) = ((run >> 32) as usize, run as u32 as usize);
            if next < end {
                // (A thread of another pool may share the index: the
                // exchange keeps every id handed out once.)
                if cursor
                    .0
                    .compare_exchange_weak(
                        run,
                        run + (1 << 32),
                        Ordering::Relaxed,
                        Ordering::Relaxed,
                    )
                    .is_ok()
                {
                    return next;
                }
                continue;
            }
            if self.next.load(Ordering::Relaxed) >= self.runs_below {
                return alone();
            }
            let start = self.next.fetch_add(RESERVE, Ordering::Relaxed);
            let end = (start + RESERVE).min(CLAIMED as usize - 1);
            let fresh = ((start as u64 + 1) << 32) | end as u64;
            // Lost to a thread of another pool: the run's other ids go unused.
            let _ = cursor
                .0
                .compare_exchange(run, fresh, Ordering::Relaxed, Ordering::Relaxed);
            return start;
        }
    }

    /// Bytes of the records, the index and the tables.
    pub(super) fn allocated_bytes(&self) -> usize {
        self.allocated.load(Ordering::Relaxed) * BUCKET * std::mem::size_of::<ShownRecord>()
            + self.buckets.len() * std::mem::size_of::<OnceLock<Box<[ShownRecord]>>>()
            + self.index.allocated_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;
    use std::collections::HashMap;

    fn points(padded: [usize; 3]) -> Vec<[u32; 3]> {
        let [nx, ny, nz] = padded.map(|n| n as u32);
        (0..nz)
            .flat_map(|z| (0..ny).flat_map(move |y| (0..nx).map(move |x| [x, y, z])))
            .collect()
    }

    /// Records made from many threads at once, several times each: one
    /// record per point (what one thread writes another reads), each
    /// point's fields independent of the others'.
    #[test]
    fn concurrent_entries_give_each_point_one_record() {
        let padded = [37, 29, 23];
        let table = ShownTable::new(padded);
        let chosen_p = |p: [u32; 3]| !(p[0] * 3 + p[1] * 5 + p[2] * 7).is_multiple_of(4);
        let all = points(padded);
        let chosen: Vec<[u32; 3]> = all.iter().copied().filter(|&p| chosen_p(p)).collect();
        let level = |p: [u32; 3]| (p[0] + 2 * p[1] + 3 * p[2]) % 200 + 1;
        let value = |p: [u32; 3]| p[0] as f32 + 0.25 * p[2] as f32;
        // Every chosen point entered from four tasks in different orders,
        // two of them keeping its value, two its gradient.
        (0..4).into_par_iter().for_each(|k| {
            let order: Vec<&[u32; 3]> = if k % 2 == 0 {
                chosen.iter().collect()
            } else {
                chosen.iter().rev().collect()
            };
            order.par_iter().for_each(|&&p| {
                let r = table.entry_at(table.slot(p));
                if k < 2 {
                    r.keep_value(level(p), value(p));
                } else {
                    r.keep_gradient(level(p), [value(p), 1.0, -1.0]);
                }
            });
        });
        for &p in &all {
            match table.get_at(table.slot(p)) {
                Some(r) => {
                    assert!(chosen_p(p), "{p:?} has a record it was never given");
                    assert_eq!(r.value(level(p)), Some(value(p)), "{p:?}");
                    assert_eq!(r.value(level(p) + 1), None, "{p:?}");
                    assert_eq!(r.gradient(level(p)), Some([value(p), 1.0, -1.0]), "{p:?}");
                }
                None => assert!(!chosen_p(p), "{p:?} lost its record"),
            }
        }
        // Distinct points, distinct records.
        let mut owners: HashMap<*const ShownRecord, [u32; 3]> = HashMap::new();
        for &p in &chosen {
            let r: *const ShownRecord = table.get_at(table.slot(p)).unwrap();
            assert_eq!(owners.insert(r, p), None, "{p:?} shares a record");
        }
        // Ids are handed out once: to records and to the workers' runs,
        // each of which holds at most one run unused.
        let handed = table.next.load(Ordering::Relaxed);
        let workers = rayon::current_num_threads();
        assert!(handed <= chosen.len() + RESERVE * workers, "{handed} ids");
    }

    /// Even with every id below the grid's point count lost (to runs of
    /// threads of other pools), a record for every point from two pools
    /// at once fits the buckets: past the count ids go one at a time.
    #[test]
    fn ids_lost_to_other_pools_leave_room_for_every_point() {
        // Twice the points span more buckets than the points and the
        // workers' runs.
        let padded = [33, 31, 29];
        let table = ShownTable::new(padded);
        let all = points(padded);
        table.next.store(table.runs_below, Ordering::Relaxed);
        let pools: Vec<rayon::ThreadPool> = (0..2)
            .map(|_| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(2)
                    .build()
                    .unwrap()
            })
            .collect();
        std::thread::scope(|s| {
            for (k, pool) in pools.iter().enumerate() {
                let (table, all) = (&table, &all);
                s.spawn(move || {
                    pool.install(|| {
                        all.par_iter().for_each(|&p| {
                            table
                                .entry_at(table.slot(p))
                                .keep_value(1, (p[0] + k as u32) as f32);
                        })
                    })
                });
            }
        });
        let mut seen = std::collections::HashSet::new();
        for &p in &all {
            let r = table
                .get_at(table.slot(p))
                .expect("every point has a record");
            assert!(
                seen.insert(r as *const ShownRecord),
                "{p:?} shares a record"
            );
            let v = r.value(1).unwrap();
            assert!(v == p[0] as f32 || v == (p[0] + 1) as f32, "{p:?}: {v}");
        }
        assert_eq!(table.next.load(Ordering::Relaxed), 2 * all.len());
    }

    #[test]
    fn a_sparse_mesh_costs_records_not_pages_of_them() {
        // One vertex in every 8³ brick of a 257³ grid.
        let padded = [257, 257, 257];
        let table = ShownTable::new(padded);
        let mut n = 0;
        for z in (0..257).step_by(8) {
            for y in (0..257).step_by(8) {
                for x in (0..257).step_by(8) {
                    let r = table.entry_at(table.slot([x + 1, y + 1, z + 1]));
                    r.keep_value(3, 1.0);
                    n += 1;
                }
            }
        }
        let record = std::mem::size_of::<ShownRecord>();
        assert_eq!(record, 24);
        // An index page (2 KB) and a record each, where pages of values
        // (8 bytes an entry) and gradients (16) took 12 KB.
        let bytes = table.allocated_bytes();
        assert!(
            bytes < n * (2048 + 4 * record),
            "{bytes} bytes for {n} vertices"
        );
        assert!(bytes > n * 2048);
        assert!(bytes * 5 < n * crate::decode::paged::PAGE_ENTRIES * 24);
        assert!(table.get_at(table.slot([2, 1, 1])).is_none());
    }
}
