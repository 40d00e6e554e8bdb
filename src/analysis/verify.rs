//! `granlog replay --verify`: everything a log states that can be recomputed from the log
//! itself is recomputed and compared, bit for bit where the engine's arithmetic is
//! repeated, and the first thing that does not hold is named.
//!
//! What is checked:
//! - the `/run` start message: the derived parameters (L, n, g2, and the cell grid for a
//!   log of this version) from the config, the program, units and generator names, the
//!   format version, the MCAP header's library string, and the Metadata record against
//!   the start message;
//! - the first snapshot: for a new run of this version, the initial state regenerated
//!   from the config and its seed; for any run, its positions from its reference
//!   columns, its collision counts (Σ n_coll = 2C) and, for a resumed run, the snapshot
//!   `resumed_from` names;
//! - every collision record, replayed with the engine's own state transition from the
//!   first snapshot ([`crate::analysis::replay::Replayer`]): ids, time order, impact speed and
//!   restitution coefficient;
//! - every energy sample: its time and grid against the sample grid recomputed from the
//!   config ([`crate::run::SampleGrid`]), its collision count against the records around
//!   its time, and T, kinetic energy, 2C/N, energy dissipated and momentum against the
//!   replayed state; its event count never decreasing;
//! - every later snapshot: all its columns against the replayed state, its index, and its
//!   collision count against the snapshot marks recomputed from the config
//!   ([`crate::run::SnapshotMarks`]);
//! - the end message: time, collisions, T, energy dissipated and events against the
//!   replay and the end sample, the stop reason against the stop conditions; its counts
//!   and the MCAP summary's against the data (the reader, [`crate::log::read_log`]).
//!
//! Not recomputable from a log: the engine's event counts between samples (cell
//! crossings and stale predictions depend on the cell grid, not on the collisions), the
//! wall-clock limit, and the `--check-every` report.
//!
//! Samples and snapshots are matched with the records by the collision counts they carry,
//! never by where they stand in the file.

use std::collections::VecDeque;
use std::path::Path;

use serde_json::Value;

use crate::analysis::replay::{log_config, Mismatch, Replayer};
use crate::config::CollisionLevel;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::log::collisions::Columns;
use crate::log::{read_log, CollisionBatch, Flow, LogMessage, LogSummary, Snapshot, Topic};
use crate::run::observer::{EnergySample, RunEnd, StopReason};
use crate::run::{SampleGrid, SnapshotMarks};

/// What [`verify_log`] found.
#[derive(Debug, Clone)]
pub struct Verification {
    /// The log's summary.
    pub summary: LogSummary,
    /// Collision records replayed (and found right) before the first mismatch, if any:
    /// the run index one past the last good record.
    pub collisions: u64,
    /// Collision records replayed in this file.
    pub records: u64,
    /// Snapshots that hold, the first included, in file order.
    pub snapshots: u64,
    /// Energy samples that hold, in file order.
    pub samples: u64,
    /// Whether the first snapshot was compared with the initial state regenerated from
    /// the seed (a new run recorded by this version).
    pub initial_state_regenerated: bool,
    /// The first disagreement, if any.
    pub mismatch: Option<Mismatch>,
    /// Where the replay stopped: the time of its last record (or snapshot), its kinetic
    /// energy and its running sum of energy losses.
    pub replay_end: Option<(f64, f64, f64)>,
}

/// A snapshot or sample waiting for the replay to reach its collision count.
enum Due {
    Sample(EnergySample),
    Snapshot(Box<Snapshot>),
}

impl Due {
    fn collisions(&self) -> u64 {
        match self {
            Due::Sample(s) => s.collisions,
            Due::Snapshot(s) => s.collisions,
        }
    }
}

/// One record as the log gives it: g and ε where stored.
struct Rec {
    t: f64,
    i: u32,
    j: u32,
    g: Option<f64>,
    eps: Option<f64>,
}

/// The checks of one pass, fed the log's messages in file order.
pub struct Verifier<'a> {
    path: &'a Path,
    config: Option<Config>,
    start: Option<Value>,
    replayer: Option<Replayer>,
    /// Samples and snapshots not yet reached, in file order.
    due: VecDeque<Due>,
    grid: Option<SampleGrid>,
    marks: Option<SnapshotMarks>,
    /// The next snapshot index expected.
    next_index: u64,
    /// The last sample that held.
    last_sample: Option<EnergySample>,
    /// A snapshot off the marks: it can only be the final one.
    off_mark: Option<(u64, u64, f64)>,
    samples: u64,
    snapshots: u64,
    records: u64,
    regenerated: bool,
    /// A log of format 2 on: its records name the lower id first and are at the contact
    /// time predicted from the two disks' reference states (the engine has done both
    /// since before format 2; the collision rule is symmetric to the bit, so a record
    /// with its disks swapped would replay the same).
    format2: bool,
    /// The log's format version.
    format: u64,
    /// The last sample counted is the end sample, the last snapshot counted one off the
    /// marks: each holds only as the log's last, which its end message confirms.
    provisional_sample: bool,
    provisional_snapshot: bool,
    mismatch: Option<Mismatch>,
}

fn mismatch(what: impl Into<String>, detail: impl Into<String>) -> Mismatch {
    Mismatch {
        what: what.into(),
        detail: detail.into(),
    }
}

/// Bits of two f64, equal.
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

impl<'a> Verifier<'a> {
    /// A verifier of the log at `path` (named in errors).
    pub fn new(path: &'a Path) -> Self {
        Verifier {
            path,
            config: None,
            start: None,
            replayer: None,
            due: VecDeque::new(),
            grid: None,
            marks: None,
            next_index: 0,
            last_sample: None,
            off_mark: None,
            samples: 0,
            snapshots: 0,
            records: 0,
            regenerated: false,
            format2: false,
            format: 0,
            provisional_sample: false,
            provisional_snapshot: false,
            mismatch: None,
        }
    }

    /// The replay so far (after the first snapshot).
    pub fn replayer(&self) -> Option<&Replayer> {
        self.replayer.as_ref()
    }

    /// Snapshots that held so far, the first included.
    pub fn snapshots(&self) -> u64 {
        self.snapshots
    }

    /// Samples that held so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The first mismatch, once found.
    pub fn mismatch(&self) -> Option<&Mismatch> {
        self.mismatch.as_ref()
    }

    /// Checks one message; [`Flow::Stop`] once a mismatch is found. `Err`: the message
    /// cannot be read at all.
    pub fn message(&mut self, msg: &LogMessage) -> Result<Flow> {
        let bad = |m: String| Error::bad_log(self.path, m);
        let outcome = match msg.topic {
            Topic::Run => {
                let v = msg.run().map_err(bad)?;
                match v.get("type").and_then(Value::as_str) {
                    Some("start") => {
                        let outcome = self.start(v);
                        let level = self.config.as_ref().map(|c| c.record.collisions);
                        if level == Some(CollisionLevel::Off) {
                            return Err(Error::OutOfRange {
                                path: self.path.to_path_buf(),
                                message: "this log records no collisions (record.collisions = \
                                          off), so there is nothing to replay or verify; info, \
                                          stats and export read its samples and snapshots"
                                    .into(),
                            });
                        }
                        outcome
                    }
                    _ => Ok(()), // the end message: checked by `finish`
                }
            }
            Topic::Energy => {
                let s = msg.energy().map_err(bad)?;
                self.queue(Due::Sample(s))
            }
            // What the run said: no part of the state (the reader checked its form).
            Topic::Log => Ok(()),
            Topic::Snapshots => {
                let snap = msg.snapshot().map_err(bad)?;
                if self.replayer.is_none() {
                    self.first_snapshot(snap)
                } else {
                    self.queue(Due::Snapshot(Box::new(snap)))
                }
            }
            Topic::Collisions => {
                let batch = msg.collisions().map_err(bad)?;
                if self.replayer.is_none() {
                    return Err(bad("collision records before the first snapshot".into()));
                }
                let mut outcome = self.reach().and_then(|()| self.level_holds(&batch));
                let mut k = 0;
                while outcome.is_ok() && k < batch.len() {
                    outcome = self.reach().and_then(|()| self.apply(&batch, k));
                    self.records += outcome.is_ok() as u64;
                    k += 1;
                }
                outcome
            }
        };
        if let Err(m) = outcome.and_then(|()| self.reach()) {
            self.mismatch = Some(m);
            return Ok(Flow::Stop);
        }
        Ok(Flow::Continue)
    }

    /// The start message against the config it carries.
    fn start(&mut self, v: Value) -> std::result::Result<(), Mismatch> {
        let config = log_config(self.path, Some(&v))
            .map_err(|e| mismatch("the /run start message", e.to_string()))?;
        let what = "the /run start message";
        // Every recording's config validated; the sample grid and the snapshot marks are
        // built from it (a negative spacing would never advance).
        config
            .validate()
            .map_err(|e| mismatch(what, format!("its config does not validate: {e}")))?;
        let derived = v.get("derived").cloned().unwrap_or(Value::Null);
        let num = |k: &str| derived.get(k).and_then(Value::as_f64);
        let l = crate::physics::theory::box_length(config.n, config.eta, config.sigma);
        let expect = [
            ("derived.box_length", num("box_length"), l),
            (
                "derived.number_density",
                num("number_density"),
                config.n as f64 / (l * l),
            ),
            (
                "derived.g2",
                num("g2"),
                crate::physics::theory::g2_contact(config.eta),
            ),
        ];
        for (key, recorded, computed) in expect {
            if !recorded.is_some_and(|x| same(x, computed)) {
                return Err(mismatch(
                    what,
                    format!("{key} is {recorded:?}, the config gives {computed:?}"),
                ));
            }
        }
        let version = v.get("version").and_then(Value::as_str).unwrap_or("");
        let ours = version == env!("CARGO_PKG_VERSION");
        if ours {
            let cells = crate::engine::initial_cells_per_side(&config);
            let recorded = derived.get("cells_per_side").and_then(Value::as_u64);
            if recorded != Some(cells as u64) {
                return Err(mismatch(
                    what,
                    format!("derived.cells_per_side is {recorded:?}, the config gives {cells}"),
                ));
            }
        }
        let format = v.get("format_version").and_then(Value::as_u64).unwrap_or(0);
        if !(1..=crate::log::format::FORMAT_VERSION as u64).contains(&format) {
            return Err(mismatch(what, format!("format_version {format}")));
        }
        if v.get("program").and_then(Value::as_str) != Some("granlog") {
            return Err(mismatch(what, "program is not granlog"));
        }
        if format >= 2 {
            let units = crate::log::format::units(format);
            if v.get("units") != Some(&serde_json::json!(units)) {
                return Err(mismatch(what, "units are not granlog's"));
            }
            if v.get("rng").and_then(Value::as_str) != Some(crate::rng::RNG_NAME) {
                return Err(mismatch(what, "rng is not granlog's generator"));
            }
        }
        self.format2 = format >= 2;
        self.format = format;
        self.grid = Some(SampleGrid::new(&config));
        self.config = Some(config);
        self.start = Some(v);
        Ok(())
    }

    /// The first snapshot: the replay starts from it.
    fn first_snapshot(&mut self, snap: Snapshot) -> std::result::Result<(), Mismatch> {
        let what = || format!("snapshot {} (t = {}), the first", snap.index, snap.time);
        let (Some(config), Some(start)) = (&self.config, &self.start) else {
            return Err(mismatch(what(), "before the /run start message"));
        };
        let resumed = start.pointer("/derived/resumed_from");
        match resumed {
            Some(from) => {
                let said = (
                    from.get("snapshot").and_then(Value::as_u64),
                    from.get("time").and_then(Value::as_f64),
                    from.get("collisions").and_then(Value::as_u64),
                );
                if said.0 != Some(snap.index)
                    || !said.1.is_some_and(|t| same(t, snap.time))
                    || said.2 != Some(snap.collisions)
                {
                    return Err(mismatch(
                        what(),
                        format!("resumed_from says snapshot {said:?} (index, time, collisions)"),
                    ));
                }
                // Format 4 on, the state it took over is bound to the start message.
                if self.format >= 4 {
                    let digest = format!("{:016x}", snap.state_digest());
                    match from.get("state_digest").and_then(Value::as_str) {
                        Some(said) if said == digest => {}
                        said => {
                            return Err(mismatch(
                                what(),
                                format!(
                                    "its state digest is {digest}, resumed_from says {}",
                                    said.unwrap_or("none")
                                ),
                            ));
                        }
                    }
                }
            }
            None => {
                if snap.index != 0 || !same(snap.time, 0.0) || snap.collisions != 0 {
                    return Err(mismatch(what(), "a new run starts at t = 0, snapshot 0"));
                }
            }
        }
        let counted: u64 = snap.n_coll.iter().map(|&c| c as u64).sum();
        if counted != 2 * snap.collisions {
            return Err(mismatch(
                what(),
                format!(
                    "its disks count {counted} collisions, twice its {} would be {}",
                    snap.collisions,
                    2 * snap.collisions
                ),
            ));
        }
        if snap.len() as u64 != config.n {
            return Err(mismatch(
                what(),
                format!("{} disks, the config says {}", snap.len(), config.n),
            ));
        }
        let version = start.get("version").and_then(Value::as_str);
        if resumed.is_none() && version == Some(env!("CARGO_PKG_VERSION")) {
            check_initial_state(config, &snap).map_err(|d| mismatch(what(), d))?;
            self.regenerated = true;
        }
        let r = Replayer::from_snapshot(config, &snap);
        // Its positions follow from its reference columns.
        r.check_snapshot(&snap)?;
        self.marks = Some(SnapshotMarks::after(config, snap.collisions));
        if let Some(g) = self.grid.as_mut() {
            g.advance(snap.time);
        }
        self.next_index = snap.index + 1;
        self.replayer = Some(r);
        self.snapshots = 1;
        // The start sample came before it: it takes the snapshot's time and count.
        if let Some(Due::Sample(s)) = self.due.front() {
            if s.grid == "start" {
                let s = s.clone();
                self.due.pop_front();
                self.first_sample(&s)?;
            }
        }
        Ok(())
    }

    /// The start sample: the energy bookkeeping starts from it.
    fn first_sample(&mut self, s: &EnergySample) -> std::result::Result<(), Mismatch> {
        let r = self.replayer.as_mut().expect("after the first snapshot");
        let what = format!("energy sample at t = {} (the start)", s.t);
        if !same(s.t, r.now) || s.collisions != r.collisions {
            return Err(mismatch(
                what,
                format!(
                    "taken at t = {} after {} collisions, the first snapshot at t = {} after {}",
                    s.t, s.collisions, r.now, r.collisions
                ),
            ));
        }
        let resumed = self
            .start
            .as_ref()
            .and_then(|v| v.pointer("/derived/resumed_from"))
            .is_some();
        if !resumed && !same(s.dissipated, 0.0) {
            return Err(mismatch(
                what,
                "a new run has dissipated nothing at its start",
            ));
        }
        if resumed && self.format >= 4 {
            let said = self
                .start
                .as_ref()
                .and_then(|v| v.pointer("/derived/resumed_from/dissipated"))
                .and_then(Value::as_f64);
            if !said.is_some_and(|d| same(d, s.dissipated)) {
                return Err(mismatch(
                    what,
                    format!("dissipated {}, resumed_from says {said:?}", s.dissipated),
                ));
            }
        }
        // The sum the bookkeeping starts from, if the sample holds (recover writes the
        // replay's sum into the end message of a copy that may lack the sample).
        r.dissipated = s.dissipated;
        let held = self.check_sample(s);
        if held.is_err() {
            self.replayer
                .as_mut()
                .expect("after the first snapshot")
                .dissipated = 0.0;
        }
        held
    }

    /// Queues a sample or a later snapshot until the replay reaches its collision count.
    fn queue(&mut self, due: Due) -> std::result::Result<(), Mismatch> {
        if let (Due::Sample(s), None) = (&due, &self.replayer) {
            if s.grid != "start" {
                return Err(mismatch(
                    format!("energy sample at t = {}", s.t),
                    "before the first snapshot, and not the start sample",
                ));
            }
        }
        self.due.push_back(due);
        Ok(())
    }

    /// Applies one record; a sample taken after exactly the records before it must not
    /// be later than it.
    /// A batch's kind against the config's recording level.
    fn level_holds(&self, batch: &CollisionBatch) -> std::result::Result<(), Mismatch> {
        let compact = batch.columns == Columns::Compact;
        let level = self.config.as_ref().map(|c| c.record.collisions);
        if compact == (level == Some(CollisionLevel::Compact)) {
            return Ok(());
        }
        Err(mismatch(
            format!("collision batch at record {}", batch.first_index),
            format!(
                "{} records in a log whose config says record.collisions = {}",
                if compact { "compact" } else { "full" },
                level.map_or("?", CollisionLevel::name)
            ),
        ))
    }

    fn apply(&mut self, batch: &CollisionBatch, k: usize) -> std::result::Result<(), Mismatch> {
        let r = self.replayer.as_mut().expect("after the first snapshot");
        let rec = &Rec {
            t: r.record_time(batch, k)?,
            i: batch.i[k],
            j: batch.j[k],
            g: batch.g.get(k).copied(),
            eps: batch.eps.get(k).copied(),
        };
        if self.format2 && rec.i > rec.j {
            return Err(mismatch(
                format!(
                    "collision {} (t = {}, disks {} and {})",
                    r.collisions, rec.t, rec.i, rec.j
                ),
                "the higher id first: granlog records the lower id first",
            ));
        }
        // The engine executes a collision at the time it predicted from the two disks'
        // reference states alone (`collision::predict_pair`, format 2 on): a record's
        // time is that, to the bit. (Without this a time one unit in the last place off
        // could replay to the same impact speed, and vanish from the state by the next
        // collision of both disks.)
        let n = r.disks.len() as u32;
        if self.format2 && rec.i < n && rec.j < n && rec.i != rec.j {
            let predicted = r.contact_time(rec.i as usize, rec.j as usize, rec.t);
            if !same(predicted, rec.t) {
                return Err(mismatch(
                    format!(
                        "collision {} (t = {}, disks {} and {})",
                        r.collisions, rec.t, rec.i, rec.j
                    ),
                    format!("the disks' reference states put their contact at t = {predicted}"),
                ));
            }
        }
        if let Some(s) = self.last_sample.as_ref() {
            if s.collisions == r.collisions && rec.t < s.t {
                return Err(mismatch(
                    format!("energy sample at t = {}", s.t),
                    format!(
                        "taken after {} collisions, but collision {} is at t = {}, before it",
                        s.collisions, r.collisions, rec.t
                    ),
                ));
            }
        }
        r.step(rec.t, rec.i, rec.j, rec.g, rec.eps).map(|_| ())
    }

    /// Checks every queued sample and snapshot whose collision count the replay has
    /// reached.
    fn reach(&mut self) -> std::result::Result<(), Mismatch> {
        let Some(r) = self.replayer.as_ref() else {
            return Ok(());
        };
        let done = r.collisions;
        while let Some(due) = self.due.front() {
            let c = due.collisions();
            if c > done {
                break;
            }
            if c < done {
                let what = match due {
                    Due::Sample(s) => format!("energy sample at t = {}", s.t),
                    Due::Snapshot(s) => format!("snapshot {} (t = {})", s.index, s.time),
                };
                return Err(mismatch(
                    what,
                    format!("taken after {c} collisions, but it comes after record {done}"),
                ));
            }
            match self.due.pop_front().expect("front exists") {
                Due::Sample(s) => self.check_sample(&s)?,
                Due::Snapshot(s) => self.check_snapshot(&s)?,
            }
        }
        Ok(())
    }

    /// A sample (not the start one) against the replay and the sample grid.
    fn check_sample(&mut self, s: &EnergySample) -> std::result::Result<(), Mismatch> {
        let r = self.replayer.as_ref().expect("after the first snapshot");
        let config = self.config.as_ref().expect("with the first snapshot");
        let what = format!("energy sample at t = {} ({} collisions)", s.t, s.collisions);
        // Every run takes its start sample with its first snapshot.
        if self.last_sample.is_none() && s.grid != "start" {
            return Err(mismatch(
                what,
                "the first sample of the log, not its start sample",
            ));
        }
        if s.t < r.now {
            return Err(mismatch(
                what,
                format!(
                    "taken before collision {} at t = {}",
                    r.collisions - 1,
                    r.now
                ),
            ));
        }
        if let Some(prev) = &self.last_sample {
            if s.events < prev.events || s.t < prev.t {
                return Err(mismatch(
                    what,
                    format!(
                        "events {} at t = {} after {} at t = {}",
                        s.events, s.t, prev.events, prev.t
                    ),
                ));
            }
        }
        match s.grid.as_str() {
            "start" if self.last_sample.is_none() => {}
            "end" => {
                // Every grid point before the end has its sample (one at the end time
                // itself may not: the run can stop first).
                let next = self.grid.as_ref().expect("with the config").next();
                if next < s.t {
                    return Err(mismatch(
                        what,
                        format!("the end sample, but the grid's sample at t = {next} is missing"),
                    ));
                }
            }
            label => {
                let grid = self.grid.as_mut().expect("with the config");
                let t = grid.next();
                let expected = grid.advance(t);
                if !same(s.t, t) || label != expected {
                    return Err(mismatch(
                        what,
                        format!("on the {label} grid; the config's next sample is at t = {t} ({expected})"),
                    ));
                }
            }
        }
        if let Some(prev) = &self.last_sample {
            if prev.grid == "end" {
                return Err(mismatch(what, "after the end sample"));
            }
        }
        let n = config.n as f64;
        let e = r.kinetic_energy();
        let p = r.momentum();
        let checks = [
            ("kinetic energy", s.kinetic_energy, e),
            ("temperature", s.temperature, e / n),
            (
                "collisions per particle",
                s.collisions_per_particle,
                2.0 * s.collisions as f64 / n,
            ),
            ("energy dissipated", s.dissipated, r.dissipated),
            ("momentum x", s.momentum[0], p.x),
            ("momentum y", s.momentum[1], p.y),
        ];
        for (name, recorded, rebuilt) in checks {
            if !same(recorded, rebuilt) {
                return Err(mismatch(
                    what,
                    format!("{name} recorded {recorded:e}, from the collision records {rebuilt:e}"),
                ));
            }
        }
        self.provisional_sample = s.grid == "end";
        self.last_sample = Some(s.clone());
        self.samples += 1;
        Ok(())
    }

    /// A later snapshot against the replay and the snapshot marks.
    fn check_snapshot(&mut self, snap: &Snapshot) -> std::result::Result<(), Mismatch> {
        let r = self.replayer.as_ref().expect("after the first snapshot");
        let what = format!("snapshot {} (t = {})", snap.index, snap.time);
        if snap.index != self.next_index {
            return Err(mismatch(
                what,
                format!("index {}, expected {}", snap.index, self.next_index),
            ));
        }
        if let Some((index, ..)) = self.off_mark {
            return Err(mismatch(
                what,
                format!("after snapshot {index}, which is on no snapshot mark: only the final one may be"),
            ));
        }
        let marks = self.marks.as_mut().expect("with the first snapshot");
        if snap.collisions == marks.next() {
            if !same(snap.time, r.now) {
                return Err(mismatch(
                    what,
                    format!(
                        "taken at the mark after collision {} at t = {}",
                        snap.collisions - 1,
                        r.now
                    ),
                ));
            }
            marks.pass(snap.collisions);
        } else {
            // Only the final snapshot is off the marks; `finish` checks it is.
            self.off_mark = Some((snap.index, snap.collisions, snap.time));
        }
        if snap.time < r.now {
            return Err(mismatch(
                what,
                format!("before the last collision at t = {}", r.now),
            ));
        }
        r.check_snapshot(snap)?;
        self.next_index += 1;
        self.snapshots += 1;
        self.provisional_snapshot = self.off_mark.is_some();
        Ok(())
    }

    /// Checks what can only be checked at the end of the pass (the end message against
    /// the replay), and returns what was found.
    pub fn finish(mut self, summary: LogSummary) -> Result<Verification> {
        if self.replayer.is_none() && self.mismatch.is_none() {
            return Err(Error::bad_log(
                self.path,
                "no snapshot to start the replay from",
            ));
        }
        // The end message is checked wherever it was read, in a complete log or not (a
        // log damaged after it, or unfinished after it, is recovered with it if it holds).
        let mut confirmed = false;
        if let (None, Some(end), false) = (&self.mismatch, &summary.end, summary.stopped_early) {
            self.mismatch = check_counts(&summary, end).or_else(|| self.check_end(end));
            confirmed = self.mismatch.is_none();
        }
        // Unconfirmed, the end sample and a snapshot off the marks do not hold (recover
        // keeps what holds).
        if !confirmed {
            self.samples -= u64::from(self.provisional_sample);
            self.snapshots -= u64::from(self.provisional_snapshot);
        }
        let r = self.replayer.as_ref();
        Ok(Verification {
            collisions: r.map_or(0, |r| r.collisions),
            records: self.records,
            snapshots: self.snapshots,
            samples: self.samples,
            initial_state_regenerated: self.regenerated,
            replay_end: r.map(|r| (r.now, r.kinetic_energy(), r.dissipated)),
            mismatch: self.mismatch,
            summary,
        })
    }

    /// The end message against the replay.
    fn check_end(&self, end: &RunEnd) -> Option<Mismatch> {
        let r = self.replayer.as_ref()?;
        let config = self.config.as_ref()?;
        let what = "the /run end message";
        if let Some(s) = self.due.front() {
            return Some(mismatch(
                what,
                format!(
                    "the log ends after {} collisions, but a sample or snapshot was taken after {}",
                    r.collisions,
                    s.collisions()
                ),
            ));
        }
        if end.collisions != r.collisions {
            return Some(mismatch(
                what,
                format!(
                    "{} collisions, the records replay {}",
                    end.collisions, r.collisions
                ),
            ));
        }
        if end.t < r.now {
            return Some(mismatch(
                what,
                format!("t = {} before the last record at {}", end.t, r.now),
            ));
        }
        let n = config.n as f64;
        if !same(end.temperature, r.kinetic_energy() / n) || !same(end.dissipated, r.dissipated) {
            return Some(mismatch(
                what,
                format!(
                    "T = {:e}, dissipated {:e}; the records give {:e}, {:e}",
                    end.temperature,
                    end.dissipated,
                    r.kinetic_energy() / n,
                    r.dissipated
                ),
            ));
        }
        if let Some((index, collisions, time)) = self.off_mark {
            if collisions != end.collisions || !same(time, end.t) {
                return Some(mismatch(
                    format!("snapshot {index} (t = {time})"),
                    format!("on no snapshot mark, and not at the end (t = {})", end.t),
                ));
            }
        }
        if end.stop_reason == StopReason::Recovered {
            // Recover writes no end sample; a log recovered before it was so careful
            // may hold one, taken when the recovered end message says.
            if let Some(last) = self.last_sample.as_ref().filter(|s| s.grid == "end") {
                if !same(last.t, end.t) || last.collisions != end.collisions {
                    return Some(mismatch(
                        what,
                        format!(
                            "t = {} after {} collisions; the end sample says t = {} after {}",
                            end.t, end.collisions, last.t, last.collisions
                        ),
                    ));
                }
            }
            return end
                .recovered
                .is_none()
                .then(|| mismatch(what, "recovered, but without the recovery's note"));
        }
        // A run's own end: its end sample was taken then.
        let Some(last) = self.last_sample.as_ref().filter(|s| s.grid == "end") else {
            return Some(mismatch(what, "the log has no end sample"));
        };
        if !same(last.t, end.t) || last.events != end.events {
            return Some(mismatch(
                what,
                format!(
                    "t = {}, {} events; the end sample says t = {}, {} events",
                    end.t, end.events, last.t, last.events
                ),
            ));
        }
        if end.cell_crossings.saturating_add(end.invalidated) > end.events {
            return Some(mismatch(
                what,
                "more crossings and stale predictions than events",
            ));
        }
        let stop = &config.stop;
        let consistent = match end.stop_reason {
            StopReason::CollisionsPerParticle => stop
                .until_cpp
                .is_some_and(|cpp| end.collisions == (cpp * n / 2.0).ceil() as u64),
            StopReason::Time => stop.until_time.is_some_and(|t| same(end.t, t)),
            StopReason::TemperatureFloor => stop.t_floor.is_some(),
            StopReason::WallClock => stop.wall_limit_s.is_some(),
            StopReason::Interrupted => end.signal.is_some(),
            StopReason::CheckFailed => end.checks.is_some(),
            _ => true,
        };
        (!consistent).then(|| {
            mismatch(
                what,
                format!(
                    "stop reason {:?} does not follow from the config's stop conditions",
                    end.stop_reason
                ),
            )
        })
    }
}

/// The end message's counts against what the log holds (the reader checks them in a
/// finalized log only).
fn check_counts(s: &LogSummary, end: &RunEnd) -> Option<Mismatch> {
    crate::log::end_counts_differ(s, end).map(|m| mismatch("the /run end message", m))
}

/// The first snapshot of a new run against the initial state drawn afresh from its config.
fn check_initial_state(config: &Config, snap: &Snapshot) -> std::result::Result<(), String> {
    let init = crate::run::init::initial_state(config)
        .map_err(|e| format!("the initial state cannot be drawn again: {e}"))?;
    for k in 0..snap.len() {
        let (p, v) = (init.pos[k], init.vel[k]);
        let ok = same(snap.x_ref[k], p.x)
            && same(snap.y_ref[k], p.y)
            && same(snap.vx[k], v.x)
            && same(snap.vy[k], v.y)
            && same(snap.t_ref[k], 0.0)
            && snap.n_coll[k] == 0;
        if !ok {
            return Err(format!(
                "disk {k} is not the one the seed {} places: recorded ({:e}, {:e}) moving \
                 ({:e}, {:e}), drawn ({:e}, {:e}) moving ({:e}, {:e})",
                config.seed,
                snap.x_ref[k],
                snap.y_ref[k],
                snap.vx[k],
                snap.vy[k],
                p.x,
                p.y,
                v.x,
                v.y
            ));
        }
    }
    Ok(())
}

/// Walks the whole log and checks everything it states that can be recomputed (see the
/// module doc). Stops at the first mismatch. `progress` is called with the collision
/// records replayed so far.
pub fn verify_log(path: &Path, mut progress: impl FnMut(u64)) -> Result<Verification> {
    let mut v = Verifier::new(path);
    let summary = read_log(path, |msg| {
        let flow = v.message(msg)?;
        if msg.topic == Topic::Collisions {
            if let Some(r) = v.replayer() {
                progress(r.collisions);
            }
        }
        Ok(flow)
    })?;
    let mut found = v.finish(summary)?;
    if found.mismatch.is_none() {
        found.mismatch = check_metadata(&found.summary);
    }
    Ok(found)
}

/// The MCAP header and Metadata record against the `/run` start message.
pub(crate) fn check_metadata(s: &LogSummary) -> Option<Mismatch> {
    check_header(s).or_else(|| check_metadata_record(s))
}

/// The MCAP header's library string against the start message's version, when granlog
/// wrote the file (another tool's rewrite names that tool). A recovered
/// log's header names the program that recovered it (`granlog recover` writes its own
/// library string), which may be another version than the one that recorded it.
fn check_header(s: &LogSummary) -> Option<Mismatch> {
    let start = s.start.as_ref()?;
    let version = start.get("version").and_then(Value::as_str).unwrap_or("");
    let recovered = s
        .end
        .as_ref()
        .is_some_and(|e| e.stop_reason == StopReason::Recovered);
    // A file rewritten by another MCAP tool (`mcap sort`, `filter`, `recover`) names
    // that tool: nothing to compare, the records are what is verified.
    if !s.library.starts_with("granlog ") {
        return None;
    }
    if s.library != format!("granlog {version}")
        && !(recovered && s.library == crate::log::format::LIBRARY)
    {
        return Some(mismatch(
            "the MCAP header",
            format!(
                "library '{}', but the /run start message says version {version}",
                s.library
            ),
        ));
    }
    None
}

/// The Metadata record `granlog` against the start message.
pub(crate) fn check_metadata_record(s: &LogSummary) -> Option<Mismatch> {
    let start = s.start.as_ref()?;
    // Absent (some tools do not copy Metadata records): nothing to compare.
    let m = &s.metadata;
    if m.is_empty() {
        return None;
    }
    let what = "the MCAP Metadata record 'granlog'";
    let config = start.get("config")?;
    let parsed: Option<Value> = m.get("config").and_then(|c| serde_json::from_str(c).ok());
    if parsed.as_ref() != Some(config) {
        return Some(mismatch(what, "its config is not the start message's"));
    }
    let text = |k: &str| {
        start.get(k).map(|v| match v {
            Value::String(s) => s.clone(),
            other => other.to_string(),
        })
    };
    for key in ["format_version", "program", "version", "rng"] {
        if m.get(key) != text(key).as_ref() {
            return Some(mismatch(
                what,
                format!("its {key} is not the start message's"),
            ));
        }
    }
    if m.get("seed") != config.get("seed").map(|s| s.to_string()).as_ref() {
        return Some(mismatch(what, "its seed is not the config's"));
    }
    let units: Option<Value> = m.get("units").and_then(|u| serde_json::from_str(u).ok());
    if units.as_ref() != start.get("units") {
        return Some(mismatch(what, "its units are not the start message's"));
    }
    let law: Option<crate::physics::restitution::Law> = config
        .get("restitution")
        .and_then(|r| serde_json::from_value(r.clone()).ok());
    if m.get("law").map(String::as_str) != law.map(|l| l.name()) {
        return Some(mismatch(what, "its law is not the config's"));
    }
    None
}
