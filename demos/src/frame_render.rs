//! Which renderer draws a frame: the trait the commands use, the CPU ray
//! caster behind it, and the choice between renderers.

use tetralod::camera::Camera;
use tetralod::image::raycast::Scene;
use tetralod::image::RgbaImage;
use tetralod::{Error, Mesh};
use tetralod_render::gpu_mesh::UploadStats;
use tetralod_render::{Headless, RenderError, RenderOptions};

/// Draws a mesh as a camera sees it, with the shared shading
/// (`tetralod::image::shading`), at the camera's width × height.
pub trait FrameRenderer {
    fn render(&mut self, mesh: &Mesh, camera: &Camera) -> Result<RgbaImage, Error>;
    fn name(&self) -> &'static str;
    /// The renderer for people: "gpu: <adapter>" or "cpu".
    fn describe(&self) -> String {
        self.name().to_string()
    }
    /// KiB sent to the GPU for the last frame's mesh (the incremental
    /// upload), for renderers that keep the mesh on a GPU.
    fn last_upload_kib(&self) -> Option<f64> {
        None
    }
    /// The wireframe overlay (renderers without one ignore it).
    fn set_wireframe(&mut self, _on: bool) {}
}

/// The CPU ray caster (`tetralod::image::raycast`): one primary ray per pixel
/// centre, rows in parallel. Builds the mesh's BVH each frame.
pub struct CpuRenderer;

impl FrameRenderer for CpuRenderer {
    fn render(&mut self, mesh: &Mesh, camera: &Camera) -> Result<RgbaImage, Error> {
        camera.validate()?;
        mesh.validate()?;
        Ok(Scene::new(mesh).render(camera))
    }

    fn name(&self) -> &'static str {
        "cpu"
    }
}

/// The wgpu renderer (`tetralod-render`), drawing offscreen with MSAA and
/// reading the image back.
pub struct GpuRenderer {
    headless: Headless,
    options: RenderOptions,
    last_upload: Option<UploadStats>,
}

impl GpuRenderer {
    pub fn new(width: u32, height: u32) -> Result<GpuRenderer, RenderError> {
        Ok(GpuRenderer {
            headless: Headless::new(width, height)?,
            options: RenderOptions::default(),
            last_upload: None,
        })
    }
}

impl FrameRenderer for GpuRenderer {
    fn render(&mut self, mesh: &Mesh, camera: &Camera) -> Result<RgbaImage, Error> {
        camera.validate()?;
        mesh.validate()?;
        let (pixels, upload) = self
            .headless
            .render(mesh, camera, &self.options)
            .map_err(|e| Error::invalid(e.to_string()))?;
        self.last_upload = Some(upload);
        Ok(RgbaImage {
            width: camera.width,
            height: camera.height,
            pixels,
        })
    }

    fn name(&self) -> &'static str {
        "gpu"
    }

    fn describe(&self) -> String {
        format!(
            "gpu: {}, {}× MSAA",
            self.headless.ctx.description,
            self.headless.sample_count()
        )
    }

    fn last_upload_kib(&self) -> Option<f64> {
        self.last_upload.map(|u| u.bytes_written as f64 / 1024.0)
    }

    fn set_wireframe(&mut self, on: bool) {
        self.options.wireframe = on;
    }
}

/// The renderer for frames of `width × height`: the wgpu renderer unless
/// `cpu` is set; the CPU ray caster when asked for or when there is no GPU
/// adapter at all (saying so on stderr).
pub fn choose(cpu: bool, width: u32, height: u32) -> Box<dyn FrameRenderer> {
    if !cpu {
        match GpuRenderer::new(width, height) {
            Ok(gpu) => return Box::new(gpu),
            Err(e) => eprintln!("tetralod: {e}; rendering with the CPU ray caster instead"),
        }
    }
    Box::new(CpuRenderer)
}
