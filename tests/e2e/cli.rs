//! The `granlog` command line, end to end.

use std::process::Command;

use crate::common::{assert_refused, granlog, info_json, start_long_run, stderr, temp_dir};

/// Small, quick run flags.
const QUICK: &[&str] = &["--n", "300", "--until-cpp", "5", "-q"];

#[test]
fn bad_input_gives_one_line_and_exit_2_and_no_file() {
    let dir = temp_dir("bad-input");
    std::fs::write(dir.join("malformed.json"), "{ \"n\": 100, ").unwrap();
    std::fs::write(
        dir.join("unknown.json"),
        "{ \"n\": 100, \"temperature\": 2 }",
    )
    .unwrap();
    std::fs::write(dir.join("wrongtype.json"), "{ \"n\": \"many\" }").unwrap();
    let cases: &[&[&str]] = &[
        &["--eta", "0"],
        &["--eta", "-0.1"],
        &["--eta", "0.7"],
        &["--eta", "NaN"],
        &["--n", "2000", "--eta", "0.54"], // valid, but placement stalls
        &["--eps", "1.5"],
        &["--eps", "0"],
        &["--law", "constant", "--eps", "-1"],
        &["--law", "constant"],
        &["--g-star", "-0.1"],
        &["--n", "1"],
        &["--n", "abc"],
        &["--n", "-5"],
        &["--n", "2.5"],
        &["--seed", "-1"],
        &["--n", "4000000000"], // far more memory than any test machine has
        &["--t0", "inf"],
        &["--t0", "-1"],
        &["--eta", "inf"],
        &["--g-star", "NaN"],
        &["--until-time", "-5"],
        &["--wall-limit", "NaN"],
        &["--check-every", "0"],
        &["--until-cpp", "NaN"],
        &["--law", "elastic", "--eps", "0.5"],
        &["--law", "viscoelastic", "--beta", "10"],
        &["--config", "malformed.json"],
        &["--config", "unknown.json"],
        &["--config", "wrongtype.json"],
        &["--config", "missing.json"],
        &["--bogus-flag"],
    ];
    for (k, case) in cases.iter().enumerate() {
        let out = format!("bad{k}.mcap");
        let mut args = vec!["run", "--out", &out, "-q"];
        args.extend_from_slice(case);
        let o = granlog(&args, &dir);
        assert_refused(&o, &format!("{case:?}"));
        assert!(!dir.join(&out).exists(), "{case:?} left a file behind");
    }
}

/// A constant-ε gas cools by Haff's law and nearly stops colliding; its linear sample grid
/// then outpaces the collisions, and the run says so (once, and not with `-q`).
#[test]
fn a_gas_that_stops_colliding_is_warned_about_its_sample_grid() {
    let dir = temp_dir("sampling-warning");
    let args = [
        "run",
        "--no-record",
        "--n",
        "14",
        "--eta",
        "0.15",
        "--law",
        "constant",
        "--eps",
        "0.8",
        "--until-time",
        "2e7",
    ];
    let o = granlog(&args, &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let err = stderr(&o);
    let warnings: Vec<&str> = err.lines().filter(|l| l.contains("warning")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(
        warnings[0].starts_with("granlog: warning: 1000000 energy samples"),
        "{err}"
    );
    assert!(warnings[0].contains("record.sample_dt = 10"), "{err}");
    let o = granlog(&[&args[..], &["-q"]].concat(), &dir);
    assert_eq!(o.status.code(), Some(0));
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
    // A gas that keeps colliding gets none.
    let o = granlog(
        &["run", "--no-record", "--n", "300", "--until-cpp", "5"],
        &dir,
    );
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
}

/// The benchmark refuses bad arguments at once, in one line, before any run.
#[test]
fn bench_refuses_bad_arguments_in_one_line() {
    let dir = temp_dir("bench-bad");
    let cases: &[&[&str]] = &[
        &["--repeats", "0"],
        &["--sizes", "7"],
        &["--sizes", "2e5"],
        &["--baseline", "/nonexistent/granlog"],
        &["--baseline", "/bin/true"],
        &["--baseline", "notes.txt"], // a file here, not a program on the PATH
    ];
    std::fs::write(dir.join("notes.txt"), "not a program").unwrap();
    for case in cases {
        let o = granlog(&[&["bench", "--no-queue"], *case].concat(), &dir);
        assert_refused(&o, &format!("{case:?}"));
    }
}

#[test]
fn unwritable_output_and_existing_output() {
    let dir = temp_dir("unwritable");
    let o = granlog(
        &[&["run", "--out", "/nonexistent-dir/x.mcap"], QUICK].concat(),
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("/nonexistent-dir/x.mcap"),
        "{}",
        stderr(&o)
    );

    std::fs::write(dir.join("keep.mcap"), b"precious").unwrap();
    let o = granlog(&[&["run", "--out", "keep.mcap"], QUICK].concat(), &dir);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("keep.mcap")).unwrap(), b"precious");

    let o = granlog(
        &[&["run", "--out", "keep.mcap", "--force"], QUICK].concat(),
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_ne!(std::fs::read(dir.join("keep.mcap")).unwrap(), b"precious");
}

#[test]
fn print_config_round_trips_through_config() {
    let dir = temp_dir("print-config");
    let o = granlog(
        &[
            "run",
            "--print-config",
            "--n",
            "321",
            "--law",
            "constant",
            "--eps",
            "0.8",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0));
    let text = String::from_utf8(o.stdout).unwrap();
    let config = granlog::Config::from_json(&text, "stdout").unwrap();
    assert_eq!(config.n, 321);
    std::fs::write(dir.join("c.json"), &text).unwrap();
    let o = granlog(&["run", "--config", "c.json", "--print-config"], &dir);
    assert_eq!(String::from_utf8(o.stdout).unwrap(), text);
}

#[test]
fn run_then_info() {
    let dir = temp_dir("run-info");
    let o = granlog(
        &[&["run", "--out", "r.mcap", "--seed", "5"], QUICK].concat(),
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let summary = String::from_utf8(o.stdout).unwrap();
    for needle in [
        "collisions per particle",
        "M collisions/s",
        "bytes per collision",
        "peak memory",
    ] {
        assert!(
            summary.contains(needle),
            "summary lacks {needle}: {summary}"
        );
    }
    let o = granlog(&["info", "r.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("complete (finalized"), "{text}");
    assert!(text.contains("750 (5.00 collisions per particle"), "{text}");
    let v = info_json("r.mcap", &dir);
    assert_eq!(v["seed"], 5);
    assert_eq!(v["complete"], true);
    assert_eq!(v["collisions"], 750);
    // Snapshots every 50 collisions per particle by default: only the start and the end.
    assert_eq!(v["snapshots"], 2);
    assert_eq!(v["messages"]["/snapshots"], 2);

    let o = granlog(&["info", "missing.mcap"], &dir);
    assert_eq!(o.status.code(), Some(2));
    std::fs::write(dir.join("junk.mcap"), b"junk").unwrap();
    let o = granlog(&["info", "junk.mcap"], &dir);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).lines().count(), 1);
}

#[test]
fn no_record_writes_nothing() {
    let dir = temp_dir("no-record");
    let o = granlog(&[&["run", "--no-record"], QUICK].concat(), &dir);
    assert_eq!(o.status.code(), Some(0));
    assert!(std::fs::read_dir(&dir).unwrap().next().is_none());
}

/// Starts a long run, sends it `signal` once it is going (`times` times, 5 ms apart), and
/// checks that the log it leaves is finalized, marked interrupted by that signal, and
/// verifies.
#[cfg(unix)]
fn signal_finishes_the_log(signal: &str, exit: i32, times: usize) {
    let dir = temp_dir(&format!("signal-{signal}-{times}"));
    let mut child = start_long_run(&dir, "i.mcap", 2000, 700);
    for _ in 0..times {
        let killed = Command::new("kill")
            .args([&format!("-{signal}"), &child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(exit));
    let v = info_json("i.mcap", &dir);
    assert_eq!(v["complete"], true, "{v}");
    assert_eq!(v["end"]["stop_reason"], "interrupted");
    assert_eq!(v["end"]["signal"], format!("SIG{signal}"));
    assert!(v["collisions"].as_u64().unwrap() > 0);
    let o = granlog(&["replay", "i.mcap", "--verify"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[cfg(unix)]
#[test]
fn sigint_finishes_the_log() {
    signal_finishes_the_log("INT", 130, 1);
}

#[cfg(unix)]
#[test]
fn sigterm_finishes_the_log() {
    signal_finishes_the_log("TERM", 143, 1);
}

/// `timeout -s INT` signals the run and then its process group: two signals at once are
/// one request (they killed the run, leaving its log unfinished, before).
#[cfg(unix)]
#[test]
fn a_signal_delivered_twice_at_once_finishes_the_log() {
    signal_finishes_the_log("INT", 130, 2);
}

#[test]
fn checked_runs_pass_and_record_the_same_log() {
    let dir = temp_dir("checked");
    let flags = ["--n", "500", "--eta", "0.3", "--until-cpp", "40", "-q"];
    let o = granlog(
        &[&["run", "--out", "plain.mcap"], &flags[..]].concat(),
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = granlog(
        &[
            &["run", "--out", "checked.mcap", "--check-every", "1000"],
            &flags[..],
        ]
        .concat(),
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("checks: 11 passed"), "{out}");
    // The records are the same; only the end message tells about the checks.
    let o = granlog(&["diff", "plain.mcap", "checked.mcap"], &dir);
    assert_eq!(o.status.code(), Some(1));
    let o = granlog(
        &[
            "diff",
            "plain.mcap",
            "checked.mcap",
            "--ignore",
            "end.checks",
        ],
        &dir,
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let v = info_json("checked.mcap", &dir);
    assert_eq!(v["end"]["checks"]["passed"], 11, "{v}");
    assert!(v["end"]["checks"]["failure"].is_null());
    let o = granlog(&["run", "--no-record", "--check-every", "0"], &dir);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn rerun_from_a_log_gives_the_same_bytes() {
    let dir = temp_dir("rerun");
    let o = granlog(
        &[
            "run",
            "--out",
            "a.mcap",
            "--n",
            "400",
            "--until-cpp",
            "10",
            "--law",
            "constant",
            "--eps",
            "0.7",
            "--seed",
            "9",
            "-q",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = granlog(&["run", "--from", "a.mcap", "--out", "b.mcap", "-q"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        std::fs::read(dir.join("a.mcap")).unwrap() == std::fs::read(dir.join("b.mcap")).unwrap()
    );
    // Flags still override what the log says.
    let o = granlog(
        &["run", "--from", "a.mcap", "--seed", "10", "--print-config"],
        &dir,
    );
    let c = granlog::Config::from_json(&String::from_utf8_lossy(&o.stdout), "stdout").unwrap();
    assert_eq!((c.seed, c.n), (10, 400));
    let o = granlog(
        &[
            "run", "--from", "a.mcap", "--out", "a.mcap", "--force", "-q",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    let o = granlog(&["run", "--from", "missing.mcap", "-q"], &dir);
    assert_eq!(o.status.code(), Some(2));
    // A log of this version is rerun without a word about versions; one of another
    // version is rerun with a note that the same config may give another log.
    let o = granlog(&["run", "--from", "a.mcap", "--out", "c.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains("recorded by granlog"),
        "{}",
        stderr(&o)
    );
    let old =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/format-v4.mcap");
    let o = granlog(
        &[
            "run",
            "--from",
            old.to_str().unwrap(),
            "--out",
            "d.mcap",
            "--until-cpp",
            "1",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let note = format!(
        "was recorded by granlog 0.1.0; this is granlog {}",
        env!("CARGO_PKG_VERSION")
    );
    assert!(stderr(&o).contains(&note), "{}", stderr(&o));
}

#[test]
fn resume_continues_the_collision_stream_exactly() {
    let dir = temp_dir("resume");
    // A dilute gas, whose engine widens its cells on the way (`Engine::review_grid`): the
    // resumed engine starts from the packing fraction's grid again and widens at other
    // collisions, which must not change one of them.
    let common = [
        "--n",
        "400",
        "--eta",
        "0.02",
        "--seed",
        "3",
        "--snapshot-every-cpp",
        "25",
        "-q",
    ];
    let run = |extra: &[&str]| {
        let mut args = vec!["run"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&common);
        let o = granlog(&args, &dir);
        assert_eq!(o.status.code(), Some(0), "{extra:?}: {}", stderr(&o));
    };
    run(&["--out", "full.mcap", "--until-cpp", "200"]);
    run(&["--out", "half.mcap", "--until-cpp", "100"]);
    let o = granlog(
        &[
            "run",
            "--resume",
            "half.mcap",
            "--out",
            "rest.mcap",
            "--until-cpp",
            "200",
            "-q",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let records = |name: &str| crate::common::records(&dir.join(name));
    let (full, mut joined) = (records("full.mcap"), records("half.mcap"));
    assert_eq!(joined.len(), 20_000);
    joined.extend(records("rest.mcap"));
    assert_eq!(joined.len(), full.len());
    assert!(
        joined == full,
        "half + resumed differs from the uninterrupted run"
    );
    // The resumed log is a log like any other: it verifies and its snapshots continue.
    let o = granlog(&["replay", "--verify", "rest.mcap"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let o = granlog(
        &[
            "diff",
            "full.mcap",
            "rest.mcap",
            "--ignore",
            "start.derived.resumed_from.log",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(1)); // different files, of course
                                          // Nothing left to do, or a bad log: refused.
    let o = granlog(
        &[
            "run",
            "--resume",
            "half.mcap",
            "--out",
            "x.mcap",
            "--until-cpp",
            "50",
            "-q",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("already at"), "{}", stderr(&o));
    // A temperature floor the last snapshot is already below: refused alike (it ran one
    // collision and stopped).
    let o = granlog(
        &[
            "run",
            "--resume",
            "half.mcap",
            "--out",
            "x.mcap",
            "--until-cpp",
            "150",
            "--t-floor",
            "0.9",
            "-q",
        ],
        &dir,
    );
    assert_refused(&o, "a floor already reached");
    assert!(
        stderr(&o).contains("at or past the stop t_floor = 0.9"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.join("x.mcap").exists());
    let o = granlog(
        &["run", "--resume", "missing.mcap", "--out", "y.mcap", "-q"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    // A continuation simulates what the recorded run did: a flag that changes the disks,
    // the box, T0 or the law is refused (it ran, and wrote overlapping disks, before);
    // the recorded values themselves pass.
    for (flags, key) in [
        (&["--eta", "0.2"][..], "eta"),
        (&["--t0", "5"], "t0"),
        (&["--law", "constant", "--eps", "0.9"], "law"),
        // Another law not completed by its flags: refused as another law.
        (&["--law", "constant"], "law"),
        (&["--eps", "0.5"], "law"),
        (&["--n", "5000"], "n"),
        (&["--seed", "4"], "seed"),
    ] {
        let base = [
            "run",
            "--resume",
            "half.mcap",
            "--out",
            "z.mcap",
            "--until-cpp",
            "150",
        ];
        let o = granlog(&[&base[..], flags].concat(), &dir);
        assert_refused(&o, key);
        assert!(
            stderr(&o).contains(&format!("whose {key} is")) && stderr(&o).contains("--from"),
            "{key}: {}",
            stderr(&o)
        );
        assert!(!dir.join("z.mcap").exists(), "{key}: a log was written");
    }
    let o = granlog(
        &[
            "run",
            "--resume",
            "half.mcap",
            "--out",
            "z.mcap",
            "--until-cpp",
            "150",
            "--eta",
            "0.02",
            "--seed",
            "3",
            "-q",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn inelastic_collapse_is_detected_and_the_log_kept() {
    let dir = temp_dir("collapse");
    let args = [
        "--n",
        "1000",
        "--eta",
        "0.4",
        "--law",
        "constant",
        "--eps",
        "0.2",
        "--until-cpp",
        "2000",
        "-q",
    ];
    let o = granlog(&[&["run", "--out", "c.mcap"], &args[..]].concat(), &dir);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("inelastic collapse") && err.lines().count() == 1,
        "{err}"
    );
    let v = info_json("c.mcap", &dir);
    assert_eq!(v["complete"], true);
    assert_eq!(v["end"]["stop_reason"], "inelastic_collapse");
    // The TC model prevents it.
    let o = granlog(
        &[&["run", "--out", "tc.mcap", "--tc", "1e-3"], &args[..]].concat(),
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn an_output_equal_to_an_input_log_is_refused_and_the_input_kept() {
    let dir = temp_dir("same-output");
    let o = granlog(&[&["run", "--out", "a.mcap"], QUICK].concat(), &dir);
    assert_eq!(o.status.code(), Some(0));
    let before = std::fs::read(dir.join("a.mcap")).unwrap();
    for args in [
        &[
            "run",
            "--resume",
            "a.mcap",
            "--out",
            "a.mcap",
            "--until-cpp",
            "10",
            "--force",
        ][..],
        &[
            "run",
            "--resume",
            "a.mcap",
            "--out",
            "./a.mcap",
            "--until-cpp",
            "10",
            "--force",
        ],
        &["run", "--from", "a.mcap", "--out", "a.mcap", "--force"],
        &["recover", "a.mcap", "a.mcap", "--force"],
    ] {
        let o = granlog(args, &dir);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert_eq!(stderr(&o).lines().count(), 1, "{args:?}: {}", stderr(&o));
        assert_eq!(
            std::fs::read(dir.join("a.mcap")).unwrap(),
            before,
            "{args:?}"
        );
    }
    // A missing input is named as missing, not mistaken for the output.
    for args in [
        &["recover", "missing.mcap", "out.mcap"][..],
        &[
            "run",
            "--resume",
            "missing.mcap",
            "--out",
            "out.mcap",
            "--until-cpp",
            "3",
        ],
    ] {
        let o = granlog(args, &dir);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(
            stderr(&o).contains("missing.mcap: No such file"),
            "{}",
            stderr(&o)
        );
    }
}

#[test]
fn disks_at_rest_end_the_run_at_once() {
    // T0 = 0: nothing moves, nothing ever will; the run ends (no_events), log complete.
    let dir = temp_dir("at-rest");
    let o = granlog(
        &["run", "--out", "rest.mcap", "--t0", "0", "--n", "200", "-q"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = info_json("rest.mcap", &dir);
    assert_eq!(v["complete"], true);
    assert_eq!(v["end"]["stop_reason"], "no_events");
    assert_eq!(v["collisions"], 0);
    // Its statistics say what is undefined instead of printing NaN, inf, or an a2 of -1
    // for velocities that are all zero.
    let o = granlog(&["stats", "rest.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    for bad in ["NaN", "inf", "-1.0000"] {
        assert!(!text.contains(bad), "{bad} in\n{text}");
    }
    assert!(
        text.contains("impact speeds: no collision records"),
        "{text}"
    );
    // Its pictures: the disks drawn, and a warning that T(t) and f(c) have nothing to
    // show (f(c) drew one point at c = 0 for velocities all zero).
    let o = granlog(
        &["render", "rest.mcap", "--out", "fig", "--size", "100"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the disks are at rest (T0 = 0)"),
        "{}",
        stderr(&o)
    );
    // Nor has the clustering plot a snapshot past 2C/N = 0 to draw.
    assert!(
        stderr(&o).contains("no snapshot after the initial one: clustering.png has nothing"),
        "{}",
        stderr(&o)
    );
    assert!(dir.join("fig/snapshot_0000.png").exists());
    // Nor does the run's summary give bytes per collision for no collisions.
    let o = granlog(
        &["run", "--out", "rest2.mcap", "--t0", "0", "--n", "200"],
        &dir,
    );
    let summary = stderr(&o) + &String::from_utf8_lossy(&o.stdout);
    assert!(!summary.contains("per collision"), "{summary}");
    assert!(summary.contains("1 snapshot,"), "{summary}");
}

#[test]
fn very_fast_and_very_slow_gases_run_and_verify() {
    // Twelve orders of magnitude either way (the time grid of the samples scaled to
    // match): the run completes and every log verifies by replay.
    let dir = temp_dir("speeds");
    for (k, (t0, time_scale)) in [(1e12, 1e-6), (1e-12, 1e6)].into_iter().enumerate() {
        let config = format!(
            r#"{{"n": 300, "t0": {t0:e}, "restitution": {{"law": "constant", "eps": 0.9}},
               "stop": {{"until_cpp": 10}},
               "record": {{"sample_dt": {:e}, "log_t_min": {:e}}}}}"#,
            10.0 * time_scale,
            0.01 * time_scale
        );
        let file = format!("s{k}.json");
        std::fs::write(dir.join(&file), config).unwrap();
        let out = format!("s{k}.mcap");
        let o = granlog(&["run", "--config", &file, "--out", &out, "-q"], &dir);
        assert_eq!(o.status.code(), Some(0), "{t0}: {}", stderr(&o));
        let o = granlog(&["replay", &out, "--verify"], &dir);
        assert_eq!(o.status.code(), Some(0), "{t0}: {}", stderr(&o));
    }
}

#[test]
fn counts_take_plain_words_and_powers_of_ten() {
    let dir = temp_dir("counts");
    let o = granlog(&["run", "--n", "-5", "--no-record"], &dir);
    assert!(
        stderr(&o).contains("'-5' for '--n <N>': must be 0 or more"),
        "{}",
        stderr(&o)
    );
    let o = granlog(
        &[
            "run",
            "--n",
            "3e2",
            "--until-cpp",
            "1",
            "--no-record",
            "--json",
            "-q",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["n"], 300);
}

#[test]
fn no_command_prints_the_help_and_is_a_usage_error() {
    let dir = temp_dir("no-command");
    for args in [&[][..], &["sweep"][..]] {
        let o = granlog(args, &dir);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = stderr(&o);
        assert!(err.contains("Usage: granlog"), "{args:?}: {err}");
        assert!(o.stdout.is_empty(), "{args:?}: help on stdout");
    }
    // Asked for, the help is a success, on stdout.
    let o = granlog(&["--help"], &dir);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("Usage: granlog"));
}
