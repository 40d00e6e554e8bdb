//! The experiment's configuration: a plain struct with `Default` (the step-law paper's
//! parameters at a size that runs in seconds) and `validate()`. JSON config files and the
//! command line both map onto it; the validated struct is what gets recorded.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::physics::restitution::{Law, VISCO_X_MAX};

/// Highest packing fraction the random initial placement is asked to reach: random
/// sequential addition of disks jams at η ≈ 0.547. It slows down sharply before that
/// (η = 0.53 takes ~1 s for 2·10⁴ disks); a stall is reported as [`Error::Placement`].
pub const ETA_MAX: f64 = 0.547;

/// Largest number of disks: indices are 32-bit.
pub const N_MAX: u64 = u32::MAX as u64 - 1;

/// Lowest packing fraction: the box is then about 3·10⁴·√N diameters wide, where a
/// position's round-off (1 ulp) is still below 10⁻¹¹·√N σ.
pub const ETA_MIN: f64 = 1e-9;

/// Range of the scales σ, m and of the thermal speed √(2T0/m): wide, but far from where
/// f64 squares and sums overflow or lose every digit.
pub const SCALE_RANGE: (f64, f64) = (1e-100, 1e100);

/// Most energy samples per collision the linear grid may take at the start (estimated
/// from Enskog's collision rate at T0): beyond, the run would write samples and hardly
/// simulate.
pub const MAX_SAMPLES_PER_COLLISION: f64 = 100.0;

/// Most energy samples a run with `stop.until_time` may schedule on its linear grid.
pub const MAX_SAMPLES: f64 = 1e8;

/// Narrowest snapshot spacing in collisions per particle: a snapshot is 60 bytes per
/// disk before compression, so snapshots every 0.01 collisions per particle already cost
/// 12 kB per collision, 700 times the records.
pub const MIN_SNAPSHOT_EVERY_CPP: f64 = 0.01;

/// Most snapshots a run with `stop.until_cpp` may schedule.
pub const MAX_SNAPSHOTS: f64 = 1e6;

/// Largest config file read, in bytes.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// One experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Number of disks N.
    pub n: u64,
    /// Packing fraction η = π σ² N / (4 L²).
    pub eta: f64,
    /// Initial temperature T0 = Σ m v² / (2N).
    pub t0: f64,
    /// Disk diameter σ (the unit of length).
    pub sigma: f64,
    /// Disk mass m (the unit of mass).
    pub mass: f64,
    /// Seed of the random initial state.
    pub seed: u64,
    /// The restitution law.
    pub restitution: Law,
    /// When to stop (whichever comes first).
    pub stop: StopConfig,
    /// What to record besides every collision.
    pub record: RecordConfig,
}

/// Stop conditions; the run ends at the first one reached. At least one must be set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StopConfig {
    /// Collisions per particle, 2C/N.
    pub until_cpp: Option<f64>,
    /// Simulated time.
    pub until_time: Option<f64>,
    /// Temperature floor: stop once T falls below it.
    pub t_floor: Option<f64>,
    /// Wall-clock limit in seconds (the only condition that makes a log depend on the
    /// machine's speed).
    pub wall_limit_s: Option<f64>,
}

/// Sampling and snapshot schedules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Spacing of the linear `/energy` time grid; `null` for none.
    pub sample_dt: Option<f64>,
    /// Points per decade of the logarithmic `/energy` time grid; `null` for none.
    pub samples_per_decade: Option<u32>,
    /// First time of the logarithmic grid.
    pub log_t_min: f64,
    /// Snapshot every this many collisions per particle (0, x, 2x, …); `null`: only at the
    /// start and the end.
    pub snapshot_every_cpp: Option<f64>,
    /// What is recorded of each collision.
    pub collisions: CollisionLevel,
}

/// What a log records of each collision (`record.collisions`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CollisionLevel {
    /// t, i, j and g: every tool reads the collisions without a replay.
    #[default]
    Full,
    /// i, j and a time correction: t, g and ε come from a replay of the log, which
    /// `replay`, `stats`, `diff` and the Python reader do themselves.
    Compact,
    /// No collisions: energy samples and snapshots only.
    Off,
}

impl CollisionLevel {
    /// What the level records, for people.
    pub fn describe(self) -> &'static str {
        match self {
            CollisionLevel::Full => "recorded in full (t, i, j, g)",
            CollisionLevel::Compact => {
                "recorded compact (i, j; t, g and eps rebuilt by replaying the log)"
            }
            CollisionLevel::Off => "not recorded (energy samples and snapshots only)",
        }
    }

    /// The level's name, as in the config.
    pub fn name(self) -> &'static str {
        match self {
            CollisionLevel::Full => "full",
            CollisionLevel::Compact => "compact",
            CollisionLevel::Off => "off",
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            n: 10_000,
            eta: 0.1,
            t0: 1.0,
            sigma: 1.0,
            mass: 1.0,
            seed: 1,
            restitution: Law::PAPER,
            stop: StopConfig::default(),
            record: RecordConfig::default(),
        }
    }
}

impl Default for StopConfig {
    fn default() -> Self {
        StopConfig {
            until_cpp: Some(200.0),
            until_time: None,
            t_floor: None,
            wall_limit_s: None,
        }
    }
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            sample_dt: Some(10.0),
            samples_per_decade: Some(20),
            log_t_min: 0.01,
            snapshot_every_cpp: Some(50.0),
            collisions: CollisionLevel::Full,
        }
    }
}

/// The dotted path of the first JSON array in `v`, if any.
fn array_in(v: &serde_json::Value, at: &str) -> Option<String> {
    match v {
        serde_json::Value::Array(_) => Some(at.to_string()),
        serde_json::Value::Object(map) => map.iter().find_map(|(k, x)| {
            array_in(
                x,
                &if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                },
            )
        }),
        _ => None,
    }
}

/// `x` within [`SCALE_RANGE`].
fn scale(key: &str, x: f64) -> Result<f64> {
    let (lo, hi) = SCALE_RANGE;
    if (lo..=hi).contains(&positive(key, x)?) {
        Ok(x)
    } else {
        Err(Error::config(
            key,
            format!("must lie in [{lo:e}, {hi:e}], got {x:e}"),
        ))
    }
}

fn finite(key: &str, x: f64) -> Result<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Error::config(
            key,
            format!("must be a finite number, got {x}"),
        ))
    }
}

fn positive(key: &str, x: f64) -> Result<f64> {
    if finite(key, x)? > 0.0 {
        Ok(x)
    } else {
        Err(Error::config(key, format!("must be > 0, got {x}")))
    }
}

fn restitution_coefficient(key: &str, eps: f64) -> Result<()> {
    if finite(key, eps)? > 0.0 && eps <= 1.0 {
        Ok(())
    } else {
        Err(Error::config(key, format!("must lie in (0, 1], got {eps}")))
    }
}

/// Why a small text file (a config, a sweep file) was not read as text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextProblem {
    /// The path is a directory.
    Directory,
    /// The file is longer than the limit.
    TooLarge,
    /// The bytes are not UTF-8.
    NotUtf8,
}

/// Reads the text file at `path` of at most `limit` bytes, reading no more than that
/// (a device or a huge file is not slurped): I/O errors as [`Error::Io`], a file that
/// is not such a text as its [`TextProblem`].
pub fn read_text_file(
    path: &std::path::Path,
    limit: u64,
) -> Result<std::result::Result<String, TextProblem>> {
    use std::io::Read;
    let io = |error| Error::Io {
        path: path.to_path_buf(),
        error,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    if file.metadata().map_err(io)?.is_dir() {
        return Ok(Err(TextProblem::Directory));
    }
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Ok(Err(TextProblem::TooLarge));
    }
    Ok(String::from_utf8(bytes).map_err(|_| TextProblem::NotUtf8))
}

impl Config {
    /// Parses a JSON config; missing keys take their defaults, unknown keys are errors,
    /// and so is any JSON array (a config is objects of named keys: an array would be
    /// read by position). `source` names the text in messages (a path, or "<stdin>").
    pub fn from_json(text: &str, source: &str) -> Result<Config> {
        let parse = |message: String| Error::ConfigParse {
            source: source.to_string(),
            message,
        };
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| parse(e.to_string()))?;
        if let Some(at) = array_in(&value, "") {
            return Err(parse(format!(
                "{} is a JSON array; a config is an object of named keys (see --print-config)",
                if at.is_empty() { "the config" } else { &at }
            )));
        }
        serde_json::from_str(text).map_err(|e| parse(e.to_string()))
    }

    /// Reads and parses a config file of at most [`MAX_CONFIG_BYTES`].
    pub fn from_file(path: &std::path::Path) -> Result<Config> {
        let source = path.display().to_string();
        let text =
            read_text_file(path, MAX_CONFIG_BYTES)?.map_err(|problem| Error::ConfigParse {
                source: source.clone(),
                message: match problem {
                    TextProblem::Directory => "a directory, not a file".into(),
                    TextProblem::TooLarge => {
                        format!("larger than {MAX_CONFIG_BYTES} bytes: not a config")
                    }
                    TextProblem::NotUtf8 => "not UTF-8 text".into(),
                },
            })?;
        Config::from_json(&text, &source)
    }

    /// The config as pretty JSON, for `--print-config`.
    pub fn to_json_pretty(&self) -> String {
        serde_json::to_string_pretty(self).expect("config serialises")
    }

    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<()> {
        if self.n < 2 || self.n > N_MAX {
            return Err(Error::config(
                "n",
                format!(
                    "the number of disks must lie in [2, {N_MAX}], got {}",
                    self.n
                ),
            ));
        }
        let eta = positive("eta", self.eta)?;
        if eta < ETA_MIN {
            return Err(Error::config(
                "eta",
                format!(
                    "packing fraction {eta:e} is below {ETA_MIN:e}: the box would be so wide \
                     that positions lose the precision collisions need"
                ),
            ));
        }
        if eta > ETA_MAX {
            return Err(Error::config(
                "eta",
                format!(
                    "packing fraction {eta} is above {ETA_MAX}, where random sequential \
                     addition of disks jams: the initial placement cannot reach it"
                ),
            ));
        }
        let sigma = scale("sigma", self.sigma)?;
        scale("mass", self.mass)?;
        if finite("t0", self.t0)? < 0.0 {
            return Err(Error::config(
                "t0",
                format!("must be >= 0, got {}", self.t0),
            ));
        }
        if self.t0 > 0.0 {
            let v = (2.0 * self.t0 / self.mass).sqrt();
            let (lo, hi) = SCALE_RANGE;
            if !(lo..=hi).contains(&v) {
                return Err(Error::config(
                    "t0",
                    format!("the thermal speed sqrt(2 T0 / m) = {v:e} is outside [{lo:e}, {hi:e}]"),
                ));
            }
        }
        let l = crate::physics::theory::box_length(self.n, eta, sigma);
        if l > SCALE_RANGE.1 {
            return Err(Error::config(
                "sigma",
                format!("the box side {l:e} exceeds {:e}", SCALE_RANGE.1),
            ));
        }
        if l < crate::physics::geometry::min_box_side(sigma) {
            return Err(Error::config(
                "n",
                format!(
                    "box side {l:.3} is less than four diameters, where a pair can meet in \
                     more than one periodic image: use more disks or a lower packing fraction"
                ),
            ));
        }
        match self.restitution {
            Law::Elastic => {}
            Law::Constant { eps, tc } => {
                restitution_coefficient("restitution.eps", eps)?;
                if let Some(tc) = tc {
                    positive("restitution.tc", tc)?;
                }
            }
            Law::Step { eps_star, g_star } => {
                restitution_coefficient("restitution.eps_star", eps_star)?;
                if finite("restitution.g_star", g_star)? < 0.0 {
                    return Err(Error::config(
                        "restitution.g_star",
                        format!("must be >= 0, got {g_star}"),
                    ));
                }
            }
            Law::Viscoelastic { beta } => {
                if finite("restitution.beta", beta)? < 0.0 {
                    return Err(Error::config(
                        "restitution.beta",
                        format!("must be >= 0, got {beta}"),
                    ));
                }
                let v_thermal = (2.0 * self.t0 / self.mass).sqrt();
                let x = (beta * v_thermal).powf(0.2);
                if x > VISCO_X_MAX {
                    return Err(Error::config(
                        "restitution.beta",
                        format!(
                            "(beta * v_T)^(1/5) = {x:.3} at the initial thermal speed exceeds \
                             {VISCO_X_MAX}, the range where the truncated viscoelastic series \
                             holds; use beta <= {:.3e}",
                            VISCO_X_MAX.powi(5) / v_thermal
                        ),
                    ));
                }
            }
        }
        let s = &self.stop;
        if let Some(x) = s.until_cpp {
            positive("stop.until_cpp", x)?;
        }
        if let Some(x) = s.until_time {
            positive("stop.until_time", x)?;
        }
        if let Some(x) = s.t_floor {
            positive("stop.t_floor", x)?;
            // The temperature only falls: a floor at or above the start is met at once.
            if x >= self.t0 {
                return Err(Error::config(
                    "stop.t_floor",
                    format!(
                        "{x} is not below the initial temperature t0 = {}: the run would stop \
                         at its first collision",
                        self.t0
                    ),
                ));
            }
        }
        if let Some(x) = s.wall_limit_s {
            positive("stop.wall_limit_s", x)?;
        }
        if s.until_cpp.is_none()
            && s.until_time.is_none()
            && s.t_floor.is_none()
            && s.wall_limit_s.is_none()
        {
            return Err(Error::config(
                "stop",
                "no stop condition: set until_cpp, until_time, t_floor or wall_limit_s",
            ));
        }
        let r = &self.record;
        if let Some(dt) = r.sample_dt {
            positive("record.sample_dt", dt)?;
        }
        if let Some(k) = r.samples_per_decade {
            if !(1..=1000).contains(&k) {
                return Err(Error::config(
                    "record.samples_per_decade",
                    format!("must lie in [1, 1000], got {k}"),
                ));
            }
        }
        positive("record.log_t_min", r.log_t_min)?;
        if let Some(x) = r.snapshot_every_cpp {
            if positive("record.snapshot_every_cpp", x)? < MIN_SNAPSHOT_EVERY_CPP {
                return Err(Error::config(
                    "record.snapshot_every_cpp",
                    format!(
                        "snapshots every {x} collisions per particle would cost {:.0} bytes per \
                         collision (a snapshot is 60 bytes per disk); use at least \
                         {MIN_SNAPSHOT_EVERY_CPP}",
                        120.0 / x
                    ),
                ));
            }
            if let Some(cpp) = s.until_cpp {
                if cpp / x > MAX_SNAPSHOTS {
                    return Err(Error::config(
                        "record.snapshot_every_cpp",
                        format!(
                            "{:.3e} snapshots to reach {cpp} collisions per particle; at most \
                             {MAX_SNAPSHOTS:e}",
                            cpp / x
                        ),
                    ));
                }
            }
        }
        self.validate_sampling()
    }

    /// Collisions per unit time of the whole gas at the start, N ν(T0)/2 (Enskog).
    pub fn initial_collision_rate(&self) -> f64 {
        0.5 * self.n as f64
            * crate::physics::theory::enskog_frequency(self.eta, self.sigma, self.mass, self.t0)
    }

    /// The linear sample grid against the collisions it samples: refused when it would
    /// take more than [`MAX_SAMPLES_PER_COLLISION`] samples per collision at the start, or
    /// more than [`MAX_SAMPLES`] samples by `stop.until_time`.
    fn validate_sampling(&self) -> Result<()> {
        let Some(dt) = self.record.sample_dt else {
            return Ok(());
        };
        let rate = self.initial_collision_rate();
        if rate > 0.0 {
            let per_collision = 1.0 / (dt * rate);
            if per_collision > MAX_SAMPLES_PER_COLLISION {
                return Err(Error::config(
                    "record.sample_dt",
                    format!(
                        "a sample every {dt:e} is {per_collision:.3e} energy samples per collision \
                         at the start (the gas collides {rate:.3e} times per unit time at T0 = \
                         {}): use record.sample_dt >= {:.3e}, or null for the logarithmic grid only",
                        self.t0,
                        1.0 / (MAX_SAMPLES_PER_COLLISION * rate)
                    ),
                ));
            }
        }
        if let Some(t) = self.stop.until_time {
            if t / dt > MAX_SAMPLES {
                return Err(Error::config(
                    "record.sample_dt",
                    format!(
                        "a sample every {dt:e} to t = {t:e} is {:.3e} samples; at most {MAX_SAMPLES:e}",
                        t / dt
                    ),
                ));
            }
        }
        Ok(())
    }

    /// What a physicist should know before such a run starts (one line each): a constant
    /// ε gas cooling by Haff's law reaches a far `stop.until_cpp` only at astronomical
    /// times, with a linear sample every `record.sample_dt` until then.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let (Law::Constant { eps, tc: None }, Some(cpp), Some(dt), None) = (
            self.restitution,
            self.stop.until_cpp,
            self.record.sample_dt,
            self.stop.until_time,
        ) {
            // Haff: 2C/N = (4 / (1 − ε²)) ln(1 + t/τ_H), so t = τ_H (e^{cpp (1−ε²)/4} − 1).
            let rate =
                crate::physics::theory::haff_rate(eps, self.eta, self.sigma, self.mass, self.t0);
            if rate > 0.0 && eps < 1.0 {
                let t = ((cpp * (1.0 - eps * eps) / 4.0).exp() - 1.0) / rate;
                let advice = "consider --until-time, --t-floor or --sample-dt none (in a \
                              config: stop.until_time, stop.t_floor, record.sample_dt = null); \
                              that is if it cools homogeneously: a gas this dissipative may \
                              instead cluster and collapse (inelastic collapse), which gets \
                              there far sooner or stops the run";
                if !t.is_finite() {
                    out.push(format!(
                        "by Haff's law this gas reaches {cpp} collisions per particle only at \
                         t = (e^{:.0} - 1) t_H, with Haff's time t_H = {:.3e}: beyond any \
                         number, with an energy sample every {dt} until then: {advice}",
                        cpp * (1.0 - eps * eps) / 4.0,
                        1.0 / rate
                    ));
                } else if t / dt > 1e7 {
                    out.push(format!(
                        "by Haff's law this gas reaches {cpp} collisions per particle only at t ~ \
                         {t:.1e}, with an energy sample every {dt} until then ({:.1e} samples): \
                         {advice}",
                        t / dt
                    ));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_round_trips() {
        let c = Config::default();
        c.validate().unwrap();
        let back = Config::from_json(&c.to_json_pretty(), "test").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn a_far_target_by_haff_warns_and_says_a_collapse_may_come_first() {
        let c = Config {
            restitution: Law::Constant { eps: 0.3, tc: None },
            eta: 0.4,
            ..Config::default()
        };
        let w = c.warnings();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("by Haff's law this gas reaches 200"),
            "{}",
            w[0]
        );
        assert!(w[0].contains("inelastic collapse"), "{}", w[0]);
        // The step law (elastic below g*) and a near target warn of nothing.
        assert!(Config::default().warnings().is_empty());
        let near = Config {
            stop: StopConfig {
                until_cpp: Some(5.0),
                ..c.stop.clone()
            },
            ..c.clone()
        };
        assert!(near.warnings().is_empty());
    }

    #[test]
    fn the_smallest_box_is_four_diameters() {
        let mut c = Config {
            n: 8,
            eta: 0.3, // L = 4.58σ
            ..Config::default()
        };
        c.validate().unwrap();
        c.eta = 0.4; // L = 3.96σ
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("less than four diameters"), "{e}");
    }

    #[test]
    fn a_temperature_floor_must_lie_below_the_start() {
        let mut c = Config::default();
        c.stop.t_floor = Some(0.99);
        c.validate().unwrap();
        for floor in [1.0, 2.0] {
            c.stop.t_floor = Some(floor);
            let e = c.validate().unwrap_err().to_string();
            assert!(
                e.contains("not below the initial temperature t0 = 1"),
                "{e}"
            );
        }
    }

    #[test]
    fn partial_files_take_defaults() {
        let c = Config::from_json(r#"{"n": 500, "stop": {"until_time": 3.0}}"#, "t").unwrap();
        assert_eq!(c.n, 500);
        assert_eq!(c.stop.until_time, Some(3.0));
        assert_eq!(c.stop.until_cpp, Some(200.0)); // default kept
        assert_eq!(c.restitution, Law::PAPER);
    }

    #[test]
    fn bad_values_name_their_key() {
        type Mutation = Box<dyn Fn(&mut Config)>;
        let cases: Vec<(&str, Mutation)> = vec![
            ("eta", Box::new(|c| c.eta = 0.0)),
            ("eta", Box::new(|c| c.eta = 0.7)),
            ("eta", Box::new(|c| c.eta = f64::NAN)),
            ("n", Box::new(|c| c.n = 1)),
            // 5 disks at 0.4: a box of 3.1 diameters, where a pair can meet in two images.
            (
                "n",
                Box::new(|c| {
                    c.n = 5;
                    c.eta = 0.4
                }),
            ),
            ("t0", Box::new(|c| c.t0 = -1.0)),
            (
                "restitution.eps_star",
                Box::new(|c| {
                    c.restitution = Law::Step {
                        eps_star: 1.5,
                        g_star: 0.1,
                    }
                }),
            ),
            (
                "restitution.g_star",
                Box::new(|c| {
                    c.restitution = Law::Step {
                        eps_star: 0.5,
                        g_star: -0.1,
                    }
                }),
            ),
            (
                "restitution.eps",
                Box::new(|c| c.restitution = Law::Constant { eps: 0.0, tc: None }),
            ),
            (
                "restitution.beta",
                Box::new(|c| c.restitution = Law::Viscoelastic { beta: 1.0 }),
            ),
            (
                "stop.until_cpp",
                Box::new(|c| c.stop.until_cpp = Some(f64::INFINITY)),
            ),
            (
                "stop",
                Box::new(|c| {
                    c.stop = StopConfig {
                        until_cpp: None,
                        ..StopConfig::default()
                    }
                }),
            ),
        ];
        for (key, mutate) in cases {
            let mut c = Config::default();
            mutate(&mut c);
            match c.validate() {
                Err(Error::Config { key: k, .. }) => assert_eq!(k, key),
                other => panic!("{key}: expected a config error, got {other:?}"),
            }
        }
    }

    #[test]
    fn unknown_keys_are_refused() {
        let err = Config::from_json(r#"{"n": 10, "nn": 3}"#, "f.json").unwrap_err();
        assert!(err.to_string().contains("unknown field `nn`"), "{err}");
        assert!(Config::from_json(r#"{"stop": {"until": 3}}"#, "f").is_err());
        assert!(Config::from_json("{", "f").is_err());
    }
}
