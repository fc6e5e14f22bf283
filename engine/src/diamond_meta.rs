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

/// The vertices of a diamond's tetrahedra other than its centre, as offsets
/// in units of `h` (interior diamond; callers drop points outside the box):
/// cube — the 8 cell corners; face (odd axes a, b) — the 4 face corners and
/// the 2 cell centres `±e_c`; edge (odd axis a) — `±e_a` (the split edge),
/// the 4 face centres `±e_b`, `±e_c` and the 4 cell centres `±e_b ± e_c`.
pub fn vertex_offsets(odd: u8) -> &'static [[i8; 3]] {
    static TABLE: std::sync::OnceLock<Vec<Vec<[i8; 3]>>> = std::sync::OnceLock::new();
    &TABLE.get_or_init(|| {
        (0u8..8)
            .map(|odd| {
                let mut out = Vec::new();
                for dz in -1i8..=1 {
                    for dy in -1i8..=1 {
                        for dx in -1i8..=1 {
                            let d = [dx, dy, dz];
                            let keep = match odd.count_ones() {
                                // Corners.
                                3 => d.iter().all(|&c| c != 0),
                                // ±1 on both odd axes and 0 on the even one, or
                                // 0 on the odd axes and ±1 on the even one.
                                2 => {
                                    (0..3).all(|i| (odd >> i & 1 == 1) == (d[i] != 0))
                                        || (0..3).all(|i| (odd >> i & 1 == 1) == (d[i] == 0))
                                }
                                1 => {
                                    let a = odd.trailing_zeros() as usize;
                                    let others = (0..3).filter(|&i| i != a && d[i] != 0).count();
                                    (d[a] != 0 && others == 0) || (d[a] == 0 && others >= 1)
                                }
                                _ => false,
                            };
                            if keep {
                                out.push(d);
                            }
                        }
                    }
                }
                out
            })
            .collect()
    })[odd as usize]
}

/// Central-difference gradient magnitude (world units) of the level-(ℓ−1)
/// field at the centre `v` of a diamond, from its own vertices: for each axis
/// the difference of the two vertices at `±h` along it (averaged over the
/// four parallel cell edges for a cube centre, the two face edges for an odd
/// axis of a face centre); an axis whose pair the box cuts off is left out.
fn centre_gradient(
    lattice: &Lattice,
    values: &[f32],
    v: Point,
    h: u32,
    odd: u8,
    spacing: [f64; 3],
) -> f64 {
    let get = |d: [i64; 3]| -> Option<f64> {
        let p = [0, 1, 2].map(|i| v[i] as i64 + d[i] * h as i64);
        lattice
            .contains(p)
            .then(|| values[lattice.index(p.map(|c| c as u32))] as f64)
    };
    let mut g2 = 0.0;
    for axis in 0..3 {
        // The offsets on the other axes to average over: the odd ones (a
        // cube's or face's corners lie at ±h there), none for an edge.
        let others: Vec<usize> = if odd >> axis & 1 == 1 {
            (0..3).filter(|&i| i != axis && odd >> i & 1 == 1).collect()
        } else {
            Vec::new()
        };
        let mut sum = 0.0;
        let mut n = 0;
        for combo in 0..(1 << others.len()) {
            let mut d = [0i64; 3];
            for (k, &i) in others.iter().enumerate() {
                d[i] = if combo >> k & 1 == 1 { 1 } else { -1 };
            }
            let mut hi = d;
            hi[axis] = 1;
            let mut lo = d;
            lo[axis] = -1;
            if let (Some(a), Some(b)) = (get(hi), get(lo)) {
                sum += (a - b) / 2.0;
                n += 1;
            }
        }
        if n > 0 {
            let gi = sum / n as f64 / (h as f64 * spacing[axis]);
            g2 += gi * gi;
        }
    }
    g2.sqrt()
}

/// The children of a diamond as points (interior formulas, filtered to the
/// box): cube — `v ± h·e_i`; face — `v ± h·e_a`, `v ± h·e_b` on its odd axes;
/// edge — two cube centres `(v + C)/2 ± (h/2)·e_a` for each of its cell
/// centres `C = v ± h·e_b ± h·e_c`.
fn children_of(lattice: &Lattice, v: Point, h: u32, odd: u8, out: &mut Vec<Point>) {
    out.clear();
    let mut push = |p: [i64; 3]| {
        if lattice.contains(p) {
            out.push(p.map(|c| c as u32));
        }
    };
    let vi = v.map(|c| c as i64);
    let hi = h as i64;
    match odd.count_ones() {
        3 | 2 => {
            for i in 0..3 {
                if odd >> i & 1 == 1 {
                    for s in [-1, 1] {
                        let mut p = vi;
                        p[i] += s * hi;
                        push(p);
                    }
                }
            }
        }
        _ => {
            if h == 1 {
                return;
            }
            let a = odd.trailing_zeros() as usize;
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for sb in [-1, 1] {
                for sc in [-1, 1] {
                    let mut cell = vi;
                    cell[b] += sb * hi;
                    cell[c] += sc * hi;
                    if !lattice.contains(cell) {
                        continue;
                    }
                    for sa in [-1, 1] {
                        let mut p = [0, 1, 2].map(|i| (vi[i] + cell[i]) / 2);
                        p[a] += sa * hi / 2;
                        push(p);
                    }
                }
            }
        }
    }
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

thread_local! {
    static CHILDREN: std::cell::RefCell<Vec<Point>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The odd axes (bit set) of a vertex of half-stride `h`.
pub fn odd_axes(v: Point, h: u32) -> u8 {
    (0..3).fold(0u8, |m, i| m | (((v[i] / h) & 1) as u8) << i)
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
        // Pass 1: decode level by level; before decoding level ℓ the array
        // holds A_{ℓ−1} on every coarser vertex and d_v on level-ℓ vertices.
        let mut a = encoded.coefficients.clone();
        let mut own_error = vec![0.0f32; n];
        let mut hull_lo = a.clone();
        let mut hull_hi = a.clone();
        for level in 1..=lattice.finest_level() {
            let values = &a;
            let ls = lattice.level_step(level);
            let h = ls.half_stride();
            let octave = ls.octave as usize;
            let errors = map_level(lattice, level, |v| {
                let detail = values[lattice.index(v)].abs() as f64;
                if detail == 0.0 {
                    return 0.0f32;
                }
                let odd = odd_axes(v, h);
                let r = radii[octave][odd.count_ones() as usize - 1] * max_spacing;
                let g = centre_gradient(lattice, values, v, h, odd, spacing);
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
            let stride = 2 * lattice.level_step(level).half_stride() as usize;
            let [px, py, pz] = lattice.padded;
            let plane = px * py;
            // Corner planes are disjoint slabs of the hull arrays.
            hull_lo
                .par_chunks_mut(plane)
                .zip(hull_hi.par_chunks_mut(plane))
                .enumerate()
                .filter(|(z, _)| z % stride == 0 && *z < pz)
                .for_each(|(z, (lo, hi))| {
                    for y in (0..py).step_by(stride) {
                        for x in (0..px).step_by(stride) {
                            let i = x + px * y;
                            let v = a[i + plane * z];
                            lo[i] = lo[i].min(v);
                            hi[i] = hi[i].max(v);
                        }
                    }
                });
        }
        // Pass 2: nest, finest level first (children are one level finer).
        let mut error = own_error;
        let mut range_lo = hull_lo.clone();
        let mut range_hi = hull_hi.clone();
        for level in (1..=lattice.finest_level()).rev() {
            let (e_ref, lo_ref, hi_ref) = (&error, &range_lo, &range_hi);
            let h = lattice.level_step(level).half_stride();
            let nested = map_level(lattice, level, |v| {
                let odd = odd_axes(v, h);
                let iv = lattice.index(v);
                let mut e = e_ref[iv];
                let mut lo = hull_lo[iv];
                let mut hi = hull_hi[iv];
                for d in vertex_offsets(odd) {
                    let p = [0, 1, 2].map(|i| v[i] as i64 + d[i] as i64 * h as i64);
                    if lattice.contains(p) {
                        let iu = lattice.index(p.map(|c| c as u32));
                        lo = lo.min(hull_lo[iu]);
                        hi = hi.max(hull_hi[iu]);
                    }
                }
                CHILDREN.with(|buf| {
                    let mut buf = buf.borrow_mut();
                    children_of(lattice, v, h, odd, &mut buf);
                    for &c in buf.iter() {
                        let ic = lattice.index(c);
                        e = e.max(e_ref[ic]);
                        lo = lo.min(lo_ref[ic]);
                        hi = hi.max(hi_ref[ic]);
                    }
                });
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
