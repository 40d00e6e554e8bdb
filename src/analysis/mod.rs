//! The analysis, from the log alone: exact reconstruction ([`replay`]), verification of
//! everything a log states ([`verify`]), recovery of the longest verifying prefix
//! ([`recover`]), statistics against theory ([`stats`]), pictures ([`render`]) and the
//! comparison of two logs ([`diff`]); the collision records of a time window as
//! columns, read in parallel through the chunk index ([`pieces`]). Uses every layer below it: the log reader, the
//! run's schedules (to recompute sample times and snapshot marks), the engine's initial
//! grid, the physics.

pub mod diff;
pub mod export;
pub mod pieces;
pub mod records;
pub mod recover;
pub mod render;
pub mod replay;
pub mod stats;
pub mod verify;
