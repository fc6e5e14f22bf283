//! The pieces the adaptive extraction keeps from frame to frame.
//!
//! Every root cube's six root tetrahedra are cut `D = min(BLOCK_DEPTH, 3K)`
//! times by bisection (the fixed bintree, whatever the selection), giving
//! `6 · 2^D` *block tetrahedra* per cube. A block holds the leaves
//! below its block tetrahedron (when the selection refines that deep); the
//! leaves above that depth (coarse, mostly culled regions) form the cube's
//! *coarse group*. A frame re-marches only the blocks a split or merge can
//! have changed and replaces their surfaces in the [`crate::live_mesh`].
//!
//! Which blocks a change touches: splitting or merging the diamond `d`
//! centred at `c` with half-stride `h` alters leaves only inside `d` and
//! display levels (hence vertex values) only at its points (`c` and its
//! vertices), all inside the closed box `c ± h`. A leaf with a point whose
//! level changed as a vertex lies in a block tetrahedron, or is a coarse
//! leaf, that contains that point. A leaf inside `d` lies in one of `d`'s
//! tetrahedra; when `d` is finer than the blocks (its tetrahedra are at
//! least `D` bisections below the roots) each of those lies in one block
//! tetrahedron, which then contains `c` (on the tetrahedron's split edge).
//! So a frame re-marches the blocks and coarse groups whose (closed)
//! tetrahedra contain a point whose level changed or the centre of a fine
//! change; for a coarse change, every block whose tetrahedron's bounding box
//! meets `c ± h` and the coarse group of every cube meeting it. A block
//! whose tetrahedron is no node of the current bintree (an ancestor is
//! unsplit) is empty.

use crate::diamond::{bisect, signed_volume6, try_split_vertex, Point, Tet};
use crate::lattice::Lattice;
use crate::selection::Selection;
use crate::tetrahedra::longest_edge;

/// Bisections from a root tetrahedron to a block tetrahedron (at most):
/// every 3 halve the size; 6 gives 384 blocks per root cube, of a quarter of
/// its side. (Measured on the MNI orbit: 6 re-marches fewer triangles a
/// frame than 3, whose blocks are 8 times larger.)
pub const BLOCK_DEPTH: u32 = 6;

/// Closed axis-aligned boxes on the padded lattice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LatticeBox {
    pub lo: Point,
    pub hi: Point,
}

impl LatticeBox {
    pub fn of_tet(t: &Tet) -> Self {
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

    pub fn meets(&self, o: &LatticeBox) -> bool {
        (0..3).all(|i| self.lo[i] <= o.hi[i] && o.lo[i] <= self.hi[i])
    }
}

/// Ids of the blocks: per cube (x fastest) its `6 · 2^D` blocks (root
/// tetrahedron `r`, then the bisection path, first child = bit 0), then its
/// coarse group; after all cubes, the boundary group (see
/// [`BlockLayout::boundary_id`]).
#[derive(Clone, Copy, Debug)]
pub struct BlockLayout {
    roots: [usize; 3],
    /// `D`: bisections from a root to a block tetrahedron.
    depth: u32,
    side: u32,
    /// The original box's upper corner `n − 1` (padded coordinates).
    limit: Point,
}

impl BlockLayout {
    pub fn new(lattice: &Lattice) -> Self {
        BlockLayout {
            roots: lattice.roots,
            depth: BLOCK_DEPTH.min(lattice.finest_level()),
            side: 1u32 << lattice.octaves,
            limit: lattice.dims.map(|n| (n - 1) as u32),
        }
    }

    pub fn blocks_per_cube(&self) -> usize {
        6 << self.depth
    }

    /// `D`: the level of the block tetrahedra.
    pub fn depth(&self) -> u32 {
        self.depth
    }

    pub fn cubes(&self) -> usize {
        self.roots[0] * self.roots[1] * self.roots[2]
    }

    /// Block ids, boundary group included.
    pub fn id_count(&self) -> usize {
        self.cubes() * (self.blocks_per_cube() + 1) + 1
    }

    pub fn block_id(&self, cube: usize, local: usize) -> u32 {
        (cube * (self.blocks_per_cube() + 1) + local) as u32
    }

    pub fn coarse_id(&self, cube: usize) -> u32 {
        self.block_id(cube, self.blocks_per_cube())
    }

    /// The group that collects every block reaching beyond the original
    /// box: their surfaces are joined and clipped together.
    pub fn boundary_id(&self) -> u32 {
        (self.cubes() * (self.blocks_per_cube() + 1)) as u32
    }

    pub fn cube_box(&self, cube: usize) -> LatticeBox {
        let m = self.roots;
        let lo =
            [cube % m[0], cube / m[0] % m[1], cube / (m[0] * m[1])].map(|k| k as u32 * self.side);
        LatticeBox {
            lo,
            hi: lo.map(|l| l + self.side),
        }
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

    /// Calls `f(local index, tetrahedron)` for every block tetrahedron of
    /// the cube whose bounding box meets `b`.
    pub fn blocks_meeting(&self, roots: &[Tet], b: &LatticeBox, mut f: impl FnMut(usize, &Tet)) {
        let mut stack: Vec<(Tet, u32, usize)> =
            roots.iter().enumerate().map(|(r, t)| (*t, 0, r)).collect();
        while let Some((t, depth, index)) = stack.pop() {
            if !LatticeBox::of_tet(&t).meets(b) {
                continue;
            }
            if depth == self.depth {
                f(index, &t);
                continue;
            }
            let [a, c] = bisect(&t);
            stack.push((a, depth + 1, 2 * index));
            stack.push((c, depth + 1, 2 * index + 1));
        }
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

impl BlockLayout {
    /// Calls `f(local index)` for every block tetrahedron of the cube that
    /// contains `x` (closed).
    pub fn blocks_containing(&self, roots: &[Tet], x: Point, mut f: impl FnMut(usize)) {
        let mut stack: Vec<(Tet, u32, usize)> =
            roots.iter().enumerate().map(|(r, t)| (*t, 0, r)).collect();
        while let Some((t, depth, index)) = stack.pop() {
            if !tet_contains(&t, x) {
                continue;
            }
            if depth == self.depth {
                f(index);
                continue;
            }
            let [a, c] = bisect(&t);
            stack.push((a, depth + 1, 2 * index));
            stack.push((c, depth + 1, 2 * index + 1));
        }
    }
}

impl BlockLayout {
    /// Whether a leaf of the current selection above the block depth (a
    /// leaf of the cube's coarse group) contains `x` (closed).
    pub fn coarse_leaf_contains(&self, selection: &Selection, roots: &[Tet], x: Point) -> bool {
        let mut stack: Vec<(Tet, u32)> = roots.iter().map(|t| (*t, 0)).collect();
        while let Some((t, depth)) = stack.pop() {
            if depth == self.depth || !tet_contains(&t, x) {
                continue;
            }
            match try_split_vertex(&t) {
                Some(s) if selection.is_split(s) => {
                    let [a, c] = bisect(&t);
                    stack.push((a, depth + 1));
                    stack.push((c, depth + 1));
                }
                _ => return true,
            }
        }
        false
    }

    /// The block tetrahedron of local index `local` if it is a node of the
    /// current bintree (every ancestor split), found along its path.
    pub fn block_node(&self, selection: &Selection, roots: &[Tet], local: usize) -> Option<Tet> {
        let path = local & ((1 << self.depth) - 1);
        let mut t = roots[local >> self.depth];
        for k in (0..self.depth).rev() {
            if !selection.is_split(try_split_vertex(&t)?) {
                return None;
            }
            t = bisect(&t)[(path >> k) & 1];
        }
        Some(t)
    }
}

/// A leaf as the extraction walks it: the tetrahedron, its level (its
/// depth below the roots) and its split vertex (`None` at the finest level).
pub type Leaf = (Tet, u32, Option<Point>);

/// The longest edge's vertex indices and its midpoint, when that is a
/// lattice point (one `longest_edge` for what `try_split_vertex` and
/// `bisect` compute separately).
#[inline]
fn split_of(t: &Tet) -> Option<(usize, usize, Point)> {
    let (a, b) = longest_edge(t);
    (0..3)
        .all(|i| (t[a][i] + t[b][i]).is_multiple_of(2))
        .then(|| (a, b, std::array::from_fn(|i| (t[a][i] + t[b][i]) / 2)))
}

/// Calls `f` with every leaf of the current selection below `t` (a node of
/// level `level`), in the order of [`Selection::for_each_leaf_below`].
pub fn for_each_leaf(selection: &Selection, t: Tet, level: u32, mut f: impl FnMut(&Leaf)) {
    let mut stack: smallvec::SmallVec<[(Tet, u32); 32]> = smallvec::smallvec![(t, level)];
    while let Some((t, level)) = stack.pop() {
        match split_of(&t) {
            Some((a, b, m)) if selection.is_split(m) => {
                // The children of `bisect`, pushed in the same order.
                let mut first = t;
                first[b] = m;
                let mut second = t;
                second[a] = m;
                stack.push((first, level + 1));
                stack.push((second, level + 1));
            }
            split => f(&(t, level, split.map(|s| s.2))),
        }
    }
}

/// The top of one cube's current bintree: its leaves above the block depth
/// and its block tetrahedra that are nodes.
#[derive(Default)]
pub struct CubeTop {
    pub coarse: Vec<Leaf>,
    pub blocks: Vec<(usize, Tet)>,
}

impl CubeTop {
    /// Walks the cube's six root tetrahedra down to the block depth.
    pub fn walk(layout: &BlockLayout, selection: &Selection, roots: &[Tet]) -> Self {
        let mut top = CubeTop::default();
        let mut stack: Vec<(Tet, u32, usize)> =
            roots.iter().enumerate().map(|(r, t)| (*t, 0, r)).collect();
        while let Some((t, depth, index)) = stack.pop() {
            if depth == layout.depth {
                top.blocks.push((index, t));
                continue;
            }
            let split = try_split_vertex(&t);
            if split.is_some_and(|s| selection.is_split(s)) {
                let [a, c] = bisect(&t);
                stack.push((a, depth + 1, 2 * index));
                stack.push((c, depth + 1, 2 * index + 1));
            } else {
                top.coarse.push((t, depth, split));
            }
        }
        top
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diamond::{root_tetrahedra, sorted_tet};
    use hashbrown::HashSet;

    #[test]
    fn block_tetrahedra_tile_each_cube() {
        let lattice = Lattice::new([33, 17, 17], 3).unwrap();
        let layout = BlockLayout::new(&lattice);
        let roots = root_tetrahedra(&lattice);
        let mut seen = HashSet::new();
        for cube in 0..layout.cubes() {
            let r = &roots[6 * cube..6 * cube + 6];
            let whole = layout.cube_box(cube);
            let mut volume = 0i64;
            layout.blocks_meeting(r, &whole, |i, t| {
                assert!(i < layout.blocks_per_cube());
                assert!(seen.insert((cube, i)), "block listed twice");
                assert!(whole.meets(&LatticeBox::of_tet(t)));
                volume += crate::diamond::signed_volume6(t).abs();
            });
            let s = layout.side as i64;
            assert_eq!(volume, 6 * s * s * s, "blocks fill the cube");
        }
        assert_eq!(seen.len(), layout.cubes() * layout.blocks_per_cube());
        // With nothing split every block is below a coarse leaf.
        let sel = Selection::new(&lattice);
        let top = CubeTop::walk(&layout, &sel, &roots[..6]);
        assert!(top.blocks.is_empty());
        assert_eq!(
            top.coarse
                .iter()
                .map(|l| sorted_tet(&l.0))
                .collect::<HashSet<_>>(),
            roots[..6].iter().map(sorted_tet).collect::<HashSet<_>>()
        );
    }

    #[test]
    fn the_blocks_containing_a_point_are_found_by_brute_force() {
        let lattice = Lattice::new([17, 17, 9], 3).unwrap();
        let layout = BlockLayout::new(&lattice);
        let roots = root_tetrahedra(&lattice);
        let r = &roots[..6];
        let mut all = Vec::new();
        layout.blocks_meeting(r, &layout.cube_box(0), |i, t| all.push((i, *t)));
        let mut rng = crate::rng::SplitMix64::new(3);
        for _ in 0..200 {
            let x = [rng.below(9), rng.below(9), rng.below(9)].map(|c| c as u32);
            let mut got = Vec::new();
            layout.blocks_containing(r, x, |i| got.push(i));
            got.sort_unstable();
            // Brute force: x is in the closed tetrahedron iff it is a convex
            // combination of the vertices (barycentric coordinates ≥ 0).
            let mut want: Vec<usize> = all
                .iter()
                .filter(|(_, t)| {
                    let edge = |j: usize| {
                        glam::DVec3::from(std::array::from_fn(|i| t[j][i] as f64 - t[0][i] as f64))
                    };
                    let m = glam::DMat3::from_cols(edge(1), edge(2), edge(3));
                    let b = m.inverse()
                        * glam::DVec3::from(std::array::from_fn(|i| x[i] as f64 - t[0][i] as f64));
                    let w = [1.0 - b.x - b.y - b.z, b.x, b.y, b.z];
                    w.iter().all(|&c| c >= -1e-9)
                })
                .map(|(i, _)| *i)
                .collect();
            want.sort_unstable();
            assert_eq!(got, want, "{x:?}");
            assert!(!got.is_empty(), "the blocks cover the cube");
        }
    }

    #[test]
    fn cubes_meeting_a_box_are_those_whose_closed_box_meets_it() {
        let lattice = Lattice::new([33, 25, 17], 3).unwrap();
        let layout = BlockLayout::new(&lattice);
        for b in [
            LatticeBox::around([8, 8, 8], 0),
            LatticeBox::around([4, 4, 4], 2),
            LatticeBox::around([12, 20, 4], 4),
            LatticeBox::around([0, 0, 0], 8),
        ] {
            let got: HashSet<usize> = layout.cubes_meeting(&b).collect();
            let want: HashSet<usize> = (0..layout.cubes())
                .filter(|&c| layout.cube_box(c).meets(&b))
                .collect();
            assert_eq!(got, want, "{b:?}");
        }
    }
}
