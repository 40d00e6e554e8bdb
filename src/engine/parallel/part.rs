//! What a lane's events need of the parallel engine inside the serial engine's code
//! ([`Part`]): where a disk's queue entry goes once an event has planned it (this lane's
//! queue, or mail to the lane of the strip the disk is filed in now), and the tangent
//! passes all lanes share. Uses the queue, the grid and the parallel engine's board and
//! strips; never the engine itself, which holds a `Part` in each lane's copy.

use std::sync::Arc;

use crate::engine::cells::CellGrid;
use crate::engine::parallel::board::{Board, Key, Mail, Skip};
use crate::engine::parallel::strips::Strips;
use crate::engine::queue::EventQueue;

/// What a lane's events need to know of the parallel engine, inside the serial engine's
/// code.
#[derive(Debug, Clone)]
pub struct Part {
    /// This lane.
    pub(super) me: usize,
    pub(super) strips: Arc<Strips>,
    pub(super) board: Arc<Board>,
    /// The key of the event being run.
    pub(super) key: Key,
    /// The strips the event's disks were filed in before it.
    pub(super) before: [(u32, usize); 2],
    /// The tangent pass the event added, if any.
    pub(super) pushed: Option<Skip>,
}

impl Part {
    fn strip_before(&self, id: u32) -> usize {
        self.before
            .iter()
            .find(|b| b.0 == id)
            .map_or(self.me, |b| b.1)
    }

    /// Files disk `i`'s next event, due at `t`, with the lane of the strip it is filed in
    /// now: this lane's queue, or mail to the other lane (and mail clearing its entry in
    /// the lane that had it).
    pub(crate) fn route(&mut self, queue: &mut EventQueue, cells: &CellGrid, i: usize, t: f64) {
        let (cx, _) = cells.coords(i as u32);
        let now = self.strips.strip_of(cells.wrap(cx));
        let was = self.strip_before(i as u32);
        let id = i as u32;
        if now == self.me {
            queue.set(i, t);
        } else {
            self.board.lanes[now].send(Mail {
                by: self.key,
                id,
                t,
            });
            self.board.wake(now);
            if was == self.me {
                queue.set(i, f64::INFINITY);
            }
        }
        if was != self.me && was != now {
            self.board.lanes[was].send(Mail {
                by: self.key,
                id,
                t: f64::INFINITY,
            });
        }
    }

    /// Adds the tangent pass `skip` (for all lanes).
    pub(crate) fn pass_tangent(&mut self, skip: Skip) {
        self.board.skips.push(skip);
        self.pushed = Some(skip);
    }

    /// Whether (i, j) is a tangent pass in force.
    #[inline]
    pub(crate) fn skipped(&self, i: u32, j: u32, counts: impl Fn(u32) -> u32) -> bool {
        self.board.skips.holds(i, j, counts)
    }
}
