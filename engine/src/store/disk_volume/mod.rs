//! A store opened for refinement without loading it: the header is read at
//! open, coefficient and diamond-metadata chunks are read on demand by the
//! diamonds being split and by the vertices being decoded, and kept in a
//! bounded [`ChunkCache`].
//!
//! [`DiskVolume`] is a [`CoefficientSource`] for the local decoder (not in
//! memory: the decoder caches the values it reads) and the
//! [`DiamondBounds`] of the selection, so the adaptive engine runs over it
//! unchanged ([`crate::adaptive::AdaptiveEngine::open`]). Both decode the
//! stored bits exactly as the in-memory path does (the metadata codes with
//! the header's quantization and the error table, the radii with the
//! arithmetic of [`crate::diamond::bounds`]), so a selection and mesh from disk
//! equal the ones from memory to the last bit.
//!
//! Errors: the decoder and the selection cannot return errors, so a failed
//! read (I/O, a checksum mismatch) is recorded, answered with a neutral
//! value (coefficient 0, a diamond that never splits), and every later read
//! short-cuts until the engine takes the error ([`DiskVolume::take_error`])
//! and returns it from the frame: the frame's result is discarded, not
//! shown.
//!
//! # Progressive refinement
//!
//! In progressive mode ([`DiskVolume::set_progressive`]) a lookup never
//! waits for a chunk finer than the *coarse prefix* (levels `0 ..=`
//! [`DiskVolume::prefix_level`], which fit in a quarter of the cache and are
//! read in place when needed): a missing chunk is requested from a
//! background loader thread (a bounded queue, newest requests first; a
//! request past the bound drops the oldest) and the lookup answers
//! "pending". The selection then leaves the diamond as it is this frame: a
//! diamond whose metadata is pending is neither split nor merged, and a
//! diamond is split only when its metadata and every coefficient chunk its
//! split needs ([`coefficient_footprint`]) are resident. The engine reports
//! the chunks found missing in the frame
//! ([`crate::adaptive::FrameStats::pending_chunks`]); a frame that found
//! none decided every diamond with full information, so it is exactly the
//! blocking selection (the incremental update reaches the unique fixed
//! point `S*` from any previous selection), and repeated updates with a
//! fixed camera converge to the blocking result as long as the cache holds
//! the frame's working set.
//!
//! Guarantee and limit: the selection never waits; the extraction reads the
//! coefficients of the vertices it decodes, which were resident when their
//! diamonds were split, but a cache smaller than the frame's working set may
//! have evicted them since, and then they are read in place (correct, not
//! free).

mod footprint;
mod loader;
mod memo;

pub use footprint::coefficient_footprint;
use footprint::footprint_into;
use loader::{loader_loop, LoaderQueue};
use memo::Memo;

use crate::decode::local_decode::CoefficientSource;
use crate::diamond::bounds::{unpack, Quantization, EMPTY_RANGE, META_CODE_BYTES};
use crate::diamond::{Point, SphereRadii};
use crate::error::{Error, Result};
use crate::input::volume::SampleType;
use crate::selection::{Bounds, DiamondBounds};
use crate::store::chunk_cache::{CacheStats, ChunkCache, ChunkData, ChunkKey, ChunkPart};
use crate::store::format::{StoreHeader, StoreReader};
use crate::store::layout::{vertex_level_and_mask, LevelIndex, VertexLocation};
use crate::wavelet::lattice::{Lattice, VertexClass};
use crate::wavelet::transform::Transform;
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Requests the background loader keeps at most (older ones are dropped:
/// the camera has moved on).
pub const LOADER_QUEUE: usize = 4096;

/// Chunks each thread keeps at hand beside the cache ([`memo`]): the
/// decoder and the selection touch a few chunks of each level at once, and
/// a hit there takes no lock. They may outlive their eviction from the
/// cache, so memory exceeds the cache's limit by at most this many chunks
/// per thread.
pub const THREAD_CHUNKS: usize = memo::SETS * memo::WAYS;

/// Distinguishes volumes in the threads' memos.
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

thread_local! {
    static MEMO: RefCell<Memo> = const { RefCell::new(Memo::new()) };
}

/// An opened store read chunk by chunk (see the module docs).
pub struct DiskVolume {
    id: u64,
    /// Positional (`&self`) reads: misses on several threads read in
    /// parallel.
    reader: StoreReader,
    /// The lifting arithmetic of the stored coefficients (local decoding
    /// follows it).
    transform: Transform,
    path: PathBuf,
    lattice: Lattice,
    spacing: [f64; 3],
    origin: [f64; 3],
    sample_type: SampleType,
    value_range: (f32, f32),
    quant: Quantization,
    error_table: [f32; 256],
    /// `R` per octave and class, world units.
    radius: SphereRadii<f32>,
    /// Per level, the grid and each brick's chunk.
    levels: Vec<LevelIndex>,
    prefix_level: AtomicU32,
    cache: ChunkCache,
    failed: AtomicBool,
    first_error: Mutex<Option<Error>>,
    progressive: AtomicBool,
    loader: Arc<LoaderQueue>,
    loader_started: AtomicBool,
}

impl DiskVolume {
    /// Opens the store at `path` (reads and validates its header only) with
    /// a cache of at most `cache_bytes` decoded bytes.
    pub fn open(path: &Path, cache_bytes: usize) -> Result<Arc<Self>> {
        let reader = StoreReader::open(path)?;
        let header = reader.header().clone();
        Ok(Arc::new(Self::from_reader(reader, &header, cache_bytes)))
    }

    fn from_reader(reader: StoreReader, header: &StoreHeader, cache_bytes: usize) -> Self {
        let lattice = header.lattice();
        let levels = LevelIndex::all(&lattice);
        // The coarse prefix: the levels whose chunks (coefficients and
        // metadata) fit in a quarter of the cache, at least level 0.
        let mut prefix_level = 0;
        let mut bytes = 0usize;
        for info in &header.levels {
            bytes += info.vertices * (4 + META_CODE_BYTES);
            if bytes > cache_bytes / 4 {
                break;
            }
            prefix_level = info.level;
        }
        let quant = header.diamond_quantization;
        DiskVolume {
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
            path: reader.path().to_path_buf(),
            reader,
            transform: header.transform,
            lattice,
            spacing: header.spacing,
            origin: header.origin,
            sample_type: header.sample_type,
            value_range: header.value_range,
            quant,
            error_table: quant.error_table(),
            radius: SphereRadii::world_units(lattice.octaves, header.spacing),
            levels,
            prefix_level: AtomicU32::new(prefix_level),
            cache: ChunkCache::new(cache_bytes),
            failed: AtomicBool::new(false),
            first_error: Mutex::new(None),
            progressive: AtomicBool::new(false),
            loader: Arc::new(LoaderQueue::default()),
            loader_started: AtomicBool::new(false),
        }
    }

    /// The store file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The stored volume's lattice.
    pub fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    /// World size of one voxel step per axis.
    pub(crate) fn spacing(&self) -> [f64; 3] {
        self.spacing
    }

    /// World position of sample (0, 0, 0).
    pub(crate) fn origin(&self) -> [f64; 3] {
        self.origin
    }

    /// The type of the original samples.
    pub fn sample_type(&self) -> SampleType {
        self.sample_type
    }

    /// `(min, max)` of the original samples.
    pub fn value_range(&self) -> (f32, f32) {
        self.value_range
    }

    /// The original box `[0, n−1]` in world units (as
    /// [`crate::EncodedVolume::world_box`]).
    pub fn world_box(&self) -> ([f64; 3], [f64; 3]) {
        let hi = std::array::from_fn(|i| {
            self.origin[i] + self.spacing[i] * (self.lattice.dims[i] - 1) as f64
        });
        (self.origin, hi)
    }

    /// The finest level of the coarse prefix (see the module docs).
    pub fn prefix_level(&self) -> u32 {
        self.prefix_level.load(Ordering::Relaxed)
    }

    /// Sets the coarse prefix (clamped to `3K`): progressive lookups wait
    /// for chunks of levels up to it.
    pub fn set_prefix_level(&self, level: u32) {
        self.prefix_level
            .store(level.min(self.lattice.finest_level()), Ordering::Relaxed);
    }

    /// The chunk cache's counters.
    pub fn cache_stats(&self) -> CacheStats {
        self.cache.stats()
    }

    /// The cache of decoded chunks.
    pub(crate) fn cache(&self) -> &ChunkCache {
        &self.cache
    }

    /// Turns progressive mode on or off (see the module docs); the loader
    /// thread starts on the first call that turns it on.
    pub fn set_progressive(self: &Arc<Self>, on: bool) {
        self.progressive.store(on, Ordering::Release);
        if on && !self.loader_started.swap(true, Ordering::AcqRel) {
            let weak = Arc::downgrade(self);
            let queue = self.loader.clone();
            std::thread::Builder::new()
                .name("tetralod-chunk-loader".into())
                .spawn(move || loader_loop(weak, queue))
                .map_err(|e| {
                    // Without a loader, progressive mode would never make
                    // progress: fall back to blocking reads.
                    self.progressive.store(false, Ordering::Release);
                    self.record(Error::invalid(format!(
                        "cannot start the chunk loader: {e}"
                    )));
                })
                .ok();
        }
    }

    /// Whether progressive mode is on.
    pub(crate) fn is_progressive(&self) -> bool {
        self.progressive.load(Ordering::Acquire)
    }

    /// The first read error since the last call, if any (reads resume).
    pub fn take_error(&self) -> Option<Error> {
        let e = self
            .first_error
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take();
        self.failed.store(false, Ordering::Release);
        e
    }

    fn record(&self, e: Error) {
        let mut slot = self.first_error.lock().unwrap_or_else(|e| e.into_inner());
        if slot.is_none() {
            *slot = Some(e);
        }
        self.failed.store(true, Ordering::Release);
    }

    fn read(&self, key: &ChunkKey) -> Result<ChunkData> {
        let reader = &self.reader;
        let chunk = key.chunk as usize;
        Ok(match key.part {
            ChunkPart::Coefficients => {
                ChunkData::Coefficients(reader.read_chunk(key.level, chunk)?)
            }
            ChunkPart::Diamonds => ChunkData::Diamonds(reader.read_meta_planes(key.level, chunk)?),
        })
    }

    /// The chunk, read in place when not resident.
    pub fn chunk(&self, key: &ChunkKey) -> Result<Arc<ChunkData>> {
        self.cache.get_or_load(key, || self.read(key))
    }

    /// `read` of the chunk from this thread's memo, else of the chunk
    /// `fetch`ed (from the cache or the store), which is then remembered;
    /// `None` when `fetch` has none. A hit borrows the chunk in place: no
    /// lock and no reference count touched, which other threads reading the
    /// same chunk would contend for.
    #[inline]
    fn memo_chunk<R>(
        &self,
        key: &ChunkKey,
        fetch: impl FnOnce() -> Option<Arc<ChunkData>>,
        read: impl FnOnce(&ChunkData) -> R,
    ) -> Option<R> {
        MEMO.with(|m| {
            let mut m = m.borrow_mut();
            if let Some(d) = m.get(self.id, key) {
                return Some(read(d));
            }
            let data = fetch()?;
            let out = read(&data);
            m.keep(self.id, *key, data);
            Some(out)
        })
    }

    /// Forgets this thread's memo of this volume.
    fn forget_memo(&self) {
        MEMO.with(|m| m.borrow_mut().forget(self.id));
    }

    /// `read` of the chunk, read in place when not resident (errors
    /// recorded: `None`).
    #[inline]
    fn with_chunk<R>(&self, key: &ChunkKey, read: impl FnOnce(&ChunkData) -> R) -> Option<R> {
        self.memo_chunk(
            key,
            || match self.chunk(key) {
                Ok(d) => Some(d),
                Err(e) => {
                    self.record(e);
                    None
                }
            },
            read,
        )
    }

    /// [`locate_vertex`] with the level grids computed once.
    #[inline]
    fn locate(&self, p: Point) -> VertexLocation {
        let (level, mask) = vertex_level_and_mask(&self.lattice, p);
        self.levels[level as usize].locate(p, mask)
    }

    /// Starts the frame's count of missing chunks.
    pub fn begin_frame(&self) {
        self.loader.lock().missing.clear();
    }

    /// Distinct chunks found missing (and requested) since
    /// [`DiskVolume::begin_frame`].
    pub fn missing_chunks(&self) -> usize {
        self.loader.lock().missing.len()
    }

    /// Requests left in the loader's queue.
    pub fn queued_chunks(&self) -> usize {
        self.loader.lock().keys.len()
    }

    /// Whether the progressive lookups may wait for `key`'s level.
    #[inline]
    fn may_wait(&self, level: u32) -> bool {
        level <= self.prefix_level() || !self.progressive.load(Ordering::Relaxed)
    }

    /// Queues `key` for the loader: in front (`urgent`, a chunk a frame
    /// found missing) or at the back (a prefetch).
    fn request(&self, key: ChunkKey, urgent: bool) {
        let mut q = self.loader.lock();
        if urgent {
            q.missing.insert(key);
        }
        if q.queued.contains(&key) {
            return;
        }
        if q.keys.len() >= LOADER_QUEUE {
            if !urgent {
                return;
            }
            if let Some(old) = q.keys.pop_back() {
                q.queued.remove(&old);
            }
        }
        q.queued.insert(key);
        if urgent {
            q.keys.push_front(key);
        } else {
            q.keys.push_back(key);
        }
        drop(q);
        self.loader.wake.notify_one();
    }

    /// Whether `key` is resident, requesting it when not.
    fn resident_or_request(&self, key: ChunkKey, urgent: bool) -> bool {
        if self.cache.contains(&key) {
            return true;
        }
        self.request(key, urgent);
        false
    }

    /// Queues (at low priority) the chunks that splitting `v` and then its
    /// children would need: `v`'s coefficient footprint and the children's
    /// metadata chunks.
    pub fn prefetch_split(&self, v: Point, children: &[Point]) {
        let level = self.lattice.level_of(v);
        let mut keys = Vec::new();
        footprint_into(&self.lattice, &self.levels, v, level, &mut keys);
        for &c in children {
            let loc = self.locate(c);
            keys.push(ChunkKey::diamonds(loc.level, loc.chunk));
        }
        for key in keys {
            if key.level > self.prefix_level() && !self.cache.contains(&key) {
                self.request(key, false);
            }
        }
    }

    /// The metadata codes of diamond centre `v` (`None`: pending, and
    /// requested).
    fn codes(&self, v: Point) -> Option<[u8; META_CODE_BYTES]> {
        let Some((key, index)) = self.meta_location(v) else {
            return Some(crate::diamond::bounds::NO_DIAMOND);
        };
        let code = |d: &ChunkData| d.diamonds().and_then(|d| d.get(index));
        let found = if self.may_wait(key.level) {
            if self.failed.load(Ordering::Acquire) {
                return Some(crate::diamond::bounds::NO_DIAMOND);
            }
            match self.with_chunk(&key, code) {
                Some(c) => c,
                None => return Some(crate::diamond::bounds::NO_DIAMOND),
            }
        } else {
            match self.memo_chunk(&key, || self.cache.get(&key), code) {
                Some(c) => c,
                None => {
                    self.request(key, true);
                    return None;
                }
            }
        };
        match found {
            Some(c) => Some(c),
            None => {
                self.record(self.layout_error(&key));
                Some(crate::diamond::bounds::NO_DIAMOND)
            }
        }
    }

    /// The metadata codes of diamond `v` if its chunk is resident (in this
    /// thread's memo or the cache); never reads or requests it.
    fn resident_codes(&self, v: Point) -> Option<[u8; META_CODE_BYTES]> {
        let Some((key, index)) = self.meta_location(v) else {
            return Some(crate::diamond::bounds::NO_DIAMOND);
        };
        let code = |d: &ChunkData| d.diamonds().and_then(|d| d.get(index));
        self.memo_chunk(&key, || self.cache.get(&key), code)
            .flatten()
    }

    /// The metadata chunk of diamond `v` and `v`'s record in it; `None` for
    /// a level-0 vertex (no diamond, no metadata).
    #[inline]
    fn meta_location(&self, v: Point) -> Option<(ChunkKey, usize)> {
        let loc = self.locate(v);
        (loc.level != 0).then(|| (ChunkKey::diamonds(loc.level, loc.chunk), loc.index))
    }

    /// `DiamondMeta::range_holds` and `DiamondMeta::error` on the codes.
    #[inline]
    fn decode(&self, codes: [u8; META_CODE_BYTES], iso: f32) -> Bounds {
        let (e, lo, hi) = unpack(codes);
        if (lo, hi) != EMPTY_RANGE && self.quant.lo_below(lo, iso) && self.quant.hi_reaches(hi, iso)
        {
            Bounds::Holds(self.error_table[e as usize])
        } else {
            Bounds::Culled
        }
    }

    fn layout_error(&self, key: &ChunkKey) -> Error {
        Error::format(
            &self.path,
            format!(
                "corrupted: {:?} chunk {} of level {} holds fewer vertices than the layout places in it",
                key.part, key.chunk, key.level
            ),
        )
    }
}

impl Drop for DiskVolume {
    fn drop(&mut self) {
        // Other threads' memos let go of their chunks as they fill up.
        self.forget_memo();
        self.loader.lock().stop = true;
        self.loader.wake.notify_all();
    }
}

impl CoefficientSource for DiskVolume {
    fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    fn coefficient(&self, p: [u32; 3]) -> f32 {
        if self.failed.load(Ordering::Acquire) {
            return 0.0;
        }
        let loc = self.locate(p);
        let key = ChunkKey::coefficients(loc.level, loc.chunk);
        let value = |d: &ChunkData| d.coefficients().and_then(|c| c.get(loc.index)).copied();
        match self.with_chunk(&key, value) {
            Some(Some(v)) => v,
            Some(None) => {
                self.record(self.layout_error(&key));
                0.0
            }
            None => 0.0,
        }
    }

    fn in_memory(&self) -> bool {
        false
    }

    fn transform(&self) -> Transform {
        self.transform
    }
}

impl DiamondBounds for DiskVolume {
    const VIEW_FIRST: bool = true;

    fn bounds(&self, _lattice: &Lattice, v: Point, iso: f32) -> Bounds {
        let Some(codes) = self.codes(v) else {
            return Bounds::Pending;
        };
        self.decode(codes, iso)
    }

    /// Only from resident chunks (the default `may_hold` asks this): a
    /// chunk the selection did not need is not read for the leaf filter
    /// alone: a cold frame then marches a few more leaves but reads far
    /// fewer chunks, for the same mesh.
    fn resident_may_hold(&self, _lattice: &Lattice, v: Point, iso: f32) -> Option<bool> {
        self.resident_codes(v)
            .map(|codes| !matches!(self.decode(codes, iso), Bounds::Culled))
    }

    #[inline]
    fn radius_of(&self, octave: u32, odd_count: u32) -> f32 {
        self.radius.of(octave, odd_count)
    }

    /// Blocking lookups wait for their chunks: never pending.
    fn answers_in_any_order(&self) -> bool {
        !self.progressive.load(Ordering::Relaxed)
    }

    fn split_ready(&self, lattice: &Lattice, v: Point) -> bool {
        if !self.progressive.load(Ordering::Relaxed) {
            return true;
        }
        let level = match lattice.class_of(v) {
            VertexClass::Coarsest => return true,
            VertexClass::Detail { .. } => lattice.level_of(v),
        };
        let prefix = self.prefix_level();
        if level <= prefix {
            return true;
        }
        let mut keys = Vec::new();
        footprint_into(lattice, &self.levels, v, level, &mut keys);
        // Request every missing one (not just the first), so they load
        // together.
        let mut ready = true;
        for key in keys {
            if key.level > prefix {
                ready &= self.resident_or_request(key, true);
            }
        }
        ready
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::layout::locate_vertex;

    #[test]
    fn locate_equals_the_layout_arithmetic() {
        let dir = std::env::temp_dir().join(format!("tetralod-locate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("l.tlod");
        let dims = [37, 20, 45];
        let volume = crate::input::volume::Volume::new(
            dims,
            SampleType::F32,
            (0..dims.iter().product::<usize>())
                .map(|i| (i % 11) as f32)
                .collect(),
        )
        .unwrap();
        let enc = crate::EncodedVolume::encode(&volume, Some(2)).unwrap();
        let meta = crate::diamond::bounds::DiamondMeta::compute(&enc);
        crate::store::write_store(&path, &enc, &meta).unwrap();
        let disk = DiskVolume::open(&path, 1 << 20).unwrap();
        let l = enc.lattice;
        for z in 0..l.padded[2] as u32 {
            for y in 0..l.padded[1] as u32 {
                for x in 0..l.padded[0] as u32 {
                    let p = [x, y, z];
                    assert_eq!(disk.locate(p), locate_vertex(&l, p), "{p:?}");
                    assert_eq!(disk.coefficient(p), enc.coefficients[l.index(p)]);
                }
            }
        }
        drop(disk);
        std::fs::remove_dir_all(&dir).ok();
    }
}
