//! Recovery of an unfinished or damaged log (a run killed, crashed, stopped by a full
//! disk, or a file damaged since): the longest prefix of the log that verifies is copied
//! into a new file, which is then finalized with an end message that says so
//! (`stop_reason: recovered`).
//!
//! "Verifies" is [`crate::analysis::verify`]'s sense: a first pass replays the log and finds how
//! many collision records hold, and how many of its energy samples and snapshots, in file
//! order, agree with the replay; the copy keeps exactly those — a sample or snapshot
//! taken after records the file lacks is left out, as is everything after the first
//! thing that does not hold. Chunks whose checksum fails never reach it (the reader).
//! The end message's temperature and energy dissipated are the replay's, so the
//! recovered log verifies by construction.

use std::path::Path;

use crate::analysis::verify::Verifier;
use crate::config::CollisionLevel;
use crate::error::{Error, Result};
use crate::log::writer::{LogCopy, MAX_UNCLOSED_COLLISIONS};
use crate::log::{read_log, CollisionBatch, Flow, LogMessage, Topic};
use crate::run::observer::EnergySample;
use crate::run::observer::{Recovered, RunEnd, StopReason};

/// What [`recover`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Recovery {
    /// The log was already complete and verifies; nothing was written.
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
    /// Collision records the readable part of the input held (some may have been left
    /// out because a later check failed).
    pub readable_collisions: u64,
    /// Snapshots kept.
    pub snapshots: u64,
    /// Energy samples kept.
    pub samples: u64,
    /// Energy samples readable but left out (taken after records the file lacks, or
    /// after the first thing that did not verify).
    pub samples_dropped: u64,
    /// Snapshots readable but left out.
    pub snapshots_dropped: u64,
    /// Time of the last message kept.
    pub last_time: f64,
    /// Where the input's readable part ends and why ("" if only the footer was
    /// missing).
    pub damage: String,
    /// The first thing in the readable part that did not verify, if any.
    pub mismatch: Option<String>,
    /// Whether the copy needed an end message written for it (false: the run's own was
    /// there and held, only the file was not finalized).
    pub end_written: bool,
}

impl RecoverReport {
    /// One line on what was lost.
    pub fn lost(&self) -> String {
        let kept = self.first_collision + self.collisions;
        let left_out = self.readable_collisions - self.collisions;
        if !self.end_written
            && self.mismatch.is_none()
            && left_out + self.samples_dropped + self.snapshots_dropped == 0
        {
            // The run's end message is written after all its data: the damage lies past it.
            return format!(
                "nothing of the run: all it recorded, up to its own end message (t = {}), was \
                 there",
                self.last_time
            );
        }
        let mut s = format!("everything after collision {kept} (t = {})", self.last_time);
        if left_out + self.samples_dropped + self.snapshots_dropped > 0 {
            s += &format!(
                ": {left_out} readable collision records, {} energy samples and {} snapshots \
                 left out",
                self.samples_dropped, self.snapshots_dropped
            );
        }
        match &self.mismatch {
            Some(m) => s + &format!(", from where the log stops holding ({m})"),
            None if self.damage.contains("before its footer")
                || self.damage.contains("the file ends") =>
            {
                s + &format!(
                    "; a killed run loses at most the {MAX_UNCLOSED_COLLISIONS} collisions \
                     it had not yet written"
                )
            }
            None => s,
        }
    }
}

/// Copies the longest verifying prefix of the log `input` into `output` and finalizes
/// it. A log that is complete and verifies is left alone ([`Recovery::AlreadyComplete`]).
pub fn recover(input: &Path, output: &Path, force: bool) -> Result<Recovery> {
    crate::log::refuse_same_file(input, output, "the recovered log", "OUTPUT")?;
    if crate::output::being_written(input) {
        return Err(Error::argument(
            "INPUT",
            format!(
                "another program (a run still going) is writing {}: recover a log once its \
                 writer has stopped (Ctrl-C or SIGTERM makes a run finalize its log itself)",
                input.display()
            ),
        ));
    }
    // A log without collision records has nothing to replay: its samples and snapshots
    // are kept as they are ([`recover_without_records`]).
    let head = read_log(input, |m| {
        Ok(if m.topic == Topic::Run {
            Flow::Stop
        } else {
            Flow::Continue
        })
    })?;
    if head.level() == CollisionLevel::Off {
        return recover_without_records(input, output, force);
    }
    // A first pass decides what to keep, before any file is made.
    let mut v = Verifier::new(input);
    let summary = read_log(input, |m| v.message(m))?;
    let mut verification = v.finish(summary).map_err(|e| match e {
        Error::BadLog { path, message } => Error::BadLog {
            path,
            message: format!("{message}: nothing to recover"),
        },
        e => e,
    })?;
    // A log whose start message or first snapshot does not verify: no replay started,
    // no prefix verifies.
    if let (None, Some(m)) = (&verification.replay_end, &verification.mismatch) {
        return Err(Error::bad_log(
            input,
            format!("the log does not verify from its start ({m}): nothing to recover"),
        ));
    }
    // As `replay --verify`: the MCAP header and the Metadata record against the start
    // message. A Metadata record that contradicts it is not copied.
    let metadata_holds = super::verify::check_metadata_record(&verification.summary).is_none();
    if verification.mismatch.is_none() {
        verification.mismatch = super::verify::check_metadata(&verification.summary);
    }
    let summary = &verification.summary;
    // What holds, in file order (an end sample or a final snapshot off the marks only
    // if the end message confirmed it).
    let (kept_samples, kept_snapshots) = (verification.samples, verification.snapshots);
    if summary.complete() && verification.mismatch.is_none() {
        return Ok(Recovery::AlreadyComplete);
    }
    let start = summary
        .start
        .as_ref()
        .ok_or_else(|| Error::bad_log(input, "no /run start message: nothing to recover"))?;
    let n = start
        .pointer("/config/n")
        .and_then(|m| m.as_u64())
        .ok_or_else(|| Error::bad_log(input, "the start message has no config.n"))?;
    let keep = verification.collisions;
    // The run's own end message is kept if everything verified, itself included.
    let own_end = verification.mismatch.is_none() && summary.end.is_some();

    let mut copy = LogCopy::create(output, force)?;
    if !summary.metadata.is_empty() && metadata_holds {
        copy.metadata(summary.metadata.clone())?;
    }
    let (mut samples, mut snapshots, mut last_time) = (0u64, 0u64, f64::NEG_INFINITY);
    let kept_until = verification.replay_end.map_or(0.0, |r| r.0);
    let (mut seen_samples, mut seen_snapshots) = (0u64, 0u64);
    let bad = |m: String| Error::bad_log(input, m);
    // The records' times (a compact batch stores none), for a batch cut short.
    let mut config: Option<crate::config::Config> = None;
    let mut resolver: Option<crate::analysis::records::Resolver> = None;
    read_log(input, |m: &LogMessage| {
        match m.topic {
            Topic::Run => {
                if let Some(c) = crate::analysis::replay::start_config(input, m)? {
                    config = Some(c);
                }
                let end = m.run().map_err(bad)?.get("type").and_then(|t| t.as_str()) == Some("end");
                if !end || own_end {
                    copy.message(m)?;
                }
            }
            Topic::Collisions => {
                let mut b = CollisionBatch::decode(m.data).map_err(bad)?;
                if b.first_index >= keep || b.is_empty() {
                    return Ok(Flow::Continue);
                }
                resolver
                    .as_mut()
                    .ok_or_else(|| bad("collision records before the first snapshot".into()))?
                    .resolve(&mut b)
                    .map_err(|e| bad(format!("the log does not replay: {e}")))?;
                let take = ((keep - b.first_index) as usize).min(b.len());
                last_time = last_time.max(b.t[take - 1]);
                if take == b.len() {
                    copy.message(m)?;
                } else {
                    b.truncate(take);
                    copy.batch(&b)?;
                }
            }
            Topic::Energy => {
                seen_samples += 1;
                if seen_samples <= kept_samples {
                    let s = m.energy().map_err(bad)?;
                    last_time = last_time.max(s.t);
                    copy.message(m)?;
                    samples += 1;
                }
            }
            // What the run said up to the last record kept (and at its start).
            Topic::Log => {
                let v: serde_json::Value =
                    serde_json::from_slice(m.data).map_err(|e| bad(e.to_string()))?;
                let t = v.get("t").and_then(serde_json::Value::as_f64);
                if t.is_some_and(|t| t <= kept_until) {
                    copy.message(m)?;
                }
            }
            Topic::Snapshots => {
                seen_snapshots += 1;
                if seen_snapshots <= kept_snapshots {
                    let s = m.snapshot().map_err(bad)?;
                    if let (None, Some(c)) = (&resolver, &config) {
                        resolver = Some(crate::analysis::records::Resolver::new(c, &s));
                    }
                    last_time = last_time.max(s.time);
                    copy.snapshot(&s, m.log_time)?;
                    snapshots += 1;
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    let r = verification
        .replay_end
        .as_ref()
        .expect("a replay was started");
    let end = (!own_end).then(|| RunEnd {
        t: last_time.max(r.0),
        collisions: keep,
        temperature: r.1 / n as f64,
        dissipated: r.2,
        ..recovered_end(
            input,
            recovery_note(summary.damage.as_deref(), verification.mismatch.as_ref()),
            snapshots,
            samples,
        )
    });
    copy.finish(end.as_ref())?;
    Ok(Recovery::Recovered(RecoverReport {
        collisions: keep - summary.first_collision,
        first_collision: summary.first_collision,
        readable_collisions: summary.collisions,
        snapshots,
        samples,
        samples_dropped: summary.samples - samples,
        snapshots_dropped: summary.snapshots - snapshots,
        last_time: last_time.max(r.0),
        damage: summary.damage.clone().unwrap_or_default(),
        mismatch: verification.mismatch.as_ref().map(|m| m.to_string()),
        end_written: end.is_some(),
    }))
}

/// [`recover`] of a log recorded with `record.collisions = off`: no replay can check it,
/// so its readable part is kept as it is — the start message, every energy sample and
/// every whole snapshot up to the damage that has a sample of its own collision count
/// (so that the copy resumes) — and
/// the end message is the last sample's: its time, collision count, temperature and
/// energy dissipated.
fn recover_without_records(input: &Path, output: &Path, force: bool) -> Result<Recovery> {
    let bad = |m: String| Error::bad_log(input, m);
    let mut last_sample: Option<EnergySample> = None;
    // Collision counts of the samples: a snapshot is kept with a sample of its own count
    // (the energy dissipated up to it, which a resumed run continues from).
    let mut sampled = std::collections::BTreeSet::new();
    let summary = read_log(input, |m| {
        if m.topic == Topic::Energy {
            let s = m.energy().map_err(bad)?;
            sampled.insert(s.collisions);
            last_sample = Some(s);
        }
        Ok(Flow::Continue)
    })?;
    if summary.complete() {
        return Ok(Recovery::AlreadyComplete);
    }
    let last = last_sample.ok_or_else(|| bad("no energy sample: nothing to recover".into()))?;
    let mut copy = LogCopy::create(output, force)?;
    if !summary.metadata.is_empty() {
        copy.metadata(summary.metadata.clone())?;
    }
    let (mut samples, mut snapshots) = (0u64, 0u64);
    read_log(input, |m| {
        match m.topic {
            Topic::Run => {
                let v = m.run().map_err(bad)?;
                if v.get("type").and_then(|t| t.as_str()) == Some("start") {
                    copy.message(m)?;
                }
            }
            Topic::Energy => {
                copy.message(m)?;
                samples += 1;
            }
            Topic::Snapshots => {
                let s = m.snapshot().map_err(bad)?;
                if s.collisions <= last.collisions
                    && s.time <= last.t
                    && sampled.contains(&s.collisions)
                {
                    copy.snapshot(&s, m.log_time)?;
                    snapshots += 1;
                }
            }
            Topic::Log => {
                let v: serde_json::Value =
                    serde_json::from_slice(m.data).map_err(|e| bad(e.to_string()))?;
                if v.get("t")
                    .and_then(serde_json::Value::as_f64)
                    .is_some_and(|t| t <= last.t)
                {
                    copy.message(m)?;
                }
            }
            Topic::Collisions => {
                return Err(bad(
                    "collision records in a log recorded without them".into()
                ));
            }
        }
        Ok(Flow::Continue)
    })?;
    let end = RunEnd {
        t: last.t,
        collisions: last.collisions,
        temperature: last.temperature,
        dissipated: last.dissipated,
        ..recovered_end(
            input,
            summary.damage.clone().unwrap_or_default(),
            snapshots,
            samples,
        )
    };
    copy.finish(Some(&end))?;
    Ok(Recovery::Recovered(RecoverReport {
        collisions: 0,
        first_collision: last.collisions,
        readable_collisions: 0,
        snapshots,
        samples,
        samples_dropped: 0,
        snapshots_dropped: summary.snapshots - snapshots,
        last_time: last.t,
        damage: summary.damage.clone().unwrap_or_default(),
        mismatch: None,
        end_written: true,
    }))
}

/// What the recovered end message says was wrong with the input.
fn recovery_note(
    damage: Option<&str>,
    mismatch: Option<&crate::analysis::replay::Mismatch>,
) -> String {
    match (damage, mismatch) {
        (Some(d), Some(m)) => format!("{d}; before it, {m}"),
        (Some(d), None) => d.to_string(),
        (None, Some(m)) => m.to_string(),
        (None, None) => String::new(),
    }
}

/// The end message `recover` writes for a run that never wrote its own, copied from
/// `input` with `damage` lost, holding `snapshots` and `samples`: its time, count,
/// temperature and dissipation are the caller's (0 here), its engine counters unknown (0).
fn recovered_end(input: &Path, damage: String, snapshots: u64, samples: u64) -> RunEnd {
    RunEnd {
        stop_reason: StopReason::Recovered,
        t: 0.0,
        collisions: 0,
        events: 0,
        cell_crossings: 0,
        invalidated: 0,
        temperature: 0.0,
        dissipated: 0.0,
        snapshots,
        samples,
        signal: None,
        checks: None,
        recovered: Some(Recovered {
            from: input.display().to_string(),
            damage,
        }),
    }
}
