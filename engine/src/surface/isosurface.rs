//! Marching tetrahedra (DESIGN §6): triangles from tetrahedra with vertex
//! values, edge crossings shared by key, clipping to the original box.
//!
//! Inside means `value ≥ iso`. A crossing is identified by the padded linear
//! indices of its edge's two lattice vertices, so every tetrahedron around an
//! edge produces the same mesh vertex: the surface is indexed and watertight
//! by construction. Triangles are oriented so their counter-clockwise normal
//! points toward lower values (away from the inside); a vertex's normal is
//! `−∇f` of the field its edge's ends show, interpolated along the edge
//! ([`crate::surface::gradient`]).

use crate::diamond::Tet;
use crate::mesh::Mesh;
use crate::surface::gradient::GradientStencil;
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use hashbrown::HashMap;
use rayon::prelude::*;

/// An edge between two lattice vertices, as their padded linear indices,
/// smaller first.
pub type EdgeKey = (u64, u64);

/// What names a vertex of a clipped surface for every surface that makes
/// it: a crossing of a lattice edge, or the point where the clip plane
/// `axis` cuts the mesh edge between two crossings (smaller key first).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum VertexKey {
    /// The crossing of a lattice edge.
    Edge(EdgeKey),
    /// A clip vertex on the mesh edge between two crossings.
    Clip(EdgeKey, EdgeKey, u8),
}

impl VertexKey {
    /// The mesh edge between the vertices keyed `a` and `b`, when both lie
    /// on one (a crossing is an end of the edge, a clip vertex lies on it).
    fn common_edge(a: VertexKey, b: VertexKey) -> Option<(EdgeKey, EdgeKey)> {
        use VertexKey::*;
        match (a, b) {
            (Edge(x), Edge(y)) => Some(if x < y { (x, y) } else { (y, x) }),
            (Edge(x), Clip(p, q, _)) | (Clip(p, q, _), Edge(x)) if x == p || x == q => Some((p, q)),
            (Clip(p, q, _), Clip(r, t, _)) if (p, q) == (r, t) => Some((p, q)),
            _ => None,
        }
    }
}

/// Collects the surface of a set of tetrahedra.
#[derive(Default)]
pub struct SurfaceBuilder {
    /// The vertex of each crossed edge (taken out while a tetrahedron is
    /// marched, so that the marching can borrow the builder).
    vertex_of_edge: Option<HashMap<EdgeKey, u32>>,
    /// Edge key of each vertex.
    pub keys: Vec<EdgeKey>,
    /// Positions in padded index units.
    pub positions: Vec<[f32; 3]>,
    /// Unnormalised normals `−∇f` (world units), one per vertex: every
    /// surface making a vertex gives it the same one.
    pub normals: Vec<[f32; 3]>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub(crate) triangles: Vec<[u32; 3]>,
    /// The tetrahedron the marched leaves fill, when set
    /// ([`SurfaceBuilder::set_block`]): each vertex then records in `seam`
    /// whether its edge lies on the block's boundary.
    block: Option<BlockFaces>,
    /// Per vertex, whether its edge lies on a face of the block (so that a
    /// neighbouring block may make it too); empty when no block is set.
    pub(crate) seam: Vec<bool>,
}

/// The face planes of a tetrahedron of lattice points, to tell the points
/// on its boundary exactly (integer normals).
#[derive(Clone, Copy, Debug)]
struct BlockFaces {
    /// Face `k` (the one without vertex `k`): a normal and a point on it.
    normals: [[i64; 3]; 4],
    anchors: [[i64; 3]; 4],
}

impl BlockFaces {
    fn of(t: &Tet) -> Self {
        let p = t.map(|q| q.map(i64::from));
        let mut normals = [[0i64; 3]; 4];
        let mut anchors = [[0i64; 3]; 4];
        for k in 0..4 {
            let [a, b, c] = [(k + 1) % 4, (k + 2) % 4, (k + 3) % 4].map(|j| p[j]);
            let (u, v) = (
                [0, 1, 2].map(|i| b[i] - a[i]),
                [0, 1, 2].map(|i| c[i] - a[i]),
            );
            normals[k] = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            anchors[k] = a;
        }
        BlockFaces { normals, anchors }
    }

    /// The faces (bit `k`: face `k`) whose plane holds `q`.
    #[inline]
    fn faces_holding(&self, q: [u32; 3]) -> u8 {
        let mut mask = 0;
        for k in 0..4 {
            let (n, a) = (self.normals[k], self.anchors[k]);
            let d: i64 = (0..3).map(|i| n[i] * (i64::from(q[i]) - a[i])).sum();
            mask |= ((d == 0) as u8) << k;
        }
        mask
    }

    /// Whether the segment `p q` (inside the tetrahedron) lies on one of
    /// its faces.
    #[inline]
    fn on_boundary(&self, p: [u32; 3], q: [u32; 3]) -> bool {
        self.faces_holding(p) & self.faces_holding(q) != 0
    }
}

/// A tetrahedron the isovalue crosses, as the marching needs it: its
/// vertices, their padded linear indices, their values, and whether its
/// signed volume is negative.
#[derive(Clone, Copy)]
pub(crate) struct MarchedTet<'a> {
    pub p: &'a [[u32; 3]; 4],
    pub ids: &'a [u64; 4],
    pub v: &'a [f32; 4],
    pub negative: bool,
}

/// Whether the isovalue crosses a tetrahedron with values `v` (some
/// inside, `≥ iso`, and some outside).
#[inline]
pub(crate) fn crossed(v: &[f32; 4], iso: f32) -> bool {
    let inside = v.iter().filter(|&&x| x >= iso).count();
    inside > 0 && inside < 4
}

/// Where a builder finds the vertex of a crossing edge: `vertex(key, a, b,
/// next)` returns the id already given to the edge `key` (the tetrahedron's
/// vertices `a < b`), or records and returns `next`.
pub(crate) trait EdgeIndex {
    fn vertex(&mut self, key: EdgeKey, a: usize, b: usize, next: u32) -> u32;
}

impl EdgeIndex for HashMap<EdgeKey, u32> {
    #[inline]
    fn vertex(&mut self, key: EdgeKey, _: usize, _: usize, next: u32) -> u32 {
        *self.entry(key).or_insert(next)
    }
}

/// The normals of one tetrahedron's crossings: its vertices' gradients,
/// each asked for once and only when a new crossing needs it.
struct TetNormals<'a, G> {
    p: &'a [[u32; 3]; 4],
    ids: &'a [u64; 4],
    v: &'a [f32; 4],
    stencil: &'a GradientStencil,
    gradients: [Option<[f32; 3]>; 4],
    gradient: G,
}

impl<G: FnMut(usize) -> [f32; 3]> TetNormals<'_, G> {
    /// The normal of the crossing at `t` from vertex `lo` to vertex `hi`.
    fn normal(&mut self, lo: usize, hi: usize, t: f32) -> [f32; 3] {
        let mut g = |j: usize| *self.gradients[j].get_or_insert_with(|| (self.gradient)(j));
        let (g_lo, g_hi) = (g(lo), g(hi));
        self.stencil.crossing_normal(
            (self.p[lo], self.v[lo], g_lo),
            (self.p[hi], self.v[hi], g_hi),
            t,
        )
    }
}

impl SurfaceBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Empties the builder, keeping its capacity.
    pub fn clear(&mut self) {
        if let Some(m) = self.vertex_of_edge.as_mut() {
            m.clear();
        }
        self.keys.clear();
        self.seam.clear();
        self.positions.clear();
        self.normals.clear();
        self.triangles.clear();
    }

    /// Marches the next leaves as parts of the block tetrahedron `t`
    /// (`None`: of no block, so that vertices record no seam flags).
    pub(crate) fn set_block(&mut self, t: Option<&Tet>) {
        self.block = t.map(BlockFaces::of);
    }

    fn crossing<G: FnMut(usize) -> [f32; 3]>(
        &mut self,
        index: &mut impl EdgeIndex,
        (a, b): (usize, usize),
        tet: &mut TetNormals<'_, G>,
        iso: f32,
    ) -> u32 {
        let (ia, ib) = (tet.ids[a], tet.ids[b]);
        // Interpolate from the smaller key so every tetrahedron computes the
        // same bits.
        let (lo, hi, key) = if ia < ib {
            (a, b, (ia, ib))
        } else {
            (b, a, (ib, ia))
        };
        let next = self.positions.len() as u32;
        let id = index.vertex(key, lo.min(hi), lo.max(hi), next);
        if id == next {
            let (vlo, vhi) = (tet.v[lo], tet.v[hi]);
            let t = (iso - vlo) / (vhi - vlo);
            let (plo, phi) = (tet.p[lo], tet.p[hi]);
            let pos = std::array::from_fn(|i| plo[i] as f32 + t * (phi[i] as f32 - plo[i] as f32));
            self.keys.push(key);
            if let Some(block) = &self.block {
                self.seam.push(block.on_boundary(plo, phi));
            }
            self.positions.push(pos);
            self.normals.push(tet.normal(lo, hi, t));
        }
        id
    }

    /// Adds the surface inside one tetrahedron with vertices `p` (padded
    /// coordinates) and values `v`; `gradient(j)` is `∇f` (world units, by
    /// `stencil`) at vertex `j`, asked for only when a new crossing needs it.
    pub fn add_tet(
        &mut self,
        lattice: &Lattice,
        p: &[[u32; 3]; 4],
        v: &[f32; 4],
        iso: f32,
        stencil: &GradientStencil,
        gradient: impl FnMut(usize) -> [f32; 3],
    ) {
        if crossed(v, iso) {
            let ids = p.map(|q| lattice.index(q) as u64);
            let negative = crate::diamond::signed_volume6(p) < 0;
            let mut index = self.take_edge_map();
            let tet = MarchedTet {
                p,
                ids: &ids,
                v,
                negative,
            };
            self.add_crossed_tet(&mut index, tet, iso, stencil, gradient);
            self.put_edge_map(index);
        }
    }

    /// The builder's map from edge keys to vertices, taken out (an empty one
    /// if none) to be handed to [`SurfaceBuilder::add_crossed_tet`] through
    /// an [`EdgeIndex`]; give it back with [`SurfaceBuilder::put_edge_map`].
    pub(crate) fn take_edge_map(&mut self) -> HashMap<EdgeKey, u32> {
        self.vertex_of_edge.take().unwrap_or_default()
    }

    /// Gives the map of [`SurfaceBuilder::take_edge_map`] back.
    pub(crate) fn put_edge_map(&mut self, map: HashMap<EdgeKey, u32>) {
        self.vertex_of_edge = Some(map);
    }

    /// [`SurfaceBuilder::add_tet`] of a tetrahedron the isovalue crosses,
    /// its crossings found through `index` (the builder's own map, or a
    /// block's edge slots).
    pub(crate) fn add_crossed_tet(
        &mut self,
        index: &mut impl EdgeIndex,
        tet: MarchedTet<'_>,
        iso: f32,
        stencil: &GradientStencil,
        gradient: impl FnMut(usize) -> [f32; 3],
    ) {
        let MarchedTet {
            p,
            ids,
            v,
            negative,
        } = tet;
        let mut inside = [0usize; 4];
        let mut outside = [0usize; 4];
        let (mut ni, mut no) = (0, 0);
        for (j, &value) in v.iter().enumerate() {
            if value >= iso {
                inside[ni] = j;
                ni += 1;
            } else {
                outside[no] = j;
                no += 1;
            }
        }
        debug_assert!(ni > 0 && no > 0);
        let mut tet = TetNormals {
            p,
            ids,
            v,
            stencil,
            gradients: [None; 4],
            gradient,
        };
        let mut cross = |i: usize, o: usize, s: &mut Self| s.crossing(index, (i, o), &mut tet, iso);
        let mut polygon = [0u32; 4];
        let count = match ni {
            1 => {
                for k in 0..3 {
                    polygon[k] = cross(inside[0], outside[k], self);
                }
                3
            }
            3 => {
                for k in 0..3 {
                    polygon[k] = cross(inside[k], outside[0], self);
                }
                3
            }
            _ => {
                let (i0, i1, o0, o1) = (inside[0], inside[1], outside[0], outside[1]);
                polygon[0] = cross(i0, o0, self);
                polygon[1] = cross(i0, o1, self);
                polygon[2] = cross(i1, o1, self);
                polygon[3] = cross(i1, o0, self);
                4
            }
        };
        // Orientation is combinatorial: it depends only on the inside mask
        // and the sign of the tetrahedron's volume (exact in integers), not
        // on where the crossings fall, so slivers are oriented correctly too.
        let mask = (0..4).fold(0usize, |m, j| m | ((v[j] >= iso) as usize) << j);
        let flip = crate::surface::cell_surface::positive_tet_flips()[mask] != negative;
        if flip {
            polygon[1..count].reverse();
        }
        let keys = polygon.map(|id| self.keys[id as usize]);
        self.push_polygon(&polygon[..count], &keys[..count]);
    }

    /// Appends a crossing polygon (3 or 4 vertices, wound to face the
    /// outside). A quad is cut along the diagonal through its vertex with
    /// the smallest edge key, so the triangles do not depend on the order in
    /// which a tetrahedron lists its vertices.
    /// `keys` are the polygon vertices' edge keys (the caller has them at
    /// hand; looking them up here would miss the cache).
    pub(crate) fn push_polygon(&mut self, q: &[u32], keys: &[EdgeKey]) {
        if q.len() == 3 {
            self.triangles.push([q[0], q[1], q[2]]);
            return;
        }
        let first = (0..4).min_by_key(|&k| keys[k]).unwrap() % 2;
        let r = |k: usize| q[(first + k) % 4];
        self.triangles.push([r(0), r(1), r(2)]);
        self.triangles.push([r(0), r(2), r(3)]);
    }

    /// Joins builders of consecutive z-slabs: slab `i` covers the planes
    /// `bounds[i].0 ..= bounds[i].1` (padded z, `plane` samples per plane),
    /// so only its vertices whose edge lies in the plane `bounds[i].0` can
    /// repeat a vertex of slab `i − 1`; only those are looked up. Everything
    /// else (renumbering, copying) runs in parallel over the slabs.
    pub fn concatenate_slabs(
        parts: &[&SurfaceBuilder],
        bounds: &[(u64, u64)],
        plane: u64,
    ) -> SurfaceBuilder {
        let on = |k: &EdgeKey, z: u64| k.0 / plane == z && k.1 / plane == z;
        // Each slab's top-plane vertices, by key.
        let tops: Vec<HashMap<EdgeKey, u32>> = parts
            .par_iter()
            .zip(bounds)
            .map(|(part, &(_, top))| {
                part.keys
                    .iter()
                    .enumerate()
                    .filter(|(_, k)| on(k, top))
                    .map(|(i, k)| (*k, i as u32))
                    .collect()
            })
            .collect();
        // For each slab, the vertices that repeat one of the slab below:
        // (local index here, local index below).
        let repeats: Vec<Vec<(u32, u32)>> = (0..parts.len())
            .into_par_iter()
            .map(|t| {
                if t == 0 {
                    return Vec::new();
                }
                let bottom = bounds[t].0;
                parts[t]
                    .keys
                    .iter()
                    .enumerate()
                    .filter(|(_, k)| on(k, bottom))
                    .filter_map(|(i, k)| tops[t - 1].get(k).map(|&j| (i as u32, j)))
                    .collect()
            })
            .collect();
        let fresh: Vec<usize> = parts
            .iter()
            .zip(&repeats)
            .map(|(p, r)| p.keys.len() - r.len())
            .collect();
        let offsets: Vec<usize> = fresh
            .iter()
            .scan(0, |acc, &n| {
                let o = *acc;
                *acc += n;
                Some(o)
            })
            .collect();
        // Global ids of the fresh vertices of each slab.
        let mut remaps: Vec<Vec<u32>> = parts
            .par_iter()
            .zip(&repeats)
            .zip(&offsets)
            .map(|((part, rep), &offset)| {
                let mut remap = vec![u32::MAX; part.keys.len()];
                for &(i, _) in rep {
                    remap[i as usize] = u32::MAX - 1;
                }
                let mut next = offset as u32;
                for r in remap.iter_mut() {
                    if *r == u32::MAX {
                        *r = next;
                        next += 1;
                    }
                }
                remap
            })
            .collect();
        for t in 1..parts.len() {
            let (below, here) = remaps.split_at_mut(t);
            for &(i, j) in &repeats[t] {
                here[0][i as usize] = below[t - 1][j as usize];
            }
        }
        let total: usize = fresh.iter().sum();
        let mut positions = vec![[0.0f32; 3]; total];
        let mut normals = vec![[0.0f32; 3]; total];
        let triangle_counts: Vec<usize> = parts.iter().map(|p| p.triangles.len()).collect();
        let mut triangles = vec![[0u32; 3]; triangle_counts.iter().sum()];
        {
            let mut p_rest = positions.as_mut_slice();
            let mut n_rest = normals.as_mut_slice();
            let mut t_rest = triangles.as_mut_slice();
            let mut jobs = Vec::with_capacity(parts.len());
            for (t, part) in parts.iter().enumerate() {
                let (p, pr) = std::mem::take(&mut p_rest).split_at_mut(fresh[t]);
                let (n, nr) = std::mem::take(&mut n_rest).split_at_mut(fresh[t]);
                let (tr, trr) = std::mem::take(&mut t_rest).split_at_mut(triangle_counts[t]);
                p_rest = pr;
                n_rest = nr;
                t_rest = trr;
                jobs.push((part, &remaps[t], offsets[t], p, n, tr));
            }
            jobs.into_par_iter()
                .for_each(|(part, remap, offset, p, n, tr)| {
                    for (i, &g) in remap.iter().enumerate() {
                        let g = g as usize;
                        if g >= offset && g < offset + p.len() {
                            p[g - offset] = part.positions[i];
                            n[g - offset] = part.normals[i];
                        }
                    }
                    for (dst, src) in tr.iter_mut().zip(&part.triangles) {
                        *dst = src.map(|v| remap[v as usize]);
                    }
                });
        }
        // A repeated vertex keeps the normal of the slab below: both are
        // the gradient of the same field at the same point.
        // The joined surface is final: its vertices need no keys any more.
        SurfaceBuilder {
            vertex_of_edge: None,
            keys: Vec::new(),
            positions,
            normals,
            triangles,
            block: None,
            seam: Vec::new(),
        }
    }

    /// The final mesh: clipped to the original box `[0, n_i − 1]`, normals
    /// normalised, positions in world units.
    pub fn finish(self, encoded: &EncodedVolume) -> Mesh {
        self.finish_placed(&encoded.lattice, encoded.spacing, encoded.origin)
    }

    /// [`SurfaceBuilder::finish`] for a volume known by its lattice and
    /// world placement (e.g. a store refined from disk).
    pub fn finish_placed(self, lattice: &Lattice, spacing: [f64; 3], origin: [f64; 3]) -> Mesh {
        let limit = lattice.dims.map(|n| (n - 1) as f32);
        let (mut positions, mut normals, triangles) =
            clip_to_box(self.positions, self.normals, self.triangles, limit);
        // The arithmetic of `EncodedVolume::world`.
        positions
            .par_iter_mut()
            .for_each(|p| *p = [0, 1, 2].map(|i| (origin[i] + spacing[i] * p[i] as f64) as f32));
        normals
            .par_iter_mut()
            .for_each(|n| *n = glam::Vec3::from(*n).normalize_or_zero().into());
        Mesh {
            positions,
            normals,
            colors: None,
            triangles,
        }
    }
}

type Clipped = (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<[u32; 3]>);

/// Clips triangles to `x_i ≤ limit_i` (the lower faces are never crossed:
/// padding only extends the box upward) and drops unreferenced vertices.
/// Triangles sharing a clipped edge share its clip vertex, which is
/// interpolated from the end with the smaller position, so that surfaces
/// clipped apart compute it alike.
pub fn clip_to_box(
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    limit: [f32; 3],
) -> Clipped {
    clip_keyed(positions, normals, None, triangles, limit)
}

/// [`clip_to_box`] carrying each vertex's key along: a clip vertex on a
/// mesh edge between two keyed vertices is keyed by that edge and the clip
/// axis (every surface holding the edge makes it); one inside a triangle
/// (where two clip planes meet it) has none.
pub fn clip_to_box_keyed(
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    mut keys: Vec<Option<VertexKey>>,
    triangles: Vec<[u32; 3]>,
    limit: [f32; 3],
) -> (Clipped, Vec<Option<VertexKey>>) {
    let clipped = clip_keyed(positions, normals, Some(&mut keys), triangles, limit);
    (clipped, keys)
}

fn clip_keyed(
    mut positions: Vec<[f32; 3]>,
    mut normals: Vec<[f32; 3]>,
    mut keys: Option<&mut Vec<Option<VertexKey>>>,
    triangles: Vec<[u32; 3]>,
    limit: [f32; 3],
) -> Clipped {
    // The canonical order of a clipped edge's ends: by position (equal
    // for every surface holding the edge), then by index.
    let before = |positions: &[[f32; 3]], a: u32, b: u32| {
        let (pa, pb) = (positions[a as usize], positions[b as usize]);
        let by_position = (0..3)
            .map(|i| pa[i].total_cmp(&pb[i]))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal);
        by_position.then(a.cmp(&b)).is_lt()
    };
    let outside = |p: &[f32; 3]| (0..3).any(|i| p[i] > limit[i]);
    // Sequential: the adaptive extraction clips its blocks in parallel.
    if !positions.iter().any(outside) {
        return (positions, normals, triangles);
    }
    let mut clip_vertex: HashMap<(u32, u32, u8), u32> = HashMap::new();
    let mut kept = Vec::with_capacity(triangles.len());
    let mut poly: Vec<u32> = Vec::with_capacity(8);
    let mut next: Vec<u32> = Vec::with_capacity(8);
    for t in triangles {
        if !t.iter().any(|&v| outside(&positions[v as usize])) {
            kept.push(t);
            continue;
        }
        poly.clear();
        poly.extend_from_slice(&t);
        for axis in 0..3 {
            let lim = limit[axis];
            if !poly.iter().any(|&v| positions[v as usize][axis] > lim) {
                continue;
            }
            next.clear();
            for k in 0..poly.len() {
                let a = poly[k];
                let b = poly[(k + 1) % poly.len()];
                let a_in = positions[a as usize][axis] <= lim;
                let b_in = positions[b as usize][axis] <= lim;
                if a_in {
                    next.push(a);
                }
                if a_in != b_in {
                    let (lo, hi) = if before(&positions, a, b) {
                        (a, b)
                    } else {
                        (b, a)
                    };
                    let id = *clip_vertex.entry((lo, hi, axis as u8)).or_insert_with(|| {
                        let (pl, ph) = (positions[lo as usize], positions[hi as usize]);
                        let s = (lim - pl[axis]) / (ph[axis] - pl[axis]);
                        let mut p: [f32; 3] = std::array::from_fn(|i| pl[i] + s * (ph[i] - pl[i]));
                        p[axis] = lim;
                        let (nl, nh) = (normals[lo as usize], normals[hi as usize]);
                        let n = std::array::from_fn(|i| nl[i] + s * (nh[i] - nl[i]));
                        positions.push(p);
                        normals.push(n);
                        if let Some(k) = keys.as_deref_mut() {
                            let edge = match (k[lo as usize], k[hi as usize]) {
                                (Some(x), Some(y)) => VertexKey::common_edge(x, y),
                                _ => None,
                            };
                            k.push(edge.map(|(p, q)| VertexKey::Clip(p, q, axis as u8)));
                        }
                        (positions.len() - 1) as u32
                    });
                    next.push(id);
                }
            }
            std::mem::swap(&mut poly, &mut next);
            if poly.len() < 3 {
                break;
            }
        }
        for k in 1..poly.len().saturating_sub(1) {
            kept.push([poly[0], poly[k], poly[k + 1]]);
        }
    }
    compact(positions, normals, keys, kept)
}

/// Drops vertices no triangle uses, keeping the order of the rest (and of
/// their keys, if any).
fn compact(
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    keys: Option<&mut Vec<Option<VertexKey>>>,
    triangles: Vec<[u32; 3]>,
) -> Clipped {
    let mut used = vec![false; positions.len()];
    for t in &triangles {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let mut remap = vec![u32::MAX; positions.len()];
    let mut p2 = Vec::new();
    let mut n2 = Vec::new();
    for (i, &u) in used.iter().enumerate() {
        if u {
            remap[i] = p2.len() as u32;
            p2.push(positions[i]);
            n2.push(normals[i]);
        }
    }
    if let Some(k) = keys {
        let mut w = 0;
        for (i, &u) in used.iter().enumerate() {
            if u {
                k[w] = k[i];
                w += 1;
            }
        }
        k.truncate(w);
    }
    let t2 = triangles
        .into_iter()
        .map(|t| t.map(|v| remap[v as usize]))
        .collect();
    (p2, n2, t2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diamond::{root_tetrahedra, signed_volume6, Point};
    use crate::surface::extraction_blocks::{children, split_of, tet_contains};

    /// Down a bintree, a segment between lattice points of a tetrahedron
    /// lies on its boundary exactly when both ends have a zero barycentric
    /// coordinate in common (the volume with that vertex replaced by the
    /// point is zero).
    #[test]
    fn block_faces_tell_the_segments_on_the_boundary() {
        let lattice = Lattice::new([9, 9, 9], 3).unwrap();
        let mut stack: Vec<(Tet, u32)> = root_tetrahedra(&lattice)
            .into_iter()
            .map(|t| (t, 0))
            .collect();
        let (mut on, mut off) = (0, 0);
        while let Some((t, depth)) = stack.pop() {
            if depth % 3 == 2 {
                let lo = [0, 1, 2].map(|i| t.iter().map(|p| p[i]).min().unwrap());
                let hi = [0, 1, 2].map(|i| t.iter().map(|p| p[i]).max().unwrap());
                let mut points = Vec::new();
                for z in lo[2]..=hi[2] {
                    for y in lo[1]..=hi[1] {
                        for x in lo[0]..=hi[0] {
                            if tet_contains(&t, [x, y, z]) {
                                points.push([x, y, z]);
                            }
                        }
                    }
                }
                let zero = |p: Point| -> [bool; 4] {
                    std::array::from_fn(|k| {
                        let mut u = t;
                        u[k] = p;
                        signed_volume6(&u) == 0
                    })
                };
                let faces = BlockFaces::of(&t);
                for &p in &points {
                    for &q in &points {
                        let (zp, zq) = (zero(p), zero(q));
                        let shared = (0..4).any(|k| zp[k] && zq[k]);
                        assert_eq!(faces.on_boundary(p, q), shared, "{t:?}: {p:?} {q:?}");
                        if shared {
                            on += 1
                        } else {
                            off += 1
                        }
                    }
                }
            }
            if let Some((a, b, m)) = split_of(&t) {
                let (first, second) = children(&t, a, b, m);
                stack.extend([(first, depth + 1), (second, depth + 1)]);
            }
        }
        assert!(on > 1000 && off > 1000, "{on} on, {off} off");
    }
}
