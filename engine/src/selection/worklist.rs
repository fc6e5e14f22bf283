//! The split and merge worklists of an incremental update (DESIGN §5):
//! merging mergeable diamonds with `¬P` to a fixed point, then splitting
//! splittable diamonds with `P` to a fixed point. One driver serves both
//! updates, which differ only in how they test a diamond: on its frontier
//! entry (`by_frontier`) or by asking the bounds (`by_sets`).

use super::{DiamondBounds, Refinement, Selection, SelectionStats};
use crate::diamond::{key, unkey, Diamond, Point};
use hashbrown::HashSet;

/// Which way a worklist edits the selection.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Edit {
    /// Merge mergeable diamonds; a merge may make its parents mergeable.
    Merge,
    /// Split splittable diamonds; a split may make its children splittable.
    Split,
}

impl Selection {
    /// The diamonds `edit` applies to: the mergeable or the splittable ones.
    #[inline(always)]
    fn candidates(&self, edit: Edit) -> &HashSet<u64> {
        match edit {
            Edit::Merge => &self.mergeable,
            Edit::Split => &self.splittable,
        }
    }

    /// Applies `edit` to the diamonds of `work`, last first, until none is
    /// left. A popped key that is still a candidate and for which `still`
    /// holds is merged or split and counted in `stats`; then each neighbour
    /// (a parent of a merged diamond, a child of a split one) that is a
    /// candidate now and for which `next(selection, point, key)` holds is
    /// pushed. The edits follow `work`'s order, and with them the changes
    /// and the frontier entries' order.
    #[inline(always)]
    pub(super) fn drain<M, S, N>(
        &mut self,
        r: &Refinement<M>,
        edit: Edit,
        mut work: Vec<u64>,
        stats: &mut SelectionStats,
        mut still: S,
        mut next: N,
    ) where
        M: DiamondBounds + ?Sized,
        S: FnMut(Point) -> bool,
        N: FnMut(&Selection, Point, u64) -> bool,
    {
        let lattice = r.lattice;
        while let Some(k) = work.pop() {
            if !self.candidates(edit).contains(&k) {
                continue;
            }
            let v = unkey(k);
            if !still(v) {
                continue;
            }
            match edit {
                Edit::Merge => {
                    let d = Diamond::new(lattice, v).expect("split diamonds are diamonds");
                    self.merge(r, &d);
                    stats.merges += 1;
                    self.push_candidates(edit, d.parents(lattice), &mut work, &mut next);
                }
                Edit::Split => {
                    let d = Diamond::new(lattice, v).expect("splittable diamonds are diamonds");
                    self.split(r, &d);
                    stats.splits += 1;
                    self.push_candidates(edit, d.children(lattice), &mut work, &mut next);
                }
            }
        }
    }

    /// Pushes onto `work` the `neighbours` that are candidates of `edit` and
    /// for which `next` holds, in order.
    #[inline(always)]
    fn push_candidates<N>(
        &self,
        edit: Edit,
        neighbours: impl IntoIterator<Item = Point>,
        work: &mut Vec<u64>,
        next: &mut N,
    ) where
        N: FnMut(&Selection, Point, u64) -> bool,
    {
        for q in neighbours {
            let kq = key(q);
            if self.candidates(edit).contains(&kq) && next(self, q, kq) {
                work.push(kq);
            }
        }
    }
}
