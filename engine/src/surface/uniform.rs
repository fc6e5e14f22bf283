//! Isosurfaces of uniform levels: marching tetrahedra over every
//! tetrahedron of the uniform level-`ℓ` mesh (DESIGN §3, §6) with vertex
//! values `A_ℓ`, cell by cell, in parallel slabs of cells.

use crate::diamond::tetrahedra::{CellTemplates, UniformTiling};
use crate::mesh::Mesh;
use crate::surface::cell_surface::{Cell, CellTables, HashEdgeIndex, LevelField, PlaneEdgeIndex};
use crate::surface::gradient::GradientStencil;
use crate::surface::isosurface::SurfaceBuilder;
use crate::wavelet::encoded::EncodedVolume;
use rayon::prelude::*;
use std::time::Instant;

/// Figures of one extraction.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct UniformStats {
    /// The level extracted.
    pub level: u32,
    /// Cells whose value range contains the isovalue.
    pub active_cells: usize,
    /// Cells of the level-`level` tiling that meet the original box.
    pub cells: usize,
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Vertices of the mesh.
    pub vertices: usize,
    /// Seconds decoding the level's approximation.
    pub decode_seconds: f64,
    /// Seconds of marching tetrahedra, merging and clipping.
    pub extract_seconds: f64,
}

/// The isosurface `value = iso` of the uniform level-`level` approximation.
pub fn extract_uniform(encoded: &EncodedVolume, level: u32, iso: f32) -> (Mesh, UniformStats) {
    let t0 = Instant::now();
    let values = encoded.approximation(level);
    let decode_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let (mesh, mut stats) = extract_from_values(encoded, &values, level, iso);
    stats.decode_seconds = decode_seconds;
    stats.extract_seconds = t1.elapsed().as_secs_f64();
    (mesh, stats)
}

/// Marching tetrahedra over the uniform level-`level` mesh with vertex
/// values taken from `values` (a padded array holding `A_level` on every
/// vertex of level ≤ `level`).
pub fn extract_from_values(
    encoded: &EncodedVolume,
    values: &[f32],
    level: u32,
    iso: f32,
) -> (Mesh, UniformStats) {
    let lattice = &encoded.lattice;
    let tiling = UniformTiling::of_level(lattice, level);
    let tables = CellTables::new();
    let cells = tiling.cells_in_box(lattice);
    let s = tiling.cell;
    let field = LevelField {
        values,
        padded: lattice.padded,
        cube: s,
        stencil: GradientStencil::new(lattice, encoded.spacing),
    };
    let [px, py, _] = lattice.padded;
    // Linear offset of each local point (half-cell units) from the cell's
    // lower corner.
    let offsets: [u64; 27] = std::array::from_fn(|l| {
        let p = [l % 3, l / 3 % 3, l / 9].map(|c| (c * s as usize / 2) as u64);
        p[0] + px as u64 * (p[1] + py as u64 * p[2])
    });
    // Fixed slab thickness (independent of the thread count) so the output
    // order is deterministic.
    let slab = cells[2].div_ceil(64).max(1);
    let slabs: Vec<(usize, usize)> = (0..cells[2])
        .step_by(slab)
        .map(|z0| (z0, (z0 + slab).min(cells[2])))
        .collect();
    let parts: Vec<(SurfaceBuilder, usize)> = slabs
        .par_iter()
        // The plane slots are a few MB: one set per worker, reused by its
        // slabs (each slab leaves them reset).
        .map_init(
            || (tiling.phase == 0).then(|| PlaneEdgeIndex::new(cells[0], cells[1])),
            |planes, &(z0, z1)| {
                let mut builder = SurfaceBuilder::new();
                let mut hashed = HashEdgeIndex::default();
                let mut active = 0;
                let mut local = [0.0f32; 27];
                let mut index = [0u64; 27];
                let mut row_lo = vec![0.0f32; px];
                let mut row_hi = vec![0.0f32; px];
                for kz in z0..z1 {
                    if kz > z0 {
                        if let Some(p) = planes.as_mut() {
                            p.next_layer();
                        }
                    }
                    for ky in 0..cells[1] {
                        let y = ky * s as usize;
                        let z = kz * s as usize;
                        if tiling.phase == 0 {
                            corner_row_bounds(
                                lattice,
                                values,
                                y,
                                z,
                                s as usize,
                                &mut row_lo,
                                &mut row_hi,
                            );
                        }
                        for kx in 0..cells[0] {
                            let x = kx * s as usize;
                            if tiling.phase == 0 {
                                // Fast rejection from the corner bounds; phase 0
                                // cells use no other points.
                                let lo = row_lo[x].min(row_lo[x + s as usize]);
                                let hi = row_hi[x].max(row_hi[x + s as usize]);
                                if !(lo < iso && hi >= iso) {
                                    continue;
                                }
                            }
                            let table =
                                tables.get(CellTemplates::orientation([kx, ky, kz]), tiling.phase);
                            let corner = lattice.index([x as u32, y as u32, z as u32]) as u64;
                            let mut lo = f32::INFINITY;
                            let mut hi = f32::NEG_INFINITY;
                            for &l in &table.used {
                                let i = corner + offsets[l as usize];
                                let v = values[i as usize];
                                index[l as usize] = i;
                                local[l as usize] = v;
                                lo = lo.min(v);
                                hi = hi.max(v);
                            }
                            if !(lo < iso && hi >= iso) {
                                continue;
                            }
                            active += 1;
                            let cell = Cell {
                                table,
                                values: &local,
                                index: &index,
                                corner: [x as u32, y as u32, z as u32],
                                side: s,
                            };
                            match planes.as_mut() {
                                Some(p) => {
                                    p.set_cell(kx, ky);
                                    builder.march_cell(&cell, iso, &field, p)
                                }
                                None => builder.march_cell(&cell, iso, &field, &mut hashed),
                            }
                        }
                    }
                }
                if let Some(p) = planes.as_mut() {
                    p.clear();
                }
                (builder, active)
            },
        )
        .collect();
    let active_cells = parts.iter().map(|p| p.1).sum();
    let plane = (lattice.padded[0] * lattice.padded[1]) as u64;
    let bounds: Vec<(u64, u64)> = slabs
        .iter()
        .map(|&(z0, z1)| (z0 as u64 * s as u64, z1 as u64 * s as u64))
        .collect();
    let merged = SurfaceBuilder::concatenate_slabs(
        &parts.iter().map(|p| &p.0).collect::<Vec<_>>(),
        &bounds,
        plane,
    );
    let mesh = merged.finish(encoded);
    let stats = UniformStats {
        level,
        active_cells,
        cells: cells.iter().product(),
        triangles: mesh.triangle_count(),
        vertices: mesh.vertex_count(),
        ..Default::default()
    };
    (mesh, stats)
}

/// Per x, the min and max of the four values at `(x, y|y+s, z|z+s)`: a
/// row of cell corner bounds, computed row-wise so it vectorises.
fn corner_row_bounds(
    lattice: &crate::wavelet::lattice::Lattice,
    values: &[f32],
    y: usize,
    z: usize,
    s: usize,
    lo: &mut [f32],
    hi: &mut [f32],
) {
    let px = lattice.padded[0];
    let row = |yy: usize, zz: usize| &values[lattice.index([0, yy as u32, zz as u32])..][..px];
    let (a, b, c, d) = (row(y, z), row(y + s, z), row(y, z + s), row(y + s, z + s));
    for x in 0..px {
        lo[x] = a[x].min(b[x]).min(c[x].min(d[x]));
        hi[x] = a[x].max(b[x]).max(c[x].max(d[x]));
    }
}
