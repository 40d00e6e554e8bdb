//! Output files written whole or not at all: a file is written under a partial name
//! beside its final one (`NAME.partial`), locked while it is written, and moved to its
//! final name only once complete. So an existing file is replaced only by a complete one
//! (and only with `force`), two programs writing the same output cannot both succeed (the
//! second finds the partial file locked), and a program killed while writing leaves the
//! old file as it was and the partial one beside it, named.
//!
//! An output that already exists and is not a regular file (a device such as
//! `/dev/null`, a pipe) is written directly: there is nothing to replace.

use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Whether another program is writing `path` now: it holds the lock an [`Output`] takes
/// (a run's `NAME.partial` while the run goes on). False where that cannot be told.
pub fn being_written(path: &Path) -> bool {
    File::open(path)
        .map(|f| matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock)))
        .unwrap_or(false)
}

/// Makes the directory `dir` (and its parents) for outputs named by the argument
/// `flag`; a file already at that path is refused in one line naming it (the operating
/// system's words were "File exists").
pub fn make_dir(dir: &Path, flag: &str) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(Error::argument(
            flag,
            format!(
                "{} is a file, not a directory: give a directory to write the files into",
                dir.display()
            ),
        ));
    }
    std::fs::create_dir_all(dir).map_err(|error| Error::Io {
        path: dir.to_path_buf(),
        error,
    })
}

/// What happens to the partial file if the output is dropped without [`Output::commit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnFailure {
    /// Left in place: it holds data worth keeping (a log, for `granlog recover`).
    Keep,
    /// Removed: it can be made again (a table, a picture, a copy).
    Remove,
}

/// An output being written.
#[derive(Debug)]
pub struct Output {
    /// The final name.
    path: PathBuf,
    /// Where the bytes go until [`Output::commit`]; `None` for a device or pipe written
    /// directly.
    partial: Option<PathBuf>,
    file: Option<File>,
    force: bool,
    on_failure: OnFailure,
}

/// The partial name of `path`: `path` with `.partial` appended.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(".partial");
    PathBuf::from(name)
}

impl Output {
    /// Starts writing `path`. Refused at once, before any byte is written: an existing
    /// `path` without `force` (a device or pipe excepted), a directory, an output whose
    /// partial file another program holds, or a partial file left by a killed run
    /// (without `force`: it may hold a log worth recovering).
    pub fn create(path: &Path, force: bool, on_failure: OnFailure) -> Result<Output> {
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |error| Error::Io { path: p, error }
        };
        if let Ok(meta) = std::fs::metadata(path) {
            if meta.is_dir() {
                return Err(Error::argument(
                    "out",
                    format!("{} is a directory; give a file name", path.display()),
                ));
            }
            if !meta.is_file() {
                let file = OpenOptions::new()
                    .write(true)
                    .open(path)
                    .map_err(io(path))?;
                return Ok(Output {
                    path: path.to_path_buf(),
                    partial: None,
                    file: Some(file),
                    force,
                    on_failure,
                });
            }
            if !force {
                return Err(Error::OutputExists(path.to_path_buf()));
            }
        }
        let partial = partial_path(path);
        // Named by the output asked for: its partial name is ours.
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&partial)
            .map_err(io(path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(Error::argument(
                    "out",
                    format!(
                        "another program is writing {} ({} is locked)",
                        path.display(),
                        partial.display()
                    ),
                ))
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(&partial)(e)),
        }
        let left = file.metadata().map_err(io(&partial))?.len();
        if left > 0 && !force && on_failure == OnFailure::Keep {
            return Err(Error::argument(
                "out",
                format!(
                    "{} is what an unfinished run left behind ({left} bytes): recover it \
                     with `granlog recover {} NEW.mcap`, remove it, or pass --force to \
                     overwrite it",
                    partial.display(),
                    partial.display()
                ),
            ));
        }
        file.set_len(0).map_err(io(&partial))?;
        Ok(Output {
            path: path.to_path_buf(),
            partial: Some(partial),
            file: Some(file),
            force,
            on_failure,
        })
    }

    /// The final name.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Where the bytes are written now: the partial file, or the output itself.
    pub fn writing_to(&self) -> &Path {
        self.partial.as_deref().unwrap_or(&self.path)
    }

    /// The file to write (held open, and locked, until [`Output::commit`]).
    pub fn file(&self) -> &File {
        self.file.as_ref().expect("until committed")
    }

    /// A second handle of the file (for a writer that owns one).
    pub fn try_clone_file(&self) -> Result<File> {
        self.file().try_clone().map_err(|error| Error::Io {
            path: self.writing_to().to_path_buf(),
            error,
        })
    }

    /// Syncs the file to the disk and moves it to its final name: over an existing file
    /// only with `force`; without it, an output that appeared meanwhile is left alone
    /// and the error says where the complete file is.
    pub fn commit(mut self) -> Result<()> {
        let file = self.file.take().expect("committed once");
        // A device or pipe: written directly, nothing to sync or move.
        let Some(partial) = self.partial.take() else {
            return Ok(());
        };
        file.sync_all().map_err(|error| Error::Io {
            path: partial.clone(),
            error,
        })?;
        let moved = if self.force {
            std::fs::rename(&partial, &self.path)
        } else {
            // A link fails if the name exists: nothing is replaced behind our back.
            std::fs::hard_link(&partial, &self.path).and_then(|()| std::fs::remove_file(&partial))
        };
        moved.map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                Error::argument(
                    "out",
                    format!(
                        "{} appeared while it was written; the complete file is {}",
                        self.path.display(),
                        partial.display()
                    ),
                )
            } else {
                Error::Io {
                    path: partial.clone(),
                    error: e,
                }
            }
        })?;
        if let Some(dir) = self.path.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            // The rename itself survives a power cut once the directory is synced.
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }
}

impl Drop for Output {
    /// Not committed: the partial file is removed if it may be, or if it is empty (an
    /// error before the first byte); else it stays, named in the error.
    fn drop(&mut self) {
        let Some(partial) = &self.partial else { return };
        let empty = self
            .file
            .as_ref()
            .and_then(|f| f.metadata().ok())
            .is_some_and(|m| m.len() == 0);
        if self.on_failure == OnFailure::Remove || empty {
            self.file = None;
            let _ = std::fs::remove_file(partial);
        }
    }
}

/// Writes `bytes` to `path` whole or not at all (see [`Output`]); a failure removes the
/// partial file.
pub fn write_whole(path: &Path, force: bool, bytes: &[u8]) -> Result<()> {
    let out = Output::create(path, force, OnFailure::Remove)?;
    std::io::Write::write_all(&mut out.file(), bytes).map_err(|error| Error::Io {
        path: out.writing_to().to_path_buf(),
        error,
    })?;
    out.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("granlog-output-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_file_being_written_is_told_from_one_left_behind() {
        let d = dir("being-written");
        let path = d.join("x.log");
        let out = Output::create(&path, false, OnFailure::Keep).unwrap();
        assert!(being_written(&partial_path(&path)));
        drop(out);
        assert!(!being_written(&partial_path(&path)));
        assert!(!being_written(&d.join("missing")));
    }

    #[test]
    fn a_directory_is_made_and_a_file_in_its_place_refused() {
        let d = dir("make-dir");
        let deep = d.join("a").join("b");
        make_dir(&deep, "out").unwrap();
        assert!(deep.is_dir());
        make_dir(&deep, "out").unwrap();
        let file = d.join("f");
        std::fs::write(&file, "x").unwrap();
        let e = make_dir(&file, "csv").unwrap_err().to_string();
        assert!(
            e.contains("--csv") && e.contains("is a file, not a directory"),
            "{e}"
        );
    }

    #[test]
    fn an_existing_file_is_replaced_only_whole_and_only_with_force() {
        let d = dir("replace");
        let p = d.join("a.txt");
        std::fs::write(&p, b"old").unwrap();
        assert!(matches!(
            Output::create(&p, false, OnFailure::Keep),
            Err(Error::OutputExists(_))
        ));
        let out = Output::create(&p, true, OnFailure::Keep).unwrap();
        std::io::Write::write_all(&mut out.file(), b"new, half").unwrap();
        // Not committed yet: the old file is intact.
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        // A second writer of the same output is refused while the first holds it.
        let e = Output::create(&p, true, OnFailure::Keep)
            .unwrap_err()
            .to_string();
        assert!(e.contains("is locked"), "{e}");
        drop(out); // killed: the partial file stays, the old file too
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read(partial_path(&p)).unwrap(), b"new, half");
        // What a killed run left is not overwritten without force (a first run of this
        // name: no old file).
        std::fs::remove_file(&p).unwrap();
        let e = Output::create(&p, false, OnFailure::Keep)
            .unwrap_err()
            .to_string();
        assert!(e.contains("an unfinished run left behind"), "{e}");
        let out = Output::create(&p, true, OnFailure::Keep).unwrap();
        std::io::Write::write_all(&mut out.file(), b"new").unwrap();
        out.commit().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert!(!partial_path(&p).exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_failed_table_leaves_nothing_and_a_device_is_written_directly() {
        let d = dir("remove");
        let p = d.join("t.csv");
        let out = Output::create(&p, false, OnFailure::Remove).unwrap();
        std::io::Write::write_all(&mut out.file(), b"x").unwrap();
        drop(out);
        assert!(!p.exists() && !partial_path(&p).exists());
        write_whole(&p, false, b"a,b\n").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"a,b\n");
        write_whole(Path::new("/dev/null"), false, b"ignored").unwrap();
        let _ = std::fs::remove_dir_all(&d);
    }
}
