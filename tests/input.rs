//! Volume input: raw, NRRD, NIfTI-1, MetaImage, legacy VTK, VTK XML,
//! NumPy, MRC, TIFF stacks, Zarr, DICOM, dispatch and error policies.

use std::path::{Path, PathBuf};

use tetralod::input::synthetic::{self, Synthetic};
use tetralod::input::{nrrd, open_volume, raw, RawSpec};
use tetralod::{Error, SampleType, Volume};

mod blosc;
mod dicom;
mod hostile;
mod metaimage;
mod mrc;
mod npy;
mod tiff;
mod vti;
mod vtk;
mod zarr;

const MNI: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/data/mni152_t1_2009a_1mm.nii.gz"
);

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// `bytes` as deflate stored (uncompressed) blocks: flate2 is not a
/// dependency of the tests crate, and stored blocks are valid deflate.
fn stored_deflate(bytes: &[u8], out: &mut Vec<u8>) {
    let mut chunks = bytes.chunks(65535).peekable();
    if bytes.is_empty() {
        out.extend_from_slice(&[1, 0, 0, 0xff, 0xff]);
    }
    while let Some(c) = chunks.next() {
        let last = chunks.peek().is_none();
        out.push(last as u8);
        let len = c.len() as u16;
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(&(!len).to_le_bytes());
        out.extend_from_slice(c);
    }
}

/// A gzip stream of `bytes` in stored deflate blocks.
fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut out = vec![0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 255];
    stored_deflate(bytes, &mut out);
    out.extend_from_slice(&crc32(bytes).to_le_bytes());
    out.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
    out
}

/// A zlib stream of `bytes` in stored deflate blocks, as `compress2` would
/// frame them.
fn zlib(bytes: &[u8]) -> Vec<u8> {
    let mut out = vec![0x78, 0x01];
    stored_deflate(bytes, &mut out);
    let (mut a, mut b) = (1u32, 0u32);
    for &x in bytes {
        a = (a + x as u32) % 65521;
        b = (b + a) % 65521;
    }
    out.extend_from_slice(&(b << 16 | a).to_be_bytes());
    out
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Reads `p` whole ([`open_volume`]) and also slice by slice with the
/// streamed encoder's reader: both must give the same volume, or both must
/// fail (ascii NRRD is not streamed). Returns the whole reader's result.
fn open_checked(p: &Path) -> tetralod::Result<Volume> {
    let limit = tetralod::store::streaming::DEFAULT_MEMORY_LIMIT;
    open_both_ways(p, &tetralod::ArraySelection::default(), limit, false)
}

/// [`open_checked`] of the array `selection` picks, the stream reading
/// slabs within `memory_limit` bytes. `strict` (DICOM, Zarr): the format
/// always streams, and both readers refuse a file with the same error;
/// otherwise the streamed error need only name the file.
fn open_both_ways(
    p: &Path,
    selection: &tetralod::ArraySelection,
    memory_limit: usize,
    strict: bool,
) -> tetralod::Result<Volume> {
    use tetralod::store::streaming::{FileSlices, SliceSource};
    let whole = tetralod::open_volume_with(p, None, selection);
    let streamed = FileSlices::open_with(p, selection, memory_limit).and_then(|s| {
        let Some(mut s) = s else {
            assert!(!strict, "{}: does not stream", p.display());
            return Ok(None);
        };
        let [nx, ny, nz] = s.dims();
        let mut data = vec![0.0f32; nx * ny * nz];
        for slice in data.chunks_mut(nx * ny) {
            s.read_slice(slice)?;
        }
        Ok(Some((
            s.dims(),
            s.sample_type(),
            s.spacing(),
            s.origin(),
            data,
        )))
    });
    match (&whole, streamed) {
        (Ok(v), Ok(Some((dims, ty, spacing, origin, data)))) => {
            assert_eq!(
                (dims, ty, spacing, origin),
                (v.dims, v.sample_type, v.spacing, v.origin)
            );
            assert!(
                data == v.data,
                "{}: the streamed samples differ",
                p.display()
            );
        }
        (_, Ok(None)) => {}
        (Ok(_), Err(e)) => panic!("{}: read whole but not streamed: {e}", p.display()),
        (Err(_), Ok(Some(_))) => panic!("{}: streamed but refused whole", p.display()),
        (Err(a), Err(b)) if strict => assert_eq!(a.to_string(), b.to_string()),
        (Err(_), Err(e)) => {
            let m = e.to_string();
            assert!(
                m.contains(&p.file_name().unwrap().to_string_lossy().to_string())
                    || m.contains(".raw"),
                "{m}"
            );
        }
    }
    whole
}

/// The store of the in-memory encoding of `volume` (K = 2).
fn in_memory_store(volume: &Volume, options: tetralod::store::StoreOptions) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.tlod");
    let encoded = tetralod::EncodedVolume::encode(volume, Some(2)).unwrap();
    let meta = tetralod::DiamondMeta::compute(&encoded);
    tetralod::store::write_store_with(&path, &encoded, &meta, options).unwrap();
    std::fs::read(path).unwrap()
}

/// The store of the streamed encoding (K = 2) of the slices of `source`.
fn streamed_store(
    source: &mut tetralod::store::streaming::FileSlices,
    options: tetralod::store::StoreOptions,
) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.tlod");
    tetralod::store::streaming::encode_to_store_with(
        source,
        Some(2),
        &out,
        64 << 20,
        tetralod::Transform::F32,
        options,
        &mut |_, _| {},
    )
    .unwrap();
    std::fs::read(out).unwrap()
}

fn message(e: &Error) -> String {
    e.to_string()
}

fn assert_format_error(e: Error, file: &str, needles: &[&str]) {
    let m = message(&e);
    assert!(
        matches!(e, Error::Format { .. }),
        "expected a format error, got {e:?}"
    );
    assert!(m.contains(file), "{m:?} does not name {file}");
    for n in needles {
        assert!(
            m.to_lowercase().contains(&n.to_lowercase()),
            "{m:?} does not mention {n:?}"
        );
    }
}

/// `v` has `dims`, sample type `ty` and the samples `want`, with the spacing
/// (0.5, 0.75, 2) and origin (−1.5, 2, 30) the header writers of the
/// MetaImage and VTK tests give.
fn check_placed(v: &Volume, ty: SampleType, dims: [usize; 3], want: &[f32]) {
    assert_eq!((v.dims, v.sample_type), (dims, ty));
    assert_eq!(v.spacing, [0.5, 0.75, 2.0]);
    assert_eq!(v.origin, [-1.5, 2.0, 30.0]);
    assert!(v.data == want, "{ty:?}: the samples differ");
}

/// A sample type of a file, for the readers' every-type tests: `n` values
/// spanning it (exact in f64), their bytes in either byte order, and the
/// type the volume reads them as.
struct FileType {
    /// u8, i8, i16, u16, f16, f32, i32, u32, i64, u64 or f64.
    key: &'static str,
    volume: SampleType,
    values: Vec<f64>,
    bytes: fn(f64, bool) -> Vec<u8>,
}

impl FileType {
    /// Whether the reader converts the type (with a note).
    fn converted(&self) -> bool {
        !matches!(self.key, "u8" | "i16" | "u16" | "f32")
    }

    /// The values' bytes, in big-endian order if `big`.
    fn samples(&self, big: bool) -> Vec<u8> {
        self.values
            .iter()
            .flat_map(|&v| (self.bytes)(v, big))
            .collect()
    }

    /// The values as the volume holds them (the nearest f32).
    fn want(&self) -> Vec<f32> {
        self.values.iter().map(|&v| v as f32).collect()
    }
}

/// `le` or `be`.
fn order<const N: usize>(le: [u8; N], be: [u8; N], big: bool) -> Vec<u8> {
    if big {
        be.to_vec()
    } else {
        le.to_vec()
    }
}

/// The bits of the half equal to `v`, a normal half or zero.
fn half_bits(v: f64) -> u16 {
    if v == 0.0 {
        return 0;
    }
    let sign = if v < 0.0 { 0x8000 } else { 0 };
    let e = v.abs().log2().floor() as i32;
    let m = ((v.abs() / 2f64.powi(e) - 1.0) * 1024.0) as u16;
    sign | (((e + 15) as u16) << 10) | m
}

/// Every type a file may hold, with `n` values each.
fn file_types(n: usize) -> Vec<FileType> {
    let native = |ty: SampleType| values(ty, n).iter().map(|&v| v as f64).collect();
    let spread = |scale: f64, offset: f64| (0..n).map(|i| i as f64 * scale + offset).collect();
    // Halves: (1 + k/1024) · ±2^e, and zero.
    let halves = (0..n)
        .map(|i| {
            let sign = if i.is_multiple_of(2) { -1.0 } else { 1.0 };
            let m = 1.0 + (i * 17 % 1024) as f64 / 1024.0;
            if i == 0 {
                0.0
            } else {
                sign * m * 2f64.powi(i as i32 % 30 - 14)
            }
        })
        .collect();
    let t = |key, volume, values, bytes| FileType {
        key,
        volume,
        values,
        bytes,
    };
    vec![
        t("u8", SampleType::U8, native(SampleType::U8), |v, _| {
            vec![v as u8]
        }),
        t(
            "i8",
            SampleType::I16,
            (0..n).map(|i| (i as f64 * 37.0) % 256.0 - 128.0).collect(),
            |v, _| vec![v as i8 as u8],
        ),
        t("i16", SampleType::I16, native(SampleType::I16), |v, b| {
            order((v as i16).to_le_bytes(), (v as i16).to_be_bytes(), b)
        }),
        t("u16", SampleType::U16, native(SampleType::U16), |v, b| {
            order((v as u16).to_le_bytes(), (v as u16).to_be_bytes(), b)
        }),
        t("f16", SampleType::F32, halves, |v, b| {
            order(half_bits(v).to_le_bytes(), half_bits(v).to_be_bytes(), b)
        }),
        t("f32", SampleType::F32, native(SampleType::F32), |v, b| {
            order((v as f32).to_le_bytes(), (v as f32).to_be_bytes(), b)
        }),
        t("i32", SampleType::F32, spread(7_654_321.0, -2e8), |v, b| {
            order((v as i32).to_le_bytes(), (v as i32).to_be_bytes(), b)
        }),
        t("u32", SampleType::F32, spread(71_234_567.0, 0.0), |v, b| {
            order((v as u32).to_le_bytes(), (v as u32).to_be_bytes(), b)
        }),
        t(
            "i64",
            SampleType::F32,
            spread(9_876_543_211.0, -3e11),
            |v, b| order((v as i64).to_le_bytes(), (v as i64).to_be_bytes(), b),
        ),
        t("u64", SampleType::F32, spread(3.1e17, 0.0), |v, b| {
            order((v as u64).to_le_bytes(), (v as u64).to_be_bytes(), b)
        }),
        t("f64", SampleType::F32, spread(0.1, -2.0), |v, b| {
            order(v.to_le_bytes(), v.to_be_bytes(), b)
        }),
    ]
}

// Values that exercise the whole range of each type.
fn values(ty: SampleType, n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| match ty {
            SampleType::U8 => ((i * 37 + 11) % 256) as f32,
            SampleType::U16 => ((i * 7919 + 3) % 65536) as f32,
            SampleType::I16 => ((i * 7919 + 3) % 65536) as f32 - 32768.0,
            SampleType::F32 => (i as f32 * 0.37 - 5.0) * 1.0e3f32.powi((i % 5) as i32 - 2),
        })
        .collect()
}

fn encode(ty: SampleType, big: bool, vals: &[f32]) -> Vec<u8> {
    let mut out = Vec::new();
    for &v in vals {
        match (ty, big) {
            (SampleType::U8, _) => out.push(v as u8),
            (SampleType::U16, false) => out.extend_from_slice(&(v as u16).to_le_bytes()),
            (SampleType::U16, true) => out.extend_from_slice(&(v as u16).to_be_bytes()),
            (SampleType::I16, false) => out.extend_from_slice(&(v as i16).to_le_bytes()),
            (SampleType::I16, true) => out.extend_from_slice(&(v as i16).to_be_bytes()),
            (SampleType::F32, false) => out.extend_from_slice(&v.to_le_bytes()),
            (SampleType::F32, true) => out.extend_from_slice(&v.to_be_bytes()),
        }
    }
    out
}

// ---------------------------------------------------------------- raw

#[test]
fn raw_round_trip_all_types_and_byte_orders() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [5, 4, 3];
    let n = 60;
    for ty in [
        SampleType::U8,
        SampleType::U16,
        SampleType::I16,
        SampleType::F32,
    ] {
        for big in [false, true] {
            let vals = values(ty, n);
            let p = write(
                dir.path(),
                &format!("v_{}_{big}.raw", ty.name()),
                &encode(ty, big, &vals),
            );
            let spec = RawSpec {
                dims,
                sample_type: ty,
                big_endian: big,
                spacing: [0.5, 1.0, 2.5],
            };
            let v = raw::read_raw(&p, &spec).unwrap();
            assert_eq!(v.dims, dims);
            assert_eq!(v.sample_type, ty);
            assert_eq!(v.spacing, [0.5, 1.0, 2.5]);
            assert_eq!(v.origin, [0.0; 3]);
            assert_eq!(v.data, vals, "{} big={big}", ty.name());
            // x fastest: sample (1, 2, 0) is index 1 + 5·2.
            assert_eq!(v.get(1, 2, 0), vals[11]);
            // open_volume with a spec reads the same.
            let w = open_volume(&p, Some(&spec)).unwrap();
            assert_eq!(w.data, v.data);
        }
    }
}

#[test]
fn raw_byte_order_matters() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "be.raw", &[0x01, 0x02]);
    let mut spec = RawSpec::new([1, 1, 1], SampleType::U16);
    assert_eq!(raw::read_raw(&p, &spec).unwrap().data, vec![513.0]);
    spec.big_endian = true;
    assert_eq!(raw::read_raw(&p, &spec).unwrap().data, vec![258.0]);
}

#[test]
fn raw_size_mismatch_is_reported_with_the_file_name() {
    let dir = tempfile::tempdir().unwrap();
    let spec = RawSpec::new([4, 4, 4], SampleType::U16); // 128 bytes
    let short = write(dir.path(), "short_one.raw", &[0u8; 100]);
    let e = raw::read_raw(&short, &spec).unwrap_err();
    assert_format_error(e, "short_one.raw", &["truncated", "128", "100"]);
    let long = write(dir.path(), "long_one.raw", &[0u8; 130]);
    let e = raw::read_raw(&long, &spec).unwrap_err();
    assert_format_error(e, "long_one.raw", &["too long", "128", "130"]);
}

#[test]
fn raw_write_f32_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let v = synthetic::generate(Synthetic::Gaussian, 9);
    let p = dir.path().join("out.raw");
    raw::write_raw_f32(&p, &v).unwrap();
    assert_eq!(std::fs::metadata(&p).unwrap().len(), 9 * 9 * 9 * 4);
    let back = raw::read_raw(&p, &RawSpec::new([9, 9, 9], SampleType::F32)).unwrap();
    assert_eq!(back.data, v.data);
}

#[test]
fn nan_in_float_raw_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut vals = vec![1.0f32; 27];
    vals[5] = f32::NAN;
    vals[20] = f32::INFINITY;
    let p = write(
        dir.path(),
        "nan.raw",
        &encode(SampleType::F32, false, &vals),
    );
    let e = raw::read_raw(&p, &RawSpec::new([3, 3, 3], SampleType::F32)).unwrap_err();
    assert_format_error(e, "nan.raw", &["non-finite", "2 non-finite", "index 5"]);
}

#[test]
fn overflowing_dims_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "tiny.raw", &[0u8; 8]);
    let spec = RawSpec::new([1 << 40, 1 << 40, 2], SampleType::U8);
    let e = raw::read_raw(&p, &spec).unwrap_err();
    assert_format_error(e, "tiny.raw", &["dims"]);
    let spec = RawSpec::new([1 << 20, 1 << 20, 1 << 20], SampleType::F32);
    let e = raw::read_raw(&p, &spec).unwrap_err();
    assert_format_error(e, "tiny.raw", &["overflow"]);

    let header = "NRRD0004\ntype: uchar\ndimension: 3\n\
                  sizes: 1099511627776 1099511627776 4\nencoding: raw\n\n";
    let p = write(dir.path(), "huge.nrrd", header.as_bytes());
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "huge.nrrd", &["dims"]);
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["nowhere.nii.gz", "nowhere.nrrd", "nowhere.raw"] {
        let p = dir.path().join(name);
        let spec = RawSpec::new([2, 2, 2], SampleType::U8);
        let e = open_volume(&p, name.ends_with(".raw").then_some(&spec)).unwrap_err();
        assert!(matches!(e, Error::Io { .. }), "{e:?}");
        assert!(message(&e).contains(name), "{e}");
    }
}

#[test]
fn unknown_extension_without_raw_spec() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "mystery.dat", &[0u8; 8]);
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "mystery.dat", &["unknown format", "--dims", "--type"]);
}

// ---------------------------------------------------------------- NRRD

fn nrrd_header(ty: &str, dims: [usize; 3], extra: &str) -> String {
    format!(
        "NRRD0004\n# a comment\ntype: {ty}\ndimension: 3\nsizes: {} {} {}\n{extra}",
        dims[0], dims[1], dims[2]
    )
}

#[test]
fn nrrd_attached_raw() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [4, 3, 2];
    let vals = values(SampleType::I16, 24);
    let mut bytes = nrrd_header(
        "signed short",
        dims,
        "endian: big\nencoding: raw\nspacings: 0.5 0.75 2\nfoo:=bar: baz\n\n",
    )
    .into_bytes();
    bytes.extend(encode(SampleType::I16, true, &vals));
    let p = write(dir.path(), "a.nrrd", &bytes);
    let v = open_checked(&p).unwrap();
    assert_eq!(v.dims, dims);
    assert_eq!(v.sample_type, SampleType::I16);
    assert_eq!(v.spacing, [0.5, 0.75, 2.0]);
    assert_eq!(v.origin, [0.0; 3]);
    assert_eq!(v.data, vals);
}

#[test]
fn nrrd_attached_gzip() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [5, 5, 3];
    let vals = values(SampleType::F32, 75);
    let mut bytes = nrrd_header("float", dims, "endian: little\nencoding: gzip\n\n").into_bytes();
    bytes.extend(gzip(&encode(SampleType::F32, false, &vals)));
    let p = write(dir.path(), "g.nrrd", &bytes);
    let v = open_checked(&p).unwrap();
    assert_eq!(v.sample_type, SampleType::F32);
    assert_eq!(v.data, vals);

    // A gzip stream with too little data is truncated.
    let mut bytes = nrrd_header("float", dims, "endian: little\nencoding: gz\n\n").into_bytes();
    bytes.extend(gzip(&encode(SampleType::F32, false, &vals[..70])));
    let p = write(dir.path(), "gshort.nrrd", &bytes);
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "gshort.nrrd", &["truncated"]);
}

#[test]
fn nrrd_detached_header() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let dims = [3, 4, 5];
    let vals = values(SampleType::U16, 60);
    write(
        &dir.path().join("sub"),
        "d.raw",
        &encode(SampleType::U16, false, &vals),
    );
    // The data file is relative to the header's folder, not the working one.
    let header = nrrd_header(
        "uint16",
        dims,
        "endian: little\nencoding: raw\ndata file: d.raw\n",
    );
    let p = write(&dir.path().join("sub"), "d.nhdr", header.as_bytes());
    let v = open_checked(&p).unwrap();
    assert_eq!(v.sample_type, SampleType::U16);
    assert_eq!(v.data, vals);

    // `datafile` spelling, gzip, and u8.
    let vals8 = values(SampleType::U8, 60);
    write(
        dir.path(),
        "e.raw.gz",
        &gzip(&encode(SampleType::U8, false, &vals8)),
    );
    let header = nrrd_header(
        "unsigned char",
        dims,
        "encoding: gzip\ndatafile: e.raw.gz\n",
    );
    let p = write(dir.path(), "e.nhdr", header.as_bytes());
    let (v, info) = nrrd::read_nrrd_with_info(&p).unwrap();
    assert_eq!(v.sample_type, SampleType::U8);
    assert_eq!(v.data, vals8);
    assert_eq!(
        info.data_file.as_deref(),
        Some(dir.path().join("e.raw.gz").as_path())
    );

    // A missing data file is an I/O error naming the data file.
    let header = nrrd_header("uchar", dims, "encoding: raw\ndata file: gone.raw\n");
    let p = write(dir.path(), "f.nhdr", header.as_bytes());
    let e = open_checked(&p).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e:?}");
    assert!(message(&e).contains("gone.raw"), "{e}");
}

#[test]
fn nrrd_space_directions_and_origin() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [2, 2, 2];
    let vals = values(SampleType::U8, 8);
    let mut bytes = nrrd_header(
        "uint8",
        dims,
        "space: left-posterior-superior\nspace directions: (0,0.5,0) (3,4,0) (0,0,-2)\n\
         space origin: (-10.5,20,3.25)\nencoding: raw\nkinds: domain domain domain\n\n",
    )
    .into_bytes();
    bytes.extend(encode(SampleType::U8, false, &vals));
    let p = write(dir.path(), "s.nrrd", &bytes);
    let (v, info) = nrrd::read_nrrd_with_info(&p).unwrap();
    assert_eq!(v.spacing, [0.5, 5.0, 2.0]);
    assert_eq!(v.origin, [-10.5, 20.0, 3.25]);
    assert_eq!(v.data, vals);
    assert_eq!(info.space.as_deref(), Some("left-posterior-superior"));
    assert_eq!(info.space_directions.unwrap()[1], Some(vec![3.0, 4.0, 0.0]));
}

#[test]
fn nrrd_unsupported_fields_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [2, 2, 2];
    let p = write(
        dir.path(),
        "t.nrrd",
        nrrd_header("double", dims, "endian: little\nencoding: raw\n\n").as_bytes(),
    );
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "t.nrrd", &["type", "double", "unsupported"]);

    let p = write(
        dir.path(),
        "e.nrrd",
        nrrd_header("uchar", dims, "encoding: bzip2\n\n").as_bytes(),
    );
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "e.nrrd", &["encoding", "bzip2", "unsupported"]);

    let p = write(
        dir.path(),
        "d.nrrd",
        b"NRRD0004\ntype: uchar\ndimension: 4\nsizes: 1 2 2 2\nencoding: raw\n\n\0\0\0\0\0\0\0\0",
    );
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "d.nrrd", &["dimension"]);

    let p = write(dir.path(), "m.nrrd", b"PNG\nfoo\n\n");
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "m.nrrd", &["NRRD"]);

    // Multi-byte samples without `endian`.
    let p = write(
        dir.path(),
        "n.nrrd",
        nrrd_header("short", dims, "encoding: raw\n\n").as_bytes(),
    );
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "n.nrrd", &["endian"]);

    // Raw attached data of the wrong size.
    let mut bytes = nrrd_header("uchar", dims, "encoding: raw\n\n").into_bytes();
    bytes.extend([0u8; 9]);
    let p = write(dir.path(), "l.nrrd", &bytes);
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "l.nrrd", &["too long"]);
}

#[test]
fn nrrd_nan_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut vals = vec![0.0f32; 8];
    vals[3] = f32::NEG_INFINITY;
    let mut bytes =
        nrrd_header("float", [2, 2, 2], "endian: little\nencoding: raw\n\n").into_bytes();
    bytes.extend(encode(SampleType::F32, false, &vals));
    let p = write(dir.path(), "nan.nrrd", &bytes);
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "nan.nrrd", &["1 non-finite", "index 3"]);
}

#[test]
fn nrrd_write_read_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let mut v = synthetic::generate(Synthetic::Torus, 7);
    v.spacing = [0.25, 1.5, 3.0];
    v.origin = [-1.0, 0.125, 100.0];
    let p = dir.path().join("rt.nrrd");
    nrrd::write_nrrd(&p, &v).unwrap();
    let text = std::fs::read(&p).unwrap();
    assert!(text.starts_with(b"NRRD0004\n"));
    let back = open_checked(&p).unwrap();
    assert_eq!(back.dims, v.dims);
    assert_eq!(back.sample_type, SampleType::F32);
    assert_eq!(back.spacing, v.spacing);
    assert_eq!(back.origin, v.origin);
    assert_eq!(back.data, v.data);
    // Atomic write leaves no temporary behind.
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1);
}

// ---------------------------------------------------------------- NIfTI

struct Nifti {
    dims: Vec<i16>, // dim[1..]
    datatype: i16,
    bitpix: i16,
    pixdim: [f32; 3],
    slope: f32,
    inter: f32,
    qform: Option<[f32; 3]>,
    sform: Option<[f32; 3]>,
    magic: [u8; 4],
    big: bool,
}

impl Nifti {
    fn new(dims: [i16; 3], datatype: i16, bitpix: i16) -> Self {
        Nifti {
            dims: dims.to_vec(),
            datatype,
            bitpix,
            pixdim: [1.0; 3],
            slope: 0.0,
            inter: 0.0,
            qform: None,
            sform: None,
            magic: *b"n+1\0",
            big: false,
        }
    }

    fn bytes(&self, data: &[u8]) -> Vec<u8> {
        let mut h = vec![0u8; 352];
        let big = self.big;
        let put_i32 = |h: &mut Vec<u8>, o: usize, v: i32| {
            let b = if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            };
            h[o..o + 4].copy_from_slice(&b);
        };
        let put_i16 = |h: &mut Vec<u8>, o: usize, v: i16| {
            let b = if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            };
            h[o..o + 2].copy_from_slice(&b);
        };
        let put_f32 = |h: &mut Vec<u8>, o: usize, v: f32| {
            let b = if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            };
            h[o..o + 4].copy_from_slice(&b);
        };
        put_i32(&mut h, 0, 348);
        put_i16(&mut h, 40, self.dims.len() as i16);
        for (i, &d) in self.dims.iter().enumerate() {
            put_i16(&mut h, 42 + 2 * i, d);
        }
        put_i16(&mut h, 70, self.datatype);
        put_i16(&mut h, 72, self.bitpix);
        put_f32(&mut h, 76, 1.0); // qfac
        for i in 0..3 {
            put_f32(&mut h, 80 + 4 * i, self.pixdim[i]);
        }
        put_f32(&mut h, 108, 352.0);
        put_f32(&mut h, 112, self.slope);
        put_f32(&mut h, 116, self.inter);
        if let Some(q) = self.qform {
            put_i16(&mut h, 252, 1);
            for (i, &c) in q.iter().enumerate() {
                put_f32(&mut h, 268 + 4 * i, c);
            }
        }
        if let Some(s) = self.sform {
            put_i16(&mut h, 254, 2);
            for (i, &c) in s.iter().enumerate() {
                put_f32(&mut h, 280 + 16 * i + 12, c);
            }
        }
        h[344..348].copy_from_slice(&self.magic);
        h.extend_from_slice(data);
        h
    }
}

#[test]
fn nifti_uint8() {
    let dir = tempfile::tempdir().unwrap();
    let vals = values(SampleType::U8, 4 * 3 * 2);
    let mut n = Nifti::new([4, 3, 2], 2, 8);
    n.pixdim = [0.5, 0.7, 1.25];
    n.qform = Some([-90.0, 12.5, 3.0]);
    n.sform = Some([1.0, 2.0, 3.0]); // qform wins
    let p = write(
        dir.path(),
        "u8.nii",
        &n.bytes(&encode(SampleType::U8, false, &vals)),
    );
    let v = open_checked(&p).unwrap();
    assert_eq!(v.dims, [4, 3, 2]);
    assert_eq!(v.sample_type, SampleType::U8);
    assert_eq!(v.spacing, [0.5f32 as f64, 0.7f32 as f64, 1.25]);
    assert_eq!(v.origin, [-90.0, 12.5, 3.0]);
    assert_eq!(v.data, vals);
}

#[test]
fn nifti_int16_big_endian_4d_gzip() {
    let dir = tempfile::tempdir().unwrap();
    let vals = values(SampleType::I16, 3 * 5 * 2);
    let mut n = Nifti::new([3, 5, 2], 4, 16);
    n.dims.push(1); // a 4-D file with one time point
    n.big = true;
    n.sform = Some([7.0, -8.0, 9.5]);
    let bytes = gzip(&n.bytes(&encode(SampleType::I16, true, &vals)));
    // Gzip is found by its magic bytes, not by the name.
    let p = write(dir.path(), "i16.nii", &bytes);
    let v = open_checked(&p).unwrap();
    assert_eq!(v.sample_type, SampleType::I16);
    assert_eq!(v.origin, [7.0, -8.0, 9.5]);
    assert_eq!(v.data, vals);
    let p = write(dir.path(), "i16.nii.gz", &bytes);
    assert_eq!(open_checked(&p).unwrap().data, vals);
}

#[test]
fn nifti_float32_and_uint16() {
    let dir = tempfile::tempdir().unwrap();
    let vals = values(SampleType::F32, 2 * 2 * 3);
    let n = Nifti::new([2, 2, 3], 16, 32);
    let p = write(
        dir.path(),
        "f.nii",
        &n.bytes(&encode(SampleType::F32, false, &vals)),
    );
    let v = open_checked(&p).unwrap();
    assert_eq!(v.sample_type, SampleType::F32);
    assert_eq!(v.data, vals);

    let vals = values(SampleType::U16, 12);
    let n = Nifti::new([2, 2, 3], 512, 16);
    let p = write(
        dir.path(),
        "u16.nii",
        &n.bytes(&encode(SampleType::U16, false, &vals)),
    );
    let v = open_checked(&p).unwrap();
    assert_eq!(v.sample_type, SampleType::U16);
    assert_eq!(v.data, vals);
}

/// The types NIfTI names beyond the volume's four (int8, int32, uint32,
/// int64, uint64, float64), little- and big-endian, plain and gzip: the
/// samples written (converted ones their nearest f32, with a note), whole
/// and slice by slice; scaled int32 samples are scaled after conversion.
#[test]
fn nifti_wide_and_signed_byte_types() {
    let dir = tempfile::tempdir().unwrap();
    let codes = [
        ("i8", 256, 8),
        ("i32", 8, 32),
        ("u32", 768, 32),
        ("i64", 1024, 64),
        ("u64", 1280, 64),
        ("f64", 64, 64),
    ];
    for t in file_types(2 * 3 * 4) {
        let Some(&(_, datatype, bitpix)) = codes.iter().find(|c| c.0 == t.key) else {
            continue;
        };
        for big in [false, true] {
            let mut h = Nifti::new([4, 3, 2], datatype, bitpix);
            h.big = big;
            let file = h.bytes(&t.samples(big));
            for (name, bytes) in [("plain", file.clone()), ("gz", gzip(&file))] {
                let p = write(dir.path(), &format!("t{datatype}_{big}_{name}.nii"), &bytes);
                let v = open_checked(&p).unwrap();
                assert_eq!((v.dims, v.sample_type), ([4, 3, 2], t.volume), "{datatype}");
                assert!(
                    v.data == t.want(),
                    "{datatype} {big} {name}: the samples differ"
                );
                assert!(v.conversion.is_some(), "{datatype}");
            }
        }
    }
    let mut h = Nifti::new([2, 2, 2], 8, 32);
    (h.slope, h.inter) = (0.5, 3.0);
    let vals: Vec<i32> = (0..8).map(|i| i * 1001 - 4000).collect();
    let samples: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    let p = write(dir.path(), "scaled.nii", &h.bytes(&samples));
    let v = open_checked(&p).unwrap();
    let want: Vec<f32> = vals
        .iter()
        .map(|&x| (x as f32 as f64 * 0.5 + 3.0) as f32)
        .collect();
    assert_eq!((v.sample_type, v.data), (SampleType::F32, want));
    let p = write(
        dir.path(),
        "short64.nii",
        &Nifti::new([2, 2, 2], 64, 64).bytes(&[0u8; 63]),
    );
    let e = open_checked(&p).unwrap_err();
    assert_format_error(
        e,
        "short64.nii",
        &["truncated: 1 bytes missing", "float64", "64"],
    );
}

/// A NIfTI-2 header (540 bytes, magic `magic`) for `dims` of `datatype`,
/// spacing (0.5, 0.75, 2) and origin (-1.5, 2, 30) by the qform, the
/// voxels at `offset`, then `data`.
fn nifti2(
    dims: [i64; 3],
    datatype: i16,
    big: bool,
    magic: &[u8; 8],
    offset: i64,
    data: &[u8],
) -> Vec<u8> {
    let mut h = vec![0u8; 540];
    let put = |h: &mut Vec<u8>, o: usize, le: &[u8]| {
        let mut b = le.to_vec();
        if big {
            b.reverse();
        }
        h[o..o + b.len()].copy_from_slice(&b);
    };
    put(&mut h, 0, &540i32.to_le_bytes());
    h[4..12].copy_from_slice(magic);
    put(&mut h, 12, &datatype.to_le_bytes());
    put(&mut h, 16, &3i64.to_le_bytes());
    for (i, d) in dims.iter().enumerate() {
        put(&mut h, 24 + 8 * i, &d.to_le_bytes());
    }
    for (i, p) in [1.0f64, 0.5, 0.75, 2.0].iter().enumerate() {
        put(&mut h, 104 + 8 * i, &p.to_le_bytes());
    }
    put(&mut h, 168, &offset.to_le_bytes());
    put(&mut h, 344, &1i32.to_le_bytes());
    for (i, c) in [-1.5f64, 2.0, 30.0].iter().enumerate() {
        put(&mut h, 376 + 8 * i, &c.to_le_bytes());
    }
    h.resize(offset.max(540) as usize, 0);
    h.extend_from_slice(data);
    h
}

/// NIfTI-2 single files (either byte order, plain and gzip) and NIfTI-1
/// and NIfTI-2 pairs (`.hdr` beside `.img`, either gzipped, named by
/// either file) give the samples written; the refusals name the file.
#[test]
fn nifti2_and_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let t = file_types(4 * 3 * 2)
        .into_iter()
        .find(|t| t.key == "i16")
        .unwrap();
    let check = |v: Volume| {
        assert_eq!((v.dims, v.sample_type), ([4, 3, 2], SampleType::I16));
        assert_eq!((v.spacing, v.origin), ([0.5, 0.75, 2.0], [-1.5, 2.0, 30.0]));
        assert!(v.data == t.want());
    };
    for big in [false, true] {
        let file = nifti2([4, 3, 2], 4, big, b"n+2\0\r\n\x1a\n", 544, &t.samples(big));
        check(open_checked(&write(dir.path(), &format!("two{big}.nii"), &file)).unwrap());
        check(
            open_checked(&write(
                dir.path(),
                &format!("two{big}.nii.gz"),
                &gzip(&file),
            ))
            .unwrap(),
        );
    }
    // Pairs: the header alone, the voxels in the image from vox_offset.
    let mut one = Nifti::new([4, 3, 2], 4, 16);
    one.magic = *b"ni1\0";
    (one.pixdim, one.qform) = ([0.5, 0.75, 2.0], Some([-1.5, 2.0, 30.0]));
    let mut header1 = one.bytes(&[]);
    header1[108..112].copy_from_slice(&0f32.to_le_bytes());
    let header2 = nifti2([4, 3, 2], 4, false, b"ni2\0\r\n\x1a\n", 0, &[]);
    let image = t.samples(false);
    for (k, header) in [header1, header2].iter().enumerate() {
        for (hdr, img) in [("hdr", "img"), ("hdr.gz", "img.gz"), ("HDR", "IMG")] {
            let sub = dir.path().join(format!("pair{k}{hdr}"));
            std::fs::create_dir(&sub).unwrap();
            let zip = |b: &[u8]| {
                if hdr.ends_with(".gz") {
                    gzip(b)
                } else {
                    b.to_vec()
                }
            };
            let h = write(&sub, &format!("brain.{hdr}"), &zip(header));
            let i = write(&sub, &format!("brain.{img}"), &zip(&image));
            check(open_checked(&h).unwrap());
            check(open_checked(&i).unwrap());
        }
    }
    let lone = dir.path().join("lone");
    std::fs::create_dir(&lone).unwrap();
    let p = write(
        &lone,
        "a.hdr",
        &nifti2([4, 3, 2], 4, false, b"ni2\0\r\n\x1a\n", 0, &[]),
    );
    assert!(matches!(
        open_volume(&p, None).unwrap_err(),
        Error::Io { .. }
    ));
    let p = write(&lone, "short.img", &image[..47]);
    write(
        &lone,
        "short.hdr",
        &nifti2([4, 3, 2], 4, false, b"ni2\0\r\n\x1a\n", 0, &[]),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "short.img",
        &["truncated: 1 bytes missing", "int16"],
    );
    let mut analyze = Nifti::new([4, 3, 2], 4, 16);
    analyze.magic = [0; 4];
    let p = write(&lone, "old.hdr", &analyze.bytes(&[]));
    write(&lone, "old.img", &image);
    assert_format_error(open_checked(&p).unwrap_err(), "old.hdr", &["Analyze 7.5"]);
    let p = write(
        &lone,
        "single.hdr",
        &Nifti::new([4, 3, 2], 4, 16).bytes(&image),
    );
    write(&lone, "single.img", &image);
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "single.hdr",
        &["single-file"],
    );
    let p = write(
        dir.path(),
        "paired.nii",
        &nifti2([4, 3, 2], 4, false, b"ni2\0\r\n\x1a\n", 0, &[]),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "paired.nii",
        &["name its .hdr or .img"],
    );
    let p = write(
        dir.path(),
        "low.nii",
        &nifti2([4, 3, 2], 4, false, b"n+2\0\r\n\x1a\n", 100, &image),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "low.nii",
        &["vox_offset", "from 540"],
    );
}

#[test]
fn nifti_scaling_makes_float() {
    let dir = tempfile::tempdir().unwrap();
    let vals = values(SampleType::I16, 8);
    let mut n = Nifti::new([2, 2, 2], 4, 16);
    n.slope = 0.5;
    n.inter = -3.0;
    let p = write(
        dir.path(),
        "s.nii",
        &n.bytes(&encode(SampleType::I16, false, &vals)),
    );
    let v = open_checked(&p).unwrap();
    assert_eq!(v.sample_type, SampleType::F32);
    let want: Vec<f32> = vals.iter().map(|x| x * 0.5 - 3.0).collect();
    assert_eq!(v.data, want);

    // (1, 0) is the identity: no scaling, type kept.
    n.slope = 1.0;
    n.inter = 0.0;
    let p = write(
        dir.path(),
        "id.nii",
        &n.bytes(&encode(SampleType::I16, false, &vals)),
    );
    let v = open_checked(&p).unwrap();
    assert_eq!(v.sample_type, SampleType::I16);
    assert_eq!(v.data, vals);
}

#[test]
fn nifti_bad_headers() {
    let dir = tempfile::tempdir().unwrap();
    let data = [0u8; 8];
    let mut n = Nifti::new([2, 2, 2], 2, 8);
    n.magic = *b"abc\0";
    let p = write(dir.path(), "magic.nii", &n.bytes(&data));
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "magic.nii", &["magic"]);

    let n = Nifti::new([2, 2, 2], 32, 64);
    let p = write(dir.path(), "c64.nii", &n.bytes(&[0u8; 64]));
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "c64.nii", &["datatype", "32", "complex64"]);

    let mut n = Nifti::new([2, 2, 2], 2, 8);
    n.dims.push(3);
    let p = write(dir.path(), "4d.nii", &n.bytes(&[0u8; 24]));
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "4d.nii", &["dim"]);

    let n = Nifti::new([2, 2, 2], 2, 8);
    let p = write(dir.path(), "trunc.nii", &n.bytes(&[0u8; 7]));
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "trunc.nii", &["truncated"]);

    // Offsets no file reaches, or not whole, are refused as written.
    for (offset, shown) in [
        (3e38f32, "3e38"),
        (f32::INFINITY, "inf"),
        (352.5, "3.525e2"),
    ] {
        let mut bytes = Nifti::new([2, 2, 2], 2, 8).bytes(&data);
        bytes[108..112].copy_from_slice(&offset.to_le_bytes());
        let p = write(dir.path(), "offset.nii", &bytes);
        let e = open_checked(&p).unwrap_err();
        assert_format_error(e, "offset.nii", &["vox_offset", shown]);
    }

    let p = write(dir.path(), "tiny.nii", &[0u8; 20]);
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "tiny.nii", &["348"]);

    let mut vals = vec![0.0f32; 8];
    vals[7] = f32::NAN;
    let n = Nifti::new([2, 2, 2], 16, 32);
    let p = write(
        dir.path(),
        "nan.nii",
        &n.bytes(&encode(SampleType::F32, false, &vals)),
    );
    let e = open_checked(&p).unwrap_err();
    assert_format_error(e, "nan.nii", &["non-finite", "index 7"]);
}

#[test]
fn mni_fixture() {
    // Also streamed slice by slice through the gzip decoder.
    let v = open_checked(Path::new(MNI)).unwrap();
    assert_eq!(v.dims, [197, 233, 189]);
    assert_eq!(v.sample_type, SampleType::U8);
    assert_eq!(v.spacing, [1.0; 3]);
    // sform translation of the MNI 2009a template.
    assert_eq!(v.origin, [-98.0, -134.0, -72.0]);
    let (lo, hi) = v.value_range();
    assert!(lo >= 0.0 && hi <= 255.0, "{lo}..{hi}");
    assert!(lo < hi, "all samples equal");
    assert!(v.data.iter().all(|x| x.fract() == 0.0));
    // The brain is in the middle, the corners are background.
    assert!(v.get(98, 116, 94) > v.get(0, 0, 0));
}

#[test]
fn open_volume_reads_what_write_nrrd_wrote_even_with_upper_case_name() {
    let dir = tempfile::tempdir().unwrap();
    let v = synthetic::generate(Synthetic::Sphere, 6);
    let p = dir.path().join("UP.NRRD");
    nrrd::write_nrrd(&p, &v).unwrap();
    assert_eq!(open_checked(&p).unwrap().data, v.data);
}
