//! Where the streamed encoder puts the chunks its sweeps assemble
//! ([`super::gather`]), which complete in brick-layer order, not in store
//! order:
//!
//! - raw chunks go straight to their final offsets in the payload file
//!   (the layout fixes every raw chunk's size in advance);
//! - compressed chunks are encoded as soon as their brick group is
//!   complete (in parallel), appended to a spill file in completion order,
//!   and copied into the store in store order at the very end.
//!
//! A compressed encode therefore never writes the raw payload (9.7 GB at
//! 1024³ against a 0.29 GB store), and the chunks are exactly the ones
//! [`crate::store::write_store_with`] makes in memory: the same raw bytes
//! through the same codec.

use super::planes::create_spill_file;
use crate::error::{Error, Result};
use crate::store::codec;
use crate::store::format::{read_exact_at, ChunkSummary, Part};
use rayon::prelude::*;
use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

/// The raw chunks of one brick group: `(chunk index in store order, raw
/// bytes)`.
pub(crate) type RawChunks = Vec<(usize, Vec<u8>)>;

/// The chunks of every section, in raw or compressed form.
pub(crate) enum ChunkSink {
    Raw {
        file: File,
        path: PathBuf,
        /// Per section (store order), the offset of each raw chunk.
        offsets: Vec<Vec<u64>>,
    },
    Packed {
        file: File,
        path: PathBuf,
        /// Where the next chunk goes in `file`.
        end: u64,
        encodings: (&'static str, &'static str),
        zstd_level: i32,
        /// Per section and chunk, its offset in `file` (the length is in
        /// its summary).
        placed: Vec<Vec<u64>>,
    },
}

impl ChunkSink {
    /// Raw chunks at the fixed `offsets` (per section, per chunk) of a
    /// payload file at `path`.
    pub fn raw(path: PathBuf, offsets: Vec<Vec<u64>>) -> Result<Self> {
        Ok(ChunkSink::Raw {
            file: create_spill_file(&path)?,
            path,
            offsets,
        })
    }

    /// Chunks compressed with `encodings` (coefficients, diamonds) at
    /// `zstd_level`, spilled to `path`; `chunks[s]` is the chunk count of
    /// section `s`.
    pub fn packed(
        path: PathBuf,
        chunks: &[usize],
        encodings: (&'static str, &'static str),
        zstd_level: i32,
    ) -> Result<Self> {
        Ok(ChunkSink::Packed {
            file: create_spill_file(&path)?,
            path,
            end: 0,
            encodings,
            zstd_level,
            placed: chunks.iter().map(|&n| vec![u64::MAX; n]).collect(),
        })
    }

    /// Stores the raw chunks of section `section` (of `part`, `bytes` a
    /// vertex); returns their summaries (of the stored bytes).
    pub fn put(
        &mut self,
        section: usize,
        part: Part,
        bytes: usize,
        chunks: RawChunks,
    ) -> Result<Vec<(usize, ChunkSummary)>> {
        match self {
            ChunkSink::Raw {
                file,
                path,
                offsets,
            } => chunks
                .into_iter()
                .map(|(c, buf)| {
                    file.write_all_at(&buf, offsets[section][c])
                        .map_err(|e| Error::io(path, e))?;
                    Ok((c, summary(&buf, buf.len() / bytes)))
                })
                .collect(),
            ChunkSink::Packed {
                file,
                path,
                end,
                encodings,
                zstd_level,
                placed,
            } => {
                let level = *zstd_level;
                let encoded: Vec<(usize, usize, Vec<u8>)> = chunks
                    .into_par_iter()
                    .map(|(c, raw)| {
                        let vertices = raw.len() / bytes;
                        (c, vertices, recode(part, *encodings, &raw, vertices, level))
                    })
                    .collect();
                encoded
                    .into_iter()
                    .map(|(c, vertices, buf)| {
                        file.write_all_at(&buf, *end)
                            .map_err(|e| Error::io(path, e))?;
                        placed[section][c] = *end;
                        *end += buf.len() as u64;
                        Ok((c, summary(&buf, vertices)))
                    })
                    .collect()
            }
        }
    }

    /// Writes the payload in store order to `out`: the chunks of
    /// `sections` (per section, the summaries in store order). Returns the
    /// bytes written.
    pub fn copy_payload(
        &self,
        sections: &[Vec<ChunkSummary>],
        out: &mut dyn Write,
    ) -> std::io::Result<u64> {
        match self {
            ChunkSink::Raw { file, .. } => {
                let mut file: &File = file;
                file.seek(SeekFrom::Start(0))?;
                let mut reader = std::io::BufReader::with_capacity(1 << 20, file);
                std::io::copy(&mut reader, out)
            }
            ChunkSink::Packed { file, placed, .. } => {
                let mut total = 0u64;
                let mut buf = Vec::new();
                for (chunks, at) in sections.iter().zip(placed) {
                    for (c, &offset) in chunks.iter().zip(at) {
                        buf.resize(c.length as usize, 0);
                        read_exact_at(file, &mut buf, offset)?;
                        out.write_all(&buf)?;
                        total += c.length;
                    }
                }
                Ok(total)
            }
        }
    }

    /// The file the chunks are in, for error messages.
    pub fn path(&self) -> &Path {
        match self {
            ChunkSink::Raw { path, .. } | ChunkSink::Packed { path, .. } => path,
        }
    }
}

fn summary(bytes: &[u8], vertices: usize) -> ChunkSummary {
    ChunkSummary {
        length: bytes.len() as u64,
        crc: crc32fast::hash(bytes),
        vertices,
    }
}

/// One raw chunk in the target encoding.
fn recode(
    part: Part,
    encodings: (&'static str, &'static str),
    bytes: &[u8],
    vertices: usize,
    zstd_level: i32,
) -> Vec<u8> {
    const WRITTEN: &str = "the streamed encoder assembled this raw chunk itself";
    match part {
        Part::Coefficients => {
            let values = codec::decode_coefficients(codec::F32LE, bytes, vertices).expect(WRITTEN);
            codec::encode_coefficients(encodings.0, &values, zstd_level)
        }
        Part::Diamonds => {
            let records = codec::decode_meta(codec::Q5, bytes, vertices).expect(WRITTEN);
            codec::encode_meta(encodings.1, &records, zstd_level)
        }
    }
}
