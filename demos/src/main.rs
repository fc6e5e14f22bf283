//! The `tetralod` command line.

mod colour_input;
mod commands;
mod frame_render;
mod input;
mod report;
mod view_args;
mod viewer;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "tetralod",
    version,
    about = "View-dependent adaptive isosurfaces of large volumes (cube-root-of-2 subdivision, linear B-spline wavelets)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The paper's Table 1 (RMS error with and without wavelets) for a volume.
    Rms(commands::rms::Args),
    /// Encode a volume into a progressive .tlod store.
    Encode(commands::encode::Args),
    /// Describe a store (or a volume, encoded in memory).
    Info(commands::info::Args),
    /// Reconstruct a volume from a store at a level (raw f32 or NRRD).
    Decode(commands::decode::Args),
    /// Extract an isosurface mesh (OBJ or PLY) at a uniform level.
    Extract(commands::extract::Args),
    /// Run the main job on a built-in dataset: encode, Table 1, meshes.
    Demo(commands::demo::Args),
    /// Measure encode, decode, extraction, view-dependent frames and memory.
    Bench(commands::bench::Args),
    /// Stream a large built-in test volume (mixing) to a raw u8 file.
    Synth(commands::synth::Args),
    /// Render the adaptive isosurface for one view to a PNG.
    Render(commands::render::Args),
    /// Fly along a keyframed path or an orbit: per-frame CSV, PNG frames.
    Fly(commands::fly::Args),
    /// Measure the screen-space error of one view against full resolution.
    Measure(commands::measure::Args),
    /// The paper's Figure 7: a 2D Gaussian with sqrt2-subdivision vs bilinear B-spline wavelets.
    Fig7(commands::fig7::Args),
    /// A slice (axis-aligned or any plane) through a level of detail, as PNG.
    Slice(commands::slice::Args),
    /// Look at an adaptive isosurface in a window (or run a viewer script headless).
    View(commands::view::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Rms(a) => commands::rms::run(a),
        Command::Encode(a) => commands::encode::run(a),
        Command::Info(a) => commands::info::run(a),
        Command::Decode(a) => commands::decode::run(a),
        Command::Extract(a) => commands::extract::run(a),
        Command::Demo(a) => commands::demo::run(a),
        Command::Bench(a) => commands::bench::run(a),
        Command::Synth(a) => commands::synth::run(a),
        Command::Render(a) => commands::render::run(a),
        Command::Fly(a) => commands::fly::run(a),
        Command::Measure(a) => commands::measure::run(a),
        Command::Fig7(a) => commands::fig7::run(a),
        Command::Slice(a) => commands::slice::run(a),
        Command::View(a) => commands::view::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tetralod: error: {e}");
            ExitCode::FAILURE
        }
    }
}
