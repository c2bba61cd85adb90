//! What a run's outputs may take on disk, and where they go when their folder refuses them.
//!
//! Both are settings of the whole process, made by the command line: library callers and
//! tests that set nothing get no limit and no fallback, so a failed write is an error as
//! before. Every output passes through `AtomicFile` (see `atomic.rs`), which charges its
//! bytes here and asks here for a fallback path, so the rule holds for every file at once.

use std::path::{Component, Path, PathBuf};
use std::sync::Mutex;

use super::OutputError;

/// The most a run writes unless told otherwise: 10 GiB.
pub const DEFAULT_LIMIT: u64 = 10 << 30;

/// The share of the free disk a run may fill.
pub const FREE_SHARE: f64 = 0.9;

/// Overrides [`DEFAULT_LIMIT`], in bytes (the free-disk bound still applies).
pub const LIMIT_VAR: &str = "TPS_DEVS_OUTPUT_LIMIT";

struct Budget {
    limit: u64,
    used: u64,
    /// What to change when the limit is passed (the options that write).
    hint: String,
}

static BUDGET: Mutex<Option<Budget>> = Mutex::new(None);
static FALLBACK: Mutex<Option<PathBuf>> = Mutex::new(None);
static REDIRECTED: Mutex<Vec<(PathBuf, PathBuf)>> = Mutex::new(Vec::new());

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The limit on a run writing into `dir`: [`DEFAULT_LIMIT`] (or `$TPS_DEVS_OUTPUT_LIMIT`) or
/// [`FREE_SHARE`] of the free space there, whichever is smaller.
pub fn disk_limit(dir: &Path) -> u64 {
    let base = std::env::var(LIMIT_VAR)
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(DEFAULT_LIMIT);
    match free_space(dir) {
        Some(free) => base.min((free as f64 * FREE_SHARE) as u64),
        None => base,
    }
}

/// Bytes free to an unprivileged writer on the file system holding `dir` (or its nearest
/// existing ancestor), where the system says.
pub fn free_space(dir: &Path) -> Option<u64> {
    let mut d = dir.to_path_buf();
    while !d.exists() {
        d = match d.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if d == Path::new(".") {
            break;
        }
    }
    statvfs_free(&d)
}

#[cfg(unix)]
fn statvfs_free(d: &Path) -> Option<u64> {
    let s = nix::sys::statvfs::statvfs(d).ok()?;
    Some((s.blocks_available() as u64).saturating_mul(s.fragment_size() as u64))
}

#[cfg(not(unix))]
fn statvfs_free(_: &Path) -> Option<u64> {
    None
}

/// From now on the process's outputs may take `limit` bytes in all; passing it is an error
/// that names `hint` (the options to change).
pub fn set_limit(limit: u64, hint: impl Into<String>) {
    *lock(&BUDGET) = Some(Budget {
        limit,
        used: 0,
        hint: hint.into(),
    });
}

/// Counts `bytes` more written to `path`; an error once the limit would be passed.
pub(crate) fn charge(path: &Path, bytes: u64) -> Result<(), OutputError> {
    let mut b = lock(&BUDGET);
    let Some(b) = b.as_mut() else {
        return Ok(());
    };
    if b.used.saturating_add(bytes) > b.limit {
        return Err(OutputError::new(
            path,
            format!(
                "the run's outputs would pass {} ({} written so far): {}",
                show_bytes(b.limit),
                show_bytes(b.used),
                b.hint
            ),
        ));
    }
    b.used += bytes;
    Ok(())
}

/// A byte count as people read it.
pub fn show_bytes(n: u64) -> String {
    let n = n as f64;
    if n >= (1u64 << 30) as f64 {
        format!("{:.1} GiB", n / (1u64 << 30) as f64)
    } else if n >= (1u64 << 20) as f64 {
        format!("{:.1} MiB", n / (1u64 << 20) as f64)
    } else {
        format!("{:.0} kB", n / 1e3)
    }
}

/// From now on an output that cannot be written where asked goes under `dir` instead (at
/// its own path below it), with a warning on stderr.
pub fn set_fallback(dir: PathBuf) {
    *lock(&FALLBACK) = Some(dir);
}

/// Where `target` goes if it cannot be written, when a fallback is set.
pub(crate) fn fallback_for(target: &Path) -> Option<PathBuf> {
    let dir = lock(&FALLBACK).clone()?;
    let abs = std::path::absolute(target).unwrap_or_else(|_| target.to_path_buf());
    if abs.starts_with(&dir) {
        return None;
    }
    let rel: PathBuf = abs
        .components()
        .filter(|c| matches!(c, Component::Normal(_)))
        .collect();
    Some(dir.join(rel))
}

/// Records that `target` was written to `instead`, and says so.
pub(crate) fn note_redirect(target: &Path, instead: &Path, why: &OutputError) {
    eprintln!("warning: {why}; wrote it to {} instead", instead.display());
    lock(&REDIRECTED).push((target.to_path_buf(), instead.to_path_buf()));
}

/// The outputs written to the fallback folder so far: (asked for, written to).
pub fn redirected() -> Vec<(PathBuf, PathBuf)> {
    lock(&REDIRECTED).clone()
}
