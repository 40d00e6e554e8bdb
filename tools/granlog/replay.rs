//! `granlog replay LOG --at T | --verify`: exact reconstruction from the log alone.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use granlog::progress::PassProgress;
use granlog::replay::state_at;
use granlog::verify::verify_log;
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
    /// With --at: write the state as CSV (id,x,y,vx,vy) to this file.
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
        return Err(Error::config(
            "at",
            format!("must be a finite time >= 0, got {t}"),
        ));
    }
    if let Some(out) = &args.out {
        if out == &args.log {
            return Err(Error::config(
                "out",
                "the output would overwrite the log being read",
            ));
        }
        if out.exists() && !args.force {
            return Err(Error::OutputExists(out.clone()));
        }
    }
    let (config, snap) = state_at(&args.log, t)?;
    let n = snap.vx.len();
    let kinetic: f64 = snap
        .vx
        .iter()
        .zip(&snap.vy)
        .map(|(a, b)| a * a + b * b)
        .sum::<f64>();
    let temperature = config.mass * kinetic / (2.0 * n as f64);
    println!(
        "state at t = {t}: N = {n}, after {} collisions ({:.2} collisions per particle, 2C/N), T = {temperature:.9e}",
        snap.collisions,
        2.0 * snap.collisions as f64 / n as f64
    );
    if let Some(out) = &args.out {
        let io = |error| Error::Io {
            path: out.clone(),
            error,
        };
        let mut w = std::io::BufWriter::new(std::fs::File::create(out).map_err(io)?);
        writeln!(
            w,
            "# granlog state at t = {t}, {} collisions; positions wrapped into [0, L), L = {}",
            snap.collisions,
            granlog::theory::box_length(config.n, config.eta, config.sigma)
        )
        .map_err(io)?;
        writeln!(w, "id,x,y,vx,vy").map_err(io)?;
        for k in 0..n {
            // {:?} prints the shortest text that reads back to the same f64.
            writeln!(
                w,
                "{k},{:?},{:?},{:?},{:?}",
                snap.x[k], snap.y[k], snap.vx[k], snap.vy[k]
            )
            .map_err(io)?;
        }
        w.flush().map_err(io)?;
        println!("wrote {}", out.display());
    }
    Ok(Outcome::Ok)
}

fn verify(args: &ReplayArgs) -> Result<Outcome> {
    let mut progress = PassProgress::new();
    let v = verify_log(&args.log, |done| {
        progress.update(done, "collision records replayed")
    })?;
    progress.finish();
    match &v.mismatch {
        Some(m) => {
            println!(
                "MISMATCH after {} collision records replayed: {m}",
                v.collisions
            );
            Ok(Outcome::Failed)
        }
        None => {
            println!(
                "verified: {} collision records replayed; {} snapshots and {} energy samples reproduced bit for bit",
                v.collisions,
                v.snapshots.saturating_sub(1),
                v.samples
            );
            if !v.summary.complete() {
                println!(
                    "note: the log is not complete ({}); verified what it holds",
                    v.summary
                        .damage
                        .as_deref()
                        .unwrap_or("no end message or footer")
                );
            }
            Ok(Outcome::Ok)
        }
    }
}
