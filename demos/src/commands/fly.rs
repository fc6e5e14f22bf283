//! `tetralod fly`: a flythrough along a keyframed path (or an orbit),
//! refining frame to frame, with per-frame figures in a CSV, optional PNG
//! frames and, with `--measure`, the measured screen-space error per frame.
//!
//! Ctrl-C stops after the frame in progress; the frames and CSV rows
//! written so far stay (the CSV is rewritten atomically after every frame).

use super::render::AnyEngine;
use crate::frame_render::choose;
use crate::input::InputArgs;
use crate::report::Report;
use crate::view_args::{CacheArgs, ViewArgs};
use indicatif::{ProgressBar, ProgressStyle};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;
use tetralod::camera::flight_path::FlightPath;
use tetralod::image::raycast::Scene;
use tetralod::image::screen_error::{full_resolution_mesh, measure, percentile, ScreenError};
use tetralod::{Error, Result};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub view_args: ViewArgs,
    /// Keyframed camera path (JSON: {"keyframes": [{time, eye, target, up, fovy_deg}, …]}).
    #[arg(long, required_unless_present = "orbit", conflicts_with = "orbit")]
    pub path: Option<PathBuf>,
    /// Instead of a path: an orbit of this many frames around the volume.
    #[arg(long)]
    pub orbit: Option<usize>,
    /// Frames per second of the sampled path.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Folder for the PNG frames (frame_00000.png, …).
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// CSV file with one row per frame.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Also measure each frame's screen-space error against the
    /// full-resolution surface (ray cast; slow; not with --cache-mb: the
    /// reference surface needs the whole volume).
    #[arg(long, conflicts_with = "cache_mb")]
    pub measure: bool,
    #[command(flatten)]
    pub cache: CacheArgs,
    /// Render every frame (to time the renderer) without writing it;
    /// implied by --frames. Without either, frames are refined only.
    #[arg(long)]
    pub render: bool,
    /// Use the CPU ray caster even where a GPU is available.
    #[arg(long)]
    pub cpu: bool,
    /// A JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

/// The CSV columns, in order.
pub const COLUMNS: [&str; 11] = [
    "time_s",
    "splits",
    "merges",
    "leaves",
    "triangles",
    "selection_ms",
    "extraction_ms",
    "render_ms",
    "upload_kib",
    "max_projected_error_px",
    "budget_hit",
];
pub const MEASURED_COLUMNS: [&str; 4] = [
    "measured_p50_px",
    "measured_p99_px",
    "measured_max_px",
    "one_sided_fraction",
];

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    if !(args.fps.is_finite() && args.fps > 0.0) {
        return Err(Error::invalid(format!(
            "--fps {}: must be positive",
            args.fps
        )));
    }
    if args.orbit == Some(0) {
        return Err(Error::invalid("--orbit needs at least 1 frame"));
    }
    let (width, height) = args.view_args.size((1920, 1080));
    // Read the path before the (slower) store.
    let loaded = args
        .path
        .as_ref()
        .map(|p| FlightPath::load(p))
        .transpose()?;
    let mut engine = AnyEngine::open(&args.input, &args.view_args, args.cache, args.json)?;
    let path = match (loaded, args.orbit) {
        (Some(p), _) => p,
        (None, Some(n)) => {
            tetralod::limits::check_frames(n as f64, &format!("--orbit {n}"))?;
            let (lo, hi) = engine.world_box();
            FlightPath::orbit(lo, hi, n, args.fps, (width, height), 45.0)
        }
        (None, None) => return Err(Error::invalid("give --path FILE or --orbit N")),
    };
    let cameras = path.sample(args.fps, width, height)?;
    if let Some(dir) = &args.frames {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let full = if args.measure {
        let t = Instant::now();
        let encoded = engine.encoded().ok_or_else(|| {
            Error::invalid("--measure needs the volume in memory: drop --cache-mb")
        })?;
        let mesh = full_resolution_mesh(encoded, args.view_args.selection.iso);
        let scene = Scene::new(&mesh);
        report.say(format!(
            "reference: full-resolution surface, {} triangles, in {:.2} s",
            mesh.triangle_count(),
            t.elapsed().as_secs_f64()
        ));
        Some(scene)
    } else {
        None
    };
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        if let Err(e) = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)) {
            eprintln!("tetralod: warning: Ctrl-C handler not installed ({e}); an interrupt loses the frame in progress");
        }
    }
    let mut renderer =
        (args.render || args.frames.is_some()).then(|| choose(args.cpu, width, height));
    let mut header: Vec<&str> = COLUMNS.to_vec();
    if args.measure {
        header.extend(MEASURED_COLUMNS);
    }
    let mut csv = header.join(",") + "\n";
    let progress = if args.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(cameras.len() as u64)
    };
    progress.set_style(
        ProgressStyle::with_template("flying {bar:30} frame {pos}/{len} {elapsed} (eta {eta})")
            .expect("static template"),
    );
    let mut rows: Vec<Row> = Vec::new();
    // Frames whose refinement failed (a chunk that cannot be read): each is
    // reported and left out, and the flight goes on with the frames after.
    let mut failed = 0usize;
    let mut first_failure: Option<String> = None;
    for (f, (time, camera)) in cameras.iter().enumerate() {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let (mesh, stats) = match engine.update(camera) {
            Ok(x) => x,
            Err(e) => {
                let what = format!("frame {f} (t = {time:.3} s): {e}");
                if failed < MAX_REPORTED_FAILURES {
                    progress.suspend(|| eprintln!("tetralod: {what}"));
                }
                failed += 1;
                first_failure.get_or_insert(what);
                progress.inc(1);
                continue;
            }
        };
        let mut render_ms = None;
        let mut upload_kib = None;
        if let Some(renderer) = renderer.as_mut() {
            let t = Instant::now();
            let image = renderer.render(mesh, camera)?;
            render_ms = Some(1e3 * t.elapsed().as_secs_f64());
            upload_kib = renderer.last_upload_kib();
            if let Some(dir) = &args.frames {
                image.write_png(&dir.join(format!("frame_{f:05}.png")))?;
            }
        }
        let measured = full
            .as_ref()
            .map(|full| measure(&Scene::new(mesh), full, camera));
        let row = Row {
            time: *time,
            splits: stats.selection.splits,
            merges: stats.selection.merges,
            leaves: stats.selection.leaf_tetrahedra,
            triangles: stats.triangles,
            selection_ms: 1e3 * stats.selection_seconds,
            extraction_ms: 1e3 * stats.extraction_seconds,
            render_ms,
            upload_kib,
            max_projected_error: stats.max_projected_error,
            budget_hit: stats.selection.budget_hit,
            measured,
        };
        row.write_csv(&mut csv);
        if let Some(p) = &args.stats {
            tetralod::store::atomic_write::write_atomically(p, |w| w.write_all(csv.as_bytes()))?;
        }
        rows.push(row);
        progress.inc(1);
    }
    progress.finish_and_clear();
    summarise(
        &report,
        &args,
        renderer.as_ref().map(|r| r.describe()).as_deref(),
        &rows,
        cameras.len(),
        stop.load(Ordering::SeqCst),
    );
    match first_failure {
        None => Ok(()),
        Some(first) => Err(Error::invalid(format!(
            "{failed} of {} frames failed and were left out; the first: {first}",
            cameras.len()
        ))),
    }
}

/// Failed frames reported one by one; the count covers the rest.
const MAX_REPORTED_FAILURES: usize = 5;

struct Row {
    time: f64,
    splits: usize,
    merges: usize,
    leaves: usize,
    triangles: usize,
    selection_ms: f64,
    extraction_ms: f64,
    /// Empty when frames are not rendered.
    render_ms: Option<f64>,
    /// KiB of mesh sent to the GPU (empty for the CPU renderer).
    upload_kib: Option<f64>,
    max_projected_error: f64,
    budget_hit: bool,
    measured: Option<ScreenError>,
}

impl Row {
    fn write_csv(&self, out: &mut String) {
        let _ = write!(
            out,
            "{:.6},{},{},{},{},{:.3},{:.3},{},{},{:.6},{}",
            self.time,
            self.splits,
            self.merges,
            self.leaves,
            self.triangles,
            self.selection_ms,
            self.extraction_ms,
            self.render_ms.map_or(String::new(), |t| format!("{t:.3}")),
            self.upload_kib.map_or(String::new(), |k| format!("{k:.1}")),
            self.max_projected_error,
            self.budget_hit
        );
        if let Some(m) = &self.measured {
            let _ = write!(
                out,
                ",{:.6},{:.6},{:.6},{:.6}",
                m.p50_px, m.p99_px, m.max_px, m.one_sided_fraction
            );
        }
        out.push('\n');
    }
}

fn sorted(v: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = v.collect();
    v.sort_by(f64::total_cmp);
    v
}

fn summarise(
    report: &Report,
    args: &Args,
    renderer: Option<&str>,
    rows: &[Row],
    planned: usize,
    stopped: bool,
) {
    let update = sorted(rows.iter().map(|r| r.selection_ms + r.extraction_ms));
    let render = sorted(rows.iter().filter_map(|r| r.render_ms));
    let triangles = sorted(rows.iter().map(|r| r.triangles as f64));
    let budget_frames = rows.iter().filter(|r| r.budget_hit).count();
    let worst_bound = rows
        .iter()
        .filter(|r| !r.budget_hit)
        .map(|r| r.max_projected_error)
        .fold(0.0, f64::max);
    let p99s = sorted(rows.iter().filter_map(|r| r.measured.map(|m| m.p99_px)));
    let render_fps =
        (!render.is_empty()).then(|| 1e3 * render.len() as f64 / render.iter().sum::<f64>());
    let rendering = match (renderer, render_fps) {
        (Some(name), Some(fps)) => format!(
            "render ({name}) median {:.1} ms ({fps:.2} fps)",
            percentile(&render, 0.5)
        ),
        _ => "not rendered (--frames DIR or --render renders)".to_string(),
    };
    report.say(format!(
        "{} of {planned} frames{}: update (selection + extraction) median {:.2} ms, p95 {:.2} ms; triangles median {:.0}; {rendering}; max projected error {worst_bound:.3} px outside {budget_frames} budget-stopped frames",
        rows.len(),
        if stopped { " (interrupted)" } else { "" },
        percentile(&update, 0.5),
        percentile(&update, 0.95),
        percentile(&triangles, 0.5),
    ));
    if !p99s.is_empty() {
        report.say(format!(
            "measured p99 error per frame: median {:.3} px, worst {:.3} px (τ = {})",
            percentile(&p99s, 0.5),
            p99s.last().copied().unwrap_or(0.0),
            args.view_args.selection.pixel_error
        ));
    }
    if let Some(p) = &args.stats {
        report.say(format!("stats: {}", p.display()));
    }
    if let Some(d) = &args.frames {
        report.say(format!("frames: {}/frame_NNNNN.png", d.display()));
    }
    report.json(&serde_json::json!({
        "frames": rows.len(),
        "planned_frames": planned,
        "interrupted": stopped,
        "renderer": renderer,
        "pixel_error": args.view_args.selection.pixel_error,
        "update_ms": {"median": percentile(&update, 0.5), "p95": percentile(&update, 0.95)},
        "render_ms": render_fps.map(|_| serde_json::json!({"median": percentile(&render, 0.5)})),
        "render_fps": render_fps,
        "triangles_median": percentile(&triangles, 0.5),
        "budget_hit_frames": budget_frames,
        "max_projected_error": worst_bound,
        "measured_p99_px": if p99s.is_empty() { serde_json::Value::Null } else {
            serde_json::json!({"median": percentile(&p99s, 0.5), "max": p99s.last()})
        },
    }));
}
