//! Full-resolution z-planes of a padded grid kept in a file, and the
//! directory of such files beside the store being written.

use super::write_behind::WriteBehind;
use crate::error::{Error, Result};
use crate::wavelet::lifting::PlaneIo;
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
        crate::store::atomic_write::remove_stale_leftovers(output, "spill");
        let name = output
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let path = output.with_file_name(format!(".{name}.spill-{}", std::process::id()));
        std::fs::create_dir_all(&path).map_err(|e| Error::io(&path, e))?;
        Ok(SpillDir { path })
    }

    /// The path of spill file `name` inside the directory.
    pub(crate) fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }
}

impl Drop for SpillDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// `planes` planes of `plane_len` f32 in rows of `row_len`, kept in files.
///
/// Most rows an encode spills hold small integers (the padded input, and in
/// integer mode every coefficient, approximation and value hull), so a row
/// whose every value is an integer that an `i16` holds bit for bit is
/// stored as `i16` in a dense *narrow* file (2 bytes a sample), and any
/// other row as f32 in a sparse *wide* file (4 bytes a sample, pages only
/// where such rows were written). A tag per row says which file holds its
/// current value. That halves the bytes the sweeps move on integer data, so
/// the spill of a 1024³ encode fits the page cache instead of going to disk.
/// Reads return exactly the bits written.
///
/// A plane's rows lie in the files in the order of their 2-adic valuation
/// (row 0, then the odd multiples of the largest power of two, …, the odd
/// rows last), so the rows `y ≡ 0 (mod 2^k)` that a coarse octave's sweep
/// reads and writes are one contiguous run, one system call, not one per
/// row.
pub struct PlaneFile {
    narrow: File,
    wide: File,
    path: PathBuf,
    row_len: usize,
    plane_len: usize,
    planes: usize,
    /// Per row (`z · rows + y`): whether the wide file holds it.
    wide_rows: Vec<bool>,
    /// Per row `y` of a plane, its position in the plane's part of a file.
    position: Vec<usize>,
    /// One plane's bytes, wide and narrow, reused.
    bytes: Vec<u8>,
    narrow_bytes: Vec<u8>,
    /// Writes the planes in the background.
    writer: WriteBehind,
}

/// Writes `data` as little-endian i16 into `out` (2 bytes a value) and
/// returns whether every value survived bit for bit (not `-0.0`, NaN,
/// fractions or values beyond i16). One branch-free pass: rows are written
/// many times per encode.
#[inline]
fn encode_narrow(data: &[f32], out: &mut [u8]) -> bool {
    // Adding 1.5·2^23 puts an integer of magnitude below 2^22 in the low
    // mantissa bits; subtracting it again gives back exactly the values
    // that are integers (−0 comes back as +0, so it stays wide). Plain
    // float and integer arithmetic, so the loop vectorizes.
    const MAGIC: f32 = 12_582_912.0;
    let mut fits = true;
    for (b, &v) in out.chunks_exact_mut(2).zip(data) {
        let t = v + MAGIC;
        let n = t.to_bits().wrapping_sub(MAGIC.to_bits()) as i16;
        fits &= ((t - MAGIC).to_bits() == v.to_bits()) & (-32768.0..=32767.0).contains(&v);
        b.copy_from_slice(&n.to_le_bytes());
    }
    fits
}

/// Each row's position in a plane of `rows` rows: ordered by the 2-adic
/// valuation of `y`, largest first (row 0 first of all), then by `y`, so
/// that the rows at multiples of any power of two come first, together.
fn row_positions(rows: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..rows).collect();
    order.sort_by_key(|&y| (std::cmp::Reverse(y.trailing_zeros()), y));
    let mut position = vec![0; rows];
    for (p, &y) in order.iter().enumerate() {
        position[y] = p;
    }
    position
}

/// A new empty file at `path` for reading and writing (replacing any).
pub(crate) fn create_spill_file(path: &Path) -> Result<File> {
    File::options()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(path)
        .map_err(|e| Error::io(path, e))
}

/// [`create_spill_file`] of `len` bytes of zeros (sparse until written).
fn create_sparse(path: &Path, len: u64) -> Result<File> {
    let file = create_spill_file(path)?;
    file.set_len(len).map_err(|e| Error::io(path, e))?;
    Ok(file)
}

impl PlaneFile {
    /// A new file of zeros: `planes` planes of `plane_len` samples in rows
    /// of `row_len` (`path` for the narrow file, `path.wide` for the wide
    /// one).
    pub fn create(path: PathBuf, row_len: usize, plane_len: usize, planes: usize) -> Result<Self> {
        assert!(row_len > 0 && plane_len.is_multiple_of(row_len));
        let samples = (plane_len * planes) as u64;
        let narrow = create_sparse(&path, 2 * samples)?;
        let mut wide_path = path.clone().into_os_string();
        wide_path.push(".wide");
        let wide = create_sparse(Path::new(&wide_path), 4 * samples)?;
        let writer = WriteBehind::new(&narrow, &wide, planes).map_err(|e| Error::io(&path, e))?;
        Ok(PlaneFile {
            writer,
            narrow,
            wide,
            path,
            row_len,
            plane_len,
            planes,
            wide_rows: vec![false; planes * (plane_len / row_len)],
            position: row_positions(plane_len / row_len),
            bytes: vec![0u8; plane_len * 4],
            narrow_bytes: vec![0u8; plane_len * 2],
        })
    }

    /// Samples per plane.
    pub(crate) fn plane_len(&self) -> usize {
        self.plane_len
    }

    /// Number of planes.
    pub(crate) fn planes(&self) -> usize {
        self.planes
    }

    /// Reads all of plane `z` into `out` (`plane_len` samples).
    pub(crate) fn read(&mut self, z: usize, out: &mut [f32]) -> Result<()> {
        self.read_rows(z, 1, out)
    }

    /// Writes all of plane `z` from `data` (`plane_len` samples).
    pub(crate) fn write(&mut self, z: usize, data: &[f32]) -> Result<()> {
        self.write_rows(z, 1, data)
    }

    /// The rows `y ≡ 0 (mod step)` of plane `z` as runs of consecutive
    /// positions in one file: `(first sample in the file, wide, the run's
    /// rows in file order)`.
    fn runs(&self, z: usize, step: usize) -> Vec<(u64, bool, Vec<usize>)> {
        assert!(z < self.planes, "plane {z} of {}", self.planes);
        let rows = self.plane_len / self.row_len;
        let tags = &self.wide_rows[z * rows..][..rows];
        let mut wanted: Vec<(usize, usize)> = (0..rows)
            .step_by(step)
            .map(|y| (self.position[y], y))
            .collect();
        wanted.sort_unstable();
        let mut runs: Vec<(u64, bool, Vec<usize>)> = Vec::new();
        let mut last = None;
        for (position, y) in wanted {
            match runs.last_mut() {
                Some((_, wide, ys))
                    if last.map(|l| l + 1) == Some(position) && *wide == tags[y] =>
                {
                    ys.push(y)
                }
                _ => {
                    let sample = (z * self.plane_len + position * self.row_len) as u64;
                    runs.push((sample, tags[y], vec![y]));
                }
            }
            last = Some(position);
        }
        runs
    }

    /// Reads the rows `y ≡ 0 (mod step)` of plane `z` into `out` (other
    /// rows are left as they were).
    pub fn read_rows(&mut self, z: usize, step: usize, out: &mut [f32]) -> Result<()> {
        assert_eq!(out.len(), self.plane_len);
        self.writer.wait(z).map_err(|e| Error::io(&self.path, e))?;
        let row_len = self.row_len;
        for (sample, wide, ys) in self.runs(z, step) {
            let (file, size) = if wide {
                (&self.wide, 4)
            } else {
                (&self.narrow, 2)
            };
            let bytes = &mut self.bytes[..size * ys.len() * row_len];
            file.read_exact_at(bytes, size as u64 * sample)
                .map_err(|e| Error::io(&self.path, e))?;
            for (&y, row) in ys.iter().zip(bytes.chunks_exact(size * row_len)) {
                let out = &mut out[y * row_len..(y + 1) * row_len];
                if wide {
                    for (v, b) in out.iter_mut().zip(row.chunks_exact(4)) {
                        *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                    }
                } else {
                    for (v, b) in out.iter_mut().zip(row.chunks_exact(2)) {
                        *v = f32::from(i16::from_le_bytes([b[0], b[1]]));
                    }
                }
            }
        }
        Ok(())
    }

    /// Writes the rows `y ≡ 0 (mod step)` of `data` as plane `z`'s.
    pub fn write_rows(&mut self, z: usize, step: usize, data: &[f32]) -> Result<()> {
        assert_eq!(data.len(), self.plane_len);
        assert!(z < self.planes, "plane {z} of {}", self.planes);
        let rows = self.plane_len / self.row_len;
        let row_len = self.row_len;
        // Every row encoded narrow in one pass; the rows that do not fit
        // are encoded again, wide, below.
        for y in (0..rows).step_by(step) {
            let start = y * row_len;
            let fits = encode_narrow(
                &data[start..start + row_len],
                &mut self.narrow_bytes[2 * start..2 * (start + row_len)],
            );
            self.wide_rows[z * rows + y] = !fits;
        }
        // The runs' bytes in one buffer, written by the background writer.
        let mut buf = self.writer.buffer();
        let mut writes = Vec::new();
        for (sample, wide, ys) in self.runs(z, step) {
            let at = buf.len();
            for y in ys {
                let start = y * row_len;
                if wide {
                    for v in &data[start..start + row_len] {
                        buf.extend_from_slice(&v.to_le_bytes());
                    }
                } else {
                    buf.extend_from_slice(&self.narrow_bytes[2 * start..2 * (start + row_len)]);
                }
            }
            let size = if wide { 4 } else { 2 };
            writes.push((wide, size * sample, at..buf.len()));
        }
        self.writer
            .submit(z, buf, writes)
            .map_err(|e| Error::io(&self.path, e))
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

/// An operation on one plane file (or its slab), run beside others.
pub(crate) type FileOp<'a> = Box<dyn FnOnce() -> Result<()> + Send + 'a>;

/// Runs operations on distinct files at once (each file's own in order):
/// reading and converting planes is work of the CPU, and a sweep's files
/// are independent; the first error, if any.
pub(crate) fn on_each_file(ops: Vec<FileOp<'_>>) -> Result<()> {
    use rayon::prelude::*;
    let results: Vec<Result<()>> = ops.into_par_iter().map(|op| op()).collect();
    results.into_iter().collect()
}

/// Three planes of a plane file side by side, `z − d`, `z`, `z + d` (the
/// stencils' slab, `Planes::Slab`), planes read once as the slab moves on;
/// a plane outside the volume is left as it was (no stencil reads it).
pub struct Slab {
    held: [Option<usize>; 3],
    data: Vec<f32>,
    plane_len: usize,
}

impl Slab {
    /// A slab of three planes of `plane_len` samples.
    pub(crate) fn new(plane_len: usize) -> Self {
        Slab {
            held: [None; 3],
            data: vec![0.0; 3 * plane_len],
            plane_len,
        }
    }

    /// Holds planes `z − d`, `z`, `z + d` of `file` (their rows at
    /// multiples of `rows`), copying those already held.
    pub(crate) fn hold(
        &mut self,
        file: &mut PlaneFile,
        z: usize,
        d: usize,
        rows: usize,
    ) -> Result<()> {
        let n = self.plane_len;
        let wanted = [
            z.checked_sub(d),
            Some(z),
            Some(z + d).filter(|&q| q < file.planes()),
        ];
        for (k, want) in wanted.into_iter().enumerate() {
            let Some(q) = want else {
                self.held[k] = None;
                continue;
            };
            // The tags always name what a slot holds, so a slot found here
            // still holds plane q.
            match self.held.iter().position(|&h| h == Some(q)) {
                Some(m) if m == k => {}
                Some(m) => self.data.copy_within(m * n..(m + 1) * n, k * n),
                None => file.read_rows(q, rows, &mut self.data[k * n..(k + 1) * n])?,
            }
            self.held[k] = Some(q);
        }
        Ok(())
    }

    /// The three planes, `z` at offset `plane_len`.
    #[inline]
    pub(crate) fn data(&self) -> &[f32] {
        &self.data
    }

    /// Plane `z`, to change.
    pub(crate) fn middle_mut(&mut self) -> &mut [f32] {
        &mut self.data[self.plane_len..2 * self.plane_len]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::rng::SplitMix64 as Rng;

    /// A row of random values: small integers, large ones, fractions,
    /// `-0.0`; mostly rows of one kind so both files are used.
    fn random_row(rng: &mut Rng, len: usize) -> Vec<f32> {
        let kind = rng.below(4);
        (0..len)
            .map(|_| match (kind, rng.below(50)) {
                (_, 0) => -0.0,
                (0, _) => rng.below(65536) as f32 - 32768.0,
                (1, _) => rng.below(1000) as f32 + 0.25,
                (2, _) => 40000.0 + rng.below(10) as f32,
                _ => rng.below(256) as f32,
            })
            .collect()
    }

    #[test]
    fn rows_read_back_bit_for_bit_whichever_file_holds_them() {
        let dir = tempfile::tempdir().unwrap();
        let (row_len, rows, planes) = (7, 5, 6);
        let plane_len = row_len * rows;
        let mut file = PlaneFile::create(dir.path().join("p"), row_len, plane_len, planes).unwrap();
        let mut truth = vec![vec![0.0f32; plane_len]; planes];
        let mut rng = Rng::new(7);
        for _ in 0..200 {
            let z = rng.below(planes);
            let step = [1, 2, 3][rng.below(3)];
            let mut data = vec![f32::NAN; plane_len];
            for y in (0..rows).step_by(step) {
                let row = random_row(&mut rng, row_len);
                data[y * row_len..][..row_len].copy_from_slice(&row);
                truth[z][y * row_len..][..row_len].copy_from_slice(&row);
            }
            file.write_rows(z, step, &data).unwrap();
            let z = rng.below(planes);
            let mut out = vec![0.0f32; plane_len];
            file.read(z, &mut out).unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&out), bits(&truth[z]), "plane {z}");
        }
        assert!(file.wide_rows.iter().any(|&w| w) && file.wide_rows.iter().any(|&w| !w));
    }

    /// The rows at multiples of each power of two are the first positions,
    /// so a sweep at that step reads a plane of one file in one run.
    #[test]
    fn rows_at_multiples_of_a_power_of_two_are_one_run() {
        for rows in [1, 2, 5, 9, 16, 17, 33, 513] {
            let position = row_positions(rows);
            let mut seen = position.clone();
            seen.sort_unstable();
            assert_eq!(seen, (0..rows).collect::<Vec<_>>(), "a permutation");
            for k in 0..10 {
                let step = 1 << k;
                let mut at: Vec<usize> = (0..rows).step_by(step).map(|y| position[y]).collect();
                at.sort_unstable();
                assert_eq!(
                    at,
                    (0..rows.div_ceil(step)).collect::<Vec<_>>(),
                    "{rows} {step}"
                );
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let (row_len, rows) = (3, 17);
        let file = PlaneFile::create(dir.path().join("r"), row_len, row_len * rows, 2).unwrap();
        for step in [1, 2, 4, 8, 16, 32] {
            assert_eq!(file.runs(1, step).len(), 1, "step {step}");
        }
    }

    #[test]
    fn only_exact_i16_values_are_narrow() {
        let narrow = |v: f32| {
            let mut b = [0u8; 2];
            encode_narrow(&[v], &mut b).then(|| i16::from_le_bytes(b))
        };
        assert_eq!(narrow(-32768.0), Some(i16::MIN));
        assert_eq!(narrow(255.0), Some(255));
        for v in [-0.0, 0.5, 32768.0, -32769.0, f32::NAN, f32::INFINITY] {
            assert_eq!(narrow(v), None, "{v}");
        }
        // The direct definition (an i16 that converts back to the same
        // bits) on integers, near-integers and values past the magic
        // constant's range.
        let direct = |v: f32| {
            let n = v as i16;
            (f32::from(n).to_bits() == v.to_bits()).then_some(n)
        };
        let mut rng = Rng::new(3);
        let mut values = vec![
            4194304.0,
            4194303.5,
            8388608.0,
            12582912.0,
            -12582912.0,
            1e30,
            -1e-30,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE,
        ];
        for _ in 0..20000 {
            let n = rng.below(80000) as f32 - 40000.0;
            values.push(n);
            values.push(n + [0.5, 0.25, 1e-3, -1e-3][rng.below(4)]);
            values.push(f32::from_bits(rng.below(u32::MAX as usize) as u32));
        }
        for v in values {
            assert_eq!(narrow(v), direct(v), "{v} ({:#x})", v.to_bits());
        }
    }
}
