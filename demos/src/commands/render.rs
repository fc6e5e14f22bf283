//! `tetralod render`: one image of the adaptive isosurface for a view, made
//! with the GPU renderer or (`--cpu`, or without a GPU) the CPU ray caster.

use crate::frame_render::choose;
use crate::input::InputArgs;
use crate::report::Report;
use crate::view_args::{CacheArgs, CameraArgs, ViewArgs};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use tetralod::adaptive::{AdaptiveEngine, FrameStats};
use tetralod::camera::Camera;
use tetralod::store::disk_volume::DiskVolume;
use tetralod::{EncodedVolume, Mesh, Result};

/// An adaptive engine over the input in memory, or over a store read from
/// disk (`--cache-mb`).
pub enum AnyEngine {
    Memory(Box<AdaptiveEngine>),
    Disk(Box<AdaptiveEngine<Arc<DiskVolume>>>),
}

impl AnyEngine {
    /// The engine for the input: from disk through the cache of
    /// `--cache-mb` when given (the input must then be a store), else in
    /// memory.
    pub fn open(input: &InputArgs, view: &ViewArgs, cache: CacheArgs, quiet: bool) -> Result<Self> {
        match cache.disk_store(input)? {
            Some((store, bytes)) => Ok(AnyEngine::Disk(Box::new(AdaptiveEngine::open(
                store,
                view.params()?,
                bytes,
            )?))),
            None => Ok(AnyEngine::Memory(Box::new(open_engine(
                input, view, quiet,
            )?))),
        }
    }

    pub fn world_box(&self) -> ([f64; 3], [f64; 3]) {
        match self {
            AnyEngine::Memory(e) => e.world_box(),
            AnyEngine::Disk(e) => e.world_box(),
        }
    }

    /// The encoded volume, in memory only.
    pub fn encoded(&self) -> Option<&EncodedVolume> {
        match self {
            AnyEngine::Memory(e) => Some(e.encoded()),
            AnyEngine::Disk(_) => None,
        }
    }

    pub fn update(&mut self, camera: &Camera) -> Result<(&Mesh, FrameStats)> {
        match self {
            AnyEngine::Memory(e) => Ok(e.update(camera)),
            AnyEngine::Disk(e) => e.try_update(camera),
        }
    }
}

/// An adaptive engine for the input and the options.
pub fn open_engine(input: &InputArgs, view: &ViewArgs, quiet: bool) -> Result<AdaptiveEngine> {
    let params = view.params()?;
    let (encoded, meta) = input.open_adaptive(quiet)?;
    Ok(AdaptiveEngine::new(
        Arc::new(encoded),
        Arc::new(meta),
        params,
    ))
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub view_args: ViewArgs,
    #[command(flatten)]
    pub camera_args: CameraArgs,
    /// Use the CPU ray caster even where a GPU is available.
    #[arg(long)]
    pub cpu: bool,
    #[command(flatten)]
    pub cache: CacheArgs,
    /// Output image (PNG).
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    let tau = args.view_args.selection.pixel_error;
    let mut engine = AnyEngine::open(&args.input, &args.view_args, args.cache, args.json)?;
    let camera = args
        .camera_args
        .camera_in_box(&args.view_args, engine.world_box())?;
    let (mesh, stats) = engine.update(&camera)?;
    let mut renderer = choose(args.cpu, camera.width, camera.height);
    let t = Instant::now();
    let image = renderer.render(mesh, &camera)?;
    let render_seconds = t.elapsed().as_secs_f64();
    image.write_png(&args.output)?;
    report.say(format!(
        "τ = {tau} px, iso {}: {} triangles, {} leaves; selection {:.3} s, extraction {:.3} s; max projected error {:.3} px{}",
        args.view_args.selection.iso,
        stats.triangles,
        stats.selection.leaf_tetrahedra,
        stats.selection_seconds,
        stats.extraction_seconds,
        stats.max_projected_error,
        if stats.selection.budget_hit { " (budget hit: the bound is NOT met)" } else { "" },
    ));
    report.say(format!(
        "rendered {}×{} with the {} renderer in {:.3} s; wrote {}",
        camera.width,
        camera.height,
        renderer.describe(),
        render_seconds,
        args.output.display()
    ));
    report.json(&serde_json::json!({
        "renderer": renderer.name(),
        "width": camera.width,
        "height": camera.height,
        "iso": args.view_args.selection.iso,
        "pixel_error": tau,
        "budget": args.view_args.selection.budget,
        "budget_hit": stats.selection.budget_hit,
        "triangles": stats.triangles,
        "leaves": stats.selection.leaf_tetrahedra,
        "max_projected_error": stats.max_projected_error,
        "camera": camera,
        "output": args.output,
        "seconds": {
            "selection": stats.selection_seconds,
            "extraction": stats.extraction_seconds,
            "render": render_seconds,
        },
    }));
    Ok(())
}
