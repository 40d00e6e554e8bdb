//! `granlog info LOG`: what a log holds.

use std::path::PathBuf;

use clap::Args;
use serde_json::{json, Value};

use granlog::log::{read_log, Flow, LogSummary};
use granlog::run::progress::PassProgress;
use granlog::{Config, Result};

use crate::Outcome;

#[derive(Args)]
pub struct InfoArgs {
    /// The log.
    log: PathBuf,
    /// Machine-readable JSON instead of text.
    #[arg(long)]
    json: bool,
}

pub fn info(args: InfoArgs) -> Result<Outcome> {
    let mut progress = PassProgress::new();
    let mut messages = 0u64;
    let summary = read_log(&args.log, |_| {
        messages += 1;
        progress.update(messages, "messages read");
        Ok(Flow::Continue)
    })?;
    progress.finish();
    if args.json {
        crate::outln!(
            "{}",
            serde_json::to_string_pretty(&to_json(&summary)).unwrap()
        );
    } else {
        crate::out!("{}", render_info(&summary));
    }
    Ok(Outcome::Ok)
}

fn status(s: &LogSummary) -> String {
    if s.being_written {
        // A run still going: its open chunk is not in the file yet, which is no damage.
        return format!(
            "BEING WRITTEN: another program (a run still going) is writing it; read up to \
             byte {} of it as it is now",
            s.bytes
        );
    }
    match (&s.damage, s.finalized, &s.end) {
        (None, true, Some(end)) => format!("complete (finalized; run ended: {})", end.stop_reason),
        (None, true, None) => "finalized, but the run's end message is missing".into(),
        (Some(d), true, _) => format!("DAMAGED: read up to the damage; {d}"),
        (Some(d), false, _) => format!("NOT FINALIZED: read up to the damage; {d}"),
        (None, false, _) => "NOT FINALIZED: no footer".into(),
    }
}

fn to_json(s: &LogSummary) -> Value {
    let start = s.start.clone().unwrap_or(Value::Null);
    json!({
        "path": s.path,
        "bytes": s.bytes,
        "status": status(s),
        "finalized": s.finalized,
        "being_written": s.being_written,
        "complete": s.complete(),
        "damage": s.damage,
        "library": s.library,
        "version": start.get("version"),
        "format_version": start.get("format_version"),
        "config": start.get("config"),
        "derived": start.get("derived"),
        "seed": start.get("config").and_then(|c| c.get("seed")),
        "messages": s.messages,
        "collisions": s.collisions,
        "first_collision": s.first_collision,
        "resumed_from": start.pointer("/derived/resumed_from"),
        "snapshots": s.snapshots,
        "samples": s.samples,
        "notes": s.notes.iter().map(|(t, level, message)| json!({"t": t, "level": level, "message": message})).collect::<Vec<_>>(),
        "time_span": s.time_span,
        "collision_span": s.collision_span,
        "end": s.end,
    })
}

fn render_info(s: &LogSummary) -> String {
    let start = s.start.clone().unwrap_or(Value::Null);
    let config: Option<Config> = start
        .get("config")
        .and_then(|c| serde_json::from_value(c.clone()).ok());
    let mut out = String::new();
    let mut line = |k: &str, v: String| out += &format!("{k:<12} {v}\n");
    line("file", format!("{} ({} bytes)", s.path.display(), s.bytes));
    line("status", status(s));
    line(
        "program",
        format!(
            "{} (log format {})",
            s.library,
            start
                .get("format_version")
                .map(|v| v.to_string())
                .unwrap_or("?".into())
        ),
    );
    let n = match &config {
        Some(c) => {
            line("seed", c.seed.to_string());
            line(
                "disks",
                format!(
                    "N = {}, eta = {}, T0 = {}, sigma = {}, m = {}",
                    c.n, c.eta, c.t0, c.sigma, c.mass
                ),
            );
            line("law", c.restitution.describe());
            line(
                "recording",
                format!("collisions {}", c.record.collisions.describe()),
            );
            let stop = [
                ("until_cpp", c.stop.until_cpp),
                ("until_time", c.stop.until_time),
                ("t_floor", c.stop.t_floor),
                ("wall_limit_s", c.stop.wall_limit_s),
            ];
            let stop: Vec<String> = stop
                .iter()
                .filter_map(|(k, v)| v.map(|v| format!("{k} = {v}")))
                .collect();
            line("stop at", stop.join(", "));
            c.n as f64
        }
        None => {
            line("config", "missing or unreadable".into());
            f64::NAN
        }
    };
    if let Some(d) = start.get("derived") {
        let get = |k: &str| d.get(k).map(|v| v.to_string()).unwrap_or("?".into());
        line(
            "derived",
            format!(
                "L = {}, n = {}, g2 = {}, {} cells per side",
                get("box_length"),
                get("number_density"),
                get("g2"),
                get("cells_per_side")
            ),
        );
    }
    let channels: Vec<String> = s.messages.iter().map(|(k, v)| format!("{k} {v}")).collect();
    line("messages", channels.join(", "));
    if let Some(from) = start.pointer("/derived/resumed_from") {
        let get = |k: &str| from.get(k).map(|v| v.to_string()).unwrap_or("?".into());
        line(
            "resumed",
            format!(
                "from {} at its snapshot {} (t = {}, after {} collisions)",
                get("log"),
                get("snapshot"),
                get("time"),
                get("collisions")
            ),
        );
    }
    let (first, last) = (s.first_collision, s.first_collision + s.collisions);
    let cpp = |c: u64| 2.0 * c as f64 / n;
    // A log without records: what the run counted, from its end message.
    let off = s.level() == granlog::config::CollisionLevel::Off;
    let counted = s.end.as_ref().map(|e| e.collisions);
    line(
        "collisions",
        match (n.is_finite(), first) {
            _ if off => match counted {
                Some(c) if n.is_finite() => format!(
                    "not recorded (record.collisions = off); the run made {c} ({:.2} \
                     collisions per particle, 2C/N)",
                    cpp(c)
                ),
                _ => "not recorded (record.collisions = off)".to_string(),
            },
            (false, _) => s.collisions.to_string(),
            (true, 0) => format!(
                "{} ({:.2} collisions per particle, 2C/N)",
                s.collisions,
                cpp(s.collisions)
            ),
            (true, _) => format!(
                "{} records, run indices {first}..{last} (2C/N {:.2} to {:.2})",
                s.collisions,
                cpp(first),
                cpp(last)
            ),
        },
    );
    line("snapshots", s.snapshots.to_string());
    line("samples", s.samples.to_string());
    if let Some((a, b)) = s.time_span {
        line("time span", format!("{a} .. {b}"));
    }
    if let Some(end) = &s.end {
        // A recovered log's engine counts are unknown (its end message says 0).
        let events = if end.stop_reason == granlog::run::observer::StopReason::Recovered {
            "events unknown (recovered)".to_string()
        } else {
            format!(
                "{} events ({} cell crossings, {} stale predictions)",
                end.events, end.cell_crossings, end.invalidated
            )
        };
        line(
            "end",
            format!("t = {}, T = {:.6e}, {events}", end.t, end.temperature),
        );
    }
    for (t, level, message) in &s.notes {
        let kind = match level {
            0..=2 => "note",
            3 => "warning",
            _ => "error",
        };
        line(kind, format!("at t = {t}: {message}"));
    }
    out
}
