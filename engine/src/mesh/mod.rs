//! Indexed triangle meshes: the output of extraction, the input of writers
//! and renderers.

/// An indexed triangle mesh in world units. Triangles are counter-clockwise
/// seen from the side their normal points to; normals point toward lower
/// field values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<[f32; 3]>,
    /// One unit normal per position.
    pub normals: Vec<[f32; 3]>,
    /// Optional per-vertex colour, components in `[0, 1]`.
    pub colors: Option<Vec<[f32; 3]>>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
}
