//! The bounds the selection refines with: [`Bounds`], a diamond's answer for
//! one isovalue, and [`DiamondBounds`], where they come from (the dense
//! in-memory [`DiamondMeta`] here, chunks of a store in
//! [`crate::store::disk_volume`]). Static dispatch throughout: the predicate
//! is compiled, and inlined into the update loops, once per source.

use crate::diamond::bounds::DiamondMeta;
use crate::diamond::Point;
use crate::wavelet::lattice::Lattice;

/// A diamond's bounds for one isovalue, as the selection reads them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bounds {
    /// The nested range excludes the isovalue (or the point is no diamond).
    Culled,
    /// The nested range holds the isovalue; the nested error (world units).
    Holds(f32),
    /// Not known yet: refining from disk progressively, the diamond's
    /// metadata chunk is still being read ([`crate::store::disk_volume`]).
    Pending,
}

/// Where the selection reads the refinement bounds of diamonds: the dense
/// in-memory [`DiamondMeta`] or chunks of a store read on demand
/// ([`crate::store::disk_volume::DiskVolume`]). Static dispatch: the in-memory
/// selection costs what it did before this trait.
pub trait DiamondBounds {
    /// Whether the predicate tests the (arithmetic) sphere against the view
    /// before looking the bounds up: for bounds read from disk, so that
    /// diamonds out of view never cost a chunk read. In memory the range
    /// test is cheaper and culls more, so it goes first.
    const VIEW_FIRST: bool = false;

    /// Whether [`DiamondBounds::bounds`] depends on nothing but the diamond
    /// and the isovalue and is never [`Bounds::Pending`] (the in-memory
    /// metadata): the selection then keeps the bounds of its frontier
    /// diamonds across frames instead of asking again every frame.
    const PURE: bool = false;

    /// The bounds of the diamond centred at `v` for isovalue `iso`.
    fn bounds(&self, lattice: &Lattice, v: Point, iso: f32) -> Bounds;

    /// The nested sphere radius (world units) of a vertex of octave
    /// `octave` with `odd_count` odd axes.
    fn radius_of(&self, octave: u32, odd_count: u32) -> f32;

    /// Whether `v` may be split now (its predicate holds): false while the
    /// data its split needs are not at hand (progressive refinement from
    /// disk); the selection then leaves it unsplit this frame.
    fn split_ready(&self, _lattice: &Lattice, _v: Point) -> bool {
        true
    }

    /// Whether the bounds may be asked from several threads at once with
    /// the same answers in any order (never pending): true for pure bounds,
    /// and for a disk source that waits for its chunks instead of
    /// refining progressively.
    fn answers_in_any_order(&self) -> bool {
        Self::PURE
    }

    /// Whether the isovalue may pass in `v`'s refinement domain, for the
    /// extraction's leaf filter: bounds not at hand count as holding (the
    /// leaf is marched; marching a leaf the range would have excluded
    /// yields nothing) and are not asked for.
    fn may_hold(&self, lattice: &Lattice, v: Point, iso: f32) -> bool {
        self.resident_may_hold(lattice, v, iso).unwrap_or(true)
    }

    /// Asks the cache for `v`'s bounds ahead of their use (a hint, for
    /// loops over diamonds in no spatial order:
    /// [`crate::prefetch::looking_ahead`]).
    #[inline(always)]
    fn prefetch(&self, _lattice: &Lattice, _v: Point) {}

    /// [`DiamondBounds::may_hold`] when `v`'s bounds are at hand, `None`
    /// when they are not (the filter's answer is then "holds"): an answer
    /// that is `Some` never changes for the isovalue, so the extraction may
    /// keep it.
    fn resident_may_hold(&self, lattice: &Lattice, v: Point, iso: f32) -> Option<bool> {
        match self.bounds(lattice, v, iso) {
            Bounds::Culled => Some(false),
            Bounds::Holds(_) => Some(true),
            Bounds::Pending => None,
        }
    }
}

impl DiamondBounds for DiamondMeta {
    const PURE: bool = true;

    #[inline(always)]
    fn bounds(&self, lattice: &Lattice, v: Point, iso: f32) -> Bounds {
        let i = lattice.index(v);
        if self.range_holds(i, iso) {
            Bounds::Holds(self.error(i))
        } else {
            Bounds::Culled
        }
    }

    #[inline(always)]
    fn may_hold(&self, lattice: &Lattice, v: Point, iso: f32) -> bool {
        self.range_holds(lattice.index(v), iso)
    }

    #[inline(always)]
    fn prefetch(&self, lattice: &Lattice, v: Point) {
        DiamondMeta::prefetch(self, lattice.index(v))
    }

    #[inline]
    fn radius_of(&self, octave: u32, odd_count: u32) -> f32 {
        DiamondMeta::radius_of(self, octave, odd_count)
    }
}

impl<M: DiamondBounds + ?Sized> DiamondBounds for std::sync::Arc<M> {
    const VIEW_FIRST: bool = M::VIEW_FIRST;
    const PURE: bool = M::PURE;

    #[inline]
    fn bounds(&self, lattice: &Lattice, v: Point, iso: f32) -> Bounds {
        (**self).bounds(lattice, v, iso)
    }

    #[inline]
    fn radius_of(&self, octave: u32, odd_count: u32) -> f32 {
        (**self).radius_of(octave, odd_count)
    }

    #[inline]
    fn split_ready(&self, lattice: &Lattice, v: Point) -> bool {
        (**self).split_ready(lattice, v)
    }

    #[inline]
    fn may_hold(&self, lattice: &Lattice, v: Point, iso: f32) -> bool {
        (**self).may_hold(lattice, v, iso)
    }

    #[inline(always)]
    fn prefetch(&self, lattice: &Lattice, v: Point) {
        (**self).prefetch(lattice, v)
    }

    #[inline]
    fn resident_may_hold(&self, lattice: &Lattice, v: Point, iso: f32) -> Option<bool> {
        (**self).resident_may_hold(lattice, v, iso)
    }

    fn answers_in_any_order(&self) -> bool {
        (**self).answers_in_any_order()
    }
}
