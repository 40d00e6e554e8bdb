//! Integrity: nothing corrupt ever passes as complete.
//!
//! The oracle (see `tools/mutate/mutants.rs`, shared with the fuzz target and the
//! `granlog-mutate` campaign): for an original log O recorded fresh and a mutant M,
//! 1. if the reader calls M complete and `verify_log` finds no mismatch, M's content is
//!    O's, or, when M's end message says `stop_reason: recovered`, a clean prefix of it
//!    (its records the first K of O's, its samples and snapshots the first ones of O's);
//! 2. `recover(M, R)` refuses in one line, or says M is complete (only when it is and
//!    verifies), or writes an R that is complete, verifies, and is a clean prefix of O;
//! 3. nothing panics, and every error is one line.
//!
//! Content is every collision record (run index, t, i, j, g, ε), every energy sample and
//! every snapshot (index, time, collisions and all eight columns), all bit for bit, with
//! one exception: an energy sample's `events`. It is the engine's count of executed
//! events (collisions, cell crossings, stale predictions, samples), which depends on the
//! cell grid and not on the collisions, so it cannot be recomputed from the records;
//! `replay --verify` only checks that it never decreases and that the end sample's is
//! the end message's. An edit of it that keeps that order changes nothing else.
//!
//! The mutants here are a few hundred, deterministic from fixed seeds, of every kind
//! (byte-level, record-level, and message-level edits that keep every CRC valid), over
//! small originals of every restitution law, one in snapshot pieces (N > 2048), one
//! resumed and one recovered; then the repros of the issue, each as its own test.

#[path = "../../tools/mutate/mutants.rs"]
mod mutants;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use granlog::run::observer::{EnergySample, RunEnd};

use mutants::*;

/// A directory for one test, removed when the test passes.
struct TempDir(PathBuf);

/// Where the mutants are written: memory (`/dev/shm`) where there is one, thousands of
/// small files being written, read and recovered.
fn scratch() -> PathBuf {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() {
        shm.to_path_buf()
    } else {
        std::env::temp_dir()
    }
}

impl TempDir {
    fn new(name: &str) -> Self {
        let dir = scratch().join(format!("granlog-mutation-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// The originals, made once for all the tests of this file.
fn originals() -> &'static [Original] {
    static ORIGINALS: OnceLock<Vec<Original>> = OnceLock::new();
    ORIGINALS.get_or_init(|| {
        let dir = scratch().join(format!("granlog-mutation-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = specs(2100, 1.0)
            .iter()
            .map(|spec| {
                let path = make_original(&dir, spec).unwrap();
                Original::load(spec.name, &path).unwrap()
            })
            .collect();
        let _ = std::fs::remove_dir_all(&dir);
        out
    })
}

/// Judges `bytes` as a mutant of `o`, in `dir`.
fn judge_bytes(o: &Content, bytes: &[u8], dir: &Path) -> Verdict {
    let m = dir.join("m.mcap");
    std::fs::write(&m, bytes).unwrap();
    judge(o, &m, &dir.join("r.mcap"))
}

#[test]
fn a_rewrite_without_an_edit_is_the_original_byte_for_byte() {
    let dir = TempDir::new("control");
    for o in originals() {
        let again = write(&o.parsed, Ending::Finished);
        assert!(
            again == o.bytes,
            "{}: the rewriter is not granlog's writer",
            o.name
        );
        let v = judge_bytes(&o.content, &again, &dir);
        assert!(v.holds(), "{}: {:?}", o.name, v.failures);
        assert_eq!(v.complete_verified, Some(Match::Equal), "{}", o.name);
        assert_eq!(v.recovered, Some(Recovered::AlreadyComplete), "{}", o.name);
    }
}

#[test]
fn mutants_of_every_kind_hold_to_the_oracle() {
    quiet_panics();
    let dir = TempDir::new("kinds");
    let mut failures = Vec::new();
    let mut counts = std::collections::BTreeMap::new();
    for (k, o) in originals().iter().enumerate() {
        for kind in KINDS {
            for round in 0..2u64 {
                let seed = mutant_seed(0x6772_616e, (k as u64) << 16 | (kind as u64) << 4 | round);
                let m = mutate(o, kind, &mut Rng::new(seed));
                let v = judge_bytes(&o.content, &m.bytes, &dir);
                let c = counts.entry(kind.name()).or_insert([0u32; 4]);
                c[0] += 1;
                c[1] += u32::from(v.reading != Reading::Complete);
                c[2] += u32::from(v.mismatch);
                c[3] += u32::from(v.complete_verified.is_some());
                if !v.holds() {
                    failures.push(format!(
                        "{} / {}: {}: {:?}",
                        o.name,
                        kind.name(),
                        m.what,
                        v.failures
                    ));
                }
            }
        }
    }
    for (kind, c) in &counts {
        eprintln!(
            "{kind:16} {:4} mutants, {:4} not complete, {:4} mismatch, {:4} complete+verified",
            c[0], c[1], c[2], c[3]
        );
    }
    assert!(
        failures.is_empty(),
        "{} mutants break the oracle:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// The original named `name`.
fn original(name: &str) -> &'static Original {
    originals().iter().find(|o| o.name == name).unwrap()
}

/// `o` rewritten with `f` applied to its messages, ended as `ending`.
fn edited(o: &Original, ending: Ending, f: impl FnOnce(&mut Parsed)) -> Vec<u8> {
    let mut p = o.parsed.clone();
    f(&mut p);
    write(&p, ending)
}

/// Index of the `/run` message of type `kind` ("start" or "end").
fn run_message(p: &Parsed, kind: &str) -> usize {
    p.messages
        .iter()
        .position(|m| {
            m.topic == "/run"
                && serde_json::from_slice::<serde_json::Value>(&m.data).unwrap()["type"] == kind
        })
        .unwrap()
}

/// Edits the JSON of message `k`.
fn edit_json_message(p: &mut Parsed, k: usize, f: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = serde_json::from_slice(&p.messages[k].data).unwrap();
    f(&mut v);
    p.messages[k].data = serde_json::to_vec(&v).unwrap();
}

/// Asserts that the mutant holds to the oracle, and returns the verdict.
fn holds(o: &Original, bytes: &[u8], what: &str) -> Verdict {
    quiet_panics();
    let dir = TempDir::new(&format!(
        "holds-{}",
        what.replace(|c: char| !c.is_alphanumeric(), "-")
    ));
    let v = judge_bytes(&o.content, bytes, &dir);
    assert!(v.holds(), "{}: {what}: {:?}", o.name, v.failures);
    v
}

fn next_up(x: f64) -> f64 {
    f64::from_bits(x.to_bits() + 1)
}

// ---------------------------------------------------------------------------------------
// Bugs the mutants found, one mutant each (each failed before its fix).

/// A start message that does not verify (here derived.g2 one unit in the last place off)
/// or a first snapshot that does not (one position off): no replay ever starts, and
/// recover panicked ("a replay was started"). Now it refuses in one line.
#[test]
fn recover_refuses_a_log_that_does_not_verify_from_its_start() {
    let o = original("step-64");
    let g2 = edited(o, Ending::Finished, |p| {
        let k = run_message(p, "start");
        edit_json_message(p, k, |v| {
            let g2 = v["derived"]["g2"].as_f64().unwrap();
            v["derived"]["g2"] = serde_json::json!(next_up(g2));
        });
    });
    let v = holds(o, &g2, "derived.g2 off by one ulp");
    assert!(v.mismatch);
    assert_eq!(v.recovered, Some(Recovered::Refused));
    let k = o
        .parsed
        .messages
        .iter()
        .position(|m| m.topic == "/snapshots")
        .unwrap();
    let mut p = o.parsed.clone();
    // x_ref of disk 0 (the fifth column of a piece, byte-shuffled: its low byte first).
    let n = u32::from_le_bytes(p.messages[k].data[4..8].try_into().unwrap()) as usize;
    p.messages[k].data[40 + 4 * 8 * n] ^= 1;
    let v = holds(
        o,
        &write(&p, Ending::Finished),
        "first snapshot x_ref[0] off by one ulp",
    );
    assert_eq!(v.recovered, Some(Recovered::Refused));
}

/// The Metadata record or the MCAP header contradicting the start message is a mismatch
/// for `replay --verify`, but recover's pass did not look, and called such a log
/// complete ("nothing to recover"). Now recover checks them as the verifier does: the
/// records, samples and snapshots are copied (they verify), a Metadata record that
/// contradicts the start message is not, and the end message says what was wrong.
#[test]
fn recover_does_not_call_complete_a_log_whose_metadata_contradicts_its_start() {
    let o = original("step-64");
    let seed = edited(o, Ending::Finished, |p| {
        p.metadata[0].1.insert("seed".into(), "2".into());
    });
    let v = holds(o, &seed, "metadata seed 1 -> 2");
    assert!(
        v.mismatch && v.recovered == Some(Recovered::Prefix),
        "{v:?}"
    );
    let library = edited(o, Ending::Finished, |p| p.library = "granlog 0.0.9".into());
    let v = holds(o, &library, "library granlog 0.0.9");
    assert!(
        v.mismatch && v.recovered == Some(Recovered::Prefix),
        "{v:?}"
    );
}

/// A log recorded by another version of granlog (here: its start message, Metadata
/// record and header say 0.0.9), cut: recover writes its own library string into the
/// header, and the recovered log did not verify ("library 'granlog 0.1.0', but the /run
/// start message says version 0.0.9"); the same for a log whose start message alone
/// names another version. Now a recovered log's header may name the program that
/// recovered it.
#[test]
fn a_log_of_another_version_recovers_to_a_log_that_verifies() {
    let o = original("step-64");
    let other = |p: &mut Parsed, all: bool| {
        let k = run_message(p, "start");
        edit_json_message(p, k, |v| v["version"] = serde_json::json!("0.0.9"));
        if all {
            p.metadata[0].1.insert("version".into(), "0.0.9".into());
            p.library = "granlog 0.0.9".into();
        }
    };
    let mut cut = edited(o, Ending::Finished, |p| other(p, true));
    cut.truncate(cut.len() * 2 / 3);
    let v = holds(o, &cut, "a log of granlog 0.0.9, cut");
    assert_eq!(v.recovered, Some(Recovered::Prefix));
    let start_only = edited(o, Ending::Finished, |p| other(p, false));
    let v = holds(o, &start_only, "start message version 0.0.9");
    assert!(v.mismatch);
    assert_eq!(v.recovered, Some(Recovered::Prefix));
}

/// An unfinished log (no footer, or bytes after it) that holds its end message: recover
/// kept that end message as it was whenever nothing before it failed, but it was never
/// checked (only a complete log's was): a log that lost its last collision batch, or
/// whose end message was damaged, was "recovered" into a log that is not complete or
/// does not verify. Now the end message of any log is checked once read, counts
/// included, and one that does not hold is a mismatch (recover writes its own).
#[test]
fn recover_keeps_an_end_message_only_if_it_holds() {
    let o = original("viscoelastic-50");
    // The last collision batch lost: the end message and the final snapshot are read.
    let lost = edited(o, Ending::Unfinished, |p| {
        let k = p
            .messages
            .iter()
            .rposition(|m| m.topic == "/collisions")
            .unwrap();
        p.messages.remove(k);
    });
    let v = holds(o, &lost, "last batch lost, unfinished");
    assert_eq!(v.recovered, Some(Recovered::Prefix));
    // The end message's energy damaged, garbage after the footer.
    let mut garbage = edited(o, Ending::Finished, |p| {
        let k = run_message(p, "end");
        edit_json_message(p, k, |v| v["dissipated"] = serde_json::json!(-0.0));
    });
    garbage.extend_from_slice(b"garbage");
    let v = holds(o, &garbage, "end dissipated -0.0, garbage after the footer");
    assert_eq!(v.recovered, Some(Recovered::Prefix));
    // Its sample count one too many, the file unfinished.
    let samples = edited(o, Ending::Unfinished, |p| {
        let k = run_message(p, "end");
        edit_json_message(p, k, |v| {
            v["samples"] = serde_json::json!(v["samples"].as_u64().unwrap() + 1)
        });
    });
    let v = holds(o, &samples, "end samples + 1, unfinished");
    assert_eq!(v.recovered, Some(Recovered::Prefix));
}

/// A collision time one unit in the last place off: the impact speed replayed from the
/// disks' positions then was often the same to the bit, and the record verified; the
/// state moved by the difference could vanish by the disks' next collisions, and recover
/// kept such a record (mutant 2878 of the campaign: record 24 of message 36 of
/// constant-tc-100, t + 1 ulp). Now a record's time must be the contact time the
/// engine predicts from the two reference states, to the bit.
#[test]
fn a_collision_time_one_ulp_off_does_not_verify() {
    let o = original("constant-tc-100");
    // The campaign's message 36, or the first collision batch after it (the messages'
    // order follows the run, which the version may change).
    let m = (36..o.parsed.messages.len())
        .find(|&k| o.parsed.messages[k].topic == "/collisions")
        .unwrap();
    let batch = granlog::log::CollisionBatch::decode(&o.parsed.messages[m].data).unwrap();
    for r in (0..batch.len().min(40)).step_by(3).chain([24]) {
        for up in [true, false] {
            let bytes = edited(o, Ending::Finished, |p| {
                let mut b = granlog::log::CollisionBatch::decode(&p.messages[m].data).unwrap();
                let bits = b.t[r].to_bits();
                b.t[r] = f64::from_bits(if up { bits + 1 } else { bits - 1 });
                b.encode(&mut p.messages[m].data);
            });
            let v = holds(
                o,
                &bytes,
                &format!("t[{r}] {} 1 ulp", if up { "+" } else { "-" }),
            );
            assert!(v.mismatch && v.complete_verified.is_none(), "t[{r}]: {v:?}");
        }
    }
}

/// A resumed log whose start sample does not hold: the verifier had taken the sample's
/// energy dissipated as the replay's starting sum before checking it, so recover wrote
/// that sum into an end message over a log without the sample, and the recovered log
/// did not verify. Now the sum is taken only from a start sample that holds.
#[test]
fn a_resumed_log_whose_start_sample_fails_recovers_to_a_log_that_verifies() {
    let o = original("resumed-64");
    let bytes = edited(o, Ending::Finished, |p| {
        let k = p
            .messages
            .iter()
            .position(|m| m.topic == "/energy")
            .unwrap();
        let mut s: EnergySample = serde_json::from_slice(&p.messages[k].data).unwrap();
        assert_eq!(s.grid, "start");
        s.temperature = next_up(s.temperature);
        p.messages[k].data = serde_json::to_vec(&s).unwrap();
    });
    let v = holds(o, &bytes, "start sample temperature + 1 ulp");
    assert!(v.mismatch);
    assert_eq!(v.recovered, Some(Recovered::Prefix));
}

/// A collision record with its two disks swapped (j, i for i, j) replays to the same
/// state bit for bit (the rule is symmetric), and verified, content changed. The engine
/// records the lower id first (and has since before log format 2): now a record of a
/// format 2 or 3 log that does not is a mismatch.
#[test]
fn a_record_with_its_disks_swapped_does_not_verify() {
    let o = original("step-64");
    let bytes = edited(o, Ending::Finished, |p| {
        let k = p
            .messages
            .iter()
            .position(|m| m.topic == "/collisions")
            .unwrap();
        let mut b = granlog::log::CollisionBatch::decode(&p.messages[k].data).unwrap();
        let (i, j) = (b.i[7], b.j[7]);
        (b.i[7], b.j[7]) = (j, i);
        b.encode(&mut p.messages[k].data);
    });
    let v = holds(o, &bytes, "record 7 as (j, i)");
    assert!(v.mismatch && v.complete_verified.is_none(), "{v:?}");
    assert_eq!(v.recovered, Some(Recovered::Prefix));
}

/// A log without its start sample (deleted; the end message's count then disagrees, so
/// it is not complete): every later sample verified, and recover copied them into a
/// log whose samples are not the first ones of the original's. Every run takes its
/// start sample with its first snapshot: now the first sample of a log must be it.
#[test]
fn a_log_without_its_start_sample_recovers_to_a_clean_prefix() {
    let o = original("viscoelastic-50");
    let bytes = edited(o, Ending::Finished, |p| {
        let k = p
            .messages
            .iter()
            .position(|m| m.topic == "/energy")
            .unwrap();
        p.messages.remove(k);
    });
    let v = holds(o, &bytes, "start sample deleted");
    assert!(v.mismatch);
    assert_eq!(v.recovered, Some(Recovered::Prefix));
}

/// Judges `bytes` in another thread; a verdict taking longer than `seconds` is a hang.
fn within(o: &'static Original, bytes: Vec<u8>, what: &'static str, seconds: u64) -> Verdict {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(holds(o, &bytes, what));
    });
    rx.recv_timeout(std::time::Duration::from_secs(seconds))
        .unwrap_or_else(|_| panic!("{}: {what}: no verdict in {seconds} s: a hang", o.name))
}

/// A start message whose config does not validate (a negative sample spacing, a
/// negative first time of the logarithmic grid): the verifier built its sample grid from
/// it unchecked, and advancing that grid never ended (`replay --verify`, `recover`
/// hung). Now a config that does not validate is a mismatch of the start message.
#[test]
fn a_config_that_does_not_validate_is_a_mismatch_not_a_hang() {
    let o = original("elastic-80");
    for (key, value) in [("sample_dt", -1.0), ("log_t_min", -0.01)] {
        let bytes = edited(o, Ending::Finished, |p| {
            let k = run_message(p, "start");
            edit_json_message(p, k, |v| {
                v["config"]["record"][key] = serde_json::json!(value)
            });
        });
        let v = within(o, bytes, "record config negative", 30);
        assert!(
            v.mismatch && v.recovered == Some(Recovered::Refused),
            "{key}: {v:?}"
        );
    }
}

/// The config's snapshot spacing one unit in the last place off: the second snapshot is
/// then on no mark, which only the final snapshot may be; the verifier counted it as
/// holding until the next one, so recover kept it, with records after it, in a log that
/// did not verify. Now a snapshot off the marks (and the end sample) holds only once the
/// end message confirms it is the final one.
#[test]
fn a_snapshot_off_the_marks_is_kept_only_as_the_final_one() {
    let o = original("step-64");
    let bytes = edited(o, Ending::Finished, |p| {
        let k = run_message(p, "start");
        edit_json_message(p, k, |v| {
            let x = v["config"]["record"]["snapshot_every_cpp"]
                .as_f64()
                .unwrap();
            v["config"]["record"]["snapshot_every_cpp"] = serde_json::json!(next_up(x));
        });
    });
    let v = holds(o, &bytes, "snapshot_every_cpp + 1 ulp");
    assert!(v.mismatch);
    assert_eq!(v.recovered, Some(Recovered::Prefix));
}

/// A snapshot on a mark whose header says one collision more: it is then off the marks
/// and does not hold. (With the fix above, such a snapshot was taken as the provisional
/// final one before its columns were checked, and when they failed, the first snapshot
/// was left out of the recovered log instead.)
#[test]
fn a_snapshot_that_fails_off_the_marks_leaves_the_others_in_place() {
    let o = original("step-64");
    let bytes = edited(o, Ending::Finished, |p| {
        let k = p
            .messages
            .iter()
            .enumerate()
            .filter(|(_, m)| m.topic == "/snapshots")
            .nth(1)
            .unwrap()
            .0;
        let data = &mut p.messages[k].data;
        let c = u64::from_le_bytes(data[8..16].try_into().unwrap());
        data[8..16].copy_from_slice(&(c + 1).to_le_bytes());
    });
    let v = holds(o, &bytes, "the second snapshot's collisions + 1");
    assert!(v.mismatch);
    assert_eq!(v.recovered, Some(Recovered::Prefix));
}

/// Edits of the end sample, or of the samples before it: a mid-run sample labelled
/// `end`, the end sample's time one unit in the last place later, the last sample on the
/// grid before the end deleted. The end sample is on no grid point, and the verifier
/// counted it as holding as soon as its values did, so recover kept it, edited, or after
/// a gap. Now it holds only once the end message confirms it, and no grid point before
/// it may lack its sample (which also makes a log without that sample, its end message's
/// count set to match, a mismatch: it was complete and verified).
#[test]
fn an_end_sample_is_kept_only_when_the_end_message_confirms_it() {
    let o = original("constant-200");
    let samples: Vec<usize> = (0..o.parsed.messages.len())
        .filter(|&k| o.parsed.messages[k].topic == "/energy")
        .collect();
    let edit_sample = |k: usize, f: &dyn Fn(&mut EnergySample)| {
        edited(o, Ending::Finished, |p| {
            let mut s: EnergySample = serde_json::from_slice(&p.messages[k].data).unwrap();
            f(&mut s);
            p.messages[k].data = serde_json::to_vec(&s).unwrap();
        })
    };
    let middle = samples[samples.len() / 2];
    let v = holds(
        o,
        &edit_sample(middle, &|s| s.grid = "end".into()),
        "a mid sample labelled end",
    );
    assert_eq!(v.recovered, Some(Recovered::Prefix));
    let last = *samples.last().unwrap();
    let v = holds(
        o,
        &edit_sample(last, &|s| s.t = next_up(s.t)),
        "end sample t + 1 ulp",
    );
    assert_eq!(v.recovered, Some(Recovered::Prefix));
    let gap = samples[samples.len() - 2];
    let deleted = edited(o, Ending::Finished, |p| {
        p.messages.remove(gap);
    });
    let v = holds(o, &deleted, "the last grid sample deleted");
    assert_eq!(v.recovered, Some(Recovered::Prefix));
    let counted = edited(o, Ending::Finished, |p| {
        p.messages.remove(gap);
        let k = run_message(p, "end");
        edit_json_message(p, k, |v| {
            v["samples"] = serde_json::json!(v["samples"].as_u64().unwrap() - 1)
        });
    });
    let v = holds(
        o,
        &counted,
        "the last grid sample deleted, the end message's count too",
    );
    assert!(v.mismatch && v.complete_verified.is_none(), "{v:?}");
}

// ---------------------------------------------------------------------------------------
// The issue's repros.

/// `granlog run --n 64 --until-cpp 200 --snapshot-every-cpp 50` (the defaults otherwise,
/// seed 1), recorded here, loaded as an original.
fn issue_log(dir: &Path) -> Original {
    let mut config = granlog::Config {
        n: 64,
        ..granlog::Config::default()
    };
    config.stop.until_cpp = Some(200.0);
    config.record.snapshot_every_cpp = Some(50.0);
    let spec = Spec {
        name: "issue-64",
        make: Make::Fresh(config),
    };
    let path = make_original(dir, &spec).unwrap();
    Original::load("issue-64", &path).unwrap()
}

/// The compressed data of the chunks of `o`, in file order.
fn chunks(o: &Original) -> Vec<std::ops::Range<usize>> {
    o.records
        .iter()
        .filter_map(|r| chunk_data(&o.bytes, r))
        .collect()
}

/// The issue: bit 3 of byte 74973 flipped (inside the compressed data of the second
/// chunk of collision records), then recovered, gave a log holding records that were
/// not the original's. Now the chunk's CRC stops the reader before it, and the recovered
/// log is a clean prefix. The same for a bit flipped in the middle of every chunk.
#[test]
fn a_bit_flipped_in_a_chunk_recovers_to_the_original_records_only() {
    let dir = TempDir::new("issue-flip");
    let o = issue_log(&dir);
    let data = chunks(&o);
    // The issue's byte, if this layout still has it inside the second chunk after the
    // first snapshot's (the second of collision records), else that chunk's middle.
    let second = data[3].clone();
    let at = if second.contains(&74973) {
        74973
    } else {
        (second.start + second.end) / 2
    };
    let mut bytes = o.bytes.clone();
    bytes[at] ^= 1 << 3;
    let v = holds(&o, &bytes, "bit 3 of byte 74973");
    assert_eq!(v.reading, Reading::Damaged);
    assert_eq!(v.recovered, Some(Recovered::Prefix));
    for (k, c) in data.iter().enumerate() {
        let mut bytes = o.bytes.clone();
        bytes[(c.start + c.end) / 2] ^= 1 << (k % 8);
        let v = holds(&o, &bytes, &format!("a bit in the middle of chunk {k}"));
        assert_eq!(v.reading, Reading::Damaged, "chunk {k}");
        // The first two chunks hold the channels, the start message and the first
        // snapshot: without them there is nothing to recover.
        let expected = if k < 2 {
            Recovered::Refused
        } else {
            Recovered::Prefix
        };
        assert_eq!(v.recovered, Some(expected), "chunk {k}");
    }
}

/// The issue: `head -c 74974` of that log, recovered, must verify.
#[test]
fn the_issues_cut_log_recovers_to_a_log_that_verifies() {
    let dir = TempDir::new("issue-cut");
    let o = issue_log(&dir);
    let v = holds(&o, &o.bytes[..74974], "head -c 74974");
    assert_eq!(v.reading, Reading::Damaged);
    assert_eq!(v.recovered, Some(Recovered::Prefix));
}

/// The issue: a duplicated last chunk, garbage after the footer, an end message whose
/// counts disagree with the log: none is complete.
#[test]
fn a_duplicated_chunk_trailing_garbage_or_wrong_end_counts_are_not_complete() {
    let dir = TempDir::new("issue-not-complete");
    let o = issue_log(&dir);
    let last = *o.records.iter().rfind(|r| r.opcode == 0x06).unwrap();
    let mut dup = o.bytes.clone();
    dup.splice(
        last.end..last.end,
        o.bytes[last.start..last.end].iter().copied(),
    );
    let v = holds(&o, &dup, "the last chunk twice");
    assert_eq!(v.reading, Reading::Damaged);
    let mut garbage = o.bytes.clone();
    garbage.extend_from_slice(&[0u8; 7]);
    let v = holds(&o, &garbage, "garbage after the footer");
    assert_eq!(v.reading, Reading::Damaged);
    assert_eq!(v.recovered, Some(Recovered::Prefix));
    for key in ["collisions", "snapshots", "samples"] {
        for delta in [1i64, -1] {
            let bytes = edited(&o, Ending::Finished, |p| {
                let k = run_message(p, "end");
                edit_json_message(p, k, |v| {
                    v[key] = serde_json::json!(v[key].as_i64().unwrap() + delta)
                });
            });
            let v = holds(&o, &bytes, &format!("end {key} {delta:+}"));
            assert_eq!(v.reading, Reading::Damaged, "end {key} {delta:+}");
            assert!(v.complete_verified.is_none());
            assert_eq!(v.recovered, Some(Recovered::Prefix));
        }
    }
    let end: RunEnd = serde_json::from_slice(&o.parsed.messages.last().unwrap().data).unwrap();
    assert_eq!(end.collisions, 6400);
}

/// The issue found 164 of 773 random truncations of logs of N <= 100 that did not
/// recover to a log that verifies. Every truncation of a 64-disk log, here: the reader
/// never calls it complete, and recover writes a log that is complete, verifies and is
/// a clean prefix of the original (or refuses in one line when not even the first
/// snapshot is whole).
#[test]
fn every_truncation_of_a_64_disk_log_recovers_to_a_verifying_clean_prefix() {
    quiet_panics();
    let dir = TempDir::new("every-cut");
    let mut config = small(64, granlog::physics::restitution::Law::PAPER, 4.0, 11);
    config.record.snapshot_every_cpp = Some(2.0);
    config.record.sample_dt = None;
    let spec = Spec {
        name: "cut-64",
        make: Make::Fresh(config),
    };
    let o = Original::load("cut-64", &make_original(&dir, &spec).unwrap()).unwrap();
    let threads = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .min(4);
    let results: Vec<(usize, usize, Vec<String>)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (o, dir) = (&o, &dir);
                s.spawn(move || {
                    let (mut prefixes, mut refused, mut bad) = (0, 0, Vec::new());
                    let (m, r) = (
                        dir.join(format!("m{t}.mcap")),
                        dir.join(format!("r{t}.mcap")),
                    );
                    for cut in (t..o.bytes.len()).step_by(threads) {
                        std::fs::write(&m, &o.bytes[..cut]).unwrap();
                        let v = judge(&o.content, &m, &r);
                        match v.recovered {
                            Some(Recovered::Prefix) => prefixes += 1,
                            Some(Recovered::Refused) => refused += 1,
                            _ => {}
                        }
                        if !v.holds() || v.reading == Reading::Complete {
                            bad.push(format!("cut at {cut}: {:?} {:?}", v.reading, v.failures));
                        }
                    }
                    (prefixes, refused, bad)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let bad: Vec<String> = results.iter().flat_map(|r| r.2.clone()).collect();
    let prefixes: usize = results.iter().map(|r| r.0).sum();
    let refused: usize = results.iter().map(|r| r.1).sum();
    assert!(
        bad.is_empty(),
        "{} of {} cuts break the oracle:\n{}",
        bad.len(),
        o.bytes.len(),
        bad.join("\n")
    );
    // Refused only before the first snapshot is whole; recovered from there on.
    assert_eq!(prefixes + refused, o.bytes.len());
    let first_snapshot_chunk = o
        .records
        .iter()
        .filter(|r| r.opcode == 0x06)
        .nth(1)
        .unwrap();
    assert!(refused <= first_snapshot_chunk.end, "{refused} refused");
}
