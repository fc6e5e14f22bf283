//! Zarr v2 and v3 arrays and OME-NGFF images, read whole and slice by
//! slice; every fixture is written here (metadata and chunk files, the
//! chunks compressed with flate2 or zstd) and checked voxel by voxel
//! against the samples it came from.

use super::*;
use serde_json::{json, Value};
use std::io::Write;
use tetralod::input::{open_volume_with, ArraySelection};
use tetralod::store::streaming::{FileSlices, SliceSource};
use tetralod::store::StoreOptions;

/// How an array is written.
#[derive(Clone)]
struct Spec {
    v3: bool,
    ty: SampleType,
    big: bool,
    /// "zlib", "gzip", "zstd" or none.
    compressor: Option<&'static str>,
    separator: char,
    /// v3: the `v2` chunk key encoding instead of `default`.
    v2_keys: bool,
    /// The stored axis order (F order in v2, a transpose in v3).
    order: Option<Vec<usize>>,
    /// The fill value as JSON.
    fill: Value,
    /// Chunks (by grid index) not written.
    skip: Vec<Vec<usize>>,
    dimension_names: Option<Vec<&'static str>>,
    /// A data type the volume holds as float32 (`uint32`, `int32`,
    /// `float64`); `ty` is then F32.
    wide: Option<&'static str>,
    /// v3: the chunks of `chunks` are shards of inner chunks.
    shard: Option<ShardSpec>,
}

/// How a sharded array's shards are written.
#[derive(Clone)]
struct ShardSpec {
    inner: Vec<usize>,
    index_at_end: bool,
    crc: bool,
    /// Inner chunks (by global grid index) not written.
    skip: Vec<Vec<usize>>,
}

impl Spec {
    fn new(v3: bool, ty: SampleType) -> Spec {
        Spec {
            v3,
            ty,
            big: false,
            compressor: None,
            separator: if v3 { '/' } else { '.' },
            v2_keys: false,
            order: None,
            fill: json!(0),
            skip: Vec::new(),
            dimension_names: None,
            wide: None,
            shard: None,
        }
    }
}

fn v2_dtype(spec: &Spec) -> String {
    let (ty, big) = (spec.ty, spec.big);
    let e = if ty == SampleType::U8 {
        '|'
    } else if big {
        '>'
    } else {
        '<'
    };
    let t = match (spec.wide, ty) {
        (Some("uint32"), _) => "u4",
        (Some("int32"), _) => "i4",
        (Some("float64"), _) => "f8",
        (_, SampleType::U8) => "u1",
        (_, SampleType::U16) => "u2",
        (_, SampleType::I16) => "i2",
        (_, SampleType::F32) => "f4",
    };
    format!("{e}{t}")
}

fn v3_type(spec: &Spec) -> &'static str {
    if let Some(wide) = spec.wide {
        return wide;
    }
    match spec.ty {
        SampleType::U8 => "uint8",
        SampleType::U16 => "uint16",
        SampleType::I16 => "int16",
        SampleType::F32 => "float32",
    }
}

fn compress(kind: Option<&str>, bytes: &[u8]) -> Vec<u8> {
    use flate2::write::{GzEncoder, ZlibEncoder};
    match kind {
        None => bytes.to_vec(),
        Some("zlib") => {
            let mut e = ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
            e.write_all(bytes).unwrap();
            e.finish().unwrap()
        }
        Some("gzip") => {
            let mut e = GzEncoder::new(Vec::new(), flate2::Compression::fast());
            e.write_all(bytes).unwrap();
            e.finish().unwrap()
        }
        Some("zstd") => zstd::bulk::compress(bytes, 3).unwrap(),
        Some(other) => panic!("{other}"),
    }
}

fn write_json(path: &Path, v: &Value) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, serde_json::to_vec_pretty(v).unwrap()).unwrap();
}

/// C strides of `shape`.
fn strides(shape: &[usize]) -> Vec<usize> {
    let mut s = vec![1; shape.len()];
    for a in (0..shape.len() - 1).rev() {
        s[a] = s[a + 1] * shape[a + 1];
    }
    s
}

/// Every index of `shape`, in C order.
fn indices(shape: &[usize]) -> Vec<Vec<usize>> {
    let mut out = vec![vec![]];
    for &n in shape {
        out = out
            .into_iter()
            .flat_map(|i: Vec<usize>| {
                (0..n).map(move |k| {
                    let mut j = i.clone();
                    j.push(k);
                    j
                })
            })
            .collect();
    }
    out
}

/// The name of the chunk file at grid index `key`.
fn chunk_name(spec: &Spec, key: &[usize]) -> String {
    let parts: Vec<String> = key.iter().map(|k| k.to_string()).collect();
    let sep = spec.separator.to_string();
    if spec.v3 && !spec.v2_keys {
        format!("c{sep}{}", parts.join(&sep))
    } else {
        parts.join(&sep)
    }
}

/// The samples `vals` as the stored bytes of `spec`'s data type.
fn encode_stored(spec: &Spec, vals: &[f64]) -> Vec<u8> {
    let Some(wide) = spec.wide else {
        let vals: Vec<f32> = vals.iter().map(|&v| v as f32).collect();
        return encode(spec.ty, spec.big, &vals);
    };
    let mut out = Vec::new();
    for &v in vals {
        let mut b = match wide {
            "uint32" => (v as u32).to_le_bytes().to_vec(),
            "int32" => (v as i32).to_le_bytes().to_vec(),
            "float64" => v.to_le_bytes().to_vec(),
            other => panic!("{other}"),
        };
        if spec.big {
            b.reverse();
        }
        out.extend(b);
    }
    out
}

/// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78), bit by bit.
fn crc32c(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0x82F6_3B78
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Writes the array `data` (C order over `shape`) as the Zarr array `dir`
/// with chunks of `chunks`; returns the samples a reader must see (the
/// fill value where a chunk is skipped).
fn write_array(
    dir: &Path,
    shape: &[usize],
    chunks: &[usize],
    data: &[f32],
    spec: &Spec,
) -> Vec<f32> {
    let wide: Vec<f64> = data.iter().map(|&v| v as f64).collect();
    write_array_f64(dir, shape, chunks, &wide, spec)
        .into_iter()
        .map(|v| v as f32)
        .collect()
}

/// [`write_array`] of f64 samples, for the data types wider than float32;
/// returns the samples as stored (before any conversion to float32).
fn write_array_f64(
    dir: &Path,
    shape: &[usize],
    chunks: &[usize],
    data: &[f64],
    spec: &Spec,
) -> Vec<f64> {
    std::fs::create_dir_all(dir).unwrap();
    let n = shape.len();
    let compressor = spec.compressor;
    if spec.v3 {
        let mut codecs = Vec::new();
        if let Some(order) = &spec.order {
            codecs.push(json!({"name": "transpose", "configuration": {"order": order}}));
        }
        codecs.push(json!({"name": "bytes", "configuration": {
            "endian": if spec.big { "big" } else { "little" }}}));
        if let Some(c) = compressor {
            codecs.push(json!({"name": c, "configuration": {"level": 1}}));
        }
        if let Some(s) = &spec.shard {
            let mut index = vec![json!({"name": "bytes", "configuration": {"endian": "little"}})];
            if s.crc {
                index.push(json!({"name": "crc32c"}));
            }
            codecs = vec![json!({"name": "sharding_indexed", "configuration": {
                "chunk_shape": s.inner,
                "codecs": codecs,
                "index_codecs": index,
                "index_location": if s.index_at_end { "end" } else { "start" },
            }})];
        }
        let key = if spec.v2_keys { "v2" } else { "default" };
        let mut meta = json!({
            "zarr_format": 3,
            "node_type": "array",
            "shape": shape,
            "data_type": v3_type(spec),
            "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": chunks}},
            "chunk_key_encoding": {"name": key,
                "configuration": {"separator": spec.separator.to_string()}},
            "fill_value": spec.fill,
            "codecs": codecs,
            "attributes": {},
        });
        if let Some(names) = &spec.dimension_names {
            meta["dimension_names"] = json!(names);
        }
        write_json(&dir.join("zarr.json"), &meta);
    } else {
        let order = match &spec.order {
            None => "C",
            Some(o) => {
                assert_eq!(*o, (0..n).rev().collect::<Vec<_>>(), "v2 has C or F only");
                "F"
            }
        };
        let compressor = compressor.map(|id| json!({"id": id, "level": 1}));
        write_json(
            &dir.join(".zarray"),
            &json!({
                "zarr_format": 2,
                "shape": shape,
                "chunks": chunks,
                "dtype": v2_dtype(spec),
                "compressor": compressor,
                "fill_value": spec.fill,
                "order": order,
                "filters": null,
                "dimension_separator": spec.separator.to_string(),
            }),
        );
    }
    // The grid of chunks as stored: inner chunks of a sharded array.
    let cells: Vec<usize> = spec
        .shard
        .as_ref()
        .map_or(chunks.to_vec(), |s| s.inner.clone());
    let skipped = |key: &Vec<usize>| match &spec.shard {
        None => spec.skip.contains(key),
        Some(s) => s.skip.contains(key),
    };
    let grid: Vec<usize> = shape
        .iter()
        .zip(&cells)
        .map(|(s, c)| s.div_ceil(*c))
        .collect();
    let stride = strides(shape);
    let mut seen = data.to_vec();
    // A number, or the hex bits of a float64 or float32 (v3).
    let fill = match spec.fill.as_str() {
        Some(h) if h.len() == 18 => f64::from_bits(u64::from_str_radix(&h[2..], 16).unwrap()),
        Some(h) if h.len() == 10 => {
            f32::from_bits(u32::from_str_radix(&h[2..], 16).unwrap()) as f64
        }
        _ => spec.fill.as_f64().unwrap_or(0.0),
    };
    let order: Vec<usize> = spec.order.clone().unwrap_or((0..n).collect());
    let stored: Vec<usize> = order.iter().map(|&a| cells[a]).collect();
    // The stored bytes of each chunk written, by grid index.
    let mut written = std::collections::HashMap::new();
    for key in indices(&grid) {
        let at = |local: &[usize]| -> Option<usize> {
            let mut i = 0;
            for a in 0..n {
                let g = key[a] * cells[a] + local[a];
                if g >= shape[a] {
                    return None;
                }
                i += g * stride[a];
            }
            Some(i)
        };
        if skipped(&key) {
            for local in indices(&cells) {
                if let Some(i) = at(&local) {
                    seen[i] = fill;
                }
            }
            continue;
        }
        // Samples past the array's edge: a value that must never be seen.
        let edge = match spec.ty {
            SampleType::I16 => -1234.0,
            _ => 77.0,
        };
        let mut samples = Vec::new();
        for j in indices(&stored) {
            let mut local = vec![0; n];
            for k in 0..n {
                local[order[k]] = j[k];
            }
            samples.push(at(&local).map_or(edge, |i| data[i]));
        }
        written.insert(key, compress(compressor, &encode_stored(spec, &samples)));
    }
    match &spec.shard {
        None => {
            for (key, bytes) in written {
                let file = dir.join(chunk_name(spec, &key));
                std::fs::create_dir_all(file.parent().unwrap()).unwrap();
                std::fs::write(file, bytes).unwrap();
            }
        }
        Some(s) => {
            let per: Vec<usize> = chunks.iter().zip(&s.inner).map(|(c, i)| c / i).collect();
            let shards: Vec<usize> = shape
                .iter()
                .zip(chunks)
                .map(|(s, c)| s.div_ceil(*c))
                .collect();
            let index_len = indices(&per).len() * 16 + if s.crc { 4 } else { 0 };
            for shard in indices(&shards) {
                let mut body = Vec::new();
                let mut index = Vec::new();
                let start = if s.index_at_end { 0 } else { index_len };
                for local in indices(&per) {
                    let key: Vec<usize> = (0..n).map(|a| shard[a] * per[a] + local[a]).collect();
                    match written.get(&key) {
                        Some(bytes) => {
                            index.extend(((start + body.len()) as u64).to_le_bytes());
                            index.extend((bytes.len() as u64).to_le_bytes());
                            body.extend_from_slice(bytes);
                        }
                        None => index.extend([0xFF; 16]),
                    }
                }
                if s.crc {
                    let crc = crc32c(&index);
                    index.extend(crc.to_le_bytes());
                }
                let file_bytes = if s.index_at_end {
                    [body, index].concat()
                } else {
                    [index, body].concat()
                };
                let file = dir.join(chunk_name(spec, &shard));
                std::fs::create_dir_all(file.parent().unwrap()).unwrap();
                std::fs::write(file, file_bytes).unwrap();
            }
        }
    }
    seen
}

/// Reads `p` whole and slice by slice (in slabs of one slice, so that every
/// chunk is decoded for each of its slices) with `selection`: both must
/// agree. Returns the whole reader's result.
fn open_zarr(p: &Path, selection: &ArraySelection) -> tetralod::Result<Volume> {
    super::open_both_ways(p, selection, 1, true)
}

fn open_default(p: &Path) -> tetralod::Result<Volume> {
    let v = open_zarr(p, &ArraySelection::default());
    // open_volume reads the same.
    if let Ok(v) = &v {
        assert!(open_volume(p, None).unwrap().data == v.data);
    }
    v
}

/// The x-fastest volume of a C-order [z, y, x] array is the array itself.
fn check(v: &Volume, ty: SampleType, dims: [usize; 3], data: &[f32]) {
    assert_eq!(v.dims, dims);
    assert_eq!(v.sample_type, ty);
    assert!(v.data == data, "the samples differ");
}

const TYPES: [SampleType; 4] = [
    SampleType::U8,
    SampleType::U16,
    SampleType::I16,
    SampleType::F32,
];

#[test]
fn v2_arrays_of_every_type_byte_order_compressor_and_separator() {
    let dir = tempfile::tempdir().unwrap();
    // Edge chunks on every axis.
    let shape = [5, 7, 9];
    let chunks = [2, 3, 4];
    for ty in TYPES {
        let data = values(ty, 5 * 7 * 9);
        for big in [false, true] {
            for (i, compressor) in [None, Some("zlib"), Some("gzip"), Some("zstd")]
                .into_iter()
                .enumerate()
            {
                let spec = Spec {
                    big,
                    compressor,
                    separator: if i % 2 == 0 { '.' } else { '/' },
                    ..Spec::new(false, ty)
                };
                let p = dir.path().join(format!("{}-{big}-{i}.zarr", ty.name()));
                let seen = write_array(&p, &shape, &chunks, &data, &spec);
                assert!(seen == data);
                let v = open_default(&p).unwrap();
                check(&v, ty, [9, 7, 5], &data);
                assert_eq!((v.spacing, v.origin), ([1.0; 3], [0.0; 3]));
            }
        }
    }
}

#[test]
fn v3_arrays_of_every_type_byte_order_codec_and_key_encoding() {
    let dir = tempfile::tempdir().unwrap();
    let shape = [6, 5, 11];
    let chunks = [4, 2, 3];
    for ty in TYPES {
        let data = values(ty, 6 * 5 * 11);
        for big in [false, true] {
            for (i, (compressor, separator, v2_keys)) in [
                (None, '/', false),
                (Some("gzip"), '.', false),
                (Some("zstd"), '.', true),
                (Some("zstd"), '/', true),
            ]
            .into_iter()
            .enumerate()
            {
                let spec = Spec {
                    big,
                    compressor,
                    separator,
                    v2_keys,
                    ..Spec::new(true, ty)
                };
                // Not named .zarr: a folder of zarr.json is Zarr, not TIFF.
                let p = dir.path().join(format!("{}-{big}-{i}", ty.name()));
                write_array(&p, &shape, &chunks, &data, &spec);
                check(&open_default(&p).unwrap(), ty, [11, 5, 6], &data);
            }
        }
    }
    // A folder of Zarr metadata is Zarr whatever its name, a .zarr name
    // whatever the case (even before it exists); other folders are TIFF.
    use tetralod::input::Format;
    assert_eq!(
        Format::from_path(&dir.path().join("u8-false-0")),
        Some(Format::Zarr)
    );
    assert_eq!(
        Format::from_path(Path::new("no/such/IMAGE.OME.ZARR")),
        Some(Format::Zarr)
    );
    assert_eq!(Format::from_path(dir.path()), Some(Format::Tiff));
    // The chunk names really were those: c/0/0/0, c.0.0.0, 0.0.0, 0/0/0.
    let names = ["c/1/2/3", "c.1.2.3", "1.2.3", "1/2/3"];
    for (i, name) in names.iter().enumerate() {
        assert!(dir.path().join(format!("u8-false-{i}/{name}")).is_file());
    }
}

#[test]
fn fortran_order_and_transposed_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let shape = [4, 6, 5];
    let chunks = [3, 4, 2];
    let data = values(SampleType::U16, 120);
    let f = Spec {
        order: Some(vec![2, 1, 0]),
        compressor: Some("zlib"),
        big: true,
        ..Spec::new(false, SampleType::U16)
    };
    let p = dir.path().join("f.zarr");
    write_array(&p, &shape, &chunks, &data, &f);
    check(
        &open_default(&p).unwrap(),
        SampleType::U16,
        [5, 6, 4],
        &data,
    );
    let t = Spec {
        order: Some(vec![1, 2, 0]),
        compressor: Some("gzip"),
        ..Spec::new(true, SampleType::U16)
    };
    let p = dir.path().join("t.zarr");
    write_array(&p, &shape, &chunks, &data, &t);
    check(
        &open_default(&p).unwrap(),
        SampleType::U16,
        [5, 6, 4],
        &data,
    );
}

#[test]
fn chunks_not_stored_hold_the_fill_value() {
    let dir = tempfile::tempdir().unwrap();
    let shape = [5, 6, 7];
    let chunks = [2, 4, 3];
    let skip = vec![vec![0, 0, 0], vec![2, 1, 2], vec![1, 0, 1]];
    for (v3, fill, ty) in [
        (false, json!(7), SampleType::U8),
        (false, Value::Null, SampleType::I16),
        (true, json!(-3), SampleType::I16),
        (true, json!(2.5), SampleType::F32),
        (false, json!(1000), SampleType::U16),
    ] {
        let data = values(ty, 210);
        let spec = Spec {
            fill: fill.clone(),
            skip: skip.clone(),
            compressor: Some("zstd"),
            ..Spec::new(v3, ty)
        };
        let p = dir.path().join(format!("fill-{v3}-{}.zarr", ty.name()));
        let seen = write_array(&p, &shape, &chunks, &data, &spec);
        assert!(seen != data);
        let v = open_default(&p).unwrap();
        check(&v, ty, [7, 6, 5], &seen);
        assert_eq!(v.get(0, 0, 0), fill.as_f64().unwrap_or(0.0) as f32);
    }
    // A NaN fill is refused where a chunk is missing, naming the chunk.
    let data = values(SampleType::F32, 210);
    let spec = Spec {
        fill: json!("NaN"),
        skip: vec![vec![1, 1, 1]],
        ..Spec::new(true, SampleType::F32)
    };
    let p = dir.path().join("nan.zarr");
    write_array(&p, &shape, &chunks, &data, &spec);
    assert_format_error(
        open_zarr(&p, &ArraySelection::default()).unwrap_err(),
        "c/1/1/1",
        &["missing", "NaN", "non-finite"],
    );
    // … and read where every chunk is stored.
    let spec = Spec {
        skip: Vec::new(),
        ..spec
    };
    let p = dir.path().join("nan-full.zarr");
    write_array(&p, &shape, &chunks, &data, &spec);
    check(
        &open_default(&p).unwrap(),
        SampleType::F32,
        [7, 6, 5],
        &data,
    );
}

/// A multiscale of two datasets, `0` (the array `full`, scale `s0`,
/// translation `t0`) and `1` (half size), with a global scale `g`.
fn ngff(axes: Value, s0: &[f64], t0: &[f64], g: &[f64], version: &str) -> Value {
    let s1: Vec<f64> = s0.iter().map(|s| s * 2.0).collect();
    json!([{
        "version": version,
        "name": "image",
        "axes": axes,
        "datasets": [
            {"path": "0", "coordinateTransformations": [
                {"type": "scale", "scale": s0},
                {"type": "translation", "translation": t0}]},
            {"path": "1", "coordinateTransformations": [
                {"type": "scale", "scale": s1}]},
        ],
        "coordinateTransformations": [{"type": "scale", "scale": g}],
    }])
}

fn zyx_axes() -> Value {
    json!([
        {"name": "z", "type": "space", "unit": "micrometer"},
        {"name": "y", "type": "space", "unit": "micrometer"},
        {"name": "x", "type": "space", "unit": "micrometer"},
    ])
}

#[test]
fn ngff_0_4_multiscales_give_the_dataset_spacing_and_origin() {
    let dir = tempfile::tempdir().unwrap();
    let img = dir.path().join("img.zarr");
    write_json(&img.join(".zgroup"), &json!({"zarr_format": 2}));
    write_json(
        &img.join(".zattrs"),
        &json!({"multiscales": ngff(zyx_axes(), &[2.0, 0.5, 0.25], &[1.0, -2.0, 3.0],
                                    &[1.0, 1.0, 2.0], "0.4")}),
    );
    let full = values(SampleType::U16, 6 * 8 * 10);
    let half = values(SampleType::U16, 3 * 4 * 5);
    let spec = Spec {
        compressor: Some("zlib"),
        separator: '/',
        ..Spec::new(false, SampleType::U16)
    };
    write_array(&img.join("0"), &[6, 8, 10], &[4, 4, 4], &full, &spec);
    write_array(&img.join("1"), &[3, 4, 5], &[2, 2, 2], &half, &spec);
    // The first dataset: spacing x, y, z = global · dataset scale; origin
    // the translation scaled by the global scale.
    let v = open_default(&img).unwrap();
    check(&v, SampleType::U16, [10, 8, 6], &full);
    assert_eq!(v.spacing, [0.5, 0.5, 2.0]);
    assert_eq!(v.origin, [6.0, -2.0, 1.0]);
    // --dataset 1.
    let one = ArraySelection {
        dataset: Some("1".into()),
        ..ArraySelection::default()
    };
    let v = open_zarr(&img, &one).unwrap();
    check(&v, SampleType::U16, [5, 4, 3], &half);
    assert_eq!(v.spacing, [1.0, 1.0, 4.0]);
    assert_eq!(v.origin, [0.0; 3]);
    // The array named directly takes its spacing from the group around it.
    let v = open_default(&img.join("1")).unwrap();
    assert_eq!(v.spacing, [1.0, 1.0, 4.0]);
    // A dataset that is not there, or that escapes the group.
    for (name, needle) in [
        ("2", "no array or group \"2\""),
        ("../img.zarr", ".."),
        ("/0", "inside the group"),
    ] {
        let sel = ArraySelection {
            dataset: Some(name.into()),
            ..ArraySelection::default()
        };
        assert_format_error(open_zarr(&img, &sel).unwrap_err(), "img.zarr", &[needle]);
    }
    // A dataset inside an array.
    assert_format_error(
        open_zarr(&img.join("0"), &one).unwrap_err(),
        "img.zarr",
        &["is a Zarr array, not a group"],
    );
}

#[test]
fn ngff_0_5_channels_and_timepoints_of_a_5d_array() {
    let dir = tempfile::tempdir().unwrap();
    let img = dir.path().join("movie.ome.zarr");
    let axes = json!([
        {"name": "t", "type": "time", "unit": "second"},
        {"name": "c", "type": "channel"},
        {"name": "z", "type": "space", "unit": "micrometer"},
        {"name": "y", "type": "space", "unit": "micrometer"},
        {"name": "x", "type": "space", "unit": "micrometer"},
    ]);
    write_json(
        &img.join("zarr.json"),
        &json!({"zarr_format": 3, "node_type": "group", "attributes": {"ome": {
            "version": "0.5",
            "multiscales": ngff(axes, &[1.0, 1.0, 3.0, 0.5, 0.5], &[0.0, 0.0, 10.0, 20.0, 30.0],
                                &[0.5, 1.0, 1.0, 1.0, 1.0], "0.5"),
        }}}),
    );
    let shape = [3, 2, 5, 6, 7];
    let n: usize = shape.iter().product();
    let data = values(SampleType::I16, n);
    let spec = Spec {
        compressor: Some("zstd"),
        big: true,
        skip: vec![vec![1, 0, 1, 0, 0]],
        fill: json!(-5),
        ..Spec::new(true, SampleType::I16)
    };
    // A chunk holding two channels and two timepoints.
    let seen = write_array(&img.join("0"), &shape, &[2, 2, 2, 4, 3], &data, &spec);
    let slab = 5 * 6 * 7;
    for t in 0..3 {
        for c in 0..2 {
            let sel = ArraySelection {
                channel: Some(c),
                timepoint: Some(t),
                ..ArraySelection::default()
            };
            let v = open_zarr(&img, &sel).unwrap();
            let at = (t * 2 + c) * slab;
            check(&v, SampleType::I16, [7, 6, 5], &seen[at..at + slab]);
            assert_eq!(v.spacing, [0.5, 0.5, 3.0]);
            assert_eq!(v.origin, [30.0, 20.0, 10.0]);
        }
    }
    // A bioformats2raw layout around it: its image 0 by default.
    let b2r = dir.path().join("b2r.zarr");
    write_json(
        &b2r.join("zarr.json"),
        &json!({"zarr_format": 3, "node_type": "group",
                "attributes": {"ome": {"version": "0.5", "bioformats2raw.layout": 3}}}),
    );
    std::fs::rename(&img, b2r.join("0")).unwrap();
    let v = open_default(&b2r).unwrap();
    check(&v, SampleType::I16, [7, 6, 5], &seen[..slab]);
    assert_eq!(v.spacing, [0.5, 0.5, 3.0]);
    std::fs::rename(b2r.join("0"), &img).unwrap();
    // Channel 0, timepoint 0 by default.
    check(
        &open_default(&img).unwrap(),
        SampleType::I16,
        [7, 6, 5],
        &seen[..slab],
    );
    // Out of range.
    for (sel, needles) in [
        (
            ArraySelection {
                channel: Some(2),
                ..ArraySelection::default()
            },
            &["channel 2 is out of range", "2 channels", "\"c\""][..],
        ),
        (
            ArraySelection {
                timepoint: Some(9),
                ..ArraySelection::default()
            },
            &["timepoint 9 is out of range", "3 timepoints"][..],
        ),
    ] {
        assert_format_error(
            open_zarr(&img, &sel).unwrap_err(),
            "movie.ome.zarr",
            needles,
        );
    }
    // An array without a channel axis has channel 0 only.
    let plain = dir.path().join("plain.zarr");
    write_array(
        &plain,
        &[2, 3, 4],
        &[2, 3, 4],
        &values(SampleType::U8, 24),
        &Spec::new(true, SampleType::U8),
    );
    let sel = ArraySelection {
        channel: Some(1),
        ..ArraySelection::default()
    };
    assert_format_error(
        open_zarr(&plain, &sel).unwrap_err(),
        "plain.zarr",
        &["no channel axis"],
    );
    // A selection in another format is refused.
    let raw = write(dir.path(), "a.nrrd", b"NRRD0004\n");
    let e = open_volume_with(&raw, None, &sel).unwrap_err();
    assert!(e.to_string().contains("Zarr input only"), "{e}");
}

#[test]
fn axes_from_dimension_names_and_by_rank() {
    let dir = tempfile::tempdir().unwrap();
    // c, z, y, x by rank: channel 1 of a 4-D array.
    let data = values(SampleType::U8, 2 * 3 * 4 * 5);
    let p = dir.path().join("czyx.zarr");
    write_array(
        &p,
        &[2, 3, 4, 5],
        &[1, 2, 2, 2],
        &data,
        &Spec::new(false, SampleType::U8),
    );
    let sel = ArraySelection {
        channel: Some(1),
        ..ArraySelection::default()
    };
    check(
        &open_zarr(&p, &sel).unwrap(),
        SampleType::U8,
        [5, 4, 3],
        &data[60..],
    );
    // v3 dimension names: t first, then z y x.
    let spec = Spec {
        dimension_names: Some(vec!["t", "z", "y", "x"]),
        ..Spec::new(true, SampleType::U8)
    };
    let p = dir.path().join("tzyx.zarr");
    write_array(&p, &[2, 3, 4, 5], &[2, 3, 4, 5], &data, &spec);
    let sel = ArraySelection {
        timepoint: Some(1),
        ..ArraySelection::default()
    };
    check(
        &open_zarr(&p, &sel).unwrap(),
        SampleType::U8,
        [5, 4, 3],
        &data[60..],
    );
    // A 2-D image is one slice.
    let p = dir.path().join("yx.zarr");
    write_array(
        &p,
        &[4, 5],
        &[3, 3],
        &data[..20],
        &Spec::new(false, SampleType::U8),
    );
    check(
        &open_default(&p).unwrap(),
        SampleType::U8,
        [5, 4, 1],
        &data[..20],
    );
    // An axis of several elements that is neither space, channel nor time.
    let spec = Spec {
        dimension_names: Some(vec!["angle", "z", "y", "x"]),
        ..Spec::new(true, SampleType::U8)
    };
    let p = dir.path().join("angles.zarr");
    write_array(&p, &[2, 3, 4, 5], &[2, 3, 4, 5], &data, &spec);
    assert_format_error(
        open_zarr(&p, &ArraySelection::default()).unwrap_err(),
        "angles.zarr",
        &["\"angle\"", "neither space"],
    );
}

/// A v2 array `name` of u16 [4, 4, 4] in one chunk, with `.zarray` fields
/// replaced by `changes`.
fn v2_with(dir: &Path, name: &str, changes: Value) -> PathBuf {
    let p = dir.join(name);
    let spec = Spec {
        compressor: Some("zlib"),
        ..Spec::new(false, SampleType::U16)
    };
    write_array(
        &p,
        &[4, 4, 4],
        &[4, 4, 4],
        &values(SampleType::U16, 64),
        &spec,
    );
    let file = p.join(".zarray");
    let mut meta: Value = serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
    for (k, v) in changes.as_object().unwrap() {
        meta[k] = v.clone();
    }
    write_json(&file, &meta);
    p
}

fn refused(p: &Path, file: &str, needles: &[&str]) {
    assert_format_error(
        open_zarr(p, &ArraySelection::default()).unwrap_err(),
        file,
        needles,
    );
}

#[test]
fn unsupported_metadata_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: Vec<(&str, Value, Vec<&str>)> = vec![
        (
            "blosc.zarr",
            json!({"compressor": {"id": "blosc", "cname": "snappy"}}),
            vec!["Blosc compressor \"snappy\"", "not supported", "lz4"],
        ),
        (
            "lz4.zarr",
            json!({"compressor": {"id": "lz4"}}),
            vec!["codec \"lz4\""],
        ),
        (
            "c8.zarr",
            json!({"dtype": "<c8"}),
            vec!["\"<c8\"", "not supported", "uint16", "float64"],
        ),
        ("i1.zarr", json!({"dtype": "|i1"}), vec!["\"|i1\""]),
        ("u8.zarr", json!({"dtype": ">u8"}), vec!["\">u8\""]),
        (
            "filters.zarr",
            json!({"filters": [{"id": "delta", "dtype": "<u2"}]}),
            vec!["filter \"delta\""],
        ),
        ("order.zarr", json!({"order": "K"}), vec!["order \"K\""]),
        (
            "fill.zarr",
            json!({"fill_value": 70000}),
            vec!["fill_value", "uint16"],
        ),
        (
            "huge.zarr",
            json!({"chunks": [65536, 65536, 65536], "shape": [65536, 65536, 65536]}),
            vec!["chunk shape", "refused"],
        ),
        (
            "axes.zarr",
            json!({"chunks": [4, 4]}),
            vec!["3 axes", "chunk shape 2"],
        ),
        (
            "format.zarr",
            json!({"zarr_format": 3}),
            vec!["zarr_format"],
        ),
        ("noshape.zarr", json!({"shape": null}), vec!["shape"]),
    ];
    for (name, changes, needles) in cases {
        let p = v2_with(d, name, changes);
        refused(&p, &format!("{name}/.zarray"), &needles);
    }
    // v3: codecs and types.
    let v3 = d.join("v3.zarr");
    write_array(
        &v3,
        &[4, 4, 4],
        &[2, 2, 2],
        &values(SampleType::U8, 64),
        &Spec::new(true, SampleType::U8),
    );
    let file = v3.join("zarr.json");
    let base: Value = serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
    let cases: Vec<(Value, Vec<&str>)> = vec![
        (
            json!({"codecs": [{"name": "sharding_indexed", "configuration": {}}]}),
            vec!["sharding codec's chunk_shape"],
        ),
        (
            json!({"codecs": [{"name": "bytes"}, {"name": "blosc", "configuration": {"cname": "blosclz"}}]}),
            vec!["\"blosclz\"", "not supported"],
        ),
        (
            json!({"codecs": [{"name": "gzip"}, {"name": "bytes"}]}),
            vec!["out of place"],
        ),
        (json!({"codecs": [{"name": "gzip"}]}), vec!["out of place"]),
        (
            json!({"codecs": [{"name": "transpose", "configuration": {"order": [0, 0, 1]}}, {"name": "bytes"}]}),
            vec!["not a permutation"],
        ),
        (
            json!({"data_type": "int8"}),
            vec!["\"int8\"", "not supported"],
        ),
        (json!({"data_type": "uint64"}), vec!["\"uint64\""]),
        (
            json!({"chunk_grid": {"name": "rectilinear"}}),
            vec!["\"regular\""],
        ),
        (
            json!({"chunk_key_encoding": {"name": "other"}}),
            vec!["chunk_key_encoding"],
        ),
        (json!({"node_type": "table"}), vec!["node_type"]),
        (
            json!({"storage_transformers": [{"name": "x"}]}),
            vec!["storage transformers"],
        ),
    ];
    for (changes, needles) in cases {
        let mut meta = base.clone();
        for (k, v) in changes.as_object().unwrap() {
            meta[k] = v.clone();
        }
        write_json(&file, &meta);
        refused(&v3, "v3.zarr/zarr.json", &needles);
    }
    // Not JSON, and not an object.
    std::fs::write(&file, b"{\"zarr_format\": 3, \"node_type\": ").unwrap();
    refused(&v3, "v3.zarr/zarr.json", &["not valid JSON", "starts"]);
    std::fs::write(&file, b"[3]").unwrap();
    refused(&v3, "v3.zarr/zarr.json", &["JSON object"]);
    // A small folder describing a volume larger than memory (its chunks
    // not stored), whole and streamed.
    let p = v2_with(
        d,
        "vast.zarr",
        json!({"shape": [1, 1 << 29, 1 << 30], "chunks": [1, 1024, 1024], "dtype": "|u1"}),
    );
    std::fs::remove_file(p.join("0.0.0")).unwrap();
    let e = open_volume(&p, None).unwrap_err();
    assert_format_error(e, "vast.zarr", &["more than can be allocated"]);
    let mut s = FileSlices::open(&p).unwrap().unwrap();
    let e = s.read_slice(&mut [0.0; 4]).unwrap_err();
    assert_format_error(
        e,
        "vast.zarr/.zarray",
        &["slab of 1 slices", "more than can be allocated"],
    );
    // A .zarr folder without metadata, and a group without multiscales.
    let empty = d.join("empty.zarr");
    std::fs::create_dir(&empty).unwrap();
    refused(
        &empty,
        "empty.zarr",
        &["not a Zarr array or group", ".zarray"],
    );
    let group = d.join("group.zarr");
    write_json(&group.join(".zgroup"), &json!({"zarr_format": 2}));
    std::fs::create_dir_all(group.join("labels")).unwrap();
    v2_with(&group, "raw", json!({}));
    refused(
        &group,
        "group.zarr",
        &["without OME-NGFF multiscales", "--dataset", "\"raw\""],
    );
    let raw = ArraySelection {
        dataset: Some("raw".into()),
        ..ArraySelection::default()
    };
    assert_eq!(open_zarr(&group, &raw).unwrap().dims, [4, 4, 4]);
    // A multiscale whose dataset path escapes the group.
    write_json(
        &group.join(".zattrs"),
        &json!({"multiscales": [{"datasets": [{"path": "../raw"}]}]}),
    );
    refused(&group, "group.zarr/.zattrs", &["\"../raw\""]);
}

#[test]
fn damaged_chunks_are_refused_naming_the_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = values(SampleType::U16, 4 * 6 * 6);
    for compressor in [None, Some("zlib"), Some("gzip"), Some("zstd")] {
        let name = format!("{}.zarr", compressor.unwrap_or("raw"));
        let p = d.join(&name);
        let spec = Spec {
            compressor,
            ..Spec::new(false, SampleType::U16)
        };
        write_array(&p, &[4, 6, 6], &[2, 3, 3], &data, &spec);
        let chunk = p.join("1.0.1");
        let bytes = std::fs::read(&chunk).unwrap();
        let file = format!("{name}/1.0.1");
        // Truncated.
        std::fs::write(&chunk, &bytes[..bytes.len() - 5]).unwrap();
        let needle = if compressor.is_some() {
            "cannot be decompressed"
        } else {
            "truncated"
        };
        refused(&p, &file, &[needle]);
        // Garbage.
        std::fs::write(&chunk, b"not a chunk at all, only some words").unwrap();
        let needle = if compressor.is_some() {
            "cannot be decompressed"
        } else {
            "the file holds 35"
        };
        refused(&p, &file, &[needle]);
        // The chunk of another shape: too short and too long once decoded.
        let short = compress(compressor, &encode(SampleType::U16, false, &data[..17]));
        std::fs::write(&chunk, short).unwrap();
        refused(&p, &file, &["truncated", "2x3x3", "exactly 36 bytes"]);
        let long = compress(compressor, &encode(SampleType::U16, false, &data[..19]));
        std::fs::write(&chunk, long).unwrap();
        refused(&p, &file, &["too long", "exactly 36 bytes"]);
        // A folder where a chunk file should be.
        std::fs::remove_file(&chunk).unwrap();
        std::fs::create_dir(&chunk).unwrap();
        refused(&p, &file, &["not a regular file"]);
    }
    // A small file claiming a large chunk: decompression stops past the
    // chunk's size, and a chunk that decodes short is truncated.
    let big = d.join("big.zarr");
    let spec = Spec {
        compressor: Some("zstd"),
        ..Spec::new(true, SampleType::U8)
    };
    write_array(&big, &[2, 2, 2], &[2, 2, 2], &[1.0; 8], &spec);
    let meta = big.join("zarr.json");
    let mut m: Value = serde_json::from_slice(&std::fs::read(&meta).unwrap()).unwrap();
    m["shape"] = json!([1024, 1024, 512]);
    m["chunk_grid"]["configuration"]["chunk_shape"] = json!([1024, 1024, 512]);
    write_json(&meta, &m);
    refused(
        &big,
        "big.zarr/c/0/0/0",
        &["truncated", "1024x1024x512", "decompresses to 8"],
    );
    // Every prefix of a compressed chunk: an error naming the chunk.
    let p = d.join("prefix.zarr");
    write_array(
        &p,
        &[4, 6, 6],
        &[2, 3, 3],
        &data,
        &Spec {
            compressor: Some("zstd"),
            ..Spec::new(false, SampleType::U16)
        },
    );
    let chunk = p.join("0.1.1");
    let bytes = std::fs::read(&chunk).unwrap();
    for cut in 0..bytes.len() {
        std::fs::write(&chunk, &bytes[..cut]).unwrap();
        refused(&p, "prefix.zarr/0.1.1", &[]);
    }
}

#[test]
fn slabs_thinner_than_a_chunk_stream_the_same_samples() {
    // Chunks 5 slices deep read in slabs of 1, 2 and 3 slices.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("deep.zarr");
    let dims = [9, 7, 13];
    let data = values(SampleType::F32, 9 * 7 * 13);
    let spec = Spec {
        compressor: Some("gzip"),
        skip: vec![vec![1, 0, 1]],
        fill: json!(0.5),
        ..Spec::new(true, SampleType::F32)
    };
    let seen = write_array(&p, &[13, 7, 9], &[5, 4, 4], &data, &spec);
    let slice = 9 * 7 * 4;
    for slices in [1, 2, 3, 100] {
        let mut s = FileSlices::open_with(&p, &ArraySelection::default(), 8 * slice * slices)
            .unwrap()
            .unwrap();
        assert_eq!(s.dims(), dims);
        let mut got = vec![0.0f32; seen.len()];
        for out in got.chunks_mut(63) {
            s.read_slice(out).unwrap();
        }
        assert!(got == seen, "slabs of {slices} slices");
    }
}

#[test]
fn streamed_zarr_encodes_equal_in_memory_encodes() {
    let dir = tempfile::tempdir().unwrap();
    let img = dir.path().join("img.zarr");
    write_json(&img.join(".zgroup"), &json!({"zarr_format": 2}));
    write_json(
        &img.join(".zattrs"),
        &json!({"multiscales": ngff(zyx_axes(), &[2.0, 0.5, 0.25], &[1.0, -2.0, 3.0],
                                    &[1.0, 1.0, 2.0], "0.4")}),
    );
    let data = values(SampleType::U16, 29 * 18 * 23);
    let spec = Spec {
        compressor: Some("zstd"),
        skip: vec![vec![1, 1, 1]],
        ..Spec::new(false, SampleType::U16)
    };
    write_array(&img.join("0"), &[29, 18, 23], &[8, 8, 8], &data, &spec);
    let volume = open_volume(&img, None).unwrap();
    assert_eq!(volume.spacing, [0.5, 0.5, 2.0]);
    for options in [StoreOptions::default(), StoreOptions::raw()] {
        for limit in [64 << 20, 8 * 23 * 18 * 2 * 3] {
            let mut source = FileSlices::open_with(&img, &ArraySelection::default(), limit)
                .unwrap()
                .unwrap();
            assert!(
                super::in_memory_store(&volume, options)
                    == super::streamed_store(&mut source, options),
                "{options:?}, slabs of {limit} B: the streamed store differs"
            );
        }
    }
}

mod wide_and_sharded;
