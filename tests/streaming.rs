//! The streamed encoder (`tetralod::store::streaming`) writes the same store, bit
//! for bit, as the in-memory encoder, on volumes of several shapes
//! (including depths that are no multiple of anything, and several `K`),
//! and leaves nothing behind but the store.

use tetralod::diamond::bounds::DiamondMeta;
use tetralod::input::rng::SplitMix64;
use tetralod::input::RawSpec;
use tetralod::store::streaming::{
    encode_to_store, encode_to_store_with, streamed_bytes, FileSlices, RawSlices, VolumeSlices,
};
use tetralod::store::{read_store_with_meta, write_store};
use tetralod::store::{write_store_with, StoreOptions};
use tetralod::wavelet::lattice::Lattice;
use tetralod::wavelet::transform::Transform;
use tetralod::{EncodedVolume, SampleType, Volume};

/// A smooth field plus noise, so that details, ranges and errors vary.
fn field(dims: [usize; 3], seed: u64) -> Volume {
    let mut rng = SplitMix64::new(seed);
    let mut v = Volume::from_fn(dims, SampleType::F32, |x, y, z| {
        let (x, y, z) = (x as f32, y as f32, z as f32);
        100.0 * ((0.3 * x).sin() + (0.2 * y).cos() * (0.17 * z).sin())
    })
    .unwrap();
    for s in v.data.iter_mut() {
        *s += (rng.next_u64() % 1000) as f32 / 100.0;
    }
    v.spacing = [1.0, 0.5, 2.0];
    v.origin = [3.0, -1.0, 0.25];
    v
}

fn in_memory_store(volume: &Volume, octaves: Option<u32>, path: &std::path::Path) {
    let encoded = EncodedVolume::encode(volume, octaves).unwrap();
    let meta = DiamondMeta::compute(&encoded);
    write_store(path, &encoded, &meta).unwrap();
}

#[test]
fn streamed_stores_equal_in_memory_stores() {
    let cases: [([usize; 3], Option<u32>); 7] = [
        ([5, 7, 3], Some(1)),
        ([13, 17, 11], None),
        ([31, 8, 19], Some(2)),
        ([9, 12, 37], Some(3)),
        ([16, 16, 16], Some(4)),
        ([21, 6, 45], Some(2)),
        ([40, 33, 23], None),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (t, (dims, octaves)) in cases.into_iter().enumerate() {
        let volume = field(dims, t as u64);
        let want = dir.path().join(format!("want{t}.tlod"));
        let got = dir.path().join(format!("got{t}.tlod"));
        in_memory_store(&volume, octaves, &want);
        let lattice = Lattice::with_octaves(dims, octaves).unwrap();
        // The smallest limit: brick buffers of one column at a time.
        let limit = streamed_bytes(&lattice) + 4096;
        let mut calls = 0u64;
        let summary = encode_to_store(
            &mut VolumeSlices::new(&volume),
            octaves,
            &got,
            limit,
            &mut |done, total| {
                assert!(done <= total);
                calls += 1;
            },
        )
        .unwrap();
        assert!(calls > 0);
        let (a, b) = (std::fs::read(&want).unwrap(), std::fs::read(&got).unwrap());
        assert_eq!(summary.bytes, a.len() as u64);
        assert!(a == b, "{dims:?} K={octaves:?}: stores differ");
        // Only the two stores are left in the directory.
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(names.is_empty(), "left behind: {names:?}");
    }
}

#[test]
fn raw_slices_stream_a_raw_file() {
    let dims = [19, 10, 27];
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("v.raw");
    let mut rng = SplitMix64::new(9);
    let bytes: Vec<u8> = (0..dims.iter().product::<usize>() * 2)
        .map(|_| rng.next_u64() as u8)
        .collect();
    std::fs::write(&raw, &bytes).unwrap();
    let spec = RawSpec::new(dims, SampleType::U16);
    let volume = tetralod::input::open_volume(&raw, Some(&spec)).unwrap();
    let want = dir.path().join("want.tlod");
    let got = dir.path().join("got.tlod");
    in_memory_store(&volume, None, &want);
    let mut src = RawSlices::open(&raw, &spec).unwrap();
    encode_to_store(&mut src, None, &got, 64 << 20, &mut |_, _| {}).unwrap();
    assert!(std::fs::read(&want).unwrap() == std::fs::read(&got).unwrap());
    // And it reads back as the in-memory encoding.
    let (enc, _) = read_store_with_meta(&got).unwrap();
    assert_eq!(enc.sample_type, SampleType::U16);

    // A raw file one byte short is refused before anything is written.
    std::fs::write(&raw, &bytes[1..]).unwrap();
    let err = RawSlices::open(&raw, &spec).err().unwrap().to_string();
    assert!(err.contains("v.raw") && err.contains("truncated"), "{err}");
}

#[test]
fn too_small_a_memory_limit_is_refused() {
    let volume = field([30, 30, 5], 1);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.tlod");
    let err = encode_to_store(
        &mut VolumeSlices::new(&volume),
        None,
        &out,
        1000,
        &mut |_, _| {},
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("memory limit"), "{err}");
    assert!(!out.exists());
}

#[test]
fn gzip_nrrd_streams_into_the_same_store_raw_or_compressed() {
    // A gzip NRRD read slice by slice through the decompressor gives the
    // store of the in-memory encoding, with compressed and raw chunks.
    let dims = [23, 18, 29];
    let mut volume = field(dims, 7);
    for v in volume.data.iter_mut() {
        *v = v.round().clamp(-32768.0, 32767.0);
    }
    volume.sample_type = SampleType::I16;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.nrrd");
    let mut bytes = format!(
        "NRRD0004\ntype: short\ndimension: 3\nsizes: {} {} {}\nendian: big\nencoding: gzip\n\
         spacings: 1 0.5 2\nspace origin: (3,-1,0.25)\n\n",
        dims[0], dims[1], dims[2]
    )
    .into_bytes();
    let samples: Vec<u8> = volume
        .data
        .iter()
        .flat_map(|&v| (v as i16).to_be_bytes())
        .collect();
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut gz, &samples).unwrap();
    bytes.extend(gz.finish().unwrap());
    std::fs::write(&path, &bytes).unwrap();
    let encoded = EncodedVolume::encode(&volume, Some(2)).unwrap();
    let meta = DiamondMeta::compute(&encoded);
    for options in [StoreOptions::default(), StoreOptions::raw()] {
        let want = dir.path().join("want.tlod");
        let got = dir.path().join("got.tlod");
        write_store_with(&want, &encoded, &meta, options).unwrap();
        let mut src = FileSlices::open(&path).unwrap().expect("gzip streams");
        encode_to_store_with(
            &mut src,
            Some(2),
            &got,
            64 << 20,
            Transform::F32,
            options,
            &mut |_, _| {},
        )
        .unwrap();
        assert!(
            std::fs::read(&want).unwrap() == std::fs::read(&got).unwrap(),
            "{options:?}: the streamed store differs"
        );
    }
}

#[test]
fn integer_streamed_stores_equal_in_memory_integer_stores() {
    // The integer plane sweeps give the in-memory integer transform's
    // coefficients and metadata, bit for bit, raw or compressed.
    let cases: [([usize; 3], Option<u32>); 5] = [
        ([13, 17, 11], None),
        ([31, 8, 19], Some(2)),
        ([9, 12, 37], Some(3)),
        ([16, 16, 16], Some(4)),
        ([21, 6, 45], Some(2)),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (t, (dims, octaves)) in cases.into_iter().enumerate() {
        let mut volume = field(dims, 40 + t as u64);
        for v in volume.data.iter_mut() {
            *v = (v.round() + 200.0).clamp(0.0, 65535.0);
        }
        volume.sample_type = SampleType::U16;
        let encoded =
            EncodedVolume::encode_with_transform(&volume, octaves, Transform::Integer, |_, _| {})
                .unwrap();
        let meta = DiamondMeta::compute(&encoded);
        for options in [StoreOptions::default(), StoreOptions::raw()] {
            let want = dir.path().join(format!("want{t}.tlod"));
            let got = dir.path().join(format!("got{t}.tlod"));
            write_store_with(&want, &encoded, &meta, options).unwrap();
            let lattice = Lattice::with_octaves(dims, octaves).unwrap();
            encode_to_store_with(
                &mut VolumeSlices::new(&volume),
                octaves,
                &got,
                streamed_bytes(&lattice) + 4096,
                Transform::Integer,
                options,
                &mut |_, _| {},
            )
            .unwrap();
            assert!(
                std::fs::read(&want).unwrap() == std::fs::read(&got).unwrap(),
                "{dims:?} {octaves:?} {options:?}: the streamed integer store differs"
            );
        }
    }
    // Float samples are refused before anything is written.
    let volume = field([9, 9, 9], 1);
    let out = dir.path().join("f.tlod");
    let err = encode_to_store_with(
        &mut VolumeSlices::new(&volume),
        None,
        &out,
        64 << 20,
        Transform::Integer,
        StoreOptions::default(),
        &mut |_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("u8, u16 or i16"), "{err}");
    assert!(!out.exists());
}
