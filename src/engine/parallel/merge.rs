//! The coordinator's records not yet handed on: one stream per lane, each in key order
//! (a lane hands its records over in key order, each batch after the last), merged by
//! taking the earliest head. Uses only the board's record type.
//!
//! It replaced a binary heap over all pending records, whose sifts copied a record
//! (240 bytes) a dozen times on its way through: with P lanes a record is copied once in
//! (or not at all, when a lane's whole batch is taken over), moved up while it waits
//! behind records already taken, and read once out.

use crate::engine::parallel::board::{Key, Record};

/// One lane's records: `recs[head..]` are pending, in key order.
#[derive(Debug, Default)]
struct Stream {
    recs: Vec<Record>,
    head: usize,
}

/// The pending records of every lane.
#[derive(Debug, Default)]
pub struct Streams {
    lanes: Vec<Stream>,
}

impl Streams {
    /// Streams for `lanes` lanes, all empty.
    pub fn new(lanes: usize) -> Self {
        Streams {
            lanes: (0..lanes).map(|_| Stream::default()).collect(),
        }
    }

    /// Takes lane `s`'s new records out of `batch` (leaving it empty, with capacity for
    /// the next batch).
    pub fn take(&mut self, s: usize, batch: &mut Vec<Record>) {
        if batch.is_empty() {
            return;
        }
        let st = &mut self.lanes[s];
        let in_order = st.recs.last().is_none_or(|last| !batch[0].0.before(last.0));
        if st.head == st.recs.len() {
            // All taken: the batch becomes the stream, the old buffer the next batch's.
            st.recs.clear();
            st.head = 0;
            std::mem::swap(&mut st.recs, batch);
        } else {
            // The records already taken go first, or a stream that never runs empty
            // would keep every record of the run.
            st.recs.drain(..st.head);
            st.head = 0;
            st.recs.append(batch);
        }
        if !in_order {
            // Not expected (a lane's hand-overs follow one another), but the order is
            // what the log depends on: restore it rather than trust it.
            st.recs[st.head..].sort_by(|a, b| a.0.order(b.0));
        }
        debug_assert!(st.recs[st.head..]
            .windows(2)
            .all(|w| !w[1].0.before(w[0].0)));
    }

    /// The earliest pending record's key, and its lane.
    pub fn peek(&self) -> Option<(Key, usize)> {
        let mut best: Option<(Key, usize)> = None;
        for (s, st) in self.lanes.iter().enumerate() {
            if let Some(r) = st.recs.get(st.head) {
                if best.is_none_or(|(k, _)| r.0.before(k)) {
                    best = Some((r.0, s));
                }
            }
        }
        best
    }

    /// Takes the head of lane `s`'s stream.
    pub fn pop(&mut self, s: usize) -> Option<Record> {
        let st = &mut self.lanes[s];
        let r = *st.recs.get(st.head)?;
        st.head += 1;
        if st.head == st.recs.len() {
            st.recs.clear();
            st.head = 0;
        }
        Some(r)
    }

    /// Drops every record after `key`.
    pub fn drop_after(&mut self, key: Key) {
        for st in &mut self.lanes {
            let keep = st.head + st.recs[st.head..].partition_point(|r| !key.before(r.0));
            st.recs.truncate(keep);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::view::CollisionEvent;
    use crate::physics::collision::DiskState;
    use crate::physics::geometry::Vec2;

    fn rec(t: f64, slot: u32) -> Record {
        let state = DiskState {
            x: 0.0,
            y: 0.0,
            vx: 0.0,
            vy: 0.0,
            t: 0.0,
            count: 0,
        };
        (
            Key { t, slot },
            CollisionEvent {
                index: 0,
                t,
                i: slot,
                j: slot + 1,
                g: 1.0,
                eps: 1.0,
                loss: 0.0,
                normal: Vec2::ZERO,
                vi_before: Vec2::ZERO,
                vj_before: Vec2::ZERO,
                vi_after: Vec2::ZERO,
                vj_after: Vec2::ZERO,
                before: [state; 2],
            },
        )
    }

    fn drain(s: &mut Streams) -> Vec<(f64, u32)> {
        let mut out = Vec::new();
        while let Some((k, lane)) = s.peek() {
            let r = s.pop(lane).unwrap();
            assert_eq!(r.0, k);
            out.push((k.t, k.slot));
        }
        out
    }

    #[test]
    fn merges_the_lanes_in_key_order_with_ties_to_the_lower_slot() {
        let mut s = Streams::new(3);
        s.take(0, &mut vec![rec(1.0, 4), rec(3.0, 0)]);
        s.take(1, &mut vec![rec(1.0, 2), rec(2.0, 9)]);
        s.take(2, &mut vec![rec(0.5, 7)]);
        s.take(0, &mut vec![rec(3.5, 1)]);
        assert_eq!(
            drain(&mut s),
            [(0.5, 7), (1.0, 2), (1.0, 4), (2.0, 9), (3.0, 0), (3.5, 1)]
        );
    }

    #[test]
    fn a_batch_taken_half_way_through_a_stream_keeps_its_order() {
        let mut s = Streams::new(1);
        let mut batch = vec![rec(1.0, 0), rec(2.0, 0)];
        s.take(0, &mut batch);
        assert!(batch.is_empty());
        assert_eq!(s.pop(0).unwrap().0.t, 1.0);
        // Out of order (not expected of a lane): put in order all the same.
        s.take(0, &mut vec![rec(1.5, 0), rec(4.0, 0)]);
        assert_eq!(drain(&mut s), [(1.5, 0), (2.0, 0), (4.0, 0)]);
    }

    #[test]
    fn a_stream_that_never_runs_empty_keeps_only_what_is_pending() {
        let mut s = Streams::new(1);
        s.take(0, &mut vec![rec(0.0, 0)]);
        for k in 1..1000 {
            s.take(0, &mut vec![rec(k as f64, 0)]);
            assert_eq!(s.pop(0).unwrap().0.t, (k - 1) as f64);
            assert!(s.lanes[0].recs.len() <= 2, "{}", s.lanes[0].recs.len());
        }
    }

    #[test]
    fn drops_what_comes_after_a_key() {
        let mut s = Streams::new(2);
        s.take(0, &mut vec![rec(1.0, 0), rec(2.0, 0), rec(3.0, 0)]);
        s.take(1, &mut vec![rec(2.0, 1), rec(2.5, 1)]);
        assert_eq!(s.pop(0).unwrap().0.t, 1.0);
        s.drop_after(Key { t: 2.0, slot: 1 });
        assert_eq!(drain(&mut s), [(2.0, 0), (2.0, 1)]);
        assert!(s.peek().is_none());
    }
}
