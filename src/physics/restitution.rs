//! Normal coefficients of restitution ε(g) as functions of the impact speed g, the
//! normal component of the relative velocity of the approaching pair, g = −(v₁₂·ê) > 0.
//!
//! Every law is a pure function; [`Law`] is the validated choice the engine and the replay
//! both call, so that replay applies exactly the ε the engine applied.

use serde::{Deserialize, Serialize};

/// First coefficient of the viscoelastic series, C₁ = 1.15344
/// (Schwager & Pöschel, Phys. Rev. E 57, 650 (1998); Ramírez, Pöschel, Brilliantov &
/// Schwager, Phys. Rev. E 60, 4465 (1999)).
pub const VISCO_C1: f64 = 1.15344;
/// Second coefficient of the viscoelastic series, C₂ = 0.79826 (same sources).
pub const VISCO_C2: f64 = 0.79826;
/// Largest value of the expansion variable x = (βg)^{1/5} for which the series truncated
/// after x² is used. There ε ≈ 0.76; the first neglected term, of order x³ with a
/// coefficient of order ½, is then ≲ 1 %. Beyond it ε is held at ε(x_max) (see
/// [`viscoelastic`]).
pub const VISCO_X_MAX: f64 = 0.25;

/// The restitution law, as configured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "law", rename_all = "lowercase", deny_unknown_fields)]
pub enum Law {
    /// ε = 1.
    Elastic,
    /// ε constant; optionally with the TC model (a collision is elastic when either partner
    /// collided less than `tc` ago), which prevents inelastic collapse.
    Constant {
        /// The coefficient of restitution, in (0, 1].
        eps: f64,
        /// TC-model contact duration in simulated time; `null` for none.
        #[serde(default)]
        tc: Option<f64>,
    },
    /// The step law of Pöschel, Brilliantov & Schwager: ε* for g > g*, 1 for g ≤ g*.
    Step {
        /// ε* in (0, 1].
        eps_star: f64,
        /// g* ≥ 0, a speed.
        g_star: f64,
    },
    /// Viscoelastic disks: ε(g) = 1 − C₁ (βg)^{1/5} + C₂ (βg)^{2/5}.
    Viscoelastic {
        /// Material parameter β ≥ 0 (an inverse speed): β = A⁵κ² in the notation of the
        /// sources, with A the dissipative and κ the elastic constant.
        beta: f64,
    },
}

impl Law {
    /// The paper's law: ε* = 0.6, g* = 0.1.
    pub const PAPER: Law = Law::Step {
        eps_star: 0.6,
        g_star: 0.1,
    };

    /// ε for impact speed `g`, ignoring any TC model (see [`Law::tc`]).
    #[inline]
    pub fn eps(&self, g: f64) -> f64 {
        match *self {
            Law::Elastic => 1.0,
            Law::Constant { eps, .. } => eps,
            Law::Step { eps_star, g_star } => step(g, eps_star, g_star),
            Law::Viscoelastic { beta } => viscoelastic(g, beta),
        }
    }

    /// The ε a collision at time `t` with impact speed `g` gets, its disks' previous
    /// collisions at `last_a` and `last_b` (`None`: never): 1 when the TC model forces it
    /// elastic ([`tc_forces_elastic`]), else [`Law::eps`]. What the engine applies, and
    /// how every reader of a log derives the ε it does not store.
    #[inline]
    pub fn applied(&self, g: f64, t: f64, last_a: Option<f64>, last_b: Option<f64>) -> f64 {
        if self.forces_elastic(t, last_a, last_b) {
            1.0
        } else {
            self.eps(g)
        }
    }

    /// Whether the TC model (if any) makes a collision at `t` elastic.
    #[inline]
    pub fn forces_elastic(&self, t: f64, last_a: Option<f64>, last_b: Option<f64>) -> bool {
        self.tc()
            .is_some_and(|tc| tc_forces_elastic(t, last_a, last_b, tc))
    }

    /// The TC-model duration, if this law uses one.
    #[inline]
    pub fn tc(&self) -> Option<f64> {
        match *self {
            Law::Constant { tc, .. } => tc,
            _ => None,
        }
    }

    /// One line for people, e.g. `step: eps = 0.6 for g > 0.1, else 1`.
    pub fn describe(&self) -> String {
        match *self {
            Law::Elastic => "elastic: eps = 1".into(),
            Law::Constant { eps, tc: None } => format!("constant: eps = {eps}"),
            Law::Constant { eps, tc: Some(tc) } => {
                format!("constant: eps = {eps}, TC model with t_c = {tc}")
            }
            Law::Step { eps_star, g_star } => {
                format!("step: eps = {eps_star} for g > {g_star}, else 1")
            }
            Law::Viscoelastic { beta } => format!(
                "viscoelastic: eps = 1 - {VISCO_C1} (beta g)^(1/5) + {VISCO_C2} (beta g)^(2/5), \
                 beta = {beta}"
            ),
        }
    }

    /// Short name, as on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Law::Elastic => "elastic",
            Law::Constant { .. } => "constant",
            Law::Step { .. } => "step",
            Law::Viscoelastic { .. } => "viscoelastic",
        }
    }
}

/// The step law: ε(g) = ε* for g > g*, 1 for g ≤ g* (g exactly at g* is elastic).
///
/// ```
/// use granlog::physics::restitution::step;
/// assert_eq!(step(0.2, 0.6, 0.1), 0.6);
/// assert_eq!(step(0.1, 0.6, 0.1), 1.0);
/// ```
#[inline]
pub fn step(g: f64, eps_star: f64, g_star: f64) -> f64 {
    if g > g_star {
        eps_star
    } else {
        1.0
    }
}

/// Viscoelastic restitution truncated after the second order,
/// ε(g) = 1 − C₁ x + C₂ x², x = (βg)^{1/5}, with C₁ = 1.15344, C₂ = 0.79826.
///
/// Valid for x ≤ [`VISCO_X_MAX`]; for larger x (faster impacts) ε is held at its value at
/// x_max, where the truncated series would otherwise turn upwards. Uses the pure-Rust
/// `libm` so that the value is the same on every platform.
///
/// ```
/// use granlog::physics::restitution::viscoelastic;
/// assert_eq!(viscoelastic(1.0, 0.0), 1.0);
/// let e = viscoelastic(1.0, 1e-4); // x = 10^(-4/5) = 0.158489
/// assert!((e - (1.0 - 1.15344 * 0.158489 + 0.79826 * 0.158489f64.powi(2))).abs() < 1e-6);
/// ```
#[inline]
pub fn viscoelastic(g: f64, beta: f64) -> f64 {
    let x = libm::pow(beta * g, 0.2).min(VISCO_X_MAX);
    1.0 - VISCO_C1 * x + VISCO_C2 * x * x
}

/// TC model: the collision at time `t` is elastic if either partner's previous collision
/// (`None`: never collided) happened less than `tc` before it.
///
/// ```
/// use granlog::physics::restitution::tc_forces_elastic;
/// assert!(tc_forces_elastic(1.0, Some(0.99), None, 0.1));
/// assert!(!tc_forces_elastic(1.0, Some(0.5), None, 0.1));
/// ```
#[inline]
pub fn tc_forces_elastic(t: f64, last_i: Option<f64>, last_j: Option<f64>, tc: f64) -> bool {
    let recent = |last: Option<f64>| last.is_some_and(|l| t - l < tc);
    recent(last_i) || recent(last_j)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_law_is_elastic_at_and_below_threshold() {
        let law = Law::PAPER;
        assert_eq!(law.eps(0.0), 1.0);
        assert_eq!(law.eps(0.1), 1.0);
        assert_eq!(law.eps(0.1 + 1e-15), 0.6);
        assert_eq!(law.eps(10.0), 0.6);
    }

    #[test]
    fn viscoelastic_decreases_then_holds() {
        let beta = 1e-3;
        let mut last = 1.0;
        for k in 1..200 {
            let g = k as f64 * 0.5;
            let e = viscoelastic(g, beta);
            assert!(e <= last && e > 0.0 && e <= 1.0);
            last = e;
        }
        // Past x_max: held.
        let g_max = VISCO_X_MAX.powi(5) / beta;
        assert_eq!(viscoelastic(2.0 * g_max, beta), viscoelastic(g_max, beta));
    }

    #[test]
    fn law_json_round_trip_and_unknown_keys() {
        let law = Law::Constant {
            eps: 0.9,
            tc: Some(1e-4),
        };
        let text = serde_json::to_string(&law).unwrap();
        assert_eq!(text, r#"{"law":"constant","eps":0.9,"tc":0.0001}"#);
        assert_eq!(serde_json::from_str::<Law>(&text).unwrap(), law);
        assert!(
            serde_json::from_str::<Law>(r#"{"law":"step","eps_star":0.6,"g_star":0.1,"x":1}"#)
                .is_err()
        );
    }
}
