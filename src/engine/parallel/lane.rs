//! One lane of the parallel engine: a thread that runs the events of the disks filed in
//! one strip, inner events on its own and edge events when no neighbour can still have an
//! earlier one (the rule of `crate::engine::parallel`). Keeps what undoes each event it
//! runs, so that the coordinator can take the lanes back to any event it handed on.
//!
//! A lane runs its events through the serial engine's own code (an [`Engine`] whose
//! arrays alias the coordinator's), with the hooks of [`Part`].

use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use crate::engine::disk::{Disk, Prediction};
use crate::engine::parallel::board::{Board, Key, LaneBoard, Record, Skip};
use crate::engine::parallel::part::Part;
use crate::engine::parallel::strips::{EDGE, REACH};
use crate::engine::{Counters, Engine, PARTNER_REACH};
use crate::physics::collision::DiskState;

/// Records a lane makes between two hand-overs to the coordinator (it also hands over
/// whenever it begins to wait).
const BATCH: u32 = 256;

/// Records waiting in a lane's post box from which a hand-over wakes the coordinator
/// (one that comes as the lane begins to wait, pauses or ends wakes it whatever their
/// number).
const WAKE_AT: usize = 2048;

/// Undo entries past which a lane waits for the coordinator to catch up (it has not
/// taken the lane's records, so they cannot be let go).
const MAX_UNDO: usize = 1 << 16;

/// A disk as it was before an event changed it. (Its record is kept as its two parts:
/// the whole [`Disk`] is aligned to a cache line, which would make every undo entry
/// twice the size.)
#[derive(Debug, Clone, Copy)]
struct Saved {
    state: DiskState,
    next: Prediction,
    /// Its entry in this lane's queue.
    slot: f64,
    coords: (i32, i32),
    id: u32,
    step: u8,
}

/// What one event added to a lane's counters and scan counts (each a few at most).
#[derive(Debug, Clone, Copy)]
struct Added {
    collisions: u32,
    events: u32,
    crossings: u32,
    invalidated: u32,
    scanned: (u32, u32),
}

impl Added {
    /// `now` less `before`.
    fn between(before: (Counters, (u64, u64)), now: (Counters, (u64, u64))) -> Self {
        let d = |a: u64, b: u64| u32::try_from(b - a).expect("an event adds a few counts");
        let ((c0, s0), (c1, s1)) = (before, now);
        Added {
            collisions: d(c0.collisions, c1.collisions),
            events: d(c0.events, c1.events),
            crossings: d(c0.crossings, c1.crossings),
            invalidated: d(c0.invalidated, c1.invalidated),
            scanned: (d(s0.0, s1.0), d(s0.1, s1.1)),
        }
    }
}

/// What undoes one step of a lane.
// Kept by value in the lane's log, one per event: boxing the large variant would
// allocate on every event.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
enum Undo {
    /// An event this lane ran.
    Event {
        key: Key,
        /// The latest key of this and every earlier event in the log: a backward search
        /// for the events after some key stops at the first entry whose `upto` is not.
        upto: Key,
        saved: [Option<Saved>; 2],
        /// What the event added to the lane's counters and scan counts.
        added: Added,
        skip: Option<Skip>,
    },
    /// Mail this lane applied: disk `id`'s entry before it.
    Mail { key: Key, id: u32, old: f64 },
}

impl Undo {
    fn key(&self) -> Key {
        match *self {
            Undo::Event { key, .. } | Undo::Mail { key, .. } => key,
        }
    }
}

/// Edge events a lane holds out of its queue at most.
const MAX_HELD: usize = 32;

/// A lane's state, held by its thread while it runs.
#[derive(Debug)]
pub struct Core {
    /// The lane's engine: its own queue and counters, the shared arrays.
    pub(super) eng: Engine,
    undo: VecDeque<Undo>,
    /// Edge events the lane waits to run, taken out of its queue meanwhile, so that it
    /// can run the inner events that come after them far from their disks.
    held: Vec<Key>,
    /// Keys of edge events known to meet nothing the lane ran after them: held when no
    /// event after them had run, and every event after them run since was run past them
    /// while they were held (checked far from them). Their late check is skipped
    /// ([`Core::late`]).
    clean: Vec<Key>,
    /// The latest key run (since the last settle or partition): an event before it is
    /// *late* (set up by mail after the lane ran past its time).
    done: Key,
    /// Records not yet handed to the coordinator, in key order.
    records: VecDeque<Record>,
    /// Records made since the last hand-over.
    since_flush: u32,
    /// Events run since the undo log was last trimmed.
    since_trim: u32,
    /// Events run since the lane last published its clock.
    since_publish: u32,
    /// What the lane did, for the measurements of docs/performance.md.
    pub(super) stats: LaneStats,
}

/// What a lane did: its events, and how often and how long it waited.
#[derive(Debug, Clone, Copy, Default)]
pub struct LaneStats {
    /// Inner events run.
    pub inner: u64,
    /// Edge events run.
    pub edge: u64,
    /// Edge events that had to wait for a neighbour.
    pub edge_waits: u64,
    /// Naps (waits past the spin).
    pub naps: u64,
    /// Time spent waiting, in seconds.
    pub waited: f64,
    /// Late events that met an event the lane had run after them (which it undid).
    pub late_undone: u64,
    /// Naps because the undo log was full (the coordinator had not caught up).
    pub full: u64,
    /// Naps at the horizon or with nothing to run.
    pub idle: u64,
    /// Inner events run while an earlier edge event of the lane waited.
    pub past_held: u64,
    /// Late events whose check was skipped: their key was clean.
    pub clean_skips: u64,
    /// Late events checked against the undo log.
    pub late_checks: u64,
    /// The undo log's length summed over the events run (over `inner + edge`: its mean).
    pub undo_len_sum: u64,
}

/// One lane.
#[derive(Debug)]
pub struct Lane {
    /// Its state.
    pub(super) core: Mutex<Core>,
}

impl Lane {
    /// A lane running `eng`'s queue.
    pub fn new(eng: Engine) -> Self {
        Lane {
            core: Mutex::new(Core {
                eng,
                undo: VecDeque::new(),
                held: Vec::new(),
                clean: Vec::new(),
                done: Key {
                    t: f64::NEG_INFINITY,
                    slot: 0,
                },
                records: VecDeque::new(),
                since_flush: 0,
                since_trim: 0,
                since_publish: 0,
                stats: LaneStats::default(),
            }),
        }
    }

    /// Its state (a poisoned lock is taken over: a lane that panicked has stopped the run).
    pub fn core(&self) -> MutexGuard<'_, Core> {
        self.core.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Core {
    fn part(&self) -> &Part {
        self.eng
            .part
            .as_deref()
            .expect("a lane's engine has its part")
    }

    /// The key of the lane's next event.
    pub(super) fn next_key(&self) -> Key {
        self.held.iter().fold(self.queued_key(), |a, &b| a.min(b))
    }

    /// The key of the earliest event in the lane's queue (the held ones aside).
    fn queued_key(&self) -> Key {
        let (slot, t) = self.eng.queue.peek();
        if t == f64::INFINITY {
            Key::NEVER
        } else {
            Key {
                t,
                slot: slot as u32,
            }
        }
    }

    /// Takes the edge event `key` out of the queue while it waits.
    fn hold(&mut self, key: Key) {
        if !self.held.contains(&key) {
            self.eng.queue.set(key.slot as usize, f64::INFINITY);
            self.held.push(key);
            if !key.before(self.done) && !self.clean.contains(&key) {
                self.clean.push(key);
            }
        }
    }

    /// Puts the held event of disk `slot` back in the queue, if there is one; returns its
    /// time.
    fn unhold(&mut self, slot: u32) -> Option<f64> {
        let k = self.held.iter().position(|h| h.slot == slot)?;
        let key = self.held.swap_remove(k);
        self.eng.queue.set(slot as usize, key.t);
        Some(key.t)
    }

    /// Puts every held event back in the queue: before any event that is not run past
    /// them (it may set a held disk's entry, which its held key would then overwrite when
    /// put back), a rollback or a new partition.
    pub(super) fn release_held(&mut self) {
        for key in std::mem::take(&mut self.held) {
            self.eng.queue.set(key.slot as usize, key.t);
        }
    }

    /// The lane's next queued event, if it is an inner event before `horizon` whose disk
    /// is filed more than 2·REACH cells (along some axis) from every held event's: it
    /// touches nothing they touch, so it may run before them (what they set up later is
    /// checked as late events). A queued edge event on the way is held too (it comes
    /// after a held one, which waits, so it would wait as well).
    fn runnable_past_held(&mut self, horizon: Key) -> Option<Key> {
        loop {
            let key = self.queued_key();
            if key == Key::NEVER || !key.before(horizon) || self.undo.len() >= MAX_UNDO {
                return None;
            }
            let c = &self.eng.cells;
            let (x, y) = c.coords(key.slot);
            let depth = self.part().strips.depth(c.wrap(x));
            if depth < EDGE {
                if self.held.len() >= MAX_HELD {
                    return None;
                }
                self.hold(key);
                continue;
            }
            // Held disks are in edge columns: a disk deeper than EDGE + 2·REACH is far
            // from all of them.
            let far = depth > EDGE + 2 * REACH
                || self.held.iter().all(|h| {
                    let (hx, hy) = c.coords(h.slot);
                    c.apart(hx, x) > 2 * REACH || c.apart(hy, y) > 2 * REACH
                });
            return far.then_some(key);
        }
    }

    /// Applies the lane's mail to its queue, first lowering its published clock and the
    /// coordinator's bound to the earliest event it brings.
    fn apply_mail(&mut self, lb: &LaneBoard) {
        let mail = {
            let mut post = lb.post();
            let m = lb.mail_min.load();
            lb.has_mail.store(false, Ordering::Release);
            lb.clock.store(lb.clock.load().min(m));
            lb.mail_min.store(Key::NEVER);
            post.flushed = post.flushed.min(m);
            std::mem::take(&mut post.mail)
        };
        for m in mail {
            // A held event's disk has its entry in the held list.
            let old = self
                .unhold(m.id)
                .unwrap_or_else(|| self.eng.queue.time(m.id as usize));
            self.eng.queue.set(m.id as usize, m.t);
            self.clean.retain(|k| k.slot != m.id);
            self.undo.push_back(Undo::Mail {
                key: m.by,
                id: m.id,
                old,
            });
        }
    }

    /// Hands the lane's records to the coordinator, with the bound of those to come.
    fn flush(&mut self, board: &Board, lb: &LaneBoard, urgent: bool) {
        // Only records no late event can still take back: those before every
        // neighbour's horizon (mail, hence late events, come at or after it). The
        // records are in key order, so these are the first ones, and each hand-over's
        // come after the last one's.
        let part = self.part();
        let mut bound = self.next_key();
        for v in part.strips.neighbours(part.me) {
            if v != part.me {
                bound = bound.min(board.lanes[v].horizon());
            }
        }
        let ready = self.records.partition_point(|r| r.0.before(bound));
        self.since_flush = 0;
        let moved = {
            let mut post = lb.post();
            let moved = ready > 0 || post.flushed != bound;
            post.records.extend(self.records.drain(..ready));
            post.flushed = bound;
            moved && (urgent || post.records.len() >= WAKE_AT)
        };
        if moved {
            board.notify_progress();
        }
    }

    /// Keeps the record of the event `key`, in key order (a lane runs its events almost
    /// in key order: a late event's record goes in a little before the end).
    fn keep_record(&mut self, record: Record) {
        self.since_flush += 1;
        if self.records.back().is_none_or(|r| !record.0.before(r.0)) {
            // Almost always: a general insert moves the tail even when there is none.
            self.records.push_back(record);
            return;
        }
        let at = self.records.len()
            - self
                .records
                .iter()
                .rev()
                .take_while(|r| record.0.before(r.0))
                .count();
        self.records.insert(at, record);
    }

    /// Drops the records of the events after `key` (the last ones).
    fn drop_records_after(&mut self, key: Key) {
        while self.records.back().is_some_and(|r| key.before(r.0)) {
            self.records.pop_back();
        }
    }

    /// Before the event `key`: if it is late (before an event the lane has run), undoes
    /// what it meets ([`Core::undo_what_a_late_event_meets`]), unless it is known to
    /// meet nothing (its key is clean).
    fn late(&mut self, key: Key, board: &Board) {
        if !key.before(self.done) {
            return;
        }
        if self.clean.contains(&key) {
            debug_assert!(
                !self.meets(key, &self.events_after(key)),
                "a clean key meets"
            );
            self.stats.clean_skips += 1;
            return;
        }
        self.stats.late_checks += 1;
        self.undo_what_a_late_event_meets(key, board);
    }

    /// After the event `key` (of disk `i` and maybe `j`), run past the held events or
    /// not: keeps the clean keys that stay clean. One stops being clean when an event
    /// after it runs unchecked against it (it is not held), or its disk's event runs.
    fn keep_clean(&mut self, key: Key, ids: [u32; 2], past_held: bool) {
        let held = &self.held;
        self.clean.retain(|k| {
            *k != key
                && !ids.contains(&k.slot)
                && (!k.before(key) || (past_held && held.contains(k)))
        });
    }

    /// Whether one of the events at places `later` of the undo log touched what the event
    /// `key` touches (both within [`REACH`] cells of their disks).
    fn meets(&self, key: Key, later: &[usize]) -> bool {
        let c = &self.eng.cells;
        let (x, y) = c.coords(key.slot);
        later.iter().any(|&n| match &self.undo[n] {
            Undo::Event { saved, .. } => saved[0].is_some_and(|s| {
                c.apart(s.coords.0, x) <= 2 * REACH && c.apart(s.coords.1, y) <= 2 * REACH
            }),
            Undo::Mail { .. } => false,
        })
    }

    /// Before a late event with key `key`: whether an event the lane ran after it touched
    /// what it touches (both within [`REACH`] cells of their disks), and if so, undoes
    /// every event the lane ran after it, so that it runs in the serial order.
    fn undo_what_a_late_event_meets(&mut self, key: Key, board: &Board) {
        let later = self.events_after(key);
        if !self.meets(key, &later) {
            return;
        }
        self.stats.late_undone += 1;
        self.clean.clear();
        // The held events go back in the queue first: an undone step may set their
        // disks' entries.
        self.release_held();
        let mut later: Vec<(Key, usize)> =
            later.into_iter().map(|n| (self.undo[n].key(), n)).collect();
        // Latest first.
        later.sort_by(|a, b| b.0.order(a.0).then(b.1.cmp(&a.1)));
        for &(_, n) in &later {
            let step = UndoStep(self.undo[n]);
            self.apply_undo(&step, board);
        }
        let gone: std::collections::HashSet<usize> = later.iter().map(|l| l.1).collect();
        let mut n = 0;
        self.undo.retain(|_| {
            n += 1;
            !gone.contains(&(n - 1))
        });
        self.drop_records_after(key);
        self.done = key;
    }

    /// The places in the undo log of the events run with a key after `key`, the last
    /// first: a search from the end that stops at the first event before which every
    /// event had a key not after `key`.
    fn events_after(&self, key: Key) -> Vec<usize> {
        let mut out = Vec::new();
        for (n, u) in self.undo.iter().enumerate().rev() {
            if let Undo::Event { key: k, upto, .. } = u {
                if !key.before(*upto) {
                    break;
                }
                if key.before(*k) {
                    out.push(n);
                }
            }
        }
        out
    }

    /// Whether an edge event with key `key` may run: no neighbour can still run an
    /// event before it.
    fn safe(&self, board: &Board, key: Key) -> bool {
        let part = self.part();
        let [l, r] = part.strips.neighbours(part.me);
        [l, r]
            .into_iter()
            .filter(|&v| v != part.me)
            .all(|v| key.before(board.lanes[v].horizon()))
    }

    /// What undoes an event's change of disk `id`, whose queue entry is `slot`.
    fn save(&self, id: usize, slot: f64) -> Saved {
        let e = &self.eng;
        let disk = &e.disks[id];
        Saved {
            state: disk.state,
            next: disk.next,
            slot,
            coords: e.cells.coords(id as u32),
            id: id as u32,
            step: e.steps[id],
        }
    }

    /// Runs disk `slot`'s event, due at `key.t`, keeping what undoes it (`past_held`: run
    /// past the held events, checked far from them).
    fn run_event(&mut self, key: Key, past_held: bool) {
        let i = key.slot as usize;
        let next = self.eng.disks[i].next;
        if next.t == key.t {
            // What the partner's undo entry and the event read of it, asked for at once
            // so that the misses overlap (read one after the other, each waited).
            let e = &self.eng;
            let j = next.partner as usize;
            e.queue.prefetch(j);
            e.cells.prefetch_coords(next.partner);
            if let (Some(d), Some(s)) = (e.disks.get(j), e.steps.get(j)) {
                crate::engine::memory::prefetch(d);
                crate::engine::memory::prefetch(s);
            }
        }
        self.eng.queue.prefetch(i);
        // The partner is written only if the collision is valid, which needs it filed
        // near; a far partner's record is not read.
        let j = (next.t == key.t && self.eng.cells.within(key.slot, next.partner, PARTNER_REACH))
            .then_some(next.partner as usize);
        // Disk i's entry is the event's own time (an event runs from the queue, the held
        // ones put back first), known without reading its line.
        debug_assert_eq!(self.eng.queue.time(i), key.t);
        let saved = [
            Some(self.save(i, key.t)),
            j.map(|j| self.save(j, self.eng.queue.time(j))),
        ];
        let strip = |id: usize| {
            let c = &self.eng.cells;
            let strips = &self.part().strips;
            strips.strip_of(c.wrap(c.coords(id as u32).0))
        };
        let before = [
            (i as u32, strip(i)),
            j.map_or((u32::MAX, 0), |j| (j as u32, strip(j))),
        ];
        let counts = (self.eng.counters, self.eng.scanned);
        {
            let part = self
                .eng
                .part
                .as_deref_mut()
                .expect("a lane's engine has its part");
            part.key = key;
            part.before = before;
            part.pushed = None;
        }
        self.eng.now = key.t;
        self.eng.counters.events += 1;
        let ev = self.eng.disk_event(i);
        let skip = self.part().pushed;
        // What the event added to the counts (undone by subtraction: other steps may
        // have run after it in the lane and stay).
        let added = Added::between(counts, (self.eng.counters, self.eng.scanned));
        self.undo.push_back(Undo::Event {
            key,
            upto: self.done.max_key(key),
            saved,
            added,
            skip,
        });
        if let Some(ev) = ev {
            self.keep_record((key, ev));
        }
        if !self.clean.is_empty() {
            self.keep_clean(key, [before[0].0, before[1].0], past_held);
        }
        self.done = self.done.max_key(key);
        self.stats.undo_len_sum += self.undo.len() as u64;
    }

    /// Lets go of what undoes events the coordinator has handed on.
    fn trim(&mut self, board: &Board) {
        let consumed = board.consumed.load();
        while self.undo.front().is_some_and(|u| !consumed.before(u.key())) {
            self.undo.pop_front();
        }
        self.since_trim = 0;
    }

    /// The steps with a key after `key`, each with its key and its place in the lane's
    /// order, for the coordinator to undo latest first across the lanes.
    pub(super) fn undo_after(&self, key: Key) -> Vec<(Key, u64, UndoStep)> {
        let mut out = Vec::new();
        for (k, u) in self.undo.iter().enumerate() {
            if key.before(u.key()) {
                out.push((u.key(), k as u64, UndoStep(*u)));
            }
        }
        out
    }

    /// Applies one undo step (see [`Core::undo_after`]).
    pub(super) fn apply_undo(&mut self, step: &UndoStep, board: &Board) {
        match step.0 {
            Undo::Event {
                saved, added, skip, ..
            } => {
                for s in saved.iter().rev().flatten() {
                    let id = s.id as usize;
                    self.eng.disks[id] = Disk {
                        state: s.state,
                        next: s.next,
                    };
                    self.eng.cells.move_to(s.id, s.coords.0, s.coords.1);
                    self.eng.steps[id] = s.step;
                    self.eng.queue.set(id, s.slot);
                }
                let c = &mut self.eng.counters;
                c.collisions -= u64::from(added.collisions);
                c.events -= u64::from(added.events);
                c.crossings -= u64::from(added.crossings);
                c.invalidated -= u64::from(added.invalidated);
                self.eng.scanned.0 -= u64::from(added.scanned.0);
                self.eng.scanned.1 -= u64::from(added.scanned.1);
                if let Some(skip) = skip {
                    board.skips.remove(skip);
                }
            }
            Undo::Mail { id, old, .. } => self.eng.queue.set(id as usize, old),
        }
    }

    /// After a rollback to `key`: forgets the undone steps and the records after it.
    pub(super) fn forget_after(&mut self, key: Key) {
        self.undo.clear();
        self.clean.clear();
        self.done = key;
        self.drop_records_after(key);
    }
}

/// One undo step, for the coordinator to order across lanes.
#[derive(Debug, Clone, Copy)]
pub struct UndoStep(Undo);

/// Events a lane runs between two publications of its clock (when it does not wait).
const PUBLISH_EVERY: u32 = 16;

/// How long a lane with nothing to run sleeps before it looks again (it is woken
/// earlier by mail, a new horizon or the end of a pause).
const NAP: Duration = Duration::from_micros(200);

/// Spins a lane waits for a neighbour before it sleeps.
const SPINS: u32 = 2000;

/// With more lanes than cores, a waiting lane gives up its core every this many spins
/// (4 lanes on 2 cores, N = 2·10⁴: 27.5 s → 2.1 s; with a core per lane it measured no
/// gain, docs/performance.md).
const YIELD_EVERY: u32 = 64;

/// The lane thread: runs lane `me` until the board says quit.
pub fn run(board: Arc<Board>, lane: Arc<Lane>, me: usize) {
    let lb = &board.lanes[me];
    // More lanes than cores: the neighbour a lane waits for may be waiting for its core.
    let crowded = board.lanes.len() > std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut core = lane.core();
    let mut spins = 0u32;
    let mut napped = false;
    let mut wait_began = std::time::Instant::now();
    loop {
        if board.quit.load(Ordering::Acquire) {
            core.flush(&board, lb, true);
            return;
        }
        if board.pause.load(Ordering::Acquire) {
            core.flush(&board, lb, true);
            board.paused.fetch_add(1, Ordering::AcqRel);
            board.notify_progress();
            core = lb
                .wake
                .wait_while(core, |_| {
                    board.pause.load(Ordering::Acquire) && !board.quit.load(Ordering::Acquire)
                })
                .unwrap_or_else(|e| e.into_inner());
            board.paused.fetch_sub(1, Ordering::AcqRel);
            continue;
        }
        if lb.has_mail.load(Ordering::Acquire) {
            core.apply_mail(lb);
        }
        let key = core.next_key();
        if core.since_trim >= 1024 || core.undo.len() >= MAX_UNDO {
            core.trim(&board);
        }
        let blocked =
            key == Key::NEVER || !key.before(board.horizon.load()) || core.undo.len() >= MAX_UNDO;
        let edge = !blocked && {
            let c = &core.eng.cells;
            core.part().strips.is_edge(c.wrap(c.coords(key.slot).0))
        };
        let waiting = blocked || (edge && !core.safe(&board, key));
        // The clock a lane publishes is a lower bound of its next key, which rises as the
        // lane runs but for mail (`apply_mail` lowers the clock with it) and an event that
        // sets up another at its own time for a lower slot; so it may lag: published every
        // PUBLISH_EVERY events, and at once when the lane waits (a neighbour may be
        // waiting for it in turn) or its next key falls below it. Each publication takes
        // the clock's cache line from a neighbour that reads it; at every event that was
        // a miss per event.
        core.since_publish += 1;
        let published = lb.clock.load();
        if (waiting || core.since_publish >= PUBLISH_EVERY || key.before(published))
            && key != published
        {
            core.since_publish = 0;
            lb.clock.store(key);
            for v in core.part().strips.neighbours(me) {
                if v != me {
                    board.wake_if_past(v, key);
                }
            }
        }
        if waiting && !blocked {
            // Run what comes after the waiting edge event, far from it.
            core.hold(key);
            if let Some(next) = core.runnable_past_held(board.horizon.load()) {
                core.late(next, &board);
                core.run_event(next, true);
                core.stats.inner += 1;
                core.stats.past_held += 1;
                core.since_trim += 1;
                if core.since_flush >= BATCH {
                    core.flush(&board, lb, false);
                }
                continue;
            }
        }
        if waiting {
            if spins == 0 {
                wait_began = std::time::Instant::now();
                if !blocked {
                    core.stats.edge_waits += 1;
                }
            }
            // The coordinator may be waiting for these records, or for this lane's bound
            // to pass its horizon: handed over when the wait begins and after every nap
            // (the neighbours' horizons, which bound it, may have moved).
            if spins == 0 || napped {
                core.flush(&board, lb, true);
            }
            spins += 1;
            napped = blocked || spins > SPINS;
            if napped {
                core.stats.naps += 1;
                if core.undo.len() >= MAX_UNDO {
                    core.stats.full += 1;
                } else if blocked {
                    core.stats.idle += 1;
                }
                lb.waits_for.store(if blocked { Key::NEVER } else { key });
                lb.sleeping.store(true, Ordering::Release);
                core = lb
                    .wake
                    .wait_timeout(core, NAP)
                    .unwrap_or_else(|e| e.into_inner())
                    .0;
                lb.sleeping.store(false, Ordering::Release);
            } else {
                if crowded && spins.is_multiple_of(YIELD_EVERY) {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
            continue;
        }
        if spins > 0 {
            core.stats.waited += wait_began.elapsed().as_secs_f64();
        }
        spins = 0;
        napped = false;
        if edge && lb.has_mail.load(Ordering::Acquire) {
            // Mail that arrived while the lane waited may hold an earlier event.
            continue;
        }
        // Every held event goes back in the queue: the event may set their disks' entries.
        core.release_held();
        core.late(key, &board);
        core.run_event(key, false);
        if edge {
            core.stats.edge += 1;
        } else {
            core.stats.inner += 1;
        }
        core.since_trim += 1;
        if core.since_flush >= BATCH {
            core.flush(&board, lb, false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_undo_entry_stays_small() {
        // One is written for every event a lane runs: it had 512 bytes when it held the
        // two disks' cache-line aligned records, 272 without.
        let size = std::mem::size_of::<Undo>();
        assert!(size <= 288, "an undo entry has {size} bytes");
    }
}
