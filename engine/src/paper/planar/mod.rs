//! The 2D scheme (the paper's Sections 3, 5 and 6): √2 subdivision of a
//! `(m·2^K+1)²` grid, its bilinear B-spline lifting, the √2-subdivision
//! wavelets the paper compares them with, and the triangle bintree that
//! gives crack-free adaptive height-field meshes.
//!
//! The hierarchy is DESIGN §1 with `n = 2`: a point `p` has
//! `t = min tz(p_i)`; `t ≥ K` makes it a coarsest (level-0) point, otherwise
//! it belongs to octave `o = t` with odd axes `A` and `c = |A| ∈ {1, 2}`:
//! `c = 2` face centres are inserted first in an octave (the centroids of
//! the axis-aligned stride-`2h` quads), `c = 1` edge midpoints second (the
//! centroids of the 45°-turned quads). Level `ℓ = 2(K−1−o) + (3−c)`, levels
//! `0 … 2K`, each level doubling the vertex count (a downsampling ratio of
//! `2^{2K}` at level 0).
//!
//! Shared with the 3D engine rather than copied (the concepts are the same in
//! any dimension, so the helpers are generic over it):
//! - the trailing-zero classification [`lattice::vertex_class`] (const
//!   generic `N`),
//! - the split-edge rule [`lattice::split_edge_of`] (const generic `N`),
//! - whole-sample mirror padding and the mirror rule at the box boundary
//!   ([`lattice::mirror_index`], [`lattice::mirror_signed`]),
//! - the octave rule `N_i = m_i·2^K + 1` and `K ≤` [`lattice::MAX_OCTAVES`].
//!
//! The 3D lifting's loops are not touched: the 2D transform is small
//! (height fields) and written plainly in [`lifting`].
//!
//! - [`lifting`]: the bilinear B-spline lifting (masks (7)–(10)), in place.
//! - [`subdivision`]: the √2-subdivision wavelets with averaging weight `α`.
//! - [`bintree`]: triangles, diamonds, nested errors, conforming selection.
//! - [`height_field`]: adaptive and uniform height-field meshes.

pub mod bintree;
pub mod height_field;
pub mod lifting;
pub mod subdivision;

use crate::error::{Error, Result};
use crate::wavelet::lattice::{self, mirror_index, Grid};

/// The padded 2D grid of a height field with a chosen number of octaves
/// (`dims`, `roots`, `padded` over `[x, y]`; root cells are squares).
pub type PlanarGrid = Grid<2>;

/// The two kinds of vertex an octave inserts, in decoding order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PlanarStep {
    /// Face centres (`c = 2`), the centroids of the axis-aligned quads.
    Face,
    /// Edge midpoints (`c = 1`), the centroids of the turned quads.
    Edge,
}

impl PlanarGrid {
    /// The grid of `dims` with `octaves` octaves (1 ≤ K ≤ MAX_OCTAVES).
    pub fn new(dims: [usize; 2], octaves: u32) -> Result<Self> {
        let grid = Grid::padded_to_roots(dims, octaves, "triangles")?;
        grid.padded[0]
            .checked_mul(grid.padded[1])
            .filter(|&n| n <= isize::MAX as usize / 4)
            .ok_or_else(|| Error::invalid(format!("dims {}x{}: too large", dims[0], dims[1])))?;
        Ok(grid)
    }

    /// The index of padded point `(x, y)` given as signed coordinates, a
    /// point outside the padded box replaced by its mirror image inside
    /// (DESIGN §2: a missing neighbour equals its mirror image).
    #[inline]
    pub fn mirrored_index(&self, x: i64, y: i64) -> usize {
        let mx = lattice::mirror_signed(x, self.padded[0]);
        let my = lattice::mirror_signed(y, self.padded[1]);
        mx + self.padded[0] * my
    }

    /// The octave and step that insert the vertices of level `level ≥ 1`.
    pub fn level_step(&self, level: u32) -> (u32, PlanarStep) {
        debug_assert!(level >= 1 && level <= self.finest_level());
        let k = level - 1;
        let step = if k.is_multiple_of(2) {
            PlanarStep::Face
        } else {
            PlanarStep::Edge
        };
        (self.octaves - 1 - k / 2, step)
    }

    /// The level at which `octave`'s `step` inserts its vertices.
    pub fn level_of_step(&self, octave: u32, step: PlanarStep) -> u32 {
        let c = match step {
            PlanarStep::Face => 2,
            PlanarStep::Edge => 1,
        };
        2 * (self.octaves - 1 - octave) + 3 - c
    }

    /// Calls `f(x, y)` for every padded point of `octave`'s `step`: face
    /// centres have both coordinates odd multiples of `h`, edge midpoints one.
    pub fn for_each_of_step(&self, octave: u32, step: PlanarStep, mut f: impl FnMut(u32, u32)) {
        let h = 1u32 << octave;
        let [px, py] = self.padded.map(|n| n as u32);
        let odd = |start: u32, n: u32| (start..n).step_by(2 * h as usize);
        match step {
            PlanarStep::Face => {
                for y in odd(h, py) {
                    for x in odd(h, px) {
                        f(x, y);
                    }
                }
            }
            PlanarStep::Edge => {
                // x odd, y even; then x even, y odd.
                for y in odd(0, py) {
                    for x in odd(h, px) {
                        f(x, y);
                    }
                }
                for y in odd(h, py) {
                    for x in odd(0, px) {
                        f(x, y);
                    }
                }
            }
        }
    }

    /// Calls `f(x, y)` for every corner of `octave` (the stride-`2h` points).
    pub fn for_each_corner(&self, octave: u32, mut f: impl FnMut(u32, u32)) {
        let s = 2usize << octave;
        for y in (0..self.padded[1]).step_by(s) {
            for x in (0..self.padded[0]).step_by(s) {
                f(x as u32, y as u32);
            }
        }
    }
}

/// The mirror-padded copy of `data` (`dims[0]·dims[1]` samples, x fastest).
pub fn pad(grid: &PlanarGrid, data: &[f64]) -> Vec<f64> {
    let [nx, ny] = grid.dims;
    let [px, py] = grid.padded;
    let mut out = Vec::with_capacity(px * py);
    for y in 0..py {
        let row = &data[nx * mirror_index(y, ny)..][..nx];
        out.extend((0..px).map(|x| row[mirror_index(x, nx)]));
    }
    out
}

/// The original-size part of a padded array.
pub fn unpad(grid: &PlanarGrid, padded: &[f64]) -> Vec<f64> {
    let [nx, ny] = grid.dims;
    let px = grid.padded[0];
    (0..ny)
        .flat_map(|y| padded[px * y..][..nx].iter().copied())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_follow_the_formula_and_double_the_vertices() {
        let g = PlanarGrid::new([17, 9], 3).unwrap();
        assert_eq!(g.padded, [17, 9]);
        assert_eq!(g.level_of([0, 8]), 0);
        assert_eq!(g.level_of([4, 4]), 1); // octave 2 face centre
        assert_eq!(g.level_of([4, 0]), 2); // octave 2 edge midpoint
        assert_eq!(g.level_of([1, 3]), 5);
        assert_eq!(g.level_of([2, 1]), 6);
        let mut counts = [0usize; 7];
        for y in 0..9 {
            for x in 0..17 {
                counts[g.level_of([x, y]) as usize] += 1;
            }
        }
        for level in 1..=6 {
            let (o, step) = g.level_step(level);
            assert_eq!(g.level_of_step(o, step), level);
            let mut n = 0;
            g.for_each_of_step(o, step, |x, y| {
                assert_eq!(g.level_of([x, y]), level);
                n += 1;
            });
            assert_eq!(n, counts[level as usize], "level {level}");
        }
        assert_eq!(counts.iter().sum::<usize>(), 17 * 9);
    }
}
