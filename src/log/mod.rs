//! The MCAP log: its format ([`format`]: channels, schemas, settings; the binary layouts
//! of [`collisions`] and [`snapshot`]), the recorder that writes it ([`writer`], an
//! observer of the run), the container reader that checks every checksum and length
//! ([`container`]), the reader of a finalized log's chunk index ([`index`], for windows
//! and parallel reads) and the reader that streams a log's messages and bookkeeping
//! ([`reader`]). Uses the run's observer types, the engine's view, the physics, the base.
//! Specified in `docs/format.md`.

pub mod collisions;
mod columns;
pub mod container;
pub mod format;
pub mod index;
pub mod reader;
pub mod snapshot;
pub mod writer;

pub use collisions::{CollisionBatch, CollisionRecord};
pub use reader::{end_counts_differ, read_log, read_log_from, Flow, LogMessage, LogSummary, Topic};
pub use snapshot::{Snapshot, SnapshotJoiner};
pub use writer::Recorder;

/// Whether `a` and `b` name the same existing file (an output that would overwrite an
/// input): the same device and inode, so that a hard link, a symbolic link or a
/// bind-mount alias is found as well as the same path. A path that does not exist is no
/// other file.
pub fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(a), Ok(b)) => same_inode(&a, &b),
        _ => false,
    }
}

#[cfg(unix)]
fn same_inode(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

#[cfg(not(unix))]
fn same_inode(_: &std::fs::Metadata, _: &std::fs::Metadata) -> bool {
    false
}

/// Opens the log at `path` for reading. A log that does not exist where its unfinished
/// `NAME.partial` does (a run still writing it, or one killed before it finished) is
/// said so, with the name to give instead.
pub fn open_log(path: &std::path::Path) -> crate::Result<std::fs::File> {
    std::fs::File::open(path).map_err(|error| {
        let partial = crate::output::partial_path(path);
        let error = if error.kind() == std::io::ErrorKind::NotFound && partial.is_file() {
            std::io::Error::new(
                error.kind(),
                format!(
                    "no such file, but {} is beside it: the log of a run still writing it, or \
                     of one that did not finish (`granlog info {}`)",
                    partial.display(),
                    partial.display()
                ),
            )
        } else {
            error
        };
        crate::Error::Io {
            path: path.to_path_buf(),
            error,
        }
    })
}

/// Refuses an `output` that is the file `input` (see [`same_file`]); `what` names the
/// output in the message, `arg` the argument that gave it (`out` for `--out`, or a
/// positional argument's name in capitals, such as `OUTPUT`).
pub fn refuse_same_file(
    input: &std::path::Path,
    output: &std::path::Path,
    what: &str,
    arg: &str,
) -> crate::Result<()> {
    // The output is written under its partial name first: that must not be the input
    // either (`granlog recover NAME.mcap.partial NAME.mcap`).
    let partial = crate::output::partial_path(output);
    if same_file(input, &partial) {
        return Err(crate::Error::argument(
            arg,
            format!(
                "{what} is written as {} first, which is the input: give another output \
                 (e.g. {})",
                partial.display(),
                output.with_extension("recovered.mcap").display()
            ),
        ));
    }
    if same_file(input, output) {
        return Err(crate::Error::argument(
            arg,
            format!(
                "{what} would overwrite {} (the same file{}): give another output",
                input.display(),
                if input == output {
                    ""
                } else {
                    ", under another name"
                }
            ),
        ));
    }
    Ok(())
}
