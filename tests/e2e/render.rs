//! Pictures from the log alone.

use std::path::Path;
use std::process::{Command, Output, Stdio};

use crate::common::{record, small, temp_dir};
use granlog::physics::restitution::Law;

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    assert_eq!(&bytes[12..16], b"IHDR");
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (w, h)
}

/// Whether a PNG ends with its IEND chunk, i.e. was written to the end.
fn png_complete(bytes: &[u8]) -> bool {
    bytes.len() > 20 && bytes[bytes.len() - 8..] == *b"IEND\xAE\x42\x60\x82"
}

/// Runs `granlog ARGS` in `dir`.
fn granlog(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

/// Runs `granlog ARGS` in `dir`, which must succeed.
fn granlog_ok(dir: &Path, args: &[&str]) -> Output {
    let o = granlog(dir, args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The files in `dir` whose names start with `prefix`, sorted.
fn files_starting(dir: &Path, prefix: &str) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with(prefix))
        .collect();
    names.sort();
    names
}

/// The lines of stderr.
fn stderr_lines(o: &Output) -> Vec<String> {
    String::from_utf8_lossy(&o.stderr)
        .lines()
        .map(str::to_string)
        .collect()
}

/// 800 disks, snapshots at 2C/N = 0, 10, 20, 30, 40.
fn small_log(dir: &Path) -> crate::common::Collector {
    record(&dir.join("r.mcap"), &small(800, 0.1, Law::PAPER, 40.0, 53))
}

#[test]
fn render_writes_pictures_of_the_requested_size() {
    let dir = temp_dir("render");
    let path = dir.join("r.mcap");
    small_log(&dir);
    let o = granlog_ok(
        &dir,
        &[
            "render", "r.mcap", "--out", "fig", "--size", "400", "--marks", "0,40",
        ],
    );
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let fig = dir.join("fig");
    let snaps = files_starting(&fig, "snapshot_");
    assert_eq!(snaps, ["snapshot_0000.png", "snapshot_0004.png"]);
    // The box is 400 pixels square; axes, a two-line title and the colour bar around it.
    for name in &snaps {
        assert_eq!(
            png_size(&std::fs::read(fig.join(name)).unwrap()),
            (574, 496),
            "{name}"
        );
    }
    // Two tiles side by side, 200 pixels each (the least), a title band and a footer.
    let montage = std::fs::read(fig.join("montage.png")).unwrap();
    assert_eq!(png_size(&montage), (418, 312));
    // One state: a tile (a montage of one, too narrow for its title) would cut the
    // title off; the montage is that state's picture.
    granlog_ok(
        &dir,
        &[
            "render", "r.mcap", "--out", "one", "--size", "400", "--marks", "40",
        ],
    );
    assert_eq!(
        std::fs::read(dir.join("one/montage.png")).unwrap(),
        std::fs::read(dir.join("one/snapshot_0004.png")).unwrap()
    );
    // The plots as PNG at twice their nominal size (sharp text), and as SVG.
    for (name, size) in [
        ("temperature.png", (1800, 1300)),
        ("velocity.png", (1800, 1600)),
        ("clustering.png", (2000, 1600)),
    ] {
        let bytes = std::fs::read(fig.join(name)).unwrap();
        assert_eq!(png_size(&bytes), size, "{name}");
        assert!(png_complete(&bytes), "{name}");
    }
    for name in ["temperature.svg", "velocity.svg", "clustering.svg"] {
        let svg = std::fs::read_to_string(fig.join(name)).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{name}"
        );
        assert!(
            svg.contains("Maxwell") || svg.contains("Haff") || svg.contains("Var"),
            "{name} lacks its legend"
        );
        // Every title names N, η and the law; ticks have no spurious decimals.
        assert!(
            svg.contains("N = 800 disks, η = 0.1"),
            "{name} lacks N and η"
        );
        assert!(svg.contains("step law: ε = 0.6"), "{name} lacks the law");
        assert!(!svg.contains(".0<"), "{name} has a tick label like 1000.0");
    }
    assert!(files_starting(&fig, ".").is_empty(), "partial files left");
    // A truncated log: a clear one-line error or pictures of what is there, never a panic.
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    let o = granlog(&dir, &["render", "cut.mcap", "--out", "fig2"]);
    assert!(matches!(o.status.code(), Some(0) | Some(2)), "{o:?}");
    if o.status.code() == Some(2) {
        assert_eq!(stderr_lines(&o).len(), 1);
    }
}

#[test]
fn marks_without_a_snapshot_are_named_and_none_left_is_an_error() {
    let dir = temp_dir("render-marks");
    small_log(&dir);
    // Some marks match: one warning line for the others, and the rest is drawn.
    let o = granlog(
        &dir,
        &[
            "render",
            "r.mcap",
            "--out",
            "some",
            "--marks",
            "0,7777,9000",
            "--size",
            "200",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let lines = stderr_lines(&o);
    assert_eq!(
        lines,
        ["granlog: warning: no snapshot near 2C/N = 7777, 9000 \
          (the log's snapshots are at 2C/N = 0, 10, 20, 30, 40)"]
    );
    assert_eq!(
        files_starting(&dir.join("some"), "snapshot_"),
        ["snapshot_0000.png"]
    );
    // No mark matches: exit 2 with one line, and nothing is made.
    let o = granlog(
        &dir,
        &["render", "r.mcap", "--out", "none", "--marks", "7777"],
    );
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let lines = stderr_lines(&o);
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(lines[0].starts_with("granlog: "), "{lines:?}");
    assert!(
        lines[0].contains("no snapshot near 2C/N = 7777"),
        "{lines:?}"
    );
    assert!(!dir.join("none").exists());
    // Times past the end are treated alike.
    let o = granlog(
        &dir,
        &["render", "r.mcap", "--out", "late", "--times", "1e9"],
    );
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let lines = stderr_lines(&o);
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(lines[0].contains("no state at t = 1000000000"), "{lines:?}");
    // Bad values are refused in one line.
    for bad in [["--times", "-1"], ["--marks", "nan"]] {
        let o = granlog(&dir, &["render", "r.mcap", "--out", "bad", bad[0], bad[1]]);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {o:?}");
        assert_eq!(stderr_lines(&o).len(), 1, "{bad:?}: {o:?}");
    }
}

#[test]
fn times_draw_the_state_rebuilt_from_the_log() {
    let dir = temp_dir("render-times");
    let run = small_log(&dir);
    // Between the snapshots at 2C/N = 20 and 30: the state must be replayed from the
    // collision records.
    let (t2, t3) = (run.snapshots[2].time, run.snapshots[3].time);
    let t = 0.5 * (t2 + t3);
    let arg = t.to_string();
    let o = granlog(
        &dir,
        &[
            "render", "r.mcap", "--out", "fig", "--times", &arg, "--size", "300",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let name = format!("state_t{arg}.png");
    let listed = String::from_utf8_lossy(&o.stdout);
    assert!(listed.lines().any(|l| l.ends_with(&name)), "{listed}");
    let fig = dir.join("fig");
    // Only the state: no snapshot pictures unless marks ask for them.
    assert!(files_starting(&fig, "snapshot_").is_empty());
    let state = std::fs::read(fig.join(&name)).unwrap();
    assert!(png_complete(&state));
    // The state at a snapshot's exact time is that snapshot: the replay reproduces it.
    let (config, at_snapshot) =
        granlog::analysis::replay::state_at(&dir.join("r.mcap"), t3).unwrap();
    assert_eq!(config.n, 800);
    assert_eq!(at_snapshot.x, run.snapshots[3].x);
    // The state in between differs from both neighbours.
    let (_, between) = granlog::analysis::replay::state_at(&dir.join("r.mcap"), t).unwrap();
    assert_ne!(between.x, run.snapshots[2].x);
    assert_ne!(between.x, run.snapshots[3].x);
    // It is drawn like a snapshot: the same picture size.
    let o = granlog(
        &dir,
        &[
            "render", "r.mcap", "--out", "snap", "--marks", "30", "--size", "300",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let snapshot = std::fs::read(dir.join("snap/snapshot_0003.png")).unwrap();
    assert_eq!(png_size(&state), png_size(&snapshot));
    assert_ne!(state, snapshot);
}

#[test]
fn states_at_times_join_the_velocity_and_clustering_plots() {
    let dir = temp_dir("render-times-plots");
    let run = small_log(&dir);
    let t = 0.5 * (run.snapshots[2].time + run.snapshots[3].time);
    let arg = t.to_string();
    let render = |out: &str, extra: &[&str]| {
        let args = [&["render", "r.mcap", "--out", out, "--size", "300"], extra].concat();
        granlog_ok(&dir, &args);
        let read = |name: &str| std::fs::read_to_string(dir.join(out).join(name)).unwrap();
        (read("velocity.svg"), read("clustering.svg"))
    };
    // One curve per state in the velocity plot's legend.
    let curves = |svg: &str| svg.matches("a₂ = ").count();
    let (velocity, clustering) = render("plain", &[]);
    assert_eq!(curves(&velocity), 3, "first, middle and last snapshot");
    let (velocity_t, clustering_t) = render("times", &["--times", &arg]);
    assert_eq!(curves(&velocity_t), 1, "the rebuilt state only, as drawn");
    // The state rebuilt between two snapshots is one more point on each clustering curve.
    assert_ne!(clustering_t, clustering);
    let (velocity_both, _) = render("both", &["--times", &arg, "--marks", "30"]);
    assert_eq!(
        curves(&velocity_both),
        2,
        "the marked snapshot and the rebuilt state"
    );
    // Many chosen states: at most six curves, spread in time.
    let end = run.snapshots.last().unwrap().time;
    let times: Vec<String> = (1..=8)
        .map(|k| (end * k as f64 / 9.0).to_string())
        .collect();
    let (velocity_many, _) = render("many", &["--times", &times.join(",")]);
    assert_eq!(curves(&velocity_many), 6);
    // And a warning says so.
    let o = granlog_ok(
        &dir,
        &[
            "render",
            "r.mcap",
            "--out",
            "many",
            "--size",
            "300",
            "--times",
            &times.join(","),
        ],
    );
    let warned = String::from_utf8_lossy(&o.stderr);
    assert!(
        warned.contains("velocity.png shows 6 of the 8 chosen states"),
        "{warned}"
    );
}

#[test]
fn frames_are_numbered_in_time_order_and_of_one_size() {
    let dir = temp_dir("render-frames");
    let run = small_log(&dir);
    let t = 0.5 * (run.snapshots[0].time + run.snapshots[1].time);
    let times = format!("{t}");
    // An odd size: the frames are still even in both directions, as video encoders want.
    let args = ["render", "r.mcap", "--size", "201", "--marks", "0,20"];
    let frames = [
        &args[..],
        &["--out", "movie", "--frames", "--times", &times],
    ]
    .concat();
    let o = granlog(&dir, &frames);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let movie = dir.join("movie");
    let names = files_starting(&movie, "frame_");
    assert_eq!(
        names,
        ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    );
    assert!(files_starting(&movie, "snapshot_").is_empty());
    assert!(files_starting(&movie, "state_").is_empty());
    let sizes: Vec<_> = names
        .iter()
        .map(|n| png_size(&std::fs::read(movie.join(n)).unwrap()))
        .collect();
    assert!(sizes.iter().all(|&s| s == sizes[0]), "{sizes:?}");
    assert_eq!((sizes[0].0 % 2, sizes[0].1 % 2), (0, 0), "{sizes:?}");
    // In time order: snapshot 0 (t = 0), the state at t, snapshot 2 (2C/N = 20), each
    // the same picture as without --frames.
    let single = [&args[..], &["--out", "single", "--times", &times]].concat();
    let o = granlog(&dir, &single);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let same = |frame: &str, picture: &str| {
        let a = std::fs::read(movie.join(frame)).unwrap();
        let b = std::fs::read(dir.join("single").join(picture)).unwrap();
        assert!(a == b, "{frame} is not {picture}");
    };
    same("frame_00000.png", "snapshot_0000.png");
    same("frame_00001.png", &format!("state_t{times}.png"));
    same("frame_00002.png", "snapshot_0002.png");
    // Without marks or times, --frames draws every snapshot, past the limit of 12 too.
    let o = granlog(
        &dir,
        &[
            "render", "r.mcap", "--size", "100", "--out", "all", "--frames",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert_eq!(files_starting(&dir.join("all"), "frame_").len(), 5);
    // A shorter movie into that directory would leave frames 3 and 4 in its sequence:
    // refused before anything is drawn, the old frames untouched.
    let before = std::fs::read(dir.join("all/frame_00004.png")).unwrap();
    let shorter = [&args[..], &["--out", "all", "--frames", "--times", &times]].concat();
    let o = granlog(&dir, &shorter);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(
            "--out: all holds 2 frames of an earlier, longer movie (frame_00003.png and on)"
        ) && err.lines().count() == 1,
        "{err}"
    );
    assert_eq!(files_starting(&dir.join("all"), "frame_").len(), 5);
    assert_eq!(
        std::fs::read(dir.join("all/frame_00004.png")).unwrap(),
        before
    );
    // The same number of frames again is no problem: they are replaced.
    let o = granlog(&dir, &frames);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
}

#[test]
fn a_full_disk_gives_one_line_and_no_partial_picture() {
    let dir = temp_dir("render-full");
    small_log(&dir);
    let exe = env!("CARGO_BIN_EXE_granlog");
    // File-size limits in 512-byte blocks (the pictures of the snapshots take about 47 kB
    // each, the montage 160 kB, the temperature plot 170 kB, the velocity plot 320 kB):
    // the first picture fails, then the montage, then a plot.
    let cases = [
        (50, "snapshot_0000.png"),
        (200, "montage.png"),
        (400, "velocity.png"),
    ];
    for (limit, failing) in cases {
        let out = format!("fig{limit}");
        let script = format!("ulimit -f {limit}; exec {exe} render r.mcap --out {out} --size 200");
        let o = Command::new("sh")
            .args(["-c", &script])
            .current_dir(&dir)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "limit {limit}: {o:?}");
        let lines = stderr_lines(&o);
        assert_eq!(lines.len(), 1, "limit {limit}: {lines:?}");
        let line = &lines[0];
        assert!(line.starts_with(&format!("granlog: {out}/")), "{line}");
        assert!(line.contains(failing), "{line}");
        assert!(line.ends_with("File too large (os error 27)"), "{line}");
        let fig = dir.join(&out);
        assert!(
            files_starting(&fig, ".").is_empty(),
            "partial files left in {out}"
        );
        for name in files_starting(&fig, "") {
            let bytes = std::fs::read(fig.join(&name)).unwrap();
            if name.ends_with(".png") {
                assert!(png_complete(&bytes), "{name} is cut short");
            }
        }
    }
}

#[test]
fn a_closed_stdout_ends_the_list_of_files_quietly() {
    let dir = temp_dir("render-pipe");
    small_log(&dir);
    let mut child = Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(["render", "r.mcap", "--out", "fig", "--size", "100"])
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // as `| head -0` would
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(dir.join("fig/clustering.svg").exists());
}

#[test]
fn pictures_of_a_cut_log_come_with_a_warning() {
    // As `stats` flags its header, `render` says on stderr that the log is cut.
    let dir = temp_dir("render-cut");
    small_log(&dir);
    let bytes = std::fs::read(dir.join("r.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    let o = granlog(
        &dir,
        &["render", "cut.mcap", "--out", "fig", "--size", "100"],
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("granlog: warning: cut.mcap is not complete (cut or damaged)"),
        "{err}"
    );
    // And the pictures say so themselves, under their titles, as stats' header does.
    let svg = std::fs::read_to_string(dir.join("fig/temperature.svg")).unwrap();
    assert!(svg.contains("log NOT complete"), "no mark in the picture");
    let o = granlog(
        &dir,
        &["render", "r.mcap", "--out", "whole", "--size", "100"],
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert!(!String::from_utf8_lossy(&o.stderr).contains("not complete"));
    let svg = std::fs::read_to_string(dir.join("whole/temperature.svg")).unwrap();
    assert!(!svg.contains("NOT complete"));
}
