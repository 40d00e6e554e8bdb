//! The cell grid: the box cut into `nc × nc` square cells no narrower than a disk
//! diameter, each holding an intrusive doubly linked list of the disks whose centres lie
//! in it. Two disks can touch only if their cells are neighbours (3 × 3 block).
//!
//! Each disk is filed under integer cell coordinates, which may run past the box (the
//! engine counts crossings in a disk's own unwrapped frame); the cell is their wrap. A
//! disk's list links and coordinates share one 16-byte record, so moving a disk or
//! walking past it touches one cache line of the grid.

const NONE: u32 = u32::MAX;

/// A disk's place in the grid.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(16))]
struct Link {
    next: u32,
    prev: u32,
    cx: i32,
    cy: i32,
}

/// Cells of a periodic square box.
#[derive(Debug, Clone)]
pub struct CellGrid {
    /// Cells per side.
    pub nc: u32,
    /// Cell width L / nc (≥ the disk diameter).
    pub width: f64,
    head: Vec<u32>,
    links: Vec<Link>,
}

impl CellGrid {
    /// A grid for `n_disks` disks in a box of side `l`, with cells about `target` wide but
    /// never narrower than `min_width`.
    pub fn new(n_disks: usize, l: f64, target: f64, min_width: f64) -> Self {
        let by_target = (l / target).floor().max(1.0);
        let by_min = (l / min_width).floor().max(1.0);
        let nc = by_target.min(by_min) as u32;
        CellGrid {
            nc,
            width: l / nc as f64,
            head: vec![NONE; nc as usize * nc as usize],
            links: vec![
                Link {
                    next: NONE,
                    prev: NONE,
                    cx: 0,
                    cy: 0,
                };
                n_disks
            ],
        }
    }

    /// Cell coordinate (0..nc) of a coordinate already wrapped into [0, L).
    #[inline]
    pub fn coord(&self, x: f64) -> i32 {
        ((x / self.width) as i32).clamp(0, self.nc as i32 - 1)
    }

    /// Index of the cell at coordinates (cx, cy), any integers (wrapped).
    #[inline]
    pub fn index(&self, cx: i32, cy: i32) -> u32 {
        let nc = self.nc as i32;
        (cy.rem_euclid(nc) * nc + cx.rem_euclid(nc)) as u32
    }

    /// The coordinates disk `i` is filed under.
    #[inline]
    pub fn coords(&self, i: u32) -> (i32, i32) {
        let l = &self.links[i as usize];
        (l.cx, l.cy)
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
        let cell = self.index(cx, cy) as usize;
        let h = self.head[cell];
        self.links[i as usize] = Link {
            next: h,
            prev: NONE,
            cx,
            cy,
        };
        if h != NONE {
            self.links[h as usize].prev = i;
        }
        self.head[cell] = i;
    }

    /// Takes disk `i` out of its cell.
    #[inline]
    fn remove(&mut self, i: u32) {
        let Link { next, prev, cx, cy } = self.links[i as usize];
        if prev != NONE {
            self.links[prev as usize].next = next;
        } else {
            let cell = self.index(cx, cy) as usize;
            self.head[cell] = next;
        }
        if next != NONE {
            self.links[next as usize].prev = prev;
        }
    }

    /// Re-files disk `i` under coordinates (cx, cy), moving it if its cell changes.
    #[inline]
    pub fn move_to(&mut self, i: u32, cx: i32, cy: i32) {
        let (ox, oy) = self.coords(i);
        if self.index(ox, oy) == self.index(cx, cy) {
            let l = &mut self.links[i as usize];
            l.cx = cx;
            l.cy = cy;
        } else {
            self.remove(i);
            self.insert(i, cx, cy);
        }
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
                let mut j = self.head[c as usize];
                while j != NONE {
                    f(j);
                    j = self.links[j as usize].next;
                }
            }
        }
    }

    /// Calls `f` for every disk in `cell`, in list order.
    #[inline]
    pub fn for_each_in(&self, cell: u32, mut f: impl FnMut(u32)) {
        let mut j = self.head[cell as usize];
        while j != NONE {
            f(j);
            j = self.links[j as usize].next;
        }
    }

    /// Disks in `cell`, in list order (for tests and checks).
    pub fn members(&self, cell: u32) -> Vec<u32> {
        let mut out = Vec::new();
        let mut j = self.head[cell as usize];
        while j != NONE {
            out.push(j);
            j = self.links[j as usize].next;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insert_remove_move() {
        let mut g = CellGrid::new(4, 10.0, 2.0, 1.0);
        assert_eq!(g.nc, 5);
        for i in 0..4 {
            g.insert(i, 0, 0);
        }
        g.remove(2);
        assert_eq!(g.members(0), vec![3, 1, 0]);
        g.move_to(3, 2, 1);
        g.move_to(0, 2, 1);
        assert_eq!(g.members(0), vec![1]);
        assert_eq!(g.members(7), vec![0, 3]);
        assert_eq!(g.cell_of(0), 7);
        // Coordinates past the box: the same cell, new coordinates, list untouched.
        g.move_to(0, 7, -4);
        assert_eq!(g.coords(0), (7, -4));
        assert_eq!(g.members(7), vec![0, 3]);
        g.move_to(0, 8, -4);
        assert_eq!(g.members(8), vec![0]);
        assert_eq!(g.members(7), vec![3]);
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
