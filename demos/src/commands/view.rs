//! `tetralod view`: look at an adaptive isosurface interactively, or (with
//! `--script`) run the viewer's loop without a window and write its frames.

use crate::input::InputArgs;
use crate::report::Report;
use crate::view_args::{CacheArgs, SelectionArgs};
use crate::viewer::script;
use crate::viewer::state::ViewerState;
use crate::viewer::worker::{Opened, Opener};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tetralod::store::disk_volume::DiskVolume;
use tetralod::{Error, Result};
use tetralod_render::RenderOptions;

#[derive(clap::Args)]
#[command(
    after_help = "In the window, +/− or the HUD slider change the isovalue and [ ] or the \
HUD the pixel error; with --cache-mb the view is progressive: finer chunks appear as they are read."
)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub selection: SelectionArgs,
    #[command(flatten)]
    pub cache: CacheArgs,
    /// Start with the wireframe overlay on (F toggles it).
    #[arg(long)]
    pub wireframe: bool,
    /// No window: run this script of actions (JSON) and write its frames.
    #[arg(long, requires = "frames")]
    pub script: Option<PathBuf>,
    /// With --script: directory for the numbered PNG frames.
    #[arg(long, requires = "script")]
    pub frames: Option<PathBuf>,
    /// With --script: frame size in pixels.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 360)]
    pub height: u32,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let params = args.selection.params()?;
    let input = args.input.clone();
    let cache = args.cache;
    let open: Opener = Box::new(move || match cache.disk_store(&input)? {
        Some((store, bytes)) => Ok(Opened::Disk(DiskVolume::open(store, bytes)?)),
        None => input
            .open_adaptive(true)
            .map(|v| Opened::Memory(Box::new(v))),
    });
    let options = RenderOptions {
        wireframe: args.wireframe,
        shading: Default::default(),
    };
    match (&args.script, &args.frames) {
        (Some(path), Some(dir)) => {
            tetralod::limits::check_image_side(args.width, args.height)
                .map_err(|e| Error::invalid(format!("--width and --height: {e}")))?;
            let steps = script::load(path)?;
            let mut state = ViewerState::new(open, params, (args.width, args.height));
            state.wireframe = args.wireframe;
            run_script(&args, &mut state, &steps, dir)
        }
        _ => {
            let mut state = ViewerState::new(open, params, (1280, 720));
            state.wireframe = args.wireframe;
            crate::viewer::window::run(state, options)
        }
    }
}

fn run_script(
    args: &Args,
    state: &mut ViewerState,
    steps: &[script::Step],
    dir: &std::path::Path,
) -> Result<()> {
    let report = Report::new(args.json);
    std::fs::create_dir_all(dir).map_err(|e| {
        Error::invalid(format!(
            "{}: cannot create the frame directory: {e}",
            dir.display()
        ))
    })?;
    let mut renderer = crate::frame_render::choose(false, args.width, args.height);
    let records = script::run(state, steps, Duration::from_secs(600), |state, index| {
        let t = Instant::now();
        let camera = state.camera().expect("settled once, so the camera exists");
        renderer.set_wireframe(state.wireframe);
        let image = renderer.render(&state.mesh, &camera)?;
        image.write_png(&dir.join(format!("frame_{index:05}.png")))?;
        Ok(t.elapsed().as_secs_f64() * 1e3)
    })?;
    let settled = records.iter().filter(|r| r.settled).count();
    report.say(format!(
        "{} frames ({} settled) written to {} with {}",
        records.len(),
        settled,
        dir.display(),
        renderer.describe()
    ));
    report.json(&serde_json::json!({
        "frames": records,
        "renderer": renderer.name(),
    }));
    Ok(())
}
