//! `granlog run`: build the config from defaults, a file and flags; simulate; record.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use clap::{Args, ValueEnum};

use granlog::config::CollisionLevel;
use granlog::log::{read_log, refuse_same_file, Flow, Recorder};
use granlog::output::{partial_path, OnFailure, Output};
use granlog::physics::restitution::Law;
use granlog::run::observer::{ResumedFrom, RunEnd, StopReason};
use granlog::run::progress::{render_duration, Progress};
use granlog::run::{Control, Simulation};
use granlog::{Config, Error, Result};

use crate::Outcome;

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum LawName {
    Elastic,
    Constant,
    Step,
    Viscoelastic,
}

impl LawName {
    /// The name of `law`.
    fn of(law: Law) -> Self {
        match law {
            Law::Elastic => LawName::Elastic,
            Law::Constant { .. } => LawName::Constant,
            Law::Step { .. } => LawName::Step,
            Law::Viscoelastic { .. } => LawName::Viscoelastic,
        }
    }

    /// As `--law` takes it.
    fn label(self) -> &'static str {
        match self {
            LawName::Elastic => "elastic",
            LawName::Constant => "constant",
            LawName::Step => "step",
            LawName::Viscoelastic => "viscoelastic",
        }
    }
}

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct RunArgs {
    /// JSON config file (see --print-config); flags override its values.
    #[arg(long, value_name = "FILE", conflicts_with = "from")]
    config: Option<PathBuf>,
    /// Rerun the experiment recorded in this log: its config and seed (flags override).
    /// With the same granlog version the new log is byte-identical.
    #[arg(long, value_name = "LOG", conflicts_with = "resume")]
    from: Option<PathBuf>,
    /// Continue the run recorded in this log from its last snapshot, into --out (give a
    /// new stop condition, e.g. --until-cpp). Its collision stream followed by the new
    /// log's is the one an uninterrupted run records.
    #[arg(long, value_name = "LOG", conflicts_with = "config")]
    resume: Option<PathBuf>,
    /// Output log.
    #[arg(long, short, value_name = "FILE", default_value = "granlog.mcap")]
    out: PathBuf,
    /// Overwrite the output log if it exists.
    #[arg(long)]
    force: bool,
    /// Simulate without writing a log (for measuring).
    #[arg(long)]
    no_record: bool,
    /// Print the resulting config as JSON and exit.
    #[arg(long)]
    print_config: bool,
    /// Seed of the random initial state [default: 1].
    #[arg(long, value_parser = parse_whole)]
    seed: Option<u64>,
    /// Number of disks N [default: 10000].
    #[arg(long, value_parser = parse_whole)]
    n: Option<u64>,
    /// Packing fraction eta = pi sigma^2 N / (4 L^2) [default: 0.1].
    #[arg(long)]
    eta: Option<f64>,
    /// Initial temperature T0 [default: 1].
    #[arg(long)]
    t0: Option<f64>,
    /// Restitution law [default: step].
    #[arg(long, value_enum)]
    law: Option<LawName>,
    /// Coefficient of restitution: eps for constant, eps* for step [default: 0.6].
    #[arg(long)]
    eps: Option<f64>,
    /// Threshold impact speed g* of the step law [default: 0.1].
    #[arg(long)]
    g_star: Option<f64>,
    /// Material parameter beta of the viscoelastic law (no default: required by it).
    #[arg(long)]
    beta: Option<f64>,
    /// TC-model duration t_c for the constant law [default: none].
    #[arg(long)]
    tc: Option<f64>,
    /// Stop at this many collisions per particle, 2C/N [default: 200].
    #[arg(long)]
    until_cpp: Option<f64>,
    /// Stop at this simulated time [default: none].
    #[arg(long)]
    until_time: Option<f64>,
    /// Stop once the temperature falls below this [default: none].
    #[arg(long)]
    t_floor: Option<f64>,
    /// Stop after this many seconds of wall time [default: none].
    #[arg(long)]
    wall_limit: Option<f64>,
    /// Snapshot every this many collisions per particle, 2C/N [default: 50].
    #[arg(long)]
    snapshot_every_cpp: Option<f64>,
    /// What is recorded of each collision: `full` (t, i, j, g), `compact` (i, j; t and g
    /// rebuilt by replaying the log, about a third of the size) or `off` (energy samples
    /// and snapshots only) [default: full].
    #[arg(long, value_name = "full|compact|off", value_parser = parse_level)]
    record_collisions: Option<CollisionLevel>,
    /// Spacing of the linear energy-sample grid, or `none` [default: 10].
    #[arg(long, value_name = "DT|none", value_parser = parse_spacing)]
    sample_dt: Option<Spacing>,
    /// Points per decade of the logarithmic energy-sample grid, or `none` [default: 20].
    #[arg(long, value_name = "K|none", value_parser = parse_spacing)]
    samples_per_decade: Option<Spacing>,
    /// First time of the logarithmic energy-sample grid [default: 0.01].
    #[arg(long, value_name = "T")]
    log_t_min: Option<f64>,
    /// No progress line.
    #[arg(long, short)]
    quiet: bool,
    /// Print the run's summary as one JSON object (for scripts and `granlog bench`).
    #[arg(long)]
    json: bool,
    /// Check the invariants every K collisions and at the end, by brute force: no two
    /// disks overlap, energy bookkeeping and momentum hold (to 1e-9). A failed check
    /// ends the run (log finalized, exit 1). The log is the same as without checks.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
    check_every: Option<u64>,
    /// Run the events on P threads: the box is cut into P strips, one thread each. The
    /// log is byte for byte the one a single thread records. Where the grid is too
    /// narrow for P strips of 36 cells, fewer (a single thread below N ≈ 4·10³ at η = 0.1).
    /// Default: two threads from N = 10⁶ on a machine with two cores or more that other
    /// programs leave free (measured there: 1.14–1.35 times one thread's speed), one
    /// below or when another program keeps a core busy (a note says so).
    #[arg(long, value_name = "P",
          value_parser = clap::value_parser!(u16).range(1..=255))]
    threads: Option<u16>,
}

/// A grid spacing given on the command line: a number, or `none` for no such grid.
#[derive(Clone, Copy, Debug)]
pub struct Spacing(Option<f64>);

/// A whole number of 0 or more, also written as 1e6 (clap's own message for "-5" or
/// "1.5" was "invalid digit found in string").
fn parse_whole(text: &str) -> std::result::Result<u64, String> {
    let text = text.trim();
    if let Ok(v) = text.parse::<u64>() {
        return Ok(v);
    }
    match text.parse::<f64>() {
        Ok(v) if v < 0.0 => Err("must be 0 or more".into()),
        Ok(v) if v.fract() != 0.0 => Err("must be a whole number".into()),
        // Exact as a float up to 2^53.
        Ok(v) if v <= 9_007_199_254_740_992.0 => Ok(v as u64),
        Ok(_) => Err("too large".into()),
        Err(_) => Err("not a number".into()),
    }
}

fn parse_spacing(text: &str) -> std::result::Result<Spacing, String> {
    if text.eq_ignore_ascii_case("none") || text.eq_ignore_ascii_case("null") {
        return Ok(Spacing(None));
    }
    text.parse::<f64>()
        .map(|x| Spacing(Some(x)))
        .map_err(|_| format!("'{text}' is neither a number nor none"))
}

fn law_from_args(args: &RunArgs, current: Law) -> Result<Law> {
    let name = args.law.unwrap_or(LawName::of(current));
    let refuse = |flag: &str, law: &str| {
        Err(Error::config(
            flag.trim_start_matches('-'),
            format!("{flag} does not apply to the {law} law"),
        ))
    };
    let law = match name {
        LawName::Elastic => {
            for (flag, v) in [
                ("--eps", args.eps),
                ("--g-star", args.g_star),
                ("--beta", args.beta),
                ("--tc", args.tc),
            ] {
                if v.is_some() {
                    return refuse(flag, "elastic");
                }
            }
            Law::Elastic
        }
        LawName::Constant => {
            if args.g_star.is_some() {
                return refuse("--g-star", "constant");
            }
            if args.beta.is_some() {
                return refuse("--beta", "constant");
            }
            let (eps0, tc0) = match current {
                Law::Constant { eps, tc } => (Some(eps), tc),
                _ => (None, None),
            };
            let eps = args.eps.or(eps0).ok_or_else(|| {
                Error::config(
                    "eps",
                    "--law constant needs --eps (the coefficient of restitution)",
                )
            })?;
            Law::Constant {
                eps,
                tc: args.tc.or(tc0),
            }
        }
        LawName::Step => {
            if args.beta.is_some() {
                return refuse("--beta", "step");
            }
            if args.tc.is_some() {
                return refuse("--tc", "step");
            }
            let (e0, g0) = match current {
                Law::Step { eps_star, g_star } => (eps_star, g_star),
                _ => match Law::PAPER {
                    Law::Step { eps_star, g_star } => (eps_star, g_star),
                    _ => unreachable!(),
                },
            };
            Law::Step {
                eps_star: args.eps.unwrap_or(e0),
                g_star: args.g_star.unwrap_or(g0),
            }
        }
        LawName::Viscoelastic => {
            for (flag, v) in [
                ("--eps", args.eps),
                ("--g-star", args.g_star),
                ("--tc", args.tc),
            ] {
                if v.is_some() {
                    return refuse(flag, "viscoelastic");
                }
            }
            let b0 = match current {
                Law::Viscoelastic { beta } => Some(beta),
                _ => None,
            };
            Law::Viscoelastic {
                beta: args
                    .beta
                    .or(b0)
                    .ok_or_else(|| Error::config("beta", "--law viscoelastic needs --beta"))?,
            }
        }
    };
    Ok(law)
}

/// The config and the program version (if it says) of a log's `/run` start message.
fn start_of_log(log: &std::path::Path) -> Result<(Config, Option<String>)> {
    let mut start = None;
    read_log(log, |msg| {
        if let Some(config) = granlog::analysis::replay::start_config(log, msg)? {
            let version = msg.run().ok().and_then(|v| {
                v.get("version")
                    .and_then(serde_json::Value::as_str)
                    .map(String::from)
            });
            start = Some((config, version));
            return Ok(Flow::Stop);
        }
        Ok(Flow::Continue)
    })?;
    start.ok_or_else(|| Error::bad_log(log, "no /run start message with a config"))
}

/// What `run --from LOG` says when LOG was recorded by another version: the same
/// config and seed give the same log only within one version.
fn other_version_note(log: &Path, version: Option<&str>) -> Option<String> {
    let ours = env!("CARGO_PKG_VERSION");
    // What changed the runs of a config, by the version it changed them from.
    let why = match version {
        Some("0.1.0") => {
            "which numbers the disks by x where 0.1.0 kept their placement order, so its run \
             of the same config is another realization of the experiment, with other records"
        }
        _ => "whose run of the same config can differ from it",
    };
    (version != Some(ours)).then(|| {
        format!(
            "granlog: note: {} was recorded by granlog {}; this is granlog {ours}, {why} (the \
             same config, seed and version give the same log)",
            log.display(),
            version.unwrap_or("of an unknown version")
        )
    })
}

/// A continuation is the recorded run's: `--resume` refuses a flag that changes what
/// the recorded run simulates (`recorded`, the log's config, against `asked`) — the
/// disks, the box, T0 (the theory's scale) or the law. Stops and recording may change.
fn refuse_other_physics(log: &Path, recorded: &Config, asked: &Config) -> Result<()> {
    let changed: Vec<(&str, String, String)> = [
        ("seed", recorded.seed.to_string(), asked.seed.to_string()),
        ("n", recorded.n.to_string(), asked.n.to_string()),
        ("eta", recorded.eta.to_string(), asked.eta.to_string()),
        ("t0", recorded.t0.to_string(), asked.t0.to_string()),
        (
            "law",
            recorded.restitution.describe(),
            asked.restitution.describe(),
        ),
    ]
    .into_iter()
    .filter(|(_, a, b)| a != b)
    .collect();
    match changed.first() {
        None => Ok(()),
        Some((key, was, now)) => Err(resume_refusal(log, key, was, now)),
    }
}

/// The refusal of a `--resume` flag that would change the recorded run's `key` from
/// `was` to `now`.
fn resume_refusal(log: &Path, key: &str, was: &str, now: &str) -> Error {
    Error::config(
        key,
        format!(
            "--resume continues the run recorded in {}, whose {key} is {was}: it cannot \
             become {now} (a continuation simulates what the recorded run did; --from {} \
             reruns that experiment from t = 0 with other values)",
            log.display(),
            log.display()
        ),
    )
}

/// The config: defaults (or a log's), then the file, then the flags; and the version
/// that recorded the log it was taken from, if it says.
fn build_config(args: &RunArgs) -> Result<(Config, Option<String>)> {
    let (mut c, version) = match (&args.config, args.from.as_ref().or(args.resume.as_ref())) {
        (_, Some(log)) => start_of_log(log)?,
        (Some(path), None) => (Config::from_file(path)?, None),
        (None, None) => (Config::default(), None),
    };
    let recorded = c.clone();
    if let Some(v) = args.seed {
        c.seed = v;
    }
    if let Some(v) = args.n {
        c.n = v;
    }
    if let Some(v) = args.eta {
        c.eta = v;
    }
    if let Some(v) = args.t0 {
        c.t0 = v;
    }
    let law = law_from_args(args, c.restitution);
    if let (Some(log), Err(_), Some(name)) = (&args.resume, &law, args.law) {
        // Another law the flags do not complete (`--law constant` without `--eps` on a
        // step-law log) is refused as another law, not asked to be completed.
        if name != LawName::of(recorded.restitution) {
            let now = format!("the {} law", name.label());
            return Err(resume_refusal(
                log,
                "law",
                &recorded.restitution.describe(),
                &now,
            ));
        }
    }
    c.restitution = law?;
    if let Some(log) = &args.resume {
        refuse_other_physics(log, &recorded, &c)?;
    }
    if args.resume.is_some()
        && (args.until_cpp.is_some() || args.until_time.is_some() || args.t_floor.is_some())
    {
        // A continuation's stop flags replace all the recorded ones of these kinds: the
        // one that stopped the recorded run would stop its continuation at once.
        c.stop.until_cpp = args.until_cpp;
        c.stop.until_time = args.until_time;
        c.stop.t_floor = args.t_floor;
    } else if args.until_cpp.is_some() || args.until_time.is_some() || args.t_floor.is_some() {
        // Explicit stop flags replace the file's or default stop conditions of their kind
        // and, if none of the kind is given, keep the others.
        c.stop.until_cpp =
            args.until_cpp
                .or(if args.until_time.is_some() || args.t_floor.is_some() {
                    None
                } else {
                    c.stop.until_cpp
                });
        if args.until_time.is_some() {
            c.stop.until_time = args.until_time;
        }
        if args.t_floor.is_some() {
            c.stop.t_floor = args.t_floor;
        }
    }
    if let Some(v) = args.wall_limit {
        c.stop.wall_limit_s = Some(v);
    }
    if let Some(v) = args.snapshot_every_cpp {
        c.record.snapshot_every_cpp = Some(v);
    }
    if let Some(v) = args.record_collisions {
        c.record.collisions = v;
    }
    if let Some(Spacing(v)) = args.sample_dt {
        c.record.sample_dt = v;
    }
    if let Some(Spacing(v)) = args.samples_per_decade {
        c.record.samples_per_decade = match v {
            None => None,
            Some(k) if k.fract() == 0.0 && (1.0..=1000.0).contains(&k) => Some(k as u32),
            Some(k) => {
                return Err(Error::config(
                    "record.samples_per_decade",
                    format!("must be a whole number in [1, 1000], got {k}"),
                ))
            }
        };
    }
    if let Some(v) = args.log_t_min {
        c.record.log_t_min = v;
    }
    c.validate()?;
    Ok((c, version))
}

/// Memory this machine has available, in bytes (Linux), if known.
fn memory_available() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// How many cores other programs keep busy (Linux: the busy share of all cores over a
/// short look at /proc/stat, this process idle meanwhile), if known.
fn cores_busy_elsewhere(cores: usize) -> Option<f64> {
    let read = || -> Option<(u64, u64)> {
        let stat = std::fs::read_to_string("/proc/stat").ok()?;
        let line = stat.lines().find(|l| l.starts_with("cpu "))?;
        let v: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .filter_map(|x| x.parse().ok())
            .collect();
        // user nice system idle iowait irq softirq steal (guest time is within user).
        let total: u64 = v.iter().take(8).sum();
        let idle = v.get(3)? + v.get(4).copied().unwrap_or(0);
        Some((total, idle))
    };
    let (t0, i0) = read()?;
    std::thread::sleep(std::time::Duration::from_millis(200));
    let (t1, i1) = read()?;
    let total = t1.checked_sub(t0).filter(|&d| d > 0)?;
    let idle = i1.saturating_sub(i0).min(total);
    Some((total - idle) as f64 / total as f64 * cores as f64)
}

pub fn run(args: RunArgs) -> Result<Outcome> {
    let (config, recorded_by) = build_config(&args)?;
    if args.print_config {
        crate::outln!("{}", config.to_json_pretty());
        return Ok(Outcome::Ok);
    }
    if !args.no_record && args.out.as_os_str() == "-" {
        return Err(Error::argument(
            "out",
            "the log is written to a file, not to standard output: give --out FILE (or \
             --no-record)",
        ));
    }
    if let (Some(input), false) = (args.from.as_ref().or(args.resume.as_ref()), args.no_record) {
        // Neither the log nor its partial file may be the one being read.
        refuse_same_file(input, &args.out, "the output log", "out")?;
        refuse_same_file(input, &partial_path(&args.out), "the output log", "out")?;
    }
    if let Some(available) = memory_available() {
        let needed = granlog::engine::memory_estimate(&config);
        if needed > available {
            return Err(Error::config(
                "n",
                format!(
                    "{} disks need about {:.1} GB of memory, this machine has {:.1} GB available",
                    config.n,
                    needed as f64 / 1e9,
                    available as f64 / 1e9
                ),
            ));
        }
    }
    // The output is made (and locked) before the set-up, which can take a while: an
    // existing, unwritable or busy output is refused at once.
    let output = match args.no_record {
        true => None,
        false => Some(Output::create(&args.out, args.force, OnFailure::Keep)?),
    };
    if !args.quiet {
        for w in config.warnings() {
            crate::say(&format!("granlog: warning: {w}"));
        }
        if let Some(log) = &args.from {
            if let Some(note) = other_version_note(log, recorded_by.as_deref()) {
                crate::say(&note);
            }
        }
    }
    let control = Control {
        check_every: args.check_every,
        ..Control::default()
    };
    install_signal_handlers(
        &control,
        output.as_ref().map(|o| o.writing_to().to_path_buf()),
    );
    let setup = SetupWatch::start(&control, output.as_ref().map(|o| o.writing_to()));
    let started = Instant::now();
    let sim = match &args.resume {
        None => Simulation::new(&config)?,
        Some(log) => {
            let point = granlog::analysis::replay::resume_point(log)?;
            let (snap, dissipated) = (point.snapshot, point.dissipated);
            // Records past the snapshot (a killed or recovered run's) are simulated again.
            let overlap = if point.records_end > snap.collisions {
                format!(
                    "; its records of run indices {}..{} come after that snapshot and are \
                     simulated again: its records up to the snapshot's, followed by the new \
                     log's, are the uninterrupted run",
                    snap.collisions, point.records_end
                )
            } else {
                String::new()
            };
            if !point.finalized {
                // A killed run's log is the usual thing to resume; say which point of it.
                let why = point.damage.map_or(String::new(), |d| format!(" ({d})"));
                crate::say(&format!(
                    "granlog: warning: {} is not finalized{why}: resuming from its last \
                     readable snapshot, t = {} after {} collisions{overlap}",
                    log.display(),
                    snap.time,
                    snap.collisions
                ));
            } else if !overlap.is_empty() {
                crate::say(&format!(
                    "granlog: warning: {} ends after its last snapshot (t = {}, after {} \
                     collisions), from which this run continues{overlap}",
                    log.display(),
                    snap.time,
                    snap.collisions
                ));
            }
            let cpp = 2.0 * snap.collisions as f64 / config.n as f64;
            let temperature = snap.temperature(config.mass);
            let met = match (
                config.stop.until_cpp,
                config.stop.until_time,
                config.stop.t_floor,
            ) {
                (Some(x), _, _) if x <= cpp => Some(format!("until_cpp = {x}")),
                (_, Some(t), _) if t <= snap.time => Some(format!("until_time = {t}")),
                (_, _, Some(f)) if temperature < f => Some(format!(
                    "t_floor = {f} (its temperature is {temperature:.6e})"
                )),
                _ => None,
            };
            if let Some(met) = met {
                return Err(Error::config(
                    "stop",
                    format!(
                        "the log's last snapshot is already at t = {}, {cpp} collisions per \
                         particle, at or past the stop {met}: give another stop (e.g. \
                         --until-cpp {}; with --resume the stop flags given replace all the \
                         recorded ones)",
                        snap.time,
                        2.0 * cpp.max(1.0)
                    ),
                ));
            }
            let from = ResumedFrom {
                log: log.display().to_string(),
                snapshot: snap.index,
                time: snap.time,
                collisions: snap.collisions,
                dissipated: Some(dissipated),
                state_digest: Some(format!("{:016x}", snap.state_digest())),
            };
            Simulation::resume(&config, from, snap.disks(), dissipated)?
        }
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // The default counts the cores other programs leave free: on a machine with a core
    // kept busy, two threads run slower than one (measured ×0.6 beside a compiler).
    let asked = match args.threads {
        Some(p) => usize::from(p),
        None => {
            use granlog::engine::parallel::{default_threads, default_threads_beside};
            let p = default_threads(config.n, cores);
            let busy = (p > 1).then(|| cores_busy_elsewhere(cores)).flatten();
            match busy.map(|b| (b, default_threads_beside(config.n, cores, b))) {
                Some((b, fewer)) if fewer < p => {
                    crate::say(&format!(
                        "granlog: note: other programs keep {b:.1} of the {cores} cores busy: \
                         running on {} (--threads P to choose; the log is the same)",
                        crate::plural(fewer as u64, "thread")
                    ));
                    fewer
                }
                _ => p,
            }
        }
    };
    let sim = sim.with_threads(asked);
    let threads = sim.threads();
    // Said only to a user who asked: the default asks for two where the grid has room.
    if args.threads.is_some() && threads < asked {
        crate::say(&format!(
            "granlog: warning: --threads {asked}: the grid ({} cells wide) holds {threads} \
             strip{} of at least {} cells; running on {threads} thread{}",
            sim.engine().columns(),
            if threads == 1 { "" } else { "s" },
            granlog::engine::parallel::strips::MIN_STRIP,
            if threads == 1 { "" } else { "s" },
        ));
    }
    if threads > cores {
        crate::say(&format!(
            "granlog: warning: {threads} threads on {cores} core{}: the threads wait for each \
             other's turn on a core, which is slower than one thread (the log is the same)",
            if cores == 1 { "" } else { "s" }
        ));
    }
    let sim = sim.plan();
    let first = sim.engine().counters().collisions;
    setup.finish();
    let setup_seconds = started.elapsed().as_secs_f64();
    let progress = Progress::new(
        !args.quiet && !args.json && std::io::stderr().is_terminal(),
        !args.quiet,
    );
    let end = match output {
        None => sim.run(&mut (progress, ()), &control)?,
        Some(output) => {
            let recorder = Recorder::new(output)?.with_warnings(config.warnings());
            sim.run(&mut (recorder, progress), &control)?
        }
    };
    let wall = started.elapsed().as_secs_f64();
    let log = (!args.no_record).then_some(args.out.as_path());
    let done = Done {
        config: &config,
        end: &end,
        threads,
        first,
        setup: setup_seconds,
        wall,
        log,
    };
    if args.json {
        crate::outln!("{}", done.json());
    } else {
        crate::out!("{}", done.render());
    }
    match end.stop_reason {
        StopReason::Interrupted => Ok(Outcome::Interrupted(
            if end.signal.as_deref() == Some("SIGTERM") {
                143
            } else {
                130
            },
        )),
        StopReason::CheckFailed => {
            let failure = end.checks.as_ref().and_then(|c| c.failure.clone());
            crate::say(&format!(
                "granlog: check failed: {}; the log holds everything up to there",
                failure.unwrap_or_default()
            ));
            Ok(Outcome::Failed)
        }
        StopReason::InelasticCollapse => Err(Error::Physics(format!(
            "inelastic collapse at t = {:.6e}: collisions pile up while time stands still; \
                 the log holds everything up to there; use the TC model (--tc) or a larger eps",
            end.t
        ))),
        _ => Ok(Outcome::Ok),
    }
}

/// Watches for SIGINT / SIGTERM during the set-up (the initial placement, the first
/// predictions, or replaying the log a run resumes), which can take half a minute for
/// millions of disks: nothing is recorded yet, so the process ends at once, and the
/// output's (empty) partial file is removed.
struct SetupWatch {
    in_setup: Arc<std::sync::Mutex<bool>>,
}

impl SetupWatch {
    fn start(control: &Control, partial: Option<&std::path::Path>) -> SetupWatch {
        let in_setup = Arc::new(std::sync::Mutex::new(true));
        let (flag, watching) = (Arc::clone(&control.interrupt), Arc::clone(&in_setup));
        let partial = partial.map(std::path::Path::to_path_buf);
        std::thread::spawn(move || loop {
            std::thread::sleep(std::time::Duration::from_millis(20));
            let still = watching.lock().unwrap_or_else(|p| p.into_inner());
            if !*still {
                return;
            }
            let signal = flag.load(std::sync::atomic::Ordering::Relaxed);
            if signal != 0 {
                if let Some(p) = &partial {
                    let _ = std::fs::remove_file(p);
                }
                crate::say("granlog: interrupted during the set-up; nothing was recorded");
                std::process::exit(128 + signal as i32);
            }
        });
        SetupWatch { in_setup }
    }

    /// The set-up is over: from here a signal ends the run with a finalized log.
    fn finish(self) {
        *self.in_setup.lock().unwrap_or_else(|p| p.into_inner()) = false;
    }
}

/// SIGINT and SIGTERM set the run's interrupt flag (it finishes its log at the next
/// poll). A second signal kills the run at once, with a line naming the unfinished log,
/// unless it comes within [`SECOND_SIGNAL_AFTER`] of the first: `timeout -s INT` (and a
/// shell's job control) deliver one signal to the process and again to its group, which
/// is one request, not two. If a handler cannot be installed the run still works; the
/// signal then acts as usual. (SIGXFSZ is caught by `main`, for every command.)
fn install_signal_handlers(control: &Control, log: Option<PathBuf>) {
    use signal_hook::consts::{SIGINT, SIGTERM};
    for sig in [SIGINT, SIGTERM] {
        let _ =
            signal_hook::flag::register_usize(sig, Arc::clone(&control.interrupt), sig as usize);
    }
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        return;
    };
    std::thread::spawn(move || {
        let mut first: Option<Instant> = None;
        for sig in signals.forever() {
            match first {
                None => first = Some(Instant::now()),
                Some(at) if at.elapsed() < SECOND_SIGNAL_AFTER => {}
                Some(_) => {
                    let left = log.as_ref().map_or(String::new(), |p| {
                        format!(
                            ": {} is left unfinished (`granlog recover {}` makes a finalized \
                             log of what it holds)",
                            p.display(),
                            p.display()
                        )
                    });
                    eprintln!("granlog: killed by a second signal{left}");
                    std::process::exit(128 + sig);
                }
            }
        }
    });
}

/// A second SIGINT or SIGTERM sooner than this after the first is taken for the same
/// request (see [`install_signal_handlers`]).
const SECOND_SIGNAL_AFTER: std::time::Duration = std::time::Duration::from_secs(1);

/// Peak resident memory of this process in bytes (Linux), if known.
fn peak_rss() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn render_bytes(b: u64) -> String {
    match b {
        0..=9_999 => format!("{b} B"),
        10_000..=9_999_999 => format!("{:.1} kB", b as f64 / 1e3),
        10_000_000..=9_999_999_999 => format!("{:.1} MB", b as f64 / 1e6),
        _ => format!("{:.2} GB", b as f64 / 1e9),
    }
}

/// What a run did, for its summary.
struct Done<'a> {
    config: &'a Config,
    end: &'a RunEnd,
    /// Threads the events ran on.
    threads: usize,
    /// Collisions before the run (a resumed run's predecessor's).
    first: u64,
    /// Seconds of set-up (placement and first predictions, or the resumed log's replay).
    setup: f64,
    /// Seconds in all.
    wall: f64,
    log: Option<&'a std::path::Path>,
}

impl Done<'_> {
    /// Collisions this run simulated (and, recorded, wrote).
    fn collisions(&self) -> u64 {
        self.end.collisions - self.first
    }

    fn log_bytes(&self) -> Option<u64> {
        self.log
            .and_then(|p| std::fs::metadata(p).ok())
            .map(|m| m.len())
    }

    /// The summary as JSON: counts, times (setup = placement and first predictions; run =
    /// the event loop with recording and finalizing), log size and peak memory.
    /// `collisions` are this run's; `collisions_total` the run's count since t = 0.
    fn json(&self) -> String {
        let (config, end) = (self.config, self.end);
        let run = (self.wall - self.setup).max(1e-9);
        let log_bytes = self.log_bytes();
        let rss = peak_rss();
        serde_json::json!({
            "n": config.n,
            "eta": config.eta,
            "law": config.restitution.name(),
            "recorded": self.log.is_some(),
            "threads": self.threads,
            "collisions": self.collisions(),
            "collisions_total": end.collisions,
            "events": end.events,
            "cell_crossings": end.cell_crossings,
            "invalidated": end.invalidated,
            "stop_reason": end.stop_reason,
            "t": end.t,
            "temperature": end.temperature,
            "setup_seconds": self.setup,
            "run_seconds": run,
            "collisions_per_second": self.collisions() as f64 / run,
            "events_per_second": end.events as f64 / run,
            "log_bytes": log_bytes,
            "bytes_per_collision": log_bytes.map(|b| b as f64 / self.collisions().max(1) as f64),
            "peak_rss_bytes": rss,
            "peak_rss_per_disk": rss.map(|b| b as f64 / config.n as f64),
        })
        .to_string()
    }

    fn render(&self) -> String {
        let (config, end) = (self.config, self.end);
        let n = config.n as f64;
        let cpp = |c: u64| 2.0 * c as f64 / n;
        let span = if self.first > 0 {
            format!(
                "2C/N {:.2} to {:.2}, resumed",
                cpp(self.first),
                cpp(end.collisions)
            )
        } else {
            format!("{:.2} collisions per particle, 2C/N", cpp(end.collisions))
        };
        let on = match self.threads {
            1 => String::new(),
            p => format!(" on {p} threads"),
        };
        let mut s = format!(
            "{} collisions ({span}), {} events in {}{on}: {:.3} M collisions/s\n",
            self.collisions(),
            end.events,
            render_duration(self.wall),
            self.collisions() as f64 / self.wall.max(1e-9) / 1e6,
        );
        s += &format!(
            "stopped: {} at t = {:.6}; final T = {:.6e}; energy dissipated {:.6e}\n",
            end.stop_reason, end.t, end.temperature, end.dissipated,
        );
        if let Some(path) = self.log {
            let size = self.log_bytes().unwrap_or(0);
            // Per collision only where there are collisions (a gas at rest has none).
            let per = match self.collisions() {
                0 => String::new(),
                c => format!(", {:.2} bytes per collision", size as f64 / c as f64),
            };
            s += &format!(
                "log {}: {}{per}, {}, {}\n",
                path.display(),
                render_bytes(size),
                crate::plural(end.snapshots, "snapshot"),
                crate::plural(end.samples, "energy sample"),
            );
        }
        if let Some(checks) = &end.checks {
            s += &format!(
                "checks: {} passed (every {} collisions and at the end): closest pair {:.12} diameters, \
                 energy error {:.2e}, momentum error {:.2e}\n",
                checks.passed,
                checks.every,
                checks.min_distance,
                checks.max_energy_error,
                checks.max_momentum_error
            );
        }
        if let Some(rss) = peak_rss() {
            s += &format!(
                "peak memory {} ({:.0} bytes per disk)\n",
                render_bytes(rss),
                rss as f64 / n
            );
        }
        s
    }
}

/// `--record-collisions`: one of the level names.
fn parse_level(s: &str) -> std::result::Result<CollisionLevel, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| format!("`{s}` is not a recording level: use full, compact or off"))
}
