//! Per-diamond refinement bounds (DESIGN §5), computed once when encoding:
//! a nested object-space error (a length, world units), a conservative
//! nested value range, and nested bounding spheres. This module holds their
//! definitions (the reference the store format relies on) and the table
//! [`DiamondMeta`]; `exact` computes the bounds, `own_error` the own error
//! of one diamond, `quantize` their 5-byte form.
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
//!   A diamond with children has every vertex of its tetrahedra (its centre
//!   too) among the vertices of some child's, so its range is also the hull
//!   of its children's ranges alone, which is how the sweep computes it;
//!   only childless diamonds (edges of the finest octave) read the hulls.
//! - **Nested sphere**: centred at `v` with radius `R(v)` covering the
//!   diamond's vertices and the children's spheres. The geometry is
//!   self-similar, so `R` depends only on the class and the octave:
//!   `R_edge(o) = max(√2·h, √3/2·h + R_cube(o−1))`,
//!   `R_face(o) = max(√2·h, h + R_edge(o))`,
//!   `R_cube(o) = max(√3·h, h + R_face(o))` (`h = 2^o`, index units, times
//!   the largest spacing for world units; diamonds clipped by the box only
//!   get smaller, so the bound stays nested). The radii are arithmetic
//!   (`diamond::geometry`), recomputed rather than stored.
//!
//! # Quantization
//!
//! The error and range are computed in f32/f64 ([`ExactMeta`]) and then
//! quantized to 5 bytes a vertex, the same in memory and in a store: a u8
//! error code on a logarithmic grid rounded up, and two u16 range codes on a
//! uniform grid over the volume's range hull (of 256 integer codes for the
//! integer transform), lo rounded down and hi rounded up (see
//! [`Quantization`]). The decoded bounds contain the exact ones, and
//! since every rounding is monotone, nested exact bounds give nested decoded
//! bounds: the split predicate stays monotone.

mod exact;
#[cfg(test)]
mod own_error;
mod quantize;
#[cfg(test)]
mod reference;
mod sweep;

pub(crate) use sweep::{par_bands, Entry, NaNs, NestSource, Nesting, OwnErrors, Planes, BAND_ROWS};

pub use exact::ExactMeta;
pub(crate) use quantize::{unpack, EntryCoder, MetaHull};
pub use quantize::{Quantization, EMPTY_RANGE, META_CODE_BYTES, NO_DIAMOND};

use crate::diamond::{Diamond, SphereRadii};
use crate::wavelet::lattice::Lattice;
use quantize::pack;

/// The refinement bounds of every diamond, indexed by the padded linear
/// index of its centre, quantized (see [`Quantization`]): 5 bytes a vertex,
/// laid out as in a store (entries of level-0 vertices are [`NO_DIAMOND`]).
#[derive(Clone, Debug, PartialEq)]
pub struct DiamondMeta {
    codes: Vec<[u8; META_CODE_BYTES]>,
    quant: Quantization,
    /// Decoded value of each error code.
    error_table: [f32; 256],
    /// `R` per octave and class, world units.
    radius: SphereRadii<f32>,
}

impl DiamondMeta {
    /// Rebuilds the bounds from stored codes, per vertex the 5 bytes of
    /// [`DiamondMeta::code_bytes`] (the sphere radii are arithmetic and
    /// recomputed). Panics unless there is one entry per padded index and
    /// `quant` is valid.
    pub fn from_code_bytes(
        lattice: &Lattice,
        spacing: [f64; 3],
        quant: Quantization,
        codes: Vec<[u8; META_CODE_BYTES]>,
    ) -> Self {
        assert_eq!(codes.len(), lattice.padded_len());
        assert!(quant.is_valid(), "invalid quantization {quant:?}");
        DiamondMeta {
            codes,
            quant,
            error_table: quant.error_table(),
            radius: SphereRadii::world_units(lattice.octaves, spacing),
        }
    }

    /// Rebuilds the bounds from per-vertex codes (see
    /// [`DiamondMeta::from_code_bytes`]).
    pub fn from_codes(
        lattice: &Lattice,
        spacing: [f64; 3],
        quant: Quantization,
        error_codes: &[u8],
        lo_codes: &[u16],
        hi_codes: &[u16],
    ) -> Self {
        assert!(error_codes.len() == lo_codes.len() && hi_codes.len() == lo_codes.len());
        let codes = (0..error_codes.len())
            .map(|i| pack(error_codes[i], lo_codes[i], hi_codes[i]))
            .collect();
        Self::from_code_bytes(lattice, spacing, quant, codes)
    }

    /// Entries (the padded grid's points).
    pub fn len(&self) -> usize {
        self.codes.len()
    }

    /// Whether the table has no entries.
    pub fn is_empty(&self) -> bool {
        self.codes.is_empty()
    }

    /// The quantization grids.
    pub fn quantization(&self) -> Quantization {
        self.quant
    }

    /// The codes `(error, range lo, range hi)` of padded index `i`.
    #[inline]
    pub fn codes(&self, i: usize) -> (u8, u16, u16) {
        unpack(self.codes[i])
    }

    /// Asks the cache for the codes of padded index `i` ahead of their use
    /// (a hint: nothing is read).
    #[inline(always)]
    pub(crate) fn prefetch(&self, i: usize) {
        crate::prefetch::prefetch(&self.codes, i);
    }

    /// Every entry's code bytes (error code, lo code, hi code, little
    /// endian), as a store holds them.
    pub fn code_bytes(&self) -> &[[u8; META_CODE_BYTES]] {
        &self.codes
    }

    /// The decoded nested error (world units, `≥` the exact one) of padded
    /// index `i`.
    #[inline]
    pub fn error(&self, i: usize) -> f32 {
        self.error_table[self.codes[i][0] as usize]
    }

    /// Whether the range of padded index `i` is empty (no diamond).
    #[inline]
    pub fn range_is_empty(&self, i: usize) -> bool {
        let (_, lo, hi) = self.codes(i);
        (lo, hi) == EMPTY_RANGE
    }

    /// The decoded nested range `(lo, hi)` of padded index `i`, containing
    /// the exact one; `(+∞, −∞)` when empty.
    #[inline]
    pub fn range(&self, i: usize) -> (f32, f32) {
        let (_, lo, hi) = self.codes(i);
        if (lo, hi) == EMPTY_RANGE {
            (f32::INFINITY, f32::NEG_INFINITY)
        } else {
            (self.quant.decode_lo(lo), self.quant.decode_hi(hi))
        }
    }

    /// Whether the isovalue can pass in the refinement domain of padded
    /// index `i` by its decoded range: `lo < iso ≤ hi` (inside means
    /// `value ≥ iso`), false when the range is empty.
    #[inline]
    pub fn range_holds(&self, i: usize, iso: f32) -> bool {
        let (_, lo, hi) = self.codes(i);
        (lo, hi) != EMPTY_RANGE && self.quant.lo_below(lo, iso) && self.quant.hi_reaches(hi, iso)
    }

    /// The nested bounding-sphere radius (world units) of diamond `d`.
    pub fn radius(&self, d: &Diamond) -> f32 {
        self.radius.of(d.half_stride.trailing_zeros(), d.odd_count)
    }

    /// The radius for a vertex of octave `octave` with `odd_count` odd axes.
    pub fn radius_of(&self, octave: u32, odd_count: u32) -> f32 {
        self.radius.of(octave, odd_count)
    }
}
