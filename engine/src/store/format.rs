//! The `.tlod` file format, version 4 (DESIGN §7). All integers little endian.
//!
//! ```text
//! offset  size  content
//! 0       8     magic b"TLOD\r\n\x1a\n"
//! 8       4     u32 format version (4)
//! 12      4     u32 L: length of the header JSON in bytes
//! 16      L     header, UTF-8 JSON (padded with spaces so the payload starts
//!               at a multiple of 8)
//! 16+L    4     u32 crc32 of the L header bytes
//! 20+L    8·N   the chunk index: per chunk, u32 length and u32 crc32 of its
//!               stored bytes, sections in table order (N and the index's
//!               crc32 are in the header's `chunk_index`)
//! 20+L+8N ...   payload: the sections the header's table describes
//! ```
//!
//! The header JSON holds the volume (`dims`, `padded`, `octaves`, `spacing`,
//! `origin`, `sample_type`, `value_range`), the lifting `transform`
//! (`"f32"` or `"integer"`, see [`crate::wavelet::transform`]; absent in version 2:
//! f32), the `coefficient_encoding` (the encoding of every coefficient
//! section, see below), the `diamond_quantization` (the grids of the diamond
//! metadata: `range_base`, `range_step`, `error_min` as exact numbers,
//! `open_below`, `open_above`, see
//! [`crate::diamond::bounds::Quantization`]), the `layout` (`"level-brick-morton"`, see
//! [`crate::store::layout`]), per-level `levels` (`vertices`, `bytes` of the
//! coefficients, `meta_bytes` of the diamond metadata, `chunks`,
//! `brick_cells`), the total `file_size` and the `sections` table. Every
//! section has a `kind`, an optional `level`, an `optional` flag, an
//! `encoding`, its absolute `offset` and `length` in the file, the `crc32` of
//! its bytes, and `chunk_count` and `chunk_first`: its chunks are index
//! entries `chunk_first ..` and tile the section in order from its offset
//! (so a chunk's offset is the sum of the lengths before it). A chunk's
//! vertex count is the layout's. A 1024³ store has 225 k chunks: as JSON
//! objects (version 3) they made a 15.4 MB header that took most of the
//! time to open the store; the index is 1.8 MB and is read without parsing.
//!
//! Version 4 writes, in this order, one `"coarsest"` section (level 0), then
//! for each level `ℓ = 1 ..= 3K` its `"details"` section followed by its
//! `"diamonds"` section. The file is progressive: any prefix that holds both
//! sections of levels `1 ..= ℓ` (and level 0) reconstructs level `ℓ` and
//! refines adaptively down to level `ℓ`.
//!
//! - A `"coarsest"` or `"details"` chunk holds the coefficients of its
//!   vertices in the layout's order, in the section's `encoding`
//!   ([`crate::store::codec`]): `"f32le"` (raw, 4 bytes a vertex),
//!   `"f32-planes-zstd"` (f32 bits in byte planes, zstd) or
//!   `"zigzag-planes-zstd"` (integer-mode coefficients, zigzag codes in
//!   byte planes, zstd). Compressed chunks have any length; the chunk table
//!   gives it, and `vertices` says how many values it must decode to.
//! - A `"diamonds"` chunk holds the refinement metadata
//!   ([`crate::diamond::bounds::DiamondMeta`]) of the same vertices in the same
//!   order, quantized, 5 bytes a vertex: the u8 code of the nested error,
//!   then the u16 codes of the nested range's lo and hi (little endian),
//!   decoded with the header's `diamond_quantization`; raw (`"q5"`) or in
//!   byte planes with zstd (`"q5-planes-zstd"`). Its chunk table has the
//!   same chunks as the level's details.
//! - Every chunk is encoded on its own (random access), and its CRC32 is
//!   over its stored (compressed) bytes, so damage is found before
//!   decompressing; a chunk that still does not decode is refused as
//!   corrupted.
//!   Level 0 has none (its vertices are no diamonds: readers fill in
//!   [`NO_DIAMOND`]); the sphere radii are arithmetic and not stored.
//!
//! Version 3 (the same, but each section's chunk table in the JSON as
//! `chunks`: absolute `offset`, `length`, `crc32` and `vertices` per chunk,
//! and no chunk index) and version 2 (version 3 with raw chunks, the f32
//! transform and no `transform` field) are still read. Version 1 (coefficients only) is no longer read: such a store must
//! be re-encoded.
//!
//! Extension rules: readers ignore header fields they do not know; a section
//! of an unknown kind marked `"optional": true` is skipped, an unknown
//! required one is refused; a known section with an unknown `encoding` is
//! refused. A format version outside `MIN_SUPPORTED_VERSION ..=
//! FORMAT_VERSION` is refused.
//!
//! Floating-point header values are JSON numbers (exactly round-tripped);
//! non-finite ones are written as the strings `"inf"`, `"-inf"`, `"nan"`.

use super::chunk_cache::MetaPlanes;
use super::codec;
use super::layout::{level_chunks, LevelGrid};
use crate::diamond::bounds::{DiamondMeta, Quantization, META_CODE_BYTES, NO_DIAMOND};
use crate::error::{Error, Result};
use crate::input::volume::SampleType;
use crate::store::atomic_write::write_atomically;
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use crate::wavelet::transform::Transform;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, AtomicU8, Ordering};

/// The first 8 bytes of every store (PNG-style: catches text-mode mangling).
pub const MAGIC: [u8; 8] = *b"TLOD\r\n\x1a\n";
/// The version this tetralod writes.
pub const FORMAT_VERSION: u32 = 4;
/// The oldest version this tetralod reads.
pub const MIN_SUPPORTED_VERSION: u32 = 2;
/// The only coefficient encoding of version 2.
pub const COEFFICIENT_ENCODING: &str = codec::F32LE;
/// The only diamond metadata encoding of version 2: per vertex the u8 code
/// of the nested error, then the u16 codes of the nested range's lo and hi
/// (little endian), see [`crate::diamond::bounds::Quantization`].
pub const DIAMONDS_ENCODING: &str = codec::Q5;
/// The vertex order of version 2 (see [`crate::store::layout`]).
pub const LAYOUT: &str = "level-brick-morton";
/// Section kind of the level-0 coarsest approximations.
pub const KIND_COARSEST: &str = "coarsest";
/// Section kind of the details of one level `ℓ ≥ 1`.
pub const KIND_DETAILS: &str = "details";
/// Section kind of the diamond metadata of one level `ℓ ≥ 1`.
pub const KIND_DIAMONDS: &str = "diamonds";
/// Bytes of one vertex in a coefficient section.
pub const COEFFICIENT_BYTES: u64 = 4;
/// Bytes of one vertex in a `"diamonds"` section.
pub const DIAMOND_BYTES: u64 = META_CODE_BYTES as u64;

const FORMAT_NAME: &str = "tetralod progressive store";
const PREFIX_LEN: u64 = 16;
const PAYLOAD_ALIGN: u64 = 8;

/// What [`write_store`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StoreSummary {
    /// Total size of the file.
    pub bytes: u64,
    /// Magic, version, length, header JSON and its checksum.
    pub header_bytes: u64,
    /// Coefficient bytes of each level `0 ..= 3K`.
    pub level_bytes: Vec<u64>,
    /// Diamond metadata bytes of each level `0 ..= 3K` (0 for level 0).
    pub level_meta_bytes: Vec<u64>,
}

/// One level as the header describes it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LevelInfo {
    pub level: u32,
    pub vertices: usize,
    /// Bytes of the level's coefficients (its `"coarsest"` or `"details"`
    /// section).
    pub bytes: u64,
    /// Bytes of the level's diamond metadata (its `"diamonds"` section; 0
    /// for level 0).
    pub meta_bytes: u64,
    /// Chunks of each of the level's sections.
    pub chunks: usize,
}

/// One entry of a section's chunk table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkEntry {
    /// Absolute offset in the file.
    pub offset: u64,
    pub length: u64,
    pub crc32: u32,
    pub vertices: usize,
}

/// One entry of the section table.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Section {
    pub kind: String,
    pub level: Option<u32>,
    pub optional: bool,
    pub encoding: String,
    /// Absolute offset in the file.
    pub offset: u64,
    pub length: u64,
    pub crc32: u32,
    pub chunks: Vec<ChunkEntry>,
}

impl Section {
    /// Whether this tetralod reads the section (otherwise it is an optional
    /// extension it skips).
    pub fn is_known(&self) -> bool {
        self.kind == KIND_COARSEST || self.kind == KIND_DETAILS || self.kind == KIND_DIAMONDS
    }
}

/// The header of a store: everything but the coefficients and metadata.
#[derive(Clone, Debug, PartialEq)]
pub struct StoreHeader {
    pub version: u32,
    pub dims: [usize; 3],
    pub padded: [usize; 3],
    pub octaves: u32,
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    pub sample_type: SampleType,
    pub value_range: (f32, f32),
    pub coefficient_encoding: String,
    /// The lifting arithmetic of the coefficients.
    pub transform: Transform,
    /// The encoding of the diamond metadata sections.
    pub diamond_encoding: String,
    /// The grids of the diamond metadata's codes.
    pub diamond_quantization: Quantization,
    /// Levels `0 ..= 3K`.
    pub levels: Vec<LevelInfo>,
    pub sections: Vec<Section>,
    /// Bytes before the payload: magic, version, length, JSON, checksum.
    pub header_bytes: u64,
    /// Total size of the file the header describes.
    pub file_size: u64,
    /// For each level, the index in `sections` of its coefficients.
    level_sections: Vec<usize>,
    /// For each level `ℓ ≥ 1`, the index in `sections` of its diamond
    /// metadata (`None` for level 0).
    meta_sections: Vec<Option<usize>>,
}

impl StoreHeader {
    /// The padded lattice of the stored volume.
    pub fn lattice(&self) -> Lattice {
        Lattice::new(self.dims, self.octaves).expect("validated when the header was read")
    }

    pub fn finest_level(&self) -> u32 {
        3 * self.octaves
    }

    /// Vertices of each level `0 ..= 3K`.
    pub fn level_vertices(&self) -> Vec<usize> {
        self.levels.iter().map(|l| l.vertices).collect()
    }

    /// Coefficient bytes of each level `0 ..= 3K`.
    pub fn level_bytes(&self) -> Vec<u64> {
        self.levels.iter().map(|l| l.bytes).collect()
    }

    /// Diamond metadata bytes of each level `0 ..= 3K` (0 for level 0).
    pub fn level_meta_bytes(&self) -> Vec<u64> {
        self.levels.iter().map(|l| l.meta_bytes).collect()
    }

    /// The section holding `level`'s coefficients.
    pub fn level_section(&self, level: u32) -> &Section {
        &self.sections[self.level_sections[level as usize]]
    }

    /// The section holding `level`'s diamond metadata (`None` for level 0).
    pub fn meta_section(&self, level: u32) -> Option<&Section> {
        self.meta_sections[level as usize].map(|i| &self.sections[i])
    }

    /// The sections of levels `0 ..= max_level` a reader needs, in store
    /// order: coefficients, then (for `ℓ ≥ 1`) diamond metadata, per level.
    fn parts(&self, max_level: u32) -> Vec<(u32, Part, &Section)> {
        let mut out = Vec::new();
        for level in 0..=max_level.min(self.finest_level()) {
            out.push((level, Part::Coefficients, self.level_section(level)));
            if let Some(s) = self.meta_section(level) {
                out.push((level, Part::Diamonds, s));
            }
        }
        out
    }
}

/// What a known section holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Part {
    Coefficients,
    Diamonds,
}

impl Part {
    /// How errors name chunk `chunk` of `level` of this part.
    fn chunk_name(self, level: u32, chunk: usize) -> String {
        match self {
            Part::Coefficients => format!("level {level} chunk {chunk}"),
            Part::Diamonds => format!("the diamond metadata of level {level} chunk {chunk}"),
        }
    }

    pub(crate) fn vertex_bytes(self) -> u64 {
        match self {
            Part::Coefficients => COEFFICIENT_BYTES,
            Part::Diamonds => DIAMOND_BYTES,
        }
    }
}

// ---------------------------------------------------------------------------
// Header JSON

/// An f64 that survives JSON: a number when finite, else "inf"/"-inf"/"nan".
#[derive(Clone, Copy, Debug)]
struct F64(f64);

impl Serialize for F64 {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let v = self.0;
        if v.is_finite() {
            s.serialize_f64(v)
        } else if v.is_nan() {
            s.serialize_str("nan")
        } else if v > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }
}

impl<'de> Deserialize<'de> for F64 {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = F64;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or \"inf\", \"-inf\", \"nan\"")
            }
            fn visit_f64<E>(self, v: f64) -> std::result::Result<F64, E> {
                Ok(F64(v))
            }
            fn visit_i64<E>(self, v: i64) -> std::result::Result<F64, E> {
                Ok(F64(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> std::result::Result<F64, E> {
                Ok(F64(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> std::result::Result<F64, E> {
                match v {
                    "inf" => Ok(F64(f64::INFINITY)),
                    "-inf" => Ok(F64(f64::NEG_INFINITY)),
                    "nan" => Ok(F64(f64::NAN)),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Serialize, Deserialize)]
struct HeaderJson {
    format: String,
    version: u32,
    dims: [usize; 3],
    padded: [usize; 3],
    octaves: u32,
    spacing: [F64; 3],
    origin: [F64; 3],
    sample_type: String,
    value_range: [F64; 2],
    coefficient_encoding: String,
    /// The lifting arithmetic (version 3; absent in version 2: `"f32"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    transform: Option<String>,
    /// Optional for the parser so that a store without it is refused with
    /// a clear message.
    #[serde(default)]
    diamond_quantization: Option<QuantizationJson>,
    layout: String,
    levels: Vec<LevelJson>,
    file_size: u64,
    sections: Vec<SectionJson>,
    /// The binary chunk index after the header (version 4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    chunk_index: Option<ChunkIndexJson>,
}

#[derive(Serialize, Deserialize)]
struct ChunkIndexJson {
    /// Entries of 8 bytes: u32 length, u32 crc32.
    entries: u64,
    crc32: u32,
}

#[derive(Serialize, Deserialize)]
struct QuantizationJson {
    range_base: F64,
    range_step: F64,
    error_min: F64,
    #[serde(default)]
    open_below: bool,
    #[serde(default)]
    open_above: bool,
}

#[derive(Serialize, Deserialize)]
struct LevelJson {
    level: u32,
    vertices: u64,
    bytes: u64,
    meta_bytes: u64,
    chunks: u64,
    brick_cells: u32,
}

#[derive(Serialize, Deserialize)]
struct SectionJson {
    kind: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    level: Option<u32>,
    #[serde(default)]
    optional: bool,
    #[serde(default)]
    encoding: String,
    offset: u64,
    length: u64,
    crc32: u32,
    /// The chunk table in the JSON (versions 2 and 3).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    chunks: Vec<ChunkJson>,
    /// The section's chunks in the binary chunk index (version 4): entries
    /// `chunk_first .. chunk_first + chunk_count`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    chunk_count: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    chunk_first: Option<u64>,
}

#[derive(Serialize, Deserialize)]
struct ChunkJson {
    offset: u64,
    length: u64,
    crc32: u32,
    vertices: u64,
}

// ---------------------------------------------------------------------------
// Writing

/// One chunk's encoded bytes, ready to be written.
struct ChunkBytes {
    bytes: Vec<u8>,
    crc: u32,
    vertices: usize,
}

/// One section's chunks, ready to be written.
struct SectionBytes {
    level: u32,
    part: Part,
    chunks: Vec<ChunkBytes>,
}

/// The chunks of `level`, each made by `encode` from the padded indices of
/// its vertices in store order (in parallel).
fn encode_chunks(
    lattice: &Lattice,
    level: u32,
    encode: impl Fn(&[usize]) -> Vec<u8> + Sync,
) -> Vec<ChunkBytes> {
    let grid = LevelGrid::new(lattice, level);
    level_chunks(lattice, level)
        .par_iter()
        .map(|c| {
            let mut indices = Vec::with_capacity(c.vertex_count);
            grid.for_each_index(lattice, c.brick, |i| indices.push(i));
            let bytes = encode(&indices);
            let crc = crc32fast::hash(&bytes);
            ChunkBytes {
                bytes,
                crc,
                vertices: c.vertex_count,
            }
        })
        .collect()
}

/// How a store's chunks are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StoreOptions {
    /// Compress every chunk with zstd (byte planes first, see
    /// [`crate::store::codec`]); otherwise raw fixed-size chunks.
    pub compress: bool,
    pub zstd_level: i32,
}

impl Default for StoreOptions {
    fn default() -> Self {
        StoreOptions {
            compress: true,
            zstd_level: codec::DEFAULT_ZSTD_LEVEL,
        }
    }
}

impl StoreOptions {
    /// Raw chunks: fixed sizes, every chunk at an offset the layout fixes
    /// (what the streaming encoder writes while it works).
    pub fn raw() -> Self {
        StoreOptions {
            compress: false,
            ..Default::default()
        }
    }

    /// The coefficient and metadata encodings for coefficients made by
    /// `transform`.
    pub fn encodings(&self, transform: Transform) -> (&'static str, &'static str) {
        match (self.compress, transform) {
            (false, _) => (codec::F32LE, codec::Q5),
            (true, Transform::F32) => (codec::F32_PLANES_ZSTD, codec::Q5_PLANES_ZSTD),
            (true, Transform::Integer) => (codec::ZIGZAG_PLANES_ZSTD, codec::Q5_PLANES_ZSTD),
        }
    }
}

/// Writes `encoded` and its diamond metadata `meta` (computed from it, see
/// [`DiamondMeta::compute`]) to `path` as a progressive store with the
/// default (compressed) chunks, atomically (a temporary file beside
/// `path`, renamed over it once complete). The entries of `meta` at
/// level-0 vertices are not stored.
pub fn write_store(
    path: &Path,
    encoded: &EncodedVolume,
    meta: &DiamondMeta,
) -> Result<StoreSummary> {
    write_store_with(path, encoded, meta, StoreOptions::default())
}

/// [`write_store`] with the chunk encoding of `options`.
pub fn write_store_with(
    path: &Path,
    encoded: &EncodedVolume,
    meta: &DiamondMeta,
    options: StoreOptions,
) -> Result<StoreSummary> {
    let lattice = encoded.lattice;
    match Lattice::new(lattice.dims, lattice.octaves) {
        Ok(l) if l == lattice => {}
        _ => {
            return Err(Error::invalid(format!(
                "{}: cannot store an encoded volume with an inconsistent lattice {:?}",
                path.display(),
                lattice
            )))
        }
    }
    let n = lattice.padded_len();
    if encoded.coefficients.len() != n {
        return Err(Error::invalid(format!(
            "{}: cannot store {} coefficients for a padded grid of {} points",
            path.display(),
            encoded.coefficients.len(),
            n
        )));
    }
    if meta.len() != n {
        return Err(Error::invalid(format!(
            "{}: cannot store diamond metadata of {} entries for a padded grid of {n} points",
            path.display(),
            meta.len(),
        )));
    }

    let (coefficient_encoding, diamond_encoding) = options.encodings(encoded.transform);
    if codec::is_integer(coefficient_encoding) {
        if let Some(v) = encoded
            .coefficients
            .iter()
            .find(|v| v.fract() != 0.0 || v.abs() >= (1u32 << 24) as f32)
        {
            return Err(Error::invalid(format!(
                "{}: an integer-mode volume holds the non-integer coefficient {v}",
                path.display()
            )));
        }
    }
    // Every section's chunks, in store order: level 0, then per level its
    // details and its diamond metadata.
    let finest = lattice.finest_level();
    let mut sections: Vec<SectionBytes> = Vec::with_capacity(2 * finest as usize + 1);
    for level in 0..=finest {
        let coefficients = encode_chunks(&lattice, level, |indices| {
            let values: Vec<f32> = indices.iter().map(|&i| encoded.coefficients[i]).collect();
            codec::encode_coefficients(coefficient_encoding, &values, options.zstd_level)
        });
        sections.push(SectionBytes {
            level,
            part: Part::Coefficients,
            chunks: coefficients,
        });
        if level > 0 {
            let diamonds = encode_chunks(&lattice, level, |indices| {
                let records: Vec<[u8; META_CODE_BYTES]> =
                    indices.iter().map(|&i| meta.code_bytes()[i]).collect();
                codec::encode_meta(diamond_encoding, &records, options.zstd_level)
            });
            sections.push(SectionBytes {
                level,
                part: Part::Diamonds,
                chunks: diamonds,
            });
        }
    }
    let summaries: Vec<SectionSummary> = sections
        .iter()
        .map(|s| SectionSummary {
            level: s.level,
            part: s.part,
            chunks: s
                .chunks
                .iter()
                .map(|c| ChunkSummary {
                    length: c.bytes.len() as u64,
                    crc: c.crc,
                    vertices: c.vertices,
                })
                .collect(),
        })
        .collect();
    let facts = VolumeFacts {
        lattice,
        spacing: encoded.spacing,
        origin: encoded.origin,
        sample_type: encoded.sample_type,
        value_range: encoded.value_range,
        transform: encoded.transform,
        coefficient_encoding,
        diamond_encoding,
    };
    let header = build_header(path, &facts, meta.quantization(), &summaries)?;
    write_atomically(path, |w| {
        w.write_all(&header.prefix)?;
        for s in &sections {
            for c in &s.chunks {
                w.write_all(&c.bytes)?;
            }
        }
        Ok(())
    })?;
    Ok(header.summary)
}

/// The sections of a store of `lattice`, in store order: level 0's
/// coefficients, then per level `ℓ ≥ 1` its details and diamonds.
pub(crate) fn section_order(lattice: &Lattice) -> Vec<(u32, Part)> {
    let mut out = vec![(0, Part::Coefficients)];
    for level in 1..=lattice.finest_level() {
        out.push((level, Part::Coefficients));
        out.push((level, Part::Diamonds));
    }
    out
}

/// One chunk as the header lists it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct ChunkSummary {
    pub length: u64,
    pub crc: u32,
    pub vertices: usize,
}

/// One section's chunks as the header lists them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct SectionSummary {
    pub level: u32,
    pub part: Part,
    pub chunks: Vec<ChunkSummary>,
}

/// What the header says about the volume.
#[derive(Clone, Copy, Debug)]
pub(crate) struct VolumeFacts {
    pub lattice: Lattice,
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    pub sample_type: SampleType,
    pub value_range: (f32, f32),
    pub transform: Transform,
    pub coefficient_encoding: &'static str,
    pub diamond_encoding: &'static str,
}

/// The bytes before the payload (magic, version, length, JSON, checksum)
/// and the summary of the store they describe.
pub(crate) struct HeaderBytes {
    pub prefix: Vec<u8>,
    pub summary: StoreSummary,
}

/// The header of a store whose payload is `sections` (in store order, see
/// [`section_order`]), the same bytes whoever assembled the payload.
pub(crate) fn build_header(
    path: &Path,
    facts: &VolumeFacts,
    quant: Quantization,
    sections: &[SectionSummary],
) -> Result<HeaderBytes> {
    let lattice = facts.lattice;
    let finest = lattice.finest_level();
    let section_len = |s: &SectionSummary| s.chunks.iter().map(|c| c.length).sum::<u64>();
    let mut level_bytes = vec![0u64; finest as usize + 1];
    let mut level_meta_bytes = vec![0u64; finest as usize + 1];
    for s in sections {
        match s.part {
            Part::Coefficients => level_bytes[s.level as usize] = section_len(s),
            Part::Diamonds => level_meta_bytes[s.level as usize] = section_len(s),
        }
    }
    let payload: u64 = sections.iter().map(section_len).sum();
    // The binary chunk index: 8 bytes a chunk, in section order.
    let entries: usize = sections.iter().map(|s| s.chunks.len()).sum();
    let mut index = Vec::with_capacity(8 * entries);
    for s in sections {
        for c in &s.chunks {
            let length = u32::try_from(c.length).map_err(|_| {
                Error::invalid(format!(
                    "{}: a chunk of level {} would be {} bytes, more than 4 GiB",
                    path.display(),
                    s.level,
                    c.length
                ))
            })?;
            index.extend_from_slice(&length.to_le_bytes());
            index.extend_from_slice(&c.crc.to_le_bytes());
        }
    }
    let index_crc = crc32fast::hash(&index);
    let header_for = |base: u64| -> HeaderJson {
        let mut offset = base;
        let mut first = 0u64;
        let mut section_json = Vec::with_capacity(sections.len());
        for s in sections {
            let start = offset;
            let mut section_crc = crc32fast::Hasher::new();
            for c in &s.chunks {
                section_crc.combine(&crc32fast::Hasher::new_with_initial_len(c.crc, c.length));
                offset += c.length;
            }
            let (kind, encoding) = match (s.part, s.level) {
                (Part::Coefficients, 0) => (KIND_COARSEST, facts.coefficient_encoding),
                (Part::Coefficients, _) => (KIND_DETAILS, facts.coefficient_encoding),
                (Part::Diamonds, _) => (KIND_DIAMONDS, facts.diamond_encoding),
            };
            section_json.push(SectionJson {
                kind: kind.to_string(),
                level: Some(s.level),
                optional: false,
                encoding: encoding.to_string(),
                offset: start,
                length: offset - start,
                crc32: section_crc.finalize(),
                chunks: Vec::new(),
                chunk_count: Some(s.chunks.len() as u64),
                chunk_first: Some(first),
            });
            first += s.chunks.len() as u64;
        }
        let level_json = (0..=finest)
            .map(|level| LevelJson {
                level,
                vertices: lattice.vertex_count(level) as u64,
                bytes: level_bytes[level as usize],
                meta_bytes: level_meta_bytes[level as usize],
                chunks: LevelGrid::new(&lattice, level).chunk_count() as u64,
                brick_cells: LevelGrid::new(&lattice, level).brick_cells,
            })
            .collect();
        let (lo, hi) = facts.value_range;
        HeaderJson {
            format: FORMAT_NAME.to_string(),
            version: FORMAT_VERSION,
            dims: lattice.dims,
            padded: lattice.padded,
            octaves: lattice.octaves,
            spacing: facts.spacing.map(F64),
            origin: facts.origin.map(F64),
            sample_type: facts.sample_type.name().to_string(),
            value_range: [F64(lo as f64), F64(hi as f64)],
            coefficient_encoding: facts.coefficient_encoding.to_string(),
            transform: Some(facts.transform.name().to_string()),
            diamond_quantization: Some(QuantizationJson {
                range_base: F64(quant.range_base),
                range_step: F64(quant.range_step),
                error_min: F64(quant.error_min),
                open_below: quant.open_below,
                open_above: quant.open_above,
            }),
            layout: LAYOUT.to_string(),
            levels: level_json,
            file_size: base + payload,
            sections: section_json,
            chunk_index: Some(ChunkIndexJson {
                entries: entries as u64,
                crc32: index_crc,
            }),
        }
    };
    // The header holds absolute offsets, which depend on its own length:
    // grow the payload start until the header and the index fit before it.
    let to_json = |h: &HeaderJson| serde_json::to_vec(h).expect("header serialises");
    let fixed = PREFIX_LEN + 4 + index.len() as u64;
    let mut base = 0u64;
    let mut json = to_json(&header_for(base));
    while fixed + json.len() as u64 > base {
        base = (fixed + json.len() as u64).next_multiple_of(PAYLOAD_ALIGN);
        json = to_json(&header_for(base));
    }
    json.resize((base - fixed) as usize, b' ');
    let header_crc = crc32fast::hash(&json);
    let json_len = u32::try_from(json.len()).map_err(|_| {
        Error::invalid(format!(
            "{}: the store header would be {} bytes, more than 4 GiB",
            path.display(),
            json.len()
        ))
    })?;
    let mut prefix = Vec::with_capacity(base as usize);
    prefix.extend_from_slice(&MAGIC);
    prefix.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    prefix.extend_from_slice(&json_len.to_le_bytes());
    prefix.extend_from_slice(&json);
    prefix.extend_from_slice(&header_crc.to_le_bytes());
    prefix.extend_from_slice(&index);
    debug_assert_eq!(prefix.len() as u64, base);
    Ok(HeaderBytes {
        prefix,
        summary: StoreSummary {
            bytes: base + payload,
            header_bytes: base,
            level_bytes,
            level_meta_bytes,
        },
    })
}

// ---------------------------------------------------------------------------
// Reading

/// Reads the header of the store at `path` (for `tetralod info`) and checks
/// that the file is complete. The coefficients and metadata are not read.
pub fn read_header(path: &Path) -> Result<StoreHeader> {
    let reader = StoreReader::open(path)?;
    reader.check_complete()?;
    Ok(reader.header)
}

/// Reads the whole store at `path`, verifying every checksum (the diamond
/// metadata's too), into the encoded volume it was written from
/// (bit-identical coefficients). The metadata is checked, not decoded.
pub fn read_store(path: &Path) -> Result<EncodedVolume> {
    let reader = StoreReader::open(path)?;
    reader.check_complete()?;
    let finest = reader.header.finest_level();
    reader.read_levels(finest)
}

/// Reads the whole store at `path`, verifying every checksum, into the
/// encoded volume and the diamond metadata it was written from (both
/// bit-identical; level-0 entries of the metadata are [`NO_DIAMOND`]).
pub fn read_store_with_meta(path: &Path) -> Result<(EncodedVolume, DiamondMeta)> {
    let reader = StoreReader::open(path)?;
    reader.check_complete()?;
    let finest = reader.header.finest_level();
    reader.read_levels_with_meta(finest)
}

/// Reads only levels `0 ..= max_level` of the store at `path` (all of it when
/// `max_level ≥ 3K`); the coefficients of finer levels are 0, so
/// `reconstruct(max_level)` of the result equals that of the full store.
/// Only the bytes of those levels (coefficients and diamond metadata, both
/// checksum verified) are read, so a store whose download stopped after
/// them can be read this way.
pub fn read_prefix(path: &Path, max_level: u32) -> Result<EncodedVolume> {
    let reader = StoreReader::open(path)?;
    let level = max_level.min(reader.header.finest_level());
    reader.read_levels(level)
}

/// An open store: the validated header and the file, for reading levels or
/// single chunks on demand.
pub struct StoreReader {
    path: PathBuf,
    file: File,
    file_len: u64,
    header: StoreHeader,
}

impl StoreReader {
    /// Opens the store at `path` and validates its header (magic, version,
    /// header checksum, consistency of the section table with the layout).
    /// The payload is not read, and a file cut short after its header opens.
    pub fn open(path: &Path) -> Result<Self> {
        let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
        let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let header = read_and_validate_header(path, &mut file, file_len)?;
        Ok(StoreReader {
            path: path.to_path_buf(),
            file,
            file_len,
            header,
        })
    }

    pub fn header(&self) -> &StoreHeader {
        &self.header
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Size of the file on disk (may be less than the header's `file_size`
    /// when the file was cut short).
    pub fn file_len(&self) -> u64 {
        self.file_len
    }

    /// Fails unless the file has exactly the size its header describes.
    pub fn check_complete(&self) -> Result<()> {
        let want = self.header.file_size;
        if self.file_len < want {
            return Err(Error::format(
                &self.path,
                format!(
                    "truncated: the file has {} bytes but its header describes {} bytes",
                    self.file_len, want
                ),
            ));
        }
        if self.file_len > want {
            return Err(Error::format(
                &self.path,
                format!(
                    "corrupted: {} unexpected bytes after the end of the store ({} bytes)",
                    self.file_len - want,
                    want
                ),
            ));
        }
        Ok(())
    }

    fn truncated_chunk(&self, part: Part, level: u32, chunk: usize, c: &ChunkEntry) -> Error {
        Error::format(
            &self.path,
            format!(
                "truncated: {} (bytes {}..{}) extends past the end of the file ({} bytes)",
                part.chunk_name(level, chunk),
                c.offset,
                c.offset + c.length,
                self.file_len
            ),
        )
    }

    fn checksum_error(&self, part: Part, level: u32, chunk: usize) -> Error {
        Error::format(
            &self.path,
            format!(
                "corrupted: checksum mismatch in {}",
                part.chunk_name(level, chunk)
            ),
        )
    }

    /// The bytes of chunk `chunk` of `level`'s `part`, checksum verified.
    fn read_chunk_bytes(&self, part: Part, level: u32, chunk: usize) -> Result<Vec<u8>> {
        if level > self.header.finest_level() {
            return Err(Error::invalid(format!(
                "{}: level {level} beyond the finest level {}",
                self.path.display(),
                self.header.finest_level()
            )));
        }
        let section = match part {
            Part::Coefficients => self.header.level_section(level),
            Part::Diamonds => self.header.meta_section(level).ok_or_else(|| {
                Error::invalid(format!(
                    "{}: level {level} has no diamond metadata (its vertices are no diamonds)",
                    self.path.display()
                ))
            })?,
        };
        let Some(&c) = section.chunks.get(chunk) else {
            return Err(Error::invalid(format!(
                "{}: level {level} has {} chunks, not {}",
                self.path.display(),
                section.chunks.len(),
                chunk + 1
            )));
        };
        if c.offset + c.length > self.file_len {
            return Err(self.truncated_chunk(part, level, chunk, &c));
        }
        let bytes = read_span(&self.file, &self.path, c.offset, c.length)?;
        if crc32fast::hash(&bytes) != c.crc32 {
            return Err(self.checksum_error(part, level, chunk));
        }
        Ok(bytes)
    }

    /// The coefficients of chunk `chunk` of `level`, in store order (see
    /// [`crate::store::layout::chunk_vertices`]), checksum verified.
    pub fn read_chunk(&self, level: u32, chunk: usize) -> Result<Vec<f32>> {
        let bytes = self.read_chunk_bytes(Part::Coefficients, level, chunk)?;
        let section = self.header.level_section(level);
        codec::decode_coefficients(&section.encoding, &bytes, section.chunks[chunk].vertices)
            .map_err(|m| self.undecodable(Part::Coefficients, level, chunk, m))
    }

    fn undecodable(&self, part: Part, level: u32, chunk: usize, why: String) -> Error {
        Error::format(
            &self.path,
            format!(
                "corrupted: {} does not decode ({why})",
                part.chunk_name(level, chunk)
            ),
        )
    }

    /// The diamond metadata codes `(error, range lo, range hi)` of chunk
    /// `chunk` of `level ≥ 1`, in store order (the vertices of the same
    /// chunk of [`StoreReader::read_chunk`]), checksum verified; the header's
    /// [`StoreHeader::diamond_quantization`] decodes them.
    pub fn read_meta_chunk(&self, level: u32, chunk: usize) -> Result<Vec<(u8, u16, u16)>> {
        Ok(self
            .read_meta_planes(level, chunk)?
            .records()
            .iter()
            .map(|b| {
                (
                    b[0],
                    u16::from_le_bytes([b[1], b[2]]),
                    u16::from_le_bytes([b[3], b[4]]),
                )
            })
            .collect())
    }

    /// [`StoreReader::read_meta_chunk`] as the store's byte planes (no
    /// interleaving: what the adaptive engine keeps in its cache).
    pub fn read_meta_planes(&self, level: u32, chunk: usize) -> Result<MetaPlanes> {
        let bytes = self.read_chunk_bytes(Part::Diamonds, level, chunk)?;
        let section = self
            .header
            .meta_section(level)
            .expect("read_chunk_bytes checked that the level has metadata");
        codec::decode_meta_planes(&section.encoding, &bytes, section.chunks[chunk].vertices)
            .map(MetaPlanes::from_planes)
            .map_err(|m| self.undecodable(Part::Diamonds, level, chunk, m))
    }

    /// Reads levels `0 ..= max_level` (verifying the checksums of their
    /// coefficients and diamond metadata) into an encoded volume whose finer
    /// coefficients are 0.
    pub fn read_levels(&self, max_level: u32) -> Result<EncodedVolume> {
        Ok(self.load(max_level, false)?.0)
    }

    /// Reads levels `0 ..= max_level` with their diamond metadata (all
    /// checksums verified): the coefficients of finer levels are 0 and the
    /// metadata entries of finer levels (and of level 0) are
    /// [`NO_DIAMOND`], so an adaptive selection never refines past
    /// `max_level`.
    pub fn read_levels_with_meta(&self, max_level: u32) -> Result<(EncodedVolume, DiamondMeta)> {
        let (encoded, meta) = self.load(max_level, true)?;
        Ok((encoded, meta.expect("metadata was asked for")))
    }

    fn load(
        &self,
        max_level: u32,
        decode_meta: bool,
    ) -> Result<(EncodedVolume, Option<DiamondMeta>)> {
        let header = &self.header;
        let lattice = header.lattice();
        let parts = header.parts(max_level);

        // Every chunk must lie inside the file.
        for &(level, part, section) in &parts {
            for (ci, c) in section.chunks.iter().enumerate() {
                if c.offset + c.length > self.file_len {
                    return Err(self.truncated_chunk(part, level, ci, c));
                }
            }
        }
        // One read of the span holding the wanted sections (contiguous in
        // stores this tetralod writes).
        let start = parts.iter().map(|p| p.2.offset).min().unwrap_or(0);
        let end = parts
            .iter()
            .map(|p| p.2.offset + p.2.length)
            .max()
            .unwrap_or(0);
        let parts: Vec<(u32, Part, Section)> = parts
            .into_iter()
            .map(|(l, p, s)| (l, p, s.clone()))
            .collect();
        let buf = read_span(&self.file, &self.path, start, end - start)?;

        let atomics = |v: u32| -> Vec<AtomicU32> {
            (0..lattice.padded_len())
                .map(|_| AtomicU32::new(v))
                .collect()
        };
        let coefficients = atomics(0);
        let meta: Option<Vec<[AtomicU8; META_CODE_BYTES]>> = decode_meta.then(|| {
            (0..lattice.padded_len())
                .map(|_| NO_DIAMOND.map(AtomicU8::new))
                .collect()
        });
        for (level, part, section) in &parts {
            let (level, part) = (*level, *part);
            let grid = LevelGrid::new(&lattice, level);
            let chunks = level_chunks(&lattice, level);
            let results: Vec<Result<()>> = chunks
                .par_iter()
                .zip(section.chunks.par_iter())
                .enumerate()
                .map(|(ci, (info, entry))| {
                    let from = (entry.offset - start) as usize;
                    let bytes = &buf[from..from + entry.length as usize];
                    if crc32fast::hash(bytes) != entry.crc32 {
                        return Err(self.checksum_error(part, level, ci));
                    }
                    let undecodable = |m| self.undecodable(part, level, ci, m);
                    match (part, &meta) {
                        (Part::Coefficients, _) => {
                            let values = codec::decode_coefficients(
                                &section.encoding,
                                bytes,
                                entry.vertices,
                            )
                            .map_err(undecodable)?;
                            let mut values = values.into_iter();
                            grid.for_each_index(&lattice, info.brick, |i| {
                                let v = values.next().expect("the chunk decoded to its vertices");
                                coefficients[i].store(v.to_bits(), Ordering::Relaxed);
                            });
                        }
                        (Part::Diamonds, Some(meta)) => {
                            let records =
                                codec::decode_meta(&section.encoding, bytes, entry.vertices)
                                    .map_err(undecodable)?;
                            let mut records = records.iter();
                            grid.for_each_index(&lattice, info.brick, |i| {
                                let b = records.next().expect("the chunk decoded to its vertices");
                                for (field, &v) in meta[i].iter().zip(b) {
                                    field.store(v, Ordering::Relaxed);
                                }
                            });
                        }
                        // Verified, not decoded.
                        (Part::Diamonds, None) => {}
                    }
                    Ok(())
                })
                .collect();
            results.into_iter().collect::<Result<Vec<()>>>()?;
        }
        let floats = |v: Vec<AtomicU32>| -> Vec<f32> {
            v.into_iter()
                .map(|a| f32::from_bits(a.into_inner()))
                .collect()
        };
        let encoded = EncodedVolume {
            lattice,
            spacing: header.spacing,
            origin: header.origin,
            sample_type: header.sample_type,
            value_range: header.value_range,
            coefficients: floats(coefficients),
            transform: header.transform,
        };
        let meta = meta.map(|codes| {
            DiamondMeta::from_code_bytes(
                &lattice,
                header.spacing,
                header.diamond_quantization,
                codes
                    .into_iter()
                    .map(|c| c.map(AtomicU8::into_inner))
                    .collect(),
            )
        });
        Ok((encoded, meta))
    }
}

/// Reads `length` bytes at `offset`.
/// Reads `length` bytes at `offset` without moving a shared cursor, so that
/// several threads can read chunks of one open store at once.
fn read_span(file: &File, path: &Path, offset: u64, length: u64) -> Result<Vec<u8>> {
    let mut buf = vec![0u8; length as usize];
    read_exact_at(file, &mut buf, offset).map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            Error::format(
                path,
                format!(
                    "truncated: the file ended while reading bytes {offset}..{}",
                    offset + length
                ),
            )
        } else {
            Error::io(path, e)
        }
    })?;
    Ok(buf)
}

#[cfg(unix)]
pub(crate) fn read_exact_at(file: &File, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, offset)
}

#[cfg(windows)]
pub(crate) fn read_exact_at(
    file: &File,
    mut buf: &mut [u8],
    mut offset: u64,
) -> std::io::Result<()> {
    use std::os::windows::fs::FileExt;
    while !buf.is_empty() {
        match file.seek_read(buf, offset) {
            Ok(0) => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            Ok(n) => {
                buf = &mut buf[n..];
                offset += n as u64;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

fn read_and_validate_header(path: &Path, file: &mut File, file_len: u64) -> Result<StoreHeader> {
    let fmt = |msg: String| Error::format(path, msg);
    let io = |e: std::io::Error| Error::io(path, e);

    // Magic, version, header length.
    let mut prefix = [0u8; PREFIX_LEN as usize];
    let have = (file_len.min(PREFIX_LEN)) as usize;
    file.read_exact(&mut prefix[..have]).map_err(io)?;
    let magic_have = have.min(MAGIC.len());
    if prefix[..magic_have] != MAGIC[..magic_have] {
        return Err(fmt("not a tetralod store (wrong magic bytes)".into()));
    }
    if file_len == 0 {
        return Err(fmt(
            "truncated: the file is empty (not a complete tetralod store)".into(),
        ));
    }
    if (have as u64) < PREFIX_LEN {
        return Err(fmt(format!(
            "truncated: {file_len} bytes, too short for a tetralod store header"
        )));
    }
    let version = u32::from_le_bytes(prefix[8..12].try_into().unwrap());
    if !(MIN_SUPPORTED_VERSION..=FORMAT_VERSION).contains(&version) {
        return Err(fmt(unsupported_version(version)));
    }
    let json_len = u32::from_le_bytes(prefix[12..16].try_into().unwrap()) as u64;
    let json_end = PREFIX_LEN + json_len + 4;
    if json_end > file_len {
        return Err(fmt(format!(
            "truncated: the header needs {json_end} bytes but the file has {file_len}"
        )));
    }
    let mut json = vec![0u8; json_len as usize + 4];
    file.read_exact(&mut json).map_err(io)?;
    let stored_crc = u32::from_le_bytes(json[json_len as usize..].try_into().unwrap());
    json.truncate(json_len as usize);
    if crc32fast::hash(&json) != stored_crc {
        return Err(fmt("corrupted: header checksum mismatch".into()));
    }
    let mut h: HeaderJson =
        serde_json::from_slice(&json).map_err(|e| fmt(format!("corrupted header: {e}")))?;
    if version < 4 {
        let tables = json_chunk_tables(path, &mut h)?;
        return validate(path, h, version, json_end, tables);
    }
    // Version 4: the binary chunk index follows the header.
    let bad = |msg: String| Error::format(path, format!("corrupted header: {msg}"));
    let index = h
        .chunk_index
        .as_ref()
        .ok_or_else(|| bad("the chunk index is missing".into()))?;
    let index_len = index
        .entries
        .checked_mul(8)
        .filter(|&n| n <= file_len)
        .ok_or_else(|| bad(format!("a chunk index of {} entries", index.entries)))?;
    let header_bytes = json_end + index_len;
    if header_bytes > file_len {
        return Err(fmt(format!(
            "truncated: the header and its chunk index need {header_bytes} bytes but the file has {file_len}"
        )));
    }
    let mut bytes = vec![0u8; index_len as usize];
    file.read_exact(&mut bytes).map_err(io)?;
    if crc32fast::hash(&bytes) != index.crc32 {
        return Err(fmt("corrupted: chunk index checksum mismatch".into()));
    }
    let entries: Vec<(u64, u32)> = bytes
        .chunks_exact(8)
        .map(|e| {
            let length = u32::from_le_bytes(e[..4].try_into().unwrap()) as u64;
            (length, u32::from_le_bytes(e[4..].try_into().unwrap()))
        })
        .collect();
    let tables = indexed_chunk_tables(path, &h, &entries)?;
    validate(path, h, version, header_bytes, tables)
}

/// The chunk tables of a version 2 or 3 header (in its JSON; the chunks must
/// tile each section in order and their checksums combine to the
/// section's), taken out of `h`. Vertex counts are checked by `validate`.
fn json_chunk_tables(path: &Path, h: &mut HeaderJson) -> Result<Vec<Vec<ChunkEntry>>> {
    let bad = |msg: String| Error::format(path, format!("corrupted header: {msg}"));
    let mut tables = Vec::with_capacity(h.sections.len());
    for (si, s) in h.sections.iter_mut().enumerate() {
        let end = s.offset.saturating_add(s.length);
        let mut chunks = Vec::with_capacity(s.chunks.len());
        let mut at = s.offset;
        let mut crc = crc32fast::Hasher::new();
        for (ci, c) in s.chunks.iter().enumerate() {
            if c.offset != at || c.length > end - at {
                return Err(bad(format!("chunk {ci} of section {si} is out of place")));
            }
            at += c.length;
            crc.combine(&crc32fast::Hasher::new_with_initial_len(c.crc32, c.length));
            chunks.push(ChunkEntry {
                offset: c.offset,
                length: c.length,
                crc32: c.crc32,
                vertices: c.vertices as usize,
            });
        }
        if !s.chunks.is_empty() && (at != end || crc.finalize() != s.crc32) {
            return Err(bad(format!(
                "the chunks of section {si} do not make up the section"
            )));
        }
        s.chunks = Vec::new();
        tables.push(chunks);
    }
    Ok(tables)
}

/// The chunk tables of a version 4 header: each section's entries of the
/// binary index, laid end to end from the section's offset (they must make
/// up its length). The index is covered by its own checksum, so the
/// section checksums (combinations of the chunks') are not recomputed
/// here; every chunk's checksum is verified when it is read. Vertex counts
/// come from the layout, in `validate`.
fn indexed_chunk_tables(
    path: &Path,
    h: &HeaderJson,
    entries: &[(u64, u32)],
) -> Result<Vec<Vec<ChunkEntry>>> {
    let bad = |msg: String| Error::format(path, format!("corrupted header: {msg}"));
    let mut tables = Vec::with_capacity(h.sections.len());
    for (si, s) in h.sections.iter().enumerate() {
        let count = s.chunk_count.unwrap_or(0);
        let first = s.chunk_first.unwrap_or(0);
        let own = first
            .checked_add(count)
            .filter(|&e| e <= entries.len() as u64)
            .map(|e| &entries[first as usize..e as usize])
            .ok_or_else(|| {
                bad(format!(
                    "the chunks of section {si} lie outside the chunk index"
                ))
            })?;
        let mut at = s.offset;
        let chunks: Vec<ChunkEntry> = own
            .iter()
            .map(|&(length, crc32)| {
                let c = ChunkEntry {
                    offset: at,
                    length,
                    crc32,
                    vertices: 0,
                };
                at += length;
                c
            })
            .collect();
        if count > 0 && at != s.offset.saturating_add(s.length) {
            return Err(bad(format!(
                "the chunks of section {si} do not make up the section"
            )));
        }
        tables.push(chunks);
    }
    Ok(tables)
}

/// Why a store of format `version` is refused.
fn unsupported_version(version: u32) -> String {
    let reads = if MIN_SUPPORTED_VERSION == FORMAT_VERSION {
        format!("this tetralod reads version {FORMAT_VERSION}")
    } else {
        format!("this tetralod reads versions {MIN_SUPPORTED_VERSION} to {FORMAT_VERSION}")
    };
    if version > FORMAT_VERSION {
        format!(
            "format version {version} is not supported ({reads}): the store was written by a \
             newer tetralod; use a newer tetralod, or re-encode the volume with `tetralod encode`"
        )
    } else if version >= 1 {
        format!(
            "format version {version} is no longer supported ({reads}): the store was written \
             by an older tetralod; re-encode the volume with `tetralod encode`"
        )
    } else {
        format!(
            "format version {version} is not supported ({reads}): the file is damaged or was \
             not written by tetralod"
        )
    }
}

/// Checks a parsed header against the layout this tetralod computes and
/// turns it into a [`StoreHeader`].
fn validate(
    path: &Path,
    h: HeaderJson,
    version: u32,
    header_bytes: u64,
    tables: Vec<Vec<ChunkEntry>>,
) -> Result<StoreHeader> {
    let bad = |msg: String| Error::format(path, format!("corrupted header: {msg}"));
    if h.version != version {
        return Err(bad(format!(
            "it says version {} but the file is version {version}",
            h.version
        )));
    }
    let sample_type = SampleType::parse(&h.sample_type)
        .ok_or_else(|| bad(format!("unknown sample type {:?}", h.sample_type)))?;
    if !codec::COEFFICIENT_ENCODINGS.contains(&h.coefficient_encoding.as_str()) {
        return Err(Error::format(
            path,
            format!(
                "coefficient encoding {:?} is not supported by this tetralod (supports {:?})",
                h.coefficient_encoding,
                codec::COEFFICIENT_ENCODINGS
            ),
        ));
    }
    let transform = match &h.transform {
        None => Transform::F32,
        Some(t) => Transform::parse(t).ok_or_else(|| {
            Error::format(
                path,
                format!("lifting transform {t:?} is not supported by this tetralod (supports \"f32\", \"integer\")"),
            )
        })?,
    };
    if codec::is_integer(&h.coefficient_encoding) && transform != Transform::Integer {
        return Err(bad(format!(
            "integer coefficient encoding {:?} with the {} transform",
            h.coefficient_encoding,
            transform.name()
        )));
    }
    let coefficient_fixed = codec::fixed_vertex_bytes(&h.coefficient_encoding);
    if h.layout != LAYOUT {
        return Err(Error::format(
            path,
            format!(
                "vertex layout {:?} is not supported by this tetralod (supports {LAYOUT:?})",
                h.layout
            ),
        ));
    }
    let lattice = Lattice::new(h.dims, h.octaves).map_err(|e| bad(e.to_string()))?;
    if h.padded != lattice.padded {
        return Err(bad(format!(
            "padded dims {:?} do not match dims {:?} with {} octaves (expected {:?})",
            h.padded, h.dims, h.octaves, lattice.padded
        )));
    }
    let finest = lattice.finest_level();
    if h.levels.len() != finest as usize + 1 {
        return Err(bad(format!(
            "{} levels listed, expected {}",
            h.levels.len(),
            finest + 1
        )));
    }
    let mut levels = Vec::with_capacity(h.levels.len());
    for (i, l) in h.levels.iter().enumerate() {
        let grid = LevelGrid::new(&lattice, i as u32);
        let vertices = lattice.vertex_count(i as u32) as u64;
        // Fixed-size encodings fix the byte counts; compressed ones are
        // checked against their sections below.
        let fixed_bytes = coefficient_fixed.is_none_or(|b| l.bytes == b * vertices);
        let meta_ok = if i == 0 {
            l.meta_bytes == 0
        } else {
            l.meta_bytes > 0
        };
        if l.level != i as u32
            || l.vertices != vertices
            || !fixed_bytes
            || !meta_ok
            || l.chunks != grid.chunk_count() as u64
            || l.brick_cells != grid.brick_cells
        {
            return Err(bad(format!("level {i} does not match the layout")));
        }
        levels.push(LevelInfo {
            level: i as u32,
            vertices: vertices as usize,
            bytes: l.bytes,
            meta_bytes: l.meta_bytes,
            chunks: grid.chunk_count(),
        });
    }

    let mut diamond_encoding: Option<String> = None;
    let mut level_sections: Vec<Option<usize>> = vec![None; finest as usize + 1];
    let mut meta_sections: Vec<Option<usize>> = vec![None; finest as usize + 1];
    let mut sections = Vec::with_capacity(h.sections.len());
    for (si, (s, chunks)) in h.sections.into_iter().zip(tables).enumerate() {
        s.offset
            .checked_add(s.length)
            .filter(|&e| e <= h.file_size && s.offset >= header_bytes)
            .ok_or_else(|| bad(format!("section {si} lies outside the file")))?;
        let section = Section {
            kind: s.kind,
            level: s.level,
            optional: s.optional,
            encoding: s.encoding,
            offset: s.offset,
            length: s.length,
            crc32: s.crc32,
            chunks,
        };
        if !section.is_known() {
            if section.optional {
                sections.push(section);
                continue;
            }
            return Err(Error::format(
                path,
                format!(
                    "the store needs a section of kind {:?} that this tetralod does not know; use a newer tetralod",
                    section.kind
                ),
            ));
        }
        let part = if section.kind == KIND_DIAMONDS {
            Part::Diamonds
        } else {
            Part::Coefficients
        };
        // Level 0 is the coarsest section and has no diamonds.
        let level = section
            .level
            .filter(|&l| l <= finest && ((l == 0) == (section.kind == KIND_COARSEST)))
            .ok_or_else(|| {
                bad(format!(
                    "section {si} of kind {:?} has level {:?}",
                    section.kind, section.level
                ))
            })?;
        let (what, encodings, slot, want_length) = match part {
            Part::Coefficients => (
                format!("level {level}"),
                &[h.coefficient_encoding.as_str()][..],
                &mut level_sections[level as usize],
                levels[level as usize].bytes,
            ),
            Part::Diamonds => (
                format!("the diamond metadata of level {level}"),
                &codec::DIAMOND_ENCODINGS[..],
                &mut meta_sections[level as usize],
                levels[level as usize].meta_bytes,
            ),
        };
        if !encodings.contains(&section.encoding.as_str()) {
            return Err(Error::format(
                path,
                format!(
                    "{what} uses encoding {:?}, which this tetralod does not support (supports {encodings:?})",
                    section.encoding
                ),
            ));
        }
        let vertex_bytes = codec::fixed_vertex_bytes(&section.encoding);
        if part == Part::Diamonds {
            match &diamond_encoding {
                None => diamond_encoding = Some(section.encoding.clone()),
                Some(e) if *e != section.encoding => {
                    return Err(bad(format!(
                        "{what} uses encoding {:?}, other levels {e:?}",
                        section.encoding
                    )))
                }
                Some(_) => {}
            }
        }
        if slot.is_some() {
            return Err(bad(format!("{what} is stored twice")));
        }
        *slot = Some(sections.len());
        // The chunk table must follow the layout exactly.
        let grid = LevelGrid::new(&lattice, level);
        if section.chunks.len() != grid.chunk_count() || section.length != want_length {
            return Err(bad(format!(
                "the chunk table of {what} does not match the layout"
            )));
        }
        // Version 4 leaves the vertex counts to the layout.
        let infos = level_chunks(&lattice, level);
        let mut section = section;
        if version >= 4 {
            for (c, info) in section.chunks.iter_mut().zip(&infos) {
                c.vertices = info.vertex_count;
            }
        }
        for (ci, (c, info)) in section.chunks.iter().zip(&infos).enumerate() {
            if c.vertices != info.vertex_count
                || vertex_bytes.is_some_and(|b| c.length != b * info.vertex_count as u64)
            {
                return Err(bad(format!(
                    "{} does not match the layout",
                    part.chunk_name(level, ci)
                )));
            }
        }
        sections.push(section);
    }
    let level_sections = level_sections
        .into_iter()
        .enumerate()
        .map(|(l, s)| s.ok_or_else(|| bad(format!("level {l} is missing"))))
        .collect::<Result<Vec<usize>>>()?;
    if let Some(l) = (1..=finest as usize).find(|&l| meta_sections[l].is_none()) {
        return Err(bad(format!("the diamond metadata of level {l} is missing")));
    }
    let q = h
        .diamond_quantization
        .ok_or_else(|| bad("the diamond quantization is missing".into()))?;
    let diamond_quantization = Quantization {
        range_base: q.range_base.0,
        range_step: q.range_step.0,
        error_min: q.error_min.0,
        open_below: q.open_below,
        open_above: q.open_above,
    };
    if !diamond_quantization.is_valid() {
        return Err(bad(format!(
            "invalid diamond quantization {diamond_quantization:?}"
        )));
    }

    let f32_of = |v: F64| v.0 as f32;
    Ok(StoreHeader {
        version,
        dims: h.dims,
        padded: h.padded,
        octaves: h.octaves,
        spacing: h.spacing.map(|v| v.0),
        origin: h.origin.map(|v| v.0),
        sample_type,
        value_range: (f32_of(h.value_range[0]), f32_of(h.value_range[1])),
        coefficient_encoding: h.coefficient_encoding,
        transform,
        diamond_encoding: diamond_encoding.unwrap_or_else(|| codec::Q5.to_string()),
        diamond_quantization,
        levels,
        sections,
        header_bytes,
        file_size: h.file_size,
        level_sections,
        meta_sections,
    })
}
