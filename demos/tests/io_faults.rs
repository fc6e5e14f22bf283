//! A full disk, as the commands meet it (stores, spill files, volumes,
//! meshes, images): each run under a file-size limit
//! (`ulimit -f`, with SIGXFSZ ignored so that writes past it fail with
//! EFBIG, as ENOSPC would) must fail with a message naming the output,
//! leave the file that was there untouched and leave no temporary file.

use std::path::Path;
use std::process::{Command, Output};

/// Runs the binary in `dir` with files limited to `kib` KiB.
fn limited(kib: u32, args: &[&str], dir: &Path) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f {}; exec \"$0\" \"$@\"",
            kib * 2
        ))
        .arg(env!("CARGO_BIN_EXE_tetralod"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("sh runs")
}

/// The names in `dir`, sorted.
fn listing(dir: &Path) -> Vec<std::ffi::OsString> {
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    names
}

#[test]
fn writes_past_a_full_disk_fail_cleanly_and_keep_the_old_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sphere = ["--synthetic", "sphere:48"];
    // Inputs made without a limit: a store and a raw volume.
    let store = crate::common::ok(&["encode", sphere[0], sphere[1], "-o", "in.tlod"], d);
    assert!(store.status.success());
    let cases: [&[&str]; 6] = [
        &["encode", "--synthetic", "sphere:48", "-o", "out.tlod"],
        &[
            "encode",
            "--synthetic",
            "sphere:48",
            "--streaming",
            "-o",
            "out.tlod",
        ],
        &["decode", "in.tlod", "-o", "out.raw"],
        &["extract", "in.tlod", "--iso", "0.5", "-o", "out.obj"],
        &[
            "extract", "in.tlod", "--iso", "0.5", "--view", "iso", "-o", "out.ply",
        ],
        &[
            "render", "in.tlod", "--iso", "0.5", "--cpu", "--width", "1200", "--height", "900",
            "-o", "out.png",
        ],
    ];
    for args in cases {
        let output = *args.last().unwrap();
        let old = b"what the user had before";
        std::fs::write(d.join(output), old).unwrap();
        // Unlimited, each output is larger than the limit.
        let free = crate::common::ok(args, d);
        assert!(free.status.success());
        let full = std::fs::metadata(d.join(output)).unwrap().len();
        assert!(full > 64 << 10, "{args:?}: {full} bytes is below the limit");
        std::fs::write(d.join(output), old).unwrap();
        let before = listing(d);
        let out = limited(64, args, d);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded past a full disk");
        assert!(
            err.contains(output),
            "{args:?}: {err:?} does not name {output}"
        );
        assert!(err.contains("File too large"), "{args:?}: {err:?}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(std::fs::read(d.join(output)).unwrap(), old, "{args:?}");
        assert_eq!(before, listing(d), "{args:?} left files behind");
    }
}
