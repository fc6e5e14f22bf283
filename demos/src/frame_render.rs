//! Which renderer draws a frame: the trait the commands use, the CPU ray
//! caster behind it, and the choice between renderers.

use tetralod::camera::Camera;
use tetralod::image::RgbaImage;
use tetralod::raycast::Scene;
use tetralod::{Error, Mesh};

/// Draws a mesh as a camera sees it, with the shared shading
/// (`tetralod::shading`), at the camera's width × height.
pub trait FrameRenderer {
    fn render(&mut self, mesh: &Mesh, camera: &Camera) -> Result<RgbaImage, Error>;
    fn name(&self) -> &'static str;
}

/// The CPU ray caster (`tetralod::raycast`): one primary ray per pixel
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

/// The renderer for frames of `width × height`: the CPU ray caster when
/// `cpu` is set (or no other renderer is available).
pub fn choose(cpu: bool, width: u32, height: u32) -> Box<dyn FrameRenderer> {
    // GPU: added by the render crate — unless `cpu`, try the wgpu renderer
    // for width × height here and fall back to the CPU one (saying so) when
    // there is no adapter.
    let _ = (cpu, width, height);
    Box::new(CpuRenderer)
}
