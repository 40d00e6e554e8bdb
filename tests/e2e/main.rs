//! The end-to-end tests, in one test binary (one link of the release build, not one per
//! file): physics against brute force and theory, the log, the command line, damage,
//! integrity, replay, stats, render, diff, the golden log, and the architecture. Run one
//! file's tests with `cargo test --release --test e2e -- cli::`.

mod cli;
mod common;
mod damage;
mod defects;
mod diff;
mod export;
mod golden;
mod integrity;
mod layers;
mod levels;
mod log;
mod mutation;
mod parallel;
mod physics;
mod pieces;
mod render;
mod replay;
mod stats;
mod sweep;
