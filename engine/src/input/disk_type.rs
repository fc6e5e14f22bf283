//! Sample types a file may hold beyond the volume's four, and how they
//! are read: 8-bit signed samples as i16 (exactly), 32-bit integers and
//! doubles as f32 (rounded to the nearest, with a note for the user), by a
//! reader that converts a block at a time, for the formats that name such
//! types (MetaImage, legacy VTK).

use super::size_mismatch_of;
use crate::error::Error;
use crate::input::volume::SampleType;
use std::io::Read;
use std::path::PathBuf;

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
    /// 64-bit float, read as f32.
    F64,
}

impl DiskType {
    /// Bytes of one sample in the file.
    pub(crate) fn bytes(self) -> usize {
        match self {
            DiskType::Sample(t) => t.bytes(),
            DiskType::I8 => 1,
            DiskType::I32 | DiskType::U32 => 4,
            DiskType::F64 => 8,
        }
    }

    /// Whether `v` is a value of this type.
    pub(crate) fn holds(self, v: f64) -> bool {
        let integer = |lo: f64, hi: f64| v.fract() == 0.0 && (lo..=hi).contains(&v);
        match self {
            DiskType::Sample(t) => t == SampleType::F32 || t.holds(v),
            DiskType::I8 => integer(-128.0, 127.0),
            DiskType::I32 => integer(i32::MIN as f64, i32::MAX as f64),
            DiskType::U32 => integer(0.0, u32::MAX as f64),
            DiskType::F64 => true,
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
            DiskType::I32 | DiskType::U32 => {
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
        let samples = raw.chunks_exact(self.bytes());
        let word = |s: &[u8]| -> [u8; 4] {
            let w: [u8; 4] = s.try_into().expect("4 bytes");
            if big_endian {
                [w[3], w[2], w[1], w[0]]
            } else {
                w
            }
        };
        match self {
            DiskType::Sample(_) => out.extend_from_slice(raw),
            DiskType::I8 => {
                samples.for_each(|s| out.extend_from_slice(&(s[0] as i8 as i16).to_le_bytes()))
            }
            DiskType::I32 => samples.for_each(|s| {
                out.extend_from_slice(&(i32::from_le_bytes(word(s)) as f32).to_le_bytes())
            }),
            DiskType::U32 => samples.for_each(|s| {
                out.extend_from_slice(&(u32::from_le_bytes(word(s)) as f32).to_le_bytes())
            }),
            DiskType::F64 => samples.for_each(|s| {
                let mut d: [u8; 8] = s.try_into().expect("8 bytes");
                if big_endian {
                    d.reverse();
                }
                out.extend_from_slice(&(f64::from_le_bytes(d) as f32).to_le_bytes())
            }),
        }
    }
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
pub(crate) struct Described {
    /// The file the samples come from.
    pub data_path: PathBuf,
    pub dims: [usize; 3],
    /// The file's name of the type.
    pub type_name: &'static str,
    /// How messages name the data ("raw data", "decompressed data").
    pub what: String,
}

/// `inner`'s samples of type `ty` as the volume's: `inner` itself for a
/// volume type (still in the file's byte order), else a reader of
/// little-endian i16 or f32 samples; also whether the result is big-endian.
pub(crate) fn volume_samples(
    inner: Box<dyn Read + Send>,
    ty: DiskType,
    big_endian: bool,
    described: Described,
) -> (Box<dyn Read + Send>, bool) {
    if let DiskType::Sample(_) = ty {
        return (inner, big_endian);
    }
    let samples = described.dims.iter().map(|&n| n as u64).product::<u64>();
    let converting = Converting {
        inner,
        ty,
        big_endian,
        left: samples,
        raw: Vec::new(),
        staged: Vec::new(),
        at: 0,
        expected: samples * ty.bytes() as u64,
        described,
    };
    (Box::new(converting), false)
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
    /// Converted bytes, handed out from `at`.
    staged: Vec<u8>,
    at: usize,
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

impl Read for Converting {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.at == self.staged.len() {
            if self.left == 0 {
                // Nothing may follow the last sample.
                let mut one = [0u8; 1];
                return match self.inner.read(&mut one)? {
                    0 => Ok(0),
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
            self.staged.clear();
            self.at = 0;
            self.ty
                .convert(&self.raw, self.big_endian, &mut self.staged);
        }
        let k = out.len().min(self.staged.len() - self.at);
        out[..k].copy_from_slice(&self.staged[self.at..self.at + k]);
        self.at += k;
        Ok(k)
    }
}
