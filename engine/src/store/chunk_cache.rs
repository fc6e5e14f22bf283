//! A bounded, thread-safe cache of decoded store chunks, for refining from
//! disk without loading the store.
//!
//! # Key
//!
//! A chunk is identified by its part (coefficients or diamond metadata), its
//! level and its index within the level ([`ChunkKey`]): that is the unit the
//! store checksums and reads ([`StoreReader::read_chunk`],
//! [`StoreReader::read_meta_chunk`]), so a cached chunk is exactly one
//! verified read, and [`locate_vertex`](super::layout::locate_vertex) maps a
//! vertex to its key with arithmetic only (no index to keep in memory).
//!
//! # Eviction
//!
//! The limit is on the decoded bytes held (a coefficient chunk of `n`
//! vertices holds `4n` bytes, a metadata chunk `5n`), so a chunk's weight is
//! what it costs in memory. Chunks are spread over [`SHARDS`] shards by a
//! hash of the key, each behind its own lock, so rayon workers looking up
//! different chunks rarely wait for each other. Each shard runs CLOCK
//! (second chance): a hit sets the chunk's reference bit, eviction sweeps
//! the shard's slots clearing bits until it finds a chunk not used since
//! the last sweep. That approximates LRU at the cost of one bit, and a hit
//! never reorders anything. The byte budget is global (one atomic counter):
//! an insertion first reserves its bytes, evicting from the shards in
//! round-robin order until they fit, so the cache never holds more than its
//! limit, even while threads insert at once. A chunk larger than the whole
//! limit is handed back without being kept.
//!
//! A miss reads outside every lock; two threads missing the same chunk at
//! once both read it and the second insertion keeps the first copy.
//!
//! Chunks are handed out as `Arc`s: an evicted chunk a caller still holds
//! stays valid for that caller (the limit bounds what the cache holds).

#[cfg(doc)]
use super::format::StoreReader;
use super::meta_planes::MetaPlanes;
use crate::error::Result;
use hashbrown::HashMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

/// Number of independently locked shards.
pub const SHARDS: usize = 16;

/// Which section of a level a chunk belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ChunkPart {
    /// The level's coefficients (`"coarsest"` or `"details"`).
    Coefficients,
    /// The level's diamond metadata (`"diamonds"`, levels `ℓ ≥ 1`).
    Diamonds,
}

/// One chunk of one section of a store.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ChunkKey {
    /// Coefficients or diamond metadata.
    pub part: ChunkPart,
    /// The level the chunk belongs to.
    pub level: u32,
    /// Index of the chunk within its level (store order).
    pub chunk: u32,
}

impl ChunkKey {
    /// The key of coefficient chunk `chunk` of `level`.
    pub fn coefficients(level: u32, chunk: usize) -> Self {
        ChunkKey {
            part: ChunkPart::Coefficients,
            level,
            chunk: chunk as u32,
        }
    }

    /// The key of diamond-metadata chunk `chunk` of `level`.
    pub fn diamonds(level: u32, chunk: usize) -> Self {
        ChunkKey {
            part: ChunkPart::Diamonds,
            level,
            chunk: chunk as u32,
        }
    }

    /// The shard of the key: a multiplicative hash, so neighbouring chunks
    /// of one level land in different shards.
    fn shard(&self) -> usize {
        let h = (self.chunk as u64)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add((self.level as u64) << 1 | (self.part == ChunkPart::Diamonds) as u64)
            .wrapping_mul(0xBF58_476D_1CE4_E5B9);
        (h >> 59) as usize % SHARDS
    }
}

/// The decoded contents of one chunk, in store order.
#[derive(Clone, Debug, PartialEq)]
pub enum ChunkData {
    /// Per vertex the coefficient, as f32.
    Coefficients(Vec<f32>),
    /// Per vertex the metadata code bytes.
    Diamonds(MetaPlanes),
}

impl ChunkData {
    /// The bytes the chunk holds in memory (its weight in the cache).
    pub fn bytes(&self) -> usize {
        match self {
            ChunkData::Coefficients(v) => std::mem::size_of_val(v.as_slice()),
            ChunkData::Diamonds(m) => m.bytes(),
        }
    }

    /// The coefficients, if this is a coefficient chunk.
    pub fn coefficients(&self) -> Option<&[f32]> {
        match self {
            ChunkData::Coefficients(v) => Some(v),
            ChunkData::Diamonds(_) => None,
        }
    }

    /// The metadata planes, if this is a diamond chunk.
    pub fn diamonds(&self) -> Option<&MetaPlanes> {
        match self {
            ChunkData::Diamonds(v) => Some(v),
            ChunkData::Coefficients(_) => None,
        }
    }
}

/// The cache's counters (monotone except the resident figures).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct CacheStats {
    /// Lookups that found the chunk resident.
    pub hits: u64,
    /// Lookups that did not.
    pub misses: u64,
    /// Chunks read from the store (misses that loaded).
    pub chunks_read: u64,
    /// Time spent reading and decoding them, all threads together.
    pub load_nanos: u64,
    /// Decoded bytes of the chunks read.
    pub bytes_read: u64,
    /// Chunks evicted to stay within the limit.
    pub evictions: u64,
    /// Chunks resident now.
    pub resident_chunks: usize,
    /// Decoded bytes resident now.
    pub resident_bytes: usize,
    /// Largest `resident_bytes` ever reached.
    pub peak_bytes: usize,
    /// The cache's limit on resident decoded bytes.
    pub limit_bytes: usize,
}

struct Slot {
    key: ChunkKey,
    data: Arc<ChunkData>,
    referenced: bool,
}

#[derive(Default)]
struct Shard {
    index: HashMap<ChunkKey, usize>,
    slots: Vec<Option<Slot>>,
    free: Vec<usize>,
    hand: usize,
}

impl Shard {
    /// CLOCK: the first slot past the hand whose reference bit is clear,
    /// clearing the bits it passes; removes it and returns its bytes.
    fn evict_one(&mut self) -> Option<usize> {
        if self.index.is_empty() {
            return None;
        }
        let n = self.slots.len();
        // Two sweeps clear every bit once, so a victim is always found.
        for _ in 0..2 * n + 1 {
            let i = self.hand % n;
            self.hand = (i + 1) % n;
            if let Some(slot) = &mut self.slots[i] {
                if slot.referenced {
                    slot.referenced = false;
                } else {
                    let slot = self.slots[i].take().expect("checked above");
                    self.index.remove(&slot.key);
                    self.free.push(i);
                    return Some(slot.data.bytes());
                }
            }
        }
        None
    }

    fn insert(&mut self, key: ChunkKey, data: Arc<ChunkData>) {
        let slot = Some(Slot {
            key,
            data,
            referenced: true,
        });
        let i = match self.free.pop() {
            Some(i) => {
                self.slots[i] = slot;
                i
            }
            None => {
                self.slots.push(slot);
                self.slots.len() - 1
            }
        };
        self.index.insert(key, i);
    }
}

/// A bounded cache of decoded chunks (see the module docs).
pub struct ChunkCache {
    shards: Vec<Mutex<Shard>>,
    limit: usize,
    resident: AtomicUsize,
    peak: AtomicUsize,
    chunks: AtomicUsize,
    /// The next shard to evict from.
    victim: AtomicUsize,
    hits: AtomicU64,
    misses: AtomicU64,
    chunks_read: AtomicU64,
    load_nanos: AtomicU64,
    bytes_read: AtomicU64,
    evictions: AtomicU64,
}

impl ChunkCache {
    /// An empty cache holding at most `limit_bytes` of decoded chunks.
    pub fn new(limit_bytes: usize) -> Self {
        ChunkCache {
            shards: (0..SHARDS).map(|_| Mutex::new(Shard::default())).collect(),
            limit: limit_bytes,
            resident: AtomicUsize::new(0),
            peak: AtomicUsize::new(0),
            chunks: AtomicUsize::new(0),
            victim: AtomicUsize::new(0),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            chunks_read: AtomicU64::new(0),
            load_nanos: AtomicU64::new(0),
            bytes_read: AtomicU64::new(0),
            evictions: AtomicU64::new(0),
        }
    }

    /// The limit on resident decoded bytes.
    pub fn limit_bytes(&self) -> usize {
        self.limit
    }

    fn shard(&self, i: usize) -> MutexGuard<'_, Shard> {
        // A panic while a shard was locked leaves it consistent (every
        // mutation completes before unlocking), so a poisoned lock is used.
        self.shards[i].lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The chunk if it is resident (a hit marks it recently used).
    pub fn get(&self, key: &ChunkKey) -> Option<Arc<ChunkData>> {
        let mut shard = self.shard(key.shard());
        let &i = shard.index.get(key)?;
        let slot = shard.slots[i].as_mut().expect("indexed slots are full");
        slot.referenced = true;
        self.hits.fetch_add(1, Ordering::Relaxed);
        Some(slot.data.clone())
    }

    /// Whether the chunk is resident (counts nothing, marks nothing).
    pub fn contains(&self, key: &ChunkKey) -> bool {
        self.shard(key.shard()).index.contains_key(key)
    }

    /// The chunk, from the cache or else from `load` (called outside every
    /// lock), which is then kept if it fits the limit. A load error is
    /// returned as is and nothing is kept.
    pub fn get_or_load(
        &self,
        key: &ChunkKey,
        load: impl FnOnce() -> Result<ChunkData>,
    ) -> Result<Arc<ChunkData>> {
        if let Some(data) = self.get(key) {
            return Ok(data);
        }
        self.misses.fetch_add(1, Ordering::Relaxed);
        let t = std::time::Instant::now();
        let data = load()?;
        self.load_nanos
            .fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
        self.chunks_read.fetch_add(1, Ordering::Relaxed);
        self.bytes_read
            .fetch_add(data.bytes() as u64, Ordering::Relaxed);
        Ok(self.insert(*key, data))
    }

    /// Keeps `data` as chunk `key` (evicting others to make room) and
    /// returns the resident copy; if the key is already resident that copy
    /// is kept and returned. A chunk larger than the limit is returned
    /// without being kept.
    pub fn insert(&self, key: ChunkKey, data: ChunkData) -> Arc<ChunkData> {
        if let Some(old) = self.get(&key) {
            return old;
        }
        let bytes = data.bytes();
        let data = Arc::new(data);
        if !self.reserve(bytes) {
            return data;
        }
        let mut shard = self.shard(key.shard());
        if let Some(&i) = shard.index.get(&key) {
            // Another thread inserted it meanwhile.
            let old = shard.slots[i].as_ref().expect("indexed").data.clone();
            drop(shard);
            self.resident.fetch_sub(bytes, Ordering::AcqRel);
            return old;
        }
        shard.insert(key, data.clone());
        self.chunks.fetch_add(1, Ordering::Relaxed);
        data
    }

    /// Reserves `bytes` of the budget, evicting until they fit; false when
    /// they cannot (nothing left to evict).
    fn reserve(&self, bytes: usize) -> bool {
        if bytes > self.limit {
            return false;
        }
        let mut cur = self.resident.load(Ordering::Acquire);
        loop {
            if cur + bytes <= self.limit {
                match self.resident.compare_exchange_weak(
                    cur,
                    cur + bytes,
                    Ordering::AcqRel,
                    Ordering::Acquire,
                ) {
                    Ok(_) => {
                        self.peak.fetch_max(cur + bytes, Ordering::Relaxed);
                        return true;
                    }
                    Err(now) => cur = now,
                }
            } else {
                if !self.evict_one() {
                    // Others hold reservations not inserted yet: wait for
                    // them rather than overshoot.
                    let now = self.resident.load(Ordering::Acquire);
                    if now + bytes > self.limit && self.chunks.load(Ordering::Acquire) == 0 {
                        return false;
                    }
                    std::thread::yield_now();
                }
                cur = self.resident.load(Ordering::Acquire);
            }
        }
    }

    /// Evicts one chunk from the shards in round-robin order; false when
    /// every shard is empty.
    fn evict_one(&self) -> bool {
        for _ in 0..SHARDS {
            let s = self.victim.fetch_add(1, Ordering::Relaxed) % SHARDS;
            let freed = self.shard(s).evict_one();
            if let Some(bytes) = freed {
                self.chunks.fetch_sub(1, Ordering::Relaxed);
                self.resident.fetch_sub(bytes, Ordering::AcqRel);
                self.evictions.fetch_add(1, Ordering::Relaxed);
                return true;
            }
        }
        false
    }

    /// Drops every chunk (the counters are kept).
    pub fn clear(&self) {
        for s in 0..SHARDS {
            let mut shard = self.shard(s);
            let freed: usize = shard.slots.iter().flatten().map(|s| s.data.bytes()).sum();
            let n = shard.index.len();
            *shard = Shard::default();
            drop(shard);
            self.chunks.fetch_sub(n, Ordering::Relaxed);
            self.resident.fetch_sub(freed, Ordering::AcqRel);
        }
    }

    /// A snapshot of the counters.
    pub fn stats(&self) -> CacheStats {
        CacheStats {
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            chunks_read: self.chunks_read.load(Ordering::Relaxed),
            load_nanos: self.load_nanos.load(Ordering::Relaxed),
            bytes_read: self.bytes_read.load(Ordering::Relaxed),
            evictions: self.evictions.load(Ordering::Relaxed),
            resident_chunks: self.chunks.load(Ordering::Relaxed),
            resident_bytes: self.resident.load(Ordering::Relaxed),
            peak_bytes: self.peak.load(Ordering::Relaxed),
            limit_bytes: self.limit,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    fn chunk(n: usize, v: f32) -> ChunkData {
        ChunkData::Coefficients(vec![v; n])
    }

    #[test]
    fn keeps_within_the_limit_and_evicts_the_unused() {
        // Room for 3 chunks of 100 floats.
        let cache = ChunkCache::new(1200);
        for c in 0..3 {
            cache.insert(ChunkKey::coefficients(1, c), chunk(100, c as f32));
        }
        assert_eq!(cache.stats().resident_chunks, 3);
        // One sweep clears the bits of all three; chunk 0 is used again.
        cache.insert(ChunkKey::coefficients(1, 3), chunk(100, 3.0));
        let s = cache.stats();
        assert_eq!((s.resident_chunks, s.resident_bytes), (3, 1200));
        assert_eq!(s.evictions, 1);
        for c in 4..40 {
            cache.insert(ChunkKey::coefficients(2, c), chunk(100, c as f32));
            assert!(cache.stats().resident_bytes <= 1200);
        }
        assert!(cache.stats().peak_bytes <= 1200);
        // The last inserted chunk is resident with its values.
        let last = cache.get(&ChunkKey::coefficients(2, 39)).unwrap();
        assert_eq!(last.coefficients().unwrap()[7], 39.0);
    }

    #[test]
    fn a_recently_used_chunk_survives_a_sweep() {
        // One shard's CLOCK: every key in the same shard.
        let keys: Vec<ChunkKey> = (0..10_000)
            .map(|c| ChunkKey::coefficients(3, c))
            .filter(|k| k.shard() == 0)
            .take(4)
            .collect();
        let cache = ChunkCache::new(3 * 400);
        for k in &keys[..3] {
            cache.insert(*k, chunk(100, 0.0));
        }
        // First insertion beyond the limit: a full sweep clears all bits and
        // evicts keys[0]. Then keys[1] is used, so the next eviction skips it.
        cache.insert(keys[3], chunk(100, 0.0));
        assert!(!cache.contains(&keys[0]));
        assert!(cache.get(&keys[1]).is_some());
        cache.insert(
            ChunkKey::diamonds(9, 0),
            ChunkData::Diamonds(MetaPlanes::from_records(&[[0; 5]; 80])),
        );
        assert!(cache.contains(&keys[1]), "the used chunk was evicted");
    }

    #[test]
    fn oversized_chunks_are_not_kept_and_errors_pass_through() {
        let cache = ChunkCache::new(100);
        let d = cache.insert(ChunkKey::coefficients(0, 0), chunk(1000, 1.0));
        assert_eq!(d.coefficients().unwrap().len(), 1000);
        assert_eq!(cache.stats().resident_chunks, 0);
        let r = cache.get_or_load(&ChunkKey::coefficients(0, 1), || {
            Err(Error::invalid("broken chunk"))
        });
        assert!(r.unwrap_err().to_string().contains("broken chunk"));
        assert_eq!(cache.stats().resident_chunks, 0);
        let mut loads = 0;
        for _ in 0..3 {
            cache
                .get_or_load(&ChunkKey::coefficients(0, 2), || {
                    loads += 1;
                    Ok(chunk(10, 2.0))
                })
                .unwrap();
        }
        assert_eq!(loads, 1);
        let s = cache.stats();
        assert_eq!((s.hits, s.misses, s.chunks_read), (2, 2, 1));
    }

    #[test]
    fn concurrent_inserts_never_exceed_the_limit() {
        use rayon::prelude::*;
        let cache = ChunkCache::new(10 * 400);
        (0..2000usize).into_par_iter().for_each(|i| {
            let key = ChunkKey::coefficients((i % 7) as u32, i % 97);
            let d = cache
                .get_or_load(&key, || Ok(chunk(100, (i % 97) as f32)))
                .unwrap();
            assert_eq!(d.coefficients().unwrap()[0], (i % 97) as f32);
        });
        let s = cache.stats();
        assert!(s.peak_bytes <= 4000, "{s:?}");
        assert_eq!(s.resident_bytes, 400 * s.resident_chunks);
        cache.clear();
        assert_eq!(cache.stats().resident_bytes, 0);
    }
}
