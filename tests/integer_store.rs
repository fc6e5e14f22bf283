//! The lossless integer mode and compressed stores: the
//! reversible integer lifting in the store, integer local decoding, the
//! metadata made from integer approximations, zstd chunks and their
//! refusal when damaged.

use std::path::Path;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::{Camera, View};
use tetralod::decode::local_decode::LocalDecoder;
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::mesh::topology::canonical_triangles;
use tetralod::selection::SelectionParams;
use tetralod::store::{
    read_header, read_store, read_store_with_meta, write_store_with, StoreOptions, StoreReader,
};
use tetralod::wavelet::lattice::{pad, Lattice};
use tetralod::wavelet::transform::Transform;
use tetralod::{EncodedVolume, SampleType, Volume};
use tetralod_tests::Rng;

/// Random integer samples of `sample_type` over its whole range, smoothed a
/// little so the wavelets have something to compress.
fn random_volume(dims: [usize; 3], sample_type: SampleType, seed: u64) -> Volume {
    let (lo, hi) = match sample_type {
        SampleType::U8 => (0i64, 255i64),
        SampleType::U16 => (0, 65535),
        SampleType::I16 => (-32768, 32767),
        SampleType::F32 => unreachable!(),
    };
    let mut rng = Rng::new(seed);
    let n: usize = dims.iter().product();
    let data: Vec<f32> = (0..n)
        .map(|i| {
            let wave = ((i % dims[0]) as f64 * 0.3).sin() * 0.4 + 0.5;
            let noise = (rng.next_u64() % 1000) as f64 / 1000.0;
            let t = if rng.next_u64().is_multiple_of(7) {
                noise
            } else {
                wave
            };
            (lo + ((hi - lo) as f64 * t).round() as i64) as f32
        })
        .collect();
    Volume::new(dims, sample_type, data).unwrap()
}

fn write(path: &Path, e: &EncodedVolume, options: StoreOptions) {
    write_store_with(path, e, &DiamondMeta::compute(e), options).unwrap();
}

#[test]
fn integer_stores_round_trip_u8_u16_i16_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ([13, 17, 11], None),
        ([31, 8, 19], Some(2)),
        ([9, 12, 37], Some(3)),
        ([16, 16, 16], Some(4)),
    ];
    for (t, (dims, octaves)) in cases.into_iter().enumerate() {
        for st in [SampleType::U8, SampleType::U16, SampleType::I16] {
            let volume = random_volume(dims, st, t as u64 * 11 + st.bytes() as u64);
            let e = EncodedVolume::encode_with_transform(
                &volume,
                octaves,
                Transform::Integer,
                |_, _| {},
            )
            .unwrap();
            assert!(e.coefficients.iter().all(|c| c.fract() == 0.0));
            for options in [StoreOptions::default(), StoreOptions::raw()] {
                let path = dir.path().join(format!("{t}-{}.tlod", st.name()));
                write(&path, &e, options);
                let h = read_header(&path).unwrap();
                assert_eq!(h.transform, Transform::Integer);
                let back = read_store(&path).unwrap();
                assert_eq!(back.transform, Transform::Integer);
                assert_eq!(back.coefficients, e.coefficients, "{dims:?} {st:?}");
                // Lossless: the full decode is the input, sample for sample.
                let full = back.reconstruct(back.lattice.finest_level());
                assert_eq!(full.data, volume.data, "{dims:?} {st:?} {options:?}");
            }
        }
    }
}

#[test]
fn integer_local_decoding_equals_the_integer_full_decode() {
    let volume = random_volume([19, 14, 23], SampleType::U16, 5);
    let e = EncodedVolume::encode_with_transform(&volume, Some(3), Transform::Integer, |_, _| {})
        .unwrap();
    let lattice = e.lattice;
    let mut rng = Rng::new(9);
    let mut decoder = LocalDecoder::new(&e);
    for level in 0..=lattice.finest_level() {
        let full = e.approximation(level);
        // The integer approximations are not the f32 ones (floor rounding).
        for _ in 0..400 {
            let p = [0, 1, 2].map(|i| (rng.next_u64() % lattice.padded[i] as u64) as u32);
            if lattice.level_of(p) > level {
                continue;
            }
            let got = decoder.value(p, level);
            assert_eq!(got, full[lattice.index(p)], "A_{level}({p:?})");
            assert_eq!(got.fract(), 0.0);
        }
    }
    // The integer mode rounds: somewhere its coarse values differ from f32's.
    let f = EncodedVolume::encode(&volume, Some(3)).unwrap();
    let level = 3;
    assert_ne!(e.approximation(level), f.approximation(level));
}

#[test]
fn full_refinement_of_an_integer_store_is_the_surface_of_the_original_samples() {
    // A u8 torus: the adaptive engine over the stored integer coefficients
    // and metadata, fully refined, meets the original samples.
    let f = generate(Synthetic::Torus, 29);
    let data = f.data.iter().map(|v| (v * 255.0).round()).collect();
    let volume = Volume::new(f.dims, SampleType::U8, data).unwrap();
    let iso = (Synthetic::Torus.default_iso() * 255.0).round() + 0.5;
    let e = EncodedVolume::encode_with_transform(&volume, Some(2), Transform::Integer, |_, _| {})
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("torus.tlod");
    write(&path, &e, StoreOptions::default());
    let (stored, meta) = read_store_with_meta(&path).unwrap();
    let mut engine = AdaptiveEngine::new(
        std::sync::Arc::new(stored),
        std::sync::Arc::new(meta),
        SelectionParams {
            iso,
            tau: 0.0,
            budget: None,
        },
    );
    let (lo, hi) = e.world_box();
    let cam = Camera::fit(lo, hi, View::Iso, 640, 480, 45.0);
    let (mesh, _) = engine.update(&cam);
    let mesh = mesh.clone();
    let lattice: Lattice = e.lattice;
    let original = pad(&lattice, &volume.data);
    let (want, _) =
        tetralod::surface::uniform::extract_from_values(&e, &original, lattice.finest_level(), iso);
    assert!(want.triangle_count() > 100);
    assert_eq!(mesh.triangle_count(), want.triangle_count());
    assert!(canonical_triangles(&mesh, 1e-3) == canonical_triangles(&want, 1e-3));
    // A coarse view refines less, and still only shows integer values.
    engine.set_params(SelectionParams {
        iso,
        tau: 4.0,
        budget: None,
    });
    let (coarse, _) = engine.update(&cam);
    assert!(coarse.triangle_count() < want.triangle_count());
}

#[test]
fn the_integer_transform_refuses_float_samples() {
    let v = generate(Synthetic::Sphere, 9);
    let err = EncodedVolume::encode_with_transform(&v, None, Transform::Integer, |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("u8, u16 or i16"), "{err}");
    let mut fractional = random_volume([5, 5, 5], SampleType::U8, 1);
    fractional.data[7] = 3.5;
    let err =
        EncodedVolume::encode_with_transform(&fractional, None, Transform::Integer, |_, _| {})
            .unwrap_err()
            .to_string();
    assert!(err.contains("3.5"), "{err}");
}

#[test]
fn compressed_f32_stores_round_trip_bit_for_bit_and_are_smaller() {
    let v = generate(Synthetic::MarschnerLobb, 33);
    let e = EncodedVolume::encode(&v, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let packed = dir.path().join("packed.tlod");
    let raw = dir.path().join("raw.tlod");
    write(&packed, &e, StoreOptions::default());
    write(&raw, &e, StoreOptions::raw());
    let a = read_store_with_meta(&packed).unwrap();
    let b = read_store_with_meta(&raw).unwrap();
    let bits = |c: &[f32]| c.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.0.coefficients), bits(&e.coefficients));
    assert_eq!(bits(&b.0.coefficients), bits(&e.coefficients));
    assert_eq!(a.1.code_bytes(), b.1.code_bytes());
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    assert!(
        size(&packed) < size(&raw),
        "{} vs {}",
        size(&packed),
        size(&raw)
    );
    // Chunk by chunk on demand, too.
    let reader = StoreReader::open(&packed).unwrap();
    let raw_reader = StoreReader::open(&raw).unwrap();
    for level in [0, 1, e.lattice.finest_level()] {
        assert_eq!(
            bits(&reader.read_chunk(level, 0).unwrap()),
            bits(&raw_reader.read_chunk(level, 0).unwrap())
        );
        if level > 0 {
            assert_eq!(
                reader.read_meta_chunk(level, 0).unwrap(),
                raw_reader.read_meta_chunk(level, 0).unwrap()
            );
        }
    }
}

#[test]
fn a_compressed_chunk_that_does_not_decode_is_refused_by_name() {
    let volume = random_volume([20, 20, 20], SampleType::U8, 3);
    let e = EncodedVolume::encode_with_transform(&volume, Some(2), Transform::Integer, |_, _| {})
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.tlod");
    write(&path, &e, StoreOptions::default());
    let h = read_header(&path).unwrap();
    let level = h.finest_level();
    let chunk = h.level_section(level).chunks[0];
    // Garbage in place of the chunk: the checksum catches it.
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[chunk.offset as usize..(chunk.offset + chunk.length) as usize].fill(0xab);
    std::fs::write(&path, &bytes).unwrap();
    let err = read_store(&path).unwrap_err().to_string();
    assert!(
        err.contains("checksum") && err.contains(&path.display().to_string()),
        "{err}"
    );
    // Garbage with a matching checksum: the decoder refuses it. Rewrite the
    // chunk's crc in the chunk index (8 bytes a chunk after the header: u32
    // length, u32 crc), the index's crc and the header's own crc.
    let crc =
        crc32fast::hash(&bytes[chunk.offset as usize..(chunk.offset + chunk.length) as usize]);
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let mut json: serde_json::Value = serde_json::from_slice(&bytes[16..16 + json_len]).unwrap();
    let index_at = 20 + json_len;
    let entries = json["chunk_index"]["entries"].as_u64().unwrap() as usize;
    for s in json["sections"].as_array_mut().unwrap() {
        if s["kind"] == "details" && s["level"] == level {
            let e = index_at + 8 * s["chunk_first"].as_u64().unwrap() as usize;
            bytes[e + 4..e + 8].copy_from_slice(&crc.to_le_bytes());
            // The section crc is that of its bytes.
            let (o, l) = (s["offset"].as_u64().unwrap(), s["length"].as_u64().unwrap());
            s["crc32"] = crc32fast::hash(&bytes[o as usize..(o + l) as usize]).into();
        }
    }
    json["chunk_index"]["crc32"] = crc32fast::hash(&bytes[index_at..index_at + 8 * entries]).into();
    let mut text = serde_json::to_vec(&json).unwrap();
    assert!(text.len() <= json_len);
    text.resize(json_len, b' ');
    bytes[16..16 + json_len].copy_from_slice(&text);
    let hcrc = crc32fast::hash(&text);
    bytes[16 + json_len..20 + json_len].copy_from_slice(&hcrc.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = read_store(&path).unwrap_err().to_string();
    assert!(
        err.contains("does not decode") && err.contains(&path.display().to_string()),
        "{err}"
    );
    let reader = StoreReader::open(&path).unwrap();
    let err = reader.read_chunk(level, 0).unwrap_err().to_string();
    assert!(err.contains("does not decode"), "{err}");
}

#[test]
fn integer_metadata_ranges_lie_on_integers_of_a_byte_wide_grid() {
    // Integer approximations have integer ranges: the grid is the integers
    // of the least power-of-two step whose 256 codes span them, so every
    // code fits a byte and each bound moves outward by less than a step.
    let volume = random_volume([21, 18, 15], SampleType::U8, 12);
    let e = EncodedVolume::encode_with_transform(&volume, Some(2), Transform::Integer, |_, _| {})
        .unwrap();
    let exact = DiamondMeta::compute_exact(&e);
    let meta = DiamondMeta::compute(&e);
    let q = meta.quantization();
    let step = q.range_step;
    assert!(step >= 1.0 && step.log2().fract() == 0.0, "step {step}");
    assert_eq!(q.range_base.fract(), 0.0);
    let (lo_min, hi_max) = (0..meta.len())
        .filter(|&i| exact.range_lo[i] <= exact.range_hi[i])
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), i| {
            (l.min(exact.range_lo[i]), h.max(exact.range_hi[i]))
        });
    // The least such step: half of it would not span the hull.
    assert!(q.range_base + 255.0 * step >= hi_max as f64);
    assert!(step == 1.0 || q.range_base + 255.0 * step / 2.0 < hi_max as f64);
    assert!(q.range_base <= lo_min as f64);
    let mut ranges = 0;
    for i in 0..meta.len() {
        if exact.range_lo[i] <= exact.range_hi[i] {
            let (_, _, hi_code) = meta.codes(i);
            assert!(hi_code <= 255, "entry {i}: code {hi_code}");
            let (lo, hi) = meta.range(i);
            let (xl, xh) = (exact.range_lo[i] as f64, exact.range_hi[i] as f64);
            assert_eq!(exact.range_lo[i].fract(), 0.0);
            assert!(lo.fract() == 0.0 && hi.fract() == 0.0, "entry {i}");
            assert!(
                (lo as f64) <= xl && xl < lo as f64 + step,
                "entry {i}: {lo} for {xl}"
            );
            assert!(
                (hi as f64) >= xh && xh > hi as f64 - step,
                "entry {i}: {hi} for {xh}"
            );
            ranges += 1;
        }
    }
    assert!(ranges > 1000);
}
