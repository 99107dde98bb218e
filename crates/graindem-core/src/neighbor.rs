//! Neighbour search: a cell grid builds Verlet lists of sphere pairs within the skin; the lists
//! are rebuilt when any sphere has moved more than half the skin, and contact history is carried
//! across rebuilds (and across reorderings of the particle arrays).
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::contact::ContactHistory;
use crate::math::*;

#[derive(Clone, Default, Serialize, Deserialize)]
pub struct NeighborList {
    /// Row k of sphere i is `start[i]..start[i+1]`; partners j > i, sorted.
    pub start: Vec<u32>,
    pub owner: Vec<u32>,
    pub partner: Vec<u32>,
    pub history: Vec<ContactHistory>,
    /// For each sphere j, the pair slots whose partner is j (ascending), for the force gather.
    pub rstart: Vec<u32>,
    pub rslot: Vec<u32>,
    /// Sphere positions when the list was built.
    pub ref_pos: Vec<Vec3>,
    pub builds: u64,
}

impl NeighborList {
    pub fn len(&self) -> usize {
        self.partner.len()
    }
    pub fn is_empty(&self) -> bool {
        self.partner.is_empty()
    }

    /// Rebuild from scratch. `sphere_map` maps the old sphere indices to the new ones (after a
    /// reorder), so the history of pairs still in range is kept.
    pub fn rebuild(&mut self, pos: &[Vec3], radius: &[f64], body: &[u32], skin: f64, sphere_map: Option<&[u32]>) {
        let n = pos.len();
        let grid = CellGrid::new(pos, radius, skin);
        let rows: Vec<Vec<u32>> = (0..n)
            .into_par_iter()
            .map(|i| {
                let mut row = Vec::new();
                let (pi, ri) = (pos[i], radius[i]);
                grid.for_each_near(pi, |j| {
                    let j = j as usize;
                    if j > i && body[j] != body[i] {
                        let cut = ri + radius[j] + skin;
                        if norm2(sub(pos[j], pi)) < cut * cut {
                            row.push(j as u32);
                        }
                    }
                });
                row.sort_unstable();
                row
            })
            .collect();
        let mut start = Vec::with_capacity(n + 1);
        start.push(0u32);
        let mut partner = Vec::new();
        let mut owner = Vec::new();
        for (i, r) in rows.iter().enumerate() {
            partner.extend_from_slice(r);
            owner.extend(std::iter::repeat(i as u32).take(r.len()));
            start.push(partner.len() as u32);
        }
        let mut history = vec![ContactHistory::default(); partner.len()];
        // Carry the history of pairs that were in the old list.
        for k in 0..self.partner.len() {
            let h = self.history[k];
            if h == ContactHistory::default() {
                continue;
            }
            let (mut a, mut b) = (self.owner[k], self.partner[k]);
            if let Some(map) = sphere_map {
                a = map[a as usize];
                b = map[b as usize];
                if a == u32::MAX || b == u32::MAX {
                    continue;
                }
            }
            let (a, b) = (a.min(b) as usize, a.max(b));
            if a >= n {
                continue;
            }
            let row = &partner[start[a] as usize..start[a + 1] as usize];
            if let Ok(pos_in_row) = row.binary_search(&b) {
                history[start[a] as usize + pos_in_row] = h;
            }
        }
        // Reverse index for the gather.
        let mut count = vec![0u32; n + 1];
        for &j in &partner {
            count[j as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut rslot = vec![0u32; partner.len()];
        for (k, &j) in partner.iter().enumerate() {
            rslot[fill[j as usize] as usize] = k as u32;
            fill[j as usize] += 1;
        }
        self.start = start;
        self.owner = owner;
        self.partner = partner;
        self.history = history;
        self.rstart = count;
        self.rslot = rslot;
        self.ref_pos = pos.to_vec();
        self.builds += 1;
    }
}

/// Uniform grid with cells no smaller than the largest interaction range.
pub struct CellGrid {
    lo: Vec3,
    inv_cell: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl CellGrid {
    pub fn new(pos: &[Vec3], radius: &[f64], skin: f64) -> Self {
        let r_max = radius.iter().cloned().fold(0.0, f64::max);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in pos {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if pos.is_empty() {
            lo = ZERO;
            hi = ZERO;
        }
        let mut cell = (2.0 * r_max + skin).max(1e-12);
        // Keep the grid no larger than a few cells per sphere for sparse systems.
        let limit = (4 * pos.len()).max(64) as f64;
        loop {
            let cells: f64 = (0..3).map(|k| ((hi[k] - lo[k]) / cell).floor() + 1.0).product();
            if cells <= limit {
                break;
            }
            cell *= 1.26;
        }
        let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / cell).floor() as usize + 1);
        let ncell = dims[0] * dims[1] * dims[2];
        let inv_cell = 1.0 / cell;
        let cell_of = |p: &Vec3| -> usize {
            let c = [0, 1, 2].map(|k| (((p[k] - lo[k]) * inv_cell) as usize).min(dims[k] - 1));
            (c[0] * dims[1] + c[1]) * dims[2] + c[2]
        };
        let mut start = vec![0u32; ncell + 1];
        let cells: Vec<usize> = pos.iter().map(cell_of).collect();
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; pos.len()];
        for (i, &c) in cells.iter().enumerate() {
            items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        CellGrid { lo, inv_cell, dims, start, items }
    }

    pub fn cell_index(&self, p: Vec3) -> usize {
        let c = [0, 1, 2].map(|k| (((p[k] - self.lo[k]) * self.inv_cell).max(0.0) as usize).min(self.dims[k] - 1));
        (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]
    }

    /// Calls `f` for every item in the 27 cells around `p`.
    #[inline]
    pub fn for_each_near(&self, p: Vec3, mut f: impl FnMut(u32)) {
        let c = [0, 1, 2].map(|k| (((p[k] - self.lo[k]) * self.inv_cell).max(0.0) as usize).min(self.dims[k] - 1));
        let lo = [0, 1, 2].map(|k| c[k].saturating_sub(1));
        let hi = [0, 1, 2].map(|k| (c[k] + 1).min(self.dims[k] - 1));
        for x in lo[0]..=hi[0] {
            for y in lo[1]..=hi[1] {
                let base = (x * self.dims[1] + y) * self.dims[2];
                let (a, b) = (self.start[base + lo[2]] as usize, self.start[base + hi[2] + 1] as usize);
                for &it in &self.items[a..b] {
                    f(it);
                }
            }
        }
    }
}
