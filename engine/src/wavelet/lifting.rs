//! The lifting steps of the linear B-spline wavelet transform on
//! cube-root-of-2 subdivision (DESIGN §2), in place on the padded grid.
//!
//! Octave `o` (half-stride `h = 2^o`) works on the stride-`h` subgrid; its
//! "corners" are the stride-`2h` points. Encoding runs octaves fine to coarse
//! and, inside an octave, removes the newest vertices first:
//!
//! | step   | predict: `d = v − mean`      | update: corners `+= w·Σ d` |
//! |--------|------------------------------|----------------------------|
//! | edge   | 2 edge ends                  | `w = 1/4`, 6 edge details  |
//! | face   | 4 face corners               | `w = 1/16`, 12 face details|
//! | volume | 8 cube corners               | `w = 1/64`, 8 cube details |
//!
//! Decoding is the exact inverse in reverse order. Missing neighbours of a
//! boundary corner are the mirror images of the details inside the box.
//!
//! # The fused z-wavefront
//!
//! All steps of one octave run in one sweep over its z-planes. In octave
//! units (coordinate / `h`) the planes are `z = 0 … J`; even planes are
//! *corner planes* (corners, x- and y-edges, xy-faces), odd planes hold
//! z-edges, xz- and yz-faces and cube centres; likewise even rows `y` of a
//! plane hold corners or edges/faces with even `y`. Every substep works on
//! one corner plane `c` (a predict also on the odd plane `c − 1` below it):
//!
//! | substep | writes | reads |
//! |---|---|---|
//! | edge X | x-edges of plane `c` | corners of `c`, same row |
//! | edge YZ | y-edges of `c`, z-edges of `c − 1` | corners of `c` (rows `y ± 1`), of `c − 2` and `c` (row `y`) |
//! | edge U | corners of `c` | x-, y-edges of `c`, z-edges of `c ± 1` |
//! | face P | xy-faces of `c`, xz- and yz-faces of `c − 1` | corners of `c − 2`, `c` |
//! | face U | corners of `c` | faces of `c`, `c ± 1` |
//! | volume P | cube centres of `c − 1` | corners of `c − 2`, `c` |
//! | volume U | corners of `c` | cube centres of `c ± 1` |
//!
//! (`U` updates, `P` predicts; a missing plane or row `± 1` at the box
//! boundary is its mirror image, still `c ± 1` or `y ± 1`.) Iteration
//! `j = 0, 2, …` runs five parallel passes; pass `φ` runs the substeps of
//! phase `φ` at `c = j − lag` (skipped when `c` is outside `0 … J`):
//!
//! | phase | encode (lag) | decode (lag) |
//! |---|---|---|
//! | 0 | edge X (0), volume U (8) | volume U (0), edge YZ (6) |
//! | 1 | edge YZ (0), edge U (2) | volume P (0) |
//! | 2 | face P (2) | face U (2) |
//! | 3 | face U (4) | face P (2) |
//! | 4 | volume P (4) | edge U (4), edge X (4) |
//!
//! Each pass splits the rows `y = 0 … J_y` into contiguous chunks, one task
//! each; a task runs the substeps of its pass on its rows in table order.
//! The passes are driven from inside the rayon pool, so a pass costs a join,
//! not a wake-up of the calling thread. `transform_octave` proves that the
//! passes are race free and compute exactly what the per-step transform
//! computes (same sums in the same order: results are bit-identical).
//!
//! Because a row written in a pass is touched only by its own task, the row
//! kernels work on row slices and, at unit stride (octave 0, 7/8 of the
//! samples), on whole SIMD vectors (SSE2, or AVX when the CPU has it),
//! storing the lanes of the other parity back unchanged; the x-mirror at
//! both ends of a row is handled outside the inner loop.
//!
//! The window of a sweep is ten planes (encoding `j … j − 9`, decoding
//! `j + 1 … j − 8`). Kernels reach the data only through `RowAccess` (row
//! `y` of plane `z` as a slice), so a streaming encoder can run the same
//! passes (`Geometry::passes`, `run_pass`) over a ring of ten slices. Single levels ([`encode_level`],
//! [`decode_level`]) and partial octaves in [`decode_levels`] run the same
//! sweep with only their steps enabled.

use crate::wavelet::lattice::{Lattice, Step};
use rayon::prelude::*;
use std::marker::PhantomData;
use Step::{Edge, Face, Volume};
use Work::{PredictFace, PredictVolume, PredictX, PredictYZ, Update};

#[cfg(test)]
mod reference;

/// The update weight `w` of a step.
pub fn update_weight(step: Step) -> f32 {
    match step {
        Step::Edge => 0.25,
        Step::Face => 1.0 / 16.0,
        Step::Volume => 1.0 / 64.0,
    }
}

/// Transforms padded samples into coefficients in place: afterwards the
/// stride-`2^K` points hold level-0 approximations and every other point
/// holds its detail.
pub fn encode(lattice: &Lattice, data: &mut [f32]) {
    for octave in 0..lattice.octaves {
        encode_octave(lattice, data, octave);
    }
}

/// Encodes one octave (its edge, face and volume steps in one fused sweep).
/// Octaves must be encoded in order `0, 1, …, K−1`; this is [`encode`] one
/// octave at a time, for callers that report progress.
pub fn encode_octave(lattice: &Lattice, data: &mut [f32], octave: u32) {
    assert_eq!(data.len(), lattice.padded_len());
    assert!(octave < lattice.octaves, "octave {octave} out of range");
    transform_octave(lattice, data, octave, Direction::Encode, StepSet::ALL);
}

/// The inverse of [`encode`]: coefficients back to padded samples.
pub fn decode(lattice: &Lattice, data: &mut [f32]) {
    decode_levels(lattice, data, 0, lattice.finest_level());
}

/// Decodes levels `from+1 ..= to` in place. Before the call the array must
/// hold `A_from` on the vertices of level ≤ `from` and details elsewhere;
/// afterwards it holds `A_to` on the vertices of level ≤ `to`.
pub fn decode_levels(lattice: &Lattice, data: &mut [f32], from: u32, to: u32) {
    if from >= to {
        return;
    }
    assert!(
        to <= lattice.finest_level(),
        "level {to} above the finest level {}",
        lattice.finest_level()
    );
    assert_eq!(data.len(), lattice.padded_len());
    for octave in (0..lattice.octaves).rev() {
        let mut steps = StepSet::NONE;
        for step in [Step::Volume, Step::Face, Step::Edge] {
            let level = lattice.level_of_step(octave, step);
            if from < level && level <= to {
                steps = steps.with(step);
            }
        }
        if steps != StepSet::NONE {
            transform_octave(lattice, data, octave, Direction::Decode, steps);
        }
    }
}

/// Removes the vertices of `level` (encoding direction).
pub fn encode_level(lattice: &Lattice, data: &mut [f32], level: u32) {
    assert_eq!(data.len(), lattice.padded_len());
    assert!(
        (1..=lattice.finest_level()).contains(&level),
        "level {level} out of range"
    );
    let ls = lattice.level_step(level);
    let steps = StepSet::NONE.with(ls.step);
    transform_octave(lattice, data, ls.octave, Direction::Encode, steps);
}

/// Inserts the vertices of `level` (decoding direction).
pub fn decode_level(lattice: &Lattice, data: &mut [f32], level: u32) {
    assert_eq!(data.len(), lattice.padded_len());
    assert!(
        (1..=lattice.finest_level()).contains(&level),
        "level {level} out of range"
    );
    let ls = lattice.level_step(level);
    let steps = StepSet::NONE.with(ls.step);
    transform_octave(lattice, data, ls.octave, Direction::Decode, steps);
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Direction {
    Encode,
    Decode,
}

/// A set of the steps of one octave.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct StepSet(u8);

impl StepSet {
    const NONE: StepSet = StepSet(0);
    const ALL: StepSet = StepSet(0b111);

    fn bit(step: Step) -> u8 {
        match step {
            Step::Edge => 1,
            Step::Face => 2,
            Step::Volume => 4,
        }
    }

    fn with(self, step: Step) -> StepSet {
        StepSet(self.0 | StepSet::bit(step))
    }

    fn contains(self, step: Step) -> bool {
        self.0 & StepSet::bit(step) != 0
    }
}

/// What a substep does to the rows of its planes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Work {
    /// Predict of the x-edges of corner plane `c`.
    PredictX,
    /// Predict of the y-edges of plane `c` and the z-edges of plane `c − 1`.
    PredictYZ,
    /// Predict of the face centres of planes `c` (xy) and `c − 1` (xz, yz).
    PredictFace,
    /// Predict of the cube centres of plane `c − 1`.
    PredictVolume,
    /// Update of the corners of plane `c` by this step's details.
    Update,
}

/// One substep of the wavefront: run at corner plane `c = j − lag` in the
/// `phase`-th pass of iteration `j`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Substep {
    step: Step,
    work: Work,
    lag: usize,
    phase: usize,
}

const fn substep(step: Step, work: Work, lag: usize, phase: usize) -> Substep {
    Substep {
        step,
        work,
        lag,
        phase,
    }
}

/// The encoding wavefront (module docs), in task order inside a phase.
const ENCODE_SCHEDULE: [Substep; 7] = [
    substep(Edge, PredictX, 0, 0),
    substep(Volume, Update, 8, 0),
    substep(Edge, PredictYZ, 0, 1),
    substep(Edge, Update, 2, 1),
    substep(Face, PredictFace, 2, 2),
    substep(Face, Update, 4, 3),
    substep(Volume, PredictVolume, 4, 4),
];

/// The decoding wavefront (module docs), in task order inside a phase.
const DECODE_SCHEDULE: [Substep; 7] = [
    substep(Volume, Update, 0, 0),
    substep(Edge, PredictYZ, 6, 0),
    substep(Volume, PredictVolume, 0, 1),
    substep(Face, Update, 2, 2),
    substep(Face, PredictFace, 2, 3),
    substep(Edge, Update, 4, 4),
    substep(Edge, PredictX, 4, 4),
];

/// One iteration `j` of a wavefront: its passes, each the substeps to run
/// with their corner planes.
type Iteration = (usize, Vec<Vec<(Substep, usize)>>);

/// The stride-`h` grid of one octave inside the padded array.
#[derive(Clone, Copy, Debug)]
struct Geometry {
    /// The last index per axis in octave units, `J_i = (N_i − 1)/h` (even,
    /// at least 2).
    n: [usize; 3],
    /// Element strides of one octave unit per axis: `h`, `h·N_x`, `h·N_x·N_y`.
    s: [usize; 3],
}

impl Geometry {
    fn new(lattice: &Lattice, octave: u32) -> Geometry {
        let h = 1usize << octave;
        let [px, py, _] = lattice.padded;
        let n = lattice.padded.map(|p| (p - 1) / h);
        assert!(
            n.iter().all(|&j| j >= 2 && j % 2 == 0),
            "octave {octave} of {:?}",
            lattice.padded
        );
        Geometry {
            n,
            s: [h, h * px, h * px * py],
        }
    }

    /// The number of array elements a row spans: samples `0 … n[0]`, `s[0]`
    /// apart.
    fn row_len(&self) -> usize {
        self.n[0] * self.s[0] + 1
    }

    /// The element index of sample 0 of row `r` in plane `p`, checked.
    #[inline(always)]
    fn row_start(&self, r: usize, p: usize) -> usize {
        assert!(
            r <= self.n[1] && p <= self.n[2],
            "row {r} plane {p} outside {:?}",
            self.n
        );
        r * self.s[1] + p * self.s[2]
    }

    /// The wavefront passes of `dir` restricted to `steps`: for each
    /// iteration `j` and phase (in that order) that has work, the substeps
    /// to run with their corner planes `c = j − lag`, in task order.
    fn passes(&self, dir: Direction, steps: StepSet) -> Vec<Vec<(Substep, usize)>> {
        self.iterations(dir, steps)
            .into_iter()
            .flat_map(|(_, passes)| passes)
            .collect()
    }

    /// [`Geometry::passes`] grouped by iteration: `(j, passes of j)` for the
    /// iterations that have work, in order.
    fn iterations(&self, dir: Direction, steps: StepSet) -> Vec<Iteration> {
        let schedule = match dir {
            Direction::Encode => &ENCODE_SCHEDULE,
            Direction::Decode => &DECODE_SCHEDULE,
        };
        let enabled: Vec<Substep> = schedule
            .iter()
            .copied()
            .filter(|s| steps.contains(s.step))
            .collect();
        let max_lag = enabled.iter().map(|s| s.lag).max().unwrap_or(0);
        let phases = enabled.iter().map(|s| s.phase + 1).max().unwrap_or(0);
        let nz = self.n[2];
        (0..=nz + max_lag)
            .step_by(2)
            .map(|j| {
                let passes = (0..phases)
                    .map(|phase| {
                        enabled
                            .iter()
                            .filter(|s| s.phase == phase && j >= s.lag && j - s.lag <= nz)
                            .filter(|s| s.work != Work::PredictVolume || j - s.lag >= 2)
                            .map(|s| (*s, j - s.lag))
                            .collect::<Vec<_>>()
                    })
                    .filter(|pass| !pass.is_empty())
                    .collect::<Vec<_>>();
                (j, passes)
            })
            .filter(|(_, passes)| !passes.is_empty())
            .collect()
    }
}

/// Neighbour `i − 1` of a corner index, mirrored at 0.
#[inline(always)]
fn below(i: usize) -> usize {
    if i == 0 {
        1
    } else {
        i - 1
    }
}

/// Neighbour `i + 1` of a corner index, mirrored at `n`.
#[inline(always)]
fn above(i: usize, n: usize) -> usize {
    if i == n {
        n - 1
    } else {
        i + 1
    }
}

/// Row slices of the coefficient array for the tasks of a wavefront pass.
///
/// A row `(r, p)` is the slice of `row_len()` elements starting at
/// `row_start(r, p)`: the octave's samples `0 … n[0]` of that row and the
/// finer samples between them. Distinct rows of one octave never overlap.
///
/// # Safety
/// [`RowAccess::row`] and [`RowAccess::row_mut`] hand out references into
/// one shared array: callers keep to the pass rules of [`transform_octave`].
trait RowAccess: Sync {
    fn geometry(&self) -> &Geometry;

    /// Row `(r, p)` for reading, by task `task`.
    ///
    /// # Safety
    /// During the current pass no task writes row `(r, p)`, or only task
    /// `task` does and holds no mutable reference to it now.
    unsafe fn row(&self, task: usize, r: usize, p: usize) -> &[f32];

    /// Row `(r, p)` for writing, by task `task`.
    ///
    /// # Safety
    /// During the current pass only task `task` accesses row `(r, p)`, and
    /// it holds no other reference to it now.
    #[allow(clippy::mut_from_ref)]
    unsafe fn row_mut(&self, task: usize, r: usize, p: usize) -> &mut [f32];
}

/// The coefficient array shared by the tasks of the passes of one octave.
/// The `PhantomData` borrow keeps the slice mutably borrowed for the view's
/// lifetime, so nothing else touches it meanwhile.
struct Grid<'a> {
    ptr: *mut f32,
    geometry: Geometry,
    _borrow: PhantomData<&'a mut [f32]>,
}

impl<'a> Grid<'a> {
    fn new(data: &'a mut [f32], geometry: Geometry) -> Grid<'a> {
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
// written rows, see `transform_octave`); the borrow it came from is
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

/// Planes smaller than this many samples are transformed on one thread.
const PARALLEL_PLANE: usize = 8 * 1024;
/// Row chunks per thread in a pass (load balance against task overhead).
const CHUNKS_PER_THREAD: usize = 4;
/// The fewest rows in a chunk.
const MIN_CHUNK_ROWS: usize = 4;

/// Rows `r0..r1` of chunk `chunk` out of `chunks` over `rows` rows.
fn chunk_rows(rows: usize, chunks: usize, chunk: usize) -> (usize, usize) {
    (chunk * rows / chunks, (chunk + 1) * rows / chunks)
}

/// Runs the enabled steps of `octave` in direction `dir` as one wavefront.
///
/// # The pass rules
/// Each pass is one parallel call whose tasks own disjoint, contiguous
/// chunks of row indices `y`; the call returns before the next pass starts.
/// Inside a task the substeps of the pass run in schedule order, each over
/// the task's rows. A kernel call for row `y` writes one row `(y, plane)`
/// and reads rows `(y, ·)` or `(y ± 1, ·)`, never the row it writes
/// (asserted by [`distinct`]). The schedule guarantees (below, and
/// exhaustively by the `audit` test): **a row written in a pass is touched
/// in that pass only by kernel calls for its own row index `y`**, hence by
/// one task; every row read across rows (`y ± 1`) is written by no task of
/// the pass. So no slice handed out in a pass overlaps a slice another task
/// holds while either writes, and inside a task a slice lives for one
/// kernel call. Per pass (`e`/`o`: the even/odd rows of a plane; `y ± 1`
/// reads are of the other parity than the row written):
///
/// Encoding, iteration `j`:
/// * phase 0: edge X writes `(j, e)`, reading only itself; volume U writes
///   `(j−8, e)` ⇐ `o` rows of `j−9`, `j−7`. Disjoint.
/// * phase 1: edge YZ writes `(j, o)`, `(j−1, e)` ⇐ `(j, e)` at `y ± 1`,
///   `(j−2, e)` and `(j, e)` at `y`; edge U writes `(j−2, e)` ⇐ `(j−2, o)`
///   at `y ± 1`, `(j−3, e)` and `(j−1, e)` at `y`. Shared rows: `(j−2, e)`
///   (read by YZ, then written by U) and `(j−1, e)` (written by YZ, then
///   read by U), both for the same `y`, in task order.
/// * phase 2: face P writes `(j−2, o)`, `(j−3, e)`, `(j−3, o)` ⇐ `e` rows of
///   `j−4`, `j−2`.
/// * phase 3: face U writes `(j−4, e)` ⇐ `(j−4, o)`, planes `j−5`, `j−3`.
/// * phase 4: volume P writes `(j−5, o)` ⇐ `e` rows of `j−6`, `j−4`.
///
/// Decoding, iteration `j`:
/// * phase 0: volume U writes `(j, e)` ⇐ `o` rows of `j ± 1`; edge YZ writes
///   `(j−6, o)`, `(j−7, e)` ⇐ `e` rows of `j−6`, `j−8`. Disjoint.
/// * phase 1: volume P writes `(j−1, o)` ⇐ `e` rows of `j−2`, `j`.
/// * phase 2: face U writes `(j−2, e)` ⇐ `(j−2, o)`, planes `j−3`, `j−1`.
/// * phase 3: face P writes `(j−2, o)`, `(j−3, ·)` ⇐ `e` rows of `j−4`, `j−2`.
/// * phase 4: edge U writes `(j−4, e)` ⇐ `(j−4, o)`, `(j−5, e)`, `(j−3, e)`;
///   edge X then writes `(j−4, e)` again, same `y`, in task order.
///
/// Because every written row is owned by one task for the whole pass, a
/// kernel may load and store whole vectors of the row it writes (storing
/// unchanged values back into the samples of the other parity).
///
/// # Why the order is the per-step order
/// Every sample is computed from the same inputs as in the per-step
/// transform (lags and phases give each substep at plane `c` a time
/// `(c + lag, phase)`, compared lexicographically). Encoding: edge X and YZ
/// read the corners of `c` at `(c, 0)`, `(c, 1)`, and YZ reads those of `c −
/// 2` at `(c, 1)` before edge U changes them at `(c, 1)` (same row, task
/// order); edge U of `c` at `(c + 2, 1)` follows all edge predicts of
/// planes `c`, `c ± 1` (the one of `c + 1` in the same pass, same row, task
/// order); face P of `c` at `(c + 2, 2)` follows edge U of `c`, `c − 2` and
/// precedes face U of `c − 2`, `c` at `(c + 2, 3)`, `(c + 4, 3)`; face U of
/// `c` follows face P of `c`, `c + 2` at `(c + 2, 2)`, `(c + 4, 2)`; volume P
/// of `c` at `(c + 4, 4)` follows face U of `c − 2`, `c` and precedes volume
/// U of `c − 2`, `c` at `(c + 6, 0)`, `(c + 8, 0)`, which follow volume P of
/// `c`, `c + 2`. Decoding, the mirror image: volume U of `c` at `(c, 0)`
/// precedes volume P of `c`, `c + 2` at `(c, 1)`, `(c + 2, 1)`; those precede
/// face U of `c − 2`, `c` at `(c, 2)`, `(c + 2, 2)`; face U of `c` precedes
/// face P of `c`, `c + 2` at `(c + 2, 3)`, `(c + 4, 3)`; those precede edge U
/// of `c` at `(c + 4, 4)`, which precedes edge X of `c` (same pass, same
/// row, task order) and edge YZ of `c`, `c + 2` at `(c + 6, 0)`, `(c + 8, 0)`.
fn transform_octave(
    lattice: &Lattice,
    data: &mut [f32],
    octave: u32,
    dir: Direction,
    steps: StepSet,
) {
    assert_eq!(data.len(), lattice.padded_len());
    let g = Geometry::new(lattice, octave);
    let passes = g.passes(dir, steps);
    let rows = g.n[1] + 1;
    let plane = (g.n[0] + 1) * rows;
    let threads = rayon::current_num_threads();
    let chunks = if threads == 1 || plane < PARALLEL_PLANE {
        1
    } else {
        (threads * CHUNKS_PER_THREAD).min(rows.div_ceil(MIN_CHUNK_ROWS))
    };
    let lanes = Lanes::detect(g.s[0]);
    let grid = Grid::new(data, g);
    let run = || {
        for pass in &passes {
            let task = |chunk: usize| {
                let (r0, r1) = chunk_rows(rows, chunks, chunk);
                // SAFETY: the tasks of this pass own disjoint row chunks and
                // the schedule keeps the pass rules (doc comment); `lanes`
                // was detected for this CPU and this stride.
                unsafe { run_pass(&grid, lanes, dir, pass, chunk, r0, r1) };
            };
            if chunks == 1 {
                task(0);
            } else {
                (0..chunks).into_par_iter().for_each(task);
            }
        }
    };
    if chunks == 1 {
        run();
    } else {
        // Drive the passes from a pool thread: each pass is then a cheap
        // join instead of a cross-thread wake-up of the caller.
        rayon::scope(|_| run());
    }
}

/// Full-resolution z-planes of the padded grid (`N_x·N_y` samples each, x
/// fastest) for the streamed sweeps: the sweep reads a plane once when its
/// window reaches it and writes it back once when the window has left it.
/// Only the rows `y ≡ 0 (mod rows)` matter (an octave's sweep touches no
/// other): a read must fill at least those, a write must store only those.
pub trait PlaneIo {
    fn read_plane(&mut self, z: usize, rows: usize, plane: &mut [f32]) -> crate::Result<()>;
    fn write_plane(&mut self, z: usize, rows: usize, plane: &[f32]) -> crate::Result<()>;
}

/// [`encode_octave`] over planes kept outside memory: the same passes and
/// kernels (bit-identical results) on a ring of the planes `z = p·2^o`
/// the wavefront currently touches (at most [`streamed_window`] of them).
pub fn encode_octave_streamed(
    lattice: &Lattice,
    planes: &mut impl PlaneIo,
    octave: u32,
) -> crate::Result<()> {
    assert!(octave < lattice.octaves, "octave {octave} out of range");
    transform_octave_streamed(lattice, planes, octave, Direction::Encode, StepSet::ALL)
}

/// [`decode_level`] over planes kept outside memory (bit-identical, as
/// [`encode_octave_streamed`]).
pub fn decode_level_streamed(
    lattice: &Lattice,
    planes: &mut impl PlaneIo,
    level: u32,
) -> crate::Result<()> {
    assert!(
        (1..=lattice.finest_level()).contains(&level),
        "level {level} out of range"
    );
    let ls = lattice.level_step(level);
    let steps = StepSet::NONE.with(ls.step);
    transform_octave_streamed(lattice, planes, ls.octave, Direction::Decode, steps)
}

/// The most planes a streamed sweep holds at once (any octave, direction
/// and step set): its memory is this many full-resolution planes.
pub const STREAMED_WINDOW: usize = 12;

/// The planes a streamed sweep of `octave` holds at once, at most
/// [`STREAMED_WINDOW`].
pub fn streamed_window(lattice: &Lattice, octave: u32) -> usize {
    let g = Geometry::new(lattice, octave);
    let mut most = 0;
    for dir in [Direction::Encode, Direction::Decode] {
        for steps in [StepSet::ALL, StepSet::NONE.with(Step::Edge)] {
            most = most.max(ring_schedule(&g.iterations(dir, steps), g.n[2]).1);
        }
    }
    most
}

/// The plane indices (octave units) an iteration's substeps touch: a
/// predict at corner plane `c` reads `c − 2 … c`, an update `c ± 1`
/// (mirrored at the ends).
fn touched_planes(passes: &[Vec<(Substep, usize)>], nz: usize) -> (usize, usize) {
    let (mut lo, mut hi) = (usize::MAX, 0);
    for &(sub, c) in passes.iter().flatten() {
        let (a, b) = match sub.work {
            Work::Update => (below(c).min(c), above(c, nz).max(c)),
            _ => (c.saturating_sub(2), c),
        };
        lo = lo.min(a);
        hi = hi.max(b);
    }
    (lo, hi)
}

/// For each iteration, the first plane still needed afterwards (planes
/// below it are written back), and the ring size the schedule needs.
fn ring_schedule(iterations: &[Iteration], nz: usize) -> (Vec<usize>, usize) {
    let windows: Vec<(usize, usize)> = iterations
        .iter()
        .map(|(_, passes)| touched_planes(passes, nz))
        .collect();
    let mut keep_from = vec![nz + 1; windows.len()];
    let mut later = nz + 1;
    for i in (0..windows.len()).rev() {
        keep_from[i] = later;
        later = later.min(windows[i].0);
    }
    let (mut first, mut next, mut slots) = (0usize, 0usize, 0usize);
    for (i, &(_, hi)) in windows.iter().enumerate() {
        next = next.max(hi + 1);
        slots = slots.max(next - first);
        first = first.max(keep_from[i]).min(next);
    }
    (keep_from, slots)
}

/// Rows of a ring of planes: slot `p mod slots` holds plane `p` (octave
/// units) while the sweep needs it.
struct RingRows<'a> {
    ptrs: Vec<*mut f32>,
    held: Vec<usize>,
    geometry: Geometry,
    _borrow: PhantomData<&'a mut [Vec<f32>]>,
}

impl<'a> RingRows<'a> {
    fn new(bufs: &'a mut [Vec<f32>], held: &[usize], geometry: Geometry) -> RingRows<'a> {
        let g = &geometry;
        // The last element of the last row of a plane lies inside it.
        assert!(bufs
            .iter()
            .all(|b| g.n[1] * g.s[1] + g.row_len() <= b.len()));
        RingRows {
            ptrs: bufs.iter_mut().map(|b| b.as_mut_ptr()).collect(),
            held: held.to_vec(),
            geometry,
            _borrow: PhantomData,
        }
    }

    #[inline(always)]
    fn start(&self, r: usize, p: usize) -> *mut f32 {
        let slot = p % self.ptrs.len();
        assert!(
            self.held[slot] == p && r <= self.geometry.n[1],
            "row {r} of plane {p} is not in the ring"
        );
        // SAFETY: in bounds of the slot's buffer (`RingRows::new`).
        unsafe { self.ptrs[slot].add(r * self.geometry.s[1]) }
    }
}

// SAFETY: as for `Grid`: the tasks sharing the pointers follow the pass
// rules, and the buffers are borrowed exclusively for the view's lifetime.
unsafe impl Send for RingRows<'_> {}
// SAFETY: as above.
unsafe impl Sync for RingRows<'_> {}

impl RowAccess for RingRows<'_> {
    fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    #[inline(always)]
    unsafe fn row(&self, _task: usize, r: usize, p: usize) -> &[f32] {
        // SAFETY: in bounds (`start`); no concurrent writer (caller).
        unsafe { std::slice::from_raw_parts(self.start(r, p), self.geometry.row_len()) }
    }

    #[inline(always)]
    unsafe fn row_mut(&self, _task: usize, r: usize, p: usize) -> &mut [f32] {
        // SAFETY: in bounds (`start`); exclusive to the caller for the pass.
        unsafe { std::slice::from_raw_parts_mut(self.start(r, p), self.geometry.row_len()) }
    }
}

/// [`transform_octave`] on planes read and written through `io`: the same
/// iterations and passes, each iteration after the planes it touches have
/// been read; a plane is written back once no later iteration touches it.
/// Rows are the same slices at the same strides, so the same kernels run
/// and the results are bit-identical.
fn transform_octave_streamed(
    lattice: &Lattice,
    io: &mut impl PlaneIo,
    octave: u32,
    dir: Direction,
    steps: StepSet,
) -> crate::Result<()> {
    let g = Geometry::new(lattice, octave);
    let h = 1usize << octave;
    let iterations = g.iterations(dir, steps);
    let nz = g.n[2];
    let (keep_from, slots) = ring_schedule(&iterations, nz);
    let plane_len = lattice.padded[0] * lattice.padded[1];
    let mut bufs = vec![vec![0.0f32; plane_len]; slots.max(1)];
    let mut held = vec![usize::MAX; bufs.len()];
    let rows = g.n[1] + 1;
    let plane = (g.n[0] + 1) * rows;
    let threads = rayon::current_num_threads();
    let chunks = if threads == 1 || plane < PARALLEL_PLANE {
        1
    } else {
        (threads * CHUNKS_PER_THREAD).min(rows.div_ceil(MIN_CHUNK_ROWS))
    };
    let lanes = Lanes::detect(g.s[0]);
    let (mut first, mut next) = (0usize, 0usize);
    for (i, (_, passes)) in iterations.iter().enumerate() {
        let (_, hi) = touched_planes(passes, nz);
        while next <= hi {
            let slot = next % bufs.len();
            debug_assert!(held[slot] == usize::MAX);
            io.read_plane(next * h, h, &mut bufs[slot])?;
            held[slot] = next;
            next += 1;
        }
        {
            let ring = RingRows::new(&mut bufs, &held, g);
            for pass in passes {
                let task = |chunk: usize| {
                    let (r0, r1) = chunk_rows(rows, chunks, chunk);
                    // SAFETY: as in `transform_octave` (same passes, rows
                    // of disjoint chunks); `lanes` detected for this CPU
                    // and stride.
                    unsafe { run_pass(&ring, lanes, dir, pass, chunk, r0, r1) };
                };
                if chunks == 1 {
                    task(0);
                } else {
                    (0..chunks).into_par_iter().for_each(task);
                }
            }
        }
        while first < keep_from[i].min(next) {
            let slot = first % bufs.len();
            io.write_plane(first * h, h, &bufs[slot])?;
            held[slot] = usize::MAX;
            first += 1;
        }
    }
    // Planes no iteration touched (none with this schedule) pass through.
    while next <= nz {
        io.read_plane(next * h, h, &mut bufs[0])?;
        io.write_plane(next * h, h, &bufs[0])?;
        next += 1;
    }
    debug_assert_eq!(first, next);
    Ok(())
}

/// The vector width the kernels of an octave use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Lanes {
    /// Scalar loops with the row's sample stride.
    Scalar,
    /// 4-lane SSE2 (the x86-64 baseline), unit stride only.
    #[cfg(target_arch = "x86_64")]
    Sse,
    /// 8-lane AVX, unit stride only, when the CPU has it.
    #[cfg(target_arch = "x86_64")]
    Avx,
}

impl Lanes {
    /// The widest kernels usable for rows with sample stride `stride`.
    fn detect(stride: usize) -> Lanes {
        if stride != 1 {
            return Lanes::Scalar;
        }
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx") {
                Lanes::Avx
            } else {
                Lanes::Sse
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Lanes::Scalar
    }
}

/// Runs the substeps of one pass on rows `r0..r1` as task `task`.
///
/// # Safety
/// The pass rules of [`transform_octave`]; `lanes` from [`Lanes::detect`]
/// for this grid's stride.
unsafe fn run_pass<R: RowAccess>(
    rows: &R,
    lanes: Lanes,
    dir: Direction,
    pass: &[(Substep, usize)],
    task: usize,
    r0: usize,
    r1: usize,
) {
    // SAFETY: forwarded contract; the vector kernels are only chosen for
    // unit stride and, for AVX, when the CPU has it.
    unsafe {
        match lanes {
            Lanes::Scalar => run_pass_with::<NoLanes, R>(rows, dir, pass, task, r0, r1),
            #[cfg(target_arch = "x86_64")]
            Lanes::Sse => run_pass_with::<simd::Sse, R>(rows, dir, pass, task, r0, r1),
            #[cfg(target_arch = "x86_64")]
            Lanes::Avx => simd::run_pass_avx(rows, dir, pass, task, r0, r1),
        }
    }
}

/// [`run_pass`] with the vector type `V` (inlined into the caller, so the
/// AVX entry point compiles it with AVX enabled).
///
/// # Safety
/// As [`run_pass`]; `V::N > 0` only for unit stride, and `V`'s instructions
/// are available.
#[inline(always)]
unsafe fn run_pass_with<V: Vector, R: RowAccess>(
    rows: &R,
    dir: Direction,
    pass: &[(Substep, usize)],
    task: usize,
    r0: usize,
    r1: usize,
) {
    let g = *rows.geometry();
    let [n, ny, nz] = g.n;
    let s = g.s[0];
    debug_assert!(V::N == 0 || s == 1);
    let sign = match dir {
        Direction::Encode => -1.0f32,
        Direction::Decode => 1.0,
    };
    // Shorthands for the row slices; every call site passes rows other than
    // the one it writes (checked by `distinct`).
    // SAFETY (all row accesses and kernel calls below): the pass rules
    // (caller), and each kernel call holds the references of its call only.
    let row = |r: usize, p: usize| unsafe { rows.row(task, r, p) };
    let row_mut = |r: usize, p: usize| unsafe { rows.row_mut(task, r, p) };
    for &(sub, c) in pass {
        // Rows of each parity in r0..r1.
        let even = (r0 + (r0 & 1)..r1).step_by(2);
        let odd = (r0 + 1 - (r0 & 1)..r1).step_by(2);
        match sub.work {
            Work::PredictX => {
                let w = sign * 0.5;
                for r in even {
                    unsafe { predict_x::<V>(row_mut(r, c), n, s, w) };
                }
            }
            Work::PredictYZ => {
                let w = sign * 0.5;
                for r in odd {
                    distinct((r, c), &[(r - 1, c), (r + 1, c)]);
                    unsafe {
                        predict_2_even::<V>(row_mut(r, c), [row(r - 1, c), row(r + 1, c)], n, s, w)
                    };
                }
                if c >= 2 {
                    let q = c - 1;
                    for r in even {
                        distinct((r, q), &[(r, q - 1), (r, q + 1)]);
                        unsafe {
                            predict_2_even::<V>(
                                row_mut(r, q),
                                [row(r, q - 1), row(r, q + 1)],
                                n,
                                s,
                                w,
                            )
                        };
                    }
                }
            }
            Work::PredictFace => {
                let w = sign * 0.25;
                for r in odd.clone() {
                    distinct((r, c), &[(r - 1, c), (r + 1, c)]);
                    unsafe {
                        predict_4_odd::<V>(row_mut(r, c), [row(r - 1, c), row(r + 1, c)], n, s, w)
                    };
                }
                if c >= 2 {
                    let q = c - 1;
                    for r in even {
                        distinct((r, q), &[(r, q - 1), (r, q + 1)]);
                        unsafe {
                            predict_4_odd::<V>(
                                row_mut(r, q),
                                [row(r, q - 1), row(r, q + 1)],
                                n,
                                s,
                                w,
                            )
                        };
                    }
                    for r in odd {
                        let ins = [
                            (r - 1, q - 1),
                            (r - 1, q + 1),
                            (r + 1, q - 1),
                            (r + 1, q + 1),
                        ];
                        distinct((r, q), &ins);
                        unsafe {
                            predict_4_even::<V>(row_mut(r, q), ins.map(|(y, z)| row(y, z)), n, s, w)
                        };
                    }
                }
            }
            Work::PredictVolume => {
                let w = sign * 0.125;
                let q = c - 1;
                for r in odd {
                    let ins = [
                        (r - 1, q - 1),
                        (r - 1, q + 1),
                        (r + 1, q - 1),
                        (r + 1, q + 1),
                    ];
                    distinct((r, q), &ins);
                    unsafe {
                        predict_8_odd::<V>(row_mut(r, q), ins.map(|(y, z)| row(y, z)), n, s, w)
                    };
                }
            }
            Work::Update => {
                let w = -sign * update_weight(sub.step);
                let (cm, cp) = (below(c), above(c, nz));
                for r in even {
                    let (rm, rp) = (below(r), above(r, ny));
                    let axis = [(rm, c), (rp, c), (r, cm), (r, cp)];
                    let diagonal = [(rm, cm), (rp, cm), (rm, cp), (rp, cp)];
                    distinct((r, c), &axis);
                    distinct((r, c), &diagonal);
                    let out = row_mut(r, c);
                    unsafe {
                        match sub.step {
                            Step::Edge => {
                                update_edge::<V>(out, axis.map(|(y, z)| row(y, z)), n, s, w)
                            }
                            Step::Face => update_face::<V>(
                                out,
                                axis.map(|(y, z)| row(y, z)),
                                diagonal.map(|(y, z)| row(y, z)),
                                n,
                                s,
                                w,
                            ),
                            Step::Volume => {
                                update_volume::<V>(out, diagonal.map(|(y, z)| row(y, z)), n, s, w)
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Asserts that a kernel's written row is none of its read rows (so its
/// `&mut` slice aliases none of its `&` slices).
#[inline(always)]
fn distinct(out: (usize, usize), ins: &[(usize, usize)]) {
    assert!(
        ins.iter().all(|&i| i != out),
        "row {out:?} both read and written"
    );
}

/// A few SIMD lanes of `f32`, or none (`N = 0`: scalar code only).
///
/// # Safety
/// The methods need the instruction set of the type (checked by the caller)
/// and pointers valid for `N` elements.
trait Vector: Copy {
    const N: usize;
    unsafe fn load(p: *const f32) -> Self;
    unsafe fn store(self, p: *mut f32);
    unsafe fn splat(x: f32) -> Self;
    unsafe fn add(self, other: Self) -> Self;
    unsafe fn mul(self, other: Self) -> Self;
    /// Even lanes from `self`, odd lanes from `other`.
    unsafe fn even_from(self, other: Self) -> Self;
    /// Odd lanes from `self`, even lanes from `other`.
    unsafe fn odd_from(self, other: Self) -> Self;
}

/// No vector lanes: the kernels run their scalar loops only.
#[derive(Clone, Copy)]
struct NoLanes;

impl Vector for NoLanes {
    const N: usize = 0;
    unsafe fn load(_: *const f32) -> Self {
        unreachable!()
    }
    unsafe fn store(self, _: *mut f32) {
        unreachable!()
    }
    unsafe fn splat(_: f32) -> Self {
        unreachable!()
    }
    unsafe fn add(self, _: Self) -> Self {
        unreachable!()
    }
    unsafe fn mul(self, _: Self) -> Self {
        unreachable!()
    }
    unsafe fn even_from(self, _: Self) -> Self {
        unreachable!()
    }
    unsafe fn odd_from(self, _: Self) -> Self {
        unreachable!()
    }
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{run_pass_with, Direction, RowAccess, Substep, Vector};
    use std::arch::x86_64::*;

    /// SSE2 (always present on x86-64).
    #[derive(Clone, Copy)]
    pub(super) struct Sse(__m128);

    impl Vector for Sse {
        const N: usize = 4;
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Self {
            // SAFETY: `p` valid for 4 elements (caller).
            Sse(unsafe { _mm_loadu_ps(p) })
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            // SAFETY: as `load`.
            unsafe { _mm_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> Self {
            // SAFETY: SSE2 is part of x86-64.
            Sse(unsafe { _mm_set1_ps(x) })
        }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self {
            // SAFETY: as `splat`.
            Sse(unsafe { _mm_add_ps(self.0, o.0) })
        }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self {
            // SAFETY: as `splat`.
            Sse(unsafe { _mm_mul_ps(self.0, o.0) })
        }
        #[inline(always)]
        unsafe fn even_from(self, o: Self) -> Self {
            // SAFETY: as `splat`.
            unsafe {
                let m = _mm_castsi128_ps(_mm_setr_epi32(-1, 0, -1, 0));
                Sse(_mm_or_ps(_mm_and_ps(m, self.0), _mm_andnot_ps(m, o.0)))
            }
        }
        #[inline(always)]
        unsafe fn odd_from(self, o: Self) -> Self {
            // SAFETY: as `splat`.
            unsafe { o.even_from(self) }
        }
    }

    /// AVX, chosen at run time.
    #[derive(Clone, Copy)]
    pub(super) struct Avx(__m256);

    impl Vector for Avx {
        const N: usize = 8;
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Self {
            // SAFETY: `p` valid for 8 elements, AVX present (caller).
            Avx(unsafe { _mm256_loadu_ps(p) })
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            // SAFETY: as `load`.
            unsafe { _mm256_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> Self {
            // SAFETY: AVX present (caller).
            Avx(unsafe { _mm256_set1_ps(x) })
        }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self {
            // SAFETY: as `splat`.
            Avx(unsafe { _mm256_add_ps(self.0, o.0) })
        }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self {
            // SAFETY: as `splat`.
            Avx(unsafe { _mm256_mul_ps(self.0, o.0) })
        }
        #[inline(always)]
        unsafe fn even_from(self, o: Self) -> Self {
            // SAFETY: as `splat`. Mask bit i set: lane i from `o`.
            Avx(unsafe { _mm256_blend_ps::<0b1010_1010>(self.0, o.0) })
        }
        #[inline(always)]
        unsafe fn odd_from(self, o: Self) -> Self {
            // SAFETY: as `splat`.
            Avx(unsafe { _mm256_blend_ps::<0b1010_1010>(o.0, self.0) })
        }
    }

    /// [`super::run_pass`] compiled for AVX.
    ///
    /// # Safety
    /// As [`super::run_pass`], and the CPU has AVX.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn run_pass_avx<R: RowAccess>(
        rows: &R,
        dir: Direction,
        pass: &[(Substep, usize)],
        task: usize,
        r0: usize,
        r1: usize,
    ) {
        // SAFETY: forwarded contract.
        unsafe { run_pass_with::<Avx, R>(rows, dir, pass, task, r0, r1) }
    }
}

// Row kernels. `n` is the last sample index of a row (even), `s` the memory
// stride between samples; every row slice has `n·s + 1` elements (asserted
// on entry, after which all indices below are in bounds by the loop
// bounds). Sums run in the order of the per-step reference (DESIGN §2
// masks: x outermost for predicts; masks x, y, z with z outermost for
// updates), in the vector lanes as in the scalar loops, so results match it
// exactly. The vector loops (unit stride only) compute whole vectors and
// keep the other parity's lanes unchanged; the scalar loops finish the row.
//
// # Safety (every kernel)
// `V`'s instructions are available, and `V::N == 0` unless `s == 1`.

#[inline(always)]
fn check_rows(rows: &[&[f32]], n: usize, s: usize) {
    assert!(rows.iter().all(|r| r.len() == n * s + 1));
}

/// `*v.get(i)` without the check: `i` is below the asserted row length.
#[inline(always)]
unsafe fn at(v: &[f32], i: usize) -> f32 {
    debug_assert!(i < v.len());
    // SAFETY: caller.
    unsafe { *v.get_unchecked(i) }
}

/// `v[i] += x` without the check, as [`at`].
#[inline(always)]
unsafe fn add_at(v: &mut [f32], i: usize, x: f32) {
    debug_assert!(i < v.len());
    // SAFETY: caller.
    unsafe { *v.get_unchecked_mut(i) += x }
}

/// x-edges: `v[k] += w·(v[k−1] + v[k+1])` for odd `k`.
#[inline(always)]
unsafe fn predict_x<V: Vector>(v: &mut [f32], n: usize, s: usize, w: f32) {
    check_rows(&[v], n, s);
    let mut k = 1;
    // SAFETY: vector accesses cover samples k−1 … k+N ≤ n (loop bound).
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = v.as_mut_ptr();
            while k + V::N <= n {
                let o = V::load(p.add(k));
                let sum = V::load(p.add(k - 1)).add(V::load(p.add(k + 1)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k < n {
            let x = w * (at(v, (k - 1) * s) + at(v, (k + 1) * s));
            add_at(v, k * s, x);
            k += 2;
        }
    }
}

/// y- and z-edges: `out[k] += w·(a[k] + b[k])` for even `k`.
#[inline(always)]
unsafe fn predict_2_even<V: Vector>(
    out: &mut [f32],
    [a, b]: [&[f32]; 2],
    n: usize,
    s: usize,
    w: f32,
) {
    check_rows(&[out, a, b], n, s);
    let mut k = 0;
    // SAFETY: vector accesses cover samples k … k+N−1 ≤ n.
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            while k + V::N <= n + 1 {
                let o = V::load(p.add(k));
                let sum = V::load(a.as_ptr().add(k)).add(V::load(b.as_ptr().add(k)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k <= n {
            let x = w * (at(a, k * s) + at(b, k * s));
            add_at(out, k * s, x);
            k += 2;
        }
    }
}

/// xy- and xz-faces: `out[k] += w·(a[k−1] + b[k−1] + a[k+1] + b[k+1])` for
/// odd `k`.
#[inline(always)]
unsafe fn predict_4_odd<V: Vector>(
    out: &mut [f32],
    [a, b]: [&[f32]; 2],
    n: usize,
    s: usize,
    w: f32,
) {
    check_rows(&[out, a, b], n, s);
    let mut k = 1;
    // SAFETY: vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            let (pa, pb) = (a.as_ptr(), b.as_ptr());
            while k + V::N <= n {
                let o = V::load(p.add(k));
                let sum = V::load(pa.add(k - 1))
                    .add(V::load(pb.add(k - 1)))
                    .add(V::load(pa.add(k + 1)))
                    .add(V::load(pb.add(k + 1)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k < n {
            let (l, h) = ((k - 1) * s, (k + 1) * s);
            let x = w * (at(a, l) + at(b, l) + at(a, h) + at(b, h));
            add_at(out, k * s, x);
            k += 2;
        }
    }
}

/// yz-faces: `out[k] += w·Σ rows[i][k]` for even `k`; rows `(y−,z−),
/// (y−,z+), (y+,z−), (y+,z+)`.
#[inline(always)]
unsafe fn predict_4_even<V: Vector>(
    out: &mut [f32],
    rows: [&[f32]; 4],
    n: usize,
    s: usize,
    w: f32,
) {
    let [a, b, c, d] = rows;
    check_rows(&[out, a, b, c, d], n, s);
    let mut k = 0;
    // SAFETY: vector accesses cover samples k … k+N−1 ≤ n.
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            while k + V::N <= n + 1 {
                let o = V::load(p.add(k));
                let sum = V::load(a.as_ptr().add(k))
                    .add(V::load(b.as_ptr().add(k)))
                    .add(V::load(c.as_ptr().add(k)))
                    .add(V::load(d.as_ptr().add(k)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k <= n {
            let i = k * s;
            let x = w * (at(a, i) + at(b, i) + at(c, i) + at(d, i));
            add_at(out, i, x);
            k += 2;
        }
    }
}

/// Cube centres: `out[k] += w·Σ` of the 8 corners for odd `k`; rows as
/// [`predict_4_even`], x outermost.
#[inline(always)]
unsafe fn predict_8_odd<V: Vector>(out: &mut [f32], rows: [&[f32]; 4], n: usize, s: usize, w: f32) {
    let [a, b, c, d] = rows;
    check_rows(&[out, a, b, c, d], n, s);
    let mut k = 1;
    // SAFETY: vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            let (pa, pb, pc, pd) = (a.as_ptr(), b.as_ptr(), c.as_ptr(), d.as_ptr());
            while k + V::N <= n {
                let o = V::load(p.add(k));
                let (l, h) = (k - 1, k + 1);
                let sum = V::load(pa.add(l))
                    .add(V::load(pb.add(l)))
                    .add(V::load(pc.add(l)))
                    .add(V::load(pd.add(l)))
                    .add(V::load(pa.add(h)))
                    .add(V::load(pb.add(h)))
                    .add(V::load(pc.add(h)))
                    .add(V::load(pd.add(h)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k < n {
            let (l, h) = ((k - 1) * s, (k + 1) * s);
            let x = w
                * (at(a, l)
                    + at(b, l)
                    + at(c, l)
                    + at(d, l)
                    + at(a, h)
                    + at(b, h)
                    + at(c, h)
                    + at(d, h));
            add_at(out, k * s, x);
            k += 2;
        }
    }
}

/// The corner loop of the updates: `corner(k, k−1, k+1)` (sample indices)
/// for the even `k` from `k0` to `n − 2`, then the mirrored end `k = n`. The
/// start `k = 0` is the caller's (before its vector loop).
#[inline(always)]
fn corners_from(k0: usize, n: usize, mut corner: impl FnMut(usize, usize, usize)) {
    let mut k = k0;
    while k < n {
        corner(k, k - 1, k + 1);
        k += 2;
    }
    corner(n, n - 1, n - 1);
}

/// Edge update of a corner row: `out[k] += w·(out[k−1] + out[k+1] + y−[k] +
/// y+[k] + z−[k] + z+[k])` for even `k`, x mirrored at the ends; rows `y−,
/// y+, z−, z+` (already mirrored).
#[inline(always)]
unsafe fn update_edge<V: Vector>(out: &mut [f32], rows: [&[f32]; 4], n: usize, s: usize, w: f32) {
    let [ym, yp, zm, zp] = rows;
    check_rows(&[out, ym, yp, zm, zp], n, s);
    // SAFETY: indices ≤ n·s; vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        let sum = |out: &[f32], k: usize, l: usize, h: usize| {
            let (k, l, h) = (k * s, l * s, h * s);
            at(out, l) + at(out, h) + at(ym, k) + at(yp, k) + at(zm, k) + at(zp, k)
        };
        let x = w * sum(out, 0, 1, 1);
        add_at(out, 0, x);
        let mut k = 1;
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            while k + V::N <= n {
                let o = V::load(p.add(k));
                let t = V::load(p.add(k - 1))
                    .add(V::load(p.add(k + 1)))
                    .add(V::load(ym.as_ptr().add(k)))
                    .add(V::load(yp.as_ptr().add(k)))
                    .add(V::load(zm.as_ptr().add(k)))
                    .add(V::load(zp.as_ptr().add(k)));
                o.add(wv.mul(t)).odd_from(o).store(p.add(k));
                k += V::N;
            }
        }
        corners_from(k + 1, n, |k, l, h| {
            let x = w * sum(out, k, l, h);
            add_at(out, k * s, x);
        });
    }
}

/// Face update of a corner row: `axis` rows `y−, y+, z−, z+` (xy faces at
/// `k ± 1` of the y-rows, xz at `k ± 1` of the z-rows) and `diagonal` rows
/// `(y−,z−), (y+,z−), (y−,z+), (y+,z+)` (yz faces at `k`), all mirrored.
#[inline(always)]
unsafe fn update_face<V: Vector>(
    out: &mut [f32],
    axis: [&[f32]; 4],
    diagonal: [&[f32]; 4],
    n: usize,
    s: usize,
    w: f32,
) {
    let [ym, yp, zm, zp] = axis;
    let [mm, pm, mp, pp] = diagonal;
    check_rows(&[out, ym, yp, zm, zp, mm, pm, mp, pp], n, s);
    // SAFETY: indices ≤ n·s; vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        let sum = |k: usize, l: usize, h: usize| {
            let (k, l, h) = (k * s, l * s, h * s);
            at(ym, l)
                + at(ym, h)
                + at(yp, l)
                + at(yp, h)
                + at(zm, l)
                + at(zm, h)
                + at(zp, l)
                + at(zp, h)
                + at(mm, k)
                + at(pm, k)
                + at(mp, k)
                + at(pp, k)
        };
        add_at(out, 0, w * sum(0, 1, 1));
        let mut k = 1;
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            let ld = |r: &[f32], i: usize| V::load(r.as_ptr().add(i));
            while k + V::N <= n {
                let (l, h) = (k - 1, k + 1);
                let o = V::load(p.add(k));
                let t = ld(ym, l)
                    .add(ld(ym, h))
                    .add(ld(yp, l))
                    .add(ld(yp, h))
                    .add(ld(zm, l))
                    .add(ld(zm, h))
                    .add(ld(zp, l))
                    .add(ld(zp, h))
                    .add(ld(mm, k))
                    .add(ld(pm, k))
                    .add(ld(mp, k))
                    .add(ld(pp, k));
                o.add(wv.mul(t)).odd_from(o).store(p.add(k));
                k += V::N;
            }
        }
        corners_from(k + 1, n, |k, l, h| add_at(out, k * s, w * sum(k, l, h)));
    }
}

/// Volume update of a corner row: rows `(y−,z−), (y+,z−), (y−,z+), (y+,z+)`
/// (mirrored), cube centres at `k ± 1`, z outermost.
#[inline(always)]
unsafe fn update_volume<V: Vector>(out: &mut [f32], rows: [&[f32]; 4], n: usize, s: usize, w: f32) {
    let [mm, pm, mp, pp] = rows;
    check_rows(&[out, mm, pm, mp, pp], n, s);
    // SAFETY: indices ≤ n·s; vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        let sum = |l: usize, h: usize| {
            let (l, h) = (l * s, h * s);
            at(mm, l)
                + at(mm, h)
                + at(pm, l)
                + at(pm, h)
                + at(mp, l)
                + at(mp, h)
                + at(pp, l)
                + at(pp, h)
        };
        add_at(out, 0, w * sum(1, 1));
        let mut k = 1;
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            let ld = |r: &[f32], i: usize| V::load(r.as_ptr().add(i));
            while k + V::N <= n {
                let (l, h) = (k - 1, k + 1);
                let o = V::load(p.add(k));
                let t = ld(mm, l)
                    .add(ld(mm, h))
                    .add(ld(pm, l))
                    .add(ld(pm, h))
                    .add(ld(mp, l))
                    .add(ld(mp, h))
                    .add(ld(pp, l))
                    .add(ld(pp, h));
                o.add(wv.mul(t)).odd_from(o).store(p.add(k));
                k += V::N;
            }
        }
        corners_from(k + 1, n, |k, l, h| add_at(out, k * s, w * sum(l, h)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// Uniform in `[-128, 128)` from the project's generator.
    fn random(lattice: &Lattice, seed: u64) -> Vec<f32> {
        let mut rng = crate::input::rng::SplitMix64::new(seed);
        (0..lattice.padded_len())
            .map(|_| ((rng.next_u64() >> 40) as f64 / (1u64 << 24) as f64 * 256.0 - 128.0) as f32)
            .collect()
    }

    /// Odd, even and prime dims with `K = 1 … 4`.
    fn cases() -> Vec<Lattice> {
        let dims: [[usize; 3]; 9] = [
            [2, 2, 2],
            [2, 3, 2],
            [5, 7, 3],
            [16, 16, 16],
            [13, 17, 11],
            [31, 8, 19],
            [23, 29, 37],
            [41, 6, 9],
            [3, 40, 17],
        ];
        dims.iter()
            .flat_map(|&d| (1..=4).map(move |k| Lattice::new(d, k).unwrap()))
            .collect()
    }

    /// The fused results must equal the per-step reference exactly: every
    /// sample is the same sum in the same order.
    fn assert_same(got: &[f32], want: &[f32], what: &str) {
        assert_eq!(got.len(), want.len());
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(g == w, "{what}: sample {i}: {g} vs reference {w}");
        }
    }

    #[test]
    fn encode_and_decode_match_the_per_step_reference() {
        for (t, lattice) in cases().into_iter().enumerate() {
            let what = format!("{:?} K={}", lattice.dims, lattice.octaves);
            let input = random(&lattice, t as u64);
            let mut fused = input.clone();
            let mut slow = input.clone();
            encode(&lattice, &mut fused);
            reference::encode(&lattice, &mut slow);
            assert_same(&fused, &slow, &format!("encode {what}"));
            decode(&lattice, &mut fused);
            reference::decode(&lattice, &mut slow);
            assert_same(&fused, &slow, &format!("decode {what}"));
            let err = fused
                .iter()
                .zip(&input)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(err < 1e-3, "{what}: round trip error {err}");
        }
    }

    #[test]
    fn single_levels_match_the_per_step_reference() {
        for (t, lattice) in cases().into_iter().enumerate().step_by(3) {
            let what = format!("{:?} K={}", lattice.dims, lattice.octaves);
            let mut fused = random(&lattice, 100 + t as u64);
            let mut slow = fused.clone();
            for level in (1..=lattice.finest_level()).rev() {
                encode_level(&lattice, &mut fused, level);
                reference::encode_level(&lattice, &mut slow, level);
                assert_same(&fused, &slow, &format!("encode level {level} {what}"));
            }
            for level in 1..=lattice.finest_level() {
                decode_level(&lattice, &mut fused, level);
                reference::decode_level(&lattice, &mut slow, level);
                assert_same(&fused, &slow, &format!("decode level {level} {what}"));
            }
        }
    }

    #[test]
    fn decode_levels_across_partial_octaves() {
        for lattice in [
            Lattice::new([19, 14, 23], 3).unwrap(),
            Lattice::new([9, 12, 7], 2).unwrap(),
        ] {
            let mut coeffs = random(&lattice, 7);
            reference::encode(&lattice, &mut coeffs);
            let finest = lattice.finest_level();
            for from in 0..=finest {
                let mut start = coeffs.clone();
                reference::decode_levels(&lattice, &mut start, 0, from);
                for to in from..=finest {
                    let mut fused = start.clone();
                    let mut slow = start.clone();
                    decode_levels(&lattice, &mut fused, from, to);
                    reference::decode_levels(&lattice, &mut slow, from, to);
                    assert_same(
                        &fused,
                        &slow,
                        &format!("{:?} levels {from}..{to}", lattice.dims),
                    );
                }
            }
        }
    }

    #[test]
    fn parallel_passes_match_the_reference() {
        // Planes above PARALLEL_PLANE in octave 0, several threads, so the
        // row chunks really run concurrently.
        let lattice = Lattice::new([130, 70, 9], 2).unwrap();
        assert!(lattice.padded[0] * lattice.padded[1] >= PARALLEL_PLANE);
        let input = random(&lattice, 11);
        let mut slow = input.clone();
        reference::encode(&lattice, &mut slow);
        for threads in [2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut fused = input.clone();
            pool.install(|| encode(&lattice, &mut fused));
            assert_same(&fused, &slow, &format!("encode on {threads} threads"));
            pool.install(|| decode(&lattice, &mut fused));
            let mut back = slow.clone();
            reference::decode(&lattice, &mut back);
            assert_same(&fused, &back, &format!("decode on {threads} threads"));
        }
    }

    /// Row accesses of the tasks of one pass, recorded.
    struct Audit<'a> {
        grid: Grid<'a>,
        log: Mutex<Vec<(usize, usize, usize, bool)>>,
    }

    impl RowAccess for Audit<'_> {
        fn geometry(&self) -> &Geometry {
            self.grid.geometry()
        }

        unsafe fn row(&self, task: usize, r: usize, p: usize) -> &[f32] {
            self.log.lock().unwrap().push((task, r, p, false));
            // SAFETY: forwarded; the audit runs its tasks one at a time.
            unsafe { self.grid.row(task, r, p) }
        }

        unsafe fn row_mut(&self, task: usize, r: usize, p: usize) -> &mut [f32] {
            self.log.lock().unwrap().push((task, r, p, true));
            // SAFETY: as `row`.
            unsafe { self.grid.row_mut(task, r, p) }
        }
    }

    /// Runs one octave like `transform_octave`, but with the tasks of every
    /// pass one after the other in reverse order, `chunks` of them, and
    /// checks the pass rules: a row written in a pass is touched by no other
    /// task of that pass.
    fn audited_octave(
        lattice: &Lattice,
        data: &mut [f32],
        octave: u32,
        dir: Direction,
        steps: StepSet,
        lanes: Lanes,
        chunks: usize,
    ) {
        let g = Geometry::new(lattice, octave);
        let rows = g.n[1] + 1;
        let chunks = chunks.min(rows);
        let audit = Audit {
            grid: Grid::new(data, g),
            log: Mutex::new(Vec::new()),
        };
        for (i, pass) in g.passes(dir, steps).iter().enumerate() {
            for chunk in (0..chunks).rev() {
                let (r0, r1) = chunk_rows(rows, chunks, chunk);
                // SAFETY: tasks run one at a time; the pass rules are what
                // this test checks.
                unsafe { run_pass(&audit, lanes, dir, pass, chunk, r0, r1) };
            }
            let log = std::mem::take(&mut *audit.log.lock().unwrap());
            let mut owner = std::collections::HashMap::new();
            for &(task, r, p, write) in &log {
                if write {
                    let first = *owner.entry((r, p)).or_insert(task);
                    assert_eq!(
                        first, task,
                        "pass {i} {pass:?}: row {r} plane {p} written by two tasks"
                    );
                }
            }
            for &(task, r, p, _) in &log {
                if let Some(&writer) = owner.get(&(r, p)) {
                    assert_eq!(
                        writer, task,
                        "pass {i} {pass:?}: row {r} plane {p} written by task {writer}, touched by task {task}"
                    );
                }
            }
        }
    }

    /// The lane types this machine can run.
    fn lane_types() -> Vec<Lanes> {
        #[allow(unused_mut)]
        let mut v = vec![Lanes::Scalar];
        #[cfg(target_arch = "x86_64")]
        {
            v.push(Lanes::Sse);
            if std::is_x86_feature_detected!("avx") {
                v.push(Lanes::Avx);
            }
        }
        v
    }

    #[test]
    fn audit_pass_rules_and_kernels() {
        let sets = [
            (StepSet::ALL, vec![Step::Edge, Step::Face, Step::Volume]),
            (StepSet::NONE.with(Step::Edge), vec![Step::Edge]),
            (StepSet::NONE.with(Step::Face), vec![Step::Face]),
            (StepSet::NONE.with(Step::Volume), vec![Step::Volume]),
            (
                StepSet::NONE.with(Step::Edge).with(Step::Face),
                vec![Step::Edge, Step::Face],
            ),
            (
                StepSet::NONE.with(Step::Face).with(Step::Volume),
                vec![Step::Face, Step::Volume],
            ),
        ];
        for (t, lattice) in [
            Lattice::new([37, 11, 13], 1).unwrap(),
            Lattice::new([21, 6, 17], 2).unwrap(),
            Lattice::new([3, 9, 3], 1).unwrap(),
        ]
        .into_iter()
        .enumerate()
        {
            let input = random(&lattice, 50 + t as u64);
            for octave in 0..lattice.octaves {
                let h = 1u32 << octave;
                // The level of an octave's step (its encode_level/decode_level).
                let level = |step: Step| lattice.level_of_step(octave, step);
                let lanes = if h == 1 {
                    lane_types()
                } else {
                    vec![Lanes::Scalar]
                };
                for (steps, order) in &sets {
                    for &lane in &lanes {
                        for chunks in [usize::MAX, 3] {
                            let what = format!(
                                "{:?} octave {octave} {order:?} {lane:?} chunks {chunks}",
                                lattice.dims
                            );
                            let mut fused = input.clone();
                            let mut slow = input.clone();
                            audited_octave(
                                &lattice,
                                &mut fused,
                                octave,
                                Direction::Encode,
                                *steps,
                                lane,
                                chunks,
                            );
                            for &step in order {
                                reference::encode_level(&lattice, &mut slow, level(step));
                            }
                            assert_same(&fused, &slow, &format!("encode {what}"));
                            audited_octave(
                                &lattice,
                                &mut fused,
                                octave,
                                Direction::Decode,
                                *steps,
                                lane,
                                chunks,
                            );
                            for &step in order.iter().rev() {
                                reference::decode_level(&lattice, &mut slow, level(step));
                            }
                            assert_same(&fused, &slow, &format!("decode {what}"));
                        }
                    }
                }
            }
        }
    }

    /// Planes of an in-memory array, counting reads and writes.
    struct Planes<'a> {
        data: &'a mut [f32],
        plane: usize,
        px: usize,
        reads: Vec<usize>,
        writes: Vec<usize>,
    }

    impl PlaneIo for Planes<'_> {
        fn read_plane(&mut self, z: usize, rows: usize, plane: &mut [f32]) -> crate::Result<()> {
            // Only the rows asked for: the others stay garbage.
            plane.fill(f32::NAN);
            let px = self.px;
            for y in (0..self.plane / px).step_by(rows) {
                plane[y * px..][..px].copy_from_slice(&self.data[z * self.plane + y * px..][..px]);
            }
            self.reads.push(z);
            Ok(())
        }
        fn write_plane(&mut self, z: usize, rows: usize, plane: &[f32]) -> crate::Result<()> {
            let px = self.px;
            for y in (0..self.plane / px).step_by(rows) {
                self.data[z * self.plane + y * px..][..px].copy_from_slice(&plane[y * px..][..px]);
            }
            self.writes.push(z);
            Ok(())
        }
    }

    #[test]
    fn streamed_sweeps_equal_the_in_memory_ones() {
        for (t, lattice) in cases().into_iter().enumerate().step_by(2) {
            let what = format!("{:?} K={}", lattice.dims, lattice.octaves);
            let plane = lattice.padded[0] * lattice.padded[1];
            let input = random(&lattice, 300 + t as u64);
            let mut want = input.clone();
            let mut got = input.clone();
            for octave in 0..lattice.octaves {
                encode_octave(&lattice, &mut want, octave);
                let mut io = Planes {
                    data: &mut got,
                    plane,
                    px: lattice.padded[0],
                    reads: vec![],
                    writes: vec![],
                };
                encode_octave_streamed(&lattice, &mut io, octave).unwrap();
                // Every plane of the octave read once, then written once.
                let h = 1usize << octave;
                let all: Vec<usize> = (0..lattice.padded[2]).step_by(h).collect();
                assert_eq!(io.reads, all, "{what} octave {octave}");
                assert_eq!(io.writes, all, "{what} octave {octave}");
                assert!(streamed_window(&lattice, octave) <= STREAMED_WINDOW);
                assert_same(&got, &want, &format!("encode octave {octave} {what}"));
            }
            for level in 1..=lattice.finest_level() {
                decode_level(&lattice, &mut want, level);
                let mut io = Planes {
                    data: &mut got,
                    plane,
                    px: lattice.padded[0],
                    reads: vec![],
                    writes: vec![],
                };
                decode_level_streamed(&lattice, &mut io, level).unwrap();
                assert_same(&got, &want, &format!("decode level {level} {what}"));
            }
        }
    }

    #[test]
    fn the_window_is_ten_planes() {
        // A predict at corner plane c touches planes c − 2 … c, an update
        // c − 1 … c + 1: the planes a streaming encoder has to hold.
        for schedule in [&ENCODE_SCHEDULE, &DECODE_SCHEDULE] {
            let (mut lo, mut hi) = (i64::MAX, i64::MIN);
            for s in schedule.iter() {
                let c = -(s.lag as i64);
                let (a, b) = if s.work == Work::Update {
                    (c - 1, c + 1)
                } else {
                    (c - 2, c)
                };
                lo = lo.min(a);
                hi = hi.max(b);
            }
            assert_eq!(hi - lo + 1, 10, "{schedule:?}");
        }
    }

    /// Old (per-step) against new (fused) on a 256³ volume, interleaved in
    /// one process so machine load hits both alike. Run with
    /// `cargo test --release -p tetralod --lib -- --ignored --nocapture timing`.
    #[test]
    #[ignore]
    fn timing_against_the_per_step_reference() {
        use std::time::Instant;
        let lattice = Lattice::new([256, 256, 256], 3).unwrap();
        let input = random(&lattice, 1);
        let mut coeffs = input.clone();
        encode(&lattice, &mut coeffs);
        type Transform = fn(&Lattice, &mut [f32]);
        let runs: [(&str, Transform, &[f32]); 4] = [
            ("per-step encode", reference::encode, &input),
            ("fused encode", encode, &input),
            ("per-step decode", reference::decode, &coeffs),
            ("fused decode", decode, &coeffs),
        ];
        let mut times = vec![Vec::new(); runs.len()];
        let mut data = input.clone();
        for _ in 0..7 {
            for (i, (_, f, from)) in runs.iter().enumerate() {
                data.copy_from_slice(from);
                let t = Instant::now();
                f(&lattice, &mut data);
                times[i].push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
        for ((name, _, _), mut t) in runs.iter().zip(times) {
            t.sort_by(|a, b| a.partial_cmp(b).unwrap());
            println!(
                "{name}: median {:.1} ms, min {:.1} ms",
                t[t.len() / 2],
                t[0]
            );
        }
    }
}
