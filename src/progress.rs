//! The progress line on stderr: collisions/s, T, collisions per particle, ETA. An
//! observer like any other; it only reads the clock every few thousand collisions.

use std::io::Write;
use std::time::Instant;

use crate::config::Config;
use crate::error::Result;
use crate::observer::{CollisionEvent, Derived, EnergySample, Observer, RunEnd, StateView};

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
    collisions: u64,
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
            collisions: 0,
            temperature: f64::NAN,
            printed: false,
        }
    }

    fn print(&mut self, now: f64) {
        let rate = self.collisions as f64 / now.max(1e-9);
        let cpp = 2.0 * self.collisions as f64 / self.n as f64;
        let eta = match self.until_cpp {
            Some(target) if rate > 0.0 => {
                let left = (target - cpp).max(0.0) * self.n as f64 / 2.0 / rate;
                format!("ETA {}", render_duration(left))
            }
            _ => String::new(),
        };
        eprint!(
            "\r{:>12} collisions  {:>7.3} M/s  cpp {:>9.2}  T {:>10.4e}  {:>8}  {}   ",
            self.collisions,
            rate / 1e6,
            cpp,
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
    fn start(&mut self, config: &Config, _d: &Derived, _s: &StateView) -> Result<()> {
        self.n = config.n;
        self.until_cpp = config.stop.until_cpp;
        self.temperature = config.t0;
        self.started = Instant::now();
        Ok(())
    }

    #[inline]
    fn collision(&mut self, e: &CollisionEvent) -> Result<()> {
        self.collisions = e.index + 1;
        if self.enabled && self.collisions.is_multiple_of(CHECK_EVERY) {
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
            eprintln!();
        }
        Ok(())
    }

    fn warning(&mut self, message: &str) {
        if self.warnings {
            // On a line of its own, even in the middle of the progress line.
            eprintln!(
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
            eprint!("\r{what}: {done} ({:.2} M/s)   ", done as f64 / now / 1e6);
            let _ = std::io::stderr().flush();
        }
    }

    /// Clears the line.
    pub fn finish(&mut self) {
        if self.enabled && self.last > 0.0 {
            eprint!("\r{:60}\r", "");
            let _ = std::io::stderr().flush();
        }
    }
}

impl Default for PassProgress {
    fn default() -> Self {
        Self::new()
    }
}
