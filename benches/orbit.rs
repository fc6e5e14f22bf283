//! The flythrough benchmark: a 300-frame orbit of the MNI
//! template (1.2° a frame), 1920×1080, 45°, τ = 1, in memory. Prints the
//! selection alone (no extraction) and the engine's per-frame update
//! (selection + extraction), medians and p95, the first frame (from
//! scratch) excluded.
//!
//! `cargo bench -p tetralod-benches --bench orbit`
//! (`TETRALOD_BENCH_ORBIT_FRAMES=N` for a shorter orbit with the same step:
//! the first N frames of the 300).

use std::sync::Arc;
use std::time::Instant;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::Camera;
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::selection::{Refinement, Selection, SelectionParams};
use tetralod::EncodedVolume;
use tetralod_benches::dataset;

const ORBIT: usize = 300;

/// Median and p95 of `v`.
fn summary(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let p95 = ((v.len() as f64 * 0.95).ceil() as usize).clamp(1, v.len()) - 1;
    (v[v.len() / 2], v[p95])
}

fn main() {
    let frames: usize = std::env::var("TETRALOD_BENCH_ORBIT_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(ORBIT)
        .clamp(2, ORBIT);
    let (volume, iso) = dataset("mni");
    let encoded = EncodedVolume::encode(&volume, None).unwrap();
    let meta = DiamondMeta::compute(&encoded);
    let (lo, hi) = encoded.world_box();
    let params = SelectionParams {
        iso,
        tau: 1.0,
        budget: None,
    };
    let camera = |f: usize| Camera::orbit(lo, hi, f, ORBIT, 1920, 1080, 45.0);
    {
        let r = Refinement::of(&encoded, &meta);
        let mut sel = Selection::new(&encoded.lattice);
        let mut times = Vec::new();
        for f in 0..frames {
            let view = camera(f).view_params();
            let t = Instant::now();
            sel.update(&r, &view, &params);
            if f > 0 {
                times.push(1e3 * t.elapsed().as_secs_f64());
            }
        }
        let (m, p) = summary(times);
        println!("selection alone (Selection::update): median {m:.2} ms, p95 {p:.2} ms");
    }
    let mut engine = AdaptiveEngine::new(Arc::new(encoded), Arc::new(meta), params);
    let (mut sel, mut ext, mut upd, mut tris, mut changes) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for f in 0..frames {
        let (_, s) = engine.update(&camera(f));
        if f > 0 {
            sel.push(1e3 * s.selection_seconds);
            ext.push(1e3 * s.extraction_seconds);
            upd.push(1e3 * (s.selection_seconds + s.extraction_seconds));
            tris.push(s.triangles as f64);
            changes.push((s.selection.splits + s.selection.merges) as f64);
        }
    }
    let frames = frames - 1;
    for (name, v) in [
        ("engine selection", sel),
        ("engine extraction", ext),
        ("update (selection + extraction)", upd),
    ] {
        let (m, p) = summary(v);
        println!("{name}: median {m:.2} ms, p95 {p:.2} ms ({frames} frames)");
    }
    let (t, _) = summary(tris);
    let (c, _) = summary(changes);
    println!("triangles: median {t:.0}; splits + merges a frame: median {c:.0}");
}
