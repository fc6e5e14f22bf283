//! VTK XML image data (`.vti`): files written here byte by byte as
//! `vtkXMLImageDataWriter` writes them (ASCII, inline base64, appended raw
//! and base64; uncompressed, zlib and LZ4 blocks; both header widths and
//! byte orders), read whole and slice by slice against the samples
//! written; the MNI template as an image equal to its NIfTI, its streamed
//! store equal to the in-memory one; refusals naming the file.

use super::{
    assert_format_error, file_types, in_memory_store, open_checked, streamed_store, write, zlib,
    MNI,
};
use std::path::Path;
use tetralod::input::open_volume;
use tetralod::{SampleType, Volume};

/// How the array's data are written.
#[derive(Clone, Copy, Debug)]
enum Layout {
    Ascii,
    Binary,
    AppendedRaw,
    AppendedBase64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Compression {
    None,
    Zlib,
    Lz4,
}

/// How one file is written.
#[derive(Clone, Copy, Debug)]
struct Options {
    layout: Layout,
    compression: Compression,
    wide: bool,
    big: bool,
    /// Uncompressed bytes a compressed block holds (the last fewer).
    block: usize,
}

const PLAIN: Options = Options {
    layout: Layout::AppendedRaw,
    compression: Compression::None,
    wide: false,
    big: false,
    block: 32768,
};

fn base64(bytes: &[u8]) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= c.len() {
                out.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// An LZ4 block of literals only (valid LZ4: the last sequence of a block
/// is literals).
fn lz4(bytes: &[u8]) -> Vec<u8> {
    let n = bytes.len();
    let mut out = vec![if n >= 15 { 0xf0 } else { (n as u8) << 4 }];
    if n >= 15 {
        let mut rest = n - 15;
        while rest >= 255 {
            out.push(255);
            rest -= 255;
        }
        out.push(rest as u8);
    }
    out.extend_from_slice(bytes);
    out
}

/// A size word of the data headers.
fn word(v: usize, o: &Options) -> Vec<u8> {
    let v = v as u64;
    match (o.wide, o.big) {
        (true, false) => v.to_le_bytes().to_vec(),
        (true, true) => v.to_be_bytes().to_vec(),
        (false, false) => (v as u32).to_le_bytes().to_vec(),
        (false, true) => (v as u32).to_be_bytes().to_vec(),
    }
}

/// The data block of `samples` as VTK frames it: its header and data,
/// each base64-encoded on its own when `o` says base64 and compressed
/// (VTK encodes an uncompressed block's header with its data).
fn block(samples: &[u8], o: &Options) -> Vec<u8> {
    let text = matches!(o.layout, Layout::Binary | Layout::AppendedBase64);
    let (header, data) = match o.compression {
        Compression::None => (word(samples.len(), o), samples.to_vec()),
        c => {
            let blocks: Vec<Vec<u8>> = samples
                .chunks(o.block)
                .map(|b| {
                    if c == Compression::Zlib {
                        zlib(b)
                    } else {
                        lz4(b)
                    }
                })
                .collect();
            let last = samples.len() % o.block;
            let mut h = word(blocks.len(), o);
            h.extend(word(o.block, o));
            h.extend(word(last, o));
            for b in &blocks {
                h.extend(word(b.len(), o));
            }
            (h, blocks.concat())
        }
    };
    match (text, o.compression) {
        (false, _) => [header, data].concat(),
        (true, Compression::None) => base64(&[header, data].concat()).into_bytes(),
        (true, _) => (base64(&header) + &base64(&data)).into_bytes(),
    }
}

/// A `.vti` file of the array `samples` (of VTK type `ty`, in the file's
/// byte order; `ascii` its text) on the extent starting at `start`, with a
/// second point array before it and cell data after.
fn vti(
    ty: &str,
    dims: [usize; 3],
    start: [i64; 3],
    samples: &[u8],
    ascii: &str,
    o: &Options,
) -> Vec<u8> {
    let extent: Vec<String> = (0..3)
        .flat_map(|i| [start[i], start[i] + dims[i] as i64 - 1])
        .map(|v| v.to_string())
        .collect();
    let extent = extent.join(" ");
    let order = if o.big { "BigEndian" } else { "LittleEndian" };
    let header = if o.wide { "UInt64" } else { "UInt32" };
    let compressor = match o.compression {
        Compression::None => "",
        Compression::Zlib => " compressor=\"vtkZLibDataCompressor\"",
        Compression::Lz4 => " compressor=\"vtkLZ4DataCompressor\"",
    };
    let data = block(samples, o);
    let (format, inline, appended) = match o.layout {
        Layout::Ascii => (
            "format=\"ascii\"".to_string(),
            ascii.as_bytes().to_vec(),
            None,
        ),
        Layout::Binary => ("format=\"binary\"".into(), data, None),
        Layout::AppendedRaw | Layout::AppendedBase64 => {
            // The other array (at offset 0) first, then this one.
            let other = block(&[7u8; 16], o);
            let offset = other.len();
            (
                format!("format=\"appended\" offset=\"{offset}\""),
                Vec::new(),
                Some([other, data].concat()),
            )
        }
    };
    let mut f = format!(
        "<?xml version=\"1.0\"?>\n<!-- written by the tests -->\n\
         <VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"{order}\" header_type=\"{header}\"{compressor}>\n\
         <ImageData WholeExtent=\"{extent}\" Origin=\"-1.5 2 30\" Spacing=\"0.5 0.75 2\" Direction=\"1 0 0 0 1 0 0 0 1\">\n\
         <Piece Extent=\"{extent}\">\n<PointData Scalars=\"values\">\n\
         <DataArray type=\"Float32\" Name=\"other\" format=\"binary\">{}</DataArray>\n\
         <DataArray type=\"{ty}\" Name=\"values\" {format} RangeMin=\"0\">\n",
        base64(&[0u8; 12])
    )
    .into_bytes();
    f.extend_from_slice(&inline);
    f.extend_from_slice(
        b"\n</DataArray>\n</PointData>\n<CellData>\n<DataArray type=\"Float64\" Name=\"c\" format=\"ascii\">1</DataArray>\n</CellData>\n</Piece>\n</ImageData>\n",
    );
    if let Some(bytes) = appended {
        let encoding = if matches!(o.layout, Layout::AppendedRaw) {
            "raw"
        } else {
            "base64"
        };
        f.extend_from_slice(format!("<AppendedData encoding=\"{encoding}\">\n   _").as_bytes());
        f.extend_from_slice(&bytes);
        f.extend_from_slice(b"\n</AppendedData>\n");
    }
    f.extend_from_slice(b"</VTKFile>\n");
    f
}

fn check(v: &Volume, ty: SampleType, dims: [usize; 3], start: [i64; 3], want: &[f32]) {
    assert_eq!((v.dims, v.sample_type), (dims, ty));
    assert_eq!(v.spacing, [0.5, 0.75, 2.0]);
    let origin = [
        -1.5 + 0.5 * start[0] as f64,
        2.0 + 0.75 * start[1] as f64,
        30.0 + 2.0 * start[2] as f64,
    ];
    assert_eq!(v.origin, origin);
    assert!(v.data == want, "{ty:?}: the samples differ");
}

/// Every type in every layout, compression, header width and byte order
/// (compressed blocks of 64 bytes, so that an array spans several and the
/// last is short) gives the samples written, whole and slice by slice.
#[test]
fn vti_every_type_layout_and_compression() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [5, 4, 3];
    let start = [2, -1, 0];
    let layouts = [
        Layout::Ascii,
        Layout::Binary,
        Layout::AppendedRaw,
        Layout::AppendedBase64,
    ];
    let compressions = [Compression::None, Compression::Zlib, Compression::Lz4];
    let mut k = 0;
    for t in file_types(60).into_iter().filter(|t| t.key != "f16") {
        let ty = match t.key {
            "u8" => "UInt8",
            "i8" => "Int8",
            "i16" => "Int16",
            "u16" => "UInt16",
            "f32" => "Float32",
            "i32" => "Int32",
            "u32" => "UInt32",
            "i64" => "Int64",
            "u64" => "UInt64",
            _ => "Float64",
        };
        let ascii: Vec<String> = t.values.iter().map(|v| v.to_string()).collect();
        let ascii = ascii.join(" ");
        for layout in layouts {
            for compression in compressions {
                for (wide, big) in [(false, false), (true, true), (true, false)] {
                    let plain = compression == Compression::None && !wide;
                    if matches!(layout, Layout::Ascii) && !plain {
                        continue;
                    }
                    let o = Options {
                        layout,
                        compression,
                        wide,
                        big,
                        block: 64,
                    };
                    let f = vti(ty, dims, start, &t.samples(big), &ascii, &o);
                    let p = write(dir.path(), &format!("{ty}_{k}.vti"), &f);
                    k += 1;
                    let v = open_checked(&p).unwrap_or_else(|e| panic!("{ty} {o:?}: {e}"));
                    check(&v, t.volume, dims, start, &t.want());
                    assert_eq!(v.conversion.is_some(), t.converted(), "{ty}");
                }
            }
        }
    }
}

/// The MNI template as an image of appended zlib blocks reads as its
/// NIfTI does, and a crop of it streamed into a store gives the in-memory
/// store.
#[test]
fn vti_mni_equals_its_nifti() {
    let nifti = open_volume(Path::new(MNI), None).unwrap();
    let bytes: Vec<u8> = nifti.data.iter().map(|&v| v as u8).collect();
    let dir = tempfile::tempdir().unwrap();
    let o = Options {
        compression: Compression::Zlib,
        ..PLAIN
    };
    let p = write(
        dir.path(),
        "mni.vti",
        &vti("UInt8", nifti.dims, [0; 3], &bytes, "", &o),
    );
    let v = open_checked(&p).unwrap();
    assert_eq!((v.dims, v.sample_type), (nifti.dims, SampleType::U8));
    assert!(v.data == nifti.data);

    let dims = [24, 20, 9];
    let crop: Vec<u8> = (0..dims[2])
        .flat_map(|z| (0..dims[1]).map(move |y| (z, y)))
        .flat_map(|(z, y)| {
            let row = ((80 + z) * nifti.dims[1] + 100 + y) * nifti.dims[0] + 80;
            bytes[row..row + dims[0]].to_vec()
        })
        .collect();
    let o = Options {
        compression: Compression::Lz4,
        block: 1000,
        ..PLAIN
    };
    let p = write(
        dir.path(),
        "crop.vti",
        &vti("UInt8", dims, [0; 3], &crop, "", &o),
    );
    let mut slices = tetralod::store::streaming::FileSlices::open(&p)
        .unwrap()
        .unwrap();
    let options = tetralod::store::StoreOptions::default();
    let streamed = streamed_store(&mut slices, options);
    assert!(streamed == in_memory_store(&open_volume(&p, None).unwrap(), options));
}

/// Files and sizes that are wrong are refused, naming the file.
#[test]
fn vti_refusals_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [4, 3, 2];
    let samples: Vec<u8> = (0..24u16).flat_map(|v| v.to_le_bytes()).collect();
    let file = |name: &str, bytes: Vec<u8>| write(dir.path(), name, &bytes);
    let bytes = |o: &Options| vti("UInt16", dims, [0; 3], &samples, "", o);
    // (As text only where the samples and headers are ASCII bytes.)
    let good = |o: &Options| String::from_utf8(bytes(o)).unwrap();
    let refused = |name: &str, text: String, needles: &[&str]| {
        let p = file(name, text.into_bytes());
        assert_format_error(open_checked(&p).unwrap_err(), name, needles);
    };
    let binary = Options {
        layout: Layout::Binary,
        ..PLAIN
    };
    let zlib_binary = Options {
        compression: Compression::Zlib,
        ..binary
    };
    refused(
        "poly.vti",
        good(&binary).replace("type=\"ImageData\"", "type=\"PolyData\""),
        &["PolyData", "ImageData"],
    );
    refused(
        "lzma.vti",
        good(&zlib_binary).replace("vtkZLibDataCompressor", "vtkLZMADataCompressor"),
        &["vtkLZMADataCompressor"],
    );
    refused(
        "vectors.vti",
        good(&binary).replace(
            "Name=\"values\"",
            "Name=\"values\" NumberOfComponents=\"3\"",
        ),
        &["3", "components"],
    );
    refused(
        "cells.vti",
        good(&binary)
            .replace(
                "<PointData Scalars=\"values\">",
                "<PointData>\n</PointData><PointData2>",
            )
            .replace("</PointData>\n<CellData>", "</PointData2>\n<CellData>"),
        &["no point data array"],
    );
    refused(
        "int128.vti",
        good(&binary).replace("type=\"UInt16\"", "type=\"Int128\""),
        &["Int128", "unsupported"],
    );
    refused(
        "pieces.vti",
        good(&binary).replace(
            "<Piece Extent=\"0 3 0 2 0 1\">",
            "<Piece Extent=\"0 3 0 2 0 0\">",
        ),
        &["several pieces"],
    );
    refused(
        "extent.vti",
        good(&binary).replace("WholeExtent=\"0 3 0 2 0 1\"", "WholeExtent=\"0 3 2 0 0 1\""),
        &["WholeExtent"],
    );
    refused(
        "spacing.vti",
        good(&binary).replace("Spacing=\"0.5 0.75 2\"", "Spacing=\"0.5 0 2\""),
        &["Spacing", "positive"],
    );
    refused(
        "notxml.vti",
        "<html><body>no</body></html>".into(),
        &["not a VTK XML file"],
    );
    refused(
        "broken.vti",
        good(&binary).replace("byte_order=\"LittleEndian\"", "byte_order=LittleEndian"),
        &["malformed XML"],
    );
    refused(
        "unclosed.vti",
        good(&PLAIN).replace("</PointData>", "</PointDat>"),
        &["malformed XML"],
    );
    // Sizes: a size header that disagrees, a file cut inside the data,
    // broken blocks.
    let cut = |mut f: Vec<u8>, by: usize| {
        let end = b"\n</AppendedData>";
        let at = f.windows(end.len()).position(|w| w == end).unwrap();
        f.truncate(at - by);
        f
    };
    let p = file("short.vti", cut(bytes(&PLAIN), 1));
    assert_format_error(open_checked(&p).unwrap_err(), "short.vti", &["truncated"]);
    let zlib_appended = Options {
        compression: Compression::Zlib,
        ..PLAIN
    };
    let p = file("shortz.vti", cut(bytes(&zlib_appended), 3));
    assert_format_error(open_checked(&p).unwrap_err(), "shortz.vti", &["truncated"]);
    let mut damaged = bytes(&zlib_appended);
    let at = damaged.windows(2).rposition(|w| w == [0x78, 0x01]).unwrap();
    damaged[at] = 0x12;
    let p = file("damaged.vti", damaged);
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "damaged.vti",
        &["compressed block 0"],
    );
    let other = [word(46, &PLAIN), samples.clone()].concat();
    let p = file(
        "size.vti",
        good(&binary)
            .replace(
                &base64(&[word(48, &PLAIN), samples.clone()].concat()),
                &base64(&other),
            )
            .into_bytes(),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "size.vti",
        &["size header", "46"],
    );
    refused(
        "base64.vti",
        good(&binary).replace("MAAAA", "MA$AA"),
        &["not base64"],
    );
    let mut nan: Vec<u8> = (0..24).flat_map(|_| 1.0f32.to_le_bytes()).collect();
    nan[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
    let p = file("nan.vti", vti("Float32", dims, [0; 3], &nan, "", &PLAIN));
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "nan.vti",
        &["non-finite", "index 2"],
    );
    let ascii = Options {
        layout: Layout::Ascii,
        ..PLAIN
    };
    let numbers = |k: usize| (0..k).map(|i| i.to_string()).collect::<Vec<_>>().join(" ");
    let p = file(
        "few.vti",
        vti("UInt16", dims, [0; 3], &samples, &numbers(23), &ascii),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "few.vti",
        &["truncated", "23 of the 24"],
    );
    let p = file(
        "many.vti",
        vti("UInt16", dims, [0; 3], &samples, &numbers(25), &ascii),
    );
    assert_format_error(open_checked(&p).unwrap_err(), "many.vti", &["too long"]);
}

/// A `.pvti` header of the image of extent `whole` in `pieces` (extent,
/// source).
fn pvti(whole: [i64; 6], pieces: &[([i64; 6], String)]) -> String {
    let e = |x: &[i64; 6]| x.map(|v| v.to_string()).join(" ");
    let mut f = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PImageData\" version=\"0.1\">\n\
         <PImageData WholeExtent=\"{}\" GhostLevel=\"1\" Origin=\"-1.5 2 30\" Spacing=\"0.5 0.75 2\">\n\
         <PPointData Scalars=\"values\"><PDataArray type=\"UInt16\" Name=\"values\"/></PPointData>\n",
        e(&whole)
    );
    for (extent, source) in pieces {
        f += &format!("<Piece Extent=\"{}\" Source=\"{source}\"/>\n", e(extent));
    }
    f + "</PImageData>\n</VTKFile>\n"
}

/// The image of extent `whole` cut into overlapping pieces (ghost points
/// one sample deep, along every axis), each written as its own `.vti` in a
/// layout and compression of its own: read whole and slice by slice, the
/// `.pvti` gives the image.
#[test]
fn pvti_pieces_make_the_image() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("parts")).unwrap();
    let whole = [2i64, 10, -1, 5, 0, 4];
    let dims = [9usize, 7, 5];
    let value = |x: i64, y: i64, z: i64| ((x * 7 + y * 131 + z * 1009) % 65536) as u16;
    let want: Vec<f32> = (0..5)
        .flat_map(|z| (-1..6).flat_map(move |y| (2..11).map(move |x| value(x, y, z) as f32)))
        .collect();
    let splits = |lo: i64, hi: i64, at: i64| [[lo, at + 1], [at, hi]];
    let options = [
        PLAIN,
        Options {
            compression: Compression::Zlib,
            block: 16,
            ..PLAIN
        },
        Options {
            layout: Layout::Binary,
            compression: Compression::Lz4,
            ..PLAIN
        },
        Options {
            layout: Layout::AppendedBase64,
            ..PLAIN
        },
    ];
    let mut pieces = Vec::new();
    for (k, ((xs, ys), zs)) in splits(2, 10, 5)
        .into_iter()
        .flat_map(|x| splits(-1, 5, 2).into_iter().map(move |y| (x, y)))
        .flat_map(|xy| splits(0, 4, 2).into_iter().map(move |z| (xy, z)))
        .enumerate()
    {
        let extent = [xs[0], xs[1], ys[0], ys[1], zs[0], zs[1]];
        let pd = [xs[1] - xs[0] + 1, ys[1] - ys[0] + 1, zs[1] - zs[0] + 1].map(|n| n as usize);
        let samples: Vec<u8> = (zs[0]..=zs[1])
            .flat_map(|z| {
                (ys[0]..=ys[1]).flat_map(move |y| (xs[0]..=xs[1]).map(move |x| (x, y, z)))
            })
            .flat_map(|(x, y, z)| value(x, y, z).to_le_bytes())
            .collect();
        let start = [xs[0], ys[0], zs[0]];
        let f = vti(
            "UInt16",
            pd,
            start,
            &samples,
            "",
            &options[k % options.len()],
        );
        let source = format!("parts/p{k}.vti");
        write(dir.path(), &source, &f);
        pieces.push((extent, source));
    }
    let p = write(dir.path(), "image.pvti", pvti(whole, &pieces).as_bytes());
    let v = open_checked(&p).unwrap();
    check(&v, SampleType::U16, dims, [2, -1, 0], &want);

    // Refusals: a point no piece covers, pieces that disagree, a piece
    // beyond the image, outside the folder, or missing.
    let refused = |name: &str, list: &[([i64; 6], String)], needles: &[&str]| {
        let p = write(dir.path(), name, pvti(whole, list).as_bytes());
        assert_format_error(open_checked(&p).unwrap_err(), name, needles);
    };
    refused(
        "gap.pvti",
        &pieces[1..],
        &["no piece covers x = 2 of the row y = -1, z = 0"],
    );
    let mut beyond = pieces.clone();
    beyond[0].0[0] = 1;
    refused("beyond.pvti", &beyond, &["reaches beyond"]);
    let mut shifted = pieces.clone();
    shifted[0].0[1] += 1;
    refused("shifted.pvti", &shifted, &["p0.vti holds"]);
    let other: Vec<u8> = vec![0; 5 * 5 * 4 * 4];
    write(
        dir.path(),
        "parts/f.vti",
        &vti("Float32", [5, 5, 4], [2, -1, 0], &other, "", &PLAIN),
    );
    let mut mixed = pieces.clone();
    mixed[0].1 = "parts/f.vti".into();
    mixed[0].0 = [2, 6, -1, 3, 0, 3];
    refused(
        "mixed.pvti",
        &mixed,
        &["the pieces' samples differ", "u16", "f32"],
    );
    // A header in parts/ naming a piece one folder up.
    let mut outside = pieces.clone();
    outside[0].1 = "../elsewhere.vti".into();
    write(
        dir.path(),
        "elsewhere.vti",
        &vti("UInt16", [5, 5, 4], [2, -1, 0], &[0; 200], "", &PLAIN),
    );
    let p = write(
        dir.path(),
        "parts/outside.pvti",
        pvti(whole, &outside).as_bytes(),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "outside.pvti",
        &["outside the header's folder", "--data-anywhere"],
    );
    let mut missing = pieces.clone();
    missing[3].1 = "parts/none.vti".into();
    let p = write(dir.path(), "missing.pvti", pvti(whole, &missing).as_bytes());
    assert!(matches!(
        open_volume(&p, None).unwrap_err(),
        tetralod::Error::Io { .. }
    ));
    let ascii = Options {
        layout: Layout::Ascii,
        ..PLAIN
    };
    write(
        dir.path(),
        "parts/a.vti",
        &vti("UInt16", [5, 5, 4], [2, -1, 0], &[], "0", &ascii),
    );
    let mut text = pieces.clone();
    text[0] = ([2, 6, -1, 3, 0, 3], "parts/a.vti".into());
    let p = write(dir.path(), "text.pvti", pvti(whole, &text).as_bytes());
    assert_format_error(
        open_volume(&p, None).unwrap_err(),
        "a.vti",
        &["ASCII piece"],
    );
}
