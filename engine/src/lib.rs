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
//! [`colour`], the paper's 2D scheme and figures in [`paper`], and the largest
//! requests accepted in [`limits`].
//!
//! # Example
//!
//! Encode a volume, refine it for a camera at an error of one pixel, and
//! write the adaptive surface as an OBJ file:
//!
//! ```
//! use tetralod::{
//!     write_mesh, write_store, AdaptiveEngine, Camera, DiamondMeta, EncodedVolume,
//!     SelectionParams, StoreReader, Synthetic, View,
//! };
//! use std::sync::Arc;
//!
//! # fn main() -> tetralod::Result<()> {
//! # let dir = tempfile::tempdir().unwrap();
//! // A volume: read one with `tetralod::open_volume(path, None)`, or make one.
//! let volume = tetralod::input::synthetic::generate(Synthetic::Sphere, 32);
//! // The wavelet hierarchy and the bounds of every diamond (DESIGN §2, §5).
//! let encoded = EncodedVolume::encode(&volume, None)?;
//! let meta = DiamondMeta::compute(&encoded);
//! // The progressive store, for later sessions or refinement from disk.
//! write_store(&dir.path().join("sphere.tlod"), &encoded, &meta)?;
//! let store = StoreReader::open(&dir.path().join("sphere.tlod"))?;
//! assert_eq!(store.header().dims, [32, 32, 32]);
//!
//! // A camera fitted to the volume, and a selection at τ = 1 pixel.
//! let (lo, hi) = encoded.world_box();
//! let camera = Camera::fit(lo, hi, View::Iso, 640, 360, 45.0);
//! let iso = Synthetic::Sphere.default_iso();
//! let params = SelectionParams { iso, tau: 1.0, budget: None };
//! let mut engine = AdaptiveEngine::new(Arc::new(encoded), Arc::new(meta), params);
//! let (mesh, stats) = engine.update(&camera);
//! assert!(mesh.triangle_count() > 0 && stats.max_projected_error <= 1.0);
//! write_mesh(&dir.path().join("sphere.obj"), mesh)?;
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]

pub mod adaptive;
pub mod camera;
pub mod colour;
pub mod decode;
pub mod diamond;
mod error;
pub mod image;
pub mod input;
pub mod limits;
pub mod mesh;
pub mod paper;
mod prefetch;
mod regular_file;
pub mod selection;
pub mod store;
pub mod surface;
pub mod wavelet;

pub use adaptive::{AdaptiveEngine, ExtractionPhases, FrameStats};
pub use camera::{Camera, View};
pub use diamond::bounds::DiamondMeta;
pub use error::{Error, Result};
pub use input::synthetic::Synthetic;
pub use input::volume::{SampleType, Volume};
pub use input::{open_volume, open_volume_with, ArraySelection, RawSpec};
pub use mesh::{write_mesh, Mesh};
pub use selection::SelectionParams;
pub use store::{read_store, write_store, StoreReader};
pub use wavelet::encoded::EncodedVolume;
pub use wavelet::transform::Transform;
