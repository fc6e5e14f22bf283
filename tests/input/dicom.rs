//! DICOM series: folders of single-frame images written here (preamble,
//! DICM, the file meta group, then the data set in implicit or explicit VR),
//! read whole and slice by slice and compared voxel by voxel with the
//! rescaled samples they were written from; series chosen by UID; refusals
//! naming the files.

use super::*;
use tetralod::input::{open_volume_with, ArraySelection, Format};
use tetralod::store::streaming::FileSlices;
use tetralod::store::StoreOptions;

const EXPLICIT_LE: &str = "1.2.840.10008.1.2.1";
const IMPLICIT_LE: &str = "1.2.840.10008.1.2";
const EXPLICIT_BE: &str = "1.2.840.10008.1.2.2";
const DEFLATED: &str = "1.2.840.10008.1.2.1.99";
const RLE: &str = "1.2.840.10008.1.2.5";
const JPEG_LOSSLESS: &str = "1.2.840.10008.1.2.4.57";
const JPEG_LOSSLESS_SV1: &str = "1.2.840.10008.1.2.4.70";

/// The fragments written of a compressed frame.
type Fragments = fn(Vec<u8>) -> Vec<Vec<u8>>;

/// One slice file to write.
#[derive(Clone)]
struct Slice {
    syntax: &'static str,
    series: String,
    description: Option<String>,
    position: Option<[f64; 3]>,
    orientation: [f64; 6],
    pixel_spacing: [f64; 2],
    columns: u16,
    rows: u16,
    bits_allocated: u16,
    bits_stored: u16,
    signed: bool,
    samples_per_pixel: u16,
    slope: f64,
    intercept: f64,
    instance: i64,
    /// The stored values, x fastest.
    stored: Vec<i64>,
    /// A sequence of undefined length (items nested) before the pixels.
    sequence: bool,
    /// Encapsulated syntaxes: the fragments written of the compressed
    /// frame (one fragment when `None`), and whether the Basic Offset
    /// Table holds its one offset.
    fragments: Option<Fragments>,
    offset_table: bool,
}

impl Slice {
    fn big(&self) -> bool {
        self.syntax == EXPLICIT_BE
    }
    fn explicit(&self) -> bool {
        self.syntax != IMPLICIT_LE
    }
    fn encapsulated(&self) -> bool {
        matches!(self.syntax, RLE | JPEG_LOSSLESS | JPEG_LOSSLESS_SV1)
    }
}

fn tag_bytes(out: &mut Vec<u8>, group: u16, elem: u16, big: bool) {
    if big {
        out.extend_from_slice(&group.to_be_bytes());
        out.extend_from_slice(&elem.to_be_bytes());
    } else {
        out.extend_from_slice(&group.to_le_bytes());
        out.extend_from_slice(&elem.to_le_bytes());
    }
}

fn u32_bytes(v: u32, big: bool) -> [u8; 4] {
    if big {
        v.to_be_bytes()
    } else {
        v.to_le_bytes()
    }
}

/// Writes one element; `len` overrides the length written (hostile files).
fn element(
    out: &mut Vec<u8>,
    tag: (u16, u16),
    vr: &str,
    value: &[u8],
    explicit: bool,
    big: bool,
    len: Option<u32>,
) {
    let mut value = value.to_vec();
    if value.len() % 2 == 1 {
        value.push(if vr == "UI" || vr == "OB" { 0 } else { b' ' });
    }
    let len = len.unwrap_or(value.len() as u32);
    tag_bytes(out, tag.0, tag.1, big);
    if explicit {
        out.extend_from_slice(vr.as_bytes());
        if matches!(vr, "OB" | "OW" | "SQ" | "UN" | "UT") {
            out.extend_from_slice(&[0, 0]);
            out.extend_from_slice(&u32_bytes(len, big));
        } else if big {
            out.extend_from_slice(&(len as u16).to_be_bytes());
        } else {
            out.extend_from_slice(&(len as u16).to_le_bytes());
        }
    } else {
        out.extend_from_slice(&u32_bytes(len, big));
    }
    out.extend_from_slice(&value);
}

fn us(v: u16, big: bool) -> Vec<u8> {
    if big {
        v.to_be_bytes().to_vec()
    } else {
        v.to_le_bytes().to_vec()
    }
}

fn ds(values: &[f64]) -> Vec<u8> {
    values
        .iter()
        .map(|v| format!("{v:.6}"))
        .collect::<Vec<_>>()
        .join("\\")
        .into_bytes()
}

/// The file meta group (explicit VR little endian) after the preamble.
fn preamble(syntax: &str) -> Vec<u8> {
    let mut out = vec![0u8; 128];
    out.extend_from_slice(b"DICM");
    let mut meta = Vec::new();
    let e = |m: &mut Vec<u8>, tag, vr, v: &[u8]| element(m, tag, vr, v, true, false, None);
    e(&mut meta, (0x0002, 0x0001), "OB", &[0, 1]);
    e(
        &mut meta,
        (0x0002, 0x0002),
        "UI",
        b"1.2.840.10008.5.1.4.1.1.2",
    );
    e(&mut meta, (0x0002, 0x0003), "UI", b"1.2.3.4.5.6.7");
    e(&mut meta, (0x0002, 0x0010), "UI", syntax.as_bytes());
    element(
        &mut out,
        (0x0002, 0x0000),
        "UL",
        &(meta.len() as u32).to_le_bytes(),
        true,
        false,
        None,
    );
    out.extend_from_slice(&meta);
    out
}

/// A sequence of undefined length holding an item of undefined length
/// (with a nested sequence of undefined length) and an item of defined
/// length.
fn sequence(out: &mut Vec<u8>, explicit: bool, big: bool) {
    let delimiter = |out: &mut Vec<u8>, elem: u16| {
        tag_bytes(out, 0xFFFE, elem, big);
        out.extend_from_slice(&u32_bytes(0, big));
    };
    let undefined = |out: &mut Vec<u8>, tag: (u16, u16)| {
        element(out, tag, "SQ", &[], explicit, big, Some(0xFFFF_FFFF));
    };
    let item_start = |out: &mut Vec<u8>, len: u32| {
        tag_bytes(out, 0xFFFE, 0xE000, big);
        out.extend_from_slice(&u32_bytes(len, big));
    };
    undefined(out, (0x0008, 0x1140));
    item_start(out, 0xFFFF_FFFF);
    element(
        out,
        (0x0008, 0x1150),
        "UI",
        b"1.2.840.10008.5.1.4.1.1.2",
        explicit,
        big,
        None,
    );
    undefined(out, (0x0008, 0x9215));
    item_start(out, 0xFFFF_FFFF);
    element(out, (0x0008, 0x0100), "SH", b"121311", explicit, big, None);
    delimiter(out, 0xE00D);
    delimiter(out, 0xE0DD);
    delimiter(out, 0xE00D);
    // Defined length, holding bytes that look like a delimiter.
    let mut defined = Vec::new();
    element(
        &mut defined,
        (0x0008, 0x1155),
        "UI",
        &[0xFE, 0xFF, 0xDD, 0xE0],
        explicit,
        big,
        None,
    );
    item_start(out, defined.len() as u32);
    out.extend_from_slice(&defined);
    delimiter(out, 0xE0DD);
}

fn dicom_file(s: &Slice) -> Vec<u8> {
    let (explicit, big) = (s.explicit(), s.big());
    let mut out = Vec::new();
    let mut e = |tag, vr, v: &[u8]| element(&mut out, tag, vr, v, explicit, big, None);
    e((0x0008, 0x0060), "CS", b"CT");
    if let Some(d) = &s.description {
        e((0x0008, 0x103E), "LO", d.as_bytes());
    }
    if s.sequence {
        sequence(&mut out, explicit, big);
    }
    let mut e = |tag, vr, v: &[u8]| element(&mut out, tag, vr, v, explicit, big, None);
    // A private element the reader skips.
    e((0x0019, 0x1010), "OB", &[7u8; 301]);
    e((0x0020, 0x000E), "UI", s.series.as_bytes());
    e((0x0020, 0x0013), "IS", s.instance.to_string().as_bytes());
    if let Some(p) = s.position {
        e((0x0020, 0x0032), "DS", &ds(&p));
    }
    e((0x0020, 0x0037), "DS", &ds(&s.orientation));
    e((0x0028, 0x0002), "US", &us(s.samples_per_pixel, big));
    e((0x0028, 0x0004), "CS", b"MONOCHROME2");
    e((0x0028, 0x0010), "US", &us(s.rows, big));
    e((0x0028, 0x0011), "US", &us(s.columns, big));
    e((0x0028, 0x0030), "DS", &ds(&s.pixel_spacing));
    e((0x0028, 0x0100), "US", &us(s.bits_allocated, big));
    e((0x0028, 0x0101), "US", &us(s.bits_stored, big));
    e((0x0028, 0x0102), "US", &us(s.bits_stored - 1, big));
    e((0x0028, 0x0103), "US", &us(s.signed as u16, big));
    e((0x0028, 0x1052), "DS", &ds(&[s.intercept]));
    e((0x0028, 0x1053), "DS", &ds(&[s.slope]));
    if s.encapsulated() {
        let frame = match s.syntax {
            RLE => rle_frame(s),
            _ => jpeg_lossless(s),
        };
        encapsulate(&mut out, s, frame);
    } else {
        let mut pixels = Vec::new();
        for &v in &s.stored {
            if s.bits_allocated == 8 {
                pixels.push(v as u8);
            } else {
                pixels.extend_from_slice(&us(v as u16, big));
            }
        }
        let vr = if s.bits_allocated == 8 { "OB" } else { "OW" };
        e((0x7FE0, 0x0010), vr, &pixels);
    }
    let mut file = preamble(s.syntax);
    if s.syntax == DEFLATED {
        file.extend_from_slice(&deflate(&out));
    } else {
        file.extend_from_slice(&out);
    }
    file
}

/// Raw deflate (no zlib header), as the Deflated Explicit VR Little Endian
/// data set after the file meta group.
fn deflate(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut z = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::default());
    z.write_all(bytes).unwrap();
    z.finish().unwrap()
}

/// Encapsulated pixel data: an element of undefined length, the Basic
/// Offset Table, the fragments of `frame` (each padded to an even length),
/// the sequence delimiter.
fn encapsulate(out: &mut Vec<u8>, s: &Slice, frame: Vec<u8>) {
    let item = |out: &mut Vec<u8>, value: &[u8]| {
        tag_bytes(out, 0xFFFE, 0xE000, false);
        out.extend_from_slice(&(value.len() as u32).to_le_bytes());
        out.extend_from_slice(value);
    };
    element(
        out,
        (0x7FE0, 0x0010),
        "OB",
        &[],
        true,
        false,
        Some(0xFFFF_FFFF),
    );
    item(out, if s.offset_table { &[0u8; 4] } else { &[] });
    let fragments = match s.fragments {
        Some(f) => f(frame),
        None => vec![frame],
    };
    for mut f in fragments {
        if f.len() % 2 == 1 {
            f.push(0);
        }
        item(out, &f);
    }
    tag_bytes(out, 0xFFFE, 0xE0DD, false);
    out.extend_from_slice(&[0; 4]);
}

/// The stored values of `s` as unsigned samples of its bits allocated.
fn raw_samples(s: &Slice) -> Vec<u16> {
    let mask = if s.bits_allocated == 8 { 0xFF } else { 0xFFFF };
    s.stored.iter().map(|&v| (v & mask) as u16).collect()
}

/// The RLE Lossless frame of `s` (DICOM PS3.5 Annex G): the 64-byte
/// header, then one PackBits segment a byte plane, most significant
/// first, each row encoded on its own.
fn rle_frame(s: &Slice) -> Vec<u8> {
    let samples = raw_samples(s);
    let planes = s.bits_allocated as usize / 8;
    let mut segments = Vec::new();
    for p in 0..planes {
        let shift = 8 * (planes - 1 - p);
        let plane: Vec<u8> = samples.iter().map(|&v| (v >> shift) as u8).collect();
        let mut seg = Vec::new();
        for row in plane.chunks(s.columns as usize) {
            packbits(row, &mut seg);
        }
        if seg.len() % 2 == 1 {
            seg.push(0);
        }
        segments.push(seg);
    }
    let mut out = vec![0u8; 64];
    out[..4].copy_from_slice(&(planes as u32).to_le_bytes());
    let mut at = 64u32;
    for (i, seg) in segments.iter().enumerate() {
        out[4 + 4 * i..8 + 4 * i].copy_from_slice(&at.to_le_bytes());
        at += seg.len() as u32;
    }
    for seg in segments {
        out.extend_from_slice(&seg);
    }
    out
}

/// PackBits: runs of 3 to 128 equal bytes replicated, the rest literal in
/// pieces of at most 128.
fn packbits(row: &[u8], out: &mut Vec<u8>) {
    let mut i = 0;
    let mut literal: Vec<u8> = Vec::new();
    let flush = |literal: &mut Vec<u8>, out: &mut Vec<u8>| {
        for piece in literal.chunks(128) {
            out.push((piece.len() - 1) as u8);
            out.extend_from_slice(piece);
        }
        literal.clear();
    };
    while i < row.len() {
        let run = row[i..]
            .iter()
            .take(128)
            .take_while(|&&b| b == row[i])
            .count();
        if run >= 3 {
            flush(&mut literal, out);
            out.push((1 - run as i32) as u8);
            out.push(row[i]);
        } else {
            literal.extend_from_slice(&row[i..i + run]);
        }
        i += run;
    }
    flush(&mut literal, out);
}

/// A JPEG Lossless (process 14) stream of `s`, precision = BitsStored:
/// selection value 1 (left neighbour) for `JPEG_LOSSLESS_SV1`, else 7
/// ((left + above) / 2); one Huffman table giving each difference
/// category a 5-bit code.
fn jpeg_lossless(s: &Slice) -> Vec<u8> {
    let precision = s.bits_stored as u32;
    let mask = (1u32 << precision) - 1;
    let px: Vec<i32> = raw_samples(s)
        .iter()
        .map(|&v| (v as u32 & mask) as i32)
        .collect();
    let (w, h) = (s.columns as usize, s.rows as usize);
    let selection = if s.syntax == JPEG_LOSSLESS_SV1 { 1 } else { 7 };
    let mut out = vec![0xFF, 0xD8];
    let marker = |out: &mut Vec<u8>, m: u8, body: &[u8]| {
        out.extend_from_slice(&[0xFF, m]);
        out.extend_from_slice(&(body.len() as u16 + 2).to_be_bytes());
        out.extend_from_slice(body);
    };
    let mut sof = vec![precision as u8];
    sof.extend_from_slice(&(h as u16).to_be_bytes());
    sof.extend_from_slice(&(w as u16).to_be_bytes());
    sof.extend_from_slice(&[1, 1, 0x11, 0]);
    marker(&mut out, 0xC3, &sof);
    // Class 0 (DC/lossless), table 0: 17 codes of 5 bits, categories 0..=16.
    let mut dht = vec![0u8; 17];
    dht[5] = 17;
    dht.extend(0..=16u8);
    marker(&mut out, 0xC4, &dht);
    marker(&mut out, 0xDA, &[1, 1, 0x00, selection, 0, 0]);
    let mut bits = BitWriter::default();
    for y in 0..h {
        for x in 0..w {
            let at = |x: usize, y: usize| px[y * w + x];
            let predicted = match (x, y) {
                (0, 0) => 1 << (precision - 1),
                (_, 0) => at(x - 1, 0),
                (0, _) => at(0, y - 1),
                _ if selection == 1 => at(x - 1, y),
                _ => (at(x - 1, y) + at(x, y - 1)) / 2,
            };
            // The difference modulo 2^16, as a value in -32767..=32768.
            let mut diff = (at(x, y) - predicted).rem_euclid(65536);
            if diff > 32768 {
                diff -= 65536;
            }
            let category = 32 - diff.unsigned_abs().leading_zeros();
            bits.put(category, 5);
            if (1..16).contains(&category) {
                let extra = if diff < 0 { diff - 1 } else { diff };
                bits.put(extra as u32 & ((1 << category) - 1), category);
            }
        }
    }
    out.extend_from_slice(&bits.finish());
    out.extend_from_slice(&[0xFF, 0xD9]);
    out
}

/// Entropy-coded bits, most significant first, 0xFF bytes stuffed with a
/// zero byte, the last byte padded with ones.
#[derive(Default)]
struct BitWriter {
    out: Vec<u8>,
    acc: u32,
    n: u32,
}

impl BitWriter {
    fn put(&mut self, value: u32, count: u32) {
        for i in (0..count).rev() {
            self.acc = (self.acc << 1) | ((value >> i) & 1);
            self.n += 1;
            if self.n == 8 {
                self.out.push(self.acc as u8);
                if self.acc == 0xFF {
                    self.out.push(0);
                }
                (self.acc, self.n) = (0, 0);
            }
        }
    }
    fn finish(mut self) -> Vec<u8> {
        while self.n != 0 {
            self.put(1, 1);
        }
        self.out
    }
}

/// A series of `dims` whose stored values come from `stored(x, y, z)`.
struct Series {
    slices: Vec<Slice>,
    dims: [usize; 3],
    dz: f64,
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    v.map(|x| x / n)
}

/// An oblique orientation: rows turned by 0.3 rad about z, columns tilted
/// 0.2 rad out of the plane; and its normal.
fn oblique() -> ([f64; 6], [f64; 3]) {
    let (a, b) = (0.3f64, 0.2f64);
    let r = [a.cos(), a.sin(), 0.0];
    let c = [-a.sin() * b.cos(), a.cos() * b.cos(), b.sin()];
    let n = unit([
        r[1] * c[2] - r[2] * c[1],
        r[2] * c[0] - r[0] * c[2],
        r[0] * c[1] - r[1] * c[0],
    ]);
    ([r[0], r[1], r[2], c[0], c[1], c[2]], n)
}

const ORIGIN: [f64; 3] = [-120.5, 33.25, 7.0];

fn series(
    syntax: &'static str,
    dims: [usize; 3],
    bits: (u16, u16, bool),
    rescale: (f64, f64),
    stored: impl Fn(usize, usize, usize) -> i64,
) -> Series {
    let (orientation, n) = oblique();
    let dz = 1.25;
    let slices = (0..dims[2])
        .map(|z| Slice {
            syntax,
            series: "1.2.826.0.1.3680043.2.1125.1".into(),
            description: Some("CT head".into()),
            position: Some([0, 1, 2].map(|i| ORIGIN[i] + z as f64 * dz * n[i])),
            orientation,
            pixel_spacing: [0.6, 0.45],
            columns: dims[0] as u16,
            rows: dims[1] as u16,
            bits_allocated: bits.0,
            bits_stored: bits.1,
            signed: bits.2,
            samples_per_pixel: 1,
            slope: rescale.0,
            intercept: rescale.1,
            // Instance numbers that would give the wrong order.
            instance: ((z * 7) % dims[2]) as i64 + 1,
            stored: (0..dims[0] * dims[1])
                .map(|i| stored(i % dims[0], i / dims[0], z))
                .collect(),
            sequence: z.is_multiple_of(2),
            fragments: None,
            offset_table: false,
        })
        .collect();
    Series { slices, dims, dz }
}

/// Writes the slices into `dir` under shuffled names (some `.dcm`, some
/// without extension), beside files that are not DICOM.
fn write_series(dir: &Path, s: &Series) {
    std::fs::create_dir_all(dir).unwrap();
    let n = s.slices.len();
    for (z, slice) in s.slices.iter().enumerate() {
        let k = n - 1 - z;
        let name = if k.is_multiple_of(2) {
            format!("IM{k:04}")
        } else {
            format!("slice{k}.dcm")
        };
        write(dir, &name, &dicom_file(slice));
    }
    write(dir, "readme.txt", b"not a slice");
    write(dir, ".hidden", b"neither");
    write(dir, "DICOMDIR", &preamble(EXPLICIT_LE));
}

/// The rescaled sample of `s` at `(x, y, z)`.
fn expected(s: &Series) -> Vec<f32> {
    s.slices
        .iter()
        .flat_map(|sl| {
            sl.stored
                .iter()
                .map(|&v| (v as f64 * sl.slope + sl.intercept) as f32)
        })
        .collect()
}

/// Reads `p` whole and streamed with `selection`; both must agree.
fn open_dicom(p: &Path, selection: &ArraySelection) -> tetralod::Result<Volume> {
    super::open_both_ways(p, selection, 1 << 20, true)
}

fn open_default(p: &Path) -> tetralod::Result<Volume> {
    open_dicom(p, &ArraySelection::default())
}

fn check(v: &Volume, s: &Series, ty: SampleType) {
    assert_eq!(v.dims, s.dims);
    assert_eq!(v.sample_type, ty);
    let want = expected(s);
    for (i, (a, b)) in v.data.iter().zip(&want).enumerate() {
        assert_eq!(
            a,
            b,
            "sample {i} (x {}, y {})",
            i % s.dims[0],
            i / s.dims[0] % s.dims[1]
        );
    }
    assert_eq!(v.data.len(), want.len());
    let [sx, sy, sz] = v.spacing;
    assert_eq!([sx, sy], [0.45, 0.6], "x = column spacing, y = row spacing");
    assert!((sz - s.dz).abs() < 1e-5, "z spacing {sz}");
    for i in 0..3 {
        assert!(
            (v.origin[i] - ORIGIN[i]).abs() < 1e-5,
            "origin {:?}",
            v.origin
        );
    }
}

/// A value pattern that differs along every axis.
fn pattern(lo: i64, hi: i64) -> impl Fn(usize, usize, usize) -> i64 {
    move |x, y, z| lo + ((x * 7919 + y * 104_729 + z * 1_299_709) as i64 % (hi - lo + 1))
}

#[test]
fn ct_series_are_ordered_by_position_and_rescaled_into_the_narrowest_type() {
    let dir = tempfile::tempdir().unwrap();
    // Unsigned 12 of 16 bits with intercept −1024: i16 from the declared
    // range, in every syntax.
    for (k, syntax) in [EXPLICIT_LE, IMPLICIT_LE, EXPLICIT_BE]
        .into_iter()
        .enumerate()
    {
        let s = series(
            syntax,
            [7, 5, 9],
            (16, 12, false),
            (1.0, -1024.0),
            pattern(0, 4095),
        );
        let folder = dir.path().join(format!("ct{k}"));
        write_series(&folder, &s);
        assert_eq!(Format::from_path(&folder), Some(Format::Dicom));
        let v = open_default(&folder).unwrap();
        check(&v, &s, SampleType::I16);
        assert!(v.data.iter().any(|&x| x < 0.0));
    }
    // Signed 16-bit, no rescale: i16.
    let s = series(
        IMPLICIT_LE,
        [6, 4, 5],
        (16, 16, true),
        (1.0, 0.0),
        pattern(-32768, 32767),
    );
    write_series(&dir.path().join("signed"), &s);
    check(
        &open_default(&dir.path().join("signed")).unwrap(),
        &s,
        SampleType::I16,
    );
    // Unsigned 16 of 16 bits with intercept −1024 does not fit i16 by its
    // range, but these values do.
    let s = series(
        EXPLICIT_LE,
        [6, 4, 5],
        (16, 16, false),
        (1.0, -1024.0),
        pattern(0, 30000),
    );
    write_series(&dir.path().join("found"), &s);
    check(
        &open_default(&dir.path().join("found")).unwrap(),
        &s,
        SampleType::I16,
    );
    // … and these do not (a value past 32767 + 1024): f32.
    let s = series(
        EXPLICIT_LE,
        [6, 4, 5],
        (16, 16, false),
        (1.0, -1024.0),
        pattern(0, 65535),
    );
    write_series(&dir.path().join("wide"), &s);
    check(
        &open_default(&dir.path().join("wide")).unwrap(),
        &s,
        SampleType::F32,
    );
    // Unsigned 16-bit without rescale: u16; 8-bit (an odd pixel count,
    // padded): u8.
    let s = series(
        EXPLICIT_BE,
        [6, 4, 5],
        (16, 16, false),
        (1.0, 0.0),
        pattern(0, 65535),
    );
    write_series(&dir.path().join("u16"), &s);
    check(
        &open_default(&dir.path().join("u16")).unwrap(),
        &s,
        SampleType::U16,
    );
    let s = series(
        IMPLICIT_LE,
        [5, 3, 4],
        (8, 8, false),
        (1.0, 0.0),
        pattern(0, 255),
    );
    write_series(&dir.path().join("u8"), &s);
    check(
        &open_default(&dir.path().join("u8")).unwrap(),
        &s,
        SampleType::U8,
    );
    // A slope other than 1: f32, values rescaled.
    let s = series(
        EXPLICIT_LE,
        [6, 4, 5],
        (16, 12, true),
        (0.25, 3.5),
        pattern(-2048, 2047),
    );
    write_series(&dir.path().join("slope"), &s);
    check(
        &open_default(&dir.path().join("slope")).unwrap(),
        &s,
        SampleType::F32,
    );
    // Stored bits above BitsStored are masked off, the sign taken from
    // the high bit.
    let mut s = series(
        EXPLICIT_LE,
        [4, 3, 3],
        (16, 12, true),
        (1.0, 0.0),
        pattern(-2048, 2047),
    );
    let clean = expected(&s);
    for sl in &mut s.slices {
        for v in &mut sl.stored {
            *v = (*v & 0x0FFF) | 0xA000;
        }
    }
    write_series(&dir.path().join("masked"), &s);
    let v = open_default(&dir.path().join("masked")).unwrap();
    assert!(v.data == clean);
}

#[test]
fn a_file_of_a_series_reads_its_series_and_several_series_need_a_choice() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("study");
    let a = series(
        EXPLICIT_LE,
        [6, 4, 5],
        (16, 12, false),
        (1.0, -1024.0),
        pattern(0, 4095),
    );
    let mut b = series(
        IMPLICIT_LE,
        [3, 3, 4],
        (8, 8, false),
        (1.0, 0.0),
        pattern(0, 255),
    );
    for s in &mut b.slices {
        s.series = "1.2.3.99".into();
        s.description = None;
    }
    write_series(&folder, &a);
    for (z, s) in b.slices.iter().enumerate() {
        write(&folder, &format!("b{z}"), &dicom_file(s));
    }
    assert_format_error(
        open_default(&folder).unwrap_err(),
        "study",
        &[
            "2 series",
            "--series",
            "\"1.2.826.0.1.3680043.2.1125.1\" (5 slices) \"CT head\"",
            "\"1.2.3.99\" (4 slices)",
        ],
    );
    let pick = |uid: &str| ArraySelection {
        series: Some(uid.into()),
        ..ArraySelection::default()
    };
    check(
        &open_dicom(&folder, &pick("1.2.826.0.1.3680043.2.1125.1")).unwrap(),
        &a,
        SampleType::I16,
    );
    let v = open_dicom(&folder, &pick("1.2.3.99")).unwrap();
    assert_eq!(v.dims, [3, 3, 4]);
    assert!(v.data == expected(&b));
    assert_format_error(
        open_dicom(&folder, &pick("9.9")).unwrap_err(),
        "study",
        &["no images of the series \"9.9\"", "\"1.2.3.99\" (4 slices)"],
    );
    // One file stands for its series.
    let file = folder.join("b2");
    assert_eq!(Format::from_path(&file), Some(Format::Dicom));
    assert!(open_default(&file).unwrap().data == expected(&b));
    assert_format_error(
        open_dicom(&file, &pick("1.2.826.0.1.3680043.2.1125.1")).unwrap_err(),
        "b2",
        &["belongs to series \"1.2.3.99\""],
    );
    // --series for a file of another format.
    let raw = write(dir.path(), "v.nrrd", b"NRRD0004\n");
    let e = open_volume_with(&raw, None, &pick("1.2.3.99")).unwrap_err();
    assert!(
        e.to_string()
            .contains("--series chooses inside DICOM input only"),
        "{e}"
    );
    // A folder of TIFF slices and README files is still not DICOM.
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    write(&other, "a.txt", b"text");
    assert_eq!(Format::from_path(&other), Some(Format::Tiff));
}

#[test]
fn a_single_slice_takes_its_z_spacing_from_the_slice_thickness_or_x() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = series(
        EXPLICIT_LE,
        [4, 3, 1],
        (16, 16, false),
        (1.0, 0.0),
        pattern(0, 999),
    );
    s.slices[0].position = None;
    let folder = dir.path().join("one");
    write_series(&folder, &s);
    let v = open_default(&folder).unwrap();
    assert_eq!(v.dims, [4, 3, 1]);
    assert_eq!(v.spacing, [0.45, 0.6, 0.45]);
    assert_eq!(v.origin, [0.0; 3]);
}

/// Writes `s` with `edit` applied to its slices, and expects a refusal
/// naming `file` and mentioning `needles`.
fn refused(s: &Series, edit: impl Fn(usize, &mut Slice), file: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    for (z, slice) in s.slices.iter().enumerate() {
        let mut slice = slice.clone();
        edit(z, &mut slice);
        write(dir.path(), &format!("s{z}.dcm"), &dicom_file(&slice));
    }
    assert_format_error(open_default(dir.path()).unwrap_err(), file, needles);
}

#[test]
fn irregular_mixed_and_compressed_series_are_refused_naming_the_files() {
    let s = series(
        EXPLICIT_LE,
        [4, 3, 6],
        (16, 12, false),
        (1.0, -1024.0),
        pattern(0, 4095),
    );
    let (_, n) = oblique();
    let at = |z: f64| Some([0, 1, 2].map(|i| ORIGIN[i] + z * 1.25 * n[i]));
    refused(
        &s,
        |z, sl| {
            if z == 0 {
                sl.syntax = "1.2.840.10008.1.2.4.90";
            }
        },
        "s0.dcm",
        &[
            "1.2.840.10008.1.2.4.90",
            "JPEG 2000 Lossless",
            "not supported",
        ],
    );
    refused(
        &s,
        |z, sl| {
            if z == 0 {
                sl.syntax = "1.2.840.10008.1.2.4.80";
            }
        },
        "s0.dcm",
        &[
            "JPEG-LS Lossless",
            "RLE Lossless (1.2.840.10008.1.2.5)",
            "Deflated Explicit VR Little Endian (1.2.840.10008.1.2.1.99)",
            "JPEG Lossless (1.2.840.10008.1.2.4.57)",
        ],
    );
    // Slice 4 a tenth of a spacing off.
    refused(
        &s,
        |z, sl| {
            if z == 4 {
                sl.position = at(4.1);
            }
        },
        "dcm",
        &["uneven slice spacing", "\"s4.dcm\"", "deviation"],
    );
    // Slices from 3 on one spacing further: slice 3 missing.
    refused(
        &s,
        |z, sl| {
            if z >= 3 {
                sl.position = at(z as f64 + 1.0);
            }
        },
        "s3.dcm",
        &["a gap", "1 slice(s) missing", "\"s2.dcm\" and \"s3.dcm\""],
    );
    refused(
        &s,
        |z, sl| {
            if z == 5 {
                sl.position = at(2.0);
            }
        },
        "s",
        &["duplicate slice position", "\"s2.dcm\"", "\"s5.dcm\""],
    );
    refused(
        &s,
        |z, sl| {
            if z == 2 {
                sl.columns = 3;
                sl.stored.truncate(9);
            }
        },
        "s2.dcm",
        &["3x3 pixels", "4x3", "same size"],
    );
    refused(
        &s,
        |z, sl| {
            if z == 1 {
                sl.orientation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
            }
        },
        "s1.dcm",
        &["ImageOrientationPatient"],
    );
    refused(
        &s,
        |z, sl| {
            if z == 1 {
                sl.bits_stored = 16;
            }
        },
        "s1.dcm",
        &["pixel format"],
    );
    refused(
        &s,
        |z, sl| {
            if z == 3 {
                let (orientation, _) = oblique();
                let p = at(3.0).unwrap();
                sl.position = Some([0, 1, 2].map(|i| p[i] + 0.5 * orientation[i]));
            }
        },
        "s3.dcm",
        &["shifted", "within its plane"],
    );
    refused(
        &s,
        |z, sl| {
            if z == 0 {
                sl.samples_per_pixel = 3;
            }
        },
        "s0.dcm",
        &["3 samples a pixel"],
    );
    refused(
        &s,
        |z, sl| {
            if z == 2 {
                sl.position = None;
            }
        },
        "s2.dcm",
        &["no ImagePositionPatient"],
    );
}

#[test]
fn truncated_and_hostile_files_are_refused_naming_the_file() {
    let s = series(
        EXPLICIT_LE,
        [4, 3, 3],
        (16, 12, false),
        (1.0, -1024.0),
        pattern(0, 4095),
    );
    let write_all = |dir: &Path, last: Vec<u8>| {
        for (z, slice) in s.slices.iter().enumerate().take(2) {
            write(dir, &format!("s{z}.dcm"), &dicom_file(slice));
        }
        write(dir, "s2.dcm", &last);
    };
    let full = dicom_file(&s.slices[2]);
    // Cut inside the pixel data, inside the file meta group, inside an
    // element's header.
    for cut in [full.len() - 5, 200, 140] {
        let dir = tempfile::tempdir().unwrap();
        write_all(dir.path(), full[..cut].to_vec());
        assert_format_error(
            open_default(dir.path()).unwrap_err(),
            "s2.dcm",
            &["truncated"],
        );
    }
    // Cut just before the pixel data: an image without pixels.
    let dir = tempfile::tempdir().unwrap();
    write_all(dir.path(), full[..full.len() - 12 - 24].to_vec());
    assert_format_error(
        open_default(dir.path()).unwrap_err(),
        "s2.dcm",
        &["no pixel data"],
    );
    // A length field claiming more than the file: the reader allocates
    // nothing for it.
    for (vr, len) in [("LO", 0xFFF0u32), ("OB", 0x7FFF_FFF0)] {
        let dir = tempfile::tempdir().unwrap();
        let mut bytes = preamble(EXPLICIT_LE);
        element(
            &mut bytes,
            (0x0008, 0x103E),
            vr,
            b"abcd",
            true,
            false,
            Some(len),
        );
        bytes.extend_from_slice(&full[full.len() - 40..]);
        write_all(dir.path(), bytes);
        assert_format_error(
            open_default(dir.path()).unwrap_err(),
            "s2.dcm",
            &["truncated", "(0008,103E)", &format!("claims {len} bytes")],
        );
    }
    // An explicit VR file whose elements have no VR.
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = preamble(EXPLICIT_LE);
    element(
        &mut bytes,
        (0x0008, 0x0060),
        "CS",
        b"CT",
        false,
        false,
        None,
    );
    write_all(dir.path(), bytes);
    assert_format_error(
        open_default(dir.path()).unwrap_err(),
        "s2.dcm",
        &["no value representation"],
    );
    // No transfer syntax.
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = vec![0u8; 128];
    bytes.extend_from_slice(b"DICM");
    write_all(dir.path(), bytes);
    assert_format_error(
        open_default(dir.path()).unwrap_err(),
        "s2.dcm",
        &["no transfer syntax"],
    );
    // Pixel data shorter than the image.
    refused(
        &s,
        |z, sl| {
            if z == 1 {
                sl.stored.truncate(10);
            }
        },
        "s1.dcm",
        &["20 bytes of pixel data", "need 24"],
    );
}

#[test]
fn streamed_dicom_encodes_equal_in_memory_encodes() {
    let dir = tempfile::tempdir().unwrap();
    for (k, (syntax, bits, rescale, range)) in [
        (EXPLICIT_LE, (16, 12, false), (1.0, -1024.0), (0, 4095)),
        (EXPLICIT_LE, (16, 16, false), (1.0, -1024.0), (0, 30000)),
        (EXPLICIT_LE, (16, 12, true), (0.5, 1.0), (-2048, 2047)),
        (RLE, (16, 12, false), (1.0, -1024.0), (0, 4095)),
        (DEFLATED, (16, 16, false), (1.0, -1024.0), (0, 30000)),
        (JPEG_LOSSLESS_SV1, (16, 12, true), (0.5, 1.0), (-2048, 2047)),
    ]
    .into_iter()
    .enumerate()
    {
        let s = series(
            syntax,
            [13, 11, 17],
            bits,
            rescale,
            blocky(range.0, range.1),
        );
        let folder = dir.path().join(format!("s{k}"));
        write_series(&folder, &s);
        let volume = open_volume(&folder, None).unwrap();
        for options in [StoreOptions::default(), StoreOptions::raw()] {
            let mut source = FileSlices::open(&folder).unwrap().expect("DICOM streams");
            assert!(
                super::in_memory_store(&volume, options)
                    == super::streamed_store(&mut source, options),
                "{k}, {options:?}: the streamed store differs"
            );
        }
    }
}

/// [`pattern`] with flat rows (runs for RLE) and rows alternating between
/// values half the range apart (the largest JPEG differences).
fn blocky(lo: i64, hi: i64) -> impl Fn(usize, usize, usize) -> i64 {
    let p = pattern(lo, hi);
    move |x, y, z| match y % 3 {
        0 => lo + (z as i64 * 17) % (hi - lo + 1),
        1 if x % 2 == 0 => lo,
        1 => lo + (hi - lo + 1) / 2,
        _ => p(x, y, z),
    }
}

/// The compressed frame in two fragments.
fn halves(frame: Vec<u8>) -> Vec<Vec<u8>> {
    let k = (frame.len() / 2) & !1;
    vec![frame[..k].to_vec(), frame[k..].to_vec()]
}

#[test]
fn rle_deflated_and_jpeg_lossless_series_read_as_their_uncompressed_twins() {
    let dir = tempfile::tempdir().unwrap();
    let formats = [
        ((16, 12, false), (1.0, -1024.0), (0, 4095), SampleType::I16),
        ((16, 16, true), (1.0, 0.0), (-32768, 32767), SampleType::I16),
        ((16, 16, false), (1.0, 0.0), (0, 65535), SampleType::U16),
        ((16, 12, true), (0.25, 3.5), (-2048, 2047), SampleType::F32),
        ((8, 8, false), (1.0, 0.0), (0, 255), SampleType::U8),
    ];
    for (k, (bits, rescale, range, ty)) in formats.into_iter().enumerate() {
        // An odd pixel count for 8 bits (padded fragments and pixel data).
        let dims = if bits.0 == 8 { [5, 3, 4] } else { [7, 6, 4] };
        let stored = || blocky(range.0, range.1);
        let plain = series(EXPLICIT_LE, dims, bits, rescale, stored());
        let folder = dir.path().join(format!("plain{k}"));
        write_series(&folder, &plain);
        let twin = open_default(&folder).unwrap();
        check(&twin, &plain, ty);
        for syntax in [DEFLATED, RLE, JPEG_LOSSLESS, JPEG_LOSSLESS_SV1] {
            let mut s = series(syntax, dims, bits, rescale, stored());
            // A frame in two fragments, and a Basic Offset Table with its
            // offset.
            s.slices[1].fragments = Some(halves);
            s.slices[2].offset_table = true;
            let folder = dir.path().join(format!("{syntax}_{k}"));
            write_series(&folder, &s);
            let v = open_default(&folder).unwrap();
            check(&v, &s, ty);
            assert!(v.data == twin.data, "{syntax}, format {k}");
            assert_eq!(
                (v.sample_type, v.spacing, v.origin),
                (twin.sample_type, twin.spacing, twin.origin)
            );
        }
    }
}

/// Writes slices 0 and 1 of `s` and `last` as `s2.dcm`, and expects a
/// refusal naming `s2.dcm` and mentioning `needles`.
fn refused_last(s: &Series, last: Vec<u8>, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    for (z, slice) in s.slices.iter().enumerate().take(2) {
        write(dir.path(), &format!("s{z}.dcm"), &dicom_file(slice));
    }
    write(dir.path(), "s2.dcm", &last);
    assert_format_error(open_default(dir.path()).unwrap_err(), "s2.dcm", needles);
}

#[test]
fn damaged_compressed_pixel_data_are_refused_naming_the_file() {
    let of = |syntax| {
        series(
            syntax,
            [4, 3, 3],
            (16, 12, false),
            (1.0, -1024.0),
            pattern(0, 4095),
        )
    };
    let damaged = |s: &Series, edit: Fragments, needles: &[&str]| {
        refused(
            s,
            |z, sl| {
                if z == 1 {
                    sl.fragments = Some(edit);
                }
            },
            "s1.dcm",
            needles,
        )
    };
    let rle = of(RLE);
    damaged(
        &rle,
        |mut f| {
            f[0] = 1;
            vec![f]
        },
        &["declares 1 segment(s)", "16 bits allocated has 2"],
    );
    damaged(
        &rle,
        |mut f| {
            f[8..12].copy_from_slice(&10_000u32.to_le_bytes());
            vec![f]
        },
        &["RLE segment 1 spans bytes 64..10000", "out of range"],
    );
    damaged(
        &rle,
        |mut f| {
            f[4..8].copy_from_slice(&12u32.to_le_bytes());
            vec![f]
        },
        &["RLE segment 1 spans bytes 12..", "out of range"],
    );
    damaged(
        &rle,
        |mut f| {
            f.truncate(f.len() - 6);
            vec![f]
        },
        &[
            "RLE segment 2 decodes to",
            "fewer than the 12 of the image",
            "truncated",
        ],
    );
    damaged(
        &rle,
        |mut f| {
            f.extend_from_slice(&[2, 1, 2, 3]);
            vec![f]
        },
        &["RLE segment 2 decodes to more than the 12 bytes"],
    );
    damaged(
        &rle,
        |f| vec![f[..40].to_vec()],
        &["40 bytes", "shorter than their 64-byte header"],
    );
    damaged(&rle, |_| vec![], &["no fragment"]);
    let jpeg = of(JPEG_LOSSLESS_SV1);
    damaged(
        &jpeg,
        |mut f| {
            f.truncate(f.len() / 2);
            vec![f]
        },
        &["JPEG Lossless pixel data"],
    );
    damaged(
        &jpeg,
        |mut f| {
            f.splice(2..2, [0xFF, 0xDD, 0, 4, 0, 3]);
            vec![f]
        },
        &["restart interval (3 pixels)"],
    );
    damaged(
        &jpeg,
        |mut f| {
            f[3] = 0xC1;
            vec![f]
        },
        &["marker FFC1", "not lossless"],
    );
    damaged(
        &jpeg,
        |mut f| {
            f[8] = 9;
            vec![f]
        },
        &["JPEG frame is 4x9 pixels, the image 4x3"],
    );
    // The file ends inside a fragment, or before the sequence delimiter.
    let full = dicom_file(&rle.slices[2]);
    refused_last(&rle, full[..full.len() - 20].to_vec(), &["truncated"]);
    refused_last(
        &rle,
        full[..full.len() - 8].to_vec(),
        &["truncated", "item of the encapsulated"],
    );
    // Pixel data of a defined length where the syntax encapsulates them.
    let plain = dicom_file(&of(EXPLICIT_LE).slices[2]);
    let mut bytes = preamble(RLE);
    bytes.extend_from_slice(&plain[preamble(EXPLICIT_LE).len()..]);
    refused_last(
        &rle,
        bytes,
        &["defined length of 24 bytes", "encapsulates them"],
    );
    // Deflate: a stream cut short (inside the pixels, inside the
    // elements), a stream with an invalid block type, and an element
    // claiming more than is inflated before the pixel data.
    let deflated = of(DEFLATED);
    let full = dicom_file(&deflated.slices[2]);
    let start = preamble(DEFLATED).len();
    refused_last(
        &deflated,
        full[..full.len() - 6].to_vec(),
        &["truncated: the deflated data set ends inside the pixel data"],
    );
    refused_last(&deflated, full[..start + 30].to_vec(), &["truncated"]);
    let mut bytes = full.clone();
    bytes[start] = 0x07;
    refused_last(&deflated, bytes, &["the deflated data set is corrupt"]);
    let mut set = Vec::new();
    element(
        &mut set,
        (0x0009, 0x1010),
        "OB",
        b"ab",
        true,
        false,
        Some(0x7FFF_FFF0),
    );
    let mut bytes = preamble(DEFLATED);
    bytes.extend_from_slice(&deflate(&set));
    refused_last(
        &deflated,
        bytes,
        &[
            "(0009,1010) claims 2147483632 bytes",
            "past the 16777216 bytes",
        ],
    );
}

#[test]
fn corrupted_compressed_frames_are_read_or_refused_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    for syntax in [RLE, JPEG_LOSSLESS, JPEG_LOSSLESS_SV1] {
        let s = series(
            syntax,
            [5, 4, 1],
            (16, 16, false),
            (1.0, 0.0),
            blocky(0, 65535),
        );
        let full = dicom_file(&s.slices[0]);
        // The frame: the last fragment, before the 8-byte sequence
        // delimiter.
        let frame = match syntax {
            RLE => rle_frame(&s.slices[0]),
            _ => jpeg_lossless(&s.slices[0]),
        };
        let at = full.len() - 8 - frame.len().next_multiple_of(2);
        assert_eq!(full[at..at + frame.len()], frame[..]);
        for i in at..full.len() - 8 {
            for flip in [0x01u8, 0x80, 0xFF] {
                let mut bytes = full.clone();
                bytes[i] ^= flip;
                let p = write(dir.path(), "one.dcm", &bytes);
                if let Err(e) = open_default(&p) {
                    assert_format_error(e, "one.dcm", &[]);
                }
            }
        }
    }
}
