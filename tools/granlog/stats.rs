//! `granlog stats LOG [--json] [--csv DIR]`: statistics from the log alone.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Args;

use granlog::analysis::stats::{log_stats, Stats, StatsOptions};
use granlog::run::progress::PassProgress;
use granlog::{Error, Result};

use crate::Outcome;

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct StatsArgs {
    /// The log.
    log: PathBuf,
    /// Everything as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Also write the full tables as CSV files into this directory.
    #[arg(long, value_name = "DIR")]
    csv: Option<PathBuf>,
    /// Analyse only the snapshot nearest each of these collisions per particle, within half
    /// a snapshot spacing (comma-separated).
    #[arg(long, value_name = "CPP,...", value_delimiter = ',')]
    marks: Vec<f64>,
    /// Also analyse the exact states at these simulated times, rebuilt from the log
    /// (comma-separated; one replay pass each).
    #[arg(long, value_name = "T,...", value_delimiter = ',')]
    times: Vec<f64>,
    /// Time bins per decade for the collision statistics.
    #[arg(long, default_value_t = 5)]
    bins_per_decade: u32,
    /// Cluster link distance in diameters.
    #[arg(long, default_value_t = 1.1)]
    cluster_cutoff: f64,
}

pub fn stats(args: StatsArgs) -> Result<Outcome> {
    if args.bins_per_decade == 0 || args.bins_per_decade > 1000 {
        return Err(Error::argument("bins-per-decade", "must lie in [1, 1000]"));
    }
    if !(args.cluster_cutoff.is_finite() && args.cluster_cutoff >= 1.0) {
        return Err(Error::argument(
            "cluster-cutoff",
            "must be a finite number >= 1",
        ));
    }
    granlog::analysis::stats::check_times(&args.times)?;
    let options = StatsOptions {
        bins_per_decade: args.bins_per_decade,
        marks_cpp: args.marks.clone(),
        cluster_cutoff: args.cluster_cutoff,
        ..StatsOptions::default()
    };
    let mut progress = PassProgress::new();
    let stats = log_stats(&args.log, &options, |done| {
        progress.update(done, "collision records read")
    })?;
    progress.finish();
    let mut stats = stats;
    if let Some((message, none)) = granlog::analysis::stats::unanswered_marks(&stats, &args.marks) {
        if none && args.times.is_empty() {
            return Err(Error::argument("marks", message));
        }
        crate::say(&format!("granlog: warning: {message}"));
    }
    if let Some(message) = granlog::analysis::stats::distant_marks(&stats, &args.marks) {
        crate::say(&format!("granlog: note: {message}"));
    }
    granlog::analysis::stats::add_states_at(&args.log, &mut stats, &args.times, &options)?;
    if let Some(dir) = &args.csv {
        write_csv(dir, &stats)?;
    }
    if args.json {
        crate::outln!(
            "{}",
            serde_json::to_string_pretty(&stats).expect("stats serialise")
        );
    } else {
        crate::out!("{}", render_stats(&args.log, &stats));
        if let Some(dir) = &args.csv {
            crate::outln!("CSV tables written to {}", dir.display());
        }
    }
    Ok(Outcome::Ok)
}

fn opt(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.4e}"))
}

/// About `rows` rows spread evenly over `n` (always the first and the last).
fn pick(n: usize, rows: usize) -> Vec<usize> {
    if n <= rows {
        return (0..n).collect();
    }
    let mut out: Vec<usize> = (0..rows).map(|k| k * (n - 1) / (rows - 1)).collect();
    out.dedup();
    out
}

/// Indices of about `rows` of the ascending `times`, spread evenly in log t (the first
/// and the last always among them).
fn pick_log_spaced(times: &[f64], rows: usize) -> Vec<usize> {
    let positive: Vec<usize> = (0..times.len()).filter(|&k| times[k] > 0.0).collect();
    let (Some(&a), Some(&b)) = (positive.first(), positive.last()) else {
        return pick(times.len(), rows);
    };
    let (la, lb) = (times[a].ln(), times[b].ln());
    let mut out: Vec<usize> = (0..times.len())
        .filter(|&k| times[k] <= 0.0)
        .take(1)
        .collect();
    let mut j = a;
    for r in 0..rows {
        let target = la + (lb - la) * r as f64 / (rows - 1).max(1) as f64;
        while j < b && (times[j + 1].ln() - target).abs() <= (times[j].ln() - target).abs() {
            j += 1;
        }
        out.push(j);
    }
    out.dedup();
    out
}

pub fn render_stats(path: &Path, s: &Stats) -> String {
    let c = &s.config;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{}: N = {}, eta = {}, {}{}",
        path.display(),
        c.n,
        c.eta,
        c.restitution.describe(),
        if s.complete {
            ""
        } else {
            "  [log NOT complete: statistics of what it holds]"
        }
    );
    let _ = writeln!(
        o,
        "theory: g2 = {:.6}, 1/tau_H = {}, elastic EOS P/(nT) = 1 + 2 eta g2 = {:.5}{}",
        s.g2,
        opt(s.haff_rate),
        s.eos_elastic,
        s.step_law.map_or(String::new(), |(g0, a)| format!(
            ", step law g0 = {g0:.6}, alpha = {a:.6e}"
        ))
    );
    if let Some((reason, t)) = s.end {
        let _ = writeln!(o, "run: ended at t = {t} (stop_reason: {reason})");
    }
    for (t, message) in &s.warnings {
        let _ = writeln!(o, "run warned at t = {t}: {message}");
    }
    let _ = writeln!(
        o,
        "\ntemperature (T from /energy; theory from the run's parameters)"
    );
    let _ = writeln!(
        o,
        "{:>12} {:>10} {:>12} {:>12} {:>12} {:>12}",
        "t", "2C/N", "T", "Haff", "ODE", "late-time"
    );
    let times: Vec<f64> = s.temperature.iter().map(|p| p.t).collect();
    for k in pick_log_spaced(&times, 16) {
        let p = &s.temperature[k];
        let _ = writeln!(
            o,
            "{:>12.4e} {:>10.2} {:>12.4e} {:>12} {:>12} {:>12}",
            p.t,
            p.cpp,
            p.temperature,
            opt(p.haff),
            opt(p.ode),
            opt(p.late_time)
        );
    }
    if s.config.record.collisions == granlog::config::CollisionLevel::Off {
        let _ = writeln!(
            o,
            "\ncollision statistics (frequency, Enskog ratio, losses, pressure, impact speeds): \
             none, this log records no collisions (record.collisions = off); the temperature \
             above and the snapshots below are from its samples and snapshots"
        );
    } else {
        let _ = writeln!(o, "\ncollisions in logarithmic time bins (frequency per disk; pressure from the collision impulses)");
        let _ = writeln!(
            o,
            "{:>11} {:>11} {:>10} {:>11} {:>11} {:>7} {:>9} {:>11} {:>8}",
            "t from",
            "t to",
            "count",
            "frequency",
            "Enskog",
            "ratio",
            "inelastic",
            "loss rate",
            "P/(nT)"
        );
        for b in &s.collisions {
            let _ = writeln!(
                o,
                "{:>11.3e} {:>11.3e} {:>10} {:>11.4e} {:>11.4e} {:>7.4} {:>9.4} {:>11.4e} {:>8.4}",
                b.t_start,
                b.t_end,
                b.collisions,
                b.frequency,
                b.enskog,
                b.frequency / b.enskog,
                b.inelastic_fraction,
                b.loss_rate,
                b.pressure_ratio
            );
        }
        if s.records == 0 {
            let _ = writeln!(o, "\nimpact speeds: no collision records");
        } else if let Some(imp) = &s.impact_speeds {
            let mean: f64 = imp
                .u
                .iter()
                .zip(&imp.density)
                .map(|(u, d)| u * d)
                .sum::<f64>()
                * (imp.u[1] - imp.u[0]);
            let _ = writeln!(
                o,
                "\nimpact speeds: {} records; mean g/v_T = {mean:.4} (molecular chaos: sqrt(pi/2) = 1.2533){}",
                s.records,
                imp.below_g_star.map_or(String::new(), |f| format!("; fraction with g <= g*: {f:.4}"))
            );
        }
    }
    let _ = writeln!(o, "\nsnapshots (c = v/v_T; Maxwell in brackets; density variance Var(N)/<N> in boxes of side l)");
    let _ = writeln!(
        o,
        "{:>5} {:>11} {:>9} {:>11} {:>17} {:>20} {:>20} {:>9} {:>9} {:>9} {:>8}",
        "index",
        "t",
        "2C/N",
        "T",
        "a2",
        "c > 2",
        "g* < v < 1.41 g*",
        "var l~4",
        "var l~16",
        "S(k1)",
        "cluster"
    );
    for sn in &s.snapshots {
        let v = &sn.velocity;
        let cl = &sn.clustering;
        // c = v/v_T is undefined for disks at rest (T = 0).
        let defined = |x: String| if v.temperature > 0.0 { x } else { "-".into() };
        let var_at = |target: f64| {
            cl.density_variance
                .iter()
                .min_by(|a, b| (a.0 - target).abs().total_cmp(&(b.0 - target).abs()))
                .map_or("-".into(), |x| format!("{:.3}", x.1))
        };
        let _ = writeln!(
            o,
            "{:>5} {:>11.4e} {:>9.2} {:>11.4e} {:>17} {:>20} {:>20} {:>9} {:>9} {:>9} {:>8.4}",
            sn.index.map_or("t".into(), |k| k.to_string()),
            sn.t,
            sn.cpp,
            v.temperature,
            defined(format!("{:+.4} ± {:.4}", v.a2, v.a2_error)),
            defined(format!("{:.3e} [{:.3e}]", v.tail_c2.0, v.tail_c2.1)),
            v.step_interval
                .map_or("-".into(), |(a, b)| format!("{a:.3e} [{b:.3e}]")),
            var_at(4.0),
            var_at(16.0),
            cl.structure_factor
                .first()
                .map_or("-".into(), |x| format!("{:.3}", x.1)),
            cl.largest_cluster
        );
    }
    o
}

fn write_csv(dir: &Path, s: &Stats) -> Result<()> {
    granlog::output::make_dir(dir, "csv")?;
    let f = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:?}"));
    let mut files: Vec<(&str, String)> = Vec::new();
    let mut t = String::from("t,cpp,temperature,haff,ode,late_time\n");
    for p in &s.temperature {
        let _ = writeln!(
            t,
            "{:?},{:?},{:?},{},{},{}",
            p.t,
            p.cpp,
            p.temperature,
            f(p.haff),
            f(p.ode),
            f(p.late_time)
        );
    }
    files.push(("temperature.csv", t));
    let mut c = String::from("t_start,t_end,collisions,temperature_end,frequency,enskog,inelastic_fraction,loss_rate,pressure_ratio\n");
    for b in &s.collisions {
        let _ = writeln!(
            c,
            "{:?},{:?},{},{:?},{:?},{:?},{:?},{:?},{:?}",
            b.t_start,
            b.t_end,
            b.collisions,
            b.temperature_end,
            b.frequency,
            b.enskog,
            b.inelastic_fraction,
            b.loss_rate,
            b.pressure_ratio
        );
    }
    files.push(("collisions.csv", c));
    if let Some(imp) = &s.impact_speeds {
        let mut i = String::from("u,density,maxwell\n");
        for k in 0..imp.u.len() {
            let _ = writeln!(
                i,
                "{:?},{:?},{:?}",
                imp.u[k], imp.density[k], imp.maxwell[k]
            );
        }
        files.push(("impact_speeds.csv", i));
    }
    let mut sn = String::from("index,t,cpp,temperature,a2,a2_error,tail_c2,tail_c2_maxwell,tail_c3,tail_c3_maxwell,step_interval,step_interval_maxwell,largest_cluster\n");
    let mut dist = String::from("index,cpp,c,count,f,maxwell\n");
    let mut var = String::from("index,cpp,box_side,variance_ratio\n");
    let mut sk = String::from("index,cpp,k,s\n");
    for x in &s.snapshots {
        let v = &x.velocity;
        let _ = writeln!(
            sn,
            "{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{},{:?}",
            x.index.map_or(String::new(), |k| k.to_string()),
            x.t,
            x.cpp,
            v.temperature,
            v.a2,
            v.a2_error,
            v.tail_c2.0,
            v.tail_c2.1,
            v.tail_c3.0,
            v.tail_c3.1,
            f(v.step_interval.map(|p| p.0)),
            f(v.step_interval.map(|p| p.1)),
            x.clustering.largest_cluster
        );
        for b in &v.distribution {
            let _ = writeln!(
                dist,
                "{},{:?},{:?},{},{:?},{:?}",
                x.index.map_or(String::new(), |k| k.to_string()),
                x.cpp,
                b.c,
                b.count,
                b.f,
                b.maxwell
            );
        }
        for (l, r) in &x.clustering.density_variance {
            let _ = writeln!(
                var,
                "{},{:?},{:?},{:?}",
                x.index.map_or(String::new(), |k| k.to_string()),
                x.cpp,
                l,
                r
            );
        }
        for (k, v) in &x.clustering.structure_factor {
            let _ = writeln!(
                sk,
                "{},{:?},{:?},{:?}",
                x.index.map_or(String::new(), |k| k.to_string()),
                x.cpp,
                k,
                v
            );
        }
    }
    files.push(("snapshots.csv", sn));
    files.push(("velocity_distribution.csv", dist));
    files.push(("density_variance.csv", var));
    files.push(("structure_factor.csv", sk));
    for (name, text) in files {
        // Each table whole or not at all: a full disk leaves no half table.
        granlog::output::write_whole(&dir.join(name), true, text.as_bytes())?;
    }
    Ok(())
}
