//! Per-diamond refinement bounds (DESIGN §5), computed once when encoding:
//! a nested object-space error (a length, world units), a conservative
//! nested value range, and nested bounding spheres.
//!
//! # Definitions
//!
//! For a diamond with centre `v` of level `ℓ` (its split inserts `v` with
//! detail `d_v`):
//!
//! - **Own error** `e_own(v) = min(R(v), |d_v| / g(v))`, where `g(v)` is the
//!   mean gradient magnitude (world units) of the level-`(ℓ−1)` field on the
//!   diamond's tetrahedra. Splitting `v` changes the field near `v` by about
//!   `|d_v|`; where the field has slope `g`, a level set moves by `Δf / g`.
//!   It never moves farther than the refinement domain, hence the `R(v)`
//!   cap (also used when `g = 0`).
//! - **Nested error** `e(v) = max(e_own(v), max_children e(c))`: the largest
//!   displacement any refinement below `v` can cause, so `e(child) ≤ e(v)`
//!   and the split predicate is monotone (a child never wants a split its
//!   parents do not).
//! - **Nested range** `[lo(v), hi(v)]`: the hull of every value that any
//!   vertex of `v`'s tetrahedra (`E1`, `E2`, the ring, `v`) can show at any
//!   level from its own to `3K`, and of the children's ranges. Every vertex of
//!   the refinement domain shows values inside it at every level, and the
//!   full-resolution samples inside are among them, so a range that excludes
//!   the isovalue proves that no surface passes there at any resolution.
//! - **Nested sphere**: centred at `v` with radius `R(v)` covering the
//!   diamond's vertices and the children's spheres. The geometry is
//!   self-similar, so `R` depends only on the class and the octave:
//!   `R_edge(o) = max(√2·h, √3/2·h + R_cube(o−1))`,
//!   `R_face(o) = max(√2·h, h + R_edge(o))`,
//!   `R_cube(o) = max(√3·h, h + R_face(o))` (`h = 2^o`, index units, times
//!   the largest spacing for world units; diamonds clipped by the box only
//!   get smaller, so the bound stays nested).
//!
//! # Quantization
//!
//! The error and range are computed in f32/f64 ([`ExactMeta`]) and then
//! quantized to 5 bytes a vertex, the same in memory and in a store: a u8
//! error code on a logarithmic grid rounded up, and two u16 range codes on a
//! uniform grid over the volume's range hull, lo rounded down and hi rounded
//! up (see [`Quantization`]). The decoded bounds contain the exact ones, and
//! since every rounding is monotone, nested exact bounds give nested decoded
//! bounds: the split predicate stays monotone.

use crate::diamond::{Diamond, Point};
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::{Lattice, MAX_OCTAVES};
use crate::wavelet::transform::Transform;
use rayon::prelude::*;
use smallvec::SmallVec;

/// Bytes of one vertex's quantized metadata, in memory and in a store: the
/// error code (u8), then the range's lo and hi codes (u16 little endian).
pub const META_CODE_BYTES: usize = 5;

/// The codes `(lo, hi)` of the empty range (of the entries that are no
/// diamonds). No non-empty range is coded so: that would need
/// `base + 65535·step ≤ lo ≤ hi ≤ base`.
pub const EMPTY_RANGE: (u16, u16) = (u16::MAX, 0);

/// The code bytes of a padded index that is not a diamond centre (a level-0
/// vertex): error 0 and the empty range, so it never asks for a split.
/// [`DiamondMeta::compute`] writes it for level-0 vertices and the store
/// (which holds no metadata for level 0) fills it in when reading, so
/// computed and stored metadata compare equal.
pub const NO_DIAMOND: [u8; META_CODE_BYTES] = pack(0, EMPTY_RANGE.0, EMPTY_RANGE.1);

const fn pack(error: u8, lo: u16, hi: u16) -> [u8; META_CODE_BYTES] {
    let [l0, l1] = lo.to_le_bytes();
    let [h0, h1] = hi.to_le_bytes();
    [error, l0, l1, h0, h1]
}

/// Error codes per octave of the logarithmic grid.
pub const ERROR_CODES_PER_OCTAVE: u32 = 16;

/// `2^(r/16)` for `r = 0 … 15`, as literals so that the error table is the
/// same on every platform (it is rebuilt from the stored `e_min`).
const ROOTS: [f64; 16] = [
    1.0,
    1.0442737824274138,
    1.0905077326652577,
    1.1387886347566916,
    1.189207115002721,
    1.241857812073484,
    1.2968395546510096,
    1.3542555469368927,
    std::f64::consts::SQRT_2,
    1.4768261459394993,
    1.5422108254079407,
    1.6104903319492543,
    1.681792830507429,
    1.7562521603732995,
    1.8340080864093424,
    1.9152065613971474,
];

/// The largest f32 `≤ x` (both candidates computed, then selected: the
/// rounding direction is data-dependent, a branch on it mispredicts).
#[inline]
fn f32_down(x: f64) -> f32 {
    let f = x as f32;
    let d = f.next_down();
    if f as f64 > x {
        d
    } else {
        f
    }
}

/// The smallest f32 `≥ x`.
#[inline]
fn f32_up(x: f64) -> f32 {
    let f = x as f32;
    let u = f.next_up();
    if (f as f64) < x {
        u
    } else {
        f
    }
}

/// The error grid's value of code `c ≥ 1`: `e_min·2^((c−1)/16)`, rounded up
/// to f32.
fn error_grid(e_min: f64, c: u8) -> f32 {
    let k = c as i32 - 1;
    let octave = (k / ERROR_CODES_PER_OCTAVE as i32) as u32;
    f32_up(e_min * ROOTS[(k % ERROR_CODES_PER_OCTAVE as i32) as usize] * (1u64 << octave) as f64)
}

/// The parameters of the quantization grids of one volume's metadata.
///
/// - Range: u16 codes on the uniform grid `base + c·step`, `c = 0 … 65535`,
///   decoded rounded down to f32 for a lo code and up for a hi code. A lo
///   code is `⌊(lo − base)/step⌋` (in f64), lowered while its grid value
///   `base + c·step` (f64) exceeds the true lo; a hi code
///   `⌊(hi − base)/step⌋`, raised while its grid value is below the true
///   hi. So the decoded range contains the
///   true one, and the coding is monotone (nested ranges stay nested).
///   `(65535, 0)` ([`EMPTY_RANGE`]) is the empty range. Where the data hold
///   infinite values, lo code 0 decodes to `−∞` (`open_below`) and hi code
///   65535 to `+∞` (`open_above`).
/// - Error: u8 codes on the logarithmic grid `e_min·2^((c−1)/16)` for
///   `c ≥ 1` (code 0 is exactly 0), rounded up to f32: a code is the
///   smallest whose value is `≥` the true error, so the decoded error
///   overestimates by less than `2^(1/16) − 1 ≈ 4.43 %` (errors below
///   `e_min` decode to `e_min`) and the coding is monotone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantization {
    /// The lowest range value, `base` (an f32 value).
    pub range_base: f64,
    /// The range grid's step, `> 0`.
    pub range_step: f64,
    /// The value of error code 1, `> 0`.
    pub error_min: f64,
    /// Lo code 0 decodes to `−∞`.
    pub open_below: bool,
    /// Hi code 65535 decodes to `+∞`.
    pub open_above: bool,
}

/// What the quantization grids need to know of a volume's exact metadata:
/// the hull of the finite range values, infinities at either end, the
/// largest error.
#[derive(Clone, Copy, Debug)]
pub struct MetaHull {
    lo_min: f32,
    hi_max: f32,
    open_below: bool,
    open_above: bool,
    e_max: f32,
}

impl MetaHull {
    pub fn empty() -> Self {
        MetaHull {
            lo_min: f32::INFINITY,
            hi_max: f32::NEG_INFINITY,
            open_below: false,
            open_above: false,
            e_max: 0.0,
        }
    }

    pub fn join(a: MetaHull, b: MetaHull) -> MetaHull {
        MetaHull {
            lo_min: a.lo_min.min(b.lo_min),
            hi_max: a.hi_max.max(b.hi_max),
            open_below: a.open_below | b.open_below,
            open_above: a.open_above | b.open_above,
            e_max: a.e_max.max(b.e_max),
        }
    }

    /// The hull of entries `(errors[i], los[i], his[i])`; branch-free per
    /// entry, so that the loop vectorises.
    pub fn scan(errors: &[f32], los: &[f32], his: &[f32]) -> MetaHull {
        let mut h = MetaHull::empty();
        for ((&e, &lo), &hi) in errors.iter().zip(los).zip(his) {
            h.e_max = h.e_max.max(if e.is_finite() { e } else { 0.0 });
            let filled = lo <= hi;
            // The lowest and highest finite values of a range lo ≤ hi.
            let least = if lo.is_finite() { lo } else { hi };
            let most = if hi.is_finite() { hi } else { lo };
            let finite = |v: f32, none: f32| if filled && v.is_finite() { v } else { none };
            h.lo_min = h.lo_min.min(finite(least, f32::INFINITY));
            h.hi_max = h.hi_max.max(finite(most, f32::NEG_INFINITY));
            h.open_below |= filled & (lo == f32::NEG_INFINITY);
            h.open_above |= filled & (hi == f32::INFINITY);
        }
        h
    }
}

impl Quantization {
    /// The grids for the exact metadata `exact`: the range grid spans the
    /// hull of its finite range values (of the non-empty ranges; a span
    /// of at least `max(|base|, 1)` when they are all equal), the error grid
    /// reaches its largest error with code 255.
    pub fn fit(exact: &ExactMeta) -> Self {
        const CHUNK: usize = 1 << 16;
        let hull = exact
            .error
            .par_chunks(CHUNK)
            .zip(
                exact
                    .range_lo
                    .par_chunks(CHUNK)
                    .zip(exact.range_hi.par_chunks(CHUNK)),
            )
            .map(|(e, (lo, hi))| MetaHull::scan(e, lo, hi))
            .reduce(MetaHull::empty, MetaHull::join);
        Self::fit_hull(hull)
    }

    /// [`Quantization::fit`] for metadata whose range values are all
    /// integers (the integer transform): a range grid of step 1 when the
    /// hull spans at most 65535, so that codes are the values themselves
    /// and lose nothing. Their high bytes are then nearly constant, which
    /// the compressed store squeezes out (a third smaller on MNI).
    pub fn fit_integer(exact: &ExactMeta) -> Self {
        Self::fit(exact).with_integer_grid()
    }

    /// These grids with a range step of 1 where that spans the range (see
    /// [`Quantization::fit_integer`]).
    pub fn with_integer_grid(mut self) -> Self {
        let top = self.range_base + u16::MAX as f64 * self.range_step;
        if self.range_base.fract() == 0.0 && top - self.range_base <= u16::MAX as f64 {
            self.range_step = 1.0;
        }
        self
    }

    /// [`Quantization::fit`] from the hull of the metadata (gathered in any
    /// order and chunking: it is made of minima and maxima).
    pub fn fit_hull(hull: MetaHull) -> Self {
        let (mut lo_min, mut hi_max) = (hull.lo_min as f64, hull.hi_max as f64);
        let (open_below, open_above) = (hull.open_below, hull.open_above);
        let e_max = hull.e_max as f64;
        if lo_min > hi_max {
            (lo_min, hi_max) = (0.0, 0.0);
        }
        let base = lo_min;
        // Constant data: any positive span keeps the codes apart.
        let top = if hi_max > base {
            hi_max
        } else {
            base + base.abs().max(1.0)
        };
        // The top code's grid value reaches the top despite rounding.
        let mut step = (top - base) / u16::MAX as f64;
        while base + u16::MAX as f64 * step < top {
            step = step.next_up();
        }
        let error_min = if e_max > 0.0 {
            let top = 254 / ERROR_CODES_PER_OCTAVE;
            let mut e_min =
                e_max / (ROOTS[(254 % ERROR_CODES_PER_OCTAVE) as usize] * (1u64 << top) as f64);
            while (error_grid(e_min, 255) as f64) < e_max {
                e_min = e_min.next_up();
            }
            e_min
        } else {
            1.0
        };
        Quantization {
            range_base: base,
            range_step: step,
            error_min,
            open_below,
            open_above,
        }
    }

    /// Whether the parameters can be used: a finite f32 base, a finite
    /// positive step whose top code decodes above the base, a finite
    /// positive `e_min`.
    pub fn is_valid(&self) -> bool {
        let base = self.range_base;
        base.is_finite()
            && base as f32 as f64 == base
            && self.range_step.is_finite()
            && self.range_step > 0.0
            && f32_down(base + u16::MAX as f64 * self.range_step) as f64 > base
            && self.error_min.is_finite()
            && self.error_min > 0.0
    }

    /// The decoded value of lo code `c` (`≤` every lo coded `c`).
    #[inline]
    pub fn decode_lo(&self, c: u16) -> f32 {
        if c == 0 && self.open_below {
            f32::NEG_INFINITY
        } else {
            f32_down(self.grid(c))
        }
    }

    /// The decoded value of hi code `c` (`≥` every hi coded `c`).
    #[inline]
    pub fn decode_hi(&self, c: u16) -> f32 {
        if c == u16::MAX && self.open_above {
            f32::INFINITY
        } else {
            f32_up(self.grid(c))
        }
    }

    /// `decode_lo(c) < iso`, without rounding to f32: for an f32 `iso`,
    /// `⌊g⌋_f32 < iso ⟺ g < iso`.
    #[inline]
    pub fn lo_below(&self, c: u16, iso: f32) -> bool {
        if c == 0 && self.open_below {
            iso > f32::NEG_INFINITY
        } else {
            self.grid(c) < iso as f64
        }
    }

    /// `iso ≤ decode_hi(c)`, without rounding to f32: for an f32 `iso`,
    /// `iso ≤ ⌈g⌉_f32 ⟺ g > iso⁻` (the f32 below `iso`).
    #[inline]
    pub fn hi_reaches(&self, c: u16, iso: f32) -> bool {
        if c == u16::MAX && self.open_above {
            !iso.is_nan()
        } else {
            self.grid(c) > iso.next_down() as f64
        }
    }

    /// The grid value of code `c`, before rounding to f32.
    #[inline]
    fn grid(&self, c: u16) -> f64 {
        self.range_base + c as f64 * self.range_step
    }

    /// `(x − base) / step` (monotone in `x`), truncated to the codes.
    #[inline]
    fn position(&self, x: f32) -> u16 {
        // Saturating: below the grid (and NaN) 0, above it 65535.
        ((x as f64 - self.range_base) / self.range_step) as u16
    }

    /// The lo code of `lo`: the largest code `c ≤ ⌊(lo − base)/step⌋`
    /// whose grid value is `≤ lo`, so that it decodes (rounded down) to
    /// `≤ lo`; monotone in `lo` (a maximum over a set growing with `lo`).
    /// 0 for NaN (the widest).
    #[inline]
    pub fn lo_code(&self, lo: f32) -> u16 {
        let x = lo as f64;
        let mut c = self.position(lo);
        // The f64 position is off by less than one code: one branchless
        // step down (vectorises), a loop only for grids finer than f64.
        c -= (c > 0 && self.grid(c) > x) as u16;
        if c > 0 && self.grid(c) > x {
            c = self.lower_slowly(c, x);
        }
        c
    }

    #[cold]
    fn lower_slowly(&self, mut c: u16, x: f64) -> u16 {
        while c > 0 && self.grid(c) > x {
            c -= 1;
        }
        c
    }

    /// The hi code of `hi`: the smallest code `c ≥ ⌊(hi − base)/step⌋`
    /// whose grid value is `≥ hi` (or 65535), so that it decodes (rounded
    /// up) to `≥ hi`; monotone in `hi`. 65535 for NaN (the widest).
    #[inline]
    pub fn hi_code(&self, hi: f32) -> u16 {
        let x = hi as f64;
        let mut c = if hi.is_nan() {
            u16::MAX
        } else {
            self.position(hi)
        };
        c += (c < u16::MAX && self.grid(c) < x) as u16;
        if c < u16::MAX && self.grid(c) < x {
            c = self.raise_slowly(c, x);
        }
        c
    }

    #[cold]
    fn raise_slowly(&self, mut c: u16, x: f64) -> u16 {
        while c < u16::MAX && self.grid(c) < x {
            c += 1;
        }
        c
    }

    /// The range codes of `[lo, hi]` ([`EMPTY_RANGE`] when `lo > hi`).
    pub fn range_codes(&self, lo: f32, hi: f32) -> (u16, u16) {
        if lo > hi {
            EMPTY_RANGE
        } else {
            (self.lo_code(lo), self.hi_code(hi))
        }
    }

    /// The decoding table of the error codes.
    pub fn error_table(&self) -> [f32; 256] {
        let mut t = [0.0f32; 256];
        for (c, v) in t.iter_mut().enumerate().skip(1) {
            *v = error_grid(self.error_min, c as u8);
        }
        t
    }
}

/// The smallest error code of `table` decoding to `≥ e` (0 for `e ≤ 0`,
/// 255 for NaN or errors beyond the grid).
fn error_code(table: &[f32; 256], e: f32) -> u8 {
    if e.is_nan() {
        return 255;
    }
    if e <= 0.0 {
        return 0;
    }
    (1 + table[1..].partition_point(|&t| t < e)).min(255) as u8
}

/// The metadata before quantization (f32 per vertex and field), as
/// [`DiamondMeta::compute_exact`] computes it; entries of level-0 vertices
/// are error 0 and the empty range `[+∞, −∞]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ExactMeta {
    /// Nested object-space error, world units.
    pub error: Vec<f32>,
    /// Nested value range.
    pub range_lo: Vec<f32>,
    pub range_hi: Vec<f32>,
}

/// The refinement bounds of every diamond, indexed by the padded linear
/// index of its centre, quantized (see [`Quantization`]): 5 bytes a vertex,
/// laid out as in a store (entries of level-0 vertices are [`NO_DIAMOND`]).
#[derive(Clone, Debug, PartialEq)]
pub struct DiamondMeta {
    codes: Vec<[u8; META_CODE_BYTES]>,
    quant: Quantization,
    /// Decoded value of each error code.
    error_table: [f32; 256],
    /// `R` per octave and class (index `odd_count − 1`), world units.
    radius: [[f32; 3]; MAX_OCTAVES as usize],
}

/// Nested bounding-sphere radii per octave and class, index units.
fn sphere_radii(octaves: u32) -> [[f64; 3]; MAX_OCTAVES as usize] {
    let mut r = [[0.0f64; 3]; MAX_OCTAVES as usize];
    let (s2, s3) = (2f64.sqrt(), 3f64.sqrt());
    for o in 0..octaves as usize {
        let h = (1u64 << o) as f64;
        let below = if o == 0 { None } else { Some(r[o - 1][2]) };
        let edge = match below {
            Some(cube) => (s2 * h).max(s3 / 2.0 * h + cube),
            None => s2 * h,
        };
        let face = (s2 * h).max(h + edge);
        let cube = (s3 * h).max(h + face);
        r[o] = [edge, face, cube];
    }
    r
}

/// The vertices of a diamond's tetrahedra other than its centre, as offsets
/// in units of `h` (interior diamond; callers drop points outside the box):
/// cube — the 8 cell corners; face (odd axes a, b) — the 4 face corners and
/// the 2 cell centres `±e_c`; edge (odd axis a) — `±e_a` (the split edge),
/// the 4 face centres `±e_b`, `±e_c` and the 4 cell centres `±e_b ± e_c`.
pub fn vertex_offsets(odd: u8) -> &'static [[i8; 3]] {
    static TABLE: std::sync::OnceLock<Vec<Vec<[i8; 3]>>> = std::sync::OnceLock::new();
    &TABLE.get_or_init(|| {
        (0u8..8)
            .map(|odd| {
                let mut out = Vec::new();
                for dz in -1i8..=1 {
                    for dy in -1i8..=1 {
                        for dx in -1i8..=1 {
                            let d = [dx, dy, dz];
                            let keep = match odd.count_ones() {
                                // Corners.
                                3 => d.iter().all(|&c| c != 0),
                                // ±1 on both odd axes and 0 on the even one, or
                                // 0 on the odd axes and ±1 on the even one.
                                2 => {
                                    (0..3).all(|i| (odd >> i & 1 == 1) == (d[i] != 0))
                                        || (0..3).all(|i| (odd >> i & 1 == 1) == (d[i] == 0))
                                }
                                1 => {
                                    let a = odd.trailing_zeros() as usize;
                                    let others = (0..3).filter(|&i| i != a && d[i] != 0).count();
                                    (d[a] != 0 && others == 0) || (d[a] == 0 && others >= 1)
                                }
                                _ => false,
                            };
                            if keep {
                                out.push(d);
                            }
                        }
                    }
                }
                out
            })
            .collect()
    })[odd as usize]
}

/// Central-difference gradient magnitude (world units) of the level-(ℓ−1)
/// field at the centre `v` of a diamond, from its own vertices: for each axis
/// the difference of the two vertices at `±h` along it (averaged over the
/// four parallel cell edges for a cube centre, the two face edges for an odd
/// axis of a face centre); an axis whose pair the box cuts off is left out.
///
/// `value(p)` is the field at padded point `p`, `None` outside the box.
fn centre_gradient(
    value: &impl Fn([i64; 3]) -> Option<f32>,
    v: Point,
    h: u32,
    odd: u8,
    spacing: [f64; 3],
) -> f64 {
    let get = |d: [i64; 3]| -> Option<f64> {
        let p = [0, 1, 2].map(|i| v[i] as i64 + d[i] * h as i64);
        value(p).map(|x| x as f64)
    };
    let mut g2 = 0.0;
    for axis in 0..3 {
        // The offsets on the other axes to average over: the odd ones (a
        // cube's or face's corners lie at ±h there), none for an edge.
        // No allocation: this runs once per axis of every vertex.
        let mut others = [0usize; 2];
        let mut count = 0;
        if odd >> axis & 1 == 1 {
            for i in (0..3).filter(|&i| i != axis && odd >> i & 1 == 1) {
                others[count] = i;
                count += 1;
            }
        }
        let others = &others[..count];
        let mut sum = 0.0;
        let mut n = 0;
        for combo in 0..(1 << others.len()) {
            let mut d = [0i64; 3];
            for (k, &i) in others.iter().enumerate() {
                d[i] = if combo >> k & 1 == 1 { 1 } else { -1 };
            }
            let mut hi = d;
            hi[axis] = 1;
            let mut lo = d;
            lo[axis] = -1;
            if let (Some(a), Some(b)) = (get(hi), get(lo)) {
                sum += (a - b) / 2.0;
                n += 1;
            }
        }
        if n > 0 {
            let gi = sum / n as f64 / (h as f64 * spacing[axis]);
            g2 += gi * gi;
        }
    }
    g2.sqrt()
}

/// The children of a diamond as points (interior formulas, filtered to the
/// box): cube — `v ± h·e_i`; face — `v ± h·e_a`, `v ± h·e_b` on its odd axes;
/// edge — two cube centres `(v + C)/2 ± (h/2)·e_a` for each of its cell
/// centres `C = v ± h·e_b ± h·e_c`.
fn children_of(lattice: &Lattice, v: Point, h: u32, odd: u8, out: &mut SmallVec<[Point; 8]>) {
    out.clear();
    let mut push = |p: [i64; 3]| {
        if lattice.contains(p) {
            out.push(p.map(|c| c as u32));
        }
    };
    let vi = v.map(|c| c as i64);
    let hi = h as i64;
    match odd.count_ones() {
        3 | 2 => {
            for i in 0..3 {
                if odd >> i & 1 == 1 {
                    for s in [-1, 1] {
                        let mut p = vi;
                        p[i] += s * hi;
                        push(p);
                    }
                }
            }
        }
        _ => {
            if h == 1 {
                return;
            }
            let a = odd.trailing_zeros() as usize;
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for sb in [-1, 1] {
                for sc in [-1, 1] {
                    let mut cell = vi;
                    cell[b] += sb * hi;
                    cell[c] += sc * hi;
                    if !lattice.contains(cell) {
                        continue;
                    }
                    for sa in [-1, 1] {
                        let mut p = [0, 1, 2].map(|i| (vi[i] + cell[i]) / 2);
                        p[a] += sa * hi / 2;
                        push(p);
                    }
                }
            }
        }
    }
}

/// Visits every vertex of `level` in parallel over z-planes and collects
/// `f(p)` with the vertex's padded index.
fn map_level<T: Send>(
    lattice: &Lattice,
    level: u32,
    f: impl Fn(Point) -> T + Sync,
) -> Vec<(usize, T)> {
    let ls = lattice.level_step(level);
    let h = ls.half_stride() as usize;
    let stride = 2 * h;
    let mut out = Vec::new();
    for &mask in ls.step.masks() {
        let coords = |axis: usize| -> Vec<usize> {
            let start = if mask >> axis & 1 == 1 { h } else { 0 };
            (start..lattice.padded[axis]).step_by(stride).collect()
        };
        let (xs, ys, zs) = (coords(0), coords(1), coords(2));
        let part: Vec<Vec<(usize, T)>> = zs
            .par_iter()
            .map(|&z| {
                let mut v = Vec::with_capacity(xs.len() * ys.len());
                for &y in &ys {
                    for &x in &xs {
                        let p = [x as u32, y as u32, z as u32];
                        v.push((lattice.index(p), f(p)));
                    }
                }
                v
            })
            .collect();
        out.extend(part.into_iter().flatten());
    }
    out
}

/// [`sphere_radii`] in world units, rounded up so the f32 radius still
/// bounds the f64 distances.
fn world_radii(octaves: u32, spacing: [f64; 3]) -> [[f32; 3]; MAX_OCTAVES as usize] {
    let max_spacing = spacing.iter().cloned().fold(0.0, f64::max);
    sphere_radii(octaves).map(|r| r.map(|x| ((x * max_spacing) as f32).next_up()))
}

/// The odd axes (bit set) of a vertex of half-stride `h`.
pub fn odd_axes(v: Point, h: u32) -> u8 {
    (0..3).fold(0u8, |m, i| m | (((v[i] / h) & 1) as u8) << i)
}

/// The own error `e_own(v)` of the level-`ℓ` diamond centred at `v` (half
/// stride `h`, octave `octave`) with detail `detail`, from the level-`(ℓ−1)`
/// field `value` (see the module docs). Shared by the in-memory and the
/// streamed computation, so both give the same bits.
pub(crate) fn diamond_own_error(
    value: &impl Fn([i64; 3]) -> Option<f32>,
    v: Point,
    h: u32,
    detail: f32,
    radius_index: f64,
    spacing: [f64; 3],
) -> f32 {
    let detail = detail.abs() as f64;
    if detail == 0.0 {
        return 0.0f32;
    }
    let max_spacing = spacing.iter().cloned().fold(0.0, f64::max);
    let odd = odd_axes(v, h);
    let r = radius_index * max_spacing;
    let g = centre_gradient(value, v, h, odd, spacing);
    (if g > 0.0 { (detail / g).min(r) } else { r }) as f32
}

/// The nested `(error, lo, hi)` of the diamond centred at `v` (half stride
/// `h`) from its own error `e_own`, the value hulls `hull(p)` of the
/// vertices of its tetrahedra (`v` itself first) and the nested bounds
/// `nested(c)` of its children (see the module docs).
pub(crate) fn nest(
    lattice: &Lattice,
    v: Point,
    h: u32,
    e_own: f32,
    hull: impl Fn(Point) -> (f32, f32),
    nested: impl Fn(Point) -> (f32, f32, f32),
) -> (f32, f32, f32) {
    let odd = odd_axes(v, h);
    let mut e = e_own;
    let (mut lo, mut hi) = hull(v);
    for d in vertex_offsets(odd) {
        let p = [0, 1, 2].map(|i| v[i] as i64 + d[i] as i64 * h as i64);
        if lattice.contains(p) {
            let (l, u) = hull(p.map(|c| c as u32));
            lo = lo.min(l);
            hi = hi.max(u);
        }
    }
    // At most 8 children: on the stack (a thread-local buffer cost 8% of a
    // streamed encode in its accesses).
    let mut children = SmallVec::new();
    children_of(lattice, v, h, odd, &mut children);
    for c in children {
        let (ce, cl, cu) = nested(c);
        e = e.max(ce);
        lo = lo.min(cl);
        hi = hi.max(cu);
    }
    (e, lo, hi)
}

/// Index-unit sphere radius of a vertex of `octave` with `odd_count` odd
/// axes (the `R` the own error is capped by).
pub(crate) fn radius_index(octaves: u32, octave: u32, odd_count: u32) -> f64 {
    sphere_radii(octaves)[octave as usize][odd_count as usize - 1]
}

/// The quantized code bytes of one entry (see [`Quantization`]).
#[inline]
pub(crate) fn entry_code(
    quant: &Quantization,
    error_table: &[f32; 256],
    e: f32,
    lo: f32,
    hi: f32,
) -> [u8; META_CODE_BYTES] {
    let (l, u) = quant.range_codes(lo, hi);
    pack(error_code(error_table, e), l, u)
}

impl DiamondMeta {
    /// Computes the bounds of every diamond of `encoded` and quantizes them
    /// ([`DiamondMeta::compute_exact`], then [`DiamondMeta::quantize`]).
    pub fn compute(encoded: &EncodedVolume) -> Self {
        Self::compute_with_progress(encoded, |_, _| {})
    }

    /// [`DiamondMeta::compute`], calling `progress(steps_done, steps)` as it
    /// goes (two passes over the levels).
    pub fn compute_with_progress(encoded: &EncodedVolume, progress: impl FnMut(u32, u32)) -> Self {
        let exact = Self::compute_exact_with_progress(encoded, progress);
        let quant = match encoded.transform {
            Transform::F32 => Quantization::fit(&exact),
            Transform::Integer => Quantization::fit_integer(&exact),
        };
        Self::quantize_with(&encoded.lattice, encoded.spacing, &exact, quant)
    }

    /// Computes the exact (unquantized) bounds of every diamond of
    /// `encoded` (one decoding pass level by level, then one nesting pass
    /// finest to coarsest).
    pub fn compute_exact(encoded: &EncodedVolume) -> ExactMeta {
        Self::compute_exact_with_progress(encoded, |_, _| {})
    }

    fn compute_exact_with_progress(
        encoded: &EncodedVolume,
        mut progress: impl FnMut(u32, u32),
    ) -> ExactMeta {
        let lattice = &encoded.lattice;
        let steps = 2 * lattice.finest_level();
        let mut done = 0;
        let n = lattice.padded_len();
        let spacing = encoded.spacing;
        let radii = sphere_radii(lattice.octaves);
        // Pass 1: decode level by level; before decoding level ℓ the array
        // holds A_{ℓ−1} on every coarser vertex and d_v on level-ℓ vertices.
        let mut a = encoded.coefficients.clone();
        let mut own_error = vec![0.0f32; n];
        let mut hull_lo = a.clone();
        let mut hull_hi = a.clone();
        for level in 1..=lattice.finest_level() {
            let values = &a;
            let ls = lattice.level_step(level);
            let h = ls.half_stride();
            let octave = ls.octave as usize;
            let value = |p: [i64; 3]| {
                lattice
                    .contains(p)
                    .then(|| values[lattice.index(p.map(|c| c as u32))])
            };
            let errors = map_level(lattice, level, |v| {
                let odd = odd_axes(v, h);
                let r = radii[octave][odd.count_ones() as usize - 1];
                diamond_own_error(&value, v, h, values[lattice.index(v)], r, spacing)
            });
            for (i, e) in errors {
                own_error[i] = e;
            }
            encoded.transform.decode_level(lattice, &mut a, level);
            done += 1;
            progress(done, steps);
            // Values change only at the new vertices and at this octave's
            // corners: track their hulls over the levels.
            let values = &a;
            for (i, v) in map_level(lattice, level, |p| values[lattice.index(p)]) {
                hull_lo[i] = v;
                hull_hi[i] = v;
            }
            let stride = 2 * lattice.level_step(level).half_stride() as usize;
            let [px, py, pz] = lattice.padded;
            let plane = px * py;
            // Corner planes are disjoint slabs of the hull arrays.
            hull_lo
                .par_chunks_mut(plane)
                .zip(hull_hi.par_chunks_mut(plane))
                .enumerate()
                .filter(|(z, _)| z % stride == 0 && *z < pz)
                .for_each(|(z, (lo, hi))| {
                    for y in (0..py).step_by(stride) {
                        for x in (0..px).step_by(stride) {
                            let i = x + px * y;
                            let v = a[i + plane * z];
                            lo[i] = lo[i].min(v);
                            hi[i] = hi[i].max(v);
                        }
                    }
                });
        }
        // Pass 2: nest, finest level first (children are one level finer).
        let mut error = own_error;
        let mut range_lo = hull_lo.clone();
        let mut range_hi = hull_hi.clone();
        for level in (1..=lattice.finest_level()).rev() {
            let (e_ref, lo_ref, hi_ref) = (&error, &range_lo, &range_hi);
            let h = lattice.level_step(level).half_stride();
            let nested = map_level(lattice, level, |v| {
                nest(
                    lattice,
                    v,
                    h,
                    e_ref[lattice.index(v)],
                    |p| {
                        let i = lattice.index(p);
                        (hull_lo[i], hull_hi[i])
                    },
                    |c| {
                        let i = lattice.index(c);
                        (e_ref[i], lo_ref[i], hi_ref[i])
                    },
                )
            });
            for (i, (e, lo, hi)) in nested {
                error[i] = e;
                range_lo[i] = lo;
                range_hi[i] = hi;
            }
            done += 1;
            progress(done, steps);
        }
        // Level-0 vertices are no diamonds: a canonical entry.
        let k = 1usize << lattice.octaves;
        let [px, py, pz] = lattice.padded;
        for z in (0..pz).step_by(k) {
            for y in (0..py).step_by(k) {
                for x in (0..px).step_by(k) {
                    let i = x + px * (y + py * z);
                    [error[i], range_lo[i], range_hi[i]] = [0.0, f32::INFINITY, f32::NEG_INFINITY];
                }
            }
        }
        ExactMeta {
            error,
            range_lo,
            range_hi,
        }
    }

    /// Quantizes exact bounds on the grids [`Quantization::fit`] chooses
    /// for them.
    pub fn quantize(lattice: &Lattice, spacing: [f64; 3], exact: &ExactMeta) -> Self {
        Self::quantize_with(lattice, spacing, exact, Quantization::fit(exact))
    }

    /// Quantizes exact bounds on the given grids (values beyond them get
    /// the outermost codes, which may then not bound them).
    pub fn quantize_with(
        lattice: &Lattice,
        spacing: [f64; 3],
        exact: &ExactMeta,
        quant: Quantization,
    ) -> Self {
        let n = lattice.padded_len();
        assert!(
            exact.error.len() == n && exact.range_lo.len() == n && exact.range_hi.len() == n,
            "exact metadata of {} entries for a padded grid of {n} points",
            exact.error.len()
        );
        assert!(quant.is_valid(), "invalid quantization {quant:?}");
        let error_table = quant.error_table();
        let codes = (0..n)
            .into_par_iter()
            .map(|i| {
                let (lo, hi) = quant.range_codes(exact.range_lo[i], exact.range_hi[i]);
                pack(error_code(&error_table, exact.error[i]), lo, hi)
            })
            .collect();
        DiamondMeta {
            codes,
            quant,
            error_table,
            radius: world_radii(lattice.octaves, spacing),
        }
    }

    /// Rebuilds the bounds from stored codes, per vertex the 5 bytes of
    /// [`DiamondMeta::code_bytes`] (the sphere radii are arithmetic and
    /// recomputed). Panics unless there is one entry per padded index and
    /// `quant` is valid.
    pub fn from_code_bytes(
        lattice: &Lattice,
        spacing: [f64; 3],
        quant: Quantization,
        codes: Vec<[u8; META_CODE_BYTES]>,
    ) -> Self {
        assert_eq!(codes.len(), lattice.padded_len());
        assert!(quant.is_valid(), "invalid quantization {quant:?}");
        DiamondMeta {
            codes,
            quant,
            error_table: quant.error_table(),
            radius: world_radii(lattice.octaves, spacing),
        }
    }

    /// Rebuilds the bounds from per-vertex codes (see
    /// [`DiamondMeta::from_code_bytes`]).
    pub fn from_codes(
        lattice: &Lattice,
        spacing: [f64; 3],
        quant: Quantization,
        error_codes: &[u8],
        lo_codes: &[u16],
        hi_codes: &[u16],
    ) -> Self {
        assert!(error_codes.len() == lo_codes.len() && hi_codes.len() == lo_codes.len());
        let codes = (0..error_codes.len())
            .map(|i| pack(error_codes[i], lo_codes[i], hi_codes[i]))
            .collect();
        Self::from_code_bytes(lattice, spacing, quant, codes)
    }

    /// Entries (the padded grid's points).
    pub fn len(&self) -> usize {
        self.codes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.codes.is_empty()
    }

    /// The quantization grids.
    pub fn quantization(&self) -> Quantization {
        self.quant
    }

    /// The codes `(error, range lo, range hi)` of padded index `i`.
    #[inline]
    pub fn codes(&self, i: usize) -> (u8, u16, u16) {
        let [e, l0, l1, h0, h1] = self.codes[i];
        (
            e,
            u16::from_le_bytes([l0, l1]),
            u16::from_le_bytes([h0, h1]),
        )
    }

    /// Every entry's code bytes (error code, lo code, hi code, little
    /// endian), as a store holds them.
    pub fn code_bytes(&self) -> &[[u8; META_CODE_BYTES]] {
        &self.codes
    }

    /// The decoded nested error (world units, `≥` the exact one) of padded
    /// index `i`.
    #[inline]
    pub fn error(&self, i: usize) -> f32 {
        self.error_table[self.codes[i][0] as usize]
    }

    /// Whether the range of padded index `i` is empty (no diamond).
    #[inline]
    pub fn range_is_empty(&self, i: usize) -> bool {
        let (_, lo, hi) = self.codes(i);
        (lo, hi) == EMPTY_RANGE
    }

    /// The decoded nested range `(lo, hi)` of padded index `i`, containing
    /// the exact one; `(+∞, −∞)` when empty.
    #[inline]
    pub fn range(&self, i: usize) -> (f32, f32) {
        let (_, lo, hi) = self.codes(i);
        if (lo, hi) == EMPTY_RANGE {
            (f32::INFINITY, f32::NEG_INFINITY)
        } else {
            (self.quant.decode_lo(lo), self.quant.decode_hi(hi))
        }
    }

    /// Whether the isovalue can pass in the refinement domain of padded
    /// index `i` by its decoded range: `lo < iso ≤ hi` (inside means
    /// `value ≥ iso`), false when the range is empty.
    #[inline]
    pub fn range_holds(&self, i: usize, iso: f32) -> bool {
        let (_, lo, hi) = self.codes(i);
        (lo, hi) != EMPTY_RANGE && self.quant.lo_below(lo, iso) && self.quant.hi_reaches(hi, iso)
    }

    /// The nested bounding-sphere radius (world units) of diamond `d`.
    pub fn radius(&self, d: &Diamond) -> f32 {
        self.radius[d.half_stride.trailing_zeros() as usize][d.odd_count as usize - 1]
    }

    /// The radius for a vertex of octave `octave` with `odd_count` odd axes.
    pub fn radius_of(&self, octave: u32, odd_count: u32) -> f32 {
        self.radius[octave as usize][odd_count as usize - 1]
    }
}
