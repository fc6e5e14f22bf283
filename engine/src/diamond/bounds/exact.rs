//! The exact bounds (DESIGN §5) before quantization: [`ExactMeta`] and the
//! entry points of [`DiamondMeta`] that compute and quantize them with the
//! sweep of `super::sweep`.

use super::sweep::exact_entries;
use super::{DiamondMeta, Quantization};
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::transform::Transform;
use rayon::prelude::*;

/// The metadata before quantization (f32 per vertex and field), as
/// [`DiamondMeta::compute_exact`] computes it; entries of level-0 vertices
/// are error 0 and the empty range `[+∞, −∞]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ExactMeta {
    /// Nested object-space error, world units.
    pub error: Vec<f32>,
    /// Nested value range, lower end.
    pub range_lo: Vec<f32>,
    /// Nested value range, upper end.
    pub range_hi: Vec<f32>,
}

impl DiamondMeta {
    /// Computes the bounds of every diamond of `encoded` and quantizes them
    /// (the exact bounds of [`DiamondMeta::compute_exact`] on the grids
    /// [`Quantization::fit`] chooses; integer grids for the integer
    /// transform).
    pub fn compute(encoded: &EncodedVolume) -> Self {
        Self::compute_with_progress(encoded, |_, _| {})
    }

    /// [`DiamondMeta::compute`], calling `progress(steps_done, steps)` as it
    /// goes (two passes over the levels).
    pub fn compute_with_progress(encoded: &EncodedVolume, progress: impl FnMut(u32, u32)) -> Self {
        let (entries, hull) = exact_entries(encoded, progress);
        let quant = Quantization::fit_hull(hull);
        let quant = match encoded.transform {
            Transform::F32 => quant,
            Transform::Integer => quant.with_integer_grid(),
        };
        Self::quantize_with(&encoded.lattice, encoded.spacing, &entries[..], quant)
    }

    /// Computes the exact (unquantized) bounds of every diamond of
    /// `encoded` (one decoding pass level by level, then one nesting pass
    /// finest to coarsest).
    pub fn compute_exact(encoded: &EncodedVolume) -> ExactMeta {
        let (entries, _) = exact_entries(encoded, |_, _| {});
        ExactMeta {
            error: entries.par_iter().map(|e| e[0]).collect(),
            range_lo: entries.par_iter().map(|e| e[1]).collect(),
            range_hi: entries.par_iter().map(|e| e[2]).collect(),
        }
    }
}
