//! Pipelines and the draw of one frame: the shaded surface, then the
//! optional wireframe overlay, into an MSAA colour target with depth.

use crate::context::GpuContext;
use crate::gpu_mesh::{GpuMesh, GpuVertex, UploadStats, VERTEX_ATTRIBUTES};
use crate::shader::MESH_WGSL;
use bytemuck::{Pod, Zeroable};
use glam::{DVec3, Mat4};
use tetralod::camera::Camera;
use tetralod::Mesh;

pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The shading constants (see `tetralod::image::shading`; both renderers use them).
#[derive(Clone, Copy, Debug)]
pub struct Shading {
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
    pub base_color: [f32; 3],
    pub background: [f32; 3],
    pub wire_color: [f32; 3],
}

impl Default for Shading {
    /// The constants of `tetralod::image::shading`, which the CPU ray caster uses.
    fn default() -> Self {
        use tetralod::image::shading as s;
        Shading {
            ambient: s::AMBIENT,
            diffuse: s::DIFFUSE,
            specular: s::SPECULAR,
            shininess: s::SHININESS,
            base_color: s::BASE_COLOR,
            background: s::BACKGROUND,
            // Blue edges: distinct from the bone surface and from the background.
            wire_color: [0.15, 0.25, 0.55],
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
pub struct RenderOptions {
    pub wireframe: bool,
    pub shading: Shading,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SceneUniform {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    terms: [f32; 4],
    base_color: [f32; 4],
    wire_color: [f32; 4],
    flags: [f32; 4],
}

pub struct MeshRenderer {
    surface_pipeline: wgpu::RenderPipeline,
    wire_pipeline: wgpu::RenderPipeline,
    uniform: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    pub mesh: GpuMesh,
    pub format: wgpu::TextureFormat,
    pub sample_count: u32,
}

impl MeshRenderer {
    pub fn new(ctx: &GpuContext, format: wgpu::TextureFormat, sample_count: u32) -> MeshRenderer {
        let device = &ctx.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("tetralod mesh shader"),
            source: wgpu::ShaderSource::Wgsl(MESH_WGSL.into()),
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("scene"),
            size: std::mem::size_of::<SceneUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mesh"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let vertex_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<GpuVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &VERTEX_ATTRIBUTES,
        })];
        let pipeline = |label, vs, fs, topology, bias: wgpu::DepthBiasState| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: &vertex_layout,
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    // Two-sided: marching tetrahedra orients triangles
                    // toward lower values, both sides can face the camera.
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias,
                }),
                multisample: wgpu::MultisampleState {
                    count: sample_count,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        // The surface is pushed back a little so the overlay's lines, drawn
        // at the same depth, win the depth test.
        let surface_pipeline = pipeline(
            "surface",
            "vs_surface",
            "fs_surface",
            wgpu::PrimitiveTopology::TriangleList,
            wgpu::DepthBiasState {
                constant: 2,
                slope_scale: 1.0,
                clamp: 0.0,
            },
        );
        let wire_pipeline = pipeline(
            "wireframe",
            "vs_wire",
            "fs_wire",
            wgpu::PrimitiveTopology::LineList,
            Default::default(),
        );
        MeshRenderer {
            surface_pipeline,
            wire_pipeline,
            uniform,
            bind_group,
            mesh: GpuMesh::new(),
            format,
            sample_count,
        }
    }

    /// Upload what changed in `mesh` since the last call.
    pub fn upload(
        &mut self,
        ctx: &GpuContext,
        mesh: &Mesh,
        options: &RenderOptions,
    ) -> UploadStats {
        self.mesh
            .update(&ctx.device, &ctx.queue, mesh, options.wireframe)
    }

    /// Write the camera and shading for the next draw.
    pub fn set_camera(&self, ctx: &GpuContext, camera: &Camera, options: &RenderOptions) {
        let (near, far) = clip_range(camera, self.mesh.bounds);
        let proj = camera.projection_matrix(near, far);
        let view_proj = (proj * camera.view_matrix()).as_mat4();
        let s = options.shading;
        let uniform = SceneUniform {
            view_proj: Mat4::to_cols_array_2d(&view_proj),
            eye: [
                camera.eye[0] as f32,
                camera.eye[1] as f32,
                camera.eye[2] as f32,
                1.0,
            ],
            terms: [s.ambient, s.diffuse, s.specular, s.shininess],
            base_color: [s.base_color[0], s.base_color[1], s.base_color[2], 1.0],
            wire_color: [s.wire_color[0], s.wire_color[1], s.wire_color[2], 1.0],
            flags: [self.mesh.has_colors as u32 as f32, 0.0, 0.0, 0.0],
        };
        ctx.queue
            .write_buffer(&self.uniform, 0, bytemuck::bytes_of(&uniform));
    }

    /// Record the frame's pass: clear to the background, draw the surface
    /// and, if asked, its edges. `resolve` is the single-sample target when
    /// `color` is multisampled.
    pub fn encode_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        color: &wgpu::TextureView,
        resolve: Option<&wgpu::TextureView>,
        depth: &wgpu::TextureView,
        options: &RenderOptions,
    ) {
        let bg = options.shading.background;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("mesh"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: color,
                depth_slice: None,
                resolve_target: resolve,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: bg[0] as f64,
                        g: bg[1] as f64,
                        b: bg[2] as f64,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        let (Some(vertices), Some(triangles)) =
            (self.mesh.vertex_buffer(), self.mesh.triangle_buffer())
        else {
            return;
        };
        if self.mesh.triangle_index_count == 0 {
            return;
        }
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_vertex_buffer(0, vertices.slice(..));
        pass.set_pipeline(&self.surface_pipeline);
        pass.set_index_buffer(triangles.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..self.mesh.triangle_index_count, 0, 0..1);
        if options.wireframe && self.mesh.line_index_count > 0 {
            if let Some(lines) = self.mesh.line_buffer() {
                pass.set_pipeline(&self.wire_pipeline);
                pass.set_index_buffer(lines.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..self.mesh.line_index_count, 0, 0..1);
            }
        }
    }
}

/// Near and far planes that hold the mesh's bounding sphere, with the near
/// plane kept off zero so depth precision survives an eye inside the box.
pub fn clip_range(camera: &Camera, bounds: Option<([f32; 3], [f32; 3])>) -> (f64, f64) {
    let eye = DVec3::from(camera.eye);
    let Some((lo, hi)) = bounds else {
        return (0.01, 100.0);
    };
    let lo = DVec3::from(lo.map(f64::from));
    let hi = DVec3::from(hi.map(f64::from));
    let centre = (lo + hi) / 2.0;
    let radius = ((hi - lo).length() / 2.0).max(1e-6);
    let dist = (centre - eye).length();
    let far = (dist + radius) * 1.01;
    let near = (dist - radius).max(far * 1e-4);
    (near, far)
}
