//! The integration tests that can share a process, one module per
//! subject (the memory tests, which count their process's allocations,
//! are separate binaries).

mod adaptive;
mod camera;
mod colour;
mod diamond;
mod disk_refinement;
mod fig7;
mod flight_path;
mod gpu_render;
mod input;
mod integer_store;
mod lattice;
mod lifting;
mod local_decode;
mod mesh_io;
mod mixing;
mod planar;
mod planar_reference;
mod quantization;
mod raycast;
mod screen_error;
mod slice;
mod store;
mod streaming;
mod synthetic;
mod table1;
mod uniform;
