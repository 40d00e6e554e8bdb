//! What each run of a sweep is, from its files alone: **complete** (a finalized log,
//! its recorded config the manifest's, ended by one of its own stop conditions),
//! **running** (its `NAME.mcap.partial` is locked by the program writing it),
//! **failed** (a partial file nobody writes: the run was killed; or a log that ended
//! otherwise — interrupted, a failed check, recovered), **stale** (a log whose config is
//! not the manifest's: never overwritten without `--force`) or **missing**.
//!
//! A complete log is recognised from its summary and two chunks (the start message's
//! and the end message's), each checked by its CRC, not by a pass over the whole file:
//! the status of 10⁴ runs takes seconds. `granlog replay --verify` checks a log whole.

use std::fs::File;
use std::path::Path;

use serde::Serialize;

use crate::analysis::replay::start_config;
use crate::config::Config;
use crate::error::Result;
use crate::log::index::LogIndex;
use crate::log::{Flow, Topic};
use crate::output::partial_path;
use crate::run::observer::{RunEnd, StopReason};

use super::{PlannedRun, SweepDir};

/// The state of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    /// Its log is finalized, of the manifest's config, and ended as the config says.
    Complete,
    /// A program is writing its log.
    Running,
    /// It was started and did not finish: to be run again.
    Failed,
    /// Its log is of another config.
    Stale,
    /// Never started.
    Missing,
}

impl State {
    /// The word `sweep status` prints.
    pub fn name(self) -> &'static str {
        match self {
            State::Complete => "complete",
            State::Running => "running",
            State::Failed => "failed",
            State::Stale => "stale",
            State::Missing => "missing",
        }
    }

    /// Whether `sweep run` runs it (again).
    pub fn to_run(self) -> bool {
        matches!(self, State::Failed | State::Missing)
    }
}

/// What a run's files say of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunStatus {
    /// The run's index.
    pub index: usize,
    /// Its name.
    pub name: String,
    /// Its log, relative to the sweep directory.
    pub log: String,
    /// Its state.
    pub state: State,
    /// Why (failed, stale), or how it ended (complete: the stop reason and 2C/N).
    pub detail: String,
}

/// Whether a stop reason is the end a run's config asked for (or the physics gave):
/// anything else — interrupted, an observer error, a failed check, a recovered log —
/// is a run to do again.
pub fn finished(reason: StopReason) -> bool {
    matches!(
        reason,
        StopReason::CollisionsPerParticle
            | StopReason::Time
            | StopReason::TemperatureFloor
            | StopReason::WallClock
            | StopReason::NoEvents
            | StopReason::InelasticCollapse
    )
}

/// The status of one run, planned with `config`.
pub fn run_status(sweep: &SweepDir, run: &PlannedRun, config: &Config) -> RunStatus {
    let log = sweep.log_path(run);
    let (state, detail) = classify(&log, config);
    RunStatus {
        index: run.index,
        name: run.name.clone(),
        log: run.log.clone(),
        state,
        detail,
    }
}

fn classify(log: &Path, config: &Config) -> (State, String) {
    let partial = partial_path(log);
    if let Ok(file) = File::open(&partial) {
        match file.try_lock() {
            Err(std::fs::TryLockError::WouldBlock) => {
                let bytes = file.metadata().map_or(0, |m| m.len());
                return (State::Running, format!("{bytes} bytes written so far"));
            }
            _ if !log.exists() => {
                let bytes = file.metadata().map_or(0, |m| m.len());
                return (
                    State::Failed,
                    format!(
                        "killed: {} holds the {bytes} bytes it wrote",
                        partial.file_name().unwrap_or_default().to_string_lossy()
                    ),
                );
            }
            _ => {}
        }
    }
    if !log.exists() {
        return (State::Missing, String::new());
    }
    match recorded(log) {
        Err(e) => (State::Failed, format!("its log cannot be read: {e}")),
        Ok((None, _)) => (State::Failed, "its log has no start message".into()),
        Ok((Some(recorded), _)) if &recorded != config => (
            State::Stale,
            "its log is of another config than its config file's (left as it is)".into(),
        ),
        Ok((Some(_), None)) => (State::Failed, "its log has no end message".into()),
        Ok((Some(_), Some(end))) if !finished(end.stop_reason) => (
            State::Failed,
            format!(
                "its log ended {} at 2C/N = {:.4}",
                reason(end.stop_reason),
                cpp(config, &end)
            ),
        ),
        Ok((Some(_), Some(end))) => (
            State::Complete,
            format!(
                "{} at 2C/N = {:.4}",
                reason(end.stop_reason),
                cpp(config, &end)
            ),
        ),
    }
}

/// A stop reason as the log writes it (`collisions_per_particle`, `interrupted`).
fn reason(r: StopReason) -> String {
    match serde_json::to_value(r) {
        Ok(serde_json::Value::String(s)) => s,
        _ => format!("{r:?}"),
    }
}

fn cpp(config: &Config, end: &RunEnd) -> f64 {
    2.0 * end.collisions as f64 / config.n as f64
}

/// A finalized log's recorded config and end message, from its index: the first chunk
/// with a `/run` message (the start) and the last (the end).
fn recorded(log: &Path) -> Result<(Option<Config>, Option<RunEnd>)> {
    let Some(index) = LogIndex::open(log)? else {
        return Err(crate::Error::bad_log(log, "not finalized (no summary)"));
    };
    let runs: Vec<usize> = (0..index.chunks.len())
        .filter(|&k| index.holds(k, Topic::Run))
        .collect();
    let (Some(&first), Some(&last)) = (runs.first(), runs.last()) else {
        return Ok((None, None));
    };
    let mut reader = index.reader()?;
    let (mut config, mut end) = (None, None);
    for k in if first == last {
        vec![first]
    } else {
        vec![first, last]
    } {
        reader.read(k, false, |m| {
            if m.topic == Topic::Run {
                let v = m.run().map_err(|e| crate::Error::bad_log(log, e))?;
                match v.get("type").and_then(|t| t.as_str()) {
                    Some("start") => config = start_config(log, m)?,
                    Some("end") => {
                        end = Some(serde_json::from_value(v).map_err(|e| {
                            crate::Error::bad_log(log, format!("bad end message: {e}"))
                        })?)
                    }
                    _ => {}
                }
            }
            Ok(Flow::Continue)
        })?;
    }
    Ok((config, end))
}

/// Every run's status, in index order, with each run's planned config (a run whose
/// config file cannot be read is failed, and says why: plan the sweep again).
pub fn sweep_status(sweep: &SweepDir) -> Result<Vec<RunStatus>> {
    Ok(sweep
        .runs
        .iter()
        .map(|r| match sweep.config(r) {
            Ok(c) => run_status(sweep, r, &c),
            Err(e) => RunStatus {
                index: r.index,
                name: r.name.clone(),
                log: r.log.clone(),
                state: State::Failed,
                detail: format!("its config cannot be read ({e}): plan the sweep again"),
            },
        })
        .collect())
}
