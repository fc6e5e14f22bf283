//! The incremental update asking the bounds of every frontier diamond
//! (DESIGN §5): for a new selection, whose frontier entries are derived
//! once after the update rather than kept through each split, and over
//! bounds that must be asked in order.

use super::worklist::Edit;
use super::{DiamondBounds, Refinement, Selection, SelectionParams, SelectionStats};
use crate::camera::ViewParams;
use crate::diamond::unkey;

impl Selection {
    /// The update's merges and splits, asking the bounds of every frontier
    /// diamond (the frontier entries are not maintained).
    pub(super) fn update_by_sets<M: DiamondBounds + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) {
        let work: Vec<u64> = self
            .mergeable
            .iter()
            .copied()
            .filter(|&k| r.wants_merge(unkey(k), view, p))
            .collect();
        // A popped diamond's `¬P` is asked again before it merges.
        self.drain(
            r,
            Edit::Merge,
            work,
            stats,
            |v| r.wants_merge(v, view, p),
            |_, q, _| r.wants_merge(q, view, p),
        );
        let work: Vec<u64> = self
            .splittable
            .iter()
            .copied()
            .filter(|&k| r.wants_split(unkey(k), view, p))
            .collect();
        self.drain(
            r,
            Edit::Split,
            work,
            stats,
            |_| true,
            |_, c, _| r.wants_split(c, view, p),
        );
    }
}
