#![allow(dead_code)] // Each target uses part of this module.
//! What every target shares: a scratch folder per process, files written
//! there from the fuzzer's bytes, and the one property every target checks
//! (the reader returns, with a volume or an error, and never panics).

use std::path::{Path, PathBuf};

/// Runs the readers' parallel loops on the fuzzing thread itself: a
/// one-thread pool that includes the caller, so no input pays for handing
/// work to another thread and waiting for it.
pub fn init() {
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .use_current_thread()
        .build_global();
}

/// This process's scratch folder (kept for the whole run).
pub fn scratch() -> &'static Path {
    static DIR: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("a scratch folder"))
        .path()
}

/// Writes `bytes` to `name` in the scratch folder (a fresh subfolder
/// `folder` when given, emptied first) and returns its path.
pub fn file(folder: Option<&str>, name: &str, bytes: &[u8]) -> PathBuf {
    let dir = match folder {
        Some(f) => {
            let d = scratch().join(f);
            let _ = std::fs::remove_dir_all(&d);
            std::fs::create_dir_all(&d).expect("a scratch subfolder");
            d
        }
        None => scratch().to_path_buf(),
    };
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("a scratch file");
    p
}

/// Reads `path` whole and streamed; an error is a fine answer, a volume
/// must hold what its dims say (both ways alike), and a panic is a finding.
pub fn read_both(path: &Path) {
    let whole = tetralod::open_volume(path, None);
    if let Ok(v) = &whole {
        assert_eq!(v.data.len(), v.dims.iter().product::<usize>());
        assert!(v.data.iter().all(|x| x.is_finite()));
    }
    if let Ok(Some(mut slices)) = tetralod::store::streaming::FileSlices::open(path) {
        stream_all(&mut slices, whole.as_ref().ok());
    }
}

/// Reads every slice of `slices`; when the whole read succeeded, a stream
/// that succeeds must give its samples.
fn stream_all(
    slices: &mut tetralod::store::streaming::FileSlices,
    whole: Option<&tetralod::Volume>,
) {
    use tetralod::store::streaming::SliceSource;
    let [x, y, z] = slices.dims();
    // The harness's own plane buffer: claims past 64 Mi samples a slice are
    // left to the whole-file reader's checks.
    if x.saturating_mul(y) > 1 << 26 {
        return;
    }
    let mut plane = vec![0f32; x * y];
    for k in 0..z {
        if slices.read_slice(&mut plane).is_err() {
            return;
        }
        if let Some(v) = whole {
            assert_eq!(v.dims, [x, y, z]);
            assert_eq!(&plane[..], &v.data[k * x * y..(k + 1) * x * y]);
        }
    }
}
