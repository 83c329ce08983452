//! Batch fitting's bookkeeping: what to fit (a manifest or a folder of OBJ files), which
//! share of it this process takes (`--shard I/N`, deterministic, so N machines or an
//! array job each take theirs), and a name per target for its output folder.

mod claim;

pub use claim::{Claim, ClaimOutcome, claim, this_host};

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// One target to fit, with its own options where the manifest gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    pub target: PathBuf,
    /// The output folder's name; the target's file stem when omitted (made unique).
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub up: Option<String>,
    #[serde(default)]
    pub front: Option<String>,
    #[serde(default)]
    pub seed: Option<u64>,
    /// Ground truth as an ICT-style correspondence CSV over the target's triangles:
    /// the summary then has the fit's score.
    #[serde(default)]
    pub correspondence: Option<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("{path}: {message}")]
    Manifest { path: PathBuf, message: String },
    #[error("--shard {0}: expected I/N with 0 <= I < N, e.g. 0/4")]
    Shard(String),
}

/// The targets of `path`: every `.obj`, `.ply` and `.stl` in a folder (sorted by name), or a manifest,
/// CSV with a header (`target` and any of `name, up, front, seed, correspondence`) or
/// JSON lines (`.jsonl`, one [`Entry`] per line). Relative paths are relative to the
/// manifest's folder. Names are made unique (`-2`, `-3`, … on repeats).
///
/// # Errors
/// [`BatchError::Manifest`] naming the file and line.
pub fn read_targets(path: &Path) -> Result<Vec<Entry>, BatchError> {
    let err = |message: String| BatchError::Manifest {
        path: path.to_path_buf(),
        message,
    };
    let mut entries = if path.is_dir() {
        let mut objs: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| err(e.to_string()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().is_some_and(|x| {
                    ["obj", "ply", "stl"]
                        .iter()
                        .any(|e| x.eq_ignore_ascii_case(e))
                })
            })
            .collect();
        objs.sort();
        objs.into_iter()
            .map(|target| Entry {
                target,
                name: None,
                up: None,
                front: None,
                seed: None,
                correspondence: None,
            })
            .collect()
    } else {
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mut entries: Vec<Entry> = if path.extension().is_some_and(|x| x == "csv") {
            let mut rdr = csv::Reader::from_reader(text.as_bytes());
            rdr.deserialize()
                .enumerate()
                .map(|(i, r)| r.map_err(|e| err(format!("line {}: {e}", i + 2))))
                .collect::<Result<_, _>>()?
        } else {
            text.lines()
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty())
                .map(|(i, l)| {
                    serde_json::from_str(l).map_err(|e| err(format!("line {}: {e}", i + 1)))
                })
                .collect::<Result<_, _>>()?
        };
        for e in &mut entries {
            if e.target.is_relative() {
                e.target = base.join(&e.target);
            }
            if let Some(c) = &mut e.correspondence
                && c.is_relative()
            {
                *c = base.join(&*c);
            }
        }
        entries
    };
    if entries.is_empty() {
        return Err(err(if path.is_dir() {
            "no targets: the folder holds no .obj, .ply or .stl files".into()
        } else {
            "no targets: the manifest lists none".into()
        }));
    }
    let mut seen = std::collections::HashMap::<String, usize>::new();
    for e in &mut entries {
        let stem = e.name.clone().unwrap_or_else(|| {
            e.target
                .file_stem()
                .map_or("target".into(), |s| s.to_string_lossy().into_owned())
        });
        let n = seen.entry(stem.clone()).or_insert(0);
        *n += 1;
        e.name = Some(if *n == 1 { stem } else { format!("{stem}-{n}") });
    }
    Ok(entries)
}

/// `I/N` as (I, N).
///
/// # Errors
/// [`BatchError::Shard`] unless 0 <= I < N.
pub fn parse_shard(s: &str) -> Result<(usize, usize), BatchError> {
    let bad = || BatchError::Shard(s.to_string());
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// The indices shard `i` of `n` takes out of `len` entries: every n-th from i, so the
/// shards cover each entry exactly once and stay balanced within one entry.
pub fn shard(len: usize, i: usize, n: usize) -> Vec<usize> {
    (i..len).step_by(n.max(1)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_entry_exactly_once() {
        for len in [0usize, 1, 7, 8, 100] {
            for n in [1usize, 2, 3, 8, 13] {
                let mut all: Vec<usize> = (0..n).flat_map(|i| shard(len, i, n)).collect();
                all.sort_unstable();
                assert_eq!(all, (0..len).collect::<Vec<_>>(), "len {len}, n {n}");
                let sizes: Vec<usize> = (0..n).map(|i| shard(len, i, n).len()).collect();
                let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
                assert!(hi - lo <= 1, "unbalanced {sizes:?}");
            }
        }
    }

    #[test]
    fn shard_specs_are_checked() {
        assert_eq!(parse_shard("2/4").unwrap(), (2, 4));
        for bad in ["4/4", "1", "a/3", "0/0", "-1/3"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }
}
