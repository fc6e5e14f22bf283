//! The part of a DICOM file a volume needs: the file meta group, then the
//! data set's elements up to the pixel data, read through a bounded reader
//! (every length is checked against the file's size before anything is
//! read or skipped, and only the few elements kept are read into memory).
//! A deflated data set is inflated as it is read, at most
//! [`MAX_HEADER_BYTES`] of it before the pixel data; encapsulated pixel
//! data are located fragment by fragment and decoded when read.

use super::{jpeg, rle};
use crate::error::{Error, Result};
use crate::input::quoted;
use crate::limits::MAX_HEADER_BYTES;
use flate2::read::DeflateDecoder;
use std::fs::File;
use std::io::{BufRead, BufReader, Cursor, Read, Seek};
use std::path::{Path, PathBuf};

/// The deepest nesting of sequences followed.
const MAX_DEPTH: usize = 32;
/// The largest value of a kept element (strings and numbers of a few bytes).
const MAX_VALUE: u64 = 1 << 16;
const UNDEFINED: u32 = 0xFFFF_FFFF;
/// The most fragments the encapsulated pixel data of one image may have.
const MAX_FRAGMENTS: usize = 1 << 16;

const ITEM: (u16, u16) = (0xFFFE, 0xE000);
const ITEM_END: (u16, u16) = (0xFFFE, 0xE00D);
const SEQUENCE_END: (u16, u16) = (0xFFFE, 0xE0DD);
const PIXEL_DATA: (u16, u16) = (0x7FE0, 0x0010);

/// How the data set is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Syntax {
    pub explicit: bool,
    pub big_endian: bool,
}

const IMPLICIT_LE: Syntax = Syntax {
    explicit: false,
    big_endian: false,
};
const EXPLICIT_LE: Syntax = Syntax {
    explicit: true,
    big_endian: false,
};

/// How the pixel data (or the whole data set) of a transfer syntax are
/// compressed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) enum Compression {
    #[default]
    None,
    /// The data set after the file meta group is raw deflate.
    Deflate,
    /// Encapsulated RLE Lossless frames.
    Rle,
    /// Encapsulated JPEG Lossless (process 14) frames.
    JpegLossless,
}

/// The transfer syntaxes read, for the refusals.
const SUPPORTED: &str = "Implicit VR Little Endian (1.2.840.10008.1.2), Explicit VR Little \
                         Endian (1.2.840.10008.1.2.1), Explicit VR Big Endian \
                         (1.2.840.10008.1.2.2), Deflated Explicit VR Little Endian \
                         (1.2.840.10008.1.2.1.99), RLE Lossless (1.2.840.10008.1.2.5), JPEG \
                         Lossless (1.2.840.10008.1.2.4.57) and JPEG Lossless, first-order \
                         prediction (1.2.840.10008.1.2.4.70)";

/// The transfer syntax `uid` names, or a refusal naming it.
fn syntax(path: &Path, uid: &str) -> Result<(Syntax, Compression)> {
    let compressed = |c| Ok((EXPLICIT_LE, c));
    match uid {
        "1.2.840.10008.1.2" => return Ok((IMPLICIT_LE, Compression::None)),
        "1.2.840.10008.1.2.1" => return compressed(Compression::None),
        "1.2.840.10008.1.2.2" => {
            return Ok((
                Syntax {
                    explicit: true,
                    big_endian: true,
                },
                Compression::None,
            ))
        }
        "1.2.840.10008.1.2.1.99" => return compressed(Compression::Deflate),
        "1.2.840.10008.1.2.5" => return compressed(Compression::Rle),
        "1.2.840.10008.1.2.4.57" | "1.2.840.10008.1.2.4.70" => {
            return compressed(Compression::JpegLossless)
        }
        _ => {}
    }
    let name = match uid {
        "1.2.840.10008.1.2.4.50" => "JPEG Baseline",
        "1.2.840.10008.1.2.4.51" => "JPEG Extended",
        "1.2.840.10008.1.2.4.80" => "JPEG-LS Lossless",
        "1.2.840.10008.1.2.4.81" => "JPEG-LS Near-Lossless",
        "1.2.840.10008.1.2.4.90" => "JPEG 2000 Lossless",
        "1.2.840.10008.1.2.4.91" => "JPEG 2000",
        "1.2.840.10008.1.2.4.92" => "JPEG 2000 Part 2 Lossless",
        "1.2.840.10008.1.2.4.93" => "JPEG 2000 Part 2",
        "1.2.840.10008.1.2.4.201" => "HTJ2K Lossless",
        "1.2.840.10008.1.2.4.202" => "HTJ2K Lossless RPCL",
        "1.2.840.10008.1.2.4.203" => "HTJ2K",
        "1.2.840.10008.1.2.4.110" => "JPEG XL Lossless",
        "1.2.840.10008.1.2.4.112" => "JPEG XL",
        u if u.starts_with("1.2.840.10008.1.2.4.10") => "MPEG video",
        _ => {
            return Err(Error::format(
                path,
                format!(
                    "unknown transfer syntax {}; supported are {SUPPORTED}",
                    quoted(uid)
                ),
            ))
        }
    };
    Err(Error::format(
        path,
        format!(
            "transfer syntax {uid} ({name}) is not supported; read are {SUPPORTED}; \
             decompress the series first (e.g. `gdcmconv --raw` or `dcmdjpeg`)"
        ),
    ))
}

/// The elements of one file that a volume needs, and where its pixels are.
#[derive(Clone, Debug, Default)]
pub(super) struct Header {
    pub file: PathBuf,
    pub series_uid: Option<String>,
    pub series_description: Option<String>,
    pub position: Option<[f64; 3]>,
    pub orientation: Option<[f64; 6]>,
    /// Row spacing, column spacing.
    pub pixel_spacing: Option<[f64; 2]>,
    pub slice_thickness: Option<f64>,
    pub instance: Option<i64>,
    pub rows: Option<u16>,
    pub columns: Option<u16>,
    pub frames: Option<i64>,
    pub samples_per_pixel: Option<u16>,
    pub photometric: Option<String>,
    pub bits_allocated: Option<u16>,
    pub bits_stored: Option<u16>,
    pub high_bit: Option<u16>,
    pub pixel_representation: Option<u16>,
    pub slope: Option<f64>,
    pub intercept: Option<f64>,
    /// Where the pixel data start, and their length (`None`: the file has
    /// no pixel data): in the file, or in the inflated data set for
    /// [`Compression::Deflate`]; encapsulated, the first fragment and the
    /// fragments' total length.
    pub pixels: Option<(u64, u64)>,
    pub big_endian: bool,
    pub compression: Compression,
    /// Where the deflated data set starts in the file.
    pub deflate_start: u64,
    /// The offsets and lengths of the fragments of encapsulated pixel data
    /// (the Basic Offset Table left out).
    pub fragments: Vec<(u64, u64)>,
}

/// The inflating reader of a deflated data set: the bytes already read
/// past the file meta group, then the rest of the file.
type Inflater = BufReader<DeflateDecoder<std::io::Chain<Cursor<Vec<u8>>, BufReader<File>>>>;

enum Source {
    File(BufReader<File>),
    Inflate(Box<Inflater>),
}

/// A file read with every length checked against its size (or, inflating,
/// against [`MAX_HEADER_BYTES`]).
struct Bounded {
    reader: Source,
    file: PathBuf,
    pos: u64,
    len: u64,
}

impl Bounded {
    fn error(&self, problem: impl Into<String>) -> Error {
        Error::format(&self.file, problem)
    }

    fn inflating(&self) -> bool {
        matches!(self.reader, Source::Inflate(_))
    }

    /// Fails unless `n` more bytes may be read.
    fn check(&self, n: u64, what: &dyn Fn() -> String) -> Result<()> {
        if self.pos.saturating_add(n) > self.len {
            return Err(self.error(if self.inflating() {
                format!(
                    "{} claims {n} bytes at byte {} of the inflated data set, past the {} \
                     bytes read of a deflated data set before its pixel data",
                    what(),
                    self.pos,
                    self.len
                )
            } else {
                format!(
                    "truncated: {} claims {n} bytes at byte {} but the file has {} bytes",
                    what(),
                    self.pos,
                    self.len
                )
            }));
        }
        Ok(())
    }

    /// The error of a failed read: the end of a deflated data set or its
    /// corruption, else the file's I/O error.
    fn read_error(&self, e: std::io::Error, what: &dyn Fn() -> String) -> Error {
        if !self.inflating() {
            return Error::io(&self.file, e);
        }
        inflate_error(&self.file, e, self.pos, &what())
    }

    fn read_exact(&mut self, buf: &mut [u8], what: &dyn Fn() -> String) -> Result<()> {
        let r = match &mut self.reader {
            Source::File(f) => f.read_exact(buf),
            Source::Inflate(f) => f.read_exact(buf),
        };
        r.map_err(|e| self.read_error(e, what))?;
        self.pos += buf.len() as u64;
        Ok(())
    }

    /// Whether the data set has ended.
    fn at_end(&mut self) -> Result<bool> {
        match &mut self.reader {
            Source::File(_) => Ok(self.pos >= self.len),
            Source::Inflate(f) => match f.fill_buf() {
                Ok(b) => Ok(b.is_empty()),
                Err(e) => Err(inflate_error(&self.file, e, self.pos, "an element")),
            },
        }
    }

    fn bytes<const N: usize>(&mut self, what: &dyn Fn() -> String) -> Result<[u8; N]> {
        self.check(N as u64, what)?;
        let mut b = [0u8; N];
        self.read_exact(&mut b, what)?;
        Ok(b)
    }

    fn value(&mut self, n: u64, what: &dyn Fn() -> String) -> Result<Vec<u8>> {
        self.check(n, what)?;
        if n > MAX_VALUE {
            return Err(self.error(format!("{} of {n} bytes is implausibly long", what())));
        }
        let mut v = vec![0u8; n as usize];
        self.read_exact(&mut v, what)?;
        Ok(v)
    }

    fn skip(&mut self, n: u64, what: &dyn Fn() -> String) -> Result<()> {
        self.check(n, what)?;
        match &mut self.reader {
            Source::File(f) => f
                .seek_relative(n as i64)
                .map_err(|e| Error::io(&self.file, e))?,
            Source::Inflate(f) => {
                let copied = std::io::copy(&mut f.take(n), &mut std::io::sink())
                    .map_err(|e| inflate_error(&self.file, e, self.pos, &what()))?;
                if copied < n {
                    return Err(inflate_error(
                        &self.file,
                        std::io::ErrorKind::UnexpectedEof.into(),
                        self.pos + copied,
                        &what(),
                    ));
                }
            }
        }
        self.pos += n;
        Ok(())
    }
}

/// The error of reading `what` at byte `pos` of a deflated data set.
fn inflate_error(file: &Path, e: std::io::Error, pos: u64, what: &str) -> Error {
    let problem = if e.kind() == std::io::ErrorKind::UnexpectedEof {
        format!("truncated: the deflated data set ends inside {what} (inflated byte {pos})")
    } else {
        format!("the deflated data set is corrupt near inflated byte {pos} ({what}): {e}")
    };
    Error::format(file, problem)
}

fn u16_of(b: [u8; 2], big: bool) -> u16 {
    if big {
        u16::from_be_bytes(b)
    } else {
        u16::from_le_bytes(b)
    }
}

fn u32_of(b: [u8; 4], big: bool) -> u32 {
    if big {
        u32::from_be_bytes(b)
    } else {
        u32::from_le_bytes(b)
    }
}

fn tag_name(tag: (u16, u16)) -> String {
    format!("element ({:04X},{:04X})", tag.0, tag.1)
}

/// An element's header: its tag, VR (explicit syntaxes) and length.
struct Element {
    tag: (u16, u16),
    vr: [u8; 2],
    len: u32,
}

/// Value representations whose length is four bytes after two reserved.
fn long_vr(vr: [u8; 2]) -> bool {
    matches!(
        &vr,
        b"OB"
            | b"OD"
            | b"OF"
            | b"OL"
            | b"OV"
            | b"OW"
            | b"SQ"
            | b"SV"
            | b"UC"
            | b"UN"
            | b"UR"
            | b"UT"
            | b"UV"
    )
}

/// Reads the element header whose tag bytes are `raw`.
fn element(f: &mut Bounded, raw: [u8; 4], syntax: Syntax) -> Result<Element> {
    let big = syntax.big_endian;
    let tag = (u16_of([raw[0], raw[1]], big), u16_of([raw[2], raw[3]], big));
    let what = || tag_name(tag);
    // Items and delimiters have no VR in any syntax.
    if !syntax.explicit || tag.0 == 0xFFFE {
        let len = u32_of(f.bytes(&what)?, big);
        return Ok(Element {
            tag,
            vr: *b"UN",
            len,
        });
    }
    let vr: [u8; 2] = f.bytes(&what)?;
    if !vr.iter().all(u8::is_ascii_uppercase) {
        return Err(f.error(format!(
            "{} at byte {} has no value representation ({:02X} {:02X}) although the transfer \
             syntax is explicit VR",
            what(),
            f.pos - 6,
            vr[0],
            vr[1]
        )));
    }
    let len = if long_vr(vr) {
        f.bytes::<2>(&what)?;
        u32_of(f.bytes(&what)?, big)
    } else {
        u16_of(f.bytes(&what)?, big) as u32
    };
    Ok(Element { tag, vr, len })
}

/// Skips the items of a sequence of undefined length, up to and including
/// its delimiter (nested sequences of undefined length too).
fn skip_sequence(f: &mut Bounded, syntax: Syntax, depth: usize) -> Result<()> {
    if depth > MAX_DEPTH {
        return Err(f.error(format!(
            "sequences nested more than {MAX_DEPTH} deep at byte {}",
            f.pos
        )));
    }
    loop {
        let raw = f.bytes(&|| "a sequence item".to_string())?;
        let e = element(f, raw, syntax)?;
        match e.tag {
            SEQUENCE_END => return Ok(()),
            ITEM if e.len == UNDEFINED => skip_item(f, syntax, depth)?,
            ITEM => f.skip(e.len as u64, &|| "a sequence item".to_string())?,
            other => {
                return Err(f.error(format!(
                    "{} inside a sequence of undefined length at byte {}, where an item or \
                     the sequence's end was expected",
                    tag_name(other),
                    f.pos
                )))
            }
        }
    }
}

/// Skips the elements of an item of undefined length, up to and including
/// its delimiter.
fn skip_item(f: &mut Bounded, syntax: Syntax, depth: usize) -> Result<()> {
    loop {
        let raw = f.bytes(&|| "an item's element".to_string())?;
        let e = element(f, raw, syntax)?;
        if e.tag == ITEM_END {
            return Ok(());
        }
        skip_value(f, &e, syntax, depth + 1)?;
    }
}

/// Skips the value of `e`: its length, or the items of a sequence of
/// undefined length (whose content is implicit VR for VR UN).
fn skip_value(f: &mut Bounded, e: &Element, syntax: Syntax, depth: usize) -> Result<()> {
    if e.len == UNDEFINED {
        let inner = if syntax.explicit && &e.vr == b"UN" {
            IMPLICIT_LE
        } else {
            syntax
        };
        return skip_sequence(f, inner, depth);
    }
    f.skip(e.len as u64, &|| tag_name(e.tag))
}

/// A string value without its padding.
fn text(v: &[u8]) -> String {
    String::from_utf8_lossy(v)
        .trim_matches(|c: char| c == ' ' || c == '\0')
        .to_string()
}

/// The numbers of a DS or IS value (`\`-separated); `None` unless every
/// one parses as a finite number.
fn numbers(v: &[u8]) -> Option<Vec<f64>> {
    text(v)
        .split('\\')
        .map(|s| s.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect()
}

fn array<const N: usize>(v: &[u8]) -> Option<[f64; N]> {
    numbers(v)?.try_into().ok()
}

/// Reads the header of the DICOM file at `path`: the file meta group, then
/// the data set up to its pixel data.
pub(super) fn read_header(path: &Path) -> Result<Header> {
    let file = crate::regular_file::open(path)?;
    let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut f = Bounded {
        reader: Source::File(BufReader::with_capacity(1 << 14, file)),
        file: path.to_path_buf(),
        pos: 0,
        len,
    };
    if len < 132 {
        return Err(f.error(format!(
            "not a DICOM file: {len} bytes, too short for the preamble and DICM"
        )));
    }
    f.skip(128, &|| "the preamble".into())?;
    if &f.bytes::<4>(&|| "the magic".into())? != b"DICM" {
        return Err(f.error("not a DICOM file: no DICM after the 128-byte preamble"));
    }
    // The file meta group: explicit VR little endian, up to the first
    // element of another group.
    let mut transfer = None;
    let mut pending = None;
    while f.pos < f.len {
        let raw = f.bytes::<4>(&|| "an element".into())?;
        if u16::from_le_bytes([raw[0], raw[1]]) != 0x0002 {
            pending = Some(raw);
            break;
        }
        let e = element(&mut f, raw, EXPLICIT_LE)?;
        if e.tag == (0x0002, 0x0010) {
            transfer = Some(text(&f.value(e.len as u64, &|| tag_name(e.tag))?));
        } else {
            skip_value(&mut f, &e, EXPLICIT_LE, 0)?;
        }
    }
    let uid = transfer
        .ok_or_else(|| f.error("the file meta group has no transfer syntax (0002,0010)"))?;
    let (syntax, compression) = syntax(path, &uid)?;
    let mut h = Header {
        file: path.to_path_buf(),
        big_endian: syntax.big_endian,
        compression,
        ..Header::default()
    };
    if compression == Compression::Deflate {
        // The data set, from the bytes already read past the meta group,
        // is inflated from here on; its offsets are the inflated ones.
        let Source::File(file) = f.reader else {
            unreachable!("the file meta group is read from the file")
        };
        let read = pending.take().map_or_else(Vec::new, |raw| raw.to_vec());
        h.deflate_start = f.pos - read.len() as u64;
        f.reader = Source::Inflate(Box::new(BufReader::with_capacity(
            1 << 14,
            DeflateDecoder::new(Cursor::new(read).chain(file)),
        )));
        (f.pos, f.len) = (0, MAX_HEADER_BYTES as u64);
    }
    let big = syntax.big_endian;
    loop {
        let raw = match pending.take() {
            Some(raw) => raw,
            None if f.at_end()? => break,
            None => f.bytes::<4>(&|| "an element".into())?,
        };
        let e = element(&mut f, raw, syntax)?;
        if e.tag == PIXEL_DATA {
            let encapsulated = matches!(compression, Compression::Rle | Compression::JpegLossless);
            if e.len == UNDEFINED && !encapsulated {
                return Err(f.error(format!(
                    "the pixel data are encapsulated (compressed) although the transfer \
                     syntax {uid} is not"
                )));
            }
            if e.len != UNDEFINED && encapsulated {
                return Err(f.error(format!(
                    "the pixel data have a defined length of {} bytes, but the transfer syntax \
                     {uid} encapsulates them (items of undefined length expected)",
                    e.len
                )));
            }
            if encapsulated {
                h.fragments = fragments(&mut f)?;
                let total = h.fragments.iter().map(|&(_, n)| n).sum();
                let first = h.fragments.first().map_or(f.pos, |&(at, _)| at);
                h.pixels = Some((first, total));
                return Ok(h);
            }
            // Inflated pixel data are checked against the image's size
            // instead, and read up to it.
            if compression != Compression::Deflate {
                f.check(e.len as u64, &|| "the pixel data (7FE0,0010)".into())?;
            }
            h.pixels = Some((f.pos, e.len as u64));
            return Ok(h);
        }
        if matches!(e.tag, ITEM | ITEM_END | SEQUENCE_END) {
            return Err(f.error(format!(
                "{} at byte {} outside any sequence",
                tag_name(e.tag),
                f.pos
            )));
        }
        let kept = matches!(
            e.tag,
            (0x0008, 0x103E)
                | (0x0018, 0x0050)
                | (0x0020, 0x000E)
                | (0x0020, 0x0013)
                | (0x0020, 0x0032)
                | (0x0020, 0x0037)
                | (0x0028, 0x0002)
                | (0x0028, 0x0004)
                | (0x0028, 0x0008)
                | (0x0028, 0x0010)
                | (0x0028, 0x0011)
                | (0x0028, 0x0030)
                | (0x0028, 0x0100)
                | (0x0028, 0x0101)
                | (0x0028, 0x0102)
                | (0x0028, 0x0103)
                | (0x0028, 0x1052)
                | (0x0028, 0x1053)
        );
        if !kept || e.len == UNDEFINED {
            skip_value(&mut f, &e, syntax, 0)?;
            continue;
        }
        let v = f.value(e.len as u64, &|| tag_name(e.tag))?;
        let us = || (v.len() == 2).then(|| u16_of([v[0], v[1]], big));
        match e.tag {
            (0x0008, 0x103E) => h.series_description = Some(text(&v)),
            (0x0018, 0x0050) => h.slice_thickness = array::<1>(&v).map(|[t]| t),
            (0x0020, 0x000E) => h.series_uid = Some(text(&v)),
            (0x0020, 0x0013) => h.instance = array::<1>(&v).map(|[n]| n as i64),
            (0x0020, 0x0032) => h.position = array(&v),
            (0x0020, 0x0037) => h.orientation = array(&v),
            (0x0028, 0x0002) => h.samples_per_pixel = us(),
            (0x0028, 0x0004) => h.photometric = Some(text(&v)),
            (0x0028, 0x0008) => h.frames = array::<1>(&v).map(|[n]| n as i64),
            (0x0028, 0x0010) => h.rows = us(),
            (0x0028, 0x0011) => h.columns = us(),
            (0x0028, 0x0030) => h.pixel_spacing = array(&v),
            (0x0028, 0x0100) => h.bits_allocated = us(),
            (0x0028, 0x0101) => h.bits_stored = us(),
            (0x0028, 0x0102) => h.high_bit = us(),
            (0x0028, 0x0103) => h.pixel_representation = us(),
            (0x0028, 0x1052) => h.intercept = array::<1>(&v).map(|[b]| b),
            (0x0028, 0x1053) => h.slope = array::<1>(&v).map(|[m]| m),
            _ => {}
        }
    }
    Ok(h)
}

/// The fragments of encapsulated pixel data (after their Basic Offset
/// Table) up to the sequence delimiter: where each starts and its length.
fn fragments(f: &mut Bounded) -> Result<Vec<(u64, u64)>> {
    let what = || "an item of the encapsulated pixel data".to_string();
    let mut out = Vec::new();
    let mut offset_table = true;
    loop {
        let at = f.pos;
        let raw = f.bytes::<4>(&what)?;
        let tag = (
            u16::from_le_bytes([raw[0], raw[1]]),
            u16::from_le_bytes([raw[2], raw[3]]),
        );
        let len = u32::from_le_bytes(f.bytes::<4>(&what)?);
        match tag {
            SEQUENCE_END => return Ok(out),
            ITEM if len == UNDEFINED => {
                return Err(f.error(format!(
                    "a fragment of the encapsulated pixel data at byte {at} has an undefined \
                     length"
                )))
            }
            ITEM => {
                f.check(len as u64, &what)?;
                if !offset_table {
                    if out.len() == MAX_FRAGMENTS {
                        return Err(f.error(format!(
                            "more than {MAX_FRAGMENTS} fragments of encapsulated pixel data"
                        )));
                    }
                    out.push((f.pos, len as u64));
                }
                offset_table = false;
                f.skip(len as u64, &what)?;
            }
            other => {
                return Err(f.error(format!(
                    "{} at byte {at} inside the encapsulated pixel data, where a fragment or \
                     the sequence's end was expected",
                    tag_name(other)
                )))
            }
        }
    }
}

/// The size of an image: its pixels, and the bytes of each sample.
#[derive(Clone, Copy, Debug)]
pub(super) struct Frame {
    pub columns: usize,
    pub rows: usize,
    pub bytes: usize,
}

impl Frame {
    pub fn len(&self) -> usize {
        self.columns * self.rows * self.bytes
    }

    /// The most compressed bytes an image of this size is read from: RLE
    /// and lossless JPEG expand incompressible data by far less than this.
    pub fn max_compressed(&self) -> u64 {
        2 * self.len() as u64 + 65536
    }
}

/// Reads the pixel data of `h`, an image of `frame`'s size, into `out`:
/// its bytes as stored, or decoded to little-endian samples.
pub(super) fn read_pixels(h: &Header, frame: Frame, out: &mut Vec<u8>) -> Result<()> {
    let (offset, _) = h.pixels.expect("checked to have pixel data");
    let n = frame.len();
    let mut file = File::open(&h.file).map_err(|e| Error::io(&h.file, e))?;
    let len = file.metadata().map_err(|e| Error::io(&h.file, e))?.len();
    let changed = |what: &str, at: u64, n: u64| {
        Error::format(
            &h.file,
            format!(
                "truncated: {what} of {n} bytes at byte {at} end past its {len} bytes (the file \
                 changed since it was read)"
            ),
        )
    };
    match h.compression {
        Compression::None => {
            if offset + n as u64 > len {
                return Err(changed("its pixel data", offset, n as u64));
            }
            file.seek(std::io::SeekFrom::Start(offset))
                .map_err(|e| Error::io(&h.file, e))?;
            out.resize(n, 0);
            file.read_exact(out).map_err(|e| Error::io(&h.file, e))
        }
        Compression::Deflate => {
            file.seek(std::io::SeekFrom::Start(h.deflate_start))
                .map_err(|e| Error::io(&h.file, e))?;
            // Inflated: the elements before the pixel data (at most
            // MAX_HEADER_BYTES, as the header was read), then the pixels.
            let mut inflater = DeflateDecoder::new(BufReader::new(file));
            let what = || "the pixel data (7FE0,0010)".to_string();
            let skipped = std::io::copy(&mut (&mut inflater).take(offset), &mut std::io::sink())
                .map_err(|e| inflate_error(&h.file, e, 0, &what()))?;
            if skipped < offset {
                return Err(inflate_error(
                    &h.file,
                    std::io::ErrorKind::UnexpectedEof.into(),
                    skipped,
                    &what(),
                ));
            }
            out.resize(n, 0);
            inflater
                .read_exact(out)
                .map_err(|e| inflate_error(&h.file, e, offset, &what()))
        }
        Compression::Rle | Compression::JpegLossless => {
            let mut data = Vec::new();
            for &(at, n) in &h.fragments {
                if at + n > len {
                    return Err(changed("a fragment of its pixel data", at, n));
                }
                file.seek(std::io::SeekFrom::Start(at))
                    .map_err(|e| Error::io(&h.file, e))?;
                let start = data.len();
                data.resize(start + n as usize, 0);
                file.read_exact(&mut data[start..])
                    .map_err(|e| Error::io(&h.file, e))?;
            }
            let decoded = if h.compression == Compression::Rle {
                rle::decode(&data, frame.columns * frame.rows, frame.bytes, out)
            } else {
                jpeg::decode(&data, frame, out)
            };
            decoded.map_err(|problem| Error::format(&h.file, problem))
        }
    }
}
