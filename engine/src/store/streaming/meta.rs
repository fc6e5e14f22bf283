//! The per-diamond metadata of [`crate::diamond::bounds`] computed from planes
//! in files, a few planes at a time: the same two passes as
//! `DiamondMeta::compute_exact` (decode level by level tracking the own
//! errors and value hulls, then nest finest level first), each level one
//! sweep over its z-planes, with the in-memory sweep's stencils
//! ([`OwnErrors`], [`Nesting`]) on slabs of three planes, so the bounds
//! are bit-identical to the in-memory ones.
//!
//! Working set: a level's sweep reads a vertex's neighbours at `z ± h`
//! (children of an edge midpoint at `z ± h/2`), so it holds three planes of
//! each array it reads: at most 15 full-resolution planes.

use super::planes::{on_each_file, FileOp, PlaneFile, Slab};
use crate::diamond::bounds::{
    par_bands, Entry, MetaHull, NaNs, NestSource, Nesting, OwnErrors, Planes, BAND_ROWS,
};
use crate::diamond::SphereRadii;
use crate::error::Result;
use crate::wavelet::lattice::{Lattice, Step};
use crate::wavelet::lifting::{self, PlaneIo};
use crate::wavelet::transform::Transform;
use rayon::prelude::*;

/// The rows of plane `z` holding vertices of `level ≥ 1`: `(y, x start)`,
/// the x of a row running from its start in steps of `2h`.
pub(crate) fn level_rows(lattice: &Lattice, level: u32, z: usize) -> Vec<(usize, usize)> {
    let ls = lattice.level_step(level);
    let h = ls.half_stride() as usize;
    let mut rows = Vec::new();
    if !z.is_multiple_of(h) {
        return rows;
    }
    let z_odd = (z / h) % 2 == 1;
    for &mask in ls.step.masks() {
        if (mask >> 2 & 1 == 1) != z_odd {
            continue;
        }
        let y0 = if mask >> 1 & 1 == 1 { h } else { 0 };
        let x0 = if mask & 1 == 1 { h } else { 0 };
        for y in (y0..lattice.padded[1]).step_by(2 * h) {
            rows.push((y, x0));
        }
    }
    rows
}

/// Pass 1 of level `level` on `a` (holding `A_{ℓ−1}` and finer details):
/// the own errors of its diamonds into `e`, then the decoding of the level
/// with the value hulls `hl`, `hh` tracked, as `compute_exact` does.
pub(crate) fn decode_level_with_bounds(
    lattice: &Lattice,
    spacing: [f64; 3],
    level: u32,
    transform: Transform,
    files: &mut MetaFiles,
    tick: &mut dyn FnMut(),
) -> Result<()> {
    let h = lattice.level_step(level).half_stride() as usize;
    let [px, py, pz] = lattice.padded;
    let radii = SphereRadii::index_units(lattice.octaves);
    let own = OwnErrors::new(lattice, level, spacing, &radii, Planes::Slab);
    let n = files.e.plane_len();
    let mut slab = Slab::new(n);
    let mut ebuf = vec![0.0f32; n];
    for z in (0..pz).step_by(h) {
        if level_rows(lattice, level, z).is_empty() {
            continue;
        }
        on_each_file(vec![
            Box::new(|| slab.hold(&mut files.a, z, h, h)),
            Box::new(|| files.e.read_rows(z, h, &mut ebuf)),
        ])?;
        let values = slab.data();
        par_bands(&mut ebuf, [px, py], |rows, out| {
            let start = rows.start * px;
            own.band(z, rows, values, n, |i, e| out[i - start] = e);
        });
        files.e.write_rows(z, h, &ebuf)?;
        tick();
    }
    let mut io = Hulling {
        lattice,
        level,
        files,
        lo: Vec::new(),
        hi: Vec::new(),
        tick,
    };
    match transform {
        Transform::F32 => lifting::decode_level_streamed(lattice, &mut io, level),
        Transform::Integer => super::integer_sweep::decode_level_streamed(lattice, &mut io, level),
    }
}

/// The arrays of the metadata passes, one file each.
pub(crate) struct MetaFiles {
    /// Values: coefficients, decoded level by level in pass 1; the nested
    /// range's lo in pass 2.
    pub a: PlaneFile,
    /// Own errors (pass 1), nested errors (pass 2).
    pub e: PlaneFile,
    /// Value hulls over the levels.
    pub hl: PlaneFile,
    pub hh: PlaneFile,
    /// The nested range's hi (pass 2).
    pub rh: PlaneFile,
}

/// The plane sink of a level's decoding sweep: writes the decoded plane and
/// updates the hulls (new vertices take their value, this octave's corners
/// widen by theirs).
struct Hulling<'a> {
    lattice: &'a Lattice,
    level: u32,
    files: &'a mut MetaFiles,
    lo: Vec<f32>,
    hi: Vec<f32>,
    tick: &'a mut dyn FnMut(),
}

impl PlaneIo for Hulling<'_> {
    fn read_plane(&mut self, z: usize, rows: usize, plane: &mut [f32]) -> Result<()> {
        self.files.a.read_rows(z, rows, plane)
    }

    fn write_plane(&mut self, z: usize, row_step: usize, plane: &[f32]) -> Result<()> {
        let lattice = self.lattice;
        let stride = 2 * lattice.level_step(self.level).half_stride() as usize;
        let rows = level_rows(lattice, self.level, z);
        let corners = z.is_multiple_of(stride);
        if rows.is_empty() && !corners {
            self.files.a.write_rows(z, row_step, plane)?;
            (self.tick)();
            return Ok(());
        }
        let n = plane.len();
        self.lo.resize(n, 0.0);
        self.hi.resize(n, 0.0);
        // The decoded plane written while the hulls' planes are read.
        let (files, lo, hi) = (&mut *self.files, &mut self.lo, &mut self.hi);
        on_each_file(vec![
            Box::new(|| files.a.write_rows(z, row_step, plane)),
            Box::new(|| files.hl.read_rows(z, row_step, lo)),
            Box::new(|| files.hh.read_rows(z, row_step, hi)),
        ])?;
        (self.tick)();
        let [px, py, _] = lattice.padded;
        for (y, x0) in rows {
            for x in (x0..px).step_by(stride) {
                let i = x + px * y;
                self.lo[i] = plane[i];
                self.hi[i] = plane[i];
            }
        }
        if corners {
            for y in (0..py).step_by(stride) {
                for x in (0..px).step_by(stride) {
                    let i = x + px * y;
                    self.lo[i] = self.lo[i].min(plane[i]);
                    self.hi[i] = self.hi[i].max(plane[i]);
                }
            }
        }
        let (files, lo, hi) = (&mut *self.files, &self.lo, &self.hi);
        on_each_file(vec![
            Box::new(|| files.hl.write_rows(z, row_step, lo)),
            Box::new(|| files.hh.write_rows(z, row_step, hi)),
        ])
    }
}

/// Pass 2 of level `level` (levels finest first): the nested bounds of its
/// diamonds from their own errors and hulls and their children's nested
/// bounds, written over the level's entries of `e`, `a` (lo), `rh` (hi);
/// returns their hull.
pub(crate) fn nest_level(
    lattice: &Lattice,
    level: u32,
    files: &mut MetaFiles,
    tick: &mut dyn FnMut(),
) -> Result<MetaHull> {
    let hull = std::sync::Mutex::new(MetaHull::empty());
    let ls = lattice.level_step(level);
    let h = ls.half_stride() as usize;
    let [px, py, pz] = lattice.padded;
    // Children: one level finer, at z ± h (cube, face) or z ± h/2 (edge);
    // an edge of h = 1 has none.
    let child_dz = match ls.step {
        Step::Edge => (h / 2).max(1),
        _ => h,
    };
    let nesting = Nesting::new(lattice, level, Planes::Slab);
    let n = files.e.plane_len();
    let [mut hl, mut hh, mut e, mut lo, mut hi] = std::array::from_fn(|_| Slab::new(n));
    // The level's nested planes, made band by band in parallel.
    let [mut ne, mut nlo, mut nhi] = std::array::from_fn(|_| vec![0.0f32; n]);
    let band = BAND_ROWS * px;
    for z in (0..pz).step_by(h) {
        if level_rows(lattice, level, z).is_empty() {
            continue;
        }
        // Rows: the vertices' and their ring's at multiples of h, the
        // children's at multiples of the child offset.
        let hulls = nesting.reads_hulls();
        let mut holds: Vec<FileOp> = vec![
            Box::new(|| e.hold(&mut files.e, z, child_dz, child_dz)),
            Box::new(|| lo.hold(&mut files.a, z, child_dz, child_dz)),
            Box::new(|| hi.hold(&mut files.rh, z, child_dz, child_dz)),
        ];
        if hulls {
            holds.push(Box::new(|| hl.hold(&mut files.hl, z, h, h)));
            holds.push(Box::new(|| hh.hold(&mut files.hh, z, h, h)));
        }
        on_each_file(holds)?;
        {
            // A level that reads no hulls gets none (a read would panic).
            let src = Slabs {
                hl: if hulls { hl.data() } else { &[] },
                hh: if hulls { hh.data() } else { &[] },
                e: e.data(),
                lo: lo.data(),
                hi: hi.data(),
            };
            ne.par_chunks_mut(band)
                .zip(nlo.par_chunks_mut(band))
                .zip(nhi.par_chunks_mut(band))
                .enumerate()
                .for_each(|(b, ((oe, ol), oh))| {
                    let rows = b * BAND_ROWS..((b + 1) * BAND_ROWS).min(py);
                    let start = rows.start * px;
                    let at = n + start;
                    oe.copy_from_slice(&src.e[at..at + oe.len()]);
                    ol.copy_from_slice(&src.lo[at..at + ol.len()]);
                    oh.copy_from_slice(&src.hi[at..at + oh.len()]);
                    let mut band_hull = MetaHull::empty();
                    nesting.band(z, rows, n, &src, NaNs::Possible, |i, [ve, vl, vh]| {
                        let k = i - start;
                        [oe[k], ol[k], oh[k]] = [ve, vl, vh];
                        band_hull.add(ve, vl, vh);
                    });
                    let mut hull = hull.lock().unwrap_or_else(|e| e.into_inner());
                    *hull = MetaHull::join(*hull, band_hull);
                });
        }
        let put = |slab: &mut Slab, file: &mut PlaneFile, plane: &[f32]| {
            slab.middle_mut().copy_from_slice(plane);
            file.write_rows(z, child_dz, plane)
        };
        let (ne, nlo, nhi) = (&ne, &nlo, &nhi);
        on_each_file(vec![
            Box::new(|| put(&mut e, &mut files.e, ne)),
            Box::new(|| put(&mut lo, &mut files.a, nlo)),
            Box::new(|| put(&mut hi, &mut files.rh, nhi)),
        ])?;
        tick();
    }
    Ok(hull.into_inner().unwrap_or_else(|e| e.into_inner()))
}

/// The slabs a level's nesting reads: hulls of the vertex and its ring
/// (childless diamonds only), own errors and nested bounds of the children.
struct Slabs<'a> {
    hl: &'a [f32],
    hh: &'a [f32],
    e: &'a [f32],
    lo: &'a [f32],
    hi: &'a [f32],
}

impl NestSource for Slabs<'_> {
    #[inline]
    fn own_error(&self, j: usize) -> f32 {
        self.e[j]
    }
    #[inline]
    fn hull(&self, j: usize) -> (f32, f32) {
        (self.hl[j], self.hh[j])
    }
    #[inline]
    fn child(&self, j: usize) -> Entry {
        [self.e[j], self.lo[j], self.hi[j]]
    }
}

/// The entries of plane `z` as the metadata holds them: level-0 vertices
/// (no diamonds) get the canonical error 0 and empty range.
pub(crate) fn canonical_level0(
    lattice: &Lattice,
    z: usize,
    e: &mut [f32],
    lo: &mut [f32],
    hi: &mut [f32],
) {
    let k = 1usize << lattice.octaves;
    if !z.is_multiple_of(k) {
        return;
    }
    let [px, py, _] = lattice.padded;
    for y in (0..py).step_by(k) {
        for x in (0..px).step_by(k) {
            let i = x + px * y;
            [e[i], lo[i], hi[i]] = [0.0, f32::INFINITY, f32::NEG_INFINITY];
        }
    }
}
