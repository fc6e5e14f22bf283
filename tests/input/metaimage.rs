//! MetaImage (`.mha`, `.mhd`): files written here byte by byte, read whole
//! and slice by slice, against the samples written (converted types
//! against their nearest f32); the MNI template as a
//! MetaImage against its NIfTI; refusals naming the file.

use super::{
    assert_format_error, check_placed, encode, file_types, in_memory_store, open_both_ways,
    open_checked, streamed_store, values, write, zlib, MNI,
};
use std::path::Path;
use tetralod::{open_volume, ArraySelection, Error, SampleType};

fn met_type(ty: SampleType) -> &'static str {
    match ty {
        SampleType::U8 => "MET_UCHAR",
        SampleType::I16 => "MET_SHORT",
        SampleType::U16 => "MET_USHORT",
        SampleType::F32 => "MET_FLOAT",
    }
}

/// A header as ITK writes one, `extra` fields before `ElementDataFile`.
fn header(ty: SampleType, dims: [usize; 3], extra: &str, data_file: &str) -> String {
    format!(
        "ObjectType = Image\nNDims = 3\nBinaryData = True\n{extra}\
         TransformMatrix = 1 0 0 0 1 0 0 0 1\nOffset = -1.5 2 30\nCenterOfRotation = 0 0 0\n\
         AnatomicalOrientation = RAI\nElementSpacing = 0.5 0.75 2\n\
         DimSize = {} {} {}\nElementType = {}\nElementDataFile = {data_file}\n",
        dims[0],
        dims[1],
        dims[2],
        met_type(ty)
    )
}

/// Every type, both byte orders, attached raw and zlib data (`.mha`) and
/// detached data files (`.mhd`, with `HeaderSize` n and −1) give the
/// samples written, whole and slice by slice.
#[test]
fn metaimage_every_type_order_and_layout() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [5, 4, 3];
    for ty in [
        SampleType::U8,
        SampleType::I16,
        SampleType::U16,
        SampleType::F32,
    ] {
        let want = values(ty, 60);
        for big in [false, true] {
            let order = format!(
                "BinaryDataByteOrderMSB = {}\n",
                if big { "True" } else { "False" }
            );
            let bytes = encode(ty, big, &want);
            let name = |s: &str| format!("{}_{big}_{s}", met_type(ty));
            let mut local = header(ty, dims, &order, "LOCAL").into_bytes();
            local.extend_from_slice(&bytes);
            let p = write(dir.path(), &name("raw.mha"), &local);
            check_placed(&open_checked(&p).unwrap(), ty, dims, &want);

            let extra = format!("{order}CompressedData = True\nCompressedDataSize = 1\n");
            let mut packed = header(ty, dims, &extra, "LOCAL").into_bytes();
            packed.extend_from_slice(&zlib(&bytes));
            let p = write(dir.path(), &name("zlib.mha"), &packed);
            check_placed(&open_checked(&p).unwrap(), ty, dims, &want);

            let data = name("data.raw");
            let mut skipped = vec![9u8; 7];
            skipped.extend_from_slice(&bytes);
            write(dir.path(), &data, &skipped);
            for skip in ["HeaderSize = 7\n", "HeaderSize = -1\n"] {
                let text = header(ty, dims, &format!("{order}{skip}"), &data);
                let p = write(dir.path(), &name("h.MHD"), text.as_bytes());
                check_placed(&open_checked(&p).unwrap(), ty, dims, &want);
            }
        }
    }
}

/// The MNI template written as a MetaImage reads as its NIfTI does, and
/// its streamed store equals the in-memory one.
#[test]
fn metaimage_mni_equals_its_nifti() {
    let nifti = open_volume(Path::new(MNI), None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "NDims = 3\nDimSize = {} {} {}\nElementType = {}\nElementSpacing = {} {} {}\n\
         Offset = {} {} {}\nCompressedData = True\nElementDataFile = LOCAL\n",
        nifti.dims[0],
        nifti.dims[1],
        nifti.dims[2],
        met_type(nifti.sample_type),
        nifti.spacing[0],
        nifti.spacing[1],
        nifti.spacing[2],
        nifti.origin[0],
        nifti.origin[1],
        nifti.origin[2],
    );
    let mut file = text.into_bytes();
    file.extend_from_slice(&zlib(&encode(nifti.sample_type, false, &nifti.data)));
    let p = write(dir.path(), "mni.mha", &file);
    let v = open_checked(&p).unwrap();
    assert_eq!(
        (v.dims, v.sample_type, v.spacing, v.origin),
        (nifti.dims, nifti.sample_type, nifti.spacing, nifti.origin)
    );
    assert!(v.data == nifti.data);

    // A small crop, streamed into a store.
    let dims = [24, 20, 9];
    let crop: Vec<f32> = (0..dims[2])
        .flat_map(|z| (0..dims[1]).map(move |y| (z, y)))
        .flat_map(|(z, y)| {
            let row = ((80 + z) * nifti.dims[1] + 100 + y) * nifti.dims[0] + 80;
            nifti.data[row..row + dims[0]].to_vec()
        })
        .collect();
    let mut file = header(nifti.sample_type, dims, "", "LOCAL").into_bytes();
    file.extend_from_slice(&encode(nifti.sample_type, false, &crop));
    let p = write(dir.path(), "crop.mha", &file);
    let v = open_checked(&p).unwrap();
    let options = tetralod::store::StoreOptions::default();
    let mut slices = tetralod::store::streaming::FileSlices::open(&p)
        .unwrap()
        .unwrap();
    assert!(in_memory_store(&v, options) == streamed_store(&mut slices, options));
}

/// Sizes, compression, data files and samples that are wrong are refused,
/// naming the file that holds the problem.
#[test]
fn metaimage_refusals_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let ty = SampleType::U16;
    let dims = [4, 3, 2];
    let bytes = encode(ty, false, &values(ty, 24));
    let mha = |name: &str, extra: &str, data: &[u8]| {
        let mut f = header(ty, dims, extra, "LOCAL").into_bytes();
        f.extend_from_slice(data);
        write(dir.path(), name, &f)
    };
    let p = mha("short.mha", "", &bytes[..47]);
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "short.mha",
        &["truncated", "48"],
    );
    let p = mha("long.mha", "", &[&bytes[..], &[0]].concat());
    assert_format_error(open_checked(&p).unwrap_err(), "long.mha", &["too long"]);
    let packed = zlib(&bytes);
    let p = mha(
        "cut.mha",
        "CompressedData = True\n",
        &packed[..packed.len() - 10],
    );
    let e = open_checked(&p).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("decompress") || m.contains("truncated"), "{m}");
    assert_format_error(e, "cut.mha", &[]);
    let p = mha(
        "more.mha",
        "CompressedData = True\n",
        &zlib(&[&bytes[..], &[1, 2]].concat()),
    );
    assert_format_error(open_checked(&p).unwrap_err(), "more.mha", &["too long"]);
    let p = mha("junk.mha", "CompressedData = True\n", &[0x55; 40]);
    assert_format_error(open_checked(&p).unwrap_err(), "junk.mha", &["decompress"]);

    let mut nan = encode(SampleType::F32, false, &[1.0; 24]);
    nan[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
    let mut f = header(SampleType::F32, dims, "", "LOCAL").into_bytes();
    f.extend_from_slice(&nan);
    let p = write(dir.path(), "nan.mha", &f);
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "nan.mha",
        &["non-finite", "index 2"],
    );

    // Detached data: missing, elsewhere (read only when asked), too short
    // for its HeaderSize.
    let p = write(
        dir.path(),
        "gone.mhd",
        header(ty, dims, "", "gone.raw").as_bytes(),
    );
    let e = open_checked(&p).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("gone.raw"),
        "{e}"
    );
    let elsewhere = tempfile::tempdir().unwrap();
    let data = write(elsewhere.path(), "far.raw", &bytes);
    let text = header(ty, dims, "", &data.display().to_string());
    let p = write(dir.path(), "far.mhd", text.as_bytes());
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "far.mhd",
        &["--data-anywhere"],
    );
    let anywhere = ArraySelection {
        data_anywhere: true,
        ..Default::default()
    };
    let limit = tetralod::store::streaming::DEFAULT_MEMORY_LIMIT;
    let v = open_both_ways(&p, &anywhere, limit, true).unwrap();
    assert!(v.data == values(ty, 24));
    write(dir.path(), "small.raw", &bytes[..10]);
    let text = header(ty, dims, "HeaderSize = 20\n", "small.raw");
    let p = write(dir.path(), "small.mhd", text.as_bytes());
    assert_format_error(open_checked(&p).unwrap_err(), "small.raw", &["HeaderSize"]);

    // A header field refused (the parser's own tests cover each one).
    let mut f = header(ty, dims, "", "LOCAL")
        .replace("MET_USHORT", "MET_LONG")
        .into_bytes();
    f.extend_from_slice(&bytes);
    let p = write(dir.path(), "int64.mha", &f);
    assert_format_error(open_checked(&p).unwrap_err(), "int64.mha", &["ElementType"]);
}

/// `MET_CHAR` reads as i16 exactly, `MET_INT`, `MET_UINT`, `MET_LONG_LONG`,
/// `MET_ULONG_LONG` and `MET_DOUBLE` as the nearest f32, in either byte
/// order, raw and compressed, whole and streamed, with a note saying so;
/// sizes are the file's own; a double beyond f32's range is refused.
#[test]
fn metaimage_converted_types() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [3, 4, 5];
    let n = 60;
    let names = [
        ("i8", "MET_CHAR"),
        ("i32", "MET_INT"),
        ("u32", "MET_UINT"),
        ("i64", "MET_LONG_LONG"),
        ("u64", "MET_ULONG_LONG"),
        ("f64", "MET_DOUBLE"),
    ];
    for t in file_types(n) {
        let Some(&(_, met)) = names.iter().find(|m| m.0 == t.key) else {
            continue;
        };
        for big in [false, true] {
            let bytes = t.samples(big);
            let head = |extra: &str| {
                header(SampleType::U8, dims, extra, "LOCAL")
                    .replace("MET_UCHAR", met)
                    .into_bytes()
            };
            let order = format!("ElementByteOrderMSB = {big}\n");
            for compressed in [false, true] {
                let extra = format!("{order}CompressedData = {compressed}\n");
                let mut f = head(&extra);
                f.extend_from_slice(&if compressed {
                    zlib(&bytes)
                } else {
                    bytes.clone()
                });
                let p = write(dir.path(), &format!("{met}_{big}_{compressed}.mha"), &f);
                let v = open_checked(&p).unwrap();
                check_placed(&v, t.volume, dims, &t.want());
                let note = v.conversion.unwrap_or_default();
                assert!(note.contains(met), "{met}: {note:?}");
            }
            if !big {
                // Truncated and too long, in the file's bytes.
                let extra = "CompressedData = True\n";
                let mut f = head(extra);
                f.extend_from_slice(&zlib(&bytes[..bytes.len() - 1]));
                let p = write(dir.path(), &format!("{met}_cut.mha"), &f);
                let want_bytes = bytes.len().to_string();
                assert_format_error(
                    open_checked(&p).unwrap_err(),
                    "cut.mha",
                    &["truncated: 1 bytes missing", met, &want_bytes],
                );
                let mut f = head(extra);
                f.extend_from_slice(&zlib(&[&bytes[..], &[0]].concat()));
                let p = write(dir.path(), &format!("{met}_more.mha"), &f);
                assert_format_error(
                    open_checked(&p).unwrap_err(),
                    "more.mha",
                    &["too long", met],
                );
            }
        }
    }
    let mut huge: Vec<u8> = (0..n).flat_map(|_| 1.0f64.to_le_bytes()).collect();
    huge[8 * 7..8 * 8].copy_from_slice(&1e300f64.to_le_bytes());
    let mut f = header(SampleType::U8, dims, "", "LOCAL")
        .replace("MET_UCHAR", "MET_DOUBLE")
        .into_bytes();
    f.extend_from_slice(&huge);
    let p = write(dir.path(), "huge.mha", &f);
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "huge.mha",
        &["non-finite", "index 7"],
    );
}
