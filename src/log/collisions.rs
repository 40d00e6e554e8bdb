//! The `/collisions` channel, encoded and decoded here and nowhere else (specified in
//! `docs/format.md` and `schemas/granlog.CollisionBatch.v3.json`).
//!
//! Layout 3 (format 4) stores no ε: readers derive it from g and the recorded law
//! (`crate::analysis::records`). Its header carries the batch's first and last time, and
//! its columns are one of two kinds, the run's `record.collisions` level:
//!
//! - **full**: t as differences of bit patterns, i, j, g;
//! - **compact**: i, j and, for each time, the difference of its bit pattern from that of
//!   the pair's contact time predicted from the two disks' states before the collision
//!   ([`crate::physics::collision::pair_contact_time`] with `now` the later of their
//!   reference times) — zero almost always. g, ε and t itself come from the replay.
//!
//! Every column is byte-shuffled (all first bytes of the column, then all second bytes,
//! …): exponent and high bytes become runs zstd compresses to almost nothing, and no bit
//! is lost. Layouts 1 (plain columns, format 1) and 2 (shuffled, with ε; formats 2 and 3)
//! are still read.

use super::columns::{get_planes, plain, put_planes, Cursor};

/// Binary layout version written into every `/collisions` message.
pub const COLLISION_LAYOUT: u32 = 3;

/// What a layout-3 batch's columns are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Columns {
    /// t, i, j, g (and, layouts 1 and 2, ε).
    #[default]
    Full,
    /// i, j and the time corrections; t, g and ε from the replay.
    Compact,
}

/// One collision as readers see it: recorded or derived, every field known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionRecord {
    /// Simulated time.
    pub t: f64,
    /// First disk (the lower id).
    pub i: u32,
    /// Second disk.
    pub j: u32,
    /// Impact speed.
    pub g: f64,
    /// Coefficient of restitution applied (derived, never stored from format 4 on).
    pub eps: f64,
}

/// Columns of a `/collisions` batch. What a decoded batch holds depends on its kind:
/// full: `t`, `i`, `j`, `g` (layouts 1–2 also `eps`); compact: `i`, `j`, `t_corr`. The
/// missing columns are empty until `crate::analysis::records` derives them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CollisionBatch {
    /// Run index of the first record.
    pub first_index: u64,
    /// Which columns the batch is made of.
    pub columns: Columns,
    /// Times.
    pub t: Vec<f64>,
    /// First disks.
    pub i: Vec<u32>,
    /// Second disks.
    pub j: Vec<u32>,
    /// Impact speeds.
    pub g: Vec<f64>,
    /// Restitution coefficients (derived).
    pub eps: Vec<f64>,
    /// Compact: bits(t) − bits(predicted contact time), wrapping.
    pub t_corr: Vec<u64>,
    /// Compact, as decoded: the first and last time of the batch, from its header.
    pub span: Option<(f64, f64)>,
}

/// What [`CollisionBatch::peek`] reads of a batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchHeader {
    /// Run index of the first record.
    pub first_index: u64,
    /// Records in the batch.
    pub count: usize,
    /// Times of the first and last record.
    pub span: Option<(f64, f64)>,
    /// Layout version.
    pub layout: u32,
    /// Which columns.
    pub columns: Columns,
}

/// Header of layouts 1 and 2: layout, count, first index.
const OLD_HEADER: usize = 16;
/// Header of layout 3: layout, count, first index, kind, reserved, first and last time.
const HEADER: usize = 40;

impl CollisionBatch {
    /// An empty batch with room for `n` records.
    pub fn with_capacity(n: usize) -> Self {
        CollisionBatch {
            t: Vec::with_capacity(n),
            i: Vec::with_capacity(n),
            j: Vec::with_capacity(n),
            g: Vec::with_capacity(n),
            ..Default::default()
        }
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.i.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.i.is_empty()
    }

    /// Whether every column is known (t, i, j, g and ε).
    pub fn resolved(&self) -> bool {
        let n = self.len();
        self.t.len() == n && self.g.len() == n && self.eps.len() == n
    }

    /// Appends one full record (t, i, j, g, ε: what the engine reported).
    #[inline]
    pub fn push(&mut self, r: CollisionRecord) {
        self.t.push(r.t);
        self.i.push(r.i);
        self.j.push(r.j);
        self.g.push(r.g);
        self.eps.push(r.eps);
    }

    /// Appends what the full level records of a collision (no ε).
    #[inline]
    pub fn push_full(&mut self, t: f64, i: u32, j: u32, g: f64) {
        self.t.push(t);
        self.i.push(i);
        self.j.push(j);
        self.g.push(g);
    }

    /// Appends one compact record: its time and the correction of its predicted time.
    #[inline]
    pub fn push_compact(&mut self, t: f64, i: u32, j: u32, t_corr: u64) {
        self.columns = Columns::Compact;
        self.t.push(t);
        self.i.push(i);
        self.j.push(j);
        self.t_corr.push(t_corr);
    }

    /// Record `k` of a resolved batch.
    pub fn get(&self, k: usize) -> CollisionRecord {
        CollisionRecord {
            t: self.t[k],
            i: self.i[k],
            j: self.j[k],
            g: self.g[k],
            eps: self.eps[k],
        }
    }

    /// Keeps only the first `k` records.
    pub fn truncate(&mut self, k: usize) {
        self.t.truncate(k);
        self.i.truncate(k);
        self.j.truncate(k);
        self.g.truncate(k);
        self.eps.truncate(k);
        self.t_corr.truncate(k);
    }

    /// Empties the batch; the next record gets run index `first_index`.
    pub fn clear(&mut self, first_index: u64) {
        self.first_index = first_index;
        self.t.clear();
        self.i.clear();
        self.j.clear();
        self.g.clear();
        self.eps.clear();
        self.t_corr.clear();
        self.span = None;
    }

    /// Encodes into `out` (cleared first), per `schemas/granlog.CollisionBatch.v3.json`:
    /// the header with the first and last time, then the columns of the batch's kind,
    /// byte-shuffled (full: t as bit-pattern differences, the first one as is, i, j, g;
    /// compact: i, j, the time corrections). ε is never written.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let n = self.len();
        out.clear();
        out.reserve(HEADER + n * 24);
        out.extend_from_slice(&COLLISION_LAYOUT.to_le_bytes());
        out.extend_from_slice(&(n as u32).to_le_bytes());
        out.extend_from_slice(&self.first_index.to_le_bytes());
        let kind: u32 = match self.columns {
            Columns::Full => 0,
            Columns::Compact => 1,
        };
        out.extend_from_slice(&kind.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        // A compact batch as decoded has no times, only its span.
        let (first, last) = match (self.t.first(), self.t.last()) {
            (Some(&a), Some(&z)) => (a, z),
            _ => self.span.unwrap_or((0.0, 0.0)),
        };
        out.extend_from_slice(&first.to_le_bytes());
        out.extend_from_slice(&last.to_le_bytes());
        match self.columns {
            Columns::Full => {
                let bits = |k: usize| self.t[k].to_bits();
                put_planes(out, n, |k| {
                    let prev = if k == 0 { 0 } else { bits(k - 1) };
                    bits(k).wrapping_sub(prev).to_le_bytes()
                });
                put_planes(out, n, |k| self.i[k].to_le_bytes());
                put_planes(out, n, |k| self.j[k].to_le_bytes());
                put_planes(out, n, |k| self.g[k].to_le_bytes());
            }
            Columns::Compact => {
                put_planes(out, n, |k| self.i[k].to_le_bytes());
                put_planes(out, n, |k| self.j[k].to_le_bytes());
                put_planes(out, n, |k| self.t_corr[k].to_le_bytes());
            }
        }
    }

    /// Checks a message's header and length.
    pub fn peek(data: &[u8]) -> Result<BatchHeader, String> {
        let mut r = Cursor::new(data);
        let layout = r.u32()?;
        if !(1..=3).contains(&layout) {
            return Err(format!(
                "collision batch layout version {layout}, expected 1 to 3"
            ));
        }
        let n = r.u32()? as usize;
        let first_index = r.u64()?;
        let (columns, width, header) = if layout < 3 {
            (Columns::Full, 32, OLD_HEADER)
        } else {
            match r.u32()? {
                0 => (Columns::Full, 24, HEADER),
                1 => (Columns::Compact, 16, HEADER),
                k => return Err(format!("collision batch of unknown kind {k}")),
            }
        };
        let expected = header + n * width;
        if data.len() != expected {
            return Err(format!(
                "collision batch of {n} records is {} bytes, expected {expected}",
                data.len()
            ));
        }
        let span = if n == 0 {
            None
        } else if layout == 3 {
            let _reserved = r.u32()?;
            Some((r.f64()?, r.f64()?))
        } else {
            // The first and last time only: layout 2's last is the running sum of every
            // difference, summed without keeping the others.
            let col = &data[OLD_HEADER..OLD_HEADER + 8 * n];
            Some(if layout == 1 {
                let mut values = plain(col).map(f64::from_le_bytes);
                let first = values.next().expect("n > 0");
                (first, values.last().unwrap_or(first))
            } else {
                let mut deltas = get_planes(col, n).map(u64::from_le_bytes);
                let first = deltas.next().expect("n > 0");
                let last = deltas.fold(first, u64::wrapping_add);
                (f64::from_bits(first), f64::from_bits(last))
            })
        };
        Ok(BatchHeader {
            first_index,
            count: n,
            span,
            layout,
            columns,
        })
    }

    /// Decodes a message (layout 1, 2 or 3); `Err` says what is wrong, never panics.
    pub fn decode(data: &[u8]) -> Result<Self, String> {
        let mut batch = CollisionBatch::default();
        batch.first_index = Self::decode_append(data, &mut batch)?.0;
        Ok(batch)
    }

    /// Decodes a message onto the end of `out`'s columns (its `first_index` left as it
    /// is), for readers that gather many batches into one set of columns without a
    /// batch of their own in between; returns the message's first run index and count.
    /// A batch of another kind than `out`'s records so far is refused.
    pub fn decode_append(data: &[u8], out: &mut CollisionBatch) -> Result<(u64, usize), String> {
        let head = Self::peek(data)?;
        let n = head.count;
        if !out.is_empty() && out.columns != head.columns {
            return Err("a compact collision batch among full ones, or the reverse".into());
        }
        out.columns = head.columns;
        let header = if head.layout < 3 { OLD_HEADER } else { HEADER };
        let mut at = header;
        let mut col = |width: usize| {
            let c = &data[at..at + width * n];
            at += width * n;
            c
        };
        match (head.layout, head.columns) {
            (1, _) => {
                out.t.extend(plain(col(8)).map(f64::from_le_bytes));
                out.i.extend(plain(col(4)).map(u32::from_le_bytes));
                out.j.extend(plain(col(4)).map(u32::from_le_bytes));
                out.g.extend(plain(col(8)).map(f64::from_le_bytes));
                out.eps.extend(plain(col(8)).map(f64::from_le_bytes));
            }
            (_, Columns::Full) => {
                // t: the running sum of the stored bit-pattern differences.
                let mut bits = 0u64;
                out.t.extend(get_planes(col(8), n).map(|d| {
                    bits = bits.wrapping_add(u64::from_le_bytes(d));
                    f64::from_bits(bits)
                }));
                out.i.extend(get_planes(col(4), n).map(u32::from_le_bytes));
                out.j.extend(get_planes(col(4), n).map(u32::from_le_bytes));
                out.g.extend(get_planes(col(8), n).map(f64::from_le_bytes));
                if head.layout == 2 {
                    out.eps
                        .extend(get_planes(col(8), n).map(f64::from_le_bytes));
                } else if let Some((first, last)) = head.span {
                    let (a, z) = (out.t[out.t.len() - n], out.t[out.t.len() - 1]);
                    if a.to_bits() != first.to_bits() || z.to_bits() != last.to_bits() {
                        return Err(format!(
                            "collision batch's times run from {a} to {z}, its header says \
                             {first} to {last}"
                        ));
                    }
                }
            }
            (_, Columns::Compact) => {
                out.i.extend(get_planes(col(4), n).map(u32::from_le_bytes));
                out.j.extend(get_planes(col(4), n).map(u32::from_le_bytes));
                out.t_corr
                    .extend(get_planes(col(8), n).map(u64::from_le_bytes));
                out.span = match (out.span, head.span) {
                    (Some((a, _)), Some((_, z))) => Some((a, z)),
                    (s, None) => s,
                    (None, s) => s,
                };
            }
        }
        Ok((head.first_index, n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collision_batch_round_trip_and_damage() {
        let mut b = CollisionBatch::default();
        b.clear(42);
        for k in 0..5 {
            b.push(CollisionRecord {
                t: k as f64 * 0.5,
                i: k,
                j: 10 + k,
                g: 1.0 / (k + 1) as f64,
                eps: 0.6,
            });
        }
        let mut buf = Vec::new();
        b.encode(&mut buf);
        assert_eq!(buf.len(), 40 + 5 * 24);
        // ε is not stored: everything else comes back.
        let back = CollisionBatch::decode(&buf).unwrap();
        assert!(back.eps.is_empty() && !back.resolved());
        let mut expected = b.clone();
        expected.eps.clear();
        assert_eq!(back, expected);
        assert_eq!(
            CollisionBatch::peek(&buf).unwrap(),
            BatchHeader {
                first_index: 42,
                count: 5,
                span: Some((0.0, 2.0)),
                layout: 3,
                columns: Columns::Full,
            }
        );
        // A header whose span the columns contradict.
        let mut lie = buf.clone();
        lie[32..40].copy_from_slice(&3.0f64.to_le_bytes());
        assert!(CollisionBatch::decode(&lie)
            .unwrap_err()
            .contains("header says"));
        for cut in 0..buf.len() {
            assert!(CollisionBatch::decode(&buf[..cut]).is_err());
            assert!(CollisionBatch::peek(&buf[..cut]).is_err());
        }
        let mut bad = buf.clone();
        bad[0] = 9;
        assert!(CollisionBatch::decode(&bad)
            .unwrap_err()
            .contains("version 9"));
        let mut huge = buf.clone();
        huge[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(CollisionBatch::decode(&huge).is_err());
    }

    #[test]
    fn collision_times_round_trip_bit_for_bit_in_any_order() {
        let mut b = CollisionBatch::default();
        for (k, t) in [3.5, 1e-300, 0.0, -0.0, f64::MAX, 2.0, f64::NAN, 7.25]
            .into_iter()
            .enumerate()
        {
            b.push(CollisionRecord {
                t,
                i: u32::MAX - k as u32,
                j: k as u32,
                g: t,
                eps: 1.0,
            });
        }
        let mut buf = Vec::new();
        b.encode(&mut buf);
        let back = CollisionBatch::decode(&buf).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.t), bits(&b.t));
        assert_eq!(bits(&back.g), bits(&b.g));
        assert_eq!((back.i, back.j), (b.i, b.j));
    }

    #[test]
    fn compact_batches_hold_ids_and_time_corrections() {
        let mut b = CollisionBatch::default();
        b.clear(7);
        for k in 0..4u32 {
            b.push_compact(1.0 + k as f64, k, k + 1, if k == 2 { u64::MAX } else { 0 });
        }
        let mut buf = Vec::new();
        b.encode(&mut buf);
        assert_eq!(buf.len(), 40 + 4 * 16);
        let head = CollisionBatch::peek(&buf).unwrap();
        assert_eq!(
            (head.columns, head.count, head.span),
            (Columns::Compact, 4, Some((1.0, 4.0)))
        );
        let back = CollisionBatch::decode(&buf).unwrap();
        assert_eq!((back.i, back.j, back.t_corr), (b.i, b.j, b.t_corr));
        assert!(back.t.is_empty() && back.g.is_empty());
        assert_eq!(back.span, Some((1.0, 4.0)));
        // Compact and full batches do not mix in one set of columns.
        let mut full = CollisionBatch::default();
        full.push(CollisionRecord {
            t: 0.5,
            i: 0,
            j: 1,
            g: 1.0,
            eps: 1.0,
        });
        let mut fbuf = Vec::new();
        full.encode(&mut fbuf);
        let mut gathered = CollisionBatch::decode(&fbuf).unwrap();
        assert!(CollisionBatch::decode_append(&buf, &mut gathered).is_err());
        let mut kind = buf.clone();
        kind[16] = 5;
        assert!(CollisionBatch::peek(&kind).unwrap_err().contains("kind 5"));
    }

    #[test]
    fn layout_2_is_still_read() {
        // A layout-2 batch of two records: shuffled columns, t as bit differences, ε.
        let (t, i, j, g, e) = (
            [0.5f64, 0.75],
            [1u32, 2],
            [3u32, 4],
            [1.5f64, 2.5],
            [0.6f64, 1.0],
        );
        let mut v2 = Vec::new();
        v2.extend_from_slice(&2u32.to_le_bytes());
        v2.extend_from_slice(&2u32.to_le_bytes());
        v2.extend_from_slice(&10u64.to_le_bytes());
        let deltas = [t[0].to_bits(), t[1].to_bits() - t[0].to_bits()];
        put_planes(&mut v2, 2, |k| deltas[k].to_le_bytes());
        put_planes(&mut v2, 2, |k| i[k].to_le_bytes());
        put_planes(&mut v2, 2, |k| j[k].to_le_bytes());
        put_planes(&mut v2, 2, |k| g[k].to_le_bytes());
        put_planes(&mut v2, 2, |k| e[k].to_le_bytes());
        let b = CollisionBatch::decode(&v2).unwrap();
        assert!(b.resolved());
        assert_eq!(
            b.get(0),
            CollisionRecord {
                t: 0.5,
                i: 1,
                j: 3,
                g: 1.5,
                eps: 0.6
            }
        );
        assert_eq!(CollisionBatch::peek(&v2).unwrap().span, Some((0.5, 0.75)));
    }

    #[test]
    fn layout_1_is_still_read() {
        // A layout-1 batch of two records, written column after column, plain.
        let mut v1 = Vec::new();
        v1.extend_from_slice(&1u32.to_le_bytes());
        v1.extend_from_slice(&2u32.to_le_bytes());
        v1.extend_from_slice(&10u64.to_le_bytes());
        for t in [0.5f64, 0.75] {
            v1.extend_from_slice(&t.to_le_bytes());
        }
        for id in [1u32, 2, 3, 4] {
            v1.extend_from_slice(&id.to_le_bytes());
        }
        for x in [1.5f64, 2.5, 0.6, 1.0] {
            v1.extend_from_slice(&x.to_le_bytes());
        }
        let b = CollisionBatch::decode(&v1).unwrap();
        assert_eq!(b.first_index, 10);
        assert_eq!(
            b.get(1),
            CollisionRecord {
                t: 0.75,
                i: 2,
                j: 4,
                g: 2.5,
                eps: 1.0
            }
        );
        assert_eq!(CollisionBatch::peek(&v1).unwrap().span, Some((0.5, 0.75)));
    }
}
