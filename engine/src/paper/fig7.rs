//! The paper's Figure 7: a 2D Gaussian on `√2` subdivision, shown at the
//! coarsest level reconstructed to full resolution with zero details,
//! (a) the original, (b) with √2-subdivision wavelets
//! ([`crate::paper::planar::subdivision`]), (c) with bilinear B-spline wavelets
//! ([`crate::paper::planar::lifting`]).
//!
//! Samples: `exp(−(x²+y²)/(2σ²))` on `x, y = linspace(−1, 1, n)`, mirror-
//! padded to `(m·2^K+1)²`. Each scheme encodes the padded field, keeps the
//! level-0 coefficients (the stride-`2^K` grid, a downsampling ratio of
//! `2^{2K}`), zeroes every detail and decodes all levels. The deviations are
//! measured on the original `n²` samples: overshoot `max(0, max F − max f)`,
//! undershoot `max(0, min f − min F)`, and the RMS `sqrt(mean((F − f)²))`
//! (absolute: the data's range is 1 up to `exp(−1/σ²)`).

use crate::error::{Error, Result};
use crate::paper::planar::subdivision::SqrtTwoWavelets;
use crate::paper::planar::{lifting, pad, unpad, PlanarGrid};

/// The experiment's parameters (the paper's defaults in `Default`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fig7Params {
    /// Samples per axis.
    pub samples: usize,
    /// The Gaussian's standard deviation σ.
    pub sigma: f64,
    /// `K`.
    pub octaves: u32,
    /// The averaging weight α of the √2-subdivision wavelets.
    pub alpha: f64,
}

impl Default for Fig7Params {
    fn default() -> Self {
        Fig7Params {
            samples: 64,
            sigma: 0.25,
            octaves: 3,
            alpha: 0.5,
        }
    }
}

/// How a reconstruction departs from the original.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Deviation {
    /// How far the maximum rises above the original maximum (0 if not).
    pub overshoot: f64,
    /// How far the minimum falls below the original minimum (0 if not).
    pub undershoot: f64,
    /// `sqrt(mean((F − f)²))` over the original samples.
    pub rms: f64,
}

/// The three panels and their deviations.
#[derive(Clone, Debug)]
pub struct Fig7 {
    /// The parameters the figure was made with.
    pub params: Fig7Params,
    /// The padded grid of the √2-subdivision hierarchy.
    pub grid: PlanarGrid,
    /// `x` (and `y`) of sample `i`: `−1 + 2i/(n−1)`.
    pub coordinates: Vec<f64>,
    /// (a): the samples, `n²`, x fastest.
    pub original: Vec<f64>,
    /// (b): the √2-subdivision-wavelet reconstruction at level 0.
    pub sqrt2: Vec<f64>,
    /// (c): the bilinear B-spline reconstruction at level 0.
    pub bspline: Vec<f64>,
    /// How far (b) departs from (a).
    pub deviation_sqrt2: Deviation,
    /// How far (c) departs from (a).
    pub deviation_bspline: Deviation,
}

/// `linspace(−1, 1, n)`.
pub fn linspace(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| -1.0 + 2.0 * i as f64 / (n - 1) as f64)
        .collect()
}

/// `exp(−(x²+y²)/(2σ²))` on the `linspace(−1, 1, n)²` grid, x fastest.
pub fn gaussian(n: usize, sigma: f64) -> Vec<f64> {
    let c = linspace(n);
    let mut out = Vec::with_capacity(n * n);
    for y in &c {
        for x in &c {
            out.push((-(x * x + y * y) / (2.0 * sigma * sigma)).exp());
        }
    }
    out
}

/// Deviation of `recon` from `original` (same length).
pub fn deviation(original: &[f64], recon: &[f64]) -> Deviation {
    let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let sq: f64 = original
        .iter()
        .zip(recon)
        .map(|(a, b)| (a - b) * (a - b))
        .sum();
    Deviation {
        overshoot: (max(recon) - max(original)).max(0.0),
        undershoot: (min(original) - min(recon)).max(0.0),
        rms: (sq / original.len() as f64).sqrt(),
    }
}

/// Zeroes every coefficient of level > `level` (the details).
fn zero_details(grid: &PlanarGrid, data: &mut [f64], level: u32) {
    for y in 0..grid.padded[1] as u32 {
        for x in 0..grid.padded[0] as u32 {
            if grid.level_of([x, y]) > level {
                data[grid.index([x, y])] = 0.0;
            }
        }
    }
}

/// The bilinear B-spline reconstruction of `padded` from its level-0
/// coefficients with zero details (padded, full resolution).
pub fn bspline_coarsest(grid: &PlanarGrid, padded: &[f64]) -> Vec<f64> {
    let mut a = padded.to_vec();
    lifting::encode(grid, &mut a);
    zero_details(grid, &mut a, 0);
    lifting::decode(grid, &mut a);
    a
}

/// The √2-subdivision-wavelet reconstruction of `padded` from its level-0
/// coefficients with zero details (padded, full resolution).
pub fn sqrt2_coarsest(grid: &PlanarGrid, scheme: &SqrtTwoWavelets, padded: &[f64]) -> Vec<f64> {
    let mut a = padded.to_vec();
    scheme.encode(grid, &mut a);
    zero_details(grid, &mut a, 0);
    scheme.decode_levels(grid, &mut a, 0, grid.finest_level());
    a
}

/// Runs the experiment.
pub fn run(params: Fig7Params) -> Result<Fig7> {
    if params.samples < 2 {
        return Err(Error::invalid(format!(
            "samples {}: need at least 2 per axis",
            params.samples
        )));
    }
    if !(params.sigma > 0.0 && params.sigma.is_finite()) {
        return Err(Error::invalid(format!(
            "sigma {}: must be positive",
            params.sigma
        )));
    }
    let scheme = SqrtTwoWavelets::new(params.alpha)?;
    let n = params.samples;
    let grid = PlanarGrid::new([n, n], params.octaves)?;
    let original = gaussian(n, params.sigma);
    let padded = pad(&grid, &original);
    let sqrt2 = unpad(&grid, &sqrt2_coarsest(&grid, &scheme, &padded));
    let bspline = unpad(&grid, &bspline_coarsest(&grid, &padded));
    Ok(Fig7 {
        params,
        grid,
        coordinates: linspace(n),
        deviation_sqrt2: deviation(&original, &sqrt2),
        deviation_bspline: deviation(&original, &bspline),
        original,
        sqrt2,
        bspline,
    })
}
