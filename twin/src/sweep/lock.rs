//! A sweep folder's lock: an OS advisory lock (`flock`) on `sweep.lock` in the folder. A sweep
//! or a merge holds it exclusively for as long as it writes the folder; a merge holds its shard
//! folders' shared while it reads them. The OS drops it when the process ends however it ends
//! (SIGKILL included), so a killed sweep never leaves its folder locked, and the file itself is
//! left in place (removing it would let two sweeps lock two different files).

use std::fs::{File, OpenOptions, TryLockError};
use std::path::{Path, PathBuf};

use crate::error::TwinError;

/// The lock file's name in a sweep folder.
pub const LOCK_FILE: &str = "sweep.lock";

/// A held lock on a sweep folder, released when dropped.
#[derive(Debug)]
pub struct FolderLock {
    _file: File,
}

fn open(dir: &Path) -> Result<(File, PathBuf), TwinError> {
    let path = dir.join(LOCK_FILE);
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| TwinError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
    Ok((file, path))
}

fn unsupported(path: &Path, e: std::io::Error) -> TwinError {
    TwinError::Io {
        path: path.display().to_string(),
        source: std::io::Error::new(
            e.kind(),
            format!("cannot lock it ({e}): the folder's file system takes no locks"),
        ),
    }
}

impl FolderLock {
    /// Hold `dir` (which exists) for writing; refused while another sweep or merge holds it.
    pub fn exclusive(dir: &Path) -> Result<FolderLock, TwinError> {
        let (file, path) = open(dir)?;
        match file.try_lock() {
            Ok(()) => Ok(FolderLock { _file: file }),
            Err(TryLockError::WouldBlock) => Err(TwinError::Argument {
                name: "output",
                message: format!(
                    "{}: another sweep (or merge) is writing this folder now (it holds {}): let it finish, or give another folder",
                    dir.display(),
                    path.display()
                ),
            }),
            Err(TryLockError::Error(e)) => Err(unsupported(&path, e)),
        }
    }

    /// Hold shard folder `dir` for reading (a merge); refused while a sweep writes it.
    pub fn shared(dir: &Path) -> Result<FolderLock, TwinError> {
        let (file, path) = open(dir)?;
        match file.try_lock_shared() {
            Ok(()) => Ok(FolderLock { _file: file }),
            Err(TryLockError::WouldBlock) => Err(TwinError::Argument {
                name: "output",
                message: format!(
                    "{}: a sweep is still writing this shard (it holds {}): merge when it has finished",
                    dir.display(),
                    path.display()
                ),
            }),
            Err(TryLockError::Error(e)) => Err(unsupported(&path, e)),
        }
    }
}
