//! Bilinear B-spline wavelets on √2 subdivision (the paper's Section 5,
//! masks (7)–(10)), in place on a padded 2D grid.
//!
//! Encoding runs octaves `o = 0 … K−1` (fine to coarse), each on the
//! stride-`h` subgrid, newest vertices first, exactly as DESIGN §2 does in 3D
//! with one dimension fewer:
//!
//! | step (removes) | predict, details `d` | update, corners `○` (stride `2h`) |
//! |---|---|---|
//! | edge (`c=1`) | `d = v − ½·Σ` 2 edge ends | `○ += ¼ · Σ` the 4 adjacent edge details |
//! | face (`c=2`) | `d = v − ¼·Σ` 4 face corners (mask (7)) | `○ += 1/16 · Σ` the 4 adjacent face details (mask (8)) |
//!
//! The face step is masks (7)–(10) with `a = ∓½, b = 1` for the w-lift
//! (`a² + ab = −¼`) and `a = ±¼` for the s-lift (`a² = 1/16`); the edge step
//! is the 1D scheme `w-lift(−½, 1)`, `s-lift(¼, 1)` along the edge.
//! A corner's neighbour outside the box is its mirror image inside (the
//! transform of the mirror-extended field). Decoding is the exact inverse in
//! reverse order (octave `K−1` first; face, then edge).

use super::{PlanarGrid, PlanarStep};

/// Encodes the padded field in place (all octaves).
pub fn encode(grid: &PlanarGrid, data: &mut [f64]) {
    for octave in 0..grid.octaves {
        encode_octave(grid, data, octave);
    }
}

/// Decodes all levels in place.
pub fn decode(grid: &PlanarGrid, data: &mut [f64]) {
    decode_levels(grid, data, 0, grid.finest_level());
}

/// One octave of encoding: the edge step, then the face step.
pub fn encode_octave(grid: &PlanarGrid, data: &mut [f64], octave: u32) {
    predict(grid, data, octave, PlanarStep::Edge, -1.0);
    update(grid, data, octave, PlanarStep::Edge, 1.0);
    predict(grid, data, octave, PlanarStep::Face, -1.0);
    update(grid, data, octave, PlanarStep::Face, 1.0);
}

/// Decodes levels `from+1 ..= to` of an array holding `A_from` on the
/// vertices of level ≤ `from` and details elsewhere: afterwards it holds
/// `A_to` on the vertices of level ≤ `to`.
pub fn decode_levels(grid: &PlanarGrid, data: &mut [f64], from: u32, to: u32) {
    for level in from + 1..=to {
        let (octave, step) = grid.level_step(level);
        update(grid, data, octave, step, -1.0);
        predict(grid, data, octave, step, 1.0);
    }
}

/// The update weight of a step: `¼` per edge detail, `1/16` per face detail.
pub fn update_weight(step: PlanarStep) -> f64 {
    match step {
        PlanarStep::Edge => 0.25,
        PlanarStep::Face => 0.0625,
    }
}

/// The predictor corners of a step's vertex `(x, y)` at half-stride `h`:
/// the 2 ends of an edge, the 4 corners of a face. They are always inside
/// the padded box (its sides lie on the stride-`2^K` grid).
pub fn predictor_corners(
    step: PlanarStep,
    x: u32,
    y: u32,
    h: u32,
) -> smallvec::SmallVec<[[u32; 2]; 4]> {
    match step {
        PlanarStep::Face => smallvec::smallvec![
            [x - h, y - h],
            [x + h, y - h],
            [x - h, y + h],
            [x + h, y + h]
        ],
        PlanarStep::Edge => {
            if (x >> (h.trailing_zeros())) & 1 == 1 {
                smallvec::smallvec![[x - h, y], [x + h, y]]
            } else {
                smallvec::smallvec![[x, y - h], [x, y + h]]
            }
        }
    }
}

/// The offsets from a corner to the step's vertices around it: the 4 edge
/// midpoints `(±h, 0), (0, ±h)` or the 4 face centres `(±h, ±h)`.
pub fn neighbour_offsets(step: PlanarStep, h: i64) -> [(i64, i64); 4] {
    match step {
        PlanarStep::Edge => [(-h, 0), (h, 0), (0, -h), (0, h)],
        PlanarStep::Face => [(-h, -h), (h, -h), (-h, h), (h, h)],
    }
}

/// `v += sign · mean(predictor corners)` for every vertex of the step:
/// `sign = −1` turns values into details, `+1` back.
fn predict(grid: &PlanarGrid, data: &mut [f64], octave: u32, step: PlanarStep, sign: f64) {
    let h = 1u32 << octave;
    grid.for_each_of_step(octave, step, |x, y| {
        let corners = predictor_corners(step, x, y, h);
        let sum: f64 = corners.iter().map(|&c| data[grid.index(c)]).sum();
        let mean = sum / corners.len() as f64;
        data[grid.index([x, y])] += sign * mean;
    });
}

/// `○ += sign · w · Σ` the step's details around every corner (mirrored at
/// the box boundary).
fn update(grid: &PlanarGrid, data: &mut [f64], octave: u32, step: PlanarStep, sign: f64) {
    let h = 1i64 << octave;
    let w = sign * update_weight(step);
    let offsets = neighbour_offsets(step, h);
    grid.for_each_corner(octave, |x, y| {
        let sum: f64 = offsets
            .iter()
            .map(|&(dx, dy)| data[grid.mirrored_index(x as i64 + dx, y as i64 + dy)])
            .sum();
        data[grid.index([x, y])] += w * sum;
    });
}
