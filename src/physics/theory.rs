//! Kinetic theory of a 2D gas of hard disks: the closed-form quantities that the tests
//! and the analysis tools compare the simulation against.
//!
//! Conventions (DESIGN.md §3): dimension d = 2, disk diameter σ, mass m,
//! temperature T = Σ m v² / (d N), packing fraction η = π σ² n / 4.

use std::f64::consts::PI;

/// Number density n = 4η / (π σ²) from the packing fraction η.
///
/// ```
/// let n = granlog::physics::theory::number_density(0.1, 1.0);
/// assert!((n - 0.127324).abs() < 1e-6);
/// ```
pub fn number_density(eta: f64, sigma: f64) -> f64 {
    4.0 * eta / (PI * sigma * sigma)
}

/// Side L = √(N / n) of the square periodic box holding N disks at packing fraction η.
///
/// ```
/// let l = granlog::physics::theory::box_length(100_000, 0.1, 1.0);
/// assert!((l - 886.227).abs() < 1e-3);
/// ```
pub fn box_length(n_disks: u64, eta: f64, sigma: f64) -> f64 {
    (n_disks as f64 / number_density(eta, sigma)).sqrt()
}

/// Contact value of the pair distribution function of hard disks (Henderson):
/// g2(σ) = (1 − 7η/16) / (1 − η)².
///
/// ```
/// let g2 = granlog::physics::theory::g2_contact(0.1);
/// assert!((g2 - 1.180556).abs() < 1e-6);
/// ```
pub fn g2_contact(eta: f64) -> f64 {
    (1.0 - 7.0 * eta / 16.0) / ((1.0 - eta) * (1.0 - eta))
}

/// Enskog collision frequency per disk, ν = 2√π g2(σ) n σ √(T/m).
///
/// The collision rate of the whole system is N ν / 2 (each collision involves two disks).
///
/// ```
/// let nu = granlog::physics::theory::enskog_frequency(0.1, 1.0, 1.0, 1.0);
/// assert!((nu - 0.532846).abs() < 1e-6);
/// ```
pub fn enskog_frequency(eta: f64, sigma: f64, mass: f64, temperature: f64) -> f64 {
    2.0 * PI.sqrt()
        * g2_contact(eta)
        * number_density(eta, sigma)
        * sigma
        * (temperature / mass).sqrt()
}

/// Inverse Haff time 1/τ_H = ½ (1 − ε²) g2(σ) σ n √(π T0 / m) for constant restitution ε.
///
/// (The step-law paper writes this rate as τ_H; it has the dimension of an inverse time.)
///
/// ```
/// let rate = granlog::physics::theory::haff_rate(0.6, 0.1, 1.0, 1.0, 1.0);
/// assert!((1.0 / rate - 11.7295).abs() < 1e-3);
/// ```
pub fn haff_rate(eps: f64, eta: f64, sigma: f64, mass: f64, t0: f64) -> f64 {
    0.5 * (1.0 - eps * eps)
        * g2_contact(eta)
        * sigma
        * number_density(eta, sigma)
        * (PI * t0 / mass).sqrt()
}

/// Haff's law T(t) = T0 / (1 + t/τ_H)², with `rate` = 1/τ_H from [`haff_rate`].
///
/// ```
/// let t = granlog::physics::theory::haff_temperature(1.0, 0.5, 2.0);
/// assert!((t - 0.25).abs() < 1e-15);
/// ```
pub fn haff_temperature(t0: f64, rate: f64, time: f64) -> f64 {
    let s = 1.0 + rate * time;
    t0 / (s * s)
}

/// Enskog equation of state of elastic hard disks, P / (n T) = 1 + 2 η g2(σ).
///
/// ```
/// let z = granlog::physics::theory::compressibility(0.1);
/// assert!((z - (1.0 + 0.2 * 1.180556)).abs() < 1e-6);
/// ```
pub fn compressibility(eta: f64) -> f64 {
    1.0 + 2.0 * eta * g2_contact(eta)
}

/// The step-law paper's constants for ε* and g*: g0 = g*/v_T(0) with v_T = √(2T0/m), and
/// α = √2 g0 / τ_H, i.e. α = √2 g0 · [`haff_rate`] (the paper's eq. for α).
///
/// ```
/// let (g0, alpha) = granlog::physics::theory::step_law_constants(0.6, 0.1, 0.1, 1.0, 1.0, 1.0);
/// assert!((g0 - 0.1 / 2f64.sqrt()).abs() < 1e-15);
/// assert!((alpha - 8.52553e-3).abs() < 1e-8);
/// ```
pub fn step_law_constants(
    eps_star: f64,
    g_star: f64,
    eta: f64,
    sigma: f64,
    mass: f64,
    t0: f64,
) -> (f64, f64) {
    let g0 = g_star / (2.0 * t0 / mass).sqrt();
    (
        g0,
        2f64.sqrt() * g0 * haff_rate(eps_star, eta, sigma, mass, t0),
    )
}

/// Right-hand side of the step-law ODE for x = 2T/(T0 g0²):
/// ẋ = −α (x^{3/2} + x^{1/2}) e^{−1/x}.
fn step_law_rhs(x: f64, alpha: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    -alpha * (x * x.sqrt() + x.sqrt()) * (-1.0 / x).exp()
}

/// Temperatures T(t)/T0 of the step-law ODE, ẋ = −α (x^{3/2} + x^{1/2}) e^{−1/x},
/// x = 2T/(T0 g0²), x(0) = 2/g0², at the given times (ascending, ≥ 0). Integrated with
/// classical Runge–Kutta in s = ln(1 + t/τ), τ = 1/(α √x0) (the Haff time), with steps
/// of at most 1e-3 in s: the relative error is below 1e-9 for the paper's case.
///
/// ```
/// use granlog::physics::theory::{step_law_constants, step_law_temperatures};
/// let (g0, alpha) = step_law_constants(0.6, 0.1, 0.1, 1.0, 1.0, 1.0);
/// let t = step_law_temperatures(g0, alpha, &[1e3, 1e4, 1e5, 1e6]);
/// for (got, want) in t.iter().zip([6.673e-4, 3.441e-4, 2.465e-4, 1.950e-4]) {
///     assert!((got / want - 1.0).abs() < 1e-3, "{got} vs {want}");
/// }
/// ```
pub fn step_law_temperatures(g0: f64, alpha: f64, times: &[f64]) -> Vec<f64> {
    let x0 = 2.0 / (g0 * g0);
    let tau = 1.0 / (alpha * x0.sqrt());
    // In s = ln(1 + t/τ): dx/ds = (τ + t) ẋ.
    let f = |s: f64, x: f64| tau * s.exp() * step_law_rhs(x, alpha);
    let mut out = Vec::with_capacity(times.len());
    let (mut s, mut x) = (0.0f64, x0);
    for &t in times {
        let target = (t / tau).ln_1p();
        while s < target {
            let h = (target - s).min(1e-3);
            let k1 = f(s, x);
            let k2 = f(s + h / 2.0, x + h / 2.0 * k1);
            let k3 = f(s + h / 2.0, x + h / 2.0 * k2);
            let k4 = f(s + h, x + h * k3);
            x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            s += h;
        }
        out.push(x * g0 * g0 / 2.0);
    }
    out
}

/// The lower branch W₋₁ of Lambert's W function, w e^w = z with w ≤ −1, for
/// z ∈ [−1/e, 0). Halley's iteration from the branch-point series (near −1/e) or the
/// logarithmic asymptotics; `None` outside the domain.
///
/// ```
/// let w = granlog::physics::theory::lambert_w_m1(-0.1).unwrap();
/// assert!((w + 3.577152063957297).abs() < 1e-12);
/// ```
pub fn lambert_w_m1(z: f64) -> Option<f64> {
    let branch = -1.0 / std::f64::consts::E;
    if !(z >= branch && z < 0.0) {
        return None;
    }
    let p = -(2.0 * (1.0 + std::f64::consts::E * z)).max(0.0).sqrt();
    let mut w = if z < -0.25 {
        -1.0 + p - p * p / 3.0 + 11.0 / 72.0 * p * p * p
    } else {
        let l1 = (-z).ln();
        l1 - (-l1).ln()
    };
    for _ in 0..50 {
        let e = w.exp();
        let f = w * e - z;
        if f == 0.0 || w == -1.0 {
            break;
        }
        let step = f / (e * (w + 1.0) - (w + 2.0) * f / (2.0 * w + 2.0));
        w -= step;
        if step.abs() <= 1e-15 * w.abs() {
            break;
        }
    }
    Some(w)
}

/// The step law's late-time solution, 1/x = −(3/2) W₋₁(−2 / (3 (αt)^{2/3})), as T/T0 =
/// x g0²/2; defined for αt ≥ (2e/3)^{3/2} (`None` before).
///
/// ```
/// use granlog::physics::theory::{step_law_constants, step_law_late_time};
/// let (g0, alpha) = step_law_constants(0.6, 0.1, 0.1, 1.0, 1.0, 1.0);
/// assert!(step_law_late_time(g0, alpha, 1.0).is_none());
/// let t = step_law_late_time(g0, alpha, 1e6).unwrap();
/// assert!(t > 1.5e-4 && t < 2.5e-4);
/// ```
pub fn step_law_late_time(g0: f64, alpha: f64, t: f64) -> Option<f64> {
    let at = alpha * t;
    let w = lambert_w_m1(-2.0 / (3.0 * at.powf(2.0 / 3.0)))?;
    let x = 1.0 / (-1.5 * w);
    Some(x * g0 * g0 / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambert_w_known_values_and_inverse() {
        assert!((lambert_w_m1(-1.0 / std::f64::consts::E).unwrap() + 1.0).abs() < 1e-7);
        assert!((lambert_w_m1(-0.01).unwrap() + 6.472775124394005).abs() < 1e-12);
        assert!((lambert_w_m1(-0.2).unwrap() + 2.542641357773527).abs() < 1e-12);
        for k in 1..1000 {
            let z = -(k as f64) / 1000.0 / std::f64::consts::E;
            let w = lambert_w_m1(z).unwrap();
            assert!(w <= -1.0);
            assert!((w * w.exp() - z).abs() < 1e-14, "z = {z}");
        }
        assert_eq!(lambert_w_m1(0.1), None);
        assert_eq!(lambert_w_m1(-0.5), None);
    }

    #[test]
    fn ode_is_haff_when_x_is_large() {
        // g* tiny: e^{-1/x} = 1 and x^{1/2} << x^{3/2}: Haff's law with 1/τ_H.
        let (g0, alpha) = step_law_constants(0.6, 1e-5, 0.1, 1.0, 1.0, 1.0);
        let rate = haff_rate(0.6, 0.1, 1.0, 1.0, 1.0);
        let times = [0.5, 3.0, 11.7, 100.0, 1000.0];
        let ode = step_law_temperatures(g0, alpha, &times);
        for (t, got) in times.iter().zip(ode) {
            let haff = haff_temperature(1.0, rate, *t);
            assert!((got / haff - 1.0).abs() < 1e-6, "t = {t}: {got} vs {haff}");
        }
    }

    #[test]
    fn ode_satisfies_the_closed_form_at_small_x() {
        // At small x the solution obeys F(x) = αt + C with the paper's series
        // F(x) = x^{3/2} e^{1/x}/(1+x) [1 + (3+x)x/(2(1+x)) + (15+10x+3x²)x²/(4(1+x)²)].
        let f = |x: f64| {
            x.powf(1.5) * (1.0 / x).exp() / (1.0 + x)
                * (1.0
                    + 0.5 * (3.0 + x) / (1.0 + x) * x
                    + 0.25 * (15.0 + 10.0 * x + 3.0 * x * x) / ((1.0 + x) * (1.0 + x)) * x * x)
        };
        let (g0, alpha) = step_law_constants(0.6, 0.1, 0.1, 1.0, 1.0, 1.0);
        let times = [1e5, 1e6, 1e7, 1e9, 1e10];
        let temps = step_law_temperatures(g0, alpha, &times);
        let xs: Vec<f64> = temps.iter().map(|t| 2.0 * t / (g0 * g0)).collect();
        assert!(xs[0] < 0.1, "{xs:?}");
        // The series is truncated after x²: agreement to O(x³), better as x falls.
        let rel = |a: usize, b: usize| {
            let lhs = f(xs[b]) - f(xs[a]);
            (lhs / (alpha * (times[b] - times[a])) - 1.0).abs()
        };
        let (early, late) = (rel(1, 2), rel(3, 4));
        assert!(
            early < 1e-2 && late < 3e-3 && late < early,
            "{early} {late}"
        );
        // And the Lambert-W form approaches it as x -> 0.
        let w: Vec<f64> = times
            .iter()
            .map(|&t| step_law_late_time(g0, alpha, t).unwrap())
            .collect();
        let dev: Vec<f64> = w
            .iter()
            .zip(&temps)
            .map(|(a, b)| (a / b - 1.0).abs())
            .collect();
        assert!(dev[4] < dev[0] && dev[4] < 0.05, "{dev:?}");
    }
}
