//! A calendar queue (Brown 1988, as Paul 2007 uses it for event-driven MD): the same
//! slots-and-times interface as [`crate::queue::EventQueue`], with entries filed in time
//! buckets of a ring instead of a tree.
//!
//! Setting a slot's time appends an entry (time, slot) to the bucket of that time and
//! records the time in the slot; nothing is removed. The bucket being drained is a small
//! binary heap ordered by (time, slot). An entry whose time is no longer its slot's is
//! stale and dropped when it comes up. Entries beyond one turn of the ring wait in an
//! overflow list, refiled at each turn. The bucket width is chosen from the spacing of
//! the pending entries and re-chosen when a turn shows that the event rate has moved
//! far from it (a cooling gas slows down), so that a bucket holds a few dozen entries.
//!
//! The order of events is exactly that of the tree: (time, then slot), whatever the
//! bucket width, because bucket indices are a monotone function of time.

/// Entries a bucket is meant to hold.
const PER_BUCKET: f64 = 32.0;

/// One filed event.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    t: f64,
    slot: u32,
}

impl Entry {
    /// Whether `self` runs before `other`: earlier time, then lower slot.
    #[inline(always)]
    fn before(&self, other: &Entry) -> bool {
        self.t < other.t || (self.t == other.t && self.slot < other.slot)
    }
}

/// Earliest-event queue over a fixed set of slots, as a calendar.
#[derive(Debug, Clone)]
pub struct CalendarQueue {
    /// Each slot's time (+∞: none); an entry is current if it matches.
    times: Vec<f64>,
    /// Binary min-heap of the entries of buckets up to `current`.
    near: Vec<Entry>,
    /// The ring; bucket `b` (absolute index) lives at `b & mask`.
    ring: Vec<Vec<Entry>>,
    mask: u64,
    /// Entries at or beyond `current + ring.len()`.
    far: Vec<Entry>,
    /// Time at which bucket 0 begins, and the bucket width (and its inverse).
    origin: f64,
    width: f64,
    inverse: f64,
    /// Absolute index of the bucket being drained.
    current: u64,
    /// Entries in the ring and in `far`.
    pending: usize,
    /// Entries drained in this turn of the ring, and whether the width must be chosen.
    drained: u64,
    retune: bool,
}

impl CalendarQueue {
    /// A queue of `slots` slots, all empty (time +∞).
    pub fn new(slots: usize) -> Self {
        assert!(slots >= 1 && slots < u32::MAX as usize);
        let buckets = ((8 * slots) as f64 / PER_BUCKET) as usize;
        let buckets = buckets.next_power_of_two().max(64);
        CalendarQueue {
            times: crate::memory::filled(slots, f64::INFINITY),
            near: Vec::new(),
            ring: vec![Vec::new(); buckets],
            mask: buckets as u64 - 1,
            far: Vec::new(),
            origin: 0.0,
            width: 1.0,
            inverse: 1.0,
            current: 0,
            pending: 0,
            drained: 0,
            retune: true,
        }
    }

    /// Number of slots.
    pub fn capacity(&self) -> usize {
        self.times.len()
    }

    /// The time stored in `slot`.
    #[inline]
    pub fn time(&self, slot: usize) -> f64 {
        self.times[slot]
    }

    /// Empties `slot`.
    #[inline]
    pub fn clear(&mut self, slot: usize) {
        self.times[slot] = f64::INFINITY;
    }

    /// Sets the time of `slot`'s next event (+∞: none).
    #[inline]
    pub fn set(&mut self, slot: usize, time: f64) {
        debug_assert!(!time.is_nan(), "NaN event time for slot {slot}");
        self.times[slot] = time;
        if time != f64::INFINITY {
            self.file(Entry {
                t: time,
                slot: slot as u32,
            });
        }
    }

    /// Absolute bucket index of time `t` (monotone in `t`; saturating).
    #[inline(always)]
    fn bucket(&self, t: f64) -> u64 {
        ((t - self.origin) * self.inverse).max(0.0) as u64
    }

    #[inline]
    fn file(&mut self, e: Entry) {
        let b = self.bucket(e.t);
        if b <= self.current {
            self.push_near(e);
        } else if b - self.current <= self.mask {
            self.ring[(b & self.mask) as usize].push(e);
            self.pending += 1;
        } else {
            self.far.push(e);
            self.pending += 1;
        }
    }

    #[inline]
    fn push_near(&mut self, e: Entry) {
        let h = &mut self.near;
        let mut k = h.len();
        h.push(e);
        while k > 0 {
            let parent = (k - 1) / 2;
            if !e.before(&h[parent]) {
                break;
            }
            h[k] = h[parent];
            k = parent;
        }
        h[k] = e;
    }

    #[inline]
    fn pop_near(&mut self) {
        let h = &mut self.near;
        let Some(last) = h.pop() else { return };
        let n = h.len();
        if n == 0 {
            return;
        }
        let mut k = 0;
        loop {
            let left = 2 * k + 1;
            if left >= n {
                break;
            }
            let right = left + 1;
            let child = if right < n && h[right].before(&h[left]) {
                right
            } else {
                left
            };
            if !h[child].before(&last) {
                break;
            }
            h[k] = h[child];
            k = child;
        }
        h[k] = last;
    }

    /// The earliest event: its slot and time (time +∞ when the queue is empty); of equal
    /// times, the lowest slot. Drops stale entries and moves on through the ring as it
    /// goes, hence `&mut`.
    #[inline]
    pub fn peek(&mut self) -> (usize, f64) {
        loop {
            if let Some(&top) = self.near.first() {
                if self.times[top.slot as usize] == top.t {
                    return (top.slot as usize, top.t);
                }
                self.pop_near();
                continue;
            }
            if self.pending == 0 {
                return (0, f64::INFINITY);
            }
            if self.retune {
                self.rebuild();
                continue;
            }
            self.advance();
        }
    }

    /// Moves to the next bucket and heaps its entries; at each turn of the ring, refiles
    /// the overflow and checks the width.
    #[cold]
    #[inline(never)]
    fn advance(&mut self) {
        if self.pending == self.far.len() {
            // Nothing in the ring: jump to the turn holding the earliest overflow entry.
            let first = self.far.iter().map(|e| self.bucket(e.t)).min().unwrap_or(0);
            let turn = self.mask + 1;
            self.current = self.current.max((first / turn * turn).saturating_sub(1));
        }
        self.current += 1;
        if self.current & self.mask == 0 {
            let turn = (self.mask + 1) as f64;
            let rate = self.drained as f64 / turn;
            self.drained = 0;
            if !(PER_BUCKET / 4.0..=PER_BUCKET * 4.0).contains(&rate) {
                self.retune = true;
                return;
            }
            let far = std::mem::take(&mut self.far);
            self.pending -= far.len();
            for e in far {
                self.file(e);
            }
        }
        let b = (self.current & self.mask) as usize;
        let mut entries = std::mem::take(&mut self.ring[b]);
        self.pending -= entries.len();
        self.drained += entries.len() as u64;
        for &e in &entries {
            self.push_near(e);
        }
        entries.clear();
        self.ring[b] = entries;
    }

    /// Refiles every entry with a bucket width chosen from their spacing: the earliest
    /// current entries, `PER_BUCKET` to a bucket.
    #[cold]
    fn rebuild(&mut self) {
        let mut all = std::mem::take(&mut self.near);
        all.append(&mut self.far);
        for bucket in &mut self.ring {
            all.append(bucket);
        }
        let times = &self.times;
        all.retain(|e| times[e.slot as usize] == e.t);
        self.pending = 0;
        self.drained = 0;
        self.retune = false;
        if all.is_empty() {
            return;
        }
        let start = all.iter().map(|e| e.t).fold(f64::INFINITY, f64::min);
        let sample = all.len().min(4096);
        let mut ts: Vec<f64> = all.iter().map(|e| e.t).collect();
        let (_, &mut nth, _) = ts.select_nth_unstable_by(sample - 1, f64::total_cmp);
        let spacing = (nth - start) / sample as f64;
        let width = spacing * PER_BUCKET;
        self.width = if width.is_finite() && width > 0.0 {
            width
        } else {
            1.0
        };
        self.inverse = 1.0 / self.width;
        self.origin = start;
        self.current = 0;
        for e in all {
            self.file(e);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A dense crowd and one event far beyond a turn of the ring (the stop time): the
    /// crowd drains in order, then the queue jumps to the far one.
    #[test]
    fn far_events_come_in_order() {
        let mut q = CalendarQueue::new(1001);
        let mut rng = Rng::from_seed(6);
        q.set(1000, 1e12);
        q.set(999, 5e11);
        for s in 0..999 {
            q.set(s, rng.uniform());
        }
        let mut last = 0.0;
        let mut popped = 0;
        loop {
            let (slot, t) = q.peek();
            if t == f64::INFINITY {
                break;
            }
            assert!(t >= last);
            last = t;
            popped += 1;
            // Crowd slots come back later, for a while.
            let again = slot < 999 && popped < 3 * 999;
            q.set(
                slot,
                if again {
                    t + rng.uniform()
                } else {
                    f64::INFINITY
                },
            );
        }
        assert_eq!(last, 1e12);
        // 2997 rescheduling pops, then each crowd slot once more, then the two far ones.
        assert_eq!(popped, 3 * 999 + 999 + 2 - 1);
    }

    /// Against a plain array scanned for its minimum, on a mix like the engine's: pops
    /// that reschedule later, partners moved earlier or later, cancellations, exact ties,
    /// and a rate that falls a thousandfold (a cooling gas).
    #[test]
    fn matches_a_linear_scan() {
        let mut rng = Rng::from_seed(5);
        for slots in [1usize, 7, 100, 2000] {
            let mut q = CalendarQueue::new(slots);
            let mut r = vec![f64::INFINITY; slots];
            let peek_ref = |r: &[f64]| {
                let mut best = (0, f64::INFINITY);
                for (s, &t) in r.iter().enumerate() {
                    if t < best.1 {
                        best = (s, t);
                    }
                }
                best
            };
            let mut now = 0.0;
            let mut scale = 1.0;
            for s in 0..slots {
                let t = rng.uniform() * scale;
                q.set(s, t);
                r[s] = t;
            }
            for step in 0..40_000 {
                if step % 10_000 == 9_999 {
                    scale *= 10.0;
                }
                let (slot, t) = q.peek();
                assert_eq!((slot, t), peek_ref(&r), "slots {slots}, step {step}");
                if t.is_infinite() {
                    break;
                }
                now = t;
                let later = |rng: &mut Rng| {
                    if rng.uniform() < 0.05 {
                        now
                    } else {
                        now + rng.uniform() * scale
                    }
                };
                let t_new = if rng.uniform() < 0.01 {
                    f64::INFINITY
                } else {
                    later(&mut rng)
                };
                q.set(slot, t_new);
                r[slot] = t_new;
                if rng.uniform() < 0.5 {
                    let other = (rng.uniform() * slots as f64) as usize % slots;
                    let t = later(&mut rng);
                    q.set(other, t);
                    r[other] = t;
                }
                if rng.uniform() < 0.01 {
                    let other = (rng.uniform() * slots as f64) as usize % slots;
                    q.clear(other);
                    r[other] = f64::INFINITY;
                }
            }
        }
    }
}
