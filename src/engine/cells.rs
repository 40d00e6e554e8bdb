//! The cell grid: the box cut into `nc × nc` square cells no narrower than a disk
//! diameter, each holding the disks whose centres lie in it. Two disks can touch only if
//! their cells are neighbours (3 × 3 block).
//!
//! A cell is one 16-byte record: its member count and its first [`INLINE`] members; the
//! members past those (a crowded cell, rare at the engine's cell width) are kept in a
//! side table ([`crate::engine::spill`]). So gathering a cell's members reads one record and
//! copies a fixed number of ids, with no list to walk and no branch that depends on how
//! many there are (which a branch predictor cannot guess), and the three cells of a row
//! of a 3 × 3 block are 48 contiguous bytes. Member order within a cell is arbitrary: nothing that uses the
//! grid depends on it.
//!
//! Each disk is filed under integer cell coordinates, which may run past the box (the
//! engine counts crossings in a disk's own unwrapped frame); the cell is their wrap.
//!
//! The crowded cells' side tables are one per *spill zone*, a set of whole columns: one
//! zone for the serial engine; for the parallel engine, one per strip's inside and one per
//! band along each strip edge ([`CellGrid::zoned`]), so that lanes which file disks in
//! different zones at once never share a table. The arrays are [`Shared`], so the lanes
//! can hold aliases of one grid ([`CellGrid::alias`]).

use std::sync::atomic::{AtomicU64, Ordering};

use crate::engine::shared::Shared;
use crate::engine::spill::Spill;

const NONE: u32 = u32::MAX;

/// Members a cell record holds itself.
pub const INLINE: usize = 3;

/// A cell: how many disks it holds, and the first [`INLINE`] of them.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(16))]
struct Cell {
    n: u32,
    ids: [u32; INLINE],
}

/// A disk's cell coordinates (x, y), packed in one word that the parallel engine's lanes
/// may read while another writes it (an atomic, read and written relaxed: a plain load and
/// store).
#[derive(Debug, Default)]
struct Coords(AtomicU64);

impl Coords {
    #[inline(always)]
    fn get(&self) -> (i32, i32) {
        let w = self.0.load(Ordering::Relaxed);
        (w as u32 as i32, (w >> 32) as u32 as i32)
    }
    #[inline(always)]
    fn set(&self, (x, y): (i32, i32)) {
        self.0.store(
            (x as u32 as u64) | ((y as u32 as u64) << 32),
            Ordering::Relaxed,
        );
    }
}

impl Clone for Coords {
    fn clone(&self) -> Self {
        let c = Coords::default();
        c.set(self.get());
        c
    }
}

/// Cells of a periodic square box.
#[derive(Debug, Clone)]
pub struct CellGrid {
    /// Cells per side.
    pub nc: u32,
    /// Cell width L / nc (≥ the disk diameter).
    pub width: f64,
    cells: Shared<Cell>,
    /// Each disk's cell coordinates.
    coords: Shared<Coords>,
    /// Members of crowded cells past their first [`INLINE`], one table per spill zone.
    spills: Shared<Spill>,
    /// Each column's spill zone.
    zone_of_column: Vec<u8>,
}

impl CellGrid {
    /// A grid for `n_disks` disks in a box of side `l`, with cells about `target` wide but
    /// never narrower than `min_width`.
    pub fn new(n_disks: usize, l: f64, target: f64, min_width: f64) -> Self {
        let nc = Self::cells_per_side(l, target, min_width);
        CellGrid {
            nc,
            width: l / nc as f64,
            cells: Shared::new(crate::engine::memory::filled(
                nc as usize * nc as usize,
                Cell {
                    n: 0,
                    ids: [NONE; INLINE],
                },
            )),
            coords: Shared::new(crate::engine::memory::filled(n_disks, Coords::default())),
            spills: Shared::new(vec![Spill::default()]),
            zone_of_column: vec![0; nc as usize],
        }
    }

    /// The same grid, every disk filed under the same coordinates, with one spill table
    /// per zone: `zone_of_column[x]` (below `zones`) is column x's.
    pub fn zoned(&self, zone_of_column: Vec<u8>, zones: usize) -> CellGrid {
        assert_eq!(zone_of_column.len(), self.nc as usize);
        assert!(zone_of_column.iter().all(|&z| (z as usize) < zones));
        let n = self.coords.len();
        let mut grid = CellGrid {
            nc: self.nc,
            width: self.width,
            cells: Shared::new(crate::engine::memory::filled(
                self.cells.len(),
                Cell {
                    n: 0,
                    ids: [NONE; INLINE],
                },
            )),
            coords: Shared::new(crate::engine::memory::filled(n, Coords::default())),
            spills: Shared::new(vec![Spill::default(); zones]),
            zone_of_column,
        };
        for i in 0..n as u32 {
            let (cx, cy) = self.coords(i);
            grid.insert(i, cx, cy);
        }
        grid
    }

    /// Another handle on the same grid, for a lane of the parallel engine.
    ///
    /// # Safety
    /// As [`Shared::alias`]: the alias must not outlive `self`, and no cell, disk's
    /// coordinates or spill table may be written through one handle while it is used
    /// through another.
    pub unsafe fn alias(&self) -> CellGrid {
        CellGrid {
            nc: self.nc,
            width: self.width,
            cells: self.cells.alias(),
            coords: self.coords.alias(),
            spills: self.spills.alias(),
            zone_of_column: self.zone_of_column.clone(),
        }
    }

    /// The spill table of `cell`'s zone.
    #[inline]
    fn spill(&self, cell: u32) -> &Spill {
        &self.spills[self.zone_of_column[(cell % self.nc) as usize] as usize]
    }

    #[inline]
    fn spill_mut(&mut self, cell: u32) -> &mut Spill {
        let zone = self.zone_of_column[(cell % self.nc) as usize] as usize;
        &mut self.spills[zone]
    }

    /// The cells per side [`CellGrid::new`] makes for these arguments.
    pub fn cells_per_side(l: f64, target: f64, min_width: f64) -> u32 {
        let by_target = (l / target).floor().max(1.0);
        let by_min = (l / min_width).floor().max(1.0);
        by_target.min(by_min) as u32
    }

    /// Cell coordinate (0..nc) of a coordinate already wrapped into [0, L).
    #[inline]
    pub fn coord(&self, x: f64) -> i32 {
        ((x / self.width) as i32).clamp(0, self.nc as i32 - 1)
    }

    /// A cell coordinate, any integer, wrapped into 0..nc. Coordinates are nearly always
    /// within one box of it, which is handled without a (slow) integer division.
    #[inline]
    pub fn wrap(&self, c: i32) -> u32 {
        let nc = self.nc as i32;
        if (c as u32) < self.nc {
            c as u32
        } else if (-nc..0).contains(&c) {
            (c + nc) as u32
        } else if (nc..2 * nc).contains(&c) {
            (c - nc) as u32
        } else {
            c.rem_euclid(nc) as u32
        }
    }

    /// Index of the cell at coordinates (cx, cy), any integers (wrapped).
    #[inline]
    pub fn index(&self, cx: i32, cy: i32) -> u32 {
        self.wrap(cy) * self.nc + self.wrap(cx)
    }

    /// Index of the cell at wrapped coordinates (wx, wy), both in 0..nc.
    #[inline]
    pub fn index_wrapped(&self, wx: u32, wy: u32) -> u32 {
        debug_assert!(wx < self.nc && wy < self.nc);
        wy * self.nc + wx
    }

    /// The coordinates disk `i` is filed under.
    #[inline]
    pub fn coords(&self, i: u32) -> (i32, i32) {
        self.coords[i as usize].get()
    }

    /// Whether disks `i` and `j` are filed at most `reach` cells apart along each axis
    /// (periodically).
    #[inline]
    pub fn within(&self, i: u32, j: u32, reach: u32) -> bool {
        let (ix, iy) = self.coords(i);
        let (jx, jy) = self.coords(j);
        self.apart(ix, jx) <= reach && self.apart(iy, jy) <= reach
    }

    /// How many cells apart two cell coordinates along one axis are, periodically.
    #[inline]
    pub fn apart(&self, a: i32, b: i32) -> u32 {
        let d = self.wrap(a - b);
        d.min(self.nc - d)
    }

    /// Asks the CPU to bring in the record of cell `index` (a hint).
    #[inline]
    pub fn prefetch_cell(&self, index: u32) {
        if let Some(c) = self.cells.get(index as usize) {
            crate::engine::memory::prefetch(c);
        }
    }

    /// Asks the CPU to bring in disk `i`'s coordinates (a hint).
    #[inline]
    pub fn prefetch_coords(&self, i: u32) {
        if let Some(c) = self.coords.get(i as usize) {
            crate::engine::memory::prefetch(c);
        }
    }

    /// The cell disk `i` is in.
    #[inline]
    pub fn cell_of(&self, i: u32) -> u32 {
        let (cx, cy) = self.coords(i);
        self.index(cx, cy)
    }

    /// Files disk `i` (in no cell yet) under coordinates (cx, cy).
    #[inline]
    pub fn insert(&mut self, i: u32, cx: i32, cy: i32) {
        self.coords[i as usize].set((cx, cy));
        let index = self.index(cx, cy);
        let cell = &mut self.cells[index as usize];
        let n = cell.n as usize;
        cell.n += 1;
        if n < INLINE {
            cell.ids[n] = i;
        } else {
            self.spill_mut(index).push(index, i);
        }
    }

    /// Takes disk `i` out of its cell: the cell's last member takes its place.
    #[inline]
    fn remove(&mut self, i: u32) {
        let index = self.cell_of(i);
        let cell = &mut self.cells[index as usize];
        let n = cell.n as usize;
        cell.n -= 1;
        if n <= INLINE {
            let p = cell.ids[..n].iter().position(|&j| j == i);
            debug_assert!(p.is_some(), "disk {i} is not in its cell {index}");
            let p = p.unwrap_or(n - 1);
            cell.ids[p] = cell.ids[n - 1];
            cell.ids[n - 1] = NONE;
            return;
        }
        if let Some(p) = cell.ids.iter().position(|&j| j == i) {
            let last = self.spill_mut(index).pop(index);
            debug_assert!(
                last.is_some(),
                "crowded cell {index} has no spilled members"
            );
            self.cells[index as usize].ids[p] = last.unwrap_or(NONE);
        } else {
            let found = self.spill_mut(index).remove(index, i);
            debug_assert!(found, "disk {i} is not in its cell {index}");
        }
    }

    /// Re-files disk `i` under coordinates (cx, cy), moving it if its cell changes.
    #[inline]
    pub fn move_to(&mut self, i: u32, cx: i32, cy: i32) {
        let (ox, oy) = self.coords(i);
        if self.index(ox, oy) == self.index(cx, cy) {
            self.coords[i as usize].set((cx, cy));
        } else {
            self.remove(i);
            self.insert(i, cx, cy);
        }
    }

    /// Appends the members of `cell` to `out` from position `k` and returns the new
    /// length. `out` must have room for [`INLINE`] entries past `k` whatever the cell
    /// holds (they are written unconditionally); members of a crowded cell past its first
    /// [`INLINE`] are pushed onto `extra` instead.
    #[inline(always)]
    pub fn gather(&self, cell: u32, out: &mut [u32], k: usize, extra: &mut Vec<u32>) -> usize {
        let c = &self.cells[cell as usize];
        out[k..k + INLINE].copy_from_slice(&c.ids);
        let n = c.n as usize;
        if n > INLINE {
            self.spill(cell).extend_into(cell, extra);
        }
        k + n.min(INLINE)
    }

    /// Calls `f` for every disk in the 3 × 3 block of cells around (cx, cy), each disk once
    /// even when the grid has fewer than 3 cells per side.
    #[inline]
    pub fn for_each_neighbour(&self, cx: i32, cy: i32, mut f: impl FnMut(u32)) {
        let mut seen = [NONE; 9];
        let mut k = 0;
        for dy in -1..=1 {
            for dx in -1..=1 {
                let c = self.index(cx + dx, cy + dy);
                if self.nc < 3 {
                    if seen[..k].contains(&c) {
                        continue;
                    }
                    seen[k] = c;
                    k += 1;
                }
                self.for_each_in(c, &mut f);
            }
        }
    }

    /// Calls `f` for every disk in `cell`.
    #[inline]
    pub fn for_each_in(&self, cell: u32, mut f: impl FnMut(u32)) {
        let c = &self.cells[cell as usize];
        let n = c.n as usize;
        for &j in &c.ids[..n.min(INLINE)] {
            f(j);
        }
        if n > INLINE {
            self.spill(cell).for_each(cell, f);
        }
    }

    /// Disks in `cell` (for tests and checks).
    pub fn members(&self, cell: u32) -> Vec<u32> {
        let mut out = Vec::new();
        self.for_each_in(cell, |j| out.push(j));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted(mut v: Vec<u32>) -> Vec<u32> {
        v.sort_unstable();
        v
    }

    #[test]
    fn insert_remove_move() {
        let mut g = CellGrid::new(4, 10.0, 2.0, 1.0);
        assert_eq!(g.nc, 5);
        for i in 0..4 {
            g.insert(i, 0, 0);
        }
        g.remove(2);
        assert_eq!(sorted(g.members(0)), vec![0, 1, 3]);
        g.move_to(3, 2, 1);
        g.move_to(0, 2, 1);
        assert_eq!(g.members(0), vec![1]);
        assert_eq!(sorted(g.members(7)), vec![0, 3]);
        assert_eq!(g.cell_of(0), 7);
        // Coordinates past the box: the same cell, new coordinates, members untouched.
        g.move_to(0, 7, -4);
        assert_eq!(g.coords(0), (7, -4));
        assert_eq!(sorted(g.members(7)), vec![0, 3]);
        g.move_to(0, 8, -4);
        assert_eq!(g.members(8), vec![0]);
        assert_eq!(g.members(7), vec![3]);
    }

    /// Random moves, many into a few cells so that crowded cells (the side table) are
    /// exercised, against a plain list of each disk's cell.
    #[test]
    fn matches_a_reference_with_crowded_cells() {
        let n = 40u32;
        let mut g = CellGrid::new(n as usize, 8.0, 2.0, 1.0); // 4 × 4 cells
        let mut cell_of = vec![0u32; n as usize];
        for i in 0..n {
            g.insert(i, 0, 0);
        }
        let mut state = 12345u64;
        let mut next = |m: u64| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) % m) as i32
        };
        let mut saw_crowded = false;
        for step in 0..20_000 {
            let i = next(n as u64) as u32;
            // Mostly into cells 0 and 1, sometimes anywhere, sometimes past the box.
            let (cx, cy) = match next(4) {
                0 | 1 => (next(2), 0),
                2 => (next(4), next(4)),
                _ => (next(12) - 4, next(12) - 4),
            };
            g.move_to(i, cx, cy);
            cell_of[i as usize] = g.index(cx, cy);
            if step % 97 == 0 {
                saw_crowded |= g.cells.as_slice().iter().any(|c| c.n as usize > INLINE);
                for c in 0..16 {
                    let want: Vec<u32> = (0..n).filter(|&j| cell_of[j as usize] == c).collect();
                    assert_eq!(sorted(g.members(c)), want, "cell {c} at step {step}");
                    let mut out = [0u32; 64];
                    let mut extra = Vec::new();
                    let k = g.gather(c, &mut out, 0, &mut extra);
                    let mut got = out[..k].to_vec();
                    got.extend(extra);
                    assert_eq!(sorted(got), want);
                }
            }
        }
        // The side table was used and checked, and it holds exactly the crowded cells.
        assert!(saw_crowded, "no cell ever held more than {INLINE} disks");
        let crowded = g
            .cells
            .as_slice()
            .iter()
            .filter(|c| c.n as usize > INLINE)
            .count();
        assert_eq!(
            g.spills.as_slice().iter().map(Spill::cells).sum::<usize>(),
            crowded
        );
    }

    #[test]
    fn wrap_matches_rem_euclid() {
        let g = CellGrid::new(1, 7.0, 1.0, 1.0);
        for c in -40..40 {
            assert_eq!(g.wrap(c), c.rem_euclid(7) as u32, "{c}");
        }
        assert_eq!(g.wrap(i32::MIN), i32::MIN.rem_euclid(7) as u32);
        assert_eq!(g.wrap(i32::MAX), i32::MAX.rem_euclid(7) as u32);
    }

    #[test]
    fn neighbours_wrap_and_are_unique_on_tiny_grids() {
        let mut g = CellGrid::new(3, 3.5, 2.0, 1.0); // 1 cell per side
        assert_eq!(g.nc, 1);
        for i in 0..3 {
            g.insert(i, 0, 0);
        }
        let mut seen = vec![];
        g.for_each_neighbour(0, 0, |j| seen.push(j));
        assert_eq!(seen.len(), 3);

        let mut g = CellGrid::new(2, 10.0, 2.0, 1.0);
        g.insert(0, 0, 0);
        g.insert(1, 4, 4); // diagonal neighbour across both boundaries
        let mut seen = vec![];
        g.for_each_neighbour(0, 0, |j| seen.push(j));
        assert_eq!(seen, vec![1, 0]);
    }
}
