//! View-dependent refinement benchmarks: for the MNI
//! template and Marschner–Lobb 256³ at 1920×1080, 45°, a view fitting the
//! volume and a close view inside it, τ ∈ {0.5, 1, 2, 4}: from-scratch
//! selection, extraction, triangles, coefficient reads, and an incremental
//! update after a small camera step, then after an isovalue step of 1% of
//! the value range (the viewer's slider); beside them the uniform
//! full-resolution extraction.
//!
//! `cargo bench -p tetralod-benches --bench adaptive`

use std::sync::Arc;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::{Camera, View};
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::selection::SelectionParams;
use tetralod::EncodedVolume;
use tetralod_benches::{dataset, median_seconds};

fn main() {
    let mut all = serde_json::Map::new();
    for name in ["mni", "ml256"] {
        let (volume, iso) = dataset(name);
        let encoded = EncodedVolume::encode(&volume, None).unwrap();
        let (meta_s, meta) = median_seconds(1, || DiamondMeta::compute(&encoded));
        let finest = encoded.lattice.finest_level();
        let values = encoded.approximation(finest);
        let (uniform_s, (full, _)) = median_seconds(3, || {
            tetralod::surface::uniform::extract_from_values(&encoded, &values, finest, iso)
        });
        eprintln!("{name}: metadata {meta_s:.2} s; uniform full resolution {} triangles in {uniform_s:.3} s", full.triangle_count());
        // The world box (origin and spacing from the file header).
        let (lo, hi) = encoded.world_box();
        let size: [f64; 3] = std::array::from_fn(|i| hi[i] - lo[i]);
        let at = |f: [f64; 3]| -> [f64; 3] { std::array::from_fn(|i| lo[i] + f[i] * size[i]) };
        let fit = Camera::fit(lo, hi, View::Iso, 1920, 1080, 45.0);
        // Close: inside the box near one face, looking at the centre.
        let close = Camera {
            eye: at([0.5, 0.15, 0.55]),
            target: at([0.5, 0.5, 0.5]),
            up: [0.0, 0.0, 1.0],
            fovy_deg: 45.0,
            width: 1920,
            height: 1080,
        };
        let encoded = Arc::new(encoded);
        let meta = Arc::new(meta);
        let mut rows = Vec::new();
        for (view_name, cam) in [("fit", fit), ("close", close)] {
            for tau in [0.5, 1.0, 2.0, 4.0] {
                let params = SelectionParams {
                    iso,
                    tau,
                    budget: None,
                };
                let mut engine = AdaptiveEngine::new(encoded.clone(), meta.clone(), params);
                let (_, s) = engine.update_from_scratch(&cam);
                let mut step = cam;
                let d = size.iter().cloned().fold(0.0, f64::max) * 0.002;
                step.eye[0] += d;
                step.target[0] += d;
                let (_, inc) = engine.update(&step);
                // The viewer's isovalue slider: a step of 1% of the range.
                let span = encoded.value_range.1 - encoded.value_range.0;
                engine.set_params(SelectionParams {
                    iso: iso + 0.01 * span,
                    ..params
                });
                let (_, iso_step) = engine.update(&step);
                let row = serde_json::json!({
                    "view": view_name, "tau": tau,
                    "selection_s": s.selection_seconds, "extraction_s": s.extraction_seconds,
                    "triangles": s.triangles, "leaves": s.selection.leaf_tetrahedra,
                    "coefficient_reads": s.coefficient_reads,
                    "max_projected_error": s.max_projected_error,
                    "step_selection_s": inc.selection_seconds, "step_splits": inc.selection.splits,
                    "step_merges": inc.selection.merges, "step_extraction_s": inc.extraction_seconds,
                    "iso_step_selection_s": iso_step.selection_seconds,
                    "iso_step_extraction_s": iso_step.extraction_seconds,
                });
                eprintln!("{name} {row}");
                rows.push(row);
            }
        }
        all.insert(
            name.into(),
            serde_json::json!({
                "metadata_s": meta_s,
                "uniform_full": {"seconds": uniform_s, "triangles": full.triangle_count()},
                "rows": rows,
            }),
        );
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::Value::Object(all)).unwrap()
    );
}
