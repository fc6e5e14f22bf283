//! MRC and CCP4 maps (`.mrc`, `.map`, `.ccp4`, `.rec`; also gzipped, as
//! EMDB distributes them): the density maps and tomograms of cryo-EM and
//! crystallography, as MRC2014 describes them.
//!
//! - The 1024-byte header, then `NSYMBT` bytes of extended header, then
//!   the samples, columns fastest, exactly filling the rest of the file.
//!   Byte order from the machine stamp (`0x44` little-, `0x11` big-endian;
//!   without one, the order in which `MODE` and the sizes make sense).
//! - `MODE` 0 (int8, read as i16), 1 (int16), 2 (float32), 6 (uint16) and
//!   12 (float16, read as float32 exactly).
//! - Spacing along the file's axes: cell length / sampling (`CELLA / MX`,
//!   … of the axis `MAPC`, `MAPR`, `MAPS` name), 1 where either is not
//!   positive; origin `ORIGIN` when any of it is non-zero, else the start
//!   indices (`NCSTART`, …) times the spacing. The samples keep the file's
//!   order (columns, rows, sections), as every reader's do.
//!
//! Complex and 4-bit modes, sizes that are not positive, a permutation
//! `MAPC MAPR MAPS` that is not one, and data of another size are
//! [`Error::Format`] errors naming the file and the field; float data with
//! NaN or ±Inf is refused (see [`crate::input`]).

use super::disk_type::{name_of, typed_stream, DiskType, TypeNames, TypedSamples};
use super::{size_mismatch_of, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use std::io::Read;
use std::path::Path;

/// The size of the main header.
const HEADER_SIZE: usize = 1024;

/// The modes tetralod reads, by MRC2014's names.
const MODES: &TypeNames = &[
    ("int8 (mode 0)", DiskType::I8),
    ("int16 (mode 1)", DiskType::Sample(SampleType::I16)),
    ("float32 (mode 2)", DiskType::Sample(SampleType::F32)),
    ("uint16 (mode 6)", DiskType::Sample(SampleType::U16)),
    ("float16 (mode 12)", DiskType::F16),
];

/// Reads an MRC or CCP4 map.
pub fn read_mrc(path: &Path) -> Result<Volume> {
    super::volume_from_stream(open_sample_stream(path)?)
}

/// What the header says, checked.
#[derive(Debug, PartialEq)]
struct MrcHeader {
    /// Samples along columns, rows, sections.
    dims: [usize; 3],
    ty: DiskType,
    big_endian: bool,
    spacing: [f64; 3],
    origin: [f64; 3],
    /// Bytes before the samples.
    data_start: u64,
}

/// Opens an MRC map's samples as a stream positioned at the first sample
/// (through a gzip decoder when the file is gzipped), reading only its
/// header; an uncompressed file's size is checked here.
pub(crate) fn open_sample_stream(path: &Path) -> Result<SampleStream> {
    let (mut reader, compressed, length) = super::open_maybe_gzip(path)?;
    let gz = |e| super::gzip_read_error(path, compressed, e);
    let mut head = Vec::with_capacity(HEADER_SIZE);
    (&mut reader)
        .take(HEADER_SIZE as u64)
        .read_to_end(&mut head)
        .map_err(gz)?;
    let h = parse_header(path, &head)?;
    let name = name_of(MODES, h.ty);
    let expected = h.ty.file_bytes(path, h.dims)?;
    let what = format!("voxel data after {} header bytes", h.data_start);
    if !compressed {
        let found = length.saturating_sub(h.data_start);
        if length < h.data_start || found != expected {
            let m = size_mismatch_of(&what, h.dims, name, expected, found);
            return Err(Error::format(path, m));
        }
    }
    let gap = h.data_start - HEADER_SIZE as u64;
    let skipped = std::io::copy(&mut (&mut reader).take(gap), &mut std::io::sink()).map_err(gz)?;
    if skipped < gap {
        return Err(Error::format(
            path,
            format!("the file ends inside its extended header ({skipped} of {gap} bytes)"),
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
        scale: None,
        compressed,
        what,
    };
    Ok(typed_stream(reader, samples))
}

/// The mode's type, if tetralod reads it.
fn mode_type(mode: i32) -> Option<DiskType> {
    let name = match mode {
        0 => "int8 (mode 0)",
        1 => "int16 (mode 1)",
        2 => "float32 (mode 2)",
        6 => "uint16 (mode 6)",
        12 => "float16 (mode 12)",
        _ => return None,
    };
    super::disk_type::type_named(MODES, name)
}

/// Parses the 1024-byte header at the start of `b`.
fn parse_header(path: &Path, b: &[u8]) -> Result<MrcHeader> {
    let bad = |m: String| Error::format(path, m);
    if b.len() < HEADER_SIZE {
        return Err(bad(format!(
            "not an MRC map: {} bytes, shorter than the {HEADER_SIZE}-byte header",
            b.len()
        )));
    }
    let word = |i: usize, big: bool| {
        let w: [u8; 4] = b[4 * i..4 * i + 4].try_into().expect("4 bytes");
        if big {
            u32::from_be_bytes(w)
        } else {
            u32::from_le_bytes(w)
        }
    };
    // The byte order: the machine stamp's, else the one in which the mode
    // is one MRC defines.
    let big = match b[212] {
        0x44 => false,
        0x11 => true,
        _ => {
            let plausible = |big: bool| (word(3, big) as i32) >= 0 && (word(3, big) as i32) < 1024;
            !plausible(false) && plausible(true)
        }
    };
    let int = |i: usize| word(i, big) as i32;
    let float = |i: usize| f32::from_bits(word(i, big)) as f64;
    let sizes = [int(0), int(1), int(2)];
    if sizes.iter().any(|&n| n < 1) {
        return Err(bad(format!(
            "NX NY NZ {} {} {} are not positive sizes (not an MRC map?)",
            sizes[0], sizes[1], sizes[2]
        )));
    }
    let dims = sizes.map(|n| n as usize);
    let mode = int(3);
    let ty = mode_type(mode).ok_or_else(|| {
        let what = match mode {
            3 | 4 => "complex samples",
            101 => "4-bit samples",
            _ => "not an MRC mode",
        };
        bad(format!(
            "MODE {mode} ({what}) unsupported; supported are 0 (int8, read as int16), 1 (int16), \
             2 (float32), 6 (uint16) and 12 (float16, read as float32)"
        ))
    })?;
    // A header without a mapping (all zero) is read as columns = X.
    let axes = match [int(16), int(17), int(18)] {
        [0, 0, 0] => [1, 2, 3],
        given => given,
    };
    let mut sorted = axes;
    sorted.sort_unstable();
    if sorted != [1, 2, 3] {
        return Err(bad(format!(
            "MAPC MAPR MAPS {} {} {} is not a permutation of 1 2 3",
            axes[0], axes[1], axes[2]
        )));
    }
    // Per file axis: the physical axis it runs along.
    let physical = axes.map(|a| (a - 1) as usize);
    let spacing = physical.map(|p| {
        let (cell, samples) = (float(10 + p), int(7 + p));
        let s = cell / samples as f64;
        if cell.is_finite() && cell > 0.0 && samples > 0 && s.is_finite() {
            s
        } else {
            1.0
        }
    });
    let origin_xyz = [float(49), float(50), float(51)];
    if origin_xyz.iter().any(|c| !c.is_finite()) {
        return Err(bad(format!("ORIGIN {origin_xyz:?} is not finite")));
    }
    let origin = if origin_xyz != [0.0; 3] {
        physical.map(|p| origin_xyz[p])
    } else {
        std::array::from_fn(|i| int(4 + i) as f64 * spacing[i])
    };
    let extended = int(23);
    if extended < 0 {
        return Err(bad(format!("NSYMBT {extended} is negative")));
    }
    Ok(MrcHeader {
        dims,
        ty,
        big_endian: big,
        spacing,
        origin,
        data_start: HEADER_SIZE as u64 + extended as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A header of `words` (index, value) over zeros, with the `MAP `
    /// signature and a little-endian stamp.
    fn header(words: &[(usize, u32)]) -> Vec<u8> {
        let mut b = vec![0u8; HEADER_SIZE];
        for &(i, v) in words {
            b[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
        }
        b[208..212].copy_from_slice(b"MAP ");
        b[212] = 0x44;
        b
    }

    fn parse(b: &[u8]) -> Result<MrcHeader> {
        parse_header(Path::new("m.mrc"), b)
    }

    /// Spacing is cell / sampling along each file axis's physical axis,
    /// the origin ORIGIN (permuted the same way) or the start indices
    /// times the spacing; the extended header moves the samples.
    #[test]
    fn headers_give_spacing_origin_and_start() {
        let f = |x: f32| x.to_bits();
        let mut words = vec![(0, 4), (1, 5), (2, 6), (3, 2), (7, 8), (8, 10), (9, 12)];
        words.extend([(10, f(4.0)), (11, f(5.0)), (12, f(3.0))]);
        words.extend([(4, (-2i32) as u32), (5, 1), (6, 3), (23, 80)]);
        let h = parse(&header(&words)).unwrap();
        assert_eq!(h.dims, [4, 5, 6]);
        assert_eq!(h.ty, DiskType::Sample(SampleType::F32));
        assert_eq!(h.spacing, [0.5, 0.5, 0.25]);
        assert_eq!(h.origin, [-1.0, 0.5, 0.75]);
        assert_eq!(h.data_start, 1104);
        // Columns along Z, rows along X, sections along Y.
        words.extend([
            (16, 3),
            (17, 1),
            (18, 2),
            (49, f(10.0)),
            (50, f(20.0)),
            (51, f(30.0)),
        ]);
        let h = parse(&header(&words)).unwrap();
        assert_eq!(h.spacing, [0.25, 0.5, 0.5]);
        assert_eq!(h.origin, [30.0, 10.0, 20.0]);
        // Big-endian, told by the stamp.
        let mut big = header(&[]);
        for (i, v) in [(0, 2u32), (1, 2), (2, 2), (3, 1)] {
            big[4 * i..4 * i + 4].copy_from_slice(&v.to_be_bytes());
        }
        big[212] = 0x11;
        let h = parse(&big).unwrap();
        assert!(h.big_endian && h.dims == [2, 2, 2]);
        assert_eq!(h.spacing, [1.0; 3]);
    }

    #[test]
    fn bad_headers_name_the_field() {
        let base = [(0, 2u32), (1, 2), (2, 2)];
        let cases: [(&[(usize, u32)], &str); 5] = [
            (&[(3, 4)], "MODE 4 (complex"),
            (&[(3, 101)], "4-bit"),
            (&[(3, 2), (1, 0)], "positive"),
            (&[(3, 2), (16, 1), (17, 1), (18, 3)], "MAPC"),
            (&[(3, 2), (23, (-5i32) as u32)], "NSYMBT"),
        ];
        for (extra, needle) in cases {
            let mut words = base.to_vec();
            words.extend_from_slice(extra);
            let m = parse(&header(&words)).unwrap_err().to_string();
            assert!(m.contains(needle) && m.contains("m.mrc"), "{m}");
        }
        let m = parse(&[0u8; 100]).unwrap_err().to_string();
        assert!(m.contains("1024"), "{m}");
    }
}
