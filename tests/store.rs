//! The progressive store `.tlod` (DESIGN §7): layout coverage, round trips
//! of coefficients and diamond metadata, and the progressive prefix; refusal
//! of damaged, foreign or outdated files is in [`refusal`].

use std::path::{Path, PathBuf};
use tetralod::diamond::bounds::{DiamondMeta, NO_DIAMOND};
use tetralod::store::layout::{morton_key, LevelGrid};
use tetralod::store::{
    chunk_of_vertex, chunk_vertices, level_chunks, locate_vertex, read_header, read_prefix,
    read_store, read_store_with_meta, StoreOptions, StoreReader, StoreSummary,
};
use tetralod::wavelet::lattice::Lattice;
use tetralod::{EncodedVolume, SampleType, Volume};

mod refusal;

fn field(x: usize, y: usize, z: usize) -> f32 {
    let (x, y, z) = (x as f32, y as f32, z as f32);
    (0.37 * x).sin() * 40.0 + (0.21 * y + 0.05 * z).cos() * 25.0 + 0.3 * x * y / (1.0 + z)
}

fn encoded(dims: [usize; 3], octaves: Option<u32>) -> EncodedVolume {
    let mut v = Volume::from_fn(dims, SampleType::U16, field).unwrap();
    v.spacing = [0.7, 1.0 / 3.0, 2.5e-3];
    v.origin = [-12.345678901234567, 0.1, 1e10];
    EncodedVolume::encode(&v, octaves).unwrap()
}

/// Writes `enc` with its computed metadata.
fn write_store(path: &Path, enc: &EncodedVolume) -> tetralod::Result<StoreSummary> {
    tetralod::store::write_store(path, enc, &DiamondMeta::compute(enc))
}

fn store_in(dir: &Path, enc: &EncodedVolume) -> PathBuf {
    let path = dir.join("volume.tlod");
    write_store(&path, enc).unwrap();
    path
}

/// Writes `enc` with raw fixed-size chunks (the layout the byte counts of
/// these tests describe).
fn write_raw_store(path: &Path, enc: &EncodedVolume) -> tetralod::Result<StoreSummary> {
    tetralod::store::write_store_with(path, enc, &DiamondMeta::compute(enc), StoreOptions::raw())
}

fn raw_store_in(dir: &Path, enc: &EncodedVolume) -> PathBuf {
    let path = dir.join("volume.tlod");
    write_raw_store(&path, enc).unwrap();
    path
}

/// Asserts that `r` failed with a message naming `path` and containing every
/// one of `needles` (case-insensitive).
#[track_caller]
fn assert_refused<T>(r: tetralod::Result<T>, path: &Path, needles: &[&str]) -> String {
    let msg = match r {
        Ok(_) => panic!(
            "{} was accepted, expected an error with {needles:?}",
            path.display()
        ),
        Err(e) => e.to_string(),
    };
    assert!(
        msg.contains(&path.display().to_string()),
        "message does not name the file: {msg}"
    );
    let lower = msg.to_lowercase();
    for n in needles {
        assert!(
            lower.contains(&n.to_lowercase()),
            "message lacks {n:?}: {msg}"
        );
    }
    msg
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The end of the header JSON and its checksum: `20 + L`.
fn json_end(bytes: &[u8]) -> usize {
    20 + u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize
}

fn header_json(bytes: &[u8]) -> serde_json::Value {
    serde_json::from_slice(&bytes[16..json_end(bytes) - 4]).unwrap()
}

/// Where the payload starts: after the JSON and (versions 4 and later) the chunk
/// index of 8 bytes a chunk.
fn header_len(bytes: &[u8]) -> usize {
    let entries = header_json(bytes)["chunk_index"]["entries"]
        .as_u64()
        .unwrap_or(0);
    json_end(bytes) + 8 * entries as usize
}

/// The prefix, JSON and checksum of a header holding `v`, padded so that
/// the JSON region ends at `end` or later: `(bytes, end)`, where `edit(v,
/// delta)` moves `v`'s offsets by the payload's shift `delta`.
fn header_bytes(
    magic_and_version: &[u8],
    mut end: usize,
    old_end: usize,
    edit: impl Fn(&mut serde_json::Value, i64),
    v: &serde_json::Value,
) -> (Vec<u8>, usize) {
    loop {
        let mut v = v.clone();
        edit(&mut v, end as i64 - old_end as i64);
        let mut text = serde_json::to_vec(&v).unwrap();
        if 20 + text.len() <= end {
            text.resize(end - 20, b' ');
            let mut out = magic_and_version.to_vec();
            out.extend_from_slice(&(text.len() as u32).to_le_bytes());
            out.extend_from_slice(&text);
            out.extend_from_slice(&crc32fast_hash(&text).to_le_bytes());
            return (out, end);
        }
        end = (20 + text.len()).next_multiple_of(8);
    }
}

/// Moves every section offset of header `v` by `delta`.
fn shift_sections(v: &mut serde_json::Value, delta: i64) {
    let shift = |x: &mut serde_json::Value| *x = (x.as_i64().unwrap() + delta).into();
    for s in v["sections"].as_array_mut().unwrap() {
        shift(&mut s["offset"]);
        // (`get_mut`: indexing a missing key would insert a null.)
        if let Some(chunks) = s.get_mut("chunks").and_then(|c| c.as_array_mut()) {
            for c in chunks {
                shift(&mut c["offset"]);
            }
        }
    }
}

/// Rewrites the header JSON of the store at `path` with `edit`, moving the
/// chunk index and the payload (and every offset) so the file stays
/// consistent; `extra` bytes are appended to the payload.
fn rewrite_header(path: &Path, extra: &[u8], edit: impl Fn(&mut serde_json::Value, u64)) {
    let bytes = std::fs::read(path).unwrap();
    let old_end = json_end(&bytes);
    let json = header_json(&bytes);
    let old_size = bytes.len() as i64;
    let (mut out, _) = header_bytes(
        &bytes[..12],
        old_end,
        old_end,
        |v, delta| {
            shift_sections(v, delta);
            v["file_size"] = (old_size + delta + extra.len() as i64).into();
            edit(v, (old_size + delta) as u64);
        },
        &json,
    );
    out.extend_from_slice(&bytes[old_end..]);
    out.extend_from_slice(extra);
    std::fs::write(path, out).unwrap();
}

/// The header of version-4 store `bytes` with its sections' chunk tables
/// written out in the JSON (`chunks`: absolute `offset`, `length`, `crc32`,
/// `vertices`), as versions 2 and 3 kept them, and no chunk index; every
/// offset as in `bytes` (the caller shifts them).
fn header_with_json_chunks(bytes: &[u8]) -> serde_json::Value {
    let mut v = header_json(bytes);
    let index = &bytes[json_end(bytes)..header_len(bytes)];
    let header = read_header_of(bytes);
    v.as_object_mut().unwrap().remove("chunk_index").unwrap();
    for (s, known) in v["sections"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .zip(&header.sections)
    {
        let first = s["chunk_first"].as_u64().unwrap() as usize;
        let count = s["chunk_count"].as_u64().unwrap() as usize;
        let mut at = s["offset"].as_u64().unwrap();
        let chunks: Vec<serde_json::Value> = (first..first + count)
            .zip(&known.chunks)
            .map(|(e, c)| {
                let length = u32::from_le_bytes(index[8 * e..8 * e + 4].try_into().unwrap());
                let crc = u32::from_le_bytes(index[8 * e + 4..8 * e + 8].try_into().unwrap());
                let out = serde_json::json!({
                    "offset": at, "length": length, "crc32": crc, "vertices": c.vertices
                });
                at += length as u64;
                out
            })
            .collect();
        let o = s.as_object_mut().unwrap();
        o.remove("chunk_first");
        o.remove("chunk_count");
        o.insert("chunks".into(), chunks.into());
    }
    v
}

/// The header of store `bytes`, read by tetralod from a copy on disk.
fn read_header_of(bytes: &[u8]) -> tetralod::store::StoreHeader {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("copy.tlod");
    std::fs::write(&path, bytes).unwrap();
    StoreReader::open(&path).unwrap().header().clone()
}

/// A genuine version-3 store holding what current store `v4` (version 4 or
/// later: the chunk index) holds: the
/// chunk tables in the JSON, no chunk index, version 3 in the prefix and
/// the header.
fn v3_of_current(v4: &[u8]) -> Vec<u8> {
    let old_start = header_len(v4);
    let mut json = header_with_json_chunks(v4);
    json["version"] = 3.into();
    let mut prefix = v4[..8].to_vec();
    prefix.extend_from_slice(&3u32.to_le_bytes());
    let payload = &v4[old_start..];
    let (mut out, _) = header_bytes(
        &prefix,
        0,
        old_start,
        |v, delta| {
            shift_sections(v, delta);
            v["file_size"] = (v4.len() as i64 + delta).into();
        },
        &json,
    );
    out.extend_from_slice(payload);
    out
}

/// CRC-32 (IEEE), bitwise: the tests do not depend on the engine's crc crate.
fn crc32fast_hash(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

// ---------------------------------------------------------------------------
// Layout

fn check_layout(lattice: &Lattice) {
    let [px, py, pz] = lattice.padded;
    let mut seen = vec![false; lattice.padded_len()];
    let mut verts = Vec::new();
    for level in 0..=lattice.finest_level() {
        let grid = LevelGrid::new(lattice, level);
        let chunks = level_chunks(lattice, level);
        assert_eq!(chunks.len(), grid.chunk_count());
        // Bricks in Morton order.
        for w in chunks.windows(2) {
            assert!(morton_key(w[0].brick) < morton_key(w[1].brick));
        }
        let mut total = 0;
        for (ci, chunk) in chunks.iter().enumerate() {
            assert_eq!(chunk.level, level);
            chunk_vertices(lattice, chunk, &mut verts);
            assert_eq!(verts.len(), chunk.vertex_count);
            assert!(chunk.vertex_count > 0, "empty chunk {ci} of level {level}");
            total += verts.len();
            for (i, &p) in verts.iter().enumerate() {
                assert!((p[0] as usize) < px && (p[1] as usize) < py && (p[2] as usize) < pz);
                assert_eq!(lattice.level_of(p), level, "{p:?} listed in level {level}");
                let idx = lattice.index(p);
                assert!(!seen[idx], "{p:?} listed twice");
                seen[idx] = true;
                let loc = locate_vertex(lattice, p);
                assert_eq!((loc.level, loc.chunk, loc.index), (level, ci, i), "{p:?}");
                assert_eq!(chunk_of_vertex(lattice, p), (level, ci));
                // Nearby: inside the brick's box of cells (upper boundary
                // points on the brick's far face).
                for a in 0..3 {
                    let k = p[a] / grid.stride;
                    let lo = chunk.brick[a] * grid.brick_cells;
                    assert!(
                        k >= lo && k <= lo + grid.brick_cells,
                        "{p:?} outside its brick"
                    );
                }
            }
        }
        assert_eq!(total, lattice.vertex_count(level), "level {level}");
    }
    assert!(seen.iter().all(|&s| s), "some padded vertex is in no chunk");
}

#[test]
fn layout_lists_every_padded_vertex_exactly_once_in_its_level() {
    let cases: &[([usize; 3], u32)] = &[
        ([17, 9, 13], 3),
        ([37, 5, 20], 2),
        ([2, 2, 2], 1),
        ([9, 9, 9], 3),
        ([97, 35, 50], 1),
        ([65, 40, 70], 3),
        ([33, 3, 17], 5),
        ([5, 70, 3], 2),
    ];
    for &(dims, k) in cases {
        let lattice = Lattice::new(dims, k).unwrap();
        check_layout(&lattice);
    }
    assert_eq!(Lattice::new([17, 9, 13], 3).unwrap().padded, [17, 9, 17]);
}

#[test]
fn layout_chunks_are_large_enough_where_the_level_allows() {
    let lattice = Lattice::new([97, 97, 97], 1).unwrap();
    for level in 0..=lattice.finest_level() {
        let chunks = level_chunks(&lattice, level);
        let max = chunks.iter().map(|c| c.vertex_count).max().unwrap();
        assert!((4096..=32768).contains(&max), "level {level}: {max}");
    }
}

// ---------------------------------------------------------------------------
// Round trips

#[test]
fn round_trip_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[([usize; 3], Option<u32>)] = &[
        ([17, 9, 13], Some(3)),
        ([37, 5, 20], Some(2)),
        ([2, 2, 2], Some(1)),
        ([33, 17, 9], None),
        ([40, 41, 42], Some(4)),
        ([70, 20, 35], Some(1)),
    ];
    for &(dims, k) in cases {
        let enc = encoded(dims, k);
        let path = store_in(dir.path(), &enc);
        let back = read_store(&path).unwrap();
        assert_eq!(back.lattice, enc.lattice);
        assert_eq!(
            bits(&back.coefficients),
            bits(&enc.coefficients),
            "{dims:?}"
        );
        assert_eq!(back.spacing, enc.spacing);
        assert_eq!(back.origin, enc.origin);
        assert_eq!(back.sample_type, enc.sample_type);
        assert_eq!(back.value_range, enc.value_range);
    }
}

/// Every entry's decoded error and range, as bits.
fn meta_bits(m: &DiamondMeta) -> Vec<[u32; 3]> {
    (0..m.len())
        .map(|i| {
            let (lo, hi) = m.range(i);
            [m.error(i), lo, hi].map(f32::to_bits)
        })
        .collect()
}

#[test]
fn diamond_metadata_round_trip_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[([usize; 3], Option<u32>)] = &[
        ([17, 9, 13], Some(3)),
        ([2, 2, 2], Some(1)),
        ([33, 17, 9], None),
        ([40, 41, 42], Some(4)),
    ];
    for &(dims, k) in cases {
        let enc = encoded(dims, k);
        let meta = DiamondMeta::compute(&enc);
        let path = dir.path().join("m.tlod");
        tetralod::store::write_store(&path, &enc, &meta).unwrap();
        let (back, back_meta) = read_store_with_meta(&path).unwrap();
        assert_eq!(bits(&back.coefficients), bits(&enc.coefficients));
        assert_eq!(back_meta.code_bytes(), meta.code_bytes(), "{dims:?}");
        assert_eq!(meta_bits(&back_meta), meta_bits(&meta), "{dims:?}");
        assert_eq!(back_meta.quantization(), meta.quantization(), "{dims:?}");
        let q = read_header(&path).unwrap().diamond_quantization;
        assert_eq!(
            [q.range_base, q.range_step, q.error_min].map(f64::to_bits),
            [
                meta.quantization().range_base,
                meta.quantization().range_step,
                meta.quantization().error_min
            ]
            .map(f64::to_bits),
            "the header's grids are exact"
        );
        assert_eq!(back_meta, meta);
        // The sphere radii are recomputed alike.
        for o in 0..enc.lattice.octaves {
            for c in 1..=3 {
                assert_eq!(back_meta.radius_of(o, c), meta.radius_of(o, c));
            }
        }
        // read_store gives the same coefficients.
        assert_eq!(
            bits(&read_store(&path).unwrap().coefficients),
            bits(&enc.coefficients)
        );
    }
}

#[test]
fn diamond_metadata_chunks_can_be_read_on_demand() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([70, 20, 35], Some(1));
    let meta = DiamondMeta::compute(&enc);
    let path = store_in(dir.path(), &enc);
    let reader = StoreReader::open(&path).unwrap();
    let lattice = enc.lattice;
    let mut verts = Vec::new();
    for level in 1..=lattice.finest_level() {
        for (ci, chunk) in level_chunks(&lattice, level).iter().enumerate() {
            let values = reader.read_meta_chunk(level, ci).unwrap();
            chunk_vertices(&lattice, chunk, &mut verts);
            assert_eq!(values.len(), verts.len());
            for (v, p) in values.iter().zip(&verts) {
                let i = lattice.index(*p);
                assert_eq!(*v, meta.codes(i));
            }
        }
    }
    assert_refused(
        reader.read_meta_chunk(0, 0),
        &path,
        &["level 0", "no diamond"],
    );
    assert!(reader
        .read_meta_chunk(lattice.finest_level() + 1, 0)
        .is_err());
    assert!(reader.read_meta_chunk(1, 1 << 20).is_err());
}

#[test]
fn header_fields_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([37, 5, 20], Some(2));
    let path = dir.path().join("h.tlod");
    let summary = write_raw_store(&path, &enc).unwrap();
    let h = read_header(&path).unwrap();
    let l = enc.lattice;
    assert_eq!(h.version, tetralod::store::FORMAT_VERSION);
    assert_eq!(h.transform, tetralod::wavelet::transform::Transform::F32);
    assert_eq!(h.dims, l.dims);
    assert_eq!(h.padded, l.padded);
    assert_eq!(h.octaves, l.octaves);
    assert_eq!(h.lattice(), l);
    assert_eq!(h.spacing, enc.spacing);
    assert_eq!(h.origin, enc.origin);
    assert_eq!(h.sample_type, SampleType::U16);
    assert_eq!(h.value_range, enc.value_range);
    assert_eq!(h.coefficient_encoding, "f32le");
    assert_eq!(
        h.diamond_quantization,
        DiamondMeta::compute(&enc).quantization()
    );
    let want: Vec<usize> = (0..=l.finest_level())
        .map(|lv| l.vertex_count(lv))
        .collect();
    assert_eq!(h.level_vertices(), want);
    assert_eq!(
        h.level_bytes(),
        want.iter().map(|&n| 4 * n as u64).collect::<Vec<_>>()
    );
    assert_eq!(summary.level_bytes, h.level_bytes());
    // 5 bytes of quantized diamond metadata per vertex of every level but 0.
    let meta_want: Vec<u64> = want
        .iter()
        .enumerate()
        .map(|(lv, &n)| if lv == 0 { 0 } else { 5 * n as u64 })
        .collect();
    assert_eq!(h.level_meta_bytes(), meta_want);
    assert_eq!(summary.level_meta_bytes, meta_want);
    assert!(h.meta_section(0).is_none());
    let size = std::fs::metadata(&path).unwrap().len();
    assert_eq!(h.file_size, size);
    assert_eq!(summary.bytes, size);
    assert_eq!(summary.header_bytes, h.header_bytes);
    assert_eq!(h.header_bytes % 8, 0, "payload starts aligned");
    assert_eq!(
        size,
        h.header_bytes + 4 * l.padded_len() as u64 + 5 * (l.padded_len() - want[0]) as u64
    );

    // Non-finite header values are written as such, and refused when read:
    // no encoded volume has them.
    let mut odd = enc.clone();
    odd.value_range = (f32::NEG_INFINITY, f32::NAN);
    odd.sample_type = SampleType::F32;
    write_store(&path, &odd).unwrap();
    let json = header_json(&std::fs::read(&path).unwrap());
    assert_eq!(json["value_range"], serde_json::json!(["-inf", "nan"]));
    assert_refused(read_header(&path), &path, &["value range -inf … NaN"]);
}

#[test]
fn levels_are_stored_coarsest_first_and_contiguous() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([40, 41, 42], Some(4));
    let path = raw_store_in(dir.path(), &enc);
    let h = read_header(&path).unwrap();
    // coarsest 0, details 1, diamonds 1, details 2, diamonds 2, …
    let order: Vec<(String, Option<u32>)> = h
        .sections
        .iter()
        .map(|s| (s.kind.clone(), s.level))
        .collect();
    let mut want = vec![("coarsest".to_string(), Some(0))];
    for level in 1..=h.finest_level() {
        want.push(("details".to_string(), Some(level)));
        want.push(("diamonds".to_string(), Some(level)));
    }
    assert_eq!(order, want);
    let mut at = h.header_bytes;
    for level in 0..=h.finest_level() {
        let chunks = level_chunks(&enc.lattice, level);
        let s = h.level_section(level);
        assert_eq!(s.kind, if level == 0 { "coarsest" } else { "details" });
        assert_eq!(s.level, Some(level));
        assert_eq!(s.encoding, "f32le");
        assert!(!s.optional);
        assert_eq!(s.offset, at, "level {level} follows the previous one");
        at += s.length;
        assert_eq!(s.chunks.len(), chunks.len());
        let Some(m) = h.meta_section(level) else {
            assert_eq!(level, 0);
            continue;
        };
        assert_eq!(m.kind, "diamonds");
        assert_eq!(m.level, Some(level));
        assert_eq!(m.encoding, "q5");
        assert!(!m.optional, "the metadata is required");
        assert_eq!(m.offset, at, "level {level}'s metadata follows its details");
        at += m.length;
        // Same chunking as the details, 5 bytes per vertex.
        assert_eq!(m.chunks.len(), chunks.len());
        for ((mc, dc), info) in m.chunks.iter().zip(&s.chunks).zip(&chunks) {
            assert_eq!(mc.vertices, info.vertex_count);
            assert_eq!(dc.vertices, info.vertex_count);
            assert_eq!(4 * mc.length, 5 * dc.length);
        }
    }
    assert_eq!(at, h.file_size);
}

#[test]
fn chunks_can_be_read_on_demand() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([70, 20, 35], Some(1));
    let path = store_in(dir.path(), &enc);
    let reader = StoreReader::open(&path).unwrap();
    let lattice = enc.lattice;
    let mut verts = Vec::new();
    for level in 0..=lattice.finest_level() {
        for (ci, chunk) in level_chunks(&lattice, level).iter().enumerate() {
            let values = reader.read_chunk(level, ci).unwrap();
            chunk_vertices(&lattice, chunk, &mut verts);
            assert_eq!(values.len(), verts.len());
            for (v, p) in values.iter().zip(&verts) {
                assert_eq!(v.to_bits(), enc.coefficients[lattice.index(*p)].to_bits());
            }
        }
    }
    assert!(reader.read_chunk(lattice.finest_level() + 1, 0).is_err());
    assert!(reader.read_chunk(0, 1 << 20).is_err());
}

// ---------------------------------------------------------------------------
// Progressive prefix

#[test]
fn prefix_reconstructs_like_the_full_store() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([17, 9, 13], Some(3));
    let path = store_in(dir.path(), &enc);
    let full = read_store(&path).unwrap();
    let lattice = enc.lattice;
    for max_level in 0..=lattice.finest_level() {
        let prefix = read_prefix(&path, max_level).unwrap();
        for z in 0..lattice.padded[2] as u32 {
            for y in 0..lattice.padded[1] as u32 {
                for x in 0..lattice.padded[0] as u32 {
                    let i = lattice.index([x, y, z]);
                    let want = if lattice.level_of([x, y, z]) <= max_level {
                        full.coefficients[i].to_bits()
                    } else {
                        0
                    };
                    assert_eq!(prefix.coefficients[i].to_bits(), want);
                }
            }
        }
        assert_eq!(
            bits(&prefix.reconstruct(max_level).data),
            bits(&full.reconstruct(max_level).data),
            "level {max_level}"
        );
    }
    // Beyond the finest level: everything.
    let all = read_prefix(&path, 99).unwrap();
    assert_eq!(bits(&all.coefficients), bits(&full.coefficients));
}

#[test]
fn prefix_reads_a_store_cut_after_its_levels() {
    let dir = tempfile::tempdir().unwrap();
    let enc = encoded([40, 41, 42], Some(4));
    let path = store_in(dir.path(), &enc);
    let full = read_store(&path).unwrap();
    let h = read_header(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let level = 5;
    let m = h.meta_section(level).unwrap();
    let cut = dir.path().join("cut.tlod");
    std::fs::write(&cut, &bytes[..(m.offset + m.length) as usize]).unwrap();
    let prefix = read_prefix(&cut, level).unwrap();
    assert_eq!(
        bits(&prefix.reconstruct(level).data),
        bits(&full.reconstruct(level).data)
    );
    assert_refused(
        read_prefix(&cut, level + 1),
        &cut,
        &["truncated", "level 6 chunk 0"],
    );
    assert_refused(read_store(&cut), &cut, &["truncated"]);
    assert_refused(read_store_with_meta(&cut), &cut, &["truncated"]);
    assert_refused(read_header(&cut), &cut, &["truncated"]);

    // The prefix with metadata: levels ≤ 5 as computed, finer ones no
    // diamonds (never split).
    let meta = DiamondMeta::compute(&enc);
    let (pe, pm) = StoreReader::open(&cut)
        .unwrap()
        .read_levels_with_meta(level)
        .unwrap();
    assert_eq!(bits(&pe.coefficients), bits(&prefix.coefficients));
    let l = enc.lattice;
    for z in 0..l.padded[2] as u32 {
        for y in 0..l.padded[1] as u32 {
            for x in 0..l.padded[0] as u32 {
                let i = l.index([x, y, z]);
                let got = pm.code_bytes()[i];
                let want = if l.level_of([x, y, z]) <= level {
                    meta.code_bytes()[i]
                } else {
                    NO_DIAMOND
                };
                assert_eq!(got, want, "{:?}", [x, y, z]);
                if want == NO_DIAMOND {
                    assert!(!pm.range_holds(i, 0.0) && pm.error(i) == 0.0);
                }
            }
        }
    }

    // Cut between a level's details and its metadata: that level is not
    // there yet.
    let s = h.level_section(level);
    std::fs::write(&cut, &bytes[..(s.offset + s.length) as usize]).unwrap();
    read_prefix(&cut, level - 1).unwrap();
    assert_refused(
        read_prefix(&cut, level),
        &cut,
        &["truncated", "diamond metadata of level 5 chunk 0"],
    );
}

#[test]
fn a_store_gives_back_its_integer_input_exactly() {
    // 16-bit samples that the f32 transform returns off the integers (by f32
    // rounding at K = 5): the input volume rounds them back.
    let dims = [33usize, 33, 33];
    let data: Vec<f32> = (0..33 * 33 * 33)
        .map(|i: i32| (-1000 + (i * 7919) % 3001 - (i % 13) * 97) as f32)
        .collect();
    let v = Volume::new(dims, SampleType::I16, data.clone()).unwrap();
    let e = EncodedVolume::encode(&v, Some(5)).unwrap();
    let raw = e.reconstruct(e.lattice.finest_level());
    assert!(
        raw.data.iter().any(|x| x.fract() != 0.0),
        "the case needs f32 rounding"
    );
    let back = e.input_volume();
    assert_eq!(back.data, data);
    assert_eq!(back.sample_type, SampleType::I16);
}
