//! Reading a log: one streaming pass over the file, in bounded memory (the read buffer
//! holds one record, and one decompressed chunk at a time; a snapshot is joined from its
//! pieces into one buffer of 60 bytes per disk, handed to the visitor whole). A file that
//! was not finished (no footer, a cut chunk) is read up to the damage, and the summary
//! says so.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::format::*;
use crate::error::{Error, Result};
use crate::observer::{EnergySample, RunEnd};

/// Largest record the reader ever accepts; a larger length field means a damaged file.
const RECORD_LIMIT: usize = 1 << 32;

/// Largest record (or decompressed chunk) accepted in a file of `bytes` bytes: a damaged
/// length field must not make the reader allocate gigabytes for a small file. Records
/// are no longer than the file; decompressed chunks are a few times their compressed
/// size (16 × leaves room for the best-compressing snapshot).
fn record_limit(bytes: u64) -> usize {
    let by_size = bytes.saturating_mul(16).max(64 << 20);
    by_size.min(RECORD_LIMIT as u64) as usize
}

/// The granlog channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// `/run`
    Run,
    /// `/collisions`
    Collisions,
    /// `/energy`
    Energy,
    /// `/snapshots`
    Snapshots,
}

impl Topic {
    fn from_name(name: &str) -> Option<Topic> {
        match name {
            TOPIC_RUN => Some(Topic::Run),
            TOPIC_COLLISIONS => Some(Topic::Collisions),
            TOPIC_ENERGY => Some(Topic::Energy),
            TOPIC_SNAPSHOTS => Some(Topic::Snapshots),
            _ => None,
        }
    }
}

/// One message of a granlog channel, undecoded.
#[derive(Debug, Clone, Copy)]
pub struct LogMessage<'a> {
    /// Its channel.
    pub topic: Topic,
    /// MCAP log time (simulated time in ns).
    pub log_time: u64,
    /// MCAP publish time (for `/collisions`: the last record's time in ns).
    pub publish_time: u64,
    /// The message bytes.
    pub data: &'a [u8],
}

impl LogMessage<'_> {
    /// Decodes a `/collisions` message.
    pub fn collisions(&self) -> std::result::Result<CollisionBatch, String> {
        CollisionBatch::decode(self.data)
    }
    /// Decodes a `/snapshots` message (whole: the reader joins the pieces).
    pub fn snapshot(&self) -> std::result::Result<Snapshot, String> {
        Snapshot::decode(self.data)
    }
    /// Decodes an `/energy` message.
    pub fn energy(&self) -> std::result::Result<EnergySample, String> {
        serde_json::from_slice(self.data).map_err(|e| format!("bad /energy message: {e}"))
    }
    /// Decodes a `/run` message as JSON.
    pub fn run(&self) -> std::result::Result<serde_json::Value, String> {
        serde_json::from_slice(self.data).map_err(|e| format!("bad /run message: {e}"))
    }
}

/// What a visitor wants after one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on reading.
    Continue,
    /// Stop the pass here (the summary then covers what was read).
    Stop,
}

/// What one pass over a log found.
#[derive(Debug, Clone, Default)]
pub struct LogSummary {
    /// The file.
    pub path: PathBuf,
    /// File size in bytes.
    pub bytes: u64,
    /// MCAP header `library` string.
    pub library: String,
    /// The footer and closing magic were read: the MCAP file is complete.
    pub finalized: bool,
    /// Where and why reading stopped early, if it did.
    pub damage: Option<String>,
    /// The MCAP Metadata record `granlog`.
    pub metadata: BTreeMap<String, String>,
    /// The `/run` start message.
    pub start: Option<serde_json::Value>,
    /// The `/run` end message.
    pub end: Option<RunEnd>,
    /// Messages per topic (all topics, including foreign ones).
    pub messages: BTreeMap<String, u64>,
    /// Collision records in this file.
    pub collisions: u64,
    /// Run index of the first record: 0, or where a resumed run took over.
    pub first_collision: u64,
    /// Time of the first and last collision record.
    pub collision_span: Option<(f64, f64)>,
    /// Snapshots.
    pub snapshots: u64,
    /// Energy samples.
    pub samples: u64,
    /// Simulated time span of all granlog messages, from log times (s·1e-9 → sim units).
    pub time_span: Option<(f64, f64)>,
    /// The visitor stopped the pass before the end of the file.
    pub stopped_early: bool,
}

impl LogSummary {
    /// Finalized and carrying its end message: the run finished and the file is whole.
    pub fn complete(&self) -> bool {
        self.finalized && self.end.is_some() && self.damage.is_none() && !self.stopped_early
    }
}

/// Streams the log at `path`, calling `visit` for every message of a granlog channel in
/// file order, until it returns [`Flow::Stop`]. Errors from `visit` stop the pass and are
/// returned. A file that is not
/// MCAP, or an MCAP file from another program, is an error; damage after a valid start is
/// not: the pass ends there and the summary records it.
pub fn read_log(path: &Path, visit: impl FnMut(&LogMessage) -> Result<Flow>) -> Result<LogSummary> {
    let io = |error| Error::Io {
        path: path.to_path_buf(),
        error,
    };
    let file = File::open(path).map_err(io)?;
    let bytes = file.metadata().map_err(io)?.len();
    read_log_from(file, bytes, path, visit)
}

/// [`read_log`] over any byte stream of `bytes` bytes (`path` only names it in errors
/// and the summary): the fuzz target's way in.
pub fn read_log_from(
    mut file: impl Read,
    bytes: u64,
    path: &Path,
    mut visit: impl FnMut(&LogMessage) -> Result<Flow>,
) -> Result<LogSummary> {
    let io = |error| Error::Io {
        path: path.to_path_buf(),
        error,
    };
    let options = LinearReaderOptions::default()
        .with_validate_chunk_crcs(true)
        .with_record_length_limit(record_limit(bytes));
    let mut reader = LinearReader::new_with_options(options);
    let mut summary = LogSummary {
        path: path.to_path_buf(),
        bytes,
        ..Default::default()
    };
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut joiner = SnapshotJoiner::with_limit(record_limit(bytes));
    let mut saw_header = false;
    let mut offset = 0u64;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            Err(e) => {
                if !saw_header {
                    return Err(Error::bad_log(path, format!("not an MCAP file ({e})")));
                }
                summary.damage = Some(format!("{e} after byte {offset}"));
                break;
            }
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let got = file.read(reader.insert(need)).map_err(io)?;
                offset += got as u64;
                reader.notify_read(got);
            }
            LinearReadEvent::Record { opcode, data } => {
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        if !saw_header {
                            return Err(Error::bad_log(path, format!("not an MCAP file ({e})")));
                        }
                        summary.damage = Some(format!("bad record after byte {offset}: {e}"));
                        break;
                    }
                };
                match record {
                    Record::Header(h) => {
                        if h.profile != PROFILE {
                            return Err(Error::bad_log(
                                path,
                                format!(
                                    "an MCAP file from another program (profile '{}', library '{}')",
                                    h.profile, h.library
                                ),
                            ));
                        }
                        saw_header = true;
                        summary.library = h.library;
                    }
                    Record::Channel(c) => {
                        topics.insert(c.id, c.topic);
                    }
                    Record::Metadata(m) if m.name == METADATA_NAME => {
                        summary.metadata = m.metadata;
                    }
                    Record::Footer(_) => summary.finalized = true,
                    Record::Message { header, data } => {
                        let name = topics.get(&header.channel_id).map(String::as_str);
                        let name = name.unwrap_or("<unknown channel>");
                        *summary.messages.entry(name.to_string()).or_default() += 1;
                        let Some(topic) = Topic::from_name(name) else {
                            continue;
                        };
                        let t = header.log_time as f64 * 1e-9;
                        summary.time_span = Some(match summary.time_span {
                            None => (t, t),
                            Some((a, b)) => (a.min(t), b.max(t)),
                        });
                        // A snapshot reaches the visitor whole, once its last piece is in.
                        let data = match topic {
                            Topic::Snapshots => match joiner.add(&data) {
                                Ok(Some(whole)) => whole,
                                Ok(None) => continue,
                                Err(m) => return Err(Error::bad_log(path, m)),
                            },
                            _ => &data,
                        };
                        let msg = LogMessage {
                            topic,
                            log_time: header.log_time,
                            publish_time: header.publish_time,
                            data,
                        };
                        account(&mut summary, &msg).map_err(|m| Error::bad_log(path, m))?;
                        if visit(&msg)? == Flow::Stop {
                            summary.stopped_early = true;
                            break;
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    if !saw_header {
        return Err(Error::bad_log(path, "empty, or not an MCAP file"));
    }
    if let Some((index, joined, total)) = joiner.incomplete() {
        if !summary.stopped_early {
            let what = format!("snapshot {index} ends after {joined} of its {total} disks");
            if summary.finalized && summary.damage.is_none() {
                return Err(Error::bad_log(path, what));
            }
            // A run killed while it wrote a snapshot: the pieces in are of no use.
            summary.damage = Some(match summary.damage.take() {
                Some(cut) => format!("{cut}; {what}"),
                None => what,
            });
        }
    }
    if summary.start.is_none() && summary.damage.is_none() && !summary.stopped_early {
        return Err(Error::bad_log(path, "no /run start message"));
    }
    Ok(summary)
}

/// Updates the summary's counts from one message.
fn account(summary: &mut LogSummary, msg: &LogMessage) -> std::result::Result<(), String> {
    match msg.topic {
        Topic::Collisions => {
            // The header and two times only: visitors that need the columns decode them.
            let head = CollisionBatch::peek(msg.data)?;
            let (first_index, count, span) = (head.first_index, head.count, head.span);
            if let Some((first, last)) = span {
                summary.collision_span = Some(match summary.collision_span {
                    None => (first, last),
                    Some((a, _)) => (a, last),
                });
            }
            let expected = summary.first_collision + summary.collisions;
            if first_index != expected {
                return Err(format!(
                    "collision batch starts at record {first_index}, expected {expected}"
                ));
            }
            summary.collisions += count as u64;
        }
        Topic::Snapshots => summary.snapshots += 1,
        Topic::Energy => summary.samples += 1,
        Topic::Run => {
            let value = msg.run()?;
            match value.get("type").and_then(|t| t.as_str()) {
                Some("start") => {
                    let resumed = value.pointer("/derived/resumed_from/collisions");
                    summary.first_collision = resumed.and_then(|c| c.as_u64()).unwrap_or(0);
                    summary.start = Some(value)
                }
                Some("end") => {
                    summary.end = Some(
                        serde_json::from_value(value)
                            .map_err(|e| format!("bad /run end message: {e}"))?,
                    )
                }
                other => return Err(format!("unknown /run message type {other:?}")),
            }
        }
    }
    Ok(())
}
