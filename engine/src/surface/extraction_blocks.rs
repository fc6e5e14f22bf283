//! The pieces the adaptive extraction keeps from frame to frame.
//!
//! A *block* is a node of the bintree (the fixed bisection tree below each
//! root tetrahedron) at depth at most `D`: a node at depth `D` holds every
//! leaf below it, and a leaf above depth `D` is a block of its own. Block
//! ids number the nodes of each root's complete tree to depth `D` in heap
//! order (root 1, children `2h` and `2h + 1`, the first child of
//! [`bisect`] even). `D` follows the volume: three bisections halve a
//! side, and `D = 3(K − 2)` gives blocks of a quarter of a 16-voxel side
//! whatever `K`, capped so that a volume has at most 2¹⁸ ids (3 on MNI's
//! 2340 root cubes, 14 on a single root cube; see `MAX_IDS`). A frame
//! re-marches only the blocks a split or merge can have changed and
//! replaces their surfaces in the [`crate::surface::live_mesh`].
//!
//! Which blocks a change touches: splitting or merging the diamond `d`
//! centred at `c` alters leaves only inside `d` and display levels (hence
//! vertex values) only at its points (`c` and its vertices).
//! - A leaf with a point whose level changed as a vertex lies in a current
//!   block that contains that point.
//! - When `d` is finer than the blocks (its tetrahedra are at least `D`
//!   bisections below the roots), each of its tetrahedra lies in a depth-`D`
//!   block, which then contains `c` (on the tetrahedron's split edge).
//! - When `d` is coarser, the blocks that appear or vanish are `d`'s
//!   tetrahedra (leaves before a split, after a merge) and their children
//!   (the leaves after a split, before a merge: a merged diamond has no
//!   split child): their ids `h`, `2h`, `2h + 1`.
//!
//! So a frame re-marches the current blocks holding a point whose level
//! changed or the centre of a fine change, and the ids of coarse changes'
//! tetrahedra and their children; an id that is no block now (its node does
//! not exist, or is split above depth `D`) loses its surface.

use crate::diamond::tetrahedra::longest_edge;
use crate::diamond::{bisect, signed_volume6, try_split_vertex, Point, Tet};
use crate::selection::Selection;
use crate::wavelet::lattice::Lattice;

/// Most block ids a volume may have (`D` is lowered to fit): about 10⁵
/// blocks at depth `D`. A frame that rebuilds every block (first frame,
/// new isovalue or τ) pays per block (a job, a surface, the mesh's
/// bookkeeping) on top of per leaf, while a camera step pays for the leaves
/// of the blocks it touches: fewer, larger blocks favour small camera
/// steps, more, smaller ones favour rebuilds. 2¹⁸ favours rebuilds (the
/// isovalue slider, first frames) and keeps small steps well inside a
/// 60 Hz frame (measured with `cargo bench -p tetralod-benches --bench
/// adaptive` and `--bench orbit` against 2¹⁹…2²¹).
const MAX_IDS: usize = 1 << 18;

/// Closed axis-aligned boxes on the padded lattice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LatticeBox {
    /// Lower corner, padded coordinates.
    pub(crate) lo: Point,
    /// Upper corner (inclusive), padded coordinates.
    pub(crate) hi: Point,
}

impl LatticeBox {
    /// The bounding box of a tetrahedron's four vertices.
    pub(crate) fn of_tet(t: &Tet) -> Self {
        let mut lo = t[0];
        let mut hi = t[0];
        for p in &t[1..] {
            for i in 0..3 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        LatticeBox { lo, hi }
    }

    /// The box `c ± h`, cut at 0.
    pub fn around(c: Point, h: u32) -> Self {
        LatticeBox {
            lo: c.map(|x| x.saturating_sub(h)),
            hi: c.map(|x| x + h),
        }
    }
}

/// The block ids of a volume: per root tetrahedron (6 per cube, cubes x
/// fastest, the order of [`Selection::roots`]) the heap indices of its
/// complete tree to depth `D`.
#[derive(Clone, Copy, Debug)]
pub struct BlockLayout {
    roots: [usize; 3],
    /// `D`: the depth of the deepest blocks below the roots.
    depth: u32,
    side: u32,
    /// The original box's upper corner `n − 1` (padded coordinates).
    limit: Point,
}

/// What a block id is in the current bintree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BlockNow {
    /// A node at depth `D`: the leaves below it.
    Below(Tet),
    /// A leaf above depth `D`.
    Leaf(Leaf),
    /// No node, or a split node above depth `D`: no surface.
    Gone,
}

impl BlockLayout {
    /// The layout of `lattice`: the deepest `D ≤ 3(K − 2)` whose ids fit
    /// the id budget.
    pub(crate) fn new(lattice: &Lattice) -> Self {
        let cubes = lattice.roots.iter().product::<usize>();
        let mut depth = (3 * lattice.octaves.saturating_sub(2)).min(lattice.finest_level());
        while depth > 0 && cubes * 6 * (2usize << depth) > MAX_IDS {
            depth -= 1;
        }
        BlockLayout {
            roots: lattice.roots,
            depth,
            side: 1u32 << lattice.octaves,
            limit: lattice.dims.map(|n| (n - 1) as u32),
        }
    }

    /// Root cubes of the lattice, `m_x·m_y·m_z`.
    pub(crate) fn cubes(&self) -> usize {
        self.roots[0] * self.roots[1] * self.roots[2]
    }

    /// `D`: the level of the deepest blocks.
    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// Heap indices per root (index 0 unused).
    fn per_root(&self) -> usize {
        2usize << self.depth
    }

    /// Block ids.
    pub fn id_count(&self) -> usize {
        self.cubes() * 6 * self.per_root()
    }

    /// The id of the node of heap index `heap` below root `root`.
    pub fn block_id(&self, root: usize, heap: usize) -> u32 {
        (root * self.per_root() + heap) as u32
    }

    /// Whether a region reaches beyond the original box (its surface must
    /// be clipped).
    pub fn beyond(&self, b: &LatticeBox) -> bool {
        (0..3).any(|i| b.hi[i] > self.limit[i])
    }

    /// The cubes whose closed box meets `b`.
    pub fn cubes_meeting(&self, b: &LatticeBox) -> impl Iterator<Item = usize> + '_ {
        let side = self.side as usize;
        let m = self.roots;
        let range = |i: usize| {
            // Cube k spans [k·side, (k+1)·side].
            let k0 = (b.lo[i] as usize).div_ceil(side).saturating_sub(1);
            let k1 = (b.hi[i] as usize / side).min(m[i] - 1);
            k0..=k1
        };
        let (xs, ys, zs) = (range(0), range(1), range(2));
        zs.flat_map(move |z| {
            let xs = xs.clone();
            ys.clone()
                .flat_map(move |y| xs.clone().map(move |x| x + m[0] * (y + m[1] * z)))
        })
    }

    /// What block `id` is now, found along its path from its root.
    pub fn block_now(&self, selection: &Selection, roots: &[Tet], id: u32) -> BlockNow {
        let (root, heap) = (id as usize / self.per_root(), id as usize % self.per_root());
        let depth = heap.ilog2();
        let mut t = roots[root];
        for k in (0..depth).rev() {
            match try_split_vertex(&t) {
                Some(s) if selection.is_split(s) => t = bisect(&t)[(heap >> k) & 1],
                _ => return BlockNow::Gone,
            }
        }
        if depth == self.depth {
            return BlockNow::Below(t);
        }
        match try_split_vertex(&t) {
            Some(s) if selection.is_split(s) => BlockNow::Gone,
            split => BlockNow::Leaf((t, depth, split)),
        }
    }

    /// Calls `f(id, block)` for every current block below root `root` whose
    /// nodes on the way pass `enter`.
    fn walk_root(
        &self,
        selection: &Selection,
        roots: &[Tet],
        root: usize,
        enter: impl Fn(&Tet) -> bool,
        f: &mut impl FnMut(u32, BlockNow),
    ) {
        // At most one waiting node per depth above the one walked.
        let mut stack: smallvec::SmallVec<[(Tet, u32, usize); 32]> =
            smallvec::smallvec![(roots[root], 0u32, 1usize)];
        while let Some((t, depth, heap)) = stack.pop() {
            if !enter(&t) {
                continue;
            }
            let id = self.block_id(root, heap);
            if depth == self.depth {
                f(id, BlockNow::Below(t));
                continue;
            }
            match try_split_vertex(&t) {
                Some(s) if selection.is_split(s) => {
                    let [a, c] = bisect(&t);
                    stack.push((a, depth + 1, 2 * heap));
                    stack.push((c, depth + 1, 2 * heap + 1));
                }
                split => f(id, BlockNow::Leaf((t, depth, split))),
            }
        }
    }

    /// Every current block as `(id, block)`, root by root in order (the
    /// roots walked in parallel).
    pub fn blocks(&self, selection: &Selection, roots: &[Tet]) -> Vec<(u32, BlockNow)> {
        use rayon::prelude::*;
        // Roots in groups, one list each: a root holds few blocks.
        const ROOTS: usize = 64;
        (0..roots.len().div_ceil(ROOTS))
            .into_par_iter()
            .flat_map_iter(|g| {
                let mut out = Vec::new();
                for root in g * ROOTS..((g + 1) * ROOTS).min(roots.len()) {
                    self.walk_root(selection, roots, root, |_| true, &mut |id, now| {
                        out.push((id, now))
                    });
                }
                out
            })
            .collect()
    }

    /// Calls `f(id)` for every current block that contains `x` (closed).
    pub fn blocks_containing(
        &self,
        selection: &Selection,
        roots: &[Tet],
        x: Point,
        mut f: impl FnMut(u32),
    ) {
        let mut found = |id: u32, _: BlockNow| f(id);
        for cube in self.cubes_meeting(&LatticeBox::around(x, 0)) {
            for root in 6 * cube..6 * cube + 6 {
                self.walk_root(selection, roots, root, |t| tet_contains(t, x), &mut found);
            }
        }
    }

    /// The root and heap index of the bintree tetrahedron `t` (any vertex
    /// order) if it is at most `D` bisections below its root.
    pub fn locate(&self, roots: &[Tet], t: &Tet) -> Option<(usize, usize)> {
        let holds = |n: &Tet| t.iter().all(|&p| tet_contains(n, p));
        let target = crate::diamond::sorted_tet(t);
        let b = LatticeBox::of_tet(t);
        for cube in self.cubes_meeting(&b) {
            for root in 6 * cube..6 * cube + 6 {
                if !holds(&roots[root]) {
                    continue;
                }
                let (mut n, mut heap) = (roots[root], 1usize);
                for _ in 0..=self.depth {
                    if crate::diamond::sorted_tet(&n) == target {
                        return Some((root, heap));
                    }
                    if try_split_vertex(&n).is_none() {
                        break;
                    }
                    // The child holding all of `t`'s vertices (the other
                    // shares at most a face with it).
                    let [a, c] = bisect(&n);
                    (n, heap) = if holds(&a) {
                        (a, 2 * heap)
                    } else {
                        (c, 2 * heap + 1)
                    };
                }
            }
        }
        None
    }
}

/// Whether the closed tetrahedron `t` contains `x` (exact, in integers).
pub fn tet_contains(t: &Tet, x: Point) -> bool {
    let whole = signed_volume6(t);
    (0..4).all(|i| {
        let mut u = *t;
        u[i] = x;
        let part = signed_volume6(&u);
        if whole > 0 {
            part >= 0
        } else {
            part <= 0
        }
    })
}

/// A leaf as the extraction walks it: the tetrahedron, its level (its
/// depth below the roots) and its split vertex (`None` at the finest level).
pub type Leaf = (Tet, u32, Option<Point>);

/// A tetrahedron's split: its longest edge's vertex indices and midpoint.
pub(crate) type Split = (usize, usize, Point);

/// The longest edge's vertex indices and its midpoint, when that is a
/// lattice point (one `longest_edge` for what `try_split_vertex` and
/// `bisect` compute separately).
#[inline]
pub(crate) fn split_of(t: &Tet) -> Option<Split> {
    let (a, b) = longest_edge(t);
    (0..3)
        .all(|i| (t[a][i] + t[b][i]).is_multiple_of(2))
        .then(|| (a, b, std::array::from_fn(|i| (t[a][i] + t[b][i]) / 2)))
}

/// The children of `bisect(t)` at the split vertex `m` of the edge `a`–`b`
/// (from [`split_of`]): the first replaces vertex `b`, the second vertex `a`.
#[inline]
pub(crate) fn children(t: &Tet, a: usize, b: usize, m: Point) -> (Tet, Tet) {
    let mut first = *t;
    first[b] = m;
    let mut second = *t;
    second[a] = m;
    (first, second)
}

/// [`split_of`] for a child of `bisect` that kept vertex `kept` of its
/// parent's longest edge, `others` the parent's two other vertex indices:
/// the child's longest edge joins `kept` with one of them (the bisection is
/// Maubach's, whose refinement edge never meets the new vertex nor joins the
/// two others), so two lengths decide it where [`split_of`] compares six.
#[inline]
pub(crate) fn child_split_of(t: &Tet, kept: usize, others: (usize, usize)) -> Option<Split> {
    let length = |o: usize| -> u64 {
        (0..3)
            .map(|i| {
                let d = t[kept][i].abs_diff(t[o][i]) as u64;
                d * d
            })
            .sum()
    };
    let o = if length(others.0) > length(others.1) {
        others.0
    } else {
        others.1
    };
    let (a, b) = (kept.min(o), kept.max(o));
    debug_assert_eq!((a, b), longest_edge(t), "{t:?}");
    (0..3)
        .all(|i| (t[a][i] + t[b][i]).is_multiple_of(2))
        .then(|| (a, b, std::array::from_fn(|i| (t[a][i] + t[b][i]) / 2)))
}

/// The two vertex indices of a tetrahedron other than `a` and `b`.
#[inline]
pub(crate) fn other_two(a: usize, b: usize) -> (usize, usize) {
    // Bits of {0,1,2,3} minus {a, b}: the lowest set bit, then the next.
    let rest = 0b1111u8 & !(1 << a) & !(1 << b);
    let low = rest.trailing_zeros() as usize;
    (low, (rest & (rest - 1)).trailing_zeros() as usize)
}

/// Whether the extraction marches leaf `(_, level, split)`: a leaf below
/// the finest level is split by the diamond of its longest edge, whose
/// range covers every value the leaf's vertices can show, so it is marched
/// only when that diamond `holds` the isovalue (by `holds`).
#[inline]
pub(crate) fn leaf_may_hold(
    level: u32,
    split: Option<Point>,
    finest: u32,
    holds: impl Fn(Point) -> bool,
) -> bool {
    match split {
        Some(m) if level < finest => holds(m),
        _ => true,
    }
}

/// Calls `f` with every leaf of the current selection below `t` (a node of
/// level `level`), in the order of [`Selection::for_each_leaf_below`].
pub fn for_each_leaf(selection: &Selection, t: Tet, level: u32, f: impl FnMut(&Leaf)) {
    for_each_leaf_where(selection, t, level, |_| true, f)
}

/// [`for_each_leaf`] skipping the nodes whose split vertex `descend` turns
/// down, with every leaf below them (the extraction turns down diamonds
/// whose range cannot hold the isovalue: by nesting, neither can any leaf
/// below).
pub fn for_each_leaf_where(
    selection: &Selection,
    t: Tet,
    level: u32,
    descend: impl Fn(Point) -> bool,
    mut f: impl FnMut(&Leaf),
) {
    // A split node's second child is visited next, its first waits: the
    // order of a stack of both. A waiting child keeps what derives its
    // split (the endpoint it kept, its parent's other two vertices).
    type Waiting = (Tet, u32, u8, [u8; 2]);
    let mut waiting: smallvec::SmallVec<[Waiting; 32]> = smallvec::SmallVec::new();
    let mut node = (t, level, split_of(&t));
    loop {
        let (t, level, split) = node;
        match split {
            Some((a, b, m)) if selection.is_split(m) => {
                if descend(m) {
                    let (first, second) = children(&t, a, b, m);
                    let others = other_two(a, b);
                    waiting.push((first, level + 1, a as u8, [others.0 as u8, others.1 as u8]));
                    node = (second, level + 1, child_split_of(&second, b, others));
                    continue;
                }
            }
            split => f(&(t, level, split.map(|s| s.2))),
        }
        let Some((t, level, kept, [o1, o2])) = waiting.pop() else {
            break;
        };
        node = (
            t,
            level,
            child_split_of(&t, kept as usize, (o1 as usize, o2 as usize)),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diamond::root_tetrahedra;

    /// Down whole bintrees (every node split to the finest level), the split
    /// derived from the parent's is the one `split_of` finds by comparing
    /// all six edges.
    #[test]
    fn a_childs_split_is_derived_from_its_parents() {
        for (dims, k) in [([17, 17, 17], 4), ([9, 13, 11], 3), ([33, 17, 9], 5)] {
            let lattice = Lattice::new(dims, k).unwrap();
            let mut stack: Vec<Tet> = root_tetrahedra(&lattice);
            let mut nodes = 0;
            while let Some(t) = stack.pop() {
                let Some((a, b, m)) = split_of(&t) else {
                    continue;
                };
                let (first, second) = children(&t, a, b, m);
                let others = other_two(a, b);
                assert_eq!(
                    child_split_of(&first, a, others),
                    split_of(&first),
                    "{first:?}"
                );
                assert_eq!(
                    child_split_of(&second, b, others),
                    split_of(&second),
                    "{second:?}"
                );
                let mut rest = [0, 1, 2, 3].into_iter().filter(|&i| i != a && i != b);
                assert_eq!(others, (rest.next().unwrap(), rest.next().unwrap()));
                nodes += 2;
                stack.extend([first, second]);
            }
            assert!(nodes > 6 * 1000, "{dims:?}: {nodes} nodes");
        }
    }

    #[test]
    fn block_depth_follows_the_octaves_within_the_id_cap() {
        for (dims, k, want) in [
            ([17, 17, 17], 1, 0),
            ([17, 17, 17], 2, 0),
            ([33, 33, 33], 3, 3),
            ([65, 65, 65], 4, 6),
            ([197, 233, 189], 4, 3),
            ([257, 257, 257], 8, 14),
            ([1025, 1025, 1025], 10, 14),
        ] {
            let l = Lattice::new(dims, k).unwrap();
            let layout = BlockLayout::new(&l);
            assert_eq!(layout.depth(), want, "{dims:?} K={k}");
            assert!(layout.id_count() <= MAX_IDS);
        }
    }

    #[test]
    fn blocks_containing_a_point_are_those_the_walk_finds_around_it() {
        use crate::adaptive::AdaptiveEngine;
        use crate::camera::{Camera, View};
        use crate::input::rng::SplitMix64;
        use crate::input::synthetic::{generate, Synthetic};
        use crate::selection::SelectionParams;
        // A selection refined to different depths in different places.
        let volume = generate(Synthetic::Torus, 49);
        let encoded = crate::wavelet::encoded::EncodedVolume::encode(&volume, Some(4)).unwrap();
        let params = SelectionParams {
            iso: Synthetic::Torus.default_iso(),
            tau: 1.0,
            budget: None,
        };
        let (lo, hi) = encoded.world_box();
        let mut engine = AdaptiveEngine::from_encoded(encoded, params);
        engine.update(&Camera::fit(lo, hi, View::Iso, 320, 240, 45.0));
        let (lattice, sel) = (*engine.lattice(), engine.selection());
        let layout = BlockLayout::new(&lattice);
        assert!(layout.depth() >= 3, "blocks below the roots");
        let roots = root_tetrahedra(&lattice);
        assert!(sel.split_count() > 100);
        let mut rng = SplitMix64::new(7);
        let mut all = Vec::new();
        for root in 0..roots.len() {
            layout.walk_root(sel, &roots, root, |_| true, &mut |id, b| all.push((id, b)));
        }
        // The parallel listing is the walk's, root by root, in its order.
        assert_eq!(layout.blocks(sel, &roots), all);
        // Random points, and split centres (they lie on bisecting planes).
        let centres: Vec<Point> = sel.split_diamonds().take(300).collect();
        let random =
            (0..300).map(|_| [0, 1, 2].map(|i| (rng.next_u64() % lattice.padded[i] as u64) as u32));
        for x in random.chain(centres) {
            let mut found = Vec::new();
            layout.blocks_containing(sel, &roots, x, |id| found.push(id));
            let brute: Vec<u32> = all
                .iter()
                .filter(|(_, b)| match b {
                    BlockNow::Below(t) | BlockNow::Leaf((t, _, _)) => tet_contains(t, x),
                    BlockNow::Gone => false,
                })
                .map(|&(id, _)| id)
                .collect();
            found.sort_unstable();
            let mut brute = brute;
            brute.sort_unstable();
            assert_eq!(found, brute, "point {x:?}");
        }
    }

    #[test]
    fn blocks_found_by_walk_path_and_point_agree() {
        let lattice = Lattice::new([33, 17, 17], 3).unwrap();
        let layout = BlockLayout::new(&lattice);
        let roots = root_tetrahedra(&lattice);
        let sel = Selection::new(&lattice);
        // Nothing split: every root is a leaf block.
        let all = layout.blocks(&sel, &roots);
        assert_eq!(all.len(), roots.len());
        for (id, b) in &all {
            assert_eq!(layout.block_now(&sel, &roots, *id), *b);
            let BlockNow::Leaf((t, 0, _)) = b else {
                panic!("{b:?}")
            };
            assert_eq!(
                layout.locate(&roots, t).map(|(r, h)| layout.block_id(r, h)),
                Some(*id)
            );
            // The root holds its centroid's nearest vertex.
            let mut found = Vec::new();
            layout.blocks_containing(&sel, &roots, t[0], |i| found.push(i));
            assert!(found.contains(id));
        }
        // Ids below a leaf are gone.
        assert_eq!(
            layout.block_now(&sel, &roots, layout.block_id(0, 2)),
            BlockNow::Gone
        );
    }
}
