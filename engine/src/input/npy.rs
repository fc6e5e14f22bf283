//! NumPy `.npy` files (format versions 1.0, 2.0 and 3.0) holding one 3-D
//! array, as `numpy.save` writes them.
//!
//! - The header is the Python literal `{'descr': …, 'fortran_order': …,
//!   'shape': (…)}`; keys in any order, integers as Python writes them.
//! - Axes: a C-order array of shape `(nz, ny, nx)` (NumPy's usual
//!   `volume[z, y, x]`, the last axis fastest) or a Fortran-order one of
//!   shape `(nx, ny, nz)` (the first fastest); either way the samples lie
//!   x fastest, so both are read, and streamed, as they are. More axes are
//!   read when all but three have size 1 (a batch or channel axis of one).
//! - Types: `u1` (and `b1`, a mask, as u8), `u2`, `i2` and `f4` as they
//!   are, `i1` as i16 and `f2` as f32 (exactly), `i4`, `u4`, `i8`, `u8` and
//!   `f8` as f32 (rounded to the nearest, with a note); either byte order.
//! - The file holds nothing after the samples; spacing 1 and origin 0 (the
//!   format has none: `--spacing` gives it).
//!
//! Structured, object, string, complex and 128-bit arrays, shapes without three axes of more than one sample, and `.npz`
//! archives are [`Error::Format`] errors naming the file; float data with
//! NaN or ±Inf is refused (see [`crate::input`]).

use super::disk_type::{typed_stream, DiskType, TypedSamples};
use super::{quoted, size_mismatch_of, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// The magic string every `.npy` file starts with.
const MAGIC: &[u8] = b"\x93NUMPY";

/// Reads a `.npy` volume.
pub fn read_npy(path: &Path) -> Result<Volume> {
    super::volume_from_stream(open_sample_stream(path)?)
}

/// Opens a `.npy` file's samples as a stream positioned at the first
/// sample, reading only its header; sizes are checked here.
pub(crate) fn open_sample_stream(path: &Path) -> Result<SampleStream> {
    let io = |e: std::io::Error| Error::io(path, e);
    let mut file = crate::regular_file::open(path)?;
    let h = read_header(path, &mut file)?;
    let expected = h.ty.file_bytes(path, h.dims)?;
    let found = file
        .metadata()
        .map_err(io)?
        .len()
        .saturating_sub(h.data_start);
    if found != expected {
        let m = size_mismatch_of("array data", h.dims, h.type_name, expected, found);
        return Err(Error::format(path, m));
    }
    file.seek(SeekFrom::Start(h.data_start)).map_err(io)?;
    let reader: Box<dyn Read + Send> =
        Box::new(BufReader::with_capacity(1 << 20, file).take(expected));
    let samples = TypedSamples {
        data_path: path.to_path_buf(),
        dims: h.dims,
        ty: h.ty,
        type_name: h.type_name,
        big_endian: h.big_endian,
        spacing: [1.0; 3],
        origin: [0.0; 3],
        scale: None,
        compressed: false,
        what: "array data".into(),
    };
    Ok(typed_stream(reader, samples))
}

/// What a `.npy` header says, checked.
#[derive(Debug, PartialEq)]
struct NpyHeader {
    /// Samples per axis, x fastest.
    dims: [usize; 3],
    ty: DiskType,
    /// NumPy's name of the type, for messages (`uint8`, `float64`, …).
    type_name: &'static str,
    big_endian: bool,
    /// Where the samples start in the file.
    data_start: u64,
}

/// The header at the start of `file`.
fn read_header(path: &Path, file: &mut impl Read) -> Result<NpyHeader> {
    let mut head = Vec::new();
    (&mut *file)
        .take(12)
        .read_to_end(&mut head)
        .map_err(|e| Error::io(path, e))?;
    let (len, at) = header_length(path, &head)?;
    if len > crate::limits::MAX_HEADER_BYTES {
        return Err(Error::format(
            path,
            format!("the header claims {len} bytes: too long for a .npy header"),
        ));
    }
    let mut text = head.split_off(at.min(head.len()));
    (&mut *file)
        .take((len - text.len().min(len)) as u64)
        .read_to_end(&mut text)
        .map_err(|e| Error::io(path, e))?;
    text.truncate(len);
    if text.len() < len {
        return Err(Error::format(
            path,
            format!(
                "the file ends inside its header ({} of {len} bytes)",
                text.len()
            ),
        ));
    }
    let text = std::str::from_utf8(&text)
        .map_err(|_| Error::format(path, "the header is not text (UTF-8)"))?;
    parse_header(path, text, (at + len) as u64)
}

/// The header's length and where it starts, from the first bytes of the
/// file (magic, version, length).
fn header_length(path: &Path, head: &[u8]) -> Result<(usize, usize)> {
    if head.starts_with(b"PK\x03\x04") {
        return Err(Error::format(
            path,
            "a NumPy .npz archive: tetralod reads single arrays; save one with numpy.save \
             (a .npy file)",
        ));
    }
    if !head.starts_with(MAGIC) {
        return Err(Error::format(
            path,
            "not a NumPy .npy file (no \\x93NUMPY magic)",
        ));
    }
    if head.len() < 10 {
        return Err(Error::format(path, "the file ends inside its preamble"));
    }
    match head[6] {
        1 => Ok((u16::from_le_bytes([head[8], head[9]]) as usize, 10)),
        2 | 3 if head.len() == 12 => Ok((
            u32::from_le_bytes([head[8], head[9], head[10], head[11]]) as usize,
            12,
        )),
        2 | 3 => Err(Error::format(path, "the file ends inside its preamble")),
        v => Err(Error::format(
            path,
            format!(
                "format version {v}.{} unsupported (1.0, 2.0 and 3.0 are read)",
                head[7]
            ),
        )),
    }
}

/// The dictionary of `text` checked as a volume's header; the samples start
/// at `data_start`.
fn parse_header(path: &Path, text: &str, data_start: u64) -> Result<NpyHeader> {
    let bad = |m: String| Error::format(path, m);
    let entries = parse_dict(text).ok_or_else(|| {
        bad(format!(
            "the header {} is not the dictionary numpy.save writes",
            quoted(text.trim())
        ))
    })?;
    let entry = |key: &str| {
        let mut found = entries.iter().filter(|(k, _)| k == key).map(|(_, v)| v);
        match (found.next(), found.next()) {
            (Some(v), None) => Ok(v),
            (None, _) => Err(bad(format!("the header has no '{key}'"))),
            (Some(_), Some(_)) => Err(bad(format!("the header gives '{key}' twice"))),
        }
    };
    let (ty, type_name, big_endian) = match entry("descr")? {
        Literal::Text(descr) => type_of(descr).ok_or_else(|| {
            bad(format!(
                "dtype {} unsupported; supported are uint8, bool, uint16, int16, float32, \
                 int8 read as int16, float16 read as float32, and int32, uint32, int64, uint64 \
                 and float64 read as float32",
                quoted(descr)
            ))
        })?,
        Literal::Tuple(_) => {
            return Err(bad(
                "a structured dtype (fields): tetralod reads arrays of one number a sample".into(),
            ))
        }
        _ => return Err(bad("'descr' is not a dtype string".into())),
    };
    let fortran = match entry("fortran_order")? {
        Literal::Bool(b) => *b,
        _ => return Err(bad("'fortran_order' is neither True nor False".into())),
    };
    let Literal::Tuple(shape) = entry("shape")? else {
        return Err(bad("'shape' is not a tuple".into()));
    };
    let mut sizes = Vec::with_capacity(shape.len());
    for s in shape {
        match s {
            Literal::Int(n) => sizes.push(*n),
            _ => return Err(bad("'shape' holds something other than integers".into())),
        }
    }
    let shape_text = || {
        let s: Vec<String> = sizes.iter().map(u64::to_string).collect();
        format!("({})", s.join(", "))
    };
    // Axes of size 1 beyond three are dropped: the samples' order stays.
    let mut axes = sizes.clone();
    while axes.len() > 3 {
        match axes.iter().position(|&n| n == 1) {
            Some(i) => axes.remove(i),
            None => break,
        };
    }
    if axes.len() != 3 || axes.contains(&0) {
        return Err(bad(format!(
            "shape {} is not a volume: it needs three axes of at least one sample (more only \
             of size 1)",
            shape_text()
        )));
    }
    let size =
        |n: u64| usize::try_from(n).map_err(|_| bad(format!("shape {} overflows", shape_text())));
    let [a, b, c] = [size(axes[0])?, size(axes[1])?, size(axes[2])?];
    let dims = if fortran { [a, b, c] } else { [c, b, a] };
    Ok(NpyHeader {
        dims,
        ty,
        type_name,
        big_endian,
        data_start,
    })
}

/// The type a dtype string names (`<f4`, `|u1`, …): the type, NumPy's name
/// of it and whether it is big-endian.
fn type_of(descr: &str) -> Option<(DiskType, &'static str, bool)> {
    let (order, code) = match descr.as_bytes().first()? {
        b'<' | b'>' | b'|' | b'=' => descr.split_at(1),
        _ => ("=", descr),
    };
    let (ty, name) = match code {
        "u1" | "B" => (DiskType::Sample(SampleType::U8), "uint8"),
        "b1" | "?" => (DiskType::Sample(SampleType::U8), "bool"),
        "i1" | "b" => (DiskType::I8, "int8"),
        "u2" => (DiskType::Sample(SampleType::U16), "uint16"),
        "i2" => (DiskType::Sample(SampleType::I16), "int16"),
        "f4" => (DiskType::Sample(SampleType::F32), "float32"),
        "i4" => (DiskType::I32, "int32"),
        "u4" => (DiskType::U32, "uint32"),
        "i8" => (DiskType::I64, "int64"),
        "u8" => (DiskType::U64, "uint64"),
        "f2" | "e" => (DiskType::F16, "float16"),
        "f8" => (DiskType::F64, "float64"),
        _ => return None,
    };
    // `=` is the writer's own order: NumPy writes it as `<` or `>`, so it
    // only appears in hand-made headers, read here as little-endian.
    Some((ty, name, order == ">"))
}

/// A value of the header's Python literal.
#[derive(Debug, PartialEq)]
enum Literal {
    Text(String),
    Int(u64),
    Bool(bool),
    /// A tuple or a list.
    Tuple(Vec<Literal>),
    None,
}

/// The entries of a dictionary of string keys (the whole of `text` but
/// white space), or `None` if `text` is no such literal.
fn parse_dict(text: &str) -> Option<Vec<(String, Literal)>> {
    let mut p = Parser {
        s: text.as_bytes(),
        at: 0,
    };
    p.expect(b'{')?;
    let mut entries = Vec::new();
    loop {
        if p.eat(b'}') {
            break;
        }
        let Literal::Text(key) = p.value(0)? else {
            return None;
        };
        p.expect(b':')?;
        entries.push((key, p.value(0)?));
        if !p.eat(b',') {
            p.expect(b'}')?;
            break;
        }
    }
    p.skip_space();
    (p.at == p.s.len()).then_some(entries)
}

/// Nesting deeper than this is refused (a hostile header of brackets).
const MAX_DEPTH: usize = 8;

/// A reader of the header's literal.
struct Parser<'a> {
    s: &'a [u8],
    at: usize,
}

impl Parser<'_> {
    fn skip_space(&mut self) {
        while self.s.get(self.at).is_some_and(u8::is_ascii_whitespace) {
            self.at += 1;
        }
    }

    /// Takes `c` (after white space) if it comes next.
    fn eat(&mut self, c: u8) -> bool {
        self.skip_space();
        let next = self.s.get(self.at) == Some(&c);
        self.at += next as usize;
        next
    }

    fn expect(&mut self, c: u8) -> Option<()> {
        self.eat(c).then_some(())
    }

    /// The literal that comes next, `depth` brackets deep.
    fn value(&mut self, depth: usize) -> Option<Literal> {
        self.skip_space();
        let c = *self.s.get(self.at)?;
        match c {
            b'\'' | b'"' => {
                let end = self.s[self.at + 1..].iter().position(|&b| b == c)?;
                let text = std::str::from_utf8(&self.s[self.at + 1..self.at + 1 + end]).ok()?;
                self.at += end + 2;
                Some(Literal::Text(text.to_string()))
            }
            b'(' | b'[' if depth < MAX_DEPTH => {
                let close = if c == b'(' { b')' } else { b']' };
                self.at += 1;
                let mut items = Vec::new();
                loop {
                    if self.eat(close) {
                        return Some(Literal::Tuple(items));
                    }
                    items.push(self.value(depth + 1)?);
                    if !self.eat(b',') {
                        self.expect(close)?;
                        return Some(Literal::Tuple(items));
                    }
                }
            }
            b'0'..=b'9' => {
                let digits = self.s[self.at..]
                    .iter()
                    .take_while(|b| b.is_ascii_digit())
                    .count();
                let n = std::str::from_utf8(&self.s[self.at..self.at + digits])
                    .ok()?
                    .parse()
                    .ok()?;
                self.at += digits;
                // Python 2 wrote long integers with an `L`.
                if matches!(self.s.get(self.at), Some(b'L' | b'l')) {
                    self.at += 1;
                }
                Some(Literal::Int(n))
            }
            _ => {
                let word = self.s[self.at..]
                    .iter()
                    .take_while(|b| b.is_ascii_alphabetic())
                    .count();
                let literal = match &self.s[self.at..self.at + word] {
                    b"True" => Literal::Bool(true),
                    b"False" => Literal::Bool(false),
                    b"None" => Literal::None,
                    _ => return None,
                };
                self.at += word;
                Some(literal)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(text: &str) -> Result<NpyHeader> {
        parse_header(Path::new("a.npy"), text, 128)
    }

    /// Headers as NumPy writes them (C and Fortran order, Python 2's long
    /// integers, a fourth axis of one) give x-fastest dims and the type.
    #[test]
    fn numpy_headers_parse() {
        let h =
            header("{'descr': '<f4', 'fortran_order': False, 'shape': (5, 6, 7), }   \n").unwrap();
        assert_eq!(h.dims, [7, 6, 5]);
        assert_eq!(
            (h.ty, h.type_name, h.big_endian),
            (DiskType::Sample(SampleType::F32), "float32", false)
        );
        assert_eq!(h.data_start, 128);
        let h = header("{'shape': (5L, 6L, 7L), 'fortran_order': True, 'descr': '>i4'}").unwrap();
        assert_eq!(
            (h.dims, h.ty, h.big_endian),
            ([5, 6, 7], DiskType::I32, true)
        );
        let h =
            header("{\"descr\": \"|b1\", \"fortran_order\": False, \"shape\": (1, 2, 1, 3, 4)}")
                .unwrap();
        assert_eq!((h.dims, h.type_name), ([4, 3, 2], "bool"));
        // Axes of one are kept when there are only three.
        assert_eq!(
            header("{'descr': '|u1', 'fortran_order': False, 'shape': (1, 2, 3)}")
                .unwrap()
                .dims,
            [3, 2, 1]
        );
    }

    /// Each refusal says what is wrong and names the file.
    #[test]
    fn unsupported_headers_are_refused_by_name() {
        let cases = [
            ("{'descr': '<f16', 'fortran_order': False, 'shape': (2, 2, 2)}", "\"<f16\" unsupported"),
            ("{'descr': '|O', 'fortran_order': False, 'shape': (2, 2, 2)}", "\"|O\" unsupported"),
            ("{'descr': '<c8', 'fortran_order': False, 'shape': (2, 2, 2)}", "unsupported"),
            ("{'descr': [('x', '<f4'), ('y', '<f4')], 'fortran_order': False, 'shape': (2, 2, 2)}", "structured"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (4, 4)}", "(4, 4) is not a volume"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2, 2, 2)}", "not a volume"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 0, 2)}", "not a volume"),
            ("{'descr': '<f4', 'shape': (2, 2, 2)}", "no 'fortran_order'"),
            ("{'descr': '<f4', 'fortran_order': 0, 'shape': (2, 2, 2)}", "neither True"),
            ("{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (2, 2, 2)}", "twice"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2, 2)} x", "not the dictionary"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2.5, 2)}", "not the dictionary"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': ((((((((((2,),),),),),),),),),)}", "not the dictionary"),
        ];
        for (text, needle) in cases {
            let m = header(text).unwrap_err().to_string();
            assert!(m.contains(needle) && m.contains("a.npy"), "{text}: {m}");
        }
        let path = Path::new("a.npy");
        for (head, needle) in [
            (&b"PK\x03\x04\x14\x00\x00\x00\x00\x00"[..], ".npz archive"),
            (b"\x93NUMPX\x01\x00\x10\x00", "not a NumPy"),
            (b"\x93NUMPY\x04\x00\x10\x00", "version 4.0"),
            (b"\x93NUMPY\x02\x00\x10\x00", "preamble"),
        ] {
            let m = header_length(path, head).unwrap_err().to_string();
            assert!(m.contains(needle), "{head:?}: {m}");
        }
    }
}
