//! The progressive store `.tlod` (DESIGN §7): an encoded volume on disk,
//! coarsest level first, each level's coefficients together followed by its
//! per-diamond refinement metadata, and inside a level in chunks of nearby
//! vertices, every chunk checksummed.
//!
//! - [`layout`]: the order of vertices (levels, Morton-ordered bricks,
//!   sub-lattices) and the arithmetic that locates a vertex's chunk.
//! - [`format`](mod@format): the file format (magic, version, JSON header with the
//!   section and chunk tables, payload), writing and reading.
//! - [`codec`]: the bytes of one chunk (raw, or byte planes + zstd).
//! - [`meta_planes`]: a diamonds chunk as decoded (byte planes of its
//!   records), what the reader hands out and the cache keeps.
//! - [`chunk_cache`]: a bounded cache of decoded chunks, for refining from
//!   disk ([`crate::store::disk_volume`]).

pub mod atomic_write;
pub mod disk_volume;
pub mod streaming;

pub mod chunk_cache;
pub mod codec;
pub mod format;
pub mod layout;
pub mod meta_planes;

pub use format::{
    encode_store, is_store, read_header, read_prefix, read_store, read_store_with_meta,
    write_store, write_store_with, ChunkEntry, LevelInfo, Section, StoreBytes, StoreHeader,
    StoreOptions, StoreReader, StoreSummary, FORMAT_VERSION, MAGIC, MIN_SUPPORTED_VERSION,
};
pub use layout::{chunk_of_vertex, chunk_vertices, level_chunks, locate_vertex, ChunkInfo};
