//! The members of crowded cells past the ones a cell record holds itself.
//!
//! A crowded cell's extra members are found by a scan right after its record says it is
//! crowded, so each lookup is a cache miss the scan waits for. [`Spill`] keeps them in an
//! open-addressed table of 32-byte entries (the cell and up to [`PER_ENTRY`] members),
//! found by hashing the cell index and probing linearly, so that a lookup is one entry,
//! usually one cache line, instead of the several dependent loads of a general hash map
//! of vectors. Members past an entry's room (a cell that holds more than
//! `INLINE + PER_ENTRY` disks: wide cells in a dense cluster) go to a side map.
//!
//! A cell's spilled members form one sequence: the entry's, then the side map's.
//! Removing one moves the last into its place, like `Vec::swap_remove`.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Members an entry holds.
pub const PER_ENTRY: usize = 6;

/// Marks an unused entry (no cell has this index: cell indices are below nc² ≤ 2³²−1).
const EMPTY: u32 = u32::MAX;

#[derive(Debug, Clone, Copy)]
#[repr(C, align(32))]
struct Entry {
    cell: u32,
    n: u32,
    ids: [u32; PER_ENTRY],
}

const UNUSED: Entry = Entry {
    cell: EMPTY,
    n: 0,
    ids: [EMPTY; PER_ENTRY],
};

/// Hasher for the side map's cell indices (a multiplicative hash: the keys are small
/// integers; the map is only ever looked up by key, never iterated, so the output does
/// not depend on it).
#[derive(Debug, Default, Clone, Copy)]
struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u32(&mut self, x: u32) {
        self.0 = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

/// The spilled members of crowded cells, by cell index.
#[derive(Debug, Clone)]
pub struct Spill {
    /// A power of two long, at most half in use.
    entries: Vec<Entry>,
    /// log2 of `entries.len()`.
    bits: u32,
    /// Entries in use (cells with spilled members).
    used: usize,
    /// Members past an entry's [`PER_ENTRY`], by cell index.
    more: HashMap<u32, Vec<u32>, BuildHasherDefault<CellHasher>>,
}

impl Default for Spill {
    fn default() -> Self {
        Self::with_bits(6)
    }
}

impl Spill {
    fn with_bits(bits: u32) -> Self {
        Spill {
            entries: vec![UNUSED; 1 << bits],
            bits,
            used: 0,
            more: HashMap::default(),
        }
    }

    /// Number of cells with spilled members.
    pub fn cells(&self) -> usize {
        self.used
    }

    /// Where a cell's probe starts (Fibonacci hashing: the product's top bits).
    #[inline(always)]
    fn home(&self, cell: u32) -> usize {
        ((cell as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - self.bits)) as usize
    }

    #[inline(always)]
    fn mask(&self) -> usize {
        self.entries.len() - 1
    }

    /// The entry of `cell`, if it has one.
    #[inline]
    fn find(&self, cell: u32) -> Option<usize> {
        let mut k = self.home(cell);
        loop {
            match self.entries[k].cell {
                c if c == cell => return Some(k),
                EMPTY => return None,
                _ => k = (k + 1) & self.mask(),
            }
        }
    }

    /// Appends `id` to `cell`'s spilled members.
    pub fn push(&mut self, cell: u32, id: u32) {
        debug_assert_ne!(cell, EMPTY);
        let k = match self.find(cell) {
            Some(k) => k,
            None => {
                if 2 * (self.used + 1) > self.entries.len() {
                    self.grow();
                }
                let mut k = self.home(cell);
                while self.entries[k].cell != EMPTY {
                    k = (k + 1) & self.mask();
                }
                self.entries[k] = Entry { cell, ..UNUSED };
                self.used += 1;
                k
            }
        };
        let e = &mut self.entries[k];
        if (e.n as usize) < PER_ENTRY {
            e.ids[e.n as usize] = id;
            e.n += 1;
        } else {
            self.more.entry(cell).or_default().push(id);
        }
    }

    /// Takes `cell`'s last spilled member out (`None`: it has none).
    pub fn pop(&mut self, cell: u32) -> Option<u32> {
        let k = self.find(cell)?;
        // Only a full entry has members in the side map, and they come last.
        if self.entries[k].n as usize == PER_ENTRY {
            if let Some(more) = self.more.get_mut(&cell) {
                let id = more.pop();
                if more.is_empty() {
                    self.more.remove(&cell);
                }
                return id;
            }
        }
        let e = &mut self.entries[k];
        e.n -= 1;
        let id = std::mem::replace(&mut e.ids[e.n as usize], EMPTY);
        if e.n == 0 {
            self.vacate(k);
        }
        Some(id)
    }

    /// Takes `id` out of `cell`'s spilled members (the last takes its place); false if
    /// it is not among them.
    pub fn remove(&mut self, cell: u32, id: u32) -> bool {
        let Some(k) = self.find(cell) else {
            return false;
        };
        let n = self.entries[k].n as usize;
        let Some(p) = self.entries[k].ids[..n].iter().position(|&j| j == id) else {
            // Not in the entry: in the side map, if anywhere (the sequence's tail, so a
            // swap-remove there is one on the whole sequence).
            let Some(more) = self.more.get_mut(&cell) else {
                return false;
            };
            let Some(q) = more.iter().position(|&j| j == id) else {
                return false;
            };
            more.swap_remove(q);
            if more.is_empty() {
                self.more.remove(&cell);
            }
            return true;
        };
        // The sequence's last member (the side map's, if any) fills the hole; if `id`
        // was the last, popping it was all.
        let last = self.pop(cell);
        if last != Some(id) {
            let k = self.find(cell).expect("the entry still holds the hole");
            self.entries[k].ids[p] = last.expect("the entry held id");
        }
        true
    }

    /// Appends `cell`'s spilled members to `out`.
    #[inline]
    pub fn extend_into(&self, cell: u32, out: &mut Vec<u32>) {
        if let Some(k) = self.find(cell) {
            let e = &self.entries[k];
            out.extend_from_slice(&e.ids[..e.n as usize]);
            if e.n as usize == PER_ENTRY {
                if let Some(more) = self.more.get(&cell) {
                    out.extend_from_slice(more);
                }
            }
        }
    }

    /// Calls `f` for each of `cell`'s spilled members.
    pub fn for_each(&self, cell: u32, mut f: impl FnMut(u32)) {
        if let Some(k) = self.find(cell) {
            let e = &self.entries[k];
            e.ids[..e.n as usize].iter().for_each(|&j| f(j));
            if e.n as usize == PER_ENTRY {
                self.more
                    .get(&cell)
                    .into_iter()
                    .flatten()
                    .for_each(|&j| f(j));
            }
        }
    }

    /// Frees entry `k` and moves later entries of its probe run back into the hole, so
    /// that every entry stays reachable from its home without markers.
    fn vacate(&mut self, mut hole: usize) {
        self.used -= 1;
        self.entries[hole] = UNUSED;
        let mut k = hole;
        loop {
            k = (k + 1) & self.mask();
            let cell = self.entries[k].cell;
            if cell == EMPTY {
                return;
            }
            // Entry k may move to the hole if its home is not cyclically in (hole, k].
            let home = self.home(cell);
            if (k.wrapping_sub(home) & self.mask()) >= (k.wrapping_sub(hole) & self.mask()) {
                self.entries[hole] = self.entries[k];
                self.entries[k] = UNUSED;
                hole = k;
            }
        }
    }

    /// Twice the entries, all re-filed.
    fn grow(&mut self) {
        let old = std::mem::replace(&mut self.entries, vec![UNUSED; 2 << self.bits]);
        self.bits += 1;
        for e in old.into_iter().filter(|e| e.cell != EMPTY) {
            let mut k = self.home(e.cell);
            while self.entries[k].cell != EMPTY {
                k = (k + 1) & self.mask();
            }
            self.entries[k] = e;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random pushes, pops and removals over a few hundred cells (so that the table
    /// grows, probe runs collide and entries overflow into the side map), against a plain
    /// map of vectors with the same swap-remove rule.
    #[test]
    fn matches_a_map_of_vectors() {
        let mut s = Spill::default();
        let mut want: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
        let mut state = 99u64;
        let mut next = |m: u64| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) % m
        };
        let mut id = 0u32;
        let mut saw_more = false;
        for step in 0..200_000 {
            // A few cells get many members, most few.
            let cell = if next(4) == 0 { next(4) } else { next(300) } as u32 * 7919;
            match next(3) {
                0 => {
                    id += 1;
                    s.push(cell, id);
                    want.entry(cell).or_default().push(id);
                }
                1 => {
                    let w = want.entry(cell).or_default();
                    assert_eq!(s.pop(cell), w.pop(), "pop {cell} at {step}");
                }
                _ => {
                    let w = want.entry(cell).or_default();
                    let target = if w.is_empty() || next(5) == 0 {
                        id + 1 // not a member
                    } else {
                        w[next(w.len() as u64) as usize]
                    };
                    let p = w.iter().position(|&j| j == target);
                    assert_eq!(s.remove(cell, target), p.is_some(), "remove at {step}");
                    if let Some(p) = p {
                        w.swap_remove(p);
                    }
                }
            }
            saw_more |= !s.more.is_empty();
            if step % 1000 == 0 {
                want.retain(|_, v| !v.is_empty());
                assert_eq!(s.cells(), want.len());
                for (&c, v) in &want {
                    let mut got = Vec::new();
                    s.extend_into(c, &mut got);
                    assert_eq!(&got, v, "cell {c} at step {step}");
                    let mut seen = Vec::new();
                    s.for_each(c, |j| seen.push(j));
                    assert_eq!(&seen, v);
                }
            }
        }
        assert!(s.entries.len() > 64, "the table never grew");
        assert!(saw_more, "no cell ever overflowed its entry");
    }
}
