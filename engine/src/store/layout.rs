//! The order of vertices in a store (DESIGN §7).
//!
//! Levels follow each other coarsest first: level 0 (the stride-`2^K` grid of
//! coarsest approximations), then levels `1 ..= 3K`, each level's
//! coefficients together. Inside a level the vertices are grouped in chunks
//! of nearby vertices:
//!
//! - Level `ℓ ≥ 1` of octave `o` (`h = 2^o`) has cells of stride `2h`. Its
//!   vertices form one sub-lattice per odd-axis mask `A` of the level's step
//!   (1 for cube centres, 3 for face centres or edge midpoints, in the order
//!   of [`Step::masks`]): `p = 2h·k + h·[i ∈ A]`. Level 0 is the single
//!   sub-lattice `p = 2^K·k` with cell stride `2^K`.
//! - A chunk is a brick of `B×B×B` cell indices `k` (`B` a power of two per
//!   level, see [`brick_cells`]); the bricks of a level are ordered by the
//!   Morton (Z-order) code of their brick coordinates, x in the lowest bit.
//! - Inside a brick: for each mask in order, the vertices with `k` in the
//!   brick, x fastest, then y, then z.
//! - On an even axis (`i ∉ A`) a sub-lattice has one point more than there
//!   are cells (`k_i = cells_i`, the upper boundary where `p_i = N_i − 1`);
//!   such a point belongs to the brick of the last cell, `k_i = cells_i − 1`.
//!
//! Everything is arithmetic: [`locate_vertex`] finds a vertex's level, chunk
//! and position inside the chunk without any table or search.

use crate::wavelet::lattice::{Lattice, Step, VertexClass};

/// A chunk should hold at least this many vertices (when the level is large
/// enough); with 16³ cells a chunk holds 4096 (one mask) or 12288 (three
/// masks) vertices.
pub const MIN_CHUNK_VERTICES: usize = 4096;

/// One chunk of a level: a brick of cell indices and its vertex count.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ChunkInfo {
    /// The level the chunk belongs to.
    pub level: u32,
    /// Brick coordinates (cell index `k` divided by the brick size).
    pub brick: [u32; 3],
    /// Vertices in the chunk (all masks, boundary points included).
    pub vertex_count: usize,
}

/// Where a vertex lives in the store.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct VertexLocation {
    /// The vertex's level.
    pub level: u32,
    /// Index of the chunk within its level (store order).
    pub chunk: usize,
    /// Position of the vertex inside the chunk (store order).
    pub index: usize,
}

/// The sub-lattice geometry of one level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LevelGrid {
    /// The level this grid describes.
    pub(crate) level: u32,
    /// Cell stride: `2h` for level `ℓ ≥ 1`, `2^K` for level 0.
    pub stride: u32,
    /// Offset of the odd axes: `h` for level `ℓ ≥ 1`, 0 for level 0.
    pub half: u32,
    /// The odd-axis masks of the level's sub-lattices, in store order.
    pub masks: &'static [u8],
    /// Cells per axis: `(N_i − 1) / stride` (at least 1).
    pub cells: [u32; 3],
    /// `B`: cells per brick edge.
    pub brick_cells: u32,
    /// Bricks per axis: `ceil(cells_i / B)`.
    pub bricks: [u32; 3],
    /// `log2(stride)` and `log2(B)` (both powers of two): locating a vertex
    /// shifts instead of dividing, once per coefficient a frame reads.
    stride_shift: u32,
    brick_shift: u32,
}

/// `B` for a level whose cells hold `masks` vertices each: the smallest
/// power of two with `B³·masks ≥ MIN_CHUNK_VERTICES` (16 for every level of
/// format version 1).
pub fn brick_cells_for(masks: usize) -> u32 {
    let mut b = 1u32;
    while (b as usize).pow(3) * masks < MIN_CHUNK_VERTICES {
        b *= 2;
    }
    b
}

/// `B` of `level`.
pub fn brick_cells(lattice: &Lattice, level: u32) -> u32 {
    LevelGrid::new(lattice, level).brick_cells
}

impl LevelGrid {
    /// The geometry of `level` (`0 ..= 3K`).
    pub fn new(lattice: &Lattice, level: u32) -> Self {
        assert!(
            level <= lattice.finest_level(),
            "level {level} beyond the finest level {}",
            lattice.finest_level()
        );
        let (stride, half, masks): (u32, u32, &'static [u8]) = if level == 0 {
            (1 << lattice.octaves, 0, &[0])
        } else {
            let ls = lattice.level_step(level);
            let h = ls.half_stride();
            (2 * h, h, ls.step.masks())
        };
        let cells = lattice.padded.map(|n| ((n - 1) / stride as usize) as u32);
        let brick_cells = brick_cells_for(masks.len());
        let bricks = cells.map(|c| c.div_ceil(brick_cells));
        debug_assert!(stride.is_power_of_two() && brick_cells.is_power_of_two());
        LevelGrid {
            level,
            stride,
            half,
            masks,
            cells,
            brick_cells,
            bricks,
            stride_shift: stride.trailing_zeros(),
            brick_shift: brick_cells.trailing_zeros(),
        }
    }

    /// Number of chunks (bricks) of the level.
    pub fn chunk_count(&self) -> usize {
        self.bricks.iter().map(|&b| b as usize).product()
    }

    /// The cell indices `lo..hi` of sub-lattice `mask` along `axis` inside
    /// brick coordinate `b`.
    #[inline]
    pub fn k_range(&self, mask: u8, b: u32, axis: usize) -> (u32, u32) {
        let lo = b * self.brick_cells;
        let mut hi = (lo + self.brick_cells).min(self.cells[axis]);
        if mask & (1 << axis) == 0 && b + 1 == self.bricks[axis] {
            hi = self.cells[axis] + 1;
        }
        (lo, hi)
    }

    fn mask_count(&self, mask: u8, brick: [u32; 3]) -> usize {
        (0..3)
            .map(|i| {
                let (lo, hi) = self.k_range(mask, brick[i], i);
                (hi - lo) as usize
            })
            .product()
    }

    /// Number of vertices of the chunk at `brick`.
    pub fn brick_vertex_count(&self, brick: [u32; 3]) -> usize {
        self.masks.iter().map(|&m| self.mask_count(m, brick)).sum()
    }

    /// Calls `f` with the padded coordinates of the chunk's vertices, in
    /// store order.
    #[inline]
    pub fn for_each_vertex(&self, brick: [u32; 3], mut f: impl FnMut([u32; 3])) {
        for &mask in self.masks {
            let off = [0, 1, 2].map(|i| if mask & (1 << i) != 0 { self.half } else { 0 });
            let r = [0, 1, 2].map(|i| self.k_range(mask, brick[i], i));
            for kz in r[2].0..r[2].1 {
                let z = self.stride * kz + off[2];
                for ky in r[1].0..r[1].1 {
                    let y = self.stride * ky + off[1];
                    for kx in r[0].0..r[0].1 {
                        f([self.stride * kx + off[0], y, z]);
                    }
                }
            }
        }
    }

    /// Calls `f` with the padded linear indices of the chunk's vertices, in
    /// store order.
    #[inline]
    pub fn for_each_index(&self, lattice: &Lattice, brick: [u32; 3], mut f: impl FnMut(usize)) {
        let [px, py, _] = lattice.padded;
        let stride = self.stride as usize;
        for &mask in self.masks {
            let off = [0, 1, 2].map(|i| {
                if mask & (1 << i) != 0 {
                    self.half as usize
                } else {
                    0
                }
            });
            let r = [0, 1, 2].map(|i| self.k_range(mask, brick[i], i));
            for kz in r[2].0..r[2].1 {
                let z = stride * kz as usize + off[2];
                for ky in r[1].0..r[1].1 {
                    let y = stride * ky as usize + off[1];
                    let row = px * (y + py * z) + off[0];
                    for kx in r[0].0..r[0].1 {
                        f(row + stride * kx as usize);
                    }
                }
            }
        }
    }
}

/// The Morton code of brick coordinates: bit `j` of axis `i` at bit `3j + i`.
pub fn morton_key(b: [u32; 3]) -> u128 {
    let mut key = 0u128;
    for j in 0..32 {
        for (i, &c) in b.iter().enumerate() {
            key |= (((c >> j) & 1) as u128) << (3 * j + i);
        }
    }
    key
}

/// The number of bricks of a `n[0]×n[1]×n[2]` box whose Morton code is below
/// that of `b`: its index in Morton order. Arithmetic: the codes below `b`'s
/// form at most 7 aligned octree blocks per bit, each counted by its
/// intersection with the box.
pub fn morton_rank(b: [u32; 3], n: [u32; 3]) -> usize {
    let max = n.iter().copied().max().unwrap_or(1).max(1);
    let bits = 32 - (max - 1).leading_zeros();
    let mut rank = 0usize;
    let mut origin = [0u64; 3];
    for j in (0..bits).rev() {
        let digit = (0..3).fold(0u32, |d, i| d | (((b[i] >> j) & 1) << i));
        let side = 1u64 << j;
        for c in 0..digit {
            let count: u64 = (0..3)
                .map(|i| {
                    let o = origin[i] + (((c >> i) & 1) as u64) * side;
                    (n[i] as u64).saturating_sub(o).min(side)
                })
                .product();
            rank += count as usize;
        }
        for (i, o) in origin.iter_mut().enumerate() {
            *o += (((digit >> i) & 1) as u64) * side;
        }
    }
    rank
}

/// Every brick's [`morton_rank`] in a grid of `n` bricks, indexed by the
/// brick's linear index `x + n_x·(y + n_y·z)`: readers that locate many
/// vertices look chunks up here instead of ranking each vertex's brick.
pub fn morton_ranks(n: [u32; 3]) -> Box<[u32]> {
    let len = n.iter().map(|&c| c as usize).product::<usize>();
    let mut out = vec![0u32; len].into_boxed_slice();
    let mut rank = 0u32;
    for_each_in_morton_order(n, |b| {
        out[(b[0] + n[0] * (b[1] + n[1] * b[2])) as usize] = rank;
        rank += 1;
    });
    out
}

/// A level's grid with its brick → chunk table ([`morton_ranks`]), for
/// readers that locate many vertices: ranking a brick per lookup was 8% of
/// a first frame from disk.
#[derive(Clone, Debug)]
pub struct LevelIndex {
    /// The level's sub-lattice geometry.
    pub(crate) grid: LevelGrid,
    ranks: Box<[u32]>,
}

impl LevelIndex {
    /// The grid of `level` with its brick → chunk table.
    pub(crate) fn new(lattice: &Lattice, level: u32) -> Self {
        let grid = LevelGrid::new(lattice, level);
        let ranks = morton_ranks(grid.bricks);
        LevelIndex { grid, ranks }
    }

    /// The index of every level `0 ..= 3K`.
    pub fn all(lattice: &Lattice) -> Vec<LevelIndex> {
        (0..=lattice.finest_level())
            .map(|l| LevelIndex::new(lattice, l))
            .collect()
    }

    /// The chunk of brick `b` (its [`morton_rank`]).
    #[inline]
    pub fn chunk_of_brick(&self, b: [u32; 3]) -> usize {
        let n = self.grid.bricks;
        self.ranks[(b[0] + n[0] * (b[1] + n[1] * b[2])) as usize] as usize
    }

    /// [`locate_in_grid`] by the table.
    #[inline]
    pub fn locate(&self, p: [u32; 3], mask: u8) -> VertexLocation {
        locate_in_grid_with(&self.grid, p, mask, |b| self.chunk_of_brick(b))
    }
}

/// Calls `f` with every brick of a grid of `n` bricks in Morton order, by
/// walking the power-of-two cube around the grid and skipping the octants
/// outside it: no keys, no sort.
pub fn for_each_in_morton_order(n: [u32; 3], mut f: impl FnMut([u32; 3])) {
    if n.contains(&0) {
        return;
    }
    let side = n.iter().copied().max().unwrap_or(1).next_power_of_two();
    walk_octants([0; 3], side, n, &mut f);
}

fn walk_octants(origin: [u32; 3], side: u32, n: [u32; 3], f: &mut impl FnMut([u32; 3])) {
    if side == 1 {
        f(origin);
        return;
    }
    let half = side / 2;
    // Octant `c` has bit `i` set when it is the upper half along axis `i`:
    // the digit order of `morton_key`.
    for c in 0..8u32 {
        let o = [0, 1, 2].map(|i| origin[i] + ((c >> i) & 1) * half);
        if (0..3).all(|i| o[i] < n[i]) {
            walk_octants(o, half, n, f);
        }
    }
}

/// The chunks of `level` in store order.
pub fn level_chunks(lattice: &Lattice, level: u32) -> Vec<ChunkInfo> {
    let grid = LevelGrid::new(lattice, level);
    let mut out = Vec::with_capacity(grid.chunk_count());
    for_each_in_morton_order(grid.bricks, |brick| {
        out.push(ChunkInfo {
            level,
            brick,
            vertex_count: grid.brick_vertex_count(brick),
        })
    });
    out
}

/// Replaces `out` with the padded coordinates of `chunk`'s vertices, in
/// store order.
pub fn chunk_vertices(lattice: &Lattice, chunk: &ChunkInfo, out: &mut Vec<[u32; 3]>) {
    out.clear();
    let grid = LevelGrid::new(lattice, chunk.level);
    out.reserve(chunk.vertex_count);
    grid.for_each_vertex(chunk.brick, |p| out.push(p));
}

/// The level, chunk and in-chunk position of padded vertex `p`.
pub fn locate_vertex(lattice: &Lattice, p: [u32; 3]) -> VertexLocation {
    debug_assert!((0..3).all(|i| (p[i] as usize) < lattice.padded[i]));
    let (level, mask) = vertex_level_and_mask(lattice, p);
    locate_in_grid(&LevelGrid::new(lattice, level), p, mask)
}

/// The level of padded vertex `p` and its odd-axis mask (0 for level 0).
#[inline]
pub fn vertex_level_and_mask(lattice: &Lattice, p: [u32; 3]) -> (u32, u8) {
    match lattice.class_of(p) {
        VertexClass::Coarsest => (0, 0u8),
        VertexClass::Detail { octave, odd_axes } => {
            let step = match odd_axes.count_ones() {
                3 => Step::Volume,
                2 => Step::Face,
                _ => Step::Edge,
            };
            (lattice.level_of_step(octave, step), odd_axes)
        }
    }
}

/// [`locate_vertex`] with the grid of `p`'s level at hand (`mask` from
/// [`vertex_level_and_mask`]): readers locating many vertices keep the
/// grids instead of rebuilding one per vertex.
#[inline]
pub fn locate_in_grid(grid: &LevelGrid, p: [u32; 3], mask: u8) -> VertexLocation {
    locate_in_grid_with(grid, p, mask, |brick| morton_rank(brick, grid.bricks))
}

/// [`locate_in_grid`] with the chunk of a brick found by `rank` (a table
/// from [`morton_ranks`], or [`morton_rank`] itself).
#[inline]
pub fn locate_in_grid_with(
    grid: &LevelGrid,
    p: [u32; 3],
    mask: u8,
    rank: impl FnOnce([u32; 3]) -> usize,
) -> VertexLocation {
    let k = [0, 1, 2].map(|i| {
        let off = if mask & (1 << i) != 0 { grid.half } else { 0 };
        (p[i] - off) >> grid.stride_shift
    });
    let brick = [0, 1, 2].map(|i| k[i].min(grid.cells[i] - 1) >> grid.brick_shift);
    let chunk = rank(brick);
    let mut index = 0usize;
    for &m in grid.masks {
        if m == mask {
            let r = [0, 1, 2].map(|i| grid.k_range(m, brick[i], i));
            let w = [0, 1, 2].map(|i| (r[i].1 - r[i].0) as usize);
            index += (k[0] - r[0].0) as usize
                + w[0] * ((k[1] - r[1].0) as usize + w[1] * (k[2] - r[2].0) as usize);
            break;
        }
        index += grid.mask_count(m, brick);
    }
    VertexLocation {
        level: grid.level,
        chunk,
        index,
    }
}

/// The level of `p` and the index of its chunk within that level.
pub fn chunk_of_vertex(lattice: &Lattice, p: [u32; 3]) -> (u32, usize) {
    let loc = locate_vertex(lattice, p);
    (loc.level, loc.chunk)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_rank_matches_sorting() {
        for n in [[1, 1, 1], [3, 1, 2], [5, 7, 3], [8, 8, 8], [9, 2, 17]] {
            let mut all = Vec::new();
            for z in 0..n[2] {
                for y in 0..n[1] {
                    for x in 0..n[0] {
                        all.push([x, y, z]);
                    }
                }
            }
            all.sort_by_key(|&b| morton_key(b));
            let mut walked = Vec::new();
            for_each_in_morton_order(n, |b| walked.push(b));
            assert_eq!(walked, all, "{n:?}");
            let table = morton_ranks(n);
            for (r, &b) in all.iter().enumerate() {
                assert_eq!(morton_rank(b, n), r, "{b:?} in {n:?}");
                let linear = b[0] + n[0] * (b[1] + n[1] * b[2]);
                assert_eq!(table[linear as usize] as usize, r, "{b:?} in {n:?}");
            }
        }
    }

    #[test]
    fn brick_size_is_sixteen() {
        assert_eq!(brick_cells_for(1), 16);
        assert_eq!(brick_cells_for(3), 16);
    }
}
