//! Refinement from disk: an engine opened on a store with a small
//! chunk cache produces the same selections and meshes, bit for bit, as the
//! in-memory engine over the same encoded volume and metadata; the cache
//! stays within its limit; a corrupted chunk is an error naming the file;
//! the progressive mode converges to the blocking result; the coefficient
//! footprint of a split covers every chunk the local decoder reads.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::Camera;
use tetralod::decode::local_decode::{CoefficientSource, LocalDecoder};
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::diamond::Diamond;
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::mesh::topology::exact_surface;
use tetralod::selection::SelectionParams;
use tetralod::store::chunk_cache::ChunkKey;
use tetralod::store::disk_volume::{coefficient_footprint, DiskVolume};
use tetralod::store::{chunk_of_vertex, StoreReader};
use tetralod::wavelet::lattice::Lattice;
use tetralod::{EncodedVolume, Mesh, Volume};
use tetralod_tests::{cut_store_after, data_path, padded_points, random_camera, Rng};

fn params(iso: f32, tau: f64) -> SelectionParams {
    SelectionParams {
        iso,
        tau,
        budget: None,
    }
}

/// Encodes `volume`, writes its store into `dir`, and returns the in-memory
/// engine over the same encoded volume and metadata.
fn store_and_memory_engine(
    volume: &Volume,
    octaves: Option<u32>,
    dir: &Path,
    p: SelectionParams,
) -> (PathBuf, AdaptiveEngine) {
    let encoded = EncodedVolume::encode(volume, octaves).unwrap();
    let meta = DiamondMeta::compute(&encoded);
    let path = dir.join("v.tlod");
    tetralod::store::write_store(&path, &encoded, &meta).unwrap();
    let engine = AdaptiveEngine::new(Arc::new(encoded), Arc::new(meta), p);
    (path, engine)
}

/// Exact equality of two meshes' surfaces (positions, normals, triangles,
/// bits). The order of the arrays is not compared: the engine edits its
/// mesh in place, so that order depends on the frames before.
fn assert_same_mesh(a: &Mesh, b: &Mesh, what: &str) {
    assert_eq!(a.triangle_count(), b.triangle_count(), "{what}: triangles");
    assert!(
        exact_surface(a) == exact_surface(b),
        "{what}: triangles, vertex positions or normals differ"
    );
}

fn small_camera(rng: &mut Rng, lo: [f64; 3], hi: [f64; 3]) -> Camera {
    let mut cam = random_camera(rng, lo, hi);
    cam.width = 320 + cam.width / 4;
    cam.height = 240 + cam.height / 4;
    cam
}

/// One frame with `params` for `cam` in both engines, compared (figures,
/// mesh, split set); returns its triangles.
fn frame_both(
    memory: &mut AdaptiveEngine,
    disk: &mut AdaptiveEngine<Arc<DiskVolume>>,
    cam: &Camera,
    params: SelectionParams,
    what: &str,
) -> usize {
    memory.set_params(params);
    disk.set_params(params);
    let (m, ms) = memory.update(cam);
    let m = m.clone();
    let (d, ds) = disk.try_update(cam).unwrap();
    assert_eq!(ms.selection, ds.selection, "{what}: selection figures");
    // The in-memory bounds are kept in the frontier entries when they
    // are made, the disk ones from the first frame that reads them.
    assert_eq!(
        ms.max_projected_error, ds.max_projected_error,
        "{what}: frontier error"
    );
    assert_eq!(ds.pending_chunks, 0, "{what}: a blocking frame is complete");
    assert_same_mesh(&m, d, what);
    assert_eq!(
        memory.selection().sorted_keys(),
        disk.selection().sorted_keys(),
        "{what}: split sets"
    );
    ms.triangles
}

/// Runs the same camera sequence through both engines and compares every
/// frame; returns the disk engine's cache peak.
fn compare_over_cameras(
    memory: &mut AdaptiveEngine,
    disk: &mut AdaptiveEngine<Arc<DiskVolume>>,
    taus: &[f64],
    seed: u64,
    what: &str,
) {
    let (lo, hi) = memory.encoded().world_box();
    assert_eq!(disk.world_box(), (lo, hi));
    let mut rng = Rng::new(seed);
    let mut triangles = 0;
    for (i, &tau) in taus.iter().enumerate() {
        let cam = small_camera(&mut rng, lo, hi);
        let p = SelectionParams {
            tau,
            ..memory.params()
        };
        triangles += frame_both(memory, disk, &cam, p, &format!("{what} camera {i} τ {tau}"));
    }
    assert!(
        triangles > 1000,
        "{what}: the cameras should see the surface"
    );
}

#[test]
fn small_cache_engine_equals_the_in_memory_engine_on_a_synthetic_field() {
    let dir = tempfile::tempdir().unwrap();
    let mut volume = generate(Synthetic::MarschnerLobb, 41);
    volume.spacing = [1.0, 1.25, 0.8];
    let p = params(0.5, 2.0);
    let (path, mut memory) = store_and_memory_engine(&volume, Some(3), dir.path(), p);
    // A few chunks: a details chunk of 4096 vertices decodes to 16 KiB, its
    // metadata to 20 KiB.
    let limit = 4 * 20 * 1024;
    let mut disk = AdaptiveEngine::open(&path, p, limit).unwrap();
    let taus = [2.0, 1.0, 4.0, 0.5, 8.0, 1.5, 0.0, 3.0];
    compare_over_cameras(&mut memory, &mut disk, &taus, 11, "Marschner–Lobb");
    let s = disk.disk().cache_stats();
    eprintln!("cache: {s:?}");
    assert!(
        s.peak_bytes <= limit,
        "cache peak {} > limit {limit}",
        s.peak_bytes
    );
    assert!(s.resident_bytes <= limit);
    assert!(
        s.evictions > 0,
        "the cache was meant to be too small: {s:?}"
    );
    // The same frames from scratch.
    let mut rng = Rng::new(3);
    let (lo, hi) = disk.world_box();
    let cam = small_camera(&mut rng, lo, hi);
    let (m, _) = memory.update_from_scratch(&cam);
    let m = m.clone();
    let (d, _) = disk.try_update_from_scratch(&cam).unwrap();
    assert_same_mesh(&m, d, "from scratch");
}

/// The isovalue slider from disk: drags up and down with camera moves
/// between them (steps that keep leaves, frames that forget them) give the
/// in-memory engine's surfaces, bit for bit.
#[test]
fn isovalue_drags_from_disk_equal_the_in_memory_engine() {
    let dir = tempfile::tempdir().unwrap();
    let volume = generate(Synthetic::MarschnerLobb, 41);
    let p = params(0.5, 1.5);
    let (path, mut memory) = store_and_memory_engine(&volume, Some(2), dir.path(), p);
    let mut disk = AdaptiveEngine::open(&path, p, 4 * 20 * 1024).unwrap();
    let mut rng = Rng::new(29);
    let (lo, hi) = disk.world_box();
    let mut cam = small_camera(&mut rng, lo, hi);
    let mut iso = p.iso;
    for frame in 0..30 {
        match frame % 10 {
            0..=3 => iso += 0.012,
            4..=8 => iso -= 0.02,
            _ => cam = small_camera(&mut rng, lo, hi),
        }
        let what = format!("frame {frame} iso {iso}");
        frame_both(&mut memory, &mut disk, &cam, params(iso, 1.5), &what);
    }
}

#[test]
fn small_cache_engine_equals_the_in_memory_engine_on_the_mni_template() {
    let dir = tempfile::tempdir().unwrap();
    let volume =
        tetralod::input::open_volume(&data_path("mni152_t1_2009a_1mm.nii.gz"), None).unwrap();
    let p = params(80.0, 4.0);
    let (path, mut memory) = store_and_memory_engine(&volume, None, dir.path(), p);
    let store_bytes = std::fs::metadata(&path).unwrap().len() as usize;
    // About 1/40 of the decoded store (4 bytes of coefficient and 5 of
    // metadata a vertex; the file is compressed).
    let limit = 2 << 20;
    let decoded = 9 * memory.encoded().lattice.padded_len();
    assert!(limit * 40 < decoded);
    let mut disk = AdaptiveEngine::open(&path, p, limit).unwrap();
    compare_over_cameras(&mut memory, &mut disk, &[4.0, 8.0, 3.0], 5, "MNI");
    let s = disk.disk().cache_stats();
    eprintln!("MNI cache: {s:?}, store {store_bytes} B");
    assert!(s.peak_bytes <= limit);
}

#[test]
fn small_cache_engine_equals_the_in_memory_engine_on_an_integer_store() {
    // Lossless integer coefficients: the disk engine decodes them with the
    // integer arithmetic, as the in-memory engine does.
    let dir = tempfile::tempdir().unwrap();
    let f = generate(Synthetic::MarschnerLobb, 41);
    let data = f.data.iter().map(|v| (v * 255.0).round()).collect();
    let volume = Volume::new(f.dims, tetralod::SampleType::U8, data).unwrap();
    let p = params(127.5, 2.0);
    let encoded = EncodedVolume::encode_with_transform(
        &volume,
        Some(3),
        tetralod::wavelet::transform::Transform::Integer,
        |_, _| {},
    )
    .unwrap();
    let meta = DiamondMeta::compute(&encoded);
    let path = dir.path().join("v.tlod");
    tetralod::store::write_store(&path, &encoded, &meta).unwrap();
    let mut memory = AdaptiveEngine::new(Arc::new(encoded), Arc::new(meta), p);
    let mut disk = AdaptiveEngine::open(&path, p, 4 * 20 * 1024).unwrap();
    compare_over_cameras(&mut memory, &mut disk, &[2.0, 1.0, 0.0, 4.0], 13, "integer");
}

/// Flips one byte of a chunk of the store and checks that a frame needing
/// it fails with an error naming the file.
fn corrupted_chunk_is_an_error(meta: bool) {
    let dir = tempfile::tempdir().unwrap();
    let volume = generate(Synthetic::Sphere, 33);
    let p = params(Synthetic::Sphere.default_iso(), 0.0);
    let (path, _) = store_and_memory_engine(&volume, Some(3), dir.path(), p);
    let entry = {
        let reader = StoreReader::open(&path).unwrap();
        let h = reader.header();
        // Level 1 (the root cubes' centres): every first split reads it.
        let section = if meta {
            h.meta_section(1).unwrap()
        } else {
            h.level_section(1)
        };
        section.chunks[0]
    };
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[entry.offset as usize + 1] ^= 0x40;
    std::fs::write(&path, &bytes).unwrap();
    // Opening reads the header only, so it succeeds.
    let mut disk = AdaptiveEngine::open(&path, p, 1 << 20).unwrap();
    let (lo, hi) = disk.world_box();
    let cam = Camera::fit(lo, hi, tetralod::camera::View::Iso, 400, 300, 45.0);
    // Every later frame fails too: nothing the failed reads answered is kept.
    for attempt in 0..4 {
        let err = disk.try_update(&cam).err().unwrap_or_else(|| {
            panic!("attempt {attempt}: a frame over a corrupted chunk succeeded")
        });
        let msg = err.to_string();
        assert!(
            msg.contains(&path.display().to_string()) && msg.contains("checksum"),
            "attempt {attempt}: {msg}"
        );
    }
}

#[test]
fn a_store_cut_short_opens_and_its_missing_chunks_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let volume = generate(Synthetic::Sphere, 33);
    let p = params(Synthetic::Sphere.default_iso(), 0.0);
    let (path, _) = store_and_memory_engine(&volume, Some(3), dir.path(), p);
    let s3 = StoreReader::open(&path)
        .unwrap()
        .header()
        .meta_section(3)
        .unwrap()
        .clone();
    // Keep levels 0 ..= 3 (an interrupted download); finer chunks are gone.
    let end = cut_store_after(&path, 3);
    // The prefix ends where level 3's diamond metadata ends.
    assert_eq!(end, s3.offset + s3.length);
    let mut disk = AdaptiveEngine::open(&path, p, 1 << 20).unwrap();
    let (lo, hi) = disk.world_box();
    let cam = Camera::fit(lo, hi, tetralod::camera::View::Iso, 400, 300, 45.0);
    let msg = disk.try_update(&cam).err().unwrap().to_string();
    assert!(
        msg.contains(&path.display().to_string()) && msg.contains("truncated"),
        "{msg}"
    );
    // A view that refines no further than the prefix works.
    disk.set_params(params(Synthetic::Sphere.default_iso(), f64::INFINITY));
    let (_, s) = disk.try_update(&cam).unwrap();
    assert_eq!(s.selection.split_diamonds, 0);
    assert!(s.triangles > 0);
}

#[test]
fn a_corrupted_coefficient_chunk_is_an_error_naming_the_file() {
    corrupted_chunk_is_an_error(false);
}

#[test]
fn a_corrupted_metadata_chunk_is_an_error_naming_the_file() {
    corrupted_chunk_is_an_error(true);
}

/// A coefficient source that answers from memory and records the chunk of
/// every coefficient asked for.
struct Recorder<'a> {
    encoded: &'a EncodedVolume,
    chunks: RefCell<Vec<ChunkKey>>,
}

impl CoefficientSource for Recorder<'_> {
    fn lattice(&self) -> &Lattice {
        &self.encoded.lattice
    }
    fn coefficient(&self, p: [u32; 3]) -> f32 {
        let (level, chunk) = chunk_of_vertex(&self.encoded.lattice, p);
        self.chunks
            .borrow_mut()
            .push(ChunkKey::coefficients(level, chunk));
        self.encoded.coefficient(p)
    }
}

#[test]
fn the_footprint_of_a_split_covers_every_chunk_its_decoding_reads() {
    // Several root cubes and chunks per level, with padding.
    let volume = generate(Synthetic::Noise, 150);
    let encoded = EncodedVolume::encode(&volume, Some(3)).unwrap();
    let lattice = encoded.lattice;
    let mut rng = Rng::new(9);
    let points: Vec<[u32; 3]> = padded_points(&lattice).collect();
    let mut checked = 0;
    let mut footprint_sizes = Vec::new();
    while checked < 300 {
        let v = points[rng.below(points.len())];
        let Some(d) = Diamond::new(&lattice, v) else {
            continue;
        };
        let level = lattice.level_of(v);
        let recorder = Recorder {
            encoded: &encoded,
            chunks: RefCell::new(Vec::new()),
        };
        let mut decoder = LocalDecoder::new(recorder);
        for x in d.vertices().into_iter().chain([v]) {
            decoder.value(x, level);
        }
        let footprint = coefficient_footprint(&lattice, v);
        for l in 0..=level {
            footprint_sizes.push(footprint.iter().filter(|k| k.level == l).count());
        }
        for key in decoder.source().chunks.borrow().iter() {
            assert!(
                footprint.contains(key),
                "diamond {v:?} (level {level}) reads {key:?} outside its footprint"
            );
        }
        checked += 1;
    }
    // And it is local: the box is under two bricks wide at every level, so
    // at most 2 chunks per axis and level.
    let worst = footprint_sizes.iter().copied().max().unwrap();
    eprintln!("largest footprint of one level: {worst} chunks");
    assert!(worst <= 8, "{worst} chunks of one level");
}

/// Updates a progressive engine with a fixed camera until a frame finds
/// nothing missing; returns the number of frames.
fn converge(disk: &mut AdaptiveEngine<Arc<DiskVolume>>, cam: &Camera) -> usize {
    for frame in 1..=2000 {
        let (_, s) = disk.try_update(cam).unwrap();
        if s.pending_chunks == 0 {
            return frame;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    panic!("no convergence in 2000 frames");
}

#[test]
fn progressive_updates_converge_to_the_blocking_result() {
    let dir = tempfile::tempdir().unwrap();
    let volume = generate(Synthetic::MarschnerLobb, 41);
    let p = params(0.5, 1.0);
    let (path, mut memory) = store_and_memory_engine(&volume, Some(3), dir.path(), p);
    // Large enough for every frame's working set; a coarse prefix of a few
    // levels only.
    let limit = 1 << 20;
    let mut disk = AdaptiveEngine::open(&path, p, limit).unwrap();
    disk.disk().set_prefix_level(3);
    disk.set_progressive(true);
    let (lo, hi) = memory.encoded().world_box();
    let mut rng = Rng::new(21);
    let mut first_pending = Vec::new();
    for i in 0..4 {
        let cam = small_camera(&mut rng, lo, hi);
        let (_, first) = disk.try_update(&cam).unwrap();
        first_pending.push(first.pending_chunks);
        let frames = converge(&mut disk, &cam);
        let (m, ms) = memory.update(&cam);
        let m = m.clone();
        let d = disk.mesh().clone();
        let what = format!("camera {i} after {frames} more frames");
        assert_same_mesh(&m, &d, &what);
        assert_eq!(
            memory.selection().sorted_keys(),
            disk.selection().sorted_keys(),
            "{what}"
        );
        assert_eq!(ms.selection.split_diamonds, disk.selection().split_count());
    }
    // The first frame of a cold engine cannot have had the fine chunks.
    assert!(first_pending[0] > 0, "{first_pending:?}");
    assert!(disk.disk().cache_stats().peak_bytes <= limit);
}
