//! The viewer's update loop without a window: a scripted session runs
//! through the same state, worker and controls as the window, and writes
//! one PNG per frame.

use std::path::Path;
use std::process::Command;

fn view(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tetralod"))
        .arg("view")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the binary runs")
}

fn png_pixels(path: &Path) -> Vec<u8> {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    buf
}

#[test]
fn scripted_session_produces_its_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // 1 + 2 + 1 + 1 + 1 + 1 = 7 frames.
    let script = r#"[
        {"settle": true},
        {"frames": 2},
        {"drag": [120, 0]},
        {"settle": true},
        {"iso": 0.3},
        {"settle": true}
    ]"#;
    std::fs::write(d.join("s.json"), script).unwrap();
    let out = view(
        &[
            "--synthetic",
            "sphere:33",
            "--iso",
            "0.5",
            "--pixel-error",
            "1",
            "--script",
            "s.json",
            "--frames",
            "frames",
            "--width",
            "160",
            "--height",
            "120",
            "--json",
        ],
        d,
    );
    assert!(
        out.status.success(),
        "view failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let frames = report["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 7);
    for i in 0..7 {
        assert!(
            d.join(format!("frames/frame_{i:05}.png")).is_file(),
            "frame {i}"
        );
    }
    assert!(!d.join("frames/frame_00007.png").exists());
    // Settle steps show the mesh made for their own view.
    for i in [0, 4, 6] {
        assert_eq!(frames[i]["settled"], true, "frame {i}");
    }
    // The same view renders the same image; the drag turns the camera, so
    // the settled frame after it differs from before it.
    let first = png_pixels(&d.join("frames/frame_00000.png"));
    assert_eq!(first, png_pixels(&d.join("frames/frame_00002.png")));
    assert_ne!(first, png_pixels(&d.join("frames/frame_00004.png")));
    // A lower isovalue gives a bigger sphere: more of the image is covered.
    let covered = |p: &[u8]| p.chunks(4).filter(|c| c[0] > 60).count();
    let before = covered(&png_pixels(&d.join("frames/frame_00004.png")));
    let after = covered(&png_pixels(&d.join("frames/frame_00006.png")));
    assert!(
        after > before,
        "iso 0.3 covers {after} px, iso 0.5 {before}"
    );
    assert_eq!(frames[6]["iso"], 0.3f32 as f64);
    assert!(frames[6]["triangles"].as_u64().unwrap() > frames[4]["triangles"].as_u64().unwrap());
}

#[test]
fn bad_scripts_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("bad.json"), r#"[{"spin": 3}]"#).unwrap();
    let out = view(
        &[
            "--synthetic",
            "sphere:17",
            "--iso",
            "0.5",
            "--script",
            "bad.json",
            "--frames",
            "f",
        ],
        d,
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.json") && err.contains("not a viewer script"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_store_viewed_from_disk_settles_to_the_in_memory_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let encode = Command::new(env!("CARGO_BIN_EXE_tetralod"))
        .args([
            "encode",
            "--synthetic",
            "marschner-lobb:41",
            "-o",
            "ml.tlod",
        ])
        .current_dir(d)
        .output()
        .unwrap();
    assert!(encode.status.success());
    let script = r#"[{"settle": true}, {"drag": [90, 30]}, {"settle": true}]"#;
    std::fs::write(d.join("s.json"), script).unwrap();
    let run = |extra: &[&str], frames: &str| -> serde_json::Value {
        let args = [
            &["ml.tlod", "--iso", "0.5", "--pixel-error", "1"][..],
            extra,
            &[
                "--script", "s.json", "--frames", frames, "--width", "160", "--height", "120",
                "--json",
            ],
        ]
        .concat();
        let out = view(&args, d);
        assert!(
            out.status.success(),
            "view failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let memory = run(&[], "m");
    // A cache of 1 MiB: a quarter of it is the coarse prefix, the rest is
    // read progressively.
    let disk = run(&["--cache-mb", "1"], "d");
    for i in [0, 2] {
        assert_eq!(disk["frames"][i]["settled"], true, "frame {i}");
        assert_eq!(
            disk["frames"][i]["triangles"], memory["frames"][i]["triangles"],
            "frame {i}"
        );
        let png = |dir: &str| png_pixels(&d.join(format!("{dir}/frame_{i:05}.png")));
        assert!(png("m") == png("d"), "frame {i} differs");
    }
}
