//! The run's schedules, functions of the config (and of the time and collision count a
//! resumed run starts from) alone, so that a reader can recompute them: the energy
//! samples' merged linear and logarithmic time grid ([`SampleGrid`]) and the collision
//! counts of the regular snapshots ([`SnapshotMarks`]).

use crate::config::Config;

/// The merged linear and logarithmic sample grids: the times of the energy samples a run
/// takes between its start and its end, a function of the config alone (and of the time a
/// resumed run starts at), so that a reader can recompute them.
#[derive(Debug, Clone)]
pub struct SampleGrid {
    dt: Option<f64>,
    per_decade: Option<u32>,
    t_min: f64,
    next_lin: u64,
    next_log: u64,
}

impl SampleGrid {
    /// The grids of `config`, before their first point.
    pub fn new(config: &Config) -> Self {
        SampleGrid {
            dt: config.record.sample_dt,
            per_decade: config.record.samples_per_decade,
            t_min: config.record.log_t_min,
            next_lin: 1,
            next_log: 0,
        }
    }

    fn lin_time(&self) -> f64 {
        self.dt
            .map_or(f64::INFINITY, |dt| self.next_lin as f64 * dt)
    }

    fn log_time(&self) -> f64 {
        self.per_decade.map_or(f64::INFINITY, |k| {
            self.t_min * libm::pow(10.0, self.next_log as f64 / k as f64)
        })
    }

    /// Time of the next sample.
    pub fn next(&self) -> f64 {
        self.lin_time().min(self.log_time())
    }

    /// Consumes the samples due at or before `t` and names the grid of the one at `t`
    /// (`linear`, `log` or `both`).
    pub fn advance(&mut self, t: f64) -> &'static str {
        let (lin, log) = (self.lin_time() <= t, self.log_time() <= t);
        while self.lin_time() <= t {
            self.next_lin += 1;
        }
        while self.log_time() <= t {
            self.next_log += 1;
        }
        match (lin, log) {
            (true, true) => "both",
            (true, false) => "linear",
            _ => "log",
        }
    }
}

/// Collision count of snapshot mark k: the first C with 2C/N ≥ k·every.
pub fn snapshot_mark(k: u64, every: f64, n: u64) -> u64 {
    (k as f64 * every * n as f64 / 2.0).ceil() as u64
}

/// The collision counts at which a run takes its regular snapshots: the marks
/// [`snapshot_mark`] k = 1, 2, … past the collisions it starts from, each taken at the
/// collision that reaches it (marks closer than one collision share it). A function of
/// the config and the start alone, so that a reader can recompute them.
#[derive(Debug, Clone)]
pub struct SnapshotMarks {
    every: Option<f64>,
    n: u64,
    k: u64,
    next: u64,
}

impl SnapshotMarks {
    /// The marks of `config` after a start at `c0` collisions.
    pub fn after(config: &Config, c0: u64) -> Self {
        let mut m = SnapshotMarks {
            every: config.record.snapshot_every_cpp,
            n: config.n,
            k: 0,
            next: u64::MAX,
        };
        m.pass(c0);
        m
    }

    /// The collision count of the next regular snapshot (`u64::MAX`: none).
    #[inline]
    pub fn next(&self) -> u64 {
        self.next
    }

    /// Consumes every mark up to `c` collisions.
    pub fn pass(&mut self, c: u64) {
        let Some(every) = self.every else { return };
        self.k = self.k.max(1);
        while snapshot_mark(self.k, every, self.n) <= c {
            self.k += 1;
        }
        self.next = snapshot_mark(self.k, every, self.n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_grids_merge() {
        let mut c = Config::default();
        c.record.sample_dt = Some(1.0);
        c.record.samples_per_decade = Some(1);
        c.record.log_t_min = 0.1;
        let mut g = SampleGrid::new(&c);
        let mut seen = vec![];
        for _ in 0..5 {
            let t = g.next();
            seen.push((t, g.advance(t)));
        }
        assert_eq!(
            seen,
            vec![
                (0.1, "log"),
                (1.0, "both"),
                (2.0, "linear"),
                (3.0, "linear"),
                (4.0, "linear")
            ]
        );
    }

    #[test]
    fn snapshot_marks() {
        assert_eq!(snapshot_mark(0, 50.0, 1000), 0);
        assert_eq!(snapshot_mark(1, 50.0, 1000), 25_000);
        assert_eq!(snapshot_mark(1, 0.5, 3), 1); // 0.75 -> 1
    }
}
