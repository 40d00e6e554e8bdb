//! The MCAP log: its format, the recorder that writes it, the reader that streams it,
//! the recovery of unfinished logs.

pub mod format;
pub mod reader;
pub mod recover;
pub mod snapshot;
pub mod writer;

pub use format::{CollisionBatch, CollisionRecord, Snapshot, SnapshotJoiner};
pub use reader::{read_log, read_log_from, Flow, LogMessage, LogSummary, Topic};
pub use writer::Recorder;

/// Whether `a` and `b` name the same existing file (an output that would overwrite an
/// input). A path that does not exist is no other file.
pub fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}
