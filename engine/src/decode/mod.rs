//! Local decoding (DESIGN §4): the value `A_ℓ(x)` of single vertices from
//! the coefficients, and the paged per-vertex state the adaptive engine keeps.

pub mod local_decode;
pub mod paged;
