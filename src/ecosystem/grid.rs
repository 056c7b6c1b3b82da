//! A multi-level uniform grid over circles, rebuilt every step.
//!
//! Circles of very different sizes (grass beside trees) defeat a single
//! grid: cells sized for trees hold hundreds of grass plants, cells sized for
//! grass make a tree scan hundreds of cells. So a circle of radius `r` goes
//! to level `L`, the first whose cell size `c0 * 2^L` is at least `2r`, and
//! a query for a circle at level `L` visits levels `0..=L` only: a pair at
//! different levels is seen once, from the larger circle; a pair at the
//! same level twice. Querying downwards (a tree scans the rows of small
//! cells under its crown) visits about as many items as really overlap;
//! querying upwards would make each of a million grass plants scan the
//! few, wide cells of the tree level, mostly in vain.
//!
//! Items are reordered by (level, cell row-major), a stable counting sort,
//! so each cell is a contiguous range, each level's items are spatially
//! coherent in memory, and the order depends only on the input order.
//! A level's cell grows above `c0 * 2^L` when it holds few items, keeping
//! the cell count below about twice the item count whatever the extent.

use std::ops::Range;

use glam::Vec2;
use rayon::prelude::*;

/// One level of the grid.
#[derive(Clone, Debug, Default)]
pub struct Level {
    pub cell: f32,
    inv_cell: f32,
    pub nx: u32,
    pub nz: u32,
    /// Index of this level's first cell in `cell_start`.
    pub first_cell: usize,
    /// Largest radius stored here.
    pub rmax: f32,
    /// Items of this level after sorting.
    pub items: Range<usize>,
}

/// The grid (see the module docs).
#[derive(Clone, Debug, Default)]
pub struct MultiGrid {
    origin: Vec2,
    extent: Vec2,
    finest: f32,
    levels: Vec<Level>,
    /// Start of each cell's items (all levels), plus one end entry.
    cell_start: Vec<u32>,
    keys: Vec<u32>,
}

impl MultiGrid {
    /// A grid over `[origin, origin + extent]`, the finest cell `finest`
    /// wide, with levels up to radius `max_radius`.
    pub fn new(origin: Vec2, extent: Vec2, finest: f32, max_radius: f32) -> Self {
        let finest = finest.max(extent.max_element() * 1e-6).max(1e-6);
        let mut n = 1;
        while finest * (1u64 << (n - 1)) as f32 * 0.5 < max_radius && n < 40 {
            n += 1;
        }
        Self {
            origin,
            extent,
            finest,
            levels: vec![Level::default(); n],
            cell_start: Vec::new(),
            keys: Vec::new(),
        }
    }

    pub fn levels(&self) -> &[Level] {
        &self.levels
    }

    /// Level of a circle of radius `r`.
    #[inline]
    pub fn level_of(&self, r: f32) -> usize {
        let ratio = 2.0 * r / self.finest;
        if ratio <= 1.0 {
            return 0;
        }
        (ratio.log2().ceil() as usize).min(self.levels.len() - 1)
    }

    #[inline]
    fn cell_coord(&self, lvl: &Level, v: f32, o: f32, n: u32) -> u32 {
        (((v - o) * lvl.inv_cell).max(0.0) as u32).min(n - 1)
    }

    /// Sorts `items` by (level, cell); `circle` gives `(x, z, r)`.
    pub fn rebuild<T, F>(&mut self, items: &mut Vec<T>, scratch: &mut Vec<T>, circle: F)
    where
        T: Copy + Send + Sync,
        F: Fn(&T) -> (f32, f32, f32) + Sync,
    {
        // Levels and their sizes.
        let mut keys = std::mem::take(&mut self.keys);
        items
            .par_iter()
            .map(|it| self.level_of(circle(it).2) as u32)
            .collect_into_vec(&mut keys);
        let nl = self.levels.len();
        let mut count = vec![0usize; nl];
        let mut rmax = vec![0.0f32; nl];
        for (it, &l) in items.iter().zip(&keys) {
            count[l as usize] += 1;
            rmax[l as usize] = rmax[l as usize].max(circle(it).2);
        }
        let area = self.extent.x * self.extent.y;
        let mut first_cell = 0usize;
        let mut first_item = 0usize;
        for l in 0..nl {
            let base = self.finest * (1u64 << l) as f32;
            let cell = base.max((area / (2 * count[l] + 1) as f32).sqrt());
            let nx = ((self.extent.x / cell).ceil() as u32).max(1);
            let nz = ((self.extent.y / cell).ceil() as u32).max(1);
            self.levels[l] = Level {
                cell,
                inv_cell: 1.0 / cell,
                nx,
                nz,
                first_cell,
                rmax: rmax[l],
                items: first_item..first_item + count[l],
            };
            first_cell += (nx * nz) as usize;
            first_item += count[l];
        }
        // Cell keys.
        let this = &*self;
        keys.par_iter_mut()
            .zip(items.par_iter())
            .for_each(|(k, it)| {
                let (x, z, _) = circle(it);
                let lvl = &this.levels[*k as usize];
                let cx = this.cell_coord(lvl, x, this.origin.x, lvl.nx);
                let cz = this.cell_coord(lvl, z, this.origin.y, lvl.nz);
                *k = (lvl.first_cell + (cz * lvl.nx + cx) as usize) as u32;
            });
        // Stable counting sort.
        self.cell_start.clear();
        self.cell_start.resize(first_cell + 1, 0);
        for &k in &keys {
            self.cell_start[k as usize + 1] += 1;
        }
        for c in 0..first_cell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        scratch.clear();
        scratch.reserve(items.len());
        // Scatter through a cursor copy of the starts.
        let mut cursor: Vec<u32> = self.cell_start[..first_cell].to_vec();
        let uninit = scratch.spare_capacity_mut();
        for (it, &k) in items.iter().zip(&keys) {
            let c = &mut cursor[k as usize];
            uninit[*c as usize].write(*it);
            *c += 1;
        }
        // SAFETY: the counting sort wrote each of the first items.len() slots once.
        unsafe { scratch.set_len(items.len()) };
        std::mem::swap(items, scratch);
        self.keys = keys;
    }

    /// Calls `f(j)` once for every stored item in `levels` whose cell
    /// may hold a circle overlapping `(x, z, r)`.
    #[inline]
    pub fn for_each_near(
        &self,
        levels: std::ops::RangeInclusive<usize>,
        x: f32,
        z: f32,
        r: f32,
        mut f: impl FnMut(usize),
    ) {
        for lvl in &self.levels[levels] {
            if lvl.items.is_empty() {
                continue;
            }
            let reach = r + lvl.rmax;
            let cx0 = self.cell_coord(lvl, x - reach, self.origin.x, lvl.nx);
            let cx1 = self.cell_coord(lvl, x + reach, self.origin.x, lvl.nx);
            let cz0 = self.cell_coord(lvl, z - reach, self.origin.y, lvl.nz);
            let cz1 = self.cell_coord(lvl, z + reach, self.origin.y, lvl.nz);
            for cz in cz0..=cz1 {
                let row = lvl.first_cell + (cz * lvl.nx) as usize;
                // Cells of a row are contiguous, so one range covers cx0..=cx1.
                let a = self.cell_start[row + cx0 as usize] as usize;
                let b = self.cell_start[row + cx1 as usize + 1] as usize;
                for j in a..b {
                    f(j);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_the_overlapping_pairs() {
        // Random circles of mixed sizes; compare with brute force.
        let mut items = Vec::new();
        let mut s = 12345u64;
        let mut next = || {
            s = super::super::mix64(s);
            super::super::unit(s)
        };
        for _ in 0..2000 {
            let r = 0.05 + 3.0 * next().powi(4);
            items.push((next() * 100.0 - 50.0, next() * 80.0 - 40.0, r));
        }
        let mut g = MultiGrid::new(Vec2::new(-50.0, -40.0), Vec2::new(100.0, 80.0), 0.1, 3.05);
        let mut scratch = Vec::new();
        g.rebuild(&mut items, &mut scratch, |c| *c);
        let overlap = |a: (f32, f32, f32), b: (f32, f32, f32)| {
            (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2) < (a.2 + b.2).powi(2)
        };
        let mut seen = std::collections::HashSet::new();
        for (i, &c) in items.iter().enumerate() {
            g.for_each_near(0..=g.level_of(c.2), c.0, c.1, c.2, |j| {
                if j != i && overlap(c, items[j]) {
                    seen.insert((i.min(j), i.max(j)));
                }
            });
        }
        let mut brute = std::collections::HashSet::new();
        for i in 0..items.len() {
            for j in i + 1..items.len() {
                if overlap(items[i], items[j]) {
                    brute.insert((i, j));
                }
            }
        }
        assert!(!brute.is_empty());
        assert_eq!(seen, brute);
    }
}
