//! tetralod: view-dependent adaptive isosurfaces of large volumes with
//! cube-root-of-2 subdivision and trivariate linear B-spline wavelets.
//!
//! See ARCHITECTURE.md for the map of modules along the data flow.

pub mod atomic_write;
pub mod error;
pub mod mesh;
pub mod volume;

pub use error::{Error, Result};
pub use mesh::Mesh;
pub use volume::{SampleType, Volume};
pub mod lattice;
pub mod lifting;
pub mod encoded;
pub mod reconstruct;
pub mod store;

pub use encoded::EncodedVolume;
