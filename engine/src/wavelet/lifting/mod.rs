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
//! # How the pieces fit
//!
//! All steps of one octave run as one fused z-wavefront: a sweep over its
//! z-planes in iterations of a few parallel passes, each pass split into
//! row chunks, one task each. This file holds the API; single levels
//! ([`encode_level`], `decode_level`) and partial octaves in
//! [`decode_levels`] run the same sweep with only their steps enabled.
//!
//! - `schedule`: the wavefront (which substep runs on which plane in which
//!   pass) over the stride-`h` grid of an octave.
//! - `passes`: `RowAccess` (the kernels reach the data only as row slices)
//!   and the runner of a pass's substeps on a task's rows; its doc proves
//!   the passes race free and bit-identical to the per-step transform.
//! - `in_memory`: the driver over the whole array ([`encode`], [`decode`]).
//! - `streamed`: the driver over a ring of planes kept outside memory
//!   (`PlaneIo`, the streaming store encoder), same passes and kernels.
//! - `kernels`: the row kernels, written once over a `Vector` type from
//!   `lanes` (scalar), or `simd` (SSE2, or AVX when the CPU has it): at unit
//!   stride (octave 0, 7/8 of the samples) they work on whole vectors,
//!   storing the lanes of the other parity back unchanged.
//! - [`reference`](mod@reference): the per-step transform the fused one is tested and
//!   benchmarked against.

mod in_memory;
mod kernels;
mod lanes;
mod passes;
pub mod reference;
mod schedule;
#[cfg(target_arch = "x86_64")]
mod simd;
mod streamed;
#[cfg(test)]
mod tests;

use crate::wavelet::lattice::{Lattice, Step};
use in_memory::transform_octave;
use schedule::{Direction, StepSet};
pub(crate) use streamed::{decode_level_streamed, encode_octave_streamed, PlaneIo};
pub use streamed::{streamed_window, STREAMED_WINDOW};

/// The update weight `w` of a step.
pub(crate) fn update_weight(step: Step) -> f32 {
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
pub(crate) fn encode_octave(lattice: &Lattice, data: &mut [f32], octave: u32) {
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
pub(crate) fn decode_level(lattice: &Lattice, data: &mut [f32], level: u32) {
    assert_eq!(data.len(), lattice.padded_len());
    assert!(
        (1..=lattice.finest_level()).contains(&level),
        "level {level} out of range"
    );
    let ls = lattice.level_step(level);
    let steps = StepSet::NONE.with(ls.step);
    transform_octave(lattice, data, ls.octave, Direction::Decode, steps);
}
