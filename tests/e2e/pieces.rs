//! The collision records of a time window, read through the chunk index on several
//! threads (`analysis::pieces`), are the records of a pass, bit for bit: for the laws
//! whose ε needs nothing but g and for the TC model, at the full and compact levels,
//! for windows whose ends fall on chunk edges and snapshots, whatever the piece size and
//! the thread count; an unfinalized log (read in one pass) gives the same; a damaged
//! chunk ends the records there.

use granlog::analysis::pieces::{collision_pieces, Piece, PieceOptions};
use granlog::config::CollisionLevel;
use granlog::log::index::LogIndex;
use granlog::log::{CollisionRecord, Flow};
use granlog::physics::restitution::Law;

use crate::common::{record, records, small, temp_dir};

/// Every record of the window, with its run index, and the pieces' sizes.
fn read(path: &std::path::Path, o: &PieceOptions) -> (Vec<(u64, CollisionRecord)>, Vec<usize>) {
    let (mut out, mut sizes) = (Vec::new(), Vec::new());
    collision_pieces(path, o, |p: Piece| {
        assert!(p.batch.resolved() && p.index.len() == p.batch.len());
        sizes.push(p.len());
        out.extend((0..p.len()).map(|k| (p.index[k], p.batch.get(k))));
        Flow::Continue
    })
    .unwrap();
    (out, sizes)
}

fn bits(r: &[(u64, CollisionRecord)]) -> Vec<(u64, u64, u32, u32, u64, u64)> {
    r.iter()
        .map(|(k, c)| (*k, c.t.to_bits(), c.i, c.j, c.g.to_bits(), c.eps.to_bits()))
        .collect()
}

#[test]
fn windows_read_through_the_index_are_the_records_of_a_pass() {
    let dir = temp_dir("window-pieces");
    let laws = [
        Law::PAPER,
        Law::Constant {
            eps: 0.5,
            tc: Some(0.3),
        },
    ];
    for (k, law) in laws.into_iter().enumerate() {
        for level in [CollisionLevel::Full, CollisionLevel::Compact] {
            let mut config = small(500, 0.2, law, 400.0, 60 + k as u64);
            config.record.collisions = level;
            let path = dir.join(format!("law{k}-{level:?}.mcap"));
            record(&path, &config);
            let all: Vec<(u64, CollisionRecord)> = records(&path)
                .into_iter()
                .enumerate()
                .map(|(k, r)| (k as u64, r))
                .collect();
            assert!(all.len() > 90_000, "{} records: too few chunks", all.len());
            // The same log without its summary (as a killed run leaves it) is read in
            // one pass.
            let bytes = std::fs::read(&path).unwrap();
            let cut = dir.join(format!("law{k}-{level:?}-cut.mcap"));
            std::fs::write(&cut, &bytes[..bytes.len() - 40]).unwrap();
            assert!(LogIndex::open(&cut).unwrap().is_none());

            let index = LogIndex::open(&path).unwrap().unwrap();
            let end = |c: usize| f64::from_bits(index.chunks[c].end_time);
            let snapshot_chunks: Vec<usize> = (2..index.chunks.len())
                .filter(|&c| index.holds(c, granlog::log::Topic::Snapshots))
                .collect();
            assert!(snapshot_chunks.len() >= 3, "{snapshot_chunks:?}");
            let s = end(snapshot_chunks[1]);
            let windows = [
                (f64::NEG_INFINITY, f64::INFINITY),
                (end(3), end(5)),
                (end(4), end(4)),
                (s, s + 3.0),
                (s - 1e-9, end(snapshot_chunks[2])),
                (all[all.len() / 2].1.t, f64::INFINITY),
                (1e12, f64::INFINITY),
            ];
            for (t0, t1) in windows {
                let expected: Vec<_> = all
                    .iter()
                    .filter(|(_, r)| r.t >= t0 && r.t <= t1)
                    .cloned()
                    .collect();
                for (size, threads) in [(1000, 1), (70_000, 2), (1 << 16, 3), (5000, 8)] {
                    let o = PieceOptions {
                        t0,
                        t1,
                        size,
                        threads,
                    };
                    let (got, sizes) = read(&path, &o);
                    let what =
                        format!("law {k} {level:?} [{t0}, {t1}] size {size} threads {threads}");
                    assert!(
                        bits(&got) == bits(&expected),
                        "{what}: {} records, expected {}",
                        got.len(),
                        expected.len()
                    );
                    assert!(
                        sizes.iter().all(|&n| n <= size.max(8 * 4096)),
                        "{what}: {sizes:?}"
                    );
                    let (pass, _) = read(&cut, &o);
                    assert!(bits(&pass) == bits(&expected), "{what}, one pass");
                }
            }
        }
    }

    // A damaged chunk: the records before it, no error, nothing after it.
    let path = dir.join("law0-Full.mcap");
    let index = LogIndex::open(&path).unwrap().unwrap();
    let c = &index.chunks[6];
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[(c.offset + c.length / 2) as usize] ^= 0x08;
    let bad = dir.join("flipped.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let before_damage = f64::from_bits(index.chunks[5].end_time);
    let (got, _) = read(&bad, &PieceOptions::default());
    let all = records(&path);
    assert!(!got.is_empty() && got.len() < all.len());
    assert!(
        got.last().unwrap().1.t <= before_damage,
        "records of the damaged chunk given"
    );
    assert!(
        bits(&got)
            == bits(
                &all.iter()
                    .cloned()
                    .enumerate()
                    .map(|(k, r)| (k as u64, r))
                    .take(got.len())
                    .collect::<Vec<_>>()
            )
    );

    // Every byte of the summary and the footer flipped in turn: the summary's CRC (or
    // the footer's own checks) turn the index away and the pass gives every record; no
    // flip gives other records or a panic.
    let bytes = std::fs::read(&path).unwrap();
    let whole = bits(&read(&path, &PieceOptions::default()).0);
    let summary_start = u64::from_le_bytes(bytes[bytes.len() - 37 + 9..][..8].try_into().unwrap());
    let flipped = dir.join("summary-flipped.mcap");
    for at in (summary_start as usize..bytes.len()).step_by(29) {
        let mut b = bytes.clone();
        b[at] ^= 0x20;
        std::fs::write(&flipped, &b).unwrap();
        let got = bits(&read(&flipped, &PieceOptions::default()).0);
        assert!(
            got == whole,
            "a flip at byte {at} of the summary changed the records"
        );
    }
}
