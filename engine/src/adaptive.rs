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
use crate::diamond::unkey;
use crate::diamond::{split_vertex, tet_level};
use crate::diamond_meta::DiamondMeta;
use crate::diamond_meta::{odd_axes, vertex_offsets};
use crate::encoded::EncodedVolume;
use crate::isosurface::{EdgeKey, SurfaceBuilder};
use crate::local_decode::LocalDecoder;
use crate::mesh::Mesh;
use crate::selection::{Refinement, Selection, SelectionParams, SelectionStats};
use hashbrown::HashMap;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering as AtomicOrdering};
use std::sync::{Arc, Mutex};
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
    /// One decoder (and cache) per worker thread, kept across frames.
    decoders: Vec<Mutex<LocalDecoder<Arc<EncodedVolume>>>>,
    /// `λ(x)` of the current leaf mesh per padded vertex (0 off the mesh).
    display_level: Vec<AtomicU8>,
    /// The last value shown at each vertex, packed as `(level + 1) << 32 |
    /// value bits` (0: none). Values depend only on the data and the level,
    /// so from frame to frame only vertices whose level changed are decoded.
    shown: Vec<AtomicU64>,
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

impl AdaptiveEngine {
    pub fn new(
        encoded: Arc<EncodedVolume>,
        meta: Arc<DiamondMeta>,
        params: SelectionParams,
    ) -> Self {
        let selection = Selection::new(&encoded.lattice);
        let cache_limit = (encoded.lattice.padded_len() / 4).max(1 << 20);
        let workers = rayon::current_num_threads().max(1);
        AdaptiveEngine {
            decoders: (0..workers)
                .map(|_| Mutex::new(LocalDecoder::new(encoded.clone())))
                .collect(),
            display_level: (0..encoded.lattice.padded_len())
                .map(|_| AtomicU8::new(0))
                .collect(),
            shown: (0..encoded.lattice.padded_len())
                .map(|_| AtomicU64::new(0))
                .collect(),
            encoded,
            meta,
            params,
            selection,
            mesh: Mesh::default(),
            cache_limit,
            cube_cache: Vec::new(),
            cached_iso: None,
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
        let reads_before = self.coefficient_reads();
        for d in &self.decoders {
            let mut d = d.lock().expect("decoder lock");
            if d.cache_len() > self.cache_limit {
                d.clear_cache();
            }
        }
        let changes = self.selection.take_changes();
        let (mesh, active) = self.extract(scratch, &changes);
        self.mesh = mesh;
        let stats = FrameStats {
            selection: selection_stats,
            active_leaves: active,
            triangles: self.mesh.triangle_count(),
            vertices: self.mesh.vertex_count(),
            coefficient_reads: self.coefficient_reads() - reads_before,
            max_projected_error,
            selection_seconds,
            extraction_seconds: t1.elapsed().as_secs_f64(),
        };
        (&self.mesh, stats)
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
        let lattice = &self.encoded.lattice;
        let m = lattice.roots;
        let side = 1usize << lattice.octaves;
        let every = dirty.iter().all(|&d| d);
        if every {
            self.display_level
                .par_iter()
                .for_each(|l| l.store(0, AtomicOrdering::Relaxed));
        } else {
            // The closed box of every dirty cube, one z-plane at a time.
            let boxes: Vec<(usize, usize)> = (0..dirty.len())
                .filter(|&c| dirty[c])
                .flat_map(|c| (0..=side).map(move |dz| (c, dz)))
                .collect();
            boxes.par_iter().for_each(|&(c, dz)| {
                let (cx, cy, cz) = (c % m[0], c / m[0] % m[1], c / (m[0] * m[1]));
                let z = (cz * side + dz) as u32;
                for y in (cy * side)..=(cy * side + side) {
                    let start = lattice.index([(cx * side) as u32, y as u32, z]);
                    for l in &self.display_level[start..=start + side] {
                        l.store(0, AtomicOrdering::Relaxed);
                    }
                }
            });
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
            self.display_level[lattice.index(c)].fetch_max(lv, AtomicOrdering::Relaxed);
            for d in vertex_offsets(odd_axes(c, h)) {
                let p = [0, 1, 2].map(|i| c[i] as i64 + d[i] as i64 * h as i64);
                if lattice.contains(p) {
                    let i = lattice.index(p.map(|x| x as u32));
                    self.display_level[i].fetch_max(lv, AtomicOrdering::Relaxed);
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
        let lattice = self.encoded.lattice;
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
        self.compute_display_levels(&dirty);
        let finest = lattice.finest_level();
        let inv_spacing = self.encoded.spacing.map(|s| (1.0 / s) as f32);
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
                            let i = lattice.index(p);
                            let level = self.display_level[i].load(AtomicOrdering::Relaxed) as u64;
                            let cached = self.shown[i].load(AtomicOrdering::Relaxed);
                            if cached >> 32 == level + 1 {
                                return f32::from_bits(cached as u32);
                            }
                            let value = decoder.value(p, level as u32);
                            // Two cubes may decode a shared vertex at once;
                            // both store the same word.
                            self.shown[i].store(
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
        (merged.finish(&self.encoded), active)
    }

    /// The root cubes a frame's splits and merges touch: a change at a
    /// diamond centre `c` of half-stride `h` alters leaves only inside its
    /// diamond and display levels only at its vertices, all within `c ± h`
    /// per axis; every cube whose closed box meets that range is re-marched.
    fn dirty_cubes(&self, changes: &[[u32; 3]]) -> Vec<bool> {
        let lattice = &self.encoded.lattice;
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
        self.decoders[0]
            .lock()
            .expect("decoder lock")
            .value(p, level)
    }
}
