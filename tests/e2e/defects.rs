//! What a physicist tripped over (issue 16), each checked end to end: resumed logs
//! described as what they are by every tool, temperatures far below 10⁻¹³ T0, closed
//! pipes, marks past the end, `diff --ignore` names, and messages that say what is
//! wrong.

use std::process::{Command, Stdio};

use crate::common::{assert_refused, granlog, info_json, stderr, temp_dir};
use granlog::analysis::stats::{log_stats, StatsOptions};

/// `granlog run` with `args` in `dir`, which must succeed; its `--json` summary.
fn run_json(dir: &std::path::Path, args: &[&str]) -> serde_json::Value {
    let mut all = vec!["run", "--json", "-q"];
    all.extend_from_slice(args);
    let o = granlog(&all, dir);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

const SMALL: &[&str] = &["--n", "1000", "--snapshot-every-cpp", "10", "--seed", "5"];

/// A run to 2C/N = 40 (`whole.mcap`), the same run to 20 (`first.mcap`) and its resumption
/// to 40 (`more.mcap`), with their `--json` summaries.
fn resumed_pair(dir: &std::path::Path) -> [serde_json::Value; 3] {
    let whole = run_json(
        dir,
        &[SMALL, &["--until-cpp", "40", "--out", "whole.mcap"]].concat(),
    );
    let first = run_json(
        dir,
        &[SMALL, &["--until-cpp", "20", "--out", "first.mcap"]].concat(),
    );
    let more = run_json(
        dir,
        &[
            "--resume",
            "first.mcap",
            "--until-cpp",
            "40",
            "--out",
            "more.mcap",
        ],
    );
    [whole, first, more]
}

#[test]
fn a_resumed_log_is_described_by_every_tool_as_the_same_span_of_the_whole_run() {
    let dir = temp_dir("resumed-tools");
    let [whole, first, more] = resumed_pair(&dir);
    let (c_whole, c_first) = (
        whole["collisions"].as_u64().unwrap(),
        first["collisions"].as_u64().unwrap(),
    );
    // run: its summary counts the collisions it simulated, not the earlier run's.
    assert_eq!(
        more["collisions"].as_u64().unwrap(),
        c_whole - c_first,
        "{more}"
    );
    assert_eq!(more["collisions_total"].as_u64().unwrap(), c_whole);
    let bytes = more["log_bytes"].as_f64().unwrap();
    let per = more["bytes_per_collision"].as_f64().unwrap();
    assert!(
        (per - bytes / (c_whole - c_first) as f64).abs() < 1e-9,
        "{more}"
    );

    // info: its span starts where it took over; its records carry the run's numbering.
    let v = info_json("more.mcap", &dir);
    let resumed_at = v["resumed_from"]["time"].as_f64().unwrap();
    assert_eq!(v["resumed_from"]["log"], "first.mcap");
    assert_eq!(v["collisions"].as_u64().unwrap(), c_whole - c_first);
    assert_eq!(v["first_collision"].as_u64().unwrap(), c_first);
    let span_start = v["time_span"][0].as_f64().unwrap();
    assert!((span_start - resumed_at).abs() < 1e-6, "{v}");
    let text = String::from_utf8_lossy(&granlog(&["info", "more.mcap"], &dir).stdout).into_owned();
    assert!(text.contains("resumed      from \"first.mcap\""), "{text}");
    assert!(
        text.contains(&format!("run indices {c_first}..{c_whole}")),
        "{text}"
    );

    // stats: every time bin after the take-over is the whole run's bin.
    let options = StatsOptions::default();
    let a = log_stats(&dir.join("whole.mcap"), &options, |_| {}).unwrap();
    let b = log_stats(&dir.join("more.mcap"), &options, |_| {}).unwrap();
    assert_eq!(
        b.collisions[0].t_start, resumed_at,
        "the first bin starts at the take-over"
    );
    let near = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(y.abs());
    let mut compared = 0;
    for bb in &b.collisions[1..] {
        let ba = a
            .collisions
            .iter()
            .find(|x| x.t_start == bb.t_start)
            .unwrap();
        assert_eq!((ba.collisions, ba.t_end), (bb.collisions, bb.t_end));
        for (x, y) in [
            (ba.frequency, bb.frequency),
            (ba.enskog, bb.enskog),
            (ba.inelastic_fraction, bb.inelastic_fraction),
            (ba.loss_rate, bb.loss_rate),
            (ba.pressure_ratio, bb.pressure_ratio),
            (ba.temperature_end, bb.temperature_end),
        ] {
            assert!(near(x, y), "bin from {}: {x} vs {y}", bb.t_start);
        }
        compared += 1;
    }
    assert!(compared >= 2, "{compared} bins compared");
    // The first bin, counted from the take-over, is no false physics (it was 0.36).
    let ratio = |x: &granlog::analysis::stats::CollisionBin| x.frequency / x.enskog;
    let first_bin = &b.collisions[0];
    let same_bin = a
        .collisions
        .iter()
        .find(|x| x.t_start <= resumed_at && resumed_at < x.t_end)
        .unwrap();
    assert!(
        (ratio(first_bin) - ratio(same_bin)).abs() < 0.15,
        "{} vs {}",
        ratio(first_bin),
        ratio(same_bin)
    );
    // The snapshots after the take-over are the whole run's, statistic for statistic.
    for sb in &b.snapshots {
        let sa = a.snapshots.iter().find(|s| s.cpp == sb.cpp).unwrap();
        assert_eq!(sa.velocity, sb.velocity);
    }

    // replay: the state at a time in its span is the whole run's, to the bit; before its
    // start the message says where it starts and what it continues.
    let t = format!("{}", resumed_at * 1.5);
    let state = |log: &str| {
        let o = granlog(&["replay", log, "--at", &t, "--out", "-"], &dir);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        o.stdout
    };
    assert_eq!(state("more.mcap"), state("whole.mcap"));
    let o = granlog(&["replay", "more.mcap", "--at", "1"], &dir);
    assert_refused(&o, "replay before the start");
    let err = stderr(&o);
    assert!(
        err.contains("before this log starts") && err.contains("first.mcap"),
        "{err}"
    );
    assert!(!err.contains("not a readable"), "{err}");
    let o = granlog(&["replay", "more.mcap", "--verify"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn temperatures_from_the_records_hold_far_below_the_round_off_of_the_initial_energy() {
    // A constant-eps gas cooled to T ~ 1e-20 (Haff: t/tau_H ~ 1e10). T = (E0 - losses)/N
    // had an absolute floor near 1e-16 E0: the Enskog column froze and
    // frequency/Enskog fell to 0 while T went on falling.
    let dir = temp_dir("cold");
    let o = granlog(
        &[
            "run",
            "--law",
            "constant",
            "--eps",
            "0.3",
            "--n",
            "200",
            "--eta",
            "0.01",
            "--until-time",
            "1e12",
            "--sample-dt",
            "none",
            "--out",
            "cold.mcap",
            "-q",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = log_stats(&dir.join("cold.mcap"), &StatsOptions::default(), |_| {}).unwrap();
    let cold: Vec<_> = s
        .collisions
        .iter()
        .filter(|b| b.temperature_end < 1e-16)
        .collect();
    assert!(cold.len() >= 5, "{} bins below 1e-16", cold.len());
    assert!(cold.iter().any(|b| b.temperature_end < 1e-20));
    for b in cold {
        let ratio = b.frequency / b.enskog;
        assert!(
            (0.6..1.6).contains(&ratio),
            "bin at t = {}: ratio {ratio}",
            b.t_start
        );
        assert!(
            b.pressure_ratio > 1.005,
            "bin at t = {}: {}",
            b.t_start,
            b.pressure_ratio
        );
    }
}

/// Runs `args` with stdout a pipe closed before the command writes: it must end without
/// a panic (no exit 101, no "panicked" on stderr) and with the exit code it has with an
/// open stdout.
fn closed_stdout(dir: &std::path::Path, args: &[&str], expected: i32) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_eq!(o.status.code(), Some(expected), "{args:?}: {err}");
}

#[test]
fn a_closed_stdout_ends_every_command_quietly() {
    let dir = temp_dir("closed-pipe");
    granlog(
        &[
            "run",
            "--n",
            "300",
            "--until-cpp",
            "10",
            "-q",
            "--out",
            "l.mcap",
        ],
        &dir,
    );
    granlog(
        &[
            "run",
            "--n",
            "300",
            "--until-cpp",
            "10",
            "-q",
            "--out",
            "m.mcap",
            "--seed",
            "2",
        ],
        &dir,
    );
    let cases: &[(&[&str], i32)] = &[
        (&["info", "--json", "l.mcap"], 0),
        (&["info", "l.mcap"], 0),
        (&["stats", "--json", "l.mcap"], 0),
        (&["stats", "l.mcap"], 0),
        (&["diff", "--json", "l.mcap", "m.mcap"], 1),
        (&["diff", "l.mcap", "m.mcap"], 1),
        (&["run", "--print-config"], 0),
        (
            &[
                "run",
                "--n",
                "300",
                "--until-cpp",
                "2",
                "-q",
                "--out",
                "n.mcap",
            ],
            0,
        ),
        (&["replay", "l.mcap", "--at", "1", "--out", "x.csv"], 0),
        (&["replay", "l.mcap", "--at", "1", "--out", "-"], 0),
        (&["replay", "l.mcap", "--verify"], 0),
        (&["render", "l.mcap", "--out", "d", "--size", "200"], 0),
        (&["recover", "l.mcap", "r.mcap"], 0),
        (&["completions", "bash"], 0),
        (&["--help"], 0),
    ];
    for (args, code) in cases {
        closed_stdout(&dir, args, *code);
    }
}

#[test]
fn marks_without_a_snapshot_are_named() {
    let dir = temp_dir("marks");
    granlog(
        &[
            "run",
            "--n",
            "300",
            "--until-cpp",
            "100",
            "-q",
            "--out",
            "l.mcap",
        ],
        &dir,
    );
    let o = granlog(&["stats", "l.mcap", "--marks", "0,50,99999"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("no snapshot near 2C/N = 99999"), "{err}");
    let o = granlog(&["stats", "l.mcap", "--marks", "7777"], &dir);
    assert_refused(&o, "no mark left");
}

#[test]
fn diff_ignore_takes_the_documented_names_and_refuses_unknown_ones() {
    let dir = temp_dir("diff-ignore");
    for seed in ["1", "2"] {
        let out = format!("s{seed}.mcap");
        let o = granlog(
            &[
                "run",
                "--n",
                "300",
                "--until-cpp",
                "5",
                "-q",
                "--seed",
                seed,
                "--out",
                &out,
            ],
            &dir,
        );
        assert_eq!(o.status.code(), Some(0));
    }
    let same = granlog(
        &[
            "run",
            "--n",
            "300",
            "--until-cpp",
            "5",
            "-q",
            "--out",
            "t1.mcap",
        ],
        &dir,
    );
    assert_eq!(same.status.code(), Some(0));
    // The same run under another seed key: the metadata differ by config.seed only...
    let o = granlog(
        &["diff", "s1.mcap", "t1.mcap", "--ignore", "config.seed"],
        &dir,
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // ... and --ignore config.seed leaves out the seed wherever it is recorded.
    let o = granlog(
        &[
            "diff",
            "s1.mcap",
            "s2.mcap",
            "--json",
            "--ignore",
            "config.seed",
        ],
        &dir,
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let keys: Vec<&str> = v["metadata"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m[0].as_str().unwrap())
        .collect();
    assert!(!keys.iter().any(|k| k.contains("seed")), "{keys:?}");
    let o = granlog(
        &[
            "diff",
            "s1.mcap",
            "s2.mcap",
            "--ignore",
            "start.config.seed",
            "--json",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(1));
    let o = granlog(
        &["diff", "s1.mcap", "t1.mcap", "--ignore", "bogusfield"],
        &dir,
    );
    assert_refused(&o, "unknown --ignore");
    assert!(stderr(&o).contains("bogusfield"), "{}", stderr(&o));
}

#[test]
fn messages_say_what_is_wrong() {
    let dir = temp_dir("messages");
    granlog(
        &[
            "run",
            "--n",
            "300",
            "--until-cpp",
            "10",
            "-q",
            "--out",
            "l.mcap",
        ],
        &dir,
    );
    let o = granlog(&["replay", "l.mcap", "--at", "1e9"], &dir);
    assert_refused(&o, "past the end");
    let err = stderr(&o);
    assert!(
        err.contains("past the end") && err.contains("covers t = 0 .."),
        "{err}"
    );
    assert!(!err.contains("not a readable"), "{err}");
    let o = granlog(&["replay", "l.mcap", "--at", "-5"], &dir);
    assert_refused(&o, "negative time");
    assert!(
        stderr(&o).contains("--at:") && !stderr(&o).contains("invalid config"),
        "{}",
        stderr(&o)
    );
    // --out -: the table on stdout, no file named "-".
    let o = granlog(&["replay", "l.mcap", "--at", "2", "--out", "-"], &dir);
    assert_eq!(o.status.code(), Some(0));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.lines().next() == Some("id,x,y,vx,vy"), "{table}");
    assert_eq!(table.lines().count(), 301);
    assert!(!dir.join("-").exists());
    // run --out - is refused at once, and writes no file named "-".
    let o = granlog(
        &["run", "--n", "100", "--until-cpp", "1", "--out", "-"],
        &dir,
    );
    assert_refused(&o, "run --out -");
    assert!(
        stderr(&o).contains("not to standard output"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.join("-").exists());
    // clap's tip is kept in the one line.
    let o = granlog(&["run", "--nn", "3"], &dir);
    assert_refused(&o, "--nn");
    assert!(stderr(&o).contains("'--n'"), "{}", stderr(&o));
}

#[test]
fn the_command_line_states_defaults_and_reaches_the_sample_grid() {
    let dir = temp_dir("cli-defaults");
    let help = String::from_utf8_lossy(&granlog(&["run", "--help"], &dir).stdout).into_owned();
    let d = granlog::Config::default();
    for (flag, value) in [
        ("--n", d.n.to_string()),
        ("--eta", d.eta.to_string()),
        ("--seed", d.seed.to_string()),
        ("--until-cpp", d.stop.until_cpp.unwrap().to_string()),
        ("--sample-dt", d.record.sample_dt.unwrap().to_string()),
        (
            "--samples-per-decade",
            d.record.samples_per_decade.unwrap().to_string(),
        ),
        ("--log-t-min", d.record.log_t_min.to_string()),
        (
            "--snapshot-every-cpp",
            d.record.snapshot_every_cpp.unwrap().to_string(),
        ),
    ] {
        // Each option's entry: from its "--flag <VALUE>" line to the next option's.
        let lines: Vec<&str> = help.lines().map(str::trim_start).collect();
        let at = lines
            .iter()
            .position(|l| l.starts_with(&format!("{flag} ")))
            .unwrap_or_else(|| panic!("{flag} not in --help"));
        let rest = lines[at + 1..].iter().take_while(|l| !l.starts_with('-'));
        let line = std::iter::once(&lines[at])
            .chain(rest)
            .copied()
            .collect::<Vec<_>>()
            .join(" ");
        assert!(
            line.contains(&format!("[default: {value}]")),
            "{flag}: {line}"
        );
    }
    let o = granlog(
        &[
            "run",
            "--print-config",
            "--sample-dt",
            "none",
            "--samples-per-decade",
            "5",
            "--log-t-min",
            "0.5",
        ],
        &dir,
    );
    let c = granlog::Config::from_json(&String::from_utf8_lossy(&o.stdout), "printed").unwrap();
    assert_eq!(
        (
            c.record.sample_dt,
            c.record.samples_per_decade,
            c.record.log_t_min
        ),
        (None, Some(5), 0.5)
    );
    let o = granlog(
        &["run", "--samples-per-decade", "2.5", "--print-config"],
        &dir,
    );
    assert_refused(&o, "fractional samples per decade");
    let o = granlog(&["completions", "bash"], &dir);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("granlog"),
        "no completion script"
    );
}

/// What a new user met after the README (second trial): a log rewritten by another MCAP
/// tool verifies (its header names that tool); `diff --ignore` takes a comma list; a
/// recovered log's engine counts are said to be unknown, not 0; verify of a log without
/// its end message does not claim to have checked one; a damaged log given to diff is
/// pointed at recover.
#[test]
fn second_trial_of_the_readme() {
    let dir = temp_dir("second-trial");
    let run = |args: &[&str]| {
        let o = granlog(args, &dir);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    run(&[
        "run",
        "--n",
        "500",
        "--until-cpp",
        "20",
        "--out",
        "a.mcap",
        "-q",
    ]);
    crate::common::copy_log(&dir.join("a.mcap"), &dir.join("copy.mcap"), true, |m| {
        Some(m.data.to_vec())
    });
    assert!(run(&["replay", "copy.mcap", "--verify"]).starts_with("verified"));
    let o = granlog(
        &[
            "diff",
            "a.mcap",
            "copy.mcap",
            "--ignore",
            "log_time,publish_time",
        ],
        &dir,
    );
    assert_ne!(
        o.status.code(),
        Some(2),
        "a comma list is refused: {}",
        stderr(&o)
    );
    let bytes = std::fs::read(dir.join("a.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    // (A third trial: what a cut log holds verifies, but the log is not whole: exit 1.)
    let o = granlog(&["replay", "cut.mcap", "--verify"], &dir);
    assert_eq!(o.status.code(), Some(1));
    let verified = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(!verified.contains("the end message"), "{verified}");
    assert!(verified.contains("NOT COMPLETE"), "{verified}");
    let o = granlog(&["diff", "a.mcap", "cut.mcap"], &dir);
    assert_refused(&o, "diff of a cut log");
    assert!(stderr(&o).contains("granlog recover"), "{}", stderr(&o));
    run(&["recover", "cut.mcap", "rec.mcap"]);
    let info = run(&["info", "rec.mcap"]);
    assert!(info.contains("events unknown (recovered)"), "{info}");
}

#[test]
fn resuming_a_log_that_is_not_finalized_says_from_which_snapshot() {
    let dir = temp_dir("resume-cut");
    run_json(
        &dir,
        &[SMALL, &["--until-cpp", "30", "--out", "whole.mcap"]].concat(),
    );
    let resume_to = |log: &str, cpp: &str| {
        let o = granlog(
            &[
                "run",
                "-q",
                "--resume",
                log,
                "--until-cpp",
                cpp,
                "--out",
                "more.mcap",
                "--force",
            ],
            &dir,
        );
        assert_eq!(o.status.code(), Some(0), "{log}: {}", stderr(&o));
        stderr(&o)
    };
    let resume = |log: &str| resume_to(log, "40");
    // A finalized log resumes without a word.
    let said = resume("whole.mcap");
    assert!(!said.contains("warning"), "{said}");
    let whole = granlog::analysis::replay::resume_point(&dir.join("whole.mcap")).unwrap();
    assert!(whole.finalized && whole.damage.is_none());
    // Its first two thirds (as a killed run leaves it): the run goes on from an earlier
    // snapshot, and says which.
    let bytes = std::fs::read(dir.join("whole.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    let point = granlog::analysis::replay::resume_point(&dir.join("cut.mcap")).unwrap();
    assert!(!point.finalized);
    assert!(
        point.snapshot.collisions < whole.snapshot.collisions,
        "{} {}",
        point.snapshot.collisions,
        whole.snapshot.collisions
    );
    let said = resume("cut.mcap");
    assert_eq!(said.lines().count(), 1, "{said}");
    assert!(
        said.contains("warning: cut.mcap is not finalized")
            && said.contains(&format!(
                "last readable snapshot, t = {} after {} collisions",
                point.snapshot.time, point.snapshot.collisions
            )),
        "{said}"
    );
    // This cut ends where that snapshot's records end: nothing is simulated again.
    assert_eq!(point.records_end, point.snapshot.collisions);
    assert!(!said.contains("simulated again"), "{said}");
    assert_eq!(whole.records_end, whole.snapshot.collisions);
    // A cut that leaves records past its last snapshot (snapshots 2C/N = 100 apart, 5·10⁴
    // collisions: a chunk holds 32 768 records, so chunks end between snapshots; the
    // first of these fractions that does, for this seed): the warning says they are
    // simulated again, and so it does for the recovered copy, which is finalized.
    run_json(
        &dir,
        &[
            "--n",
            "1000",
            "--seed",
            "5",
            "--snapshot-every-cpp",
            "100",
            "--until-cpp",
            "200",
            "--out",
            "sparse.mcap",
        ],
    );
    let bytes = std::fs::read(dir.join("sparse.mcap")).unwrap();
    let (cut, point) = [0.72, 0.78, 0.84, 0.9, 0.95]
        .into_iter()
        .find_map(|f| {
            let cut = &bytes[..(bytes.len() as f64 * f) as usize];
            std::fs::write(dir.join("late.mcap"), cut).unwrap();
            let p = granlog::analysis::replay::resume_point(&dir.join("late.mcap")).unwrap();
            (p.records_end > p.snapshot.collisions).then_some((cut.len(), p))
        })
        .expect("a cut with records past its last snapshot");
    std::fs::write(dir.join("late.mcap"), &bytes[..cut]).unwrap();
    let overlap = format!(
        "its records of run indices {}..{} come after that snapshot and are simulated again",
        point.snapshot.collisions, point.records_end
    );
    let said = resume_to("late.mcap", "300");
    assert_eq!(said.lines().count(), 1, "{said}");
    assert!(
        point.snapshot.collisions >= 50_000,
        "{}",
        point.snapshot.collisions
    );
    assert!(
        said.contains("late.mcap is not finalized") && said.contains(&overlap),
        "{said}"
    );
    let o = granlog(&["recover", "late.mcap", "rec.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let said = resume_to("rec.mcap", "300");
    assert_eq!(said.lines().count(), 1, "{said}");
    assert!(
        said.contains("warning: rec.mcap ends after its last snapshot") && said.contains(&overlap),
        "{said}"
    );
}

#[test]
fn a_run_that_reaches_its_target_in_the_middle_of_a_collapse_says_so() {
    // ε = 0.3 at η = 0.4: the gas collapses near t = 2.39, where the target of 200
    // collisions per particle falls, before the next window of the collapse watch.
    let dir = temp_dir("collapse-at-target");
    let collapse = [
        "--law", "constant", "--eps", "0.3", "--eta", "0.4", "--n", "2000",
    ];
    let o = granlog(&[&["run", "--out", "c.mcap"][..], &collapse].concat(), &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let warned = |v: &serde_json::Value| {
        v["notes"].as_array().unwrap().iter().any(|n| {
            n["message"]
                .as_str()
                .unwrap()
                .starts_with("an inelastic collapse was under way when the run stopped")
        })
    };
    let v = info_json("c.mcap", &dir);
    assert_eq!(v["end"]["stop_reason"], "collisions_per_particle");
    assert!(warned(&v), "{v}");
    assert!(
        stderr(&o).contains("inelastic collapse was under way"),
        "{}",
        stderr(&o)
    );
    // `stats` says how the run ended and what it warned about.
    let o = granlog(&["stats", "c.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("\nrun: ended at t = ")
            && out.contains(" (stop_reason: collisions_per_particle)\n"),
        "{out}"
    );
    assert!(
        out.contains(": an inelastic collapse was under way when the run stopped"),
        "{out}"
    );
    // ε = 0.1, N = 1000: the collapse begins within the watch's first window and the
    // target (100 collisions per particle, 2C/N from 0.6 to 100 in the last 0.03 of
    // time) comes before its end. It was not warned about: the span looked at began at
    // t = 0, whose ordinary collisions hid the collapse.
    let o = granlog(
        &[
            "run",
            "--out",
            "early.mcap",
            "--law",
            "constant",
            "--eps",
            "0.1",
            "--eta",
            "0.4",
            "--n",
            "1000",
            "--until-cpp",
            "100",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(warned(&info_json("early.mcap", &dir)), "{}", stderr(&o));
    // A gas that cools without collapsing (ε = 0.9) is not warned about.
    let o = granlog(
        &[
            "run", "-q", "--out", "g.mcap", "--law", "constant", "--eps", "0.9", "--eta", "0.4",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!warned(&info_json("g.mcap", &dir)));
}

#[test]
fn a_stop_on_a_sample_time_is_one_row_of_the_temperature_series() {
    // Stopped at t = 20, on the linear grid (dt = 10): the log holds the grid's sample
    // and the end's, of one state; stats, its CSV and render show it once.
    let dir = temp_dir("stop_on_grid");
    run_json(
        &dir,
        &[SMALL, &["--until-time", "20", "--out", "g.mcap"]].concat(),
    );
    let s = log_stats(&dir.join("g.mcap"), &StatsOptions::default(), |_| {}).unwrap();
    let at_20 = s.temperature.iter().filter(|p| p.t == 20.0).count();
    assert_eq!(at_20, 1, "rows at t = 20");
    assert!(s.temperature.windows(2).all(|w| w[0].t < w[1].t));
    // The log itself keeps both: the grid's sample and the end's.
    let o = granlog(&["stats", "g.mcap", "--csv", "out"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.join("out/temperature.csv")).unwrap();
    let last: Vec<&str> = csv.lines().rev().take(2).collect();
    assert!(last[0].starts_with("20.0,"), "{}", last[0]);
    assert!(!last[1].starts_with("20.0,"), "{}", last[1]);
}
