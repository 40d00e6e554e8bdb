//! The `/snapshots` channel, encoded and decoded here and nowhere else (documented in
//! `schemas/granlog.Snapshot.v3.json`).
//!
//! Layout 3 (format version 3) writes one snapshot as consecutive messages, its
//! *pieces*, of at most [`SNAPSHOT_PIECE`] disks each (ids `first .. first + count` of
//! `total`), every column of a piece byte-shuffled as in layout 2. The recorder so never
//! holds a whole encoded snapshot (60 bytes per disk: 60 MB at N = 10⁶) beside the
//! engine, only a few pieces of 120 kB in flight. Readers get whole snapshots:
//! [`SnapshotJoiner`] joins the pieces back into one layout-3 message of all the disks,
//! which [`Snapshot::decode`] reads like a layout-1 or -2 message (whole by itself).

use std::ops::Range;

use super::columns::{get_planes, plain, shuffle_into, Cursor};
use crate::physics::collision::DiskState;

/// Disks per `/snapshots` message: 2048 are 120 kB encoded, written into the channel to
/// the writer a few at a time. (4096 held 0.5 MiB
/// more at the peak of a recorded N = 10⁵ run, 19 204 against 18 740 KiB, for a log
/// 0.1 % smaller.)
pub const SNAPSHOT_PIECE: usize = 2048;

/// Layout version written into every `/snapshots` message.
pub const SNAPSHOT_LAYOUT: u32 = 3;
const LAYOUT: u32 = SNAPSHOT_LAYOUT;
/// Header bytes of layouts 1 and 2 (version, count, collisions, time, index).
const HEADER_V2: usize = 32;
/// Header bytes of layout 3: layout 2's, then `total` and `first`.
const HEADER: usize = 40;
/// Encoded bytes per disk: seven f64 columns and one u32.
const DISK_BYTES: usize = 60;
/// Value widths of the columns, in their order.
const WIDTHS: [usize; 8] = [8, 8, 8, 8, 8, 8, 8, 4];

/// A decoded snapshot: the state of all disks at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Snapshot number within the run.
    pub index: u64,
    /// Simulated time.
    pub time: f64,
    /// Collisions executed before it.
    pub collisions: u64,
    /// x at `time`, wrapped.
    pub x: Vec<f64>,
    /// y at `time`, wrapped.
    pub y: Vec<f64>,
    /// Velocity x.
    pub vx: Vec<f64>,
    /// Velocity y.
    pub vy: Vec<f64>,
    /// Reference x (at `t_ref`).
    pub x_ref: Vec<f64>,
    /// Reference y.
    pub y_ref: Vec<f64>,
    /// Reference times.
    pub t_ref: Vec<f64>,
    /// Per-disk collision counts.
    pub n_coll: Vec<u32>,
}

/// One disk's row of a snapshot: the seven f64 columns in order, and its count.
#[derive(Clone, Copy)]
struct Row([f64; 7], u32);

/// Rows the encoder computes at a time (16 kB on the stack), before it writes them into
/// the eight columns: each row once, its records read once.
const ROW_BLOCK: usize = 256;

/// The header fields every piece of one snapshot shares.
#[derive(Debug, Clone, Copy)]
struct Head {
    index: u64,
    time: f64,
    collisions: u64,
    total: usize,
}

/// What the header of a message says.
#[derive(Debug, Clone, Copy)]
struct Piece {
    layout: u32,
    head: Head,
    first: usize,
    count: usize,
}

impl Piece {
    /// Reads and checks a message's header and length.
    fn read(data: &[u8]) -> Result<Piece, String> {
        let mut r = Cursor::new(data);
        let layout = r.u32()?;
        if !(1..=LAYOUT).contains(&layout) {
            return Err(format!(
                "snapshot layout version {layout}, expected 1 to {LAYOUT}"
            ));
        }
        let count = r.u32()? as usize;
        let collisions = r.u64()?;
        let time = r.f64()?;
        let index = r.u64()?;
        let (total, first, header) = if layout == LAYOUT {
            (r.u32()? as usize, r.u32()? as usize, HEADER)
        } else {
            (count, 0, HEADER_V2)
        };
        if layout == LAYOUT && (count == 0 || first + count > total) {
            return Err(format!(
                "snapshot {index}: a piece of disks {first}..{} of {total}",
                first + count
            ));
        }
        let expected = header as u128 + (DISK_BYTES * count) as u128;
        if data.len() as u128 != expected {
            return Err(format!(
                "snapshot of {count} disks is {} bytes, expected {expected}",
                data.len()
            ));
        }
        Ok(Piece {
            layout,
            head: Head {
                index,
                time,
                collisions,
                total,
            },
            first,
            count,
        })
    }

    /// All the disks of the snapshot.
    fn is_whole(&self) -> bool {
        self.first == 0 && self.count == self.head.total
    }
}

/// Clears `out` and encodes disks `ids` of the snapshot `head` as one layout-3 message,
/// the row of disk k being `row(k)`.
fn encode_piece(out: &mut Vec<u8>, head: Head, ids: Range<usize>, row: impl Fn(usize) -> Row) {
    let (first, count) = (ids.start, ids.len());
    out.clear();
    out.reserve(HEADER + DISK_BYTES * count);
    out.extend_from_slice(&LAYOUT.to_le_bytes());
    out.extend_from_slice(&(count as u32).to_le_bytes());
    out.extend_from_slice(&head.collisions.to_le_bytes());
    out.extend_from_slice(&head.time.to_le_bytes());
    out.extend_from_slice(&head.index.to_le_bytes());
    out.extend_from_slice(&(head.total as u32).to_le_bytes());
    out.extend_from_slice(&(first as u32).to_le_bytes());
    let start = out.len();
    out.resize(start + DISK_BYTES * count, 0);
    let (f64s, counts) = out[start..].split_at_mut(7 * 8 * count);
    let mut rows = [Row([0.0; 7], 0); ROW_BLOCK];
    for b in (0..count).step_by(ROW_BLOCK) {
        let block = b..(b + ROW_BLOCK).min(count);
        for k in block.clone() {
            rows[k - b] = row(first + k);
        }
        for (c, planes) in f64s.chunks_exact_mut(8 * count).enumerate() {
            shuffle_into(planes, count, block.clone(), |k| {
                rows[k - b].0[c].to_le_bytes()
            });
        }
        shuffle_into(counts, count, block, |k| rows[k - b].1.to_le_bytes());
    }
}

/// The id ranges of the pieces of a snapshot of `total` disks.
pub fn pieces(total: usize) -> impl Iterator<Item = Range<usize>> {
    (0..total)
        .step_by(SNAPSHOT_PIECE)
        .map(move |first| first..(first + SNAPSHOT_PIECE).min(total))
}

impl Snapshot {
    /// Builds a snapshot from the engine's state view.
    pub fn from_state(index: u64, s: &crate::run::observer::StateView) -> Self {
        Self::from_disks(index, s.now, s.collisions, s.l, &s.disk_states())
    }

    /// The snapshot at time `time` (after `collisions` collisions) of disks whose
    /// reference states are `disks`, in a box of side `l`: positions streamed to `time`
    /// and wrapped, as the engine and the replay both do.
    pub fn from_disks(index: u64, time: f64, collisions: u64, l: f64, disks: &[DiskState]) -> Self {
        let bx = crate::physics::geometry::PeriodicBox { l };
        let col = |f: &dyn Fn(&DiskState) -> f64| -> Vec<f64> { disks.iter().map(f).collect() };
        let at = |d: &DiskState| d.position_at(time);
        Snapshot {
            index,
            time,
            collisions,
            x: col(&|d| bx.wrap(at(d).x)),
            y: col(&|d| bx.wrap(at(d).y)),
            vx: col(&|d| d.vx),
            vy: col(&|d| d.vy),
            x_ref: col(&|d| d.x),
            y_ref: col(&|d| d.y),
            t_ref: col(&|d| d.t),
            n_coll: disks.iter().map(|d| d.count).collect(),
        }
    }

    /// The state digest a resumed log's start message carries (`resumed_from.state_digest`,
    /// format 4): 64-bit FNV-1a over the bytes, little-endian, of `index` (u64), `time`
    /// (f64), `collisions` (u64) and N (u64), then the columns x, y, vx, vy, x_ref,
    /// y_ref, t_ref (N f64 each, in id order) and n_coll (N u32):
    ///
    /// h₀ = 0xcbf29ce484222325, hₖ₊₁ = (hₖ ⊕ byteₖ) · 0x100000001b3 mod 2⁶⁴.
    ///
    /// Not a defence against a forger, a check that the state a resumed log starts from is
    /// the one it took over: one changed bit of any value changes it.
    pub fn state_digest(&self) -> u64 {
        const PRIME: u64 = 0x0100_0000_01b3;
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |bytes: &[u8]| {
            for &b in bytes {
                h = (h ^ u64::from(b)).wrapping_mul(PRIME);
            }
        };
        eat(&self.index.to_le_bytes());
        eat(&self.time.to_le_bytes());
        eat(&self.collisions.to_le_bytes());
        eat(&(self.len() as u64).to_le_bytes());
        for column in [
            &self.x,
            &self.y,
            &self.vx,
            &self.vy,
            &self.x_ref,
            &self.y_ref,
            &self.t_ref,
        ] {
            for v in column.iter() {
                eat(&v.to_le_bytes());
            }
        }
        for c in &self.n_coll {
            eat(&c.to_le_bytes());
        }
        h
    }

    /// Number of disks.
    pub fn len(&self) -> usize {
        self.vx.len()
    }

    /// Whether it holds no disk.
    pub fn is_empty(&self) -> bool {
        self.vx.is_empty()
    }

    /// The kinetic temperature of its disks of mass `mass`, T = m Σ v² / (2N).
    pub fn temperature(&self, mass: f64) -> f64 {
        let sum: f64 = self
            .vx
            .iter()
            .zip(&self.vy)
            .map(|(a, b)| a * a + b * b)
            .sum();
        mass * sum / (2.0 * self.len() as f64)
    }

    /// The reference states recorded in the snapshot, by disk id.
    pub fn disks(&self) -> Vec<DiskState> {
        (0..self.len())
            .map(|k| DiskState {
                x: self.x_ref[k],
                y: self.y_ref[k],
                vx: self.vx[k],
                vy: self.vy[k],
                t: self.t_ref[k],
                count: self.n_coll[k],
            })
            .collect()
    }

    fn head(&self) -> Head {
        Head {
            index: self.index,
            time: self.time,
            collisions: self.collisions,
            total: self.len(),
        }
    }

    /// Encodes disks `ids` (one of [`pieces`]) of the snapshot of `state` into `out`
    /// (cleared first) straight from the engine's records: byte for byte what
    /// `from_state(index, state).encode_piece(ids, out)` gives, without the copy.
    pub fn encode_state_piece(
        index: u64,
        s: &crate::run::observer::StateView,
        ids: Range<usize>,
        out: &mut Vec<u8>,
    ) {
        let head = Head {
            index,
            time: s.now,
            collisions: s.collisions,
            total: s.len(),
        };
        let bx = crate::physics::geometry::PeriodicBox { l: s.l };
        encode_piece(out, head, ids, |k| {
            let d = s.disk(k);
            let p = d.position_at(s.now);
            Row(
                [bx.wrap(p.x), bx.wrap(p.y), d.vx, d.vy, d.x, d.y, d.t],
                d.count,
            )
        });
    }

    /// Encodes disks `ids` of the snapshot into `out` (cleared first), per
    /// `schemas/granlog.Snapshot.v3.json`.
    pub fn encode_piece(&self, ids: Range<usize>, out: &mut Vec<u8>) {
        encode_piece(out, self.head(), ids, |k| {
            Row(
                [
                    self.x[k],
                    self.y[k],
                    self.vx[k],
                    self.vy[k],
                    self.x_ref[k],
                    self.y_ref[k],
                    self.t_ref[k],
                ],
                self.n_coll[k],
            )
        });
    }

    /// Encodes the whole snapshot as one message (one piece of all the disks): what
    /// [`SnapshotJoiner`] makes of the pieces.
    pub fn encode(&self, out: &mut Vec<u8>) {
        self.encode_piece(0..self.len(), out);
    }

    /// Decodes a whole snapshot: a layout-1 or -2 message, or a layout-3 message of all
    /// the disks (one joined by [`SnapshotJoiner`]). `Err` says what is wrong, never
    /// panics.
    pub fn decode(data: &[u8]) -> Result<Self, String> {
        let piece = Piece::read(data)?;
        if !piece.is_whole() {
            return Err(format!(
                "snapshot {}: disks {}..{} of {}, a piece (join the pieces first)",
                piece.head.index,
                piece.first,
                piece.first + piece.count,
                piece.head.total
            ));
        }
        let n = piece.count;
        let header = if piece.layout == LAYOUT {
            HEADER
        } else {
            HEADER_V2
        };
        let mut r = Cursor::new(&data[header..]);
        let shuffled = piece.layout >= 2;
        let mut f64s = || -> Result<Vec<f64>, String> {
            let col = r.take(8 * n)?;
            Ok(if shuffled {
                get_planes(col, n).map(f64::from_le_bytes).collect()
            } else {
                plain(col).map(f64::from_le_bytes).collect()
            })
        };
        let (x, y, vx, vy) = (f64s()?, f64s()?, f64s()?, f64s()?);
        let (x_ref, y_ref, t_ref) = (f64s()?, f64s()?, f64s()?);
        let col = r.take(4 * n)?;
        let n_coll = if shuffled {
            get_planes(col, n).map(u32::from_le_bytes).collect()
        } else {
            plain(col).map(u32::from_le_bytes).collect()
        };
        let Head {
            index,
            time,
            collisions,
            ..
        } = piece.head;
        Ok(Snapshot {
            index,
            time,
            collisions,
            x,
            y,
            vx,
            vy,
            x_ref,
            y_ref,
            t_ref,
            n_coll,
        })
    }
}

/// Joins the pieces of each snapshot, given in order, into one message of all its disks.
#[derive(Debug)]
pub struct SnapshotJoiner {
    /// The snapshot being joined and the next disk it expects.
    open: Option<(Head, usize)>,
    whole: Vec<u8>,
    /// Largest joined message accepted, in bytes.
    limit: usize,
}

impl Default for SnapshotJoiner {
    fn default() -> Self {
        Self::with_limit(usize::MAX)
    }
}

impl SnapshotJoiner {
    /// A joiner that refuses snapshots whose joined message would exceed `limit` bytes (a
    /// damaged `total` must not make a reader allocate gigabytes for a small file).
    pub fn with_limit(limit: usize) -> Self {
        SnapshotJoiner {
            open: None,
            whole: Vec::new(),
            limit,
        }
    }

    /// Takes the next `/snapshots` message: the whole snapshot once its last piece is in
    /// (a layout-1 or -2 message, or a piece of all the disks, at once), `None` while
    /// pieces are missing. Pieces out of order, or of two snapshots interleaved, are an
    /// error.
    pub fn add<'a>(&'a mut self, data: &'a [u8]) -> Result<Option<&'a [u8]>, String> {
        let piece = Piece::read(data)?;
        if let Some((head, next)) = self.open {
            let h = piece.head;
            let same = (h.index, h.collisions, h.total, h.time.to_bits())
                == (head.index, head.collisions, head.total, head.time.to_bits());
            if piece.layout != LAYOUT || !same || piece.first != next {
                self.open = None;
                return Err(format!(
                    "snapshot {} ends after {next} of its {} disks: then disks {}..{} of snapshot {}",
                    head.index,
                    head.total,
                    piece.first,
                    piece.first + piece.count,
                    piece.head.index
                ));
            }
        } else if piece.is_whole() {
            return Ok(Some(data));
        } else if piece.first != 0 {
            return Err(format!(
                "snapshot {}: its first piece starts at disk {}",
                piece.head.index, piece.first
            ));
        } else {
            let head = piece.head;
            let bytes = HEADER as u128 + (DISK_BYTES * head.total) as u128;
            if bytes > self.limit as u128 {
                return Err(format!(
                    "snapshot {} of {} disks: {bytes} bytes joined, more than this file can hold",
                    head.index, head.total
                ));
            }
            // The joined message: this piece's header, as a piece of all the disks.
            self.whole.clear();
            self.whole.extend_from_slice(&data[..HEADER]);
            self.whole[4..8].copy_from_slice(&(head.total as u32).to_le_bytes());
            self.whole.resize(HEADER + DISK_BYTES * head.total, 0);
            self.open = Some((head, 0));
        }
        let (head, next) = self.open.as_mut().expect("a snapshot is open");
        let (total, first, count) = (head.total, piece.first, piece.count);
        // Plane p of a column of width w: `count` bytes in the piece, at `first` of the
        // `total` in the joined message.
        let (mut from, mut to) = (HEADER, HEADER);
        for w in WIDTHS {
            for p in 0..w {
                let src = &data[from + p * count..][..count];
                self.whole[to + p * total + first..][..count].copy_from_slice(src);
            }
            from += w * count;
            to += w * total;
        }
        *next += count;
        if *next < total {
            return Ok(None);
        }
        self.open = None;
        Ok(Some(&self.whole))
    }

    /// The snapshot left incomplete, if any: (index, disks joined, total).
    pub fn incomplete(&self) -> Option<(u64, usize, usize)> {
        self.open.map(|(h, next)| (h.index, next, h.total))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::columns::put_planes;

    fn sample(n: usize) -> Snapshot {
        let col = |s: f64| (0..n).map(|k| s + k as f64 * 0.25).collect::<Vec<_>>();
        Snapshot {
            index: 2,
            time: 1.5,
            collisions: 77,
            x: col(0.0),
            y: col(1.0),
            vx: col(-2.0),
            vy: col(3.0),
            x_ref: col(4.0),
            y_ref: col(5.0),
            t_ref: col(6.0),
            n_coll: (0..n as u32).map(|k| k * 7919).collect(),
        }
    }

    #[test]
    fn snapshot_round_trip_and_damage() {
        let s = sample(3);
        let mut buf = Vec::new();
        s.encode(&mut buf);
        assert_eq!(buf.len(), 40 + 3 * 60);
        assert_eq!(WIDTHS.iter().sum::<usize>(), DISK_BYTES);
        assert_eq!(Snapshot::decode(&buf).unwrap(), s);
        for cut in 0..buf.len() {
            assert!(Snapshot::decode(&buf[..cut]).is_err());
        }
        let mut bad = buf.clone();
        bad[0] = 9;
        assert!(Snapshot::decode(&bad).unwrap_err().contains("version 9"));
    }

    #[test]
    fn layouts_1_and_2_are_still_read() {
        let s = sample(3);
        let mut head = Vec::new();
        head.extend_from_slice(&1u32.to_le_bytes());
        head.extend_from_slice(&3u32.to_le_bytes());
        head.extend_from_slice(&77u64.to_le_bytes());
        head.extend_from_slice(&1.5f64.to_le_bytes());
        head.extend_from_slice(&2u64.to_le_bytes());
        let f64s = [&s.x, &s.y, &s.vx, &s.vy, &s.x_ref, &s.y_ref, &s.t_ref];
        // Layout 1: the columns plain.
        let mut v1 = head.clone();
        for col in f64s {
            for v in col.iter() {
                v1.extend_from_slice(&v.to_le_bytes());
            }
        }
        for c in &s.n_coll {
            v1.extend_from_slice(&c.to_le_bytes());
        }
        assert_eq!(Snapshot::decode(&v1).unwrap(), s);
        // Layout 2: the same columns byte-shuffled.
        let mut v2 = head;
        v2[0] = 2;
        for col in f64s {
            put_planes(&mut v2, 3, |k| col[k].to_le_bytes());
        }
        put_planes(&mut v2, 3, |k| s.n_coll[k].to_le_bytes());
        assert_eq!(Snapshot::decode(&v2).unwrap(), s);
        // Each is whole by itself.
        let mut joiner = SnapshotJoiner::default();
        assert_eq!(joiner.add(&v2).unwrap(), Some(&v2[..]));
    }

    #[test]
    fn pieces_join_into_the_whole_snapshot() {
        for n in [
            1,
            SNAPSHOT_PIECE - 1,
            SNAPSHOT_PIECE,
            2 * SNAPSHOT_PIECE + 5,
        ] {
            let s = sample(n);
            let mut whole = Vec::new();
            s.encode(&mut whole);
            let mut joiner = SnapshotJoiner::default();
            let ranges: Vec<_> = pieces(n).collect();
            assert_eq!(ranges.len(), n.div_ceil(SNAPSHOT_PIECE));
            let mut piece = Vec::new();
            for (k, ids) in ranges.iter().enumerate() {
                s.encode_piece(ids.clone(), &mut piece);
                assert!(piece.len() <= 40 + 60 * SNAPSHOT_PIECE);
                let joined = joiner.add(&piece).unwrap();
                if k + 1 < ranges.len() {
                    assert_eq!(joined, None);
                    assert_eq!(joiner.incomplete(), Some((2, ids.end, n)));
                } else {
                    assert_eq!(joined, Some(&whole[..]), "n = {n}");
                }
            }
            assert_eq!(joiner.incomplete(), None);
            assert_eq!(Snapshot::decode(&whole).unwrap(), s);
        }
    }

    #[test]
    fn pieces_out_of_order_are_refused() {
        let n = 2 * SNAPSHOT_PIECE + 5;
        let s = sample(n);
        let encoded: Vec<Vec<u8>> = pieces(n)
            .map(|ids| {
                let mut out = Vec::new();
                s.encode_piece(ids, &mut out);
                out
            })
            .collect();
        // A piece on its own is not a snapshot.
        assert!(Snapshot::decode(&encoded[0])
            .unwrap_err()
            .contains("a piece"));
        // A missing piece.
        let mut joiner = SnapshotJoiner::default();
        joiner.add(&encoded[0]).unwrap();
        let err = joiner.add(&encoded[2]).unwrap_err();
        assert!(
            err.contains(&format!("ends after {SNAPSHOT_PIECE} ")),
            "{err}"
        );
        // Not starting at disk 0.
        let mut joiner = SnapshotJoiner::default();
        assert!(joiner.add(&encoded[1]).is_err());
        // The next snapshot before this one is complete.
        let mut other = s.clone();
        other.index = 3;
        let mut next = Vec::new();
        other.encode_piece(SNAPSHOT_PIECE..2 * SNAPSHOT_PIECE, &mut next);
        let mut joiner = SnapshotJoiner::default();
        joiner.add(&encoded[0]).unwrap();
        assert!(joiner.add(&next).is_err());
        // A damaged total: refused before anything is allocated for it.
        let mut huge = encoded[0].clone();
        huge[32..36].copy_from_slice(&u32::MAX.to_le_bytes());
        let err = SnapshotJoiner::with_limit(1 << 26).add(&huge).unwrap_err();
        assert!(err.contains("more than this file can hold"), "{err}");
        // A piece beyond the total.
        let mut bad = encoded[2].clone();
        bad[36..40].copy_from_slice(&(n as u32).to_le_bytes());
        assert!(Snapshot::decode(&bad).is_err());
    }
}
