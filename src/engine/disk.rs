//! One disk as the engine keeps it: its reference state and its best predicted collision,
//! in one 64-byte record (one cache line), so that an event touches one line of the disk.
//! Only the engine reads and writes the fields; others see the reference state.

use crate::physics::collision::DiskState;

/// A disk's best predicted collision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Prediction {
    /// Its time (+∞: none).
    pub(super) t: f64,
    /// The partner.
    pub(super) partner: u32,
    /// The partner's collision count when it was predicted.
    pub(super) partner_count: u32,
}

impl Prediction {
    pub(super) const NONE: Prediction = Prediction {
        t: f64::INFINITY,
        partner: u32::MAX,
        partner_count: 0,
    };
}

/// One disk as the engine keeps it: reference state and best predicted collision, in
/// one cache line.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub struct Disk {
    pub(super) state: DiskState,
    pub(super) next: Prediction,
}

impl Disk {
    /// The disk's reference state.
    #[inline]
    pub fn state(&self) -> &DiskState {
        &self.state
    }
}
