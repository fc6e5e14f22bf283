//! Diamonds of the tetrahedral bintree (DESIGN §3), in integer arithmetic.
//!
//! Every non-level-0 vertex `v` (octave `o`, half stride `h = 2^o`, odd axes
//! `A`) is the centre of exactly one diamond: the tetrahedra sharing its split
//! edge `E1 E2` ([`split_edge_of`]). They are `(E1, E2, r_i, r_{i+1})` for
//! consecutive vertices `r_i` of the diamond's *ring* around the split edge,
//! all of them points of the padded lattice:
//!
//! - cube centre (`|A| = 3`, 6 tetrahedra): the ring is the 6 corners of the
//!   stride-`2h` cell other than `E1`, `E2`, in hexagon order around the
//!   diagonal — the cell's 6 Kuhn tetrahedra. Always complete.
//! - face centre (`A = {a, b}`, even axis `c`, 4 tetrahedra): the two other
//!   corners of the face alternating with the two cell centres `v ± h·e_c`.
//! - edge midpoint (`A = {a}`, 8 tetrahedra): the face centres `v ± h·e_b`,
//!   `v ± h·e_c` alternating with the cell centres `v ± h·e_b ± h·e_c`.
//!
//! Ring vertices outside the padded box are dropped; they always form one
//! contiguous arc, so a boundary diamond's ring is an open chain (one
//! tetrahedron fewer than ring vertices) and an interior diamond's is closed.
//!
//! Relations, as closed formulas (checked by brute force against the uniform
//! meshes of [`crate::diamond::tetrahedra`] in `tests/diamond.rs`):
//!
//! - *parents* (the diamonds whose splitting creates this diamond's
//!   tetrahedra = the newest vertices of those tetrahedra): cube — the three
//!   edge midpoints `E1 + (E2 − E1)_i·e_i` of the stride-`2h` grid (none at
//!   level 1, where they are level-0 corners); face — the ring's cell centres
//!   `v ± h·e_c`; edge — the ring's face centres. Interior 3 / 2 / 4.
//! - *children* (the diamonds whose split edges are the longest edges of the
//!   tetrahedra created by splitting this one): cube — the 6 face centres
//!   `v ± h·e_i`; face — the 4 edge midpoints `v ± h·e_a`, `v ± h·e_b` of the
//!   face; edge — the cube centres `v + (C − v)/2 ± (h/2)·e_a` of the octave
//!   below, two for each ring cell centre `C`; none at the finest level.
//!   Interior 6 / 4 / 8.
//!
//! Orientation: [`Diamond::tetrahedra`] returns positively oriented
//! tetrahedra ([`signed_volume6`] `> 0`) and [`bisect`] preserves the sign, so
//! every tetrahedron of a mesh refined from [`root_tetrahedra`] is positive.
//! No pointers and no per-tetrahedron heap objects: a tetrahedron is its four
//! points, a diamond is identified by its centre. [`parents_of`] and
//! [`children_of`] give the relations from the centre alone (module
//! `geometry`, which also holds the nested sphere radii of DESIGN §5); the
//! refinement bounds of every diamond are in [`bounds`].

pub mod bounds;
mod geometry;
pub mod tetrahedra;

#[cfg(test)]
pub(crate) use geometry::children_at;
pub use geometry::{children_of, parents_of};
pub(crate) use geometry::{first_parent_key, odd_axes, vertex_offsets, SphereRadii};

use crate::diamond::tetrahedra::longest_edge;
use crate::wavelet::lattice::{split_edge_of, Lattice, VertexClass};
use smallvec::SmallVec;

/// A lattice point in padded index coordinates.
pub type Point = [u32; 3];
/// A tetrahedron as its four vertices.
pub type Tet = [Point; 4];

/// Bits per coordinate in a [`key`].
pub const KEY_BITS: u32 = 21;
const KEY_MASK: u64 = (1 << KEY_BITS) - 1;

/// Packs a point (each coordinate `< 2^21`) into a `u64`:
/// `x | y << 21 | z << 42`.
#[inline]
pub fn key(p: Point) -> u64 {
    debug_assert!(p.iter().all(|&c| u64::from(c) <= KEY_MASK), "{p:?}");
    u64::from(p[0]) | u64::from(p[1]) << KEY_BITS | u64::from(p[2]) << (2 * KEY_BITS)
}

/// The point packed by [`key`].
#[inline]
pub fn unkey(k: u64) -> Point {
    [
        (k & KEY_MASK) as u32,
        (k >> KEY_BITS & KEY_MASK) as u32,
        (k >> (2 * KEY_BITS) & KEY_MASK) as u32,
    ]
}

/// A diamond: the tetrahedra sharing the split edge of its centre vertex.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diamond {
    /// The centre `v`, the midpoint of the split edge.
    pub centre: Point,
    /// The level of `v` (`≥ 1`); the diamond's tetrahedra have level
    /// `level − 1` and splitting it creates tetrahedra of level `level`.
    pub level: u32,
    /// `|A|`: 3 cube centre, 2 face centre, 1 edge midpoint.
    pub odd_count: u32,
    /// `h = 2^o` of `v`'s octave.
    pub half_stride: u32,
    /// `(E1, E2)` by the split-edge rule (`E1_i ≡ 0 mod 4h` on the odd axes).
    pub split_edge: (Point, Point),
    /// The ring vertices inside the padded box, in order around the split
    /// edge, oriented so that `(E1, E2, r_i, r_{i+1})` is positive.
    pub ring: SmallVec<[Point; 8]>,
    /// Whether the ring is a cycle (no vertex dropped at the box boundary).
    pub ring_closed: bool,
}

impl Diamond {
    /// The diamond of `v`; `None` for level-0 vertices and points outside
    /// the padded grid.
    pub fn new(lattice: &Lattice, v: Point) -> Option<Diamond> {
        if !lattice.contains(v.map(i64::from)) {
            return None;
        }
        let VertexClass::Detail { octave, odd_axes } = lattice.class_of(v) else {
            return None;
        };
        let h = 1u32 << octave;
        let (e1, e2) = split_edge_of(v, h, odd_axes);
        let odd_count = odd_axes.count_ones();
        let vi = v.map(i64::from);
        let hi = i64::from(h);
        let full: SmallVec<[[i64; 3]; 8]> = match odd_count {
            3 => {
                // Steps from E1 toward E2 along each axis (length 2h).
                let e1i = e1.map(i64::from);
                let d: [i64; 3] = std::array::from_fn(|i| i64::from(e2[i]) - e1i[i]);
                let corner = |axes: &[usize]| {
                    let mut p = e1i;
                    for &i in axes {
                        p[i] += d[i];
                    }
                    p
                };
                [
                    corner(&[0]),
                    corner(&[0, 1]),
                    corner(&[1]),
                    corner(&[1, 2]),
                    corner(&[2]),
                    corner(&[2, 0]),
                ]
                .into_iter()
                .collect()
            }
            2 => {
                let c = (0..3).find(|&i| odd_axes & (1 << i) == 0).unwrap();
                let (a, b) = ((c + 1) % 3, (c + 2) % 3);
                // The face's other corners: E1 moved to E2 along one odd axis.
                let mut f1 = e1.map(i64::from);
                f1[a] = i64::from(e2[a]);
                let mut f2 = e1.map(i64::from);
                f2[b] = i64::from(e2[b]);
                let mut up = vi;
                up[c] += hi;
                let mut down = vi;
                down[c] -= hi;
                [f1, up, f2, down].into_iter().collect()
            }
            _ => {
                let a = (0..3).find(|&i| odd_axes & (1 << i) != 0).unwrap();
                let (b, c) = ((a + 1) % 3, (a + 2) % 3);
                const AROUND: [(i64, i64); 8] = [
                    (1, 0),
                    (1, 1),
                    (0, 1),
                    (-1, 1),
                    (-1, 0),
                    (-1, -1),
                    (0, -1),
                    (1, -1),
                ];
                AROUND
                    .iter()
                    .map(|&(sb, sc)| {
                        let mut p = vi;
                        p[b] += sb * hi;
                        p[c] += sc * hi;
                        p
                    })
                    .collect()
            }
        };
        let inside: SmallVec<[bool; 8]> = full.iter().map(|&p| lattice.contains(p)).collect();
        let n = full.len();
        let to_point = |p: [i64; 3]| p.map(|c| c as u32);
        let ring_closed = inside.iter().all(|&b| b);
        let mut ring: SmallVec<[Point; 8]> = if ring_closed {
            full.iter().map(|&p| to_point(p)).collect()
        } else {
            // The dropped vertices form one arc: start right after it.
            let start = (0..n)
                .find(|&j| inside[j] && !inside[(j + n - 1) % n])
                .expect("a diamond keeps part of its ring");
            (0..n)
                .map(|k| (start + k) % n)
                .take_while(|&j| inside[j])
                .map(|j| to_point(full[j]))
                .collect()
        };
        debug_assert_eq!(ring.len(), inside.iter().filter(|&&b| b).count());
        debug_assert!(ring.len() >= 2);
        if signed_volume6(&[e1, e2, ring[0], ring[1]]) < 0 {
            ring.reverse();
        }
        Some(Diamond {
            centre: v,
            level: lattice.level_of(v),
            odd_count,
            half_stride: h,
            split_edge: (e1, e2),
            ring,
            ring_closed,
        })
    }

    /// How many tetrahedra the diamond has.
    pub fn tet_count(&self) -> usize {
        if self.ring_closed {
            self.ring.len()
        } else {
            self.ring.len() - 1
        }
    }

    /// `(E1, E2, r_i, r_{i+1})` for consecutive ring vertices (cyclically
    /// when the ring is closed), all positively oriented.
    pub fn tetrahedra(&self) -> SmallVec<[Tet; 8]> {
        let (e1, e2) = self.split_edge;
        let n = self.ring.len();
        (0..self.tet_count())
            .map(|i| [e1, e2, self.ring[i], self.ring[(i + 1) % n]])
            .collect()
    }

    /// The centres of the diamonds whose splitting creates this diamond's
    /// tetrahedra (their newest vertices); empty at level 1. Interior: cube
    /// 3, face 2, edge 4.
    pub fn parents(&self, lattice: &Lattice) -> SmallVec<[Point; 4]> {
        let v = self.centre;
        if self.odd_count == 3 {
            let (e1, e2) = self.split_edge;
            (0..3)
                .map(|i| {
                    let mut p = e1;
                    p[i] = e2[i];
                    p
                })
                .filter(|&p| lattice.level_of(p) >= 1)
                .collect()
        } else {
            // Face: the ring's cell centres v ± h·e_c; edge: the ring's face
            // centres. Both are the ring vertices at distance h from v.
            self.ring
                .iter()
                .copied()
                .filter(|r| (0..3).filter(|&i| r[i] != v[i]).count() == 1)
                .collect()
        }
    }

    /// The centres of the diamonds whose split edges are the longest edges
    /// of the tetrahedra created by splitting this one; empty at the finest
    /// level. Interior: cube 6, face 4, edge 8.
    pub fn children(&self, lattice: &Lattice) -> SmallVec<[Point; 8]> {
        let v = self.centre;
        let h = self.half_stride;
        let mut out = SmallVec::new();
        if self.level >= lattice.finest_level() {
            return out;
        }
        let mut step = |axis: usize, p: Point, d: u32| {
            let mut lo = p;
            lo[axis] -= d;
            let mut hi = p;
            hi[axis] += d;
            out.push(lo);
            out.push(hi);
        };
        match self.odd_count {
            3 => (0..3).for_each(|i| step(i, v, h)),
            2 => (0..3)
                .filter(|&i| !v[i].is_multiple_of(2 * h))
                .for_each(|i| step(i, v, h)),
            _ => {
                let a = (0..3).find(|&i| !v[i].is_multiple_of(2 * h)).unwrap();
                for r in &self.ring {
                    if (0..3).filter(|&i| r[i] != v[i]).count() == 2 {
                        let mid: Point = std::array::from_fn(|i| (v[i] + r[i]) / 2);
                        step(a, mid, h / 2);
                    }
                }
            }
        }
        out
    }

    /// `E1`, `E2` and the ring.
    pub fn vertices(&self) -> SmallVec<[Point; 10]> {
        let mut out = SmallVec::new();
        out.push(self.split_edge.0);
        out.push(self.split_edge.1);
        out.extend(self.ring.iter().copied());
        out
    }
}

/// The level of a tetrahedron: the largest level of its vertices (root
/// tetrahedra: 0). A tetrahedron created by splitting a level-`ℓ` diamond
/// has level `ℓ`.
pub fn tet_level(lattice: &Lattice, t: &Tet) -> u32 {
    t.iter().map(|&p| lattice.level_of(p)).max().unwrap()
}

/// The vertex of highest level (the first of them on a tie, which happens
/// only for root tetrahedra): for a non-root tetrahedron, the centre of the
/// diamond whose splitting created it.
pub fn newest_vertex(lattice: &Lattice, t: &Tet) -> Point {
    let mut best = t[0];
    let mut best_level = lattice.level_of(best);
    for &p in &t[1..] {
        let l = lattice.level_of(p);
        if l > best_level {
            best = p;
            best_level = l;
        }
    }
    best
}

/// How many tetrahedra the diamond centred at `v` has (0 when `v` is no
/// diamond), without building it: a diamond whose ring lies inside the
/// padded box (its vertices are within `h` of `v` on every axis) has the
/// full ring, 6 tetrahedra around a cube centre, 4 around a face centre and
/// 8 around an edge midpoint; one at the box boundary is built.
pub fn tet_count_of(lattice: &Lattice, v: Point) -> usize {
    let VertexClass::Detail { octave, odd_axes } = lattice.class_of(v) else {
        return 0;
    };
    let h = 1i64 << octave;
    let lo = v.map(|c| i64::from(c) - h);
    let hi = v.map(|c| i64::from(c) + h);
    if lattice.contains(lo) && lattice.contains(hi) {
        match odd_axes.count_ones() {
            3 => 6,
            2 => 4,
            _ => 8,
        }
    } else {
        Diamond::new(lattice, v).map_or(0, |d| d.tet_count())
    }
}

/// The midpoint of the longest edge (unique for bintree tetrahedra): the
/// centre of the diamond that splits `t`. The edge must join points of equal
/// coordinate parity, as every edge of a non-finest bintree tetrahedron does.
pub fn split_vertex(t: &Tet) -> Point {
    let (a, b) = longest_edge(t);
    debug_assert!(
        (0..3).all(|i| (t[a][i] + t[b][i]).is_multiple_of(2)),
        "{t:?}"
    );
    std::array::from_fn(|i| (t[a][i] + t[b][i]) / 2)
}

/// The split vertex of `t`, or `None` when its longest edge has no lattice
/// midpoint (the tetrahedra of the finest level cannot be split).
pub fn try_split_vertex(t: &Tet) -> Option<Point> {
    let (a, b) = longest_edge(t);
    if (0..3).all(|i| (t[a][i] + t[b][i]).is_multiple_of(2)) {
        Some(std::array::from_fn(|i| (t[a][i] + t[b][i]) / 2))
    } else {
        None
    }
}

/// Bisects `t` at its split vertex `m`. With `(a, b)` the longest edge's
/// vertex indices (`a < b`), the children are `[t with t[b] := m, t with
/// t[a] := m]`: the child holding `t[a]` first, and each child keeps `t`'s
/// vertex order, hence its orientation sign.
pub fn bisect(t: &Tet) -> [Tet; 2] {
    let (a, b) = longest_edge(t);
    let m = split_vertex(t);
    let mut first = *t;
    first[b] = m;
    let mut second = *t;
    second[a] = m;
    [first, second]
}

/// The root tetrahedra: 6 per root cube (side `2^K`), the Kuhn tetrahedra
/// around the diagonal given by the split-edge rule (the level-1 diamonds of
/// the cube centres), positively oriented; cubes in x-fastest order.
pub fn root_tetrahedra(lattice: &Lattice) -> Vec<Tet> {
    let half = 1u32 << (lattice.octaves - 1);
    let [mx, my, mz] = lattice.roots;
    let mut out = Vec::with_capacity(6 * mx * my * mz);
    for kz in 0..mz as u32 {
        for ky in 0..my as u32 {
            for kx in 0..mx as u32 {
                let centre = [kx, ky, kz].map(|k| (2 * k + 1) * half);
                let d = Diamond::new(lattice, centre).expect("root cube centres are level 1");
                out.extend(d.tetrahedra());
            }
        }
    }
    out
}

/// Six times the signed volume: `det(t1 − t0, t2 − t0, t3 − t0)`.
pub fn signed_volume6(t: &Tet) -> i64 {
    let d =
        |j: usize| -> [i64; 3] { std::array::from_fn(|i| i64::from(t[j][i]) - i64::from(t[0][i])) };
    let (a, b, c) = (d(1), d(2), d(3));
    a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
}

/// `t` with its vertices sorted: a canonical form for sets of tetrahedra.
pub fn sorted_tet(t: &Tet) -> Tet {
    let mut s = *t;
    s.sort_unstable();
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The count without building agrees with the built diamond at every
    /// point of boxes whose boundary clips rings in every way.
    #[test]
    fn tet_count_without_building_equals_the_built_diamonds() {
        for (dims, k) in [([17, 17, 17], 2), ([33, 17, 9], 3), ([21, 13, 30], 2)] {
            let lattice = Lattice::new(dims, k).unwrap();
            let mut clipped = 0;
            for z in 0..lattice.padded[2] as u32 {
                for y in 0..lattice.padded[1] as u32 {
                    for x in 0..lattice.padded[0] as u32 {
                        let v = [x, y, z];
                        let built = Diamond::new(&lattice, v);
                        let want = built.as_ref().map_or(0, |d| d.tet_count());
                        assert_eq!(tet_count_of(&lattice, v), want, "{dims:?} {v:?}");
                        clipped += usize::from(built.is_some_and(|d| !d.ring_closed));
                    }
                }
            }
            assert!(clipped > 0, "{dims:?}: no clipped diamond tried");
        }
    }

    #[test]
    fn key_round_trips_extremes() {
        for p in [
            [0, 0, 0],
            [(1 << 21) - 1, 0, 5],
            [7, (1 << 21) - 1, (1 << 21) - 1],
        ] {
            assert_eq!(unkey(key(p)), p);
        }
    }

    #[test]
    fn interior_diamonds_have_6_4_8_tetrahedra() {
        let l = Lattice::new([17, 17, 17], 3).unwrap();
        for (v, n, parents, children) in [
            ([6, 6, 6], 6, 3, 6), // octave 1 cube centre
            ([6, 6, 8], 4, 2, 4), // octave 1 face centre
            ([6, 8, 8], 8, 4, 8), // octave 1 edge midpoint
            ([4, 4, 4], 6, 0, 6), // level 1
        ] {
            let d = Diamond::new(&l, v).unwrap();
            assert!(d.ring_closed);
            assert_eq!(d.tetrahedra().len(), n);
            assert!(d.tetrahedra().iter().all(|t| signed_volume6(t) > 0));
            assert_eq!(d.parents(&l).len(), parents);
            assert_eq!(d.children(&l).len(), children);
        }
        assert!(Diamond::new(&l, [0, 8, 16]).is_none());
        assert!(Diamond::new(&l, [1, 1, 17]).is_none());
    }
}
