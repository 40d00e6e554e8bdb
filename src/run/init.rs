//! The initial state: uniform random positions without overlap (random sequential
//! addition, overlaps tested by parry2d-f64), Maxwell velocities with the total momentum
//! removed, rescaled so that the kinetic temperature is exactly T0. All from the seed:
//! positions are drawn first (two uniforms per attempt), then velocities (one
//! Box–Muller pair per disk).
//!
//! The disks are numbered by x once placed, before their velocities are drawn (ids
//! 0 … N−1 from left to right): the parallel engine's strips are ranges of x, so each
//! strip's disks then hold one range of ids, and the per-disk arrays' cache lines (eight
//! disks to a line of cell coordinates or queue times) are written by one thread, not
//! by both (two threads at N = 10⁶ ran 6 % faster, serial runs no slower;
//! docs/performance.md). Since granlog 0.2.0; 0.1.0 kept the placement order.

use crate::config::Config;
use crate::engine::cells::CellGrid;
pub use crate::engine::InitialState;
use crate::error::{Error, Result};
use crate::physics::geometry::{overlap_disk_disk, PeriodicBox, Vec2};
use crate::rng::Rng;

/// Attempts allowed for one disk before the placement is declared stalled.
const ATTEMPTS_PER_DISK: u64 = 200_000;

/// Draws the initial state of a validated config.
pub fn initial_state(config: &Config) -> Result<InitialState> {
    let mut rng = Rng::from_seed(config.seed);
    let bx = PeriodicBox {
        l: crate::physics::theory::box_length(config.n, config.eta, config.sigma),
    };
    let mut pos = place_disks(config, &bx, &mut rng)?;
    number_by_x(&mut pos);
    let vel = maxwell_velocities(config.n as usize, config.t0, config.mass, &mut rng);
    Ok(InitialState { pos, vel })
}

/// Orders the positions by x (by y where x ties: an order that depends on the
/// positions alone).
fn number_by_x(pos: &mut [Vec2]) {
    pos.sort_unstable_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
}

fn place_disks(config: &Config, bx: &PeriodicBox, rng: &mut Rng) -> Result<Vec<Vec2>> {
    let n = config.n as usize;
    let sigma = config.sigma;
    // Cells two diameters wide (any width ≥ σ finds every overlap): half the memory per
    // disk of σ-wide ones' four times as many cells, and the same placement.
    // In a very dilute gas, wider: no more cells than the engine's grid may have.
    let width = (2.0 * sigma).max(crate::engine::widest_grid_floor(n, bx.l));
    let mut grid = CellGrid::new(n, bx.l, width, sigma);
    let mut pos: Vec<Vec2> = Vec::with_capacity(n);
    for i in 0..n {
        let mut attempts = 0;
        loop {
            attempts += 1;
            if attempts > ATTEMPTS_PER_DISK {
                return Err(Error::Placement {
                    placed: i as u64,
                    requested: config.n,
                    eta: config.eta,
                });
            }
            let p = Vec2::new(bx.wrap(rng.uniform() * bx.l), bx.wrap(rng.uniform() * bx.l));
            let (cx, cy) = (grid.coord(p.x), grid.coord(p.y));
            let mut free = true;
            grid.for_each_neighbour(cx, cy, |j| {
                free = free && !overlap_disk_disk(bx, p, pos[j as usize], sigma);
            });
            if free {
                grid.insert(i as u32, cx, cy);
                pos.push(p);
                break;
            }
        }
    }
    Ok(pos)
}

/// Maxwell velocities for temperature `t0` (T = Σ m v² / (2N)), with the mean velocity
/// subtracted and the result rescaled so that the kinetic temperature is `t0` to
/// round-off. With `t0 = 0` every disk is at rest.
pub fn maxwell_velocities(n: usize, t0: f64, mass: f64, rng: &mut Rng) -> Vec<Vec2> {
    let scale = (t0 / mass).sqrt();
    let mut vel: Vec<Vec2> = (0..n)
        .map(|_| {
            let (a, b) = rng.normal_pair();
            Vec2::new(a, b) * scale
        })
        .collect();
    let mean = vel.iter().fold(Vec2::ZERO, |s, v| s + *v) / n as f64;
    for v in &mut vel {
        *v -= mean;
    }
    let t = mass * vel.iter().map(|v| v.length_squared()).sum::<f64>() / (2.0 * n as f64);
    let factor = if t > 0.0 { (t0 / t).sqrt() } else { 0.0 };
    for v in &mut vel {
        *v *= factor;
    }
    vel
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(n: u64, eta: f64, seed: u64) -> Config {
        Config {
            n,
            eta,
            seed,
            ..Config::default()
        }
    }

    #[test]
    fn no_overlap_zero_momentum_exact_temperature() {
        let c = small(2000, 0.3, 5);
        let s = initial_state(&c).unwrap();
        let bx = PeriodicBox {
            l: crate::physics::theory::box_length(c.n, c.eta, c.sigma),
        };
        for i in 0..s.pos.len() {
            for j in 0..i {
                assert!(bx.separation(s.pos[i], s.pos[j]).length() >= c.sigma);
            }
        }
        let p = s.vel.iter().fold(Vec2::ZERO, |a, v| a + *v);
        assert!(p.length() < 1e-12, "momentum {p}");
        let t: f64 = s.vel.iter().map(|v| v.length_squared()).sum::<f64>() / (2.0 * 2000.0);
        assert!((t - 1.0).abs() < 1e-14);
    }

    #[test]
    fn the_disks_are_numbered_from_left_to_right() {
        let s = initial_state(&small(3000, 0.2, 9)).unwrap();
        assert!(s.pos.windows(2).all(|w| w[0].x <= w[1].x));
        // The velocities are drawn after the numbering, one pair per id: no order in x.
        let left: f64 = s.vel[..1500].iter().map(|v| v.x).sum();
        assert!(left.abs() < 4.0 * 1500f64.sqrt(), "{left}");
    }

    #[test]
    fn seeded() {
        let a = initial_state(&small(100, 0.1, 1)).unwrap();
        let b = initial_state(&small(100, 0.1, 1)).unwrap();
        let c = initial_state(&small(100, 0.1, 2)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn zero_temperature_is_at_rest() {
        let mut c = small(50, 0.1, 1);
        c.t0 = 0.0;
        let s = initial_state(&c).unwrap();
        assert!(s.vel.iter().all(|v| *v == Vec2::ZERO));
    }
}
