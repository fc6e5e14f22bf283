//! The reversible integer lifting ([`crate::wavelet::integer_lifting`]) as plane
//! sweeps for the streamed encoder: one sweep per level over the planes
//! `z = j·h` of the level's octave (`h` its half stride), holding at most
//! four of them.
//!
//! A level has a predict (the new vertices from their corners) and an
//! update (the corners from the new vertices' details). In plane units
//! `j`, even planes hold corners (and x-/y-edge and xy-face points), odd
//! planes the points with an odd z. A predict of plane `j` reads the
//! corners of planes `j − 1 … j + 1`; an update of corner plane `c` reads
//! the details of planes `c ± 1` (mirrored at the ends). Predicts never
//! change corners and updates never change details, so the sweep can run
//! them with a lag of two planes:
//!
//! - encoding (predict, then update), at `c = 0, 2, …, J + 2`: load
//!   `c − 1` and `c`; predict `c` and `c − 1` (their corners are still the
//!   originals); update `c − 2` (its details `c − 3 … c − 1` are all
//!   predicted now); planes `c − 3` and `c − 2` are final.
//! - decoding (update, then predict), at `c = 0, 2, …, J`: load `c` and
//!   `c + 1`; update `c` (its details are still details); predict `c` and
//!   `c − 1` (their corners `c − 2`, `c` are updated now); planes `c − 2`
//!   and `c − 1` are final.
//!
//! The arithmetic is exact (integer sums in `i64`, floor rounding), so the
//! planes equal the in-memory transform's whatever the order.

use crate::error::Result;
use crate::wavelet::integer_lifting::{predict_plane, update_plane};
use crate::wavelet::lattice::{Lattice, LevelStep};
use crate::wavelet::lifting::PlaneIo;
use std::collections::BTreeMap;

/// Encodes octave `octave` (its three levels, finest first) in place.
pub fn encode_octave_streamed(lattice: &Lattice, io: &mut impl PlaneIo, octave: u32) -> Result<()> {
    let coarsest = 3 * (lattice.octaves - 1 - octave) + 1;
    for level in (coarsest..coarsest + 3).rev() {
        Sweep::new(lattice, level).encode(io)?;
    }
    Ok(())
}

/// Inserts the vertices of `level` in place.
pub fn decode_level_streamed(lattice: &Lattice, io: &mut impl PlaneIo, level: u32) -> Result<()> {
    Sweep::new(lattice, level).decode(io)
}

/// One level's sweep: the planes it holds, by plane index `j`.
struct Sweep<'a> {
    lattice: &'a Lattice,
    ls: LevelStep,
    h: usize,
    /// The last plane index `J` (even).
    last: usize,
    planes: BTreeMap<usize, Vec<f32>>,
}

impl<'a> Sweep<'a> {
    fn new(lattice: &'a Lattice, level: u32) -> Self {
        let ls = lattice.level_step(level);
        let h = ls.half_stride() as usize;
        let last = (lattice.padded[2] - 1) / h;
        debug_assert!(last.is_multiple_of(2));
        Sweep {
            lattice,
            ls,
            h,
            last,
            planes: BTreeMap::new(),
        }
    }

    fn encode(mut self, io: &mut impl PlaneIo) -> Result<()> {
        let last = self.last;
        for c in (0..=last + 2).step_by(2) {
            for j in [c.wrapping_sub(1), c] {
                if j <= last {
                    self.load(io, j)?;
                }
            }
            if c <= last {
                self.predict(c, -1);
                if c >= 1 {
                    self.predict(c - 1, -1);
                }
            }
            if c >= 2 {
                self.update(c - 2, 1);
                if c >= 3 {
                    self.store(io, c - 3)?;
                }
                self.store(io, c - 2)?;
            }
        }
        Ok(())
    }

    fn decode(mut self, io: &mut impl PlaneIo) -> Result<()> {
        let last = self.last;
        for c in (0..=last).step_by(2) {
            for j in [c, c + 1] {
                if j <= last && !self.planes.contains_key(&j) {
                    self.load(io, j)?;
                }
            }
            self.update(c, -1);
            self.predict(c, 1);
            if c >= 1 {
                self.predict(c - 1, 1);
            }
            if c >= 2 {
                self.store(io, c - 2)?;
                self.store(io, c - 1)?;
            }
        }
        self.store(io, last)
    }

    fn load(&mut self, io: &mut impl PlaneIo, j: usize) -> Result<()> {
        let [px, py, _] = self.lattice.padded;
        let mut plane = vec![0.0f32; px * py];
        io.read_plane(j * self.h, self.h, &mut plane)?;
        self.planes.insert(j, plane);
        Ok(())
    }

    fn store(&mut self, io: &mut impl PlaneIo, j: usize) -> Result<()> {
        let plane = self.planes.remove(&j).expect("a stored plane was loaded");
        io.write_plane(j * self.h, self.h, &plane)
    }

    /// Plane `j ± 1` of an update, a missing one mirrored.
    fn z_neighbours(&self, j: usize) -> [usize; 2] {
        let lo = if j >= 1 { j - 1 } else { j + 1 };
        let hi = if j < self.last { j + 1 } else { j - 1 };
        [lo, hi]
    }

    /// `v += sign · ⌊(Σ corners + n/2)/n⌋` on the points of plane `j` of
    /// every mask of the level's step.
    fn predict(&mut self, j: usize, sign: i64) {
        let [px, py, _] = self.lattice.padded;
        let odd_z = j % 2 == 1;
        let mut plane = self.planes.remove(&j).expect("a predicted plane is loaded");
        for &mask in self.ls.step.masks() {
            if (mask & 4 != 0) != odd_z {
                continue;
            }
            let corners = odd_z.then(|| {
                [
                    self.planes[&(j - 1)].as_slice(),
                    self.planes[&(j + 1)].as_slice(),
                ]
            });
            predict_plane(&mut plane, corners, [px, py], self.h, mask, sign);
        }
        self.planes.insert(j, plane);
    }

    /// `○ += sign · ⌊(Σ details + W/2)/W⌋` on the corners of plane `c`.
    fn update(&mut self, c: usize, sign: i64) {
        let [px, py, _] = self.lattice.padded;
        let [below, above] = self.z_neighbours(c);
        let mut plane = self.planes.remove(&c).expect("an updated plane is loaded");
        let details = [&self.planes[&below][..], &self.planes[&above][..]];
        update_plane(&mut plane, details, [px, py], self.ls, sign);
        self.planes.insert(c, plane);
    }
}
