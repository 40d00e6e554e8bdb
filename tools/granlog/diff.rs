//! `granlog diff A B`: compare two logs. Exit 0 equal (within tolerance), 1 different,
//! 2 error.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Args;

use granlog::analysis::diff::{
    diff_logs, diff_stats, DiffOptions, DiffReport, Divergence, StatsDiff,
};
use granlog::{Error, Result};

use crate::Outcome;

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct DiffArgs {
    /// First log.
    a: PathBuf,
    /// Second log.
    b: PathBuf,
    /// Machine-readable JSON.
    #[arg(long)]
    json: bool,
    /// Relative tolerance on floating-point values.
    #[arg(long, default_value_t = 0.0)]
    rel: f64,
    /// Absolute tolerance on floating-point values.
    #[arg(long = "abs", default_value_t = 0.0)]
    abs_tol: f64,
    /// Fields to leave out (repeatable, or comma separated): collision fields t, i, j, g, eps; sample fields
    /// such as events; snapshot fields such as index or x; message times log_time and
    /// publish_time; /run keys such as config.seed, start.version or end.events (a key
    /// leaves out everything below it). An unknown name is refused.
    #[arg(long, value_name = "FIELD", value_delimiter = ',')]
    ignore: Vec<String>,
    /// Compare statistically (for runs that are not event-identical, e.g. other seeds):
    /// T(t) on a common time grid and the velocity distributions.
    #[arg(long)]
    stats: bool,
    /// With --stats: largest relative difference of T(t) still called equal.
    #[arg(long, default_value_t = 0.1)]
    threshold: f64,
}

pub fn diff(args: DiffArgs) -> Result<Outcome> {
    for (name, v) in [
        ("rel", args.rel),
        ("abs", args.abs_tol),
        ("threshold", args.threshold),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::argument(
                name,
                format!("must be a finite number >= 0, got {v}"),
            ));
        }
    }
    if args.stats {
        let s = diff_stats(&args.a, &args.b, args.threshold)?;
        if args.json {
            crate::outln!("{}", serde_json::to_string_pretty(&s).unwrap());
        } else {
            crate::out!("{}", render_stats_diff(&s));
        }
        return Ok(if s.equal {
            Outcome::Ok
        } else {
            Outcome::Failed
        });
    }
    let options = DiffOptions {
        rel: args.rel,
        abs: args.abs_tol,
        ignore: args.ignore.iter().cloned().collect(),
    };
    let report = diff_logs(&args.a, &args.b, &options)?;
    if args.json {
        let mut v = serde_json::to_value(&report).unwrap();
        v["equal"] = report.equal().into();
        crate::outln!("{}", serde_json::to_string_pretty(&v).unwrap());
    } else {
        crate::out!("{}", render_report(&report));
    }
    Ok(if report.equal() {
        Outcome::Ok
    } else {
        Outcome::Failed
    })
}

fn render_stats_diff(s: &StatsDiff) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "T(t): largest relative difference {:.4} at t = {:.4e} over {} points (threshold {})",
        s.max_temperature_difference, s.at_time, s.grid_points, s.threshold
    );
    let _ = writeln!(
        o,
        "speeds c = v/v_T in the last snapshots: Kolmogorov-Smirnov distance {:.4} (1 % critical value {:.4})",
        s.ks_distance, s.ks_critical
    );
    let _ = writeln!(
        o,
        "{}",
        if s.equal {
            "statistically equal"
        } else {
            "statistically DIFFERENT"
        }
    );
    o
}

/// The line that names the first record that differs.
fn first_divergence(d: &Divergence) -> String {
    format!(
        "first divergence at collision {} (t = {}, disks {} and {} in A, {} and {} in B): {} = {} vs {}\n",
        d.index, d.t, d.disks_a.0, d.disks_a.1, d.disks_b.0, d.disks_b.1, d.field, d.a, d.b
    )
}

/// "differs" after one, "differ" after more.
fn verb(n: u64) -> &'static str {
    if n == 1 {
        "differs"
    } else {
        "differ"
    }
}

/// Whether one log's collision records, energy samples and snapshots are the other's
/// first ones, that log holding fewer records (a cut or recovered copy, or the same run
/// stopped earlier): the shorter's name and the longer's.
fn prefix_of(r: &DiffReport) -> Option<(&'static str, &'static str)> {
    let agree = r.continuation.is_none()
        && r.first_divergence
            .as_ref()
            .is_none_or(|d| d.field == "length")
        && r.differing_records == 0
        && r.differing_samples.0 == 0
        && r.differing_snapshots.0 == 0;
    match r.collisions {
        (a, b) if agree && a < b => Some(("A", "B")),
        (a, b) if agree && b < a => Some(("B", "A")),
        _ => None,
    }
}

fn render_report(r: &DiffReport) -> String {
    let mut o = String::new();
    for (k, a, b) in &r.metadata {
        let _ = writeln!(o, "metadata {k}: {a} vs {b}");
    }
    for (t, a, b) in &r.channels {
        let unit = if t == "/snapshots" {
            "snapshots"
        } else {
            "messages"
        };
        let _ = writeln!(o, "channel {t}: {a} {unit} vs {b}");
    }
    // A log without records (record.collisions = off) has none to compare.
    let off = r.metadata.iter().any(|(k, a, b)| {
        k == "start.config.record.collisions" && (a == "\"off\"" || b == "\"off\"")
    });
    if off && r.collisions.0.min(r.collisions.1) == 0 {
        let _ = writeln!(
            o,
            "collision records not compared: {} records no collisions (record.collisions = off)",
            if r.collisions.0 == 0 { "A" } else { "B" }
        );
    } else if let Some(c) = &r.continuation {
        // One log continues the other's run (resumed): compared where both hold data.
        let (later, earlier) = if c.starts.1 > c.starts.0 {
            ("B", "A")
        } else {
            ("A", "B")
        };
        let _ = writeln!(
            o,
            "{later} begins at collision {} and {earlier} at {} (a resumed run): records \
             paired by run index, energy samples and snapshots by time",
            c.starts.0.max(c.starts.1),
            c.starts.0.min(c.starts.1)
        );
        if let Some(d) = &r.first_divergence {
            o += &first_divergence(d);
        }
        let _ = writeln!(
            o,
            "{} of {} collision records both hold differ",
            r.differing_records, c.compared
        );
        let _ = writeln!(
            o,
            "{} and {} paired (A alone holds {} and {}, B alone {} and {}); the samples' \
             event counts and grid labels, and the snapshots' numbers, which count from each \
             run's own start, not compared",
            crate::plural(c.paired_samples, "energy sample"),
            crate::plural(c.paired_snapshots, "snapshot"),
            c.unpaired_samples.0,
            c.unpaired_snapshots.0,
            c.unpaired_samples.1,
            c.unpaired_snapshots.1
        );
    } else if let Some(d) = &r.first_divergence {
        if d.field == "length" {
            let _ = writeln!(
                o,
                "collision streams agree for {} records, then one ends: {} vs {}",
                d.index, d.a, d.b
            );
        } else {
            o += &first_divergence(d);
        }
        let _ = writeln!(
            o,
            "{} of {} common collision records differ",
            r.differing_records,
            r.collisions.0.min(r.collisions.1)
        );
    }
    if let (n, Some(first)) = &r.differing_samples {
        let _ = writeln!(
            o,
            "{} {}; first: {first}",
            crate::plural(*n, "energy sample"),
            verb(*n)
        );
    }
    if let (n, Some(first)) = &r.differing_snapshots {
        let _ = writeln!(
            o,
            "{} {}; first: {first}",
            crate::plural(*n, "snapshot"),
            verb(*n)
        );
    }
    if let Some(s) = &r.at_stop {
        let items: Vec<String> = [
            s.end_sample.map(|t| format!("its end sample (t = {t})")),
            s.final_snapshot
                .map(|t| format!("its final snapshot (t = {t})")),
        ]
        .into_iter()
        .flatten()
        .collect();
        let other = if s.log == "A" { "B" } else { "A" };
        let _ = writeln!(
            o,
            "{} stopped earlier: {}, which it takes at its stop, {} not compared: {other} went \
             on past them",
            s.log,
            items.join(" and "),
            if items.len() == 1 { "is" } else { "are" }
        );
    }
    if let (n, Some(first)) = &r.differing_times {
        let _ = writeln!(
            o,
            "{} {} in log or publish time; first: {first}",
            crate::plural(*n, "message"),
            verb(*n)
        );
    }
    let physics_agrees = r.first_divergence.is_none()
        && r.differing_samples.0 == 0
        && r.differing_snapshots.0 == 0
        && r.channels.is_empty();
    if let (Some(c), true) = (
        &r.continuation,
        r.first_divergence.is_none() && r.differing_samples.0 == 0 && r.differing_snapshots.0 == 0,
    ) {
        let _ = writeln!(
            o,
            "the runs agree where both hold data: {} collision records, {} and {} the same",
            c.compared,
            crate::plural(c.paired_samples, "energy sample"),
            crate::plural(c.paired_snapshots, "snapshot")
        );
    } else if let Some((short, long)) = prefix_of(r) {
        // A cut, recovered or shorter run of the same experiment.
        let (k, m) = (
            r.collisions.0.min(r.collisions.1),
            r.collisions.0.max(r.collisions.1),
        );
        let stop = r.at_stop.as_ref().filter(|s| s.log == short);
        let before = if stop.is_some() {
            " before its stop"
        } else {
            ""
        };
        let _ = writeln!(
            o,
            "the runs agree as far as {short} goes: {short} holds the first {k} of {long}'s {m} \
             collision records, and its energy samples and snapshots{before} are {long}'s first \
             ones"
        );
    } else if !r.equal() && physics_agrees {
        let _ = writeln!(
            o,
            "the runs agree: {} collision records, energy samples and snapshots the same; only \
             the above differs",
            r.collisions.0
        );
    }
    if r.equal() {
        let _ = writeln!(
            o,
            "equal: {} collision records, energy samples and snapshots agree",
            r.collisions.0
        );
    }
    o
}
