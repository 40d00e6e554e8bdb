//! Exact reconstruction from a log: start from a snapshot's reference state and apply the
//! collision records with the engine's own state transition ([`collision::collide`]), so
//! that the state at any time, and every later snapshot and energy sample, is reproduced
//! bit for bit.

use std::path::Path;

use crate::config::CollisionLevel;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::log::collisions::Columns;
use crate::log::{read_log, CollisionBatch, CollisionRecord, Flow, Snapshot, Topic};
use crate::physics::collision::{self, energy_loss, DiskState};
use crate::physics::geometry::{PeriodicBox, Vec2};
use crate::physics::restitution::Law;
use crate::run::observer::EnergySample;

/// The state rebuilt from a log.
#[derive(Debug, Clone)]
pub struct Replayer {
    bx: PeriodicBox,
    law: Law,
    mass: f64,
    /// σ², the contact distance squared.
    sigma2: f64,
    /// Reference state of every disk, by id.
    pub disks: Vec<DiskState>,
    /// Collisions applied so far (the run index of the next record).
    pub collisions: u64,
    /// Time of the last record applied (or of the snapshot started from).
    pub now: f64,
    /// Running sum of the energy losses, as the engine keeps it (only meaningful when
    /// started from the first snapshot).
    pub dissipated: f64,
}

/// A disagreement between the log and its reconstruction.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// Where: a collision index, a snapshot or a sample.
    pub what: String,
    /// Details with both values.
    pub detail: String,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.what, self.detail)
    }
}

impl Replayer {
    /// Starts from `snap` for the run described by `config`.
    pub fn from_snapshot(config: &Config, snap: &Snapshot) -> Self {
        let disks = snap.disks();
        Replayer {
            bx: PeriodicBox {
                l: crate::physics::theory::box_length(config.n, config.eta, config.sigma),
            },
            law: config.restitution,
            mass: config.mass,
            sigma2: config.sigma * config.sigma,
            disks,
            collisions: snap.collisions,
            now: snap.time,
            dissipated: 0.0,
        }
    }

    /// Applies one collision record, checking that the reconstruction gives the impact
    /// speed and restitution coefficient that were recorded or derived.
    pub fn apply(&mut self, r: &CollisionRecord) -> std::result::Result<(), Mismatch> {
        self.step(r.t, r.i, r.j, Some(r.g), Some(r.eps)).map(|_| ())
    }

    /// Applies the collision of disks `i` and `j` at `t`, checking the impact speed and ε
    /// against `g` and `eps` where they are known; returns the whole record.
    pub fn step(
        &mut self,
        t: f64,
        i: u32,
        j: u32,
        g: Option<f64>,
        eps: Option<f64>,
    ) -> std::result::Result<CollisionRecord, Mismatch> {
        self.check_ids(t, i, j)?;
        let index = self.collisions;
        let what = || format!("collision {index} (t = {t}, disks {i} and {j})");
        // Also refuses a NaN time.
        if t.partial_cmp(&self.now)
            .is_none_or(|o| o == std::cmp::Ordering::Less)
        {
            return Err(Mismatch {
                what: what(),
                detail: format!("time {t} before the previous event at {}", self.now),
            });
        }
        let (iu, ju) = (i as usize, j as usize);
        let (mut a, mut b) = (self.disks[iu], self.disks[ju]);
        let Some(hit) = collision::collide(&mut a, &mut b, t, &self.bx, &self.law) else {
            return Err(Mismatch {
                what: what(),
                detail: "the disks are not approaching each other at that time".into(),
            });
        };
        let differs = |recorded: Option<f64>, rebuilt: f64| {
            recorded.is_some_and(|x| x.to_bits() != rebuilt.to_bits())
        };
        if differs(g, hit.g) || differs(eps, hit.eps) {
            let show =
                |x: Option<f64>| x.map_or("(not recorded)".to_string(), |x| format!("{x:e}"));
            return Err(Mismatch {
                what: what(),
                detail: format!(
                    "recorded g = {}, eps = {}; reconstructed g = {:e}, eps = {:e}",
                    show(g),
                    show(eps),
                    hit.g,
                    hit.eps
                ),
            });
        }
        self.disks[iu] = a;
        self.disks[ju] = b;
        self.dissipated += energy_loss(hit.g, hit.eps, self.mass);
        self.collisions += 1;
        self.now = t;
        Ok(CollisionRecord {
            t,
            i,
            j,
            g: hit.g,
            eps: hit.eps,
        })
    }

    fn check_ids(&self, t: f64, i: u32, j: u32) -> std::result::Result<(), Mismatch> {
        let n = self.disks.len() as u32;
        if i >= n || j >= n || i == j {
            return Err(Mismatch {
                what: format!("collision {} (t = {t}, disks {i} and {j})", self.collisions),
                detail: format!("disk ids out of range for N = {n}"),
            });
        }
        Ok(())
    }

    /// The time of a compact record: the pair's predicted contact time
    /// ([`collision::predicted_contact_time`]) with the recorded correction added to its
    /// bit pattern.
    pub fn compact_time(&self, i: u32, j: u32, t_corr: u64) -> std::result::Result<f64, Mismatch> {
        self.check_ids(f64::NAN, i, j)?;
        let (a, b) = (&self.disks[i as usize], &self.disks[j as usize]);
        let predicted = collision::predicted_contact_time(a, b, &self.bx, self.sigma2);
        Ok(f64::from_bits(predicted.to_bits().wrapping_add(t_corr)))
    }

    /// The time of record `k` of a decoded batch of either kind (compact: from the
    /// replay's state, so only for the next record to apply).
    pub fn record_time(
        &self,
        batch: &CollisionBatch,
        k: usize,
    ) -> std::result::Result<f64, Mismatch> {
        match batch.columns {
            Columns::Full => Ok(batch.t[k]),
            Columns::Compact => self.compact_time(batch.i[k], batch.j[k], batch.t_corr[k]),
        }
    }

    /// Applies record `k` of a decoded batch of either kind, checking what it stores.
    pub fn apply_from(
        &mut self,
        batch: &CollisionBatch,
        k: usize,
    ) -> std::result::Result<CollisionRecord, Mismatch> {
        let t = self.record_time(batch, k)?;
        self.apply_at(batch, k, t)
    }

    /// [`Replayer::apply_from`] with the record's time already known (from
    /// [`Replayer::record_time`]).
    fn apply_at(
        &mut self,
        batch: &CollisionBatch,
        k: usize,
        t: f64,
    ) -> std::result::Result<CollisionRecord, Mismatch> {
        let (g, eps) = (batch.g.get(k).copied(), batch.eps.get(k).copied());
        self.step(t, batch.i[k], batch.j[k], g, eps)
    }

    /// Applies a compact record: its time from [`Replayer::compact_time`], its impact
    /// speed and ε from the collision.
    pub fn apply_compact(
        &mut self,
        i: u32,
        j: u32,
        t_corr: u64,
    ) -> std::result::Result<CollisionRecord, Mismatch> {
        let t = self.compact_time(i, j, t_corr)?;
        self.step(t, i, j, None, None)
    }

    /// When disks `i` and `j` (ids below N) touch, predicted from their reference states
    /// alone as the engine predicts every pair ([`collision::pair_contact_time`], the
    /// periodic image taken at `now`); +∞ for never.
    pub fn contact_time(&self, i: usize, j: usize, now: f64) -> f64 {
        let (a, b) = (&self.disks[i], &self.disks[j]);
        collision::pair_contact_time(a, b, &self.bx, self.sigma2, now)
    }

    /// Kinetic energy, summed in id order as the engine sums it.
    pub fn kinetic_energy(&self) -> f64 {
        let s: f64 = self.disks.iter().map(|d| d.vx * d.vx + d.vy * d.vy).sum();
        0.5 * self.mass * s
    }

    /// Total momentum, summed in id order as the engine sums it.
    pub fn momentum(&self) -> Vec2 {
        self.disks.iter().fold(Vec2::ZERO, |p, d| p + d.velocity()) * self.mass
    }

    /// The full state at time `t` as a snapshot (index as given).
    pub fn snapshot_at(&self, index: u64, t: f64) -> Snapshot {
        Snapshot::from_disks(index, t, self.collisions, self.bx.l, &self.disks)
    }

    /// Compares against a recorded snapshot, bit for bit.
    pub fn check_snapshot(&self, snap: &Snapshot) -> std::result::Result<(), Mismatch> {
        let what = format!("snapshot {} (t = {})", snap.index, snap.time);
        if snap.collisions != self.collisions {
            return Err(Mismatch {
                what,
                detail: format!(
                    "taken after {} collisions, the log holds {} before it",
                    snap.collisions, self.collisions
                ),
            });
        }
        let ours = self.snapshot_at(snap.index, snap.time);
        let columns: [(&str, &[f64], &[f64]); 7] = [
            ("x", &snap.x, &ours.x),
            ("y", &snap.y, &ours.y),
            ("vx", &snap.vx, &ours.vx),
            ("vy", &snap.vy, &ours.vy),
            ("x_ref", &snap.x_ref, &ours.x_ref),
            ("y_ref", &snap.y_ref, &ours.y_ref),
            ("t_ref", &snap.t_ref, &ours.t_ref),
        ];
        for (name, recorded, rebuilt) in columns {
            if recorded.len() != rebuilt.len() {
                return Err(Mismatch {
                    what,
                    detail: format!("{} disks, expected {}", recorded.len(), rebuilt.len()),
                });
            }
            if let Some(k) =
                (0..recorded.len()).find(|&k| recorded[k].to_bits() != rebuilt[k].to_bits())
            {
                return Err(Mismatch {
                    what,
                    detail: format!(
                        "disk {k}: {name} recorded {:e}, reconstructed {:e}",
                        recorded[k], rebuilt[k]
                    ),
                });
            }
        }
        if let Some(k) = (0..snap.n_coll.len()).find(|&k| snap.n_coll[k] != ours.n_coll[k]) {
            return Err(Mismatch {
                what,
                detail: format!(
                    "disk {k}: n_coll recorded {}, reconstructed {}",
                    snap.n_coll[k], ours.n_coll[k]
                ),
            });
        }
        Ok(())
    }
}

/// The config a log was recorded with, from its `/run` start message.
pub fn log_config(path: &Path, summary_start: Option<&serde_json::Value>) -> Result<Config> {
    let config = summary_start
        .and_then(|s| s.get("config"))
        .ok_or_else(|| Error::bad_log(path, "no /run start message with a config"))?;
    serde_json::from_value(config.clone())
        .map_err(|e| Error::bad_log(path, format!("unreadable config in /run: {e}")))
}

/// The config, if `msg` is the `/run` start message.
pub fn start_config(path: &Path, msg: &crate::log::LogMessage) -> Result<Option<Config>> {
    if msg.topic != Topic::Run {
        return Ok(None);
    }
    let v = msg.run().map_err(|m| Error::bad_log(path, m))?;
    if v.get("type").and_then(|t| t.as_str()) != Some("start") {
        return Ok(None);
    }
    log_config(path, Some(&v)).map(Some)
}

/// A replayer started from a log's first snapshot `snap`; `sample` is the log's first
/// energy sample, whose running energy loss a resumed log starts from.
fn first_replayer(
    path: &Path,
    config: Option<&Config>,
    snap: &Snapshot,
    sample: Option<&EnergySample>,
) -> Result<Replayer> {
    let c = config.ok_or_else(|| Error::bad_log(path, "snapshot before /run start"))?;
    let mut r = Replayer::from_snapshot(c, snap);
    if let Some(s) = sample.filter(|s| s.collisions == snap.collisions) {
        r.dissipated = s.dissipated;
    }
    Ok(r)
}

/// Rebuilds the exact state at simulated time `t`: the last snapshot at or before `t`,
/// then every collision record up to and including `t`. The pass stops reading once it
/// is past `t`.
pub fn state_at(path: &Path, t: f64) -> Result<(Config, Snapshot)> {
    let mut config: Option<Config> = None;
    let mut replayer: Option<Replayer> = None;
    let mut failure: Option<Mismatch> = None;
    let result = read_log(path, |msg| {
        let bad = |m: String| Error::bad_log(path, m);
        match msg.topic {
            Topic::Run => {
                if let Some(c) = start_config(path, msg)? {
                    config = Some(c);
                }
            }
            Topic::Snapshots => {
                let snap = msg.snapshot().map_err(bad)?;
                if snap.time <= t {
                    replayer = Some(first_replayer(path, config.as_ref(), &snap, None)?);
                } else {
                    return Ok(Flow::Stop);
                }
            }
            Topic::Collisions => {
                let batch = msg.collisions().map_err(bad)?;
                let Some(r) = replayer.as_mut() else {
                    return Ok(Flow::Continue);
                };
                for k in 0..batch.len() {
                    if batch.first_index + (k as u64) < r.collisions {
                        continue; // before the snapshot started from
                    }
                    let applied = r.record_time(&batch, k).and_then(|time| {
                        if time > t {
                            Ok(false)
                        } else {
                            r.apply_at(&batch, k, time).map(|_| true)
                        }
                    });
                    match applied {
                        Ok(true) => {}
                        Ok(false) => return Ok(Flow::Stop),
                        Err(m) => {
                            failure = Some(m);
                            return Ok(Flow::Stop);
                        }
                    }
                }
            }
            Topic::Energy | Topic::Log => {}
        }
        Ok(Flow::Continue)
    })?;
    if let Some(m) = failure {
        return Err(Error::bad_log(
            path,
            format!("the log does not replay: {m}"),
        ));
    }
    let start_time = |v: &serde_json::Value| {
        v.pointer("/derived/resumed_from/time")
            .and_then(|t| t.as_f64())
            .unwrap_or(0.0)
    };
    let start = result.start.as_ref().map_or(0.0, start_time);
    if t < start {
        let from = result
            .start
            .as_ref()
            .and_then(|v| v.pointer("/derived/resumed_from/log"))
            .and_then(|l| l.as_str())
            .unwrap_or("?");
        return Err(Error::OutOfRange {
            path: path.to_path_buf(),
            message: format!(
                "t = {t} is before this log starts, at t = {start}: it continues {from} \
                 (resumed from its last snapshot); replay that log for earlier times"
            ),
        });
    }
    if !result.stopped_early {
        // The whole log was read without passing t.
        let last = result
            .end
            .as_ref()
            .map(|e| e.t)
            .or(result.time_span.map(|s| s.1));
        if let Some(last) = last.filter(|&last| t > last) {
            let unfinished = if result.complete() {
                ""
            } else {
                " (the log is not complete: its readable part ends there)"
            };
            return Err(Error::OutOfRange {
                path: path.to_path_buf(),
                message: format!(
                    "t = {t} is past the end of the log, which covers t = {start} .. {last}{unfinished}"
                ),
            });
        }
    }
    let config = config.ok_or_else(|| Error::bad_log(path, "no /run start message"))?;
    let r = replayer
        .ok_or_else(|| Error::bad_log(path, format!("no snapshot at or before t = {t}")))?;
    if config.record.collisions == CollisionLevel::Off && r.now != t {
        return Err(Error::OutOfRange {
            path: path.to_path_buf(),
            message: format!(
                "this log records no collisions (record.collisions = off): the state is known \
                 only at its snapshots' times, and the last one before t = {t} is at t = {}",
                r.now
            ),
        });
    }
    Ok((config, r.snapshot_at(0, t)))
}

/// Where a recorded run can be resumed ([`resume_point`]).
#[derive(Debug, Clone)]
pub struct ResumePoint {
    /// The recorded run's config.
    pub config: Config,
    /// Its last snapshot (the last readable one, in a log that is not finalized).
    pub snapshot: Snapshot,
    /// The energy dissipated up to it.
    pub dissipated: f64,
    /// Whether the log was closed by its run (else it ends where the run was stopped,
    /// or at damage: `damage`).
    pub finalized: bool,
    /// Where and why the log could not be read further, if it could not.
    pub damage: Option<String>,
    /// The run index just past the log's last collision record: more than the
    /// snapshot's collisions when the log holds records after it (a killed or recovered
    /// run's), which a continuation from the snapshot simulates again.
    pub records_end: u64,
}

/// Where a recorded run can be resumed: its config, its last snapshot, and the energy
/// dissipated up to it, summed from the collision records in the engine's order (so the
/// resumed run's bookkeeping continues to the bit). Reads the whole log, replaying it.
pub fn resume_point(path: &Path) -> Result<ResumePoint> {
    let mut config: Option<Config> = None;
    let mut replayer: Option<Replayer> = None;
    let mut last: Option<(Snapshot, f64)> = None;
    let mut failure: Option<Mismatch> = None;
    let mut first_sample: Option<EnergySample> = None;
    // Energy dissipated by collision count, from the samples (for a log without records).
    let mut sampled: std::collections::HashMap<u64, f64> = Default::default();
    let summary = read_log(path, |msg| {
        let bad = |m: String| Error::bad_log(path, m);
        match msg.topic {
            Topic::Run => {
                if let Some(c) = start_config(path, msg)? {
                    config = Some(c);
                }
            }
            Topic::Snapshots => {
                let snap = msg.snapshot().map_err(bad)?;
                match &replayer {
                    None => {
                        let r =
                            first_replayer(path, config.as_ref(), &snap, first_sample.as_ref())?;
                        last = Some((snap, r.dissipated));
                        replayer = Some(r);
                    }
                    // No records to replay: the last snapshot is the state.
                    Some(r)
                        if config
                            .as_ref()
                            .is_some_and(|c| c.record.collisions == CollisionLevel::Off) =>
                    {
                        last = Some((snap, r.dissipated));
                    }
                    Some(r) => {
                        if let Err(m) = r.check_snapshot(&snap) {
                            failure = Some(m);
                            return Ok(Flow::Stop);
                        }
                        last = Some((snap, r.dissipated));
                    }
                }
            }
            Topic::Collisions => {
                let batch = msg.collisions().map_err(bad)?;
                if let Some(r) = replayer.as_mut() {
                    for k in 0..batch.len() {
                        if let Err(m) = r.apply_from(&batch, k) {
                            failure = Some(m);
                            return Ok(Flow::Stop);
                        }
                    }
                }
            }
            Topic::Log => {}
            Topic::Energy => {
                let s = msg.energy().map_err(bad)?;
                sampled.insert(s.collisions, s.dissipated);
                if first_sample.is_none() {
                    first_sample = Some(s);
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    if let Some(m) = failure {
        return Err(Error::bad_log(
            path,
            format!("the log does not replay: {m}"),
        ));
    }
    let config = config.ok_or_else(|| Error::bad_log(path, "no /run start message"))?;
    let (snap, mut dissipated) =
        last.ok_or_else(|| Error::bad_log(path, "no snapshot to resume from"))?;
    if config.record.collisions == CollisionLevel::Off {
        // No records to sum: the energy sample taken after as many collisions as the
        // snapshot holds the engine's own running sum.
        dissipated = *sampled
            .get(&snap.collisions)
            .ok_or_else(|| Error::OutOfRange {
                path: path.to_path_buf(),
                message: format!(
                    "this log records no collisions (record.collisions = off) and has no energy \
                 sample at its last snapshot (t = {}) to take the energy dissipated from",
                    snap.time
                ),
            })?;
    }
    Ok(ResumePoint {
        config,
        snapshot: snap,
        dissipated,
        finalized: summary.finalized,
        damage: summary.damage,
        records_end: summary.first_collision + summary.collisions,
    })
}
