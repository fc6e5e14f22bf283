//! The chunks each thread keeps at hand beside the shared cache: a small
//! set-associative table (sets of [`WAYS`] chunks, most recent first),
//! indexed by a hash of the volume and key. The decoder and the selection
//! touch a few chunks of each of the store's levels at once; a hit here
//! takes no lock and no reference count, which the threads would contend
//! for in the cache.

use crate::store::chunk_cache::{ChunkData, ChunkKey, ChunkPart};
use std::sync::Arc;

/// Chunks per set.
pub const WAYS: usize = 4;
/// Sets per thread: `SETS · WAYS` chunks kept at most.
pub const SETS: usize = 16;

/// One kept chunk: the volume's id, its key and its data.
type Entry = (u64, ChunkKey, Arc<ChunkData>);

/// A thread's kept chunks.
#[derive(Default)]
pub struct Memo {
    /// `SETS · WAYS` slots (allocated on first use), set by set.
    slots: Vec<Option<Entry>>,
}

impl Memo {
    /// No chunk kept (the table is allocated on first use).
    pub const fn new() -> Self {
        Memo { slots: Vec::new() }
    }

    /// The set of `(volume, key)`: a multiplicative hash, so that the
    /// chunks of neighbouring bricks and of consecutive levels spread.
    #[inline]
    fn set_of(volume: u64, key: &ChunkKey) -> usize {
        let k = (key.chunk as u64) << 32
            | (key.level as u64) << 1
            | (key.part == ChunkPart::Diamonds) as u64;
        let h =
            (k ^ volume.wrapping_mul(0xD6E8_FEB8_6659_FD93)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        (h >> 40) as usize % SETS
    }

    /// The kept chunk `(volume, key)`, which becomes its set's most recent;
    /// `None` when it is not kept.
    #[inline]
    pub fn get(&mut self, volume: u64, key: &ChunkKey) -> Option<&ChunkData> {
        if self.slots.is_empty() {
            return None;
        }
        let s = Self::set_of(volume, key) * WAYS;
        let set = &mut self.slots[s..s + WAYS];
        let i = set
            .iter()
            .position(|e| e.as_ref().is_some_and(|e| e.0 == volume && e.1 == *key))?;
        set[..=i].rotate_right(1);
        set[0].as_ref().map(|e| &*e.2)
    }

    /// Keeps `data` as `(volume, key)`, the most recent of its set (in an
    /// empty slot if it has one, else in place of its least recent chunk).
    pub fn keep(&mut self, volume: u64, key: ChunkKey, data: Arc<ChunkData>) {
        if self.slots.is_empty() {
            self.slots.resize_with(SETS * WAYS, || None);
        }
        let s = Self::set_of(volume, &key) * WAYS;
        let set = &mut self.slots[s..s + WAYS];
        let i = set.iter().position(Option::is_none).unwrap_or(WAYS - 1);
        set[..=i].rotate_right(1);
        set[0] = Some((volume, key, data));
    }

    /// Lets go of every chunk of `volume`.
    pub fn forget(&mut self, volume: u64) {
        for slot in &mut self.slots {
            if slot.as_ref().is_some_and(|e| e.0 == volume) {
                *slot = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk(v: f32) -> Arc<ChunkData> {
        Arc::new(ChunkData::Coefficients(vec![v]))
    }

    fn value(d: &ChunkData) -> f32 {
        d.coefficients().expect("coefficients")[0]
    }

    /// Against a model that keeps, per set, the `WAYS` most recently used
    /// keys: the same keys are found, with the data kept for them, and a
    /// forgotten volume's chunks are gone.
    #[test]
    fn keeps_the_most_recent_chunks_of_each_set() {
        let mut memo = Memo::default();
        let mut model: Vec<Vec<(u64, ChunkKey, f32)>> = vec![Vec::new(); SETS];
        let mut state = 12345u64;
        for step in 0..20_000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let volume = 1 + (state >> 62);
            let level = ((state >> 40) % 4) as u32;
            let index = ((state >> 20) % 3) as usize;
            let key = if state & 1 == 0 {
                ChunkKey::coefficients(level, index)
            } else {
                ChunkKey::diamonds(level, index)
            };
            let set = &mut model[Memo::set_of(volume, &key)];
            let found = set.iter().position(|e| e.0 == volume && e.1 == key);
            let got = memo.get(volume, &key).map(value);
            assert_eq!(got, found.map(|i| set[i].2), "step {step}");
            match found {
                Some(i) => {
                    let e = set.remove(i);
                    set.insert(0, e);
                }
                None => {
                    memo.keep(volume, key, chunk(step as f32));
                    set.insert(0, (volume, key, step as f32));
                    set.truncate(WAYS);
                }
            }
            if step % 97 == 96 {
                memo.forget(2);
                model.iter_mut().for_each(|s| s.retain(|e| e.0 != 2));
            }
        }
    }
}
