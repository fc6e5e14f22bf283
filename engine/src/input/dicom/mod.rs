//! DICOM series (cargo feature `dicom`): the single-frame images of one
//! series, one file each, are the z slices of a volume.
//!
//! - Accepted: a folder of DICOM files (the 128-byte preamble and `DICM`,
//!   whatever their names; `DICOMDIR`, hidden `.name` files and files
//!   without the magic are skipped), or one DICOM file (`.dcm`, or any name
//!   with the magic), which stands for its series in its folder.
//! - Several series in a folder: `ArraySelection::series` (the CLI's
//!   `--series UID`) chooses one; without it the refusal lists each series'
//!   UID, slice count and description. Files without pixel data or image
//!   size (reports, presentation states) are not images and are left out.
//! - Transfer syntaxes: Implicit VR Little Endian, Explicit VR Little and
//!   Big Endian, Deflated Explicit VR Little Endian (inflated as read, at
//!   most `limits::MAX_HEADER_BYTES` before the pixel data), and the
//!   lossless encapsulated ones: RLE Lossless (decoded here) and JPEG
//!   Lossless, process 14, any selection value (by the `jpeg-decoder`
//!   crate; restart intervals and point transforms are refused). A frame
//!   may span several fragments. The other compressed ones (lossy JPEG,
//!   JPEG-LS, JPEG 2000, HTJ2K, JPEG XL, MPEG) are refused naming the UID
//!   and its name. Damaged compressed data (truncated, segments or frames
//!   of the wrong size or count) are refused naming the file.
//! - Pixels: one sample a pixel (MONOCHROME1 or MONOCHROME2; MONOCHROME1
//!   values are kept as stored, not inverted: the rescaled values are the
//!   modality's, whatever the display polarity), 8 or 16 bits allocated,
//!   BitsStored of them (HighBit = BitsStored − 1), unsigned or two's
//!   complement, single-frame.
//! - Values: RescaleSlope and RescaleIntercept are applied (Hounsfield
//!   units for CT). The sample type is an integer type when every slice's
//!   slope is 1 and intercept an integer: of the types u8, u16, i16 that are
//!   at least as wide as the bits allocated, the first that holds the range
//!   BitsStored and PixelRepresentation allow after the intercept, else the
//!   first that holds the values actually found (unsigned 16-bit data with
//!   intercept −1024 are i16 when no value passes 32767 + 1024); f32
//!   otherwise.
//! - Slices: ordered by their ImagePositionPatient along the slice normal
//!   (the cross product of the ImageOrientationPatient row and column
//!   directions), InstanceNumber breaking ties; voxel order x = columns,
//!   y = rows, z = that order (no reorientation, as the other readers).
//!   Spacing x, y = PixelSpacing's column and row spacing (1 without it),
//!   z = the median distance between consecutive slices (a single slice:
//!   SliceThickness, else the x spacing). Every distance must be within
//!   `max(1% of the spacing, 0.01 mm)` of the median: uneven spacing, gaps
//!   (missing slices), duplicate positions, and slices shifted within their
//!   plane (gantry tilt) are refused naming the files, and so are slices of
//!   mixed sizes, orientations, pixel spacings or pixel formats. The origin
//!   is the first slice's ImagePositionPatient (the orientation itself is
//!   not kept: a volume has no direction matrix).
//! - The streamed encoder reads a series one file at a time
//!   (`open_sample_stream`, after the checks of [`read_dicom`]).

mod jpeg;
mod parse;
mod rle;

use super::{
    has_dicom_magic as has_magic, natural_cmp, quoted, voxel_count, ArraySelection, SampleStream,
};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use parse::{Compression, Frame, Header};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Reads the DICOM series at `path` (a folder, or one of its files) that
/// `selection.series` names, or the only one, as a volume (see the module
/// documentation).
pub fn read_dicom(path: &Path, selection: &ArraySelection) -> Result<Volume> {
    let series = Series::scan(path, selection)?;
    let dims = series.dims;
    let n = voxel_count(path, dims)?;
    let mut data = vec![0.0f32; n];
    let mut bytes = Vec::new();
    for (slice, h) in data.chunks_mut(dims[0] * dims[1]).zip(&series.slices) {
        series.read_slice(h, &mut bytes, slice)?;
    }
    let ty = series.sample_type(|| Ok(min_max(&data)))?;
    super::volume_from_samples(path, dims, ty, data, series.spacing, series.origin)
}

fn min_max(data: &[f32]) -> (f64, f64) {
    data.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &v| {
        (lo.min(v as f64), hi.max(v as f64))
    })
}

/// The DICOM files of the folder `dir`, in natural order of their names.
fn dicom_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        if !name.starts_with('.')
            && !name.eq_ignore_ascii_case("DICOMDIR")
            && path.is_file()
            && has_magic(&path)
        {
            files.push((name, path));
        }
    }
    if files.is_empty() {
        return Err(Error::format(dir, "holds no DICOM files"));
    }
    files.sort_by(|a, b| natural_cmp(&a.0, &b.0));
    Ok(files.into_iter().map(|(_, p)| p).collect())
}

fn file_name(path: &Path) -> String {
    quoted(
        &path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
    )
}

/// The pixel format every slice of a series shares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Pixels {
    columns: usize,
    rows: usize,
    bits_allocated: u16,
    bits_stored: u16,
    signed: bool,
}

impl Pixels {
    /// The pixel format of `h`, checked to be one that is read.
    fn of(h: &Header) -> Result<Pixels> {
        let err = |m: String| Error::format(&h.file, m);
        let samples = h.samples_per_pixel.unwrap_or(1);
        if samples != 1 {
            return Err(err(format!(
                "{samples} samples a pixel (colour); only greyscale images are read"
            )));
        }
        match h.photometric.as_deref() {
            None | Some("MONOCHROME1" | "MONOCHROME2") => {}
            Some(other) => {
                return Err(err(format!(
                    "photometric interpretation {}; only MONOCHROME1 and MONOCHROME2 are read",
                    quoted(other)
                )))
            }
        }
        if let Some(frames) = h.frames.filter(|&n| n != 1) {
            return Err(err(format!(
                "{frames} frames: multi-frame images are not read, only series of \
                 single-frame images"
            )));
        }
        let (Some(rows), Some(columns)) = (h.rows, h.columns) else {
            return Err(err("no Rows (0028,0010) or Columns (0028,0011)".into()));
        };
        if rows == 0 || columns == 0 {
            return Err(err(format!("an image of {columns}x{rows} pixels")));
        }
        let bits_allocated = h
            .bits_allocated
            .ok_or_else(|| err("no BitsAllocated (0028,0100)".into()))?;
        if bits_allocated != 8 && bits_allocated != 16 {
            return Err(err(format!(
                "{bits_allocated} bits allocated a pixel; 8 and 16 are read"
            )));
        }
        let bits_stored = h.bits_stored.unwrap_or(bits_allocated);
        let high_bit = h.high_bit.unwrap_or(bits_stored.wrapping_sub(1));
        if bits_stored == 0 || bits_stored > bits_allocated || high_bit + 1 != bits_stored {
            return Err(err(format!(
                "BitsStored {bits_stored} with HighBit {high_bit} in {bits_allocated} bits \
                 allocated; read are BitsStored ≤ BitsAllocated and HighBit = BitsStored − 1"
            )));
        }
        let signed = match h.pixel_representation.unwrap_or(0) {
            0 => false,
            1 => true,
            other => {
                return Err(err(format!(
                    "PixelRepresentation {other} (0 or 1 are read)"
                )))
            }
        };
        let p = Pixels {
            columns: columns as usize,
            rows: rows as usize,
            bits_allocated,
            bits_stored,
            signed,
        };
        let (_, len) = h.pixels.ok_or_else(|| {
            err("no pixel data (7FE0,0010): an image without pixels, or truncated".into())
        })?;
        let need = p.bytes() as u64;
        if matches!(h.compression, Compression::Rle | Compression::JpegLossless) {
            if h.fragments.is_empty() {
                return Err(err(
                    "the encapsulated pixel data hold no fragment (only the Basic Offset \
                     Table)"
                        .into(),
                ));
            }
            let most = p.frame().max_compressed();
            if len > most {
                return Err(err(format!(
                    "{len} bytes of compressed pixel data for {columns}x{rows} pixels of \
                     {bits_allocated} bits; at most {most} are read"
                )));
            }
            return Ok(p);
        }
        // 8-bit data of an odd length are padded to an even one.
        if len != need && !(len == need + 1 && need % 2 == 1) {
            return Err(err(format!(
                "{len} bytes of pixel data, but {columns}x{rows} pixels of {bits_allocated} \
                 bits need {need}"
            )));
        }
        Ok(p)
    }

    fn bytes(&self) -> usize {
        self.frame().len()
    }

    fn frame(&self) -> Frame {
        Frame {
            columns: self.columns,
            rows: self.rows,
            bytes: self.bits_allocated as usize / 8,
        }
    }

    /// The smallest and largest stored value.
    fn range(&self) -> (f64, f64) {
        let b = self.bits_stored as i32;
        if self.signed {
            (-(2f64.powi(b - 1)), 2f64.powi(b - 1) - 1.0)
        } else {
            (0.0, 2f64.powi(b) - 1.0)
        }
    }
}

/// A series whose every file header has been checked, in slice order.
struct Series {
    slices: Vec<Header>,
    pixels: Pixels,
    dims: [usize; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
}

/// How far a slice distance may be from the median (see the module
/// documentation).
fn tolerance(spacing: f64) -> f64 {
    (0.01 * spacing).max(0.01)
}

impl Series {
    /// Reads the headers of the files of the series `path` and `selection`
    /// name, and checks them.
    fn scan(path: &Path, selection: &ArraySelection) -> Result<Series> {
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        let (dir, wanted) = if meta.is_dir() {
            (path.to_path_buf(), selection.series.clone())
        } else {
            let h = parse::read_header(path)?;
            let uid = h.series_uid.clone().unwrap_or_default();
            if let Some(chosen) = selection.series.as_ref().filter(|s| **s != uid) {
                return Err(Error::format(
                    path,
                    format!(
                        "belongs to series {} and not to the series {} chosen",
                        quoted(&uid),
                        quoted(chosen)
                    ),
                ));
            }
            let dir = match path.parent() {
                Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
                _ => PathBuf::from("."),
            };
            (dir, Some(uid))
        };
        // Group the images by series, in the order of their first file.
        let mut groups: Vec<(String, Vec<Header>)> = Vec::new();
        for file in dicom_files(&dir)? {
            let h = parse::read_header(&file)?;
            // Not an image (a report, a presentation state).
            if h.pixels.is_none() && h.rows.is_none() {
                continue;
            }
            let uid = h.series_uid.clone().unwrap_or_default();
            match groups.iter_mut().find(|(u, _)| *u == uid) {
                Some((_, g)) => g.push(h),
                None => groups.push((uid, vec![h])),
            }
        }
        let list = |groups: &[(String, Vec<Header>)]| {
            groups
                .iter()
                .map(|(uid, g)| {
                    let description = g[0]
                        .series_description
                        .as_deref()
                        .filter(|d| !d.is_empty())
                        .map_or_else(String::new, |d| format!(" {}", quoted(d)));
                    format!("{} ({} slices){description}", quoted(uid), g.len())
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        let slices = match wanted {
            Some(uid) => match groups.iter().position(|(u, _)| *u == uid) {
                Some(i) => groups.swap_remove(i).1,
                None => {
                    return Err(Error::format(
                        &dir,
                        format!(
                            "holds no images of the series {}; its series: {}",
                            quoted(&uid),
                            list(&groups)
                        ),
                    ))
                }
            },
            None if groups.len() == 1 => groups.pop().expect("one group").1,
            None if groups.is_empty() => {
                return Err(Error::format(&dir, "holds no DICOM images (pixel data)"))
            }
            None => {
                return Err(Error::format(
                    &dir,
                    format!(
                        "holds {} series; choose one with --series UID: {}",
                        groups.len(),
                        list(&groups)
                    ),
                ))
            }
        };
        Self::check(&dir, slices)
    }

    /// Orders the images of one series and checks that they form a regular
    /// grid (see the module documentation).
    fn check(dir: &Path, slices: Vec<Header>) -> Result<Series> {
        let first = &slices[0].clone();
        let pixels = Pixels::of(first)?;
        let orientation = first.orientation;
        let pixel_spacing = first.pixel_spacing;
        for h in &slices[1..] {
            let p = Pixels::of(h)?;
            let against = || format!("than {}", file_name(&first.file));
            if (p.columns, p.rows) != (pixels.columns, pixels.rows) {
                return Err(Error::format(
                    &h.file,
                    format!(
                        "is {}x{} pixels but {} is {}x{}: every slice of a series must have \
                         the same size",
                        p.columns,
                        p.rows,
                        file_name(&first.file),
                        pixels.columns,
                        pixels.rows
                    ),
                ));
            }
            if p != pixels {
                return Err(Error::format(
                    &h.file,
                    format!(
                        "has another pixel format ({} of {} bits allocated, {} signed) {}",
                        p.bits_stored,
                        p.bits_allocated,
                        if p.signed { "" } else { "un" },
                        against()
                    ),
                ));
            }
            if !close(&h.orientation, &orientation, 1e-4) {
                return Err(Error::format(
                    &h.file,
                    format!("has another ImageOrientationPatient {}", against()),
                ));
            }
            if !close(&h.pixel_spacing, &pixel_spacing, 1e-4) {
                return Err(Error::format(
                    &h.file,
                    format!("has another PixelSpacing {}", against()),
                ));
            }
        }
        for h in &slices {
            let slope = h.slope.unwrap_or(1.0);
            if slope == 0.0 {
                return Err(Error::format(&h.file, "RescaleSlope 0"));
            }
        }
        let [row_spacing, column_spacing] = pixel_spacing.unwrap_or([1.0; 2]);
        if !(row_spacing > 0.0 && column_spacing > 0.0) {
            return Err(Error::format(
                &first.file,
                format!("PixelSpacing {row_spacing}\\{column_spacing} is not positive"),
            ));
        }
        let [rx, ry, rz, cx, cy, cz] = orientation.unwrap_or([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let (r, c) = ([rx, ry, rz], [cx, cy, cz]);
        let normal = [
            r[1] * c[2] - r[2] * c[1],
            r[2] * c[0] - r[0] * c[2],
            r[0] * c[1] - r[1] * c[0],
        ];
        let norm = dot(normal, normal).sqrt();
        if !(norm > 0.5 && norm < 1.5) {
            return Err(Error::format(
                &first.file,
                "ImageOrientationPatient's row and column directions are not two \
                 perpendicular unit vectors",
            ));
        }
        let normal = normal.map(|v| v / norm);
        let mut slices = slices;
        let mut z_spacing = first
            .slice_thickness
            .filter(|t| *t > 0.0)
            .unwrap_or(column_spacing);
        if slices.len() > 1 {
            if let Some(h) = slices.iter().find(|h| h.position.is_none()) {
                return Err(Error::format(
                    &h.file,
                    "no ImagePositionPatient (0020,0032): the slices of a series cannot be \
                     ordered without it",
                ));
            }
            if orientation.is_none() {
                return Err(Error::format(
                    &first.file,
                    "no ImageOrientationPatient (0020,0037): the slices of a series cannot be \
                     ordered without it",
                ));
            }
            let along = |h: &Header| dot(normal, h.position.expect("checked"));
            slices.sort_by(|a, b| {
                along(a)
                    .total_cmp(&along(b))
                    .then(a.instance.cmp(&b.instance))
            });
            z_spacing = Self::slice_spacing(&slices, normal, r, c)?;
        }
        let dims = [pixels.columns, pixels.rows, slices.len()];
        voxel_count(dir, dims)?;
        Ok(Series {
            origin: slices[0].position.unwrap_or([0.0; 3]),
            pixels,
            dims,
            spacing: [column_spacing, row_spacing, z_spacing],
            slices,
        })
    }

    /// The distance between consecutive slices (sorted along `normal`),
    /// checked to be even and the slices stacked straight.
    fn slice_spacing(slices: &[Header], normal: [f64; 3], r: [f64; 3], c: [f64; 3]) -> Result<f64> {
        let p = |h: &Header| h.position.expect("checked");
        let gaps: Vec<f64> = slices
            .windows(2)
            .map(|w| dot(normal, sub(p(&w[1]), p(&w[0]))))
            .collect();
        let mut sorted = gaps.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let tol = tolerance(median);
        let pair = |i: usize| {
            format!(
                "{} and {}",
                file_name(&slices[i].file),
                file_name(&slices[i + 1].file)
            )
        };
        if let Some(i) = gaps.iter().position(|&g| g < tolerance(0.0)) {
            return Err(Error::format(
                &slices[i + 1].file,
                format!(
                    "duplicate slice position: {} lie at the same position along the slice \
                     normal ({:.4} mm apart)",
                    pair(i),
                    gaps[i]
                ),
            ));
        }
        let (worst, deviation) = gaps
            .iter()
            .map(|g| (g - median).abs())
            .enumerate()
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        if deviation > tol {
            let g = gaps[worst];
            let kind = if g > 1.5 * median {
                format!(
                    "a gap: about {} slice(s) missing between {}",
                    (g / median).round() as i64 - 1,
                    pair(worst)
                )
            } else {
                format!("uneven slice spacing between {}", pair(worst))
            };
            return Err(Error::format(
                &slices[worst + 1].file,
                format!(
                    "{kind}: {g:.4} mm apart where the median distance is {median:.4} mm (a \
                     deviation of {deviation:.4} mm; at most {tol:.4} mm is accepted)"
                ),
            ));
        }
        // Every slice straight above the first: no shift within the plane.
        let origin = p(&slices[0]);
        let in_plane = tolerance(median);
        for h in &slices[1..] {
            let d = sub(p(h), origin);
            let shift = dot(d, r).abs().max(dot(d, c).abs());
            if shift > in_plane {
                return Err(Error::format(
                    &h.file,
                    format!(
                        "is shifted {shift:.4} mm within its plane from {} (a sheared stack, \
                         e.g. a gantry tilt); only slices stacked along their normal are read",
                        file_name(&slices[0].file)
                    ),
                ));
            }
        }
        Ok(median)
    }

    /// The sample type of the volume (see the module documentation);
    /// `found` gives the smallest and largest rescaled value when the
    /// declared range does not settle it.
    fn sample_type(&self, found: impl FnOnce() -> Result<(f64, f64)>) -> Result<SampleType> {
        let integer = self
            .slices
            .iter()
            .all(|h| h.slope.unwrap_or(1.0) == 1.0 && h.intercept.unwrap_or(0.0).fract() == 0.0);
        if !integer {
            return Ok(SampleType::F32);
        }
        let candidates: &[SampleType] = if self.pixels.bits_allocated == 8 {
            &[SampleType::U8, SampleType::U16, SampleType::I16]
        } else {
            &[SampleType::U16, SampleType::I16]
        };
        let (lo, hi) = self.pixels.range();
        let (mut min, mut max) = (f64::MAX, f64::MIN);
        for h in &self.slices {
            let b = h.intercept.unwrap_or(0.0);
            min = min.min(lo + b);
            max = max.max(hi + b);
        }
        let fits = |(lo, hi): (f64, f64)| {
            candidates
                .iter()
                .copied()
                .find(|t| t.holds(lo) && t.holds(hi))
        };
        if let Some(t) = fits((min, max)) {
            return Ok(t);
        }
        Ok(fits(found()?).unwrap_or(SampleType::F32))
    }

    /// Reads the pixels of the slice `h` into `out` (one slice of f32),
    /// rescaled; `bytes` is the buffer of the file's pixel data.
    fn read_slice(&self, h: &Header, bytes: &mut Vec<u8>, out: &mut [f32]) -> Result<()> {
        let p = &self.pixels;
        parse::read_pixels(h, p.frame(), bytes)?;
        let slope = h.slope.unwrap_or(1.0);
        let intercept = h.intercept.unwrap_or(0.0);
        let bits = p.bits_stored as u32;
        let mask = if bits >= 32 {
            u32::MAX
        } else {
            (1u32 << bits) - 1
        };
        let sign = 1u32 << (bits - 1);
        let value = |raw: u32| -> f32 {
            let v = raw & mask;
            let v = if p.signed && v & sign != 0 {
                v as i64 - (1i64 << bits)
            } else {
                v as i64
            };
            (v as f64 * slope + intercept) as f32
        };
        if p.bits_allocated == 8 {
            for (o, &b) in out.iter_mut().zip(bytes.iter()) {
                *o = value(b as u32);
            }
        } else {
            for (o, b) in out.iter_mut().zip(bytes.chunks_exact(2)) {
                let raw = if h.big_endian {
                    u16::from_be_bytes([b[0], b[1]])
                } else {
                    u16::from_le_bytes([b[0], b[1]])
                };
                *o = value(raw as u32);
            }
        }
        Ok(())
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Whether two optional number lists are both absent or equal within `tol`.
fn close<const N: usize>(a: &Option<[f64; N]>, b: &Option<[f64; N]>, tol: f64) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol),
        _ => false,
    }
}

/// The slices of a checked series as little-endian bytes of its sample
/// type, one file read at a time. A file that cannot be read ends the
/// stream with an [`Error`] naming it, carried in the `io::Error`.
struct SliceReader {
    series: Series,
    ty: SampleType,
    z: usize,
    file_bytes: Vec<u8>,
    samples: Vec<f32>,
    bytes: Vec<u8>,
    at: usize,
}

impl SliceReader {
    fn next_slice(&mut self) -> Result<()> {
        let h = &self.series.slices[self.z];
        self.samples
            .resize(self.series.dims[0] * self.series.dims[1], 0.0);
        self.series
            .read_slice(h, &mut self.file_bytes, &mut self.samples)?;
        self.bytes.clear();
        let s = &self.samples;
        match self.ty {
            SampleType::U8 => self.bytes.extend(s.iter().map(|&v| v as u8)),
            SampleType::U16 => self
                .bytes
                .extend(s.iter().flat_map(|&v| (v as u16).to_le_bytes())),
            SampleType::I16 => self
                .bytes
                .extend(s.iter().flat_map(|&v| (v as i16).to_le_bytes())),
            SampleType::F32 => self.bytes.extend(s.iter().flat_map(|&v| v.to_le_bytes())),
        }
        self.at = 0;
        self.z += 1;
        Ok(())
    }
}

impl Read for SliceReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.at == self.bytes.len() {
            if self.z == self.series.dims[2] {
                return Ok(0);
            }
            self.next_slice().map_err(std::io::Error::other)?;
        }
        let n = buf.len().min(self.bytes.len() - self.at);
        buf[..n].copy_from_slice(&self.bytes[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

/// Opens a DICOM series for reading slice by slice: every file header is
/// checked here (and, when only the values found settle the sample type,
/// every slice read once for its range), the pixels are read as the stream
/// is read.
pub(crate) fn open_sample_stream(path: &Path, selection: &ArraySelection) -> Result<SampleStream> {
    let series = Series::scan(path, selection)?;
    let ty = series.sample_type(|| {
        let mut bytes = Vec::new();
        let mut slice = vec![0.0f32; series.dims[0] * series.dims[1]];
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for h in &series.slices {
            series.read_slice(h, &mut bytes, &mut slice)?;
            let (a, b) = min_max(&slice);
            (lo, hi) = (lo.min(a), hi.max(b));
        }
        Ok((lo, hi))
    })?;
    Ok(SampleStream {
        dims: series.dims,
        disk_type: ty,
        volume_type: ty,
        conversion: None,
        big_endian: false,
        spacing: series.spacing,
        origin: series.origin,
        scale: None,
        data_path: path.to_path_buf(),
        reader: Box::new(SliceReader {
            series,
            ty,
            z: 0,
            file_bytes: Vec::new(),
            samples: Vec::new(),
            bytes: Vec::new(),
            at: 0,
        }),
        compressed: false,
        what: "DICOM pixel data".into(),
    })
}
