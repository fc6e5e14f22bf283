//! Quantized diamond metadata (DESIGN §5): the decoded bounds contain the
//! exact ones, the error overestimate is bounded, nesting survives the
//! rounding, and degenerate inputs (constant data, extreme magnitudes,
//! infinities) stay conservative.

use tetralod::diamond::bounds::{
    DiamondMeta, ExactMeta, Quantization, EMPTY_RANGE, META_CODE_BYTES, NO_DIAMOND,
};
use tetralod::diamond::Diamond;
use tetralod::wavelet::lattice::Lattice;
use tetralod::{EncodedVolume, SampleType, Volume};
use tetralod_tests::Rng;

/// The largest relative overestimate of an error at or above `e_min`:
/// `2^(1/16)` and the rounding up to f32.
const ERROR_SLACK: f64 = 1.045;

/// Checks that `meta` holds `exact` conservatively and tightly.
#[track_caller]
fn assert_conservative(meta: &DiamondMeta, exact: &ExactMeta, what: &str) {
    let q = meta.quantization();
    assert!(q.is_valid(), "{what}: {q:?}");
    let e_min = q.error_min;
    assert_eq!(meta.len(), exact.error.len());
    for i in 0..meta.len() {
        let (e, lo, hi) = (exact.error[i], exact.range_lo[i], exact.range_hi[i]);
        let (qe, (qlo, qhi)) = (meta.error(i), meta.range(i));
        if lo > hi {
            assert!(meta.range_is_empty(i), "{what}: entry {i} should be empty");
            assert_eq!((qlo, qhi), (f32::INFINITY, f32::NEG_INFINITY));
            assert!(!meta.range_holds(i, 0.0) && !meta.range_holds(i, lo));
        } else {
            assert!(!meta.range_is_empty(i), "{what}: entry {i} coded empty");
            assert!(
                qlo <= lo && qhi >= hi,
                "{what}: entry {i}: decoded [{qlo}, {qhi}] does not contain [{lo}, {hi}]"
            );
            // Tight: within one grid step (and an f32 ulp) of the exact.
            let slack = |x: f32| q.range_step + (x.abs() as f64) * f32::EPSILON as f64 + 1e-44;
            if lo.is_finite() && qlo.is_finite() {
                assert!(
                    (lo as f64 - qlo as f64) <= slack(lo),
                    "{what}: entry {i}: lo {lo} decoded {qlo}"
                );
            }
            if hi.is_finite() && qhi.is_finite() {
                assert!(
                    (qhi as f64 - hi as f64) <= slack(hi),
                    "{what}: entry {i}: hi {hi} decoded {qhi}"
                );
            }
            // range_holds agrees with the decoded range.
            for x in [lo, hi, qlo, qhi, (lo + hi) / 2.0, 0.0, f32::INFINITY] {
                for iso in [x, x.next_up(), x.next_down(), -x] {
                    assert_eq!(
                        meta.range_holds(i, iso),
                        qlo < iso && iso <= qhi,
                        "{what}: entry {i}: iso {iso} in [{qlo}, {qhi}]"
                    );
                }
            }
        }
        assert!(qe >= e, "{what}: entry {i}: error {e} decoded {qe}");
        if e == 0.0 {
            assert_eq!(qe, 0.0, "{what}: entry {i}");
        } else if (e as f64) >= e_min {
            assert!(
                qe as f64 <= e as f64 * ERROR_SLACK,
                "{what}: entry {i}: error {e} decoded {qe} (e_min {e_min})"
            );
        } else {
            // Below the grid: the first code.
            assert_eq!(meta.codes(i).0, 1, "{what}: entry {i}");
            assert!(qe as f64 >= e_min && qe as f64 <= e_min * (1.0 + 1e-6));
        }
    }
}

/// Checks child ≤ parent for the decoded error and range of every diamond.
#[track_caller]
fn assert_nested(meta: &DiamondMeta, l: &Lattice, what: &str) {
    let mut diamonds = 0;
    for z in 0..l.padded[2] as u32 {
        for y in 0..l.padded[1] as u32 {
            for x in 0..l.padded[0] as u32 {
                let v = [x, y, z];
                let Some(d) = Diamond::new(l, v) else {
                    assert_eq!(meta.code_bytes()[l.index(v)], NO_DIAMOND);
                    continue;
                };
                diamonds += 1;
                let iv = l.index(v);
                let (lo, hi) = meta.range(iv);
                let (ce, clo, chi) = meta.codes(iv);
                for c in d.children(l) {
                    let ic = l.index(c);
                    let (e, l2, h2) = meta.codes(ic);
                    assert!(e <= ce && l2 >= clo && h2 <= chi, "{what}: codes of {c:?}");
                    assert!(meta.error(ic) <= meta.error(iv), "{what}: {c:?}");
                    let (cl, ch) = meta.range(ic);
                    assert!(cl >= lo && ch <= hi, "{what}: {c:?} in {v:?}");
                }
            }
        }
    }
    assert!(diamonds > 0);
}

fn random_volume(dims: [usize; 3], seed: u64, scale: f64, offset: f64) -> Volume {
    let mut rng = Rng::new(seed);
    let n = dims[0] * dims[1] * dims[2];
    let data = (0..n)
        .map(|_| (offset + scale * (rng.uniform() - 0.5)) as f32)
        .collect();
    Volume::new(dims, SampleType::F32, data).unwrap()
}

#[test]
fn quantization_is_conservative_and_nested_on_random_volumes() {
    let cases: &[([usize; 3], Option<u32>, f64, f64)] = &[
        ([17, 13, 11], Some(2), 1.0, 0.0),
        ([20, 21, 9], None, 4000.0, 1000.0),
        ([9, 9, 9], Some(3), 1e-3, 1e6),
        ([12, 7, 15], Some(2), 1e30, -1e30),
        ([2, 2, 2], Some(1), 5.0, 0.0),
    ];
    for (k, &(dims, octaves, scale, offset)) in cases.iter().enumerate() {
        let what = format!("{dims:?} scale {scale} offset {offset}");
        let mut v = random_volume(dims, k as u64 + 1, scale, offset);
        v.spacing = [0.5, 1.25, 3.0];
        let enc = EncodedVolume::encode(&v, octaves).unwrap();
        let exact = DiamondMeta::compute_exact(&enc);
        let meta = DiamondMeta::compute(&enc);
        assert_eq!(
            meta,
            DiamondMeta::quantize(&enc.lattice, enc.spacing, &exact),
            "{what}"
        );
        assert_conservative(&meta, &exact, &what);
        assert_nested(&meta, &enc.lattice, &what);
        // The largest error gets the top code.
        if exact.error.iter().any(|&e| e > 0.0) {
            assert!((0..meta.len()).any(|i| meta.codes(i).0 == 255), "{what}");
        }
    }
}

#[test]
fn quantization_is_conservative_on_constant_volumes() {
    for c in [0.0f32, 5.0, -3.25, 1e30, -1e-30, 65535.0] {
        let v = Volume::from_fn([11, 10, 9], SampleType::F32, |_, _, _| c).unwrap();
        let enc = EncodedVolume::encode(&v, Some(2)).unwrap();
        let exact = DiamondMeta::compute_exact(&enc);
        let meta = DiamondMeta::compute(&enc);
        let what = format!("constant {c}");
        assert_conservative(&meta, &exact, &what);
        assert_nested(&meta, &enc.lattice, &what);
        let q = meta.quantization();
        assert!(q.range_step > 0.0, "{what}");
        // Where lifting reproduces the constant exactly (not always for
        // huge magnitudes), the decoded range is exactly [c, c].
        let mut exactly_constant = 0;
        for i in 0..meta.len() {
            if (exact.range_lo[i], exact.range_hi[i]) == (c, c) {
                exactly_constant += 1;
                assert_eq!(meta.range(i), (c, c), "{what}");
                // Nothing crosses a constant field.
                assert!(!meta.range_holds(i, c.next_up()), "{what}");
                assert!(!meta.range_holds(i, c.next_down()), "{what}");
                assert!(!meta.range_holds(i, c), "{what}");
            }
        }
        if c.abs() < 1e6 {
            assert!(exactly_constant > 0, "{what}");
            assert_eq!(q.range_base, c as f64, "{what}");
            assert!(exact.error.iter().all(|&e| e == 0.0), "{what}");
        }
    }
}

/// Exact metadata of `n` entries with random ranges from `pick`.
fn random_exact(n: usize, rng: &mut Rng, pick: &dyn Fn(&mut Rng) -> f32) -> ExactMeta {
    let mut m = ExactMeta {
        error: Vec::with_capacity(n),
        range_lo: Vec::with_capacity(n),
        range_hi: Vec::with_capacity(n),
    };
    for i in 0..n {
        let (a, b) = (pick(rng), pick(rng));
        let (lo, hi) = if i % 17 == 3 {
            (f32::INFINITY, f32::NEG_INFINITY)
        } else if i % 13 == 5 {
            (a, a)
        } else {
            (a.min(b), a.max(b))
        };
        m.range_lo.push(lo);
        m.range_hi.push(hi);
        let e = match i % 11 {
            0 => 0.0,
            1 => 1e-12,
            _ => (rng.uniform() * 30.0).exp2() as f32 * 1e-4,
        };
        m.error.push(e);
    }
    m
}

#[test]
fn quantizer_is_conservative_and_monotone_on_adversarial_values() {
    let lattice = Lattice::new([9, 9, 9], 2).unwrap();
    let n = lattice.padded_len();
    let mut rng = Rng::new(7);
    type Pick = Box<dyn Fn(&mut Rng) -> f32>;
    let picks: Vec<(&str, Pick)> = vec![
        ("unit", Box::new(|r: &mut Rng| r.uniform() as f32)),
        // A span of a few ulps: many codes decode to the same f32.
        (
            "few ulps",
            Box::new(|r: &mut Rng| {
                let mut x = 1.0e6f32;
                for _ in 0..r.below(4) {
                    x = x.next_up();
                }
                x
            }),
        ),
        (
            "huge",
            Box::new(|r: &mut Rng| ((r.uniform() - 0.5) * 6.0e38) as f32),
        ),
        (
            "integers",
            Box::new(|r: &mut Rng| r.below(65536) as f32 - 1000.0),
        ),
        (
            "infinite",
            Box::new(|r: &mut Rng| match r.below(20) {
                0 => f32::NEG_INFINITY,
                1 => f32::INFINITY,
                _ => r.uniform() as f32 * 100.0,
            }),
        ),
        ("tiny", Box::new(|r: &mut Rng| r.uniform() as f32 * 1e-40)),
    ];
    for (what, pick) in &picks {
        let exact = random_exact(n, &mut rng, pick.as_ref());
        let meta = DiamondMeta::quantize(&lattice, [1.0; 3], &exact);
        assert_conservative(&meta, &exact, what);
        let q = meta.quantization();
        assert_eq!(
            q.open_below,
            exact.range_lo.contains(&f32::NEG_INFINITY),
            "{what}"
        );
        // Monotone coding: sorted values give sorted codes.
        let mut values: Vec<f32> = exact
            .range_lo
            .iter()
            .chain(&exact.range_hi)
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        values.sort_by(f32::total_cmp);
        for w in values.windows(2) {
            assert!(q.lo_code(w[0]) <= q.lo_code(w[1]), "{what}: {w:?}");
            assert!(q.hi_code(w[0]) <= q.hi_code(w[1]), "{what}: {w:?}");
        }
        // No non-empty range is coded as the empty one.
        for i in 0..meta.len() {
            let (_, lo, hi) = meta.codes(i);
            assert_eq!(
                (lo, hi) == EMPTY_RANGE,
                exact.range_lo[i] > exact.range_hi[i],
                "{what}: entry {i}"
            );
        }
    }
}

#[test]
fn error_grid_steps_are_at_most_a_sixteenth_octave() {
    for e_max in [1e-30f32, 1e-3, 1.0, 0.7, 255.0, 3e30] {
        let exact = ExactMeta {
            error: vec![0.0, e_max],
            range_lo: vec![0.0; 2],
            range_hi: vec![1.0; 2],
        };
        let q = Quantization::fit(&exact);
        let t = q.error_table();
        assert_eq!(t[0], 0.0);
        assert!(t[255] >= e_max && (t[255] as f64) <= e_max as f64 * ERROR_SLACK);
        assert!((t[1] as f64) >= q.error_min);
        for c in 2..256 {
            let ratio = t[c] as f64 / t[c - 1] as f64;
            assert!(ratio > 1.0 && ratio <= 2f64.powf(1.0 / 16.0) * (1.0 + 2e-7));
        }
    }
}

#[test]
fn codes_rebuild_the_same_metadata() {
    let v = random_volume([13, 11, 9], 3, 10.0, 2.0);
    let enc = EncodedVolume::encode(&v, Some(2)).unwrap();
    let meta = DiamondMeta::compute(&enc);
    let n = meta.len();
    let (mut e, mut lo, mut hi) = (vec![0u8; n], vec![0u16; n], vec![0u16; n]);
    for i in 0..n {
        (e[i], lo[i], hi[i]) = meta.codes(i);
    }
    let back =
        DiamondMeta::from_codes(&enc.lattice, enc.spacing, meta.quantization(), &e, &lo, &hi);
    assert_eq!(back, meta);
    let raw = DiamondMeta::from_code_bytes(
        &enc.lattice,
        enc.spacing,
        meta.quantization(),
        meta.code_bytes().to_vec(),
    );
    assert_eq!(raw, meta);
    assert_eq!(
        std::mem::size_of_val(meta.code_bytes()),
        META_CODE_BYTES * n
    );
}
