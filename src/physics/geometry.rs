//! The periodic square box and disk geometry: wrapping, minimum images, free flight, and
//! overlap queries through parry2d-f64.

use parry2d_f64::math::Pose;
use parry2d_f64::query;
use parry2d_f64::shape::Ball;

/// 2D vector (parry2d-f64's re-export of glam's `DVec2`).
pub type Vec2 = parry2d_f64::math::Vector;

/// A square periodic box of side `l`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodicBox {
    /// Side length.
    pub l: f64,
}

impl PeriodicBox {
    /// Wraps a coordinate into [0, L).
    ///
    /// ```
    /// let b = granlog::physics::geometry::PeriodicBox { l: 10.0 };
    /// assert_eq!(b.wrap(12.5), 2.5);
    /// assert_eq!(b.wrap(-1e-17), 0.0); // never returns L itself
    /// ```
    #[inline]
    pub fn wrap(&self, x: f64) -> f64 {
        let y = x - self.l * (x / self.l).floor();
        if y >= self.l {
            y - self.l
        } else if y < 0.0 {
            0.0
        } else {
            y
        }
    }

    /// Minimum image of a separation component: dx − L·round(dx/L), in [−L/2, L/2].
    /// Components already within ±L/2 (nearly all, between neighbours) are returned as
    /// they are, without the (slow, library) rounding.
    #[inline]
    pub fn min_image(&self, dx: f64) -> f64 {
        if dx.abs() < 0.5 * self.l {
            dx
        } else {
            dx - self.l * (dx / self.l).round()
        }
    }

    /// The separation component `d` shifted by the multiple of L that makes `near` (the
    /// same separation at another time) a minimum image: d − L·round(near/L). Used to
    /// follow a pair in the image where it is near now. When `near` is within ±L/2, `d`
    /// as it is.
    #[inline]
    pub fn image(&self, d: f64, near: f64) -> f64 {
        if near.abs() < 0.5 * self.l {
            d
        } else {
            d - self.l * (near / self.l).round()
        }
    }

    /// Minimum-image separation vector r₁ − r₂.
    #[inline]
    pub fn separation(&self, r1: Vec2, r2: Vec2) -> Vec2 {
        Vec2::new(self.min_image(r1.x - r2.x), self.min_image(r1.y - r2.y))
    }
}

/// Free flight: the coordinate `x`, taken at time `t_ref` with velocity `v`, at time `t`:
/// x + v (t − t_ref). The engine and the replay both stream disks with this one function.
#[inline]
pub fn fly(x: f64, v: f64, t_ref: f64, t: f64) -> f64 {
    x + v * (t - t_ref)
}

/// Whether two disks of diameter `sigma` at `r1`, `r2` overlap in the periodic box
/// (touching is not overlapping), by parry2d-f64's ball–ball intersection test on the
/// minimum image.
pub fn overlap_disk_disk(bx: &PeriodicBox, r1: Vec2, r2: Vec2, sigma: f64) -> bool {
    let d = bx.separation(r2, r1);
    let ball = Ball::new(0.5 * sigma);
    let hit = query::intersection_test(
        &Pose::from_translation(Vec2::ZERO),
        &ball,
        &Pose::from_translation(d),
        &ball,
    )
    .expect("ball-ball intersection is supported by parry");
    // parry counts touching balls as intersecting; an exact touch is allowed here.
    hit.intersecting && d.length_squared() < sigma * sigma
}

/// Time until two disks of diameter `sigma`, separated by `r` = r₁ − r₂ (minimum image)
/// and moving with relative velocity `v` = v₁ − v₂, come into contact, by parry2d-f64's
/// shape cast. `None` if they never do within `max_time`. Used as an oracle in tests and
/// never on the hot path.
pub fn cast_disk_disk(r: Vec2, v: Vec2, sigma: f64, max_time: f64) -> Option<f64> {
    let ball = Ball::new(0.5 * sigma);
    let options = query::ShapeCastOptions::with_max_time_of_impact(max_time);
    query::cast_shapes(
        &Pose::from_translation(Vec2::ZERO),
        Vec2::ZERO,
        &ball,
        &Pose::from_translation(-r),
        -v,
        &ball,
        options,
    )
    .expect("ball-ball casts are supported by parry")
    .map(|hit| hit.time_of_impact)
}

/// Fewest cells per side the engine works with. Two disks in neighbouring cells are then
/// less than half a box apart along each axis (with the crossing margin, see
/// `crate::engine::crossing_margin`), so the periodic image in which they can meet is the nearest one,
/// whenever it is looked for.
pub const MIN_CELLS_PER_SIDE: u32 = 4;

/// The narrowest cell: a diameter, and a hair for round-off.
pub fn min_cell_width(sigma: f64) -> f64 {
    sigma * (1.0 + 1e-9)
}

/// The smallest box side the engine accepts: [`MIN_CELLS_PER_SIDE`] of the narrowest
/// cells. In a smaller box a pair can meet in more than one periodic image between two
/// predictions, which one-image prediction would miss.
pub fn min_box_side(sigma: f64) -> f64 {
    MIN_CELLS_PER_SIDE as f64 * min_cell_width(sigma)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_and_min_image() {
        let b = PeriodicBox { l: 5.0 };
        for x in [-12.3, -5.0, -0.0, 0.0, 4.999_999, 5.0, 17.2] {
            let w = b.wrap(x);
            assert!((0.0..5.0).contains(&w), "{x} -> {w}");
        }
        assert!((b.min_image(4.0) + 1.0).abs() < 1e-15);
        assert!((b.min_image(-4.0) - 1.0).abs() < 1e-15);
        assert_eq!(b.min_image(1.0), 1.0);
    }

    #[test]
    fn overlap_across_the_boundary() {
        let b = PeriodicBox { l: 10.0 };
        assert!(overlap_disk_disk(
            &b,
            Vec2::new(0.2, 5.0),
            Vec2::new(9.5, 5.0),
            1.0
        ));
        assert!(!overlap_disk_disk(
            &b,
            Vec2::new(0.2, 5.0),
            Vec2::new(8.5, 5.0),
            1.0
        ));
        // Exactly touching is allowed.
        assert!(!overlap_disk_disk(
            &b,
            Vec2::new(1.0, 1.0),
            Vec2::new(2.0, 1.0),
            1.0
        ));
    }
}
