//! Encoding volumes larger than memory (DESIGN §7, "encoding streams"): the
//! input is read slice by slice, padded into full-resolution z-planes in a
//! spill file, and every later step is a sweep over those planes holding a
//! few of them at a time:
//!
//! 1. the wavelet transform, octave by octave, with the in-memory passes
//!    and kernels on a ring of planes (`wavelet::lifting::encode_octave_streamed`);
//! 2. the coefficient chunks of every level, gathered brick layer by brick
//!    layer ([`gather`]) and handed to the `pack` sink: raw chunks at
//!    their final offsets in a payload file, compressed chunks encoded as
//!    their brick group completes and appended to a spill file;
//! 3. the diamond metadata, level by level, as `DiamondMeta::compute_exact`
//!    does it in memory ([`meta`]), then its quantization grids from the
//!    hull of all entries, then its chunks;
//! 4. the header, then header and chunks (in store order) copied into the
//!    store under a temporary name, renamed over the target at the very end
//!    ([`crate::store::atomic_write`]).
//!
//! Every value is computed by the same functions from the same inputs as
//! in memory, so the store is bit for bit the one
//! [`crate::store::write_store`] writes for the in-memory encoding (tested).
//! Memory: at most [`PLANES_HELD`] full-resolution planes plus the brick
//! buffers of step 2 (bounded by the memory limit), independent of the
//! depth. Disk: five arrays of the padded size in the spill directory
//! beside the output (removed afterwards, also on errors), 2 bytes a
//! sample where a row holds integers an i16 holds, else 4
//! ([`planes::PlaneFile`]), plus the chunks.

mod file_slices;
pub mod gather;
mod integer_sweep;
pub mod meta;
mod pack;
pub mod planes;
mod write_behind;

use crate::diamond::bounds::{EntryCoder, MetaHull, Quantization, META_CODE_BYTES};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use crate::store::atomic_write::write_atomically;
use crate::store::format::{
    build_header, section_order, ChunkSummary, Part, SectionSummary, StoreOptions, StoreSummary,
    VolumeFacts,
};
use crate::store::layout::{level_chunks, LevelGrid};
use crate::wavelet::lattice::{mirror_index, Lattice};
use crate::wavelet::lifting::{self, PlaneIo};
use crate::wavelet::transform::Transform;
pub use file_slices::FileSlices;
use gather::{gather_level, Coefficients, EntrySource};
use meta::{canonical_level0, MetaFiles};
use pack::ChunkSink;
use planes::{PlaneFile, SpillDir};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

/// The most full-resolution planes the streamed encoder holds at once: the
/// metadata's nesting sweep (three planes of five arrays, plus scratch)
/// and the buffers of the five spill files' background writers.
pub const PLANES_HELD: usize = 18 + 5 * write_behind::BUFFERS;

/// The default memory limit of encoding: 256 MiB.
pub const DEFAULT_MEMORY_LIMIT: usize = 256 << 20;

/// A volume read one z-slice at a time.
pub trait SliceSource {
    /// Samples per axis `[x, y, z]`.
    fn dims(&self) -> [usize; 3];
    /// The type the samples had in their file.
    fn sample_type(&self) -> SampleType;
    /// World size of one voxel step per axis.
    fn spacing(&self) -> [f64; 3];
    /// World position of sample (0, 0, 0).
    fn origin(&self) -> [f64; 3];
    /// The next slice (`dims[0]·dims[1]` samples, x fastest), slices in z
    /// order.
    fn read_slice(&mut self, out: &mut [f32]) -> Result<()>;
}

/// A slice source with another spacing: the user's `--spacing` over the one
/// a file declares.
pub struct WithSpacing<'a> {
    /// The slices.
    pub source: &'a mut dyn SliceSource,
    /// The spacing to report instead of the source's.
    pub spacing: [f64; 3],
}

impl SliceSource for WithSpacing<'_> {
    fn dims(&self) -> [usize; 3] {
        self.source.dims()
    }
    fn sample_type(&self) -> SampleType {
        self.source.sample_type()
    }
    fn spacing(&self) -> [f64; 3] {
        self.spacing
    }
    fn origin(&self) -> [f64; 3] {
        self.source.origin()
    }
    fn read_slice(&mut self, out: &mut [f32]) -> Result<()> {
        self.source.read_slice(out)
    }
}

/// The slices of a volume in memory.
pub struct VolumeSlices<'a> {
    volume: &'a Volume,
    z: usize,
}

impl<'a> VolumeSlices<'a> {
    /// The slices of `volume`, from z = 0.
    pub fn new(volume: &'a Volume) -> Self {
        VolumeSlices { volume, z: 0 }
    }
}

impl SliceSource for VolumeSlices<'_> {
    fn dims(&self) -> [usize; 3] {
        self.volume.dims
    }
    fn sample_type(&self) -> SampleType {
        self.volume.sample_type
    }
    fn spacing(&self) -> [f64; 3] {
        self.volume.spacing
    }
    fn origin(&self) -> [f64; 3] {
        self.volume.origin
    }
    fn read_slice(&mut self, out: &mut [f32]) -> Result<()> {
        let n = self.volume.dims[0] * self.volume.dims[1];
        out.copy_from_slice(&self.volume.data[self.z * n..][..n]);
        self.z += 1;
        Ok(())
    }
}

/// The slices of a raw file ([`crate::input::RawSpec`]), read as they are
/// needed: the same checks as [`crate::input::raw::read_raw`] (exact size,
/// finite floats), slice by slice.
pub struct RawSlices {
    reader: BufReader<File>,
    path: PathBuf,
    spec: crate::input::RawSpec,
    z: usize,
    bytes: Vec<u8>,
}

impl RawSlices {
    /// Opens the raw file at `path`, checking that its size matches `spec`.
    pub fn open(path: &Path, spec: &crate::input::RawSpec) -> Result<Self> {
        let expected = crate::input::byte_count(path, spec.dims, spec.sample_type)?;
        let file = crate::regular_file::open(path)?;
        let actual = file.metadata().map_err(|e| Error::io(path, e))?.len();
        if actual != expected as u64 {
            return Err(Error::format(
                path,
                crate::input::size_mismatch(
                    "raw file",
                    spec.dims,
                    spec.sample_type,
                    expected as u64,
                    actual,
                ),
            ));
        }
        if spec.spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(Error::format(
                path,
                "every spacing must be a positive finite number",
            ));
        }
        Ok(RawSlices {
            reader: BufReader::with_capacity(1 << 20, file),
            path: path.to_path_buf(),
            spec: *spec,
            z: 0,
            bytes: Vec::new(),
        })
    }
}

impl SliceSource for RawSlices {
    fn dims(&self) -> [usize; 3] {
        self.spec.dims
    }
    fn sample_type(&self) -> SampleType {
        self.spec.sample_type
    }
    fn spacing(&self) -> [f64; 3] {
        self.spec.spacing
    }
    fn origin(&self) -> [f64; 3] {
        [0.0; 3]
    }
    fn read_slice(&mut self, out: &mut [f32]) -> Result<()> {
        let ty = self.spec.sample_type;
        self.bytes.resize(out.len() * ty.bytes(), 0);
        self.reader.read_exact(&mut self.bytes).map_err(|e| {
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                Error::format(&self.path, format!("truncated in slice z = {}", self.z))
            } else {
                Error::io(&self.path, e)
            }
        })?;
        let data = crate::input::decode_samples(&self.bytes, ty, self.spec.big_endian);
        crate::input::check_finite_from(&self.path, self.spec.dims, &data, self.z)?;
        out.copy_from_slice(&data);
        self.z += 1;
        Ok(())
    }
}

/// Bytes the in-memory encoder needs for `dims`, to choose between the two
/// encoders: the volume (4 B a voxel), the coefficients (4 B a padded
/// voxel), the metadata's working arrays (7 f32 arrays) and its quantized
/// codes (5 B), rounded up to 48 B a padded voxel (256³ peaked at 747 MiB
/// RSS, 46 B a padded voxel).
pub fn in_memory_bytes(lattice: &Lattice) -> usize {
    let n = lattice.padded_len();
    let original: usize = lattice.dims.iter().product();
    4 * original + 48 * n
}

/// Bytes the streamed encoder holds for `lattice`, brick buffers aside.
pub fn streamed_bytes(lattice: &Lattice) -> usize {
    PLANES_HELD * 4 * lattice.padded[0] * lattice.padded[1]
}

/// Progress of a streamed encode: planes processed out of an estimate.
pub struct Progress<'a> {
    done: u64,
    total: u64,
    report: &'a mut dyn FnMut(u64, u64),
}

impl Progress<'_> {
    fn tick(&mut self) {
        self.done += 1;
        (self.report)(self.done.min(self.total), self.total);
    }
}

/// The planes an encode sweeps: the work estimate for the progress bar.
fn work(lattice: &Lattice) -> u64 {
    let pz = lattice.padded[2] as u64;
    let octave_planes = |o: u32| (pz - 1) / (1u64 << o) + 1;
    let mut total = pz; // reading
    for o in 0..lattice.octaves {
        total += octave_planes(o);
    }
    for level in 1..=lattice.finest_level() {
        let o = lattice.level_step(level).octave;
        // Own errors, decoding, nesting.
        total += 3 * octave_planes(o);
    }
    total
}

/// A plane sink that counts the planes written.
struct Counted<'a, 'b> {
    file: &'a mut PlaneFile,
    progress: &'a mut Progress<'b>,
}

impl PlaneIo for Counted<'_, '_> {
    fn read_plane(&mut self, z: usize, rows: usize, plane: &mut [f32]) -> Result<()> {
        self.file.read_rows(z, rows, plane)
    }
    fn write_plane(&mut self, z: usize, rows: usize, plane: &[f32]) -> Result<()> {
        self.progress.tick();
        self.file.write_rows(z, rows, plane)
    }
}

/// Diamond metadata codes from the nested bounds' plane files.
struct Codes<'a> {
    files: &'a mut MetaFiles,
    lattice: Lattice,
    coder: EntryCoder,
    e: Vec<f32>,
    lo: Vec<f32>,
    hi: Vec<f32>,
}

impl EntrySource for Codes<'_> {
    fn bytes(&self) -> usize {
        META_CODE_BYTES
    }
    fn load(&mut self, z: usize) -> Result<()> {
        let n = self.files.e.plane_len();
        for v in [&mut self.e, &mut self.lo, &mut self.hi] {
            v.resize(n, 0.0);
        }
        let files = &mut *self.files;
        let (e, lo, hi) = (&mut self.e, &mut self.lo, &mut self.hi);
        planes::on_each_file(vec![
            Box::new(|| files.e.read(z, e)),
            Box::new(|| files.a.read(z, lo)),
            Box::new(|| files.rh.read(z, hi)),
        ])?;
        canonical_level0(&self.lattice, z, &mut self.e, &mut self.lo, &mut self.hi);
        Ok(())
    }
    fn put(&self, i: usize, out: &mut [u8]) {
        out.copy_from_slice(&self.coder.code(self.e[i], self.lo[i], self.hi[i]));
    }
}

/// Encodes the volume `source` delivers into the store `output` with a
/// bounded working set (see the module docs): the same bytes as
/// [`crate::store::write_store`] of the in-memory encoding. `progress(done,
/// total)` is called as planes are processed. Fails, before reading
/// anything, when `memory_limit` is below what the plane windows need.
pub fn encode_to_store(
    source: &mut dyn SliceSource,
    octaves: Option<u32>,
    output: &Path,
    memory_limit: usize,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<StoreSummary> {
    encode_to_store_with(
        source,
        octaves,
        output,
        memory_limit,
        Transform::F32,
        StoreOptions::default(),
        progress,
    )
}

/// [`encode_to_store`] with the lifting arithmetic `transform` (the
/// integer one needs u8/u16/i16 samples holding integers, checked slice by
/// slice) and the chunk encoding of `options`. Compressed chunks are
/// packed from the raw payload at the end (`pack`).
pub fn encode_to_store_with(
    source: &mut dyn SliceSource,
    octaves: Option<u32>,
    output: &Path,
    memory_limit: usize,
    transform: Transform,
    options: StoreOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<StoreSummary> {
    if !transform.supports(source.sample_type()) {
        return Err(Error::invalid(format!(
            "{}: the {} transform needs u8, u16 or i16 samples, not {}",
            output.display(),
            transform.name(),
            source.sample_type().name()
        )));
    }
    let dims = source.dims();
    let lattice = Lattice::with_octaves(dims, octaves)?;
    let held = streamed_bytes(&lattice);
    if held > memory_limit {
        return Err(Error::invalid(format!(
            "a memory limit of {} MiB is too small for planes of {}x{} samples: streaming \
             holds {PLANES_HELD} of them ({} MiB)",
            memory_limit >> 20,
            lattice.padded[0],
            lattice.padded[1],
            held.div_ceil(1 << 20)
        )));
    }
    let budget = (memory_limit - held).max(4096);
    let progress = Progress {
        done: 0,
        total: work(&lattice),
        report: progress,
    };
    let spill = SpillDir::beside(output)?;
    encode_spilled(
        source,
        lattice,
        output,
        (transform, options),
        budget,
        progress,
        &spill,
    )
    .map_err(|e| full_disk_context(e, output, spill_bytes(&lattice)))
}

/// Bytes the spill files of `lattice` take at most: five arrays of 2 bytes
/// a sample, the error array's 4 more (its values are not integers), the
/// coefficient and metadata chunks.
fn spill_bytes(lattice: &Lattice) -> u64 {
    lattice.padded_len() as u64 * (5 * 2 + 4 + 4 + 5)
}

/// A full disk met by a spill file, said as the user needs it: where the
/// space ran out and how much a streamed encode needs beside the output.
fn full_disk_context(e: Error, output: &Path, needed: u64) -> Error {
    match e {
        Error::Io { path, source } if source.kind() == std::io::ErrorKind::StorageFull => {
            let message = format!(
                "{source} (in the spill file {}; a streamed encode needs up to {:.1} GB free beside \
                 the output)",
                path.display(),
                needed as f64 / 1e9
            );
            Error::io(output, std::io::Error::new(source.kind(), message))
        }
        e => e,
    }
}

/// The body of [`encode_to_store_with`] once its spill directory exists.
fn encode_spilled(
    source: &mut dyn SliceSource,
    lattice: Lattice,
    output: &Path,
    (transform, options): (Transform, StoreOptions),
    budget: usize,
    mut progress: Progress,
    spill: &SpillDir,
) -> Result<StoreSummary> {
    let [px, py, pz] = lattice.padded;
    let plane_len = px * py;
    let new_file = |name: &str| PlaneFile::create(spill.file(name), px, plane_len, pz);

    // Read and pad.
    let mut a = new_file("values")?;
    let integers = transform == Transform::Integer;
    let value_range = read_padded(source, &lattice, &mut a, integers, &mut progress)?;
    if transform == Transform::Integer && !(value_range.0 >= -65535.0 && value_range.1 <= 65535.0) {
        return Err(Error::invalid(format!(
            "{}: the integer transform needs samples within 16 bits, found {} … {}",
            output.display(),
            value_range.0,
            value_range.1
        )));
    }

    // Transform.
    for octave in 0..lattice.octaves {
        let mut io = Counted {
            file: &mut a,
            progress: &mut progress,
        };
        match transform {
            Transform::F32 => lifting::encode_octave_streamed(&lattice, &mut io, octave)?,
            Transform::Integer => integer_sweep::encode_octave_streamed(&lattice, &mut io, octave)?,
        }
    }

    // The payload: raw chunks at their final offsets, or compressed chunks
    // as they complete (see [`pack`]).
    let order = section_order(&lattice);
    let (coefficient_encoding, diamond_encoding) = options.encodings(transform);
    let mut sink = if options.compress {
        let counts: Vec<usize> = order
            .iter()
            .map(|&(level, _)| LevelGrid::new(&lattice, level).chunk_count())
            .collect();
        ChunkSink::packed(
            spill.file("packed"),
            &counts,
            (coefficient_encoding, diamond_encoding),
            options.zstd_level,
        )?
    } else {
        let mut offsets: Vec<Vec<u64>> = Vec::with_capacity(order.len());
        let mut at = 0u64;
        for &(level, part) in &order {
            let mut v = Vec::new();
            for c in level_chunks(&lattice, level) {
                v.push(at);
                at += c.vertex_count as u64 * part.vertex_bytes();
            }
            offsets.push(v);
        }
        ChunkSink::raw(spill.file("payload"), offsets)?
    };
    let mut sections: Vec<SectionSummary> = order
        .iter()
        .map(|&(level, part)| SectionSummary {
            level,
            part,
            chunks: Vec::new(),
        })
        .collect();
    for (s, section) in sections.iter_mut().enumerate() {
        if section.part == Part::Coefficients {
            let mut src = Coefficients {
                file: &mut a,
                plane: Vec::new(),
            };
            section.chunks = gather_level(
                &lattice,
                section.level,
                &mut src,
                &mut sink,
                (s, section.part),
                budget,
            )?;
        }
    }

    // Diamond metadata, pass 1: decode level by level.
    let mut hl = new_file("hull-lo")?;
    let mut hh = new_file("hull-hi")?;
    a.copy_into(&mut hl)?;
    a.copy_into(&mut hh)?;
    let mut files = MetaFiles {
        a,
        e: new_file("error")?,
        hl,
        hh,
        rh: new_file("range-hi")?,
    };
    let spacing = source.spacing();
    for level in 1..=lattice.finest_level() {
        let mut tick = || progress.tick();
        meta::decode_level_with_bounds(&lattice, spacing, level, transform, &mut files, &mut tick)?;
    }
    // Pass 2: nest, finest level first (every child is nested before its
    // parent reads it), the hull of the nested bounds on the way.
    let mut hull = MetaHull::empty();
    for level in (1..=lattice.finest_level()).rev() {
        let mut tick = || progress.tick();
        let level_hull = meta::nest_level(&lattice, level, &mut files, &mut tick)?;
        hull = MetaHull::join(hull, level_hull);
    }
    let quant = Quantization::fit_hull(hull);
    let quant = match transform {
        Transform::F32 => quant,
        Transform::Integer => quant.with_integer_grid(),
    };
    let mut codes = Codes {
        files: &mut files,
        lattice,
        coder: EntryCoder::new(quant),
        e: Vec::new(),
        lo: Vec::new(),
        hi: Vec::new(),
    };
    for (s, section) in sections.iter_mut().enumerate() {
        if section.part == Part::Diamonds {
            section.chunks = gather_level(
                &lattice,
                section.level,
                &mut codes,
                &mut sink,
                (s, section.part),
                budget,
            )?;
        }
    }
    debug_assert!(sections
        .iter()
        .all(|s| s.chunks.iter().all(|c: &ChunkSummary| c.vertices > 0)));
    drop(files);

    // Header, then header and payload under a temporary name, renamed.
    let facts = VolumeFacts {
        lattice,
        spacing,
        origin: source.origin(),
        sample_type: source.sample_type(),
        value_range,
        transform,
        coefficient_encoding,
        diamond_encoding,
    };
    let header = build_header(output, &facts, quant, &sections)?;
    let expected: u64 = sections
        .iter()
        .flat_map(|s| &s.chunks)
        .map(|c| c.length)
        .sum();
    let chunks: Vec<Vec<ChunkSummary>> = sections.into_iter().map(|s| s.chunks).collect();
    write_atomically(output, |w| {
        std::io::Write::write_all(w, &header.prefix)?;
        let copied = sink.copy_payload(&chunks, w)?;
        if copied != expected {
            return Err(std::io::Error::other(format!(
                "{}: the payload has {copied} bytes, expected {expected}",
                sink.path().display()
            )));
        }
        Ok(())
    })?;
    Ok(header.summary)
}

/// Reads the slices of `source` into padded planes of `a` (mirror padding
/// as [`crate::wavelet::lattice::pad_with_range`]) and returns the value range of
/// the original samples.
fn read_padded(
    source: &mut dyn SliceSource,
    lattice: &Lattice,
    a: &mut PlaneFile,
    integers: bool,
    progress: &mut Progress,
) -> Result<(f32, f32)> {
    let [nx, ny, nz] = lattice.dims;
    let [px, py, pz] = lattice.padded;
    let mx: Vec<usize> = (nx..px).map(|j| mirror_index(j, nx)).collect();
    let mut slice = vec![0.0f32; nx * ny];
    let mut plane = vec![0.0f32; px * py];
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for z in 0..pz {
        if z < nz {
            source.read_slice(&mut slice)?;
            if !integers {
                crate::limits::check_f32_samples(&slice, &format!(" in slice z = {z}"))?;
            }
            if integers {
                if let Some(v) = slice.iter().find(|v| v.fract() != 0.0) {
                    return Err(Error::invalid(format!(
                        "the integer transform needs integer samples, found {v} in slice z = {z}"
                    )));
                }
            }
            for y in 0..py {
                let sy = mirror_index(y, ny);
                let src = &slice[nx * sy..][..nx];
                let row = &mut plane[px * y..][..px];
                row[..nx].copy_from_slice(src);
                for (dst, &ix) in row[nx..].iter_mut().zip(&mx) {
                    *dst = src[ix];
                }
            }
            (lo, hi) = crate::input::volume::min_max(&slice, (lo, hi));
        } else {
            // A mirrored plane: a copy of a padded plane already written.
            a.read(mirror_index(z, nz), &mut plane)?;
        }
        a.write(z, &plane)?;
        progress.tick();
    }
    Ok((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Error as IoError, ErrorKind};

    #[test]
    fn a_full_disk_in_a_spill_file_names_the_output_and_the_space_needed() {
        let spill = Path::new("/data/.out.tlod.spill-7/values");
        let full = Error::io(spill, IoError::from(ErrorKind::StorageFull));
        let said = full_disk_context(full, Path::new("/data/out.tlod"), 3_200_000_000).to_string();
        assert!(said.starts_with("/data/out.tlod: "), "{said}");
        assert!(said.contains("/data/.out.tlod.spill-7/values"), "{said}");
        assert!(said.contains("up to 3.2 GB free"), "{said}");
        // Any other error is left as it was.
        let missing = Error::io(
            Path::new("/data/in.raw"),
            IoError::from(ErrorKind::NotFound),
        );
        let said = full_disk_context(missing, Path::new("/data/out.tlod"), 1).to_string();
        assert!(said.starts_with("/data/in.raw: "), "{said}");
        assert!(!said.contains("GB"), "{said}");
    }
}
