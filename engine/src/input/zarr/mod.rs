//! Zarr arrays and OME-Zarr images (cargo feature `zarr`): a folder named
//! `*.zarr`, or one holding `.zarray`, `.zgroup`, `.zattrs` or `zarr.json`.
//!
//! - [`read_zarr`] reads the selected array whole into a [`Volume`];
//! - the streamed encoder reads it a z-slab of chunks at a time
//!   (`open_sample_stream`: the slab at most an eighth of the memory limit
//!   deep, at least one slice; a chunk taller than the slab is decoded once
//!   for every slab it spans).
//!
//! **Accepted.** Zarr v2 (`.zarray`, with `.zattrs`; groups `.zgroup`):
//! C or F order, dimension separator `.` or `/`, compressor none, `zlib`,
//! `gzip`, `zstd` or `blosc`, no filters. Zarr v3 (`zarr.json`, node type
//! array or group): a regular chunk grid, chunk keys `default` (`c/0/0/0`)
//! or `v2` with either separator, codecs `transpose`, `bytes` (either
//! endian), then `gzip`, `zstd` and `blosc`; or `sharding_indexed` alone,
//! its inner chunks coded by such a chain and its index (little-endian
//! `bytes`, with or without `crc32c`, checked) at the end or the start of
//! each shard file: a sharded array is read as its grid of inner chunks.
//! Blosc chunks (Blosc1 frames, decoded in Rust) may be compressed with
//! lz4, lz4hc, zstd or zlib and byte-shuffled, bit-shuffled or not. Data
//! types uint8, uint16, int16 and float32, and uint32, int32 and float64
//! read as float32 (rounded to the nearest; [`Volume::conversion`] says
//! so), either byte order. Chunks (or inner chunks) that are not stored
//! hold the fill value (`null` is 0).
//!
//! **Refused**, naming the file: other data types (int8, uint64, complex,
//! …), filters, Blosc chunks compressed with blosclz or snappy, Blosc2
//! frames, any other codec, sharding inside sharding or with codecs beside
//! it, storage transformers, irregular chunk grids, chunks over 1 GiB
//! decoded, a chunk whose file is not a regular file or does not decode to
//! exactly its chunk's bytes (too short or too long: decompression stops
//! one byte past the chunk's size), a shard whose index is truncated, fails
//! its checksum or points past the file, a missing chunk whose fill value
//! is not finite, a volume (or streamed slab) larger than can be allocated,
//! and metadata that is not valid JSON or lacks a required field.
//!
//! **Which array.** A group's array is its first OME-NGFF multiscale's
//! first dataset (the full resolution), `multiscales` of `.zattrs` (NGFF
//! 0.4) or of `attributes.ome` in `zarr.json` (0.5); `dataset` of an
//! [`ArraySelection`] names another, a path relative to the group (a
//! group it names is resolved the same way: `0` of a bioformats2raw
//! layout). A group without multiscales needs the dataset named. Paths
//! with `..`, `.` or empty parts, or starting with `/`, are refused.
//!
//! **Axes.** From the multiscale's `axes`, else v3 `dimension_names`, else
//! by rank (`t c z y x`, `c z y x`, `z y x`, `y x`). The trailing two or
//! three space axes are y, x or z, y, x (a 2-D image is one slice); a
//! `channel` and a `time` axis are fixed at the selection's channel and
//! timepoint (0 unless chosen, refused out of range); any other axis must
//! have one element. Without axes typed as space, the last three (or two)
//! axes are the space axes.
//!
//! **Spacing and origin.** The scale and translation of the dataset's
//! `coordinateTransformations`, then of the multiscale's, for x, y and z
//! (1 and 0 where there are none, and for arrays not listed in a
//! multiscale), in the axes' own units (not converted, as for the other
//! formats). An array named directly takes them from the multiscales of
//! the group folder around it, if it is listed there.

mod blosc;
mod codecs;
mod metadata;
mod ngff;

use super::{is_zarr_folder, quoted, voxel_count, ArraySelection, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::{SampleType, Volume};
use metadata::{read_node, ArrayMeta, Node};
use ngff::{Affine, Axis, AxisKind, Multiscale};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Reads the array `selection` picks in the Zarr folder `path` as a
/// volume (see the module documentation).
pub fn read_zarr(path: &Path, selection: &ArraySelection) -> Result<Volume> {
    let mut slabs = Slabs::open(path, selection, usize::MAX)?;
    let [nx, ny, nz] = slabs.dims;
    let n = voxel_count(path, slabs.dims)?;
    // Chunks not stored cost nothing on disk: a small folder can describe
    // a volume larger than memory, refused here rather than aborting.
    let mut data = Vec::new();
    data.try_reserve_exact(n).map_err(|_| {
        Error::format(
            path,
            format!(
                "the array of {nx}x{ny}x{nz} samples needs {} MiB as f32, more than can be \
                 allocated",
                (n as u64 * 4) >> 20
            ),
        )
    })?;
    data.resize(n, 0.0f32);
    while slabs.z < nz {
        let z0 = slabs.z;
        let slices = slabs.next_slab()?;
        let samples = super::decode_samples(&slabs.bytes, slabs.meta.dtype.sample_type(), false);
        data[z0 * nx * ny..(z0 + slices) * nx * ny].copy_from_slice(&samples);
    }
    let mut volume = super::volume_from_samples(
        path,
        slabs.dims,
        slabs.meta.dtype.sample_type(),
        data,
        slabs.spacing,
        slabs.origin,
    )?;
    volume.conversion = slabs.meta.dtype.conversion();
    Ok(volume)
}

/// Opens the array `selection` picks in the Zarr folder `path` for reading
/// slice by slice, a slab of at most `memory_limit / 8` bytes at a time.
pub(crate) fn open_sample_stream(
    path: &Path,
    selection: &ArraySelection,
    memory_limit: usize,
) -> Result<SampleStream> {
    let slabs = Slabs::open(path, selection, memory_limit / 8)?;
    Ok(SampleStream {
        dims: slabs.dims,
        disk_type: slabs.meta.dtype.sample_type(),
        volume_type: slabs.meta.dtype.sample_type(),
        conversion: slabs.meta.dtype.conversion(),
        big_endian: false,
        spacing: slabs.spacing,
        origin: slabs.origin,
        scale: None,
        data_path: path.to_path_buf(),
        reader: Box::new(SlabReader { slabs, at: 0 }),
        compressed: false,
        what: "Zarr samples".into(),
    })
}

/// `text` as a relative path inside a Zarr group (`what` it is, for
/// messages of `file`): parts that are not empty, `.` or `..`.
fn relative_parts(file: &Path, text: &str, what: &str) -> Result<Vec<String>> {
    let trimmed = text.trim_end_matches('/');
    let parts: Vec<&str> = trimmed.split('/').collect();
    let bad = trimmed.is_empty()
        || text.starts_with('/')
        || parts
            .iter()
            .any(|p| p.is_empty() || *p == "." || *p == ".." || p.contains(['\\', '\0']));
    if bad {
        return Err(Error::format(
            file,
            format!(
                "{what} {}: a path inside the group is needed (parts separated by /, none of \
                 them empty, . or ..)",
                quoted(text)
            ),
        ));
    }
    Ok(parts.into_iter().map(str::to_string).collect())
}

fn join(root: &Path, parts: &[String]) -> PathBuf {
    parts
        .iter()
        .fold(root.to_path_buf(), |p, part| p.join(part))
}

/// The dataset a group holds by default: its first multiscale's first.
fn default_dataset(
    dir: &Path,
    file: &Path,
    attributes: &serde_json::Map<String, serde_json::Value>,
) -> Result<Vec<String>> {
    if let Some(m) = ngff::multiscales(file, attributes)?.first() {
        return relative_parts(file, &m.datasets[0].0, "the multiscale dataset path");
    }
    // bioformats2raw: the images are the groups 0, 1, … of the root.
    let layout =
        |a: &serde_json::Map<String, serde_json::Value>| a.contains_key("bioformats2raw.layout");
    let v3_layout = attributes
        .get("ome")
        .and_then(|o| o.as_object())
        .is_some_and(layout);
    if (layout(attributes) || v3_layout) && dir.join("0").is_dir() {
        return Ok(vec!["0".into()]);
    }
    let mut children: Vec<String> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok())
        .filter(|e| is_zarr_folder(&e.path()))
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    children.sort();
    let found = match children.len() {
        0 => "it holds no arrays or groups".to_string(),
        n => format!(
            "it holds {}{}",
            children
                .iter()
                .take(5)
                .map(|c| quoted(c))
                .collect::<Vec<_>>()
                .join(", "),
            if n > 5 { ", …" } else { "" }
        ),
    };
    Err(Error::format(
        dir,
        format!(
            "is a Zarr group without OME-NGFF multiscales: choose one of its arrays with \
             --dataset PATH ({found})"
        ),
    ))
}

/// The array at `root` or, for a group, its default dataset or `dataset`;
/// with the parts of its path below `root`.
fn find_array(root: &Path, dataset: Option<&str>) -> Result<(ArrayMeta, Vec<String>)> {
    let (file, attributes) = match read_node(root)? {
        Node::Array(meta) => {
            return match dataset {
                None => Ok((meta, Vec::new())),
                Some(d) => Err(Error::format(
                    root,
                    format!(
                        "is a Zarr array, not a group: there is no dataset {} inside it",
                        quoted(d)
                    ),
                )),
            }
        }
        Node::Group { file, attributes } => (file, attributes),
    };
    let mut parts = match dataset {
        Some(d) => relative_parts(root, d, "dataset")?,
        None => default_dataset(root, &file, &attributes)?,
    };
    let missing = |dir: &Path, parts: &[String]| {
        Error::format(
            dir,
            format!(
                "the group has no array or group {}",
                quoted(&parts.join("/"))
            ),
        )
    };
    let mut dir = join(root, &parts);
    if !dir.is_dir() {
        return Err(missing(root, &parts));
    }
    // A dataset that is a group (a bioformats2raw image): its default.
    for _ in 0..2 {
        match read_node(&dir)? {
            Node::Array(meta) => return Ok((meta, parts)),
            Node::Group { file, attributes } => {
                let more = default_dataset(&dir, &file, &attributes)?;
                let next = join(&dir, &more);
                if !next.is_dir() {
                    return Err(missing(&dir, &more));
                }
                parts.extend(more);
                dir = next;
            }
        }
    }
    Err(Error::format(
        &dir,
        "is a group: groups nested this deep are not searched for their image",
    ))
}

/// The multiscale listing the array at `root`/`parts` and the dataset's
/// index there: of the nearest group above it inside `root`, or for an
/// array named directly, of the group folder around it.
fn listing(root: &Path, parts: &[String]) -> Result<Option<(PathBuf, Multiscale, usize)>> {
    let lookup = |group: &Path, rel: &str| -> Result<Option<(PathBuf, Multiscale, usize)>> {
        let Node::Group { file, attributes } = read_node(group)? else {
            return Ok(None);
        };
        for m in ngff::multiscales(&file, &attributes)? {
            if let Some(i) = m.datasets.iter().position(|(p, _)| p == rel) {
                return Ok(Some((file, m, i)));
            }
        }
        Ok(None)
    };
    if parts.is_empty() {
        // Errors of a folder the user did not name are not this array's.
        let (Some(parent), Some(name)) = (root.parent(), root.file_name()) else {
            return Ok(None);
        };
        let parent = if parent.as_os_str().is_empty() {
            Path::new(".")
        } else {
            parent
        };
        if !is_zarr_folder(parent) {
            return Ok(None);
        }
        return Ok(lookup(parent, &name.to_string_lossy()).unwrap_or(None));
    }
    for k in (0..parts.len()).rev() {
        let group = join(root, &parts[..k]);
        if let Some(found) = lookup(&group, &parts[k..].join("/"))? {
            return Ok(Some(found));
        }
    }
    Ok(None)
}

/// Where the volume's axes are in the array, and the index of every other
/// axis.
struct Layout {
    /// The array axes of x, y and z (`None`: a 2-D image, one slice).
    x: usize,
    y: usize,
    z: Option<usize>,
    /// The fixed index of each array axis (0 for the space axes).
    fixed: Vec<u64>,
}

/// The axes of `meta`: from the multiscale, the dimension names or the
/// rank.
fn axes_of(meta: &ArrayMeta, listed: Option<&(PathBuf, Multiscale, usize)>) -> Result<Vec<Axis>> {
    let n = meta.shape.len();
    if let Some((file, m, _)) = listed {
        if let Some(axes) = &m.axes {
            if axes.len() != n {
                return Err(Error::format(
                    file,
                    format!(
                        "the multiscale lists {} axes but the array {} has {n}",
                        axes.len(),
                        meta.file.display()
                    ),
                ));
            }
            return Ok(axes.clone());
        }
    }
    if let Some(names) = &meta.dimension_names {
        return Ok(names.iter().map(|n| Axis::named(n)).collect());
    }
    let names: &[&str] = match n {
        2 => &["y", "x"],
        3 => &["z", "y", "x"],
        4 => &["c", "z", "y", "x"],
        _ => &["t", "c", "z", "y", "x"],
    };
    let mut axes: Vec<Axis> = names.iter().map(|n| Axis::named(n)).collect();
    while axes.len() < n {
        axes.insert(0, Axis::named(&format!("dim_{}", n - axes.len() - 1)));
    }
    Ok(axes)
}

fn layout(meta: &ArrayMeta, axes: &[Axis], selection: &ArraySelection) -> Result<Layout> {
    let n = axes.len();
    let file = &meta.file;
    let mut space: Vec<usize> = (0..n)
        .filter(|&a| axes[a].kind == AxisKind::Space)
        .collect();
    if space.is_empty() {
        space = (n.saturating_sub(3)..n).collect();
    }
    let names = || {
        axes.iter()
            .map(|a| a.name.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    };
    if space.len() > 3
        || space.len() < 2
        || space
            .iter()
            .enumerate()
            .any(|(i, &a)| a != n - space.len() + i)
    {
        return Err(Error::format(
            file,
            format!(
                "axes ({}): the last two or three axes must be the space axes (z) y x, and no \
                 others",
                names()
            ),
        ));
    }
    let mut fixed = vec![0u64; n];
    let mut choose = |kind: AxisKind, chosen: Option<usize>, what: &str| -> Result<()> {
        let found: Vec<usize> = (0..n)
            .filter(|&a| axes[a].kind == kind && !space.contains(&a))
            .collect();
        if found.len() > 1 {
            return Err(Error::format(
                file,
                format!("axes ({}): more than one {what} axis", names()),
            ));
        }
        let index = chosen.unwrap_or(0) as u64;
        match found.first() {
            Some(&a) if index < meta.shape[a] => fixed[a] = index,
            Some(&a) => {
                return Err(Error::format(
                    file,
                    format!(
                    "{what} {index} is out of range: the array has {} {what}s (axis {}, 0 … {})",
                    meta.shape[a],
                    quoted(&axes[a].name),
                    meta.shape[a].saturating_sub(1)
                ),
                ))
            }
            None if index > 0 => {
                return Err(Error::format(
                    file,
                    format!(
                        "{what} {index} is out of range: the array has no {what} axis (one \
                         {what}, 0)"
                    ),
                ))
            }
            None => {}
        }
        Ok(())
    };
    choose(AxisKind::Channel, selection.channel, "channel")?;
    choose(AxisKind::Time, selection.timepoint, "timepoint")?;
    for a in 0..n {
        let other =
            !space.contains(&a) && !matches!(axes[a].kind, AxisKind::Channel | AxisKind::Time);
        if other && meta.shape[a] != 1 {
            return Err(Error::format(
                file,
                format!(
                    "axis {} of {} elements is neither space, channel nor time: which of its \
                     elements to read is not known",
                    quoted(&axes[a].name),
                    meta.shape[a]
                ),
            ));
        }
    }
    let s = space.len();
    Ok(Layout {
        x: space[s - 1],
        y: space[s - 2],
        z: (s == 3).then(|| space[0]),
        fixed,
    })
}

/// The selected array, read a z-slab of chunks at a time into the
/// little-endian bytes of its type.
struct Slabs {
    meta: ArrayMeta,
    layout: Layout,
    dims: [usize; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
    /// The most slices a slab holds.
    depth: usize,
    /// The bytes a slab may take.
    budget: usize,
    /// The next slice.
    z: usize,
    /// The slab read last.
    bytes: Vec<u8>,
}

impl Slabs {
    /// Opens the array of `selection` in `path`, for slabs of at most
    /// `slab_bytes` (at least one slice).
    fn open(path: &Path, selection: &ArraySelection, slab_bytes: usize) -> Result<Slabs> {
        let (meta, parts) = find_array(path, selection.dataset.as_deref())?;
        let listed = listing(path, &parts)?;
        let axes = axes_of(&meta, listed.as_ref())?;
        let layout = layout(&meta, &axes, selection)?;
        let side = |a: usize| usize::try_from(meta.shape[a]).unwrap_or(usize::MAX);
        let dims = [side(layout.x), side(layout.y), layout.z.map_or(1, side)];
        voxel_count(&meta.file, dims)?;
        let affine = match &listed {
            Some((file, m, i)) => m.affine(file, *i, meta.shape.len())?,
            None => Affine::identity(meta.shape.len()),
        };
        let mut spacing = [1.0; 3];
        let mut origin = [0.0; 3];
        for (v, axis) in [Some(layout.x), Some(layout.y), layout.z]
            .into_iter()
            .enumerate()
        {
            let Some(a) = axis else { continue };
            let (scale, shift) = (affine.scale[a], affine.translation[a]);
            if !(scale.is_finite() && scale > 0.0) {
                let file = listed.as_ref().map_or(&meta.file, |l| &l.0);
                return Err(Error::format(
                    file,
                    format!(
                        "the scale of axis {} is {scale}: spacing must be positive",
                        quoted(&axes[a].name)
                    ),
                ));
            }
            spacing[v] = scale;
            origin[v] = shift;
        }
        let slice = dims[0] * dims[1] * meta.dtype.sample_type().bytes();
        Ok(Slabs {
            meta,
            layout,
            dims,
            spacing,
            origin,
            depth: (slab_bytes / slice).max(1),
            budget: slab_bytes,
            z: 0,
            bytes: Vec::new(),
        })
    }

    /// Reads the next slab into `self.bytes`: from the next slice to the
    /// end of its row of chunks, at most `depth` slices. Returns the number
    /// of slices.
    fn next_slab(&mut self) -> Result<usize> {
        use rayon::prelude::*;
        let meta = &self.meta;
        let l = &self.layout;
        let [nx, ny, nz] = self.dims;
        // Bytes of a sample in the slab, and in a chunk.
        let size = meta.dtype.sample_type().bytes();
        let stored = meta.dtype.bytes();
        let converted = !matches!(meta.dtype, metadata::DataType::Sample(_));
        let chunk = |a: usize| meta.chunks[a] as usize;
        let cz = l.z.map_or(1, chunk);
        let (cy, cx) = (chunk(l.y), chunk(l.x));
        let z0 = self.z;
        let kz = z0 / cz;
        let end = z0.saturating_add(self.depth).min((kz + 1) * cz).min(nz);
        let slices = end - z0;
        // C strides of a chunk, in samples.
        let n = meta.chunks.len();
        let mut stride = vec![1usize; n];
        for a in (0..n - 1).rev() {
            stride[a] = stride[a + 1] * chunk(a + 1);
        }
        let mut key: Vec<u64> = l
            .fixed
            .iter()
            .zip(&meta.chunks)
            .map(|(&i, &c)| i / c)
            .collect();
        let base: usize = (0..n)
            .map(|a| (l.fixed[a] % meta.chunks[a]) as usize * stride[a])
            .sum();
        if let Some(a) = l.z {
            key[a] = kz as u64;
        }
        let fill = fill_bytes(meta.dtype.sample_type(), meta.fill);
        let shards = codecs::ShardIndices::default();
        let mut sized = false;
        // The chunks of the slab's row, y then x, a batch at a time.
        let columns = nx.div_ceil(cx);
        let count = ny.div_ceil(cy) * columns;
        // Chunks decoded in parallel, as many as the slab's budget holds.
        let batch = rayon::current_num_threads()
            .min(self.budget / meta.chunk_bytes().max(1))
            .max(1);
        for first in (0..count).step_by(batch) {
            let group: Vec<(usize, usize)> = (first..count.min(first + batch))
                .map(|i| (i / columns, i % columns))
                .collect();
            let chunks: Vec<Result<(PathBuf, Option<Vec<u8>>)>> = group
                .par_iter()
                .map(|&(ky, kx)| {
                    let mut key = key.clone();
                    key[l.y] = ky as u64;
                    key[l.x] = kx as u64;
                    codecs::read_chunk(meta, &key, &shards)
                })
                .collect();
            // The first failure in grid order; the slab allocated only once
            // chunks have been read (a bad chunk is refused before).
            let chunks = chunks.into_iter().collect::<Result<Vec<_>>>()?;
            if !sized {
                let want = (slices * ny * nx)
                    .checked_mul(size)
                    .filter(|&b| b <= isize::MAX as usize);
                let reserved = want.is_some_and(|b| {
                    let more = b.saturating_sub(self.bytes.len());
                    self.bytes.try_reserve_exact(more).is_ok()
                });
                let Some(want) = want.filter(|_| reserved) else {
                    return Err(Error::format(
                        &meta.file,
                        format!(
                            "a slab of {slices} slices of {nx}x{ny} samples of {} is more \
                             than can be allocated",
                            meta.dtype.sample_type().name()
                        ),
                    ));
                };
                self.bytes.resize(want, 0);
                sized = true;
            }
            for (&(ky, kx), (file, data)) in group.iter().zip(chunks) {
                if data.is_none() && !meta.fill.is_finite() {
                    return Err(Error::format(
                        &file,
                        format!(
                            "chunk is missing, and its samples would be the fill value {}: \
                             non-finite data is refused",
                            meta.fill
                        ),
                    ));
                }
                let width = cx.min(nx - kx * cx);
                let height = cy.min(ny - ky * cy);
                for z in z0..end {
                    for y in 0..height {
                        let to = (((z - z0) * ny + ky * cy + y) * nx + kx * cx) * size;
                        let row = &mut self.bytes[to..to + width * size];
                        match &data {
                            None => {
                                for s in row.chunks_exact_mut(size) {
                                    s.copy_from_slice(&fill[..size]);
                                }
                            }
                            Some(d) => {
                                let lz = l.z.map_or(0, |a| (z - kz * cz) * stride[a]);
                                let from = (base + lz + y * stride[l.y]) * stored;
                                let src = &d[from..from + width * stored];
                                if meta.big_endian || converted {
                                    let mut s = [0u8; 8];
                                    let s = &mut s[..stored];
                                    for (b, t) in
                                        src.chunks_exact(stored).zip(row.chunks_exact_mut(size))
                                    {
                                        s.copy_from_slice(b);
                                        if meta.big_endian {
                                            s.reverse();
                                        }
                                        meta.dtype.convert(s, t);
                                    }
                                } else {
                                    row.copy_from_slice(src);
                                }
                            }
                        }
                    }
                }
            }
        }
        self.z = end;
        Ok(slices)
    }
}

/// The little-endian bytes of the fill value `v` as a sample of `ty`.
fn fill_bytes(ty: SampleType, v: f64) -> [u8; 4] {
    let mut out = [0u8; 4];
    match ty {
        SampleType::U8 => out[0] = v as u8,
        SampleType::U16 => out[..2].copy_from_slice(&(v as u16).to_le_bytes()),
        SampleType::I16 => out[..2].copy_from_slice(&(v as i16).to_le_bytes()),
        SampleType::F32 => out.copy_from_slice(&(v as f32).to_le_bytes()),
    }
    out
}

/// The samples of the selected array as a byte stream, a slab at a time.
/// A chunk that cannot be read ends the stream with an [`Error`] naming its
/// file, carried in the `io::Error`.
struct SlabReader {
    slabs: Slabs,
    at: usize,
}

impl Read for SlabReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.at == self.slabs.bytes.len() {
            if self.slabs.z == self.slabs.dims[2] {
                return Ok(0);
            }
            self.slabs.next_slab().map_err(std::io::Error::other)?;
            self.at = 0;
        }
        let bytes = &self.slabs.bytes;
        let n = buf.len().min(bytes.len() - self.at);
        buf[..n].copy_from_slice(&bytes[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}
