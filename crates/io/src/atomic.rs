//! Writing files so that a reader never sees half of one: the bytes go to a temporary file
//! in the target's directory (same file system, so the rename is atomic), which then replaces
//! the target. On any failure the target is untouched and the temporary file is removed.

use crate::error::IoError;
use sha2::{Digest, Sha256};
use std::io::{BufWriter, Read, Write};
use std::path::Path;

/// Writes `path` atomically with the bytes that `write` produces.
pub fn atomic_write(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), IoError> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(IoError::NoDirectory {
            file: path.to_path_buf(),
            dir: dir.to_path_buf(),
        });
    }
    let fail = |e| IoError::write(path, e);
    let Some(name) = path.file_name() else {
        return Err(fail(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "the path names no file",
        )));
    };
    let prefix = format!(".{}.", name.to_string_lossy());
    let mut tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(fail)?;
    let mut out = BufWriter::new(tmp.as_file_mut());
    write(&mut out).map_err(fail)?;
    out.flush().map_err(fail)?;
    drop(out);
    keep_permissions(path, tmp.as_file()).map_err(fail)?;
    tmp.as_file().sync_all().map_err(fail)?;
    tmp.persist(path).map_err(|e| fail(e.error))?;
    Ok(())
}

/// Temporary files are private (0600); give the result the permissions of the file it
/// replaces, or the usual 0644 for a new file, as a plain write would.
fn keep_permissions(path: &Path, tmp: &std::fs::File) -> std::io::Result<()> {
    match std::fs::metadata(path) {
        Ok(meta) => tmp.set_permissions(meta.permissions()),
        #[cfg(unix)]
        Err(_) => {
            use std::os::unix::fs::PermissionsExt;
            tmp.set_permissions(std::fs::Permissions::from_mode(0o644))
        }
        #[cfg(not(unix))]
        Err(_) => Ok(()),
    }
}

/// A reader that hashes what passes through it (SHA-256), so that a file is read once for
/// both its content and its hash.
pub(crate) struct Hashing<R> {
    inner: R,
    hasher: Sha256,
}

impl<R> Hashing<R> {
    pub(crate) fn new(inner: R) -> Self {
        Hashing {
            inner,
            hasher: Sha256::new(),
        }
    }

    /// The hash of everything read so far, lower-case hex.
    pub(crate) fn hex(self) -> String {
        hex(self.hasher)
    }
}

impl<R: Read> Read for Hashing<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.hasher.update(&buf[..n]);
        Ok(n)
    }
}

fn hex(hasher: Sha256) -> String {
    hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The SHA-256 of bytes already read, lower-case hex.
pub(crate) fn sha256_hex(bytes: &[u8]) -> String {
    let mut hasher = Sha256::new();
    hasher.update(bytes);
    hex(hasher)
}

/// The SHA-256 of a file's bytes as lower-case hex, to record which data a model came from.
pub fn sha256_file(path: &Path) -> Result<String, IoError> {
    let file = std::fs::File::open(path).map_err(|e| IoError::open(path, e))?;
    let mut reader = Hashing::new(file);
    std::io::copy(&mut reader, &mut std::io::sink()).map_err(|e| IoError::open(path, e))?;
    Ok(reader.hex())
}
