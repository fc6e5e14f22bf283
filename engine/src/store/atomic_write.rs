//! Writes that never leave a half-written file under the user's name: the
//! bytes go to a temporary file beside the target, are flushed to disk, and
//! only then renamed over it. An interrupted write leaves the old file intact.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The temporary name used while `path` is being written.
pub fn temporary_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{}.tmp-{}", name, std::process::id()))
}

/// Removes what killed writers of `path` left beside it: entries named
/// `.<name>.<tag>-<pid>` (`tag` e.g. `tmp` or `spill`) whose process no
/// longer runs. A process killed with SIGKILL cannot clean up after itself;
/// the next writer of the same target does. Only where `/proc` tells which
/// processes run (Linux); elsewhere nothing is removed.
pub fn remove_stale_leftovers(path: &Path, tag: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return;
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let prefix = format!(".{name}.{tag}-");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = file_name
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists() {
            continue;
        }
        let p = entry.path();
        let _ = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
    }
}

/// Creates `tmp` as a new file, never through a link: an entry already at
/// that name (a planted symlink, a file another writer left) is removed
/// first, and if one appears again before the creation, the write fails
/// rather than open it.
fn create_exclusively(tmp: &Path) -> std::io::Result<File> {
    let create = || {
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(tmp)
    };
    match create() {
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            std::fs::remove_file(tmp)?;
            create()
        }
        other => other,
    }
}

/// Calls `write` with a buffered writer on a temporary file, then renames it
/// to `path`. On any error the temporary file is removed and `path` is left
/// as it was.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<()> {
    remove_stale_leftovers(path, "tmp");
    let tmp = temporary_name(path);
    let result = (|| -> std::io::Result<()> {
        let file = create_exclusively(&tmp)?;
        let mut w = BufWriter::with_capacity(1 << 20, file);
        write(&mut w)?;
        w.flush()?;
        w.get_ref().sync_all()?;
        Ok(())
    })();
    match result {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            Error::io(path, e)
        }),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(Error::io(path, e))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn a_link_planted_at_the_temporary_name_is_not_followed() {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim.txt");
        std::fs::write(&victim, b"keep me").unwrap();
        let out = dir.path().join("out.obj");
        std::os::unix::fs::symlink(&victim, temporary_name(&out)).unwrap();
        write_atomically(&out, |w| w.write_all(b"mesh")).unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep me");
        assert_eq!(std::fs::read(&out).unwrap(), b"mesh");
        assert!(!std::fs::symlink_metadata(&out)
            .unwrap()
            .file_type()
            .is_symlink());
        assert!(std::fs::symlink_metadata(temporary_name(&out)).is_err());
    }

    #[test]
    fn a_write_failing_midway_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out.tlod");
        std::fs::write(&out, b"old store").unwrap();
        let err = write_atomically(&out, |w| {
            w.write_all(&[7; 3 << 20])?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("disk full"), "{err}");
        assert_eq!(std::fs::read(&out).unwrap(), b"old store");
        assert!(std::fs::symlink_metadata(temporary_name(&out)).is_err());
    }

    #[test]
    fn a_file_left_at_the_temporary_name_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out.ply");
        std::fs::write(temporary_name(&out), b"left over").unwrap();
        write_atomically(&out, |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"new");
    }
}
