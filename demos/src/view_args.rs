//! The option groups the view-dependent commands share, declared once and
//! flattened into each: the selection (`--iso`, `--pixel-error`,
//! `--budget`), the image size, the camera (`--view`, `--camera`) and
//! refinement from disk (`--cache-mb`).

use crate::input::InputArgs;
use std::path::{Path, PathBuf};
use tetralod::camera::{Camera, View};
use tetralod::selection::SelectionParams;
use tetralod::{EncodedVolume, Error, Result};

/// What the selection refines: the isovalue, τ and the leaf budget
/// (`render`, `measure`, `fly` and `view`).
#[derive(clap::Args, Clone, Debug)]
pub struct SelectionArgs {
    /// Isovalue (inside means value ≥ iso).
    #[arg(long, value_parser = finite_f32)]
    pub iso: f32,
    /// Screen-space error bound τ in pixels.
    #[arg(long, default_value_t = 1.0)]
    pub pixel_error: f64,
    /// Stop refining at this many leaf tetrahedra.
    #[arg(long)]
    pub budget: Option<usize>,
}

impl SelectionArgs {
    /// The selection parameters, checked (τ ≥ 0).
    pub fn params(&self) -> Result<SelectionParams> {
        let tau = self.pixel_error;
        if tau.is_nan() || tau < 0.0 {
            return Err(Error::invalid(format!("--pixel-error {tau}: must be ≥ 0")));
        }
        Ok(SelectionParams {
            iso: self.iso,
            tau,
            budget: self.budget,
        })
    }
}

/// The view options shared by `render`, `measure` and `fly`: the selection
/// and the image size.
#[derive(clap::Args, Clone, Debug)]
pub struct ViewArgs {
    #[command(flatten)]
    pub selection: SelectionArgs,
    /// Image width in pixels (default: the camera file's, or 1920).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (default: the camera file's, or 1080).
    #[arg(long)]
    pub height: Option<u32>,
}

impl ViewArgs {
    /// The selection parameters, checked (τ ≥ 0, a positive size).
    pub fn params(&self) -> Result<SelectionParams> {
        let params = self.selection.params()?;
        if self.width.is_some() || self.height.is_some() {
            let (w, h) = self.size((1, 1));
            tetralod::limits::check_image_side(w, h)
                .map_err(|e| Error::invalid(format!("--width and --height: {e}")))?;
        }
        Ok(params)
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

/// Refinement from disk: a store read chunk by chunk through a cache
/// (`extract`, `render`, `fly` and `view`).
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct CacheArgs {
    /// Store input: refine from disk without loading the store, with a
    /// cache of this many MiB of decoded chunks.
    #[arg(long)]
    pub cache_mb: Option<usize>,
}

impl CacheArgs {
    /// With `--cache-mb`: the store to refine from disk and the cache size
    /// in bytes (an error when the input is not a store); else `None`.
    pub fn disk_store<'a>(&self, input: &'a InputArgs) -> Result<Option<(&'a Path, usize)>> {
        let Some(mb) = self.cache_mb else {
            return Ok(None);
        };
        match &input.input {
            Some(p) if crate::input::is_store(p) => Ok(Some((p, mb.max(1) << 20))),
            _ => Err(Error::invalid(
                "--cache-mb refines a .tlod store from disk: give a store as the input",
            )),
        }
    }
}

/// Parses a finite `f32` (an isovalue of NaN or ±inf selects no surface).
pub fn finite_f32(s: &str) -> std::result::Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(format!("{v} is not a finite number")),
        Err(e) => Err(e.to_string()),
    }
}
