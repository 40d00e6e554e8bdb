//! The log: determinism, exact read-back, damaged files.

use std::collections::BTreeMap;

use crate::common::{copy_log, record, small, temp_dir};
use granlog::log::{read_log, CollisionRecord, Flow, Topic};
use granlog::physics::restitution::Law;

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
    let mut resolver: Option<granlog::analysis::records::Resolver> = None;
    let mut samples = Vec::new();
    let mut snapshots = Vec::new();
    let summary = read_log(&path, |msg| {
        match msg.topic {
            Topic::Collisions => {
                // ε is not stored: derived, it must be what the engine applied.
                let mut b = msg.collisions().unwrap();
                assert!(b.eps.is_empty());
                resolver.as_mut().unwrap().resolve(&mut b).unwrap();
                records.extend((0..b.len()).map(|k| b.get(k)));
            }
            Topic::Energy => samples.push(msg.energy().unwrap()),
            Topic::Snapshots => {
                let s = msg.snapshot().unwrap();
                if resolver.is_none() {
                    resolver = Some(granlog::analysis::records::Resolver::new(&config, &s));
                }
                snapshots.push(s);
            }
            Topic::Run | Topic::Log => {}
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
    use granlog::log::snapshot::{pieces, SNAPSHOT_PIECE};
    use granlog::log::{Snapshot, SnapshotJoiner};
    // Three pieces, the last one short.
    let n = 2 * SNAPSHOT_PIECE + 808;
    let config = small(n as u64, 0.2, Law::PAPER, 5.0, 31);
    let sim = granlog::run::Simulation::new(&config).unwrap().plan();
    let mut engine = sim.engine().clone();
    for _ in 0..3000 {
        engine.next_event();
    }
    let state = engine.state();
    let snap = Snapshot::from_state(4, &state);
    let (mut direct, mut via) = (Vec::new(), Vec::new());
    let mut joiner = SnapshotJoiner::default();
    let mut joined = None;
    for ids in pieces(n) {
        Snapshot::encode_state_piece(4, &state, ids.clone(), &mut direct);
        snap.encode_piece(ids, &mut via);
        assert_eq!(direct, via);
        joined = joiner.add(&direct).unwrap().map(<[u8]>::to_vec);
    }
    assert_eq!(Snapshot::decode(&joined.unwrap()).unwrap(), snap);
}

/// Copies a log as `copy_log` does, the `/snapshots` messages numbered in file order
/// (other messages: `usize::MAX`) for `keep` to choose from.
fn copy_messages(
    from: &std::path::Path,
    to: &std::path::Path,
    finish: bool,
    keep: impl Fn(usize, &mcap::Message) -> bool,
) {
    let mut piece = 0;
    copy_log(from, to, finish, |m| {
        let k = if m.channel.topic == "/snapshots" {
            piece += 1;
            piece - 1
        } else {
            usize::MAX
        };
        keep(k, m).then(|| m.data.to_vec())
    });
}

#[test]
fn a_snapshot_in_pieces_reads_whole_and_a_missing_piece_is_named() {
    use granlog::log::snapshot::SNAPSHOT_PIECE;
    let dir = temp_dir("pieces");
    let path = dir.join("run.mcap");
    // Three pieces per snapshot, the last one short.
    let n = 2 * SNAPSHOT_PIECE + 300;
    let config = small(n as u64, 0.1, Law::PAPER, 2.0, 41);
    let produced = record(&path, &config);
    let mut snapshots = Vec::new();
    let summary = read_log(&path, |msg| {
        if msg.topic == Topic::Snapshots {
            snapshots.push(msg.snapshot().unwrap());
        }
        Ok(Flow::Continue)
    })
    .unwrap();
    assert!(summary.complete(), "{summary:?}");
    assert!(produced.snapshots.len() >= 3);
    assert_eq!(snapshots, produced.snapshots);
    assert_eq!(summary.snapshots, snapshots.len() as u64);
    assert_eq!(summary.messages["/snapshots"], 3 * summary.snapshots);
    let verified = granlog::analysis::verify::verify_log(&path, |_| {}).unwrap();
    assert!(verified.mismatch.is_none(), "{verified:?}");

    // The same log with each snapshot in one message (as format 2 wrote it) is the same
    // recording to `granlog diff`, though its /snapshots channel has a third of the messages.
    let joined = dir.join("joined.mcap");
    let mut joiner = granlog::log::SnapshotJoiner::default();
    copy_log(&path, &joined, true, |m| {
        if m.channel.topic == "/snapshots" {
            joiner.add(&m.data).unwrap().map(<[u8]>::to_vec)
        } else {
            Some(m.data.to_vec())
        }
    });
    let report = granlog::analysis::diff::diff_logs(
        &path,
        &joined,
        &granlog::analysis::diff::DiffOptions::default(),
    )
    .unwrap();
    assert!(report.equal(), "{report:#?}");
    let messages = |p: &std::path::Path| read_log(p, |_| Ok(Flow::Continue)).unwrap().messages;
    assert_eq!(
        3 * messages(&joined)["/snapshots"],
        messages(&path)["/snapshots"]
    );

    // The middle piece of the second snapshot missing: damage, named, where it is.
    let gap = dir.join("gap.mcap");
    copy_messages(&path, &gap, true, |k, _| k != 4);
    let err = read_log(&gap, |_| Ok(Flow::Continue))
        .unwrap()
        .damage
        .unwrap();
    assert!(
        err.contains(&format!(
            "snapshot 1 ends after {SNAPSHOT_PIECE} of its {n} disks"
        )),
        "{err}"
    );
    // The last piece of the last snapshot missing from a finalized file: damage too.
    let last = 3 * produced.snapshots.len() - 1;
    let short = dir.join("short.mcap");
    copy_messages(&path, &short, true, |k, _| k != last);
    let err = read_log(&short, |_| Ok(Flow::Continue))
        .unwrap()
        .damage
        .unwrap();
    assert!(err.contains("ends after"), "{err}");
    // A run killed while it wrote its last snapshot: the file is read up to it, and its
    // pieces are named as the damage.
    let killed = dir.join("killed.mcap");
    let is_end =
        |m: &mcap::Message| m.channel.topic == "/run" && m.data.starts_with(b"{\"type\":\"end\"");
    copy_messages(&path, &killed, false, |k, m| {
        (k == usize::MAX || k < last) && !is_end(m)
    });
    let mut whole = 0;
    let summary = read_log(&killed, |msg| {
        whole += (msg.topic == Topic::Snapshots) as usize;
        Ok(Flow::Continue)
    })
    .unwrap();
    assert_eq!(whole, produced.snapshots.len() - 1);
    assert!(!summary.complete() && summary.collisions == produced.collisions.len() as u64);
    assert!(
        summary
            .damage
            .as_deref()
            .unwrap_or("")
            .contains("ends after"),
        "{summary:?}"
    );
    // Recovered, its whole snapshots are written in pieces again, and it replays.
    let recovered = dir.join("recovered.mcap");
    granlog::analysis::recover::recover(&killed, &recovered, false).unwrap();
    let summary = read_log(&recovered, |_| Ok(Flow::Continue)).unwrap();
    assert!(summary.complete(), "{summary:?}");
    assert_eq!(summary.snapshots, produced.snapshots.len() as u64 - 1);
    assert_eq!(summary.messages["/snapshots"], 3 * summary.snapshots);
    let verified = granlog::analysis::verify::verify_log(&recovered, |_| {}).unwrap();
    assert!(verified.mismatch.is_none(), "{verified:?}");
}

/// Every message's log time in file order, with its topic and, for JSON messages, the
/// time the message states.
fn message_times(path: &std::path::Path) -> Vec<(granlog::log::Topic, u64, Option<f64>)> {
    let mut out = Vec::new();
    granlog::log::read_log(path, |m| {
        let t = match m.topic {
            granlog::log::Topic::Energy | granlog::log::Topic::Run => {
                serde_json::from_slice::<serde_json::Value>(m.data)
                    .ok()
                    .and_then(|v| v.get("t").and_then(serde_json::Value::as_f64))
            }
            _ => None,
        };
        out.push((m.topic, m.log_time, t));
        Ok(granlog::log::Flow::Continue)
    })
    .unwrap();
    out
}

/// Format 4: log_time never decreases in file order over all channels (a batch carries
/// its last record's time), is the bit pattern of the simulated time (what a JSON
/// message says is its log time read as a double), and stays distinct far past the
/// 1.8e10 time units where nanoseconds saturated: a constant-eps gas cooled for long.
#[test]
fn log_time_never_goes_back_and_is_the_time_itself() {
    let dir = crate::common::temp_dir("log-time-order");
    let g = |args: &[&str]| {
        let o = crate::common::granlog(args, &dir);
        assert_eq!(o.status.code(), Some(0), "{}", crate::common::stderr(&o));
    };
    g(&[
        "run",
        "--n",
        "2000",
        "--until-cpp",
        "40",
        "--snapshot-every-cpp",
        "10",
        "--out",
        "a.mcap",
        "-q",
    ]);
    g(&[
        "run",
        "--resume",
        "a.mcap",
        "--until-cpp",
        "60",
        "--out",
        "b.mcap",
        "-q",
    ]);
    let bytes = std::fs::read(dir.join("a.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    g(&["recover", "cut.mcap", "rec.mcap"]);
    g(&[
        "run",
        "--n",
        "200",
        "--law",
        "constant",
        "--eps",
        "0.6",
        "--until-time",
        "1e14",
        "--until-cpp",
        "100000",
        "--sample-dt",
        "1e12",
        "--out",
        "cold.mcap",
        "-q",
    ]);
    for log in ["a.mcap", "b.mcap", "rec.mcap", "cold.mcap"] {
        let times = message_times(&dir.join(log));
        for w in times.windows(2) {
            assert!(w[1].1 >= w[0].1, "{log}: {:?} after {:?}", w[1], w[0]);
        }
        for (topic, log_time, t) in &times {
            if let Some(t) = t {
                assert_eq!(f64::from_bits(*log_time), *t, "{log}: {topic:?}");
            }
        }
        let energy: Vec<u64> = times
            .iter()
            .filter(|m| m.0 == granlog::log::Topic::Energy)
            .map(|m| m.1)
            .collect();
        // Distinct times, distinct log times (the end sample may repeat a grid point
        // the run stopped at, as the sample grid allows).
        let inner = &energy[..energy.len() - 1];
        assert!(
            inner.windows(2).all(|w| w[1] > w[0]),
            "{log}: two samples at one log time"
        );
    }
    let cold = message_times(&dir.join("cold.mcap"));
    let last = cold.iter().filter_map(|m| m.2).fold(0.0, f64::max);
    assert!(last > 1e11, "the cold run reaches t = {last}");
}

/// A column or header field as the schema states it.
struct Field {
    name: String,
    size: usize,
    shuffle: bool,
    delta: bool,
}

fn fields(schema: &serde_json::Value, key: &str) -> Vec<Field> {
    schema[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let dtype = f["dtype"].as_str().unwrap();
            assert!(dtype.starts_with('<'), "{dtype}: little-endian");
            Field {
                name: f["name"].as_str().unwrap().to_string(),
                size: dtype[2..].parse().unwrap(),
                shuffle: f["shuffle"].as_bool().unwrap_or(false),
                delta: f["delta"].as_str() == Some("bits"),
            }
        })
        .collect()
}

/// Decodes a `granlog.columns` message from its schema alone, as a generic decoder would:
/// the header fields in order, then `count` values of each column (unshuffled, and the
/// running sum of the bit-pattern differences where the schema says `delta: bits`). Each
/// value as its raw little-endian bits, by field name; the message must end exactly there.
fn decode_by_schema(schema: &serde_json::Value, data: &[u8]) -> BTreeMap<String, Vec<u64>> {
    let mut out = BTreeMap::new();
    let mut at = 0;
    let read = |bytes: &[u8]| {
        let mut b = [0u8; 8];
        b[..bytes.len()].copy_from_slice(bytes);
        u64::from_le_bytes(b)
    };
    for f in fields(schema, "header") {
        out.insert(f.name, vec![read(&data[at..at + f.size])]);
        at += f.size;
    }
    let count = out["count"][0] as usize;
    // Layout 3: the columns of the header's kind.
    let columns = match out.get("kind") {
        Some(kind) => {
            let by_kind = &schema["columns_by_kind"][kind[0].to_string()];
            fields(&serde_json::json!({ "columns": by_kind }), "columns")
        }
        None => fields(schema, "columns"),
    };
    for f in columns {
        let bytes = &data[at..at + count * f.size];
        at += count * f.size;
        let mut values: Vec<u64> = (0..count)
            .map(|k| {
                let mut v = vec![0u8; f.size];
                for (b, byte) in v.iter_mut().enumerate() {
                    *byte = if f.shuffle {
                        bytes[b * count + k]
                    } else {
                        bytes[k * f.size + b]
                    };
                }
                read(&v)
            })
            .collect();
        if f.delta {
            let mut sum = 0u64;
            for v in &mut values {
                sum = sum.wrapping_add(*v);
                *v = sum;
            }
        }
        out.insert(f.name, values);
    }
    assert_eq!(at, data.len(), "the schema accounts for every byte");
    out
}

/// The embedded schemas of the binary channels describe their layouts completely: a
/// decoder that knows only the schema (names, dtypes, shuffle, delta) reads every batch
/// and every joined snapshot of a fresh log of every law to the same values, bit for
/// bit, as granlog's own decoder.
#[test]
fn the_binary_schemas_decode_what_the_encoder_writes() {
    let collision: serde_json::Value =
        serde_json::from_str(granlog::log::format::COLLISION_SCHEMA.1).unwrap();
    let snapshot: serde_json::Value =
        serde_json::from_str(granlog::log::format::SNAPSHOT_SCHEMA.1).unwrap();
    let dir = crate::common::temp_dir("schema-decode");
    let laws = [
        Law::PAPER,
        Law::Elastic,
        Law::Constant {
            eps: 0.8,
            tc: Some(1e-3),
        },
        Law::Viscoelastic { beta: 1e-4 },
    ];
    for (k, law) in laws.into_iter().enumerate() {
        let path = dir.join(format!("l{k}.mcap"));
        let mut config = crate::common::small(2500, 0.1, law, 12.0, k as u64);
        config.record.snapshot_every_cpp = Some(5.0);
        crate::common::record(&path, &config);
        let (mut batches, mut snapshots) = (0, 0);
        granlog::log::read_log(&path, |m| {
            match m.topic {
                granlog::log::Topic::Collisions => {
                    let ours = granlog::log::CollisionBatch::decode(m.data).unwrap();
                    let theirs = decode_by_schema(&collision, m.data);
                    assert_eq!(theirs["first_index"], [ours.first_index]);
                    assert_eq!(
                        theirs["t"],
                        ours.t.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                    );
                    assert_eq!(
                        theirs["i"],
                        ours.i.iter().map(|&v| v as u64).collect::<Vec<_>>()
                    );
                    assert_eq!(
                        theirs["j"],
                        ours.j.iter().map(|&v| v as u64).collect::<Vec<_>>()
                    );
                    assert_eq!(
                        theirs["g"],
                        ours.g.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                    );
                    assert!(!theirs.contains_key("eps") && ours.eps.is_empty());
                    batches += 1;
                }
                granlog::log::Topic::Snapshots => {
                    let ours = m.snapshot().unwrap();
                    let theirs = decode_by_schema(&snapshot, m.data);
                    assert_eq!(theirs["index"], [ours.index]);
                    assert_eq!(theirs["time"], [ours.time.to_bits()]);
                    assert_eq!(theirs["collisions"], [ours.collisions]);
                    let bits = |c: &[f64]| c.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                    for (name, column) in [
                        ("x", &ours.x),
                        ("y", &ours.y),
                        ("vx", &ours.vx),
                        ("vy", &ours.vy),
                        ("x_ref", &ours.x_ref),
                        ("y_ref", &ours.y_ref),
                        ("t_ref", &ours.t_ref),
                    ] {
                        assert_eq!(theirs[name], bits(column), "{name}");
                    }
                    let n: Vec<u64> = ours.n_coll.iter().map(|&v| v as u64).collect();
                    assert_eq!(theirs["n_coll"], n);
                    snapshots += 1;
                }
                _ => {}
            }
            Ok(granlog::log::Flow::Continue)
        })
        .unwrap();
        assert!(
            batches >= 3 && snapshots >= 3,
            "{batches} batches, {snapshots} snapshots"
        );
    }
}

/// What `run` warns about is in the log (`/log`, foxglove.Log with the exact time),
/// shown by `info`, kept by `recover`, and compared by `diff`.
#[test]
fn warnings_are_recorded_in_the_log() {
    let dir = crate::common::temp_dir("log-notes");
    let g = |args: &[&str]| {
        let o = crate::common::granlog(args, &dir);
        assert_eq!(o.status.code(), Some(0), "{}", crate::common::stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    // Haff's law puts 5000 collisions per particle at eps = 0.5 beyond any time.
    g(&[
        "run",
        "--n",
        "300",
        "--law",
        "constant",
        "--eps",
        "0.5",
        "--until-cpp",
        "5000",
        "--t-floor",
        "1e-6",
        "--out",
        "w.mcap",
        "-q",
    ]);
    let summary = read_log(&dir.join("w.mcap"), |_| Ok(Flow::Continue)).unwrap();
    assert_eq!(summary.notes.len(), 1, "{:?}", summary.notes);
    let (t, level, text) = &summary.notes[0];
    assert_eq!((*t, *level), (0.0, 3));
    assert!(text.contains("Haff's law"), "{text}");
    assert!(g(&["info", "w.mcap"]).contains("warning      at t = 0: by Haff's law"));
    let bytes = std::fs::read(dir.join("w.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    g(&["recover", "cut.mcap", "rec.mcap"]);
    let rec = read_log(&dir.join("rec.mcap"), |_| Ok(Flow::Continue)).unwrap();
    assert_eq!(rec.notes, summary.notes);
    // A run without warnings has the channel and no notes.
    g(&[
        "run",
        "--n",
        "300",
        "--until-cpp",
        "5",
        "--out",
        "q.mcap",
        "-q",
    ]);
    let quiet = read_log(&dir.join("q.mcap"), |_| Ok(Flow::Continue)).unwrap();
    assert!(quiet.notes.is_empty() && quiet.complete());
}
