//! Single edits of a [`Selection`]: splitting or merging one diamond, which
//! keeps the split bits and their count, the frontier sets, the leaf count, the
//! list of changes and (while they are maintained) the frontier entries in
//! step; and deriving the frontier entries of a new selection at once.

use super::frontier::{self, DenseSet, Entry, Frontier, Tag};
use super::{DiamondBounds, Refinement, Selection, SelectionParams};
use crate::camera::ViewParams;
use crate::diamond::{children_of, key, parents_of, unkey, Diamond};
use crate::prefetch::looking_ahead;
use hashbrown::HashSet;

/// Frontier keys whose entries are derived in one piece.
const DERIVE_PIECE: usize = 1024;

impl Selection {
    /// Splits `v` (its parents must be split), keeping the frontier entries
    /// if they are maintained.
    pub(super) fn split<M: DiamondBounds + ?Sized>(&mut self, r: &Refinement<M>, d: &Diamond) {
        let lattice = r.lattice;
        let k = key(d.centre);
        debug_assert!(d.parents(lattice).iter().all(|&p| self.is_split(p)));
        let (w, m) = self.bit(d.centre);
        if self.split_bits[w] & m != 0 {
            return;
        }
        self.split_bits[w] |= m;
        self.split_count += 1;
        self.changed.push(d.centre);
        self.leaf_tets += d.tet_count();
        self.splittable.remove(&k);
        self.mergeable.insert(k);
        let iso = self.frontier.tag.map(|t| t.iso());
        if let Some(iso) = iso {
            // The entry moves, bounds and all (none: culled by range).
            let e = self.frontier.splittable.take(k);
            let e = e.unwrap_or_else(|| Entry::new(r, d.centre, iso));
            self.frontier.mergeable.insert(e);
        }
        for p in parents_of(lattice, d.centre) {
            self.mergeable.remove(&key(p));
            if iso.is_some() {
                self.frontier.mergeable.remove(key(p));
            }
        }
        for c in children_of(lattice, d.centre) {
            if parents_of(lattice, c).iter().all(|&p| self.is_split(p)) {
                self.splittable.insert(key(c));
                if let Some(iso) = iso {
                    self.frontier.add_splittable(r, c, iso);
                }
            }
        }
    }

    /// Merges `v` (none of its children may be split), keeping the frontier
    /// entries if they are maintained.
    pub(super) fn merge<M: DiamondBounds + ?Sized>(&mut self, r: &Refinement<M>, d: &Diamond) {
        let lattice = r.lattice;
        let k = key(d.centre);
        let (w, m) = self.bit(d.centre);
        if self.split_bits[w] & m == 0 {
            return;
        }
        self.split_bits[w] &= !m;
        self.split_count -= 1;
        self.changed.push(d.centre);
        self.leaf_tets -= d.tet_count();
        self.mergeable.remove(&k);
        self.splittable.insert(k);
        let iso = self.frontier.tag.map(|t| t.iso());
        if iso.is_some() {
            // The entry moves, bounds and all.
            if let Some(e) = self.frontier.mergeable.take(k) {
                if !e.is_culled() {
                    self.frontier.splittable.insert(e);
                }
            }
        }
        for c in children_of(lattice, d.centre) {
            self.splittable.remove(&key(c));
            if iso.is_some() {
                self.frontier.splittable.remove(key(c));
            }
        }
        for p in parents_of(lattice, d.centre) {
            if children_of(lattice, p).iter().all(|&c| !self.is_split(c)) {
                self.mergeable.insert(key(p));
                if let Some(iso) = iso {
                    self.frontier.mergeable.insert(Entry::new(r, p, iso));
                }
            }
        }
    }

    /// Re-derives the frontier entries for `r` and `iso` from the frontier
    /// sets.
    pub(super) fn rebuild_frontier<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        iso: f32,
    ) {
        use rayon::prelude::*;
        // The entries are independent: derived on every core where the
        // bounds may be asked in any order (a new isovalue re-derives every
        // frontier diamond's), in pieces that ask for the bounds a few keys
        // ahead (the keys come in hash order: each entry would wait on its
        // bounds).
        let derive = |keys: &HashSet<u64>| -> Vec<Entry> {
            let entry = |&k: &u64| Entry::new(r, unkey(k), iso);
            if r.meta.answers_in_any_order() {
                let keys: Vec<u64> = keys.iter().copied().collect();
                let hint = |k: u64| r.meta.prefetch(r.lattice, unkey(k));
                keys.par_chunks(DERIVE_PIECE)
                    .flat_map_iter(|piece| looking_ahead(piece, hint).map(|k| entry(&k)))
                    .collect()
            } else {
                keys.iter().map(entry).collect()
            }
        };
        let mut splittable = derive(&self.splittable);
        // A splittable diamond whose range excludes the isovalue has no
        // entry (see `Frontier::add_splittable`).
        splittable.retain(|e| !e.is_culled());
        self.frontier = Frontier {
            tag: Some(Tag::of(r, iso)),
            splittable: DenseSet::from_entries(splittable),
            mergeable: DenseSet::from_entries(derive(&self.mergeable)),
        };
    }

    /// The frontier entries of a new selection, derived once for the updates
    /// to come, and the frontier's largest error from them.
    pub(super) fn derive_frontier<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
    ) {
        self.rebuild_frontier(r, p.iso);
        self.frontier_error = self.splittable_error(r, view, p);
    }

    /// The largest projected error of the splittable frontier, from its
    /// entries (valid for `r` and `p.iso`; the splittable diamonds without
    /// one are culled by range: error 0).
    fn splittable_error<M: DiamondBounds + Sync + ?Sized>(
        &mut self,
        r: &Refinement<M>,
        view: &ViewParams,
        p: &SelectionParams,
    ) -> f64 {
        frontier::scan_answers(&mut self.frontier.splittable, r, view, p, |(_, e), _| {
            (false, e)
        })
        .1
    }
}
