//! Synthetic scalar fields for demos and tests, sampled on a `size³` grid.
//!
//! Every field is defined on normalised coordinates
//! `u = 2·i/(size−1) − 1 ∈ [−1, 1]` per axis (`i` the sample index), so the
//! same name gives the same shape at any resolution. Volumes are f32 with
//! spacing 1 and origin 0; sample `(i, j, k)` is at world `(i, j, k)`.
//!
//! | name             | definition                                         | iso |
//! |------------------|----------------------------------------------------|-----|
//! | `sphere`         | `1 − ‖u‖`                                           | 0.5 |
//! | `torus`          | `0.25 − dist(u, circle of radius 0.55 in z = 0)`    | 0   |
//! | `marschner-lobb` | Marschner–Lobb, α = 0.25, f_M = 6, in `[0, 1]`      | 0.5 |
//! | `gaussian`       | `exp(−‖u‖²/(2·0.3²))`                               | 0.5 |
//! | `noise`          | 4 octaves of value noise, fixed seed, in `[0, 1]`   | 0.5 |

use crate::error::{Error, Result};
use crate::input::volume::{checked_voxel_count, SampleType, Volume};

/// The grid size used when a name has no `:SIZE` suffix.
pub const DEFAULT_SIZE: usize = 64;

/// Major radius (distance of the core circle from the z axis) of the torus.
pub const TORUS_MAJOR: f64 = 0.55;
/// Minor radius (tube radius) of the torus.
pub const TORUS_MINOR: f64 = 0.25;
/// Marschner–Lobb α.
pub const ML_ALPHA: f64 = 0.25;
/// Marschner–Lobb f_M.
pub const ML_FM: f64 = 6.0;
/// Standard deviation of the Gaussian blob, in `u` units.
pub const GAUSSIAN_SIGMA: f64 = 0.3;
/// Seed of the value noise.
pub const NOISE_SEED: u64 = 0x7e74_a10d_5eed_0001;
/// Lattice cells across `[−1, 1]` of the first noise octave (doubling per octave).
pub const NOISE_BASE_CELLS: f64 = 4.0;
/// Number of noise octaves.
pub const NOISE_OCTAVES: u32 = 4;

/// The synthetic fields of the module table, each a function of `u`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Synthetic {
    /// `f = 1 − |u|`: the level set `f = iso` is a sphere of radius `1 − iso`
    /// (in `u` units) about the centre; see [`sphere_radius_voxels`].
    Sphere,
    /// `f = 0.25 − √((√(ux²+uy²) − 0.55)² + uz²)`: the minor radius minus the
    /// distance to the core circle (radius 0.55 in the plane `uz = 0`). The
    /// level set `f = 0` is the torus of major radius 0.55, minor radius 0.25.
    Torus,
    /// The Marschner–Lobb test function (Marschner & Lobb 1994) on `[−1, 1]³`,
    /// α = 0.25, f_M = 6:
    /// `ρ = (1 − sin(π·uz/2) + α·(1 + ρ_r(√(ux²+uy²)))) / (2(1+α))`,
    /// `ρ_r(r) = cos(2π·f_M·cos(π·r/2))`. Values lie in `[0, 1]`; iso 0.5 is
    /// customary.
    MarschnerLobb,
    /// `f = exp(−|u|²/(2·0.3²))`, 1 at the centre.
    Gaussian,
    /// Deterministic value noise in `[0, 1]`: the weighted mean (weights
    /// 1/2, 1/4, 1/8, 1/16, normalised) of 4 octaves, each a trilinear
    /// interpolation of hashed lattice values in `[0, 1]` (SplitMix64 of the
    /// lattice point, octave and a fixed seed), with 4, 8, 16 and 32 cells
    /// across `[−1, 1]`.
    Noise,
}

impl Synthetic {
    /// All fields, in documentation order.
    pub const ALL: [Synthetic; 5] = [
        Synthetic::Sphere,
        Synthetic::Torus,
        Synthetic::MarschnerLobb,
        Synthetic::Gaussian,
        Synthetic::Noise,
    ];

    /// The name [`Synthetic::parse`] accepts.
    pub fn name(self) -> &'static str {
        match self {
            Synthetic::Sphere => "sphere",
            Synthetic::Torus => "torus",
            Synthetic::MarschnerLobb => "marschner-lobb",
            Synthetic::Gaussian => "gaussian",
            Synthetic::Noise => "noise",
        }
    }

    /// The customary isovalue of the field (see the module table).
    pub fn default_iso(self) -> f32 {
        match self {
            Synthetic::Torus => 0.0,
            _ => 0.5,
        }
    }

    /// Parses `NAME` or `NAME:SIZE` (e.g. `"torus:96"`); the size defaults to
    /// [`DEFAULT_SIZE`] and must be at least 2. Names are case-insensitive.
    pub fn parse(s: &str) -> Result<(Synthetic, usize)> {
        let s = s.trim();
        let (name, size) = match s.split_once(':') {
            Some((n, sz)) => {
                let size: usize = sz.trim().parse().map_err(|_| {
                    Error::invalid(format!(
                        "synthetic field {s:?}: size {sz:?} is not a positive integer"
                    ))
                })?;
                (n.trim(), size)
            }
            None => (s, DEFAULT_SIZE),
        };
        let kind = match name.to_ascii_lowercase().as_str() {
            "sphere" => Synthetic::Sphere,
            "torus" => Synthetic::Torus,
            "marschner-lobb" | "marschner_lobb" | "marschnerlobb" | "ml" => {
                Synthetic::MarschnerLobb
            }
            "gaussian" => Synthetic::Gaussian,
            "noise" => Synthetic::Noise,
            _ => {
                return Err(Error::invalid(format!(
                    "unknown synthetic field {name:?}; known are {}",
                    Synthetic::ALL.map(|k| k.name()).join(", ")
                )))
            }
        };
        if size < 2 {
            return Err(Error::invalid(format!(
                "synthetic field {s:?}: size must be at least 2"
            )));
        }
        let max = crate::limits::MAX_SYNTHETIC_SIZE;
        if size > max {
            return Err(Error::invalid(format!(
                "synthetic field {s:?}: size {size} is over the {max} accepted \
                 (`tetralod synth mixing` writes larger test volumes)"
            )));
        }
        checked_voxel_count([size; 3])?;
        Ok((kind, size))
    }

    /// The field at normalised coordinates `u ∈ [−1, 1]³`.
    pub fn eval(self, u: [f64; 3]) -> f64 {
        let [x, y, z] = u;
        match self {
            Synthetic::Sphere => 1.0 - (x * x + y * y + z * z).sqrt(),
            Synthetic::Torus => {
                let ring = (x * x + y * y).sqrt() - TORUS_MAJOR;
                TORUS_MINOR - (ring * ring + z * z).sqrt()
            }
            Synthetic::MarschnerLobb => marschner_lobb(ml_rho(x, y), ml_sine(z)),
            Synthetic::Gaussian => {
                (-(x * x + y * y + z * z) / (2.0 * GAUSSIAN_SIGMA * GAUSSIAN_SIGMA)).exp()
            }
            Synthetic::Noise => value_noise(u),
        }
    }
}

impl std::fmt::Display for Synthetic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The radial term `ρ_r` of the Marschner–Lobb field, which depends on
/// `x` and `y` alone.
#[inline]
fn ml_rho(x: f64, y: f64) -> f64 {
    use std::f64::consts::PI;
    let r = (x * x + y * y).sqrt();
    (2.0 * PI * ML_FM * (PI * r / 2.0).cos()).cos()
}

/// The axial term `sin(πz/2)` of the Marschner–Lobb field.
#[inline]
fn ml_sine(z: f64) -> f64 {
    (std::f64::consts::PI * z / 2.0).sin()
}

/// The Marschner–Lobb field from its radial and axial terms.
#[inline]
fn marschner_lobb(rho_r: f64, sine_z: f64) -> f64 {
    (1.0 - sine_z + ML_ALPHA * (1.0 + rho_r)) / (2.0 * (1.0 + ML_ALPHA))
}

/// The normalised coordinate `2·i/(size−1) − 1` of sample index `i`.
#[inline]
pub fn normalised(i: usize, size: usize) -> f64 {
    2.0 * i as f64 / (size - 1) as f64 - 1.0
}

/// The analytic radius, in voxels, of the sphere field's level set `iso` on a
/// `size³` grid: `(1 − iso)·(size − 1)/2`, centred at `((size−1)/2, …)`.
pub fn sphere_radius_voxels(size: usize, iso: f64) -> f64 {
    (1.0 - iso) * (size as f64 - 1.0) / 2.0
}

/// Samples `kind` on a `size³` grid (f32, spacing 1, origin 0).
///
/// # Panics
/// If `size < 2` or `size³` samples cannot be addressed; [`Synthetic::parse`]
/// refuses such sizes.
pub fn generate(kind: Synthetic, size: usize) -> Volume {
    assert!(size >= 2, "synthetic volumes need a size of at least 2");
    if kind == Synthetic::MarschnerLobb {
        // Separable: the radial term once per column, the axial once per
        // plane (the same operations as `eval`, so the same samples).
        let u: Vec<f64> = (0..size).map(|i| normalised(i, size)).collect();
        let rho: Vec<f64> = (0..size * size)
            .map(|k| ml_rho(u[k % size], u[k / size]))
            .collect();
        let sine: Vec<f64> = u.iter().map(|&z| ml_sine(z)).collect();
        return Volume::from_fn([size; 3], SampleType::F32, |i, j, k| {
            marschner_lobb(rho[i + size * j], sine[k]) as f32
        })
        .expect("synthetic volume size out of range");
    }
    Volume::from_fn([size; 3], SampleType::F32, |i, j, k| {
        kind.eval([
            normalised(i, size),
            normalised(j, size),
            normalised(k, size),
        ]) as f32
    })
    .expect("synthetic volume size out of range")
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A hashed lattice value in `[0, 1)`.
fn lattice(octave: u32, p: [i64; 3]) -> f64 {
    let mut h = splitmix64(NOISE_SEED ^ octave as u64);
    for c in p {
        h = splitmix64(h ^ c as u64);
    }
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// The lattice values of every octave over `[−1, 1]³`, hashed once: octave
/// `o` has `cells + 2` points per axis (the last one is only ever weighted 0).
fn lattice_tables() -> &'static [Vec<f32>] {
    static TABLES: std::sync::OnceLock<Vec<Vec<f32>>> = std::sync::OnceLock::new();
    TABLES.get_or_init(|| {
        (0..NOISE_OCTAVES)
            .map(|octave| {
                let n = octave_cells(octave) as i64 + 2;
                let mut t = Vec::with_capacity((n * n * n) as usize);
                for z in 0..n {
                    for y in 0..n {
                        for x in 0..n {
                            t.push(lattice(octave, [x, y, z]) as f32);
                        }
                    }
                }
                t
            })
            .collect()
    })
}

fn octave_cells(octave: u32) -> f64 {
    NOISE_BASE_CELLS * (1u64 << octave) as f64
}

fn value_noise(u: [f64; 3]) -> f64 {
    let tables = lattice_tables();
    let mut sum = 0.0;
    let mut total = 0.0;
    let mut weight = 0.5;
    for octave in 0..NOISE_OCTAVES {
        let cells = octave_cells(octave);
        // Position in lattice units: [−1, 1] spans `cells` cells.
        let p = u.map(|c| (c + 1.0) * 0.5 * cells);
        let base = p.map(|c| c.floor());
        let t = [p[0] - base[0], p[1] - base[1], p[2] - base[2]];
        let b = base.map(|c| c as i64);
        let n = cells as i64 + 2;
        let in_table = b.iter().all(|&c| (0..n - 1).contains(&c));
        let mut v = 0.0;
        for corner in 0..8 {
            let d = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
            let mut w = 1.0;
            for a in 0..3 {
                w *= if d[a] == 1 { t[a] } else { 1.0 - t[a] };
            }
            if w != 0.0 {
                let q = [b[0] + d[0], b[1] + d[1], b[2] + d[2]];
                let value = if in_table {
                    tables[octave as usize][(q[0] + n * (q[1] + n * q[2])) as usize] as f64
                } else {
                    lattice(octave, q) as f32 as f64
                };
                v += w * value;
            }
        }
        sum += weight * v;
        total += weight;
        weight *= 0.5;
    }
    (sum / total).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Marschner–Lobb formula written out (Marschner and Lobb 1994).
    fn marschner_lobb_direct([x, y, z]: [f64; 3]) -> f64 {
        use std::f64::consts::PI;
        let r = (x * x + y * y).sqrt();
        let rho_r = (2.0 * PI * ML_FM * (PI * r / 2.0).cos()).cos();
        (1.0 - (PI * z / 2.0).sin() + ML_ALPHA * (1.0 + rho_r)) / (2.0 * (1.0 + ML_ALPHA))
    }

    #[test]
    fn marschner_lobb_is_the_written_out_formula() {
        for u in [
            [0.0, 0.0, 0.0],
            [0.3, -0.7, 0.9],
            [-1.0, 1.0, -1.0],
            [0.11, 0.5, -0.25],
        ] {
            let (got, want) = (Synthetic::MarschnerLobb.eval(u), marschner_lobb_direct(u));
            assert_eq!(got.to_bits(), want.to_bits(), "{u:?}");
        }
    }

    #[test]
    fn generated_samples_are_the_field_at_every_voxel() {
        for kind in [Synthetic::MarschnerLobb, Synthetic::Torus] {
            for size in [2, 7, 24] {
                let v = generate(kind, size);
                for k in 0..size {
                    for j in 0..size {
                        for i in 0..size {
                            let want = kind.eval([i, j, k].map(|c| normalised(c, size))) as f32;
                            let got = v.data[i + size * (j + size * k)];
                            assert_eq!(
                                got.to_bits(),
                                want.to_bits(),
                                "{kind} {size} at {i},{j},{k}"
                            );
                        }
                    }
                }
            }
        }
    }
}
