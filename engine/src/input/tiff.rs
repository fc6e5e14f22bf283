//! TIFF stacks (cargo feature `tiff`): the pages of one multi-page TIFF or
//! BigTIFF file, or the single-page TIFF files of a folder, are the z slices
//! of a volume.
//!
//! - [`read_tiff`] reads a `.tif`/`.tiff` file or a folder whole into a
//!   [`Volume`]: every page's header is checked before any pixel is decoded.
//! - [`stack_files`] lists a folder's slices: its `.tif`/`.tiff` files
//!   (case-insensitive; hidden `.name` files skipped), in natural order
//!   (`slice_2` before `slice_10`).
//! - The streamed encoder reads the same stacks one page at a time
//!   (`open_sample_stream`: the checks of [`read_tiff`] first, then each page
//!   decoded into the little-endian bytes of its sample type on demand).
//!
//! Pages must be greyscale, one sample a pixel: 8- or 16-bit unsigned,
//! 16-bit signed (SampleFormat 2) or 32-bit float, uncompressed, LZW,
//! Deflate or PackBits, in strips or tiles. RGB, palette, extra samples,
//! other depths and compressions, pages of mixed sizes or types, a folder
//! file of several pages, and data past the end of the file are refused
//! naming the file and the page (or slice). WhiteIsZero pages are read
//! inverted, as viewers show them.
//!
//! Spacing, from the first page's tags: x = 1/XResolution, y = 1/YResolution
//! (else x), z = the `spacing=` of an ImageJ ImageDescription (else x: voxels
//! are cubic unless the file says otherwise); 1 without any of them. The
//! values are in the file's unit (ResolutionUnit inch or centimetre, or
//! ImageJ's `unit=`), which a volume does not keep, so nothing is converted
//! (as NIfTI's `xyzt_units`). The origin is 0. ImageJ hyperstacks of several
//! channels or frames are refused (their pages are not all z slices), and so
//! are ImageJ stacks saved as one page followed by raw data (`images=` more
//! than the pages found).

use super::{is_tiff_name, natural_cmp, voxel_count, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use ::tiff::decoder::{ifd::Value, Decoder, DecodingResult, DecodingSampleType, Limits};
use ::tiff::tags::{CompressionMethod, SampleFormat, Tag};
use ::tiff::{ColorType, TiffError, TiffFormatError};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

type TiffDecoder = Decoder<BufReader<File>>;

/// The most a compressed page may expand: well above what LZW (about
/// 2700:1 at best), Deflate (1032:1) and PackBits (64:1) reach, so that a
/// small file claiming a huge page is refused before its buffer is
/// allocated.
const MAX_EXPANSION: u64 = 4096;

/// Reads a multi-page TIFF (or BigTIFF) file, or a folder of single-page
/// TIFF files, as a volume (see the module documentation).
pub fn read_tiff(path: &Path) -> Result<Volume> {
    let stack = Stack::scan(path)?;
    let dims = stack.dims;
    let n = voxel_count(path, dims)?;
    let mut data = vec![0.0f32; n];
    let mut pages = Pages::new(&stack);
    for slice in data.chunks_mut(dims[0] * dims[1]) {
        pages.next_page()?;
        pages.samples_into(slice);
    }
    super::volume_from_samples(path, dims, stack.ty, data, stack.spacing, [0.0; 3])
}

/// The `.tif`/`.tiff` files of the folder `dir`, in slice order: natural
/// order of their names (runs of digits compare as numbers), hidden names
/// (starting with `.`, such as macOS `._slice.tif` files) skipped. Fails
/// when there is none.
pub fn stack_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = Vec::new();
    let mut others = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        if !name.starts_with('.') && is_tiff_name(&path) && path.is_file() {
            files.push((name, path));
        } else {
            others.push(name);
        }
    }
    if files.is_empty() {
        others.sort();
        let found = match others.first() {
            None => "it is empty".to_string(),
            Some(first) => format!(
                "it holds {} other {}, such as {}",
                others.len(),
                if others.len() == 1 {
                    "entry"
                } else {
                    "entries"
                },
                super::quoted(first)
            ),
        };
        return Err(Error::format(
            dir,
            format!("a folder read as a TIFF stack must hold .tif or .tiff files; {found}"),
        ));
    }
    files.sort_by(|a, b| natural_cmp(&a.0, &b.0));
    Ok(files.into_iter().map(|(_, p)| p).collect())
}

/// Where a page is, for messages: its file, its index there, its slice.
#[derive(Clone, Copy)]
struct Place<'a> {
    file: &'a Path,
    page: usize,
    z: usize,
    folder: bool,
}

impl Place<'_> {
    fn name(&self) -> String {
        if self.folder {
            format!("slice z = {} of the folder", self.z)
        } else {
            format!("page {}", self.page)
        }
    }

    fn error(&self, problem: impl std::fmt::Display) -> Error {
        Error::format(self.file, format!("{}: {problem}", self.name()))
    }

    /// An error of the TIFF decoder at this page: a file that ends early is
    /// truncated, undecodable data a format error, a failing read an I/O
    /// error.
    fn tiff_error(&self, e: TiffError) -> Error {
        match e {
            TiffError::IoError(e) => match e.kind() {
                std::io::ErrorKind::UnexpectedEof => {
                    self.error("truncated: the file ends inside the page's data or tags")
                }
                std::io::ErrorKind::InvalidData | std::io::ErrorKind::InvalidInput => {
                    self.error(format!("the data cannot be decoded: {e}"))
                }
                _ => Error::io(self.file, e),
            },
            TiffError::LimitsExceeded => {
                self.error("too large for the decoder (a tag or a strip exceeds its limits)")
            }
            other => self.error(other),
        }
    }
}

/// What a page holds, as every page of a stack must.
#[derive(Clone, Copy, PartialEq, Eq)]
struct PageShape {
    width: usize,
    height: usize,
    ty: SampleType,
}

impl PageShape {
    /// Checks the current page of `dec` and returns its shape: greyscale, a
    /// supported sample type and compression, its data inside the file
    /// (of `file_len` bytes), and not claiming more pixels than its data
    /// can expand to.
    fn read(dec: &mut TiffDecoder, at: &Place, file_len: u64) -> Result<PageShape> {
        let (w, h) = dec.dimensions().map_err(|e| at.tiff_error(e))?;
        let colour = dec.colortype().map_err(|e| at.tiff_error(e))?;
        let bits = match colour {
            ColorType::Gray(bits) => bits,
            other => {
                return Err(at.error(format!(
                    "{}; only greyscale pages (one sample a pixel) are read",
                    colour_name(other)
                )))
            }
        };
        let layout = dec.image_buffer_layout().map_err(|e| at.tiff_error(e))?;
        let ty = match (layout.sample_type, bits) {
            (Some(DecodingSampleType::U8), 8) => SampleType::U8,
            (Some(DecodingSampleType::U16), 16) => SampleType::U16,
            (Some(DecodingSampleType::I16), 16) => SampleType::I16,
            (Some(DecodingSampleType::F32), 32) => SampleType::F32,
            _ => {
                let format = match layout.sample_format {
                    SampleFormat::Uint => "unsigned integer",
                    SampleFormat::Int => "signed integer",
                    SampleFormat::IEEEFP => "float",
                    _ => "untyped",
                };
                return Err(at.error(format!(
                    "{bits}-bit {format} samples are not supported; supported are 8- and 16-bit \
                     unsigned, 16-bit signed and 32-bit float"
                )));
            }
        };
        let code = dec
            .find_tag_unsigned::<u16>(Tag::Compression)
            .map_err(|e| at.tiff_error(e))?
            .unwrap_or(1);
        let compressed = match CompressionMethod::from_u16(code) {
            Some(CompressionMethod::None) => false,
            Some(
                CompressionMethod::LZW
                | CompressionMethod::Deflate
                | CompressionMethod::OldDeflate
                | CompressionMethod::PackBits,
            ) => true,
            other => {
                let name = other.map_or("unknown".to_string(), |m| format!("{m:?}"));
                return Err(at.error(format!(
                    "compression {code} ({name}) is not supported; supported are none, LZW, \
                     Deflate and PackBits"
                )));
            }
        };
        let shape = PageShape {
            width: w as usize,
            height: h as usize,
            ty,
        };
        let stored = stored_bytes(dec, at, file_len)?;
        let needed = (w as u64 * h as u64).saturating_mul(ty.bytes() as u64);
        let can_hold = stored.saturating_mul(if compressed { MAX_EXPANSION } else { 1 });
        if can_hold < needed {
            return Err(at.error(format!(
                "its {} data bytes cannot hold {w}x{h} samples of {} ({needed} bytes)",
                stored,
                ty.name()
            )));
        }
        Ok(shape)
    }

    /// Fails unless `self` (the page at `at`) is `first` (the first page,
    /// named `first_name`).
    fn check_same(&self, first: &PageShape, at: &Place, first_name: &str) -> Result<()> {
        if (self.width, self.height) != (first.width, first.height) {
            return Err(at.error(format!(
                "is {}x{} pixels but {first_name} is {}x{}: every slice of a stack must have \
                 the same size",
                self.width, self.height, first.width, first.height
            )));
        }
        if self.ty != first.ty {
            return Err(at.error(format!(
                "holds {} samples but {first_name} holds {}: every slice of a stack must have \
                 the same sample type",
                self.ty.name(),
                first.ty.name()
            )));
        }
        Ok(())
    }
}

fn colour_name(c: ColorType) -> String {
    match c {
        ColorType::RGB(_) => "RGB colour".into(),
        ColorType::RGBA(_) => "RGB colour with alpha".into(),
        ColorType::Palette(_) => "palette (indexed) colour".into(),
        ColorType::GrayA(_) => "grey with alpha".into(),
        ColorType::CMYK(_) | ColorType::CMYKA(_) => "CMYK colour".into(),
        ColorType::YCbCr(_) => "YCbCr colour".into(),
        ColorType::Lab(_) => "CIE L*a*b* colour".into(),
        ColorType::Multiband { num_samples, .. } => format!("{num_samples} samples a pixel"),
        other => format!("{other:?}"),
    }
}

/// The offset and byte-count tags of a page's tiles or strips, and what
/// a chunk is called in messages.
fn chunk_tags(tiled: bool) -> (Tag, Tag, &'static str) {
    if tiled {
        (Tag::TileOffsets, Tag::TileByteCounts, "tile")
    } else {
        (Tag::StripOffsets, Tag::StripByteCounts, "strip")
    }
}

/// The offsets and byte counts of a page's tiles or strips, both required.
fn chunk_table(dec: &mut TiffDecoder, at: &Place, tiled: bool) -> Result<(Vec<u64>, Vec<u64>)> {
    let (offsets_tag, counts_tag, _) = chunk_tags(tiled);
    let mut list = |tag: Tag| -> Result<Vec<u64>> {
        dec.find_tag_unsigned_vec::<u64>(tag)
            .map_err(|e| at.tiff_error(e))?
            .ok_or_else(|| at.error(format!("the required tag {tag:?} is missing")))
    };
    Ok((list(offsets_tag)?, list(counts_tag)?))
}

/// The bytes of the current page's strips or tiles, checked to lie inside
/// the file.
fn stored_bytes(dec: &mut TiffDecoder, at: &Place, file_len: u64) -> Result<u64> {
    let tiled = dec
        .find_tag(Tag::TileOffsets)
        .map_err(|e| at.tiff_error(e))?
        .is_some();
    let (offsets_tag, counts_tag, _) = chunk_tags(tiled);
    let (offsets, counts) = chunk_table(dec, at, tiled)?;
    if offsets.len() != counts.len() {
        return Err(at.error(format!(
            "{} {offsets_tag:?} but {} {counts_tag:?}",
            offsets.len(),
            counts.len()
        )));
    }
    let mut stored = 0u64;
    for (&offset, &count) in offsets.iter().zip(&counts) {
        let end = offset.saturating_add(count);
        if end > file_len {
            return Err(at.error(format!(
                "truncated: its data reach byte {end}, past the end of the file ({file_len} bytes)"
            )));
        }
        stored = stored.saturating_add(count);
    }
    Ok(stored)
}

/// Opens the file of the first page `at` for decoding, with the limits for
/// pages of `page_bytes` bytes where given (the decoder's defaults refuse
/// pages over 256 MiB).
fn open_decoder(at: &Place, page_bytes: Option<usize>) -> Result<(TiffDecoder, u64)> {
    let file = at.file;
    let f = crate::regular_file::open(file)?;
    let len = f.metadata().map_err(|e| Error::io(file, e))?.len();
    let dec = Decoder::new(BufReader::with_capacity(1 << 16, f)).map_err(|e| match e {
        TiffError::FormatError(
            TiffFormatError::TiffSignatureNotFound | TiffFormatError::TiffSignatureInvalid,
        ) => Error::format(file, "not a TIFF file (no TIFF or BigTIFF signature)"),
        TiffError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof && len < 8 => {
            Error::format(file, format!("not a TIFF file: {len} bytes, too short"))
        }
        other => at.tiff_error(other),
    })?;
    let dec = match page_bytes {
        Some(bytes) => {
            let mut limits = Limits::default();
            limits.decoding_buffer_size = limits.decoding_buffer_size.max(bytes);
            limits.intermediate_buffer_size =
                limits.intermediate_buffer_size.max(bytes.saturating_mul(2));
            dec.with_limits(limits)
        }
        None => dec,
    };
    Ok((dec, len))
}

/// The calibration and layout of an ImageJ ImageDescription.
#[derive(Default)]
struct ImageJ {
    images: Option<usize>,
    channels: Option<usize>,
    frames: Option<usize>,
    spacing: Option<f64>,
}

impl ImageJ {
    /// The ImageJ description of the current page, if it has one.
    fn read(dec: &mut TiffDecoder) -> Option<ImageJ> {
        let Ok(Some(Value::Ascii(text))) = dec.find_tag(Tag::ImageDescription) else {
            return None;
        };
        if !text.starts_with("ImageJ=") {
            return None;
        }
        let mut ij = ImageJ::default();
        for line in text.lines() {
            let Some((key, value)) = line.split_once('=') else {
                continue;
            };
            let value = value.trim();
            match key.trim() {
                "images" => ij.images = value.parse().ok(),
                "channels" => ij.channels = value.parse().ok(),
                "frames" => ij.frames = value.parse().ok(),
                "spacing" => {
                    ij.spacing = value
                        .parse::<f64>()
                        .ok()
                        .map(f64::abs)
                        .filter(|s| s.is_finite() && *s > 0.0)
                }
                _ => {}
            }
        }
        Some(ij)
    }

    /// Fails for a hyperstack of several channels or frames.
    fn check_single_channel(&self, file: &Path) -> Result<()> {
        for (what, n) in [("channels", self.channels), ("frames", self.frames)] {
            if let Some(n) = n.filter(|&n| n > 1) {
                return Err(Error::format(
                    file,
                    format!(
                        "an ImageJ hyperstack of {n} {what}: its pages are not all z slices; \
                         save one channel and one frame as a stack"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// One over a resolution tag of the current page, if it is a positive
/// finite number.
fn pixel_size(dec: &mut TiffDecoder, tag: Tag) -> Option<f64> {
    let resolution = match dec.find_tag(tag).ok()?? {
        Value::Rational(n, d) if d > 0 => n as f64 / d as f64,
        Value::Float(v) => v as f64,
        Value::Double(v) => v,
        Value::Short(v) => v as f64,
        Value::Unsigned(v) => v as f64,
        _ => return None,
    };
    let size = 1.0 / resolution;
    (resolution > 0.0 && size.is_finite() && size > 0.0).then_some(size)
}

/// The spacing the first page's tags give (see the module documentation).
fn spacing(dec: &mut TiffDecoder, imagej: Option<&ImageJ>) -> [f64; 3] {
    let x = pixel_size(dec, Tag::XResolution);
    let y = pixel_size(dec, Tag::YResolution);
    let sx = x.unwrap_or(1.0);
    let sy = y.unwrap_or(sx);
    let sz = imagej.and_then(|ij| ij.spacing).unwrap_or(sx);
    [sx, sy, sz]
}

/// A stack whose every page header has been checked.
struct Stack {
    /// The files, in slice order (one for a multi-page file).
    files: Vec<PathBuf>,
    folder: bool,
    dims: [usize; 3],
    ty: SampleType,
    spacing: [f64; 3],
}

impl Stack {
    /// Checks every page of the file or folder at `path`.
    fn scan(path: &Path) -> Result<Stack> {
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        let stack = if meta.is_dir() {
            Self::scan_folder(path)?
        } else {
            Self::scan_file(path)?
        };
        voxel_count(path, stack.dims)?;
        Ok(stack)
    }

    fn scan_file(path: &Path) -> Result<Stack> {
        let first_place = Place {
            file: path,
            page: 0,
            z: 0,
            folder: false,
        };
        let (mut dec, len) = open_decoder(&first_place, None)?;
        let first = PageShape::read(&mut dec, &first_place, len)?;
        let imagej = ImageJ::read(&mut dec);
        if let Some(ij) = &imagej {
            ij.check_single_channel(path)?;
        }
        let spacing = spacing(&mut dec, imagej.as_ref());
        let page_bytes = (first.width as u64 * first.height as u64) * first.ty.bytes() as u64;
        let mut pages = 1;
        while dec.more_images() {
            let at = Place {
                page: pages,
                z: pages,
                ..first_place
            };
            if pages >= 1 << 30 {
                return Err(at.error("too many pages: at most 2^30 slices are supported"));
            }
            dec.next_image().map_err(|e| at.tiff_error(e))?;
            PageShape::read(&mut dec, &at, len)?.check_same(&first, &at, "page 0")?;
            pages += 1;
        }
        // Pages may share their data: all of them together must fit too.
        let needed = page_bytes.saturating_mul(pages as u64);
        if needed > len.saturating_mul(MAX_EXPANSION) {
            return Err(Error::format(
                path,
                format!(
                    "{pages} pages of {page_bytes} bytes ({needed} bytes) cannot come from a \
                     file of {len} bytes"
                ),
            ));
        }
        if let Some(images) = imagej.as_ref().and_then(|ij| ij.images) {
            if images > pages {
                return Err(Error::format(
                    path,
                    format!(
                        "its ImageJ description says {images} images but the file has {pages} \
                         page(s): ImageJ saves stacks over 4 GiB as raw data after one page, \
                         which is not read; save the stack as an image sequence (a folder) instead"
                    ),
                ));
            }
        }
        Ok(Stack {
            files: vec![path.to_path_buf()],
            folder: false,
            dims: [first.width, first.height, pages],
            ty: first.ty,
            spacing,
        })
    }

    fn scan_folder(dir: &Path) -> Result<Stack> {
        let files = stack_files(dir)?;
        let mut first = None;
        let mut spacing_found = [1.0; 3];
        for (z, file) in files.iter().enumerate() {
            let at = Place {
                file,
                page: 0,
                z,
                folder: true,
            };
            let (mut dec, len) = open_decoder(&at, None)?;
            let shape = PageShape::read(&mut dec, &at, len)?;
            match &first {
                None => {
                    let imagej = ImageJ::read(&mut dec);
                    spacing_found = spacing(&mut dec, imagej.as_ref());
                    first = Some(shape);
                }
                Some(first) => {
                    let first_name = format!("{} (z = 0)", super::quoted(&file_name(&files[0])));
                    shape.check_same(first, &at, &first_name)?;
                }
            }
            if dec.more_images() {
                return Err(at.error(
                    "the file has more than one page; each file of a folder must be one slice",
                ));
            }
        }
        let Some(first) = first else {
            return Err(Error::format(dir, "holds no TIFF files"));
        };
        Ok(Stack {
            dims: [first.width, first.height, files.len()],
            files,
            folder: true,
            ty: first.ty,
            spacing: spacing_found,
        })
    }
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}

/// The Compression tag's code for LZW.
const LZW: u16 = 5;

/// Decodes the current page, LZW-compressed, a strip or tile at a time into
/// `page` (one greyscale sample a pixel of `ty`, checked before). The tiff
/// crate's own LZW reader (0.11 with weezl 0.1) refuses some valid tiles,
/// which it reads a row at a time, as streams without an end code
/// (`UnexpectedEof`); here each chunk is decoded whole into one buffer of
/// its size. Horizontal and floating-point predictors, both byte orders and
/// WhiteIsZero are applied as by the tiff crate.
fn read_lzw_page(
    dec: &mut TiffDecoder,
    at: &Place,
    ty: SampleType,
    page: &mut DecodingResult,
) -> Result<()> {
    use ::tiff::decoder::ChunkType;
    use ::tiff::tags::ByteOrder;
    let (w, h) = dec.dimensions().map_err(|e| at.tiff_error(e))?;
    let (w, h) = (w as usize, h as usize);
    let mut tag = |tag: Tag| {
        dec.find_tag_unsigned::<u32>(tag)
            .map_err(|e| at.tiff_error(e))
    };
    let predictor = tag(Tag::Predictor)?.unwrap_or(1);
    let white_is_zero = tag(Tag::PhotometricInterpretation)? == Some(0);
    let tiled = matches!(dec.get_chunk_type(), ChunkType::Tile);
    let (_, _, kind) = chunk_tags(tiled);
    let (offsets, counts) = chunk_table(dec, at, tiled)?;
    let (cw, ch) = dec.chunk_dimensions();
    let (cw, ch) = (cw as usize, (ch as usize).min(h).max(1));
    let (across, down) = (w.div_ceil(cw.max(1)), h.div_ceil(ch));
    if cw == 0 || offsets.len() != across * down || counts.len() != offsets.len() {
        return Err(at.error(format!(
            "{} {kind}s of {cw}x{ch} pixels for a page of {w}x{h}",
            offsets.len()
        )));
    }
    let bytes = ty.bytes();
    if predictor == 3 && ty != SampleType::F32 {
        return Err(at.error("the floating-point predictor on integer samples"));
    }
    if !matches!(predictor, 1..=3) {
        return Err(at.error(format!(
            "predictor {predictor} is not supported; supported are none, horizontal and \
             floating point"
        )));
    }
    let big = dec.byte_order() == ByteOrder::BigEndian;
    let mut file = File::open(at.file).map_err(|e| Error::io(at.file, e))?;
    let mut bits = vec![0u32; w * h];
    let mut compressed = Vec::new();
    let mut chunk = Vec::new();
    let mut row_bits = vec![0u32; cw];
    for (i, (&offset, &count)) in offsets.iter().zip(&counts).enumerate() {
        let (x0, y0) = ((i % across) * cw, (i / across) * ch);
        let (cols, rows) = (cw.min(w - x0), ch.min(h - y0));
        compressed.resize(count as usize, 0);
        use std::io::{Seek, SeekFrom};
        file.seek(SeekFrom::Start(offset))
            .and_then(|_| file.read_exact(&mut compressed))
            .map_err(|e| Error::io(at.file, e))?;
        chunk.clear();
        chunk.resize(cw * rows * bytes, 0);
        let mut lzw = weezl::decode::Configuration::with_tiff_size_switch(weezl::BitOrder::Msb, 8)
            .with_yield_on_full_buffer(true)
            .build();
        let (mut input, mut filled) = (&compressed[..], 0);
        while filled < chunk.len() {
            let r = lzw.decode_bytes(input, &mut chunk[filled..]);
            input = &input[r.consumed_in..];
            filled += r.consumed_out;
            match r.status {
                Ok(weezl::LzwStatus::Ok) if r.consumed_in + r.consumed_out > 0 => {}
                Ok(_) => break,
                Err(e) => return Err(at.error(format!("LZW {kind} {i}: {e}"))),
            }
        }
        if filled < chunk.len() {
            return Err(at.error(format!(
                "LZW {kind} {i} holds {filled} bytes of the {} of its {cols}x{rows} pixels",
                chunk.len()
            )));
        }
        for (r, row) in chunk.chunks_mut(cw * bytes).enumerate() {
            if predictor == 3 {
                for k in 1..row.len() {
                    row[k] = row[k].wrapping_add(row[k - 1]);
                }
                for (x, v) in row_bits.iter_mut().enumerate() {
                    *v =
                        u32::from_be_bytes([row[x], row[cw + x], row[2 * cw + x], row[3 * cw + x]]);
                }
            } else {
                for (v, s) in row_bits.iter_mut().zip(row.chunks_exact(bytes)) {
                    *v = match (bytes, big) {
                        (1, _) => s[0] as u32,
                        (2, false) => u16::from_le_bytes([s[0], s[1]]) as u32,
                        (2, true) => u16::from_be_bytes([s[0], s[1]]) as u32,
                        (_, false) => u32::from_le_bytes([s[0], s[1], s[2], s[3]]),
                        (_, true) => u32::from_be_bytes([s[0], s[1], s[2], s[3]]),
                    };
                }
                if predictor == 2 {
                    let mask = if bytes == 4 {
                        u32::MAX
                    } else {
                        (1u32 << (8 * bytes)) - 1
                    };
                    for x in 1..cw {
                        row_bits[x] = row_bits[x].wrapping_add(row_bits[x - 1]) & mask;
                    }
                }
            }
            let start = (y0 + r) * w + x0;
            bits[start..start + cols].copy_from_slice(&row_bits[..cols]);
        }
    }
    let invert = |v: u32, max: u32| if white_is_zero { max - v } else { v };
    *page = match ty {
        SampleType::U8 => DecodingResult::U8(bits.iter().map(|&v| invert(v, 255) as u8).collect()),
        SampleType::U16 => {
            DecodingResult::U16(bits.iter().map(|&v| invert(v, 65535) as u16).collect())
        }
        SampleType::I16 if white_is_zero => {
            return Err(at.error("WhiteIsZero signed samples are not supported"))
        }
        SampleType::I16 => DecodingResult::I16(bits.iter().map(|&v| v as u16 as i16).collect()),
        SampleType::F32 => DecodingResult::F32(
            bits.iter()
                .map(|&v| {
                    let f = f32::from_bits(v);
                    if white_is_zero {
                        1.0 - f
                    } else {
                        f
                    }
                })
                .collect(),
        ),
    };
    Ok(())
}

/// The pages of a checked stack, decoded one at a time.
struct Pages {
    files: Vec<PathBuf>,
    folder: bool,
    dims: [usize; 3],
    ty: SampleType,
    /// The decoder of the file of the page read last.
    decoder: Option<TiffDecoder>,
    /// The slice to decode next.
    z: usize,
    page: DecodingResult,
}

impl Pages {
    fn new(stack: &Stack) -> Pages {
        Pages {
            files: stack.files.clone(),
            folder: stack.folder,
            dims: stack.dims,
            ty: stack.ty,
            decoder: None,
            z: 0,
            page: DecodingResult::U8(Vec::new()),
        }
    }

    /// Decodes the next page into `self.page`.
    fn next_page(&mut self) -> Result<()> {
        let z = self.z;
        let (file, page) = if self.folder {
            (&self.files[z], 0)
        } else {
            (&self.files[0], z)
        };
        let at = Place {
            file,
            page,
            z,
            folder: self.folder,
        };
        let bytes = self.dims[0] * self.dims[1] * self.ty.bytes();
        let dec = match &mut self.decoder {
            Some(dec) if !self.folder => {
                dec.next_image().map_err(|e| at.tiff_error(e))?;
                dec
            }
            slot => slot.insert(open_decoder(&at, Some(bytes))?.0),
        };
        // The file may have changed since it was checked.
        let (w, h) = dec.dimensions().map_err(|e| at.tiff_error(e))?;
        if [w as usize, h as usize] != [self.dims[0], self.dims[1]] {
            return Err(at.error("the page changed size since the stack was checked"));
        }
        let compression = dec
            .find_tag_unsigned::<u16>(Tag::Compression)
            .map_err(|e| at.tiff_error(e))?;
        if compression == Some(LZW) {
            read_lzw_page(dec, &at, self.ty, &mut self.page)?;
        } else {
            dec.read_image_to_buffer(&mut self.page)
                .map_err(|e| at.tiff_error(e))?;
        }
        let (got, ty) = match &self.page {
            DecodingResult::U8(v) => (v.len(), SampleType::U8),
            DecodingResult::U16(v) => (v.len(), SampleType::U16),
            DecodingResult::I16(v) => (v.len(), SampleType::I16),
            DecodingResult::F32(v) => (v.len(), SampleType::F32),
            _ => (0, SampleType::F32),
        };
        let want = self.dims[0] * self.dims[1];
        if ty != self.ty || got != want {
            return Err(at.error(format!(
                "decoded {got} samples of {}, expected {want} of {}",
                ty.name(),
                self.ty.name()
            )));
        }
        self.z += 1;
        Ok(())
    }

    /// The page decoded last, as f32 samples (`out` holds one slice).
    fn samples_into(&self, out: &mut [f32]) {
        match &self.page {
            DecodingResult::U8(v) => out.iter_mut().zip(v).for_each(|(o, &s)| *o = s as f32),
            DecodingResult::U16(v) => out.iter_mut().zip(v).for_each(|(o, &s)| *o = s as f32),
            DecodingResult::I16(v) => out.iter_mut().zip(v).for_each(|(o, &s)| *o = s as f32),
            DecodingResult::F32(v) => out.copy_from_slice(v),
            _ => {}
        }
    }

    /// The page decoded last, as little-endian bytes of its type.
    fn bytes_into(&self, out: &mut Vec<u8>) {
        out.clear();
        match &self.page {
            DecodingResult::U8(v) => out.extend_from_slice(v),
            DecodingResult::U16(v) => out.extend(v.iter().flat_map(|s| s.to_le_bytes())),
            DecodingResult::I16(v) => out.extend(v.iter().flat_map(|s| s.to_le_bytes())),
            DecodingResult::F32(v) => out.extend(v.iter().flat_map(|s| s.to_le_bytes())),
            _ => {}
        }
    }
}

/// The samples of a stack as a byte stream, one page decoded at a time.
/// A page that cannot be decoded ends the stream with an [`Error`] naming
/// its file and page, carried in the `io::Error`.
struct PageReader {
    pages: Pages,
    bytes: Vec<u8>,
    at: usize,
}

impl Read for PageReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.at == self.bytes.len() {
            if self.pages.z == self.pages.dims[2] {
                return Ok(0);
            }
            self.pages.next_page().map_err(std::io::Error::other)?;
            self.pages.bytes_into(&mut self.bytes);
            self.at = 0;
        }
        let n = buf.len().min(self.bytes.len() - self.at);
        buf[..n].copy_from_slice(&self.bytes[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

/// Opens a TIFF file or folder for reading slice by slice: every page
/// header is checked here, the pixels are decoded as the stream is read.
pub(crate) fn open_sample_stream(path: &Path) -> Result<SampleStream> {
    let stack = Stack::scan(path)?;
    let pages = Pages::new(&stack);
    Ok(SampleStream {
        dims: stack.dims,
        disk_type: stack.ty,
        volume_type: stack.ty,
        conversion: None,
        big_endian: false,
        spacing: stack.spacing,
        origin: [0.0; 3],
        scale: None,
        data_path: path.to_path_buf(),
        reader: Box::new(PageReader {
            pages,
            bytes: Vec::new(),
            at: 0,
        }),
        compressed: false,
        what: "TIFF pixel data".into(),
    })
}
