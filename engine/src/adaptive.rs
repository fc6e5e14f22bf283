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

use crate::camera::Camera;
use crate::diamond::{key, split_vertex, tet_level, Tet};
use crate::diamond_meta::DiamondMeta;
use crate::encoded::EncodedVolume;
use crate::isosurface::SurfaceBuilder;
use crate::local_decode::LocalDecoder;
use crate::mesh::Mesh;
use crate::selection::{Refinement, Selection, SelectionParams, SelectionStats};
use hashbrown::HashMap;
use std::sync::Arc;
use std::time::Instant;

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
}

pub struct AdaptiveEngine {
    encoded: Arc<EncodedVolume>,
    meta: Arc<DiamondMeta>,
    decoder: LocalDecoder<Arc<EncodedVolume>>,
    params: SelectionParams,
    selection: Selection,
    mesh: Mesh,
    /// Decoder cache entries beyond which the cache is cleared between frames.
    cache_limit: usize,
}

impl AdaptiveEngine {
    pub fn new(
        encoded: Arc<EncodedVolume>,
        meta: Arc<DiamondMeta>,
        params: SelectionParams,
    ) -> Self {
        let selection = Selection::new(&encoded.lattice);
        let cache_limit = (encoded.lattice.padded_len() / 4).max(1 << 20);
        AdaptiveEngine {
            decoder: LocalDecoder::new(encoded.clone()),
            encoded,
            meta,
            params,
            selection,
            mesh: Mesh::default(),
            cache_limit,
        }
    }

    /// Encodes `volume`'s metadata in memory: the convenient constructor for
    /// an encoded volume without stored metadata.
    pub fn from_encoded(encoded: EncodedVolume, params: SelectionParams) -> Self {
        let meta = DiamondMeta::compute(&encoded);
        AdaptiveEngine::new(Arc::new(encoded), Arc::new(meta), params)
    }

    pub fn params(&self) -> SelectionParams {
        self.params
    }

    /// New isovalue, τ or budget; the next update adapts the selection.
    pub fn set_params(&mut self, params: SelectionParams) {
        self.params = params;
    }

    pub fn encoded(&self) -> &EncodedVolume {
        &self.encoded
    }

    pub fn meta(&self) -> &DiamondMeta {
        &self.meta
    }

    pub fn selection(&self) -> &Selection {
        &self.selection
    }

    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    fn refinement(&self) -> Refinement<'_> {
        Refinement {
            lattice: &self.encoded.lattice,
            meta: &self.meta,
            spacing: self.encoded.spacing,
            origin: self.encoded.origin,
        }
    }

    /// Updates the selection from the previous frame's and extracts the mesh.
    pub fn update(&mut self, camera: &Camera) -> (&Mesh, FrameStats) {
        self.frame(camera, false)
    }

    /// Selects from the coarsest mesh (no frame coherence) and extracts.
    pub fn update_from_scratch(&mut self, camera: &Camera) -> (&Mesh, FrameStats) {
        self.frame(camera, true)
    }

    fn frame(&mut self, camera: &Camera, scratch: bool) -> (&Mesh, FrameStats) {
        let view = camera.view_params();
        let t0 = Instant::now();
        let selection_stats = {
            let r = Refinement {
                lattice: &self.encoded.lattice,
                meta: &self.meta,
                spacing: self.encoded.spacing,
                origin: self.encoded.origin,
            };
            if scratch {
                let mut stats = SelectionStats::default();
                self.selection = Selection::from_scratch(&r, &view, &self.params, &mut stats);
                stats
            } else {
                self.selection.update(&r, &view, &self.params)
            }
        };
        let max_projected_error =
            self.selection
                .max_frontier_error(&self.refinement(), &view, self.params.iso);
        let selection_seconds = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let reads_before = self.decoder.coefficient_reads();
        if self.decoder.cache_len() > self.cache_limit {
            self.decoder.clear_cache();
        }
        let (mesh, active) = self.extract();
        self.mesh = mesh;
        let stats = FrameStats {
            selection: selection_stats,
            active_leaves: active,
            triangles: self.mesh.triangle_count(),
            vertices: self.mesh.vertex_count(),
            coefficient_reads: self.decoder.coefficient_reads() - reads_before,
            max_projected_error,
            selection_seconds,
            extraction_seconds: t1.elapsed().as_secs_f64(),
        };
        (&self.mesh, stats)
    }

    /// The leaf tetrahedra whose range can hold the isovalue (others are
    /// provably empty), with the display level of every leaf vertex.
    fn active_leaves(&self) -> (Vec<Tet>, HashMap<u64, u32>) {
        let lattice = &self.encoded.lattice;
        let finest = lattice.finest_level();
        let r = self.refinement();
        let mut lambda: HashMap<u64, u32> = HashMap::new();
        let mut active = Vec::new();
        self.selection.for_each_leaf(lattice, |t| {
            let level = tet_level(lattice, t);
            for &p in t {
                let e = lambda.entry(key(p)).or_insert(0);
                *e = (*e).max(level);
            }
            // A leaf below the finest level is split by the diamond of its
            // longest edge, whose range covers every value the leaf's
            // vertices can show.
            if level == finest || r.range_holds(split_vertex(t), self.params.iso) {
                active.push(*t);
            }
        });
        (active, lambda)
    }

    fn extract(&mut self) -> (Mesh, usize) {
        let (active, lambda) = self.active_leaves();
        let lattice = self.encoded.lattice;
        let inv_spacing = self.encoded.spacing.map(|s| (1.0 / s) as f32);
        let iso = self.params.iso;
        let mut builder = SurfaceBuilder::new();
        for t in &active {
            let v = t.map(|p| self.decoder.value(p, lambda[&key(p)]));
            builder.add_tet(&lattice, t, &v, iso, inv_spacing);
        }
        (builder.finish(&self.encoded), active.len())
    }

    /// The display level `λ(x)` of every vertex of the current leaf mesh.
    pub fn display_levels(&self) -> HashMap<[u32; 3], u32> {
        let lattice = &self.encoded.lattice;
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
        self.decoder.value(p, level)
    }
}
