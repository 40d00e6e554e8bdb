//! Collision records as every reader sees them, whatever the log's recording level
//! (`record.collisions`): from format 4 on a log stores no ε, and at the compact level no
//! t and no g either. A [`Resolver`], started from a log's first snapshot, fills them in
//! batch by batch, bit for bit what the engine had:
//!
//! - ε = [`Law::applied`]`(g, t, last_i, last_j)`, the engine's own rule, with each disk's
//!   previous collision time taken from the records themselves (the TC model);
//! - compact: t = the predicted contact time of the pair
//!   ([`crate::physics::collision::predicted_contact_time`]) corrected by the recorded
//!   bit difference, then g and ε from the collision itself, replayed with the engine's
//!   state transition ([`Replayer`]).
//!
//! Used by `replay`, `stats`, `diff` and the Python reader; uses the log reader and the
//! replay.

use crate::config::Config;
use crate::log::collisions::Columns;
use crate::log::{CollisionBatch, Snapshot};
use crate::physics::restitution::Law;

use super::replay::{Mismatch, Replayer};

/// Derives the columns a batch does not store, record after record from the first
/// snapshot on.
#[derive(Debug, Clone)]
pub struct Resolver {
    law: Law,
    /// TC model only: every disk's last collision time (`None`: never collided).
    last: Vec<Option<f64>>,
    /// Compact level only: the replay that gives t and g.
    replayer: Option<Box<Replayer>>,
    /// Disks (for the id check of full records).
    n: u32,
}

impl Resolver {
    /// A resolver for the records that follow `first`, the log's first snapshot (its
    /// start, or the state a resumed run started from).
    pub fn new(config: &Config, first: &Snapshot) -> Self {
        let compact = config.record.collisions == crate::config::CollisionLevel::Compact;
        let disks = first.disks();
        let last = if config.restitution.tc().is_some() {
            disks.iter().map(|d| d.last_collision()).collect()
        } else {
            Vec::new()
        };
        Resolver {
            law: config.restitution,
            last,
            replayer: compact.then(|| Box::new(Replayer::from_snapshot(config, first))),
            n: disks.len() as u32,
        }
    }

    /// Whether the records need nothing but themselves: ε a function of each record's
    /// g (no TC model) and t, g stored (not compact). Such a resolver can be cloned
    /// and run on any batch, in any order.
    pub fn is_stateless(&self) -> bool {
        self.last.is_empty() && self.replayer.is_none()
    }

    /// Fills in `batch`'s missing columns (nothing for a batch of layout 1 or 2, which
    /// stores them). The batch's records must be the next ones after what this resolver
    /// has seen.
    pub fn resolve(&mut self, batch: &mut CollisionBatch) -> Result<(), Mismatch> {
        self.resolve_from(batch, 0)
    }

    /// [`Resolver::resolve`] for the records `from..` of `batch` only, those before
    /// being resolved already (for a reader that gathers many batches into one set of
    /// columns: it decodes each onto the end and resolves what it added).
    pub fn resolve_from(
        &mut self,
        batch: &mut CollisionBatch,
        from: usize,
    ) -> Result<(), Mismatch> {
        if batch.resolved() {
            // Still keep the TC clock.
            self.note_times(batch, from);
            return Ok(());
        }
        match batch.columns {
            Columns::Full => self.derive_eps(batch, from),
            Columns::Compact => self.replay(batch, from),
        }
    }

    fn note_times(&mut self, batch: &CollisionBatch, from: usize) {
        if self.last.is_empty() {
            return;
        }
        for k in from..batch.len() {
            let (i, j) = (batch.i[k] as usize, batch.j[k] as usize);
            if i < self.last.len() && j < self.last.len() {
                self.last[i] = Some(batch.t[k]);
                self.last[j] = Some(batch.t[k]);
            }
        }
    }

    /// ε of full records: the law of g, the TC model from the disks' previous records.
    fn derive_eps(&mut self, batch: &mut CollisionBatch, from: usize) -> Result<(), Mismatch> {
        let n = batch.len();
        batch.eps.truncate(from);
        batch.eps.reserve(n - from);
        if self.last.is_empty() {
            batch
                .eps
                .extend(batch.g[from..].iter().map(|&g| self.law.eps(g)));
            return Ok(());
        }
        for k in from..n {
            let (i, j, t) = (batch.i[k], batch.j[k], batch.t[k]);
            if i >= self.n || j >= self.n {
                return Err(Mismatch {
                    what: format!(
                        "collision {} (t = {t}, disks {i} and {j})",
                        batch.first_index + k as u64
                    ),
                    detail: format!("disk ids out of range for N = {}", self.n),
                });
            }
            let (i, j) = (i as usize, j as usize);
            let eps = self.law.applied(batch.g[k], t, self.last[i], self.last[j]);
            batch.eps.push(eps);
            self.last[i] = Some(t);
            self.last[j] = Some(t);
        }
        Ok(())
    }

    /// t, g and ε of compact records, from the replay.
    fn replay(&mut self, batch: &mut CollisionBatch, from: usize) -> Result<(), Mismatch> {
        let Some(r) = self.replayer.as_mut() else {
            return Err(Mismatch {
                what: format!("collision batch at record {}", batch.first_index),
                detail: "compact records in a log whose config records collisions in full".into(),
            });
        };
        let n = batch.len();
        batch.t.truncate(from);
        batch.g.truncate(from);
        batch.eps.truncate(from);
        for k in from..n {
            let rec = r.apply_compact(batch.i[k], batch.j[k], batch.t_corr[k])?;
            batch.t.push(rec.t);
            batch.g.push(rec.g);
            batch.eps.push(rec.eps);
        }
        if let (Some((first, last)), Some(&a), Some(&z)) =
            (batch.span, batch.t.get(from), batch.t.last())
        {
            if a.to_bits() != first.to_bits() || z.to_bits() != last.to_bits() {
                return Err(Mismatch {
                    what: format!("collision batch at record {}", batch.first_index),
                    detail: format!(
                        "replayed times run from {a} to {z}, the batch says {first} to {last}"
                    ),
                });
            }
        }
        Ok(())
    }
}
