//! The last step of a compressed streamed encode: the raw payload (every
//! chunk at the fixed offset the layout gives it, which is what lets the
//! sweeps write chunks in any order) is re-encoded chunk by chunk, in store
//! order, into a packed payload of compressed chunks.
//!
//! Chunks are read in batches of two per thread (chunks are bricks of
//! 4096 to 32768 vertices, so a batch is a few hundred kilobytes whatever
//! the volume: the working set does not grow with the depth;
//! at most a quarter of the memory budget, since re-encoding a chunk holds
//! about three more copies of it), compressed in parallel, each raw buffer
//! dropped as soon as it is packed, and appended in order, so the packed
//! bytes are exactly the chunks [`crate::store::write_store_with`] makes in
//! memory.

use crate::error::{Error, Result};
use crate::store::codec;
use crate::store::format::{ChunkSummary, Part, SectionSummary};
use rayon::prelude::*;
use std::fs::File;
use std::io::Write;
use std::path::Path;

/// What the packed payload needs to know about the raw one.
pub(crate) struct RawPayload<'a> {
    pub file: &'a File,
    pub path: &'a Path,
    /// Per section (store order), the offset of each raw chunk.
    pub offsets: &'a [Vec<u64>],
}

/// Re-encodes every raw chunk of `sections` into `out` (created at
/// `out_path`) with the given encodings; returns the packed sections and
/// the packed payload's length.
pub(crate) fn pack_payload(
    raw: &RawPayload,
    sections: &[SectionSummary],
    encodings: (&'static str, &'static str),
    zstd_level: i32,
    out_path: &Path,
    budget: usize,
) -> Result<(File, Vec<SectionSummary>, u64)> {
    let mut out = File::options()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(out_path)
        .map_err(|e| Error::io(out_path, e))?;
    let batch_budget = (budget / 4).max(1) as u64;
    let batch_chunks = 2 * rayon::current_num_threads().max(1);
    let mut packed_sections = Vec::with_capacity(sections.len());
    let mut total = 0u64;
    for (s, section) in sections.iter().enumerate() {
        let (raw_encoding, encoding) = match section.part {
            Part::Coefficients => (codec::F32LE, encodings.0),
            Part::Diamonds => (codec::Q5, encodings.1),
        };
        let mut chunks = Vec::with_capacity(section.chunks.len());
        let mut start = 0;
        while start < section.chunks.len() {
            // A batch of chunks whose raw bytes fit the budget (at least one).
            let mut end = start;
            let mut bytes = 0u64;
            while end < section.chunks.len()
                && (end == start
                    || (end - start < batch_chunks
                        && bytes + section.chunks[end].length <= batch_budget))
            {
                bytes += section.chunks[end].length;
                end += 1;
            }
            let raws = (start..end)
                .map(|c| {
                    let length = section.chunks[c].length;
                    let mut buf = vec![0u8; length as usize];
                    crate::store::format::read_exact_at(raw.file, &mut buf, raw.offsets[s][c])
                        .map_err(|e| Error::io(raw.path, e))?;
                    Ok(buf)
                })
                .collect::<Result<Vec<Vec<u8>>>>()?;
            let packed: Vec<Vec<u8>> = raws
                .into_par_iter()
                .zip(&section.chunks[start..end])
                .map(|(bytes, c)| {
                    recode(
                        section.part,
                        raw_encoding,
                        encoding,
                        &bytes,
                        c.vertices,
                        zstd_level,
                    )
                })
                .collect();
            for (bytes, c) in packed.iter().zip(&section.chunks[start..end]) {
                out.write_all(bytes).map_err(|e| Error::io(out_path, e))?;
                total += bytes.len() as u64;
                chunks.push(ChunkSummary {
                    length: bytes.len() as u64,
                    crc: crc32fast::hash(bytes),
                    vertices: c.vertices,
                });
            }
            start = end;
        }
        packed_sections.push(SectionSummary {
            level: section.level,
            part: section.part,
            chunks,
        });
    }
    out.flush().map_err(|e| Error::io(out_path, e))?;
    Ok((out, packed_sections, total))
}

/// One raw chunk in the target encoding.
fn recode(
    part: Part,
    raw_encoding: &str,
    encoding: &str,
    bytes: &[u8],
    vertices: usize,
    zstd_level: i32,
) -> Vec<u8> {
    const WRITTEN: &str = "the streamed encoder wrote this raw chunk itself";
    match part {
        Part::Coefficients => {
            let values = codec::decode_coefficients(raw_encoding, bytes, vertices).expect(WRITTEN);
            codec::encode_coefficients(encoding, &values, zstd_level)
        }
        Part::Diamonds => {
            let records = codec::decode_meta(raw_encoding, bytes, vertices).expect(WRITTEN);
            codec::encode_meta(encoding, &records, zstd_level)
        }
    }
}
