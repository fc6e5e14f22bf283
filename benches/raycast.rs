//! CPU ray caster and measured screen-space error: the
//! MNI template's adaptive mesh at τ = 1 for the fitted iso view at
//! 1920×1080, 45°: BVH build, trace + shade of one frame, and the measured
//! p50 / p99 / max error against the full-resolution surface; then a short
//! orbit flythrough (selection + extraction per frame and the measured p99
//! per frame) at 1920×1080.
//!
//! `cargo bench -p tetralod-benches --bench raycast` (`-- FRAMES` sets the
//! orbit's frame count, default 30).

use std::sync::Arc;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::flight_path::FlightPath;
use tetralod::camera::{Camera, View};
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::image::raycast::Scene;
use tetralod::image::screen_error::{full_resolution_mesh, measure, percentile};
use tetralod::selection::SelectionParams;
use tetralod::EncodedVolume;
use tetralod_benches::{dataset, median_seconds};

fn main() {
    let frames: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(30);
    let (volume, iso) = dataset("mni");
    let encoded = EncodedVolume::encode(&volume, None).unwrap();
    let meta = DiamondMeta::compute(&encoded);
    let (lo, hi) = encoded.world_box();
    let (w, h) = (1920, 1080);
    let fit = Camera::fit(lo, hi, View::Iso, w, h, 45.0);
    let (full_s, full_mesh) = median_seconds(1, || full_resolution_mesh(&encoded, iso));
    let (full_bvh_s, full) = median_seconds(1, || Scene::new(&full_mesh));
    let encoded = Arc::new(encoded);
    let params = SelectionParams {
        iso,
        tau: 1.0,
        budget: None,
    };
    let mut engine = AdaptiveEngine::new(encoded.clone(), Arc::new(meta), params);
    let (mesh, _) = engine.update_from_scratch(&fit);
    let mesh = mesh.clone();
    let (bvh_s, scene) = median_seconds(3, || Scene::new(&mesh));
    let (trace_s, image) = median_seconds(3, || scene.render(&fit));
    assert_eq!(image.width, w);
    let (measure_s, e) = median_seconds(1, || measure(&scene, &full, &fit));
    let row = serde_json::json!({
        "triangles": mesh.triangle_count(),
        "full_triangles": full_mesh.triangle_count(),
        "bvh_build_s": bvh_s,
        "trace_and_shade_s": trace_s,
        "frame_s": bvh_s + trace_s,
        "full_extract_s": full_s,
        "full_bvh_build_s": full_bvh_s,
        "measure_s": measure_s,
        "measured": e,
        "threads": rayon::current_num_threads(),
    });
    eprintln!(
        "MNI τ=1 fit iso {w}×{h}: {} triangles; BVH {:.3} s, trace+shade {:.3} s ({:.2} fps); measured p50 {:.4} px, p99 {:.3} px, max {:.3} px, one-sided {:.5}",
        mesh.triangle_count(), bvh_s, trace_s, 1.0 / (bvh_s + trace_s), e.p50_px, e.p99_px, e.max_px, e.one_sided_fraction
    );
    // A short orbit at the same size: the per-frame update and measured p99.
    let path = FlightPath::orbit(lo, hi, frames, 30.0, (w, h), 45.0);
    let mut update_ms = Vec::new();
    let mut p99 = Vec::new();
    let mut triangles = Vec::new();
    for (_, cam) in path.sample(30.0, w, h).expect("a short orbit") {
        let (m, s) = engine.update(&cam);
        update_ms.push(1e3 * (s.selection_seconds + s.extraction_seconds));
        triangles.push(s.triangles as f64);
        p99.push(measure(&Scene::new(m), &full, &cam).p99_px);
    }
    let sort = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v
    };
    let (update_ms, p99, triangles) = (sort(update_ms), sort(p99), sort(triangles));
    eprintln!(
        "orbit of {frames} frames: update median {:.1} ms, p95 {:.1} ms; triangles median {:.0}; measured p99 median {:.3} px, worst {:.3} px",
        percentile(&update_ms, 0.5), percentile(&update_ms, 0.95), percentile(&triangles, 0.5),
        percentile(&p99, 0.5), p99.last().unwrap()
    );
    let out = serde_json::json!({
        "fit": row,
        "orbit": {
            "frames": frames,
            "update_ms_median": percentile(&update_ms, 0.5),
            "update_ms_p95": percentile(&update_ms, 0.95),
            "triangles_median": percentile(&triangles, 0.5),
            "measured_p99_median": percentile(&p99, 0.5),
            "measured_p99_worst": p99.last(),
        },
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
}
