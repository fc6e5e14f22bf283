//! The command line as a user runs it: every command on small inputs, JSON
//! output parsed back, and bad input reported with a clear error.

use crate::common::*;

#[test]
fn encode_info_decode_extract_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let enc = ok_json(
        &[
            "encode",
            "--synthetic",
            "torus:33",
            "-o",
            "t.tlod",
            "--raw-chunks",
            "--json",
        ],
        d,
    );
    assert_eq!(enc["octaves"], 5);
    assert!(d.join("t.tlod").exists());
    let info = ok_json(&["info", "t.tlod", "--json"], d);
    assert_eq!(info["dims"], serde_json::json!([33, 33, 33]));
    assert_eq!(info["padded_dims"], serde_json::json!([33, 33, 33]));
    let levels = info["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 16);
    let vertices: u64 = levels.iter().map(|l| l["vertices"].as_u64().unwrap()).sum();
    assert_eq!(vertices, 33 * 33 * 33);
    assert_eq!(info["file_bytes"], enc["bytes"]);
    // Quantized diamond metadata: 5 bytes per vertex of every level but 0.
    assert!(enc["seconds"]["meta"].as_f64().unwrap() >= 0.0);
    let meta: Vec<u64> = levels
        .iter()
        .map(|l| l["meta_bytes"].as_u64().unwrap())
        .collect();
    assert_eq!(meta[0], 0);
    for (l, m) in levels.iter().zip(&meta).skip(1) {
        assert_eq!(*m, 5 * l["vertices"].as_u64().unwrap());
    }
    assert_eq!(info["meta_bytes"], meta.iter().sum::<u64>());
    assert_eq!(enc["meta_bytes"], info["meta_bytes"]);
    assert_eq!(info["format_version"], 5);
    assert_eq!(info["transform"], "f32");
    assert_eq!(info["coefficient_encoding"], "f32le");

    // Full-resolution decode equals the synthetic input within f32 rounding.
    ok_json(&["decode", "t.tlod", "-o", "full.raw", "--json"], d);
    let bytes = std::fs::read(d.join("full.raw")).unwrap();
    let decoded: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect();
    let original =
        tetralod::input::synthetic::generate(tetralod::input::synthetic::Synthetic::Torus, 33);
    assert_eq!(decoded.len(), original.data.len());
    let err = decoded
        .iter()
        .zip(&original.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(err < 1e-5, "decode error {err}");
    // A coarse level decodes to NRRD that our reader reads back.
    ok_json(
        &[
            "decode",
            "t.tlod",
            "--level",
            "6",
            "-o",
            "coarse.nrrd",
            "--json",
        ],
        d,
    );
    let coarse = tetralod::input::nrrd::read_nrrd(&d.join("coarse.nrrd")).unwrap();
    assert_eq!(coarse.dims, [33, 33, 33]);

    let ex = ok_json(
        &["extract", "t.tlod", "--iso", "0", "-o", "t.obj", "--json"],
        d,
    );
    let tris = ex["triangles"].as_u64().unwrap();
    assert!(tris > 1000);
    assert!(ex["seconds"]["total"].as_f64().unwrap() > 0.0);
    let (models, _) = tobj::load_obj(
        d.join("t.obj"),
        &tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(models[0].mesh.indices.len() as u64, 3 * tris);
    // Coarser levels give fewer triangles; the same volume given directly
    // (encoded on the fly) gives the same mesh as the store.
    let coarse = ok_json(
        &[
            "extract", "t.tlod", "--iso", "0", "--level", "9", "-o", "c.ply", "--json",
        ],
        d,
    );
    assert!(coarse["triangles"].as_u64().unwrap() < tris);
    let direct = ok_json(
        &[
            "extract",
            "--synthetic",
            "torus:33",
            "--iso",
            "0",
            "-o",
            "d.obj",
            "--json",
        ],
        d,
    );
    assert_eq!(direct["triangles"], ex["triangles"]);
}

#[test]
fn integer_encode_is_lossless_and_compact() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A smooth u8 field with some noise.
    let dims = [40usize, 30, 20];
    let samples: Vec<u8> = (0..dims.iter().product::<usize>())
        .map(|i| {
            let (x, y, z) = (i % 40, i / 40 % 30, i / 1200);
            let v = 120.0 + 60.0 * ((x as f64) * 0.2).sin() * ((y + z) as f64 * 0.15).cos();
            (v as usize + (i * 7919) % 5) as u8
        })
        .collect();
    std::fs::write(d.join("v.raw"), &samples).unwrap();
    let raw = ["v.raw", "--dims", "40,30,20", "--type", "u8"];
    let encode = |extra: &[&str], out: &str| {
        let mut args = vec!["encode"];
        args.extend_from_slice(&raw);
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", out, "--json"]);
        ok_json(&args, d)
    };
    let int = encode(&["--integer"], "int.tlod");
    let f32 = encode(&[], "f32.tlod");
    assert_eq!(int["transform"], "integer");
    assert!(
        int["bytes"].as_u64() < f32["bytes"].as_u64(),
        "{int} vs {f32}"
    );
    let info = ok_json(&["info", "int.tlod", "--json"], d);
    assert_eq!(info["transform"], "integer");
    assert_eq!(info["coefficient_encoding"], "zigzag-planes-zstd");
    assert_eq!(info["diamond_encoding"], "q5-based-planes-zstd");
    assert_eq!(info["file_bytes"], int["bytes"]);
    // The full decode is the input, exactly.
    ok_json(&["decode", "int.tlod", "-o", "back.raw", "--json"], d);
    let back: Vec<f32> = std::fs::read(d.join("back.raw"))
        .unwrap()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect();
    assert_eq!(back.len(), samples.len());
    assert!(back.iter().zip(&samples).all(|(&a, &b)| a == b as f32));
    // Streaming gives the same store, bit for bit.
    let streamed = encode(&["--integer", "--streaming"], "int-streamed.tlod");
    assert_eq!(streamed["streaming"], true);
    assert!(
        std::fs::read(d.join("int.tlod")).unwrap()
            == std::fs::read(d.join("int-streamed.tlod")).unwrap()
    );
    // Float input is refused with the reason.
    fails_with(
        &[
            "encode",
            "--synthetic",
            "sphere:9",
            "--integer",
            "-o",
            "s.tlod",
        ],
        d,
        "u8, u16 or i16",
    );
    fails_with(
        &[
            "encode",
            "--synthetic",
            "sphere:9",
            "--integer",
            "--streaming",
            "-o",
            "x.tlod",
        ],
        d,
        "u8, u16 or i16",
    );
    assert!(!d.join("x.tlod").exists());
}

#[test]
fn rms_on_the_mni_template_matches_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let v = ok_json(&["rms", &mni(), "--octaves", "3", "--json"], dir.path());
    assert_eq!(v["octaves"], 3);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0]["ratio_log2"], 3);
    let first = rows[0]["rms_without"].as_f64().unwrap();
    assert!((first - 0.02166).abs() < 1e-4, "{first}");
    for r in rows {
        assert!(r["improvement"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn demo_writes_meshes_a_store_and_the_view_dependent_job() {
    let dir = tempfile::tempdir().unwrap();
    let v = ok_json(
        &[
            "demo",
            "-o",
            "out",
            "--synthetic",
            "marschner-lobb:40",
            "--json",
        ],
        dir.path(),
    );
    let meshes = v["meshes"].as_array().unwrap();
    assert_eq!(meshes.len(), 2);
    assert!(meshes[0]["triangles"].as_u64().unwrap() < meshes[1]["triangles"].as_u64().unwrap());
    for m in meshes {
        let p = dir.path().join(m["path"].as_str().unwrap());
        assert!(p.exists() && std::fs::metadata(&p).unwrap().len() > 0);
    }
    assert!(dir.path().join(v["store"].as_str().unwrap()).exists());
    assert!(!v["rms"]["rows"].as_array().unwrap().is_empty());
    // The fitted view at τ = 1: an OBJ with fewer triangles than the full
    // level, the measured error within the selection's promise (p99 ≤ τ,
    // tetralod::image::screen_error), and the comparison picture.
    let a = &v["adaptive"];
    let tau = a["tau_px"].as_f64().unwrap();
    assert_eq!(tau, 1.0);
    let (models, _) = tobj::load_obj(
        dir.path().join(a["path"].as_str().unwrap()),
        &tobj::GPU_LOAD_OPTIONS,
    )
    .unwrap();
    let triangles: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
    assert_eq!(triangles as u64, a["triangles"].as_u64().unwrap());
    let full = meshes[1]["triangles"].as_u64().unwrap();
    assert_eq!(a["full_triangles"].as_u64().unwrap(), full);
    assert!(
        triangles > 0 && (triangles as u64) < full,
        "adaptive {triangles} vs full {full} triangles"
    );
    let p99 = a["measured"]["p99_px"].as_f64().unwrap();
    assert!(p99 <= tau, "fitted view: measured p99 {p99} px > τ");
    assert!(a["measured"]["both_pixels"].as_u64().unwrap() > 1000);
    let picture =
        tetralod::image::RgbaImage::read_png(&dir.path().join(a["comparison"].as_str().unwrap()))
            .unwrap();
    assert_eq!((picture.width, picture.height), (2 * 960 + 4, 540));
    // The orbit: every frame refined, a few measured, all within τ.
    let o = &v["orbit"];
    assert_eq!(o["frames"], 24);
    assert!(o["measured_frames"].as_u64().unwrap() >= 2);
    assert!(o["update_ms"]["median"].as_f64().unwrap() > 0.0);
    let worst = o["measured_p99_px"]["worst"].as_f64().unwrap();
    assert!(worst <= tau, "orbit: worst measured p99 {worst} px > τ");
}

#[test]
fn bad_input_gets_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fails_with(
        &["extract", "missing.nii", "--iso", "1", "-o", "x.obj"],
        d,
        "missing.nii",
    );
    std::fs::write(d.join("short.raw"), [0u8; 10]).unwrap();
    fails_with(
        &[
            "encode",
            "short.raw",
            "--dims",
            "4,4,4",
            "--type",
            "u8",
            "-o",
            "x.tlod",
        ],
        d,
        "short.raw",
    );
    fails_with(&["encode", "short.raw", "-o", "x.tlod"], d, "--dims");
    fails_with(
        &[
            "encode",
            "short.raw",
            "--dims",
            "2,5,1",
            "--type",
            "u8",
            "-o",
            "x.tlod",
        ],
        d,
        "at least 2",
    );
    std::fs::write(d.join("fake.tlod"), b"TLOD-not-really").unwrap();
    fails_with(&["info", "fake.tlod"], d, "fake.tlod");
    fails_with(
        &[
            "extract",
            "--synthetic",
            "sphere:20",
            "--iso",
            "0.5",
            "--level",
            "99",
            "-o",
            "x.obj",
        ],
        d,
        "--level 99",
    );
    fails_with(
        &[
            "extract",
            "--synthetic",
            "sphere:20",
            "--iso",
            "0.5",
            "-o",
            "x.stl",
        ],
        d,
        "x.stl",
    );
    fails_with(
        &[
            "extract",
            "--synthetic",
            "blob",
            "--iso",
            "0.5",
            "-o",
            "x.obj",
        ],
        d,
        "blob",
    );
    // A truncated store is refused, and a failed encode leaves no store.
    ok_json(
        &[
            "encode",
            "--synthetic",
            "sphere:20",
            "-o",
            "s.tlod",
            "--json",
        ],
        d,
    );
    let bytes = std::fs::read(d.join("s.tlod")).unwrap();
    std::fs::write(d.join("cut.tlod"), &bytes[..bytes.len() / 2]).unwrap();
    fails_with(
        &["extract", "cut.tlod", "--iso", "0.5", "-o", "x.obj"],
        d,
        "truncated",
    );
    assert!(!d.join("x.obj").exists());
    assert!(!d.join("x.tlod").exists());
}

/// Encodes the 41³ Marschner–Lobb field into `d/ml.tlod`.
fn encode_marschner_lobb(d: &std::path::Path) {
    ok_json(
        &[
            "encode",
            "--synthetic",
            "marschner-lobb:41",
            "-o",
            "ml.tlod",
            "--json",
        ],
        d,
    );
}

#[test]
fn adaptive_extract_with_views_cameras_and_budgets() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    encode_marschner_lobb(d);
    let fine = ok_json(
        &[
            "extract",
            "ml.tlod",
            "--iso",
            "0.5",
            "--view",
            "front",
            "--pixel-error",
            "0.5",
            "-o",
            "a.obj",
            "--json",
        ],
        d,
    );
    let coarse = ok_json(
        &[
            "extract",
            "ml.tlod",
            "--iso",
            "0.5",
            "--view",
            "front",
            "--pixel-error",
            "8",
            "-o",
            "b.ply",
            "--json",
        ],
        d,
    );
    assert_eq!(fine["mode"], "adaptive");
    assert!(fine["triangles"].as_u64().unwrap() > coarse["triangles"].as_u64().unwrap());
    assert!(fine["max_projected_error"].as_f64().unwrap() <= 0.5);
    let s = &fine["seconds"];
    let total = s["total"].as_f64().unwrap();
    assert!(
        (total - s["selection"].as_f64().unwrap() - s["extraction"].as_f64().unwrap()).abs() < 1e-9
    );
    assert!(fine["coefficient_reads"].as_u64().unwrap() > 0);
    // A camera file far away needs fewer triangles than the fitted view.
    std::fs::write(d.join("far.json"), r#"{"eye": [20, -400, 20], "target": [20, 20, 20], "up": [0, 0, 1], "fovy_deg": 30, "width": 800, "height": 600}"#).unwrap();
    let far = ok_json(
        &[
            "extract",
            "ml.tlod",
            "--iso",
            "0.5",
            "--camera",
            "far.json",
            "--pixel-error",
            "0.5",
            "-o",
            "c.obj",
            "--json",
        ],
        d,
    );
    assert!(far["triangles"].as_u64().unwrap() < fine["triangles"].as_u64().unwrap());
    assert_eq!(far["camera"]["width"], 800);
    // A small budget is reported as not meeting the bound.
    let capped = ok_json(
        &[
            "extract",
            "ml.tlod",
            "--iso",
            "0.5",
            "--view",
            "iso",
            "--pixel-error",
            "0.25",
            "--budget",
            "2000",
            "-o",
            "d.obj",
            "--json",
        ],
        d,
    );
    assert_eq!(capped["budget_hit"], true);
    assert!(capped["leaves"].as_u64().unwrap() <= 2000);
    fails_with(
        &[
            "extract", "ml.tlod", "--iso", "0.5", "--view", "diagonal", "-o", "e.obj",
        ],
        d,
        "--view diagonal",
    );
    std::fs::write(
        d.join("bad.json"),
        r#"{"eye": [0, 0, 0], "target": [0, 0, 0], "up": [0, 0, 1]}"#,
    )
    .unwrap();
    fails_with(
        &[
            "extract", "ml.tlod", "--iso", "0.5", "--camera", "bad.json", "-o", "e.obj",
        ],
        d,
        "bad.json",
    );
    fails_with(
        &[
            "extract",
            "ml.tlod",
            "--iso",
            "0.5",
            "--camera",
            "nothere.json",
            "-o",
            "e.obj",
        ],
        d,
        "nothere.json",
    );
}

#[test]
fn bench_reports_every_row() {
    let dir = tempfile::tempdir().unwrap();
    let v = ok_json(
        &[
            "bench",
            "--synthetic",
            "torus:33",
            "--iso",
            "0",
            "--frames",
            "4",
            "--runs",
            "2",
            "--pixel-error",
            "2",
            "--json",
        ],
        dir.path(),
    );
    for key in [
        "encode",
        "decode",
        "full_extraction",
        "fitted_view",
        "isovalue_step",
        "orbit",
    ] {
        assert!(v[key].is_object(), "{key} missing: {v}");
    }
    assert!(v["encode"]["seconds"].as_f64().unwrap() > 0.0);
    assert!(v["full_extraction"]["triangles"].as_u64().unwrap() > 0);
    // A float field: only the f32 store; its parts add up within the header.
    let stores = v["stores"].as_array().unwrap();
    assert_eq!(stores.len(), 1);
    assert_eq!(stores[0]["transform"], "f32");
    let part = |k: &str| stores[0][k].as_u64().unwrap();
    assert!(part("coefficient_bytes") + part("meta_bytes") < part("bytes"));
    // Every phase of making the store is timed; lifting and bounds are the
    // rows above.
    let phases = &stores[0]["seconds"];
    for k in ["lifting", "bounds", "compression", "write"] {
        assert!(phases[k].as_f64().unwrap() > 0.0, "{k}: {v}");
    }
    assert_eq!(phases["lifting"], v["encode"]["seconds"]);
    assert_eq!(phases["bounds"], v["diamond_bounds_seconds"]);
    assert!(v["read_seconds"].as_f64().unwrap() > 0.0);
    assert_eq!(v["orbit"]["frames"], 4);
    // The fitted view is repeated in rounds with the uniform rows (a fresh
    // engine each round); the process's first frame is reported beside it.
    assert_eq!(v["fitted_view"]["runs"], 2);
    assert!(v["fitted_view"]["first_seconds"].as_f64().unwrap() > 0.0);
    // Each round's fitted view over that round's uniform decode and
    // extraction: the median lies within the rounds' range.
    let to_uniform = &v["fitted_view"]["to_uniform"];
    let ratio = |k: &str| to_uniform[k].as_f64().unwrap();
    assert!(ratio("min") > 0.0 && ratio("min") <= ratio("median"), "{v}");
    assert!(ratio("median") <= ratio("max"), "{v}");
    // The parts of the extraction are timed and lie within it: a view from
    // scratch relevels, decodes the shown values in bulk, marches and
    // rebuilds the mesh; an isovalue step re-marches every block and
    // rebuilds the mesh too.
    let phases = |frame: &str| -> [f64; 4] {
        let p = &v[frame]["extraction_phases"];
        let parts = ["levels", "bulk_values", "march", "mesh"]
            .map(|k| p[k].as_f64().unwrap_or_else(|| panic!("{frame} {k}: {v}")));
        let total = v[frame]["extraction_seconds"].as_f64().unwrap();
        assert!(parts.iter().sum::<f64>() <= total, "{frame}: {v}");
        parts
    };
    let [levels, bulk, march, mesh] = phases("fitted_view");
    assert!(
        levels > 0.0 && bulk > 0.0 && march > 0.0 && mesh > 0.0,
        "{v}"
    );
    let [_, _, march, mesh] = phases("isovalue_step");
    assert!(march > 0.0 && mesh > 0.0, "{v}");
    // The isovalue step is 1% of the torus's value range above the isovalue
    // and still meets the surface.
    let stepped = v["isovalue_step"]["iso"].as_f64().unwrap();
    assert!(stepped > 0.0 && stepped < 0.05, "{v}");
    assert!(v["isovalue_step"]["triangles"].as_u64().unwrap() > 0);
    assert!(v["orbit"]["max_projected_error"].as_f64().unwrap() <= 2.0);
    assert!(
        v["fitted_view"]["triangles"].as_u64().unwrap()
            <= v["full_extraction"]["triangles"].as_u64().unwrap()
    );
    // A u8 input gets the lossless integer store too, smaller than f32's.
    let samples: Vec<u8> = (0..20 * 20 * 20)
        .map(|i| ((i % 20) * 12 + (i / 400) * 3) as u8)
        .collect();
    std::fs::write(dir.path().join("b.raw"), &samples).unwrap();
    let v = ok_json(
        &[
            "bench", "b.raw", "--dims", "20,20,20", "--type", "u8", "--iso", "100", "--frames",
            "2", "--runs", "1", "--json",
        ],
        dir.path(),
    );
    let stores = v["stores"].as_array().unwrap();
    assert_eq!(stores.len(), 2, "{v}");
    assert_eq!(stores[1]["transform"], "integer");
    assert!(stores[1]["coefficient_bytes"].as_u64() < stores[0]["coefficient_bytes"].as_u64());
    assert_eq!(v["raw_bytes"], 8000);
    fails_with(
        &["bench", "--synthetic", "torus:17", "--frames", "0"],
        dir.path(),
        "--frames",
    );
}

#[test]
fn synth_mixing_writes_a_raw_volume_that_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = ok_json(
        &[
            "synth", "mixing", "--dims", "33,17,25", "-o", "m.raw", "--json",
        ],
        d,
    );
    assert_eq!(out["dims"], serde_json::json!([33, 17, 25]));
    assert_eq!(out["bytes"], 33 * 17 * 25);
    assert!(out["seconds"].as_f64().unwrap() >= 0.0);
    assert_eq!(out["output"], "m.raw");
    assert_eq!(
        std::fs::metadata(d.join("m.raw")).unwrap().len(),
        33 * 17 * 25
    );
    let info = ok_json(
        &[
            "info", "m.raw", "--dims", "33,17,25", "--type", "u8", "--json",
        ],
        d,
    );
    assert_eq!(info["dims"], serde_json::json!([33, 17, 25]));
    assert_eq!(info["sample_type"], "u8");
    assert_eq!(info["value_range"], serde_json::json!([0.0, 255.0]));
    // The human output names the command that reads it back.
    let human = tetralod(&["synth", "mixing", "--dims", "33,17,25", "-o", "m.raw"], d);
    assert!(human.status.success());
    let text = String::from_utf8_lossy(&human.stdout);
    assert!(text.contains("--dims 33,17,25 --type u8"), "{text}");
    fails_with(
        &["synth", "plasma", "--dims", "4,4,4", "-o", "p.raw"],
        d,
        "the only one is mixing",
    );
    fails_with(
        &["synth", "mixing", "--dims", "4,1,4", "-o", "p.raw"],
        d,
        "at least 2",
    );
    fails_with(
        &["synth", "mixing", "--dims", "4,4", "-o", "p.raw"],
        d,
        "3 values",
    );
    assert!(!d.join("p.raw").exists());
}

#[test]
fn extract_and_render_from_disk_with_a_small_cache_give_the_in_memory_results() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    encode_marschner_lobb(d);
    let common = ["--iso", "0.5", "--view", "iso", "--pixel-error", "1"];
    let memory = ok_json(
        &[
            &["extract", "ml.tlod"],
            &common[..],
            &["-o", "m.ply", "--json"],
        ]
        .concat(),
        d,
    );
    let disk = ok_json(
        &[
            &["extract", "ml.tlod"],
            &common[..],
            &["--cache-mb", "1", "-o", "d.ply", "--json"],
        ]
        .concat(),
        d,
    );
    assert_eq!(memory["triangles"], disk["triangles"]);
    assert!(memory["triangles"].as_u64().unwrap() > 1000);
    assert!(
        std::fs::read(d.join("m.ply")).unwrap() == std::fs::read(d.join("d.ply")).unwrap(),
        "the meshes differ"
    );
    let image = ["--width", "160", "--height", "120", "--cpu"];
    ok(
        &[
            &["render", "ml.tlod"],
            &common[..],
            &image[..],
            &["-o", "m.png"],
        ]
        .concat(),
        d,
    );
    ok(
        &[
            &["render", "ml.tlod"],
            &common[..],
            &image[..],
            &["--cache-mb", "1", "-o", "d.png"],
        ]
        .concat(),
        d,
    );
    assert!(
        std::fs::read(d.join("m.png")).unwrap() == std::fs::read(d.join("d.png")).unwrap(),
        "the images differ"
    );
    fails_with(
        &[
            "extract",
            "--synthetic",
            "torus:17",
            "--iso",
            "0",
            "--cache-mb",
            "1",
            "-o",
            "x.ply",
        ],
        d,
        "give a store as the input",
    );
}

/// `info` on a volume file whose samples are converted (a NumPy float64
/// array) says how, in its text and its JSON; on one read as it is, says
/// nothing.
#[test]
fn info_says_how_samples_were_converted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let npy = |descr: &str, data: &[u8]| {
        let mut dict =
            format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': (2, 3, 4), }}");
        dict += &" ".repeat(128 - 10 - dict.len() - 1);
        dict.push('\n');
        let mut f = b"\x93NUMPY\x01\x00".to_vec();
        f.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        f.extend_from_slice(dict.as_bytes());
        f.extend_from_slice(data);
        f
    };
    let doubles: Vec<u8> = (0..24)
        .flat_map(|i| (i as f64 * 0.5).to_le_bytes())
        .collect();
    std::fs::write(d.join("d.npy"), npy("<f8", &doubles)).unwrap();
    std::fs::write(d.join("b.npy"), npy("|u1", &[9u8; 24])).unwrap();
    let info = ok_json(&["info", "d.npy", "--json"], d);
    let note = info["conversion"].as_str().unwrap_or_default();
    assert!(
        note.contains("float64 samples are read as float32"),
        "{info}"
    );
    assert_eq!(info["dims"], serde_json::json!([4, 3, 2]));
    let text = tetralod(&["info", "d.npy"], d);
    assert!(
        String::from_utf8_lossy(&text.stdout).contains("samples:      float64 samples are read")
    );
    let info = ok_json(&["info", "b.npy", "--json"], d);
    assert!(info["conversion"].is_null(), "{info}");
}
