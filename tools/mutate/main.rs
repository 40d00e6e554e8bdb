//! `granlog-mutate`: the integrity campaign. Makes small original logs (every restitution
//! law, N from 50 to 3000, a resumed and a recovered log), then holds a great many
//! mutants of them (every kind of `mutants.rs`, in turn) to the oracle: a log that
//! granlog calls complete and verified is the original or, recovered, a clean prefix of
//! it; a recovered log is complete, verifies and is a clean prefix; nothing panics; every
//! error is one line.
//!
//! The mutants run in worker processes (this program with `--worker`), each under an
//! address-space limit (`setrlimit(RLIMIT_AS)`, 2 GB by default): an allocation beyond it
//! aborts the worker, which the parent counts (with the mutant it was on) before it
//! starts another worker after that mutant; a mutant that takes longer than the time
//! limit is a hang (the worker is killed). Figures per kind at the end; a mutant that
//! breaks the oracle is kept in `DIR/failures/` with what was done to it.
//!
//!     cargo build --release --bin granlog-mutate
//!     target/release/granlog-mutate --mutants 100000 --jobs 2
//!     target/release/granlog-mutate --only 4711      # one mutant again, in detail

mod mutants;

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use clap::Parser;

use mutants::*;

#[derive(Parser)]
#[command(
    name = "granlog-mutate",
    about = "Mutants of granlog logs held to the integrity oracle"
)]
struct Args {
    /// Mutants in all (kinds in turn, originals in turn).
    #[arg(long, default_value_t = 100_000)]
    mutants: u64,
    /// Seed of every choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker processes at once.
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Working directory (originals, mutants, failures); a temporary one by default.
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Address-space limit of a worker, in bytes.
    #[arg(long, default_value_t = 2 << 30)]
    limit_as: u64,
    /// Seconds a mutant may take before it counts as a hang.
    #[arg(long, default_value_t = 120)]
    timeout: u64,
    /// Mutants a worker takes at a time.
    #[arg(long, default_value_t = 500)]
    block: u64,
    /// Disks of the original in snapshot pieces.
    #[arg(long, default_value_t = 3000)]
    big: u64,
    /// Collisions of the other originals, relative to the test's.
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Run only this mutant, here, and say everything about it (its file is kept).
    #[arg(long)]
    only: Option<u64>,
    /// Internal: be a worker over `--first`, `--count`.
    #[arg(long, hide = true)]
    worker: bool,
    #[arg(long, hide = true, default_value_t = 0)]
    first: u64,
    #[arg(long, hide = true, default_value_t = 0)]
    count: u64,
}

fn main() {
    let args = Args::parse();
    let dir = args.dir.clone().unwrap_or_else(|| {
        // In memory where there is /dev/shm: every mutant is written, read, recovered.
        let shm = Path::new("/dev/shm");
        let base = if shm.is_dir() {
            shm.to_path_buf()
        } else {
            std::env::temp_dir()
        };
        base.join(format!("granlog-mutate-{}", std::process::id()))
    });
    std::fs::create_dir_all(dir.join("failures")).expect("a working directory");
    if args.worker {
        limit_address_space(args.limit_as);
        worker(&args, &dir);
        return;
    }
    let started = Instant::now();
    let specs = specs(args.big, args.scale);
    for spec in &specs {
        let path = dir.join(format!("{}.mcap", spec.name));
        if args.dir.is_none() || !path.exists() {
            if let Err(e) = make_original(&dir, spec) {
                eprintln!("granlog-mutate: {e}");
                std::process::exit(2);
            }
        }
        let size = std::fs::metadata(&path).map_or(0, |m| m.len());
        eprintln!("original {:16} {:8} bytes", spec.name, size);
    }
    if let Some(id) = args.only {
        let o = load_originals(&dir);
        quiet_panics();
        let line = one(&o, &args, &dir, id, true);
        println!("{line}");
        return;
    }
    let figures = campaign(&args, &dir);
    figures.print(started.elapsed(), &args, &dir);
    if args.dir.is_none() && figures.broken == 0 {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[cfg(target_os = "linux")]
fn limit_address_space(bytes: u64) {
    let limit = libc::rlimit {
        rlim_cur: bytes as libc::rlim_t,
        rlim_max: bytes as libc::rlim_t,
    };
    // SAFETY: setrlimit reads the struct it is given, nothing else.
    let rc = unsafe { libc::setrlimit(libc::RLIMIT_AS, &limit) };
    if rc != 0 {
        eprintln!("granlog-mutate: setrlimit(RLIMIT_AS) failed");
        std::process::exit(2);
    }
}

#[cfg(not(target_os = "linux"))]
fn limit_address_space(_: u64) {}

fn load_originals(dir: &Path) -> Vec<Original> {
    specs(0, 1.0)
        .iter()
        .map(|s| Original::load(s.name, &dir.join(format!("{}.mcap", s.name))).expect("originals"))
        .collect()
}

/// Mutant `id`: its kind, its original, its seed.
fn plan(id: u64, originals: usize, seed: u64) -> (Kind, usize, u64) {
    let kinds = KINDS.len() as u64;
    let kind = KINDS[(id % kinds) as usize];
    let original = ((id / kinds) % originals as u64) as usize;
    (kind, original, mutant_seed(seed, id))
}

/// Runs mutant `id` in this process; one tab-separated line of what was found.
fn one(o: &[Original], args: &Args, dir: &Path, id: u64, verbose: bool) -> String {
    let (kind, k, seed) = plan(id, o.len(), args.seed);
    let original = &o[k];
    let t0 = Instant::now();
    let m = mutate(original, kind, &mut Rng::new(seed));
    let name = format!("m{}.mcap", std::process::id());
    let (mpath, rpath) = (dir.join(&name), dir.join(format!("r{name}")));
    std::fs::write(&mpath, &m.bytes).expect("writes the mutant");
    if verbose {
        eprintln!(
            "mutant {id}: {} of {}: {}",
            kind.name(),
            original.name,
            m.what
        );
    }
    let v = judge(&original.content, &mpath, &rpath);
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    if !v.holds() {
        let _ = std::fs::copy(&mpath, dir.join("failures").join(format!("{id}.mcap")));
    }
    if verbose {
        eprintln!("{v:#?}");
        eprintln!("kept as {}", mpath.display());
    } else {
        let _ = std::fs::remove_file(&mpath);
    }
    let clean = |s: &str| s.replace(['\t', '\n'], " ");
    format!(
        "E\t{id}\t{}\t{}\t{:?}\t{}\t{}\t{}\t{}\t{ms:.3}\t{}\t{}",
        kind.name(),
        original.name,
        v.reading,
        v.mismatch,
        match &v.complete_verified {
            None => "-",
            Some(Match::Equal) => "equal",
            Some(Match::Prefix) => "prefix",
            Some(Match::Wrong(_)) => "WRONG",
        },
        match &v.recovered {
            None => "none",
            Some(Recovered::AlreadyComplete) => "already",
            Some(Recovered::Prefix) => "prefix",
            Some(Recovered::Refused) => "refused",
        },
        u8::from(v.panic.is_some()),
        clean(&v.failures.join(" | ")),
        clean(&m.what),
    )
}

/// A worker: mutants `first .. first + count`, a `B id` line before each, its result
/// line after.
fn worker(args: &Args, dir: &Path) {
    let o = load_originals(dir);
    quiet_panics();
    let out = std::io::stdout();
    for id in args.first..args.first + args.count {
        {
            let mut w = out.lock();
            let _ = writeln!(w, "B\t{id}");
            let _ = w.flush();
        }
        let line = one(&o, args, dir, id, false);
        let mut w = out.lock();
        let _ = writeln!(w, "{line}");
        let _ = w.flush();
    }
}

/// Figures of one kind.
#[derive(Default, Clone)]
struct Row {
    mutants: u64,
    refused: u64,
    damaged: u64,
    complete: u64,
    mismatch: u64,
    equal: u64,
    prefix: u64,
    wrong: u64,
    rec_already: u64,
    rec_prefix: u64,
    rec_refused: u64,
    rec_wrong: u64,
    panics: u64,
    aborts: u64,
    hangs: u64,
    broken: u64,
}

struct Figures {
    rows: BTreeMap<String, Row>,
    slowest: (f64, String),
    broken: u64,
    failures: Vec<String>,
    crashes: Vec<String>,
    mutants: u64,
}

impl Figures {
    fn add(&mut self, line: &str) {
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() < 12 {
            return;
        }
        let r = self.rows.entry(f[2].to_string()).or_default();
        r.mutants += 1;
        self.mutants += 1;
        match f[4] {
            "Refused" => r.refused += 1,
            "Damaged" => r.damaged += 1,
            _ => r.complete += 1,
        }
        if f[5] == "true" {
            r.mismatch += 1;
        }
        match f[6] {
            "equal" => r.equal += 1,
            "prefix" => r.prefix += 1,
            "WRONG" => r.wrong += 1,
            _ => {}
        }
        match f[7] {
            "already" => r.rec_already += 1,
            "prefix" => r.rec_prefix += 1,
            "refused" => r.rec_refused += 1,
            _ => {}
        }
        if f[10].contains("recovered log:") {
            r.rec_wrong += 1;
        }
        if f[8] == "1" {
            r.panics += 1;
        }
        if !f[10].is_empty() {
            r.broken += 1;
            self.broken += 1;
            if self.failures.len() < 200 {
                self.failures.push(format!(
                    "mutant {} ({}, {}): {}: {}",
                    f[1], f[2], f[3], f[11], f[10]
                ));
            }
        }
        let ms: f64 = f[9].parse().unwrap_or(0.0);
        if ms > self.slowest.0 {
            self.slowest = (
                ms,
                format!("mutant {} ({} of {}): {}", f[1], f[2], f[3], f[11]),
            );
        }
    }

    fn print(&self, elapsed: Duration, args: &Args, dir: &Path) {
        println!(
            "granlog-mutate: {} mutants (seed {}), {} jobs, {:.1} min",
            self.mutants,
            args.seed,
            args.jobs,
            elapsed.as_secs_f64() / 60.0
        );
        println!(
            "{:16} {:>7} {:>7} {:>7} {:>7} {:>8} | {:>6} {:>6} {:>5} | {:>7} {:>7} {:>7} {:>5} | {:>5} {:>5} {:>5}",
            "kind", "mutants", "refused", "damaged", "complete", "mismatch", "equal", "prefix", "WRONG",
            "r:already", "r:prefix", "r:refused", "r:WRONG", "panic", "abort", "hang"
        );
        let mut total = Row::default();
        for (kind, r) in &self.rows {
            print_row(kind, r);
            total.mutants += r.mutants;
            total.refused += r.refused;
            total.damaged += r.damaged;
            total.complete += r.complete;
            total.mismatch += r.mismatch;
            total.equal += r.equal;
            total.prefix += r.prefix;
            total.wrong += r.wrong;
            total.rec_already += r.rec_already;
            total.rec_prefix += r.rec_prefix;
            total.rec_refused += r.rec_refused;
            total.rec_wrong += r.rec_wrong;
            total.panics += r.panics;
            total.aborts += r.aborts;
            total.hangs += r.hangs;
        }
        print_row("all", &total);
        println!(
            "complete = finalized with its end message; mismatch = replay --verify found one (complete or not); \
             equal/prefix/WRONG: the complete and verified mutants; r: what recover did"
        );
        println!("slowest: {:.1} ms, {}", self.slowest.0, self.slowest.1);
        for c in &self.crashes {
            println!("worker died: {c}");
        }
        if self.broken == 0 {
            println!("the oracle held for every mutant");
        } else {
            println!(
                "{} mutants break the oracle (kept in {}):",
                self.broken,
                dir.join("failures").display()
            );
            for f in &self.failures {
                println!("  {f}");
            }
        }
    }
}

fn print_row(kind: &str, r: &Row) {
    println!(
        "{:16} {:>7} {:>7} {:>7} {:>7} {:>8} | {:>6} {:>6} {:>5} | {:>7} {:>7} {:>7} {:>5} | {:>5} {:>5} {:>5}",
        kind,
        r.mutants,
        r.refused,
        r.damaged,
        r.complete,
        r.mismatch,
        r.equal,
        r.prefix,
        r.wrong,
        r.rec_already,
        r.rec_prefix,
        r.rec_refused,
        r.rec_wrong,
        r.panics,
        r.aborts,
        r.hangs
    );
}

/// A worker process and where it stands.
struct Worker {
    child: Child,
    /// The block's end (exclusive).
    end: u64,
    /// The mutant it is on, and since when.
    on: Option<(u64, Instant)>,
    /// The last mutant it finished.
    done: Option<u64>,
    first: u64,
}

enum Event {
    Line(usize, String),
    Closed(usize),
}

fn campaign(args: &Args, dir: &Path) -> Figures {
    let mut figures = Figures {
        rows: BTreeMap::new(),
        slowest: (0.0, String::new()),
        broken: 0,
        failures: Vec::new(),
        crashes: Vec::new(),
        mutants: 0,
    };
    let exe = std::env::current_exe().expect("its own path");
    let (tx, rx) = mpsc::channel::<Event>();
    let mut next = 0u64;
    let mut workers: BTreeMap<usize, Worker> = BTreeMap::new();
    let mut serial = 0usize;
    let mut spawn = |first: u64, end: u64, workers: &mut BTreeMap<usize, Worker>| {
        let mut child = Command::new(&exe)
            .args(["--worker", "--dir"])
            .arg(dir)
            .args([
                "--first",
                &first.to_string(),
                "--count",
                &(end - first).to_string(),
            ])
            .args([
                "--seed",
                &args.seed.to_string(),
                "--limit-as",
                &args.limit_as.to_string(),
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("a worker");
        let out = child.stdout.take().expect("piped");
        let id = serial;
        serial += 1;
        let tx = tx.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                match line {
                    Ok(l) => {
                        if tx.send(Event::Line(id, l)).is_err() {
                            return;
                        }
                    }
                    Err(_) => break,
                }
            }
            let _ = tx.send(Event::Closed(id));
        });
        workers.insert(
            id,
            Worker {
                child,
                end,
                on: None,
                done: None,
                first,
            },
        );
    };
    let last_report = Instant::now();
    let mut reported = 0u64;
    loop {
        while workers.len() < args.jobs && next < args.mutants {
            let end = (next + args.block).min(args.mutants);
            spawn(next, end, &mut workers);
            next = end;
        }
        if workers.is_empty() {
            break;
        }
        match rx.recv_timeout(Duration::from_secs(1)) {
            Ok(Event::Line(id, line)) => {
                let Some(w) = workers.get_mut(&id) else {
                    continue;
                };
                if let Some(rest) = line.strip_prefix("B\t") {
                    w.on = rest.parse().ok().map(|m| (m, Instant::now()));
                } else if line.starts_with("E\t") {
                    w.done = line.split('\t').nth(1).and_then(|m| m.parse().ok());
                    w.on = None;
                    figures.add(&line);
                }
            }
            Ok(Event::Closed(id)) => {
                let Some(mut w) = workers.remove(&id) else {
                    continue;
                };
                let status = w.child.wait().expect("a worker's status");
                if let Some((m, _)) = w.on {
                    // Died on mutant m: an abort (allocation beyond the limit) or worse.
                    let (kind, k, _) = plan(m, specs(0, 1.0).len(), args.seed);
                    let r = figures.rows.entry(kind.name().to_string()).or_default();
                    r.mutants += 1;
                    figures.mutants += 1;
                    r.aborts += 1;
                    r.broken += 1;
                    figures.broken += 1;
                    let what = format!(
                        "mutant {m} ({} of original {k}): the worker died: {status}",
                        kind.name()
                    );
                    figures.failures.push(what.clone());
                    figures.crashes.push(what);
                    if m + 1 < w.end {
                        spawn(m + 1, w.end, &mut workers);
                    }
                } else if !status.success() {
                    let from = w.done.map_or(w.first, |d| d + 1);
                    figures
                        .crashes
                        .push(format!("a worker at {from}: {status}"));
                    if from < w.end {
                        spawn(from, w.end, &mut workers);
                    }
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        // Hangs: a mutant past the time limit.
        let hung: Vec<usize> = workers
            .iter()
            .filter(|(_, w)| {
                w.on.is_some_and(|(_, t)| t.elapsed() > Duration::from_secs(args.timeout))
            })
            .map(|(&id, _)| id)
            .collect();
        for id in hung {
            let mut w = workers.remove(&id).expect("listed");
            let (m, _) = w.on.expect("on a mutant");
            let _ = w.child.kill();
            let _ = w.child.wait();
            let (kind, ..) = plan(m, specs(0, 1.0).len(), args.seed);
            let r = figures.rows.entry(kind.name().to_string()).or_default();
            r.mutants += 1;
            r.hangs += 1;
            r.broken += 1;
            figures.mutants += 1;
            figures.broken += 1;
            figures
                .failures
                .push(format!("mutant {m} ({}): a hang", kind.name()));
            if m + 1 < w.end {
                spawn(m + 1, w.end, &mut workers);
            }
        }
        if figures.mutants >= reported + 5000 {
            reported = figures.mutants;
            eprintln!(
                "{} mutants, {:.1} min, {} break the oracle",
                figures.mutants,
                last_report.elapsed().as_secs_f64() / 60.0,
                figures.broken
            );
        }
    }
    figures
}
