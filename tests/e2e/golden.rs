//! The golden log: a small reference recording. A change to the engine, the collision
//! rule, the initial state or the log format that alters what is recorded makes this
//! test fail and `granlog diff` name the first record that changed.
//!
//! When the change is intended, regenerate the reference and commit it:
//!
//!     cargo run --release -- run --config tests/golden/golden.json --out tests/golden/golden.mcap --force

use std::path::Path;

use granlog::analysis::diff::{diff_logs, DiffOptions};

#[test]
fn a_fresh_recording_equals_the_golden_log() {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let text = std::fs::read_to_string(golden.join("golden.json")).unwrap();
    let config = granlog::Config::from_json(&text, "golden.json").unwrap();
    let dir = crate::common::temp_dir("golden");
    let fresh = dir.join("fresh.mcap");
    crate::common::record(&fresh, &config);
    // The program version may move on without changing a single record.
    let options = DiffOptions {
        ignore: ["start.version".to_string()].into_iter().collect(),
        ..DiffOptions::default()
    };
    let report = diff_logs(&golden.join("golden.mcap"), &fresh, &options).unwrap();
    assert!(
        report.equal(),
        "the recording differs from tests/golden/golden.mcap (regenerate it if the change is \
         intended, see tests/golden.rs): {report:#?}"
    );
    assert!(report.collisions.0 > 2000);
}

/// The golden log as an older format version wrote it (`tests/fixtures/format-vK.mcap`)
/// holds the same records, samples and snapshots as the format-4 golden log of granlog
/// 0.1.0 (`tests/fixtures/format-v4.mcap`), read with today's reader (only the version,
/// units and message times differ). (From 0.2.0 the disks are numbered otherwise, so
/// today's golden log holds another run of the same config.)
fn reads_as_the_golden_log(fixture: &str) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests");
    let options = DiffOptions {
        ignore: [
            "start.version",
            "start.format_version",
            "start.units",
            // Absent before format 4, where every log was recorded in full.
            "start.config.record.collisions",
            "log_time",
            "publish_time",
        ]
        .into_iter()
        .map(String::from)
        .collect(),
        ..DiffOptions::default()
    };
    let old = root.join(fixture);
    let report = diff_logs(&old, &root.join("fixtures/format-v4.mcap"), &options).unwrap();
    assert!(report.equal(), "{fixture}: {report:#?}");
    assert_eq!(report.collisions.0, 3000);
    let summary = granlog::log::read_log(&old, |_| Ok(granlog::log::Flow::Continue)).unwrap();
    assert!(summary.complete() && summary.snapshots == 5, "{summary:?}");
}

/// Format version 2 (a snapshot as one message) is still read.
#[test]
fn a_format_2_log_reads_as_the_same_recording() {
    reads_as_the_golden_log("fixtures/format-v2.mcap");
}

/// Format version 3 (ε stored, log_time in nanoseconds) is still read, and its stored ε
/// equals the ε today's reader derives for the format-4 log, record by record.
#[test]
fn a_format_3_log_reads_as_the_same_recording() {
    reads_as_the_golden_log("fixtures/format-v3.mcap");
}

/// A log of an earlier version verifies with this one: everything but the initial state
/// (which only the version that drew it regenerates) is recomputed from the log.
#[test]
fn a_log_of_granlog_0_1_0_verifies() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let v = granlog::analysis::verify::verify_log(&root.join("format-v4.mcap"), |_| {}).unwrap();
    assert!(v.mismatch.is_none(), "{:?}", v.mismatch);
    assert!(!v.initial_state_regenerated);
    assert_eq!((v.collisions, v.snapshots), (3000, 5));
}
