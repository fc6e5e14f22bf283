//! tetralod: view-dependent adaptive isosurfaces of large volumes with
//! cube-root-of-2 subdivision and trivariate linear B-spline wavelets.
//!
//! The data flow, module by module (ARCHITECTURE.md has the full map):
//! input ([`io`], [`synthetic`], [`mixing`]) → padding and levels ([`lattice`]) →
//! wavelet transform ([`lifting`], [`encoded`]) → local decoding of single
//! vertices ([`local_decode`]) → uniform reconstructions
//! and Table 1 ([`reconstruct`]) → tetrahedra ([`tetrahedra`]) → marching
//! tetrahedra ([`isosurface`], [`uniform`]) → meshes ([`mesh`]).

pub mod adaptive;
pub mod atomic_write;
pub mod camera;
pub mod cell_surface;
pub mod colormap;
pub mod colour;
pub mod diamond;
pub mod diamond_meta;
pub mod disk_volume;
pub mod encoded;
pub mod error;
pub mod extraction_blocks;
pub mod fig7;
pub mod flight_path;
pub mod image;
pub mod integer_lifting;
pub mod io;
pub mod isosurface;
pub mod lattice;
pub mod lifting;
pub mod live_mesh;
pub mod local_decode;
pub mod mesh;
pub mod mixing;
pub mod paged;
pub mod planar;
pub mod raycast;
pub mod reconstruct;
pub mod rng;
pub mod screen_error;
pub mod selection;
pub mod shading;
pub mod slice;
pub mod store;
pub mod streaming;
pub mod synthetic;
pub mod tetrahedra;
pub mod transform;
pub mod uniform;
pub mod volume;

pub use encoded::EncodedVolume;
pub use error::{Error, Result};
pub use mesh::Mesh;
pub use volume::{SampleType, Volume};
