//! The event-driven engine: the only code that mutates the state.
//!
//! Owns the state and its machinery: the disk records ([`disk`]), the event queue
//! ([`queue`]), the cell grid ([`cells`]) and its crowded cells ([`spill`]), the
//! branch-free selections of the hot path ([`select`], [`earliest`]), the memory layout
//! ([`memory`]), the view it gives observers of itself ([`view`]), and the parallel
//! engine ([`parallel`]), which runs these same events on several threads, with the
//! arrays they share ([`shared`]). The run driver sees either through [`Stepper`]. Uses
//! the layers below it: the physics (prediction and the collision rule), the config, the
//! base.
//!
//! Each disk is one 64-byte record, one cache line: its reference state (position at its
//! own last collision time, wrapped into the box; velocity; that time; its collision
//! count) and its best predicted collision (time, partner, the partner's count then).
//! Its cell coordinates are kept in the [`CellGrid`], whose cells are 16-byte records
//! holding their members' ids. So an event touches the disk's line, the lines of the
//! cells it scans (three rows of three adjacent cells), one line per neighbour, and a
//! queue path; the loads it can foresee (the queue lines of its final reschedule, the
//! neighbours' records, and the record, cell coordinates and crossing step of the disk
//! whose event probably comes next, the queue's runner-up) are requested early so that
//! they overlap.
//! Disks are streamed lazily: nothing moves between events, positions are computed on
//! demand with [`fly`].
//! Cell crossings only change the cell a disk is filed in, never its reference state, so
//! replay from the collision records alone is exact.
//!
//! Every disk has exactly one scheduled event, the earlier of its best predicted
//! collision and its next cell crossing, held in one [`EventQueue`] slot. A predicted
//! collision stores the partner's collision count at prediction time; if the partner has
//! collided since, the event is stale and the disk is re-predicted (O(1) invalidation).
//! The best collision is kept across cell crossings (the trajectories did not change), so
//! a crossing only scans the three cells that became neighbours. Of the crossing only its
//! direction is stored (a byte per disk, outside the record); its time is recomputed from
//! the reference state and the cell coordinates when it is due. The direction lets an
//! event request the cells a crossing reads as soon as it knows its disk, from the cell
//! coordinates alone, while the disk's record is still on its way. Two extra slots hold
//! the next energy sample and the stop time.
//!
//! The grid is reviewed every `review_window` collisions from counters alone
//! (`Engine::review_grid`): when the scans find far fewer disks per cell than a
//! homogeneous gas at η = 0.1 does (a dilute gas, clusters dissolved), it is rebuilt with
//! wider cells, and narrowed back, never below [`cell_target`], when they find more.
//!
//! A disk is filed in the cell it crosses into only once it is [`crossing_margin`] past
//! the edge, so one that a collision turns back does not cross straight back; the grid
//! keeps at least [`MIN_CELLS_PER_SIDE`] cells per side, so that the periodic image a pair
//! can meet in is the one in which it is nearest (see [`crate::physics::collision::predict_pair`]).
//!
//! [`fly`]: crate::physics::geometry::fly

pub mod cells;
mod disk;
pub mod earliest;
pub mod memory;
pub mod parallel;
pub mod queue;
pub mod select;
pub mod shared;
pub mod spill;
pub mod view;

use crate::config::Config;
use crate::engine::cells::CellGrid;
pub use crate::engine::disk::Disk;
use crate::engine::disk::Prediction;
use crate::engine::earliest::Earliest;
use crate::engine::memory::prefetch;
use crate::engine::parallel::board::Skip;
use crate::engine::parallel::part::Part;
use crate::engine::queue::EventQueue;
use crate::engine::select::select;
use crate::engine::shared::Shared;
use crate::engine::view::{CollisionEvent, Derived, StateView};
use crate::physics::collision::{
    collide, energy_loss, pair_contact_time, pair_contact_times2, DiskState,
};
use crate::physics::geometry::{
    min_box_side, min_cell_width, PeriodicBox, Vec2, MIN_CELLS_PER_SIDE,
};
use crate::physics::restitution::Law;

/// Target cell width in diameters for dilute gases. Wider cells mean fewer crossings but
/// more pairs per scan.
pub const CELL_TARGET: f64 = 2.5;

/// Packing fraction up to which cells are [`CELL_TARGET`] wide.
const CELL_TARGET_ETA: f64 = 0.1;

/// The target cell width for packing fraction `eta`: [`CELL_TARGET`] diameters up to
/// η = 0.1, narrower above, w = 2.5σ·√(0.1/η), so that a cell holds on average what it
/// holds at η = 0.1 (n w² ≈ 0.8 disks: nearly always within the three a cell record
/// keeps itself). A denser gas has a shorter free path, so the extra crossings cost less
/// than the pairs and crowded cells saved. (The grid never goes below σ.) Measured at
/// N = 10⁵ with the crossing margin (M collisions/s): η = 0.1, 2σ / 2.5σ / 3σ: 0.70 /
/// 0.74 / 0.73 (N = 10⁶: 0.31 / 0.33 / 0.32); η = 0.3, 1.41σ / 1.77σ / 2.12σ: 1.08 / 0.99 /
/// 0.85. Below η = 0.1 wider cells (the same n w² at every density) would suit a
/// homogeneous gas — N = 2·10⁴, η = 0.01: 0.25 → 0.63, 27.7 → 8.3 events per collision —
/// but not a clustering one, whose clusters then crowd the cells: η = 0.02, ε = 0.6 (TC
/// model), 400 collisions per particle, 2.5σ / 3.5σ / 4.5σ / 5.6σ: 0.40 / 0.34 / 0.26 /
/// 0.16. So a run starts at 2.5σ, and the grid follows the state from there
/// (`Engine::review_grid`): it widens where the scans find the cells nearly empty.
pub fn cell_target(eta: f64, sigma: f64) -> f64 {
    CELL_TARGET * sigma * (CELL_TARGET_ETA / eta.max(CELL_TARGET_ETA)).sqrt()
}

/// Smallest system whose events also request the lines of the event that probably comes
/// next (the queue's runner-up): its cell coordinates, crossing step and record, by
/// address alone. Below, most of the state stays in the 2 MB L2 cache and the requests
/// are pure cost. Measured (interleaved, unrecorded, median ratio with / without):
/// N = 10⁴ ×0.96, 3·10⁴ ×0.98, 5·10⁴ ×1.025, 10⁵ ×1.07 and ×1.04 (8 and 6 pairs).
/// Requesting the runner-up's crossing cells as well (which waits for its coordinates to
/// compute their addresses; the rule until this one, from N = 2·10⁵) did no better at
/// N = 10⁶ (×0.98 against this, 4 pairs) or 3·10⁶ (×0.98); its queue lines as well: ×0.99
/// at 10⁵; the exact second event of the tree instead of the runner-up: ×0.68 (its walk
/// down the tree costs more than it saves).
pub const LOOK_AHEAD_MIN_DISKS: usize = 50_000;

/// Positions and velocities at t = 0: what the engine starts from (drawn by
/// `crate::run::init`).
#[derive(Debug, Clone, PartialEq)]
pub struct InitialState {
    /// Positions in [0, L)².
    pub pos: Vec<Vec2>,
    /// Velocities.
    pub vel: Vec<Vec2>,
}

/// Peak resident memory a recorded run of `config` is estimated to need, in bytes: about
/// 180 bytes per disk for the engine and the initial placement, plus ~100 per disk for
/// encoding a snapshot (measured peaks at N = 10⁶: 177 MB unrecorded, 274 MB recorded),
/// plus a few MB of buffers, plus the cell grids (the engine's, and the placement's of
/// cells up to 1.6 times as many), which in a dilute gas outgrow the rest.
pub fn memory_estimate(config: &Config) -> u64 {
    let grids = initial_grid_bytes(config).saturating_mul(3);
    config
        .n
        .saturating_mul(300)
        .saturating_add(16 << 20)
        .saturating_add(grids)
}

/// Most cells per disk: a very dilute gas gets cells wider than [`cell_target`] rather
/// than a grid that outgrows its disks (η = 10⁻⁶, N = 200: 25 million cells of 2.5σ,
/// 400 MB, where 5700 cells of 166σ hold the same disks). Below η ≈ 0.0125 (where 2.5σ
/// cells number 8 per disk) the cells widen with this cap; the collisions are the same,
/// only the work to find them changes.
pub const MAX_CELLS_PER_DISK: f64 = 8.0;

/// Cells a grid may always have, however few its disks.
const CELL_ALLOWANCE: f64 = 4096.0;

/// The narrowest cells a grid of `n` disks in a box of side `l` may have: wide enough
/// that there are at most [`MAX_CELLS_PER_DISK`] per disk (and [`CELL_ALLOWANCE`]).
pub fn widest_grid_floor(n: usize, l: f64) -> f64 {
    l / (MAX_CELLS_PER_DISK * n as f64 + CELL_ALLOWANCE).sqrt()
}

/// The engine's cell grid for `n` disks in a box of side `l`: cells about
/// [`cell_target`] wide (wider where that would make more than [`MAX_CELLS_PER_DISK`]
/// per disk), but at least [`MIN_CELLS_PER_SIDE`] per side (the box is never smaller
/// than [`min_box_side`]).
fn engine_grid(n: usize, l: f64, eta: f64, sigma: f64) -> CellGrid {
    grid_of_width(n, l, initial_cell_width(n, l, eta, sigma), sigma)
}

fn initial_cell_width(n: usize, l: f64, eta: f64, sigma: f64) -> f64 {
    cell_target(eta, sigma).max(widest_grid_floor(n, l))
}

/// Cells per side of the grid an engine starts with for `config` (recorded in the log as
/// `derived.cells_per_side`).
pub fn initial_cells_per_side(config: &Config) -> u32 {
    let n = config.n as usize;
    let l = crate::physics::theory::box_length(config.n, config.eta, config.sigma);
    let target = initial_cell_width(n, l, config.eta, config.sigma);
    CellGrid::cells_per_side(l, capped_width(l, target), min_cell_width(config.sigma))
}

/// Bytes of the engine's cell grid at the start for `config` (the memory estimate's).
pub fn initial_grid_bytes(config: &Config) -> u64 {
    let nc = initial_cells_per_side(config) as u64;
    nc * nc * 16
}

/// A grid of cells about `target` wide (but at least [`MIN_CELLS_PER_SIDE`] per side).
fn grid_of_width(n: usize, l: f64, target: f64, sigma: f64) -> CellGrid {
    let grid = CellGrid::new(n, l, capped_width(l, target), min_cell_width(sigma));
    debug_assert!(grid.nc >= MIN_CELLS_PER_SIDE || l < min_box_side(sigma));
    grid
}

/// `target`, or less if the box would have fewer than [`MIN_CELLS_PER_SIDE`] of them.
fn capped_width(l: f64, target: f64) -> f64 {
    target.min(l / MIN_CELLS_PER_SIDE as f64)
}

/// Disks per scanned cell the grid aims at when it widens (see `Engine::review_grid`):
/// what the scans of a homogeneous gas see at η = 0.1 in cells of [`CELL_TARGET`].
const SCAN_OCCUPANCY: f64 = 1.0;

/// How far the width the occupancy asks for must be from the grid's before the grid is
/// rebuilt (a rebuild plans every disk afresh: the pair tests of some N/2 collisions, each
/// of which plans two).
const REVIEW_HYSTERESIS: f64 = 0.2;

/// The widest cells, in diameters, a review chooses.
const WIDEST_CELL: f64 = 16.0;

/// Collisions between two reviews of the grid: N (one collision per disk, two per
/// particle in 2C/N), at least 1000.
fn review_window(n: usize) -> u64 {
    (n as u64).max(1000)
}

/// Share of the room a cell leaves beyond a diameter that [`crossing_margin`] uses.
const MARGIN_SHARE: f64 = 0.49;

/// How far past the edge of its cell a disk flies before it is filed in the next one:
/// m = 0.49·(w − σ), and at most (nc/4 − 1)·w.
///
/// Two disks whose cells are not neighbours are then still more than
/// w − 2m ≥ σ + 0.02·(w − σ) apart, so the 3 × 3 block still holds every partner; what
/// is kept of the room is a safety margin for the round-off of crossing times. A disk
/// that turns back soon after a crossing (a collision reverses it) does not cross
/// straight back: it has 2m to go. This cuts the crossings by a quarter at 2σ-wide cells.
/// The cap keeps two disks in neighbouring cells (less than 2w + 2m apart along an axis)
/// within half a box, nc·w/2, of each other: no margin on a grid of four cells per side,
/// the full one from six.
pub fn crossing_margin(width: f64, sigma: f64, nc: u32) -> f64 {
    let room = MARGIN_SHARE * (width - sigma).max(0.0);
    let cap = (nc as f64 / MIN_CELLS_PER_SIDE as f64 - 1.0).max(0.0) * width;
    room.min(cap)
}

/// How many cells apart (along each axis) a disk and the partner of its kept collision
/// may be filed for a crossing to keep that collision; farther, the disk is planned
/// afresh from its 3 × 3 block. Nothing is lost: the pair's time does not depend on when
/// it is predicted, and the two are filed in neighbouring cells before they touch, where
/// the crossing that makes them neighbours finds the pair again. The rule makes what a
/// crossing reads local — the partner's record only when it is near — which the parallel
/// engine needs (`crate::engine::parallel`): a strip can then run the crossings of its
/// inner disks without looking across its edges.
pub const KEPT_REACH: u32 = 2;

/// How many cells apart (along each axis) the two disks of a valid collision can be filed:
/// they touch, each is filed within a margin of less than half a cell of where it is,
/// and cells are at least a diameter wide.
pub const PARTNER_REACH: u32 = 2;

/// A crossing step (±1, 0) or (0, ±1) in two bits: bit 1 the axis (set: y), bit 0 the sign
/// (set: −).
#[inline]
fn encode_step(along_y: bool, negative: bool) -> u8 {
    (along_y as u8) << 1 | negative as u8
}

/// The step [`encode_step`] wrote.
#[inline]
fn decode_step(code: u8) -> (i32, i32) {
    let s = 1 - 2 * (code & 1) as i32;
    if code & 2 == 0 {
        (s, 0)
    } else {
        (0, s)
    }
}

/// The disks of up to nine cells: the first [`crate::engine::cells::INLINE`] of each cell in
/// `ids[..len]`, those past them (crowded cells) in `crowded`.
#[derive(Debug)]
struct Gathered {
    ids: [u32; 9 * crate::engine::cells::INLINE],
    len: usize,
    crowded: Vec<u32>,
    /// How many cells were gathered.
    cells: usize,
}

impl Gathered {
    /// Nothing gathered yet; `crowded` (emptied) holds the members of crowded cells.
    fn with_buffer(mut crowded: Vec<u32>) -> Self {
        crowded.clear();
        Gathered {
            ids: [0; 9 * crate::engine::cells::INLINE],
            len: 0,
            crowded,
            cells: 0,
        }
    }
}

/// Scheduled events that are not a disk's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheduled {
    /// The next energy sample.
    Sample,
    /// The stop time.
    Stop,
}

/// What [`Engine::next_event`] reports. Cell crossings and stale predictions are handled
/// inside and not reported.
// The collision is the common case, returned by value once per collision: boxing it
// would allocate on every one.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A collision was executed.
    Collision(CollisionEvent),
    /// A scheduled event is due (the engine's clock stands at its time).
    Scheduled(Scheduled),
    /// Nothing is left to happen.
    Exhausted,
}

/// Counters of the work done.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Collisions executed.
    pub collisions: u64,
    /// Events popped from the queue (all kinds).
    pub events: u64,
    /// Cell crossings.
    pub crossings: u64,
    /// Stale predicted collisions.
    pub invalidated: u64,
    /// Rebuilds of the cell grid (`Engine::review_grid`).
    pub regrids: u64,
}

/// What the run driver needs of an engine: the serial [`Engine`] and the
/// [`parallel::ParallelEngine`] give the same answers in the same order.
pub trait Stepper {
    /// Runs events until one worth reporting: a collision, a scheduled event, or the end.
    fn next_event(&mut self) -> Event;
    /// Schedules (or, with +∞, cancels) a non-disk event.
    fn schedule(&mut self, what: Scheduled, t: f64);
    /// Makes the state whole at the last event reported, before it is read after a
    /// collision (the parallel engine's lanes may have run ahead; the serial engine is
    /// always whole).
    fn settle(&mut self);
    /// Current simulated time.
    fn now(&self) -> f64;
    /// Number of disks.
    fn len(&self) -> usize;
    /// Whether there are no disks (never, for a validated config).
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Work counters.
    fn counters(&self) -> Counters;
    /// Energy dissipated so far (running sum of the collision losses).
    fn dissipated(&self) -> f64;
    /// Kinetic energy tracked incrementally (initial value minus the losses); cheap.
    fn kinetic_energy_running(&self) -> f64;
    /// Kinetic energy and total momentum, summed afresh over the disks.
    fn kinetic_energy_and_momentum(&self) -> (f64, Vec2);
    /// Kinetic energy Σ ½ m v², summed afresh.
    fn kinetic_energy(&self) -> f64 {
        self.kinetic_energy_and_momentum().0
    }
    /// Total momentum Σ m v.
    fn momentum(&self) -> Vec2 {
        self.kinetic_energy_and_momentum().1
    }
    /// Derived parameters.
    fn derived(&self, config: &Config) -> Derived;
    /// Borrowed view of the full state (whole after [`Stepper::settle`], or at a
    /// scheduled event).
    fn state(&self) -> StateView<'_>;
    /// Whether no disk has any event left (all at rest).
    fn idle(&self) -> bool;
    /// Smallest centre distance over all pairs, by brute force (for checks).
    fn closest_pair(&self) -> (f64, u32, u32);
}

impl Stepper for Engine {
    fn next_event(&mut self) -> Event {
        Engine::next_event(self)
    }
    fn schedule(&mut self, what: Scheduled, t: f64) {
        Engine::schedule(self, what, t)
    }
    fn settle(&mut self) {}
    fn now(&self) -> f64 {
        Engine::now(self)
    }
    fn len(&self) -> usize {
        Engine::len(self)
    }
    fn counters(&self) -> Counters {
        Engine::counters(self)
    }
    fn dissipated(&self) -> f64 {
        Engine::dissipated(self)
    }
    fn kinetic_energy_running(&self) -> f64 {
        Engine::kinetic_energy_running(self)
    }
    fn kinetic_energy_and_momentum(&self) -> (f64, Vec2) {
        Engine::kinetic_energy_and_momentum(self)
    }
    fn derived(&self, config: &Config) -> Derived {
        Engine::derived(self, config)
    }
    fn state(&self) -> StateView<'_> {
        Engine::state(self)
    }
    fn idle(&self) -> bool {
        Engine::idle(self)
    }
    fn closest_pair(&self) -> (f64, u32, u32) {
        Engine::closest_pair(self)
    }
}

/// The simulation state and its scheduler.
#[derive(Debug, Clone)]
pub struct Engine {
    bx: PeriodicBox,
    sigma: f64,
    sigma2: f64,
    mass: f64,
    law: Law,
    n: usize,
    now: f64,
    disks: Shared<Disk>,
    // Each disk filed under its cell coordinates, unwrapped, in its reference frame.
    cells: CellGrid,
    // How far past its cell's edges a disk flies before it is filed in the next cell.
    margin: f64,
    // The narrowest cells a review of the grid may choose: those of the packing fraction.
    base_width: f64,
    // Cells scanned and disks found in them since the grid's last review, and the
    // collision count of the next review.
    scanned: (u64, u64),
    next_review: u64,
    // Whether events request the queue runner-up's lines (large systems only).
    look_ahead: bool,
    // Each disk's next crossing step, as `encode_step` writes it (kept by
    // `schedule_disk`, read by `cross` and `prefetch_crossing`).
    steps: Shared<u8>,
    // Tangent passes in force (almost always none).
    skips: Vec<Skip>,
    // Buffers for the members of crowded cells a scan gathers, kept so that a scan does
    // not allocate (two: a collision gathers two neighbourhoods at once).
    crowded: [Vec<u32>; 2],
    queue: EventQueue,
    counters: Counters,
    kinetic: f64,
    dissipated: f64,
    // Set for a lane of the parallel engine: where its events route their disks' queue
    // entries and find the tangent passes (`crate::engine::parallel`).
    part: Option<Box<Part>>,
    // The threads `plan_all` plans on.
    plan_threads: usize,
}

/// Disks from which [`Engine::plan_all`] uses more than one thread (below, a thread
/// costs more than it saves).
const PLAN_ON_THREADS_FROM: usize = 1 << 16;

/// Disks a thread of [`Engine::plan_all`] plans before they are filed: its buffer holds
/// this many plans (1.3 MB), whatever N.
const PLAN_BLOCK: usize = 1 << 15;

/// A block's plans: each disk's best collision, next crossing time and step; and the
/// cells scanned and disks found.
struct Plans {
    plans: Vec<(Prediction, f64, u8)>,
    scanned: (u64, u64),
}

impl Engine {
    /// An engine at t = 0 for a validated config and its initial state.
    pub fn new(config: &Config, init: &InitialState) -> Self {
        let mut e = Self::unplanned(config, init);
        e.plan_all();
        e
    }

    /// [`Engine::new`] with every disk filed but none planned yet: [`Engine::plan_all`]
    /// must come before the first event (so that the plans can be made on the threads
    /// the run will have).
    pub fn unplanned(config: &Config, init: &InitialState) -> Self {
        let disks = crate::engine::memory::collected(
            init.pos.len(),
            init.pos.iter().zip(&init.vel).map(|(p, v)| Disk {
                state: DiskState {
                    x: p.x,
                    y: p.y,
                    vx: v.x,
                    vy: v.y,
                    t: 0.0,
                    count: 0,
                },
                next: Prediction::NONE,
            }),
        );
        Self::from_records(config, disks, 0.0, 0, 0.0)
    }

    /// An engine that continues from `disks` (reference states, by id) at time `now`,
    /// after `collisions` collisions that dissipated `dissipated`. Because every pair is
    /// predicted from the reference states alone ([`crate::physics::collision::predict_pair`]), it
    /// executes exactly the collisions an engine that got there by itself would have
    /// executed next.
    pub fn from_state(
        config: &Config,
        disks: Vec<DiskState>,
        now: f64,
        collisions: u64,
        dissipated: f64,
    ) -> Self {
        let mut e = Self::unplanned_from_state(config, disks, now, collisions, dissipated);
        e.plan_all();
        e
    }

    /// [`Engine::from_state`] with every disk filed but none planned yet (see
    /// [`Engine::unplanned`]).
    pub fn unplanned_from_state(
        config: &Config,
        disks: Vec<DiskState>,
        now: f64,
        collisions: u64,
        dissipated: f64,
    ) -> Self {
        let disks = crate::engine::memory::collected(
            disks.len(),
            disks.into_iter().map(|state| Disk {
                state,
                next: Prediction::NONE,
            }),
        );
        Self::from_records(config, disks, now, collisions, dissipated)
    }

    /// An engine over `disks`, each filed in the grid, none planned.
    fn from_records(
        config: &Config,
        disks: Vec<Disk>,
        now: f64,
        collisions: u64,
        dissipated: f64,
    ) -> Self {
        let n = disks.len();
        let l = crate::physics::theory::box_length(n as u64, config.eta, config.sigma);
        let cells = engine_grid(n, l, config.eta, config.sigma);
        let mut e = Engine {
            bx: PeriodicBox { l },
            sigma: config.sigma,
            sigma2: config.sigma * config.sigma,
            mass: config.mass,
            law: config.restitution,
            n,
            now,
            disks: Shared::new(disks),
            margin: crossing_margin(cells.width, config.sigma, cells.nc),
            base_width: cells.width,
            cells,
            scanned: (0, 0),
            next_review: collisions + review_window(n),
            steps: Shared::new(crate::engine::memory::filled(n, 0)),
            look_ahead: n >= LOOK_AHEAD_MIN_DISKS,
            skips: Vec::new(),
            crowded: Default::default(),
            queue: EventQueue::new(n + 2),
            counters: Counters {
                collisions,
                ..Counters::default()
            },
            kinetic: 0.0,
            dissipated,
            part: None,
            plan_threads: 1,
        };
        e.kinetic = e.kinetic_energy();
        e.file_all();
        e
    }

    /// The threads on which the engine plans every disk afresh, at its start
    /// ([`Engine::plan_all`]) and after a grid review (1: on the calling thread). The
    /// plans are the same on any number.
    pub fn set_plan_threads(&mut self, threads: usize) {
        self.plan_threads = threads.max(1);
    }

    /// Files every disk in the grid (empty).
    fn file_all(&mut self) {
        for i in 0..self.n {
            // Cell coordinates in the disk's reference frame (x_ref + drift, unwrapped),
            // where the crossing times are computed.
            let p = self.disks[i].state.position_at(self.now);
            let w = self.cells.width;
            let (cx, cy) = ((p.x / w).floor() as i32, (p.y / w).floor() as i32);
            self.cells.insert(i as u32, cx, cy);
        }
    }

    /// Plans every disk afresh ([`Engine::predict`]), on [`Engine::set_plan_threads`]
    /// threads for a large system: a disk's plan reads only the states, the grid and the
    /// tangent passes, none of which planning changes, so each thread plans a block of
    /// disks into a buffer and the blocks are then filed in order, exactly as one thread
    /// would have filed them.
    pub fn plan_all(&mut self) {
        let threads = self.plan_threads;
        if threads < 2 || self.n < PLAN_ON_THREADS_FROM {
            for i in 0..self.n {
                self.predict(i);
            }
            return;
        }
        let mut start = 0;
        while start < self.n {
            let blocks: Vec<std::ops::Range<usize>> = (0..threads)
                .map(|k| {
                    let a = (start + k * PLAN_BLOCK).min(self.n);
                    a..(a + PLAN_BLOCK).min(self.n)
                })
                .filter(|r| !r.is_empty())
                .collect();
            let this = &*self;
            let planned: Vec<Plans> = std::thread::scope(|s| {
                let handles: Vec<_> = blocks
                    .iter()
                    .map(|r| s.spawn(move || this.plans(r.clone())))
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                    .collect()
            });
            for (r, p) in blocks.iter().zip(planned) {
                self.scanned.0 += p.scanned.0;
                self.scanned.1 += p.scanned.1;
                for (i, (next, crossing_t, step)) in r.clone().zip(p.plans) {
                    self.disks[i].next = next;
                    self.steps[i] = step;
                    self.file_entry(i, next.t.min(crossing_t));
                }
            }
            start = blocks.last().map_or(self.n, |r| r.end);
        }
    }

    /// The plans of the disks `range` (each disk's best collision, next crossing time
    /// and step, as [`Engine::predict`] makes them) and the cells scanned and disks
    /// found, without filing them. The steps are `predict`'s (`block`, `scan_cells`,
    /// `schedule_disk`) on `&self`; the test `plans_on_threads_are_the_plans_of_one`
    /// holds the two equal, bit for bit.
    fn plans(&self, range: std::ops::Range<usize>) -> Plans {
        let mut out = Plans {
            plans: Vec::with_capacity(range.len()),
            scanned: (0, 0),
        };
        let mut crowded = Vec::new();
        for i in range {
            let (cells, k) = self.block(i);
            let mut found = Gathered::with_buffer(crowded);
            self.gather(&cells[..k], &mut found);
            out.scanned.0 += found.cells as u64;
            out.scanned.1 += (found.len + found.crowded.len()) as u64;
            let mut next = Prediction::NONE;
            self.improve(i, &found.ids[..found.len], &mut next);
            if !found.crowded.is_empty() {
                self.improve(i, &found.crowded, &mut next);
            }
            crowded = found.crowded;
            let (crossing_t, step) = self.next_crossing(i);
            out.plans.push((next, crossing_t, step));
        }
        out
    }

    /// Reviews the cell width after every `review_window` collisions: a grid whose scans
    /// find far fewer than [`SCAN_OCCUPANCY`] disks per cell (a dilute gas, or one whose
    /// clusters have dissolved) is rebuilt wider, w′ = w·√(occupancy target / seen), and
    /// one whose scans find more narrows back, never below the packing fraction's width
    /// ([`cell_target`]), nor above [`WIDEST_CELL`] diameters. Wider cells mean fewer
    /// crossings and more pairs per scan; in a dilute gas the crossings dominate.
    ///
    /// The decision reads only counters, so a run takes it at the same collisions every
    /// time; and since every pair is predicted from the two reference states alone
    /// ([`crate::physics::collision::predict_pair`]), re-filing and re-planning every disk changes
    /// the work but not one collision.
    fn review_grid(&mut self) {
        self.next_review = self.counters.collisions + review_window(self.n);
        let (cells, found) = std::mem::take(&mut self.scanned);
        if cells == 0 {
            return;
        }
        let seen = (found as f64 / cells as f64).max(1e-3);
        let w = self.cells.width;
        let widest = (WIDEST_CELL * self.sigma).max(self.base_width);
        let wanted = (w * (SCAN_OCCUPANCY / seen).sqrt()).clamp(self.base_width, widest);
        if (wanted / w - 1.0).abs() < REVIEW_HYSTERESIS {
            return;
        }
        let l = self.bx.l;
        let nc = CellGrid::cells_per_side(l, capped_width(l, wanted), min_cell_width(self.sigma));
        if nc == self.cells.nc {
            return;
        }
        // The old grid goes first, so that the two never hold memory at once.
        self.cells = CellGrid::new(0, l, l, l);
        self.cells = grid_of_width(self.n, l, wanted, self.sigma);
        self.margin = crossing_margin(self.cells.width, self.sigma, self.cells.nc);
        self.counters.regrids += 1;
        self.file_all();
        self.plan_all();
    }

    /// Current simulated time.
    pub fn now(&self) -> f64 {
        self.now
    }

    /// Number of disks.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no disks (never, for a validated config).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The periodic box.
    pub fn periodic_box(&self) -> PeriodicBox {
        self.bx
    }

    /// Cell columns of its grid (as many as rows).
    pub fn columns(&self) -> u32 {
        self.cells.nc
    }

    /// Work counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Energy dissipated so far (running sum of the collision losses).
    pub fn dissipated(&self) -> f64 {
        self.dissipated
    }

    /// Kinetic energy tracked incrementally (initial value minus the losses); cheap.
    pub fn kinetic_energy_running(&self) -> f64 {
        self.kinetic
    }

    /// Kinetic energy Σ ½ m v², summed afresh.
    pub fn kinetic_energy(&self) -> f64 {
        self.kinetic_energy_and_momentum().0
    }

    /// Total momentum Σ m v.
    pub fn momentum(&self) -> Vec2 {
        self.kinetic_energy_and_momentum().1
    }

    /// [`kinetic_energy`](Self::kinetic_energy) and [`momentum`](Self::momentum) in one
    /// pass over the disks (the energy samples need both).
    pub fn kinetic_energy_and_momentum(&self) -> (f64, Vec2) {
        let (mut s, mut p) = (0.0, Vec2::ZERO);
        for d in self.disks.as_slice() {
            s += d.state.vx * d.state.vx + d.state.vy * d.state.vy;
            p += d.state.velocity();
        }
        (0.5 * self.mass * s, p * self.mass)
    }

    /// Derived parameters.
    pub fn derived(&self, config: &Config) -> Derived {
        Derived {
            box_length: self.bx.l,
            number_density: self.n as f64 / (self.bx.l * self.bx.l),
            g2: crate::physics::theory::g2_contact(config.eta),
            cells_per_side: self.cells.nc,
            resumed_from: None,
        }
    }

    /// Borrowed view of the full state.
    pub fn state(&self) -> StateView<'_> {
        StateView::new(
            self.now,
            self.bx.l,
            self.counters.collisions,
            self.disks.as_slice(),
        )
    }

    /// Whether no disk has any event left (all at rest): only scheduled events remain.
    /// O(N); for the driver's occasional look.
    pub fn idle(&self) -> bool {
        (0..self.n).all(|i| self.queue.time(i) == f64::INFINITY)
    }

    /// Schedules (or, with +∞, cancels) a non-disk event.
    pub fn schedule(&mut self, what: Scheduled, t: f64) {
        debug_assert!(t >= self.now);
        let slot = match what {
            Scheduled::Sample => self.n,
            Scheduled::Stop => self.n + 1,
        };
        self.queue.set(slot, t);
    }

    /// Runs events until one worth reporting: a collision, a scheduled event, or the end.
    pub fn next_event(&mut self) -> Event {
        loop {
            let (slot, t) = self.queue.peek();
            if t == f64::INFINITY {
                return Event::Exhausted;
            }
            debug_assert!(t >= self.now, "event at {t} before now {}", self.now);
            self.now = t;
            self.counters.events += 1;
            if slot >= self.n {
                self.queue.clear(slot);
                return Event::Scheduled(if slot == self.n {
                    Scheduled::Sample
                } else {
                    Scheduled::Stop
                });
            }
            if let Some(ev) = self.disk_event(slot) {
                if self.counters.collisions >= self.next_review {
                    self.review_grid();
                }
                return Event::Collision(ev);
            }
        }
    }

    /// Runs disk `i`'s event, due now: its collision if still valid (returned), else its
    /// fresh plan, or its cell crossing.
    #[inline]
    fn disk_event(&mut self, i: usize) -> Option<CollisionEvent> {
        let t = self.now;
        // Whatever the event, it ends by rescheduling slot i; if it is a crossing, it
        // reads the cells around the crossing.
        self.queue.prefetch(i);
        self.prefetch_crossing(i);
        if self.look_ahead {
            // The event after this one is most likely the runner-up's: the lines its
            // start reads (cell coordinates, crossing step, record) are requested
            // now, by address alone, so that nothing here waits for them.
            let r = self.queue.runner_up();
            if r < self.n {
                self.cells.prefetch_coords(r as u32);
                prefetch(&self.steps[r]);
                prefetch(&self.disks[r]);
            }
        }
        let next = self.disks[i].next;
        if next.t != t {
            self.cross(i);
            return None;
        }
        // The collision (it wins a tie with the crossing). Whether it is still valid or
        // not, disk i is planned afresh from its 3 × 3 block: those cells load while the
        // partner's record does. (The plan computes the block again: a collision may
        // re-file the disk in a neighbouring cell.)
        let j = next.partner as usize;
        self.queue.prefetch(j);
        prefetch(&self.disks[j]);
        self.cells.prefetch_coords(j as u32);
        let (block, k) = self.block(i);
        for &c in &block[..k] {
            self.cells.prefetch_cell(c);
        }
        // A valid partner is filed within two cells (it touches disk i now), so one
        // filed farther has collided since, whatever its count says; the parallel engine
        // relies on this to leave the records of far disks unread.
        if !self.cells.within(i as u32, j as u32, PARTNER_REACH)
            || self.disks[j].state.count != next.partner_count
        {
            self.counters.invalidated += 1;
            self.predict(i);
            return None;
        }
        if let Some(ev) = self.collide(i, j) {
            return Some(ev);
        }
        // Not approaching after all (a tangent pass, or round-off at grazing incidence):
        // the prediction is a function of the two states, so drop this pair until one of
        // them changes, or it would come straight back.
        self.pass_tangent(i, j);
        None
    }

    /// Drops the pair (i, j) until one of the two collides (see [`Skip`]) and plans disk
    /// `i` afresh.
    fn pass_tangent(&mut self, i: usize, j: usize) {
        let skip = Skip {
            i: i as u32,
            i_count: self.disks[i].state.count,
            j: j as u32,
            j_count: self.disks[j].state.count,
        };
        match self.part.as_deref_mut() {
            None => {
                let disks = &self.disks;
                self.skips.retain(|s| {
                    disks[s.i as usize].state.count == s.i_count
                        && disks[s.j as usize].state.count == s.j_count
                });
                self.skips.push(skip);
            }
            Some(part) => part.pass_tangent(skip),
        }
        self.predict(i);
    }

    /// Moves disk `i` into the neighbouring cell it is crossing into, then updates its
    /// plan: the kept collision (if its partner has not collided since) against the disks
    /// of the three cells that just became neighbours.
    fn cross(&mut self, i: usize) {
        debug_assert_eq!(self.next_crossing(i), (self.now, self.steps[i]));
        let (dx, dy) = decode_step(self.steps[i]);
        let (cx, cy) = self.cells.coords(i as u32);
        let (cx, cy) = (cx + dx, cy + dy);
        self.counters.crossings += 1;
        self.cells.move_to(i as u32, cx, cy);
        let mut next = self.disks[i].next;
        // The kept collision stands if its partner has not collided since and is filed
        // near (see [`KEPT_REACH`]).
        let kept_valid = next.t == f64::INFINITY
            || (self.cells.within(i as u32, next.partner, KEPT_REACH)
                && self.disks[next.partner as usize].state.count == next.partner_count);
        if !kept_valid || self.cells.nc < 4 {
            self.predict(i);
            return;
        }
        // The new row or column of neighbour cells, one further in the crossing
        // direction: (cx + dx + k·|dy|, cy + dy + k·|dx|) for k = −1, 0, 1.
        let g = &self.cells;
        let (ax, ay) = (dy.abs(), dx.abs());
        let cells: [u32; 3] = std::array::from_fn(|k| {
            let k = k as i32 - 1;
            g.index(cx + dx + k * ax, cy + dy + k * ay)
        });
        self.scan_cells(i, &cells, &mut next);
        self.schedule_disk(i, next);
    }

    /// Requests the cell records that disk `i`'s next crossing, if its event is one, will
    /// read: the cell it leaves, the one it enters, and the row beyond. They depend only
    /// on its cell coordinates and stored step, not on its record, so their loads overlap
    /// with the record's.
    #[inline]
    fn prefetch_crossing(&self, i: usize) {
        let g = &self.cells;
        let (cx, cy) = g.coords(i as u32);
        let (dx, dy) = decode_step(self.steps[i]);
        let (ax, ay) = (dy.abs(), dx.abs());
        g.prefetch_cell(g.index(cx, cy));
        for k in -1..=1 {
            g.prefetch_cell(g.index(cx + 2 * dx + k * ax, cy + 2 * dy + k * ay));
        }
        g.prefetch_cell(g.index(cx + dx, cy + dy));
    }

    fn collide(&mut self, i: usize, j: usize) -> Option<CollisionEvent> {
        // Reported and applied with the lower id first, whichever disk's plan held the
        // event (the rule is symmetric to the bit, the record's orientation is not).
        let (i, j) = (i.min(j), i.max(j));
        let t = self.now;
        let (mut a, mut b) = (self.disks[i].state, self.disks[j].state);
        let before = [a, b];
        let (vi, vj) = (a.velocity(), b.velocity());
        let hit = collide(&mut a, &mut b, t, &self.bx, &self.law)?;
        self.disks[i].state = a;
        self.disks[j].state = b;
        for (k, d) in [(i, a), (j, b)] {
            let (cx, cy) = (self.cells.coord(d.x), self.cells.coord(d.y));
            self.cells.move_to(k as u32, cx, cy);
        }
        let loss = energy_loss(hit.g, hit.eps, self.mass);
        self.kinetic -= loss;
        self.dissipated += loss;
        let index = self.counters.collisions;
        self.counters.collisions += 1;
        self.predict_two(i, j);
        Some(CollisionEvent {
            index,
            t,
            i: i as u32,
            j: j as u32,
            g: hit.g,
            eps: hit.eps,
            loss,
            normal: hit.normal,
            vi_before: vi,
            vj_before: vj,
            vi_after: hit.v1,
            vj_after: hit.v2,
            before,
        })
    }

    /// Plans disk `i` afresh from now on: its best collision with the disks of the 3 × 3
    /// neighbouring cells and its next crossing; files the earlier in its queue slot.
    fn predict(&mut self, i: usize) {
        let (cells, k) = self.block(i);
        let mut next = Prediction::NONE;
        self.scan_cells(i, &cells[..k], &mut next);
        self.schedule_disk(i, next);
    }

    /// [`predict`](Self::predict) for the two disks of a collision, interleaved: both
    /// neighbourhoods are gathered and requested from memory before either is scanned,
    /// so that their loads overlap.
    fn predict_two(&mut self, i: usize, j: usize) {
        let (ci, ki) = self.block(i);
        let (cj, kj) = self.block(j);
        let mut found_i = Gathered::with_buffer(std::mem::take(&mut self.crowded[0]));
        let mut found_j = Gathered::with_buffer(std::mem::take(&mut self.crowded[1]));
        self.gather(&ci[..ki], &mut found_i);
        self.gather(&cj[..kj], &mut found_j);
        let (mut next_i, mut next_j) = (Prediction::NONE, Prediction::NONE);
        self.improve_gathered(i, &found_i, &mut next_i);
        self.improve_gathered(j, &found_j, &mut next_j);
        self.schedule_disk(i, next_i);
        self.schedule_disk(j, next_j);
        self.crowded = [found_i.crowded, found_j.crowded];
    }

    /// Stores disk `i`'s best collision and files the earlier of it and the next
    /// crossing in the disk's queue slot.
    #[inline]
    fn schedule_disk(&mut self, i: usize, next: Prediction) {
        self.disks[i].next = next;
        let (crossing_t, step) = self.next_crossing(i);
        self.steps[i] = step;
        self.file_entry(i, next.t.min(crossing_t));
    }

    /// Sets disk `i`'s queue entry to `t` (through the lane's part in the parallel
    /// engine).
    #[inline]
    fn file_entry(&mut self, i: usize, t: f64) {
        match self.part.as_deref_mut() {
            None => self.queue.set(i, t),
            Some(part) => part.route(&mut self.queue, &self.cells, i, t),
        }
    }

    /// The cells of disk `i`'s 3 × 3 block, each once (fewer than 9 when the grid has
    /// fewer than three cells per side), and how many there are.
    #[inline]
    fn block(&self, i: usize) -> ([u32; 9], usize) {
        let g = &self.cells;
        let (cx, cy) = g.coords(i as u32);
        if g.nc < 3 {
            let mut cells = [u32::MAX; 9];
            let mut k = 0;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let c = g.index(cx + dx, cy + dy);
                    if !cells[..k].contains(&c) {
                        cells[k] = c;
                        k += 1;
                    }
                }
            }
            return (cells, k);
        }
        let xs = [g.wrap(cx - 1), g.wrap(cx), g.wrap(cx + 1)];
        let ys = [g.wrap(cy - 1), g.wrap(cy), g.wrap(cy + 1)];
        (
            std::array::from_fn(|k| g.index_wrapped(xs[k % 3], ys[k / 3])),
            9,
        )
    }

    /// Disk `i`'s next cell crossing: its time (never before now) and the step (dx, dy)
    /// to the cell it is filed in next, as [`encode_step`] writes it; from its reference
    /// frame, where cell (cx, cy) spans [cx·w − m, (cx + 1)·w + m] along x (m the
    /// [`crossing_margin`]), and alike along y. Written as selections ([`select`]): a
    /// velocity's sign, and which boundary comes first, are data a branch predictor
    /// cannot guess.
    #[inline]
    fn next_crossing(&self, i: usize) -> (f64, u8) {
        let d = &self.disks[i].state;
        let (w, m) = (self.cells.width, self.margin);
        let (ix, iy) = self.cells.coords(i as u32);
        // Time to the boundary ahead along one axis; +∞ at rest along it.
        let cross = |r: f64, v: f64, c: i32| -> f64 {
            let edge = select(v > 0.0, (c + 1) as f64 * w + m, c as f64 * w - m);
            let t = d.t + (edge - r) / v;
            let t = if t < self.now { self.now } else { t };
            if v == 0.0 {
                f64::INFINITY
            } else {
                t
            }
        };
        let (tx, ty) = (cross(d.x, d.vx, ix), cross(d.y, d.vy, iy));
        let along_y = ty < tx;
        let t = select(along_y, ty, tx);
        // The step's sign: − unless the velocity along its axis is positive.
        let negative = select(along_y, d.vy, d.vx) <= 0.0;
        (t, encode_step(along_y, negative))
    }

    /// Improves `next` with disk `i`'s collisions with the disks filed in `cells`.
    #[inline]
    fn scan_cells(&mut self, i: usize, cells: &[u32], next: &mut Prediction) {
        let mut found = Gathered::with_buffer(std::mem::take(&mut self.crowded[0]));
        self.gather(cells, &mut found);
        self.improve_gathered(i, &found, next);
        self.crowded[0] = found.crowded;
    }

    /// Collects the disks filed in `cells` (a fixed copy per cell, see
    /// [`CellGrid::gather`]) and requests their records from memory all at once, so
    /// that the loads overlap instead of following one another.
    #[inline]
    fn gather(&self, cells: &[u32], out: &mut Gathered) {
        debug_assert!(cells.len() <= 9);
        let mut k = 0;
        let last = self.disks.len() - 1;
        for &c in cells {
            let start = k;
            k = self.cells.gather(c, &mut out.ids, k, &mut out.crowded);
            // All the record's slots, a fixed count (how many the cell holds is data a
            // branch predictor cannot guess); an empty slot's request goes to the last
            // disk's record, which stays in cache.
            for &j in &out.ids[start..start + crate::engine::cells::INLINE] {
                prefetch(&self.disks[(j as usize).min(last)]);
            }
        }
        out.len = k;
        out.cells = cells.len();
        for &j in &out.crowded {
            prefetch(&self.disks[j as usize]);
        }
    }

    #[inline]
    fn improve_gathered(&mut self, i: usize, found: &Gathered, next: &mut Prediction) {
        self.scanned.0 += found.cells as u64;
        self.scanned.1 += (found.len + found.crowded.len()) as u64;
        self.improve(i, &found.ids[..found.len], next);
        if !found.crowded.is_empty() {
            self.improve(i, &found.crowded, next);
        }
    }

    /// Improves `next` with disk `i`'s collisions with the disks `others` (disk `i` itself
    /// among them is never a partner: its time is +∞). The result does not depend on
    /// their order: equal times go to the lower partner id. Pairs are computed two at a
    /// time ([`pair_contact_times2`]) and their earliest kept without a branch per pair
    /// ([`Earliest`]).
    #[inline]
    fn improve(&self, i: usize, others: &[u32], next: &mut Prediction) {
        let now = self.now;
        let di = &self.disks[i].state;
        let (bx, sigma2) = (self.bx, self.sigma2);
        let mut pairs = others.chunks_exact(2);
        // The pairs go through a running two-lane minimum, and only its winner through
        // `consider`; a tangent pass in force (almost never) counts as never.
        let unless_skipped = |j: u32, t: f64| if self.skipped(i, j) { f64::INFINITY } else { t };
        let mut earliest = Earliest::new();
        for js in &mut pairs {
            let (j0, j1) = (js[0], js[1]);
            let t = pair_contact_times2(
                di,
                [
                    &self.disks[j0 as usize].state,
                    &self.disks[j1 as usize].state,
                ],
                &bx,
                sigma2,
                now,
            );
            let t = [unless_skipped(j0, t[0]), unless_skipped(j1, t[1])];
            earliest.offer(t, [j0, j1], now);
        }
        for &j in pairs.remainder() {
            let t = pair_contact_time(di, &self.disks[j as usize].state, &bx, sigma2, now);
            earliest.offer([unless_skipped(j, t), f64::INFINITY], [j, u32::MAX], now);
        }
        let (t, j) = earliest.winner();
        self.consider(i, j, t, next);
    }

    /// Keeps the pair (i, j), due at `t`, in `next` if it is earlier (or as early and
    /// `j` the lower id) and not a tangent pass in force.
    #[inline(always)]
    fn consider(&self, i: usize, j: u32, t: f64, next: &mut Prediction) {
        // Never in the past (a safety net for round-off: the pair would have been found
        // touching earlier). +∞ (never) loses every comparison below.
        let t = if t < self.now { self.now } else { t };
        // Whether the pair wins is data a branch predictor cannot guess: the decision is
        // computed without short-circuits and applied as selections (conditional moves).
        let tie = (t == next.t) & (t != f64::INFINITY) & (j < next.partner);
        let take = ((t < next.t) | tie) & !self.skipped(i, j);
        // Partner u32::MAX (no pair) is never taken; its count is not used.
        // (The record read for no pair is disk i's own: in the parallel engine another
        // lane may be writing any other.)
        let k = if (j as usize) < self.n { j as usize } else { i };
        let count = self.disks[k].state.count;
        next.t = select(take, t, next.t);
        next.partner = std::hint::select_unpredictable(take, j, next.partner);
        next.partner_count = std::hint::select_unpredictable(take, count, next.partner_count);
    }

    /// Whether the pair (i, j) is a tangent pass still in force.
    #[inline]
    fn skipped(&self, i: usize, j: u32) -> bool {
        if let Some(part) = self.part.as_deref() {
            return part.skipped(i as u32, j, |k| self.disks[k as usize].state.count);
        }
        !self.skips.is_empty()
            && self.skips.iter().any(|s| {
                s.i as usize == i
                    && s.j == j
                    && self.disks[i].state.count == s.i_count
                    && self.disks[j as usize].state.count == s.j_count
            })
    }

    /// Smallest centre distance over all pairs, by brute force over the cells (for checks):
    /// returns (distance, i, j).
    pub fn closest_pair(&self) -> (f64, u32, u32) {
        let mut best = (f64::INFINITY, 0, 0);
        let st = self.state();
        let pos: Vec<Vec2> = (0..self.n).map(|i| st.position(i)).collect();
        let grid_check = |i: usize, j: u32, best: &mut (f64, u32, u32)| {
            if (j as usize) > i {
                let d = self.bx.separation(pos[i], pos[j as usize]).length();
                if d < best.0 {
                    *best = (d, i as u32, j);
                }
            }
        };
        // Re-file every disk by its current position: a check must not trust the cells.
        let mut grid = CellGrid::new(self.n, self.bx.l, self.cells.width, self.cells.width);
        for (i, p) in pos.iter().enumerate() {
            grid.insert(i as u32, grid.coord(p.x), grid.coord(p.y));
        }
        for (i, p) in pos.iter().enumerate() {
            grid.for_each_neighbour(grid.coord(p.x), grid.coord(p.y), |j| {
                grid_check(i, j, &mut best)
            });
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Disk 0 runs along y = 10 past disk 1, exactly one diameter above that line (a
    /// tangent contact at t = 5), towards disk 2 (contact at t = 6); cells are 2.5 wide,
    /// so disk 0 sees both from t ≈ 3.7 on.
    fn grazing_then_head_on() -> Engine {
        let l: f64 = 20.0;
        let config = Config {
            n: 3,
            eta: 3.0 * std::f64::consts::PI / (4.0 * l * l),
            restitution: Law::Elastic,
            ..Config::default()
        };
        let at_rest = |x: f64, y: f64| DiskState {
            x,
            y,
            vx: 0.0,
            vy: 0.0,
            t: 0.0,
            count: 0,
        };
        let disks = vec![
            DiskState {
                vx: 1.0,
                ..at_rest(2.0, 10.0)
            },
            at_rest(7.0, 11.0),
            at_rest(9.0, 10.0),
        ];
        Engine::from_state(&config, disks, 0.0, 0, 0.0)
    }

    /// The look-ahead only requests lines: an engine with it and one without execute the
    /// same collisions, to the bit.
    #[test]
    fn the_look_ahead_changes_no_collision() {
        let config = Config {
            n: LOOK_AHEAD_MIN_DISKS as u64,
            eta: 0.1,
            ..Config::default()
        };
        let init = crate::run::init::initial_state(&config).unwrap();
        let mut with = Engine::new(&config, &init);
        let mut without = with.clone();
        assert!(with.look_ahead);
        without.look_ahead = false;
        for _ in 0..20_000 {
            assert_eq!(with.next_event(), without.next_event());
        }
        assert_eq!(with.counters(), without.counters());
        assert!(with.counters().collisions >= 20_000);
    }

    #[test]
    fn a_dropped_tangent_pass_leaves_the_next_partner_planned() {
        let mut e = grazing_then_head_on();
        let plan = |e: &Engine| (e.disks[0].next.t, e.disks[0].next.partner);
        e.schedule(Scheduled::Stop, 4.0);
        assert_eq!(e.next_event(), Event::Scheduled(Scheduled::Stop));
        assert_eq!(plan(&e), (5.0, 1));
        e.schedule(Scheduled::Stop, 5.5);
        assert_eq!(e.next_event(), Event::Scheduled(Scheduled::Stop));
        assert_eq!(e.counters().collisions, 0);
        // The pair (0, 1) is skipped until one of them collides; disk 0's plan is then
        // its next pair, not nothing.
        assert_eq!(plan(&e), (6.0, 2));
        match e.next_event() {
            Event::Collision(c) => assert_eq!((c.t, c.i, c.j), (6.0, 0, 2)),
            other => panic!("expected the head-on collision, got {other:?}"),
        }
    }

    /// Plans made on several threads are those of one: every disk's plan, step and queue
    /// entry and the scan counts, to the bit, and the events that follow. N is past
    /// [`PLAN_ON_THREADS_FROM`] and more than two threads' blocks, so the planning takes
    /// two rounds, the last block short.
    #[test]
    fn plans_on_threads_are_the_plans_of_one() {
        let config = Config {
            n: 2 * PLAN_BLOCK as u64 + 4321,
            eta: 0.2,
            seed: 7,
            ..Config::default()
        };
        assert!(config.n as usize > PLAN_ON_THREADS_FROM);
        let init = crate::run::init::initial_state(&config).unwrap();
        let one = Engine::new(&config, &init);
        for threads in [2, 3] {
            let mut many = Engine::unplanned(&config, &init);
            many.set_plan_threads(threads);
            many.plan_all();
            assert_eq!(many.scanned, one.scanned, "{threads} threads");
            for i in 0..one.n {
                let (a, b) = (&one.disks[i].next, &many.disks[i].next);
                assert_eq!(
                    (
                        a.t.to_bits(),
                        a.partner,
                        a.partner_count,
                        one.steps[i],
                        one.queue.time(i).to_bits()
                    ),
                    (
                        b.t.to_bits(),
                        b.partner,
                        b.partner_count,
                        many.steps[i],
                        many.queue.time(i).to_bits()
                    ),
                    "disk {i}, {threads} threads"
                );
            }
            let mut serial = one.clone();
            for _ in 0..20_000 {
                assert_eq!(serial.next_event(), many.next_event(), "{threads} threads");
            }
        }
    }
}
