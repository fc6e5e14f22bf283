//! What every CLI test does: run the built binary in a folder, parse its
//! JSON, check a failure's message. (Each test module uses a subset.)
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

pub fn tetralod(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tetralod"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the binary runs")
}

/// Runs, asserts success, returns the output.
pub fn ok(args: &[&str], dir: &Path) -> Output {
    let out = tetralod(args, dir);
    assert!(
        out.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs, asserts success, parses stdout as one JSON object.
pub fn ok_json(args: &[&str], dir: &Path) -> serde_json::Value {
    let out = ok(args, dir);
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{args:?}: stdout is not one JSON object ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// Runs, asserts failure with `needle` in stderr and no panic.
pub fn fails_with(args: &[&str], dir: &Path, needle: &str) {
    let out = tetralod(args, dir);
    assert!(!out.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(needle),
        "{args:?}: stderr {err:?} lacks {needle:?}"
    );
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
}

/// The MNI template fixture.
pub fn mni() -> String {
    concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/data/mni152_t1_2009a_1mm.nii.gz"
    )
    .to_string()
}
