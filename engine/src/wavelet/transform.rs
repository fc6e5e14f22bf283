//! Which wavelet arithmetic a volume was encoded with: the exact paper
//! arithmetic in f32 ([`crate::wavelet::lifting`]), or the reversible integer lifting
//! ([`crate::wavelet::integer_lifting`]) that stores u8/u16/i16 volumes losslessly.
//!
//! Both keep coefficients in `f32` arrays (integer coefficients are exact
//! there: the integer transform of 16-bit samples stays far below `2^24`),
//! so every consumer (metadata, reconstruction, local decoding, the store)
//! works on one array type and asks the volume's [`Transform`] for the
//! level steps.

use crate::input::volume::SampleType;
use crate::wavelet::lattice::Lattice;

/// The lifting arithmetic of an encoded volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Transform {
    /// The f32 masks of DESIGN §2 (the paper's arithmetic).
    #[default]
    F32,
    /// The same masks with floor rounding on integers (lossless).
    Integer,
}

impl Transform {
    /// The name in store headers and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Transform::F32 => "f32",
            Transform::Integer => "integer",
        }
    }

    /// Parses `f32`, `integer` or `int`; `None` for anything else.
    pub(crate) fn parse(s: &str) -> Option<Self> {
        match s {
            "f32" => Some(Transform::F32),
            "integer" | "int" => Some(Transform::Integer),
            _ => None,
        }
    }

    /// Whether samples of `sample_type` can use this transform (the integer
    /// one needs integer samples of at most 16 bits).
    pub fn supports(self, sample_type: SampleType) -> bool {
        match self {
            Transform::F32 => true,
            Transform::Integer => matches!(
                sample_type,
                SampleType::U8 | SampleType::U16 | SampleType::I16
            ),
        }
    }

    /// Encodes octave `octave` in place.
    pub fn encode_octave(self, lattice: &Lattice, data: &mut [f32], octave: u32) {
        match self {
            Transform::F32 => crate::wavelet::lifting::encode_octave(lattice, data, octave),
            Transform::Integer => {
                crate::wavelet::integer_lifting::encode_octave(lattice, data, octave)
            }
        }
    }

    /// Inserts the vertices of `level` in place.
    pub fn decode_level(self, lattice: &Lattice, data: &mut [f32], level: u32) {
        match self {
            Transform::F32 => crate::wavelet::lifting::decode_level(lattice, data, level),
            Transform::Integer => {
                crate::wavelet::integer_lifting::decode_level(lattice, data, level)
            }
        }
    }

    /// Decodes levels `from+1 ..= to` in place.
    pub fn decode_levels(self, lattice: &Lattice, data: &mut [f32], from: u32, to: u32) {
        match self {
            Transform::F32 => crate::wavelet::lifting::decode_levels(lattice, data, from, to),
            Transform::Integer => {
                crate::wavelet::integer_lifting::decode_levels(lattice, data, from, to)
            }
        }
    }
}
