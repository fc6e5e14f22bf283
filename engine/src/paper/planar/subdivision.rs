//! √2-subdivision wavelets (the paper's Section 3 and Figure 7(b)): the
//! lifting pair whose decoding is one √2-subdivision step with averaging.
//!
//! At every step the current vertices form a quad mesh: the stride-`2h`
//! grid (axis-aligned) before an octave's face step, the stride-`2h` grid
//! plus the face centres (turned by 45°) before its edge step. Decoding a
//! step inserts each quad's centroid `n = d + ¼·Σ` its 4 vertices, then moves
//! every old vertex `v ← α·v + (1−α)·(¼·Σ` its 4 adjacent new vertices`)`.
//! Encoding is the exact inverse: undo the averaging
//! (`v = (v' − (1−α)·w)/α`, `w` from the new vertices' fine values), then
//! take the details against the restored old vertices. Neighbours outside the
//! box are mirror images, as for the B-spline lifting, and the levels are the
//! same (`ℓ = 2(K−1−o) + (3−c)`). With `α = 1` there is no averaging.

use super::{PlanarGrid, PlanarStep};
use crate::error::{Error, Result};

/// The scheme with its averaging weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SqrtTwoWavelets {
    /// The averaging weight `α ∈ (0, 1]` of the old vertices.
    pub(crate) alpha: f64,
}

impl SqrtTwoWavelets {
    /// `α ∈ (0, 1]`: `α = 0` would make encoding divide by zero (the
    /// averaging would forget the old values).
    pub fn new(alpha: f64) -> Result<Self> {
        if !(alpha > 0.0 && alpha <= 1.0) {
            return Err(Error::invalid(format!(
                "alpha {alpha}: the averaging weight must lie in (0, 1]"
            )));
        }
        Ok(SqrtTwoWavelets { alpha })
    }

    /// Encodes the padded field in place (octaves fine to coarse, edge step
    /// then face step, the reverse of subdivision).
    pub fn encode(&self, grid: &PlanarGrid, data: &mut [f64]) {
        for octave in 0..grid.octaves {
            for step in [PlanarStep::Edge, PlanarStep::Face] {
                self.unaverage(grid, data, octave, step);
                self.centroids(grid, data, octave, step, -1.0);
            }
        }
    }

    /// Decodes levels `from+1 ..= to` (one subdivision step per level).
    pub fn decode_levels(&self, grid: &PlanarGrid, data: &mut [f64], from: u32, to: u32) {
        for level in from + 1..=to {
            let (octave, step) = grid.level_step(level);
            self.centroids(grid, data, octave, step, 1.0);
            self.average(grid, data, octave, step);
        }
    }

    /// `n += sign · ¼·Σ` the quad's 4 vertices for every new vertex.
    fn centroids(&self, grid: &PlanarGrid, data: &mut [f64], o: u32, step: PlanarStep, sign: f64) {
        let h = 1i64 << o;
        grid.for_each_of_step(o, step, |x, y| {
            let quad = quad_offsets(step, h);
            let sum: f64 = quad
                .iter()
                .map(|&(dx, dy)| data[grid.mirrored_index(x as i64 + dx, y as i64 + dy)])
                .sum();
            data[grid.index([x, y])] += sign * 0.25 * sum;
        });
    }

    /// The averaging of the old vertices around the step's new ones.
    fn average(&self, grid: &PlanarGrid, data: &mut [f64], o: u32, step: PlanarStep) {
        let a = self.alpha;
        self.for_each_old_vertex(grid, o, step, |x, y, w_index| {
            let w = 0.25 * w_index.iter().map(|&i| data[i]).sum::<f64>();
            let i = grid.index([x, y]);
            data[i] = a * data[i] + (1.0 - a) * w;
        });
    }

    /// The exact inverse of [`Self::average`].
    fn unaverage(&self, grid: &PlanarGrid, data: &mut [f64], o: u32, step: PlanarStep) {
        let a = self.alpha;
        self.for_each_old_vertex(grid, o, step, |x, y, w_index| {
            let w = 0.25 * w_index.iter().map(|&i| data[i]).sum::<f64>();
            let i = grid.index([x, y]);
            data[i] = (data[i] - (1.0 - a) * w) / a;
        });
    }

    /// Calls `f(x, y, indices of the 4 adjacent new vertices)` for every old
    /// vertex of the step: the stride-`2h` corners for a face step; the
    /// corners and the face centres for an edge step.
    fn for_each_old_vertex(
        &self,
        grid: &PlanarGrid,
        o: u32,
        step: PlanarStep,
        mut f: impl FnMut(u32, u32, [usize; 4]),
    ) {
        let h = 1i64 << o;
        let mut visit = |x: u32, y: u32| {
            let n = quad_offsets(step, h)
                .map(|(dx, dy)| grid.mirrored_index(x as i64 + dx, y as i64 + dy));
            f(x, y, n);
        };
        grid.for_each_corner(o, &mut visit);
        if step == PlanarStep::Edge {
            grid.for_each_of_step(o, PlanarStep::Face, &mut visit);
        }
    }
}

/// The offsets from a vertex to the 4 vertices of its quad (for a new
/// vertex) or to its 4 adjacent new vertices (for an old one): diagonal for
/// the axis-aligned face step, axial for the turned edge step. The relation
/// is symmetric, so one table serves both directions.
fn quad_offsets(step: PlanarStep, h: i64) -> [(i64, i64); 4] {
    match step {
        PlanarStep::Face => [(-h, -h), (h, -h), (-h, h), (h, h)],
        PlanarStep::Edge => [(-h, 0), (h, 0), (0, -h), (0, h)],
    }
}
