//! `tetralod slice`: a cutting plane through a level of detail (the paper's
//! Figure 10) as a PNG, with or without wavelets, or both side by side.

use crate::input::InputArgs;
use crate::report::Report;
use std::path::PathBuf;
use tetralod::image::colormap::ColourMap;
use tetralod::image::RgbaImage;
use tetralod::paper::slice::{slice, slice_image, LevelField, SlicePlane};
use tetralod::{Error, Result};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    /// Level of detail 0 … 3K (3K: full resolution).
    #[arg(long)]
    pub level: u32,
    /// Axis of an axis-aligned slice: x, y or z (with --index).
    #[arg(long, requires = "index", conflicts_with = "plane")]
    pub axis: Option<String>,
    /// Sample index of the axis-aligned slice.
    #[arg(long, requires = "axis")]
    pub index: Option<usize>,
    /// An arbitrary plane nx,ny,nz,d: the points p with n·p = d (voxel units).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub plane: Option<Vec<f64>>,
    /// The baseline: subsampled original values instead of A_L.
    #[arg(long, conflicts_with = "side_by_side")]
    pub no_wavelets: bool,
    /// Without wavelets (left) and with wavelets (right) in one image.
    #[arg(long)]
    pub side_by_side: bool,
    /// Colour map: grey or ramp.
    #[arg(long, default_value = "grey")]
    pub colormap: String,
    /// Output PNG.
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub json: bool,
    /// RGB input (an RGB volume, or NAME.tlod naming NAME.{r,g,b}.tlod): a
    /// colour slice (--colormap is ignored).
    #[arg(long)]
    pub rgb: bool,
}

fn plane_of(args: &Args) -> Result<SlicePlane> {
    match (&args.axis, args.index, &args.plane) {
        (Some(axis), Some(index), None) => {
            let axis = match axis.as_str() {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                other => return Err(Error::invalid(format!("--axis {other}: choose x, y or z"))),
            };
            Ok(SlicePlane::Axis { axis, index })
        }
        (None, None, Some(p)) if p.len() == 4 => Ok(SlicePlane::Plane {
            normal: [p[0], p[1], p[2]],
            d: p[3],
        }),
        (None, None, Some(p)) => Err(Error::invalid(format!(
            "--plane needs 4 numbers nx,ny,nz,d, got {}",
            p.len()
        ))),
        _ => Err(Error::invalid(
            "give either --axis and --index, or --plane nx,ny,nz,d",
        )),
    }
}

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    let plane = plane_of(&args)?;
    let map = match args.colormap.as_str() {
        "grey" | "gray" => ColourMap::Grey,
        "ramp" => ColourMap::Ramp,
        other => {
            return Err(Error::invalid(format!(
                "--colormap {other}: choose grey or ramp"
            )))
        }
    };
    if args.rgb {
        return run_rgb(&args, plane);
    }
    let encoded = args.input.open_encoded(args.json)?;
    let range = encoded.value_range;
    let range = (f64::from(range.0), f64::from(range.1));
    let mut images = Vec::new();
    let mut kinds = Vec::new();
    if args.no_wavelets || args.side_by_side {
        kinds.push("without wavelets");
    }
    if !args.no_wavelets {
        kinds.push("with wavelets");
    }
    let mut size = (0, 0);
    for kind in &kinds {
        let field = if *kind == "with wavelets" {
            LevelField::with_wavelets(&encoded, args.level)?
        } else {
            LevelField::without_wavelets(&encoded, args.level)?
        };
        let s = slice(&field, plane)?;
        size = (s.width, s.height);
        images.push(slice_image(&s, range, map));
    }
    let img = panels(images);
    img.write_rgb_png(&args.output)?;
    report.say(format!(
        "wrote {} ({}x{} pixels, level {} of {}, {})",
        args.output.display(),
        img.width,
        img.height,
        args.level,
        encoded.lattice.finest_level(),
        kinds.join(" | ")
    ));
    report.json(&serde_json::json!({
        "output": args.output,
        "level": args.level,
        "slice": [size.0, size.1],
        "image": [img.width, img.height],
        "panels": kinds,
    }));
    Ok(())
}

fn run_rgb(args: &Args, plane: SlicePlane) -> Result<()> {
    let report = Report::new(args.json);
    let encoded = crate::colour_input::open_colour(&args.input, args.json)?;
    let mut images = Vec::new();
    if args.no_wavelets || args.side_by_side {
        images.push(encoded.slice_image(args.level, plane, false)?);
    }
    if !args.no_wavelets {
        images.push(encoded.slice_image(args.level, plane, true)?);
    }
    let img = panels(images);
    img.write_rgb_png(&args.output)?;
    report.say(format!(
        "wrote {} ({}x{} pixels, RGB, level {})",
        args.output.display(),
        img.width,
        img.height,
        args.level
    ));
    report.json(&serde_json::json!({
        "output": args.output,
        "level": args.level,
        "image": [img.width, img.height],
    }));
    Ok(())
}

/// One panel as it is, several side by side.
fn panels(mut images: Vec<RgbaImage>) -> RgbaImage {
    if images.len() == 1 {
        images.pop().expect("one image")
    } else {
        RgbaImage::side_by_side(&images, 4)
    }
}
