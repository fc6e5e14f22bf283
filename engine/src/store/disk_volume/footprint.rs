//! Which coefficient chunks a diamond's split needs: the chunks the local
//! decoder reads for the values of the diamond's vertices at its level, by
//! arithmetic (no decoding). Progressive refinement splits a diamond only
//! when all of them are resident.

use crate::diamond::Point;
use crate::store::chunk_cache::ChunkKey;
use crate::store::layout::{locate_vertex, LevelIndex};
use crate::wavelet::lattice::Lattice;

/// The coefficient chunks that decoding the vertices of the diamond centred
/// at `v` at its level `ℓ` can read: for every level `L ≤ ℓ` the chunks
/// meeting the box `v ± (h_ℓ + 2·Σ_{L'=max(L,1)}^{ℓ} h_{L'} + 1)`.
///
/// Why that box: the diamond's vertices lie within `v ± h_ℓ`. The inverse
/// lifting step of level `L'` (half-stride `h_{L'}`) changes a value only
/// from values and level-`L'` details within `±2h_{L'}` (the update of a
/// corner reads details at `±h`, the prediction of an odd point reads
/// corners at `±h`), and the mirror rule at the box faces only folds points
/// back closer. So `A_ℓ(x)` depends on level-`L` coefficients within
/// `x ± 2·Σ_{L'=L}^{ℓ} h_{L'}`, which the local decoder reads and no more
/// (checked against a recording source by the tests).
pub fn coefficient_footprint(lattice: &Lattice, v: Point) -> Vec<ChunkKey> {
    let mut out = Vec::new();
    let level = lattice.level_of(v);
    let levels: Vec<LevelIndex> = (0..=level).map(|l| LevelIndex::new(lattice, l)).collect();
    footprint_into(lattice, &levels, v, level, &mut out);
    out
}

fn half_stride(lattice: &Lattice, level: u32) -> u64 {
    lattice.level_step(level).half_stride() as u64
}

pub(super) fn footprint_into(
    lattice: &Lattice,
    levels: &[LevelIndex],
    v: Point,
    level: u32,
    out: &mut Vec<ChunkKey>,
) {
    if level == 0 {
        // A level-0 vertex is no diamond; its value is its coefficient.
        let loc = locate_vertex(lattice, v);
        out.push(ChunkKey::coefficients(0, loc.chunk));
        return;
    }
    let h = half_stride(lattice, level);
    // Σ_{L'=L}^{ℓ} 2h_{L'}, accumulated from the finest level down.
    let mut reach = 0u64;
    for l in (0..=level).rev() {
        if l >= 1 {
            reach += 2 * half_stride(lattice, l);
        }
        let margin = h + reach + 1;
        let index = &levels[l as usize];
        let grid = &index.grid;
        let stride = grid.stride as u64;
        let range = |i: usize| {
            let lo = (v[i] as u64).saturating_sub(margin);
            let hi = (v[i] as u64 + margin).min(lattice.padded[i] as u64 - 1);
            // Cell index of a point: (p − offset)/stride with offset 0 or
            // half, clamped to the last cell (see `locate_vertex`).
            let cells = grid.cells[i] as u64;
            let k0 = (lo.saturating_sub(grid.half as u64) / stride).min(cells - 1);
            let k1 = (hi / stride).min(cells - 1);
            let b = grid.brick_cells as u64;
            ((k0 / b) as u32, (k1 / b) as u32)
        };
        let (x, y, z) = (range(0), range(1), range(2));
        for bz in z.0..=z.1 {
            for by in y.0..=y.1 {
                for bx in x.0..=x.1 {
                    out.push(ChunkKey::coefficients(
                        l,
                        index.chunk_of_brick([bx, by, bz]),
                    ));
                }
            }
        }
    }
}
