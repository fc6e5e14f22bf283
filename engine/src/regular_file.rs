//! Opening and reading the files a user names: only regular files. A FIFO
//! blocks its reader forever and a device such as `/dev/zero` never ends,
//! so both are refused by name before anything opens them.

use crate::error::{Error, Result};
use std::fs::File;
use std::path::Path;

/// Fails unless `path` is a regular file (links followed).
pub(crate) fn check(path: &Path) -> Result<()> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_file() {
        Ok(())
    } else {
        Err(Error::format(
            path,
            "is not a regular file (a device, FIFO or folder cannot be read as data)",
        ))
    }
}

/// Opens the regular file at `path` for reading.
pub(crate) fn open(path: &Path) -> Result<File> {
    check(path)?;
    File::open(path).map_err(|e| Error::io(path, e))
}

/// The bytes of the regular file at `path`.
pub(crate) fn read(path: &Path) -> Result<Vec<u8>> {
    check(path)?;
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// The text of the regular file at `path` (UTF-8).
pub(crate) fn read_to_string(path: &Path) -> Result<String> {
    check(path)?;
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_regular_files_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("f.txt");
        std::fs::write(&file, "text").unwrap();
        assert_eq!(read_to_string(&file).unwrap(), "text");
        let fifo = dir.path().join("pipe.nii");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        let mut refused = vec![
            dir.path().to_path_buf(),
            Path::new("/dev/zero").to_path_buf(),
        ];
        if made.is_ok_and(|s| s.success()) {
            refused.push(fifo);
        }
        for p in refused {
            // A FIFO would block `open` itself: the refusal must come first.
            let e = open(&p).unwrap_err().to_string();
            assert!(
                e.contains("not a regular file") && e.contains(&*p.to_string_lossy()),
                "{e}"
            );
            assert!(read(&p).is_err() && read_to_string(&p).is_err());
        }
    }
}
