//! The shown values and gradients of a rebuilt mesh decoded in bulk, for a
//! volume whose coefficients are in memory: one level-by-level inverse
//! lifting of a copy of the coefficients (the transform's own kernels),
//! and after each level `ℓ` the values and central differences of the
//! vertices displayed at `ℓ` read from the array, which then holds `A_ℓ` on
//! every vertex of level ≤ `ℓ`.
//!
//! The local decoder computes the same numbers with the same arithmetic (its
//! module doc), so the extraction that follows finds every vertex's value
//! and gradient at hand and produces the mesh it would have produced by
//! decoding them one at a time, bit for bit. Where few vertices lack their
//! value (a new τ after a frame that decoded most of them) the decoder's
//! lazy path costs less than a pass over the whole array, and the bulk pass
//! is skipped.

use super::shown_table::ShownRecord;
use super::{AdaptiveEngine, VolumeSource};
use crate::diamond::Point;
use crate::prefetch::looking_ahead;
use crate::surface::cell_surface::LevelField;
use crate::surface::gradient::cube_spacing;
use crate::wavelet::encoded::EncodedVolume;
use rayon::prelude::*;
use std::sync::atomic::Ordering;

/// The bulk pass runs when at least one padded point in `BULK_FRACTION`
/// lacks its shown value or gradient: a lazy decode costs a few hundred
/// nanoseconds a vertex, a level of the inverse lifting a few nanoseconds a
/// padded point.
const BULK_FRACTION: usize = 64;

/// A level's points gathered in one piece.
const GATHER_PIECE: usize = 512;

impl<V: VolumeSource> AdaptiveEngine<V> {
    /// Fills the shown values and gradients of the leaf mesh's vertices
    /// (display level ≥ 1) that lack their display level's, by one decode of
    /// `encoded` (see the module doc); returns how many vertices it filled
    /// (0 when too few lacked theirs for the pass to pay).
    pub(super) fn decode_shown_in_bulk(&self, encoded: &EncodedVolume) -> usize {
        let lattice = &self.lattice;
        let missing: Vec<(u8, Point)> = self.display_level.collect_allocated(|p, level| {
            let level = level.load(Ordering::Relaxed);
            let held = |r: &ShownRecord| {
                r.value(level as u32).is_some() && r.gradient(level as u32).is_some()
            };
            let lacks = || !self.shown.get_at(self.shown.slot(p)).is_some_and(held);
            (level > 0 && lacks()).then_some((level, p))
        });
        if missing.len() * BULK_FRACTION < lattice.padded_len() {
            return 0;
        }
        let finest = missing.iter().map(|m| m.0).max().unwrap_or(0) as u32;
        let mut by_level: Vec<Vec<Point>> = vec![Vec::new(); finest as usize + 1];
        for &(level, p) in &missing {
            by_level[level as usize].push(p);
        }
        let mut a = encoded.working_copy();
        // The array is decoded up to `decoded`, and on to the next level
        // that has points in one call: the lifting fuses the steps of an
        // octave into one pass over the array.
        let mut decoded = 0;
        // Each level's points in the order their pages were walked:
        // neighbours in space, so their reads of `a` and their entries
        // share cache lines.
        for (level, points) in by_level.iter().enumerate().skip(1) {
            if points.is_empty() {
                continue;
            }
            let level = level as u32;
            encoded
                .transform
                .decode_levels(lattice, &mut a, decoded, level);
            decoded = level;
            let field = LevelField {
                values: &a,
                padded: lattice.padded,
                cube: cube_spacing(lattice, level),
                stencil: self.gradients,
            };
            // In pieces, each point's value and stencil asked for a few
            // points ahead (a level's points are scattered over the array).
            points.par_chunks(GATHER_PIECE).for_each(|piece| {
                for p in looking_ahead(piece, |q| field.prefetch(lattice.index(q))) {
                    let i = lattice.index(p);
                    let value = a[i];
                    let r = self.shown.entry_at(self.shown.slot(p));
                    r.keep_value(level, value);
                    r.keep_gradient(level, field.gradient(p, i as u64, value));
                }
            });
        }
        missing.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::adaptive::twin_frames::assert_twins_agree;
    use crate::camera::Camera;
    use crate::diamond::bounds::DiamondMeta;
    use crate::input::synthetic::{generate, Synthetic};
    use crate::input::volume::SampleType;
    use crate::selection::SelectionParams;
    use crate::wavelet::transform::Transform;
    use std::sync::Arc;

    /// Frames that rebuild (the first, a new τ, a new isovalue, a jump of
    /// the camera) and camera steps between them, on volumes of both
    /// transforms: the engine decoding in bulk gives every frame the
    /// surface (positions and normals, bit for bit) and the statistics of
    /// the engine decoding vertex by vertex, and its first frame reads
    /// almost no coefficient one by one.
    #[test]
    fn bulk_values_give_the_surface_of_the_local_decoder() {
        let quantized = |kind: Synthetic, size: usize| {
            let mut v = generate(kind, size);
            let (lo, hi) = v
                .data
                .iter()
                .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
            v.data
                .iter_mut()
                .for_each(|x| *x = ((*x - lo) / (hi - lo) * 255.0).round());
            v.sample_type = SampleType::U8;
            let iso = ((kind.default_iso() - lo) / (hi - lo) * 255.0).round() + 0.5;
            (v, iso)
        };
        let cases = [
            (Synthetic::MarschnerLobb, 41, Some(2), Transform::F32),
            (Synthetic::Torus, 36, None, Transform::F32),
            (Synthetic::Noise, 29, None, Transform::F32),
            (Synthetic::MarschnerLobb, 37, None, Transform::Integer),
            (Synthetic::Torus, 33, Some(3), Transform::Integer),
        ];
        for (kind, size, octaves, transform) in cases {
            let (volume, iso) = match transform {
                Transform::F32 => (generate(kind, size), kind.default_iso()),
                Transform::Integer => quantized(kind, size),
            };
            let encoded = Arc::new(
                EncodedVolume::encode_with_transform(&volume, octaves, transform, |_, _| {})
                    .unwrap(),
            );
            let meta = Arc::new(DiamondMeta::compute(&encoded));
            let params = SelectionParams {
                iso,
                tau: 1.0,
                budget: None,
            };
            let mut bulk = AdaptiveEngine::new(encoded.clone(), meta.clone(), params);
            let mut lazy = AdaptiveEngine::new(encoded.clone(), meta, params);
            lazy.bulk_values = false;
            let step = (encoded.value_range.1 - encoded.value_range.0) * 0.03;
            let change = |frame, p: &mut SelectionParams, cam: &mut Camera| match frame {
                3 => p.tau = 0.5,
                6 => p.iso += step,
                9 => cam.eye = cam.eye.map(|c| c * 0.6),
                _ => {}
            };
            let what = format!("{kind} {size} {transform:?}");
            assert_twins_agree(
                &what,
                &mut bulk,
                &mut lazy,
                12,
                change,
                |frame, sa, sb, bulk| {
                    if frame == 0 {
                        let one_by_one = bulk.decoder_reads();
                        assert!(
                            one_by_one * 100 < sb.coefficient_reads,
                            "{what}: {one_by_one} coefficients read one by one, {} without the \
                             bulk pass",
                            sb.coefficient_reads
                        );
                        let padded = bulk.lattice().padded_len() as u64;
                        assert_eq!(sa.coefficient_reads, padded + one_by_one, "{what}");
                    }
                },
            );
        }
    }
}
