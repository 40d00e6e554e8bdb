//! The MCAP log: its format, the recorder that writes it, the reader that streams it,
//! the recovery of unfinished logs.

pub mod format;
pub mod reader;
pub mod recover;
pub mod writer;

pub use format::{CollisionBatch, CollisionRecord, Snapshot};
pub use reader::{read_log, read_log_from, Flow, LogMessage, LogSummary, Topic};
pub use writer::Recorder;
