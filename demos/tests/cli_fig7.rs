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
