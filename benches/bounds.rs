//! The diamond bounds pass (`DiamondMeta::compute`) on the benchmark
//! datasets, both transforms where the samples allow, beside the lifting it
//! follows: median of 5 runs each.
//!
//! Run: `cargo bench -p tetralod-benches --bench bounds [mni|ml256 …]`.

use tetralod::diamond::bounds::DiamondMeta;
use tetralod::wavelet::transform::Transform;
use tetralod::EncodedVolume;
use tetralod_benches::{dataset, median_seconds};

fn main() {
    let names: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let names = if names.is_empty() {
        vec!["mni".to_string(), "ml256".to_string()]
    } else {
        names
    };
    for name in names {
        let (volume, _) = dataset(&name);
        let transforms: &[Transform] = if Transform::Integer.supports(volume.sample_type) {
            &[Transform::F32, Transform::Integer]
        } else {
            &[Transform::F32]
        };
        for &t in transforms {
            let (lift_s, encoded) = median_seconds(5, || {
                EncodedVolume::encode_with_transform(&volume, None, t, |_, _| {})
                    .expect("encodable")
            });
            let (bounds_s, _) = median_seconds(5, || DiamondMeta::compute(&encoded));
            let mv = encoded.lattice.padded_len() as f64 / 1e6;
            println!(
                "{name:6} {t:?}: lifting {lift_s:.3} s, bounds {bounds_s:.3} s ({:.0} Mvoxel/s)",
                mv / bounds_s
            );
        }
    }
}
