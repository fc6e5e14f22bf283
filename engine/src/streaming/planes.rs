//! Full-resolution z-planes of a padded grid kept in a file, and the
//! directory of such files beside the store being written.

use crate::error::{Error, Result};
use crate::lifting::PlaneIo;
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

/// A directory for the spill files of one encode, beside the output (same
/// file system, so disk space is where the user expects it). Removed with
/// everything in it when dropped, also when the encode fails.
pub struct SpillDir {
    path: PathBuf,
}

impl SpillDir {
    /// `.<name>.spill-<pid>` beside `output`, after removing the spill
    /// directories killed encodes of `output` left there.
    pub fn beside(output: &Path) -> Result<Self> {
        crate::atomic_write::remove_stale_leftovers(output, "spill");
        let name = output
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let path = output.with_file_name(format!(".{name}.spill-{}", std::process::id()));
        std::fs::create_dir_all(&path).map_err(|e| Error::io(&path, e))?;
        Ok(SpillDir { path })
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }
}

impl Drop for SpillDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// `planes` planes of `plane_len` f32 (little endian) in a file.
pub struct PlaneFile {
    file: File,
    path: PathBuf,
    row_len: usize,
    plane_len: usize,
    planes: usize,
    /// One plane's bytes, reused.
    bytes: Vec<u8>,
}

impl PlaneFile {
    /// A new file of zeros: `planes` planes of `plane_len` samples in rows
    /// of `row_len`.
    pub fn create(path: PathBuf, row_len: usize, plane_len: usize, planes: usize) -> Result<Self> {
        let file = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        file.set_len((plane_len * planes * 4) as u64)
            .map_err(|e| Error::io(&path, e))?;
        Ok(PlaneFile {
            file,
            path,
            row_len,
            plane_len,
            planes,
            bytes: vec![0u8; plane_len * 4],
        })
    }

    pub fn plane_len(&self) -> usize {
        self.plane_len
    }

    pub fn planes(&self) -> usize {
        self.planes
    }

    fn offset(&self, z: usize) -> u64 {
        assert!(z < self.planes, "plane {z} of {}", self.planes);
        (z * self.plane_len * 4) as u64
    }

    pub fn read(&mut self, z: usize, out: &mut [f32]) -> Result<()> {
        self.read_rows(z, 1, out)
    }

    pub fn write(&mut self, z: usize, data: &[f32]) -> Result<()> {
        self.write_rows(z, 1, data)
    }

    /// The byte spans of the rows `y ≡ 0 (mod step)` of a plane: the whole
    /// plane for step 1, else one span a row (rows of `row_len` samples).
    fn spans(&self, step: usize) -> Vec<(usize, usize)> {
        if step == 1 {
            return vec![(0, self.plane_len)];
        }
        let rows = self.plane_len / self.row_len;
        (0..rows)
            .step_by(step)
            .map(|y| (y * self.row_len, self.row_len))
            .collect()
    }

    /// Reads the rows `y ≡ 0 (mod step)` of plane `z` into `out` (other
    /// rows are left as they were).
    pub fn read_rows(&mut self, z: usize, step: usize, out: &mut [f32]) -> Result<()> {
        assert_eq!(out.len(), self.plane_len);
        let at = self.offset(z);
        for (start, len) in self.spans(step) {
            let bytes = &mut self.bytes[..4 * len];
            self.file
                .read_exact_at(bytes, at + 4 * start as u64)
                .map_err(|e| Error::io(&self.path, e))?;
            for (v, b) in out[start..start + len]
                .iter_mut()
                .zip(bytes.chunks_exact(4))
            {
                *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            }
        }
        Ok(())
    }

    /// Writes the rows `y ≡ 0 (mod step)` of `data` as plane `z`'s.
    pub fn write_rows(&mut self, z: usize, step: usize, data: &[f32]) -> Result<()> {
        assert_eq!(data.len(), self.plane_len);
        let at = self.offset(z);
        for (start, len) in self.spans(step) {
            let bytes = &mut self.bytes[..4 * len];
            for (b, v) in bytes.chunks_exact_mut(4).zip(&data[start..start + len]) {
                b.copy_from_slice(&v.to_le_bytes());
            }
            self.file
                .write_all_at(bytes, at + 4 * start as u64)
                .map_err(|e| Error::io(&self.path, e))?;
        }
        Ok(())
    }

    /// Copies every plane into `to` (same shape).
    pub fn copy_into(&mut self, to: &mut PlaneFile) -> Result<()> {
        assert_eq!((self.plane_len, self.planes), (to.plane_len, to.planes));
        let mut buf = vec![0.0f32; self.plane_len];
        for z in 0..self.planes {
            self.read(z, &mut buf)?;
            to.write(z, &buf)?;
        }
        Ok(())
    }
}

impl PlaneIo for PlaneFile {
    fn read_plane(&mut self, z: usize, rows: usize, plane: &mut [f32]) -> Result<()> {
        self.read_rows(z, rows, plane)
    }
    fn write_plane(&mut self, z: usize, rows: usize, plane: &[f32]) -> Result<()> {
        self.write_rows(z, rows, plane)
    }
}

/// A few planes of one file held in memory: the planes a sweep currently
/// needs, loaded on demand and dropped once no longer wanted.
pub struct Window {
    planes: Vec<(usize, Vec<f32>)>,
}

impl Window {
    pub fn new() -> Self {
        Window { planes: Vec::new() }
    }

    /// Holds exactly the planes `wanted` (those inside the file), reading
    /// the rows `y ≡ 0 (mod rows)` of the missing ones from `file` (the
    /// other rows are zero).
    pub fn hold(&mut self, file: &mut PlaneFile, wanted: &[usize], rows: usize) -> Result<()> {
        self.planes.retain(|(z, _)| wanted.contains(z));
        for &z in wanted {
            if z < file.planes() && !self.planes.iter().any(|(q, _)| *q == z) {
                let mut buf = vec![0.0f32; file.plane_len()];
                file.read_rows(z, rows, &mut buf)?;
                self.planes.push((z, buf));
            }
        }
        Ok(())
    }

    /// Plane `z` (held).
    #[inline]
    pub fn get(&self, z: usize) -> &[f32] {
        &self
            .planes
            .iter()
            .find(|(q, _)| *q == z)
            .unwrap_or_else(|| panic!("plane {z} is not held"))
            .1
    }

    pub fn get_mut(&mut self, z: usize) -> &mut Vec<f32> {
        &mut self
            .planes
            .iter_mut()
            .find(|(q, _)| *q == z)
            .unwrap_or_else(|| panic!("plane {z} is not held"))
            .1
    }
}

impl Default for Window {
    fn default() -> Self {
        Self::new()
    }
}
