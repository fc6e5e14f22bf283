//! The selection from the coarsest mesh in order of decreasing projected
//! error (DESIGN §5), stopped before the first split that would exceed the
//! tetrahedron budget: what a binding budget runs.

use super::{DiamondBounds, Refinement, Selection, SelectionParams, SelectionStats};
use crate::camera::ViewParams;
use crate::diamond::{key, unkey, Diamond};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A splittable diamond in the heap: its projected error and key, the
/// largest error first and, among equal errors, the smallest key.
#[derive(PartialEq)]
struct Candidate(f64, u64);
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0).then(other.1.cmp(&self.1))
    }
}

impl Selection {
    /// The refinement from the coarsest mesh in order of decreasing
    /// projected error, stopped before the first split that would exceed
    /// the budget.
    pub(super) fn by_priority<M: DiamondBounds + Sync + ?Sized>(
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
        stats: &mut SelectionStats,
    ) -> Self {
        let lattice = r.lattice;
        let mut s = Selection::new(lattice);
        let mut heap: BinaryHeap<Candidate> = s
            .splittable
            .iter()
            .filter_map(|&k| match r.wants_split_and_priority(unkey(k), view, p) {
                (true, e) => Some(Candidate(e, k)),
                (false, _) => None,
            })
            .collect();
        while let Some(Candidate(_, k)) = heap.pop() {
            if !s.splittable.contains(&k) {
                continue;
            }
            let d = Diamond::new(lattice, unkey(k)).expect("diamond");
            if let Some(budget) = p.budget {
                if s.leaf_tets + d.tet_count() > budget {
                    stats.budget_hit = true;
                    break;
                }
            }
            s.split(r, &d);
            stats.splits += 1;
            for c in d.children(lattice) {
                let kc = key(c);
                if !s.splittable.contains(&kc) {
                    continue;
                }
                if let (true, e) = r.wants_split_and_priority(c, view, p) {
                    heap.push(Candidate(e, kc));
                }
            }
        }
        s.derive_frontier(r, view, p);
        s
    }
}
