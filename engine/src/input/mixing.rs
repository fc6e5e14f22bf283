//! A Richtmyer–Meshkov-like turbulent mixing layer, streamed to disk as a
//! raw u8 volume of any size: large test data without large fixtures.
//!
//! The field is defined on normalised coordinates `u = i/(n−1) ∈ [0, 1]` per
//! axis (`i` the sample index, `n` the samples on that axis), so any dims give
//! the same shape at a different resolution. It is a pure, deterministic
//! function of `u` ([`mixing_value`]):
//!
//! * the **interface height** `h(x, y) = 0.5 + A · Σₖ 2^(−k·H)·nₖ(x, y) / Σₖ 2^(−k·H)`
//!   with `A =` [`INTERFACE_AMPLITUDE`], Hurst exponent `H =` [`HURST`] and
//!   [`INTERFACE_OCTAVES`] octaves `nₖ ∈ [−1, 1]` of smooth (C¹) 2D value
//!   noise with [`INTERFACE_BASE_CELLS`]`·2^k` cells across `[0, 1]`; so
//!   `|h − 0.5| ≤ A`;
//! * the **mixing-zone half-thickness** `w(x, y) ∈ [THICKNESS_MIN, THICKNESS_MIN + THICKNESS_VARIATION]`,
//!   itself smooth value noise;
//! * inside the zone, **turbulent fluctuations**: 3D value noise
//!   `τ(u) ∈ [−1, 1]` ([`TURBULENCE_OCTAVES`] octaves from
//!   [`TURBULENCE_BASE_CELLS`] cells) displaces the interface
//!   (`s = (z − h)/w + D·τ`, `D =` [`TURBULENCE_DISPLACEMENT`]) and adds a
//!   bounded fluctuation `F·τ'·4t(1−t)` (`F =` [`TURBULENCE_FLUCTUATION`]);
//! * the value ("entropy") is `255·(1 − t) + F·τ'·4t(1−t)`, `t = smoothstep(−1, 1, s)`,
//!   rounded and clamped to `0..=255`: the **heavy fluid (255) lies below**
//!   the interface (small z), the **light fluid (0) above** it.
//!
//! [`write_mixing_raw`] writes the volume z-slice by z-slice (x fastest, then
//! y, then z: the layout [`crate::input::raw`] reads with `--dims X,Y,Z --type
//! u8`), holding one slice plus the precomputed interface plane in memory
//! ([`working_set_bytes`]), never the volume.

use crate::error::{Error, Result};
use crate::input::volume::checked_voxel_count;
use crate::store::atomic_write::write_atomically;
use rayon::prelude::*;
use std::io::Write;
use std::path::Path;
use std::sync::OnceLock;

/// Largest displacement of the interface from mid-depth, in `u` units.
pub const INTERFACE_AMPLITUDE: f64 = 0.12;
/// Hurst exponent of the interface: octave `k` has weight `2^(−k·H)`.
pub const HURST: f64 = 0.7;
/// Octaves of the interface height.
pub const INTERFACE_OCTAVES: u32 = 6;
/// Noise cells across `[0, 1]` of the first interface octave (doubling per octave).
pub const INTERFACE_BASE_CELLS: usize = 4;
/// Smallest half-thickness of the mixing zone, in `u` units.
pub const THICKNESS_MIN: f64 = 0.04;
/// Range of the half-thickness above [`THICKNESS_MIN`].
pub const THICKNESS_VARIATION: f64 = 0.05;
/// Noise cells across `[0, 1]` of the thickness field (2 octaves).
pub const THICKNESS_BASE_CELLS: usize = 3;
/// Octaves of the 3D turbulence.
pub const TURBULENCE_OCTAVES: u32 = 3;
/// Noise cells across `[0, 1]` of the first turbulence octave.
pub const TURBULENCE_BASE_CELLS: usize = 12;
/// Interface displacement by turbulence, in units of the half-thickness.
pub const TURBULENCE_DISPLACEMENT: f64 = 0.8;
/// Peak additive fluctuation, in u8 units, at the centre of the zone.
pub const TURBULENCE_FLUCTUATION: f64 = 40.0;
/// Seed of every noise table.
pub const MIXING_SEED: u64 = 0x6d69_7869_6e67_5eed;

/// Bytes of the writer's buffer (see [`crate::store::atomic_write`]).
const WRITE_BUFFER_BYTES: usize = 1 << 20;

/// The field value at normalised coordinates `u ∈ [0, 1]³` (clamped into it):
/// 255 in the heavy fluid below the interface, 0 in the light fluid above.
pub fn mixing_value(u: [f64; 3]) -> u8 {
    let u = u.map(|c| if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) });
    let (h, w) = interface(u[0], u[1]);
    value_at(u, h, w)
}

/// The interface height `h(x, y)` and the zone half-thickness `w(x, y)`, in
/// `u` units, at `x, y ∈ [0, 1]`.
pub fn interface(x: f64, y: f64) -> (f64, f64) {
    let t = tables();
    let mut sum = 0.0;
    let mut total = 0.0;
    for (k, table) in t.height.iter().enumerate() {
        let weight = (-(k as f64) * HURST).exp2();
        sum += weight * (2.0 * table.sample2(x, y) - 1.0);
        total += weight;
    }
    let h = 0.5 + INTERFACE_AMPLITUDE * sum / total;
    let m = (2.0 * t.thickness[0].sample2(x, y) + t.thickness[1].sample2(x, y)) / 3.0;
    (h, THICKNESS_MIN + THICKNESS_VARIATION * m)
}

fn value_at(u: [f64; 3], h: f64, w: f64) -> u8 {
    let s0 = (u[2] - h) / w;
    // Beyond this the displaced s stays outside [−1, 1]: pure fluid.
    let reach = 1.0 + TURBULENCE_DISPLACEMENT;
    if s0 <= -reach {
        return 255;
    }
    if s0 >= reach {
        return 0;
    }
    let (tau, tau2) = turbulence(u);
    let s = s0 + TURBULENCE_DISPLACEMENT * tau;
    let t = smoothstep(s);
    let v = 255.0 * (1.0 - t) + TURBULENCE_FLUCTUATION * tau2 * 4.0 * t * (1.0 - t);
    v.round().clamp(0.0, 255.0) as u8
}

/// `3a² − 2a³` of `a = (s + 1)/2` clamped to `[0, 1]`.
fn smoothstep(s: f64) -> f64 {
    let a = ((s + 1.0) * 0.5).clamp(0.0, 1.0);
    a * a * (3.0 - 2.0 * a)
}

/// Two independent turbulence samples in `[−1, 1]`.
fn turbulence(u: [f64; 3]) -> (f64, f64) {
    let t = tables();
    let mut a = 0.0;
    let mut b = 0.0;
    let mut total = 0.0;
    let mut weight = 1.0;
    for k in 0..TURBULENCE_OCTAVES as usize {
        a += weight * (2.0 * t.turbulence[2 * k].sample3(u) - 1.0);
        b += weight * (2.0 * t.turbulence[2 * k + 1].sample3(u) - 1.0);
        total += weight;
        weight *= 0.5;
    }
    (a / total, b / total)
}

/// The bytes [`write_mixing_raw`] holds while writing `dims`: one u8 z-slice,
/// the interface plane (two f32 per column) and the write buffer, plus the
/// fixed noise tables. Independent of `dims[2]`.
pub fn working_set_bytes(dims: [usize; 3]) -> usize {
    let plane = dims[0].saturating_mul(dims[1]);
    plane.saturating_mul(1 + 8) + WRITE_BUFFER_BYTES + tables().bytes()
}

/// Checks `dims` for [`write_mixing_raw`]: at least 2 samples per axis and a
/// sample count that can be addressed. Returns the byte count of the file.
pub fn check_mixing_dims(dims: [usize; 3]) -> Result<u64> {
    if dims.iter().any(|&d| d < 2) {
        return Err(Error::invalid(format!(
            "mixing layer dims {}x{}x{}: every dimension must be at least 2",
            dims[0], dims[1], dims[2]
        )));
    }
    Ok(checked_voxel_count(dims)? as u64)
}

/// Writes the mixing layer sampled on `dims` to `path` as raw u8 (x fastest,
/// then y, then z; no header), atomically. Each z-slice is computed in
/// parallel and written before the next is computed, so memory stays at
/// [`working_set_bytes`] whatever the depth. `progress(done, total)` is called
/// after each slice with the slices written so far and `dims[2]`.
pub fn write_mixing_raw(
    path: &Path,
    dims: [usize; 3],
    mut progress: impl FnMut(usize, usize),
) -> Result<()> {
    check_mixing_dims(dims)?;
    let [nx, ny, nz] = dims;
    let coord = |i: usize, n: usize| i as f64 / (n - 1) as f64;
    // The interface plane, row by row: (h, w) per column, as f32.
    let mut plane = vec![(0.0f32, 0.0f32); nx * ny];
    plane.par_chunks_mut(nx).enumerate().for_each(|(y, row)| {
        let uy = coord(y, ny);
        for (x, hw) in row.iter_mut().enumerate() {
            let (h, w) = interface(coord(x, nx), uy);
            *hw = (h as f32, w as f32);
        }
    });
    let mut slice = vec![0u8; nx * ny];
    write_atomically(path, |out| {
        for z in 0..nz {
            let uz = coord(z, nz);
            slice
                .par_chunks_mut(nx)
                .zip(plane.par_chunks(nx))
                .enumerate()
                .for_each(|(y, (row, hws))| {
                    let uy = coord(y, ny);
                    for (x, (v, &(h, w))) in row.iter_mut().zip(hws).enumerate() {
                        *v = value_at([coord(x, nx), uy, uz], h as f64, w as f64);
                    }
                });
            out.write_all(&slice)?;
            progress(z + 1, nz);
        }
        Ok(())
    })
}

/// Hashed lattice values in `[0, 1)` over `[0, 1]^D` with `cells` cells per
/// axis (`cells + 2` points, the last only ever weighted 0).
struct Table {
    cells: usize,
    values: Vec<f32>,
}

impl Table {
    fn new(seed: u64, cells: usize, dim: u32) -> Self {
        let n = cells + 2;
        let count = n.pow(dim);
        let values = (0..count)
            .map(|i| {
                let mut h = splitmix64(seed);
                let mut rest = i;
                for _ in 0..dim {
                    h = splitmix64(h ^ (rest % n) as u64);
                    rest /= n;
                }
                ((h >> 11) as f64 / (1u64 << 53) as f64) as f32
            })
            .collect();
        Table { cells, values }
    }

    /// Lattice position, cell index and C¹ fade weight along one axis.
    #[inline]
    fn locate(&self, c: f64) -> (usize, f64) {
        let p = c * self.cells as f64;
        let b = (p.floor().max(0.0) as usize).min(self.cells);
        let t = (p - b as f64).clamp(0.0, 1.0);
        (b, t * t * (3.0 - 2.0 * t))
    }

    fn sample2(&self, x: f64, y: f64) -> f64 {
        let n = self.cells + 2;
        let (bx, tx) = self.locate(x);
        let (by, ty) = self.locate(y);
        let v = |i: usize, j: usize| self.values[i + n * j] as f64;
        let lo = v(bx, by) + tx * (v(bx + 1, by) - v(bx, by));
        let hi = v(bx, by + 1) + tx * (v(bx + 1, by + 1) - v(bx, by + 1));
        lo + ty * (hi - lo)
    }

    fn sample3(&self, u: [f64; 3]) -> f64 {
        let n = self.cells + 2;
        let (bx, tx) = self.locate(u[0]);
        let (by, ty) = self.locate(u[1]);
        let (bz, tz) = self.locate(u[2]);
        let v = |i: usize, j: usize, k: usize| self.values[i + n * (j + n * k)] as f64;
        let lerp = |a: f64, b: f64, t: f64| a + t * (b - a);
        let plane = |k: usize| {
            let lo = lerp(v(bx, by, k), v(bx + 1, by, k), tx);
            let hi = lerp(v(bx, by + 1, k), v(bx + 1, by + 1, k), tx);
            lerp(lo, hi, ty)
        };
        lerp(plane(bz), plane(bz + 1), tz)
    }
}

struct Tables {
    height: Vec<Table>,
    thickness: [Table; 2],
    /// Two independent tables per octave.
    turbulence: Vec<Table>,
}

impl Tables {
    fn bytes(&self) -> usize {
        self.height
            .iter()
            .chain(&self.thickness)
            .chain(&self.turbulence)
            .map(|t| 4 * t.values.len())
            .sum()
    }
}

fn tables() -> &'static Tables {
    static TABLES: OnceLock<Tables> = OnceLock::new();
    TABLES.get_or_init(|| {
        let seed =
            |stream: u64, octave: u32| splitmix64(MIXING_SEED ^ (stream << 32) ^ octave as u64);
        Tables {
            height: (0..INTERFACE_OCTAVES)
                .map(|k| Table::new(seed(1, k), INTERFACE_BASE_CELLS << k, 2))
                .collect(),
            thickness: [
                Table::new(seed(2, 0), THICKNESS_BASE_CELLS, 2),
                Table::new(seed(2, 1), THICKNESS_BASE_CELLS * 2, 2),
            ],
            turbulence: (0..2 * TURBULENCE_OCTAVES)
                .map(|i| Table::new(seed(3, i), TURBULENCE_BASE_CELLS << (i / 2), 3))
                .collect(),
        }
    })
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pure_fluids_far_from_the_interface() {
        assert_eq!(mixing_value([0.3, 0.7, 0.0]), 255);
        assert_eq!(mixing_value([0.3, 0.7, 1.0]), 0);
        // Out-of-range and NaN coordinates are clamped, not a panic.
        assert_eq!(mixing_value([-3.0, f64::NAN, 5.0]), 0);
    }

    #[test]
    fn interface_stays_within_its_amplitude() {
        for i in 0..=50 {
            for j in 0..=50 {
                let (h, w) = interface(i as f64 / 50.0, j as f64 / 50.0);
                assert!((h - 0.5).abs() <= INTERFACE_AMPLITUDE + 1e-12);
                assert!((THICKNESS_MIN..=THICKNESS_MIN + THICKNESS_VARIATION).contains(&w));
            }
        }
    }

    #[test]
    fn bad_dims_are_refused() {
        let e = check_mixing_dims([1, 4, 4]).unwrap_err().to_string();
        assert!(e.contains("at least 2"), "{e}");
        let e = check_mixing_dims([1 << 30, 1 << 30, 1 << 30])
            .unwrap_err()
            .to_string();
        assert!(e.contains("overflow"), "{e}");
        assert_eq!(check_mixing_dims([3, 4, 5]).unwrap(), 60);
    }

    #[test]
    fn working_set_ignores_depth() {
        assert_eq!(
            working_set_bytes([64, 64, 8]),
            working_set_bytes([64, 64, 1 << 20])
        );
    }
}
