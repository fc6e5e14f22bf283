//! Refusal of damaged, foreign or outdated stores, and writes that never
//! leave half a file.

use super::*;

// ---------------------------------------------------------------------------
// Refusals

#[test]
fn a_flipped_payload_byte_is_a_checksum_error() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([40, 41, 42], Some(4));
    let path = store_in(dir.path(), &enc);
    let h = read_header(&path).unwrap();
    let original = std::fs::read(&path).unwrap();
    for level in [0, 1, 7, h.finest_level()] {
        let s = h.level_section(level);
        let ci = s.chunks.len() / 2;
        let c = s.chunks[ci];
        let mut bytes = original.clone();
        bytes[(c.offset + c.length / 3) as usize] ^= 0x10;
        std::fs::write(&path, &bytes).unwrap();
        assert_refused(
            read_store(&path),
            &path,
            &["checksum", &format!("level {level} chunk {ci}")],
        );
        let reader = StoreReader::open(&path).unwrap();
        assert_refused(reader.read_chunk(level, ci), &path, &["checksum"]);
        // Coarser prefixes do not touch the damaged chunk.
        if level > 0 {
            read_prefix(&path, level - 1).unwrap();
        }
    }
}

#[test]
fn a_flipped_diamond_metadata_byte_is_a_checksum_error() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([40, 41, 42], Some(4));
    let path = store_in(dir.path(), &enc);
    let h = read_header(&path).unwrap();
    let original = std::fs::read(&path).unwrap();
    for level in [1, 7, h.finest_level()] {
        let s = h.meta_section(level).unwrap();
        let ci = s.chunks.len() / 2;
        let c = s.chunks[ci];
        let mut bytes = original.clone();
        bytes[(c.offset + c.length / 3) as usize] ^= 0x10;
        std::fs::write(&path, &bytes).unwrap();
        let needles = [
            "corrupted",
            "checksum",
            &format!("diamond metadata of level {level} chunk {ci}"),
        ];
        // Refused whether the metadata is decoded or only verified.
        assert_refused(read_store(&path), &path, &needles);
        assert_refused(read_store_with_meta(&path), &path, &needles);
        assert_refused(read_prefix(&path, level), &path, &needles);
        let reader = StoreReader::open(&path).unwrap();
        assert_refused(reader.read_meta_chunk(level, ci), &path, &needles);
        // The coefficients of that chunk are intact, and coarser prefixes do
        // not touch the damaged chunk.
        reader.read_chunk(level, ci).unwrap();
        read_prefix(&path, level - 1).unwrap();
    }
}

#[test]
fn a_store_truncated_inside_diamond_metadata_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([40, 41, 42], Some(4));
    let path = store_in(dir.path(), &enc);
    let h = read_header(&path).unwrap();
    let original = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.tlod");
    for level in [1, 8, h.finest_level()] {
        let s = h.meta_section(level).unwrap();
        let ci = s.chunks.len() / 2;
        let c = s.chunks[ci];
        let len = (c.offset + c.length / 2) as usize;
        std::fs::write(&cut, &original[..len]).unwrap();
        assert_refused(read_store(&cut), &cut, &["truncated"]);
        assert_refused(read_store_with_meta(&cut), &cut, &["truncated"]);
        assert_refused(read_header(&cut), &cut, &["truncated"]);
        assert_refused(
            read_prefix(&cut, level),
            &cut,
            &[
                "truncated",
                &format!("diamond metadata of level {level} chunk {ci}"),
            ],
        );
        let reader = StoreReader::open(&cut).unwrap();
        assert_refused(reader.read_meta_chunk(level, ci), &cut, &["truncated"]);
        if ci > 0 {
            reader.read_meta_chunk(level, 0).unwrap();
        }
        read_prefix(&cut, level - 1).unwrap();
    }
}

#[test]
fn every_flipped_header_byte_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([17, 9, 13], Some(3));
    let path = store_in(dir.path(), &enc);
    let original = std::fs::read(&path).unwrap();
    let end = header_len(&original);
    for pos in 0..end {
        let mut bytes = original.clone();
        bytes[pos] ^= 0x04;
        std::fs::write(&path, &bytes).unwrap();
        let needles: &[&str] = match pos {
            0..8 => &["not a tetralod store"],
            8..12 => &["version"],
            12..16 => &[],
            _ => &["checksum"],
        };
        assert_refused(read_store(&path), &path, needles);
        assert_refused(read_header(&path), &path, needles);
    }
}

#[test]
fn a_truncated_store_is_refused_at_every_cut() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([37, 5, 20], Some(2));
    let path = store_in(dir.path(), &enc);
    let original = std::fs::read(&path).unwrap();
    let hl = header_len(&original);
    let n = original.len();
    let cut = dir.path().join("cut.tlod");
    for len in [
        0,
        1,
        5,
        8,
        11,
        12,
        15,
        16,
        17,
        hl / 2,
        hl - 4,
        hl - 1,
        hl,
        hl + 1,
        hl + 4,
        n / 2,
        n - 1,
    ] {
        std::fs::write(&cut, &original[..len]).unwrap();
        assert_refused(read_store(&cut), &cut, &["truncated"]);
        assert_refused(read_header(&cut), &cut, &["truncated"]);
        if len < hl {
            assert_refused(read_prefix(&cut, 0), &cut, &["truncated"]);
        }
    }
    // Extra bytes after the end are refused too.
    let mut longer = original.clone();
    longer.extend_from_slice(b"junk");
    std::fs::write(&cut, &longer).unwrap();
    assert_refused(read_store(&cut), &cut, &["after the end"]);
}

#[test]
fn a_foreign_file_is_not_a_store() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("foreign.tlod");
    std::fs::write(&path, b"P3\n2 2\n255\n0 0 0 255 255 255 0 0 0 1 2 3\n").unwrap();
    assert_refused(read_store(&path), &path, &["not a tetralod store"]);
    assert_refused(read_header(&path), &path, &["not a tetralod store"]);
    std::fs::write(&path, b"TL").unwrap();
    assert_refused(read_store(&path), &path, &["truncated"]);
    std::fs::write(&path, b"XL").unwrap();
    assert_refused(read_store(&path), &path, &["not a tetralod store"]);
    let missing = dir.path().join("missing.tlod");
    assert_refused(read_store(&missing), &missing, &[]);
}

#[test]
fn other_format_versions_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([17, 9, 13], Some(3));
    let path = store_in(dir.path(), &enc);
    let original = std::fs::read(&path).unwrap();
    // The version in the prefix and in the header agree: a store of
    // another version.
    for (version, why) in [
        (99u32, "newer tetralod"),
        (6, "newer tetralod"),
        (0, "damaged"),
    ] {
        std::fs::write(&path, &original).unwrap();
        rewrite_header(&path, &[], |v, _| v["version"] = version.into());
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[8..12].copy_from_slice(&version.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let msg = assert_refused(
            read_store(&path),
            &path,
            &["not supported", "reads versions 2 to 5", why],
        );
        assert!(msg.contains(&format!("format version {version} ")), "{msg}");
        assert_refused(read_header(&path), &path, &["version"]);
    }
    // A damaged prefix (a flipped bit) beside an intact header saying 5 is
    // damage, not a newer tetralod.
    for version in [0u32, 6, 7, 0x105, 5 | 1 << 31] {
        let mut bytes = original.clone();
        bytes[8..12].copy_from_slice(&version.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let msg = assert_refused(
            read_store(&path),
            &path,
            &[
                "corrupted",
                "damaged",
                &format!("format version {version} "),
                "says 5",
            ],
        );
        assert!(!msg.contains("newer"), "{msg}");
    }
}

/// A genuine version-1 store holding what `raw` (a store with raw chunks)
/// holds but the diamond metadata: its sections with their chunk tables in
/// the JSON, levels without `meta_bytes`, payload without the `"diamonds"`
/// sections, version 1 in the prefix and the header.
fn v1_from_raw(raw: &[u8]) -> Vec<u8> {
    let json = header_with_json_chunks(raw);
    let kept: Vec<serde_json::Value> = json["sections"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["kind"] != "diamonds")
        .cloned()
        .collect();
    let mut prefix = raw[..8].to_vec();
    prefix.extend_from_slice(&1u32.to_le_bytes());
    // The payload of the kept sections, end to end, as offsets from its start.
    let mut payload = Vec::new();
    let mut relative = Vec::new();
    for s in &kept {
        let from = s["offset"].as_u64().unwrap();
        let mut s = s.clone();
        let to = payload.len() as u64;
        s["offset"] = to.into();
        for c in s["chunks"].as_array_mut().unwrap() {
            let off = c["offset"].as_u64().unwrap();
            c["offset"] = (off - from + to).into();
        }
        let len = s["length"].as_u64().unwrap() as usize;
        payload.extend_from_slice(&raw[from as usize..from as usize + len]);
        relative.push(s);
    }
    let mut v = json.clone();
    v["version"] = 1.into();
    for l in v["levels"].as_array_mut().unwrap() {
        l.as_object_mut().unwrap().remove("meta_bytes").unwrap();
    }
    v["sections"] = relative.into();
    let payload_len = payload.len() as i64;
    let (mut out, _) = header_bytes(
        &prefix,
        0,
        0,
        |v, delta| {
            shift_sections(v, delta);
            v["file_size"] = (payload_len + delta).into();
        },
        &v,
    );
    out.extend_from_slice(&payload);
    out
}

#[test]
fn a_version_4_store_is_read_like_the_version_5_store() {
    // Version 4 wrote raw `q5` chunks as version 5 does (it lacked only the
    // based encoding): the raw store relabelled is a genuine version-4
    // store, integer grids of step 1 included.
    let dir = tempfile::tempdir().unwrap();
    use tetralod::wavelet::transform::Transform;
    let volume = Volume::from_fn([17, 12, 9], SampleType::I16, |x, y, z| {
        ((x * 977 + y * 131 + z * 4093) % 6000) as f32 - 1500.0
    })
    .unwrap();
    for transform in [Transform::F32, Transform::Integer] {
        let enc =
            EncodedVolume::encode_with_transform(&volume, Some(2), transform, |_, _| {}).unwrap();
        let path = dir.path().join("v5.tlod");
        write_raw_store(&path, &enc).unwrap();
        let old = dir.path().join("v4.tlod");
        std::fs::copy(&path, &old).unwrap();
        rewrite_header(&old, &[], |v, _| v["version"] = 4.into());
        let mut bytes = std::fs::read(&old).unwrap();
        bytes[8..12].copy_from_slice(&4u32.to_le_bytes());
        std::fs::write(&old, &bytes).unwrap();
        assert_eq!(read_header(&old).unwrap().version, 4);
        let (e4, m4) = read_store_with_meta(&old).unwrap();
        let (e5, m5) = read_store_with_meta(&path).unwrap();
        assert_eq!(
            bits(&e4.coefficients),
            bits(&e5.coefficients),
            "{transform:?}"
        );
        assert_eq!(meta_bits(&m4), meta_bits(&m5), "{transform:?}");
    }
}

#[test]
fn a_version_3_store_is_read_like_the_current_store() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([17, 9, 13], Some(3));
    for (name, path) in [
        ("compressed", store_in(dir.path(), &enc)),
        ("raw", {
            let p = dir.path().join("raw.tlod");
            write_raw_store(&p, &enc).unwrap();
            p
        }),
    ] {
        let v4 = std::fs::read(&path).unwrap();
        let v3 = v3_of_current(&v4);
        // The chunk tables moved from the index into the JSON.
        assert!(json_end(&v3) > header_len(&v4), "{name}");
        let old = dir.path().join("v3.tlod");
        std::fs::write(&old, &v3).unwrap();
        let (h3, h4) = (read_header(&old).unwrap(), read_header(&path).unwrap());
        assert_eq!(h3.version, 3);
        assert_eq!(h3.levels, h4.levels, "{name}");
        let shift = h3.header_bytes - h4.header_bytes;
        for (a, b) in h3.sections.iter().zip(&h4.sections) {
            assert_eq!(
                (a.length, a.crc32, a.chunks.len()),
                (b.length, b.crc32, b.chunks.len())
            );
            for (x, y) in a.chunks.iter().zip(&b.chunks) {
                assert_eq!(x.offset, y.offset + shift);
                assert_eq!(
                    (x.length, x.crc32, x.vertices),
                    (y.length, y.crc32, y.vertices)
                );
            }
        }
        let (e3, m3) = read_store_with_meta(&old).unwrap();
        let (e4, m4) = read_store_with_meta(&path).unwrap();
        assert_eq!(bits(&e3.coefficients), bits(&e4.coefficients), "{name}");
        assert_eq!(bits(&e4.coefficients), bits(&enc.coefficients), "{name}");
        assert_eq!(meta_bits(&m3), meta_bits(&m4), "{name}");
        // A damaged chunk table in the JSON is refused.
        let mut json = header_json(&v3);
        json["sections"][2]["chunks"][0]["offset"] = 7.into();
        let (mut bad, _) = header_bytes(&v3[..12], json_end(&v3), json_end(&v3), |_, _| {}, &json);
        bad.extend_from_slice(&v3[json_end(&v3)..]);
        std::fs::write(&old, &bad).unwrap();
        assert_refused(
            read_header(&old),
            &old,
            &["corrupted header", "out of place"],
        );
    }
}

#[test]
fn a_version_1_store_is_refused_with_advice_to_re_encode() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([17, 9, 13], Some(3));
    let raw = std::fs::read(raw_store_in(dir.path(), &enc)).unwrap();
    let v1 = v1_from_raw(&raw);
    // It is the coefficients-only layout of version 1.
    let l = enc.lattice;
    assert_eq!(v1.len(), header_len(&v1) + 4 * l.padded_len());
    let path = dir.path().join("old.tlod");
    std::fs::write(&path, &v1).unwrap();
    let needles = [
        "format version 1 is no longer supported",
        "reads versions 2 to 5",
        "older tetralod",
        "re-encode the volume with `tetralod encode`",
    ];
    assert_refused(read_store(&path), &path, &needles);
    assert_refused(read_store_with_meta(&path), &path, &needles);
    assert_refused(read_header(&path), &path, &needles);
    assert_refused(read_prefix(&path, 0), &path, &needles);
    assert_refused(StoreReader::open(&path).map(|_| ()), &path, &needles);
}

#[test]
fn unknown_sections_are_skipped_when_optional_and_refused_when_required() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([17, 9, 13], Some(3));
    let path = dir.path().join("ext.tlod");
    let extra = b"per-diamond errors, one day.";
    let add =
        |optional: bool| {
            write_store(&path, &enc).unwrap();
            rewrite_header(&path, extra, |v, end| {
                v["future_field"] = "ignored".into();
                v["sections"].as_array_mut().unwrap().push(serde_json::json!({
                "kind": "diamond-errors", "level": 3, "optional": optional, "encoding": "f16le",
                "offset": end, "length": extra.len(), "crc32": crc32fast_hash(extra),
                "chunks": []
            }));
            });
        };
    add(true);
    let back = read_store(&path).unwrap();
    assert_eq!(bits(&back.coefficients), bits(&enc.coefficients));
    let h = read_header(&path).unwrap();
    assert!(h
        .sections
        .iter()
        .any(|s| s.kind == "diamond-errors" && !s.is_known()));

    add(false);
    assert_refused(read_store(&path), &path, &["diamond-errors"]);

    // A known section in an encoding this version does not know.
    let index_of = |v: &serde_json::Value, kind: &str, level: u32| {
        v["sections"]
            .as_array()
            .unwrap()
            .iter()
            .position(|s| s["kind"] == kind && s["level"] == level)
            .unwrap()
    };
    for (kind, what) in [
        ("details", "level 2 uses"),
        ("diamonds", "diamond metadata of level 2 uses"),
    ] {
        write_store(&path, &enc).unwrap();
        rewrite_header(&path, &[], |v, _| {
            let i = index_of(v, kind, 2);
            v["sections"][i]["encoding"] = "zstd-f32".into();
        });
        assert_refused(read_store(&path), &path, &["encoding", "zstd-f32", what]);
    }
    // The unquantized metadata of earlier builds.
    write_store(&path, &enc).unwrap();
    rewrite_header(&path, &[], |v, _| {
        let i = index_of(v, "diamonds", 1);
        v["sections"][i]["encoding"] = "f32le".into();
    });
    assert_refused(
        read_store_with_meta(&path),
        &path,
        &[
            "diamond metadata of level 1",
            "\"f32le\"",
            "supports [\"q5\"",
        ],
    );
    // The quantization grids missing or unusable.
    write_store(&path, &enc).unwrap();
    rewrite_header(&path, &[], |v, _| {
        v.as_object_mut().unwrap().remove("diamond_quantization");
    });
    assert_refused(
        read_header(&path),
        &path,
        &["diamond quantization is missing"],
    );
    for (field, value) in [
        ("range_step", serde_json::json!(0.0)),
        ("range_step", serde_json::json!("nan")),
        ("error_min", serde_json::json!(-1.0)),
        ("range_base", serde_json::json!("inf")),
    ] {
        write_store(&path, &enc).unwrap();
        rewrite_header(&path, &[], |v, _| {
            v["diamond_quantization"][field] = value.clone();
        });
        assert_refused(
            read_header(&path),
            &path,
            &["corrupted header", "invalid diamond quantization"],
        );
    }

    // A header that no longer matches the layout.
    write_store(&path, &enc).unwrap();
    rewrite_header(&path, &[], |v, _| {
        v["dims"] = serde_json::json!([17, 9, 20]);
    });
    assert_refused(read_store(&path), &path, &["corrupted header"]);
    for (kind, what) in [
        ("details", "level 4 is missing"),
        ("diamonds", "the diamond metadata of level 4 is missing"),
    ] {
        write_store(&path, &enc).unwrap();
        rewrite_header(&path, &[], |v, _| {
            let i = index_of(v, kind, 4);
            v["sections"].as_array_mut().unwrap().remove(i);
        });
        assert_refused(read_store(&path), &path, &[what]);
    }
    // Metadata stored twice, or for level 0.
    write_store(&path, &enc).unwrap();
    rewrite_header(&path, &[], |v, _| {
        let i = index_of(v, "diamonds", 3);
        let copy = v["sections"][i].clone();
        v["sections"].as_array_mut().unwrap().push(copy);
    });
    assert_refused(read_store(&path), &path, &["corrupted header", "twice"]);
    write_store(&path, &enc).unwrap();
    rewrite_header(&path, &[], |v, _| {
        let i = index_of(v, "diamonds", 1);
        v["sections"][i]["level"] = 0.into();
    });
    assert_refused(read_store(&path), &path, &["corrupted header", "diamonds"]);
}

// ---------------------------------------------------------------------------
// Atomic writes

fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_failed_write_leaves_the_existing_store_and_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let first = encoded([17, 9, 13], Some(3));
    let path = store_in(dir.path(), &first);
    let before = std::fs::read(&path).unwrap();
    let second = encoded([37, 5, 20], Some(2));

    // The temporary name is taken by a folder (never removed, never written
    // through): the write fails before touching the store.
    let tmp = tetralod::store::atomic_write::temporary_name(&path);
    std::fs::create_dir(&tmp).unwrap();
    assert_refused(write_store(&path, &second), &path, &[]);
    assert_eq!(std::fs::read(&path).unwrap(), before);
    std::fs::remove_dir(&tmp).unwrap();
    assert_eq!(names_in(dir.path()), vec!["volume.tlod".to_string()]);

    // The rename fails: the target is a directory.
    let target = dir.path().join("occupied");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("keep"), b"x").unwrap();
    assert_refused(write_store(&target, &second), &target, &[]);
    assert_eq!(
        names_in(dir.path()),
        vec!["occupied".to_string(), "volume.tlod".to_string()]
    );
    assert_eq!(std::fs::read(&path).unwrap(), before);

    // The directory does not exist.
    let nowhere = dir.path().join("no-such-dir").join("v.tlod");
    assert_refused(write_store(&nowhere, &second), &nowhere, &[]);

    // An inconsistent volume or metadata is refused before anything is
    // written.
    let meta = DiamondMeta::compute(&second);
    let mut broken = second.clone();
    broken.coefficients.pop();
    assert_refused(
        tetralod::store::write_store(&path, &broken, &meta),
        &path,
        &["coefficients"],
    );
    let short = DiamondMeta::compute(&encoded([17, 9, 13], Some(3)));
    assert_ne!(short.len(), meta.len());
    assert_refused(
        tetralod::store::write_store(&path, &second, &short),
        &path,
        &["diamond metadata"],
    );
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(
        bits(&read_store(&path).unwrap().coefficients),
        bits(&first.coefficients)
    );
}

#[test]
fn a_header_whose_geometry_means_nothing_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([9, 8, 7], Some(2));
    let path = store_in(dir.path(), &enc);
    type Edit = fn(&mut serde_json::Value);
    let edits: [(Edit, &str); 7] = [
        (|v| v["spacing"][0] = "nan".into(), "spacing"),
        (|v| v["spacing"][1] = 0.0.into(), "spacing"),
        (|v| v["spacing"][2] = (-1.0).into(), "spacing"),
        (|v| v["origin"][0] = "inf".into(), "origin"),
        (|v| v["value_range"][0] = "nan".into(), "value range"),
        (|v| v["value_range"][1] = "-inf".into(), "value range"),
        (
            |v| v["value_range"] = serde_json::json!([5.0, 1.0]),
            "value range",
        ),
    ];
    for (edit, what) in edits {
        write_store(&path, &enc).unwrap();
        rewrite_header(&path, &[], |v, _| edit(v));
        assert_refused(read_header(&path), &path, &["corrupted header", what]);
        assert_refused(StoreReader::open(&path), &path, &[what]);
    }
    // The same rewrite with the written values is accepted.
    write_store(&path, &enc).unwrap();
    rewrite_header(&path, &[], |_, _| {});
    assert!(read_store(&path).is_ok());
}
