//! Legacy VTK structured points (`.vtk`): files written here byte by byte,
//! read whole and (binary) slice by slice, against the samples written;
//! refusals naming the file.

use super::{assert_format_error, check_placed, open_checked, values, write};
use tetralod::SampleType;

/// A header as `vtkStructuredPointsWriter` writes one.
fn header(mode: &str, ty: &str, dims: [usize; 3]) -> String {
    format!(
        "# vtk DataFile Version 5.1\nvtk output\n{mode}\nDATASET STRUCTURED_POINTS\n\
         DIMENSIONS {} {} {}\nSPACING 0.5 0.75 2\nORIGIN -1.5 2 30\nPOINT_DATA {}\n\
         SCALARS ImageFile {ty} 1\nLOOKUP_TABLE default\n",
        dims[0],
        dims[1],
        dims[2],
        dims.iter().product::<usize>()
    )
}

/// Every type, binary (big-endian, with and without more attributes after
/// the samples) and ASCII, gives the samples written (converted types
/// their nearest f32, with a note), whole and, binary, slice by slice.
#[test]
fn vtk_every_type_binary_and_ascii() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [5, 4, 3];
    let n = 60;
    type Case = (&'static str, SampleType, Vec<f64>, fn(f64) -> Vec<u8>);
    let native = |ty: SampleType| -> Vec<f64> { values(ty, n).iter().map(|&v| v as f64).collect() };
    let cases: [Case; 8] = [
        (
            "unsigned_char",
            SampleType::U8,
            native(SampleType::U8),
            |v| vec![v as u8],
        ),
        ("short", SampleType::I16, native(SampleType::I16), |v| {
            (v as i16).to_be_bytes().to_vec()
        }),
        (
            "unsigned_short",
            SampleType::U16,
            native(SampleType::U16),
            |v| (v as u16).to_be_bytes().to_vec(),
        ),
        ("float", SampleType::F32, native(SampleType::F32), |v| {
            (v as f32).to_be_bytes().to_vec()
        }),
        (
            "char",
            SampleType::I16,
            (0..n).map(|i| (i as f64 * 37.0) % 256.0 - 128.0).collect(),
            |v| vec![v as i8 as u8],
        ),
        (
            "int",
            SampleType::F32,
            (0..n).map(|i| i as f64 * 7_654_321.0 - 2e8).collect(),
            |v| (v as i32).to_be_bytes().to_vec(),
        ),
        (
            "unsigned_int",
            SampleType::F32,
            (0..n).map(|i| i as f64 * 71_234_567.0).collect(),
            |v| (v as u32).to_be_bytes().to_vec(),
        ),
        (
            "double",
            SampleType::F32,
            (0..n).map(|i| i as f64 * 0.1 - 2.0).collect(),
            |v| v.to_be_bytes().to_vec(),
        ),
    ];
    for (name, ty, vals, bytes_of) in cases {
        let want: Vec<f32> = vals.iter().map(|&v| v as f32).collect();
        let converted = !matches!(name, "unsigned_char" | "short" | "unsigned_short" | "float");
        let samples: Vec<u8> = vals.iter().flat_map(|&v| bytes_of(v)).collect();
        let tails: [&[u8]; 3] = [
            b"",
            b"\nMETADATA\nINFORMATION 0\n\n",
            b"\nSCALARS b float\n\x01\x02",
        ];
        for (t, tail) in tails.into_iter().enumerate() {
            let mut f = header("BINARY", name, dims).into_bytes();
            f.extend_from_slice(&samples);
            f.extend_from_slice(tail);
            let p = write(dir.path(), &format!("{name}_{t}.vtk"), &f);
            let v = open_checked(&p).unwrap();
            check_placed(&v, ty, dims, &want);
            assert_eq!(v.conversion.is_some(), converted, "{name}");
        }
        let text: Vec<String> = vals.iter().map(|v| v.to_string()).collect();
        let mut f = header("ASCII", name, dims);
        for row in text.chunks(9) {
            f += &(row.join(" ") + "\n");
        }
        let p = write(dir.path(), &format!("{name}_ascii.VTK"), f.as_bytes());
        check_placed(&open_checked(&p).unwrap(), ty, dims, &want);
    }
}

/// Sizes, samples and trailing bytes that are wrong are refused, naming
/// the file.
#[test]
fn vtk_refusals_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [4, 3, 2];
    let vals = values(SampleType::U16, 24);
    let samples: Vec<u8> = vals
        .iter()
        .flat_map(|&v| (v as u16).to_be_bytes())
        .collect();
    let binary = |name: &str, data: &[u8]| {
        let mut f = header("BINARY", "unsigned_short", dims).into_bytes();
        f.extend_from_slice(data);
        write(dir.path(), name, &f)
    };
    let p = binary("short.vtk", &samples[..47]);
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "short.vtk",
        &["truncated: 1 bytes missing", "unsigned_short", "48"],
    );
    let p = binary("junk.vtk", &[&samples[..], &[0, 0, 7]].concat());
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "junk.vtk",
        &["neither the end"],
    );
    let p = binary("empty.vtk", &[]);
    assert_format_error(open_checked(&p).unwrap_err(), "empty.vtk", &["truncated"]);
    let whole = header("BINARY", "unsigned_short", dims);
    let p = write(dir.path(), "cut.vtk", &whole.as_bytes()[..whole.len() - 5]);
    assert_format_error(open_checked(&p).unwrap_err(), "cut.vtk", &["ends before"]);

    let mut nan: Vec<u8> = (0..24).flat_map(|_| 1.0f32.to_be_bytes()).collect();
    nan[12..16].copy_from_slice(&f32::NAN.to_be_bytes());
    let mut f = header("BINARY", "float", dims).into_bytes();
    f.extend_from_slice(&nan);
    let p = write(dir.path(), "nan.vtk", &f);
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "nan.vtk",
        &["non-finite", "index 3"],
    );

    let ascii = |name: &str, body: &str| {
        write(
            dir.path(),
            name,
            (header("ASCII", "unsigned_short", dims) + body).as_bytes(),
        )
    };
    let numbers = |k: usize| (0..k).map(|i| i.to_string()).collect::<Vec<_>>().join(" ");
    let p = ascii("few.vtk", &numbers(23));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "few.vtk",
        &["truncated", "23 of the 24"],
    );
    let p = ascii("many.vtk", &numbers(25));
    assert_format_error(open_checked(&p).unwrap_err(), "many.vtk", &["too long"]);
    let p = ascii("neg.vtk", &format!("-1 {}", numbers(23)));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "neg.vtk",
        &["\"-1\"", "unsigned_short"],
    );
    let p = ascii("word.vtk", &format!("{} x", numbers(23)));
    assert_format_error(open_checked(&p).unwrap_err(), "word.vtk", &["not a number"]);
    let p = ascii("tail.vtk", &format!("{}\nFIELD f 0\n", numbers(24)));
    assert!(open_checked(&p).is_ok());

    let mesh = "# vtk DataFile Version 3.0\nm\nASCII\nDATASET POLYDATA\nPOINTS 0 float\n";
    let p = write(dir.path(), "mesh.vtk", mesh.as_bytes());
    assert_format_error(open_checked(&p).unwrap_err(), "mesh.vtk", &["POLYDATA"]);
}

/// Unsigned-char scalars as VTK writes them (`COLOR_SCALARS name 1`): bytes
/// in a binary file, bytes / 255 (to 6 digits) in an ASCII one; both read
/// as the bytes. `signed_char` is VTK's name for i8.
#[test]
fn vtk_colour_scalars_and_signed_char() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [4, 4, 16];
    let bytes: Vec<u8> = (0..=255).collect();
    let want: Vec<f32> = bytes.iter().map(|&b| b as f32).collect();
    let colour = |mode: &str| {
        header(mode, "unsigned_char", dims).replace(
            "SCALARS ImageFile unsigned_char 1\nLOOKUP_TABLE default\n",
            "COLOR_SCALARS ImageFile 1\n",
        )
    };
    let mut f = colour("BINARY").into_bytes();
    f.extend_from_slice(&bytes);
    let p = write(dir.path(), "colour.vtk", &f);
    check_placed(&open_checked(&p).unwrap(), SampleType::U8, dims, &want);
    let text: Vec<String> = bytes
        .iter()
        .map(|&b| format!("{:.6}", b as f64 / 255.0))
        .collect();
    let p = write(
        dir.path(),
        "colour_ascii.vtk",
        (colour("ASCII") + &text.join(" ")).as_bytes(),
    );
    check_placed(&open_checked(&p).unwrap(), SampleType::U8, dims, &want);
    let p = write(
        dir.path(),
        "colour_bad.vtk",
        (colour("ASCII") + "1.5 " + &text[1..].join(" ")).as_bytes(),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "colour_bad.vtk",
        &["COLOR_SCALARS"],
    );
    let three = colour("BINARY").replace("ImageFile 1", "ImageFile 3");
    let p = write(dir.path(), "rgb.vtk", three.as_bytes());
    assert_format_error(open_checked(&p).unwrap_err(), "rgb.vtk", &["components"]);

    let mut f = header("BINARY", "signed_char", dims).into_bytes();
    f.extend_from_slice(&bytes);
    let p = write(dir.path(), "signed.vtk", &f);
    let v = open_checked(&p).unwrap();
    let signed: Vec<f32> = bytes.iter().map(|&b| b as i8 as f32).collect();
    check_placed(&v, SampleType::I16, dims, &signed);
}
