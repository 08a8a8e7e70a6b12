//! Several recordings in one run: a list of recording folders (given, or read from a text file),
//! the share of one process of a job array (`--shard I/N`), and each recording's output folder.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::error::{FitError, Result, input_err};

/// Recordings `index`, `index + count`, … of a list (0-based `I/N`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl FromStr for Shard {
    type Err = FitError;

    /// `I/N` with `0 <= I < N`, e.g. `3/8`.
    fn from_str(s: &str) -> Result<Shard> {
        let bad = |m: &str| FitError::Config {
            field: "--shard".into(),
            message: format!("{s}: {m}"),
        };
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| bad("expected I/N, e.g. 0/8"))?;
        let index: usize = i.trim().parse().map_err(|_| bad("I is not a number"))?;
        let count: usize = n.trim().parse().map_err(|_| bad("N is not a number"))?;
        if count == 0 || index >= count {
            return Err(bad("need 0 <= I < N"));
        }
        Ok(Shard { index, count })
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// One recording of a batch and where its results go.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BatchItem {
    pub recording: PathBuf,
    pub out: PathBuf,
}

/// Recording folders listed in a text file, one per line (blank lines and `#` comments skipped;
/// relative paths are relative to the file's folder).
pub fn read_list(list: &Path) -> Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(list).map_err(|e| input_err(list, e.to_string()))?;
    let base = list.parent().unwrap_or(Path::new("."));
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let p = PathBuf::from(l);
            if p.is_absolute() { p } else { base.join(p) }
        })
        .collect())
}

/// The recordings of this process and their output folders. One recording (and no list) writes
/// into `out` itself; several get `out/<recording name>` each. Two recordings with the same name
/// would write into the same folder: that is refused before anything is written.
pub fn plan(
    recordings: &[PathBuf],
    list: Option<&Path>,
    shard: Option<Shard>,
    out: &Path,
) -> Result<Vec<BatchItem>> {
    let mut all = recordings.to_vec();
    if let Some(l) = list {
        all.extend(read_list(l)?);
    }
    if all.is_empty() {
        return Err(FitError::Config {
            field: "--recording".into(),
            message: "no recording: give --recording DIR or --recording-list FILE".into(),
        });
    }
    let several = all.len() > 1 || list.is_some();
    let mut items = Vec::with_capacity(all.len());
    for rec in &all {
        let name = rec
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| input_err(rec, "a recording folder has a name"))?;
        let dir = if several {
            out.join(&name)
        } else {
            out.to_path_buf()
        };
        if let Some(other) = items.iter().find(|i: &&BatchItem| i.out == dir) {
            return Err(input_err(
                rec,
                format!(
                    "has the same name as {}: both would write into {} (rename one, or fit them in separate runs)",
                    other.recording.display(),
                    dir.display()
                ),
            ));
        }
        items.push(BatchItem {
            recording: rec.clone(),
            out: dir,
        });
    }
    Ok(match shard {
        Some(s) => items
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % s.count == s.index)
            .map(|(_, i)| i)
            .collect(),
        None => items,
    })
}
