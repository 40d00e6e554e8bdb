//! `granlog bench`: the performance benchmark. Every figure is the median of several runs,
//! each run a separate `granlog run --json` process (so peak memory is that run's own),
//! unrecorded and recorded runs interleaved so that their ratio is measured under the same
//! machine load. The event queue alone is measured in-process.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use clap::Args;

use granlog::engine::queue::{BinaryTournament, EventQueue, Queue};
use granlog::rng::Rng;
use granlog::{Error, Result};

use crate::Outcome;

#[derive(Args)]
pub struct BenchArgs {
    /// Only N = 10⁴ and 10⁵ at η = 0.1 (about a minute).
    #[arg(long)]
    quick: bool,
    /// Runs per case and recording mode; medians are reported.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Only these N (comma separated, e.g. 1e5,1e6); all cases of those sizes run.
    #[arg(long, value_delimiter = ',', value_parser = parse_count)]
    sizes: Option<Vec<u64>>,
    /// Directory for the recorded logs (deleted afterwards); default: the temp directory.
    #[arg(long, value_name = "DIR")]
    dir: Option<PathBuf>,
    /// Also write every run's raw summary here, as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Skip the event-queue benchmark.
    #[arg(long)]
    no_queue: bool,
    /// Another granlog binary (e.g. an earlier version) to measure alongside: its runs
    /// alternate with this one's, and the table gives each case's speed ratio, the median
    /// over pairs of runs made one after the other.
    #[arg(long, value_name = "GRANLOG")]
    baseline: Option<PathBuf>,
    /// Run this binary's cases on P threads (`granlog run --threads P`); the baseline's
    /// run on one. `--threads 2 --baseline <this binary>`
    /// measures two threads against one in interleaved pairs.
    #[arg(long, value_name = "P", default_value_t = 1,
          value_parser = clap::value_parser!(u16).range(1..=255))]
    threads: u16,
}

fn parse_count(s: &str) -> std::result::Result<u64, String> {
    let v: f64 = s.parse().map_err(|_| format!("not a number: {s}"))?;
    if !((2.0..=1e9).contains(&v) && v.fract() == 0.0) {
        return Err(format!("not a disk count: {s}"));
    }
    Ok(v as u64)
}

/// One benchmark case: the step law (the default config's) at N and η, run to `cpp`
/// collisions per particle from the random initial state.
struct Case {
    n: u64,
    eta: f64,
    cpp: f64,
}

const CASES: [Case; 5] = [
    Case {
        n: 10_000,
        eta: 0.1,
        cpp: 100.0,
    },
    Case {
        n: 100_000,
        eta: 0.1,
        cpp: 50.0,
    },
    Case {
        n: 100_000,
        eta: 0.3,
        cpp: 50.0,
    },
    Case {
        n: 1_000_000,
        eta: 0.1,
        cpp: 10.0,
    },
    Case {
        n: 3_000_000,
        eta: 0.1,
        cpp: 4.0,
    },
];

impl Case {
    /// The arguments of one run of this case on `threads` threads (`None`: no
    /// `--threads`, for a baseline that has none and so runs on one).
    fn args(&self, log: Option<&std::path::Path>, threads: Option<u16>) -> Vec<String> {
        let mut a: Vec<String> = [
            "run",
            "--json",
            "-q",
            "--n",
            &self.n.to_string(),
            "--eta",
            &self.eta.to_string(),
            "--until-cpp",
            &self.cpp.to_string(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        if let Some(p) = threads {
            a.extend(["--threads".into(), p.to_string()]);
        }
        match log {
            None => a.push("--no-record".into()),
            Some(p) => {
                a.extend(["--force".into(), "--out".into()]);
                a.push(p.display().to_string());
            }
        }
        a
    }

    fn label(&self) -> String {
        format!("N = {}, η = {}", pretty_count(self.n), self.eta)
    }
}

fn pretty_count(n: u64) -> String {
    let e = (n as f64).log10().floor() as i32;
    let m = n as f64 / 10f64.powi(e);
    if m == 1.0 {
        format!("10^{e}")
    } else {
        format!("{m}·10^{e}")
    }
}

/// What one `granlog run --json` reported.
#[derive(Clone, serde::Deserialize, serde::Serialize)]
struct RunReport {
    collisions: u64,
    events: u64,
    run_seconds: f64,
    collisions_per_second: f64,
    events_per_second: f64,
    bytes_per_collision: Option<f64>,
    peak_rss_per_disk: Option<f64>,
    /// Where the run ended (to tell whether a baseline ran the same physics).
    t: Option<f64>,
    temperature: Option<f64>,
}

/// Runs `case` with the binary `exe`, unrecorded or into `log`.
fn run_once(
    exe: &std::path::Path,
    case: &Case,
    log: Option<&std::path::Path>,
    threads: Option<u16>,
) -> Result<RunReport> {
    let args = case.args(log, threads);
    let command = || format!("{} {}", exe.display(), args.join(" "));
    let out = Command::new(exe)
        .args(&args)
        .output()
        .map_err(|error| Error::Io {
            path: exe.to_path_buf(),
            error,
        })?;
    if !out.status.success() {
        return Err(Error::Child {
            command: command(),
            message: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    serde_json::from_slice(&out.stdout).map_err(|e| Error::Child {
        command: command(),
        message: format!("no JSON summary on stdout: {e}"),
    })
}

/// The baseline binary to run: a file that exists, made absolute (so that `old-granlog`
/// means the file here, not a program on the PATH), or else the name as given (a program
/// on the PATH). Refused, before any run, if it is not a granlog binary (`--version` must
/// answer "granlog …").
fn resolve_baseline(given: &std::path::Path) -> Result<PathBuf> {
    let exe = std::fs::canonicalize(given).unwrap_or_else(|_| given.to_path_buf());
    let out = Command::new(&exe)
        .arg("--version")
        .output()
        .map_err(|error| Error::Io {
            path: given.to_path_buf(),
            error,
        })?;
    if out.status.success() && out.stdout.starts_with(b"granlog ") {
        Ok(exe)
    } else {
        Err(Error::config(
            "baseline",
            format!("{} is not a granlog binary", given.display()),
        ))
    }
}

/// Whether `exe run` takes `--threads` (binaries before the parallel engine do not).
fn knows_threads(exe: &std::path::Path) -> bool {
    Command::new(exe)
        .args(["run", "--help"])
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("--threads"))
}

/// A ratio over pairs of runs: its median, and its least and greatest value (on a
/// shared machine one pair can be far from another; the median of the ratios need not
/// be the ratio of the columns' medians).
#[derive(Debug, Clone, Copy)]
struct Spread {
    median: f64,
    min: f64,
    max: f64,
}

impl Spread {
    fn of(v: Vec<f64>) -> Self {
        let (min, max) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        Spread {
            median: median(v),
            min,
            max,
        }
    }

    /// `×1.234 (1.10–1.31)`: the median, then the range when the pairs differ.
    fn times(&self) -> String {
        if self.min == self.max {
            format!("×{:.3}", self.median)
        } else {
            format!("×{:.3} ({:.2}–{:.2})", self.median, self.min, self.max)
        }
    }

    /// `+6.0 % (−2.1 … +30.4)`, of a relative cost.
    fn percent(&self) -> String {
        let p = |x: f64| format!("{:+.1}", 100.0 * x).replace('-', "−");
        if self.min == self.max {
            format!("{} %", p(self.median))
        } else {
            format!("{} % ({} … {})", p(self.median), p(self.min), p(self.max))
        }
    }
}

/// The baseline's run time over ours, pair by pair: the speed-up.
fn speedup(base: &[RunReport], ours: &[RunReport]) -> Spread {
    Spread::of(
        base.iter()
            .zip(ours)
            .map(|(b, o)| b.run_seconds / o.run_seconds)
            .collect(),
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

/// Medians over the repeats of one case.
struct Row {
    label: String,
    unrec_cps: f64,
    rec_cps: f64,
    unrec_eps: f64,
    rec_eps: f64,
    cost: Spread,
    bytes: f64,
    rss_unrec: f64,
    rss_rec: f64,
    /// With a baseline: its medians (unrecorded, recorded M collisions/s) and the
    /// speed-ups (unrecorded, recorded), and whether it ran the same collisions.
    baseline: Option<Baseline>,
}

struct Baseline {
    unrec_cps: f64,
    rec_cps: f64,
    speedup_unrec: Spread,
    speedup_rec: Spread,
    same_run: bool,
}

/// The event queue alone, on the mix the engine makes: the earliest slot is popped and
/// rescheduled a mean time of 1 later (exponentially distributed), and about one pop in
/// four (a collision) also reschedules a random other slot (its partner). Returns
/// millions of operations (pops + reschedules) per second, median of `repeats`.
fn queue_bench<Q: Queue>(slots: usize, ops_target: u64, repeats: usize) -> f64 {
    let mut rates = Vec::new();
    for r in 0..repeats {
        let mut rng = Rng::from_seed(7 + r as u64);
        let mut q = Q::with_slots(slots);
        let exp = |rng: &mut Rng| -(1.0 - rng.uniform()).ln();
        for s in 0..slots {
            q.set(s, exp(&mut rng));
        }
        let mut ops = 0u64;
        let started = Instant::now();
        while ops < ops_target {
            let (s, t) = q.peek();
            q.set(s, t + exp(&mut rng));
            ops += 2;
            if rng.next_u64().is_multiple_of(4) {
                let p = (rng.next_u64() % slots as u64) as usize;
                q.set(p, t + exp(&mut rng));
                ops += 1;
            }
        }
        rates.push(ops as f64 / started.elapsed().as_secs_f64() / 1e6);
        std::hint::black_box(q.peek());
    }
    median(rates)
}

pub fn bench(mut args: BenchArgs) -> Result<Outcome> {
    if args.repeats == 0 {
        return Err(Error::config("repeats", "--repeats must be at least 1"));
    }
    let cases: Vec<&Case> = CASES
        .iter()
        .filter(|c| !args.quick || (c.n <= 100_000 && c.eta == 0.1))
        .filter(|c| args.sizes.as_ref().is_none_or(|s| s.contains(&c.n)))
        .collect();
    if cases.is_empty() {
        return Err(Error::config(
            "sizes",
            "no benchmark case has those sizes (they are 1e4, 1e5, 1e6, 3e6)",
        ));
    }
    if let Some(b) = &args.baseline {
        args.baseline = Some(resolve_baseline(b)?);
    }
    let dir = args
        .dir
        .clone()
        .unwrap_or_else(std::env::temp_dir)
        .join(format!("granlog-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|error| Error::Io {
        path: dir.clone(),
        error,
    })?;
    let log = dir.join("bench.mcap");
    let result = (|| {
        let exe = crate::this_exe()?;
        // The baseline runs on one thread: said so if it knows `--threads` (a binary
        // that picks its thread count by size would not), left out if it does not.
        let base_threads = match &args.baseline {
            Some(b) if knows_threads(b) => Some(1),
            _ => None,
        };
        let mut rows = Vec::new();
        let mut raw = Vec::new();
        for case in &cases {
            let (mut unrec, mut rec) = (Vec::new(), Vec::new());
            let (mut base_unrec, mut base_rec) = (Vec::new(), Vec::new());
            for r in 0..args.repeats {
                eprintln!(
                    "bench: {} to {} cpp, run {}/{}",
                    case.label(),
                    case.cpp,
                    r + 1,
                    args.repeats
                );
                // With a baseline, each of our runs follows the baseline's same run.
                if let Some(b) = &args.baseline {
                    base_unrec.push(run_once(b, case, None, base_threads)?);
                }
                unrec.push(run_once(&exe, case, None, Some(args.threads))?);
                if let Some(b) = &args.baseline {
                    base_rec.push(run_once(b, case, Some(&log), base_threads)?);
                }
                rec.push(run_once(&exe, case, Some(&log), Some(args.threads))?);
            }
            let m = |v: &[RunReport], f: fn(&RunReport) -> f64| median(v.iter().map(f).collect());
            let baseline = args.baseline.as_ref().map(|_| Baseline {
                unrec_cps: m(&base_unrec, |r| r.collisions_per_second),
                rec_cps: m(&base_rec, |r| r.collisions_per_second),
                speedup_unrec: speedup(&base_unrec, &unrec),
                speedup_rec: speedup(&base_rec, &rec),
                same_run: base_unrec.iter().zip(&unrec).all(|(b, o)| {
                    let end = |r: &RunReport| {
                        (
                            r.collisions,
                            r.t.map(f64::to_bits),
                            r.temperature.map(f64::to_bits),
                        )
                    };
                    end(b) == end(o)
                }),
            });
            rows.push(Row {
                label: case.label(),
                unrec_cps: m(&unrec, |r| r.collisions_per_second),
                rec_cps: m(&rec, |r| r.collisions_per_second),
                unrec_eps: m(&unrec, |r| r.events_per_second),
                rec_eps: m(&rec, |r| r.events_per_second),
                // Each recorded run against the unrecorded run just before it.
                cost: Spread::of(
                    unrec
                        .iter()
                        .zip(&rec)
                        .map(|(u, r)| r.run_seconds / u.run_seconds - 1.0)
                        .collect(),
                ),
                bytes: m(&rec, |r| r.bytes_per_collision.unwrap_or(f64::NAN)),
                rss_unrec: m(&unrec, |r| r.peak_rss_per_disk.unwrap_or(f64::NAN)),
                rss_rec: m(&rec, |r| r.peak_rss_per_disk.unwrap_or(f64::NAN)),
                baseline,
            });
            let mut entry = serde_json::json!({
                "n": case.n, "eta": case.eta, "cpp": case.cpp, "threads": args.threads,
                "unrecorded": unrec, "recorded": rec,
            });
            if args.baseline.is_some() {
                entry["baseline_unrecorded"] = serde_json::json!(base_unrec);
                entry["baseline_recorded"] = serde_json::json!(base_rec);
            }
            raw.push(entry);
        }
        Ok::<_, Error>((rows, raw))
    })();
    let _ = std::fs::remove_dir_all(&dir);
    let (rows, raw) = result?;

    crate::outln!(
        "granlog {} bench: step law (eps* = 0.6, g* = 0.1), T0 = 1, median of {}",
        env!("CARGO_PKG_VERSION"),
        crate::plural(args.repeats as u64, "run")
    );
    crate::outln!();
    crate::outln!(
        "| case | threads | M coll/s unrecorded | M coll/s recorded | recording cost | M events/s unrec / rec | bytes/collision | peak RSS B/disk unrec / rec |"
    );
    crate::outln!("|---|---|---|---|---|---|---|---|");
    for r in &rows {
        crate::outln!(
            "| {} | {} | {:.3} | {:.3} | {} | {:.2} / {:.2} | {:.2} | {:.0} / {:.0} |",
            r.label,
            args.threads,
            r.unrec_cps / 1e6,
            r.rec_cps / 1e6,
            r.cost.percent(),
            r.unrec_eps / 1e6,
            r.rec_eps / 1e6,
            r.bytes,
            r.rss_unrec,
            r.rss_rec
        );
    }
    if let Some(b) = &args.baseline {
        crate::outln!();
        crate::outln!(
            "Against the baseline {} on one thread (its runs alternating with these; speed-up = median over pairs of its run time / ours, and in brackets the least and the greatest pair's; the columns are medians of each binary's runs, so their ratio can differ from the pairs' median on a busy machine):",
            b.display()
        );
        crate::outln!();
        crate::outln!("| case | baseline unrec | this unrec | speed-up | baseline rec | this rec | speed-up |");
        crate::outln!("|---|---|---|---|---|---|---|");
        for r in &rows {
            let Some(b) = &r.baseline else { continue };
            crate::outln!(
                "| {}{} | {:.3} | {:.3} | {} | {:.3} | {:.3} | {} |",
                r.label,
                if b.same_run {
                    ""
                } else {
                    " (the baseline ended elsewhere)"
                },
                b.unrec_cps / 1e6,
                r.unrec_cps / 1e6,
                b.speedup_unrec.times(),
                b.rec_cps / 1e6,
                r.rec_cps / 1e6,
                b.speedup_rec.times()
            );
        }
    }
    crate::outln!();
    crate::outln!(
        "Each run (cost = recorded run time / unrecorded run time − 1, per pair: the median, and \
         in brackets the least and the greatest):"
    );
    for case in &cases {
        crate::outln!(
            "  granlog {}",
            case.args(None, Some(args.threads))
                .join(" ")
                .replace("run --json -q", "run -q")
        );
        crate::outln!(
            "  granlog {}",
            case.args(Some(std::path::Path::new("bench.mcap")), Some(args.threads))
                .join(" ")
                .replace("run --json -q", "run -q")
        );
    }
    let mut queue = Vec::new();
    if !args.no_queue {
        crate::outln!();
        crate::outln!(
            "Event queue alone, M operations/s (pop + reschedule, 1 in 4 also a partner):"
        );
        for slots in [100_000usize, 1_000_000, 3_000_000] {
            let ours = queue_bench::<EventQueue>(slots, 20_000_000, args.repeats);
            let binary = queue_bench::<BinaryTournament>(slots, 20_000_000, args.repeats);
            crate::outln!(
                "  {} slots: 8-ary line tree (used) {ours:.1}, binary tournament tree {binary:.1} (×{:.2})",
                pretty_count(slots as u64),
                ours / binary
            );
            queue.push(serde_json::json!({"slots": slots, "eight_ary": ours, "binary": binary}));
        }
    }
    if let Some(path) = &args.json {
        let doc =
            serde_json::json!({"version": env!("CARGO_PKG_VERSION"), "cases": raw, "queue": queue});
        std::fs::write(path, serde_json::to_string_pretty(&doc).unwrap()).map_err(|error| {
            Error::Io {
                path: path.clone(),
                error,
            }
        })?;
    }
    Ok(Outcome::Ok)
}

#[cfg(test)]
mod spread_tests {
    use super::Spread;

    #[test]
    fn a_ratio_shows_its_median_and_the_pairs_range() {
        let s = Spread::of(vec![1.30, 1.10, 1.45]);
        assert_eq!(s.median, 1.30);
        assert_eq!(s.times(), "×1.300 (1.10–1.45)");
        assert_eq!(Spread::of(vec![1.25]).times(), "×1.250");
        let cost = Spread::of(vec![0.06, -0.021, 0.304, 0.05]);
        assert_eq!(cost.percent(), "+5.5 % (−2.1 … +30.4)");
        assert_eq!(Spread::of(vec![0.044]).percent(), "+4.4 %");
    }
}
