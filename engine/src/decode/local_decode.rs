//! Local decoding (DESIGN §4): the approximation `A_ℓ(x)` of one vertex at
//! one level, computed from the stored coefficients with the narrow lifting
//! masks, without decoding the volume.
//!
//! With `o_x` the octave of `x` (`o_x = K` for a coarsest vertex) and `h` the
//! half-stride of level `ℓ`'s octave:
//!
//! - `ℓ = 0` (coarsest `x`): the stored coarsest value;
//! - `ℓ = level(x)`: `d_x +` the mean of `A_ℓ` over its 2/4/8 predictor
//!   corners (`±2^{o_x}` along its odd axes);
//! - `ℓ > level(x)`: if `x` is a corner of level `ℓ`'s octave (on its
//!   stride-`2h` grid), `A_ℓ(x) = A_{ℓ−1}(x) − w·Σ` the level-`ℓ` details
//!   around it (6 edge details with `w = 1/4`, 12 face details with
//!   `w = 1/16`, 8 cube details with `w = 1/64`; a neighbour outside the
//!   padded box is its mirror image inside, exactly as in
//!   [`lifting`](crate::wavelet::lifting)); otherwise `A_ℓ(x) = A_{ℓ−1}(x)`.
//!
//! `x` is a corner of exactly the octaves finer than `o_x`, so its value
//! changes at `level(x)` and then at every level from
//! `first_change(x) = 3(K − o_x) + 1` on, and at no other level. The decoder
//! therefore keeps, per vertex, one *chain* of values: `A_{level(x)}(x)`
//! followed by `A_ℓ(x)` for `ℓ = first_change(x), first_change(x) + 1, …` up
//! to the finest level requested so far. This is the cache per
//! `(vertex, level)` of DESIGN §4 with the levels that change nothing sharing
//! one slot; the key is the vertex's linear padded index (a `u64`). Chains
//! are extended iteratively (the update steps read only details), and only
//! the base value `A_{level(x)}(x)` recurses, into the predictor corners,
//! which lie in strictly coarser octaves: the recursion is at most `K + 1`
//! deep, whatever the level.
//!
//! The arithmetic is the one of [`lifting`](crate::wavelet::lifting) in f32 with the
//! same summation order, so the values equal the full decode
//! ([`EncodedVolume::approximation`]) to the last bit. For an integer-mode
//! source ([`Transform::Integer`]) it is the floor-rounded arithmetic of
//! [`integer_lifting`](crate::wavelet::integer_lifting) (exact, so the order does
//! not matter), and the values are the integer decode's.
//!
//! Coefficients: the decoder remembers which coefficients it has read. For
//! a source whose reads cost more than an array access (the default, e.g.
//! chunks from disk) it caches their values (keyed by linear index), so the
//! source is asked for each coefficient at most once between two
//! [`LocalDecoder::clear_cache`] calls. For an in-memory source
//! ([`CoefficientSource::in_memory`], e.g. [`EncodedVolume`]) a hash lookup
//! costs more than the read itself, so it re-reads and only marks the read
//! coefficients in a bit set. Either way
//! [`LocalDecoder::coefficient_reads`] counts each coefficient once per
//! cache generation.

use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::integer_lifting::{rounded_mean, update_divisor};
use crate::wavelet::lattice::{Lattice, VertexClass};
use crate::wavelet::lifting::update_weight;
use crate::wavelet::transform::Transform;
use hashbrown::HashMap;
use smallvec::SmallVec;

/// Where coefficients come from (in memory now; chunks read from disk later).
///
/// `coefficient(p)` is the stored coefficient of padded grid point `p`: the
/// coarsest approximation on the stride-`2^K` grid, the detail elsewhere.
pub trait CoefficientSource {
    /// The padded grid the coefficients live on.
    fn lattice(&self) -> &Lattice;
    /// The stored coefficient of padded point `p`.
    fn coefficient(&self, p: [u32; 3]) -> f32;

    /// Whether a read costs no more than an array access (the coefficients
    /// are in memory). The decoder then does not cache coefficient values: it
    /// reads a coefficient again whenever it needs it and only marks, in a
    /// bit set of `padded_len / 8` bytes, which ones it has read, so that
    /// [`LocalDecoder::coefficient_reads`] still counts each once. Otherwise
    /// (the default) it caches every value read, so the source is asked for
    /// each coefficient at most once between two
    /// [`LocalDecoder::clear_cache`] calls.
    fn in_memory(&self) -> bool {
        false
    }

    /// The lifting arithmetic of the coefficients.
    fn transform(&self) -> Transform {
        Transform::F32
    }
}

impl CoefficientSource for EncodedVolume {
    fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    #[inline]
    fn coefficient(&self, p: [u32; 3]) -> f32 {
        self.coefficients[self.lattice.index(p)]
    }

    fn in_memory(&self) -> bool {
        true
    }

    fn transform(&self) -> Transform {
        self.transform
    }
}

impl<S: CoefficientSource + ?Sized> CoefficientSource for std::sync::Arc<S> {
    fn lattice(&self) -> &Lattice {
        (**self).lattice()
    }

    #[inline]
    fn coefficient(&self, p: [u32; 3]) -> f32 {
        (**self).coefficient(p)
    }

    fn in_memory(&self) -> bool {
        (**self).in_memory()
    }

    fn transform(&self) -> Transform {
        (**self).transform()
    }
}

impl<S: CoefficientSource + ?Sized> CoefficientSource for &S {
    fn lattice(&self) -> &Lattice {
        (**self).lattice()
    }

    #[inline]
    fn coefficient(&self, p: [u32; 3]) -> f32 {
        (**self).coefficient(p)
    }

    fn in_memory(&self) -> bool {
        (**self).in_memory()
    }

    fn transform(&self) -> Transform {
        (**self).transform()
    }
}

/// The cached values of one vertex `x`: `[A_{level(x)}(x), A_{f}(x),
/// A_{f+1}(x), …]` with `f = first_change(x)`.
type Chain = SmallVec<[f32; 4]>;

/// What the decoder remembers of the coefficients it has read.
enum ReadCache {
    /// The values, keyed by linear padded index: the source sees each
    /// coefficient at most once.
    Values(HashMap<u64, f32>),
    /// For in-memory sources: one bit per padded grid point marks the
    /// coefficients read (the values are read again when needed); `touched`
    /// lists the non-zero words so that clearing costs what was read.
    Marks {
        bits: Vec<u64>,
        touched: Vec<usize>,
        marked: usize,
    },
}

/// The coefficient side of the decoder: the source and what was read (a
/// separate struct so chains can be extended while it is borrowed).
struct Coefficients<S> {
    source: S,
    lattice: Lattice,
    transform: Transform,
    cache: ReadCache,
    reads: u64,
}

impl<S: CoefficientSource> Coefficients<S> {
    #[inline]
    fn get(&mut self, p: [u32; 3]) -> f32 {
        let index = self.lattice.index(p);
        match &mut self.cache {
            ReadCache::Values(map) => {
                let source = &self.source;
                let reads = &mut self.reads;
                *map.entry(index as u64).or_insert_with(|| {
                    *reads += 1;
                    source.coefficient(p)
                })
            }
            ReadCache::Marks {
                bits,
                touched,
                marked,
            } => {
                let word = &mut bits[index >> 6];
                let bit = 1u64 << (index & 63);
                if *word & bit == 0 {
                    if *word == 0 {
                        touched.push(index >> 6);
                    }
                    *word |= bit;
                    *marked += 1;
                    self.reads += 1;
                }
                self.source.coefficient(p)
            }
        }
    }

    /// Coefficients remembered since the last clear.
    fn len(&self) -> usize {
        match &self.cache {
            ReadCache::Values(map) => map.len(),
            ReadCache::Marks { marked, .. } => *marked,
        }
    }

    fn clear(&mut self) {
        match &mut self.cache {
            ReadCache::Values(map) => map.clear(),
            ReadCache::Marks {
                bits,
                touched,
                marked,
            } => {
                for &w in touched.iter() {
                    bits[w] = 0;
                }
                touched.clear();
                *marked = 0;
            }
        }
    }

    /// `value − w·Σ` the details of `level` around the corner `p`, in the
    /// summation order of `lifting::update`.
    fn update(&mut self, p: [u32; 3], level: u32, value: f32) -> f32 {
        let ls = self.lattice.level_step(level);
        let h = ls.half_stride();
        let padded = self.lattice.padded;
        debug_assert!(
            p.iter().all(|&c| c % (2 * h) == 0),
            "{p:?} is no corner of level {level}"
        );
        let n = [0, 1, 2].map(|i| neighbours(p[i], h, padded[i] as u32));
        if self.transform == Transform::Integer {
            let mut sum = 0i64;
            self.for_each_update_detail(ls.step.masks(), p, &n, |c| sum += c as i64);
            let w = update_divisor(ls.step);
            return (value as i64 - rounded_mean(sum, w)) as f32;
        }
        let mut sum = 0.0f32;
        self.for_each_update_detail(ls.step.masks(), p, &n, |c| sum += c);
        value + (-update_weight(ls.step)) * sum
    }

    /// Calls `f` with each detail of an update around the corner `p` (`n`
    /// its neighbour coordinates per axis), in the order of
    /// `lifting::update`.
    fn for_each_update_detail(
        &mut self,
        masks: &[u8],
        p: [u32; 3],
        n: &[[u32; 2]; 3],
        mut f: impl FnMut(f32),
    ) {
        for &mask in masks {
            let axis = |i: usize| -> &[u32] {
                if mask & (1 << i) != 0 {
                    &n[i]
                } else {
                    std::slice::from_ref(&p[i])
                }
            };
            let (cx, cy, cz) = (axis(0), axis(1), axis(2));
            for &z in cz {
                for &y in cy {
                    for &x in cx {
                        f(self.get([x, y, z]));
                    }
                }
            }
        }
    }
}

/// The two neighbour coordinates `q ± h` of a corner coordinate `q` on an
/// axis of `n` padded samples, a missing one replaced by its mirror image
/// (the rule of `lifting::update`).
#[inline]
fn neighbours(q: u32, h: u32, n: u32) -> [u32; 2] {
    let lo = if q >= h { q - h } else { q + h };
    let hi = if q + h < n { q + h } else { q - h };
    [lo, hi]
}

/// What the decoder needs to know about a vertex.
#[derive(Clone, Copy, Debug)]
struct Vertex {
    p: [u32; 3],
    key: u64,
    /// `level(x)`.
    level: u32,
    /// `o_x`, `K` for a coarsest vertex.
    octave: u32,
    /// The odd axes (bit set), 0 for a coarsest vertex.
    odd_axes: u8,
    /// The first level after `level(x)` that changes `A(x)`: `3(K − o_x) + 1`.
    first_change: u32,
}

/// Computes `A_ℓ(x)` of single vertices from a [`CoefficientSource`],
/// caching every intermediate value and every coefficient it reads.
///
/// The caches only grow; call [`LocalDecoder::clear_cache`] to bound memory.
pub struct LocalDecoder<S: CoefficientSource> {
    coefficients: Coefficients<S>,
    lattice: Lattice,
    chains: HashMap<u64, Chain>,
    /// Total length of all chains: the number of cached `(vertex, level)` values.
    cached_values: usize,
}

impl<S: CoefficientSource> LocalDecoder<S> {
    /// A decoder over `source` with empty caches (value caching or read
    /// marks as [`CoefficientSource::in_memory`] chooses).
    pub fn new(source: S) -> Self {
        let lattice = *source.lattice();
        LocalDecoder {
            coefficients: Coefficients {
                cache: if source.in_memory() {
                    ReadCache::Marks {
                        bits: vec![0; lattice.padded_len().div_ceil(64)],
                        touched: Vec::new(),
                        marked: 0,
                    }
                } else {
                    ReadCache::Values(HashMap::new())
                },
                transform: source.transform(),
                source,
                lattice,
                reads: 0,
            },
            lattice,
            chains: HashMap::new(),
            cached_values: 0,
        }
    }

    /// `A_level(p)`; `level` must be ≥ `level_of(p)` and ≤ `3K`.
    ///
    /// # Panics
    /// If `p` lies outside the padded grid, `level > 3K` or
    /// `level < level_of(p)` (the vertex does not exist yet at `level`).
    pub fn value(&mut self, p: [u32; 3], level: u32) -> f32 {
        let padded = self.lattice.padded;
        assert!(
            (0..3).all(|i| (p[i] as usize) < padded[i]),
            "LocalDecoder::value: vertex {p:?} lies outside the padded grid {}x{}x{}",
            padded[0],
            padded[1],
            padded[2]
        );
        let finest = self.lattice.finest_level();
        assert!(
            level <= finest,
            "LocalDecoder::value: level {level} exceeds the finest level 3K = {finest}"
        );
        let v = self.vertex(p);
        assert!(
            level >= v.level,
            "LocalDecoder::value: vertex {p:?} has level {}, so A_{level} of it is undefined \
             (request a level >= {})",
            v.level,
            v.level
        );
        self.eval(&v, level)
    }

    /// Coefficients read from the source so far: the number of distinct
    /// coefficients fetched since the last [`clear_cache`](Self::clear_cache),
    /// plus those fetched before each earlier clear (the count is never
    /// reset; a coefficient needed again after a clear counts again). Reused
    /// coefficients never count twice: with a caching source this is exactly
    /// the number of calls to [`CoefficientSource::coefficient`]; an
    /// in-memory source is read again instead of cached, and only the first
    /// read of each coefficient counts.
    pub fn coefficient_reads(&self) -> u64 {
        self.coefficients.reads
    }

    /// The number of cached `(vertex, level)` values: per vertex, its value
    /// at its own level plus one per finer level computed so far where it
    /// changes (levels that change nothing share the previous value's slot).
    pub fn cache_len(&self) -> usize {
        self.cached_values
    }

    /// The number of vertices with cached values.
    pub fn cached_vertices(&self) -> usize {
        self.chains.len()
    }

    /// The number of coefficients read since the last clear (held in the
    /// value cache, or marked for an in-memory source).
    pub fn cached_coefficients(&self) -> usize {
        self.coefficients.len()
    }

    /// Drops every cached value and coefficient (the read count is kept).
    pub fn clear_cache(&mut self) {
        self.chains.clear();
        self.coefficients.clear();
        self.cached_values = 0;
    }

    /// The coefficient source.
    pub fn source(&self) -> &S {
        &self.coefficients.source
    }

    /// Gives the coefficient source back, dropping the caches.
    pub fn into_source(self) -> S {
        self.coefficients.source
    }

    fn vertex(&self, p: [u32; 3]) -> Vertex {
        let k = self.lattice.octaves;
        let (octave, odd_axes) = match self.lattice.class_of(p) {
            VertexClass::Coarsest => (k, 0),
            VertexClass::Detail { octave, odd_axes } => (octave, odd_axes),
        };
        let level = if octave == k {
            0
        } else {
            3 * (k - 1 - octave) + 4 - odd_axes.count_ones()
        };
        Vertex {
            p,
            key: self.lattice.index(p) as u64,
            level,
            octave,
            odd_axes,
            first_change: 3 * (k - octave) + 1,
        }
    }

    /// `A_level(v)` for `level ≥ level(v)`.
    fn eval(&mut self, v: &Vertex, level: u32) -> f32 {
        // Chain position of `level`: 0 is the base, `k ≥ 1` is level
        // `first_change + k − 1`.
        let want = if level < v.first_change {
            0
        } else {
            (level - v.first_change + 1) as usize
        };
        if let Some(chain) = self.chains.get(&v.key) {
            if let Some(&value) = chain.get(want) {
                return value;
            }
        } else {
            let base = self.base_value(v);
            let mut chain = Chain::new();
            chain.push(base);
            self.chains.insert(v.key, chain);
            self.cached_values += 1;
            if want == 0 {
                return base;
            }
        }
        let chain = self
            .chains
            .get_mut(&v.key)
            .expect("the chain was found or inserted above");
        let mut value = *chain.last().expect("chains are never empty");
        for k in chain.len()..=want {
            let lev = v.first_change + k as u32 - 1;
            value = self.coefficients.update(v.p, lev, value);
            chain.push(value);
            self.cached_values += 1;
        }
        value
    }

    /// `A_{level(v)}(v)`: the stored value of a coarsest vertex, else its
    /// detail plus the mean of its predictor corners at its level (in the
    /// summation order of `lifting::predict`).
    fn base_value(&mut self, v: &Vertex) -> f32 {
        let d = self.coefficients.get(v.p);
        if v.level == 0 {
            return d;
        }
        let h = 1u32 << v.octave;
        // The order of `lifting::predict`: the first odd axis varies slowest.
        let mut axes = [0usize; 3];
        let mut c = 0;
        for axis in 0..3 {
            if v.odd_axes & (1 << axis) != 0 {
                axes[c] = axis;
                c += 1;
            }
        }
        let n = 1usize << c;
        let mut corners = [[0u32; 3]; 8];
        for (j, corner) in corners[..n].iter_mut().enumerate() {
            *corner = v.p;
            for (t, &axis) in axes[..c].iter().enumerate() {
                if j >> (c - 1 - t) & 1 == 0 {
                    corner[axis] -= h;
                } else {
                    corner[axis] += h;
                }
            }
        }
        let corners = &corners[..n];
        if self.coefficients.transform == Transform::Integer {
            let mut sum = 0i64;
            for &c in corners {
                let corner = self.vertex(c);
                sum += self.eval(&corner, v.level) as i64;
            }
            return (d as i64 + rounded_mean(sum, n as i64)) as f32;
        }
        let weight = 1.0 / corners.len() as f32;
        let mut sum = 0.0f32;
        for &c in corners {
            let corner = self.vertex(c);
            debug_assert!(corner.octave > v.octave);
            sum += self.eval(&corner, v.level);
        }
        d + weight * sum
    }
}
