//! The bounds pass (DESIGN §5) as sweeps over flat arrays: per level, every
//! vertex's neighbours are fixed linear offsets (one table per odd-axis
//! mask), so a level is a parallel loop over z-planes with no hashing and
//! no allocation per vertex. It computes exactly what the definitions in
//! [`crate::diamond::bounds`] say, with the same floating-point operations
//! in the same order as the per-vertex functions (`diamond_own_error`,
//! `nest`), so the bounds are bit-identical to theirs.
//!
//! One array of entries `[e, lo, hi]` per padded vertex carries everything:
//! pass 1 (decode level by level) writes each vertex's own error into `e`
//! and its value hull over the levels into `lo`, `hi`; pass 2 (finest level
//! first) overwrites a level's entries with their nested bounds, reading
//! the hulls of coarser vertices (not yet nested) and the nested bounds of
//! the children (one level finer, already nested).

use super::MetaHull;
use crate::diamond::{vertex_offsets, SphereRadii};
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use rayon::prelude::*;

/// `[error, range lo, range hi]` of one padded vertex.
pub(crate) type Entry = [f32; 3];

/// Box sides a vertex lies on: bit `2j` for coordinate `j = 0`, bit
/// `2j + 1` for `j = N_j − 1`.
type Sides = u8;

/// A neighbour at a fixed linear offset, outside the box for a vertex on
/// any of the sides `need` names. Along an axis where a vertex is odd the
/// offsets stay inside (odd multiples of `h` are at least `h` from either
/// end, `N_j − 1` being a multiple of `2h`); along an even one an offset
/// of `±h` (or `±h/2` for an edge's children, whose cell is `±h` away)
/// leaves the box exactly when the vertex is on that side.
#[derive(Clone, Copy, Debug)]
struct Tap {
    delta: isize,
    need: Sides,
}

impl Tap {
    /// The neighbour `d` units away (per axis), `strides` the linear offset
    /// of one unit along each axis.
    fn new(d: [i64; 3], strides: [isize; 3]) -> Tap {
        let mut delta = 0isize;
        let mut need = 0;
        for j in 0..3 {
            delta += d[j] as isize * strides[j];
            if d[j] < 0 {
                need |= 1 << (2 * j);
            } else if d[j] > 0 {
                need |= 1 << (2 * j + 1);
            }
        }
        Tap { delta, need }
    }

    #[inline]
    fn at(self, i: usize, sides: Sides) -> Option<usize> {
        (self.need & sides == 0).then(|| i.wrapping_add_signed(self.delta))
    }
}

/// The sides of coordinate `c` on axis `j` of a box of `n` points.
#[inline]
fn sides_of(c: usize, j: usize, n: usize) -> Sides {
    ((c == 0) as u8) << (2 * j) | ((c + 1 == n) as u8) << (2 * j + 1)
}

/// Where a sweep's planes lie: the whole padded volume, or a slab of the
/// three planes `z − unit`, `z`, `z + unit` side by side (the streamed
/// encoder's windows).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Planes {
    Volume,
    Slab,
}

impl Planes {
    /// Linear offsets of one step of `unit` samples along each axis.
    fn strides(self, padded: [usize; 3], unit: u32) -> [isize; 3] {
        let [px, py, _] = padded;
        let u = unit as isize;
        let plane = (px * py) as isize;
        let z = match self {
            Planes::Volume => u * plane,
            Planes::Slab => plane,
        };
        [u, u * px as isize, z]
    }
}

/// The vertices of one odd-axis mask of a level: coordinates `start_j +
/// k·2h` along each axis.
#[derive(Clone, Copy)]
struct MaskGrid {
    mask: u8,
    start: [usize; 3],
    step: usize,
}

impl MaskGrid {
    fn of_level(lattice: &Lattice, level: u32) -> Vec<MaskGrid> {
        let ls = lattice.level_step(level);
        let h = ls.half_stride() as usize;
        ls.step
            .masks()
            .iter()
            .map(|&mask| MaskGrid {
                mask,
                start: [0, 1, 2].map(|j| if mask >> j & 1 == 1 { h } else { 0 }),
                step: 2 * h,
            })
            .collect()
    }

    /// Whether plane `z` holds vertices of this grid.
    fn has_plane(&self, z: usize) -> bool {
        z >= self.start[2] && (z - self.start[2]).is_multiple_of(self.step)
    }

    /// `f(index in plane, sides)` for every vertex of this grid in plane
    /// `z` whose row lies in `rows`, row by row.
    #[inline]
    fn for_each_in_rows(
        &self,
        padded: [usize; 3],
        z: usize,
        rows: std::ops::Range<usize>,
        mut f: impl FnMut(usize, Sides),
    ) {
        let [px, py, pz] = padded;
        let sz = sides_of(z, 2, pz);
        let first = self.start[1]
            + rows.start.saturating_sub(self.start[1]).div_ceil(self.step) * self.step;
        for y in (first..rows.end.min(py)).step_by(self.step) {
            let syz = sz | sides_of(y, 1, py);
            for x in (self.start[0]..px).step_by(self.step) {
                f(x + px * y, syz | sides_of(x, 0, px));
            }
        }
    }
}

/// Rows of a plane handled together: the rows a band's stencils reach in
/// the planes around stay in cache while every mask of a level visits it.
pub(crate) const BAND_ROWS: usize = 16;

/// `f(rows, out)` for each band of rows of a plane of `px · py` samples,
/// in parallel, `out` the band's part of `plane` (in-plane index `i` at
/// `out[i − rows.start · px]`).
pub(crate) fn par_bands<T: Send>(
    plane: &mut [T],
    [px, py]: [usize; 2],
    f: impl Fn(std::ops::Range<usize>, &mut [T]) + Sync,
) {
    plane
        .par_chunks_mut(BAND_ROWS * px)
        .enumerate()
        .for_each(|(b, out)| f(b * BAND_ROWS..((b + 1) * BAND_ROWS).min(py), out));
}

/// The bands of rows of a plane of `py` rows.
fn bands(py: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    (0..py)
        .step_by(BAND_ROWS)
        .map(move |y| y..(y + BAND_ROWS).min(py))
}

/// The own-error stencil of one mask (see `own_error::centre_gradient`):
/// per axis the pairs `(+, −)` whose differences are averaged, in the
/// order the definition sums them.
struct GradientStencil {
    pairs: [Vec<(Tap, Tap)>; 3],
    /// `h · spacing_j`.
    step: [f64; 3],
    /// `1 / step_j` where `step_j` is a power of two (then multiplying by
    /// it rounds as dividing does: both round the same real number).
    step_reciprocal: [Option<f64>; 3],
    /// The sphere radius `R`, world units (the cap of the error).
    radius: f64,
}

impl GradientStencil {
    fn new(mask: u8, h: u32, strides: [isize; 3], spacing: [f64; 3], radius_index: f64) -> Self {
        let pairs = [0, 1, 2].map(|axis| {
            let others: Vec<usize> = if mask >> axis & 1 == 1 {
                (0..3)
                    .filter(|&i| i != axis && mask >> i & 1 == 1)
                    .collect()
            } else {
                Vec::new()
            };
            (0..1usize << others.len())
                .map(|combo| {
                    let mut d = [0i64; 3];
                    for (k, &i) in others.iter().enumerate() {
                        d[i] = if combo >> k & 1 == 1 { 1 } else { -1 };
                    }
                    let (mut hi, mut lo) = (d, d);
                    hi[axis] = 1;
                    lo[axis] = -1;
                    (Tap::new(hi, strides), Tap::new(lo, strides))
                })
                .collect()
        });
        let max_spacing = spacing.iter().cloned().fold(0.0, f64::max);
        let step = [0, 1, 2].map(|j| h as f64 * spacing[j]);
        GradientStencil {
            pairs,
            step,
            step_reciprocal: step.map(power_of_two_reciprocal),
            radius: radius_index * max_spacing,
        }
    }

    /// `e_own = min(R, |d| / g)` of the vertex at `i` (sides `sides`) with
    /// detail `detail`, `g` from the coarser field `values`.
    #[inline]
    fn own_error(&self, values: &[f32], i: usize, sides: Sides, detail: f32) -> f32 {
        let detail = detail.abs() as f64;
        if detail == 0.0 {
            return 0.0;
        }
        let mut g2 = 0.0;
        for axis in 0..3 {
            let mut sum = 0.0;
            let mut n = 0;
            let mut add = |a: usize, b: usize| {
                sum += (values[a] as f64 - values[b] as f64) / 2.0;
                n += 1;
            };
            // Inside the box every pair is there: no per-tap side test.
            if sides == 0 {
                for &(hi, lo) in &self.pairs[axis] {
                    add(
                        i.wrapping_add_signed(hi.delta),
                        i.wrapping_add_signed(lo.delta),
                    );
                }
            } else {
                for &(hi, lo) in &self.pairs[axis] {
                    if let (Some(a), Some(b)) = (hi.at(i, sides), lo.at(i, sides)) {
                        add(a, b);
                    }
                }
            }
            if n > 0 {
                let mean = match n {
                    1 => sum,
                    2 => sum * 0.5,
                    4 => sum * 0.25,
                    _ => sum / n as f64,
                };
                let gi = match self.step_reciprocal[axis] {
                    Some(r) => mean * r,
                    None => mean / self.step[axis],
                };
                g2 += gi * gi;
            }
        }
        let g: f64 = g2.sqrt();
        (if g > 0.0 {
            (detail / g).min(self.radius)
        } else {
            self.radius
        }) as f32
    }
}

/// `1 / x` when `x` is a positive normal power of two whose reciprocal is
/// normal too (so that `y · (1/x)` and `y / x` are the same number).
fn power_of_two_reciprocal(x: f64) -> Option<f64> {
    let r = 1.0 / x;
    (x.is_normal() && r.is_normal() && x > 0.0 && x.to_bits() & ((1u64 << 52) - 1) == 0)
        .then_some(r)
}

/// The nesting stencil of one mask: the other vertices of the diamond's
/// tetrahedra (`vertex_offsets`) and its children (`children_at`).
struct NestStencil {
    ring: Vec<Tap>,
    children: Vec<Tap>,
    /// The same taps' offsets as arrays of their fixed sizes, for
    /// vertices inside the box (the loops unroll).
    interior: InteriorTaps,
}

/// The offsets of a stencil's taps by class: the ring of a childless edge,
/// or the children of a face, a cube or an edge.
enum InteriorTaps {
    Ring([isize; 10]),
    Children4([isize; 4]),
    Children6([isize; 6]),
    Children8([isize; 8]),
}

impl InteriorTaps {
    fn new(ring: &[Tap], children: &[Tap]) -> Self {
        fn fixed<const N: usize>(t: &[Tap]) -> [isize; N] {
            std::array::from_fn(|k| t[k].delta)
        }
        match (ring.len(), children.len()) {
            (10, 0) => InteriorTaps::Ring(fixed(ring)),
            (0, 4) => InteriorTaps::Children4(fixed(children)),
            (0, 6) => InteriorTaps::Children6(fixed(children)),
            (0, 8) => InteriorTaps::Children8(fixed(children)),
            sizes => unreachable!("no diamond class has ring and children {sizes:?}"),
        }
    }
}

impl NestStencil {
    /// `ring` the strides of one step of `h`, `child` of one step of the
    /// children's offset (`h`, or `h/2` for an edge's children).
    fn new(mask: u8, h: u32, ring: [isize; 3], child: [isize; 3]) -> Self {
        let mut children = Vec::new();
        if mask.count_ones() >= 2 {
            for i in (0..3).filter(|&i| mask >> i & 1 == 1) {
                for s in [-1, 1] {
                    let mut d = [0i64; 3];
                    d[i] = s;
                    children.push(Tap::new(d, child));
                }
            }
        } else if h > 1 {
            // Two cube centres in each cell `v ± h·e_b ± h·e_c` in the box,
            // `h/2` off the cell's middle along the split edge.
            let a = mask.trailing_zeros() as usize;
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for sb in [-1, 1] {
                for sc in [-1, 1] {
                    for sa in [-1, 1] {
                        let mut d = [0i64; 3];
                        d[a] = sa;
                        d[b] = sb;
                        d[c] = sc;
                        children.push(Tap::new(d, child));
                    }
                }
            }
        }
        // Every ring vertex in the box (and the centre) is a vertex of some
        // child's tetrahedra, so the children's nested ranges already hold
        // its hull: only childless diamonds (edges of h = 1) read the ring.
        let ring = if children.is_empty() {
            vertex_offsets(mask)
                .iter()
                .map(|d| Tap::new(d.map(i64::from), ring))
                .collect()
        } else {
            Vec::new()
        };
        let interior = InteriorTaps::new(&ring, &children);
        NestStencil {
            ring,
            children,
            interior,
        }
    }

    /// Whether the level's nesting reads the value hulls of pass 1 (only
    /// childless diamonds do).
    fn reads_hulls(&self) -> bool {
        self.children.is_empty()
    }

    /// The nested `[e, lo, hi]` of the vertex at `i` (sides `sides`) from
    /// what `src` reads.
    #[inline]
    fn nest<const NAN: bool>(&self, i: usize, sides: Sides, src: &impl NestSource) -> Entry {
        if sides == 0 {
            // Inside the box every tap is there: no per-tap side test.
            let at = |d: &isize| i.wrapping_add_signed(*d);
            let none = std::iter::empty();
            match &self.interior {
                InteriorTaps::Ring(d) => self.nest_over::<NAN>(i, d.iter().map(at), none, src),
                InteriorTaps::Children4(d) => self.nest_over::<NAN>(i, none, d.iter().map(at), src),
                InteriorTaps::Children6(d) => self.nest_over::<NAN>(i, none, d.iter().map(at), src),
                InteriorTaps::Children8(d) => self.nest_over::<NAN>(i, none, d.iter().map(at), src),
            }
        } else {
            let at = |t: &Tap| t.at(i, sides);
            self.nest_over::<NAN>(
                i,
                self.ring.iter().filter_map(at),
                self.children.iter().filter_map(at),
                src,
            )
        }
    }

    /// [`NestStencil::nest`] over the taps in the box. A childless diamond's
    /// range is the hull of its own and its ring's hulls; otherwise the
    /// children's ranges hold those (each is a vertex of some child's
    /// tetrahedra), so the range is the hull of the children's, starting
    /// (where values may be NaN, `NAN`) from NaN so that it is NaN only
    /// where theirs all are, as the hull with the vertex's own would be.
    #[inline(always)]
    fn nest_over<const NAN: bool>(
        &self,
        i: usize,
        ring: impl Iterator<Item = usize>,
        children: impl Iterator<Item = usize>,
        src: &impl NestSource,
    ) -> Entry {
        let mut e = src.own_error(i);
        let (mut lo, mut hi) = if !self.children.is_empty() {
            if NAN {
                (f32::NAN, f32::NAN)
            } else {
                (f32::INFINITY, f32::NEG_INFINITY)
            }
        } else {
            src.hull(i)
        };
        for j in ring {
            let (l, u) = src.hull(j);
            lo = lower::<NAN>(lo, l);
            hi = higher::<NAN>(hi, u);
        }
        for j in children {
            let [ce, cl, cu] = src.child(j);
            e = higher::<NAN>(e, ce);
            lo = lower::<NAN>(lo, cl);
            hi = higher::<NAN>(hi, cu);
        }
        [e, lo, hi]
    }
}

/// `min(a, b)` skipping a NaN (when `NAN`: the values may hold one), `a`
/// where they are equal: what `f32::min` computes on x86-64, with the sign
/// of an equal zero fixed, and one comparison where no NaN can occur.
#[inline(always)]
fn lower<const NAN: bool>(a: f32, b: f32) -> f32 {
    if b < a || (NAN && a.is_nan()) {
        b
    } else {
        a
    }
}

/// `max(a, b)` as [`lower`] is the min.
#[inline(always)]
fn higher<const NAN: bool>(a: f32, b: f32) -> f32 {
    if b > a || (NAN && a.is_nan()) {
        b
    } else {
        a
    }
}

/// What the nesting of a vertex reads, by linear index (in the volume or
/// in a slab).
pub(crate) trait NestSource {
    /// The vertex's own error.
    fn own_error(&self, j: usize) -> f32;
    /// The value hull of pass 1 of the vertex or of a coarser vertex of its
    /// diamond's tetrahedra.
    fn hull(&self, j: usize) -> (f32, f32);
    /// The nested bounds of a child.
    fn child(&self, j: usize) -> Entry;
}

/// A stencil per odd-axis mask of one level, beside the mask's vertex
/// grid: what both passes of the sweep visit plane band by plane band.
struct MaskStencils<S> {
    grids: Vec<MaskGrid>,
    stencils: Vec<S>,
    padded: [usize; 3],
}

impl<S> MaskStencils<S> {
    /// The grids of `level`'s masks, and `stencil(grid)` for each.
    fn new(lattice: &Lattice, level: u32, stencil: impl Fn(&MaskGrid) -> S) -> Self {
        let grids = MaskGrid::of_level(lattice, level);
        let stencils = grids.iter().map(stencil).collect();
        MaskStencils {
            grids,
            stencils,
            padded: lattice.padded,
        }
    }

    /// `f(stencil, i, sides)` for every vertex of the level in plane `z`
    /// whose row lies in `rows` (`i` its in-plane index), mask by mask.
    #[inline]
    fn for_each(
        &self,
        z: usize,
        rows: std::ops::Range<usize>,
        mut f: impl FnMut(&S, usize, Sides),
    ) {
        for (g, s) in self.grids.iter().zip(&self.stencils) {
            if g.has_plane(z) {
                g.for_each_in_rows(self.padded, z, rows.clone(), |i, sides| f(s, i, sides));
            }
        }
    }
}

/// The nesting of one level: its masks' vertex grids and stencils.
pub(crate) struct Nesting(MaskStencils<NestStencil>);

impl Nesting {
    /// The nesting of `level`, its planes laid out as `planes` says (for a
    /// slab: the ring's at `z ± h`, the children's at `z ±` the child
    /// offset, each slab's own).
    pub(crate) fn new(lattice: &Lattice, level: u32, planes: Planes) -> Self {
        let h = lattice.level_step(level).half_stride();
        Nesting(MaskStencils::new(lattice, level, |g| {
            let child_unit = if g.mask.count_ones() >= 2 { h } else { h / 2 };
            NestStencil::new(
                g.mask,
                h,
                planes.strides(lattice.padded, h),
                planes.strides(lattice.padded, child_unit.max(1)),
            )
        }))
    }

    /// Whether the level's nesting reads the value hulls of pass 1 (only a
    /// level of childless diamonds does): [`NestSource::hull`].
    pub(crate) fn reads_hulls(&self) -> bool {
        self.0.stencils.iter().any(NestStencil::reads_hulls)
    }

    /// `put(i, nested)` for every vertex of the level in plane `z` whose
    /// row lies in `rows`, `i` its in-plane index; `src` reads the vertex
    /// at `base + i` and its neighbours at their offsets from there.
    /// `nans` says whether the values read may hold NaN.
    #[inline]
    pub(crate) fn band(
        &self,
        z: usize,
        rows: std::ops::Range<usize>,
        base: usize,
        src: &impl NestSource,
        nans: NaNs,
        mut put: impl FnMut(usize, Entry),
    ) {
        match nans {
            NaNs::Possible => self.0.for_each(z, rows, |s, i, sides| {
                put(i, s.nest::<true>(base + i, sides, src))
            }),
            NaNs::Absent => self.0.for_each(z, rows, |s, i, sides| {
                put(i, s.nest::<false>(base + i, sides, src))
            }),
        }
    }
}

/// Whether the values a nesting reads may hold NaN (decoding overflowed):
/// only then do the hulls need the comparisons that skip one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum NaNs {
    Possible,
    Absent,
}

/// Entries shared by the tasks of one level's nesting, read and written
/// through a raw pointer (see [`nest_level`] for why that is sound).
#[derive(Clone, Copy)]
struct SharedEntries {
    ptr: *mut Entry,
    len: usize,
}

// SAFETY: the pointer is only dereferenced inside `nest_level`, whose
// tasks write disjoint entries and never read an entry another task writes.
unsafe impl Send for SharedEntries {}
unsafe impl Sync for SharedEntries {}

/// Pass 2 reads entries in place: a coarser vertex's entry is still its
/// hull, a child's already nested.
impl NestSource for SharedEntries {
    #[inline]
    fn own_error(&self, j: usize) -> f32 {
        // SAFETY: see `nest_level`.
        unsafe { self.read(j)[0] }
    }
    #[inline]
    fn hull(&self, j: usize) -> (f32, f32) {
        // SAFETY: see `nest_level`.
        let [_, l, u] = unsafe { self.read(j) };
        (l, u)
    }
    #[inline]
    fn child(&self, j: usize) -> Entry {
        // SAFETY: see `nest_level`.
        unsafe { self.read(j) }
    }
}

impl SharedEntries {
    /// Entry `j`.
    ///
    /// # Safety
    /// No other thread writes entry `j` meanwhile.
    #[inline]
    unsafe fn read(self, j: usize) -> Entry {
        assert!(j < self.len);
        // SAFETY: in bounds (checked), and not written concurrently (the
        // caller's promise).
        unsafe { *self.ptr.add(j) }
    }

    /// Sets entry `i`.
    ///
    /// # Safety
    /// No other thread reads or writes entry `i` meanwhile.
    #[inline]
    unsafe fn write(self, i: usize, e: Entry) {
        assert!(i < self.len);
        // SAFETY: in bounds (checked), and accessed by this thread alone
        // (the caller's promise).
        unsafe { *self.ptr.add(i) = e }
    }
}

/// The exact bounds of every padded vertex of `encoded` (level-0 vertices
/// canonical: error 0, range `[+∞, −∞]`) and their hull, calling
/// `progress(done, steps)` after each level of the two passes.
pub(crate) fn exact_entries(
    encoded: &EncodedVolume,
    mut progress: impl FnMut(u32, u32),
) -> (Vec<Entry>, MetaHull) {
    let lattice = &encoded.lattice;
    let finest = lattice.finest_level();
    let steps = 2 * finest;
    let [px, py, _] = lattice.padded;
    let plane = px * py;
    let radii = SphereRadii::index_units(lattice.octaves);
    // Pass 1: before decoding level ℓ, `a` holds A_{ℓ−1} on every coarser
    // vertex and d_v on level-ℓ vertices.
    let (mut a, mut entries) = working_copies(encoded);
    let own = |level: u32| OwnErrors::new(lattice, level, encoded.spacing, &radii, Planes::Volume);
    hulls_and_own_errors(lattice, None, Some(&own(1)), &a, &mut entries);
    for level in 1..=finest {
        encoded.transform.decode_level(lattice, &mut a, level);
        let next = (level < finest).then(|| own(level + 1));
        hulls_and_own_errors(lattice, Some(level), next.as_ref(), &a, &mut entries);
        progress(level, steps);
    }
    // A value NaN at any level stays NaN to the finest (levels only add
    // to it), so the decoded volume says whether any hull holds one.
    let nans = if a.par_iter().any(|v| v.is_nan()) {
        NaNs::Possible
    } else {
        NaNs::Absent
    };
    drop(a);
    // Pass 2: nest, finest level first (children are one level finer).
    let mut hull = MetaHull::empty();
    for level in (1..=finest).rev() {
        hull = MetaHull::join(hull, nest_level(lattice, level, nans, &mut entries));
        progress(steps + 1 - level, steps);
    }
    let k = 1usize << lattice.octaves;
    entries
        .par_chunks_mut(plane)
        .enumerate()
        .filter(|(z, _)| z.is_multiple_of(k))
        .for_each(|(_, out)| {
            for y in (0..py).step_by(k) {
                for x in (0..px).step_by(k) {
                    out[x + px * y] = [0.0, f32::INFINITY, f32::NEG_INFINITY];
                }
            }
        });
    (entries, hull)
}

/// A copy of the coefficients to decode in place, and entries `[0, c, c]`
/// (what level-0 vertices start with; the others' are overwritten when
/// their level is decoded), both written in parallel so that their
/// first-touch page faults are shared among the threads.
fn working_copies(encoded: &EncodedVolume) -> (Vec<f32>, Vec<Entry>) {
    let a = encoded.working_copy();
    let entries = a.par_iter().map(|&c| [0.0, c, c]).collect();
    (a, entries)
}

/// The own-error stencils of one level's masks.
pub(crate) struct OwnErrors(MaskStencils<GradientStencil>);

impl OwnErrors {
    /// The own errors of `level`'s diamonds, the coarser field's planes laid
    /// out as `planes` says (a slab: `z − h`, `z`, `z + h`).
    pub(crate) fn new(
        lattice: &Lattice,
        level: u32,
        spacing: [f64; 3],
        radii: &SphereRadii<f64>,
        planes: Planes,
    ) -> Self {
        let ls = lattice.level_step(level);
        let h = ls.half_stride();
        let strides = planes.strides(lattice.padded, h);
        OwnErrors(MaskStencils::new(lattice, level, |g| {
            let r = radii.of(ls.octave, g.mask.count_ones());
            GradientStencil::new(g.mask, h, strides, spacing, r)
        }))
    }

    /// `put(i, e_own)` for every vertex of the level in plane `z` whose row
    /// lies in `rows`, `i` its in-plane index; `values[base + i]` holds the
    /// vertex's detail and its neighbours the coarser field.
    #[inline]
    pub(crate) fn band(
        &self,
        z: usize,
        rows: std::ops::Range<usize>,
        values: &[f32],
        base: usize,
        mut put: impl FnMut(usize, f32),
    ) {
        self.0.for_each(z, rows, |s, i, sides| {
            let j = base + i;
            put(i, s.own_error(values, j, sides, values[j]));
        });
    }
}

/// One sweep over `a` after decoding level `decoded` (`None` before any):
/// the hulls of that level's new vertices start at their value and the
/// octave's corners (the stride-`2h` grid, whose values the level's update
/// changed) widen theirs; then the own errors of the next level `own`,
/// whose coarser field `a` now holds.
fn hulls_and_own_errors(
    lattice: &Lattice,
    decoded: Option<u32>,
    own: Option<&OwnErrors>,
    a: &[f32],
    entries: &mut [Entry],
) {
    let [px, py, _] = lattice.padded;
    let plane = px * py;
    let new = decoded
        .map(|l| MaskGrid::of_level(lattice, l))
        .unwrap_or_default();
    let stride = decoded.map_or(0, |l| 2 * lattice.level_step(l).half_stride() as usize);
    entries
        .par_chunks_mut(plane)
        .enumerate()
        .for_each(|(z, out)| {
            let base = z * plane;
            let here = &a[base..base + plane];
            for rows in bands(py) {
                for g in new.iter().filter(|g| g.has_plane(z)) {
                    g.for_each_in_rows(lattice.padded, z, rows.clone(), |i, _| {
                        out[i][1] = here[i];
                        out[i][2] = here[i];
                    });
                }
                if stride > 0 && z.is_multiple_of(stride) {
                    let first = rows.start.div_ceil(stride) * stride;
                    for y in (first..rows.end).step_by(stride) {
                        for x in (0..px).step_by(stride) {
                            let i = x + px * y;
                            out[i][1] = out[i][1].min(here[i]);
                            out[i][2] = out[i][2].max(here[i]);
                        }
                    }
                }
                if let Some(own) = own {
                    own.band(z, rows, a, base, |i, e| out[i][0] = e);
                }
            }
        });
}

/// Overwrites the entries of `level`'s vertices with their nested bounds:
/// `e = max(e_own, children's e)`, the range the hull of the ring's hulls
/// (and its own) and the children's ranges.
fn nest_level(lattice: &Lattice, level: u32, nans: NaNs, entries: &mut [Entry]) -> MetaHull {
    let nesting = Nesting::new(lattice, level, Planes::Volume);
    let [px, py, pz] = lattice.padded;
    let plane = px * py;
    let shared = SharedEntries {
        ptr: entries.as_mut_ptr(),
        len: entries.len(),
    };
    (0..pz)
        .into_par_iter()
        .map(|z| {
            let mut hull = MetaHull::empty();
            // SAFETY (of the reads of `NestSource for SharedEntries` and the
            // write here): task z writes only the
            // entries of the level-ℓ vertices in plane z, a set disjoint
            // from every other task's; it reads their own entries, the
            // ring's (vertices of the diamond's tetrahedra, of coarser
            // levels: DESIGN §3) and the children's (level ℓ + 1), never an
            // entry of another level-ℓ vertex. So no entry is read by one
            // task while another writes it.
            let base = z * plane;
            for rows in bands(py) {
                nesting.band(z, rows, base, &shared, nans, |i, e| {
                    unsafe { shared.write(base + i, e) };
                    hull.add(e[0], e[1], e[2]);
                });
            }
            hull
        })
        .reduce(MetaHull::empty, MetaHull::join)
}
