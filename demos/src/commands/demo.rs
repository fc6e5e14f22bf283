//! `tetralod demo`: the main job on a built-in dataset, no files needed —
//! the store, Table 1, uniform meshes, the view-dependent mesh of the fitted
//! view at τ = 1 px with its measured screen error, a picture of both
//! surfaces, and an error-bounded orbit.

use crate::report::Report;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tetralod::adaptive::{AdaptiveEngine, FrameStats};
use tetralod::camera::flight_path::FlightPath;
use tetralod::camera::{Camera, View};
use tetralod::image::raycast::Scene;
use tetralod::image::screen_error::{measure, percentile, ScreenError};
use tetralod::image::RgbaImage;
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::selection::SelectionParams;
use tetralod::wavelet::reconstruct::table1;
use tetralod::{Error, Mesh, Result};

#[derive(clap::Args)]
pub struct Args {
    /// Folder for the store and meshes.
    #[arg(short, long, default_value = "tetralod-demo")]
    pub output: PathBuf,
    /// The built-in field, e.g. marschner-lobb:128 or torus:96.
    #[arg(long, default_value = "marschner-lobb:128")]
    pub synthetic: String,
    #[arg(long)]
    pub json: bool,
}

/// The image size of the preview, the comparison and the orbit.
const WIDTH: u32 = 960;
const HEIGHT: u32 = 540;
/// The screen-space error bound of the view-dependent meshes, in pixels.
const TAU: f64 = 1.0;
/// Frames of the orbit, and every how many of them the error is measured
/// (a measurement ray casts both surfaces through every pixel).
const ORBIT_FRAMES: usize = 24;
const MEASURE_EVERY: usize = 6;
/// Columns of white between the two halves of the comparison.
const GAP: u32 = 4;

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    std::fs::create_dir_all(&args.output).map_err(|e| Error::io(&args.output, e))?;
    let (kind, size) = Synthetic::parse(&args.synthetic)?;
    let iso = kind.default_iso();
    let volume = generate(kind, size);
    report.say(format!(
        "dataset: {kind} {size}³ (built in), isovalue {iso}"
    ));
    let t0 = std::time::Instant::now();
    let encoded = super::encode::encode_with_progress(&volume, None, args.json)?;
    let encode_seconds = t0.elapsed().as_secs_f64();
    let meta = super::encode::meta_with_progress(&encoded, args.json);
    let store = args.output.join(format!("{kind}.tlod"));
    let summary = tetralod::store::write_store(&store, &encoded, &meta)?;
    report.say(format!(
        "encoded in {encode_seconds:.3} s, K = {}; store {} ({} bytes)",
        encoded.lattice.octaves,
        store.display(),
        summary.bytes
    ));
    let rows = table1(&volume, &encoded);
    report.say("Table 1 (RMS error as a fraction of the range):");
    super::rms::print_table(&report, &rows);
    let finest = encoded.lattice.finest_level();
    let coarse = finest.saturating_sub(6);
    let mut meshes = Vec::new();
    let mut full_mesh = None;
    for (name, level) in [("coarse", coarse), ("full", finest)] {
        let (mesh, stats) = tetralod::surface::uniform::extract_uniform(&encoded, level, iso);
        let path = args.output.join(format!("{kind}-{name}-level{level}.obj"));
        tetralod::mesh::write_mesh(&path, &mesh)?;
        report.say(format!(
            "level {level:>2} ({name}): {:>8} triangles {:>8} vertices in {:.3} s -> {}",
            mesh.triangle_count(),
            mesh.vertex_count(),
            stats.decode_seconds + stats.extract_seconds,
            path.display()
        ));
        meshes.push(serde_json::json!({
            "level": level, "triangles": mesh.triangle_count(),
            "vertices": mesh.vertex_count(), "path": path,
        }));
        full_mesh = Some(mesh);
    }
    let full_mesh = full_mesh.expect("the full level is extracted");
    let (lo, hi) = encoded.world_box();
    let camera = Camera::fit(lo, hi, View::Iso, WIDTH, HEIGHT, 45.0);
    // The full-resolution surface: the preview, the right half of the
    // comparison and the reference of every measurement.
    let full = Scene::new(&full_mesh);
    let full_image = full.render(&camera);
    let preview = args.output.join(format!("{kind}-preview.png"));
    full_image.write_png(&preview)?;
    report.say(format!(
        "preview (CPU ray caster, iso view, {WIDTH}×{HEIGHT}, full level): {}",
        preview.display()
    ));

    let params = SelectionParams {
        iso,
        tau: TAU,
        budget: None,
    };
    let mut engine = AdaptiveEngine::new(Arc::new(encoded), Arc::new(meta), params);
    let adaptive = adaptive_view(
        &report,
        &mut engine,
        &camera,
        (&full, &full_mesh, full_image),
        &args.output.join(format!("{kind}-adaptive-tau{TAU}.obj")),
        &args.output.join(format!("{kind}-adaptive-vs-full.png")),
    )?;
    let orbit = orbit(&report, &mut engine, &full, (lo, hi));
    report.json(&serde_json::json!({
        "dataset": format!("{kind}:{size}"),
        "octaves": engine.encoded().lattice.octaves,
        "store": store,
        "rms": {"octaves": engine.encoded().lattice.octaves, "rows": rows},
        "meshes": meshes,
        "preview": preview,
        "adaptive": adaptive,
        "orbit": orbit,
    }));
    Ok(())
}

/// The view-dependent mesh of the fitted view at τ: written as OBJ, its
/// screen error measured against the full level, and both drawn side by
/// side (adaptive left, full level right). Returns the JSON summary.
fn adaptive_view(
    report: &Report,
    engine: &mut AdaptiveEngine,
    camera: &Camera,
    (full, full_mesh, full_image): (&Scene, &Mesh, RgbaImage),
    obj: &Path,
    comparison: &Path,
) -> Result<serde_json::Value> {
    let (mesh, stats) = engine.update(camera);
    tetralod::mesh::write_mesh(obj, mesh)?;
    let scene = Scene::new(mesh);
    let e = measure(&scene, full, camera);
    let image = RgbaImage::side_by_side(&[scene.render(camera), full_image], GAP);
    image.write_png(comparison)?;
    let full_triangles = full_mesh.triangle_count();
    report.say(format!(
        "adaptive (τ = {TAU} px, iso view {WIDTH}×{HEIGHT}): {} triangles ({:.1}% of the full level's {full_triangles}), {} leaves, update {:.1} ms -> {}",
        stats.triangles,
        100.0 * stats.triangles as f64 / full_triangles.max(1) as f64,
        stats.selection.leaf_tetrahedra,
        update_ms(&stats),
        obj.display()
    ));
    report.say(measured_line(&e));
    report.say(format!(
        "comparison (CPU ray caster; left adaptive, right full level): {}",
        comparison.display()
    ));
    Ok(serde_json::json!({
        "tau_px": TAU,
        "triangles": stats.triangles,
        "full_triangles": full_triangles,
        "leaves": stats.selection.leaf_tetrahedra,
        "update_ms": update_ms(&stats),
        "path": obj,
        "comparison": comparison,
        "measured": e,
    }))
}

/// An orbit of [`ORBIT_FRAMES`] frames refined frame to frame, every
/// [`MEASURE_EVERY`]th one measured. Returns the JSON summary.
fn orbit(
    report: &Report,
    engine: &mut AdaptiveEngine,
    full: &Scene,
    (lo, hi): ([f64; 3], [f64; 3]),
) -> serde_json::Value {
    let fps = 30.0;
    let path = FlightPath::orbit(lo, hi, ORBIT_FRAMES, fps, (WIDTH, HEIGHT), 45.0);
    let cameras = path
        .sample(fps, WIDTH, HEIGHT)
        .expect("the demo's orbit has few frames");
    let mut updates = Vec::with_capacity(cameras.len());
    let mut p99s = Vec::new();
    for (f, (_, camera)) in cameras.iter().enumerate() {
        let (mesh, stats) = engine.update(camera);
        updates.push(update_ms(&stats));
        if f % MEASURE_EVERY == 0 {
            p99s.push(measure(&Scene::new(mesh), full, camera).p99_px);
        }
    }
    updates.sort_by(f64::total_cmp);
    p99s.sort_by(f64::total_cmp);
    let worst = p99s.last().copied().unwrap_or(0.0);
    report.say(format!(
        "orbit ({} frames, τ = {TAU} px, {WIDTH}×{HEIGHT}): update (selection + extraction) median {:.1} ms; measured p99 on {} frames: median {:.3} px, worst {worst:.3} px",
        cameras.len(),
        percentile(&updates, 0.5),
        p99s.len(),
        percentile(&p99s, 0.5),
    ));
    serde_json::json!({
        "frames": cameras.len(),
        "tau_px": TAU,
        "update_ms": {"median": percentile(&updates, 0.5)},
        "measured_frames": p99s.len(),
        "measured_p99_px": {"worst": worst, "median": percentile(&p99s, 0.5)},
    })
}

/// Selection plus extraction time of a frame, in milliseconds.
fn update_ms(stats: &FrameStats) -> f64 {
    1e3 * (stats.selection_seconds + stats.extraction_seconds)
}

/// The measured error of the fitted view, for people.
fn measured_line(e: &ScreenError) -> String {
    format!(
        "measured screen error against the full level ({} pixels both cover): p50 {:.3} px, p99 {:.3} px, max {:.3} px; one-sided {:.2}% of the covered pixels",
        e.both_pixels,
        e.p50_px,
        e.p99_px,
        e.max_px,
        100.0 * e.one_sided_fraction
    )
}
