//! `tetralod render`: one image of the adaptive isosurface for a view, made
//! with the GPU renderer or (`--cpu`, or without a GPU) the CPU ray caster.

use crate::frame_render::choose;
use crate::input::InputArgs;
use crate::report::Report;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use tetralod::adaptive::{AdaptiveEngine, FrameStats};
use tetralod::camera::{Camera, View};
use tetralod::selection::SelectionParams;
use tetralod::store::disk_volume::DiskVolume;
use tetralod::{EncodedVolume, Error, Mesh, Result};

/// The view options shared by `render`, `measure` and `fly`.
#[derive(clap::Args, Clone, Debug)]
pub struct ViewArgs {
    /// Isovalue (inside means value ≥ iso).
    #[arg(long)]
    pub iso: f32,
    /// Screen-space error bound τ in pixels.
    #[arg(long, default_value_t = 1.0)]
    pub pixel_error: f64,
    /// Stop refining at this many leaf tetrahedra.
    #[arg(long)]
    pub budget: Option<usize>,
    /// Image width in pixels (default: the camera file's, or 1920).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (default: the camera file's, or 1080).
    #[arg(long)]
    pub height: Option<u32>,
}

impl ViewArgs {
    pub fn params(&self) -> Result<SelectionParams> {
        let tau = self.pixel_error;
        if tau.is_nan() || tau < 0.0 {
            return Err(Error::invalid(format!("--pixel-error {tau}: must be ≥ 0")));
        }
        if self.width == Some(0) || self.height == Some(0) {
            return Err(Error::invalid("--width and --height must be positive"));
        }
        Ok(SelectionParams {
            iso: self.iso,
            tau,
            budget: self.budget,
        })
    }

    /// `(width, height)`: the options', else `default`'s.
    pub fn size(&self, default: (u32, u32)) -> (u32, u32) {
        (
            self.width.unwrap_or(default.0),
            self.height.unwrap_or(default.1),
        )
    }

    /// The camera of `--camera` or of `--view` (default iso, fitted to the
    /// volume, 45°), at the requested size, for a volume's world box
    /// `(lo, hi)`.
    pub fn camera_in_box(
        &self,
        camera: &Option<PathBuf>,
        view: &Option<String>,
        (lo, hi): ([f64; 3], [f64; 3]),
    ) -> Result<Camera> {
        if let Some(path) = camera {
            let c = Camera::load(path)?;
            let (width, height) = self.size((c.width, c.height));
            return Ok(Camera { width, height, ..c });
        }
        let view = View::parse(view.as_deref().unwrap_or("iso"))?;
        let (w, h) = self.size((1920, 1080));
        Ok(Camera::fit(lo, hi, view, w, h, 45.0))
    }
}

/// Where the camera comes from: a standard view or a camera file.
#[derive(clap::Args, Clone, Debug)]
pub struct CameraArgs {
    /// A standard view fitting the volume: iso, front, side or top (default iso).
    #[arg(long, conflicts_with = "camera")]
    pub view: Option<String>,
    /// Camera JSON file (eye, target, up, fovy_deg, width, height; world units).
    #[arg(long)]
    pub camera: Option<PathBuf>,
}

impl CameraArgs {
    /// The camera asked for (see [`ViewArgs::camera_in_box`]), checked.
    pub fn camera(&self, view_args: &ViewArgs, encoded: &EncodedVolume) -> Result<Camera> {
        self.camera_in_box(view_args, encoded.world_box())
    }

    /// [`CameraArgs::camera`] for a volume's world box.
    pub fn camera_in_box(
        &self,
        view_args: &ViewArgs,
        world_box: ([f64; 3], [f64; 3]),
    ) -> Result<Camera> {
        let camera = view_args.camera_in_box(&self.camera, &self.view, world_box)?;
        camera.validate()?;
        Ok(camera)
    }
}

/// An adaptive engine over the input in memory, or over a store read from
/// disk (`--cache-mb`).
pub enum AnyEngine {
    Memory(Box<AdaptiveEngine>),
    Disk(Box<AdaptiveEngine<Arc<DiskVolume>>>),
}

impl AnyEngine {
    /// The engine for the input: from disk with a cache of `cache_mb` MiB
    /// when given (the input must then be a store), else in memory.
    pub fn open(
        input: &InputArgs,
        view: &ViewArgs,
        cache_mb: Option<usize>,
        quiet: bool,
    ) -> Result<Self> {
        let Some(mb) = cache_mb else {
            return Ok(AnyEngine::Memory(Box::new(open_engine(
                input, view, quiet,
            )?)));
        };
        match &input.input {
            Some(p) if crate::input::is_store(p) => Ok(AnyEngine::Disk(Box::new(
                AdaptiveEngine::open(p, view.params()?, mb.max(1) << 20)?,
            ))),
            _ => Err(Error::invalid(
                "--cache-mb refines a .tlod store from disk: give a store as the input",
            )),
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
    /// Store input: refine from disk without loading the store, with a
    /// cache of this many MiB of decoded chunks.
    #[arg(long)]
    pub cache_mb: Option<usize>,
    /// Output image (PNG).
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    let tau = args.view_args.pixel_error;
    let mut engine = AnyEngine::open(&args.input, &args.view_args, args.cache_mb, args.json)?;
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
        args.view_args.iso,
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
        "iso": args.view_args.iso,
        "pixel_error": tau,
        "budget": args.view_args.budget,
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
