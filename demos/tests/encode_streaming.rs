//! `tetralod encode` streaming, as a user runs it: the streamed store equals
//! the in-memory one byte for byte (raw, TIFF, Zarr and DICOM input), and an encode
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

/// Writes an OME-Zarr 0.4 image `img.zarr` in `dir`: the group, and its
/// dataset `0` of u16 samples over (c, z, y, x) = (2, 29, 38, 45) in
/// uncompressed chunks of (1, 5, 8, 8), of which chunk 0/1/1/1 is not
/// stored (fill value 3); scale (z, y, x) = (2, 0.5, 0.5).
fn ome_zarr(dir: &Path) {
    let img = dir.join("img.zarr");
    let json = |path: &str, v: serde_json::Value| {
        let p = img.join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, v.to_string()).unwrap();
    };
    json(".zgroup", serde_json::json!({"zarr_format": 2}));
    json(
        ".zattrs",
        serde_json::json!({"multiscales": [{
            "version": "0.4",
            "axes": [{"name": "c", "type": "channel"}, {"name": "z", "type": "space"},
                     {"name": "y", "type": "space"}, {"name": "x", "type": "space"}],
            "datasets": [{"path": "0", "coordinateTransformations": [
                {"type": "scale", "scale": [1.0, 2.0, 0.5, 0.5]}]}],
        }]}),
    );
    let shape = [2usize, 29, 38, 45];
    let chunks = [1usize, 5, 8, 8];
    json(
        "0/.zarray",
        serde_json::json!({"zarr_format": 2, "shape": shape, "chunks": chunks, "dtype": "<u2",
            "compressor": null, "fill_value": 3, "order": "C", "filters": null,
            "dimension_separator": "/"}),
    );
    for c in 0..2 {
        for kz in 0..shape[1].div_ceil(5) {
            for ky in 0..shape[2].div_ceil(8) {
                for kx in 0..shape[3].div_ceil(8) {
                    if (c, kz, ky, kx) == (0, 1, 1, 1) {
                        continue;
                    }
                    let mut bytes = Vec::new();
                    for z in kz * 5..kz * 5 + 5 {
                        for y in ky * 8..ky * 8 + 8 {
                            for x in kx * 8..kx * 8 + 8 {
                                let v = 10 + (c * 5000 + z * 311 + y * 37 + x * 7) % 4099;
                                bytes.extend_from_slice(&(v as u16).to_le_bytes());
                            }
                        }
                    }
                    let p = img.join(format!("0/{c}/{kz}/{ky}/{kx}"));
                    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                    std::fs::write(p, bytes).unwrap();
                }
            }
        }
    }
}

#[test]
fn ome_zarr_images_stream_into_the_in_memory_store() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ome_zarr(d);
    let info = ok_json(&["info", "img.zarr", "--json"], d);
    assert_eq!(info["dims"], serde_json::json!([45, 38, 29]));
    assert_eq!(info["sample_type"], "u16");
    assert_eq!(info["spacing"], serde_json::json!([0.5, 0.5, 2.0]));
    // The missing chunk holds the fill value, channel 1 other samples.
    let range = |extra: &[&str]| {
        let mut a = vec!["info", "img.zarr", "--json"];
        a.extend_from_slice(extra);
        ok_json(&a, d)["value_range"].clone()
    };
    assert_eq!(range(&[])[0], 3.0);
    assert_ne!(range(&["--channel", "1"]), range(&[]));
    let encode = |extra: &[&str], out: &str| {
        let mut a = vec!["encode", "img.zarr", "-o", out, "--json"];
        a.extend_from_slice(extra);
        ok_json(&a, d)
    };
    for channel in ["0", "1"] {
        let c = ["--channel", channel];
        assert_eq!(
            encode(&[&c[..], &["--streaming"]].concat(), "s.tlod")["streaming"],
            true
        );
        assert_eq!(encode(&c, "m.tlod")["streaming"], false);
        let auto = encode(&[&c[..], &["--memory-limit", "1"]].concat(), "a.tlod");
        assert_eq!(auto["streaming"], true);
        let m = std::fs::read(d.join("m.tlod")).unwrap();
        assert!(
            m == std::fs::read(d.join("s.tlod")).unwrap(),
            "channel {channel}"
        );
        assert!(
            m == std::fs::read(d.join("a.tlod")).unwrap(),
            "channel {channel}"
        );
        let info = ok_json(&["info", "s.tlod", "--json"], d);
        assert_eq!(info["spacing"], serde_json::json!([0.5, 0.5, 2.0]));
    }
    // The dataset named, or the array itself: the same store.
    encode(&["--dataset", "0", "--streaming"], "d.tlod");
    encode(&["--channel", "0"], "m.tlod");
    let m = std::fs::read(d.join("m.tlod")).unwrap();
    assert!(m == std::fs::read(d.join("d.tlod")).unwrap());
    // Refusals, streamed or not.
    for extra in [&["--streaming"][..], &[]] {
        let run = |args: &[&str], needle: &str| {
            let mut a = vec!["encode", "img.zarr", "-o", "e.tlod"];
            a.extend_from_slice(args);
            a.extend_from_slice(extra);
            fails_with(&a, d, needle);
        };
        run(&["--channel", "2"], "channel 2 is out of range");
        run(&["--timepoint", "1"], "no timepoint axis");
        run(&["--dataset", "1"], "no array or group \"1\"");
    }
    assert!(!d.join("e.tlod").exists());
    fails_with(
        &["info", "--synthetic", "sphere:9", "--channel", "1"],
        d,
        "Zarr input only",
    );
    fails_with(&["info", "s.tlod", "--dataset", "0"], d, "Zarr input only");
}

/// A DICOM file in explicit VR little endian: slice `z` of the series
/// `uid`, `dims[0]` columns by `dims[1]` rows of unsigned 12-bit samples
/// with intercept −1024, 0.5 mm pixels, slices 2 mm apart along z.
fn dicom_slice(uid: &str, dims: [usize; 2], z: usize) -> Vec<u8> {
    fn element(out: &mut Vec<u8>, tag: (u16, u16), vr: &str, value: &[u8]) {
        let mut value = value.to_vec();
        if value.len() % 2 == 1 {
            value.push(if vr == "UI" { 0 } else { b' ' });
        }
        out.extend_from_slice(&tag.0.to_le_bytes());
        out.extend_from_slice(&tag.1.to_le_bytes());
        out.extend_from_slice(vr.as_bytes());
        if vr == "OW" {
            out.extend_from_slice(&[0, 0]);
            out.extend_from_slice(&(value.len() as u32).to_le_bytes());
        } else {
            out.extend_from_slice(&(value.len() as u16).to_le_bytes());
        }
        out.extend_from_slice(&value);
    }
    let mut out = vec![0u8; 128];
    out.extend_from_slice(b"DICM");
    element(&mut out, (0x0002, 0x0010), "UI", b"1.2.840.10008.1.2.1");
    let position = format!("-10\\20\\{}", 2 * z);
    let us = |v: usize| (v as u16).to_le_bytes();
    for (tag, vr, value) in [
        ((0x0020, 0x000E), "UI", uid.as_bytes().to_vec()),
        ((0x0020, 0x0032), "DS", position.into_bytes()),
        ((0x0020, 0x0037), "DS", b"1\\0\\0\\0\\1\\0".to_vec()),
        ((0x0028, 0x0010), "US", us(dims[1]).to_vec()),
        ((0x0028, 0x0011), "US", us(dims[0]).to_vec()),
        ((0x0028, 0x0030), "DS", b"0.5\\0.5".to_vec()),
        ((0x0028, 0x0100), "US", us(16).to_vec()),
        ((0x0028, 0x0101), "US", us(12).to_vec()),
        ((0x0028, 0x0102), "US", us(11).to_vec()),
        ((0x0028, 0x0103), "US", us(0).to_vec()),
        ((0x0028, 0x1052), "DS", b"-1024".to_vec()),
        ((0x0028, 0x1053), "DS", b"1".to_vec()),
    ] {
        element(&mut out, tag, vr, &value);
    }
    let pixels: Vec<u8> = (0..dims[0] * dims[1])
        .flat_map(|i| (((i * 131 + z * 977) % 4096) as u16).to_le_bytes())
        .collect();
    element(&mut out, (0x7FE0, 0x0010), "OW", &pixels);
    out
}

#[test]
fn dicom_series_stream_into_the_in_memory_store() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("ct")).unwrap();
    for z in 0..29 {
        // Names in the reverse order of the slices.
        let name = format!("ct/IM{}", 40 - z);
        std::fs::write(d.join(name), dicom_slice("1.2.3.4", [45, 38], z)).unwrap();
    }
    let info = ok_json(&["info", "ct", "--json"], d);
    assert_eq!(info["dims"], serde_json::json!([45, 38, 29]));
    assert_eq!(info["sample_type"], "i16");
    assert_eq!(info["spacing"], serde_json::json!([0.5, 0.5, 2.0]));
    assert_eq!(info["value_range"][0], -1024.0);
    let encode = |input: &str, extra: &[&str], out: &str| {
        let mut a = vec!["encode", input, "-o", out, "--json"];
        a.extend_from_slice(extra);
        ok_json(&a, d)
    };
    assert_eq!(encode("ct", &["--streaming"], "s.tlod")["streaming"], true);
    assert_eq!(encode("ct", &[], "m.tlod")["streaming"], false);
    let auto = encode("ct/IM12", &["--memory-limit", "1"], "a.tlod");
    assert_eq!(auto["streaming"], true);
    let m = std::fs::read(d.join("m.tlod")).unwrap();
    assert!(m == std::fs::read(d.join("s.tlod")).unwrap());
    assert!(m == std::fs::read(d.join("a.tlod")).unwrap());
    // A second series: --series chooses, its absence is refused.
    for z in 0..4 {
        let name = format!("ct/other{z}.dcm");
        std::fs::write(d.join(name), dicom_slice("1.2.3.5", [5, 6], z)).unwrap();
    }
    for extra in [&["--streaming"][..], &[]] {
        let mut a = vec!["encode", "ct"];
        a.extend_from_slice(extra);
        fails_with(
            &[&a[..], &["-o", "e.tlod"]].concat(),
            d,
            "\"1.2.3.5\" (4 slices)",
        );
        ok(
            &[&a[..], &["--series", "1.2.3.4", "-o", "c.tlod"]].concat(),
            d,
        );
        assert!(m == std::fs::read(d.join("c.tlod")).unwrap());
    }
    assert!(!d.join("e.tlod").exists());
    let info = ok_json(&["info", "ct", "--series", "1.2.3.5", "--json"], d);
    assert_eq!(info["dims"], serde_json::json!([5, 6, 4]));
    fails_with(
        &["info", "--synthetic", "sphere:9", "--series", "1.2.3.5"],
        d,
        "DICOM input only",
    );
    fails_with(
        &["info", "s.tlod", "--series", "1.2.3.5"],
        d,
        "DICOM input only",
    );
}
