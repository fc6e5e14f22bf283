//! MetaImage (ITK's MetaIO): `.mha` files holding the data after the
//! header, and `.mhd` headers whose `ElementDataFile` names a data file,
//! relative to the header's folder unless absolute. As for NRRD, the data
//! file must be a regular file inside the header's folder (links resolved)
//! unless `--data-anywhere` ([`read_metaimage_with`]).
//!
//! The header is lines of `Key = Value` (keys matched case-insensitively)
//! ending with `ElementDataFile`. Supported fields:
//!
//! - `ObjectType` (`Image` when given), `NDims` (3), `DimSize` (x y z);
//! - `ElementType`: `MET_UCHAR` (u8), `MET_SHORT` (i16), `MET_USHORT` (u16)
//!   and `MET_FLOAT` (f32) as they are; `MET_CHAR` read as i16 (exactly),
//!   `MET_INT`, `MET_UINT`, `MET_LONG_LONG`, `MET_ULONG_LONG` and
//!   `MET_DOUBLE` as f32 (rounded to the nearest,
//!   [`Volume::conversion`] says so; a double beyond f32's range is refused
//!   as non-finite); `ElementNumberOfChannels` 1 when given;
//! - `BinaryDataByteOrderMSB` or `ElementByteOrderMSB` (`True`: big endian;
//!   default little);
//! - `CompressedData` (`True`: one zlib stream, as ITK writes it; a gzip
//!   stream is recognised by its magic bytes); `CompressedDataSize` is not
//!   needed and not checked;
//! - `ElementSpacing` (else `ElementSize`) as the spacing, default 1;
//!   `Offset` (also spelt `Origin` or `Position`) as the origin, default 0;
//! - `HeaderSize`: bytes of the data file skipped before the samples (−1:
//!   the samples end the file; uncompressed data only);
//! - `ElementDataFile`: `LOCAL`, or one data file's name.
//!
//! `TransformMatrix`, `AnatomicalOrientation` and the other fields are
//! ignored: the voxels keep the file's order (no reorientation), as for
//! NIfTI. ASCII data (`BinaryData = False`), vector images, other types
//! (`MET_LONG`, whose size depends on the writer's platform) and
//! dimensions, and slices split over several files
//! (`LIST` or a file pattern) are [`Error::Format`] errors naming the file
//! and the field.
//! Float data with NaN or ±Inf is refused (see [`crate::input`]).

use super::disk_type::{name_of, type_named, typed_stream, DiskType, TypedSamples};
use super::{quoted, size_mismatch_of, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// Reads a `.mha` or `.mhd` volume.
pub fn read_metaimage(path: &Path) -> Result<Volume> {
    read_metaimage_with(path, false)
}

/// [`read_metaimage`], reading a data file outside the header's folder too
/// when `data_anywhere` (see [`crate::input::ArraySelection`]).
pub fn read_metaimage_with(path: &Path, data_anywhere: bool) -> Result<Volume> {
    super::volume_from_stream(open_sample_stream(path, data_anywhere)?)
}

/// The types of `ElementType` tetralod reads.
const ELEMENT_TYPES: [(&str, DiskType); 10] = [
    ("MET_UCHAR", DiskType::Sample(SampleType::U8)),
    ("MET_SHORT", DiskType::Sample(SampleType::I16)),
    ("MET_USHORT", DiskType::Sample(SampleType::U16)),
    ("MET_FLOAT", DiskType::Sample(SampleType::F32)),
    ("MET_CHAR", DiskType::I8),
    ("MET_INT", DiskType::I32),
    ("MET_UINT", DiskType::U32),
    ("MET_LONG_LONG", DiskType::I64),
    ("MET_ULONG_LONG", DiskType::U64),
    ("MET_DOUBLE", DiskType::F64),
];

/// The MetaImage name of `ty`.
fn type_name(ty: DiskType) -> &'static str {
    name_of(&ELEMENT_TYPES, ty)
}

/// Where a header's samples are.
#[derive(Debug, PartialEq)]
enum DataFile {
    /// In the header's file, after the `ElementDataFile` line.
    Local,
    /// In the file of this name.
    Named(String),
}

/// Everything a MetaImage header says, checked.
#[derive(Debug)]
struct MetaHeader {
    dims: [usize; 3],
    ty: DiskType,
    big_endian: bool,
    compressed: bool,
    spacing: [f64; 3],
    origin: [f64; 3],
    /// `HeaderSize` (−1: the samples end the file).
    header_size: i64,
    data_file: DataFile,
    /// Bytes of the header's file up to and including the
    /// `ElementDataFile` line.
    length: usize,
}

const UNSUPPORTED_TYPE: &str = "unsupported; supported are MET_UCHAR, MET_CHAR, MET_SHORT, \
     MET_USHORT, MET_FLOAT, and MET_INT, MET_UINT, MET_LONG_LONG, MET_ULONG_LONG and MET_DOUBLE \
     read as float32";

/// Parses the header at the start of `bytes` (the beginning of the file at
/// `path`, through the `ElementDataFile` line if the file has one).
fn parse_header(path: &Path, bytes: &[u8]) -> Result<MetaHeader> {
    let fmt = |m: String| Error::format(path, m);
    // (key in lower case, key as written, value)
    let mut fields: Vec<(String, String, String)> = Vec::new();
    let mut at = 0;
    let mut data_file = None;
    while at < bytes.len() {
        let end = bytes[at..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| at + i + 1);
        let line = &bytes[at..end];
        at = end;
        let text = std::str::from_utf8(line)
            .map_err(|_| fmt("the header is not text: not a MetaImage file?".into()))?;
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        let Some((key, value)) = text.split_once('=') else {
            return Err(fmt(format!(
                "header line {} is not `Key = Value`: not a MetaImage file?",
                quoted(text)
            )));
        };
        let (key, value) = (key.trim(), value.trim().to_string());
        let lower = key.to_ascii_lowercase();
        if lower == "elementdatafile" {
            data_file = Some(value);
            break;
        }
        fields.push((lower, key.to_string(), value));
    }
    let Some(data_file) = data_file else {
        return Err(fmt(if bytes.len() > crate::limits::MAX_HEADER_BYTES {
            format!(
                "no `ElementDataFile` in the first {} bytes: the header is too long",
                crate::limits::MAX_HEADER_BYTES
            )
        } else {
            "field `ElementDataFile` is missing (it ends a MetaImage header)".into()
        }));
    };
    let get = |names: &[&str]| {
        names
            .iter()
            .find_map(|n| fields.iter().rev().find(|(k, _, _)| k == n))
            .map(|(_, k, v)| (k.as_str(), v.as_str()))
    };
    let boolean = |name: &str, default: bool| -> Result<bool> {
        match get(&[name]) {
            None => Ok(default),
            Some((_, v)) if v.eq_ignore_ascii_case("true") || v == "1" => Ok(true),
            Some((_, v)) if v.eq_ignore_ascii_case("false") || v == "0" => Ok(false),
            Some((k, v)) => Err(fmt(format!(
                "field `{k}`: {} is neither True nor False",
                quoted(v)
            ))),
        }
    };
    if let Some((_, v)) = get(&["objecttype"]) {
        if !v.eq_ignore_ascii_case("image") {
            return Err(fmt(format!(
                "field `ObjectType`: {} is not an image",
                quoted(v)
            )));
        }
    }
    match get(&["ndims"]) {
        None => return Err(fmt("field `NDims` is missing".into())),
        Some((_, "3")) => {}
        Some((_, v)) => {
            return Err(fmt(format!(
                "field `NDims`: {} unsupported; tetralod reads 3-D images",
                quoted(v)
            )))
        }
    }
    let dims = match get(&["dimsize"]) {
        None => return Err(fmt("field `DimSize` is missing".into())),
        Some((_, v)) => super::three_sizes(v.split_whitespace()).ok_or_else(|| {
            fmt(format!(
                "field `DimSize`: {} is not three positive sizes",
                quoted(v)
            ))
        })?,
    };
    let ty = match get(&["elementtype"]) {
        None => return Err(fmt("field `ElementType` is missing".into())),
        Some((_, v)) => type_named(&ELEMENT_TYPES, v).ok_or_else(|| {
            fmt(format!(
                "field `ElementType`: {} {UNSUPPORTED_TYPE}",
                quoted(v)
            ))
        })?,
    };
    if let Some((_, v)) = get(&["elementnumberofchannels"]) {
        if v != "1" {
            return Err(fmt(format!(
                "field `ElementNumberOfChannels`: {} unsupported; tetralod reads scalar images",
                quoted(v)
            )));
        }
    }
    if !boolean("binarydata", true)? {
        return Err(fmt(
            "field `BinaryData`: False (ASCII data) unsupported; save the image as binary".into(),
        ));
    }
    let big_endian =
        boolean("binarydatabyteordermsb", false)? || boolean("elementbyteordermsb", false)?;
    let compressed = boolean("compresseddata", false)?;
    let triple = |names: &[&str], default: f64, positive: bool| -> Result<[f64; 3]> {
        let Some((k, v)) = get(names) else {
            return Ok([default; 3]);
        };
        super::three_numbers(v.split_whitespace(), positive).ok_or_else(|| {
            fmt(format!(
                "field `{k}`: {} is not three {} numbers",
                quoted(v),
                if positive { "positive" } else { "finite" }
            ))
        })
    };
    let spacing = triple(&["elementspacing", "elementsize"], 1.0, true)?;
    let origin = triple(&["offset", "origin", "position"], 0.0, false)?;
    let header_size = match get(&["headersize"]) {
        None => 0,
        Some((_, v)) => match v.parse::<i64>() {
            Ok(n) if n >= -1 => n,
            _ => {
                return Err(fmt(format!(
                    "field `HeaderSize`: {} is not a byte count (or -1)",
                    quoted(v)
                )))
            }
        },
    };
    if header_size == -1 && compressed {
        return Err(fmt(
            "field `HeaderSize`: -1 is only allowed with uncompressed data".into(),
        ));
    }
    let data_file = if data_file.eq_ignore_ascii_case("local") {
        DataFile::Local
    } else if data_file.is_empty() {
        return Err(fmt("field `ElementDataFile` is empty".into()));
    } else if data_file.eq_ignore_ascii_case("list") || data_file.contains('%') {
        return Err(fmt(format!(
            "field `ElementDataFile`: {} lists slices in several files, unsupported; save the \
             image as one file",
            quoted(&data_file)
        )));
    } else {
        DataFile::Named(data_file)
    };
    Ok(MetaHeader {
        dims,
        ty,
        big_endian,
        compressed,
        spacing,
        origin,
        header_size,
        data_file,
        length: at,
    })
}

/// Reads the beginning of `file` through its `ElementDataFile` line (or
/// one byte past the header limit, or the whole file if shorter).
fn read_header_bytes(file: &mut impl Read) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut buf = [0u8; 8192];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            return Ok(out);
        }
        let from = out.len();
        out.extend_from_slice(&buf[..n]);
        // A line break after the key (searched from a line before the new
        // bytes): the header is whole.
        let back = out[..from].iter().rposition(|&b| b == b'\n').unwrap_or(0);
        if ends_header(&out[back..]) || out.len() > crate::limits::MAX_HEADER_BYTES {
            return Ok(out);
        }
    }
}

/// Whether `bytes` hold a whole `ElementDataFile` line.
fn ends_header(bytes: &[u8]) -> bool {
    const KEY: &[u8] = b"elementdatafile";
    bytes.split(|&b| b == b'\n').rev().skip(1).any(|line| {
        let line = line.trim_ascii_start();
        line.len() >= KEY.len()
            && line[..KEY.len()].eq_ignore_ascii_case(KEY)
            && line[KEY.len()..].trim_ascii_start().starts_with(b"=")
    })
}

/// Opens a MetaImage file's samples as a stream positioned at the first
/// sample, reading only its header. Uncompressed data is checked for its
/// exact size here, compressed data as it is read.
pub(crate) fn open_sample_stream(path: &Path, data_anywhere: bool) -> Result<SampleStream> {
    let mut file = crate::regular_file::open(path)?;
    let prefix = read_header_bytes(&mut file).map_err(|e| Error::io(path, e))?;
    let h = parse_header(path, &prefix)?;
    let expected = h.ty.file_bytes(path, h.dims)?;
    let mismatch =
        |what: &str, actual: u64| size_mismatch_of(what, h.dims, type_name(h.ty), expected, actual);
    let (data_path, mut data, start) = match &h.data_file {
        DataFile::Named(name) => {
            let full = super::detached_data_file(path, name, data_anywhere)?;
            let f = std::fs::File::open(&full).map_err(|e| Error::io(&full, e))?;
            (full, f, 0u64)
        }
        DataFile::Local => (path.to_path_buf(), file, h.length as u64),
    };
    let dpath = data_path.clone();
    let io = |e: std::io::Error| Error::io(&dpath, e);
    let file_len = data.metadata().map_err(io)?.len();
    let left = file_len.saturating_sub(start);
    let skip = match h.header_size {
        -1 => {
            if left < expected {
                return Err(Error::format(&data_path, mismatch("raw data", left)));
            }
            left - expected
        }
        n => n as u64,
    };
    if left < skip {
        return Err(Error::format(
            &data_path,
            format!("data is shorter than the {skip} bytes `HeaderSize` asks to skip"),
        ));
    }
    if !h.compressed && left - skip != expected {
        return Err(Error::format(&data_path, mismatch("raw data", left - skip)));
    }
    data.seek(SeekFrom::Start(start + skip)).map_err(io)?;
    let mut reader = BufReader::with_capacity(1 << 20, data);
    let reader: Box<dyn Read + Send> = if h.compressed {
        let mut magic = [0u8; 2];
        let n = reader.read(&mut magic).map_err(io)?;
        let chained = std::io::Cursor::new(magic[..n].to_vec()).chain(reader);
        if magic == [0x1f, 0x8b] {
            Box::new(flate2::read::MultiGzDecoder::new(chained))
        } else {
            Box::new(flate2::read::ZlibDecoder::new(chained))
        }
    } else {
        Box::new(reader)
    };
    let what: String = if h.compressed {
        "decompressed data".into()
    } else {
        "raw data".into()
    };
    let samples = TypedSamples {
        data_path,
        dims: h.dims,
        ty: h.ty,
        type_name: type_name(h.ty),
        big_endian: h.big_endian,
        spacing: h.spacing,
        origin: h.origin,
        scale: None,
        compressed: h.compressed,
        what,
    };
    let stream = typed_stream(reader, samples);
    Ok(stream)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(text: &str) -> Result<MetaHeader> {
        parse_header(Path::new("h.mhd"), text.as_bytes())
    }

    /// ITK's own header (as `itk::MetaImageIO` writes it) parses to what it
    /// says; keys in any case; the header ends at `ElementDataFile`.
    #[test]
    fn an_itk_header_parses() {
        let h = header(
            "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n\
             CompressedData = False\nTransformMatrix = 1 0 0 0 1 0 0 0 1\nOffset = -90 -126 -72\n\
             CenterOfRotation = 0 0 0\nAnatomicalOrientation = RAI\n\
             ElementSpacing = 1 1.5 2.5\nDimSize = 193 229 193\nElementType = MET_SHORT\n\
             ElementDataFile = LOCAL\n\x00\x01",
        )
        .unwrap();
        assert_eq!(h.dims, [193, 229, 193]);
        assert_eq!(h.ty, DiskType::Sample(SampleType::I16));
        assert!(!h.big_endian && !h.compressed);
        assert_eq!(h.spacing, [1.0, 1.5, 2.5]);
        assert_eq!(h.origin, [-90.0, -126.0, -72.0]);
        assert_eq!(h.data_file, DataFile::Local);
        assert_eq!(h.header_size, 0);
        let h = header(
            "ndims=3\r\ndimsize = 2 3 4\r\nelementtype = met_float\r\nElementByteOrderMSB = True\r\n\
             ElementSize = 2 2 2\r\nCompressedData = True\r\nElementDataFile = my data.raw\r\n",
        )
        .unwrap();
        assert!(h.big_endian && h.compressed);
        assert_eq!(
            (h.ty, h.spacing),
            (DiskType::Sample(SampleType::F32), [2.0; 3])
        );
        assert_eq!(h.data_file, DataFile::Named("my data.raw".into()));
    }

    /// Each refusal names its field.
    #[test]
    fn unsupported_headers_name_the_field() {
        let base = |extra: &str, file: &str| {
            format!("NDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\n{extra}ElementDataFile = {file}\n")
        };
        let cases = [
            (base("NDims = 2\n", "LOCAL"), "NDims"),
            (base("ElementType = MET_LONG\n", "LOCAL"), "ElementType"),
            (
                base("ElementNumberOfChannels = 3\n", "LOCAL"),
                "ElementNumberOfChannels",
            ),
            (base("BinaryData = False\n", "LOCAL"), "BinaryData"),
            (base("ObjectType = Mesh\n", "LOCAL"), "ObjectType"),
            (base("DimSize = 4 0 4\n", "LOCAL"), "DimSize"),
            (base("ElementSpacing = 1 -1 1\n", "LOCAL"), "ElementSpacing"),
            (base("Offset = 1 nan 1\n", "LOCAL"), "Offset"),
            (base("CompressedData = maybe\n", "LOCAL"), "CompressedData"),
            (base("HeaderSize = -2\n", "LOCAL"), "HeaderSize"),
            (
                base("CompressedData = True\nHeaderSize = -1\n", "LOCAL"),
                "HeaderSize",
            ),
            (base("", "LIST"), "ElementDataFile"),
            (base("", "slice%03d.raw 1 10 1"), "ElementDataFile"),
            ("NDims = 3\nDimSize = 4 4 4\n".into(), "ElementDataFile"),
            (
                "NDims = 3\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n".into(),
                "DimSize",
            ),
            ("not a header\n".into(), "Key = Value"),
        ];
        for (text, field) in cases {
            let e = header(&text).unwrap_err();
            assert!(matches!(e, Error::Format { .. }), "{text:?}: {e:?}");
            assert!(e.to_string().contains(field), "{text:?}: {e}");
            assert!(e.to_string().contains("h.mhd"), "{text:?}: {e}");
        }
    }

    /// The header's bytes are read through its last line, however the
    /// reads split it, and not into the data.
    #[test]
    fn the_header_ends_at_its_data_file_line() {
        let text =
            b"NDims = 3\nDimSize = 1 1 1\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n";
        let mut file = text.to_vec();
        file.push(7);
        let got = read_header_bytes(&mut &file[..]).unwrap();
        let h = parse_header(Path::new("x.mha"), &got).unwrap();
        assert_eq!(h.length, text.len());
        assert!(ends_header(text));
        assert!(!ends_header(&text[..text.len() - 1]));
    }
}
