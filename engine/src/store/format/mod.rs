//! The `.tlod` file format, version 5 (DESIGN §7). All integers little endian.
//!
//! ```text
//! offset  size  content
//! 0       8     magic b"TLOD\r\n\x1a\n"
//! 8       4     u32 format version (5)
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
//! Version 5 writes, in this order, one `"coarsest"` section (level 0), then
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
//!   decoded with the header's `diamond_quantization`; raw (`"q5"`), in
//!   byte planes with zstd (`"q5-planes-zstd"`), or in byte planes relative
//!   to the chunk's least lo code with zstd (`"q5-based-planes-zstd"`, what
//!   compressed stores write). Its chunk table has the
//!   same chunks as the level's details.
//! - Every chunk is encoded on its own (random access), and its CRC32 is
//!   over its stored (compressed) bytes, so damage is found before
//!   decompressing; a chunk that still does not decode is refused as
//!   corrupted.
//!   Level 0 has none (its vertices are no diamonds: readers fill in
//!   [`NO_DIAMOND`](crate::diamond::bounds::NO_DIAMOND)); the sphere radii are arithmetic and not stored.
//!
//! Version 4 is version 5 without the `"q5-based-planes-zstd"` encoding,
//! and its integer stores kept the metadata's ranges on the grid of step 1
//! (version 5's integer stores use the least power-of-two step of at most
//! 256 codes: [`crate::diamond::bounds::Quantization`]); a version-5 reader
//! reads it as it is.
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
//!
//! The module's files follow the format's seams:
//!
//! - `header`: the header as a reader sees it ([`StoreHeader`]) and the
//!   JSON schema it is stored as;
//! - `write`: encoding a volume's chunks and assembling the header;
//! - `read`: opening a store and reading its levels or single chunks;
//! - `validate`: version compatibility and the checks that turn a parsed
//!   header into a [`StoreHeader`].

mod header;
mod read;
mod validate;
mod write;

pub use header::{ChunkEntry, LevelInfo, Section, StoreHeader};
pub(crate) use read::read_exact_at;
pub use read::{is_store, read_header, read_prefix, read_store, read_store_with_meta, StoreReader};
pub(crate) use write::{build_header, section_order, ChunkSummary, SectionSummary, VolumeFacts};
pub use write::{
    encode_store, write_store, write_store_with, StoreBytes, StoreOptions, StoreSummary,
};

use super::codec;
use crate::diamond::bounds::META_CODE_BYTES;

/// The first 8 bytes of every store (PNG-style: catches text-mode mangling).
pub const MAGIC: [u8; 8] = *b"TLOD\r\n\x1a\n";
/// The version this tetralod writes.
pub const FORMAT_VERSION: u32 = 5;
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

/// The header's `format` field.
const FORMAT_NAME: &str = "tetralod progressive store";
/// Bytes of magic, version and header length before the header JSON.
const PREFIX_LEN: u64 = 16;
/// The payload starts at a multiple of this many bytes.
const PAYLOAD_ALIGN: u64 = 8;

/// What a known section holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Part {
    /// The level's coefficients (`"coarsest"` or `"details"`).
    Coefficients,
    /// The level's diamond metadata (`"diamonds"`, levels `ℓ ≥ 1`).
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

    /// Bytes of one vertex in a raw section of this part.
    pub(crate) fn vertex_bytes(self) -> u64 {
        match self {
            Part::Coefficients => COEFFICIENT_BYTES,
            Part::Diamonds => DIAMOND_BYTES,
        }
    }
}
