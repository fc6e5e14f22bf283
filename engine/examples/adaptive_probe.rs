//! Development probe: adaptive selection and extraction on the MNI template.
use std::sync::Arc;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::{Camera, View};
use tetralod::diamond_meta::DiamondMeta;
use tetralod::selection::SelectionParams;
use tetralod::*;
fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or("tests/data/mni152_t1_2009a_1mm.nii.gz".into());
    let vol = io::open_volume(path.as_ref(), None).unwrap();
    let t = std::time::Instant::now();
    let enc = EncodedVolume::encode(&vol, None).unwrap();
    println!("encode {:?} K={}", t.elapsed(), enc.lattice.octaves);
    let t = std::time::Instant::now();
    let meta = DiamondMeta::compute(&enc);
    println!("meta {:?}", t.elapsed());
    let lo = enc.origin;
    let hi: [f64; 3] =
        std::array::from_fn(|i| lo[i] + enc.spacing[i] * (enc.lattice.dims[i] - 1) as f64);
    let enc = Arc::new(enc);
    for tau in [8.0, 4.0, 2.0, 1.0, 0.5] {
        let mut e = AdaptiveEngine::new(
            enc.clone(),
            Arc::new(meta.clone()),
            SelectionParams {
                iso: 80.0,
                tau,
                budget: None,
            },
        );
        let cam = Camera::fit(lo, hi, View::Iso, 1920, 1080, 45.0);
        let (m, s) = e.update(&cam);
        println!("tau {tau}: {} tris, splits {}, leaves {}, active {}, reads {}, sel {:.3} ext {:.3} maxerr {:.2}", m.triangle_count(), s.selection.splits, s.selection.leaf_tetrahedra, s.active_leaves, s.coefficient_reads, s.selection_seconds, s.extraction_seconds, s.max_projected_error);
        let mut cam2 = cam;
        cam2.eye[0] += 2.0;
        let (_, s2) = e.update(&cam2);
        println!(
            "   step: splits {} merges {} sel {:.4} ext {:.3}",
            s2.selection.splits, s2.selection.merges, s2.selection_seconds, s2.extraction_seconds
        );
    }
    let (m, s) = uniform::extract_uniform(&enc, enc.lattice.finest_level(), 80.0);
    println!(
        "uniform full: {} tris in {:.3}",
        m.triangle_count(),
        s.decode_seconds + s.extract_seconds
    );
}
