//! The `/collisions` channel, encoded and decoded here and nowhere else (specified in
//! `docs/format.md` and `schemas/granlog.CollisionBatch.v2.json`).
//!
//! Layout 2 stores every column byte-shuffled (all first bytes of the column, then all
//! second bytes, …), and the collision times as differences of their bit patterns:
//! exponent and high bytes become runs zstd compresses to almost nothing, and no bit is
//! lost. Layout 1 (plain columns, format version 1) is still read.

use super::columns::{get_planes, plain, put_planes, Cursor};

/// Binary layout version written into every `/collisions` message.
pub const COLLISION_LAYOUT: u32 = 2;
const LAYOUT: u32 = COLLISION_LAYOUT;

/// One collision as recorded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionRecord {
    /// Simulated time.
    pub t: f64,
    /// First disk.
    pub i: u32,
    /// Second disk.
    pub j: u32,
    /// Impact speed.
    pub g: f64,
    /// Coefficient of restitution applied.
    pub eps: f64,
}

/// Columns of a `/collisions` batch.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CollisionBatch {
    /// Run index of the first record.
    pub first_index: u64,
    /// Times.
    pub t: Vec<f64>,
    /// First disks.
    pub i: Vec<u32>,
    /// Second disks.
    pub j: Vec<u32>,
    /// Impact speeds.
    pub g: Vec<f64>,
    /// Restitution coefficients.
    pub eps: Vec<f64>,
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
}

const COLLISION_HEADER: usize = 16;

impl CollisionBatch {
    /// An empty batch with room for `n` records.
    pub fn with_capacity(n: usize) -> Self {
        CollisionBatch {
            first_index: 0,
            t: Vec::with_capacity(n),
            i: Vec::with_capacity(n),
            j: Vec::with_capacity(n),
            g: Vec::with_capacity(n),
            eps: Vec::with_capacity(n),
        }
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Appends one record.
    #[inline]
    pub fn push(&mut self, r: CollisionRecord) {
        self.t.push(r.t);
        self.i.push(r.i);
        self.j.push(r.j);
        self.g.push(r.g);
        self.eps.push(r.eps);
    }

    /// Record `k` of the batch.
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
    }

    /// Empties the batch; the next record gets run index `first_index`.
    pub fn clear(&mut self, first_index: u64) {
        self.first_index = first_index;
        self.t.clear();
        self.i.clear();
        self.j.clear();
        self.g.clear();
        self.eps.clear();
    }

    /// Encodes into `out` (cleared first), per `schemas/granlog.CollisionBatch.v2.json`:
    /// the times as bit-pattern differences (the first one as is), every column
    /// byte-shuffled.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let n = self.len();
        out.clear();
        out.reserve(COLLISION_HEADER + n * 32);
        out.extend_from_slice(&LAYOUT.to_le_bytes());
        out.extend_from_slice(&(n as u32).to_le_bytes());
        out.extend_from_slice(&self.first_index.to_le_bytes());
        let bits = |k: usize| self.t[k].to_bits();
        put_planes(out, n, |k| {
            let prev = if k == 0 { 0 } else { bits(k - 1) };
            bits(k).wrapping_sub(prev).to_le_bytes()
        });
        put_planes(out, n, |k| self.i[k].to_le_bytes());
        put_planes(out, n, |k| self.j[k].to_le_bytes());
        put_planes(out, n, |k| self.g[k].to_le_bytes());
        put_planes(out, n, |k| self.eps[k].to_le_bytes());
    }

    /// Checks a message's header and length: (layout, first run index, record count).
    fn header(data: &[u8]) -> Result<(u32, u64, usize), String> {
        let mut r = Cursor::new(data);
        let version = r.u32()?;
        if version != 1 && version != 2 {
            return Err(format!(
                "collision batch layout version {version}, expected 1 or 2"
            ));
        }
        let n = r.u32()? as usize;
        let first_index = r.u64()?;
        let expected = COLLISION_HEADER + n * 32;
        if data.len() != expected {
            return Err(format!(
                "collision batch of {n} records is {} bytes, expected {expected}",
                data.len()
            ));
        }
        Ok((version, first_index, n))
    }

    /// Reads only what a summary needs, without decoding the other columns.
    pub fn peek(data: &[u8]) -> Result<BatchHeader, String> {
        let (version, first_index, count) = Self::header(data)?;
        let col = &data[COLLISION_HEADER..COLLISION_HEADER + 8 * count];
        // The first and last time only: layout 2's last is the running sum of every
        // difference, summed without keeping the others.
        let span = (count > 0).then(|| {
            if version == 1 {
                let mut values = plain(col).map(f64::from_le_bytes);
                let first = values.next().expect("count > 0");
                (first, values.last().unwrap_or(first))
            } else {
                let mut deltas = get_planes(col, count).map(u64::from_le_bytes);
                let first = deltas.next().expect("count > 0");
                let last = deltas.fold(first, u64::wrapping_add);
                (f64::from_bits(first), f64::from_bits(last))
            }
        });
        Ok(BatchHeader {
            first_index,
            count,
            span,
        })
    }

    /// Decodes a message (layout 1 or 2); `Err` says what is wrong, never panics.
    pub fn decode(data: &[u8]) -> Result<Self, String> {
        let mut batch = CollisionBatch::default();
        batch.first_index = Self::decode_append(data, &mut batch)?.0;
        Ok(batch)
    }

    /// Decodes a message onto the end of `out`'s columns (its `first_index` left as it
    /// is), for readers that gather many batches into one set of columns without a
    /// batch of their own in between; returns the message's first run index and count.
    pub fn decode_append(data: &[u8], out: &mut CollisionBatch) -> Result<(u64, usize), String> {
        let (version, first_index, n) = Self::header(data)?;
        let col = |k: usize, width: usize| {
            let at = COLLISION_HEADER + k;
            &data[at..at + width * n]
        };
        let (ct, ci, cj, cg, ce) = (
            col(0, 8),
            col(8 * n, 4),
            col(12 * n, 4),
            col(16 * n, 8),
            col(24 * n, 8),
        );
        if version == 1 {
            out.t.extend(plain(ct).map(f64::from_le_bytes));
            out.i.extend(plain(ci).map(u32::from_le_bytes));
            out.j.extend(plain(cj).map(u32::from_le_bytes));
            out.g.extend(plain(cg).map(f64::from_le_bytes));
            out.eps.extend(plain(ce).map(f64::from_le_bytes));
        } else {
            // t: the running sum of the stored bit-pattern differences.
            let mut bits = 0u64;
            out.t.extend(get_planes(ct, n).map(|d| {
                bits = bits.wrapping_add(u64::from_le_bytes(d));
                f64::from_bits(bits)
            }));
            out.i.extend(get_planes(ci, n).map(u32::from_le_bytes));
            out.j.extend(get_planes(cj, n).map(u32::from_le_bytes));
            out.g.extend(get_planes(cg, n).map(f64::from_le_bytes));
            out.eps.extend(get_planes(ce, n).map(f64::from_le_bytes));
        }
        Ok((first_index, n))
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
        assert_eq!(buf.len(), 16 + 5 * 32);
        assert_eq!(CollisionBatch::decode(&buf).unwrap(), b);
        assert_eq!(
            CollisionBatch::peek(&buf).unwrap(),
            BatchHeader {
                first_index: 42,
                count: 5,
                span: Some((0.0, 2.0))
            }
        );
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
