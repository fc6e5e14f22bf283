//! Indexed triangle meshes: the output of extraction, the input of writers
//! and renderers.

/// An indexed triangle mesh in world units. Triangles are counter-clockwise
/// seen from the side their normal points to; normals point toward lower
/// field values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, world units.
    pub positions: Vec<[f32; 3]>,
    /// One unit normal per position.
    pub normals: Vec<[f32; 3]>,
    /// Optional per-vertex colour, components in `[0, 1]`.
    pub colors: Option<Vec<[f32; 3]>>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
}

pub mod obj;
pub mod ply;
pub mod topology;

use crate::error::{Error, Result};
use std::path::Path;

impl Mesh {
    /// Checks that the arrays agree: one normal per position (or no normals
    /// at all), one colour per position when colours are present, and every
    /// triangle index names an existing vertex.
    pub fn validate(&self) -> Result<()> {
        match self.inconsistency() {
            None => Ok(()),
            Some(problem) => Err(Error::invalid(problem)),
        }
    }

    /// What `validate` complains about, as a message; `None` when consistent.
    pub(crate) fn inconsistency(&self) -> Option<String> {
        let n = self.positions.len();
        if !self.normals.is_empty() && self.normals.len() != n {
            return Some(format!(
                "mesh has {} normals for {} positions",
                self.normals.len(),
                n
            ));
        }
        if let Some(colors) = &self.colors {
            if colors.len() != n {
                return Some(format!(
                    "mesh has {} colours for {} positions",
                    colors.len(),
                    n
                ));
            }
        }
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&i) = tri.iter().find(|&&i| i as usize >= n) {
                return Some(format!(
                    "triangle {t} refers to vertex {i} but the mesh has {n} vertices"
                ));
            }
        }
        None
    }
}

/// Writes `mesh` to `path` in the format its extension names: `.obj`
/// (Wavefront OBJ, text) or `.ply` (binary little-endian PLY); the extension
/// is matched without regard to case. The file is replaced atomically.
pub fn write_mesh(path: &Path, mesh: &Mesh) -> Result<()> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("obj") => obj::write_obj(path, mesh),
        Some("ply") => ply::write_ply(path, mesh),
        _ => Err(Error::invalid(format!(
            "{}: unsupported mesh file extension (supported: .obj, .ply)",
            path.display()
        ))),
    }
}

/// Unit vertex normals as the area-weighted sum of the (counter-clockwise)
/// face normals around each vertex; zero where the sum is zero.
pub fn area_weighted_normals(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut sum = vec![[0f64; 3]; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize].map(f64::from));
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        for &i in t {
            for k in 0..3 {
                sum[i as usize][k] += n[k];
            }
        }
    }
    sum.iter()
        .map(|s| {
            let len = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
            if len > 0.0 {
                s.map(|x| (x / len) as f32)
            } else {
                [0.0; 3]
            }
        })
        .collect()
}
