//! Isosurfaces by marching tetrahedra (DESIGN §6): keyed crossings, the
//! tabulated uniform cells, uniform levels, and the block-wise adaptive
//! extraction with its live mesh edited in place frame to frame.

pub mod block_leaves;
pub mod cell_surface;
pub mod extraction_blocks;
pub mod gradient;
pub mod isosurface;
pub mod live_mesh;
pub mod uniform;
