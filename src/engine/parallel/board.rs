//! What the lanes of the parallel engine and its coordinator share: event keys and the
//! cells that publish them ([`KeyCell`]), each lane's post box (mail in: queue entries
//! another lane's edge event set for one of this lane's disks; collision records out),
//! and the tangent passes in force ([`SkipList`]). Uses nothing of the engine but its
//! collision records.

use std::sync::atomic::{fence, AtomicBool, AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard};

use crate::engine::view::CollisionEvent;

/// The order of events, as the serial engine's queue has it: by time, then by slot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    /// The event's time (never NaN).
    pub t: f64,
    /// Its queue slot (the disk's id, or a scheduled event's slot).
    pub slot: u32,
}

impl Key {
    /// Later than every event.
    pub const NEVER: Key = Key {
        t: f64::INFINITY,
        slot: u32::MAX,
    };

    /// Whether `self` comes before `other`.
    #[inline]
    pub fn before(self, other: Key) -> bool {
        self.t < other.t || (self.t == other.t && self.slot < other.slot)
    }

    /// How `self` compares with `other` in the order of events.
    #[inline]
    pub fn order(self, other: Key) -> std::cmp::Ordering {
        if self.before(other) {
            std::cmp::Ordering::Less
        } else if other.before(self) {
            std::cmp::Ordering::Greater
        } else {
            std::cmp::Ordering::Equal
        }
    }

    /// The later of the two.
    #[inline]
    pub fn max_key(self, other: Key) -> Key {
        if self.before(other) {
            other
        } else {
            self
        }
    }

    /// The earlier of the two.
    #[inline]
    pub fn min(self, other: Key) -> Key {
        if other.before(self) {
            other
        } else {
            self
        }
    }
}

/// A key one thread publishes and others read (a sequence lock: the writer makes the
/// sequence odd while it writes; a reader retries until it saw the same even sequence
/// before and after). One writer at a time.
#[derive(Debug)]
#[repr(align(64))]
pub struct KeyCell {
    seq: AtomicU64,
    t: AtomicU64,
    slot: AtomicU32,
}

impl KeyCell {
    /// A cell holding `key`.
    pub fn new(key: Key) -> Self {
        KeyCell {
            seq: AtomicU64::new(0),
            t: AtomicU64::new(key.t.to_bits()),
            slot: AtomicU32::new(key.slot),
        }
    }

    /// Publishes `key`.
    #[inline]
    pub fn store(&self, key: Key) {
        let s = self.seq.load(Ordering::Relaxed);
        self.seq.store(s + 1, Ordering::Relaxed);
        fence(Ordering::Release);
        self.t.store(key.t.to_bits(), Ordering::Relaxed);
        self.slot.store(key.slot, Ordering::Relaxed);
        self.seq.store(s + 2, Ordering::Release);
    }

    /// The key last published.
    #[inline]
    pub fn load(&self) -> Key {
        loop {
            let s1 = self.seq.load(Ordering::Acquire);
            if s1 & 1 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let t = f64::from_bits(self.t.load(Ordering::Relaxed));
            let slot = self.slot.load(Ordering::Relaxed);
            fence(Ordering::Acquire);
            if self.seq.load(Ordering::Relaxed) == s1 {
                return Key { t, slot };
            }
        }
    }
}

/// A queue entry set by another lane's edge event for one of this lane's disks: disk
/// `id`'s slot now holds time `t` (+∞: the disk left this lane's queue). `by` is the key
/// of the event that set it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mail {
    /// The event that set it.
    pub by: Key,
    /// The disk.
    pub id: u32,
    /// Its slot's new time.
    pub t: f64,
}

/// A collision record of a lane, with the key of the event that executed it.
pub type Record = (Key, CollisionEvent);

/// A lane's post box.
#[derive(Debug)]
pub struct PostBox {
    /// Mail not yet applied to the lane's queue.
    pub mail: Vec<Mail>,
    /// Collision records handed to the coordinator.
    pub records: Vec<Record>,
    /// Every record of this lane with a key before this one is in `records` (or was taken).
    pub flushed: Key,
}

/// What one lane shares.
#[derive(Debug)]
pub struct LaneBoard {
    /// A lower bound of the keys of the lane's events still to run, but for unapplied mail.
    pub clock: KeyCell,
    /// Mail in, records out.
    pub post: Mutex<PostBox>,
    /// The earliest event key the unapplied mail sets (never: none). Written only with
    /// the post box held, read without it ([`LaneBoard::horizon`]).
    pub mail_min: KeyCell,
    /// Set when mail is waiting.
    pub has_mail: AtomicBool,
    /// Set while the lane sleeps on `wake`.
    pub sleeping: AtomicBool,
    /// The key a sleeping lane waits for its neighbours' clocks to pass (never: it waits
    /// for something else).
    pub waits_for: KeyCell,
    /// The lane sleeps here (with its core's lock).
    pub wake: Condvar,
}

impl LaneBoard {
    fn new(clock: Key) -> Self {
        LaneBoard {
            clock: KeyCell::new(clock),
            post: Mutex::new(PostBox {
                mail: Vec::new(),
                records: Vec::new(),
                flushed: clock,
            }),
            mail_min: KeyCell::new(Key::NEVER),
            has_mail: AtomicBool::new(false),
            sleeping: AtomicBool::new(false),
            waits_for: KeyCell::new(Key::NEVER),
            wake: Condvar::new(),
        }
    }

    /// The post box (a poisoned lock is taken over: what it guards is plain data).
    pub fn post(&self) -> MutexGuard<'_, PostBox> {
        self.post.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Posts `mail` to this lane.
    pub fn send(&self, mail: Mail) {
        let mut post = self.post();
        if mail.t != f64::INFINITY {
            let m = Key {
                t: mail.t,
                slot: mail.id,
            };
            if m.before(self.mail_min.load()) {
                self.mail_min.store(m);
            }
        }
        post.mail.push(mail);
        self.has_mail.store(true, Ordering::Release);
    }

    /// The lane's clock with its unapplied mail: no event of the lane still to run comes
    /// before it.
    pub fn horizon(&self) -> Key {
        // The mail's bound first: the lane lowers its clock before it clears the bound
        // (`lane::Core::apply_mail`), so a cleared bound comes with the lowered clock.
        let mail = self.mail_min.load();
        self.clock.load().min(mail)
    }
}

/// A pair whose predicted contact turned out to be a tangent pass: not predicted again
/// until one of the two collides.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Skip {
    /// The disk whose plan held the pass.
    pub i: u32,
    /// Its collision count then.
    pub i_count: u32,
    /// The partner.
    pub j: u32,
    /// The partner's count then.
    pub j_count: u32,
}

/// The tangent passes of all lanes (almost always none): read on every pair test, so the
/// count is checked first, without the lock.
#[derive(Debug, Default)]
pub struct SkipList {
    count: AtomicUsize,
    list: Mutex<Vec<Skip>>,
}

impl SkipList {
    /// A list holding `skips`.
    pub fn new(skips: Vec<Skip>) -> Self {
        SkipList {
            count: AtomicUsize::new(skips.len()),
            list: Mutex::new(skips),
        }
    }

    fn list(&self) -> MutexGuard<'_, Vec<Skip>> {
        self.list.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Whether the pair (i, j) is a pass still in force, given the two disks' counts now.
    #[inline]
    pub fn holds(&self, i: u32, j: u32, counts: impl Fn(u32) -> u32) -> bool {
        self.count.load(Ordering::Acquire) != 0
            && self
                .list()
                .iter()
                .any(|s| s.i == i && s.j == j && counts(i) == s.i_count && counts(j) == s.j_count)
    }

    /// Adds a pass.
    pub fn push(&self, skip: Skip) {
        let mut list = self.list();
        list.push(skip);
        self.count.store(list.len(), Ordering::Release);
    }

    /// Takes a pass out (when the event that added it is undone).
    pub fn remove(&self, skip: Skip) {
        let mut list = self.list();
        if let Some(p) = list.iter().rposition(|&s| s == skip) {
            list.remove(p);
        }
        self.count.store(list.len(), Ordering::Release);
    }

    /// Replaces the passes by `skips`.
    pub fn replace(&self, skips: Vec<Skip>) {
        let mut list = self.list();
        *list = skips;
        self.count.store(list.len(), Ordering::Release);
    }

    /// All passes (the serial engine's list, when the grid is rebuilt).
    pub fn take(&self) -> Vec<Skip> {
        let mut list = self.list();
        self.count.store(0, Ordering::Release);
        std::mem::take(&mut *list)
    }
}

/// Everything the lanes share.
#[derive(Debug)]
pub struct Board {
    /// One per lane.
    pub lanes: Vec<LaneBoard>,
    /// No lane runs an event at or after this key (the next sample or stop).
    pub horizon: KeyCell,
    /// The key of the last event the coordinator handed on: no lane is rolled back before
    /// it, so what undoes earlier events can go.
    pub consumed: KeyCell,
    /// Set when the coordinator wants every lane to stop where it is.
    pub pause: AtomicBool,
    /// Set when the lanes are to end.
    pub quit: AtomicBool,
    /// Lanes stopped for a pause.
    pub paused: AtomicUsize,
    /// Tangent passes in force.
    pub skips: SkipList,
    /// The coordinator waits here for records.
    pub progress: Progress,
}

/// Where the coordinator waits for the lanes' records: a count of hand-overs, and a
/// condition variable notified only while the coordinator waits on it. (A notification
/// is a system call even when nobody waits; the lanes hand over some 10⁴ times a
/// second.) On a cache line of its own: the lanes read the board's flags at every
/// event, and this line is written at every hand-over.
#[derive(Debug, Default)]
#[repr(align(64))]
pub struct Progress {
    count: Mutex<u64>,
    cv: Condvar,
    /// Set, with `count` held, while the coordinator waits.
    waiting: AtomicBool,
}

impl Progress {
    fn count(&self) -> MutexGuard<'_, u64> {
        self.count.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Tells the coordinator that records (or a stop) may be waiting.
    pub fn notify(&self) {
        let mut n = self.count();
        *n += 1;
        // Read with the count held: the coordinator sets it, with the count held, only
        // after it saw no new hand-over, and clears it once woken.
        if self.waiting.load(Ordering::Relaxed) {
            self.cv.notify_all();
        }
    }

    /// The hand-overs so far.
    pub fn seen(&self) -> u64 {
        *self.count()
    }

    /// Waits for a hand-over past the first `seen`, at most `timeout` (a spurious
    /// wake-up may end it sooner).
    pub fn wait_past(&self, seen: u64, timeout: std::time::Duration) {
        let n = self.count();
        if *n == seen {
            self.waiting.store(true, Ordering::Relaxed);
            let _n = self
                .cv
                .wait_timeout(n, timeout)
                .unwrap_or_else(|e| e.into_inner())
                .0;
            self.waiting.store(false, Ordering::Relaxed);
        }
    }
}

impl Board {
    /// A board for lanes whose next events have the keys `clocks`.
    pub fn new(clocks: &[Key], skips: Vec<Skip>) -> Self {
        Board {
            lanes: clocks.iter().map(|&k| LaneBoard::new(k)).collect(),
            horizon: KeyCell::new(Key::NEVER),
            consumed: KeyCell::new(Key {
                t: f64::NEG_INFINITY,
                slot: 0,
            }),
            pause: AtomicBool::new(false),
            quit: AtomicBool::new(false),
            paused: AtomicUsize::new(0),
            skips: SkipList::new(skips),
            progress: Progress::default(),
        }
    }

    /// Tells the coordinator that records (or a stop) may be waiting.
    pub fn notify_progress(&self) {
        self.progress.notify();
    }

    /// Wakes lane `s` if it sleeps waiting for a clock that `clock` has passed.
    #[inline]
    pub fn wake_if_past(&self, s: usize, clock: Key) {
        let lane = &self.lanes[s];
        if lane.sleeping.load(Ordering::Acquire) && lane.waits_for.load().before(clock) {
            lane.wake.notify_all();
        }
    }

    /// Wakes lane `s` if it sleeps.
    pub fn wake(&self, s: usize) {
        if self.lanes[s].sleeping.load(Ordering::Acquire) {
            self.lanes[s].wake.notify_all();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_order_by_time_then_slot() {
        let a = Key { t: 1.0, slot: 5 };
        let b = Key { t: 1.0, slot: 6 };
        let c = Key { t: 2.0, slot: 0 };
        assert!(a.before(b) && b.before(c) && !b.before(a) && !a.before(a));
        assert_eq!(c.min(a), a);
        assert!(c.before(Key::NEVER));
    }

    #[test]
    fn a_key_cell_is_never_read_torn() {
        let cell = std::sync::Arc::new(KeyCell::new(Key { t: 0.0, slot: 0 }));
        let writer = {
            let cell = cell.clone();
            std::thread::spawn(move || {
                for k in 1..200_000u32 {
                    cell.store(Key {
                        t: k as f64,
                        slot: k,
                    });
                }
            })
        };
        for _ in 0..200_000 {
            let k = cell.load();
            assert_eq!(k.t, k.slot as f64);
        }
        writer.join().unwrap();
    }

    #[test]
    fn mail_lowers_the_lanes_horizon_until_applied() {
        let lane = LaneBoard::new(Key { t: 5.0, slot: 1 });
        lane.send(Mail {
            by: Key { t: 1.0, slot: 9 },
            id: 3,
            t: 2.0,
        });
        lane.send(Mail {
            by: Key { t: 1.0, slot: 9 },
            id: 4,
            t: f64::INFINITY,
        });
        assert_eq!(lane.horizon(), Key { t: 2.0, slot: 3 });
        assert!(lane.has_mail.load(Ordering::Acquire));
    }
}
