//! The event queue: one slot per disk plus a few for scheduled events, each holding the
//! time of that slot's next event, ordered by (time, slot). It knows nothing of physics.
//!
//! [`EventQueue`] is an 8-ary tournament tree laid out by cache lines: the leaves are
//! the slots' times, eight to a 64-byte line; each level above holds, per line of the
//! level below, its winner (earliest time, then lowest slot), eight to a group; the last
//! group's winner is the root, kept apart, so the earliest event is read in O(1).
//! Changing a slot's time replays one line per level and stops as soon as a winner is
//! unchanged (usually at once when a slot that was not winning is rescheduled). For
//! N = 10⁵ that is 6 levels and about 10 bytes per slot, against 17 levels and 32 bytes
//! per slot for the binary tournament tree [`BinaryTournament`] (as DynamO's CBT) it
//! replaced: `granlog bench` measures the two side by side. "Invalidating" a slot is
//! setting its time to +∞.

/// The operations the engine needs of a queue (so the benchmark can compare them).
pub trait Queue {
    /// A queue of `slots` slots, all empty (time +∞).
    fn with_slots(slots: usize) -> Self;
    /// Sets the time of `slot`'s next event (+∞: none).
    fn set(&mut self, slot: usize, time: f64);
    /// The earliest event: its slot and time (time +∞ when the queue is empty).
    fn peek(&self) -> (usize, f64);
}

const LANES: usize = 8;

/// One cache line of the slots' times.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Line([f64; LANES]);

/// Eight subtrees' winners: their times and slots (a pair of cache lines).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(128))]
struct Group {
    t: [f64; LANES],
    slot: [u32; LANES],
}

/// The earliest of eight times and its lane; of equal times, the first lane (which holds
/// the lower slots).
///
/// A tree of pairwise minima written as selections, so that the compiler can use
/// conditional moves: which lane wins is data a branch predictor cannot guess. At every
/// step the left operand holds the lower lanes, so a tie keeps it.
#[inline(always)]
fn winner(t: &[f64; LANES]) -> (f64, usize) {
    #[inline(always)]
    fn min2(a: (f64, usize), b: (f64, usize)) -> (f64, usize) {
        // Written as "b strictly earlier" (not as "a no later"): in this form the
        // compiler emits minsd and a conditional move; the other form compiled to
        // branches and cost a fifth of the engine's speed at N = 1e5.
        let right = b.0 < a.0;
        (if right { b.0 } else { a.0 }, if right { b.1 } else { a.1 })
    }
    let a = min2((t[0], 0), (t[1], 1));
    let b = min2((t[2], 2), (t[3], 3));
    let c = min2((t[4], 4), (t[5], 5));
    let d = min2((t[6], 6), (t[7], 7));
    min2(min2(a, b), min2(c, d))
}

/// Earliest-event queue over a fixed set of slots: the 8-ary tree described above.
#[derive(Debug, Clone)]
pub struct EventQueue {
    /// The slots' times, eight per line.
    leaves: Vec<Line>,
    /// `groups[0][k]` holds the winners of leaf lines 8k..8k+7; `groups[l + 1][k]` those
    /// of groups 8k..8k+7 of level l. The last level is a single group.
    groups: Vec<Vec<Group>>,
    /// The overall winner (time, slot).
    root: (f64, u32),
    slots: usize,
}

impl EventQueue {
    /// A queue of `slots` slots, all empty (time +∞).
    pub fn new(slots: usize) -> Self {
        assert!(slots >= 1 && slots < u32::MAX as usize);
        let lines = slots.div_ceil(LANES);
        let leaves = crate::engine::memory::filled(lines, Line([f64::INFINITY; LANES]));
        let mut groups = Vec::new();
        // Level 0's lane k of group g stands for leaf line 8g + k, whose first slot wins
        // an all-empty line.
        let mut nodes = lines;
        let first_slot_of = |node: usize, level: usize| node * LANES.pow(level as u32 + 1);
        let mut level = 0;
        while nodes > 1 {
            let count = nodes.div_ceil(LANES);
            let level_groups = crate::engine::memory::collected(
                count,
                (0..count).map(|g| Group {
                    t: [f64::INFINITY; LANES],
                    slot: std::array::from_fn(|k| {
                        let node = g * LANES + k;
                        first_slot_of(node, level).min(u32::MAX as usize) as u32
                    }),
                }),
            );
            groups.push(level_groups);
            nodes = count;
            level += 1;
        }
        EventQueue {
            leaves,
            groups,
            root: (f64::INFINITY, 0),
            slots,
        }
    }

    /// Number of slots.
    pub fn capacity(&self) -> usize {
        self.slots
    }

    /// Sets the time of `slot`'s next event (+∞: none).
    #[inline]
    pub fn set(&mut self, slot: usize, time: f64) {
        debug_assert!(!time.is_nan(), "NaN event time for slot {slot}");
        debug_assert!(slot < self.slots);
        let mut node = slot / LANES;
        let line = &mut self.leaves[node];
        line.0[slot % LANES] = time;
        let (t, lane) = winner(&line.0);
        let mut best = (t, (node * LANES + lane) as u32);
        for level in &mut self.groups {
            let g = &mut level[node / LANES];
            let k = node % LANES;
            if g.t[k] == best.0 && g.slot[k] == best.1 {
                return;
            }
            g.t[k] = best.0;
            g.slot[k] = best.1;
            let (t, lane) = winner(&g.t);
            best = (t, g.slot[lane]);
            node /= LANES;
        }
        self.root = best;
    }

    /// Empties `slot`.
    #[inline]
    pub fn clear(&mut self, slot: usize) {
        self.set(slot, f64::INFINITY);
    }

    /// The time stored in `slot`.
    #[inline]
    pub fn time(&self, slot: usize) -> f64 {
        self.leaves[slot / LANES].0[slot % LANES]
    }

    /// The earliest event: its slot and time (time +∞ when the queue is empty); of equal
    /// times, the lowest slot.
    #[inline]
    pub fn peek(&self) -> (usize, f64) {
        (self.root.1 as usize, self.root.0)
    }

    /// A guess at the slot of the event that comes after the earliest: the earliest of
    /// the root's other subtrees (a hint for prefetching: the next event may also lie in
    /// the earliest's own subtree, or be the earliest's own, rescheduled).
    #[inline]
    pub fn runner_up(&self) -> usize {
        let Some(top) = self.groups.last().and_then(|level| level.first()) else {
            return self.root.1 as usize;
        };
        let mut best = (f64::INFINITY, self.root.1);
        for k in 0..LANES {
            if top.slot[k] != self.root.1 && top.t[k] < best.0 {
                best = (top.t[k], top.slot[k]);
            }
        }
        best.1 as usize
    }

    /// Asks the CPU to bring in the lines a [`set`](Self::set) of `slot` will read first
    /// (its leaf line and the group above it): a hint, for when the set is known to come.
    #[inline]
    pub fn prefetch(&self, slot: usize) {
        let node = slot / LANES;
        if let Some(line) = self.leaves.get(node) {
            crate::engine::memory::prefetch(line);
        }
        if let Some(g) = self
            .groups
            .first()
            .and_then(|level| level.get(node / LANES))
        {
            crate::engine::memory::prefetch(g);
        }
    }
}

impl Queue for EventQueue {
    fn with_slots(slots: usize) -> Self {
        Self::new(slots)
    }
    fn set(&mut self, slot: usize, time: f64) {
        EventQueue::set(self, slot, time)
    }
    fn peek(&self) -> (usize, f64) {
        EventQueue::peek(self)
    }
}

impl Queue for BinaryTournament {
    fn with_slots(slots: usize) -> Self {
        Self::new(slots)
    }
    fn set(&mut self, slot: usize, time: f64) {
        BinaryTournament::set(self, slot, time)
    }
    fn peek(&self) -> (usize, f64) {
        BinaryTournament::peek(self)
    }
}

/// The binary tournament tree, kept as the baseline the benchmark measures
/// [`EventQueue`] against.
#[derive(Debug, Clone)]
pub struct BinaryTournament {
    /// Node k's winner as (time, slot); the root is node 1, the leaf of slot s is node
    /// `leaves + s`, the children of node k are 2k and 2k + 1. A match only reads the
    /// sibling, which shares the parent's cache line.
    tree: Vec<(f64, u32)>,
    leaves: usize,
}

impl BinaryTournament {
    /// A queue of `slots` slots, all empty (time +∞).
    pub fn new(slots: usize) -> Self {
        assert!(slots >= 1 && slots < u32::MAX as usize);
        let leaves = slots.next_power_of_two().max(2);
        let mut tree = vec![(f64::INFINITY, 0); 2 * leaves];
        for s in 0..leaves {
            tree[leaves + s].1 = s as u32;
        }
        for k in (1..leaves).rev() {
            tree[k] = Self::play(tree[2 * k], tree[2 * k + 1]);
        }
        BinaryTournament { tree, leaves }
    }

    /// Number of slots usable (may exceed the number asked for, up to a power of two).
    pub fn capacity(&self) -> usize {
        self.leaves
    }

    /// The winner of a match: earlier time, then lower slot.
    #[inline]
    fn play(a: (f64, u32), b: (f64, u32)) -> (f64, u32) {
        if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) {
            b
        } else {
            a
        }
    }

    /// Sets the time of `slot`'s next event (+∞: none).
    #[inline]
    pub fn set(&mut self, slot: usize, time: f64) {
        debug_assert!(!time.is_nan(), "NaN event time for slot {slot}");
        let mut k = slot + self.leaves;
        self.tree[k].0 = time;
        while k > 1 {
            let w = Self::play(self.tree[k & !1], self.tree[k | 1]);
            k /= 2;
            self.tree[k] = w;
        }
    }

    /// Empties `slot`.
    #[inline]
    pub fn clear(&mut self, slot: usize) {
        self.set(slot, f64::INFINITY);
    }

    /// The time stored in `slot`.
    #[inline]
    pub fn time(&self, slot: usize) -> f64 {
        self.tree[slot + self.leaves].0
    }

    /// The earliest event: its slot and time (time +∞ when the queue is empty).
    #[inline]
    pub fn peek(&self) -> (usize, f64) {
        let (t, s) = self.tree[1];
        (s as usize, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The trivially correct reference: scan every slot.
    struct Reference {
        times: Vec<f64>,
    }

    impl Reference {
        fn peek(&self) -> (usize, f64) {
            let mut best = (0, self.times[0]);
            for (s, &t) in self.times.iter().enumerate() {
                if t < best.1 {
                    best = (s, t);
                }
            }
            best
        }
    }

    #[test]
    fn matches_the_reference_on_random_push_pop_invalidate() {
        check_against_reference::<EventQueue>();
        check_against_reference::<BinaryTournament>();
    }

    fn check_against_reference<Q: Queue>() {
        for (slots, seed) in [
            (1, 1),
            (2, 2),
            (3, 3),
            (8, 6),
            (9, 7),
            (17, 4),
            (64, 8),
            (65, 9),
            (1000, 5),
        ] {
            let mut rng = Rng::from_seed(seed);
            let mut q = Q::with_slots(slots);
            let mut r = Reference {
                times: vec![f64::INFINITY; slots],
            };
            let mut now = 0.0;
            for step in 0..20_000 {
                let s = (rng.next_u64() % slots as u64) as usize;
                match rng.next_u64() % 4 {
                    // push / reschedule: some time in the future, sometimes a tie
                    0 | 1 => {
                        let t = if step % 7 == 0 {
                            now
                        } else {
                            now + rng.uniform()
                        };
                        q.set(s, t);
                        r.times[s] = t;
                    }
                    // invalidate
                    2 => {
                        q.set(s, f64::INFINITY);
                        r.times[s] = f64::INFINITY;
                    }
                    // pop: run the earliest and reschedule or drop it
                    _ => {
                        let (slot, t) = q.peek();
                        assert_eq!((slot, t), r.peek());
                        if t.is_finite() {
                            now = t;
                            q.set(slot, f64::INFINITY);
                            r.times[slot] = f64::INFINITY;
                        }
                    }
                }
                assert_eq!(q.peek(), r.peek(), "slots {slots}, step {step}");
            }
        }
    }

    /// The runner-up is the earliest slot outside the winner's subtree under the root.
    #[test]
    fn the_runner_up_is_the_earliest_of_the_other_root_subtrees() {
        for slots in [9, 100, 1000, 5000] {
            let mut rng = Rng::from_seed(slots as u64);
            let mut q = EventQueue::new(slots);
            let times: Vec<f64> = (0..slots).map(|_| rng.uniform()).collect();
            for (s, &t) in times.iter().enumerate() {
                q.set(s, t);
            }
            let span = LANES.pow(q.groups.len() as u32); // slots under one root lane
            let (w, _) = q.peek();
            let r = q.runner_up();
            let best_other = (0..slots)
                .filter(|&s| s / span != w / span)
                .min_by(|&a, &b| times[a].total_cmp(&times[b]))
                .unwrap();
            assert_eq!(r, best_other, "slots {slots}");
        }
    }

    #[test]
    fn ties_go_to_the_lower_slot() {
        let mut q = EventQueue::new(100);
        for s in [77, 12, 64, 99] {
            q.set(s, 1.0);
        }
        assert_eq!(q.peek(), (12, 1.0));
        q.clear(12);
        assert_eq!(q.peek(), (64, 1.0));
        assert_eq!(q.time(77), 1.0);
        let mut q = BinaryTournament::new(8);
        q.set(5, 1.0);
        q.set(3, 1.0);
        q.set(6, 1.0);
        assert_eq!(q.peek(), (3, 1.0));
        q.clear(3);
        assert_eq!(q.peek(), (5, 1.0));
    }
}
