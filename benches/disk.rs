//! Refinement from disk: the MNI orbit in memory and from a
//! store with a bounded chunk cache, and the time to the first adaptive
//! frame from a just-opened mixing-layer store (blocking, and progressive:
//! the first frame from the coarse prefix, then frames until nothing is
//! missing).
//!
//! `cargo bench -p tetralod-benches --bench disk` (mixing store 256³ by
//! default; `TETRALOD_BENCH_DISK_SIZE=512` for 512³, which takes minutes to
//! generate; `TETRALOD_BENCH_DISK_ORBIT_ONLY=1` for the in-memory orbit
//! only, `TETRALOD_BENCH_DISK_FIRST_ONLY=1` for the first frames only). A
//! 1024³ store takes about 10 minutes to encode: make it once with the CLI
//! and pass it as `TETRALOD_BENCH_DISK_STORE=PATH`. The cache is 64 MiB
//! for the first-frame rows (`TETRALOD_BENCH_DISK_CACHE_MB` changes it).
//! The store's pages are dropped from the OS page cache before each cold
//! open (`dd iflag=nocache count=0`, advisory; the row says whether that
//! ran).

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::{Camera, View};
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::selection::SelectionParams;
use tetralod::store::disk_volume::DiskVolume;
use tetralod::EncodedVolume;
use tetralod_benches::dataset;

const FRAMES: usize = 30;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median selection and frame milliseconds of an orbit (the first frame,
/// from scratch, excluded).
fn orbit<F: FnMut(&Camera) -> tetralod::adaptive::FrameStats>(
    lo: [f64; 3],
    hi: [f64; 3],
    mut update: F,
) -> (f64, f64) {
    let mut sel = Vec::new();
    let mut frame = Vec::new();
    for f in 0..FRAMES {
        let cam = Camera::orbit(lo, hi, f, FRAMES, 1920, 1080, 45.0);
        let s = update(&cam);
        if f > 0 {
            sel.push(1e3 * s.selection_seconds);
            frame.push(1e3 * (s.selection_seconds + s.extraction_seconds));
        }
    }
    (median(sel), median(frame))
}

/// Drops the file's pages from the page cache (advisory).
fn drop_page_cache(path: &Path) -> bool {
    std::process::Command::new("dd")
        .arg(format!("if={}", path.display()))
        .args(["iflag=nocache", "count=0", "status=none"])
        .status()
        .is_ok_and(|s| s.success())
}

fn main() {
    let dir = tempfile_dir();
    if std::env::var("TETRALOD_BENCH_DISK_FIRST_ONLY").is_err() {
        orbits(&dir);
    }
    first_frames(&dir);
    std::fs::remove_dir_all(&dir).ok();
}

/// The MNI orbit in memory and from disk.
fn orbits(dir: &Path) {
    // MNI orbit, τ = 1, 1920×1080 (as `tetralod bench`'s orbit).
    let (volume, iso) = dataset("mni");
    let encoded = EncodedVolume::encode(&volume, None).unwrap();
    let meta = DiamondMeta::compute(&encoded);
    let store = dir.join("mni.tlod");
    tetralod::store::write_store(&store, &encoded, &meta).unwrap();
    let store_mib = std::fs::metadata(&store).unwrap().len() as f64 / (1 << 20) as f64;
    let (lo, hi) = encoded.world_box();
    let params = SelectionParams {
        iso,
        tau: 1.0,
        budget: None,
    };
    {
        // The selection alone (no extraction): the orbit's incremental
        // updates.
        let r = tetralod::selection::Refinement {
            lattice: &encoded.lattice,
            meta: &meta,
            spacing: encoded.spacing,
            origin: encoded.origin,
        };
        let mut sel = tetralod::selection::Selection::new(&encoded.lattice);
        let mut times = Vec::new();
        let mut changes = 0;
        for f in 0..FRAMES {
            let cam = Camera::orbit(lo, hi, f, FRAMES, 1920, 1080, 45.0);
            let view = cam.view_params();
            let t = Instant::now();
            let st = sel.update(&r, &view, &params);
            if f > 0 {
                changes += st.splits + st.merges;
                times.push(1e3 * t.elapsed().as_secs_f64());
            }
        }
        eprintln!("MNI orbit selection alone: {:.1} ms median, {changes} splits and merges, {} split at the end", median(times), sel.split_count());
    }
    let mut memory = AdaptiveEngine::new(Arc::new(encoded), Arc::new(meta), params);
    let (sel, frame) = orbit(lo, hi, |c| memory.update(c).1);
    eprintln!("MNI orbit in memory: selection {sel:.1} ms, frame {frame:.1} ms (medians)");
    drop(memory);
    if std::env::var("TETRALOD_BENCH_DISK_ORBIT_ONLY").is_ok() {
        return;
    }
    for cache_mib in [16usize, 64] {
        let mut disk = AdaptiveEngine::open(&store, params, cache_mib << 20).unwrap();
        let (sel, frame) = orbit(lo, hi, |c| disk.try_update(c).unwrap().1);
        let s = disk.disk().cache_stats();
        eprintln!(
            "MNI orbit from disk, cache {cache_mib} MiB (store {store_mib:.0} MiB): selection {sel:.1} ms, frame {frame:.1} ms; {} chunks read ({:.0} MiB), {} evictions",
            s.chunks_read,
            s.bytes_read as f64 / (1 << 20) as f64,
            s.evictions
        );
    }
}

/// Time to the first adaptive frame from a just-opened mixing store.
/// The mixing-layer store of the first-frame rows: the one named by
/// `TETRALOD_BENCH_DISK_STORE` (e.g. a 1024³ store made with `tetralod
/// synth mixing` and `tetralod encode --integer`), else one made here.
fn first_frame_store(dir: &Path) -> std::path::PathBuf {
    if let Some(path) = std::env::var_os("TETRALOD_BENCH_DISK_STORE") {
        return path.into();
    }
    let n: usize = std::env::var("TETRALOD_BENCH_DISK_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(256);
    let raw = dir.join("mixing.raw");
    let store = dir.join(format!("mixing{n}.tlod"));
    let dims = [n; 3];
    let t = Instant::now();
    tetralod::input::mixing::write_mixing_raw(&raw, dims, |_, _| {}).unwrap();
    let spec = tetralod::input::RawSpec::new(dims, tetralod::SampleType::U8);
    let mut slices = tetralod::store::streaming::RawSlices::open(&raw, &spec).unwrap();
    tetralod::store::streaming::encode_to_store(
        &mut slices,
        None,
        &store,
        tetralod::store::streaming::DEFAULT_MEMORY_LIMIT,
        &mut |_, _| {},
    )
    .unwrap();
    std::fs::remove_file(&raw).ok();
    let store_mib = std::fs::metadata(&store).unwrap().len() as f64 / (1 << 20) as f64;
    eprintln!(
        "mixing {n}³ store: {store_mib:.0} MiB, made in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    store
}

fn first_frames(dir: &Path) {
    let store = first_frame_store(dir);
    let cache_mib: usize = std::env::var("TETRALOD_BENCH_DISK_CACHE_MB")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64);
    let header = tetralod::store::read_header(&store).unwrap();
    let n = header.dims[0];
    let iso = (header.value_range.0 + header.value_range.1) / 2.0;
    let (lo, hi) = {
        let d = DiskVolume::open(&store, 1 << 20).unwrap();
        d.world_box()
    };
    let cam = Camera::fit(lo, hi, View::Iso, 1920, 1080, 45.0);
    for tau in [4.0, 1.0] {
        let params = SelectionParams {
            iso,
            tau,
            budget: None,
        };
        for progressive in [false, true] {
            let cold = drop_page_cache(&store);
            let t = Instant::now();
            let mut e = AdaptiveEngine::open(&store, params, cache_mib << 20).unwrap();
            let open_s = t.elapsed().as_secs_f64();
            e.set_progressive(progressive);
            let (_, s) = e.try_update(&cam).unwrap();
            let first_s = t.elapsed().as_secs_f64();
            let first_tris = s.triangles;
            let mut frames = 1;
            let mut pending = s.pending_chunks;
            while pending > 0 && frames < 10_000 {
                let (_, s) = e.try_update(&cam).unwrap();
                pending = s.pending_chunks;
                frames += 1;
            }
            let done_s = t.elapsed().as_secs_f64();
            let c = e.disk().cache_stats();
            eprintln!(
                "mixing {n}³ τ {tau} {} ({}): open {:.3} s, first frame at {first_s:.3} s ({first_tris} triangles, prefix level {}), complete after {frames} frames at {done_s:.3} s ({} triangles); {} chunks read",
                if progressive { "progressive" } else { "blocking" },
                if cold { "page cache dropped" } else { "warm page cache" },
                open_s,
                e.disk().prefix_level(),
                e.mesh().triangle_count(),
                c.chunks_read,
            );
        }
    }
    viewer_start(&store, &cam, iso, cache_mib);
}

/// What the viewer shows from a just-opened store (its worker's sequence):
/// a τ = 8 preview, then τ = 1, progressive, updating again 15 ms after a
/// frame that found chunks missing, until one finds none.
fn viewer_start(store: &Path, cam: &Camera, iso: f32, cache_mib: usize) {
    let cold = drop_page_cache(store);
    let params = |tau| SelectionParams {
        iso,
        tau,
        budget: None,
    };
    let t = Instant::now();
    let mut e = AdaptiveEngine::open(store, params(8.0), cache_mib << 20).unwrap();
    e.set_progressive(true);
    let (_, s) = e.try_update(cam).unwrap();
    let preview_s = t.elapsed().as_secs_f64();
    let preview_tris = s.triangles;
    e.set_params(params(1.0));
    let (_, s) = e.try_update(cam).unwrap();
    let first_s = t.elapsed().as_secs_f64();
    let first_tris = s.triangles;
    let (mut pending, mut frames) = (s.pending_chunks, 1);
    while pending > 0 && frames < 10_000 {
        std::thread::sleep(std::time::Duration::from_millis(15));
        pending = e.try_update(cam).unwrap().1.pending_chunks;
        frames += 1;
    }
    eprintln!(
        "viewer start ({}): τ 8 preview at {preview_s:.3} s ({preview_tris} triangles), first τ 1 frame at {first_s:.3} s ({first_tris} triangles), complete after {frames} τ 1 frames at {:.3} s ({} triangles)",
        if cold { "page cache dropped" } else { "warm page cache" },
        t.elapsed().as_secs_f64(),
        e.mesh().triangle_count(),
    );
}

fn tempfile_dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("tetralod-bench-disk-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}
