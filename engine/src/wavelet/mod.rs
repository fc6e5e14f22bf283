//! The wavelet hierarchy (DESIGN §1–§2): the padded lattice and its levels,
//! the lifting transform (f32 and lossless integer), the encoded volume and
//! its uniform reconstructions (Table 1).

pub mod encoded;
pub mod integer_lifting;
pub mod lattice;
pub mod lifting;
pub mod reconstruct;
pub mod transform;
