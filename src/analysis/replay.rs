//! Exact reconstruction from a log: start from a snapshot's reference state and apply the
//! collision records with the engine's own state transition ([`collision::collide`]), so
//! that the state at any time, and every later snapshot and energy sample, is reproduced
//! bit for bit.

use std::path::Path;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::log::{read_log, CollisionRecord, Flow, Snapshot, Topic};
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
    /// speed and restitution coefficient that were recorded.
    pub fn apply(&mut self, r: &CollisionRecord) -> std::result::Result<(), Mismatch> {
        let index = self.collisions;
        let what = || format!("collision {index} (t = {}, disks {} and {})", r.t, r.i, r.j);
        let n = self.disks.len() as u32;
        if r.i >= n || r.j >= n || r.i == r.j {
            return Err(Mismatch {
                what: what(),
                detail: format!("disk ids out of range for N = {n}"),
            });
        }
        // Also refuses a NaN time.
        if r.t
            .partial_cmp(&self.now)
            .is_none_or(|o| o == std::cmp::Ordering::Less)
        {
            return Err(Mismatch {
                what: what(),
                detail: format!("time {} before the previous event at {}", r.t, self.now),
            });
        }
        let (i, j) = (r.i as usize, r.j as usize);
        let (mut a, mut b) = (self.disks[i], self.disks[j]);
        let Some(hit) = collision::collide(&mut a, &mut b, r.t, &self.bx, &self.law) else {
            return Err(Mismatch {
                what: what(),
                detail: "the disks are not approaching each other at that time".into(),
            });
        };
        if hit.g.to_bits() != r.g.to_bits() || hit.eps.to_bits() != r.eps.to_bits() {
            return Err(Mismatch {
                what: what(),
                detail: format!(
                    "recorded g = {:e}, eps = {}; reconstructed g = {:e}, eps = {}",
                    r.g, r.eps, hit.g, hit.eps
                ),
            });
        }
        self.disks[i] = a;
        self.disks[j] = b;
        self.dissipated += energy_loss(hit.g, hit.eps, self.mass);
        self.collisions += 1;
        self.now = r.t;
        Ok(())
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
                    let rec = batch.get(k);
                    if batch.first_index + (k as u64) < r.collisions {
                        continue; // before the snapshot started from
                    }
                    if rec.t > t {
                        return Ok(Flow::Stop);
                    }
                    if let Err(m) = r.apply(&rec) {
                        failure = Some(m);
                        return Ok(Flow::Stop);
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
    Ok((config, r.snapshot_at(0, t)))
}

/// Where a recorded run can be resumed: its config, its last snapshot, and the energy
/// dissipated up to it, summed from the collision records in the engine's order (so the
/// resumed run's bookkeeping continues to the bit). Reads the whole log, replaying it.
pub fn resume_point(path: &Path) -> Result<(Config, Snapshot, f64)> {
    let mut config: Option<Config> = None;
    let mut replayer: Option<Replayer> = None;
    let mut last: Option<(Snapshot, f64)> = None;
    let mut failure: Option<Mismatch> = None;
    let mut first_sample: Option<EnergySample> = None;
    read_log(path, |msg| {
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
                        if let Err(m) = r.apply(&batch.get(k)) {
                            failure = Some(m);
                            return Ok(Flow::Stop);
                        }
                    }
                }
            }
            Topic::Log => {}
            Topic::Energy => {
                if first_sample.is_none() {
                    first_sample = Some(msg.energy().map_err(bad)?);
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
    let (snap, dissipated) =
        last.ok_or_else(|| Error::bad_log(path, "no snapshot to resume from"))?;
    Ok((config, snap, dissipated))
}
