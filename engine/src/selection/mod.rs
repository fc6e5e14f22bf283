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
//! [`crate::diamond::bounds::DiamondMeta`], or chunks of a store read on demand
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
//!
//! The parts: `bounds` ([`Bounds`], [`DiamondBounds`] and the in-memory
//! source), `predicate` ([`Refinement`]: `P(v)` and the projected error),
//! `frontier` (the frontier entries as dense lists) and `edit` (splitting
//! or merging one diamond, deriving the entries of a new selection). This
//! file holds the [`Selection`] and its entry points, which pick one of the
//! refinement algorithms, one per file:
//! - `by_frontier`: the incremental update re-checking the frontier
//!   entries, while they are valid for the source and isovalue;
//! - `by_sets`: the incremental update asking the bounds, for a new
//!   selection (both updates run the one split and merge driver of
//!   `worklist`);
//! - `growth`: from the coarsest mesh, level by level and in parallel, for
//!   bounds that answer in any order (the first update, and
//!   [`Selection::from_scratch`] when the refinement fits the budget);
//! - `priority`: from the coarsest mesh in order of error, when the budget
//!   binds (and for a from-scratch selection over bounds that must be asked
//!   in order).

use crate::camera::ViewParams;
use crate::diamond::{bisect, key, root_tetrahedra, try_split_vertex, unkey, Point, Tet};
use crate::wavelet::lattice::Lattice;
use hashbrown::HashSet;

mod bounds;
mod by_frontier;
mod by_sets;
mod edit;
mod frontier;
mod growth;
mod predicate;
mod priority;
mod worklist;

pub use bounds::{Bounds, DiamondBounds};
pub use predicate::Refinement;

use frontier::{Frontier, Tag};

/// What the selection refines for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelectionParams {
    /// The isovalue.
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
    /// Diamonds split.
    pub splits: usize,
    /// Diamonds merged.
    pub merges: usize,
    /// Split diamonds after the update.
    pub split_diamonds: usize,
    /// Leaf tetrahedra after the update.
    pub leaf_tetrahedra: usize,
    /// The budget stopped refinement: some diamond still exceeds τ.
    pub budget_hit: bool,
    /// Whether the update started from the previous selection.
    pub incremental: bool,
}

/// The current set of split diamonds and its split/merge frontiers.
#[derive(Clone, Debug, Default)]
pub struct Selection {
    /// The split diamonds, one bit per padded linear index of the centre
    /// (the leaf traversal tests every tetrahedron's split vertex: a bit
    /// test, and no hash set of a million keys to build on a first frame).
    split_bits: Vec<u64>,
    /// How many bits of `split_bits` are set.
    split_count: usize,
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

impl Selection {
    /// The coarsest selection: nothing split.
    pub fn new(lattice: &Lattice) -> Self {
        let roots = root_tetrahedra(lattice);
        Selection {
            split_count: 0,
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

    /// The word and bit of `v` in `split_bits`.
    #[inline]
    fn bit(&self, v: Point) -> (usize, u64) {
        let i = v[0] as usize + self.padded[0] * (v[1] as usize + self.padded[1] * v[2] as usize);
        (i / 64, 1u64 << (i % 64))
    }

    /// Whether the diamond centred at `v` is split.
    #[inline]
    pub(crate) fn is_split(&self, v: Point) -> bool {
        let (w, m) = self.bit(v);
        self.split_bits[w] & m != 0
    }

    /// The number of leaf tetrahedra.
    pub fn leaf_count(&self) -> usize {
        self.leaf_tets
    }

    /// The split diamonds' centres, in key order (z, then y, then x).
    pub fn split_diamonds(&self) -> impl Iterator<Item = Point> + '_ {
        points_of_bits(&self.split_bits, 0, self.padded)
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
    pub(crate) fn update_over<M: DiamondBounds + Sync + ?Sized>(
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
        if self.frontier.tag != Some(tag) && self.split_count > 0 {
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
            if self.split_count == 0 && r.meta.answers_in_any_order() {
                // (The growth leaves the entries to the next update.)
                self.grow_from_coarsest(r, view, p, &mut stats);
            } else {
                self.update_by_sets(r, view, p, &mut stats);
                self.derive_frontier(r, view, p);
            }
        }
        if let Some(budget) = p.budget {
            if self.leaf_tets > budget {
                let prev = self.split_count;
                // The unbudgeted refinement exceeds the budget: refine in
                // order of error.
                *self = Selection::by_priority(r, view, p, &mut stats);
                stats.incremental = false;
                stats.splits = self.split_count;
                stats.merges = prev;
            }
        }
        stats.split_diamonds = self.split_count;
        stats.leaf_tetrahedra = self.leaf_tets;
        stats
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
    /// ([`Selection::grow_from_coarsest`]) selects the same diamonds, about
    /// three times faster. The priority loop runs when the budget binds, and
    /// over bounds that must be asked in order.
    pub(crate) fn from_scratch_over<M: DiamondBounds + Sync + ?Sized>(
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
            Some((s, grown)) if p.budget.is_none_or(|b| s.leaf_tets <= b) => {
                stats.splits += grown.splits;
                s
            }
            _ => Self::by_priority(r, view, p, stats),
        };
        stats.split_diamonds = s.split_count;
        stats.leaf_tetrahedra = s.leaf_tets;
        s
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
    pub(crate) fn take_changes(&mut self) -> Vec<Point> {
        std::mem::take(&mut self.changed)
    }

    /// How many diamonds are split.
    pub fn split_count(&self) -> usize {
        self.split_count
    }

    /// [`Selection::split_diamonds`] collected, the bits read in parallel.
    pub fn split_points_in_order(&self) -> Vec<Point> {
        use rayon::prelude::*;
        const WORDS: usize = 1024;
        (self.split_bits.par_chunks(WORDS).enumerate())
            .flat_map_iter(|(c, words)| points_of_bits(words, c * WORDS, self.padded))
            .collect()
    }

    /// The split diamonds' keys, sorted (for comparisons in tests).
    pub fn sorted_keys(&self) -> Vec<u64> {
        self.split_diamonds().map(key).collect()
    }

    /// The unsplit diamonds whose parents are all split (the candidates of
    /// the next splits).
    pub fn splittable_keys(&self) -> &HashSet<u64> {
        &self.splittable
    }

    /// Drops the bounds the frontier entries hold, so the next update
    /// derives them again (asking a disk source anew): after a frame whose
    /// reads failed, whose neutral answers the entries may have kept.
    pub(crate) fn forget_bounds(&mut self) {
        self.frontier = Frontier::default();
    }

    /// The largest projected error (pixels, [`Refinement::priority`]) of
    /// the splittable diamonds, calling `f` with those whose error exceeds
    /// `near`: each once while it stays on the frontier, when the frontier
    /// entries are kept for `r` and `p.iso` (bounds from disk learned on the
    /// way, as in an update), else every time. The chunks a split needs
    /// stay asked for (or resident) once asked for, so asking again every
    /// frame would only cost time.
    pub(crate) fn for_each_prefetch<M: DiamondBounds + ?Sized>(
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
    pub(crate) fn max_frontier_error_over<M: DiamondBounds + ?Sized>(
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

/// The points whose bits are set in `words` (word `first` of a set of one
/// bit per padded linear index, grid `padded`), in index order.
fn points_of_bits(
    words: &[u64],
    first: usize,
    [px, py, _]: [usize; 3],
) -> impl Iterator<Item = Point> + '_ {
    (words.iter().enumerate()).flat_map(move |(j, &word)| {
        BitsOf(word).map(move |b| {
            let i = (first + j) * 64 + b as usize;
            [i % px, i / px % py, i / (px * py)].map(|c| c as u32)
        })
    })
}

/// The set bits of a word, lowest first.
struct BitsOf(u64);

impl Iterator for BitsOf {
    type Item = u32;

    #[inline]
    fn next(&mut self) -> Option<u32> {
        (self.0 != 0).then(|| {
            let b = self.0.trailing_zeros();
            self.0 &= self.0 - 1;
            b
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, View};
    use crate::diamond::bounds::DiamondMeta;
    use crate::input::synthetic::{generate, Synthetic};
    use crate::EncodedVolume;

    /// A synthetic field encoded with K = 3, its bounds, and the
    /// selection parameters of its default isovalue at `tau`.
    fn fixture(
        kind: Synthetic,
        size: usize,
        tau: f64,
    ) -> (EncodedVolume, DiamondMeta, SelectionParams) {
        let encoded = EncodedVolume::encode(&generate(kind, size), Some(3)).unwrap();
        let meta = DiamondMeta::compute(&encoded);
        let p = SelectionParams {
            iso: kind.default_iso(),
            tau,
            budget: None,
        };
        (encoded, meta, p)
    }

    /// Both listings of the split centres (parallel and sequential) are
    /// the points a brute-force test of every padded point finds split, in
    /// key order, and as many as the count, after growth from scratch and
    /// after updates that split and merge (on a padded grid whose rows are
    /// no multiple of 64 bits).
    #[test]
    fn split_points_are_listed_in_key_order() {
        let (encoded, meta, p) = fixture(Synthetic::MarschnerLobb, 27, 0.5);
        let r = Refinement::of(&encoded, &meta);
        let (lo, hi) = encoded.world_box();
        let fitted = Camera::fit(lo, hi, View::Iso, 800, 600, 45.0);
        let mut close = fitted;
        close.eye = std::array::from_fn(|i| 0.4 * fitted.eye[i] + 0.6 * fitted.target[i]);
        let mut stats = SelectionStats::default();
        let mut sel = Selection::from_scratch_over(&r, &fitted.view_params(), &p, &mut stats);
        let [px, py, pz] = encoded.lattice.padded.map(|n| n as u32);
        let check = |sel: &Selection, what: &str| {
            // Brute force: every padded point, in key order, asked alone.
            let want: Vec<Point> = (0..pz)
                .flat_map(|z| (0..py).flat_map(move |y| (0..px).map(move |x| [x, y, z])))
                .filter(|&p| sel.is_split(p))
                .collect();
            assert!(want.len() > 100, "{what}: {} split", want.len());
            assert_eq!(want.len(), sel.split_count(), "{what}");
            assert_eq!(sel.split_points_in_order(), want, "{what}");
            assert_eq!(sel.split_diamonds().collect::<Vec<_>>(), want, "{what}");
        };
        check(&sel, "from scratch");
        for (view, what) in [(close, "closer"), (fitted, "back")] {
            let s = sel.update(&r, &view.view_params(), &p);
            assert!(s.splits + s.merges > 0, "{what}: nothing changed");
            check(&sel, what);
        }
    }

    /// The prefetch pass hands each near frontier diamond out once while
    /// it stays on the frontier, and gives the frontier's largest error.
    #[test]
    fn prefetch_hands_out_each_near_diamond_once() {
        let (encoded, meta, p) = fixture(Synthetic::Torus, 33, 2.0);
        let r = Refinement::of(&encoded, &meta);
        let (lo, hi) = encoded.world_box();
        let near = p.tau / 2.0;
        let (a, b) = (
            Camera::fit(lo, hi, View::Iso, 800, 600, 45.0).view_params(),
            Camera::fit(lo, hi, View::Front, 800, 600, 45.0).view_params(),
        );
        let mut sel = Selection::new(r.lattice);
        sel.update(&r, &a, &p);
        // A growth over pure bounds leaves the frontier entries (which
        // remember what was handed out) to the next update: this one.
        assert_eq!(sel.update(&r, &a, &p).splits, 0);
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
