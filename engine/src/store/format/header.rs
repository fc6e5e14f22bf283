//! The store's header: [`StoreHeader`] (with its level, section and chunk
//! tables) as a reader sees it once validated, and the JSON schema it is
//! stored as (`HeaderJson` and its parts; non-finite floats as strings).
//! The writer fills the schema, `validate` turns it into a [`StoreHeader`].

use super::{Part, KIND_COARSEST, KIND_DETAILS, KIND_DIAMONDS};
use crate::diamond::bounds::Quantization;
use crate::input::volume::SampleType;
use crate::wavelet::lattice::Lattice;
use crate::wavelet::transform::Transform;
use serde::{Deserialize, Serialize};

/// One level as the header describes it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LevelInfo {
    /// The level `ℓ`, `0 ..= 3K`.
    pub level: u32,
    /// Vertices of the level (the layout's count).
    pub vertices: usize,
    /// Bytes of the level's coefficients (its `"coarsest"` or `"details"`
    /// section).
    pub bytes: u64,
    /// Bytes of the level's diamond metadata (its `"diamonds"` section; 0
    /// for level 0).
    pub meta_bytes: u64,
    /// Chunks of each of the level's sections.
    pub chunks: usize,
}

/// One entry of a section's chunk table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkEntry {
    /// Absolute offset in the file.
    pub offset: u64,
    /// Stored (possibly compressed) bytes.
    pub length: u64,
    /// CRC32 of the stored bytes.
    pub crc32: u32,
    /// Vertices the chunk decodes to.
    pub vertices: usize,
}

/// One entry of the section table.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Section {
    /// `"coarsest"`, `"details"`, `"diamonds"` or an extension's kind.
    pub kind: String,
    /// The level the section belongs to (known kinds have one).
    pub level: Option<u32>,
    /// Whether a reader that does not know the kind may skip it.
    pub optional: bool,
    /// How the section's chunks are encoded ([`crate::store::codec`]).
    pub encoding: String,
    /// Absolute offset in the file.
    pub offset: u64,
    /// Bytes of the section.
    pub length: u64,
    /// CRC32 of the section's bytes.
    pub crc32: u32,
    /// The chunks tiling the section, in order.
    pub chunks: Vec<ChunkEntry>,
}

impl Section {
    /// Whether this tetralod reads the section (otherwise it is an optional
    /// extension it skips).
    pub fn is_known(&self) -> bool {
        self.kind == KIND_COARSEST || self.kind == KIND_DETAILS || self.kind == KIND_DIAMONDS
    }
}

/// The header of a store: everything but the coefficients and metadata.
#[derive(Clone, Debug, PartialEq)]
pub struct StoreHeader {
    /// The format version of the file.
    pub version: u32,
    /// Dimensions of the volume's samples.
    pub dims: [usize; 3],
    /// Dimensions of the padded lattice.
    pub padded: [usize; 3],
    /// Octaves `K` of the lattice.
    pub octaves: u32,
    /// Distance between samples along each axis.
    pub spacing: [f64; 3],
    /// Position of the first sample.
    pub origin: [f64; 3],
    /// The type of the samples the volume was read from.
    pub sample_type: SampleType,
    /// Smallest and largest sample.
    pub value_range: (f32, f32),
    /// The encoding of the coefficient sections.
    pub coefficient_encoding: String,
    /// The lifting arithmetic of the coefficients.
    pub transform: Transform,
    /// The encoding of the diamond metadata sections.
    pub diamond_encoding: String,
    /// The grids of the diamond metadata's codes.
    pub diamond_quantization: Quantization,
    /// Levels `0 ..= 3K`.
    pub levels: Vec<LevelInfo>,
    /// The section table, in file order.
    pub sections: Vec<Section>,
    /// Bytes before the payload: magic, version, length, JSON, checksum.
    pub header_bytes: u64,
    /// Total size of the file the header describes.
    pub file_size: u64,
    /// For each level, the index in `sections` of its coefficients.
    pub(super) level_sections: Vec<usize>,
    /// For each level `ℓ ≥ 1`, the index in `sections` of its diamond
    /// metadata (`None` for level 0).
    pub(super) meta_sections: Vec<Option<usize>>,
}

impl StoreHeader {
    /// The padded lattice of the stored volume.
    pub fn lattice(&self) -> Lattice {
        Lattice::new(self.dims, self.octaves).expect("validated when the header was read")
    }

    /// The finest level `3K`.
    pub fn finest_level(&self) -> u32 {
        3 * self.octaves
    }

    /// Vertices of each level `0 ..= 3K`.
    pub fn level_vertices(&self) -> Vec<usize> {
        self.levels.iter().map(|l| l.vertices).collect()
    }

    /// Coefficient bytes of each level `0 ..= 3K`.
    pub fn level_bytes(&self) -> Vec<u64> {
        self.levels.iter().map(|l| l.bytes).collect()
    }

    /// Diamond metadata bytes of each level `0 ..= 3K` (0 for level 0).
    pub fn level_meta_bytes(&self) -> Vec<u64> {
        self.levels.iter().map(|l| l.meta_bytes).collect()
    }

    /// The section holding `level`'s coefficients.
    pub fn level_section(&self, level: u32) -> &Section {
        &self.sections[self.level_sections[level as usize]]
    }

    /// The section holding `level`'s diamond metadata (`None` for level 0).
    pub fn meta_section(&self, level: u32) -> Option<&Section> {
        self.meta_sections[level as usize].map(|i| &self.sections[i])
    }

    /// The length of the store's prefix that holds levels `0 ..= level`
    /// (coefficients and diamond metadata): a file cut there is a usable
    /// coarse store, as an interrupted download leaves it.
    pub fn prefix_len(&self, level: u32) -> u64 {
        self.parts(level)
            .iter()
            .map(|(_, _, s)| s.offset + s.length)
            .max()
            .unwrap_or(0)
    }

    /// The sections of levels `0 ..= max_level` a reader needs, in store
    /// order: coefficients, then (for `ℓ ≥ 1`) diamond metadata, per level.
    pub(super) fn parts(&self, max_level: u32) -> Vec<(u32, Part, &Section)> {
        let mut out = Vec::new();
        for level in 0..=max_level.min(self.finest_level()) {
            out.push((level, Part::Coefficients, self.level_section(level)));
            if let Some(s) = self.meta_section(level) {
                out.push((level, Part::Diamonds, s));
            }
        }
        out
    }
}

// ---------------------------------------------------------------------------
// Header JSON

/// An f64 that survives JSON: a number when finite, else "inf"/"-inf"/"nan".
#[derive(Clone, Copy, Debug)]
pub(super) struct F64(pub(super) f64);

impl Serialize for F64 {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let v = self.0;
        if v.is_finite() {
            s.serialize_f64(v)
        } else if v.is_nan() {
            s.serialize_str("nan")
        } else if v > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }
}

impl<'de> Deserialize<'de> for F64 {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = F64;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or \"inf\", \"-inf\", \"nan\"")
            }
            fn visit_f64<E>(self, v: f64) -> std::result::Result<F64, E> {
                Ok(F64(v))
            }
            fn visit_i64<E>(self, v: i64) -> std::result::Result<F64, E> {
                Ok(F64(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> std::result::Result<F64, E> {
                Ok(F64(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> std::result::Result<F64, E> {
                match v {
                    "inf" => Ok(F64(f64::INFINITY)),
                    "-inf" => Ok(F64(f64::NEG_INFINITY)),
                    "nan" => Ok(F64(f64::NAN)),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// The header JSON, as written and parsed.
#[derive(Serialize, Deserialize)]
pub(super) struct HeaderJson {
    pub(super) format: String,
    pub(super) version: u32,
    pub(super) dims: [usize; 3],
    pub(super) padded: [usize; 3],
    pub(super) octaves: u32,
    pub(super) spacing: [F64; 3],
    pub(super) origin: [F64; 3],
    pub(super) sample_type: String,
    pub(super) value_range: [F64; 2],
    pub(super) coefficient_encoding: String,
    /// The lifting arithmetic (version 3; absent in version 2: `"f32"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) transform: Option<String>,
    /// Optional for the parser so that a store without it is refused with
    /// a clear message.
    #[serde(default)]
    pub(super) diamond_quantization: Option<QuantizationJson>,
    pub(super) layout: String,
    pub(super) levels: Vec<LevelJson>,
    pub(super) file_size: u64,
    pub(super) sections: Vec<SectionJson>,
    /// The binary chunk index after the header (versions 4 and later).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) chunk_index: Option<ChunkIndexJson>,
}

/// The size and checksum of the binary chunk index (versions 4 and later).
#[derive(Serialize, Deserialize)]
pub(super) struct ChunkIndexJson {
    /// Entries of 8 bytes: u32 length, u32 crc32.
    pub(super) entries: u64,
    pub(super) crc32: u32,
}

/// The grids of the diamond metadata's codes.
#[derive(Serialize, Deserialize)]
pub(super) struct QuantizationJson {
    pub(super) range_base: F64,
    pub(super) range_step: F64,
    pub(super) error_min: F64,
    #[serde(default)]
    pub(super) open_below: bool,
    #[serde(default)]
    pub(super) open_above: bool,
}

/// One entry of the header's `levels`.
#[derive(Serialize, Deserialize)]
pub(super) struct LevelJson {
    pub(super) level: u32,
    pub(super) vertices: u64,
    pub(super) bytes: u64,
    pub(super) meta_bytes: u64,
    pub(super) chunks: u64,
    pub(super) brick_cells: u32,
}

/// One entry of the header's `sections`.
#[derive(Serialize, Deserialize)]
pub(super) struct SectionJson {
    pub(super) kind: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) level: Option<u32>,
    #[serde(default)]
    pub(super) optional: bool,
    #[serde(default)]
    pub(super) encoding: String,
    pub(super) offset: u64,
    pub(super) length: u64,
    pub(super) crc32: u32,
    /// The chunk table in the JSON (versions 2 and 3).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub(super) chunks: Vec<ChunkJson>,
    /// The section's chunks in the binary chunk index (versions 4 and later): entries
    /// `chunk_first .. chunk_first + chunk_count`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) chunk_count: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) chunk_first: Option<u64>,
}

/// One chunk of a section's JSON chunk table (versions 2 and 3).
#[derive(Serialize, Deserialize)]
pub(super) struct ChunkJson {
    pub(super) offset: u64,
    pub(super) length: u64,
    pub(super) crc32: u32,
    pub(super) vertices: u64,
}
