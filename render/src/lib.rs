//! GPU rendering of tetralod's adaptive meshes with wgpu.
//!
//! One [`MeshRenderer`] draws a [`tetralod::Mesh`] for a [`tetralod::camera::Camera`]:
//! headlight Blinn–Phong shading (two-sided, the formula of
//! `tetralod::image::shading`, so GPU and CPU images agree), a depth buffer, 4× MSAA
//! where the adapter supports it and an optional wireframe overlay. The same
//! renderer draws into an offscreen target ([`Headless`], read back as an
//! RGBA image for PNGs and tests) or into a window's surface (the viewer).
//!
//! Mesh uploads are incremental ([`gpu_mesh`]): the mesh is kept on the GPU
//! in fixed-size blocks and only the blocks whose bytes changed since the
//! last frame are written, so a frame whose selection changed little uploads
//! little.

pub mod context;
pub mod gpu_mesh;
pub mod headless;
pub mod mesh_renderer;
pub mod shader;

pub use context::{GpuContext, RenderError};
pub use headless::Headless;
pub use mesh_renderer::{MeshRenderer, RenderOptions};
pub use wgpu;
