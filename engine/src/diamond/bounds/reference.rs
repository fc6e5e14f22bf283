//! The bounds pass as first written: one closure call per vertex and
//! neighbour, over the per-vertex definitions (`diamond_own_error`, `nest`).
//! Kept as the reference the sweep of `super::sweep` is checked against.

use super::own_error::diamond_own_error;
use super::ExactMeta;
use crate::diamond::{children_at, odd_axes, vertex_offsets, Point, SphereRadii};
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use rayon::prelude::*;

/// The nested `(error, lo, hi)` of the diamond centred at `v` (half stride
/// `h`) from its own error `e_own`, the value hulls `hull(p)` of the
/// vertices of its tetrahedra (`v` itself first) and the nested bounds
/// `nested(c)` of its children (see [`crate::diamond::bounds`]).
fn nest(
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

/// Visits every vertex of `level` in parallel over z-planes and collects
/// `f(p)` with the vertex's padded index.
fn map_level<T: Send>(
    lattice: &Lattice,
    level: u32,
    f: impl Fn(Point) -> T + Sync,
) -> Vec<(usize, T)> {
    let ls = lattice.level_step(level);
    let h = ls.half_stride() as usize;
    let stride = 2 * h;
    let mut out = Vec::new();
    for &mask in ls.step.masks() {
        let coords = |axis: usize| -> Vec<usize> {
            let start = if mask >> axis & 1 == 1 { h } else { 0 };
            (start..lattice.padded[axis]).step_by(stride).collect()
        };
        let (xs, ys, zs) = (coords(0), coords(1), coords(2));
        let part: Vec<Vec<(usize, T)>> = zs
            .par_iter()
            .map(|&z| {
                let mut v = Vec::with_capacity(xs.len() * ys.len());
                for &y in &ys {
                    for &x in &xs {
                        let p = [x as u32, y as u32, z as u32];
                        v.push((lattice.index(p), f(p)));
                    }
                }
                v
            })
            .collect();
        out.extend(part.into_iter().flatten());
    }
    out
}

/// The exact bounds of every diamond of `encoded`, by the reference pass.
pub(crate) fn reference_exact(encoded: &EncodedVolume) -> ExactMeta {
    compute_exact_with_progress(encoded, |_, _| {})
}

fn compute_exact_with_progress(
    encoded: &EncodedVolume,
    mut progress: impl FnMut(u32, u32),
) -> ExactMeta {
    let lattice = &encoded.lattice;
    let steps = 2 * lattice.finest_level();
    let mut done = 0;
    let n = lattice.padded_len();
    let spacing = encoded.spacing;
    let radii = SphereRadii::index_units(lattice.octaves);
    // Pass 1: decode level by level; before decoding level ℓ the array
    // holds A_{ℓ−1} on every coarser vertex and d_v on level-ℓ vertices.
    let mut a = encoded.coefficients.clone();
    let mut own_error = vec![0.0f32; n];
    let mut hull_lo = a.clone();
    let mut hull_hi = a.clone();
    for level in 1..=lattice.finest_level() {
        let values = &a;
        let ls = lattice.level_step(level);
        let h = ls.half_stride();
        let octave = ls.octave;
        let value = |p: [i64; 3]| {
            lattice
                .contains(p)
                .then(|| values[lattice.index(p.map(|c| c as u32))])
        };
        let errors = map_level(lattice, level, |v| {
            let odd = odd_axes(v, h);
            let r = radii.of(octave, odd.count_ones());
            diamond_own_error(&value, v, h, values[lattice.index(v)], r, spacing)
        });
        for (i, e) in errors {
            own_error[i] = e;
        }
        encoded.transform.decode_level(lattice, &mut a, level);
        done += 1;
        progress(done, steps);
        // Values change only at the new vertices and at this octave's
        // corners: track their hulls over the levels.
        let values = &a;
        for (i, v) in map_level(lattice, level, |p| values[lattice.index(p)]) {
            hull_lo[i] = v;
            hull_hi[i] = v;
        }
        let stride = 2 * lattice.level_step(level).half_stride() as usize;
        let [px, py, pz] = lattice.padded;
        let plane = px * py;
        // Corner planes are disjoint slabs of the hull arrays.
        hull_lo
            .par_chunks_mut(plane)
            .zip(hull_hi.par_chunks_mut(plane))
            .enumerate()
            .filter(|(z, _)| z % stride == 0 && *z < pz)
            .for_each(|(z, (lo, hi))| {
                for y in (0..py).step_by(stride) {
                    for x in (0..px).step_by(stride) {
                        let i = x + px * y;
                        let v = a[i + plane * z];
                        lo[i] = lo[i].min(v);
                        hi[i] = hi[i].max(v);
                    }
                }
            });
    }
    // Pass 2: nest, finest level first (children are one level finer).
    let mut error = own_error;
    let mut range_lo = hull_lo.clone();
    let mut range_hi = hull_hi.clone();
    for level in (1..=lattice.finest_level()).rev() {
        let (e_ref, lo_ref, hi_ref) = (&error, &range_lo, &range_hi);
        let h = lattice.level_step(level).half_stride();
        let nested = map_level(lattice, level, |v| {
            nest(
                lattice,
                v,
                h,
                e_ref[lattice.index(v)],
                |p| {
                    let i = lattice.index(p);
                    (hull_lo[i], hull_hi[i])
                },
                |c| {
                    let i = lattice.index(c);
                    (e_ref[i], lo_ref[i], hi_ref[i])
                },
            )
        });
        for (i, (e, lo, hi)) in nested {
            error[i] = e;
            range_lo[i] = lo;
            range_hi[i] = hi;
        }
        done += 1;
        progress(done, steps);
    }
    // Level-0 vertices are no diamonds: a canonical entry.
    let k = 1usize << lattice.octaves;
    let [px, py, pz] = lattice.padded;
    for z in (0..pz).step_by(k) {
        for y in (0..py).step_by(k) {
            for x in (0..px).step_by(k) {
                let i = x + px * (y + py * z);
                [error[i], range_lo[i], range_hi[i]] = [0.0, f32::INFINITY, f32::NEG_INFINITY];
            }
        }
    }
    ExactMeta {
        error,
        range_lo,
        range_hi,
    }
}

#[cfg(test)]
mod tests {
    use super::reference_exact;
    use crate::diamond::bounds::{DiamondMeta, ExactMeta, Quantization};
    use crate::input::rng::SplitMix64;
    use crate::input::synthetic::{generate, Synthetic};
    use crate::input::volume::{SampleType, Volume};
    use crate::wavelet::encoded::EncodedVolume;
    use crate::wavelet::transform::Transform;

    /// Equal entry by entry, bit for bit (`±0` aside, which quantize alike).
    fn assert_same(fast: &ExactMeta, reference: &ExactMeta, what: &str) {
        let fields = [
            ("error", &fast.error, &reference.error),
            ("lo", &fast.range_lo, &reference.range_lo),
            ("hi", &fast.range_hi, &reference.range_hi),
        ];
        for (name, a, b) in fields {
            assert_eq!(a.len(), b.len(), "{what}: {name} length");
            for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
                assert!(
                    x.to_bits() == y.to_bits() || (*x == 0.0 && *y == 0.0),
                    "{what}: {name}[{i}] is {x:e}, the reference {y:e}"
                );
            }
        }
    }

    fn check(volume: &Volume, octaves: Option<u32>, transform: Transform, what: &str) {
        let encoded =
            EncodedVolume::encode_with_transform(volume, octaves, transform, |_, _| {}).unwrap();
        let reference = reference_exact(&encoded);
        assert_same(&DiamondMeta::compute_exact(&encoded), &reference, what);
        // The quantized table of the sweep equals quantizing the reference.
        let quantized = DiamondMeta::compute(&encoded);
        let quant = quantized.quantization();
        let fitted = Quantization::fit(&reference);
        let expected = match transform {
            Transform::F32 => fitted,
            Transform::Integer => fitted.with_integer_grid(),
        };
        assert_eq!(quant, expected, "{what}: quantization grids");
        let from_reference =
            DiamondMeta::quantize_with(&encoded.lattice, encoded.spacing, &reference, quant);
        assert_eq!(quantized, from_reference, "{what}: quantized");
    }

    /// Random integer samples in `0 … top` (rough data: large details and
    /// gradients of every sign), with uneven spacing.
    fn noise(dims: [usize; 3], top: u64, ty: SampleType, seed: u64) -> Volume {
        let mut rng = SplitMix64::new(seed);
        let n = dims.iter().product();
        let data = (0..n)
            .map(|_| (rng.next_u64() % (top + 1)) as f32)
            .collect();
        let mut v = Volume::new(dims, ty, data).unwrap();
        v.spacing = [0.7, 1.0, 1.9];
        v
    }

    #[test]
    fn sweep_equals_reference_on_rough_data_both_transforms() {
        for (dims, octaves) in [
            ([17, 9, 13], Some(3)),
            ([9, 9, 9], Some(1)),
            ([20, 7, 11], Some(2)),
            ([33, 17, 5], None),
        ] {
            let v = noise(dims, 255, SampleType::U8, dims[0] as u64);
            for t in [Transform::F32, Transform::Integer] {
                check(
                    &v,
                    octaves,
                    t,
                    &format!("noise {dims:?} K {octaves:?} {t:?}"),
                );
            }
        }
    }

    #[test]
    fn sweep_equals_reference_on_coefficients_holding_nan() {
        // The encoder refuses samples that could overflow, but the bounds
        // stay defined where a coefficient is NaN: the hulls skip it as the
        // definitions' `f32::min`/`max` do, and NaN spreads to finer values.
        let v = noise([17, 9, 13], 255, SampleType::U8, 3);
        let mut encoded = EncodedVolume::encode(&v, Some(2)).unwrap();
        let n = encoded.coefficients.len();
        for k in [0, n / 3, n / 2 + 1, n - 1] {
            encoded.coefficients[k] = f32::NAN;
        }
        let decoded = encoded.reconstruct(encoded.lattice.finest_level());
        assert!(
            decoded.data.iter().any(|x| x.is_nan()),
            "the case holds NaN"
        );
        let reference = reference_exact(&encoded);
        assert_same(&DiamondMeta::compute_exact(&encoded), &reference, "NaN");
    }

    #[test]
    fn sweep_equals_reference_on_smooth_and_flat_fields() {
        for (kind, size, octaves) in [
            (Synthetic::MarschnerLobb, 24, Some(3)),
            (Synthetic::Torus, 33, Some(4)),
            (Synthetic::Sphere, 17, None),
        ] {
            let v = generate(kind, size);
            check(&v, octaves, Transform::F32, &format!("{kind:?} {size}"));
        }
        // Zero details and zero gradients: the radius caps and zero errors.
        let flat = Volume::new([9, 17, 9], SampleType::U8, vec![7.0; 9 * 17 * 9]).unwrap();
        check(&flat, Some(3), Transform::Integer, "constant");
        let ramp = Volume::from_fn([13, 9, 9], SampleType::F32, |x, _, _| x as f32).unwrap();
        check(&ramp, Some(2), Transform::F32, "ramp");
    }
}
