//! Legacy VTK files (`.vtk`) holding a regular grid: `DATASET
//! STRUCTURED_POINTS` with its first point-data `SCALARS`, as VTK's
//! `vtkStructuredPointsWriter` and many simulation codes write them.
//!
//! - Line 1 `# vtk DataFile Version …`, line 2 a title (ignored), line 3
//!   `ASCII` or `BINARY` (binary samples are big-endian, as the format says);
//!   keywords in any case.
//! - `DIMENSIONS nx ny nz` (required), `ORIGIN`, `SPACING` (also
//!   `ASPECT_RATIO`; positive), in any order, then `POINT_DATA n` with `n`
//!   the grid's point count, then `SCALARS name type [1]` and an optional
//!   `LOOKUP_TABLE` line, or `COLOR_SCALARS name 1` (how VTK writes
//!   unsigned-char scalars: bytes in a binary file, values / 255 in an
//!   ASCII one, read back as u8); the samples follow.
//! - Types: `unsigned_char` (u8), `short` (i16), `unsigned_short` (u16) and
//!   `float` (f32) as they are; `char` and `signed_char` read as i16
//!   (exactly), `int`,
//!   `unsigned_int` and `double` as f32 (rounded to the nearest, with a
//!   note; a double beyond f32's range is refused as non-finite).
//! - What follows the samples (more attributes, other arrays) is not read,
//!   but must be nothing or a keyword line, so that a file cut short or with
//!   a wrong count is told apart.
//!
//! Other datasets (`POLYDATA`, `RECTILINEAR_GRID`, …), cell data or field
//! data before the point scalars, vectors, several components, `bit` and
//! 64-bit types are [`Error::Format`] errors naming the file and the line.
//! Float data with NaN or ±Inf is refused (see [`crate::input`]).

use super::disk_type::{name_of, type_named, typed_stream, DiskType, TypedSamples};
use super::{quoted, size_mismatch_of, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// The types of `SCALARS` tetralod reads.
const SCALAR_TYPES: [(&str, DiskType); 9] = [
    ("unsigned_char", DiskType::Sample(SampleType::U8)),
    ("short", DiskType::Sample(SampleType::I16)),
    ("unsigned_short", DiskType::Sample(SampleType::U16)),
    ("float", DiskType::Sample(SampleType::F32)),
    ("char", DiskType::I8),
    ("signed_char", DiskType::I8),
    ("int", DiskType::I32),
    ("unsigned_int", DiskType::U32),
    ("double", DiskType::F64),
];

/// The VTK name of `ty`.
fn type_name(ty: DiskType) -> &'static str {
    name_of(&SCALAR_TYPES, ty)
}

/// Reads a legacy `.vtk` structured-points volume.
pub fn read_vtk(path: &Path) -> Result<Volume> {
    let mut file = crate::regular_file::open(path)?;
    let h = read_header(path, &mut file)?;
    if h.binary {
        return super::volume_from_stream(binary_stream(path, file, &h)?);
    }
    file.seek(SeekFrom::Start(h.data_start as u64))
        .map_err(|e| Error::io(path, e))?;
    let mut text = Vec::new();
    file.read_to_end(&mut text)
        .map_err(|e| Error::io(path, e))?;
    let data = ascii_samples(path, &h, &text)?;
    let mut volume =
        super::volume_from_samples(path, h.dims, h.ty.volume_type(), data, h.spacing, h.origin)?;
    volume.conversion = h.ty.conversion(type_name(h.ty));
    Ok(volume)
}

/// Opens a binary legacy VTK file's samples as a stream positioned at the
/// first sample, reading only its header (`None` for ASCII data, which is
/// read whole). Sizes are checked here.
pub(crate) fn open_sample_stream(path: &Path) -> Result<Option<SampleStream>> {
    let mut file = crate::regular_file::open(path)?;
    let h = read_header(path, &mut file)?;
    if !h.binary {
        return Ok(None);
    }
    binary_stream(path, file, &h).map(Some)
}

/// What a legacy VTK header says, checked.
#[derive(Debug)]
struct VtkHeader {
    binary: bool,
    dims: [usize; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
    ty: DiskType,
    /// `COLOR_SCALARS`: ASCII values are bytes / 255.
    color: bool,
    /// Where the samples start in the file.
    data_start: usize,
}

/// The header at the beginning of `file`, read through the samples' first
/// byte (at most the header limit); fails if the file ends first.
fn read_header(path: &Path, file: &mut impl Read) -> Result<VtkHeader> {
    let mut out = Vec::new();
    loop {
        // Reads that double what is held, so that the header is parsed a
        // few times, not once per block.
        let want = out.len().max(8192);
        let n = (&mut *file)
            .take(want as u64)
            .read_to_end(&mut out)
            .map_err(|e| Error::io(path, e))?;
        let limit = crate::limits::MAX_HEADER_BYTES;
        if out.len() > limit {
            out.truncate(limit);
        }
        if let Some(header) = parse_header(path, &out)? {
            return Ok(header);
        }
        if n == 0 || out.len() == limit {
            return Err(Error::format(
                path,
                if out.len() == limit {
                    format!("no point SCALARS in the first {limit} bytes: the header is too long")
                } else {
                    "the file ends before its point SCALARS and their samples".into()
                },
            ));
        }
    }
}

/// The line of `bytes` that starts at `at`, without its `\n` (or `\r\n`),
/// and the offset after it; `None` while the line has no end.
fn next_line(bytes: &[u8], at: usize) -> Option<(&[u8], usize)> {
    let i = bytes[at..].iter().position(|&b| b == b'\n')?;
    let line = &bytes[at..at + i];
    Some((line.strip_suffix(b"\r").unwrap_or(line), at + i + 1))
}

/// Parses the header at the start of `bytes`: `None` while the bytes end
/// before the samples' start.
fn parse_header(path: &Path, bytes: &[u8]) -> Result<Option<VtkHeader>> {
    let fmt = |m: String| Error::format(path, m);
    let text = |line: &[u8], what: &str| -> Result<String> {
        std::str::from_utf8(line)
            .map(|s| s.trim().to_string())
            .map_err(|_| fmt(format!("the {what} line is not text")))
    };
    let Some((first, at)) = next_line(bytes, 0) else {
        return Ok(None);
    };
    const MAGIC: &[u8] = b"# vtk datafile version";
    if first.len() < MAGIC.len() || !first[..MAGIC.len()].eq_ignore_ascii_case(MAGIC) {
        return Err(fmt(
            "not a legacy VTK file: the first line is not `# vtk DataFile Version …`".into(),
        ));
    }
    // The title: anything.
    let Some((_, at)) = next_line(bytes, at) else {
        return Ok(None);
    };
    let Some((mode, mut at)) = next_line(bytes, at) else {
        return Ok(None);
    };
    let binary = match text(mode, "third")?.to_ascii_uppercase().as_str() {
        "BINARY" => true,
        "ASCII" => false,
        other => {
            return Err(fmt(format!(
                "the third line is {}, neither ASCII nor BINARY",
                quoted(other)
            )))
        }
    };
    let (mut dims, mut spacing, mut origin) = (None, [1.0; 3], [0.0; 3]);
    let mut dataset = false;
    loop {
        let Some((line, next)) = next_line(bytes, at) else {
            return Ok(None);
        };
        at = next;
        let line = text(line, "header")?;
        let words: Vec<&str> = line.split_whitespace().collect();
        let Some(key) = words.first().map(|w| w.to_ascii_uppercase()) else {
            continue;
        };
        let triple = |positive: bool| -> Result<[f64; 3]> {
            super::three_numbers(words[1..].iter().copied(), positive).ok_or_else(|| {
                fmt(format!(
                    "{} is not {key} and three {} numbers",
                    quoted(&line),
                    if positive { "positive" } else { "finite" }
                ))
            })
        };
        match key.as_str() {
            "DATASET" if !dataset => {
                let kind = words.get(1).copied().unwrap_or("").to_ascii_uppercase();
                if kind != "STRUCTURED_POINTS" {
                    return Err(fmt(format!(
                        "DATASET {} unsupported; tetralod reads STRUCTURED_POINTS (regular \
                         grids)",
                        quoted(&kind)
                    )));
                }
                dataset = true;
            }
            _ if !dataset => {
                return Err(fmt(format!(
                    "{} where the DATASET line belongs",
                    quoted(&line)
                )))
            }
            "DIMENSIONS" => {
                let sizes = super::three_sizes(words[1..].iter().copied());
                dims = Some(sizes.ok_or_else(|| {
                    fmt(format!(
                        "{} is not DIMENSIONS and three positive sizes",
                        quoted(&line)
                    ))
                })?);
            }
            "SPACING" | "ASPECT_RATIO" => spacing = triple(true)?,
            "ORIGIN" => origin = triple(false)?,
            "POINT_DATA" => {
                let Some(dims) = dims else {
                    return Err(fmt("POINT_DATA before DIMENSIONS".into()));
                };
                let count = words.get(1).and_then(|w| w.parse::<u64>().ok());
                let points = dims.iter().map(|&n| n as u64).product::<u64>();
                if count != Some(points) {
                    return Err(fmt(format!(
                        "{} does not count the {}x{}x{} grid's {points} points",
                        quoted(&line),
                        dims[0],
                        dims[1],
                        dims[2]
                    )));
                }
                return scalars(path, bytes, at, binary, dims, spacing, origin);
            }
            "CELL_DATA" | "FIELD" => {
                return Err(fmt(format!(
                    "{} before the point data: unsupported; write the point SCALARS first",
                    quoted(&line)
                )))
            }
            _ => return Err(fmt(format!("unexpected header line {}", quoted(&line)))),
        }
    }
}

/// The point data's `SCALARS` line from `at` on, and the samples' start.
fn scalars(
    path: &Path,
    bytes: &[u8],
    mut at: usize,
    binary: bool,
    dims: [usize; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
) -> Result<Option<VtkHeader>> {
    let fmt = |m: String| Error::format(path, m);
    let line = loop {
        let Some((line, next)) = next_line(bytes, at) else {
            return Ok(None);
        };
        at = next;
        let line = std::str::from_utf8(line)
            .map_err(|_| fmt("the line after POINT_DATA is not text".into()))?
            .trim();
        if !line.is_empty() {
            break line.to_string();
        }
    };
    let words: Vec<&str> = line.split_whitespace().collect();
    let color = words[0].eq_ignore_ascii_case("COLOR_SCALARS");
    if !color && !words[0].eq_ignore_ascii_case("SCALARS") {
        return Err(fmt(format!(
            "the point data begins with {}; tetralod reads SCALARS (one component)",
            quoted(&line)
        )));
    }
    let several = || {
        fmt(format!(
            "{}: several components unsupported; tetralod reads scalar volumes",
            quoted(&line)
        ))
    };
    let ty = if color {
        if words.get(2) != Some(&"1") || words.len() > 3 {
            return Err(several());
        }
        DiskType::Sample(SampleType::U8)
    } else {
        let ty = words
            .get(2)
            .map(|t| t.to_ascii_lowercase())
            .unwrap_or_default();
        let Some(ty) = type_named(&SCALAR_TYPES, &ty) else {
            return Err(fmt(format!(
                "SCALARS type {} unsupported; supported are unsigned_char, char, signed_char, \
                 short, unsigned_short, float, and int, unsigned_int and double read as float32",
                quoted(&ty)
            )));
        };
        if words.get(3).is_some_and(|&n| n != "1") || words.len() > 4 {
            return Err(several());
        }
        ty
    };
    // An optional LOOKUP_TABLE line; the samples start after it (or here).
    const TABLE: &[u8] = b"LOOKUP_TABLE";
    let rest = &bytes[at..];
    let starts_table = rest
        .iter()
        .zip(TABLE)
        .all(|(a, b)| a.eq_ignore_ascii_case(b));
    if rest.len() < TABLE.len() && starts_table {
        // Too few bytes to tell.
        return Ok(None);
    }
    let data_start = if starts_table {
        match next_line(bytes, at) {
            Some((_, next)) => next,
            None => return Ok(None),
        }
    } else if rest.is_empty() {
        return Ok(None);
    } else {
        at
    };
    Ok(Some(VtkHeader {
        binary,
        dims,
        spacing,
        origin,
        ty,
        color,
        data_start,
    }))
}

/// The binary samples of `file` (header `h`) as a stream, their size and
/// what follows them checked.
fn binary_stream(path: &Path, mut file: std::fs::File, h: &VtkHeader) -> Result<SampleStream> {
    let io = |e: std::io::Error| Error::io(path, e);
    let expected = h.ty.file_bytes(path, h.dims)?;
    let start = h.data_start as u64;
    let left = file.metadata().map_err(io)?.len().saturating_sub(start);
    if left < expected {
        return Err(Error::format(
            path,
            size_mismatch_of("binary data", h.dims, type_name(h.ty), expected, left),
        ));
    }
    // What follows the samples: nothing, or (after white space) a keyword.
    file.seek(SeekFrom::Start(start + expected)).map_err(io)?;
    let mut tail = Vec::new();
    (&mut file).take(64).read_to_end(&mut tail).map_err(io)?;
    let after = tail.trim_ascii_start();
    if !after.is_empty() && !after[0].is_ascii_alphabetic() {
        return Err(Error::format(
            path,
            format!(
                "{}; what follows the samples is neither the end of the file nor a keyword \
                 (a wrong count or type?)",
                size_mismatch_of(
                    "binary data (at least)",
                    h.dims,
                    type_name(h.ty),
                    expected,
                    left
                )
            ),
        ));
    }
    file.seek(SeekFrom::Start(start)).map_err(io)?;
    let reader: Box<dyn Read + Send> =
        Box::new(BufReader::with_capacity(1 << 20, file).take(expected));
    let samples = TypedSamples {
        data_path: path.to_path_buf(),
        dims: h.dims,
        ty: h.ty,
        type_name: type_name(h.ty),
        big_endian: true,
        spacing: h.spacing,
        origin: h.origin,
        scale: None,
        compressed: false,
        what: "binary data".into(),
    };
    Ok(typed_stream(reader, samples))
}

/// The ASCII samples in `text` (from the samples' start): as many numbers
/// as points, each a value of the type, then nothing or a keyword.
fn ascii_samples(path: &Path, h: &VtkHeader, text: &[u8]) -> Result<Vec<f32>> {
    let tokens = text
        .split(|b| b.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
        .map(|t| std::str::from_utf8(t).unwrap_or("?"));
    let sample = |token: &str, mut v: f64| {
        if h.color {
            // A byte / 255, written with at least 6 digits: the byte is the
            // nearest multiple.
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::format(
                    path,
                    format!(
                        "ascii data: {} is not a COLOR_SCALARS value (0 to 1)",
                        quoted(token)
                    ),
                ));
            }
            v = (v * 255.0).round();
        }
        h.ty.holds(v)
            .then_some(v as f32)
            .ok_or_else(|| super::invalid_ascii_sample(path, token, type_name(h.ty)))
    };
    // More attributes may follow: a keyword.
    let keyword = |t: &str| t.as_bytes()[0].is_ascii_alphabetic();
    super::ascii_samples(path, h.dims, tokens, sample, keyword)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(text: &str) -> Result<Option<VtkHeader>> {
        parse_header(Path::new("g.vtk"), text.as_bytes())
    }

    /// The header `vtkStructuredPointsWriter` writes parses to what it says,
    /// the samples starting after the lookup table's line (or after the
    /// SCALARS line without one); a header cut anywhere asks for more.
    #[test]
    fn a_vtk_writers_header_parses() {
        let text = "# vtk DataFile Version 5.1\nvtk output\nBINARY\nDATASET STRUCTURED_POINTS\n\
                    DIMENSIONS 4 3 2\nSPACING 0.5 1 2\nORIGIN -1 0 3.5\nPOINT_DATA 24\n\
                    SCALARS ImageFile float 1\nLOOKUP_TABLE default\n";
        let h = header(&(text.to_string() + "\x00\x01")).unwrap().unwrap();
        assert!(h.binary);
        assert_eq!(h.dims, [4, 3, 2]);
        assert_eq!((h.spacing, h.origin), ([0.5, 1.0, 2.0], [-1.0, 0.0, 3.5]));
        assert_eq!(h.ty, DiskType::Sample(SampleType::F32));
        assert_eq!(h.data_start, text.len());
        for cut in 0..text.len() {
            assert!(header(&text[..cut]).unwrap().is_none(), "cut at {cut}");
        }
        let bare = "# vtk DataFile Version 2.0\nt\r\nascii\r\ndataset structured_points\r\n\
                    dimensions 2 2 2\r\naspect_ratio 1 1 1\r\npoint_data 8\r\nscalars v double\r\n";
        let h = header(&(bare.to_string() + "0 1 2 3 4 5 6 7\n"))
            .unwrap()
            .unwrap();
        assert!(!h.binary);
        assert_eq!((h.ty, h.data_start), (DiskType::F64, bare.len()));
    }

    /// Each refusal names its line.
    #[test]
    fn unsupported_headers_name_the_line() {
        let start = "# vtk DataFile Version 3.0\nt\nBINARY\n";
        let points = "DATASET STRUCTURED_POINTS\nDIMENSIONS 2 2 2\n";
        let cases = [
            (
                "# not vtk\nt\nBINARY\n".to_string(),
                "not a legacy VTK file",
            ),
            (
                "# vtk DataFile Version 3.0\nt\nHEX\n".into(),
                "neither ASCII nor BINARY",
            ),
            (format!("{start}DATASET POLYDATA\n"), "POLYDATA"),
            (format!("{start}DIMENSIONS 2 2 2\n"), "DATASET line"),
            (
                format!("{start}{points}CELL_DATA 1\n"),
                "before the point data",
            ),
            (
                format!("{start}{points}FIELD FieldData 1\n"),
                "before the point data",
            ),
            (format!("{start}{points}SPACING 1 0 1\n"), "positive"),
            (format!("{start}{points}ORIGIN 1 inf 1\n"), "finite"),
            (
                format!("{start}DATASET STRUCTURED_POINTS\nDIMENSIONS 2 0 2\n"),
                "DIMENSIONS",
            ),
            (
                format!("{start}DATASET STRUCTURED_POINTS\nPOINT_DATA 8\n"),
                "before DIMENSIONS",
            ),
            (format!("{start}{points}POINT_DATA 9\n"), "8 points"),
            (
                format!("{start}{points}POINT_DATA 8\nVECTORS v float\n"),
                "VECTORS",
            ),
            (
                format!("{start}{points}POINT_DATA 8\nSCALARS v long\n"),
                "long",
            ),
            (
                format!("{start}{points}POINT_DATA 8\nSCALARS v bit\n"),
                "bit",
            ),
            (
                format!("{start}{points}POINT_DATA 8\nSCALARS v float 3\n"),
                "components",
            ),
            (
                format!("{start}{points}EXTENT 0 1 0 1 0 1\n"),
                "unexpected header line",
            ),
        ];
        for (text, needle) in cases {
            let e = header(&(text.clone() + "LOOKUP_TABLE default\n\x00")).unwrap_err();
            assert!(matches!(e, Error::Format { .. }), "{text:?}: {e:?}");
            let m = e.to_string();
            assert!(m.contains(needle) && m.contains("g.vtk"), "{text:?}: {m}");
        }
    }
}
