//! Velocity statistics of one state: the scaled speed distribution against Maxwell's,
//! the Sonine coefficient a2, and the populations of the high-speed tail and of the
//! step law's interval (g*, √2 g*).

use serde::Serialize;

/// Velocity statistics of N disks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VelocityStats {
    /// Kinetic temperature T = Σ m v² / (2N).
    pub temperature: f64,
    /// Sonine coefficient a2 = ⟨c⁴⟩/2 − 1 (2D), c = v/v_T, v_T = √(2T/m); 0 for Maxwell.
    pub a2: f64,
    /// Standard error of a2, by the delta method for the ratio estimator
    /// a2 = ⟨x²⟩/(2⟨x⟩²) − 1 with x = v²/⟨v²⟩ (c scaled by the sample's own temperature):
    /// Var a2 ≈ [¼ Var(x²) + A² Var(x) − A Cov(x², x)] / N, A = ⟨x²⟩; 1/√N for Maxwell
    /// (¼·20 + 4·1 − 2·4 = 1). Not √(Var c⁴/N)/2 = √(5/N), which ignores that the
    /// temperature is estimated from the same sample.
    pub a2_error: f64,
    /// Fraction of disks with c > 2, and Maxwell's e⁻⁴.
    pub tail_c2: (f64, f64),
    /// Fraction of disks with c > 3, and Maxwell's e⁻⁹.
    pub tail_c3: (f64, f64),
    /// For the step law: fraction of disks with speed in (g*, √2 g*), and Maxwell's.
    pub step_interval: Option<(f64, f64)>,
    /// Histogram of the scaled speed c: bin centres, the measured densities of the
    /// vector c, f̃(c) = P(c) / (2πc), and Maxwell's e^{−c²}/π.
    pub distribution: Vec<DistributionBin>,
}

/// One bin of the scaled velocity distribution.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DistributionBin {
    /// Bin centre c.
    pub c: f64,
    /// Disks in the bin.
    pub count: u64,
    /// f̃(c) = P(c)/(2πc), P the speed density: the density of the 2D vector c.
    pub f: f64,
    /// Maxwell's f̃(c) = e^{−c²}/π, averaged over the bin.
    pub maxwell: f64,
}

/// Largest scaled speed binned.
pub const C_MAX: f64 = 4.0;

/// Velocity statistics of the velocities `(vx, vy)` of disks of mass `mass`, with
/// `bins` bins of c in [0, 4), and the step law's g* if any.
pub fn velocity_stats(
    vx: &[f64],
    vy: &[f64],
    mass: f64,
    bins: usize,
    g_star: Option<f64>,
) -> VelocityStats {
    let n = vx.len() as f64;
    let v2: Vec<f64> = vx.iter().zip(vy).map(|(a, b)| a * a + b * b).collect();
    let temperature = mass * v2.iter().sum::<f64>() / (2.0 * n);
    let vt2 = 2.0 * temperature / mass;
    let (mut s4, mut s6, mut s8) = (0.0, 0.0, 0.0);
    let (mut above2, mut above3, mut interval) = (0u64, 0u64, 0u64);
    let mut counts = vec![0u64; bins];
    let width = C_MAX / bins as f64;
    for &w in &v2 {
        let c2 = if vt2 > 0.0 { w / vt2 } else { 0.0 };
        s4 += c2 * c2;
        s6 += c2 * c2 * c2;
        s8 += c2 * c2 * c2 * c2;
        above2 += (c2 > 4.0) as u64;
        above3 += (c2 > 9.0) as u64;
        if let Some(g) = g_star {
            interval += (w > g * g && w < 2.0 * g * g) as u64;
        }
        let k = (c2.sqrt() / width) as usize;
        if k < bins {
            counts[k] += 1;
        }
    }
    let m4 = s4 / n;
    let a2_error = a2_standard_error(n, m4, s6 / n, s8 / n);
    let pi = std::f64::consts::PI;
    let distribution = (0..bins)
        .map(|k| {
            let (lo, hi) = (k as f64 * width, (k + 1) as f64 * width);
            // Area of the annulus in c-space: π (hi² − lo²).
            let area = pi * (hi * hi - lo * lo);
            DistributionBin {
                c: 0.5 * (lo + hi),
                count: counts[k],
                f: counts[k] as f64 / n / area,
                maxwell: ((-lo * lo).exp() - (-hi * hi).exp()) / area,
            }
        })
        .collect();
    VelocityStats {
        temperature,
        a2: m4 / 2.0 - 1.0,
        a2_error,
        tail_c2: (above2 as f64 / n, (-4.0f64).exp()),
        tail_c3: (above3 as f64 / n, (-9.0f64).exp()),
        step_interval: g_star.map(|g| {
            let u = g * g / vt2;
            (interval as f64 / n, (-u).exp() - (-2.0 * u).exp())
        }),
        distribution,
    }
}

/// The delta-method standard error of a2 from the moments of x = c² (whose mean is 1 by
/// construction): `m2` = ⟨x²⟩, `m3` = ⟨x³⟩, `m4` = ⟨x⁴⟩, over `n` disks.
fn a2_standard_error(n: f64, m2: f64, m3: f64, m4: f64) -> f64 {
    let var_x = m2 - 1.0;
    let var_x2 = m4 - m2 * m2;
    let cov = m3 - m2;
    ((0.25 * var_x2 + m2 * m2 * var_x - m2 * cov).max(0.0) / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::run::init::maxwell_velocities;

    #[test]
    fn maxwell_sample_has_a2_zero_within_its_error() {
        let n = 200_000;
        let v = maxwell_velocities(n, 1.0, 1.0, &mut Rng::from_seed(77));
        let vx: Vec<f64> = v.iter().map(|v| v.x).collect();
        let vy: Vec<f64> = v.iter().map(|v| v.y).collect();
        let s = velocity_stats(&vx, &vy, 1.0, 40, Some(0.5));
        assert!((s.temperature - 1.0).abs() < 1e-12);
        let expected_error = (1.0 / n as f64).sqrt();
        assert!(
            (s.a2_error / expected_error - 1.0).abs() < 0.1,
            "{}",
            s.a2_error
        );
        assert!(
            s.a2.abs() < 3.0 * s.a2_error,
            "a2 = {} ± {}",
            s.a2,
            s.a2_error
        );
        assert!((s.tail_c2.0 / s.tail_c2.1 - 1.0).abs() < 0.05);
        let (got, want) = s.step_interval.unwrap();
        assert!((got / want - 1.0).abs() < 0.02, "{got} vs {want}");
        for b in &s.distribution[..30] {
            let sigma = (b.maxwell / b.count.max(1) as f64).sqrt() * 4.0;
            assert!((b.f - b.maxwell).abs() < sigma.max(1e-3), "{b:?}");
        }
    }

    #[test]
    fn a2_error_is_the_spread_of_a2_over_independent_maxwell_samples() {
        // 400 samples of 1000 disks: the standard deviation of a2 over them against the
        // mean stated error (both about 1/sqrt(1000) = 0.0316); the √5-larger error of
        // √(Var c⁴/N)/2 fails this.
        let (samples, n) = (400, 1000);
        let (mut a2, mut errors) = (Vec::new(), Vec::new());
        for seed in 0..samples {
            let v = maxwell_velocities(n, 1.0, 1.0, &mut Rng::from_seed(1000 + seed));
            let vx: Vec<f64> = v.iter().map(|v| v.x).collect();
            let vy: Vec<f64> = v.iter().map(|v| v.y).collect();
            let s = velocity_stats(&vx, &vy, 1.0, 10, None);
            a2.push(s.a2);
            errors.push(s.a2_error);
        }
        let mean = a2.iter().sum::<f64>() / samples as f64;
        let spread =
            (a2.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (samples - 1) as f64).sqrt();
        let stated = errors.iter().sum::<f64>() / samples as f64;
        // The spread's own relative error over 400 samples is about 1/sqrt(800) = 3.5 %.
        assert!(
            (spread / stated - 1.0).abs() < 0.12,
            "spread {spread}, stated {stated}"
        );
        assert!((stated * (n as f64).sqrt() - 1.0).abs() < 0.1, "{stated}");
    }

    #[test]
    fn a2_detects_a_non_maxwell_distribution() {
        // All speeds equal: c⁴ = 1, a2 = -1/2.
        let n = 1000;
        let vx: Vec<f64> = (0..n).map(|k| (k as f64).cos()).collect();
        let vy: Vec<f64> = (0..n).map(|k| (k as f64).sin()).collect();
        let s = velocity_stats(&vx, &vy, 1.0, 10, None);
        assert!((s.a2 + 0.5).abs() < 1e-12);
        assert_eq!(s.step_interval, None);
    }
}
