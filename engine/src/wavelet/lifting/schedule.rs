//! The fused z-wavefront of one octave: which substep of the lifting runs
//! on which corner plane in which pass ([`ENCODE_SCHEDULE`],
//! [`DECODE_SCHEDULE`]), restricted to a set of steps, over the stride-`h`
//! grid of the octave ([`Geometry`]).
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
//! The window of a sweep is ten planes (encoding `j … j − 9`, decoding
//! `j + 1 … j − 8`). Why the passes are race free and equal the per-step
//! transform: [`super::passes::run_passes`].

use crate::wavelet::lattice::{Lattice, Step};
use Step::{Edge, Face, Volume};
use Work::{PredictFace, PredictVolume, PredictX, PredictYZ, Update};

/// The direction of a sweep: encoding removes vertices, decoding inserts
/// them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Direction {
    Encode,
    Decode,
}

/// A set of the steps of one octave.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct StepSet(u8);

impl StepSet {
    pub(super) const NONE: StepSet = StepSet(0);
    pub(super) const ALL: StepSet = StepSet(0b111);

    fn bit(step: Step) -> u8 {
        match step {
            Step::Edge => 1,
            Step::Face => 2,
            Step::Volume => 4,
        }
    }

    pub(super) fn with(self, step: Step) -> StepSet {
        StepSet(self.0 | StepSet::bit(step))
    }

    pub(super) fn contains(self, step: Step) -> bool {
        self.0 & StepSet::bit(step) != 0
    }
}

/// What a substep does to the rows of its planes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Work {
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
pub(super) struct Substep {
    pub(super) step: Step,
    pub(super) work: Work,
    pub(super) lag: usize,
    pub(super) phase: usize,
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
pub(super) const ENCODE_SCHEDULE: [Substep; 7] = [
    substep(Edge, PredictX, 0, 0),
    substep(Volume, Update, 8, 0),
    substep(Edge, PredictYZ, 0, 1),
    substep(Edge, Update, 2, 1),
    substep(Face, PredictFace, 2, 2),
    substep(Face, Update, 4, 3),
    substep(Volume, PredictVolume, 4, 4),
];

/// The decoding wavefront (module docs), in task order inside a phase.
pub(super) const DECODE_SCHEDULE: [Substep; 7] = [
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
pub(super) type Iteration = (usize, Vec<Vec<(Substep, usize)>>);

/// The stride-`h` grid of one octave inside the padded array.
#[derive(Clone, Copy, Debug)]
pub(super) struct Geometry {
    /// The last index per axis in octave units, `J_i = (N_i − 1)/h` (even,
    /// at least 2).
    pub(super) n: [usize; 3],
    /// Element strides of one octave unit per axis: `h`, `h·N_x`, `h·N_x·N_y`.
    pub(super) s: [usize; 3],
}

impl Geometry {
    pub(super) fn new(lattice: &Lattice, octave: u32) -> Geometry {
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
    pub(super) fn row_len(&self) -> usize {
        self.n[0] * self.s[0] + 1
    }

    /// The element index of sample 0 of row `r` in plane `p`, checked.
    #[inline(always)]
    pub(super) fn row_start(&self, r: usize, p: usize) -> usize {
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
    pub(super) fn passes(&self, dir: Direction, steps: StepSet) -> Vec<Vec<(Substep, usize)>> {
        self.iterations(dir, steps)
            .into_iter()
            .flat_map(|(_, passes)| passes)
            .collect()
    }

    /// [`Geometry::passes`] grouped by iteration: `(j, passes of j)` for the
    /// iterations that have work, in order.
    pub(super) fn iterations(&self, dir: Direction, steps: StepSet) -> Vec<Iteration> {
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
pub(super) fn below(i: usize) -> usize {
    if i == 0 {
        1
    } else {
        i - 1
    }
}

/// Neighbour `i + 1` of a corner index, mirrored at `n`.
#[inline(always)]
pub(super) fn above(i: usize, n: usize) -> usize {
    if i == n {
        n - 1
    } else {
        i + 1
    }
}
