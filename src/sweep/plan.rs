//! A sweep file expanded into its runs: the parameter points (the Cartesian product of
//! the varied values, keys in alphabetical order, the first key varying slowest) times
//! the replicas, each run an ordinary config, validated as `granlog run` validates it,
//! named after its point (`eta~0.1_eps_star~0.6_seed~7`).
//!
//! ```json
//! {"base": {"n": 10000, "restitution": {"law": "step", "eps_star": 0.6, "g_star": 0.1}},
//!  "vary": {"restitution.eps_star": [0.6, 0.8], "eta": {"from": 0.05, "to": 0.2, "num": 4}},
//!  "replicas": 4, "seed": 7}
//! ```
//!
//! Replica r of every point has the seed `seed + r`: the points share their initial
//! states wherever N and η agree (common random numbers: differences between points are
//! not blurred by different starts), and a run is rerun by hand with `granlog run
//! --config CONFIG` or `--seed`. Specified in `docs/sweeps.md`.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::config::Config;
use crate::error::{Error, Result};

/// Largest sweep file read.
const MAX_SWEEP_BYTES: u64 = 16 << 20;
/// Most runs a sweep may have.
pub const MAX_RUNS: usize = 1_000_000;

/// Resources of each Slurm array task, from the sweep file (flags override).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmSettings {
    /// `--time` of each task (Slurm's formats: `MM`, `HH:MM:SS`, `D-HH`, …).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    /// `--mem` of each task (`2G`, `500M`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mem: Option<String>,
    /// `--partition`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partition: Option<String>,
    /// At most this many tasks at once (`--array=…%K`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_running: Option<u32>,
}

impl SlurmSettings {
    /// Checks each setting is one Slurm reads (and one an `#SBATCH` line can hold).
    pub fn validate(&self) -> std::result::Result<(), String> {
        let ok = |v: &Option<String>, allowed: &dyn Fn(char) -> bool| {
            v.as_ref()
                .is_none_or(|v| !v.is_empty() && v.chars().all(allowed))
        };
        if !ok(&self.time, &|c| c.is_ascii_digit() || ":-".contains(c)) {
            return Err(format!(
                "slurm.time: '{}' is not a Slurm time (MM, HH:MM:SS, D-HH, …)",
                self.time.as_deref().unwrap_or("")
            ));
        }
        let mem = self.mem.as_deref().unwrap_or("1");
        let digits = mem.trim_end_matches(['K', 'M', 'G', 'T']);
        if mem.is_empty()
            || digits.is_empty()
            || !digits.chars().all(|c| c.is_ascii_digit())
            || mem.len() > digits.len() + 1
        {
            return Err(format!(
                "slurm.mem: '{mem}' is not a Slurm memory size (500M, 2G, …)"
            ));
        }
        if !ok(&self.partition, &|c| {
            c.is_ascii_alphanumeric() || "-_.,".contains(c)
        }) {
            return Err(format!(
                "slurm.partition: '{}' is not a partition name",
                self.partition.as_deref().unwrap_or("")
            ));
        }
        if self.max_running == Some(0) {
            return Err("slurm.max_running: must be at least 1".into());
        }
        Ok(())
    }
}

/// A sweep file, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// The run config every run starts from (missing keys take the defaults).
    #[serde(default = "empty_object")]
    pub base: Value,
    /// Dotted config keys and their values: a list, or a range `{"from", "to", "num"}`
    /// (`"scale": "log"` for geometric spacing).
    #[serde(default)]
    pub vary: BTreeMap<String, Value>,
    /// Runs per parameter point.
    #[serde(default = "one")]
    pub replicas: u64,
    /// Seed of replica 0; replica r has `seed + r`.
    #[serde(default = "one")]
    pub seed: u64,
    /// Slurm settings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slurm: Option<SlurmSettings>,
}

fn empty_object() -> Value {
    Value::Object(Default::default())
}

fn one() -> u64 {
    1
}

/// One run of a sweep: a row of its manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedRun {
    /// Its index, 0 … runs − 1 (the Slurm array index).
    pub index: usize,
    /// Its name: the point's parameters and its seed.
    pub name: String,
    /// Index of its parameter point.
    pub point: usize,
    /// Which replica of the point.
    pub replica: u64,
    /// Its seed.
    pub seed: u64,
    /// The varied parameters' values at its point.
    pub params: BTreeMap<String, Value>,
    /// Its config file, relative to the sweep directory.
    pub config: String,
    /// Its log, relative to the sweep directory.
    pub log: String,
}

/// A sweep expanded: every run with its config.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The sweep file.
    pub sweep: SweepFile,
    /// The runs, in index order.
    pub runs: Vec<PlannedRun>,
    /// Each run's config.
    pub configs: Vec<Config>,
}

fn sweep_error(source: &str, message: impl Into<String>) -> Error {
    Error::Sweep {
        source: source.to_string(),
        problems: vec![message.into()],
    }
}

impl SweepFile {
    /// Reads a sweep file.
    pub fn from_file(path: &Path) -> Result<SweepFile> {
        use crate::config::{read_text_file, TextProblem};
        let source = path.display().to_string();
        let text = read_text_file(path, MAX_SWEEP_BYTES)?.map_err(|problem| {
            sweep_error(
                &source,
                match problem {
                    TextProblem::Directory => "a directory, not a file",
                    TextProblem::TooLarge => "larger than 16 MiB: not a sweep file",
                    TextProblem::NotUtf8 => "not UTF-8 text",
                },
            )
        })?;
        Self::from_json(&text, &source)
    }

    /// Parses a sweep file's text; `source` names it in messages.
    pub fn from_json(text: &str, source: &str) -> Result<SweepFile> {
        serde_json::from_str(text).map_err(|e| sweep_error(source, e.to_string()))
    }

    /// Every varied key with its values, in key order.
    fn axes(&self, source: &str) -> Result<Vec<(String, Vec<Value>)>> {
        let mut axes = Vec::new();
        for (key, spec) in &self.vary {
            if key == "seed" {
                return Err(sweep_error(
                    source,
                    "vary.seed: seeds are the replicas' (give \"replicas\" and \"seed\")",
                ));
            }
            if key.is_empty() || key.split('.').any(str::is_empty) {
                return Err(sweep_error(
                    source,
                    format!("vary: '{key}' is not a config key"),
                ));
            }
            let values = values_of(key, spec).map_err(|m| sweep_error(source, m))?;
            axes.push((key.clone(), values));
        }
        Ok(axes)
    }

    /// Expands the sweep into its runs, each config validated; every bad point is
    /// named, one line each, before anything runs.
    pub fn plan(&self, source: &str) -> Result<Plan> {
        if !self.base.is_object() {
            return Err(sweep_error(
                source,
                "base: must be an object (a run config)",
            ));
        }
        if self.base.get("seed").is_some() {
            return Err(sweep_error(
                source,
                "base.seed: the seeds are the sweep's (its top-level \"seed\", plus the replica)",
            ));
        }
        if self.replicas == 0 {
            return Err(sweep_error(source, "replicas: must be at least 1"));
        }
        if let Some(slurm) = &self.slurm {
            slurm.validate().map_err(|m| sweep_error(source, m))?;
        }
        let axes = self.axes(source)?;
        let points = axes
            .iter()
            .try_fold(1usize, |n, (_, v)| n.checked_mul(v.len()))
            .unwrap_or(usize::MAX);
        let runs_total = points.saturating_mul(self.replicas as usize);
        if runs_total > MAX_RUNS {
            return Err(sweep_error(
                source,
                format!("{runs_total} runs: more than the {MAX_RUNS} a sweep may have"),
            ));
        }
        if self.seed.checked_add(self.replicas - 1).is_none() {
            return Err(sweep_error(
                source,
                "seed + replicas overflows a 64-bit seed",
            ));
        }
        let short = short_names(&axes);
        // What the base leaves out takes the default, a top-level key at a time (so
        // that `restitution.eps_star` can be varied without writing the law out, and a
        // base law is never mixed with the default's fields).
        let mut defaults = self.base.clone();
        if let (Value::Object(d), Value::Object(b)) = (
            serde_json::to_value(Config::default()).expect("the config serialises"),
            &mut defaults,
        ) {
            for (k, v) in d {
                b.entry(k).or_insert(v);
            }
        }
        let mut runs = Vec::with_capacity(runs_total);
        let mut configs = Vec::with_capacity(runs_total);
        let mut bad = Vec::new();
        let mut names = BTreeMap::new();
        for point in 0..points {
            // The point's value of each axis: the first axis varies slowest.
            let mut rest = point;
            let mut chosen = vec![0usize; axes.len()];
            for (k, (_, values)) in axes.iter().enumerate().rev() {
                chosen[k] = rest % values.len();
                rest /= values.len();
            }
            let mut base = defaults.clone();
            let mut params = BTreeMap::new();
            let mut label = Vec::new();
            for (k, (key, values)) in axes.iter().enumerate() {
                let v = &values[chosen[k]];
                set_dotted(&mut base, key, v.clone());
                params.insert(key.clone(), v.clone());
                label.push(format!("{}~{}", short[k], value_label(v, chosen[k])));
            }
            let point_label = label.join("_");
            for replica in 0..self.replicas {
                let seed = self.seed + replica;
                let mut with_seed = base.clone();
                set_dotted(&mut with_seed, "seed", Value::from(seed));
                let name = if point_label.is_empty() {
                    format!("seed~{seed}")
                } else {
                    format!("{point_label}_seed~{seed}")
                };
                let index = runs.len();
                let config = Config::from_json(&with_seed.to_string(), "")
                    .and_then(|c| c.validate().map(|()| c));
                match config {
                    Ok(c) => configs.push(c),
                    Err(e) => {
                        if replica == 0 {
                            bad.push((point, point_label.clone(), point_problem(&e)));
                        }
                        continue;
                    }
                }
                if let Some(other) = names.insert(name.clone(), index) {
                    return Err(sweep_error(
                        source,
                        format!("runs {other} and {index} would both be named {name}"),
                    ));
                }
                let file = if name.len() <= 200 {
                    name.clone()
                } else {
                    format!("run~{index}")
                };
                runs.push(PlannedRun {
                    index,
                    name,
                    point,
                    replica,
                    seed,
                    params: params.clone(),
                    config: format!("configs/{file}.json"),
                    log: format!("logs/{file}.mcap"),
                });
            }
        }
        if !bad.is_empty() {
            // The same problem at every point is the base's (or the vary's), said once.
            let problems =
                if bad.len() == points && points > 1 && bad.iter().all(|b| b.2 == bad[0].2) {
                    vec![format!("every point: {}", bad[0].2)]
                } else {
                    bad.iter()
                        .map(|(point, label, why)| format!("point {point} ({label}): {why}"))
                        .collect()
                };
            return Err(Error::Sweep {
                source: source.to_string(),
                problems,
            });
        }
        Ok(Plan {
            sweep: self.clone(),
            runs,
            configs,
        })
    }
}

/// What is wrong with a point's config, without the position in the JSON text granlog
/// made of it (not the user's file).
fn point_problem(e: &Error) -> String {
    match e {
        Error::ConfigParse { message, .. } => {
            let m = match message.rfind(" at line ") {
                Some(k) => &message[..k],
                None => message.as_str(),
            };
            format!("invalid config: {m}")
        }
        e => e.to_string(),
    }
}

/// The values of one varied key: a non-empty list, or a range.
fn values_of(key: &str, spec: &Value) -> std::result::Result<Vec<Value>, String> {
    match spec {
        Value::Array(v) if v.is_empty() => Err(format!("vary.{key}: an empty list")),
        Value::Array(v) => Ok(v.clone()),
        Value::Object(o) => {
            let allowed = ["from", "to", "num", "scale"];
            if let Some(k) = o.keys().find(|k| !allowed.contains(&k.as_str())) {
                return Err(format!(
                    "vary.{key}: '{k}' is not a range field (a range is {{\"from\", \"to\", \
                     \"num\", \"scale\": \"linear\" or \"log\"}})"
                ));
            }
            let num = |f: &str| {
                o.get(f)
                    .and_then(Value::as_f64)
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("vary.{key}.{f}: a finite number is needed"))
            };
            let (from, to) = (num("from")?, num("to")?);
            let n = o
                .get("num")
                .and_then(Value::as_u64)
                .filter(|&n| (1..=100_000).contains(&n))
                .ok_or_else(|| {
                    format!("vary.{key}.num: a whole number in [1, 100000] is needed")
                })?;
            let log = match o.get("scale").map(|s| s.as_str()) {
                None | Some(Some("linear")) => false,
                Some(Some("log")) => true,
                _ => return Err(format!("vary.{key}.scale: \"linear\" or \"log\"")),
            };
            if log && (from <= 0.0 || to <= 0.0) {
                return Err(format!("vary.{key}: a log range needs from, to > 0"));
            }
            Ok((0..n)
                .map(|k| {
                    let s = if n == 1 {
                        0.0
                    } else {
                        k as f64 / (n - 1) as f64
                    };
                    let x = if n == 1 {
                        from
                    } else if k + 1 == n {
                        to
                    } else if log {
                        from * (to / from).powf(s)
                    } else {
                        from + (to - from) * s
                    };
                    // Whole numbers stay integers (a range of n); the rest are rounded
                    // to 12 significant digits (0.15, not 0.15000000000000002).
                    if x.fract() == 0.0 && from.fract() == 0.0 && to.fract() == 0.0 && !log {
                        Value::from(x as i64)
                    } else {
                        Value::from(format!("{x:.11e}").parse::<f64>().expect("a number"))
                    }
                })
                .collect())
        }
        _ => Err(format!(
            "vary.{key}: a list of values or a range {{\"from\", \"to\", \"num\"}}"
        )),
    }
}

/// The name of each axis in run names: the last part of its key, or the whole key where
/// two last parts agree.
fn short_names(axes: &[(String, Vec<Value>)]) -> Vec<String> {
    let last = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    axes.iter()
        .map(|(k, _)| {
            let s = last(k);
            if axes.iter().filter(|(o, _)| last(o) == s).count() > 1 {
                k.clone()
            } else {
                s
            }
        })
        .collect()
}

/// A value as it appears in a run's name: numbers and strings as written (characters
/// other than letters, digits, `.`, `+` and `-` made `-`), anything else by its position
/// in the list.
fn value_label(v: &Value, position: usize) -> String {
    let text = match v {
        Value::Number(n) => n.to_string(),
        Value::String(s) => s.clone(),
        Value::Bool(b) => b.to_string(),
        _ => return format!("{position}"),
    };
    text.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || ".+-".contains(c) {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// Sets `key` (dotted) in the JSON object `v`, making the objects on the way.
fn set_dotted(v: &mut Value, key: &str, value: Value) {
    let mut at = v;
    let parts: Vec<&str> = key.split('.').collect();
    for (k, part) in parts.iter().enumerate() {
        if !at.is_object() {
            *at = empty_object();
        }
        let map = at.as_object_mut().expect("made an object");
        if k + 1 == parts.len() {
            map.insert(part.to_string(), value);
            return;
        }
        at = map.entry(part.to_string()).or_insert_with(empty_object);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(text: &str) -> Result<Plan> {
        SweepFile::from_json(text, "test")?.plan("test")
    }

    #[test]
    fn points_times_replicas_in_order_with_names_and_seeds() {
        let p = plan(
            r#"{"base": {"n": 500, "stop": {"until_cpp": 10}},
                "vary": {"restitution.eps_star": [0.6, 0.8], "eta": {"from": 0.05, "to": 0.2, "num": 3}},
                "replicas": 2, "seed": 7}"#,
        )
        .unwrap();
        assert_eq!(p.runs.len(), 12);
        let names: Vec<_> = p.runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names[0], "eta~0.05_eps_star~0.6_seed~7");
        assert_eq!(names[1], "eta~0.05_eps_star~0.6_seed~8");
        assert_eq!(names[2], "eta~0.05_eps_star~0.8_seed~7");
        assert_eq!(names[11], "eta~0.2_eps_star~0.8_seed~8");
        let c = &p.configs[11];
        assert_eq!((c.n, c.eta, c.seed), (500, 0.2, 8));
        assert_eq!(p.runs[11].point, 5);
        assert_eq!(p.runs[11].log, "logs/eta~0.2_eps_star~0.8_seed~8.mcap");
        assert_eq!(
            c.restitution,
            crate::physics::restitution::Law::Step {
                eps_star: 0.8,
                g_star: 0.1
            }
        );
    }

    #[test]
    fn bad_points_and_files_are_refused_in_one_line() {
        let e = plan(r#"{"vary": {"eta": [0.1, 0.9, 2.0]}}"#)
            .unwrap_err()
            .to_string();
        let lines: Vec<_> = e.lines().collect();
        assert_eq!(lines.len(), 2, "{e}");
        assert!(
            lines[0].starts_with("sweep test: point 1 (eta~0.9): invalid config: eta"),
            "{e}"
        );
        assert!(lines[1].starts_with("sweep test: point 2 (eta~2.0)"), "{e}");
        for (text, says) in [
            (r#"{"vary": {"seed": [1, 2]}}"#, "replicas"),
            (r#"{"vary": {"eta": []}}"#, "empty list"),
            (r#"{"vary": {"etaa": [0.1]}}"#, "etaa"),
            (r#"{"base": {"seed": 3}}"#, "base.seed"),
            (r#"{"replicas": 0}"#, "at least 1"),
            (r#"{"vary": {"eta": {"from": 0.1, "to": 0.2}}}"#, "num"),
            (r#"{"varry": {}}"#, "varry"),
        ] {
            let e = plan(text).unwrap_err().to_string();
            assert!(e.contains(says) && !e.contains('\n'), "{text}: {e}");
        }
    }

    #[test]
    fn ranges() {
        let v = values_of(
            "x",
            &serde_json::json!({"from": 1, "to": 100, "num": 3, "scale": "log"}),
        )
        .unwrap();
        assert_eq!(
            v,
            vec![Value::from(1.0), Value::from(10.0), Value::from(100.0)]
        );
        let v = values_of("n", &serde_json::json!({"from": 100, "to": 300, "num": 3})).unwrap();
        assert_eq!(
            v,
            vec![Value::from(100), Value::from(200), Value::from(300)]
        );
        let v = values_of(
            "eta",
            &serde_json::json!({"from": 0.05, "to": 0.2, "num": 4}),
        )
        .unwrap();
        assert_eq!(v, [0.05, 0.1, 0.15, 0.2].map(Value::from).to_vec());
    }
}
