//! Offscreen rendering: an MSAA colour target resolved into an RGBA8
//! texture, copied to a buffer and read back as rows top to bottom.

use crate::context::{GpuContext, RenderError};
use crate::gpu_mesh::UploadStats;
use crate::mesh_renderer::{MeshRenderer, RenderOptions, DEPTH_FORMAT};
use tetralod::camera::Camera;
use tetralod::Mesh;

/// Linear RGBA8 (no sRGB conversion): the shaded values are written as they
/// are, like the CPU ray caster writes them, so the two images compare.
pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

pub struct Headless {
    pub ctx: GpuContext,
    pub renderer: MeshRenderer,
    width: u32,
    height: u32,
    targets: Targets,
}

struct Targets {
    msaa: Option<wgpu::TextureView>,
    resolved: wgpu::Texture,
    resolved_view: wgpu::TextureView,
    depth: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
}

impl Headless {
    /// A headless renderer of `width × height` images (any adapter).
    pub fn new(width: u32, height: u32) -> Result<Headless, RenderError> {
        Self::with_context(GpuContext::headless()?, width, height)
    }

    pub fn with_context(ctx: GpuContext, width: u32, height: u32) -> Result<Headless, RenderError> {
        let max = ctx.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Gpu(format!(
                "image size {width}×{height} is outside 1…{max} pixels per side"
            )));
        }
        let samples = ctx.sample_count(FORMAT);
        let renderer = MeshRenderer::new(&ctx, FORMAT, samples);
        let targets = Targets::new(&ctx, width, height, samples);
        Ok(Headless {
            ctx,
            renderer,
            width,
            height,
            targets,
        })
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    pub fn sample_count(&self) -> u32 {
        self.renderer.sample_count
    }

    /// Resize the targets (a camera of another size asked for a frame).
    pub fn resize(&mut self, width: u32, height: u32) {
        if (width, height) != (self.width, self.height) {
            self.targets = Targets::new(&self.ctx, width, height, self.renderer.sample_count);
            self.width = width;
            self.height = height;
        }
    }

    /// Render `mesh` seen by `camera` and read the image back: RGBA8, rows
    /// top to bottom. The camera's width/height set the image size.
    pub fn render(
        &mut self,
        mesh: &Mesh,
        camera: &Camera,
        options: &RenderOptions,
    ) -> Result<(Vec<u8>, UploadStats), RenderError> {
        self.resize(camera.width, camera.height);
        let stats = self.renderer.upload(&self.ctx, mesh, options);
        self.renderer.set_camera(&self.ctx, camera, options);
        let t = &self.targets;
        let mut encoder = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        match &t.msaa {
            Some(msaa) => self.renderer.encode_pass(
                &mut encoder,
                msaa,
                Some(&t.resolved_view),
                &t.depth,
                options,
            ),
            None => {
                self.renderer
                    .encode_pass(&mut encoder, &t.resolved_view, None, &t.depth, options)
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &t.resolved,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &t.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(t.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        self.ctx.queue.submit([encoder.finish()]);
        let pixels = self.read_back()?;
        Ok((pixels, stats))
    }

    fn read_back(&self) -> Result<Vec<u8>, RenderError> {
        let t = &self.targets;
        let slice = t.readback.slice(..);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = sender.send(r);
        });
        self.ctx.wait()?;
        receiver
            .recv()
            .map_err(|e| RenderError::Gpu(e.to_string()))?
            .map_err(|e| RenderError::Gpu(e.to_string()))?;
        let row = (self.width * 4) as usize;
        let mut pixels = Vec::with_capacity(row * self.height as usize);
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Gpu(e.to_string()))?;
            for y in 0..self.height as usize {
                let start = y * t.padded_row as usize;
                pixels.extend_from_slice(&data[start..start + row]);
            }
        }
        t.readback.unmap();
        Ok(pixels)
    }
}

impl Targets {
    fn new(ctx: &GpuContext, width: u32, height: u32, samples: u32) -> Targets {
        let device = &ctx.device;
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let resolved = texture(
            "resolved colour",
            FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let msaa = (samples > 1).then(|| {
            texture(
                "msaa colour",
                FORMAT,
                samples,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
            .create_view(&Default::default())
        });
        let depth = texture(
            "depth",
            DEPTH_FORMAT,
            samples,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&Default::default());
        let padded_row = (width * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: padded_row as u64 * height as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Targets {
            msaa,
            resolved_view: resolved.create_view(&Default::default()),
            resolved,
            depth,
            readback,
            padded_row,
        }
    }
}
