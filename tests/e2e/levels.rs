//! The recording levels (`record.collisions`): full, compact and off, through every
//! tool. A compact log is the full log's physics with t and g left to the replay: every
//! tool gives the same answers from it; a log without collisions says what it lacks.

use std::path::Path;

use crate::common::{assert_refused, granlog, stderr, temp_dir};

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The same run at the three levels, in `dir`: full.mcap, compact.mcap, off.mcap.
fn three_levels(dir: &Path) {
    for level in ["full", "compact", "off"] {
        let out = format!("{level}.mcap");
        let o = granlog(
            &[
                "run",
                "--n",
                "300",
                "--until-cpp",
                "30",
                "--seed",
                "5",
                "--snapshot-every-cpp",
                "10",
                "--record-collisions",
                level,
                "--out",
                &out,
                "-q",
            ],
            dir,
        );
        assert!(o.status.success(), "{level}: {}", stderr(&o));
    }
}

#[test]
fn a_compact_log_answers_as_the_full_one_at_a_third_of_the_size() {
    let dir = temp_dir("levels-compact");
    three_levels(&dir);
    let size = |f: &str| std::fs::metadata(dir.join(f)).unwrap().len();
    let (full, compact, off) = (size("full.mcap"), size("compact.mcap"), size("off.mcap"));
    assert!(off < compact && compact < full, "{off} {compact} {full}");
    // The collision records alone: compact well under half of full.
    assert!(
        (compact - off) * 2 < full - off,
        "compact records {} bytes, full {}",
        compact - off,
        full - off
    );

    let info = stdout(&granlog(&["info", "compact.mcap"], &dir));
    assert!(
        info.contains("recording    collisions recorded compact"),
        "{info}"
    );
    assert!(info.contains("complete"), "{info}");

    let v = granlog(&["replay", "--verify", "compact.mcap"], &dir);
    assert!(v.status.success(), "{}", stdout(&v));
    assert!(
        stdout(&v).contains("4500 collision records replayed"),
        "{}",
        stdout(&v)
    );

    // stats: the same tables.
    let tables = |f: &str| {
        let o = granlog(&["stats", f, "--json"], &dir);
        assert!(o.status.success(), "{}", stderr(&o));
        let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v.as_object_mut().unwrap().remove("log");
        v["config"]["record"]["collisions"] = "-".into();
        v
    };
    assert_eq!(tables("full.mcap"), tables("compact.mcap"));

    // replay --at: the same state, bit for bit.
    for f in ["full", "compact"] {
        let o = granlog(
            &[
                "replay",
                &format!("{f}.mcap"),
                "--at",
                "17.5",
                "--out",
                &format!("{f}-at.csv"),
            ],
            &dir,
        );
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert_eq!(
        std::fs::read(dir.join("full-at.csv")).unwrap(),
        std::fs::read(dir.join("compact-at.csv")).unwrap()
    );

    // diff: every record the same; only the level differs.
    let d = granlog(&["diff", "full.mcap", "compact.mcap"], &dir);
    let text = stdout(&d);
    assert_eq!(d.status.code(), Some(1), "{text}");
    assert!(text.contains("start.config.record.collisions"), "{text}");
    assert!(
        text.contains("the runs agree: 4500 collision records"),
        "{text}"
    );
    assert!(
        !text.contains("differing records") && !text.contains("first divergence"),
        "{text}"
    );
    let d = granlog(
        &[
            "diff",
            "full.mcap",
            "compact.mcap",
            "--ignore",
            "start.config.record.collisions",
        ],
        &dir,
    );
    assert_eq!(d.status.code(), Some(0), "{}", stdout(&d));

    // A compact log cut short: what it holds verifies, the log does not (exit 1); it
    // recovers to a clean prefix that verifies.
    let bytes = std::fs::read(dir.join("compact.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    let v = granlog(&["replay", "--verify", "cut.mcap"], &dir);
    assert_eq!(v.status.code(), Some(1), "{}", stdout(&v));
    assert!(stdout(&v).contains("NOT COMPLETE"), "{}", stdout(&v));
    let r = granlog(&["recover", "cut.mcap", "rec.mcap"], &dir);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = granlog(&["replay", "--verify", "rec.mcap"], &dir);
    assert!(v.status.success(), "{}", stdout(&v));
    // And resumes into the same run as the uninterrupted one.
    let o = granlog(
        &[
            "run",
            "--resume",
            "rec.mcap",
            "--until-cpp",
            "30",
            "--out",
            "resumed.mcap",
            "-q",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v = granlog(&["replay", "--verify", "resumed.mcap"], &dir);
    assert!(v.status.success(), "{}", stdout(&v));
}

#[test]
fn a_log_without_collisions_says_what_it_lacks() {
    let dir = temp_dir("levels-off");
    three_levels(&dir);
    let info = granlog(&["info", "off.mcap"], &dir);
    let text = stdout(&info);
    assert!(info.status.success());
    assert!(
        text.contains("complete") && text.contains("collisions not recorded"),
        "{text}"
    );

    assert!(
        text.contains("collisions   not recorded (record.collisions = off); the run made 4500"),
        "{text}"
    );
    let json = granlog(&["stats", "off.mcap", "--json"], &dir);
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert!(v["impact_speeds"].is_null() && v["collisions"].as_array().unwrap().is_empty());

    // A cut log without records recovers to its samples and snapshots, and resumes.
    let bytes = std::fs::read(dir.join("off.mcap")).unwrap();
    std::fs::write(dir.join("off-cut.mcap"), &bytes[..bytes.len() * 3 / 4]).unwrap();
    let r = granlog(&["recover", "off-cut.mcap", "off-rec.mcap"], &dir);
    assert!(r.status.success(), "{}", stderr(&r));
    let info = stdout(&granlog(&["info", "off-rec.mcap"], &dir));
    assert!(
        info.contains("complete (finalized; run ended: recovered)"),
        "{info}"
    );
    let o = granlog(
        &[
            "run",
            "--resume",
            "off-rec.mcap",
            "--until-cpp",
            "40",
            "--out",
            "off-rec-more.mcap",
            "-q",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));

    let v = granlog(&["replay", "--verify", "off.mcap"], &dir);
    assert_refused(&v, "verify of an off log");
    assert!(
        stderr(&v).contains("records no collisions"),
        "{}",
        stderr(&v)
    );

    // replay --at: only at a snapshot's time (t = 0 is one).
    let at = granlog(&["replay", "off.mcap", "--at", "3", "--out", "x.csv"], &dir);
    assert_refused(&at, "replay --at between snapshots");
    assert!(
        stderr(&at).contains("only at its snapshots' times"),
        "{}",
        stderr(&at)
    );
    let at = granlog(
        &["replay", "off.mcap", "--at", "0", "--out", "x0.csv"],
        &dir,
    );
    assert!(at.status.success(), "{}", stderr(&at));

    // stats: the temperature and the snapshots, and a line on what needs collisions.
    let s = granlog(&["stats", "off.mcap"], &dir);
    let text = stdout(&s);
    assert!(s.status.success(), "{}", stderr(&s));
    assert!(
        text.contains("none, this log records no collisions"),
        "{text}"
    );
    assert!(!text.contains("NOT complete"), "{text}");
    let full = stdout(&granlog(&["stats", "full.mcap"], &dir));
    let section = |t: &str, from: &str| t[t.find(from).unwrap()..].to_string();
    assert_eq!(section(&text, "\nsnapshots"), section(&full, "\nsnapshots"));

    let d = granlog(&["diff", "full.mcap", "off.mcap"], &dir);
    assert!(
        stdout(&d).contains("collision records not compared: B records no collisions"),
        "{}",
        stdout(&d)
    );
    // diff of two off logs: samples and snapshots compared.
    let d = granlog(&["diff", "off.mcap", "off.mcap"], &dir);
    assert_eq!(d.status.code(), Some(0), "{}", stdout(&d));

    // Resumed from its last snapshot, with the energy dissipated from its last sample.
    let o = granlog(
        &[
            "run",
            "--resume",
            "off.mcap",
            "--until-cpp",
            "40",
            "--out",
            "more.mcap",
            "-q",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = granlog(
        &[
            "run",
            "--resume",
            "full.mcap",
            "--until-cpp",
            "40",
            "--out",
            "more-full.mcap",
            "-q",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let end = |f: &str| {
        let o = granlog(&["info", f, "--json"], &dir);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["end"].clone()
    };
    let (a, b) = (end("more.mcap"), end("more-full.mcap"));
    assert!(!a.is_null());
    for key in ["t", "collisions", "temperature", "dissipated"] {
        assert_eq!(a[key], b[key], "{key}: {a} vs {b}");
    }

    // The level's name is checked on the command line.
    let o = granlog(
        &["run", "--record-collisions", "some", "--out", "y.mcap"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("full, compact or off"),
        "{}",
        stderr(&o)
    );
}
