//! The split predicate `P(v)` of DESIGN §5 over any [`DiamondBounds`]:
//! [`Refinement`] holds the lattice, its placement in world units and the
//! bounds, and answers "range holds the isovalue, sphere meets the frustum,
//! projected error > τ" for one diamond. The predicate's tests are
//! `#[inline(always)]`: the update loops call them once per diamond.

use super::{Bounds, DiamondBounds, SelectionParams};
use crate::camera::ViewParams;
use crate::diamond::bounds::DiamondMeta;
use crate::diamond::Point;
use crate::wavelet::lattice::{Lattice, VertexClass};
use glam::DVec3;

/// Everything the predicate needs about the volume.
pub struct Refinement<'a, M: DiamondBounds + ?Sized = DiamondMeta> {
    /// The lattice the diamonds live on.
    pub lattice: &'a Lattice,
    /// The diamonds' bounds.
    pub meta: &'a M,
    /// World units per lattice step along each axis.
    pub spacing: [f64; 3],
    /// The world position of lattice point 0.
    pub origin: [f64; 3],
}

impl<'a, M: DiamondBounds + ?Sized> Refinement<'a, M> {
    /// The refinement of an encoded volume with the bounds `meta`.
    pub fn of(encoded: &'a crate::EncodedVolume, meta: &'a M) -> Self {
        Refinement {
            lattice: &encoded.lattice,
            meta,
            spacing: encoded.spacing,
            origin: encoded.origin,
        }
    }

    /// The world position of lattice point `p`.
    pub(crate) fn world(&self, p: Point) -> DVec3 {
        DVec3::new(
            self.origin[0] + self.spacing[0] * p[0] as f64,
            self.origin[1] + self.spacing[1] * p[1] as f64,
            self.origin[2] + self.spacing[2] * p[2] as f64,
        )
    }

    /// The nested sphere of `v`'s refinement domain.
    #[inline]
    pub(crate) fn sphere(&self, v: Point) -> (DVec3, f64) {
        (self.world(v), self.radius(v) as f64)
    }

    /// The nested sphere radius of `v`'s refinement domain.
    #[inline]
    pub(super) fn radius(&self, v: Point) -> f32 {
        let VertexClass::Detail { octave, odd_axes } = self.lattice.class_of(v) else {
            unreachable!("level-0 vertices are not diamonds")
        };
        self.meta.radius_of(octave, odd_axes.count_ones())
    }

    /// Whether the isovalue can pass anywhere in `v`'s refinement domain
    /// (inside means `value ≥ iso`: some value below and some at or above).
    /// Bounds not at hand count as holding (the conservative answer).
    pub fn range_holds(&self, v: Point, iso: f32) -> bool {
        self.meta.may_hold(self.lattice, v, iso)
    }

    /// The projected error of `v` in pixels (0 when culled by range or
    /// frustum or not known yet, infinite when the eye is inside its sphere).
    #[inline]
    pub fn priority(&self, v: Point, view: &ViewParams, iso: f32) -> f64 {
        self.projected_or_pending(v, view, iso)
            .unwrap_or(None)
            .unwrap_or(0.0)
    }

    /// `Ok(Some(projected error))` when `v`'s range holds `iso` and its
    /// sphere meets the view, `Ok(None)` when either fails, `Err(())` while
    /// its bounds are pending.
    #[inline(always)]
    fn projected_or_pending(
        &self,
        v: Point,
        view: &ViewParams,
        iso: f32,
    ) -> Result<Option<f64>, ()> {
        Ok(self
            .visible_error_or_pending(v, view, iso)?
            .map(|(error, c, r)| view.projected(error as f64, c, r)))
    }

    /// `Ok(Some((error, centre, radius)))` when `v`'s range holds `iso` and
    /// its sphere meets the view, `Ok(None)` when either fails, `Err(())`
    /// while its bounds are pending; the tests in the order
    /// [`DiamondBounds::VIEW_FIRST`] asks for.
    #[inline(always)]
    pub(super) fn visible_error_or_pending(
        &self,
        v: Point,
        view: &ViewParams,
        iso: f32,
    ) -> Result<Option<(f32, DVec3, f64)>, ()> {
        // In memory the bounds go first (the range culls most, and the
        // error sits in the same record, so one lookup serves both); from
        // disk the view does, so that diamonds out of view read no metadata
        // chunk.
        let bounds = || match self.meta.bounds(self.lattice, v, iso) {
            Bounds::Holds(e) => Ok(Some(e)),
            Bounds::Culled => Ok(None),
            Bounds::Pending => Err(()),
        };
        let early = if M::VIEW_FIRST {
            None
        } else {
            match bounds()? {
                None => return Ok(None),
                e => Some(e),
            }
        };
        let (c, r) = self.sphere(v);
        if !view.sphere_visible(c, r) {
            return Ok(None);
        }
        let e = match early {
            Some(e) => e,
            None => bounds()?,
        };
        Ok(e.map(|e| (e, c, r)))
    }

    /// The split predicate `P(v)`, `None` while `v`'s bounds are not known.
    #[inline(always)]
    pub(crate) fn predicate(
        &self,
        v: Point,
        view: &ViewParams,
        p: &SelectionParams,
    ) -> Option<bool> {
        match self.projected_or_pending(v, view, p.iso) {
            Err(()) => None,
            Ok(projected) => Some(projected.is_some_and(|e| exceeds_tau(e, p))),
        }
    }

    /// Whether to split the unsplit `v` now: `P(v)` holds and what its split
    /// needs is at hand.
    #[inline(always)]
    pub fn wants_split(&self, v: Point, view: &ViewParams, p: &SelectionParams) -> bool {
        self.wants_split_and_priority(v, view, p).0
    }

    /// [`Refinement::wants_split`] of the unsplit `v` and its
    /// [`Refinement::priority`], from one look at its bounds.
    #[inline(always)]
    pub(super) fn wants_split_and_priority(
        &self,
        v: Point,
        view: &ViewParams,
        p: &SelectionParams,
    ) -> (bool, f64) {
        match self.projected_or_pending(v, view, p.iso) {
            Err(()) | Ok(None) => (false, 0.0),
            Ok(Some(e)) => (
                exceeds_tau(e, p) && self.meta.split_ready(self.lattice, v),
                e,
            ),
        }
    }

    /// Whether to merge the split `v`: `P(v)` is known to fail (a diamond
    /// whose bounds are not known yet stays split).
    #[inline(always)]
    pub(crate) fn wants_merge(&self, v: Point, view: &ViewParams, p: &SelectionParams) -> bool {
        self.predicate(v, view, p) == Some(false)
    }
}

/// Whether a projected error `e` (pixels) calls for a split at `p`'s τ
/// (every visible diamond holding the isovalue does at τ ≤ 0).
#[inline(always)]
fn exceeds_tau(e: f64, p: &SelectionParams) -> bool {
    p.tau <= 0.0 || e > p.tau
}
