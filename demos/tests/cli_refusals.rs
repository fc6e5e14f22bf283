//! What the command line refuses, and what it keeps: outputs over inputs,
//! non-finite isovalues, bad spacings, requests past the limits; and the
//! encoder's memory choice and a bench of a store of integer data.

use crate::common::*;

#[test]
fn an_output_naming_the_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bytes: Vec<u8> = (0..64u8).collect();
    std::fs::write(d.join("x.raw"), &bytes).unwrap();
    std::os::unix::fs::symlink(d.join("x.raw"), d.join("link.raw")).unwrap();
    let raw = ["--dims", "4,4,4", "--type", "u8"];
    for (command, output) in [
        ("encode", "x.raw"),
        ("decode", "x.raw"),
        ("decode", "link.raw"),
    ] {
        let mut args = vec![command, "x.raw"];
        args.extend(raw);
        args.extend(["-o", output]);
        fails_with(&args, d, "would replace the input");
        assert_eq!(std::fs::read(d.join("x.raw")).unwrap(), bytes, "{args:?}");
    }
    // Another name is fine.
    let mut args = vec!["decode", "x.raw"];
    args.extend(raw);
    args.extend(["-o", "y.raw"]);
    ok(&args, d);
}

#[test]
fn a_non_finite_isovalue_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for value in ["NaN", "inf", "-inf", "1e39"] {
        let iso = format!("--iso={value}");
        for args in [
            vec!["extract", "--synthetic", "sphere:8", &iso, "-o", "x.obj"],
            vec!["measure", "--synthetic", "sphere:8", &iso],
        ] {
            fails_with(&args, d, "not a finite number");
        }
    }
    assert!(!d.join("x.obj").exists());
}

#[test]
fn bench_takes_an_f32_store_of_16_bit_data() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Signed 16-bit samples from −2250 to 2000, as in a CT scan in
    // Hounsfield units; with K = 5 the f32 transform reconstructs some of
    // them off the integers by f32 rounding.
    let samples: Vec<i16> = (0..33 * 33 * 33)
        .map(|i: i32| (-1000 + (i * 7919) % 3001 - (i % 13) * 97) as i16)
        .collect();
    let bytes: Vec<u8> = samples.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(d.join("ct.raw"), bytes).unwrap();
    ok(
        &[
            "encode", "ct.raw", "--dims", "33,33,33", "--type", "i16", "-o", "ct.tlod",
        ],
        d,
    );
    let v = ok_json(
        &["bench", "ct.tlod", "--frames", "2", "--runs", "1", "--json"],
        d,
    );
    let transforms: Vec<&str> = v["stores"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["transform"].as_str().unwrap())
        .collect();
    assert_eq!(transforms, ["f32", "integer"], "{v}");
}

#[test]
fn a_volume_that_fits_in_memory_is_encoded_in_memory_by_default() {
    // The MNI template needs about 0.5 GB in memory: more than 256 MiB, far
    // less than a quarter of any machine with 4 GiB available.
    let available_kib: u64 = std::fs::read_to_string("/proc/meminfo")
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap();
    if available_kib < 4 << 20 {
        eprintln!("SKIPPED: less than 4 GiB available");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let encode = |extra: &[&str], out: &str| {
        let mni = mni();
        let mut args = vec!["encode", mni.as_str(), "-o", out, "--json"];
        args.extend_from_slice(extra);
        ok_json(&args, d)
    };
    assert_eq!(encode(&[], "default.tlod")["streaming"], false);
    // An explicit limit still decides, and gives the same store.
    assert_eq!(
        encode(&["--memory-limit", "256"], "limited.tlod")["streaming"],
        true
    );
    assert!(
        std::fs::read(d.join("default.tlod")).unwrap()
            == std::fs::read(d.join("limited.tlod")).unwrap()
    );
}

#[test]
fn spacing_is_checked_and_kept_by_both_encoders() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A small attached NRRD declaring its own spacing.
    let mut bytes =
        b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 9 7 5\nspacings: 1 1 1\nencoding: raw\n\n"
            .to_vec();
    bytes.extend((0..9 * 7 * 5).map(|i| (i * 7 % 251) as u8));
    std::fs::write(d.join("v.nrrd"), bytes).unwrap();
    for bad in ["0,1,1", "nan,1,1", "-1,1,1", "1,inf,1"] {
        let spacing = format!("--spacing={bad}");
        fails_with(
            &["encode", "v.nrrd", &spacing, "-o", "bad.tlod"],
            d,
            "positive finite",
        );
    }
    assert!(!d.join("bad.tlod").exists());
    ok(
        &["encode", "v.nrrd", "--spacing", "2,3,0.5", "-o", "m.tlod"],
        d,
    );
    ok(
        &[
            "encode",
            "v.nrrd",
            "--spacing",
            "2,3,0.5",
            "--streaming",
            "-o",
            "s.tlod",
        ],
        d,
    );
    for store in ["m.tlod", "s.tlod"] {
        let info = ok_json(&["info", store, "--json"], d);
        assert_eq!(
            info["spacing"],
            serde_json::json!([2.0, 3.0, 0.5]),
            "{store}: {info}"
        );
    }
    assert!(std::fs::read(d.join("m.tlod")).unwrap() == std::fs::read(d.join("s.tlod")).unwrap());
}

#[test]
fn requests_past_the_limits_are_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let path = r#"{"keyframes": [
        {"time": 0, "eye": [60, -40, 40], "target": [8, 8, 8], "up": [0, 0, 1]},
        {"time": 1e300, "eye": [-40, 60, 40], "target": [8, 8, 8], "up": [0, 0, 1]}]}"#;
    std::fs::write(d.join("long.json"), path).unwrap();
    std::fs::write(d.join("short.json"), path.replace("1e300", "1")).unwrap();
    let sphere = ["--synthetic", "sphere:16", "--iso", "0.5"];
    let cases: [(&[&str], &str); 7] = [
        (
            &["fly", "--orbit", "18446744073709551615"],
            "at most 1000000 are accepted",
        ),
        (
            &["fly", "--orbit", "100000000000"],
            "at most 1000000 are accepted",
        ),
        (
            &["fly", "--path", "short.json", "--fps", "1e300"],
            "at most 1000000 are accepted",
        ),
        (
            &["fly", "--path", "long.json"],
            "at most 1000000 are accepted",
        ),
        (
            &[
                "render", "--cpu", "--width", "65536", "--height", "65536", "-o", "x.png",
            ],
            "each side must be 1 … 16384",
        ),
        (
            &["measure", "--width", "100000", "--height", "10"],
            "each side must be 1 … 16384",
        ),
        (&["rms", "--octaves", "10"], "choose fewer octaves"),
    ];
    for (args, needle) in cases {
        let mut all: Vec<&str> = vec![args[0]];
        all.extend(sphere);
        all.extend(&args[1..]);
        if args[0] == "rms" {
            all.retain(|a| *a != "--iso" && *a != "0.5");
        }
        fails_with(&all, d, needle);
    }
    fails_with(
        &["info", "--synthetic", "sphere:100000"],
        d,
        "over the 1024 accepted",
    );
    assert!(!d.join("x.png").exists());
}

#[test]
fn a_viewer_script_past_the_limits_is_refused_before_it_runs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("ok.json"), r#"[{"settle": true}]"#).unwrap();
    std::fs::write(d.join("long.json"), r#"[{"frames": 4294967295}]"#).unwrap();
    let view = |script: &str, size: [&str; 2]| {
        vec![
            "view".to_string(),
            "--synthetic".into(),
            "sphere:16".into(),
            "--iso".into(),
            "0.5".into(),
            "--script".into(),
            script.into(),
            "--frames".into(),
            "frames".into(),
            "--width".into(),
            size[0].into(),
            "--height".into(),
            size[1].into(),
        ]
    };
    for (script, size, needle) in [
        ("ok.json", ["0", "360"], "each side must be 1"),
        ("ok.json", ["640", "100000"], "each side must be 1"),
        ("long.json", ["64", "36"], "at most 1000000 are accepted"),
    ] {
        let args = view(script, size);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        fails_with(&args, d, needle);
    }
    assert!(!d.join("frames").exists());
}

#[test]
fn samples_the_f32_transform_cannot_hold_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let write = |name: &str, big: f32| {
        let mut v = vec![1.0f32; 9 * 9 * 9];
        v[100] = big;
        v[200] = -big;
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        std::fs::write(d.join(name), bytes).unwrap();
    };
    write("huge.raw", 3e38);
    write("large.raw", 1e36);
    let raw = ["--dims", "9,9,9", "--type", "f32"];
    for extra in [&[][..], &["--streaming"][..]] {
        let mut args = vec!["encode", "huge.raw"];
        args.extend(raw);
        args.extend(["-o", "huge.tlod"]);
        args.extend(extra);
        // The message names the file, in memory and streaming.
        fails_with(&args, d, "rescale the data");
        fails_with(&args, d, "huge.raw: ");
        let mut args = vec!["encode", "large.raw"];
        args.extend(raw);
        args.extend(["-o", "large.tlod", "--json"]);
        args.extend(extra);
        let v = ok_json(&args, d);
        assert_eq!(v["dims"], serde_json::json!([9, 9, 9]));
        // What it holds decodes back finite and close.
        ok(&["decode", "large.tlod", "-o", "back.raw"], d);
        let back: Vec<f32> = std::fs::read(d.join("back.raw"))
            .unwrap()
            .chunks(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert!(back.iter().all(|v| v.is_finite()));
        assert!((back[100] / 1e36 - 1.0).abs() < 1e-3, "{}", back[100]);
    }
    assert!(!d.join("huge.tlod").exists());
    // Volumes the integer transform or the octaves refuse name the file too.
    let mut args = vec!["encode", "large.raw"];
    args.extend(raw);
    fails_with(
        &[&args[..], &["--integer", "-o", "i.tlod"]].concat(),
        d,
        "large.raw: ",
    );
    let mut args = vec!["extract", "large.raw", "--iso", "0"];
    args.extend(raw);
    fails_with(
        &[&args[..], &["--octaves", "9", "-o", "m.ply"]].concat(),
        d,
        "large.raw: octaves 9",
    );
}

#[test]
fn a_reader_that_goes_away_does_not_make_it_panic() {
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&["encode", "--synthetic", "sphere:12", "-o", "s.tlod"], d);
    // `tetralod info s.tlod | head -0`: stdout closed before anything is read.
    let mut child = Command::new(env!("CARGO_BIN_EXE_tetralod"))
        .args(["info", "s.tlod"])
        .current_dir(d)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.status.success(), "{:?}: {err}", out.status);
}

#[test]
fn nrrd_data_outside_the_header_folder_needs_data_anywhere() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir_all(d.join("h")).unwrap();
    std::fs::write(d.join("d.raw"), [9u8; 27]).unwrap();
    std::fs::write(
        d.join("h/v.nhdr"),
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 3 3 3\nencoding: raw\ndata file: ../d.raw\n",
    )
    .unwrap();
    fails_with(&["info", "h/v.nhdr"], d, "--data-anywhere");
    fails_with(
        &["encode", "h/v.nhdr", "-o", "v.tlod", "--streaming"],
        d,
        "outside the header's folder",
    );
    let v = ok_json(&["info", "h/v.nhdr", "--data-anywhere", "--json"], d);
    assert_eq!(v["dims"], serde_json::json!([3, 3, 3]));
    ok(
        &[
            "encode",
            "h/v.nhdr",
            "--data-anywhere",
            "-o",
            "v.tlod",
            "--streaming",
        ],
        d,
    );
    assert!(d.join("v.tlod").exists());
}

#[test]
fn a_fifo_named_as_input_is_refused_without_opening_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for name in ["f.nii", "f.tlod", "f.nrrd", "f.dcm", "f"] {
        let made = std::process::Command::new("mkfifo")
            .arg(d.join(name))
            .status();
        if !made.is_ok_and(|s| s.success()) {
            return;
        }
        // `timeout`: opening a FIFO would block until a writer came.
        let out = std::process::Command::new("timeout")
            .args(["20", env!("CARGO_BIN_EXE_tetralod"), "info", name])
            .current_dir(d)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_ne!(out.status.code(), Some(124), "info {name} hung");
        assert!(!out.status.success(), "{name}: {err}");
        assert!(
            err.contains(name) && !err.contains("panicked"),
            "{name}: {err}"
        );
    }
}
