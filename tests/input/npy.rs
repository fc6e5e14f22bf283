//! NumPy arrays (`.npy`): files written here byte by byte as `numpy.save`
//! writes them, read whole and slice by slice, against the samples
//! written; the MNI template as an array equal to its NIfTI; refusals
//! naming the file.

use super::{assert_format_error, file_types, open_checked, write, FileType, MNI};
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
    let mask = FileType {
        key: "bool",
        volume: SampleType::U8,
        values: (0..n).map(|i| (i % 3 == 0) as u8 as f64).collect(),
        bytes: |v, _| vec![v as u8],
    };
    for t in file_types(n).into_iter().chain([mask]) {
        let code = match t.key {
            "bool" => "b1",
            "u8" => "u1",
            "i8" => "i1",
            "i16" => "i2",
            "u16" => "u2",
            "f16" => "f2",
            "f32" => "f4",
            "i32" => "i4",
            "u32" => "u4",
            "i64" => "i8",
            "u64" => "u8",
            _ => "f8",
        };
        for (big, mark) in [(false, '<'), (true, '>')] {
            let mark = if code.ends_with('1') { '|' } else { mark };
            let descr = format!("{mark}{code}");
            let data = t.samples(big);
            let files = [
                ("c", npy(&descr, false, &[3, 4, 5], 1, &data)),
                ("f", npy(&descr, true, &[5, 4, 3], 2, &data)),
                ("v3", npy(&descr, false, &[1, 3, 4, 5], 3, &data)),
            ];
            for (what, bytes) in files {
                let p = write(dir.path(), &format!("{code}_{big}_{what}.npy"), &bytes);
                let v = open_checked(&p).unwrap();
                check(&v, t.volume, dims, &t.want());
                assert_eq!(
                    v.conversion.is_some(),
                    t.converted() && t.key != "bool",
                    "{descr}"
                );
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
