//! Zarr arrays whose chunks are Blosc frames written by numcodecs
//! (tests/data/blosc, benches/blosc_fixtures.py), read end to end; damaged
//! frames refused naming the chunk.

use super::*;
use serde_json::json;

fn fixture(name: &str) -> Vec<u8> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/blosc");
    std::fs::read(dir.join(name)).unwrap()
}

/// The elements of the fixtures (benches/blosc_fixtures.py).
fn elements(n: usize, typesize: usize) -> Vec<f32> {
    (0..n as u64)
        .map(|i| match typesize {
            1 => (i * 7 % 251) as f32,
            _ => (i * 3 % 4099 + (i % 5) * 8192) as f32,
        })
        .collect()
}

/// A v2 array `name` of `chunks` chunks of [1, ny, nx], each chunk `frame`.
fn v2_array(
    dir: &Path,
    name: &str,
    dtype: &str,
    grid: usize,
    ny: usize,
    nx: usize,
    frame: &[u8],
) -> PathBuf {
    let a = dir.join(name);
    std::fs::create_dir_all(&a).unwrap();
    let meta = json!({
        "zarr_format": 2, "shape": [grid, ny, nx], "chunks": [1, ny, nx],
        "dtype": dtype, "order": "C", "fill_value": 0, "filters": null,
        "compressor": {"id": "blosc", "cname": "lz4", "clevel": 5, "shuffle": 1, "blocksize": 0},
    });
    std::fs::write(a.join(".zarray"), meta.to_string()).unwrap();
    for z in 0..grid {
        std::fs::write(a.join(format!("{z}.0.0")), frame).unwrap();
    }
    a
}

#[test]
fn zarr_arrays_of_numcodecs_blosc_chunks_read_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    // Two chunks of 100x200 u16, lz4 inside, byte-shuffled.
    let a = v2_array(
        dir.path(),
        "lz4.zarr",
        "<u2",
        2,
        100,
        200,
        &fixture("lz4-shuffle-t2-n20000-b0-c5.blosc"),
    );
    let v = open_checked(&a).unwrap();
    assert_eq!((v.dims, v.sample_type), ([200, 100, 2], SampleType::U16));
    let one = elements(20000, 2);
    assert_eq!(&v.data[..20000], &one[..]);
    assert_eq!(&v.data[20000..], &one[..]);
    // u8, zstd inside, bit-shuffled, several blocks and a leftover.
    let a = v2_array(
        dir.path(),
        "zstd.zarr",
        "|u1",
        1,
        17,
        59,
        &fixture("zstd-bitshuffle-t1-n1003-b256-c5.blosc"),
    );
    assert_eq!(open_checked(&a).unwrap().data, elements(1003, 1));
    // v3: blosc after bytes; zlib inside, bit-shuffled, split blocks.
    let a = dir.path().join("v3.zarr");
    std::fs::create_dir_all(a.join("c/0/0")).unwrap();
    let meta = json!({
        "zarr_format": 3, "node_type": "array", "shape": [1, 109, 367],
        "data_type": "uint16", "fill_value": 0,
        "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": [1, 109, 367]}},
        "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
        "codecs": [{"name": "bytes", "configuration": {"endian": "little"}},
                   {"name": "blosc", "configuration": {"cname": "zlib", "clevel": 5,
                    "shuffle": "bitshuffle", "typesize": 2, "blocksize": 0}}],
    });
    std::fs::write(a.join("zarr.json"), meta.to_string()).unwrap();
    std::fs::write(
        a.join("c/0/0/0"),
        fixture("zlib-bitshuffle-t2-n40003-b8192-c5.blosc"),
    )
    .unwrap();
    assert_eq!(open_checked(&a).unwrap().data, elements(40003, 2));
}

#[test]
fn damaged_blosc_chunks_are_refused_naming_the_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let good = fixture("lz4-shuffle-t2-n20000-b0-c5.blosc");
    let mut snappy = good.clone();
    snappy[2] = (snappy[2] & 0x1f) | (2 << 5);
    let mut unknown = good.clone();
    unknown[2] = (unknown[2] & 0x1f) | (6 << 5);
    let cases: Vec<(&str, Vec<u8>, usize, Vec<&str>)> = vec![
        (
            "truncated.zarr",
            good[..good.len() - 10].to_vec(),
            200,
            vec!["blosc", "ends early"],
        ),
        (
            "header.zarr",
            good[..10].to_vec(),
            200,
            vec!["ends early", "16-byte header"],
        ),
        // The frame holds 100x200 samples, the chunk 100x199.
        (
            "large.zarr",
            good.clone(),
            199,
            vec!["claims 40000", "more than the 39800"],
        ),
        (
            "snappy.zarr",
            snappy,
            200,
            vec!["compressor snappy", "not supported"],
        ),
        ("unknown.zarr", unknown, 200, vec!["compressor code 6"]),
    ];
    for (name, frame, nx, needles) in cases {
        let a = v2_array(dir.path(), name, "<u2", 1, 100, nx, &frame);
        let e = open_checked(&a).unwrap_err();
        assert_format_error(e, "0.0.0", &needles);
    }
    // A frame decoding to fewer bytes than its chunk is truncated.
    let a = v2_array(dir.path(), "short.zarr", "<u2", 1, 101, 200, &good);
    assert_format_error(open_checked(&a).unwrap_err(), "0.0.0", &["truncated"]);
}
