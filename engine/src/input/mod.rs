//! Volume input (and the simple volume outputs): raw binary, NRRD, NIfTI,
//! MetaImage, legacy VTK, VTK XML images, NumPy, MRC/CCP4 maps, TIFF
//! stacks, Zarr arrays and DICOM series.
//!
//! [`open_volume`] picks the reader from the file name: `.nrrd` and `.nhdr`
//! go to [`nrrd::read_nrrd`], `.nii` and `.nii.gz` (and `.hdr`/`.img`
//! pairs) to [`nifti::read_nifti`],
//! `.mha` and `.mhd` to [`metaimage::read_metaimage`], `.vtk` to
//! [`vtk::read_vtk`], `.vti` to [`vti::read_vti`], `.pvti` to
//! [`pvti::read_pvti`], `.npy` (and `.npz`, to refuse it by name) to
//! [`npy::read_npy`], `.mrc`, `.map`, `.ccp4` and `.rec` (also gzipped) to
//! [`mrc::read_mrc`],
//! `.zarr` and folders holding Zarr metadata to `zarr::read_zarr` (with the
//! cargo feature `zarr`), `.dcm` files, files with the DICOM magic and
//! folders of them to `dicom::read_dicom` (with the cargo feature `dicom`),
//! `.tif`, `.tiff` and other folders (of TIFF slices) to `tiff::read_tiff`
//! (with the cargo feature `tiff`), and
//! anything else needs a [`RawSpec`] (dims, sample type, endianness and
//! spacing) for [`raw::read_raw`]. When a `RawSpec` is given the file is
//! read as raw whatever its name, because the caller said explicitly that
//! it is. [`open_volume_with`] also takes an [`ArraySelection`]: which
//! array, channel and timepoint of a Zarr image to read, which series of a
//! DICOM folder.
//!
//! Every reader returns a [`Volume`] whose samples are `f32`, x fastest, in
//! the voxel order of the file (no reorientation), and whose `sample_type`
//! records the type the samples had on disk.
//!
//! # Policies common to all readers
//!
//! - **Exact sizes.** The data must hold exactly `dims` samples: a file (or a
//!   decompressed stream) that is shorter is reported as truncated, one that
//!   is longer as too long, both as [`Error::Format`] naming the file and the
//!   expected and actual byte counts.
//! - **Dimensions that overflow** (e.g. sizes of 2^40) are refused with an
//!   [`Error::Format`] naming the file, before anything is allocated.
//! - **Non-finite samples.** Float data containing NaN or ±Inf is refused
//!   with an [`Error::Format`] naming the file, the number of non-finite
//!   samples and the index (and x, y, z) of the first one. Nothing downstream
//!   (wavelet transform, error norms, isosurface extraction) has a meaning
//!   for such samples, and silently replacing them would invent data.
//! - **Missing or unreadable files** are [`Error::Io`] naming the path.

pub mod mixing;
pub mod rng;
pub mod synthetic;
pub mod volume;

#[cfg(feature = "dicom")]
pub mod dicom;
mod disk_type;
pub mod metaimage;
pub mod mrc;
pub mod nifti;
pub mod npy;
pub mod nrrd;
pub mod pvti;
pub mod raw;
mod staged;
#[cfg(feature = "tiff")]
pub mod tiff;
pub mod vti;
pub mod vtk;
#[cfg(feature = "zarr")]
pub mod zarr;

pub use raw::RawSpec;

use crate::error::{Error, Result};
use crate::input::volume::{checked_voxel_count, SampleType, Volume};
use std::path::{Path, PathBuf};

/// Reads the volume at `path`, choosing the reader by extension
/// (case-insensitive): `.nrrd`/`.nhdr` → NRRD, `.nii`/`.nii.gz` and
/// `.hdr`/`.img` → NIfTI,
/// `.mha`/`.mhd` → MetaImage, `.vtk` → legacy VTK structured points,
/// `.vti` → VTK XML image data, `.pvti` → its parallel pieces, `.npy` → a
/// NumPy array, `.mrc`, `.map`,
/// `.ccp4`, `.rec` (and those gzipped) → an MRC map,
/// `.zarr` or a folder of Zarr metadata → Zarr, `.dcm`, a file with the
/// DICOM magic or a folder of such files → a DICOM series, `.tif`/`.tiff`
/// or another folder → a TIFF stack. With `raw` given the file is read as raw binary
/// regardless of its name. Any other name without `raw` is an
/// [`Error::Format`].
pub fn open_volume(path: &Path, raw: Option<&RawSpec>) -> Result<Volume> {
    open_volume_with(path, raw, &ArraySelection::default())
}

/// [`open_volume`] of the array, channel and timepoint `selection` picks in
/// a Zarr image; a selection other than the default is refused elsewhere.
pub fn open_volume_with(
    path: &Path,
    raw: Option<&RawSpec>,
    selection: &ArraySelection,
) -> Result<Volume> {
    // A missing file is reported as such, whatever its name.
    std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    let format = if raw.is_some() {
        None
    } else {
        Format::from_path(path)
    };
    selection.check_applies(path, format)?;
    if let Some(spec) = raw {
        return raw::read_raw(path, spec);
    }
    match format {
        Some(Format::Nrrd) => nrrd::read_nrrd_with(path, selection.data_anywhere),
        Some(Format::Nifti) => nifti::read_nifti(path),
        Some(Format::MetaImage) => metaimage::read_metaimage_with(path, selection.data_anywhere),
        Some(Format::Vtk) => vtk::read_vtk(path),
        Some(Format::Vti) => vti::read_vti(path),
        Some(Format::Pvti) => pvti::read_pvti(path, selection.data_anywhere),
        Some(Format::Npy) => npy::read_npy(path),
        Some(Format::Mrc) => mrc::read_mrc(path),
        Some(Format::Tiff) => read_tiff(path),
        Some(Format::Zarr) => read_zarr(path, selection),
        Some(Format::Dicom) => read_dicom(path, selection),
        None => Err(Error::format(
            path,
            "unknown format; for raw data give --dims and --type",
        )),
    }
}

/// Which array of a Zarr hierarchy to read, and which channel and
/// timepoint of it (see `zarr`); the default is the full resolution of the
/// first OME-NGFF multiscale, channel 0, timepoint 0. For DICOM, which
/// series of a folder (see `dicom`; the default: the only one).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ArraySelection {
    /// The array's path inside the group (`None`: the default dataset).
    pub dataset: Option<String>,
    /// The index on the channel axis (`None`: 0).
    pub channel: Option<usize>,
    /// The index on the time axis (`None`: 0).
    pub timepoint: Option<usize>,
    /// The SeriesInstanceUID of a DICOM series (`None`: the folder's only
    /// series, or the series of the file named).
    pub series: Option<String>,
    /// NRRD, MetaImage and `.pvti`: read a detached data file (a piece)
    /// that lies outside the header's folder (refused by default: a header
    /// from someone else could name any file the user can read).
    pub data_anywhere: bool,
}

impl ArraySelection {
    /// Fails when a dataset, channel or timepoint is chosen in a file of
    /// another format than Zarr (`format`), or a series in another format
    /// than DICOM.
    pub(crate) fn check_applies(&self, path: &Path, format: Option<Format>) -> Result<()> {
        self.check_applies_to(&path.display().to_string(), format)
    }

    /// [`ArraySelection::check_applies`] for the input described as `what`
    /// (a file, a store, a synthetic field: `format` `None` for the last
    /// two, where no choice applies).
    pub fn check_applies_to(&self, what: &str, format: Option<Format>) -> Result<()> {
        let zarr = self.dataset.is_some() || self.channel.is_some() || self.timepoint.is_some();
        if zarr && format != Some(Format::Zarr) {
            return Err(Error::invalid(format!(
                "{what}: --dataset, --channel and --timepoint choose inside Zarr input only"
            )));
        }
        if self.series.is_some() && format != Some(Format::Dicom) {
            return Err(Error::invalid(format!(
                "{what}: --series chooses inside DICOM input only"
            )));
        }
        Ok(())
    }
}

/// Where a detached data file named `name` in the header at `path` (NRRD,
/// MetaImage, a `.pvti`'s pieces) is: a regular file, inside the header's folder unless
/// `data_anywhere`.
pub(crate) fn detached_data_file(path: &Path, name: &str, data_anywhere: bool) -> Result<PathBuf> {
    let folder = path.parent().unwrap_or(Path::new(""));
    let p = Path::new(name);
    let full = if p.is_absolute() {
        p.to_path_buf()
    } else {
        folder.join(p)
    };
    crate::regular_file::check(&full)?;
    if data_anywhere {
        return Ok(full);
    }
    // Links resolved: what is read must lie inside the header's folder.
    let canonical = |q: &Path| std::fs::canonicalize(q).map_err(|e| Error::io(q, e));
    let folder = canonical(if folder.as_os_str().is_empty() {
        Path::new(".")
    } else {
        folder
    })?;
    if canonical(&full)?.starts_with(&folder) {
        Ok(full)
    } else {
        Err(Error::format(
            path,
            format!(
                "the data file {} lies outside the header's folder {}; a header can name any \
                 file, so reading it needs --data-anywhere",
                quoted(name),
                folder.display()
            ),
        ))
    }
}

/// The self-describing formats [`open_volume`] recognises by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `.nrrd` (attached or detached data) and `.nhdr` (detached header).
    Nrrd,
    /// `.nii` and `.nii.gz`, and `.hdr`/`.img` pairs (either gzipped).
    Nifti,
    /// `.mha` (attached data) and `.mhd` (a header naming its data file).
    MetaImage,
    /// `.vtk`: legacy VTK structured points.
    Vtk,
    /// `.vti`: VTK XML image data.
    Vti,
    /// `.pvti`: VTK XML image data in pieces (`.vti` files beside it).
    Pvti,
    /// `.npy`: a NumPy array (and `.npz`, an archive of them, refused by
    /// name).
    Npy,
    /// `.mrc`, `.map`, `.ccp4`, `.rec` and those gzipped: an MRC or CCP4
    /// map.
    Mrc,
    /// `.tif` and `.tiff` (pages are slices), and folders (of single-page
    /// TIFF files, one a slice). Read with the cargo feature `tiff`.
    Tiff,
    /// `.zarr`, and folders holding `.zarray`, `.zgroup`, `.zattrs` or
    /// `zarr.json` (Zarr v2 or v3, OME-NGFF). Read with the cargo feature
    /// `zarr`.
    Zarr,
    /// `.dcm` files and files with the DICOM magic (a slice of a series),
    /// and folders whose first files have it (see [`is_dicom_folder`]).
    /// Read with the cargo feature `dicom`.
    Dicom,
}

impl Format {
    /// The format a file name implies, if any (case-insensitive); a folder
    /// of Zarr metadata is Zarr, a folder of DICOM files a DICOM series, any
    /// other existing folder a TIFF stack. A file of another name is DICOM
    /// when it has the DICOM magic.
    pub fn from_path(path: &Path) -> Option<Format> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase());
        let zarr_name = name.as_deref().is_some_and(|n| n.ends_with(".zarr"));
        if zarr_name || (path.is_dir() && is_zarr_folder(path)) {
            return Some(Format::Zarr);
        }
        if path.is_dir() {
            return Some(if is_dicom_folder(path) {
                Format::Dicom
            } else {
                Format::Tiff
            });
        }
        let name = name?;
        if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
            Some(Format::Nrrd)
        } else if is_nifti_name(&name) {
            Some(Format::Nifti)
        } else if name.ends_with(".mha") || name.ends_with(".mhd") {
            Some(Format::MetaImage)
        } else if name.ends_with(".vtk") {
            Some(Format::Vtk)
        } else if name.ends_with(".vti") {
            Some(Format::Vti)
        } else if name.ends_with(".pvti") {
            Some(Format::Pvti)
        } else if name.ends_with(".npy") || name.ends_with(".npz") {
            Some(Format::Npy)
        } else if is_mrc_name(&name) {
            Some(Format::Mrc)
        } else if is_tiff_name(path) {
            Some(Format::Tiff)
        } else if name.ends_with(".dcm") || (path.is_file() && has_dicom_magic(path)) {
            Some(Format::Dicom)
        } else {
            None
        }
    }
}

/// Whether the (lower-case) file name `name` is a NIfTI file's: `.nii`, or
/// a pair's `.hdr` or `.img`, each perhaps gzipped.
fn is_nifti_name(name: &str) -> bool {
    let name = name.strip_suffix(".gz").unwrap_or(name);
    [".nii", ".hdr", ".img"].iter().any(|e| name.ends_with(e))
}

/// Whether the (lower-case) file name `name` is an MRC map's.
fn is_mrc_name(name: &str) -> bool {
    let name = name.strip_suffix(".gz").unwrap_or(name);
    [".mrc", ".map", ".ccp4", ".rec"]
        .iter()
        .any(|e| name.ends_with(e))
}

/// Whether `path` ends in `.tif` or `.tiff` (case-insensitive).
pub(crate) fn is_tiff_name(path: &Path) -> bool {
    path.file_name().is_some_and(|n| {
        let n = n.to_string_lossy().to_ascii_lowercase();
        n.ends_with(".tif") || n.ends_with(".tiff")
    })
}

/// The refusal of TIFF input in a build without the `tiff` feature.
#[cfg(not(feature = "tiff"))]
fn no_tiff(path: &Path) -> Error {
    Error::format(
        path,
        "TIFF input is not available in this build (cargo feature `tiff` of tetralod)",
    )
}

/// Whether the file at `path` starts with the DICOM preamble: 128 bytes,
/// then `DICM`.
pub(crate) fn has_dicom_magic(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 132];
    crate::regular_file::open(path).is_ok_and(|mut f| f.read_exact(&mut head).is_ok())
        && &head[128..] == b"DICM"
}

/// How many files [`is_dicom_folder`] looks at.
const DICOM_PROBES: usize = 4;

/// Whether the folder `dir` is a DICOM series: one of its first few
/// regular files in natural order (hidden names and `DICOMDIR` skipped)
/// has the DICOM magic. Only those few files are opened.
pub fn is_dicom_folder(dir: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.') && !n.eq_ignore_ascii_case("DICOMDIR"))
        .collect();
    names.sort_by(|a, b| natural_cmp(a, b));
    names
        .iter()
        .map(|n| dir.join(n))
        .filter(|p| p.is_file())
        .take(DICOM_PROBES)
        .any(|p| has_dicom_magic(&p))
}

/// The refusal of DICOM input in a build without the `dicom` feature.
#[cfg(not(feature = "dicom"))]
fn no_dicom(path: &Path) -> Error {
    Error::format(
        path,
        "DICOM input is not available in this build (cargo feature `dicom` of tetralod)",
    )
}

/// Reads the DICOM series `selection` picks (see `dicom::read_dicom`).
fn read_dicom(path: &Path, selection: &ArraySelection) -> Result<Volume> {
    #[cfg(feature = "dicom")]
    return dicom::read_dicom(path, selection);
    #[cfg(not(feature = "dicom"))]
    Err({
        let _ = selection;
        no_dicom(path)
    })
}

/// Opens the DICOM series `selection` picks as a stream of samples, one
/// file read at a time.
pub(crate) fn open_dicom_stream(path: &Path, selection: &ArraySelection) -> Result<SampleStream> {
    #[cfg(feature = "dicom")]
    return dicom::open_sample_stream(path, selection);
    #[cfg(not(feature = "dicom"))]
    Err({
        let _ = selection;
        no_dicom(path)
    })
}

/// Whether the folder `dir` holds Zarr metadata (`.zarray`, `.zgroup`,
/// `.zattrs` or `zarr.json`).
fn is_zarr_folder(dir: &Path) -> bool {
    [".zarray", ".zgroup", ".zattrs", "zarr.json"]
        .iter()
        .any(|name| dir.join(name).is_file())
}

/// The refusal of Zarr input in a build without the `zarr` feature.
#[cfg(not(feature = "zarr"))]
fn no_zarr(path: &Path) -> Error {
    Error::format(
        path,
        "Zarr input is not available in this build (cargo feature `zarr` of tetralod)",
    )
}

/// Reads the array `selection` picks in a Zarr folder (see
/// `zarr::read_zarr`).
fn read_zarr(path: &Path, selection: &ArraySelection) -> Result<Volume> {
    #[cfg(feature = "zarr")]
    return zarr::read_zarr(path, selection);
    #[cfg(not(feature = "zarr"))]
    Err({
        let _ = selection;
        no_zarr(path)
    })
}

/// Opens the array `selection` picks in a Zarr folder as a stream of
/// samples, a slab of chunks (at most `memory_limit / 8` bytes) at a time.
pub(crate) fn open_zarr_stream(
    path: &Path,
    selection: &ArraySelection,
    memory_limit: usize,
) -> Result<SampleStream> {
    #[cfg(feature = "zarr")]
    return zarr::open_sample_stream(path, selection, memory_limit);
    #[cfg(not(feature = "zarr"))]
    Err({
        let _ = (selection, memory_limit);
        no_zarr(path)
    })
}

/// Reads a TIFF file or folder (see `tiff::read_tiff`).
fn read_tiff(path: &Path) -> Result<Volume> {
    #[cfg(feature = "tiff")]
    return tiff::read_tiff(path);
    #[cfg(not(feature = "tiff"))]
    Err(no_tiff(path))
}

/// Opens a TIFF file or folder as a stream of samples, one page decoded
/// at a time.
pub(crate) fn open_tiff_stream(path: &Path) -> Result<SampleStream> {
    #[cfg(feature = "tiff")]
    return tiff::open_sample_stream(path);
    #[cfg(not(feature = "tiff"))]
    Err(no_tiff(path))
}

/// Natural order: runs of digits compare by their value (`2` < `10`),
/// everything else by character; ties (`01` and `1`) by the plain order.
pub(crate) fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    use std::cmp::Ordering;
    let (mut x, mut y) = (a.as_bytes(), b.as_bytes());
    while !x.is_empty() && !y.is_empty() {
        let (dx, dy) = (digits(x), digits(y));
        let order = if dx > 0 && dy > 0 {
            let (nx, ny) = (trim_zeros(&x[..dx]), trim_zeros(&y[..dy]));
            let order = nx.len().cmp(&ny.len()).then_with(|| nx.cmp(ny));
            x = &x[dx..];
            y = &y[dy..];
            order
        } else {
            let order = x[0].cmp(&y[0]);
            x = &x[1..];
            y = &y[1..];
            order
        };
        if order != Ordering::Equal {
            return order;
        }
    }
    x.len().cmp(&y.len()).then_with(|| a.cmp(b))
}

fn digits(s: &[u8]) -> usize {
    s.iter().take_while(|c| c.is_ascii_digit()).count()
}

fn trim_zeros(s: &[u8]) -> &[u8] {
    let zeros = s.iter().take_while(|&&c| c == b'0').count();
    &s[zeros.min(s.len().saturating_sub(1))..]
}

/// `checked_voxel_count`, with its error turned into a format error of `path`.
pub(crate) fn voxel_count(path: &Path, dims: [usize; 3]) -> Result<usize> {
    checked_voxel_count(dims).map_err(|e| match e {
        Error::Invalid(message) => Error::format(path, message),
        other => other,
    })
}

/// The number of bytes `n` samples of `ty` take, refusing overflow.
pub(crate) fn byte_count(path: &Path, dims: [usize; 3], ty: SampleType) -> Result<usize> {
    let n = voxel_count(path, dims)?;
    n.checked_mul(ty.bytes()).ok_or_else(|| {
        Error::format(
            path,
            format!(
                "dims {}x{}x{} of {} overflow: too many bytes to address",
                dims[0],
                dims[1],
                dims[2],
                ty.name()
            ),
        )
    })
}

/// "expected N bytes, found M (truncated by K)" / "(K bytes too long)".
/// `text` as an error message may quote it: at most 40 characters, escaped,
/// so that a hostile file cannot pour its content into a message.
pub(crate) fn quoted(text: &str) -> String {
    const MAX: usize = 40;
    let mut q: String = text
        .chars()
        .take(MAX)
        .flat_map(char::escape_debug)
        .collect();
    if text.chars().nth(MAX).is_some() {
        q.push('…');
    }
    format!("\"{q}\"")
}

pub(crate) fn size_mismatch(
    what: &str,
    dims: [usize; 3],
    ty: SampleType,
    expected: u64,
    actual: u64,
) -> String {
    size_mismatch_of(what, dims, ty.name(), expected, actual)
}

/// [`size_mismatch`] for samples of the type named `ty` (a file's own
/// name for a type that is converted).
pub(crate) fn size_mismatch_of(
    what: &str,
    dims: [usize; 3],
    ty: &str,
    expected: u64,
    actual: u64,
) -> String {
    let verdict = if actual < expected {
        format!("truncated: {} bytes missing", expected - actual)
    } else {
        format!("too long: {} bytes too many", actual - expected)
    };
    format!(
        "{what} is {verdict} (dims {}x{}x{} of {ty} need exactly {expected} bytes, found {actual})",
        dims[0], dims[1], dims[2],
    )
}

/// Decodes `bytes` (exactly a whole number of samples of `ty`) into f32.
pub(crate) fn decode_samples(bytes: &[u8], ty: SampleType, big_endian: bool) -> Vec<f32> {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 16;
    let size = ty.bytes();
    debug_assert_eq!(bytes.len() % size, 0);
    let mut out = vec![0.0f32; bytes.len() / size];
    out.par_chunks_mut(CHUNK)
        .zip(bytes.par_chunks(CHUNK * size))
        .for_each(|(dst, src)| {
            let src = src.chunks_exact(size);
            match (ty, big_endian) {
                (SampleType::U8, _) => {
                    for (d, s) in dst.iter_mut().zip(src) {
                        *d = s[0] as f32;
                    }
                }
                (SampleType::U16, false) => {
                    for (d, s) in dst.iter_mut().zip(src) {
                        *d = u16::from_le_bytes([s[0], s[1]]) as f32;
                    }
                }
                (SampleType::U16, true) => {
                    for (d, s) in dst.iter_mut().zip(src) {
                        *d = u16::from_be_bytes([s[0], s[1]]) as f32;
                    }
                }
                (SampleType::I16, false) => {
                    for (d, s) in dst.iter_mut().zip(src) {
                        *d = i16::from_le_bytes([s[0], s[1]]) as f32;
                    }
                }
                (SampleType::I16, true) => {
                    for (d, s) in dst.iter_mut().zip(src) {
                        *d = i16::from_be_bytes([s[0], s[1]]) as f32;
                    }
                }
                (SampleType::F32, false) => {
                    for (d, s) in dst.iter_mut().zip(src) {
                        *d = f32::from_le_bytes([s[0], s[1], s[2], s[3]]);
                    }
                }
                (SampleType::F32, true) => {
                    for (d, s) in dst.iter_mut().zip(src) {
                        *d = f32::from_be_bytes([s[0], s[1], s[2], s[3]]);
                    }
                }
            }
        });
    out
}

/// Refuses data with NaN or ±Inf samples (see the module documentation).
pub(crate) fn check_finite(path: &Path, dims: [usize; 3], data: &[f32]) -> Result<()> {
    check_finite_from(path, dims, data, 0)
}

/// [`check_finite`] for the slices `z0 …` of a volume of `dims` (`data`
/// starts at slice `z0`; positions in the message are the volume's).
pub(crate) fn check_finite_from(
    path: &Path,
    dims: [usize; 3],
    data: &[f32],
    z0: usize,
) -> Result<()> {
    use rayon::prelude::*;
    let bad = data.par_iter().filter(|v| !v.is_finite()).count();
    if bad == 0 {
        return Ok(());
    }
    let local = data
        .par_iter()
        .position_first(|v| !v.is_finite())
        .unwrap_or(0);
    let first = local + z0 * dims[0] * dims[1];
    let x = first % dims[0];
    let y = (first / dims[0]) % dims[1];
    let z = first / (dims[0] * dims[1]);
    Err(Error::format(
        path,
        format!(
            "{bad} non-finite samples (NaN or Inf) of {}; the first is at index {first} \
             (x {x}, y {y}, z {z}) = {}; non-finite data is refused",
            dims.iter().product::<usize>(),
            data[local]
        ),
    ))
}

/// The volume of decoded samples read from `path`: float samples are
/// checked to be finite, and a refusal names the file.
pub(crate) fn volume_from_samples(
    path: &Path,
    dims: [usize; 3],
    ty: SampleType,
    data: Vec<f32>,
    spacing: [f64; 3],
    origin: [f64; 3],
) -> Result<Volume> {
    if ty == SampleType::F32 {
        check_finite(path, dims, &data)?;
    }
    let mut volume = Volume::new(dims, ty, data).map_err(|e| match e {
        Error::Invalid(m) => Error::format(path, m),
        other => other,
    })?;
    volume.spacing = spacing;
    volume.origin = origin;
    Ok(volume)
}

/// The `dims` samples of ASCII data in `tokens`: each a number, made a
/// sample by `sample(token, number)` (which refuses it with its own
/// message), then either no token or one `may_follow` accepts ("too long"
/// otherwise).
pub(crate) fn ascii_samples<'a>(
    path: &Path,
    dims: [usize; 3],
    tokens: impl IntoIterator<Item = &'a str>,
    mut sample: impl FnMut(&str, f64) -> Result<f32>,
    may_follow: impl Fn(&str) -> bool,
) -> Result<Vec<f32>> {
    let n = dims.iter().product::<usize>();
    let grid = format!(
        "the {n} samples of dims {}x{}x{}",
        dims[0], dims[1], dims[2]
    );
    let mut tokens = tokens.into_iter();
    let mut out = Vec::with_capacity(n.min(1 << 28));
    for token in tokens.by_ref().take(n) {
        let v: f64 = token.parse().map_err(|_| {
            Error::format(
                path,
                format!("ascii data: {} is not a number", quoted(token)),
            )
        })?;
        out.push(sample(token, v)?);
    }
    if out.len() < n {
        let m = format!("ascii data is truncated: {} of {grid}", out.len());
        return Err(Error::format(path, m));
    }
    if tokens.next().is_some_and(|t| !may_follow(t)) {
        let m = format!("ascii data is too long: more than {grid}");
        return Err(Error::format(path, m));
    }
    Ok(out)
}

/// The refusal of ASCII token `token`, not a sample of the type `ty` names.
pub(crate) fn invalid_ascii_sample(path: &Path, token: &str, ty: &str) -> Error {
    Error::format(
        path,
        format!("ascii data: {} is not a valid {ty} sample", quoted(token)),
    )
}

/// The three numbers of `words`, each finite (and positive when
/// `positive`), or `None`: a header's spacing or origin.
pub(crate) fn three_numbers<'a>(
    words: impl IntoIterator<Item = &'a str>,
    positive: bool,
) -> Option<[f64; 3]> {
    let v: Vec<Option<f64>> = words
        .into_iter()
        .map(|w| {
            w.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && (!positive || *x > 0.0))
        })
        .collect();
    match v[..] {
        [Some(a), Some(b), Some(c)] => Some([a, b, c]),
        _ => None,
    }
}

/// The three positive integers of `words`, or `None`: a header's sizes.
pub(crate) fn three_sizes<'a>(words: impl IntoIterator<Item = &'a str>) -> Option<[usize; 3]> {
    let v: Vec<Option<usize>> = words
        .into_iter()
        .map(|w| w.parse().ok().filter(|&n| n > 0))
        .collect();
    match v[..] {
        [Some(x), Some(y), Some(z)] => Some([x, y, z]),
        _ => None,
    }
}

/// The volume a [`SampleStream`] holds, read whole: exactly its samples
/// (a compressed stream that ends early or goes on is refused, in the
/// stream's terms), scaled if the stream says so, checked as
/// [`volume_from_samples`] checks them, with the stream's conversion note.
pub(crate) fn volume_from_stream(mut s: SampleStream) -> Result<Volume> {
    use std::io::Read;
    let expected = byte_count(&s.data_path, s.dims, s.disk_type)?;
    // At most one byte more than the samples, to tell a stream too long.
    let mut bytes = Vec::with_capacity(expected.min(1 << 30));
    (&mut s.reader)
        .take(expected as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| match carried_error(e) {
            Ok(carried) => carried,
            Err(e) if s.compressed => Error::format(
                &s.data_path,
                format!("compressed data cannot be decompressed: {e}"),
            ),
            Err(e) => Error::io(&s.data_path, e),
        })?;
    if bytes.len() != expected {
        let what = if bytes.len() > expected {
            format!("{} (at least)", s.what)
        } else {
            s.what.clone()
        };
        let m = size_mismatch(
            &what,
            s.dims,
            s.disk_type,
            expected as u64,
            bytes.len() as u64,
        );
        return Err(Error::format(&s.data_path, m));
    }
    let mut data = decode_samples(&bytes, s.disk_type, s.big_endian);
    if let Some((slope, inter)) = s.scale {
        use rayon::prelude::*;
        data.par_iter_mut()
            .for_each(|v| *v = (*v as f64 * slope + inter) as f32);
    }
    let mut volume = volume_from_samples(
        &s.data_path,
        s.dims,
        s.volume_type,
        data,
        s.spacing,
        s.origin,
    )?;
    volume.conversion = s.conversion;
    Ok(volume)
}

/// The regular file at `path` as a byte stream, through a gzip decoder
/// when it starts with gzip's magic: the stream, whether it is gzipped,
/// and the file's length.
pub(crate) fn open_maybe_gzip(path: &Path) -> Result<(Box<dyn std::io::Read + Send>, bool, u64)> {
    use std::io::BufRead;
    let io = |e: std::io::Error| Error::io(path, e);
    let file = crate::regular_file::open(path)?;
    let length = file.metadata().map_err(io)?.len();
    let mut buffered = std::io::BufReader::with_capacity(1 << 20, file);
    let gzipped = buffered.fill_buf().map_err(io)?.starts_with(&[0x1f, 0x8b]);
    let reader: Box<dyn std::io::Read + Send> = if gzipped {
        Box::new(flate2::read::MultiGzDecoder::new(buffered))
    } else {
        Box::new(buffered)
    };
    Ok((reader, gzipped, length))
}

/// An error reading a stream of [`open_maybe_gzip`] (`gzipped` or not):
/// gzip data that does not inflate is the file's fault, anything else an
/// I/O error.
pub(crate) fn gzip_read_error(path: &Path, gzipped: bool, e: std::io::Error) -> Error {
    if gzipped && e.kind() != std::io::ErrorKind::UnexpectedEof {
        Error::format(path, format!("gzip data cannot be decompressed: {e}"))
    } else {
        Error::io(path, e)
    }
}

/// Writes samples as little-endian f32, in blocks.
pub(crate) fn write_f32_le(w: &mut impl std::io::Write, data: &[f32]) -> std::io::Result<()> {
    let mut buf = Vec::with_capacity(1 << 18);
    for block in data.chunks(1 << 16) {
        buf.clear();
        for v in block {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        w.write_all(&buf)?;
    }
    Ok(())
}

/// The samples of a volume file as a byte stream, positioned at the first
/// sample, for reading slice by slice ([`crate::store::streaming::FileSlices`]).
/// A reader that fails with an [`Error`] of its own (a TIFF page that cannot
/// be decoded) carries it in the `io::Error` ([`std::io::Error::other`]);
/// [`carried_error`] takes it back out.
pub(crate) struct SampleStream {
    pub dims: [usize; 3],
    /// The type on disk.
    pub disk_type: SampleType,
    /// The type of the volume read (f32 for scaled NIfTI data).
    pub volume_type: SampleType,
    /// How the file's samples become the volume's, when they are converted
    /// (see [`Volume::conversion`]).
    pub conversion: Option<String>,
    pub big_endian: bool,
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    /// `(slope, intercept)` applied to each sample, if any.
    pub scale: Option<(f64, f64)>,
    /// The file the samples come from (for messages).
    pub data_path: std::path::PathBuf,
    pub reader: Box<dyn std::io::Read + Send>,
    /// Whether the stream is decompressed (its length is only known at its
    /// end: the reader checks that nothing follows the last slice).
    pub compressed: bool,
    /// How messages name the data ("raw data", "voxel data after …").
    pub what: String,
}

/// Reads bytes from `reader` until `out` holds the header of a file: up to
/// and including the first blank line (`\n\n` or `\n\r\n`) or the end, at
/// most `limit` bytes.
pub(crate) fn read_until_blank_line(
    reader: &mut impl std::io::Read,
    out: &mut Vec<u8>,
    limit: usize,
) -> std::io::Result<()> {
    let mut buf = [0u8; 8192];
    loop {
        let n = reader.read(&mut buf)?;
        if n == 0 {
            return Ok(());
        }
        let from = out.len().saturating_sub(3);
        out.extend_from_slice(&buf[..n]);
        let tail = &out[from..];
        if tail.windows(2).any(|w| w == b"\n\n") || tail.windows(3).any(|w| w == b"\n\r\n") {
            return Ok(());
        }
        if out.len() >= limit {
            return Ok(());
        }
    }
}

/// The [`Error`] a [`SampleStream`]'s reader carried in `e`, or `e` itself
/// when it carries none.
pub(crate) fn carried_error(e: std::io::Error) -> std::result::Result<Error, std::io::Error> {
    if !e.get_ref().is_some_and(|inner| inner.is::<Error>()) {
        return Err(e);
    }
    let kind = e.kind();
    match e.into_inner().map(|inner| inner.downcast::<Error>()) {
        Some(Ok(carried)) => Ok(*carried),
        Some(Err(inner)) => Err(std::io::Error::new(kind, inner)),
        None => Err(std::io::Error::from(kind)),
    }
}

#[cfg(test)]
mod tests {
    use super::natural_cmp;

    #[test]
    fn natural_order_compares_numbers_by_value() {
        let mut names = vec![
            "slice_10.tif",
            "slice_2.tif",
            "slice_1.tif",
            "slice_02.tif",
            "Slice_3.tif",
            "slice_1a.tif",
            "a.tif",
        ];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            names,
            [
                "Slice_3.tif",
                "a.tif",
                "slice_1.tif",
                "slice_1a.tif",
                "slice_02.tif",
                "slice_2.tif",
                "slice_10.tif"
            ]
        );
    }
}
