//! What observers see: each executed collision with its before/after state, each energy
//! sample, each snapshot, the start and the end of the run. Observers are read-only; the
//! MCAP recorder and the progress display are two of them.

use crate::collision::DiskState;
use crate::config::Config;
use crate::engine::Disk;
use crate::error::Result;
use crate::geometry::Vec2;

/// One executed collision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionEvent {
    /// 0-based index of this collision in the run.
    pub index: u64,
    /// Simulated time.
    pub t: f64,
    /// First disk.
    pub i: u32,
    /// Second disk.
    pub j: u32,
    /// Impact speed g = −(v_ij·ê_ij) > 0.
    pub g: f64,
    /// Coefficient of restitution applied.
    pub eps: f64,
    /// Kinetic energy lost, ¼ m (1 − ε²) g².
    pub loss: f64,
    /// Unit vector from j to i at contact.
    pub normal: Vec2,
    /// Velocity of i before.
    pub vi_before: Vec2,
    /// Velocity of j before.
    pub vj_before: Vec2,
    /// Velocity of i after.
    pub vi_after: Vec2,
    /// Velocity of j after.
    pub vj_after: Vec2,
}

/// A sample of the global quantities.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnergySample {
    /// Simulated time.
    pub t: f64,
    /// Which grid the sample belongs to: `start`, `linear`, `log`, `both` or `end`.
    pub grid: String,
    /// Kinetic temperature T = Σ m v² / (2N), summed afresh.
    pub temperature: f64,
    /// Total kinetic energy Σ ½ m v², summed afresh.
    pub kinetic_energy: f64,
    /// Collisions so far, C.
    pub collisions: u64,
    /// Collisions per particle, 2C/N.
    pub collisions_per_particle: f64,
    /// Energy dissipated so far: the running sum of ¼ m (1 − ε²) g² over collisions.
    pub dissipated: f64,
    /// Total momentum Σ m v.
    pub momentum: [f64; 2],
    /// Events executed so far (collisions, cell crossings, invalidated predictions, samples).
    pub events: u64,
}

/// The engine's full state at one instant, borrowed.
#[derive(Debug, Clone, Copy)]
pub struct StateView<'a> {
    /// Current simulated time.
    pub now: f64,
    /// Box side.
    pub l: f64,
    /// Collisions so far.
    pub collisions: u64,
    /// The engine's records, which hold the reference states.
    disks: &'a [Disk],
}

impl<'a> StateView<'a> {
    /// A view of the engine's records.
    pub(crate) fn new(now: f64, l: f64, collisions: u64, disks: &'a [Disk]) -> Self {
        StateView {
            now,
            l,
            collisions,
            disks,
        }
    }

    /// Number of disks.
    pub fn len(&self) -> usize {
        self.disks.len()
    }

    /// Whether there are no disks.
    pub fn is_empty(&self) -> bool {
        self.disks.is_empty()
    }

    /// Disk `i`'s reference state: position at its own last collision time `t` (0 at the
    /// start), wrapped into [0, L); velocity; collision count.
    pub fn disk(&self, i: usize) -> &'a DiskState {
        self.disks[i].state()
    }

    /// Every disk's reference state, by id.
    pub fn disk_states(&self) -> Vec<DiskState> {
        self.disks.iter().map(|d| *d.state()).collect()
    }

    /// Position of disk `i` at the current time, wrapped into [0, L).
    pub fn position(&self, i: usize) -> Vec2 {
        let bx = crate::geometry::PeriodicBox { l: self.l };
        let p = self.disk(i).position_at(self.now);
        Vec2::new(bx.wrap(p.x), bx.wrap(p.y))
    }
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Reached `stop.until_cpp`.
    CollisionsPerParticle,
    /// Reached `stop.until_time`.
    Time,
    /// Temperature fell below `stop.t_floor`.
    TemperatureFloor,
    /// Hit `stop.wall_limit_s`.
    WallClock,
    /// Interrupted (Ctrl-C / SIGTERM).
    Interrupted,
    /// No event left to execute (e.g. all disks at rest).
    NoEvents,
    /// An observer failed (e.g. the disk is full); the run stopped there.
    ObserverError,
    /// Inelastic collapse: collisions pile up while simulated time stands still.
    InelasticCollapse,
    /// An invariant check failed (`granlog run --check-every`); see `checks.failure`.
    CheckFailed,
    /// The run never finished (killed, crashed, disk full); `granlog recover` closed its
    /// log with what was readable (see `recovered`).
    Recovered,
}

/// The end of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunEnd {
    /// Why it ended.
    pub stop_reason: StopReason,
    /// Final simulated time.
    pub t: f64,
    /// Collisions executed.
    pub collisions: u64,
    /// Events executed.
    pub events: u64,
    /// Cell crossings executed.
    pub cell_crossings: u64,
    /// Predicted collisions found stale and re-predicted.
    pub invalidated: u64,
    /// Final temperature.
    pub temperature: f64,
    /// Energy dissipated.
    pub dissipated: f64,
    /// Snapshots taken.
    pub snapshots: u64,
    /// Energy samples taken.
    pub samples: u64,
    /// The signal that interrupted the run (`SIGINT`, `SIGTERM`), if one did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal: Option<String>,
    /// What the invariant checks found, if they ran (`granlog run --check-every`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checks: Option<crate::check::CheckReport>,
    /// Set in a log closed by `granlog recover`: where it came from and what was lost.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovered: Option<Recovered>,
}

/// How a log was recovered from an unfinished one.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Recovered {
    /// The unfinished log.
    pub from: String,
    /// What the reader found wrong where the readable part ends ("" if only the
    /// footer was missing).
    pub damage: String,
}

/// Derived parameters of the run, fixed at the start.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Derived {
    /// Box side L.
    pub box_length: f64,
    /// Number density n = N/L².
    pub number_density: f64,
    /// Contact value g2(σ).
    pub g2: f64,
    /// Cells per side of the grid at the start (the engine may widen it later, see
    /// `Engine::review_grid`; the collisions do not depend on it).
    pub cells_per_side: u32,
    /// Set when the run continues another one (`granlog run --resume`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed_from: Option<ResumedFrom>,
}

/// Where a resumed run took over.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResumedFrom {
    /// The log it continues (file name as given).
    pub log: String,
    /// The snapshot of that log it starts from.
    pub snapshot: u64,
    /// Its time.
    pub time: f64,
    /// Collisions before it: the run index of this log's first collision record.
    pub collisions: u64,
}

/// A read-only observer of a run. All methods default to doing nothing.
pub trait Observer {
    /// Called once before the first event, with the initial state.
    fn start(&mut self, _config: &Config, _derived: &Derived, _state: &StateView) -> Result<()> {
        Ok(())
    }
    /// Called after each executed collision.
    fn collision(&mut self, _event: &CollisionEvent) -> Result<()> {
        Ok(())
    }
    /// Called for each energy sample.
    fn sample(&mut self, _sample: &EnergySample) -> Result<()> {
        Ok(())
    }
    /// Called at each snapshot mark; `index` counts snapshots from 0.
    fn snapshot(&mut self, _index: u64, _state: &StateView) -> Result<()> {
        Ok(())
    }
    /// Called once at the end.
    fn finish(&mut self, _end: &RunEnd) -> Result<()> {
        Ok(())
    }
    /// Something the person running the simulation should know (one line, without a
    /// trailing newline); it changes nothing in the run or its log.
    fn warning(&mut self, _message: &str) {}
}

/// No observer.
impl Observer for () {}

/// Two observers, called in order.
impl<A: Observer, B: Observer> Observer for (A, B) {
    fn start(&mut self, c: &Config, d: &Derived, s: &StateView) -> Result<()> {
        self.0.start(c, d, s)?;
        self.1.start(c, d, s)
    }
    #[inline]
    fn collision(&mut self, e: &CollisionEvent) -> Result<()> {
        self.0.collision(e)?;
        self.1.collision(e)
    }
    fn sample(&mut self, s: &EnergySample) -> Result<()> {
        self.0.sample(s)?;
        self.1.sample(s)
    }
    fn snapshot(&mut self, k: u64, s: &StateView) -> Result<()> {
        self.0.snapshot(k, s)?;
        self.1.snapshot(k, s)
    }
    fn finish(&mut self, e: &RunEnd) -> Result<()> {
        self.0.finish(e)?;
        self.1.finish(e)
    }
    fn warning(&mut self, message: &str) {
        self.0.warning(message);
        self.1.warning(message);
    }
}

impl<T: Observer + ?Sized> Observer for &mut T {
    fn start(&mut self, c: &Config, d: &Derived, s: &StateView) -> Result<()> {
        (**self).start(c, d, s)
    }
    #[inline]
    fn collision(&mut self, e: &CollisionEvent) -> Result<()> {
        (**self).collision(e)
    }
    fn sample(&mut self, s: &EnergySample) -> Result<()> {
        (**self).sample(s)
    }
    fn snapshot(&mut self, k: u64, s: &StateView) -> Result<()> {
        (**self).snapshot(k, s)
    }
    fn finish(&mut self, e: &RunEnd) -> Result<()> {
        (**self).finish(e)
    }
    fn warning(&mut self, message: &str) {
        (**self).warning(message)
    }
}
