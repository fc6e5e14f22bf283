//! NIfTI-1 single-file volumes (`.nii`, and `.nii.gz` — gzip is recognised by
//! its magic bytes `1f 8b`, whatever the name).
//!
//! - The 348-byte header's byte order is found from `sizeof_hdr`, which must
//!   read 348 in one of the two orders; the magic must be `n+1\0` (the
//!   two-file `ni1` form and NIfTI-2 are refused with a clear message). The
//!   data starts at `vox_offset`.
//! - `datatype`: 2 (uint8), 4 (int16), 512 (uint16) and 16 (float32) as
//!   they are; 256 (int8) read as int16 (exactly), 8 (int32), 768 (uint32),
//!   1024 (int64), 1280 (uint64) and 64 (float64) as float32 (rounded to
//!   the nearest, with a note), a block at a time.
//! - `dim[0]` must be 3, or more with every extra dimension equal to 1 (e.g.
//!   a 4-D file with a single time point).
//! - `pixdim[1..=3]` is the spacing (absolute value; 0 or non-finite reads
//!   as 1), in the file's units (`xyzt_units` is not applied).
//! - The origin is `qoffset_x/y/z` when `qform_code > 0`, else the
//!   translation column `srow_x/y/z[3]` when `sform_code > 0`, else 0. The
//!   rotation part of either transform is ignored: the voxels keep the
//!   file's order (no reorientation).
//! - `scl_slope`/`scl_inter` are applied when the slope is finite, non-zero
//!   and the pair is not (1, 0). The volume's sample type then becomes
//!   [`SampleType::F32`]: the scaled values are no longer integers of the
//!   file's type, so the u8/u16 normalisation range would be wrong for them.
//! - Float data with NaN or ±Inf (also after scaling) is refused (see
//!   [`crate::input`]).
//! - The data must fill the file exactly from `vox_offset` to its end.

use super::disk_type::{name_of, typed_stream, DiskType, TypeNames, TypedSamples};
use super::{byte_count, decode_samples, size_mismatch_of};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use std::io::Read;
use std::path::Path;

/// The size of a NIfTI-1 header.
pub const HEADER_SIZE: usize = 348;

/// The `datatype` codes tetralod reads, by their NIfTI names.
const DATATYPES: &TypeNames = &[
    ("uint8", DiskType::Sample(SampleType::U8)),
    ("int16", DiskType::Sample(SampleType::I16)),
    ("uint16", DiskType::Sample(SampleType::U16)),
    ("float32", DiskType::Sample(SampleType::F32)),
    ("int8", DiskType::I8),
    ("int32", DiskType::I32),
    ("uint32", DiskType::U32),
    ("int64", DiskType::I64),
    ("uint64", DiskType::U64),
    ("float64", DiskType::F64),
];

/// The NIfTI name of `ty`.
fn type_name(ty: DiskType) -> &'static str {
    name_of(DATATYPES, ty)
}

/// The bytes of the voxels of a header (dims and type), refusing overflow.
fn voxel_bytes(path: &Path, h: &NiftiHeader) -> Result<u64> {
    byte_count(path, h.dims, h.ty.volume_type())?;
    Ok(h.dims.iter().map(|&n| n as u64).product::<u64>() * h.ty.bytes() as u64)
}

/// Reads a `.nii` or `.nii.gz` volume.
pub fn read_nifti(path: &Path) -> Result<Volume> {
    let file = crate::regular_file::read(path)?;
    let bytes = if file.starts_with(&[0x1f, 0x8b]) {
        inflate_bounded(path, &file)?
    } else {
        file
    };
    parse(path, &bytes)
}

/// Inflates a `.nii.gz` no further than its header says it holds: the
/// header first, then the voxels up to their end plus one byte (to tell a
/// file that is too long), so a small file claiming little cannot inflate
/// to fill memory.
fn inflate_bounded(path: &Path, file: &[u8]) -> Result<Vec<u8>> {
    let gz =
        |e: std::io::Error| Error::format(path, format!("gzip data cannot be decompressed: {e}"));
    let mut decoder = flate2::read::MultiGzDecoder::new(file);
    let mut out = Vec::new();
    (&mut decoder)
        .take(HEADER_SIZE as u64)
        .read_to_end(&mut out)
        .map_err(gz)?;
    if out.len() < HEADER_SIZE {
        // Too short to hold a header: `parse` says so.
        return Ok(out);
    }
    let h = parse_header(path, &out)?;
    let end = (h.offset as u64).saturating_add(voxel_bytes(path, &h)?);
    decoder
        .take(end.saturating_add(1).saturating_sub(out.len() as u64))
        .read_to_end(&mut out)
        .map_err(gz)?;
    Ok(out)
}

/// What the header says: everything but the voxels.
pub(crate) struct NiftiHeader {
    pub dims: [usize; 3],
    /// The type on disk.
    pub ty: DiskType,
    pub big_endian: bool,
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    /// Where the voxels start.
    pub offset: usize,
    /// `(scl_slope, scl_inter)` when they are applied.
    pub scale: Option<(f64, f64)>,
}

impl NiftiHeader {
    /// The sample type of the volume read: f32 once scaled.
    pub fn volume_type(&self) -> SampleType {
        if self.scale.is_some() {
            SampleType::F32
        } else {
            self.ty.volume_type()
        }
    }

    /// Decodes voxel bytes (converted to the volume's type) and applies the
    /// scaling.
    pub fn samples(&self, bytes: &[u8]) -> Vec<f32> {
        let mut data = match self.ty {
            DiskType::Sample(t) => decode_samples(bytes, t, self.big_endian),
            ty => ty.to_f32(bytes, self.big_endian),
        };
        if let Some((slope, inter)) = self.scale {
            use rayon::prelude::*;
            data.par_iter_mut()
                .for_each(|v| *v = (*v as f64 * slope + inter) as f32);
        }
        data
    }
}

fn parse(path: &Path, b: &[u8]) -> Result<Volume> {
    let h = parse_header(path, b)?;
    let fmt = |m: String| Error::format(path, m);
    let (dims, ty, offset) = (h.dims, h.ty, h.offset);
    let expected = voxel_bytes(path, &h)?;
    let available = b.len().saturating_sub(offset) as u64;
    if b.len() < offset || available != expected {
        return Err(fmt(size_mismatch_of(
            &format!("voxel data after vox_offset {offset}"),
            dims,
            type_name(ty),
            expected,
            available,
        )));
    }
    let data = h.samples(&b[offset..]);
    let mut volume =
        super::volume_from_samples(path, dims, h.volume_type(), data, h.spacing, h.origin)?;
    volume.conversion = ty.conversion(type_name(ty));
    Ok(volume)
}

/// Parses the header at the start of `b` (at least its 348 bytes).
pub(crate) fn parse_header(path: &Path, b: &[u8]) -> Result<NiftiHeader> {
    let fmt = |m: String| Error::format(path, m);
    if b.len() < HEADER_SIZE {
        return Err(fmt(format!(
            "not a NIfTI-1 file: {} bytes, shorter than the {HEADER_SIZE}-byte header",
            b.len()
        )));
    }
    let size_le = i32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let size_be = i32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    let big = if size_le == HEADER_SIZE as i32 {
        false
    } else if size_be == HEADER_SIZE as i32 {
        true
    } else if size_le == 540 || size_be == 540 {
        return Err(fmt(
            "NIfTI-2 files are not supported (sizeof_hdr 540)".into()
        ));
    } else {
        return Err(fmt(format!(
            "not a NIfTI-1 file: sizeof_hdr is {size_le} (must be 348)"
        )));
    };
    let i16_at = |o: usize| {
        let v = [b[o], b[o + 1]];
        if big {
            i16::from_be_bytes(v)
        } else {
            i16::from_le_bytes(v)
        }
    };
    let f32_at = |o: usize| {
        let v = [b[o], b[o + 1], b[o + 2], b[o + 3]];
        if big {
            f32::from_be_bytes(v)
        } else {
            f32::from_le_bytes(v)
        }
    };

    let magic = &b[344..348];
    match magic {
        b"n+1\0" => {}
        b"ni1\0" => {
            return Err(fmt(
                "magic `ni1`: the two-file (.hdr/.img) NIfTI-1 form is not supported; \
                 only single-file `n+1` files are"
                    .into(),
            ))
        }
        _ => {
            return Err(fmt(format!(
                "not a NIfTI-1 single file: magic is {:?}, expected \"n+1\\0\"",
                String::from_utf8_lossy(magic)
            )))
        }
    }

    let dim: Vec<i16> = (0..8).map(|i| i16_at(40 + 2 * i)).collect();
    let ndim = dim[0];
    if !(3..=7).contains(&ndim) || dim[4..=ndim as usize].iter().any(|&d| d != 1) {
        return Err(fmt(format!(
            "field `dim`: {dim:?} is not a 3-D volume (dim[0] must be 3, or more with \
             every extra dimension 1)"
        )));
    }
    if dim[1..4].iter().any(|&d| d < 1) {
        return Err(fmt(format!(
            "field `dim`: sizes {} {} {} must be positive",
            dim[1], dim[2], dim[3]
        )));
    }
    let dims = [dim[1] as usize, dim[2] as usize, dim[3] as usize];

    let datatype = i16_at(70);
    let ty = match datatype {
        2 | 4 | 512 | 16 | 256 | 8 | 768 | 1024 | 1280 | 64 => {
            super::disk_type::type_named(DATATYPES, datatype_name(datatype))
                .expect("a datatype of the table")
        }
        other => {
            return Err(fmt(format!(
                "field `datatype`: {other} ({}) is not supported; supported are 2 (uint8), \
                 4 (int16), 512 (uint16), 16 (float32), 256 (int8, read as int16), and 8 \
                 (int32), 768 (uint32), 1024 (int64), 1280 (uint64) and 64 (float64), read \
                 as float32",
                datatype_name(other)
            )))
        }
    };

    let mut spacing = [1.0f64; 3];
    for (axis, s) in spacing.iter_mut().enumerate() {
        let p = (f32_at(76 + 4 * (axis + 1)) as f64).abs();
        if p.is_finite() && p > 0.0 {
            *s = p;
        }
    }

    let vox_offset = f32_at(108);
    // Below 2^53 the offset converts to a byte count exactly.
    let addressable = vox_offset < (1u64 << 53) as f32;
    if !(vox_offset >= HEADER_SIZE as f32 && addressable && vox_offset.fract() == 0.0) {
        return Err(fmt(format!(
            "field `vox_offset`: {vox_offset:e} must be a whole number from {HEADER_SIZE} to 2^53"
        )));
    }
    let offset = vox_offset as usize;

    let slope = f32_at(112) as f64;
    let inter = f32_at(116) as f64;
    let scale = slope.is_finite() && slope != 0.0 && !(slope == 1.0 && inter == 0.0);
    if scale && !inter.is_finite() {
        return Err(fmt(format!("field `scl_inter`: {inter} is not finite")));
    }

    let qform_code = i16_at(252);
    let sform_code = i16_at(254);
    let origin = if qform_code > 0 {
        [f32_at(268), f32_at(272), f32_at(276)]
    } else if sform_code > 0 {
        [f32_at(280 + 12), f32_at(296 + 12), f32_at(312 + 12)]
    } else {
        [0.0; 3]
    };
    let origin = origin.map(|c| c as f64);
    if origin.iter().any(|c| !c.is_finite()) {
        return Err(fmt(format!("origin {origin:?} is not finite")));
    }

    Ok(NiftiHeader {
        dims,
        ty,
        big_endian: big,
        spacing,
        origin,
        offset,
        scale: scale.then_some((slope, inter)),
    })
}

fn datatype_name(code: i16) -> &'static str {
    match code {
        1 => "binary",
        2 => "uint8",
        4 => "int16",
        8 => "int32",
        16 => "float32",
        32 => "complex64",
        64 => "float64",
        128 => "rgb24",
        256 => "int8",
        512 => "uint16",
        768 => "uint32",
        1024 => "int64",
        1280 => "uint64",
        1536 => "float128",
        1792 => "complex128",
        2048 => "complex256",
        2304 => "rgba32",
        _ => "unknown",
    }
}

/// Opens the voxels of a `.nii` or `.nii.gz` file as a stream, reading only
/// its header. An uncompressed file is checked for its exact size here, a
/// compressed one as it is read ([`crate::store::streaming::FileSlices`]).
pub(crate) fn open_sample_stream(path: &Path) -> Result<super::SampleStream> {
    let (mut reader, compressed, file_len) = super::open_maybe_gzip(path)?;
    let gz = |e| super::gzip_read_error(path, compressed, e);
    let mut header = Vec::with_capacity(HEADER_SIZE);
    (&mut reader)
        .take(HEADER_SIZE as u64)
        .read_to_end(&mut header)
        .map_err(gz)?;
    let h = parse_header(path, &header)?;
    let expected = voxel_bytes(path, &h)?;
    let name = type_name(h.ty);
    let what = format!("voxel data after vox_offset {}", h.offset);
    if !compressed {
        let available = file_len.saturating_sub(h.offset as u64);
        if file_len < h.offset as u64 || available != expected {
            return Err(Error::format(
                path,
                size_mismatch_of(&what, h.dims, name, expected, available),
            ));
        }
    }
    let gap = (h.offset - HEADER_SIZE) as u64;
    let skipped = std::io::copy(&mut (&mut reader).take(gap), &mut std::io::sink()).map_err(gz)?;
    if skipped < gap {
        return Err(Error::format(
            path,
            size_mismatch_of(&what, h.dims, name, expected, 0),
        ));
    }
    let samples = TypedSamples {
        data_path: path.to_path_buf(),
        dims: h.dims,
        ty: h.ty,
        type_name: name,
        big_endian: h.big_endian,
        spacing: h.spacing,
        origin: h.origin,
        scale: h.scale,
        compressed,
        what,
    };
    Ok(typed_stream(reader, samples))
}
