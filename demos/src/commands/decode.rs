//! `tetralod decode`: a store back to a volume at a level.

use crate::input::InputArgs;
use crate::report::Report;
use std::path::PathBuf;
use std::time::Instant;
use tetralod::{Error, Result};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    /// Level to reconstruct, 0 … 3K (default 3K: full resolution). Finer
    /// details are treated as zero, so every original sample is written.
    #[arg(long)]
    pub level: Option<u32>,
    /// Output volume: .nrrd (with spacing and origin) or .raw (f32 little endian).
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    args.input.refuse_as_output(&args.output)?;
    let report = Report::new(args.json);
    let encoded = args.input.open_encoded(args.json)?;
    let finest = encoded.lattice.finest_level();
    let level = args.level.unwrap_or(finest);
    if level > finest {
        return Err(Error::invalid(format!(
            "--level {level}: this store has levels 0 … {finest}"
        )));
    }
    let t0 = Instant::now();
    let volume = encoded.reconstruct(level);
    let seconds = t0.elapsed().as_secs_f64();
    let ext = args
        .output
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "nrrd" => tetralod::input::nrrd::write_nrrd(&args.output, &volume)?,
        "raw" => tetralod::input::raw::write_raw_f32(&args.output, &volume)?,
        _ => {
            return Err(Error::invalid(format!(
                "{}: unknown output format; use .nrrd or .raw",
                args.output.display()
            )))
        }
    }
    report.say(format!(
        "wrote {} ({}x{}x{} f32, level {level} of {finest}) in {seconds:.3} s",
        args.output.display(),
        volume.dims[0],
        volume.dims[1],
        volume.dims[2]
    ));
    report.json(&serde_json::json!({
        "output": args.output, "level": level, "dims": volume.dims,
        "seconds": {"total": seconds},
    }));
    Ok(())
}
