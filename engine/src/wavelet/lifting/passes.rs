//! One wavefront pass on the rows of its tasks: [`RowAccess`] (row slices
//! of the whole array or of a ring of planes), the split of a pass into
//! row chunks, [`run_passes`] (with the pass rules: why the parallel tasks
//! are race free and compute the per-step sums) and [`run_pass`], which
//! runs a task's substeps through the row kernels at the octave's lanes.

use super::kernels::{
    predict_2_even, predict_4_even, predict_4_odd, predict_8_odd, predict_x, update_edge,
    update_face, update_volume,
};
use super::lanes::{Lanes, NoLanes, Vector};
use super::schedule::{above, below, Direction, Geometry, Substep, Work};
#[cfg(target_arch = "x86_64")]
use super::simd;
use super::update_weight;
use crate::wavelet::lattice::Step;
use rayon::prelude::*;

/// Row slices of the coefficient array for the tasks of a wavefront pass.
///
/// A row `(r, p)` is the slice of `row_len()` elements starting at
/// `row_start(r, p)`: the octave's samples `0 … n[0]` of that row and the
/// finer samples between them. Distinct rows of one octave never overlap.
///
/// # Safety
/// [`RowAccess::row`] and [`RowAccess::row_mut`] hand out references into
/// one shared array: callers keep to the pass rules of [`run_passes`].
pub(super) trait RowAccess: Sync {
    /// The octave grid the rows belong to.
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

/// Planes smaller than this many samples are transformed on one thread.
pub(super) const PARALLEL_PLANE: usize = 8 * 1024;
/// Row chunks per thread in a pass (load balance against task overhead).
const CHUNKS_PER_THREAD: usize = 4;
/// The fewest rows in a chunk.
const MIN_CHUNK_ROWS: usize = 4;

/// Rows `r0..r1` of chunk `chunk` out of `chunks` over `rows` rows.
pub(super) fn chunk_rows(rows: usize, chunks: usize, chunk: usize) -> (usize, usize) {
    (chunk * rows / chunks, (chunk + 1) * rows / chunks)
}

/// The number of row chunks (one task each) in every pass over grid `g`:
/// one on a single thread or for planes under [`PARALLEL_PLANE`] samples.
pub(super) fn chunk_count(g: &Geometry) -> usize {
    let rows = g.n[1] + 1;
    let plane = (g.n[0] + 1) * rows;
    let threads = rayon::current_num_threads();
    if threads == 1 || plane < PARALLEL_PLANE {
        1
    } else {
        (threads * CHUNKS_PER_THREAD).min(rows.div_ceil(MIN_CHUNK_ROWS))
    }
}

/// Runs `passes` in order on `rows`, each pass as `chunks` tasks over
/// contiguous row chunks (in parallel unless `chunks == 1`).
///
/// # Safety
/// `passes` come from the schedule of the geometry of `rows`
/// ([`Geometry::passes`], [`Geometry::iterations`]) and `lanes` from
/// [`Lanes::detect`] for its stride: the passes then keep the pass rules.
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
pub(super) unsafe fn run_passes<R: RowAccess>(
    rows: &R,
    lanes: Lanes,
    dir: Direction,
    passes: &[Vec<(Substep, usize)>],
    chunks: usize,
) {
    let row_count = rows.geometry().n[1] + 1;
    for pass in passes {
        let task = |chunk: usize| {
            let (r0, r1) = chunk_rows(row_count, chunks, chunk);
            // SAFETY: the tasks of this pass own disjoint row chunks and
            // the schedule keeps the pass rules (doc comment); `lanes`
            // was detected for this CPU and this stride (caller).
            unsafe { run_pass(rows, lanes, dir, pass, chunk, r0, r1) };
        };
        if chunks == 1 {
            task(0);
        } else {
            (0..chunks).into_par_iter().for_each(task);
        }
    }
}

/// Runs the substeps of one pass on rows `r0..r1` as task `task`.
///
/// # Safety
/// The pass rules of [`run_passes`]; `lanes` from [`Lanes::detect`]
/// for this grid's stride.
pub(super) unsafe fn run_pass<R: RowAccess>(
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
pub(super) unsafe fn run_pass_with<V: Vector, R: RowAccess>(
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
