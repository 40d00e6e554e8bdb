//! Random access to a finalized log through its MCAP summary: the Chunk Index records say
//! where each chunk is, which times it spans and which channels it holds, so a reader can
//! go straight to a time window, or hand the chunks to several threads. Each chunk is
//! read alone with its CRC checked before anything in it is used ([`ChunkReader`]); the
//! summary's CRC is checked when it is read. What only a whole pass can check (the data
//! section's CRC, the counts against the Statistics record, the order across chunks) is
//! [`super::read_log`]'s, so a tool that reports a log's status makes that pass.
//!
//! An unfinalized log (a killed run's, or a cut one) has no summary: [`LogIndex::open`]
//! says so with `None`, and the reader falls back on a pass. Uses the container reader,
//! the reader's message type, the snapshot joiner.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use super::container::{read_summary, ChunkEntry, ChunkReader, Item, Limits, Next};
use super::reader::{record_limit, unknown_layout, Flow, LogMessage, Topic};
use super::snapshot::SnapshotJoiner;
use crate::error::{Error, Result};

/// The chunk index of a finalized log.
#[derive(Debug, Clone)]
pub struct LogIndex {
    path: PathBuf,
    limits: Limits,
    topics: BTreeMap<u16, Topic>,
    /// The chunks, in file order (the schema-and-channel chunk included).
    pub chunks: Vec<ChunkEntry>,
}

impl LogIndex {
    /// The index of the log at `path`; `Ok(None)` when it has no usable summary (not
    /// finalized, cut, or a damaged summary): read it with a pass instead.
    pub fn open(path: &Path) -> Result<Option<LogIndex>> {
        let io = |error| Error::Io {
            path: path.to_path_buf(),
            error,
        };
        let mut file = super::open_log(path)?;
        let bytes = file.metadata().map_err(io)?.len();
        let limits = Limits {
            file: bytes,
            record: record_limit(bytes),
        };
        let Ok(summary) = read_summary(&mut file, limits) else {
            return Ok(None);
        };
        let topics = summary
            .channels
            .iter()
            .filter_map(|(id, name)| Topic::from_name(name).map(|t| (*id, t)))
            .collect();
        Ok(Some(LogIndex {
            path: path.to_path_buf(),
            limits,
            topics,
            chunks: summary.chunks,
        }))
    }

    /// Whether chunk `k` holds messages of `topic`.
    pub fn holds(&self, k: usize, topic: Topic) -> bool {
        self.chunks[k]
            .channels
            .iter()
            .any(|c| self.topics.get(c) == Some(&topic))
    }

    /// A reader of this log's chunks, with a file handle of its own (one per thread).
    pub fn reader(&self) -> Result<IndexedReader<'_>> {
        let file = File::open(&self.path).map_err(|error| Error::Io {
            path: self.path.clone(),
            error,
        })?;
        Ok(IndexedReader {
            index: self,
            file,
            chunks: ChunkReader::new(self.limits),
            joiner: SnapshotJoiner::with_limit(self.limits.record),
        })
    }
}

/// Reads chunks of a [`LogIndex`] one at a time.
pub struct IndexedReader<'a> {
    index: &'a LogIndex,
    file: File,
    chunks: ChunkReader,
    joiner: SnapshotJoiner,
}

impl IndexedReader<'_> {
    /// Calls `visit` for each granlog message of chunk `k`, in file order; a snapshot
    /// reaches it whole (its pieces are all in one chunk), and only when `snapshots` is
    /// set (joining one costs 60 bytes per disk). A damaged chunk is an error naming it,
    /// and none of its messages reaches `visit`.
    pub fn read(
        &mut self,
        k: usize,
        snapshots: bool,
        mut visit: impl FnMut(&LogMessage) -> Result<Flow>,
    ) -> Result<()> {
        let path = &self.index.path;
        let topics = &self.index.topics;
        let joiner = &mut self.joiner;
        let entry = &self.index.chunks[k];
        let read = self
            .chunks
            .read(&mut self.file, entry, |item| -> Result<Next> {
                let Item::Message {
                    channel,
                    log_time,
                    publish_time,
                    data,
                } = item
                else {
                    return Ok(Next::Continue);
                };
                let Some(&topic) = topics.get(&channel) else {
                    return Ok(Next::Continue);
                };
                if let Some(m) = unknown_layout(topic, data) {
                    return Err(Error::bad_log(path, m));
                }
                let data = match topic {
                    Topic::Snapshots if !snapshots => return Ok(Next::Continue),
                    Topic::Snapshots => {
                        match joiner.add(data).map_err(|m| Error::bad_log(path, m))? {
                            Some(whole) => whole,
                            None => return Ok(Next::Continue),
                        }
                    }
                    _ => data,
                };
                let msg = LogMessage {
                    topic,
                    log_time,
                    publish_time,
                    data,
                };
                Ok(match visit(&msg)? {
                    Flow::Continue => Next::Continue,
                    Flow::Stop => Next::Stop,
                })
            })?;
        read.map_err(|why| Error::bad_log(path, why))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::log::read_log;

    fn small_log(dir: &Path) -> PathBuf {
        let mut c = Config {
            n: 300,
            ..Config::default()
        };
        c.stop.until_cpp = Some(60.0);
        c.record.snapshot_every_cpp = Some(20.0);
        let path = dir.join("index.mcap");
        let recorder = crate::log::Recorder::create(&path, true).unwrap();
        crate::run::simulate(&c, &mut (recorder, ()), &crate::run::Control::default()).unwrap();
        path
    }

    #[test]
    fn every_chunk_read_alone_gives_the_pass_s_messages() {
        let dir = std::env::temp_dir().join(format!("granlog-index-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = small_log(&dir);
        let mut pass = Vec::new();
        read_log(&path, |m| {
            pass.push((m.topic, m.log_time, m.data.to_vec()));
            Ok(Flow::Continue)
        })
        .unwrap();
        let index = LogIndex::open(&path)
            .unwrap()
            .expect("a finalized log has an index");
        let mut reader = index.reader().unwrap();
        let mut indexed = Vec::new();
        for k in 0..index.chunks.len() {
            reader
                .read(k, true, |m| {
                    assert!(index.holds(k, m.topic));
                    let c = &index.chunks[k];
                    assert!((c.start_time..=c.end_time).contains(&m.log_time));
                    indexed.push((m.topic, m.log_time, m.data.to_vec()));
                    Ok(Flow::Continue)
                })
                .unwrap();
        }
        assert_eq!(pass.len(), indexed.len());
        assert!(
            pass == indexed,
            "the chunks read alone differ from the pass"
        );

        // A cut log has no index; a flipped byte inside a chunk is named, not used.
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
        assert!(LogIndex::open(&cut).unwrap().is_none());
        let last = index.chunks.last().unwrap();
        let mut flipped = bytes.clone();
        flipped[(last.offset + last.length / 2) as usize] ^= 0x10;
        let bad = dir.join("flipped.mcap");
        std::fs::write(&bad, &flipped).unwrap();
        let index = LogIndex::open(&bad).unwrap().unwrap();
        let e = index
            .reader()
            .unwrap()
            .read(index.chunks.len() - 1, true, |_| {
                panic!("a damaged chunk's message")
            })
            .unwrap_err();
        assert!(
            e.to_string()
                .contains(&format!("chunk at byte {}", last.offset)),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
