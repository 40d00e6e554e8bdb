//! The progress line on stderr: collisions/s, collisions per particle against the target,
//! simulated time, T, ETA. An observer like any other; it only reads the clock every few
//! thousand collisions. Nothing here panics when stderr is closed: its writes' errors
//! are ignored.

use std::io::Write;
use std::time::Instant;

use crate::config::Config;
use crate::error::Result;
use crate::run::observer::{CollisionEvent, Derived, EnergySample, Observer, RunEnd, StateView};

const CHECK_EVERY: u64 = 1 << 14;

/// Prints a self-overwriting progress line to stderr (only where stderr is a terminal),
/// and the run's warnings.
pub struct Progress {
    enabled: bool,
    warnings: bool,
    started: Instant,
    last_print: f64,
    n: u64,
    until_cpp: Option<f64>,
    until_time: Option<f64>,
    /// Collisions when the run started (a resumed run's are not its work).
    first: u64,
    collisions: u64,
    t: f64,
    temperature: f64,
    printed: bool,
}

impl Progress {
    /// A progress line, shown if `enabled`; warnings printed if `warnings`.
    pub fn new(enabled: bool, warnings: bool) -> Self {
        Progress {
            enabled,
            warnings,
            started: Instant::now(),
            last_print: 0.0,
            n: 1,
            until_cpp: None,
            until_time: None,
            first: 0,
            collisions: 0,
            t: 0.0,
            temperature: f64::NAN,
            printed: false,
        }
    }

    fn print(&mut self, now: f64) {
        let rate = (self.collisions - self.first) as f64 / now.max(1e-9);
        let cpp = 2.0 * self.collisions as f64 / self.n as f64;
        // The share done of the nearer of the two targets that can be foreseen.
        let first_cpp = 2.0 * self.first as f64 / self.n as f64;
        let by_cpp = self
            .until_cpp
            .map(|target| ((cpp - first_cpp) / (target - first_cpp).max(1e-300)).clamp(0.0, 1.0));
        let target = match self.until_cpp {
            Some(target) => format!(
                "2C/N {cpp:>9.2} of {target} ({:.0}%)",
                100.0 * by_cpp.unwrap_or(0.0)
            ),
            None => format!("2C/N {cpp:>9.2}"),
        };
        let time = match self.until_time {
            Some(end) => format!("t {:>10.4e} of {end:e}", self.t),
            None => format!("t {:>10.4e}", self.t),
        };
        let eta = match (self.until_cpp, by_cpp) {
            (Some(_), Some(done)) if rate > 0.0 && done > 0.0 => {
                format!("ETA {}", render_duration(now * (1.0 - done) / done))
            }
            _ => String::new(),
        };
        let _ = write!(
            std::io::stderr(),
            "\r{:>12} collisions  {:>7.3} M/s  {target}  {time}  T {:>10.4e}  {:>8}  {}   ",
            self.collisions,
            rate / 1e6,
            self.temperature,
            render_duration(now),
            eta
        );
        let _ = std::io::stderr().flush();
        self.printed = true;
    }
}

/// Renders seconds as `1h02m03s`, `2m03s` or `3.4s`.
pub fn render_duration(s: f64) -> String {
    if !s.is_finite() {
        return "?".into();
    }
    let whole = s as u64;
    match whole {
        0..=59 => format!("{s:.1}s"),
        60..=3599 => format!("{}m{:02}s", whole / 60, whole % 60),
        _ => format!("{}h{:02}m{:02}s", whole / 3600, whole / 60 % 60, whole % 60),
    }
}

impl Observer for Progress {
    fn start(&mut self, config: &Config, _d: &Derived, s: &StateView) -> Result<()> {
        self.n = config.n;
        self.until_cpp = config.stop.until_cpp;
        self.until_time = config.stop.until_time;
        self.first = s.collisions;
        self.collisions = s.collisions;
        self.t = s.now;
        self.temperature = config.t0;
        self.started = Instant::now();
        Ok(())
    }

    #[inline]
    fn collision(&mut self, e: &CollisionEvent) -> Result<()> {
        self.collisions = e.index + 1;
        if self.enabled && self.collisions.is_multiple_of(CHECK_EVERY) {
            self.t = e.t;
            let now = self.started.elapsed().as_secs_f64();
            if now - self.last_print >= 0.25 {
                self.last_print = now;
                self.print(now);
            }
        }
        Ok(())
    }

    fn sample(&mut self, s: &EnergySample) -> Result<()> {
        self.temperature = s.temperature;
        Ok(())
    }

    fn finish(&mut self, _end: &RunEnd) -> Result<()> {
        if self.printed {
            let _ = writeln!(std::io::stderr());
        }
        Ok(())
    }

    fn warning(&mut self, _t: f64, message: &str) {
        if self.warnings {
            // On a line of its own, even in the middle of the progress line.
            let _ = writeln!(
                std::io::stderr(),
                "{}granlog: warning: {message}",
                if self.printed { "\n" } else { "" }
            );
        }
    }
}

/// A progress line on stderr for one pass over a log ("read 1234 collision records
/// (5.6 M/s)"), redrawn at most four times a second, only where stderr is a terminal.
pub struct PassProgress {
    enabled: bool,
    started: Instant,
    last: f64,
}

impl PassProgress {
    /// A progress line, shown if stderr is a terminal.
    pub fn new() -> Self {
        use std::io::IsTerminal;
        PassProgress {
            enabled: std::io::stderr().is_terminal(),
            started: Instant::now(),
            last: 0.0,
        }
    }

    /// Reports `done` items of kind `what` (e.g. "collision records").
    pub fn update(&mut self, done: u64, what: &str) {
        if !self.enabled {
            return;
        }
        let now = self.started.elapsed().as_secs_f64();
        if now - self.last > 0.25 {
            self.last = now;
            let _ = write!(
                std::io::stderr(),
                "\r{what}: {done} ({:.2} M/s)   ",
                done as f64 / now / 1e6
            );
            let _ = std::io::stderr().flush();
        }
    }

    /// Clears the line.
    pub fn finish(&mut self) {
        if self.enabled && self.last > 0.0 {
            let _ = write!(std::io::stderr(), "\r{:60}\r", "");
            let _ = std::io::stderr().flush();
        }
    }
}

impl Default for PassProgress {
    fn default() -> Self {
        Self::new()
    }
}
