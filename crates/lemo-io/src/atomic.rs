//! Atomic writes: a temporary file in the destination folder, flushed, then renamed over the
//! destination, so that readers never see a torn file and an interrupted run loses nothing.
//!
//! A writer that is killed leaves its temporary file `.<name>.tmp-<pid>` behind;
//! [`remove_stale_temp_files`] removes those of processes that no longer run.
//!
//! Test hook: with `LEMO_TEST_ABORT_AT_WRITE=N` in the environment the process aborts at its
//! N-th atomic write (counting from 1) after filling the temporary file and before the rename,
//! as a kill during that write would; `N:after-rename` aborts right after the rename instead.
//! The resume tests of `lemo fit` use it to interrupt a run at every write.

use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::{IoError, Result};

/// The environment variable of the fault-injection hook (see the module documentation).
pub const ABORT_AT_WRITE_ENV: &str = "LEMO_TEST_ABORT_AT_WRITE";

/// Where the hook aborts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum AbortPoint {
    BeforeRename,
    AfterRename,
}

/// The hook's setting, read once: (write number, point).
fn abort_setting() -> Option<(usize, AbortPoint)> {
    static SETTING: OnceLock<Option<(usize, AbortPoint)>> = OnceLock::new();
    *SETTING.get_or_init(|| {
        let v = std::env::var(ABORT_AT_WRITE_ENV).ok()?;
        let (n, point) = match v.split_once(':') {
            Some((n, "after-rename")) => (n, AbortPoint::AfterRename),
            Some((n, "before-rename")) | Some((n, "")) => (n, AbortPoint::BeforeRename),
            Some(_) => return None,
            None => (v.as_str(), AbortPoint::BeforeRename),
        };
        n.trim().parse().ok().map(|n| (n, point))
    })
}

/// Counts this write and aborts the process when the hook says so.
fn fault_hook(number: usize, point: AbortPoint) {
    if abort_setting() == Some((number, point)) {
        eprintln!("{ABORT_AT_WRITE_ENV}: aborting at atomic write {number} ({point:?})");
        std::process::abort();
    }
}

static WRITES: AtomicUsize = AtomicUsize::new(0);

/// Writes `bytes` to `path` atomically.
pub fn write_atomic_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// The temporary file of this process for `path`.
fn temp_path(dir: &Path, name: &std::ffi::OsStr) -> PathBuf {
    dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ))
}

/// Calls `fill` on a temporary file next to `path`, syncs it and renames it to `path`.
/// On error the temporary file is removed and `path` is left untouched.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut fs::File) -> io::Result<()>) -> Result<()> {
    let err = |source: io::Error| IoError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&dir).map_err(err)?;
    let name = path
        .file_name()
        .ok_or_else(|| err(io::Error::other("path has no file name")))?;
    let tmp = temp_path(&dir, name);
    let number = WRITES.fetch_add(1, Ordering::SeqCst) + 1;
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        fill(&mut f)?;
        f.flush()?;
        f.sync_all()?;
        fault_hook(number, AbortPoint::BeforeRename);
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(err(e));
    }
    fault_hook(number, AbortPoint::AfterRename);
    Ok(())
}

/// The process id in a temporary file name `.<name>.tmp-<pid>`, if it is one.
fn temp_owner(file_name: &str) -> Option<u32> {
    let (stem, pid) = file_name.rsplit_once(".tmp-")?;
    if !stem.starts_with('.') || stem.len() < 2 {
        return None;
    }
    pid.parse().ok()
}

/// Whether process `pid` runs: `Some` where `/proc` tells, `None` where it cannot be known.
fn process_runs(pid: u32) -> Option<bool> {
    if pid == std::process::id() {
        return Some(true);
    }
    Path::new("/proc/self")
        .exists()
        .then(|| Path::new("/proc").join(pid.to_string()).exists())
}

/// Removes, in `dir` and its sub-folders (at most `depth` levels down), the temporary files of
/// atomic writers that no longer run (a killed process leaves `.<name>.tmp-<pid>`). Where it
/// cannot be known whether a process runs (no `/proc`), its files are kept. Returns the removed
/// paths; a missing `dir` has none.
pub fn remove_stale_temp_files(dir: &Path, depth: usize) -> Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    if !dir.is_dir() {
        return Ok(removed);
    }
    let io = |source: io::Error| IoError::Io {
        path: dir.to_path_buf(),
        source,
    };
    for entry in fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let path = entry.path();
        let kind = entry.file_type().map_err(io)?;
        if kind.is_dir() {
            if depth > 0 {
                removed.extend(remove_stale_temp_files(&path, depth - 1)?);
            }
            continue;
        }
        let owner = entry.file_name().to_str().and_then(temp_owner);
        if let Some(pid) = owner
            && process_runs(pid) == Some(false)
        {
            fs::remove_file(&path).map_err(|source| IoError::Io {
                path: path.clone(),
                source,
            })?;
            removed.push(path);
        }
    }
    removed.sort();
    Ok(removed)
}

/// Copies `from` to `to` atomically (the copy appears whole or not at all).
pub fn copy_atomic(from: &Path, to: &Path) -> Result<()> {
    let mut src = fs::File::open(from).map_err(|source| IoError::Io {
        path: from.to_path_buf(),
        source,
    })?;
    write_atomic(to, |w| io::copy(&mut src, w).map(|_| ()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_names_are_recognised() {
        assert_eq!(temp_owner(".motion.npz.tmp-1234"), Some(1234));
        assert_eq!(temp_owner("motion.npz.tmp-1234"), None);
        assert_eq!(temp_owner(".motion.npz"), None);
        assert_eq!(temp_owner(".x.tmp-abc"), None);
    }
}
