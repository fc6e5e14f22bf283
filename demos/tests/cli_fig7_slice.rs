//! `tetralod fig7` (and `slice`) as a user runs them: the JSON numbers are
//! the engine's, the meshes and images are there and have the right sizes,
//! bad parameters give clear errors.

use crate::common::*;

#[test]
fn fig7_prints_the_engine_deviations_and_writes_meshes_and_images() {
    let dir = tempfile::tempdir().unwrap();
    let out = tetralod(&["fig7", "--json", "-o", "out"], dir.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let keys: Vec<&String> = json.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["b", "c"]);
    let fig = tetralod::paper::fig7::run(tetralod::paper::fig7::Fig7Params::default()).unwrap();
    for (key, d) in [("b", fig.deviation_sqrt2), ("c", fig.deviation_bspline)] {
        for (name, want) in [
            ("overshoot", d.overshoot),
            ("undershoot", d.undershoot),
            ("rms", d.rms),
        ] {
            let got = json[key][name].as_f64().unwrap();
            assert_eq!(got, want, "{key}.{name}");
        }
    }
    for panel in ["a", "b", "c"] {
        let obj = dir.path().join(format!("out/fig7_{panel}.obj"));
        let (models, _) = tobj::load_obj(&obj, &tobj::GPU_LOAD_OPTIONS).unwrap();
        assert_eq!(models[0].mesh.positions.len(), 3 * 64 * 64);
        assert_eq!(models[0].mesh.indices.len(), 3 * 2 * 63 * 63);
        let img =
            tetralod::image::RgbaImage::read_png(&dir.path().join(format!("out/fig7_{panel}.png")))
                .unwrap();
        assert_eq!((img.width, img.height), (256, 256));
    }
    let (adaptive, _) = tobj::load_obj(
        dir.path().join("out/fig7_adaptive.obj"),
        &tobj::GPU_LOAD_OPTIONS,
    )
    .unwrap();
    let tris = adaptive[0].mesh.indices.len() / 3;
    assert!(tris > 0 && tris < 2 * 63 * 63, "{tris} adaptive triangles");
    let all = tetralod::image::RgbaImage::read_png(&dir.path().join("out/fig7.png")).unwrap();
    assert_eq!((all.width, all.height), (3 * 256 + 2 * 8, 256));
}

#[test]
fn fig7_rejects_bad_parameters() {
    let dir = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (vec!["fig7", "--alpha", "0"], "alpha"),
        (vec!["fig7", "--sigma=-1"], "sigma"),
        (vec!["fig7", "--octaves", "11"], "octaves"),
    ] {
        let out = tetralod(&args, dir.path());
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn slice_writes_the_engine_image_and_refuses_bad_planes() {
    use tetralod::image::colormap::ColourMap;
    use tetralod::image::RgbaImage;
    use tetralod::paper::slice::{slice, slice_image, LevelField, SlicePlane};
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("t.tlod");
    let out = tetralod(
        &["encode", "--synthetic", "torus:24", "-o", "t.tlod"],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let encoded = tetralod::store::read_store(&store).unwrap();
    let out = tetralod(
        &[
            "slice",
            "t.tlod",
            "--level",
            "4",
            "--axis",
            "y",
            "--index",
            "11",
            "--side-by-side",
            "-o",
            "s.png",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got = RgbaImage::read_png(&dir.path().join("s.png")).unwrap();
    let range = encoded.value_range;
    let range = (f64::from(range.0), f64::from(range.1));
    let plane = SlicePlane::Axis { axis: 1, index: 11 };
    let panels: Vec<RgbaImage> = [
        LevelField::without_wavelets(&encoded, 4).unwrap(),
        LevelField::with_wavelets(&encoded, 4).unwrap(),
    ]
    .iter()
    .map(|f| slice_image(&slice(f, plane).unwrap(), range, ColourMap::Grey))
    .collect();
    assert_eq!(got, RgbaImage::side_by_side(&panels, 4));
    for (args, needle) in [
        (
            vec![
                "slice", "t.tlod", "--level", "4", "--plane", "1,0,0,99", "-o", "x.png",
            ],
            "does not cut",
        ),
        (
            vec![
                "slice", "t.tlod", "--level", "99", "--axis", "x", "--index", "1", "-o", "x.png",
            ],
            "level 99",
        ),
        (
            vec![
                "slice", "t.tlod", "--level", "2", "--axis", "w", "--index", "1", "-o", "x.png",
            ],
            "--axis w",
        ),
        (
            vec!["slice", "t.tlod", "--level", "2", "-o", "x.png"],
            "--axis",
        ),
    ] {
        let out = tetralod(&args, dir.path());
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn rgb_encode_extract_and_slice() {
    let dir = tempfile::tempdir().unwrap();
    let n = 12usize;
    let mut bytes = Vec::new();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let d2 =
                    (x as f64 - 6.0).powi(2) + (y as f64 - 6.0).powi(2) + (z as f64 - 6.0).powi(2);
                let b = (250.0 * (-d2 / 12.0).exp()) as u8;
                bytes.extend([(10 * x) as u8, 40, b]);
            }
        }
    }
    std::fs::write(dir.path().join("c.rgb"), &bytes).unwrap();
    let run = |args: &[&str]| {
        let out = tetralod(args, dir.path());
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    run(&[
        "encode", "--rgb", "c.rgb", "--dims", "12,12,12", "-o", "c.tlod", "--json",
    ]);
    for c in ["r", "g", "b"] {
        assert!(dir.path().join(format!("c.{c}.tlod")).exists());
    }
    let j = run(&[
        "extract", "--rgb", "c.tlod", "--iso", "150.5", "-o", "m.obj", "--json",
    ]);
    let (models, _) = tobj::load_obj(dir.path().join("m.obj"), &tobj::GPU_LOAD_OPTIONS).unwrap();
    let m = &models[0].mesh;
    assert_eq!(
        m.positions.len() / 3,
        j["vertices"].as_u64().unwrap() as usize
    );
    assert!(!m.positions.is_empty());
    assert_eq!(m.vertex_color.len(), m.positions.len());
    for k in 0..m.positions.len() / 3 {
        // R = 10x / 255 and G = 40 / 255 at every vertex.
        assert!((m.vertex_color[3 * k] - 10.0 * m.positions[3 * k] / 255.0).abs() < 1e-4);
        assert!((m.vertex_color[3 * k + 1] - 40.0 / 255.0).abs() < 1e-5);
    }
    // Lossless integer channels give the same full-resolution surface.
    let e = run(&[
        "encode",
        "--rgb",
        "c.rgb",
        "--dims",
        "12,12,12",
        "--integer",
        "-o",
        "ci.tlod",
        "--json",
    ]);
    assert_eq!(e["transform"], "integer");
    let info = run(&["info", "ci.g.tlod", "--json"]);
    assert_eq!(info["transform"], "integer");
    let ji = run(&[
        "extract", "--rgb", "ci.tlod", "--iso", "150.5", "-o", "mi.obj", "--json",
    ]);
    assert_eq!(ji["vertices"], j["vertices"]);
    assert_eq!(ji["triangles"], j["triangles"]);
    run(&[
        "slice",
        "--rgb",
        "c.tlod",
        "--level",
        "3",
        "--axis",
        "z",
        "--index",
        "6",
        "--side-by-side",
        "-o",
        "s.png",
        "--json",
    ]);
    let img = tetralod::image::RgbaImage::read_png(&dir.path().join("s.png")).unwrap();
    assert_eq!((img.width, img.height), (2 * n as u32 + 4, n as u32));
    let out = tetralod(
        &[
            "extract",
            "--rgb",
            "nothere.tlod",
            "--iso",
            "1",
            "-o",
            "m.obj",
        ],
        dir.path(),
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothere.r.tlod"));
}
