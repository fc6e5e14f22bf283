//! `tetralod extract`: an isosurface mesh at a uniform level.

use crate::input::InputArgs;
use crate::report::Report;
use std::path::PathBuf;
use std::time::Instant;
use tetralod::{Error, Result};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    /// Isovalue (inside means value ≥ iso).
    #[arg(long)]
    pub iso: f32,
    /// Uniform level 0 … 3K (default 3K: full resolution).
    #[arg(long)]
    pub level: Option<u32>,
    /// Output mesh: .obj or .ply.
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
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
    let (mesh, stats) = tetralod::uniform::extract_uniform(&encoded, level, args.iso);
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
