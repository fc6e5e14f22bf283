//! A mesh kept on the GPU, updated incrementally.
//!
//! Vertex attributes are interleaved (position, normal, colour: 28 bytes a
//! vertex) and triangles are 12 bytes each. Both live in GPU buffers that
//! only grow; a CPU shadow copy of what the GPU holds lets an update compare
//! the new bytes block by block ([`BLOCK`] bytes) and write only the blocks
//! that differ. Between frames of a flythrough most of the adaptive mesh is
//! unchanged (the engine keeps the surfaces of untouched regions), so most
//! blocks are skipped; the statistics say how many bytes went to the GPU.

use bytemuck::{Pod, Zeroable};
use tetralod::Mesh;

/// Bytes compared as one unit (runs of differing blocks are written with
/// one call). The engine edits its mesh in place, so an orbit step changes a
/// few thousand scattered triangles: small blocks keep the upload near that.
pub const BLOCK: usize = 4 * 1024;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct GpuVertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub color: [u8; 4],
}

pub const VERTEX_ATTRIBUTES: [wgpu::VertexAttribute; 3] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Unorm8x4];

/// Bytes uploaded by the last update, beside what a full upload would be.
#[derive(Clone, Copy, Debug, Default)]
pub struct UploadStats {
    pub bytes_written: usize,
    pub bytes_total: usize,
    /// Whether a buffer had to be reallocated (everything written).
    pub reallocated: bool,
}

/// One growable GPU buffer mirrored by its CPU shadow.
struct ShadowedBuffer {
    usage: wgpu::BufferUsages,
    label: &'static str,
    buffer: Option<wgpu::Buffer>,
    shadow: Vec<u8>,
}

impl ShadowedBuffer {
    fn new(label: &'static str, usage: wgpu::BufferUsages) -> Self {
        ShadowedBuffer {
            usage: usage | wgpu::BufferUsages::COPY_DST,
            label,
            buffer: None,
            shadow: Vec::new(),
        }
    }

    /// Make the GPU hold `bytes`; returns (bytes written, reallocated).
    fn update(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        bytes: &[u8],
    ) -> (usize, bool) {
        let capacity = self.buffer.as_ref().map_or(0, |b| b.size() as usize);
        // wgpu writes must be multiples of 4 bytes; every element here is.
        debug_assert_eq!(bytes.len() % 4, 0);
        if bytes.len() > capacity || self.buffer.is_none() {
            let size = (bytes.len() + bytes.len() / 2).max(BLOCK);
            let size = size.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT as usize);
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: size as u64,
                usage: self.usage,
                mapped_at_creation: false,
            });
            queue.write_buffer(&buffer, 0, bytes);
            self.buffer = Some(buffer);
            self.shadow.clear();
            self.shadow.extend_from_slice(bytes);
            return (bytes.len(), true);
        }
        let buffer = self.buffer.as_ref().expect("allocated above");
        let mut written = 0;
        // The differing run so far, as a byte range.
        let mut run: Option<(usize, usize)> = None;
        let mut flush = |run: &mut Option<(usize, usize)>| {
            if let Some((a, b)) = run.take() {
                queue.write_buffer(buffer, a as u64, &bytes[a..b]);
                written += b - a;
            }
        };
        for (block, new) in bytes.chunks(BLOCK).enumerate() {
            let start = block * BLOCK;
            let end = start + new.len();
            if self.shadow.get(start..end) == Some(new) {
                flush(&mut run);
            } else {
                run = Some((run.map_or(start, |r| r.0), end));
            }
        }
        flush(&mut run);
        self.shadow.truncate(bytes.len());
        let keep = self.shadow.len();
        self.shadow[..keep].copy_from_slice(&bytes[..keep]);
        self.shadow.extend_from_slice(&bytes[keep..]);
        (written, false)
    }

    fn buffer(&self) -> Option<&wgpu::Buffer> {
        self.buffer.as_ref()
    }
}

pub struct GpuMesh {
    vertices: ShadowedBuffer,
    triangles: ShadowedBuffer,
    lines: ShadowedBuffer,
    vertex_scratch: Vec<GpuVertex>,
    line_scratch: Vec<u32>,
    pub vertex_count: u32,
    pub triangle_index_count: u32,
    pub line_index_count: u32,
    pub has_colors: bool,
    /// Bounding box of the positions (for the clip range).
    pub bounds: Option<([f32; 3], [f32; 3])>,
}

impl Default for GpuMesh {
    fn default() -> Self {
        Self::new()
    }
}

impl GpuMesh {
    pub fn new() -> Self {
        GpuMesh {
            vertices: ShadowedBuffer::new("mesh vertices", wgpu::BufferUsages::VERTEX),
            triangles: ShadowedBuffer::new("mesh triangles", wgpu::BufferUsages::INDEX),
            lines: ShadowedBuffer::new("mesh edges", wgpu::BufferUsages::INDEX),
            vertex_scratch: Vec::new(),
            line_scratch: Vec::new(),
            vertex_count: 0,
            triangle_index_count: 0,
            line_index_count: 0,
            has_colors: false,
            bounds: None,
        }
    }

    /// Bring the GPU copy up to date with `mesh`; edges are uploaded only
    /// when `with_edges` (the wireframe overlay) is asked for.
    pub fn update(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        mesh: &Mesh,
        with_edges: bool,
    ) -> UploadStats {
        self.fill_vertices(mesh);
        let mut stats = UploadStats::default();
        let mut add = |(written, realloc): (usize, bool), total: usize| {
            stats.bytes_written += written;
            stats.bytes_total += total;
            stats.reallocated |= realloc;
        };
        let vbytes: &[u8] = bytemuck::cast_slice(&self.vertex_scratch);
        add(self.vertices.update(device, queue, vbytes), vbytes.len());
        let tbytes: &[u8] = bytemuck::cast_slice(&mesh.triangles);
        add(self.triangles.update(device, queue, tbytes), tbytes.len());
        self.vertex_count = mesh.positions.len() as u32;
        self.triangle_index_count = (mesh.triangles.len() * 3) as u32;
        if with_edges {
            self.line_scratch.clear();
            for t in &mesh.triangles {
                self.line_scratch
                    .extend_from_slice(&[t[0], t[1], t[1], t[2], t[2], t[0]]);
            }
            let lbytes: &[u8] = bytemuck::cast_slice(&self.line_scratch);
            add(self.lines.update(device, queue, lbytes), lbytes.len());
            self.line_index_count = self.line_scratch.len() as u32;
        } else {
            self.line_index_count = 0;
        }
        stats
    }

    fn fill_vertices(&mut self, mesh: &Mesh) {
        self.has_colors = mesh.colors.is_some();
        self.vertex_scratch.clear();
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for (i, p) in mesh.positions.iter().enumerate() {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
            let normal = mesh.normals.get(i).copied().unwrap_or([0.0; 3]);
            let color = match &mesh.colors {
                Some(c) => {
                    let c = c[i];
                    let q = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
                    [q(c[0]), q(c[1]), q(c[2]), 255]
                }
                None => [255; 4],
            };
            self.vertex_scratch.push(GpuVertex {
                position: *p,
                normal,
                color,
            });
        }
        self.bounds = (!mesh.positions.is_empty()).then_some((lo, hi));
    }

    pub fn vertex_buffer(&self) -> Option<&wgpu::Buffer> {
        self.vertices.buffer()
    }
    pub fn triangle_buffer(&self) -> Option<&wgpu::Buffer> {
        self.triangles.buffer()
    }
    pub fn line_buffer(&self) -> Option<&wgpu::Buffer> {
        self.lines.buffer()
    }
}
