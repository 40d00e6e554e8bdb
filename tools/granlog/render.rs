//! `granlog render LOG --out DIR`: snapshot pictures, movie frames and plots from the log
//! alone.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use granlog::analysis::render::{plan_render, render_log, stale_frames, RenderOptions};
use granlog::analysis::stats::{log_stats, StatsOptions};
use granlog::run::progress::PassProgress;
use granlog::{Error, Result};

use crate::Outcome;

#[derive(Args)]
#[command(after_help = "\
Every picture shows the disks to scale, with x and y axes in units of the disk diameter \
sigma, coloured by their speed |v|/v_T (v_T the thermal speed of that state) on one fixed \
colour scale, with N, eta, the law, t and 2C/N in its title. Besides the pictures: \
montage.png (up to 12 of them, spread in time; of one, that picture) and the plots temperature, velocity and \
clustering, as PNG (at twice their nominal size, for print) and SVG; the velocity plot shows \
at most 6 of the chosen states, spread in time. Each file is written \
under a hidden partial name (.NAME.partial.png) and renamed into place when complete.

Movie: `granlog render LOG --out frames --frames` writes one frame per snapshot, \
`--times 0,100,200,... --frames` one per chosen time (snapshots and times can be mixed); \
then e.g. `ffmpeg -framerate 10 -i frames/frame_%05d.png -pix_fmt yuv420p movie.mp4`.

Marks without a snapshot and times past the end of the log are named in one warning line \
on stderr each, and the rest is drawn; if nothing that was asked for is left, render \
exits with status 2. With --frames, a directory holding frames numbered past this \
render's (an earlier, longer movie's) is refused before anything is drawn: they would \
join the movie.")]
pub struct RenderArgs {
    /// The log (or a sweep directory: its ensemble's pictures, as `granlog sweep render`).
    log: PathBuf,
    /// Directory for the pictures (created if missing).
    #[arg(long, short, value_name = "DIR")]
    out: PathBuf,
    /// Snapshots to draw, by collisions per particle 2C/N (comma-separated; each picks the
    /// snapshot nearest it, within half a snapshot spacing); default: every snapshot (at most 12
    /// pictures without --frames, spread evenly), or none if --times is given.
    #[arg(
        long,
        value_name = "CPP,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    marks: Vec<f64>,
    /// Draw the exact state at these simulated times (comma-separated), rebuilt from the
    /// log: the last snapshot before each, then the collision records up to it. Written
    /// as state_tT.png, labelled with its time; its f(c) and clustering join the plots
    /// (the velocity plot then shows these states and the marked snapshots only).
    #[arg(
        long,
        value_name = "T,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    times: Vec<f64>,
    /// Write the chosen snapshots and states, in time order, as numbered movie frames
    /// frame_00000.png, frame_00001.png, ... (all of one size, even in both directions,
    /// and one colour scale; no limit of 12) instead of snapshot_NNNN.png and
    /// state_tT.png.
    #[arg(long)]
    frames: bool,
    /// Side of the box in each picture in pixels (axes, title and colour bar are added
    /// around it).
    #[arg(long, default_value_t = 1000)]
    size: u32,
}

/// `granlog render`: the statistics pass, the plan (its warnings on stderr, one line
/// each), the pictures and plots, and the list of files written on stdout.
pub fn render(args: RenderArgs) -> Result<Outcome> {
    if !(100..=8000).contains(&args.size) {
        return Err(Error::argument("size", "must lie in [100, 8000] pixels"));
    }
    if args.log.join(granlog::sweep::MANIFEST).is_file() {
        return crate::sweep::render(&args.log, Some(args.out));
    }
    granlog::analysis::render::ensure_font()?;
    let mut progress = PassProgress::new();
    let stats = log_stats(&args.log, &StatsOptions::default(), |done| {
        progress.update(done, "collision records read")
    })?;
    progress.finish();
    let options = RenderOptions {
        marks: args.marks,
        times: args.times,
        size: args.size,
        frames: args.frames,
    };
    let plan = plan_render(&stats, &options)?;
    if !stats.complete {
        let _ = writeln!(
            std::io::stderr(),
            "granlog: warning: {} is not complete ({}): pictures of what it holds",
            args.log.display(),
            if stats.being_written {
                "a run is still writing it"
            } else {
                "cut or damaged"
            }
        );
    }
    for warning in &plan.warnings {
        let _ = writeln!(std::io::stderr(), "granlog: warning: {warning}");
    }
    if args.frames {
        let stale = stale_frames(&args.out, plan.pictures.len());
        if let Some(first) = stale.first() {
            return Err(Error::argument(
                "out",
                format!(
                    "{} holds {} frame{} of an earlier, longer movie ({}{}) that would join \
                     this one of {} frame{} (frame_%05d.png): remove {} or render into \
                     another directory",
                    args.out.display(),
                    stale.len(),
                    if stale.len() == 1 { "" } else { "s" },
                    first.file_name().unwrap_or_default().to_string_lossy(),
                    if stale.len() > 1 { " and on" } else { "" },
                    plan.pictures.len(),
                    if plan.pictures.len() == 1 { "" } else { "s" },
                    if stale.len() == 1 { "it" } else { "them" },
                ),
            ));
        }
    }
    let rendered = render_log(&args.log, &stats, &args.out, &plan, args.size)?;
    print_files(&rendered.files)
}

/// Lists the written files on stdout, one per line; a closed stdout (`| head -1`) ends
/// the list quietly.
fn print_files(files: &[PathBuf]) -> Result<Outcome> {
    let mut out = std::io::stdout().lock();
    let written = files
        .iter()
        .try_for_each(|f| writeln!(out, "{}", f.display()))
        .and_then(|()| out.flush());
    match written {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(Error::Io {
            path: PathBuf::from("<stdout>"),
            error: e,
        }),
        _ => Ok(Outcome::Ok),
    }
}
