//! The 5-byte conservative form of the bounds (see the module docs of
//! [`crate::diamond::bounds`]): the code layout, the quantization grids
//! ([`Quantization`]) fitted to a volume's exact bounds, the codes of one
//! entry, and the quantization of a whole table.

use super::sweep::Entry;
use super::{DiamondMeta, ExactMeta};
use crate::diamond::SphereRadii;
use crate::wavelet::lattice::Lattice;
use rayon::prelude::*;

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

pub(super) const fn pack(error: u8, lo: u16, hi: u16) -> [u8; META_CODE_BYTES] {
    let [l0, l1] = lo.to_le_bytes();
    let [h0, h1] = hi.to_le_bytes();
    [error, l0, l1, h0, h1]
}

/// The codes `(error, lo, hi)` of a record's bytes (the inverse of `pack`).
#[inline]
pub(crate) const fn unpack([e, l0, l1, h0, h1]: [u8; META_CODE_BYTES]) -> (u8, u16, u16) {
    (
        e,
        u16::from_le_bytes([l0, l1]),
        u16::from_le_bytes([h0, h1]),
    )
}

/// Error codes per octave of the logarithmic grid.
const ERROR_CODES_PER_OCTAVE: u32 = 16;

/// The last code of a range grid whose codes fit a byte.
const BYTE_CODES: f64 = 255.0;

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
///   65535 to `+∞` (`open_above`). The f32 transform's grid has 65536
///   codes over the hull; the integer transform's holds integers, its step
///   the least power of two for which codes `0 … 255` span the hull
///   ([`Quantization::with_integer_grid`]).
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
pub(crate) struct MetaHull {
    lo_min: f32,
    hi_max: f32,
    open_below: bool,
    open_above: bool,
    e_max: f32,
}

impl MetaHull {
    /// The hull of no entries (the identity of [`MetaHull::join`]).
    pub(crate) fn empty() -> Self {
        MetaHull {
            lo_min: f32::INFINITY,
            hi_max: f32::NEG_INFINITY,
            open_below: false,
            open_above: false,
            e_max: 0.0,
        }
    }

    /// The hull of the entries of `a` and of `b`.
    pub(crate) fn join(a: MetaHull, b: MetaHull) -> MetaHull {
        MetaHull {
            lo_min: a.lo_min.min(b.lo_min),
            hi_max: a.hi_max.max(b.hi_max),
            open_below: a.open_below | b.open_below,
            open_above: a.open_above | b.open_above,
            e_max: a.e_max.max(b.e_max),
        }
    }

    /// The hull of entries `(error, lo, hi)`.
    pub(crate) fn scan(entries: impl Iterator<Item = (f32, f32, f32)>) -> MetaHull {
        let mut h = MetaHull::empty();
        for (e, lo, hi) in entries {
            h.add(e, lo, hi);
        }
        h
    }

    /// Widens the hull by one entry; branch-free, so that loops over
    /// entries vectorise.
    #[inline]
    pub(crate) fn add(&mut self, e: f32, lo: f32, hi: f32) {
        self.e_max = self.e_max.max(if e.is_finite() { e } else { 0.0 });
        let filled = lo <= hi;
        // The lowest and highest finite values of a range lo ≤ hi.
        let least = if lo.is_finite() { lo } else { hi };
        let most = if hi.is_finite() { hi } else { lo };
        let finite = |v: f32, none: f32| if filled && v.is_finite() { v } else { none };
        self.lo_min = self.lo_min.min(finite(least, f32::INFINITY));
        self.hi_max = self.hi_max.max(finite(most, f32::NEG_INFINITY));
        self.open_below |= filled & (lo == f32::NEG_INFINITY);
        self.open_above |= filled & (hi == f32::INFINITY);
    }
}

/// Exact bounds indexed by padded vertex: [`ExactMeta`]'s three arrays or
/// the bounds pass's interleaved entries.
pub(crate) trait ExactBounds: Sync {
    /// Entries.
    fn entry_count(&self) -> usize;
    /// `(error, lo, hi)` of entry `i`.
    fn entry(&self, i: usize) -> (f32, f32, f32);
}

impl ExactBounds for ExactMeta {
    fn entry_count(&self) -> usize {
        self.error.len()
    }
    #[inline]
    fn entry(&self, i: usize) -> (f32, f32, f32) {
        (self.error[i], self.range_lo[i], self.range_hi[i])
    }
}

impl ExactBounds for [Entry] {
    fn entry_count(&self) -> usize {
        self.len()
    }
    #[inline]
    fn entry(&self, i: usize) -> (f32, f32, f32) {
        let [e, lo, hi] = self[i];
        (e, lo, hi)
    }
}

impl Quantization {
    /// The grids for the exact metadata `exact`: the range grid spans the
    /// hull of its finite range values (of the non-empty ranges; a span
    /// of at least `max(|base|, 1)` when they are all equal), the error grid
    /// reaches its largest error with code 255.
    pub fn fit(exact: &ExactMeta) -> Self {
        Self::fit_bounds(exact)
    }

    /// [`Quantization::fit`] of any exact bounds.
    pub(crate) fn fit_bounds<B: ExactBounds + ?Sized>(exact: &B) -> Self {
        const CHUNK: usize = 1 << 16;
        let n = exact.entry_count();
        let hull = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| MetaHull::scan((c * CHUNK..n.min((c + 1) * CHUNK)).map(|i| exact.entry(i))))
            .reduce(MetaHull::empty, MetaHull::join);
        Self::fit_hull(hull)
    }

    /// These grids with the range step the least power of two (at least 1)
    /// for which 256 codes span the range, for metadata whose range values
    /// are all integers (the integer transform): the grid holds the
    /// integers of that step, and every code fits a byte, which the
    /// compressed store keeps in one plane. Against step 1 (16-bit data,
    /// thousands of codes) the metadata shrinks to about half, and the
    /// ranges, rounded outward by less than a step, cull about 1% fewer
    /// leaves (the triangles are the same: docs/BENCHMARKS.md, *Store size*).
    pub(crate) fn with_integer_grid(mut self) -> Self {
        let top = self.range_base + u16::MAX as f64 * self.range_step;
        if self.range_base.fract() == 0.0 && top - self.range_base <= u16::MAX as f64 {
            let mut step = 1.0;
            while self.range_base + BYTE_CODES * step < top {
                step *= 2.0;
            }
            self.range_step = step;
        }
        self
    }

    /// [`Quantization::fit`] from the hull of the metadata (gathered in any
    /// order and chunking: it is made of minima and maxima).
    pub(crate) fn fit_hull(hull: MetaHull) -> Self {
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
    pub(crate) fn decode_lo(&self, c: u16) -> f32 {
        if c == 0 && self.open_below {
            f32::NEG_INFINITY
        } else {
            f32_down(self.grid(c))
        }
    }

    /// The decoded value of hi code `c` (`≥` every hi coded `c`).
    #[inline]
    pub(crate) fn decode_hi(&self, c: u16) -> f32 {
        if c == u16::MAX && self.open_above {
            f32::INFINITY
        } else {
            f32_up(self.grid(c))
        }
    }

    /// `decode_lo(c) < iso`, without rounding to f32: for an f32 `iso`,
    /// `⌊g⌋_f32 < iso ⟺ g < iso`.
    #[inline]
    pub(crate) fn lo_below(&self, c: u16, iso: f32) -> bool {
        if c == 0 && self.open_below {
            iso > f32::NEG_INFINITY
        } else {
            self.grid(c) < iso as f64
        }
    }

    /// `iso ≤ decode_hi(c)`, without rounding to f32: for an f32 `iso`,
    /// `iso ≤ ⌈g⌉_f32 ⟺ g > iso⁻` (the f32 below `iso`).
    #[inline]
    pub(crate) fn hi_reaches(&self, c: u16, iso: f32) -> bool {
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
    #[inline]
    pub(crate) fn range_codes(&self, lo: f32, hi: f32) -> (u16, u16) {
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
/// 255 for NaN or errors beyond the grid): one more than the count of
/// codes `1 … 255` below `e`, by a branch-free binary search of the
/// (non-decreasing) table.
#[inline]
fn error_code(table: &[f32; 256], e: f32) -> u8 {
    if e.is_nan() {
        return 255;
    }
    if e <= 0.0 {
        return 0;
    }
    // `below`: the last code known to decode below `e` (0: none).
    let mut below = 0usize;
    for step in [128, 64, 32, 16, 8, 4, 2, 1] {
        below += step * (table[below + step] < e) as usize;
    }
    (below + 1).min(255) as u8
}

/// Low bits of an f32 dropped to name its error bucket: the buckets of
/// positive floats are 2¹² ranges, each of an exponent and 4 leading
/// mantissa bits (at most `2^(1/16)` wide for normal floats).
const BUCKET_SHIFT: u32 = 19;

/// The code bytes of exact entries on one quantization (see
/// [`Quantization`]), the error code found from the bucket of its float:
/// the codes below the bucket counted beforehand, then at most two tests.
pub(crate) struct EntryCoder {
    quant: Quantization,
    table: [f32; 256],
    /// Per bucket, the codes `1 … 255` whose value lies below it.
    below: Vec<u8>,
    /// Per bucket, whether more than two code values lie inside it
    /// (subnormal buckets, or a grid rounded together): a binary search.
    wide: Vec<bool>,
}

impl EntryCoder {
    /// The coder of `quant`.
    pub(crate) fn new(quant: Quantization) -> Self {
        let table = quant.error_table();
        // Codes whose value is below `x` (the table is non-decreasing).
        let below_of = |x: f32| table[1..].partition_point(|&t| t < x);
        let (below, wide) = (0..1u32 << (31 - BUCKET_SHIFT))
            .map(|b| {
                let lo = below_of(f32::from_bits(b << BUCKET_SHIFT));
                let hi = below_of(f32::from_bits((b + 1) << BUCKET_SHIFT));
                (lo as u8, hi.saturating_sub(lo) > 2)
            })
            .unzip();
        EntryCoder {
            quant,
            table,
            below,
            wide,
        }
    }

    /// The decoding table of the error codes.
    pub(crate) fn table(&self) -> [f32; 256] {
        self.table
    }

    /// [`error_code`] of `e`: the codes below `e`'s bucket, plus those of
    /// the (at most two) next codes below `e`. An index clamped to 255
    /// counts code 255 twice only when the count saturates anyway.
    #[inline]
    fn error_code(&self, e: f32) -> u8 {
        if e.is_nan() {
            return 255;
        }
        if e <= 0.0 {
            return 0;
        }
        let b = (e.to_bits() >> BUCKET_SHIFT) as usize;
        if self.wide[b] {
            return error_code(&self.table, e);
        }
        let n = self.below[b] as usize;
        let t = |c: usize| (self.table[c.min(255)] < e) as usize;
        (n + t(n + 1) + t(n + 2) + 1).min(255) as u8
    }

    /// The quantized code bytes of one entry.
    #[inline]
    pub(crate) fn code(&self, e: f32, lo: f32, hi: f32) -> [u8; META_CODE_BYTES] {
        let (l, u) = self.quant.range_codes(lo, hi);
        pack(self.error_code(e), l, u)
    }
}

impl DiamondMeta {
    /// Quantizes exact bounds on the grids [`Quantization::fit`] chooses
    /// for them.
    pub fn quantize(lattice: &Lattice, spacing: [f64; 3], exact: &ExactMeta) -> Self {
        Self::quantize_with(lattice, spacing, exact, Quantization::fit(exact))
    }

    /// Quantizes exact bounds on the given grids (values beyond them get
    /// the outermost codes, which may then not bound them).
    pub(crate) fn quantize_with<B: ExactBounds + ?Sized>(
        lattice: &Lattice,
        spacing: [f64; 3],
        exact: &B,
        quant: Quantization,
    ) -> Self {
        let n = lattice.padded_len();
        assert!(
            exact.entry_count() == n,
            "exact metadata of {} entries for a padded grid of {n} points",
            exact.entry_count()
        );
        assert!(quant.is_valid(), "invalid quantization {quant:?}");
        let coder = EntryCoder::new(quant);
        let codes = (0..n)
            .into_par_iter()
            .map(|i| {
                let (e, lo, hi) = exact.entry(i);
                coder.code(e, lo, hi)
            })
            .collect();
        DiamondMeta {
            codes,
            quant,
            error_table: coder.table(),
            radius: SphereRadii::world_units(lattice.octaves, spacing),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition: one more than the count of table values below `e`.
    fn by_search(table: &[f32; 256], e: f32) -> u8 {
        if e.is_nan() {
            return 255;
        }
        if e <= 0.0 {
            return 0;
        }
        (1 + table[1..].partition_point(|&t| t < e)).min(255) as u8
    }

    #[test]
    fn error_code_is_the_smallest_code_reaching_the_error() {
        for e_min in [1e-44, 1e-30, 3.7e-4, 1.0, 0.123456, 5e20] {
            let q = Quantization {
                range_base: 0.0,
                range_step: 1.0,
                error_min: e_min,
                open_below: false,
                open_above: false,
            };
            let table = q.error_table();
            let coder = EntryCoder::new(q);
            let mut probes = vec![
                0.0,
                -1.0,
                f32::NAN,
                f32::INFINITY,
                f32::MIN_POSITIVE,
                f32::MAX,
            ];
            for &t in &table[1..] {
                probes.extend([t, t.next_up(), t.next_down(), t * 0.999, t * 1.001]);
            }
            // Between the codes and far outside the grid.
            probes.extend((0..6000).map(|k| (e_min * 2f64.powf(k as f64 / 250.0 - 8.0)) as f32));
            // Every bucket's ends.
            for b in 0..1u32 << (31 - BUCKET_SHIFT) {
                let lo = f32::from_bits(b << BUCKET_SHIFT);
                probes.extend([lo, lo.next_up(), lo.next_down()]);
            }
            for p in probes {
                let want = by_search(&table, p);
                assert_eq!(error_code(&table, p), want, "e_min {e_min}, e {p:e}");
                assert_eq!(
                    coder.error_code(p),
                    want,
                    "bucketed: e_min {e_min}, e {p:e}"
                );
            }
        }
    }
}
