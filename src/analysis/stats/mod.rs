//! Statistics from a log alone, in one streaming pass: temperature against theory, the
//! collision statistics binned in time (rate against Enskog, fraction inelastic, energy
//! loss, virial pressure), the distribution of impact speeds, and for every snapshot the
//! velocity distribution and clustering measures. Memory: the bins, the energy samples,
//! one snapshot at a time.

pub mod clustering;
pub mod velocity;

use std::path::Path;

use serde::Serialize;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::log::{read_log, Flow, LogSummary, Snapshot, Topic};
use crate::physics::restitution::Law;
use crate::physics::theory;
use crate::run::observer::{EnergySample, StopReason};

pub use clustering::{clustering, Clustering};
pub use velocity::{velocity_stats, VelocityStats};

/// Choices for [`log_stats`].
#[derive(Debug, Clone)]
pub struct StatsOptions {
    /// Time bins per decade for the collision statistics.
    pub bins_per_decade: u32,
    /// Bins of the scaled speed c in [0, 4).
    pub speed_bins: usize,
    /// Cluster link distance, in diameters.
    pub cluster_cutoff: f64,
    /// Analyse only the snapshot nearest each of these collisions per particle, within
    /// half a snapshot spacing ([`nearest_to_marks`]); all if empty.
    pub marks_cpp: Vec<f64>,
}

impl Default for StatsOptions {
    fn default() -> Self {
        StatsOptions {
            bins_per_decade: 5,
            speed_bins: 40,
            cluster_cutoff: 1.1,
            marks_cpp: Vec::new(),
        }
    }
}

/// One energy sample with the theory beside it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TemperaturePoint {
    /// Simulated time.
    pub t: f64,
    /// Collisions per particle, 2C/N.
    pub cpp: f64,
    /// Measured T (from `/energy`).
    pub temperature: f64,
    /// The sample's kinetic energy, as recorded.
    pub kinetic_energy: f64,
    /// The sample's energy dissipated since the run's start, as recorded (a resumed
    /// log's include what was dissipated before it).
    pub dissipated: f64,
    /// Haff's law with the law's ε (ε* for the step law); `None` for elastic disks.
    pub haff: Option<f64>,
    /// The step-law ODE, integrated; step law only.
    pub ode: Option<f64>,
    /// The step law's Lambert-W late-time solution, where defined.
    pub late_time: Option<f64>,
}

/// Collision statistics over one time bin [t_start, t_end).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CollisionBin {
    /// Bin start.
    pub t_start: f64,
    /// Bin end.
    pub t_end: f64,
    /// Collisions in the bin.
    pub collisions: u64,
    /// Temperature at the bin end from the collision records, (E0 − Σ losses)/N.
    pub temperature_end: f64,
    /// Collision frequency per disk, 2 C_bin / (N Δt).
    pub frequency: f64,
    /// Enskog's ν = 2√π g2 n σ √(T/m) at the bin's mean √T.
    pub enskog: f64,
    /// Fraction of the bin's collisions with ε < 1.
    pub inelastic_fraction: f64,
    /// Energy lost per unit time and per disk.
    pub loss_rate: f64,
    /// Virial pressure over n T̄: 1 + Σ σ J / (2 N T̄ Δt), J = ½ m (1+ε) g.
    pub pressure_ratio: f64,
}

/// Statistics of one snapshot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SnapshotStats {
    /// Snapshot index in the log; `None` for a state rebuilt at a chosen time.
    pub index: Option<u64>,
    /// Simulated time.
    pub t: f64,
    /// Collisions per particle.
    pub cpp: f64,
    /// Velocity statistics.
    pub velocity: VelocityStats,
    /// Clustering measures.
    pub clustering: Clustering,
}

/// Distribution of impact speeds over the whole run, scaled by the thermal speed at the
/// time of each collision: u = g / v_T(t).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImpactSpeeds {
    /// Bin centres of u.
    pub u: Vec<f64>,
    /// Measured density of u.
    pub density: Vec<f64>,
    /// The Maxwell (molecular chaos) prediction u e^{−u²/2}.
    pub maxwell: Vec<f64>,
    /// Fraction of all collisions with g ≤ g* (step law).
    pub below_g_star: Option<f64>,
}

/// Everything `granlog stats` computes.
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    /// The run's config.
    pub config: Config,
    /// Contact value g2(σ).
    pub g2: f64,
    /// Enskog's elastic equation of state P/(nT) = 1 + 2ηg2.
    pub eos_elastic: f64,
    /// 1/τ_H, if the law has a constant (or step) ε.
    pub haff_rate: Option<f64>,
    /// The step law's g0 and α.
    pub step_law: Option<(f64, f64)>,
    /// Temperature samples with theory.
    pub temperature: Vec<TemperaturePoint>,
    /// Collision statistics in logarithmic time bins.
    pub collisions: Vec<CollisionBin>,
    /// Impact speed distribution.
    pub impact_speeds: Option<ImpactSpeeds>,
    /// Per snapshot (those chosen by [`StatsOptions::marks_cpp`]).
    pub snapshots: Vec<SnapshotStats>,
    /// Collisions per particle of every snapshot in the log, chosen or not.
    pub snapshot_cpp: Vec<f64>,
    /// Collision records read.
    pub records: u64,
    /// Whether the log is complete.
    pub complete: bool,
    /// Whether a run was still writing it ([`crate::log::LogSummary::being_written`]).
    pub being_written: bool,
    /// How the run ended, if the log holds its end message: the stop reason and time.
    pub end: Option<(StopReason, f64)>,
    /// The run's warnings (`/log`, format 4 on), in order: time and message.
    pub warnings: Vec<(f64, String)>,
}

/// Scaled impact speeds binned in [0, U_MAX).
const U_MAX: f64 = 6.0;
const U_BINS: usize = 60;

struct Bins {
    edges_per_decade: f64,
    t_min: f64,
    bins: Vec<Acc>,
}

#[derive(Default, Clone)]
struct Acc {
    count: u64,
    inelastic: u64,
    loss: f64,
    impulse_sigma: f64,
    sqrt_t_start: Option<f64>,
    t_end_energy: f64,
}

impl Bins {
    /// Bin 0 is [0, t_min); bin k ≥ 1 is [t_min 10^{(k−1)/b}, t_min 10^{k/b}).
    fn index(&self, t: f64) -> usize {
        if t < self.t_min {
            0
        } else {
            1 + ((t / self.t_min).log10() * self.edges_per_decade).floor() as usize
        }
    }

    fn edges(&self, k: usize) -> (f64, f64) {
        let edge = |j: usize| {
            if j == 0 {
                0.0
            } else {
                self.t_min * 10f64.powf((j - 1) as f64 / self.edges_per_decade)
            }
        };
        (edge(k), edge(k + 1))
    }
}

/// How far from a mark (in collisions per particle) a snapshot may lie and still answer
/// it: half the snapshot spacing (any snapshot, if the run took only the first and last).
pub fn mark_tolerance(c: &Config) -> f64 {
    0.5 * c.record.snapshot_every_cpp.unwrap_or(f64::INFINITY)
}

/// Whether a snapshot at `cpp` collisions per particle answers `mark`.
pub fn near_mark(mark: f64, cpp: f64, tolerance: f64) -> bool {
    (mark - cpp).abs() <= tolerance
}

/// The snapshots (indices into `cpp`, their collisions per particle) that answer
/// `marks`: for each mark the nearest within `tolerance` (of two as near, the earlier),
/// in log order, each once. So a mark takes one snapshot, even where two lie within the
/// tolerance (a run that took only its first and last snapshots).
pub fn nearest_to_marks(marks: &[f64], cpp: &[f64], tolerance: f64) -> Vec<usize> {
    let mut chosen: Vec<usize> = marks
        .iter()
        .filter_map(|&m| {
            (0..cpp.len())
                .filter(|&k| near_mark(m, cpp[k], tolerance))
                .min_by(|&a, &b| (m - cpp[a]).abs().total_cmp(&(m - cpp[b]).abs()))
        })
        .collect();
    chosen.sort_unstable();
    chosen.dedup();
    chosen
}

/// Refuses marks that are not collisions per particle: NaN, infinite or negative.
pub fn check_marks(marks: &[f64]) -> Result<()> {
    check_finite_at_least_zero(
        "marks",
        marks,
        "must be finite numbers >= 0 (collisions per particle, 2C/N)",
    )
}

/// Refuses the option `key`'s `values` unless all are finite and ≥ 0, saying `rule` and
/// the first value refused.
fn check_finite_at_least_zero(key: &str, values: &[f64], rule: &str) -> Result<()> {
    match values.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
        Some(v) => Err(Error::argument(key, format!("{rule}, got {v}"))),
        None => Ok(()),
    }
}

/// The marks of `marks` that `stats`' snapshots answer only from afar (the nearest
/// snapshot more than a hundredth of the snapshot spacing away: a run that stopped
/// before the mark, say), said in one line (`no snapshot at a mark: answered by the
/// nearest snapshot: 2C/N = 25 by the one at 0.98`); `None` when every answered mark has
/// a snapshot at it.
pub fn distant_marks(stats: &Stats, marks: &[f64]) -> Option<String> {
    let cpp = &stats.snapshot_cpp;
    let tolerance = mark_tolerance(&stats.config);
    let spacing = match stats.config.record.snapshot_every_cpp {
        Some(s) => s,
        None => cpp.iter().copied().fold(0.0, f64::max),
    };
    let close = (0.01 * spacing).max(4.0 / stats.config.n as f64);
    let far: Vec<String> = marks
        .iter()
        .filter_map(|&m| {
            let k = *nearest_to_marks(&[m], cpp, tolerance).first()?;
            ((m - cpp[k]).abs() > close).then(|| {
                format!(
                    "2C/N = {m} by the one at {}",
                    (cpp[k] * 100.0).round() / 100.0
                )
            })
        })
        .collect();
    (!far.is_empty()).then(|| {
        format!(
            "no snapshot at {}: answered by the nearest snapshot: {}",
            if far.len() == 1 {
                "a mark"
            } else {
                "some marks"
            },
            far.join(", ")
        )
    })
}

/// The marks that no snapshot (at `cpp` collisions per particle each) answers.
pub fn unmatched_marks(marks: &[f64], cpp: &[f64], tolerance: f64) -> Vec<f64> {
    marks
        .iter()
        .copied()
        .filter(|&m| !cpp.iter().any(|&c| near_mark(m, c, tolerance)))
        .collect()
}

/// The marks of `marks` (2C/N) that no snapshot of `stats` answers, said in one line
/// (`no snapshot near 2C/N = … (the log's snapshots are at 2C/N = …)`), and whether none
/// of them is answered; `None` when every mark is.
pub fn unanswered_marks(stats: &Stats, marks: &[f64]) -> Option<(String, bool)> {
    let tolerance = mark_tolerance(&stats.config);
    let missing = unmatched_marks(marks, &stats.snapshot_cpp, tolerance);
    if missing.is_empty() {
        return None;
    }
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let cpps: Vec<f64> = stats
        .snapshot_cpp
        .iter()
        .map(|c| (c * 100.0).round() / 100.0)
        .collect();
    let message = format!(
        "no snapshot near 2C/N = {} (the log's snapshots are at 2C/N = {})",
        list(&missing),
        list(&cpps)
    );
    Some((message, missing.len() == marks.len()))
}

/// Velocity and clustering statistics of one state (a recorded snapshot, or one rebuilt
/// by [`crate::analysis::replay::state_at`]).
pub fn state_stats(c: &Config, snap: &Snapshot, options: &StatsOptions) -> SnapshotStats {
    let g_star = match c.restitution {
        Law::Step { g_star, .. } => Some(g_star),
        _ => None,
    };
    let pos: Vec<_> = snap
        .x
        .iter()
        .zip(&snap.y)
        .map(|(&x, &y)| crate::physics::geometry::Vec2::new(x, y))
        .collect();
    let l = theory::box_length(c.n, c.eta, c.sigma);
    SnapshotStats {
        index: Some(snap.index),
        t: snap.time,
        cpp: 2.0 * snap.collisions as f64 / c.n as f64,
        velocity: velocity_stats(&snap.vx, &snap.vy, c.mass, options.speed_bins, g_star),
        clustering: clustering(&pos, l, c.sigma, options.cluster_cutoff),
    }
}

/// Refuses times that are not finite or negative (`--times`), in one line.
pub fn check_times(times: &[f64]) -> Result<()> {
    check_finite_at_least_zero("times", times, "must be finite times >= 0")
}

/// [`state_stats`] of a state rebuilt from the log at a chosen time: without an index, as
/// it is no recorded snapshot.
pub fn rebuilt_state_stats(c: &Config, state: &Snapshot, options: &StatsOptions) -> SnapshotStats {
    SnapshotStats {
        index: None,
        ..state_stats(c, state, options)
    }
}

/// Adds to `stats` (of the log at `path`) the exact states at simulated `times`, each
/// rebuilt from the log ([`crate::analysis::replay::state_at`]: the last snapshot before
/// it, then the collision records up to it) and listed with the snapshots in time order,
/// without an index (a snapshot keeps its place before a state at its time). Times must
/// be finite and ≥ 0; a time past the log's end is refused by the replay.
pub fn add_states_at(
    path: &Path,
    stats: &mut Stats,
    times: &[f64],
    options: &StatsOptions,
) -> Result<()> {
    check_times(times)?;
    for &t in times {
        let (config, state) = crate::analysis::replay::state_at(path, t)?;
        stats
            .snapshots
            .push(rebuilt_state_stats(&config, &state, options));
    }
    stats.snapshots.sort_by(|a, b| a.t.total_cmp(&b.t));
    Ok(())
}

/// Computes the statistics of the log at `path`. `progress` gets the records read.
pub fn log_stats(
    path: &Path,
    options: &StatsOptions,
    mut progress: impl FnMut(u64),
) -> Result<Stats> {
    check_marks(&options.marks_cpp)?;
    let mut config: Option<Config> = None;
    let mut samples: Vec<EnergySample> = Vec::new();
    let mut snapshots: Vec<SnapshotStats> = Vec::new();
    let mut snapshot_cpp: Vec<f64> = Vec::new();
    // T from the records: the kinetic energy of the last energy sample reached (by its
    // collision count), less the losses of the records since. Re-anchored at every
    // sample, the sum never loses the precision of a gas cooled by many decades.
    let mut resolver: Option<crate::analysis::records::Resolver> = None;
    let mut anchors: std::collections::VecDeque<(u64, f64)> = Default::default();
    let mut anchor: Option<f64> = None;
    let mut lost = 0.0;
    let mut records = 0u64;
    let mut bins: Option<Bins> = None;
    let mut u_hist = vec![0u64; U_BINS];
    let mut below = 0u64;
    let summary: LogSummary = read_log(path, |msg| {
        let bad = |m: String| Error::bad_log(path, m);
        match msg.topic {
            Topic::Run => {
                if let Some(c) = crate::analysis::replay::start_config(path, msg)? {
                    bins = Some(Bins {
                        edges_per_decade: options.bins_per_decade as f64,
                        t_min: c.record.log_t_min,
                        bins: Vec::new(),
                    });
                    config = Some(c);
                }
            }
            Topic::Log => {}
            Topic::Energy => {
                let s = msg.energy().map_err(bad)?;
                // A run that stops on a sample-grid point records that state twice: the
                // grid's sample, then the end's. One row of the series stands for it.
                let repeats = |p: &EnergySample| p.t == s.t && p.collisions == s.collisions;
                if s.grid == "end" && samples.last().is_some_and(repeats) {
                    return Ok(Flow::Continue);
                }
                anchors.push_back((s.collisions, s.kinetic_energy));
                samples.push(s);
            }
            Topic::Snapshots => {
                let c = config
                    .as_ref()
                    .ok_or_else(|| bad("snapshot before /run start".into()))?;
                let snap = msg.snapshot().map_err(bad)?;
                if resolver.is_none() {
                    resolver = Some(crate::analysis::records::Resolver::new(c, &snap));
                }
                let n = c.n as f64;
                let cpp = 2.0 * snap.collisions as f64 / n;
                snapshot_cpp.push(cpp);
                let tolerance = mark_tolerance(c);
                let wanted = options.marks_cpp.is_empty()
                    || options
                        .marks_cpp
                        .iter()
                        .any(|&m| near_mark(m, cpp, tolerance));
                if wanted {
                    snapshots.push(state_stats(c, &snap, options));
                }
            }
            Topic::Collisions => {
                let c = config
                    .as_ref()
                    .ok_or_else(|| bad("collisions before /run start".into()))?;
                if anchors.is_empty() && anchor.is_none() {
                    return Err(bad("collisions before the first energy sample".into()));
                }
                let mut batch = msg.collisions().map_err(bad)?;
                let resolver = resolver
                    .as_mut()
                    .ok_or_else(|| bad("collisions before the first snapshot".into()))?;
                resolver
                    .resolve(&mut batch)
                    .map_err(|m| bad(format!("the log does not replay: {m}")))?;
                let bins = bins.as_mut().expect("set with the config");
                let n = c.n as f64;
                let g_star = match c.restitution {
                    Law::Step { g_star, .. } => Some(g_star),
                    _ => None,
                };
                for k in 0..batch.len() {
                    let r = batch.get(k);
                    let index = batch.first_index + k as u64;
                    while let Some(&(c, e)) = anchors.front() {
                        if c > index {
                            break;
                        }
                        anchors.pop_front();
                        if c == index || anchor.is_none() {
                            (anchor, lost) = (Some(e), 0.0);
                        }
                    }
                    let e_start = anchor.expect("set from the first sample");
                    let temperature = (e_start - lost) / n;
                    let b = bins.index(r.t);
                    if b >= bins.bins.len() {
                        bins.bins.resize(b + 1, Acc::default());
                    }
                    let acc = &mut bins.bins[b];
                    if acc.sqrt_t_start.is_none() {
                        acc.sqrt_t_start = Some(temperature.max(0.0).sqrt());
                    }
                    let loss = crate::physics::collision::energy_loss(r.g, r.eps, c.mass);
                    lost += loss;
                    acc.count += 1;
                    acc.inelastic += (r.eps < 1.0) as u64;
                    acc.loss += loss;
                    acc.impulse_sigma += c.sigma * 0.5 * c.mass * (1.0 + r.eps) * r.g;
                    acc.t_end_energy = e_start - lost;
                    let vt = (2.0 * temperature / c.mass).sqrt();
                    if vt > 0.0 {
                        let u = r.g / vt;
                        let kbin = (u / U_MAX * U_BINS as f64) as usize;
                        if kbin < U_BINS {
                            u_hist[kbin] += 1;
                        }
                    }
                    if let Some(g) = g_star {
                        below += (r.g <= g) as u64;
                    }
                }
                records += batch.len() as u64;
                progress(records);
            }
        }
        Ok(Flow::Continue)
    })?;
    let config = config.ok_or_else(|| Error::bad_log(path, "no /run start message"))?;
    let n = config.n as f64;
    let g2 = theory::g2_contact(config.eta);
    let eps_for_haff = match config.restitution {
        Law::Constant { eps, .. } => Some(eps),
        Law::Step { eps_star, .. } => Some(eps_star),
        _ => None,
    };
    let haff_rate = eps_for_haff
        .map(|e| theory::haff_rate(e, config.eta, config.sigma, config.mass, config.t0));
    // The step law's constants scale with √T0: none for a gas at rest (T0 = 0).
    let step_law = match config.restitution {
        Law::Step { eps_star, g_star } if config.t0 > 0.0 => Some(theory::step_law_constants(
            eps_star,
            g_star,
            config.eta,
            config.sigma,
            config.mass,
            config.t0,
        )),
        _ => None,
    };
    let times: Vec<f64> = samples.iter().map(|s| s.t).collect();
    let ode = step_law.map(|(g0, alpha)| theory::step_law_temperatures(g0, alpha, &times));
    let temperature = samples
        .iter()
        .enumerate()
        .map(|(k, s)| TemperaturePoint {
            t: s.t,
            cpp: s.collisions_per_particle,
            temperature: s.temperature,
            kinetic_energy: s.kinetic_energy,
            dissipated: s.dissipated,
            haff: haff_rate.map(|r| theory::haff_temperature(config.t0, r, s.t)),
            ode: ode.as_ref().map(|o| o[k] * config.t0),
            late_time: step_law
                .and_then(|(g0, a)| theory::step_law_late_time(g0, a, s.t))
                .map(|x| x * config.t0),
        })
        .collect();

    let end_t = summary
        .end
        .as_ref()
        .map(|e| e.t)
        .or(summary.collision_span.map(|s| s.1));
    // A resumed log starts later than t = 0: its first bin is counted from its start.
    let start_t = samples.first().map_or(0.0, |s| s.t);
    let collisions = match bins {
        None => Vec::new(),
        Some(b) => {
            let mut out = Vec::new();
            let mut energy_before = samples.first().map_or(0.0, |s| s.kinetic_energy);
            for (k, acc) in b.bins.iter().enumerate() {
                let (start, mut end) = b.edges(k);
                let start = start.max(start_t);
                if let Some(te) = end_t {
                    end = end.min(te);
                }
                if acc.count == 0 || end <= start {
                    continue;
                }
                let dt = end - start;
                let t_end = acc.t_end_energy / n;
                let sqrt_mean = 0.5 * (acc.sqrt_t_start.unwrap_or(0.0) + t_end.max(0.0).sqrt());
                let t_mean = 0.5 * (energy_before / n + t_end);
                energy_before = acc.t_end_energy;
                out.push(CollisionBin {
                    t_start: start,
                    t_end: end,
                    collisions: acc.count,
                    temperature_end: t_end,
                    frequency: 2.0 * acc.count as f64 / (n * dt),
                    enskog: theory::enskog_frequency(
                        config.eta,
                        config.sigma,
                        config.mass,
                        sqrt_mean * sqrt_mean,
                    ),
                    inelastic_fraction: acc.inelastic as f64 / acc.count as f64,
                    loss_rate: acc.loss / (n * dt),
                    pressure_ratio: 1.0 + acc.impulse_sigma / (2.0 * n * t_mean * dt),
                });
            }
            out
        }
    };
    let total: u64 = u_hist.iter().sum();
    let width = U_MAX / U_BINS as f64;
    // None for a log without collision records: nothing to histogram.
    let impact_speeds =
        (config.record.collisions != crate::config::CollisionLevel::Off).then(|| ImpactSpeeds {
            u: (0..U_BINS).map(|k| (k as f64 + 0.5) * width).collect(),
            density: u_hist
                .iter()
                .map(|&c| c as f64 / (total.max(1) as f64 * width))
                .collect(),
            maxwell: (0..U_BINS)
                .map(|k| {
                    let (a, b) = (k as f64 * width, (k + 1) as f64 * width);
                    ((-a * a / 2.0).exp() - (-b * b / 2.0).exp()) / width
                })
                .collect(),
            below_g_star: step_law.map(|_| below as f64 / records.max(1) as f64),
        });
    if !options.marks_cpp.is_empty() {
        // Every snapshot within the tolerance was analysed; the nearest ones are kept.
        let cpp: Vec<f64> = snapshots.iter().map(|s| s.cpp).collect();
        let tolerance = mark_tolerance(&config);
        let keep = nearest_to_marks(&options.marks_cpp, &cpp, tolerance);
        snapshots = std::mem::take(&mut snapshots)
            .into_iter()
            .enumerate()
            .filter_map(|(k, s)| keep.contains(&k).then_some(s))
            .collect();
    }
    Ok(Stats {
        eos_elastic: theory::compressibility(config.eta),
        g2,
        haff_rate,
        step_law,
        temperature,
        collisions,
        impact_speeds,
        snapshots,
        snapshot_cpp,
        records,
        complete: summary.complete(),
        being_written: summary.being_written,
        end: summary.end.as_ref().map(|e| (e.stop_reason, e.t)),
        warnings: summary
            .notes
            .iter()
            .filter(|(_, level, _)| *level >= 3)
            .map(|(t, _, m)| (*t, m.clone()))
            .collect(),
        config,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mark_takes_the_one_snapshot_nearest_it() {
        // Only the first and last snapshots (tolerance: any): the nearest one.
        let cpp = [0.0, 0.3];
        assert_eq!(nearest_to_marks(&[0.0], &cpp, f64::INFINITY), vec![0]);
        assert_eq!(nearest_to_marks(&[0.2], &cpp, f64::INFINITY), vec![1]);
        assert_eq!(
            nearest_to_marks(&[0.0, 0.25], &cpp, f64::INFINITY),
            vec![0, 1]
        );
        // Every 50 cpp: two marks near one snapshot take it once; a tie takes the earlier;
        // a mark too far takes none.
        let cpp = [0.0, 50.0, 100.0, 150.0];
        assert_eq!(nearest_to_marks(&[49.0, 51.0], &cpp, 25.0), vec![1]);
        assert_eq!(nearest_to_marks(&[75.0], &cpp, 25.0), vec![1]);
        assert_eq!(nearest_to_marks(&[200.0], &cpp, 25.0), Vec::<usize>::new());
        assert_eq!(nearest_to_marks(&[150.0, 0.0], &cpp, 25.0), vec![0, 3]);
    }
}
