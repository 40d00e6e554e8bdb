//! The log: determinism, exact read-back, damaged files.

mod common;

use common::{record, small, temp_dir};
use granlog::log::{read_log, CollisionRecord, Flow, Topic};
use granlog::restitution::Law;

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let dir = temp_dir("determinism");
    let config = small(800, 0.15, Law::PAPER, 30.0, 21);
    record(&dir.join("a.mcap"), &config);
    record(&dir.join("b.mcap"), &config);
    let other = granlog::Config { seed: 22, ..config };
    record(&dir.join("c.mcap"), &other);
    let a = std::fs::read(dir.join("a.mcap")).unwrap();
    let b = std::fs::read(dir.join("b.mcap")).unwrap();
    let c = std::fs::read(dir.join("c.mcap")).unwrap();
    assert!(a.len() > 100_000);
    assert!(a == b, "same config and seed gave different files");
    assert!(a != c, "different seeds gave the same file");
}

#[test]
fn read_back_gives_exactly_what_the_engine_produced() {
    let dir = temp_dir("read-back");
    let path = dir.join("run.mcap");
    let config = small(600, 0.2, Law::Constant { eps: 0.8, tc: None }, 25.0, 23);
    let produced = record(&path, &config);

    let mut records: Vec<CollisionRecord> = Vec::new();
    let mut samples = Vec::new();
    let mut snapshots = Vec::new();
    let summary = read_log(&path, |msg| {
        match msg.topic {
            Topic::Collisions => {
                let b = msg.collisions().unwrap();
                records.extend((0..b.len()).map(|k| b.get(k)));
            }
            Topic::Energy => samples.push(msg.energy().unwrap()),
            Topic::Snapshots => snapshots.push(msg.snapshot().unwrap()),
            Topic::Run => {}
        }
        Ok(Flow::Continue)
    })
    .unwrap();

    assert!(summary.complete(), "{summary:?}");
    let expected: Vec<CollisionRecord> = produced
        .collisions
        .iter()
        .map(|e| CollisionRecord {
            t: e.t,
            i: e.i,
            j: e.j,
            g: e.g,
            eps: e.eps,
        })
        .collect();
    assert_eq!(records.len(), expected.len());
    assert!(
        records == expected,
        "collision records differ from what the engine produced"
    );
    assert_eq!(samples, produced.samples);
    assert_eq!(snapshots, produced.snapshots);
    assert_eq!(summary.end.as_ref(), produced.end.as_ref());
    assert_eq!(summary.collisions, produced.collisions.len() as u64);
    let start = summary.start.unwrap();
    let back: granlog::Config = serde_json::from_value(start["config"].clone()).unwrap();
    assert_eq!(back, config);
    assert_eq!(summary.metadata["seed"], "23");
    assert_eq!(summary.metadata["law"], "constant");
}

#[test]
fn truncated_logs_are_read_up_to_the_damage_without_panic() {
    let dir = temp_dir("truncated");
    let path = dir.join("run.mcap");
    let config = small(400, 0.2, Law::PAPER, 20.0, 24);
    let produced = record(&path, &config);
    let bytes = std::fs::read(&path).unwrap();
    let cut_path = dir.join("cut.mcap");
    let mut partial_reads = 0;
    for k in 0..60 {
        let cut = bytes.len() * k / 60;
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        match read_log(&cut_path, |_| Ok(Flow::Continue)) {
            Ok(summary) => {
                assert!(
                    !summary.complete(),
                    "a file cut at {cut} claims to be complete"
                );
                assert!(summary.collisions <= produced.collisions.len() as u64);
                partial_reads += 1;
            }
            Err(e) => {
                let text = e.to_string();
                assert!(!text.contains('\n'), "multi-line error: {text}");
            }
        }
    }
    assert!(
        partial_reads > 40,
        "only {partial_reads} cuts were readable"
    );
}

#[test]
fn foreign_and_empty_files_are_refused() {
    let dir = temp_dir("foreign");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    assert!(read_log(&empty, |_| Ok(Flow::Continue)).is_err());
    let text = dir.join("text.mcap");
    std::fs::write(&text, b"hello, this is not MCAP at all").unwrap();
    let err = read_log(&text, |_| Ok(Flow::Continue))
        .unwrap_err()
        .to_string();
    assert!(err.contains("not"), "{err}");
    // A valid MCAP file from another program.
    let other = dir.join("other.mcap");
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&other).unwrap());
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .create(file)
            .unwrap();
        w.finish().unwrap();
    }
    let err = read_log(&other, |_| Ok(Flow::Continue))
        .unwrap_err()
        .to_string();
    assert!(err.contains("another program"), "{err}");
}

#[test]
fn snapshots_encoded_from_the_engine_equal_the_decoded_form() {
    use granlog::log::Snapshot;
    // More disks than one block of the direct encoder, and not a multiple of it.
    let config = small(5000, 0.2, Law::PAPER, 5.0, 31);
    let sim = granlog::run::Simulation::new(&config).unwrap();
    let mut engine = sim.engine().clone();
    for _ in 0..3000 {
        engine.next_event();
    }
    let state = engine.state();
    let (mut direct, mut via) = (Vec::new(), Vec::new());
    Snapshot::encode_state(4, &state, &mut direct);
    let snap = Snapshot::from_state(4, &state);
    snap.encode(&mut via);
    assert_eq!(direct, via);
    assert_eq!(Snapshot::decode(&direct).unwrap(), snap);
}
