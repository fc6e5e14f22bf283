//! The adaptive engine: an opened volume, the isovalue, τ, the current
//! selection and mesh; `update(camera)` refines or coarsens from the
//! previous frame, decodes the vertex values locally and extracts the
//! crack-free adaptive isosurface.
//!
//! Vertex values (DESIGN §4): each vertex `x` of the leaf mesh shows
//! `A_λ(x)(x)`, `λ(x)` the finest level among the leaf tetrahedra around `x`
//! (a tetrahedron's level is its newest vertex's). One value per vertex
//! makes the surface crack-free: two tetrahedra sharing a face see the same
//! three values, and edge crossings are shared by key.
//!
//! Sources ([`VolumeSource`]): the engine runs over an encoded volume and
//! its metadata in memory ([`InMemory`], [`AdaptiveEngine::new`]) or over a
//! store read chunk by chunk ([`DiskVolume`], [`AdaptiveEngine::open`]),
//! with the same selection and extraction code (static dispatch). Its
//! per-vertex state (display levels, shown values) lives in pages allocated
//! on first touch ([`crate::decode::paged`]), so it costs memory only where meshes
//! have been.

use crate::camera::Camera;
use crate::decode::local_decode::{CoefficientSource, LocalDecoder};
use crate::decode::paged::PagedAtomics;
use crate::diamond::bounds::DiamondMeta;
use crate::diamond::children_of;
use crate::diamond::tet_level;
use crate::diamond::Diamond;
use crate::diamond::{odd_axes, vertex_offsets};
use crate::diamond::{unkey, Point, Tet};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::selection::{DiamondBounds, Refinement, Selection, SelectionParams, SelectionStats};
use crate::store::disk_volume::DiskVolume;
use crate::surface::extraction_blocks::{for_each_leaf, BlockLayout, BlockNow, LatticeBox, Leaf};
use crate::surface::isosurface::{clip_to_box_keyed, EdgeKey, SurfaceBuilder};
use crate::surface::live_mesh::{BlockSurface, LiveMesh};
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use hashbrown::{HashMap, HashSet};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering as AtomicOrdering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// What the engine refines: the lattice and placement, a coefficient source
/// for the local decoders and the diamonds' bounds for the selection.
pub trait VolumeSource: Send + Sync {
    type Coefficients: CoefficientSource + Send;
    type Bounds: DiamondBounds + Sync;

    fn lattice(&self) -> &Lattice;
    fn spacing(&self) -> [f64; 3];
    fn origin(&self) -> [f64; 3];
    /// A handle for one decoder.
    fn coefficient_source(&self) -> Self::Coefficients;
    fn bounds(&self) -> &Self::Bounds;
    /// Decoder cache entries beyond which a decoder's cache is cleared
    /// between frames.
    fn decoder_cache_limit(&self) -> usize {
        (self.lattice().padded_len() / 4).max(1 << 20)
    }
    /// Bytes of remembered vertex values beyond which they are dropped
    /// between frames (they are a cache: dropping costs decoding again).
    fn shown_limit_bytes(&self) -> usize {
        usize::MAX
    }
    /// Called at the start of every frame.
    fn begin_frame(&self) {}
    /// A read error since the last frame, if any.
    fn take_error(&self) -> Option<Error> {
        None
    }
    /// Chunks found missing during the frame (progressive reading).
    fn missing_chunks(&self) -> usize {
        0
    }
    /// Whether [`VolumeSource::prefetch_split`] does anything.
    fn prefetches(&self) -> bool {
        false
    }
    /// Asks for the data that splitting `v` (with children `children`) will
    /// need, without waiting.
    fn prefetch_split(&self, _v: [u32; 3], _children: &[[u32; 3]]) {}
}

/// An encoded volume and its diamond metadata, in memory.
#[derive(Clone)]
pub struct InMemory {
    pub encoded: Arc<EncodedVolume>,
    pub meta: Arc<DiamondMeta>,
}

impl VolumeSource for InMemory {
    type Coefficients = Arc<EncodedVolume>;
    type Bounds = DiamondMeta;

    fn lattice(&self) -> &Lattice {
        &self.encoded.lattice
    }
    fn spacing(&self) -> [f64; 3] {
        self.encoded.spacing
    }
    fn origin(&self) -> [f64; 3] {
        self.encoded.origin
    }
    fn coefficient_source(&self) -> Arc<EncodedVolume> {
        self.encoded.clone()
    }
    fn bounds(&self) -> &DiamondMeta {
        &self.meta
    }
}

impl VolumeSource for Arc<DiskVolume> {
    type Coefficients = Arc<DiskVolume>;
    type Bounds = DiskVolume;

    fn lattice(&self) -> &Lattice {
        DiskVolume::lattice(self)
    }
    fn spacing(&self) -> [f64; 3] {
        DiskVolume::spacing(self)
    }
    fn origin(&self) -> [f64; 3] {
        DiskVolume::origin(self)
    }
    fn coefficient_source(&self) -> Arc<DiskVolume> {
        self.clone()
    }
    fn bounds(&self) -> &DiskVolume {
        self
    }
    fn decoder_cache_limit(&self) -> usize {
        // A decoder entry costs a few tens of bytes: together the decoders
        // stay near the chunk cache's size.
        let workers = rayon::current_num_threads().max(1);
        (self.cache().limit_bytes() / 32 / workers).max(1 << 14)
    }
    fn shown_limit_bytes(&self) -> usize {
        self.cache().limit_bytes().max(1 << 22)
    }
    fn begin_frame(&self) {
        DiskVolume::begin_frame(self)
    }
    fn take_error(&self) -> Option<Error> {
        DiskVolume::take_error(self)
    }
    fn missing_chunks(&self) -> usize {
        DiskVolume::missing_chunks(self)
    }
    fn prefetches(&self) -> bool {
        self.is_progressive()
    }
    fn prefetch_split(&self, v: [u32; 3], children: &[[u32; 3]]) {
        DiskVolume::prefetch_split(self, v, children)
    }
}

/// Figures of one frame.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct FrameStats {
    pub selection: SelectionStats,
    /// Leaf tetrahedra whose range holds the isovalue (the ones marched).
    pub active_leaves: usize,
    pub triangles: usize,
    pub vertices: usize,
    /// Coefficients read from the store during this frame.
    pub coefficient_reads: u64,
    /// Largest projected error (pixels) among unsplit diamonds that are in
    /// view and whose range holds the isovalue.
    pub max_projected_error: f64,
    pub selection_seconds: f64,
    pub extraction_seconds: f64,
    /// Chunks a progressive frame found missing and requested: while not
    /// 0, the selection may still change with a fixed camera (call update
    /// again); 0 means the frame equals the blocking one. Always 0 for
    /// blocking sources.
    pub pending_chunks: usize,
}

pub struct AdaptiveEngine<V: VolumeSource = InMemory> {
    volume: V,
    lattice: Lattice,
    spacing: [f64; 3],
    origin: [f64; 3],
    /// One decoder (and cache) per worker thread, kept across frames.
    decoders: Vec<Mutex<LocalDecoder<V::Coefficients>>>,
    /// `λ(x)` of the current leaf mesh per padded vertex (0 off the mesh).
    display_level: PagedAtomics<AtomicU8>,
    /// The last value shown at each vertex, packed as `(level + 1) << 32 |
    /// value bits` (0: none). Values depend only on the data and the level,
    /// so from frame to frame only vertices whose level changed are decoded.
    shown: PagedAtomics<AtomicU64>,
    params: SelectionParams,
    selection: Selection,
    /// Decoder cache entries beyond which the cache is cleared between frames.
    cache_limit: usize,
    /// The mesh, edited in place: a frame replaces the surfaces of the
    /// blocks its splits and merges touched ([`crate::surface::extraction_blocks`]).
    live: LiveMesh,
    layout: BlockLayout,
    /// Leaves marched per block id (blocks with any), and their sum.
    block_active: HashMap<u32, u32>,
    active_total: usize,
    /// The surfaces of the blocks reaching beyond the original box, joined
    /// and clipped together as the boundary group.
    boundary_parts: BTreeMap<u32, SurfaceBuilder>,
    /// The isovalue the kept surfaces were made for (`None`: nothing kept).
    cached_iso: Option<f32>,
}

impl AdaptiveEngine<InMemory> {
    pub fn new(
        encoded: Arc<EncodedVolume>,
        meta: Arc<DiamondMeta>,
        params: SelectionParams,
    ) -> Self {
        AdaptiveEngine::over(InMemory { encoded, meta }, params)
    }

    /// Encodes `volume`'s metadata in memory: the convenient constructor for
    /// an encoded volume without stored metadata.
    pub fn from_encoded(encoded: EncodedVolume, params: SelectionParams) -> Self {
        let meta = DiamondMeta::compute(&encoded);
        AdaptiveEngine::new(Arc::new(encoded), Arc::new(meta), params)
    }

    pub fn encoded(&self) -> &EncodedVolume {
        &self.volume.encoded
    }

    pub fn meta(&self) -> &DiamondMeta {
        &self.volume.meta
    }

    /// Updates the selection from the previous frame's and extracts the mesh.
    pub fn update(&mut self, camera: &Camera) -> (&Mesh, FrameStats) {
        let stats = self
            .frame(camera, false)
            .expect("in-memory frames cannot fail");
        (self.live.mesh(), stats)
    }

    /// Selects from the coarsest mesh (no frame coherence) and extracts.
    pub fn update_from_scratch(&mut self, camera: &Camera) -> (&Mesh, FrameStats) {
        let stats = self
            .frame(camera, true)
            .expect("in-memory frames cannot fail");
        (self.live.mesh(), stats)
    }
}

impl AdaptiveEngine<Arc<DiskVolume>> {
    /// Opens the store at `path` for refinement without loading it: only
    /// the header is read; chunks are read on demand into a cache of at most
    /// `cache_bytes` decoded bytes (see [`crate::store::disk_volume`]).
    pub fn open(path: &Path, params: SelectionParams, cache_bytes: usize) -> Result<Self> {
        Ok(AdaptiveEngine::over(
            DiskVolume::open(path, cache_bytes)?,
            params,
        ))
    }

    pub fn disk(&self) -> &Arc<DiskVolume> {
        &self.volume
    }

    /// Progressive mode (see [`crate::store::disk_volume`]): updates never wait
    /// for chunks beyond the coarse prefix.
    pub fn set_progressive(&mut self, on: bool) {
        self.volume.set_progressive(on);
    }
}

impl<V: VolumeSource> AdaptiveEngine<V> {
    /// An engine over any source, starting from the coarsest selection.
    pub fn over(volume: V, params: SelectionParams) -> Self {
        let lattice = *volume.lattice();
        let selection = Selection::new(&lattice);
        let cache_limit = volume.decoder_cache_limit();
        let workers = rayon::current_num_threads().max(1);
        let (spacing, origin) = (volume.spacing(), volume.origin());
        AdaptiveEngine {
            decoders: (0..workers)
                .map(|_| Mutex::new(LocalDecoder::new(volume.coefficient_source())))
                .collect(),
            display_level: PagedAtomics::new(lattice.padded),
            shown: PagedAtomics::new(lattice.padded),
            spacing,
            origin,
            lattice,
            volume,
            params,
            selection,
            cache_limit,
            live: LiveMesh::new(spacing, origin),
            layout: BlockLayout::new(&lattice),
            block_active: HashMap::new(),
            active_total: 0,
            boundary_parts: BTreeMap::new(),
            cached_iso: None,
        }
    }

    pub fn params(&self) -> SelectionParams {
        self.params
    }

    /// New isovalue, τ or budget; the next update adapts the selection.
    pub fn set_params(&mut self, params: SelectionParams) {
        self.params = params;
    }

    pub fn volume(&self) -> &V {
        &self.volume
    }

    pub fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    /// The original box `[0, n−1]` in world units.
    pub fn world_box(&self) -> ([f64; 3], [f64; 3]) {
        let hi = std::array::from_fn(|i| {
            self.origin[i] + self.spacing[i] * (self.lattice.dims[i] - 1) as f64
        });
        (self.origin, hi)
    }

    /// The selection's view of the source.
    pub fn refinement(&self) -> Refinement<'_, V::Bounds> {
        Refinement {
            lattice: &self.lattice,
            meta: self.volume.bounds(),
            spacing: self.spacing,
            origin: self.origin,
        }
    }

    /// Updates the selection from the previous frame's and extracts the
    /// mesh; a read error of the source (a corrupted chunk) is returned and
    /// the frame discarded.
    pub fn try_update(&mut self, camera: &Camera) -> Result<(&Mesh, FrameStats)> {
        let stats = self.frame(camera, false)?;
        Ok((self.live.mesh(), stats))
    }

    /// [`AdaptiveEngine::try_update`] from the coarsest mesh.
    pub fn try_update_from_scratch(&mut self, camera: &Camera) -> Result<(&Mesh, FrameStats)> {
        let stats = self.frame(camera, true)?;
        Ok((self.live.mesh(), stats))
    }

    pub fn selection(&self) -> &Selection {
        &self.selection
    }

    /// The current mesh. Between frames it may hold vertices no triangle
    /// uses (see [`crate::surface::live_mesh`]).
    pub fn mesh(&self) -> &Mesh {
        self.live.mesh()
    }

    fn frame(&mut self, camera: &Camera, scratch: bool) -> Result<FrameStats> {
        self.volume.begin_frame();
        if self.shown.allocated_bytes() > self.volume.shown_limit_bytes() {
            self.shown = PagedAtomics::new(self.lattice.padded);
        }
        let view = camera.view_params();
        let t0 = Instant::now();
        let selection_stats = {
            let r = Refinement {
                lattice: &self.lattice,
                meta: self.volume.bounds(),
                spacing: self.spacing,
                origin: self.origin,
            };
            if scratch {
                let mut stats = SelectionStats::default();
                self.selection = Selection::from_scratch_over(&r, &view, &self.params, &mut stats);
                stats
            } else {
                self.selection.update_over(&r, &view, &self.params)
            }
        };
        let max_projected_error = if self.volume.prefetches() {
            // The frontier's errors, queueing the chunks of the diamonds
            // close to the threshold (half of τ): a moving camera will split
            // them soon.
            let r = Refinement {
                lattice: &self.lattice,
                meta: self.volume.bounds(),
                spacing: self.spacing,
                origin: self.origin,
            };
            let near = self.params.tau / 2.0;
            let (volume, lattice) = (&self.volume, &self.lattice);
            self.selection
                .for_each_prefetch(&r, &view, &self.params, near, |v| {
                    volume.prefetch_split(v, &children_of(lattice, v));
                })
        } else {
            // Found by the update's own pass over the frontier.
            self.selection.last_frontier_error()
        };
        let selection_seconds = t0.elapsed().as_secs_f64();
        if let Some(e) = self.volume.take_error() {
            // A failed read answered neutral bounds, which the frontier may
            // have kept: ask the source again next frame.
            self.selection.forget_bounds();
            return Err(e);
        }
        let t1 = Instant::now();
        let reads_before = self.coefficient_reads();
        for d in &self.decoders {
            let mut d = d.lock().expect("decoder lock");
            if d.cache_len() > self.cache_limit {
                d.clear_cache();
            }
        }
        let changes = self.selection.take_changes();
        // A budgeted update that fell back to a from-scratch selection lists
        // only its splits as changes: rebuild every surface.
        let rebuild = scratch || !selection_stats.incremental;
        let active = match self.extract(rebuild, &changes) {
            Ok(active) => active,
            Err(e) => {
                // Values decoded during the failed reads are wrong: forget
                // every value made from them and rebuild every surface next
                // frame (the mesh stays the previous frame's).
                self.cached_iso = None;
                self.selection.forget_bounds();
                self.shown = PagedAtomics::new(self.lattice.padded);
                for d in &self.decoders {
                    d.lock().expect("decoder lock").clear_cache();
                }
                return Err(e);
            }
        };
        Ok(FrameStats {
            selection: selection_stats,
            active_leaves: active,
            triangles: self.live.mesh().triangle_count(),
            vertices: self.live.live_vertices(),
            coefficient_reads: self.coefficient_reads() - reads_before,
            max_projected_error,
            selection_seconds,
            extraction_seconds: t1.elapsed().as_secs_f64(),
            pending_chunks: self.volume.missing_chunks(),
        })
    }

    /// Coefficients read by all decoders so far.
    fn coefficient_reads(&self) -> u64 {
        self.decoders
            .iter()
            .map(|d| d.lock().expect("decoder lock").coefficient_reads())
            .sum()
    }

    /// `λ(x)` from the split set: the largest level among the split
    /// diamonds having `x` as their centre or a vertex (0 when none). Tries
    /// the levels from the finest down, each level's centres at the offsets
    /// `−h·d` of its vertex offsets `d`.
    fn display_level_at(&self, x: Point) -> u8 {
        let lattice = &self.lattice;
        for level in (1..=lattice.finest_level()).rev() {
            let ls = lattice.level_step(level);
            let h = ls.half_stride();
            for &odd in ls.step.masks() {
                let centre = std::iter::once(&[0i8; 3]).chain(vertex_offsets(odd));
                for d in centre {
                    let c = [0, 1, 2].map(|i| x[i] as i64 - d[i] as i64 * h as i64);
                    if !lattice.contains(c) {
                        continue;
                    }
                    let c = c.map(|v| v as u32);
                    if lattice.level_of(c) == level
                        && odd_axes(c, h) == odd
                        && self.selection.is_split(c)
                    {
                        return level as u8;
                    }
                }
            }
        }
        0
    }

    /// The points of the diamond centred at `c`: its centre and vertices.
    fn diamond_points(&self, c: Point) -> impl Iterator<Item = Point> + '_ {
        let lattice = &self.lattice;
        let h = lattice.level_step(lattice.level_of(c)).half_stride();
        std::iter::once(c).chain(vertex_offsets(odd_axes(c, h)).iter().filter_map(move |d| {
            let p = [0, 1, 2].map(|i| c[i] as i64 + d[i] as i64 * h as i64);
            lattice.contains(p).then(|| p.map(|x| x as u32))
        }))
    }

    /// `λ(x)` for every vertex of the leaf mesh: the largest level among the
    /// split diamonds whose children contain `x` (the centre and the
    /// vertices of its tetrahedra). That equals the finest leaf level around
    /// `x`: every leaf was created by splitting its newest vertex's diamond,
    /// and every child of a split diamond that holds `x` has a leaf
    /// descendant holding `x`.
    ///
    /// Every split diamond sets its points at once after a rebuild (`every`,
    /// on fresh zero pages); otherwise only the points of the diamonds split
    /// or merged since the last frame can have changed, and each is
    /// recomputed from the split set. Returns the points whose level did
    /// change (none after a rebuild).
    fn compute_display_levels(&self, changes: &[Point], every: bool) -> Vec<Point> {
        if every {
            // In key order (z slabs, then y rows): neighbouring diamonds
            // share points and pages.
            let mut keys: Vec<u64> = self.selection.split_keys().iter().copied().collect();
            keys.par_sort_unstable();
            keys.par_iter().for_each(|&k| {
                let lv = self.lattice.level_of(unkey(k)) as u8;
                for p in self.diamond_points(unkey(k)) {
                    self.display_level
                        .entry(p)
                        .fetch_max(lv, AtomicOrdering::Relaxed);
                }
            });
            return Vec::new();
        }
        let mut points: HashSet<Point> = HashSet::new();
        for &c in changes {
            points.extend(self.diamond_points(c));
        }
        points
            .par_iter()
            .filter(|&&p| {
                let lv = self.display_level_at(p);
                self.display_level
                    .entry(p)
                    .swap(lv, AtomicOrdering::Relaxed)
                    != lv
            })
            .copied()
            .collect()
    }

    /// The block ids a frame's changes touch, once each (see
    /// [`crate::surface::extraction_blocks`]): `changes` are the diamonds split or
    /// merged, `relevelled` the points whose display level changed.
    fn mark_changes(&self, changes: &[Point], relevelled: &[Point]) -> Vec<u32> {
        let roots = self.selection.roots();
        let layout = self.layout;
        let mut seen: HashSet<u32> = HashSet::new();
        let mut ids = Vec::new();
        let mut mark = |id: u32| {
            if seen.insert(id) {
                ids.push(id);
            }
        };
        for &p in relevelled {
            layout.blocks_containing(&self.selection, roots, p, &mut mark);
        }
        for &c in changes {
            // The diamond's tetrahedra are `level − 1` bisections below the
            // roots.
            if self.lattice.level_of(c) > layout.depth() {
                layout.blocks_containing(&self.selection, roots, c, &mut mark);
                continue;
            }
            let d = Diamond::new(&self.lattice, c).expect("changed diamonds are diamonds");
            for t in d.tetrahedra() {
                if let Some((root, heap)) = layout.locate(roots, &t) {
                    mark(layout.block_id(root, heap));
                    if (2 * heap).ilog2() <= layout.depth() {
                        mark(layout.block_id(root, 2 * heap));
                        mark(layout.block_id(root, 2 * heap + 1));
                    }
                }
            }
        }
        ids
    }

    /// Marches one leaf into `builder` if its range can hold the isovalue
    /// (the others are provably empty); returns whether it did.
    fn march_leaf(
        &self,
        decoder: &mut LocalDecoder<V::Coefficients>,
        builder: &mut SurfaceBuilder,
        (t, level, split): &Leaf,
        inv_spacing: [f32; 3],
    ) -> bool {
        let lattice = &self.lattice;
        let iso = self.params.iso;
        // A leaf below the finest level is split by the diamond of its
        // longest edge, whose range covers every value the leaf's vertices
        // can show.
        if *level < lattice.finest_level() {
            if let Some(m) = split {
                if !self.volume.bounds().may_hold(lattice, *m, iso) {
                    return false;
                }
            }
        }
        let v = t.map(|p| {
            let level = self
                .display_level
                .get(p)
                .map_or(0, |l| l.load(AtomicOrdering::Relaxed)) as u64;
            let cached = self
                .shown
                .get(p)
                .map_or(0, |s| s.load(AtomicOrdering::Relaxed));
            if cached >> 32 == level + 1 {
                return f32::from_bits(cached as u32);
            }
            let value = decoder.value(p, level as u32);
            // Two blocks may decode a shared vertex at once; both store the
            // same word.
            self.shown.entry(p).store(
                (level + 1) << 32 | value.to_bits() as u64,
                AtomicOrdering::Relaxed,
            );
            value
        });
        builder.add_tet(lattice, t, &v, iso, inv_spacing);
        true
    }

    /// Re-marches the blocks the frame's splits and merges touched (all of
    /// them after a change of isovalue or from scratch), in parallel, and
    /// replaces their surfaces in the live mesh; returns the number of
    /// leaves marched in the whole mesh. The mesh is left as it was when a
    /// read fails.
    fn extract(&mut self, scratch: bool, changes: &[Point]) -> Result<usize> {
        let layout = self.layout;
        let iso = self.params.iso;
        // A change touching a large part of the mesh (a new τ, the viewer's
        // first refinement from its preview) is cheaper rebuilt in bulk than
        // edited block by block: on MNI, refining from τ = 8 to τ = 1 took
        // 1.2 s edited against 0.24 s rebuilt.
        let sweeping = changes.len() * REBUILD_FRACTION > self.selection.split_keys().len();
        let relevel_all = scratch || sweeping;
        // A new isovalue changes every block's triangles but only the
        // levels of the frame's splits and merges.
        let all = relevel_all || self.cached_iso != Some(iso);
        if !all && changes.is_empty() {
            return Ok(self.active_total);
        }
        let dirty = if relevel_all {
            // Every level is recomputed: start from zero pages (which also
            // frees the pages of vertices the mesh has left).
            self.display_level = PagedAtomics::new(self.lattice.padded);
            self.compute_display_levels(changes, true);
            Vec::new()
        } else {
            let relevelled = self.compute_display_levels(changes, false);
            if all {
                Vec::new()
            } else {
                self.mark_changes(changes, &relevelled)
            }
        };
        let roots = self.selection.roots();
        let selection = &self.selection;
        let job = |id: u32, now: BlockNow| {
            let (beyond, leaves) = match now {
                BlockNow::Below(t) => (layout.beyond(&LatticeBox::of_tet(&t)), Leaves::Below(t)),
                BlockNow::Leaf(l) => (layout.beyond(&LatticeBox::of_tet(&l.0)), Leaves::One(l)),
                // No block now: its surface, if any, goes.
                BlockNow::Gone => (true, Leaves::None),
            };
            Job { id, beyond, leaves }
        };
        let mut jobs: Vec<Job> = Vec::new();
        if all {
            layout.for_each_block(selection, roots, |id, now| jobs.push(job(id, now)));
        } else {
            jobs.extend(
                dirty
                    .iter()
                    .map(|&id| job(id, layout.block_now(selection, roots, id))),
            );
        }
        let inv_spacing = self.spacing.map(|s| (1.0 / s) as f32);
        // Jobs in chunks: one decoder lock and task per chunk (a rebuild has
        // hundreds of thousands of mostly empty blocks). Only the surfaces
        // that changed something are kept: an empty block that had nothing.
        // Small chunks when there are few jobs (a single-cube volume has
        // 385), so that both threads stay busy.
        let chunk = (jobs.len() / (8 * self.decoders.len())).clamp(1, 64);
        let marched: Vec<(u32, Marched, u32)> = jobs
            .par_chunks(chunk)
            .flat_map_iter(|chunk| {
                let worker = rayon::current_thread_index().unwrap_or(0) % self.decoders.len();
                let mut decoder = self.decoders[worker].lock().expect("decoder lock");
                let mut out = Vec::new();
                let mut builder = SurfaceBuilder::new();
                for job in chunk {
                    let mut active = 0;
                    let mut leaf = |l: &Leaf| {
                        active +=
                            self.march_leaf(&mut decoder, &mut builder, l, inv_spacing) as u32;
                    };
                    match job.leaves {
                        Leaves::One(l) => leaf(&l),
                        Leaves::Below(t) => for_each_leaf(&self.selection, t, layout.depth(), leaf),
                        Leaves::None => {}
                    }
                    if all && active == 0 {
                        continue;
                    }
                    // Taken out at its size; the edge index is only needed
                    // while marching.
                    let surface = if job.beyond {
                        Marched::Beyond(builder.take_compact())
                    } else {
                        Marched::Inside(take_block_surface(&mut builder))
                    };
                    out.push((job.id, surface, active));
                }
                out
            })
            .collect();
        if let Some(e) = self.volume.take_error() {
            return Err(e);
        }
        if all {
            self.live.clear();
            self.block_active.clear();
            self.active_total = 0;
            self.boundary_parts.clear();
        }
        let mut boundary_dirty = all;
        let mut bulk = Vec::new();
        for (id, surface, active) in marched {
            let before = if active > 0 {
                self.block_active.insert(id, active)
            } else {
                self.block_active.remove(&id)
            };
            self.active_total = self.active_total + active as usize - before.unwrap_or(0) as usize;
            match surface {
                Marched::Beyond(builder) => {
                    // (A block that is gone is listed as beyond: it may
                    // have been.)
                    let had = if builder.triangles.is_empty() {
                        self.boundary_parts.remove(&id).is_some()
                    } else {
                        self.boundary_parts.insert(id, builder);
                        true
                    };
                    boundary_dirty |= had;
                    if !all {
                        self.live.replace(id, &BlockSurface::default());
                    }
                }
                Marched::Inside(surface) if all => {
                    if !surface.triangles.is_empty() {
                        bulk.push((id, surface));
                    }
                }
                Marched::Inside(surface) => self.live.replace(id, &surface),
            }
        }
        if all {
            self.live.rebuild(&bulk);
        }
        if boundary_dirty {
            let surface = self.boundary_surface();
            self.live.replace(layout.boundary_id(), &surface);
        }
        self.live.finish_frame();
        self.cached_iso = Some(iso);
        Ok(self.active_total)
    }

    /// The boundary group's surface: its blocks' surfaces joined by edge key
    /// (block order) and clipped to the original box `[0, n − 1]`.
    fn boundary_surface(&self) -> BlockSurface {
        let mut index: HashMap<EdgeKey, u32> = HashMap::new();
        let mut out = BlockSurface::default();
        for part in self.boundary_parts.values() {
            let remap: Vec<u32> = part
                .keys
                .iter()
                .zip(&part.positions)
                .zip(&part.normal_sums)
                .map(|((k, p), n)| match index.get(k) {
                    Some(&j) => {
                        let sum = &mut out.normal_sums[j as usize];
                        for c in 0..3 {
                            sum[c] += n[c];
                        }
                        j
                    }
                    None => {
                        let j = out.positions.len() as u32;
                        index.insert(*k, j);
                        out.keys.push(Some(*k));
                        out.positions.push(*p);
                        out.normal_sums.push(*n);
                        j
                    }
                })
                .collect();
            out.triangles
                .extend(part.triangles.iter().map(|t| t.map(|v| remap[v as usize])));
        }
        let limit = self.lattice.dims.map(|n| (n - 1) as f32);
        let ((positions, normal_sums, triangles), keys) = clip_to_box_keyed(
            out.positions,
            out.normal_sums,
            out.keys,
            out.triangles,
            limit,
        );
        BlockSurface {
            keys,
            positions,
            normal_sums,
            triangles,
        }
    }

    /// The display level `λ(x)` of every vertex of the current leaf mesh.
    pub fn display_levels(&self) -> HashMap<[u32; 3], u32> {
        let lattice = &self.lattice;
        let mut out: HashMap<[u32; 3], u32> = HashMap::new();
        self.selection.for_each_leaf(lattice, |t| {
            let level = tet_level(lattice, t);
            for &p in t {
                let e = out.entry(p).or_insert(0);
                *e = (*e).max(level);
            }
        });
        out
    }

    /// The value the mesh shows at a vertex (through the local decoder).
    pub fn vertex_value(&mut self, p: [u32; 3], level: u32) -> f32 {
        self.decoders[0]
            .lock()
            .expect("decoder lock")
            .value(p, level)
    }
}

/// A frame whose splits and merges exceed 1/`REBUILD_FRACTION` of the split
/// diamonds rebuilds every block.
const REBUILD_FRACTION: usize = 16;

/// The leaves of one block to march.
enum Leaves {
    /// A leaf above the block depth: a block of its own.
    One(Leaf),
    /// The leaves below a block tetrahedron.
    Below(Tet),
    /// None: the block is no node of the current bintree.
    None,
}

struct Job {
    id: u32,
    /// The block reaches beyond the original box: its surface joins the
    /// boundary group.
    beyond: bool,
    leaves: Leaves,
}

/// A marched block: inside the original box as the live mesh takes it, or
/// reaching beyond it as marched (the boundary group joins and clips those).
enum Marched {
    Inside(BlockSurface),
    Beyond(SurfaceBuilder),
}

/// The surface in `b` as the live mesh takes it, every vertex keyed by its
/// edge (blocks share vertices on their seams), copied out at its size;
/// `b` is emptied for the next block.
fn take_block_surface(b: &mut SurfaceBuilder) -> BlockSurface {
    let surface = BlockSurface {
        keys: b.keys.iter().map(|&k| Some(k)).collect(),
        positions: b.positions.as_slice().to_vec(),
        normal_sums: b.normal_sums.as_slice().to_vec(),
        triangles: b.triangles.as_slice().to_vec(),
    };
    b.clear();
    surface
}
