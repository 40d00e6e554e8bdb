//! One experiment from start to end: builds the initial state and the engine, keeps the
//! sample, snapshot and stop schedules, feeds every executed event to the observer, and
//! ends on the first stop condition reached.
//!
//! Owns the initial state ([`init`]), the schedules ([`schedule`]), what observers see
//! and the observer trait ([`observer`]), the long-run invariant checks ([`check`]) and
//! the progress line ([`progress`]). Uses the engine, the config, the physics and the
//! base; never the log (the recorder is an observer the log layer provides).

pub mod check;
pub mod init;
pub mod observer;
pub mod progress;
pub mod schedule;

pub use schedule::{snapshot_mark, SampleGrid, SnapshotMarks};

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

use crate::config::Config;
use crate::engine::parallel::ParallelEngine;
use crate::engine::{Engine, Event, Scheduled, Stepper};
use crate::error::Error;
use crate::error::Result;
use crate::physics::collision::DiskState;
use crate::run::check::Checker;
use crate::run::init::initial_state;
use crate::run::observer::{EnergySample, Observer, ResumedFrom, RunEnd, StopReason};

/// How often (in collisions) the driver looks at the clock and the interrupt flag.
const POLL_EVERY: u64 = 4096;

/// Collapse watch: over a window of at least this many collisions per disk …
const COLLAPSE_WINDOW_PER_DISK: u64 = 20;
/// … simulated time must advance by at least this fraction of what Enskog's collision
/// frequency predicts for so many collisions (clustering raises the local rate by a
/// factor of order ten, inelastic collapse by orders of magnitude).
const COLLAPSE_FRACTION: f64 = 1e-3;

/// Watches for inelastic collapse: the collision count running away from simulated time.
#[derive(Debug, Clone)]
struct CollapseWatch {
    window: u64,
    c0: u64,
    t0: f64,
    /// (collisions, time) every [`MARKS_PER_WINDOW`]-th of a window, the last window's
    /// worth: where the end of a run finds the time its last collisions took.
    marks: std::collections::VecDeque<(u64, f64)>,
}

/// Marks [`CollapseWatch`] keeps per window.
const MARKS_PER_WINDOW: u64 = 64;

impl CollapseWatch {
    fn new(n: u64, c0: u64, t0: f64) -> Self {
        CollapseWatch {
            window: (COLLAPSE_WINDOW_PER_DISK * n).max(100_000),
            c0,
            t0,
            marks: std::collections::VecDeque::from([(c0, t0)]),
        }
    }

    /// Whether the last window of collisions took far less time than Enskog predicts.
    fn collapsed(&mut self, config: &Config, c: u64, t: f64, temperature: f64) -> bool {
        if self
            .marks
            .back()
            .is_some_and(|m| (c - m.0) * MARKS_PER_WINDOW >= self.window)
        {
            self.marks.push_back((c, t));
            while self.marks.front().is_some_and(|m| c - m.0 > self.window) {
                self.marks.pop_front();
            }
        }
        if c - self.c0 < self.window {
            return false;
        }
        let collapsed = Self::runs_away(config, c - self.c0, t - self.t0, temperature).is_some();
        self.c0 = c;
        self.t0 = t;
        collapsed
    }

    /// At the end of a run stopped for another reason: whether its last collisions (a
    /// quarter of a window or more, from the latest mark that far back) ran away from
    /// time as a collapse does — a run stopped by its target in the middle of a
    /// collapse ([`Self::collapsed`] would have seen it at the window's end) — told as a
    /// warning line.
    fn under_way(&self, config: &Config, c: u64, t: f64, temperature: f64) -> Option<String> {
        let &(mc, mt) = self
            .marks
            .iter()
            .rev()
            .find(|m| (c - m.0) * 4 >= self.window)?;
        let expected = Self::runs_away(config, c - mc, t - mt, temperature)?;
        let took = match t - mt {
            0.0 => "no simulated time (t did not move)".to_string(),
            dt => format!("{dt:.3e} of simulated time"),
        };
        Some(format!(
            "an inelastic collapse was under way when the run stopped: at least its last {} \
             collisions (2C/N = {:.1}) took {took}, where the Enskog collision frequency \
             gives {:.3e}; a longer run would stop with inelastic_collapse (use the TC \
             model, --tc, or a larger eps)",
            c - mc,
            2.0 * (c - mc) as f64 / config.n as f64,
            expected
        ))
    }

    /// For `collisions` that took `elapsed` of simulated time at `temperature`: the time
    /// Enskog's frequency ν(T) gives for them, 2·collisions/(N ν), if `elapsed` is below
    /// [`COLLAPSE_FRACTION`] of it.
    fn runs_away(config: &Config, collisions: u64, elapsed: f64, temperature: f64) -> Option<f64> {
        let nu = crate::physics::theory::enskog_frequency(
            config.eta,
            config.sigma,
            config.mass,
            temperature,
        );
        let expected = 2.0 * collisions as f64 / (config.n as f64 * nu);
        (nu > 0.0 && elapsed < COLLAPSE_FRACTION * expected).then_some(expected)
    }
}

/// External controls of a run: nothing here reaches the log's records.
#[derive(Debug, Default)]
pub struct Control {
    /// Set (e.g. by a signal handler) to end the run cleanly at the next poll: the
    /// number of the signal that asked (any non-zero value stops the run).
    pub interrupt: Arc<AtomicUsize>,
    /// Check the invariants every this many collisions ([`check_state`]); a failed
    /// check ends the run (stop reason `check_failed`).
    pub check_every: Option<u64>,
}

fn take_sample(engine: &impl Stepper, n: u64, grid: &str) -> EnergySample {
    let (e, p) = engine.kinetic_energy_and_momentum();
    let c = engine.counters();
    EnergySample {
        t: engine.now(),
        grid: grid.to_string(),
        temperature: e / n as f64,
        kinetic_energy: e,
        collisions: c.collisions,
        collisions_per_particle: 2.0 * c.collisions as f64 / n as f64,
        dissipated: engine.dissipated(),
        momentum: [p.x, p.y],
        events: c.events,
    }
}

/// A prepared experiment: validated config, initial state drawn, engine built. Preparing
/// is where bad input and impossible placements are refused, before any file is made.
/// The engine's first plans are made by [`Simulation::plan`] (or at the start of
/// [`Simulation::run`]) on the threads the run will use.
#[derive(Debug, Clone)]
pub struct Simulation {
    config: Config,
    engine: Engine,
    resumed_from: Option<(ResumedFrom, u64)>,
    threads: usize,
    planned: bool,
}

impl Simulation {
    /// Validates `config`, draws the initial state and builds the engine.
    pub fn new(config: &Config) -> Result<Self> {
        config.validate()?;
        let init = initial_state(config)?;
        Ok(Simulation {
            config: config.clone(),
            engine: Engine::unplanned(config, &init),
            resumed_from: None,
            threads: 1,
            planned: false,
        })
    }

    /// Continues a recorded run from the reference states `disks` of its snapshot
    /// `from` (taken after `from.collisions` collisions that dissipated `dissipated`, as
    /// `crate::analysis::replay::resume_point` finds them), under `config` (the recorded
    /// one, with new stop conditions if wanted). The collisions that follow are exactly
    /// those the original run would have executed; the sample and snapshot schedules
    /// continue where they were.
    pub fn resume(
        config: &Config,
        from: ResumedFrom,
        disks: Vec<DiskState>,
        dissipated: f64,
    ) -> Result<Self> {
        config.validate()?;
        if disks.len() as u64 != config.n {
            return Err(Error::config(
                "n",
                format!(
                    "the snapshot holds {} disks, the config says {}",
                    disks.len(),
                    config.n
                ),
            ));
        }
        let engine =
            Engine::unplanned_from_state(config, disks, from.time, from.collisions, dissipated);
        let index = from.snapshot;
        Ok(Simulation {
            config: config.clone(),
            engine,
            resumed_from: Some((from, index)),
            threads: 1,
            planned: false,
        })
    }

    /// The engine, before the run (for inspection and tests): its disks are planned only
    /// once [`Simulation::plan`] has been called.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// Makes the engine's first plans (every disk's next collision and crossing), on the
    /// threads the run will use ([`Simulation::threads`]); the plans are the same on
    /// any number. [`Simulation::run`] plans first if this was not called.
    pub fn plan(mut self) -> Self {
        if !self.planned {
            self.engine.set_plan_threads(self.threads());
            self.engine.plan_all();
            self.engine.set_plan_threads(1);
            self.planned = true;
        }
        self
    }

    /// Runs the events on `threads` threads (the parallel engine, whose every output is
    /// the serial engine's), where the grid is wide enough for that many strips, or as
    /// many as it is; 1 (the default): the serial engine.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads.max(1);
        self
    }

    /// The threads the run will use: those asked for where the grid holds that many
    /// strips, else as many as it holds (1: the serial engine).
    pub fn threads(&self) -> usize {
        ParallelEngine::lanes_for(self.engine.columns(), self.threads)
    }

    /// Runs to the first stop condition; see [`simulate`].
    pub fn run<O: Observer>(self, observer: &mut O, control: &Control) -> Result<RunEnd> {
        let this = self.plan();
        match ParallelEngine::new(this.engine, this.threads) {
            Ok(parallel) => {
                run_engine(&this.config, parallel, this.resumed_from, observer, control)
            }
            Err(serial) => run_engine(&this.config, *serial, this.resumed_from, observer, control),
        }
    }
}

/// Runs `config` to its end, feeding `observer`: [`Simulation::new`] then
/// [`Simulation::run`]. Returns how it ended. An observer error ends the run at once; the
/// observer is still told to finish, and the error is returned.
pub fn simulate<O: Observer>(
    config: &Config,
    observer: &mut O,
    control: &Control,
) -> Result<RunEnd> {
    Simulation::new(config)?.run(observer, control)
}

/// The first number of energy samples at which a run checks whether it is sampling a gas
/// that has nearly stopped colliding (see [`sampling_warning`]); it checks again at ten
/// times as many, and so on, until it has warned once.
const SAMPLES_WARNING: u64 = 1_000_000;

/// A warning for a run whose linear sample grid outpaces its collisions a hundred to one
/// after `samples` samples and `collisions` collisions at time `t`: a gas cooling by Haff's
/// law with constant ε collides ever more rarely (2C/N grows as
/// 4/(1−ε²)·ln(1 + t/τ_H)), so a collision target far away is reached only at
/// astronomical times, while the linear grid adds a sample every `record.sample_dt`.
fn sampling_warning(config: &Config, samples: u64, collisions: u64, t: f64) -> Option<String> {
    let dt = config.record.sample_dt?;
    (samples > 100 * collisions).then(|| {
        format!(
            "{samples} energy samples but only {collisions} collisions by t = {t:.3e}: the gas \
             has nearly stopped colliding, and the linear sample grid (record.sample_dt = {dt}) \
             adds a sample every {dt}; --until-time or --t-floor, or --sample-dt none (the \
             logarithmic grid only; in a config stop.until_time, stop.t_floor, \
             record.sample_dt = null), ends such a run"
        )
    })
}

fn run_engine<E: Stepper, O: Observer>(
    config: &Config,
    mut engine: E,
    resumed_from: Option<(ResumedFrom, u64)>,
    observer: &mut O,
    control: &Control,
) -> Result<RunEnd> {
    let n = config.n;
    let started = Instant::now();
    let (now, c0) = (engine.now(), engine.counters().collisions);

    // Schedules from where the engine stands (t = 0 for a new run): the samples after
    // now, the snapshot marks after the collisions already done.
    let mut grid = SampleGrid::new(config);
    grid.advance(now);
    engine.schedule(Scheduled::Sample, grid.next());
    if let Some(t) = config.stop.until_time {
        engine.schedule(Scheduled::Stop, t.max(now));
    }
    let stop_collisions = config
        .stop
        .until_cpp
        .map_or(u64::MAX, |cpp| (cpp * n as f64 / 2.0).ceil() as u64);
    let floor_energy = config
        .stop
        .t_floor
        .map_or(f64::NEG_INFINITY, |t| t * n as f64);
    let mut marks = SnapshotMarks::after(config, c0);
    let mut snapshots = 0u64;
    let mut last_snapshot_collisions = None;
    let mut collapse = CollapseWatch::new(n, c0, now);
    let mut samples = 0u64;
    let mut next_sampling_check = SAMPLES_WARNING;
    let check_every = control.check_every.filter(|&k| k > 0);
    let mut checker = check_every.map(|k| Checker::new(&engine, config.sigma, config.mass, k));

    let mut derived = engine.derived(config);
    let first_snapshot = resumed_from.as_ref().map_or(0, |r| r.1);
    derived.resumed_from = resumed_from.map(|r| r.0);
    let outcome = (|| -> Result<StopReason> {
        observer.start(config, &derived, &engine.state())?;
        observer.sample(&take_sample(&engine, n, "start"))?;
        samples += 1;
        observer.snapshot(first_snapshot, &engine.state())?;
        snapshots += 1;
        last_snapshot_collisions = Some(c0);
        loop {
            match engine.next_event() {
                Event::Collision(ev) => {
                    observer.collision(&ev)?;
                    let c = ev.index + 1;
                    if c >= marks.next() {
                        engine.settle();
                        observer.snapshot(first_snapshot + snapshots, &engine.state())?;
                        snapshots += 1;
                        last_snapshot_collisions = Some(c);
                        marks.pass(c);
                    }
                    if let (Some(k), Some(checker)) = (check_every, checker.as_mut()) {
                        if c % k == 0 && {
                            engine.settle();
                            checker.check(&engine, c).is_err()
                        } {
                            return Ok(StopReason::CheckFailed);
                        }
                    }
                    if c >= stop_collisions {
                        return Ok(StopReason::CollisionsPerParticle);
                    }
                    if engine.kinetic_energy_running() < floor_energy {
                        return Ok(StopReason::TemperatureFloor);
                    }
                    if c % POLL_EVERY == 0 {
                        if let Some(reason) = poll(config, control, &started) {
                            return Ok(reason);
                        }
                        let temperature = engine.kinetic_energy_running() / n as f64;
                        if collapse.collapsed(config, c, engine.now(), temperature) {
                            return Ok(StopReason::InelasticCollapse);
                        }
                    }
                }
                Event::Scheduled(Scheduled::Sample) => {
                    // Nothing moves (e.g. T0 = 0): nothing ever will.
                    if engine.idle() {
                        return Ok(StopReason::NoEvents);
                    }
                    let label = grid.advance(engine.now());
                    observer.sample(&take_sample(&engine, n, label))?;
                    samples += 1;
                    if samples == next_sampling_check {
                        let collisions = engine.counters().collisions - c0;
                        next_sampling_check =
                            match sampling_warning(config, samples, collisions, engine.now()) {
                                Some(message) => {
                                    observer.warning(engine.now(), &message);
                                    u64::MAX
                                }
                                None => samples.saturating_mul(10),
                            };
                    }
                    engine.schedule(Scheduled::Sample, grid.next());
                    if let Some(reason) = poll(config, control, &started) {
                        return Ok(reason);
                    }
                }
                Event::Scheduled(Scheduled::Stop) => return Ok(StopReason::Time),
                Event::Exhausted => return Ok(StopReason::NoEvents),
            }
        }
    })();

    // The end: a last sample and snapshot, unless the run stopped on an observer error.
    engine.settle();
    let (stop_reason, mut error) = match outcome {
        Ok(reason) => (reason, None),
        Err(e) => (StopReason::ObserverError, Some(e)),
    };
    let counters = engine.counters();
    // A last check of the final state, unless a check already failed.
    let mut stop_reason = stop_reason;
    if let Some(checker) = checker.as_mut() {
        if stop_reason != StopReason::CheckFailed
            && checker.check(&engine, counters.collisions).is_err()
        {
            stop_reason = StopReason::CheckFailed;
        }
    }
    if matches!(
        stop_reason,
        StopReason::CollisionsPerParticle
            | StopReason::Time
            | StopReason::TemperatureFloor
            | StopReason::WallClock
            | StopReason::Interrupted
    ) && error.is_none()
    {
        let temperature = engine.kinetic_energy_running() / n as f64;
        if let Some(message) =
            collapse.under_way(config, counters.collisions, engine.now(), temperature)
        {
            observer.warning(engine.now(), &message);
        }
    }
    if error.is_none() {
        let end_sample = (|| -> Result<()> {
            observer.sample(&take_sample(&engine, n, "end"))?;
            samples += 1;
            if last_snapshot_collisions != Some(counters.collisions) {
                observer.snapshot(first_snapshot + snapshots, &engine.state())?;
                snapshots += 1;
            }
            Ok(())
        })();
        error = end_sample.err();
    }
    let end = RunEnd {
        stop_reason: if error.is_some() {
            StopReason::ObserverError
        } else {
            stop_reason
        },
        t: engine.now(),
        collisions: counters.collisions,
        events: counters.events,
        cell_crossings: counters.crossings,
        invalidated: counters.invalidated,
        temperature: engine.kinetic_energy() / n as f64,
        dissipated: engine.dissipated(),
        snapshots,
        samples,
        signal: (stop_reason == StopReason::Interrupted)
            .then(|| signal_name(control.interrupt.load(Ordering::Relaxed)))
            .flatten(),
        checks: checker.map(|c| c.report().clone()),
        recovered: None,
    };
    let finished = observer.finish(&end);
    match error {
        Some(e) => Err(e),
        None => finished.map(|_| end),
    }
}

/// The name of a stopping signal, by number (as [`Control::interrupt`] holds it).
fn signal_name(number: usize) -> Option<String> {
    match number {
        0 => None,
        2 => Some("SIGINT".into()),
        15 => Some("SIGTERM".into()),
        k => Some(format!("signal {k}")),
    }
}

fn poll(config: &Config, control: &Control, started: &Instant) -> Option<StopReason> {
    if control.interrupt.load(Ordering::Relaxed) != 0 {
        return Some(StopReason::Interrupted);
    }
    match config.stop.wall_limit_s {
        Some(limit) if started.elapsed().as_secs_f64() >= limit => Some(StopReason::WallClock),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampling_warning_only_when_samples_outpace_collisions_with_a_linear_grid() {
        let mut c = Config::default();
        assert!(super::sampling_warning(&c, 1_000_000, 9_999, 1e7).is_some());
        assert!(super::sampling_warning(&c, 1_000_000, 10_000, 1e7).is_none());
        c.record.sample_dt = None;
        assert!(super::sampling_warning(&c, 1_000_000, 0, 1e7).is_none());
    }
}
