//! Vertex normals from the field's gradient (DESIGN §6): central
//! differences of a level's field at lattice points, interpolated along
//! the crossing edge as Flying Edges' ComputeNormals does.
//!
//! The field a lattice point `x` shows at level `ℓ` is sampled at `x ± s·e_i`,
//! where `s` is the side of the level's cells ([`cube_spacing`]): the level's
//! lattice is invariant under those steps, so the neighbours are points of
//! the same level. A forward neighbour beyond the original box's last sample
//! `n_i − 1` is not used (the mirror padding would cancel the difference on
//! the box face), nor a backward one below 0; a one-sided difference takes
//! the missing side's place, and an axis with neither gets 0.
//!
//! A crossing's normal is `−∇f` interpolated between its edge's ends, or,
//! where that vanishes (central differences cancel across a structure one
//! sample thick), the edge's own direction toward its lower end: either way
//! a function of the edge alone, so every tetrahedron, cell and block that
//! makes a vertex gives it the very same normal.

use crate::diamond::tetrahedra::UniformTiling;
use crate::wavelet::lattice::Lattice;
use std::sync::atomic::{AtomicU32, Ordering};

/// The axis-aligned step `s` between neighbouring points of the level-`level`
/// lattice: the side of the uniform level's cells.
pub fn cube_spacing(lattice: &Lattice, level: u32) -> u32 {
    UniformTiling::of_level(lattice, level).cell
}

/// The central-difference gradient of a field sampled on a lattice whose
/// original box has `dims` samples per axis, in world units.
#[derive(Clone, Copy, Debug)]
pub struct GradientStencil {
    /// The last sample of the original box per axis (`n_i − 1`).
    last: [u32; 3],
    /// `1 / spacing_i`.
    inv_spacing: [f32; 3],
    /// `spacing_i`.
    spacing: [f32; 3],
}

impl GradientStencil {
    /// The stencil of `lattice`'s original box with voxel `spacing`.
    pub fn new(lattice: &Lattice, spacing: [f64; 3]) -> Self {
        GradientStencil {
            last: lattice.dims.map(|n| n.saturating_sub(1) as u32),
            inv_spacing: spacing.map(|s| (1.0 / s) as f32),
            spacing: spacing.map(|s| s as f32),
        }
    }

    /// `∇f` at lattice point `x` (value `fx`) of a level with cube spacing
    /// `s`, `value(q)` giving the level's field at the neighbours `q`.
    #[inline]
    pub fn at(
        &self,
        x: [u32; 3],
        s: u32,
        fx: f32,
        mut value: impl FnMut([u32; 3]) -> f32,
    ) -> [f32; 3] {
        std::array::from_fn(|i| {
            let forward = x[i] + s <= self.last[i];
            let backward = x[i] >= s;
            let step = |d: i64| {
                let mut q = x;
                q[i] = (x[i] as i64 + d) as u32;
                q
            };
            let scale = self.inv_spacing[i] / s as f32;
            match (forward, backward) {
                (true, true) => (value(step(s as i64)) - value(step(-(s as i64)))) * (0.5 * scale),
                (true, false) => (value(step(s as i64)) - fx) * scale,
                (false, true) => (fx - value(step(-(s as i64)))) * scale,
                (false, false) => 0.0,
            }
        })
    }

    /// Whether both neighbours of `x` at step `s` lie inside the box on
    /// every axis (so that [`GradientStencil::at`] takes central
    /// differences throughout).
    #[inline]
    pub fn interior(&self, x: [u32; 3], s: u32) -> bool {
        (0..3).all(|i| x[i] >= s && x[i] + s <= self.last[i])
    }

    /// [`GradientStencil::at`] of an interior point (see
    /// [`GradientStencil::interior`]), the neighbours `x ± s·e_i` given by
    /// `value(i, ±1)`: the same arithmetic, without the per-axis cases.
    #[inline]
    pub fn at_interior(&self, s: u32, mut value: impl FnMut(usize, isize) -> f32) -> [f32; 3] {
        std::array::from_fn(|i| central(value(i, 1), value(i, -1), self.inv_spacing[i] / s as f32))
    }

    /// The unnormalised normal of a crossing at `t` from the end `lo`
    /// (point, value, gradient) to the end `hi`: `−∇f` interpolated, or the
    /// edge's direction toward its lower value where that vanishes.
    #[inline]
    pub fn crossing_normal(&self, lo: End, hi: End, t: f32) -> [f32; 3] {
        let n: [f32; 3] = std::array::from_fn(|i| -(lo.2[i] + t * (hi.2[i] - lo.2[i])));
        if n.iter().any(|&c| c != 0.0) {
            return n;
        }
        let toward_lo = if hi.1 > lo.1 { 1.0 } else { -1.0 };
        std::array::from_fn(|i| toward_lo * (lo.0[i] as f32 - hi.0[i] as f32) * self.spacing[i])
    }
}

/// A central difference `(f(x + s) − f(x − s)) / 2s`, `scale = 1/(s·spacing)`.
#[inline]
fn central(ahead: f32, behind: f32, scale: f32) -> f32 {
    (ahead - behind) * (0.5 * scale)
}

/// One end of a crossing edge: lattice point, value, gradient.
pub type End = ([u32; 3], f32, [f32; 3]);

/// A gradient shared between threads with the level it is of: written by
/// any thread that computes it, read by any that needs it. Every writer of
/// a level writes the same bits (the gradient is a function of the point
/// and the level), and the level is published after the components, so a
/// reader that sees a level sees that level's components.
#[derive(Debug, Default)]
pub struct CachedGradient {
    /// `level + 1`, 0 for none.
    tag: AtomicU32,
    components: [AtomicU32; 3],
}

impl CachedGradient {
    /// The gradient of `level`, if it is the one held.
    #[inline]
    pub fn get(&self, level: u32) -> Option<[f32; 3]> {
        (self.tag.load(Ordering::Acquire) == level + 1).then(|| {
            self.components
                .each_ref()
                .map(|c| f32::from_bits(c.load(Ordering::Relaxed)))
        })
    }

    /// Holds `g` as the gradient of `level`.
    #[inline]
    pub fn set(&self, level: u32, g: [f32; 3]) {
        // Withdraw the old level first: a reader must not pair it with the
        // new components.
        self.tag.store(0, Ordering::Relaxed);
        for (c, v) in self.components.iter().zip(g) {
            c.store(v.to_bits(), Ordering::Relaxed);
        }
        self.tag.store(level + 1, Ordering::Release);
    }
}
