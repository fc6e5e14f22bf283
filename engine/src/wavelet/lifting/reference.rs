//! The original per-step implementation of the lifting transform (one
//! rayon pass per predict mask and per update), kept as the straightforward
//! reference the fused wavefront is tested against; public for the lifting
//! benchmark, which times the two against each other.

use super::update_weight;
use crate::wavelet::lattice::{Lattice, LevelStep};
use rayon::prelude::*;
use std::marker::PhantomData;

/// Transforms padded samples into coefficients in place: afterwards the
/// stride-`2^K` points hold level-0 approximations and every other point
/// holds its detail.
pub fn encode(lattice: &Lattice, data: &mut [f32]) {
    for level in (1..=lattice.finest_level()).rev() {
        encode_level(lattice, data, level);
    }
}

/// The inverse of [`encode`]: coefficients back to padded samples.
pub fn decode(lattice: &Lattice, data: &mut [f32]) {
    decode_levels(lattice, data, 0, lattice.finest_level());
}

/// Decodes levels `from+1 ..= to` in place. Before the call the array must
/// hold `A_from` on the vertices of level ≤ `from` and details elsewhere;
/// afterwards it holds `A_to` on the vertices of level ≤ `to`.
pub fn decode_levels(lattice: &Lattice, data: &mut [f32], from: u32, to: u32) {
    for level in from + 1..=to {
        decode_level(lattice, data, level);
    }
}

/// Removes the vertices of `level` (encoding direction).
pub fn encode_level(lattice: &Lattice, data: &mut [f32], level: u32) {
    assert_eq!(data.len(), lattice.padded_len());
    let ls = lattice.level_step(level);
    for &mask in ls.step.masks() {
        predict(lattice, data, ls, mask, -1.0);
    }
    update(lattice, data, ls, 1.0);
}

/// Inserts the vertices of `level` (decoding direction).
pub fn decode_level(lattice: &Lattice, data: &mut [f32], level: u32) {
    assert_eq!(data.len(), lattice.padded_len());
    let ls = lattice.level_step(level);
    update(lattice, data, ls, -1.0);
    for &mask in ls.step.masks() {
        predict(lattice, data, ls, mask, 1.0);
    }
}

/// A mutable view of the coefficient array shared by the rayon tasks of one
/// lifting pass.
///
/// Soundness: every pass writes only a set `W` of indices and reads only a
/// set `R` with `W ∩ R = ∅` (predict writes the sub-lattice of one odd-axis
/// mask and reads the stride-`2h` corners; update writes the corners and
/// reads points with at least one odd coordinate). Tasks partition `W` by
/// z-plane, so each element of `W` is accessed by exactly one task and no
/// element is both written and accessed by two tasks. Every index is bounds
/// checked against `len`. The `PhantomData` borrow keeps the slice mutably
/// borrowed for the view's lifetime, so nothing else touches it meanwhile.
struct SharedCoefficients<'a> {
    ptr: *mut f32,
    len: usize,
    _borrow: PhantomData<&'a mut [f32]>,
}

// SAFETY: see the type's documentation: tasks access disjoint written sets.
unsafe impl Send for SharedCoefficients<'_> {}
// SAFETY: as above.
unsafe impl Sync for SharedCoefficients<'_> {}

impl<'a> SharedCoefficients<'a> {
    fn new(data: &'a mut [f32]) -> Self {
        SharedCoefficients {
            ptr: data.as_mut_ptr(),
            len: data.len(),
            _borrow: PhantomData,
        }
    }

    #[inline(always)]
    fn read(&self, i: usize) -> f32 {
        assert!(i < self.len);
        // SAFETY: in bounds; `i` is in the pass's read set, which no task
        // writes (type documentation).
        unsafe { *self.ptr.add(i) }
    }

    #[inline(always)]
    fn add(&self, i: usize, v: f32) {
        assert!(i < self.len);
        // SAFETY: in bounds; `i` is in the write set of exactly this task.
        unsafe { *self.ptr.add(i) += v }
    }
}

/// Coordinates along one axis of a sub-lattice: `offset, offset + stride, …`
/// up to `n − 1`.
fn axis_coords(n: usize, stride: usize, odd: bool) -> Vec<usize> {
    let start = if odd { stride / 2 } else { 0 };
    (start..n).step_by(stride).collect()
}

/// `data[p] += sign · mean(corners of p)` for every vertex `p` of octave
/// `ls.octave` whose odd axes are `mask`. With `sign = −1` this turns values
/// into details, with `+1` back.
fn predict(lattice: &Lattice, data: &mut [f32], ls: LevelStep, mask: u8, sign: f32) {
    let h = ls.half_stride() as usize;
    let stride = 2 * h;
    let [px, py, pz] = lattice.padded;
    let sx = 1usize;
    let sy = px;
    let sz = px * py;
    // Corner offsets relative to p: ±h along each odd axis.
    let mut offsets: Vec<isize> = vec![0];
    for (axis, step) in [sx, sy, sz].into_iter().enumerate() {
        if mask & (1 << axis) != 0 {
            let d = (h * step) as isize;
            offsets = offsets.iter().flat_map(|&o| [o - d, o + d]).collect();
        }
    }
    let weight = sign / offsets.len() as f32;
    let xs = axis_coords(px, stride, mask & 1 != 0);
    let ys = axis_coords(py, stride, mask & 2 != 0);
    let zs = axis_coords(pz, stride, mask & 4 != 0);
    let shared = SharedCoefficients::new(data);
    zs.par_iter().for_each(|&z| {
        for &y in &ys {
            let row = sy * y + sz * z;
            for &x in &xs {
                let p = row + x;
                let sum: f32 = offsets
                    .iter()
                    .map(|&o| shared.read((p as isize + o) as usize))
                    .sum();
                shared.add(p, weight * sum);
            }
        }
    });
}

/// The two neighbour coordinates `q ± h` of a corner coordinate `q` along an
/// axis of `n` padded samples, a missing one replaced by its mirror image.
#[inline]
fn neighbours(q: usize, h: usize, n: usize) -> [usize; 2] {
    let lo = if q >= h { q - h } else { q + h };
    let hi = if q + h < n { q + h } else { q - h };
    [lo, hi]
}

/// `corner += sign · w · Σ` the adjacent details of this level's step, for
/// every stride-`2h` corner.
fn update(lattice: &Lattice, data: &mut [f32], ls: LevelStep, sign: f32) {
    let h = ls.half_stride() as usize;
    let stride = 2 * h;
    let [px, py, pz] = lattice.padded;
    let weight = sign * update_weight(ls.step);
    let masks = ls.step.masks();
    let xs = axis_coords(px, stride, false);
    let ys = axis_coords(py, stride, false);
    let zs = axis_coords(pz, stride, false);
    let shared = SharedCoefficients::new(data);
    zs.par_iter().for_each(|&z| {
        let nz = neighbours(z, h, pz);
        for &y in &ys {
            let ny = neighbours(y, h, py);
            for &x in &xs {
                let nx = neighbours(x, h, px);
                let mut sum = 0.0f32;
                for &mask in masks {
                    let cx: &[usize] = if mask & 1 != 0 {
                        &nx
                    } else {
                        std::slice::from_ref(&x)
                    };
                    let cy: &[usize] = if mask & 2 != 0 {
                        &ny
                    } else {
                        std::slice::from_ref(&y)
                    };
                    let cz: &[usize] = if mask & 4 != 0 {
                        &nz
                    } else {
                        std::slice::from_ref(&z)
                    };
                    for &zz in cz {
                        for &yy in cy {
                            let row = px * (yy + py * zz);
                            for &xx in cx {
                                sum += shared.read(row + xx);
                            }
                        }
                    }
                }
                shared.add(x + px * (y + py * z), weight * sum);
            }
        }
    });
}
