//! `granlog diff`: regression comparison of two logs.

use std::path::Path;
use std::process::{Command, Output};

use crate::common::{record, records, rewrite, small, temp_dir};
use granlog::analysis::diff::{diff_logs, DiffOptions};
use granlog::physics::restitution::Law;

fn diff(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_granlog"))
        .arg("diff")
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn same_seed_equal_other_seed_first_divergence_altered_record_found() {
    let dir = temp_dir("diff");
    let config = small(400, 0.2, Law::PAPER, 20.0, 1);
    record(&dir.join("a.mcap"), &config);
    record(&dir.join("b.mcap"), &config);
    record(
        &dir.join("c.mcap"),
        &granlog::Config {
            seed: 2,
            ..config.clone()
        },
    );

    let o = diff(&dir, &["a.mcap", "b.mcap"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );

    let o = diff(&dir, &["a.mcap", "c.mcap"]);
    assert_eq!(o.status.code(), Some(1));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("start.config.seed: 1 vs 2"), "{text}");
    let (ra, rc) = (records(&dir.join("a.mcap")), records(&dir.join("c.mcap")));
    let first = (0..ra.len().min(rc.len()))
        .find(|&k| ra[k] != rc[k])
        .unwrap() as u64;
    let report = diff_logs(
        &dir.join("a.mcap"),
        &dir.join("c.mcap"),
        &DiffOptions::default(),
    )
    .unwrap();
    assert_eq!(report.first_divergence.as_ref().unwrap().index, first);
    assert!(
        text.contains(&format!("first divergence at collision {first} ")),
        "{text}"
    );

    // One record altered by one ulp of g: that exact record, and only it.
    let target = 1234u64;
    rewrite(&dir.join("a.mcap"), &dir.join("altered.mcap"), |b| {
        let k = target.wrapping_sub(b.first_index) as usize;
        if k < b.len() {
            b.g[k] = f64::from_bits(b.g[k].to_bits() + 1);
        }
    });
    let report = diff_logs(
        &dir.join("a.mcap"),
        &dir.join("altered.mcap"),
        &DiffOptions::default(),
    )
    .unwrap();
    let d = report.first_divergence.clone().unwrap();
    assert_eq!((d.index, d.field.as_str()), (target, "g"));
    assert_eq!(d.t, ra[target as usize].t);
    assert_eq!(report.differing_records, 1);
    let o = diff(&dir, &["a.mcap", "altered.mcap", "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["first_divergence"]["index"], target);
    assert_eq!(v["equal"], false);
    // Within a relative tolerance, or with g ignored, it is equal.
    let o = diff(&dir, &["a.mcap", "altered.mcap", "--rel", "1e-12"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let o = diff(&dir, &["a.mcap", "altered.mcap", "--ignore", "g"]);
    assert_eq!(o.status.code(), Some(0));
}

#[test]
fn statistical_comparison() {
    let dir = temp_dir("diff-stats");
    let base = small(2000, 0.1, Law::Constant { eps: 0.9, tc: None }, 60.0, 3);
    record(&dir.join("s1.mcap"), &base);
    record(
        &dir.join("s2.mcap"),
        &granlog::Config {
            seed: 4,
            ..base.clone()
        },
    );
    // The paper's law against constant eps* over the same span: the step law's elastic
    // collisions at low speeds slow the cooling down.
    let step = small(
        2000,
        0.1,
        Law::Step {
            eps_star: 0.9,
            g_star: 0.3,
        },
        60.0,
        3,
    );
    record(&dir.join("step.mcap"), &step);
    let o = diff(&dir, &["s1.mcap", "s2.mcap", "--stats"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{text}");
    assert!(text.contains("statistically equal"));
    let o = diff(&dir, &["s1.mcap", "step.mcap", "--stats"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(text.contains("DIFFERENT"));
}

#[test]
fn damaged_and_foreign_files_are_errors() {
    let dir = temp_dir("diff-bad");
    record(&dir.join("a.mcap"), &small(300, 0.1, Law::PAPER, 5.0, 5));
    std::fs::write(dir.join("junk.mcap"), b"not a log").unwrap();
    for args in [
        &["a.mcap", "junk.mcap"][..],
        &["junk.mcap", "a.mcap"],
        &["a.mcap", "missing.mcap"],
        &["a.mcap", "a.mcap", "--rel", "-1"],
    ] {
        let o = diff(&dir, args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert_eq!(
            String::from_utf8_lossy(&o.stderr).lines().count(),
            1,
            "{args:?}"
        );
    }
}

/// A resumed run against the whole run it continues: paired by run index, sample time
/// and snapshot index over what both hold (by position, every record differed); and a
/// continuation of another run is told apart.
#[test]
fn a_resumed_run_is_compared_with_the_part_of_the_whole_run_it_continues() {
    let dir = temp_dir("diff-resumed");
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_granlog"))
            .arg("run")
            .args(["-q", "--n", "600", "--snapshot-every-cpp", "5"])
            .args(args)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run(&["--until-cpp", "20", "--out", "whole.mcap"]);
    run(&["--until-cpp", "10", "--out", "half.mcap"]);
    run(&[
        "--resume",
        "half.mcap",
        "--until-cpp",
        "20",
        "--out",
        "rest.mcap",
    ]);
    run(&["--until-cpp", "10", "--seed", "2", "--out", "other.mcap"]);
    run(&[
        "--resume",
        "other.mcap",
        "--until-cpp",
        "20",
        "--out",
        "other-rest.mcap",
    ]);
    for (a, b) in [("whole.mcap", "rest.mcap"), ("rest.mcap", "whole.mcap")] {
        let o = diff(&dir, &[a, b]);
        let text = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(1), "{text}");
        assert!(
            text.contains("begins at collision 3000 and")
                && text.contains("0 of 3000 collision records both hold differ")
                && text.contains("the runs agree where both hold data: 3000 collision records"),
            "{text}"
        );
    }
    let o = diff(&dir, &["--json", "whole.mcap", "rest.mcap"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = &v["continuation"];
    assert_eq!(c["starts"], serde_json::json!([0, 3000]), "{v}");
    assert_eq!(c["compared"], 3000);
    assert_eq!(c["paired_snapshots"], 3, "{v}");
    assert!(c["paired_samples"].as_u64().unwrap() > 10, "{v}");
    assert_eq!(v["differing_records"], 0);
    assert_eq!(v["first_divergence"], serde_json::Value::Null);
    // A parent stopped off the snapshot marks (by time: it took a snapshot there, which
    // its continuation numbers on from), continued with --until-cpp alone (the recorded
    // until_time is replaced, not kept): the same agreement, snapshots paired by time.
    run(&["--until-time", "40", "--out", "by-time.mcap"]);
    run(&[
        "--resume",
        "by-time.mcap",
        "--until-cpp",
        "20",
        "--out",
        "by-time-rest.mcap",
    ]);
    let o = diff(&dir, &["whole.mcap", "by-time-rest.mcap"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("the runs agree where both hold data:") && !text.contains("differ;"),
        "{text}"
    );
    // Another run's continuation: its records differ from the first one they share.
    let o = diff(&dir, &["whole.mcap", "other-rest.mcap"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(
        text.contains("first divergence at collision 3000"),
        "{text}"
    );
    assert!(!text.contains("the runs agree"), "{text}");
    // Two whole runs still pair by position, as before.
    let o = diff(&dir, &["whole.mcap", "whole.mcap"]);
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(
        serde_json::from_slice::<serde_json::Value>(
            &diff(&dir, &["--json", "whole.mcap", "whole.mcap"]).stdout
        )
        .unwrap()["continuation"],
        serde_json::Value::Null
    );
}

#[test]
fn a_recovered_logs_unknown_counts_are_told_as_unknown() {
    // recover writes 0 for the end's counts it cannot know (events, crossings,
    // invalidations); diff says so rather than comparing 0 with the other's count.
    let dir = temp_dir("diff-recovered");
    record(&dir.join("a.mcap"), &small(400, 0.2, Law::PAPER, 20.0, 1));
    let bytes = std::fs::read(dir.join("a.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap.partial"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    let o = crate::common::granlog(&["recover", "cut.mcap.partial", "r.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", crate::common::stderr(&o));
    let o = diff(&dir, &["r.mcap", "a.mcap"]);
    assert_eq!(o.status.code(), Some(1));
    let out = String::from_utf8_lossy(&o.stdout);
    for key in ["events", "cell_crossings", "invalidated"] {
        let line = format!("metadata end.{key}: unknown (a recovered log) vs ");
        assert!(out.contains(&line), "{key}: {out}");
    }
    // The verdict: what the recovered copy holds is the original's beginning.
    assert!(
        out.contains("the runs agree as far as A goes: A holds the first ")
            && out.contains(" of B's 4000 collision records, and its energy samples and snapshots are B's first ones"),
        "{out}"
    );
    let o = diff(&dir, &["a.mcap", "r.mcap"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("the runs agree as far as B goes"), "{out}");
    // Two recovered copies agree on what they do not know.
    let o = crate::common::granlog(&["recover", "cut.mcap.partial", "s.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", crate::common::stderr(&o));
    let o = diff(&dir, &["r.mcap", "s.mcap"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!out.contains("unknown"), "{out}");
}

#[test]
fn a_run_stopped_earlier_agrees_up_to_its_stop() {
    // The same experiment stopped earlier (off its snapshot marks, then on a sample grid
    // point): its end sample and final snapshot, taken at its stop, are no differences
    // from the longer run's next ones.
    let dir = temp_dir("diff-stopped-earlier");
    let long = small(400, 0.2, Law::PAPER, 40.0, 3);
    let mut short = long.clone();
    short.stop.until_cpp = Some(27.0);
    let mut at_time = long.clone();
    at_time.stop = granlog::config::StopConfig {
        until_time: Some(20.0),
        ..Default::default()
    };
    record(&dir.join("long.mcap"), &long);
    record(&dir.join("short.mcap"), &short);
    let timed = record(&dir.join("timed.mcap"), &at_time);
    assert_eq!(
        timed.samples.iter().filter(|s| s.t == 20.0).count(),
        2,
        "a grid sample and the end sample at t = 20"
    );
    for (a, b, shorter, items) in [
        ("short.mcap", "long.mcap", "A", "its end sample (t = "),
        ("long.mcap", "short.mcap", "B", "its end sample (t = "),
        (
            "timed.mcap",
            "long.mcap",
            "A",
            "its end sample (t = 20) and its final snapshot (t = 20)",
        ),
    ] {
        let o = diff(&dir, &[a, b]);
        assert_eq!(o.status.code(), Some(1), "{a} {b}");
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            !out.contains("energy sample differs") && !out.contains("snapshot differs"),
            "{a} {b}: {out}"
        );
        assert!(
            out.contains(&format!("{shorter} stopped earlier: {items}"))
                && out.contains("which it takes at its stop, "),
            "{a} {b}: {out}"
        );
        assert!(
            out.contains(&format!("the runs agree as far as {shorter} goes"))
                && out.contains("its energy samples and snapshots before its stop are"),
            "{a} {b}: {out}"
        );
        let json: serde_json::Value =
            serde_json::from_slice(&diff(&dir, &["--json", a, b]).stdout).unwrap();
        assert_eq!(json["at_stop"]["log"], shorter);
        assert_eq!(json["differing_samples"][0], 0);
    }
    // A run of another seed stopped earlier: its end sample counts as a difference.
    let mut other = short.clone();
    other.seed = 4;
    let other_run = record(&dir.join("other.mcap"), &other);
    let json: serde_json::Value =
        serde_json::from_slice(&diff(&dir, &["--json", "other.mcap", "long.mcap"]).stdout).unwrap();
    assert_eq!(json["at_stop"], serde_json::Value::Null);
    assert_eq!(json["differing_samples"][0], other_run.samples.len() as u64);
}
