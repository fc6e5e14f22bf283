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
//! on first touch ([`crate::paged`]), so it costs memory only where meshes
//! have been.

use crate::camera::Camera;
use crate::diamond::children_of;
use crate::diamond::unkey;
use crate::diamond::{split_vertex, tet_level};
use crate::diamond_meta::DiamondMeta;
use crate::diamond_meta::{odd_axes, vertex_offsets};
use crate::disk_volume::DiskVolume;
use crate::encoded::EncodedVolume;
use crate::error::{Error, Result};
use crate::isosurface::{EdgeKey, SurfaceBuilder};
use crate::lattice::Lattice;
use crate::local_decode::{CoefficientSource, LocalDecoder};
use crate::mesh::Mesh;
use crate::paged::PagedAtomics;
use crate::selection::{DiamondBounds, Refinement, Selection, SelectionParams, SelectionStats};
use hashbrown::HashMap;
use rayon::prelude::*;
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
    mesh: Mesh,
    /// Decoder cache entries beyond which the cache is cleared between frames.
    cache_limit: usize,
    /// The surface of each root cube and its marched leaves, kept while
    /// nothing in the cube changes; the isovalue they were made for.
    cube_cache: Vec<(SurfaceBuilder, usize)>,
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
        (&self.mesh, stats)
    }

    /// Selects from the coarsest mesh (no frame coherence) and extracts.
    pub fn update_from_scratch(&mut self, camera: &Camera) -> (&Mesh, FrameStats) {
        let stats = self
            .frame(camera, true)
            .expect("in-memory frames cannot fail");
        (&self.mesh, stats)
    }
}

impl AdaptiveEngine<Arc<DiskVolume>> {
    /// Opens the store at `path` for refinement without loading it: only
    /// the header is read; chunks are read on demand into a cache of at most
    /// `cache_bytes` decoded bytes (see [`crate::disk_volume`]).
    pub fn open(path: &Path, params: SelectionParams, cache_bytes: usize) -> Result<Self> {
        Ok(AdaptiveEngine::over(
            DiskVolume::open(path, cache_bytes)?,
            params,
        ))
    }

    pub fn disk(&self) -> &Arc<DiskVolume> {
        &self.volume
    }

    /// Progressive mode (see [`crate::disk_volume`]): updates never wait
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
        AdaptiveEngine {
            decoders: (0..workers)
                .map(|_| Mutex::new(LocalDecoder::new(volume.coefficient_source())))
                .collect(),
            display_level: PagedAtomics::new(lattice.padded),
            shown: PagedAtomics::new(lattice.padded),
            spacing: volume.spacing(),
            origin: volume.origin(),
            lattice,
            volume,
            params,
            selection,
            mesh: Mesh::default(),
            cache_limit,
            cube_cache: Vec::new(),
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
        Ok((&self.mesh, stats))
    }

    /// [`AdaptiveEngine::try_update`] from the coarsest mesh.
    pub fn try_update_from_scratch(&mut self, camera: &Camera) -> Result<(&Mesh, FrameStats)> {
        let stats = self.frame(camera, true)?;
        Ok((&self.mesh, stats))
    }

    pub fn selection(&self) -> &Selection {
        &self.selection
    }

    pub fn mesh(&self) -> &Mesh {
        &self.mesh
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
            let r = self.refinement();
            let near = self.params.tau / 2.0;
            let mut max = 0.0f64;
            for &k in self.selection.splittable_keys() {
                let v = unkey(k);
                let e = r.priority(v, &view, self.params.iso);
                max = max.max(e);
                if e > near {
                    self.volume
                        .prefetch_split(v, &children_of(&self.lattice, v));
                }
            }
            max
        } else {
            // Found by the update's own pass over the frontier.
            self.selection.last_frontier_error()
        };
        let selection_seconds = t0.elapsed().as_secs_f64();
        if let Some(e) = self.volume.take_error() {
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
        let (mesh, active) = self.extract(scratch, &changes);
        if let Some(e) = self.volume.take_error() {
            // Values decoded during the failed reads are wrong: forget every
            // surface and value made from them.
            self.cube_cache.clear();
            self.shown = PagedAtomics::new(self.lattice.padded);
            for d in &self.decoders {
                d.lock().expect("decoder lock").clear_cache();
            }
            return Err(e);
        }
        self.mesh = mesh;
        Ok(FrameStats {
            selection: selection_stats,
            active_leaves: active,
            triangles: self.mesh.triangle_count(),
            vertices: self.mesh.vertex_count(),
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

    /// `λ(x)` for every vertex of the cubes about to be marched (`dirty`):
    /// the largest level among the split diamonds whose children contain `x`
    /// (the centre and the vertices of its tetrahedra). That equals the
    /// finest leaf level around `x`: every leaf was created by splitting its
    /// newest vertex's diamond, and every child of a split diamond that holds
    /// `x` has a leaf descendant holding `x`.
    ///
    /// Only dirty cubes read these levels (clean cubes keep their surfaces),
    /// so only their vertices are reset, and only diamonds whose box
    /// `c ± h` meets a dirty cube are applied; levels elsewhere may be stale
    /// until their cube is marched again, when they are reset first.
    fn compute_display_levels(&self, dirty: &[bool]) {
        let lattice = &self.lattice;
        let m = lattice.roots;
        let side = 1usize << lattice.octaves;
        // Every cube dirty: the caller starts from fresh (zero) pages.
        let every = dirty.iter().all(|&d| d);
        if !every {
            // The closed box of every dirty cube.
            for c in (0..dirty.len()).filter(|&c| dirty[c]) {
                let lo = [c % m[0], c / m[0] % m[1], c / (m[0] * m[1])].map(|k| (k * side) as u32);
                let hi = lo.map(|l| l + side as u32);
                self.display_level
                    .for_each_in_box(lo, hi, |l| l.store(0, AtomicOrdering::Relaxed));
            }
        }
        let meets_dirty = |c: [u32; 3], h: u32| {
            let range = |i: usize| {
                let (lo, hi) = (c[i].saturating_sub(h) as usize, (c[i] + h) as usize);
                (
                    lo.div_ceil(side).saturating_sub(1),
                    (hi / side).min(m[i] - 1),
                )
            };
            let ((x0, x1), (y0, y1), (z0, z1)) = (range(0), range(1), range(2));
            (z0..=z1)
                .any(|z| (y0..=y1).any(|y| (x0..=x1).any(|x| dirty[x + m[0] * (y + m[1] * z)])))
        };
        self.selection.split_keys().par_iter().for_each(|&k| {
            let c = unkey(k);
            let level = lattice.level_of(c);
            let h = lattice.level_step(level).half_stride();
            if !every && !meets_dirty(c, h) {
                return;
            }
            let lv = level as u8;
            self.display_level
                .entry(c)
                .fetch_max(lv, AtomicOrdering::Relaxed);
            for d in vertex_offsets(odd_axes(c, h)) {
                let p = [0, 1, 2].map(|i| c[i] as i64 + d[i] as i64 * h as i64);
                if lattice.contains(p) {
                    self.display_level
                        .entry(p.map(|x| x as u32))
                        .fetch_max(lv, AtomicOrdering::Relaxed);
                }
            }
        });
    }

    /// Marches the leaves whose range can hold the isovalue (the others are
    /// provably empty), root cube by root cube in parallel; returns the mesh
    /// and the number of leaves marched. Each cube's surface is kept while
    /// nothing in it changes, so a frame re-marches only the cubes its
    /// splits and merges touch.
    fn extract(&mut self, scratch: bool, changes: &[[u32; 3]]) -> (Mesh, usize) {
        let lattice = self.lattice;
        let cubes = lattice.roots[0] * lattice.roots[1] * lattice.roots[2];
        let iso = self.params.iso;
        let all = scratch || self.cached_iso != Some(iso) || self.cube_cache.len() != cubes;
        let dirty = if all {
            vec![true; cubes]
        } else {
            self.dirty_cubes(changes)
        };
        if !all && !dirty.contains(&true) {
            // Nothing changed: the same surface.
            let active = self.cube_cache.iter().map(|p| p.1).sum();
            return (std::mem::take(&mut self.mesh), active);
        }
        if dirty.iter().all(|&d| d) {
            // Every level is recomputed: start from zero pages (which also
            // frees the pages of vertices the mesh has left).
            self.display_level = PagedAtomics::new(lattice.padded);
        }
        self.compute_display_levels(&dirty);
        let finest = lattice.finest_level();
        let inv_spacing = self.spacing.map(|s| (1.0 / s) as f32);
        let r = self.refinement();
        let roots = self.selection.roots();
        let fresh: Vec<(usize, (SurfaceBuilder, usize))> = (0..cubes)
            .into_par_iter()
            .filter(|&c| dirty[c])
            .map(|c| {
                let worker = rayon::current_thread_index().unwrap_or(0) % self.decoders.len();
                let mut decoder = self.decoders[worker].lock().expect("decoder lock");
                let mut builder = SurfaceBuilder::new();
                let mut active = 0;
                // Roots come 6 per cube, cubes x fastest.
                self.selection
                    .for_each_leaf_below(&roots[6 * c..6 * c + 6], |t| {
                        // A leaf below the finest level is split by the diamond
                        // of its longest edge, whose range covers every value the
                        // leaf's vertices can show.
                        if tet_level(&lattice, t) < finest && !r.range_holds(split_vertex(t), iso) {
                            return;
                        }
                        active += 1;
                        let v = t.map(|p| {
                            let level = self
                                .display_level
                                .get(p)
                                .map_or(0, |l| l.load(AtomicOrdering::Relaxed))
                                as u64;
                            let cached = self
                                .shown
                                .get(p)
                                .map_or(0, |s| s.load(AtomicOrdering::Relaxed));
                            if cached >> 32 == level + 1 {
                                return f32::from_bits(cached as u32);
                            }
                            let value = decoder.value(p, level as u32);
                            // Two cubes may decode a shared vertex at once;
                            // both store the same word.
                            self.shown.entry(p).store(
                                (level + 1) << 32 | value.to_bits() as u64,
                                AtomicOrdering::Relaxed,
                            );
                            value
                        });
                        builder.add_tet(&lattice, t, &v, iso, inv_spacing);
                    });
                // The edge index is only needed while marching.
                builder.vertex_of_edge = HashMap::new();
                (c, (builder, active))
            })
            .collect();
        if all {
            self.cube_cache = (0..cubes).map(|_| (SurfaceBuilder::new(), 0)).collect();
        }
        for (c, part) in fresh {
            self.cube_cache[c] = part;
        }
        self.cached_iso = Some(iso);
        let active = self.cube_cache.iter().map(|p| p.1).sum();
        let side = 1u64 << lattice.octaves;
        let padded = lattice.padded.map(|n| n as u64);
        // An edge on a cube face has both ends on the same face plane.
        let on_face = |k: &EdgeKey| {
            let coords = |i: u64| {
                [
                    i % padded[0],
                    i / padded[0] % padded[1],
                    i / (padded[0] * padded[1]),
                ]
            };
            let (a, b) = (coords(k.0), coords(k.1));
            (0..3).any(|i| a[i] == b[i] && a[i] % side == 0)
        };
        let parts: Vec<&SurfaceBuilder> = self.cube_cache.iter().map(|p| &p.0).collect();
        let merged = SurfaceBuilder::join(&parts, on_face);
        (
            merged.finish_placed(&self.lattice, self.spacing, self.origin),
            active,
        )
    }

    /// The root cubes a frame's splits and merges touch: a change at a
    /// diamond centre `c` of half-stride `h` alters leaves only inside its
    /// diamond and display levels only at its vertices, all within `c ± h`
    /// per axis; every cube whose closed box meets that range is re-marched.
    fn dirty_cubes(&self, changes: &[[u32; 3]]) -> Vec<bool> {
        let lattice = &self.lattice;
        let m = lattice.roots;
        let side = 1u64 << lattice.octaves;
        let mut dirty = vec![false; m[0] * m[1] * m[2]];
        for c in changes {
            let h = lattice.level_step(lattice.level_of(*c)).half_stride() as u64;
            let range = |i: usize| {
                let (lo, hi) = ((c[i] as u64).saturating_sub(h), c[i] as u64 + h);
                // Cube k spans [k·side, (k+1)·side].
                let k0 = lo.div_ceil(side).saturating_sub(1) as usize;
                let k1 = ((hi / side) as usize).min(m[i] - 1);
                k0..=k1
            };
            for z in range(2) {
                for y in range(1) {
                    for x in range(0) {
                        dirty[x + m[0] * (y + m[1] * z)] = true;
                    }
                }
            }
        }
        dirty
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
