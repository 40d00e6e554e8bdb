//! `granlog replay LOG --at T | --verify`: exact reconstruction from the log alone.

use std::path::PathBuf;

use clap::Args;

use granlog::analysis::replay::state_at;
use granlog::analysis::verify::verify_log;
use granlog::output::{OnFailure, Output};
use granlog::run::progress::PassProgress;
use granlog::{Error, Result};

use crate::Outcome;

#[derive(Args)]
#[command(allow_negative_numbers = true)]
#[command(group(clap::ArgGroup::new("mode").required(true).args(["at", "verify"])))]
pub struct ReplayArgs {
    /// The log.
    log: PathBuf,
    /// Rebuild the exact state at this simulated time.
    #[arg(long, value_name = "T")]
    at: Option<f64>,
    /// Walk the whole log and check every snapshot and energy sample against the
    /// reconstruction from the collision records, bit for bit.
    #[arg(long)]
    verify: bool,
    /// With --at: write the state as CSV (id,x,y,vx,vy) to this file (`-`: stdout).
    #[arg(long, short, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Overwrite --out if it exists.
    #[arg(long)]
    force: bool,
}

pub fn replay(args: ReplayArgs) -> Result<Outcome> {
    if args.verify {
        return verify(&args);
    }
    let t = args.at.expect("clap requires --at or --verify");
    if !t.is_finite() || t < 0.0 {
        return Err(Error::argument(
            "at",
            format!("must be a finite time >= 0, got {t}"),
        ));
    }
    // `-`: the table on stdout; a file: written whole or not at all, never over the log.
    let to_stdout = args.out.as_deref() == Some(std::path::Path::new("-"));
    let output = match &args.out {
        Some(out) if !to_stdout => {
            granlog::log::refuse_same_file(&args.log, out, "the table", "out")?;
            Some(Output::create(out, args.force, OnFailure::Remove)?)
        }
        _ => None,
    };
    let (config, snap) = state_at(&args.log, t)?;
    let n = snap.vx.len();
    let kinetic: f64 = snap
        .vx
        .iter()
        .zip(&snap.vy)
        .map(|(a, b)| a * a + b * b)
        .sum::<f64>();
    let temperature = config.mass * kinetic / (2.0 * n as f64);
    let summary = format!(
        "state at t = {t}: N = {n}, after {} collisions ({:.2} collisions per particle, 2C/N), T = {temperature:.9e}",
        snap.collisions,
        2.0 * snap.collisions as f64 / n as f64
    );
    let table = csv_table(&snap);
    if to_stdout {
        // The table alone on stdout, the summary on stderr.
        crate::say(&summary);
        crate::out!("{table}");
        return Ok(Outcome::Ok);
    }
    crate::outln!("{summary}");
    if let Some(output) = output {
        let path = output.path().to_path_buf();
        std::io::Write::write_all(&mut output.file(), table.as_bytes()).map_err(|error| {
            Error::Io {
                path: output.writing_to().to_path_buf(),
                error,
            }
        })?;
        output.commit()?;
        crate::outln!("wrote {}", path.display());
    }
    Ok(Outcome::Ok)
}

/// The state as plain CSV `id,x,y,vx,vy` (what `granlog export --format csv` writes),
/// every number printed so that it reads back to the same f64.
fn csv_table(snap: &granlog::log::Snapshot) -> String {
    let mut w = Vec::with_capacity(snap.len() * 90 + 20);
    granlog::analysis::export::csv::write_state(&mut w, snap).expect("writing to memory");
    String::from_utf8(w).expect("CSV is ASCII")
}

fn verify(args: &ReplayArgs) -> Result<Outcome> {
    let mut progress = PassProgress::new();
    let v = verify_log(&args.log, |done| {
        progress.update(done, "collision records replayed")
    })?;
    progress.finish();
    match &v.mismatch {
        Some(m) => {
            crate::outln!(
                "MISMATCH after {} collision records replayed: {m}",
                v.records
            );
            Ok(Outcome::Failed)
        }
        None => {
            // The snapshots as `info` counts them, the initial one included: it is the
            // replay's start, drawn again from the seed when this version recorded it.
            let snapshots = if v.initial_state_regenerated {
                format!(
                    "{} (the initial one drawn again from the seed)",
                    crate::plural(v.snapshots, "snapshot")
                )
            } else {
                format!(
                    "{} after the initial one (the replay's start)",
                    crate::plural(v.snapshots.saturating_sub(1), "snapshot")
                )
            };
            crate::outln!(
                "verified: {} collision records replayed; {snapshots} and {} reproduced bit \
                 for bit",
                v.records,
                crate::plural(v.samples, "energy sample")
            );
            crate::outln!(
                "  and the sample times and snapshot marks recomputed from the config{}",
                if v.summary.end.is_some() {
                    ", the end message and the file's own counts"
                } else {
                    " (the log has no end message)"
                }
            );
            let resumed = v
                .summary
                .start
                .as_ref()
                .and_then(|s| s.pointer("/derived/resumed_from"));
            if let Some(from) = resumed {
                let (snapshot, log) = (
                    from.get("snapshot").map_or("?".into(), |v| v.to_string()),
                    from.get("log").and_then(|v| v.as_str()).unwrap_or("?"),
                );
                if v.summary.format_version() >= 4 {
                    crate::outln!(
                        "  a resumed log: its first state is snapshot {snapshot} of {log}, as the \
                         digest in its start message says"
                    );
                } else {
                    crate::outln!(
                        "note: a resumed log; its first state, snapshot {snapshot} of {log}, is \
                         taken as the log it continues gave it (format 3 records nothing to \
                         check it against)"
                    );
                }
            }
            // What a damaged or unfinished log holds may verify, but the log does not:
            // exit 1, so that a script checking the exit code never takes it for whole.
            if !v.summary.complete() {
                if v.summary.being_written {
                    crate::outln!(
                        "NOT COMPLETE: a run is still writing it; the part read so far \
                         verifies"
                    );
                    return Ok(Outcome::Failed);
                }
                crate::outln!(
                    "NOT COMPLETE ({}): the part read verifies, the log does not; `granlog \
                     recover` makes a finalized copy of that part",
                    v.summary
                        .damage
                        .as_deref()
                        .unwrap_or("no end message or footer")
                );
                return Ok(Outcome::Failed);
            }
            Ok(Outcome::Ok)
        }
    }
}
