//! Writing a store: each level's chunks encoded (in parallel) in store
//! order, then the header assembled around them ([`build_header`], shared
//! with the streaming encoder, which writes the same bytes from its own
//! payload) and the whole file written atomically.

use super::header::{ChunkIndexJson, HeaderJson, LevelJson, QuantizationJson, SectionJson, F64};
use super::{
    Part, FORMAT_NAME, FORMAT_VERSION, KIND_COARSEST, KIND_DETAILS, KIND_DIAMONDS, LAYOUT, MAGIC,
    PAYLOAD_ALIGN, PREFIX_LEN,
};
use crate::diamond::bounds::{DiamondMeta, Quantization, META_CODE_BYTES};
use crate::error::{Error, Result};
use crate::input::volume::SampleType;
use crate::store::atomic_write::write_atomically;
use crate::store::codec;
use crate::store::layout::{level_chunks, LevelGrid};
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use crate::wavelet::transform::Transform;
use rayon::prelude::*;
use std::io::Write;
use std::path::Path;

/// How a store's chunks are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StoreOptions {
    /// Compress every chunk with zstd (byte planes first, see
    /// [`crate::store::codec`]); otherwise raw fixed-size chunks.
    pub compress: bool,
    /// The zstd level of compressed chunks.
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
            (true, Transform::Integer) => (codec::ZIGZAG_PLANES_ZSTD, codec::Q5_BASED_PLANES_ZSTD),
        }
    }
}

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
    encode_store(path, encoded, meta, options)?.write(path)
}

/// A store encoded in memory (header and chunks), ready to be written:
/// [`encode_store`] and [`StoreBytes::write`] are the two phases of
/// [`write_store_with`] (compression, then the file).
pub struct StoreBytes {
    header: HeaderBytes,
    sections: Vec<SectionBytes>,
}

/// Encodes the chunks of `encoded` and `meta` with `options` (in parallel)
/// and assembles the header; `path` names the store in errors.
pub fn encode_store(
    path: &Path,
    encoded: &EncodedVolume,
    meta: &DiamondMeta,
    options: StoreOptions,
) -> Result<StoreBytes> {
    check_storable(path, encoded, meta)?;
    let (coefficient_encoding, diamond_encoding) = options.encodings(encoded.transform);
    if codec::is_integer(coefficient_encoding) {
        check_integer_coefficients(path, encoded)?;
    }
    let sections = encode_sections(
        encoded,
        meta,
        coefficient_encoding,
        diamond_encoding,
        options,
    );
    let summaries: Vec<SectionSummary> = sections.iter().map(SectionBytes::summary).collect();
    let facts = VolumeFacts {
        lattice: encoded.lattice,
        spacing: encoded.spacing,
        origin: encoded.origin,
        sample_type: encoded.sample_type,
        value_range: encoded.value_range,
        transform: encoded.transform,
        coefficient_encoding,
        diamond_encoding,
    };
    let header = build_header(path, &facts, meta.quantization(), &summaries)?;
    Ok(StoreBytes { header, sections })
}

impl StoreBytes {
    /// What the store holds, as [`write_store`] reports it.
    pub fn summary(&self) -> &StoreSummary {
        &self.header.summary
    }

    /// Writes the store to `path` atomically (a temporary file beside it,
    /// renamed over it once complete).
    pub fn write(self, path: &Path) -> Result<StoreSummary> {
        write_atomically(path, |w| {
            w.write_all(&self.header.prefix)?;
            for s in &self.sections {
                for c in &s.chunks {
                    w.write_all(&c.bytes)?;
                }
            }
            Ok(())
        })?;
        Ok(self.header.summary)
    }
}

/// Fails unless `encoded` has a consistent lattice and `encoded` and `meta`
/// an entry for every padded grid point.
fn check_storable(path: &Path, encoded: &EncodedVolume, meta: &DiamondMeta) -> Result<()> {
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
    Ok(())
}

/// Fails unless every coefficient of `encoded` is an integer an integer
/// encoding can hold.
fn check_integer_coefficients(path: &Path, encoded: &EncodedVolume) -> Result<()> {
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
    Ok(())
}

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

impl SectionBytes {
    /// The section as the header lists it.
    fn summary(&self) -> SectionSummary {
        SectionSummary {
            level: self.level,
            part: self.part,
            chunks: self
                .chunks
                .iter()
                .map(|c| ChunkSummary {
                    length: c.bytes.len() as u64,
                    crc: c.crc,
                    vertices: c.vertices,
                })
                .collect(),
        }
    }
}

/// Every section's chunks, in store order: level 0, then per level its
/// details and its diamond metadata.
fn encode_sections(
    encoded: &EncodedVolume,
    meta: &DiamondMeta,
    coefficient_encoding: &str,
    diamond_encoding: &str,
    options: StoreOptions,
) -> Vec<SectionBytes> {
    let lattice = encoded.lattice;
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
    sections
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

impl SectionSummary {
    /// Stored bytes of the section.
    fn stored_len(&self) -> u64 {
        self.chunks.iter().map(|c| c.length).sum::<u64>()
    }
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
    let finest = facts.lattice.finest_level();
    let mut level_bytes = vec![0u64; finest as usize + 1];
    let mut level_meta_bytes = vec![0u64; finest as usize + 1];
    for s in sections {
        match s.part {
            Part::Coefficients => level_bytes[s.level as usize] = s.stored_len(),
            Part::Diamonds => level_meta_bytes[s.level as usize] = s.stored_len(),
        }
    }
    let payload: u64 = sections.iter().map(SectionSummary::stored_len).sum();
    let index = chunk_index(path, sections)?;
    let plan = HeaderPlan {
        facts,
        quant,
        sections,
        level_bytes: &level_bytes,
        level_meta_bytes: &level_meta_bytes,
        payload,
        index_entries: sections.iter().map(|s| s.chunks.len()).sum::<usize>() as u64,
        index_crc: crc32fast::hash(&index),
    };
    let (base, json) = plan.json_before_payload(PREFIX_LEN + 4 + index.len() as u64);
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

/// The binary chunk index: 8 bytes a chunk (u32 length, u32 crc32), in
/// section order.
fn chunk_index(path: &Path, sections: &[SectionSummary]) -> Result<Vec<u8>> {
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
    Ok(index)
}

/// Everything the header JSON says, but where the payload starts.
struct HeaderPlan<'a> {
    facts: &'a VolumeFacts,
    quant: Quantization,
    sections: &'a [SectionSummary],
    level_bytes: &'a [u64],
    level_meta_bytes: &'a [u64],
    payload: u64,
    index_entries: u64,
    index_crc: u32,
}

impl HeaderPlan<'_> {
    /// The payload start and the header JSON, padded with spaces to end
    /// there after the `fixed` other bytes before the payload. The header
    /// holds absolute offsets, which depend on its own length: the payload
    /// start grows until the header and the index fit before it.
    fn json_before_payload(&self, fixed: u64) -> (u64, Vec<u8>) {
        let to_json = |h: &HeaderJson| serde_json::to_vec(h).expect("header serialises");
        let mut base = 0u64;
        let mut json = to_json(&self.header_json(base));
        while fixed + json.len() as u64 > base {
            base = (fixed + json.len() as u64).next_multiple_of(PAYLOAD_ALIGN);
            json = to_json(&self.header_json(base));
        }
        json.resize((base - fixed) as usize, b' ');
        (base, json)
    }

    /// The header JSON of a store whose payload starts at `base`.
    fn header_json(&self, base: u64) -> HeaderJson {
        let facts = self.facts;
        let lattice = facts.lattice;
        let quant = self.quant;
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
            levels: self.level_table(),
            file_size: base + self.payload,
            sections: self.section_table(base),
            chunk_index: Some(ChunkIndexJson {
                entries: self.index_entries,
                crc32: self.index_crc,
            }),
        }
    }

    /// The `levels` table.
    fn level_table(&self) -> Vec<LevelJson> {
        let lattice = self.facts.lattice;
        (0..=lattice.finest_level())
            .map(|level| LevelJson {
                level,
                vertices: lattice.vertex_count(level) as u64,
                bytes: self.level_bytes[level as usize],
                meta_bytes: self.level_meta_bytes[level as usize],
                chunks: LevelGrid::new(&lattice, level).chunk_count() as u64,
                brick_cells: LevelGrid::new(&lattice, level).brick_cells,
            })
            .collect()
    }

    /// The `sections` table of a payload starting at `base`: each section's
    /// offset, length, checksum (combined from its chunks') and place in
    /// the chunk index.
    fn section_table(&self, base: u64) -> Vec<SectionJson> {
        let facts = self.facts;
        let mut offset = base;
        let mut first = 0u64;
        let mut section_json = Vec::with_capacity(self.sections.len());
        for s in self.sections {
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
        section_json
    }
}
