//! `granlog sweep`: plan a sweep into a directory, run its runs (locally, one by index,
//! or as a Slurm job array), say where each run is, and give the ensemble statistics.
//! Every run is this binary's own `granlog run --config CONFIG --out LOG`, started as a
//! child process, so its log is the one the same command typed by hand writes.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::{Args, Subcommand};

use granlog::output::write_whole;
use granlog::run::progress::render_duration;
use granlog::sweep::ensemble::ensemble;
use granlog::sweep::status::{run_status, sweep_status, RunStatus, State};
use granlog::sweep::{SweepDir, SweepFile};
use granlog::{Error, Result};

use crate::{out, say, Outcome};

#[derive(Args)]
pub struct SweepArgs {
    #[command(subcommand)]
    command: SweepCommand,
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Expand a sweep file into DIR: the manifest (one run per line), every run's config,
    /// the sweep file; every point validated first.
    Plan {
        /// The sweep file (JSON: base, vary, replicas, seed; docs/sweeps.md).
        sweep: PathBuf,
        /// The sweep directory.
        #[arg(long, short)]
        out: PathBuf,
    },
    /// Run the runs not yet complete (failed and missing ones), K at a time, or one by
    /// its index (what a Slurm array task calls).
    Run {
        /// The sweep directory.
        dir: PathBuf,
        /// Runs at once [default: the cores].
        #[arg(long, short)]
        jobs: Option<usize>,
        /// Only the run with this index.
        #[arg(long)]
        index: Option<usize>,
        /// Also rerun stale runs (a log of another config is overwritten).
        #[arg(long)]
        force: bool,
        /// No progress line.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Where each run is, from its files: complete, running, failed, stale, missing.
    /// Exit 0 when every run is complete, 1 otherwise.
    Status {
        /// The sweep directory.
        dir: PathBuf,
        /// List every run, not only those not complete.
        #[arg(long)]
        all: bool,
        /// As JSON: every run, and the totals.
        #[arg(long)]
        json: bool,
    },
    /// Write an sbatch job-array script for the runs not complete (and not running);
    /// with --submit, submit it and print the job id.
    Slurm {
        /// The sweep directory.
        dir: PathBuf,
        /// Time limit of each task (sbatch --time) [default: the sweep file's, else none].
        #[arg(long)]
        time: Option<String>,
        /// Memory of each task (sbatch --mem) [default: the sweep file's, else none].
        #[arg(long)]
        mem: Option<String>,
        /// Partition (sbatch --partition) [default: the sweep file's, else the cluster's].
        #[arg(long)]
        partition: Option<String>,
        /// At most this many tasks at once (--array=…%K) [default: the sweep file's, else no limit].
        #[arg(long)]
        max_running: Option<u32>,
        /// Submit the script with sbatch and print the job id.
        #[arg(long)]
        submit: bool,
    },
    /// Pictures of the sweep: T(t) of every point with its error band, a2 and the
    /// largest cluster against the varied parameter (PNG and SVG).
    Render {
        /// The sweep directory.
        dir: PathBuf,
        /// Where the pictures go [default: DIR/ensemble].
        #[arg(long, short)]
        out: Option<PathBuf>,
    },
    /// Statistics over the replicas of each point: T(t) and the snapshot measures (a2,
    /// clusters) as mean ± standard error, written as tidy CSV and JSON.
    Stats {
        /// The sweep directory.
        dir: PathBuf,
        /// Where the tables go [default: DIR/ensemble].
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Print the whole result as JSON instead of a summary.
        #[arg(long)]
        json: bool,
    },
}

pub fn sweep(args: SweepArgs) -> Result<Outcome> {
    match args.command {
        SweepCommand::Plan { sweep, out } => plan(&sweep, &out),
        SweepCommand::Run {
            dir,
            jobs,
            index,
            force,
            quiet,
        } => {
            let sweep = SweepDir::open(&dir)?;
            match index {
                Some(i) => run_one(&sweep, i, force),
                None => run_all(&sweep, jobs, force, quiet),
            }
        }
        SweepCommand::Status { dir, all, json } => status(&dir, all, json),
        SweepCommand::Slurm {
            dir,
            time,
            mem,
            partition,
            max_running,
            submit,
        } => slurm(&dir, time, mem, partition, max_running, submit),
        SweepCommand::Stats { dir, out, json } => stats(&dir, out, json),
        SweepCommand::Render { dir, out } => render(&dir, out),
    }
}

fn plan(file: &Path, dir: &Path) -> Result<Outcome> {
    let sweep = SweepFile::from_file(file)?;
    let plan = sweep.plan(&file.display().to_string())?;
    let points = plan.runs.iter().map(|r| r.point).max().map_or(0, |p| p + 1);
    SweepDir::write(&plan, dir)?;
    out::write(&format!(
        "planned {} ({} × {}) in {}\nrun them: granlog sweep run {}   (or: granlog sweep slurm {} --submit)\n",
        crate::plural(plan.runs.len() as u64, "run"),
        crate::plural(points as u64, "point"),
        crate::plural(sweep.replicas, "replica"),
        dir.display(),
        dir.display(),
        dir.display()
    ));
    Ok(Outcome::Ok)
}

/// The `granlog run` of one planned run.
fn run_command(exe: &Path, sweep: &SweepDir, index: usize) -> Result<Command> {
    let run = sweep.run(index)?;
    let mut c = Command::new(exe);
    c.arg("run")
        .arg("--config")
        .arg(sweep.config_path(run))
        .arg("--out")
        .arg(sweep.log_path(run))
        .arg("--force")
        .arg("--quiet");
    Ok(c)
}

/// One run, by index: skipped when complete, refused when running or stale (unless
/// `force`), else `granlog run` as a child; exit 0 when its log is then complete (a run
/// the physics ended exits 2 with a complete log), 130/143 when it was interrupted.
fn run_one(sweep: &SweepDir, index: usize, force: bool) -> Result<Outcome> {
    let run = sweep.run(index)?;
    let config = sweep.config(run)?;
    let st = run_status(sweep, run, &config);
    match st.state {
        State::Complete => {
            say(&format!(
                "sweep: run {index} ({}) is complete: skipped",
                run.name
            ));
            return Ok(Outcome::Ok);
        }
        State::Running => {
            return Err(Error::argument(
                "index",
                format!(
                    "run {index} ({}) is running already ({})",
                    run.name, st.detail
                ),
            ))
        }
        State::Stale if !force => {
            return Err(Error::argument(
                "index",
                format!(
                    "run {index} ({}): {}; pass --force to overwrite it",
                    run.name, st.detail
                ),
            ))
        }
        _ => {}
    }
    let exe = crate::this_exe()?;
    let status = run_command(&exe, sweep, index)?
        .status()
        .map_err(|error| Error::Io {
            path: exe.clone(),
            error,
        })?;
    // What the run's log says decides, not its exit code: a run the physics ended
    // (inelastic collapse) exits 2 with a complete log.
    let after = run_status(sweep, run, &config);
    match status.code() {
        _ if after.state == State::Complete => Ok(Outcome::Ok),
        Some(c) if c == 130 || c == 143 => Ok(Outcome::Interrupted(c as u8)),
        _ => Err(Error::Child {
            command: format!("granlog run --config {}", sweep.config_path(run).display()),
            message: format!(
                "run {index} ({}) failed ({status}): {}",
                run.name, after.detail
            ),
        }),
    }
}

/// Every run to do, `jobs` at a time, with a progress line on a terminal.
fn run_all(sweep: &SweepDir, jobs: Option<usize>, force: bool, quiet: bool) -> Result<Outcome> {
    use std::io::IsTerminal;
    use std::os::unix::process::CommandExt;
    if jobs == Some(0) {
        return Err(Error::argument("jobs", "must be at least 1"));
    }
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let statuses = sweep_status(sweep)?;
    let complete_before = statuses
        .iter()
        .filter(|s| s.state == State::Complete)
        .count();
    let stale: Vec<&RunStatus> = statuses
        .iter()
        .filter(|s| s.state == State::Stale)
        .collect();
    let running = statuses
        .iter()
        .filter(|s| s.state == State::Running)
        .count();
    let mut todo: VecDeque<usize> = statuses
        .iter()
        .filter(|s| s.state.to_run() || (force && s.state == State::Stale))
        .map(|s| s.index)
        .collect();
    let total = sweep.runs.len();
    let stale_note =
        || {
            if !stale.is_empty() && !force {
                say(&format!(
                "sweep: {} {}, logs of another config (first: run {} {}); --force overwrites them",
                crate::plural(stale.len() as u64, "stale run"),
                if stale.len() == 1 { "left as it is" } else { "left as they are" },
                stale[0].index,
                stale[0].name
            ));
            }
        };
    if todo.is_empty() {
        say(&format!(
            "sweep {}: {complete_before} of {total} runs complete, {running} running elsewhere: nothing to run",
            sweep.dir.display()
        ));
        stale_note();
        return Ok(if stale.is_empty() || force {
            Outcome::Ok
        } else {
            Outcome::Failed
        });
    }
    // A signal to this process is passed on to the runs (each in a process group of its
    // own, so that a terminal's Ctrl-C reaches them once, through us): they end cleanly,
    // their logs finalized as interrupted; no new run starts.
    let signal = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let _ = signal_hook::flag::register_usize(sig, Arc::clone(&signal), sig as usize);
    }
    let progress = !quiet && std::io::stderr().is_terminal();
    let exe = crate::this_exe()?;
    let to_do = todo.len();
    let started = Instant::now();
    // Each child is waited for on a thread of its own, which reports its end here: a
    // free slot is filled at once, not at the next poll.
    let (ended_tx, ended) = std::sync::mpsc::channel::<(usize, Duration)>();
    let mut children: std::collections::BTreeMap<usize, u32> = Default::default();
    let (mut done, mut failed) = (0usize, Vec::new());
    let mut busy = Duration::ZERO;
    let mut forwarded = 0usize;
    let mut last_line = Instant::now() - Duration::from_secs(10);
    loop {
        let sig = signal.load(Ordering::Relaxed);
        if sig != 0 && forwarded != sig {
            forwarded = sig;
            for &pid in children.values() {
                // SAFETY: kill(2) on the pid of a child we started and have not reaped.
                unsafe {
                    libc::kill(pid as libc::pid_t, sig as libc::c_int);
                }
            }
        }
        while children.len() < jobs && sig == 0 {
            let Some(i) = todo.pop_front() else { break };
            let mut child: Child = run_command(&exe, sweep, i)?
                .stdout(Stdio::null())
                .process_group(0)
                .spawn()
                .map_err(|error| Error::Io {
                    path: exe.clone(),
                    error,
                })?;
            children.insert(i, child.id());
            let tx = ended_tx.clone();
            let at = Instant::now();
            std::thread::spawn(move || {
                let _ = child.wait();
                let _ = tx.send((i, at.elapsed()));
            });
        }
        if progress && (last_line.elapsed() >= Duration::from_millis(500) || children.is_empty()) {
            last_line = Instant::now();
            let finished = done + failed.len();
            let left = to_do - finished;
            let eta = if finished > 0 {
                render_duration(busy.as_secs_f64() / finished as f64 * left as f64 / jobs as f64)
            } else {
                "?".into()
            };
            use std::io::Write;
            let _ = write!(
                std::io::stderr(),
                "\rsweep: {}/{total} complete, {} running, {} failed, {} to start; {} elapsed, ETA {eta}   ",
                complete_before + done,
                children.len(),
                failed.len(),
                todo.len(),
                render_duration(started.elapsed().as_secs_f64()),
            );
        }
        if children.is_empty() {
            break;
        }
        match ended.recv_timeout(Duration::from_millis(200)) {
            Ok((i, took)) => {
                children.remove(&i);
                busy += took;
                // The log decides (a run the physics ended exits 2, its log complete).
                let run = &sweep.runs[i];
                let st = sweep
                    .config(run)
                    .map(|c| run_status(sweep, run, &c))
                    .map_err(|e| e.to_string());
                match st {
                    Ok(st) if st.state == State::Complete => done += 1,
                    Ok(st) => failed.push((i, st.detail)),
                    Err(e) => failed.push((i, e)),
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    if progress {
        say("");
    }
    for (i, why) in &failed {
        say(&format!(
            "sweep: run {i} ({}) failed: {why}",
            sweep.runs[*i].name
        ));
    }
    let sig = signal.load(Ordering::Relaxed);
    let outcome = if sig != 0 {
        say(&format!(
            "sweep: stopped by a signal; the runs in progress were interrupted, {} not started (run again to do them)",
            crate::plural(todo.len() as u64, "run")
        ));
        Outcome::Interrupted(128 + sig as u8)
    } else if failed.is_empty() && (stale.is_empty() || force) {
        Outcome::Ok
    } else {
        Outcome::Failed
    };
    say(&format!(
        "sweep {}: {}/{total} complete ({done} run now, {} failed) in {}",
        sweep.dir.display(),
        complete_before + done,
        failed.len(),
        render_duration(started.elapsed().as_secs_f64())
    ));
    stale_note();
    Ok(outcome)
}

fn status(dir: &Path, all: bool, json: bool) -> Result<Outcome> {
    let sweep = SweepDir::open(dir)?;
    let statuses = sweep_status(&sweep)?;
    let count = |s: State| statuses.iter().filter(|r| r.state == s).count();
    let states = [
        State::Complete,
        State::Running,
        State::Failed,
        State::Stale,
        State::Missing,
    ];
    let totals: Vec<(State, usize)> = states.iter().map(|&s| (s, count(s))).collect();
    if json {
        let v = serde_json::json!({
            "runs": statuses,
            "totals": totals.iter().map(|(s, n)| (s.name(), *n)).collect::<std::collections::BTreeMap<_, _>>(),
        });
        out::write(&(serde_json::to_string_pretty(&v).expect("serialises") + "\n"));
    } else {
        let mut text = String::new();
        for r in statuses
            .iter()
            .filter(|r| all || r.state != State::Complete)
        {
            text.push_str(&format!(
                "{:>6}  {:<9} {}  {}\n",
                r.index,
                r.state.name(),
                r.name,
                r.detail
            ));
        }
        let line: Vec<String> = totals
            .iter()
            .filter(|(_, n)| *n > 0)
            .map(|(s, n)| format!("{n} {}", s.name()))
            .collect();
        text.push_str(&format!(
            "{}: {}\n",
            crate::plural(statuses.len() as u64, "run"),
            line.join(", ")
        ));
        out::write(&text);
    }
    Ok(if count(State::Complete) == statuses.len() {
        Outcome::Ok
    } else {
        Outcome::Failed
    })
}

/// Indices as Slurm's --array list: ranges `a-b`, separated by commas.
fn array_spec(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut k = 0;
    while k < indices.len() {
        let a = indices[k];
        let mut b = a;
        while k + 1 < indices.len() && indices[k + 1] == b + 1 {
            k += 1;
            b = indices[k];
        }
        parts.push(if a == b {
            a.to_string()
        } else {
            format!("{a}-{b}")
        });
        k += 1;
    }
    parts.join(",")
}

/// A word safe in a shell script, single-quoted.
fn quoted(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn slurm(
    dir: &Path,
    time: Option<String>,
    mem: Option<String>,
    partition: Option<String>,
    max_running: Option<u32>,
    submit: bool,
) -> Result<Outcome> {
    let sweep = SweepDir::open(dir)?;
    let dir = std::fs::canonicalize(dir).map_err(|error| Error::Io {
        path: dir.to_path_buf(),
        error,
    })?;
    let statuses = sweep_status(&sweep)?;
    let todo: Vec<usize> = statuses
        .iter()
        .filter(|s| s.state.to_run())
        .map(|s| s.index)
        .collect();
    if todo.is_empty() {
        let running = statuses
            .iter()
            .filter(|s| s.state == State::Running)
            .count();
        say(&format!(
            "sweep {}: nothing to submit ({} complete, {running} running, {} stale)",
            dir.display(),
            statuses
                .iter()
                .filter(|s| s.state == State::Complete)
                .count(),
            statuses.iter().filter(|s| s.state == State::Stale).count()
        ));
        return Ok(Outcome::Ok);
    }
    let settings = sweep.sweep.slurm.clone().unwrap_or_default();
    let time = time.or(settings.time);
    let mem = mem.or(settings.mem);
    let partition = partition.or(settings.partition);
    let max_running = max_running.or(settings.max_running);
    let settings = granlog::sweep::SlurmSettings {
        time,
        mem,
        partition,
        max_running,
    };
    settings.validate().map_err(|m| {
        // "slurm.max_running: …" is the flag --max-running's problem.
        let (key, why) = m.split_once(": ").unwrap_or(("slurm", m.as_str()));
        Error::argument(&key.trim_start_matches("slurm.").replace('_', "-"), why)
    })?;
    let granlog::sweep::SlurmSettings {
        time,
        mem,
        partition,
        max_running,
    } = settings;
    if dir.to_string_lossy().contains(char::is_whitespace) {
        return Err(Error::argument(
            "dir",
            format!(
                "{} has a space in its path, which an #SBATCH line cannot hold: move the sweep",
                dir.display()
            ),
        ));
    }
    let exe = std::fs::canonicalize(crate::this_exe()?).map_err(|error| Error::Io {
        path: "granlog".into(),
        error,
    })?;
    let slurm_dir = dir.join("slurm");
    std::fs::create_dir_all(&slurm_dir).map_err(|error| Error::Io {
        path: slurm_dir.clone(),
        error,
    })?;
    let mut array = array_spec(&todo);
    if let Some(k) = max_running {
        array.push_str(&format!("%{k}"));
    }
    let name = dir
        .file_name()
        .map_or("sweep".into(), |n| n.to_string_lossy().to_string());
    let mut script = String::from("#!/bin/bash\n");
    script.push_str(&format!(
        "# granlog sweep {}: {} of its {} runs (written by `granlog sweep slurm`)\n",
        dir.display(),
        todo.len(),
        sweep.runs.len()
    ));
    script.push_str(&format!(
        "#SBATCH --job-name={}\n",
        quoted(&format!("granlog-{name}"))
    ));
    script.push_str(&format!("#SBATCH --array={array}\n"));
    script.push_str("#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n");
    script.push_str(&format!(
        "#SBATCH --output={}\n",
        slurm_dir.join("%A_%a.out").display()
    ));
    for (flag, v) in [("time", &time), ("mem", &mem), ("partition", &partition)] {
        if let Some(v) = v {
            script.push_str(&format!("#SBATCH --{flag}={v}\n"));
        }
    }
    script.push_str(&format!(
        "exec {} sweep run {} --index \"$SLURM_ARRAY_TASK_ID\"\n",
        quoted(&exe.display().to_string()),
        quoted(&dir.display().to_string())
    ));
    let path = slurm_dir.join("sweep.sbatch");
    write_whole(&path, true, script.as_bytes())?;
    if !submit {
        out::write(&format!("{}\n", path.display()));
        say(&format!(
            "sweep: {} in the array; submit with: sbatch {}",
            crate::plural(todo.len() as u64, "run"),
            path.display()
        ));
        return Ok(Outcome::Ok);
    }
    let output = Command::new("sbatch")
        .arg("--parsable")
        .arg(&path)
        .output()
        .map_err(|error| Error::Child {
            command: "sbatch".into(),
            message: format!("cannot start it ({error}): is Slurm installed here?"),
        })?;
    if !output.status.success() {
        return Err(Error::Child {
            command: format!("sbatch --parsable {}", path.display()),
            message: String::from_utf8_lossy(&output.stderr)
                .trim()
                .replace('\n', " "),
        });
    }
    let id = String::from_utf8_lossy(&output.stdout);
    let id = id.trim().split(';').next().unwrap_or("").to_string();
    out::write(&format!("{id}\n"));
    say(&format!(
        "sweep: submitted job {id} ({}, array {array})",
        crate::plural(todo.len() as u64, "run")
    ));
    Ok(Outcome::Ok)
}

/// The sweep in `dir`, its ensemble statistics, and the folder they go to (made).
fn ensemble_in(
    dir: &Path,
    out_dir: Option<PathBuf>,
) -> Result<(SweepDir, granlog::sweep::ensemble::Ensemble, PathBuf)> {
    let sweep = SweepDir::open(dir)?;
    let e = ensemble(&sweep, |_, _| {})?;
    let to = out_dir.unwrap_or_else(|| dir.join("ensemble"));
    std::fs::create_dir_all(&to).map_err(|error| Error::Io {
        path: to.clone(),
        error,
    })?;
    Ok((sweep, e, to))
}

fn stats(dir: &Path, out_dir: Option<PathBuf>, json: bool) -> Result<Outcome> {
    let (_, e, to) = ensemble_in(dir, out_dir)?;
    write_whole(
        &to.join("temperature.csv"),
        true,
        e.temperature_csv().as_bytes(),
    )?;
    write_whole(
        &to.join("snapshots.csv"),
        true,
        e.snapshots_csv().as_bytes(),
    )?;
    let text = serde_json::to_string_pretty(&e).expect("serialises") + "\n";
    write_whole(&to.join("ensemble.json"), true, text.as_bytes())?;
    if json {
        out::write(&text);
        return Ok(Outcome::Ok);
    }
    let mut s = String::new();
    for p in &e.points {
        let params: Vec<String> = p.params.iter().map(|(k, v)| format!("{k} = {v}")).collect();
        let last_t = e.temperature.iter().rev().find(|r| r.point == p.point);
        let last_s = e.snapshots.iter().rev().find(|r| r.point == p.point);
        let pm = |x: &granlog::sweep::ensemble::Estimate| match x.se {
            Some(se) => format!("{:.4e} ± {:.1e}", x.mean, se),
            None => format!("{:.4e}", x.mean),
        };
        s.push_str(&format!(
            "point {} ({}): {}/{} replicas complete",
            p.point,
            if params.is_empty() {
                "base".into()
            } else {
                params.join(", ")
            },
            p.complete,
            p.replicas
        ));
        if let Some(r) = last_t {
            s.push_str(&format!(
                "; at t = {:.4e}: T = {}, 2C/N = {}",
                r.t,
                pm(&r.temperature),
                pm(&r.cpp)
            ));
        }
        if let Some(r) = last_s {
            s.push_str(&format!(
                "; snapshot {}: a2 = {}, largest cluster {}",
                r.snapshot,
                pm(&r.a2),
                pm(&r.largest_cluster)
            ));
        }
        s.push('\n');
    }
    s.push_str(&format!(
        "tables: {}/temperature.csv, snapshots.csv, ensemble.json\n",
        to.display()
    ));
    out::write(&s);
    Ok(Outcome::Ok)
}

pub fn render(dir: &Path, out_dir: Option<PathBuf>) -> Result<Outcome> {
    granlog::analysis::render::ensure_font()?;
    let (sweep, e, to) = ensemble_in(dir, out_dir)?;
    let base = sweep.config(&sweep.runs[0])?;
    let name = dir
        .file_name()
        .map_or("".into(), |n| n.to_string_lossy().to_string());
    let mut title = format!(
        "sweep {name}: {} runs, {} replicas per point",
        sweep.runs.len(),
        sweep.sweep.replicas
    );
    if !sweep.sweep.vary.contains_key("n") {
        title.push_str(&format!(", N = {}", base.n));
    }
    let (files, notes) = granlog::sweep::render::render_ensemble(&e, &to, &title)?;
    for n in notes {
        say(&format!("sweep render: {n}"));
    }
    out::write(
        &files
            .iter()
            .map(|f| format!("{}\n", f.display()))
            .collect::<String>(),
    );
    Ok(Outcome::Ok)
}
