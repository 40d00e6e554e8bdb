//! What the engine shows of itself: each executed collision with its before/after state
//! ([`CollisionEvent`]), a borrowed view of the whole state ([`StateView`]), and the run's
//! derived parameters ([`Derived`]). The observers of a run (`crate::run::observer`) see
//! the engine through these types alone. Uses the physics below it and the engine's
//! disk records.

use crate::engine::disk::Disk;
use crate::physics::collision::DiskState;
use crate::physics::geometry::Vec2;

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
    /// The reference states of i and j before the collision (what the compact recording
    /// level predicts the collision time from).
    pub before: [DiskState; 2],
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
        let bx = crate::physics::geometry::PeriodicBox { l: self.l };
        let p = self.disk(i).position_at(self.now);
        Vec2::new(bx.wrap(p.x), bx.wrap(p.y))
    }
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
    /// The energy dissipated before it, the sum this run's bookkeeping starts from
    /// (format 4 on; its start sample says the same).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dissipated: Option<f64>,
    /// The digest of the snapshot it starts from, 16 hex digits
    /// (`log::Snapshot::state_digest`; format 4 on): its first snapshot must match it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_digest: Option<String>,
}
