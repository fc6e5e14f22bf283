//! NIfTI-1 and NIfTI-2 volumes: single files (`.nii`, and `.nii.gz` — gzip
//! is recognised by its magic bytes `1f 8b`, whatever the name) and
//! header/image pairs (`.hdr` beside `.img`, either gzipped; either file
//! may be named).
//!
//! - The header's version and byte order are found from `sizeof_hdr`: 348
//!   (NIfTI-1) or 540 (NIfTI-2) in one of the two orders. The magic must be
//!   `n+1` / `n+2` (a single file: the data starts at `vox_offset`, after
//!   the header) or `ni1` / `ni2` (a pair: the data is the `.img`, from
//!   `vox_offset`); a header without one (Analyze 7.5) is refused.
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
//! - The data must fill the file exactly from `vox_offset` to its end; a
//!   gzipped file is inflated no further than that end and one byte more.

use super::disk_type::{name_of, typed_stream, DiskType, TypeNames, TypedSamples};
use super::{size_mismatch_of, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use std::io::Read;
use std::path::{Path, PathBuf};

/// The size of a NIfTI-1 header.
pub const HEADER_SIZE: usize = 348;

/// The size of a NIfTI-2 header.
const HEADER_SIZE_2: usize = 540;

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

/// Reads a NIfTI volume: a `.nii` or `.nii.gz` file, or a `.hdr`/`.img`
/// pair.
pub fn read_nifti(path: &Path) -> Result<Volume> {
    super::volume_from_stream(open_sample_stream(path)?)
}

/// What the header says: everything but the voxels.
#[derive(Debug)]
struct NiftiHeader {
    /// Bytes of the header (348 or 540).
    size: usize,
    /// The data lie in a separate `.img` file.
    pair: bool,
    dims: [usize; 3],
    /// The type on disk.
    ty: DiskType,
    big_endian: bool,
    spacing: [f64; 3],
    origin: [f64; 3],
    /// Where the voxels start (in the data file).
    offset: u64,
    /// `(scl_slope, scl_inter)` when they are applied.
    scale: Option<(f64, f64)>,
}

/// The fields of either header version, before they are checked.
struct Fields {
    datatype: i16,
    dim: [i64; 8],
    pixdim: [f64; 3],
    /// As the file gives it (a float in NIfTI-1).
    vox_offset: f64,
    slope: f64,
    inter: f64,
    qform_code: i32,
    sform_code: i32,
    qoffset: [f64; 3],
    /// The translation column of the `srow` affine.
    srow_t: [f64; 3],
}

/// The version (the header's size) and byte order `sizeof_hdr` gives.
fn version_of(path: &Path, b: &[u8]) -> Result<(usize, bool)> {
    let fmt = |m: String| Error::format(path, m);
    if b.len() < 4 {
        return Err(fmt(format!(
            "not a NIfTI file: {} bytes, shorter than the {HEADER_SIZE}-byte header",
            b.len()
        )));
    }
    let w = [b[0], b[1], b[2], b[3]];
    let (le, be) = (i32::from_le_bytes(w), i32::from_be_bytes(w));
    for size in [HEADER_SIZE, HEADER_SIZE_2] {
        if le == size as i32 {
            return Ok((size, false));
        }
        if be == size as i32 {
            return Ok((size, true));
        }
    }
    Err(fmt(format!(
        "not a NIfTI file: sizeof_hdr is {le} (must be 348, or 540 for NIfTI-2)"
    )))
}

/// Parses the header at the start of `b` (all of its 348 or 540 bytes).
fn parse_header(path: &Path, b: &[u8]) -> Result<NiftiHeader> {
    let fmt = |m: String| Error::format(path, m);
    let (size, big) = version_of(path, b)?;
    if b.len() < size {
        return Err(fmt(format!(
            "not a NIfTI file: {} bytes, shorter than the {size}-byte header",
            b.len()
        )));
    }
    let bytes = |o: usize, n: usize| {
        let mut w = [0u8; 8];
        w[..n].copy_from_slice(&b[o..o + n]);
        if big {
            w[..n].reverse();
        }
        w
    };
    let i16_at = |o: usize| {
        let w = bytes(o, 2);
        i16::from_le_bytes([w[0], w[1]])
    };
    let i32_at = |o: usize| {
        let w = bytes(o, 4);
        i32::from_le_bytes([w[0], w[1], w[2], w[3]])
    };
    let f32_at = |o: usize| f32::from_bits(i32_at(o) as u32) as f64;
    let i64_at = |o: usize| i64::from_le_bytes(bytes(o, 8));
    let f64_at = |o: usize| f64::from_le_bytes(bytes(o, 8));
    let (magic, single, pair): (&[u8], &[u8], &[u8]) = if size == HEADER_SIZE {
        (&b[344..348], b"n+1\0", b"ni1\0")
    } else {
        (&b[4..12], b"n+2\0\r\n\x1a\n", b"ni2\0\r\n\x1a\n")
    };
    let is_pair = if magic == single {
        false
    } else if magic == pair {
        true
    } else if size == HEADER_SIZE && magic == [0; 4] {
        return Err(fmt(
            "an Analyze 7.5 header (no NIfTI magic): tetralod reads NIfTI-1 and NIfTI-2".into(),
        ));
    } else {
        return Err(fmt(format!(
            "not a NIfTI file: magic is {:?}, expected {:?} (a single file) or {:?} (a pair)",
            String::from_utf8_lossy(magic),
            String::from_utf8_lossy(single),
            String::from_utf8_lossy(pair)
        )));
    };
    let fields = if size == HEADER_SIZE {
        Fields {
            datatype: i16_at(70),
            dim: std::array::from_fn(|i| i16_at(40 + 2 * i) as i64),
            pixdim: std::array::from_fn(|i| f32_at(80 + 4 * i)),
            vox_offset: f32_at(108),
            slope: f32_at(112),
            inter: f32_at(116),
            qform_code: i16_at(252) as i32,
            sform_code: i16_at(254) as i32,
            qoffset: [f32_at(268), f32_at(272), f32_at(276)],
            srow_t: [f32_at(292), f32_at(308), f32_at(324)],
        }
    } else {
        Fields {
            datatype: i16_at(12),
            dim: std::array::from_fn(|i| i64_at(16 + 8 * i)),
            pixdim: std::array::from_fn(|i| f64_at(112 + 8 * i)),
            vox_offset: i64_at(168) as f64,
            slope: f64_at(176),
            inter: f64_at(184),
            qform_code: i32_at(344),
            sform_code: i32_at(348),
            qoffset: [f64_at(376), f64_at(384), f64_at(392)],
            srow_t: [f64_at(424), f64_at(456), f64_at(488)],
        }
    };
    checked(path, fields, size, is_pair, big)
}

/// The header `f` gives, checked.
fn checked(path: &Path, f: Fields, size: usize, pair: bool, big: bool) -> Result<NiftiHeader> {
    let fmt = |m: String| Error::format(path, m);
    let dim = f.dim;
    let ndim = dim[0];
    if !(3..=7).contains(&ndim) || dim[4..=ndim as usize].iter().any(|&d| d != 1) {
        return Err(fmt(format!(
            "field `dim`: {dim:?} is not a 3-D volume (dim[0] must be 3, or more with \
             every extra dimension 1)"
        )));
    }
    let sizes = [dim[1], dim[2], dim[3]].map(|d| usize::try_from(d).ok().filter(|&d| d >= 1));
    let [Some(x), Some(y), Some(z)] = sizes else {
        return Err(fmt(format!(
            "field `dim`: sizes {} {} {} must be positive",
            dim[1], dim[2], dim[3]
        )));
    };
    // The table holds the codes read, by their names.
    let ty = match super::disk_type::type_named(DATATYPES, datatype_name(f.datatype)) {
        Some(ty) => ty,
        None => {
            let other = f.datatype;
            return Err(fmt(format!(
                "field `datatype`: {other} ({}) is not supported; supported are 2 (uint8), \
                 4 (int16), 512 (uint16), 16 (float32), 256 (int8, read as int16), and 8 \
                 (int32), 768 (uint32), 1024 (int64), 1280 (uint64) and 64 (float64), read \
                 as float32",
                datatype_name(other)
            )));
        }
    };
    let spacing = f.pixdim.map(|p| {
        let p = p.abs();
        if p.is_finite() && p > 0.0 {
            p
        } else {
            1.0
        }
    });
    // A single file's data follow its header; a pair's start anywhere in
    // the image file. Below 2^53 the offset converts to a byte count exactly.
    let least = if pair { 0 } else { size };
    let v = f.vox_offset;
    if !(v >= least as f64 && v < (1u64 << 53) as f64 && v.fract() == 0.0) {
        return Err(fmt(format!(
            "field `vox_offset`: {:e} must be a whole number from {least} to 2^53",
            v as f32
        )));
    }
    let scale = f.slope.is_finite() && f.slope != 0.0 && !(f.slope == 1.0 && f.inter == 0.0);
    if scale && !f.inter.is_finite() {
        return Err(fmt(format!("field `scl_inter`: {} is not finite", f.inter)));
    }
    let origin = if f.qform_code > 0 {
        f.qoffset
    } else if f.sform_code > 0 {
        f.srow_t
    } else {
        [0.0; 3]
    };
    if origin.iter().any(|c| !c.is_finite()) {
        return Err(fmt(format!("origin {origin:?} is not finite")));
    }
    Ok(NiftiHeader {
        size,
        pair,
        dims: [x, y, z],
        ty,
        big_endian: big,
        spacing,
        origin,
        offset: v as u64,
        scale: scale.then_some((f.slope, f.inter)),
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

/// The header and image files of `path`: a single file is both (no image
/// file); a pair's `.hdr` and `.img` (either gzipped, the other found
/// beside it under the same stem).
fn pair_files(path: &Path) -> (PathBuf, Option<PathBuf>) {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let lower = name.to_ascii_lowercase();
    let base = lower.strip_suffix(".gz").unwrap_or(&lower);
    let (is_header, is_image) = (base.ends_with(".hdr"), base.ends_with(".img"));
    if !is_header && !is_image {
        return (path.to_path_buf(), None);
    }
    let stem = &name[..base.len() - 4];
    let beside = |ext: &str| {
        let names = [
            format!("{stem}{ext}"),
            format!("{stem}{ext}.gz"),
            format!("{stem}{}", ext.to_ascii_uppercase()),
        ];
        let found = names
            .iter()
            .map(|n| path.with_file_name(n))
            .find(|p| p.is_file());
        found.unwrap_or_else(|| path.with_file_name(format!("{stem}{ext}")))
    };
    if is_header {
        (path.to_path_buf(), Some(beside(".img")))
    } else {
        (beside(".hdr"), Some(path.to_path_buf()))
    }
}

/// Opens the voxels of a NIfTI volume as a stream, reading only its header.
/// An uncompressed data file is checked for its exact size here, a
/// compressed one as it is read ([`crate::store::streaming::FileSlices`]).
pub(crate) fn open_sample_stream(path: &Path) -> Result<SampleStream> {
    let (header_path, image) = pair_files(path);
    let (mut reader, gzipped, length) = super::open_maybe_gzip(&header_path)?;
    let gz = |e| super::gzip_read_error(&header_path, gzipped, e);
    let mut head = Vec::with_capacity(HEADER_SIZE_2);
    (&mut reader)
        .take(HEADER_SIZE as u64)
        .read_to_end(&mut head)
        .map_err(gz)?;
    if version_of(&header_path, &head)?.0 == HEADER_SIZE_2 {
        (&mut reader)
            .take((HEADER_SIZE_2 - HEADER_SIZE) as u64)
            .read_to_end(&mut head)
            .map_err(gz)?;
    }
    let h = parse_header(&header_path, &head)?;
    // The data: after the header, or the pair's image file.
    let (data_path, mut reader, gzipped, length, skip) = match (h.pair, image) {
        (false, None) => (
            header_path.clone(),
            reader,
            gzipped,
            length,
            h.offset - h.size as u64,
        ),
        (true, Some(img)) => {
            let (r, g, l) = super::open_maybe_gzip(&img)?;
            (img, r, g, l, h.offset)
        }
        (true, None) => {
            return Err(Error::format(
                &header_path,
                "the header of a NIfTI pair (magic `ni1`/`ni2`): name its .hdr or .img file",
            ))
        }
        (false, Some(_)) => {
            return Err(Error::format(
                &header_path,
                "a single-file NIfTI header (magic `n+1`/`n+2`) in a .hdr/.img file",
            ))
        }
    };
    let expected = h.ty.file_bytes(&data_path, h.dims)?;
    let name = type_name(h.ty);
    let what = format!("voxel data after vox_offset {}", h.offset);
    if !gzipped {
        let available = length.saturating_sub(h.offset);
        if length < h.offset || available != expected {
            let m = size_mismatch_of(&what, h.dims, name, expected, available);
            return Err(Error::format(&data_path, m));
        }
    }
    let gz = |e| super::gzip_read_error(&data_path, gzipped, e);
    let skipped = std::io::copy(&mut (&mut reader).take(skip), &mut std::io::sink()).map_err(gz)?;
    if skipped < skip {
        return Err(Error::format(
            &data_path,
            size_mismatch_of(&what, h.dims, name, expected, 0),
        ));
    }
    let samples = TypedSamples {
        data_path,
        dims: h.dims,
        ty: h.ty,
        type_name: name,
        big_endian: h.big_endian,
        spacing: h.spacing,
        origin: h.origin,
        scale: h.scale,
        compressed: gzipped,
        what,
    };
    Ok(typed_stream(reader, samples))
}
