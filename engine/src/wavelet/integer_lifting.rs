//! The reversible integer lifting (the store's lossless mode, in the style
//! of JPEG 2000's reversible 5/3): the masks and order
//! of [`crate::wavelet::lifting`] (DESIGN §2) with floor rounding, on `i32` samples.
//!
//! # The rules
//!
//! For a step of octave `o` (half stride `h`), `n` the number of predictor
//! corners (2 edge, 4 face, 8 cube) and `W` the update divisor (4 edge, 16
//! face, 64 cube; the f32 weight is `1/W`):
//!
//! - predict (encode): `d = v − ⌊(Σ corners + n/2) / n⌋`;
//! - update (encode): `○ += ⌊(Σ adjacent details + W/2) / W⌋` (the 6, 12 or
//!   8 details of the step; a missing one beyond the box is its mirror
//!   image inside, as in the f32 transform);
//! - decoding runs the steps in reverse order with the inverse operations:
//!   `○ −= ⌊(Σ details + W/2) / W⌋`, then `v = d + ⌊(Σ corners + n/2) / n⌋`.
//!
//! `⌊·⌋` is the floor (division rounding toward −∞), sums are exact (`i64`).
//! The transform is exactly invertible because each step reads only values
//! it does not change: a predict reads corners and writes the mask's
//! sub-lattice, an update reads details and writes corners. Fields linear
//! over the box give zero details (the corner sum of a linear field is `n`
//! times the centre value). Outputs stay within a few units of the input's
//! range, so u8, u16 and i16 volumes fit comfortably in `i32`.
//!
//! `A_ℓ` of the integer mode is the integer inverse transform up to level
//! `ℓ` ([`decode_levels`]); the local decoder
//! ([`crate::decode::local_decode`]) and the diamond metadata of an integer-mode
//! store ([`crate::wavelet::transform::Transform::Integer`]) follow these rules.
//!
//! The kernels are generic over the sample storage ([`IntSample`]): `i32`,
//! or `f32` holding integers (exact below `2^24`), which is how the rest of
//! the engine keeps integer-mode coefficients, so one array type serves
//! both transforms.

use crate::wavelet::lattice::{Lattice, LevelStep, Step};
use rayon::prelude::*;

/// Storage of integer samples: `i32`, or `f32` holding exact integers.
pub trait IntSample: Copy + Send + Sync {
    /// The sample as an exact integer (f32 values truncate toward zero).
    fn to_i64(self) -> i64;
    /// The storage of integer `v` (exact within the storage's range).
    fn from_i64(v: i64) -> Self;
}

impl IntSample for i32 {
    #[inline]
    fn to_i64(self) -> i64 {
        self as i64
    }
    #[inline]
    fn from_i64(v: i64) -> Self {
        v as i32
    }
}

impl IntSample for f32 {
    #[inline]
    fn to_i64(self) -> i64 {
        self as i64
    }
    #[inline]
    fn from_i64(v: i64) -> Self {
        v as f32
    }
}

/// The update divisor `W` of a step (the inverse of its f32 weight).
pub fn update_divisor(step: Step) -> i64 {
    match step {
        Step::Edge => 4,
        Step::Face => 16,
        Step::Volume => 64,
    }
}

/// `⌊(sum + n/2) / n⌋` for `n > 0`: an arithmetic shift for the powers of
/// two every lifting step divides by (floor division, as `div_euclid`, at
/// a fraction of an integer division's cost).
#[inline]
pub fn rounded_mean(sum: i64, n: i64) -> i64 {
    if n & (n - 1) == 0 {
        (sum + n / 2) >> n.trailing_zeros()
    } else {
        (sum + n / 2).div_euclid(n)
    }
}

/// Integer samples into integer coefficients, in place (levels finest
/// first).
pub fn encode<T: IntSample>(lattice: &Lattice, data: &mut [T]) {
    for level in (1..=lattice.finest_level()).rev() {
        encode_level(lattice, data, level);
    }
}

/// The exact inverse of [`encode`].
pub fn decode<T: IntSample>(lattice: &Lattice, data: &mut [T]) {
    decode_levels(lattice, data, 0, lattice.finest_level());
}

/// Decodes levels `from+1 ..= to` in place (`A_to` on the vertices of level
/// ≤ `to` afterwards).
pub fn decode_levels<T: IntSample>(lattice: &Lattice, data: &mut [T], from: u32, to: u32) {
    for level in from + 1..=to {
        decode_level(lattice, data, level);
    }
}

/// Encodes octave `octave` (its three levels, finest first).
pub fn encode_octave<T: IntSample>(lattice: &Lattice, data: &mut [T], octave: u32) {
    let k = lattice.octaves;
    let coarsest = 3 * (k - 1 - octave) + 1;
    for level in (coarsest..coarsest + 3).rev() {
        encode_level(lattice, data, level);
    }
}

/// Removes the vertices of `level`.
pub fn encode_level<T: IntSample>(lattice: &Lattice, data: &mut [T], level: u32) {
    assert_eq!(data.len(), lattice.padded_len());
    let ls = lattice.level_step(level);
    for &mask in ls.step.masks() {
        predict(lattice, data, ls, mask, -1);
    }
    update(lattice, data, ls, 1);
}

/// Inserts the vertices of `level`.
pub fn decode_level<T: IntSample>(lattice: &Lattice, data: &mut [T], level: u32) {
    assert_eq!(data.len(), lattice.padded_len());
    let ls = lattice.level_step(level);
    update(lattice, data, ls, -1);
    for &mask in ls.step.masks() {
        predict(lattice, data, ls, mask, 1);
    }
}

fn axis_coords(n: usize, stride: usize, odd: bool) -> impl Iterator<Item = usize> {
    let start = if odd { stride / 2 } else { 0 };
    (start..n).step_by(stride)
}

/// The z-planes of `data` (`plane` samples each) split into those
/// `written` picks, mutable with their z, and the others, shared, by z
/// (`None` for a written one): a pass writes only its own planes and reads
/// only the others and its own, so its planes run in parallel.
#[allow(clippy::type_complexity)]
fn split_planes<T>(
    data: &mut [T],
    plane: usize,
    written: impl Fn(usize) -> bool,
) -> (Vec<(usize, &mut [T])>, Vec<Option<&[T]>>) {
    let mut mine = Vec::new();
    let mut others = Vec::new();
    for (z, p) in data.chunks_mut(plane).enumerate() {
        if written(z) {
            mine.push((z, p));
            others.push(None);
        } else {
            others.push(Some(&*p));
        }
    }
    (mine, others)
}

/// `v += sign · ⌊(Σ corners + n/2)/n⌋` on the sub-lattice of `mask`, its
/// z-planes in parallel (a predict reads only corners, which it never
/// changes: in the planes `z ± h` along an odd z, else in its own plane).
fn predict<T: IntSample>(lattice: &Lattice, data: &mut [T], ls: LevelStep, mask: u8, sign: i64) {
    let h = ls.half_stride() as usize;
    let [px, py, _] = lattice.padded;
    let start_z = if mask & 4 != 0 { h } else { 0 };
    let (mut mine, others) = split_planes(data, px * py, |z| z % (2 * h) == start_z);
    mine.par_iter_mut().for_each(|(z, here)| {
        let corners = (mask & 4 != 0).then(|| {
            let side = |q: usize| others[q].expect("corner planes are not written");
            [side(*z - h), side(*z + h)]
        });
        predict_plane(here, corners, [px, py], h, mask, sign);
    });
}

/// The predict of `mask`'s points in one z-plane `here` (half stride `h`):
/// their corners in the planes `z ± h` (`corners`) along an odd z, else in
/// `here` itself. One plane of [`predict`], and of the streamed encoder's
/// sweep.
pub(crate) fn predict_plane<T: IntSample>(
    here: &mut [T],
    corners: Option<[&[T]; 2]>,
    [px, py]: [usize; 2],
    h: usize,
    mask: u8,
    sign: i64,
) {
    let stride = 2 * h;
    // In-plane corner offsets; along an odd z, in both planes z ± h.
    let mut offsets: Vec<isize> = vec![0];
    for (axis, step) in [1, px].into_iter().enumerate() {
        if mask & (1 << axis) != 0 {
            let d = (h * step) as isize;
            offsets = offsets.iter().flat_map(|&o| [o - d, o + d]).collect();
        }
    }
    let n = (offsets.len() * if corners.is_some() { 2 } else { 1 }) as i64;
    for y in axis_coords(py, stride, mask & 2 != 0) {
        for x in axis_coords(px, stride, mask & 1 != 0) {
            let p = x + px * y;
            let at = |o: isize| (p as isize + o) as usize;
            let sum: i64 = match corners {
                Some([a, b]) => offsets
                    .iter()
                    .map(|&o| a[at(o)].to_i64() + b[at(o)].to_i64())
                    .sum(),
                None => offsets.iter().map(|&o| here[at(o)].to_i64()).sum(),
            };
            here[p] = T::from_i64(here[p].to_i64() + sign * rounded_mean(sum, n));
        }
    }
}

/// `q ± h` along an axis of `n` samples, a missing one mirrored inside.
#[inline]
fn neighbours(q: usize, h: usize, n: usize) -> [usize; 2] {
    let lo = if q >= h { q - h } else { q + h };
    let hi = if q + h < n { q + h } else { q - h };
    [lo, hi]
}

/// `○ += sign · ⌊(Σ details + W/2)/W⌋` on every stride-`2h` corner, the
/// corner planes in parallel (an update reads only details, which it
/// never changes: in the planes `z ± h` and in its own plane).
fn update<T: IntSample>(lattice: &Lattice, data: &mut [T], ls: LevelStep, sign: i64) {
    let h = ls.half_stride() as usize;
    let [px, py, pz] = lattice.padded;
    let (mut mine, others) = split_planes(data, px * py, |z| z % (2 * h) == 0);
    mine.par_iter_mut().for_each(|(z, here)| {
        let nz = neighbours(*z, h, pz).map(|q| others[q].expect("detail planes are not written"));
        update_plane(here, nz, [px, py], ls, sign);
    });
}

/// The update of the corners in one corner plane `here`, whose detail
/// planes `z ± h` (mirrored at the ends) are `details`. One plane of
/// [`update`], and of the streamed encoder's sweep.
pub(crate) fn update_plane<T: IntSample>(
    here: &mut [T],
    details: [&[T]; 2],
    [px, py]: [usize; 2],
    ls: LevelStep,
    sign: i64,
) {
    let h = ls.half_stride() as usize;
    let w = update_divisor(ls.step);
    let masks = ls.step.masks();
    for y in axis_coords(py, 2 * h, false) {
        let ny = neighbours(y, h, py);
        for x in axis_coords(px, 2 * h, false) {
            let nx = neighbours(x, h, px);
            let mut sum = 0i64;
            for &mask in masks {
                let xs: &[usize] = if mask & 1 != 0 {
                    &nx
                } else {
                    std::slice::from_ref(&x)
                };
                let ys: &[usize] = if mask & 2 != 0 {
                    &ny
                } else {
                    std::slice::from_ref(&y)
                };
                let mut add = |p: &[T]| {
                    for &yy in ys {
                        for &xx in xs {
                            sum += p[xx + px * yy].to_i64();
                        }
                    }
                };
                if mask & 4 != 0 {
                    add(details[0]);
                    add(details[1]);
                } else {
                    add(here);
                }
            }
            let i = x + px * y;
            here[i] = T::from_i64(here[i].to_i64() + sign * rounded_mean(sum, w));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wavelet::lattice::pad;

    fn lattices() -> Vec<Lattice> {
        [
            ([2, 2, 2], 1),
            ([5, 7, 3], 1),
            ([13, 17, 11], 2),
            ([31, 8, 19], 3),
            ([16, 16, 16], 4),
            ([9, 40, 6], 2),
        ]
        .into_iter()
        .map(|(d, k)| Lattice::new(d, k).unwrap())
        .collect()
    }

    /// Padded integer samples uniform in `lo ..= hi`.
    fn random(lattice: &Lattice, lo: i64, hi: i64, seed: u64) -> Vec<i32> {
        let mut rng = crate::input::rng::SplitMix64::new(seed);
        let n: usize = lattice.dims.iter().product();
        let data: Vec<f32> = (0..n)
            .map(|_| (lo + (rng.next_u64() % (hi - lo + 1) as u64) as i64) as f32)
            .collect();
        pad(lattice, &data).into_iter().map(|v| v as i32).collect()
    }

    #[test]
    fn round_trips_u8_u16_i16_exactly() {
        for (t, lattice) in lattices().into_iter().enumerate() {
            for (lo, hi) in [(0, 255), (0, 65535), (-32768, 32767)] {
                let input = random(&lattice, lo, hi, t as u64 * 7 + hi as u64);
                let mut c = input.clone();
                encode(&lattice, &mut c);
                assert_ne!(c, input, "{:?}: the transform did something", lattice.dims);
                decode(&lattice, &mut c);
                assert_eq!(c, input, "{:?} range {lo}..{hi}", lattice.dims);
                // Level by level, and each level's decode undoes its encode.
                let mut d = input.clone();
                for level in (1..=lattice.finest_level()).rev() {
                    let before = d.clone();
                    encode_level(&lattice, &mut d, level);
                    let mut back = d.clone();
                    decode_level(&lattice, &mut back, level);
                    assert_eq!(back, before, "level {level}");
                }
            }
        }
    }

    #[test]
    fn rounding_is_floor_of_mean_plus_half() {
        // Against the real-number formula ⌊sum/n + 1/2⌋.
        for n in [1i64, 2, 3, 4, 6, 8, 16, 64] {
            for sum in (-300..300).chain([i32::MIN as i64 * 64, i32::MAX as i64 * 64]) {
                let want = (sum as f64 / n as f64 + 0.5).floor() as i64;
                assert_eq!(rounded_mean(sum, n), want, "sum {sum} n {n}");
            }
        }
    }

    #[test]
    fn linear_fields_have_zero_details() {
        // Dims 2^K·m + 1: no padding, the field is linear on the whole grid.
        let lattice = Lattice::new([17, 9, 33], 3).unwrap();
        let [px, py, _] = lattice.padded;
        let mut c: Vec<i32> = (0..lattice.padded_len())
            .map(|i| {
                let (x, y, z) = (i % px, (i / px) % py, i / (px * py));
                (3 * x as i32) + (5 * y as i32) - (2 * z as i32) + 7
            })
            .collect();
        let input = c.clone();
        encode(&lattice, &mut c);
        let k = 1usize << lattice.octaves;
        for (i, (&v, &w)) in c.iter().zip(&input).enumerate() {
            let (x, y, z) = (i % px, (i / px) % py, i / (px * py));
            if x % k == 0 && y % k == 0 && z % k == 0 {
                // Zero details leave the coarsest samples as they were.
                assert_eq!(v, w, "coarsest sample {i}");
            } else {
                assert_eq!(v, 0, "detail at {x},{y},{z}");
            }
        }
    }

    #[test]
    fn floor_rounding_matches_the_f32_transform_within_a_few_units() {
        // The same masks: integer and f32 coefficients differ by the
        // accumulated rounding only (≤ 1 per step touching a sample).
        let lattice = Lattice::new([21, 14, 18], 2).unwrap();
        let input = random(&lattice, 0, 255, 3);
        let mut ints = input.clone();
        encode(&lattice, &mut ints);
        let mut floats: Vec<f32> = input.iter().map(|&v| v as f32).collect();
        crate::wavelet::lifting::encode(&lattice, &mut floats);
        let worst = ints
            .iter()
            .zip(&floats)
            .map(|(&a, &b)| (a as f32 - b).abs())
            .fold(0.0, f32::max);
        assert!(worst <= 4.0, "largest difference {worst}");
    }
}
