//! Atomic writes and verified reads.

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use crate::ContentHash;

/// A failed I/O operation on a file: what was being done, the file, and the
/// underlying error. Every crate's error type holds this one.
#[derive(Debug, thiserror::Error)]
#[error("{op} failed: {source}: {}", path.display())]
pub struct IoError {
    /// What was being done.
    pub op: &'static str,
    /// The file concerned.
    pub path: PathBuf,
    /// The underlying error.
    #[source]
    pub source: io::Error,
}

/// Errors from file operations, each naming the file.
#[derive(Debug, thiserror::Error)]
pub enum FsError {
    /// An I/O operation failed.
    #[error(transparent)]
    Io(#[from] IoError),
    /// A file's content does not have the expected hash.
    #[error("content hash mismatch: expected {expected}, found {found}: {}", path.display())]
    HashMismatch {
        /// The file concerned.
        path: PathBuf,
        /// The hash that was expected.
        expected: ContentHash,
        /// The hash of the bytes on disk.
        found: ContentHash,
    },
}

/// The [`IoError`] of `op` on `path`, for `map_err`.
pub fn io_error<'a>(op: &'static str, path: &'a Path) -> impl FnOnce(io::Error) -> IoError + 'a {
    move |source| IoError {
        op,
        path: path.to_path_buf(),
        source,
    }
}

fn io_err<'a>(op: &'static str, path: &'a Path) -> impl FnOnce(io::Error) -> FsError + 'a {
    move |source| FsError::Io(io_error(op, path)(source))
}

/// A temporary path beside `path` (whose file name is `name`), unique to
/// this process and call: concurrent writers, threads included, never
/// share one.
pub fn temp_path(path: &Path, name: &std::ffi::OsStr) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = name.to_string_lossy();
    path.with_file_name(format!(".{name}.tmp-{}-{n}", std::process::id()))
}

/// Write `bytes` to `path` atomically: the data goes to a temporary file in
/// the same directory, is flushed to disk, and is then renamed over `path`.
/// A reader (or a crash) sees either the old file or the complete new one.
/// Parent directories are created.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), FsError> {
    atomic_write_with(path, |f| f.write_all(bytes))
}

/// Like [`atomic_write`], with the content produced by a writer callback.
pub fn atomic_write_with(
    path: &Path,
    write: impl FnOnce(&mut File) -> io::Result<()>,
) -> Result<(), FsError> {
    let Some(name) = path.file_name() else {
        return Err(FsError::Io(IoError {
            op: "writing atomically",
            path: path.to_path_buf(),
            source: io::Error::new(io::ErrorKind::InvalidInput, "the path names no file"),
        }));
    };
    if let Some(parent) = path.parent()
        && !parent.as_os_str().is_empty()
    {
        fs::create_dir_all(parent).map_err(io_err("creating directory", parent))?;
    }
    let tmp = temp_path(path, name);
    let result = (|| {
        let mut f = File::create(&tmp).map_err(io_err("creating temporary file", &tmp))?;
        write(&mut f).map_err(io_err("writing", &tmp))?;
        f.sync_all().map_err(io_err("syncing", &tmp))?;
        drop(f);
        fs::rename(&tmp, path).map_err(io_err("renaming into place", path))?;
        if let Some(parent) = path.parent()
            && !parent.as_os_str().is_empty()
            && let Ok(dir) = File::open(parent)
        {
            // Make the rename durable; failure here is not data loss.
            let _ = dir.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Read a whole file, naming it in the error.
pub fn read(path: &Path) -> Result<Vec<u8>, FsError> {
    fs::read(path).map_err(io_err("reading", path))
}

/// Read a whole file and check its blake3 hash.
pub fn read_verified(path: &Path, expected: &ContentHash) -> Result<Vec<u8>, FsError> {
    let bytes = read(path)?;
    let found = ContentHash::of_bytes(&bytes);
    if &found != expected {
        return Err(FsError::HashMismatch {
            path: path.to_path_buf(),
            expected: *expected,
            found,
        });
    }
    Ok(bytes)
}

/// blake3 of a file's bytes, streamed.
pub fn hash_file(path: &Path) -> Result<ContentHash, FsError> {
    let mut f = File::open(path).map_err(io_err("opening", path))?;
    let mut h = blake3::Hasher::new();
    io::copy(&mut f, &mut h).map_err(io_err("reading", path))?;
    Ok(ContentHash(*h.finalize().as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_without_a_file_name_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let e = atomic_write(&dir.path().join(".."), b"x").unwrap_err();
        assert!(e.to_string().contains("names no file"), "{e}");
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub").join("a.bin");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = fs::read_dir(p.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn failed_write_keeps_old_content() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        atomic_write(&p, b"old").unwrap();
        let err = atomic_write_with(&p, |f| {
            f.write_all(b"partial")?;
            Err(io::Error::other("killed"))
        });
        assert!(err.is_err());
        assert_eq!(fs::read(&p).unwrap(), b"old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn verified_read_names_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.bin");
        atomic_write(&p, b"data").unwrap();
        let good = ContentHash::of_bytes(b"data");
        assert_eq!(read_verified(&p, &good).unwrap(), b"data");
        assert_eq!(hash_file(&p).unwrap(), good);
        let bad = ContentHash::of_bytes(b"other");
        let e = read_verified(&p, &bad).unwrap_err().to_string();
        assert!(e.contains("x.bin") && e.contains("mismatch"), "{e}");
    }
}
