//! Validation of a parsed header: version compatibility (which format
//! versions are read, and how each version's chunk tables are recovered),
//! then one check per property the layout this tetralod computes fixes —
//! encodings, lattice, levels, every section and its chunk table, the
//! diamond quantization — turning the header JSON into a [`StoreHeader`].
//! The checks run in a fixed order, so a damaged header is always refused
//! with the same message.

use super::header::{ChunkEntry, HeaderJson, LevelInfo, QuantizationJson, Section, SectionJson};
use super::header::{StoreHeader, F64};
use super::{Part, FORMAT_VERSION, KIND_COARSEST, KIND_DIAMONDS, LAYOUT, MIN_SUPPORTED_VERSION};
use crate::diamond::bounds::Quantization;
use crate::error::{Error, Result};
use crate::input::volume::SampleType;
use crate::store::codec;
use crate::store::layout::{level_chunks, LevelGrid};
use crate::wavelet::lattice::Lattice;
use crate::wavelet::transform::Transform;
use std::path::Path;

/// The error of a header that is inconsistent or damaged.
pub(super) fn corrupted_header(path: &Path, msg: String) -> Error {
    Error::format(path, format!("corrupted header: {msg}"))
}

// ---------------------------------------------------------------------------
// Version compatibility

/// Fails unless this tetralod reads format `version`.
pub(super) fn check_version(path: &Path, version: u32) -> Result<()> {
    if !(MIN_SUPPORTED_VERSION..=FORMAT_VERSION).contains(&version) {
        return Err(Error::format(path, unsupported_version(version)));
    }
    Ok(())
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

/// The chunk tables of a version 2 or 3 header (in its JSON; the chunks must
/// tile each section in order and their checksums combine to the
/// section's), taken out of `h`. Vertex counts are checked by [`validate`].
pub(super) fn json_chunk_tables(path: &Path, h: &mut HeaderJson) -> Result<Vec<Vec<ChunkEntry>>> {
    let bad = |msg: String| corrupted_header(path, msg);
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

/// The chunk tables of a header of version 4 or later: each section's entries of the
/// binary index, laid end to end from the section's offset (they must make
/// up its length). The index is covered by its own checksum, so the
/// section checksums (combinations of the chunks') are not recomputed
/// here; every chunk's checksum is verified when it is read. Vertex counts
/// come from the layout, in [`validate`].
pub(super) fn indexed_chunk_tables(
    path: &Path,
    h: &HeaderJson,
    entries: &[(u64, u32)],
) -> Result<Vec<Vec<ChunkEntry>>> {
    let bad = |msg: String| corrupted_header(path, msg);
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

// ---------------------------------------------------------------------------
// The header against the layout

/// Checks a parsed header of a file of format `version` (whose payload may
/// start at `header_bytes`, with the chunk tables `tables` of its sections)
/// against the layout this tetralod computes and turns it into a
/// [`StoreHeader`].
pub(super) fn validate(
    path: &Path,
    mut h: HeaderJson,
    version: u32,
    header_bytes: u64,
    tables: Vec<Vec<ChunkEntry>>,
) -> Result<StoreHeader> {
    check_header_version(path, &h, version)?;
    let sample_type = sample_type(path, &h)?;
    check_coefficient_encoding(path, &h)?;
    let transform = transform(path, &h)?;
    check_integer_encoding(path, &h, transform)?;
    check_layout(path, &h)?;
    check_geometry(path, &h)?;
    let lattice = lattice(path, &h)?;
    let levels = levels(path, &h, &lattice)?;

    let section_json = std::mem::take(&mut h.sections);
    let mut table = SectionTable {
        path,
        lattice: &lattice,
        levels: &levels,
        coefficient_encoding: &h.coefficient_encoding,
        version,
        header_bytes,
        file_size: h.file_size,
        sections: Vec::with_capacity(section_json.len()),
        level_sections: vec![None; lattice.finest_level() as usize + 1],
        meta_sections: vec![None; lattice.finest_level() as usize + 1],
        diamond_encoding: None,
    };
    for (si, (s, chunks)) in section_json.into_iter().zip(tables).enumerate() {
        table.add(si, s, chunks)?;
    }
    let level_sections = table.level_sections()?;
    let SectionTable {
        sections,
        meta_sections,
        diamond_encoding,
        ..
    } = table;
    let diamond_quantization = diamond_quantization(path, h.diamond_quantization.take())?;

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

/// Spacing, origin and value range must mean something: a checksum proves
/// only that the bytes are the ones written, not that a writer was honest.
fn check_geometry(path: &Path, h: &HeaderJson) -> Result<()> {
    let bad = |m: String| Err(Error::format(path, format!("corrupted header: {m}")));
    let spacing = h.spacing.map(|v| v.0);
    if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
        return bad(format!("spacing {spacing:?} must be positive and finite"));
    }
    let origin = h.origin.map(|v| v.0);
    if origin.iter().any(|o| !o.is_finite()) {
        return bad(format!("origin {origin:?} must be finite"));
    }
    let (lo, hi) = (h.value_range[0].0 as f32, h.value_range[1].0 as f32);
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return bad(format!(
            "value range {lo} … {hi} must be finite and ordered"
        ));
    }
    Ok(())
}

/// The JSON's version must be the file's.
fn check_header_version(path: &Path, h: &HeaderJson, version: u32) -> Result<()> {
    if h.version != version {
        return Err(corrupted_header(
            path,
            format!(
                "it says version {} but the file is version {version}",
                h.version
            ),
        ));
    }
    Ok(())
}

/// The sample type the header names.
fn sample_type(path: &Path, h: &HeaderJson) -> Result<SampleType> {
    SampleType::parse(&h.sample_type)
        .ok_or_else(|| corrupted_header(path, format!("unknown sample type {:?}", h.sample_type)))
}

/// The coefficient encoding must be one this tetralod decodes.
fn check_coefficient_encoding(path: &Path, h: &HeaderJson) -> Result<()> {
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
    Ok(())
}

/// The lifting arithmetic the header names (version 2 has none: f32).
fn transform(path: &Path, h: &HeaderJson) -> Result<Transform> {
    match &h.transform {
        None => Ok(Transform::F32),
        Some(t) => Transform::parse(t).ok_or_else(|| {
            Error::format(
                path,
                format!("lifting transform {t:?} is not supported by this tetralod (supports \"f32\", \"integer\")"),
            )
        }),
    }
}

/// An integer coefficient encoding holds only integer-mode coefficients.
fn check_integer_encoding(path: &Path, h: &HeaderJson, transform: Transform) -> Result<()> {
    if codec::is_integer(&h.coefficient_encoding) && transform != Transform::Integer {
        return Err(corrupted_header(
            path,
            format!(
                "integer coefficient encoding {:?} with the {} transform",
                h.coefficient_encoding,
                transform.name()
            ),
        ));
    }
    Ok(())
}

/// The vertex layout must be the one this tetralod computes.
fn check_layout(path: &Path, h: &HeaderJson) -> Result<()> {
    if h.layout != LAYOUT {
        return Err(Error::format(
            path,
            format!(
                "vertex layout {:?} is not supported by this tetralod (supports {LAYOUT:?})",
                h.layout
            ),
        ));
    }
    Ok(())
}

/// The lattice of the header's dims and octaves, whose padding must be the
/// header's.
fn lattice(path: &Path, h: &HeaderJson) -> Result<Lattice> {
    let lattice =
        Lattice::new(h.dims, h.octaves).map_err(|e| corrupted_header(path, e.to_string()))?;
    if h.padded != lattice.padded {
        return Err(corrupted_header(
            path,
            format!(
                "padded dims {:?} do not match dims {:?} with {} octaves (expected {:?})",
                h.padded, h.dims, h.octaves, lattice.padded
            ),
        ));
    }
    Ok(lattice)
}

/// The level table, every level as the layout of `lattice` fixes it.
fn levels(path: &Path, h: &HeaderJson, lattice: &Lattice) -> Result<Vec<LevelInfo>> {
    let bad = |msg: String| corrupted_header(path, msg);
    let finest = lattice.finest_level();
    if h.levels.len() != finest as usize + 1 {
        return Err(bad(format!(
            "{} levels listed, expected {}",
            h.levels.len(),
            finest + 1
        )));
    }
    let coefficient_fixed = codec::fixed_vertex_bytes(&h.coefficient_encoding);
    let mut levels = Vec::with_capacity(h.levels.len());
    for (i, l) in h.levels.iter().enumerate() {
        let grid = LevelGrid::new(lattice, i as u32);
        let vertices = lattice.vertex_count(i as u32) as u64;
        // Fixed-size encodings fix the byte counts; compressed ones are
        // checked against their sections.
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
    Ok(levels)
}

/// The diamond quantization, which must be there and valid.
fn diamond_quantization(path: &Path, q: Option<QuantizationJson>) -> Result<Quantization> {
    let q =
        q.ok_or_else(|| corrupted_header(path, "the diamond quantization is missing".into()))?;
    let quantization = Quantization {
        range_base: q.range_base.0,
        range_step: q.range_step.0,
        error_min: q.error_min.0,
        open_below: q.open_below,
        open_above: q.open_above,
    };
    if !quantization.is_valid() {
        return Err(corrupted_header(
            path,
            format!("invalid diamond quantization {quantization:?}"),
        ));
    }
    Ok(quantization)
}

/// The section table as it is checked, section by section in file order:
/// the sections kept so far, where each level's are, and the diamond
/// encoding every level must share.
struct SectionTable<'a> {
    path: &'a Path,
    lattice: &'a Lattice,
    levels: &'a [LevelInfo],
    coefficient_encoding: &'a str,
    version: u32,
    header_bytes: u64,
    file_size: u64,
    sections: Vec<Section>,
    level_sections: Vec<Option<usize>>,
    meta_sections: Vec<Option<usize>>,
    diamond_encoding: Option<String>,
}

impl SectionTable<'_> {
    fn bad(&self, msg: String) -> Error {
        corrupted_header(self.path, msg)
    }

    /// Checks section `si` (its JSON `s` and chunk table `chunks`) and keeps
    /// it: a known section in its level's slot, an unknown optional one as
    /// it is; an unknown required one is refused.
    fn add(&mut self, si: usize, s: SectionJson, chunks: Vec<ChunkEntry>) -> Result<()> {
        let section = self.in_file(si, s, chunks)?;
        if !section.is_known() {
            return self.add_unknown(section);
        }
        let (part, level) = self.part_and_level(si, &section)?;
        let what = match part {
            Part::Coefficients => format!("level {level}"),
            Part::Diamonds => format!("the diamond metadata of level {level}"),
        };
        self.check_encoding(part, &what, &section)?;
        self.claim_slot(part, level, &what)?;
        let section = self.with_layout_chunks(part, level, &what, section)?;
        self.sections.push(section);
        Ok(())
    }

    /// Section `si` as a [`Section`], which must lie in the payload.
    fn in_file(&self, si: usize, s: SectionJson, chunks: Vec<ChunkEntry>) -> Result<Section> {
        s.offset
            .checked_add(s.length)
            .filter(|&e| e <= self.file_size && s.offset >= self.header_bytes)
            .ok_or_else(|| self.bad(format!("section {si} lies outside the file")))?;
        Ok(Section {
            kind: s.kind,
            level: s.level,
            optional: s.optional,
            encoding: s.encoding,
            offset: s.offset,
            length: s.length,
            crc32: s.crc32,
            chunks,
        })
    }

    /// Keeps a section of a kind this tetralod does not know if it is
    /// optional (a reader skips it), else refuses the store.
    fn add_unknown(&mut self, section: Section) -> Result<()> {
        if section.optional {
            self.sections.push(section);
            return Ok(());
        }
        Err(Error::format(
            self.path,
            format!(
                "the store needs a section of kind {:?} that this tetralod does not know; use a newer tetralod",
                section.kind
            ),
        ))
    }

    /// What a known section holds and its level, which must exist: level 0
    /// is the coarsest section and has no diamonds.
    fn part_and_level(&self, si: usize, section: &Section) -> Result<(Part, u32)> {
        let part = if section.kind == KIND_DIAMONDS {
            Part::Diamonds
        } else {
            Part::Coefficients
        };
        let finest = self.lattice.finest_level();
        let level = section
            .level
            .filter(|&l| l <= finest && ((l == 0) == (section.kind == KIND_COARSEST)))
            .ok_or_else(|| {
                self.bad(format!(
                    "section {si} of kind {:?} has level {:?}",
                    section.kind, section.level
                ))
            })?;
        Ok((part, level))
    }

    /// The section's encoding must be one this tetralod decodes for its
    /// part (coefficients: the header's), and every level's diamond
    /// metadata must share one.
    fn check_encoding(&mut self, part: Part, what: &str, section: &Section) -> Result<()> {
        let encodings = match part {
            Part::Coefficients => &[self.coefficient_encoding][..],
            Part::Diamonds => &codec::DIAMOND_ENCODINGS[..],
        };
        if !encodings.contains(&section.encoding.as_str()) {
            return Err(Error::format(
                self.path,
                format!(
                    "{what} uses encoding {:?}, which this tetralod does not support (supports {encodings:?})",
                    section.encoding
                ),
            ));
        }
        if part == Part::Diamonds {
            match &self.diamond_encoding {
                None => self.diamond_encoding = Some(section.encoding.clone()),
                Some(e) if *e != section.encoding => {
                    return Err(self.bad(format!(
                        "{what} uses encoding {:?}, other levels {e:?}",
                        section.encoding
                    )))
                }
                Some(_) => {}
            }
        }
        Ok(())
    }

    /// Records the next section as `level`'s `part`, which must not be
    /// stored twice.
    fn claim_slot(&mut self, part: Part, level: u32, what: &str) -> Result<()> {
        let next = self.sections.len();
        let slot = match part {
            Part::Coefficients => &mut self.level_sections[level as usize],
            Part::Diamonds => &mut self.meta_sections[level as usize],
        };
        if slot.is_some() {
            return Err(corrupted_header(
                self.path,
                format!("{what} is stored twice"),
            ));
        }
        *slot = Some(next);
        Ok(())
    }

    /// The section with its chunk table checked against the layout: the
    /// chunk count, the section's length (the level table's), every chunk's
    /// vertex count (versions 4 and later leave them to the layout) and, in a
    /// fixed-size encoding, its length.
    fn with_layout_chunks(
        &self,
        part: Part,
        level: u32,
        what: &str,
        mut section: Section,
    ) -> Result<Section> {
        let info = &self.levels[level as usize];
        let want_length = match part {
            Part::Coefficients => info.bytes,
            Part::Diamonds => info.meta_bytes,
        };
        let grid = LevelGrid::new(self.lattice, level);
        if section.chunks.len() != grid.chunk_count() || section.length != want_length {
            return Err(self.bad(format!(
                "the chunk table of {what} does not match the layout"
            )));
        }
        let infos = level_chunks(self.lattice, level);
        if self.version >= 4 {
            for (c, info) in section.chunks.iter_mut().zip(&infos) {
                c.vertices = info.vertex_count;
            }
        }
        let vertex_bytes = codec::fixed_vertex_bytes(&section.encoding);
        for (ci, (c, info)) in section.chunks.iter().zip(&infos).enumerate() {
            if c.vertices != info.vertex_count
                || vertex_bytes.is_some_and(|b| c.length != b * info.vertex_count as u64)
            {
                return Err(self.bad(format!(
                    "{} does not match the layout",
                    part.chunk_name(level, ci)
                )));
            }
        }
        Ok(section)
    }

    /// Where each level's coefficients are; fails if a level's coefficients
    /// or (for `ℓ ≥ 1`) diamond metadata are missing.
    fn level_sections(&self) -> Result<Vec<usize>> {
        let level_sections = self
            .level_sections
            .iter()
            .enumerate()
            .map(|(l, s)| s.ok_or_else(|| self.bad(format!("level {l} is missing"))))
            .collect::<Result<Vec<usize>>>()?;
        let finest = self.lattice.finest_level() as usize;
        if let Some(l) = (1..=finest).find(|&l| self.meta_sections[l].is_none()) {
            return Err(self.bad(format!("the diamond metadata of level {l} is missing")));
        }
        Ok(level_sections)
    }
}
