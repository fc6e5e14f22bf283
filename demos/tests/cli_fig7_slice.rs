//! `tetralod fig7` (and `slice`) as a user runs them: the JSON numbers are
//! the engine's, the meshes and images are there and have the right sizes,
//! bad parameters give clear errors.

use std::path::Path;
use std::process::{Command, Output};

fn tetralod(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tetralod"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the binary runs")
}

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
    let fig = tetralod::fig7::run(tetralod::fig7::Fig7Params::default()).unwrap();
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
        let img = tetralod::colormap::read_png(&dir.path().join(format!("out/fig7_{panel}.png")))
            .unwrap();
        assert_eq!((img.width, img.height), (256, 256));
    }
    let all = tetralod::colormap::read_png(&dir.path().join("out/fig7.png")).unwrap();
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
    use tetralod::colormap::{read_png, ColourMap, RgbImage};
    use tetralod::slice::{slice, slice_image, LevelField, SlicePlane};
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
    let got = read_png(&dir.path().join("s.png")).unwrap();
    let range = encoded.value_range;
    let range = (f64::from(range.0), f64::from(range.1));
    let plane = SlicePlane::Axis { axis: 1, index: 11 };
    let panels: Vec<RgbImage> = [
        LevelField::without_wavelets(&encoded, 4).unwrap(),
        LevelField::with_wavelets(&encoded, 4).unwrap(),
    ]
    .iter()
    .map(|f| slice_image(&slice(f, plane).unwrap(), range, ColourMap::Grey))
    .collect();
    assert_eq!(got, RgbImage::side_by_side(&panels, 4));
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
