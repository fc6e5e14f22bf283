//! The padded sample grid and its vertex hierarchy (DESIGN §1).
//!
//! A volume of dims `n` used with `K` octaves is padded by whole-sample mirror
//! reflection to `N_i = m_i·2^K + 1`. Every padded grid point is a vertex of
//! exactly one level `0 … 3K`: level 0 holds the points on the stride-`2^K`
//! grid; each octave `o` (fine `o = 0` to coarse `o = K−1`) adds cube centres,
//! then face centres, then edge midpoints of its stride-`2h` cells (`h = 2^o`).

use crate::error::{Error, Result};
use crate::input::volume::checked_voxel_count;

/// The largest number of octaves tetralod uses.
pub const MAX_OCTAVES: u32 = 10;
/// The automatic octave rule accepts padding up to this factor in voxels.
pub const AUTO_PADDING_FACTOR: f64 = 1.15;

/// What a vertex is in the hierarchy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VertexClass {
    /// On the stride-`2^K` grid: stored as a coarsest approximation.
    Coarsest,
    /// Inserted in octave `octave`; `odd_axes` is the bit set `A` of axes
    /// whose coordinate is an odd multiple of `h = 2^octave`.
    Detail {
        /// The octave `o` (0 finest) that inserts the vertex.
        octave: u32,
        /// Bit mask over x=1, y=2, z=4 of the axes odd at stride `h`.
        odd_axes: u8,
    },
}

impl VertexClass {
    /// `c = |A|`: 3 cube centre, 2 face centre, 1 edge midpoint.
    pub fn odd_count(self) -> u32 {
        match self {
            VertexClass::Coarsest => 0,
            VertexClass::Detail { odd_axes, .. } => odd_axes.count_ones(),
        }
    }
}

/// The three kinds of vertex an octave inserts, in decoding order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Step {
    /// Cube centres (`c = 3`), predicted from 8 corners.
    Volume,
    /// Face centres (`c = 2`), predicted from 4 corners.
    Face,
    /// Edge midpoints (`c = 1`), predicted from 2 corners.
    Edge,
}

impl Step {
    /// `c = |A|` of the step's vertices: 3, 2 or 1.
    pub(crate) fn odd_count(self) -> u32 {
        match self {
            Step::Volume => 3,
            Step::Face => 2,
            Step::Edge => 1,
        }
    }

    /// The odd-axis sets (bit masks over x=1, y=2, z=4) of this step.
    pub fn masks(self) -> &'static [u8] {
        match self {
            Step::Volume => &[0b111],
            Step::Face => &[0b011, 0b101, 0b110],
            Step::Edge => &[0b001, 0b010, 0b100],
        }
    }

    fn from_odd_count(c: u32) -> Step {
        match c {
            3 => Step::Volume,
            2 => Step::Face,
            _ => Step::Edge,
        }
    }
}

/// Level `ℓ ≥ 1` as the octave and step that insert its vertices:
/// `ℓ = 3(K−1−o) + (4−c)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LevelStep {
    /// The octave `o` (0 finest).
    pub(crate) octave: u32,
    /// Which kind of vertex of the octave the level inserts.
    pub(crate) step: Step,
}

impl LevelStep {
    /// `h = 2^o`, the half-stride of this level's octave.
    pub fn half_stride(self) -> u32 {
        1 << self.octave
    }
}

/// The padded grid of a `D`-dimensional sample array with a chosen number
/// of octaves: [`Lattice`] for volumes, `PlanarGrid` for the 2D scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Grid<const D: usize> {
    /// Original samples per axis.
    pub dims: [usize; D],
    /// `K`.
    pub octaves: u32,
    /// Root cells per axis `m_i = ceil((n_i − 1)/2^K)`.
    pub roots: [usize; D],
    /// Padded samples per axis `N_i = m_i·2^K + 1`.
    pub padded: [usize; D],
}

/// The padded grid of a volume with a chosen number of octaves.
pub type Lattice = Grid<3>;

impl<const D: usize> Grid<D> {
    /// The grid of `dims` with `octaves` octaves (1 ≤ K ≤ MAX_OCTAVES),
    /// before the caller's size checks; `cells` names what a cell holds.
    pub(crate) fn padded_to_roots(dims: [usize; D], octaves: u32, cells: &str) -> Result<Self> {
        if dims.iter().any(|&d| d < 2) {
            let dims = dims.map(|d| d.to_string()).join("x");
            return Err(Error::invalid(format!(
                "dims {dims}: every axis needs at least 2 samples to hold {cells}"
            )));
        }
        if !(1..=MAX_OCTAVES).contains(&octaves) {
            return Err(Error::invalid(format!(
                "octaves {octaves}: choose between 1 and {MAX_OCTAVES}"
            )));
        }
        let side = 1usize << octaves;
        let roots = dims.map(|n| (n - 1).div_ceil(side));
        let padded = roots.map(|m| m * side + 1);
        Ok(Grid {
            dims,
            octaves,
            roots,
            padded,
        })
    }

    /// The finest level, `D·K`.
    pub fn finest_level(&self) -> u32 {
        D as u32 * self.octaves
    }

    /// Number of padded grid points, the product of `N_i`.
    pub fn padded_len(&self) -> usize {
        self.padded.iter().product()
    }

    /// Position of padded point `p` in a padded array, x fastest.
    #[inline]
    pub fn index(&self, p: [u32; D]) -> usize {
        (0..D)
            .rev()
            .fold(0, |i, a| i * self.padded[a] + p[a] as usize)
    }

    /// The class of vertex `p` (padded index coordinates).
    pub fn class_of(&self, p: [u32; D]) -> VertexClass {
        vertex_class(p, self.octaves)
    }

    /// The level of vertex `p`: 0 for the coarsest grid, else
    /// `D(K−1−o) + (D+1−c)` (`3(K−1−o) + (4−c)` in 3D, DESIGN §1).
    pub fn level_of(&self, p: [u32; D]) -> u32 {
        match self.class_of(p) {
            VertexClass::Coarsest => 0,
            VertexClass::Detail { octave, odd_axes } => {
                let d = D as u32;
                d * (self.octaves - 1 - octave) + d + 1 - odd_axes.count_ones()
            }
        }
    }
}

impl Lattice {
    /// The lattice of `dims` with `octaves` octaves (1 ≤ K ≤ MAX_OCTAVES).
    pub fn new(dims: [usize; 3], octaves: u32) -> Result<Self> {
        checked_voxel_count(dims)?;
        let lattice = Grid::padded_to_roots(dims, octaves, "tetrahedra")?;
        checked_voxel_count(lattice.padded)?;
        lattice.check_padding()?;
        Ok(lattice)
    }

    /// Fails when the padding outgrows the volume past
    /// [`crate::limits::MAX_PADDING_RATIO`] (too many octaves for its size).
    fn check_padding(&self) -> Result<()> {
        use crate::limits::{MAX_PADDING_RATIO, SMALL_PADDED_SAMPLES};
        let padded = self.padded_len();
        let original: f64 = self.dims.iter().map(|&d| d as f64).product();
        let ratio = padded as f64 / original;
        if padded <= SMALL_PADDED_SAMPLES || ratio <= MAX_PADDING_RATIO {
            return Ok(());
        }
        let [x, y, z] = self.dims;
        let [px, py, pz] = self.padded;
        Err(Error::invalid(format!(
            "octaves {}: pads {x}x{y}x{z} to {px}x{py}x{pz}, {ratio:.0}× the samples \
             (at most {MAX_PADDING_RATIO}× is accepted); choose fewer octaves, e.g. {}",
            self.octaves,
            Lattice::auto_octaves(self.dims)
        )))
    }

    /// The automatic octave rule (DESIGN §1): the largest `K ≤ 10` whose
    /// padded volume is at most 1.15× the original, and at least 1.
    pub fn auto_octaves(dims: [usize; 3]) -> u32 {
        let original: f64 = dims.iter().map(|&d| d as f64).product();
        (1..=MAX_OCTAVES)
            .rev()
            .find(|&k| {
                let side = 1usize << k;
                let padded: f64 = dims
                    .iter()
                    .map(|&n| ((n.max(2) - 1).div_ceil(side) * side + 1) as f64)
                    .product();
                padded <= AUTO_PADDING_FACTOR * original
            })
            .unwrap_or(1)
    }

    /// The lattice with the user's `octaves` or the automatic rule.
    pub fn with_octaves(dims: [usize; 3], octaves: Option<u32>) -> Result<Self> {
        Lattice::new(dims, octaves.unwrap_or_else(|| Lattice::auto_octaves(dims)))
    }

    /// Whether `p` lies inside the padded grid.
    #[inline]
    pub fn contains(&self, p: [i64; 3]) -> bool {
        (0..3).all(|i| p[i] >= 0 && (p[i] as usize) < self.padded[i])
    }

    /// The octave and step that insert the vertices of level `level ≥ 1`.
    pub fn level_step(&self, level: u32) -> LevelStep {
        debug_assert!(level >= 1 && level <= self.finest_level());
        let k = level - 1;
        LevelStep {
            octave: self.octaves - 1 - k / 3,
            step: Step::from_odd_count(3 - k % 3),
        }
    }

    /// The level at which `octave`'s `step` inserts its vertices.
    pub fn level_of_step(&self, octave: u32, step: Step) -> u32 {
        3 * (self.octaves - 1 - octave) + 4 - step.odd_count()
    }

    /// Number of padded points on a sub-lattice: coordinates `≡ offset mod
    /// stride` along each axis, where `odd` selects the axes with offset
    /// `stride/2` (else offset 0).
    fn sublattice_count(&self, stride: usize, odd: u8) -> usize {
        (0..3)
            .map(|i| {
                let cells = (self.padded[i] - 1) / stride;
                if odd & (1 << i) != 0 {
                    cells
                } else {
                    cells + 1
                }
            })
            .product()
    }

    /// How many padded vertices have level `level` (level 0: the coarsest grid).
    pub fn vertex_count(&self, level: u32) -> usize {
        if level == 0 {
            return self.sublattice_count(1 << self.octaves, 0);
        }
        let ls = self.level_step(level);
        let stride = 2usize << ls.octave;
        ls.step
            .masks()
            .iter()
            .map(|&m| self.sublattice_count(stride, m))
            .sum()
    }

    /// The split edge of a non-level-0 vertex (DESIGN §3): `E1_i = v_i` off
    /// the odd axes, `v_i ± h` on them with `E1_i ≡ 0 (mod 4h)`, `E2 = 2v − E1`.
    pub fn split_edge(&self, v: [u32; 3]) -> Option<([u32; 3], [u32; 3])> {
        match self.class_of(v) {
            VertexClass::Coarsest => None,
            VertexClass::Detail { octave, odd_axes } => {
                Some(split_edge_of(v, 1 << octave, odd_axes))
            }
        }
    }
}

/// The class of point `p` of an `N`-dimensional sqrt(N)-of-2 hierarchy with
/// `octaves` octaves: `t = min tz(p_i)`; coarsest when `t ≥ K`, else octave
/// `t` with odd axes `{i : tz(p_i) = t}`. Shared by the 3D lattice and the
/// 2D [`crate::paper::planar`] grid: the classification does not depend on `N`.
pub fn vertex_class<const N: usize>(p: [u32; N], octaves: u32) -> VertexClass {
    let t = p
        .iter()
        .map(|&c| trailing_zeros(c))
        .min()
        .unwrap_or(u32::MAX);
    if t >= octaves {
        return VertexClass::Coarsest;
    }
    let mut odd_axes = 0u8;
    for (i, &c) in p.iter().enumerate() {
        if trailing_zeros(c) == t {
            odd_axes |= 1 << i;
        }
    }
    VertexClass::Detail {
        octave: t,
        odd_axes,
    }
}

/// The split-edge rule for vertex `v` with half-stride `h` and odd axes `odd`
/// (any dimension: the 3D diamonds and the 2D triangle bintree share it).
pub fn split_edge_of<const N: usize>(v: [u32; N], h: u32, odd: u8) -> ([u32; N], [u32; N]) {
    let mut e1 = v;
    let mut e2 = v;
    for i in 0..N {
        if odd & (1 << i) != 0 {
            let lo = v[i] - h;
            if lo.is_multiple_of(4 * h) {
                e1[i] = lo;
                e2[i] = v[i] + h;
            } else {
                e1[i] = v[i] + h;
                e2[i] = lo;
            }
        }
    }
    (e1, e2)
}

#[inline]
fn trailing_zeros(c: u32) -> u32 {
    if c == 0 {
        u32::MAX
    } else {
        c.trailing_zeros()
    }
}

/// [`mirror_index`] for a possibly negative index (reflection about 0 too):
/// the neighbour rule of the lifting at the box boundary, in any dimension.
#[inline]
pub fn mirror_signed(j: i64, n: usize) -> usize {
    mirror_index(j.unsigned_abs() as usize, n)
}

/// The whole-sample mirror image of padded index `j` in an axis of `n`
/// original samples: `v[n−1+j] = v[n−1−j]`, repeated with period `2(n−1)`.
#[inline]
pub fn mirror_index(j: usize, n: usize) -> usize {
    if n <= 1 {
        return 0;
    }
    let period = 2 * (n - 1);
    let r = j % period;
    if r < n {
        r
    } else {
        period - r
    }
}

/// The padded copy of `data` (dims `lattice.dims`), mirror-reflected to
/// `lattice.padded`.
pub fn pad(lattice: &Lattice, data: &[f32]) -> Vec<f32> {
    pad_with_range(lattice, data).0
}

/// [`pad`] and the `(min, max)` of the samples, in one pass over the data
/// (mirroring only repeats samples, so the padded range is the original's).
pub fn pad_with_range(lattice: &Lattice, data: &[f32]) -> (Vec<f32>, (f32, f32)) {
    use rayon::prelude::*;
    let [nx, ny, _] = lattice.dims;
    let [px, py, pz] = lattice.padded;
    let mx: Vec<usize> = (nx..px).map(|j| mirror_index(j, nx)).collect();
    let mut out = vec![0.0f32; px * py * pz];
    let range = out
        .par_chunks_mut(px * py)
        .enumerate()
        .map(|(z, slab)| {
            let sz = mirror_index(z, lattice.dims[2]);
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for y in 0..py {
                let sy = mirror_index(y, ny);
                let src = &data[nx * (sy + ny * sz)..][..nx];
                let row = &mut slab[px * y..][..px];
                // The original samples, then the mirrored tail.
                row[..nx].copy_from_slice(src);
                for (dst, &ix) in row[nx..].iter_mut().zip(&mx) {
                    *dst = src[ix];
                }
                (lo, hi) = crate::input::volume::min_max(src, (lo, hi));
            }
            (lo, hi)
        })
        .reduce(
            || (f32::INFINITY, f32::NEG_INFINITY),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
    (out, range)
}

/// The original-size copy of the unpadded part of a padded array.
pub fn unpad(lattice: &Lattice, padded: &[f32]) -> Vec<f32> {
    let [nx, ny, nz] = lattice.dims;
    let [px, py, _] = lattice.padded;
    let mut out = Vec::with_capacity(nx * ny * nz);
    for z in 0..nz {
        for y in 0..ny {
            out.extend_from_slice(&padded[px * (y + py * z)..][..nx]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirror_reflects_whole_samples_and_repeats() {
        // n = 3: 0 1 2 1 0 1 2 1 0 ...
        let got: Vec<usize> = (0..9).map(|j| mirror_index(j, 3)).collect();
        assert_eq!(got, vec![0, 1, 2, 1, 0, 1, 2, 1, 0]);
    }

    #[test]
    fn levels_follow_the_formula() {
        let l = Lattice::new([17, 17, 17], 3).unwrap();
        assert_eq!(l.level_of([0, 8, 16]), 0);
        assert_eq!(l.level_of([4, 4, 4]), 1); // octave 2 cube centre
        assert_eq!(l.level_of([4, 4, 8]), 2); // octave 2 face centre
        assert_eq!(l.level_of([4, 0, 8]), 3); // octave 2 edge
        assert_eq!(l.level_of([1, 1, 1]), 7);
        assert_eq!(l.level_of([1, 2, 3]), 8); // x and z odd: face centre
        assert_eq!(l.level_of([2, 6, 1]), 9);
        for lev in 1..=9 {
            let ls = l.level_step(lev);
            assert_eq!(l.level_of_step(ls.octave, ls.step), lev);
        }
    }

    #[test]
    fn auto_octaves_respects_padding_factor() {
        assert_eq!(Lattice::auto_octaves([257, 257, 257]), 8);
        let k = Lattice::auto_octaves([197, 233, 189]);
        let l = Lattice::new([197, 233, 189], k).unwrap();
        let ratio = l.padded_len() as f64 / (197.0 * 233.0 * 189.0);
        assert!(ratio <= AUTO_PADDING_FACTOR);
        let l2 = Lattice::new([197, 233, 189], k + 1).unwrap();
        assert!(k == MAX_OCTAVES || l2.padded_len() as f64 / (197.0 * 233.0 * 189.0) > 1.15);
    }
}
