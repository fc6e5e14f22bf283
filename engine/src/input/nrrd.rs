//! NRRD (<https://teem.sourceforge.net/nrrd/format.html>): `.nrrd` with the
//! data attached after the header's blank line, and `.nhdr` (or `.nrrd`)
//! headers whose `data file:` (also spelt `datafile:`) names a detached file,
//! relative to the header's folder unless absolute. The data file must be a
//! regular file inside the header's folder (links resolved): a header from
//! someone else could otherwise turn any readable file into a volume;
//! [`read_nrrd_with`] (`--data-anywhere`) lifts the folder rule.
//!
//! Supported fields:
//!
//! - `type`: `uchar`/`unsigned char`/`uint8`/`uint8_t` (u8), the C spellings
//!   of signed 16-bit (`short`, `short int`, `signed short`, `int16`,
//!   `int16_t`, ...; i16), of unsigned 16-bit (`ushort`, `unsigned short`,
//!   `uint16`, `uint16_t`, ...; u16) and `float` (f32);
//! - `dimension` (must be 3), `sizes`;
//! - `endian` (`little`/`big`; required for multi-byte samples);
//! - `encoding`: `raw`, `gzip`/`gz`, and `ascii`/`text`/`txt`;
//! - `spacings`, or `space directions`, whose vector lengths become the
//!   spacing (the vectors themselves are returned by [`read_nrrd_with_info`]);
//!   `space directions` wins when both are present;
//! - `space origin` (the world position of the first sample);
//! - `byte skip` (including −1 for raw data at the end of the file) and
//!   `line skip`. As the format specifies, `byte skip` applies to the
//!   decompressed stream for gzip.
//!
//! Other fields (`kinds`, `units`, key/value pairs, comments...) are ignored.
//! Unsupported types, encodings or dimensions are [`Error::Format`] errors
//! naming the file and the field. Float data with NaN or ±Inf is refused
//! (see [`crate::input`]).

use super::{byte_count, decode_samples, size_mismatch, voxel_count, write_f32_le};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use crate::store::atomic_write::write_atomically;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// What a NRRD header says beyond what [`Volume`] holds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NrrdInfo {
    /// The `space` field (e.g. `"left-posterior-superior"`), if any.
    pub space: Option<String>,
    /// The `space directions` vectors, one per axis (`None` for `none`).
    pub space_directions: Option<Vec<Option<Vec<f64>>>>,
    /// The detached data file, if the data was not attached.
    pub data_file: Option<PathBuf>,
}

/// Reads a `.nrrd` or `.nhdr` volume.
pub fn read_nrrd(path: &Path) -> Result<Volume> {
    read_nrrd_with(path, false)
}

/// [`read_nrrd`], reading a detached data file outside the header's folder
/// too when `data_anywhere` (see [`crate::input::ArraySelection`]).
pub fn read_nrrd_with(path: &Path, data_anywhere: bool) -> Result<Volume> {
    read_nrrd_channels_with(path, data_anywhere).and_then(|(v, _, channels)| {
        scalar(path, channels)?;
        Ok(v)
    })
}

/// Fails unless a NRRD of `channels` channels is a scalar volume.
fn scalar(path: &Path, channels: usize) -> Result<()> {
    if channels == 1 {
        Ok(())
    } else {
        Err(Error::format(
            path,
            format!("a {channels}-vector (colour) volume; read it as a colour volume (--rgb)"),
        ))
    }
}

const UNSUPPORTED_TYPE: &str =
    "unsupported sample type; supported are uchar/uint8, short/int16, ushort/uint16 and float";
const UNSUPPORTED_DIMENSION: &str =
    "unsupported dimension; supported are 3 (scalar volumes) and 4 with a first axis of size 3 (RGB)";
const UNSUPPORTED_ENCODING: &str = "unsupported encoding; supported are raw, gzip and ascii";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Raw,
    Gzip,
    Ascii,
}

/// Reads a `.nrrd` or `.nhdr` volume and the header fields that do not fit in
/// a [`Volume`].
pub fn read_nrrd_with_info(path: &Path) -> Result<(Volume, NrrdInfo)> {
    let (volume, info, channels) = read_nrrd_channels(path)?;
    scalar(path, channels)?;
    Ok((volume, info))
}

/// Reads a scalar NRRD or one with a leading 3-vector axis (`dimension: 4`,
/// `sizes: 3 X Y Z`, e.g. RGB colour): the volume of `X·channels × Y × Z`
/// samples with the channels interleaved (channel fastest), and the number
/// of channels (1 or 3). Spacing and directions are those of the 3 spatial
/// axes.
pub fn read_nrrd_channels(path: &Path) -> Result<(Volume, NrrdInfo, usize)> {
    read_nrrd_channels_with(path, false)
}

/// [`read_nrrd_channels`], reading a detached data file outside the
/// header's folder too when `data_anywhere`.
fn read_nrrd_channels_with(path: &Path, data_anywhere: bool) -> Result<(Volume, NrrdInfo, usize)> {
    let bytes = crate::regular_file::read(path)?;
    let NrrdHeader {
        dims,
        channels,
        spatial_dims,
        ty,
        big_endian,
        encoding,
        spacing,
        origin: world_origin,
        space,
        directions,
        data_file,
        byte_skip,
        line_skip,
        data_start: pos,
        ended_by_blank,
    } = parse_header(path, &bytes)?;
    let fmt = |m: String| Error::format(path, m);
    voxel_count(path, dims)?;
    let expected = byte_count(path, dims, ty)?;

    // The data stream: after the header, or in the detached file.
    let (data_path, stream): (PathBuf, std::borrow::Cow<[u8]>) = match &data_file {
        Some(name) => {
            let full = super::detached_data_file(path, name, data_anywhere)?;
            let data = std::fs::read(&full).map_err(|e| Error::io(&full, e))?;
            (full, data.into())
        }
        None => {
            if !ended_by_blank {
                return Err(fmt(NO_DATA.into()));
            }
            (
                path.to_path_buf(),
                std::borrow::Cow::Borrowed(&bytes[pos..]),
            )
        }
    };
    let dpath = data_path.as_path();
    let mut stream: &[u8] = &stream;
    for _ in 0..line_skip {
        match stream.iter().position(|&b| b == b'\n') {
            Some(i) => stream = &stream[i + 1..],
            None => {
                return Err(Error::format(
                    dpath,
                    format!("data is shorter than the {line_skip} lines `line skip` asks to skip"),
                ))
            }
        }
    }

    let data = match encoding {
        Encoding::Raw => {
            let body = if byte_skip == -1 {
                if stream.len() < expected {
                    return Err(Error::format(
                        dpath,
                        size_mismatch("raw data", dims, ty, expected as u64, stream.len() as u64),
                    ));
                }
                &stream[stream.len() - expected..]
            } else {
                skip(dpath, stream, byte_skip as usize)?
            };
            if body.len() != expected {
                return Err(Error::format(
                    dpath,
                    size_mismatch("raw data", dims, ty, expected as u64, body.len() as u64),
                ));
            }
            decode_samples(body, ty, big_endian)
        }
        Encoding::Gzip => {
            if byte_skip == -1 {
                return Err(fmt(
                    "field `byte skip`: -1 is only allowed with raw encoding".into(),
                ));
            }
            let skip_n = byte_skip as usize;
            let want = expected
                .checked_add(skip_n)
                .ok_or_else(|| fmt("field `byte skip`: too large".into()))?;
            let mut out = Vec::with_capacity(want.min(1 << 30));
            // Read at most one byte more than needed, to tell "too long".
            flate2::read::MultiGzDecoder::new(stream)
                .take(want as u64 + 1)
                .read_to_end(&mut out)
                .map_err(|e| {
                    Error::format(dpath, format!("gzip data cannot be decompressed: {e}"))
                })?;
            let body = skip(dpath, &out, skip_n)?;
            if body.len() != expected {
                let actual = body.len() as u64;
                let what = if actual > expected as u64 {
                    "decompressed data (at least)"
                } else {
                    "decompressed data"
                };
                return Err(Error::format(
                    dpath,
                    size_mismatch(what, dims, ty, expected as u64, actual),
                ));
            }
            decode_samples(body, ty, big_endian)
        }
        Encoding::Ascii => {
            let body = skip(dpath, stream, byte_skip.max(0) as usize)?;
            let text = std::str::from_utf8(body)
                .map_err(|_| Error::format(dpath, "ascii data is not text"))?;
            let tokens = text
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|t| !t.is_empty());
            super::ascii_samples(
                dpath,
                dims,
                tokens,
                |token, v| {
                    ty.holds(v)
                        .then_some(v as f32)
                        .ok_or_else(|| super::invalid_ascii_sample(dpath, token, ty.name()))
                },
                |_| false,
            )?
        }
    };
    let volume = super::volume_from_samples(dpath, dims, ty, data, spacing, world_origin)?;
    let info = NrrdInfo {
        space,
        space_directions: directions,
        data_file: data_file.map(|_| data_path),
    };
    debug_assert_eq!(spatial_dims[0] * channels, volume.dims[0]);
    Ok((volume, info, channels))
}

const NO_DATA: &str =
    "no data: the header has no `data file` and no blank line before attached data";

/// Everything a NRRD header says, checked, and where its data starts.
struct NrrdHeader {
    /// Samples per axis, the first multiplied by `channels`.
    dims: [usize; 3],
    channels: usize,
    spatial_dims: [usize; 3],
    ty: SampleType,
    big_endian: bool,
    encoding: Encoding,
    spacing: [f64; 3],
    origin: [f64; 3],
    space: Option<String>,
    directions: Option<Vec<Option<Vec<f64>>>>,
    /// The detached data file as the header names it.
    data_file: Option<String>,
    byte_skip: i64,
    line_skip: usize,
    /// Offset of the attached data in the header's file (after the blank
    /// line).
    data_start: usize,
    ended_by_blank: bool,
}

/// Parses the header at the start of `bytes` (the file at `path`, or at
/// least its beginning through the blank line that ends the header).
fn parse_header(path: &Path, bytes: &[u8]) -> Result<NrrdHeader> {
    let fmt = |m: String| Error::format(path, m);

    let mut sample_type: Option<SampleType> = None;
    let mut dimension: Option<usize> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut big_endian: Option<bool> = None;
    let mut encoding: Option<Encoding> = None;
    let mut spacings: Option<Vec<f64>> = None;
    let mut directions: Option<Vec<Option<Vec<f64>>>> = None;
    let mut origin: Option<Vec<f64>> = None;
    let mut space: Option<String> = None;
    let mut data_file: Option<String> = None;
    let mut byte_skip: i64 = 0;
    let mut line_skip: usize = 0;

    // The header: lines up to a blank line (attached data follows) or the end
    // of the file (detached data).
    let mut pos = 0usize;
    let mut first = true;
    let mut ended_by_blank = false;
    let mut line_no = 0usize;
    while pos < bytes.len() {
        if pos > crate::limits::MAX_HEADER_BYTES {
            return Err(fmt(format!(
                "the header is longer than {} MiB, the most a NRRD header may take",
                crate::limits::MAX_HEADER_BYTES >> 20
            )));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| pos + i);
        let mut raw_line = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        line_no += 1;
        if let [rest @ .., b'\r'] = raw_line {
            raw_line = rest;
        }
        if first {
            first = false;
            if !(raw_line.starts_with(b"NRRD000") && raw_line.len() == 8) {
                return Err(fmt(
                    "not a NRRD file: the first line must be the magic NRRD000x".into(),
                ));
            }
            continue;
        }
        if raw_line.is_empty() {
            ended_by_blank = true;
            break;
        }
        let line = std::str::from_utf8(raw_line).map_err(|_| {
            fmt(format!(
                "header line {line_no} is not text (missing blank line before attached data?)"
            ))
        })?;
        if line.starts_with('#') {
            continue;
        }
        let field_sep = line.find(": ");
        let kv_sep = line.find(":=");
        let (key, value) = match (field_sep, kv_sep) {
            (_, Some(k)) if field_sep.is_none_or(|f| k < f) => continue, // key/value pair
            (Some(f), _) => (&line[..f], line[f + 2..].trim()),
            (None, None) if line.ends_with(':') => (&line[..line.len() - 1], ""),
            _ => {
                return Err(fmt(format!(
                    "header line {line_no} {line:?} is neither a field \
                     (\"name: value\") nor a comment"
                )))
            }
        };
        let key = key.trim().to_ascii_lowercase();
        let bad = |what: &str| fmt(format!("field `{key}`: {what} (got {value:?})"));
        match key.as_str() {
            "type" => sample_type = Some(parse_type(value).ok_or_else(|| bad(UNSUPPORTED_TYPE))?),
            "dimension" => {
                let d: usize = value.parse().map_err(|_| bad("not a number"))?;
                if d != 3 && d != 4 {
                    return Err(bad(UNSUPPORTED_DIMENSION));
                }
                dimension = Some(d);
            }
            "sizes" => {
                let s: Option<Vec<usize>> =
                    value.split_whitespace().map(|t| t.parse().ok()).collect();
                sizes = Some(s.ok_or_else(|| bad("sizes must be positive integers"))?);
            }
            "endian" => {
                big_endian = Some(match value.to_ascii_lowercase().as_str() {
                    "little" => false,
                    "big" => true,
                    _ => return Err(bad("must be `little` or `big`")),
                })
            }
            "encoding" => {
                encoding = Some(match value.to_ascii_lowercase().as_str() {
                    "raw" => Encoding::Raw,
                    "gzip" | "gz" => Encoding::Gzip,
                    "ascii" | "text" | "txt" => Encoding::Ascii,
                    _ => return Err(bad(UNSUPPORTED_ENCODING)),
                })
            }
            "spacings" => {
                let s: Option<Vec<f64>> = value
                    .split_whitespace()
                    .map(|t| t.parse::<f64>().ok())
                    .collect();
                spacings = Some(s.ok_or_else(|| bad("spacings must be numbers"))?);
            }
            "space directions" => {
                directions =
                    Some(parse_directions(value).ok_or_else(|| {
                        bad("expected one vector like (1,0,0) or `none` per axis")
                    })?)
            }
            "space origin" => {
                let o = parse_vector(value).ok_or_else(|| bad("expected a vector like (0,0,0)"))?;
                origin = Some(o);
            }
            "space" => space = Some(value.to_string()),
            "data file" | "datafile" => {
                if value == "LIST" || (value.contains('%') && value.contains(char::is_whitespace)) {
                    return Err(bad("data split over several files is not supported"));
                }
                if value.is_empty() {
                    return Err(bad("empty file name"));
                }
                data_file = Some(value.to_string());
            }
            "byte skip" | "byteskip" => {
                byte_skip = value.parse().map_err(|_| bad("not an integer"))?;
                if byte_skip < -1 {
                    return Err(bad("must be -1 or at least 0"));
                }
            }
            "line skip" | "lineskip" => {
                line_skip = value
                    .parse()
                    .map_err(|_| bad("not a non-negative integer"))?
            }
            _ => {}
        }
    }
    if first {
        return Err(fmt("empty file: not a NRRD file".into()));
    }

    let ty = sample_type.ok_or_else(|| fmt("header lacks the required field `type`".into()))?;
    let dimension =
        dimension.ok_or_else(|| fmt("header lacks the required field `dimension`".into()))?;
    let mut sizes = sizes.ok_or_else(|| fmt("header lacks the required field `sizes`".into()))?;
    if sizes.len() != dimension {
        return Err(fmt(format!(
            "field `sizes`: {} sizes given for dimension {dimension}",
            sizes.len()
        )));
    }
    // A leading vector axis (colour): the per-axis fields of the 3 spatial
    // axes follow it.
    let channels = if dimension == 4 {
        if sizes[0] != 3 {
            return Err(fmt(format!(
                "field `sizes`: a 4-dimensional volume needs a first (vector) axis of size 3, got {}",
                sizes[0]
            )));
        }
        sizes.remove(0);
        if let Some(d) = directions.as_mut().filter(|d| d.len() == 4) {
            d.remove(0);
        }
        if let Some(s) = spacings.as_mut().filter(|s| s.len() == 4) {
            s.remove(0);
        }
        3
    } else {
        1
    };
    let dims = [sizes[0] * channels, sizes[1], sizes[2]];
    let spatial_dims = [sizes[0], sizes[1], sizes[2]];
    let encoding =
        encoding.ok_or_else(|| fmt("header lacks the required field `encoding`".into()))?;
    let big_endian = match (big_endian, ty.bytes(), encoding) {
        (Some(b), _, _) => b,
        (None, 1, _) | (None, _, Encoding::Ascii) => false,
        (None, n, _) => {
            return Err(fmt(format!(
                "header lacks the field `endian`, required for {n}-byte samples"
            )))
        }
    };

    let mut spacing = [1.0f64; 3];
    if let Some(dirs) = &directions {
        if dirs.len() != 3 {
            return Err(fmt(format!(
                "field `space directions`: {} vectors given for dimension 3",
                dirs.len()
            )));
        }
        for (axis, d) in dirs.iter().enumerate() {
            if let Some(v) = d {
                let len = v.iter().map(|c| c * c).sum::<f64>().sqrt();
                if !(len.is_finite() && len > 0.0) {
                    return Err(fmt(format!(
                        "field `space directions`: the vector of axis {axis} has length {len}"
                    )));
                }
                spacing[axis] = len;
            }
        }
    } else if let Some(s) = &spacings {
        if s.len() != 3 {
            return Err(fmt(format!(
                "field `spacings`: {} spacings given for dimension 3",
                s.len()
            )));
        }
        for axis in 0..3 {
            // `nan` means "no spacing known" in NRRD.
            let v = s[axis].abs();
            if v.is_nan() {
                continue;
            }
            if !(v.is_finite() && v > 0.0) {
                return Err(fmt(format!(
                    "field `spacings`: axis {axis} has spacing {}",
                    s[axis]
                )));
            }
            spacing[axis] = v;
        }
    }
    let mut world_origin = [0.0f64; 3];
    if let Some(o) = &origin {
        if o.len() != 3 || o.iter().any(|c| !c.is_finite()) {
            return Err(fmt(format!(
                "field `space origin`: expected 3 finite coordinates, got {o:?}"
            )));
        }
        world_origin = [o[0], o[1], o[2]];
    }

    Ok(NrrdHeader {
        dims,
        channels,
        spatial_dims,
        ty,
        big_endian,
        encoding,
        spacing,
        origin: world_origin,
        space,
        directions,
        data_file,
        byte_skip,
        line_skip,
        data_start: pos,
        ended_by_blank,
    })
}

fn skip<'a>(path: &Path, data: &'a [u8], n: usize) -> Result<&'a [u8]> {
    data.get(n..).ok_or_else(|| {
        Error::format(
            path,
            format!(
                "data ({} bytes) is shorter than the {n} bytes `byte skip` asks to skip",
                data.len()
            ),
        )
    })
}

fn parse_type(value: &str) -> Option<SampleType> {
    let v = value.split_whitespace().collect::<Vec<_>>().join(" ");
    Some(match v.as_str() {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => SampleType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            SampleType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            SampleType::U16
        }
        "float" => SampleType::F32,
        _ => return None,
    })
}

/// `(a,b,c)` → `[a, b, c]`.
fn parse_vector(s: &str) -> Option<Vec<f64>> {
    let inner = s.trim().strip_prefix('(')?.strip_suffix(')')?;
    inner
        .split(',')
        .map(|c| c.trim().parse::<f64>().ok())
        .collect()
}

/// `(1,0,0) (0,1,0) none` → one optional vector per axis.
fn parse_directions(s: &str) -> Option<Vec<Option<Vec<f64>>>> {
    let mut out = Vec::new();
    let mut rest = s.trim();
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix("none") {
            out.push(None);
            rest = r.trim_start();
        } else if rest.starts_with('(') {
            let close = rest.find(')')?;
            out.push(Some(parse_vector(&rest[..=close])?));
            rest = rest[close + 1..].trim_start();
        } else {
            return None;
        }
    }
    Some(out)
}

/// Writes `volume` as a NRRD file with attached data: type `float`, raw
/// encoding, little endian. Spacing and origin are stored as diagonal
/// `space directions` and `space origin` (with `space dimension: 3`): NRRD
/// does not allow per-axis `spacings` together with a `space origin`, and the
/// reader turns the direction lengths back into the spacing. The write is
/// atomic.
pub fn write_nrrd(path: &Path, volume: &Volume) -> Result<()> {
    let [nx, ny, nz] = volume.dims;
    let [sx, sy, sz] = volume.spacing;
    let [ox, oy, oz] = volume.origin;
    let header = format!(
        "NRRD0004\n\
         # written by tetralod {}\n\
         type: float\n\
         dimension: 3\n\
         space dimension: 3\n\
         sizes: {nx} {ny} {nz}\n\
         space directions: ({sx},0,0) (0,{sy},0) (0,0,{sz})\n\
         kinds: domain domain domain\n\
         endian: little\n\
         encoding: raw\n\
         space origin: ({ox},{oy},{oz})\n\
         \n",
        env!("CARGO_PKG_VERSION")
    );
    write_atomically(path, |w| {
        w.write_all(header.as_bytes())?;
        write_f32_le(w, &volume.data)
    })
}

/// Opens the samples of a scalar NRRD with raw or gzip encoding as a
/// stream, reading only its header (`None` for ascii data, which is read
/// whole). Raw data is checked for its exact size here, gzip data as it is
/// read ([`crate::store::streaming::FileSlices`]).
pub(crate) fn open_sample_stream(
    path: &Path,
    data_anywhere: bool,
) -> Result<Option<super::SampleStream>> {
    use std::io::{BufRead, BufReader, Seek, SeekFrom};
    let fmt = |m: String| Error::format(path, m);
    let mut file = crate::regular_file::open(path)?;
    let mut prefix = Vec::new();
    // One byte past the limit, for parse_header to tell a header too long.
    super::read_until_blank_line(&mut file, &mut prefix, crate::limits::MAX_HEADER_BYTES + 2)
        .map_err(|e| Error::io(path, e))?;
    let h = parse_header(path, &prefix)?;
    if h.channels != 1 {
        return Err(fmt(format!(
            "a {}-vector (colour) volume; read it as a colour volume (--rgb)",
            h.channels
        )));
    }
    if h.encoding == Encoding::Ascii {
        return Ok(None);
    }
    let expected = byte_count(path, h.dims, h.ty)? as u64;
    let (data_path, mut data, start) = match &h.data_file {
        Some(name) => {
            let full = super::detached_data_file(path, name, data_anywhere)?;
            let f = std::fs::File::open(&full).map_err(|e| Error::io(&full, e))?;
            (full, f, 0u64)
        }
        None => {
            if !h.ended_by_blank {
                return Err(fmt(NO_DATA.into()));
            }
            (path.to_path_buf(), file, h.data_start as u64)
        }
    };
    let dpath = data_path.clone();
    let io = |e: std::io::Error| Error::io(&dpath, e);
    let file_len = data.metadata().map_err(io)?.len();
    data.seek(SeekFrom::Start(start)).map_err(io)?;
    let mut reader = BufReader::with_capacity(1 << 20, data);
    let mut at = start;
    for _ in 0..h.line_skip {
        let mut line = Vec::new();
        let n = reader.read_until(b'\n', &mut line).map_err(io)?;
        if n == 0 || line.last() != Some(&b'\n') {
            return Err(Error::format(
                &data_path,
                format!(
                    "data is shorter than the {} lines `line skip` asks to skip",
                    h.line_skip
                ),
            ));
        }
        at += n as u64;
    }
    let size_error = |what: &str, actual: u64| {
        Error::format(
            &data_path,
            size_mismatch(what, h.dims, h.ty, expected, actual),
        )
    };
    let reader: Box<dyn Read + Send> = match h.encoding {
        Encoding::Raw => {
            let left = file_len.saturating_sub(at);
            if h.byte_skip == -1 {
                if left < expected {
                    return Err(size_error("raw data", left));
                }
                let skip = left - expected;
                std::io::copy(&mut (&mut reader).take(skip), &mut std::io::sink()).map_err(io)?;
            } else {
                let skip = h.byte_skip as u64;
                if left < skip {
                    return Err(Error::format(
                        &data_path,
                        format!("data is shorter than the {skip} bytes `byte skip` asks to skip"),
                    ));
                }
                if left - skip != expected {
                    return Err(size_error("raw data", left - skip));
                }
                std::io::copy(&mut (&mut reader).take(skip), &mut std::io::sink()).map_err(io)?;
            }
            Box::new(reader)
        }
        Encoding::Gzip => {
            if h.byte_skip == -1 {
                return Err(fmt(
                    "field `byte skip`: -1 is only allowed with raw encoding".into(),
                ));
            }
            let mut gz = flate2::read::MultiGzDecoder::new(reader);
            let skip = h.byte_skip as u64;
            let skipped =
                std::io::copy(&mut (&mut gz).take(skip), &mut std::io::sink()).map_err(|e| {
                    Error::format(&data_path, format!("gzip data cannot be decompressed: {e}"))
                })?;
            if skipped < skip {
                return Err(Error::format(
                    &data_path,
                    format!("data is shorter than the {skip} bytes `byte skip` asks to skip"),
                ));
            }
            Box::new(gz)
        }
        Encoding::Ascii => unreachable!("returned above"),
    };
    Ok(Some(super::SampleStream {
        dims: h.dims,
        disk_type: h.ty,
        volume_type: h.ty,
        conversion: None,
        big_endian: h.big_endian,
        spacing: h.spacing,
        origin: h.origin,
        scale: None,
        compressed: h.encoding == Encoding::Gzip,
        what: if h.encoding == Encoding::Gzip {
            "decompressed data".into()
        } else {
            "raw data".into()
        },
        data_path,
        reader,
    }))
}
