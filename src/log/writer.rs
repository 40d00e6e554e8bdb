//! The MCAP recorder: an [`Observer`] that writes the run into one `.mcap` file.
//!
//! The event loop only fills collision batches and encodes snapshots, piece by piece;
//! collision encoding, zstd compression and file writes happen on a second thread
//! ([`LogWriter`]), fed through a bounded channel in event order. Every setting that
//! reaches the bytes is fixed ([`super::format`]): zstd level, one compression thread,
//! the `library` string; message log times are simulated times; chunks are closed after
//! every [`CHUNK_BATCHES`] collision batches and after every snapshot (its last piece),
//! i.e. by simulated events, never by the clock. The same config, seed and version
//! therefore give the same file whatever the thread timing. A killed run loses at most
//! the unclosed chunk and the batches in flight (see [`MAX_UNCLOSED_COLLISIONS`]), and a
//! snapshot it was writing.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

use mcap::records::{MessageHeader, Metadata};

use super::collisions::CollisionBatch;
use super::format::*;
use super::reader::{LogMessage, Topic};
use super::snapshot::Snapshot;
use crate::config::{CollisionLevel, Config};
use crate::error::{Error, Result};
use crate::output::{OnFailure, Output};
use crate::physics::collision::predicted_contact_time;
use crate::physics::geometry::PeriodicBox;
use crate::run::observer::{CollisionEvent, Derived, EnergySample, Observer, RunEnd, StateView};

/// Batches the channel between the event loop and the writer thread holds.
const IN_FLIGHT: usize = 4;

/// Bytes the file's write buffer holds: 256 kB, one write to the file per some 14 000
/// collisions (at 18 bytes each); a larger buffer costs its size in resident memory.
const WRITE_BUFFER: usize = 256 << 10;

/// Upper bound on the collisions a SIGKILL or crash can cost: the unclosed chunk, the
/// batches in the channel and the one being filled, and the one being written.
pub const MAX_UNCLOSED_COLLISIONS: usize = (CHUNK_BATCHES + IN_FLIGHT + 2) * BATCH_SIZE;

/// What the event loop sends to the writer thread.
enum Message {
    Start {
        config: Box<Config>,
        derived: Box<Derived>,
        /// Simulated time of the start (not 0 for a resumed run).
        t: f64,
    },
    Collisions(CollisionBatch),
    Sample(EnergySample),
    /// A piece of a snapshot, encoded, the snapshot's time, and whether it is the last.
    Snapshot(Vec<u8>, f64, bool),
    /// A note for `/log`: its time, Foxglove level, text.
    Log(f64, u8, String),
    Finish(Box<RunEnd>),
}

/// Records one run into one log: the [`Observer`] side, on the event loop's thread.
pub struct Recorder {
    path: PathBuf,
    /// `None` once finished or failed.
    to_writer: Option<SyncSender<Message>>,
    /// Emptied batches coming back for reuse.
    free: Receiver<CollisionBatch>,
    /// Snapshot pieces' buffers coming back for reuse.
    free_pieces: Receiver<Vec<u8>>,
    thread: Option<JoinHandle<Result<()>>>,
    batch: CollisionBatch,
    collisions: u64,
    /// Samples taken after the open batch's last record: sent after that batch unless
    /// another record comes first (a batch's log_time is its last record's, so a sample
    /// sent before a batch must be earlier than the batch's last record).
    held: Vec<Message>,
    /// Warnings said before the run started (about its config), written after the
    /// start message.
    before_start: Vec<String>,
    /// What is recorded of each collision.
    level: CollisionLevel,
    /// The box and σ², for the compact level's predicted times.
    bx: PeriodicBox,
    sigma2: f64,
}

/// Foxglove's log level of a warning.
const WARNING: u8 = 3;

impl Recorder {
    /// Creates the file and starts its writer thread. Without `force` an existing file is
    /// refused (and never touched); with it, it is replaced once the log is finalized
    /// (see [`crate::output`]: until then the log is `PATH.partial`).
    pub fn create(path: &Path, force: bool) -> Result<Self> {
        Self::new(Output::create(path, force, OnFailure::Keep)?)
    }

    /// Records into `output` (made with [`Output::create`] beforehand, so that an
    /// unwritable output is refused before a long set-up); starts the writer thread.
    /// Warnings said about the config before the run (`Config::warnings`): recorded in
    /// `/log` right after the start message, at the start time.
    pub fn with_warnings(mut self, warnings: Vec<String>) -> Self {
        self.before_start = warnings;
        self
    }

    pub fn new(output: Output) -> Result<Self> {
        let path = output.writing_to().to_path_buf();
        let path = path.as_path();
        let writer = LogWriter::create(output)?;
        let (to_writer, from_recorder) = sync_channel(IN_FLIGHT);
        let (give_back, free) = sync_channel(IN_FLIGHT + 2);
        let (give_back_piece, free_pieces) = sync_channel(IN_FLIGHT + 2);
        let thread = std::thread::Builder::new()
            .name("granlog-writer".into())
            .spawn(move || writer.serve(from_recorder, give_back, give_back_piece))
            .map_err(|error| Error::Io {
                path: path.to_path_buf(),
                error,
            })?;
        Ok(Recorder {
            path: path.to_path_buf(),
            to_writer: Some(to_writer),
            free,
            free_pieces,
            thread: Some(thread),
            batch: CollisionBatch::with_capacity(BATCH_SIZE),
            held: Vec::new(),
            before_start: Vec::new(),
            collisions: 0,
            level: CollisionLevel::Full,
            bx: PeriodicBox { l: 1.0 },
            sigma2: 1.0,
        })
    }

    /// The writer thread's result, once it has stopped.
    fn join(&mut self) -> Result<()> {
        self.to_writer = None;
        let recording = |message: String| Error::Recording {
            path: self.path.clone(),
            message,
        };
        match self.thread.take() {
            Some(t) => match t.join() {
                Ok(Ok(())) => Ok(()),
                Ok(Err(Error::Io { error, .. })) => Err(recording(error.to_string())),
                Ok(Err(Error::Mcap { message, .. })) => Err(recording(message)),
                Ok(Err(e)) => Err(e),
                Err(_) => Err(recording("the writer thread panicked".into())),
            },
            None => Err(recording("it already stopped after an error".into())),
        }
    }

    fn send(&mut self, message: Message) -> Result<()> {
        let sent = match &self.to_writer {
            Some(tx) => tx.send(message).is_ok(),
            None => false,
        };
        if sent {
            Ok(())
        } else {
            // The writer stopped: its error says why.
            self.join()?;
            Err(Error::Recording {
                path: self.path.clone(),
                message: "the writer thread stopped early".into(),
            })
        }
    }

    fn send_batch(&mut self) -> Result<()> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let mut next = self
            .free
            .try_recv()
            .unwrap_or_else(|_| CollisionBatch::with_capacity(BATCH_SIZE));
        self.collisions += self.batch.len() as u64;
        next.clear(self.collisions);
        let full = std::mem::replace(&mut self.batch, next);
        self.send(Message::Collisions(full))?;
        self.send_held()
    }

    /// Sends the held samples and notes, in the order they were taken.
    #[cold]
    fn send_held(&mut self) -> Result<()> {
        for m in std::mem::take(&mut self.held) {
            self.send(m)?;
        }
        Ok(())
    }
}

impl Drop for Recorder {
    /// Without [`Observer::finish`] (a panic in the run) the writer closes its chunk and
    /// stops, and the MCAP writer closes the file: it holds everything sent but no end
    /// message, so it is not complete (`granlog recover` gives it one).
    fn drop(&mut self) {
        self.to_writer = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Observer for Recorder {
    fn start(&mut self, config: &Config, derived: &Derived, state: &StateView) -> Result<()> {
        // A resumed run's records continue the run's numbering.
        self.collisions = state.collisions;
        self.batch.clear(state.collisions);
        self.level = config.record.collisions;
        self.bx = PeriodicBox { l: state.l };
        self.sigma2 = config.sigma * config.sigma;
        self.send(Message::Start {
            config: Box::new(config.clone()),
            derived: Box::new(derived.clone()),
            t: state.now,
        })?;
        for w in std::mem::take(&mut self.before_start) {
            self.send(Message::Log(state.now, WARNING, w))?;
        }
        Ok(())
    }

    /// Records a warning in `/log`, at the time it was said; held like a sample (the
    /// open batch may end before it). A failure to send shows at the next event.
    fn warning(&mut self, t: f64, message: &str) {
        let m = Message::Log(t, WARNING, message.to_string());
        if self.batch.is_empty() {
            let _ = self.send(m);
        } else {
            self.held.push(m);
        }
    }

    #[inline]
    fn collision(&mut self, e: &CollisionEvent) -> Result<()> {
        if !self.held.is_empty() {
            self.send_held()?;
        }
        match self.level {
            CollisionLevel::Full => self.batch.push_full(e.t, e.i, e.j, e.g),
            CollisionLevel::Compact => {
                let [a, b] = &e.before;
                let predicted = predicted_contact_time(a, b, &self.bx, self.sigma2);
                let t_corr = e.t.to_bits().wrapping_sub(predicted.to_bits());
                self.batch.push_compact(e.t, e.i, e.j, t_corr);
            }
            CollisionLevel::Off => return Ok(()),
        }
        if self.batch.len() >= BATCH_SIZE {
            self.send_batch()?;
        }
        Ok(())
    }

    fn sample(&mut self, s: &EnergySample) -> Result<()> {
        if self.batch.is_empty() {
            self.send(Message::Sample(s.clone()))
        } else {
            self.held.push(Message::Sample(s.clone()));
            Ok(())
        }
    }

    fn snapshot(&mut self, index: u64, state: &StateView) -> Result<()> {
        // Every collision before the snapshot is in the file before it.
        self.send_batch()?;
        // Piece by piece: the channel's bound holds the recorder to a few pieces in
        // flight, never a whole encoded snapshot.
        let ranges: Vec<_> = super::snapshot::pieces(state.len()).collect();
        for (k, ids) in ranges.iter().enumerate() {
            let mut bytes = self.free_pieces.try_recv().unwrap_or_default();
            Snapshot::encode_state_piece(index, state, ids.clone(), &mut bytes);
            self.send(Message::Snapshot(bytes, state.now, k + 1 == ranges.len()))?;
        }
        Ok(())
    }

    fn finish(&mut self, end: &RunEnd) -> Result<()> {
        self.send_batch()?;
        self.send(Message::Finish(Box::new(end.clone())))?;
        self.join()
    }
}

/// Writes a log from another log's messages, synchronously (for `granlog recover`): the
/// same settings and channels as a recording, the messages given verbatim.
pub struct LogCopy {
    w: LogWriter,
}

impl LogCopy {
    /// Creates the file; without `force` an existing file is refused. Nothing appears
    /// under `path` until [`LogCopy::finish`] (a failed copy leaves nothing).
    pub fn create(path: &Path, force: bool) -> Result<Self> {
        Ok(LogCopy {
            w: LogWriter::create(Output::create(path, force, OnFailure::Remove)?)?,
        })
    }

    /// Writes the MCAP Metadata record `granlog`.
    pub fn metadata(&mut self, metadata: BTreeMap<String, String>) -> Result<()> {
        let result = self.w.writer.write_metadata(&Metadata {
            name: METADATA_NAME.into(),
            metadata,
        });
        result.map_err(|e| self.w.mcap_err(e))
    }

    /// Copies one message verbatim (a snapshot: see [`LogCopy::snapshot`]).
    pub fn message(&mut self, m: &LogMessage) -> Result<()> {
        let channel = match m.topic {
            Topic::Run => self.w.channels.run,
            Topic::Collisions => self.w.channels.collisions,
            Topic::Energy => self.w.channels.energy,
            Topic::Snapshots => self.w.channels.snapshots,
            Topic::Log => self.w.channels.log,
        };
        self.w.write(channel, m.log_time, m.publish_time, m.data)?;
        self.w.after(m.topic)
    }

    /// Writes a collision batch, as the recorder does.
    pub fn batch(&mut self, batch: &CollisionBatch) -> Result<()> {
        self.w.write_batch(batch)?;
        self.w.after(Topic::Collisions)
    }

    /// Writes a snapshot (as the reader gives it: whole) in pieces, as the recorder does.
    pub fn snapshot(&mut self, snap: &Snapshot, log_time: u64) -> Result<()> {
        let mut bytes = Vec::new();
        for ids in super::snapshot::pieces(snap.len()) {
            snap.encode_piece(ids, &mut bytes);
            self.w
                .write(self.w.channels.snapshots, log_time, log_time, &bytes)?;
        }
        self.w.after(Topic::Snapshots)
    }

    /// Writes `end` as the `/run` end message (if given) and finalizes the file.
    pub fn finish(self, end: Option<&RunEnd>) -> Result<()> {
        self.w.finish(end)
    }
}

/// The writer thread's side: owns the MCAP writer and the file.
struct LogWriter {
    /// Where the bytes go (the partial file until the log is finalized).
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// The same file, for syncing it to the disk.
    file: File,
    /// The output, moved to its final name once finalized.
    output: Output,
    channels: Channels,
    buf: Vec<u8>,
    /// Collision batches in the open chunk.
    batches_in_chunk: usize,
    /// Other messages in the open chunk.
    others_in_chunk: usize,
}

#[derive(Clone, Copy)]
struct Channels {
    run: u16,
    collisions: u16,
    energy: u16,
    snapshots: u16,
    log: u16,
}

impl LogWriter {
    fn create(output: Output) -> Result<Self> {
        let path = output.writing_to();
        let io = |error| Error::Io {
            path: path.to_path_buf(),
            error,
        };
        let file = output.try_clone_file()?;
        let mcap_err = |e: mcap::McapError| mcap_error(path, e);
        let sync_handle = file.try_clone().map_err(io)?;
        let mut writer = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(LIBRARY)
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(ZSTD_LEVEL)
            .compression_threads(0)
            // Chunks are closed by the writer itself, by events (see `serve`).
            .chunk_size(None)
            .create(BufWriter::with_capacity(WRITE_BUFFER, file))
            .map_err(mcap_err)?;
        let none = BTreeMap::new();
        let mut channel = |schema: (&str, &str), schema_encoding, topic, encoding| {
            let id = writer.add_schema(schema.0, schema_encoding, schema.1.as_bytes())?;
            writer.add_channel(id, topic, encoding, &none)
        };
        let channels = (|| {
            Ok::<_, mcap::McapError>(Channels {
                run: channel(RUN_SCHEMA, "jsonschema", TOPIC_RUN, "json")?,
                energy: channel(ENERGY_SCHEMA, "jsonschema", TOPIC_ENERGY, "json")?,
                collisions: channel(
                    COLLISION_SCHEMA,
                    COLUMNS_ENCODING,
                    TOPIC_COLLISIONS,
                    COLUMNS_ENCODING,
                )?,
                snapshots: channel(
                    SNAPSHOT_SCHEMA,
                    COLUMNS_ENCODING,
                    TOPIC_SNAPSHOTS,
                    COLUMNS_ENCODING,
                )?,
                log: channel(LOG_SCHEMA, "jsonschema", TOPIC_LOG, "json")?,
            })
        })()
        .map_err(mcap_err)?;
        Ok(LogWriter {
            path: path.to_path_buf(),
            writer,
            file: sync_handle,
            output,
            channels,
            buf: Vec::with_capacity(BATCH_SIZE * 32 + 16),
            batches_in_chunk: 0,
            others_in_chunk: 0,
        })
    }

    /// Writes the messages in the order they come until `Finish`, or until the
    /// recorder is dropped (then the open chunk is closed and the file left unfinalized).
    /// Emptied batches and snapshot pieces go back through `give_back` and
    /// `give_back_piece`. The first error ends the thread.
    fn serve(
        mut self,
        messages: Receiver<Message>,
        give_back: SyncSender<CollisionBatch>,
        give_back_piece: SyncSender<Vec<u8>>,
    ) -> Result<()> {
        for message in messages {
            match message {
                Message::Start { config, derived, t } => self.write_start(&config, &derived, t)?,
                Message::Collisions(batch) => {
                    self.write_batch(&batch)?;
                    let _ = give_back.try_send(batch);
                    self.after(Topic::Collisions)?;
                }
                Message::Sample(s) => {
                    self.write_json(self.channels.energy, s.t, &s)?;
                    self.after(Topic::Energy)?;
                }
                Message::Log(t, level, message) => {
                    let ns = (t * 1e9).round().clamp(0.0, u64::MAX as f64) as u64;
                    let note = serde_json::json!({
                        "timestamp": {"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000},
                        "level": level, "message": message, "name": "granlog run",
                        "file": "", "line": 0, "t": t,
                    });
                    self.write_json(self.channels.log, t, &note)?;
                    self.after(Topic::Log)?;
                }
                Message::Snapshot(bytes, time, last) => {
                    let t = log_time(time);
                    self.write(self.channels.snapshots, t, t, &bytes)?;
                    let _ = give_back_piece.try_send(bytes);
                    if last {
                        self.after(Topic::Snapshots)?;
                        // What is recorded so far survives a kill; on the disk too.
                        self.file.sync_data().map_err(|error| Error::Io {
                            path: self.path.clone(),
                            error,
                        })?;
                    }
                }
                Message::Finish(end) => return self.finish(Some(&end)),
            }
        }
        self.close_chunk()
    }

    fn mcap_err(&self, e: mcap::McapError) -> Error {
        mcap_error(&self.path, e)
    }

    fn write(&mut self, channel: u16, log_time: u64, publish_time: u64, data: &[u8]) -> Result<()> {
        let header = MessageHeader {
            channel_id: channel,
            sequence: 0,
            log_time,
            publish_time,
        };
        let result = self.writer.write_to_known_channel(&header, data);
        result.map_err(|e| self.mcap_err(e))
    }

    fn write_json(&mut self, channel: u16, t: f64, value: &impl serde::Serialize) -> Result<()> {
        let text = serde_json::to_vec(value).expect("records serialise");
        self.write(channel, log_time(t), log_time(t), &text)
    }

    fn write_batch(&mut self, batch: &CollisionBatch) -> Result<()> {
        let mut buf = std::mem::take(&mut self.buf);
        batch.encode(&mut buf);
        // log_time the last record's, publish_time the first's: no message after the
        // batch is earlier than its log_time (a sample inside its span comes before it).
        let first = log_time(batch.t[0]);
        let last = log_time(*batch.t.last().unwrap());
        let written = self.write(self.channels.collisions, last, first, &buf);
        self.buf = buf;
        written
    }

    /// After a message of `topic`: closes the chunk when the rules say so — every
    /// [`CHUNK_BATCHES`] collision batches, every [`CHUNK_OTHERS`] energy samples (a run
    /// with few collisions still closes chunks), after every snapshot. Events, not the
    /// clock, decide, so the bytes stay the same from run to run.
    fn after(&mut self, topic: Topic) -> Result<()> {
        let due = match topic {
            Topic::Collisions => {
                self.batches_in_chunk += 1;
                self.batches_in_chunk >= CHUNK_BATCHES
            }
            Topic::Energy | Topic::Log => {
                self.others_in_chunk += 1;
                self.others_in_chunk >= CHUNK_OTHERS
            }
            Topic::Snapshots => true,
            Topic::Run => false,
        };
        if due {
            self.close_chunk()
        } else {
            Ok(())
        }
    }

    /// Closes the open chunk and hands the bytes to the operating system.
    fn close_chunk(&mut self) -> Result<()> {
        self.batches_in_chunk = 0;
        self.others_in_chunk = 0;
        let result = self.writer.flush();
        result.map_err(|e| self.mcap_err(e))
    }
}

/// An MCAP writer's error about the file at `path`: an I/O error in the operating
/// system's words ("No space left on device"), which say it best.
fn mcap_error(path: &Path, e: mcap::McapError) -> Error {
    match e {
        mcap::McapError::Io(error) => Error::Io {
            path: path.to_path_buf(),
            error,
        },
        e => Error::Mcap {
            path: path.to_path_buf(),
            message: e.to_string(),
        },
    }
}

#[derive(serde::Serialize)]
struct StartMessage<'a> {
    r#type: &'static str,
    format_version: u32,
    program: &'static str,
    version: &'static str,
    config: &'a Config,
    derived: &'a Derived,
    units: BTreeMap<&'static str, &'static str>,
    rng: &'static str,
}

#[derive(serde::Serialize)]
struct EndMessage<'a> {
    r#type: &'static str,
    #[serde(flatten)]
    end: &'a RunEnd,
}

impl LogWriter {
    fn write_start(&mut self, config: &Config, derived: &Derived, t: f64) -> Result<()> {
        let start = StartMessage {
            r#type: "start",
            format_version: FORMAT_VERSION,
            program: "granlog",
            version: env!("CARGO_PKG_VERSION"),
            config,
            derived,
            units: UNITS.into_iter().collect(),
            rng: crate::rng::RNG_NAME,
        };
        let mut metadata = BTreeMap::new();
        metadata.insert("format_version".into(), FORMAT_VERSION.to_string());
        metadata.insert("program".into(), "granlog".into());
        metadata.insert("version".into(), env!("CARGO_PKG_VERSION").into());
        metadata.insert(
            "config".into(),
            serde_json::to_string(config).expect("config serialises"),
        );
        metadata.insert("seed".into(), config.seed.to_string());
        metadata.insert("law".into(), config.restitution.name().into());
        metadata.insert(
            "units".into(),
            serde_json::to_string(&start.units).expect("units serialise"),
        );
        metadata.insert("rng".into(), crate::rng::RNG_NAME.into());
        let result = self.writer.write_metadata(&Metadata {
            name: METADATA_NAME.into(),
            metadata,
        });
        result.map_err(|e| self.mcap_err(e))?;
        self.write_json(self.channels.run, t, &start)
    }

    /// Writes `end` (if given) as the `/run` end message, finalizes the MCAP file, syncs
    /// it and moves it to its final name.
    fn finish(mut self, end: Option<&RunEnd>) -> Result<()> {
        if let Some(end) = end {
            self.write_json(self.channels.run, end.t, &EndMessage { r#type: "end", end })?;
        }
        let result = self.writer.finish();
        result.map_err(|e| self.mcap_err(e))?;
        let file = self.writer.into_inner();
        file.into_inner().map_err(|error| Error::Io {
            path: self.path.clone(),
            error: error.into_error(),
        })?;
        self.output.commit()
    }
}
