//! The strips of the parallel engine: the box cut into P strips of whole cell columns,
//! and which events of a strip must be run one at a time (its *edge* events) and which
//! it may run on its own (its *inner* events). Geometry only; uses nothing of the engine.
//!
//! An event of a disk filed in column c reads and writes only columns c − 3 … c + 3
//! ([`REACH`]): a collision partner is filed at most two columns away, both disks are
//! re-filed within two columns, and their 3 × 3 blocks are scanned; a crossing scans the
//! column beyond the one it enters. A disk's event is an edge event when the disk is
//! filed less than [`EDGE`] = 3·[`REACH`] columns from an edge of its strip, an inner
//! event otherwise. So an inner event touches only columns ≥ 2·REACH from its strip's
//! edges; the edge events of the neighbouring strip touch at most REACH − 1 columns into
//! this one, and the disks they write there have edge events that touch at most 2·REACH −
//! 1 columns in: never what an inner event touches. That is what lets a strip run its
//! inner events ahead of its neighbours (`crate::engine::parallel`).

/// Columns an event reaches on either side of its disk's column.
pub const REACH: u32 = 3;

/// Columns along each edge of a strip whose disks' events are edge events.
pub const EDGE: u32 = 3 * REACH;

/// Fewest columns a strip may have: its edge zones, and as many inner columns again.
pub const MIN_STRIP: u32 = 4 * EDGE;

/// Columns on either side of an edge whose crowded cells have a side table of their own
/// (the columns the events of both strips of that edge write).
const BAND: u32 = REACH;

/// P strips of whole columns of a grid of `nc` columns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Strips {
    /// Columns per side of the grid.
    pub nc: u32,
    /// Strip s holds columns `starts[s] .. starts[s + 1]` (the last ends at nc).
    starts: Vec<u32>,
    /// Each column's strip.
    strip_of: Vec<u8>,
}

impl Strips {
    /// The most strips (at most `wanted`, at most 255) a grid of `nc` columns can be cut
    /// into, each at least [`MIN_STRIP`] columns wide.
    pub fn count(nc: u32, wanted: usize) -> usize {
        wanted.min((nc / MIN_STRIP) as usize).clamp(1, 255)
    }

    /// `p` strips of nearly equal width (p ≤ [`Strips::count`]).
    pub fn new(nc: u32, p: usize) -> Self {
        assert!(p >= 1 && p <= Self::count(nc, p));
        let starts: Vec<u32> = (0..p)
            .map(|s| (s as u64 * nc as u64 / p as u64) as u32)
            .collect();
        let mut strip_of = vec![0u8; nc as usize];
        for s in 0..p {
            let end = starts.get(s + 1).copied().unwrap_or(nc);
            for c in starts[s]..end {
                strip_of[c as usize] = s as u8;
            }
        }
        Strips {
            nc,
            starts,
            strip_of,
        }
    }

    /// Number of strips.
    pub fn len(&self) -> usize {
        self.starts.len()
    }

    /// Whether there are none (never).
    pub fn is_empty(&self) -> bool {
        self.starts.is_empty()
    }

    /// The strip of column `x` (wrapped, 0..nc).
    #[inline]
    pub fn strip_of(&self, x: u32) -> usize {
        self.strip_of[x as usize] as usize
    }

    /// Strip `s`'s columns.
    pub fn columns(&self, s: usize) -> std::ops::Range<u32> {
        self.starts[s]..self.starts.get(s + 1).copied().unwrap_or(self.nc)
    }

    /// How many columns lie between column `x` and the nearer edge of its strip (0: next
    /// to the edge); with one strip there is no edge (u32::MAX).
    #[inline]
    pub fn depth(&self, x: u32) -> u32 {
        if self.len() == 1 {
            return u32::MAX;
        }
        let r = self.columns(self.strip_of(x));
        (x - r.start).min(r.end - 1 - x)
    }

    /// Whether events of disks filed in column `x` are edge events.
    #[inline]
    pub fn is_edge(&self, x: u32) -> bool {
        self.depth(x) < EDGE
    }

    /// The strip to the left and to the right of strip `s` (the same one with two strips;
    /// `s` itself with one).
    pub fn neighbours(&self, s: usize) -> [usize; 2] {
        let p = self.len();
        [(s + p - 1) % p, (s + 1) % p]
    }

    /// Each column's spill zone for [`crate::engine::cells::CellGrid::zoned`], and how many
    /// zones: strip s's inner columns are zone s, the [`BAND`] columns on either side of the
    /// edge at the start of strip s are zone P + s.
    pub fn spill_zones(&self) -> (Vec<u8>, usize) {
        let p = self.len();
        if p == 1 {
            return (vec![0; self.nc as usize], 1);
        }
        let zones = (0..self.nc)
            .map(|x| {
                let s = self.strip_of(x);
                let r = self.columns(s);
                if x - r.start < BAND {
                    (p + s) as u8
                } else if r.end - 1 - x < BAND {
                    (p + (s + 1) % p) as u8
                } else {
                    s as u8
                }
            })
            .collect();
        (zones, 2 * p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_cover_the_columns_and_edges_are_measured_from_both_sides() {
        let s = Strips::new(100, 2);
        assert_eq!(s.columns(0), 0..50);
        assert_eq!(s.columns(1), 50..100);
        assert_eq!(s.strip_of(49), 0);
        assert_eq!(s.strip_of(50), 1);
        assert_eq!(
            (s.depth(0), s.depth(49), s.depth(50), s.depth(74)),
            (0, 0, 0, 24)
        );
        assert!(s.is_edge(8) && !s.is_edge(9) && !s.is_edge(40) && s.is_edge(41));
        assert_eq!(s.neighbours(0), [1, 1]);
        assert_eq!(Strips::new(120, 3).neighbours(0), [2, 1]);
        assert_eq!(Strips::count(100, 8), 2);
        assert_eq!(Strips::count(30, 8), 1);
        assert!(!Strips::new(30, 1).is_edge(0));
    }

    #[test]
    fn spill_bands_straddle_each_edge() {
        let s = Strips::new(100, 2);
        let (z, n) = s.spill_zones();
        assert_eq!(n, 4);
        // The band of the edge at column 0 (between strip 1 and strip 0), and at 50.
        assert_eq!(&z[0..4], &[2, 2, 2, 0]);
        assert_eq!(&z[96..100], &[1, 2, 2, 2]);
        assert_eq!(&z[46..54], &[0, 3, 3, 3, 3, 3, 3, 1]);
    }

    /// The reach argument of the module doc, checked on the numbers: what an inner event
    /// touches never meets what the neighbour's edge events, or the events of the disks
    /// they write, touch.
    #[test]
    fn inner_events_never_meet_the_neighbours_edge_events() {
        let s = Strips::new(200, 2);
        for x in 0..200u32 {
            if s.is_edge(x) {
                continue;
            }
            let touched = |c: i64| c - REACH as i64..=c + REACH as i64;
            for c in touched(x as i64) {
                let c = c.rem_euclid(200) as u32;
                assert_eq!(s.strip_of(c), s.strip_of(x));
                assert!(s.depth(c) >= 2 * REACH, "inner column {x} touches {c}");
            }
        }
    }
}
