//! The lifting transform against the independent reference values in
//! tests/data/lifting_17x9x13_K3.json, and its algebraic properties.

use tetralod::wavelet::lattice::{pad, Lattice};
use tetralod::wavelet::lifting;
use tetralod_tests::{reference_input, reference_vectors, Rng};

fn reference() -> serde_json::Value {
    reference_vectors()
}

fn floats(v: &serde_json::Value) -> Vec<Option<f64>> {
    v.as_array().unwrap().iter().map(|x| x.as_f64()).collect()
}

#[test]
fn padding_and_encoding_match_the_reference() {
    let r = reference();
    let lattice = Lattice::new([17, 9, 13], 3).unwrap();
    assert_eq!(lattice.padded, [17, 9, 17]);
    let padded = pad(&lattice, &reference_input([17, 9, 13]));
    let want = floats(&r["padded_input"]);
    assert_eq!(padded.len(), want.len());
    for (i, (&g, w)) in padded.iter().zip(&want).enumerate() {
        assert!(
            (g as f64 - w.unwrap()).abs() < 1e-5,
            "padded[{i}] = {g}, want {w:?}"
        );
    }
    let mut coeffs = padded.clone();
    lifting::encode(&lattice, &mut coeffs);
    let want = floats(&r["encoded"]);
    for (i, (&g, w)) in coeffs.iter().zip(&want).enumerate() {
        assert!(
            (g as f64 - w.unwrap()).abs() < 2e-5,
            "encoded[{i}] = {g}, want {w:?}"
        );
    }
}

#[test]
fn approximations_match_the_reference_at_every_given_level() {
    let r = reference();
    let lattice = Lattice::new([17, 9, 13], 3).unwrap();
    let mut coeffs = pad(&lattice, &reference_input([17, 9, 13]));
    lifting::encode(&lattice, &mut coeffs);
    let levels = r["approximation_at_level"].as_object().unwrap();
    assert!(!levels.is_empty());
    for (level, values) in levels {
        let level: u32 = level.parse().unwrap();
        let mut a = coeffs.clone();
        lifting::decode_levels(&lattice, &mut a, 0, level);
        let want = floats(values);
        let mut checked = 0;
        for (i, w) in want.iter().enumerate() {
            if let Some(w) = w {
                assert!(
                    (a[i] as f64 - w).abs() < 2e-5,
                    "A_{level}[{i}] = {}, want {w}",
                    a[i]
                );
                checked += 1;
            }
        }
        assert_eq!(
            checked,
            (0..=level).map(|l| lattice.vertex_count(l)).sum::<usize>()
        );
    }
}

#[test]
fn perfect_reconstruction_on_random_volumes() {
    let mut rng = Rng::new(7);
    for &(dims, k) in &[
        ([5usize, 7, 3], 1u32),
        ([16, 16, 16], 2),
        ([13, 17, 11], 3),
        ([2, 3, 2], 1),
        ([31, 8, 19], 4),
    ] {
        let lattice = Lattice::new(dims, k).unwrap();
        let input: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|_| rng.uniform() as f32 * 255.0)
            .collect();
        let padded = pad(&lattice, &input);
        let mut c = padded.clone();
        lifting::encode(&lattice, &mut c);
        assert_ne!(c, padded);
        lifting::decode(&lattice, &mut c);
        let err = c
            .iter()
            .zip(&padded)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(err < 1e-3, "dims {dims:?} K {k}: max error {err}");
    }
}

#[test]
fn linear_and_constant_fields_have_zero_details() {
    let dims = [19usize, 12, 15];
    let lattice = Lattice::new(dims, 2).unwrap();
    for (a, b, c, d) in [(0.0f32, 0.0, 0.0, 3.5f32), (0.5, -1.25, 2.0, 7.0)] {
        // The padded grid must itself be linear: build it directly.
        let [px, py, pz] = lattice.padded;
        let mut data = Vec::new();
        for z in 0..pz {
            for y in 0..py {
                for x in 0..px {
                    data.push(a * x as f32 + b * y as f32 + c * z as f32 + d);
                }
            }
        }
        let mut coeffs = data.clone();
        lifting::encode(&lattice, &mut coeffs);
        for z in 0..pz as u32 {
            for y in 0..py as u32 {
                for x in 0..px as u32 {
                    let p = [x, y, z];
                    let i = lattice.index(p);
                    if lattice.level_of(p) > 0 {
                        // Interior details vanish exactly; at the boundary the
                        // mirror rule adds a kink only in the *update*, which
                        // changes corners, never details of a linear field.
                        assert!(coeffs[i].abs() < 1e-3, "detail at {p:?} = {}", coeffs[i]);
                    }
                }
            }
        }
        if a == 0.0 && b == 0.0 && c == 0.0 {
            assert!(coeffs
                .iter()
                .all(|&v| (v == d) || v.abs() < 1e-6 || (v - d).abs() < 1e-5));
        }
    }
}

#[test]
fn table1_matches_the_reference() {
    let r = reference();
    let dims = [17usize, 9, 13];
    let volume =
        tetralod::Volume::new(dims, tetralod::SampleType::F32, reference_input(dims)).unwrap();
    assert!((volume.normalisation_range() - r["table1_range"].as_f64().unwrap()).abs() < 1e-4);
    let encoded = tetralod::EncodedVolume::encode(&volume, Some(3)).unwrap();
    let rows = tetralod::wavelet::reconstruct::table1(&volume, &encoded);
    let want = r["table1"].as_array().unwrap();
    assert_eq!(rows.len(), want.len());
    for (g, w) in rows.iter().zip(want) {
        assert_eq!(g.ratio_log2 as u64, w["ratio_log2"].as_u64().unwrap());
        for (name, got) in [
            ("rms_without", g.rms_without),
            ("rms_with", g.rms_with),
            ("improvement", g.improvement),
        ] {
            let want = w[name].as_f64().unwrap();
            assert!(
                (got - want).abs() < 1e-5,
                "{name} at 2^{}: {got} vs {want}",
                g.ratio_log2
            );
        }
    }
}

/// Trilinear interpolation of the stride-`g` grid of `grid` at integer `p`.
fn trilinear(lattice: &Lattice, grid: &[f32], g: usize, p: [usize; 3]) -> f64 {
    let mut v = 0.0f64;
    let base = p.map(|c| (c / g) * g);
    let t = [0, 1, 2].map(|i| (p[i] - base[i]) as f64 / g as f64);
    for corner in 0..8 {
        let mut w = 1.0;
        let mut q = [0u32; 3];
        for i in 0..3 {
            let up = corner >> i & 1 == 1;
            w *= if up { t[i] } else { 1.0 - t[i] };
            q[i] = (base[i] + if up { g } else { 0 }).min(lattice.padded[i] - 1) as u32;
        }
        if w > 0.0 {
            v += w * grid[lattice.index(q)] as f64;
        }
    }
    v
}

#[test]
fn zero_detail_decoding_is_trilinear_interpolation() {
    let mut rng = Rng::new(3);
    let dims = [21usize, 14, 18];
    let data: Vec<f32> = (0..dims.iter().product::<usize>())
        .map(|_| rng.uniform() as f32)
        .collect();
    let volume = tetralod::Volume::new(dims, tetralod::SampleType::F32, data).unwrap();
    let encoded = tetralod::EncodedVolume::encode(&volume, Some(3)).unwrap();
    let lattice = encoded.lattice;
    for o in 1..=3u32 {
        let level = 3 * (3 - o);
        let a = encoded.approximation(level);
        let full = tetralod::wavelet::reconstruct::zero_detail_reconstruction(&encoded, level);
        let g = 1usize << o;
        let mut sum = 0.0;
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let brute = trilinear(&lattice, &a, g, [x, y, z]);
                    let fast = full[lattice.index([x as u32, y as u32, z as u32])] as f64;
                    assert!(
                        (brute - fast).abs() < 1e-4,
                        "octave {o} at {x},{y},{z}: {brute} vs {fast}"
                    );
                    let d = brute - volume.get(x, y, z) as f64;
                    sum += d * d;
                }
            }
        }
        let rms = (sum / volume.len() as f64).sqrt() / volume.normalisation_range();
        let row = tetralod::wavelet::reconstruct::table1(&volume, &encoded)[(o - 1) as usize];
        assert!((row.rms_with - rms).abs() < 1e-5);
    }
}
