//! Uniform reconstructions: the level-`ℓ` approximation with finer details
//! zeroed (the wavelet route), the subsampled baseline "without wavelets",
//! and the paper's Table 1 RMS errors built on them (DESIGN §2).

use crate::input::volume::Volume;
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::{pad, Lattice};
use crate::wavelet::lifting;
use rayon::prelude::*;

/// Sets every coefficient of level > `level` to zero in place.
pub fn zero_finer_details(lattice: &Lattice, data: &mut [f32], level: u32) {
    let [px, py, _] = lattice.padded;
    data.par_chunks_mut(px * py)
        .enumerate()
        .for_each(|(z, slab)| {
            for y in 0..py {
                for x in 0..px {
                    if lattice.level_of([x as u32, y as u32, z as u32]) > level {
                        slab[x + px * y] = 0.0;
                    }
                }
            }
        });
}

/// The full-resolution padded array obtained by decoding to `level` and
/// then decoding the finer levels with zero details: at octave levels this
/// is the trilinear interpolation of the level's stride-`2^o` grid.
pub fn zero_detail_reconstruction(encoded: &EncodedVolume, level: u32) -> Vec<f32> {
    let lattice = &encoded.lattice;
    let mut a = encoded.approximation(level);
    zero_finer_details(lattice, &mut a, level);
    lifting::decode_levels(lattice, &mut a, level, lattice.finest_level());
    a
}

/// The baseline without wavelets: the original samples on the vertices of
/// level ≤ `level`, interpolated to full resolution by zero-detail decoding.
pub fn subsampled_reconstruction(lattice: &Lattice, padded_input: &[f32], level: u32) -> Vec<f32> {
    let mut a = padded_input.to_vec();
    zero_finer_details(lattice, &mut a, level);
    lifting::decode_levels(lattice, &mut a, level, lattice.finest_level());
    a
}

/// One row of the paper's Table 1.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RmsRow {
    /// `log2` of the downsampling ratio `2^{3o}`.
    pub ratio_log2: u32,
    /// E_RMS with plain subsampling, as a fraction of the range.
    pub rms_without: f64,
    /// E_RMS with the wavelet approximation.
    pub rms_with: f64,
    /// `1 − rms_with / rms_without` (0 when both are 0).
    pub improvement: f64,
}

/// The RMS difference over the original samples between a padded
/// reconstruction and the original volume, divided by `range`.
pub fn rms_over_original(lattice: &Lattice, padded: &[f32], original: &Volume, range: f64) -> f64 {
    let [nx, ny, nz] = lattice.dims;
    let [px, py, _] = lattice.padded;
    let sum: f64 = (0..nz)
        .into_par_iter()
        .map(|z| {
            let mut s = 0.0f64;
            for y in 0..ny {
                let row = &padded[px * (y + py * z)..][..nx];
                let orig = &original.data[nx * (y + ny * z)..][..nx];
                for (a, b) in row.iter().zip(orig) {
                    let d = *a as f64 - *b as f64;
                    s += d * d;
                }
            }
            s
        })
        .sum();
    (sum / (nx * ny * nz) as f64).sqrt() / range
}

/// Table 1 for `volume` encoded as `encoded`: one row per octave level
/// `ℓ = 3(K−o)`, `o = 1 … K` (ratios `2^3 … 2^{3K}`).
pub fn table1(volume: &Volume, encoded: &EncodedVolume) -> Vec<RmsRow> {
    let lattice = &encoded.lattice;
    let padded_input = pad(lattice, &volume.data);
    let range = volume.normalisation_range();
    (1..=lattice.octaves)
        .map(|o| {
            let level = 3 * (lattice.octaves - o);
            let with = zero_detail_reconstruction(encoded, level);
            let without = subsampled_reconstruction(lattice, &padded_input, level);
            let rms_with = rms_over_original(lattice, &with, volume, range);
            let rms_without = rms_over_original(lattice, &without, volume, range);
            let improvement = if rms_without > 0.0 {
                1.0 - rms_with / rms_without
            } else {
                0.0
            };
            RmsRow {
                ratio_log2: 3 * o,
                rms_without,
                rms_with,
                improvement,
            }
        })
        .collect()
}
