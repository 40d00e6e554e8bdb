//! Comparing two logs, for regression tests: run metadata, channels and message counts,
//! the collision streams record by record (the first divergence, then how many records
//! differ), energy samples and snapshots within tolerances; or, for runs that are not
//! event-identical, a statistical comparison.
//!
//! Both logs are streamed at once (the first on a helper thread, through a bounded
//! channel), so memory stays bounded whatever their size.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver};

use serde::Serialize;
use serde_json::Value;

use crate::analysis::records::Resolver;
use crate::error::{Error, Result};
use crate::log::{read_log, CollisionBatch, Flow, LogSummary, Snapshot, Topic};
use crate::run::observer::EnergySample;

/// Tolerances and fields to leave out.
#[derive(Debug, Clone, Default)]
pub struct DiffOptions {
    /// Relative tolerance for floating-point fields.
    pub rel: f64,
    /// Absolute tolerance for floating-point fields.
    pub abs: f64,
    /// Fields not compared: collision fields (`t`, `i`, `j`, `g`, `eps`), energy-sample
    /// fields (`events`, `temperature`, …), snapshot columns (`x`, `vx`, …) or `/run`
    /// keys (`start.version`, `start.config.seed`, `end.events`, …; a key also leaves out
    /// everything below it, e.g. `end.checks`).
    pub ignore: BTreeSet<String>,
}

/// Fields `--ignore` takes besides the `/run` keys: the collision columns, the energy
/// samples' fields, the snapshots' header fields and columns, and every message's times.
pub const FIELDS: [&str; 24] = [
    "t",
    "i",
    "j",
    "g",
    "eps",
    "grid",
    "temperature",
    "kinetic_energy",
    "collisions",
    "collisions_per_particle",
    "dissipated",
    "momentum",
    "events",
    "time",
    "index",
    "x",
    "y",
    "vx",
    "vy",
    "x_ref",
    "y_ref",
    "t_ref",
    "n_coll",
    "log_time",
];

impl DiffOptions {
    /// Whether the `/run` key `key` (dotted, under its message's type: `start.config.seed`)
    /// is left out, itself or through a parent, named with its type (`start.config.seed`)
    /// or without (`config.seed`).
    fn ignores_key(&self, key: &str) -> bool {
        let untyped = key.split_once('.').map(|(_, rest)| rest);
        [Some(key), untyped].into_iter().flatten().any(|key| {
            let mut k = key;
            loop {
                if self.ignore.contains(k) {
                    return true;
                }
                match k.rfind('.') {
                    Some(at) => k = &k[..at],
                    None => return false,
                }
            }
        })
    }

    /// The `--ignore` names that are no field and no `/run` key of either log (`keys`:
    /// every flattened `/run` key seen).
    fn unknown_ignores(&self, keys: &BTreeSet<String>) -> Vec<String> {
        let names_a_key = |name: &str| {
            keys.iter().any(|k| {
                let untyped = k.split_once('.').map_or("", |(_, rest)| rest);
                [k.as_str(), untyped].iter().any(|k| {
                    *k == name || (k.starts_with(name) && k[name.len()..].starts_with('.'))
                })
            })
        };
        self.ignore
            .iter()
            .filter(|f| !FIELDS.contains(&f.as_str()) && f.as_str() != "publish_time")
            .filter(|f| !names_a_key(f))
            .cloned()
            .collect()
    }

    /// Whether two values are equal within the tolerances: at zero tolerance, the same
    /// bits (so −0.0 and 0.0 differ, and a NaN equals itself).
    fn close(&self, a: f64, b: f64) -> bool {
        if a.to_bits() == b.to_bits() {
            return true;
        }
        if self.rel == 0.0 && self.abs == 0.0 {
            return false;
        }
        (a - b).abs() <= self.abs.max(self.rel * a.abs().max(b.abs()))
    }
}

/// The first collision record that differs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Divergence {
    /// Run index of the record.
    pub index: u64,
    /// Its simulated time in A.
    pub t: f64,
    /// Disks (i, j) in A.
    pub disks_a: (u32, u32),
    /// Disks (i, j) in B.
    pub disks_b: (u32, u32),
    /// The first field that differs.
    pub field: String,
    /// Its value in A.
    pub a: String,
    /// Its value in B.
    pub b: String,
}

/// Everything that differs between two logs.
#[derive(Debug, Clone, Default, Serialize)]
pub struct DiffReport {
    /// Log A.
    pub a: PathBuf,
    /// Log B.
    pub b: PathBuf,
    /// Metadata keys (flattened, e.g. `config.seed`) whose values differ: key, A, B.
    pub metadata: Vec<(String, String, String)>,
    /// Channels present in only one log, or with different message counts (for
    /// `/snapshots`, numbers of snapshots, whatever their pieces): topic, A, B.
    pub channels: Vec<(String, u64, u64)>,
    /// Collision records in A and in B.
    pub collisions: (u64, u64),
    /// The first differing collision record.
    pub first_divergence: Option<Divergence>,
    /// Collision records that differ (over the common length).
    pub differing_records: u64,
    /// Energy samples that differ, and the first one's description.
    pub differing_samples: (u64, Option<String>),
    /// Snapshots that differ, and the first one's description.
    pub differing_snapshots: (u64, Option<String>),
    /// Messages whose log or publish times differ, and the first one's description.
    pub differing_times: (u64, Option<String>),
    /// Set when the logs begin at different collisions (one continues the other's run:
    /// resumed from a snapshot): records were then paired by run index, energy samples
    /// and snapshots by time, over what both hold.
    pub continuation: Option<Continuation>,
    /// Set when one log is the same run stopped earlier: its end sample and final
    /// snapshot, taken at its stop, were paired by position with the other's next ones,
    /// and are not counted as differences.
    pub at_stop: Option<AtStop>,
}

/// What one log took at its stop, where the other went on (see [`DiffReport::at_stop`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AtStop {
    /// The log that stopped earlier: "A" or "B".
    pub log: String,
    /// The time of its end sample, if that was paired with a later sample of the other.
    pub end_sample: Option<f64>,
    /// The time of its final snapshot, if that was paired with a later snapshot of the
    /// other.
    pub final_snapshot: Option<f64>,
}

/// A differing pair (of samples or snapshots) not yet counted: the one log's item at its
/// stop, paired by position with the other's next one, unless the pass shows otherwise.
#[derive(Debug, Clone)]
struct HeldPair {
    /// Whether A's item is the one at A's stop (else B's at B's).
    a_stopped: bool,
    /// The item's time in the stopped log, and in the other.
    t: (f64, f64),
    /// Its difference, and its message times' (count, description), as they would count.
    difference: Option<String>,
    times: (u64, Option<String>),
    /// Pairs of this kind made before it (its place).
    place: u64,
}

/// What [`compare_times`] needs of a pair: the options, the pair's description, its
/// messages' times (A's, B's: log, publish) and the logs' formats.
type TimesOf<'a> = (
    &'a DiffOptions,
    &'a dyn Fn() -> String,
    ((u64, u64), (u64, u64)),
    (u64, u64),
);

impl HeldPair {
    /// A compared pair with its `difference`; `a_stopped`: whether A's item would be the
    /// one at its log's stop; `t`: A's and B's times.
    fn new(
        (options, what, times, formats): TimesOf<'_>,
        difference: Option<String>,
        a_stopped: bool,
        t: (f64, f64),
        place: u64,
    ) -> Self {
        let mut scratch = DiffReport::default();
        compare_times(&mut scratch, options, what, times, formats);
        HeldPair {
            a_stopped,
            t: if a_stopped { t } else { (t.1, t.0) },
            difference,
            times: scratch.differing_times,
            place,
        }
    }

    /// Counts the pair now, unless it differs and `maybe_at_stop` (outside a
    /// continuation): then it is held, given back.
    fn count_unless(
        self,
        maybe_at_stop: bool,
        samples: bool,
        report: &mut DiffReport,
    ) -> Option<Self> {
        if maybe_at_stop && self.difference.is_some() && report.continuation.is_none() {
            Some(self)
        } else {
            self.count(samples, report);
            None
        }
    }

    /// Counts the pair as what it is: a difference.
    fn count(self, samples: bool, report: &mut DiffReport) {
        let slot = if samples {
            &mut report.differing_samples
        } else {
            &mut report.differing_snapshots
        };
        if let Some(what) = self.difference {
            slot.0 += 1;
            slot.1.get_or_insert(what);
        }
        report.differing_times.0 += self.times.0;
        if let Some(what) = self.times.1 {
            report.differing_times.1.get_or_insert(what);
        }
    }
}

/// How two logs that begin at different collisions were paired.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Continuation {
    /// The run index of each log's first collision record (that of the snapshot a
    /// resumed run took over from; 0 for a new run).
    pub starts: (u64, u64),
    /// Collision records compared: those of the run indices both logs hold.
    pub compared: u64,
    /// Energy samples paired (the same time in both).
    pub paired_samples: u64,
    /// Energy samples with no sample at the same time in the other log: A's, B's.
    pub unpaired_samples: (u64, u64),
    /// Snapshots paired (the same time in both).
    pub paired_snapshots: u64,
    /// Snapshots with no snapshot at the same time in the other log: A's, B's.
    pub unpaired_snapshots: (u64, u64),
}

/// The run index of the first collision record of the log whose start message is
/// `start`: that of the snapshot it was resumed from, else 0.
fn first_collision(start: &Value) -> u64 {
    start
        .pointer("/derived/resumed_from/collisions")
        .and_then(Value::as_u64)
        .unwrap_or(0)
}

impl DiffReport {
    /// Whether the logs are equal within the tolerances.
    pub fn equal(&self) -> bool {
        self.metadata.is_empty()
            && self.channels.is_empty()
            && self.collisions.0 == self.collisions.1
            && self.first_divergence.is_none()
            && self.differing_samples.0 == 0
            && self.differing_snapshots.0 == 0
            && self.differing_times.0 == 0
            && self.at_stop.is_none()
    }
}

/// An owned message, as it crosses the thread.
struct Owned {
    topic: Topic,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

/// Streams the log at `path` on a helper thread; messages arrive through the returned
/// receiver (64 at a time at most), then the summary (or the error).
fn stream(path: &Path) -> (Receiver<Owned>, std::thread::JoinHandle<Result<LogSummary>>) {
    let (tx, rx) = sync_channel::<Owned>(64);
    let path = path.to_path_buf();
    let handle = std::thread::spawn(move || {
        read_log(&path, |msg| {
            let sent = tx.send(Owned {
                topic: msg.topic,
                log_time: msg.log_time,
                publish_time: msg.publish_time,
                data: msg.data.to_vec(),
            });
            // The receiver hung up: the comparison is over.
            Ok(if sent.is_ok() {
                Flow::Continue
            } else {
                Flow::Stop
            })
        })
    });
    (rx, handle)
}

/// Flattens JSON into dotted keys.
fn flatten(prefix: &str, v: &Value, out: &mut BTreeMap<String, String>) {
    match v {
        Value::Object(map) => {
            for (k, x) in map {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// The end message's counts a recovered log does not know, which it holds as 0
/// (docs/format.md, the end message), shown as unknown.
fn unknown_when_recovered(flat: &mut BTreeMap<String, String>) {
    if flat.get("end.stop_reason").map(String::as_str) == Some("\"recovered\"") {
        for key in ["end.events", "end.cell_crossings", "end.invalidated"] {
            if let Some(v) = flat.get_mut(key) {
                if v == "0" {
                    *v = "unknown (a recovered log)".into();
                }
            }
        }
    }
}

/// Per-topic queues of A's messages not yet matched with B's.
#[derive(Default)]
struct Pending {
    queues: BTreeMap<u8, VecDeque<Owned>>,
}

fn topic_key(t: Topic) -> u8 {
    match t {
        Topic::Run => 0,
        Topic::Collisions => 1,
        Topic::Energy => 2,
        Topic::Snapshots => 3,
        Topic::Log => 4,
    }
}

impl Pending {
    /// The next A message of `topic`, reading ahead from `rx` as needed.
    fn next(&mut self, rx: &Receiver<Owned>, topic: Topic) -> Option<Owned> {
        let key = topic_key(topic);
        if let Some(m) = self.queues.get_mut(&key).and_then(|q| q.pop_front()) {
            return Some(m);
        }
        for m in rx.iter() {
            if m.topic == topic {
                return Some(m);
            }
            self.queues
                .entry(topic_key(m.topic))
                .or_default()
                .push_back(m);
        }
        None
    }
}

/// The collision stream of one side, record by record.
#[derive(Default)]
struct Records {
    batch: CollisionBatch,
    at: usize,
    /// The log and publish times of the batch's message.
    times: (u64, u64),
}

/// What one side needs to fill in its records' derived columns: its config, then a
/// [`Resolver`] from its first snapshot.
#[derive(Default)]
struct Side {
    config: Option<crate::config::Config>,
    resolver: Option<Resolver>,
    /// The log's format version, from its start message (0 before it).
    format: u64,
}

impl Side {
    fn run(&mut self, v: &Value) {
        if v.get("type").and_then(Value::as_str) == Some("start") {
            self.config = v
                .get("config")
                .and_then(|c| serde_json::from_value(c.clone()).ok());
            self.format = v.get("format_version").and_then(Value::as_u64).unwrap_or(0);
        }
    }

    fn snapshot(&mut self, snap: &Snapshot) {
        if let (None, Some(c)) = (&self.resolver, &self.config) {
            self.resolver = Some(Resolver::new(c, snap));
        }
    }

    fn resolve(&mut self, batch: &mut CollisionBatch) -> std::result::Result<(), String> {
        let r = self
            .resolver
            .as_mut()
            .ok_or("collision records before the /run start message or the first snapshot")?;
        r.resolve(batch)
            .map_err(|m| format!("the log does not replay: {m}"))
    }
}

/// Counts a difference in the log or publish times of two matched messages, of logs of
/// the format versions `formats`.
fn compare_times(
    report: &mut DiffReport,
    options: &DiffOptions,
    what: &dyn Fn() -> String,
    (a, b): ((u64, u64), (u64, u64)),
    formats: (u64, u64),
) {
    let (log, publish) = (
        !options.ignore.contains("log_time") && a.0 != b.0,
        !options.ignore.contains("publish_time") && a.1 != b.1,
    );
    if log || publish {
        report.differing_times.0 += 1;
        report.differing_times.1.get_or_insert_with(|| {
            let (ta, tb) = (|v| time_text(v, formats.0), |v| time_text(v, formats.1));
            format!(
                "{}: MCAP log_time {} vs {}, publish_time {} vs {}",
                what(),
                ta(a.0),
                tb(b.0),
                ta(a.1),
                tb(b.1)
            )
        });
    }
}

/// An MCAP message time as the simulated time it stands for in a log of format
/// `format` (from 4 on the bits of t, before nanoseconds; 0: not known, the raw value).
fn time_text(v: u64, format: u64) -> String {
    match format {
        0 => format!("{v} (raw)"),
        f => format!("t = {:?}", crate::log::format::time_of_log_time(v, f)),
    }
}

/// In a continuation, A's item (sample or snapshot) at B's item's time `tb`, if A has
/// one: A's earlier items pass unpaired, a later one is held for B's next (`held`);
/// `next_a` reads A's next item. Counts the paired and the unpaired (A's, B's).
fn pair_by_time<T>(
    tb: f64,
    held: &mut Option<(Owned, T)>,
    mut next_a: impl FnMut() -> Result<Option<(Owned, T)>>,
    time: impl Fn(&T) -> f64,
    (paired, unpaired): (&mut u64, &mut (u64, u64)),
) -> Result<Option<(Owned, T)>> {
    loop {
        let next = match held.take() {
            Some(x) => Some(x),
            None => next_a()?,
        };
        match next {
            Some((_, a)) if time(&a) < tb => unpaired.0 += 1,
            Some(x) if time(&x.1) > tb => {
                *held = Some(x);
                unpaired.1 += 1;
                return Ok(None);
            }
            Some(x) => {
                *paired += 1;
                return Ok(Some(x));
            }
            None => {
                unpaired.1 += 1;
                return Ok(None);
            }
        }
    }
}

/// Compares logs `a` and `b` event by event.
pub fn diff_logs(a: &Path, b: &Path, options: &DiffOptions) -> Result<DiffReport> {
    let (rx, handle) = stream(a);
    let mut pending = Pending::default();
    let mut report = DiffReport {
        a: a.to_path_buf(),
        b: b.to_path_buf(),
        ..DiffReport::default()
    };
    let mut ra = Records::default();
    let mut a_done = false;
    let mut b_records = 0u64;
    let mut a_records = 0u64;
    let bad_a = |m: String| Error::bad_log(a, m);
    let mut run_keys: BTreeSet<String> = BTreeSet::new();
    let (mut side_a, mut side_b) = (Side::default(), Side::default());
    // A's next sample and snapshot, read ahead while pairing a continuation.
    let mut held_sample: Option<(Owned, EnergySample)> = None;
    // What a continuation's samples and snapshots leave out besides: a sample's event
    // count counts from its own run's start (a resumed run's from the resume), the
    // resumed run's first sample is its start's where the other's is on a grid, and a
    // run stopped off its snapshot marks took one there, which the resumed run numbers
    // on from.
    let leaving_out = |fields: &[&str]| {
        let mut o = options.clone();
        o.ignore.extend(fields.iter().map(|f| f.to_string()));
        o
    };
    let continued_samples = leaving_out(&["events", "grid"]);
    let continued_snapshots = leaving_out(&["index"]);
    let mut held_snapshot: Option<(Owned, Snapshot)> = None;
    // The last differing pair of samples and of snapshots that may be a log's items at
    // its stop, and the pairs made so far.
    let (mut stop_sample, mut stop_snapshot): (Option<HeldPair>, Option<HeldPair>) = (None, None);
    let (mut sample_pairs, mut snapshot_pairs) = (0u64, 0u64);
    let mut end_sample_t: (Option<f64>, Option<f64>) = (None, None);
    let summary_b = read_log(b, |msg| {
        let bad_b = |m: String| Error::bad_log(b, m);
        let times_b = (msg.log_time, msg.publish_time);
        match msg.topic {
            Topic::Run => {
                let vb = msg.run().map_err(bad_b)?;
                side_b.run(&vb);
                if let Some(ma) = pending.next(&rx, Topic::Run) {
                    let va: Value =
                        serde_json::from_slice(&ma.data).map_err(|e| bad_a(e.to_string()))?;
                    side_a.run(&va);
                    let start = |v: &Value| v.get("type").and_then(Value::as_str) == Some("start");
                    let starts = (first_collision(&va), first_collision(&vb));
                    if start(&va) && start(&vb) && starts.0 != starts.1 {
                        report.continuation = Some(Continuation {
                            starts,
                            ..Continuation::default()
                        });
                    } else {
                        // (The start messages of a continuation are stamped with each
                        // run's own start time.)
                        compare_times(
                            &mut report,
                            options,
                            &|| "/run message".into(),
                            ((ma.log_time, ma.publish_time), times_b),
                            (side_a.format, side_b.format),
                        );
                    }
                    // Keys under the message's type: start.config.seed, end.t, …
                    let kind = |v: &Value| {
                        v.get("type")
                            .and_then(|t| t.as_str())
                            .unwrap_or("run")
                            .to_string()
                    };
                    let (mut fa, mut fb) = (BTreeMap::new(), BTreeMap::new());
                    flatten(&kind(&va), &va, &mut fa);
                    flatten(&kind(&vb), &vb, &mut fb);
                    unknown_when_recovered(&mut fa);
                    unknown_when_recovered(&mut fb);
                    let keys: BTreeSet<&String> = fa.keys().chain(fb.keys()).collect();
                    run_keys.extend(keys.iter().map(|k| (*k).clone()));
                    for k in keys {
                        if options.ignores_key(k) {
                            continue;
                        }
                        let (x, y) = (fa.get(k), fb.get(k));
                        if x != y {
                            let show = |v: Option<&String>| {
                                v.cloned().unwrap_or_else(|| "(absent)".into())
                            };
                            report.metadata.push((k.clone(), show(x), show(y)));
                        }
                    }
                }
            }
            Topic::Collisions => {
                let mut bb = msg.collisions().map_err(bad_b)?;
                side_b.resolve(&mut bb).map_err(bad_b)?;
                for k in 0..bb.len() {
                    let rb = bb.get(k);
                    let mut index = b_records;
                    b_records += 1;
                    // The next record of A (of B's run index, when the logs begin at
                    // different collisions: A's earlier ones are passed over).
                    let run_index = bb.first_index + k as u64;
                    loop {
                        while !a_done && ra.at >= ra.batch.len() {
                            match pending.next(&rx, Topic::Collisions) {
                                Some(m) => {
                                    ra.batch = CollisionBatch::decode(&m.data).map_err(bad_a)?;
                                    side_a.resolve(&mut ra.batch).map_err(bad_a)?;
                                    ra.at = 0;
                                    ra.times = (m.log_time, m.publish_time);
                                }
                                None => a_done = true,
                            }
                        }
                        if a_done
                            || report.continuation.is_none()
                            || ra.batch.first_index + ra.at as u64 >= run_index
                        {
                            break;
                        }
                        ra.at += 1;
                        a_records += 1;
                    }
                    if a_done {
                        continue;
                    }
                    if let Some(c) = report.continuation.as_mut() {
                        if ra.batch.first_index + ra.at as u64 != run_index {
                            // B's record is past A's start: only B holds it.
                            continue;
                        }
                        c.compared += 1;
                        index = run_index;
                    }
                    let rec_a = ra.batch.get(ra.at);
                    ra.at += 1;
                    a_records += 1;
                    let fields: [(&str, bool, String, String); 5] = [
                        (
                            "t",
                            options.close(rec_a.t, rb.t),
                            format!("{:?}", rec_a.t),
                            format!("{:?}", rb.t),
                        ),
                        ("i", rec_a.i == rb.i, rec_a.i.to_string(), rb.i.to_string()),
                        ("j", rec_a.j == rb.j, rec_a.j.to_string(), rb.j.to_string()),
                        (
                            "g",
                            options.close(rec_a.g, rb.g),
                            format!("{:?}", rec_a.g),
                            format!("{:?}", rb.g),
                        ),
                        (
                            "eps",
                            options.close(rec_a.eps, rb.eps),
                            format!("{:?}", rec_a.eps),
                            format!("{:?}", rb.eps),
                        ),
                    ];
                    let first = fields
                        .into_iter()
                        .find(|(name, same, _, _)| !same && !options.ignore.contains(*name));
                    if let Some((field, _, va, vb)) = first {
                        report.differing_records += 1;
                        if report.first_divergence.is_none() {
                            report.first_divergence = Some(Divergence {
                                index,
                                t: rec_a.t,
                                disks_a: (rec_a.i, rec_a.j),
                                disks_b: (rb.i, rb.j),
                                field: field.to_string(),
                                a: va,
                                b: vb,
                            });
                        }
                    }
                }
                // Batches of the same records: their message times too.
                if !a_done && !bb.is_empty() && ra.batch.first_index == bb.first_index {
                    compare_times(
                        &mut report,
                        options,
                        &|| format!("collision batch from record {}", bb.first_index),
                        (ra.times, times_b),
                        (side_a.format, side_b.format),
                    );
                }
            }
            Topic::Energy => {
                let sb = msg.energy().map_err(bad_b)?;
                let mut paired = None;
                if let Some(c) = report.continuation.as_mut() {
                    // Paired by time: A's samples before B's pass unpaired.
                    let next_a = || -> Result<Option<(Owned, EnergySample)>> {
                        let Some(m) = pending.next(&rx, Topic::Energy) else {
                            return Ok(None);
                        };
                        let s =
                            serde_json::from_slice(&m.data).map_err(|e| bad_a(e.to_string()))?;
                        Ok(Some((m, s)))
                    };
                    let counts = (&mut c.paired_samples, &mut c.unpaired_samples);
                    paired = pair_by_time(sb.t, &mut held_sample, next_a, |s| s.t, counts)?;
                } else if let Some(ma) = pending.next(&rx, Topic::Energy) {
                    let sa: EnergySample =
                        serde_json::from_slice(&ma.data).map_err(|e| bad_a(e.to_string()))?;
                    paired = Some((ma, sa));
                }
                if sb.grid == "end" {
                    end_sample_t.1 = Some(sb.t);
                }
                if let Some((ma, sa)) = paired {
                    if sa.grid == "end" {
                        end_sample_t.0 = Some(sa.t);
                    }
                    if let Some(held) = stop_sample.take() {
                        // A pair after it: it was no log's last sample.
                        held.count(true, &mut report);
                    }
                    let o = match report.continuation {
                        Some(_) => &continued_samples,
                        None => options,
                    };
                    let times = ((ma.log_time, ma.publish_time), times_b);
                    let formats = (side_a.format, side_b.format);
                    let what = || format!("energy sample at t = {}", sa.t);
                    let difference = sample_difference(&sa, &sb, o);
                    // One log's end sample against the other's next one, later.
                    let a_stopped = sa.grid == "end" && sb.grid != "end" && sb.t > sa.t;
                    let b_stopped = sb.grid == "end" && sa.grid != "end" && sa.t > sb.t;
                    let pair = HeldPair::new(
                        (options, &what, times, formats),
                        difference,
                        a_stopped,
                        (sa.t, sb.t),
                        sample_pairs,
                    );
                    stop_sample = pair.count_unless(a_stopped || b_stopped, true, &mut report);
                    sample_pairs += 1;
                }
            }
            Topic::Log => {
                // What the runs said, text and time (a note is no part of the physics,
                // but two event-identical runs say the same).
                let vb: Value =
                    serde_json::from_slice(msg.data).map_err(|e| bad_b(e.to_string()))?;
                if let Some(ma) = pending.next(&rx, Topic::Log) {
                    let va: Value =
                        serde_json::from_slice(&ma.data).map_err(|e| bad_a(e.to_string()))?;
                    for key in ["t", "level", "message"] {
                        let key_path = format!("log.{key}");
                        if va.get(key) != vb.get(key) && !options.ignore.contains(&key_path) {
                            report.metadata.push((
                                key_path,
                                va.get(key).map_or("-".into(), |v| v.to_string()),
                                vb.get(key).map_or("-".into(), |v| v.to_string()),
                            ));
                        }
                    }
                }
            }
            Topic::Snapshots => {
                let sb = msg.snapshot().map_err(bad_b)?;
                side_b.snapshot(&sb);
                let mut paired = None;
                if let Some(c) = report.continuation.as_mut() {
                    // Paired by time (not by index: a run stopped off the snapshot
                    // marks took one there, which the resumed run numbers on from): A's
                    // before B's first pass unpaired, each still read for its resolver.
                    let next_a = || -> Result<Option<(Owned, Snapshot)>> {
                        let Some(m) = pending.next(&rx, Topic::Snapshots) else {
                            return Ok(None);
                        };
                        let s = Snapshot::decode(&m.data).map_err(bad_a)?;
                        side_a.snapshot(&s);
                        Ok(Some((m, s)))
                    };
                    let counts = (&mut c.paired_snapshots, &mut c.unpaired_snapshots);
                    paired = pair_by_time(sb.time, &mut held_snapshot, next_a, |s| s.time, counts)?;
                } else if let Some(ma) = pending.next(&rx, Topic::Snapshots) {
                    let sa = Snapshot::decode(&ma.data).map_err(bad_a)?;
                    side_a.snapshot(&sa);
                    paired = Some((ma, sa));
                }
                if let Some((ma, sa)) = paired {
                    let o = match report.continuation {
                        Some(_) => &continued_snapshots,
                        None => options,
                    };
                    let times = ((ma.log_time, ma.publish_time), times_b);
                    let formats = (side_a.format, side_b.format);
                    let what = || format!("snapshot {}", sa.index);
                    let difference = snapshot_difference(&sa, &sb, o);
                    if let Some(held) = stop_snapshot.take() {
                        // A pair after it: it was no log's last snapshot.
                        held.count(false, &mut report);
                    }
                    // The earlier of two snapshots at different times may be its log's
                    // final one, at its stop: known once its end sample is seen (which
                    // may come later in this pass), and no other pair follows.
                    let pair = HeldPair::new(
                        (options, &what, times, formats),
                        difference,
                        sa.time < sb.time,
                        (sa.time, sb.time),
                        snapshot_pairs,
                    );
                    stop_snapshot = pair.count_unless(sa.time != sb.time, false, &mut report);
                    snapshot_pairs += 1;
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    // What is left of A.
    while !a_done && ra.at < ra.batch.len() {
        ra.at += 1;
        a_records += 1;
    }
    let left: Vec<Owned> = pending.queues.into_values().flatten().collect();
    if let Some(c) = report.continuation.as_mut() {
        c.unpaired_samples.0 += u64::from(held_sample.is_some());
        c.unpaired_snapshots.0 += u64::from(held_snapshot.is_some());
    }
    for m in left.into_iter().chain(rx.iter()) {
        match (m.topic, report.continuation.as_mut()) {
            (Topic::Collisions, _) => {
                a_records += CollisionBatch::decode(&m.data).map_err(bad_a)?.len() as u64;
            }
            (Topic::Energy, Some(c)) => c.unpaired_samples.0 += 1,
            (Topic::Snapshots, Some(c)) => c.unpaired_snapshots.0 += 1,
            _ => {}
        }
    }
    drop(rx);
    let summary_a = handle
        .join()
        .map_err(|_| Error::bad_log(a, "the reading thread failed"))??;
    for (path, summary) in [(a, &summary_a), (b, &summary_b)] {
        if let Some(damage) = &summary.damage {
            return Err(Error::bad_log(
                path,
                format!(
                    "damaged ({damage}); diff compares whole logs: recover it first \
                     (granlog recover {} NEW.mcap) and compare the copy",
                    path.display()
                ),
            ));
        }
    }
    let unknown = options.unknown_ignores(&run_keys);
    if !unknown.is_empty() {
        return Err(Error::argument(
            "ignore",
            format!(
                "no such field: {}; the fields are {}, and the /run keys such as config.seed \
                 or end.events",
                unknown.join(", "),
                FIELDS.join(", ") + ", publish_time"
            ),
        ));
    }
    report.collisions = (a_records, b_records);
    resolve_stop(
        &mut report,
        (stop_sample, sample_pairs),
        (stop_snapshot, snapshot_pairs),
        end_sample_t,
    );
    // A continuation's lengths differ by design: what both hold was compared.
    if report.first_divergence.is_none() && a_records != b_records && report.continuation.is_none()
    {
        report.first_divergence = Some(Divergence {
            index: a_records.min(b_records),
            t: f64::NAN,
            disks_a: (0, 0),
            disks_b: (0, 0),
            field: "length".into(),
            a: format!("{a_records} records"),
            b: format!("{b_records} records"),
        });
    }
    let topics: BTreeSet<&String> = summary_a
        .messages
        .keys()
        .chain(summary_b.messages.keys())
        .collect();
    for t in topics {
        // Snapshots by count, not by their messages: how many pieces a snapshot is
        // written in (one in format 2, N / 2048 in format 3) is not a difference.
        let (x, y) = if t == crate::log::format::TOPIC_SNAPSHOTS {
            (summary_a.snapshots, summary_b.snapshots)
        } else {
            (
                summary_a.messages.get(t).copied().unwrap_or(0),
                summary_b.messages.get(t).copied().unwrap_or(0),
            )
        };
        if x != y {
            report.channels.push((t.clone(), x, y));
        }
    }
    Ok(report)
}

/// Decides what the held pairs were: one log's end sample and final snapshot, taken at
/// its stop where the other log went on (each its log's last of its kind, of the log
/// that holds fewer collision records, or as many, all of them the other's first), or
/// differences after all.
fn resolve_stop(
    report: &mut DiffReport,
    (sample, samples): (Option<HeldPair>, u64),
    (snapshot, snapshots): (Option<HeldPair>, u64),
    end_sample_t: (Option<f64>, Option<f64>),
) {
    let (a, b) = report.collisions;
    // Only where the records agree: of runs that differ, these are differences too.
    let agree = report.first_divergence.is_none() && report.differing_records == 0;
    let shorter = |held: &HeldPair| agree && if held.a_stopped { a <= b } else { b <= a };
    let at_stop = |held: &Option<HeldPair>, pairs: u64| {
        held.as_ref()
            .filter(|h| h.place + 1 == pairs && shorter(h))
            .map(|h| (h.a_stopped, h.t.0))
    };
    let end_sample = at_stop(&sample, samples);
    // The final snapshot is at its log's end sample's time, and goes with the end sample
    // held, if any, of the same log.
    let final_snapshot = at_stop(&snapshot, snapshots)
        .filter(|&(s, t)| if s { end_sample_t.0 } else { end_sample_t.1 } == Some(t))
        .filter(|(s, _)| end_sample.is_none_or(|(e, _)| e == *s));
    let stopped = end_sample.or(final_snapshot).map(|(s, _)| s);
    if let Some(a_stopped) = stopped {
        report.at_stop = Some(AtStop {
            log: if a_stopped { "A" } else { "B" }.into(),
            end_sample: end_sample.map(|(_, t)| t),
            final_snapshot: final_snapshot.map(|(_, t)| t),
        });
    }
    if end_sample.is_none() {
        if let Some(h) = sample {
            h.count(true, report);
        }
    }
    if final_snapshot.is_none() {
        if let Some(h) = snapshot {
            h.count(false, report);
        }
    }
}

fn sample_difference(a: &EnergySample, b: &EnergySample, o: &DiffOptions) -> Option<String> {
    let floats = [
        ("t", a.t, b.t),
        ("temperature", a.temperature, b.temperature),
        ("kinetic_energy", a.kinetic_energy, b.kinetic_energy),
        (
            "collisions_per_particle",
            a.collisions_per_particle,
            b.collisions_per_particle,
        ),
        ("dissipated", a.dissipated, b.dissipated),
        ("momentum", a.momentum[0], b.momentum[0]),
        ("momentum", a.momentum[1], b.momentum[1]),
    ];
    for (name, x, y) in floats {
        if !o.ignore.contains(name) && !o.close(x, y) {
            return Some(format!("sample at t = {}: {name} {x:?} vs {y:?}", a.t));
        }
    }
    let ints = [
        ("collisions", a.collisions, b.collisions),
        ("events", a.events, b.events),
    ];
    for (name, x, y) in ints {
        if !o.ignore.contains(name) && x != y {
            return Some(format!("sample at t = {}: {name} {x} vs {y}", a.t));
        }
    }
    if !o.ignore.contains("grid") && a.grid != b.grid {
        return Some(format!(
            "sample at t = {}: grid {} vs {}",
            a.t, a.grid, b.grid
        ));
    }
    None
}

fn snapshot_difference(a: &Snapshot, b: &Snapshot, o: &DiffOptions) -> Option<String> {
    let head = format!("snapshot {} (t = {})", a.index, a.time);
    if a.vx.len() != b.vx.len() {
        return Some(format!("{head}: {} disks vs {}", a.vx.len(), b.vx.len()));
    }
    if !o.ignore.contains("time") && !o.close(a.time, b.time) {
        return Some(format!("{head}: time {:?} vs {:?}", a.time, b.time));
    }
    if !o.ignore.contains("collisions") && a.collisions != b.collisions {
        return Some(format!(
            "{head}: after {} collisions vs {}",
            a.collisions, b.collisions
        ));
    }
    if !o.ignore.contains("index") && a.index != b.index {
        return Some(format!("{head}: index {} vs {}", a.index, b.index));
    }
    let cols: [(&str, &[f64], &[f64]); 7] = [
        ("x", &a.x, &b.x),
        ("y", &a.y, &b.y),
        ("vx", &a.vx, &b.vx),
        ("vy", &a.vy, &b.vy),
        ("x_ref", &a.x_ref, &b.x_ref),
        ("y_ref", &a.y_ref, &b.y_ref),
        ("t_ref", &a.t_ref, &b.t_ref),
    ];
    for (name, x, y) in cols {
        if o.ignore.contains(name) {
            continue;
        }
        let differing = (0..x.len()).filter(|&k| !o.close(x[k], y[k])).count();
        if differing > 0 {
            let k = (0..x.len()).find(|&k| !o.close(x[k], y[k])).unwrap();
            return Some(format!(
                "{head}: {name} differs for {differing} disks, first disk {k}: {:?} vs {:?}",
                x[k], y[k]
            ));
        }
    }
    if !o.ignore.contains("n_coll") && a.n_coll != b.n_coll {
        return Some(format!("{head}: n_coll differs"));
    }
    None
}

/// The statistical comparison of two runs that are not event-identical.
#[derive(Debug, Clone, Serialize)]
pub struct StatsDiff {
    /// Largest relative difference of T(t) over the common logarithmic time grid.
    pub max_temperature_difference: f64,
    /// Where it occurs.
    pub at_time: f64,
    /// Points of the common grid compared.
    pub grid_points: usize,
    /// Kolmogorov–Smirnov distance between the scaled speed distributions c = v/v_T of the
    /// last snapshots.
    pub ks_distance: f64,
    /// The KS distance that two samples of these sizes exceed with probability 1 %.
    pub ks_critical: f64,
    /// The tolerance on T(t) used for the verdict.
    pub threshold: f64,
    /// Whether both are within their bounds.
    pub equal: bool,
}

/// (t, T) pairs of a log's energy samples.
type TemperatureSeries = Vec<(f64, f64)>;

/// The energy samples and the last snapshot's scaled speeds of a log.
fn stats_inputs(path: &Path) -> Result<(TemperatureSeries, Vec<f64>)> {
    let mut temps = Vec::new();
    let mut speeds = Vec::new();
    read_log(path, |msg| {
        match msg.topic {
            Topic::Energy => {
                let s = msg.energy().map_err(|m| Error::bad_log(path, m))?;
                temps.push((s.t, s.temperature));
            }
            Topic::Snapshots => {
                let s = msg.snapshot().map_err(|m| Error::bad_log(path, m))?;
                let v2: Vec<f64> = s.vx.iter().zip(&s.vy).map(|(a, b)| a * a + b * b).collect();
                let mean = v2.iter().sum::<f64>() / v2.len() as f64;
                speeds = v2.iter().map(|w| (w / mean).sqrt()).collect();
            }
            _ => {}
        }
        Ok(Flow::Continue)
    })?;
    if temps.len() < 2 || speeds.is_empty() {
        return Err(Error::bad_log(
            path,
            "too few energy samples or no snapshot to compare",
        ));
    }
    Ok((temps, speeds))
}

/// log T at time t by linear interpolation in log t (samples ascending in t).
fn interpolate(samples: &[(f64, f64)], t: f64) -> Option<f64> {
    let k = samples.partition_point(|s| s.0 < t);
    if k == 0 || k >= samples.len() {
        return samples.get(k).filter(|s| s.0 == t).map(|s| s.1);
    }
    let (a, b) = (samples[k - 1], samples[k]);
    if a.0 <= 0.0 {
        return Some(b.1);
    }
    let w = (t.ln() - a.0.ln()) / (b.0.ln() - a.0.ln());
    Some((a.1.ln() * (1.0 - w) + b.1.ln() * w).exp())
}

/// Compares two runs statistically: T(t) on a common logarithmic time grid (40 points per
/// decade over the time both cover) within `threshold` relative, and the distributions of
/// scaled speeds in the last snapshots by a two-sample Kolmogorov–Smirnov test at 1 %.
pub fn diff_stats(a: &Path, b: &Path, threshold: f64) -> Result<StatsDiff> {
    let (ta, mut ca) = stats_inputs(a)?;
    let (tb, mut cb) = stats_inputs(b)?;
    let start = ta
        .iter()
        .chain(&tb)
        .map(|s| s.0)
        .filter(|&t| t > 0.0)
        .fold(f64::INFINITY, f64::min);
    let end = ta.last().unwrap().0.min(tb.last().unwrap().0);
    let (mut worst, mut at, mut points) = (0.0f64, 0.0, 0);
    if start < end {
        let steps = ((end / start).log10() * 40.0).ceil() as usize;
        for k in 0..=steps {
            let t = (start * (end / start).powf(k as f64 / steps.max(1) as f64)).min(end);
            if let (Some(x), Some(y)) = (interpolate(&ta, t), interpolate(&tb, t)) {
                points += 1;
                let rel = (x - y).abs() / x.max(y);
                if rel > worst {
                    worst = rel;
                    at = t;
                }
            }
        }
    }
    ca.sort_by(f64::total_cmp);
    cb.sort_by(f64::total_cmp);
    let (n, m) = (ca.len(), cb.len());
    let (mut i, mut j, mut d) = (0usize, 0usize, 0.0f64);
    while i < n && j < m {
        let x = ca[i].min(cb[j]);
        while i < n && ca[i] <= x {
            i += 1;
        }
        while j < m && cb[j] <= x {
            j += 1;
        }
        d = d.max((i as f64 / n as f64 - j as f64 / m as f64).abs());
    }
    // c(α) = sqrt(−ln(α/2)/2) = 1.628 for α = 1 %.
    let critical = 1.628 * ((n + m) as f64 / (n * m) as f64).sqrt();
    Ok(StatsDiff {
        max_temperature_difference: worst,
        at_time: at,
        grid_points: points,
        ks_distance: d,
        ks_critical: critical,
        threshold,
        equal: points > 0 && worst <= threshold && d <= critical,
    })
}
