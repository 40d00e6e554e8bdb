//! Statistics over the replicas of each parameter point of a sweep: each complete run's
//! log read once (its energy samples and snapshots; the collision records are not
//! needed), its numbers added to running sums of its point, so memory is bounded by
//! points × samples, never by the number of runs.
//!
//! For a quantity x over the n replicas of a point: the mean x̄ = Σx/n and the standard
//! error of the mean s/√n, s² = Σ(x − x̄)²/(n − 1) (Welford's update, stable in one
//! pass); none for n = 1.
//!
//! - **temperature**: T and 2C/N at each time of the common energy-sample grid (the
//!   sample times every replica of the point has, bit for bit: the grids are the
//!   config's, not the dynamics');
//! - **snapshots**: at each snapshot index (the snapshot marks 2C/N = k ×
//!   `snapshot_every_cpp`), its time, 2C/N, the Sonine coefficient a2, the fraction of
//!   fast disks (c > 2), the largest cluster, S(k) at the smallest wavenumber and the
//!   density variance at each coarse-graining scale, as `granlog stats` computes them.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::Value;

use crate::analysis::stats::clustering::COARSE_SIZES;
use crate::analysis::stats::{state_stats, StatsOptions};
use crate::error::{Error, Result};
use crate::log::{read_log, Flow, Topic};

use super::status::{run_status, State};
use super::SweepDir;

/// Running mean and squared deviations of one quantity (Welford).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Welford {
    n: u64,
    mean: f64,
    m2: f64,
}

impl Welford {
    /// Adds one value.
    pub fn add(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }

    /// Values added.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Their mean (NaN for none).
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.mean
        }
    }

    /// The standard error of the mean, s/√n; `None` below two values.
    pub fn standard_error(&self) -> Option<f64> {
        (self.n >= 2).then(|| (self.m2 / (self.n - 1) as f64 / self.n as f64).sqrt())
    }
}

/// A mean with its standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    /// The mean over the replicas.
    pub mean: f64,
    /// Its standard error (`null` for one replica).
    pub se: Option<f64>,
}

impl From<&Welford> for Estimate {
    fn from(w: &Welford) -> Self {
        Estimate {
            mean: w.mean(),
            se: w.standard_error(),
        }
    }
}

/// One point of the sweep and its replicas.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointSummary {
    /// The point's index.
    pub point: usize,
    /// Its parameters.
    pub params: BTreeMap<String, Value>,
    /// Replicas planned.
    pub replicas: u64,
    /// Replicas complete (the ones averaged).
    pub complete: u64,
}

/// T(t) of one point at one time of its common grid.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TemperatureRow {
    /// The point.
    pub point: usize,
    /// Simulated time.
    pub t: f64,
    /// Replicas averaged.
    pub replicas: u64,
    /// Temperature.
    pub temperature: Estimate,
    /// Collisions per particle, 2C/N.
    pub cpp: Estimate,
}

/// The snapshot statistics of one point at one snapshot index.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SnapshotRow {
    /// The point.
    pub point: usize,
    /// Snapshot index (mark k: 2C/N ≈ k × `snapshot_every_cpp`).
    pub snapshot: u64,
    /// Replicas averaged.
    pub replicas: u64,
    /// Its time.
    pub t: Estimate,
    /// Its collisions per particle.
    pub cpp: Estimate,
    /// Sonine coefficient a2.
    pub a2: Estimate,
    /// Fraction of disks with c > 2 (Maxwell: e⁻⁴ = 0.0183).
    pub tail_c2: Estimate,
    /// Largest cluster, as a fraction of N.
    pub largest_cluster: Estimate,
    /// Structure factor at the smallest wavenumber shell.
    pub structure_factor_k1: Estimate,
    /// Var(N_box)/⟨N_box⟩ for boxes of each nominal side ℓ (σ; the actual side is the
    /// smallest that tiles the box and is at least ℓσ): (ℓ, estimate).
    pub density_variance: Vec<(f64, Estimate)>,
}

/// Everything `granlog sweep stats` gives.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ensemble {
    /// The sweep's varied keys.
    pub keys: Vec<String>,
    /// Each point.
    pub points: Vec<PointSummary>,
    /// T(t) per point.
    pub temperature: Vec<TemperatureRow>,
    /// Snapshot statistics per point.
    pub snapshots: Vec<SnapshotRow>,
}

#[derive(Default)]
struct SnapshotSums {
    t: Welford,
    cpp: Welford,
    a2: Welford,
    tail_c2: Welford,
    largest_cluster: Welford,
    s_k1: Welford,
    density_variance: BTreeMap<u64, Welford>,
}

#[derive(Default)]
struct PointSums {
    /// Keyed by the bits of t.
    temperature: BTreeMap<u64, (Welford, Welford)>,
    snapshots: BTreeMap<u64, SnapshotSums>,
    complete: u64,
}

/// The ensemble statistics of the complete runs of `sweep`; `progress` is told each run
/// read (index, runs in all).
pub fn ensemble(sweep: &SweepDir, mut progress: impl FnMut(usize, usize)) -> Result<Ensemble> {
    let mut sums: BTreeMap<usize, PointSums> = BTreeMap::new();
    let mut planned: BTreeMap<usize, (BTreeMap<String, Value>, u64)> = BTreeMap::new();
    let options = StatsOptions::default();
    for (k, run) in sweep.runs.iter().enumerate() {
        progress(k, sweep.runs.len());
        let entry = planned
            .entry(run.point)
            .or_insert_with(|| (run.params.clone(), 0));
        entry.1 += 1;
        let config = sweep.config(run)?;
        if run_status(sweep, run, &config).state != State::Complete {
            continue;
        }
        let point = sums.entry(run.point).or_default();
        point.complete += 1;
        let path = sweep.log_path(run);
        read_log(&path, |m| {
            match m.topic {
                Topic::Energy => {
                    let s = m.energy().map_err(|e| Error::bad_log(&path, e))?;
                    let (t, c) = point.temperature.entry(s.t.to_bits()).or_default();
                    t.add(s.temperature);
                    c.add(s.collisions_per_particle);
                }
                Topic::Snapshots => {
                    let snap = m.snapshot().map_err(|e| Error::bad_log(&path, e))?;
                    let st = state_stats(&config, &snap, &options);
                    let s = point.snapshots.entry(snap.index).or_default();
                    s.t.add(st.t);
                    s.cpp.add(st.cpp);
                    s.a2.add(st.velocity.a2);
                    s.tail_c2.add(st.velocity.tail_c2.0);
                    s.largest_cluster.add(st.clustering.largest_cluster);
                    if let Some(&(_, sk)) = st.clustering.structure_factor.first() {
                        s.s_k1.add(sk);
                    }
                    // By the nominal scale ℓ of each box (its side is the smallest
                    // tiling of the box at least ℓσ): comparable across N and η.
                    for (&(_, v), l) in st.clustering.density_variance.iter().zip(COARSE_SIZES) {
                        s.density_variance.entry(l.to_bits()).or_default().add(v);
                    }
                }
                _ => {}
            }
            Ok(Flow::Continue)
        })?;
    }
    let mut out = Ensemble {
        keys: sweep.sweep.vary.keys().cloned().collect(),
        points: Vec::new(),
        temperature: Vec::new(),
        snapshots: Vec::new(),
    };
    for (point, (params, replicas)) in planned {
        let s = sums.remove(&point).unwrap_or_default();
        out.points.push(PointSummary {
            point,
            params,
            replicas,
            complete: s.complete,
        });
        // The common grid: the times every complete replica has.
        for (bits, (t, c)) in &s.temperature {
            if t.count() == s.complete {
                out.temperature.push(TemperatureRow {
                    point,
                    t: f64::from_bits(*bits),
                    replicas: t.count(),
                    temperature: t.into(),
                    cpp: c.into(),
                });
            }
        }
        for (index, v) in &s.snapshots {
            out.snapshots.push(SnapshotRow {
                point,
                snapshot: *index,
                replicas: v.a2.count(),
                t: (&v.t).into(),
                cpp: (&v.cpp).into(),
                a2: (&v.a2).into(),
                tail_c2: (&v.tail_c2).into(),
                largest_cluster: (&v.largest_cluster).into(),
                structure_factor_k1: (&v.s_k1).into(),
                density_variance: v
                    .density_variance
                    .iter()
                    .map(|(l, w)| (f64::from_bits(*l), w.into()))
                    .collect(),
            });
        }
    }
    Ok(out)
}

/// A number in a CSV cell, shortest to read back exactly: plain, or with an exponent
/// outside [1e-4, 1e15).
fn cell(x: f64) -> String {
    if x == 0.0 || (x.is_finite() && (1e-4..1e15).contains(&x.abs())) {
        format!("{x}")
    } else if x.is_finite() {
        format!("{x:e}")
    } else {
        String::new()
    }
}

fn est(e: &Estimate) -> String {
    format!("{},{}", cell(e.mean), e.se.map_or(String::new(), cell))
}

/// A CSV field: as it is, or quoted (with its quotes doubled) when it holds a comma, a
/// quote or a line break.
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// The varied parameters' cells: strings as they are, other values as JSON (an object
/// value quoted, so that it reads back).
fn param_cells(keys: &[String], params: &BTreeMap<String, Value>) -> String {
    keys.iter()
        .map(|k| match params.get(k) {
            Some(Value::String(s)) => csv_field(s),
            Some(v) => csv_field(&v.to_string()),
            None => String::new(),
        })
        .collect::<Vec<_>>()
        .join(",")
}

impl Ensemble {
    /// The temperature table as tidy CSV: the varied parameters, then `point, t, n,
    /// temperature, temperature_se, cpp, cpp_se`; one row per point and time.
    pub fn temperature_csv(&self) -> String {
        let mut s = self.header(&[
            "t",
            "replicas",
            "temperature",
            "temperature_se",
            "cpp",
            "cpp_se",
        ]);
        for r in &self.temperature {
            let p = &self.points[r.point];
            s.push_str(&format!(
                "{}{},{},{},{}\n",
                self.lead(p),
                cell(r.t),
                r.replicas,
                est(&r.temperature),
                est(&r.cpp)
            ));
        }
        s
    }

    /// The snapshot table as tidy CSV: the varied parameters, then `point, snapshot, n`
    /// and each measure with its standard error; one row per point and snapshot.
    pub fn snapshots_csv(&self) -> String {
        let scales: Vec<f64> = self
            .snapshots
            .iter()
            .flat_map(|r| r.density_variance.iter().map(|(l, _)| *l))
            .fold(Vec::new(), |mut v, l| {
                if !v.contains(&l) {
                    v.push(l);
                }
                v
            });
        let mut names: Vec<String> = [
            "snapshot",
            "replicas",
            "t",
            "t_se",
            "cpp",
            "cpp_se",
            "a2",
            "a2_se",
            "tail_c2",
            "tail_c2_se",
            "largest_cluster",
            "largest_cluster_se",
            "structure_factor_k1",
            "structure_factor_k1_se",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for l in &scales {
            names.push(format!("density_variance_l{l}"));
            names.push(format!("density_variance_l{l}_se"));
        }
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let mut s = self.header(&refs);
        for r in &self.snapshots {
            let p = &self.points[r.point];
            let mut row = format!(
                "{}{},{},{},{},{},{},{},{}",
                self.lead(p),
                r.snapshot,
                r.replicas,
                est(&r.t),
                est(&r.cpp),
                est(&r.a2),
                est(&r.tail_c2),
                est(&r.largest_cluster),
                est(&r.structure_factor_k1)
            );
            for l in &scales {
                let e = r
                    .density_variance
                    .iter()
                    .find(|(x, _)| x == l)
                    .map(|(_, e)| *e);
                row.push(',');
                row.push_str(&e.map_or(",".to_string(), |e| est(&e)));
            }
            row.push('\n');
            s.push_str(&row);
        }
        s
    }

    fn header(&self, rest: &[&str]) -> String {
        let mut cols: Vec<String> = self.keys.iter().map(|k| csv_field(k)).collect();
        cols.push("point".into());
        cols.extend(rest.iter().map(|s| s.to_string()));
        cols.join(",") + "\n"
    }

    fn lead(&self, p: &PointSummary) -> String {
        let params = param_cells(&self.keys, &p.params);
        if self.keys.is_empty() {
            format!("{},", p.point)
        } else {
            format!("{params},{},", p.point)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welford_is_the_textbook_mean_and_standard_error() {
        let xs = [1.0, 2.0, 4.0, 7.0];
        let mut w = Welford::default();
        xs.iter().for_each(|&x| w.add(x));
        assert_eq!(w.mean(), 3.5);
        let var = xs.iter().map(|x| (x - 3.5f64).powi(2)).sum::<f64>() / 3.0;
        assert!((w.standard_error().unwrap() - (var / 4.0).sqrt()).abs() < 1e-15);
        let mut one = Welford::default();
        one.add(2.0);
        assert_eq!(one.standard_error(), None);
    }
}
