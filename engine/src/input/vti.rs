//! VTK XML image data (`.vti`), as VTK's `vtkXMLImageDataWriter` and
//! ParaView write it: the point scalars of one piece of a regular grid.
//!
//! - `<VTKFile type="ImageData">` with `byte_order` (`LittleEndian` or
//!   `BigEndian`), `header_type` (`UInt32`, the default, or `UInt64`) and
//!   an optional `compressor`: `vtkZLibDataCompressor` or
//!   `vtkLZ4DataCompressor`, the data cut in blocks each compressed alone.
//! - `<ImageData WholeExtent Origin Spacing>` and one `<Piece>` of the whole
//!   extent; the array read is the one `<PointData Scalars="…">` names, else
//!   its first `<DataArray>`, of one component.
//! - The array's data: `format="ascii"` (numbers), `"binary"` (base64 of a
//!   size header and the samples, or of a compressed header and then of the
//!   blocks), or `"appended"` at `offset` in `<AppendedData>` after its `_`,
//!   raw or base64. Appended and binary data are read as a stream (the
//!   streamed encoder reads a slice at a time); ASCII data whole.
//! - Types: `UInt8`, `Int16`, `UInt16` and `Float32` as they are; `Int8` as
//!   i16 (exactly), `Int32`, `UInt32`, `Int64`, `UInt64` and `Float64` as
//!   f32 (rounded to the nearest, with a note).
//! - The first sample lies at `Origin + x0·Spacing` (x0 the extent's first
//!   index); `Direction` is not applied (the samples keep the file's order,
//!   as every reader's do).
//!
//! Other dataset types (`PolyData`, `PImageData`, …), several pieces, cell
//! data only, vectors, LZMA compression and sizes that disagree are
//! [`Error::Format`] errors naming the file and what is wrong; float data
//! with NaN or ±Inf is refused (see [`crate::input`]).

use super::disk_type::{name_of, type_named, typed_stream, DiskType, TypeNames, TypedSamples};
use super::staged::{Blocks, Staged};
use super::{quoted, size_mismatch_of, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use quick_xml::events::{BytesStart, Event};
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// The `DataArray` types tetralod reads.
const ARRAY_TYPES: &TypeNames = &[
    ("UInt8", DiskType::Sample(SampleType::U8)),
    ("Int16", DiskType::Sample(SampleType::I16)),
    ("UInt16", DiskType::Sample(SampleType::U16)),
    ("Float32", DiskType::Sample(SampleType::F32)),
    ("Int8", DiskType::I8),
    ("Int32", DiskType::I32),
    ("UInt32", DiskType::U32),
    ("Int64", DiskType::I64),
    ("UInt64", DiskType::U64),
    ("Float64", DiskType::F64),
];

/// The refusal of a file without a point array to read.
const NO_POINT_ARRAY: &str =
    "no point data array: tetralod reads point scalars (the samples at the grid's points)";

/// Reads a `.vti` image.
pub fn read_vti(path: &Path) -> Result<Volume> {
    let h = read_header(path)?;
    let Data::Ascii(text) = &h.data else {
        return super::volume_from_stream(stream(path, &h)?);
    };
    let tokens = text.split_ascii_whitespace();
    let sample = |token: &str, v: f64| {
        h.ty.holds(v)
            .then_some(v as f32)
            .ok_or_else(|| super::invalid_ascii_sample(path, token, h.type_name))
    };
    let data = super::ascii_samples(path, h.dims, tokens, sample, |_| false)?;
    let mut volume =
        super::volume_from_samples(path, h.dims, h.ty.volume_type(), data, h.spacing, h.origin)?;
    volume.conversion = h.ty.conversion(h.type_name);
    Ok(volume)
}

/// Opens a `.vti` image's samples as a stream (`None` for ASCII data, read
/// whole); the sizes the file gives are checked here.
pub(crate) fn open_sample_stream(path: &Path) -> Result<Option<SampleStream>> {
    let h = read_header(path)?;
    match h.data {
        Data::Ascii(_) => Ok(None),
        _ => stream(path, &h).map(Some),
    }
}

/// What a `.vti` file says about the array read, checked.
#[derive(Debug)]
struct VtiHeader {
    dims: [usize; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
    ty: DiskType,
    type_name: &'static str,
    big_endian: bool,
    /// Size headers are UInt64 (else UInt32).
    wide_headers: bool,
    compressor: Option<Compressor>,
    data: Data,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Compressor {
    Zlib,
    Lz4,
}

/// Where the array's data are.
#[derive(Debug, PartialEq)]
enum Data {
    /// The array's text.
    Ascii(String),
    /// Base64 text from this byte of the file.
    Base64(u64),
    /// Raw bytes from this byte of the file.
    Raw(u64),
}

/// Attributes of one element, by name (raw bytes: VTK writes plain values).
pub(super) struct Attributes(Vec<(Vec<u8>, String)>);

impl Attributes {
    pub(super) fn of(path: &Path, e: &BytesStart) -> Result<Self> {
        let mut out = Vec::new();
        for a in e.attributes() {
            let a = a.map_err(|err| Error::format(path, format!("malformed XML: {err}")))?;
            let value = String::from_utf8_lossy(&a.value).into_owned();
            out.push((a.key.as_ref().to_vec(), value));
        }
        Ok(Attributes(out))
    }

    pub(super) fn get(&self, name: &str) -> Option<&str> {
        let name = name.as_bytes();
        self.0.iter().find(|a| a.0 == name).map(|a| a.1.as_str())
    }
}

/// What the parse has seen of the elements above the array.
#[derive(Default)]
struct Seen {
    file: bool,
    image: Option<([i64; 6], [f64; 3], [f64; 3])>,
    pieces: usize,
    in_point_data: bool,
    /// The name `PointData` gives its scalars, if any.
    scalars: Option<String>,
    big_endian: bool,
    wide_headers: bool,
    compressor: Option<Compressor>,
}

/// The array chosen, before its data are found.
struct Chosen {
    ty: DiskType,
    type_name: &'static str,
    /// `format="appended"`: at this offset after the `_`.
    appended: Option<u64>,
    ascii: bool,
}

/// Parses the XML up to the array's data (and, for appended data, up to
/// the `_` that starts them).
fn read_header(path: &Path) -> Result<VtiHeader> {
    let file = crate::regular_file::open(path)?;
    let mut xml = quick_xml::Reader::from_reader(BufReader::new(file));
    let malformed = |e: quick_xml::Error| Error::format(path, format!("malformed XML: {e}"));
    let bad = |m: String| Error::format(path, m);
    let mut seen = Seen::default();
    let mut chosen: Option<Chosen> = None;
    let mut text = String::new();
    let mut buf = Vec::new();
    loop {
        buf.clear();
        let event = xml.read_event_into(&mut buf).map_err(malformed)?;
        let (e, empty) = match &event {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::Text(t) if chosen.as_ref().is_some_and(|c| c.ascii) => {
                text.push_str(&String::from_utf8_lossy(t));
                continue;
            }
            Event::End(e) if e.local_name().as_ref() == b"DataArray" => {
                if let Some(c) = chosen.take_if(|c| c.ascii) {
                    return finish(path, &seen, c, Data::Ascii(text));
                }
                continue;
            }
            Event::End(e) if e.local_name().as_ref() == b"PointData" => {
                seen.in_point_data = false;
                continue;
            }
            Event::Eof => {
                return Err(bad(match (&seen, &chosen) {
                    (s, _) if !s.file => "not a VTK XML file (no <VTKFile>)".into(),
                    (s, _) if s.image.is_none() => "no <ImageData> element".into(),
                    (_, None) => NO_POINT_ARRAY.into(),
                    (_, Some(_)) => "the file ends before the appended data".into(),
                }))
            }
            _ => continue,
        };
        let a = Attributes::of(path, e)?;
        match e.local_name().as_ref() {
            b"VTKFile" => seen_file(path, &a, &mut seen)?,
            _ if !seen.file => return Err(bad("not a VTK XML file (no <VTKFile>)".into())),
            b"ImageData" => seen.image = Some(image_attributes(path, &a)?),
            b"Piece" => {
                seen.pieces += 1;
                let whole = seen.image.map(|i| i.0);
                let extent = a.get("Extent").and_then(six_integers);
                if seen.pieces > 1 || extent.is_none() || extent != whole {
                    return Err(bad(
                        "the image is in several pieces (or a piece's Extent is not the \
                         WholeExtent): tetralod reads one piece of the whole extent"
                            .into(),
                    ));
                }
            }
            b"PointData" => {
                seen.in_point_data = !empty;
                seen.scalars = a.get("Scalars").map(str::to_string);
            }
            b"DataArray" if seen.in_point_data && chosen.is_none() => {
                let name = a.get("Name");
                if seen.scalars.is_some() && name != seen.scalars.as_deref() {
                    continue;
                }
                let c = array_attributes(path, &a)?;
                match (a.get("format"), c.appended) {
                    (_, Some(_)) => chosen = Some(c),
                    (Some("binary"), _) => {
                        let at = xml.buffer_position();
                        return finish(path, &seen, c, Data::Base64(at));
                    }
                    _ if empty => return finish(path, &seen, c, Data::Ascii(String::new())),
                    _ => chosen = Some(c),
                }
            }
            b"AppendedData" => {
                let Some(c) = chosen.take() else {
                    return Err(bad(NO_POINT_ARRAY.into()));
                };
                let raw = match a.get("encoding") {
                    Some("raw") => true,
                    Some("base64") => false,
                    other => {
                        return Err(bad(format!(
                            "AppendedData encoding {} unsupported (raw or base64)",
                            quoted(other.unwrap_or(""))
                        )))
                    }
                };
                let start = underscore(path, xml.buffer_position())?;
                let at = start + c.appended.unwrap_or(0);
                let data = if raw { Data::Raw(at) } else { Data::Base64(at) };
                return finish(path, &seen, c, data);
            }
            _ => {}
        }
    }
}

/// Records the `<VTKFile>` element's attributes.
fn seen_file(path: &Path, a: &Attributes, seen: &mut Seen) -> Result<()> {
    let bad = |m: String| Error::format(path, m);
    match a.get("type") {
        Some("ImageData") => {}
        other => {
            return Err(bad(format!(
                "a VTK XML file of type {}: tetralod reads ImageData (.vti)",
                quoted(other.unwrap_or(""))
            )))
        }
    }
    seen.big_endian = match a.get("byte_order") {
        None | Some("LittleEndian") => false,
        Some("BigEndian") => true,
        Some(o) => return Err(bad(format!("byte_order {} unknown", quoted(o)))),
    };
    seen.wide_headers = match a.get("header_type") {
        None | Some("UInt32") => false,
        Some("UInt64") => true,
        Some(t) => return Err(bad(format!("header_type {} unknown", quoted(t)))),
    };
    seen.compressor = match a.get("compressor") {
        None | Some("") => None,
        Some("vtkZLibDataCompressor") => Some(Compressor::Zlib),
        Some("vtkLZ4DataCompressor") => Some(Compressor::Lz4),
        Some(c) => {
            return Err(bad(format!(
                "compressor {} unsupported (zlib and LZ4 are read; save without compression \
                 or with zlib)",
                quoted(c)
            )))
        }
    };
    seen.file = true;
    Ok(())
}

/// `WholeExtent`, `Spacing` (default 1) and `Origin` (default 0) of
/// `<ImageData>`.
pub(super) fn image_attributes(
    path: &Path,
    a: &Attributes,
) -> Result<([i64; 6], [f64; 3], [f64; 3])> {
    let bad = |m: String| Error::format(path, m);
    let extent = a
        .get("WholeExtent")
        .and_then(six_integers)
        .filter(|e| (0..3).all(|i| e[2 * i] <= e[2 * i + 1]))
        .ok_or_else(|| {
            bad(format!(
                "WholeExtent {} is not six integers x0 x1 y0 y1 z0 z1 with x0 ≤ x1, …",
                quoted(a.get("WholeExtent").unwrap_or(""))
            ))
        })?;
    let three = |key: &str, positive: bool, default: f64| match a.get(key) {
        None => Ok([default; 3]),
        Some(v) => super::three_numbers(v.split_ascii_whitespace(), positive).ok_or_else(|| {
            let what = if positive {
                "positive numbers"
            } else {
                "finite numbers"
            };
            bad(format!("{key} {} is not three {what}", quoted(v)))
        }),
    };
    Ok((
        extent,
        three("Spacing", true, 1.0)?,
        three("Origin", false, 0.0)?,
    ))
}

/// The type and place of a point `<DataArray>`, refused unless it is one
/// scalar a point of a type tetralod reads.
fn array_attributes(path: &Path, a: &Attributes) -> Result<Chosen> {
    let bad = |m: String| Error::format(path, m);
    let name = quoted(a.get("Name").unwrap_or(""));
    match a.get("NumberOfComponents") {
        None | Some("1") => {}
        Some(n) => {
            return Err(bad(format!(
                "point array {name} has {} components: tetralod reads scalars (one)",
                quoted(n)
            )))
        }
    }
    let type_name = a.get("type").unwrap_or("");
    let ty = type_named(ARRAY_TYPES, type_name).ok_or_else(|| {
        bad(format!(
            "point array {name} of type {} unsupported; supported are UInt8, Int16, UInt16, \
             Float32, Int8 read as Int16, and Int32, UInt32, Int64, UInt64 and Float64 read as \
             Float32",
            quoted(type_name)
        ))
    })?;
    let format = a.get("format").unwrap_or("ascii");
    let appended = match format {
        "appended" => Some(
            a.get("offset")
                .and_then(|o| o.trim().parse::<u64>().ok())
                .ok_or_else(|| bad(format!("appended point array {name} has no valid offset")))?,
        ),
        "ascii" | "binary" => None,
        other => {
            return Err(bad(format!(
                "point array {name} of format {} unknown (ascii, binary or appended)",
                quoted(other)
            )))
        }
    };
    Ok(Chosen {
        ty,
        type_name: name_of(ARRAY_TYPES, ty),
        appended,
        ascii: format == "ascii",
    })
}

/// The six integers of an extent.
pub(super) fn six_integers(text: &str) -> Option<[i64; 6]> {
    let v: Vec<i64> = text
        .split_ascii_whitespace()
        .map(|w| w.parse().ok())
        .collect::<Option<_>>()?;
    v.try_into().ok()
}

/// The header of the array `c`, whose data are `data`.
fn finish(path: &Path, seen: &Seen, c: Chosen, data: Data) -> Result<VtiHeader> {
    let Some((extent, spacing, origin)) = seen.image else {
        return Err(Error::format(path, "a point array outside <ImageData>"));
    };
    if seen.pieces == 0 {
        return Err(Error::format(path, "a point array outside a <Piece>"));
    }
    let size = |i: usize| usize::try_from(extent[2 * i + 1] - extent[2 * i] + 1).ok();
    let dims = match [size(0), size(1), size(2)] {
        [Some(x), Some(y), Some(z)] => [x, y, z],
        _ => return Err(Error::format(path, "the WholeExtent overflows")),
    };
    let origin = std::array::from_fn(|i| origin[i] + extent[2 * i] as f64 * spacing[i]);
    Ok(VtiHeader {
        dims,
        spacing,
        origin,
        ty: c.ty,
        type_name: c.type_name,
        big_endian: seen.big_endian,
        wide_headers: seen.wide_headers,
        compressor: seen.compressor,
        data,
    })
}

/// The offset after the `_` that starts the appended data, the first
/// character after white space from `at`.
fn underscore(path: &Path, at: u64) -> Result<u64> {
    let mut file = crate::regular_file::open(path)?;
    file.seek(SeekFrom::Start(at))
        .map_err(|e| Error::io(path, e))?;
    let mut head = Vec::new();
    file.take(4096)
        .read_to_end(&mut head)
        .map_err(|e| Error::io(path, e))?;
    match head.iter().position(|b| !b.is_ascii_whitespace()) {
        Some(i) if head[i] == b'_' => Ok(at + i as u64 + 1),
        _ => Err(Error::format(
            path,
            "the appended data do not start with '_'",
        )),
    }
}

/// The array's samples as a stream, its size headers read and checked.
fn stream(path: &Path, h: &VtiHeader) -> Result<SampleStream> {
    let io = |e: std::io::Error| Error::io(path, e);
    let expected = h.ty.file_bytes(path, h.dims)?;
    let mut file = crate::regular_file::open(path)?;
    let length = file.metadata().map_err(io)?.len();
    let (start, raw) = match h.data {
        Data::Raw(at) => (at, true),
        Data::Base64(at) => (at, false),
        Data::Ascii(_) => unreachable!("ascii data are read whole"),
    };
    file.seek(SeekFrom::Start(start)).map_err(io)?;
    let buffered = BufReader::with_capacity(1 << 20, file);
    let mut source: Box<dyn Read + Send> = if raw {
        Box::new(buffered)
    } else {
        Box::new(Base64::new(buffered, path.to_path_buf()))
    };
    let words = Words {
        path,
        wide: h.wide_headers,
        big_endian: h.big_endian,
    };
    let mismatch = |what: &str, found: u64| {
        Error::format(
            path,
            size_mismatch_of(what, h.dims, h.type_name, expected, found),
        )
    };
    // The bytes the rest of the file can hold (base64: three a quad), so
    // that no size a header claims is allocated or read past the end.
    let rest = length.saturating_sub(start);
    let available = |header: u64| {
        if raw {
            rest.saturating_sub(header)
        } else {
            (rest / 4 * 3).saturating_sub(header)
        }
    };
    let (reader, compressed): (Box<dyn Read + Send>, bool) = match h.compressor {
        None => {
            let n = words.read(&mut source)?;
            if n != expected {
                return Err(mismatch("the array's size header", n));
            }
            let held = available(words.bytes());
            if held < n {
                return Err(mismatch("array data", held));
            }
            (Box::new(source.take(n)), false)
        }
        Some(compressor) => {
            let blocks = CompressedBlocks::open(source, compressor, &words, expected, &mismatch)?;
            let held = available(words.bytes() * (3 + blocks.compressed.len() as u64));
            let stored: u64 = blocks.compressed.iter().sum();
            if held < stored {
                return Err(Error::format(
                    path,
                    format!(
                        "array data is truncated: the blocks' header gives {stored} \
                         compressed bytes, the file holds at most {held}"
                    ),
                ));
            }
            (Box::new(Staged::new(blocks)), true)
        }
    };
    let samples = TypedSamples {
        data_path: path.to_path_buf(),
        dims: h.dims,
        ty: h.ty,
        type_name: h.type_name,
        big_endian: h.big_endian,
        spacing: h.spacing,
        origin: h.origin,
        scale: None,
        compressed,
        what: "array data".into(),
    };
    Ok(typed_stream(reader, samples))
}

/// The size words of a data block's header.
struct Words<'a> {
    path: &'a Path,
    wide: bool,
    big_endian: bool,
}

impl Words<'_> {
    fn bytes(&self) -> u64 {
        if self.wide {
            8
        } else {
            4
        }
    }

    /// The next word of `r`.
    fn read(&self, r: &mut impl Read) -> Result<u64> {
        let mut w = [0u8; 8];
        let n = self.bytes() as usize;
        r.read_exact(&mut w[..n])
            .map_err(|e| match super::carried_error(e) {
                Ok(carried) => carried,
                Err(_) => Error::format(self.path, "the file ends inside a data header"),
            })?;
        let w = &mut w[..n];
        if self.big_endian {
            w.reverse();
        }
        Ok(w.iter().rev().fold(0u64, |v, &b| v << 8 | b as u64))
    }
}

/// The blocks of compressed data, decompressed one at a time.
struct CompressedBlocks {
    inner: Box<dyn Read + Send>,
    compressor: Compressor,
    /// Each block's compressed size.
    compressed: Vec<u64>,
    /// A block's uncompressed size, and the last one's.
    block: u64,
    last: u64,
    next: usize,
    packed: Vec<u8>,
    path: PathBuf,
    /// The zlib state, reset for each block.
    zlib: flate2::Decompress,
}

impl CompressedBlocks {
    /// Reads the compressed header (`[blocks, block size, last block size,
    /// compressed sizes…]`) and checks that the blocks hold `expected`
    /// bytes.
    fn open(
        mut inner: Box<dyn Read + Send>,
        compressor: Compressor,
        words: &Words,
        expected: u64,
        mismatch: &dyn Fn(&str, u64) -> Error,
    ) -> Result<CompressedBlocks> {
        let path = words.path;
        let count = words.read(&mut inner)?;
        let block = words.read(&mut inner)?;
        let last = words.read(&mut inner)?;
        let last = if last == 0 { block } else { last };
        // Every block holds at least one byte, so no more blocks than bytes.
        if count == 0 || block == 0 || last > block || count > expected {
            return Err(Error::format(
                path,
                format!(
                    "the compressed header is invalid ({count} blocks of {block} bytes, the \
                     last of {last})"
                ),
            ));
        }
        let total = (count - 1)
            .checked_mul(block)
            .and_then(|t| t.checked_add(last));
        if total != Some(expected) {
            return Err(mismatch("the compressed blocks", total.unwrap_or(u64::MAX)));
        }
        let compressed = (0..count)
            .map(|_| words.read(&mut inner))
            .collect::<Result<Vec<u64>>>()?;
        if compressed
            .iter()
            .any(|&c| c > block.saturating_mul(2) + 1024)
        {
            return Err(Error::format(
                path,
                "the compressed header gives a block larger than its data could compress to",
            ));
        }
        Ok(CompressedBlocks {
            inner,
            compressor,
            compressed,
            block,
            last,
            next: 0,
            packed: Vec::new(),
            path: path.to_path_buf(),
            zlib: flate2::Decompress::new(true),
        })
    }

    /// Decompresses block `self.next` into `block`.
    fn decompress(&mut self, block: &mut Vec<u8>) -> std::io::Result<()> {
        let i = self.next;
        let fail = |m: String| std::io::Error::other(Error::format(&self.path, m));
        let size = if i + 1 == self.compressed.len() {
            self.last
        } else {
            self.block
        } as usize;
        self.packed.resize(self.compressed[i] as usize, 0);
        self.inner.read_exact(&mut self.packed).map_err(|e| {
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                fail(format!("the data end inside compressed block {i}"))
            } else {
                e
            }
        })?;
        block.resize(size, 0);
        let got = match self.compressor {
            Compressor::Zlib => {
                let z = &mut self.zlib;
                z.reset(true);
                let status = z.decompress(&self.packed, block, flate2::FlushDecompress::Finish);
                match status {
                    Ok(flate2::Status::StreamEnd) => z.total_out() as usize,
                    Ok(_) if z.total_out() as usize == size => size + 1,
                    Ok(_) => z.total_out() as usize,
                    Err(e) => return Err(fail(format!("compressed block {i}: {e}"))),
                }
            }
            Compressor::Lz4 => lz4_flex::block::decompress_into(&self.packed, block)
                .map_err(|e| fail(format!("compressed block {i}: {e}")))?,
        };
        if got != size {
            return Err(fail(format!(
                "compressed block {i} holds {} bytes, the header says {size}",
                if got > size {
                    "more".to_string()
                } else {
                    got.to_string()
                }
            )));
        }
        self.next += 1;
        Ok(())
    }
}

impl Blocks for CompressedBlocks {
    fn next_block(&mut self, block: &mut Vec<u8>) -> std::io::Result<bool> {
        if self.next == self.compressed.len() {
            return Ok(false);
        }
        self.decompress(block)?;
        Ok(true)
    }
}

/// Base64 text decoded as it is read, white space skipped, ending at `<`
/// or the end of the file. A padded quad ends one encoded run and the next
/// run starts after it: VTK encodes a compressed array's header apart from
/// its blocks.
struct Base64<R> {
    inner: R,
    path: PathBuf,
    /// Significant characters not yet decoded (fewer than four).
    pending: Vec<u8>,
    ended: bool,
}

impl<R: BufRead> Base64<R> {
    fn new(inner: R, path: PathBuf) -> Staged<Self> {
        Staged::new(Base64 {
            inner,
            path,
            pending: Vec::with_capacity(4),
            ended: false,
        })
    }

    /// Decodes the next piece of text into `block`.
    fn fill(&mut self, block: &mut Vec<u8>) -> std::io::Result<()> {
        while block.is_empty() && !self.ended {
            let text = self.inner.fill_buf()?;
            if text.is_empty() {
                self.ended = true;
                break;
            }
            let mut used = text.len();
            for (k, &c) in text.iter().enumerate() {
                if c == b'<' {
                    self.ended = true;
                    used = k;
                    break;
                }
                if c.is_ascii_whitespace() {
                    continue;
                }
                self.pending.push(c);
                if self.pending.len() == 4 {
                    let quad = [
                        self.pending[0],
                        self.pending[1],
                        self.pending[2],
                        self.pending[3],
                    ];
                    self.pending.clear();
                    if !decode_quad(quad, block) {
                        let shown = String::from_utf8_lossy(&quad).into_owned();
                        return Err(std::io::Error::other(Error::format(
                            &self.path,
                            format!("base64 data: {} is not base64", quoted(&shown)),
                        )));
                    }
                }
            }
            self.inner.consume(used);
        }
        if self.ended && block.is_empty() && !self.pending.is_empty() {
            return Err(std::io::Error::other(Error::format(
                &self.path,
                "base64 data end inside a group of four characters",
            )));
        }
        Ok(())
    }
}

impl<R: BufRead> Blocks for Base64<R> {
    fn next_block(&mut self, block: &mut Vec<u8>) -> std::io::Result<bool> {
        self.fill(block)?;
        Ok(!block.is_empty())
    }
}

/// Appends the bytes of one base64 quad (`xx==` one, `xxx=` two, else
/// three) to `out`; `false` if it is not base64.
fn decode_quad(q: [u8; 4], out: &mut Vec<u8>) -> bool {
    fn value(c: u8) -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    }
    let pad = match (q[2], q[3]) {
        (b'=', b'=') => 2,
        (_, b'=') => 1,
        _ => 0,
    };
    let mut bits = 0u32;
    for &c in &q[..4 - pad] {
        match value(c) {
            Some(v) => bits = bits << 6 | v,
            None => return false,
        }
    }
    bits <<= 6 * pad as u32;
    let bytes = bits.to_be_bytes();
    out.extend_from_slice(&bytes[1..4 - pad]);
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base64(text: &str) -> std::io::Result<Vec<u8>> {
        let mut out = Vec::new();
        Base64::new(text.as_bytes(), PathBuf::from("b.vti")).read_to_end(&mut out)?;
        Ok(out)
    }

    /// Base64 runs decode to their bytes with white space between any two
    /// characters, a padded run followed by another, and `<` ending the text.
    #[test]
    fn base64_runs_decode() {
        assert_eq!(base64("TWFu").unwrap(), b"Man");
        assert_eq!(base64(" TW\nFu TWE= TQ==<rest").unwrap(), b"ManMaM");
        assert_eq!(base64("").unwrap(), b"");
        // Every byte value, through each padding.
        let all: Vec<u8> = (0..=255).collect();
        let enc = "AAECAwQFBgcICQoLDA0ODxAREhMUFRYXGBkaGxwdHh8gISIjJCUmJygpKissLS4vMDEyMzQ1Njc4OTo7PD0+P0BBQkNERUZHSElKS0xNTk9QUVJTVFVWV1hZWltcXV5fYGFiY2RlZmdoaWprbG1ub3BxcnN0dXZ3eHl6e3x9fn+AgYKDhIWGh4iJiouMjY6PkJGSk5SVlpeYmZqbnJ2en6ChoqOkpaanqKmqq6ytrq+wsbKztLW2t7i5uru8vb6/wMHCw8TFxsfIycrLzM3Oz9DR0tPU1dbX2Nna29zd3t/g4eLj5OXm5+jp6uvs7e7v8PHy8/T19vf4+fr7/P3+/w==";
        assert_eq!(base64(enc).unwrap(), all);
        for bad in ["TW$u", "TWF"] {
            let e = base64(bad).unwrap_err();
            assert!(e.to_string().contains("b.vti"), "{bad}: {e}");
        }
    }
}
