//! `tetralod encode` streaming, as a user runs it: the streamed store equals
//! the in-memory one byte for byte (raw and TIFF input), and an encode
//! killed midway leaves no store that opens.

use crate::common::*;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A raw u8 volume with structure (the mixing layer generator).
fn mixing(dir: &Path, dims: &str) -> String {
    ok(&["synth", "mixing", "--dims", dims, "-o", "m.raw"], dir);
    "m.raw".into()
}

#[test]
fn streamed_and_in_memory_encodes_write_the_same_store() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let raw = mixing(d, "45,38,29");
    let input = [raw.as_str(), "--dims", "45,38,29", "--type", "u8"];
    let json = |extra: &[&str], out: &str| {
        let mut a = vec!["encode"];
        a.extend_from_slice(&input);
        a.extend_from_slice(&["-o", out, "--json"]);
        a.extend_from_slice(extra);
        let o = ok(&a, d);
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let streamed = json(&["--streaming"], "s.tlod");
    assert_eq!(streamed["streaming"], true);
    json(&[], "m.tlod");
    // A limit below the in-memory need picks streaming by itself.
    let auto = json(&["--memory-limit", "1"], "a.tlod");
    assert_eq!(auto["streaming"], true);
    let m = std::fs::read(d.join("m.tlod")).unwrap();
    assert!(m == std::fs::read(d.join("s.tlod")).unwrap());
    assert!(m == std::fs::read(d.join("a.tlod")).unwrap());
    // `info` gives bytes per vertex of each level and per voxel in total.
    let info: serde_json::Value =
        serde_json::from_slice(&ok(&["info", "s.tlod", "--json"], d).stdout).unwrap();
    let payload = info["payload_bytes"].as_f64().unwrap();
    let per_voxel = info["bytes_per_voxel"].as_f64().unwrap();
    assert!((per_voxel - payload / (45.0 * 38.0 * 29.0)).abs() < 1e-9);
    let mut sum = 0.0;
    for row in info["levels"].as_array().unwrap() {
        let bytes = row["bytes"].as_f64().unwrap() + row["meta_bytes"].as_f64().unwrap();
        let vertices = row["vertices"].as_f64().unwrap();
        assert_eq!(row["bytes_per_voxel"].as_f64().unwrap(), bytes / vertices);
        sum += bytes;
    }
    assert_eq!(sum, payload);
    // Nothing left beside the stores but the input.
    let mut names: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["a.tlod", "m.raw", "m.tlod", "s.tlod"]);
}

#[test]
fn an_encode_killed_midway_leaves_no_store() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let dims = "160,160,192";
    let raw = mixing(d, dims);
    let mut child = Command::new(env!("CARGO_BIN_EXE_tetralod"))
        .args([
            "encode",
            &raw,
            "--dims",
            dims,
            "--type",
            "u8",
            "--streaming",
        ])
        .args(["-o", "big.tlod"])
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Midway: once the transform is done and chunks are being written
    // (compressed chunks go to the spill directory's `packed` file).
    let spill = d.join(format!(".big.tlod.spill-{}", child.id()));
    let start = Instant::now();
    while !spill.join("packed").exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the encode ended before it could be killed"
        );
        assert!(start.elapsed() < Duration::from_secs(60), "no progress");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!d.join("big.tlod").exists());
    let out = tetralod(&["info", "big.tlod"], d);
    assert!(!out.status.success());
    // Whatever temporary file was left does not open as a store either.
    for e in std::fs::read_dir(d).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        if name.starts_with(".big.tlod.tmp") {
            assert!(!tetralod(&["info", &name], d).status.success());
        }
    }
    // A killed process leaves its spill directory; the next encode of the
    // same target removes it (and any stale temporary file).
    assert!(spill.exists());
    ok(
        &[
            "encode",
            "--synthetic",
            "sphere:9",
            "--streaming",
            "-o",
            "big.tlod",
        ],
        d,
    );
    let left: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".big.tlod."))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    assert!(tetralod(&["info", "big.tlod"], d).status.success());
}

/// Writes a TIFF of `dims[2]` u16 pages (LZW, 2 pixels a unit) as `path`.
fn tiff_stack(path: &Path, dims: [u32; 3]) {
    use tiff::encoder::{colortype::Gray16, Compression, Rational, TiffEncoder};
    let file = std::fs::File::create(path).unwrap();
    let mut enc = TiffEncoder::new(file)
        .unwrap()
        .with_compression(Compression::Lzw);
    for z in 0..dims[2] {
        let page: Vec<u16> = (0..dims[0] * dims[1])
            .map(|i| ((i * 131 + z * 977) % 4099) as u16)
            .collect();
        let mut image = enc.new_image::<Gray16>(dims[0], dims[1]).unwrap();
        image.x_resolution(Rational { n: 2, d: 1 });
        image.y_resolution(Rational { n: 2, d: 1 });
        image.write_data(&page).unwrap();
    }
}

#[test]
fn tiff_stacks_stream_into_the_in_memory_store() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    tiff_stack(&d.join("stack.tif"), [21, 17, 13]);
    std::fs::create_dir(d.join("slices")).unwrap();
    for z in 1..=11 {
        tiff_stack(&d.join(format!("slices/s{z}.tiff")), [9, 14, 1]);
    }
    let encode = |input: &str, extra: &[&str], out: &str| {
        let mut a = vec!["encode", input, "-o", out, "--json"];
        a.extend_from_slice(extra);
        ok_json(&a, d)
    };
    let spacing = |store: &str| ok_json(&["info", store, "--json"], d)["spacing"].clone();
    for input in ["stack.tif", "slices"] {
        assert_eq!(encode(input, &["--streaming"], "s.tlod")["streaming"], true);
        assert_eq!(encode(input, &[], "m.tlod")["streaming"], false);
        let m = std::fs::read(d.join("m.tlod")).unwrap();
        assert!(m == std::fs::read(d.join("s.tlod")).unwrap(), "{input}");
        assert_eq!(spacing("s.tlod"), serde_json::json!([0.5, 0.5, 0.5]));
        // --spacing replaces the file's, streamed or not.
        let over = ["--spacing", "1,2,3"];
        encode(input, &[&over[..], &["--streaming"]].concat(), "s.tlod");
        encode(input, &over, "m.tlod");
        let m = std::fs::read(d.join("m.tlod")).unwrap();
        assert!(m == std::fs::read(d.join("s.tlod")).unwrap(), "{input}");
        assert_eq!(spacing("s.tlod"), serde_json::json!([1.0, 2.0, 3.0]));
    }
    // A folder without TIFF files is refused, streamed or not.
    std::fs::create_dir(d.join("empty")).unwrap();
    for extra in [&["--streaming"][..], &[]] {
        let mut a = vec!["encode", "empty", "-o", "e.tlod"];
        a.extend_from_slice(extra);
        fails_with(&a, d, "must hold .tif or .tiff files");
    }
    assert!(!d.join("e.tlod").exists());
}
