//! `tetralod render`, `measure`, `fly` and the demo preview as a user runs
//! them: PNGs that show the surface and agree with the library's ray caster
//! on the extracted mesh, one CSV row and one PNG per frame with the bound
//! met unless the budget stopped it, measured error, Ctrl-C keeping what
//! was written, and clear errors.

use crate::common::*;

use std::path::Path;
use std::process::{Command, Stdio};
use tetralod::camera::Camera;
use tetralod::image::shading::background_rgb8;
use tetralod::image::RgbaImage;

/// Rows of a CSV as maps from column name to field.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

fn covered(image: &RgbaImage) -> usize {
    image.coverage(background_rgb8(), 0).count()
}

#[test]
fn orbit_flythrough_writes_one_png_and_one_row_per_frame() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (budget, frames) in [(None, 6usize), (Some("60"), 3)] {
        let n = frames.to_string();
        let mut args = vec![
            "fly",
            "--synthetic",
            "torus:33",
            "--iso",
            "0",
            "--orbit",
            &n,
            "--pixel-error",
            "1",
            "--width",
            "96",
            "--height",
            "54",
            "--frames",
            "frames",
            "--stats",
            "stats.csv",
            "--measure",
            "--cpu",
            "--json",
        ];
        if let Some(b) = budget {
            args.extend(["--budget", b]);
        }
        let _ = std::fs::remove_dir_all(d.join("frames"));
        let v = ok_json(&args, d);
        assert_eq!(v["frames"].as_u64().unwrap() as usize, frames);
        let (header, rows) = read_csv(&d.join("stats.csv"));
        let want: Vec<&str> = vec![
            "time_s",
            "splits",
            "merges",
            "leaves",
            "triangles",
            "selection_ms",
            "extraction_ms",
            "render_ms",
            "upload_kib",
            "max_projected_error_px",
            "budget_hit",
            "measured_p50_px",
            "measured_p99_px",
            "measured_max_px",
            "one_sided_fraction",
        ];
        assert_eq!(header, want);
        assert_eq!(rows.len(), frames);
        let mut pngs: Vec<_> = std::fs::read_dir(d.join("frames"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        pngs.sort();
        let names: Vec<String> = (0..frames).map(|f| format!("frame_{f:05}.png")).collect();
        assert_eq!(pngs, names);
        let mut budget_rows = 0;
        for (f, row) in rows.iter().enumerate() {
            assert_eq!(row.len(), header.len());
            let get = |name: &str| row[column(&header, name)].parse::<f64>().unwrap();
            assert!((get("time_s") - f as f64 / 30.0).abs() < 1e-5);
            let budget_hit: bool = row[column(&header, "budget_hit")].parse().unwrap();
            budget_rows += budget_hit as usize;
            if !budget_hit {
                assert!(get("max_projected_error_px") <= 1.0, "frame {f}: {row:?}");
                assert!(get("measured_p99_px") <= 1.0, "frame {f}: {row:?}");
            } else {
                assert!(get("leaves") <= 60.0 + 16.0, "budget respected: {row:?}");
            }
            assert!(get("measured_p50_px") <= get("measured_p99_px"));
            assert!(get("measured_p99_px") <= get("measured_max_px"));
            assert!(get("triangles") > 0.0);
            let image = RgbaImage::read_png(&d.join("frames").join(&names[f])).unwrap();
            assert_eq!((image.width, image.height), (96, 54));
            assert!(covered(&image) > 100, "frame {f} shows the torus");
        }
        assert_eq!(budget_rows > 0, budget.is_some(), "budget flags: {rows:?}");
    }
}

#[test]
fn path_flythrough_samples_the_keyframes_at_fps() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("path.json"),
        r#"{"keyframes": [
            {"time": 0.0, "eye": [16, -60, 20], "target": [16, 16, 16], "up": [0, 0, 1]},
            {"time": 0.5, "eye": [70, 16, 30], "target": [16, 16, 16], "up": [0, 0, 1], "fovy_deg": 30},
            {"time": 1.0, "eye": [16, 80, 10], "target": [16, 16, 16], "up": [0, 0, 1]}]}"#,
    )
    .unwrap();
    let v = ok_json(
        &[
            "fly",
            "--synthetic",
            "torus:33",
            "--iso",
            "0",
            "--path",
            "path.json",
            "--fps",
            "10",
            "--width",
            "64",
            "--height",
            "48",
            "--stats",
            "s.csv",
            "--json",
        ],
        d,
    );
    assert_eq!(v["frames"], 11);
    let (header, rows) = read_csv(&d.join("s.csv"));
    assert_eq!(header.len(), 11, "no measured columns without --measure");
    // Without --frames or --render the frames are refined, not rendered.
    assert!(v["renderer"].is_null() && v["render_ms"].is_null(), "{v}");
    assert!(rows
        .iter()
        .all(|r| r[column(&header, "render_ms")].is_empty()));
    let rendered = ok_json(
        &[
            "fly",
            "--synthetic",
            "torus:33",
            "--iso",
            "0",
            "--path",
            "path.json",
            "--fps",
            "2",
            "--width",
            "64",
            "--height",
            "48",
            "--stats",
            "r.csv",
            "--render",
            "--json",
        ],
        d,
    );
    let (header_r, rows_r) = read_csv(&d.join("r.csv"));
    assert_eq!(header_r, header);
    assert_eq!(rows_r.len(), 3);
    for r in &rows_r {
        assert!(r[column(&header, "render_ms")].parse::<f64>().unwrap() > 0.0);
    }
    assert!(rendered["render_ms"]["median"].as_f64().unwrap() > 0.0);
    // On a GPU the first frame uploads the whole mesh; on the CPU there is
    // no upload and the column is empty.
    let upload = &rows_r[0][column(&header, "upload_kib")];
    if rendered["renderer"].as_str().unwrap().starts_with("gpu") {
        assert!(upload.parse::<f64>().unwrap() > 0.0, "{upload:?}");
    } else {
        assert_eq!(upload, "");
    }
    let times: Vec<f64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    for (k, t) in times.iter().enumerate() {
        assert!((t - k as f64 / 10.0).abs() < 1e-5);
    }
    // Later frames refine from the previous selection: merges happen.
    let merges: f64 = rows
        .iter()
        .skip(1)
        .map(|r| r[2].parse::<f64>().unwrap())
        .sum();
    assert!(merges > 0.0);
}

#[test]
fn render_matches_the_ray_caster_on_the_extracted_mesh_and_measure_reports() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cam = Camera {
        eye: [50.0, -40.0, 35.0],
        target: [16.0, 16.0, 16.0],
        up: [0.0, 0.0, 1.0],
        fovy_deg: 40.0,
        width: 120,
        height: 90,
    };
    std::fs::write(d.join("cam.json"), serde_json::to_string(&cam).unwrap()).unwrap();
    let common = [
        "--synthetic",
        "torus:33",
        "--iso",
        "0",
        "--pixel-error",
        "2",
    ];
    let v = ok_json(
        &[
            &["render"][..],
            &common,
            &["--camera", "cam.json", "--cpu", "-o", "r.png", "--json"],
        ]
        .concat(),
        d,
    );
    assert_eq!(v["renderer"], "cpu");
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(120), Some(90))
    );
    ok_json(
        &[
            &["extract"][..],
            &common,
            &["--camera", "cam.json", "-o", "m.ply", "--json"],
        ]
        .concat(),
        d,
    );
    let mesh = tetralod::mesh::ply::read_ply(&d.join("m.ply")).unwrap();
    let want = tetralod::image::raycast::render(&mesh, &cam);
    let got = RgbaImage::read_png(&d.join("r.png")).unwrap();
    assert!(covered(&got) > 500);
    let iou = got
        .coverage(background_rgb8(), 0)
        .iou(&want.coverage(background_rgb8(), 0))
        .unwrap();
    assert!(iou > 0.999, "IoU {iou}");
    // --width/--height override the camera file's size.
    let v = ok_json(
        &[
            &["render"][..],
            &common,
            &[
                "--camera", "cam.json", "--width", "30", "--height", "20", "-o", "s.png", "--json",
            ],
        ]
        .concat(),
        d,
    );
    assert_eq!(v["width"], 30);
    assert_eq!(RgbaImage::read_png(&d.join("s.png")).unwrap().width, 30);
    // τ = 0 is the full-resolution surface: nothing to measure.
    let exact = ok_json(
        &[
            "measure",
            "--synthetic",
            "torus:33",
            "--iso",
            "0",
            "--pixel-error",
            "0",
            "--view",
            "front",
            "--width",
            "80",
            "--height",
            "60",
            "--json",
        ],
        d,
    );
    assert_eq!(exact["triangles"], exact["full_triangles"]);
    assert!(
        exact["measured"]["max_px"].as_f64().unwrap() < 1e-3,
        "{exact}"
    );
    assert_eq!(exact["measured"]["one_sided_pixels"], 0);
    let m = measure_torus_iso(&["--pixel-error", "1"], d);
    let e = &m["measured"];
    assert!(e["both_pixels"].as_u64().unwrap() > 500);
    assert!(e["p99_px"].as_f64().unwrap() <= 1.0, "{m}");
    assert!(m["triangles"].as_u64() < m["full_triangles"].as_u64());
}

/// `measure --json` of torus:33 at iso 0 in a 160×90 iso view, with `how`
/// (`--pixel-error T` or `--level L`).
fn measure_torus_iso(how: &[&str], d: &Path) -> serde_json::Value {
    let view = [
        "--view", "iso", "--width", "160", "--height", "90", "--json",
    ];
    let base = ["measure", "--synthetic", "torus:33", "--iso", "0"];
    ok_json(&[&base[..], how, &view].concat(), d)
}

#[test]
fn measure_of_uniform_levels_is_zero_at_full_resolution_and_grows_coarser() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let level = |l: &str| measure_torus_iso(&["--level", l], d);
    // torus:33 has K = 5: levels 0 … 15; the finest is the reference itself.
    let finest = level("15");
    assert_eq!(finest["level"], 15);
    assert_eq!(finest["triangles"], finest["full_triangles"]);
    assert_eq!(finest["measured"]["max_px"].as_f64(), Some(0.0), "{finest}");
    let p99 = |v: &serde_json::Value| v["measured"]["p99_px"].as_f64().unwrap();
    let (mid, coarse) = (level("12"), level("9"));
    assert!(coarse["triangles"].as_u64() < mid["triangles"].as_u64());
    assert!(mid["triangles"].as_u64() < finest["triangles"].as_u64());
    assert!(
        p99(&coarse) > p99(&mid) && p99(&mid) > 0.0,
        "{coarse} {mid}"
    );
    fails_with(
        &[
            "measure",
            "--synthetic",
            "torus:33",
            "--iso",
            "0",
            "--level",
            "16",
        ],
        d,
        "levels 0 … 15",
    );
}

#[test]
fn demo_writes_a_preview() {
    let dir = tempfile::tempdir().unwrap();
    let v = ok_json(
        &["demo", "-o", "out", "--synthetic", "sphere:24", "--json"],
        dir.path(),
    );
    let image = RgbaImage::read_png(&dir.path().join(v["preview"].as_str().unwrap())).unwrap();
    assert_eq!((image.width, image.height), (960, 540));
    assert!(covered(&image) > 5000, "the preview shows the sphere");
}

#[test]
fn ctrl_c_keeps_the_frames_and_rows_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let child = Command::new(env!("CARGO_BIN_EXE_tetralod"))
        .args([
            "fly",
            "--synthetic",
            "torus:33",
            "--iso",
            "0",
            "--orbit",
            "100000",
            "--width",
            "32",
            "--height",
            "24",
            "--frames",
            "f",
            "--stats",
            "s.csv",
            "--json",
        ])
        .current_dir(d)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let csv = d.join("s.csv");
    let start = std::time::Instant::now();
    while std::fs::read_to_string(&csv).map_or(0, |t| t.lines().count()) < 4 {
        assert!(start.elapsed().as_secs() < 60, "no frames written");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["interrupted"], true);
    let frames = v["frames"].as_u64().unwrap() as usize;
    assert!((3..100000).contains(&frames));
    let (_, rows) = read_csv(&csv);
    assert_eq!(rows.len(), frames);
    assert_eq!(
        std::fs::read_dir(d.join("f")).unwrap().count(),
        frames,
        "one PNG per row, no partial files"
    );
}

#[test]
fn bad_input_gets_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = ["--synthetic", "torus:17", "--iso", "0"];
    fails_with(
        &[&["fly"][..], &base, &["--path", "nope.json"]].concat(),
        d,
        "nope.json",
    );
    std::fs::write(d.join("bad.json"), "{\"keyframes\": []}").unwrap();
    fails_with(
        &[&["fly"][..], &base, &["--path", "bad.json"]].concat(),
        d,
        "no keyframes",
    );
    fails_with(
        &[&["fly"][..], &base, &["--orbit", "3", "--fps", "0"]].concat(),
        d,
        "--fps",
    );
    fails_with(
        &[&["fly"][..], &base, &["--orbit", "0"]].concat(),
        d,
        "--orbit",
    );
    fails_with(
        &[&["render"][..], &base, &["--view", "under", "-o", "x.png"]].concat(),
        d,
        "--view under",
    );
    fails_with(
        &[&["render"][..], &base, &["--width", "0", "-o", "x.png"]].concat(),
        d,
        "--width",
    );
    fails_with(
        &[&["render"][..], &base, &["-o", "no/such/dir/x.png"]].concat(),
        d,
        "x.png",
    );
    fails_with(
        &[&["measure"][..], &base, &["--camera", "missing-cam.json"]].concat(),
        d,
        "missing-cam.json",
    );
}

#[test]
fn a_flythrough_from_disk_renders_the_in_memory_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&["encode", "--synthetic", "torus:33", "-o", "t.tlod"], d);
    let fly = |extra: &[&str], frames: &str| {
        let csv = format!("{frames}.csv");
        let args = [
            &[
                "fly",
                "t.tlod",
                "--iso",
                "0",
                "--orbit",
                "4",
                "--pixel-error",
                "1",
                "--width",
                "96",
                "--height",
                "72",
                "--cpu",
                "--frames",
                frames,
                "--stats",
            ][..],
            &[&csv[..]],
            extra,
        ]
        .concat();
        ok(&args, d);
    };
    fly(&[], "m");
    fly(&["--cache-mb", "1"], "d");
    let (header, memory) = read_csv(&d.join("m.csv"));
    let (_, disk) = read_csv(&d.join("d.csv"));
    let tri = column(&header, "triangles");
    assert_eq!(memory.len(), 4);
    for f in 0..4 {
        assert_eq!(memory[f][tri], disk[f][tri], "frame {f}");
        let png = |dir: &str| std::fs::read(d.join(format!("{dir}/frame_{f:05}.png"))).unwrap();
        assert!(png("m") == png("d"), "frame {f} differs");
    }
    fails_with(
        &[
            "fly",
            "t.tlod",
            "--iso",
            "0",
            "--orbit",
            "2",
            "--cache-mb",
            "1",
            "--measure",
        ],
        d,
        "cannot be used with",
    );
}

#[test]
fn a_flythrough_over_a_store_cut_short_names_the_frames_it_cannot_refine_and_flies_on() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        &[
            "encode",
            "--synthetic",
            "sphere:33",
            "--octaves",
            "3",
            "-o",
            "s.tlod",
        ],
        d,
    );
    // Keep levels 0 ..= 3 (an interrupted download): finer chunks are gone.
    let path = d.join("s.tlod");
    tetralod_tests::cut_store_after(&path, 3);
    // From far away the prefix is enough; close up it is not.
    let key = |time: f64, y: f64| serde_json::json!({"time": time, "eye": [16.0, y, 16.0], "target": [16.0, 16.0, 16.0], "up": [0.0, 0.0, 1.0]});
    let flight = serde_json::json!({"keyframes": [key(0.0, -20000.0), key(1.0, -30.0)]});
    std::fs::write(d.join("p.json"), flight.to_string()).unwrap();
    let out = tetralod(
        &[
            "fly",
            "s.tlod",
            "--iso",
            "0.5",
            "--path",
            "p.json",
            "--fps",
            "4",
            "--cache-mb",
            "1",
            "--width",
            "96",
            "--height",
            "72",
            "--stats",
            "s.csv",
        ],
        d,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("frame 4 (t = 1.000 s)")
            && err.contains("s.tlod")
            && err.contains("truncated"),
        "{err}"
    );
    let (_, rows) = read_csv(&d.join("s.csv"));
    let failed: usize = err
        .split(" of 5 frames failed and were left out")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count of failed frames: {err}"));
    assert!(
        rows[0][0].starts_with("0.0"),
        "the far frame flew: {rows:?}"
    );
    assert_eq!(rows.len() + failed, 5, "{err}");
}
