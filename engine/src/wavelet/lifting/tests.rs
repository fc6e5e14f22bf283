//! Tests of the fused wavefront against the per-step reference: whole
//! transforms, single levels, partial octaves, parallel passes, an audit of
//! the pass rules for every lane type, and the streamed sweeps against the
//! in-memory ones.

use super::in_memory::Grid;
use super::lanes::Lanes;
use super::passes::{chunk_rows, run_pass, RowAccess, PARALLEL_PLANE};
use super::schedule::{Direction, Geometry, StepSet, Work, DECODE_SCHEDULE, ENCODE_SCHEDULE};
use super::streamed::PlaneIo;
use super::*;
use crate::wavelet::lattice::{Lattice, Step};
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
