//! The block extraction (DESIGN §4 values, blocks of
//! [`crate::surface::extraction_blocks`]): the blocks a frame's splits and
//! merges touched (every block after a rebuild or a new isovalue) are
//! re-marched in parallel, each leaf with the values its display levels
//! give, and their surfaces replace the old ones in the live mesh; a block
//! reaching beyond the original box is clipped to it on its own, its clip
//! vertices keyed by the mesh edge they cut, so that neighbours share them.

use super::shown_table::ShownRecord;
use super::{AdaptiveEngine, ExtractionPhases, VolumeSource};
use crate::decode::local_decode::LocalDecoder;
use crate::decode::paged::{PagedAtomics, Slot};
use crate::diamond::{Diamond, Point, Tet};
use crate::error::Result;
use crate::selection::DiamondBounds;
use crate::surface::block_leaves::{
    self, BlockLeaves, BlockLeavesBuilder, VertexFields, WalkContext,
};
use crate::surface::extraction_blocks::{
    for_each_leaf_where, leaf_may_hold, BlockNow, LatticeBox, Leaf,
};
use crate::surface::gradient::cube_spacing;
use crate::surface::isosurface::{clip_to_box_keyed, EdgeKey, SurfaceBuilder, VertexKey};
use crate::surface::live_mesh::{BlockSurface, LiveMesh};
use hashbrown::{HashMap, HashSet};
use rayon::prelude::*;
use std::sync::atomic::Ordering as AtomicOrdering;
use std::time::Instant;

impl<V: VolumeSource> AdaptiveEngine<V> {
    /// The block ids a frame's changes touch, once each (see
    /// [`crate::surface::extraction_blocks`]): `changes` are the diamonds
    /// split or merged, `relevelled` the points whose display level
    /// changed. Also lists, for the kept leaves, which changes each block
    /// holds and which of its vertices changed level.
    fn mark_changes(&self, changes: &[Point], relevelled: &[Point]) -> Marks {
        let roots = self.selection.roots();
        let layout = self.layout;
        // The blocks of each change and point, in order (found in parallel
        // when there are many).
        let of_change = |&c: &Point| {
            let mut marks = Vec::new();
            // The diamond's tetrahedra are `level − 1` bisections below the
            // roots.
            if self.lattice.level_of(c) > layout.depth() {
                layout.blocks_containing(&self.selection, roots, c, |id| marks.push((id, Some(c))));
                return marks;
            }
            let d = Diamond::new(&self.lattice, c).expect("changed diamonds are diamonds");
            for t in d.tetrahedra() {
                if let Some((root, heap)) = layout.locate(roots, &t) {
                    marks.push((layout.block_id(root, heap), None));
                    if (2 * heap).ilog2() <= layout.depth() {
                        marks.push((layout.block_id(root, 2 * heap), None));
                        marks.push((layout.block_id(root, 2 * heap + 1), None));
                    }
                }
            }
            marks
        };
        let of_point = |&p: &Point| {
            let mut marks = Vec::new();
            layout.blocks_containing(&self.selection, roots, p, |id| marks.push((id, p)));
            marks
        };
        let changed: Vec<(u32, Option<Point>)> = flat_map_maybe_par(changes, of_change);
        let relevels: Vec<(u32, Point)> = flat_map_maybe_par(relevelled, of_point);
        let mut seen: HashSet<u32> = HashSet::new();
        let ids = (changed.iter().map(|m| m.0))
            .chain(relevels.iter().map(|m| m.0))
            .filter(|&id| seen.insert(id))
            .collect();
        Marks {
            ids,
            changed,
            relevels,
        }
    }

    /// Tells the kept leaves of the marked blocks what changed: the
    /// diamonds split or merged inside them (walked again before their next
    /// march; a block that appeared or vanished keeps nothing) and their
    /// vertices' new display levels.
    fn update_kept(&mut self, marks: &Marks) {
        if self.out.kept.is_empty() {
            return;
        }
        for &(id, change) in &marks.changed {
            if let Some(k) = self.out.kept[id as usize].as_mut() {
                match change {
                    Some(c) => k.changed(c),
                    None => k.stale(),
                }
            }
        }
        // Per block, its relevelled vertices, applied by the block's march
        // (in one pass over the block, on the thread that marches it).
        let mut relevels: Vec<(u32, Point, u8)> = marks
            .relevels
            .iter()
            .filter(|(id, _)| self.out.kept[*id as usize].is_some())
            .map(|&(id, p)| (id, p, self.display_level_of(p) as u8))
            .collect();
        relevels.sort_unstable();
        for run in relevels.chunk_by(|a, b| a.0 == b.0) {
            if let Some(k) = self.out.kept[run[0].0 as usize].as_mut() {
                k.relevelled(run.iter().map(|&(_, p, level)| (p, level)));
            }
        }
    }

    /// Marches one leaf into `builder` if its range can hold the isovalue
    /// (the others are provably empty); returns whether it did.
    fn march_leaf(
        &self,
        decoder: &mut LocalDecoder<V::Coefficients>,
        builder: &mut SurfaceBuilder,
        (t, level, split): &Leaf,
    ) -> bool {
        let lattice = &self.lattice;
        let iso = self.params.iso;
        let holds = |m| self.leaf_filter(m, iso);
        if !leaf_may_hold(*level, *split, lattice.finest_level(), holds) {
            return false;
        }
        // The vertices' entries, located once for the per-vertex tables.
        // (Written out: the array maps' closures were not inlined.)
        let slot = |j: usize| self.shown.slot(t[j]);
        let slots = [slot(0), slot(1), slot(2), slot(3)];
        let level = |j: usize| self.display_level_in(slots[j]);
        let levels = [level(0), level(1), level(2), level(3)];
        let record = |j: usize| self.shown.get_at(slots[j]);
        let records = [record(0), record(1), record(2), record(3)];
        let mut value =
            |j: usize| self.shown_value_in(decoder, t[j], (slots[j], records[j]), levels[j], true);
        let v = [value(0), value(1), value(2), value(3)];
        builder.add_tet(lattice, t, &v, iso, &self.gradients, |j| {
            self.shown_gradient_in(decoder, t[j], (slots[j], records[j]), levels[j], v[j])
        });
        true
    }

    /// [`DiamondBounds::may_hold`] of `m` for the extraction's leaf filter:
    /// for bounds read from chunks, the kept answer when there is one, else
    /// asked and kept if it came from bounds at hand.
    #[inline]
    fn leaf_filter(&self, m: Point, iso: f32) -> bool {
        let bounds = self.volume.bounds();
        if <V::Bounds as DiamondBounds>::PURE {
            return bounds.may_hold(&self.lattice, m, iso);
        }
        let slot = self.holds_memo.slot(m);
        if let Some(kept) = self.holds_memo.get_at(slot) {
            match kept.load(AtomicOrdering::Relaxed) {
                0 => {}
                answer => return answer == 2,
            }
        }
        match bounds.resident_may_hold(&self.lattice, m, iso) {
            Some(holds) => {
                self.holds_memo
                    .entry_at(slot)
                    .store(1 + holds as u8, AtomicOrdering::Relaxed);
                holds
            }
            None => true,
        }
    }

    /// Starts the leaf filter's kept answers afresh when the isovalue
    /// changed or they hold more than a tenth of the source's limit for
    /// remembered values.
    fn renew_leaf_filter(&mut self, iso: f32) {
        if <V::Bounds as DiamondBounds>::PURE {
            return;
        }
        let full = self.holds_memo.allocated_bytes() > self.volume.shown_limit_bytes() / 10;
        if self.holds_iso != Some(iso) || full {
            self.holds_memo = PagedAtomics::new(self.lattice.padded);
            self.holds_iso = Some(iso);
        }
    }

    /// `∇A_level` at `p` (value `value`), from the frame-to-frame cache
    /// when it holds that level's (the gradient does not depend on the
    /// isovalue), else by central differences.
    fn shown_gradient(
        &self,
        decoder: &mut LocalDecoder<V::Coefficients>,
        p: Point,
        level: u32,
        value: f32,
    ) -> [f32; 3] {
        let slot = self.shown.slot(p);
        self.shown_gradient_in(decoder, p, (slot, self.shown.get_at(slot)), level, value)
    }

    /// [`Self::shown_gradient`] of `p`, whose entries are at `slot` (its
    /// record, if it has one, `record`).
    #[inline]
    fn shown_gradient_in(
        &self,
        decoder: &mut LocalDecoder<V::Coefficients>,
        p: Point,
        (slot, record): (Slot, Option<&ShownRecord>),
        level: u32,
        value: f32,
    ) -> [f32; 3] {
        if let Some(g) = record.and_then(|r| r.gradient(level)) {
            return g;
        }
        let s = cube_spacing(&self.lattice, level);
        let g = self
            .gradients
            .at(p, s, value, |q| self.shown_value(decoder, q, level, false));
        record
            .unwrap_or_else(|| self.shown.entry_at(slot))
            .keep_gradient(level, g);
        g
    }

    /// The display level of vertex `p` (0 where none is recorded).
    #[inline]
    fn display_level_of(&self, p: Point) -> u32 {
        self.display_level_in(self.shown.slot(p))
    }

    /// [`Self::display_level_of`] the vertex whose entries are at `slot`.
    #[inline]
    fn display_level_in(&self, slot: Slot) -> u32 {
        self.display_level
            .get_at(slot)
            .map_or(0, |l| l.load(AtomicOrdering::Relaxed)) as u32
    }

    /// `A_level(p)`: the shown value when it is of that level, else decoded
    /// (and recorded as shown if `record`, for a vertex shown at `level`).
    #[inline]
    fn shown_value(
        &self,
        decoder: &mut LocalDecoder<V::Coefficients>,
        p: Point,
        level: u32,
        record: bool,
    ) -> f32 {
        let slot = self.shown.slot(p);
        self.shown_value_in(decoder, p, (slot, self.shown.get_at(slot)), level, record)
    }

    /// [`Self::shown_value`] of `p`, whose entries are at `slot` (its
    /// record, if it has one, `kept`).
    #[inline(always)]
    fn shown_value_in(
        &self,
        decoder: &mut LocalDecoder<V::Coefficients>,
        p: Point,
        (slot, kept): (Slot, Option<&ShownRecord>),
        level: u32,
        record: bool,
    ) -> f32 {
        if let Some(value) = kept.and_then(|r| r.value(level)) {
            return value;
        }
        let value = decoder.value(p, level);
        if record {
            // Two blocks may decode a shared vertex at once; both store the
            // same word.
            kept.unwrap_or_else(|| self.shown.entry_at(slot))
                .keep_value(level, value);
        }
        value
    }

    /// Re-marches the blocks the frame's splits and merges touched (all of
    /// them after a change of isovalue or from scratch), in parallel, and
    /// replaces their surfaces in the live mesh; returns the number of
    /// leaves marched in the whole mesh and where the time went. The mesh
    /// is left as it was when a read fails.
    pub(super) fn extract(
        &mut self,
        scratch: bool,
        changes: &[Point],
    ) -> Result<(usize, ExtractionPhases)> {
        let layout = self.layout;
        let iso = self.params.iso;
        // A change touching a large part of the mesh (a new τ, the viewer's
        // first refinement from its preview) is several times cheaper
        // rebuilt in bulk than edited block by block.
        let sweeping = changes.len() * REBUILD_FRACTION > self.selection.split_count();
        let relevel_all = scratch || sweeping;
        // A new isovalue changes every block's triangles but only the
        // levels of the frame's splits and merges.
        let all = relevel_all || self.cached_iso != Some(iso);
        let mut phases = ExtractionPhases::default();
        if !all && changes.is_empty() {
            return Ok((self.out.active_total, phases));
        }
        self.renew_leaf_filter(iso);
        let dirty = if relevel_all {
            // Every level is recomputed: start from zero pages (which also
            // frees the pages of vertices the mesh has left).
            timed(&mut phases.levels, || {
                self.display_level = PagedAtomics::new(self.lattice.padded);
                self.compute_display_levels(changes, true);
            });
            if let Some(encoded) = self
                .volume
                .in_memory_coefficients()
                .filter(|_| self.bulk_values)
            {
                if timed(&mut phases.bulk_values, || {
                    self.decode_shown_in_bulk(encoded)
                }) > 0
                {
                    // The pass read every coefficient.
                    self.bulk_reads += self.lattice.padded_len() as u64;
                }
            }
            Vec::new()
        } else {
            let relevelled = timed(&mut phases.levels, || {
                self.compute_display_levels(changes, false)
            });
            if all {
                Vec::new()
            } else {
                let marks = self.mark_changes(changes, &relevelled);
                self.update_kept(&marks);
                marks.ids
            }
        };
        // A camera step keeps the leaves of the blocks it re-marches, for
        // the next steps that touch them again. A frame re-marching every
        // block (a rebuild, a new isovalue) keeps nothing: its next steps
        // touch few of them (and an isovalue drag changes most blocks'
        // leaves every step: keeping them there cost more than it saved).
        if all {
            self.forget_kept();
        }
        let keeping =
            self.keeps_leaves && !all && self.out.kept_bytes <= self.volume.shown_limit_bytes();
        let roots = self.selection.roots();
        let selection = &self.selection;
        let mut job = |id: u32, now: BlockNow| {
            let (beyond, leaves) = match now {
                BlockNow::Below(t) => (layout.beyond(&LatticeBox::of_tet(&t)), Leaves::Below(t)),
                BlockNow::Leaf(l) => (layout.beyond(&LatticeBox::of_tet(&l.0)), Leaves::One(l)),
                // No block now: its surface, if any, goes.
                BlockNow::Gone => (true, Leaves::None),
            };
            let (mut kept, mut reuse) = (None, None);
            if let Some(k) = self.out.kept.get_mut(id as usize).and_then(Option::take) {
                self.out.kept_bytes -= k.bytes();
                if k.answers(iso) && matches!(leaves, Leaves::Below(_)) {
                    kept = Some(k);
                } else {
                    reuse = Some(k);
                }
            }
            Job {
                id,
                beyond,
                leaves,
                kept,
                reuse,
            }
        };
        let mut jobs: Vec<Job> = Vec::new();
        if all {
            let blocks = layout.blocks(selection, roots);
            jobs.extend(blocks.into_iter().map(|(id, now)| job(id, now)));
        } else {
            jobs.extend(
                dirty
                    .iter()
                    .map(|&id| job(id, layout.block_now(selection, roots, id))),
            );
        }
        if keeping && self.out.kept.is_empty() {
            self.out.kept.resize_with(layout.id_count(), || None);
        }
        // The output is taken out while the blocks are marched from `self`.
        let placeholder = MeshOutput::new(self.spacing, self.origin);
        let mut out = std::mem::replace(&mut self.out, placeholder);
        let result = self.march_and_apply(&mut jobs, all, keeping, &mut out, &mut phases);
        self.out = out;
        result?;
        self.out.live.finish_frame();
        self.cached_iso = Some(iso);
        Ok((self.out.active_total, phases))
    }

    /// Marches the jobs and applies their surfaces to `sink`: after a
    /// rebuild (`all`), every surface at once; otherwise block by block in
    /// job order, a segment's surfaces applied on one thread while the
    /// next segment is marched (over coefficients in memory: reads that
    /// cannot fail, so no segment is applied before a failed read is
    /// known). The sink is as it was when a read fails. Sets the march's
    /// and the mesh's times in `phases`.
    fn march_and_apply(
        &self,
        jobs: &mut [Job],
        all: bool,
        keeping: bool,
        out: &mut MeshOutput,
        phases: &mut ExtractionPhases,
    ) -> Result<()> {
        if all {
            let marched = timed(&mut phases.march, || self.march_jobs(jobs, all, keeping));
            if let Some(e) = self.volume.take_error() {
                return Err(e);
            }
            timed(&mut phases.mesh, || {
                // (The live mesh is cleared by its rebuild.)
                out.block_active.clear();
                out.active_total = 0;
                out.clip_keys.clear();
                let mut bulk = Vec::new();
                for m in marched {
                    let (id, surface) = out.record(m);
                    if !surface.triangles.is_empty() {
                        bulk.push((id, surface));
                    }
                }
                // (The surfaces are freed once the live mesh is edited or
                // rebuilt again.)
                out.live.rebuild(bulk);
            });
            return Ok(());
        }
        // (Timed by hand: a failed read returns from inside the loop.)
        let t = Instant::now();
        let segments = if self.volume.in_memory_coefficients().is_some() {
            (jobs.len() / self.segment_jobs).clamp(1, MAX_SEGMENTS)
        } else {
            1
        };
        let mut pending = Vec::new();
        for segment in jobs.chunks_mut(jobs.len().div_ceil(segments).max(1)) {
            let apply = || out.apply(std::mem::take(&mut pending));
            let (_, marched) = rayon::join(apply, || self.march_jobs(segment, all, keeping));
            if let Some(e) = self.volume.take_error() {
                return Err(e);
            }
            pending = marched;
        }
        out.apply(pending);
        phases.march = t.elapsed().as_secs_f64();
        Ok(())
    }

    /// Marches `jobs` in parallel: each block's surface, leaves marched and
    /// kept leaves, in job order (a rebuild's empty blocks left out).
    fn march_jobs(&self, jobs: &mut [Job], all: bool, keeping: bool) -> Vec<MarchedBlock> {
        let layout = self.layout;
        let iso = self.params.iso;
        let unit_depth = block_leaves::unit_depth(&self.lattice, layout.depth());
        let selection = &self.selection;
        let limit = self.lattice.dims.map(|n| (n - 1) as f32);
        // Jobs in chunks: one decoder lock and task per chunk (a rebuild has
        // hundreds of thousands of mostly empty blocks). Only the surfaces
        // that changed something are kept: an empty block that had nothing.
        // Small chunks when there are few jobs (a single-cube volume has
        // 385), so that both threads stay busy.
        let chunk = (jobs.len() / (8 * self.decoders.len())).clamp(1, 64);
        jobs.par_chunks_mut(chunk)
            .flat_map_iter(|chunk| {
                let worker = rayon::current_thread_index().unwrap_or(0) % self.decoders.len();
                let mut decoder = self.decoders[worker].lock().expect("decoder lock");
                let mut scratch = self.march_scratch[worker].lock().expect("scratch lock");
                let MarchScratch {
                    builder,
                    keeper,
                    slots,
                } = &mut *scratch;
                let mut out = Vec::new();
                for job in chunk {
                    let mut active = 0;
                    // A block's vertices off its faces are its own (a
                    // coarse leaf's and a clipped block's are not told).
                    let block = match job.leaves {
                        Leaves::Below(ref t) if !job.beyond => Some(t),
                        _ => None,
                    };
                    builder.set_block(block);
                    match job.leaves {
                        Leaves::One(l) => {
                            active += self.march_leaf(&mut decoder, builder, &l) as u32
                        }
                        Leaves::Below(t) => {
                            let holds = |m| self.leaf_filter(m, iso);
                            let cx = WalkContext {
                                lattice: &self.lattice,
                                selection,
                                iso,
                                unit_depth,
                                holds,
                                level_of: |p| self.display_level_of(p) as u8,
                            };
                            if job.kept.is_none() && keeping {
                                job.kept =
                                    Some(keeper.walk(job.reuse.take(), &cx, t, layout.depth()));
                            }
                            if let Some(kept) = job.kept.as_mut() {
                                keeper.patch(kept, &cx, t, layout.depth());
                                let mut fields = Fields {
                                    engine: self,
                                    decoder: &mut decoder,
                                };
                                active += kept.march(
                                    &self.lattice,
                                    iso,
                                    builder,
                                    &self.gradients,
                                    slots,
                                    &mut fields,
                                );
                            } else {
                                for_each_leaf_where(selection, t, layout.depth(), holds, |l| {
                                    active += self.march_leaf(&mut decoder, builder, l) as u32;
                                })
                            }
                        }
                        Leaves::None => {}
                    }
                    let kept = job.kept.take();
                    if all && active == 0 {
                        debug_assert!(kept.is_none(), "rebuilds keep nothing");
                        continue;
                    }
                    // Taken out at its size; the edge index is only needed
                    // while marching.
                    let surface = if job.beyond {
                        Marched::Beyond(clip_block(builder, limit))
                    } else {
                        Marched::Inside(take_block_surface(builder))
                    };
                    out.push((job.id, surface, active, kept));
                }
                out
            })
            .collect()
    }
}

/// A worker's arrays for marching, kept from chunk to chunk and frame to
/// frame so that they keep their capacity.
#[derive(Default)]
pub(super) struct MarchScratch {
    builder: SurfaceBuilder,
    keeper: BlockLeavesBuilder,
    slots: Vec<u32>,
}

/// The engine's output: the mesh edited in place and what the extraction
/// keeps per block, changed only by the marched surfaces (so taken out of
/// the engine while the blocks are marched).
pub(super) struct MeshOutput {
    /// The mesh, edited in place: a frame replaces the surfaces of the
    /// blocks its splits and merges touched ([`crate::surface::extraction_blocks`]).
    pub(super) live: LiveMesh,
    /// Leaves marched per block id (blocks with any), and their sum.
    block_active: HashMap<u32, u32>,
    active_total: usize,
    /// The live mesh's keys for the clip vertices of blocks reaching beyond
    /// the original box (`(u64::MAX, n)`, which no lattice edge has), so
    /// that blocks clipped apart share them; renumbered when every block is.
    clip_keys: HashMap<ClipKey, EdgeKey>,
    /// Per block id, the leaves a camera step marched there, kept for the
    /// next steps that touch the block ([`crate::surface::block_leaves`]).
    pub(super) kept: Vec<Option<Box<BlockLeaves>>>,
    /// Bytes the kept leaves hold.
    pub(super) kept_bytes: usize,
}

impl MeshOutput {
    /// An empty mesh placed in the world by `spacing` and `origin`.
    pub(super) fn new(spacing: [f64; 3], origin: [f64; 3]) -> Self {
        MeshOutput {
            live: LiveMesh::new(spacing, origin),
            block_active: HashMap::new(),
            active_total: 0,
            clip_keys: HashMap::new(),
            kept: Vec::new(),
            kept_bytes: 0,
        }
    }

    /// Records a marched block's kept leaves and active count; its surface
    /// with the live mesh's keys.
    fn record(&mut self, (id, surface, active, kept): MarchedBlock) -> (u32, BlockSurface) {
        if let Some(k) = kept {
            self.kept_bytes += k.bytes();
            self.kept[id as usize] = Some(k);
        }
        let before = if active > 0 {
            self.block_active.insert(id, active)
        } else {
            self.block_active.remove(&id)
        };
        self.active_total = self.active_total + active as usize - before.unwrap_or(0) as usize;
        let surface = match surface {
            Marched::Inside(surface) => surface,
            Marched::Beyond(clipped) => self.keyed(clipped),
        };
        (id, surface)
    }

    /// Records the marched blocks and replaces their surfaces in the live
    /// mesh, in order.
    fn apply(&mut self, marched: Vec<MarchedBlock>) {
        for m in marched {
            let (id, surface) = self.record(m);
            self.live.replace(id, &surface);
        }
    }

    /// A clipped block's surface with the live mesh's keys: crossings keep
    /// theirs, clip vertices on a mesh edge get the number that edge and
    /// axis have (given on first sight).
    fn keyed(&mut self, clipped: ClippedBlock) -> BlockSurface {
        let next = &mut self.clip_keys;
        let keys = clipped
            .keys
            .into_iter()
            .map(|k| match k? {
                VertexKey::Edge(e) => Some(e),
                VertexKey::Clip(a, b, axis) => {
                    let n = next.len() as u64;
                    Some(*next.entry((a, b, axis)).or_insert((u64::MAX, n)))
                }
            })
            .collect();
        BlockSurface {
            keys,
            seam: Vec::new(),
            positions: clipped.positions,
            normals: clipped.normals,
            triangles: clipped.triangles,
        }
    }
}

/// `f()`, its wall time in seconds put in `seconds`.
fn timed<R>(seconds: &mut f64, f: impl FnOnce() -> R) -> R {
    let t = Instant::now();
    let r = f();
    *seconds = t.elapsed().as_secs_f64();
    r
}

/// A frame whose splits and merges exceed 1/`REBUILD_FRACTION` of the split
/// diamonds rebuilds every block.
const REBUILD_FRACTION: usize = 16;

/// Below this many items a frame's bookkeeping runs on the calling thread
/// (handing small lists to the pool costs more than it saves).
const PARALLEL_ITEMS: usize = 512;

/// The concatenated `f(item)` of `items` in order, in parallel when there
/// are at least [`PARALLEL_ITEMS`].
fn flat_map_maybe_par<T: Sync, R: Send>(
    items: &[T],
    f: impl Fn(&T) -> Vec<R> + Sync + Send,
) -> Vec<R> {
    if items.len() < PARALLEL_ITEMS {
        items.iter().flat_map(f).collect()
    } else {
        items.par_iter().flat_map_iter(f).collect()
    }
}

/// A marched block: its id, surface, leaves marched and kept leaves.
type MarchedBlock = (u32, Marched, u32, Option<Box<BlockLeaves>>);

/// A camera step's jobs go in segments of at least `SEGMENT_JOBS`, at most
/// `MAX_SEGMENTS` of them: each segment's surfaces are applied to the live
/// mesh while the next is marched (fewer jobs march faster in one piece).
pub(super) const SEGMENT_JOBS: usize = 128;
const MAX_SEGMENTS: usize = 8;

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
    /// The block reaches beyond the original box: its surface is clipped.
    beyond: bool,
    leaves: Leaves,
    /// The block's kept leaves, when they answer for the isovalue.
    kept: Option<Box<BlockLeaves>>,
    /// Its stale ones otherwise, whose arrays a new walk reuses.
    reuse: Option<Box<BlockLeaves>>,
}

/// The blocks a frame's changes touch ([`AdaptiveEngine::mark_changes`]).
struct Marks {
    /// Every block touched.
    ids: Vec<u32>,
    /// (block, centre of a diamond split or merged inside it), or (block,
    /// `None`) for a block that appeared or vanished.
    changed: Vec<(u32, Option<Point>)>,
    /// (block, vertex whose display level changed).
    relevels: Vec<(u32, Point)>,
}

/// The values and gradients a kept block's vertices show, from the
/// engine's shown values and a worker's decoder.
struct Fields<'a, 'd, V: VolumeSource> {
    engine: &'a AdaptiveEngine<V>,
    decoder: &'d mut LocalDecoder<V::Coefficients>,
}

impl<V: VolumeSource> VertexFields for Fields<'_, '_, V> {
    fn value(&mut self, p: Point, level: u32) -> f32 {
        self.engine.shown_value(self.decoder, p, level, true)
    }

    fn gradient(&mut self, p: Point, level: u32, value: f32) -> [f32; 3] {
        self.engine.shown_gradient(self.decoder, p, level, value)
    }
}

/// A clip vertex's name: the mesh edge it cuts (its ends' edge keys,
/// smaller first) and the clip axis.
pub(super) type ClipKey = (EdgeKey, EdgeKey, u8);

/// A marched block: inside the original box as the live mesh takes it, or
/// reaching beyond it, clipped, with its vertices' keys.
enum Marched {
    Inside(BlockSurface),
    Beyond(ClippedBlock),
}

/// A block's surface clipped to the original box.
struct ClippedBlock {
    keys: Vec<Option<VertexKey>>,
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
}

/// The surface in `b` clipped to `x_i ≤ limit_i`; `b` is emptied for the
/// next block.
fn clip_block(b: &mut SurfaceBuilder, limit: [f32; 3]) -> ClippedBlock {
    let keys = b.keys.iter().map(|&k| Some(VertexKey::Edge(k))).collect();
    let ((positions, normals, triangles), keys) = clip_to_box_keyed(
        b.positions.as_slice().to_vec(),
        b.normals.as_slice().to_vec(),
        keys,
        b.triangles.as_slice().to_vec(),
        limit,
    );
    b.clear();
    ClippedBlock {
        keys,
        positions,
        normals,
        triangles,
    }
}

/// The surface in `b` as the live mesh takes it, every vertex keyed by its
/// edge (blocks share vertices on their seams), copied out at its size;
/// `b` is emptied for the next block.
fn take_block_surface(b: &mut SurfaceBuilder) -> BlockSurface {
    let surface = BlockSurface {
        keys: b.keys.iter().map(|&k| Some(k)).collect(),
        seam: b.seam.as_slice().to_vec(),
        positions: b.positions.as_slice().to_vec(),
        normals: b.normals.as_slice().to_vec(),
        triangles: b.triangles.as_slice().to_vec(),
    };
    b.clear();
    surface
}

#[cfg(test)]
mod tests {
    use crate::adaptive::twin_frames::{assert_twins_agree, twin_engines};
    use crate::camera::Camera;
    use crate::input::synthetic::Synthetic;
    use crate::selection::SelectionParams;

    /// Orbit steps (each touching blocks the previous ones kept), with a
    /// new isovalue, a jump of the camera and a new τ between them: the
    /// engine marching kept leaves gives every frame the surface
    /// (triangles, positions and normals, bit for bit) and the active
    /// leaves of the engine that walks the bintree every time.
    #[test]
    fn kept_leaves_march_what_the_walk_marches() {
        for (kind, size, octaves) in [
            (Synthetic::MarschnerLobb, 41, Some(2)),
            (Synthetic::Torus, 36, None),
            (Synthetic::Noise, 29, None),
        ] {
            let (mut kept, mut walked) = twin_engines(kind, size, octaves, 1.0);
            walked.keeps_leaves = false;
            let (mut reused, mut patched) = (0, 0);
            let change = |frame, p: &mut SelectionParams, cam: &mut Camera| match frame {
                12 => p.iso += 0.02,
                24 => cam.eye = cam.eye.map(|c| c * 0.7),
                36 => p.tau = 1.5,
                _ => {}
            };
            assert_twins_agree(
                &kind.to_string(),
                &mut kept,
                &mut walked,
                48,
                change,
                |_, _, _, kept| {
                    let blocks = kept.out.kept.iter().flatten();
                    reused += blocks.clone().count();
                    patched += blocks.map(|k| k.rewalks() as usize).sum::<usize>();
                },
            );
            assert!(walked.out.kept.is_empty());
            assert!(
                reused > 0 && patched > 0,
                "{kind}: {reused} kept, {patched} patched"
            );
        }
    }

    /// Camera steps applied segment by segment while the next segment is
    /// marched give the surface and the active leaves of steps applied at
    /// once, with a new isovalue and a jump of the camera between them.
    #[test]
    fn pipelined_steps_make_the_mesh_of_steps_applied_at_once() {
        for (kind, size) in [(Synthetic::Torus, 40), (Synthetic::MarschnerLobb, 37)] {
            let (mut piped, mut whole) = twin_engines(kind, size, None, 0.5);
            piped.segment_jobs = 1;
            whole.segment_jobs = usize::MAX;
            let change = |frame, p: &mut SelectionParams, cam: &mut Camera| match frame {
                10 => p.iso += 0.02,
                20 => cam.eye = cam.eye.map(|c| c * 0.7),
                _ => {}
            };
            let mut segmented = 0;
            assert_twins_agree(
                &kind.to_string(),
                &mut piped,
                &mut whole,
                30,
                change,
                |_, sa, _, _| {
                    let changes = sa.selection.splits + sa.selection.merges;
                    segmented += usize::from(sa.selection.incremental && changes >= 2);
                },
            );
            assert!(segmented >= 8, "{kind}: {segmented} frames in segments");
        }
    }
}
