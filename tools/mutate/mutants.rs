//! Mutants of granlog logs, and the integrity oracle every mutant is held to.
//!
//! Shared, through `#[path]`, by the deterministic test (`tests/mutation.rs`), the fuzz
//! target (`fuzz/fuzz_targets/recover.rs`) and the campaign (`tools/mutate/main.rs`,
//! `granlog-mutate`); it is no part of the library.
//!
//! **The oracle.** For an original log O (recorded fresh) and a mutant M:
//! 1. if the reader calls M complete ([`LogSummary::complete`]) and `verify_log` finds no
//!    mismatch, M's content is O's, or (M's end message saying `stop_reason: recovered`)
//!    a clean prefix of it: its records the first K of O's, its samples and snapshots the
//!    first ones of O's;
//! 2. `recover(M, R)` either refuses in one line, or says M is already complete (only when
//!    it is, and verifies), or writes an R that is complete, verifies, and whose content
//!    is a clean prefix of O's;
//! 3. nothing panics, and every error is one line. (Hangs and allocations beyond the
//!    file's bound are the campaign's to catch: it runs mutants in child processes under
//!    an address-space limit and a time limit.)
//!
//! **Content** is every collision record (its run index, t, i, j, g, ε, bit for bit),
//! every energy sample (every field bit for bit, its grid label included, EXCEPT
//! `events`: the engine's count of executed events depends on the cell grid, not on the
//! collisions, so no reader can recompute it; the verifier only checks that it never
//! decreases and that the end sample's is the end message's), and every snapshot (index,
//! time, collision count and all eight columns, bit for bit). The `/run` messages and
//! the Metadata record are not content: where they can be checked against content the
//! verifier does, and where they cannot (the end message's event counts, the name of the
//! log a run was resumed from) an edit of them changes nothing the oracle compares.
//!
//! **Mutations** ([`Kind`]), each deterministic from a [`Rng`]: byte-level (bit flips,
//! overwrites, truncation, garbage appended, byte ranges deleted or inserted),
//! record-level (top-level MCAP records, chunks first of all, dropped, duplicated or
//! swapped), and message-level edits that keep every CRC valid, written through the
//! `mcap` crate's writer with granlog's own settings ([`write`]; a rewrite with no edit
//! gives the original's bytes back): a message deleted, duplicated or swapped, one field
//! of an energy sample, of the `/run` start or end message or of the Metadata record,
//! one value of a collision batch or of a snapshot (a header field or any column), the
//! first snapshot's positions; and compound mutants: such an edit in a file then left
//! unfinished, cut, or followed by garbage.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use granlog::analysis::recover::{recover, Recovery};
use granlog::analysis::verify::verify_log;
use granlog::log::container::{read_container, Item, Limits, Next};
use granlog::log::format::{LIBRARY, ZSTD_LEVEL};
use granlog::log::{read_log, CollisionBatch, Flow, LogSummary, Topic};
use granlog::run::observer::{EnergySample, RunEnd, StopReason};

// ---------------------------------------------------------------------------------------
// Randomness

/// The mutations' source of choices: SplitMix64 from a seed (the test and the campaign),
/// or the fuzzer's bytes read as choices (then zeros once they run out).
pub struct Rng {
    state: u64,
    bytes: Option<(Vec<u8>, usize)>,
}

impl Rng {
    /// SplitMix64 seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Rng {
            state: seed,
            bytes: None,
        }
    }

    /// Choices read from `data`, eight bytes at a time.
    pub fn from_bytes(data: &[u8]) -> Self {
        Rng {
            state: 0,
            bytes: Some((data.to_vec(), 0)),
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        if let Some((data, at)) = &mut self.bytes {
            let mut b = [0u8; 8];
            for x in b.iter_mut() {
                *x = data.get(*at).copied().unwrap_or(0);
                *at += 1;
            }
            return u64::from_le_bytes(b);
        }
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (0 if `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }

    /// True with probability `k / n`.
    pub fn chance(&mut self, k: usize, n: usize) -> bool {
        self.below(n) < k
    }

    /// One of `xs` (which must not be empty).
    pub fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[self.below(xs.len())]
    }

    /// `n` random bytes.
    pub fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next_u64() as u8).collect()
    }
}

/// A mutant's seed from the campaign's seed and its number.
pub fn mutant_seed(seed: u64, k: u64) -> u64 {
    let mut r = Rng::new(seed ^ k.wrapping_mul(0xD1B5_4A32_D192_ED03));
    r.next_u64()
}

// ---------------------------------------------------------------------------------------
// Content

/// One collision record as stored, bit for bit, with its run index: full records their
/// t and g; compact ones their time correction (in `t`) and no g (0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record {
    pub index: u64,
    pub t: u64,
    pub i: u32,
    pub j: u32,
    pub g: u64,
}

/// One energy sample, bit for bit, without `events` (see the module doc).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sample {
    pub grid: String,
    pub t: u64,
    pub temperature: u64,
    pub kinetic_energy: u64,
    pub collisions: u64,
    pub collisions_per_particle: u64,
    pub dissipated: u64,
    pub momentum: [u64; 2],
}

impl Sample {
    fn of(s: &EnergySample) -> Self {
        Sample {
            grid: s.grid.clone(),
            t: s.t.to_bits(),
            temperature: s.temperature.to_bits(),
            kinetic_energy: s.kinetic_energy.to_bits(),
            collisions: s.collisions,
            collisions_per_particle: s.collisions_per_particle.to_bits(),
            dissipated: s.dissipated.to_bits(),
            momentum: [s.momentum[0].to_bits(), s.momentum[1].to_bits()],
        }
    }
}

/// One snapshot, bit for bit: index, time, collisions, then the eight columns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Snap {
    pub index: u64,
    pub time: u64,
    pub collisions: u64,
    pub columns: Vec<Vec<u64>>,
}

impl Snap {
    fn of(s: &granlog::log::Snapshot) -> Self {
        let bits = |c: &[f64]| c.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        Snap {
            index: s.index,
            time: s.time.to_bits(),
            collisions: s.collisions,
            columns: vec![
                bits(&s.x),
                bits(&s.y),
                bits(&s.vx),
                bits(&s.vy),
                bits(&s.x_ref),
                bits(&s.y_ref),
                bits(&s.t_ref),
                s.n_coll.iter().map(|&c| c as u64).collect(),
            ],
        }
    }
}

/// What the oracle compares of a log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Content {
    pub records: Vec<Record>,
    pub samples: Vec<Sample>,
    pub snapshots: Vec<Snap>,
}

/// The summary and the content of the log at `path`; `Err` if it cannot be read or one
/// of its messages cannot be decoded.
pub fn read_content(path: &Path) -> Result<(LogSummary, Content), String> {
    let mut c = Content::default();
    let mut failure: Option<String> = None;
    let summary = read_log(path, |m| {
        let step = match m.topic {
            Topic::Collisions => m.collisions().map(|b| {
                c.records.extend((0..b.len()).map(|k| {
                    Record {
                        index: b.first_index + k as u64,
                        t: b.t
                            .get(k)
                            .map_or(b.t_corr.get(k).copied().unwrap_or(0), |t| t.to_bits()),
                        i: b.i[k],
                        j: b.j[k],
                        g: b.g.get(k).map_or(0, |g| g.to_bits()),
                    }
                }))
            }),
            Topic::Energy => m.energy().map(|s| c.samples.push(Sample::of(&s))),
            Topic::Snapshots => m.snapshot().map(|s| c.snapshots.push(Snap::of(&s))),
            Topic::Run => m.run().map(|_| ()),
            // Notes are no part of the content the oracle compares.
            Topic::Log => Ok(()),
        };
        if let Err(e) = step {
            failure = Some(e);
            return Ok(Flow::Stop);
        }
        Ok(Flow::Continue)
    })
    .map_err(|e| e.to_string())?;
    match failure {
        Some(e) => Err(e),
        None => Ok((summary, c)),
    }
}

/// How a log's content stands to the original's.
#[derive(Debug, Clone, PartialEq)]
pub enum Match {
    /// The same content.
    Equal,
    /// A clean prefix: the first records, samples and snapshots, not all.
    Prefix,
    /// Anything else: what differs first.
    Wrong(String),
}

/// Compares `m` with the original `o`; a strict prefix is [`Match::Prefix`] only if
/// `prefix_allowed` (the log says it was recovered), else wrong.
pub fn compare(o: &Content, m: &Content, prefix_allowed: bool) -> Match {
    fn first_difference<T: PartialEq + std::fmt::Debug>(
        what: &str,
        o: &[T],
        m: &[T],
    ) -> Option<String> {
        if m.len() > o.len() {
            return Some(format!("{} {what}, the original has {}", m.len(), o.len()));
        }
        let k = (0..m.len()).find(|&k| o[k] != m[k])?;
        let show = |x: &T| {
            let s = format!("{x:?}");
            s.chars().take(200).collect::<String>()
        };
        Some(format!(
            "{what} {k} differs: {} (original {})",
            show(&m[k]),
            show(&o[k])
        ))
    }
    let diffs = [
        first_difference("records", &o.records, &m.records),
        first_difference("samples", &o.samples, &m.samples),
        first_difference("snapshots", &o.snapshots, &m.snapshots),
    ];
    if let Some(d) = diffs.into_iter().flatten().next() {
        return Match::Wrong(d);
    }
    if m == o {
        return Match::Equal;
    }
    if !prefix_allowed {
        return Match::Wrong(format!(
            "a strict prefix ({} of {} records, {} of {} samples, {} of {} snapshots) that \
             does not say it was recovered",
            m.records.len(),
            o.records.len(),
            m.samples.len(),
            o.samples.len(),
            m.snapshots.len(),
            o.snapshots.len()
        ));
    }
    Match::Prefix
}

// ---------------------------------------------------------------------------------------
// The file's top-level records

/// A top-level record of an MCAP file: bytes `start..end`, opcode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopRecord {
    pub start: usize,
    pub end: usize,
    pub opcode: u8,
}

/// The top-level records after the magic, up to the footer (included; the closing
/// magic is not a record). Stops at the first that does not fit.
pub fn top_records(bytes: &[u8]) -> Vec<TopRecord> {
    let mut out = Vec::new();
    let mut at = 8usize;
    while at + 9 <= bytes.len() {
        let opcode = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
        let Some(end) = (at as u64 + 9)
            .checked_add(len)
            .filter(|&e| e <= bytes.len() as u64)
        else {
            break;
        };
        out.push(TopRecord {
            start: at,
            end: end as usize,
            opcode,
        });
        at = end as usize;
        if opcode == 0x02 {
            break;
        }
    }
    out
}

/// The byte range of a chunk record's compressed records.
pub fn chunk_data(bytes: &[u8], r: &TopRecord) -> Option<std::ops::Range<usize>> {
    if r.opcode != 0x06 {
        return None;
    }
    let body = r.start + 9;
    let name_len = u32::from_le_bytes(bytes.get(body + 28..body + 32)?.try_into().ok()?) as usize;
    let size_at = body + 32 + name_len;
    let size = u64::from_le_bytes(bytes.get(size_at..size_at + 8)?.try_into().ok()?) as usize;
    let start = size_at + 8;
    (start + size <= r.end).then_some(start..start + size)
}

// ---------------------------------------------------------------------------------------
// The log as messages, and the rewriter

/// One message, as the container holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct Msg {
    pub topic: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// A log's records of interest, in file order: what [`write`] needs to write it again.
#[derive(Debug, Clone, PartialEq)]
pub struct Parsed {
    pub profile: String,
    pub library: String,
    /// (id, name, encoding, data).
    pub schemas: Vec<(u16, String, String, Vec<u8>)>,
    /// (schema id, topic, message encoding).
    pub channels: Vec<(u16, String, String)>,
    /// The Metadata records (name, map); granlog writes one, `granlog`.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    pub messages: Vec<Msg>,
}

/// Reads a whole, undamaged log into messages (with the container reader granlog uses).
pub fn parse(bytes: &[u8]) -> Result<Parsed, String> {
    let mut p = Parsed {
        profile: String::new(),
        library: String::new(),
        schemas: Vec::new(),
        channels: Vec::new(),
        metadata: Vec::new(),
        messages: Vec::new(),
    };
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let limits = Limits {
        file: bytes.len() as u64,
        record: 1 << 30,
    };
    let end = read_container::<String>(bytes, limits, |item| {
        match item {
            Item::Header { profile, library } => {
                p.profile = profile.into();
                p.library = library.into();
            }
            Item::Schema {
                id,
                name,
                encoding,
                data,
            } => p
                .schemas
                .push((id, name.into(), encoding.into(), data.to_vec())),
            Item::Channel {
                id,
                schema_id,
                topic,
                encoding,
            } => {
                topics.insert(id, topic.to_string());
                p.channels.push((schema_id, topic.into(), encoding.into()));
            }
            Item::Metadata { name, map } => p.metadata.push((name.into(), map)),
            Item::Message {
                channel,
                log_time,
                publish_time,
                data,
            } => p.messages.push(Msg {
                topic: topics
                    .get(&channel)
                    .cloned()
                    .ok_or_else(|| format!("message on unknown channel {channel}"))?,
                log_time,
                publish_time,
                data: data.to_vec(),
            }),
            Item::Statistics(_) => {}
        }
        Ok(Next::Continue)
    })?;
    match end {
        Ok(e) if e.finalized && e.damage.is_none() => Ok(p),
        Ok(e) => Err(format!("not a whole file: {:?}", e.damage)),
        Err(e) => Err(e.0),
    }
}

/// How [`write`] ends the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Summary and footer, as a finished recording.
    Finished,
    /// The chunks closed, no summary or footer: as a killed writer leaves a file.
    Unfinished,
}

/// For a layout-3 snapshot piece: whether it is its snapshot's last.
fn last_piece(data: &[u8]) -> bool {
    let u32_at = |k: usize| {
        data.get(k..k + 4)
            .map(|b| u32::from_le_bytes(b.try_into().unwrap()) as u64)
    };
    match (u32_at(0), u32_at(4), u32_at(32), u32_at(36)) {
        (Some(3), Some(count), Some(total), Some(first)) => first + count >= total,
        _ => true,
    }
}

/// Writes `p` as granlog's writer does (`src/log/writer.rs`): profile and library
/// string as given, zstd at granlog's level, schemas and channels first, the Metadata
/// before the first message, a chunk closed after every eight `/collisions` messages,
/// every 4096 `/energy` messages and every snapshot's last piece. An unedited parse
/// of a granlog log writes back its very bytes.
pub fn write(p: &Parsed, ending: Ending) -> Vec<u8> {
    let out = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .profile(p.profile.clone())
        .library(p.library.clone())
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(ZSTD_LEVEL)
        .compression_threads(0)
        .chunk_size(None)
        .create(out)
        .expect("an in-memory writer");
    let none = BTreeMap::new();
    // Each channel's schema just before it, as granlog adds them.
    let mut schema_ids = BTreeMap::new();
    let mut channels = BTreeMap::new();
    for (schema, topic, encoding) in &p.channels {
        let id = match schema_ids.get(schema) {
            Some(&id) => id,
            None => match p.schemas.iter().find(|s| s.0 == *schema) {
                Some((_, name, encoding, data)) => {
                    let id = w.add_schema(name, encoding, data).expect("schema");
                    schema_ids.insert(*schema, id);
                    id
                }
                None => 0,
            },
        };
        let channel = w.add_channel(id, topic, encoding, &none).expect("channel");
        channels.entry(topic.clone()).or_insert(channel);
    }
    for (name, map) in &p.metadata {
        w.write_metadata(&mcap::records::Metadata {
            name: name.clone(),
            metadata: map.clone(),
        })
        .expect("metadata");
    }
    let (mut batches, mut others) = (0, 0);
    for m in &p.messages {
        let header = mcap::records::MessageHeader {
            channel_id: channels[&m.topic],
            sequence: 0,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data).expect("message");
        let close = match m.topic.as_str() {
            "/collisions" => {
                batches += 1;
                batches >= 8
            }
            "/energy" => {
                others += 1;
                others >= 4096
            }
            "/snapshots" => last_piece(&m.data),
            _ => false,
        };
        if close {
            w.flush().expect("flush");
            (batches, others) = (0, 0);
        }
    }
    match ending {
        Ending::Finished => {
            w.finish().expect("finish");
            w.into_inner().into_inner()
        }
        Ending::Unfinished => {
            w.flush().expect("flush");
            w.into_inner().into_inner()
        }
    }
}

// ---------------------------------------------------------------------------------------
// Originals

/// An original log and what the mutations need of it.
pub struct Original {
    pub name: String,
    pub bytes: Vec<u8>,
    pub records: Vec<TopRecord>,
    pub parsed: Parsed,
    pub content: Content,
    /// Its end message says it was recovered (then its mutants may be prefixes too).
    pub recovered: bool,
}

impl Original {
    /// Loads the (whole, verifying) log at `path`.
    pub fn load(name: &str, path: &Path) -> Result<Self, String> {
        let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
        let (summary, content) = read_content(path)?;
        if !summary.complete() {
            return Err(format!("{name}: the original is not complete"));
        }
        Ok(Original {
            name: name.to_string(),
            records: top_records(&bytes),
            parsed: parse(&bytes)?,
            content,
            recovered: summary
                .end
                .as_ref()
                .is_some_and(|e| e.stop_reason == StopReason::Recovered),
            bytes,
        })
    }
}

// ---------------------------------------------------------------------------------------
// Mutations

/// The kinds of mutation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    BitFlip,
    Overwrite,
    Truncate,
    Append,
    DeleteRange,
    InsertRange,
    DropRecord,
    DupRecord,
    SwapRecords,
    /// A rewrite with no edit (must be complete, verify, and equal the original).
    Control,
    MsgDelete,
    MsgDup,
    MsgSwap,
    EnergyField,
    StartField,
    EndField,
    MetadataField,
    HeaderField,
    BatchValue,
    SnapshotValue,
    FirstPositions,
    /// A CRC-valid edit, then the file unfinished, cut or with garbage after it.
    Compound,
}

/// Every kind, in the order the reports list them.
pub const KINDS: [Kind; 22] = [
    Kind::BitFlip,
    Kind::Overwrite,
    Kind::Truncate,
    Kind::Append,
    Kind::DeleteRange,
    Kind::InsertRange,
    Kind::DropRecord,
    Kind::DupRecord,
    Kind::SwapRecords,
    Kind::Control,
    Kind::MsgDelete,
    Kind::MsgDup,
    Kind::MsgSwap,
    Kind::EnergyField,
    Kind::StartField,
    Kind::EndField,
    Kind::MetadataField,
    Kind::HeaderField,
    Kind::BatchValue,
    Kind::SnapshotValue,
    Kind::FirstPositions,
    Kind::Compound,
];

impl Kind {
    /// Its name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Kind::BitFlip => "bit-flip",
            Kind::Overwrite => "overwrite",
            Kind::Truncate => "truncate",
            Kind::Append => "append",
            Kind::DeleteRange => "delete-range",
            Kind::InsertRange => "insert-range",
            Kind::DropRecord => "drop-record",
            Kind::DupRecord => "dup-record",
            Kind::SwapRecords => "swap-records",
            Kind::Control => "control",
            Kind::MsgDelete => "msg-delete",
            Kind::MsgDup => "msg-dup",
            Kind::MsgSwap => "msg-swap",
            Kind::EnergyField => "energy-field",
            Kind::StartField => "start-field",
            Kind::EndField => "end-field",
            Kind::MetadataField => "metadata-field",
            Kind::HeaderField => "header-field",
            Kind::BatchValue => "batch-value",
            Kind::SnapshotValue => "snapshot-value",
            Kind::FirstPositions => "first-positions",
            Kind::Compound => "compound",
        }
    }

    /// Whether its mutants keep every CRC valid (a message-level edit).
    pub fn crc_valid(self) -> bool {
        self >= Kind::Control && self != Kind::Compound
    }
}

/// A mutant: its kind, what was done, its bytes.
#[derive(Debug, Clone)]
pub struct Mutant {
    pub kind: Kind,
    pub what: String,
    pub bytes: Vec<u8>,
}

/// A mutant of `o` of kind `kind`, every choice drawn from `rng`.
pub fn mutate(o: &Original, kind: Kind, rng: &mut Rng) -> Mutant {
    let mut bytes = o.bytes.clone();
    let len = bytes.len();
    let what = match kind {
        Kind::BitFlip => {
            let at = byte_target(o, rng);
            let bit = rng.below(8);
            bytes[at] ^= 1 << bit;
            format!("bit {bit} of byte {at} flipped")
        }
        Kind::Overwrite => {
            let at = byte_target(o, rng);
            let most = if rng.chance(1, 4) { 64 } else { 8 };
            let n = 1 + rng.below(most).min(len - at - 1);
            let new = overwrite_bytes(rng, n);
            bytes[at..at + n].copy_from_slice(&new);
            format!(
                "{n} bytes at {at} overwritten with {:02x?}",
                &new[..n.min(8)]
            )
        }
        Kind::Truncate => {
            let cut = rng.below(len);
            bytes.truncate(cut);
            format!("cut to {cut} bytes")
        }
        Kind::Append => {
            let most = if rng.chance(1, 2) { 16 } else { 4096 };
            let n = 1 + rng.below(most);
            let garbage = if rng.chance(1, 4) {
                // A copy of part of the file: plausible records.
                let from = rng.below(len);
                o.bytes[from..(from + n).min(len)].to_vec()
            } else {
                rng.bytes(n)
            };
            bytes.extend_from_slice(&garbage);
            format!("{} bytes appended", garbage.len())
        }
        Kind::DeleteRange => {
            let at = byte_target(o, rng);
            let most = if rng.chance(1, 2) { 16 } else { 4096 };
            let n = 1 + rng.below(most).min(len - at - 1);
            bytes.drain(at..at + n);
            format!("{n} bytes deleted at {at}")
        }
        Kind::InsertRange => {
            let at = byte_target(o, rng);
            let most = if rng.chance(1, 2) { 16 } else { 1024 };
            let n = 1 + rng.below(most);
            let new = if rng.chance(1, 3) {
                let from = rng.below(len);
                o.bytes[from..(from + n).min(len)].to_vec()
            } else {
                rng.bytes(n)
            };
            let k = new.len();
            bytes.splice(at..at, new);
            format!("{k} bytes inserted at {at}")
        }
        Kind::DropRecord | Kind::DupRecord | Kind::SwapRecords => {
            return record_mutant(o, kind, rng);
        }
        Kind::Compound => return compound(o, rng),
        _ => {
            let mut p = o.parsed.clone();
            let what = edit(&mut p, kind, rng);
            return Mutant {
                kind,
                what,
                bytes: write(&p, Ending::Finished),
            };
        }
    };
    Mutant { kind, what, bytes }
}

/// A byte to damage: anywhere, or (half of the time) inside a chunk's compressed data,
/// or (a quarter) in the first bytes of a record, where its opcode, length and header
/// fields are.
fn byte_target(o: &Original, rng: &mut Rng) -> usize {
    let len = o.bytes.len();
    match rng.below(4) {
        0 | 1 => {
            let chunks: Vec<_> = o
                .records
                .iter()
                .filter_map(|r| chunk_data(&o.bytes, r))
                .filter(|c| !c.is_empty())
                .collect();
            if chunks.is_empty() {
                return rng.below(len);
            }
            let c = rng.pick(&chunks).clone();
            c.start + rng.below(c.len())
        }
        2 => {
            let r = *rng.pick(&o.records);
            (r.start + rng.below(64)).min(len - 1)
        }
        _ => rng.below(len),
    }
}

fn overwrite_bytes(rng: &mut Rng, n: usize) -> Vec<u8> {
    match rng.below(4) {
        0 => vec![0; n],
        1 => vec![0xff; n],
        _ => rng.bytes(n),
    }
}

/// Whole top-level records dropped, duplicated or swapped (chunks half of the time).
fn record_mutant(o: &Original, kind: Kind, rng: &mut Rng) -> Mutant {
    let recs = &o.records;
    let chunks: Vec<usize> = (0..recs.len())
        .filter(|&k| recs[k].opcode == 0x06)
        .collect();
    let choose = |rng: &mut Rng| {
        if rng.chance(1, 2) && !chunks.is_empty() {
            *rng.pick(&chunks)
        } else {
            rng.below(recs.len())
        }
    };
    let a = choose(rng);
    let r = recs[a];
    let body = &o.bytes[r.start..r.end];
    let mut bytes = o.bytes.clone();
    let what = match kind {
        Kind::DropRecord => {
            bytes.drain(r.start..r.end);
            format!(
                "record {a} (opcode 0x{:02x} at {}) dropped",
                r.opcode, r.start
            )
        }
        Kind::DupRecord => {
            // After itself, or at another record boundary (the end of the file included).
            let at = if rng.chance(1, 2) {
                r.end
            } else if rng.chance(1, 8) {
                o.bytes.len()
            } else {
                recs[rng.below(recs.len())].start
            };
            bytes.splice(at..at, body.iter().copied());
            format!(
                "record {a} (opcode 0x{:02x} at {}) copied to byte {at}",
                r.opcode, r.start
            )
        }
        _ => {
            let mut b = if rng.chance(1, 2) { a + 1 } else { choose(rng) };
            if b == a || b >= recs.len() {
                b = if a + 1 < recs.len() { a + 1 } else { a - 1 };
            }
            let (x, y) = (recs[a.min(b)], recs[a.max(b)]);
            let mut out = o.bytes[..x.start].to_vec();
            out.extend_from_slice(&o.bytes[y.start..y.end]);
            out.extend_from_slice(&o.bytes[x.end..y.start]);
            out.extend_from_slice(&o.bytes[x.start..x.end]);
            out.extend_from_slice(&o.bytes[y.end..]);
            bytes = out;
            format!(
                "records {} and {} (opcodes 0x{:02x}, 0x{:02x}) swapped",
                a.min(b),
                a.max(b),
                x.opcode,
                y.opcode
            )
        }
    };
    Mutant { kind, what, bytes }
}

/// A CRC-valid edit, then the file left unfinished, cut, or followed by garbage.
fn compound(o: &Original, rng: &mut Rng) -> Mutant {
    let kinds = [
        Kind::EndField,
        Kind::EndField,
        Kind::EnergyField,
        Kind::BatchValue,
        Kind::SnapshotValue,
        Kind::MsgDelete,
        Kind::StartField,
    ];
    let kind = *rng.pick(&kinds);
    let mut p = o.parsed.clone();
    let what = edit(&mut p, kind, rng);
    let (bytes, how) = match rng.below(3) {
        0 => (write(&p, Ending::Unfinished), "left unfinished".to_string()),
        1 => {
            let mut b = write(&p, Ending::Finished);
            let n = 1 + rng.below(64);
            b.extend(rng.bytes(n));
            (b, format!("{n} bytes of garbage appended"))
        }
        _ => {
            // Cut in the summary section: the data section whole, its end unchecked.
            let mut b = write(&p, Ending::Finished);
            let recs = top_records(&b);
            let data_end = recs
                .iter()
                .find(|r| r.opcode == 0x0f)
                .map_or(b.len() / 2, |r| r.end);
            let cut = data_end + rng.below(b.len() - data_end);
            b.truncate(cut);
            (b, format!("cut to {cut} bytes (after the data section)"))
        }
    };
    Mutant {
        kind: Kind::Compound,
        what: format!("{}: {what}; {how}", kind.name()),
        bytes,
    }
}

/// Applies one message-level edit of `kind` to `p`; says what it did.
pub fn edit(p: &mut Parsed, kind: Kind, rng: &mut Rng) -> String {
    let n = p.messages.len();
    match kind {
        Kind::Control => "rewritten, no edit".into(),
        Kind::MsgDelete => {
            let k = pick_message(p, rng);
            let m = p.messages.remove(k);
            format!("message {k} ({}) deleted", m.topic)
        }
        Kind::MsgDup => {
            let k = pick_message(p, rng);
            let at = if rng.chance(1, 2) {
                k + 1
            } else {
                rng.below(n + 1)
            };
            let m = p.messages[k].clone();
            let topic = m.topic.clone();
            p.messages.insert(at, m);
            format!("message {k} ({topic}) copied to position {at}")
        }
        Kind::MsgSwap => {
            let a = pick_message(p, rng);
            let b = if rng.chance(1, 2) {
                (a + 1).min(n - 1)
            } else {
                pick_message(p, rng)
            };
            p.messages.swap(a, b);
            format!(
                "messages {a} ({}) and {b} ({}) swapped",
                p.messages[b].topic, p.messages[a].topic
            )
        }
        Kind::EnergyField => {
            let Some(k) = pick_topic(p, "/energy", rng) else {
                return "no /energy message".into();
            };
            let data = &mut p.messages[k].data;
            let mut s: EnergySample = serde_json::from_slice(data).expect("a sample");
            let field = rng.below(10);
            let name = match field {
                0 => tweak_f64(&mut s.t, rng),
                1 => tweak_f64(&mut s.temperature, rng),
                2 => tweak_f64(&mut s.kinetic_energy, rng),
                3 => tweak_u64(&mut s.collisions, rng),
                4 => tweak_f64(&mut s.collisions_per_particle, rng),
                5 => tweak_f64(&mut s.dissipated, rng),
                6 => tweak_f64(&mut s.momentum[0], rng),
                7 => tweak_f64(&mut s.momentum[1], rng),
                8 => tweak_u64(&mut s.events, rng),
                _ => {
                    let labels = ["start", "linear", "log", "both", "end", "x"];
                    s.grid = rng.pick(&labels).to_string();
                    format!("= {}", s.grid)
                }
            };
            let fields = [
                "t",
                "temperature",
                "kinetic_energy",
                "collisions",
                "collisions_per_particle",
                "dissipated",
                "momentum[0]",
                "momentum[1]",
                "events",
                "grid",
            ];
            *data = serde_json::to_vec(&s).expect("serialises");
            format!("energy sample (message {k}): {} {name}", fields[field])
        }
        Kind::StartField | Kind::EndField => {
            let want = if kind == Kind::StartField {
                "start"
            } else {
                "end"
            };
            let Some(k) = (0..n).find(|&k| {
                p.messages[k].topic == "/run"
                    && serde_json::from_slice::<serde_json::Value>(&p.messages[k].data)
                        .ok()
                        .and_then(|v| v.get("type").and_then(|t| t.as_str()).map(String::from))
                        .as_deref()
                        == Some(want)
            }) else {
                return format!("no /run {want} message");
            };
            let mut v: serde_json::Value =
                serde_json::from_slice(&p.messages[k].data).expect("JSON");
            let what = edit_json(&mut v, rng);
            p.messages[k].data = serde_json::to_vec(&v).expect("serialises");
            format!("/run {want} message: {what}")
        }
        Kind::MetadataField => {
            if p.metadata.is_empty() {
                return "no Metadata record".into();
            }
            if rng.chance(1, 10) {
                p.metadata.clear();
                return "the Metadata record deleted".into();
            }
            let map = &mut p.metadata[0].1;
            let keys: Vec<String> = map.keys().cloned().collect();
            let key = rng.pick(&keys).clone();
            if rng.chance(1, 8) {
                map.remove(&key);
                return format!("metadata {key} removed");
            }
            let value = map.get_mut(&key).expect("a key");
            match serde_json::from_str::<serde_json::Value>(value) {
                Ok(mut v) if v.is_object() => {
                    let what = edit_json(&mut v, rng);
                    *value = serde_json::to_string(&v).expect("serialises");
                    format!("metadata {key}: {what}")
                }
                _ => {
                    let old = value.clone();
                    *value = tweak_string(&old, rng);
                    format!("metadata {key}: {old:?} -> {value:?}")
                }
            }
        }
        Kind::HeaderField => {
            if rng.chance(1, 4) {
                let old = p.profile.clone();
                p.profile = tweak_string(&old, rng);
                format!("profile {old:?} -> {:?}", p.profile)
            } else {
                let old = p.library.clone();
                p.library = match rng.below(3) {
                    0 => "granlog 0.0.9".into(),
                    1 => format!("{LIBRARY} "),
                    _ => tweak_string(&old, rng),
                };
                format!("library {old:?} -> {:?}", p.library)
            }
        }
        Kind::BatchValue => {
            let Some(k) = pick_topic(p, "/collisions", rng) else {
                return "no /collisions message".into();
            };
            let mut b = CollisionBatch::decode(&p.messages[k].data).expect("a batch");
            let r = rng.below(b.len().max(1));
            let what = if b.is_empty() || rng.chance(1, 12) {
                format!("first_index {}", tweak_u64(&mut b.first_index, rng))
            } else {
                let compact = !b.t_corr.is_empty();
                match rng.below(6) {
                    0 | 4 if compact => {
                        format!("t_corr[{r}] {}", tweak_u64(&mut b.t_corr[r], rng))
                    }
                    0 => format!("t[{r}] {}", tweak_f64(&mut b.t[r], rng)),
                    1 => format!("i[{r}] {}", tweak_u32(&mut b.i[r], rng)),
                    2 => format!("j[{r}] {}", tweak_u32(&mut b.j[r], rng)),
                    3 if compact => format!("span {}", {
                        let (a, z) = b.span.unwrap_or((0.0, 0.0));
                        let mut z = z;
                        let said = tweak_f64(&mut z, rng);
                        b.span = Some((a, z));
                        said
                    }),
                    3 => format!("g[{r}] {}", tweak_f64(&mut b.g[r], rng)),
                    4 => format!("t[{r}] {}", tweak_f64(&mut b.t[r], rng)),
                    _ => {
                        std::mem::swap(&mut b.i[r], &mut b.j[r]);
                        format!("i[{r}] and j[{r}] swapped")
                    }
                }
            };
            b.encode(&mut p.messages[k].data);
            format!("collision batch (message {k}): {what}")
        }
        Kind::SnapshotValue => {
            let Some(k) = pick_topic(p, "/snapshots", rng) else {
                return "no /snapshots message".into();
            };
            let what = edit_piece(&mut p.messages[k].data, None, rng);
            format!("snapshot piece (message {k}): {what}")
        }
        Kind::FirstPositions => {
            let Some(k) = pick_first_snapshot_piece(p, rng) else {
                return "no /snapshots message".into();
            };
            let column = *rng.pick(&[0usize, 1, 4, 5]);
            let what = edit_piece(&mut p.messages[k].data, Some(column), rng);
            format!("first snapshot (message {k}): {what}")
        }
        other => format!("{} is not a message edit", other.name()),
    }
}

/// A message to delete, copy or swap: any, or (often) one of the few `/run` and
/// `/snapshots` messages, which a uniform pick would rarely reach.
fn pick_message(p: &Parsed, rng: &mut Rng) -> usize {
    let n = p.messages.len();
    match rng.below(4) {
        0 => pick_topic(p, "/run", rng).unwrap_or(0),
        1 => pick_topic(p, "/snapshots", rng).unwrap_or(0),
        2 => {
            // Near the ends: the first and last messages are the start and the end.
            let k = rng.below(6.min(n));
            if rng.chance(1, 2) {
                k
            } else {
                n - 1 - k
            }
        }
        _ => rng.below(n),
    }
}

/// A message of `topic`: any, or (half of the time) its first or last.
fn pick_topic(p: &Parsed, topic: &str, rng: &mut Rng) -> Option<usize> {
    let ks: Vec<usize> = (0..p.messages.len())
        .filter(|&k| p.messages[k].topic == topic)
        .collect();
    if ks.is_empty() {
        return None;
    }
    Some(match rng.below(4) {
        0 => ks[0],
        1 => ks[ks.len() - 1],
        _ => *rng.pick(&ks),
    })
}

/// A piece of the first snapshot.
fn pick_first_snapshot_piece(p: &Parsed, rng: &mut Rng) -> Option<usize> {
    let mut ks = Vec::new();
    for (k, m) in p.messages.iter().enumerate() {
        if m.topic == "/snapshots" {
            ks.push(k);
            if last_piece(&m.data) {
                break;
            }
        }
    }
    (!ks.is_empty()).then(|| *rng.pick(&ks))
}

/// Edits one header field or one value of a snapshot message (layout 3: a piece; its
/// columns byte-shuffled), in column `column` if given.
fn edit_piece(data: &mut [u8], column: Option<usize>, rng: &mut Rng) -> String {
    let u32_at = |d: &[u8], k: usize| u32::from_le_bytes(d[k..k + 4].try_into().unwrap());
    let (header, count) = if u32_at(data, 0) == 3 {
        (40, u32_at(data, 4) as usize)
    } else {
        (32, u32_at(data, 4) as usize)
    };
    if column.is_none() && rng.chance(1, 4) {
        let fields: &[(&str, usize, usize)] = &[
            ("layout", 0, 4),
            ("count", 4, 4),
            ("collisions", 8, 8),
            ("time", 16, 8),
            ("index", 24, 8),
            ("total", 32, 4),
            ("first", 36, 4),
        ];
        let fields = &fields[..if header == 40 { 7 } else { 5 }];
        let &(name, at, width) = rng.pick(fields);
        let what = if name == "time" {
            let mut t = f64::from_le_bytes(data[at..at + 8].try_into().unwrap());
            let w = tweak_f64(&mut t, rng);
            data[at..at + 8].copy_from_slice(&t.to_le_bytes());
            w
        } else if width == 8 {
            let mut x = u64::from_le_bytes(data[at..at + 8].try_into().unwrap());
            let w = tweak_u64(&mut x, rng);
            data[at..at + 8].copy_from_slice(&x.to_le_bytes());
            w
        } else {
            let mut x = u32_at(data, at);
            let w = tweak_u32(&mut x, rng);
            data[at..at + 4].copy_from_slice(&x.to_le_bytes());
            w
        };
        return format!("header {name} {what}");
    }
    if count == 0 {
        return "no disk".into();
    }
    let names = ["x", "y", "vx", "vy", "x_ref", "y_ref", "t_ref", "n_coll"];
    let c = column.unwrap_or_else(|| rng.below(8));
    let k = rng.below(count);
    let width = if c == 7 { 4 } else { 8 };
    let base = header + c * 8 * count;
    let at = |p: usize| base + p * count + k;
    let what = if width == 8 {
        let mut b = [0u8; 8];
        for (p, x) in b.iter_mut().enumerate() {
            *x = data[at(p)];
        }
        let mut v = f64::from_le_bytes(b);
        let w = tweak_f64(&mut v, rng);
        for (p, x) in v.to_le_bytes().into_iter().enumerate() {
            data[at(p)] = x;
        }
        w
    } else {
        let mut b = [0u8; 4];
        for (p, x) in b.iter_mut().enumerate() {
            *x = data[at(p)];
        }
        let mut v = u32::from_le_bytes(b);
        let w = tweak_u32(&mut v, rng);
        for (p, x) in v.to_le_bytes().into_iter().enumerate() {
            data[at(p)] = x;
        }
        w
    };
    format!("{}[{k}] {what}", names[c])
}

/// Changes a float: by one unit in the last place most often (what rounding might hide),
/// or a random bit, a sign, zero, a doubling, a non-finite value.
fn tweak_f64(x: &mut f64, rng: &mut Rng) -> String {
    let old = *x;
    let new = match rng.below(10) {
        0..=2 => f64::from_bits(old.to_bits() ^ 1),
        3 => f64::from_bits(old.to_bits().wrapping_add(1 << rng.below(12))),
        4 => f64::from_bits(old.to_bits() ^ (1 << rng.below(64))),
        5 => -old,
        6 => {
            if old == 0.0 {
                1e-300
            } else {
                0.0
            }
        }
        7 => old * 2.0 + 1.0,
        8 => old + 1e-9,
        _ => *rng.pick(&[f64::NAN, f64::INFINITY, -0.0, 1e308]),
    };
    *x = new;
    format!("{old:e} -> {new:e}")
}

fn tweak_u64(x: &mut u64, rng: &mut Rng) -> String {
    let old = *x;
    *x = match rng.below(6) {
        0 | 1 => old.wrapping_add(1),
        2 => old.wrapping_sub(1),
        3 => 0,
        4 => old.wrapping_mul(2).wrapping_add(1),
        _ => {
            let bit = 1 << rng.below(64);
            *rng.pick(&[u64::MAX, 1 << 40, old ^ bit])
        }
    };
    format!("{old} -> {}", *x)
}

fn tweak_u32(x: &mut u32, rng: &mut Rng) -> String {
    let old = *x;
    *x = match rng.below(6) {
        0 | 1 => old.wrapping_add(1),
        2 => old.wrapping_sub(1),
        3 => 0,
        4 => old ^ (1 << rng.below(32)),
        _ => u32::MAX,
    };
    format!("{old} -> {}", *x)
}

fn tweak_string(s: &str, rng: &mut Rng) -> String {
    match rng.below(4) {
        0 => String::new(),
        1 => format!("{s}x"),
        2 => s.chars().skip(1).collect(),
        _ => s.to_uppercase(),
    }
}

/// Edits one leaf of a JSON value (or removes it): a number by a unit in the last place
/// or another tweak, a string for a neighbour or one of the words granlog uses there, a
/// boolean flipped, a null given a value.
fn edit_json(v: &mut serde_json::Value, rng: &mut Rng) -> String {
    use serde_json::Value;
    let mut leaves = Vec::new();
    fn walk(v: &Value, at: String, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    walk(x, format!("{at}/{k}"), out);
                }
            }
            Value::Array(a) => {
                for (k, x) in a.iter().enumerate() {
                    walk(x, format!("{at}/{k}"), out);
                }
            }
            _ => out.push(at),
        }
    }
    walk(v, String::new(), &mut leaves);
    if leaves.is_empty() {
        return "nothing to edit".into();
    }
    let path = rng.pick(&leaves).clone();
    if rng.chance(1, 10) {
        let (parent, key) = path.rsplit_once('/').expect("a leaf path");
        if let Some(Value::Object(m)) = v.pointer_mut(parent) {
            m.remove(key);
            return format!("{path} removed");
        }
    }
    let leaf = v.pointer_mut(&path).expect("a leaf");
    let old = leaf.clone();
    let new = match &old {
        Value::Number(x) if x.is_u64() => {
            let mut u = x.as_u64().unwrap();
            tweak_u64(&mut u, rng);
            Value::from(u)
        }
        Value::Number(x) => {
            let mut f = x.as_f64().unwrap();
            tweak_f64(&mut f, rng);
            serde_json::Number::from_f64(f).map_or(Value::Null, Value::Number)
        }
        Value::String(s) => {
            let words = [
                "collisions_per_particle",
                "time",
                "temperature_floor",
                "wall_clock",
                "interrupted",
                "no_events",
                "observer_error",
                "inelastic_collapse",
                "check_failed",
                "recovered",
                "start",
                "end",
                "elastic",
                "constant",
                "step",
                "viscoelastic",
            ];
            if rng.chance(1, 2) {
                Value::from(*rng.pick(&words))
            } else {
                Value::from(tweak_string(s, rng))
            }
        }
        Value::Bool(b) => Value::from(!b),
        _ => match rng.below(3) {
            0 => Value::from(1.0),
            1 => Value::from(0),
            _ => Value::from("x"),
        },
    };
    *leaf = new.clone();
    format!("{path} {old} -> {new}")
}

// ---------------------------------------------------------------------------------------
// The oracle

/// What the reader made of a mutant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reading {
    /// An error (one line): not a granlog log, or a layout from a newer version.
    Refused,
    /// Read up to damage, or not finalized, or without its end message.
    Damaged,
    /// Complete.
    Complete,
}

/// What `recover` did with a mutant.
#[derive(Debug, Clone, PartialEq)]
pub enum Recovered {
    /// Said it was complete and verifies (nothing written).
    AlreadyComplete,
    /// Wrote a log that is complete, verifies, and is a clean prefix of the original's.
    Prefix,
    /// Refused in one line.
    Refused,
}

/// Everything the oracle found about one mutant.
#[derive(Debug, Clone)]
pub struct Verdict {
    pub reading: Reading,
    /// Complete and verified: how its content stands to the original's.
    pub complete_verified: Option<Match>,
    /// `verify_log` found a mismatch or refused (on a log the reader read).
    pub mismatch: bool,
    pub recovered: Option<Recovered>,
    /// Oracle violations: wrong content, a recovered log that does not hold, an error in
    /// more than one line, a panic.
    pub failures: Vec<String>,
    /// A panic's message, if one was caught.
    pub panic: Option<String>,
}

impl Verdict {
    /// Whether the oracle holds.
    pub fn holds(&self) -> bool {
        self.failures.is_empty()
    }
}

thread_local! {
    static PANIC: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

/// Installs a panic hook that keeps the message and place of a panic for [`judge`]
/// (instead of printing it), for panics on this thread inside [`guard`]; other panics
/// are printed as before.
pub fn quiet_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(install_quiet_hook);
}

fn install_quiet_hook() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let guarded = PANIC.with(|p| {
            let mut p = p.borrow_mut();
            if p.as_deref() == Some("") {
                *p = Some(info.to_string().replace('\n', " "));
                true
            } else {
                false
            }
        });
        if !guarded {
            previous(info);
        }
    }));
}

/// Runs `f`, turning a panic into `Err(message)`.
fn guard<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    PANIC.with(|p| *p.borrow_mut() = Some(String::new()));
    let r = catch_unwind(AssertUnwindSafe(f));
    let message = PANIC.with(|p| p.borrow_mut().take());
    r.map_err(|payload| {
        message.filter(|m| !m.is_empty()).unwrap_or_else(|| {
            payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into())
        })
    })
}

fn one_line(what: &str, e: &impl std::fmt::Display, failures: &mut Vec<String>) {
    let text = e.to_string();
    if text.trim_end().contains('\n') || text.trim().is_empty() {
        failures.push(format!("{what}: an error not in one line: {text:?}"));
    }
}

/// Holds the mutant at `mutant` to the oracle against the original's content `o` (see
/// the module doc); `recovered` is where recover may write (it is removed after).
pub fn judge(o: &Content, mutant: &Path, recovered: &Path) -> Verdict {
    let mut v = Verdict {
        reading: Reading::Refused,
        complete_verified: None,
        mismatch: false,
        recovered: None,
        failures: Vec::new(),
        panic: None,
    };
    let panicked = |v: &mut Verdict, stage: &str, m: String| {
        v.failures.push(format!("{stage} panicked: {m}"));
        v.panic.get_or_insert(format!("{stage}: {m}"));
    };

    // 1. The reader, then the verifier.
    let summary = match guard(|| read_log(mutant, |_| Ok(Flow::Continue))) {
        Err(m) => {
            panicked(&mut v, "read_log", m);
            None
        }
        Ok(Err(e)) => {
            one_line("read_log", &e, &mut v.failures);
            None
        }
        Ok(Ok(s)) => Some(s),
    };
    let mut verified = false;
    if let Some(s) = &summary {
        v.reading = if s.complete() {
            Reading::Complete
        } else {
            Reading::Damaged
        };
        match guard(|| verify_log(mutant, |_| {})) {
            Err(m) => panicked(&mut v, "verify_log", m),
            Ok(Err(e)) => {
                one_line("verify_log", &e, &mut v.failures);
                v.mismatch = true;
            }
            Ok(Ok(found)) => {
                if found.mismatch.is_some() {
                    v.mismatch = true;
                }
                verified = found.mismatch.is_none() && found.summary.complete();
            }
        }
    }
    if verified {
        let m = match guard(|| read_content(mutant)) {
            Err(m) => {
                panicked(&mut v, "read_content", m);
                None
            }
            Ok(Err(e)) => {
                v.failures
                    .push(format!("complete and verified, but unreadable: {e}"));
                None
            }
            Ok(Ok((s, c))) => Some(compare(o, &c, said_recovered(&s))),
        };
        if let Some(Match::Wrong(d)) = &m {
            v.failures
                .push(format!("complete and verified, but WRONG content: {d}"));
        }
        v.complete_verified = m;
    }

    // 2. Recovery.
    let _ = std::fs::remove_file(recovered);
    match guard(|| recover(mutant, recovered, true)) {
        Err(m) => panicked(&mut v, "recover", m),
        Ok(Err(e)) => {
            one_line("recover", &e, &mut v.failures);
            v.recovered = Some(Recovered::Refused);
        }
        Ok(Ok(Recovery::AlreadyComplete)) => {
            if !verified {
                v.failures.push(
                    "recover says it is complete and verifies, the reader or verifier does not"
                        .into(),
                );
            }
            v.recovered = Some(Recovered::AlreadyComplete);
        }
        Ok(Ok(Recovery::Recovered(_))) => {
            let checked = guard(|| check_recovered(o, recovered));
            match checked {
                Err(m) => panicked(&mut v, "reading the recovered log", m),
                Ok(Err(d)) => v.failures.push(format!("recovered log: {d}")),
                Ok(Ok(())) => v.recovered = Some(Recovered::Prefix),
            }
        }
    }
    let _ = std::fs::remove_file(recovered);
    v
}

fn said_recovered(s: &LogSummary) -> bool {
    s.end
        .as_ref()
        .is_some_and(|e: &RunEnd| e.stop_reason == StopReason::Recovered)
}

/// A recovered log: complete, verifies, a clean prefix of the original.
fn check_recovered(o: &Content, path: &Path) -> Result<(), String> {
    let (s, c) = read_content(path).map_err(|e| format!("unreadable: {e}"))?;
    if !s.complete() {
        return Err(format!("not complete ({:?})", s.damage));
    }
    let found = verify_log(path, |_| {}).map_err(|e| format!("verify refuses it: {e}"))?;
    if let Some(m) = found.mismatch {
        return Err(format!("does not verify: {m}"));
    }
    match compare(o, &c, said_recovered(&s)) {
        Match::Wrong(d) => Err(format!("WRONG content: {d}")),
        _ => Ok(()),
    }
}

// ---------------------------------------------------------------------------------------
// The originals

use granlog::config::{Config, RecordConfig, StopConfig};
use granlog::physics::restitution::Law;

/// How an original log is made.
#[derive(Debug, Clone)]
pub enum Make {
    /// Recorded fresh.
    Fresh(Config),
    /// The first config recorded, then resumed from its last snapshot (as
    /// `granlog run --resume`) to `until_cpp` collisions per particle.
    Resumed(Config, f64),
    /// The config recorded, cut to this fraction of its bytes, recovered.
    Recovered(Config, f64),
}

/// One original: its name and how it is made.
#[derive(Debug, Clone)]
pub struct Spec {
    pub name: &'static str,
    pub make: Make,
}

/// A small config: `n` disks at packing fraction 0.1 with `law`, to `cpp` collisions per
/// particle, a sample every unit of time and ten a decade, four snapshots on the way
/// (as tests/common/mod.rs `small`).
pub fn small(n: u64, law: Law, cpp: f64, seed: u64) -> Config {
    Config {
        n,
        eta: 0.1,
        seed,
        restitution: law,
        stop: StopConfig {
            until_cpp: Some(cpp),
            ..StopConfig::default()
        },
        record: RecordConfig {
            sample_dt: Some(1.0),
            samples_per_decade: Some(10),
            log_t_min: 0.01,
            snapshot_every_cpp: Some(cpp / 4.0),
            collisions: Default::default(),
        },
        ..Config::default()
    }
}

/// The originals: every restitution law, N from 50 to `big` (above 2048 a snapshot is
/// written in pieces), a resumed log and a recovered one; `scale` multiplies the
/// collisions (1 for the test, more for the campaign).
pub fn specs(big: u64, scale: f64) -> Vec<Spec> {
    let step = small(64, Law::PAPER, 20.0 * scale, 1);
    vec![
        Spec {
            name: "step-64",
            make: Make::Fresh(step.clone()),
        },
        Spec {
            // The compact recording level: times and impact speeds only from the replay.
            name: "compact-step-64",
            make: Make::Fresh({
                let mut c = small(64, Law::PAPER, 20.0 * scale, 11);
                c.record.collisions = granlog::config::CollisionLevel::Compact;
                c
            }),
        },
        Spec {
            name: "constant-200",
            make: Make::Fresh(small(
                200,
                Law::Constant { eps: 0.8, tc: None },
                6.0 * scale,
                2,
            )),
        },
        Spec {
            name: "constant-tc-100",
            make: Make::Fresh(small(
                100,
                Law::Constant {
                    eps: 0.3,
                    tc: Some(0.05),
                },
                10.0 * scale,
                3,
            )),
        },
        Spec {
            // Stopped by time, not by collisions.
            name: "elastic-80",
            make: Make::Fresh({
                let mut c = small(80, Law::Elastic, 8.0 * scale, 4);
                c.stop.until_cpp = None;
                c.stop.until_time = Some(6.0 * scale);
                c
            }),
        },
        Spec {
            name: "viscoelastic-50",
            make: Make::Fresh(small(50, Law::Viscoelastic { beta: 5e-4 }, 20.0 * scale, 5)),
        },
        Spec {
            name: "pieces",
            make: Make::Fresh(small(big, Law::PAPER, 0.6, 6)),
        },
        Spec {
            name: "resumed-64",
            make: Make::Resumed(step.clone(), 36.0 * scale),
        },
        Spec {
            name: "recovered-64",
            make: Make::Recovered(small(64, Law::PAPER, 30.0 * scale, 7), 0.6),
        },
    ]
}

fn record_to(path: &Path, config: &Config) -> Result<(), String> {
    let mut recorder = granlog::log::Recorder::create(path, true).map_err(|e| e.to_string())?;
    granlog::run::simulate(config, &mut recorder, &granlog::run::Control::default())
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Makes the original `spec` as `dir/NAME.mcap` (overwritten) and returns its path.
pub fn make_original(dir: &Path, spec: &Spec) -> Result<std::path::PathBuf, String> {
    let path = dir.join(format!("{}.mcap", spec.name));
    let err = |e: granlog::Error| format!("{}: {e}", spec.name);
    match &spec.make {
        Make::Fresh(config) => record_to(&path, config)?,
        Make::Resumed(config, until_cpp) => {
            let first = dir.join(format!("{}.first.mcap", spec.name));
            record_to(&first, config)?;
            let granlog::analysis::replay::ResumePoint {
                mut config,
                snapshot: snap,
                dissipated,
                ..
            } = granlog::analysis::replay::resume_point(&first).map_err(err)?;
            config.stop.until_cpp = Some(*until_cpp);
            let from = granlog::run::observer::ResumedFrom {
                log: first.display().to_string(),
                snapshot: snap.index,
                time: snap.time,
                collisions: snap.collisions,
                dissipated: Some(dissipated),
                state_digest: Some(format!("{:016x}", snap.state_digest())),
            };
            let sim = granlog::run::Simulation::resume(&config, from, snap.disks(), dissipated)
                .map_err(err)?;
            let mut recorder = granlog::log::Recorder::create(&path, true).map_err(err)?;
            sim.run(&mut recorder, &granlog::run::Control::default())
                .map_err(err)?;
            let _ = std::fs::remove_file(&first);
        }
        Make::Recovered(config, fraction) => {
            let whole = dir.join(format!("{}.whole.mcap", spec.name));
            record_to(&whole, config)?;
            let mut bytes = std::fs::read(&whole).map_err(|e| e.to_string())?;
            bytes.truncate((bytes.len() as f64 * fraction) as usize);
            let cut = dir.join(format!("{}.cut.mcap", spec.name));
            std::fs::write(&cut, &bytes).map_err(|e| e.to_string())?;
            match recover(&cut, &path, true).map_err(err)? {
                Recovery::Recovered(_) => {}
                Recovery::AlreadyComplete => return Err(format!("{}: not cut", spec.name)),
            }
            let _ = std::fs::remove_file(&whole);
            let _ = std::fs::remove_file(&cut);
        }
    }
    // Every original is complete and verifies.
    let found = verify_log(&path, |_| {}).map_err(err)?;
    if let Some(m) = found.mismatch {
        return Err(format!("{}: the original does not verify: {m}", spec.name));
    }
    if !found.summary.complete() {
        return Err(format!("{}: the original is not complete", spec.name));
    }
    Ok(path)
}
