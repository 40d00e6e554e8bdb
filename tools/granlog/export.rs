//! `granlog export LOG --format xyz|csv|foxglove --out FILE`: states and statistics of a
//! log in the formats OVITO, ASE, pandas and Foxglove read.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use clap::{Args, ValueEnum};

use granlog::analysis::export::{csv, for_each_frame, foxglove, xyz, Frames};
use granlog::output::{OnFailure, Output};
use granlog::{Error, Result};

use crate::Outcome;

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Format {
    /// Extended XYZ, one frame per state (OVITO, ASE).
    Xyz,
    /// One state as plain CSV id,x,y,vx,vy, with NAME.json beside NAME.csv saying what it is.
    Csv,
    /// A companion MCAP for Foxglove: disks, T(t), collision rates, notes.
    Foxglove,
}

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct ExportArgs {
    /// The log.
    log: PathBuf,
    /// What to write.
    #[arg(long, value_enum)]
    format: Format,
    /// The file to write (never over the log; an existing file only with --force).
    #[arg(long, short)]
    out: PathBuf,
    /// The exact states at these times (rebuilt from the records) instead of snapshots.
    #[arg(
        long,
        value_name = "T,...",
        value_delimiter = ',',
        conflicts_with = "snapshots"
    )]
    at: Vec<f64>,
    /// Only the snapshots with these indices [default: all; csv: give one].
    #[arg(long, value_name = "INDEX,...", value_delimiter = ',')]
    snapshots: Vec<u64>,
    /// Overwrite --out if it exists.
    #[arg(long)]
    force: bool,
}

pub fn export(args: ExportArgs) -> Result<Outcome> {
    if let Some(t) = args.at.iter().find(|t| !t.is_finite() || **t < 0.0) {
        return Err(Error::argument(
            "at",
            format!("must be finite times >= 0, got {t}"),
        ));
    }
    let frames = if !args.at.is_empty() {
        Frames::Times(args.at.clone())
    } else if !args.snapshots.is_empty() {
        Frames::Snapshots(Some(args.snapshots.clone()))
    } else {
        Frames::Snapshots(None)
    };
    if args.format == Format::Csv && args.at.len() + args.snapshots.len() != 1 {
        return Err(Error::argument(
            "format",
            "csv holds one state: give one --at T or one --snapshots INDEX",
        ));
    }
    if args.out.as_os_str() == "-" {
        return Err(Error::argument(
            "out",
            match args.format {
                Format::Csv => {
                    "export writes a file, with its metadata beside it in NAME.json, not \
                     standard output; for one state as CSV on standard output use \
                     `granlog replay LOG --at T --out -`"
                }
                Format::Xyz | Format::Foxglove => {
                    "export writes a file, not standard output: give a file name (e.g. \
                     --out states.xyz)"
                }
            },
        ));
    }
    granlog::log::refuse_same_file(&args.log, &args.out, "the export", "out")?;
    if args.format == Format::Csv {
        // The metadata goes beside the table, under the same name with .json: refused
        // before anything is written, as the table itself is, if it would replace a file
        // (a config saved as state.json, say) or the log.
        let side = args.out.with_extension("json");
        granlog::log::refuse_same_file(&args.log, &side, "the metadata", "out")?;
        if side == args.out {
            return Err(Error::argument(
                "out",
                "the CSV's metadata goes beside it with the extension .json: give the table \
                 another extension (e.g. state.csv)",
            ));
        }
        if !args.force && side.exists() {
            // Both named when both are there: refused for one, the other would be next.
            let what = if args.out.exists() {
                format!(
                    "{} and {} (the CSV's metadata goes there) exist",
                    args.out.display(),
                    side.display()
                )
            } else {
                format!("{} exists (the CSV's metadata goes there)", side.display())
            };
            return Err(Error::argument(
                "out",
                format!("{what}: --force overwrites them"),
            ));
        }
    }
    // A log without its summary (cut, damaged, or still being written) exports what it
    // holds, and says so once it has (as stats and render do).
    let unfinished = granlog::log::index::LogIndex::open(&args.log)
        .map(|index| index.is_none())
        .unwrap_or(false);
    let output = Output::create(&args.out, args.force, OnFailure::Remove)?;
    let io = |output: &Output| {
        let path = output.writing_to().to_path_buf();
        move |error| Error::Io { path, error }
    };
    let mut sidecar = None;
    let summary = match args.format {
        Format::Xyz => {
            let mut w = BufWriter::new(output.file());
            let snapshots = args.at.is_empty();
            let n = for_each_frame(&args.log, &frames, |config, snap| {
                xyz::write_frame(&mut w, config, snap, snapshots).map_err(io(&output))
            })?;
            w.flush().map_err(io(&output))?;
            format!("{} of extended XYZ", crate::plural(n, "frame"))
        }
        Format::Csv => {
            let mut w = BufWriter::new(output.file());
            let log = args.log.display().to_string();
            let snapshot = args.at.is_empty();
            for_each_frame(&args.log, &frames, |config, snap| {
                csv::write_state(&mut w, snap).map_err(io(&output))?;
                sidecar = Some(csv::metadata(&log, config, snap, snapshot));
                Ok(())
            })?;
            w.flush().map_err(io(&output))?;
            "one state as CSV".to_string()
        }
        Format::Foxglove => {
            let w = foxglove::write_companion(&args.log, &frames, BufWriter::new(output.file()))?;
            format!(
                "{}, {}, {}, {} for Foxglove",
                crate::plural(w.scenes, "scene"),
                crate::plural(w.samples, "energy sample"),
                crate::plural(w.bins, "collision bin"),
                crate::plural(w.logs, "note")
            )
        }
    };
    let path = output.path().to_path_buf();
    output.commit()?;
    if unfinished {
        crate::say(&format!(
            "granlog: warning: {} is not finalized (cut, damaged, or still being written): \
             exported what it holds",
            args.log.display()
        ));
    }
    if let Some(meta) = sidecar {
        let side = path.with_extension("json");
        let text = serde_json::to_string_pretty(&meta).expect("JSON serialises") + "\n";
        // Checked before the table was written: overwritten only with --force.
        let out = Output::create(&side, true, OnFailure::Remove)?;
        std::io::Write::write_all(&mut out.file(), text.as_bytes()).map_err(io(&out))?;
        out.commit()?;
        crate::outln!(
            "wrote {} ({summary}) and {}",
            path.display(),
            side.display()
        );
    } else {
        crate::outln!("wrote {} ({summary})", path.display());
    }
    Ok(Outcome::Ok)
}
