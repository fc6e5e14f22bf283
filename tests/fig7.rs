//! Figure 7: both 2D schemes reconstruct exactly with all details; the
//! reported over/undershoot and RMS equal an independent computation; and
//! the B-spline zero-detail reconstruction is the bilinear interpolation of
//! its coarse values.

use tetralod::paper::fig7::{self, Fig7Params};
use tetralod::paper::planar::subdivision::SqrtTwoWavelets;
use tetralod::paper::planar::{lifting, pad, PlanarGrid};
use tetralod_tests::Rng;

use crate::planar_reference::{bilinear_from_coarse, direct_encode, sqrt2_coarsest};

/// Over/undershoot and RMS written out from their definitions on the
/// `n × n` original part of padded arrays.
fn independent_deviation(n: usize, px: usize, original: &[f64], padded_recon: &[f64]) -> [f64; 3] {
    let (mut fmax, mut fmin, mut rmax, mut rmin, mut sq) =
        (f64::MIN, f64::MAX, f64::MIN, f64::MAX, 0.0);
    for y in 0..n {
        for x in 0..n {
            let f = original[x + n * y];
            let r = padded_recon[x + px * y];
            fmax = fmax.max(f);
            fmin = fmin.min(f);
            rmax = rmax.max(r);
            rmin = rmin.min(r);
            sq += (f - r) * (f - r);
        }
    }
    [
        (rmax - fmax).max(0.0),
        (fmin - rmin).max(0.0),
        (sq / (n * n) as f64).sqrt(),
    ]
}

/// The Gaussian of the experiment, from its formula.
fn gaussian(n: usize, sigma: f64) -> Vec<f64> {
    let c = |i: usize| -1.0 + 2.0 * i as f64 / (n - 1) as f64;
    let mut out = Vec::new();
    for y in 0..n {
        for x in 0..n {
            out.push((-(c(x).powi(2) + c(y).powi(2)) / (2.0 * sigma * sigma)).exp());
        }
    }
    out
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-12 + 1e-9 * b.abs(),
        "{what}: {a} vs {b}"
    );
}

#[test]
fn both_schemes_reconstruct_exactly_with_all_details() {
    let mut rng = Rng::new(11);
    for (n, k) in [(64usize, 3u32), (40, 2), (33, 5)] {
        let grid = PlanarGrid::new([n, n], k).unwrap();
        let field: Vec<f64> = (0..n * n).map(|_| rng.uniform()).collect();
        let padded = pad(&grid, &field);
        let mut c = padded.clone();
        lifting::encode(&grid, &mut c);
        lifting::decode(&grid, &mut c);
        for (a, b) in c.iter().zip(&padded) {
            assert!((a - b).abs() < 1e-12);
        }
        for alpha in [0.5, 0.3, 1.0] {
            let s = SqrtTwoWavelets::new(alpha).unwrap();
            let mut c = padded.clone();
            s.encode(&grid, &mut c);
            assert!(c.iter().zip(&padded).any(|(a, b)| (a - b).abs() > 1e-6));
            s.decode_levels(&grid, &mut c, 0, grid.finest_level());
            for (a, b) in c.iter().zip(&padded) {
                assert!((a - b).abs() < 1e-9, "n {n} alpha {alpha}: {a} vs {b}");
            }
        }
    }
    assert!(SqrtTwoWavelets::new(0.0).is_err());
}

#[test]
fn reported_deviations_match_an_independent_computation() {
    for params in [
        Fig7Params::default(),
        Fig7Params {
            samples: 50,
            sigma: 0.4,
            octaves: 2,
            alpha: 0.7,
        },
    ] {
        let fig = fig7::run(params).unwrap();
        let n = params.samples;
        let original = gaussian(n, params.sigma);
        for (a, b) in fig.original.iter().zip(&original) {
            close(*a, *b, "samples");
        }
        let grid = PlanarGrid::new([n, n], params.octaves).unwrap();
        let px = grid.padded[0];
        let padded = pad(&grid, &original);
        // (b) from the direct √2-subdivision implementation.
        let b = sqrt2_coarsest(grid.padded, params.octaves, params.alpha, &padded);
        let [o, u, r] = independent_deviation(n, px, &original, &b);
        close(fig.deviation_sqrt2.overshoot, o, "b overshoot");
        close(fig.deviation_sqrt2.undershoot, u, "b undershoot");
        close(fig.deviation_sqrt2.rms, r, "b rms");
        // (c) as bilinear interpolation of the directly encoded coarse values.
        let coarse = direct_encode(grid.padded, params.octaves, &padded);
        let c = bilinear_from_coarse(grid.padded, 1 << params.octaves, &coarse);
        let [o, u, r] = independent_deviation(n, px, &original, &c);
        close(fig.deviation_bspline.overshoot, o, "c overshoot");
        close(fig.deviation_bspline.undershoot, u, "c undershoot");
        close(fig.deviation_bspline.rms, r, "c rms");
        assert!(fig.deviation_sqrt2.rms > 0.0 && fig.deviation_bspline.rms > 0.0);
    }
}

#[test]
fn bspline_zero_detail_reconstruction_is_bilinear_in_the_coarse_values() {
    let mut rng = Rng::new(2);
    for (n, k) in [(64usize, 3u32), (29, 2)] {
        let grid = PlanarGrid::new([n, n], k).unwrap();
        let field: Vec<f64> = (0..n * n).map(|_| rng.uniform()).collect();
        let padded = pad(&grid, &field);
        let got = fig7::bspline_coarsest(&grid, &padded);
        let mut coarse = padded.clone();
        lifting::encode(&grid, &mut coarse);
        let want = bilinear_from_coarse(grid.padded, 1 << k, &coarse);
        for (i, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!((a - b).abs() < 1e-12, "n {n} point {i}: {a} vs {b}");
        }
        // So it never leaves the range of its coarse values.
        let s = 1usize << k;
        let coarse_values: Vec<f64> = (0..grid.padded[1])
            .step_by(s)
            .flat_map(|y| (0..grid.padded[0]).step_by(s).map(move |x| (x, y)))
            .map(|(x, y)| coarse[grid.index([x as u32, y as u32])])
            .collect();
        let hi = coarse_values.iter().copied().fold(f64::MIN, f64::max);
        let lo = coarse_values.iter().copied().fold(f64::MAX, f64::min);
        assert!(got.iter().all(|&v| v <= hi + 1e-12 && v >= lo - 1e-12));
    }
}
