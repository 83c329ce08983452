//! Claims on targets, so that several batch runs can share one output folder (an array
//! job given the same share twice, a rerun started before the first ended): a run fits
//! a target only while it holds `OUT/NAME.claim`, made by an exclusive create. The file
//! names the run (host and process id); a claim whose process is gone from this host
//! is stale and is taken over by renaming it away first, which only one run can do.
//! A claim is released (removed) when its holder is dropped, after a fit or a failure.

use std::io::Write;
use std::path::{Path, PathBuf};

/// A held claim; dropping it removes the claim file.
#[derive(Debug)]
pub struct Claim {
    path: PathBuf,
}

/// What trying to claim a target gave.
#[derive(Debug)]
pub enum ClaimOutcome {
    /// This run holds the target now; `recovered` names the dead run whose stale claim
    /// it took over.
    Claimed {
        claim: Claim,
        recovered: Option<String>,
    },
    /// Another live run holds it (who, as its claim says).
    Held(String),
}

/// This run, as a claim names it.
fn holder() -> String {
    format!("host={} pid={}", this_host(), std::process::id())
}

/// This machine's name as claims record it ($HOSTNAME, else /etc/hostname).
pub fn this_host() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| std::fs::read_to_string("/etc/hostname").ok())
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Whether the run a claim names is known to be gone: it ran on this host and its
/// process no longer exists (where /proc tells; elsewhere a claim is never stale).
fn is_stale(text: &str) -> bool {
    let field = |key: &str| {
        text.split_whitespace()
            .find_map(|w| w.strip_prefix(key).map(str::to_string))
    };
    match (
        field("host="),
        field("pid=").and_then(|p| p.parse::<u32>().ok()),
    ) {
        (Some(h), Some(pid)) if h == this_host() && Path::new("/proc/self").exists() => {
            !Path::new(&format!("/proc/{pid}")).exists()
        }
        _ => false,
    }
}

/// Tries to claim target `name` in `out`.
///
/// # Errors
/// I/O errors other than the claim being there already.
pub fn claim(out: &Path, name: &str) -> std::io::Result<ClaimOutcome> {
    let path = out.join(format!("{name}.claim"));
    let mut recovered = None;
    for _ in 0..2 {
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(mut f) => {
                writeln!(f, "{}", holder())?;
                return Ok(ClaimOutcome::Claimed {
                    claim: Claim { path },
                    recovered,
                });
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let text = std::fs::read_to_string(&path).unwrap_or_default();
                if !is_stale(&text) {
                    return Ok(ClaimOutcome::Held(text.trim().to_string()));
                }
                // Only one run's rename of the stale claim succeeds; the others find
                // the fresh claim of the one that did on their next try.
                let away = out.join(format!("{name}.claim.stale-{}", std::process::id()));
                if std::fs::rename(&path, &away).is_ok() {
                    let _ = std::fs::remove_file(&away);
                    recovered = Some(text.trim().to_string());
                }
            }
            Err(e) => return Err(e),
        }
    }
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    Ok(ClaimOutcome::Held(text.trim().to_string()))
}

impl Drop for Claim {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claim_is_exclusive_released_on_drop_and_recovered_from_a_dead_run() {
        let dir = tempfile::tempdir().unwrap();
        let ClaimOutcome::Claimed {
            claim: a,
            recovered,
        } = claim(dir.path(), "t").unwrap()
        else {
            panic!("the first claim must succeed");
        };
        assert!(recovered.is_none());
        // This process holds it: a second claim (another run) is refused, naming us.
        match claim(dir.path(), "t").unwrap() {
            ClaimOutcome::Held(who) => {
                assert!(
                    who.contains(&format!("pid={}", std::process::id())),
                    "{who}"
                )
            }
            other => panic!("{other:?}"),
        }
        drop(a);
        assert!(!dir.path().join("t.claim").exists());
        // A claim left by a process that no longer exists on this host is taken over.
        if Path::new("/proc/self").exists() {
            std::fs::write(
                dir.path().join("t.claim"),
                format!("host={} pid=4000000000\n", this_host()),
            )
            .unwrap();
            match claim(dir.path(), "t").unwrap() {
                ClaimOutcome::Claimed { recovered, .. } => {
                    assert!(recovered.unwrap().contains("pid=4000000000"))
                }
                other => panic!("{other:?}"),
            }
        }
        // One from another host is left alone.
        std::fs::write(dir.path().join("u.claim"), "host=elsewhere pid=1\n").unwrap();
        assert!(matches!(
            claim(dir.path(), "u").unwrap(),
            ClaimOutcome::Held(_)
        ));
    }
}
