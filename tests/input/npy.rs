//! NumPy arrays (`.npy`): files written here byte by byte as `numpy.save`
//! writes them, read whole and slice by slice, against the samples
//! written; the MNI template as an array equal to its NIfTI; refusals
//! naming the file.

use super::{assert_format_error, open_checked, values, write, MNI};
use std::path::Path;
use tetralod::input::open_volume;
use tetralod::{SampleType, Volume};

/// A `.npy` file of format `version` as NumPy writes it: the header dict
/// padded with spaces to a multiple of 64 bytes, ending in a newline.
fn npy(descr: &str, fortran: bool, shape: &[usize], version: u8, data: &[u8]) -> Vec<u8> {
    let mut shape: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
    if shape.len() == 1 {
        shape.push(String::new());
    }
    let order = if fortran { "True" } else { "False" };
    let mut dict = format!(
        "{{'descr': '{descr}', 'fortran_order': {order}, 'shape': ({}), }}",
        shape.join(", ")
    );
    let preamble = if version == 1 { 10 } else { 12 };
    let total = (preamble + dict.len() + 1).div_ceil(64) * 64;
    dict += &" ".repeat(total - preamble - dict.len() - 1);
    dict.push('\n');
    let mut out = b"\x93NUMPY".to_vec();
    out.extend_from_slice(&[version, 0]);
    if version == 1 {
        out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    } else {
        out.extend_from_slice(&(dict.len() as u32).to_le_bytes());
    }
    out.extend_from_slice(dict.as_bytes());
    out.extend_from_slice(data);
    out
}

/// The bits of the half equal to `v`, a normal half or zero.
fn half(v: f64) -> u16 {
    if v == 0.0 {
        return 0;
    }
    let sign = if v < 0.0 { 0x8000 } else { 0 };
    let e = v.abs().log2().floor() as i32;
    let m = ((v.abs() / 2f64.powi(e) - 1.0) * 1024.0) as u16;
    sign | (((e + 15) as u16) << 10) | m
}

fn check(v: &Volume, ty: SampleType, dims: [usize; 3], want: &[f32]) {
    assert_eq!((v.dims, v.sample_type), (dims, ty));
    assert_eq!((v.spacing, v.origin), ([1.0; 3], [0.0; 3]));
    assert!(v.data == want, "{ty:?}: the samples differ");
}

/// Every type in both byte orders, C order `(z, y, x)` and Fortran order
/// `(x, y, z)`, each format version and an extra axis of one, gives the
/// samples written (converted types their nearest f32, with a note),
/// whole and slice by slice.
#[test]
fn npy_every_type_order_and_version() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [5, 4, 3];
    let n = 60;
    type Case = (&'static str, SampleType, Vec<f64>, fn(f64, bool) -> Vec<u8>);
    let native = |ty: SampleType| -> Vec<f64> { values(ty, n).iter().map(|&v| v as f64).collect() };
    fn order<const N: usize>(le: [u8; N], be: [u8; N], big: bool) -> Vec<u8> {
        if big {
            be.to_vec()
        } else {
            le.to_vec()
        }
    }
    let cases: [Case; 12] = [
        ("u1", SampleType::U8, native(SampleType::U8), |v, _| {
            vec![v as u8]
        }),
        (
            "b1",
            SampleType::U8,
            (0..n).map(|i| (i % 3 == 0) as u8 as f64).collect(),
            |v, _| vec![v as u8],
        ),
        (
            "i1",
            SampleType::I16,
            (0..n).map(|i| (i as f64 * 37.0) % 256.0 - 128.0).collect(),
            |v, _| vec![v as i8 as u8],
        ),
        ("u2", SampleType::U16, native(SampleType::U16), |v, b| {
            order((v as u16).to_le_bytes(), (v as u16).to_be_bytes(), b)
        }),
        ("i2", SampleType::I16, native(SampleType::I16), |v, b| {
            order((v as i16).to_le_bytes(), (v as i16).to_be_bytes(), b)
        }),
        ("f4", SampleType::F32, native(SampleType::F32), |v, b| {
            order((v as f32).to_le_bytes(), (v as f32).to_be_bytes(), b)
        }),
        (
            "i4",
            SampleType::F32,
            (0..n).map(|i| i as f64 * 7_654_321.0 - 2e8).collect(),
            |v, b| order((v as i32).to_le_bytes(), (v as i32).to_be_bytes(), b),
        ),
        (
            "u4",
            SampleType::F32,
            (0..n).map(|i| i as f64 * 71_234_567.0).collect(),
            |v, b| order((v as u32).to_le_bytes(), (v as u32).to_be_bytes(), b),
        ),
        (
            "i8",
            SampleType::F32,
            (0..n).map(|i| i as f64 * 9_876_543_211.0 - 3e11).collect(),
            |v, b| order((v as i64).to_le_bytes(), (v as i64).to_be_bytes(), b),
        ),
        (
            "u8",
            SampleType::F32,
            (0..n).map(|i| i as f64 * 3.1e17).collect(),
            |v, b| order((v as u64).to_le_bytes(), (v as u64).to_be_bytes(), b),
        ),
        // Halves: (1 + k/1024) · ±2^e, and zero.
        (
            "f2",
            SampleType::F32,
            (0..n)
                .map(|i| {
                    let sign = if i % 2 == 0 { -1.0 } else { 1.0 };
                    let m = 1.0 + (i * 17 % 1024) as f64 / 1024.0;
                    if i == 0 {
                        0.0
                    } else {
                        sign * m * 2f64.powi(i as i32 % 30 - 14)
                    }
                })
                .collect(),
            |v, b| order(half(v).to_le_bytes(), half(v).to_be_bytes(), b),
        ),
        (
            "f8",
            SampleType::F32,
            (0..n).map(|i| i as f64 * 0.1 - 2.0).collect(),
            |v, b| order(v.to_le_bytes(), v.to_be_bytes(), b),
        ),
    ];
    for (code, ty, vals, bytes_of) in cases {
        let want: Vec<f32> = vals.iter().map(|&v| v as f32).collect();
        let converted = !matches!(code, "u1" | "b1" | "u2" | "i2" | "f4");
        for (big, mark) in [(false, '<'), (true, '>')] {
            let mark = if code.ends_with('1') { '|' } else { mark };
            let descr = format!("{mark}{code}");
            let data: Vec<u8> = vals.iter().flat_map(|&v| bytes_of(v, big)).collect();
            let files = [
                ("c", npy(&descr, false, &[3, 4, 5], 1, &data)),
                ("f", npy(&descr, true, &[5, 4, 3], 2, &data)),
                ("v3", npy(&descr, false, &[1, 3, 4, 5], 3, &data)),
            ];
            for (what, bytes) in files {
                let p = write(dir.path(), &format!("{code}_{big}_{what}.npy"), &bytes);
                let v = open_checked(&p).unwrap();
                check(&v, ty, dims, &want);
                assert_eq!(v.conversion.is_some(), converted, "{descr}");
            }
        }
    }
}

/// The MNI template saved as NumPy would save `volume[z, y, x]` (C order)
/// and `volume[x, y, z]` (Fortran order) reads as its NIfTI does.
#[test]
fn npy_mni_equals_its_nifti() {
    let nifti = open_volume(Path::new(MNI), None).unwrap();
    assert_eq!(nifti.sample_type, SampleType::U8);
    let [x, y, z] = nifti.dims;
    let bytes: Vec<u8> = nifti.data.iter().map(|&v| v as u8).collect();
    let dir = tempfile::tempdir().unwrap();
    for (name, fortran, shape) in [("c.npy", false, [z, y, x]), ("f.npy", true, [x, y, z])] {
        let p = write(dir.path(), name, &npy("|u1", fortran, &shape, 1, &bytes));
        let v = open_checked(&p).unwrap();
        assert_eq!((v.dims, v.sample_type), (nifti.dims, SampleType::U8));
        assert!(v.data == nifti.data, "{name}");
    }
}

/// Sizes, headers and samples that are wrong are refused, naming the file.
#[test]
fn npy_refusals_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let data: Vec<u8> = (0..24u16).flat_map(|v| v.to_le_bytes()).collect();
    let file = |name: &str, bytes: Vec<u8>| write(dir.path(), name, &bytes);
    let shape = [2, 3, 4];
    let p = file("short.npy", npy("<u2", false, &shape, 1, &data[..47]));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "short.npy",
        &["truncated: 1 bytes missing", "uint16", "48"],
    );
    let p = file(
        "long.npy",
        npy("<u2", false, &shape, 1, &[&data[..], &[0]].concat()),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "long.npy",
        &["too long: 1 bytes too many"],
    );
    let whole = npy("<u2", false, &shape, 1, &[]);
    let p = file("cut.npy", whole[..40].to_vec());
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "cut.npy",
        &["ends inside its header"],
    );
    let p = file("half.npy", whole[..7].to_vec());
    assert_format_error(open_checked(&p).unwrap_err(), "half.npy", &["preamble"]);
    let p = file("flat.npy", npy("<u2", false, &[24], 1, &data));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "flat.npy",
        &["(24) is not a volume"],
    );
    let p = file("complex.npy", npy("<c8", false, &[2, 3, 2], 1, &data));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "complex.npy",
        &["\"<c8\" unsupported"],
    );
    let p = file(
        "huge.npy",
        npy("|u1", false, &[1 << 40, 1 << 40, 2], 1, &data),
    );
    assert_format_error(open_checked(&p).unwrap_err(), "huge.npy", &["at most 2^30"]);
    let p = file("a.npz", b"PK\x03\x04\x14\x00\x00\x00\x08\x00rest".to_vec());
    assert_format_error(open_checked(&p).unwrap_err(), "a.npz", &[".npz archive"]);
    let p = file("text.npy", b"x,y,z\n1,2,3\n".to_vec());
    assert_format_error(open_checked(&p).unwrap_err(), "text.npy", &["not a NumPy"]);
    let mut nan: Vec<u8> = (0..24).flat_map(|_| 1.0f32.to_le_bytes()).collect();
    nan[20..24].copy_from_slice(&f32::INFINITY.to_le_bytes());
    let p = file("nan.npy", npy("<f4", false, &shape, 1, &nan));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "nan.npy",
        &["non-finite", "index 5"],
    );
}
