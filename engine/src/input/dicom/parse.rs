//! The part of a DICOM file a volume needs: the file meta group, then the
//! data set's elements up to the pixel data, read through a bounded reader
//! (every length is checked against the file's size before anything is
//! read or skipped, and only the few elements kept are read into memory).

use crate::error::{Error, Result};
use crate::input::quoted;
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

/// The deepest nesting of sequences followed.
const MAX_DEPTH: usize = 32;
/// The largest value of a kept element (strings and numbers of a few bytes).
const MAX_VALUE: u64 = 1 << 16;
const UNDEFINED: u32 = 0xFFFF_FFFF;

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

/// The transfer syntax `uid` names, or a refusal naming it.
fn syntax(path: &Path, uid: &str) -> Result<Syntax> {
    match uid {
        "1.2.840.10008.1.2" => return Ok(IMPLICIT_LE),
        "1.2.840.10008.1.2.1" => return Ok(EXPLICIT_LE),
        "1.2.840.10008.1.2.2" => {
            return Ok(Syntax {
                explicit: true,
                big_endian: true,
            })
        }
        _ => {}
    }
    let name = match uid {
        "1.2.840.10008.1.2.1.99" => "Deflated Explicit VR Little Endian",
        "1.2.840.10008.1.2.4.50" => "JPEG Baseline",
        "1.2.840.10008.1.2.4.51" => "JPEG Extended",
        "1.2.840.10008.1.2.4.57" => "JPEG Lossless",
        "1.2.840.10008.1.2.4.70" => "JPEG Lossless, first-order prediction",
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
        "1.2.840.10008.1.2.5" => "RLE Lossless",
        u if u.starts_with("1.2.840.10008.1.2.4.10") => "MPEG video",
        _ => {
            return Err(Error::format(
                path,
                format!(
                    "unknown transfer syntax {}; supported are Implicit VR Little Endian \
                     (1.2.840.10008.1.2), Explicit VR Little Endian (1.2.840.10008.1.2.1) and \
                     Explicit VR Big Endian (1.2.840.10008.1.2.2)",
                    quoted(uid)
                ),
            ))
        }
    };
    Err(Error::format(
        path,
        format!(
            "transfer syntax {uid} ({name}) is not supported: only uncompressed pixel data \
             (Implicit or Explicit VR Little Endian, Explicit VR Big Endian) is read; \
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
    /// no pixel data).
    pub pixels: Option<(u64, u64)>,
    pub big_endian: bool,
}

/// A file read with every length checked against its size.
struct Bounded {
    reader: BufReader<File>,
    file: PathBuf,
    pos: u64,
    len: u64,
}

impl Bounded {
    fn error(&self, problem: impl Into<String>) -> Error {
        Error::format(&self.file, problem)
    }

    /// Fails unless `n` more bytes lie in the file.
    fn check(&self, n: u64, what: &dyn Fn() -> String) -> Result<()> {
        if self.pos.saturating_add(n) > self.len {
            return Err(self.error(format!(
                "truncated: {} claims {n} bytes at byte {} but the file has {} bytes",
                what(),
                self.pos,
                self.len
            )));
        }
        Ok(())
    }

    fn bytes<const N: usize>(&mut self, what: &dyn Fn() -> String) -> Result<[u8; N]> {
        self.check(N as u64, what)?;
        let mut b = [0u8; N];
        self.reader
            .read_exact(&mut b)
            .map_err(|e| Error::io(&self.file, e))?;
        self.pos += N as u64;
        Ok(b)
    }

    fn value(&mut self, n: u64, what: &dyn Fn() -> String) -> Result<Vec<u8>> {
        self.check(n, what)?;
        if n > MAX_VALUE {
            return Err(self.error(format!("{} of {n} bytes is implausibly long", what())));
        }
        let mut v = vec![0u8; n as usize];
        self.reader
            .read_exact(&mut v)
            .map_err(|e| Error::io(&self.file, e))?;
        self.pos += n;
        Ok(v)
    }

    fn skip(&mut self, n: u64, what: &dyn Fn() -> String) -> Result<()> {
        self.check(n, what)?;
        self.reader
            .seek_relative(n as i64)
            .map_err(|e| Error::io(&self.file, e))?;
        self.pos += n;
        Ok(())
    }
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
    crate::input::check_regular_file(path)?;
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut f = Bounded {
        reader: BufReader::with_capacity(1 << 14, file),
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
    let syntax = syntax(path, &uid)?;
    let mut h = Header {
        file: path.to_path_buf(),
        big_endian: syntax.big_endian,
        ..Header::default()
    };
    let big = syntax.big_endian;
    while let Some(raw) = pending
        .take()
        .map(Ok)
        .or_else(|| (f.pos < f.len).then(|| f.bytes::<4>(&|| "an element".into())))
    {
        let e = element(&mut f, raw?, syntax)?;
        if e.tag == PIXEL_DATA {
            if e.len == UNDEFINED {
                return Err(f.error(format!(
                    "the pixel data are encapsulated (compressed) although the transfer \
                     syntax {uid} is not"
                )));
            }
            f.check(e.len as u64, &|| "the pixel data (7FE0,0010)".into())?;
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

/// Reads the pixel data bytes of `h` (`n` of them) into `out`.
pub(super) fn read_pixels(h: &Header, n: usize, out: &mut Vec<u8>) -> Result<()> {
    let (offset, _) = h.pixels.expect("checked to have pixel data");
    let mut file = File::open(&h.file).map_err(|e| Error::io(&h.file, e))?;
    let len = file.metadata().map_err(|e| Error::io(&h.file, e))?.len();
    if offset + n as u64 > len {
        return Err(Error::format(
            &h.file,
            format!(
                "truncated: its {n} pixel data bytes at byte {offset} end past its {len} bytes \
                 (the file changed since it was read)"
            ),
        ));
    }
    file.seek(std::io::SeekFrom::Start(offset))
        .map_err(|e| Error::io(&h.file, e))?;
    out.resize(n, 0);
    file.read_exact(out).map_err(|e| Error::io(&h.file, e))
}
