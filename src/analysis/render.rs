//! Pictures from a log, drawn with plotters: the disks to scale and coloured by their
//! scaled speed |v|/v_T (one PNG per chosen snapshot or rebuilt state, or numbered movie
//! frames, and a montage), and plots, as PNG and SVG, of T(t) against theory, of the
//! velocity distribution against Maxwell's, and of the clustering measures against
//! collisions per particle.
//!
//! What to draw is decided first, from the statistics alone ([`plan_render`]), so that a
//! request that matches nothing is refused before any file is made. Every file is then
//! drawn in memory and written under a hidden partial name beside its final one
//! ([`partial_path`]), and renamed into place only when complete: a full disk never
//! leaves a cut picture under a final name.
//!
//! Text needs a font: DejaVu Sans from the system (Debian's `fonts-dejavu-core`), or the
//! file named by `GRANLOG_FONT`.

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::combinators::WithKeyPoints;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::analysis::stats::{SnapshotStats, Stats};
use crate::config::Config;
use crate::error::{Error, Result};
use crate::log::{read_log, Flow, Snapshot, Topic};
use crate::physics::restitution::Law;

/// Series colours, distinguishable from each other and on white.
const PALETTE: [RGBColor; 10] = [
    RGBColor(228, 26, 28),
    RGBColor(55, 126, 184),
    RGBColor(77, 175, 74),
    RGBColor(152, 78, 163),
    RGBColor(255, 127, 0),
    RGBColor(166, 86, 40),
    RGBColor(247, 129, 191),
    RGBColor(0, 0, 0),
    RGBColor(23, 190, 207),
    RGBColor(120, 120, 120),
];

/// Where the font is looked for, after `GRANLOG_FONT`.
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Pictures drawn without `--frames`, at most; more are thinned evenly in time.
pub const MAX_PICTURES: usize = 12;
/// Tiles of the montage, at most (spread evenly over the pictures).
pub const MAX_TILES: usize = 12;
/// Histogram bins of f(c) with fewer disks than this are not plotted: their Poisson
/// error is larger than half the value, and a single disk in a bin would draw a flat
/// false tail.
pub const MIN_BIN_COUNT: u64 = 5;
/// The colour scale of the disks runs over |v|/v_T in [0, this]; faster disks take its
/// last colour.
pub const SPEED_SCALE_MAX: f64 = 2.5;
/// Size of the temperature plot, in pixels.
pub const TEMPERATURE_SIZE: (u32, u32) = (900, 650);
/// Size of the velocity plot (distribution above, ratio to Maxwell below).
pub const VELOCITY_SIZE: (u32, u32) = (900, 800);
/// Size of the clustering plot (two panels and a legend column).
pub const CLUSTERING_SIZE: (u32, u32) = (1000, 800);

/// Font sizes of the plots, in nominal pixels: the title band's (its first line a
/// quarter larger), axis names, tick labels, legend.
const PLOT_FONTS: (u32, u32, u32, u32) = (17, 18, 16, 15);

/// Loads and registers the font once; the error says how to get one.
pub fn ensure_font() -> Result<()> {
    static LOADED: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    let outcome = LOADED.get_or_init(|| {
        let candidates: Vec<PathBuf> = std::env::var_os("GRANLOG_FONT")
            .map(PathBuf::from)
            .into_iter()
            .chain(FONT_PATHS.iter().map(PathBuf::from))
            .collect();
        for path in &candidates {
            if let Ok(bytes) = std::fs::read(path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(
            "no font for the plot labels: install DejaVu Sans (apt-get install fonts-dejavu-core) \
             or point GRANLOG_FONT at a .ttf file"
                .to_string(),
        )
    });
    outcome.clone().map_err(|message| Error::Config {
        key: "font".into(),
        message,
    })
}

// ---------------------------------------------------------------------------------------
// What to draw.

/// What [`render_log`] draws.
#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// Snapshots to draw, by collisions per particle 2C/N: each mark picks the snapshot
    /// nearest it, within half a snapshot spacing. Empty: every snapshot, unless `times`
    /// are given.
    pub marks: Vec<f64>,
    /// Simulated times whose exact state is rebuilt from the log
    /// ([`crate::analysis::replay::state_at`]) and drawn like a snapshot.
    pub times: Vec<f64>,
    /// Side of the box in each picture, in pixels (axes, title and colour bar around it).
    pub size: u32,
    /// Write every chosen picture, in time order, as a numbered movie frame
    /// (`frame_00000.png`, …; all of one size and one colour scale) instead of
    /// `snapshot_NNNN.png` and `state_tT.png`, and without the limit of
    /// [`MAX_PICTURES`].
    pub frames: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            marks: Vec::new(),
            times: Vec::new(),
            size: 1000,
            frames: false,
        }
    }
}

/// Where the state of one picture comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source {
    /// A recorded snapshot, by its index in the log.
    Snapshot(u64),
    /// The exact state at this simulated time, rebuilt from the log.
    Time(f64),
}

/// One picture to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    /// Its state.
    pub source: Source,
    /// Simulated time of the state.
    pub t: f64,
    /// File name inside the output directory.
    pub file: String,
    /// Its tile in the montage, if it has one.
    pub tile: Option<usize>,
}

/// What [`render_log`] will draw, decided from the statistics before any file is made.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The pictures, in time order.
    pub pictures: Vec<Picture>,
    /// Tiles of the montage (0: no montage).
    pub tiles: usize,
    /// The snapshots of the velocity plot, as indices into `Stats::snapshots` (the states
    /// rebuilt at chosen times join them as they are drawn: [`with_rebuilt`]).
    pub velocity: Vec<usize>,
    /// What was asked for and is not drawn, one line each (without a prefix).
    pub warnings: Vec<String>,
}

/// Decides what to draw: the snapshots near `options.marks` (all if there are neither
/// marks nor times), the states at `options.times`, in time order, thinned to
/// [`MAX_PICTURES`] unless `options.frames`. Marks without a snapshot and times past the
/// end of the log become one warning line each; if nothing that was asked for is left,
/// the answer is a one-line error instead.
pub fn plan_render(stats: &Stats, options: &RenderOptions) -> Result<Plan> {
    let Requested {
        snapshots,
        times,
        matched,
        mut warnings,
    } = requested(stats, options)?;
    let mut pictures = chosen_pictures(&stats.snapshots, &snapshots, &times);
    if pictures.is_empty() {
        warnings.push("the log holds no snapshot: no pictures of the disks drawn".into());
    }
    if stats.config.t0 > 0.0 && stats.temperature.iter().all(|p| p.t <= 0.0) {
        warnings.push(
            "the log holds no energy sample after t = 0: temperature.png has nothing to plot \
             (t = 0 has no place on its log axis)"
                .into(),
        );
    }
    if !stats.snapshots.is_empty()
        && stats.snapshots.iter().all(|x| x.cpp == 0.0)
        && times.iter().all(|&t| t <= 0.0)
    {
        warnings.push(
            "the log holds no snapshot after the initial one: clustering.png has nothing to \
             plot against 2C/N (the initial state's values are its dashed lines)"
                .into(),
        );
    }
    if stats.config.t0 == 0.0 {
        warnings.push(
            "the disks are at rest (T0 = 0): temperature.png and velocity.png have nothing \
             to show (T = 0 has no place on a log axis, and c = v/v_T is undefined)"
                .into(),
        );
    }
    let velocity_states = matched.len() + times.len();
    if velocity_states > MAX_VELOCITY_CURVES {
        warnings.push(format!(
            "velocity.png shows {MAX_VELOCITY_CURVES} of the {velocity_states} chosen states, \
             evenly spread in time (more would hide one another)"
        ));
    }
    if !options.frames && pictures.len() > MAX_PICTURES {
        warnings.push(format!(
            "drawing {MAX_PICTURES} of the {} chosen states, evenly spread in time \
             (--frames draws them all)",
            pictures.len()
        ));
        let keep = spread(pictures.len(), MAX_PICTURES);
        pictures = keep.into_iter().map(|k| pictures[k].clone()).collect();
    }
    let tiles = spread(pictures.len(), MAX_TILES);
    for (slot, &k) in tiles.iter().enumerate() {
        pictures[k].tile = Some(slot);
    }
    for (k, p) in pictures.iter_mut().enumerate() {
        p.file = picture_file(p.source, k, options.frames);
    }
    Ok(Plan {
        tiles: tiles.len(),
        velocity: if times.is_empty() {
            velocity_choice(&stats.snapshots, &matched)
        } else {
            // The rebuilt states join them when drawn ([`with_rebuilt`]).
            matched
        },
        pictures,
        warnings,
    })
}

/// What of a request the log has.
struct Requested {
    /// The snapshots to draw (indices into `Stats::snapshots`).
    snapshots: Vec<usize>,
    /// The times to rebuild, sorted, each once.
    times: Vec<f64>,
    /// The snapshots the marks matched.
    matched: Vec<usize>,
    /// One line for the marks without a snapshot, one for the times past the end.
    warnings: Vec<String>,
}

/// Checks the marks and times of `options` and finds what the log has of them; an
/// error if something was asked for and nothing of it is there.
fn requested(stats: &Stats, options: &RenderOptions) -> Result<Requested> {
    crate::analysis::stats::check_marks(&options.marks)?;
    check_finite("times", &options.times)?;
    if options.times.iter().any(|&t| t < 0.0) {
        return Err(Error::argument("times", "must be at least 0"));
    }
    let mut warnings = Vec::new();
    let tolerance = crate::analysis::stats::mark_tolerance(&stats.config);
    let matched = match_marks(&stats.snapshots, &options.marks, tolerance);
    // Said as `stats --marks` says it.
    if let Some((message, _)) = crate::analysis::stats::unanswered_marks(stats, &options.marks) {
        warnings.push(message);
    }
    if let Some(message) = crate::analysis::stats::distant_marks(stats, &options.marks) {
        warnings.push(message);
    }
    let end = last_time(stats);
    let (times, late) = split_times(&options.times, end);
    if !late.is_empty() {
        warnings.push(format!(
            "no state at t = {}: the log ends at t = {}",
            join_numbers(&late, 10),
            plain_number(end.unwrap_or(0.0))
        ));
    }
    let asked = !options.marks.is_empty() || !options.times.is_empty();
    if asked && matched.is_empty() && times.is_empty() {
        let key = if options.marks.is_empty() {
            "times"
        } else {
            "marks"
        };
        return Err(Error::argument(key, warnings.join("; ")));
    }
    let snapshots = if asked {
        matched.clone()
    } else {
        (0..stats.snapshots.len()).collect()
    };
    Ok(Requested {
        snapshots,
        times,
        matched,
        warnings,
    })
}

/// Refuses NaN and infinite values of the option `key`.
fn check_finite(key: &str, values: &[f64]) -> Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::argument(key, "must be finite numbers"))
    }
}

/// The snapshots (indices into `snapshots`) nearest the marks, one per mark within
/// `tolerance` ([`crate::analysis::stats::nearest_to_marks`]).
fn match_marks(snapshots: &[SnapshotStats], marks: &[f64], tolerance: f64) -> Vec<usize> {
    let cpp: Vec<f64> = snapshots.iter().map(|s| s.cpp).collect();
    crate::analysis::stats::nearest_to_marks(marks, &cpp, tolerance)
}

/// The last simulated time the log is known to reach: its last energy sample or
/// snapshot.
fn last_time(stats: &Stats) -> Option<f64> {
    let samples = stats.temperature.iter().map(|p| p.t);
    let snapshots = stats.snapshots.iter().map(|s| s.t);
    samples.chain(snapshots).reduce(f64::max)
}

/// The requested times, sorted and without repeats, split into those the log reaches
/// and those past its `end`.
fn split_times(times: &[f64], end: Option<f64>) -> (Vec<f64>, Vec<f64>) {
    let mut sorted: Vec<f64> = times.iter().map(|&t| t + 0.0).collect(); // no −0
    sorted.sort_by(f64::total_cmp);
    sorted.dedup();
    sorted
        .into_iter()
        .partition(|&t| end.is_some_and(|e| t <= e))
}

/// The pictures of the snapshots `drawn` and of the states at `times`, in time order
/// (a snapshot before a state at the same time); names and tiles are set later.
fn chosen_pictures(snapshots: &[SnapshotStats], drawn: &[usize], times: &[f64]) -> Vec<Picture> {
    let picture = |source, t| Picture {
        source,
        t,
        file: String::new(),
        tile: None,
    };
    let mut out: Vec<Picture> = drawn
        .iter()
        .filter_map(|&k| {
            let s = &snapshots[k];
            s.index.map(|i| picture(Source::Snapshot(i), s.t))
        })
        .chain(times.iter().map(|&t| picture(Source::Time(t), t)))
        .collect();
    out.sort_by(|a, b| a.t.total_cmp(&b.t));
    out
}

/// The file name of picture number `k` (in time order).
fn picture_file(source: Source, k: usize, frames: bool) -> String {
    match (frames, source) {
        (true, _) => format!("frame_{k:05}.png"),
        (false, Source::Snapshot(index)) => format!("snapshot_{index:04}.png"),
        (false, Source::Time(t)) => format!("state_t{t}.png"),
    }
}

/// The movie frames in `dir` numbered `frames` or more (`frame_NNNNN.png`, as
/// [`picture_file`] names them), in number order: left by an earlier render, they would
/// join a movie made of this render's `frames` frames (`frame_%05d.png`).
pub fn stale_frames(dir: &Path, frames: usize) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut stale: Vec<(usize, PathBuf)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name();
            let digits = name
                .to_str()?
                .strip_prefix("frame_")?
                .strip_suffix(".png")?;
            let k: usize = (digits.len() == 5 && digits.bytes().all(|b| b.is_ascii_digit()))
                .then(|| digits.parse().ok())??;
            (k >= frames).then(|| (k, e.path()))
        })
        .collect();
    stale.sort();
    stale.into_iter().map(|(_, p)| p).collect()
}

/// `k` of `0..n` spread evenly, first and last included (all of them if n ≤ k).
fn spread(n: usize, k: usize) -> Vec<usize> {
    if n <= k {
        return (0..n).collect();
    }
    if k <= 1 {
        return vec![0; k];
    }
    (0..k)
        .map(|i| ((i * (n - 1)) as f64 / (k - 1) as f64).round() as usize)
        .collect()
}

/// Most states the velocity plot draws: more, spread evenly in time, would hide one
/// another.
pub const MAX_VELOCITY_CURVES: usize = 6;

/// The snapshots of the velocity plot: those matched by marks, else the first after the
/// start, the middle and the last one (all if there are at most three).
fn velocity_choice(snapshots: &[SnapshotStats], matched: &[usize]) -> Vec<usize> {
    let n = snapshots.len();
    let chosen = if !matched.is_empty() {
        matched.to_vec()
    } else if n > 3 {
        vec![1, n / 2, n - 1]
    } else {
        (0..n).collect()
    };
    drawable_velocities(snapshots, chosen)
}

/// Of the `chosen` states (indices into `snapshots`, in time order), those with a
/// velocity distribution — c = v/v_T needs a temperature: disks all at rest have none —
/// at most [`MAX_VELOCITY_CURVES`], spread evenly.
fn drawable_velocities(snapshots: &[SnapshotStats], chosen: Vec<usize>) -> Vec<usize> {
    let chosen: Vec<usize> = chosen
        .into_iter()
        .filter(|&k| snapshots[k].velocity.temperature > 0.0)
        .collect();
    spread(chosen.len(), MAX_VELOCITY_CURVES)
        .into_iter()
        .map(|k| chosen[k])
        .collect()
}

/// The statistics the plots draw when states were rebuilt at chosen times: the log's
/// snapshots and the `rebuilt` states together, in time order (a snapshot before a
/// rebuilt state at its time), as `stats --times` lists them; and the velocity plot's
/// states: the snapshots `velocity` chose (indices into `stats.snapshots`) and every
/// rebuilt one, as indices into the merged list.
pub fn with_rebuilt(
    stats: &Stats,
    velocity: &[usize],
    rebuilt: Vec<SnapshotStats>,
) -> (Stats, Vec<usize>) {
    let mut tagged: Vec<(SnapshotStats, bool)> = stats
        .snapshots
        .iter()
        .enumerate()
        .map(|(k, s)| (s.clone(), velocity.contains(&k)))
        .chain(rebuilt.into_iter().map(|s| (s, true)))
        .collect();
    // Stable: a snapshot keeps its place before a rebuilt state at its time.
    tagged.sort_by(|a, b| a.0.t.total_cmp(&b.0.t));
    let chosen = (0..tagged.len()).filter(|&k| tagged[k].1).collect();
    let merged = Stats {
        snapshots: tagged.into_iter().map(|(s, _)| s).collect(),
        ..stats.clone()
    };
    let chosen = drawable_velocities(&merged.snapshots, chosen);
    (merged, chosen)
}

/// A number for a message on a terminal: eight significant digits at most, in Rust's
/// shortest form, without superscripts (7777, 13562.734, 1000000000).
fn plain_number(v: f64) -> String {
    let rounded: f64 = format!("{v:.7e}").parse().unwrap_or(v);
    rounded.to_string()
}

/// Numbers for a message, comma-separated; more than `max` are shortened to the first
/// three, an ellipsis and the last.
fn join_numbers(values: &[f64], max: usize) -> String {
    let text = |v: &f64| plain_number(*v);
    if values.len() <= max {
        return values.iter().map(text).collect::<Vec<_>>().join(", ");
    }
    let head: Vec<String> = values[..3].iter().map(text).collect();
    format!(
        "{}, …, {}",
        head.join(", "),
        text(&values[values.len() - 1])
    )
}

// ---------------------------------------------------------------------------------------
// Numbers and labels.

/// The exponent `n` in superscript digits: −3 → "⁻³".
fn superscript(n: i32) -> String {
    const DIGITS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let digits = n.unsigned_abs().to_string();
    let sign = if n < 0 { "⁻" } else { "" };
    sign.chars()
        .chain(digits.bytes().map(|b| DIGITS[(b - b'0') as usize]))
        .collect()
}

/// Drops the trailing zeros of a decimal ("1.500" → "1.5", "20.0" → "20"), and writes
/// its minus sign as a typographic minus.
fn trim_decimal(s: String) -> String {
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        return "0".into();
    }
    s.replacen('-', "−", 1)
}

/// A number for a label, with `digits` significant digits and no trailing zeros: a plain
/// decimal for 10⁻³ ≤ |v| < 10⁵, else m×10ⁿ.
///
/// ```
/// use granlog::analysis::render::format_number;
/// assert_eq!(format_number(1403.1, 4), "1403");
/// assert_eq!(format_number(0.0012947, 3), "0.00129");
/// assert_eq!(format_number(5.9421e5, 4), "5.942×10⁵");
/// assert_eq!(format_number(1e-5, 3), "10⁻⁵");
/// assert_eq!(format_number(-0.026, 2), "−0.026");
/// ```
pub fn format_number(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 { "0".into() } else { v.to_string() };
    }
    let digits = digits.max(1) as i32;
    let mut exp = v.abs().log10().floor() as i32;
    if (-3..5).contains(&exp) {
        let decimals = (digits - 1 - exp).max(0) as usize;
        return trim_decimal(format!("{v:.decimals$}"));
    }
    let mut mantissa = trim_decimal(format!("{:.*}", (digits - 1) as usize, v / 10f64.powi(exp)));
    if mantissa.trim_start_matches('−') == "10" {
        exp += 1;
        mantissa = mantissa.replace("10", "1");
    }
    match mantissa.as_str() {
        "1" => format!("10{}", superscript(exp)),
        "−1" => format!("−10{}", superscript(exp)),
        _ => format!("{mantissa}×10{}", superscript(exp)),
    }
}

/// A count for a title: "10⁵" for a power of ten from 10⁴ on, else all its digits.
fn format_count(n: u64) -> String {
    let exp = (n as f64).log10().round() as u32;
    if n >= 10_000 && 10u64.checked_pow(exp) == Some(n) {
        format!("10{}", superscript(exp as i32))
    } else {
        n.to_string()
    }
}

/// A tick label of a linear axis: "1000", "0.5", never "1000.0" or float noise.
fn linear_tick(v: f64) -> String {
    if v.abs() < 1e-9 {
        return "0".into();
    }
    format_number(v, 6)
}

/// The restitution law in words and symbols, for titles.
fn law_label(law: &Law) -> String {
    let n = |v: f64| format_number(v, 6);
    match *law {
        Law::Elastic => "elastic disks, ε = 1".into(),
        Law::Constant { eps, tc: None } => format!("constant ε = {}", n(eps)),
        Law::Constant { eps, tc: Some(tc) } => {
            format!("constant ε = {}, TC model with t_c = {}", n(eps), n(tc))
        }
        Law::Step { eps_star, g_star } => {
            format!(
                "step law: ε = {} for g > {}, else 1",
                n(eps_star),
                n(g_star)
            )
        }
        Law::Viscoelastic { beta } => format!("viscoelastic ε(g), β = {}", n(beta)),
    }
}

/// The line every figure carries: N, η, T₀ and the law.
fn params_line(s: &Stats) -> String {
    let c = &s.config;
    format!(
        "N = {} disks, η = {}, T₀ = {}; {}{}",
        format_count(c.n),
        format_number(c.eta, 6),
        format_number(c.t0, 6),
        law_label(&c.restitution),
        // As stats' header says it: a picture of a cut log shows only what it holds.
        if s.complete {
            ""
        } else {
            "  [log NOT complete: what it holds]"
        }
    )
}

// ---------------------------------------------------------------------------------------
// Log axes.

/// A logarithmic axis over [lo, hi] with ticks at powers of ten (or 1-2-5 steps, or
/// every integer multiple, on short ranges) and light grid lines between them; labels
/// as plain numbers on ranges within [0.01, 10⁴], else as powers of ten.
#[derive(Debug, Clone, PartialEq)]
struct LogAxis {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
    light: Vec<f64>,
    plain: bool,
}

impl LogAxis {
    /// The axis over [lo, hi], 0 < lo < hi.
    fn new(lo: f64, hi: f64) -> Self {
        let multiples = |ms: &[f64]| -> Vec<f64> {
            let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
            (d0..=d1)
                .flat_map(|d| ms.iter().map(move |m| m * 10f64.powi(d)))
                .filter(|&v| v >= lo * (1.0 - 1e-12) && v <= hi * (1.0 + 1e-12))
                .collect()
        };
        let decades = multiples(&[1.0]);
        let steps = multiples(&[1.0, 2.0, 5.0]);
        let all = multiples(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        let mut ticks = if decades.len() >= 3 {
            decades
        } else if steps.len() >= 3 {
            steps
        } else {
            all.clone()
        };
        if ticks.len() > 10 {
            let every = ticks.len().div_ceil(8);
            ticks = ticks.into_iter().step_by(every).collect();
        }
        let light = all.into_iter().filter(|v| !ticks.contains(v)).collect();
        LogAxis {
            lo,
            hi,
            ticks,
            light,
            plain: lo >= 0.01 * (1.0 - 1e-9) && hi <= 1e4 * (1.0 + 1e-9),
        }
    }

    /// The range of positive `values`, widened by a factor `pad` each way (1e-3 … 1 if
    /// there is none).
    fn around(values: impl Iterator<Item = f64>, pad: f64) -> Self {
        let (lo, hi) = positive_range(values).unwrap_or((1e-3, 1.0));
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo / 2.0, hi * 2.0)
        };
        LogAxis::new(lo / pad, hi * pad)
    }

    /// The plotters coordinate of the axis, with its ticks.
    fn coord(&self) -> WithKeyPoints<LogCoord<f64>> {
        (self.lo..self.hi)
            .log_scale()
            .with_key_points(self.ticks.clone())
            .with_light_points(self.light.clone())
    }

    /// The label of the tick at `v`.
    fn label(&self, v: f64) -> String {
        if self.plain {
            return format_number(v, 3);
        }
        let exp = v.log10().floor() as i32;
        let mantissa = v / 10f64.powi(exp);
        if (mantissa - 1.0).abs() < 1e-6 {
            format!("10{}", superscript(exp))
        } else {
            format!("{}×10{}", format_number(mantissa, 2), superscript(exp))
        }
    }
}

/// Smallest and largest positive finite value, if any.
fn positive_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

// ---------------------------------------------------------------------------------------
// Writing files.

/// The hidden name a file is written under until it is complete: `.NAME.partial.EXT`
/// beside `path`. Hidden, so that no `*.png` glob (a movie encoder's, say) picks up a
/// file a killed run left behind; not `NAME.EXT.partial`, because the PNG encoder
/// chooses its format from the extension.
pub fn partial_path(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!(".{stem}.partial.{}", ext.to_string_lossy()),
        None => format!(".{stem}.partial"),
    };
    path.with_file_name(name)
}

/// Moves the complete `partial` to `path` if `written` succeeded; else (or if the rename
/// fails) removes it and returns the error, named by the final path.
fn commit(path: &Path, partial: &Path, written: std::io::Result<()>) -> Result<()> {
    match written.and_then(|()| std::fs::rename(partial, path)) {
        Ok(()) => Ok(()),
        Err(error) => {
            let _ = std::fs::remove_file(partial);
            Err(Error::Io {
                path: path.to_path_buf(),
                error,
            })
        }
    }
}

/// A drawing failure (plotters' text, made one line) as an error about `path`.
fn draw_error(path: &Path, message: String) -> Error {
    Error::Io {
        path: path.to_path_buf(),
        error: std::io::Error::other(message),
    }
}

/// The outcome of drawing: plotters' errors as one line of text.
type Drawn = std::result::Result<(), String>;

/// One line of an error's text.
fn one_line(e: impl std::fmt::Display) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// The operating-system error behind a failed PNG save. plotters gives the image
/// encoder's error only as its Debug text, with no `source()`: `… Os { code: 28, … }`,
/// or, from the PNG encoder, `… Custom { kind: Other, error: "File too large (os error
/// 27)" }`; the errno in it is the error.
fn save_error(debug: &str) -> std::io::Error {
    let number_after = |key: &str| {
        let rest = debug.split(key).nth(1)?;
        rest.split(|c: char| !c.is_ascii_digit())
            .next()?
            .parse::<i32>()
            .ok()
    };
    match number_after("code: ").or_else(|| number_after("os error ")) {
        Some(code) => std::io::Error::from_raw_os_error(code),
        None => std::io::Error::other(format!("cannot encode the PNG: {}", one_line(debug))),
    }
}

/// Checks that the PNG at `path` ends with its IEND chunk. The encoder drops the errors
/// of its last writes (they happen when its writers are dropped), so a picture cut short
/// by a full disk can look written.
fn check_png_end(path: &Path) -> std::io::Result<()> {
    const IEND: [u8; 12] = [0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xAE, 0x42, 0x60, 0x82];
    let mut file = std::fs::File::open(path)?;
    if file.metadata()?.len() >= 12 {
        file.seek(SeekFrom::End(-12))?;
        let mut tail = [0u8; 12];
        file.read_exact(&mut tail)?;
        if tail == IEND {
            return Ok(());
        }
    }
    Err(std::io::Error::other(
        "the picture was cut short while it was written (is the disk full?)",
    ))
}

/// Writes the RGB pixels `buf` of size `dims` as a PNG at `path`, through its partial
/// name.
fn save_png(path: &Path, buf: &[u8], dims: (u32, u32)) -> Result<()> {
    let partial = partial_path(path);
    let saved = {
        let mut backend = BitMapBackend::new(&partial, dims);
        let r = backend
            .blit_bitmap((0, 0), dims, buf)
            .and_then(|()| backend.present());
        r.map_err(|e| format!("{e:?}"))
        // If the save failed, the backend's Drop tries once more; the partial file is
        // removed below either way.
    };
    let written = saved
        .map_err(|debug| save_error(&debug))
        .and_then(|()| check_png_end(&partial));
    commit(path, &partial, written)
}

/// Draws a PNG of size `dims` with `draw`, in memory, and writes it to `path`.
fn write_png(
    path: &Path,
    dims: (u32, u32),
    draw: impl FnOnce(&Area<BitMapBackend<'_>>) -> Drawn,
) -> Result<()> {
    let buf = paint(path, dims, draw)?;
    save_png(path, &buf, dims)
}

/// The pixels (RGB) of a picture of size `dims` drawn by `draw`, for the file `path`
/// (named in errors).
fn paint(
    path: &Path,
    dims: (u32, u32),
    draw: impl FnOnce(&Area<BitMapBackend<'_>>) -> Drawn,
) -> Result<Vec<u8>> {
    let mut buf = vec![255u8; dims.0 as usize * dims.1 as usize * 3];
    {
        let area = BitMapBackend::with_buffer(&mut buf, dims).into_drawing_area();
        draw(&area).map_err(|m| draw_error(path, m))?;
    }
    Ok(buf)
}

/// Draws an SVG of size `dims` with `draw`, in memory, and writes it to `path`.
fn write_svg(
    path: &Path,
    dims: (u32, u32),
    draw: impl FnOnce(&Area<SVGBackend<'_>>) -> Drawn,
) -> Result<()> {
    let mut text = String::new();
    {
        let area = SVGBackend::with_string(&mut text, dims).into_drawing_area();
        draw(&area).map_err(|m| draw_error(path, m))?;
        area.present().map_err(|e| draw_error(path, one_line(e)))?;
    }
    let partial = partial_path(path);
    let written = std::fs::write(&partial, text.as_bytes());
    commit(path, &partial, written)
}

// ---------------------------------------------------------------------------------------
// Drawing helpers.

type Area<DB> = DrawingArea<DB, Shift>;

/// The label font at `px` pixels.
fn font(px: u32) -> TextStyle<'static> {
    TextStyle::from(("sans-serif", px).into_font())
}

/// Height of a title band of `lines` lines at `font` pixels (the first line larger).
fn title_height(lines: usize, font: u32) -> u32 {
    let first = font * 5 / 4;
    font / 2 + first * 4 / 3 + (lines.saturating_sub(1) as u32) * font * 4 / 3
}

/// Draws `lines` centred at the top of `area` (the first larger, the others at `font`;
/// a line too wide for the area in a smaller font) and returns the area below them.
fn title_band<DB: DrawingBackend>(
    area: &Area<DB>,
    lines: &[&str],
    font_px: u32,
) -> std::result::Result<Area<DB>, String> {
    let (band, rest) = area.split_vertically(title_height(lines.len(), font_px));
    let width = band.dim_in_pixel().0;
    let centre = width as i32 / 2;
    let mut y = (font_px / 2) as i32;
    for (k, line) in lines.iter().enumerate() {
        let px = if k == 0 { font_px * 5 / 4 } else { font_px };
        let (text_width, _) = band.estimate_text_size(line, &font(px)).map_err(one_line)?;
        let room = width.saturating_sub(8).max(1);
        let fitted = if text_width > room {
            (px * room / text_width).max(8)
        } else {
            px
        };
        let style = font(fitted).pos(Pos::new(HPos::Center, VPos::Top));
        band.draw(&Text::new(line.to_string(), (centre, y), style))
            .map_err(one_line)?;
        y += (px * 4 / 3) as i32;
    }
    Ok(rest)
}

/// The colour of scaled speed `c` = |v|/v_T: the plasma colour map (Smith & van der
/// Walt, matplotlib) from 0 to 0.8 of its length, so that its fast end, orange, still
/// shows on white; over [0, [`SPEED_SCALE_MAX`]], clamped.
fn speed_colour(c: f64) -> RGBColor {
    const PLASMA: [(f64, f64, f64); 9] = [
        (13.0, 8.0, 135.0),
        (65.0, 4.0, 157.0),
        (106.0, 0.0, 168.0),
        (143.0, 13.0, 164.0),
        (177.0, 42.0, 144.0),
        (204.0, 71.0, 120.0),
        (225.0, 100.0, 98.0),
        (242.0, 132.0, 75.0),
        (252.0, 166.0, 54.0),
    ];
    let u = if c.is_finite() {
        (c / SPEED_SCALE_MAX).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = u * (PLASMA.len() - 1) as f64;
    let k = (x.floor() as usize).min(PLASMA.len() - 2);
    let f = x - k as f64;
    let (a, b) = (PLASMA[k], PLASMA[k + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// The ticks of the colour scale.
fn speed_ticks() -> Vec<f64> {
    (0..=5).map(|k| k as f64 * SPEED_SCALE_MAX / 5.0).collect()
}

/// The label of a colour-scale tick: the last one says it includes all faster disks.
fn speed_tick_label(c: f64) -> String {
    if c >= SPEED_SCALE_MAX {
        format!("≥ {}", linear_tick(c))
    } else {
        linear_tick(c)
    }
}

/// A vertical colour bar of the speed scale, `length` pixels tall from `(x, y)` (its
/// top), with tick labels on its right and the quantity's name beside them.
fn colour_bar_vertical<DB: DrawingBackend>(
    area: &Area<DB>,
    (x, y): (i32, i32),
    length: u32,
    font_px: u32,
) -> Drawn {
    let width = font_px as i32;
    for k in 0..length as i32 {
        let c = SPEED_SCALE_MAX * (length as f64 - k as f64 - 0.5) / length as f64;
        let row = Rectangle::new(
            [(x, y + k), (x + width, y + k + 1)],
            speed_colour(c).filled(),
        );
        area.draw(&row).map_err(one_line)?;
    }
    let frame = Rectangle::new(
        [(x, y), (x + width, y + length as i32)],
        BLACK.stroke_width(1),
    );
    area.draw(&frame).map_err(one_line)?;
    let style = font(font_px).pos(Pos::new(HPos::Left, VPos::Center));
    for c in speed_ticks() {
        let py = y + ((1.0 - c / SPEED_SCALE_MAX) * length as f64).round() as i32;
        let tick = PathElement::new([(x + width * 2 / 3, py), (x + width, py)], BLACK);
        area.draw(&tick).map_err(one_line)?;
        let label = Text::new(speed_tick_label(c), (x + width + 6, py), style.clone());
        area.draw(&label).map_err(one_line)?;
    }
    let name = font(font_px)
        .transform(FontTransform::Rotate270)
        .pos(Pos::new(HPos::Center, VPos::Top));
    let at = (x + width * 5, y + length as i32 / 2);
    area.draw(&Text::new(COLOUR_BAR_NAME.to_string(), at, name))
        .map_err(one_line)?;
    Ok(())
}

/// A horizontal colour bar of the speed scale, `length` pixels wide from `(x, y)` (its
/// top left), with tick labels below and the quantity's name on its left.
fn colour_bar_horizontal<DB: DrawingBackend>(
    area: &Area<DB>,
    (x, y): (i32, i32),
    length: u32,
    font_px: u32,
) -> Drawn {
    let height = font_px as i32;
    for k in 0..length as i32 {
        let c = SPEED_SCALE_MAX * (k as f64 + 0.5) / length as f64;
        let col = Rectangle::new(
            [(x + k, y), (x + k + 1, y + height)],
            speed_colour(c).filled(),
        );
        area.draw(&col).map_err(one_line)?;
    }
    let frame = Rectangle::new(
        [(x, y), (x + length as i32, y + height)],
        BLACK.stroke_width(1),
    );
    area.draw(&frame).map_err(one_line)?;
    let style = font(font_px).pos(Pos::new(HPos::Center, VPos::Top));
    for c in speed_ticks() {
        let px = x + (c / SPEED_SCALE_MAX * length as f64).round() as i32;
        let tick = PathElement::new([(px, y + height / 3), (px, y + height)], BLACK);
        area.draw(&tick).map_err(one_line)?;
        let label = Text::new(speed_tick_label(c), (px, y + height + 4), style.clone());
        area.draw(&label).map_err(one_line)?;
    }
    let name = font(font_px).pos(Pos::new(HPos::Right, VPos::Center));
    let at = (x - font_px as i32 / 2, y + height / 2);
    area.draw(&Text::new(COLOUR_BAR_NAME.to_string(), at, name))
        .map_err(one_line)?;
    Ok(())
}

/// The colour bars' name of the quantity.
const COLOUR_BAR_NAME: &str = "speed |v| / v_T";

// ---------------------------------------------------------------------------------------
// The disks.

/// What every picture of one log shares: the box, the disks, the title line.
struct Scene {
    /// Box side L.
    l: f64,
    /// Disk diameter σ.
    sigma: f64,
    /// Initial temperature T₀.
    t0: f64,
    /// Number of disks.
    n: u64,
    /// N, η, T₀ and the law, for titles.
    params: String,
}

impl Scene {
    /// The scene of the run of `stats`.
    fn new(stats: &Stats) -> Self {
        let c = &stats.config;
        Scene {
            l: crate::physics::theory::box_length(c.n, c.eta, c.sigma),
            sigma: c.sigma,
            t0: c.t0,
            n: c.n,
            params: params_line(stats),
        }
    }

    /// Collisions per particle of a state after `collisions` collisions.
    fn cpp(&self, collisions: u64) -> f64 {
        2.0 * collisions as f64 / self.n as f64
    }

    /// "T/T₀ = …" of the state `snap` of disks of mass `mass`: T = m⟨v²⟩/2 in 2D.
    fn temperature_text(&self, snap: &Snapshot, mass: f64) -> String {
        let t = 0.5 * mass * mean_square_speed(snap);
        if self.t0 > 0.0 {
            format!("T/T₀ = {}", format_number(t / self.t0, 3))
        } else {
            format!("T = {}", format_number(t, 3))
        }
    }
}

/// ⟨v²⟩ over the disks of `snap`; the thermal speed is v_T = √(2T/m) = √⟨v²⟩ in 2D.
fn mean_square_speed(snap: &Snapshot) -> f64 {
    let sum: f64 = snap
        .vx
        .iter()
        .zip(&snap.vy)
        .map(|(a, b)| a * a + b * b)
        .sum();
    sum / snap.vx.len().max(1) as f64
}

/// The position `(x, y)` of a disk of radius `r` in the periodic box of side `l`, and
/// its images across the edges it overlaps.
fn periodic_images(x: f64, y: f64, r: f64, l: f64) -> impl Iterator<Item = (f64, f64)> {
    let shifts = |v: f64| {
        [
            Some(v),
            (v < r).then_some(v + l),
            (v > l - r).then_some(v - l),
        ]
    };
    let ys = shifts(y);
    shifts(x)
        .into_iter()
        .flatten()
        .flat_map(move |a| ys.into_iter().flatten().map(move |b| (a, b)))
}

/// The disks of `snap` to scale in a `side` × `side` RGB picture (y up), coloured by
/// scaled speed, with their periodic images where they cross an edge; disks smaller
/// than a pixel are one pixel.
fn disk_pixels(snap: &Snapshot, scene: &Scene, side: u32) -> std::result::Result<Vec<u8>, String> {
    let mut buf = vec![255u8; side as usize * side as usize * 3];
    {
        let area = BitMapBackend::with_buffer(&mut buf, (side, side)).into_drawing_area();
        let (l, scale) = (scene.l, side as f64 / scene.l);
        let radius = 0.5 * scene.sigma * scale;
        let vt = mean_square_speed(snap).sqrt();
        let last = side as i32 - 1;
        for k in 0..snap.x.len() {
            let speed = (snap.vx[k] * snap.vx[k] + snap.vy[k] * snap.vy[k]).sqrt();
            let colour = speed_colour(if vt > 0.0 { speed / vt } else { 0.0 });
            if radius < 0.75 {
                let px = ((snap.x[k] * scale) as i32).clamp(0, last);
                let py = (((l - snap.y[k]) * scale) as i32).clamp(0, last);
                area.draw_pixel((px, py), &colour).map_err(one_line)?;
                continue;
            }
            for (x, y) in periodic_images(snap.x[k], snap.y[k], 0.5 * scene.sigma, l) {
                let centre = ((x * scale).round() as i32, ((l - y) * scale).round() as i32);
                let disk = Circle::new(centre, radius.round() as i32, colour.filled());
                area.draw(&disk).map_err(one_line)?;
            }
        }
    }
    Ok(buf)
}

/// Pixel layout of one picture: the box `size` pixels square, with the title above, the
/// axes left and below and the colour bar on the right.
#[derive(Debug, Clone, Copy)]
struct PictureLayout {
    size: u32,
    font: u32,
}

impl PictureLayout {
    /// The layout of a box `size` pixels wide.
    fn new(size: u32) -> Self {
        PictureLayout {
            size,
            font: (size / 40).clamp(12, 26),
        }
    }
    /// The title band (two lines).
    fn title(&self) -> u32 {
        title_height(2, self.font)
    }
    /// Left of the box: tick labels and the axis name.
    fn left(&self) -> u32 {
        self.font * 5
    }
    /// Below the box: tick labels and the axis name.
    fn bottom(&self) -> u32 {
        self.font * 3
    }
    /// Above the box, room for the top tick label.
    fn top(&self) -> u32 {
        self.font
    }
    /// Right of the box, room for the last tick label.
    fn right(&self) -> u32 {
        self.font * 2
    }
    /// The colour bar's column.
    fn bar(&self) -> u32 {
        self.font * 7
    }
    /// Tick labels per axis, at most: fewer on small pictures, so that they do not touch.
    fn ticks(&self) -> usize {
        (self.size as usize / 80).clamp(3, 6)
    }
    /// The margin at the left and bottom edges.
    fn pad(&self) -> u32 {
        self.font / 2
    }
    /// Width of the part with the axes.
    fn chart_width(&self) -> u32 {
        self.pad() + self.left() + self.size + self.right()
    }
    /// Width and height of the picture before they are made even.
    fn odd_dims(&self) -> (u32, u32) {
        (
            self.chart_width() + self.bar(),
            self.title() + self.top() + self.size + self.bottom() + self.pad(),
        )
    }
    /// The pixels added to make width and height even (as video encoders want them).
    fn evening(&self) -> (u32, u32) {
        let (w, h) = self.odd_dims();
        (w % 2, h % 2)
    }
    /// Width and height of the picture, both even.
    fn dims(&self) -> (u32, u32) {
        let ((w, h), (dw, dh)) = (self.odd_dims(), self.evening());
        (w + dw, h + dh)
    }
}

/// Draws one picture: the disks `pixels` (from [`disk_pixels`]) with x and y axes in
/// units of σ, the `heading` and the scene's parameters above, the colour bar right.
fn draw_picture(
    area: &Area<BitMapBackend<'_>>,
    pixels: &[u8],
    scene: &Scene,
    heading: &str,
    layout: PictureLayout,
) -> Drawn {
    let e = one_line;
    area.fill(&WHITE).map_err(e)?;
    let body = title_band(area, &[heading, &scene.params], layout.font)?;
    let (chart_area, bar_area) = body.split_horizontally(layout.chart_width());
    let l = scene.l;
    let mut chart = ChartBuilder::on(&chart_area)
        .margin_top(layout.top())
        .margin_right(layout.right())
        .margin_left(layout.pad())
        .margin_bottom(layout.pad() + layout.evening().1)
        .x_label_area_size(layout.bottom())
        .y_label_area_size(layout.left())
        .build_cartesian_2d(0.0..l, 0.0..l)
        .map_err(e)?;
    let image = BitMapElement::with_ref((0.0, l), (layout.size, layout.size), pixels)
        .ok_or("the picture of the disks has the wrong size")?;
    chart.plotting_area().draw(&image).map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x / σ")
        .y_desc("y / σ")
        .x_labels(layout.ticks())
        .y_labels(layout.ticks())
        .label_style(font(layout.font))
        .axis_desc_style(font(layout.font))
        .x_label_formatter(&|v| linear_tick(*v))
        .y_label_formatter(&|v| linear_tick(*v))
        .draw()
        .map_err(e)?;
    let frame = Rectangle::new([(0.0, 0.0), (l, l)], BLACK.stroke_width(1));
    chart.plotting_area().draw(&frame).map_err(e)?;
    let at = (layout.font as i32, layout.top() as i32);
    colour_bar_vertical(&bar_area, at, layout.size, layout.font)
}

/// Pixel layout of the montage: `cols` × `rows` tiles, each a caption above a box
/// `tile` pixels square, a title band above them and a band below with the scale bar
/// and the colour bar.
#[derive(Debug, Clone, Copy)]
struct MontageLayout {
    tile: u32,
    font: u32,
    gap: u32,
    cols: u32,
    rows: u32,
    slots: u32,
}

impl MontageLayout {
    /// The layout of `tiles` tiles for pictures of side `size`.
    fn new(size: u32, tiles: usize) -> Self {
        let tile = (size / 2).clamp(200, 600);
        let cols = (tiles as f64).sqrt().ceil().max(1.0) as u32;
        MontageLayout {
            tile,
            font: (tile / 24).clamp(12, 22),
            gap: (tile / 40).max(6),
            cols,
            rows: (tiles as u32).div_ceil(cols).max(1),
            slots: tiles as u32,
        }
    }
    /// The caption above each tile.
    fn caption(&self) -> u32 {
        self.font * 3 / 2 + 4
    }
    /// The title band.
    fn title(&self) -> u32 {
        title_height(2, self.font)
    }
    /// The band below the tiles: the scale bar and the colour bar.
    fn footer(&self) -> u32 {
        self.font * 7 / 2
    }
    /// Where the colour bar goes in the band below the tiles, given where the scale
    /// bar's label ends (`label_end`) and the width of the bar's name (drawn on its
    /// left): its left end and its length. On the right, shortened if need be (to no
    /// less than its tick labels take) to keep its name two font sizes clear of the
    /// label.
    fn colour_bar_place(&self, label_end: i32, name_w: u32) -> (i32, u32) {
        let w = self.dims().0;
        let font = self.font as i32;
        let right = (w - self.gap - 2 * self.font) as i32;
        let room = right - (label_end + 2 * font) - name_w as i32 - font / 2;
        let length = ((w / 3).min(400) as i32).min(room).max(font * 10);
        (right - length, length as u32)
    }
    /// Width and height of the montage.
    fn dims(&self) -> (u32, u32) {
        let cell_h = self.caption() + self.tile + self.gap;
        (
            self.gap + self.cols * (self.tile + self.gap),
            self.title() + self.rows * cell_h + self.footer(),
        )
    }
    /// Top left of tile `k`'s caption.
    fn origin(&self, k: u32) -> (i32, i32) {
        let (col, row) = (k % self.cols, k / self.cols);
        let x = self.gap + col * (self.tile + self.gap);
        let y = self.title() + row * (self.caption() + self.tile + self.gap);
        (x as i32, y as i32)
    }
}

/// A length for a scale bar about a quarter of `l`: 1, 2 or 5 times a power of ten.
fn scale_bar_length(l: f64) -> f64 {
    let target = l / 4.0;
    let decade = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * decade)
        .find(|&v| v <= target)
        .unwrap_or(decade)
}

/// The montage being drawn: its pixels, filled tile by tile as the states come.
struct Montage {
    layout: MontageLayout,
    pixels: Vec<u8>,
}

impl Montage {
    /// An empty montage of `tiles` tiles for pictures of side `size`, with its title,
    /// its empty slots filled grey, its scale bar and its colour bar.
    fn new(scene: &Scene, size: u32, tiles: usize) -> std::result::Result<Self, String> {
        let layout = MontageLayout::new(size, tiles);
        let (w, h) = layout.dims();
        let mut m = Montage {
            layout,
            pixels: vec![255u8; w as usize * h as usize * 3],
        };
        m.draw_frame(scene)?;
        Ok(m)
    }

    /// Title, empty slots, scale bar and colour bar.
    fn draw_frame(&mut self, scene: &Scene) -> Drawn {
        let lay = self.layout;
        let dims = lay.dims();
        let area = BitMapBackend::with_buffer(&mut self.pixels, dims).into_drawing_area();
        let heading = format!(
            "The disks to scale in the periodic box of side L = {} σ, coloured by speed",
            format_number(scene.l, 4)
        );
        title_band(&area, &[&heading, &scene.params], lay.font)?;
        for k in lay.slots..lay.cols * lay.rows {
            let (x, y) = lay.origin(k);
            let t = lay.tile as i32;
            let bottom = y + lay.caption() as i32 + t;
            let slot = Rectangle::new([(x, y), (x + t, bottom)], RGBColor(235, 235, 235).filled());
            area.draw(&slot).map_err(one_line)?;
        }
        let y = (dims.1 - lay.footer()) as i32 + lay.font as i32 / 2;
        let bar = scale_bar_length(scene.l);
        let px = (bar / scene.l * lay.tile as f64).round() as i32;
        let x = lay.gap as i32;
        let line = PathElement::new([(x, y + 4), (x + px, y + 4)], BLACK.stroke_width(3));
        area.draw(&line).map_err(one_line)?;
        for end in [x, x + px] {
            let tick = PathElement::new([(end, y), (end, y + 8)], BLACK.stroke_width(2));
            area.draw(&tick).map_err(one_line)?;
        }
        let label = format!("{} σ", format_number(bar, 4));
        let style = font(lay.font).pos(Pos::new(HPos::Left, VPos::Center));
        let (label_w, _) = area.estimate_text_size(&label, &style).map_err(one_line)?;
        area.draw(&Text::new(label, (x + px + 8, y + 4), style))
            .map_err(one_line)?;
        let (name_w, _) = area
            .estimate_text_size(COLOUR_BAR_NAME, &font(lay.font))
            .map_err(one_line)?;
        let label_end = x + px + 8 + label_w as i32;
        let (bar_x, length) = lay.colour_bar_place(label_end, name_w);
        colour_bar_horizontal(&area, (bar_x, y - 2), length, lay.font)
    }

    /// Draws the disks `pixels` (of side `tile`) into tile `k`, under `caption`.
    fn draw_tile(&mut self, k: usize, pixels: &[u8], caption: &str) -> Drawn {
        let lay = self.layout;
        let area = BitMapBackend::with_buffer(&mut self.pixels, lay.dims()).into_drawing_area();
        let (x, y) = lay.origin(k as u32);
        let style = font(lay.font).pos(Pos::new(HPos::Left, VPos::Top));
        area.draw(&Text::new(caption.to_string(), (x, y + 2), style))
            .map_err(one_line)?;
        let top = y + lay.caption() as i32;
        let image = BitMapElement::with_ref((x, top), (lay.tile, lay.tile), pixels)
            .ok_or("the tile has the wrong size")?;
        area.draw(&image).map_err(one_line)?;
        let t = lay.tile as i32;
        let frame = Rectangle::new([(x, top), (x + t, top + t)], BLACK.stroke_width(1));
        area.draw(&frame).map_err(one_line)
    }
}

// ---------------------------------------------------------------------------------------
// Rendering a log.

/// What [`render_log`] wrote.
#[derive(Debug, Clone, Default)]
pub struct Rendered {
    /// Files written: the pictures in time order, the montage, the plots.
    pub files: Vec<PathBuf>,
}

/// Where the pictures go, and what they share.
struct Canvas<'a> {
    dir: &'a Path,
    scene: Scene,
    mass: f64,
    size: u32,
    /// The montage of two tiles or more (none: no tiles, or one, whose montage is
    /// that state's picture, since a tile of a montage's size has no room for its
    /// title).
    montage: Option<Montage>,
    /// The one tile's montage, once written.
    montage_copy: Option<PathBuf>,
    written: Vec<(usize, PathBuf)>,
}

impl Canvas<'_> {
    /// Draws picture number `k` of the plan, the state `snap`, to its file and to its
    /// montage tile.
    fn draw(&mut self, k: usize, picture: &Picture, snap: &Snapshot) -> Result<()> {
        let cpp = format_number(self.scene.cpp(snap.collisions), 5);
        let t = format_number(snap.time, 5);
        let temperature = self.scene.temperature_text(snap, self.mass);
        let (heading, caption) = match picture.source {
            Source::Snapshot(index) => (
                format!("2C/N = {cpp}, t = {t}, {temperature} (snapshot {index})"),
                format!("2C/N = {cpp}, t = {t}"),
            ),
            Source::Time(_) => (
                format!("t = {t} (rebuilt from the log), 2C/N = {cpp}, {temperature}"),
                format!("t = {t}, 2C/N = {cpp} (rebuilt)"),
            ),
        };
        let path = self.dir.join(&picture.file);
        let pixels = disk_pixels(snap, &self.scene, self.size).map_err(|m| draw_error(&path, m))?;
        let layout = PictureLayout::new(self.size);
        let scene = &self.scene;
        let image = paint(&path, layout.dims(), |area| {
            draw_picture(area, &pixels, scene, &heading, layout)
        })?;
        save_png(&path, &image, layout.dims())?;
        self.written.push((k, path));
        if picture.tile.is_some() && self.montage.is_none() {
            // The plan's one tile: the montage is this picture.
            let copy = self.dir.join("montage.png");
            save_png(&copy, &image, layout.dims())?;
            self.montage_copy = Some(copy);
        }
        if let (Some(tile), Some(montage)) = (picture.tile, self.montage.as_mut()) {
            let side = montage.layout.tile;
            let montage_path = self.dir.join("montage.png");
            disk_pixels(snap, &self.scene, side)
                .and_then(|pixels| montage.draw_tile(tile, &pixels, &caption))
                .map_err(|m| draw_error(&montage_path, m))?;
        }
        Ok(())
    }
}

/// Draws what `plan` (from [`plan_render`]) chose from the log at `path`, whose
/// statistics are `stats`, into `dir` (created if missing): a picture of each state
/// (box `size` pixels wide), the montage, and the plots of temperature, velocity and
/// clustering as PNG and SVG. Snapshots are read in one pass; each rebuilt state is one
/// more pass up to its time.
pub fn render_log(
    path: &Path,
    stats: &Stats,
    dir: &Path,
    plan: &Plan,
    size: u32,
) -> Result<Rendered> {
    ensure_font()?;
    crate::output::make_dir(dir, "out")?;
    let scene = Scene::new(stats);
    let montage = match plan.tiles {
        0 | 1 => None,
        tiles => Some(
            Montage::new(&scene, size, tiles)
                .map_err(|m| draw_error(&dir.join("montage.png"), m))?,
        ),
    };
    let mut canvas = Canvas {
        dir,
        scene,
        mass: stats.config.mass,
        size,
        montage,
        montage_copy: None,
        written: Vec::new(),
    };
    draw_snapshots(path, plan, &mut canvas)?;
    let rebuilt = draw_states(path, &stats.config, plan, &mut canvas)?;
    canvas.written.sort_by_key(|(k, _)| *k);
    let mut out = Rendered {
        files: canvas.written.into_iter().map(|(_, p)| p).collect(),
    };
    if let Some(m) = canvas.montage {
        let montage_path = dir.join("montage.png");
        save_png(&montage_path, &m.pixels, m.layout.dims())?;
        out.files.push(montage_path);
    }
    out.files.extend(canvas.montage_copy);
    if rebuilt.is_empty() {
        write_plots(stats, &plan.velocity, dir, &mut out)?;
    } else {
        let (merged, velocity) = with_rebuilt(stats, &plan.velocity, rebuilt);
        write_plots(&merged, &velocity, dir, &mut out)?;
    }
    Ok(out)
}

/// Draws the plan's recorded snapshots, in one pass over the log.
fn draw_snapshots(path: &Path, plan: &Plan, canvas: &mut Canvas) -> Result<()> {
    let wanted: Vec<(usize, &Picture, u64)> = plan
        .pictures
        .iter()
        .enumerate()
        .filter_map(|(k, p)| match p.source {
            Source::Snapshot(index) => Some((k, p, index)),
            Source::Time(_) => None,
        })
        .collect();
    if wanted.is_empty() {
        return Ok(());
    }
    let mut done = 0;
    read_log(path, |msg| {
        if msg.topic != Topic::Snapshots {
            return Ok(Flow::Continue);
        }
        let snap = msg.snapshot().map_err(|m| Error::bad_log(path, m))?;
        if let Some(&(k, picture, _)) = wanted.iter().find(|w| w.2 == snap.index) {
            canvas.draw(k, picture, &snap)?;
            done += 1;
        }
        Ok(if done == wanted.len() {
            Flow::Stop
        } else {
            Flow::Continue
        })
    })?;
    Ok(())
}

/// Rebuilds and draws the plan's states at chosen times, one pass of the log each; gives
/// their statistics (with the options `granlog render` computes the snapshots' with), for
/// the plots.
fn draw_states(
    path: &Path,
    config: &Config,
    plan: &Plan,
    canvas: &mut Canvas,
) -> Result<Vec<SnapshotStats>> {
    let mut rebuilt = Vec::new();
    let options = crate::analysis::stats::StatsOptions::default();
    for (k, picture) in plan.pictures.iter().enumerate() {
        if let Source::Time(t) = picture.source {
            let (_, snap) = crate::analysis::replay::state_at(path, t)?;
            canvas.draw(k, picture, &snap)?;
            rebuilt.push(crate::analysis::stats::rebuilt_state_stats(
                config, &snap, &options,
            ));
        }
    }
    Ok(rebuilt)
}

/// Writes the three plots, each as PNG (at twice the nominal size, see [`Px`]) and SVG.
/// Draws one plot twice, as `DIR/NAME.png` (at [`PNG_SCALE`]) and `DIR/NAME.svg`, of
/// the nominal size `size`: `draw` is called with the drawing area and the pixel scale
/// (a macro: the two backends are two types). Gives the two paths.
macro_rules! png_and_svg {
    ($dir:expr, $name:expr, $size:expr, |$area:ident, $px:ident| $draw:expr) => {{
        let mut files: Vec<PathBuf> = Vec::new();
        for ext in ["png", "svg"] {
            let $px = if ext == "png" { Px(PNG_SCALE) } else { Px(1) };
            let p = $dir.join(format!("{}.{ext}", $name));
            let dims = $px.dims($size);
            match $px.0 {
                1 => write_svg(&p, dims, |$area| $draw),
                _ => write_png(&p, dims, |$area| $draw),
            }?;
            files.push(p);
        }
        files
    }};
}

/// The plots of `stats`, the velocity plot of the states `chosen` (indices into
/// `stats.snapshots`).
fn write_plots(stats: &Stats, chosen: &[usize], dir: &Path, out: &mut Rendered) -> Result<()> {
    let temperature = png_and_svg!(dir, "temperature", TEMPERATURE_SIZE, |a, px| {
        plot_temperature(a, stats, px)
    });
    let velocity = png_and_svg!(dir, "velocity", VELOCITY_SIZE, |a, px| plot_velocity(
        a, stats, chosen, px
    ));
    let clustering = png_and_svg!(dir, "clustering", CLUSTERING_SIZE, |a, px| plot_clustering(
        a, stats, px
    ));
    // In the order they were always listed: the PNGs, then the SVGs.
    for k in 0..2 {
        out.files
            .extend([&temperature[k], &velocity[k], &clustering[k]].map(|p| p.clone()));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Plots.

/// The PNG plots are drawn at this multiple of their nominal size: plotters' text
/// drops each glyph's left side bearing, which at 14–18 pixels merges letters ("cl"
/// reads as "d"); at twice the size the text is sharp, and fit for print.
pub const PNG_SCALE: u32 = 2;

/// Pixel sizes of a plot: the nominal layout times the factor (see [`PNG_SCALE`]).
#[derive(Debug, Clone, Copy)]
struct Px(u32);

impl Px {
    /// `v` nominal pixels.
    fn n(self, v: u32) -> u32 {
        v * self.0
    }
    /// `v` nominal pixels, signed.
    fn i(self, v: i32) -> i32 {
        v * self.0 as i32
    }
    /// A nominal size.
    fn dims(self, (w, h): (u32, u32)) -> (u32, u32) {
        (self.n(w), self.n(h))
    }
    /// The plot fonts: title band, axis names, tick labels, legend.
    fn fonts(self) -> (u32, u32, u32, u32) {
        let (a, b, c, d) = PLOT_FONTS;
        (self.n(a), self.n(b), self.n(c), self.n(d))
    }
}

/// Draws a plot's title and subtitle lines in `area` and returns the area below.
fn plot_title<DB: DrawingBackend>(
    area: &Area<DB>,
    lines: &[&str],
    px: Px,
) -> std::result::Result<Area<DB>, String> {
    let (band, _, _, _) = px.fonts();
    area.fill(&WHITE).map_err(one_line)?;
    title_band(area, lines, band)
}

/// Picks one theory curve out of a temperature point.
type TheoryCurve = fn(&crate::analysis::stats::TemperaturePoint) -> Option<f64>;

/// T(t) of the run on log–log axes, beside Haff's law and, for the step law, its ODE and
/// late-time solution.
fn plot_temperature<DB: DrawingBackend>(area: &Area<DB>, s: &Stats, px: Px) -> Drawn {
    let e = one_line;
    let (_, _, _, legend) = px.fonts();
    let params = params_line(s);
    let body = plot_title(area, &["Temperature against time", &params], px)?;
    let pts: Vec<_> = s.temperature.iter().filter(|p| p.t > 0.0).collect();
    let x = LogAxis::around(pts.iter().map(|p| p.t), 1.5);
    let values = pts
        .iter()
        .flat_map(|p| [Some(p.temperature), p.ode, p.late_time]);
    let y = LogAxis::around(values.flatten(), 1.5);
    let mut chart = temperature_chart(&body, &x, &y, px)?;
    // The simulation first and thick, the theory dashed over it: where they agree the
    // dashes lie on the black line.
    chart
        .draw_series(LineSeries::new(
            pts.iter().map(|p| (p.t, p.temperature)),
            BLACK.stroke_width(px.n(3)),
        ))
        .map_err(e)?;
    let mut entries = vec![(Swatch::Line(BLACK), "simulation (granlog)".to_string())];
    let haff = match s.haff_rate {
        Some(rate) => format!("Haff’s law, 1/τ_H = {}", format_number(rate, 4)),
        None => "Haff’s law".to_string(),
    };
    // The ODE inside the black line, Haff's law dashed over both.
    let curves: [(String, Swatch, TheoryCurve); 3] = [
        ("step-law ODE".into(), Swatch::Line(PALETTE[0]), |p| p.ode),
        (haff, Swatch::Dash(PALETTE[1], 10, 8), |p| p.haff),
        (
            "its late-time solution (Lambert W)".into(),
            Swatch::Dash(PALETTE[2], 4, 4),
            |p| p.late_time,
        ),
    ];
    for (name, swatch, get) in curves {
        let line: Vec<(f64, f64)> = pts
            .iter()
            .filter_map(|p| get(p).map(|v| (p.t, v)))
            .filter(|&(_, v)| v >= y.lo && v <= y.hi)
            .collect();
        if !line.is_empty() {
            draw_curve(&mut chart, line, swatch, px.n(2), px)?;
            entries.push((swatch, name));
        }
    }
    // Lower left: T falls from T₀ at the top left, so that corner is empty.
    legend_in_corner(area, chart.plotting_area(), &entries, legend, px)
}

/// A log–log chart on `area` over the axes `x` and `y`, their names `descs` and ticks
/// drawn, with `room` nominal pixels at the right and for the x labels.
fn log_log_chart<'a, DB: DrawingBackend>(
    area: &'a Area<DB>,
    (x, y): (&LogAxis, &LogAxis),
    (x_desc, y_desc): (&str, &str),
    (right, x_labels): (u32, u32),
    px: Px,
) -> std::result::Result<LogLogChart<'a, DB>, String> {
    let e = one_line;
    let (_, desc, ticks, _) = px.fonts();
    let mut chart = ChartBuilder::on(area)
        .margin(px.n(12))
        .margin_right(px.n(right))
        .x_label_area_size(px.n(x_labels))
        .y_label_area_size(px.n(80))
        .build_cartesian_2d(x.coord(), y.coord())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(font(ticks))
        .axis_desc_style(font(desc))
        .x_label_formatter(&|v| x.label(*v))
        .y_label_formatter(&|v| y.label(*v))
        .draw()
        .map_err(e)?;
    Ok(chart)
}

/// The log–log chart of T(t) (of one run, or of an ensemble) on `body`.
fn temperature_chart<'a, DB: DrawingBackend>(
    body: &'a Area<DB>,
    x: &LogAxis,
    y: &LogAxis,
    px: Px,
) -> std::result::Result<LogLogChart<'a, DB>, String> {
    log_log_chart(
        body,
        (x, y),
        ("time t  [σ (m/T₀)^½]", "T / T₀"),
        (30, 60),
        px,
    )
}

/// A chart with logarithmic axes.
type LogLogChart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<WithKeyPoints<LogCoord<f64>>, WithKeyPoints<LogCoord<f64>>>>;

/// Draws `points` as the line `swatch` shows, solid or dashed, `width` pixels wide.
fn draw_curve<DB: DrawingBackend>(
    chart: &mut LogLogChart<DB>,
    points: Vec<(f64, f64)>,
    swatch: Swatch,
    width: u32,
    px: Px,
) -> Drawn {
    let drawn = match swatch {
        Swatch::Line(c) | Swatch::LineDot(c) => chart
            .draw_series(LineSeries::new(points, c.stroke_width(width)))
            .map(|_| ()),
        Swatch::Dash(c, dash, gap) => {
            let (dash, gap) = (px.n(dash), px.n(gap));
            let series = DashedLineSeries::new(points, dash, gap, c.stroke_width(width));
            chart.draw_series(series).map(|_| ())
        }
        Swatch::Heading | Swatch::Marker(..) | Swatch::Gap => Ok(()),
    };
    drawn.map_err(one_line)
}

/// Draws a boxed legend of `entries` in the lower left corner of the plotting area
/// `plot`, which lies in `area`.
fn legend_in_corner<DB: DrawingBackend, CT: CoordTranslate>(
    area: &Area<DB>,
    plot: &DrawingArea<DB, CT>,
    entries: &[(Swatch, String)],
    font_px: u32,
    px: Px,
) -> Drawn {
    let (xs, ys) = plot.get_pixel_range();
    let base = area.get_base_pixel();
    let height = legend_height(entries, font_px) + 2 * px.i(8);
    let at = (
        xs.start - base.0 + px.i(10),
        ys.end - base.1 - px.i(10) - height,
    );
    draw_legend(area, at, entries, (font_px, px), true)
}

/// One plotted bin of f(c): centre, value, Poisson error, and the ratio to Maxwell's
/// value with its error.
#[derive(Debug, Clone, Copy, PartialEq)]
struct VelocityPoint {
    c: f64,
    f: f64,
    error: f64,
    ratio: f64,
    ratio_error: f64,
}

/// The bins of one snapshot's f(c) with at least [`MIN_BIN_COUNT`] disks, with Poisson
/// errors: σ_f = f/√count.
fn velocity_points(s: &SnapshotStats) -> Vec<VelocityPoint> {
    s.velocity
        .distribution
        .iter()
        .filter(|b| b.count >= MIN_BIN_COUNT && b.maxwell > 0.0)
        .map(|b| {
            let relative = 1.0 / (b.count as f64).sqrt();
            VelocityPoint {
                c: b.c,
                f: b.f,
                error: b.f * relative,
                ratio: b.f / b.maxwell,
                ratio_error: b.f / b.maxwell * relative,
            }
        })
        .collect()
}

/// A value and its standard error, rounded to two significant digits of the error, with
/// its sign, as in `granlog stats`: "−0.0262 ± 0.0065", "+0.002 ± 0.023".
fn with_error(value: f64, error: f64) -> String {
    if !(error.is_finite() && error > 0.0) {
        return format!("{value:+}").replacen('-', "−", 1);
    }
    let exp = error.log10().floor() as i32;
    let decimals = (1 - exp).max(0) as usize;
    let v = format!("{value:+.decimals$}").replacen('-', "−", 1);
    format!("{v} ± {error:.decimals$}")
}

/// The marker of series `k` at `at`, `px` scaled: filled circle, triangle, square, then
/// the same hollow.
fn marker<'a, DB: DrawingBackend + 'a, C: Clone + 'a>(
    k: usize,
    at: C,
    colour: RGBColor,
    px: Px,
) -> DynElement<'a, DB, C> {
    let style = if k % 6 < 3 {
        colour.filled()
    } else {
        colour.stroke_width(px.n(2))
    };
    let (r, t, q) = (px.i(4), px.i(5), px.i(4));
    match k % 3 {
        0 => (EmptyElement::at(at) + Circle::new((0, 0), r, style)).into_dyn(),
        1 => (EmptyElement::at(at) + TriangleMarker::new((0, 0), t, style)).into_dyn(),
        _ => (EmptyElement::at(at) + Rectangle::new([(-q, -q), (q, q)], style)).into_dyn(),
    }
}

/// A vertical error bar from `lo` to `hi` at `x`, with caps, `px` scaled.
fn error_bar<'a, DB: DrawingBackend + 'a>(
    (x, lo, hi): (f64, f64, f64),
    colour: RGBColor,
    px: Px,
) -> Vec<DynElement<'a, DB, (f64, f64)>> {
    let style = colour.stroke_width(px.n(1));
    let w = px.i(3);
    let cap =
        |y: f64| (EmptyElement::at((x, y)) + PathElement::new([(-w, 0), (w, 0)], style)).into_dyn();
    vec![
        PathElement::new([(x, lo), (x, hi)], style).into_dyn(),
        cap(lo),
        cap(hi),
    ]
}

/// Draws `elements` one by one (plotters' series need elements of one type, and its
/// dynamic elements only with a `'static` backend).
fn draw_all<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    area: &DrawingArea<DB, CT>,
    elements: &[DynElement<'_, DB, (f64, f64)>],
) -> Drawn {
    for element in elements {
        area.draw(element).map_err(one_line)?;
    }
    Ok(())
}

/// How far apart in c the markers of neighbouring series are drawn (bins are 0.1 wide).
const DODGE: f64 = 0.02;

/// The offset in c of series `k` of `n`, centred: −0.02, 0, +0.02 for three.
fn dodge(k: usize, n: usize) -> f64 {
    (k as f64 - (n as f64 - 1.0) / 2.0) * DODGE
}

/// The snapshots of the velocity plot with their plotted bins.
type VelocitySeries<'a> = [(&'a SnapshotStats, Vec<VelocityPoint>)];

/// The velocity distribution f(c) of the `chosen` snapshots against Maxwell's, on a log
/// axis with Poisson error bars, and below it the ratio to Maxwell's on a linear axis.
fn plot_velocity<DB: DrawingBackend>(
    area: &Area<DB>,
    s: &Stats,
    chosen: &[usize],
    px: Px,
) -> Drawn {
    let params = params_line(s);
    let note = format!(
        "error bars: Poisson, ± f/√count; bins with fewer than {MIN_BIN_COUNT} disks not shown; \
         markers offset by up to ±{DODGE} in c to stay apart"
    );
    let title = "Scaled velocity distribution f(c), c = v / v_T";
    let body = plot_title(area, &[title, &params, &note], px)?;
    let (_, h) = body.dim_in_pixel();
    let (upper, lower) = body.split_vertically(h * 64 / 100);
    let series: Vec<(&SnapshotStats, Vec<VelocityPoint>)> = chosen
        .iter()
        .filter_map(|&k| s.snapshots.get(k))
        .map(|sn| (sn, velocity_points(sn)))
        .collect();
    velocity_panel(&upper, &series, px)?;
    ratio_panel(&lower, &series, px)
}

/// The upper panel of [`plot_velocity`]: f(c) on a log axis.
fn velocity_panel<DB: DrawingBackend>(area: &Area<DB>, series: &VelocitySeries, px: Px) -> Drawn {
    let e = one_line;
    let (_, desc, ticks, legend) = px.fonts();
    let c_max = crate::analysis::stats::velocity::C_MAX;
    let lows = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.f - q.error));
    let lo = positive_range(lows).map_or(1e-5, |(lo, _)| 10f64.powf(lo.log10().floor()));
    let highs = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.f + q.error));
    let hi = positive_range(highs).map_or(1.0, |(_, hi)| (1.5 * hi).max(1.0));
    let y = LogAxis::new(lo, hi);
    let mut chart = ChartBuilder::on(area)
        .margin(px.n(12))
        .margin_right(px.n(30))
        .x_label_area_size(px.n(12))
        .y_label_area_size(px.n(80))
        .build_cartesian_2d(0.0..c_max, y.coord())
        .map_err(e)?;
    chart
        .configure_mesh()
        .y_desc("f(c)")
        .label_style(font(ticks))
        .axis_desc_style(font(desc))
        .x_label_formatter(&|_| String::new())
        .y_label_formatter(&|v| y.label(*v))
        .draw()
        .map_err(e)?;
    let maxwell: Vec<(f64, f64)> = (0..=400)
        .map(|k| k as f64 * c_max / 400.0)
        .map(|c| (c, (-c * c).exp() / std::f64::consts::PI))
        .filter(|&(_, f)| f >= lo)
        .collect();
    chart
        .draw_series(LineSeries::new(maxwell, BLACK.stroke_width(px.n(2))))
        .map_err(e)?;
    let mut entries = vec![(Swatch::Line(BLACK), "Maxwell, exp(−c²)/π".to_string())];
    for (k, (sn, points)) in series.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let shift = dodge(k, series.len());
        for p in points {
            let c = p.c + shift;
            let mut marks = error_bar((c, p.f - p.error, p.f + p.error), colour, px);
            marks.push(marker(k, (c, p.f), colour, px));
            draw_all(chart.plotting_area(), &marks)?;
        }
        let label = format!(
            "2C/N = {}, t = {}: a₂ = {}",
            format_number(sn.cpp, 5),
            format_number(sn.t, 4),
            with_error(sn.velocity.a2, sn.velocity.a2_error)
        );
        entries.push((Swatch::Marker(k, colour), label));
    }
    // Lower left: f(c) falls from its largest value at c = 0, so that corner is empty.
    legend_in_corner(area, chart.plotting_area(), &entries, legend, px)
}

/// The lower panel of [`plot_velocity`]: f(c) over Maxwell's value in the same bin.
fn ratio_panel<DB: DrawingBackend>(area: &Area<DB>, series: &VelocitySeries, px: Px) -> Drawn {
    let e = one_line;
    let (_, desc, ticks, _) = px.fonts();
    let c_max = crate::analysis::stats::velocity::C_MAX;
    let points = || series.iter().flat_map(|(_, p)| p.iter());
    let lo = points()
        .map(|p| p.ratio - p.ratio_error)
        .fold(0.9, f64::min)
        .max(0.0);
    let hi = points()
        .map(|p| p.ratio + p.ratio_error)
        .fold(1.1, f64::max)
        .min(3.0);
    let pad = 0.05 * (hi - lo);
    let (lo, hi) = ((lo - pad).max(0.0), hi + pad);
    let mut chart = ChartBuilder::on(area)
        .margin(px.n(12))
        .margin_right(px.n(30))
        .x_label_area_size(px.n(55))
        .y_label_area_size(px.n(80))
        .build_cartesian_2d(0.0..c_max, lo..hi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("c = v / v_T")
        .y_desc("f / f_Maxwell")
        .y_labels(6)
        .label_style(font(ticks))
        .axis_desc_style(font(desc))
        .x_label_formatter(&|v| linear_tick(*v))
        .y_label_formatter(&|v| linear_tick(*v))
        .draw()
        .map_err(e)?;
    let one = LineSeries::new([(0.0, 1.0), (c_max, 1.0)], BLACK.stroke_width(px.n(2)));
    chart.draw_series(one).map_err(e)?;
    for (k, (_, points)) in series.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let clamp = |v: f64| v.clamp(lo, hi);
        let shift = dodge(k, series.len());
        for p in points.iter().filter(|p| p.ratio >= lo && p.ratio <= hi) {
            let c = p.c + shift;
            let bar = (
                c,
                clamp(p.ratio - p.ratio_error),
                clamp(p.ratio + p.ratio_error),
            );
            let mut marks = error_bar(bar, colour, px);
            marks.push(marker(k, (c, p.ratio), colour, px));
            draw_all(chart.plotting_area(), &marks)?;
        }
    }
    Ok(())
}

/// One curve of the clustering plot: a measure at each later snapshot, and its value
/// in the initial state.
struct Curve {
    label: String,
    colour: RGBColor,
    points: Vec<(f64, f64)>,
    initial: Option<f64>,
}

/// The curves of one clustering measure: `get(snapshot)` lists (label, value) pairs,
/// one curve each, coloured from `PALETTE[first..]`.
fn curves(
    s: &Stats,
    first: usize,
    get: impl Fn(&SnapshotStats) -> Vec<(String, f64)>,
) -> Vec<Curve> {
    let Some(reference) = s.snapshots.first() else {
        return Vec::new();
    };
    let initial = s.snapshots.iter().find(|x| x.cpp == 0.0).map(&get);
    get(reference)
        .into_iter()
        .enumerate()
        .map(|(k, (label, _))| Curve {
            label,
            colour: PALETTE[(first + k) % PALETTE.len()],
            points: s
                .snapshots
                .iter()
                .filter(|x| x.cpp > 0.0)
                .filter_map(|x| get(x).get(k).map(|v| (x.cpp, v.1)))
                .collect(),
            initial: initial.as_ref().and_then(|i| i.get(k)).map(|v| v.1),
        })
        .collect()
}

/// Var(N)/⟨N⟩ in boxes of each side, and S(k) on each wavenumber shell, of the later
/// snapshots against collisions per particle on log axes (the initial state, at
/// 2C/N = 0, as dashed lines), with the legend in a column of its own.
fn plot_clustering<DB: DrawingBackend>(area: &Area<DB>, s: &Stats, px: Px) -> Drawn {
    let (_, _, _, legend) = px.fonts();
    let params = params_line(s);
    let title = "Clustering: density fluctuations and structure factor";
    let body = plot_title(area, &[title, &params], px)?;
    let (w, h) = body.dim_in_pixel();
    let (panels, key) = body.split_horizontally(w - px.n(260));
    let (upper, lower) = panels.split_vertically(h * 55 / 100);
    let variance = curves(s, 0, |x| {
        let sides = x.clustering.density_variance.iter();
        sides
            .map(|(side, v)| (format!("ℓ = {side:.1} σ"), *v))
            .collect()
    });
    let l = crate::physics::theory::box_length(s.config.n, s.config.eta, s.config.sigma);
    let structure = curves(s, 6, |x| {
        let shells = x.clustering.structure_factor.iter().enumerate();
        shells
            .map(|(m, (_, v))| (shell_label(m + 1, l), *v))
            .collect()
    });
    let later = s.snapshots.iter().filter(|x| x.cpp > 0.0).map(|x| x.cpp);
    let x = LogAxis::around(later, 1.25);
    let panel = |curves, reference, y_desc, x_desc| ClusteringPanel {
        x: &x,
        curves,
        reference,
        y_desc,
        x_desc,
        px,
    };
    panel(&variance, Some(1.0), "Var(N) / ⟨N⟩", None).draw(&upper)?;
    let x_desc = Some("collisions per particle 2C/N");
    panel(&structure, None, "S(k)", x_desc).draw(&lower)?;
    let mut entries = vec![(
        Swatch::Heading,
        "Var(N)/⟨N⟩ in boxes of side ℓ:".to_string(),
    )];
    entries.extend(
        variance
            .iter()
            .map(|c| (Swatch::LineDot(c.colour), c.label.clone())),
    );
    entries.push((REFERENCE, "1: ideal gas (Poisson)".into()));
    entries.push((Swatch::Gap, String::new()));
    entries.push((Swatch::Heading, "S(k), smallest wavenumbers:".to_string()));
    entries.extend(
        structure
            .iter()
            .map(|c| (Swatch::LineDot(c.colour), c.label.clone())),
    );
    entries.push((Swatch::Gap, String::new()));
    let initial = Swatch::Dash(PALETTE[9], INITIAL_DASH.0, INITIAL_DASH.1);
    entries.push((initial, "initial state, 2C/N = 0".into()));
    draw_legend(&key, (px.i(4), px.i(20)), &entries, (legend, px), false)
}

/// The label of the m-th wavenumber shell, k = 2πm/L.
fn shell_label(m: usize, l: f64) -> String {
    let k = 2.0 * std::f64::consts::PI * m as f64 / l;
    let factor = if m == 1 {
        String::new()
    } else {
        format!("{m}·")
    };
    format!("k = {factor}2π/L = {}", format_number(k, 3))
}

/// The line of the ideal gas's Var(N)/⟨N⟩ = 1: dotted black.
const REFERENCE: Swatch = Swatch::Dash(BLACK, 2, 4);
/// Dash and gap of the lines of the initial state, drawn in the colour of their curve.
const INITIAL_DASH: (u32, u32) = (8, 5);

/// One panel of [`plot_clustering`].
struct ClusteringPanel<'a> {
    x: &'a LogAxis,
    curves: &'a [Curve],
    reference: Option<f64>,
    y_desc: &'a str,
    x_desc: Option<&'a str>,
    px: Px,
}

impl ClusteringPanel<'_> {
    /// Draws the curves on log–log axes, their initial values as dashed lines, and the
    /// reference value as a dotted line.
    fn draw<DB: DrawingBackend>(&self, area: &Area<DB>) -> Drawn {
        let (e, px, x) = (one_line, self.px, self.x);
        let values = self
            .curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.1).chain(c.initial))
            .chain(self.reference);
        let y = LogAxis::around(values, 1.3);
        let label_height = if self.x_desc.is_some() { 60 } else { 30 };
        let descs = (self.x_desc.unwrap_or(""), self.y_desc);
        let mut chart = log_log_chart(area, (x, &y), descs, (20, label_height), px)?;
        let across = |v: f64| vec![(x.lo, v), (x.hi, v)];
        if let Some(r) = self.reference {
            draw_curve(&mut chart, across(r), REFERENCE, px.n(1), px)?;
        }
        for c in self.curves {
            if let Some(v) = c.initial {
                let initial = Swatch::Dash(c.colour, INITIAL_DASH.0, INITIAL_DASH.1);
                draw_curve(&mut chart, across(v), initial, px.n(1), px)?;
            }
            draw_curve(
                &mut chart,
                c.points.clone(),
                Swatch::Line(c.colour),
                px.n(2),
                px,
            )?;
            let dots = c
                .points
                .iter()
                .map(|&p| Circle::new(p, px.i(3), c.colour.filled()));
            chart.draw_series(dots).map_err(e)?;
        }
        Ok(())
    }
}

/// What a legend entry shows before its text.
#[derive(Debug, Clone, Copy)]
enum Swatch {
    /// A heading, in the text column's full width.
    Heading,
    /// A solid line of this colour.
    Line(RGBColor),
    /// A solid line with a dot, of this colour.
    LineDot(RGBColor),
    /// The marker of series `k` ([`marker`]) in this colour.
    Marker(usize, RGBColor),
    /// A dashed line of this colour, with dashes and gaps of these nominal lengths.
    Dash(RGBColor, u32, u32),
    /// Half a line of space.
    Gap,
}

/// Draws the sample of `swatch`, `width` pixels long, at the left of a legend line
/// through `(x, y)`.
fn draw_swatch<DB: DrawingBackend>(
    area: &Area<DB>,
    swatch: Swatch,
    (x, y): (i32, i32),
    px: Px,
) -> Drawn {
    let e = one_line;
    let width = px.i(30);
    let sample = [(x, y), (x + width, y)];
    let middle = (x + width / 2, y);
    match swatch {
        Swatch::Heading | Swatch::Gap => Ok(()),
        Swatch::Line(c) => area
            .draw(&PathElement::new(sample, c.stroke_width(px.n(2))))
            .map_err(e),
        Swatch::LineDot(c) => {
            area.draw(&PathElement::new(sample, c.stroke_width(px.n(2))))
                .map_err(e)?;
            area.draw(&Circle::new(middle, px.i(3), c.filled()))
                .map_err(e)
        }
        Swatch::Marker(k, c) => area.draw(&marker(k, middle, c, px)).map_err(e),
        Swatch::Dash(colour, dash, gap) => {
            let (dash, gap) = (px.n(dash) as i32, px.n(gap) as i32);
            let mut from = x;
            while from < x + width {
                let piece = [(from, y), ((from + dash).min(x + width), y)];
                area.draw(&PathElement::new(piece, colour.stroke_width(px.n(2))))
                    .map_err(e)?;
                from += dash + gap;
            }
            Ok(())
        }
    }
}

/// Height of a legend of `entries`, in pixels.
fn legend_height(entries: &[(Swatch, String)], font_px: u32) -> i32 {
    let line = (font_px * 3 / 2) as i32;
    entries
        .iter()
        .map(|(s, _)| {
            if matches!(s, Swatch::Gap) {
                line / 2
            } else {
                line
            }
        })
        .sum()
}

/// Draws a legend of `entries`, one per line, from `(x, y)` (its top left) in `area`,
/// in a font of `font_px` pixels with samples of the plot's scale `px`; `boxed`: on a
/// white box with a frame, for a legend inside a plot.
fn draw_legend<DB: DrawingBackend>(
    area: &Area<DB>,
    (x, y): (i32, i32),
    entries: &[(Swatch, String)],
    (font_px, px): (u32, Px),
    boxed: bool,
) -> Drawn {
    let e = one_line;
    let line = (font_px * 3 / 2) as i32;
    let style = font(font_px).pos(Pos::new(HPos::Left, VPos::Center));
    let indent = |s: &Swatch| {
        if matches!(s, Swatch::Heading) {
            0
        } else {
            px.i(38)
        }
    };
    let pad = if boxed { px.i(8) } else { 0 };
    if boxed {
        let mut width = 0;
        for (swatch, text) in entries {
            let (w, _) = area.estimate_text_size(text, &style).map_err(e)?;
            width = width.max(w as i32 + indent(swatch));
        }
        let corner = (
            x + width + 2 * pad,
            y + legend_height(entries, font_px) + 2 * pad,
        );
        area.draw(&Rectangle::new([(x, y), corner], WHITE.mix(0.9).filled()))
            .map_err(e)?;
        area.draw(&Rectangle::new(
            [(x, y), corner],
            BLACK.stroke_width(px.n(1)),
        ))
        .map_err(e)?;
    }
    let (x0, mut top) = (x + pad, y + pad);
    for (swatch, text) in entries {
        if matches!(swatch, Swatch::Gap) {
            top += line / 2;
            continue;
        }
        let centre = top + line / 2;
        draw_swatch(area, *swatch, (x0, centre), px)?;
        area.draw(&Text::new(
            text.clone(),
            (x0 + indent(swatch), centre),
            style.clone(),
        ))
        .map_err(e)?;
        top += line;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Plots of an ensemble (a sweep's replicas, averaged point by point: `crate::sweep`).

/// One curve of an ensemble with its error band: (x, mean, standard error).
#[derive(Debug, Clone, PartialEq)]
pub struct BandSeries {
    /// Its legend entry.
    pub label: String,
    /// Its points, x increasing.
    pub points: Vec<(f64, f64, Option<f64>)>,
}

/// Size of the ensemble's temperature plot.
pub const ENSEMBLE_TEMPERATURE_SIZE: (u32, u32) = (900, 650);
/// Size of the ensemble's plot against the varied parameter (two panels).
pub const ENSEMBLE_PARAMETER_SIZE: (u32, u32) = (900, 850);

/// Writes `temperature.png` and `.svg` into `dir`: each series' mean T(t) on log–log
/// axes within its band of ± one standard error. Returns the files.
pub fn write_ensemble_temperature(
    dir: &Path,
    title: &[&str],
    series: &[BandSeries],
) -> Result<Vec<PathBuf>> {
    ensure_font()?;
    Ok(png_and_svg!(
        dir,
        "temperature",
        ENSEMBLE_TEMPERATURE_SIZE,
        |a, px| plot_bands(a, title, series, px)
    ))
}

fn plot_bands<DB: DrawingBackend>(
    area: &Area<DB>,
    title: &[&str],
    series: &[BandSeries],
    px: Px,
) -> Drawn {
    let e = one_line;
    let (_, _, _, legend) = px.fonts();
    let body = plot_title(area, title, px)?;
    let pts = || {
        series
            .iter()
            .flat_map(|s| s.points.iter().filter(|p| p.0 > 0.0))
    };
    let x = LogAxis::around(pts().map(|p| p.0), 1.5);
    let y = LogAxis::around(pts().map(|p| p.1), 1.5);
    let mut chart = temperature_chart(&body, &x, &y, px)?;
    let mut entries = Vec::new();
    for (k, s) in series.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let points: Vec<_> = s.points.iter().filter(|p| p.0 > 0.0).collect();
        let clamp = |v: f64| v.clamp(y.lo, y.hi);
        // The band: mean + se forwards, mean − se back.
        let mut band: Vec<(f64, f64)> = points
            .iter()
            .map(|p| (p.0, clamp(p.1 + p.2.unwrap_or(0.0))))
            .collect();
        band.extend(
            points
                .iter()
                .rev()
                .map(|p| (p.0, clamp(p.1 - p.2.unwrap_or(0.0)))),
        );
        chart
            .draw_series(std::iter::once(Polygon::new(
                band,
                colour.mix(0.25).filled(),
            )))
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                points.iter().map(|p| (p.0, p.1)),
                colour.stroke_width(px.n(2)),
            ))
            .map_err(e)?;
        entries.push((Swatch::Line(colour), s.label.clone()));
    }
    entries.push((Swatch::Gap, String::new()));
    entries.push((
        Swatch::Heading,
        "bands: ± one standard error of the mean".into(),
    ));
    legend_in_corner(area, chart.plotting_area(), &entries, legend, px)
}

/// One panel of [`write_ensemble_parameter`]: its y axis name and its series.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterPanel {
    /// The y axis name.
    pub y_desc: String,
    /// The series, one marker each, with ± one standard error.
    pub series: Vec<BandSeries>,
}

/// Writes `FILE.png` and `.svg` into `dir`: panels of means with error bars against the
/// varied parameter `x_desc`, one above the other. Returns the files.
pub fn write_ensemble_parameter(
    dir: &Path,
    file: &str,
    title: &[&str],
    x_desc: &str,
    panels: &[ParameterPanel],
) -> Result<Vec<PathBuf>> {
    ensure_font()?;
    Ok(png_and_svg!(dir, file, ENSEMBLE_PARAMETER_SIZE, |a, px| {
        plot_parameter(a, title, x_desc, panels, px)
    }))
}

fn plot_parameter<DB: DrawingBackend>(
    area: &Area<DB>,
    title: &[&str],
    x_desc: &str,
    panels: &[ParameterPanel],
    px: Px,
) -> Drawn {
    let e = one_line;
    let (_, desc, ticks, legend) = px.fonts();
    let body = plot_title(area, title, px)?;
    let (w, _) = body.dim_in_pixel();
    // The legend column as wide as its longest label (about 0.6 em a character), at
    // most 45 % of the plot.
    let longest = panels
        .iter()
        .flat_map(|p| p.series.iter().map(|s| s.label.chars().count()))
        .max()
        .unwrap_or(0) as u32;
    let key_w = (px.n(60) + longest * legend * 6 / 10).clamp(px.n(220), w * 45 / 100);
    let (plots, key) = body.split_horizontally(w - key_w);
    let areas = plots.split_evenly((panels.len().max(1), 1));
    let xs = || {
        panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)))
    };
    let (x0, x1) = xs().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let pad = if x1 > x0 {
        0.08 * (x1 - x0)
    } else {
        0.1 * x0.abs().max(1.0)
    };
    let (x0, x1) = (x0 - pad, x1 + pad);
    let mut entries = Vec::new();
    for (k, (panel, sub)) in panels.iter().zip(&areas).enumerate() {
        let ys = || panel.series.iter().flat_map(|s| s.points.iter());
        let lo = ys()
            .map(|p| p.1 - p.2.unwrap_or(0.0))
            .fold(f64::INFINITY, f64::min);
        let hi = ys()
            .map(|p| p.1 + p.2.unwrap_or(0.0))
            .fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - 1.0, hi + 1.0)
        };
        let ypad = 0.1 * (hi - lo);
        let last = k + 1 == panels.len();
        let mut chart = ChartBuilder::on(sub)
            .margin(px.n(12))
            .x_label_area_size(px.n(if last { 60 } else { 30 }))
            .y_label_area_size(px.n(90))
            .build_cartesian_2d(x0..x1, (lo - ypad)..(hi + ypad))
            .map_err(e)?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(panel.y_desc.as_str())
            .label_style(font(ticks))
            .axis_desc_style(font(desc))
            .x_label_formatter(&|v| linear_tick(*v))
            .y_label_formatter(&|v| linear_tick(*v));
        if last {
            mesh.x_desc(x_desc);
        }
        mesh.draw().map_err(e)?;
        for (m, s) in panel.series.iter().enumerate() {
            let colour = PALETTE[m % PALETTE.len()];
            let mut elements = Vec::new();
            for &(x, y, se) in &s.points {
                if let Some(se) = se {
                    elements.extend(error_bar((x, y - se, y + se), colour, px));
                }
                elements.push(marker(m, (x, y), colour, px));
            }
            draw_all(chart.plotting_area(), &elements)?;
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().map(|p| (p.0, p.1)),
                    colour.mix(0.5).stroke_width(px.n(1)),
                ))
                .map_err(e)?;
            if k == 0 {
                entries.push((Swatch::Marker(m, colour), s.label.clone()));
            }
        }
    }
    entries.push((Swatch::Gap, String::new()));
    entries.push((Swatch::Heading, "bars: ± one standard error".into()));
    draw_legend(&key, (px.i(4), px.i(20)), &entries, (legend, px), false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_montage_footer_keeps_the_scale_bar_label_and_the_colour_bar_name_apart() {
        // Text widths as drawn, in montages of 2 to 12 tiles (one tile is the state's
        // picture) at the default size and a small one: the colour bar's name starts at
        // least a font size right of the scale bar's label, and the bar is long enough
        // for its tick labels.
        ensure_font().unwrap();
        let mut buf = vec![0u8; 3 * 64 * 64];
        let area = BitMapBackend::with_buffer(&mut buf, (64, 64)).into_drawing_area();
        for size in [1000, 400] {
            for tiles in 2..=12 {
                let lay = MontageLayout::new(size, tiles);
                let style = font(lay.font);
                let width = |t: &str| area.estimate_text_size(t, &style).unwrap().0 as i32;
                // The scale bar's label ends here (see `draw_frame`): the longest bar, a
                // quarter of the tile.
                let label_end = (lay.gap + lay.tile / 4 + 8) as i32 + width("50 σ");
                let name_w = width(COLOUR_BAR_NAME);
                let (x, length) = lay.colour_bar_place(label_end, name_w as u32);
                let ticks: i32 = ["0", "0.5", "1", "1.5", "2", "≥ 2.5"]
                    .iter()
                    .map(|t| width(t) + lay.font as i32 / 2)
                    .sum();
                assert!(
                    length as i32 >= ticks,
                    "{size} px, {tiles} tiles: bar {length} px"
                );
                assert!(
                    x as u32 + length < lay.dims().0,
                    "{tiles} tiles: off the edge"
                );
                let name_start = x - lay.font as i32 / 2 - name_w;
                assert!(
                    name_start >= label_end + lay.font as i32,
                    "{size} px, {tiles} tiles: name at {name_start}, label ends at {label_end}"
                );
            }
        }
    }

    #[test]
    fn numbers_print_without_spurious_decimals() {
        assert_eq!(format_number(1000.0, 6), "1000");
        assert_eq!(format_number(0.30000000000000004, 6), "0.3");
        assert_eq!(format_number(50.0, 5), "50");
        assert_eq!(format_number(102.954, 5), "102.95");
        assert_eq!(format_number(1.0e4, 3), "10000");
        assert_eq!(format_number(1.0e5, 3), "10⁵");
        assert_eq!(format_number(9.9999e5, 3), "10⁶");
        assert_eq!(format_number(2.209e-4, 4), "2.209×10⁻⁴");
        assert_eq!(format_number(0.0, 3), "0");
        assert_eq!(linear_tick(-1e-17), "0");
        assert_eq!(format_count(100_000), "10⁵");
        assert_eq!(format_count(800), "800");
        assert_eq!(format_count(123_456), "123456");
    }

    #[test]
    fn log_axes_tick_decades_or_finer_steps() {
        let wide = LogAxis::new(0.005, 9e5);
        assert_eq!(wide.ticks.first(), Some(&0.01));
        assert!(wide
            .ticks
            .iter()
            .all(|v| (v.log10() - v.log10().round()).abs() < 1e-9));
        assert!(!wide.plain);
        assert_eq!(wide.label(1e3), "10³");
        assert_eq!(wide.label(1.0), "10⁰");
        let narrow = LogAxis::new(30.0, 60.0);
        assert!(narrow.ticks.len() >= 3, "{:?}", narrow.ticks);
        assert!(narrow.plain);
        assert_eq!(narrow.label(50.0), "50");
        let short = LogAxis::new(40.0, 7500.0);
        assert_eq!(
            short.ticks,
            vec![50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0]
        );
        assert_eq!(short.label(1000.0), "1000");
    }

    #[test]
    fn values_with_errors_round_to_the_error() {
        assert_eq!(with_error(-0.02621, 0.00652), "−0.0262 ± 0.0065");
        assert_eq!(with_error(0.0022, 0.0231), "+0.002 ± 0.023");
        assert_eq!(with_error(-0.05, 0.0), "−0.05");
    }

    #[test]
    fn spread_keeps_first_and_last() {
        assert_eq!(spread(3, 12), vec![0, 1, 2]);
        assert_eq!(spread(101, 3), vec![0, 50, 100]);
        let s = spread(101, 12);
        assert_eq!((s.len(), s[0], s[11]), (12, 0, 100));
        assert!(s.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn frames_past_this_render_s_are_found_and_nothing_else() {
        let dir = std::env::temp_dir().join(format!("granlog-stale-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for name in [
            "frame_00000.png",
            "frame_00002.png",
            "frame_00003.png",
            "frame_00010.png",
            "frame_3.png",
            "frame_00004.svg",
            "snapshot_0007.png",
        ] {
            std::fs::write(dir.join(name), b"").unwrap();
        }
        let names: Vec<String> = stale_frames(&dir, 3)
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["frame_00003.png", "frame_00010.png"]);
        assert!(stale_frames(&dir, 11).is_empty());
        assert!(stale_frames(&dir.join("missing"), 0).is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn partial_files_are_hidden_beside_the_final_one() {
        let p = partial_path(Path::new("fig/velocity.png"));
        assert_eq!(p, Path::new("fig/.velocity.partial.png"));
        assert_eq!(
            partial_path(Path::new("a.svg")),
            Path::new(".a.partial.svg")
        );
    }

    #[test]
    fn a_failed_save_names_the_os_error() {
        let debug = r#"DrawingError(ImageError(IoError(Os { code: 28, kind: StorageFull, message: "No space left on device" })))"#;
        let e = save_error(debug);
        assert_eq!(e.raw_os_error(), Some(28));
        let png = r#"DrawingError(ImageError(IoError(Custom { kind: Other, error: "File too large (os error 27)" })))"#;
        assert_eq!(save_error(png).raw_os_error(), Some(27));
        let other = save_error("DrawingError(InvalidBuffer)");
        assert!(
            other.to_string().starts_with("cannot encode the PNG"),
            "{other}"
        );
    }

    #[test]
    fn periodic_images_cover_the_edges() {
        let l = 10.0;
        assert_eq!(periodic_images(5.0, 5.0, 0.5, l).count(), 1);
        let corner: Vec<_> = periodic_images(0.2, 9.9, 0.5, l).collect();
        assert_eq!(corner.len(), 4, "{corner:?}");
        assert!(corner.contains(&(10.2, -0.09999999999999964)));
    }

    #[test]
    fn speed_colours_run_from_dark_blue_to_orange() {
        assert_eq!(speed_colour(0.0), RGBColor(13, 8, 135));
        assert_eq!(speed_colour(SPEED_SCALE_MAX), RGBColor(252, 166, 54));
        assert_eq!(speed_colour(100.0), speed_colour(SPEED_SCALE_MAX));
        assert_eq!(speed_colour(f64::NAN), speed_colour(SPEED_SCALE_MAX));
    }

    #[test]
    fn scale_bars_are_round_numbers() {
        assert_eq!(scale_bar_length(886.0), 200.0);
        assert_eq!(scale_bar_length(79.0), 10.0);
        assert_eq!(scale_bar_length(280.0), 50.0);
    }
}
