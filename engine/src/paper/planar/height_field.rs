//! Height fields: a 2D sample grid encoded with the bilinear B-spline
//! lifting, shown as adaptive, crack-free triangle meshes of the bintree
//! (`z` = the value each vertex shows), clipped to the original box.

use super::bintree::{vertex_levels, Approximations, NestedErrors, Point2, Selection2, Triangle};
use super::{lifting, pad, PlanarGrid};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use hashbrown::HashMap;

/// An encoded height field and everything its meshes need.
#[derive(Clone, Debug)]
pub struct HeightField {
    /// The padded grid and octave count.
    pub grid: PlanarGrid,
    /// World position of sample `(0, 0)`.
    pub origin: [f64; 2],
    /// World size of one sample step per axis.
    pub spacing: [f64; 2],
    /// `A_ℓ` of every level.
    pub approx: Approximations,
    /// The nested error of every diamond.
    pub errors: NestedErrors,
}

impl HeightField {
    /// Pads `samples` (`dims[0]·dims[1]`, x fastest), encodes them with
    /// `octaves` octaves and prepares the approximations and errors.
    pub fn encode(dims: [usize; 2], samples: &[f64], octaves: u32) -> Result<Self> {
        if samples.len() != dims[0] * dims[1] {
            return Err(Error::invalid(format!(
                "height field of {}x{} needs {} samples, got {}",
                dims[0],
                dims[1],
                dims[0] * dims[1],
                samples.len()
            )));
        }
        let grid = PlanarGrid::new(dims, octaves)?;
        let mut coefficients = pad(&grid, samples);
        lifting::encode(&grid, &mut coefficients);
        let approx = Approximations::from_coefficients(&grid, &coefficients);
        let errors = NestedErrors::new(&approx);
        Ok(HeightField {
            grid,
            origin: [0.0; 2],
            spacing: [1.0; 2],
            approx,
            errors,
        })
    }

    /// The adaptive selection for object-space tolerance `tau` (`tau < 0`
    /// splits everything: the full-resolution grid).
    pub fn select(&self, tau: f64) -> Selection2 {
        Selection2::with_error(&self.errors, tau)
    }

    /// The view-dependent selection (DESIGN §5 on the height field): a
    /// diamond is asked to split when its sphere meets the frustum and its
    /// projected nested error `ρ = λ_px · e / dist(eye, sphere)` exceeds
    /// `tau_px` pixels; splits force their ancestors, so the mesh conforms
    /// whatever the view. The sphere bounds the diamond's square footprint
    /// (centre `v`, half-diagonal `|E2 − E1|/2`; its refinement stays inside
    /// it) times the height field's whole value range, so it is conservative.
    pub fn select_for_view(&self, camera: &crate::camera::Camera, tau_px: f64) -> Selection2 {
        let view = camera.view_params();
        let (lo, hi) = self.approx.value_range();
        let grid = self.grid;
        Selection2::new(&grid, |v| {
            let (centre, radius) = self.diamond_sphere(v, (lo, hi));
            view.sphere_visible(centre, radius)
                && view.projected(self.errors.get(v), centre, radius) > tau_px
        })
    }

    /// The bounding sphere [`Self::select_for_view`] uses for diamond `v`
    /// given the value range `(lo, hi)`, in world units.
    pub fn diamond_sphere(&self, v: Point2, (lo, hi): (f64, f64)) -> (glam::DVec3, f64) {
        let d = super::bintree::Diamond2::new(&self.grid, v).expect("level ≥ 1");
        // The footprint's farthest points are its corners `v ± u` (the split
        // edge's ends) and `v ± ⊥u` (the apexes), `u = (E2 − E1)/2`.
        let (e1, e2) = d.edge;
        let u = [0, 1].map(|i| 0.5 * (f64::from(e2[i]) - f64::from(e1[i])));
        let [sx, sy] = self.spacing;
        let r2 = ((u[0] * sx).powi(2) + (u[1] * sy).powi(2))
            .max((u[1] * sx).powi(2) + (u[0] * sy).powi(2));
        let dz = 0.5 * (hi - lo);
        let centre = glam::DVec3::new(
            self.origin[0] + self.spacing[0] * f64::from(v[0]),
            self.origin[1] + self.spacing[1] * f64::from(v[1]),
            0.5 * (lo + hi),
        );
        (centre, (r2 + dz * dz).sqrt())
    }

    /// The mesh of a selection: vertex `x` at `(world x, world y, A_λ(x))`.
    pub fn mesh(&self, selection: &Selection2) -> Mesh {
        let leaves = selection.leaves();
        let levels = vertex_levels(&self.grid, &leaves);
        let grid = self.grid;
        let value = |p: Point2| self.approx.value(levels[&grid.index(p)], p);
        triangles_to_mesh(&grid, &leaves, value, self.origin, self.spacing)
    }
}

/// One clipped-polygon vertex: index coordinates and height.
#[derive(Clone, Copy, Debug, PartialEq)]
struct ClipPoint {
    x: f64,
    y: f64,
    z: f64,
}

impl ClipPoint {
    fn coord(&self, axis: usize) -> f64 {
        if axis == 0 {
            self.x
        } else {
            self.y
        }
    }
}

/// Keeps the part of a convex polygon with `coord(axis) ≤ limit`. An edge's
/// crossing is computed from its endpoints in a fixed order so that the two
/// triangles sharing the edge produce the same point; the crossing lies
/// exactly on the clip line.
fn clip(poly: &[ClipPoint], limit: f64, axis: usize) -> Vec<ClipPoint> {
    let mut out = Vec::with_capacity(poly.len() + 1);
    for i in 0..poly.len() {
        let p = poly[i];
        let q = poly[(i + 1) % poly.len()];
        let (cp, cq) = (p.coord(axis), q.coord(axis));
        if cp <= limit {
            out.push(p);
        }
        // A crossing strictly between the ends (an end on the line is kept
        // as itself).
        if (cp < limit && cq > limit) || (cp > limit && cq < limit) {
            let (a, b) = if (p.x, p.y) < (q.x, q.y) {
                (p, q)
            } else {
                (q, p)
            };
            let t = (limit - a.coord(axis)) / (b.coord(axis) - a.coord(axis));
            let mut c = ClipPoint {
                x: a.x + t * (b.x - a.x),
                y: a.y + t * (b.y - a.y),
                z: a.z + t * (b.z - a.z),
            };
            if axis == 0 {
                c.x = limit;
            } else {
                c.y = limit;
            }
            out.push(c);
        }
    }
    out
}

/// An indexed mesh of `triangles` (padded index coordinates), clipped to the
/// original box `[0, n_x−1] × [0, n_y−1]`, heights from `value`, vertices
/// shared by position, per-vertex normals from the area-weighted face
/// normals (pointing up, +z).
pub fn triangles_to_mesh(
    grid: &PlanarGrid,
    triangles: &[Triangle],
    value: impl Fn(Point2) -> f64,
    origin: [f64; 2],
    spacing: [f64; 2],
) -> Mesh {
    let [nx, ny] = grid.dims.map(|n| (n - 1) as f64);
    let mut index: HashMap<(u64, u64), u32> = HashMap::new();
    let mut points: Vec<ClipPoint> = Vec::new();
    let mut mesh = Mesh::default();
    let mut id = |c: ClipPoint, points: &mut Vec<ClipPoint>| -> u32 {
        *index
            .entry((c.x.to_bits(), c.y.to_bits()))
            .or_insert_with(|| {
                points.push(c);
                (points.len() - 1) as u32
            })
    };
    for t in triangles {
        let poly: Vec<ClipPoint> = t
            .iter()
            .map(|&p| ClipPoint {
                x: f64::from(p[0]),
                y: f64::from(p[1]),
                z: value(p),
            })
            .collect();
        let poly = if poly.iter().all(|p| p.x <= nx && p.y <= ny) {
            poly
        } else {
            let poly = clip(&poly, nx, 0);
            clip(&poly, ny, 1)
        };
        if poly.len() < 3 {
            continue;
        }
        let ids: Vec<u32> = poly.iter().map(|&c| id(c, &mut points)).collect();
        for k in 1..ids.len() - 1 {
            let tri = [ids[0], ids[k], ids[k + 1]];
            let [a, b, c] = tri.map(|i| points[i as usize]);
            let area2 = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
            if area2 > 0.0 {
                mesh.triangles.push(tri);
            }
        }
    }
    mesh.positions = points
        .iter()
        .map(|c| {
            [
                (origin[0] + spacing[0] * c.x) as f32,
                (origin[1] + spacing[1] * c.y) as f32,
                c.z as f32,
            ]
        })
        .collect();
    mesh.normals = vertex_normals(&mesh);
    mesh
}

/// Area-weighted per-vertex normals of a mesh (`+z` where they vanish: a
/// height field faces up).
pub fn vertex_normals(mesh: &Mesh) -> Vec<[f32; 3]> {
    crate::mesh::area_weighted_normals(&mesh.positions, &mesh.triangles)
        .into_iter()
        .map(|n| if n == [0.0; 3] { [0.0, 0.0, 1.0] } else { n })
        .collect()
}

/// The full-resolution grid mesh of a sample array (`dims`, x fastest): two
/// triangles per cell, the plain surface of the data (Figure 7's panels).
pub fn grid_mesh(dims: [usize; 2], samples: &[f64], origin: [f64; 2], spacing: [f64; 2]) -> Mesh {
    let [nx, ny] = dims;
    let mut mesh = Mesh::default();
    for y in 0..ny {
        for x in 0..nx {
            mesh.positions.push([
                (origin[0] + spacing[0] * x as f64) as f32,
                (origin[1] + spacing[1] * y as f64) as f32,
                samples[x + nx * y] as f32,
            ]);
        }
    }
    for y in 0..ny - 1 {
        for x in 0..nx - 1 {
            let i = (x + nx * y) as u32;
            let (r, u, ru) = (i + 1, i + nx as u32, i + nx as u32 + 1);
            mesh.triangles.push([i, r, ru]);
            mesh.triangles.push([i, ru, u]);
        }
    }
    mesh.normals = vertex_normals(&mesh);
    mesh
}
