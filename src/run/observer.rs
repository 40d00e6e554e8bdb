//! What observers see of a run: the engine's view of itself (re-exported from
//! [`crate::engine::view`]: each collision, the state, the derived parameters), each
//! energy sample, each snapshot, the start and the end of the run. Observers are
//! read-only; the MCAP recorder and the progress display are two of them.

use crate::config::Config;
use crate::error::Result;

pub use crate::engine::view::{CollisionEvent, Derived, ResumedFrom, StateView};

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

impl std::fmt::Display for StopReason {
    /// Its name in the log (`collisions_per_particle`, ...).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = serde_json::to_value(self).map_err(|_| std::fmt::Error)?;
        f.write_str(name.as_str().ok_or(std::fmt::Error)?)
    }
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
    pub checks: Option<crate::run::check::CheckReport>,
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
    fn warning(&mut self, _t: f64, _message: &str) {}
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
    fn warning(&mut self, t: f64, message: &str) {
        self.0.warning(t, message);
        self.1.warning(t, message);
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
    fn warning(&mut self, t: f64, message: &str) {
        (**self).warning(t, message)
    }
}

#[cfg(test)]
mod tests {
    use super::StopReason;

    #[test]
    fn a_stop_reason_displays_as_its_name_in_the_log() {
        for r in [
            StopReason::CollisionsPerParticle,
            StopReason::InelasticCollapse,
        ] {
            let json = serde_json::to_string(&r).unwrap();
            assert_eq!(format!("\"{r}\""), json);
        }
        assert_eq!(StopReason::WallClock.to_string(), "wall_clock");
    }
}
