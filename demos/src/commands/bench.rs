//! `tetralod bench`: the performance table for one input (the figures of
//! docs/BENCHMARKS.md come from it): encode, decode, diamond bounds,
//! full-resolution extraction, a view-dependent frame, an orbit flythrough's
//! per-frame update, and peak memory.

use crate::input::{InputArgs, Source};
use crate::report::Report;
use std::sync::Arc;
use std::time::Instant;
use tetralod::adaptive::{AdaptiveEngine, ExtractionPhases, FrameStats};
use tetralod::camera::{Camera, View};
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::selection::SelectionParams;
use tetralod::{wavelet::lifting, EncodedVolume, Error, Result};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    /// Isovalue (default: the middle of the value range).
    #[arg(long, value_parser = crate::view_args::finite_f32)]
    pub iso: Option<f32>,
    /// Pixel error bound τ for the view-dependent rows.
    #[arg(long, default_value_t = 1.0)]
    pub pixel_error: f64,
    /// Frames of the orbit flythrough.
    #[arg(long, default_value_t = 60)]
    pub frames: usize,
    /// Repetitions of the timed steps (the median is reported): rounds of
    /// the uniform decode and extraction and the fitted view (a fresh engine
    /// each), then the isovalue steps.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    #[arg(long)]
    pub json: bool,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Selection + extraction seconds of a frame.
fn seconds(s: &FrameStats) -> f64 {
    s.selection_seconds + s.extraction_seconds
}

/// The parts of a frame's extraction, as the table prints them.
fn phase_list(p: &ExtractionPhases) -> String {
    format!(
        "display levels {:.3} s, bulk values {:.3} s, march {:.3} s, mesh {:.3} s",
        p.levels, p.bulk_values, p.march, p.mesh
    )
}

/// The frame of median time (selection + extraction).
fn median_stats(mut frames: Vec<FrameStats>) -> FrameStats {
    frames.sort_by(|a, b| seconds(a).total_cmp(&seconds(b)));
    frames.swap_remove(frames.len() / 2)
}

fn timed<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        last = Some(f());
        times.push(t.elapsed().as_secs_f64());
    }
    (median(times), last.expect("at least one run"))
}

/// Peak resident memory so far (VmHWM), MiB.
fn peak_rss_mib() -> Option<f64> {
    crate::report::proc_kib("/proc/self/status", "VmHWM").map(|kib| kib as f64 / 1024.0)
}

pub fn run(args: Args) -> Result<()> {
    if args.frames == 0 {
        return Err(Error::invalid("--frames must be at least 1"));
    }
    let report = Report::new(args.json);
    let t = Instant::now();
    let volume = match args.input.open()? {
        Source::Volume(v) => v,
        Source::Store(e) => e.input_volume(),
    };
    let read_s = t.elapsed().as_secs_f64();
    let voxels = volume.len() as f64;
    let (encode_s, encoded) = timed(args.runs, || {
        EncodedVolume::encode(&volume, args.input.octaves)
    });
    let encoded = encoded?;
    let lattice = encoded.lattice;
    let (meta_s, meta) = timed(1, || DiamondMeta::compute(&encoded));
    let phases = Phases {
        lifting: encode_s,
        bounds: meta_s,
        compression: 0.0,
        write: 0.0,
    };
    let stores = store_rows(&volume, (&encoded, &meta, phases), args.input.octaves)?;
    let iso = args
        .iso
        .unwrap_or((encoded.value_range.0 + encoded.value_range.1) / 2.0);
    let finest = lattice.finest_level();
    let (lo, hi) = encoded.world_box();
    let params = SelectionParams {
        iso,
        tau: args.pixel_error,
        budget: None,
    };
    let encoded = Arc::new(encoded);
    let meta = Arc::new(meta);
    let fit = Camera::fit(lo, hi, View::Iso, 1920, 1080, 45.0);
    // Rounds of the uniform path (decode, extraction) and the fitted view
    // from scratch (a fresh engine), one after the other, so that each
    // ratio compares runs of the same minute: the machine's speed drifts.
    let rounds = args.runs.max(1);
    let (mut decodes, mut extractions, mut views) = (Vec::new(), Vec::new(), Vec::new());
    let mut full = None;
    let mut engine = None;
    for _ in 0..rounds {
        // (The previous round's engine and mesh freed first.)
        drop(engine.take());
        drop(full.take());
        let (decode_s, values) = timed(1, || {
            let mut values = encoded.coefficients.clone();
            lifting::decode(&lattice, &mut values);
            values
        });
        decodes.push(decode_s);
        let (extract_s, (mesh, _)) = timed(1, || {
            tetralod::surface::uniform::extract_from_values(&encoded, &values, finest, iso)
        });
        extractions.push(extract_s);
        drop(values);
        full = Some(mesh);
        let mut fresh = AdaptiveEngine::new(encoded.clone(), meta.clone(), params);
        views.push(fresh.update_from_scratch(&fit).1);
        engine = Some(fresh);
    }
    let full = full.expect("at least one round");
    let mut engine = engine.expect("at least one round");
    let ratios: Vec<f64> = (0..rounds)
        .map(|r| seconds(&views[r]) / (decodes[r] + extractions[r]))
        .collect();
    let (ratio_lo, ratio_hi) = ratios
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    let ratio = median(ratios);
    let (decode_s, extract_s) = (median(decodes), median(extractions));
    let first_view = seconds(&views[0]);
    let view = median_stats(views);
    // The viewer's isovalue slider: steps of 1% of the value range, up and
    // back down.
    let stepped_iso = iso + 0.01 * (encoded.value_range.1 - encoded.value_range.0);
    let mut steps = Vec::new();
    for k in 0..rounds {
        let step_iso = if k % 2 == 0 { stepped_iso } else { iso };
        engine.set_params(SelectionParams {
            iso: step_iso,
            ..params
        });
        steps.push(engine.update(&fit).1);
    }
    let iso_step = median_stats(steps);
    engine.set_params(params);
    // The orbit: the first frame from scratch, the others incremental.
    let mut frame_ms = Vec::new();
    let mut selection_ms = Vec::new();
    let mut triangles = Vec::new();
    let mut max_error: f64 = 0.0;
    for f in 0..args.frames {
        let cam = Camera::orbit(lo, hi, f, args.frames, 1920, 1080, 45.0);
        let (_, s) = engine.update(&cam);
        if f > 0 {
            frame_ms.push(1e3 * (s.selection_seconds + s.extraction_seconds));
            selection_ms.push(1e3 * s.selection_seconds);
        }
        triangles.push(s.triangles as f64);
        max_error = max_error.max(s.max_projected_error);
    }
    if frame_ms.is_empty() {
        frame_ms.push(0.0);
        selection_ms.push(0.0);
    }
    let peak = peak_rss_mib();
    let [x, y, z] = lattice.dims;
    report.say(format!(
        "input: {} ({x}x{y}x{z} {}, K = {}), iso {iso}, τ = {} px, 1920x1080, 45°",
        args.input.describe(),
        volume.sample_type.name(),
        lattice.octaves,
        args.pixel_error
    ));
    report.say(format!("read                   {:>9.3} s", read_s));
    report.say(format!(
        "encode                 {:>9.3} s  {:>8.1} Mvoxel/s",
        encode_s,
        voxels / encode_s / 1e6
    ));
    report.say(format!(
        "decode                 {:>9.3} s  {:>8.1} Mvoxel/s",
        decode_s,
        voxels / decode_s / 1e6
    ));
    report.say(format!("diamond bounds         {:>9.3} s", meta_s));
    let raw_bytes = (volume.len() * volume.sample_type.bytes()) as u64;
    for r in &stores {
        let p = &r.seconds;
        report.say(format!(
            "store ({:<7})        {:>9.3} s  {:>10} bytes ({} coefficients, {} metadata; raw input {raw_bytes}): read {read_s:.3} s, lifting {:.3} s, bounds {:.3} s, compression {:.3} s, write {:.3} s",
            r.transform,
            read_s + p.total(),
            r.bytes,
            r.coefficient_bytes,
            r.meta_bytes,
            p.lifting,
            p.bounds,
            p.compression,
            p.write
        ));
    }
    report.say(format!(
        "full-res extraction    {:>9.3} s  {:>8} triangles",
        extract_s,
        full.triangle_count()
    ));
    report.say(format!(
        "fitted view, τ         {:>9.3} s  {:>8} triangles (selection {:.3} s, extraction {:.3} s: {}; the process's first frame {first_view:.3} s); {ratio:.2}× the uniform decode + extraction of the same round ({ratio_lo:.2}–{ratio_hi:.2}×, {rounds} rounds)",
        seconds(&view),
        view.triangles,
        view.selection_seconds,
        view.extraction_seconds,
        phase_list(&view.extraction_phases)
    ));
    report.say(format!(
        "isovalue step (1%)     {:>9.3} s  {:>8} triangles (selection {:.3} s, extraction {:.3} s: {}; iso {iso} ↔ {stepped_iso})",
        seconds(&iso_step),
        iso_step.triangles,
        iso_step.selection_seconds,
        iso_step.extraction_seconds,
        phase_list(&iso_step.extraction_phases)
    ));
    report.say(format!(
        "orbit frame update     {:>9.1} ms median, {:.1} ms p95 (selection {:.1} ms median), {:.0} triangles median, {} frames, max projected error {:.3} px",
        median(frame_ms.clone()),
        percentile(frame_ms.clone(), 0.95),
        median(selection_ms.clone()),
        median(triangles.clone()),
        args.frames,
        max_error
    ));
    if let Some(p) = peak {
        report.say(format!("peak RSS               {:>9.1} MiB", p));
    }
    report.json(&serde_json::json!({
        "dims": lattice.dims, "octaves": lattice.octaves, "iso": iso, "pixel_error": args.pixel_error,
        "read_seconds": read_s,
        "encode": {"seconds": encode_s, "mvoxels_per_s": voxels / encode_s / 1e6},
        "decode": {"seconds": decode_s, "mvoxels_per_s": voxels / decode_s / 1e6},
        "diamond_bounds_seconds": meta_s,
        "raw_bytes": raw_bytes,
        "stores": stores,
        "full_extraction": {"seconds": extract_s, "triangles": full.triangle_count()},
        "fitted_view": {"selection_seconds": view.selection_seconds, "extraction_seconds": view.extraction_seconds,
                        "extraction_phases": view.extraction_phases, "triangles": view.triangles,
                        "first_seconds": first_view, "runs": rounds,
                        "to_uniform": {"median": ratio, "min": ratio_lo, "max": ratio_hi}},
        "isovalue_step": {"iso": stepped_iso, "selection_seconds": iso_step.selection_seconds,
                          "extraction_seconds": iso_step.extraction_seconds,
                          "extraction_phases": iso_step.extraction_phases, "triangles": iso_step.triangles},
        "orbit": {"frames": args.frames, "frame_ms_median": median(frame_ms.clone()), "frame_ms_p95": percentile(frame_ms, 0.95),
                  "selection_ms_median": median(selection_ms), "triangles_median": median(triangles), "max_projected_error": max_error},
        "peak_rss_mib": peak,
    }));
    Ok(())
}

/// The phases of encoding a volume into a store, seconds.
#[derive(Clone, Copy, serde::Serialize)]
struct Phases {
    lifting: f64,
    bounds: f64,
    compression: f64,
    write: f64,
}

impl Phases {
    fn total(&self) -> f64 {
        self.lifting + self.bounds + self.compression + self.write
    }
}

/// One compressed store the input gives: its size and parts, and the time
/// of each phase of making it from the volume read.
#[derive(serde::Serialize)]
struct StoreRow {
    transform: &'static str,
    bytes: u64,
    coefficient_bytes: u64,
    meta_bytes: u64,
    seconds: Phases,
}

/// Writes the default (compressed) f32 store of `f32_encoding` (the
/// volume's encoding, its bounds and their times) and, for u8/u16/i16
/// input, the lossless integer store, to a temporary file; reports their
/// sizes and the time of each phase.
fn store_rows(
    volume: &tetralod::Volume,
    f32_encoding: (&EncodedVolume, &DiamondMeta, Phases),
    octaves: Option<u32>,
) -> Result<Vec<StoreRow>> {
    use tetralod::store::{encode_store, StoreOptions};
    use tetralod::wavelet::transform::Transform;
    let path = std::env::temp_dir().join(format!("tetralod-bench-{}.tlod", std::process::id()));
    let mut rows = Vec::new();
    for transform in [Transform::F32, Transform::Integer] {
        if !transform.supports(volume.sample_type) {
            continue;
        }
        let integer;
        let (encoded, meta, mut phases) = if transform == Transform::F32 {
            f32_encoding
        } else {
            let t = Instant::now();
            let encoded =
                EncodedVolume::encode_with_transform(volume, octaves, transform, |_, _| {})?;
            let lifting = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let meta = DiamondMeta::compute(&encoded);
            let bounds = t.elapsed().as_secs_f64();
            integer = (encoded, meta);
            let phases = Phases {
                lifting,
                bounds,
                compression: 0.0,
                write: 0.0,
            };
            (&integer.0, &integer.1, phases)
        };
        let t = Instant::now();
        let bytes = encode_store(&path, encoded, meta, StoreOptions::default())?;
        phases.compression = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let summary = bytes.write(&path);
        phases.write = t.elapsed().as_secs_f64();
        let _ = std::fs::remove_file(&path);
        let summary = summary?;
        rows.push(StoreRow {
            transform: transform.name(),
            bytes: summary.bytes,
            coefficient_bytes: summary.level_bytes.iter().sum(),
            meta_bytes: summary.level_meta_bytes.iter().sum(),
            seconds: phases,
        });
    }
    Ok(rows)
}
