//! The per-diamond metadata of [`crate::diamond::bounds`] computed from planes
//! in files, a few planes at a time: the same two passes as
//! `DiamondMeta::compute_exact` (decode level by level tracking the own
//! errors and value hulls, then nest finest level first), each level one
//! sweep over its z-planes, with the same per-vertex functions
//! (`diamond_own_error`, `nest`) on the same inputs, so the bounds are
//! bit-identical to the in-memory ones.
//!
//! Working set: a level's sweep reads a vertex's neighbours at `z ± h`
//! (children of an edge midpoint at `z ± h/2`), so it holds three planes of
//! each array it reads: at most 15 full-resolution planes.

use super::planes::{PlaneFile, Window};
use crate::diamond::bounds::{diamond_own_error, nest, MetaHull};
use crate::diamond::{odd_axes, Point, SphereRadii};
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

/// `f(v, i)` for every vertex `v` of `level` in plane `z` (`i` its index in
/// the plane), in parallel over rows, collected.
fn map_plane<T: Send>(
    lattice: &Lattice,
    level: u32,
    z: usize,
    f: impl Fn(Point, usize) -> T + Sync,
) -> Vec<(usize, T)> {
    let h = lattice.level_step(level).half_stride() as usize;
    let px = lattice.padded[0];
    level_rows(lattice, level, z)
        .par_iter()
        .flat_map_iter(|&(y, x0)| {
            let f = &f;
            (x0..px).step_by(2 * h).map(move |x| {
                let i = x + px * y;
                (i, f([x as u32, y as u32, z as u32], i))
            })
        })
        .collect()
}

/// `[z − d, z, z + d]` inside `0 … planes − 1` (just `[z]` for `d = 0`).
fn around(z: usize, d: usize, planes: usize) -> Vec<usize> {
    let mut v = Vec::with_capacity(3);
    if d > 0 && z >= d {
        v.push(z - d);
    }
    v.push(z);
    if d > 0 && z + d < planes {
        v.push(z + d);
    }
    v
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
    let ls = lattice.level_step(level);
    let h = ls.half_stride() as usize;
    let [px, _, pz] = lattice.padded;
    let radii = SphereRadii::index_units(lattice.octaves);
    let radii = [1, 2, 3].map(|c| radii.of(ls.octave, c));
    let mut win = Window::new();
    let mut ebuf = vec![0.0f32; files.e.plane_len()];
    for z in (0..pz).step_by(h) {
        if level_rows(lattice, level, z).is_empty() {
            continue;
        }
        win.hold(&mut files.a, &around(z, h, pz), h)?;
        files.e.read_rows(z, h, &mut ebuf)?;
        let win = &win;
        let value = |q: [i64; 3]| {
            lattice
                .contains(q)
                .then(|| win.get(q[2] as usize)[q[0] as usize + px * q[1] as usize])
        };
        let here = win.get(z);
        let errors = map_plane(lattice, level, z, |v, i| {
            let odd = odd_axes(v, h as u32).count_ones() as usize;
            diamond_own_error(&value, v, h as u32, here[i], radii[odd - 1], spacing)
        });
        for (i, e) in errors {
            ebuf[i] = e;
        }
        files.e.write_rows(z, h, &ebuf)?;
        tick();
    }
    drop(win);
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
        self.files.a.write_rows(z, row_step, plane)?;
        (self.tick)();
        let lattice = self.lattice;
        let stride = 2 * lattice.level_step(self.level).half_stride() as usize;
        let rows = level_rows(lattice, self.level, z);
        let corners = z.is_multiple_of(stride);
        if rows.is_empty() && !corners {
            return Ok(());
        }
        let n = plane.len();
        self.lo.resize(n, 0.0);
        self.hi.resize(n, 0.0);
        self.files.hl.read_rows(z, row_step, &mut self.lo)?;
        self.files.hh.read_rows(z, row_step, &mut self.hi)?;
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
        self.files.hl.write_rows(z, row_step, &self.lo)?;
        self.files.hh.write_rows(z, row_step, &self.hi)
    }
}

/// Pass 2 of level `level` (levels finest first): the nested bounds of its
/// diamonds from their own errors and hulls and their children's nested
/// bounds, written over the level's entries of `e`, `a` (lo), `rh` (hi).
pub(crate) fn nest_level(
    lattice: &Lattice,
    level: u32,
    files: &mut MetaFiles,
    tick: &mut dyn FnMut(),
) -> Result<()> {
    let ls = lattice.level_step(level);
    let h = ls.half_stride() as usize;
    let [px, _, pz] = lattice.padded;
    // Children: one level finer, at z ± h (cube, face) or z ± h/2 (edge).
    let child_dz = match ls.step {
        Step::Edge => h / 2,
        _ => h,
    };
    let [mut whl, mut whh, mut we, mut wl, mut wh] = std::array::from_fn(|_| Window::new());
    for z in (0..pz).step_by(h) {
        if level_rows(lattice, level, z).is_empty() {
            continue;
        }
        let hz = around(z, h, pz);
        let cz = around(z, child_dz, pz);
        // Rows: the vertices' and their ring's at multiples of h, the
        // children's at multiples of the child offset.
        let child_rows = child_dz.max(1);
        whl.hold(&mut files.hl, &hz, h)?;
        whh.hold(&mut files.hh, &hz, h)?;
        we.hold(&mut files.e, &cz, child_rows)?;
        wl.hold(&mut files.a, &cz, child_rows)?;
        wh.hold(&mut files.rh, &cz, child_rows)?;
        let (whl_, whh_, we_, wl_, wh_) = (&whl, &whh, &we, &wl, &wh);
        let at = |p: Point| (p[2] as usize, p[0] as usize + px * p[1] as usize);
        let nested = map_plane(lattice, level, z, |v, i| {
            nest(
                lattice,
                v,
                h as u32,
                we_.get(z)[i],
                |p| {
                    let (q, j) = at(p);
                    (whl_.get(q)[j], whh_.get(q)[j])
                },
                |c| {
                    let (q, j) = at(c);
                    (we_.get(q)[j], wl_.get(q)[j], wh_.get(q)[j])
                },
            )
        });
        {
            let (e, l, u) = (we.get_mut(z), wl.get_mut(z), wh.get_mut(z));
            for &(i, (ei, li, ui)) in &nested {
                e[i] = ei;
                l[i] = li;
                u[i] = ui;
            }
        }
        files.e.write_rows(z, child_rows, we.get(z))?;
        files.a.write_rows(z, child_rows, wl.get(z))?;
        files.rh.write_rows(z, child_rows, wh.get(z))?;
        tick();
    }
    Ok(())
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

/// The hull of the nested bounds of every entry (for the quantization
/// grids), level-0 entries canonical.
pub(crate) fn meta_hull(lattice: &Lattice, files: &mut MetaFiles) -> Result<MetaHull> {
    let n = files.e.plane_len();
    let (mut e, mut lo, mut hi) = (vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]);
    let mut hull = MetaHull::empty();
    for z in 0..lattice.padded[2] {
        files.e.read(z, &mut e)?;
        files.a.read(z, &mut lo)?;
        files.rh.read(z, &mut hi)?;
        canonical_level0(lattice, z, &mut e, &mut lo, &mut hi);
        hull = MetaHull::join(
            hull,
            MetaHull::scan(e.iter().zip(&lo).zip(&hi).map(|((&e, &l), &h)| (e, l, h))),
        );
    }
    Ok(hull)
}
