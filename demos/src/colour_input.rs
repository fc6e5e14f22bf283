//! Colour inputs (`--rgb`): an RGB NRRD (3-vector first axis), interleaved
//! raw RGB u8 (with --dims), or the channel stores `NAME.{r,g,b}.tlod` of
//! a `NAME.tlod`.

use crate::input::InputArgs;
use indicatif::{ProgressBar, ProgressStyle};
use tetralod::colour::{
    channel_store_paths, read_rgb_nrrd, read_rgb_raw, ColourVolume, EncodedColour,
};
use tetralod::wavelet::transform::Transform;
use tetralod::{Error, Result};

/// The colour volume the input names (not channel stores).
pub fn open_colour_volume(input: &InputArgs) -> Result<ColourVolume> {
    if input.synthetic.is_some() {
        return Err(Error::invalid("--rgb needs an RGB file, not --synthetic"));
    }
    let path = input
        .input
        .as_ref()
        .ok_or_else(|| Error::invalid("give an RGB input file"))?;
    std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    match &input.dims {
        Some(d) if d.len() == 3 => {
            if let Some(t) = &input.sample_type {
                if t != "u8" && t != "uint8" {
                    return Err(Error::invalid(format!(
                        "--type {t}: RGB raw input is u8 (interleaved R G B)"
                    )));
                }
            }
            let spacing = match &input.spacing {
                Some(s) if s.len() == 3 => [s[0], s[1], s[2]],
                _ => [1.0; 3],
            };
            read_rgb_raw(path, [d[0], d[1], d[2]], spacing)
        }
        Some(d) => Err(Error::invalid(format!(
            "--dims needs 3 numbers X,Y,Z, got {}",
            d.len()
        ))),
        None => read_rgb_nrrd(path),
    }
}

/// The encoded colour volume: the channel stores of `NAME.tlod` when they
/// exist, else the colour volume encoded in memory.
pub fn open_colour(input: &InputArgs, quiet: bool) -> Result<EncodedColour> {
    if let Some(path) = &input.input {
        let stores = channel_store_paths(path);
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("tlod"))
        {
            if !stores[0].exists() {
                return Err(Error::invalid(format!(
                    "{}: --rgb reads the channel stores {}, {}, {} (written by `encode --rgb`)",
                    path.display(),
                    stores[0].display(),
                    stores[1].display(),
                    stores[2].display()
                )));
            }
            return EncodedColour::read_stores(path);
        }
    }
    let volume = open_colour_volume(input)?;
    encode_colour(&volume, input.octaves, Transform::F32, quiet)
}

/// Encodes the three channels with a progress bar (hidden when `quiet`).
pub fn encode_colour(
    volume: &ColourVolume,
    octaves: Option<u32>,
    transform: Transform,
    quiet: bool,
) -> Result<EncodedColour> {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(3)
    };
    bar.set_style(
        ProgressStyle::with_template("encoding channels {bar:30} {pos}/{len} {elapsed}")
            .expect("valid template"),
    );
    // One channel at a time, so the bar moves.
    let k =
        octaves.unwrap_or_else(|| tetralod::wavelet::lattice::Lattice::auto_octaves(volume.dims()));
    let mut channels = Vec::with_capacity(3);
    for c in &volume.channels {
        channels.push(tetralod::EncodedVolume::encode_with_transform(
            c,
            Some(k),
            transform,
            |_, _| {},
        )?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let [r, g, b]: [tetralod::EncodedVolume; 3] = channels.try_into().expect("three channels");
    Ok(EncodedColour {
        channels: [r, g, b],
    })
}

/// `encode --rgb`: one store per channel beside `output`.
pub fn run_encode(
    input: &InputArgs,
    output: &std::path::Path,
    transform: Transform,
    json: bool,
) -> Result<()> {
    let report = crate::report::Report::new(json);
    let volume = open_colour_volume(input)?;
    let encoded = encode_colour(&volume, input.octaves, transform, json)?;
    let paths = encoded.write_stores(output)?;
    let l = encoded.channels[0].lattice;
    report.say(format!(
        "wrote {}, {}, {} (RGB {}x{}x{}, K = {}, one store per channel)",
        paths[0].display(),
        paths[1].display(),
        paths[2].display(),
        l.dims[0],
        l.dims[1],
        l.dims[2],
        l.octaves
    ));
    report.json(&serde_json::json!({
        "outputs": paths,
        "transform": transform.name(),
        "octaves": l.octaves,
        "dims": l.dims,
    }));
    Ok(())
}

/// `extract --rgb`: the isosurface of V = max(R, G, B) at a uniform level,
/// with per-vertex colours.
pub fn run_extract(
    input: &InputArgs,
    level: Option<u32>,
    iso: f32,
    output: &std::path::Path,
    json: bool,
) -> Result<()> {
    let report = crate::report::Report::new(json);
    let encoded = open_colour(input, json)?;
    let finest = encoded.channels[0].lattice.finest_level();
    let level = level.unwrap_or(finest);
    let mesh = encoded.value_isosurface(level, iso)?;
    tetralod::mesh::write_mesh(output, &mesh)?;
    report.say(format!(
        "level {level} of {finest}, V = max(R,G,B) iso {iso}: {} triangles, {} vertices with colours; wrote {}",
        mesh.triangle_count(),
        mesh.vertex_count(),
        output.display()
    ));
    report.json(&serde_json::json!({
        "mode": "uniform-rgb",
        "level": level,
        "iso": iso,
        "triangles": mesh.triangle_count(),
        "vertices": mesh.vertex_count(),
        "output": output,
    }));
    Ok(())
}
