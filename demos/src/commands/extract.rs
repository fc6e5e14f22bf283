//! `tetralod extract`: an isosurface mesh, at a uniform level or adapted to
//! a view with a screen-space error bound.

use crate::input::InputArgs;
use crate::report::Report;
use crate::view_args::CacheArgs;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::{Camera, View};
use tetralod::selection::SelectionParams;
use tetralod::{EncodedVolume, Error, Result};

#[derive(clap::Args)]
#[command(
    after_help = "Adapted to a view (instead of a uniform level): give --camera, --view, \
--pixel-error, --budget or, with a store as the input, --cache-mb."
)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    /// Isovalue (inside means value ≥ iso).
    #[arg(long, value_parser = crate::view_args::finite_f32)]
    pub iso: f32,
    /// Uniform level 0 … 3K (default 3K: full resolution).
    #[arg(long, conflicts_with_all = ["camera", "view", "pixel_error", "budget", "cache_mb"])]
    pub level: Option<u32>,
    /// View-dependent: camera JSON file (eye, target, up, fovy_deg, width, height; world units).
    #[arg(long, conflicts_with = "view")]
    pub camera: Option<PathBuf>,
    /// View-dependent: a camera fitting the whole volume (1920×1080, 45°).
    #[arg(long)]
    pub view: Option<String>,
    /// View-dependent: screen-space error bound τ in pixels (default 1;
    /// 0 refines fully wherever the isovalue can pass).
    #[arg(long)]
    pub pixel_error: Option<f64>,
    /// View-dependent: stop refining at this many leaf tetrahedra.
    #[arg(long)]
    pub budget: Option<usize>,
    // View-dependent, with a store as the input.
    #[command(flatten)]
    pub cache: CacheArgs,
    /// Output mesh: .obj or .ply.
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub json: bool,
    /// RGB input (an RGB volume, or NAME.tlod naming NAME.{r,g,b}.tlod): the
    /// isosurface of V = max(R, G, B) at a uniform level, with vertex colours.
    #[arg(long, conflicts_with_all = ["camera", "view", "pixel_error", "budget", "cache_mb"])]
    pub rgb: bool,
}

impl Args {
    fn adaptive(&self) -> bool {
        self.camera.is_some()
            || self.view.is_some()
            || self.pixel_error.is_some()
            || self.budget.is_some()
            || self.cache.cache_mb.is_some()
    }
}

pub fn run(args: Args) -> Result<()> {
    if args.rgb {
        return crate::colour_input::run_extract(
            &args.input,
            args.level,
            args.iso,
            &args.output,
            args.json,
        );
    }
    if args.adaptive() {
        run_adaptive(args)
    } else {
        run_uniform(args)
    }
}

fn run_uniform(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    let t_open = Instant::now();
    let encoded = args.input.open_encoded(args.json)?;
    let open_seconds = t_open.elapsed().as_secs_f64();
    let finest = encoded.lattice.finest_level();
    let level = args.level.unwrap_or(finest);
    if level > finest {
        return Err(Error::invalid(format!(
            "--level {level}: this volume has levels 0 … {finest}"
        )));
    }
    let (mesh, stats) = tetralod::surface::uniform::extract_uniform(&encoded, level, args.iso);
    let t_write = Instant::now();
    tetralod::mesh::write_mesh(&args.output, &mesh)?;
    let write_seconds = t_write.elapsed().as_secs_f64();
    let total = stats.decode_seconds + stats.extract_seconds;
    report.say(format!(
        "level {level} of {finest}, iso {}: {} triangles, {} vertices, {:.3} s (decode {:.3} s, extract {:.3} s); wrote {}",
        args.iso,
        mesh.triangle_count(),
        mesh.vertex_count(),
        total,
        stats.decode_seconds,
        stats.extract_seconds,
        args.output.display()
    ));
    report.json(&serde_json::json!({
        "mode": "uniform",
        "triangles": mesh.triangle_count(),
        "vertices": mesh.vertex_count(),
        "level": level,
        "iso": args.iso,
        "active_cells": stats.active_cells,
        "output": args.output,
        "seconds": {
            "total": total,
            "decode": stats.decode_seconds,
            "extract": stats.extract_seconds,
            "open": open_seconds,
            "write": write_seconds,
        },
    }));
    Ok(())
}

/// The camera of `--camera` or `--view` (default: the iso view).
pub fn camera_for(
    camera: &Option<PathBuf>,
    view: &Option<String>,
    encoded: &EncodedVolume,
) -> Result<Camera> {
    camera_for_box(camera, view, encoded.world_box())
}

/// [`camera_for`] for a volume's world box.
fn camera_for_box(
    camera: &Option<PathBuf>,
    view: &Option<String>,
    (lo, hi): ([f64; 3], [f64; 3]),
) -> Result<Camera> {
    if let Some(path) = camera {
        return Camera::load(path);
    }
    let view = View::parse(view.as_deref().unwrap_or("iso"))?;
    Ok(Camera::fit(lo, hi, view, 1920, 1080, 45.0))
}

fn run_adaptive(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    let tau = args.pixel_error.unwrap_or(1.0);
    if tau.is_nan() || tau < 0.0 {
        return Err(Error::invalid(format!("--pixel-error {tau}: must be ≥ 0")));
    }
    let params = SelectionParams {
        iso: args.iso,
        tau,
        budget: args.budget,
    };
    let t_open = Instant::now();
    let mut disk_engine = None;
    let mut memory_engine = None;
    let mut cache = None;
    let (camera, open_seconds, (mesh, stats)) =
        if let Some((store, bytes)) = args.cache.disk_store(&args.input)? {
            let disk_engine = disk_engine.insert(AdaptiveEngine::open(store, params, bytes)?);
            let open_seconds = t_open.elapsed().as_secs_f64();
            let camera = camera_for_box(&args.camera, &args.view, disk_engine.world_box())?;
            let volume = Arc::clone(disk_engine.volume());
            let frame = disk_engine.try_update(&camera)?;
            cache = Some(volume.cache_stats());
            (camera, open_seconds, frame)
        } else {
            let (encoded, meta) = args.input.open_adaptive(args.json)?;
            let open_seconds = t_open.elapsed().as_secs_f64();
            let camera = camera_for(&args.camera, &args.view, &encoded)?;
            let memory_engine = memory_engine.insert(AdaptiveEngine::new(
                Arc::new(encoded),
                Arc::new(meta),
                params,
            ));
            (camera, open_seconds, memory_engine.update(&camera))
        };
    let t_write = Instant::now();
    tetralod::mesh::write_mesh(&args.output, mesh)?;
    let write_seconds = t_write.elapsed().as_secs_f64();
    let total = stats.selection_seconds + stats.extraction_seconds;
    report.say(format!(
        "τ = {tau} px, iso {}: {} splits, {} leaves ({} marched), {} triangles, {} vertices, {} coefficient reads",
        args.iso,
        stats.selection.splits,
        stats.selection.leaf_tetrahedra,
        stats.active_leaves,
        stats.triangles,
        stats.vertices,
        stats.coefficient_reads
    ));
    report.say(format!(
        "time: selection {:.3} s, extraction {:.3} s, total {:.3} s; max projected error {:.3} px{}; wrote {}",
        stats.selection_seconds,
        stats.extraction_seconds,
        total,
        stats.max_projected_error,
        if stats.selection.budget_hit { " (budget hit: the bound is NOT met)" } else { "" },
        args.output.display()
    ));
    if let Some(c) = &cache {
        report.say(format!(
            "store chunks read: {} ({:.1} MB decoded in {:.3} s, all threads), {} resident",
            c.chunks_read,
            c.bytes_read as f64 / 1e6,
            c.load_nanos as f64 * 1e-9,
            c.resident_chunks
        ));
    }
    report.json(&serde_json::json!({
        "chunks_read": cache.as_ref().map(|c| c.chunks_read),
        "chunk_bytes_decoded": cache.as_ref().map(|c| c.bytes_read),
        "chunk_read_seconds": cache.as_ref().map(|c| c.load_nanos as f64 * 1e-9),
        "mode": "adaptive",
        "triangles": stats.triangles,
        "vertices": stats.vertices,
        "iso": args.iso,
        "pixel_error": tau,
        "budget": args.budget,
        "budget_hit": stats.selection.budget_hit,
        "splits": stats.selection.splits,
        "split_diamonds": stats.selection.split_diamonds,
        "leaves": stats.selection.leaf_tetrahedra,
        "active_leaves": stats.active_leaves,
        "coefficient_reads": stats.coefficient_reads,
        "max_projected_error": stats.max_projected_error,
        "camera": camera,
        "output": args.output,
        "seconds": {
            "total": total,
            "selection": stats.selection_seconds,
            "extraction": stats.extraction_seconds,
            "open": open_seconds,
            "write": write_seconds,
        },
    }));
    // The process ends next: freeing the engine (hundreds of MB in many
    // allocations) would only delay the exit.
    std::mem::forget((disk_engine, memory_engine));
    Ok(())
}
