//! The collision of two smooth disks of equal mass: when it happens (time of impact) and
//! what it does (the restitution rule). Pure functions; the engine and the replay call the
//! same ones, which is what makes replay from a log exact.

use crate::physics::geometry::{fly, PeriodicBox, Vec2};
use crate::physics::restitution::Law;

/// Time until contact of two disks at separation `r` = r₁ − r₂ with relative velocity
/// `v` = v₁ − v₂, for contact distance σ (`sigma2` = σ²).
///
/// With b = r·v, c = |r|² − σ², a = |v|², the earlier root of a t² + 2b t + c = 0 is taken
/// in the numerically stable form t = c / (−b + √(b² − ac)). A pair that overlaps by
/// round-off (c ≤ 0) collides now if approaching (b < 0) and never if receding
/// (Bannerman et al. 2014). `None`: never.
///
/// ```
/// use granlog::physics::collision::time_to_contact;
/// use granlog::physics::geometry::Vec2;
/// // Head-on at closing speed 2 from a gap of 1: contact after 0.5.
/// let t = time_to_contact(Vec2::new(2.0, 0.0), Vec2::new(-2.0, 0.0), 1.0).unwrap();
/// assert!((t - 0.5).abs() < 1e-15);
/// assert_eq!(time_to_contact(Vec2::new(2.0, 0.0), Vec2::new(2.0, 0.0), 1.0), None);
/// ```
#[inline]
pub fn time_to_contact(r: Vec2, v: Vec2, sigma2: f64) -> Option<f64> {
    let dt = contact_delay(r, v, sigma2);
    (dt != f64::INFINITY).then_some(dt)
}

/// [`time_to_contact`] as a plain number, +∞ for never (and for NaN input), written with
/// selections instead of early returns: the engine evaluates it for every neighbour, and
/// whether a pair approaches is data a branch predictor cannot guess. (The compiler keeps
/// one branch, for the final "hit or never"; forcing that one into a mask measured
/// slower.) Same value to the bit.
#[inline]
pub fn contact_delay(r: Vec2, v: Vec2, sigma2: f64) -> f64 {
    let b = r.dot(v);
    let c = r.dot(r) - sigma2;
    let disc = b * b - v.dot(v) * c;
    // NaN when disc < 0; then not a hit, and not selected.
    let root = c / (-b + disc.sqrt());
    let overlapping = c <= 0.0;
    let hit = (b < 0.0) & (overlapping | (disc >= 0.0));
    let dt = if overlapping { 0.0 } else { root };
    if hit {
        dt
    } else {
        f64::INFINITY
    }
}

/// The result of one collision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impact {
    /// Impact speed g = −(v₁₂·ê) > 0, ê = r₁₂/|r₁₂|.
    pub g: f64,
    /// The coefficient of restitution applied.
    pub eps: f64,
    /// Unit normal ê from disk 2 to disk 1.
    pub normal: Vec2,
    /// Velocity of disk 1 after the collision.
    pub v1: Vec2,
    /// Velocity of disk 2 after the collision.
    pub v2: Vec2,
}

/// The restitution rule for smooth disks of equal mass:
/// v₁′ = v₁ + ½(1+ε) g ê, v₂′ = v₂ − ½(1+ε) g ê, with g = −(v₁₂·ê).
///
/// The normal relative speed after the collision is ε g; the tangential one is unchanged.
/// `None` if the pair is not approaching (g ≤ 0), when nothing happens. With
/// `force_elastic` (the TC model) ε = 1 whatever the law says.
///
/// ```
/// use granlog::physics::collision::resolve;
/// use granlog::physics::geometry::Vec2;
/// use granlog::physics::restitution::Law;
/// let law = Law::Constant { eps: 0.5, tc: None };
/// let hit = resolve(Vec2::new(1.0, 0.0), Vec2::new(-1.0, 0.0), Vec2::new(1.0, 0.0), &law, false)
///     .unwrap();
/// assert_eq!(hit.g, 2.0);
/// assert_eq!(hit.v1, Vec2::new(0.5, 0.0));
/// assert_eq!(hit.v2, Vec2::new(-0.5, 0.0));
/// ```
#[inline]
pub fn resolve(r: Vec2, v1: Vec2, v2: Vec2, law: &Law, force_elastic: bool) -> Option<Impact> {
    // g = −(r·v₁₂)/|r|, with r·v₁₂ formed exactly as b in [`time_to_contact`]: a pair
    // predicted to approach (b < 0) always has g > 0 here.
    let dist = r.length();
    let g = -r.dot(v1 - v2) / dist;
    let normal = r / dist;
    // Written so that a NaN g also counts as "not approaching".
    if g.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let eps = if force_elastic { 1.0 } else { law.eps(g) };
    let k = 0.5 * (1.0 + eps) * g;
    Some(Impact {
        g,
        eps,
        normal,
        v1: v1 + k * normal,
        v2: v2 - k * normal,
    })
}

/// Kinetic energy lost in a collision of two disks of mass m:
/// ΔE = ½ μ (1 − ε²) g² with μ = m/2, i.e. ¼ m (1 − ε²) g².
///
/// ```
/// assert_eq!(granlog::physics::collision::energy_loss(2.0, 0.5, 1.0), 0.75);
/// ```
#[inline]
pub fn energy_loss(g: f64, eps: f64, mass: f64) -> f64 {
    0.25 * mass * (1.0 - eps * eps) * g * g
}

/// The reference state of one disk, as the engine stores it: position at its own last
/// update time `t` (wrapped into the box), velocity, and its collision count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiskState {
    /// x at time `t`.
    pub x: f64,
    /// y at time `t`.
    pub y: f64,
    /// Velocity x component.
    pub vx: f64,
    /// Velocity y component.
    pub vy: f64,
    /// Time of the disk's last collision (0 at the start).
    pub t: f64,
    /// Collisions this disk has taken part in (wraps at 2³²).
    pub count: u32,
}

impl DiskState {
    /// Position at time `t` (not wrapped).
    #[inline]
    pub fn position_at(&self, t: f64) -> Vec2 {
        Vec2::new(
            fly(self.x, self.vx, self.t, t),
            fly(self.y, self.vy, self.t, t),
        )
    }

    /// Velocity.
    #[inline]
    pub fn velocity(&self) -> Vec2 {
        Vec2::new(self.vx, self.vy)
    }

    /// Time of the last collision, `None` if the disk never collided.
    #[inline]
    pub fn last_collision(&self) -> Option<f64> {
        (self.count > 0).then_some(self.t)
    }
}

/// When disks `a` and `b` will touch, if they do, as an absolute time: from their
/// positions at t* = max(t_a, t_b), the later of their reference times,
/// t = t* + [`time_to_contact`], in the periodic image in which the two are nearest at
/// `now` (the time of the prediction, ≥ t*).
///
/// The image is taken at `now`, not at t*: a pair whose reference times lie far back
/// (a dilute gas, long free flights) may have drifted by more than half a box since t*,
/// and the image nearest then is not the one in which they meet. For two disks in
/// neighbouring cells of a grid of at least four cells per side (the engine's crossing
/// margin is capped to keep them within half a box), which is when the engine predicts
/// a pair, the nearest image at `now` is the same whenever `now` is taken,
/// so the result is a function of the two reference states alone, symmetric in `a` and
/// `b` to the bit: the time the engine schedules for a collision does not depend on when
/// it made the prediction. That makes the collision stream a function of the state alone
/// — a run resumed from a snapshot continues exactly as the original did.
#[inline]
pub fn predict_pair(
    a: &DiskState,
    b: &DiskState,
    bx: &PeriodicBox,
    sigma2: f64,
    now: f64,
) -> Option<f64> {
    let t = pair_contact_time(a, b, bx, sigma2, now);
    (t != f64::INFINITY).then_some(t)
}

/// [`predict_pair`] as a plain number, +∞ for never, written with selections (see
/// [`contact_delay`]). Same value to the bit.
#[inline]
pub fn pair_contact_time(
    a: &DiskState,
    b: &DiskState,
    bx: &PeriodicBox,
    sigma2: f64,
    now: f64,
) -> f64 {
    // The later reference time (times are never NaN; written as a selection).
    let t_star = if b.t > a.t { b.t } else { a.t };
    let d = a.position_at(t_star) - b.position_at(t_star);
    let v = a.velocity() - b.velocity();
    let at_now = d + v * (now - t_star);
    let r = Vec2::new(bx.image(d.x, at_now.x), bx.image(d.y, at_now.y));
    t_star + contact_delay(r, v, sigma2)
}

/// The contact time the compact recording level predicts for a colliding pair from the
/// two disks' reference states before the collision: [`pair_contact_time`] with `now` the
/// later reference time, t* = max(tₐ, t_b). The recorder and every reader compute it
/// alike; the log stores only how its bit pattern differs from the time's (zero when
/// the engine's own prediction chose the same periodic image, nearly always).
#[inline]
pub fn predicted_contact_time(a: &DiskState, b: &DiskState, bx: &PeriodicBox, sigma2: f64) -> f64 {
    let t_star = if b.t > a.t { b.t } else { a.t };
    pair_contact_time(a, b, bx, sigma2, t_star)
}

/// [`pair_contact_time`] of disk `a` with two disks at once, `b[0]` and `b[1]`: the same
/// operations in the same order, on the two lanes of an SSE2 register (IEEE-754 sums,
/// products, quotients and square roots are exact to the bit whatever the unit that
/// computes them), so each lane's value is [`pair_contact_time`]'s to the bit. Pairs that
/// are nearer another periodic image than the first (`|r| ≥ L/2` along an axis, rare
/// between neighbours) go through the scalar function. A disk paired with itself gets +∞.
#[inline]
pub fn pair_contact_times2(
    a: &DiskState,
    b: [&DiskState; 2],
    bx: &PeriodicBox,
    sigma2: f64,
    now: f64,
) -> [f64; 2] {
    #[cfg(target_arch = "x86_64")]
    {
        if let Some(t) = lanes::contact_times2(a, b, bx.l, sigma2, now) {
            return t;
        }
    }
    scalar_contact_times2(a, b, bx, sigma2, now)
}

/// The scalar path of [`pair_contact_times2`], kept out of line: the two-lane path then
/// has the registers to itself (inlined, this path's live values made the pair loop
/// spill to the stack on every iteration).
#[cold]
#[inline(never)]
fn scalar_contact_times2(
    a: &DiskState,
    b: [&DiskState; 2],
    bx: &PeriodicBox,
    sigma2: f64,
    now: f64,
) -> [f64; 2] {
    [
        pair_contact_time(a, b[0], bx, sigma2, now),
        pair_contact_time(a, b[1], bx, sigma2, now),
    ]
}

#[cfg(target_arch = "x86_64")]
mod lanes {
    //! The two-lane arithmetic of [`super::pair_contact_times2`], lane k for `b[k]`.
    use super::DiskState;
    use std::arch::x86_64::*;

    /// `None` when a pair needs another periodic image (the scalar path then runs).
    #[inline(always)]
    pub(super) fn contact_times2(
        a: &DiskState,
        b: [&DiskState; 2],
        l: f64,
        sigma2: f64,
        now: f64,
    ) -> Option<[f64; 2]> {
        // SAFETY: SSE2 is part of x86_64; these are register operations only.
        unsafe {
            let pair = |f: fn(&DiskState) -> f64| _mm_set_pd(f(b[1]), f(b[0]));
            let (at, bt) = (_mm_set1_pd(a.t), pair(|d| d.t));
            // t* = max(t_a, t_b), as `if b.t > a.t { b.t } else { a.t }`.
            let ts = _mm_max_pd(bt, at);
            let (dta, dtb) = (_mm_sub_pd(ts, at), _mm_sub_pd(ts, bt));
            let (avx, avy) = (_mm_set1_pd(a.vx), _mm_set1_pd(a.vy));
            let (bvx, bvy) = (pair(|d| d.vx), pair(|d| d.vy));
            // Positions at t* (x + v·(t* − t)), their difference, relative velocity.
            let fly = |x: __m128d, v: __m128d, dt: __m128d| _mm_add_pd(x, _mm_mul_pd(v, dt));
            let dx = _mm_sub_pd(
                fly(_mm_set1_pd(a.x), avx, dta),
                fly(pair(|d| d.x), bvx, dtb),
            );
            let dy = _mm_sub_pd(
                fly(_mm_set1_pd(a.y), avy, dta),
                fly(pair(|d| d.y), bvy, dtb),
            );
            let (vx, vy) = (_mm_sub_pd(avx, bvx), _mm_sub_pd(avy, bvy));
            // The separation now: the first image must be the nearest (|·| < L/2).
            let w = _mm_sub_pd(_mm_set1_pd(now), ts);
            let (nx, ny) = (fly(dx, vx, w), fly(dy, vy, w));
            let sign = _mm_set1_pd(-0.0);
            let half = _mm_set1_pd(0.5 * l);
            let far = _mm_or_pd(
                _mm_cmpnlt_pd(_mm_andnot_pd(sign, nx), half),
                _mm_cmpnlt_pd(_mm_andnot_pd(sign, ny), half),
            );
            if _mm_movemask_pd(far) != 0 {
                return None;
            }
            // contact_delay, lane by lane.
            let dot = |ax: __m128d, ay: __m128d, bx: __m128d, by: __m128d| {
                _mm_add_pd(_mm_mul_pd(ax, bx), _mm_mul_pd(ay, by))
            };
            let bb = dot(dx, dy, vx, vy);
            let c = _mm_sub_pd(dot(dx, dy, dx, dy), _mm_set1_pd(sigma2));
            let disc = _mm_sub_pd(_mm_mul_pd(bb, bb), _mm_mul_pd(dot(vx, vy, vx, vy), c));
            let root = _mm_div_pd(c, _mm_add_pd(_mm_xor_pd(bb, sign), _mm_sqrt_pd(disc)));
            let zero = _mm_setzero_pd();
            let overlapping = _mm_cmple_pd(c, zero);
            let hit = _mm_and_pd(
                _mm_cmplt_pd(bb, zero),
                _mm_or_pd(overlapping, _mm_cmpge_pd(disc, zero)),
            );
            let dt = _mm_andnot_pd(overlapping, root);
            let inf = _mm_set1_pd(f64::INFINITY);
            let delay = _mm_or_pd(_mm_and_pd(hit, dt), _mm_andnot_pd(hit, inf));
            let mut out = [0.0; 2];
            _mm_storeu_pd(out.as_mut_ptr(), _mm_add_pd(ts, delay));
            Some(out)
        }
    }
}

/// Collides disks `a` and `b` at time `t`: streams both to `t`, applies the restitution
/// rule (and the TC model, if the law has one) and updates both reference states
/// (position wrapped into the box, `t`, velocity, count). Returns the impact, or `None`
/// and leaves both untouched if the pair is not approaching at `t`.
///
/// This is *the* state transition of a collision: the engine and the replay both call it.
#[inline]
pub fn collide(
    a: &mut DiskState,
    b: &mut DiskState,
    t: f64,
    bx: &PeriodicBox,
    law: &Law,
) -> Option<Impact> {
    let ra = a.position_at(t);
    let rb = b.position_at(t);
    let force_elastic = law.forces_elastic(t, a.last_collision(), b.last_collision());
    let hit = resolve(
        bx.separation(ra, rb),
        a.velocity(),
        b.velocity(),
        law,
        force_elastic,
    )?;
    for (d, r, v) in [(a, ra, hit.v1), (b, rb, hit.v2)] {
        d.x = bx.wrap(r.x);
        d.y = bx.wrap(r.y);
        d.vx = v.x;
        d.vy = v.y;
        d.t = t;
        d.count = d.count.wrapping_add(1);
    }
    Some(hit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::geometry::cast_disk_disk;
    use crate::rng::Rng;

    fn random_vec(rng: &mut Rng, scale: f64) -> Vec2 {
        Vec2::new(rng.uniform() * 2.0 - 1.0, rng.uniform() * 2.0 - 1.0) * scale
    }

    #[test]
    fn one_collision_conserves_momentum_and_loses_the_stated_energy() {
        let mut rng = Rng::from_seed(7);
        for law in [
            Law::Elastic,
            Law::Constant { eps: 0.7, tc: None },
            Law::PAPER,
        ] {
            for _ in 0..1000 {
                let r = random_vec(&mut rng, 1.0).normalize();
                let (v1, v2) = (random_vec(&mut rng, 2.0), random_vec(&mut rng, 2.0));
                let Some(hit) = resolve(r, v1, v2, &law, false) else {
                    assert!((v1 - v2).dot(r) >= 0.0);
                    continue;
                };
                let p0 = v1 + v2;
                let p1 = hit.v1 + hit.v2;
                assert!((p0 - p1).length() < 1e-14);
                let e0 = 0.5 * (v1.length_squared() + v2.length_squared());
                let e1 = 0.5 * (hit.v1.length_squared() + hit.v2.length_squared());
                let loss = energy_loss(hit.g, hit.eps, 1.0);
                assert!((e0 - e1 - loss).abs() < 1e-13 * e0.max(1.0));
                // Normal relative speed reversed and scaled by eps.
                let gn = (hit.v1 - hit.v2).dot(hit.normal);
                assert!((gn - hit.eps * hit.g).abs() < 1e-13);
            }
        }
    }

    #[test]
    fn rule_is_symmetric_under_swapping_the_disks() {
        let mut rng = Rng::from_seed(8);
        let law = Law::Constant { eps: 0.8, tc: None };
        for _ in 0..1000 {
            let r = random_vec(&mut rng, 1.0).normalize();
            let (v1, v2) = (random_vec(&mut rng, 1.0), random_vec(&mut rng, 1.0));
            let a = resolve(r, v1, v2, &law, false);
            let b = resolve(-r, v2, v1, &law, false);
            match (a, b) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    assert_eq!(a.g, b.g);
                    assert!((a.v1 - b.v2).length() < 1e-15);
                    assert!((a.v2 - b.v1).length() < 1e-15);
                }
                _ => panic!("asymmetric outcome"),
            }
        }
    }

    /// The branch-free delay against the textbook form with early returns, to the bit,
    /// for separated, grazing, touching and overlapping pairs.
    #[test]
    fn branch_free_delay_equals_the_branchy_form() {
        fn reference(r: Vec2, v: Vec2, sigma2: f64) -> Option<f64> {
            let b = r.dot(v);
            if b >= 0.0 {
                return None;
            }
            let c = r.dot(r) - sigma2;
            if c <= 0.0 {
                return Some(0.0);
            }
            let disc = b * b - v.dot(v) * c;
            if disc < 0.0 {
                return None;
            }
            Some(c / (-b + disc.sqrt()))
        }
        let mut rng = Rng::from_seed(10);
        let mut kinds = [0; 3];
        for k in 0..20_000 {
            let r = match k % 3 {
                0 => random_vec(&mut rng, 4.0),
                // On contact, to round-off either way.
                1 => random_vec(&mut rng, 1.0).normalize() * (1.0 + (rng.uniform() - 0.5) * 1e-15),
                _ => random_vec(&mut rng, 1.0) * 0.9,
            };
            let v = if k % 7 == 0 {
                Vec2::ZERO
            } else {
                random_vec(&mut rng, 3.0)
            };
            let want = reference(r, v, 1.0);
            assert_eq!(
                time_to_contact(r, v, 1.0).map(f64::to_bits),
                want.map(f64::to_bits),
                "r {r}, v {v}"
            );
            kinds[match want {
                None => 0,
                Some(0.0) => 1,
                Some(_) => 2,
            }] += 1;
        }
        assert!(kinds.iter().all(|&n| n > 1000), "{kinds:?}");
    }

    #[test]
    fn time_of_impact_matches_parry_for_separated_pairs() {
        let mut rng = Rng::from_seed(9);
        let mut hits = 0;
        for _ in 0..5000 {
            let r = random_vec(&mut rng, 4.0);
            if r.length() <= 1.0 + 1e-6 {
                continue;
            }
            let v = random_vec(&mut rng, 3.0);
            let ours = time_to_contact(r, v, 1.0);
            let theirs = cast_disk_disk(r, v, 1.0, 1e9);
            match (ours, theirs) {
                (Some(a), Some(b)) => {
                    hits += 1;
                    assert!((a - b).abs() < 1e-9 * (1.0 + a), "ours {a}, parry {b}");
                }
                (None, None) => {}
                // A grazing pair can fall on either side of tangency by round-off.
                (a, b) => {
                    let d = r.perp_dot(v).abs() / v.length();
                    assert!(
                        (d - 1.0).abs() < 1e-9,
                        "ours {a:?}, parry {b:?}, miss distance {d}"
                    );
                }
            }
        }
        assert!(hits > 500, "too few hits to test anything: {hits}");
    }

    #[test]
    fn time_of_impact_matches_brute_force_stepping_near_contact() {
        let mut rng = Rng::from_seed(10);
        let mut tested = 0;
        for _ in 0..2000 {
            // Separated by a gap of at most 1e-3.
            let dir = random_vec(&mut rng, 1.0).normalize();
            let r = dir * (1.0 + 1e-3 * rng.uniform());
            let v = random_vec(&mut rng, 1.0);
            let Some(t) = time_to_contact(r, v, 1.0) else {
                assert!(
                    r.dot(v) >= 0.0 || {
                        // No root: the minimum distance stays above sigma.
                        let tmin = -r.dot(v) / v.length_squared();
                        (r + v * tmin).length() > 1.0 - 1e-12
                    }
                );
                continue;
            };
            tested += 1;
            // Step in small increments; the first step that overlaps brackets t.
            let dt = 1e-7;
            let mut s = 0.0;
            while (r + v * s).length() > 1.0 && s < 1.0 {
                s += dt;
            }
            assert!(
                s >= t - 1e-12 && s - dt <= t + 1e-12,
                "stepping {s}, root {t}"
            );
        }
        assert!(tested > 500);
    }

    #[test]
    fn overlapping_pairs_collide_now_if_approaching_never_if_receding() {
        let r = Vec2::new(1.0 - 1e-12, 0.0);
        assert_eq!(time_to_contact(r, Vec2::new(-1.0, 0.0), 1.0), Some(0.0));
        assert_eq!(time_to_contact(r, Vec2::new(1.0, 0.0), 1.0), None);
    }

    #[test]
    fn pair_prediction_is_symmetric_and_independent_of_when_it_is_made() {
        let mut rng = Rng::from_seed(11);
        let bx = PeriodicBox { l: 20.0 };
        let mut hits = 0;
        for _ in 0..5000 {
            let d = |rng: &mut Rng| DiskState {
                x: rng.uniform() * 20.0,
                y: rng.uniform() * 20.0,
                vx: rng.uniform() * 2.0 - 1.0,
                vy: rng.uniform() * 2.0 - 1.0,
                t: rng.uniform(),
                count: 1,
            };
            let (a, b) = (d(&mut rng), d(&mut rng));
            let t_star = a.t.max(b.t);
            if bx
                .separation(a.position_at(t_star), b.position_at(t_star))
                .length()
                < 1.0
            {
                continue; // overlapping: not a state the engine can be in
            }
            let ab = predict_pair(&a, &b, &bx, 1.0, t_star);
            assert_eq!(
                ab.map(f64::to_bits),
                predict_pair(&b, &a, &bx, 1.0, t_star).map(f64::to_bits)
            );
            if let Some(t) = ab {
                hits += 1;
                // At the predicted time the pair touches.
                let r = bx.separation(a.position_at(t), b.position_at(t)).length();
                assert!((r - 1.0).abs() < 1e-9, "distance {r} at contact");
            }
        }
        assert!(hits > 100);
    }

    /// The two-lane path gives each pair the scalar function's value to the bit: random
    /// pairs (hits, misses, receding), overlaps by round-off, a disk with itself, equal
    /// reference times, pairs across the boundary and pairs in a far image.
    #[test]
    fn two_lane_contact_times_equal_the_scalar_ones_to_the_bit() {
        let mut rng = Rng::from_seed(12);
        let bx = PeriodicBox { l: 12.0 };
        let d = |rng: &mut Rng, t: f64| DiskState {
            x: rng.uniform() * 12.0,
            y: rng.uniform() * 12.0,
            vx: rng.uniform() * 2.0 - 1.0,
            vy: rng.uniform() * 2.0 - 1.0,
            t,
            count: 3,
        };
        let mut cases = Vec::new();
        for k in 0..20_000 {
            let ta = rng.uniform();
            let a = d(&mut rng, ta);
            let t = if k % 5 == 0 { a.t } else { rng.uniform() };
            let mut b = d(&mut rng, t);
            if k % 7 == 0 {
                // Touching, up to round-off, or overlapping a little.
                let e = Vec2::new(rng.uniform() - 0.5, rng.uniform() - 0.5).normalize();
                let p = a.position_at(b.t) + e * (1.0 - 1e-3 * rng.uniform());
                (b.x, b.y) = (bx.wrap(p.x), bx.wrap(p.y));
            }
            cases.push((a, b));
        }
        let mut hits = 0;
        for pair in cases.chunks_exact(2) {
            // Lane 0 holds the partner made for `a` (touching it, in one case in seven).
            let (a, b0, b1) = (pair[0].0, pair[0].1, pair[1].1);
            let now = a.t.max(b0.t).max(b1.t) + 0.5;
            let lanes = pair_contact_times2(&a, [&b0, &b1], &bx, 1.0, now);
            for (b, t) in [(b0, lanes[0]), (b1, lanes[1])] {
                let scalar = pair_contact_time(&a, &b, &bx, 1.0, now);
                assert_eq!(t.to_bits(), scalar.to_bits(), "{a:?} {b:?}");
                hits += (t != f64::INFINITY) as usize;
            }
        }
        assert!(hits > 1000, "{hits}");
        let a = cases[0].0;
        let self_pair = pair_contact_times2(&a, [&a, &a], &bx, 1.0, a.t + 0.5);
        assert_eq!(self_pair, [f64::INFINITY; 2]);
    }

    /// A long flight: at t* = 0 the nearest image of the pair is the one across the
    /// boundary, in which they move apart; they meet in the other one, where they are
    /// nearest at the time of prediction. (Taking the image at t* missed such collisions,
    /// and a dilute gas stopped colliding.)
    #[test]
    fn the_image_is_the_one_nearest_at_prediction_time() {
        let bx = PeriodicBox { l: 100.0 };
        let a = DiskState {
            x: 10.0,
            y: 50.0,
            vx: 1.0,
            vy: 0.0,
            t: 0.0,
            count: 0,
        };
        let b = DiskState {
            x: 80.0,
            y: 50.0,
            vx: 0.0,
            vy: 0.0,
            t: 0.0,
            count: 0,
        };
        // At t = 0 a is 30 ahead of b across the boundary and moving away.
        assert_eq!(predict_pair(&a, &b, &bx, 1.0, 0.0), None);
        // At t = 50 a is 20 behind b: contact when the gap closes to 1, at t = 69.
        let t = predict_pair(&a, &b, &bx, 1.0, 50.0).unwrap();
        assert!((t - 69.0).abs() < 1e-12, "{t}");
        assert_eq!(
            predict_pair(&b, &a, &bx, 1.0, 50.0).map(f64::to_bits),
            Some(t.to_bits())
        );
        // Any time at which the two are near gives the same prediction, to the bit.
        for now in [31.0, 45.5, 60.0, 68.9] {
            assert_eq!(predict_pair(&a, &b, &bx, 1.0, now), Some(t), "now {now}");
        }
    }

    #[test]
    fn collide_updates_both_reference_states() {
        let bx = PeriodicBox { l: 10.0 };
        let mut a = DiskState {
            x: 9.8,
            y: 5.0,
            vx: 1.0,
            vy: 0.0,
            t: 0.0,
            count: 0,
        };
        let mut b = DiskState {
            x: 1.2,
            y: 5.0,
            vx: -1.0,
            vy: 0.0,
            t: 0.0,
            count: 3,
        };
        // Gap across the boundary: 1.4 - 1.0 = 0.4 closing at 2 -> contact at 0.2.
        let hit = collide(&mut a, &mut b, 0.2, &bx, &Law::Elastic).unwrap();
        assert!((hit.g - 2.0).abs() < 1e-12);
        assert!((a.x - 0.0).abs() < 1e-12 || (a.x - 10.0).abs() < 1e-12);
        assert_eq!((a.vx, b.vx), (-1.0, 1.0));
        assert_eq!((a.count, b.count, a.t, b.t), (1, 4, 0.2, 0.2));
        // A receding pair is left untouched.
        let before = (a, b);
        assert!(collide(&mut a, &mut b, 0.3, &bx, &Law::Elastic).is_none());
        assert_eq!((a, b), before);
    }
}
