//! `tetralod rms`: the paper's Table 1 for one volume.

use crate::input::InputArgs;
use crate::report::Report;
use tetralod::wavelet::reconstruct::{table1, RmsRow};
use tetralod::Result;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    let (volume, encoded) = args.input.open_both(args.json)?;
    let rows = table1(&volume, &encoded);
    report.say(format!(
        "{}: {}x{}x{} {}, K = {} octaves, range {}",
        args.input.describe(),
        volume.dims[0],
        volume.dims[1],
        volume.dims[2],
        volume.sample_type.name(),
        encoded.lattice.octaves,
        volume.normalisation_range()
    ));
    print_table(&report, &rows);
    report.json(&serde_json::json!({
        "octaves": encoded.lattice.octaves,
        "rows": rows,
    }));
    Ok(())
}

pub fn print_table(report: &Report, rows: &[RmsRow]) {
    report.say("ratio     E_RMS without   E_RMS with   improvement");
    for r in rows {
        report.say(format!(
            "2^{:<6}  {:>12.4}%  {:>10.4}%  {:>10.2}%",
            r.ratio_log2,
            100.0 * r.rms_without,
            100.0 * r.rms_with,
            100.0 * r.improvement
        ));
    }
}
