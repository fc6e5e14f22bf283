//! One frame of the engine: the selection updated for the camera (or made
//! from scratch), the chunks of the diamonds near τ asked for ahead, then
//! the changed blocks extracted; a read error of the source discards the
//! frame and makes the next one derive again what the failed reads fed.

use super::shown_table::ShownTable;
use super::{AdaptiveEngine, FrameStats, VolumeSource};
use crate::camera::Camera;
use crate::diamond::children_of;
use crate::error::Result;
use crate::selection::{Refinement, Selection, SelectionStats};
use std::time::Instant;

impl<V: VolumeSource> AdaptiveEngine<V> {
    /// Selects for `camera` (from the coarsest mesh when `scratch`) and
    /// extracts the changed blocks; the frame's figures.
    pub(super) fn frame(&mut self, camera: &Camera, scratch: bool) -> Result<FrameStats> {
        self.volume.begin_frame();
        let limit = self.volume.shown_limit_bytes();
        if self.out.kept_bytes > limit {
            self.forget_kept();
        }
        // A record holds a value and its gradient (twice a value's bytes).
        if self.shown.allocated_bytes() > limit.saturating_mul(3) {
            self.forget_shown();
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
        let (active, extraction_phases) = match self.extract(rebuild, &changes) {
            Ok(done) => done,
            Err(e) => {
                // Values decoded during the failed reads are wrong: forget
                // every value made from them and rebuild every surface next
                // frame (the mesh stays the previous frame's).
                self.cached_iso = None;
                self.selection.forget_bounds();
                self.forget_shown();
                for d in &self.decoders {
                    d.lock().expect("decoder lock").clear_cache();
                }
                return Err(e);
            }
        };
        Ok(FrameStats {
            selection: selection_stats,
            active_leaves: active,
            triangles: self.out.live.mesh().triangle_count(),
            vertices: self.out.live.live_vertices(),
            coefficient_reads: self.coefficient_reads() - reads_before,
            max_projected_error,
            selection_seconds,
            extraction_seconds: t1.elapsed().as_secs_f64(),
            extraction_phases,
            pending_chunks: self.volume.missing_chunks(),
        })
    }

    /// Coefficients read so far: by all decoders, and by the bulk passes.
    fn coefficient_reads(&self) -> u64 {
        self.decoder_reads() + self.bulk_reads
    }

    /// Coefficients read one by one by all decoders so far.
    pub(super) fn decoder_reads(&self) -> u64 {
        self.decoders
            .iter()
            .map(|d| d.lock().expect("decoder lock").coefficient_reads())
            .sum()
    }

    /// Forgets the shown values and gradients, and the leaves kept with
    /// theirs.
    fn forget_shown(&mut self) {
        self.shown = ShownTable::new(self.lattice.padded);
        self.forget_kept();
    }

    /// Forgets the kept leaves.
    pub(super) fn forget_kept(&mut self) {
        self.out.kept = Default::default();
        self.out.kept_bytes = 0;
    }
}
