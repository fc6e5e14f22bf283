//! `tetralod synth`: stream a large built-in test volume to a raw file, slice
//! by slice, without holding the volume in memory.

use crate::report::Report;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::Instant;
use tetralod::input::mixing::{check_mixing_dims, write_mixing_raw};
use tetralod::{Error, Result};

#[derive(clap::Args)]
pub struct Args {
    /// The field: `mixing` (a Richtmyer–Meshkov-like turbulent mixing layer,
    /// u8, heavy fluid 255 below, light fluid 0 above).
    pub field: String,
    /// Samples per axis X,Y,Z (each at least 2).
    #[arg(long, value_delimiter = ',', required = true)]
    pub dims: Vec<usize>,
    /// The raw file to write (u8, x fastest, no header).
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    if !args.field.eq_ignore_ascii_case("mixing") {
        return Err(Error::invalid(format!(
            "unknown synth field {:?}; the only one is mixing",
            args.field
        )));
    }
    let dims: [usize; 3] = args.dims.as_slice().try_into().map_err(|_| {
        Error::invalid(format!(
            "--dims needs 3 values X,Y,Z, got {}",
            args.dims.len()
        ))
    })?;
    let bytes = check_mixing_dims(dims)?;
    let bar = if args.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(dims[2] as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("mixing layer {bar:30} slice {pos}/{len} {elapsed}")
            .expect("valid template"),
    );
    let t0 = Instant::now();
    write_mixing_raw(&args.output, dims, |done, _| bar.set_position(done as u64))?;
    let seconds = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let [x, y, z] = dims;
    report.say(format!(
        "wrote {}: mixing layer {x}x{y}x{z} u8, {bytes} bytes in {seconds:.3} s ({:.1} MB/s)",
        args.output.display(),
        bytes as f64 / seconds.max(1e-9) / 1e6
    ));
    report.say(format!(
        "read it back with: tetralod info {} --dims {x},{y},{z} --type u8",
        args.output.display()
    ));
    report.json(&serde_json::json!({
        "output": args.output,
        "dims": dims,
        "bytes": bytes,
        "seconds": seconds,
    }));
    Ok(())
}
