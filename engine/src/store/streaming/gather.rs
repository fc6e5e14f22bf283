//! Assembling a level's chunks (bricks in Morton order, DESIGN §7) from
//! z-planes: the bricks of one brick layer (the same `bz`) are filled plane
//! by plane in memory, a group of brick columns at a time when the layer
//! exceeds the budget, and handed to the `ChunkSink` group by group, so
//! the planes are read in z order.

use super::pack::ChunkSink;
use super::planes::PlaneFile;
use crate::error::Result;
use crate::store::format::{ChunkSummary, Part};
use crate::store::layout::{morton_rank, LevelGrid};
use crate::wavelet::lattice::Lattice;
use rayon::prelude::*;

/// Where a level's entries come from: the planes of some files, `BYTES`
/// bytes an entry.
pub(crate) trait EntrySource {
    fn bytes(&self) -> usize;
    /// Makes plane `z` current.
    fn load(&mut self, z: usize) -> Result<()>;
    /// The bytes of entry `i` of the current plane.
    fn put(&self, i: usize, out: &mut [u8]);
}

/// Hands the chunks of `level` (entries from `src`), section `section` of
/// the store, to `sink`; returns the chunk summaries in store order. At
/// most about `budget` bytes of bricks are held at once.
pub(crate) fn gather_level(
    lattice: &Lattice,
    level: u32,
    src: &mut (dyn EntrySource + Sync),
    sink: &mut ChunkSink,
    (section, part): (usize, Part),
    budget: usize,
) -> Result<Vec<ChunkSummary>> {
    let grid = LevelGrid::new(lattice, level);
    let [bx, by, bz] = grid.bricks;
    let bytes = src.bytes();
    let px = lattice.padded[0];
    let mut out = vec![None; grid.chunk_count()];
    // The largest brick, for sizing the column groups.
    let brick_max = grid.brick_cells.pow(3) as usize * grid.masks.len() * bytes
        + 3 * (grid.brick_cells as usize + 1).pow(2) * bytes * grid.masks.len();
    let per_column = brick_max * by as usize;
    let columns = (budget / per_column.max(1)).clamp(1, bx as usize) as u32;
    for z_brick in 0..bz {
        let mut x0 = 0;
        while x0 < bx {
            let x1 = (x0 + columns).min(bx);
            // Bricks of this group: (brick, per-mask start in the brick,
            // buffer).
            let mut bricks: Vec<([u32; 3], Vec<usize>, Vec<u8>)> = Vec::new();
            for yb in 0..by {
                for xb in x0..x1 {
                    let b = [xb, yb, z_brick];
                    let mut starts = Vec::with_capacity(grid.masks.len());
                    let mut n = 0;
                    for &m in grid.masks {
                        starts.push(n);
                        n += (0..3)
                            .map(|i| {
                                let (lo, hi) = grid.k_range(m, b[i], i);
                                (hi - lo) as usize
                            })
                            .product::<usize>();
                    }
                    bricks.push((b, starts, vec![0u8; n * bytes]));
                }
            }
            // The planes of the layer, in z order: (z, mask index, kz).
            let mut planes: Vec<(usize, usize, u32)> = Vec::new();
            for (mi, &m) in grid.masks.iter().enumerate() {
                let off = if m >> 2 & 1 == 1 { grid.half } else { 0 };
                let (lo, hi) = grid.k_range(m, z_brick, 2);
                for kz in lo..hi {
                    planes.push(((grid.stride * kz + off) as usize, mi, kz));
                }
            }
            planes.sort_unstable();
            let mut current = usize::MAX;
            for &(z, mi, kz) in &planes {
                if z != current {
                    src.load(z)?;
                    current = z;
                }
                let m = grid.masks[mi];
                let off = |i: usize| if m >> i & 1 == 1 { grid.half } else { 0 };
                // The plane's rows of every brick, bricks in parallel.
                let src: &(dyn EntrySource + Sync) = &*src;
                bricks.par_iter_mut().for_each(|(b, starts, buf)| {
                    let r = [0, 1, 2].map(|i| grid.k_range(m, b[i], i));
                    let w = [0, 1].map(|i| (r[i].1 - r[i].0) as usize);
                    let base = starts[mi] + w[0] * w[1] * (kz - r[2].0) as usize;
                    for ky in r[1].0..r[1].1 {
                        let y = (grid.stride * ky + off(1)) as usize;
                        let row = base + w[0] * (ky - r[1].0) as usize;
                        for kx in r[0].0..r[0].1 {
                            let x = (grid.stride * kx + off(0)) as usize;
                            let k = row + (kx - r[0].0) as usize;
                            src.put(x + px * y, &mut buf[k * bytes..(k + 1) * bytes]);
                        }
                    }
                });
            }
            let raw = bricks
                .into_iter()
                .map(|(b, _, buf)| (morton_rank(b, grid.bricks), buf))
                .collect();
            for (chunk, summary) in sink.put(section, part, bytes, raw)? {
                out[chunk] = Some(summary);
            }
            x0 = x1;
        }
    }
    Ok(out
        .into_iter()
        .map(|c| c.expect("every brick of the level was filled"))
        .collect())
}

/// Coefficients (f32 little endian) from one plane file.
pub(crate) struct Coefficients<'a> {
    pub file: &'a mut PlaneFile,
    pub plane: Vec<f32>,
}

impl EntrySource for Coefficients<'_> {
    fn bytes(&self) -> usize {
        4
    }
    fn load(&mut self, z: usize) -> Result<()> {
        self.plane.resize(self.file.plane_len(), 0.0);
        self.file.read(z, &mut self.plane)
    }
    fn put(&self, i: usize, out: &mut [u8]) {
        out.copy_from_slice(&self.plane[i].to_le_bytes());
    }
}
