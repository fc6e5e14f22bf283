//! Sample types a file may hold beyond the volume's four, and how they
//! are read: 8-bit signed samples as i16 and 16-bit floats as f32
//! (exactly), 32- and 64-bit integers and doubles as f32 (rounded to the
//! nearest, with a note for the user), by a reader that converts a block
//! at a time, for the formats that name such types (NIfTI, MetaImage,
//! legacy VTK, VTK XML, NumPy).

use super::staged::{Blocks, Staged};
use super::{size_mismatch_of, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::SampleType;
use std::io::Read;
use std::path::{Path, PathBuf};

/// A sample type of a file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum DiskType {
    /// A volume sample type, read as it is.
    Sample(SampleType),
    /// Signed 8-bit, read as i16.
    I8,
    /// Signed 32-bit, read as f32.
    I32,
    /// Unsigned 32-bit, read as f32.
    U32,
    /// Signed 64-bit, read as f32.
    I64,
    /// Unsigned 64-bit, read as f32.
    U64,
    /// 16-bit (IEEE half) float, read as f32.
    F16,
    /// 64-bit float, read as f32.
    F64,
}

impl DiskType {
    /// Bytes of one sample in the file.
    pub(crate) fn bytes(self) -> usize {
        match self {
            DiskType::Sample(t) => t.bytes(),
            DiskType::I8 => 1,
            DiskType::F16 => 2,
            DiskType::I32 | DiskType::U32 => 4,
            DiskType::I64 | DiskType::U64 | DiskType::F64 => 8,
        }
    }

    /// The bytes `dims` samples of this type take in the file at `path`,
    /// refusing dims whose volume could not be addressed.
    pub(crate) fn file_bytes(self, path: &Path, dims: [usize; 3]) -> Result<u64> {
        // The volume's samples addressable, the file's (at most twice as
        // many bytes) then fit a u64.
        super::byte_count(path, dims, self.volume_type())?;
        Ok(dims.iter().map(|&n| n as u64).product::<u64>() * self.bytes() as u64)
    }

    /// Whether `v` is a value of this type.
    pub(crate) fn holds(self, v: f64) -> bool {
        let integer = |lo: f64, hi: f64| v.fract() == 0.0 && (lo..=hi).contains(&v);
        match self {
            DiskType::Sample(t) => t == SampleType::F32 || t.holds(v),
            DiskType::I8 => integer(-128.0, 127.0),
            DiskType::I32 => integer(i32::MIN as f64, i32::MAX as f64),
            DiskType::U32 => integer(0.0, u32::MAX as f64),
            DiskType::I64 => integer(i64::MIN as f64, i64::MAX as f64),
            DiskType::U64 => integer(0.0, u64::MAX as f64),
            DiskType::F16 | DiskType::F64 => true,
        }
    }

    /// The type of the volume read.
    pub(crate) fn volume_type(self) -> SampleType {
        match self {
            DiskType::Sample(t) => t,
            DiskType::I8 => SampleType::I16,
            _ => SampleType::F32,
        }
    }

    /// How samples of this type, which the file calls `name`, become the
    /// volume's, for the types that are converted.
    pub(crate) fn conversion(self, name: &str) -> Option<String> {
        let note = match self {
            DiskType::Sample(_) => return None,
            DiskType::I8 => "read as int16 (exactly)",
            DiskType::F16 => "read as float32 (exactly)",
            DiskType::I32 | DiskType::U32 | DiskType::I64 | DiskType::U64 => {
                "read as float32: exactly up to magnitude 2^24 = 16777216, larger values \
                 rounded to the nearest float32 (24 significant bits)"
            }
            DiskType::F64 => {
                "read as float32: rounded to the nearest float32 (24 significant bits); \
                 values beyond float32's range are refused as non-finite"
            }
        };
        Some(format!("{name} samples are {note}"))
    }

    /// Appends the samples of `raw` (whole samples in the file's byte
    /// order) to `out` as little-endian samples of the volume's type.
    fn convert(self, raw: &[u8], big_endian: bool, out: &mut Vec<u8>) {
        if let DiskType::Sample(_) = self {
            out.extend_from_slice(raw);
            return;
        }
        let samples = raw.chunks_exact(self.bytes());
        // A sample's bytes in little-endian order.
        fn le<const N: usize>(s: &[u8], big_endian: bool) -> [u8; N] {
            let mut w: [u8; N] = s.try_into().expect("one sample");
            if big_endian {
                w.reverse();
            }
            w
        }
        let b = big_endian;
        let mut push = |v: f32| out.extend_from_slice(&v.to_le_bytes());
        match self {
            DiskType::Sample(_) => unreachable!("copied above"),
            DiskType::I8 => samples.for_each(|s| {
                out.extend_from_slice(&(s[0] as i8 as i16).to_le_bytes());
            }),
            DiskType::F16 => samples.for_each(|s| push(half_to_f32(u16::from_le_bytes(le(s, b))))),
            DiskType::I32 => samples.for_each(|s| push(i32::from_le_bytes(le(s, b)) as f32)),
            DiskType::U32 => samples.for_each(|s| push(u32::from_le_bytes(le(s, b)) as f32)),
            DiskType::I64 => samples.for_each(|s| push(i64::from_le_bytes(le(s, b)) as f32)),
            DiskType::U64 => samples.for_each(|s| push(u64::from_le_bytes(le(s, b)) as f32)),
            DiskType::F64 => samples.for_each(|s| push(f64::from_le_bytes(le(s, b)) as f32)),
        }
    }
}

/// The f32 of the IEEE half-precision float with bits `h` (every half is
/// an f32 exactly: subnormals become normal, infinities and NaN stay).
fn half_to_f32(h: u16) -> f32 {
    let sign = ((h >> 15) as u32) << 31;
    let exponent = ((h >> 10) & 0x1f) as u32;
    let mantissa = (h & 0x3ff) as u32;
    let bits = match exponent {
        0 if mantissa == 0 => sign,
        // Subnormal: mantissa × 2^-24, exact in f32.
        0 => {
            let magnitude = mantissa as f32 * f32::powi(2.0, -24);
            return if sign != 0 { -magnitude } else { magnitude };
        }
        0x1f => sign | 0x7f80_0000 | (mantissa << 13),
        _ => sign | ((exponent + 127 - 15) << 23) | (mantissa << 13),
    };
    f32::from_bits(bits)
}

/// A format's names of its sample types.
pub(crate) type TypeNames = [(&'static str, DiskType)];

/// The type a format calls `name` (case-insensitive), if it is one of
/// `names`.
pub(crate) fn type_named(names: &TypeNames, name: &str) -> Option<DiskType> {
    names
        .iter()
        .find(|e| e.0.eq_ignore_ascii_case(name))
        .map(|e| e.1)
}

/// The first of `names` for `ty`.
pub(crate) fn name_of(names: &TypeNames, ty: DiskType) -> &'static str {
    names.iter().find(|e| e.1 == ty).map_or("?", |e| e.0)
}

/// What a stream of samples of a [`DiskType`] is, for its messages.
struct Described {
    /// The file the samples come from.
    data_path: PathBuf,
    dims: [usize; 3],
    /// The file's name of the type.
    type_name: &'static str,
    /// How messages name the data ("raw data", "decompressed data").
    what: String,
}

/// A file's samples of a [`DiskType`]: where they come from and how they
/// lie, for [`typed_stream`].
pub(crate) struct TypedSamples {
    /// The file the samples come from (for messages).
    pub data_path: PathBuf,
    pub dims: [usize; 3],
    pub ty: DiskType,
    /// The file's name of the type.
    pub type_name: &'static str,
    pub big_endian: bool,
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    /// `(slope, intercept)` applied to each sample (the volume is then f32).
    pub scale: Option<(f64, f64)>,
    /// Whether the samples are decompressed as they are read.
    pub compressed: bool,
    /// How messages name the data ("raw data", "voxel data after …").
    pub what: String,
}

/// The [`SampleStream`] of `s` read from `inner`: a volume type as it is
/// (in the file's byte order), any other converted a block at a time to
/// little-endian i16 or f32 samples, with the note the conversion needs.
pub(crate) fn typed_stream(inner: Box<dyn Read + Send>, s: TypedSamples) -> SampleStream {
    let ty = s.ty;
    let (reader, big_endian) = match ty {
        DiskType::Sample(_) => (inner, s.big_endian),
        _ => {
            let samples = s.dims.iter().map(|&n| n as u64).product::<u64>();
            let converting = Converting {
                inner,
                ty,
                big_endian: s.big_endian,
                left: samples,
                raw: Vec::new(),
                expected: samples * ty.bytes() as u64,
                described: Described {
                    data_path: s.data_path.clone(),
                    dims: s.dims,
                    type_name: s.type_name,
                    what: s.what.clone(),
                },
            };
            (
                Box::new(Staged::new(converting)) as Box<dyn Read + Send>,
                false,
            )
        }
    };
    SampleStream {
        dims: s.dims,
        disk_type: ty.volume_type(),
        volume_type: if s.scale.is_some() {
            SampleType::F32
        } else {
            ty.volume_type()
        },
        conversion: ty.conversion(s.type_name),
        big_endian,
        spacing: s.spacing,
        origin: s.origin,
        scale: s.scale,
        data_path: s.data_path,
        reader,
        compressed: s.compressed,
        what: s.what,
    }
}

/// The samples of a converted type as the volume's, read a block at a
/// time; a stream that ends early or goes on past the last sample fails
/// with the file's own sizes.
struct Converting {
    inner: Box<dyn Read + Send>,
    ty: DiskType,
    big_endian: bool,
    /// Samples not yet read from `inner`.
    left: u64,
    raw: Vec<u8>,
    /// The samples' bytes in the file.
    expected: u64,
    described: Described,
}

/// Samples converted at once.
const CONVERT_BLOCK: u64 = 1 << 14;

impl Converting {
    /// A size error of the file's samples: `actual` bytes of `expected`.
    fn size_error(&self, too_long: bool, actual: u64) -> std::io::Error {
        let d = &self.described;
        let what = if too_long {
            format!("{} (at least)", d.what)
        } else {
            d.what.clone()
        };
        let m = size_mismatch_of(&what, d.dims, d.type_name, self.expected, actual);
        std::io::Error::other(Error::format(&d.data_path, m))
    }
}

impl Blocks for Converting {
    fn next_block(&mut self, block: &mut Vec<u8>) -> std::io::Result<bool> {
        if self.left == 0 {
            // Nothing may follow the last sample.
            let mut one = [0u8; 1];
            return match self.inner.read(&mut one)? {
                0 => Ok(false),
                _ => Err(self.size_error(true, self.expected + 1)),
            };
        }
        let size = self.ty.bytes();
        let n = self.left.min(CONVERT_BLOCK) as usize;
        self.raw.resize(n * size, 0);
        let mut got = 0;
        while got < self.raw.len() {
            match self.inner.read(&mut self.raw[got..]) {
                Ok(0) => {
                    let done = self.expected - self.left * size as u64 + got as u64;
                    return Err(self.size_error(false, done));
                }
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        self.left -= n as u64;
        self.ty.convert(&self.raw, self.big_endian, block);
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::half_to_f32;

    /// Every half but NaN is (−1)^s · 2^(e − 15) · (1 + m/1024), or
    /// m · 2^−24 for e = 0, computed in f64; infinities stay infinite and
    /// NaN NaN.
    #[test]
    fn halves_become_their_value() {
        for h in 0..=u16::MAX {
            let (s, e, m) = (h >> 15, (h >> 10) & 0x1f, (h & 0x3ff) as f64);
            let sign = if s == 1 { -1.0 } else { 1.0 };
            let got = half_to_f32(h);
            match e {
                0x1f if m == 0.0 => assert_eq!(got, sign as f32 * f32::INFINITY),
                0x1f => assert!(got.is_nan(), "{h:#x}"),
                0 => assert_eq!(got as f64, sign * m * 2f64.powi(-24), "{h:#x}"),
                _ => assert_eq!(
                    got as f64,
                    sign * 2f64.powi(e as i32 - 15) * (1.0 + m / 1024.0),
                    "{h:#x}"
                ),
            }
            assert_eq!(got.is_sign_negative(), s == 1, "{h:#x}");
        }
    }
}
