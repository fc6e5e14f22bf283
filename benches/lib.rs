//! Shared helpers of the benchmark binaries: datasets, timing, peak memory.

use std::time::Instant;
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::Volume;

/// The benchmark datasets: the MNI template (tests/data) and Marschner–Lobb
/// 256³ f32, with the isovalue used for extraction.
pub fn dataset(name: &str) -> (Volume, f32) {
    match name {
        "mni" => {
            let path = concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../tests/data/mni152_t1_2009a_1mm.nii.gz"
            );
            (
                tetralod::input::open_volume(path.as_ref(), None).expect("MNI fixture"),
                80.0,
            )
        }
        "ml256" => (generate(Synthetic::MarschnerLobb, 256), 0.5),
        other => panic!("unknown dataset {other}"),
    }
}

/// Median seconds of `runs` calls of `f`, and the last result.
pub fn median_seconds<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = Vec::with_capacity(runs);
    let mut last = None;
    for _ in 0..runs {
        let t = Instant::now();
        last = Some(f());
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    (times[runs / 2], last.expect("runs ≥ 1"))
}

/// Peak resident memory of this process so far (VmHWM), in MiB.
pub fn peak_rss_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}
