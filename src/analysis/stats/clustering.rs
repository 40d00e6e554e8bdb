//! Clustering measures of one configuration of disks in the periodic box: the variance of
//! the coarse-grained density at several scales, the structure factor at small
//! wavenumbers, and the largest cluster of touching-or-near disks.

use serde::Serialize;

use crate::engine::cells::CellGrid;
use crate::physics::geometry::{PeriodicBox, Vec2};

/// Clustering of one configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Clustering {
    /// For boxes of side ℓ (σ): Var(N_box)/⟨N_box⟩, which is 1 for an ideal gas, below 1
    /// for a homogeneous hard-disk fluid, and grows as clusters form.
    pub density_variance: Vec<(f64, f64)>,
    /// S(k) = |Σ exp(i k·r)|² / N averaged over the k = 2π(a, b)/L with |(a, b)| in
    /// the shells around 1, 2, 3, …: (k, S).
    pub structure_factor: Vec<(f64, f64)>,
    /// Size of the largest cluster of disks whose centres are closer than `cutoff`,
    /// as a fraction of N.
    pub largest_cluster: f64,
    /// The cluster distance cutoff (σ units).
    pub cutoff: f64,
}

/// Box sides used for the density variance, in σ.
pub const COARSE_SIZES: [f64; 6] = [2.0, 4.0, 8.0, 16.0, 32.0, 64.0];
/// Shells of |(a, b)| for the structure factor.
pub const K_SHELLS: u32 = 4;

/// Clustering measures of the positions `pos` (wrapped into [0, L)) of disks of
/// diameter `sigma`; clusters link disks closer than `cutoff_sigmas` diameters.
pub fn clustering(pos: &[Vec2], l: f64, sigma: f64, cutoff_sigmas: f64) -> Clustering {
    Clustering {
        density_variance: density_variance(pos, l, sigma),
        structure_factor: structure_factor(pos, l),
        largest_cluster: largest_cluster(pos, l, cutoff_sigmas * sigma) as f64 / pos.len() as f64,
        cutoff: cutoff_sigmas,
    }
}

fn density_variance(pos: &[Vec2], l: f64, sigma: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for size in COARSE_SIZES {
        let m = (l / (size * sigma)).floor() as usize;
        if m < 2 {
            break;
        }
        let w = l / m as f64;
        let mut counts = vec![0u32; m * m];
        for p in pos {
            let cx = ((p.x / w) as usize).min(m - 1);
            let cy = ((p.y / w) as usize).min(m - 1);
            counts[cy * m + cx] += 1;
        }
        let mean = pos.len() as f64 / (m * m) as f64;
        let var = counts
            .iter()
            .map(|&c| (c as f64 - mean).powi(2))
            .sum::<f64>()
            / (m * m) as f64;
        out.push((w / sigma, var / mean));
    }
    out
}

fn structure_factor(pos: &[Vec2], l: f64) -> Vec<(f64, f64)> {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut out = Vec::new();
    for shell in 1..=K_SHELLS {
        let r = shell as f64;
        let mut sum = 0.0;
        let mut vectors = 0;
        let lim = shell as i32 + 1;
        for a in -lim..=lim {
            for b in 0..=lim {
                // Half plane: k and −k give the same S.
                if b == 0 && a <= 0 {
                    continue;
                }
                let len = ((a * a + b * b) as f64).sqrt();
                if len < r - 0.5 || len >= r + 0.5 {
                    continue;
                }
                let (kx, ky) = (two_pi * a as f64 / l, two_pi * b as f64 / l);
                let (mut re, mut im) = (0.0, 0.0);
                for p in pos {
                    let (s, c) = (kx * p.x + ky * p.y).sin_cos();
                    re += c;
                    im += s;
                }
                sum += (re * re + im * im) / pos.len() as f64;
                vectors += 1;
            }
        }
        if vectors > 0 {
            out.push((two_pi * r / l, sum / vectors as f64));
        }
    }
    out
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

fn largest_cluster(pos: &[Vec2], l: f64, cutoff: f64) -> usize {
    let n = pos.len();
    let bx = PeriodicBox { l };
    // Cells at least two cutoffs wide (any width ≥ the cutoff finds every link): a
    // quarter as many cells as cutoff-wide ones.
    let mut grid = CellGrid::new(n, l, 2.0 * cutoff, cutoff);
    for (i, p) in pos.iter().enumerate() {
        grid.insert(i as u32, grid.coord(p.x), grid.coord(p.y));
    }
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let c2 = cutoff * cutoff;
    for (i, p) in pos.iter().enumerate() {
        let mut links = Vec::new();
        grid.for_each_neighbour(grid.coord(p.x), grid.coord(p.y), |j| {
            if (j as usize) > i && bx.separation(*p, pos[j as usize]).length_squared() < c2 {
                links.push(j);
            }
        });
        for j in links {
            let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    let mut size = vec![0usize; n];
    for i in 0..n as u32 {
        let r = find(&mut parent, i);
        size[r as usize] += 1;
    }
    size.into_iter().max().unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn uniform(n: usize, l: f64, seed: u64) -> Vec<Vec2> {
        let mut rng = Rng::from_seed(seed);
        (0..n)
            .map(|_| Vec2::new(rng.uniform() * l, rng.uniform() * l))
            .collect()
    }

    #[test]
    fn ideal_gas_is_poisson() {
        let pos = uniform(20_000, 200.0, 3);
        let c = clustering(&pos, 200.0, 1.0, 1.1);
        for (size, v) in &c.density_variance {
            // m² boxes: the variance estimate has a relative error of about √(2/m²).
            let boxes = (200.0 / size).round().powi(2);
            let tolerance = 4.0 * (2.0 / boxes).sqrt();
            assert!(
                (v - 1.0).abs() < tolerance,
                "size {size}: {v} (± {tolerance})"
            );
        }
        for (k, s) in &c.structure_factor {
            assert!((s - 1.0).abs() < 0.6, "k {k}: {s}");
        }
    }

    #[test]
    fn a_dense_blob_is_a_cluster() {
        // Half the disks on a square lattice of spacing 1 (all linked), the rest spread.
        let l = 200.0;
        let mut pos: Vec<Vec2> = (0..2500)
            .map(|k| Vec2::new(10.0 + (k % 50) as f64, 10.0 + (k / 50) as f64))
            .collect();
        pos.extend(
            uniform(2500, l, 4)
                .into_iter()
                .map(|p| Vec2::new(100.0 + p.x / 2.0, p.y)),
        );
        let c = clustering(&pos, l, 1.0, 1.1);
        assert!(c.largest_cluster >= 0.5, "{}", c.largest_cluster);
        assert!(
            c.density_variance.iter().any(|&(_, v)| v > 10.0),
            "{:?}",
            c.density_variance
        );
        assert!(c.structure_factor[0].1 > 100.0, "{:?}", c.structure_factor);
    }

    #[test]
    fn clusters_link_across_the_boundary() {
        let pos = vec![
            Vec2::new(0.2, 5.0),
            Vec2::new(9.7, 5.0),
            Vec2::new(5.0, 5.0),
        ];
        assert_eq!(largest_cluster(&pos, 10.0, 1.1), 2);
    }
}
