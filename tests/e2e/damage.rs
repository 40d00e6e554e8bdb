//! Damaged, foreign and unfinished logs: every tool says what is wrong in one line (exit
//! 2) or reads what is valid and says what it skipped; never a panic, never a silent
//! wrong answer. And a killed run's log is recovered.

use std::path::Path;
use std::process::Command;

use crate::common::{
    assert_refused, granlog, info_json, record, rewrite_messages, small, start_long_run, stderr,
    temp_dir,
};
use granlog::analysis::verify::verify_log;
use granlog::log::{read_log, Flow};
use granlog::physics::restitution::Law;

/// Every reading tool on `file`: exit 0, or exit 2 with one line on stderr; never a
/// panic (101) or a signal.
fn every_tool_copes(file: &str, dir: &Path) {
    let tools: &[&[&str]] = &[
        &["info", file],
        &["replay", file, "--verify"],
        &["replay", file, "--at", "5"],
        &["stats", file],
        &["diff", file, file],
    ];
    for args in tools {
        let o = granlog(args, dir);
        let err = String::from_utf8_lossy(&o.stderr);
        let lines = err.lines().filter(|l| !l.trim().is_empty()).count();
        match o.status.code() {
            Some(0) | Some(1) => {}
            Some(2) => assert_eq!(lines, 1, "{args:?}: not one line: {err}"),
            other => panic!("{args:?} ended with {other:?}: {err}"),
        }
    }
}

#[test]
fn bit_flips_are_found_or_harmless() {
    let dir = temp_dir("bit-flips");
    let path = dir.join("run.mcap");
    let config = small(400, 0.2, Law::PAPER, 20.0, 41);
    record(&path, &config);
    let bytes = std::fs::read(&path).unwrap();
    let flipped = dir.join("flipped.mcap");
    let (mut found, mut harmless) = (0, 0);
    for k in 0..150 {
        let mut b = bytes.clone();
        let at = (k * 7919 + 13) % b.len();
        b[at] ^= 1 << (k % 8);
        std::fs::write(&flipped, &b).unwrap();
        // Either the damage is reported, or what is read verifies: replaying every
        // collision reproduces every snapshot and sample bit for bit.
        let summary = read_log(&flipped, |_| Ok(Flow::Continue));
        match summary {
            Err(e) => {
                assert!(!e.to_string().contains('\n'));
                found += 1;
            }
            Ok(s) if s.damage.is_some() || !s.finalized => found += 1,
            Ok(_) => match verify_log(&flipped, |_| {}) {
                Err(_) => found += 1,
                Ok(v) if v.mismatch.is_some() => found += 1,
                Ok(_) => harmless += 1,
            },
        }
    }
    assert!(
        found > 100,
        "only {found} of 150 flips were detected ({harmless} harmless)"
    );
    // And the command-line tools on a few of them.
    for k in [3usize, 50, 97] {
        let mut b = bytes.clone();
        b[bytes.len() * k / 100] ^= 0x10;
        std::fs::write(&flipped, &b).unwrap();
        every_tool_copes("flipped.mcap", &dir);
    }
}

#[test]
fn wrong_layout_versions_are_refused_in_one_line() {
    let dir = temp_dir("layout-version");
    let path = dir.join("run.mcap");
    record(&path, &small(300, 0.2, Law::PAPER, 10.0, 42));
    let bad = dir.join("v9.mcap");
    rewrite_messages(&path, &bad, |topic, data| {
        if topic == "/collisions" {
            data[0] = 9;
        }
    });
    let err = read_log(&bad, |_| Ok(Flow::Continue))
        .unwrap_err()
        .to_string();
    assert!(err.contains("layout version 9"), "{err}");
    let o = granlog(&["info", "v9.mcap"], &dir);
    assert_eq!(o.status.code(), Some(2));
    every_tool_copes("v9.mcap", &dir);
    // A snapshot of a layout from the future.
    let bad = dir.join("snap9.mcap");
    rewrite_messages(&path, &bad, |topic, data| {
        if topic == "/snapshots" {
            data[0] = 9;
        }
    });
    let o = granlog(&["replay", "snap9.mcap", "--verify"], &dir);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("layout version 9"));
    every_tool_copes("snap9.mcap", &dir);
}

#[test]
fn empty_foreign_and_truncated_files_for_every_tool() {
    let dir = temp_dir("foreign-tools");
    std::fs::write(dir.join("empty.mcap"), b"").unwrap();
    std::fs::write(dir.join("text.mcap"), b"not an MCAP file at all\n").unwrap();
    record(
        &dir.join("run.mcap"),
        &small(300, 0.2, Law::PAPER, 10.0, 43),
    );
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(dir.join("head.mcap"), &bytes[..40]).unwrap();
    std::fs::write(dir.join("five.mcap"), &bytes[..5]).unwrap();
    for (f, what) in [
        ("empty.mcap", "not an MCAP file (empty: 0 bytes)"),
        ("text.mcap", "no MCAP magic at its start"),
        ("five.mcap", "5 bytes, shorter than the MCAP magic"),
        ("head.mcap", ""),
    ] {
        let o = granlog(&["info", f], &dir);
        assert_eq!(o.status.code(), Some(2), "{f}");
        assert!(stderr(&o).contains(what), "{f}: {}", stderr(&o));
        every_tool_copes(f, &dir);
    }
    every_tool_copes("cut.mcap", &dir);
    let o = granlog(&["info", "cut.mcap"], &dir);
    assert!(String::from_utf8_lossy(&o.stdout).contains("NOT FINALIZED"));
}

#[cfg(unix)]
#[test]
fn a_killed_run_is_recovered() {
    let dir = temp_dir("kill-recover");
    let mut child = start_long_run(&dir, "k.mcap", 1000, 900);
    child.kill().unwrap(); // SIGKILL: no chance to finish the file
    child.wait().unwrap();
    // The log of a run that did not finish is named as such; the final name is free.
    assert!(!dir.join("k.mcap").exists());
    // Asked for by its final name, a tool points to it.
    let o = granlog(&["info", "k.mcap"], &dir);
    assert_refused(&o, "info of the final name");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("k.mcap.partial is beside it"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::rename(dir.join("k.mcap.partial"), dir.join("k.mcap")).unwrap();
    let v = info_json("k.mcap", &dir);
    assert_eq!(v["complete"], false, "{v}");
    let kept = v["collisions"].as_u64().unwrap();
    assert!(kept > 0);

    let o = granlog(&["recover", "k.mcap", "r.mcap"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("lost:"), "{out}");
    let v = info_json("r.mcap", &dir);
    assert_eq!(v["complete"], true, "{v}");
    assert_eq!(v["end"]["stop_reason"], "recovered");
    assert_eq!(v["collisions"].as_u64().unwrap(), kept);
    assert_eq!(v["end"]["collisions"].as_u64().unwrap(), kept);
    let o = granlog(&["replay", "r.mcap", "--verify"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    // The recovered end state: the temperature it states is the replayed one.
    let t_end = v["end"]["t"].as_f64().unwrap();
    let (config, snap) = granlog::analysis::replay::state_at(&dir.join("r.mcap"), t_end).unwrap();
    let kinetic: f64 = snap
        .vx
        .iter()
        .zip(&snap.vy)
        .map(|(x, y)| 0.5 * config.mass * (x * x + y * y))
        .sum();
    let stated = v["end"]["temperature"].as_f64().unwrap();
    let replayed = kinetic / config.n as f64;
    assert!(
        ((stated - replayed) / replayed).abs() < 1e-9,
        "{stated} vs {replayed}"
    );

    // Recovering a complete log does nothing; over its own input is refused.
    let o = granlog(&["recover", "r.mcap", "again.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0));
    assert!(!dir.join("again.mcap").exists());
    let o = granlog(&["recover", "k.mcap", "k.mcap"], &dir);
    assert_eq!(o.status.code(), Some(2));
    let o = granlog(&["recover", "k.mcap", "r.mcap"], &dir);
    assert_eq!(o.status.code(), Some(2), "an existing output needs --force");
}

/// A log a run is still writing is told as such by `info` (not as a damaged one whose
/// writer stopped), and `recover` refuses it.
#[cfg(unix)]
#[test]
fn a_log_being_written_is_told_and_not_recovered() {
    let dir = temp_dir("being-written");
    let mut child = start_long_run(&dir, "live.mcap", 1000, 900);
    let v = info_json("live.mcap.partial", &dir);
    let o = granlog(&["recover", "live.mcap.partial", "r.mcap"], &dir);
    let verified = granlog(&["replay", "live.mcap.partial", "--verify"], &dir);
    child.kill().unwrap();
    assert_eq!(verified.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&verified.stdout)
            .contains("NOT COMPLETE: a run is still writing it"),
        "{}",
        String::from_utf8_lossy(&verified.stdout)
    );
    child.wait().unwrap();
    assert_eq!(v["being_written"], true, "{v}");
    assert!(
        v["status"].as_str().unwrap().starts_with("BEING WRITTEN"),
        "{v}"
    );
    assert_refused(&o, "recover of a log being written");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("is writing live.mcap.partial"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!dir.join("r.mcap").exists());
    // Once its writer is gone it is an unfinished log like any other.
    let v = info_json("live.mcap.partial", &dir);
    assert_eq!(v["being_written"], false, "{v}");
    assert!(
        v["status"].as_str().unwrap().starts_with("NOT FINALIZED"),
        "{v}"
    );
}

/// A finished log cut only in its summary (its end message read) loses nothing of the
/// run, and `recover` says so (it said "lost: everything after collision N", N all of
/// them).
#[test]
fn a_log_cut_in_its_summary_is_recovered_with_nothing_lost() {
    let dir = temp_dir("cut-summary");
    let o = granlog(
        &[
            "run",
            "--out",
            "w.mcap",
            "--n",
            "300",
            "--until-cpp",
            "20",
            "-q",
        ],
        &dir,
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let bytes = std::fs::read(dir.join("w.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() - 200]).unwrap();
    let o = granlog(&["recover", "cut.mcap", "r.mcap"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("lost: nothing of the run: all it recorded, up to its own end message"),
        "{out}"
    );
    let o = granlog(&["diff", "w.mcap", "r.mcap"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

/// A file-size limit (as a full disk would) stops the recorder mid-run: one clear line,
/// exit 2, and what was written before stays readable and recoverable.
#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_is_an_error_and_keeps_what_was_written() {
    let dir = temp_dir("full-disk");
    let exe = env!("CARGO_BIN_EXE_granlog");
    // ulimit -f counts 1024-byte blocks: 2 MB.
    let o = Command::new("sh")
        .args([
            "-c",
            &format!("ulimit -f 2000; exec {exe} run --out f.mcap --n 2000 --until-cpp 2000 -q"),
        ])
        .current_dir(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("f.mcap.partial: recording stopped"), "{err}");
    assert!(err.contains("File too large"), "{err}");
    assert!(err.contains("granlog recover f.mcap.partial"), "{err}");
    assert!(!dir.join("f.mcap").exists());
    let v = info_json("f.mcap.partial", &dir);
    assert_eq!(v["complete"], false, "{v}");
    assert!(v["collisions"].as_u64().unwrap() > 10_000, "{v}");
    let o = granlog(&["recover", "f.mcap.partial", "r.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0));
    let o = granlog(&["replay", "r.mcap", "--verify"], &dir);
    assert_eq!(o.status.code(), Some(0));
}

#[test]
fn a_length_field_claiming_gigabytes_is_damage_not_an_allocation() {
    // Found by the fuzz target: a 3.5 kB file whose chunk header claims 2.3 GB made the
    // reader allocate that much before giving up. Now lengths are bounded by the file.
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let summary = read_log(&fixtures.join("huge-chunk-length.mcap"), |_| {
        Ok(Flow::Continue)
    });
    let damage = summary.unwrap().damage.unwrap();
    assert!(damage.contains("claims"), "{damage}");
}
