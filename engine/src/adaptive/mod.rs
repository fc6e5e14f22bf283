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
//! per-vertex state (display levels; shown values and gradients, in dense
//! records: `shown_table`) is found through pages allocated on first touch
//! ([`crate::decode::paged`]), so it costs memory only where meshes have
//! been.
//!
//! The parts: `source` ([`VolumeSource`] and its implementations), this
//! file (the [`AdaptiveEngine`] and its API), `frame` (one update: the
//! selection, the prefetch, the extraction), `shown_table` (the values and
//! gradients kept per vertex), `levels` (the display levels `λ(x)`) and
//! `extraction` (the blocks re-marched and the live mesh edited).

use crate::camera::Camera;
use crate::decode::local_decode::LocalDecoder;
use crate::decode::paged::PagedAtomics;
use crate::diamond::bounds::DiamondMeta;
use crate::diamond::tet_level;
use crate::error::Result;
use crate::mesh::Mesh;
use crate::selection::{Refinement, Selection, SelectionParams, SelectionStats};
use crate::store::disk_volume::DiskVolume;
use crate::surface::extraction_blocks::BlockLayout;
use crate::surface::gradient::GradientStencil;
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use extraction::MeshOutput;
use hashbrown::HashMap;
use shown_table::ShownTable;
use std::path::Path;
use std::sync::atomic::AtomicU8;
use std::sync::{Arc, Mutex};

mod bulk_values;
mod extraction;
mod frame;
mod levels;
mod shown_table;
mod source;
#[cfg(test)]
mod twin_frames;

pub use source::{InMemory, VolumeSource};

/// Figures of one frame.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct FrameStats {
    /// The selection update's figures.
    pub selection: SelectionStats,
    /// Leaf tetrahedra whose range holds the isovalue (the ones marched).
    pub active_leaves: usize,
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Vertices of the mesh some block uses.
    pub vertices: usize,
    /// Coefficients read from the store during this frame (by the local
    /// decoders, each once, and every one by a bulk decoding pass).
    pub coefficient_reads: u64,
    /// Largest projected error (pixels) among unsplit diamonds that are in
    /// view and whose range holds the isovalue.
    pub max_projected_error: f64,
    /// Wall time of the selection (and prefetch), seconds.
    pub selection_seconds: f64,
    /// Wall time of the decoding and extraction, seconds.
    pub extraction_seconds: f64,
    /// Where the extraction's time went.
    pub extraction_phases: ExtractionPhases,
    /// Chunks a progressive frame found missing and requested: while not
    /// 0, the selection may still change with a fixed camera (call update
    /// again); 0 means the frame equals the blocking one. Always 0 for
    /// blocking sources.
    pub pending_chunks: usize,
}

/// The parts of a frame's extraction, wall seconds each (the rest of
/// [`FrameStats::extraction_seconds`] is the frame's bookkeeping).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ExtractionPhases {
    /// The display levels of the points a change touched (of every point
    /// when the frame rebuilds).
    pub levels: f64,
    /// The shown values and gradients decoded in bulk before a rebuild over
    /// coefficients in memory (0 in other frames).
    pub bulk_values: f64,
    /// The blocks marched; in a frame editing the mesh block by block, with
    /// their surfaces applied to it beside the march.
    pub march: f64,
    /// The mesh rebuilt from every block's surface, in a frame re-marching
    /// every block (0 in other frames).
    pub mesh: f64,
}

/// The adaptive engine over a source `V`: the selection, the per-vertex
/// display levels and shown values, and the live mesh, kept frame to frame.
pub struct AdaptiveEngine<V: VolumeSource = InMemory> {
    volume: V,
    lattice: Lattice,
    spacing: [f64; 3],
    origin: [f64; 3],
    /// One decoder (and cache) per worker thread, kept across frames.
    decoders: Vec<Mutex<LocalDecoder<V::Coefficients>>>,
    /// One set of march arrays per worker thread, kept across frames.
    march_scratch: Vec<Mutex<extraction::MarchScratch>>,
    /// `λ(x)` of the current leaf mesh per padded vertex (0 off the mesh).
    /// This table and `shown` are over the padded grid, so a vertex's
    /// `Slot` in one is its slot in the other.
    display_level: PagedAtomics<AtomicU8>,
    /// The last value shown at each vertex and the gradient last computed
    /// there, each with its level. Values depend only on the data and the
    /// level, so from frame to frame only vertices whose level changed are
    /// decoded.
    shown: ShownTable,
    /// The central differences of the vertex normals.
    gradients: GradientStencil,
    params: SelectionParams,
    selection: Selection,
    /// Decoder cache entries beyond which the cache is cleared between frames.
    cache_limit: usize,
    /// The mesh edited in place and what the extraction keeps per block.
    out: MeshOutput,
    layout: BlockLayout,
    /// The isovalue the kept surfaces were made for (`None`: nothing kept).
    cached_iso: Option<f32>,
    /// Whether frames keep leaves (off only to test the kept path against
    /// the walk).
    keeps_leaves: bool,
    /// Whether rebuilds over in-memory coefficients decode the shown values
    /// in bulk (off only to test the bulk pass against the local decoder).
    bulk_values: bool,
    /// Coefficients the bulk passes have read (each reads them all).
    bulk_reads: u64,
    /// Fewest jobs of a camera step's segments, each applied to the live
    /// mesh while the next is marched (changed only to test the pipeline).
    segment_jobs: usize,
    /// The extraction's leaf-filter answers of a source whose bounds are
    /// read from chunks (`1 + holds` per diamond centre, 0 for none), for
    /// the isovalue `holds_iso`: the walk asks each diamond once per
    /// tetrahedron around it, and an answer from bounds at hand never
    /// changes for the isovalue.
    holds_memo: PagedAtomics<AtomicU8>,
    holds_iso: Option<f32>,
}

impl AdaptiveEngine<InMemory> {
    /// An engine over an encoded volume and its metadata in memory.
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

    /// The encoded volume.
    pub fn encoded(&self) -> &EncodedVolume {
        &self.volume.encoded
    }

    /// The diamonds' metadata.
    pub fn meta(&self) -> &DiamondMeta {
        &self.volume.meta
    }

    /// Updates the selection from the previous frame's and extracts the mesh.
    pub fn update(&mut self, camera: &Camera) -> (&Mesh, FrameStats) {
        let stats = self
            .frame(camera, false)
            .expect("in-memory frames cannot fail");
        (self.out.live.mesh(), stats)
    }

    /// Selects from the coarsest mesh (no frame coherence) and extracts.
    pub fn update_from_scratch(&mut self, camera: &Camera) -> (&Mesh, FrameStats) {
        let stats = self
            .frame(camera, true)
            .expect("in-memory frames cannot fail");
        (self.out.live.mesh(), stats)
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

    /// The store the engine reads.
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
            march_scratch: (0..workers).map(|_| Mutex::default()).collect(),
            display_level: PagedAtomics::new(lattice.padded),
            shown: ShownTable::new(lattice.padded),
            gradients: GradientStencil::new(&lattice, spacing),
            spacing,
            origin,
            lattice,
            volume,
            params,
            selection,
            cache_limit,
            out: MeshOutput::new(spacing, origin),
            layout: BlockLayout::new(&lattice),
            cached_iso: None,
            keeps_leaves: true,
            bulk_values: true,
            bulk_reads: 0,
            segment_jobs: extraction::SEGMENT_JOBS,
            holds_memo: PagedAtomics::new(lattice.padded),
            holds_iso: None,
        }
    }

    /// The isovalue, τ and budget the engine refines for.
    pub fn params(&self) -> SelectionParams {
        self.params
    }

    /// New isovalue, τ or budget; the next update adapts the selection.
    pub fn set_params(&mut self, params: SelectionParams) {
        self.params = params;
    }

    /// The source.
    pub fn volume(&self) -> &V {
        &self.volume
    }

    /// The lattice of the source.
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
        Ok((self.out.live.mesh(), stats))
    }

    /// [`AdaptiveEngine::try_update`] from the coarsest mesh.
    pub fn try_update_from_scratch(&mut self, camera: &Camera) -> Result<(&Mesh, FrameStats)> {
        let stats = self.frame(camera, true)?;
        Ok((self.out.live.mesh(), stats))
    }

    /// The current selection.
    pub fn selection(&self) -> &Selection {
        &self.selection
    }

    /// The current mesh. Between frames it may hold vertices no triangle
    /// uses (see [`crate::surface::live_mesh`]).
    pub fn mesh(&self) -> &Mesh {
        self.out.live.mesh()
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
