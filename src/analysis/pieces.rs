//! The collision records of a log in a time window, in run order, in pieces of columns,
//! every column filled in (ε derived; t and g replayed at the compact level): what a
//! reader outside the library takes them as (the Python package's
//! `iter_collisions`/`collisions`).
//!
//! A finalized log of format 4 or later is read through its chunk index
//! ([`crate::log::index`]): the window's first chunk is found by its time span, not by a
//! pass, and the chunks are read, checked (CRC), decompressed and decoded on several
//! threads, each taking every `threads`-th group of consecutive chunks; the calling
//! thread puts the groups back in file order. When a record's ε needs the records before
//! it (the TC model) or its t and g need a replay (compact level), that part runs on
//! the calling thread, from the last snapshot before the window on. Any other log (not
//! finalized, cut, an older format) is read in one pass, on two threads (the pass,
//! and the decoding). Both give the same records, bit for bit.
//!
//! Uses the log reader and index, the records' resolver.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};

use crate::config::Config;
use crate::error::{Error, Result};
use crate::log::index::LogIndex;
use crate::log::{read_log, CollisionBatch, Flow, Snapshot, Topic};

use super::records::Resolver;
use super::replay::{start_config, Mismatch};

/// Collision records of consecutive run indices, every column filled in.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Piece {
    /// Run index of each record.
    pub index: Vec<u64>,
    /// The records (`t`, `i`, `j`, `g`, `eps`; `t_corr` too for compact ones).
    pub batch: CollisionBatch,
}

impl Piece {
    fn with_capacity(n: usize) -> Self {
        Piece {
            index: Vec::with_capacity(n),
            batch: CollisionBatch::with_capacity(n),
        }
    }

    /// Records in the piece.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Whether it holds no record.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Decodes one `/collisions` message onto the end.
    fn decode(&mut self, data: &[u8]) -> std::result::Result<(), String> {
        let (first, n) = CollisionBatch::decode_append(data, &mut self.batch)?;
        self.index.extend(first..first + n as u64);
        Ok(())
    }

    /// The records from `at` on, taken off this piece.
    fn split_off(&mut self, at: usize) -> Piece {
        fn tail<T>(v: &mut Vec<T>, at: usize) -> Vec<T> {
            if v.len() > at {
                v.split_off(at)
            } else {
                Vec::new()
            }
        }
        let b = &mut self.batch;
        let index = tail(&mut self.index, at);
        let rest = CollisionBatch {
            first_index: index.first().copied().unwrap_or(b.first_index),
            columns: b.columns,
            t: tail(&mut b.t, at),
            i: tail(&mut b.i, at),
            j: tail(&mut b.j, at),
            g: tail(&mut b.g, at),
            eps: tail(&mut b.eps, at),
            t_corr: tail(&mut b.t_corr, at),
            span: None,
        };
        Piece { index, batch: rest }
    }

    /// Keeps the records with t0 <= t <= t1 (the records are in time order); says
    /// whether a record after t1 was dropped (the window ends in this piece).
    fn keep(&mut self, t0: f64, t1: f64) -> bool {
        let t = &self.batch.t;
        let a = t.partition_point(|&t| t < t0);
        let z = t.partition_point(|&t| t <= t1);
        let past = z < t.len();
        if a == 0 && !past {
            return false;
        }
        fn cut<T>(v: &mut Vec<T>, a: usize, z: usize) {
            if v.len() >= z {
                v.truncate(z);
                v.drain(..a);
            }
        }
        let b = &mut self.batch;
        cut(&mut self.index, a, z);
        cut(&mut b.t, a, z);
        cut(&mut b.i, a, z);
        cut(&mut b.j, a, z);
        cut(&mut b.g, a, z);
        cut(&mut b.eps, a, z);
        cut(&mut b.t_corr, a, z);
        b.span = None;
        if let Some(&first) = self.index.first() {
            b.first_index = first;
        }
        past
    }
}

/// Which records, in pieces of what size, on how many threads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PieceOptions {
    /// Window start (records with t >= t0).
    pub t0: f64,
    /// Window end (records with t <= t1).
    pub t1: f64,
    /// About this many records per piece (the indexed read hands whole chunks of up to
    /// 32 768 records, gathered up to this size).
    pub size: usize,
    /// Decoding threads of an indexed read (at least 1).
    pub threads: usize,
}

impl Default for PieceOptions {
    fn default() -> Self {
        PieceOptions {
            t0: f64::NEG_INFINITY,
            t1: f64::INFINITY,
            size: 1 << 16,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
    }
}

/// Records per chunk at most (8 batches of 4096; docs/format.md §2.4).
const CHUNK_RECORDS: usize = 8 * 4096;

/// Hands `emit` the log's collision records in the window, in run order, in pieces;
/// `emit` returning [`Flow::Stop`] ends the read. A damaged or unfinished log gives the
/// records before its damage and no error (its status is `read_log`'s to tell); a
/// record the log's own rules contradict (a compact log that does not replay) is an
/// error.
pub fn collision_pieces(
    path: &Path,
    options: &PieceOptions,
    mut emit: impl FnMut(Piece) -> Flow,
) -> Result<()> {
    if let Some(index) = LogIndex::open(path)? {
        if let Some(start) = indexed_start(path, &index, options.t0)? {
            return indexed(path, &index, start, options, &mut emit);
        }
    }
    in_one_pass(path, options, &mut emit)
}

fn replayed(path: &Path) -> impl Fn(Mismatch) -> Error + '_ {
    move |m| Error::bad_log(path, format!("the log does not replay: {m}"))
}

/// Where an indexed read starts: the first chunk to read and the resolver of the
/// records from there on.
struct Start {
    chunk: usize,
    resolver: Resolver,
}

/// The start of an indexed read of records from `t0` on; `None` when the log cannot be
/// read by its index (a format before 4, whose log times are not the times' bits, or no
/// start chunk).
fn indexed_start(path: &Path, index: &LogIndex, t0: f64) -> Result<Option<Start>> {
    let n = index.chunks.len();
    let Some(first_chunk) = (0..n).find(|&k| index.holds(k, Topic::Run)) else {
        return Ok(None);
    };
    let mut reader = index.reader()?;
    let (mut config, mut format, mut first): (Option<Config>, u64, Option<Snapshot>) =
        (None, 0, None);
    let bad = |e| Error::bad_log(path, e);
    reader.read(first_chunk, true, |m| {
        match m.topic {
            Topic::Run if config.is_none() => {
                format = m.run().map_err(bad)?["format_version"]
                    .as_u64()
                    .unwrap_or(0);
                config = start_config(path, m)?;
            }
            Topic::Snapshots if first.is_none() => first = Some(m.snapshot().map_err(bad)?),
            _ => {}
        }
        Ok(Flow::Continue)
    })?;
    let (Some(config), Some(first)) = (config, first) else {
        return Ok(None);
    };
    if format < 4 {
        return Ok(None);
    }
    let resolver = Resolver::new(&config, &first);
    let end_time = |k: usize| f64::from_bits(index.chunks[k].end_time);
    let after_start = first_chunk + 1;
    if resolver.is_stateless() {
        // Every record of chunk k has t <= its end time: the chunks ending before t0
        // hold none of the window.
        let k = index
            .chunks
            .partition_point(|c| f64::from_bits(c.end_time) < t0);
        return Ok(Some(Start {
            chunk: k.max(after_start),
            resolver,
        }));
    }
    // From the last snapshot strictly before t0 (a snapshot closes its chunk: every
    // record after it is in a later chunk, every record before it at t <= its time).
    let Some(k) = (after_start..n)
        .rev()
        .find(|&k| index.holds(k, Topic::Snapshots) && end_time(k) < t0)
    else {
        return Ok(Some(Start {
            chunk: after_start,
            resolver,
        }));
    };
    let mut snap = None;
    reader.read(k, true, |m| {
        if m.topic == Topic::Snapshots {
            snap = Some(m.snapshot().map_err(bad)?);
        }
        Ok(Flow::Continue)
    })?;
    let snap =
        snap.ok_or_else(|| bad(format!("chunk {k} has no snapshot, its index says it has")))?;
    Ok(Some(Start {
        chunk: k + 1,
        resolver: Resolver::new(&config, &snap),
    }))
}

/// What a decoding thread hands back for one group of chunks.
struct Group {
    piece: Piece,
    /// A batch starting after t1 was seen: no later group is needed.
    past: bool,
    /// The group ended at damage: no later group is to be used.
    damaged: bool,
}

fn indexed(
    path: &Path,
    index: &LogIndex,
    start: Start,
    o: &PieceOptions,
    emit: &mut impl FnMut(Piece) -> Flow,
) -> Result<()> {
    let Start {
        chunk: begin,
        mut resolver,
    } = start;
    let chunks = index.chunks.len().saturating_sub(begin);
    let per_group = (o.size / CHUNK_RECORDS).max(1);
    let groups = chunks.div_ceil(per_group);
    let threads = o.threads.clamp(1, groups.max(1));
    let stateless = resolver.is_stateless();
    // Groups past this one are not needed (the window ended, or damage).
    let last_needed = AtomicUsize::new(usize::MAX);
    std::thread::scope(|scope| -> Result<()> {
        let mut receivers: Vec<Receiver<Result<Group>>> = Vec::with_capacity(threads);
        for w in 0..threads {
            let (tx, rx) = sync_channel::<Result<Group>>(1);
            receivers.push(rx);
            let resolver = stateless.then(|| resolver.clone());
            let last_needed = &last_needed;
            scope.spawn(move || {
                let mut reader = match index.reader() {
                    Ok(r) => r,
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        return;
                    }
                };
                let mut g = w;
                while g < groups && g <= last_needed.load(Ordering::Relaxed) {
                    let from = begin + g * per_group;
                    let to = (from + per_group).min(index.chunks.len());
                    let group = decode_group(path, &mut reader, from..to, o, resolver.clone());
                    let stop = !matches!(&group, Ok(gr) if !gr.past && !gr.damaged);
                    if tx.send(group).is_err() || stop {
                        return;
                    }
                    g += threads;
                }
            });
        }
        let result = (|| {
            for g in 0..groups {
                let Ok(group) = receivers[g % threads].recv() else {
                    break;
                };
                let Group {
                    mut piece,
                    past,
                    damaged,
                } = group?;
                if !stateless {
                    resolver.resolve(&mut piece.batch).map_err(replayed(path))?;
                }
                let past = piece.keep(o.t0, o.t1) || past;
                // Pieces smaller than a chunk: the group cut into them.
                let mut rest = Some(piece);
                while let Some(mut p) = rest.take() {
                    if p.len() > o.size {
                        rest = Some(p.split_off(o.size.max(1)));
                    }
                    if !p.is_empty() && emit(p) == Flow::Stop {
                        return Ok(());
                    }
                }
                if past || damaged {
                    break;
                }
            }
            Ok(())
        })();
        last_needed.store(0, Ordering::Relaxed);
        drop(receivers); // the threads' sends fail: they end
        result
    })
}

/// Decodes the collision batches of chunks `range` into one piece (ε derived here when
/// `resolver` is given: the law needs nothing but each record's g). Batches wholly
/// before t0 are skipped when it is; the group ends at the first batch wholly after t1.
fn decode_group(
    path: &Path,
    reader: &mut crate::log::index::IndexedReader<'_>,
    range: std::ops::Range<usize>,
    o: &PieceOptions,
    mut resolver: Option<Resolver>,
) -> Result<Group> {
    let mut piece = Piece::with_capacity(range.len() * CHUNK_RECORDS);
    let (mut past, mut damaged) = (false, false);
    let mut failed = None;
    for k in range {
        let read = reader.read(k, false, |m| {
            if m.topic != Topic::Collisions {
                return Ok(Flow::Continue);
            }
            let head = match CollisionBatch::peek(m.data) {
                Ok(h) => h,
                Err(e) => {
                    failed = Some(e);
                    return Ok(Flow::Stop);
                }
            };
            if let Some((first, last)) = head.span {
                if first > o.t1 {
                    past = true;
                    return Ok(Flow::Stop);
                }
                if resolver.is_some() && last < o.t0 {
                    return Ok(Flow::Continue);
                }
            }
            let from = piece.len();
            if let Err(e) = piece.decode(m.data) {
                failed = Some(e);
                return Ok(Flow::Stop);
            }
            if let Some(r) = resolver.as_mut() {
                // Stateless: cannot fail (no ids to check, no replay).
                let _ = r.resolve_from(&mut piece.batch, from);
            }
            Ok(Flow::Continue)
        });
        if let Some(e) = failed {
            return Err(Error::bad_log(path, e));
        }
        if read.is_err() {
            // A damaged chunk: the records before it are given, as a pass would.
            damaged = true;
            break;
        }
        if past {
            break;
        }
    }
    Ok(Group {
        piece,
        past,
        damaged,
    })
}

/// What the pass hands the decoding side.
enum Raw {
    /// The run's config, from the start message.
    Config(Box<Config>),
    /// The log's first snapshot, where the records' derived columns start from.
    First(Box<Snapshot>),
    /// A `/collisions` message.
    Batch(Vec<u8>),
}

/// The read of a log without a usable index: one pass on a thread of its own (CRCs,
/// decompression, the log's own checks), decoding on the calling thread.
fn in_one_pass(path: &Path, o: &PieceOptions, emit: &mut impl FnMut(Piece) -> Flow) -> Result<()> {
    let (raw_tx, raw_rx) = sync_channel::<Raw>(64);
    let (t0, t1) = (o.t0, o.t1);
    std::thread::scope(|scope| {
        let reader = scope.spawn(move || {
            // Batches before the window can be skipped only when a record's ε follows
            // from its own g (no TC model) and the log stores its times (not compact).
            let mut skip_early = false;
            let mut started = false;
            read_log(path, |m| {
                let bad = |e| Error::bad_log(path, e);
                let sent = match m.topic {
                    Topic::Run => match start_config(path, m)? {
                        Some(c) => {
                            skip_early = c.restitution.tc().is_none()
                                && c.record.collisions == crate::config::CollisionLevel::Full;
                            raw_tx.send(Raw::Config(Box::new(c)))
                        }
                        None => Ok(()),
                    },
                    Topic::Snapshots if !started => {
                        started = true;
                        raw_tx.send(Raw::First(Box::new(m.snapshot().map_err(bad)?)))
                    }
                    Topic::Collisions => {
                        if skip_early && t0 > f64::NEG_INFINITY {
                            let head = CollisionBatch::peek(m.data).map_err(bad)?;
                            if head.span.is_some_and(|(_, last)| last < t0) {
                                return Ok(Flow::Continue);
                            }
                        }
                        raw_tx.send(Raw::Batch(m.data.to_vec()))
                    }
                    _ => Ok(()),
                };
                // The decoding side hung up (past the window, or the caller stopped).
                Ok(if sent.is_ok() {
                    Flow::Continue
                } else {
                    Flow::Stop
                })
            })
        });
        let decoded = (|| -> Result<()> {
            let size = o.size.max(1);
            let mut piece = Piece::with_capacity(size + 4096);
            let mut config = None;
            let mut resolver: Option<Resolver> = None;
            let bad = |e| Error::bad_log(path, e);
            for raw in raw_rx.iter() {
                let data = match raw {
                    Raw::Config(c) => {
                        config = Some(*c);
                        continue;
                    }
                    Raw::First(snap) => {
                        resolver = config.as_ref().map(|c| Resolver::new(c, &snap));
                        continue;
                    }
                    Raw::Batch(data) => data,
                };
                let resolver = resolver
                    .as_mut()
                    .ok_or_else(|| bad("collision records before the first snapshot".into()))?;
                let from = piece.len();
                // The span of this batch alone (a compact batch's replay is checked
                // against it).
                piece.batch.span = None;
                piece.decode(&data).map_err(bad)?;
                resolver
                    .resolve_from(&mut piece.batch, from)
                    .map_err(replayed(path))?;
                let past = piece.keep(t0, t1);
                if past || piece.len() >= size {
                    let full = std::mem::replace(&mut piece, Piece::with_capacity(size + 4096));
                    if (!full.is_empty() && emit(full) == Flow::Stop) || past {
                        return Ok(());
                    }
                }
            }
            if !piece.is_empty() {
                emit(piece);
            }
            Ok(())
        })();
        drop(raw_rx);
        // The pass's verdict (damage is no error: what was read is given).
        let read = reader.join().expect("the reading thread does not panic");
        decoded.and(read.map(|_| ()))
    })
}
