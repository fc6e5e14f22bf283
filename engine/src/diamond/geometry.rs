//! A diamond's shape by arithmetic on its centre alone, without building a
//! [`Diamond`](super::Diamond): its odd axes, the vertices of its tetrahedra
//! as offsets, its parents and children (DESIGN §3), and the radii of its
//! nested bounding sphere (DESIGN §5). Hot in the selection, the bounds pass
//! and the adaptive mesh, which ask these for every diamond they visit.

use super::Point;
use crate::wavelet::lattice::{split_edge_of, Lattice, VertexClass, MAX_OCTAVES};
use smallvec::SmallVec;

/// The odd axes (bit set) of a vertex of half-stride `h`.
pub(crate) fn odd_axes(v: Point, h: u32) -> u8 {
    (0..3).fold(0u8, |m, i| m | (((v[i] / h) & 1) as u8) << i)
}

/// The vertices of a diamond's tetrahedra other than its centre, as offsets
/// in units of `h` (interior diamond; callers drop points outside the box):
/// cube — the 8 cell corners; face (odd axes a, b) — the 4 face corners and
/// the 2 cell centres `±e_c`; edge (odd axis a) — `±e_a` (the split edge),
/// the 4 face centres `±e_b`, `±e_c` and the 4 cell centres `±e_b ± e_c`.
pub(crate) fn vertex_offsets(odd: u8) -> &'static [[i8; 3]] {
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

/// [`Diamond::parents`](super::Diamond::parents) by arithmetic alone:
/// cube — the corners next to `E1` along each axis; face — the cell centres
/// `v ± h·e_c`; edge — the face centres `v ± h·e_b`, `v ± h·e_c` (those in
/// the box, of level ≥ 1). Hot in the selection, which asks it for every
/// child of every split.
pub fn parents_of(lattice: &Lattice, v: Point) -> SmallVec<[Point; 4]> {
    let mut out = SmallVec::new();
    let VertexClass::Detail { octave, odd_axes } = lattice.class_of(v) else {
        return out;
    };
    let h = 1u32 << octave;
    if odd_axes.count_ones() == 3 {
        let (e1, e2) = split_edge_of(v, h, odd_axes);
        for i in 0..3 {
            let mut p = e1;
            p[i] = e2[i];
            if lattice.level_of(p) >= 1 {
                out.push(p);
            }
        }
        return out;
    }
    for i in 0..3 {
        if odd_axes & (1 << i) == 0 {
            for s in [-1i64, 1] {
                let mut p = v.map(i64::from);
                p[i] += s * h as i64;
                if lattice.contains(p) {
                    out.push(p.map(|c| c as u32));
                }
            }
        }
    }
    out
}

/// The smallest [`key`](super::key) among [`parents_of`]`(v)`, without
/// listing them: keys order points by z, then y, then x, so of the edge
/// and face diamonds' parents `v ± h·e_i` (even axes `i`, in the box) the
/// first of `−z, −y, −x, +x, +y, +z` that exists is the smallest. The
/// selection asks it of every child of every split, to find the one
/// parent that opens the child.
#[inline]
pub(crate) fn first_parent_key(lattice: &Lattice, v: Point) -> Option<u64> {
    let VertexClass::Detail { octave, odd_axes } = lattice.class_of(v) else {
        return None;
    };
    let h = 1u32 << octave;
    if odd_axes.count_ones() == 3 {
        let (e1, e2) = split_edge_of(v, h, odd_axes);
        return (0..3)
            .filter_map(|i| {
                let mut p = e1;
                p[i] = e2[i];
                (lattice.level_of(p) >= 1).then(|| super::key(p))
            })
            .min();
    }
    let even = |i: usize| odd_axes & (1 << i) == 0;
    for i in [2, 1, 0] {
        if even(i) && v[i] >= h {
            let mut p = v;
            p[i] -= h;
            return Some(super::key(p));
        }
    }
    for i in [0, 1, 2] {
        if even(i) && ((v[i] + h) as usize) < lattice.padded[i] {
            let mut p = v;
            p[i] += h;
            return Some(super::key(p));
        }
    }
    None
}

/// [`Diamond::children`](super::Diamond::children) by arithmetic alone:
/// cube — `v ± h·e_i`; face — `v ± h·e_a`, `v ± h·e_b` on its odd axes;
/// edge — two cube centres `(v + C)/2 ± (h/2)·e_a` for each cell centre
/// `C = v ± h·e_b ± h·e_c` in the box; none at the finest level nor for
/// level-0 vertices.
pub fn children_of(lattice: &Lattice, v: Point) -> SmallVec<[Point; 8]> {
    let VertexClass::Detail { octave, odd_axes } = lattice.class_of(v) else {
        return SmallVec::new();
    };
    children_at(lattice, v, 1 << octave, odd_axes)
}

/// [`children_of`] the diamond centred at `v` whose half stride `h` and odd
/// axes `odd` are known (the bounds pass has them), filtered to the box. At
/// most 8: on the stack.
#[inline]
pub(crate) fn children_at(lattice: &Lattice, v: Point, h: u32, odd: u8) -> SmallVec<[Point; 8]> {
    let mut out = SmallVec::new();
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
                return out;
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
    out
}

/// The nested bounding-sphere radius `R` per octave and class (DESIGN §5):
/// the sphere centred at a diamond's centre that covers its vertices and its
/// children's spheres. The geometry is self-similar, so `R` depends only on
/// the octave `o` (`h = 2^o`) and the class:
/// `R_edge(o) = max(√2·h, √3/2·h + R_cube(o−1))`,
/// `R_face(o) = max(√2·h, h + R_edge(o))`,
/// `R_cube(o) = max(√3·h, h + R_face(o))`. Diamonds clipped by the box only
/// get smaller, so the bound stays nested.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SphereRadii<T>([[T; 3]; MAX_OCTAVES as usize]);

impl SphereRadii<f64> {
    /// The radii of a lattice of `octaves` octaves, index units.
    pub(crate) fn index_units(octaves: u32) -> Self {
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
        SphereRadii(r)
    }
}

impl SphereRadii<f32> {
    /// The radii in world units (index units times the largest spacing),
    /// rounded up so that the f32 radius still bounds the f64 distances.
    pub(crate) fn world_units(octaves: u32, spacing: [f64; 3]) -> Self {
        let max_spacing = spacing.iter().cloned().fold(0.0, f64::max);
        let SphereRadii(r) = SphereRadii::index_units(octaves);
        SphereRadii(r.map(|r| r.map(|x| ((x * max_spacing) as f32).next_up())))
    }
}

impl<T: Copy> SphereRadii<T> {
    /// `R` of a vertex of `octave` with `odd_count` odd axes.
    #[inline]
    pub(crate) fn of(&self, octave: u32, odd_count: u32) -> T {
        self.0[octave as usize][odd_count as usize - 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diamond::Diamond;

    /// The first parent's key is the smallest key of the listed parents,
    /// at every point of lattices with and without padding.
    #[test]
    fn the_first_parent_key_is_the_smallest_parents_key() {
        for (dims, k) in [([17, 17, 17], 4), ([9, 13, 11], 3), ([21, 10, 7], 2)] {
            let lattice = Lattice::new(dims, k).unwrap();
            let [nx, ny, nz] = lattice.padded.map(|n| n as u32);
            let mut with_parents = 0;
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        let v = [x, y, z];
                        let want = parents_of(&lattice, v)
                            .iter()
                            .map(|&p| super::super::key(p))
                            .min();
                        assert_eq!(first_parent_key(&lattice, v), want, "{v:?}");
                        with_parents += usize::from(want.is_some());
                    }
                }
            }
            assert!(with_parents > 1000, "{dims:?}");
        }
    }

    fn distance(a: Point, b: Point) -> f64 {
        (0..3)
            .map(|i| (a[i] as f64 - b[i] as f64).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// The definition by brute force, finest level first: the smallest
    /// sphere centred at `v` holding the diamond's vertices and its
    /// children's spheres. `R` bounds it for every diamond (clipped ones
    /// included) and equals it for those whose sphere lies inside the box,
    /// which the first lattice has for every octave and class.
    #[test]
    fn sphere_radii_are_the_nested_spheres_of_the_diamonds() {
        for (dims, k) in [([65, 65, 65], 3), ([21, 13, 30], 2), ([17, 9, 5], 3)] {
            let lattice = Lattice::new(dims, k).unwrap();
            let radii = SphereRadii::index_units(lattice.octaves);
            let mut centres = Vec::new();
            for z in 0..lattice.padded[2] as u32 {
                for y in 0..lattice.padded[1] as u32 {
                    for x in 0..lattice.padded[0] as u32 {
                        let v = [x, y, z];
                        if lattice.level_of(v) >= 1 {
                            centres.push((lattice.level_of(v), v));
                        }
                    }
                }
            }
            // Children are one level finer: visit them first.
            centres.sort_by_key(|&(level, _)| std::cmp::Reverse(level));
            let mut brute = vec![0.0f64; lattice.padded_len()];
            let mut tight = [[false; 3]; MAX_OCTAVES as usize];
            for (_, v) in centres {
                let d = Diamond::new(&lattice, v).unwrap();
                let vertices = d.vertices().into_iter().map(|p| distance(v, p));
                let children = children_of(&lattice, v)
                    .into_iter()
                    .map(|c| distance(v, c) + brute[lattice.index(c)]);
                let r = vertices.chain(children).fold(0.0, f64::max);
                brute[lattice.index(v)] = r;
                let octave = d.half_stride.trailing_zeros();
                let want = radii.of(octave, d.odd_count);
                assert!(r <= want * (1.0 + 1e-12), "{dims:?} {v:?}: {r} > {want}");
                let reach = want.ceil() as i64;
                let inside = lattice.contains(v.map(|c| c as i64 - reach))
                    && lattice.contains(v.map(|c| c as i64 + reach));
                if inside {
                    assert!(
                        (r - want).abs() <= want * 1e-12,
                        "{dims:?} {v:?}: {r} ≠ {want}"
                    );
                    tight[octave as usize][d.odd_count as usize - 1] = true;
                }
            }
            if dims == [65, 65, 65] {
                for (o, classes) in tight.iter().take(k as usize).enumerate() {
                    assert_eq!(classes, &[true; 3], "octave {o}: a class never tight");
                }
            }
        }
    }

    /// World radii: index radii times the largest spacing, rounded up to
    /// within two f32 steps.
    #[test]
    fn world_radii_bound_the_scaled_index_radii() {
        let spacing = [0.7, 1.3, 2.5];
        let index = SphereRadii::index_units(4);
        let world = SphereRadii::world_units(4, spacing);
        for o in 0..4 {
            for c in 1..=3 {
                let exact = index.of(o, c) * 2.5;
                let r = world.of(o, c);
                assert!(r as f64 >= exact && r.next_down().next_down() as f64 <= exact);
            }
        }
    }

    /// The children by class arithmetic equal the built diamond's.
    #[test]
    fn children_at_equals_the_built_diamonds() {
        let lattice = Lattice::new([21, 13, 30], 3).unwrap();
        for z in 0..lattice.padded[2] as u32 {
            for y in 0..lattice.padded[1] as u32 {
                for x in 0..lattice.padded[0] as u32 {
                    let v = [x, y, z];
                    let Some(d) = Diamond::new(&lattice, v) else {
                        assert!(children_of(&lattice, v).is_empty());
                        continue;
                    };
                    let h = d.half_stride;
                    let mut a = children_at(&lattice, v, h, odd_axes(v, h)).to_vec();
                    let mut b = d.children(&lattice).to_vec();
                    a.sort();
                    b.sort();
                    assert_eq!(a, b, "{v:?}");
                }
            }
        }
    }
}
