//! Export of states from a log into the formats other tools read: extended XYZ for OVITO
//! and ASE ([`xyz`]), plain CSV for pandas ([`csv`]), and a companion MCAP file that
//! Foxglove plots and draws ([`foxglove`]). The states are the log's snapshots or the
//! exact states at given times (rebuilt by [`super::replay`]); every number is written
//! so that it reads back to the same f64. Uses the log reader and the replay.

pub mod csv;
pub mod foxglove;
pub mod xyz;

use std::path::Path;

use super::replay::{start_config, state_at};
use crate::config::Config;
use crate::error::{Error, Result};
use crate::log::{read_log, Flow, Snapshot, Topic};

/// Which states to export.
#[derive(Debug, Clone, PartialEq)]
pub enum Frames {
    /// The log's snapshots: all of them, or those with these indices.
    Snapshots(Option<Vec<u64>>),
    /// The exact states at these times, in the order given.
    Times(Vec<f64>),
}

/// Calls `each` with the config and every state `which` names, in order; returns how
/// many. Snapshot indices the log does not hold are an error that names them.
pub fn for_each_frame(
    path: &Path,
    which: &Frames,
    mut each: impl FnMut(&Config, &Snapshot) -> Result<()>,
) -> Result<u64> {
    let mut done = 0u64;
    match which {
        Frames::Times(times) => {
            for &t in times {
                let (config, snap) = state_at(path, t)?;
                each(&config, &snap)?;
                done += 1;
            }
        }
        Frames::Snapshots(wanted) => {
            let mut config: Option<Config> = None;
            let (mut found, mut held) = (Vec::new(), Vec::new());
            read_log(path, |msg| {
                if let Some(c) = start_config(path, msg)? {
                    config = Some(c);
                }
                if msg.topic == Topic::Snapshots {
                    let snap = msg.snapshot().map_err(|m| Error::bad_log(path, m))?;
                    held.push(snap.index);
                    if wanted.as_ref().is_none_or(|w| w.contains(&snap.index)) {
                        let config = config
                            .as_ref()
                            .ok_or_else(|| Error::bad_log(path, "a snapshot before the start"))?;
                        each(config, &snap)?;
                        found.push(snap.index);
                        done += 1;
                        // Every snapshot asked for is in: the rest of the log is not read.
                        if wanted
                            .as_ref()
                            .is_some_and(|w| w.iter().all(|i| found.contains(i)))
                        {
                            return Ok(Flow::Stop);
                        }
                    }
                }
                Ok(Flow::Continue)
            })?;
            if let Some(w) = wanted {
                let missing: Vec<String> = w
                    .iter()
                    .filter(|i| !found.contains(i))
                    .map(u64::to_string)
                    .collect();
                if !missing.is_empty() {
                    let held: Vec<String> = held.iter().map(u64::to_string).collect();
                    return Err(Error::argument(
                        "snapshots",
                        format!(
                            "the log holds no snapshot {}; its snapshots are {}",
                            missing.join(", "),
                            if held.is_empty() {
                                "none".to_string()
                            } else {
                                held.join(", ")
                            }
                        ),
                    ));
                }
            }
        }
    }
    Ok(done)
}
