//! tetralod: view-dependent adaptive isosurfaces of large volumes with
//! cube-root-of-2 subdivision and trivariate linear B-spline wavelets.
//!
//! The pipeline, module by module (ARCHITECTURE.md has the full map): a
//! volume is read ([`input`]), padded and transformed into a wavelet
//! hierarchy whose levels double the tetrahedra ([`wavelet`]); every
//! diamond of the tetrahedral bintree gets conservative bounds ([`diamond`]);
//! a camera ([`camera`]) and a pixel tolerance drive the selection of
//! diamonds by screen-space error ([`selection`]); the selected leaves'
//! vertices are decoded locally ([`decode`]) and marched into a crack-free
//! surface ([`surface`]), all of it run frame to frame by
//! [`AdaptiveEngine`] ([`adaptive`]). Encoded volumes live in the progressive
//! store, written in memory or streamed and refined from disk ([`store`]);
//! meshes go out as OBJ/PLY ([`mesh`]), images and measured screen errors
//! come from the CPU ray caster ([`image`]); colour volumes are in
//! [`colour`], the paper's 2D scheme and figures in [`paper`].

pub mod adaptive;
pub mod camera;
pub mod colour;
pub mod decode;
pub mod diamond;
mod error;
pub mod image;
pub mod input;
pub mod mesh;
pub mod paper;
pub mod selection;
pub mod store;
pub mod surface;
pub mod wavelet;

pub use adaptive::AdaptiveEngine;
pub use error::{Error, Result};
pub use input::volume::{SampleType, Volume};
pub use mesh::Mesh;
pub use wavelet::encoded::EncodedVolume;
