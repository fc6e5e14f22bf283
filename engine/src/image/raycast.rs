//! A CPU ray caster over a [`Mesh`]: the renderer for machines without a
//! GPU, picking, and the measuring instrument of [`crate::image::screen_error`].
//!
//! # Camera model
//!
//! The pinhole of [`Camera::view_matrix`] · [`Camera::projection_matrix`]
//! (what a GPU perspective projection produces): pixel `(i, j)` (column `i`
//! from the left, row `j` from the top) has its centre at
//! `NDC x = 2(i + ½)/w − 1`, `y = 1 − 2(j + ½)/h`, and its primary ray leaves
//! the eye along `fwd + x·tan(fovy/2)·aspect·right + y·tan(fovy/2)·up`.
//! [`Pinhole::project`] is the inverse map; tests check both against the
//! camera's matrices.
//!
//! # Intersection
//!
//! Triangles sit in an obvhs binary BVH (PLOC-built), used both for rays
//! and for the closest-point queries of [`Scene::nearest`]. obvhs also
//! offers a compressed 8-wide BVH; converting to it cost more than it saved
//! for a mesh rebuilt every frame (MNI, 0.9 M triangles at 1920×1080: 0.38 s
//! to convert, tracing 0.49 → 0.40 s on the fitted view, 1.55 → 1.20 s
//! close up). Its traversal also misses rays whose direction has a `-0.0`
//! component (it takes the octant from sign bits), so directions are built
//! with `+0.0` in place of `-0.0` ([`positive_zero`]) all the same, keeping
//! a switch to it safe; `tests/raycast.rs` checks axis-aligned rays.
//! The ray–triangle test is Möller–Trumbore with barycentric bounds widened
//! by [`EDGE_SLACK`], so a ray through a shared edge is never lost between
//! two triangles (a closest-hit caster does not mind hitting both).

use crate::camera::Camera;
use crate::image::shading::{shade, to_rgba8, BACKGROUND};
use crate::image::RgbaImage;
use crate::mesh::Mesh;
use glam::{DVec3, Vec3};
use obvhs::bvh2::Bvh2;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use rayon::prelude::*;

/// How far outside `[0, 1]` a barycentric coordinate may be and still
/// count as a hit: a relative widening of every triangle by 1e-5, far below
/// a pixel, that closes the f32 rounding gaps along shared edges.
pub const EDGE_SLACK: f32 = 1e-5;

/// The world-space rays of a camera, precomputed.
#[derive(Clone, Copy, Debug)]
pub struct Pinhole {
    /// The eye, where every primary ray starts.
    pub eye: [f64; 3],
    /// Unit view direction (the basis `forward, right, up` is right-handed).
    pub forward: [f64; 3],
    /// Unit vector to the right of the image.
    pub right: [f64; 3],
    /// Unit vector up the image.
    pub up: [f64; 3],
    /// `tan(fovy/2)·aspect`.
    pub tan_x: f64,
    /// `tan(fovy/2)`.
    pub tan_y: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Pinhole {
    /// The rays of `camera` (its pose, field of view and image size).
    pub fn new(camera: &Camera) -> Pinhole {
        let eye = camera.eye;
        let f = normalize(DVec3::from(camera.target) - DVec3::from(eye));
        let r = normalize(f.cross(camera.up.into()));
        let u = r.cross(f);
        let tan_y = (camera.fovy_deg.to_radians() / 2.0).tan();
        Pinhole {
            eye,
            forward: f.to_array(),
            right: r.to_array(),
            up: u.to_array(),
            tan_x: tan_y * camera.aspect(),
            tan_y,
            width: camera.width,
            height: camera.height,
        }
    }

    /// `λ_px`: pixels per unit of length at unit distance along the view
    /// axis (the same as [`crate::camera::ViewParams::lambda_px`]).
    pub fn lambda_px(&self) -> f64 {
        self.height as f64 / (2.0 * self.tan_y)
    }

    /// The unit direction of the ray through image point `(px, py)` in
    /// pixels from the top-left corner (pixel `(i, j)`'s centre is
    /// `(i + ½, j + ½)`), with `-0.0` components replaced by `+0.0`.
    pub fn direction(&self, px: f64, py: f64) -> [f64; 3] {
        let x = 2.0 * px / self.width as f64 - 1.0;
        let y = 1.0 - 2.0 * py / self.height as f64;
        let d: [f64; 3] = std::array::from_fn(|k| {
            self.forward[k] + x * self.tan_x * self.right[k] + y * self.tan_y * self.up[k]
        });
        normalize(d.into()).to_array().map(positive_zero)
    }

    /// Depth of `p` along the view axis (negative behind the eye).
    pub fn depth(&self, p: [f64; 3]) -> f64 {
        (DVec3::from(p) - DVec3::from(self.eye)).dot(self.forward.into())
    }

    /// Image position `(px, py)` (pixels from the top-left corner) of `p`,
    /// `None` when `p` is not in front of the eye.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let v = DVec3::from(p) - DVec3::from(self.eye);
        let z = v.dot(self.forward.into());
        if z <= 0.0 {
            return None;
        }
        let x = v.dot(self.right.into()) / (z * self.tan_x);
        let y = v.dot(self.up.into()) / (z * self.tan_y);
        Some([
            (x + 1.0) / 2.0 * self.width as f64,
            (1.0 - y) / 2.0 * self.height as f64,
        ])
    }
}

/// `-0.0` becomes `+0.0`, everything else is unchanged (IEEE: `-0 + 0 = +0`).
pub fn positive_zero(c: f64) -> f64 {
    c + 0.0
}

/// The nearest intersection of a ray with a mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance from the ray origin (the direction is a unit vector).
    pub t: f32,
    /// Index of the triangle in the mesh.
    pub triangle: u32,
    /// Barycentric weights of the triangle's second and third vertices
    /// (the first has `1 − u − v`).
    pub barycentric: [f32; 2],
    /// The hit point, `origin + t·dir`.
    pub point: [f32; 3],
    /// The vertex normals interpolated and normalised (the geometric
    /// normal where the mesh has none), not flipped toward the ray.
    pub normal: [f32; 3],
}

/// A mesh prepared for ray casting.
pub struct Scene {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    /// `None` for a mesh without triangles.
    bvh: Option<Bvh2>,
}

impl Scene {
    /// Builds the BVHs (in parallel) over the mesh's triangles.
    pub fn new(mesh: &Mesh) -> Scene {
        let prims: Vec<Triangle> = mesh
            .triangles
            .par_iter()
            .map(|t| {
                let p = |k: usize| mesh.positions[t[k] as usize].into();
                Triangle {
                    v0: p(0),
                    v1: p(1),
                    v2: p(2),
                }
            })
            .collect();
        let bvh = (!prims.is_empty()).then(|| {
            // PLOC as in obvhs' `build_bvh2_from_tris`, without its
            // debug-build validation pass; the quickest settings and no
            // reinsertion or leaf collapsing: a new BVH per frame, and on the
            // MNI surface more optimisation cost more build time than it
            // saved in tracing.
            obvhs::ploc::PlocBuilder::with_capacity(prims.len()).build(
                obvhs::ploc::PlocSearchDistance::Minimum,
                &prims,
                (0..prims.len() as u32).collect(),
                obvhs::ploc::SortPrecision::U64,
                1,
            )
        });
        Scene {
            positions: mesh.positions.clone(),
            normals: mesh.normals.clone(),
            triangles: mesh.triangles.clone(),
            bvh,
        }
    }

    /// The number of triangles in the scene.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    fn vertices(&self, tri: usize) -> [[f32; 3]; 3] {
        self.triangles[tri].map(|i| self.positions[i as usize])
    }

    /// The nearest hit of the ray `origin + t·dir`, `t > 0` (`dir` a unit
    /// vector; `-0.0` components are replaced by `+0.0` here too).
    pub fn intersect(&self, origin: [f32; 3], dir: [f32; 3]) -> Option<Hit> {
        let bvh = self.bvh.as_ref()?;
        let dir = dir.map(|c| c + 0.0);
        let ray = Ray::new_inf(origin.into(), dir.into());
        let mut hit = RayHit::none();
        let found = bvh.ray_traverse(ray, &mut hit, |r, id| {
            let tri = bvh.primitive_indices[id] as usize;
            match intersect_triangle(origin, dir, self.vertices(tri)) {
                Some((t, _, _)) if t < r.tmax => t,
                _ => f32::INFINITY,
            }
        });
        if !found {
            return None;
        }
        let tri = bvh.primitive_indices[hit.primitive_id as usize] as usize;
        let v = self.vertices(tri);
        let (t, u, w) = intersect_triangle(origin, dir, v)?;
        let point = std::array::from_fn(|k| origin[k] + t * dir[k]);
        Some(Hit {
            t,
            triangle: tri as u32,
            barycentric: [u, w],
            point,
            normal: self.normal_at(tri, u, w),
        })
    }

    /// The interpolated vertex normal at barycentric `(u, v)` of `tri`.
    fn normal_at(&self, tri: usize, u: f32, v: f32) -> [f32; 3] {
        let t = self.triangles[tri];
        let interpolated = (!self.normals.is_empty()).then(|| {
            let n = t.map(|i| self.normals[i as usize]);
            let w = [1.0 - u - v, u, v];
            normalize32(std::array::from_fn(|k| {
                w[0] * n[0][k] + w[1] * n[1][k] + w[2] * n[2][k]
            }))
        });
        match interpolated {
            Some(n) if n != [0.0; 3] => n,
            _ => {
                let p = self.vertices(tri).map(Vec3::from);
                normalize32((p[1] - p[0]).cross(p[2] - p[0]).to_array())
            }
        }
    }

    /// One primary ray per pixel through its centre: `width·height` hits,
    /// row 0 (the top) first, rows in parallel.
    pub fn cast(&self, camera: &Camera) -> Vec<Option<Hit>> {
        let pin = Pinhole::new(camera);
        let w = camera.width as usize;
        let eye = pin.eye.map(|c| c as f32);
        let mut out = vec![None; w * camera.height as usize];
        out.par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(j, row)| {
                for (i, slot) in row.iter_mut().enumerate() {
                    let d = pin.direction(i as f64 + 0.5, j as f64 + 0.5);
                    *slot = self.intersect(eye, d.map(|c| c as f32));
                }
            });
        out
    }

    /// The shaded image of the mesh seen by `camera` ([`crate::image::shading`]).
    pub fn render(&self, camera: &Camera) -> RgbaImage {
        let pin = Pinhole::new(camera);
        let (w, h) = (camera.width, camera.height);
        let eye = pin.eye.map(|c| c as f32);
        let mut image = RgbaImage::filled(w, h, to_rgba8(BACKGROUND));
        if w == 0 || h == 0 {
            return image;
        }
        image
            .pixels
            .par_chunks_mut(4 * w as usize)
            .enumerate()
            .for_each(|(j, row)| {
                for (i, px) in row.chunks_exact_mut(4).enumerate() {
                    let d = pin.direction(i as f64 + 0.5, j as f64 + 0.5);
                    let d = d.map(|c| c as f32);
                    if let Some(hit) = self.intersect(eye, d) {
                        px.copy_from_slice(&to_rgba8(shade(hit.normal, d.map(|c| -c))));
                    }
                }
            });
        image
    }

    /// The surface point under image position `(px, py)` (pixels from the
    /// top-left corner; `(i + ½, j + ½)` is pixel `(i, j)`'s centre).
    pub fn pick(&self, camera: &Camera, px: f64, py: f64) -> Option<Hit> {
        let pin = Pinhole::new(camera);
        let d = pin.direction(px, py).map(|c| c as f32);
        self.intersect(pin.eye.map(|c| c as f32), d)
    }

    /// The point of the mesh nearest to `p` and its distance, searching
    /// only closer than `max_distance` (`None` when nothing is).
    pub fn nearest(&self, p: [f32; 3], max_distance: f32) -> Option<([f32; 3], f32)> {
        let bvh = self.bvh.as_ref()?;
        let p64 = DVec3::from(p.map(|c| c as f64));
        let mut best: Option<(DVec3, f64)> = None;
        let mut best_d2 = (max_distance as f64).powi(2);
        let nodes = &bvh.nodes;
        let box_d2 = |n: usize| -> f64 {
            let a = nodes[n].aabb();
            let (lo, hi): ([f32; 3], [f32; 3]) = (a.min.into(), a.max.into());
            (0..3)
                .map(|k| {
                    let d = (lo[k] as f64 - p64[k]).max(p64[k] - hi[k] as f64).max(0.0);
                    d * d
                })
                .sum()
        };
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            if box_d2(n) >= best_d2 {
                continue;
            }
            let node = &nodes[n];
            if node.is_leaf() {
                for s in node.first_index..node.first_index + node.prim_count {
                    let tri = bvh.primitive_indices[s as usize] as usize;
                    let q = closest_point_on_triangle(p64, self.vertices(tri));
                    let d2 = q.distance_squared(p64);
                    if d2 < best_d2 {
                        best_d2 = d2;
                        best = Some((q, d2));
                    }
                }
            } else {
                let (a, b) = (node.first_index as usize, node.first_index as usize + 1);
                // Visit the nearer child first (pushed last).
                if box_d2(a) <= box_d2(b) {
                    stack.extend([b, a]);
                } else {
                    stack.extend([a, b]);
                }
            }
        }
        best.map(|(q, d2)| (q.to_array().map(|c| c as f32), d2.sqrt() as f32))
    }
}

/// Renders `mesh` as `camera` sees it (building the BVH first).
pub fn render(mesh: &Mesh, camera: &Camera) -> RgbaImage {
    Scene::new(mesh).render(camera)
}

/// The surface point of `mesh` under image position `(px, py)` (see
/// [`Scene::pick`]); builds a BVH, so keep a [`Scene`] for repeated picks.
pub fn pick(mesh: &Mesh, camera: &Camera, px: f64, py: f64) -> Option<[f32; 3]> {
    Scene::new(mesh).pick(camera, px, py).map(|h| h.point)
}

/// Möller–Trumbore: `(t, u, v)` of the ray's hit with the triangle, `t > 0`,
/// barycentrics allowed [`EDGE_SLACK`] outside the triangle.
fn intersect_triangle(o: [f32; 3], d: [f32; 3], v: [[f32; 3]; 3]) -> Option<(f32, f32, f32)> {
    let (o, d) = (Vec3::from(o), Vec3::from(d));
    let [v0, v1, v2] = v.map(Vec3::from);
    let e1 = v1 - v0;
    let e2 = v2 - v0;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - v0;
    let u = s.dot(p) * inv;
    if !(-EDGE_SLACK..=1.0 + EDGE_SLACK).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let w = d.dot(q) * inv;
    if w < -EDGE_SLACK || u + w > 1.0 + EDGE_SLACK {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > 0.0 && t.is_finite()).then_some((t, u, w))
}

/// The point of triangle `v` nearest to `p` (Ericson, Real-Time Collision
/// Detection §5.1.5: which Voronoi region of the triangle holds `p`).
fn closest_point_on_triangle(p: DVec3, v: [[f32; 3]; 3]) -> DVec3 {
    let [a, b, c] = v.map(|x| DVec3::from(x.map(|c| c as f64)));
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let t = d1 / (d1 - d3);
        return a + ab * t;
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let t = d2 / (d2 - d6);
        return a + ac * t;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + (c - b) * t;
    }
    let denom = va + vb + vc;
    if denom == 0.0 {
        // Degenerate (zero-area) triangle not caught above: its vertices
        // are collinear; the nearest vertex is within the segment error.
        return [a, b, c]
            .into_iter()
            .min_by(|x, y| x.distance_squared(p).total_cmp(&y.distance_squared(p)))
            .expect("three vertices");
    }
    let s = vb / denom;
    let t = vc / denom;
    a + ab * s + ac * t
}

/// `a / |a|` (no check: the camera's vectors are non-zero).
fn normalize(a: DVec3) -> DVec3 {
    a / a.dot(a).sqrt()
}

/// `a / |a|`, or zero where `a` has no finite non-zero length.
fn normalize32(a: [f32; 3]) -> [f32; 3] {
    let a = Vec3::from(a);
    let l = a.dot(a).sqrt();
    if l > 0.0 && l.is_finite() {
        (a / l).to_array()
    } else {
        [0.0; 3]
    }
}

#[cfg(test)]
mod tests {
    use glam::{DVec3, Vec3};

    /// glam's `dot` and `cross` are the written-out formulas, operation for
    /// operation (no fused multiply-add, left-to-right sums), so the ray
    /// caster's numbers do not depend on which one computes them.
    #[test]
    fn glam_dot_and_cross_are_the_written_out_formulas() {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 200.0 - 100.0
        };
        for _ in 0..10_000 {
            let a: [f64; 3] = std::array::from_fn(|_| next());
            let b: [f64; 3] = std::array::from_fn(|_| next());
            let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
            let cross = [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ];
            let (ga, gb) = (DVec3::from(a), DVec3::from(b));
            assert_eq!(ga.dot(gb).to_bits(), dot.to_bits());
            assert_eq!(
                ga.cross(gb).to_array().map(f64::to_bits),
                cross.map(f64::to_bits)
            );
            let (a, b) = (a.map(|c| c as f32), b.map(|c| c as f32));
            let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
            let cross = [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ];
            let (ga, gb) = (Vec3::from(a), Vec3::from(b));
            assert_eq!(ga.dot(gb).to_bits(), dot.to_bits());
            assert_eq!(
                ga.cross(gb).to_array().map(f32::to_bits),
                cross.map(f32::to_bits)
            );
        }
    }
}
