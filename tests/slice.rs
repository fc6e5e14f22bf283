//! Slices: at full resolution an axis slice is the input slice; at octave
//! levels it is the trilinear interpolation of the level's grid (checked
//! against a direct formula and against zero-detail decoding); at other
//! levels the linear interpolation on the uniform level's tetrahedron found
//! by brute force; arbitrary planes sample the same field.

use tetralod::paper::slice::{free_axes, slice, LevelField, SlicePlane};
use tetralod::wavelet::lattice::Lattice;
use tetralod::{EncodedVolume, SampleType, Volume};
use tetralod_tests::{reference_input, uniform_tets, Rng};

fn test_volume() -> Volume {
    // 14×11×9 with K = 2 pads to 17×13×9.
    let dims = [14, 11, 9];
    Volume::new(dims, SampleType::F32, reference_input(dims)).unwrap()
}

fn encoded() -> EncodedVolume {
    EncodedVolume::encode(&test_volume(), Some(2)).unwrap()
}

fn sample(v: &Volume, p: [usize; 3]) -> f32 {
    v.data[p[0] + v.dims[0] * (p[1] + v.dims[1] * p[2])]
}

/// Trilinear interpolation written out from the 8 cell corners of the
/// stride-`s` grid of a padded array.
fn trilinear(l: &Lattice, a: &[f32], p: [f64; 3], s: usize) -> f64 {
    let mut lo = [0usize; 3];
    let mut t = [0.0; 3];
    for i in 0..3 {
        lo[i] = ((p[i] as usize) / s * s).min(l.padded[i] - 1 - s);
        t[i] = (p[i] - lo[i] as f64) / s as f64;
    }
    let at = |x: usize, y: usize, z: usize| f64::from(a[l.index([x as u32, y as u32, z as u32])]);
    let (x0, y0, z0) = (lo[0], lo[1], lo[2]);
    let (x1, y1, z1) = (x0 + s, y0 + s, z0 + s);
    let c00 = at(x0, y0, z0) * (1.0 - t[0]) + at(x1, y0, z0) * t[0];
    let c10 = at(x0, y1, z0) * (1.0 - t[0]) + at(x1, y1, z0) * t[0];
    let c01 = at(x0, y0, z1) * (1.0 - t[0]) + at(x1, y0, z1) * t[0];
    let c11 = at(x0, y1, z1) * (1.0 - t[0]) + at(x1, y1, z1) * t[0];
    let c0 = c00 * (1.0 - t[1]) + c10 * t[1];
    let c1 = c01 * (1.0 - t[1]) + c11 * t[1];
    c0 * (1.0 - t[2]) + c1 * t[2]
}

fn axis_point(axis: usize, index: usize, i: usize, j: usize) -> [usize; 3] {
    let (a, b) = free_axes(axis);
    let mut p = [0; 3];
    p[axis] = index;
    p[a] = i;
    p[b] = j;
    p
}

#[test]
fn full_resolution_axis_slices_are_the_input_slices() {
    let vol = test_volume();
    let enc = encoded();
    let finest = enc.lattice.finest_level();
    for with in [true, false] {
        let field = if with {
            LevelField::with_wavelets(&enc, finest).unwrap()
        } else {
            LevelField::without_wavelets(&enc, finest).unwrap()
        };
        for axis in 0..3 {
            for index in [0, vol.dims[axis] / 2, vol.dims[axis] - 1] {
                let s = slice(&field, SlicePlane::Axis { axis, index }).unwrap();
                let (a, b) = free_axes(axis);
                assert_eq!((s.width, s.height), (vol.dims[a], vol.dims[b]));
                for j in 0..s.height {
                    for i in 0..s.width {
                        let want = sample(&vol, axis_point(axis, index, i, j));
                        let got = s.values[i + s.width * j];
                        // The inverse transform in f32: equal up to its rounding.
                        assert!(
                            (got - f64::from(want)).abs() < 1e-5,
                            "axis {axis} index {index} ({i},{j}): {got} vs {want}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn octave_levels_are_trilinear_in_the_level_grid() {
    let vol = test_volume();
    let enc = encoded();
    let l = enc.lattice;
    let padded_input = tetralod::wavelet::lattice::pad(&l, &vol.data);
    for o in 1..=l.octaves {
        let level = 3 * (l.octaves - o);
        let s = 1usize << o;
        let with = LevelField::with_wavelets(&enc, level).unwrap();
        let without = LevelField::without_wavelets(&enc, level).unwrap();
        let a = enc.approximation(level);
        // Zero-detail decoding, a second code path for the same function.
        let recon = enc.reconstruct(level);
        for axis in 0..3 {
            let index = vol.dims[axis] / 2 + 1;
            let sw = slice(&with, SlicePlane::Axis { axis, index }).unwrap();
            let so = slice(&without, SlicePlane::Axis { axis, index }).unwrap();
            for j in 0..sw.height {
                for i in 0..sw.width {
                    let p = axis_point(axis, index, i, j);
                    let pf = p.map(|c| c as f64);
                    let k = i + sw.width * j;
                    let want = trilinear(&l, &a, pf, s);
                    assert!((sw.values[k] - want).abs() < 1e-9, "level {level} {p:?}");
                    let zero_detail = f64::from(sample(&recon, p));
                    assert!(
                        (sw.values[k] - zero_detail).abs() < 1e-4,
                        "level {level} {p:?}"
                    );
                    let base = trilinear(&l, &padded_input, pf, s);
                    assert!(
                        (so.values[k] - base).abs() < 1e-4,
                        "without, level {level} {p:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn other_levels_interpolate_on_the_uniform_tetrahedra() {
    let enc = encoded();
    let l = enc.lattice;
    let mut rng = Rng::new(21);
    for level in (1..l.finest_level()).filter(|lv| lv % 3 != 0) {
        let field = LevelField::with_wavelets(&enc, level).unwrap();
        let a = enc.approximation(level);
        let tets = uniform_tets(&l, level);
        for _ in 0..40 {
            let p: [f64; 3] = std::array::from_fn(|i| rng.uniform() * (l.dims[i] - 1) as f64);
            // Brute force: the tetrahedron with all barycentrics ≥ 0.
            let mut want = None;
            for t in &tets {
                let b = barycentric(t, p);
                if b.iter().all(|&x| x >= -1e-12) {
                    let v: f64 = (0..4).map(|j| b[j] * f64::from(a[l.index(t[j])])).sum();
                    want = Some(v);
                    break;
                }
            }
            let want = want.expect("some tetrahedron holds the point");
            let got = field.value_at(p);
            assert!(
                (got - want).abs() < 1e-9,
                "level {level} {p:?}: {got} vs {want}"
            );
        }
    }
}

fn barycentric(t: &[[u32; 3]; 4], p: [f64; 3]) -> [f64; 4] {
    // Solve p = t0 + Σ λ_k (t_k − t0) by Cramer's rule.
    let v = |j: usize| t[j].map(f64::from);
    let e = |j: usize| [v(j)[0] - v(0)[0], v(j)[1] - v(0)[1], v(j)[2] - v(0)[2]];
    let det = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0])
    };
    let r = [p[0] - v(0)[0], p[1] - v(0)[1], p[2] - v(0)[2]];
    let d = det(e(1), e(2), e(3));
    let l1 = det(r, e(2), e(3)) / d;
    let l2 = det(e(1), r, e(3)) / d;
    let l3 = det(e(1), e(2), r) / d;
    [1.0 - l1 - l2 - l3, l1, l2, l3]
}

#[test]
fn planes_sample_the_same_field_and_bad_planes_are_refused() {
    let enc = encoded();
    let level = 4;
    let field = LevelField::with_wavelets(&enc, level).unwrap();
    // A plane z = 4 through grid points: the same values as the axis slice.
    let axis = slice(&field, SlicePlane::Axis { axis: 2, index: 4 }).unwrap();
    let plane = slice(
        &field,
        SlicePlane::Plane {
            normal: [0.0, 0.0, 2.0],
            d: 8.0,
        },
    )
    .unwrap();
    let sorted = |v: &[f64]| {
        let mut v: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let (a, b) = (sorted(&axis.values), sorted(&plane.values));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-9);
    }
    // An oblique plane: every sampled pixel lies in the box, and some miss.
    let oblique = slice(
        &field,
        SlicePlane::Plane {
            normal: [1.0, 1.0, 1.0],
            d: 15.0,
        },
    )
    .unwrap();
    let hits = oblique.values.iter().filter(|v| !v.is_nan()).count();
    assert!(hits > 0 && hits < oblique.values.len());
    let far = SlicePlane::Plane {
        normal: [1.0, 0.0, 0.0],
        d: 100.0,
    };
    let err = slice(&field, far).unwrap_err().to_string();
    assert!(err.contains("does not cut"), "{err}");
    let err = slice(&field, SlicePlane::Axis { axis: 1, index: 11 })
        .unwrap_err()
        .to_string();
    assert!(err.contains("slice index 11"), "{err}");
    assert!(LevelField::with_wavelets(&enc, 7).is_err());
}
