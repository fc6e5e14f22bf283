//! A regular scalar volume in memory: samples as f32, x fastest, then y, then z.

use crate::error::{Error, Result};

/// The sample type the volume had on disk. It decides the range used to
/// normalise errors (DESIGN §2: 255 for u8, 65535 for u16, max − min otherwise).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleType {
    /// Unsigned 8-bit.
    U8,
    /// Unsigned 16-bit.
    U16,
    /// Signed 16-bit.
    I16,
    /// 32-bit IEEE float.
    F32,
}

impl SampleType {
    /// The short name (`u8`, `u16`, `i16`, `f32`) used in files and on the
    /// command line.
    pub fn name(self) -> &'static str {
        match self {
            SampleType::U8 => "u8",
            SampleType::U16 => "u16",
            SampleType::I16 => "i16",
            SampleType::F32 => "f32",
        }
    }

    /// Parses a short name or its long form (`uint8`, `int16`, `float32`,
    /// `float`, ...); `None` for anything else.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "u8" | "uint8" => Some(SampleType::U8),
            "u16" | "uint16" => Some(SampleType::U16),
            "i16" | "int16" => Some(SampleType::I16),
            "f32" | "float32" | "float" => Some(SampleType::F32),
            _ => None,
        }
    }

    /// Whether `v` is a value of this type: an integer in range for the
    /// integer types, a finite f32 for `f32`.
    pub fn holds(self, v: f64) -> bool {
        let (lo, hi) = match self {
            SampleType::U8 => (0.0, 255.0),
            SampleType::U16 => (0.0, 65535.0),
            SampleType::I16 => (-32768.0, 32767.0),
            SampleType::F32 => return (v as f32).is_finite(),
        };
        v.fract() == 0.0 && (lo..=hi).contains(&v)
    }

    /// Bytes per sample on disk.
    pub fn bytes(self) -> usize {
        match self {
            SampleType::U8 => 1,
            SampleType::U16 | SampleType::I16 => 2,
            SampleType::F32 => 4,
        }
    }
}

/// A regular grid of scalar samples with its world placement.
#[derive(Clone, Debug)]
pub struct Volume {
    /// Samples per axis `[x, y, z]`.
    pub dims: [usize; 3],
    /// World size of one voxel step per axis.
    pub spacing: [f64; 3],
    /// World position of sample (0, 0, 0).
    pub origin: [f64; 3],
    /// The type the samples had in the file they came from.
    pub sample_type: SampleType,
    /// `dims[0] * dims[1] * dims[2]` samples, x fastest.
    pub data: Vec<f32>,
    /// How the file's samples were converted to `sample_type`, when they
    /// were (a Zarr array of uint32, int32 or float64 is read as float32):
    /// a note for the user.
    pub conversion: Option<String>,
}

impl Volume {
    /// A volume with unit spacing and zero origin. Fails when `data` does not
    /// hold exactly `dims` samples or any dimension is zero.
    pub fn new(dims: [usize; 3], sample_type: SampleType, data: Vec<f32>) -> Result<Self> {
        let n = checked_voxel_count(dims)?;
        if data.len() != n {
            return Err(Error::invalid(format!(
                "volume of dims {}x{}x{} needs {} samples, got {}",
                dims[0],
                dims[1],
                dims[2],
                n,
                data.len()
            )));
        }
        Ok(Volume {
            dims,
            spacing: [1.0; 3],
            origin: [0.0; 3],
            sample_type,
            data,
            conversion: None,
        })
    }

    /// A volume whose sample at `[x, y, z]` is `f(x, y, z)`.
    pub fn from_fn(
        dims: [usize; 3],
        sample_type: SampleType,
        f: impl Fn(usize, usize, usize) -> f32 + Sync,
    ) -> Result<Self> {
        use rayon::prelude::*;
        let n = checked_voxel_count(dims)?;
        let mut data = vec![0.0f32; n];
        let slab = dims[0] * dims[1];
        data.par_chunks_mut(slab).enumerate().for_each(|(z, s)| {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    s[x + dims[0] * y] = f(x, y, z);
                }
            }
        });
        Volume::new(dims, sample_type, data)
    }

    /// Number of samples, `dims[0]·dims[1]·dims[2]`.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the volume holds no samples (never, for one built by
    /// [`Volume::new`]).
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Position of sample `(x, y, z)` in `data`, x fastest.
    #[inline]
    pub(crate) fn index(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.dims[0] * (y + self.dims[1] * z)
    }

    /// The sample at `(x, y, z)`.
    #[inline]
    pub fn get(&self, x: usize, y: usize, z: usize) -> f32 {
        self.data[self.index(x, y, z)]
    }

    /// `(min, max)` of the samples.
    pub fn value_range(&self) -> (f32, f32) {
        use rayon::prelude::*;
        // Chunks with plain min/max loops vectorise; per-item folds do not.
        self.data
            .par_chunks(1 << 16)
            .map(|c| min_max(c, (f32::INFINITY, f32::NEG_INFINITY)))
            .reduce(
                || (f32::INFINITY, f32::NEG_INFINITY),
                |a, b| (a.0.min(b.0), a.1.max(b.1)),
            )
    }

    /// The range that normalises errors (DESIGN §2): 255 for u8, 65535 for
    /// u16, `max − min` of the data otherwise (1 if the data is constant).
    pub fn normalisation_range(&self) -> f64 {
        match self.sample_type {
            SampleType::U8 => 255.0,
            SampleType::U16 => 65535.0,
            _ => {
                let (lo, hi) = self.value_range();
                let r = hi as f64 - lo as f64;
                if r > 0.0 {
                    r
                } else {
                    1.0
                }
            }
        }
    }
}

/// `(min, max)` of `values` and the running bounds `start`, written as
/// plain compares so the loop vectorises.
#[inline]
pub fn min_max(values: &[f32], start: (f32, f32)) -> (f32, f32) {
    let (mut lo, mut hi) = start;
    for &v in values {
        lo = if v < lo { v } else { lo };
        hi = if v > hi { v } else { hi };
    }
    (lo, hi)
}

/// `x * y * z`, refusing zero dimensions and products that overflow `usize`
/// (or the 2^31 samples per axis limit of the store's integer coordinates).
pub fn checked_voxel_count(dims: [usize; 3]) -> Result<usize> {
    if dims.contains(&0) {
        return Err(Error::invalid(format!(
            "dims {}x{}x{}: every dimension must be at least 1",
            dims[0], dims[1], dims[2]
        )));
    }
    if dims.iter().any(|&d| d > (1 << 30)) {
        return Err(Error::invalid(format!(
            "dims {}x{}x{}: at most 2^30 samples per axis are supported",
            dims[0], dims[1], dims[2]
        )));
    }
    dims[0]
        .checked_mul(dims[1])
        .and_then(|v| v.checked_mul(dims[2]))
        .filter(|&n| n <= isize::MAX as usize / 8)
        .ok_or_else(|| {
            Error::invalid(format!(
                "dims {}x{}x{} overflow: too many samples to address",
                dims[0], dims[1], dims[2]
            ))
        })
}
