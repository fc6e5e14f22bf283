//! Headerless binary volumes: the caller describes the layout with a
//! [`RawSpec`]. Samples are stored x fastest, then y, then z, without padding,
//! so the file must hold exactly `dims[0]·dims[1]·dims[2]·bytes` bytes.
//! Float data with NaN or ±Inf is refused (see [`crate::input`]).

use super::{byte_count, decode_samples, size_mismatch, write_f32_le};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use crate::store::atomic_write::write_atomically;
use std::path::Path;

/// The layout of a raw volume file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawSpec {
    /// Samples per axis `[x, y, z]`.
    pub dims: [usize; 3],
    /// Type of the stored samples.
    pub sample_type: SampleType,
    /// Byte order of multi-byte samples (ignored for u8).
    pub big_endian: bool,
    /// World size of one voxel step per axis.
    pub spacing: [f64; 3],
}

impl RawSpec {
    /// Little-endian, unit spacing.
    pub fn new(dims: [usize; 3], sample_type: SampleType) -> Self {
        RawSpec {
            dims,
            sample_type,
            big_endian: false,
            spacing: [1.0; 3],
        }
    }
}

/// Reads a raw volume. The file size must equal `dims × bytes per sample`
/// exactly; otherwise an [`Error::Format`] says whether the file is truncated
/// or too long and by how much. The origin is zero.
pub fn read_raw(path: &Path, spec: &RawSpec) -> Result<Volume> {
    let dims = spec.dims;
    let ty = spec.sample_type;
    check_spacing(path, spec.spacing)?;
    let expected = byte_count(path, dims, ty)?;
    let actual = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    if actual != expected as u64 {
        return Err(Error::format(
            path,
            size_mismatch("raw file", dims, ty, expected as u64, actual),
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if bytes.len() != expected {
        // The file changed between the two looks.
        return Err(Error::format(
            path,
            size_mismatch("raw file", dims, ty, expected as u64, bytes.len() as u64),
        ));
    }
    let data = decode_samples(&bytes, ty, spec.big_endian);
    drop(bytes);
    super::volume_from_samples(path, dims, ty, data, spec.spacing, [0.0; 3])
}

fn check_spacing(path: &Path, spacing: [f64; 3]) -> Result<()> {
    if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
        return Err(Error::format(
            path,
            format!(
                "spacing {} {} {}: every spacing must be a positive finite number",
                spacing[0], spacing[1], spacing[2]
            ),
        ));
    }
    Ok(())
}

/// Writes the samples of `volume` as little-endian f32, x fastest, without a
/// header (spacing and origin are not stored). The write is atomic.
pub fn write_raw_f32(path: &Path, volume: &Volume) -> Result<()> {
    write_atomically(path, |w| write_f32_le(w, &volume.data))
}
