//! The streamed driver: the same wavefront over z-planes kept outside
//! memory ([`PlaneIo`]), on a ring of the planes the current iteration
//! touches ([`RingRows`]). A plane is read once when the window reaches it
//! and written back once it has left it; the rows are the same slices at
//! the same strides as in memory, so the results are bit-identical.

use super::lanes::Lanes;
use super::passes::{chunk_count, run_passes, RowAccess};
use super::schedule::{above, below, Direction, Geometry, Iteration, StepSet, Substep, Work};
use crate::wavelet::lattice::{Lattice, Step};
use std::marker::PhantomData;

/// Full-resolution z-planes of the padded grid (`N_x·N_y` samples each, x
/// fastest) for the streamed sweeps: the sweep reads a plane once when its
/// window reaches it and writes it back once when the window has left it.
/// Only the rows `y ≡ 0 (mod rows)` matter (an octave's sweep touches no
/// other): a read must fill at least those, a write must store only those.
pub(crate) trait PlaneIo {
    /// Reads plane `z` into `plane` (at least its rows `y ≡ 0 (mod rows)`).
    fn read_plane(&mut self, z: usize, rows: usize, plane: &mut [f32]) -> crate::Result<()>;
    /// Writes the rows `y ≡ 0 (mod rows)` of `plane` back as plane `z`.
    fn write_plane(&mut self, z: usize, rows: usize, plane: &[f32]) -> crate::Result<()>;
}

/// [`encode_octave`](super::encode_octave) over planes kept outside memory: the same passes and
/// kernels (bit-identical results) on a ring of the planes `z = p·2^o`
/// the wavefront currently touches (at most [`streamed_window`] of them).
pub(crate) fn encode_octave_streamed(
    lattice: &Lattice,
    planes: &mut impl PlaneIo,
    octave: u32,
) -> crate::Result<()> {
    assert!(octave < lattice.octaves, "octave {octave} out of range");
    transform_octave_streamed(lattice, planes, octave, Direction::Encode, StepSet::ALL)
}

/// [`decode_level`](super::decode_level) over planes kept outside memory (bit-identical, as
/// [`encode_octave_streamed`]).
pub(crate) fn decode_level_streamed(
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

/// [`transform_octave`](super::in_memory::transform_octave) on planes read
/// and written through `io`: the same iterations and passes, each iteration
/// after the planes it touches have been read; a plane is written back once
/// no later iteration touches it. Rows are the same slices at the same
/// strides, so the same kernels run and the results are bit-identical.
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
    let chunks = chunk_count(&g);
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
            // SAFETY: the passes of the geometry's schedule, as in memory;
            // `lanes` detected for this CPU and stride.
            unsafe { run_passes(&ring, lanes, dir, passes, chunks) };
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
