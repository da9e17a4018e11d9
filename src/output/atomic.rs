//! Atomic file writes: every output goes to a temporary name in its folder and is renamed into
//! place, alone or together with the files that belong to it (an EXR, its PNG preview and its
//! resume file), so an interrupted or failed write never leaves a half-written file under a
//! final name. A second Ctrl-C removes the temporaries of writes in progress.

use std::path::{Path, PathBuf};

/// Errors writing output files.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot write '{path}': {message}")]
    Write { path: PathBuf, message: String },
}

/// Write a file through a temporary name in the same folder, then rename it into place, so a
/// failed or interrupted write never leaves a half-written file under the final name.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<(), String>) -> Result<(), WriteError> {
    let err = |message: String| WriteError::Write { path: path.to_path_buf(), message };
    let tmp = temporary_for(path)?;
    let guard = Pending::register(&tmp);
    let written = write(&tmp);
    match written {
        Ok(()) => {
            // Inside `write_together`, the rename waits for the group's.
            let ungrouped = GROUP.with(|g| match g.borrow_mut().as_mut() {
                Some(group) => {
                    group.push((guard, path.to_path_buf()));
                    None
                }
                None => Some(guard),
            });
            match ungrouped {
                Some(guard) => rename_into_place(guard, &tmp, path),
                None => Ok(()),
            }
        }
        Err(m) => {
            let mut list = pending();
            guard.finish(&mut list);
            let _ = std::fs::remove_file(&tmp);
            Err(err(m))
        }
    }
}

/// Rename `tmp` to `path`, ending its entry in [`PENDING`]. The rename and the end of the entry
/// happen under the lock, so that `remove_pending_temporaries` sees either the temporary file or
/// the renamed one, never a file it would remove after the rename.
fn rename_into_place(guard: Pending, tmp: &Path, path: &Path) -> Result<(), WriteError> {
    let mut list = pending();
    rename_locked(guard, tmp, path, &mut list)
}

fn rename_locked(
    guard: Pending,
    tmp: &Path,
    path: &Path,
    list: &mut Vec<std::path::PathBuf>,
) -> Result<(), WriteError> {
    guard.finish(list);
    std::fs::rename(tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(tmp);
        WriteError::Write { path: path.to_path_buf(), message: format!("cannot rename from '{}': {e}", tmp.display()) }
    })
}

thread_local! {
    /// The files written inside [`write_together`] on this thread, waiting for their renames.
    static GROUP: std::cell::RefCell<Option<Vec<(Pending, std::path::PathBuf)>>> = const { std::cell::RefCell::new(None) };
}

/// Run `write`, whose [`write_atomically`] calls (on this thread) leave their files under their
/// temporary names, then rename them all into place together, under the lock that
/// [`remove_pending_temporaries`] takes: a process that exits in the middle (a second Ctrl-C)
/// leaves either every previous file or every new one, never a new EXR beside the previous
/// PNG. If `write` fails, none is renamed and the temporary files are removed.
pub fn write_together<T>(write: impl FnOnce() -> Result<T, WriteError>) -> Result<T, WriteError> {
    GROUP.with(|g| *g.borrow_mut() = Some(Vec::new()));
    let result = write();
    let files = GROUP.with(|g| g.borrow_mut().take()).unwrap_or_default();
    let mut list = pending();
    match result {
        Ok(v) => {
            let mut first_error = None;
            for (guard, path) in files {
                let tmp = guard.0.clone().unwrap_or_default();
                if first_error.is_some() {
                    guard.finish(&mut list);
                    let _ = std::fs::remove_file(&tmp);
                } else if let Err(e) = rename_locked(guard, &tmp, &path, &mut list) {
                    first_error = Some(e);
                }
            }
            first_error.map_or(Ok(v), Err)
        }
        Err(e) => {
            for (guard, _) in files {
                let tmp = guard.0.clone().unwrap_or_default();
                guard.finish(&mut list);
                let _ = std::fs::remove_file(&tmp);
            }
            Err(e)
        }
    }
}

/// A temporary file's entry in [`PENDING`] while it is written. Dropped without
/// [`Pending::finish`] (the writer panicked), it takes the entry and the half-written file away.
struct Pending(Option<std::path::PathBuf>);

impl Pending {
    fn register(tmp: &Path) -> Pending {
        pending().push(tmp.to_path_buf());
        Pending(Some(tmp.to_path_buf()))
    }

    /// End the entry, with the list's lock held by the caller.
    fn finish(mut self, list: &mut Vec<std::path::PathBuf>) {
        if let Some(tmp) = self.0.take() {
            list.retain(|p| p != &tmp);
        }
    }
}

impl Drop for Pending {
    fn drop(&mut self) {
        if let Some(tmp) = self.0.take() {
            pending().retain(|p| p != &tmp);
            let _ = std::fs::remove_file(&tmp);
        }
    }
}

/// The temporary files [`write_atomically`] is writing now.
static PENDING: std::sync::Mutex<Vec<std::path::PathBuf>> = std::sync::Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<std::path::PathBuf>> {
    // A writer that panicked left the list as it was: still the right list.
    PENDING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Remove the temporary files being written now, and keep the lock, so that no write renames
/// one into place afterwards: for a process about to exit in the middle of a write (a second
/// Ctrl-C), which then leaves the previous file under each name as it was and no `.tmp` beside
/// it. Returns the guard; the caller exits while holding it.
pub fn remove_pending_temporaries() -> std::sync::MutexGuard<'static, Vec<std::path::PathBuf>> {
    let list = pending();
    for p in list.iter() {
        let _ = std::fs::remove_file(p);
    }
    list
}

/// The temporary name [`write_atomically`] writes `path` through (`.NAME.PID.tmp` beside it),
/// after making `path`'s folder.
fn temporary_for(path: &Path) -> Result<std::path::PathBuf, WriteError> {
    let err = |message: String| WriteError::Write { path: path.to_path_buf(), message };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| err(format!("cannot create folder: {e}")))?;
    }
    let name = path.file_name().ok_or_else(|| err("not a file name".into()))?;
    Ok(path.with_file_name(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id())))
}

/// Check, before a render spends its time, that [`write_atomically`] will be able to write
/// `path`: its folder exists or can be made, a file can be created there (probed through the
/// same temporary name, removed again) and `path` is not a folder. Temporaries that killed runs
/// left beside `path` are removed.
pub fn check_writable(path: &Path) -> Result<(), WriteError> {
    let err = |message: String| WriteError::Write { path: path.to_path_buf(), message };
    if path.is_dir() {
        return Err(err("it is a folder".into()));
    }
    let tmp = temporary_for(path)?;
    // `truncate`, not `create_new`: a run killed mid-write (SIGKILL, the OOM killer) leaves its
    // temporary behind, and a later run can have the same process id.
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&tmp)
        .map_err(|e| err(format!("cannot create a file in its folder: {e}")))?;
    std::fs::remove_file(&tmp).map_err(|e| err(format!("cannot remove the probe '{}': {e}", tmp.display())))?;
    remove_stale_temporaries(path);
    Ok(())
}

/// Remove the temporaries (`.NAME.PID.tmp`) that earlier runs killed in the middle of writing
/// `path` left beside it (SIGKILL, the OOM killer, a lost machine do not let a process clean
/// up): those whose process is gone. One of a live process is its write in progress and stays.
fn remove_stale_temporaries(path: &Path) {
    let (Some(name), Some(dir)) = (path.file_name(), path.parent()) else { return };
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let prefix = format!(".{}.", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let file = file.to_string_lossy();
        let Some(pid) = file.strip_prefix(&prefix).and_then(|rest| rest.strip_suffix(".tmp")) else { continue };
        let Ok(pid) = pid.parse::<u32>() else { continue };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The temporaries of processes that are gone are removed by the next check; those of a
    /// live process (here this one's parent, which is running) and other files stay.
    #[test]
    fn the_temporaries_of_killed_runs_are_removed_before_the_next_write() {
        let dir = std::env::temp_dir().join(format!("ld-stale-tmp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("frame.exr");
        // No process has an id above the kernel's pid_max (at most 2^22).
        let gone = dir.join(".frame.exr.4194400.tmp");
        let live = dir.join(format!(".frame.exr.{}.tmp", std::os::unix::process::parent_id()));
        let other = dir.join(".other.exr.4194400.tmp");
        for f in [&gone, &live, &other] {
            std::fs::write(f, b"half a frame").unwrap();
        }
        check_writable(&path).unwrap();
        assert!(!gone.exists(), "a dead run's temporary stays");
        assert!(live.exists() && other.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_panicking_writer_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("ld-film-panic-{}", std::process::id()));
        let path = dir.join("frame.exr");
        let result = std::panic::catch_unwind(|| {
            write_atomically(&path, |tmp| {
                std::fs::write(tmp, b"half a frame").unwrap();
                panic!("the encoder failed");
            })
        });
        assert!(result.is_err());
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
        assert!(left.is_empty(), "{left:?}");
        assert!(!pending().iter().any(|p| p.starts_with(&dir)));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn files_written_together_replace_the_previous_ones_together() {
        let dir = std::env::temp_dir().join(format!("ld-film-together-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (a, b) = (dir.join("frame.exr"), dir.join("frame.png"));
        std::fs::write(&a, "old a").unwrap();
        std::fs::write(&b, "old b").unwrap();
        let write = |path: &Path, text: &'static str| {
            write_atomically(path, |tmp| std::fs::write(tmp, text).map_err(|e| e.to_string()))
        };
        write_together(|| {
            write(&a, "new a")?;
            assert_eq!(std::fs::read_to_string(&a).unwrap(), "old a", "renamed before the group's end");
            assert!(
                pending().iter().any(|p| p.starts_with(&dir)),
                "the temporary file is not among those a second Ctrl-C removes"
            );
            write(&b, "new b")?;
            assert_eq!(std::fs::read_to_string(&b).unwrap(), "old b");
            Ok(())
        })
        .unwrap();
        assert_eq!(
            (std::fs::read_to_string(&a).unwrap(), std::fs::read_to_string(&b).unwrap()),
            ("new a".into(), "new b".into())
        );
        let failed = write_together(|| {
            write(&a, "newer a")?;
            Err::<(), _>(WriteError::Write { path: b.clone(), message: "disk full".into() })
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new a");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
        assert_eq!(left.len(), 2, "{left:?}");
        assert!(!pending().iter().any(|p| p.starts_with(&dir)));
        // Outside a group each file is renamed at once.
        write(&a, "alone").unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "alone");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn check_writable_makes_the_folder_and_refuses_a_folder() {
        let dir = std::env::temp_dir().join(format!("ld-film-check-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let out = dir.join("sub").join("frame.exr");
        check_writable(&out).unwrap();
        assert!(dir.join("sub").is_dir() && !out.exists());
        assert_eq!(std::fs::read_dir(dir.join("sub")).unwrap().count(), 0, "no probe left behind");
        // A temporary a killed run with this process id left behind does not block the probe.
        let stale = dir.join("sub").join(format!(".frame.exr.{}.tmp", std::process::id()));
        std::fs::write(&stale, b"left by a killed run").unwrap();
        check_writable(&out).unwrap();
        std::fs::create_dir_all(&out).unwrap();
        let e = check_writable(&out).unwrap_err().to_string();
        assert!(e.contains("frame.exr") && e.contains("folder"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
