//! The earliest of many candidate collisions, kept two at a time.
//!
//! A disk's plan is the earliest of its pairs' contact times, a tie going to the lower
//! partner id. Which pair wins is data a branch predictor cannot guess, so instead of a
//! comparison and a branch per pair, [`Earliest`] keeps one running winner per lane of an
//! SSE2 register and updates both with masks; the two lanes are folded at the end. The
//! winner does not depend on the order the candidates come in: it is the least
//! (time, id) pair, +∞ never winning.

/// Running winners of candidates offered two at a time: lane k sees the k-th of each pair.
#[derive(Debug, Clone, Copy)]
pub struct Earliest {
    #[cfg(target_arch = "x86_64")]
    t: std::arch::x86_64::__m128d,
    // Partner ids, one per 64-bit lane.
    #[cfg(target_arch = "x86_64")]
    id: std::arch::x86_64::__m128i,
    #[cfg(not(target_arch = "x86_64"))]
    lanes: [(f64, u32); 2],
}

impl Default for Earliest {
    fn default() -> Self {
        Self::new()
    }
}

impl Earliest {
    /// No candidate yet (both lanes at +∞).
    #[inline(always)]
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is part of x86_64; register operations only.
        unsafe {
            use std::arch::x86_64::*;
            Earliest {
                t: _mm_set1_pd(f64::INFINITY),
                id: _mm_set1_epi64x(u32::MAX as i64),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Earliest {
            lanes: [(f64::INFINITY, u32::MAX); 2],
        }
    }

    /// Offers candidates `(t[k], id[k])` to lane k, a time before `now` counting as
    /// `now`: each replaces its lane's winner if earlier, or as early, finite, and of a
    /// lower id.
    #[inline(always)]
    pub fn offer(&mut self, t: [f64; 2], id: [u32; 2], now: f64) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as in `new`.
        unsafe {
            use std::arch::x86_64::*;
            // `if t < now { now } else { t }`, lane by lane (maxpd returns its second
            // operand unless the first is greater).
            let t = _mm_max_pd(_mm_set1_pd(now), _mm_set_pd(t[1], t[0]));
            self.offer_lanes(t, _mm_set_epi64x(id[1] as i64, id[0] as i64));
        }
        #[cfg(not(target_arch = "x86_64"))]
        for k in 0..2 {
            let t = if t[k] < now { now } else { t[k] };
            let (bt, bj) = self.lanes[k];
            if t < bt || (t == bt && t != f64::INFINITY && id[k] < bj) {
                self.lanes[k] = (t, id[k]);
            }
        }
    }

    /// [`offer`](Self::offer) of registers.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn offer_lanes(&mut self, t: std::arch::x86_64::__m128d, id: std::arch::x86_64::__m128i) {
        // SAFETY: as in `new`.
        unsafe {
            use std::arch::x86_64::*;
            let earlier = _mm_cmplt_pd(t, self.t);
            let inf = _mm_set1_pd(f64::INFINITY);
            let tied = _mm_andnot_pd(_mm_cmpeq_pd(t, inf), _mm_cmpeq_pd(t, self.t));
            // Equal finite times (as good as never between neighbours in a gas) are
            // settled by the ids, lane by lane, off the common path.
            let take = if _mm_movemask_pd(tied) == 0 {
                _mm_castpd_si128(earlier)
            } else {
                let (mut a, mut b) = ([0u64; 2], [0u64; 2]);
                _mm_storeu_si128(a.as_mut_ptr().cast(), id);
                _mm_storeu_si128(b.as_mut_ptr().cast(), self.id);
                let lower = _mm_set_epi64x(-((a[1] < b[1]) as i64), -((a[0] < b[0]) as i64));
                _mm_or_si128(
                    _mm_castpd_si128(earlier),
                    _mm_and_si128(_mm_castpd_si128(tied), lower),
                )
            };
            let takef = _mm_castsi128_pd(take);
            self.t = _mm_or_pd(_mm_and_pd(takef, t), _mm_andnot_pd(takef, self.t));
            self.id = _mm_or_si128(_mm_and_si128(take, id), _mm_andnot_si128(take, self.id));
        }
    }

    /// The winner over both lanes, (+∞, `u32::MAX`) if there was none.
    #[inline(always)]
    pub fn winner(&self) -> (f64, u32) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as in `new`.
        unsafe {
            use std::arch::x86_64::*;
            // Lane 1 offered to lane 0 (with +∞ to lane 1, which then ties nothing).
            let mut e = *self;
            e.offer_lanes(
                _mm_unpackhi_pd(self.t, _mm_set1_pd(f64::INFINITY)),
                _mm_unpackhi_epi64(self.id, self.id),
            );
            (_mm_cvtsd_f64(e.t), _mm_cvtsi128_si64(e.id) as u32)
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let [a, b] = self.lanes;
            if b.0 < a.0 || (b.0 == a.0 && b.0 != f64::INFINITY && b.1 < a.1) {
                b
            } else {
                a
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The least (t, id) over finite times, by brute force; +∞ wins nothing.
    fn least(c: &[(f64, u32)]) -> Option<(f64, u32)> {
        c.iter()
            .copied()
            .filter(|&(t, _)| t != f64::INFINITY)
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
    }

    #[test]
    fn folds_to_the_least_pair_whatever_the_order() {
        let mut rng = crate::rng::Rng::from_seed(7);
        let mut below = |n: u64| rng.next_u64() % n;
        for round in 0..2000 {
            let k = 2 * (1 + round % 9);
            // Few distinct times, so that ties are common; some never.
            let c: Vec<(f64, u32)> = (0..k)
                .map(|_| {
                    let t = match below(5) {
                        0 => f64::INFINITY,
                        r => 1.0 + r as f64 * 0.25,
                    };
                    (t, below(40) as u32)
                })
                .collect();
            let mut e = Earliest::new();
            for p in c.chunks_exact(2) {
                e.offer([p[0].0, p[1].0], [p[0].1, p[1].1], 0.0);
            }
            let expected = least(&c).unwrap_or((f64::INFINITY, u32::MAX));
            assert_eq!(e.winner(), expected, "candidates {c:?}");
        }
    }

    #[test]
    fn never_wins_nothing_and_times_before_now_count_as_now() {
        let none = (f64::INFINITY, u32::MAX);
        let mut e = Earliest::new();
        assert_eq!(e.winner(), none);
        e.offer([f64::INFINITY; 2], [3, 1], 0.0);
        assert_eq!(e.winner(), none);
        e.offer([2.0, f64::INFINITY], [5, 0], 0.0);
        assert_eq!(e.winner(), (2.0, 5));
        e.offer([2.0, 2.0], [4, 9], 0.0);
        assert_eq!(e.winner(), (2.0, 4));
        // Before now: all count as now, and of those the lowest id wins, in either lane.
        e.offer([0.5, 0.25], [7, 2], 1.0);
        e.offer([0.75, 3.0], [3, 1], 1.0);
        assert_eq!(e.winner(), (1.0, 2));
    }
}
