//! `tetralod fig7`: the paper's Figure 7 — a 2D Gaussian at the coarsest
//! level of √2 subdivision, (a) original, (b) √2-subdivision wavelets,
//! (c) bilinear B-spline wavelets — with over/undershoot and RMS, height-
//! field meshes (OBJ) and images (PNG).

use crate::report::Report;
use std::path::PathBuf;
use tetralod::image::colormap::{field_image, ColourMap};
use tetralod::image::RgbaImage;
use tetralod::mesh::write_mesh;
use tetralod::paper::fig7::{run as run_fig7, Deviation, Fig7Params};
use tetralod::paper::planar::height_field::{grid_mesh, HeightField};
use tetralod::{Error, Result};

#[derive(clap::Args)]
pub struct Args {
    /// Folder for the meshes and images (created if missing).
    #[arg(short = 'o', long = "output", default_value = "fig7")]
    pub output: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// The Gaussian's standard deviation.
    #[arg(long, default_value_t = 0.25)]
    pub sigma: f64,
    /// Number of octaves K (the coarsest level has ratio 2^{2K}).
    #[arg(long, default_value_t = 3)]
    pub octaves: u32,
    /// Averaging weight α of the √2-subdivision wavelets, in (0, 1].
    #[arg(long, default_value_t = 0.5)]
    pub alpha: f64,
    /// Samples per axis.
    #[arg(long, default_value_t = 64)]
    pub samples: usize,
    /// Height tolerance of the adaptive bintree mesh of (a) written beside
    /// the panels (fig7_adaptive.obj).
    #[arg(long, default_value_t = 0.01)]
    pub tau: f64,
}

/// Pixels per sample in the images.
const IMAGE_SCALE: u32 = 4;

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    let params = Fig7Params {
        samples: args.samples,
        sigma: args.sigma,
        octaves: args.octaves,
        alpha: args.alpha,
    };
    let fig = run_fig7(params)?;
    std::fs::create_dir_all(&args.output).map_err(|e| Error::io(&args.output, e))?;
    let n = params.samples;
    let origin = [-1.0, -1.0];
    let spacing = [2.0 / (n - 1) as f64; 2];
    let panels = [("a", &fig.original), ("b", &fig.sqrt2), ("c", &fig.bspline)];
    // One value range for all panels, so over- and undershoots show.
    let lo = panels
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .fold(f64::INFINITY, f64::min);
    let hi = panels
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .fold(f64::NEG_INFINITY, f64::max);
    let mut images = Vec::new();
    for (name, values) in panels {
        let mesh_path = args.output.join(format!("fig7_{name}.obj"));
        write_mesh(&mesh_path, &grid_mesh([n, n], values, origin, spacing))?;
        let side = n as u32;
        let img = field_image(side, side, values, (lo, hi), ColourMap::Ramp).upscaled(IMAGE_SCALE);
        img.write_rgb_png(&args.output.join(format!("fig7_{name}.png")))?;
        images.push(img);
    }
    // The crack-free adaptive height field of the original (B-spline
    // approximations on the triangle bintree), beside the panels.
    let mut hf = HeightField::encode([n, n], &fig.original, params.octaves)?;
    hf.origin = origin;
    hf.spacing = spacing;
    let adaptive = hf.mesh(&hf.select(args.tau));
    write_mesh(&args.output.join("fig7_adaptive.obj"), &adaptive)?;
    RgbaImage::side_by_side(&images, 2 * IMAGE_SCALE)
        .write_rgb_png(&args.output.join("fig7.png"))?;
    report.say(format!(
        "Figure 7: {n}x{n} Gaussian (sigma {}), K = {} (padded {}x{}), level 0 (ratio 2^{}), alpha {}",
        params.sigma,
        params.octaves,
        fig.grid.padded[0],
        fig.grid.padded[1],
        2 * params.octaves,
        params.alpha
    ));
    report.say("panel                          overshoot    undershoot   RMS");
    let line = |name: &str, d: &Deviation| {
        format!(
            "{name:<30} {:>10.3e}  {:>10.3e}  {:>10.3e}",
            d.overshoot, d.undershoot, d.rms
        )
    };
    report.say(line("(b) sqrt2-subdivision wavelets", &fig.deviation_sqrt2));
    report.say(line(
        "(c) bilinear B-spline wavelets",
        &fig.deviation_bspline,
    ));
    report.say(format!(
        "adaptive height field of (a), tau {}: {} triangles (full grid: {})",
        args.tau,
        adaptive.triangle_count(),
        2 * (n - 1) * (n - 1)
    ));
    report.say(format!(
        "wrote fig7_{{a,b,c}}.obj, fig7_{{a,b,c}}.png, fig7.png and fig7_adaptive.obj in {}",
        args.output.display()
    ));
    report.json(&serde_json::json!({
        "b": fig.deviation_sqrt2,
        "c": fig.deviation_bspline,
    }));
    Ok(())
}
