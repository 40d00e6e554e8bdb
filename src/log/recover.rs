//! Recovery of an unfinished log (a run killed, crashed, or stopped by a full disk): every
//! message the reader can read is copied, in order, into a new file, which is then
//! finalized with an end message that says so (`stop_reason: recovered`). What the
//! unfinished file lost is what followed its last readable chunk: the recorder closes
//! chunks often enough that this is at most [`MAX_UNCLOSED_COLLISIONS`] collisions.

use std::path::Path;

use super::format::CollisionBatch;
use super::reader::{read_log, Flow, LogMessage, Topic};
use super::writer::{LogCopy, MAX_UNCLOSED_COLLISIONS};
use crate::collision::energy_loss;
use crate::error::{Error, Result};
use crate::observer::{EnergySample, Recovered, RunEnd, StopReason};

/// What [`recover`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Recovery {
    /// The log was already complete; nothing was written.
    AlreadyComplete,
    /// The log was copied and finalized.
    Recovered(RecoverReport),
}

/// What a recovered log holds and what the unfinished one lacked.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoverReport {
    /// Collision records kept (run indices `first_collision ..`).
    pub collisions: u64,
    /// Run index of the first record kept.
    pub first_collision: u64,
    /// Snapshots kept.
    pub snapshots: u64,
    /// Energy samples kept.
    pub samples: u64,
    /// Time of the last message kept.
    pub last_time: f64,
    /// Where the unfinished file's readable part ends and why ("" if only the footer was
    /// missing).
    pub damage: String,
    /// Whether the copy needed an end message written for it (false: the run's own was
    /// there, only the file was not finalized).
    pub end_written: bool,
}

impl RecoverReport {
    /// One line on what was lost.
    pub fn lost(&self) -> String {
        format!(
            "whatever followed collision {} (t = {}): the chunk open when the run stopped, \
             at most {MAX_UNCLOSED_COLLISIONS} collisions",
            self.first_collision + self.collisions,
            self.last_time
        )
    }
}

/// Copies what is readable of the log `input` into `output` and finalizes it. A log
/// that is already complete is left alone ([`Recovery::AlreadyComplete`]).
pub fn recover(input: &Path, output: &Path, force: bool) -> Result<Recovery> {
    if super::same_file(input, output) {
        return Err(Error::config(
            "out",
            "the recovered log must go to a new file, not over the one being read",
        ));
    }
    // A first pass decides, before any file is made.
    let summary = read_log(input, |_| Ok(Flow::Continue))?;
    if summary.complete() {
        return Ok(Recovery::AlreadyComplete);
    }
    let start = summary
        .start
        .as_ref()
        .ok_or_else(|| Error::bad_log(input, "no /run start message: nothing to recover"))?;
    let mass = start
        .pointer("/config/mass")
        .and_then(|m| m.as_f64())
        .ok_or_else(|| Error::bad_log(input, "the start message has no config.mass"))?;
    let n = start
        .pointer("/config/n")
        .and_then(|m| m.as_u64())
        .ok_or_else(|| Error::bad_log(input, "the start message has no config.n"))?;

    let mut copy = LogCopy::create(output, force)?;
    copy.metadata(summary.metadata.clone())?;
    let mut first_sample: Option<EnergySample> = None;
    let mut losses = 0.0;
    let mut last_time = 0.0f64;
    let bad = |m: String| Error::bad_log(input, m);
    let copied = read_log(input, |m: &LogMessage| {
        if m.topic != Topic::Snapshots {
            copy.message(m)?;
        }
        match m.topic {
            Topic::Collisions => {
                let b = CollisionBatch::decode(m.data).map_err(bad)?;
                for k in 0..b.len() {
                    losses += energy_loss(b.g[k], b.eps[k], mass);
                }
                if let Some(&t) = b.t.last() {
                    last_time = last_time.max(t);
                }
            }
            Topic::Energy => {
                let s = m.energy().map_err(bad)?;
                last_time = last_time.max(s.t);
                first_sample.get_or_insert(s);
            }
            Topic::Snapshots => {
                let s = m.snapshot().map_err(bad)?;
                copy.snapshot(&s, m.log_time)?;
                last_time = last_time.max(s.time);
            }
            Topic::Run => {}
        }
        Ok(Flow::Continue)
    })?;
    let end_written = copied.end.is_none();
    let end = end_written.then(|| {
        // The first sample's energy, less every loss recorded after it (the first sample
        // is written at the start, before any collision of this file).
        let (kinetic, dissipated) = first_sample.as_ref().map_or((f64::NAN, losses), |s| {
            (s.kinetic_energy - losses, s.dissipated + losses)
        });
        RunEnd {
            stop_reason: StopReason::Recovered,
            t: last_time,
            collisions: copied.first_collision + copied.collisions,
            events: 0,
            cell_crossings: 0,
            invalidated: 0,
            temperature: kinetic / n as f64,
            dissipated,
            snapshots: copied.snapshots,
            samples: copied.samples,
            signal: None,
            checks: None,
            recovered: Some(Recovered {
                from: input.display().to_string(),
                damage: copied.damage.clone().unwrap_or_default(),
            }),
        }
    });
    copy.finish(end.as_ref())?;
    Ok(Recovery::Recovered(RecoverReport {
        collisions: copied.collisions,
        first_collision: copied.first_collision,
        snapshots: copied.snapshots,
        samples: copied.samples,
        last_time,
        damage: copied.damage.unwrap_or_default(),
        end_written,
    }))
}
