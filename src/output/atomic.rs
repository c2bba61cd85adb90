//! Whole-or-nothing file writes: write a temporary file beside the target, flush and fsync it,
//! rename it over the target, fsync the directory.
//!
//! A crash, a full disk or a failing writer then leaves either the old file or the complete
//! new one, never a truncated output that a later analysis would silently read. The
//! temporary file is removed on every error path (and when an [`AtomicFile`] is dropped
//! without being committed). Temporary files still open are listed, so that a process about
//! to exit at once (a second Ctrl-C) can remove them with [`remove_pending_temps`].

use super::limits;
use super::OutputError;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

/// Makes temp names unique within this process; the pid makes them unique across processes.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Temporary files created and not yet renamed or removed.
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while holding the lock leaves a valid list; keep using it.
    PENDING.lock().unwrap_or_else(|e| e.into_inner())
}

fn forget_pending(temp: &Path) {
    let mut p = pending();
    if let Some(i) = p.iter().position(|q| q == temp) {
        p.swap_remove(i);
    }
}

/// Removes every temporary file of an unfinished write in this process, for a process that
/// is about to exit without unwinding (destructors, and so the temp guards, do not run
/// then). Targets are untouched: each holds its previous contents or none.
pub fn remove_pending_temps() {
    for temp in pending().drain(..) {
        let _ = fs::remove_file(&temp);
    }
}

/// Writes `path` whole or not at all: `f` writes the contents into a temporary file in the
/// same directory, which replaces `path` only once `f` returned `Ok` and the data is on disk.
/// Missing parent directories are created. If `f` or any step fails, `path` is left as it
/// was and no temporary file remains.
pub fn write_atomic(
    path: &Path,
    f: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), OutputError> {
    let mut file = AtomicFile::create(path)?;
    f(file.writer()).map_err(|e| OutputError::io(path, "writing", e))?;
    file.commit()
}

/// [`write_atomic`] for contents already in memory.
pub fn write_atomic_bytes(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// A temporary file that becomes `target` on [`commit`](AtomicFile::commit), for writers
/// that stream over a long run (trajectories) rather than in one closure.
pub(crate) struct AtomicFile {
    target: PathBuf,
    file: BufWriter<File>,
    /// Bytes already charged to the output limit (by a streaming writer, as it wrote).
    charged: u64,
    // Declared after `file` so the handle is closed before the guard removes the file
    // (Windows cannot delete an open file).
    guard: TempGuard,
}

/// Removes the temporary file when dropped, unless disarmed after a successful rename.
struct TempGuard {
    temp: PathBuf,
    armed: bool,
}

impl Drop for TempGuard {
    fn drop(&mut self) {
        // Not committed: whatever was written is incomplete, so it must not linger.
        if self.armed {
            let _ = fs::remove_file(&self.temp);
            forget_pending(&self.temp);
        }
    }
}

impl AtomicFile {
    /// Opens a new, uniquely named temporary file in `target`'s directory (creating the
    /// directory if needed). Same directory, because a rename is only atomic within one
    /// file system. Where that fails and a fallback folder is set, the file goes there.
    pub(crate) fn create(target: &Path) -> Result<Self, OutputError> {
        match Self::create_at(target) {
            Ok(f) => Ok(f),
            Err(e) => match limits::fallback_for(target) {
                Some(alt) => {
                    let f = Self::create_at(&alt)?;
                    limits::note_redirect(target, &alt, &e);
                    Ok(f)
                }
                None => Err(e),
            },
        }
    }

    fn create_at(target: &Path) -> Result<Self, OutputError> {
        let name = target
            .file_name()
            .ok_or_else(|| OutputError::new(target, "output path has no file name"))?;
        let dir = parent_dir(target);
        fs::create_dir_all(&dir)
            .map_err(|e| OutputError::io(target, "creating its directory", e))?;
        let pid = std::process::id();
        // A stale temp file from a crashed run with a reused pid could collide: skip ahead.
        for _ in 0..64 {
            let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
            let mut temp_name = std::ffi::OsString::from(".");
            temp_name.push(name);
            temp_name.push(format!(".tmp.{pid}.{n}"));
            let temp = dir.join(temp_name);
            match OpenOptions::new().write(true).create_new(true).open(&temp) {
                Ok(f) => {
                    pending().push(temp.clone());
                    return Ok(Self {
                        target: target.to_path_buf(),
                        file: BufWriter::new(f),
                        charged: 0,
                        guard: TempGuard { temp, armed: true },
                    });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => {
                    return Err(OutputError::io(
                        target,
                        &format!("creating temporary file {}", temp.display()),
                        e,
                    ))
                }
            }
        }
        Err(OutputError::new(
            target,
            "could not find a free temporary file name beside it",
        ))
    }

    /// Where the bytes go until commit.
    pub(crate) fn writer(&mut self) -> &mut BufWriter<File> {
        &mut self.file
    }

    /// Charges `bytes` written (or about to be) to the output limit now, for a writer that
    /// streams over a long run; [`commit`](AtomicFile::commit) charges the rest.
    pub(crate) fn charge(&mut self, bytes: u64) -> Result<(), OutputError> {
        limits::charge(&self.target, bytes)?;
        self.charged += bytes;
        Ok(())
    }

    /// The temporary file the bytes go to until commit.
    pub(crate) fn temp(&self) -> &Path {
        &self.guard.temp
    }

    /// The file this will become.
    pub(crate) fn target(&self) -> &Path {
        &self.target
    }

    /// Flushes, fsyncs and renames the temporary file over the target, then fsyncs the
    /// directory so the rename itself survives a crash. On error the temp file is removed
    /// (by the guard) and the target is untouched.
    pub(crate) fn commit(self) -> Result<(), OutputError> {
        let AtomicFile {
            target,
            file,
            mut guard,
            charged,
        } = self;
        let file = file
            .into_inner()
            .map_err(|e| OutputError::io(&target, "flushing", e.into_error()))?;
        file.sync_all()
            .map_err(|e| OutputError::io(&target, "syncing to disk", e))?;
        let size = file
            .metadata()
            .map_err(|e| OutputError::io(&target, "reading the size of", e))?
            .len();
        limits::charge(&target, size.saturating_sub(charged))?;
        drop(file);
        if let Err(e) = fs::rename(&guard.temp, &target) {
            let e = OutputError::io(
                &target,
                &format!("renaming {} over it", guard.temp.display()),
                e,
            );
            // The bytes are whole in the temporary file: put them where they can go.
            let Some(alt) = limits::fallback_for(&target) else {
                return Err(e);
            };
            let mut copy = Self::create_at(&alt)?;
            // The same bytes, charged once above.
            copy.charged = size;
            let mut src = File::open(&guard.temp)
                .map_err(|e| OutputError::io(&guard.temp, "reopening", e))?;
            io::copy(&mut src, copy.writer()).map_err(|e| OutputError::io(&alt, "writing", e))?;
            copy.commit()?;
            limits::note_redirect(&target, &alt, &e);
            return Ok(());
        }
        guard.armed = false;
        forget_pending(&guard.temp);
        sync_dir(&parent_dir(&target));
        Ok(())
    }
}

/// The directory holding `path` ("." for a bare file name).
fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Best effort: directories can be fsynced on Unix; elsewhere (or on file systems that
/// refuse) the rename is still atomic, just not yet guaranteed durable.
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::testutil::scratch_dir;

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn writes_whole_file_and_leaves_no_temp() {
        let dir = scratch_dir("atomic-ok");
        let path = dir.join("a.txt");
        write_atomic_bytes(&path, b"first").unwrap();
        write_atomic(&path, |w| {
            w.write_all(b"second ")?;
            w.write_all(b"version")
        })
        .unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "second version");
        assert_eq!(entries(&dir), vec!["a.txt".to_string()]);
    }

    #[test]
    fn failing_writer_leaves_target_unchanged_and_no_temp() {
        let dir = scratch_dir("atomic-fail");
        let path = dir.join("data.csv");
        write_atomic_bytes(&path, b"old contents").unwrap();
        let err = write_atomic(&path, |w| {
            // Enough bytes to get past the BufWriter, so a partial temp file really exists.
            w.write_all(&[b'x'; 100_000])?;
            Err(io::Error::other("disk on fire"))
        })
        .unwrap_err();
        assert_eq!(fs::read_to_string(&path).unwrap(), "old contents");
        assert_eq!(entries(&dir), vec!["data.csv".to_string()]);
        assert_eq!(err.path(), path.as_path());
        assert!(err.to_string().contains("disk on fire"), "{err}");
        assert!(err.to_string().contains("data.csv"), "{err}");
    }

    #[test]
    fn failing_writer_creates_no_target() {
        let dir = scratch_dir("atomic-new");
        let path = dir.join("new.bin");
        assert!(write_atomic(&path, |_| Err(io::Error::other("no"))).is_err());
        assert!(entries(&dir).is_empty());
    }

    #[test]
    fn dropped_atomic_file_removes_temp() {
        let dir = scratch_dir("atomic-drop");
        let path = dir.join("traj.xyz");
        {
            let mut f = AtomicFile::create(&path).unwrap();
            f.writer().write_all(&[b'y'; 50_000]).unwrap();
            f.writer().flush().unwrap();
            assert_eq!(entries(&dir).len(), 1, "temp file exists while writing");
        }
        assert!(entries(&dir).is_empty());
    }

    #[test]
    fn creates_missing_parent_directories() {
        let dir = scratch_dir("atomic-mkdir");
        let path = dir.join("run1/plots/x.txt");
        write_atomic_bytes(&path, b"hi").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"hi");
    }

    #[test]
    fn rename_onto_directory_fails_cleanly() {
        let dir = scratch_dir("atomic-dir");
        let path = dir.join("sub");
        fs::create_dir(&path).unwrap();
        fs::write(path.join("keep"), b"k").unwrap();
        let err = write_atomic_bytes(&path, b"data").unwrap_err();
        assert!(err.to_string().contains("sub"), "{err}");
        assert_eq!(entries(&dir), vec!["sub".to_string()]);
    }

    #[test]
    fn path_without_file_name_is_an_error() {
        let err = write_atomic_bytes(Path::new("/"), b"x").unwrap_err();
        assert!(err.reason().contains("no file name"), "{err}");
    }
}
