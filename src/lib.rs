//! granlog: exact event-driven simulation of granular gases of smooth hard disks, recorded
//! collision by collision into one MCAP log, and the tools to re-analyse that log.
//!
//! Where things live:
//! - the physics: [`restitution`] (ε(g) laws), [`collision`] (time of impact and the
//!   collision rule), [`theory`] (Haff, Enskog, g2);
//! - the simulation: [`init`] (initial state), [`engine`] (the only code that mutates
//!   state), [`queue`] (event queue), [`cells`] (cell grid), [`run`] (one experiment with
//!   its schedules and stop conditions), [`check`] (long-run invariants);
//! - the output: [`observer`] (what observers see), [`log`] (MCAP format, recorder,
//!   reader), [`progress`] (the progress line);
//! - the analysis, from the log alone: [`replay`] (exact reconstruction and verification),
//!   [`stats`] (temperature against theory, collisions, velocity distributions, clustering),
//!   [`render`] (snapshot pictures and plots), [`diff`] (two logs compared).

pub mod cells;
pub mod check;
pub mod collision;
pub mod config;
pub mod diff;
pub mod earliest;
pub mod engine;
pub mod error;
pub mod geometry;
pub mod init;
pub mod log;
pub mod memory;
pub mod observer;
pub mod output;
pub mod progress;
pub mod queue;
pub mod recover;
pub mod render;
pub mod replay;
pub mod restitution;
pub mod rng;
pub mod run;
pub mod select;
pub mod spill;
pub mod stats;
pub mod theory;
pub mod verify;

pub use config::Config;
pub use error::{Error, Result};
