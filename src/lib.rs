//! granlog: exact event-driven simulation of granular gases of smooth hard disks, recorded
//! collision by collision into one MCAP log, and the tools to re-analyse that log.
//!
//! Folders by layer, bottom up; a layer uses only itself and the layers below it
//! (checked by `tests/layers.rs`):
//! 1. the base: [`error`] (the library's error type), [`output`] (files written whole or
//!    not at all), [`rng`] (the named random generator);
//! 2. [`physics`]: geometry, restitution laws, the collision rule, kinetic theory;
//! 3. [`config`]: one experiment's configuration, validated;
//! 4. [`engine`]: the event-driven engine, the only code that mutates the state, with its
//!    machinery (event queue, cell grid, crowded cells, selections, memory) and the view
//!    it gives of itself;
//! 5. [`run`]: one experiment: the initial state, the schedules, stop conditions,
//!    observers, long-run checks, the progress line;
//! 6. [`log`]: the MCAP format, the recorder, the container reader and the log reader;
//! 7. [`analysis`]: replay, verify, recover, stats, render, diff — from the log alone;
//! 8. [`sweep`]: ensembles and parameter sweeps: the plan, each run's status, statistics
//!    over replicas.

pub mod analysis;
pub mod config;
pub mod engine;
pub mod error;
pub mod log;
pub mod output;
pub mod physics;
pub mod rng;
pub mod run;
pub mod sweep;

pub use config::Config;
pub use error::{Error, Result};
