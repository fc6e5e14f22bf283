//! The split and merge frontiers of a [`super::Selection`] as dense lists,
//! with what the predicate needs copied into each entry.
//!
//! Why: every frame re-checks every frontier diamond, and looking up its
//! bounds in the metadata arrays (millions of entries, visited in hash
//! order) costs a cache miss per diamond. Entries hold the centre in world
//! units, the nested radius and the nested error, so the frame's re-check
//! is a linear scan that touches no metadata. For bounds that are a pure
//! function of the diamond and the isovalue ([`DiamondBounds::PURE`]) the
//! cached bounds give the same answers, bit for bit, as asking again.
//! Splittable diamonds whose range excludes the isovalue are left out: their
//! `P` is false, and their projected error 0, as long as the isovalue stays.
//! Everything is re-derived when the isovalue (or the source) changes.
//!
//! Bounds that may be pending or read from disk are not asked for when an
//! entry is made (a disk source must not read the metadata of diamonds out
//! of view): such entries ask the source while their bounds are not known,
//! and keep them from the first frame that finds them at hand
//! ([`Entry::test_and_learn`]). Stored bounds do not change, so a learned
//! entry answers as asking again would, bit for bit (the same arithmetic
//! as for pure sources). Asking the chunk cache for every frontier diamond
//! every frame would make a selection from disk many times slower than
//! the in-memory one.

use super::{Bounds, DiamondBounds, Refinement, SelectionParams};
use crate::camera::ViewParams;
use crate::diamond::{key, Point};
use glam::DVec3;
use hashbrown::HashMap;
use rayon::prelude::*;

/// What an entry knows about its diamond's bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Known {
    /// The range holds the isovalue; `error` is the nested error.
    Holds,
    /// The range excludes the isovalue: `P` is false.
    Culled,
    /// Not known yet: the source is asked until it answers
    /// ([`Entry::test_and_learn`]).
    Ask,
}

/// One frontier diamond and what its predicate needs, in 24 bytes (the
/// scan reads every entry every frame; the centre in world units is
/// recomputed from the point, the same arithmetic as [`Refinement::world`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct Entry {
    point: Point,
    /// The nested radius (world units).
    radius: f32,
    /// The nested error (world units) when `known` is `Holds`.
    error: f32,
    known: Known,
    /// Whether the chunks its split needs were asked for ahead
    /// ([`super::Selection::for_each_prefetch`]).
    prefetched: bool,
}

impl Entry {
    /// The entry of `v` for isovalue `iso`: its bounds asked once for pure
    /// sources, never for others (a disk source must not read the bounds of
    /// diamonds out of view).
    pub(super) fn new<M: DiamondBounds + ?Sized>(r: &Refinement<M>, v: Point, iso: f32) -> Entry {
        let (known, error) = if M::PURE {
            match r.meta.bounds(r.lattice, v, iso) {
                Bounds::Holds(e) => (Known::Holds, e),
                Bounds::Culled => (Known::Culled, 0.0),
                Bounds::Pending => (Known::Ask, 0.0),
            }
        } else {
            (Known::Ask, 0.0)
        };
        let radius = if known == Known::Holds {
            r.radius(v)
        } else {
            0.0
        };
        Entry {
            point: v,
            radius,
            error,
            known,
            prefetched: false,
        }
    }

    #[inline(always)]
    pub(super) fn point(&self) -> Point {
        self.point
    }

    /// Marks the entry prefetched; whether it was not before.
    pub(super) fn prefetch_once(&mut self) -> bool {
        !std::mem::replace(&mut self.prefetched, true)
    }

    #[inline(always)]
    pub(super) fn key(&self) -> u64 {
        key(self.point)
    }

    /// Whether the range is known to exclude the isovalue.
    pub(super) fn is_culled(&self) -> bool {
        self.known == Known::Culled
    }

    /// `P(v)` (`None` while the bounds are pending) and the projected error
    /// in pixels ([`Refinement::priority`]): the same tests and arithmetic as
    /// [`Refinement::predicate`], on the cached bounds where there are some.
    #[inline(always)]
    pub(super) fn test<M: DiamondBounds + ?Sized>(
        &self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
    ) -> (Option<bool>, f64) {
        match self.known {
            Known::Holds => {
                let c = r.world(self.point);
                let radius = self.radius as f64;
                // Every plane tested and the error projected whatever the
                // outcome: the frontier is in no order, so branches on
                // visibility would be mispredicted about half the time.
                let visible = sphere_visible_all(view, c, radius);
                let projected = view.projected(self.error as f64, c, radius);
                let split = visible & ((p.tau <= 0.0) | (projected > p.tau));
                (Some(split), if visible { projected } else { 0.0 })
            }
            Known::Culled => (Some(false), 0.0),
            Known::Ask => match r.visible_error_or_pending(self.point, view, p.iso) {
                Err(()) => (None, 0.0),
                Ok(None) => (Some(false), 0.0),
                Ok(Some((error, c, radius))) => {
                    let projected = view.projected(error as f64, c, radius);
                    (Some(p.tau <= 0.0 || projected > p.tau), projected)
                }
            },
        }
    }

    /// [`Entry::test`], and for an entry that asks the source, the bounds
    /// kept once they are at hand: the view is tested first (as
    /// [`DiamondBounds::VIEW_FIRST`] sources ask), then the bounds; those
    /// found (holding or culled) are kept, pending ones asked again next
    /// time. The answer is the one `test` gives.
    #[inline]
    pub(super) fn test_and_learn<M: DiamondBounds + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
    ) -> Answer {
        if self.known == Known::Ask {
            let (c, radius) = r.sphere(self.point);
            if !view.sphere_visible(c, radius) {
                return (Some(false), 0.0);
            }
            match r.meta.bounds(r.lattice, self.point, p.iso) {
                Bounds::Pending => return (None, 0.0),
                Bounds::Culled => self.known = Known::Culled,
                Bounds::Holds(e) => {
                    self.known = Known::Holds;
                    self.error = e;
                    self.radius = r.radius(self.point);
                }
            }
        }
        self.test(r, view, p)
    }
}

/// An entry's answer: `P` (`None` while pending) and the projected error.
pub(super) type Answer = (Option<bool>, f64);

/// [`scan`] of `set` on each entry's answer, `f(answer, entry)`: for pure
/// bounds in parallel on the cached bounds ([`Entry::test`]); otherwise
/// sequentially, learning bounds as they come ([`Entry::test_and_learn`]),
/// so that the source sees its reads and requests in entry order.
pub(super) fn scan_answers<M, F>(
    set: &mut DenseSet,
    r: &Refinement<M>,
    view: &ViewParams,
    p: &SelectionParams,
    f: F,
) -> (Vec<u64>, f64)
where
    M: DiamondBounds + Sync + ?Sized,
    F: Fn(Answer, &Entry) -> (bool, f64) + Sync,
{
    if M::PURE {
        scan(set.entries(), true, |e| f(e.test(r, view, p), e))
    } else {
        keys_and_max(&mut set.items, |e| f(e.test_and_learn(r, view, p), e))
    }
}

/// The keys of the entries `f` says yes to, in order, and the largest error
/// `f` gives (0 if none).
fn keys_and_max<E, F>(entries: impl IntoIterator<Item = E>, mut f: F) -> (Vec<u64>, f64)
where
    E: std::ops::Deref<Target = Entry>,
    F: FnMut(E) -> (bool, f64),
{
    let mut keys = Vec::new();
    let mut max = 0.0f64;
    for e in entries {
        let k = e.key();
        let (yes, error) = f(e);
        if yes {
            keys.push(k);
        }
        max = max.max(error);
    }
    (keys, max)
}

/// [`ViewParams::sphere_visible`] without early exits: the same comparisons.
#[inline(always)]
fn sphere_visible_all(view: &ViewParams, centre: DVec3, radius: f64) -> bool {
    view.planes
        .iter()
        .fold(true, |all, p| all & (p.normal.dot(centre) + p.d >= -radius))
}

/// Entries per parallel task of a scan: enough that a task outweighs its
/// scheduling, few enough that both cores get several.
const SCAN_CHUNK: usize = 8192;

/// The keys of the entries for which `f` says yes, in entry order, and the
/// largest of the errors `f` gives (0 if none). In parallel when `parallel`
/// (for pure bounds: asking a disk source from worker threads would change
/// the order of its chunk requests) and there are several chunks; the
/// result is the same either way (the maximum does not depend on the order).
pub(super) fn scan<F>(entries: &[Entry], parallel: bool, f: F) -> (Vec<u64>, f64)
where
    F: Fn(&Entry) -> (bool, f64) + Sync,
{
    let chunk = |part: &[Entry]| keys_and_max(part, &f);
    if !parallel || entries.len() <= SCAN_CHUNK {
        return chunk(entries);
    }
    let parts: Vec<(Vec<u64>, f64)> = entries.par_chunks(SCAN_CHUNK).map(chunk).collect();
    let mut keys = Vec::new();
    let mut max = 0.0f64;
    for (k, m) in parts {
        keys.extend(k);
        max = max.max(m);
    }
    (keys, max)
}

/// A set of entries in a dense list (unordered), with each key's position.
#[derive(Clone, Debug, Default)]
pub(super) struct DenseSet {
    items: Vec<Entry>,
    at: HashMap<u64, u32>,
}

impl DenseSet {
    /// The set of `items` (distinct keys).
    pub(super) fn from_entries(items: Vec<Entry>) -> DenseSet {
        let at: HashMap<u64, u32> = items
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let i = u32::try_from(i).expect("fewer than 2³² frontier diamonds");
                (e.key(), i)
            })
            .collect();
        debug_assert_eq!(at.len(), items.len(), "distinct keys");
        DenseSet { items, at }
    }

    pub(super) fn entries(&self) -> &[Entry] {
        &self.items
    }

    pub(super) fn entries_mut(&mut self) -> &mut [Entry] {
        &mut self.items
    }

    pub(super) fn get(&self, k: u64) -> Option<&Entry> {
        self.at.get(&k).map(|&i| &self.items[i as usize])
    }

    /// Adds `e`, replacing the entry of the same key if there is one.
    pub(super) fn insert(&mut self, e: Entry) {
        match self.at.get(&e.key()) {
            Some(&i) => self.items[i as usize] = e,
            None => {
                let i = u32::try_from(self.items.len()).expect("fewer than 2³² frontier diamonds");
                self.at.insert(e.key(), i);
                self.items.push(e);
            }
        }
    }

    pub(super) fn remove(&mut self, k: u64) {
        self.take(k);
    }

    /// Removes the entry of `k` and returns it, if there is one.
    pub(super) fn take(&mut self, k: u64) -> Option<Entry> {
        let i = self.at.remove(&k)? as usize;
        let e = self.items.swap_remove(i);
        if let Some(moved) = self.items.get(i) {
            self.at.insert(moved.key(), i as u32);
        }
        Some(e)
    }
}

/// What the cached entries were derived for: the isovalue and the source.
/// A selection is normally updated against one source, but nothing stops a
/// caller from passing another, so the source's address and placement are
/// part of the tag too (comparing them costs nothing).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Tag {
    iso_bits: u32,
    source: usize,
    pure: bool,
    placement: [u64; 6],
}

impl Tag {
    pub(super) fn iso(&self) -> f32 {
        f32::from_bits(self.iso_bits)
    }

    pub(super) fn of<M: DiamondBounds + ?Sized>(r: &Refinement<M>, iso: f32) -> Tag {
        let mut placement = [0; 6];
        for i in 0..3 {
            placement[i] = r.spacing[i].to_bits();
            placement[3 + i] = r.origin[i].to_bits();
        }
        Tag {
            iso_bits: iso.to_bits(),
            source: std::ptr::from_ref(r.meta).cast::<()>() as usize,
            pure: M::PURE,
            placement,
        }
    }
}

/// The selection's frontiers as entries; valid while `tag` is the current
/// one (`None`: not maintained, re-derived by the next update).
#[derive(Clone, Debug, Default)]
pub(super) struct Frontier {
    pub(super) tag: Option<Tag>,
    /// The splittable diamonds whose range is not known to exclude the
    /// isovalue.
    pub(super) splittable: DenseSet,
    /// Every mergeable diamond (one whose range excludes the isovalue merges
    /// at once, so there are none after an update).
    pub(super) mergeable: DenseSet,
}

impl Frontier {
    /// Adds the entry of `v`, just made splittable (none when its range
    /// excludes the isovalue).
    pub(super) fn add_splittable<M: DiamondBounds + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        v: Point,
        iso: f32,
    ) {
        let e = Entry::new(r, v, iso);
        if !e.is_culled() {
            self.splittable.insert(e);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::rng::SplitMix64 as Rng;
    use hashbrown::HashSet;

    fn entry(k: u64) -> Entry {
        Entry {
            point: crate::diamond::unkey(k),
            radius: 1.0,
            error: 1.0,
            known: Known::Holds,
            prefetched: false,
        }
    }

    #[test]
    fn dense_set_follows_a_hash_set_through_inserts_and_removals() {
        let mut rng = Rng::new(7);
        let mut dense = DenseSet::default();
        let mut reference = HashSet::new();
        for _ in 0..5000 {
            let k = key([rng.below(16) as u32, rng.below(16) as u32, 1]);
            if rng.uniform() < 0.55 {
                dense.insert(entry(k));
                reference.insert(k);
            } else {
                dense.remove(k);
                reference.remove(&k);
            }
            assert_eq!(dense.entries().len(), reference.len());
        }
        let listed: HashSet<u64> = dense.entries().iter().map(Entry::key).collect();
        assert_eq!(listed, reference);
        for &k in &reference {
            assert_eq!(dense.get(k).map(Entry::key), Some(k));
        }
        assert!(dense.get(key([20, 20, 1])).is_none());
    }

    #[test]
    fn parallel_scan_equals_the_sequential_one_and_a_plain_filter() {
        let mut rng = Rng::new(3);
        let n = 5 * SCAN_CHUNK + 17;
        let entries: Vec<Entry> = (0..n)
            .map(|_| entry(key([rng.below(1000) as u32, rng.below(1000) as u32, 7])))
            .collect();
        let f = |e: &Entry| {
            let [x, y, _] = e.point;
            (
                (x + y) % 3 == 0,
                f64::from(x * 7919 % 1013) / f64::from(y + 1),
            )
        };
        let want_keys: Vec<u64> = entries.iter().filter(|e| f(e).0).map(Entry::key).collect();
        let want_max = entries.iter().map(|e| f(e).1).fold(0.0, f64::max);
        assert!(!want_keys.is_empty() && want_max > 0.0);
        for parallel in [false, true] {
            let (keys, max) = scan(&entries, parallel, f);
            assert_eq!(keys, want_keys, "parallel {parallel}");
            assert_eq!(max, want_max, "parallel {parallel}");
        }
    }
}
