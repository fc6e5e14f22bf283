//! View-dependent selection of split diamonds (DESIGN §5): refine while the
//! projected error exceeds τ pixels, skipping diamonds outside the frustum
//! or whose value range excludes the isovalue, optionally stopping at a
//! tetrahedron budget; and frame coherence by split and merge queues.
//!
//! The split predicate `P(v)` ("range holds the isovalue, sphere meets the
//! frustum, projected error > τ") is monotone over the diamond DAG: the
//! nested error, range and sphere of a child are inside its parents' (see
//! [`crate::diamond::bounds`]), so `P(child) ⇒ P(parent)`. The unbudgeted
//! selection is therefore exactly `S* = {v : P(v)}`, which is closed under
//! parents (the mesh conforms without extra forced splits), and the
//! incremental update reaches it from any previous selection: merging
//! mergeable diamonds with `¬P` to a fixed point leaves no split diamond with
//! `¬P` (a deepest one would be mergeable), and splitting splittable
//! diamonds with `P` to a fixed point leaves no unsplit diamond with `P` (a
//! shallowest one would be splittable).
//!
//! The bounds come through [`DiamondBounds`]: the dense in-memory
//! [`DiamondMeta`], or chunks of a store read on demand
//! ([`crate::store::disk_volume`]). Refining progressively from disk, a diamond's
//! bounds may be [`Bounds::Pending`]: its `P` is unknown this frame, so it
//! is neither split nor merged (and [`DiamondBounds::split_ready`] may hold
//! a split back while the data it needs are read). The argument above
//! applies to every update in which no bound is pending: such an update
//! reaches `S*`.
//!
//! Each update re-checks every frontier diamond; the frontiers are kept as
//! dense lists of entries holding what the predicate needs (module
//! `frontier`), so that re-check is a linear scan, and the largest projected
//! error of the splittable frontier comes out of the same scan
//! ([`Selection::last_frontier_error`]).

use crate::camera::ViewParams;
use crate::diamond::bounds::DiamondMeta;
use crate::diamond::{
    bisect, children_of, key, parents_of, root_tetrahedra, tet_count_of, try_split_vertex, unkey,
    Diamond, Point, Tet,
};
use crate::wavelet::lattice::{Lattice, VertexClass};
use glam::DVec3;
use hashbrown::HashSet;
use smallvec::SmallVec;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

mod frontier;

use frontier::{DenseSet, Entry, Frontier, Tag};

/// What the selection refines for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelectionParams {
    pub iso: f32,
    /// Pixel error bound τ; `≤ 0` refines fully wherever the isovalue can
    /// pass and the diamond is in view.
    pub tau: f64,
    /// Largest number of leaf tetrahedra, if any.
    pub budget: Option<usize>,
}

/// The figures of one selection update.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct SelectionStats {
    pub splits: usize,
    pub merges: usize,
    pub split_diamonds: usize,
    pub leaf_tetrahedra: usize,
    /// The budget stopped refinement: some diamond still exceeds τ.
    pub budget_hit: bool,
    /// Whether the update started from the previous selection.
    pub incremental: bool,
}

/// A diamond's bounds for one isovalue, as the selection reads them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bounds {
    /// The nested range excludes the isovalue (or the point is no diamond).
    Culled,
    /// The nested range holds the isovalue; the nested error (world units).
    Holds(f32),
    /// Not known yet: refining from disk progressively, the diamond's
    /// metadata chunk is still being read ([`crate::store::disk_volume`]).
    Pending,
}

/// Where the selection reads the refinement bounds of diamonds: the dense
/// in-memory [`DiamondMeta`] or chunks of a store read on demand
/// ([`crate::store::disk_volume::DiskVolume`]). Static dispatch: the in-memory
/// selection costs what it did before this trait.
pub trait DiamondBounds {
    /// Whether the predicate tests the (arithmetic) sphere against the view
    /// before looking the bounds up: for bounds read from disk, so that
    /// diamonds out of view never cost a chunk read. In memory the range
    /// test is cheaper and culls more, so it goes first.
    const VIEW_FIRST: bool = false;

    /// Whether [`DiamondBounds::bounds`] depends on nothing but the diamond
    /// and the isovalue and is never [`Bounds::Pending`] (the in-memory
    /// metadata): the selection then keeps the bounds of its frontier
    /// diamonds across frames instead of asking again every frame.
    const PURE: bool = false;

    /// The bounds of the diamond centred at `v` for isovalue `iso`.
    fn bounds(&self, lattice: &Lattice, v: Point, iso: f32) -> Bounds;

    /// The nested sphere radius (world units) of a vertex of octave
    /// `octave` with `odd_count` odd axes.
    fn radius_of(&self, octave: u32, odd_count: u32) -> f32;

    /// Whether `v` may be split now (its predicate holds): false while the
    /// data its split needs are not at hand (progressive refinement from
    /// disk); the selection then leaves it unsplit this frame.
    fn split_ready(&self, _lattice: &Lattice, _v: Point) -> bool {
        true
    }

    /// Whether the bounds may be asked from several threads at once with
    /// the same answers in any order (never pending): true for pure bounds,
    /// and for a disk source that waits for its chunks instead of
    /// refining progressively.
    fn answers_in_any_order(&self) -> bool {
        Self::PURE
    }

    /// Whether the isovalue may pass in `v`'s refinement domain, for the
    /// extraction's leaf filter: bounds not at hand count as holding (the
    /// leaf is marched; marching a leaf the range would have excluded
    /// yields nothing) and are not asked for.
    fn may_hold(&self, lattice: &Lattice, v: Point, iso: f32) -> bool {
        !matches!(self.bounds(lattice, v, iso), Bounds::Culled)
    }
}

impl DiamondBounds for DiamondMeta {
    const PURE: bool = true;

    #[inline(always)]
    fn bounds(&self, lattice: &Lattice, v: Point, iso: f32) -> Bounds {
        let i = lattice.index(v);
        if self.range_holds(i, iso) {
            Bounds::Holds(self.error(i))
        } else {
            Bounds::Culled
        }
    }

    #[inline(always)]
    fn may_hold(&self, lattice: &Lattice, v: Point, iso: f32) -> bool {
        self.range_holds(lattice.index(v), iso)
    }

    #[inline]
    fn radius_of(&self, octave: u32, odd_count: u32) -> f32 {
        DiamondMeta::radius_of(self, octave, odd_count)
    }
}

impl<M: DiamondBounds + ?Sized> DiamondBounds for std::sync::Arc<M> {
    const VIEW_FIRST: bool = M::VIEW_FIRST;
    const PURE: bool = M::PURE;

    #[inline]
    fn bounds(&self, lattice: &Lattice, v: Point, iso: f32) -> Bounds {
        (**self).bounds(lattice, v, iso)
    }

    #[inline]
    fn radius_of(&self, octave: u32, odd_count: u32) -> f32 {
        (**self).radius_of(octave, odd_count)
    }

    #[inline]
    fn split_ready(&self, lattice: &Lattice, v: Point) -> bool {
        (**self).split_ready(lattice, v)
    }

    #[inline]
    fn may_hold(&self, lattice: &Lattice, v: Point, iso: f32) -> bool {
        (**self).may_hold(lattice, v, iso)
    }

    fn answers_in_any_order(&self) -> bool {
        (**self).answers_in_any_order()
    }
}

/// Everything the predicate needs about the volume.
pub struct Refinement<'a, M: DiamondBounds + ?Sized = DiamondMeta> {
    pub lattice: &'a Lattice,
    pub meta: &'a M,
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
}

impl<'a, M: DiamondBounds + ?Sized> Refinement<'a, M> {
    /// The refinement of an encoded volume with the bounds `meta`.
    pub fn of(encoded: &'a crate::EncodedVolume, meta: &'a M) -> Self {
        Refinement {
            lattice: &encoded.lattice,
            meta,
            spacing: encoded.spacing,
            origin: encoded.origin,
        }
    }

    pub fn world(&self, p: Point) -> DVec3 {
        DVec3::new(
            self.origin[0] + self.spacing[0] * p[0] as f64,
            self.origin[1] + self.spacing[1] * p[1] as f64,
            self.origin[2] + self.spacing[2] * p[2] as f64,
        )
    }

    /// The nested sphere of `v`'s refinement domain.
    #[inline]
    pub fn sphere(&self, v: Point) -> (DVec3, f64) {
        (self.world(v), self.radius(v) as f64)
    }

    /// The nested sphere radius of `v`'s refinement domain.
    #[inline]
    fn radius(&self, v: Point) -> f32 {
        let VertexClass::Detail { octave, odd_axes } = self.lattice.class_of(v) else {
            unreachable!("level-0 vertices are not diamonds")
        };
        self.meta.radius_of(octave, odd_axes.count_ones())
    }

    /// Whether the isovalue can pass anywhere in `v`'s refinement domain
    /// (inside means `value ≥ iso`: some value below and some at or above).
    /// Bounds not at hand count as holding (the conservative answer).
    pub fn range_holds(&self, v: Point, iso: f32) -> bool {
        self.meta.may_hold(self.lattice, v, iso)
    }

    /// The projected error of `v` in pixels (0 when culled by range or
    /// frustum or not known yet, infinite when the eye is inside its sphere).
    #[inline]
    pub fn priority(&self, v: Point, view: &ViewParams, iso: f32) -> f64 {
        self.visible_error(v, view, iso)
            .map_or(0.0, |(error, c, r)| view.projected(error as f64, c, r))
    }

    /// `Ok(Some((error, centre, radius)))` when `v`'s range holds `iso` and
    /// its sphere meets the view, `Ok(None)` when either fails, `Err(())`
    /// while its bounds are pending; the tests in the order
    /// [`DiamondBounds::VIEW_FIRST`] asks for.
    #[inline(always)]
    fn visible_error_or_pending(
        &self,
        v: Point,
        view: &ViewParams,
        iso: f32,
    ) -> Result<Option<(f32, DVec3, f64)>, ()> {
        // In memory the bounds go first (the range culls most, and the
        // error sits in the same record, so one lookup serves both); from
        // disk the view does, so that diamonds out of view read no metadata
        // chunk.
        let bounds = || match self.meta.bounds(self.lattice, v, iso) {
            Bounds::Holds(e) => Ok(Some(e)),
            Bounds::Culled => Ok(None),
            Bounds::Pending => Err(()),
        };
        let early = if M::VIEW_FIRST {
            None
        } else {
            match bounds()? {
                None => return Ok(None),
                e => Some(e),
            }
        };
        let (c, r) = self.sphere(v);
        if !view.sphere_visible(c, r) {
            return Ok(None);
        }
        let e = match early {
            Some(e) => e,
            None => bounds()?,
        };
        Ok(e.map(|e| (e, c, r)))
    }

    #[inline(always)]
    fn visible_error(&self, v: Point, view: &ViewParams, iso: f32) -> Option<(f32, DVec3, f64)> {
        self.visible_error_or_pending(v, view, iso).unwrap_or(None)
    }

    /// The split predicate `P(v)`, `None` while `v`'s bounds are not known.
    #[inline(always)]
    pub fn predicate(&self, v: Point, view: &ViewParams, p: &SelectionParams) -> Option<bool> {
        match self.visible_error_or_pending(v, view, p.iso) {
            Err(()) => None,
            Ok(None) => Some(false),
            Ok(Some((error, c, r))) => {
                Some(p.tau <= 0.0 || view.projected(error as f64, c, r) > p.tau)
            }
        }
    }

    /// Whether to split the unsplit `v` now: `P(v)` holds and what its split
    /// needs is at hand.
    #[inline(always)]
    pub fn wants_split(&self, v: Point, view: &ViewParams, p: &SelectionParams) -> bool {
        self.predicate(v, view, p) == Some(true) && self.meta.split_ready(self.lattice, v)
    }

    /// Whether to merge the split `v`: `P(v)` is known to fail (a diamond
    /// whose bounds are not known yet stays split).
    #[inline(always)]
    pub fn wants_merge(&self, v: Point, view: &ViewParams, p: &SelectionParams) -> bool {
        self.predicate(v, view, p) == Some(false)
    }
}

/// The current set of split diamonds and its split/merge frontiers.
#[derive(Clone, Debug, Default)]
pub struct Selection {
    split: HashSet<u64>,
    /// The same set as bits by padded linear index: the leaf traversal tests
    /// every tetrahedron's split vertex, and a bit test beats a hash lookup.
    split_bits: Vec<u64>,
    padded: [usize; 3],
    /// Not split, every parent split.
    splittable: HashSet<u64>,
    /// Split, no child split.
    mergeable: HashSet<u64>,
    leaf_tets: usize,
    roots: Vec<Tet>,
    /// Centres split or merged since the last [`Selection::take_changes`].
    changed: Vec<Point>,
    /// The frontiers as dense entries, for the per-frame re-check.
    frontier: Frontier,
    /// The largest projected error of the splittable frontier as the last
    /// update (or from-scratch selection) left it.
    frontier_error: f64,
}

/// The level-1 diamonds (centres of the root cubes).
fn level_one(lattice: &Lattice) -> Vec<Point> {
    let side = 1u32 << lattice.octaves;
    let mut out = Vec::new();
    for z in 0..lattice.roots[2] as u32 {
        for y in 0..lattice.roots[1] as u32 {
            for x in 0..lattice.roots[0] as u32 {
                out.push([x, y, z].map(|c| c * side + side / 2));
            }
        }
    }
    out
}

#[derive(PartialEq)]
struct Candidate(f64, u64);
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0).then(other.1.cmp(&self.1))
    }
}

impl Selection {
    /// The coarsest selection: nothing split.
    pub fn new(lattice: &Lattice) -> Self {
        let roots = root_tetrahedra(lattice);
        Selection {
            split: HashSet::new(),
            split_bits: vec![0; lattice.padded_len().div_ceil(64)],
            padded: lattice.padded,
            splittable: level_one(lattice).into_iter().map(key).collect(),
            mergeable: HashSet::new(),
            leaf_tets: roots.len(),
            roots,
            changed: Vec::new(),
            frontier: Frontier::default(),
            frontier_error: 0.0,
        }
    }

    #[inline]
    fn bit(&self, v: Point) -> (usize, u64) {
        let i = v[0] as usize + self.padded[0] * (v[1] as usize + self.padded[1] * v[2] as usize);
        (i / 64, 1u64 << (i % 64))
    }

    #[inline]
    pub fn is_split(&self, v: Point) -> bool {
        let (w, m) = self.bit(v);
        self.split_bits[w] & m != 0
    }

    pub fn leaf_count(&self) -> usize {
        self.leaf_tets
    }

    /// The split diamonds (unordered).
    pub fn split_diamonds(&self) -> impl Iterator<Item = Point> + '_ {
        self.split.iter().map(|&k| unkey(k))
    }

    /// Splits `v` (its parents must be split), keeping the frontier entries
    /// if they are maintained.
    fn split<M: DiamondBounds + ?Sized>(&mut self, r: &Refinement<M>, d: &Diamond) {
        let lattice = r.lattice;
        let k = key(d.centre);
        debug_assert!(d.parents(lattice).iter().all(|&p| self.is_split(p)));
        if !self.split.insert(k) {
            return;
        }
        let (w, m) = self.bit(d.centre);
        self.split_bits[w] |= m;
        self.changed.push(d.centre);
        self.leaf_tets += d.tet_count();
        self.splittable.remove(&k);
        self.mergeable.insert(k);
        let iso = self.frontier.tag.map(|t| t.iso());
        if let Some(iso) = iso {
            // The entry moves, bounds and all (none: culled by range).
            let e = self.frontier.splittable.take(k);
            let e = e.unwrap_or_else(|| Entry::new(r, d.centre, iso));
            self.frontier.mergeable.insert(e);
        }
        for p in parents_of(lattice, d.centre) {
            self.mergeable.remove(&key(p));
            if iso.is_some() {
                self.frontier.mergeable.remove(key(p));
            }
        }
        for c in children_of(lattice, d.centre) {
            if parents_of(lattice, c).iter().all(|&p| self.is_split(p)) {
                self.splittable.insert(key(c));
                if let Some(iso) = iso {
                    self.frontier.add_splittable(r, c, iso);
                }
            }
        }
    }

    /// Merges `v` (none of its children may be split), keeping the frontier
    /// entries if they are maintained.
    fn merge<M: DiamondBounds + ?Sized>(&mut self, r: &Refinement<M>, d: &Diamond) {
        let lattice = r.lattice;
        let k = key(d.centre);
        if !self.split.remove(&k) {
            return;
        }
        let (w, m) = self.bit(d.centre);
        self.split_bits[w] &= !m;
        self.changed.push(d.centre);
        self.leaf_tets -= d.tet_count();
        self.mergeable.remove(&k);
        self.splittable.insert(k);
        let iso = self.frontier.tag.map(|t| t.iso());
        if iso.is_some() {
            // The entry moves, bounds and all.
            if let Some(e) = self.frontier.mergeable.take(k) {
                if !e.is_culled() {
                    self.frontier.splittable.insert(e);
                }
            }
        }
        for c in children_of(lattice, d.centre) {
            self.splittable.remove(&key(c));
            if iso.is_some() {
                self.frontier.splittable.remove(key(c));
            }
        }
        for p in parents_of(lattice, d.centre) {
            if children_of(lattice, p).iter().all(|&c| !self.is_split(c)) {
                self.mergeable.insert(key(p));
                if let Some(iso) = iso {
                    self.frontier.mergeable.insert(Entry::new(r, p, iso));
                }
            }
        }
    }

    /// Re-derives the frontier entries for `r` and `iso` from the frontier
    /// sets.
    fn rebuild_frontier<M: DiamondBounds + Sync + ?Sized>(&mut self, r: &Refinement<M>, iso: f32) {
        use rayon::prelude::*;
        // The entries are independent: derived on every core where the
        // bounds may be asked in any order (a new isovalue re-derives every
        // frontier diamond's).
        let derive = |keys: &HashSet<u64>| -> Vec<Entry> {
            let entry = |&k: &u64| Entry::new(r, unkey(k), iso);
            if r.meta.answers_in_any_order() {
                keys.par_iter().map(entry).collect()
            } else {
                keys.iter().map(entry).collect()
            }
        };
        let mut splittable = derive(&self.splittable);
        // A splittable diamond whose range excludes the isovalue has no
        // entry (see `Frontier::add_splittable`).
        splittable.retain(|e| !e.is_culled());
        self.frontier = Frontier {
            tag: Some(Tag::of(r, iso)),
            splittable: DenseSet::from_entries(splittable),
            mergeable: DenseSet::from_entries(derive(&self.mergeable)),
        };
    }

    /// Updates the selection for a new view from the previous one (the
    /// in-memory bounds; a non-generic entry point, so that it is compiled,
    /// and its callees inlined, in this crate whatever crate calls it).
    pub fn update(
        &mut self,
        r: &Refinement,
        view: &ViewParams,
        p: &SelectionParams,
    ) -> SelectionStats {
        self.update_over(r, view, p)
    }

    /// [`Selection::update`] over any bounds.
    pub fn update_over<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
    ) -> SelectionStats {
        let mut stats = SelectionStats {
            incremental: true,
            ..Default::default()
        };
        let tag = Tag::of(r, p.iso);
        if self.frontier.tag != Some(tag) && !self.split.is_empty() {
            // A new isovalue (or source): derive the entries now.
            self.rebuild_frontier(r, p.iso);
        }
        if self.frontier.tag == Some(tag) {
            self.update_by_frontier(r, view, p, &mut stats);
        } else {
            // A new selection: every diamond the update splits is new, and
            // keeping entries through each split would cost more than
            // deriving them once after the update.
            self.frontier = Frontier::default();
            if self.split.is_empty() && r.meta.answers_in_any_order() {
                self.grow_from_coarsest(r, view, p, &mut stats);
            } else {
                self.update_by_sets(r, view, p, &mut stats);
            }
            self.derive_frontier(r, view, p);
        }
        if let Some(budget) = p.budget {
            if self.leaf_tets > budget {
                let prev = self.split.len();
                // The unbudgeted refinement exceeds the budget: refine in
                // order of error.
                *self = Selection::by_priority(r, view, p, &mut stats);
                stats.incremental = false;
                stats.splits = self.split.len();
                stats.merges = prev;
            }
        }
        stats.split_diamonds = self.split.len();
        stats.leaf_tetrahedra = self.leaf_tets;
        stats
    }

    /// The update's merges and splits, re-checking the frontier entries
    /// (valid for `r` and `p.iso`), and the splittable frontier's largest
    /// error found on the way.
    fn update_by_frontier<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) {
        let lattice = r.lattice;
        // Merge every split diamond with ¬P, deepest first (a diamond
        // becomes mergeable when its last split child merges).
        let (mut work, _) =
            frontier::scan_answers(&mut self.frontier.mergeable, r, view, p, |(pred, _), _| {
                (pred == Some(false), 0.0)
            });
        while let Some(k) = work.pop() {
            if !self.mergeable.contains(&k) {
                continue;
            }
            let d = Diamond::new(lattice, unkey(k)).expect("split diamonds are diamonds");
            self.merge(r, &d);
            stats.merges += 1;
            for q in d.parents(lattice) {
                let kq = key(q);
                if self.mergeable.contains(&kq) {
                    let e = self.frontier.mergeable.get(kq).expect("mergeable entry");
                    if e.test(r, view, p).0 == Some(false) {
                        work.push(kq);
                    }
                }
            }
        }
        // Split every unsplit diamond with P, shallowest first; the
        // projected errors of the diamonds left splittable give the
        // frontier's largest error in the same pass (those pushed to `work`
        // are all split, and the splittable diamonds without an entry are
        // culled by range: error 0).
        let decide = |(pred, error): (Option<bool>, f64), v: Point| {
            let split = pred == Some(true) && r.meta.split_ready(lattice, v);
            // The maximum starts at 0, so a split diamond counting 0
            // leaves it as it is, without a branch.
            (split, if split { 0.0 } else { error })
        };
        let wants = |e: &Entry| decide(e.test(r, view, p), e.point());
        let (mut work, mut max) =
            frontier::scan_answers(&mut self.frontier.splittable, r, view, p, |a, e| {
                decide(a, e.point())
            });
        while let Some(k) = work.pop() {
            if !self.splittable.contains(&k) {
                continue;
            }
            let d = Diamond::new(lattice, unkey(k)).expect("splittable diamonds are diamonds");
            self.split(r, &d);
            stats.splits += 1;
            for c in d.children(lattice) {
                let kc = key(c);
                // Splittable now, and not before: `d` was one of its parents.
                if self.splittable.contains(&kc) {
                    if let Some(e) = self.frontier.splittable.get(kc) {
                        let (split, error) = wants(e);
                        max = max.max(error);
                        if split {
                            work.push(kc);
                        }
                    }
                }
            }
        }
        self.frontier_error = max;
    }

    /// [`Selection::update_by_sets`] from the coarsest mesh, level by level
    /// and in parallel. Splitting every splittable diamond with `P` until
    /// none is left selects, whatever the order, the diamonds `d` with
    /// `P(d)` whose parents are all selected (a diamond is only ever tested
    /// once every parent is split, and nothing is merged). Parents are one
    /// level coarser than their children, so that set grows one level at a
    /// time: the next level's diamonds are the children, with `P` and every
    /// parent in the current level's set, of the current level's. The
    /// frontier sets and the leaf count then follow from the split set.
    /// The first frame of a view from disk spends most of its selection
    /// testing diamonds, which the sequential split loop did on one core.
    fn grow_from_coarsest<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) {
        use rayon::prelude::*;
        debug_assert!(self.split.is_empty() && self.mergeable.is_empty());
        let lattice = r.lattice;
        let mut wave: Vec<u64> = self
            .splittable
            .par_iter()
            .copied()
            .filter(|&k| r.wants_split(unkey(k), view, p))
            .collect();
        let mut selected: Vec<u64> = Vec::new();
        while !wave.is_empty() {
            for &k in &wave {
                let (w, m) = self.bit(unkey(k));
                self.split_bits[w] |= m;
            }
            let this = &*self;
            let next: Vec<u64> = wave
                .par_iter()
                .flat_map_iter(|&k| {
                    children_of(lattice, unkey(k))
                        .into_iter()
                        .filter(move |&c| {
                            this.opened_by(lattice, c, k) && r.wants_split(c, view, p)
                        })
                })
                .map(key)
                .collect();
            selected.append(&mut wave);
            wave = next;
        }
        // The frontier sets and counts of the selected diamonds.
        let this = &*self;
        let (tets, mergeable, splittable) = selected
            .par_iter()
            .map(|&k| {
                let v = unkey(k);
                let children = children_of(lattice, v);
                let leaf = children.iter().all(|&c| !this.is_split(c));
                let open: SmallVec<[u64; 8]> = children
                    .iter()
                    .filter(|&&c| !this.is_split(c) && this.opened_by(lattice, c, k))
                    .map(|&c| key(c))
                    .collect();
                (tet_count_of(lattice, v), leaf.then_some(k), open)
            })
            .fold(Default::default, gather)
            .reduce(Default::default, gather);
        self.leaf_tets += tets;
        let split_roots: Vec<u64> = (self.splittable.iter())
            .filter(|&&k| self.is_split(unkey(k)))
            .copied()
            .collect();
        for k in split_roots {
            self.splittable.remove(&k);
        }
        self.splittable.extend(splittable);
        self.mergeable.extend(mergeable);
        self.changed.extend(selected.iter().map(|&k| unkey(k)));
        stats.splits += selected.len();
        self.split.extend(selected);
    }

    /// Whether every parent of `c` is split and `k` is the first of them
    /// (smallest key): the growth meets each child once, from that parent,
    /// so its waves and frontier lists hold no duplicates.
    #[inline]
    fn opened_by(&self, lattice: &Lattice, c: Point, k: u64) -> bool {
        let parents = parents_of(lattice, c);
        parents.iter().all(|&q| self.is_split(q))
            && parents.iter().map(|&q| key(q)).min() == Some(k)
    }

    /// The update's merges and splits, asking the bounds of every frontier
    /// diamond (the frontier entries are not maintained).
    fn update_by_sets<M: DiamondBounds + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) {
        let lattice = r.lattice;
        let mut work: Vec<u64> = self
            .mergeable
            .iter()
            .copied()
            .filter(|&k| r.wants_merge(unkey(k), view, p))
            .collect();
        while let Some(k) = work.pop() {
            let v = unkey(k);
            if !self.mergeable.contains(&k) || !r.wants_merge(v, view, p) {
                continue;
            }
            let d = Diamond::new(lattice, v).expect("split diamonds are diamonds");
            self.merge(r, &d);
            stats.merges += 1;
            for q in d.parents(lattice) {
                let kq = key(q);
                if self.mergeable.contains(&kq) && r.wants_merge(q, view, p) {
                    work.push(kq);
                }
            }
        }
        let mut work: Vec<u64> = self
            .splittable
            .iter()
            .copied()
            .filter(|&k| r.wants_split(unkey(k), view, p))
            .collect();
        while let Some(k) = work.pop() {
            if !self.splittable.contains(&k) {
                continue;
            }
            let d = Diamond::new(lattice, unkey(k)).expect("splittable diamonds are diamonds");
            self.split(r, &d);
            stats.splits += 1;
            for c in d.children(lattice) {
                let kc = key(c);
                if self.splittable.contains(&kc) && r.wants_split(c, view, p) {
                    work.push(kc);
                }
            }
        }
    }

    /// The largest projected error of the splittable frontier, from its
    /// entries (valid for `r` and `p.iso`; the splittable diamonds without
    /// one are culled by range: error 0).
    fn splittable_error<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
    ) -> f64 {
        frontier::scan_answers(&mut self.frontier.splittable, r, view, p, |(_, e), _| {
            (false, e)
        })
        .1
    }

    /// The selection for a view, refined from the coarsest mesh in order of
    /// decreasing projected error until every diamond meets τ or the budget
    /// would be exceeded (the in-memory bounds, non-generic as
    /// [`Selection::update`]).
    pub fn from_scratch(
        r: &Refinement,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) -> Self {
        Self::from_scratch_over(r, view, p, stats)
    }

    /// [`Selection::from_scratch`] over any bounds.
    ///
    /// Refining in order of error matters only where the budget stops it:
    /// every split adds leaves, so when the whole refinement fits the budget
    /// no prefix of it was stopped, and the order-free parallel growth
    /// ([`Selection::grow_from_coarsest`]) selects the same diamonds (on
    /// MNI's fitted view at τ = 1, 0.13–0.17 s against 0.43 s for the
    /// priority loop). The priority loop runs when the budget binds, and over bounds
    /// that must be asked in order.
    pub fn from_scratch_over<M: DiamondBounds + Sync + ?Sized>(
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) -> Self {
        let grown = r.meta.answers_in_any_order().then(|| {
            let mut s = Selection::new(r.lattice);
            let mut grown = SelectionStats::default();
            s.grow_from_coarsest(r, view, p, &mut grown);
            (s, grown)
        });
        let s = match grown {
            Some((mut s, grown)) if p.budget.is_none_or(|b| s.leaf_tets <= b) => {
                stats.splits += grown.splits;
                s.derive_frontier(r, view, p);
                s
            }
            _ => Self::by_priority(r, view, p, stats),
        };
        stats.split_diamonds = s.split.len();
        stats.leaf_tetrahedra = s.leaf_tets;
        s
    }

    /// The refinement from the coarsest mesh in order of decreasing
    /// projected error, stopped before the first split that would exceed
    /// the budget.
    fn by_priority<M: DiamondBounds + Sync + ?Sized>(
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) -> Self {
        let lattice = r.lattice;
        let mut s = Selection::new(lattice);
        let mut heap: BinaryHeap<Candidate> = s
            .splittable
            .iter()
            .map(|&k| unkey(k))
            .filter(|&v| r.wants_split(v, view, p))
            .map(|v| Candidate(r.priority(v, view, p.iso), key(v)))
            .collect();
        while let Some(Candidate(_, k)) = heap.pop() {
            if !s.splittable.contains(&k) {
                continue;
            }
            let d = Diamond::new(lattice, unkey(k)).expect("diamond");
            if let Some(budget) = p.budget {
                if s.leaf_tets + d.tet_count() > budget {
                    stats.budget_hit = true;
                    break;
                }
            }
            s.split(r, &d);
            stats.splits += 1;
            for c in d.children(lattice) {
                let kc = key(c);
                if s.splittable.contains(&kc) && r.wants_split(c, view, p) {
                    heap.push(Candidate(r.priority(c, view, p.iso), kc));
                }
            }
        }
        s.derive_frontier(r, view, p);
        s
    }

    /// The frontier entries of a new selection, derived once for the updates
    /// to come, and the frontier's largest error from them.
    fn derive_frontier<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
    ) {
        self.rebuild_frontier(r, p.iso);
        self.frontier_error = self.splittable_error(r, view, p);
    }

    /// Calls `f` with every leaf tetrahedron and its level.
    pub fn for_each_leaf(&self, _lattice: &Lattice, f: impl FnMut(&Tet)) {
        self.for_each_leaf_below(&self.roots, f);
    }

    /// The root tetrahedra (6 per root cube, cubes in x-fastest order).
    pub fn roots(&self) -> &[Tet] {
        &self.roots
    }

    /// Calls `f` with every leaf below the given root tetrahedra.
    pub fn for_each_leaf_below(&self, roots: &[Tet], mut f: impl FnMut(&Tet)) {
        let mut stack: Vec<Tet> = roots.to_vec();
        while let Some(t) = stack.pop() {
            let split = try_split_vertex(&t).is_some_and(|s| self.is_split(s));
            if split {
                let [a, b] = bisect(&t);
                stack.push(a);
                stack.push(b);
            } else {
                f(&t);
            }
        }
    }

    /// The diamonds split or merged since the previous call (a diamond may
    /// appear twice); the leaves and display levels changed only around them.
    pub fn take_changes(&mut self) -> Vec<Point> {
        std::mem::take(&mut self.changed)
    }

    /// The split diamonds' keys, for parallel passes.
    pub fn split_keys(&self) -> &HashSet<u64> {
        &self.split
    }

    /// The split set as a sorted list (for comparisons in tests).
    pub fn sorted_keys(&self) -> Vec<u64> {
        let mut v: Vec<u64> = self.split.iter().copied().collect();
        v.sort_unstable();
        v
    }

    /// The unsplit diamonds whose parents are all split (the candidates of
    /// the next splits).
    pub fn splittable_keys(&self) -> &HashSet<u64> {
        &self.splittable
    }

    /// Drops the bounds the frontier entries hold, so the next update
    /// derives them again (asking a disk source anew): after a frame whose
    /// reads failed, whose neutral answers the entries may have kept.
    pub fn forget_bounds(&mut self) {
        self.frontier = Frontier::default();
    }

    /// The largest projected error (pixels, [`Refinement::priority`]) of
    /// the splittable diamonds, calling `f` with those whose error exceeds
    /// `near`: each once while it stays on the frontier, when the frontier
    /// entries are kept for `r` and `p.iso` (bounds from disk learned on the
    /// way, as in an update), else every time. The chunks a split needs
    /// stay asked for (or resident) once asked for, and asking again for
    /// each near diamond of a 1024³ frontier took 27–43 ms a frame.
    pub fn for_each_prefetch<M: DiamondBounds + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        near: f64,
        mut f: impl FnMut(Point),
    ) -> f64 {
        let mut max = 0.0f64;
        if self.frontier.tag != Some(Tag::of(r, p.iso)) {
            for &k in &self.splittable {
                let e = r.priority(unkey(k), view, p.iso);
                max = max.max(e);
                if e > near {
                    f(unkey(k));
                }
            }
            return max;
        }
        // The splittable diamonds without an entry are culled by range
        // (error 0).
        for e in self.frontier.splittable.entries_mut() {
            let (_, error) = e.test_and_learn(r, view, p);
            max = max.max(error);
            if error > near && e.prefetch_once() {
                f(e.point());
            }
        }
        max
    }

    /// The largest projected error (pixels) of the splittable frontier for
    /// the view and isovalue of the last update or from-scratch selection,
    /// found during it (0 for a new selection): what
    /// [`Selection::max_frontier_error`] gives for that view, without a
    /// pass of its own. For bounds pending during the update, the error as
    /// the update saw it (0).
    pub fn last_frontier_error(&self) -> f64 {
        self.frontier_error
    }

    /// The largest projected error among the unsplit diamonds that could
    /// still be split (the splittable frontier); 0 when none remains.
    pub fn max_frontier_error(&self, r: &Refinement, view: &ViewParams, iso: f32) -> f64 {
        self.max_frontier_error_over(r, view, iso)
    }

    /// [`Selection::max_frontier_error`] over any bounds.
    pub fn max_frontier_error_over<M: DiamondBounds + ?Sized>(
        &self,
        r: &Refinement<M>,
        view: &ViewParams,
        iso: f32,
    ) -> f64 {
        self.splittable
            .iter()
            .map(|&k| r.priority(unkey(k), view, iso))
            .fold(0.0, f64::max)
    }
}

/// Adds a selected diamond's figures (or another part's) to a part of the
/// growth's: leaf tetrahedra, mergeable keys, splittable keys.
fn gather(
    (tets, mut mergeable, mut splittable): (usize, Vec<u64>, Vec<u64>),
    (more, leaves, open): (
        usize,
        impl IntoIterator<Item = u64>,
        impl IntoIterator<Item = u64>,
    ),
) -> (usize, Vec<u64>, Vec<u64>) {
    mergeable.extend(leaves);
    splittable.extend(open);
    (tets + more, mergeable, splittable)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, View};
    use crate::input::synthetic::{generate, Synthetic};
    use crate::EncodedVolume;

    /// The parallel growth from the coarsest mesh selects what the
    /// sequential split loop selects, frontier sets and counts included,
    /// and what the priority loop selects.
    #[test]
    fn growing_level_by_level_equals_the_split_loops() {
        for (kind, size, octaves) in [
            (Synthetic::Torus, 33, Some(3)),
            (Synthetic::MarschnerLobb, 29, None),
            (Synthetic::Noise, 21, Some(2)),
        ] {
            let mut volume = generate(kind, size);
            volume.spacing = [1.0, 1.25, 0.8];
            let encoded = EncodedVolume::encode(&volume, octaves).unwrap();
            let meta = DiamondMeta::compute(&encoded);
            let r = Refinement::of(&encoded, &meta);
            let (lo, hi) = encoded.world_box();
            let centre: [f64; 3] = std::array::from_fn(|i| (lo[i] + hi[i]) / 2.0);
            let inside = Camera {
                eye: std::array::from_fn(|i| lo[i] + 0.3 * (hi[i] - lo[i])),
                target: centre,
                up: [0.0, 0.0, 1.0],
                fovy_deg: 60.0,
                width: 640,
                height: 480,
            };
            let mut cameras = vec![inside];
            for view in [View::Front, View::Top, View::Iso] {
                cameras.push(Camera::fit(lo, hi, view, 800, 600, 45.0));
            }
            let mut compared = 0;
            for cam in &cameras {
                let view = cam.view_params();
                for (iso, tau) in [
                    (kind.default_iso(), 0.5),
                    (kind.default_iso(), 3.0),
                    (0.3, 1.0),
                ] {
                    let p = SelectionParams {
                        iso,
                        tau,
                        budget: None,
                    };
                    let (mut a, mut b) = (Selection::new(r.lattice), Selection::new(r.lattice));
                    let (mut sa, mut sb) = (SelectionStats::default(), SelectionStats::default());
                    a.grow_from_coarsest(&r, &view, &p, &mut sa);
                    b.update_by_sets(&r, &view, &p, &mut sb);
                    let what = format!("{kind} iso {iso} τ {tau} {cam:?}");
                    assert_eq!(a.split, b.split, "{what}");
                    assert_eq!(a.splittable, b.splittable, "{what}");
                    assert_eq!(a.mergeable, b.mergeable, "{what}");
                    assert_eq!(a.leaf_tets, b.leaf_tets, "{what}");
                    assert_eq!(a.split_bits, b.split_bits, "{what}");
                    assert_eq!(sa.splits, sb.splits, "{what}");
                    let mut changed = a.changed.clone();
                    let mut want = b.changed.clone();
                    changed.sort_unstable();
                    want.sort_unstable();
                    assert_eq!(changed, want, "{what}");
                    // The priority loop (what a binding budget runs)
                    // selects the same; so does a from-scratch selection
                    // whose budget the refinement just fits.
                    let c = Selection::by_priority(&r, &view, &p, &mut SelectionStats::default());
                    assert_eq!(c.split, a.split, "{what}");
                    assert_eq!(c.leaf_tets, a.leaf_tets, "{what}");
                    let fits = SelectionParams {
                        budget: Some(a.leaf_tets),
                        ..p
                    };
                    let mut sd = SelectionStats::default();
                    let d = Selection::from_scratch_over(&r, &view, &fits, &mut sd);
                    assert_eq!(d.split, a.split, "{what}");
                    assert!(!sd.budget_hit, "{what}");
                    compared += usize::from(!a.split.is_empty());
                }
            }
            assert!(compared >= 6, "{kind}: too few non-trivial selections");
        }
    }
    /// The prefetch pass hands each near frontier diamond out once while
    /// it stays on the frontier, and gives the frontier's largest error.
    #[test]
    fn prefetch_hands_out_each_near_diamond_once() {
        let volume = generate(Synthetic::Torus, 33);
        let encoded = EncodedVolume::encode(&volume, Some(3)).unwrap();
        let meta = DiamondMeta::compute(&encoded);
        let r = Refinement::of(&encoded, &meta);
        let (lo, hi) = encoded.world_box();
        let p = SelectionParams {
            iso: Synthetic::Torus.default_iso(),
            tau: 2.0,
            budget: None,
        };
        let near = p.tau / 2.0;
        let (a, b) = (
            Camera::fit(lo, hi, View::Iso, 800, 600, 45.0).view_params(),
            Camera::fit(lo, hi, View::Front, 800, 600, 45.0).view_params(),
        );
        let mut sel = Selection::new(r.lattice);
        sel.update(&r, &a, &p);
        // Brute force: every splittable diamond's priority.
        let want = |sel: &Selection, view: &ViewParams| {
            let mut near_keys: Vec<u64> = (sel.splittable.iter())
                .filter(|&&k| r.priority(unkey(k), view, p.iso) > near)
                .copied()
                .collect();
            near_keys.sort_unstable();
            let max = (sel.splittable.iter())
                .map(|&k| r.priority(unkey(k), view, p.iso))
                .fold(0.0, f64::max);
            (near_keys, max)
        };
        let (want_a, max_a) = want(&sel, &a);
        assert!(!want_a.is_empty(), "some frontier diamond is near τ");
        let mut got = Vec::new();
        let max = sel.for_each_prefetch(&r, &a, &p, near, |v| got.push(key(v)));
        got.sort_unstable();
        assert_eq!(got, want_a);
        assert_eq!(max, max_a);
        // Again for the same view: nothing new, the same maximum.
        let mut again = Vec::new();
        let max = sel.for_each_prefetch(&r, &a, &p, near, |v| again.push(key(v)));
        assert!(again.is_empty(), "{} handed out twice", again.len());
        assert_eq!(max, max_a);
        // Another view: only the near diamonds not handed out before.
        sel.update(&r, &b, &p);
        let (want_b, max_b) = want(&sel, &b);
        let mut got = Vec::new();
        let max = sel.for_each_prefetch(&r, &b, &p, near, |v| got.push(key(v)));
        assert_eq!(max, max_b);
        got.sort_unstable();
        for k in &got {
            assert!(want_b.binary_search(k).is_ok(), "{k} is not near");
        }
        let fresh: Vec<u64> = (want_b.iter())
            .filter(|k| got.binary_search(k).is_err())
            .copied()
            .collect();
        // Those not handed out now were handed out for the first view and
        // stayed on the frontier.
        for k in &fresh {
            assert!(want_a.binary_search(k).is_ok(), "{k} was never handed out");
        }
    }
}
