//! Per-diamond refinement bounds (DESIGN §5), computed once when encoding:
//! a nested object-space error (a length, world units), a conservative
//! nested value range, and nested bounding spheres.
//!
//! # Definitions
//!
//! For a diamond with centre `v` of level `ℓ` (its split inserts `v` with
//! detail `d_v`):
//!
//! - **Own error** `e_own(v) = min(R(v), |d_v| / g(v))`, where `g(v)` is the
//!   mean gradient magnitude (world units) of the level-`(ℓ−1)` field on the
//!   diamond's tetrahedra. Splitting `v` changes the field near `v` by about
//!   `|d_v|`; where the field has slope `g`, a level set moves by `Δf / g`.
//!   It never moves farther than the refinement domain, hence the `R(v)`
//!   cap (also used when `g = 0`).
//! - **Nested error** `e(v) = max(e_own(v), max_children e(c))`: the largest
//!   displacement any refinement below `v` can cause, so `e(child) ≤ e(v)`
//!   and the split predicate is monotone (a child never wants a split its
//!   parents do not).
//! - **Nested range** `[lo(v), hi(v)]`: the hull of every value that any
//!   vertex of `v`'s tetrahedra (`E1`, `E2`, the ring, `v`) can show at any
//!   level from its own to `3K`, and of the children's ranges. Every vertex of
//!   the refinement domain shows values inside it at every level, and the
//!   full-resolution samples inside are among them, so a range that excludes
//!   the isovalue proves that no surface passes there at any resolution.
//! - **Nested sphere**: centred at `v` with radius `R(v)` covering the
//!   diamond's vertices and the children's spheres. The geometry is
//!   self-similar, so `R` depends only on the class and the octave:
//!   `R_edge(o) = max(√2·h, √3/2·h + R_cube(o−1))`,
//!   `R_face(o) = max(√2·h, h + R_edge(o))`,
//!   `R_cube(o) = max(√3·h, h + R_face(o))` (`h = 2^o`, index units, times
//!   the largest spacing for world units; diamonds clipped by the box only
//!   get smaller, so the bound stays nested).

use crate::diamond::{Diamond, Point};
use crate::encoded::EncodedVolume;
use crate::lattice::{Lattice, MAX_OCTAVES};
use crate::lifting;
use rayon::prelude::*;

/// The entry `[error, range_lo, range_hi]` of a padded index that is not a
/// diamond centre (a level-0 vertex): no error and an empty range, so it
/// never asks for a split. [`DiamondMeta::compute`] writes it for level-0
/// vertices and the store (which holds no metadata for level 0) fills it in
/// when reading, so computed and stored metadata compare equal.
pub const NO_DIAMOND: [f32; 3] = [0.0, f32::INFINITY, f32::NEG_INFINITY];

/// The refinement bounds of every diamond, indexed by the padded linear
/// index of its centre (entries of level-0 vertices are [`NO_DIAMOND`]).
#[derive(Clone, Debug, PartialEq)]
pub struct DiamondMeta {
    /// Nested object-space error, world units.
    pub error: Vec<f32>,
    /// Nested value range.
    pub range_lo: Vec<f32>,
    pub range_hi: Vec<f32>,
    /// `R` per octave and class (index `odd_count − 1`), world units.
    radius: [[f32; 3]; MAX_OCTAVES as usize],
}

/// Nested bounding-sphere radii per octave and class, index units.
fn sphere_radii(octaves: u32) -> [[f64; 3]; MAX_OCTAVES as usize] {
    let mut r = [[0.0f64; 3]; MAX_OCTAVES as usize];
    let (s2, s3) = (2f64.sqrt(), 3f64.sqrt());
    for o in 0..octaves as usize {
        let h = (1u64 << o) as f64;
        let below = if o == 0 { None } else { Some(r[o - 1][2]) };
        let edge = match below {
            Some(cube) => (s2 * h).max(s3 / 2.0 * h + cube),
            None => s2 * h,
        };
        let face = (s2 * h).max(h + edge);
        let cube = (s3 * h).max(h + face);
        r[o] = [edge, face, cube];
    }
    r
}

/// Gradient magnitude (world units) of the linear interpolant on a tet.
fn tet_gradient(t: &[Point; 4], values: [f32; 4], spacing: [f64; 3]) -> f64 {
    let p = t.map(|q| {
        glam::DVec3::new(
            q[0] as f64 * spacing[0],
            q[1] as f64 * spacing[1],
            q[2] as f64 * spacing[2],
        )
    });
    let m = glam::DMat3::from_cols(p[1] - p[0], p[2] - p[0], p[3] - p[0]).transpose();
    let d = glam::DVec3::new(
        (values[1] - values[0]) as f64,
        (values[2] - values[0]) as f64,
        (values[3] - values[0]) as f64,
    );
    (m.inverse() * d).length()
}

/// Visits every vertex of `level` in parallel over z-planes and collects
/// `f(p)` with the vertex's padded index.
fn map_level<T: Send>(
    lattice: &Lattice,
    level: u32,
    f: impl Fn(Point) -> T + Sync,
) -> Vec<(usize, T)> {
    let ls = lattice.level_step(level);
    let h = ls.half_stride() as usize;
    let stride = 2 * h;
    let mut out = Vec::new();
    for &mask in ls.step.masks() {
        let coords = |axis: usize| -> Vec<usize> {
            let start = if mask >> axis & 1 == 1 { h } else { 0 };
            (start..lattice.padded[axis]).step_by(stride).collect()
        };
        let (xs, ys, zs) = (coords(0), coords(1), coords(2));
        let part: Vec<Vec<(usize, T)>> = zs
            .par_iter()
            .map(|&z| {
                let mut v = Vec::with_capacity(xs.len() * ys.len());
                for &y in &ys {
                    for &x in &xs {
                        let p = [x as u32, y as u32, z as u32];
                        v.push((lattice.index(p), f(p)));
                    }
                }
                v
            })
            .collect();
        out.extend(part.into_iter().flatten());
    }
    out
}

/// [`sphere_radii`] in world units, rounded up so the f32 radius still
/// bounds the f64 distances.
fn world_radii(octaves: u32, spacing: [f64; 3]) -> [[f32; 3]; MAX_OCTAVES as usize] {
    let max_spacing = spacing.iter().cloned().fold(0.0, f64::max);
    sphere_radii(octaves).map(|r| r.map(|x| ((x * max_spacing) as f32).next_up()))
}

impl DiamondMeta {
    /// Computes the bounds of every diamond of `encoded` (one decoding pass
    /// level by level, then one nesting pass finest to coarsest).
    pub fn compute(encoded: &EncodedVolume) -> Self {
        let lattice = &encoded.lattice;
        let n = lattice.padded_len();
        let spacing = encoded.spacing;
        let max_spacing = spacing.iter().cloned().fold(0.0, f64::max);
        let radii = sphere_radii(lattice.octaves);
        let radius_of = |d: &Diamond| {
            radii[d.half_stride.trailing_zeros() as usize][d.odd_count as usize - 1] * max_spacing
        };
        // Pass 1: decode level by level; before decoding level ℓ the array
        // holds A_{ℓ−1} on every coarser vertex and d_v on level-ℓ vertices.
        let mut a = encoded.coefficients.clone();
        let mut own_error = vec![0.0f32; n];
        let mut hull_lo = a.clone();
        let mut hull_hi = a.clone();
        for level in 1..=lattice.finest_level() {
            let values = &a;
            let errors = map_level(lattice, level, |v| {
                let d = Diamond::new(lattice, v).expect("level ≥ 1 vertex");
                let detail = values[lattice.index(v)].abs() as f64;
                let r = radius_of(&d);
                if detail == 0.0 {
                    return 0.0f32;
                }
                let tets = d.tetrahedra();
                let g: f64 = tets
                    .iter()
                    .map(|t| tet_gradient(t, t.map(|p| values[lattice.index(p)]), spacing))
                    .sum::<f64>()
                    / tets.len() as f64;
                (if g > 0.0 { (detail / g).min(r) } else { r }) as f32
            });
            for (i, e) in errors {
                own_error[i] = e;
            }
            lifting::decode_level(lattice, &mut a, level);
            // Values change only at the new vertices and at this octave's
            // corners: track their hulls over the levels.
            let values = &a;
            for (i, v) in map_level(lattice, level, |p| values[lattice.index(p)]) {
                hull_lo[i] = v;
                hull_hi[i] = v;
            }
            let h = lattice.level_step(level).half_stride() as usize;
            let stride = 2 * h;
            let [px, py, pz] = lattice.padded;
            for z in (0..pz).step_by(stride) {
                for y in (0..py).step_by(stride) {
                    for x in (0..px).step_by(stride) {
                        let i = x + px * (y + py * z);
                        hull_lo[i] = hull_lo[i].min(a[i]);
                        hull_hi[i] = hull_hi[i].max(a[i]);
                    }
                }
            }
        }
        // Pass 2: nest, finest level first (children are one level finer).
        let mut error = own_error;
        let mut range_lo = hull_lo.clone();
        let mut range_hi = hull_hi.clone();
        for level in (1..=lattice.finest_level()).rev() {
            let (e_ref, lo_ref, hi_ref) = (&error, &range_lo, &range_hi);
            let nested = map_level(lattice, level, |v| {
                let d = Diamond::new(lattice, v).expect("level ≥ 1 vertex");
                let iv = lattice.index(v);
                let mut e = e_ref[iv];
                let mut lo = hull_lo[iv];
                let mut hi = hull_hi[iv];
                for u in d.vertices() {
                    let iu = lattice.index(u);
                    lo = lo.min(hull_lo[iu]);
                    hi = hi.max(hull_hi[iu]);
                }
                for c in d.children(lattice) {
                    let ic = lattice.index(c);
                    e = e.max(e_ref[ic]);
                    lo = lo.min(lo_ref[ic]);
                    hi = hi.max(hi_ref[ic]);
                }
                (e, lo, hi)
            });
            for (i, (e, lo, hi)) in nested {
                error[i] = e;
                range_lo[i] = lo;
                range_hi[i] = hi;
            }
        }
        // Level-0 vertices are no diamonds: a canonical entry.
        let k = 1usize << lattice.octaves;
        let [px, py, pz] = lattice.padded;
        for z in (0..pz).step_by(k) {
            for y in (0..py).step_by(k) {
                for x in (0..px).step_by(k) {
                    let i = x + px * (y + py * z);
                    [error[i], range_lo[i], range_hi[i]] = NO_DIAMOND;
                }
            }
        }
        DiamondMeta {
            error,
            range_lo,
            range_hi,
            radius: world_radii(lattice.octaves, spacing),
        }
    }

    /// Rebuilds the bounds from stored per-vertex arrays (the sphere radii
    /// are arithmetic and recomputed).
    pub fn from_parts(
        lattice: &Lattice,
        spacing: [f64; 3],
        error: Vec<f32>,
        range_lo: Vec<f32>,
        range_hi: Vec<f32>,
    ) -> Self {
        assert!(
            error.len() == lattice.padded_len()
                && range_lo.len() == error.len()
                && range_hi.len() == error.len()
        );
        DiamondMeta {
            error,
            range_lo,
            range_hi,
            radius: world_radii(lattice.octaves, spacing),
        }
    }

    /// The nested bounding-sphere radius (world units) of diamond `d`.
    pub fn radius(&self, d: &Diamond) -> f32 {
        self.radius[d.half_stride.trailing_zeros() as usize][d.odd_count as usize - 1]
    }

    /// The radius for a vertex of octave `octave` with `odd_count` odd axes.
    pub fn radius_of(&self, octave: u32, odd_count: u32) -> f32 {
        self.radius[octave as usize][odd_count as usize - 1]
    }
}
