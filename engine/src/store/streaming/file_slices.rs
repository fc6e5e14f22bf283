//! Volume files read one z-slice at a time for the streamed encoder: raw
//! and gzip NRRD (attached or detached data), NIfTI (`.nii`, `.nii.gz`,
//! `.hdr`/`.img` pairs), MetaImage (`.mha`, `.mhd`; raw or zlib), binary
//! legacy VTK (`.vtk`), VTK XML images (`.vti`; raw or base64, zlib or
//! LZ4; `.pvti` pieces a row of each at a time), NumPy arrays (`.npy`), MRC maps (`.mrc`, `.map`, …; plain or
//! gzip), TIFF stacks (a page decoded at a time), DICOM series (a file at
//! a time) and Zarr arrays (a z-slab of chunks at a time, at most an eighth
//! of the memory limit), through a streaming decompressor where the data
//! are compressed. Only the header and one slice (or slab) are ever in
//! memory.
//!
//! The checks are those of the whole-file readers ([`crate::input`]): exact
//! sizes (an uncompressed file before anything is read; a compressed stream
//! when it ends early, or when anything follows the last slice), finite
//! float samples (checked per slice, naming x, y, z of the first bad one),
//! and NIfTI scaling applied as the samples are read.

use super::SliceSource;
use crate::error::{Error, Result};
use crate::input::volume::SampleType;
use crate::input::{size_mismatch, ArraySelection, Format, SampleStream};
use std::io::Read;
use std::path::Path;

/// The slices of a volume file (or folder of TIFF slices), of a DICOM
/// series, or of a Zarr array.
pub struct FileSlices {
    stream: SampleStream,
    z: usize,
    bytes: Vec<u8>,
}

impl FileSlices {
    /// Opens `path` (any format [`crate::input::Format`] names) for reading
    /// slice by slice. `Ok(None)` when its data cannot be streamed (ASCII
    /// NRRD, VTK or VTK XML data): read it whole instead.
    pub fn open(path: &Path) -> Result<Option<Self>> {
        Self::open_with(
            path,
            &ArraySelection::default(),
            super::DEFAULT_MEMORY_LIMIT,
        )
    }

    /// [`FileSlices::open`] of the array, channel and timepoint `selection`
    /// picks in a Zarr image, read in slabs of at most `memory_limit / 8`
    /// bytes, or of the series it picks in a DICOM folder.
    pub fn open_with(
        path: &Path,
        selection: &ArraySelection,
        memory_limit: usize,
    ) -> Result<Option<Self>> {
        let format = Format::from_path(path);
        selection.check_applies(path, format)?;
        let stream = match format {
            Some(Format::Nrrd) => {
                crate::input::nrrd::open_sample_stream(path, selection.data_anywhere)?
            }
            Some(Format::Nifti) => Some(crate::input::nifti::open_sample_stream(path)?),
            Some(Format::MetaImage) => Some(crate::input::metaimage::open_sample_stream(
                path,
                selection.data_anywhere,
            )?),
            Some(Format::Vtk) => crate::input::vtk::open_sample_stream(path)?,
            Some(Format::Vti) => crate::input::vti::open_sample_stream(path)?,
            Some(Format::Pvti) => Some(crate::input::pvti::open_sample_stream(
                path,
                selection.data_anywhere,
            )?),
            Some(Format::Npy) => Some(crate::input::npy::open_sample_stream(path)?),
            Some(Format::Mrc) => Some(crate::input::mrc::open_sample_stream(path)?),
            Some(Format::Tiff) => Some(crate::input::open_tiff_stream(path)?),
            Some(Format::Zarr) => Some(crate::input::open_zarr_stream(
                path,
                selection,
                memory_limit,
            )?),
            Some(Format::Dicom) => Some(crate::input::open_dicom_stream(path, selection)?),
            None => {
                return Err(Error::format(
                    path,
                    "unknown format; for raw data give --dims and --type",
                ))
            }
        };
        Ok(stream.map(|stream| FileSlices {
            stream,
            z: 0,
            bytes: Vec::new(),
        }))
    }

    /// How the file's samples become the volume's, when they are converted
    /// (a Zarr array of uint32, int32 or float64): a note for the user.
    pub fn conversion(&self) -> Option<&str> {
        self.stream.conversion.as_deref()
    }

    fn truncated(&self, got: u64) -> Error {
        let s = &self.stream;
        let slice = (s.dims[0] * s.dims[1] * s.disk_type.bytes()) as u64;
        let total = slice * s.dims[2] as u64;
        Error::format(
            &s.data_path,
            format!(
                "{} (ended in slice z = {})",
                size_mismatch(
                    &s.what,
                    s.dims,
                    s.disk_type,
                    total,
                    slice * self.z as u64 + got
                ),
                self.z
            ),
        )
    }

    /// A failed read of the stream: the error its reader carried (a TIFF
    /// page naming its file and page), a decompressor's as a format error,
    /// else an I/O error.
    fn read_error(&self, e: std::io::Error) -> Error {
        let s = &self.stream;
        match crate::input::carried_error(e) {
            Ok(carried) => carried,
            Err(e) if s.compressed => Error::format(
                &s.data_path,
                format!("compressed data cannot be decompressed: {e}"),
            ),
            Err(e) => Error::io(&s.data_path, e),
        }
    }

    /// After the last slice of a compressed stream: nothing may follow.
    fn check_end(&mut self) -> Result<()> {
        let mut extra = [0u8; 1];
        let n = match self.stream.reader.read(&mut extra) {
            Ok(n) => n,
            Err(e) => return Err(self.read_error(e)),
        };
        let s = &self.stream;
        if n > 0 {
            let total = (s.dims[0] * s.dims[1] * s.dims[2] * s.disk_type.bytes()) as u64;
            return Err(Error::format(
                &s.data_path,
                size_mismatch(
                    &format!("{} (at least)", s.what),
                    s.dims,
                    s.disk_type,
                    total,
                    total + 1,
                ),
            ));
        }
        Ok(())
    }
}

impl SliceSource for FileSlices {
    fn dims(&self) -> [usize; 3] {
        self.stream.dims
    }
    fn sample_type(&self) -> SampleType {
        self.stream.volume_type
    }
    fn spacing(&self) -> [f64; 3] {
        self.stream.spacing
    }
    fn origin(&self) -> [f64; 3] {
        self.stream.origin
    }
    fn read_slice(&mut self, out: &mut [f32]) -> Result<()> {
        let ty = self.stream.disk_type;
        self.bytes.resize(out.len() * ty.bytes(), 0);
        // Read as much as there is, to say how much was missing.
        let mut got = 0;
        while got < self.bytes.len() {
            match self.stream.reader.read(&mut self.bytes[got..]) {
                Ok(0) => return Err(self.truncated(got as u64)),
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.read_error(e)),
            }
        }
        let mut data = crate::input::decode_samples(&self.bytes, ty, self.stream.big_endian);
        if let Some((slope, inter)) = self.stream.scale {
            for v in &mut data {
                *v = (*v as f64 * slope + inter) as f32;
            }
        }
        crate::input::check_finite_from(&self.stream.data_path, self.stream.dims, &data, self.z)?;
        out.copy_from_slice(&data);
        self.z += 1;
        if self.z == self.stream.dims[2] && self.stream.compressed {
            self.check_end()?;
        }
        Ok(())
    }
}
