//! Mesh verification: edge topology, open edges away from a clipping box,
//! duplicated vertices, orientation, and an order-independent canonical form
//! for comparing two meshes.
//!
//! Functions that look at positions or normals panic if a triangle refers to
//! a vertex that does not exist (see [`Mesh::validate`]).

use super::Mesh;
use hashbrown::{HashMap, HashSet};

/// How the undirected edges of a mesh are used. Every edge with distinct
/// ends falls in at most one of the three edge classes; an edge used by
/// exactly two triangles in opposite directions (the healthy case) is in
/// none. A closed, consistently oriented 2-manifold has all four counts zero.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EdgeReport {
    /// Edges used by exactly one triangle.
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub nonmanifold_edges: usize,
    /// Edges used by exactly two triangles that both traverse it in the same
    /// direction (their orientations disagree).
    pub inconsistent_edges: usize,
    /// Triangles with a repeated vertex index; their edges are not counted.
    pub degenerate_triangles: usize,
}

impl EdgeReport {
    /// True when the mesh is a closed, consistently oriented 2-manifold
    /// without degenerate triangles.
    pub fn is_watertight(&self) -> bool {
        *self == EdgeReport::default()
    }
}

/// Uses of one undirected edge `(lo, hi)`, `lo < hi`: how many triangles
/// traverse it from `lo` to `hi`, and how many from `hi` to `lo`.
#[derive(Clone, Copy, Default)]
struct Uses {
    forward: u32,
    backward: u32,
}

impl Uses {
    fn total(self) -> u32 {
        self.forward + self.backward
    }
}

fn edge_key(lo: u32, hi: u32) -> u64 {
    (u64::from(lo) << 32) | u64::from(hi)
}

fn edge_ends(key: u64) -> (u32, u32) {
    ((key >> 32) as u32, key as u32)
}

fn is_degenerate(t: &[u32; 3]) -> bool {
    t[0] == t[1] || t[1] == t[2] || t[2] == t[0]
}

/// The uses of every edge of the non-degenerate triangles.
fn edge_uses(mesh: &Mesh) -> HashMap<u64, Uses> {
    // A closed mesh has 3T/2 edges; an open one at most 3T.
    let mut map: HashMap<u64, Uses> = HashMap::with_capacity(mesh.triangles.len() * 3 / 2 + 16);
    for t in &mesh.triangles {
        if is_degenerate(t) {
            continue;
        }
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let uses = map.entry(edge_key(a.min(b), a.max(b))).or_default();
            if a < b {
                uses.forward += 1;
            } else {
                uses.backward += 1;
            }
        }
    }
    map
}

/// Classifies the edges of `mesh` (linear time in the number of triangles).
pub fn edge_report(mesh: &Mesh) -> EdgeReport {
    let mut report = EdgeReport {
        degenerate_triangles: mesh.triangles.iter().filter(|t| is_degenerate(t)).count(),
        ..EdgeReport::default()
    };
    for uses in edge_uses(mesh).values() {
        match uses.total() {
            1 => report.boundary_edges += 1,
            2 if uses.forward != 1 => report.inconsistent_edges += 1,
            2 => {}
            _ => report.nonmanifold_edges += 1,
        }
    }
    report
}

/// The number of boundary edges (used by one triangle) whose two ends do not
/// both lie on the same face plane of the box `[lo, hi]` (within `tol`). A
/// mesh clipped to the box may be open only along the box's faces; a mesh
/// that is watertight away from the box gives 0.
pub fn boundary_edges_off_box(mesh: &Mesh, lo: [f32; 3], hi: [f32; 3], tol: f32) -> usize {
    let on_same_face = |p: [f32; 3], q: [f32; 3]| {
        (0..3).any(|k| {
            let near = |x: f32, plane: f32| (x - plane).abs() <= tol;
            (near(p[k], lo[k]) && near(q[k], lo[k])) || (near(p[k], hi[k]) && near(q[k], hi[k]))
        })
    };
    edge_uses(mesh)
        .iter()
        .filter(|(_, uses)| uses.total() == 1)
        .filter(|(&key, _)| {
            let (a, b) = edge_ends(key);
            !on_same_face(mesh.positions[a as usize], mesh.positions[b as usize])
        })
        .count()
}

/// The number of vertices whose position equals (exactly, as numbers; so
/// `-0.0 == 0.0`) that of an earlier vertex. Positions with a NaN component
/// equal nothing. An indexed mesh should give 0.
pub fn duplicate_positions(mesh: &Mesh) -> usize {
    // Keyed as (u64, u32): hashing a `[u32; 3]` goes through the slice path
    // and is several times slower.
    let mut seen: HashSet<(u64, u32)> = HashSet::with_capacity(mesh.positions.len());
    mesh.positions
        .iter()
        .filter(|p| p.iter().all(|c| !c.is_nan()))
        .filter(|p| {
            // Adding +0.0 turns -0.0 into +0.0 and changes nothing else.
            let [x, y, z] = p.map(|c| (c + 0.0).to_bits());
            !seen.insert(((u64::from(x) << 32) | u64::from(y), z))
        })
        .count()
}

/// Each triangle as its three positions quantised to integers
/// (`round(p / quantum)`), rotated (orientation kept) so that the smallest
/// corner comes first, and the list sorted. Two meshes with the same surface
/// up to vertex order, triangle order and the starting corner of each
/// triangle give equal lists; flipping a triangle changes the list.
///
/// Panics unless `quantum > 0`.
pub fn canonical_triangles(mesh: &Mesh, quantum: f32) -> Vec<[[i64; 3]; 3]> {
    assert!(
        quantum > 0.0,
        "canonical_triangles: quantum must be positive"
    );
    let q = f64::from(quantum);
    let quantise = |i: u32| mesh.positions[i as usize].map(|c| (f64::from(c) / q).round() as i64);
    let mut out: Vec<[[i64; 3]; 3]> = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(quantise);
            [[a, b, c], [b, c, a], [c, a, b]].into_iter().min().unwrap()
        })
        .collect();
    out.sort_unstable();
    out
}

/// A triangle corner's position and normal bits.
pub type CornerBits = ([u32; 3], [u32; 3]);

/// Each triangle as the exact bits of its corners' positions and normals,
/// rotated (orientation kept) so that the smallest corner comes first, and
/// the list sorted: equal for two meshes with the very same surface whatever
/// the order of their vertex and triangle arrays (and unused vertices).
pub fn exact_surface(mesh: &Mesh) -> Vec<[CornerBits; 3]> {
    let corner = |v: u32| {
        let i = v as usize;
        (
            mesh.positions[i].map(f32::to_bits),
            mesh.normals[i].map(f32::to_bits),
        )
    };
    let mut out: Vec<[CornerBits; 3]> = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(corner);
            [[a, b, c], [b, c, a], [c, a, b]].into_iter().min().unwrap()
        })
        .collect();
    out.sort_unstable();
    out
}

/// The fraction of triangles whose geometric normal (counter-clockwise
/// corners) has a positive dot product with the mean of their three vertex
/// normals. Zero-area triangles never agree. An empty mesh gives 1.
///
/// Panics if the mesh has fewer normals than a triangle needs.
pub fn orientation_agrees_with_normals(mesh: &Mesh) -> f64 {
    if mesh.triangles.is_empty() {
        return 1.0;
    }
    let agreeing = mesh
        .triangles
        .iter()
        .filter(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize].map(f64::from));
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let geometric = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let mut mean = [0f64; 3];
            for &i in *t {
                let n = mesh.normals[i as usize];
                for k in 0..3 {
                    mean[k] += f64::from(n[k]);
                }
            }
            let dot: f64 = (0..3).map(|k| geometric[k] * mean[k]).sum();
            dot > 0.0
        })
        .count();
    agreeing as f64 / mesh.triangles.len() as f64
}
