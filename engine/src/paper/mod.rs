//! The paper's 2D scheme and figures: √2 subdivision with bilinear B-spline
//! wavelets (Figure 7), and slices through a level (Figure 10).

pub mod fig7;
pub mod planar;
pub mod slice;
