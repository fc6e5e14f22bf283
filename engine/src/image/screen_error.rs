//! Measured screen-space error: how far, in pixels, the adaptive surface
//! that a camera sees lies from the full-resolution surface — the check of
//! the selection's promise `ρ = λ_px · e / dist ≤ τ` (DESIGN §5).
//!
//! # Definition
//!
//! Both meshes are ray cast through every pixel centre ([`crate::image::raycast`]).
//! For a pixel where both are hit, at `A` (adaptive) and `F` (full
//! resolution):
//!
//! ```text
//! d   = max( dist(A, S_full), dist(F, S_adaptive) )     world units
//! z   = min( depth(A), depth(F) )                       along the view axis
//! err = λ_px · d / z                                    pixels
//! ```
//!
//! `dist(X, S)` is the exact distance from a point to the nearest point of
//! a mesh (a closest-point query in the BVH), so `d` is a per-pixel,
//! two-sided Hausdorff distance between the surfaces there, and `err` is
//! the length in pixels of that displacement seen side-on: the distance on
//! the image between the projection of `A` and the projection of its
//! nearest full-resolution point when the displacement is parallel to the
//! image plane (exact at the image centre, a few percent larger toward the
//! corners of a 45° view), and an upper bound on the visible shift
//! otherwise.
//!
//! Why not the literal "2D distance between the two hit points": for
//! primary rays `A` and `F` lie on the same ray, so they project to the
//! same pixel and that distance is always 0. The depth difference
//! `|t_A − t_F|` along the ray is no better: at grazing angles it grows
//! without bound for a sub-pixel sideways shift. The nearest-point distance
//! is the quantity the selection's `e` bounds (how far a refinement moves
//! the level set, DESIGN §5), projected the same way (`λ_px / distance`),
//! so "p99 ≤ τ" checks exactly the claim the selection makes. Taking both
//! directions catches detail the adaptive surface lacks as well as detail
//! it invents; `z` uses the nearer point, the conservative choice.
//! Both searches are bounded by `|t_A − t_F|` (each hit point is on the
//! other ray's surface at that distance), so they are cheap where the
//! surfaces agree.
//!
//! Pixels where exactly one mesh is hit (a silhouette that moved, a hole or
//! a piece that only one surface has) have no distance; they are counted
//! instead: `one_sided_fraction` is their number over the pixels that
//! either mesh covers.

use crate::camera::Camera;
use crate::image::raycast::{Pinhole, Scene};
use crate::mesh::Mesh;
use crate::wavelet::encoded::EncodedVolume;
use rayon::prelude::*;

/// The measured error of one view.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ScreenError {
    /// Median (nearest rank) of the per-pixel error over the pixels both
    /// meshes cover, in pixels (0 when there are none); so are the next two.
    pub p50_px: f64,
    /// 99th percentile (nearest rank) of the per-pixel error.
    pub p99_px: f64,
    /// Largest per-pixel error.
    pub max_px: f64,
    /// Pixels exactly one mesh covers, over the pixels either covers.
    pub one_sided_fraction: f64,
    /// Pixels both meshes cover.
    pub both_pixels: usize,
    /// Pixels exactly one mesh covers.
    pub one_sided_pixels: usize,
    /// Pixels of the image.
    pub pixels: usize,
}

/// Per-pixel errors (pixels both meshes cover, in image order) and the
/// number of pixels exactly one of them covers.
pub fn pixel_errors(adaptive: &Scene, full: &Scene, camera: &Camera) -> (Vec<f64>, usize) {
    let pin = Pinhole::new(camera);
    let lambda = pin.lambda_px();
    let eye = pin.eye.map(|c| c as f32);
    let w = camera.width as usize;
    let rows: Vec<(Vec<f64>, usize)> = (0..camera.height as usize)
        .into_par_iter()
        .map(|j| {
            let mut errors = Vec::new();
            let mut one_sided = 0;
            for i in 0..w {
                let d = pin
                    .direction(i as f64 + 0.5, j as f64 + 0.5)
                    .map(|c| c as f32);
                match (adaptive.intersect(eye, d), full.intersect(eye, d)) {
                    (Some(a), Some(f)) => {
                        let along = (a.t - f.t).abs();
                        // Each hit point is on its own surface, `along` from
                        // the other: a bound for both searches (with slack
                        // for rounding; no result means the bound itself).
                        let bound = along * (1.0 + 1e-4) + 1e-6;
                        let to_full = full.nearest(a.point, bound).map_or(along, |(_, d)| d);
                        let to_adaptive =
                            adaptive.nearest(f.point, bound).map_or(along, |(_, d)| d);
                        let dist = to_full.max(to_adaptive).min(along) as f64;
                        let z = pin
                            .depth(a.point.map(|c| c as f64))
                            .min(pin.depth(f.point.map(|c| c as f64)));
                        errors.push(if dist == 0.0 { 0.0 } else { lambda * dist / z });
                    }
                    (None, None) => {}
                    _ => one_sided += 1,
                }
            }
            (errors, one_sided)
        })
        .collect();
    let one_sided = rows.iter().map(|r| r.1).sum();
    (rows.into_iter().flat_map(|r| r.0).collect(), one_sided)
}

/// The measured error of `adaptive` against `full` for `camera`.
pub fn measure(adaptive: &Scene, full: &Scene, camera: &Camera) -> ScreenError {
    let (mut errors, one_sided) = pixel_errors(adaptive, full, camera);
    errors.sort_by(f64::total_cmp);
    let both = errors.len();
    let either = both + one_sided;
    ScreenError {
        p50_px: percentile(&errors, 0.50),
        p99_px: percentile(&errors, 0.99),
        max_px: errors.last().copied().unwrap_or(0.0),
        one_sided_fraction: if either == 0 {
            0.0
        } else {
            one_sided as f64 / either as f64
        },
        both_pixels: both,
        one_sided_pixels: one_sided,
        pixels: camera.width as usize * camera.height as usize,
    }
}

/// Nearest-rank percentile of sorted values: the smallest value with at
/// least a fraction `p` of the values at or below it (0 for none).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (p * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// The reference surface: the uniform extraction at the finest level `3K`
/// (which a τ = 0 selection reproduces exactly, DESIGN §6).
pub fn full_resolution_mesh(encoded: &EncodedVolume, iso: f32) -> Mesh {
    crate::surface::uniform::extract_uniform(encoded, encoded.lattice.finest_level(), iso).0
}
