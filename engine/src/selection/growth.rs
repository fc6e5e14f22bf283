//! The selection from the coarsest mesh grown level by level and in
//! parallel (DESIGN §5): what the sequential split loop selects when
//! nothing stops it, for bounds that may be asked in any order.

use super::{DiamondBounds, Refinement, Selection, SelectionParams, SelectionStats};
use crate::camera::ViewParams;
use crate::diamond::{children_of, first_parent_key, key, parents_of, tet_count_of, unkey, Point};
use crate::prefetch::looking_ahead;
use crate::wavelet::lattice::Lattice;
use rayon::iter::Either;

/// Diamonds of a wave listed at once, their children opened then tested.
const WAVE_PIECE: usize = 256;

impl Selection {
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
    /// The largest projected error of the diamonds left splittable comes
    /// from the same tests ([`Selection::last_frontier_error`]); the
    /// frontier entries are left to the next update, which derives them
    /// when it finds none (and after a new isovalue would derive them
    /// again), so a first frame does not wait for them.
    pub(super) fn grow_from_coarsest<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) {
        use rayon::prelude::*;
        debug_assert!(self.split_count == 0 && self.mergeable.is_empty());
        let lattice = r.lattice;
        let test = |c: Point| r.wants_split_and_priority(c, view, p);
        let (mut wave, roots_left): (Vec<u64>, Vec<f64>) = self
            .splittable
            .par_iter()
            .partition_map(|&k| match test(unkey(k)) {
                (true, _) => Either::Left(k),
                (false, error) => Either::Right(error),
            });
        let mut max_error = roots_left.into_iter().fold(0.0, f64::max);
        let mut selected: Vec<u64> = Vec::new();
        // The children a wave opens but does not split: the splittable
        // diamonds (every parent of a child is in the child's parents' wave,
        // so whether it opens is known when that wave is marked).
        let mut splittable: Vec<u64> = Vec::new();
        while !wave.is_empty() {
            for &k in &wave {
                let (w, m) = self.bit(unkey(k));
                self.split_bits[w] |= m;
            }
            let this = &*self;
            // Each piece of the wave lists the children it opens, then
            // tests them asking for the bounds a few children ahead (the
            // tests wait on little else).
            let (next, open): (Vec<u64>, Vec<(u64, f64)>) = wave
                .par_chunks(WAVE_PIECE)
                .flat_map_iter(|piece| {
                    let opened: Vec<Point> = (piece.iter())
                        .flat_map(|&k| {
                            children_of(lattice, unkey(k))
                                .into_iter()
                                .filter(move |&c| this.opened_by(lattice, c, k))
                        })
                        .collect();
                    looking_ahead(opened, |c| r.meta.prefetch(lattice, c))
                })
                .partition_map(|c| match test(c) {
                    (true, _) => Either::Left(key(c)),
                    (false, error) => Either::Right((key(c), error)),
                });
            selected.append(&mut wave);
            for (k, error) in open {
                splittable.push(k);
                max_error = max_error.max(error);
            }
            wave = next;
        }
        // The leaf tetrahedra and mergeable diamonds of the selection.
        let this = &*self;
        let (tets, mergeable) = selected
            .par_iter()
            .map(|&k| {
                let v = unkey(k);
                let leaf = children_of(lattice, v).iter().all(|&c| !this.is_split(c));
                (tet_count_of(lattice, v), leaf.then_some(k))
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
        self.split_count += selected.len();
        self.frontier_error = max_error;
    }

    /// Whether every parent of `c` is split and `k` is the first of them
    /// (smallest key): the growth meets each child once, from that parent,
    /// so its waves and frontier lists hold no duplicates. The key test
    /// goes first: it turns down the other parents' visits without reading
    /// the split bits.
    #[inline]
    fn opened_by(&self, lattice: &Lattice, c: Point, k: u64) -> bool {
        first_parent_key(lattice, c) == Some(k)
            && parents_of(lattice, c).iter().all(|&q| self.is_split(q))
    }
}

/// Adds a selected diamond's figures (or another part's) to a part of the
/// growth's: leaf tetrahedra, mergeable keys.
fn gather(
    (tets, mut mergeable): (usize, Vec<u64>),
    (more, leaves): (usize, impl IntoIterator<Item = u64>),
) -> (usize, Vec<u64>) {
    mergeable.extend(leaves);
    (tets + more, mergeable)
}

#[cfg(test)]
mod tests {
    use super::super::*;
    use crate::camera::{Camera, View};
    use crate::diamond::bounds::DiamondMeta;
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
                    assert_eq!(a.split_count, b.split_count, "{what}");
                    assert_eq!(a.split_count, a.changed.len(), "{what}");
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
                    assert_eq!(c.split_bits, a.split_bits, "{what}");
                    assert_eq!(c.split_count, a.split_count, "{what}");
                    assert_eq!(c.leaf_tets, a.leaf_tets, "{what}");
                    let fits = SelectionParams {
                        budget: Some(a.leaf_tets),
                        ..p
                    };
                    let mut sd = SelectionStats::default();
                    let d = Selection::from_scratch_over(&r, &view, &fits, &mut sd);
                    assert_eq!(d.split_bits, a.split_bits, "{what}");
                    assert_eq!(d.split_count, a.split_count, "{what}");
                    assert!(!sd.budget_hit, "{what}");
                    compared += usize::from(a.split_count > 0);
                }
            }
            assert!(compared >= 6, "{kind}: too few non-trivial selections");
        }
    }
}
