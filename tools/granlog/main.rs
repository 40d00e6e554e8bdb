//! `granlog`: record and re-analyse event-driven simulations of granular gases.
//!
//! Thin: parses arguments, calls the library, renders, and maps the outcome to an exit
//! code in one place: 0 ok, 1 "differs"/"failed check", 2 error, 130 / 143 interrupted by
//! SIGINT / SIGTERM.

mod bench;
mod diff;
mod export;
mod info;
mod out;
mod recover;
mod render;
mod replay;
mod run;
mod stats;
mod sweep;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "granlog",
    version,
    about = "Record and re-analyse event-driven simulations of granular gases of smooth hard disks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate one experiment and record it into one .mcap log.
    Run(Box<run::RunArgs>),
    /// Show what a log holds: config, seed, version, channels, counts, time span, status.
    Info(info::InfoArgs),
    /// Rebuild the exact state at any time from the log, or verify a log against itself.
    Replay(replay::ReplayArgs),
    /// Statistics from the log alone: T(t) against theory, collisions, velocity
    /// distributions, pressure, clustering.
    Stats(stats::StatsArgs),
    /// Pictures from the log alone: snapshots of the disks, plots of the statistics.
    Render(render::RenderArgs),
    /// States and statistics for other tools: extended XYZ (OVITO, ASE), CSV (pandas),
    /// a companion MCAP for Foxglove.
    Export(export::ExportArgs),
    /// Compare two logs: exit 0 equal (within tolerance), 1 different, 2 error.
    Diff(diff::DiffArgs),
    /// Copy what is readable of an unfinished log (killed run, full disk) into a
    /// finalized one, and say what was lost.
    Recover(recover::RecoverArgs),
    /// Ensembles and parameter sweeps: plan, run (locally or on Slurm), status, statistics
    /// over replicas.
    Sweep(sweep::SweepArgs),
    /// Measure speed, log size and memory (several runs per case, medians).
    Bench(bench::BenchArgs),
    /// Print a shell completion script (e.g. `granlog completions bash >
    /// ~/.local/share/bash-completion/completions/granlog`).
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
}

/// How a command ended.
pub enum Outcome {
    /// Success.
    Ok,
    /// The run was interrupted but its log is finalized: exit 130 (SIGINT) or 143 (SIGTERM).
    Interrupted(u8),
    /// A check failed or a comparison found differences.
    Failed,
}

/// Large blocks aligned to huge pages (see [`granlog::engine::memory::HugePageAlloc`]).
#[global_allocator]
static ALLOC: granlog::engine::memory::HugePageAlloc = granlog::engine::memory::HugePageAlloc;

fn main() -> ExitCode {
    // A file-size limit (`ulimit -f`, how a full disk looks to a test) makes a write fail
    // with an error the command reports in one line, instead of killing it mid-file.
    let _ = signal_hook::flag::register(
        signal_hook::consts::SIGXFSZ,
        std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
    );
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind::*;
            if matches!(e.kind(), DisplayHelp | DisplayVersion) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            // `granlog` (or `granlog sweep`) alone: the help, on stderr, as a usage error
            // (a script that forgot its command must not read as a success).
            if e.kind() == DisplayHelpOnMissingArgumentOrSubcommand {
                let _ = e.print();
                return ExitCode::from(2);
            }
            say(&format!("granlog: {}", one_line(&e.render().to_string())));
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Run(args) => run::run(*args),
        Command::Info(args) => info::info(args),
        Command::Replay(args) => replay::replay(args),
        Command::Stats(args) => stats::stats(args),
        Command::Render(args) => render::render(args),
        Command::Diff(args) => diff::diff(args),
        Command::Export(args) => export::export(args),
        Command::Recover(args) => recover::recover(args),
        Command::Sweep(args) => sweep::sweep(args),
        Command::Bench(args) => bench::bench(args),
        Command::Completions { shell } => {
            let mut script = Vec::new();
            let mut command = <Cli as clap::CommandFactory>::command();
            clap_complete::generate(shell, &mut command, "granlog", &mut script);
            out::write(&String::from_utf8_lossy(&script));
            Ok(Outcome::Ok)
        }
    };
    // What could not be printed (other than to a closed pipe) is an error too.
    let result = match (result, out::failure()) {
        (Ok(_), Some(e)) => Err(granlog::Error::Io {
            path: "<stdout>".into(),
            error: std::io::Error::other(e),
        }),
        (r, _) => r,
    };
    match result {
        Ok(Outcome::Ok) => ExitCode::SUCCESS,
        Ok(Outcome::Interrupted(code)) => ExitCode::from(code),
        Ok(Outcome::Failed) => ExitCode::from(1),
        Err(e) => {
            // One line per problem (a sweep names every bad point), each prefixed.
            for line in e.to_string().lines() {
                say(&format!("granlog: {line}"));
            }
            ExitCode::from(2)
        }
    }
}

/// This `granlog` binary (what `bench` and `sweep` run as child processes).
pub fn this_exe() -> granlog::Result<std::path::PathBuf> {
    std::env::current_exe().map_err(|error| granlog::Error::Io {
        path: "granlog".into(),
        error,
    })
}

/// "1 snapshot", "2 snapshots": a count and its noun.
pub fn plural(n: u64, what: &str) -> String {
    match n {
        1 => format!("1 {what}"),
        n => format!("{n} {what}s"),
    }
}

/// One line on stderr (never a panic, even if stderr is closed).
pub fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// Clap's message in one line: up to its usage section, its tip (e.g. "a similar
/// argument exists: '--n'") in brackets, without the "error: " prefix.
fn one_line(text: &str) -> String {
    let mut message = Vec::new();
    let mut tips = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with("Usage:") || line.starts_with("For more") {
            break;
        }
        match line.strip_prefix("tip:") {
            Some(tip) => tips.push(tip.trim()),
            None if !line.is_empty() => message.push(line),
            None => {}
        }
    }
    let mut s = message.join(" ");
    if !tips.is_empty() {
        s += &format!(" ({})", tips.join("; "));
    }
    s.trim_start_matches("error: ").to_string()
}
