//! Zarr data types wider than a volume holds (read as float32, with a
//! note) and sharded v3 arrays (`sharding_indexed`), every fixture written
//! by `write_array_f64` with its own CRC-32C, checked sample by sample.

use super::*;

/// Sample values of a wide type, its extremes and values float32 cannot
/// hold exactly among them.
fn wide_values(wide: &str, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let k = i as f64;
            match (wide, i % 7) {
                ("uint32", 0) => u32::MAX as f64,
                ("uint32", 1) => 16_777_217.0,
                ("uint32", _) => ((i as u64 * 2_654_435_761) % (1 << 32)) as f64,
                ("int32", 0) => i32::MIN as f64,
                ("int32", 1) => -16_777_219.0,
                ("int32", _) => ((i as i64 * 2_654_435_761) % (1 << 31)) as f64 - 1e9,
                ("float64", 0) => 0.1 * k,
                ("float64", 1) => -3.0e38,
                ("float64", 2) => 1e-300,
                ("float64", _) => (k * 0.37 - 5.0) * 10f64.powi((i % 5) as i32 - 2),
                _ => unreachable!(),
            }
        })
        .collect()
}

#[test]
fn the_test_crc32c_is_the_castagnoli_crc() {
    // The check value of CRC-32C.
    assert_eq!(crc32c(b"123456789"), 0xE306_9283);
}

#[test]
fn wide_types_are_read_as_float32_with_a_note() {
    let dir = tempfile::tempdir().unwrap();
    let shape = [5, 6, 7];
    for wide in ["uint32", "int32", "float64"] {
        let data = wide_values(wide, 5 * 6 * 7);
        for v3 in [false, true] {
            for (big, compressor) in [(false, None), (true, Some("zstd")), (false, Some("gzip"))] {
                let spec = Spec {
                    wide: Some(wide),
                    big,
                    compressor,
                    fill: if wide == "float64" && v3 {
                        json!("0x3FF8000000000000")
                    } else {
                        json!(3)
                    },
                    skip: vec![vec![1, 0, 1]],
                    ..Spec::new(v3, SampleType::F32)
                };
                let p = dir
                    .path()
                    .join(format!("{wide}-{v3}-{big}-{}", compressor.unwrap_or("raw")));
                let seen = write_array_f64(&p, &shape, &[3, 4, 4], &data, &spec);
                let want: Vec<f32> = seen.iter().map(|&v| v as f32).collect();
                // The fill value is seen where the chunk is missing.
                let fill = if wide == "float64" && v3 { 1.5 } else { 3.0 };
                assert!(seen.contains(&fill));
                let v = open_default(&p).unwrap();
                check(&v, SampleType::F32, [7, 6, 5], &want);
                let note = v.conversion.as_deref().expect("a conversion note");
                assert!(note.contains(wide) && note.contains("float32"), "{note}");
                let s = FileSlices::open_with(&p, &ArraySelection::default(), 1 << 20)
                    .unwrap()
                    .unwrap();
                assert_eq!(s.conversion(), Some(note));
            }
        }
    }
    // Some values really are rounded: the conversion is float32's nearest.
    assert_ne!(16_777_217.0f64 as f32 as f64, 16_777_217.0);
    // The engine's own types carry no note.
    let p = dir.path().join("u16");
    let data = values(SampleType::U16, 5 * 6 * 7);
    write_array(
        &p,
        &shape,
        &[3, 4, 4],
        &data,
        &Spec::new(true, SampleType::U16),
    );
    assert_eq!(open_default(&p).unwrap().conversion, None);
    // float64 beyond float32's range is refused as non-finite, both ways.
    let p = dir.path().join("huge");
    let mut huge = wide_values("float64", 5 * 6 * 7);
    huge[100] = 1e39;
    let spec = Spec {
        wide: Some("float64"),
        ..Spec::new(true, SampleType::F32)
    };
    write_array_f64(&p, &shape, &[3, 4, 4], &huge, &spec);
    refused(&p, "huge", &["non-finite"]);
}

/// The shard layouts tried: index at the end or start, with or without
/// its checksum, inner chunks compressed or not, transposed or not.
fn shard_specs() -> Vec<Spec> {
    let mut specs = Vec::new();
    for (i, (index_at_end, crc)) in [(true, true), (false, true), (true, false), (false, false)]
        .into_iter()
        .enumerate()
    {
        let compressor = [Some("zstd"), None, Some("gzip"), None][i];
        specs.push(Spec {
            compressor,
            big: i == 2,
            order: (i == 3).then(|| vec![2, 0, 1]),
            // A missing inner chunk, and a shard with no chunk stored.
            shard: Some(ShardSpec {
                inner: vec![2, 3, 4],
                index_at_end,
                crc,
                skip: vec![vec![0, 1, 0], vec![3, 0, 2]],
            }),
            fill: json!(9),
            ..Spec::new(true, SampleType::U16)
        });
    }
    specs
}

#[test]
fn sharded_arrays_are_read_through_their_indices() {
    let dir = tempfile::tempdir().unwrap();
    // Shards of 4x6x8 (2x2x2 inner chunks of 2x3x4), partial at every edge.
    let shape = [7, 10, 13];
    let data = values(SampleType::U16, 7 * 10 * 13);
    for (i, spec) in shard_specs().into_iter().enumerate() {
        let p = dir.path().join(format!("sharded-{i}"));
        let seen = write_array(&p, &shape, &[4, 6, 8], &data, &spec);
        assert!(seen.contains(&9.0));
        // 2x2x2 shard files, and no file per inner chunk.
        assert!(p.join("c/1/1/1").is_file() && !p.join("c/3/3/3").exists());
        check(
            &open_default(&p).unwrap(),
            SampleType::U16,
            [13, 10, 7],
            &seen,
        );
        // A shard file that is not there holds the fill value.
        std::fs::remove_file(p.join("c/1/0/1")).unwrap();
        let mut without = seen.clone();
        for z in 4..7 {
            for y in 0..6 {
                for x in 8..13 {
                    without[(z * 10 + y) * 13 + x] = 9.0;
                }
            }
        }
        check(
            &open_default(&p).unwrap(),
            SampleType::U16,
            [13, 10, 7],
            &without,
        );
    }
}

#[test]
fn streamed_sharded_encodes_equal_in_memory_encodes() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sharded.zarr");
    let data = values(SampleType::U16, 11 * 10 * 13);
    let spec = shard_specs().swap_remove(1);
    write_array(&p, &[11, 10, 13], &[4, 6, 8], &data, &spec);
    let volume = open_volume(&p, None).unwrap();
    let options = StoreOptions::default();
    for limit in [64 << 20, 8 * 13 * 10 * 2] {
        let mut source = FileSlices::open_with(&p, &ArraySelection::default(), limit)
            .unwrap()
            .unwrap();
        assert!(
            super::super::in_memory_store(&volume, options)
                == super::super::streamed_store(&mut source, options),
            "slabs of {limit} B: the streamed store differs"
        );
    }
}

#[test]
fn damaged_shards_and_unsupported_sharding_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let data = values(SampleType::U16, 7 * 10 * 13);
    let write = |name: &str, spec: &Spec| {
        let p = dir.path().join(name);
        write_array(&p, &[7, 10, 13], &[4, 6, 8], &data, spec);
        p
    };
    let specs = shard_specs();
    // Index at the end with a checksum, inner chunks of zstd.
    let p = write("end-crc", &specs[0]);
    let shard = p.join("c/0/0/0");
    let bytes = std::fs::read(&shard).unwrap();
    let file = "end-crc/c/0/0/0";
    std::fs::write(&shard, &bytes[..100]).unwrap();
    refused(&p, file, &["shard is truncated", "132 bytes", "holds 100"]);
    let mut flipped = bytes.clone();
    let at = bytes.len() - 20;
    flipped[at] ^= 1;
    std::fs::write(&shard, &flipped).unwrap();
    refused(&p, file, &["CRC-32C"]);
    // An inner chunk's bytes damaged: the error names it in its shard.
    let mut garbage = bytes.clone();
    for b in &mut garbage[..8] {
        *b = 0x55;
    }
    std::fs::write(&shard, &garbage).unwrap();
    refused(
        &p,
        file,
        &["inner chunk [0, 0, 0]", "cannot be decompressed"],
    );
    // Without a checksum, an index pointing past the file.
    let p = write("end-plain", &specs[2]);
    let shard = p.join("c/0/0/0");
    let mut bytes = std::fs::read(&shard).unwrap();
    let index = bytes.len() - 128;
    bytes[index + 16..index + 24].copy_from_slice(&1_000_000u64.to_le_bytes());
    std::fs::write(&shard, &bytes).unwrap();
    refused(
        &p,
        "end-plain/c/0/0/0",
        &["shard index is damaged", "chunk 1", "at 1000000"],
    );
    // An uncompressed inner chunk of the wrong length.
    let p = write("start-plain", &specs[3]);
    let shard = p.join("c/0/0/0");
    let mut bytes = std::fs::read(&shard).unwrap();
    bytes[8..16].copy_from_slice(&10u64.to_le_bytes());
    std::fs::write(&shard, &bytes).unwrap();
    refused(
        &p,
        "start-plain/c/0/0/0",
        &["inner chunk [0, 0, 0]", "truncated"],
    );
    // Metadata the reader does not take, each refused naming zarr.json.
    let edits: [(&str, Value, &str); 5] = [
        (
            "/codecs/0/configuration/chunk_shape",
            json!([3, 3, 4]),
            "must divide the shard shape",
        ),
        (
            "/codecs/0/configuration/index_codecs",
            json!([{"name": "bytes", "configuration": {"endian": "big"}}]),
            "index_codecs",
        ),
        (
            "/chunk_grid/configuration/chunk_shape",
            json!([1u64 << 40, 3u64 << 40, 1u64 << 40]),
            "index would take more than",
        ),
        (
            "/codecs/0/configuration/index_location",
            json!("middle"),
            "index_location",
        ),
        (
            "/codecs/0/configuration/codecs",
            json!([{"name": "sharding_indexed", "configuration": {}}]),
            "inside a sharding codec",
        ),
    ];
    for (i, (pointer, value, needle)) in edits.into_iter().enumerate() {
        let p = write(&format!("meta-{i}"), &specs[0]);
        let meta = p.join("zarr.json");
        let mut m: Value = serde_json::from_slice(&std::fs::read(&meta).unwrap()).unwrap();
        *m.pointer_mut(pointer).unwrap() = value;
        write_json(&meta, &m);
        refused(&p, &format!("meta-{i}/zarr.json"), &[needle]);
    }
    // A compressor after the sharding codec.
    let p = write("after", &specs[0]);
    let meta = p.join("zarr.json");
    let mut m: Value = serde_json::from_slice(&std::fs::read(&meta).unwrap()).unwrap();
    m["codecs"]
        .as_array_mut()
        .unwrap()
        .push(json!({"name": "zstd", "configuration": {"level": 1}}));
    write_json(&meta, &m);
    refused(&p, "after/zarr.json", &["only codec"]);
}
