//! Reading a log: one streaming pass over the file, in bounded memory (the read buffer
//! holds one record, and one decompressed chunk at a time; a snapshot is joined from its
//! pieces into one buffer of 60 bytes per disk, handed to the visitor whole). A file that
//! was not finished (no footer, a cut chunk) is read up to the damage, and the summary
//! says so.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use super::collisions::{CollisionBatch, COLLISION_LAYOUT};
use super::container::{read_container, Item, Limits, Next, NotMcap, Statistics};
use super::format::*;
use super::snapshot::{Snapshot, SnapshotJoiner, SNAPSHOT_LAYOUT};
use crate::error::{Error, Result};
use crate::run::observer::{EnergySample, RunEnd};

/// Largest record the reader ever accepts; a larger length field means a damaged file.
const RECORD_LIMIT: usize = 1 << 32;

/// Largest record (or decompressed chunk) accepted in a file of `bytes` bytes: a damaged
/// length field must not make the reader allocate gigabytes for a small file. Records
/// are no longer than the file; decompressed chunks are a few times their compressed
/// size (16 × leaves room for the best-compressing snapshot).
pub(crate) fn record_limit(bytes: u64) -> usize {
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
    /// `/log` (format 4 on)
    Log,
}

impl Topic {
    /// The channel's topic.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Run => TOPIC_RUN,
            Topic::Collisions => TOPIC_COLLISIONS,
            Topic::Energy => TOPIC_ENERGY,
            Topic::Snapshots => TOPIC_SNAPSHOTS,
            Topic::Log => TOPIC_LOG,
        }
    }

    pub(crate) fn from_name(name: &str) -> Option<Topic> {
        match name {
            TOPIC_RUN => Some(Topic::Run),
            TOPIC_COLLISIONS => Some(Topic::Collisions),
            TOPIC_ENERGY => Some(Topic::Energy),
            TOPIC_SNAPSHOTS => Some(Topic::Snapshots),
            TOPIC_LOG => Some(Topic::Log),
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
    /// Not finalized because another program (a run still going) holds the file's
    /// write lock and is writing it now ([`crate::output::being_written`]; only
    /// [`read_log`], which has the file's path, tells).
    pub being_written: bool,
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
    /// What the run said on `/log` (format 4 on): time, level and message, in order.
    pub notes: Vec<(f64, u8, String)>,
    /// Simulated time span of all granlog messages, from their log times.
    pub time_span: Option<(f64, f64)>,
    /// The visitor stopped the pass before the end of the file.
    pub stopped_early: bool,
}

impl LogSummary {
    /// The format version its start message states (0 before it is read).
    pub fn format_version(&self) -> u64 {
        self.start
            .as_ref()
            .and_then(|v| v.get("format_version"))
            .and_then(serde_json::Value::as_u64)
            .unwrap_or(0)
    }

    /// What the log records of each collision, from its start message's config (full
    /// for logs before format 4, which knew no other level).
    pub fn level(&self) -> crate::config::CollisionLevel {
        self.start
            .as_ref()
            .and_then(|v| v.pointer("/config/record/collisions"))
            .and_then(|v| serde_json::from_value(v.clone()).ok())
            .unwrap_or_default()
    }

    /// Finalized and carrying its end message: the run finished and the file is whole.
    pub fn complete(&self) -> bool {
        self.finalized && self.end.is_some() && self.damage.is_none() && !self.stopped_early
    }
}

/// Streams the log at `path`, calling `visit` for every message of a granlog channel in
/// file order, until it returns [`Flow::Stop`]. Errors from `visit` stop the pass and are
/// returned. A file that is not MCAP, or an MCAP file from another program, is an error;
/// damage after a valid start is not: the pass ends there and the summary records it.
/// Damage is anything the container does not vouch for (see [`super::container`]: a cut,
/// a checksum that fails, bytes after the end) and anything the log's own bookkeeping
/// contradicts: a collision batch out of sequence, a second start or end message, a
/// message after the end, an end message whose counts are not what the file holds, a
/// summary whose message counts are not the data's. A visitor never sees a message of a
/// chunk whose checksum failed.
pub fn read_log(path: &Path, visit: impl FnMut(&LogMessage) -> Result<Flow>) -> Result<LogSummary> {
    let io = |error| Error::Io {
        path: path.to_path_buf(),
        error,
    };
    let file = super::open_log(path)?;
    let meta = file.metadata().map_err(io)?;
    if meta.is_dir() {
        return Err(Error::bad_log(path, "a directory, not a file"));
    }
    let mut summary = read_log_from(file, meta.len(), path, visit)?;
    summary.being_written = !summary.finalized && crate::output::being_written(path);
    Ok(summary)
}

/// [`read_log`] over any byte stream of `bytes` bytes (`path` only names it in errors
/// and the summary): the fuzz target's way in.
pub fn read_log_from(
    file: impl Read,
    bytes: u64,
    path: &Path,
    mut visit: impl FnMut(&LogMessage) -> Result<Flow>,
) -> Result<LogSummary> {
    let mut summary = LogSummary {
        path: path.to_path_buf(),
        bytes,
        ..Default::default()
    };
    let limits = Limits {
        file: bytes,
        record: record_limit(bytes),
    };
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut per_channel: BTreeMap<u16, u64> = BTreeMap::new();
    let mut statistics: Option<Statistics> = None;
    let mut joiner = SnapshotJoiner::with_limit(record_limit(bytes));
    let mut granlog = false;
    // Damage found in the messages (the container was fine): the pass ends there.
    let mut damage: Option<String> = None;
    let ended = read_container(file, limits, |item| -> Result<Next> {
        match item {
            Item::Header { profile, library } => {
                if profile != PROFILE {
                    return Err(Error::bad_log(
                        path,
                        format!(
                            "an MCAP file from another program (profile '{profile}', library \
                             '{library}')"
                        ),
                    ));
                }
                granlog = true;
                summary.library = library.to_string();
            }
            Item::Channel { id, topic, .. } => {
                topics.insert(id, topic.to_string());
            }
            Item::Schema { .. } => {}
            Item::Metadata { name, map } => {
                if name == METADATA_NAME {
                    summary.metadata = map;
                }
            }
            Item::Statistics(s) => statistics = Some(s),
            Item::Message {
                channel,
                log_time,
                publish_time,
                data,
            } => {
                *per_channel.entry(channel).or_default() += 1;
                let name = topics.get(&channel).map(String::as_str);
                let name = name.unwrap_or("<unknown channel>");
                *summary.messages.entry(name.to_string()).or_default() += 1;
                let Some(topic) = Topic::from_name(name) else {
                    return Ok(Next::Continue);
                };
                // A layout this version cannot read is not damage: the log is newer.
                if let Some(m) = unknown_layout(topic, data) {
                    return Err(Error::bad_log(path, m));
                }
                // A snapshot reaches the visitor whole, once its last piece is in.
                let data = match topic {
                    Topic::Snapshots => match joiner.add(data) {
                        Ok(Some(whole)) => whole,
                        Ok(None) => return Ok(Next::Continue),
                        Err(m) => {
                            damage = Some(m);
                            return Ok(Next::Stop);
                        }
                    },
                    _ => data,
                };
                let msg = LogMessage {
                    topic,
                    log_time,
                    publish_time,
                    data,
                };
                // Another run's start message: the file is a merge of logs, not one run.
                if topic == Topic::Run && summary.start.is_some() {
                    if let Ok(v) = msg.run() {
                        let start = v.get("type").and_then(|t| t.as_str()) == Some("start");
                        if start && Some(&v) != summary.start.as_ref() {
                            return Err(Error::bad_log(
                                path,
                                format!(
                                "it holds more than one run (a second /run start message, seed \
                                 {}; an `mcap merge` of two logs?): granlog reads one run per \
                                 file, keep each run's log apart",
                                v.pointer("/config/seed").map_or("?".into(), |s| s.to_string())
                            ),
                            ));
                        }
                    }
                }
                if let Err(m) = account(&mut summary, &msg) {
                    damage = Some(m);
                    return Ok(Next::Stop);
                }
                // After the start message: the log time's meaning depends on the format.
                let t = time_of_log_time(log_time, summary.format_version());
                summary.time_span = Some(match summary.time_span {
                    None => (t, t),
                    Some((a, b)) => (a.min(t), b.max(t)),
                });
                if visit(&msg)? == Flow::Stop {
                    summary.stopped_early = true;
                    return Ok(Next::Stop);
                }
            }
        }
        Ok(Next::Continue)
    })?;
    let ended = match ended {
        Ok(end) => end,
        Err(NotMcap(why)) => {
            return Err(Error::bad_log(path, format!("not an MCAP file ({why})")));
        }
    };
    if !granlog {
        return Err(Error::bad_log(path, "empty, or not an MCAP file"));
    }
    summary.finalized = ended.finalized;
    summary.damage = damage.or(ended.damage);
    if summary.stopped_early {
        return Ok(summary);
    }
    if summary.damage.is_none() && summary.finalized {
        summary.damage = inconsistency(&summary, statistics.as_ref(), &per_channel, ended.chunks);
    }
    if let Some((index, joined, total)) = joiner.incomplete() {
        // A run killed while it wrote a snapshot: the pieces in are of no use.
        let what = format!("snapshot {index} ends after {joined} of its {total} disks");
        summary.damage = Some(match summary.damage.take() {
            Some(cut) => format!("{cut}; {what}"),
            None => what,
        });
    }
    if summary.start.is_none() && summary.damage.is_none() {
        return Err(Error::bad_log(path, "no /run start message"));
    }
    Ok(summary)
}

/// For a binary channel, a message of a layout version this reader does not know.
pub(crate) fn unknown_layout(topic: Topic, data: &[u8]) -> Option<String> {
    let (what, known) = match topic {
        Topic::Collisions => ("collision batch", 1..=COLLISION_LAYOUT),
        Topic::Snapshots => ("snapshot", 1..=SNAPSHOT_LAYOUT),
        _ => return None,
    };
    let version = u32::from_le_bytes(data.get(..4)?.try_into().ok()?);
    (!known.contains(&version)).then(|| {
        format!(
            "{what} layout version {version}, expected {} to {}: written by a newer granlog?",
            known.start(),
            known.end()
        )
    })
}

/// What a finalized file says of itself that its data does not bear out: the end
/// message's counts, the summary's message and chunk counts.
/// The end message's counts (collisions, snapshots, energy samples) against what the
/// log holds: the first that differs, in words.
pub fn end_counts_differ(s: &LogSummary, end: &RunEnd) -> Option<String> {
    // A log without collision records holds none, whatever the run counted.
    let off = s.level() == crate::config::CollisionLevel::Off;
    let held = [
        (
            "collision records",
            if off { 0 } else { end.collisions },
            if off {
                s.collisions
            } else {
                s.first_collision + s.collisions
            },
        ),
        ("snapshots", end.snapshots, s.snapshots),
        ("energy samples", end.samples, s.samples),
    ];
    let (what, said, held) = held.into_iter().find(|(_, said, held)| said != held)?;
    Some(format!(
        "the end message counts {said} {what}, the log holds {held}"
    ))
}

fn inconsistency(
    s: &LogSummary,
    statistics: Option<&Statistics>,
    per_channel: &BTreeMap<u16, u64>,
    chunks: u32,
) -> Option<String> {
    if let Some(m) = s.end.as_ref().and_then(|end| end_counts_differ(s, end)) {
        return Some(m);
    }
    let stats = statistics?;
    let messages: u64 = per_channel.values().sum();
    if stats.message_count != messages || &stats.channel_message_counts != per_channel {
        return Some(format!(
            "the summary counts {} messages ({:?} by channel), the data holds {messages} \
             ({per_channel:?})",
            stats.message_count, stats.channel_message_counts
        ));
    }
    (stats.chunk_count != chunks).then(|| {
        format!(
            "the summary counts {} chunks, the data holds {chunks}",
            stats.chunk_count
        )
    })
}

/// Updates the summary's counts from one message; `Err` says what in the log's own
/// bookkeeping the message contradicts.
fn account(summary: &mut LogSummary, msg: &LogMessage) -> std::result::Result<(), String> {
    let format = summary.format_version();
    let at = |t: u64| format!("t = {}", time_of_log_time(t, format));
    if summary.end.is_some() {
        return Err(format!(
            "a {} message after the /run end message ({})",
            msg.topic.name(),
            at(msg.log_time)
        ));
    }
    if summary.start.is_none() && msg.topic != Topic::Run {
        return Err(format!(
            "a {} message before the /run start message",
            msg.topic.name()
        ));
    }
    match msg.topic {
        Topic::Collisions => {
            // The header and two times only: visitors that need the columns decode them.
            let head = CollisionBatch::peek(msg.data)?;
            let (first_index, count, span) = (head.first_index, head.count, head.span);
            let expected = summary.first_collision + summary.collisions;
            if first_index != expected {
                return Err(format!(
                    "collision batch starts at record {first_index}, expected {expected}"
                ));
            }
            if let Some((first, last)) = span {
                summary.collision_span = Some(match summary.collision_span {
                    None => (first, last),
                    Some((a, _)) => (a, last),
                });
            }
            summary.collisions += count as u64;
        }
        Topic::Snapshots => summary.snapshots += 1,
        Topic::Energy => summary.samples += 1,
        Topic::Log => {
            let v: serde_json::Value =
                serde_json::from_slice(msg.data).map_err(|e| format!("bad /log message: {e}"))?;
            let (Some(t), Some(level), Some(text)) = (
                v.get("t").and_then(serde_json::Value::as_f64),
                v.get("level").and_then(serde_json::Value::as_u64),
                v.get("message").and_then(serde_json::Value::as_str),
            ) else {
                return Err("bad /log message: t, level or message missing".into());
            };
            summary
                .notes
                .push((t, level.min(5) as u8, text.to_string()));
        }
        Topic::Run => {
            let value = msg.run()?;
            match value.get("type").and_then(|t| t.as_str()) {
                Some("start") if summary.start.is_some() => {
                    return Err("a second /run start message".into())
                }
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
