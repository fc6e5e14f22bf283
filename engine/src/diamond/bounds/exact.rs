//! The exact bounds (DESIGN §5) before quantization: [`ExactMeta`], the
//! per-vertex nesting rule [`nest`] (used by the streamed pass), and the
//! entry points of [`DiamondMeta`] that compute and quantize them with the
//! sweep of `super::sweep`.

use super::sweep::exact_entries;
use super::{DiamondMeta, Quantization};
use crate::diamond::{children_at, odd_axes, vertex_offsets, Point};
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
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

/// The nested `(error, lo, hi)` of the diamond centred at `v` (half stride
/// `h`) from its own error `e_own`, the value hulls `hull(p)` of the
/// vertices of its tetrahedra (`v` itself first) and the nested bounds
/// `nested(c)` of its children (see [`crate::diamond::bounds`]).
pub(crate) fn nest(
    lattice: &Lattice,
    v: Point,
    h: u32,
    e_own: f32,
    hull: impl Fn(Point) -> (f32, f32),
    nested: impl Fn(Point) -> (f32, f32, f32),
) -> (f32, f32, f32) {
    let odd = odd_axes(v, h);
    let mut e = e_own;
    let (mut lo, mut hi) = hull(v);
    for d in vertex_offsets(odd) {
        let p = [0, 1, 2].map(|i| v[i] as i64 + d[i] as i64 * h as i64);
        if lattice.contains(p) {
            let (l, u) = hull(p.map(|c| c as u32));
            lo = lo.min(l);
            hi = hi.max(u);
        }
    }
    // At most 8 children, on the stack (a thread-local buffer cost 8% of a
    // streamed encode in its accesses).
    for c in children_at(lattice, v, h, odd) {
        let (ce, cl, cu) = nested(c);
        e = e.max(ce);
        lo = lo.min(cl);
        hi = hi.max(cu);
    }
    (e, lo, hi)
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
