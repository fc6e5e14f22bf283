//! MRC and CCP4 maps (`.mrc`, `.map`, `.ccp4`, `.rec`, gzipped too): files
//! written here byte by byte as MRC2014 lays them out, read whole and slice
//! by slice against the samples written; the MNI template as a map equal
//! to its NIfTI; refusals naming the file.

use super::{assert_format_error, file_types, gzip, open_checked, write, MNI};
use std::path::Path;
use tetralod::input::open_volume;
use tetralod::{SampleType, Volume};

/// An MRC file: its header's words (over zeros, with the `MAP ` signature
/// and the byte order's machine stamp), `extended` bytes of extended
/// header, then `samples`.
fn mrc(words: &[(usize, u32)], big: bool, extended: usize, samples: &[u8]) -> Vec<u8> {
    let mut b = vec![0u8; 1024];
    let mut put = |i: usize, v: u32| {
        let w = if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        };
        b[4 * i..4 * i + 4].copy_from_slice(&w);
    };
    put(23, extended as u32);
    for &(i, v) in words {
        put(i, v);
    }
    b[208..212].copy_from_slice(b"MAP ");
    b[212] = if big { 0x11 } else { 0x44 };
    b.extend(std::iter::repeat_n(7u8, extended));
    b.extend_from_slice(samples);
    b
}

/// The header words of a map of `dims` in `mode`, 1.5 Å cubic voxels
/// (cell = 1.5 · sampling) and its origin at (10, 20, 30) Å.
fn words(dims: [usize; 3], mode: u32) -> Vec<(usize, u32)> {
    let f = |x: f32| x.to_bits();
    let mut w = vec![
        (0, dims[0] as u32),
        (1, dims[1] as u32),
        (2, dims[2] as u32),
        (3, mode),
    ];
    for i in 0..3 {
        w.push((7 + i, dims[i] as u32));
        w.push((10 + i, f(1.5 * dims[i] as f32)));
        w.push((16 + i, i as u32 + 1));
        w.push((49 + i, f(10.0 * (i + 1) as f32)));
    }
    w
}

fn check(v: &Volume, ty: SampleType, dims: [usize; 3], want: &[f32]) {
    assert_eq!((v.dims, v.sample_type), (dims, ty));
    assert_eq!((v.spacing, v.origin), ([1.5; 3], [10.0, 20.0, 30.0]));
    assert!(v.data == want, "{ty:?}: the samples differ");
}

/// Every mode in both byte orders, plain and gzipped, with and without an
/// extended header, under each name: the samples written (int8 as i16,
/// float16 as f32), whole and slice by slice.
#[test]
fn mrc_every_mode_order_and_compression() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [5, 4, 3];
    let modes = [("i8", 0), ("i16", 1), ("f32", 2), ("u16", 6), ("f16", 12)];
    let mut k = 0;
    for t in file_types(60) {
        let Some(&(_, mode)) = modes.iter().find(|m| m.0 == t.key) else {
            continue;
        };
        for big in [false, true] {
            for extended in [0, 96] {
                let file = mrc(&words(dims, mode), big, extended, &t.samples(big));
                let names = [
                    ("mrc", file.clone()),
                    ("map.gz", gzip(&file)),
                    ("ccp4", file.clone()),
                    ("REC", file.clone()),
                ];
                for (name, bytes) in names {
                    let p = write(dir.path(), &format!("m{k}.{name}"), &bytes);
                    k += 1;
                    let v = open_checked(&p).unwrap_or_else(|e| panic!("mode {mode} {name}: {e}"));
                    check(&v, t.volume, dims, &t.want());
                    assert_eq!(v.conversion.is_some(), t.converted(), "mode {mode}");
                }
            }
        }
    }
}

/// The MNI template as a uint16 map (as `mrcfile` would write a u8 volume
/// widened) reads as its NIfTI does.
#[test]
fn mrc_mni_equals_its_nifti() {
    let nifti = open_volume(Path::new(MNI), None).unwrap();
    let samples: Vec<u8> = nifti
        .data
        .iter()
        .flat_map(|&v| (v as u16).to_le_bytes())
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "mni.map.gz",
        &gzip(&mrc(&words(nifti.dims, 6), false, 0, &samples)),
    );
    let v = open_checked(&p).unwrap();
    assert_eq!((v.dims, v.sample_type), (nifti.dims, SampleType::U16));
    assert!(v.data == nifti.data);
}

/// Sizes, modes and samples that are wrong are refused, naming the file.
#[test]
fn mrc_refusals_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [4, 3, 2];
    let samples: Vec<u8> = (0..24u16).flat_map(|v| v.to_le_bytes()).collect();
    let file = |name: &str, bytes: Vec<u8>| write(dir.path(), name, &bytes);
    let good = mrc(&words(dims, 6), false, 0, &samples);
    let p = file("short.mrc", good[..good.len() - 1].to_vec());
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "short.mrc",
        &["truncated: 1 bytes missing", "uint16", "48"],
    );
    let p = file("long.mrc", [&good[..], &[0]].concat());
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "long.mrc",
        &["too long: 1 bytes too many"],
    );
    let p = file("short.map.gz", gzip(&good[..good.len() - 1]));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "short.map.gz",
        &["truncated"],
    );
    let p = file("head.mrc", good[..1000].to_vec());
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "head.mrc",
        &["1024-byte header"],
    );
    let p = file("complex.mrc", mrc(&words(dims, 4), false, 0, &[0u8; 192]));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "complex.mrc",
        &["MODE 4", "complex"],
    );
    let mut w = words(dims, 6);
    w.push((18, 1));
    let p = file("axes.mrc", mrc(&w, false, 0, &samples));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "axes.mrc",
        &["MAPC MAPR MAPS 1 2 1"],
    );
    let p = file(
        "ext.mrc",
        mrc(&words(dims, 6), false, 0, &samples)
            .iter()
            .enumerate()
            .map(|(i, &b)| if i == 92 { 200 } else { b })
            .collect(),
    );
    assert_format_error(open_checked(&p).unwrap_err(), "ext.mrc", &["header bytes"]);
    let mut nan: Vec<u8> = (0..24).flat_map(|_| 1.0f32.to_le_bytes()).collect();
    nan[28..32].copy_from_slice(&f32::NAN.to_le_bytes());
    let p = file("nan.mrc", mrc(&words(dims, 2), false, 0, &nan));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "nan.mrc",
        &["non-finite", "index 7"],
    );
}
