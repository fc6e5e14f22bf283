//! Slices through a level of detail (the paper's Figure 10): an axis-aligned
//! or arbitrary cutting plane through the level-`L` approximation,
//! interpolated the way the level's mesh interpolates.
//!
//! - Octave levels `L = 3(K−o)`: trilinear interpolation of the stride-`2^o`
//!   grid (equal to zero-detail decoding, DESIGN §2; at `L = 3K` the samples
//!   themselves).
//! - Other levels: linear interpolation on the tetrahedron of the uniform
//!   level-`L` bintree mesh that contains the point (found by descending from
//!   the root cube's 6 tetrahedra, bisecting while the split vertex has level
//!   ≤ `L`).
//!
//! "With wavelets" interpolates `A_L`; "without wavelets" (the baseline)
//! interpolates the original samples of the same vertices. Coordinates are
//! voxel index units of the original volume; points outside the box
//! `[0, n_i − 1]` are not sampled (NaN). In an axis slice, pixel `(i, j)` is
//! the sample with the first free axis `= i` and the second `= j` (axis x:
//! (y, z); axis y: (x, z); axis z: (x, y)); row 0 is the top of the image.

use crate::diamond::{bisect, try_split_vertex, Diamond, Tet};
use crate::error::{Error, Result};
use crate::image::colormap::ColourMap;
use crate::image::RgbaImage;
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use glam::DVec3;

/// Which plane to cut.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SlicePlane {
    /// The plane `p[axis] = index`.
    Axis {
        /// 0, 1 or 2 for x, y or z.
        axis: usize,
        /// The sample index along `axis`.
        index: usize,
    },
    /// The plane `normal · p = d` (voxel index units; `normal` need not be
    /// unit length).
    Plane {
        /// The plane's normal.
        normal: [f64; 3],
        /// Its offset: `normal · p` on the plane.
        d: f64,
    },
}

/// Sampled values of a slice, x fastest, NaN outside the volume.
#[derive(Clone, Debug, PartialEq)]
pub struct Slice {
    /// Samples per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width·height` values, row 0 first.
    pub values: Vec<f64>,
}

/// A level of detail of one volume, ready to be sampled anywhere in its box.
#[derive(Clone, Debug)]
pub struct LevelField {
    /// The volume's lattice.
    pub lattice: Lattice,
    /// The level of detail sampled, 0 … 3K.
    pub level: u32,
    /// Padded values, valid on the vertices of level ≤ `level`.
    pub values: Vec<f32>,
}

impl LevelField {
    /// `A_level` of an encoded volume (with wavelets).
    pub fn with_wavelets(encoded: &EncodedVolume, level: u32) -> Result<Self> {
        check_level(&encoded.lattice, level)?;
        Ok(LevelField {
            lattice: encoded.lattice,
            level,
            values: encoded.approximation(level),
        })
    }

    /// The original samples of the same vertices (without wavelets).
    pub fn without_wavelets(encoded: &EncodedVolume, level: u32) -> Result<Self> {
        check_level(&encoded.lattice, level)?;
        Ok(LevelField {
            lattice: encoded.lattice,
            level,
            values: encoded.approximation(encoded.lattice.finest_level()),
        })
    }

    fn at(&self, p: [u32; 3]) -> f64 {
        f64::from(self.values[self.lattice.index(p)])
    }

    /// The octave whose stride-`2^o` grid the level is, if it is one.
    fn octave_level(&self) -> Option<u32> {
        let k = self.lattice.octaves;
        (self.level.is_multiple_of(3)).then(|| k - self.level / 3)
    }

    /// The interpolated value at `p` (index units, inside the original box).
    pub fn value_at(&self, p: [f64; 3]) -> f64 {
        match self.octave_level() {
            Some(o) => self.trilinear(p, 1 << o),
            None => self.tetrahedral(p),
        }
    }

    fn trilinear(&self, p: [f64; 3], s: u32) -> f64 {
        let mut lo = [0u32; 3];
        let mut t = [0.0f64; 3];
        for i in 0..3 {
            let last_cell = self.lattice.padded[i] as u32 - 1 - s;
            let c = ((p[i] / f64::from(s)).floor().max(0.0) as u32 * s).min(last_cell);
            lo[i] = c;
            t[i] = (p[i] - f64::from(c)) / f64::from(s);
        }
        let mut sum = 0.0;
        for corner in 0..8 {
            let mut w = 1.0;
            let mut q = lo;
            for i in 0..3 {
                if corner & (1 << i) != 0 {
                    q[i] += s;
                    w *= t[i];
                } else {
                    w *= 1.0 - t[i];
                }
            }
            if w != 0.0 {
                sum += w * self.at(q);
            }
        }
        sum
    }

    /// Linear interpolation on the uniform level's tetrahedron holding `p`
    /// (at every level, octave levels included: along a tetrahedron edge
    /// this is the linear interpolation of its two ends, as marching
    /// tetrahedra interpolates).
    pub fn tetrahedral(&self, p: [f64; 3]) -> f64 {
        let l = &self.lattice;
        let side = 1u32 << l.octaves;
        let half = side / 2;
        let k: [u32; 3] = std::array::from_fn(|i| {
            ((p[i] / f64::from(side)).floor().max(0.0) as u32).min(l.roots[i] as u32 - 1)
        });
        let centre = k.map(|k| (2 * k + 1) * half);
        let root = Diamond::new(l, centre).expect("root cube centres are level 1");
        let mut tet = best_containing(root.tetrahedra().iter(), p);
        while let Some(m) = try_split_vertex(&tet) {
            if l.level_of(m) > self.level {
                break;
            }
            tet = best_containing(bisect(&tet).iter(), p);
        }
        let b = barycentric(&tet, p);
        (0..4).map(|j| b[j] * self.at(tet[j])).sum()
    }
}

fn check_level(lattice: &Lattice, level: u32) -> Result<()> {
    if level > lattice.finest_level() {
        return Err(Error::invalid(format!(
            "level {level}: this volume has levels 0 to {} (K = {})",
            lattice.finest_level(),
            lattice.octaves
        )));
    }
    Ok(())
}

/// Barycentric coordinates of `p` in `t`.
fn barycentric(t: &Tet, p: [f64; 3]) -> [f64; 4] {
    let v = |j: usize| t[j].map(f64::from);
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let det = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0])
    };
    let (a, b, c, d) = (v(0), v(1), v(2), v(3));
    let total = det(sub(b, a), sub(c, a), sub(d, a));
    let l1 = det(sub(p, a), sub(c, a), sub(d, a)) / total;
    let l2 = det(sub(b, a), sub(p, a), sub(d, a)) / total;
    let l3 = det(sub(b, a), sub(c, a), sub(p, a)) / total;
    [1.0 - l1 - l2 - l3, l1, l2, l3]
}

/// The tetrahedron whose smallest barycentric coordinate of `p` is largest
/// (the one containing `p`, robust on shared faces).
fn best_containing<'a>(tets: impl Iterator<Item = &'a Tet>, p: [f64; 3]) -> Tet {
    let mut best = None;
    let mut best_min = f64::NEG_INFINITY;
    for t in tets {
        let m = barycentric(t, p).into_iter().fold(f64::INFINITY, f64::min);
        if m > best_min {
            best_min = m;
            best = Some(*t);
        }
    }
    best.expect("at least one tetrahedron")
}

/// Samples `field` on `plane`: one pixel per voxel step.
pub fn slice(field: &LevelField, plane: SlicePlane) -> Result<Slice> {
    let dims = field.lattice.dims;
    let inside = |p: [f64; 3]| (0..3).all(|i| p[i] >= -1e-9 && p[i] <= (dims[i] - 1) as f64 + 1e-9);
    let clamp = |p: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|i| p[i].clamp(0.0, (dims[i] - 1) as f64))
    };
    match plane {
        SlicePlane::Axis { axis, index } => {
            if axis > 2 {
                return Err(Error::invalid(format!("axis {axis}: choose x, y or z")));
            }
            if index >= dims[axis] {
                return Err(Error::invalid(format!(
                    "slice index {index}: axis {} has {} samples (0 to {})",
                    ["x", "y", "z"][axis],
                    dims[axis],
                    dims[axis] - 1
                )));
            }
            let (a, b) = free_axes(axis);
            let (width, height) = (dims[a], dims[b]);
            let mut values = Vec::with_capacity(width * height);
            for j in 0..height {
                for i in 0..width {
                    let mut p = [0.0; 3];
                    p[axis] = index as f64;
                    p[a] = i as f64;
                    p[b] = j as f64;
                    values.push(field.value_at(p));
                }
            }
            Ok(Slice {
                width,
                height,
                values,
            })
        }
        SlicePlane::Plane { normal, d } => {
            let len = (normal.iter().map(|c| c * c).sum::<f64>()).sqrt();
            if !(len > 0.0 && len.is_finite() && d.is_finite()) {
                return Err(Error::invalid(format!(
                    "plane {normal:?}, {d}: the normal must be a finite non-zero vector"
                )));
            }
            let n = normal.map(|c| c / len);
            let d = d / len;
            let (u, v) = plane_basis(n);
            let p0 = n.map(|c| c * d);
            let mut ext = [
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ];
            for corner in 0..8 {
                let c: [f64; 3] = std::array::from_fn(|i| {
                    if corner & (1 << i) != 0 {
                        (dims[i] - 1) as f64
                    } else {
                        0.0
                    }
                });
                let r = DVec3::from(c) - DVec3::from(p0);
                let (cu, cv) = (r.dot(u.into()), r.dot(v.into()));
                ext = [
                    ext[0].min(cu),
                    ext[1].max(cu),
                    ext[2].min(cv),
                    ext[3].max(cv),
                ];
            }
            let width = (ext[1] - ext[0]).floor() as usize + 1;
            let height = (ext[3] - ext[2]).floor() as usize + 1;
            let mut values = Vec::with_capacity(width * height);
            let mut hits = 0usize;
            for j in 0..height {
                for i in 0..width {
                    let (a, b) = (ext[0] + i as f64, ext[2] + j as f64);
                    let p: [f64; 3] = std::array::from_fn(|k| p0[k] + a * u[k] + b * v[k]);
                    if inside(p) {
                        hits += 1;
                        values.push(field.value_at(clamp(p)));
                    } else {
                        values.push(f64::NAN);
                    }
                }
            }
            if hits == 0 {
                return Err(Error::invalid(format!(
                    "plane {normal:?}·p = {}: it does not cut the volume box [0,{}]x[0,{}]x[0,{}]",
                    d * len,
                    dims[0] - 1,
                    dims[1] - 1,
                    dims[2] - 1
                )));
            }
            Ok(Slice {
                width,
                height,
                values,
            })
        }
    }
}

/// The image axes of an axis slice.
pub fn free_axes(axis: usize) -> (usize, usize) {
    match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

/// An orthonormal basis `(u, v)` of the plane with unit normal `n`, built
/// from the axis least aligned with `n`.
fn plane_basis(n: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let k = (0..3)
        .min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
        .unwrap();
    let n = DVec3::from(n);
    let mut e = DVec3::ZERO;
    e[k] = 1.0;
    let u = e.cross(n);
    let u = u / u.dot(u).sqrt();
    (u.to_array(), n.cross(u).to_array())
}

/// The image of a slice: `lo ↦` the map's low end, `hi ↦` its high end,
/// white outside the volume; row 0 is `j = 0`; opaque.
pub fn slice_image(s: &Slice, (lo, hi): (f64, f64), map: ColourMap) -> RgbaImage {
    let mut img = RgbaImage::filled(s.width as u32, s.height as u32, [0, 0, 0, 255]);
    let span = if hi > lo { hi - lo } else { 1.0 };
    for j in 0..s.height {
        for i in 0..s.width {
            let v = s.values[i + s.width * j];
            let c = if v.is_nan() {
                [255, 255, 255]
            } else {
                map.colour((v - lo) / span)
            };
            img.set_rgb(i as u32, j as u32, c);
        }
    }
    img
}
