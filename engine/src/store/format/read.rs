//! Reading a store: [`StoreReader`] opens a file and validates its header
//! (the fixed prefix, the header JSON and, from version 4, the binary chunk
//! index), then reads whole levels in one span or single chunks on demand,
//! every chunk checksum verified before it is decoded.

use super::header::{ChunkEntry, HeaderJson, Section, StoreHeader};
use super::validate::{
    check_version, corrupted_header, indexed_chunk_tables, json_chunk_tables, validate,
};
use super::{Part, FORMAT_VERSION, MAGIC, MIN_SUPPORTED_VERSION, PREFIX_LEN};
use crate::diamond::bounds::{DiamondMeta, META_CODE_BYTES, NO_DIAMOND};
use crate::error::{Error, Result};
use crate::store::codec;
use crate::store::layout::{level_chunks, LevelGrid};
use crate::store::meta_planes::MetaPlanes;
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use rayon::prelude::*;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, AtomicU8, Ordering};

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
        let mut file = crate::regular_file::open(path)?;
        let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let header = read_and_validate_header(path, &mut file, file_len)?;
        Ok(StoreReader {
            path: path.to_path_buf(),
            file,
            file_len,
            header,
        })
    }

    /// The validated header.
    pub fn header(&self) -> &StoreHeader {
        &self.header
    }

    /// The path the store was opened from.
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

    /// Reads levels `0 ..= max_level` (their diamond metadata decoded when
    /// `decode_meta`, else only verified) in one read of their span.
    fn load(
        &self,
        max_level: u32,
        decode_meta: bool,
    ) -> Result<(EncodedVolume, Option<DiamondMeta>)> {
        let header = &self.header;
        let lattice = header.lattice();
        let parts = header.parts(max_level);
        self.check_within_file(&parts)?;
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
        let span = Span {
            bytes: read_span(&self.file, &self.path, start, end - start)?,
            start,
        };

        // The arrays are made on both threads (most of their cost is the
        // first touch of their pages).
        let coefficients: Vec<AtomicU32> = (0..lattice.padded_len())
            .into_par_iter()
            .map(|_| AtomicU32::new(0))
            .collect();
        let meta: Option<Vec<[AtomicU8; META_CODE_BYTES]>> = decode_meta.then(|| {
            (0..lattice.padded_len())
                .into_par_iter()
                .map(|_| NO_DIAMOND.map(AtomicU8::new))
                .collect()
        });
        let target = Decoded {
            lattice: &lattice,
            coefficients: &coefficients,
            meta: meta.as_deref(),
        };
        self.decode_sections(&target, &span, &parts)?;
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

    /// Fails unless every chunk of `parts` lies inside the file.
    fn check_within_file(&self, parts: &[(u32, Part, &Section)]) -> Result<()> {
        for &(level, part, section) in parts {
            for (ci, c) in section.chunks.iter().enumerate() {
                if c.offset + c.length > self.file_len {
                    return Err(self.truncated_chunk(part, level, ci, c));
                }
            }
        }
        Ok(())
    }

    /// Verifies the checksum of every chunk of `sections` (each a level's
    /// part) in `span` and decodes it into `target` (diamond metadata only
    /// when `target` has room for it), the chunks of every section in one
    /// parallel pass (a coarse level has a chunk or two); the first failing
    /// chunk's error, in section and chunk order.
    fn decode_sections(
        &self,
        target: &Decoded,
        span: &Span,
        sections: &[(u32, Part, Section)],
    ) -> Result<()> {
        let lattice = target.lattice;
        // Per section its grid and chunk layout; then every (section,
        // chunk) pair in order.
        let layouts: Vec<(LevelGrid, Vec<_>)> = sections
            .iter()
            .map(|(level, _, _)| {
                (
                    LevelGrid::new(lattice, *level),
                    level_chunks(lattice, *level),
                )
            })
            .collect();
        let chunks: Vec<(usize, usize)> = (sections.iter().zip(&layouts).enumerate())
            .flat_map(|(s, ((_, _, section), (_, infos)))| {
                (0..section.chunks.len().min(infos.len())).map(move |ci| (s, ci))
            })
            .collect();
        let results: Vec<Result<()>> = chunks
            .par_iter()
            .map(|&(s, ci)| {
                let (level, part, section) = (sections[s].0, sections[s].1, &sections[s].2);
                let (grid, infos) = &layouts[s];
                let info = &infos[ci];
                let entry = &section.chunks[ci];
                let from = (entry.offset - span.start) as usize;
                let bytes = &span.bytes[from..from + entry.length as usize];
                if crc32fast::hash(bytes) != entry.crc32 {
                    return Err(self.checksum_error(part, level, ci));
                }
                let undecodable = |m| self.undecodable(part, level, ci, m);
                match (part, target.meta) {
                    (Part::Coefficients, _) => {
                        let values =
                            codec::decode_coefficients(&section.encoding, bytes, entry.vertices)
                                .map_err(undecodable)?;
                        let mut values = values.into_iter();
                        grid.for_each_index(lattice, info.brick, |i| {
                            let v = values.next().expect("the chunk decoded to its vertices");
                            target.coefficients[i].store(v.to_bits(), Ordering::Relaxed);
                        });
                    }
                    (Part::Diamonds, Some(meta)) => {
                        let records = codec::decode_meta(&section.encoding, bytes, entry.vertices)
                            .map_err(undecodable)?;
                        let mut records = records.iter();
                        grid.for_each_index(lattice, info.brick, |i| {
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
        Ok(())
    }
}

/// The bytes of a read span of the file, and where it starts.
struct Span {
    bytes: Vec<u8>,
    start: u64,
}

/// Where `StoreReader::load` decodes to: the coefficients as f32 bits and,
/// when asked for, the metadata code bytes, both per padded vertex.
struct Decoded<'a> {
    lattice: &'a Lattice,
    coefficients: &'a [AtomicU32],
    meta: Option<&'a [[AtomicU8; META_CODE_BYTES]]>,
}

/// Reads `length` bytes at `offset` without moving a shared cursor, so that
/// several threads can read chunks of one open store at once.
fn read_span(file: &File, path: &Path, offset: u64, length: u64) -> Result<Vec<u8>> {
    // In pieces on both threads: the copy out of the page cache (and the
    // first touch of the buffer) is the cost of a read.
    const PIECE: usize = 4 << 20;
    let mut buf = vec![0u8; length as usize];
    let read =
        |(k, piece): (usize, &mut [u8])| read_exact_at(file, piece, offset + (k * PIECE) as u64);
    buf.par_chunks_mut(PIECE)
        .enumerate()
        .try_for_each(read)
        .map_err(|e| {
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

/// Reads the header of the store open as `file` (positioned at its start,
/// `file_len` bytes long) and validates it.
fn read_and_validate_header(path: &Path, file: &mut File, file_len: u64) -> Result<StoreHeader> {
    let (version, json_len) = read_fixed_prefix(path, file, file_len)?;
    let json_end = PREFIX_LEN + json_len + 4;
    let mut h: HeaderJson = read_header_json(path, file, file_len, json_len)?;
    if version < 4 {
        let tables = json_chunk_tables(path, &mut h)?;
        return validate(path, h, version, json_end, tables);
    }
    // Versions 4 and later: the binary chunk index follows the header.
    let (header_bytes, entries) = read_chunk_index(path, file, file_len, &h, json_end)?;
    let tables = indexed_chunk_tables(path, &h, &entries)?;
    validate(path, h, version, header_bytes, tables)
}

/// The format version and the header JSON's length, from the first
/// [`PREFIX_LEN`] bytes (magic, version, length); refuses a file that is no
/// store, is too short or has a version this tetralod does not read.
fn read_fixed_prefix(path: &Path, file: &mut File, file_len: u64) -> Result<(u32, u64)> {
    let fmt = |msg: String| Error::format(path, msg);
    let mut prefix = [0u8; PREFIX_LEN as usize];
    let have = (file_len.min(PREFIX_LEN)) as usize;
    file.read_exact(&mut prefix[..have])
        .map_err(|e| Error::io(path, e))?;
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
    let json_len = u32::from_le_bytes(prefix[12..16].try_into().unwrap()) as u64;
    if let Err(unsupported) = check_version(path, version) {
        return Err(damaged_version(path, file, file_len, version, json_len).unwrap_or(unsupported));
    }
    Ok((version, json_len))
}

/// The error of a prefix whose `version` this tetralod does not read but
/// whose intact header JSON (checksum verified) names a version it does:
/// the prefix is damaged, not from a newer tetralod. `None` otherwise.
fn damaged_version(
    path: &Path,
    file: &mut File,
    file_len: u64,
    version: u32,
    json_len: u64,
) -> Option<Error> {
    let json = read_header_json::<serde_json::Value>(path, file, file_len, json_len).ok()?;
    let stated = json.get("version")?.as_u64()?;
    let readable = (MIN_SUPPORTED_VERSION as u64..=FORMAT_VERSION as u64).contains(&stated);
    (readable && stated != version as u64).then(|| {
        Error::format(
            path,
            format!(
                "corrupted: format version {version} in the prefix, but the header (its \
                 checksum intact) says {stated}: the file is damaged"
            ),
        )
    })
}

/// The header JSON of `json_len` bytes after the prefix, checksum verified
/// and parsed.
fn read_header_json<H: serde::de::DeserializeOwned>(
    path: &Path,
    file: &mut File,
    file_len: u64,
    json_len: u64,
) -> Result<H> {
    let fmt = |msg: String| Error::format(path, msg);
    let json_end = PREFIX_LEN + json_len + 4;
    if json_end > file_len {
        return Err(fmt(format!(
            "truncated: the header needs {json_end} bytes but the file has {file_len}"
        )));
    }
    let mut json = vec![0u8; json_len as usize + 4];
    file.read_exact(&mut json).map_err(|e| Error::io(path, e))?;
    let stored_crc = u32::from_le_bytes(json[json_len as usize..].try_into().unwrap());
    json.truncate(json_len as usize);
    if crc32fast::hash(&json) != stored_crc {
        return Err(fmt("corrupted: header checksum mismatch".into()));
    }
    serde_json::from_slice(&json).map_err(|e| fmt(format!("corrupted header: {e}")))
}

/// The bytes before the payload and the entries `(length, crc32)` of the
/// binary chunk index (versions 4 and later), which starts at `json_end`; its checksum
/// verified.
fn read_chunk_index(
    path: &Path,
    file: &mut File,
    file_len: u64,
    h: &HeaderJson,
    json_end: u64,
) -> Result<(u64, Vec<(u64, u32)>)> {
    let fmt = |msg: String| Error::format(path, msg);
    let bad = |msg: String| corrupted_header(path, msg);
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
    file.read_exact(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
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
    Ok((header_bytes, entries))
}

/// Whether `path` names a store: a `.tlod` name, or a regular file that
/// starts as a store does (a FIFO or device is not opened to look).
pub fn is_store(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("tlod"))
        || crate::regular_file::open(path)
            .ok()
            .and_then(|mut f| {
                let mut magic = [0u8; 4];
                f.read_exact(&mut magic).ok().map(|_| magic == MAGIC[..4])
            })
            .unwrap_or(false)
}
