//! The incremental update on the frontier entries (DESIGN §5): while the
//! entries are valid for the source and the isovalue, the update re-checks
//! them in one linear scan per frontier (module `frontier`), merges and
//! splits through the worklists, and finds the splittable frontier's
//! largest error on the way.

use super::frontier;
use super::worklist::Edit;
use super::{DiamondBounds, Refinement, Selection, SelectionParams, SelectionStats};
use crate::camera::ViewParams;
use crate::diamond::Point;

impl Selection {
    /// The update's merges and splits, re-checking the frontier entries
    /// (valid for `r` and `p.iso`), and the splittable frontier's largest
    /// error found on the way.
    pub(super) fn update_by_frontier<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) {
        let lattice = r.lattice;
        // Merge every split diamond with ¬P, deepest first (a diamond
        // becomes mergeable when its last split child merges).
        let (work, _) =
            frontier::scan_answers(&mut self.frontier.mergeable, r, view, p, |(pred, _), _| {
                (pred == Some(false), 0.0)
            });
        self.drain(
            r,
            Edit::Merge,
            work,
            stats,
            |_| true,
            |s, _, kq| {
                let e = s.frontier.mergeable.get(kq).expect("mergeable entry");
                e.test(r, view, p).0 == Some(false)
            },
        );
        // Split every unsplit diamond with P, shallowest first; the
        // projected errors of the diamonds left splittable give the
        // frontier's largest error in the same pass (those pushed to the
        // worklist are all split, and the splittable diamonds without an
        // entry are culled by range: error 0).
        let decide = |(pred, error): (Option<bool>, f64), v: Point| {
            let split = pred == Some(true) && r.meta.split_ready(lattice, v);
            // The maximum starts at 0, so a split diamond counting 0
            // leaves it as it is, without a branch.
            (split, if split { 0.0 } else { error })
        };
        let (work, mut max) =
            frontier::scan_answers(&mut self.frontier.splittable, r, view, p, |a, e| {
                decide(a, e.point())
            });
        // A child is a candidate now, and was not before: the split diamond
        // was one of its parents.
        self.drain(
            r,
            Edit::Split,
            work,
            stats,
            |_| true,
            |s, _, kc| match s.frontier.splittable.get(kc) {
                Some(e) => {
                    let (split, error) = decide(e.test(r, view, p), e.point());
                    max = max.max(error);
                    split
                }
                None => false,
            },
        );
        self.frontier_error = max;
    }
}
