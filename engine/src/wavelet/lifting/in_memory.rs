//! The in-memory driver: [`Grid`], the rows of the whole padded array, and
//! [`transform_octave`], one octave's wavefront on it. The passes run from
//! inside the rayon pool, so a pass costs a join, not a wake-up of the
//! calling thread.

use super::lanes::Lanes;
use super::passes::{chunk_count, run_passes, RowAccess};
use super::schedule::{Direction, Geometry, StepSet};
use crate::wavelet::lattice::Lattice;
use std::marker::PhantomData;

/// The coefficient array shared by the tasks of the passes of one octave.
/// The `PhantomData` borrow keeps the slice mutably borrowed for the view's
/// lifetime, so nothing else touches it meanwhile.
pub(super) struct Grid<'a> {
    ptr: *mut f32,
    geometry: Geometry,
    _borrow: PhantomData<&'a mut [f32]>,
}

impl<'a> Grid<'a> {
    pub(super) fn new(data: &'a mut [f32], geometry: Geometry) -> Grid<'a> {
        let g = &geometry;
        // The last element of the last row: every row lies inside `data`.
        assert!(g.row_start(g.n[1], g.n[2]) + g.row_len() <= data.len());
        Grid {
            ptr: data.as_mut_ptr(),
            geometry,
            _borrow: PhantomData,
        }
    }
}

// SAFETY: the tasks sharing the pointer follow the pass rules (disjoint
// written rows, see `run_passes`); the borrow it came from is
// exclusive for the grid's lifetime.
unsafe impl Send for Grid<'_> {}
// SAFETY: as above.
unsafe impl Sync for Grid<'_> {}

impl RowAccess for Grid<'_> {
    fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    #[inline(always)]
    unsafe fn row(&self, _task: usize, r: usize, p: usize) -> &[f32] {
        let start = self.geometry.row_start(r, p);
        // SAFETY: in bounds (`row_start` checks the row, `Grid::new` the
        // array); no concurrent writer (caller).
        unsafe { std::slice::from_raw_parts(self.ptr.add(start), self.geometry.row_len()) }
    }

    #[inline(always)]
    unsafe fn row_mut(&self, _task: usize, r: usize, p: usize) -> &mut [f32] {
        let start = self.geometry.row_start(r, p);
        // SAFETY: in bounds as above; exclusive to the caller for the pass
        // (caller).
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(start), self.geometry.row_len()) }
    }
}

/// Runs the enabled steps of `octave` in direction `dir` as one wavefront
/// over the whole array (the pass rules: [`run_passes`]).
pub(super) fn transform_octave(
    lattice: &Lattice,
    data: &mut [f32],
    octave: u32,
    dir: Direction,
    steps: StepSet,
) {
    assert_eq!(data.len(), lattice.padded_len());
    let g = Geometry::new(lattice, octave);
    let passes = g.passes(dir, steps);
    let chunks = chunk_count(&g);
    let lanes = Lanes::detect(g.s[0]);
    let grid = Grid::new(data, g);
    // SAFETY: the passes are the schedule of the grid's geometry, so they
    // keep the pass rules; `lanes` was detected for this CPU and stride.
    let run = || unsafe { run_passes(&grid, lanes, dir, &passes, chunks) };
    if chunks == 1 {
        run();
    } else {
        // Drive the passes from a pool thread: each pass is then a cheap
        // join instead of a cross-thread wake-up of the caller.
        rayon::scope(|_| run());
    }
}
