//! Long-run invariants, checked by brute force while a run goes on (`run --check-every`):
//! no two disks overlap, the energy bookkeeping holds, momentum is conserved. The checks
//! read the engine's state and never change it, so a checked run records the same log.

use crate::engine::Stepper;
use crate::physics::geometry::Vec2;

/// Relative tolerance of every check.
pub const TOLERANCE: f64 = 1e-9;

/// What the checks found so far.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CheckReport {
    /// Checked every this many collisions (and at the end).
    pub every: u64,
    /// Checks that passed.
    pub passed: u64,
    /// Smallest centre distance seen at any check, in diameters.
    pub min_distance: f64,
    /// Largest |E(t) + dissipated − E(0)| / E(0) seen.
    pub max_energy_error: f64,
    /// Largest |P(t) − P(0)| / (m N v_T(0)) seen.
    pub max_momentum_error: f64,
    /// The first failed check, if one failed (the run stopped there).
    pub failure: Option<String>,
}

/// Checks one engine's invariants against its state when the checker was made.
#[derive(Debug, Clone)]
pub struct Checker {
    sigma: f64,
    energy0: f64,
    dissipated0: f64,
    momentum0: Vec2,
    momentum_scale: f64,
    report: CheckReport,
}

impl Checker {
    /// A checker for `engine` as it stands now (the reference for energy and momentum),
    /// checking every `every` collisions.
    pub fn new(engine: &impl Stepper, sigma: f64, mass: f64, every: u64) -> Self {
        let energy0 = engine.kinetic_energy();
        let n = engine.len() as f64;
        Checker {
            sigma,
            energy0,
            dissipated0: engine.dissipated(),
            momentum0: engine.momentum(),
            // m N v_T with v_T = sqrt(2 E / (m N)): sqrt(2 E m N).
            momentum_scale: (2.0 * energy0 * mass * n).sqrt().max(f64::MIN_POSITIVE),
            report: CheckReport {
                every,
                passed: 0,
                min_distance: f64::INFINITY,
                max_energy_error: 0.0,
                max_momentum_error: 0.0,
                failure: None,
            },
        }
    }

    /// Runs every check on `engine` after `collisions` collisions: the closest pair by
    /// brute force over a freshly built cell grid, E(t) + D(t) − D(0) = E(0), and
    /// P(t) = P(0), each to [`TOLERANCE`]. `Err` says what failed (also kept in the report).
    pub fn check(&mut self, engine: &impl Stepper, collisions: u64) -> Result<(), String> {
        let r = &mut self.report;
        let (d, i, j) = engine.closest_pair();
        let d = d / self.sigma;
        r.min_distance = r.min_distance.min(d);
        let energy = engine.kinetic_energy() + (engine.dissipated() - self.dissipated0);
        let e_err = if self.energy0 > 0.0 {
            (energy - self.energy0).abs() / self.energy0
        } else {
            energy.abs()
        };
        r.max_energy_error = r.max_energy_error.max(e_err);
        let p_err = (engine.momentum() - self.momentum0).length() / self.momentum_scale;
        r.max_momentum_error = r.max_momentum_error.max(p_err);
        let t = engine.now();
        let failure = if d < 1.0 - TOLERANCE {
            Some(format!(
                "disks {i} and {j} overlap: centre distance {d:.12} diameters at t = {t} \
                 after {collisions} collisions"
            ))
        } else if e_err > TOLERANCE {
            Some(format!(
                "energy bookkeeping off by {e_err:.3e} of E(0) at t = {t} after {collisions} collisions"
            ))
        } else if p_err > TOLERANCE {
            Some(format!(
                "momentum drifted by {p_err:.3e} (of m N v_T) at t = {t} after {collisions} collisions"
            ))
        } else {
            None
        };
        match failure {
            None => {
                r.passed += 1;
                Ok(())
            }
            Some(f) => {
                r.failure = Some(f.clone());
                Err(f)
            }
        }
    }

    /// The report so far.
    pub fn report(&self) -> &CheckReport {
        &self.report
    }
}
