//! The diamond metadata of one chunk as the store keeps it: byte planes of
//! its 5-byte records, decompressed but not interleaved. The format's reader
//! hands it out, the chunk cache holds it and the adaptive engine looks up
//! single records in it.

use super::codec;
use crate::diamond::bounds::META_CODE_BYTES;

/// The metadata codes of a chunk's vertices as the store keeps them, in
/// byte planes: byte `b` of record `i` (error, lo, hi as in
/// [`crate::diamond::bounds::DiamondMeta::code_bytes`]) at `b·n + i`. Kept as
/// decompressed: a frame looks up a few records of each chunk it reads, and
/// interleaving every record first (then copying them twice more) made
/// reading metadata chunks a quarter of a first frame from disk.
#[derive(Clone, Debug, PartialEq)]
pub struct MetaPlanes {
    planes: Vec<u8>,
    n: usize,
}

impl MetaPlanes {
    /// Planes of `planes.len() / 5` records (the length must be a multiple
    /// of 5).
    pub fn from_planes(planes: Vec<u8>) -> Self {
        assert!(planes.len().is_multiple_of(META_CODE_BYTES));
        let n = planes.len() / META_CODE_BYTES;
        MetaPlanes { planes, n }
    }

    /// The planes of interleaved `records` (what a raw `"q5"` chunk holds).
    pub fn from_records(records: &[[u8; META_CODE_BYTES]]) -> Self {
        MetaPlanes {
            planes: codec::meta_planes_of(records),
            n: records.len(),
        }
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the chunk has no records.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Record `i`, if the chunk has one.
    #[inline]
    pub fn get(&self, i: usize) -> Option<[u8; META_CODE_BYTES]> {
        (i < self.n).then(|| std::array::from_fn(|b| self.planes[b * self.n + i]))
    }

    /// Every record, in order.
    pub fn records(&self) -> Vec<[u8; META_CODE_BYTES]> {
        (0..self.n)
            .map(|i| self.get(i).expect("in range"))
            .collect()
    }

    /// Bytes held in memory (the chunk's weight in the cache).
    pub fn bytes(&self) -> usize {
        self.planes.len()
    }
}
