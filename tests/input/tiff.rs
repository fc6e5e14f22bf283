//! TIFF stacks: multi-page files (also BigTIFF) and folders of slices, read
//! whole and slice by slice; every fixture is written here with the `tiff`
//! crate's encoder and checked against the samples it came from.

use super::*;
use ::tiff::encoder::colortype::{self, ColorType};
use ::tiff::encoder::{
    Compression, DeflateLevel, Predictor, Rational, TiffEncoder, TiffKind, TiffValue,
};
use ::tiff::tags::{ResolutionUnit, Tag};
use std::io::{Cursor, Seek, Write};
use tetralod::store::streaming::FileSlices;
use tetralod::store::StoreOptions;

/// How a fixture is written.
#[derive(Clone)]
struct Opts {
    compression: Compression,
    predictor: Predictor,
    big: bool,
    /// XResolution, YResolution, ResolutionUnit.
    resolution: Option<(Rational, Rational, ResolutionUnit)>,
    /// The first page's ImageDescription.
    description: Option<String>,
    rows_per_strip: Option<u32>,
}

impl Default for Opts {
    fn default() -> Self {
        Opts {
            compression: Compression::Uncompressed,
            predictor: Predictor::None,
            big: false,
            resolution: None,
            description: None,
            rows_per_strip: None,
        }
    }
}

fn pages<C, W, K>(enc: &mut TiffEncoder<W, K>, dims: [usize; 3], data: &[C::Inner], o: &Opts)
where
    C: ColorType,
    [C::Inner]: TiffValue,
    W: Write + Seek,
    K: TiffKind,
{
    let per_page = data.len() / dims[2];
    for (z, page) in data.chunks(per_page).enumerate() {
        let mut image = enc.new_image::<C>(dims[0] as u32, dims[1] as u32).unwrap();
        if let Some((x, y, unit)) = &o.resolution {
            image.x_resolution(x.clone());
            image.y_resolution(y.clone());
            image.resolution_unit(*unit);
        }
        if let (0, Some(text)) = (z, &o.description) {
            image
                .encoder()
                .write_tag(Tag::ImageDescription, text.as_str())
                .unwrap();
        }
        if let Some(rows) = o.rows_per_strip {
            image.rows_per_strip(rows).unwrap();
        }
        image.write_data(page).unwrap();
    }
}

/// A TIFF file of `dims[2]` pages of colour type `C`.
fn tiff_of<C>(dims: [usize; 3], data: &[C::Inner], o: &Opts) -> Vec<u8>
where
    C: ColorType,
    [C::Inner]: TiffValue,
{
    let mut out = Cursor::new(Vec::new());
    if o.big {
        let mut enc = TiffEncoder::new_big(&mut out)
            .unwrap()
            .with_compression(o.compression)
            .with_predictor(o.predictor);
        pages::<C, _, _>(&mut enc, dims, data, o);
    } else {
        let mut enc = TiffEncoder::new(&mut out)
            .unwrap()
            .with_compression(o.compression)
            .with_predictor(o.predictor);
        pages::<C, _, _>(&mut enc, dims, data, o);
    }
    out.into_inner()
}

/// A greyscale TIFF of the samples `data` (values of `ty`), a page a slice.
fn stack(ty: SampleType, dims: [usize; 3], data: &[f32], o: &Opts) -> Vec<u8> {
    match ty {
        SampleType::U8 => {
            let d: Vec<u8> = data.iter().map(|&v| v as u8).collect();
            tiff_of::<colortype::Gray8>(dims, &d, o)
        }
        SampleType::U16 => {
            let d: Vec<u16> = data.iter().map(|&v| v as u16).collect();
            tiff_of::<colortype::Gray16>(dims, &d, o)
        }
        SampleType::I16 => {
            let d: Vec<i16> = data.iter().map(|&v| v as i16).collect();
            tiff_of::<colortype::GrayI16>(dims, &d, o)
        }
        SampleType::F32 => tiff_of::<colortype::Gray32Float>(dims, data, o),
    }
}

/// Writes the slices of `data` as `slice_1.tif` … in `dir`, in an order
/// other than their names'.
fn folder(dir: &Path, ty: SampleType, dims: [usize; 3], data: &[f32], o: &Opts) {
    std::fs::create_dir_all(dir).unwrap();
    let slab = dims[0] * dims[1];
    let mut order: Vec<usize> = (0..dims[2]).collect();
    order.reverse();
    order.rotate_left(dims[2] / 3);
    for z in order {
        let page = &data[z * slab..(z + 1) * slab];
        let bytes = stack(ty, [dims[0], dims[1], 1], page, o);
        write(dir, &format!("slice_{}.tif", z + 1), &bytes);
    }
}

fn assert_volume(v: &Volume, ty: SampleType, dims: [usize; 3], data: &[f32], spacing: [f64; 3]) {
    assert_eq!(v.dims, dims);
    assert_eq!(v.sample_type, ty);
    assert_eq!(v.spacing, spacing);
    assert_eq!(v.origin, [0.0; 3]);
    assert!(v.data == data, "the samples differ");
}

#[test]
fn multi_page_tiffs_of_every_type_are_stacks() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [7, 5, 4];
    for ty in [
        SampleType::U8,
        SampleType::U16,
        SampleType::I16,
        SampleType::F32,
    ] {
        let data = values(ty, 140);
        for big in [false, true] {
            let o = Opts {
                big,
                ..Opts::default()
            };
            let name = format!("{}{}.tif", ty.name(), if big { "-big" } else { "" });
            let p = write(dir.path(), &name, &stack(ty, dims, &data, &o));
            let v = open_checked(&p).unwrap();
            assert_volume(&v, ty, dims, &data, [1.0; 3]);
        }
    }
}

#[test]
fn compressed_pages_lzw_deflate_packbits() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [9, 6, 3];
    let data = values(SampleType::U16, 162);
    for (name, compression, predictor) in [
        ("lzw.tif", Compression::Lzw, Predictor::None),
        ("lzw-pred.tiff", Compression::Lzw, Predictor::Horizontal),
        (
            "deflate.TIF",
            Compression::Deflate(DeflateLevel::Fast),
            Predictor::Horizontal,
        ),
        ("packbits.tif", Compression::Packbits, Predictor::None),
    ] {
        let o = Opts {
            compression,
            predictor,
            // Several strips a page.
            rows_per_strip: Some(4),
            ..Opts::default()
        };
        let p = write(dir.path(), name, &stack(SampleType::U16, dims, &data, &o));
        let v = open_checked(&p).unwrap();
        assert_volume(&v, SampleType::U16, dims, &data, [1.0; 3]);
    }
    // Float pages, compressed.
    let data = values(SampleType::F32, 162);
    let o = Opts {
        compression: Compression::Deflate(DeflateLevel::Balanced),
        ..Opts::default()
    };
    let p = write(
        dir.path(),
        "f.tif",
        &stack(SampleType::F32, dims, &data, &o),
    );
    assert_volume(
        &open_checked(&p).unwrap(),
        SampleType::F32,
        dims,
        &data,
        [1.0; 3],
    );
}

#[test]
fn a_folder_of_slices_is_read_in_natural_order() {
    let dir = tempfile::tempdir().unwrap();
    let stack_dir = dir.path().join("stack");
    let dims = [6, 5, 12];
    let data = values(SampleType::U8, 360);
    let o = Opts {
        compression: Compression::Lzw,
        ..Opts::default()
    };
    folder(&stack_dir, SampleType::U8, dims, &data, &o);
    // Neither a non-TIFF file nor a hidden one is a slice.
    write(&stack_dir, "notes.txt", b"scanned on Tuesday");
    write(&stack_dir, "._slice_1.tif", b"\0\x05\x16\x07 resource fork");
    std::fs::create_dir(stack_dir.join("sub.tif")).unwrap();
    let v = open_checked(&stack_dir).unwrap();
    assert_volume(&v, SampleType::U8, dims, &data, [1.0; 3]);
    let files = tetralod::input::tiff::stack_files(&stack_dir).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let want: Vec<String> = (1..=12).map(|i| format!("slice_{i}.tif")).collect();
    assert_eq!(names, want);
}

#[test]
fn resolution_tags_and_imagej_descriptions_give_the_spacing() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [4, 3, 3];
    let data = values(SampleType::U16, 36);
    // 4 and 2 pixels a centimetre: 0.25 and 0.5 cm; z as x.
    let o = Opts {
        resolution: Some((
            Rational { n: 4, d: 1 },
            Rational { n: 2, d: 1 },
            ResolutionUnit::Centimeter,
        )),
        ..Opts::default()
    };
    let p = write(
        dir.path(),
        "res.tif",
        &stack(SampleType::U16, dims, &data, &o),
    );
    assert_volume(
        &open_checked(&p).unwrap(),
        SampleType::U16,
        dims,
        &data,
        [0.25, 0.5, 0.25],
    );
    // ImageJ: 2 pixels a micron, slices 2.5 microns apart.
    let o = Opts {
        resolution: Some((
            Rational { n: 2, d: 1 },
            Rational { n: 2, d: 1 },
            ResolutionUnit::None,
        )),
        description: Some(
            "ImageJ=1.54f\nimages=3\nslices=3\nunit=micron\nspacing=2.5\nloop=false\n".into(),
        ),
        ..Opts::default()
    };
    let p = write(
        dir.path(),
        "ij.tif",
        &stack(SampleType::U16, dims, &data, &o),
    );
    let v = open_checked(&p).unwrap();
    assert_volume(&v, SampleType::U16, dims, &data, [0.5, 0.5, 2.5]);
    // A folder takes its spacing from its first slice.
    let d = dir.path().join("ij");
    folder(&d, SampleType::U16, dims, &data, &o);
    assert_volume(
        &open_checked(&d).unwrap(),
        SampleType::U16,
        dims,
        &data,
        [0.5, 0.5, 2.5],
    );
}

#[test]
fn colour_mixed_and_damaged_stacks_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // RGB.
    let rgb = tiff_of::<colortype::RGB8>([3, 2, 2], &[7u8; 36], &Opts::default());
    let p = write(d, "rgb.tif", &rgb);
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "rgb.tif",
        &["page 0", "RGB", "greyscale"],
    );
    // 32-bit unsigned samples.
    let u32s = tiff_of::<colortype::Gray32>([3, 2, 1], &[7u32; 6], &Opts::default());
    let p = write(d, "u32.tif", &u32s);
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "u32.tif",
        &["32-bit", "not supported"],
    );
    // Pages of two sizes.
    let mut out = Cursor::new(Vec::new());
    let mut enc = TiffEncoder::new(&mut out).unwrap();
    enc.write_image::<colortype::Gray8>(4, 3, &[1; 12]).unwrap();
    enc.write_image::<colortype::Gray8>(4, 3, &[2; 12]).unwrap();
    enc.write_image::<colortype::Gray8>(3, 4, &[3; 12]).unwrap();
    let p = write(d, "mixed.tif", &out.into_inner());
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "mixed.tif",
        &["page 2", "3x4", "4x3", "same size"],
    );
    // Pages of two types.
    let mut out = Cursor::new(Vec::new());
    let mut enc = TiffEncoder::new(&mut out).unwrap();
    enc.write_image::<colortype::Gray8>(4, 3, &[1; 12]).unwrap();
    enc.write_image::<colortype::Gray16>(4, 3, &[2; 12])
        .unwrap();
    let p = write(d, "types.tif", &out.into_inner());
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "types.tif",
        &["page 1", "u16", "u8", "sample type"],
    );
    // Truncated: the first page's directory, then its data, are cut off.
    let whole = stack(
        SampleType::U16,
        [8, 8, 2],
        &values(SampleType::U16, 128),
        &Opts::default(),
    );
    for (cut, needle) in [
        (whole.len() / 2, "truncated"),
        (12, "truncated"),
        (3, "not a TIFF"),
    ] {
        let p = write(d, "cut.tif", &whole[..cut]);
        assert_format_error(open_checked(&p).unwrap_err(), "cut.tif", &[needle]);
    }
    // Not a TIFF at all.
    let p = write(d, "text.tif", b"this is not an image, only a name");
    assert_format_error(open_checked(&p).unwrap_err(), "text.tif", &["not a TIFF"]);
    // Non-finite float samples.
    let mut data = values(SampleType::F32, 24);
    data[17] = f32::NAN;
    let p = write(
        d,
        "nan.tif",
        &stack(SampleType::F32, [4, 3, 2], &data, &Opts::default()),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "nan.tif",
        &["non-finite", "z 1"],
    );
}

#[test]
fn imagej_hyperstacks_and_raw_appended_stacks_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let data = values(SampleType::U8, 24);
    for (name, description, needles) in [
        (
            "channels.tif",
            "ImageJ=1.54f\nimages=2\nchannels=2\nhyperstack=true\n",
            &["hyperstack", "2 channels"][..],
        ),
        (
            "frames.tif",
            "ImageJ=1.54f\nimages=2\nframes=2\n",
            &["2 frames"][..],
        ),
        (
            "appended.tif",
            "ImageJ=1.54f\nimages=5\nslices=5\n",
            &["5 images", "2 page"][..],
        ),
    ] {
        let o = Opts {
            description: Some(description.into()),
            ..Opts::default()
        };
        let p = write(
            dir.path(),
            name,
            &stack(SampleType::U8, [4, 3, 2], &data, &o),
        );
        assert_format_error(open_checked(&p).unwrap_err(), name, needles);
    }
}

#[test]
fn bad_folders_are_refused_naming_the_folder_or_the_slice() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert_format_error(
        open_checked(&empty).unwrap_err(),
        "empty",
        &[".tif", "empty"],
    );
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    write(&other, "readme.md", b"# slices");
    assert_format_error(
        open_checked(&other).unwrap_err(),
        "other",
        &[".tif", "1 other entry", "readme.md"],
    );
    // Slices of two sizes: the odd one is named.
    let sizes = dir.path().join("sizes");
    let data = values(SampleType::U8, 12 * 3);
    folder(&sizes, SampleType::U8, [4, 3, 3], &data, &Opts::default());
    write(
        &sizes,
        "slice_2.tif",
        &stack(SampleType::U8, [3, 4, 1], &data[..12], &Opts::default()),
    );
    assert_format_error(
        open_checked(&sizes).unwrap_err(),
        "slice_2.tif",
        &["slice z = 1", "3x4", "slice_1.tif", "same size"],
    );
    // A slice of two pages.
    write(
        &sizes,
        "slice_2.tif",
        &stack(SampleType::U8, [4, 3, 2], &data[..24], &Opts::default()),
    );
    assert_format_error(
        open_checked(&sizes).unwrap_err(),
        "slice_2.tif",
        &["more than one page"],
    );
    // A slice of another type.
    let u16s: Vec<f32> = data[..12].iter().map(|v| v * 100.0).collect();
    write(
        &sizes,
        "slice_2.tif",
        &stack(SampleType::U16, [4, 3, 1], &u16s, &Opts::default()),
    );
    assert_format_error(
        open_checked(&sizes).unwrap_err(),
        "slice_2.tif",
        &["u16", "u8", "sample type"],
    );
    // A slice that is not a TIFF.
    write(&sizes, "slice_2.tif", b"II*\0garbage");
    assert_format_error(
        open_checked(&sizes).unwrap_err(),
        "slice_2.tif",
        &["slice z = 1", "truncated"],
    );
}

/// The offset of the first strip of page `page` of a TIFF.
fn strip_offset(bytes: &[u8], page: usize) -> usize {
    let mut dec = ::tiff::decoder::Decoder::new(Cursor::new(bytes)).unwrap();
    for _ in 0..page {
        dec.next_image().unwrap();
    }
    dec.get_tag_u64_vec(Tag::StripOffsets).unwrap()[0] as usize
}

#[test]
fn a_page_that_cannot_be_decoded_is_named_whole_and_streamed() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [8, 6, 4];
    let data = values(SampleType::U16, 192);
    let o = Opts {
        compression: Compression::Deflate(DeflateLevel::Fast),
        ..Opts::default()
    };
    let mut bytes = stack(SampleType::U16, dims, &data, &o);
    let at = strip_offset(&bytes, 2);
    // Not a zlib stream any more.
    bytes[at] = 0xff;
    bytes[at + 1] = 0xff;
    let p = write(dir.path(), "bad.tif", &bytes);
    assert_format_error(open_volume(&p, None).unwrap_err(), "bad.tif", &["page 2"]);
    // Streamed: the header check passes, the page fails as it is read.
    let mut s = FileSlices::open(&p).unwrap().unwrap();
    let mut slice = vec![0.0f32; 48];
    use tetralod::store::streaming::SliceSource;
    s.read_slice(&mut slice).unwrap();
    s.read_slice(&mut slice).unwrap();
    assert_format_error(
        s.read_slice(&mut slice).unwrap_err(),
        "bad.tif",
        &["page 2"],
    );
}

#[test]
fn damaged_files_give_errors_not_panics() {
    // Every prefix, and one flipped byte at many places, of a small
    // compressed stack: an error naming the file or a volume, the same whole
    // and streamed (`open_checked`).
    let dir = tempfile::tempdir().unwrap();
    let o = Opts {
        compression: Compression::Lzw,
        predictor: Predictor::Horizontal,
        rows_per_strip: Some(2),
        ..Opts::default()
    };
    let bytes = stack(SampleType::U16, [5, 4, 3], &values(SampleType::U16, 60), &o);
    for cut in 0..bytes.len() {
        let p = write(dir.path(), "cut.tif", &bytes[..cut]);
        let _ = open_checked(&p).unwrap_err();
    }
    for at in 0..bytes.len() {
        let mut flipped = bytes.clone();
        flipped[at] ^= 0xa5;
        let p = write(dir.path(), "flip.tif", &flipped);
        let _ = open_checked(&p);
    }
}

/// A little-endian TIFF written by hand: `data` at offset 8, then one
/// directory a page, each of greyscale u8 `width`×`height` pixels in one
/// LZW strip: all of `data`.
fn hand_made_tiff(width: u32, height: u32, pages: usize, data: &[u8]) -> Vec<u8> {
    let mut out = b"II*\0".to_vec();
    let first_ifd = 8 + data.len() as u32;
    out.extend_from_slice(&first_ifd.to_le_bytes());
    out.extend_from_slice(data);
    let (short, long) = (3u16, 4u16);
    let entries = [
        (256u16, long, width),
        (257, long, height),
        (258, short, 8),
        (259, short, 5),
        (262, short, 1),
        (273, long, 8),
        (277, short, 1),
        (278, long, height),
        (279, long, data.len() as u32),
    ];
    for page in 0..pages {
        out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
        for (tag, ty, value) in entries {
            out.extend_from_slice(&tag.to_le_bytes());
            out.extend_from_slice(&ty.to_le_bytes());
            out.extend_from_slice(&1u32.to_le_bytes());
            out.extend_from_slice(&value.to_le_bytes());
        }
        let next = if page + 1 < pages {
            out.len() as u32 + 4
        } else {
            0
        };
        out.extend_from_slice(&next.to_le_bytes());
    }
    out
}

#[test]
fn small_files_claiming_huge_pages_are_refused_before_decoding() {
    let dir = tempfile::tempdir().unwrap();
    // One page of 4 GiB from a strip of 100 bytes.
    let p = write(
        dir.path(),
        "huge.tif",
        &hand_made_tiff(65536, 65536, 1, &[0; 100]),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "huge.tif",
        &["page 0", "cannot hold 65536x65536"],
    );
    // Pages of 16 MiB that all point at one strip of 5000 bytes: each could
    // come from it, all of them together not.
    let p = write(
        dir.path(),
        "shared.tif",
        &hand_made_tiff(4096, 4096, 40, &[0; 5000]),
    );
    assert_format_error(
        open_checked(&p).unwrap_err(),
        "shared.tif",
        &["40 pages", "cannot come from"],
    );
}

/// The store of the streamed encoding of the TIFF file or folder `path`.
fn streamed_store(path: &Path, options: StoreOptions) -> Vec<u8> {
    let mut source = FileSlices::open(path).unwrap().expect("TIFF streams");
    super::streamed_store(&mut source, options)
}

#[test]
fn streamed_tiff_encodes_equal_in_memory_encodes() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [23, 18, 29];
    let data = values(SampleType::U16, 23 * 18 * 29);
    let o = Opts {
        compression: Compression::Lzw,
        predictor: Predictor::Horizontal,
        resolution: Some((
            Rational { n: 2, d: 1 },
            Rational { n: 4, d: 1 },
            ResolutionUnit::None,
        )),
        ..Opts::default()
    };
    let file = write(
        dir.path(),
        "s.tif",
        &stack(SampleType::U16, dims, &data, &o),
    );
    let slices = dir.path().join("slices");
    let bytes: Vec<f32> = data.iter().map(|v| (*v as u32 % 256) as f32).collect();
    folder(&slices, SampleType::U8, dims, &bytes, &Opts::default());
    for path in [file, slices] {
        let volume = open_volume(&path, None).unwrap();
        for options in [StoreOptions::default(), StoreOptions::raw()] {
            assert!(
                super::in_memory_store(&volume, options) == streamed_store(&path, options),
                "{}, {options:?}: the streamed store differs",
                path.display()
            );
        }
    }
}

/// A TIFF written by hand, little- or big-endian: `dims[2]` pages of u16
/// pixels in LZW tiles of `tile` pixels (edge tiles padded with the edge
/// pixels), the horizontal predictor applied or not; each page's tiles,
/// then their offsets and byte counts, then its directory.
fn hand_made_tiled_tiff(
    dims: [usize; 3],
    tile: [usize; 2],
    data: &[u16],
    horizontal: bool,
    big: bool,
) -> Vec<u8> {
    use ::tiff::encoder::compression::{CompressionAlgorithm, Lzw};
    let u16b = |v: u16| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let u32b = |v: u32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let mut out = if big { b"MM\0*" } else { b"II*\0" }.to_vec();
    out.extend_from_slice(&[0; 4]);
    // Where the offset of the next directory goes.
    let mut link = 4;
    let [nx, ny, nz] = dims;
    let [tw, th] = tile;
    for z in 0..nz {
        let (mut offsets, mut counts) = (Vec::new(), Vec::new());
        for ty in 0..ny.div_ceil(th) {
            for tx in 0..nx.div_ceil(tw) {
                let mut bytes = Vec::new();
                for y in 0..th {
                    let mut prev = 0u16;
                    for x in 0..tw {
                        let (gx, gy) = ((tx * tw + x).min(nx - 1), (ty * th + y).min(ny - 1));
                        let v = data[(z * ny + gy) * nx + gx];
                        bytes.extend_from_slice(&u16b(if horizontal {
                            v.wrapping_sub(prev)
                        } else {
                            v
                        }));
                        prev = v;
                    }
                }
                offsets.push(out.len() as u32);
                counts.push(Lzw.write_to(&mut out, &bytes).unwrap() as u32);
            }
        }
        assert!(offsets.len() > 1, "one tile: its offset would be inline");
        if out.len() % 2 == 1 {
            out.push(0);
        }
        let arrays = out.len() as u32;
        for v in offsets.iter().chain(&counts) {
            out.extend_from_slice(&u32b(*v));
        }
        let n = offsets.len() as u32;
        let ifd = out.len() as u32;
        out[link..link + 4].copy_from_slice(&u32b(ifd));
        let (short, long) = (3u16, 4u16);
        let entries = [
            (256u16, long, 1, nx as u32),
            (257, long, 1, ny as u32),
            (258, short, 1, 16),
            (259, short, 1, 5),
            (262, short, 1, 1),
            (277, short, 1, 1),
            (317, short, 1, if horizontal { 2 } else { 1 }),
            (322, long, 1, tw as u32),
            (323, long, 1, th as u32),
            (324, long, n, arrays),
            (325, long, n, arrays + 4 * n),
            (339, short, 1, 1),
        ];
        out.extend_from_slice(&u16b(entries.len() as u16));
        for (tag, ty, count, value) in entries {
            out.extend_from_slice(&u16b(tag));
            out.extend_from_slice(&u16b(ty));
            out.extend_from_slice(&u32b(count));
            if ty == short {
                out.extend_from_slice(&u16b(value as u16));
                out.extend_from_slice(&[0, 0]);
            } else {
                out.extend_from_slice(&u32b(value));
            }
        }
        link = out.len();
        out.extend_from_slice(&[0; 4]);
    }
    out
}

#[test]
fn lzw_tiles_are_read_whatever_their_size_predictor_and_byte_order() {
    let dir = tempfile::tempdir().unwrap();
    let mut refused_by_the_tiff_crate = 0;
    for (dims, tile) in [
        ([37, 40, 5], [16, 16]),
        ([48, 32, 3], [16, 16]),
        ([50, 33, 3], [32, 16]),
        ([21, 47, 4], [16, 32]),
    ] {
        let [nx, ny, _] = dims;
        // Smooth, with a little noise: long and short LZW strings.
        let data: Vec<u16> = (0..dims.iter().product::<usize>())
            .map(|i| {
                let (x, y, z) = (i % nx, i / nx % ny, i / (nx * ny));
                let s = ((x + y + z) as f32 * 0.2).sin() * 0.45 + 0.5;
                (s * 65535.0) as u16 ^ ((i.wrapping_mul(2654435761) >> 7) & 3) as u16
            })
            .collect();
        let want: Vec<f32> = data.iter().map(|&v| v as f32).collect();
        for horizontal in [false, true] {
            for big in [false, true] {
                let case = format!("{dims:?}, tiles {tile:?}, predictor {horizontal}, big {big}");
                let bytes = hand_made_tiled_tiff(dims, tile, &data, horizontal, big);
                let p = write(dir.path(), "tiles.tif", &bytes);
                let v = open_checked(&p).unwrap_or_else(|e| panic!("{case}: {e}"));
                assert_volume(&v, SampleType::U16, dims, &want, [1.0; 3]);
                let mut dec = ::tiff::decoder::Decoder::new(Cursor::new(&bytes)).unwrap();
                let mut whole = dec.read_image().is_ok();
                while whole && dec.more_images() {
                    whole = dec.next_image().is_ok() && dec.read_image().is_ok();
                }
                refused_by_the_tiff_crate += usize::from(!whole);
            }
        }
    }
    // The case this reader decodes LZW for: if the tiff crate reads them
    // all, its own LZW reader may be used again.
    assert!(
        refused_by_the_tiff_crate > 0,
        "the tiff crate's read_image reads every one of these LZW tiles"
    );
}
