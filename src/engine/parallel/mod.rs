//! The parallel engine: the serial engine's events run on P threads, with exactly the
//! serial engine's outcome — the same collisions, records, counters and states, in the
//! same order, whatever P and however the threads are scheduled.
//!
//! Owns the strips ([`strips`]), what the threads share ([`board`]) and the lanes
//! ([`lane`]); runs each event through the serial engine's own code ([`Engine`], whose
//! arrays the lanes alias: [`crate::engine::shared`]). Used by the run driver through
//! [`crate::engine::Stepper`], as the serial engine is.
//!
//! # The rule
//!
//! The box is cut into P strips of whole cell columns, each with its *lane*: a thread,
//! the disks filed in the strip and their events in a queue of its own. An event of a disk
//! reads and writes only the columns within [`strips::REACH`] of the disk's, so:
//!
//! - a disk at least [`strips::EDGE`] columns from its strip's edges has an **inner**
//!   event, which touches only its own strip, far enough inside that nothing another lane
//!   does can touch it;
//! - every other disk has an **edge** event, which may touch the neighbouring strip.
//!
//! A lane runs its events in the serial engine's order (time, then slot). It runs an inner
//! event as soon as it is its next: inner events of different lanes never touch the same
//! data, nor does an inner event touch what any other lane's edge event, or an event those
//! set up, does. It runs an edge event only once neither neighbour can still run an
//! earlier event: each lane publishes its *clock*, a lower bound of the keys of the events
//! it has still to run (its next event, lowered by entries other lanes have mailed to it,
//! [`board::LaneBoard::horizon`]). So every two events that touch the same data run in
//! the serial order, and each sees what it sees in the serial engine: the outcome is the
//! serial engine's. Disks an edge event plans for a neighbour's strip (a partner across
//! the edge, a disk that crosses it) are mailed to that lane, which files them before its
//! next edge event.
//!
//! No lane runs an event at or after the next sample or stop (the *horizon*), so there
//! the state is the serial engine's at that time, whole. A lane's inner events may run
//! ahead of the others' events, so after a collision the state is whole only once the
//! lanes are taken back to it: [`ParallelEngine::settle`] stops them and undoes, latest
//! first, every step after it (each lane keeps what undoes its steps until the collision
//! records they made are handed on). The driver settles before it reads the state after
//! a collision (a snapshot, a check, the end); the engine itself settles before it
//! reviews its grid, at the same collision as the serial engine.
//!
//! The coordinator (the thread that calls [`ParallelEngine::next_event`]) takes the
//! lanes' collision records and hands them on in key order once no lane can still make an
//! earlier one, numbering them and keeping the running energies in that order.

pub mod board;
pub mod lane;
pub mod merge;
pub mod part;
pub mod strips;

use std::sync::atomic::Ordering;
use std::sync::{Arc, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::config::Config;
use crate::engine::parallel::board::{Board, Key};
use crate::engine::parallel::lane::{Core, Lane};
use crate::engine::parallel::merge::Streams;
use crate::engine::parallel::part::Part;
use crate::engine::parallel::strips::Strips;
use crate::engine::queue::EventQueue;
use crate::engine::view::{Derived, StateView};
use crate::engine::{Counters, Engine, Event, Scheduled, Stepper};
use crate::physics::geometry::Vec2;

/// Fewest disks from which two threads run clearly faster than one (measured on two
/// cores, 2026-12-25: ×1.02–1.10 at N = 10⁵, ×1.31–1.40 at 10⁶ and ×1.39–1.41 at 3·10⁶,
/// recorded or not; with granlog 0.2.0 on a busier day ×1.30–1.34 at 10⁶ and 3·10⁶;
/// docs/performance.md).
pub const TWO_THREADS_FROM: u64 = 1_000_000;

/// The threads a run of `n` disks uses unless told: two from [`TWO_THREADS_FROM`] disks
/// on two cores or more, else one. (More than two are not measured yet.)
pub fn default_threads(n: u64, cores: usize) -> usize {
    if n >= TWO_THREADS_FROM && cores >= 2 {
        2
    } else {
        1
    }
}

/// [`default_threads`] on a machine where other programs keep `busy` cores busy (a
/// measured share, e.g. 0.9): the cores they leave free count, half a core or more of
/// theirs taking a whole one (beside a compiler on one of two cores, two threads ran
/// at 0.6 times one thread's speed).
pub fn default_threads_beside(n: u64, cores: usize, busy: f64) -> usize {
    let taken = (busy.max(0.0) + 0.5).floor() as usize;
    default_threads(n, cores.saturating_sub(taken).max(1))
}

/// The serial engine's events on several threads (see the module doc).
#[derive(Debug)]
pub struct ParallelEngine {
    /// Owns the arrays; runs nothing itself but grid reviews.
    world: Engine,
    strips: Arc<Strips>,
    board: Arc<Board>,
    lanes: Vec<Arc<Lane>>,
    threads: Vec<JoinHandle<()>>,
    /// Records taken from the lanes, not yet handed on.
    pending: Streams,
    /// No lane can still make a record before this.
    frontier: Key,
    /// Counters of the work before the lanes' own (theirs start from zero at each
    /// partition).
    base: Counters,
    /// The next sample's and the stop's times (+∞: none).
    scheduled: [f64; 2],
    /// The key of the last event handed on.
    last: Key,
    /// Whether the lanes are stopped for a settle (until the next event is asked for).
    paused: bool,
}

impl ParallelEngine {
    /// Runs `engine`'s events on [`ParallelEngine::lanes_for`] lanes, or gives the engine
    /// back when that is one (its grid too narrow for two strips, or `threads` < 2).
    pub fn new(mut world: Engine, threads: usize) -> Result<Self, Box<Engine>> {
        let threads = Self::lanes_for(world.cells.nc, threads);
        if threads < 2 {
            return Err(Box::new(world));
        }
        let base = world.counters;
        // A grid review plans every disk afresh while the lanes are stopped: on their
        // threads' cores.
        world.set_plan_threads(threads);
        let skips = std::mem::take(&mut world.skips);
        let strips = Arc::new(Strips::new(world.cells.nc, threads));
        let board = Arc::new(Board::new(&vec![Key::NEVER; threads], skips));
        board.pause.store(true, Ordering::Release);
        let mut engine = ParallelEngine {
            world,
            strips,
            board,
            lanes: Vec::new(),
            threads: Vec::new(),
            pending: Streams::new(threads),
            frontier: Key::NEVER,
            base,
            scheduled: [f64::INFINITY; 2],
            last: Key {
                t: f64::NEG_INFINITY,
                slot: 0,
            },
            paused: true,
        };
        let lanes = engine.partition(threads);
        engine.lanes = lanes.into_iter().map(Arc::new).collect();
        for (s, lane) in engine.lanes.iter().enumerate() {
            let (board, lane) = (engine.board.clone(), lane.clone());
            engine.threads.push(
                std::thread::Builder::new()
                    .name(format!("granlog-lane-{s}"))
                    .spawn(move || lane::run(board, lane, s))
                    .expect("a lane thread starts"),
            );
        }
        // The lanes wait (paused) until the first event is asked for.
        engine.wait_paused();
        engine.refresh_after_pause(None);
        Ok(engine)
    }

    /// The threads `threads` asked for give on a grid of `nc` columns: as many strips of
    /// [`strips::MIN_STRIP`] columns as it holds, at most `threads`; 1: the serial engine.
    pub fn lanes_for(nc: u32, threads: usize) -> usize {
        match Strips::count(nc, threads) {
            p if threads < 2 || p < 2 => 1,
            p => p,
        }
    }

    /// Files the world's grid and queue entries into `count` lanes (the strips of the
    /// grid as it is now; lanes past the strips get none). The world's queue must hold
    /// every disk's entry.
    fn partition(&mut self, count: usize) -> Vec<Lane> {
        let nc = self.world.cells.nc;
        let p = Strips::count(nc, count);
        self.strips = Arc::new(Strips::new(nc, p));
        let (zones, nz) = self.strips.spill_zones();
        self.world.cells = self.world.cells.zoned(zones, nz);
        let mut engines: Vec<Engine> = (0..count).map(|s| self.lane_engine(s)).collect();
        for i in 0..self.world.n {
            let (cx, _) = self.world.cells.coords(i as u32);
            let s = self.strips.strip_of(self.world.cells.wrap(cx));
            engines[s].queue.set(i, self.world.queue.time(i));
        }
        engines.into_iter().map(Lane::new).collect()
    }

    /// An engine for lane `s`: the world's arrays, a queue of its own (empty).
    fn lane_engine(&self, s: usize) -> Engine {
        let w = &self.world;
        // SAFETY: the lanes use the arrays under the rule of the module doc, and the
        // world (which owns them) outlives the lanes: `Drop` joins the threads first, and
        // a new partition replaces every lane's engine while the lanes are stopped.
        let (disks, cells, steps) = unsafe { (w.disks.alias(), w.cells.alias(), w.steps.alias()) };
        Engine {
            bx: w.bx,
            sigma: w.sigma,
            sigma2: w.sigma2,
            mass: w.mass,
            law: w.law,
            n: w.n,
            now: w.now,
            disks,
            cells,
            margin: w.margin,
            base_width: w.base_width,
            scanned: (0, 0),
            next_review: u64::MAX,
            look_ahead: w.look_ahead,
            steps,
            skips: Vec::new(),
            crowded: Default::default(),
            queue: EventQueue::new(w.n + 2),
            counters: Counters::default(),
            kinetic: 0.0,
            dissipated: 0.0,
            part: Some(Box::new(Part {
                me: s,
                strips: self.strips.clone(),
                board: self.board.clone(),
                key: Key::NEVER,
                before: [(u32::MAX, 0); 2],
                pushed: None,
            })),
            plan_threads: 1,
        }
    }

    /// Number of lanes with a strip.
    pub fn strips(&self) -> usize {
        self.strips.len()
    }

    fn cores(&self) -> Vec<MutexGuard<'_, Core>> {
        self.lanes.iter().map(|l| l.core()).collect()
    }

    /// Waits until every lane has stopped for the pause.
    fn wait_paused(&self) {
        for s in 0..self.lanes.len() {
            self.board.lanes[s].wake.notify_all();
        }
        loop {
            let seen = self.board.progress.seen();
            if self.board.paused.load(Ordering::Acquire) >= self.lanes.len() {
                return;
            }
            self.check_lanes();
            self.board
                .progress
                .wait_past(seen, Duration::from_millis(1));
        }
    }

    /// Panics if a lane thread has ended (it panicked: nothing else ends one).
    fn check_lanes(&self) {
        if !self.board.quit.load(Ordering::Acquire) && self.threads.iter().any(|t| t.is_finished())
        {
            panic!("a lane of the parallel engine stopped");
        }
    }

    /// With every lane stopped: undoes every step after `to` (if given), then sets each
    /// lane's clock and the coordinator's bound from its queue, and drops the records
    /// after `to`.
    fn refresh_after_pause(&mut self, to: Option<Key>) {
        let mut cores: Vec<MutexGuard<'_, Core>> = self.lanes.iter().map(|l| l.core()).collect();
        for core in cores.iter_mut() {
            core.release_held();
        }
        if let Some(to) = to {
            let mut steps = Vec::new();
            for (s, core) in cores.iter().enumerate() {
                for (key, seq, step) in core.undo_after(to) {
                    steps.push((key, seq, s, step));
                }
            }
            // Latest first (in each lane's own order where keys tie).
            steps.sort_by(|a, b| b.0.order(a.0).then(b.1.cmp(&a.1)));
            for (_, _, s, step) in &steps {
                cores[*s].apply_undo(step, &self.board);
            }
            for core in cores.iter_mut() {
                core.forget_after(to);
            }
            self.pending.drop_after(to);
        }
        let mut frontier = Key::NEVER;
        for (s, core) in cores.iter().enumerate() {
            let lb = &self.board.lanes[s];
            let mut post = lb.post();
            if let Some(to) = to {
                post.records.retain(|r| !to.before(r.0));
                post.mail.retain(|m| !to.before(m.by));
            }
            let mail_min = post
                .mail
                .iter()
                .filter(|m| m.t != f64::INFINITY)
                .map(|m| Key { t: m.t, slot: m.id })
                .fold(Key::NEVER, Key::min);
            lb.mail_min.store(mail_min);
            lb.has_mail.store(!post.mail.is_empty(), Ordering::Release);
            let next = core.next_key();
            lb.clock.store(next);
            post.flushed = next;
            frontier = frontier.min(next).min(mail_min);
            self.pending.take(s, &mut post.records);
        }
        self.frontier = frontier;
    }

    /// Takes the lanes' records and the bound of those to come (all post boxes held at
    /// once, so that mail in flight between two lanes is seen at one end or the other).
    fn collect(&mut self) {
        let mut posts: Vec<_> = self.board.lanes.iter().map(|lb| lb.post()).collect();
        let mut frontier = Key::NEVER;
        for (s, (post, lb)) in posts.iter_mut().zip(&self.board.lanes).enumerate() {
            frontier = frontier.min(post.flushed).min(lb.mail_min.load());
            self.pending.take(s, &mut post.records);
        }
        drop(posts);
        self.frontier = frontier;
    }

    /// Lets the lanes run again after a settle.
    fn resume(&mut self) {
        if self.paused {
            self.paused = false;
            self.board.pause.store(false, Ordering::Release);
            for lb in &self.board.lanes {
                lb.wake.notify_all();
            }
        }
    }

    fn horizon(&self) -> Key {
        let n = self.world.n as u32;
        let sample = Key {
            t: self.scheduled[0],
            slot: n,
        };
        let stop = Key {
            t: self.scheduled[1],
            slot: n + 1,
        };
        if self.scheduled[0] == f64::INFINITY && self.scheduled[1] == f64::INFINITY {
            Key::NEVER
        } else {
            sample.min(stop)
        }
    }

    fn hand_on(&mut self, key: Key) {
        self.last = key;
        self.world.now = key.t;
        self.board.consumed.store(key);
    }

    /// Reviews the grid, as the serial engine does after the same collision; a rebuilt
    /// grid is partitioned afresh.
    fn review(&mut self) {
        self.settle();
        let lanes = self.lanes.len();
        // The scans since the last review: the world's own (its plans of every disk,
        // at the start or at a rebuild) and the lanes'.
        for lane in &self.lanes {
            let mut core = lane.core();
            self.world.scanned.0 += core.eng.scanned.0;
            self.world.scanned.1 += core.eng.scanned.1;
            core.eng.scanned = (0, 0);
        }
        self.world.skips = self.board.skips.take();
        let regrids = self.world.counters.regrids;
        self.world.review_grid();
        if self.world.counters.regrids != regrids {
            // Keep the lanes' counts, then file every disk afresh.
            let totals = self.counters();
            self.base = Counters {
                collisions: self.base.collisions,
                regrids: self.world.counters.regrids,
                ..totals
            };
            let fresh = self.partition(lanes);
            let mut cores = self.cores();
            for (core, lane) in cores.iter_mut().zip(fresh) {
                let new = lane.core.into_inner().unwrap_or_else(|e| e.into_inner());
                core.eng = new.eng;
            }
        }
        self.board
            .skips
            .replace(std::mem::take(&mut self.world.skips));
        self.refresh_after_pause(None);
    }
}

impl Stepper for ParallelEngine {
    fn next_event(&mut self) -> Event {
        self.resume();
        loop {
            let horizon = self.horizon();
            let top = self.pending.peek();
            let head = top.map(|(k, _)| k);
            if let Some((key, s)) =
                top.filter(|(k, _)| k.before(self.frontier) && k.before(horizon))
            {
                let Some((key_, mut ev)) = self.pending.pop(s) else {
                    unreachable!("the stream has a head")
                };
                debug_assert_eq!(key_, key);
                let w = &mut self.world;
                ev.index = w.counters.collisions;
                w.counters.collisions += 1;
                w.kinetic -= ev.loss;
                w.dissipated += ev.loss;
                self.hand_on(key);
                if self.world.counters.collisions >= self.world.next_review {
                    self.review();
                }
                return Event::Collision(ev);
            }
            if horizon != Key::NEVER
                && !self.frontier.before(horizon)
                && head.is_none_or(|k| horizon.before(k))
            {
                let what = if horizon.slot == self.world.n as u32 {
                    Scheduled::Sample
                } else {
                    Scheduled::Stop
                };
                self.scheduled[horizon.slot as usize - self.world.n] = f64::INFINITY;
                self.base.events += 1;
                self.hand_on(horizon);
                return Event::Scheduled(what);
            }
            if self.frontier == Key::NEVER && head.is_none() && horizon == Key::NEVER {
                return Event::Exhausted;
            }
            let seen = self.board.progress.seen();
            self.collect();
            if self
                .pending
                .peek()
                .is_some_and(|(k, _)| k.before(self.frontier))
                || !self.frontier.before(horizon)
            {
                continue;
            }
            self.board
                .progress
                .wait_past(seen, Duration::from_millis(1));
            self.check_lanes();
        }
    }

    fn schedule(&mut self, what: Scheduled, t: f64) {
        self.scheduled[match what {
            Scheduled::Sample => 0,
            Scheduled::Stop => 1,
        }] = t;
        self.board.horizon.store(self.horizon());
        for s in 0..self.lanes.len() {
            self.board.wake(s);
        }
    }

    fn settle(&mut self) {
        if !self.paused {
            self.board.pause.store(true, Ordering::Release);
            self.paused = true;
            self.wait_paused();
        }
        let to = self.last;
        self.refresh_after_pause(Some(to));
    }

    fn now(&self) -> f64 {
        self.world.now
    }

    fn len(&self) -> usize {
        self.world.n
    }

    fn counters(&self) -> Counters {
        let mut c = self.base;
        for core in self.cores() {
            let l = core.eng.counters;
            c.events += l.events;
            c.crossings += l.crossings;
            c.invalidated += l.invalidated;
        }
        c.collisions = self.world.counters.collisions;
        c.regrids = self.world.counters.regrids;
        c
    }

    fn dissipated(&self) -> f64 {
        self.world.dissipated
    }

    fn kinetic_energy_running(&self) -> f64 {
        self.world.kinetic
    }

    fn kinetic_energy_and_momentum(&self) -> (f64, Vec2) {
        self.world.kinetic_energy_and_momentum()
    }

    fn derived(&self, config: &Config) -> Derived {
        self.world.derived(config)
    }

    fn state(&self) -> StateView<'_> {
        self.world.state()
    }

    fn idle(&self) -> bool {
        self.cores().iter().all(|c| c.next_key() == Key::NEVER)
            && self
                .board
                .lanes
                .iter()
                .all(|lb| lb.mail_min.load() == Key::NEVER)
    }

    fn closest_pair(&self) -> (f64, u32, u32) {
        self.world.closest_pair()
    }
}

impl ParallelEngine {
    /// Each lane's work and waits so far.
    pub fn lane_stats(&self) -> Vec<lane::LaneStats> {
        self.cores().iter().map(|c| c.stats).collect()
    }
}

impl Drop for ParallelEngine {
    fn drop(&mut self) {
        if std::env::var_os("GRANLOG_LANE_STATS").is_some() {
            for (s, st) in self.lane_stats().iter().enumerate() {
                eprintln!("lane {s}: {st:?}");
            }
        }
        self.board.quit.store(true, Ordering::Release);
        self.board.pause.store(false, Ordering::Release);
        for lb in &self.board.lanes {
            lb.wake.notify_all();
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_threads_by_default_only_where_they_were_measured_to_pay() {
        assert_eq!(default_threads(100_000, 2), 1);
        assert_eq!(default_threads(999_999, 8), 1);
        assert_eq!(default_threads(1_000_000, 2), 2);
        assert_eq!(default_threads(10_000_000, 64), 2);
        assert_eq!(default_threads(10_000_000, 1), 1);
    }

    #[test]
    fn a_core_kept_busy_elsewhere_leaves_one_thread() {
        let n = 3_000_000;
        assert_eq!(default_threads_beside(n, 2, 0.0), 2);
        assert_eq!(default_threads_beside(n, 2, 0.3), 2);
        assert_eq!(default_threads_beside(n, 2, 0.5), 1);
        assert_eq!(default_threads_beside(n, 2, 1.0), 1);
        assert_eq!(default_threads_beside(n, 2, 2.0), 1);
        assert_eq!(default_threads_beside(n, 8, 5.0), 2);
        assert_eq!(default_threads_beside(n, 8, 7.0), 1);
        assert_eq!(default_threads_beside(n, 2, -1.0), 2);
        assert_eq!(default_threads_beside(100_000, 8, 0.0), 1);
    }
}
