//! `tetralod measure`: the measured screen-space error of one view — the
//! adaptive surface at τ (or a uniform level's) against the full-resolution
//! surface, ray cast through every pixel (`tetralod::image::screen_error`
//! defines the distance).

use crate::input::InputArgs;
use crate::report::Report;
use crate::view_args::{CameraArgs, ViewArgs};
use std::sync::Arc;
use std::time::Instant;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::image::raycast::Scene;
use tetralod::image::screen_error::{full_resolution_mesh, measure};
use tetralod::Result;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub view_args: ViewArgs,
    #[command(flatten)]
    pub camera_args: CameraArgs,
    /// Measure the uniform level 0 … 3K instead of the adaptive surface.
    #[arg(long)]
    pub level: Option<u32>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    let iso = args.view_args.selection.iso;
    // A uniform level needs the encoded volume only; the adaptive surface
    // also needs the diamonds' metadata (computed for a volume file).
    let (encoded, mut engine) = match args.level {
        Some(_) => (Arc::new(args.input.open_encoded(args.json)?), None),
        None => {
            let params = args.view_args.params()?;
            let (encoded, meta) = args.input.open_adaptive(args.json)?;
            let encoded = Arc::new(encoded);
            let engine = AdaptiveEngine::new(encoded.clone(), Arc::new(meta), params);
            (encoded, Some(engine))
        }
    };
    let camera = args.camera_args.camera(&args.view_args, &encoded)?;
    let t = Instant::now();
    let full_mesh = full_resolution_mesh(&encoded, iso);
    let full = Scene::new(&full_mesh);
    let reference_seconds = t.elapsed().as_secs_f64();
    let finest = encoded.lattice.finest_level();
    let uniform;
    let (mesh, stats) = match engine.as_mut() {
        Some(engine) => engine.update(&camera),
        None => {
            let level = args.level.unwrap_or(finest);
            if level > finest {
                return Err(tetralod::Error::invalid(format!(
                    "--level {level}: this volume has levels 0 … {finest}"
                )));
            }
            let t = Instant::now();
            uniform = tetralod::surface::uniform::extract_uniform(&encoded, level, iso).0;
            let mut stats = tetralod::FrameStats {
                triangles: uniform.triangle_count(),
                ..Default::default()
            };
            stats.extraction_seconds = t.elapsed().as_secs_f64();
            (&uniform, stats)
        }
    };
    let t = Instant::now();
    let adaptive = Scene::new(mesh);
    let e = measure(&adaptive, &full, &camera);
    let measure_seconds = t.elapsed().as_secs_f64();
    let tau = args.view_args.selection.pixel_error;
    let what = match args.level {
        Some(level) => format!("level {level} of {finest}"),
        None => format!("τ = {tau} px, adaptive"),
    };
    report.say(format!(
        "{what}, {}×{}: {} triangles, full resolution {} triangles",
        camera.width,
        camera.height,
        stats.triangles,
        full_mesh.triangle_count()
    ));
    report.say(format!(
        "measured error over {} pixels both surfaces cover: p50 {:.3} px, p99 {:.3} px, max {:.3} px; one-sided {:.4} ({} pixels){}",
        e.both_pixels,
        e.p50_px,
        e.p99_px,
        e.max_px,
        e.one_sided_fraction,
        e.one_sided_pixels,
        match args.level {
            Some(_) => String::new(),
            None => format!(
                "; p99 ≤ τ: {}{}",
                if e.p99_px <= tau { "yes" } else { "NO" },
                if stats.selection.budget_hit { " (budget hit: the bound is NOT met)" } else { "" }
            ),
        },
    ));
    report.json(&serde_json::json!({
        "pixel_error": args.level.is_none().then_some(tau),
        "level": args.level,
        "iso": args.view_args.selection.iso,
        "width": camera.width,
        "height": camera.height,
        "triangles": stats.triangles,
        "full_triangles": full_mesh.triangle_count(),
        "budget_hit": stats.selection.budget_hit,
        "max_projected_error": stats.max_projected_error,
        "measured": e,
        "camera": camera,
        "seconds": {
            "reference": reference_seconds,
            "selection": stats.selection_seconds,
            "extraction": stats.extraction_seconds,
            "measure": measure_seconds,
        },
    }));
    Ok(())
}
