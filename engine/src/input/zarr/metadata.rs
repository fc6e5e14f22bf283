//! The metadata of Zarr nodes: `.zarray`, `.zgroup` and `.zattrs` (v2),
//! `zarr.json` (v3), parsed into one description of an array.

use super::super::quoted;
use crate::error::{Error, Result};
use crate::input::volume::SampleType;
use serde_json::{Map, Value};
use std::path::{Path, PathBuf};

/// The largest metadata file read (a hostile `.zattrs` cannot fill memory).
const MAX_METADATA_BYTES: u64 = 64 << 20;

/// The largest decoded chunk: 1 GiB (a chunk is decoded whole).
pub(super) const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// A Zarr data type the reader takes: the engine's sample types, and the
/// wider integer and float types, whose samples are read as float32.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum DataType {
    Sample(SampleType),
    U32,
    I32,
    F64,
}

impl DataType {
    /// Bytes of one stored sample.
    pub(super) fn bytes(self) -> usize {
        match self {
            DataType::Sample(t) => t.bytes(),
            DataType::U32 | DataType::I32 => 4,
            DataType::F64 => 8,
        }
    }

    /// The type of the volume's samples (float32 for the wider types).
    pub(super) fn sample_type(self) -> SampleType {
        match self {
            DataType::Sample(t) => t,
            _ => SampleType::F32,
        }
    }

    /// The Zarr v3 name.
    pub(super) fn name(self) -> &'static str {
        match self {
            DataType::Sample(SampleType::U8) => "uint8",
            DataType::Sample(SampleType::U16) => "uint16",
            DataType::Sample(SampleType::I16) => "int16",
            DataType::Sample(SampleType::F32) => "float32",
            DataType::U32 => "uint32",
            DataType::I32 => "int32",
            DataType::F64 => "float64",
        }
    }

    /// How the samples become float32, for the types that are converted.
    pub(super) fn conversion(self) -> Option<String> {
        let note = match self {
            DataType::Sample(_) => return None,
            DataType::U32 | DataType::I32 => {
                "exactly up to magnitude 2^24 = 16777216, larger \
                 values rounded to the nearest float32 (24 significant bits)"
            }
            DataType::F64 => {
                "rounded to the nearest float32 (24 significant bits); values \
                 beyond float32's range are refused as non-finite"
            }
        };
        Some(format!(
            "{} samples are read as float32: {note}",
            self.name()
        ))
    }

    /// Whether `v` is a value of this type.
    fn holds(self, v: f64) -> bool {
        match self {
            DataType::Sample(t) => t == SampleType::F32 || t.holds(v),
            DataType::U32 => v.fract() == 0.0 && (0.0..=u32::MAX as f64).contains(&v),
            DataType::I32 => v.fract() == 0.0 && (i32::MIN as f64..=i32::MAX as f64).contains(&v),
            DataType::F64 => true,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, DataType::Sample(SampleType::F32) | DataType::F64)
    }

    /// Sample `s` (this type's bytes, little endian) as the little-endian
    /// bytes of the volume's sample type, written into `out`.
    #[inline]
    pub(super) fn convert(self, s: &[u8], out: &mut [u8]) {
        let v = match self {
            DataType::Sample(_) => return out.copy_from_slice(s),
            DataType::U32 => u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as f32,
            DataType::I32 => i32::from_le_bytes([s[0], s[1], s[2], s[3]]) as f32,
            DataType::F64 => f64::from_le_bytes(s[..8].try_into().expect("8 bytes")) as f32,
        };
        out.copy_from_slice(&v.to_le_bytes());
    }
}

/// A bytes-to-bytes codec of the chunks, in the order they were applied
/// when writing (decoding undoes them from the last).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Compressor {
    Zlib,
    Gzip,
    Zstd,
    /// A Blosc1 frame (its header says how it was compressed).
    Blosc,
}

impl Compressor {
    pub(super) fn name(self) -> &'static str {
        match self {
            Compressor::Zlib => "zlib",
            Compressor::Gzip => "gzip",
            Compressor::Zstd => "zstd",
            Compressor::Blosc => "blosc",
        }
    }
}

/// How chunk indices become chunk file names.
#[derive(Clone, Debug)]
pub(super) struct ChunkKey {
    /// `Some("c")` for v3's default encoding (`c/0/0/0`), `None` for v2
    /// names (`0.0.0`).
    pub prefix: Option<&'static str>,
    pub separator: char,
}

impl ChunkKey {
    /// The relative file name of the chunk at `index`.
    pub(super) fn name(&self, index: &[u64]) -> String {
        let sep = self.separator.to_string();
        let parts: Vec<String> = index.iter().map(u64::to_string).collect();
        match self.prefix {
            Some(p) => std::iter::once(p.to_string())
                .chain(parts)
                .collect::<Vec<_>>()
                .join(&sep),
            None => parts.join(&sep),
        }
    }
}

/// How the inner chunks of a sharded array (`sharding_indexed`) are stored:
/// each shard file holds `per_shard` chunks per axis and an index of one
/// `(offset, length)` pair of little-endian `u64` per chunk, in C order
/// (`u64::MAX` twice for a chunk not stored).
#[derive(Clone, Debug)]
pub(super) struct Shard {
    pub per_shard: Vec<u64>,
    /// The index is at the end of the file (else at its start).
    pub index_at_end: bool,
    /// The index is followed by its CRC-32C, little endian.
    pub index_crc: bool,
}

impl Shard {
    /// Inner chunks in one shard.
    pub(super) fn chunks(&self) -> u64 {
        self.per_shard.iter().product()
    }

    /// Bytes of a shard's index.
    pub(super) fn index_bytes(&self) -> u64 {
        self.chunks() * 16 + if self.index_crc { 4 } else { 0 }
    }
}

/// A Zarr array as its metadata describes it.
#[derive(Clone, Debug)]
pub(super) struct ArrayMeta {
    /// The metadata file (`.zarray` or `zarr.json`), named by messages about
    /// the metadata.
    pub file: PathBuf,
    /// The array's folder, where its chunks are.
    pub dir: PathBuf,
    pub shape: Vec<u64>,
    pub chunks: Vec<u64>,
    pub dtype: DataType,
    pub big_endian: bool,
    /// The value of samples in chunks that are not stored.
    pub fill: f64,
    /// `order[k]`: the array axis that the k-th axis of a stored chunk is
    /// (C order is `None`; F order or a transpose codec is a permutation).
    pub order: Option<Vec<usize>>,
    pub compressors: Vec<Compressor>,
    pub key: ChunkKey,
    /// Whether the chunks (of `chunks`) are stored in shards, and how.
    pub shard: Option<Shard>,
    /// v3 `dimension_names`.
    pub dimension_names: Option<Vec<String>>,
}

impl ArrayMeta {
    /// Bytes of one decoded chunk (checked against [`MAX_CHUNK_BYTES`] when
    /// the metadata was read).
    pub(super) fn chunk_bytes(&self) -> usize {
        self.chunks.iter().product::<u64>() as usize * self.dtype.bytes()
    }
}

/// A node of a Zarr hierarchy.
pub(super) enum Node {
    Array(ArrayMeta),
    /// A group: the file of its attributes (of its metadata where it has
    /// none) and its attributes (empty when it has none).
    Group {
        file: PathBuf,
        attributes: Map<String, Value>,
    },
}

/// Reads the node at the folder `dir`: v3 when it holds `zarr.json`, else
/// v2.
pub(super) fn read_node(dir: &Path) -> Result<Node> {
    let meta = std::fs::metadata(dir).map_err(|e| Error::io(dir, e))?;
    if !meta.is_dir() {
        return Err(Error::format(
            dir,
            "a Zarr array or group is a folder (of .zarray or zarr.json and chunk files), \
             not a file",
        ));
    }
    let v3 = dir.join("zarr.json");
    if v3.exists() {
        return read_v3(dir, &v3);
    }
    let zarray = dir.join(".zarray");
    let zattrs = dir.join(".zattrs");
    let attributes = if zattrs.exists() {
        match read_json(&zattrs)? {
            Value::Object(map) => map,
            other => {
                return Err(Error::format(
                    &zattrs,
                    format!("must hold a JSON object, not {}", kind(&other)),
                ))
            }
        }
    } else {
        Map::new()
    };
    if zarray.exists() {
        return read_v2_array(dir, &zarray).map(Node::Array);
    }
    let zgroup = dir.join(".zgroup");
    if zgroup.exists() {
        let group = read_json(&zgroup)?;
        check_format(&zgroup, &group, 2)?;
        // Messages about the attributes name the file that holds them.
        let file = if zattrs.exists() { zattrs } else { zgroup };
        return Ok(Node::Group { file, attributes });
    }
    if zattrs.exists() {
        return Ok(Node::Group {
            file: zattrs,
            attributes,
        });
    }
    Err(Error::format(
        dir,
        "is not a Zarr array or group: it holds no .zarray, .zgroup, .zattrs or zarr.json",
    ))
}

/// The JSON document of the metadata file `path`.
fn read_json(path: &Path) -> Result<Value> {
    crate::regular_file::check(path)?;
    let len = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    if len > MAX_METADATA_BYTES {
        return Err(Error::format(
            path,
            format!(
                "{len} bytes: a Zarr metadata file of more than {} MiB is refused",
                MAX_METADATA_BYTES >> 20
            ),
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| {
        let text = String::from_utf8_lossy(&bytes);
        Error::format(
            path,
            format!("is not valid JSON ({e}); it starts {}", quoted(text.trim())),
        )
    })
}

/// A JSON value's kind, for messages.
fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

/// Fails unless `doc` says `zarr_format` `version`.
fn check_format(file: &Path, doc: &Value, version: u64) -> Result<()> {
    match doc.get("zarr_format") {
        Some(v) if v.as_u64() == Some(version) => Ok(()),
        Some(v) => Err(Error::format(
            file,
            format!(
                "zarr_format {}: this file must say {version}",
                quoted(&v.to_string())
            ),
        )),
        None => Err(Error::format(
            file,
            format!("has no zarr_format (it must be {version})"),
        )),
    }
}

/// The field `key` of the object `doc`, required.
fn field<'a>(file: &Path, doc: &'a Value, key: &str) -> Result<&'a Value> {
    doc.get(key)
        .ok_or_else(|| Error::format(file, format!("the required field \"{key}\" is missing")))
}

/// A list of non-negative integers (`shape`, `chunks`).
fn sizes(file: &Path, v: &Value, what: &str) -> Result<Vec<u64>> {
    let bad = || {
        Error::format(
            file,
            format!(
                "{what} must be a list of non-negative integers, not {}",
                quoted(&v.to_string())
            ),
        )
    };
    v.as_array()
        .ok_or_else(bad)?
        .iter()
        .map(|d| d.as_u64().ok_or_else(bad))
        .collect()
}

/// Checks shape and chunk shape: the same number of axes (at least 2),
/// chunks of at least one sample and at most [`MAX_CHUNK_BYTES`].
fn check_shapes(file: &Path, shape: &[u64], chunks: &[u64], ty: DataType) -> Result<()> {
    if shape.len() != chunks.len() {
        return Err(Error::format(
            file,
            format!(
                "the shape has {} axes but the chunk shape {}",
                shape.len(),
                chunks.len()
            ),
        ));
    }
    if shape.len() < 2 {
        return Err(Error::format(
            file,
            format!(
                "an array of {} axes is not a volume: at least y and x are needed",
                shape.len()
            ),
        ));
    }
    if chunks.contains(&0) {
        return Err(Error::format(
            file,
            format!("chunk shape {chunks:?}: every chunk side must be at least 1"),
        ));
    }
    let bytes = chunks
        .iter()
        .try_fold(ty.bytes() as u64, |acc, &c| acc.checked_mul(c))
        .filter(|&b| b <= MAX_CHUNK_BYTES);
    if bytes.is_none() {
        return Err(Error::format(
            file,
            format!(
                "chunk shape {chunks:?} of {}: chunks of more than {} MiB are refused (a chunk \
                 is decoded whole)",
                ty.name(),
                MAX_CHUNK_BYTES >> 20
            ),
        ));
    }
    Ok(())
}

/// The refusal of a data type the engine does not hold.
fn unsupported_type(file: &Path, name: &str) -> Error {
    Error::format(
        file,
        format!(
            "data type {} is not supported; supported are uint8, uint16, int16 and float32, \
             and uint32, int32 and float64 (read as float32)",
            quoted(name)
        ),
    )
}

/// A v2 `dtype` (`<u2`, `>f4`, `|u1`): the sample type and whether it is
/// big-endian.
fn v2_dtype(file: &Path, v: &Value) -> Result<(DataType, bool)> {
    let Some(s) = v.as_str() else {
        return Err(Error::format(
            file,
            format!(
                "dtype {}: structured data types are not supported",
                quoted(&v.to_string())
            ),
        ));
    };
    let (big, rest) = match s.as_bytes().first() {
        Some(b'<') => (false, &s[1..]),
        Some(b'>') => (true, &s[1..]),
        Some(b'|') => (false, &s[1..]),
        _ => (false, s),
    };
    let ty = match rest {
        "u1" => DataType::Sample(SampleType::U8),
        "u2" => DataType::Sample(SampleType::U16),
        "i2" => DataType::Sample(SampleType::I16),
        "f4" => DataType::Sample(SampleType::F32),
        "u4" => DataType::U32,
        "i4" => DataType::I32,
        "f8" => DataType::F64,
        _ => return Err(unsupported_type(file, s)),
    };
    Ok((ty, big))
}

/// A v3 `data_type`.
fn v3_data_type(file: &Path, v: &Value) -> Result<DataType> {
    const TYPES: [DataType; 7] = [
        DataType::Sample(SampleType::U8),
        DataType::Sample(SampleType::U16),
        DataType::Sample(SampleType::I16),
        DataType::Sample(SampleType::F32),
        DataType::U32,
        DataType::I32,
        DataType::F64,
    ];
    let name = v.as_str();
    TYPES
        .into_iter()
        .find(|t| Some(t.name()) == name)
        .ok_or_else(|| unsupported_type(file, name.unwrap_or(&v.to_string())))
}

/// The fill value: a number of the type, `null` (0, in v2), or for floats
/// `"NaN"`, `"Infinity"`, `"-Infinity"` or (v3) the hex bits `"0x…"`.
fn fill_value(file: &Path, v: &Value, ty: DataType) -> Result<f64> {
    let bad = |why: &str| {
        Error::format(
            file,
            format!("fill_value {} {why}", quoted(&v.to_string()),),
        )
    };
    let value = match v {
        Value::Null => 0.0,
        Value::Number(n) => n.as_f64().ok_or_else(|| bad("is not a number"))?,
        Value::Bool(b) => *b as u8 as f64,
        Value::String(s) if ty.is_float() => match s.as_str() {
            "NaN" => f64::NAN,
            "Infinity" => f64::INFINITY,
            "-Infinity" => f64::NEG_INFINITY,
            hex if hex.starts_with("0x") && ty == DataType::F64 => {
                u64::from_str_radix(&hex[2..], 16)
                    .map(f64::from_bits)
                    .map_err(|_| bad("is not the hex bits of a float64"))?
            }
            hex if hex.starts_with("0x") => u32::from_str_radix(&hex[2..], 16)
                .map(|bits| f32::from_bits(bits) as f64)
                .map_err(|_| bad("is not the hex bits of a float32"))?,
            _ => {
                return Err(bad(
                    "is not a number, \"NaN\", \"Infinity\" or \"-Infinity\"",
                ))
            }
        },
        _ => return Err(bad(&format!("is not a value of {}", ty.name()))),
    };
    if !ty.holds(value) {
        return Err(bad(&format!("is not a value of {}", ty.name())));
    }
    Ok(value)
}

fn read_v2_array(dir: &Path, file: &Path) -> Result<ArrayMeta> {
    let doc = read_json(file)?;
    if !doc.is_object() {
        return Err(Error::format(
            file,
            format!("must hold a JSON object, not {}", kind(&doc)),
        ));
    }
    check_format(file, &doc, 2)?;
    let shape = sizes(file, field(file, &doc, "shape")?, "shape")?;
    let chunks = sizes(file, field(file, &doc, "chunks")?, "chunks")?;
    let (ty, big_endian) = v2_dtype(file, field(file, &doc, "dtype")?)?;
    check_shapes(file, &shape, &chunks, ty)?;
    let order = match doc.get("order").and_then(Value::as_str) {
        Some("C") | None => None,
        Some("F") => Some((0..shape.len()).rev().collect()),
        Some(other) => {
            return Err(Error::format(
                file,
                format!("order {}: must be \"C\" or \"F\"", quoted(other)),
            ))
        }
    };
    let compressors = match doc.get("compressor") {
        None | Some(Value::Null) => Vec::new(),
        Some(c) => vec![v2_compressor(file, c)?],
    };
    match doc.get("filters") {
        None | Some(Value::Null) => {}
        Some(Value::Array(list)) if list.is_empty() => {}
        Some(Value::Array(list)) => {
            let id = list[0].get("id").and_then(Value::as_str).unwrap_or("?");
            return Err(Error::format(
                file,
                format!(
                    "filter {} is not supported: chunks must not be filtered",
                    quoted(id)
                ),
            ));
        }
        Some(other) => {
            return Err(Error::format(
                file,
                format!("filters must be a list or null, not {}", kind(other)),
            ))
        }
    }
    let separator = match doc.get("dimension_separator").and_then(Value::as_str) {
        None | Some(".") => '.',
        Some("/") => '/',
        Some(other) => {
            return Err(Error::format(
                file,
                format!(
                    "dimension_separator {}: must be \".\" or \"/\"",
                    quoted(other)
                ),
            ))
        }
    };
    let fill = fill_value(file, doc.get("fill_value").unwrap_or(&Value::Null), ty)?;
    Ok(ArrayMeta {
        file: file.to_path_buf(),
        dir: dir.to_path_buf(),
        shape,
        chunks,
        dtype: ty,
        big_endian: big_endian && ty.bytes() > 1,
        fill,
        order,
        compressors,
        key: ChunkKey {
            prefix: None,
            separator,
        },
        shard: None,
        dimension_names: None,
    })
}

/// The message refusing codec `name`.
fn unsupported_codec(file: &Path, name: &str) -> Error {
    Error::format(
        file,
        format!(
            "codec {} is not supported; supported are none, zlib, gzip, zstd, blosc, \
             transpose, bytes and sharding_indexed",
            quoted(name)
        ),
    )
}

/// A Blosc codec with compressor `cname` (v2 `compressor`, v3
/// `configuration`): blosclz and snappy are refused here, before any chunk
/// is read (each chunk's header names its compressor again).
fn blosc_config(file: &Path, cname: Option<&Value>) -> Result<Compressor> {
    match cname.and_then(Value::as_str) {
        None | Some("lz4" | "lz4hc" | "zstd" | "zlib") => Ok(Compressor::Blosc),
        Some(other) => Err(Error::format(
            file,
            format!(
                "Blosc compressor {} is not supported; supported inside Blosc are lz4, lz4hc, \
                 zstd and zlib",
                quoted(other)
            ),
        )),
    }
}

/// A v2 `compressor` object.
fn v2_compressor(file: &Path, c: &Value) -> Result<Compressor> {
    let id = c.get("id").and_then(Value::as_str).unwrap_or("");
    match id {
        "zlib" => Ok(Compressor::Zlib),
        "gzip" => Ok(Compressor::Gzip),
        "zstd" => Ok(Compressor::Zstd),
        "blosc" => blosc_config(file, c.get("cname")),
        other => Err(unsupported_codec(file, other)),
    }
}

fn read_v3(dir: &Path, file: &Path) -> Result<Node> {
    let doc = read_json(file)?;
    if !doc.is_object() {
        return Err(Error::format(
            file,
            format!("must hold a JSON object, not {}", kind(&doc)),
        ));
    }
    check_format(file, &doc, 3)?;
    let attributes = match doc.get("attributes") {
        None => Map::new(),
        Some(Value::Object(map)) => map.clone(),
        Some(other) => {
            return Err(Error::format(
                file,
                format!("attributes must be an object, not {}", kind(other)),
            ))
        }
    };
    match field(file, &doc, "node_type")?.as_str() {
        Some("group") => {
            return Ok(Node::Group {
                file: file.to_path_buf(),
                attributes,
            })
        }
        Some("array") => {}
        _ => {
            return Err(Error::format(
                file,
                format!(
                    "node_type {}: must be \"array\" or \"group\"",
                    quoted(&doc["node_type"].to_string())
                ),
            ))
        }
    }
    let shape = sizes(file, field(file, &doc, "shape")?, "shape")?;
    let ty = v3_data_type(file, field(file, &doc, "data_type")?)?;
    let grid = field(file, &doc, "chunk_grid")?;
    if grid.get("name").and_then(Value::as_str) != Some("regular") {
        return Err(Error::format(
            file,
            format!(
                "chunk_grid {}: only the \"regular\" grid is supported",
                quoted(&grid.get("name").unwrap_or(grid).to_string())
            ),
        ));
    }
    let chunks = sizes(
        file,
        grid.pointer("/configuration/chunk_shape")
            .unwrap_or(&Value::Null),
        "chunk_grid's chunk_shape",
    )?;
    let key = v3_chunk_key(file, field(file, &doc, "chunk_key_encoding")?)?;
    let fill = fill_value(file, field(file, &doc, "fill_value")?, ty)?;
    if let Some(t) = doc.get("storage_transformers") {
        if t.as_array().is_some_and(|l| !l.is_empty()) {
            return Err(Error::format(
                file,
                "storage transformers are not supported",
            ));
        }
    }
    let chain = v3_codecs(file, field(file, &doc, "codecs")?, shape.len(), ty, true)?;
    // A sharded array is read as its grid of inner chunks.
    let (chunks, shard) = match chain.shard {
        None => (chunks, None),
        Some((inner, mut shard)) => {
            if inner.len() != chunks.len()
                || inner
                    .iter()
                    .zip(&chunks)
                    .any(|(&i, &c)| i == 0 || c == 0 || c % i != 0)
            {
                return Err(Error::format(
                    file,
                    format!(
                        "the sharding codec's chunk_shape {inner:?} must divide the shard \
                         shape {chunks:?} on every axis"
                    ),
                ));
            }
            shard.per_shard = chunks.iter().zip(&inner).map(|(c, i)| c / i).collect();
            // The index is read whole: its size bounded like a chunk's.
            let index = shard
                .per_shard
                .iter()
                .try_fold(16u64, |acc, &n| acc.checked_mul(n))
                .filter(|&b| b <= MAX_CHUNK_BYTES);
            if index.is_none() {
                return Err(Error::format(
                    file,
                    format!(
                        "shards of {chunks:?} in inner chunks of {inner:?}: a shard's index would \
                         take more than {} MiB",
                        MAX_CHUNK_BYTES >> 20
                    ),
                ));
            }
            (inner, Some(shard))
        }
    };
    // The chunks decoded whole are the inner ones of a sharded array.
    check_shapes(file, &shape, &chunks, ty)?;
    let dimension_names = doc
        .get("dimension_names")
        .and_then(Value::as_array)
        .and_then(|names| {
            names
                .iter()
                .map(|n| n.as_str().map(str::to_string))
                .collect::<Option<Vec<_>>>()
        })
        .filter(|names| names.len() == shape.len());
    Ok(Node::Array(ArrayMeta {
        file: file.to_path_buf(),
        dir: dir.to_path_buf(),
        shape,
        chunks,
        dtype: ty,
        big_endian: chain.big_endian,
        fill,
        order: chain.order,
        compressors: chain.compressors,
        key,
        shard,
        dimension_names,
    }))
}

fn v3_chunk_key(file: &Path, v: &Value) -> Result<ChunkKey> {
    let name = v.get("name").and_then(Value::as_str);
    let separator = v
        .pointer("/configuration/separator")
        .and_then(Value::as_str);
    let (prefix, default) = match name {
        Some("default") => (Some("c"), '/'),
        Some("v2") => (None, '.'),
        _ => {
            return Err(Error::format(
                file,
                format!(
                    "chunk_key_encoding {}: must be \"default\" or \"v2\"",
                    quoted(&v.get("name").unwrap_or(v).to_string())
                ),
            ))
        }
    };
    let separator = match separator {
        None => default,
        Some("/") => '/',
        Some(".") => '.',
        Some(other) => {
            return Err(Error::format(
                file,
                format!(
                    "chunk key separator {}: must be \"/\" or \".\"",
                    quoted(other)
                ),
            ))
        }
    };
    Ok(ChunkKey { prefix, separator })
}

/// A v3 codec chain, as the chunks are decoded.
struct Chain {
    /// The stored axis order (`None`: C order).
    order: Option<Vec<usize>>,
    big_endian: bool,
    compressors: Vec<Compressor>,
    /// For `sharding_indexed`: the inner chunk shape and how shards are
    /// laid out (`per_shard` still empty).
    shard: Option<(Vec<u64>, Shard)>,
}

/// The v3 codec chain: array-to-array `transpose`s, then `bytes` (or, where
/// `shards` allows, `sharding_indexed` alone, whose inner chain is read
/// the same way), then bytes-to-bytes compressors.
fn v3_codecs(file: &Path, v: &Value, axes: usize, ty: DataType, shards: bool) -> Result<Chain> {
    let Some(list) = v.as_array() else {
        return Err(Error::format(
            file,
            format!("codecs must be a list, not {}", kind(v)),
        ));
    };
    let name_of = |codec: &Value| -> String {
        codec
            .as_str()
            .or_else(|| codec.get("name").and_then(Value::as_str))
            .unwrap_or("")
            .to_string()
    };
    if let Some(codec) = list.iter().find(|c| name_of(c) == "sharding_indexed") {
        if !shards {
            return Err(Error::format(
                file,
                "a sharding codec inside a sharding codec is not supported",
            ));
        }
        if list.len() > 1 {
            return Err(Error::format(
                file,
                "the sharding codec must be the only codec of the array (transposes and \
                 compressors go inside it, in its \"codecs\")",
            ));
        }
        return sharding(file, codec.get("configuration"), axes, ty);
    }
    let mut order: Vec<usize> = (0..axes).collect();
    let mut big_endian = None;
    let mut compressors = Vec::new();
    for codec in list {
        let name = name_of(codec);
        let config = codec.get("configuration");
        match name.as_str() {
            "transpose" if big_endian.is_none() => {
                let o = transpose_order(file, config, axes)?;
                order = o.iter().map(|&k| order[k]).collect();
            }
            "bytes" if big_endian.is_none() => {
                big_endian = Some(bytes_endian(file, config, ty)?);
            }
            "gzip" if big_endian.is_some() => compressors.push(Compressor::Gzip),
            "zstd" if big_endian.is_some() => compressors.push(Compressor::Zstd),
            "blosc" if big_endian.is_some() => {
                compressors.push(blosc_config(file, config.and_then(|c| c.get("cname")))?)
            }
            "transpose" | "bytes" | "gzip" | "zstd" | "blosc" => {
                return Err(Error::format(
                    file,
                    format!(
                        "codec {} is out of place: the chain must be transposes, then bytes, \
                         then compressors",
                        quoted(&name)
                    ),
                ))
            }
            other => return Err(unsupported_codec(file, other)),
        }
    }
    let Some(big_endian) = big_endian else {
        return Err(Error::format(
            file,
            "the codecs have no \"bytes\" codec (array to bytes)",
        ));
    };
    let identity = order.iter().enumerate().all(|(k, &a)| k == a);
    Ok(Chain {
        order: (!identity).then_some(order),
        big_endian: big_endian && ty.bytes() > 1,
        compressors,
        shard: None,
    })
}

/// The byte order a `bytes` codec's configuration gives (none needed for
/// one-byte samples).
fn bytes_endian(file: &Path, config: Option<&Value>, ty: DataType) -> Result<bool> {
    match config.and_then(|c| c.get("endian")) {
        None if ty.bytes() == 1 => Ok(false),
        None => Err(Error::format(
            file,
            format!(
                "the bytes codec must give the endian of {} samples",
                ty.name()
            ),
        )),
        Some(e) => match e.as_str() {
            Some("little") => Ok(false),
            Some("big") => Ok(true),
            _ => Err(Error::format(
                file,
                format!(
                    "endian {}: must be \"little\" or \"big\"",
                    quoted(&e.to_string())
                ),
            )),
        },
    }
}

/// The configuration of a `sharding_indexed` codec: the inner chunk shape,
/// the inner chunks' codecs, and an index of little-endian `u64` pairs,
/// with or without a `crc32c` checksum, at the start or end of each shard.
fn sharding(file: &Path, config: Option<&Value>, axes: usize, ty: DataType) -> Result<Chain> {
    let config = config.unwrap_or(&Value::Null);
    let inner = sizes(
        file,
        config.get("chunk_shape").unwrap_or(&Value::Null),
        "the sharding codec's chunk_shape",
    )?;
    let mut chain = v3_codecs(
        file,
        config.get("codecs").unwrap_or(&Value::Null),
        axes,
        ty,
        false,
    )?;
    let index_at_end = match config.get("index_location").and_then(Value::as_str) {
        None | Some("end") => true,
        Some("start") => false,
        Some(other) => {
            return Err(Error::format(
                file,
                format!(
                    "index_location {}: must be \"start\" or \"end\"",
                    quoted(other)
                ),
            ))
        }
    };
    let names: Vec<(&str, Option<&Value>)> = config
        .get("index_codecs")
        .and_then(Value::as_array)
        .map(|list| {
            list.iter()
                .map(|c| {
                    let name = c.as_str().or_else(|| c.get("name").and_then(Value::as_str));
                    (name.unwrap_or(""), c.get("configuration"))
                })
                .collect()
        })
        .unwrap_or_default();
    let little = |c: Option<&Value>| {
        c.and_then(|c| c.get("endian"))
            .is_none_or(|e| e.as_str() == Some("little"))
    };
    let index_crc = match names.as_slice() {
        [("bytes", c)] if little(*c) => false,
        [("bytes", c), ("crc32c", _)] if little(*c) => true,
        _ => {
            let list: Vec<&str> = names.iter().map(|n| n.0).collect();
            return Err(Error::format(
                file,
                format!(
                    "the sharding codec's index_codecs {:?} are not supported; supported are \
                     [\"bytes\" (little endian)] and [\"bytes\", \"crc32c\"]",
                    list
                ),
            ));
        }
    };
    chain.shard = Some((
        inner,
        Shard {
            per_shard: Vec::new(),
            index_at_end,
            index_crc,
        },
    ));
    Ok(chain)
}

/// The `order` of a transpose codec: a permutation of the axes.
fn transpose_order(file: &Path, config: Option<&Value>, axes: usize) -> Result<Vec<usize>> {
    let v = config.and_then(|c| c.get("order")).unwrap_or(&Value::Null);
    let order: Option<Vec<usize>> = match v {
        Value::String(s) if s == "C" => Some((0..axes).collect()),
        Value::String(s) if s == "F" => Some((0..axes).rev().collect()),
        Value::Array(list) => list
            .iter()
            .map(|k| k.as_u64().map(|k| k as usize))
            .collect(),
        _ => None,
    };
    let valid = order.filter(|o| {
        let mut seen = vec![false; axes];
        o.len() == axes
            && o.iter()
                .all(|&k| k < axes && !std::mem::replace(&mut seen[k], true))
    });
    valid.ok_or_else(|| {
        Error::format(
            file,
            format!(
                "transpose order {} is not a permutation of the {axes} axes",
                quoted(&v.to_string())
            ),
        )
    })
}
